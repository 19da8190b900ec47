"""The heyoka engine: round trips per flight, the variational map step, effects and drag.

References are closed forms (the 1-D map derivative of docs/model.md, the
linear-drag flight of dynsys.model.drag, the drag take-off condition solved by
bisection here) or the closed-form engine.  Tolerances say why.
"""

import math

import numpy as np
import pytest

from dynsys import ParameterError, Start, simulate
from dynsys.model.records import Status
from dynsys.engines.kernel import KernelEngine as ClosedFormEngine
from dynsys.engines.heyoka import HeyokaEngine
from dynsys.config.effects import Drag, Effects
from dynsys.engines import heyoka as hey
from dynsys.engines.protocol import get_engine
from dynsys.model.drag import linear_drag_gap, linear_drag_landing, takeoff_window
from dynsys.model.hybrid import TWO_PI, excess_acceleration, takeoff_phase

HEY = HeyokaEngine()
BAND1 = (2.0, 3.5, 4.0)
BAND2 = (4.7, 6.5, 7.0)


def wrap(d):
    d = np.mod(np.asarray(d), TWO_PI)
    return np.minimum(d, TWO_PI - d)


# -- layout --------------------------------------------------------------------


def test_registry_names_the_moved_engine():
    assert type(get_engine("heyoka")) is HeyokaEngine
    assert HeyokaEngine.__module__ == "dynsys.engines.heyoka"


# -- one round trip per flight ------------------------------------------------


@pytest.mark.parametrize("G", BAND1 + BAND2)
def test_one_propagate_per_flight(G):
    """Band-1/band-2 orbits: every flight costs one propagate_until (issue 9).

    Their departures are all early in the window (tau_e - φ >= ARM_AT_ONCE), so
    no flight needs the window-end leg; a stick is skipped in closed form.  The
    only extra trips allowed are time reductions of flights longer than
    REDUCE_EVERY (none at these Γ).
    """
    n = 400
    before = hey.round_trips()
    res = HEY.run(G, n_impacts=n, transient=100)
    assert res.ok
    assert hey.round_trips() - before <= n + 100


def test_runs_agree_with_the_closed_form_engine():
    """Impact phases equal the closed-form engine's to a few ulp per impact (stable orbits)."""
    for G in BAND1 + BAND2 + (1.05, 9.0):
        a = HEY.run(G, n_impacts=300)
        b = ClosedFormEngine().run(G, n_impacts=300)
        assert len(a.impacts) == len(b.impacts) == 300
        assert np.max(wrap(a.impacts.phase - b.impacts.phase)) < 1e-12
        assert np.array_equal(a.impacts.stuck, b.impacts.stuck)
        assert a.cycles == pytest.approx(b.cycles, abs=1e-12)


def test_late_departure_flies_to_the_window_end():
    """A departure after tau_e - ARM_AT_ONCE: its short flight is found (no missed landing)."""
    G = 4.0
    tau_s = takeoff_phase(G)
    tau_e = math.pi - tau_s
    for rest in (0.6, 0.3, 1e-3, 1e-6):
        phase = tau_e - rest
        res = HEY.run(G, n_impacts=2, start=Start(phase=phase, height=0.0, velocity=-1.0))
        ref = ClosedFormEngine().run(G, n_impacts=2, start=Start(phase=phase, height=0.0, velocity=-1.0))
        assert res.ok
        # short flights: the landing to ~ulp of the times involved
        assert abs(res.impacts.time[1] - ref.impacts.time[1]) < 1e-12


# -- the variational map step ------------------------------------------------------


def _closed_form_derivatives(G, phase, delta, w):
    """dφ'/dφ = Δ(1 - Γ sin φ)/(-w⁻) and dw⁻'/dφ (docs/model.md; w⁻(φ) = Γcosφ - Δ - Γcos(φ+Δ))."""
    a = delta * (-excess_acceleration(phase, G)) / (-w)
    b = -G * math.sin(phase) - (a - 1.0) + G * math.sin(phase + delta) * a
    return a, b


@pytest.mark.parametrize("G", BAND1 + BAND2)
def test_map_step_derivative_is_the_closed_form(G):
    """heyoka's variational derivative equals the closed form to ~1e-12 (relative to 1 + |value|).

    The closed form is evaluated at heyoka's own Δ and w⁻, so the comparison
    isolates the derivative (variational equations + impact saltation).  The
    error of either is a few ulp times the condition of the flight (Δ up to
    ~4π, |Γ| <= 7): 1e-12 leaves two orders of margin.  Sticking steps have
    derivative exactly 0 (saltation at take-off).
    """
    tau_s = takeoff_phase(G)
    n_stuck = n_inst = 0
    for phase in np.linspace(0.0, TWO_PI, 41)[:-1]:
        m = HEY.map_step(phase, G)
        assert m.ok
        if m.stuck:
            n_stuck += 1
            assert m.derivative == 0.0 and m.velocity_derivative == 0.0
            assert m.departure_phase == tau_s
            continue
        n_inst += 1
        a, b = _closed_form_derivatives(G, phase, m.flight_time, m.relative_velocity)
        assert abs(m.derivative - a) <= 1e-12 * (1.0 + abs(a))
        assert abs(m.velocity_derivative - b) <= 1e-12 * (1.0 + abs(b))
    assert n_stuck and n_inst


