"""The hybrid engines against closed forms and against each other.

Tolerances: phases are O(1) rad and both engines resolve a landing to a few ulp of
the flight time, so one-step agreement is ~1e-14 for flights of a few periods; the
acceptance bound 1e-12 rad leaves room for the contraction factor of weakly stable
orbits (errors are amplified at most by 1/(1-|λ|), and we only compare orbits with
|λ| <= 0.9 over whole runs).
"""

import math

import numpy as np
import pytest

import dynsys
from dynsys import ParameterError, Start, Status
from dynsys.engines.kernel import KernelEngine as ClosedFormEngine
from dynsys.engines.heyoka import HeyokaEngine
from dynsys.engines.heyoka import compile_count
from dynsys.step.flight import Flight, find_landing
from dynsys.model.hybrid import TWO_PI, reduce_phase, takeoff_phase

HEY = HeyokaEngine()
CF = ClosedFormEngine()


def wrap(d):
    d = np.mod(np.asarray(d), TWO_PI)
    return np.minimum(d, TWO_PI - d)


# -- closed forms -------------------------------------------------------------


@pytest.mark.parametrize("G, phase, h0, w0", [(2.0, 0.3, 0.7, 0.4), (3.5, 4.0, 2.0, -0.5), (6.0, 1.0, 0.1, 3.0)])
def test_free_flight_is_a_parabola(G, phase, h0, w0):
    """Dense output of the first flight equals y0 + v0 s - s²/2 (Eq. 3's left side)."""
    res = HEY.run(G, n_impacts=1, start=Start(phase=phase, height=h0, velocity=w0), dense=400)
    tr = res.trajectory
    t_imp = res.impacts.time[0]
    sel = tr.time < t_imp
    s = tr.time[sel] - phase
    y0 = G * math.sin(phase) + h0
    v0 = G * math.cos(phase) + w0
    expected = y0 + v0 * s - 0.5 * s * s
    # heyoka integrates the gap; ball = gap + plate. Error ~ tol * (magnitude of terms)
    scale = 1 + abs(y0) + abs(v0) * s.max() + s.max() ** 2 + G
    assert np.max(np.abs(tr.ball_position[sel] - expected)) < 1e-14 * scale
    assert np.max(np.abs(tr.ball_velocity[sel] - (v0 - s))) < 1e-14 * scale


@pytest.mark.parametrize("G", [1.0 + 1e-6, 1.05, 1.5, 2.0, 3.0, 3.29, 5.0, 6.0])
def test_takeoff_phase_is_arcsin_one_over_gamma(G):
    """Eq. (1): every take-off after sticking is at arcsin(1/Γ) (mod 2π).

    math.asin(1/Γ) itself is ill-conditioned as Γ → 1 (1/Γ rounds, asin amplifies by
    1/sqrt(1-1/Γ²)), so the tolerance carries that factor.  heyoka finds the root in
    the integrator's time frame, which the engine keeps below REDUCE_EVERY + 2π: a few
    ulp of that time is the resolution of any event.
    """
    from dynsys.engines.heyoka import REDUCE_EVERY

    ulp_frame = np.spacing(REDUCE_EVERY + TWO_PI)
    res = HEY.run(G, n_impacts=20, transient=5)
    rec = res.impacts
    assert res.ok
    stuck = rec.stuck & ~np.isnan(rec.takeoff_phase)
    assert stuck.any()
    ref = math.asin(1.0 / G)
    cond = 1.0 / math.sqrt(1.0 - 1.0 / G**2)
    assert np.max(np.abs(rec.takeoff_phase[stuck] - ref)) <= 2 * ulp_frame + 4e-16 * cond


@pytest.mark.parametrize("G", [1.01, 1.2, 1.8, 2.5, 3.0, 3.25])
def test_period_T_sticking_orbit_landing_phase(G):
    """Case I: take-off at tau_s, land once per cycle at tau_s + (closed-form flight time)."""
    tau_s = takeoff_phase(G)
    land = find_landing(Flight(G, tau_s))
    expected = math.fmod(tau_s + land.duration, TWO_PI)
    res = HEY.run(G, n_impacts=10, transient=3)
    rec = res.impacts
    assert rec.stuck.all()
    assert np.all(np.diff(rec.cycle) == 1)  # one impact per plate cycle: period T
    assert np.max(wrap(rec.phase - expected)) < 1e-13
    # and the relative velocity of Eq. (4) minus Eq. (5)
    assert np.max(np.abs(rec.v_rel - land.relative_velocity)) < 1e-12 * (1 + abs(land.relative_velocity))


