"""The layer's shared measurements (issue 29): local temperature, profiles, velocity distributions,
the f/2 order parameter, stationarity, the well and onset fits — and the column feeding them.

References: closed forms (a velocity field linear in height has no local temperature; a Gaussian's
kurtosis is 3; a sphere's slab volumes are its caps), the kernel engine's ball (N = 1 is the ball),
and the explicit collision sequence of ``tests/_reference.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynsys.layer import observables as ob

from _reference import stack_collision_sequence


# -- local temperature ------------------------------------------------------------------------


def _rigid(n=1000, seed=1):
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.0, 0.02, n)
    m = rng.uniform(1.0, 1.3, n) * 1e-4  # polydisperse masses
    rad = rng.uniform(1.8e-3, 2.1e-3, n)
    vel = np.stack([0.3 + 5.0 * z, -0.2 + 1.0 * z, 1.1 - 7.0 * z], axis=1)  # rigid motion + shear + compression
    return z, vel, m, rad


@pytest.mark.parametrize("compiled", [True, False])
def test_a_velocity_linear_in_height_has_no_local_temperature(compiled):
    z, vel, m, rad = _rigid()
    ke = 0.5 * np.sum(m[:, None] * vel**2)
    s = ob.reduce_snapshots([(z, vel, m, rad)], plate_z=[0.0], slab_m=1e-3, height_m=0.03, area_m2=0.05**2,
                            compiled=compiled)
    assert s.temperature[0] <= 1e-12 * ke  # the local form
    assert s.temperature_com[0] > 1e-3 * ke  # the global form counts the gradient as temperature
    v = vel - np.sum(m[:, None] * vel, axis=0) / m.sum()
    assert s.temperature_com[0] == pytest.approx(0.5 * np.sum(m[:, None] * v**2), rel=1e-12)


def test_compiled_and_python_reductions_agree_to_the_bit():
    rng = np.random.default_rng(4)
    z, _, m, rad = _rigid(300, 4)
    frames = [(z + 1e-3 * k, rng.normal(0, 0.1, (300, 3)), m, rad) for k in range(3)]
    kw = dict(plate_z=[0.0, 1e-4, 2e-4], slab_m=1e-3, height_m=0.03, area_m2=0.05**2, phase=[0.0, 2.0, 7.0])
    a = ob.reduce_snapshots(frames, compiled=True, **kw)
    b = ob.reduce_snapshots(frames, compiled=False, **kw)
    for k in ("temperature", "temperature_z", "temperature_com", "hist_z", "mom_h", "count", "volume", "energy"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k


def test_local_temperature_of_a_gas_is_unbiased_and_gaussian():
    """Independent Gaussian velocities of equal-mass grains: the local form (10 bins of 100, a line
    fitted in each, its two degrees of freedom restored) estimates ½ m σ² per component without the
    bias 2/n, and the residuals are Gaussian (kurtosis 3 within its sampling error)."""
    rng = np.random.default_rng(7)
    n, S, sig = 1000, 200, 0.1
    m = np.full(n, 2e-4)
    frames = [(rng.uniform(0, 0.02, n), rng.normal(0.0, sig, (n, 3)), m, np.full(n, 1e-3)) for _ in range(S)]
    s = ob.reduce_snapshots(frames, plate_z=np.zeros(S), slab_m=1e-3, height_m=0.03, area_m2=0.05**2)
    want = 1.5 * n * 2e-4 * sig**2
    assert np.mean(s.temperature) == pytest.approx(want, rel=0.01)  # sampling error ~0.2 %
    assert np.mean(s.temperature) / want - 1 > -0.01  # the uncorrected form would be 2 % low
    kz, kh = s.kurtosis()
    assert kz == pytest.approx(3.0, abs=0.05) and kh == pytest.approx(3.0, abs=0.05)
    # a non-Gaussian (uniform) distribution has kurtosis 1.8 (the bin-size correction, exact for a
    # Gaussian, moves it by 2/n per bin)
    frames = [(rng.uniform(0, 0.02, n), rng.uniform(-1, 1, (n, 3)), m, np.full(n, 1e-3)) for _ in range(50)]
    u = ob.reduce_snapshots(frames, plate_z=np.zeros(50), slab_m=1e-3, height_m=0.03, area_m2=0.05**2)
    assert u.kurtosis()[0] == pytest.approx(1.8, abs=0.1)


def test_slab_volumes_are_the_spheres_caps():
    """Volume fraction per slab: the compiled accumulation against the numpy form, and their total
    against the spheres' volumes (every sphere above the plate)."""
    z, vel, m, rad = _rigid(200, 2)
    z = z + 2.2e-3  # every sphere above the plate
    s = ob.reduce_snapshots([(z, vel, m, rad)], plate_z=[0.0], slab_m=7e-4, height_m=0.03, area_m2=0.01**2)
    ref = ob.slab_volume_fraction(z, rad, 0.0, 7e-4, s.count.shape[1], 0.01**2)
    assert np.allclose(s.profile()["volume_fraction"], ref, rtol=1e-12, atol=1e-15)
    assert np.sum(ref) * 7e-4 * 0.01**2 == pytest.approx(np.sum(4 / 3 * math.pi * rad**3), rel=1e-12)
    # a single sphere cut in half by a slab edge: a cap of each half is (2/3)πr³
    one = ob.slab_volume_fraction([1.0], [0.5], 0.0, 1.0, 2, 1.0)
    assert one == pytest.approx([2 / 3 * math.pi * 0.125, 2 / 3 * math.pi * 0.125], rel=1e-14)