@pytest.mark.parametrize("G", BAND1 + BAND2 + (1.05,))
def test_map_step_equals_the_closed_form_map(G):
    """Next phase, cycles, w⁻ and flags equal the closed-form flight's (find_landing) to 1e-12."""
    try:
        from dynsys.step.flight import Flight, find_landing
    except ImportError:  # before the step package lands
        from dynsys.model.flight import Flight, find_landing
    from dynsys.model.hybrid import departs_immediately, next_takeoff_split, reduce_phase

    tau_s = takeoff_phase(G)
    for phase in np.linspace(0.0, TWO_PI, 29)[:-1]:
        m = HEY.map_step(phase, G)
        if departs_immediately(phase, G, tau_s):
            k0, dep = 0, phase
        else:
            k0, dep = next_takeoff_split(phase, G, tau_s)
        land = find_landing(Flight(G, dep), tau_s)
        k1, nxt = reduce_phase(dep + land.duration)
        assert m.cycles == k0 + k1
        assert wrap(m.phase - nxt) < 1e-12
        assert abs(m.relative_velocity - land.relative_velocity) < 1e-12 * (1 + abs(land.relative_velocity))
        assert abs(m.flight_time - land.duration) < 1e-12 * (1 + land.duration)


def test_map_step_derivative_predicts_a_perturbed_step():
    """Independent check of the derivative's meaning: φ'(φ+ε) - φ'(φ) ≈ a ε, error O(ε²)."""
    G, phase = 4.0, 0.9
    m = HEY.map_step(phase, G)
    for eps in (1e-4, 1e-5):
        mp = HEY.map_step(phase + eps, G)
        mm = HEY.map_step(phase - eps, G)
        central = ((mp.phase - mm.phase + math.pi) % TWO_PI - math.pi) / (2 * eps)
        assert abs(central - m.derivative) < 50 * eps * eps + 1e-9


def test_map_step_compiles_once():
    HEY.map_step(1.0, 4.0)
    before = hey.compile_count()
    for G in (2.0, 4.0, 7.0):
        HEY.map_step(0.5, G)
    assert hey.compile_count() == before


# -- effects: the system built from what is selected ---------------------------------


def test_no_drag_term_without_drag():
    """The paper's model compiles no drag parameter and no drag term (issue 11 item 1)."""
    sys, n_pars = hey.compiled_system(effects=Effects())
    text = " ".join(str(rhs) for _, rhs in sys)
    assert n_pars == 7
    assert "p7" not in text  # the drag coefficient would be par[7]
    sys_l, n_l = hey.compiled_system(effects=Effects(drag=Drag(law="linear", coefficient=1.0)))
    assert n_l == 8 and "p7" in " ".join(str(r) for _, r in sys_l)
    sys_q, n_q = hey.compiled_system(effects=Effects(drag=Drag(law="quadratic", coefficient=1.0)))
    assert n_q == 9 and "p8" in " ".join(str(r) for _, r in sys_q)


def test_drag_coefficients_share_one_integrator():
    """Compiled per effects *structure*: a new coefficient does not recompile."""
    HeyokaEngine(effects=Effects(drag=Drag(law="linear", coefficient=0.5))).run(4.0, n_impacts=2)
    before = hey.compile_count()
    for b in (0.1, 1.0, 3.0):
        HeyokaEngine(effects=Effects(drag=Drag(law="linear", coefficient=b))).run(4.0, n_impacts=2)
    assert hey.compile_count() == before


def test_restitution_dense_output_is_refused_with_a_clear_error():
    """r > 0 runs are integrated (below), without dense output."""
    eng = HeyokaEngine(effects=Effects(restitution=0.5))
    with pytest.raises(ParameterError, match="dense"):
        eng.run(2.0, n_impacts=3, dense=8)


def test_simulate_takes_effects():
    eff = Effects(drag=Drag(law="linear", coefficient=1.0))
    res = simulate(4.0, n_impacts=5, effects=eff)
    assert res.ok and res.engine == "heyoka"
    with pytest.raises(ParameterError):
        simulate(4.0, n_impacts=5, effects=eff, engine="closed-form")


# -- drag ------------------------------------------------------------------------


def _beta(b_per_s, f_hz=20.0):
    return b_per_s / (2 * math.pi * f_hz)


def _bisect_root(f, a, b):
    fa = f(a)
    for _ in range(200):
        m = 0.5 * (a + b)
        if m in (a, b):
            break
        if (f(m) > 0) == (fa > 0):
            a, fa = m, f(m)
        else:
            b = m
    return 0.5 * (a + b)