@pytest.mark.parametrize("G", [1.05, 2.0, 3.5, 4.0, 4.59, 4.62, 5.5, 6.5, 7.0, 9.0])
def test_ball_never_below_plate(G):
    """Penetration bound 1e-12 (g/ω²) along every sampled flight, two ways.

    1. the integrated gap on a dense grid;
    2. the closed-form parabola from each recorded departure to the recorded impact
       (independent of heyoka's state: a missed impact would show up here as a dip).
    """
    res = HEY.run(G, n_impacts=60, transient=20, dense=256)
    assert res.ok
    assert res.trajectory.gap.min() >= -1e-12
    rec = res.impacts
    for i in range(1, len(rec)):
        dep_t = rec.takeoff_time[i - 1]
        dur = rec.time[i] - dep_t
        k, ph = reduce_phase(dep_t)
        fl = Flight(G, ph)
        s = np.linspace(0.0, dur, 200)[1:-1]
        gaps = np.array([fl.gap(x) for x in s])
        assert gaps.min() >= -1e-12, f"flight {i} dips below the plate: missed impact?"


def test_impact_exactly_on_a_takeoff_instant():
    """At Γ = Γc1 the Case-I flight lasts exactly 2π and lands on the take-off instant.

    Expected: the ball leaves at once (no whole cycle lost to rounding), one impact per
    cycle, landing phase = tau_s, stick duration ~0, relative velocity -2π.
    """
    G = dynsys.loss_of_sticking_gamma(1)
    tau_s = takeoff_phase(G)
    for eng in (HEY, CF):
        res = eng.run(G, n_impacts=50, transient=5)
        rec = res.impacts
        assert res.ok
        assert np.all(np.diff(rec.cycle) == 1)
        assert np.max(wrap(rec.phase - tau_s)) < 1e-10
        assert np.nanmax(rec.stick_duration) < 1e-10
        assert np.max(np.abs(rec.v_rel + 2 * math.pi)) < 1e-9


def test_impact_at_the_start_time():
    """Start on the plate moving into it: the first impact is at the start phase."""
    for eng in (HEY, CF):
        res = eng.run(4.0, n_impacts=3, start=Start(phase=1.0, height=0.0, velocity=-0.5))
        rec = res.impacts
        assert rec.phase[0] == 1.0 and rec.v_rel[0] == -0.5
        assert not rec.stuck[0]  # inside the window: instantaneous
        assert rec.flight_duration[1] > 0.1  # and then a genuine flight, no double impact


# -- the two engines ------------------------------------------------------------


EPS = 2.220446049250313e-16


def _rounding_bound(G, rec):
    """Propagated rounding-error bound on each impact phase (rad), per engine.

    A landing solved in double precision is off by ~eps * (size of the terms of the
    gap, 1 + Γs + s²/2) / |landing relative velocity|; an error in the departure
    phase is carried to the next impact by the 1-D map derivative
    f' = s (1 - Γ sin φ) / (-w⁻) (0 after sticking, docs/model.md).  So
    B_i = δ_i + |f'_i| B_{i-1}.  Orbits that are stable over a period can still
    expand errors strongly *within* it (e.g. Γ = 7.2653: |f'| products ~ 500).
    """
    B = np.zeros(len(rec))
    for i in range(1, len(rec)):
        s = rec.flight_duration[i]
        w = abs(rec.v_rel[i])
        delta = EPS * (1 + G * s + 0.5 * s * s) / w
        f = 0.0 if rec.stuck[i - 1] else abs(s * (1 - G * math.sin(rec.phase[i - 1])) / w)
        B[i] = delta + f * B[i - 1]
    return B


def _period(ph, max_p=16, tol=1e-9):
    for p in range(1, max_p + 1):
        if np.max(wrap(ph[-50:] - ph[-50 - p : -p])) < tol:
            return p
    return None


GAMMAS = np.round(np.linspace(1.05, 10.0, 37), 4)
# two engines' rounding, each a few units of the bound B (measured ratio <= 29)
BOUND_FACTOR = 64.0


def test_engines_agree_on_nonchaotic_orbits():
    """Same start, same impacts; ≤ 1e-12 rad on every periodic orbit of a Γ grid whose
    propagated rounding bound allows it, and within that bound on the rest."""
    within, checked = 0, 0
    for G in GAMMAS:
        a = HEY.run(float(G), n_impacts=250)
        b = CF.run(float(G), n_impacts=250)
        assert a.ok and b.ok
        if _period(b.impacts.phase) is None:
            continue  # chaotic or long-period: compared one step at a time below
        checked += 1
        assert np.array_equal(a.impacts.stuck, b.impacts.stuck), G
        assert np.array_equal(a.impacts.cycle, b.impacts.cycle), G  # no missed/extra impact
        d = wrap(a.impacts.phase - b.impacts.phase)[-100:]
        B = BOUND_FACTOR * _rounding_bound(G, b.impacts)[-100:]
        assert np.all(d <= np.maximum(B, 1e-14)), (G, d.max(), B.max())
        if B.max() <= 1e-12:
            assert d.max() <= 1e-12, G
            within += 1
    assert checked >= 30 and within >= 28  # the grid is mostly periodic: not vacuous