def test_fewer_grains_than_a_bin_have_the_global_form():
    """Below MIN_BIN_GRAINS the local mean is the centre of mass: the two forms coincide."""
    v = np.array([[0.1, 0.0, 0.3], [0.0, 0.2, -0.1], [0.4, -0.1, 0.0]])
    s = ob.reduce_snapshots([(np.array([0.0, 1e-3, 3e-3]), v, np.ones(3), np.full(3, 1e-4))], plate_z=[0.0],
                            slab_m=1e-3, height_m=0.01, area_m2=1.0)
    assert s.temperature[0] == pytest.approx(s.temperature_com[0], rel=1e-14)


# -- the f/2 order parameter, stationarity -------------------------------------------------------


def test_subharmonic_sees_period_two_and_not_period_one():
    S, C = 20, 40
    t = np.arange(S * C) * 2 * math.pi / S
    p2 = ob.subharmonic(np.sin(t) + 0.5 * np.sin(t / 2), S)
    p1 = ob.subharmonic(np.sin(t) + 0.3 * np.cos(2 * t), S)
    assert p2.state == "f/2" and p2.order == pytest.approx(0.5, rel=1e-12) and p2.ratio > 1e6
    assert p1.state == "none" and p1.order < 1e-12
    noisy = np.sin(t) + 0.05 * np.random.default_rng(1).normal(size=t.size)
    assert ob.subharmonic(noisy, S).state in ("none", "marginal")  # noise alone: at its floor
    assert ob.subharmonic(np.sin(t[:5 * S]), S).state == "unresolved"  # too short a window


def test_stationarity_flags_drift_and_a_dying_period_two_transient():
    rng = np.random.default_rng(3)
    flat = rng.normal(10.0, 1.0, 40)
    assert ob.stationarity({"w": flat}).stationary
    assert not ob.stationarity({"w": flat + np.linspace(0, 3, 40)}).stationary
    # two branches converging (a dying period-2 transient: 18.6/9.2 mm -> 17.5/17.4 mm): the mean of
    # the branches moves less than each branch
    k = np.arange(40)
    z = 13.5 + np.where(k % 2 == 0, 1, -1) * 4.7 * np.exp(-k / 15) + 0.05 * rng.normal(size=40)
    st = ob.stationarity({"strobe": z}, period=2)
    assert not st.stationary and "strobe[" in st.reason
    # a significant but tiny drift (0.1 % over the window) is no reason to reject a window
    assert ob.stationarity({"w": 10 + 1e-4 * rng.normal(size=40) + np.linspace(0, 0.01, 40)}).stationary