@pytest.mark.parametrize("law, coef", [("linear", 0.05), ("linear", 0.5), ("quadratic", 0.01)])
def test_drag_takeoff_window_solves_the_contact_condition(law, coef):
    """tau_s, tau_e are the roots of Γ sin τ - 1 - D(Γ cos τ) (Eq. (1) with drag), found here by bisection."""
    G = 4.0

    def E(t):
        u = G * math.cos(t)
        return G * math.sin(t) - 1 - (coef * u if law == "linear" else coef * abs(u) * u)

    ts, te = takeoff_window(G, law, coef)
    assert abs(ts - _bisect_root(E, 0.0, math.pi / 2)) < 1e-14
    assert abs(te - _bisect_root(E, math.pi / 2, 1.5 * math.pi)) < 1e-14


@pytest.mark.parametrize("G, b", [(2.0, 0.8), (4.0, 0.8), (4.0, 8.0), (7.0, 0.8)])
def test_linear_drag_landing_matches_the_closed_form(G, b):
    """Every flight of a linear-drag run lands where the exponential flight does, to <= 1e-12 rad.

    The closed form (dynsys.model.drag.linear_drag_gap) is solved independently
    (grid + bisection + Newton) from each recorded departure.
    """
    eff = Effects(drag=Drag(law="linear", coefficient=b))
    eng = HeyokaEngine(effects=eff)
    beta = eng.drag_coefficient
    assert beta == pytest.approx(_beta(b))
    res = eng.run(G, n_impacts=30, transient=5)
    assert res.ok
    rec = res.impacts
    worst = 0.0
    for i in range(1, len(rec)):
        dep = rec.takeoff_phase[i - 1]
        s_ref = linear_drag_landing(G, dep, beta)
        worst = max(worst, abs(rec.flight_duration[i] - s_ref))
        # and the landing velocity of the closed form
        _, w_ref = linear_drag_gap(s_ref, G, dep, beta)
        assert abs(rec.v_rel[i] - w_ref) < 1e-11 * (1 + abs(w_ref))
    assert worst < 1e-12
    # stuck impacts take off at the drag window's tau_s
    ts, _ = takeoff_window(G, "linear", beta)
    stuck = rec.stuck & ~np.isnan(rec.takeoff_phase)
    if stuck.any():
        assert np.max(np.abs(rec.takeoff_phase[stuck] - ts)) < 1e-15


@pytest.mark.parametrize("law", ["linear", "quadratic"])
def test_drag_to_zero_converges_to_the_paper_model_at_rate_one(law):
    """|φ'(c) - φ'(0)| ∝ c as the drag coefficient c → 0 (first order in c).

    One map step from a fixed impact (Γ = 4, band 1); successive ratios of the
    deviation for c/10 steps must be 10 to within 5 % (second-order terms are
    c² ~ 1e-6 relative at the largest c).
    """
    G, phase = 4.0, 0.8
    ref = HEY.map_step(phase, G)
    devs = []
    for c in (1e-1, 1e-2, 1e-3):
        eng = HeyokaEngine(effects=Effects(drag=Drag(law=law, coefficient=c if law == "linear" else c * 100)))
        m = eng.map_step(phase, G)
        devs.append(abs((m.phase - ref.phase + math.pi) % TWO_PI - math.pi))
    r1, r2 = devs[0] / devs[1], devs[1] / devs[2]
    assert 9.5 < r1 < 10.5 and 9.5 < r2 < 10.5


def test_drag_map_step_derivative_matches_perturbation():
    """With drag (no closed form for the derivative) the variational derivative predicts a perturbed step."""
    eng = HeyokaEngine(effects=Effects(drag=Drag(law="quadratic", coefficient=1.0)))
    G, phase, eps = 4.0, 0.9, 1e-5
    m = eng.map_step(phase, G)
    mp, mm = eng.map_step(phase + eps, G), eng.map_step(phase - eps, G)
    central = ((mp.phase - mm.phase + math.pi) % TWO_PI - math.pi) / (2 * eps)
    assert abs(central - m.derivative) < 1e-7 * (1 + abs(m.derivative))
    cw = (mp.relative_velocity - mm.relative_velocity) / (2 * eps)
    assert abs(cw - m.velocity_derivative) < 1e-7 * (1 + abs(m.velocity_derivative))


@pytest.mark.parametrize("G", [3.5, 4.0, 4.5])
def test_newton_on_heyoka_map_finds_the_period_one_orbit(G):
    """Newton with heyoka's variational derivative converges to the closed-form orbit.

    The period-1 orbit (flight 2π, instantaneous collisions) has cos φ* = π/Γ and
    multiplier 1 - sqrt(Γ² - π²) (docs/orbits.md); both to <= 1e-12.
    """
    phi = math.acos(math.pi / G) + 0.05
    for _ in range(30):  # bounded Newton
        m = HEY.map_step(phi, G)
        g = (m.phase + TWO_PI * (m.cycles - 1) - phi + math.pi) % TWO_PI - math.pi
        step = g / (m.derivative - 1.0)
        phi -= step
        if abs(step) < 1e-15:
            break
    assert abs(phi - math.acos(math.pi / G)) < 1e-12
    m = HEY.map_step(phi, G)
    assert abs(m.derivative - (1.0 - math.sqrt(G * G - math.pi**2))) < 1e-12


