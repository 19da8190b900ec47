"""Closed-form flight (Eqs. 3-4, 10-11) and the guaranteed landing solve, against mpmath."""

import math

import mpmath as mp
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dynsys.step.flight import Flight, find_landing, one_minus_cos_minus_half_sq, s_minus_sin
from dynsys.model.hybrid import takeoff_phase

mp.mp.dps = 40


@pytest.mark.parametrize("s", [1e-8, 1e-4, 0.01, 0.3, 1.0, 1.49, 1.5, 2.0, 7.0, 40.0])
def test_cancellation_free_helpers(s):
    # relative error of a few ulp: the point of these helpers is that they keep it
    ref_s = mp.mpf(s) - mp.sin(s)
    ref_c = 1 - mp.cos(s) - mp.mpf(s) ** 2 / 2
    assert abs(s_minus_sin(s) - ref_s) <= 8e-16 * abs(ref_s)
    assert abs(one_minus_cos_minus_half_sq(s) - ref_c) <= 8e-16 * abs(ref_c) + 1e-16 * s * s


def _mp_gap(G, t0, h0, w0, s):
    G, t0, h0, w0, s = map(mp.mpf, (G, t0, h0, w0, s))
    y0 = G * mp.sin(t0) + h0
    v0 = G * mp.cos(t0) + w0
    return y0 + v0 * s - s * s / 2 - G * mp.sin(t0 + s)


@given(
    G=st.floats(1.01, 30.0),
    t0=st.floats(0.0, 2 * math.pi),
    h0=st.floats(0.0, 5.0),
    w0=st.floats(-3.0, 10.0),
    s=st.floats(0.0, 30.0),
)
def test_gap_matches_the_papers_landing_equation(G, t0, h0, w0, s):
    """Flight.gap is Eq. (3)/(10) 'left minus right'; error bounded by the terms' size."""
    got = Flight(G, t0, h0, w0).gap(s)
    ref = _mp_gap(G, t0, h0, w0, s)
    # the size of the formula's terms: a0 s²/2 with |a0| <= Γ + 1 dominates long flights
    scale = h0 + abs(w0) * s + 0.5 * (G + 1) * s * s + G * (s + 2) + 1
    assert abs(got - float(ref)) <= 2e-15 * scale


@given(G=st.floats(1.05, 12.0), t0=st.floats(0.0, 2 * math.pi))
def test_landing_is_the_first_root(G, t0):
    """The landing is a root, and the gap is positive on a fine grid before it (mpmath)."""
    tau_s = takeoff_phase(G)
    # departure from rest on the plate: only meaningful inside the window or at take-off
    if not (G * math.sin(t0) > 1.0):
        t0 = tau_s
    fl = Flight(G, t0)
    land = find_landing(fl)
    assert land.ok
    s = land.duration
    assert s > 0
    # the root: |gap| at the located time is rounding-sized relative to the terms
    assert abs(float(_mp_gap(G, t0, 0, 0, s))) <= 1e-14 * (s * s + G * s + 1)
    # nothing earlier: sample strictly inside (0, s) (mpmath, so no rounding doubts)
    for j in range(1, 200):
        x = s * j / 200
        assert _mp_gap(G, t0, 0, 0, x) > -1e-20


def test_near_tangent_landing_is_not_stepped_over():
    """A parabola that dips 1e-14 below the plate for ~1e-7 rad, then rises above it again.

    Start at rest relative to the plate at height h0 above it.  The gap is
    h0 + b(s), with b independent of h0; at the first local minimum s1 of b the gap
    is h0 + b(s1).  Choosing h0 = -b(s1) ∓ 1e-14 makes the ball just touch / just miss
    there.  A scan with a fixed step would have to hit a window ~1e-7 rad wide.
    """
    from scipy.optimize import brentq

    G, t0 = 4.0, 4.974  # plate moving down: the ball overtakes it, then it rises to meet the ball
    base = Flight(G, t0, 0.0, 0.0)
    # first local minimum of b: first sign change of b' from - to + after it has gone negative
    import numpy as np

    ss = np.linspace(1e-3, 40.0, 40001)
    d = np.array([base.gap_rate(x) for x in ss])
    idx = next(i for i in range(len(ss) - 1) if d[i] < 0 <= d[i + 1])
    s1 = brentq(base.gap_rate, ss[idx], ss[idx + 1], xtol=1e-16)
    b1 = base.gap(s1)
    assert b1 < 0 and base.gap_accel(s1) > 0
    # b must not go below b(s1) earlier, or s1 would not be the first contact
    assert min(base.gap(x) for x in ss[: idx + 1]) >= b1
    touch = find_landing(Flight(G, t0, -b1 - 1e-14, 0.0))  # dips 1e-14 below
    assert touch.ok and abs(touch.duration - s1) < 1e-6
    assert abs(touch.relative_velocity) < 1e-5  # near-tangent: w ~ sqrt(2 h'' 1e-14)
    miss = find_landing(Flight(G, t0, -b1 + 1e-12, 0.0))
    assert miss.ok and miss.duration > s1 + 0.1
