"""Hard cases: the parameters and initial conditions where numerics are most fragile.

Each test states the expected outcome, derived from the model (docs/model.md,
docs/accuracy.md), and checks it against independent methods: the closed-form
engine (guaranteed bracketing of every landing), the mpmath reference of
``tests/_reference.py`` (50 digits) and closed forms.  Every run is
time-bounded (:func:`time_bound`): a hang fails the test instead of blocking it.

Checks applied to every heyoka run (:func:`check_run`):

* no penetration: the gap is >= -:data:`PENETRATION_TOL` (g/ω²) on heyoka's
  dense output and on the closed-form parabola of every recorded flight (from
  the recorded departure to the recorded landing);
* no missed impact: that parabola has no earlier landing, and the closed-form
  engine finds the same sequence of impacts (same count, cycles, stick pattern);
* no spurious double impact: every flight has positive length and the count
  matches the closed-form engine.

Slow cases (10⁶ impacts) are marked ``slow``: ``pytest -m slow tests/test_hard_cases.py``.
"""

from __future__ import annotations

import contextlib
import math
import signal
import sys
import os

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))

from _reference import reference_run  # noqa: E402

import mpmath as mp  # noqa: E402

from dynsys import Start, simulate  # noqa: E402
from dynsys.step.flight import Flight  # noqa: E402
from dynsys.config.params import critical_gamma  # noqa: E402
from dynsys.model.hybrid import takeoff_phase, window_end_phase  # noqa: E402
from dynsys.engines.accuracy import accuracy_preset, simulate_with_accuracy  # noqa: E402
from dynsys.orbits.classification import classify  # noqa: E402
from dynsys.orbits.returnmap import find_orbit  # noqa: E402

PENETRATION_TOL = 1e-12
"""Allowed penetration of the plate, g/ω² (the issue's bound)."""

RUN_SECONDS = 60.0
"""Wall-clock bound of any single check in this file (a hang fails, it does not block)."""

STICK_SLIVER = 1e-11
"""Longest stick (rad) that may differ between engines at a window edge (their phase errors ~1e-13..1e-12)."""

PARABOLA_SAMPLES = 64
"""Samples of each recorded flight's closed-form gap (plus the ends)."""


@contextlib.contextmanager
def time_bound(seconds: float = RUN_SECONDS):
    """Raise TimeoutError in the block after ``seconds`` of wall time (SIGALRM, main thread)."""

    def handler(signum, frame):
        raise TimeoutError(f"hang: no result after {seconds} s")

    old = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)


def wrap(d):
    """Phase differences wrapped to (-π, π]."""
    return (np.asarray(d) + np.pi) % (2 * np.pi) - np.pi


def grazing_gamma(k: int = 1) -> float:
    """Γ* of the k-th grazing point: sqrt(Γ²-1) + asin(1/Γ) = (k + 1/2)π (docs/model.md), to 30 digits."""
    with mp.workdps(30):
        f = lambda g: mp.sqrt(g * g - 1) + mp.asin(1 / g) - (k + mp.mpf(1) / 2) * mp.pi  # noqa: E731
        return float(mp.findroot(f, (k + 0.5) * math.pi))


def flight_min_gap(gamma: float, rec, i: int) -> float:
    """Smallest closed-form gap (g/ω²) strictly inside the flight that ended at impact ``i``.

    The flight starts at the departure after impact ``i-1`` (ball at rest
    relative to the plate) and lasts ``rec.flight_duration[i]``; a negative
    value means the ball passed through the plate before the recorded landing
    (a missed impact) or penetrated it.
    """
    s_end = rec.flight_duration[i]
    if not np.isfinite(s_end) or s_end <= 0:
        return math.inf
    fl = Flight(gamma, float(rec.takeoff_phase[i - 1]))
    s = np.linspace(0.0, s_end, PARABOLA_SAMPLES + 2)[1:-1]
    return min(fl.gap(float(x)) for x in s)