@pytest.mark.parametrize("b", [6.28, 250.0])
@pytest.mark.parametrize("G", [1.6, 4.0])
def test_linear_drag_landing_from_every_departure_in_the_window(G, b):
    """Departures across the whole drag window (early: armed at once; late: masked to
    tau_e) land where the exponential flight does, to 1e-12 rad, even for strong drag
    (β up to 2), where the arm-at-once bound measured in vacuum is most stretched."""
    eng = HeyokaEngine(effects=Effects(drag=Drag(law="linear", coefficient=b)))
    beta = eng.drag_coefficient
    ws, we = takeoff_window(G, "linear", beta)
    for u in np.linspace(0.0, 1.0, 25)[:-1]:
        ph = ws + u * (we - ws)
        m = eng.map_step(ph, G)
        assert m.ok and not m.stuck
        assert abs(m.flight_time - linear_drag_landing(G, ph, beta, n_grid=20000)) < 1e-12


def test_window_rule_is_the_paper_impact_law_in_vacuum():
    """departs_in_window on the vacuum window is departs_immediately (edges within WINDOW_EDGE_TOL included)."""
    from dynsys.model.hybrid import WINDOW_EDGE_TOL, departs_immediately

    rng = np.random.default_rng(3)
    for G in (1.0 + 1e-9, 1.5, 4.0, 9.0):
        ts = takeoff_phase(G)
        te = math.pi - ts
        edges = [e + d for e in (ts, te, ts + TWO_PI) for d in (-2e-13, -WINDOW_EDGE_TOL, 0.0, WINDOW_EDGE_TOL, 2e-13)]
        for ph in list(rng.uniform(-10, 10, 300)) + edges:
            assert hey.departs_in_window(ph, ts, te) == departs_immediately(ph, G, ts)


@pytest.mark.parametrize("G", [2.0, 4.0, 4.7])
def test_dense_output_covers_sticks_with_gap_zero(G):
    """Dense samples: the same uniform grid as the closed-form engine, sticks sampled at
    gap 0 (they are not integrated), flights equal to the closed-form gap to 1e-12 g/ω²."""
    a = HEY.run(G, n_impacts=20, transient=5, dense=64).trajectory
    b = ClosedFormEngine().run(G, n_impacts=20, transient=5, dense=64).trajectory
    assert np.array_equal(a.time, b.time)
    assert np.max(np.abs(a.gap - b.gap)) < 1e-12
    assert np.max(np.abs(a.ball_velocity - b.ball_velocity)) < 1e-12


def test_a_custom_impact_law_takes_the_general_path_with_the_same_result():
    """A law passed as a plain callable (the general, non-inlined path) gives the inlined
    default's impacts (to the ulp of the frame time: the general path reduces every departure)."""
    from dynsys.model.hybrid import Mode, departs_immediately

    def law(ph, g, ts):
        return Mode.DEPART if departs_immediately(ph, g, ts) else Mode.STUCK

    for G in (2.0, 4.0, 7.0):
        a = HEY.run(G, n_impacts=200, impact_law=law)
        b = HEY.run(G, n_impacts=200)
        assert np.array_equal(a.impacts.stuck, b.impacts.stuck)
        assert np.max(np.abs(a.impacts.time - b.impacts.time)) < 1e-12


# -- restitution r > 0 (issue 11): every flight and hop a heyoka flight, the one chatter rule ----------


def _r_engine(r, drag=None, **kw):
    return HeyokaEngine(effects=Effects(restitution=r, drag=drag), **kw)


def _kernel_run(G, r, n, **kw):
    """The kernel engine's run with restitution r (the closed-form flights and the same chatter rule)."""
    from dynsys.config.effects import Effects

    return ClosedFormEngine(effects=Effects(restitution=r)).run(G, n_impacts=n, **kw)


def _assert_chatters_agree(a, b):
    """Same chatters (index, exact hops, take-off); accumulation phases within the rule's bound.

    The two sides' accumulation phases are each within their error bound (C2) of
    the true one, so they differ by at most the sum of the bounds (plus the
    1e-12 rad of the exact hops that precede them).
    """
    assert len(a.chatters) == len(b.chatters)
    for ca, cb in zip(a.chatters, b.chatters):
        assert ca["index"] == cb["index"] and ca["hops"] == cb["hops"]
        assert ca["error_bound"] <= 1e-12
        assert abs(ca["accumulation_phase"] - cb["accumulation_phase"]) <= ca["error_bound"] + cb["error_bound"] + 1e-12
        assert ca["takeoff_phase"] == pytest.approx(cb["takeoff_phase"], abs=1e-12)


