"""Granular temperature of the sphere: Haff cooling (Eq. 7), v₀ (Eq. 8), E₀ (Eqs. 9, 14-16).

After each collision the sphere's grains "warm up" to a mean speed v⁺ and
cool by inelastic grain-grain collisions (Haff's law, the paper's Eq. 7)::

    v(t) = v₀ λ / ((1 − e²) γ v₀ t + λ) = v₀ / (1 + κ v₀ t / λ),   κ = (1 − e²) γ

The temperature is E₀ = (m/2)⟨v²⟩, the time average over the motion period.

The Haff constant γ
    Eq. (7) carries an O(1) constant γ that Eqs. (9), (14)-(16) do not: the time
    average of v² from Eq. (7) over T is v₀²λ/((1−e²)γv₀T + λ), which is Eq. (9)
    only for γ = 1.  We therefore keep γ as the parameter ``haff_gamma`` with the
    paper-consistent default :data:`HAFF_GAMMA` = 1, and write every formula with
    κ = (1 − e²)γ, so that the printed equations are the γ = 1 case.  γ only ever
    appears multiplied by (1 − e²): changing it is the same as changing e.

Per grain
    Eqs. (6) and (8) both carry N m (N grains of mass m), so N cancels: v₀ is
    the speed of one grain and (m/2)(v₀² − v²) equals the energy per grain
    ΔE (J) of :mod:`dynsys.physics.energy`.  E₀ is per grain, J.

Reading of Eq. (8) ("v²(T)")
    v(T) is the speed at the end of the cooling that precedes the next warming.
    We evaluate it after the whole interval until the next collision (T_p = nT
    for one collision per period), which makes the cycle close on itself and
    makes Eq. (15) the exact time average for Case III (T_p = 2T).  Reading T
    literally as 1/f would change v₀ by a relative ~(v(T)/v₀)² ≈ 1e-7 for the
    paper's parameters (see ``docs/energy.md``).

Eqs. (14) and (16)
    They average two Haff segments (lengths t_c21 and T_p − t_c21) that both
    start from the *same* v₀.  We take that v₀ from Eq. (8) with the total
    energy per motion period ΔE₁ + ΔE₂ ("in one cycle, the total energy
    transferred is ΔE₁ + ΔE₂") and v at the end of the period T_p.  Eq. (16)
    prints t_c12 in one denominator and t_c21 in the numerator; we read
    t_c12 = t_c21 (the structure of Eq. (14), of which Eq. (16) is the 2T → 4T
    version, requires one interval).  :func:`thermal_cycle` is the
    self-consistent version: each collision warms the sphere by its own ΔE_k
    from the speed it has cooled to.

Units: SI throughout (m/s, s, m, kg, J).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from dynsys._validate import ParameterError, check_choice, check_nonnegative, check_nonnegative_int, check_positive
from dynsys.config.params import PAPER_GRAINS, Grains


def brentq(*args, **kw):
    """scipy's brentq, imported on first use (``import dynsys`` and the CLI stay fast)."""
    from scipy.optimize import brentq as _brentq

    return _brentq(*args, **kw)


__all__ = [
    "HAFF_GAMMA",
    "FIXED_POINT_MAXITER",
    "cooling_rate",
    "haff_velocity",
    "haff_square_integral",
    "v0_eq8",
    "e0_eq9",
    "e0_eq14",
    "e0_eq15",
    "e0_eq16",
    "ThermalCycle",
    "thermal_cycle",
    "asymptotic_temperature",
    "asymptotic_correction",
    "weak_cooling_temperature",
    "ThermalHistory",
    "thermal_history",
    "PaperTemperature",
    "paper_temperature",
]

HAFF_GAMMA: float = 1.0
"""Default Haff constant γ of Eq. (7): 1, the value for which Eq. (7) averages to Eq. (9)."""

FIXED_POINT_MAXITER: int = 200
"""Bound on Brent iterations for Eq. (8) and the thermal fixed point (converges in ≲ 60)."""

_RTOL = 4.0 * np.finfo(float).eps


