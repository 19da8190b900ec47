"""Physical invariants over random Γ and initial conditions (hypothesis).

Each property is a law of the model (docs/model.md), checked on heyoka runs
against quantities computed independently of the engine's bookkeeping: the
closed-form gap of :class:`dynsys.step.flight.Flight`, free fall at acceleration -1 (units of g),
the plate velocity Γ cos φ (Eq. (5)/(12)) and the take-off condition Eq. (1).
Example counts are modest (conftest profile "default": 25; the file runs in
~20 s); ``HYPOTHESIS_PROFILE=thorough`` searches longer.

Units: phases rad, lengths g/ω², velocities g/ω.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dynsys import Start, simulate
from dynsys.step.flight import Flight
from dynsys.model.hybrid import takeoff_phase
from dynsys.orbits.classification import classify
from dynsys.physics.energy import energy_factor, plate_work
from dynsys.model.hybrid import WINDOW_EDGE_TOL, excess_acceleration
from dynsys.orbits.returnmap import find_orbit

PENETRATION_TOL = 1e-12
"""Allowed penetration of the plate, g/ω² (the issue's bound)."""

FLIGHT_SAMPLES = 48
"""Closed-form samples per recorded flight for the ball-above-plate check."""

gammas = st.floats(min_value=1.001, max_value=30.0, allow_nan=False)
# heights include 0 (on the plate, moving up or down) and sub-1e-12 values, and
# velocities include vanishing upward ones (down to 1e-300): the starts that
# exposed engine bugs, all fixed (regressions in test_hard_cases.py::TestStartBugs).
starts = st.builds(
    Start,
    phase=st.floats(min_value=0.0, max_value=2 * math.pi),
    height=st.one_of(st.none(), st.just(0.0), st.floats(min_value=0.0, max_value=3.0),
                     st.floats(min_value=1e-300, max_value=1e-12)),
    velocity=st.one_of(st.floats(min_value=-3.0, max_value=3.0), st.floats(min_value=1e-300, max_value=1e-9)),
).filter(lambda s: not (s.height == 0.0 and 0.0 < s.velocity < 1e-12))


def _edge_tol(gamma: float) -> float:
    """Tolerance on Γ sin φ - 1 at a window edge: the engine's edge tolerance
    WINDOW_EDGE_TOL (rad) plus its phase error (≲ 1e-12 rad for Γ ≤ 30,
    docs/accuracy.md), times the slope |d(Γ sin φ)/dφ| ≤ Γ."""
    return gamma * (WINDOW_EDGE_TOL + 1e-12)


@given(gamma=gammas, start=starts)
def test_ball_above_plate_during_flights(gamma, start):
    """Between impacts the gap is >= 0 (to 1e-12): on heyoka's dense output, and on
    the closed-form parabola of every recorded flight (which also proves that no
    earlier landing was skipped)."""
    res = simulate(gamma, n_impacts=15, start=start, dense=24)
    assert res.ok, res.message
    if res.trajectory is not None:
        assert res.trajectory.gap.min() >= -PENETRATION_TOL
    rec = res.impacts
    for i in range(1, len(rec)):
        fl = Flight(gamma, float(rec.takeoff_phase[i - 1]))
        s = np.linspace(0.0, rec.flight_duration[i], FLIGHT_SAMPLES + 2)[1:-1]
        assert min(fl.gap(float(x)) for x in s) >= -PENETRATION_TOL * max(1.0, gamma)


@given(gamma=gammas, start=starts)
def test_takeoff_only_where_plate_outruns_gravity(gamma, start):
    """Every departure is at Γ sin φ >= 1 (Eq. (1)); after a stick, exactly at tau_s."""
    res = simulate(gamma, n_impacts=15, start=start)
    assert res.ok, res.message
    rec = res.impacts
    dep = rec.takeoff_phase[np.isfinite(rec.takeoff_phase)]
    assert np.all(gamma * np.sin(dep) - 1.0 >= -_edge_tol(gamma))
    ts = takeoff_phase(gamma)
    after_stick = rec.takeoff_phase[rec.stuck & np.isfinite(rec.takeoff_phase)]
    # heyoka's take-off event root at t = tau_s + 2πk: a few ulp(8π) ~ 1e-14
    assert np.all(np.abs(after_stick - ts) <= 1e-13)


@given(gamma=gammas, start=starts)
def test_sticking_only_where_plate_slower_than_gravity(gamma, start):
    """A collision sticks only where Γ sin φ < 1; an instantaneous one only where Γ sin φ > 1.
    Stick durations end at the next take-off and last less than one period."""
    res = simulate(gamma, n_impacts=15, start=start)
    assert res.ok, res.message
    rec = res.impacts
    ex = np.array([excess_acceleration(float(p), gamma) for p in rec.phase])
    tol = _edge_tol(gamma)
    assert np.all(ex[rec.stuck] <= tol)
    assert np.all(ex[~rec.stuck] >= -tol)
    sd = rec.stick_duration[np.isfinite(rec.stick_duration)]
    assert np.all((sd >= 0.0) & (sd < 2 * math.pi))


@given(gamma=gammas, start=starts)
def test_collision_energy_bookkeeping(gamma, start):
    """Every collision, per unit mass, in (g/ω)²:

    * V⁻ from free fall (Eq. (4)/(11)): V⁻ = u_departure - flight time (the
      ball falls at -1 g), u = Γ cos φ (Eq. (5)/(12)) -- computed here, not read;
    * dissipated (1/2)(V⁻ - u)² = plate work u(u - V⁻) - ΔKE with
      ΔKE = u²/2 - V⁻²/2 (a massive plate keeps its velocity);
    * Eq. (6) as printed, (3u² - 4uV⁻ + V⁻²)/2 = dissipated + plate work;
    * dynsys.physics.energy agrees with these.
    """
    res = simulate(gamma, n_impacts=15, start=start)
    assert res.ok, res.message
    rec = res.impacts
    u = gamma * np.cos(rec.phase)
    scale = max(1.0, gamma)
    # the engine's recorded velocities agree with Eqs. (4)/(5); 1e-12·Γ: the
    # ~1e-13 rad phase errors times slopes ≤ Γ, plus rounding of O(Γ) numbers
    np.testing.assert_allclose(rec.v_plate, u, rtol=0, atol=1e-12 * scale)
    for i in range(1, len(rec)):
        u_dep = gamma * math.cos(rec.takeoff_phase[i - 1])
        v_free = u_dep - rec.flight_duration[i]
        assert abs(rec.v_ball[i] - v_free) <= 1e-11 * scale * (1 + rec.flight_duration[i])
    if len(rec) < 2:
        return
    # from here on only quantities computed in this test enter the reference
    # values: V⁻ from free fall after the recorded departure, u = Γ cos φ
    u = u[1:]
    V = np.array([gamma * math.cos(rec.takeoff_phase[i - 1]) - rec.flight_duration[i] for i in range(1, len(rec))])
    # first principles per unit mass: the massive plate gives the impulse u - V⁻
    # and does the work u(u - V⁻); the ball's kinetic energy changes by
    # u²/2 - V⁻²/2; the collision dissipates the difference
    work = u * (u - V)
    dissipated = work - (0.5 * u**2 - 0.5 * V**2)
    eq6 = 0.5 * (3 * u**2 - 4 * u * V + V**2)  # Eq. (6) as printed
    # the engine's relative velocity carries that dissipation: (1/2) w² (w = V⁻ - u);
    # 1e-10·Γ²·(1 + flight): V⁻ is free fall over flights up to ~2Γ, phase errors ~1e-12
    assert np.all(rec.v_rel <= 0.0)
    flight = rec.flight_duration[1:]
    np.testing.assert_array_less(np.abs(0.5 * rec.v_rel[1:] ** 2 - dissipated), 1e-10 * scale**2 * (1 + flight))
    # the package's energy functions evaluated on the independent V⁻, u: they are
    # closed forms of the same quantities, so only rounding of O(Γ²) numbers separates them
    np.testing.assert_allclose(energy_factor(V, u), dissipated, rtol=1e-12, atol=1e-13 * scale**2)
    np.testing.assert_allclose(energy_factor(V, u, "paper-eq6"), eq6, rtol=1e-12, atol=1e-13 * scale**2)
    np.testing.assert_allclose(plate_work(V, u, m=1.0), work, rtol=1e-12, atol=1e-13 * scale**2)


@settings(max_examples=10)
@given(gamma=st.floats(min_value=1.05, max_value=12.0), t1=st.integers(1000, 3000), extra=st.integers(1, 4000))
def test_classification_independent_of_transient(gamma, t1, extra):
    """Two transients (t1 and t1 + extra impacts): when both runs find a periodic
    orbit it is the same orbit: same signature, Case, and phases to 1e-9 rad
    (the Newton-refined orbit has residual <= 1e-11)."""
    a = find_orbit(gamma, transient=t1)
    b = find_orbit(gamma, transient=t1 + extra)
    if a.converged and b.converged:
        assert a.signature == b.signature
        assert classify(a).case == classify(b).case
        d = np.abs((a.phases - b.phases + np.pi) % (2 * np.pi) - np.pi)
        assert d.max() <= 1e-9
