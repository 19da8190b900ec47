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

from dynsys._forms import rebind
from dynsys._validate import ParameterError
from dynsys.model.hybrid import TWO_PI, excess_acceleration, next_takeoff_split, reduce_phase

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
    "hops_core",
    "jump_core",
    "hop",
    "contact_acceleration",
    "vacuum_acceleration",
    "bound_message",
    "HOPS_CHATTER",
    "HOPS_LEFT",
    "HOPS_BOUND",
    "HOPS_FAILED",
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
    Plain float arithmetic with a bounded loop (no containers), so the compiled
    step (:mod:`dynsys.step.compiled`) runs the same source.
    """
    t1 = t0 + length
    s0, s1 = math.sin(t0), math.sin(t1)
    lo, hi = min(s0, s1), max(s0, s1)
    k = math.ceil((t0 - 0.5 * math.pi) / math.pi)
    for _ in range(3):  # an interval longer than π already contains both ±1
        if 0.5 * math.pi + k * math.pi > t1:
            break
        if k % 2 == 0:
            hi = 1.0
        else:
            lo = -1.0
        k += 1
    return gamma * lo - 1.0, gamma * hi - 1.0


def vacuum_acceleration(t0: float, length: float, w_max: float, gamma: float) -> tuple[float, float]:
    """The ``acceleration`` bound of the vacuum model: :func:`acceleration_range` (no velocity dependence).

    The signature every bound passed to :func:`jump_core` shares:
    ``(t0 rad, length rad, w_max g/ω, Γ) -> (a_lo, a_hi)`` in g; at ``length = 0``
    both are the acceleration at ``t0``, here in the factored form
    :func:`~dynsys.model.hybrid.excess_acceleration` (exact next to the window edges).
    """
    if length == 0.0:
        a = excess_acceleration(t0, gamma)
        return a, a
    return acceleration_range(t0, length, gamma)


def hop(t0: float, w0: float, gamma: float, tau_s: float):
    """The exact flight of one hop: ``(ok, duration rad, landing w⁻ g/ω)`` from contact at phase t0.

    A name, not an implementation: the model layer has no flight.  Each engine
    rebinds it (``dynsys._forms.rebind``) to its own flight — the kernel's
    closed form (:func:`dynsys.step.kernel.kernel_hop`), heyoka's integrated one —
    so :func:`hops_core` is the one loop of the rule for all of them.
    """
    raise NotImplementedError("hops_core needs an engine's flight: rebind 'hop' (dynsys._forms.rebind)")


contact_acceleration = vacuum_acceleration
"""The bound :func:`jump_core` uses: the vacuum's; an engine with drag rebinds the name
(:func:`dynsys.model.drag.contact_acceleration_range`)."""


def jump_core(phase: float, w_plus: float, gamma: float, r: float, tol: float):
    """The rule (C1) with its bound (C2) as plain arithmetic: ``(accepted, T0, error, T_lo, T_hi)``.

    The one definition of the jump test (module docstring); :func:`chatter_jump`
    wraps it.  The global ``contact_acceleration(t0, length, w_max, gamma) ->
    (a_lo, a_hi)`` bounds the relative acceleration (g) on ``[t0, t0 + length]``
    (rad) for relative velocities up to ``w_max`` (g/ω) (at length 0: the
    acceleration at the impact); the vacuum's by default, rebound with drag.
    Times in rad after the impact at ``phase``.
    """
    nan = math.nan
    a = contact_acceleration(phase, 0.0, 0.0, gamma)[0]
    if not (a < 0.0) or not (w_plus > 0.0) or not (0.0 < r < 1.0):
        return False, nan, nan, nan, nan
    t0 = accumulation_time(w_plus, a, r)
    length = t0
    w_max = w_plus / r
    for _ in range(_FIXED_POINT_ITER):
        a_lo, a_hi = contact_acceleration(phase, length, w_max, gamma)
        if not (a_hi < 0.0):
            return False, nan, nan, nan, nan
        rho = a_lo / a_hi
        q_hi = r * (2.0 * rho - 1.0)
        if q_hi >= 1.0:
            return False, nan, nan, nan, nan
        upper = 2.0 * w_plus / (-a_hi * (1.0 - q_hi))
        if upper <= length:
            q_lo = r * (2.0 / rho - 1.0)
            lower = 2.0 * w_plus / (-a_lo * (1.0 - q_lo)) if q_lo > -1.0 else 0.0
            err = max(upper - t0, t0 - lower)
            return err <= tol, t0, err, lower, upper
        length = upper * (1.0 + 1e-12)
    return False, nan, nan, nan, nan


chatter_bound = jump_core
"""The vacuum rule as plain arithmetic, ``(accepted, T₀, error_bound, T_lo, T_hi)``: :func:`jump_core`
with the vacuum bound (its default ``contact_acceleration``); the compiled layer loop
(:mod:`dynsys.layer.column`) calls it under this name, so the column and the ball run
the one definition of the rule."""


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
    core = jump_core if acceleration is None else rebind(jump_core, contact_acceleration=_bound(acceleration))
    ok, t0, err, lower, upper = core(phase, w_plus, gamma, r, tol)
    return ChatterJump(t0, err, lower, upper) if ok else None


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


def follow_hops(hop, phase: float, w_minus: float, gamma: float, r: float, tau_s: float, *,
                tol: float = CHATTER_TOL, max_impacts: int = MAX_CHATTER_IMPACTS,
                acceleration=None) -> HopSequence:
    """Follow the hops after an impact outside the take-off window until they chatter or leave.

    Parameters
    ----------
    hop : callable
        ``hop(tau0, w0) -> (ok, duration, w_landing, message)``: the engine's exact
        flight from contact at phase ``tau0`` (rad, in [0, 2π)) with upward relative
        velocity ``w0`` (g/ω).  This is how every engine can use the rule.
    phase : float
        Phase of the impact, rad in [0, 2π) (with a(phase) < 0).
    w_minus : float
        Its landing relative velocity, g/ω (< 0).
    gamma, r : float
        Γ and the restitution.
    tau_s : float
        The take-off phase (rad; the drag's window start with drag): a hop that
        lands at or after the next take-off instant has left the sticking interval.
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
        Phases absolute from the impact's cycle (cycle·2π + phase), rad.
    """
    if max_impacts < 1:
        raise ParameterError("max_impacts", max_impacts, "must be >= 1")
    note = [""]

    def hop_core(t, w0, _gamma, _tau_s):
        ok, dur, w_new, msg = hop(t, w0)
        note[0] = msg
        return ok, dur, w_new

    import numpy as np

    rec = np.empty((4, max_impacts))
    over = {"hop": hop_core}
    if acceleration is not None:
        over["contact_acceleration"] = _bound(acceleration)
    out, n, cyc, t, w, acc, err, _, _ = rebind(hops_core, **over)(phase, w_minus, gamma, tau_s, r, tol,
                                                                    max_impacts, rec, 0)
    from dynsys.model.hybrid import TWO_PI

    phases = tuple((rec[2, :n] * TWO_PI + rec[0, :n]).tolist())
    vels = tuple(rec[1, :n].tolist())
    durs = tuple(rec[3, :n].tolist())
    if out == HOPS_CHATTER:
        msg = "" if err != 0.0 else "grazing landing outside the window: at rest on the plate"
        return HopSequence("chatter", phases, vels, durs, cyc * TWO_PI + acc, err, msg)
    if out == HOPS_LEFT:
        return HopSequence("left", phases, vels, durs)
    if out == HOPS_FAILED:
        return HopSequence("failed", phases, vels, durs, message=note[0])
    return HopSequence("bound", phases, vels, durs, message=bound_message(max_impacts, t, w))


def bound_message(max_impacts: int, t: float, w: float) -> str:
    """The message of a chatter that reached its bound of exact hops."""
    return (f"chatter bound of {max_impacts} exact hops reached at phase {t:.17g} rad "
            f"(|w| = {abs(w):.3g} g/ω)")


def _bound(acceleration):
    """``contact_acceleration`` for :func:`chatter_jump`'s ``acceleration(t0, length, w_max)``."""
    return lambda t0, length, w_max, _gamma: acceleration(t0, length, w_max)


HOPS_CHATTER: int = 0
"""Outcome code of :func:`hops_core`: the hops accumulate before the take-off instant (the jump is accepted)."""
HOPS_LEFT: int = 1
"""Outcome code: a hop reached the take-off instant (no chatter; every hop an ordinary impact)."""
HOPS_BOUND: int = 2
"""Outcome code: the bound of exact hops was reached first."""
HOPS_FAILED: int = 3
"""Outcome code: a flight (the engine's ``hop``) failed."""


def hops_core(phase, w_minus, gamma, tau_s, r, tol, max_impacts, rec, base):
    """The hops after an impact outside the window, as plain arithmetic (the one loop of the rule).

    The global ``hop(t0, w0, gamma, tau_s) -> (ok, duration, w_landing)`` is the
    engine's flight from contact at phase t0 (rad, in [0, 2π)) with upward relative
    velocity w0 (g/ω) (rebound per engine, :func:`hop`); :func:`jump_core` tests
    the jump at every impact where the estimate (C1) accumulates before the next
    take-off instant (``tau_s``: the window start).  Each hop starts from its
    impact's reduced phase and its take-off instant is recomputed there, so the
    sequence from any hop on is exactly the scan from that hop's impact (the map
    steps after it can reuse the hops, :func:`dynsys.step.kernel.compose_core`).

    Hop ``j`` (0-based) is written to column ``base + j`` of ``rec`` (shape (4, N))
    where that column exists: its landing phase mod 2π (rad), w⁻ (g/ω), whole
    cycles from the first impact's cycle, and its duration (rad).

    Returns
    -------
    tuple
        ``(outcome, n, cycles, t, w, accumulation, error_bound, first_duration, first_w)``:
        :data:`HOPS_CHATTER` / :data:`HOPS_LEFT` / :data:`HOPS_BOUND` /
        :data:`HOPS_FAILED`, the exact hops computed, the last impact (whole cycles
        from the first one's, phase rad, w⁻ g/ω), the accumulation phase in that
        cycle's frame and its bound (C2) (rad; NaN unless chatter), and the first
        hop's flight time (rad) and landing velocity.
    """
    nan = math.nan
    t, w = phase, w_minus
    cyc = 0
    first_d, first_w = nan, nan
    n_rec = rec.shape[1]
    k, ts = next_takeoff_split(t, gamma, tau_s)
    takeoff = k * TWO_PI + ts
    for n in range(max_impacts):
        w_plus = -r * w
        # the jump is tested only where the constant-acceleration estimate (C1) accumulates
        # before the take-off (otherwise it could not be accepted): one evaluation of a
        a = contact_acceleration(t, 0.0, 0.0, gamma)[0]
        if a < 0.0 and w_plus > 0.0 and t + accumulation_time(w_plus, a, r) < takeoff:
            ok, dur, err, _, _ = jump_core(t, w_plus, gamma, r, tol)
            if ok and t + dur < takeoff:
                return HOPS_CHATTER, n, cyc, t, w, t + dur, err, first_d, first_w
        ok, dur, w_new = hop(t, w_plus, gamma, tau_s)
        if not ok:
            return HOPS_FAILED, n, cyc, t, w, nan, nan, first_d, first_w
        if n == 0:
            first_d, first_w = dur, w_new
        t_end = t + dur
        k1, ph = reduce_phase(t_end)
        j = base + n
        if 0 <= j < n_rec:
            rec[0, j] = ph
            rec[1, j] = w_new
            rec[2, j] = cyc + k1
            rec[3, j] = dur
        if t_end >= takeoff:
            return HOPS_LEFT, n + 1, cyc + k1, ph, w_new, nan, nan, first_d, first_w
        cyc += k1
        t, w = ph, w_new
        if w == 0.0:
            # a grazing landing outside the window: the ball is at rest on the plate
            return HOPS_CHATTER, n + 1, cyc, t, w, t, 0.0, first_d, first_w
        k, ts = next_takeoff_split(t, gamma, tau_s)
        takeoff = k * TWO_PI + ts
    return HOPS_BOUND, max_impacts, cyc, t, w, nan, nan, first_d, first_w