def cooling_rate(grains: Grains = PAPER_GRAINS, haff_gamma: float = HAFF_GAMMA) -> float:
    """Haff cooling coefficient a = (1 − e²) γ / λ, 1/m (Eq. 7: dv/dt = −a v²)."""
    haff_gamma = check_positive("haff_gamma", haff_gamma)
    return (1.0 - grains.e * grains.e) * haff_gamma / grains.lam


def haff_velocity(t_s, v0_m_s, *, grains: Grains = PAPER_GRAINS, haff_gamma: float = HAFF_GAMMA):
    """Eq. (7): v(t) = v₀λ / ((1 − e²)γ v₀ t + λ), m/s.

    Parameters
    ----------
    t_s : float or array
        Time since the warming, s (≥ 0).
    v0_m_s : float or array
        Speed just after the warming v₀, m/s (≥ 0).
    grains : Grains
        e and λ (m) are used.
    haff_gamma : float, default :data:`HAFF_GAMMA`
    """
    a = cooling_rate(grains, haff_gamma)
    v0 = np.asarray(v0_m_s, dtype=float)
    out = v0 / (1.0 + a * v0 * np.asarray(t_s, dtype=float))
    return out if out.ndim else float(out)


def haff_square_integral(v0_m_s, duration_s, *, grains: Grains = PAPER_GRAINS, haff_gamma: float = HAFF_GAMMA):
    """∫₀^Δ v²(t) dt for Eq. (7) = v₀² Δ λ / ((1 − e²)γ v₀ Δ + λ), m²/s."""
    a = cooling_rate(grains, haff_gamma)
    v0 = np.asarray(v0_m_s, dtype=float)
    d = np.asarray(duration_s, dtype=float)
    out = v0 * v0 * d / (1.0 + a * v0 * d)
    return out if out.ndim else float(out)


def _eq8_residual(x: float, b: float, c: float) -> float:
    # x² − (x/(1+bx))² − c, written without the cancellation of two ~x² terms
    bx = b * x
    return x * x * (bx * (2.0 + bx)) / ((1.0 + bx) * (1.0 + bx)) - c


def v0_eq8(delta_E_J: float, cooling_time_s: float, *, grains: Grains = PAPER_GRAINS,
           haff_gamma: float = HAFF_GAMMA) -> float:
    """Solve Eq. (8), (m/2)[v₀² − v²(τ)] = ΔE, for v₀ (m/s); v(τ) from Eq. (7).

    Parameters
    ----------
    delta_E_J : float
        Energy given to one grain, J (≥ 0; Eq. (8) has no real solution for ΔE < 0).
    cooling_time_s : float
        τ, the time the sphere cools before the next warming, s.
    grains : Grains
        m (kg), e, λ (m).
    haff_gamma : float, default :data:`HAFF_GAMMA`

    Returns
    -------
    float
        v₀, m/s.  With b = (1−e²)γτ/λ and c = 2ΔE/m the equation is
        x² b x (2 + b x)/(1 + b x)² = c, increasing in x ≥ 0, so the root is
        unique; it lies in [√c, max(√(4c/3), (2c/b)^{1/3})].  (Brent starts from
        [0, upper]: at √c the residual is −c/(1+bx)², which can round to 0.)
    """
    dE = check_nonnegative("delta_E_J", delta_E_J)
    tau = check_positive("cooling_time_s", cooling_time_s)
    c = 2.0 * dE / grains.m
    if c == 0.0:
        return 0.0
    b = cooling_rate(grains, haff_gamma) * tau
    lo = 0.0
    hi = max(math.sqrt(4.0 * c / 3.0), (2.0 * c / b) ** (1.0 / 3.0)) * (1.0 + 1e-12)
    return float(brentq(_eq8_residual, lo, hi, args=(b, c), xtol=1e-300, rtol=_RTOL, maxiter=FIXED_POINT_MAXITER))


def _segment(v0, d, lam, kappa):
    # v0² d λ / (κ v0 d + λ): the printed form of one term of Eqs. (9), (14)-(16)
    return v0 * v0 * lam * d / (kappa * v0 * d + lam)


