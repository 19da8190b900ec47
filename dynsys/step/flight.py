"""The closed-form free flight and the landing solve: one definition, three forms.

This is the paper's Eqs. (3)-(4) and (10)-(11) in dimensionless form, written
for the gap ``h(s) = y_ball - y_plate`` a time ``s`` (rad) after a departure at
phase ``tau0`` with gap ``h0`` (g/ω²) and relative velocity ``w0`` (g/ω):

    h(s) = h0 + w0 s + a0 s²/2 + Γ sin(tau0) C(s) + Γ cos(tau0) S(s)

with ``a0 = Γ sin tau0 - 1`` (factored form, :func:`dynsys.model.hybrid.excess_acceleration`),
``S(s) = s - sin s`` and ``C(s) = 1 - cos s - s²/2``.

Forms
-----
The formulas are written ONCE, as plain arithmetic on their arguments
(``_short_flight``, ``_long_flight``, :func:`series_s`), so the same code
evaluates Python floats, numpy arrays and heyoka expressions.  Only the choice
between the two branches differs by form: an ``if`` (:func:`gap_and_rate`),
a mask (:func:`gap_and_rate_array`), ``hy.select`` (:func:`gap_and_rate_expr`).

* short flights, ``s < SERIES_LIMIT``: S and C by their series (no cancellation:
  ``C(s) = -2 S(s/2) (s/2 + sin(s/2))``), so the gap of a short flight keeps its
  relative accuracy (Γ → 1⁺);
* long flights: the same quantity as ball height minus plate height,
  ``h0 + (w0 + Γ cos tau0 - s/2) s + 2 sin(s/2) (Γ sin tau0 sin(s/2) - Γ cos tau0 cos(s/2))``,
  which avoids the cancellation of ``a0 s²/2`` against ``Γ sin tau0 · s²/2``.

The landing solve
-----------------
The landing is the first ``s > 0`` where h crosses zero downward.
``h'' = Γ sin(tau0 + s) - 1`` changes sign only at the known phases
tau_s + 2πk and tau_e + 2πk, so [0, s_max] splits into *pieces* on which h is
convex (inside the take-off window) or concave.  On a concave piece with
h(a) > 0 a landing exists iff h(b) <= 0, and Newton from b decreases
monotonically onto it; on a convex piece Newton from a (h'(a) < 0) increases
monotonically onto the first root, or proves there is none (the tangent, which
lies below h, stays positive to the piece end, or h' turns positive above
zero).  A piece that Newton does not settle within :data:`dynsys.step.limits.NEWTON_MAX_ITER`
(near tangency) falls back to bisection on a guaranteed bracket.  No scan with
a step size is involved, so a near-tangent (grazing) landing cannot be stepped
over.

Only pieces where the ball is inside the plate's band [-Γ, Γ] are examined: above
Γ the gap is positive, and the plate sweeps the whole band once per cycle, so a
ball inside the band is met within 2π.  A flight thus needs at most two
stretches of at most one cycle each (going up through the band, and coming down
into it), whatever Γ: time and memory per landing are O(1), also at Γ = 1e10.
"""

from __future__ import annotations

import dataclasses
import math

from dynsys.model.hybrid import TWO_PI, WINDOW_EDGE_TOL, excess_acceleration, takeoff_phase, _C1, _C2
from dynsys.step.limits import BAND_PIECES_MAX, BISECT_MAX_ITER, NEWTON_MAX_ITER

__all__ = [
    "SERIES_LIMIT",
    "NEWTON_STEP_RTOL",
    "series_s",
    "s_minus_sin",
    "one_minus_cos_minus_half_sq",
    "gap_and_rate",
    "gap_and_rate_array",
    "gap_and_rate_expr",
    "Flight",
    "Landing",
    "find_landing",
    "land",
    "land_core",
    "LANDED",
    "LANDED_AT_START",
    "LANDED_LEADING_ORDER",
    "NO_LANDING",
    "LAND_MESSAGES",
]

