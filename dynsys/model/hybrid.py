"""The hybrid system: modes, the take-off window, and the heyoka expressions.

Units: phase ``tau = ω t`` (rad), lengths g/ω², velocities g/ω, accelerations g.

State
-----
The integrator works in *relative* coordinates, the gap ``h = y - Γ sin tau``
between ball and plate and the relative velocity ``w = v - Γ cos tau``.  In
flight ``h'' = Γ sin tau - 1`` (ball falls at -1, plate accelerates at
``-Γ sin tau``).  Working with the gap instead of the ball height removes the
cancellation ``y - Γ sin tau`` between two O(Γ) numbers at every impact, and
the excess acceleration is written in the factored form

    Γ sin tau - 1 = -2 Γ sin((tau - tau_s)/2) sin((tau - tau_e)/2)

whose roots are exactly the take-off phase ``tau_s`` and the window end
``tau_e`` (runtime parameters), so it keeps full relative accuracy as Γ → 1⁺.

Modes
-----
``FLIGHT``
    ballistic; the impact event ``h = 0`` (downward) is armed.
``DEPART``
    ballistic, just after leaving the plate, while the plate still
    accelerates downward faster than g (``Γ sin tau > 1``).  The gap
    cannot vanish here (``h'' > 0``), and at the departure instant it has
    a double (instantaneous collision) or triple (take-off) root, so the
    impact event is masked until the window-end event ``tau = tau_e``
    switches to FLIGHT.  This is how dynsys deals with heyoka's
    behaviour at degenerate roots at the start time: it never asks.
``STUCK``
    moving with the plate; ``h ≡ 0`` so the impact event would be
    identically zero and is masked; the take-off event
    ``Γ sin tau - 1 = 0`` (upward), Eq. (1), is armed.

Every event equation is ``mask * f + (1 - mask)``: the constant 1 (never zero)
where the event is disarmed, so no event equation is ever identically zero.
"""

from __future__ import annotations

import enum
import math

__all__ = [
    "Mode",
    "PAR_GAMMA",
    "PAR_TAU_S",
    "PAR_TAU_E",
    "PAR_FLIGHT",
    "PAR_DEPART",
    "PAR_STUCK",
    "PAR_INV_SCALE",
    "N_PARS",
    "gap_scale",
    "WINDOW_EDGE_TOL",
    "TWO_PI",
    "takeoff_phase",
    "window_end_phase",
    "excess_acceleration",
    "plate_position",
    "plate_velocity",
    "plate_acceleration",
    "in_takeoff_window",
    "departs_immediately",
    "next_takeoff",
    "next_takeoff_split",
    "reduce_phase",
    "reduce_phase_array",
    "wrap_phase",
    "mode_parameters",
    "gamma_parameters",
    "build_equations",
    "NEAR_ONE_FORM",
]

TWO_PI = 2.0 * math.pi

# Cody-Waite split of 2π: _C1 has 33 significant bits so k*_C1 is exact for
# |k| < 2**20; the remainder carries the rest.  Used to reduce the integrator's
# time to the plate phase without accumulating k * ulp(2π) per reduction.
_C1 = float.fromhex("0x1.921fb544p+2")
_C2 = float.fromhex("0x1.0b4611a626331p-32")  # 2π - _C1; the rest is 1.4e-26

WINDOW_EDGE_TOL: float = 1e-13
"""Phase tolerance (rad) at the edges of the take-off window.

An impact within this distance of the take-off phase tau_s counts as landing
*on* the take-off instant (the ball leaves at once); within this distance of the
window end tau_e it counts as sticking.  Either choice changes the trajectory by
at most this much in phase, and it keeps the next event of the new mode from
coinciding with the start time, where root finding is ill-posed.
"""


class Mode(enum.IntEnum):
    """Modes of the hybrid system (see module docstring)."""

    FLIGHT = 0
    DEPART = 1
    STUCK = 2