def check_run(res, *, n_expected=None, compare=True, start=None, phase_tol=1e-9):
    """The checks of the module docstring on one heyoka run; returns the closed-form run."""
    assert res.ok, res.message
    rec = res.impacts
    if n_expected is not None:
        assert len(rec) == n_expected
    # dense output: no penetration anywhere along the integrated trajectory
    if res.trajectory is not None:
        assert res.trajectory.gap.min() >= -PENETRATION_TOL, f"penetration {res.trajectory.gap.min():.3g}"
    # closed-form parabola of every recorded flight: no earlier crossing
    for i in range(1, len(rec)):
        assert rec.flight_duration[i] > 0.0, f"zero-length flight at impact {i} (spurious double impact)"
        assert flight_min_gap(res.gamma, rec, i) >= -PENETRATION_TOL, f"flight {i} crosses the plate early"
    if not compare:
        return None
    cf = simulate(res.gamma, n_impacts=len(rec), transient=res.transient, start=start, engine="closed-form")
    assert cf.ok, cf.message
    c = cf.impacts
    # same impacts: none missed, none spurious
    assert len(c) == len(rec)
    np.testing.assert_array_equal(c.cycle, rec.cycle)
    # the stick pattern must match, except for a landing within the engines'
    # error of a window edge, where one engine may stick for a sliver
    # (<= STICK_SLIVER) and the other leave at once: the same trajectory
    bad = c.stuck != rec.stuck
    sliver = np.where(rec.stuck, rec.stick_duration, c.stick_duration)
    assert np.all(np.nan_to_num(sliver[bad], nan=0.0) <= STICK_SLIVER), "stick patterns differ"
    assert np.max(np.abs(wrap(c.phase - rec.phase))) <= phase_tol
    return cf


# -----------------------------------------------------------------------------
# grazing
# -----------------------------------------------------------------------------


class TestGrazing:
    """Γ* (k = 1): the landing after the take-off meets the plate at the window end
    with zero relative velocity and zero excess acceleration (docs/model.md).

    Expected: just below Γ* the orbit is Case II (2T:IS): an instantaneous
    landing a little before tau_e and a second, short flight that shrinks to
    zero as Γ -> Γ*⁻; above Γ* it is Case III (2T:S).  Near Γ* the landing phase
    is ill-conditioned: a gap error ε moves a landing with relative velocity w
    by ε/|w| (|w| ~ 1e-7 at Γ* ± 1e-12) and, at Γ* itself (triple contact),
    by ~(6ε/Γ)^(1/3) ~ 1e-5 rad.  So phases are compared with the reference to
    those bounds (×10 margin), and the signature is required only off Γ*.
    """

    GSTAR = grazing_gamma(1)

    def test_grazing_gamma_is_where_the_reference_dynamics_graze(self):
        # the package's Γ* (closed form solved by brentq) against the dynamics of the
        # independent mpmath engine: from rest, the take-off flight lands inside the
        # window just below Γ* (instantaneous, |w| small: a near-tangency), and past
        # tau_e just above (it sticks).  ±1e-10: far outside the rounding of Γ*
        # (~1e-15), close enough that the landing is within 10 (6δ/Γ)^(1/3) ≈ 5e-3 rad of
        # tau_e (triple contact at Γ*) with |w| ~ δ^(2/3) (measured 1.1e-3 rad, 2.5e-6 g/ω).
        te = window_end_phase(self.GSTAR)
        below = reference_run(self.GSTAR - 1e-10, 1).impacts[0]
        above = reference_run(self.GSTAR + 1e-10, 1).impacts[0]
        assert not below.stuck and above.stuck
        assert 0 < te - below.phase < 5e-3 and 0 < above.phase - te < 5e-3
        assert abs(float(below.v_rel)) < 1e-5
        # and the paper's "Γ ≈ 4.6" (two significant digits: ±0.05)
        assert abs(self.GSTAR - 4.6) < 0.05

    @pytest.mark.parametrize("offset,signature,case", [(-1e-12, "2T:IS", "II"), (+1e-12, "2T:S", "III")])
    def test_near_grazing(self, offset, signature, case):
        g = self.GSTAR + offset
        with time_bound():
            res = simulate(g, n_impacts=12, dense=64)
            # phases to 1e-5: the ε/|w| conditioning above, with ε ~ 1e-13, |w| ~ 1e-7, ×10
            check_run(res, phase_tol=1e-5)
            ref = reference_run(g, 12)
            err = max(abs(float(r.time) - (2 * math.pi * c + p))
                      for r, c, p in zip(ref.impacts, res.impacts.cycle, res.impacts.phase))
            assert err <= 1e-5
            assert [r.stuck for r in ref.impacts] == list(res.impacts.stuck)
            orb = find_orbit(g)
            assert orb.converged and orb.signature == signature
            assert classify(orb).case == case

    def test_second_flight_shrinks_like_cube_root(self):
        # Below Γ* the first landing sits at distance ∝ δ^(1/3) before tau_e
        # (the gap has a triple zero at tau_e at Γ*), so the second flight
        # ∝ δ^(1/3): a factor 1000 in δ is a factor 10 in the flight.  10 %:
        # the next order of the expansion is O(δ^(1/3)) ≈ 1e-2 at δ = 1e-6.
        flights = {}
        for d in (1e-6, 1e-9, 1e-12):
            with time_bound():
                for engine in ("heyoka", "closed-form"):
                    r = simulate(self.GSTAR - d, n_impacts=20, transient=200, engine=engine)
                    assert r.ok
                    rec = r.impacts
                    # the short flight ends at the sticking impact
                    short = rec.flight_duration[rec.stuck]
                    assert np.all(short < 0.1)
                    flights[(d, engine)] = float(np.median(short))
        for engine in ("heyoka", "closed-form"):
            r1 = flights[(1e-6, engine)] / flights[(1e-9, engine)]
            r2 = flights[(1e-9, engine)] / flights[(1e-12, engine)]
            assert r1 == pytest.approx(10.0, rel=0.1)
            assert r2 == pytest.approx(10.0, rel=0.1)

    def test_at_grazing(self):
        g = self.GSTAR
        with time_bound():
            res = simulate(g, n_impacts=12, dense=64)
            check_run(res, compare=False)
            ref = reference_run(g, 12)
            # at Γ* the double-precision answer may be Case II with a second
            # flight below the conditioning (~1e-4 rad) or Case III: compare
            # only the landings that follow a take-off, to the cube-root bound
            # (~1e-5 rad, ×10); both engines must agree with each other to it.
            ref_first = [float(r.time) for r in ref.impacts if r.flight_duration is not None and r.flight_duration > 1]
            hey_first = [2 * math.pi * c + p for c, p, f in
                         zip(res.impacts.cycle, res.impacts.phase, res.impacts.flight_duration) if f > 1]
            n = min(len(ref_first), len(hey_first))
            assert n >= 5
            assert max(abs(a - b) for a, b in zip(ref_first[:n], hey_first[:n])) <= 1e-4
            tiny = [float(r.flight_duration) for r in ref.impacts if r.flight_duration is not None
                    and r.flight_duration < 1]
            assert all(t < 1e-3 for t in tiny)


