"""Closed forms of the dynamics: test oracles and report columns, never results.

Every number here is derived by hand (``docs/cascade.md``, ``docs/orbits.md``,
``docs/restitution.md``) for the vacuum model and checked against the located
points of :mod:`dynsys.orbits.bifurcation` and :mod:`dynsys.orbits.continuation`
and against the mpmath references of the tests; the analysis layer never uses them
in place of a computation.

* r = 0 (the paper's ball): the loss of sticking Γ_cn = sqrt((nπ)² + 1)
  (:func:`loss_of_sticking_gamma`), the flip of the flight-locked orbit
  sqrt((nπ)² + 4) (:func:`period_doubling_gamma`), the grazing Γ*_k
  (:func:`grazing_gamma`), the period-2n branch born at the flip
  (:func:`flip_branch`) with its onset of sticking (:func:`onset_of_sticking_gamma`),
  the flight-locked orbit itself (:func:`flight_locked_orbit`);
* r > 0: the orbit with one impact per n cycles (:func:`period_n_orbit`), its
  saddle-node nπ(1-r)/(1+r) (:func:`saddle_node_gamma`) and flip
  sqrt(K² + S²) (:func:`flip_gamma`).

Units: Γ dimensionless; phases rad; velocities g/ω.
"""

from __future__ import annotations

import math
import sys

from dynsys._validate import ParameterError, check_finite, check_gamma, check_positive_int
from dynsys.config.effects import Effects
from dynsys.model.hybrid import TWO_PI, takeoff_phase

__all__ = [
    "loss_of_sticking_gamma",
    "period_doubling_gamma",
    "grazing_gamma",
    "doubled_branch",
    "onset_of_sticking_gamma",
    "virtual_second_flip_gamma",
    "band_range",
    "flight_locked_orbit",
    "flip_branch",
    "period_n_orbit",
    "saddle_node_gamma",
    "flip_gamma",
]

_RTOL = 8.9e-16  # brentq's smallest allowed relative tolerance (4 eps)


def brentq(*args, **kw):
    """scipy's brentq, imported on first use (``import dynsys`` stays fast)."""
    from scipy.optimize import brentq as _brentq

    return _brentq(*args, **kw)


def _check_r(r) -> float:
    """Validated restitution (the one rule lives in :class:`Effects`)."""
    return Effects(restitution=r).restitution


def loss_of_sticking_gamma(n: int) -> float:
    """The paper's critical acceleration Γ_cn = sqrt((nπ)² + 1).

    The take-off flight (Eqs. (1)-(3)) lasts exactly n periods:
    ``h(2πn) = 2πn sqrt(Γ²-1) - 2π²n² = 0`` (``docs/model.md``).  Below, the
    period-n orbit sticks; above, its collision is instantaneous.
    """
    from dynsys.config.params import critical_gamma

    return critical_gamma(check_positive_int("n", n))


def period_doubling_gamma(n: int) -> float:
    """Flip of the flight-locked period-n orbit: sqrt(n²π² + 4).

    That orbit (one instantaneous impact every n cycles, ``Γ cos φ* = nπ``) has the
    multiplier ``λ = 1 - sqrt(Γ² - n²π²)`` (``docs/model.md``), which is -1 here.
    Not at Γ_cn as the paper states: at Γ_cn, λ = 0.
    """
    n = check_positive_int("n", n)
    if n > int(math.sqrt(sys.float_info.max) / math.pi):  # (nπ)² would overflow a double
        raise ParameterError("n", n, f"too large: (nπ)² overflows a double (n <= {int(math.sqrt(sys.float_info.max) / math.pi):.3g})")
    return math.sqrt((n * math.pi) ** 2 + 4.0)