def e0_eq9(v0_m_s: float, period_s: float, *, grains: Grains = PAPER_GRAINS, haff_gamma: float = HAFF_GAMMA) -> float:
    """Eq. (9), Case I: E₀ = (m/2) v₀²λ / ((1 − e²)γ v₀ T + λ), J per grain.

    ``period_s`` is T = 1/f (s); ``v0_m_s`` from :func:`v0_eq8` (m/s).
    Printed with γ = 1 (:data:`HAFF_GAMMA`).
    """
    T = check_positive("period_s", period_s)
    kappa = (1.0 - grains.e**2) * check_positive("haff_gamma", haff_gamma)
    return 0.5 * grains.m * _segment(v0_m_s, T, grains.lam, kappa) / T


def e0_eq14(v0_m_s: float, t21_s: float, period_s: float, *, grains: Grains = PAPER_GRAINS,
            haff_gamma: float = HAFF_GAMMA) -> float:
    """Eq. (14), Case II (T_p = 2T), as printed, J per grain.

    E₀ = m/(4T) [v₀²λ t₂₁/((1−e²)v₀t₂₁ + λ) + v₀²λ(2T − t₂₁)/(v₀(1−e²)(2T − t₂₁) + λ)],
    with (1 − e²) → (1 − e²)γ.  ``t21_s``: time from the first (instantaneous)
    collision to the second, s; ``period_s``: T = 1/f, s; ``v0_m_s``: m/s.
    """
    return _two_segment(v0_m_s, t21_s, 2.0 * check_positive("period_s", period_s), grains, haff_gamma)


def e0_eq15(v0_m_s: float, period_s: float, *, grains: Grains = PAPER_GRAINS, haff_gamma: float = HAFF_GAMMA) -> float:
    """Eq. (15), Case III (T_p = 2T, one collision): E₀ = (m/2) v₀²λ/(2(1−e²)γv₀T + λ), J per grain."""
    T = check_positive("period_s", period_s)
    kappa = (1.0 - grains.e**2) * check_positive("haff_gamma", haff_gamma)
    return 0.5 * grains.m * v0_m_s * v0_m_s * grains.lam / (2.0 * kappa * v0_m_s * T + grains.lam)


def e0_eq16(v0_m_s: float, t21_s: float, period_s: float, *, grains: Grains = PAPER_GRAINS,
            haff_gamma: float = HAFF_GAMMA) -> float:
    """Eq. (16), Case IV (T_p = 4T), J per grain, reading the printed t_c12 as t_c21.

    E₀ = m/(8T) [v₀²λ t₂₁/((1−e²)v₀t₂₁ + λ) + v₀²λ(4T − t₂₁)/(v₀(1−e²)(4T − t₂₁) + λ)].
    The paper prints t_c12 in the first denominator; with t_c12 ≠ t_c21 the
    first term would not be the time integral of Eq. (7) over any interval.
    """
    return _two_segment(v0_m_s, t21_s, 4.0 * check_positive("period_s", period_s), grains, haff_gamma)


def _two_segment(v0, t21, Tp, grains, haff_gamma):
    t21 = check_positive("t21_s", t21)
    if not t21 < Tp:
        raise ParameterError("t21_s", t21, f"must be shorter than the motion period {Tp!r} s")
    kappa = (1.0 - grains.e**2) * check_positive("haff_gamma", haff_gamma)
    lam = grains.lam
    return grains.m / (2.0 * Tp) * (_segment(v0, t21, lam, kappa) + _segment(v0, Tp - t21, lam, kappa))


# ---------------------------------------------------------------------------
# the general, self-consistent thermal cycle


@dataclasses.dataclass(frozen=True, kw_only=True)
class ThermalCycle:
    """The closed warming/cooling cycle of a periodic motion.

    Attributes
    ----------
    converged : bool
    message : str
    temperature_J : float
        E₀ = (m/2)⟨v²⟩ over the motion period, J per grain.
    v_plus_m_s : ndarray
        Speed just after each collision's warming (the v₀ of that collision), m/s.
    v_minus_m_s : ndarray
        Speed just before each collision (cooled), m/s.
    delta_E_J, interval_s : ndarray
        The inputs: energy per collision (J) and time to the next collision (s).
    period_s : float
        Σ interval_s, s.
    iterations : int
        Brent iterations used (≤ :data:`FIXED_POINT_MAXITER`).
    residual : float
        |F(v) − v| at the solution, m/s (F: one period of warming and cooling).
    clamped : ndarray of bool
        Collisions whose ΔE < 0 would have taken more energy than the sphere
        had (possible only with Eq. (6)); the speed was set to 0 there.
    """

    converged: bool
    message: str
    temperature_J: float
    v_plus_m_s: np.ndarray
    v_minus_m_s: np.ndarray
    delta_E_J: np.ndarray
    interval_s: np.ndarray
    period_s: float
    iterations: int
    residual: float
    clamped: np.ndarray