# -----------------------------------------------------------------------------
# Γ -> 1⁺
# -----------------------------------------------------------------------------


def _near_one_expected(delta: float):
    """Case I for Γ = 1 + δ: flight 4·sqrt(2δ) and landing velocity -(8/3)(2δ)^(3/2).

    Expanding Γ sin tau - 1 = δ - x²/2 + O(x⁴) about tau = π/2 (x = tau - π/2), the
    take-off is at x = -a (a = sqrt(2δ)) and h(x) = a²x²/4 - x⁴/24 + a³x/3 + a⁴/8,
    whose next zero is x = 3a, outside the window: stick.  Relative corrections O(a²).
    """
    a = math.sqrt(2 * delta)
    return 4 * a, -(8.0 / 3.0) * a**3


@pytest.mark.parametrize("engine", ["closed-form", "heyoka"])
@pytest.mark.parametrize("delta_nominal", [1e-6, 1e-9, 1e-12])
def test_gamma_near_one(engine, delta_nominal):
    g = 1.0 + delta_nominal
    delta = g - 1.0  # exact (Sterbenz): the δ the engines actually see
    flight, w = _near_one_expected(delta)
    with time_bound():
        res = simulate(g, n_impacts=10, engine=engine)
        assert res.ok, res.message
        rec = res.impacts
        assert len(rec) == 10 and np.all(rec.stuck)
        # O(a²) = O(δ) relative corrections, plus rounding of the tiny flight
        np.testing.assert_allclose(rec.flight_duration[1:], flight, rtol=1e-5)
        np.testing.assert_allclose(rec.v_rel, w, rtol=1e-4)
        # the last impact's take-off lies beyond the run (NaN by contract)
        # heyoka finds the take-off by an event root at t = tau_s + 2πk (k <= 4):
        # a few ulp(25) = 3.6e-15
        np.testing.assert_allclose(rec.takeoff_phase[:-1], takeoff_phase(g), rtol=0, atol=1e-14)
        if engine == "heyoka":
            check_run(res)