def grazing_gamma(k: int) -> float:
    """Γ*_k: the take-off flight lands at the window end tau_e + 2πk.

    Root of ``sqrt(Γ²-1) + arcsin(1/Γ) = (k + 1/2)π`` (the ball returns to the
    take-off height 1 after 2 sqrt(Γ²-1), exactly at tau_e + 2πk), solved by brentq.
    k = 1 is the paper's "4.6".  The left side increases with Γ, so the root is unique.
    """
    k = check_positive_int("k", k)
    target = (k + 0.5) * math.pi

    def f(g):
        return math.sqrt((g - 1.0) * (g + 1.0)) + takeoff_phase(g) - target

    hi = target + 2.0
    return brentq(f, 1.0, hi, xtol=1e-15, rtol=_RTOL, maxiter=200)


def doubled_branch(delta: float, n: int = 1) -> dict:
    """The period-2n orbit born at the flip of the flight-locked period-n orbit, in closed form.

    The linear system and its solution are :func:`flip_branch` (one place); this
    name is kept for the cascade's closed forms.  ``excess_low`` (Γ sin(φ̄ - δ/2) - 1)
    vanishes at the onset of sticking.
    """
    return flip_branch(delta, n)


def _branch_root(fun, n: int, lo: float = 1e-3, hi: float = 2.5) -> float:
    """Root in δ of fun(doubled_branch(δ, n)) (bracketed by a bounded scan, then brentq).

    The scan runs over δ·n in [lo, hi]: the branch's δ scales as 1/n (the onset of
    sticking at δ ≈ 2/(πn) for large n), so one bracket serves every n (a fixed δ range
    missed the root for n >= 1000: a RuntimeError found by the fuzz harness).
    """
    f = lambda d: fun(doubled_branch(d, n))  # noqa: E731
    lo, hi = lo / n, hi / n
    steps = 250
    prev_d, prev_f = lo, f(lo)
    for i in range(1, steps + 1):
        d = lo + (hi - lo) * i / steps
        fd = f(d)
        if prev_f * fd <= 0.0:
            return brentq(f, prev_d, d, xtol=1e-16, rtol=_RTOL, maxiter=200)
        prev_d, prev_f = d, fd
    raise RuntimeError(f"no root of the branch condition for δ in [{lo}, {hi}] (n = {n})")


def onset_of_sticking_gamma(n: int) -> float:
    """Γ where the period-2n orbit born at :func:`period_doubling_gamma` starts to stick.

    Its lower impact phase φ̄ - δ/2 reaches the take-off phase tau_s
    (``Γ sin(φ̄ - δ/2) = 1``): the landing leaves the take-off window at its start,
    and from here on the ball sticks there.  A scalar root in δ of the closed-form
    branch :func:`doubled_branch`, mapped to Γ.  At this point the branch's
    multiplier is exactly 0 (``1 - Γ sin p1 = 0``): it never reaches -1 while
    the orbit exists, so there is no second flip (see :func:`virtual_second_flip_gamma`).
    """
    n = check_positive_int("n", n)
    d = _branch_root(lambda b: b["excess_low"], n)
    return doubled_branch(d, n)["gamma"]


def virtual_second_flip_gamma(n: int) -> float:
    """Γ where the *continuation* of the period-2n branch would have multiplier -1.

    It lies beyond :func:`onset_of_sticking_gamma`, where the branch's low phase
    is outside the take-off window (the ball would stick there), so it is not a
    bifurcation of the dynamics: the period-doubling cascade stops after one flip.
    """
    n = check_positive_int("n", n)
    d = _branch_root(lambda b: b["multiplier"] + 1.0, n)
    return doubled_branch(d, n)["gamma"]


def band_range(band: int) -> tuple[float, float]:
    """Γ interval of band n: from Γ*_{n-1} (1 for n = 1) to the grazing Γ*_n.

    In band n the motion from rest starts as the period-n sticking orbit born at
    Γ*_{n-1} (Γ = 1: lift-off, for n = 1) and ends at the grazing Γ*_n where the
    period-(n+1) sticking orbit is born.
    """
    band = check_positive_int("band", band)
    lo = 1.0 if band == 1 else grazing_gamma(band - 1)
    return lo, grazing_gamma(band)