def _as_inputs(delta_E_J, interval_s):
    dE = np.atleast_1d(np.asarray(delta_E_J, dtype=float))
    dt = np.atleast_1d(np.asarray(interval_s, dtype=float))
    if dE.ndim != 1 or dE.shape != dt.shape or dE.size == 0:
        raise ParameterError("delta_E_J", delta_E_J, "delta_E_J and interval_s must be 1-D, of equal non-zero length")
    if not (np.all(np.isfinite(dE)) and np.all(np.isfinite(dt))):
        raise ParameterError("delta_E_J", delta_E_J, "energies and intervals must be finite")
    if np.any(dt <= 0.0):
        raise ParameterError("interval_s", interval_s, "every interval must be > 0 s")
    return dE, dt


def _chain(s, c, dt, a):
    """One period from v⁺₀ = s: returns (v⁺, v⁻, clamped, F(s)², v⁻ at the end)."""
    K = c.shape[0]
    vp = np.empty(K)
    vm = np.empty(K)
    cl = np.zeros(K, dtype=bool)
    vp[0] = s
    v = s
    for k in range(K):
        v = v / (1.0 + a * v * dt[k])  # Eq. (7) over the interval after collision k
        j = (k + 1) % K
        vm[j] = v
        if j == 0:
            break
        w2 = v * v + c[j]  # warming at collision j, Eq. (8)
        if w2 < 0.0:
            cl[j], w2 = True, 0.0
        vp[j] = v = math.sqrt(w2)
    return vp, vm, cl, v


