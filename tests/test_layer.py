"""The event-driven column (dynsys.layer): the acceptance points of issue 19 that concern its physics.

Every comparison is against an independent reference: the kernel engine (the
closed-form impact step, a different loop), the restitution map of
``dynsys.orbits.restitution`` and its closed-form period-1 orbit, conservation
laws, the two-body collision law in closed form, and Haff's law.  Tolerances
say why.  The loop is compiled once for the session (numba's on-disk cache
makes later sessions load it in ~1 s).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import dynsys
from dynsys._validate import ParameterError
from dynsys.layer import ColumnConfig, ColumnStart, run_column, simulate
from dynsys.model.records import Start, Status


@pytest.fixture(scope="module", autouse=True)
def compiled():
    from dynsys.layer.engine import compile_column

    return compile_column()


# -----------------------------------------------------------------------------
# N = 1 is the ball: the column's own loop against the kernel engine
# -----------------------------------------------------------------------------


@pytest.mark.parametrize("gamma", [2.0, 3.5, 4.5])
def test_one_grain_repeats_the_kernel_engines_impacts(gamma):
    # r = 0 (the paper's plate), at rest on the plate at phase 0 like simulate()'s default
    # start.  1000 impacts: phases to 1e-12 rad (the acceptance bound; the loop repeats the
    # kernel's arithmetic, so they agree to the bit) and the same cycles.
    cfg = ColumnConfig(n_grains=1, e=0.5, gamma=gamma, cycles=2600, samples_per_cycle=1)
    res = run_column(cfg, record_impacts=1000)
    ref = dynsys.simulate(gamma, n_impacts=1000, engine="kernel").impacts
    assert res.engine == "column" and res.status == Status.COMPLETED
    assert res.impact_phase.size == 1000 and res.n_collisions == 0
    assert np.max(np.abs(res.impact_phase - ref.phase)) <= 1e-12
    assert np.array_equal(res.impact_cycle, ref.cycle)
    assert np.max(np.abs(res.impact_velocity - ref.v_rel)) <= 1e-12


def test_one_grain_with_restitution_on_the_bouncing_orbit():
    # r = 0.5 at Γ = 1.4, started on the stable period-1 bouncing orbit (closed form:
    # dynsys.orbits.restitution.period_n_orbit).  Reference: run_restitution, the r > 0 map
    # (it will be the kernel engine's own once the lead's unified impact map lands).
    from dynsys.orbits.restitution import period_n_orbit, run_restitution

    g, r = 1.4, 0.5
    orb = period_n_orbit(g, r)
    assert orb["exists"] and orb["genuine"]
    phi, wm = orb["phase"], orb["w_minus"]
    start = ColumnStart(phase=phi, positions=(g * math.sin(phi),), velocities=(g * math.cos(phi) + wm,))
    cfg = ColumnConfig(n_grains=1, e=0.5, gamma=g, restitution=r, cycles=1001, samples_per_cycle=1)
    res = run_column(cfg, start, record_impacts=1000)
    ref = run_restitution(g, r, 1000, start=Start(phase=phi, height=0.0, velocity=wm))
    assert res.status == Status.COMPLETED and ref.status == Status.COMPLETED
    assert res.impact_phase.size == 1000
    assert np.max(np.abs(res.impact_phase - ref.phase)) <= 1e-12
    assert np.array_equal(res.impact_cycle, ref.cycle)
    # and both sit on the closed-form orbit (stable: multipliers of modulus r < 1)
    assert np.max(np.abs(res.impact_phase - phi)) <= 1e-12
    assert np.max(np.abs(res.impact_velocity - wm)) <= 1e-12


@pytest.mark.parametrize("gamma", [2.0, 3.5, 4.5])
def test_one_grain_power_is_the_balls(gamma):
    # the plate's work per unit time on one grain is the ball's P (energy_report, the
    # package's single-ball analysis): on a periodic orbit the work per period equals the
    # dissipation, to rounding (relative 1e-12 leaves room for the sum over 200 cycles)
    res = simulate(gamma, n_grains=1, e=0.9, cycles=200, transient_cycles=50)
    rep = dynsys.energy_report(gamma)
    assert res.power_input_W() == pytest.approx(rep.power_W, rel=1e-12)
    assert res.temperature_J() == 0.0  # one grain has no motion about its centre of mass


# -----------------------------------------------------------------------------
# e -> 0: the column moves as one completely inelastic body
# -----------------------------------------------------------------------------


@pytest.mark.parametrize("gamma", [2.0, 3.5, 4.5])
@pytest.mark.parametrize("e", [0.0, 0.3])
def test_compact_column_is_the_ball_for_every_contact_time(gamma, e):
    # Grains started in contact.  Exact, not a limit: the zero-time cascade of a landing
    # is elastic under TC (every grain touched the plate or a grain < t_c before), so it
    # ends with every grain at the plate velocity, as the completely inelastic ball does,
    # whatever t_c > 0 and e; the plate collisions of the layer are the ball's impacts.
    ref = dynsys.simulate(gamma, n_impacts=300, engine="kernel").impacts
    t_ref = ref.cycle * 2.0 * math.pi + ref.phase
    starts = []
    for tc in (1e-3, 1e-4, 1e-5):
        res = run_column(ColumnConfig(n_grains=20, e=e, gamma=gamma, contact_time=tc, cycles=250,
                                      samples_per_cycle=2))
        assert res.status == Status.COMPLETED
        n = res.collision_start.size
        assert n >= 200
        # absolute times ~1600 rad: 1e-11 is a few ulp of them
        assert np.max(np.abs(res.collision_start - t_ref[:n])) <= 1e-11
        assert np.max(res.temperature) <= 1e-25  # no relative motion: rounding only
        starts.append(res.collision_start)
    assert np.array_equal(starts[0], starts[1]) and np.array_equal(starts[1], starts[2])


def test_without_tc_the_plastic_column_collapses_and_with_tc_it_runs_on():
    # Inside the take-off window (Γ = 3.5: instantaneous collisions) a landing of plastic
    # grains in contact is an infinite sequence of collisions in zero time: the detector
    # ends the run with COLLAPSED, in bounded time (max_events is far above what it takes).
    cfg = dict(n_grains=20, e=0.0, gamma=3.5, cycles=50, samples_per_cycle=2)
    off = run_column(ColumnConfig(contact_time=0.0, **cfg), max_events=10**7)
    assert off.status == Status.COLLAPSED and off.bound_reached == "collapse"
    assert "collapse" in off.message and off.config["events"] < 10**5
    on = run_column(ColumnConfig(contact_time=1e-4, **cfg), max_events=10**7)
    assert on.status == Status.COMPLETED and on.cycles == 50


def test_a_loose_inelastic_column_collapses_without_tc():
    # a gas of e = 0.5 grains falling onto the plate: McNamara-Young collapse without TC
    kw = dict(n_grains=30, e=0.5, gamma=2.5, cycles=40, samples_per_cycle=2, restitution=0.5)
    st = ColumnStart(gap=0.05, spread=0.3, seed=4)
    off = run_column(ColumnConfig(contact_time=0.0, **kw), st, max_events=10**7)
    assert off.status == Status.COLLAPSED
    on = run_column(ColumnConfig(contact_time=1e-3, **kw), st, max_events=10**7)
    assert on.status == Status.COMPLETED


# -----------------------------------------------------------------------------
# conservation laws and the collision law
# -----------------------------------------------------------------------------


def test_elastic_column_on_a_plate_at_rest_conserves_energy():
    # e = 1, r = 1, gravity, a plate at rest: kinetic + potential energy is conserved.
    # 10⁶ collisions; the bound 1e-12 relative is the acceptance (rounding is ~1e-15).
    cfg = ColumnConfig(n_grains=100, e=1.0, plate="rest", restitution=1.0, cycles=10**6, samples_per_cycle=1)
    res = run_column(cfg, ColumnStart(gap=0.1, spread=3.0, seed=1), max_events=1_060_000)
    assert res.n_collisions >= 10**6 and res.bound_reached == "events"
    energy = res.kinetic + res.com_height  # per grain: ½⟨v²⟩ + ⟨y⟩ (g = 1)
    assert np.max(np.abs(energy - energy[0])) / abs(energy[0]) <= 1e-12


@pytest.mark.parametrize("e", [0.0, 0.7, 1.0])
def test_two_grain_collision_conserves_momentum_and_exchanges_one_plus_e_over_two(e):
    # no plate, no gravity: grains at 0 and 1 with velocities 1 and -0.5 meet once.
    # Momentum is conserved to rounding (1 ulp of the velocities); the relative velocity
    # reverses with factor e, i.e. each grain receives (1+e)/2 of it.
    v1, v2 = 1.0, -0.5
    cfg = ColumnConfig(n_grains=2, e=e, plate="none", length=1e6, cycles=1, samples_per_cycle=64)
    res = run_column(cfg, ColumnStart(positions=(0.0, 1.0), velocities=(v1, v2)))
    assert res.n_collisions == 1
    assert np.max(np.abs(res.com_velocity - 0.25)) <= 2.0 ** -52
    g_after = 2.0 * math.sqrt(2.0 * res.temperature[-1])  # T = ½⟨(v - V)²⟩ = (g/2)²/2
    assert g_after == pytest.approx(e * (v1 - v2), abs=1e-15)
    dv = 0.5 * (1.0 + e) * (v1 - v2)
    assert res.kinetic[-1] == pytest.approx(0.5 * ((v1 - dv) ** 2 + (v2 + dv) ** 2) / 2.0, rel=1e-15)


def test_energy_balance_of_a_driven_layer():
    # the plate's work equals what is dissipated (between grains and at the plate) plus the
    # change of the layer's mechanical energy, which stays bounded: over 400 cycles the
    # imbalance is below 1e-3 of the work
    res = simulate(3.2, n_grains=10, e=0.9, restitution=0.5, cycles=400, transient_cycles=20, spread=0.01)
    work = res.plate_work.sum()
    lost = res.dissipation_grains.sum() + res.dissipation_plate.sum()
    assert res.status == Status.COMPLETED and res.dissipation_grains.sum() > 0
    assert abs(work - lost) <= 1e-3 * work
    swing = np.ptp(res.kinetic + res.com_height)
    assert abs(work - lost) <= swing


# -----------------------------------------------------------------------------
# free cooling: Haff's law
# -----------------------------------------------------------------------------


def test_free_cooling_follows_haff():
    # A periodic column of N = 100 grains, e = 0.99, no plate, no gravity, homogeneous start
    # (uniform random positions, Gaussian velocities, 20 seeds averaged).  T ∝ (1 + t/t₀)^-α
    # with α within 2 % of 2, fitted after the velocity distribution has relaxed from the
    # Gaussian (t > 3 t₀; docs/layer.md: in 1-D equal-mass collisions only exchange
    # velocities, so the shape relaxes on the cooling time itself).  The gaps stay those of a
    # homogeneous gas (coefficient of variation ≈ 1): no clustering in the fit window.
    from scipy.optimize import curve_fit

    e, n = 0.99, 100
    t0 = math.sqrt(math.pi) / (1.0 - e * e)  # Haff's t₀ for Gaussian velocities, density 1
    temps, cvs = [], []
    for seed in range(20):
        cfg = ColumnConfig(n_grains=n, e=e, plate="none", length=float(n), cycles=430, samples_per_cycle=4)
        res = run_column(cfg, ColumnStart(spread=1.0, seed=seed))
        temps.append(res.temperature)
        cvs.append(res.gap_cv)
    T = np.mean(temps, axis=0)
    t = res.sample_time
    sel = (t >= 3.0 * t0) & (t <= 30.0 * t0)

    def model(t_, a, b, alpha):
        return a - alpha * np.log1p(t_ / b)

    p, _ = curve_fit(model, t[sel], np.log(T[sel]), p0=(math.log(0.5), t0, 2.0),
                     bounds=([-10.0, 1.0, 0.5], [10.0, 1e5, 4.0]))
    assert abs(p[2] - 2.0) <= 0.02 * 2.0
    assert 0.8 * t0 <= p[1] <= 1.25 * t0  # t₀ near Haff's Gaussian estimate (the shape differs)
    assert np.max(np.mean(cvs, axis=0)[sel]) <= 1.2


# -----------------------------------------------------------------------------
# the compiled loop is the Python loop
# -----------------------------------------------------------------------------


def test_compiled_loop_equals_the_python_loop():
    from dynsys.layer.records import COLLISION_FIELDS, CYCLE_FIELDS, SAMPLE_FIELDS

    cfg = ColumnConfig(n_grains=12, e=0.8, gamma=3.2, restitution=0.3, contact_time=1e-3, cycles=3,
                       transient_cycles=1, samples_per_cycle=8)
    st = ColumnStart(gap=0.05, spread=0.3, seed=3)
    a = run_column(cfg, st, record_impacts=50)
    b = run_column(cfg, st, record_impacts=50, compiled=False)
    assert a.n_collisions > 100 and a.n_collisions == b.n_collisions
    for k in SAMPLE_FIELDS + CYCLE_FIELDS + COLLISION_FIELDS + ("impact_phase", "temperature_phase"):
        assert np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True), k


# -----------------------------------------------------------------------------
# bounds and validation
# -----------------------------------------------------------------------------


def test_every_bound_ends_the_run_and_says_which():
    kw = dict(n_grains=50, e=0.9, restitution=0.5, spread=0.01)
    done = simulate(3.0, cycles=5, transient_cycles=0, **kw)
    assert done.status == Status.COMPLETED and done.bound_reached == "" and done.cycles == 5
    ev = simulate(3.0, cycles=10**4, transient_cycles=0, max_events=20_000, **kw)
    assert ev.status == Status.TIME_LIMIT and ev.bound_reached == "events" and 0 < ev.cycles < 10**4
    assert ev.config["events"] == 20_000
    sec = simulate(3.0, cycles=10**4, transient_cycles=0, max_seconds=0.05, **kw)
    assert sec.status == Status.TIME_LIMIT and sec.bound_reached == "seconds" and "max_seconds" in sec.message
    assert sec.sample_time.size > 0  # what was done is kept


@pytest.mark.parametrize("kw, name", [
    ({"n_grains": 0}, "n_grains"), ({"n_grains": 2.5}, "n_grains"), ({"e": 1.5}, "e"), ({"e": -0.1}, "e"),
    ({"lam": 0.0}, "lam"), ({"lam": float("nan")}, "lam"), ({"contact_time": -1e-5}, "contact_time"),
    ({"restitution": 2.0}, "restitution"), ({"cycles": 0}, "cycles"), ({"max_events": 0}, "max_events"),
    ({"max_seconds": -1.0}, "max_seconds"), ({"diameter": -1.0}, "diameter"), ({"phase": 7.0}, "phase"),
])
def test_bad_arguments_name_themselves(kw, name):
    args = {"n_grains": 10, "e": 0.9, **kw}
    with pytest.raises(ParameterError) as info:
        simulate(3.0, **args)
    assert info.value.argument == name and "\n" not in str(info.value)


def test_memory_is_checked_before_the_run(monkeypatch):
    monkeypatch.setenv("DYNSYS_MAX_MEMORY", "1e6")
    with pytest.raises(ParameterError, match="memory"):
        simulate(3.0, n_grains=10, e=0.9, cycles=10**5)
