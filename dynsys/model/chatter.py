"""Chattering: the accumulation of impacts of a ball with restitution r > 0.

Units: phase tau = ω t (rad), velocities g/ω, accelerations g (dimensionless,
see :mod:`dynsys.model.hybrid`).  Impact law (Luck & Mehta, PRE 48, 3988
(1993)): ``w⁺ = -r w⁻`` for the relative velocity ``w = v - Γ cos tau``.

The rule
--------
After an impact at phase φ where the plate pulls away slower than gravity,
``a(φ) = Γ sin φ - 1 < 0`` (outside the take-off window of Eq. (1)), a ball
that rebounds with a small ``w⁺ = w_0`` makes short hops.  For a *constant*
relative acceleration ``a < 0`` a hop from contact with upward velocity ``w``
lasts ``2 w/|a|`` and lands with ``-w``; the rebound is ``r w``.  The hops
form a geometric sequence that accumulates after

    T₀ = Σ_k 2 r^k w_0 / |a| = 2 w_0 / (|a| (1 - r))                (C1)

at which point the ball is at rest on the plate (sticking, as in the paper's
r = 0 model) until the next take-off instant tau_s + 2πk.

The bound
---------
The relative acceleration is not constant: ``a(tau) = Γ sin tau - 1`` varies.
Let ``[a_lo, a_hi]`` (both < 0) bound it on an interval [φ, φ + L] and
``ρ = a_lo/a_hi >= 1``.  For one hop from contact with upward velocity w the
gap is ``h(s) = w s + ∫₀ˢ (s-u) a(u) du``, so ``w s + a_lo s²/2 <= h(s) <=
w s + a_hi s²/2``: the hop lasts between ``2w/|a_lo|`` and ``2w/|a_hi|``, and
its landing speed ``|w'| = ∫₀^{s*} |a| - w`` lies in ``[w (2/ρ - 1), w (2ρ - 1)]``.
The rebound ratio per hop is therefore in ``[q_lo, q_hi] = [r(2/ρ - 1), r(2ρ - 1)]``
and, if ``q_hi < 1``,

    T_lo = 2 w_0 / (|a_lo| (1 - q_lo)) <= T <= 2 w_0 / (|a_hi| (1 - q_hi)) = T_hi    (C2)

rigorously, provided the whole sequence stays in [φ, φ + L], i.e. ``T_hi <= L``.
:func:`chatter_jump` evaluates (C1) and (C2) with ``L = T_hi`` found by a
short fixed-point iteration; it accepts the jump only if (C2) holds and
``max(T_hi - T₀, T₀ - T_lo) <= tol``.  Since ``ρ - 1 = O(Γ T/|a|)``, the bound
shrinks like ``w_0²``: a few exact hops always bring it below ``tol``.

The error bound concerns only the recorded accumulation instant: the ball then
sticks until tau_s, which the bound guarantees is later than the accumulation
(``a < 0`` on the whole interval), so the motion after the chatter is exact.

Bounds on loops
---------------
:data:`MAX_CHATTER_IMPACTS` bounds the exact hops computed in one chatter
sequence; :func:`follow_hops` reports ``"bound"`` when it is reached (the
caller's result must say so).
"""

from __future__ import annotations

import dataclasses
import math

from dynsys._validate import ParameterError
from dynsys.model.hybrid import excess_acceleration, takeoff_phase

__all__ = [
    "CHATTER_TOL",
    "MAX_CHATTER_IMPACTS",
    "ChatterJump",
    "HopSequence",
    "accumulation_time",
    "acceleration_range",
    "chatter_jump",
    "chatter_bound",
    "follow_hops",
]

CHATTER_TOL: float = 1e-12
"""Largest accepted bound (rad) on the error of the accumulation instant (C2)."""

MAX_CHATTER_IMPACTS: int = 100_000
"""Bound on the exact hops computed in one chatter sequence (r = 0.99 needs ~3000)."""

_FIXED_POINT_ITER = 8  # iterations of L -> T_hi(L); converges in 2-3 when the bound is tight


def accumulation_time(w_plus: float, a: float, r: float) -> float:
    """Rule (C1): time (rad) for hops from upward velocity ``w_plus`` (g/ω) to accumulate.

    Parameters
    ----------
    w_plus : float
        Upward relative velocity after the impact, g/ω (> 0).
    a : float
        Relative acceleration Γ sin φ - 1 at the impact, g (< 0).
    r : float
        Restitution, in [0, 1).
    """
    return 2.0 * w_plus / (-a * (1.0 - r))