@pytest.mark.parametrize("G", [1.4, 2.0])
def test_restitution_runs_agree_with_the_kernel_impact_by_impact(G):
    """r = 0.5 from rest: heyoka's impacts (exact hops included) equal the kernel engine's to
    <= 1e-12 rad, over chattering and non-chattering stretches (Γ = 1.4 and 2 chatter
    every few impacts; both attract, so rounding differences do not grow)."""
    a = _r_engine(0.5).run(G, n_impacts=300)
    b = _kernel_run(G, 0.5, 300)
    assert a.ok and b.status == Status.COMPLETED and a.bound_reached == ""
    assert len(a.impacts) == len(b.impacts) == 300
    assert np.max(np.abs(a.impacts.time - b.impacts.time)) <= 1e-12
    assert np.max(np.abs(a.impacts.v_rel - b.impacts.v_rel)) <= 1e-12
    assert a.impacts.letters == b.impacts.letters and "c" in a.impacts.letters
    assert len(a.chatters) >= 5  # the runs do chatter (else the test would not test the rule)
    _assert_chatters_agree(a, b)
    # the impact ending a chatter sticks, and its take-off is the chatter's
    for ch in a.chatters:
        j = ch["index"] + ch["hops"]
        if j < 300:
            assert a.impacts.stuck[j]
            assert a.impacts.takeoff_time[j] == pytest.approx(ch["takeoff_phase"], abs=1e-12)


@pytest.mark.parametrize("G", [1.4, 2.0])
def test_restitution_099_chatter_is_bounded_and_agrees_hop_by_hop(G):
    """r = 0.99, a slow impact outside the window: ~1400-1500 exact hops, then the jump
    (bound <= 1e-12 rad), the stick and the take-off; every hop equals the kernel's to
    <= 1e-12 rad, through the take-off and the flight after it (the motion is chaotic
    afterwards, so later impacts are compared one step at a time, below)."""
    s = Start(phase=4.0, height=0.0, velocity=-0.01)
    b = _kernel_run(G, 0.99, 2000, start=s)
    a = _r_engine(0.99).run(G, n_impacts=2000, start=s)
    assert a.ok and len(a.chatters) >= 1
    first = a.chatters[0]
    assert first["index"] == 0 and first["hops"] > 1000
    j = first["hops"] + 2  # the chatter's hops, the flight from the take-off, the next one
    assert np.max(np.abs(a.impacts.time[:j] - b.impacts.time[:j])) <= 1e-12
    ca, cb = a.chatters[0], b.chatters[0]
    assert ca["hops"] == cb["hops"] and ca["error_bound"] <= 1e-12
    assert abs(ca["accumulation_phase"] - cb["accumulation_phase"]) <= ca["error_bound"] + cb["error_bound"] + 1e-12


def test_restitution_099_one_step_agreement_in_the_chaotic_regime():
    """Γ = 2, r = 0.99 is chaotic (rounding grows ~10x per impact), so the runs are compared
    one map step at a time: heyoka started at each of the kernel's impacts lands at the
    kernel's next impact to 1e-12 rad per plate cycle of flight: flights here last up to
    ~170 rad (27 cycles, |w⁻| up to 75 g/ω), and both sides' rounding grows with the
    flight (measured worst 1.7e-13 rad per cycle, 2.1e-12 rad on a 152 rad flight)."""
    G, r = 2.0, 0.99
    b = _kernel_run(G, r, 201, max_cycles=1e5).impacts
    eng = _r_engine(r)
    for i in range(200):
        a = eng.run(G, n_impacts=2, start=Start(phase=float(b.phase[i]), height=0.0, velocity=float(b.v_rel[i])),
                    max_cycles=1e4)
        assert a.ok
        da = a.impacts.time[1] - a.impacts.time[0]
        db = b.time[i + 1] - b.time[i]
        assert abs(da - db) <= 1e-12 * max(1.0, db / TWO_PI)
        assert abs(a.impacts.v_rel[1] - b.v_rel[i + 1]) <= 1e-12 * max(1.0, abs(b.v_rel[i + 1]))


def test_restitution_tiny_r_converges_to_the_paper_model_at_rate_one():
    """r -> 0: the runs approach the r = 0 model's (the kernel's) linearly in r.

    At Γ = 1.4, 2 the impacts that chatter jump at once (C1 gives an accumulation
    O(r) after the impact, bound O(r²)), so the impacts coincide; at Γ = 3.5 (a
    band-1 orbit with instantaneous collisions) the rebound r|w⁻| shifts each
    landing by O(r): the error falls 100x per 100x in r."""
    ref = {G: ClosedFormEngine().run(G, n_impacts=300) for G in (1.4, 2.0, 3.5)}
    for G in (1.4, 2.0):
        a = _r_engine(1e-12).run(G, n_impacts=300)
        assert a.ok
        assert np.max(np.abs(a.impacts.time - ref[G].impacts.time)) <= 1e-12
        assert np.array_equal(a.impacts.stuck, ref[G].impacts.stuck)
    errs = []
    for r in (1e-8, 1e-10, 1e-12):
        a = _r_engine(r).run(3.5, n_impacts=300)
        errs.append(np.max(np.abs(a.impacts.time - ref[3.5].impacts.time)))
    assert errs[2] <= 1e-10
    for e0, e1 in zip(errs, errs[1:]):
        assert 50.0 < e0 / e1 < 200.0