# -----------------------------------------------------------------------------
# Γcn and period-doubling points
# -----------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 3])
def test_at_critical_gamma(n):
    """At Γcn = sqrt(n²π²+1) the sticking of band n vanishes: the take-off flight
    lasts exactly 2πn and lands at the next take-off instant (an impact exactly on
    a take-off, the Case-I landing at tau_s + 2πn).  Expected: the flight-locked
    period-n orbit nT:I at phase arccos(nπ/Γ) = tau_s, multiplier 0
    (1 - sqrt(Γ² - n²π²) = 0), never a stick longer than the edge tolerance."""
    g = critical_gamma(n)
    with time_bound():
        res = simulate(g, n_impacts=30, dense=32)
        check_run(res, phase_tol=1e-11)
        rec = res.impacts
        ts = takeoff_phase(g)
        # every impact lands on the take-off instant (to 1e-12: the rounding of
        # Γcn moves the landing by O(ulp)/(d landing/dΓ) ~ 1e-15)
        assert np.max(np.abs(wrap(rec.phase - ts))) <= 1e-12
        np.testing.assert_allclose(rec.flight_duration[1:], 2 * math.pi * n, rtol=0, atol=1e-11)
        np.testing.assert_allclose(rec.v_rel, -2 * math.pi * n, rtol=1e-12)
        assert np.all(np.nan_to_num(rec.stick_duration) <= STICK_SLIVER)
        orb = find_orbit(g)
        assert orb.converged and orb.period == n and orb.pattern == "I"
        assert abs(wrap(orb.phases[0] - math.acos(n * math.pi / g))) <= 1e-11
        assert abs(orb.multiplier) <= 1e-6


@pytest.mark.parametrize("n", [1, 2, 3])
def test_at_period_doubling(n):
    """At sqrt(n²π²+4) the flight-locked orbit's multiplier is exactly -1 (docs/model.md).

    Expected: no failure or hang; engines agree impact by impact (a flip does
    not amplify errors: |λ| = 1); find_orbit reports, with status "marginal",
    either the period-n orbit nT:I at phase arccos(nπ/Γ) (1e-9) with multiplier
    -1 (1e-6), or -- when the rounding of Γ puts λ a hair below -1 -- the
    period-doubled orbit 2nT:II just born, whose two phases are within 1e-4 of
    arccos(nπ/Γ) (the branch opens like sqrt(Γ - Γ_pd), and at Γ_pd ± 1e-15 the
    iterates sit on a degenerate, algebraically attracting set) and multiplier +1."""
    g = math.sqrt(n * n * math.pi**2 + 4)
    phi = math.acos(n * math.pi / g)
    with time_bound():
        res = simulate(g, n_impacts=40, transient=200, dense=16)
        check_run(res, phase_tol=1e-10)
        orb = find_orbit(g)
        assert orb.converged and orb.status == "marginal", orb.message
        if orb.period == n:
            assert orb.pattern == "I"
            assert abs(wrap(orb.phases[0] - phi)) <= 1e-9
            assert orb.multiplier == pytest.approx(-1.0, abs=1e-6)
        else:
            assert orb.period == 2 * n and orb.pattern == "II", orb.signature
            assert np.max(np.abs(wrap(orb.phases - phi))) <= 1e-4
            assert orb.multiplier == pytest.approx(1.0, abs=1e-6)


# -----------------------------------------------------------------------------
# impacts at the start time
# -----------------------------------------------------------------------------


@pytest.mark.parametrize("phase", [0.3, 1.2, 2.0, 4.0])
@pytest.mark.parametrize("velocity", [-1.0, -1e-9])
def test_impact_at_start(phase, velocity):
    """Start(height=0, velocity<0): the ball hits the plate at the start instant.

    Expected: impact 0 at exactly the start phase with v_rel = velocity; the
    impact law applies there (leave at once inside the window, stick outside);
    afterwards both engines follow the same orbit; no zero-length flight."""
    g = 2.5
    st = Start(phase=phase, height=0.0, velocity=velocity)
    inside = math.sin(phase) * g > 1.0
    with time_bound():
        res = simulate(g, n_impacts=8, start=st, dense=32)
        cf = check_run(res, start=st, phase_tol=1e-12)
        rec = res.impacts
        assert rec.phase[0] == phase and rec.v_rel[0] == velocity
        assert bool(rec.stuck[0]) == (not inside)
        assert cf.impacts.phase[0] == phase
        ref = reference_run(g, 8, phase=phase, height=0.0, velocity=velocity)
        err = max(abs(float(r.time) - (2 * math.pi * c + p)) for r, c, p in zip(ref.impacts, rec.cycle, rec.phase))
        assert err <= 1e-13  # Γ = 2.5 Case I: measured ~1e-14 (docs/accuracy.md)