def acceleration_range(t0: float, length: float, gamma: float) -> tuple[float, float]:
    """(min, max) of ``a(tau) = Γ sin tau - 1`` (g) over ``[t0, t0 + length]`` (rad), exactly.

    The extremes are at the ends or at the interior extrema of sin (π/2 + kπ).
    Plain scalar arithmetic, so that the compiled layer loop (:mod:`dynsys.layer.column`)
    runs this very function.
    """
    t1 = t0 + length
    s0, s1 = math.sin(t0), math.sin(t1)
    lo, hi = min(s0, s1), max(s0, s1)
    k = math.ceil((t0 - 0.5 * math.pi) / math.pi)
    n = 2
    while 0.5 * math.pi + k * math.pi <= t1:
        x = 1.0 if k % 2 == 0 else -1.0
        lo, hi = min(lo, x), max(hi, x)
        k += 1
        n += 1
        if n > 4:  # an interval longer than π contains both ±1 already
            break
    return gamma * lo - 1.0, gamma * hi - 1.0


@dataclasses.dataclass(frozen=True, slots=True)
class ChatterJump:
    """An accepted jump to the accumulation point (:func:`chatter_jump`).

    Attributes
    ----------
    duration : float
        T₀ of (C1), rad after the impact.
    error_bound : float
        ``max(T_hi - T₀, T₀ - T_lo)`` of (C2), rad.
    lower, upper : float
        T_lo and T_hi of (C2), rad.
    """

    duration: float
    error_bound: float
    lower: float
    upper: float


def chatter_jump(phase: float, w_plus: float, gamma: float, r: float, *,
                 tol: float = CHATTER_TOL, acceleration=None) -> ChatterJump | None:
    """The jump to the accumulation point, if (C2) proves it within ``tol``; else None.

    Parameters
    ----------
    phase : float
        Impact phase φ, rad (any real; only sin enters).
    w_plus : float
        Rebound relative velocity ``-r w⁻ > 0``, g/ω.
    gamma : float
        Γ (dimensionless).
    r : float
        Restitution in (0, 1).
    tol : float
        Largest accepted error bound, rad.
    acceleration : callable, optional
        ``acceleration(t0, length, w_max) -> (a_lo, a_hi)``: bounds (g) on the
        relative acceleration over ``[t0, t0 + length]`` (rad) for relative
        velocities in ``[-w_max, w_max]`` (g/ω).  Default: the vacuum
        :func:`acceleration_range` (no velocity dependence).  An engine with a
        velocity-dependent force (drag, :func:`dynsys.model.drag.contact_acceleration_range`)
        passes its own; the rule and the bound (C2) are unchanged, with
        ``w_max = w_plus / r``, which bounds every relative velocity of the sequence
        (a rebound never exceeds ``w_plus`` once ``q_hi < 1``, a landing never
        exceeds ``w_plus / r``).

    Returns
    -------
    ChatterJump or None
        None when a(φ) >= 0, the bound (C2) does not close (``q_hi >= 1``, or the
        interval needed reaches ``a >= 0``), or it is wider than ``tol``.
    """
    if acceleration is None:
        ok, t0, err, lower, upper = chatter_bound(phase, w_plus, gamma, r, tol)
        return ChatterJump(t0, err, lower, upper) if ok else None
    a = acceleration(phase, 0.0, 0.0)[0]
    if not (a < 0.0) or not (w_plus > 0.0) or not (0.0 < r < 1.0):
        return None
    t0 = accumulation_time(w_plus, a, r)
    length = t0
    w_max = w_plus / r
    for _ in range(_FIXED_POINT_ITER):
        a_lo, a_hi = acceleration(phase, length, w_max)
        done, ok, err, lower, upper, length = _bound_step(w_plus, r, tol, t0, a_lo, a_hi, length)
        if done:
            return ChatterJump(t0, err, lower, upper) if ok else None
    return None


def _bound_step(w_plus, r, tol, t0, a_lo, a_hi, length):
    """One step of the fixed point L -> T_hi(L) of (C2), given the bounds [a_lo, a_hi] on [φ, φ + L].

    Returns ``(done, accepted, error_bound, T_lo, T_hi, next_L)``: ``done`` when the
    bound closed (``accepted`` if within ``tol``) or cannot close.
    """
    nan = math.nan
    if not (a_hi < 0.0):
        return True, False, nan, nan, nan, length
    rho = a_lo / a_hi
    q_hi = r * (2.0 * rho - 1.0)
    if q_hi >= 1.0:
        return True, False, nan, nan, nan, length
    upper = 2.0 * w_plus / (-a_hi * (1.0 - q_hi))
    if upper <= length:
        q_lo = r * (2.0 / rho - 1.0)
        lower = 2.0 * w_plus / (-a_lo * (1.0 - q_lo)) if q_lo > -1.0 else 0.0
        err = max(upper - t0, t0 - lower)
        return True, err <= tol, err, lower, upper, length
    return False, False, nan, nan, nan, upper * (1.0 + 1e-12)