def thermal_cycle(delta_E_J, interval_s, *, grains: Grains = PAPER_GRAINS, haff_gamma: float = HAFF_GAMMA) -> ThermalCycle:
    """Self-consistent temperature of any periodic motion, J per grain.

    Collision k (k = 0 … K−1, in time order) warms the sphere from v⁻_k to
    v⁺_k = √(v⁻_k² + 2ΔE_k/m) (Eq. (8) per collision); between collisions it
    cools by Eq. (7) for interval_k; the period closes, v⁻₀ = v after the last
    interval.  E₀ = (m/2)(1/T_p) Σ_k ∫ v² over each interval.

    One period of warming and cooling, F, is increasing with slope < 1
    (cooling has slope (1 + a v Δ)⁻² < 1, warming √(v² + c) slope ≤ 1) and
    bounded (cooling ends below 1/(aΔ)), so the fixed point is unique and is
    bracketed by [0, √((aΔ_{K−1})⁻² + 2ΔE₀/m)]; we find it with Brent's method
    (bounded; plain iteration would crawl when cooling is weak, λ large).

    For one collision per period this is Eq. (8) with τ = T_p, and E₀ is
    Eq. (9) (T_p = T) or Eq. (15) (T_p = 2T) — tested in ``tests/test_thermal.py``.

    Parameters
    ----------
    delta_E_J : array
        Energy per grain at each collision, J.
    interval_s : array
        Time from each collision to the next (the last to the first of the next period), s.
    grains : Grains
        m (kg), e, λ (m).
    haff_gamma : float, default :data:`HAFF_GAMMA`

    Returns
    -------
    ThermalCycle
    """
    dE, dt = _as_inputs(delta_E_J, interval_s)
    a = cooling_rate(grains, haff_gamma)
    c = 2.0 * dE / grains.m
    K = dE.shape[0]
    Tp = float(math.fsum(dt))

    def g(s):
        if K == 1:  # Eq. (8) itself, in its cancellation-free form
            return -_eq8_residual(s, a * dt[0], c[0])
        v_end = _chain(s, c, dt, a)[3]
        return (v_end * v_end + c[0]) - s * s

    inv = 1.0 / (a * dt[-1])
    hi2 = inv * inv + c[0]  # (a product, not ** 2: float ** raises OverflowError where * gives inf)
    iterations = 0
    if hi2 <= 0.0 or g(0.0) <= 0.0:
        s = 0.0  # no net warming reaches collision 0: the sphere stays cold
        message = "no energy input: the sphere is at rest (E₀ = 0)"
        if hi2 > 0.0 and g(0.0) < 0.0:
            message = "the energy balance at collision 0 is negative at zero speed; speed clamped at 0"
    else:
        hi = math.sqrt(hi2) * (1.0 + 1e-12)
        s, info = brentq(g, 0.0, hi, xtol=1e-300, rtol=_RTOL, maxiter=FIXED_POINT_MAXITER, full_output=True,
                         disp=False)
        iterations = int(info.iterations)
        if not info.converged:
            vp, vm, cl, _ = _chain(s, c, dt, a)
            return ThermalCycle(converged=False, message=f"Brent did not converge in {FIXED_POINT_MAXITER} iterations: "
                                f"{info.flag}", temperature_J=math.nan, v_plus_m_s=vp, v_minus_m_s=vm,
                                delta_E_J=dE, interval_s=dt, period_s=Tp, iterations=iterations,
                                residual=math.nan, clamped=cl)
        message = "converged"
    vp, vm, cl, v_end = _chain(s, c, dt, a)
    w2 = v_end * v_end + c[0]
    if w2 < 0.0:
        cl[0] = True
    f_s = math.sqrt(max(w2, 0.0))
    if np.any(cl):
        message += f"; ΔE < 0 (Eq. 6) exhausted the sphere's energy at collision(s) {np.nonzero(cl)[0].tolist()}"
    integral = math.fsum((vp * vp * dt / (1.0 + a * vp * dt)).tolist())
    E0 = 0.5 * grains.m * integral / Tp
    return ThermalCycle(converged=True, message=message, temperature_J=E0, v_plus_m_s=vp, v_minus_m_s=vm,
                        delta_E_J=dE, interval_s=dt, period_s=Tp, iterations=iterations,
                        residual=abs(f_s - s), clamped=cl)


def asymptotic_temperature(delta_E_J, period_s: float, *, grains: Grains = PAPER_GRAINS,
                           haff_gamma: float = HAFF_GAMMA) -> float:
    """λ → 0 limit of :func:`thermal_cycle`: E₀ ≈ λ/((1 − e²)γ T_p) Σ_k √(m ΔE_k / 2), J.

    Valid for λ ≪ (1 − e²)γ v⁺_k Δ_k (each warming is radiated away long before
    the next collision): then v⁺_k → √(2ΔE_k/m) and each interval contributes
    ∫v²dt → v⁺_k λ/((1 − e²)γ), independent of its length.  Hence the scaling
    law E₀ ∝ λ/(1 − e²) at fixed Γ.  Collisions with ΔE_k ≤ 0 contribute 0.

    Parameters
    ----------
    delta_E_J : array
        Energy per grain of each collision in one motion period, J.
    period_s : float
        Motion period T_p, s.
    """
    Tp = check_positive("period_s", period_s)
    dE = np.atleast_1d(np.asarray(delta_E_J, dtype=float))
    kappa = (1.0 - grains.e**2) * check_positive("haff_gamma", haff_gamma)
    root = np.sqrt(0.5 * grains.m * np.clip(dE, 0.0, None))
    return float(grains.lam / (kappa * Tp) * math.fsum(root.tolist()))


def asymptotic_correction(interval_s, *, grains: Grains = PAPER_GRAINS, haff_gamma: float = HAFF_GAMMA) -> float:
    """Next term of the small-λ expansion: E₀ = asymptote − (m/(2T_p)) (λ/κ)² Σ_k 1/Δ_k + O(λ³), J.

    κ = (1 − e²)γ.  From ∫₀^Δ v² dt = (v⁺/a)(1 − 1/(1 + a v⁺ Δ)) with a = κ/λ and
    v⁺ = √(2ΔE/m) + O(λ²).  Returns the (negative) correction, J.
    """
    dt = np.atleast_1d(np.asarray(interval_s, dtype=float))
    kappa = (1.0 - grains.e**2) * check_positive("haff_gamma", haff_gamma)
    Tp = float(math.fsum(dt.tolist()))
    r = grains.lam / kappa
    return -0.5 * grains.m / Tp * (r * r) * math.fsum((1.0 / dt).tolist())