class TestStartBugs:
    """Initial free flights that start on (or within ~1e-20 of) the plate.

    Expected (closed-form engine, guaranteed bracketing): the first landing of the
    parabola from the start.  Regression tests of engine bugs found here and fixed
    by the lead: heyoka's impact event had a root at the start time and missed
    the later root in the first step (a wrong first impact, or TIME_LIMIT with 0
    impacts), also for tiny upward velocities, inside and outside the take-off
    window; the closed-form landing solve raised from brentq (200 iterations) for
    a root at ~1e-60, and found no landing for upward velocities below ~1e-160
    (s² underflowed); after a closed-form first flight the integrator time was
    left unreduced (the next propagate ran backwards: wrong later impacts).
    """

    CASES = [(0.0, 0.25), (0.0, 1e-3), (1e-30, 0.0)]

    @pytest.mark.parametrize("height,velocity", CASES)
    def test_heyoka_first_landing(self, height, velocity):
        st = Start(phase=0.0, height=height, velocity=velocity)
        with time_bound():
            h = simulate(1.5, n_impacts=5, start=st)
            c = simulate(1.5, n_impacts=5, start=st, engine="closed-form")
            assert h.ok and c.ok
            # 1e-12: Case I at Γ = 1.5, engines agree to ~1e-15 elsewhere
            np.testing.assert_allclose(h.impacts.time, c.impacts.time, rtol=0, atol=1e-12)

    @pytest.mark.parametrize("velocity", [1e-15, 1e-20, 1e-38])
    def test_heyoka_tiny_upward_velocity(self, velocity):
        st = Start(phase=0.0, height=0.0, velocity=velocity)
        with time_bound():
            h = simulate(1.5, n_impacts=3, start=st)
            c = simulate(1.5, n_impacts=3, start=st, engine="closed-form")
            assert h.ok and c.ok
            np.testing.assert_allclose(h.impacts.time, c.impacts.time, rtol=0, atol=1e-12)

    def test_heyoka_contact_start_long_first_flight(self):
        # Γ = 15, launched at 3 g/ω from 1e-300 above the plate: the first
        # flight lasts 36.7 rad (closed form); later impacts must match too
        st = Start(phase=0.0, height=1e-300, velocity=3.0)
        with time_bound():
            h = simulate(15.0, n_impacts=4, start=st, dense=24)
            c = simulate(15.0, n_impacts=4, start=st, engine="closed-form")
            assert h.ok and c.ok
            np.testing.assert_allclose(h.impacts.time, c.impacts.time, rtol=0, atol=1e-9)
            assert h.trajectory.gap.min() >= -PENETRATION_TOL

    @pytest.mark.parametrize("gamma,phase,velocity", [(8.0, 3.0, 1e-16), (1.25, 2.0, 1e-30), (8.0, 3.0, 1e-150)])
    def test_heyoka_tiny_upward_velocity_in_window(self, gamma, phase, velocity):
        # inside the window the ball leaves like an instantaneous departure:
        # the landing is that of a departure at rest at this phase (closed form)
        st = Start(phase=phase, height=0.0, velocity=velocity)
        with time_bound():
            h = simulate(gamma, n_impacts=3, start=st)
            c = simulate(gamma, n_impacts=3, start=Start(phase=phase), engine="closed-form")
            assert h.ok and c.ok, h.message
            np.testing.assert_allclose(h.impacts.time, c.impacts.time, rtol=0, atol=1e-9)

    @pytest.mark.parametrize("engine", ["heyoka", "closed-form"])
    @pytest.mark.parametrize("velocity", [1e-200, 1e-300])
    def test_underflowing_upward_velocity(self, engine, velocity):
        # expected: landing after s = 2w/(1 - Γ sin 0) = 2w at phase 0 (h'' = -1),
        # with v_rel = -w (relative corrections O(s))
        r = simulate(1.5, n_impacts=3, start=Start(phase=0.0, height=0.0, velocity=velocity), engine=engine)
        assert r.ok, r.message
        assert r.impacts.time[0] == pytest.approx(2 * velocity, rel=1e-9)

    @pytest.mark.parametrize("height,velocity", CASES)
    def test_closed_form_first_landing(self, height, velocity):
        # the parabola h0 + w0 s - (1 - Γ sin 0)... from phase 0 at Γ = 1.5:
        # h'' = -1 at s = 0, so the landing is at s = w0 + sqrt(w0² + 2 h0) (+O(s³))
        st = Start(phase=0.0, height=height, velocity=velocity)
        c = simulate(1.5, n_impacts=2, start=st, engine="closed-form")
        assert c.ok
        s = velocity + math.sqrt(velocity**2 + 2 * height)
        # O(s³) from the plate's motion (Γ s³/6 over s² terms): relative Γ s/3
        assert c.impacts.time[0] == pytest.approx(s, rel=max(1.5 * s, 1e-12), abs=1e-15)

    def test_closed_form_tiny_height(self):
        c = simulate(1.5, n_impacts=2, start=Start(phase=0.0, height=1e-119, velocity=0.0), engine="closed-form")
        assert c.ok and c.impacts.time[0] < 1e-50