def test_restitution_chatter_bound_is_reached_honestly():
    """A chatter needing more than max_chatter exact hops ends the run FAILED, says why."""
    s = Start(phase=4.0, height=0.0, velocity=-0.01)
    a = _r_engine(0.99, max_chatter=50).run(1.4, n_impacts=2000, start=s)
    assert a.status == Status.FAILED and a.bound_reached == "chatter"
    assert "50 exact hops" in a.message
    assert len(a.impacts) == 51  # the impact and the 50 hops computed


def test_restitution_cycle_bound_is_reached_honestly():
    a = _r_engine(0.5).run(2.0, n_impacts=10_000, max_cycles=20.0)
    assert a.status == Status.TIME_LIMIT and a.bound_reached == "cycles"
    assert a.cycles == 20.0 and "20" in a.message and len(a.impacts) < 10_000


@pytest.mark.parametrize("law", ["linear", "quadratic"])
def test_restitution_with_drag_converges_to_the_drag_free_run(law):
    """Restitution + drag (no closed form): as the coefficient -> 0 the run converges to
    the drag-free r > 0 run at rate one (error ∝ coefficient, 10x per decade), with the
    same chatters, every one jumped with bound <= 1e-12 rad."""
    G, r = 1.4, 0.5
    free = _r_engine(r).run(G, n_impacts=60)
    errs = []
    for cf in (1e-3, 1e-4, 1e-5):
        a = _r_engine(r, Drag(law=law, coefficient=cf)).run(G, n_impacts=60)
        assert a.ok and len(a.chatters) == len(free.chatters) >= 3
        assert all(ch["error_bound"] <= 1e-12 for ch in a.chatters)
        assert a.engine == "heyoka"
        errs.append(np.max(np.abs(a.impacts.time[:40] - free.impacts.time[:40])))
    for e0, e1 in zip(errs, errs[1:]):
        assert 8.0 < e0 / e1 < 12.5


def test_drag_acceleration_bounds_hold():
    """contact_acceleration_range (the chatter rule's bound with drag) brackets the relative
    acceleration Γ sin τ - 1 - D(Γ cos τ + w) sampled over the interval and velocities."""
    from dynsys.model.drag import contact_acceleration_range

    G = 2.0
    for law, cf in (("linear", 0.05), ("quadratic", 0.05)):
        for t0, L, wm in ((4.0, 0.3, 0.01), (1.0, 2.5, 0.2), (5.9, 0.8, 0.0)):
            lo, hi = contact_acceleration_range(t0, L, wm, G, law, cf)
            t, w = np.meshgrid(np.linspace(t0, t0 + L, 801), np.linspace(-wm, wm, 21))
            v = G * np.cos(t) + w
            d = cf * v if law == "linear" else cf * np.abs(v) * v
            a = G * np.sin(t) - 1.0 - d
            assert lo <= a.min() + 1e-15 and a.max() <= hi + 1e-15
            # the linear law's range is exact: the samples come within the grid's resolution
            if law == "linear":
                assert a.min() - lo < 1e-4 and hi - a.max() < 1e-4


def test_engine_choice_for_restitution_and_drag():
    """The model picks the engine: the kernel's r > 0 map where a closed form is exact,
    heyoka where none is (restitution + drag)."""
    from dynsys.engines.protocol import default_engine_name

    assert default_engine_name(Effects(restitution=0.5)) == "kernel"
    both = Effects(restitution=0.5, drag=Drag(law="linear", coefficient=0.1))
    assert default_engine_name(both) == "heyoka"
    eng = get_engine(default_engine_name(both), effects=both)
    assert isinstance(eng, HeyokaEngine) and eng.impact_law.restitution == 0.5
    res = simulate(2.0, n_impacts=50, effects=both)
    assert res.ok and res.engine == "heyoka" and len(res.chatters) >= 1