SERIES_LIMIT: float = 1.5
"""Flights shorter than this (rad) use the series of S(s) = s - sin s."""

NEWTON_STEP_RTOL: float = 4e-16
"""Relative Newton step (a few ulp) below which an iterate is converged."""

_TINY_W = 1e-100  # g/ω; below it a flight from contact is solved to leading order
# (-1)^(k+1) / (2k+1)!, k = 13..1 (highest first: Horner order), for s - sin s
_S_COEFFS = tuple((-1.0) ** (k + 1) / math.factorial(2 * k + 1) for k in range(13, 0, -1))
_PI = math.pi
_sin, _cos, _sqrt, _floor = math.sin, math.cos, math.sqrt, math.floor
_CYCLE_CAP = TWO_PI * (1.0 + 1e-12) + 1e-9  # one plate cycle, with room for rounding


# -----------------------------------------------------------------------------
# the gap: one definition (generic arithmetic), three forms
# -----------------------------------------------------------------------------


def series_s(x):
    """``s - sin s`` by its Taylor series (|s| < 1.5: no cancellation); any numeric type.

    Works on floats, numpy arrays and heyoka expressions alike (only ``*`` and ``+``).
    """
    x2 = x * x
    acc = x2 * _S_COEFFS[0] + _S_COEFFS[1]
    for c in _S_COEFFS[2:]:
        acc = acc * x2 + c
    return acc * x2 * x


def _short_flight(s, half, sh, h0, w0, a0, gs, gc):
    """(h, h') of a short flight: Eq. (3)/(10) with S, C by series (generic arithmetic)."""
    S = series_s(s)
    C = -2.0 * series_s(half) * (half + sh)
    return h0 + w0 * s + 0.5 * a0 * s * s + gs * C + gc * S, w0 + a0 * s - gs * S + gc * 2.0 * sh * sh


def _long_flight(s, sh, ch, h0, w0, gs, gc):
    """(h, h') of a long flight: ball height minus plate height (generic arithmetic).

    ``h = h0 + (w0 + Γ cos τ0) s - s²/2 + Γ sin τ0 (1 - cos s) - Γ cos τ0 sin s``,
    ``h' = w0 - s + Γ sin τ0 sin s + Γ cos τ0 (1 - cos s)``, with
    ``1 - cos s = 2 sin²(s/2)`` and ``sin s = 2 sin(s/2) cos(s/2)``.
    """
    return (h0 + (w0 + gc - 0.5 * s) * s + 2.0 * sh * (gs * sh - gc * ch),
            (w0 - s) + 2.0 * sh * (gs * ch + gc * sh))


def gap_and_rate(s: float, h0: float, w0: float, a0: float, gs: float, gc: float) -> tuple[float, float]:
    """Scalar gap h(s) (g/ω²) and rate h'(s) (g/ω) of a flight (Eq. (3)/(10) and (4)/(11)).

    ``a0 = Γ sin τ0 - 1``, ``gs = Γ sin τ0``, ``gc = Γ cos τ0`` of the departure phase τ0.
    """
    half = 0.5 * s
    sh = _sin(half)
    if s < SERIES_LIMIT:
        return _short_flight(s, half, sh, h0, w0, a0, gs, gc)
    return _long_flight(s, sh, _cos(half), h0, w0, gs, gc)


def gap_and_rate_array(s, h0, w0, a0, gs, gc):
    """:func:`gap_and_rate` on numpy arrays (same formulas; the branch by mask)."""
    import numpy as np

    half = 0.5 * s
    sh = np.sin(half)
    ch = np.cos(half)
    h, dh = _long_flight(s, sh, ch, h0, w0, gs, gc)
    small = s < SERIES_LIMIT
    if small.any():
        def pick(x):
            return x[small] if np.ndim(x) else x

        hs, dhs = _short_flight(s[small], half[small], sh[small], pick(h0), pick(w0), pick(a0), pick(gs), pick(gc))
        h = np.array(h, copy=True)
        dh = np.array(dh, copy=True)
        h[small] = hs
        dh[small] = dhs
    return h, dh


