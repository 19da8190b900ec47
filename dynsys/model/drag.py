"""Air drag in the hybrid model: the take-off window with drag and the linear-drag flight.

Dimensionless, like :mod:`dynsys.model.hybrid` (phase tau = ωt in rad, lengths
g/ω², velocities g/ω, accelerations g).  The drag coefficient is the
dimensionless one of :meth:`dynsys.config.effects.Drag.dimensionless`:
β = b/ω (linear) or κ = k g/ω² (quadratic).

Take-off window with drag
-------------------------
A ball resting on the plate moves with it, v = Γ cos tau.  Left free it would
accelerate at ``-1 - D(v)`` (D(v) = β v or κ |v| v), while the plate
accelerates at ``-Γ sin tau``; it leaves the plate where the plate falls away
faster, i.e. where the *contact excess acceleration*

    E(tau) = Γ sin tau - 1 - D(Γ cos tau)

is positive (Eq. (1) with drag; D = 0 gives Γ sin tau = 1).  For linear drag
``E = Γ sqrt(1+β²) sin(tau - atan β) - 1``, so the window is
``(atan β + a, atan β + π - a)`` with ``a = arcsin(1/(Γ sqrt(1+β²)))`` in
closed form.  For quadratic drag the edges are found by bisection; E is
monotone on each side of the window while 2κΓ < 1, which is checked.

Linear-drag flight
------------------
``v' = -1 - β v`` integrates in closed form (:func:`linear_drag_gap`), which is
what the heyoka engine's linear-drag landings are tested against.
"""

from __future__ import annotations

import math

from dynsys._validate import ParameterError

__all__ = [
    "contact_excess",
    "contact_acceleration_range",
    "takeoff_window",
    "window_start_derivatives",
    "linear_drag_gap",
    "linear_drag_landing",
]


def contact_excess(tau: float, gamma: float, law: str | None, coef: float) -> float:
    """E(tau) = Γ sin tau - 1 - D(Γ cos tau): relative acceleration (units g) of a
    ball released from the plate at phase tau (rad) with the plate's velocity."""
    u = gamma * math.cos(tau)
    e = gamma * math.sin(tau) - 1.0
    if law is None:
        return e
    if law == "linear":
        return e - coef * u
    return e - coef * abs(u) * u


def contact_acceleration_range(t0: float, length: float, w_max: float, gamma: float, law: str | None,
                               coef: float) -> tuple[float, float]:
    """Bounds (g) on the relative acceleration of a ball near the plate, for the chatter rule.

    In flight the relative acceleration is ``Γ sin tau - 1 - D(Γ cos tau + w)``
    (the ball's velocity is v = Γ cos tau + w).  This returns (lo, hi) with
    lo <= it <= hi for every tau in ``[t0, t0 + length]`` (rad) and every relative
    velocity w in ``[-w_max, w_max]`` (g/ω): the form
    :func:`dynsys.model.chatter.chatter_jump` takes as ``acceleration``.  With
    ``length = w_max = 0`` both are :func:`contact_excess` at t0.

    * vacuum: :func:`dynsys.model.chatter.acceleration_range` (exact);
    * linear: ``Γ sin tau - βΓ cos tau = Γ sqrt(1+β²) sin(tau - atan β)`` has an exact
      range, and ``-β w`` adds ``±β w_max``;
    * quadratic: the ranges of ``Γ sin tau`` and of ``-κ|v|v`` (increasing in v, over
      v in [Γ min cos - w_max, Γ max cos + w_max]) are added: a rigorous, slightly
      wider bound.
    """
    from dynsys.model.chatter import acceleration_range

    if law is None or coef == 0.0:
        return acceleration_range(t0, length, gamma)
    if length == 0.0 and w_max == 0.0:
        e = contact_excess(t0, gamma, law, coef)
        return e, e
    if law == "linear":
        lo, hi = acceleration_range(t0 - math.atan(coef), length, gamma * math.hypot(1.0, coef))
        return lo - coef * w_max, hi + coef * w_max
    s_lo, s_hi = acceleration_range(t0, length, gamma)
    # range of cos over the interval: cos(t) = sin(t + π/2)
    c_lo, c_hi = acceleration_range(t0 + 0.5 * math.pi, length, gamma)
    v_lo, v_hi = c_lo + 1.0 - w_max, c_hi + 1.0 + w_max
    return s_lo - coef * abs(v_hi) * v_hi, s_hi - coef * abs(v_lo) * v_lo