def test_start_on_takeoff_instant():
    """At rest exactly at tau_s: leaves at once (Eq. (1) is met), same as a take-off."""
    g = 2.5
    ts = takeoff_phase(g)
    with time_bound():
        a = simulate(g, n_impacts=5, start=Start(phase=ts))
        b = simulate(g, n_impacts=5)  # from rest at 0: stuck until tau_s
        assert a.ok and b.ok
        np.testing.assert_allclose(a.impacts.phase, b.impacts.phase, rtol=0, atol=1e-13)
        np.testing.assert_array_equal(a.impacts.cycle, b.impacts.cycle)


def test_start_at_window_end():
    """At rest exactly at tau_e: Γ sin tau = 1 falling: sticks until the next take-off."""
    g = 2.5
    with time_bound():
        r = simulate(g, n_impacts=3, start=Start(phase=window_end_phase(g)))
        assert r.ok
        # first departure is the next cycle's take-off
        assert r.impacts.flight_duration[0] == pytest.approx(
            simulate(g, n_impacts=1).impacts.flight_duration[0], abs=1e-13)


# -----------------------------------------------------------------------------
# large Γ
# -----------------------------------------------------------------------------


@pytest.mark.parametrize("gamma", [20.0, 50.0, 100.0])
def test_large_gamma(gamma):
    """Flights of many plate cycles (~2Γ rad).  Expected: runs complete, no
    penetration (dense), the take-off flight lands where the reference does to
    the default engine's Γ² error law (~5e-16·Γ², docs/accuracy.md; ×20 margin),
    and the engines agree on the impact sequence (phases to 1e-7: chaotic
    stretches at these Γ amplify 1e-12 by up to ~1e4 over 30 impacts)."""
    with time_bound():
        res = simulate(gamma, n_impacts=30, dense=8)
        check_run(res, phase_tol=1e-7)
        rec = res.impacts
        assert rec.flight_duration[0] > 2 * math.pi * (gamma / math.pi - 2)
        ref = reference_run(gamma, 1)
        err = abs(float(ref.impacts[0].time) - (2 * math.pi * rec.cycle[0] + rec.phase[0]))
        assert err <= 20 * 5e-16 * gamma**2


# -----------------------------------------------------------------------------
# long runs
# -----------------------------------------------------------------------------


def _no_drift(gamma, n, expected_phase, tol):
    with time_bound(600):
        # 200 transient impacts: the flight-locked orbit attracts with |λ| = 0.54
        res = simulate(gamma, n_impacts=n, transient=200)
        assert res.ok
        ph = res.impacts.phase
        assert np.max(np.abs(wrap(ph - expected_phase))) <= tol
        # cycles advance by whole numbers: n impacts in n plate cycles (period T orbits)
        assert np.all(np.diff(res.impacts.cycle) == 1)