@pytest.mark.parametrize("G", [3.9, 4.2, 5.6, 7.35, 9.7])
def test_one_step_agreement_even_when_chaotic(G):
    """From each heyoka departure, the closed-form landing gives the same next impact."""
    a = HEY.run(G, n_impacts=80, transient=20).impacts
    for i in range(1, len(a)):
        ph = a.takeoff_phase[i - 1]
        land = find_landing(Flight(G, ph))
        expected = math.fmod(ph + land.duration, TWO_PI)
        assert wrap(a.phase[i] - expected) <= 1e-12, (G, i)


# -- bounds, statuses, inputs ---------------------------------------------------


def test_time_bound_is_reported():
    res = HEY.run(2.0, n_impacts=1000, max_cycles=10.5)
    assert res.status == Status.TIME_LIMIT and "bound" in res.message
    assert 9 <= len(res.impacts) <= 11
    assert res.cycles <= 10.5 + 1e-9
    res2 = CF.run(2.0, n_impacts=1000, max_cycles=10.5)
    assert res2.status == Status.TIME_LIMIT and len(res2.impacts) == len(res.impacts)


def test_integrator_is_compiled_once_for_all_gammas():
    HEY.run(2.0, n_impacts=2)
    before = compile_count()
    for G in (1.5, 3.3, 7.7, 12.0):
        HEY.run(G, n_impacts=3)
    assert compile_count() == before


def test_transient_is_dropped_and_continuous():
    full = HEY.run(4.0, n_impacts=30)
    part = HEY.run(4.0, n_impacts=20, transient=10)
    assert np.array_equal(full.impacts.phase[10:], part.impacts.phase)


@pytest.mark.parametrize(
    "kwargs, arg",
    [
        ({"gamma": 1.0, "n_impacts": 5}, "gamma"),
        ({"gamma": float("nan"), "n_impacts": 5}, "gamma"),
        ({"gamma": 3.0, "n_impacts": 0}, "n_impacts"),
        ({"gamma": 3.0, "n_impacts": 2.5}, "n_impacts"),
        ({"gamma": 3.0, "n_impacts": 5, "transient": -1}, "transient"),
        ({"gamma": 3.0, "n_impacts": 5, "max_cycles": -1.0}, "max_cycles"),
        ({"gamma": 3.0, "n_impacts": 5, "start": (0.0, 1.0)}, "start"),
    ],
)
def test_bad_run_arguments(kwargs, arg):
    for eng in (HEY, CF):
        with pytest.raises(ParameterError) as ei:
            eng.run(**kwargs)
        assert ei.value.argument == arg


def test_bad_start_and_options():
    with pytest.raises(ParameterError, match="below the plate"):
        Start(height=-1e-3)
    with pytest.raises(ParameterError) as ei:
        dynsys.EngineOptions(tol=0.0)
    assert ei.value.argument == "tol"
    # fuzz cli #1339 (seed 31337): tol = 5e-324 asked heyoka for a Taylor order of 374, whose compile ran
    # past 60 s and 1.4 GB; a tolerance below 1e-20 is refused (it adds order, not accuracy, in doubles)
    with pytest.raises(ParameterError, match="Taylor order") as ei:
        dynsys.EngineOptions(tol=5e-324)
    assert ei.value.argument == "tol"
    assert dynsys.EngineOptions(tol=1e-18).tol == 1e-18  # the sub-epsilon tolerances in use stay accepted
    with pytest.raises(ParameterError):
        dynsys.simulate(3.0, engine="rk4")


def test_phase_reduction_does_not_drift():
    """Cody-Waite reduction of 2πk + φ returns φ to an ulp for k up to 1e6 (mpmath)."""
    import mpmath as mp

    mp.mp.dps = 40
    for k in (1, 17, 1000, 123456, 999999):
        for phi in (0.1, 2.0, 6.2):
            tau = float(2 * mp.pi * k + phi)  # the double nearest the true instant
            kk, ph = reduce_phase(tau)
            ref = mp.mpf(tau) - 2 * mp.pi * k
            assert kk == k and abs(ph - float(ref)) <= 1e-15