def chatter_bound(phase: float, w_plus: float, gamma: float, r: float, tol: float):
    """:func:`chatter_jump` in vacuum as plain arithmetic: ``(accepted, T₀, error_bound, T_lo, T_hi)``.

    The one definition of the rule (C1) with its bound (C2) for the vacuum flight
    (rad; ``accepted`` False where :func:`chatter_jump` returns None, then the other
    fields are NaN).  Floats and ``math`` only, so the compiled layer loop
    (:mod:`dynsys.layer.column`) runs this source unchanged.
    """
    nan = math.nan
    a = excess_acceleration(phase, gamma, takeoff_phase(gamma))
    if not (a < 0.0) or not (w_plus > 0.0) or not (0.0 < r < 1.0):
        return False, nan, nan, nan, nan
    t0 = accumulation_time(w_plus, a, r)
    length = t0
    for _ in range(_FIXED_POINT_ITER):
        a_lo, a_hi = acceleration_range(phase, length, gamma)
        done, ok, err, lower, upper, length = _bound_step(w_plus, r, tol, t0, a_lo, a_hi, length)
        if done:
            if ok:
                return True, t0, err, lower, upper
            break
    return False, nan, nan, nan, nan


@dataclasses.dataclass(frozen=True)
class HopSequence:
    """Result of :func:`follow_hops`.

    Attributes
    ----------
    outcome : str
        ``"chatter"`` (the hops accumulate before the next take-off instant and the
        jump was accepted), ``"left"`` (a hop reached the next take-off instant: no
        chatter), ``"bound"`` (:data:`MAX_CHATTER_IMPACTS` exact hops without either),
        or ``"failed"`` (a landing solve failed; see ``message``).
    phases : tuple of float
        Absolute phases (rad) of the exact landings computed, in order.
    velocities : tuple of float
        Their landing relative velocities w⁻ (g/ω, <= 0).
    durations : tuple of float
        Their flight times (rad).
    accumulation_phase : float
        Absolute phase of the accumulation point (rad), NaN unless ``"chatter"``.
    error_bound : float
        Bound (C2) on the error of ``accumulation_phase`` (rad).
    message : str
    """

    outcome: str
    phases: tuple
    velocities: tuple
    durations: tuple
    accumulation_phase: float = math.nan
    error_bound: float = math.nan
    message: str = ""

    @property
    def impacts(self) -> int:
        """Exact hops computed (the chatter itself has infinitely many)."""
        return len(self.phases)


def follow_hops(hop, phase: float, w_minus: float, gamma: float, r: float, takeoff: float, *,
                tol: float = CHATTER_TOL, max_impacts: int = MAX_CHATTER_IMPACTS,
                acceleration=None) -> HopSequence:
    """Follow the hops after an impact outside the take-off window until they chatter or leave.

    Parameters
    ----------
    hop : callable
        ``hop(tau0, w0) -> (ok, duration, w_landing, message)``: the engine's exact
        flight from contact at absolute phase ``tau0`` (rad) with upward relative
        velocity ``w0`` (g/ω).  This is how every engine can use the rule.
    phase : float
        Absolute phase of the impact, rad (with a(phase) < 0).
    w_minus : float
        Its landing relative velocity, g/ω (< 0).
    gamma, r : float
        Γ and the restitution.
    takeoff : float
        Absolute phase of the next take-off instant after ``phase`` (rad): a hop
        that lands at or after it has left the sticking interval.
    tol : float
        Error bound accepted for the jump, rad.
    max_impacts : int
        Bound on exact hops.
    acceleration : callable, optional
        Bounds on the relative acceleration, as in :func:`chatter_jump` (default:
        vacuum).

    Returns
    -------
    HopSequence
    """
    if max_impacts < 1:
        raise ParameterError("max_impacts", max_impacts, "must be >= 1")
    phases, vels, durs = [], [], []
    t, w = phase, w_minus
    for _ in range(max_impacts):
        w_plus = -r * w
        jump = chatter_jump(t, w_plus, gamma, r, tol=tol, acceleration=acceleration)
        if jump is not None:
            acc = t + jump.duration
            if acc < takeoff:
                return HopSequence("chatter", tuple(phases), tuple(vels), tuple(durs), acc, jump.error_bound)
        ok, dur, w_new, msg = hop(t, w_plus)
        if not ok:
            return HopSequence("failed", tuple(phases), tuple(vels), tuple(durs), message=msg)
        t, w = t + dur, w_new
        phases.append(t)
        vels.append(w)
        durs.append(dur)
        if t >= takeoff:
            return HopSequence("left", tuple(phases), tuple(vels), tuple(durs))
        if w == 0.0:
            # a grazing landing outside the window: the ball is at rest on the plate
            return HopSequence("chatter", tuple(phases), tuple(vels), tuple(durs), t, 0.0,
                               "grazing landing outside the window: at rest on the plate")
    return HopSequence("bound", tuple(phases), tuple(vels), tuple(durs),
                       message=f"chatter bound of {max_impacts} exact hops reached at phase {t:.17g} rad "
                               f"(|w| = {abs(w):.3g} g/ω)")