def _bisect(f, a: float, b: float, n: int = 200) -> float:
    fa = f(a)
    for _ in range(n):  # bounded: 200 halvings exhaust double precision
        m = 0.5 * (a + b)
        if m == a or m == b:
            break
        fm = f(m)
        if (fm > 0.0) == (fa > 0.0):
            a, fa = m, fm
        else:
            b = m
    return 0.5 * (a + b)


def takeoff_window(gamma: float, law: str | None = None, coef: float = 0.0) -> tuple[float, float]:
    """Edges (tau_s, tau_e) of the take-off window with drag, rad.

    tau_s is the take-off phase after sticking (Eq. (1) with drag), tau_e the
    window end; inside (tau_s, tau_e) a ball meeting the plate leaves at once.
    Without drag this is (arcsin(1/Γ), π - arcsin(1/Γ)) (see
    :func:`dynsys.model.hybrid.takeoff_phase`).

    Parameters
    ----------
    gamma : float
        Γ > 1.
    law : {None, "linear", "quadratic"}
    coef : float
        β or κ (dimensionless, >= 0).
    """
    from dynsys.model.hybrid import takeoff_phase

    if law is None or coef == 0.0:
        ts = takeoff_phase(gamma)
        return ts, math.pi - ts
    if law == "linear":
        amp = gamma * math.hypot(1.0, coef)
        alpha = math.atan(coef)
        a = math.atan2(1.0, math.sqrt((amp - 1.0) * (amp + 1.0)))
        return alpha + a, alpha + math.pi - a
    if 2.0 * coef * gamma >= 1.0:
        raise ParameterError(
            "drag.coefficient", coef,
            f"quadratic drag κ = {coef!r} with 2κΓ >= 1 at Γ = {gamma!r}: the take-off window is not one interval "
            "per cycle (the model assumes it is); κ is k g/ω², physically ~1e-4",
        )

    def f(t):
        return contact_excess(t, gamma, law, coef)

    # E(0) < 0 < E(π/2) and E increases on (0, π/2); E(3π/2) < 0 and E decreases on
    # (π/2, 3π/2) while 2κΓ < 1 (dE/dtau = |cos| (±Γ + 2κΓ² sin) there).
    return _bisect(f, 0.0, 0.5 * math.pi), _bisect(f, 0.5 * math.pi, 1.5 * math.pi)


def window_start_derivatives(gamma: float, law: str | None = None, coef: float = 0.0,
                             ws: float | None = None) -> tuple[float, float]:
    """(∂ws/∂Γ, ∂ws/∂coef) of the window start ws (rad per unit Γ, rad per unit β or κ).

    Implicit differentiation of the window condition E(ws; Γ, coef) = 0
    (:func:`contact_excess`), with u = Γ cos ws the plate's velocity there:

        E_tau = Γ cos ws + D'(u) Γ sin ws,   E_Γ = sin ws - D'(u) cos ws,
        E_coef = -u (linear) or -|u| u (quadratic),
        ∂ws/∂p = -E_p / E_tau,

    D'(u) = β (linear), 2κ|u| (quadratic).  Vacuum: ∂ws/∂Γ = -1/(Γ sqrt(Γ² - 1)),
    the derivative of asin(1/Γ); E_tau > 0 at the window start (E rises through
    zero there).  ``ws`` defaults to :func:`takeoff_window`'s.
    """
    if ws is None:
        ws = takeoff_window(gamma, law, coef)[0]
    if law is None:
        return -1.0 / (gamma * math.sqrt((gamma - 1.0) * (gamma + 1.0))), 0.0
    s, c = math.sin(ws), math.cos(ws)
    u = gamma * c
    if law == "linear":
        d_u, e_coef = coef, -u
    else:
        d_u, e_coef = 2.0 * coef * abs(u), -abs(u) * u
    e_tau = gamma * c + d_u * gamma * s
    e_gamma = s - d_u * c
    return -e_gamma / e_tau, -e_coef / e_tau