def gap_and_rate_expr(hy, s, h0, w0, a0, gs, gc):
    """:func:`gap_and_rate` as heyoka expressions (same formulas; the branch by ``hy.select``)."""
    half = 0.5 * s
    sh, ch = hy.sin(half), hy.cos(half)
    hs, dhs = _short_flight(s, half, sh, h0, w0, a0, gs, gc)
    hl, dhl = _long_flight(s, sh, ch, h0, w0, gs, gc)
    small = hy.lt(s, SERIES_LIMIT)
    return hy.select(small, hs, hl), hy.select(small, dhs, dhl)


def s_minus_sin(s: float) -> float:
    """``s - sin s`` without cancellation for small s (dimensionless)."""
    if abs(s) >= SERIES_LIMIT:
        return s - _sin(s)
    return series_s(s)


def one_minus_cos_minus_half_sq(s: float) -> float:
    """``1 - cos s - s²/2`` without cancellation, via ``-2 S(s/2)(s/2 + sin(s/2))``."""
    half = 0.5 * s
    return -2.0 * s_minus_sin(half) * (half + _sin(half))


# -----------------------------------------------------------------------------
# the flight record
# -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, slots=True)
class Flight:
    """A free flight starting at phase ``tau0`` (rad).

    Attributes
    ----------
    gamma : float
        Γ (dimensionless).
    tau0 : float
        Departure phase, rad.  Keep it reduced (|tau0| < a few 2π) for accuracy.
    h0 : float
        Gap at departure, g/ω² (>= 0).
    w0 : float
        Relative velocity ball - plate at departure, g/ω.
    """

    gamma: float
    tau0: float
    h0: float = 0.0
    w0: float = 0.0

    def _coeffs(self):
        g, t0 = self.gamma, self.tau0
        return excess_acceleration(t0, g), g * _sin(t0), g * _cos(t0)

    def gap(self, s: float) -> float:
        """Gap h(s), g/ω² (dimensionless Eq. (3)/(10), left minus right side)."""
        return gap_and_rate(s, self.h0, self.w0, *self._coeffs())[0]

    def gap_rate(self, s: float) -> float:
        """Relative velocity h'(s) = V(s) - u(s), g/ω (Eq. (4)/(11) minus plate velocity)."""
        return gap_and_rate(s, self.h0, self.w0, *self._coeffs())[1]

    def gap_accel(self, s: float) -> float:
        """h''(s) = Γ sin(tau0 + s) - 1, units g."""
        return excess_acceleration(self.tau0 + s, self.gamma)

    def ball_velocity(self, s: float) -> float:
        """Absolute ball velocity V(s) = V0 - s, g/ω (Eq. (4)/(11))."""
        return self.gamma * _cos(self.tau0) + self.w0 - s

    def ball_position(self, s: float) -> float:
        """Absolute ball height, g/ω² (left side of Eq. (3)/(10))."""
        g, t0 = self.gamma, self.tau0
        return g * _sin(t0) + self.h0 + (g * _cos(t0) + self.w0) * s - 0.5 * s * s

    def max_duration(self) -> float:
        """Bound on the flight time (rad): the parabola reaches -Γ (plate's lowest point)."""
        g, t0 = self.gamma, self.tau0
        return _max_duration(g, g * _sin(t0) + self.h0, g * _cos(t0) + self.w0)


def _max_duration(g, y0, v0):
    smax = v0 + _sqrt(v0 * v0 + 2.0 * (y0 + g))
    return smax * (1.0 + 1e-12) + 1e-9


@dataclasses.dataclass(frozen=True, slots=True)
class Landing:
    """Result of :func:`find_landing`.

    Attributes
    ----------
    ok : bool
        False only if no sign change was found (cannot happen for a valid
        flight; reported rather than hidden).
    duration : float
        Flight time s (rad); the impact phase is ``tau0 + duration``.
    relative_velocity : float
        h'(s) at landing, g/ω (<= 0).
    grazing : bool
        The landing is at a local minimum of the gap (tangential contact).
    message : str
    """

    ok: bool
    duration: float
    relative_velocity: float
    grazing: bool
    message: str = ""