# runtime parameters of the compiled integrator (hy.par[...])
PAR_GAMMA, PAR_TAU_S, PAR_TAU_E, PAR_FLIGHT, PAR_DEPART, PAR_STUCK, PAR_INV_SCALE = range(7)
N_PARS = 7


def takeoff_phase(gamma: float) -> float:
    """Take-off phase tau_s in [0, π/2): the root of Γ sin tau_s = 1, Eq. (1).

    Computed as ``atan2(1, sqrt((Γ-1)(Γ+1)))`` rather than ``arcsin(1/Γ)``:
    the two are equal, but the former keeps full relative accuracy as Γ → 1⁺
    (``1/Γ`` rounds before ``arcsin`` amplifies the rounding by 1/sqrt(Γ²-1)).

    Parameters
    ----------
    gamma : float
        Γ > 1 (dimensionless).

    Returns
    -------
    float
        Phase in rad.
    """
    return math.atan2(1.0, math.sqrt((gamma - 1.0) * (gamma + 1.0)))


def window_end_phase(gamma: float) -> float:
    """End of the take-off window tau_e = π - tau_s (rad).

    On (tau_s, tau_e) the plate accelerates downward faster than g
    (Γ sin tau > 1): a ball touching the plate leaves it at once.
    """
    return math.pi - takeoff_phase(gamma)


def excess_acceleration(tau: float, gamma: float, tau_s: float | None = None) -> float:
    """Relative acceleration of ball over plate in flight, Γ sin tau - 1 (units g).

    Positive inside the take-off window.  Uses the factored form (module
    docstring), accurate near both roots.
    """
    if tau_s is None:
        tau_s = takeoff_phase(gamma)
    tau_e = math.pi - tau_s
    return -2.0 * gamma * math.sin(0.5 * (tau - tau_s)) * math.sin(0.5 * (tau - tau_e))


def plate_position(tau, gamma):
    """Plate height Γ sin tau (g/ω²); dimensionless form of A sin 2πft."""
    import numpy as np

    return gamma * np.sin(tau)


def plate_velocity(tau, gamma):
    """Plate velocity Γ cos tau (g/ω); dimensionless form of Eqs. (2), (5), (12)."""
    import numpy as np

    return gamma * np.cos(tau)


def plate_acceleration(tau, gamma):
    """Plate acceleration -Γ sin tau (g)."""
    import numpy as np

    return -gamma * np.sin(tau)


def reduce_phase(tau: float) -> tuple[int, float]:
    """Split tau into whole cycles k and a phase in [0, 2π): tau = 2πk + phase.

    Cody-Waite reduction: the error does not grow with k (for |k| < 2**20).
    """
    k = math.floor(tau / TWO_PI)
    r = (tau - k * _C1) - k * _C2
    # rounding of tau/2π can leave r one period off near the boundaries
    if r < 0.0:
        k -= 1
        r = (tau - k * _C1) - k * _C2
    elif r >= TWO_PI:
        k += 1
        r = (tau - k * _C1) - k * _C2
    return k, r


def reduce_phase_array(tau, tau_lo=None):
    """Vectorised :func:`reduce_phase`: (k int64 array, phase array in [0, 2π)).

    ``tau_lo`` is the low part of a double-length time (heyoka's ``dtime``); it is
    added after the reduction, where it is no longer lost to rounding.
    """
    import numpy as np

    tau = np.asarray(tau, dtype=float)
    k = np.floor(tau / TWO_PI)
    r = (tau - k * _C1) - k * _C2
    if tau_lo is not None:
        r = r + np.asarray(tau_lo, dtype=float)
    for _ in range(2):
        low = r < 0.0
        high = r >= TWO_PI
        if not (low.any() or high.any()):
            break  # the usual case: nothing to correct
        k = np.where(low, k - 1.0, np.where(high, k + 1.0, k))
        r = np.where(low, r + _C1 + _C2, np.where(high, (r - _C1) - _C2, r))
    return k.astype(np.int64), r