def _e1(x: float) -> float:
    """(1 - e^{-x})/x (-> 1 as x -> 0), from expm1: no cancellation."""
    return 1.0 if x == 0.0 else -math.expm1(-x) / x


def _e2(x: float) -> float:
    """(x - 1 + e^{-x})/x² (-> 1/2 as x -> 0); series below x = 0.1 (cancellation)."""
    if x < 0.1:
        # sum_k (-x)^k / (k+2)!, k = 0..10: truncation < 0.1^11/13! ~ 2e-21
        acc, term = 0.0, 1.0
        for k in range(11):
            acc += term / math.factorial(k + 2)
            term *= -x
        return acc
    return (x - 1.0 + math.exp(-x)) / (x * x)


def linear_drag_gap(s: float, gamma: float, tau0: float, beta: float, h0: float = 0.0, w0: float = 0.0):
    """Closed-form gap and relative velocity a time s (rad) after a departure, linear drag.

    The ball obeys ``v' = -1 - β v``:  ``v(s) = v0 e^{-βs} - (1 - e^{-βs})/β`` and
    ``y(s) = y0 + v0 (1 - e^{-βs})/β - (βs - 1 + e^{-βs})/β²``, with
    y0 = Γ sin tau0 + h0, v0 = Γ cos tau0 + w0.  Written with
    ``E1(x) = (1 - e^{-x})/x`` and ``E2(x) = (x - 1 + e^{-x})/x²`` (x = βs), both
    evaluated without cancellation, so β → 0 recovers the parabola
    ``y0 + v0 s - s²/2`` of :class:`dynsys.step.flight.Flight` smoothly.

    Returns
    -------
    (h, w) : (float, float)
        Gap y - Γ sin(tau0 + s) (g/ω²) and relative velocity v - Γ cos(tau0 + s) (g/ω).
    """
    v0 = gamma * math.cos(tau0) + w0
    x = beta * s
    e1 = _e1(x)
    y = gamma * math.sin(tau0) + h0 + v0 * s * e1 - s * s * _e2(x)
    v = v0 * (1.0 - x * e1) - s * e1
    t = tau0 + s
    return y - gamma * math.sin(t), v - gamma * math.cos(t)


def linear_drag_landing(gamma: float, tau0: float, beta: float, *, guess: float | None = None,
                        s_max: float | None = None, n_grid: int = 4000) -> float:
    """Time of flight (rad) to the first downward zero of :func:`linear_drag_gap` from contact.

    The first sign change of the gap on a grid of ``n_grid`` points over
    (0, s_max] brackets the landing (s_max: the vacuum bound 2(Γ+1)+2π by
    default; drag only shortens flights), bisection narrows it and Newton
    steps polish it.  An independent solve of the closed form, for tests.
    """
    if s_max is None:
        s_max = 2.0 * (gamma + 1.0) + 2.0 * math.pi
    prev_s, prev_h = 0.0, None
    lo = hi = None
    for i in range(1, n_grid + 1):
        s = s_max * i / n_grid
        h, _ = linear_drag_gap(s, gamma, tau0, beta)
        if prev_h is not None and prev_h > 0.0 and h <= 0.0:
            lo, hi = prev_s, s
            break
        prev_s, prev_h = s, h
    if lo is None:
        raise ValueError("no landing found on the grid")
    for _ in range(200):
        m = 0.5 * (lo + hi)
        if m == lo or m == hi:
            break
        if linear_drag_gap(m, gamma, tau0, beta)[0] > 0.0:
            lo = m
        else:
            hi = m
    s = 0.5 * (lo + hi)
    for _ in range(3):
        h, w = linear_drag_gap(s, gamma, tau0, beta)
        if w == 0.0:
            break
        s -= h / w
    return s
