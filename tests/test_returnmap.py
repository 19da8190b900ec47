"""Tests of dynsys.orbits.returnmap: the impact map, periodic orbits, multipliers.

Oracles: the heyoka engine vs the closed-form map (independent flight solvers),
central finite differences of the map, the closed forms of the flight-locked
orbit (λ = 1 - sqrt(Γ² - n²π²)) and of the period-2n branch born at its flip
(:func:`flip_branch`, derived in docs/orbits.md), and the grazing condition
sqrt(Γ²-1) + arcsin(1/Γ) = 3π/2 solved here with brentq.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

import dynsys
from dynsys import ParameterError, Start
from dynsys.engines.kernel import KernelEngine as ClosedFormEngine
from dynsys.model.hybrid import TWO_PI, departs_immediately, takeoff_phase
from dynsys.orbits.returnmap import (
    OrbitStatus,
    continue_orbit,
    find_orbit,
    flight_locked_orbit,
    flip_branch,
    impact_map,
    iterate_map,
    map_jacobian,
    solve_orbit,
)

PI = math.pi


def wrap(d):
    return (d + PI) % TWO_PI - PI


def gamma_c(n):
    return math.sqrt((n * PI) ** 2 + 1)


def gamma_flip(n):
    return math.sqrt((n * PI) ** 2 + 4)


def gamma_grazing(k=1):
    # sqrt(Γ²-1) + arcsin(1/Γ) = (k + 1/2)π, independent of the library
    return brentq(lambda g: math.sqrt(g * g - 1) + math.asin(1 / g) - (k + 0.5) * PI, 1.5, 20.0, xtol=1e-15)


def window_phase(gamma, u):
    """A phase inside the take-off window, u in (0, 1)."""
    ts = takeoff_phase(gamma)
    return ts + u * (PI - 2 * ts)


# -----------------------------------------------------------------------------
# the impact map
# -----------------------------------------------------------------------------


@settings(max_examples=25, deadline=None)
@given(gamma=st.floats(1.05, 11.0), phase=st.floats(0.0, TWO_PI, exclude_max=True))
def test_impact_map_heyoka_matches_closed_form(gamma, phase):
    a = impact_map(phase, gamma)
    b = impact_map(phase, gamma, engine="heyoka")
    assert a.ok and b.ok
    assert a.stuck == b.stuck and a.cycles == b.cycles
    # two independent flight solvers (Taylor integration vs bracketing of the
    # closed-form gap): agreement to ~1e-13 rad, limited by event location near
    # shallow landings; 1e-10 leaves room for landings with |w⁻| ~ 1e-3
    assert abs(wrap(a.phase - b.phase)) < 1e-10
    assert a.relative_velocity == pytest.approx(b.relative_velocity, abs=1e-9)
    assert a.flight_time == pytest.approx(b.flight_time, abs=1e-10)


def test_impact_map_matches_closed_form_engine_bookkeeping():
    # the map's cycles / stick time / departure equal the engine's records
    for gamma, phase in [(2.0, 4.0), (3.5, 0.9), (4.3, 2.9), (7.3, 0.2), (9.9, 1.0)]:
        st_ = impact_map(phase, gamma)
        rec = ClosedFormEngine().run(gamma, n_impacts=2, start=Start(phase=phase, height=0.0, velocity=-1.0)).impacts
        assert rec.phase[0] == pytest.approx(phase, abs=1e-15)
        assert st_.phase == rec.phase[1]
        assert st_.cycles == rec.cycle[1] - rec.cycle[0]
        assert st_.stuck == bool(rec.stuck[0])
        assert st_.stick_time == pytest.approx(rec.stick_duration[0], abs=1e-14)
        assert st_.flight_time == pytest.approx(rec.flight_duration[1], abs=1e-13)


@settings(max_examples=40, deadline=None)
@given(gamma=st.floats(1.2, 11.0), u=st.floats(0.02, 0.98))
def test_map_derivatives_match_finite_differences(gamma, u):
    phase = window_phase(gamma, u)
    s0 = impact_map(phase, gamma)
    h = 1e-6
    sp, sm = impact_map(phase + h, gamma), impact_map(phase - h, gamma)
    if not (sp.stuck == sm.stuck == s0.stuck == False) or sp.cycles != sm.cycles:  # noqa: E712
        return  # the stencil straddles a window edge or a cycle boundary
    # skip stencils near a grazing landing (the map is singular there)
    if abs(s0.relative_velocity) < 1e-2:
        return
    fd = wrap(sp.phase - sm.phase) / (2 * h)
    fdw = (sp.relative_velocity - sm.relative_velocity) / (2 * h)
    # central difference: truncation h² f''' / 6 plus rounding 1e-16/h ~ 1e-10;
    # relative 1e-5 covers |f'''| up to ~10 relative to |f'|
    assert s0.derivative == pytest.approx(fd, rel=1e-5, abs=1e-7)
    assert s0.velocity_derivative == pytest.approx(fdw, rel=1e-5, abs=1e-7)


@settings(max_examples=20, deadline=None)
@given(gamma=st.floats(1.2, 11.0), phase=st.floats(0.0, TWO_PI, exclude_max=True))
def test_sticking_resets_the_phase(gamma, phase):
    # after a sticking collision the next phase does not depend on the input phase
    if departs_immediately(phase, gamma):
        return
    s = impact_map(phase, gamma)
    assert s.stuck and s.derivative == 0.0 and s.velocity_derivative == 0.0
    ref = impact_map(PI, gamma)  # π is outside the window for every Γ > 1
    assert s.phase == ref.phase
    assert s.departure_phase == takeoff_phase(gamma)


def test_map_jacobian_eigenvalues():
    steps = iterate_map(0.5, 3.5, 3)
    J = map_jacobian(steps)
    ev = sorted(np.linalg.eigvals(J), key=abs)
    assert ev[0] == pytest.approx(0.0, abs=1e-15)
    assert ev[1] == pytest.approx(math.prod(s.derivative for s in steps), rel=1e-14)


def test_bad_input():
    with pytest.raises(ParameterError, match="gamma"):
        impact_map(0.3, 1.0)
    with pytest.raises(ParameterError, match="phase"):
        impact_map(float("nan"), 2.0)
    with pytest.raises(ParameterError, match="engine"):
        impact_map(0.3, 2.0, engine="rk4")
    with pytest.raises(ParameterError, match="max_period"):
        find_orbit(2.0, max_period=0)
    with pytest.raises(ParameterError, match="period"):
        solve_orbit(2.0, 0.3, 0, 1)


# -----------------------------------------------------------------------------
# closed forms
# -----------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 3])
@pytest.mark.parametrize("frac", [0.05, 0.5, 0.95, 1.5])
def test_flight_locked_orbit_matches_closed_form(n, frac):
    # frac < 1: between Γcn and the flip (stable); 1.5: past the flip (unstable)
    gamma = gamma_c(n) + frac * (gamma_flip(n) - gamma_c(n))
    cf = flight_locked_orbit(gamma, n)
    orb = solve_orbit(gamma, cf["phase"] + 0.05, n, 1)
    assert orb.converged and orb.pattern == "I" and orb.period == n
    # phases / velocities to a few ulps of 2π; λ = 1 - sqrt(Γ²-n²π²) is O(1)
    # and the map derivative is exact to ~1e-15 relative
    assert orb.phases[0] == pytest.approx(cf["phase"], abs=1e-13)
    assert orb.impacts.v_rel[0] == pytest.approx(cf["relative_velocity"], abs=1e-12)
    assert orb.multiplier == pytest.approx(cf["multiplier"], abs=1e-12)
    assert orb.residual <= 1e-12
    assert orb.stable == (frac < 1)


@pytest.mark.parametrize("n", [1, 2])
@pytest.mark.parametrize("delta", [0.05, 0.15, 0.28])  # below the onsets of sticking (0.60, 0.31)
def test_flip_branch_closed_form(n, delta):
    cf = flip_branch(delta, n)
    orb = solve_orbit(cf["gamma"], cf["phases"][0] + 1e-3, 2 * n, 2)
    assert orb.converged and orb.pattern == "II" and orb.period == 2 * n
    # the canonical rotation starts at the smaller phase, like the closed form
    np.testing.assert_allclose(orb.phases, cf["phases"], atol=1e-12)
    np.testing.assert_allclose(orb.impacts.v_rel, cf["relative_velocities"], atol=1e-11)
    assert orb.multiplier == pytest.approx(cf["multiplier"], abs=1e-11)


def test_flip_branch_tends_to_flip_point():
    for n in (1, 2, 3):
        cf = flip_branch(1e-5, n)
        # Γ(δ) = sqrt(n²π²+4) + O(δ²)
        assert cf["gamma"] == pytest.approx(gamma_flip(n), abs=1e-8)
        assert cf["multiplier"] == pytest.approx(1.0, abs=1e-6)


def test_onset_of_sticking_on_flip_branch():
    # the lower landing reaches tau_s (Γ sin φ1 = 1): λ passes through 0 and the
    # attractor turns from 2T:II into 2T:IS (the paper's Case II)
    f = lambda d: (lambda c: c["gamma"] * math.sin(c["phases"][0]) - 1)(flip_branch(d))  # noqa: E731
    d0 = brentq(f, 0.4, 0.8, xtol=1e-15)
    g0 = flip_branch(d0)["gamma"]
    assert 3.8 < g0 < 3.9
    assert abs(flip_branch(d0)["multiplier"]) < 1e-12
    below, above = find_orbit(g0 - 1e-7), find_orbit(g0 + 1e-7)
    assert below.signature == "2T:II" and above.signature == "2T:IS"


# -----------------------------------------------------------------------------
# find_orbit
# -----------------------------------------------------------------------------


@settings(max_examples=15, deadline=None)
@given(gamma=st.floats(1.05, 7.15))
def test_find_orbit_residual_and_multipliers_vs_finite_differences(gamma):
    orb = find_orbit(gamma)
    assert orb.converged, orb.message
    assert orb.residual <= 1e-12
    assert orb.multipliers.dtype == float and orb.multipliers[0] == 0
    phi = float(orb.phases[0])
    m = orb.impacts_per_period
    # finite difference of the m-fold map P^m on the orbit
    h = 1e-7
    pp = iterate_map(phi + h, gamma, m)
    pm = iterate_map(phi - h, gamma, m)
    if "S" in orb.pattern:
        if all(s.stuck == ("S" == c) for s, c in zip(pp, orb.pattern)) and all(
            s.stuck == ("S" == c) for s, c in zip(pm, orb.pattern)
        ):
            # superstable: P^m is locally constant -> the FD is exactly 0
            assert pp[-1].phase == pm[-1].phase
        assert orb.multiplier == 0.0
    else:
        fd = wrap(pp[-1].phase - pm[-1].phase) / (2 * h)
        # rounding ~1e-16/h = 1e-9 times the growth of P^m; truncation h² ~ 1e-14
        assert orb.multiplier == pytest.approx(fd, abs=1e-6 * max(1.0, abs(fd)))
        assert abs(orb.multiplier) <= 1.0 + 1e-6


@pytest.mark.parametrize("g", [2.0, 3.5, 4.2, 5.0, 6.8])
def test_find_orbit_is_an_orbit_of_the_reference_dynamics(g):
    # independent check of the orbit (whatever engine and solver produced it): the
    # mpmath reference engine, started with an impact at the orbit's first phase,
    # visits the orbit's phases with its stick pattern and returns after `period`
    # cycles.  1e-12 rad: the orbit's doubles (residual ~1e-15) moved by at most a
    # period of map derivatives (|λ| <= 1 here, single steps < 1e2).
    from _reference import reference_run, wrapped_error

    for orb in (find_orbit(g), find_orbit(g, engine="closed-form", transient=1000)):
        m = orb.impacts_per_period
        ref = reference_run(g, m + 1, phase=float(orb.phases[0]), height=0.0, velocity=-1.0)
        assert ref.ok, ref.message
        assert [r.stuck for r in ref.impacts[:m]] == [c == "S" for c in orb.pattern]
        for i in range(m):
            assert wrapped_error(int(orb.impacts.cycle[i]), float(orb.phases[i]), ref.impacts[i].time) <= 1e-12
        assert wrapped_error(orb.period, float(orb.phases[0]), ref.impacts[m].time) <= 1e-12


def test_unstable_orbit_is_not_reported_as_attractor():
    # past the flip the flight-locked orbit exists (solve_orbit finds it, λ < -1)
    # but the attractor is the period-2 orbit
    g = 3.8
    unstable = solve_orbit(g, flight_locked_orbit(g)["phase"], 1, 1)
    assert unstable.converged and unstable.multiplier < -1
    assert find_orbit(g).signature == "2T:II"


@pytest.mark.parametrize("eps", [-1e-6, -1e-9, 1e-9, 1e-6])
def test_near_flip_is_robust(eps):
    # |λ| = 1 - O(eps): the iterates approach slowly (algebraically at the
    # flip); find_orbit must still report the right attractor.  At 1e-9 past
    # the flip the 2T orbit is ~5e-5 rad wide and |λ| - 1 ~ 2e-9 < MARGINAL_TOL
    g = gamma_flip(1) + eps
    orb = find_orbit(g)
    assert orb.converged, orb.message
    assert orb.signature == ("1T:I" if eps < 0 else "2T:II")
    if abs(eps) < 1e-8:
        assert orb.status == OrbitStatus.MARGINAL
    if eps > 0:
        # the doubled orbit straddles the closed-form fixed point
        p = flight_locked_orbit(g)["phase"]
        assert orb.phases[0] < p < orb.phases[1]


def test_near_grazing():
    gs = gamma_grazing(1)
    assert gs == pytest.approx(4.6033388487517, abs=1e-12)  # docs/model.md
    below = find_orbit(gs - 1e-4)
    above = find_orbit(gs + 1e-4)
    assert below.signature == "2T:IS" and above.signature == "2T:S"
    # the instantaneous collision's flight (the paper's t_c21) shrinks to 0 at Γ*.
    # The landing approaches the window end, where the gap has a triple root
    # (zero relative velocity and zero excess acceleration), so t_c21 ∝ (Γ*-Γ)^(1/3)
    t21 = [find_orbit(gs - e).impacts.flight_duration[1] for e in (1e-4, 1e-7)]
    assert 0 < t21[1] < t21[0] < 0.5
    # ratio 1000^(1/3) = 10 up to the next order of the expansion (~ t21 ~ 3 %)
    assert t21[0] / t21[1] == pytest.approx(10.0, rel=0.1)
    # both collisions land with small relative velocity near Γ* (energy well)
    assert np.all(np.abs(below.impacts.v_rel) < 0.1)


def test_long_period_window_not_misreported():
    # Γ = 7.44 lies in a long-period (intermittent) region: period > 32, never a
    # short period
    orb = find_orbit(7.44)
    assert not orb.converged and orb.status == OrbitStatus.NOT_CONVERGED
    assert "not converged" in orb.message and orb.period is None
    # Γ = 7.43: a 13T orbit; checked independently by exact recurrence of the
    # closed-form engine's records (a sticking orbit repeats bit for bit)
    orb = find_orbit(7.43)
    assert orb.converged and orb.period == 13
    rec = ClosedFormEngine().run(7.43, n_impacts=3 * orb.impacts_per_period, transient=2000).impacts
    m = orb.impacts_per_period
    np.testing.assert_allclose(rec.phase[m:2 * m], rec.phase[:m], atol=1e-12)
    assert rec.cycle[m] - rec.cycle[0] == 13
    assert find_orbit(7.43, max_period=12).converged is False


def test_orbit_records_are_consistent():
    orb = find_orbit(4.2)
    rec = orb.impacts
    assert orb.pattern.endswith("S") and rec.stuck[-1] and not rec.stuck[0]
    assert np.all(np.diff(rec.time) > 0)
    # periodicity: the flights plus sticks of one period add up to period·2π
    total = np.nansum(rec.flight_duration) + np.nansum(rec.stick_duration)
    assert total == pytest.approx(orb.period * TWO_PI, abs=1e-12)
    # V⁻ - u < 0 and u = Γ cos φ
    assert np.all(rec.v_rel < 0)
    np.testing.assert_allclose(rec.v_plate, 4.2 * np.cos(rec.phase), atol=1e-14)


def test_continue_orbit_follows_unstable_family():
    g0 = 3.5
    orb = solve_orbit(g0, 0.4, 1, 1)
    fam = continue_orbit(orb, np.linspace(3.5, 4.5, 11))
    assert len(fam) == 11  # continues through the flip at 3.7242 as an unstable orbit
    for o in fam:
        assert o.multiplier == pytest.approx(flight_locked_orbit(o.gamma)["multiplier"], abs=1e-12)


@pytest.mark.parametrize("gamma,u", [(2.5, 0.3), (3.5, 0.5), (4.4, 0.7), (6.5, 0.4), (9.9, 0.2)])
def test_map_derivative_vs_heyoka_finite_differences(gamma, u):
    # independent of the closed-form flight: FD of the heyoka map.  Event
    # location noise ~1e-15 rad / h = 1e-10; truncation h² ~ 1e-10: tolerance 1e-6
    phase = window_phase(gamma, u)
    s0 = impact_map(phase, gamma)
    h = 1e-5
    sp, sm = impact_map(phase + h, gamma, engine="heyoka"), impact_map(phase - h, gamma, engine="heyoka")
    assert not (s0.stuck or sp.stuck or sm.stuck)
    fd = wrap(sp.phase - sm.phase) / (2 * h)
    assert s0.derivative == pytest.approx(fd, rel=1e-6, abs=1e-6)


def test_takeoff_map_consistent_with_impact_map_and_records():
    from dynsys.orbits.returnmap import takeoff_map

    # Case II orbit: departures at the I collision and at tau_s after the S one
    orb = find_orbit(4.2)
    rec = orb.impacts
    tk = takeoff_map(float(rec.takeoff_phase[0]), 4.2)
    assert tk.ok and tk.landing.stuck and tk.derivative == 0.0
    assert tk.phase == takeoff_phase(4.2)
    assert tk.velocity == pytest.approx(math.sqrt(4.2 ** 2 - 1), abs=1e-14)  # Eq. (2)
    assert tk.landing_phase == pytest.approx(rec.phase[1], abs=1e-13)
    # departure to departure spans the whole period here (one flight, one stick, one flight)
    tk2 = takeoff_map(tk.phase, 4.2)
    assert tk.cycles + tk2.cycles == orb.period
    assert tk2.phase == pytest.approx(rec.takeoff_phase[0], abs=1e-13)
    with pytest.raises(ParameterError, match="departure"):
        takeoff_map(math.pi, 4.2)


@pytest.mark.parametrize("eps", [1e-6, 1e-9])
def test_gamma_near_one(eps):
    # Γ -> 1⁺: flights of ~sqrt(eps) rad; heyoka may miss landings whose gap is
    # below its absolute tolerance, find_orbit then falls back to the closed form
    g = 1 + eps
    orb = find_orbit(g, transient=300)
    assert orb.converged and orb.signature == "1T:S", orb.message
    # the ball takes off at tau_s -> π/2 and lands just after it: phase -> π/2
    assert abs(orb.phases[0] - PI / 2) < 10 * math.sqrt(eps)
    assert orb.residual == 0.0


def test_find_orbit_budget_ends_a_long_detection_run():
    """The detection run (2·10⁶ map steps for max_period = 10⁶) polls the budget: it took 12.9 s
    under max_seconds=5 (fuzz), its one compiled composition and the settle test ran unpolled."""
    import time

    dynsys.find_orbit(4.0)  # load the compiled step outside the budget
    t0 = time.monotonic()
    orb = dynsys.find_orbit(4.0, max_period=10**6, max_seconds=1.0)
    wall = time.monotonic() - t0
    assert orb.status == dynsys.Status.TIME_LIMIT and "detection run" in orb.message, orb.message
    assert wall < 1.0 + 1.0, wall


def test_find_orbit_record_in_pieces_is_the_record_in_one():
    """Under a limited budget the record is composed in pieces: the orbit found is the same, bit for bit."""
    for gamma, eff in ((4.0, None), (2.5, dynsys.Effects(restitution=0.5))):
        a = dynsys.find_orbit(gamma, effects=eff, max_period=200)
        b = dynsys.find_orbit(gamma, effects=eff, max_period=200, max_seconds=60)
        assert a.converged and b.status == a.status and b.signature == a.signature
        assert np.array_equal(a.phases, b.phases)