def find_landing(fl: Flight, tau_s: float | None = None) -> Landing:
    """First downward zero of the gap after departure (the next impact).

    Parameters
    ----------
    fl : Flight
        The flight (departure phase, gap and relative velocity).
    tau_s : float, optional
        Take-off phase; computed from Γ if omitted.

    Returns
    -------
    Landing
        ``duration`` in rad, ``relative_velocity`` in g/ω.
    """
    if tau_s is None:
        tau_s = takeoff_phase(fl.gamma)
    return Landing(*land(fl.gamma, fl.tau0, fl.h0, fl.w0, tau_s))


# -----------------------------------------------------------------------------
# the landing solve (scalar)
# -----------------------------------------------------------------------------


def _first_k(lim, d):
    """Smallest k with (d + 2πk) > lim: the next break of one kind (Cody-Waite 2π)."""
    k = _floor((lim - d) / TWO_PI) + 1
    if (d + k * _C1) + k * _C2 <= lim:
        k += 1
    elif (d + (k - 1) * _C1) + (k - 1) * _C2 > lim:
        k -= 1  # rounding of the floor can skip a break just above lim
    return k


def _bisect(i, lo, hi, h0, w0, a0, gs, gc):
    """Bisection on component i (0: h, 1: h') of the gap over [lo, hi], sign(f(lo)) != sign(f(hi)).

    Returns the end on the side of hi's sign (the root to rounding); bounded by
    :data:`BISECT_MAX_ITER`.
    """
    f_lo = gap_and_rate(lo, h0, w0, a0, gs, gc)[i]
    pos = f_lo > 0.0
    for _ in range(BISECT_MAX_ITER):
        m = 0.5 * (lo + hi)
        if m <= lo or m >= hi:
            break
        fm = gap_and_rate(m, h0, w0, a0, gs, gc)[i]
        if fm == 0.0:
            return m
        if (fm > 0.0) == pos:
            lo = m
        else:
            hi = m
    return hi


def _concave(a, b, hb, dhb, h0, w0, a0, gs, gc):
    """Landing on a concave piece [a, b] with h(a) > 0 >= h(b): Newton from b (monotone)."""
    x, h, dh = b, hb, dhb
    for _ in range(NEWTON_MAX_ITER):
        if h == 0.0:
            return x, dh
        if not dh < 0.0:
            break
        step = h / dh
        xn = x - step
        if not (a < xn < x):
            return x, dh  # a step that does not move left is at rounding level
        x = xn
        h, dh = gap_and_rate(x, h0, w0, a0, gs, gc)
        if abs(step) <= NEWTON_STEP_RTOL * x:
            return x, dh
    # not settled (near tangency): the guaranteed bracket [a, x]
    x = _bisect(0, a, x, h0, w0, a0, gs, gc)
    return x, gap_and_rate(x, h0, w0, a0, gs, gc)[1]


def _convex(a, c, ha, dha, h0, w0, a0, gs, gc):
    """First landing on a convex piece [a, c] with h(a) > 0, h'(a) < 0: (found, s, h'(s)).

    Newton from a increases monotonically (the tangent lies below h): it reaches
    the first root, or proves none (tangent positive at c, or h' >= 0 above
    zero), then ``found`` is False.
    """
    x, h, dh = a, ha, dha
    for _ in range(NEWTON_MAX_ITER):
        if h <= 0.0:
            return True, x, dh
        if dh >= 0.0:
            return False, x, dh  # the minimum is passed above zero
        step = h / dh
        xn = x - step
        if xn > c:
            return False, x, dh  # the tangent, below h, is still > 0 at the piece end
        if not xn > x:
            return True, x, dh
        x = xn
        h, dh = gap_and_rate(x, h0, w0, a0, gs, gc)
        if abs(step) <= NEWTON_STEP_RTOL * x:
            return True, x, dh
    # not settled (near a double root): bracket the minimum (h' increases on the piece)
    hc, dhc = gap_and_rate(c, h0, w0, a0, gs, gc)
    if dhc <= 0.0:
        if hc > 0.0:
            return False, c, dhc
        end = c
    else:
        end = _bisect(1, x, c, h0, w0, a0, gs, gc)
        if gap_and_rate(end, h0, w0, a0, gs, gc)[0] > 0.0:
            return False, end, 0.0
    x = _bisect(0, x, end, h0, w0, a0, gs, gc)
    return True, x, gap_and_rate(x, h0, w0, a0, gs, gc)[1]