def wrap_phase(d: float) -> float:
    """A phase difference wrapped to (-π, π] (rad)."""
    d = math.fmod(d, TWO_PI)
    if d > math.pi:
        d -= TWO_PI
    elif d <= -math.pi:
        d += TWO_PI
    return d


def in_takeoff_window(phase: float, gamma: float) -> bool:
    """True where Γ sin(phase) > 1 (strictly inside the take-off window)."""
    return excess_acceleration(phase, gamma) > 0.0


def departs_immediately(phase: float, gamma: float, tau_s: float | None = None) -> bool:
    """Does a ball that meets the plate at this phase leave it at once?

    The impact is completely inelastic, so the ball ends with the plate's
    velocity; it stays in contact unless the plate accelerates downward faster
    than g.  Inside the window (tau_s, tau_e) it leaves at once (the paper's
    *instantaneous* collision); outside it sticks until the next take-off.
    At tau_s itself it leaves (the excess acceleration is rising through zero);
    at tau_e it sticks (falling through zero).  Phases within
    :data:`WINDOW_EDGE_TOL` of an edge are given to that edge.
    """
    if tau_s is None:
        tau_s = takeoff_phase(gamma)
    # This runs in the impact callback of every impact: plain comparisons on the
    # phase mod 2π (the window is (tau_s, tau_e) with 0 < tau_s < π/2 < tau_e < π).
    ph = phase - TWO_PI * math.floor(phase / TWO_PI)
    if ph <= tau_s + WINDOW_EDGE_TOL:
        return ph >= tau_s - WINDOW_EDGE_TOL or ph >= TWO_PI + tau_s - WINDOW_EDGE_TOL
    return ph < math.pi - tau_s - WINDOW_EDGE_TOL


def next_takeoff(tau: float, gamma: float, tau_s: float | None = None) -> float:
    """Absolute phase of the first take-off instant at or after ``tau`` (rad).

    A phase within :data:`WINDOW_EDGE_TOL` *before* a take-off instant returns
    that instant (stick for that sliver); never skips a whole cycle because of
    rounding.
    """
    k, tau_s = next_takeoff_split(tau, gamma, tau_s)
    return (k * _C1 + tau_s) + k * _C2


def next_takeoff_split(tau: float, gamma: float, tau_s: float | None = None) -> tuple[int, float]:
    """:func:`next_takeoff` as (whole cycles k, tau_s): the instant is 2πk + tau_s.

    Returning tau_s itself (not a reduced sum) keeps the departure phase
    bit-identical to the take-off phase.
    """
    if tau_s is None:
        tau_s = takeoff_phase(gamma)
    k, ph = reduce_phase(tau)
    if ph - tau_s > WINDOW_EDGE_TOL:
        k += 1
    return k, tau_s


def gap_scale(gamma: float) -> float:
    """Scale σ (g/ω²) of the integrator's gap variable: min(1, (Γ-1)²).

    As Γ → 1⁺ the take-off window shrinks to width ~2√(2(Γ-1)) and the excess
    acceleration to Γ-1, so flights have gaps ~(Γ-1)²: 1e-24 g/ω² at Γ = 1+1e-12,
    far below any absolute tolerance.  The integrator therefore carries h/σ and
    w/σ, which are O(1) for every Γ; for Γ ≥ 2, σ = 1 and nothing changes.
    """
    d = gamma - 1.0
    return min(1.0, d * d)


def gamma_parameters(gamma: float) -> tuple[float, float, float]:
    """(Γ, tau_s, tau_e) as loaded into the integrator's runtime parameters."""
    tau_s = takeoff_phase(gamma)
    return gamma, tau_s, math.pi - tau_s


def mode_parameters(mode: Mode) -> tuple[float, float, float]:
    """Mask values (flight, depart, stuck) for a mode."""
    return (
        1.0 if mode == Mode.FLIGHT else 0.0,
        1.0 if mode == Mode.DEPART else 0.0,
        1.0 if mode == Mode.STUCK else 0.0,
    )