def weak_cooling_temperature(power_W: float, *, grains: Grains = PAPER_GRAINS, haff_gamma: float = HAFF_GAMMA) -> float:
    """λ → ∞ limit of :func:`thermal_cycle`: E₀ ≈ (m/2) (λ P / (m (1 − e²)γ))^{2/3}, J.

    Valid for λ ≫ (1 − e²)γ v T_p (the sphere barely cools within a period):
    v is then nearly constant, the energy balance per period is
    Σ 2ΔE_k/m = 2 a v³ T_p (from dv²/dt = −2 a v³, a = (1 − e²)γ/λ), so
    v = (λ P / (m (1 − e²)γ))^{1/3} with P = ΣΔE_k/T_p, and E₀ ≈ (m/2) v².
    Only the mean power matters in this regime.  ``power_W``: P per grain, W.
    """
    P = check_nonnegative("power_W", power_W)
    kappa = (1.0 - grains.e**2) * check_positive("haff_gamma", haff_gamma)
    return 0.5 * grains.m * (grains.lam * P / (grains.m * kappa)) ** (2.0 / 3.0)


# ---------------------------------------------------------------------------
# non-periodic motion: the thermal history along a run


@dataclasses.dataclass(frozen=True, kw_only=True)
class ThermalHistory:
    """Time-averaged temperature along a sequence of collisions (any motion).

    Attributes
    ----------
    temperature_J : float
        (m/2)⟨v²⟩ over the intervals after the transient, J per grain.
    duration_s : float
        Averaging time, s.
    n_collisions : int
        Collisions averaged over.
    transient : int
        Collisions skipped first (started cold, v = 0).
    v_plus_m_s : ndarray
        Speed after each warming, m/s.
    """

    temperature_J: float
    duration_s: float
    n_collisions: int
    transient: int
    v_plus_m_s: np.ndarray


def thermal_history(delta_E_J, interval_s, *, grains: Grains = PAPER_GRAINS, haff_gamma: float = HAFF_GAMMA,
                    transient: int = 10) -> ThermalHistory:
    """Warm and cool the sphere along a recorded sequence of collisions, J per grain.

    The sphere starts cold; collision i warms it by ΔE_i (Eq. (8)), then it cools
    by Eq. (7) for interval_i.  The memory of the start decays by a factor
    (1 + a v Δ)⁻² per collision (~1e-7 for the paper's grains), so a short
    transient suffices.  For a periodic sequence this converges to
    :func:`thermal_cycle`; for chaotic motion it is the time average.

    Parameters
    ----------
    delta_E_J : array
        ΔE per collision, J (N entries).
    interval_s : array
        Time after each collision until the next, s (N entries).
    transient : int, default 10
        Collisions excluded from the average (must leave at least one).
    """
    dE, dt = _as_inputs(delta_E_J, interval_s)
    transient = check_nonnegative_int("transient", transient)
    if transient >= dE.shape[0]:
        raise ParameterError("transient", transient, f"must be < the number of collisions {dE.shape[0]}")
    a = cooling_rate(grains, haff_gamma)
    c = 2.0 * dE / grains.m
    vp = np.empty_like(dE)
    v = 0.0
    for i in range(dE.shape[0]):  # bounded by the data
        v = math.sqrt(max(v * v + c[i], 0.0))
        vp[i] = v
        v = v / (1.0 + a * v * dt[i])
    seg = vp * vp * dt / (1.0 + a * vp * dt)
    dur = math.fsum(dt[transient:].tolist())
    E0 = 0.5 * grains.m * math.fsum(seg[transient:].tolist()) / dur
    return ThermalHistory(temperature_J=E0, duration_s=dur, n_collisions=int(dE.shape[0] - transient),
                          transient=transient, v_plus_m_s=vp)