def flight_locked_orbit(gamma: float, n: int = 1) -> dict:
    """Closed form of the flight-locked period-n orbit (one instantaneous impact per n cycles).

    The flight lasts exactly 2πn: ``Γ cos φ* = nπ``, ``w⁻ = -2nπ`` and
    ``λ = 1 - sqrt(Γ² - n²π²)``; it exists for Γ >= Γ_cn = sqrt(n²π² + 1).

    Returns
    -------
    dict
        ``phase`` (rad), ``relative_velocity`` (g/ω), ``multiplier``.
    """
    gamma = check_gamma("gamma", gamma)
    n = check_positive_int("n", n)
    c = n * math.pi
    if gamma * gamma < c * c + 1.0:
        raise ParameterError("gamma", gamma, f"the flight-locked period-{n} orbit needs Γ >= sqrt(n²π²+1)")
    return {"phase": math.acos(c / gamma), "relative_velocity": -2.0 * c,
            "multiplier": 1.0 - math.sqrt(gamma * gamma - c * c)}


def flip_branch(delta: float, n: int = 1) -> dict:
    """Closed form (parametrised by δ) of the period-2n orbit born at the flip of the flight-locked period-n orbit.

    Two instantaneous impacts at ``φ̄ ∓ δ/2`` with flights ``L + δ`` and
    ``L - δ`` (``L = 2πn``).  Because ``sin(φ + L ± δ) = sin(φ ± δ)``, the two
    landing conditions h = 0 (Eq. (3)/(10)) are linear in ``c = Γ cos φ̄`` and
    ``s = Γ sin φ̄`` for fixed δ::

        2L cos(δ/2) c + 2δ sin(δ/2) s = L² + δ²
        (2δ cos(δ/2) - 4 sin(δ/2)) c + 2L sin(δ/2) s = 2Lδ

    so Γ = sqrt(c² + s²) and φ̄ = atan2(s, c).  As δ -> 0, c -> nπ, s -> 2 and
    Γ -> sqrt(n²π² + 4), the flip point.  The multiplier is the product of the two
    map derivatives Δ(1 - Γ sin φ)/(-w⁻).  Valid (as an orbit of the dynamics)
    while both landings stay inside the take-off window and are first landings;
    the lower landing reaches the take-off phase at the onset of sticking, where
    the multiplier passes through 0.

    Parameters
    ----------
    delta : float
        Half the difference of the two flight times, rad (δ != 0).
    n : int, default 1
        Band: the parent orbit has one impact every n plate cycles.

    Returns
    -------
    dict
        ``gamma``, ``phases`` (φ̄ - δ/2, φ̄ + δ/2; rad), ``flights`` (L + δ from
        the first, L - δ from the second; rad), ``relative_velocities`` (landing
        w⁻ at the two impacts, same order as ``phases``; g/ω), ``multiplier``,
        ``excess_low`` (Γ sin(φ̄ - δ/2) - 1: zero at the onset of sticking).
    """
    delta = check_finite("delta", delta)
    n = check_positive_int("n", n)
    if delta == 0.0:
        raise ParameterError("delta", delta, "must be != 0 (δ = 0 is the flip point itself)")
    L = TWO_PI * n
    ch, sh = math.cos(0.5 * delta), math.sin(0.5 * delta)
    a11, a12, b1 = 2 * L * ch, 2 * delta * sh, L * L + delta * delta
    # 2δ cos(δ/2) - 4 sin(δ/2) = -4 (sin x - x cos x), x = δ/2, is O(δ³): series for small δ
    x = 0.5 * delta
    if abs(x) < 0.1:
        # sin x - x cos x = x³/3 - x⁵/30 + x⁷/840 - x⁹/45360 + x¹¹/3991680
        x2 = x * x
        smc = x * x2 * (1 / 3 - x2 * (1 / 30 - x2 * (1 / 840 - x2 * (1 / 45360 - x2 / 3991680))))
    else:
        smc = math.sin(x) - x * math.cos(x)
    a21, a22, b2 = -4.0 * smc, 2 * L * sh, 2 * L * delta
    det = a11 * a22 - a12 * a21
    c = (b1 * a22 - a12 * b2) / det
    s = (a11 * b2 - a21 * b1) / det
    gamma = math.hypot(c, s)
    phib = math.atan2(s, c)
    p1, p2 = phib - 0.5 * delta, phib + 0.5 * delta
    d1, d2 = L + delta, L - delta
    w1 = gamma * math.cos(p1) - d1 - gamma * math.cos(p2)  # landing at p2 after flight d1
    w2 = gamma * math.cos(p2) - d2 - gamma * math.cos(p1)  # landing at p1 after flight d2
    a1 = d1 * (1 - gamma * math.sin(p1)) / (-w1)
    a2 = d2 * (1 - gamma * math.sin(p2)) / (-w2)
    return {"gamma": gamma, "phases": (p1, p2), "flights": (d1, d2), "relative_velocities": (w2, w1),
            "multiplier": a1 * a2, "excess_low": s * ch - c * sh - 1.0}