# -- the well and the onset -------------------------------------------------------------------------


def test_stationarity_false_alarms_are_rare_and_real_drifts_are_caught():
    """Per branch of a 20-period window (10 values, as the 3-D study tests an f/2 state), white noise of
    10 % is flagged as drifting in ≤ 5 % of series (least squares' t > 3 on 8 degrees of freedom: 1.7 %, plus
    the 5 % change rule), and a 25 % drift under 5 % noise in ≥ 90 %.  The former block-mean error flagged
    29 % of white-noise series (the 3-D study left out runs for it)."""
    rng = np.random.default_rng(0)

    def flagged(y):
        return not ob.stationarity({"w": y}, period=1).stationary

    noise = [flagged(1.0 + 0.1 * rng.normal(size=10)) for _ in range(2000)]
    drift = [flagged(1.0 + 0.05 * rng.normal(size=10) + np.linspace(0.0, 0.25, 10)) for _ in range(500)]
    assert np.mean(noise) <= 0.05, np.mean(noise)
    assert np.mean(drift) >= 0.9, np.mean(drift)


def test_well_fit_finds_a_known_vertex_and_its_interval_covers_it():
    rng = np.random.default_rng(0)
    gam = np.round(np.arange(4.0, 5.21, 0.1), 2)
    truth = 4.63
    pts = {g: [1.0 + 3.0 * (g - truth) ** 2 + 0.02 * rng.normal(size=20) for _ in range(3)] for g in gam}
    w = ob.well_fit(pts, draws=400)
    lo, hi = w["confidence_interval"]
    assert lo < truth < hi and w["width"] < 0.1 and abs(w["gamma"] - truth) < 0.03
    assert w["resolved"] and w["reason"] == "" and w["runs_per_gamma"] == [3] * 7
    one = ob.well_fit({g: v[:1] for g, v in pts.items()}, draws=200)  # one seed: the interval says what it lacks
    assert "spread between seeds" in one["reason"]


def test_well_fit_of_a_flat_power_resolves_no_well():
    """P flat within its noise (no well): the interval is not a narrow one made of the few resamples that
    happened to curve up inside the window (dropping the others did that): it spans the Γ fitted, unresolved."""
    rng = np.random.default_rng(1)
    gam = [4.4, 4.5, 4.6, 4.7]
    pts = {g: [1.0 + 0.02 * rng.normal(size=20)] for g in gam}
    w = ob.well_fit(pts, draws=400)
    assert not w["resolved"] and w["reason"]
    assert w["confidence_interval"] == [min(gam), max(gam)]  # the old fit gave [4.50, 4.68] here


def test_onset_fit_interpolates_the_crossing():
    gam = [3.0, 3.5, 4.0, 4.5]
    pts = {3.0: [0.0, 0.1, -0.1], 3.5: [0.4, 0.6, 0.5], 4.0: [1.4, 1.6, 1.5], 4.5: [3.0, 3.1, 2.9]}
    o = ob.onset_fit(pts, draws=300)
    assert o["gamma"] == pytest.approx(3.5 + 0.5 * 0.5 / 1.0, rel=1e-12)
    lo, hi = o["confidence_interval"]
    assert 3.5 <= lo <= o["gamma"] <= hi <= 4.0
    none = ob.onset_fit({g: [0.0] for g in gam}, draws=50)
    assert math.isnan(none["gamma"]) and none["above"] == 4.5  # no onset up to the grid's end
    every = ob.onset_fit({g: [2.0] for g in gam}, draws=50)
    assert math.isnan(every["gamma"]) and every["below"] == 3.0 and "below" in every["reason"]


# -- the column feeds the same measurements ---------------------------------------------------------