@pytest.mark.parametrize("r", [0.0, 0.5])
def test_quadratic_drag_apex_inside_the_disarmed_leg(r):
    """Γ = 1.2: a take-off late in the window but before π/2 flies disarmed to tau_e, and the
    ball's apex (v = 0, where quadratic drag flips sign: heyoka's apex event) falls inside
    that leg.  The run and the map step go through it (they used to stop with the apex
    outcome); the landing equals scipy's DOP853 at rtol 1e-12 to 1e-9 rad (scipy's error)."""
    from scipy.integrate import solve_ivp

    G, ph, kq = 1.2, 1.5, 0.41
    eng = HeyokaEngine(effects=Effects(restitution=r, drag=Drag(law="quadratic", coefficient=kq)))
    res = eng.run(G, n_impacts=3, start=Start(phase=ph))
    assert res.ok, res.message
    kappa = eng.drag_coefficient

    def f(t, y):  # absolute ball height y and velocity v
        return [y[1], -1.0 - kappa * abs(y[1]) * y[1]]

    def gap(t, y):
        return y[0] - G * math.sin(t)

    gap.terminal, gap.direction = True, -1
    sol = solve_ivp(f, (ph, ph + 20.0), [G * math.sin(ph), G * math.cos(ph)], method="DOP853", rtol=1e-12,
                    atol=1e-14, events=gap, first_step=1e-3)
    t_land = sol.t_events[0][-1] if sol.t_events[0][0] - ph < 1e-6 else sol.t_events[0][0]
    assert res.impacts.time[0] == pytest.approx(t_land, abs=1e-9)
    step = HeyokaEngine(effects=Effects(drag=Drag(law="quadratic", coefficient=kq))).map_step(ph, G)
    assert step.ok and step.phase == pytest.approx(t_land % TWO_PI, abs=1e-9)



# -- the r > 0 2-D map on heyoka: map_step with the variational 2×2 Jacobian ----------------------


@pytest.mark.parametrize("G,r", [(1.4, 0.5), (2.0, 0.5), (3.5, 0.5), (2.0, 0.9), (1.2, 0.7)])
def test_restitution_map_step_is_the_closed_form_step(G, r):
    """heyoka's r > 0 map step (variational flight; hops and chatter by the one rule) equals
    the kernel's (closed-form flight, closed-form Jacobian of dynsys.step.kernel) at
    every impact of a 200-impact run: same letter, cycles, stick and hops; phase and w⁻
    to 1e-12 (relative above 1 g/ω), the four Jacobian entries and the two r-derivatives
    to 1e-12 relative (measured worst 5e-14)."""
    from dynsys.config.effects import Effects

    eng = _r_engine(r)
    kern = ClosedFormEngine(effects=Effects(restitution=r))
    b = kern.run(G, n_impacts=200, max_cycles=1e5).impacts
    seen = set()
    for ph, w, kind in zip(b.phase, b.v_rel, b.letters):
        if kind == "c":
            continue  # an exact hop inside a chatter: not a state of the map
        k = kern.map_step(ph, G, relative_velocity=w)
        hs = eng.map_step(ph, G, relative_velocity=w)
        assert hs.ok and k.ok
        seen.add(k.kind)
        assert hs.kind == k.kind and hs.stuck == k.stuck and hs.cycles == k.cycles and hs.hops == k.hops
        assert abs(wrap(hs.phase - k.phase)) <= 1e-12
        assert abs(hs.relative_velocity - k.relative_velocity) <= 1e-12 * max(1.0, abs(k.relative_velocity))
        assert hs.stick_time == pytest.approx(k.stick_time, abs=1e-12)
        for x, y in ((hs.derivative, k.derivative), (hs.derivative_w, k.derivative_w),
                     (hs.velocity_derivative, k.velocity_derivative),
                     (hs.velocity_derivative_w, k.velocity_derivative_w),
                     (hs.derivative_r, k.derivative_r), (hs.velocity_derivative_r, k.velocity_derivative_r)):
            assert abs(x - y) <= 1e-12 * max(1.0, abs(y))
    assert seen & {"I", "C"}


def test_heyoka_2d_map_finds_the_closed_form_period_one_orbit():
    """Newton on heyoka's 2-D map (solve_orbit with engine=heyoka) from a perturbed guess
    finds the closed-form orbit with one impact per cycle (Γ cos φ = π(1-r)/(1+r)) to
    1e-12, with the closed-form trace 1 + r² - Γ sin φ (1+r)² and det r² of its Jacobian."""
    from dynsys.orbits.closed_forms import period_n_orbit
    from dynsys.orbits.returnmap import solve_orbit

    for G, r in ((1.3, 0.5), (1.9, 0.3)):
        cf = period_n_orbit(G, r, 1)
        assert cf["genuine"]
        o = solve_orbit(G, cf["phase"] + 0.01, 1, 1, relative_velocity=cf["w_minus"] * 1.01, engine=_r_engine(r))
        assert o.converged and o.signature == "1T:I" and o.engine == "heyoka"
        assert o.phases[0] == pytest.approx(cf["phase"], abs=1e-12)
        assert o.relative_velocities[0] == pytest.approx(cf["w_minus"], abs=1e-12)
        assert np.trace(o.jacobian) == pytest.approx(cf["trace"], abs=1e-12)
        assert np.linalg.det(o.jacobian) == pytest.approx(cf["det"], abs=1e-12)