def _case1_phase(gamma):
    """Landing phase of the Case-I orbit from the mpmath reference (first take-off flight)."""
    return reference_run(gamma, 1).impacts[0].phase


@pytest.mark.parametrize("gamma,kind", [(2.5, "case-I"), (3.5, "flight-locked")])
def test_long_run_no_drift_1e5(gamma, kind):
    """10⁵ impacts: the phase of a period-T orbit does not drift.

    Expected phase from independent sources: Case I from the reference engine,
    the flight-locked orbit arccos(π/Γ).  Tolerance 1e-13: the per-impact error
    (~1e-14, docs/accuracy.md), with no growth because the time is reduced mod
    2π exactly (Cody-Waite) and the orbits attract."""
    expected = _case1_phase(gamma) if kind == "case-I" else math.acos(math.pi / gamma)
    _no_drift(gamma, 100_000, expected, 1e-13)


@pytest.mark.slow
@pytest.mark.parametrize("gamma,kind", [(2.5, "case-I"), (3.5, "flight-locked")])
def test_long_run_no_drift_1e6(gamma, kind):
    """As above with 10⁶ impacts (~20 s each on this machine): ``pytest -m slow``."""
    expected = _case1_phase(gamma) if kind == "case-I" else math.acos(math.pi / gamma)
    _no_drift(gamma, 1_000_000, expected, 1e-13)


# -----------------------------------------------------------------------------
# long-period windows
# -----------------------------------------------------------------------------

def _recurrence(phases, cycles, m):
    """max |φ_{i+m} - φ_i| and the set of cycle counts over m impacts."""
    d = np.max(np.abs(wrap(phases[m:] - phases[:-m])))
    return d, set((cycles[m:] - cycles[:-m]).tolist())


@pytest.mark.parametrize("gamma", [7.2, 7.25, 7.3, 7.35, 7.4, 7.45])
def test_long_period_window(gamma):
    """Γ ≈ 7.2–7.45: windows of long periodic orbits between chaotic bands.

    Expected: find_orbit reports a periodic orbit whose period is verified
    independently (the closed-form engine, after a long transient, recurs after
    exactly that many impacts and cycles, to 1e-8 rad, and after no fewer), or
    "not converged" -- in which case no period up to 8 impacts recurs.  Never a
    wrong short period."""
    with time_bound():
        orb = find_orbit(gamma)
        cf = simulate(gamma, n_impacts=200, transient=6000, engine="closed-form")
        assert cf.ok
        ph, cy = cf.impacts.phase, cf.impacts.cycle
        if orb.converged:
            m = orb.impacts_per_period
            d, ncyc = _recurrence(ph, cy, m)
            # 1e-8: iterates still approaching a weakly attracting orbit after 6000 impacts
            assert d <= 1e-8 and ncyc == {orb.period}, (orb.signature, d, ncyc)
            for mm in range(1, m):
                assert _recurrence(ph, cy, mm)[0] > 1e-6, f"shorter period {mm} also fits"
            assert orb.signature.count(":") == 1 and len(orb.pattern) == m
        else:
            for mm in range(1, 9):
                assert _recurrence(ph, cy, mm)[0] > 1e-6


# -----------------------------------------------------------------------------
# accuracy presets deliver their documented errors
# -----------------------------------------------------------------------------


@pytest.mark.parametrize("preset,gamma,n,bound", [
    # bounds: the documented (measured, docs/accuracy.md) maximum error ×~3
    ("fast", 2.5, 10, 7e-10),
    ("default", 2.5, 10, 6e-15),
    ("default", 6.45, 10, 6e-15),
    ("default", 100.0, 2, 3e-13),
    ("reference", 6.45, 10, 6e-15),
    ("reference", 100.0, 2, 3e-14),
])
def test_accuracy_presets(preset, gamma, n, bound):
    """Each named preset reaches the impact-phase error its docstring states, against the reference."""
    p = accuracy_preset(preset)
    with time_bound():
        res = simulate_with_accuracy(gamma, accuracy=preset, n_impacts=n)
        assert res.ok and res.engine == p.engine
        ref = reference_run(gamma, n)
        with mp.workdps(50):
            err = max(float(abs(mp.mpf(int(c)) * 2 * mp.pi + mp.mpf(float(ph)) - r.time))
                      for c, ph, r in zip(res.impacts.cycle, res.impacts.phase, ref.impacts))
        assert err <= bound