def test_column_local_temperature_of_a_linear_velocity_field_is_zero():
    """A column in free fall above a plate at rest, velocities linear in height (a Hubble flow stays
    linear under gravity): local temperature ≤ 1e-12 of the kinetic energy until the first contact, the
    global form ½⟨(v − V)²⟩ not."""
    import dynsys.layer as L

    n = 40
    x = 5.0 + 0.5 * np.arange(n)
    v = 3.0 + 0.2 * (x - x[0])  # expanding: no collision between the grains
    cfg = L.ColumnConfig(n_grains=n, e=0.9, plate="rest", cycles=1, samples_per_cycle=16)
    res = L.run_column(cfg, L.ColumnStart(positions=tuple(x), velocities=tuple(v)), compiled=False)
    ke = res.kinetic
    early = res.sample_time < 3.0  # the bottom grain lands at t ≈ 7.5
    assert early.sum() >= 5
    assert np.all(res.temperature[early] <= 1e-12 * ke[early])
    assert np.all(res.temperature_com[early] > 1e-3 * ke[early])


def test_column_f2_order_parameter_on_the_balls_attractors():
    """N = 1 is the ball: on its period-2 attractor at Γ = 4.0 the f/2 order parameter of the centre of
    mass is ≥ 10 × its noise floor; on its period-1 orbit at Γ = 3.0 it is within its floor."""
    import dynsys.layer as L

    for gam, want in ((4.0, "f/2"), (3.0, "none")):
        res = L.simulate(gam, n_grains=1, e=0.9, cycles=64, transient_cycles=200, samples_per_cycle=32)
        f2 = res.f2()
        print(gam, f2)
        assert f2.state == want, f2
        if want == "f/2":
            assert f2.ratio >= 10
        else:
            assert f2.ratio <= ob.F2_WITHIN_FLOOR


@pytest.mark.parametrize("k", [1, 3, 10])
@pytest.mark.parametrize("e", [0.9, 0.5])
@pytest.mark.parametrize("tc", [0.0, 1e-3])
def test_a_grain_landing_on_a_stuck_stack_leaves_as_the_collision_sequence(k, e, tc):
    """A grain dropped on k grains at rest on the plate (restitution r = e between grains and at the
    plate): every grain's velocity after the landing is the explicit collision sequence's
    (tests/_reference.py) to ≤ 1e-12 of the landing speed, with and without TC; the old law
    w⁺ = −r w⁻ holds only where the cascade is elastic."""
    import dynsys.layer as L

    delta = 1e-6
    h = (2 * math.pi - delta) ** 2 / 2  # lands delta before the end of the run
    cfg = L.ColumnConfig(n_grains=k + 1, e=e, plate="rest", restitution=e, contact_time=tc, cycles=1,
                         samples_per_cycle=1)
    res = L.run_column(cfg, L.ColumnStart(positions=(0.0,) * k + (h,), velocities=(0.0,) * (k + 1)),
                       compiled=False)
    w = -math.sqrt(2 * h)
    u, ncol, _nimp = stack_collision_sequence(k, e, e, w, tc=tc > 0)
    got = np.where(res.final_velocity == 0.0, 0.0, res.final_velocity + (2 * math.pi - math.sqrt(2 * h)))
    assert np.max(np.abs(got - np.array(u))) <= 1e-12 * abs(w), (got, u)
    assert res.n_collisions == ncol
    if tc > 0:  # under TC only the first collision dissipates: the top grain leaves with r(1+e)/2 |w⁻|
        assert u[-1] == pytest.approx(e * (1 + e) / 2 * abs(w), rel=1e-12)
    assert u[-1] < e * abs(w) * (1 - 1e-3)  # not the old law


def test_stack_sequence_compiled_equals_python():
    import dynsys.layer as L

    h = 10.0
    cfg = L.ColumnConfig(n_grains=11, e=0.9, plate="rest", restitution=0.9, contact_time=0.0, cycles=3,
                         samples_per_cycle=4)
    st = L.ColumnStart(positions=(0.0,) * 10 + (h,), velocities=(0.0,) * 11)
    a = L.run_column(cfg, st, compiled=True)
    b = L.run_column(cfg, st, compiled=False)
    assert np.array_equal(a.final_velocity, b.final_velocity) and np.array_equal(a.temperature, b.temperature)
    assert a.n_collisions == b.n_collisions > 100