def test_linear_drag_step_jacobian_obeys_liouville():
    """With linear drag the flow contracts phase volume by e^{-βΔ} (divergence -β), so an
    instantaneous step's Jacobian has det J = r² (w⁻_i / w⁻_{i+1}) e^{-βΔ} exactly (the
    vacuum relation of docs/restitution.md times the contraction; derivation in
    docs/engine-heyoka.md).  Checked to 1e-12 relative along a run, and on the period-1
    orbit (w⁻ equal: det = r² e^{-2πβ})."""
    from dynsys.orbits.closed_forms import period_n_orbit
    from dynsys.orbits.returnmap import solve_orbit

    G, r = 2.0, 0.5
    for b in (0.777, 8.0):
        eng = _r_engine(r, Drag(law="linear", coefficient=b))
        beta = eng.drag_coefficient
        run = eng.run(G, n_impacts=120)
        n_i = 0
        for ph, w in zip(run.impacts.phase, run.impacts.v_rel):
            st = eng.map_step(ph, G, relative_velocity=w)
            assert st.ok
            if st.stuck:
                continue
            n_i += 1
            det = np.linalg.det(st.jacobian)
            ref = r * r * (w / st.relative_velocity) * math.exp(-beta * st.flight_time)
            assert det == pytest.approx(ref, rel=1e-12)
        assert n_i >= 30
        cf = period_n_orbit(1.3, r, 1)
        o = solve_orbit(1.3, cf["phase"], 1, 1, relative_velocity=cf["w_minus"], engine=eng)
        assert o.converged
        assert np.linalg.det(o.jacobian) == pytest.approx(r * r * math.exp(-beta * TWO_PI), rel=1e-12)


def test_find_orbit_with_restitution_and_drag_runs_on_heyoka_and_converges_to_drag_free():
    """find_orbit(effects=restitution + drag) is routed to the 2-D map on heyoka; as the drag
    coefficient falls 100x, the orbit's phases approach the drag-free (kernel) orbit's
    100x (rate one), with the same pattern."""
    from dynsys.orbits.returnmap import find_orbit

    G, r = 2.0, 0.5
    free = find_orbit(G, effects=Effects(restitution=r))
    assert free.converged and free.engine == "kernel"
    errs = []
    for b in (1e-3, 1e-5):
        o = find_orbit(G, effects=Effects(restitution=r, drag=Drag(law="linear", coefficient=b)))
        assert o.converged and o.engine == "heyoka" and o.signature == free.signature
        errs.append(np.max(np.abs(o.phases - free.phases)))
    assert 50.0 < errs[0] / errs[1] < 200.0


def test_restitution_grazing_inside_the_window():
    """Hard case: a flight tangent to the plate inside the window (w⁻ = 0 there: w⁺ = 0 and
    the ball goes on along the same parabola).  heyoka does not report the double root
    (its gap does not change sign), so its first impact is the next genuine one, that of
    the flight from contact at the tangency (closed-form kernel run, r = 0 from rest
    there); 1e-7 rad is the √ε resolution of a double root in the start state."""
    from dynsys.step.flight import Flight

    G, r, phi_l = 3.0, 0.5, 1.2
    fl = Flight(G, phi_l)
    t0 = phi_l - 0.5
    start = Start(phase=t0, height=fl.gap(t0 - phi_l), velocity=fl.gap_rate(t0 - phi_l))
    a = _r_engine(r).run(G, n_impacts=5, start=start)
    ref = ClosedFormEngine().run(G, n_impacts=1, start=Start(phase=phi_l))
    assert a.ok and len(a.impacts) == 5
    assert abs(a.impacts.time[0] - ref.impacts.time[0]) < 1e-7


def test_a_dense_trajectory_too_large_for_memory_is_refused_naming_dense(monkeypatch):
    # fuzz api #642 of seed 4711: simulate(17.9961, n_impacts=3766, engine='heyoka', dense=2985,
    # max_seconds=5.48) grew to 2.4 GB (the limit was 750 MB) and ran 16 s: nothing counted dense points
    monkeypatch.setenv("DYNSYS_MAX_MEMORY", "7.5e8")
    with pytest.raises(ParameterError, match="dense=2985") as exc:
        simulate(17.9961, n_impacts=3766, engine="heyoka", dense=2985, max_seconds=5.48)
    assert "\n" not in str(exc.value)


def test_a_dense_run_keeps_its_budget_trajectory_included():
    # every flight's continuous output was held and the whole grid sampled after the budget had run
    # out (here 1.5 s became 7.6 s and 1.6 GB); now each flight is sampled as it ends (1.3 s, 0.35 GB)
    # and the run stops early enough to assemble the trajectory inside the budget
    import time

    t0 = time.monotonic()
    r = simulate(17.9961, n_impacts=600, engine="heyoka", dense=8000, max_seconds=1.5)
    wall = time.monotonic() - t0
    assert r.status == Status.TIME_LIMIT and r.trajectory is not None
    assert r.trajectory.time[-1] <= 2 * np.pi * (r.cycles + 1) + r.trajectory.time[0]
    assert wall < 1.5 + 2.0, wall  # the heyoka compile is cached by the suite's earlier runs