def _stretches(g, y0, v0, smax):
    """The (at most two) time stretches of a flight in which it can land (ball inside [-Γ, Γ]).

    Always two ``(lo, hi)`` pairs (a fixed shape, so that the compiled form of
    :func:`land_core` types it); an absent stretch is ``(0, 0)``, which the
    solve skips (it ends before anything is left to examine).
    """
    if y0 > g:
        # starts above the band: first back at height Γ on the way down
        s2 = v0 + _sqrt(v0 * v0 + 2.0 * (y0 - g))
        return (s2 * (1.0 - 1e-12) - 1e-9, min(s2 + _CYCLE_CAP, smax)), (0.0, 0.0)
    disc = v0 * v0 - 2.0 * (g - y0)
    if v0 > 0.0 and disc > 0.0:
        r = _sqrt(disc)
        s1 = 2.0 * (g - y0) / (v0 + r)  # up through the band top (stable form)
        s2 = v0 + r  # back down through it
        e1 = min(s1 * (1.0 + 1e-12) + 1e-9, _CYCLE_CAP)
        return (0.0, e1), (s2 * (1.0 - 1e-12) - 1e-9, min(s2 + _CYCLE_CAP, smax))
    return (0.0, min(_CYCLE_CAP, smax)), (0.0, 0.0)


LANDED: int = 0
"""Outcome code of :func:`land_core`: a landing after a flight."""
LANDED_AT_START: int = 1
"""Outcome code: the gap closes at the start time (an impact now)."""
LANDED_LEADING_ORDER: int = 2
"""Outcome code: a flight from contact with a vanishing upward velocity, solved to leading order."""
NO_LANDING: int = 3
"""Outcome code: no sign change found (cannot happen for a valid flight; reported)."""
LAND_MESSAGES = ("", "impact at the start time", "vanishing upward velocity: leading-order landing",
                 "no landing found before the parabola passed -Γ")
"""The message of each outcome code of :func:`land_core`."""


def land(g: float, tau0: float, h0: float, w0: float, tau_s: float):
    """The landing solve: ``(ok, duration, relative_velocity, grazing, message)``.

    :func:`land_core` with its outcome code turned into ``ok`` and a message.

    Parameters
    ----------
    g : float
        Γ.
    tau0 : float
        Departure phase, rad (reduced).
    h0, w0 : float
        Gap (g/ω², >= 0) and relative velocity (g/ω) at departure.
    tau_s : float
        Take-off phase of Γ (rad).

    Returns
    -------
    tuple
        As the fields of :class:`Landing` (duration in rad, velocity in g/ω).
    """
    code, s, w, grazing = land_core(g, tau0, h0, w0, tau_s)
    return code != NO_LANDING, s, w, grazing, LAND_MESSAGES[code]