def _flight_locked_c(r: float, n: int) -> float:
    """Γ cos φ of the orbit with one impact per n cycles: nπ(1 - r)/(1 + r)."""
    return n * math.pi * (1.0 - r) / (1.0 + r)


def saddle_node_gamma(r: float, n: int = 1) -> float:
    """Γ_sn = nπ(1 - r)/(1 + r): birth of the orbit with one impact per n cycles (docs/restitution.md)."""
    return _flight_locked_c(_check_r(r), check_positive_int("n", n))


def flip_gamma(r: float, n: int = 1) -> float:
    """Γ_pd with Γ² = (nπ(1-r)/(1+r))² + (2(1+r²)/(1+r)²)²: flip of the stable branch (docs/restitution.md)."""
    r = _check_r(r)
    c = _flight_locked_c(r, check_positive_int("n", n))
    return math.hypot(c, 2.0 * (1.0 + r * r) / (1.0 + r) ** 2)


def period_n_orbit(gamma: float, r: float, n: int = 1, branch: int = 1) -> dict:
    """Closed form of the orbit with one impact per n cycles (flight Δ = 2πn).

    The ball leaves with absolute velocity nπ (it must return to the same plate
    phase after 2πn), so ``w⁺ = nπ - Γ cos φ``, ``w⁻ = -nπ - Γ cos φ``, and
    ``w⁺ = -r w⁻`` gives Γ cos φ = nπ(1-r)/(1+r).

    Parameters
    ----------
    gamma, r : float
    n : int
    branch : {1, -1}
        Sign of sin φ: +1 is the branch that is stable above the saddle-node.

    Returns
    -------
    dict
        ``exists`` (Γ >= Γ_sn), ``phase`` (rad), ``w_minus`` (g/ω), ``trace``,
        ``det`` (= r²) of the Jacobian, ``genuine`` (the first landing of the flight
        from φ is at 2πn: the ball stays above the plate; checked with the landing solve).
    """
    r = _check_r(r)
    c = _flight_locked_c(r, n)
    if gamma < c:
        return {"exists": False}
    phi = branch * math.acos(c / gamma)
    phi = phi % TWO_PI
    s_ = gamma * math.sin(phi)
    u = 1.0 + r
    w_minus = -(n * math.pi + c)
    # the first landing of that flight, from the closed-form step (the oracle says whether
    # the orbit exists as a genuine flight: at small r near the fold the ball meets the plate early)
    from dynsys.engines.kernel import KernelEngine

    st = KernelEngine(effects=Effects(restitution=r)).map_step(phi, gamma, relative_velocity=w_minus)
    ok = st.ok and st.kind == "I"
    dur = st.flight_time
    return {"exists": True, "phase": phi, "w_minus": w_minus, "w_plus": n * math.pi - c,
            "trace": 1.0 + r * r - s_ * u * u, "det": r * r,
            "genuine": bool(ok and abs(dur - TWO_PI * n) < 1e-9 * n)}