# ---------------------------------------------------------------------------
# the paper's formulas for its Cases I-IV


@dataclasses.dataclass(frozen=True, kw_only=True)
class PaperTemperature:
    """E₀ from the paper's equation for a case.

    Attributes
    ----------
    case : str
        "I", "II", "III", "IV" or "other".
    equation : str
        "Eq. (9)", "Eq. (14)", "Eq. (15)", "Eq. (16)" or "" (not applicable).
    applicable : bool
        The orbit has the structure the equation assumes (collisions per period, period).
    v0_m_s : float
        v₀ from Eq. (8), m/s (NaN if not applicable).
    temperature_J : float
        E₀, J per grain (NaN if not applicable).
    message : str
    """

    case: str
    equation: str
    applicable: bool
    v0_m_s: float
    temperature_J: float
    message: str


_PAPER_SHAPE = {  # case: (equation, collisions per period, period in plate cycles)
    "I": ("Eq. (9)", 1, 1),
    "II": ("Eq. (14)", 2, 2),
    "III": ("Eq. (15)", 1, 2),
    "IV": ("Eq. (16)", 2, 4),
}


def paper_temperature(case: str, *, delta_E_J, interval_s, stuck, plate_period_s: float,
                      grains: Grains = PAPER_GRAINS, haff_gamma: float = HAFF_GAMMA) -> PaperTemperature:
    """E₀ from the paper's Eq. (9), (14), (15) or (16) for Case I, II, III or IV, J per grain.

    v₀ is Eq. (8) with the total energy per motion period and cooling over the
    motion period T_p (module docstring).  For Cases II/IV the first collision
    is the instantaneous one (``stuck`` False) and t_c21 is the interval after it.

    Parameters
    ----------
    case : {"I", "II", "III", "IV", "other"}
    delta_E_J, interval_s : array
        Per collision, J and s, one motion period.
    stuck : array of bool
        Sticking flag per collision.
    plate_period_s : float
        T = 1/f, s.
    """
    check_choice("case", case, ("I", "II", "III", "IV", "other"))
    nan = math.nan
    if case == "other":
        return PaperTemperature(case=case, equation="", applicable=False, v0_m_s=nan, temperature_J=nan,
                                message="the paper gives no formula outside Cases I-IV")
    eq, K, n = _PAPER_SHAPE[case]
    dE, dt = _as_inputs(delta_E_J, interval_s)
    st = np.atleast_1d(np.asarray(stuck, dtype=bool))
    T = check_positive("plate_period_s", plate_period_s)
    Tp = float(math.fsum(dt.tolist()))
    n_here = Tp / T
    if dE.shape[0] != K or abs(n_here - n) > 1e-6 * n:
        return PaperTemperature(case=case, equation=eq, applicable=False, v0_m_s=nan, temperature_J=nan,
                                message=f"{eq} assumes {K} collision(s) per {n}T; this orbit has "
                                f"{dE.shape[0]} per {n_here:.6g}T")
    total = math.fsum(dE.tolist())
    if total < 0.0:
        return PaperTemperature(case=case, equation=eq, applicable=False, v0_m_s=nan, temperature_J=nan,
                                message=f"total ΔE = {total:.6g} J < 0: Eq. (8) has no real v₀")
    v0 = v0_eq8(total, Tp, grains=grains, haff_gamma=haff_gamma)
    if case == "I":
        E0 = e0_eq9(v0, T, grains=grains, haff_gamma=haff_gamma)
    elif case == "III":
        E0 = e0_eq15(v0, T, grains=grains, haff_gamma=haff_gamma)
    else:
        inst = np.nonzero(~st)[0]
        if inst.size != 1:
            return PaperTemperature(case=case, equation=eq, applicable=False, v0_m_s=v0, temperature_J=nan,
                                    message=f"{eq} assumes one instantaneous and one sticking collision")
        t21 = float(dt[inst[0]])
        f = e0_eq14 if case == "II" else e0_eq16
        E0 = f(v0, t21, T, grains=grains, haff_gamma=haff_gamma)
    return PaperTemperature(case=case, equation=eq, applicable=True, v0_m_s=v0, temperature_J=E0, message="")