def land_core(g: float, tau0: float, h0: float, w0: float, tau_s: float):
    """The landing solve as pure arithmetic: ``(code, duration, relative_velocity, grazing)``.

    The one definition of the solve (module docstring).  It uses only float
    arithmetic, ``math`` functions and the scalar gap :func:`gap_and_rate`, so the
    same source also runs compiled (:mod:`dynsys.step.compiled` jits it
    unchanged).  ``code`` is :data:`LANDED`, :data:`LANDED_AT_START`,
    :data:`LANDED_LEADING_ORDER` or :data:`NO_LANDING` (its message:
    ``LAND_MESSAGES[code]``); the arguments and the other fields are those of
    :func:`land` (rad, g/ω², g/ω).
    """
    tau_e = _PI - tau_s
    gs = g * _sin(tau0)
    gc = g * _cos(tau0)
    a0 = -2.0 * g * _sin(0.5 * (tau0 - tau_s)) * _sin(0.5 * (tau0 - tau_e))
    if h0 == 0.0 and 0.0 < w0 < _TINY_W and a0 < 0.0:
        # from contact with a vanishing upward velocity: w0 s + a0 s²/2 = 0 to
        # relative O(s); the general path would underflow s² (w0 < 1e-160)
        return LANDED_LEADING_ORDER, 2.0 * w0 / -a0, -w0, False
    y0 = gs + h0
    v0 = gc + w0
    d_s, d_e = tau_s - tau0, tau_e - tau0
    smax = _max_duration(g, y0, v0)
    if h0 <= 0.0:
        # In contact at the start: an impact now only if the gap closes
        # immediately; with w0 = 0 the sign of h'' on the first piece decides
        # (covers the double/triple roots at departure).
        if w0 < 0.0:
            return LANDED_AT_START, 0.0, w0, False
        if w0 == 0.0:
            ks, ke = _first_k(WINDOW_EDGE_TOL, d_s), _first_k(WINDOW_EDGE_TOL, d_e)
            t_s = (d_s + ks * _C1) + ks * _C2
            t_e = (d_e + ke * _C1) + ke * _C2
            if t_s < t_e and gap_and_rate(min(t_s, smax), h0, w0, a0, gs, gc)[0] < 0.0:
                return LANDED_AT_START, 0.0, 0.0, False
    last = 0.0  # pieces before `last` are done
    for lo, hi in _stretches(g, y0, v0, smax):  # two, the second possibly empty
        if hi <= last:
            continue
        if lo <= 0.0:
            # at the start a sign change of h'' within WINDOW_EDGE_TOL splits nothing
            a, ha, dha = 0.0, h0, w0
            lim = WINDOW_EDGE_TOL
        else:
            # from the break before lo (h > 0 there: the ball is above the band)
            a = max(_prev_break(lo, d_s, d_e), last)
            ha, dha = gap_and_rate(a, h0, w0, a0, gs, gc)
            lim = a
        # the breaks of h'' after a, by kind: d + 2πk (tau_s: convex begins; tau_e: concave begins)
        ks, ke = _first_k(lim, d_s), _first_k(lim, d_e)
        for _ in range(BAND_PIECES_MAX):
            if a >= hi:
                break
            t_s = (d_s + ks * _C1) + ks * _C2
            t_e = (d_e + ke * _C1) + ke * _C2
            if t_e < t_s:
                # convex piece [a, t_e] (inside the take-off window)
                ke += 1
                b = min(t_e, smax)
                if dha < 0.0 and ha > 0.0:
                    found, s, d = _convex(a, b, ha, dha, h0, w0, a0, gs, gc)
                    if found:
                        return LANDED, s, min(d, 0.0), d >= 0.0
                hb, dhb = gap_and_rate(b, h0, w0, a0, gs, gc)
            else:
                # concave piece [a, t_s]: a landing iff h(t_s) <= 0
                ks += 1
                b = min(t_s, smax)
                hb, dhb = gap_and_rate(b, h0, w0, a0, gs, gc)
                if hb <= 0.0:
                    s, d = _concave(a, b, hb, dhb, h0, w0, a0, gs, gc)
                    return LANDED, s, min(d, 0.0), d >= 0.0
            a, ha, dha = b, hb, dhb
            if b >= smax:
                break
        last = a
    return NO_LANDING, smax, 0.0, False


def _prev_break(lo, d_s, d_e):
    """Last time <= lo where h'' changes sign (0 if none), breaks at d + 2πk."""
    best = 0.0
    for d in (d_s, d_e):
        k = _first_k(lo, d) - 1
        t = (d + k * _C1) + k * _C2
        if t > best:
            best = t
    return best