NEAR_ONE_FORM: float = 0.5
"""Below Γ - 1 = NEAR_ONE_FORM the flight equations use the factored excess
acceleration (module docstring), else the one-trigonometric shifted form of
:func:`build_equations` (half the Taylor work per step)."""


def build_equations(effects=None, *, factored: bool = False, oscillator: bool = False, gamma_scale: bool = False):
    """The heyoka system and its impact event, built from the effects selected.

    Only the pieces ``effects`` selects are built: without drag the system is
    the paper's vacuum flight and no drag term or drag parameter is created
    (so none is compiled).

    Parameters
    ----------
    effects : dynsys.config.effects.Effects, optional
        Default: the paper's model (no drag).  Restitution does not change the
        flow (it acts at impacts only), so it does not enter the equations.
    factored : bool, default False
        The form of ``Γ sin tau - 1``.  True: the factored form
        ``-2Γ sin((tau - tau_s)/2) sin((tau - tau_e)/2)`` (module docstring; full
        relative accuracy as Γ → 1⁺, two sine series per step).  False: the
        shifted form ``Γ cos tau_s sin u - Γ sin tau_s (1 - cos u)``, u = tau - tau_s,
        with ``Γ sin tau_s`` and ``Γ cos tau_s`` runtime parameters (indices
        ``par_a``, ``par_b``): one sine/cosine pair per step, exactly zero at the
        take-off instant tau = tau_s, absolute error ~Γ ulp (use it for
        Γ - 1 >= :data:`NEAR_ONE_FORM`).
    oscillator : bool, default False
        With the shifted form only: carry ``S = sin u`` and ``C = cos u``
        (u = tau - tau_s) as two more state variables (S' = C, C' = -S), so
        the system is linear with constant coefficients and time does not
        appear in it: a Taylor step needs no sine/cosine recurrences, whose
        cost grows with the square of the order (``docs/performance.md``).
        Whoever sets the time sets S and C with it (``S = sin(tau - tau_s)``,
        ``C = cos(tau - tau_s)``); integrated for a few cycles from such a
        reset they stay within ~1e-15 of the exact values.
    gamma_scale : bool, default False
        Multiply the plate's motion by a runtime parameter λ (index
        ``par_gamma_scale``, loaded as 1): ``Γ sin tau - 1`` becomes
        ``λ (Γ sin tau - 1) + (λ - 1)`` = λΓ sin tau - 1 and the plate velocity
        ``λ Γ cos tau``.  At fixed time and fixed tau_s, tau_e, σ this is the model
        at Γ' = λΓ exactly, so ``∂/∂Γ = (1/Γ) ∂/∂λ`` at λ = 1: the parameter the
        variational equations differentiate for the Γ columns of a map step
        (``docs/engine-heyoka.md``).  Differentiating ``hy.par[PAR_GAMMA]`` or the
        shifted form's coefficients instead would be wrong: the forms tie their
        constant term to Γ sin tau_s = 1.

    Returns
    -------
    dict
        ``sys`` (list of (var, rhs) pairs for the scaled gap h/σ and relative
        velocity w/σ, σ = :func:`gap_scale`), ``vars`` (h, w), ``oscillator`` (True if S, C
        are state variables 3 and 4), ``impact`` (the
        impact event, armed by ``hy.par[PAR_FLIGHT]``, downward crossings),
        ``apex`` (quadratic drag only: the ball's absolute velocity
        v = σ w + Γ cos tau, whose downward zero flips the drag's sign; else
        None), ``drag`` (the law or None), ``par_drag`` / ``par_drag_sign``
        (indices of the dimensionless coefficient β or κ and of sign(v), or
        None), ``par_a`` / ``par_b`` (indices of Γ sin tau_s and Γ cos tau_s, the
        shifted form's coefficients; they reuse the slots of the retired
        DEPART/STUCK masks), ``par_gamma_scale`` (index of λ, or None) and
        ``n_pars`` (length of the parameter vector).

    Notes
    -----
    In flight, dimensionless (Eq. (3) with drag added):

    * vacuum: ``h'' = Γ sin tau - 1``;
    * linear (Stokes) drag: ``h'' = Γ sin tau - 1 - β v``;
    * quadratic drag: ``h'' = Γ sin tau - 1 - κ |v| v``, written ``-κ s v²``
      with s = sign(v) a runtime parameter (v decreases monotonically in
      flight, so s flips at most once, at the apex event).

    ``Γ sin tau - 1`` is written in the factored form of the module docstring;
    tau_s and tau_e there are the vacuum window edges whatever the drag (they
    only factor the plate term; the drag-modified window is
    :func:`dynsys.model.drag.takeoff_window`).
    """
    import heyoka as hy

    drag = None if effects is None else effects.drag
    law = None if drag is None else drag.law
    h, w = hy.make_vars("h", "w")
    t = hy.time
    gam = hy.par[PAR_GAMMA]
    tau_s = hy.par[PAR_TAU_S]
    tau_e = hy.par[PAR_TAU_E]
    p_flight = hy.par[PAR_FLIGHT]
    inv_scale = hy.par[PAR_INV_SCALE]
    par_a, par_b = PAR_DEPART, PAR_STUCK
    oscillator = bool(oscillator) and not factored
    a_, b_ = hy.par[par_a], hy.par[par_b]

    def plate_terms(sin_u, cos_u):
        """(Γ sin tau - 1, Γ cos tau) from sin u, cos u, u = tau - tau_s: one definition
        for the time-explicit and the oscillator form."""
        return b_ * sin_u + a_ * (cos_u - 1.0), b_ * cos_u - a_ * sin_u

    if factored:
        excess = -2.0 * gam * hy.sin(0.5 * (t - tau_s)) * hy.sin(0.5 * (t - tau_e))
        plate_v = gam * hy.cos(t)
    elif oscillator:
        S, C = hy.make_vars("S", "C")
        excess, plate_v = plate_terms(S, C)
    else:
        u = t - tau_s
        excess, plate_v = plate_terms(hy.sin(u), hy.cos(u))
    n_pars, par_drag, par_sign, apex, par_lam = N_PARS, None, None, None, None
    if gamma_scale:
        # the plate's motion times λ (= 1 at runtime): Γ sin tau - 1 -> λΓ sin tau - 1
        par_lam = n_pars + (0 if law is None else (1 if law == "linear" else 2))
        lam = hy.par[par_lam]
        excess = lam * excess + (lam - 1.0)
        plate_v = lam * plate_v
    # h, w here are the gap and relative velocity divided by gap_scale(Γ).
    accel = inv_scale * excess
    if law is not None:
        par_drag = n_pars
        n_pars += 1
        coef = hy.par[par_drag]
        # ball velocity / σ: v/σ = w + Γ cos(t)/σ
        v_scaled = w + inv_scale * plate_v
        if law == "linear":
            accel = accel - coef * v_scaled
        else:
            par_sign = n_pars
            n_pars += 1
            sign = hy.par[par_sign]
            # -κ |v| v / σ = -κ s σ (v/σ)²
            accel = accel - coef * sign * v_scaled * v_scaled / inv_scale
            apex = v_scaled
    sys = [(h, w), (w, accel)]
    if oscillator:
        sys += [(S, C), (C, -S)]
    return {
        "sys": sys,
        "vars": (h, w),
        "oscillator": oscillator,
        "impact": p_flight * h + (1.0 - p_flight),
        "apex": apex,
        "drag": law,
        "par_drag": par_drag,
        "par_drag_sign": par_sign,
        "par_a": par_a,
        "par_b": par_b,
        "factored": factored,
        "par_gamma_scale": par_lam,
        "n_pars": n_pars + (1 if gamma_scale else 0),
    }
