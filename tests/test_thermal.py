"""Haff cooling (Eq. 7), v₀ (Eq. 8), E₀ (Eqs. 9, 14-16) and the self-consistent thermal cycle.

Oracles: mpmath (40 digits) solutions of Eq. (8) and of the fixed point, direct
quadrature of Eq. (7), the printed Eqs. (9)/(15), and the small- and large-λ
asymptotes derived in docs/energy.md.
"""

from __future__ import annotations

import math

import mpmath as mp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dynsys import PAPER_GRAINS, Grains, ParameterError
from dynsys.physics.thermal import (
    asymptotic_correction,
    asymptotic_temperature,
    cooling_rate,
    e0_eq9,
    e0_eq14,
    e0_eq15,
    e0_eq16,
    haff_square_integral,
    haff_velocity,
    paper_temperature,
    thermal_cycle,
    thermal_history,
    v0_eq8,
    weak_cooling_temperature,
)

T = 0.05  # s, one plate period at f = 20 Hz
G0 = PAPER_GRAINS
dE_st = st.floats(min_value=1e-12, max_value=1e-6)  # J: spans the paper's ~1e-8 J
lam_st = st.floats(min_value=1e-9, max_value=1e-1)  # m: deep in both regimes
e_st = st.floats(min_value=0.0, max_value=0.999)

mp.mp.dps = 40


def _mp_v0(dE, tau, g: Grains, haff_gamma=1.0):
    # Eq. (8) with Eq. (7), solved in 40 digits from a bracket-free start at √(2ΔE/m)
    m, lam, k = mp.mpf(g.m), mp.mpf(g.lam), (1 - mp.mpf(g.e) ** 2) * haff_gamma
    c = 2 * mp.mpf(dE) / m
    f = lambda x: x**2 - (x * lam / (k * x * tau + lam)) ** 2 - c  # noqa: E731
    lo, hi = mp.sqrt(c), mp.sqrt(c) * 2 + (2 * c * lam / (k * tau)) ** (mp.mpf(1) / 3) * 2
    return mp.findroot(f, (lo, hi), solver="anderson")


def _mp_cycle(dEs, dts, g: Grains, iters=400):
    # the fixed point in 40 digits: plain iteration (a contraction: slope < 1) for a start,
    # then the secant method on cycle(v) - v.  Iteration alone is not enough: with weak
    # cooling (e -> 1, small ΔE) the slope tends to 1 and 400 steps leave ~1e-10
    m, lam, k = mp.mpf(g.m), mp.mpf(g.lam), 1 - mp.mpf(g.e) ** 2
    c = [2 * mp.mpf(x) / m for x in dEs]
    dts = [mp.mpf(x) for x in dts]

    def cycle(v):
        vp = []
        for j in range(len(c)):
            v = mp.sqrt(v * v + c[j])
            vp.append(v)
            v = v * lam / (k * v * dts[j] + lam)
        return v, vp

    v = mp.sqrt(c[0])
    for _ in range(iters):
        v = cycle(v)[0]
    v = mp.findroot(lambda x: cycle(x)[0] - x, v)
    vp = cycle(v)[1]
    integral = sum(x * x * lam * d / (k * x * d + lam) for x, d in zip(vp, dts))
    return m / 2 * integral / sum(dts), vp


# --- Eq. (7) ---------------------------------------------------------------------------------


@given(st.floats(min_value=1e-3, max_value=10.0), lam_st, e_st)
def test_haff_solves_its_ode_and_integrates(v0, lam, e):
    g = G0.replace(lam=lam, e=e)
    a = cooling_rate(g)
    t = 0.7 * T
    # dv/dt = −a v² (Haff): compare with an mpmath derivative of the same formula
    mpv = lambda s: mp.mpf(v0) * lam / ((1 - mp.mpf(e) ** 2) * v0 * s + lam)  # noqa: E731
    assert float(mp.diff(mpv, t)) == pytest.approx(-a * haff_velocity(t, v0, grains=g) ** 2, rel=1e-12)
    assert haff_velocity(t, v0, grains=g) == pytest.approx(float(mpv(t)), rel=1e-14)
    # ∫₀^Δ v² dt by quadrature (the term of Eqs. (9), (14)-(16))
    ref = mp.quad(lambda s: mpv(s) ** 2, [0, t])
    assert haff_square_integral(v0, t, grains=g) == pytest.approx(float(ref), rel=1e-13)


def test_haff_gamma_is_a_rescaling_of_one_minus_e2():
    # γ only appears as (1 − e²)γ: γ = 2 at e equals γ = 1 at e' with 1 − e'² = 2(1 − e²)
    e = 0.95
    e2 = math.sqrt(1 - 2 * (1 - e * e))
    a = thermal_cycle([1e-8, 3e-9], [0.03, 0.07], grains=G0.replace(e=e), haff_gamma=2.0).temperature_J
    b = thermal_cycle([1e-8, 3e-9], [0.03, 0.07], grains=G0.replace(e=e2), haff_gamma=1.0).temperature_J
    assert a == pytest.approx(b, rel=1e-13)  # e2 carries one rounding; amplified ≲ 10×


# --- Eq. (8) ----------------------------------------------------------------------------------


@given(dE_st, lam_st, e_st, st.floats(min_value=0.2, max_value=4.0))
def test_v0_eq8_against_mpmath(dE, lam, e, n):
    g = G0.replace(lam=lam, e=e)
    v0 = v0_eq8(dE, n * T, grains=g)
    # Brent to 4 eps on a cancellation-free residual; the root is well conditioned
    # (Eq. (8)'s left side grows at least linearly in v₀)
    assert v0 == pytest.approx(float(_mp_v0(dE, n * T, g)), rel=1e-14)


def test_v0_eq8_rejects_negative_energy():
    with pytest.raises(ParameterError, match="delta_E_J"):
        v0_eq8(-1e-9, T)
    assert v0_eq8(0.0, T) == 0.0


# --- the general cycle reduces to Eqs. (9) and (15) ----------------------------------------------


@given(dE_st, lam_st, e_st)
def test_general_cycle_is_eq9_for_one_collision_per_period(dE, lam, e):
    g = G0.replace(lam=lam, e=e)
    cyc = thermal_cycle([dE], [T], grains=g)
    v0 = v0_eq8(dE, T, grains=g)
    assert cyc.converged
    # the same root (same residual function, same bracket) and two algebraic forms
    # of the same average: a few ulps
    assert cyc.v_plus_m_s[0] == pytest.approx(v0, rel=1e-15)
    assert cyc.temperature_J == pytest.approx(e0_eq9(v0, T, grains=g), rel=1e-14)
    E_mp = mp.mpf(g.m) / 2 * mp.mpf(v0) ** 2 * g.lam / ((1 - mp.mpf(e) ** 2) * v0 * T + g.lam)
    assert cyc.temperature_J == pytest.approx(float(E_mp), rel=1e-14)


@given(dE_st, lam_st, e_st)
def test_general_cycle_is_eq15_for_one_collision_per_two_periods(dE, lam, e):
    g = G0.replace(lam=lam, e=e)
    cyc = thermal_cycle([dE], [2 * T], grains=g)
    v0 = v0_eq8(dE, 2 * T, grains=g)
    assert cyc.temperature_J == pytest.approx(e0_eq15(v0, T, grains=g), rel=1e-14)


@given(st.lists(dE_st, min_size=2, max_size=4), st.floats(min_value=1e-9, max_value=1e-3), e_st, st.data())
def test_general_cycle_against_mpmath_fixed_point(dEs, lam, e, data):
    g = G0.replace(lam=lam, e=e)
    w = data.draw(st.lists(st.floats(min_value=0.05, max_value=1.0), min_size=len(dEs), max_size=len(dEs)))
    dts = [T * len(dEs) * x / sum(w) for x in w]
    cyc = thermal_cycle(dEs, dts, grains=g)
    ref, vp = _mp_cycle(dEs, dts, g)
    assert cyc.converged and cyc.iterations <= 200
    # Brent to 4 eps on F(v)² − v²; E₀ sums K positive terms: 1e-13
    assert cyc.temperature_J == pytest.approx(float(ref), rel=1e-13)
    np.testing.assert_allclose(cyc.v_plus_m_s, [float(x) for x in vp], rtol=1e-13)


def test_cycle_with_weak_cooling_still_converges():
    # λ = 1 km: almost no cooling, plain iteration would need ~1e6 steps; Brent is bounded
    g = G0.replace(lam=1e3)
    cyc = thermal_cycle([1e-8, 2e-8], [0.02, 0.08], grains=g)
    assert cyc.converged and cyc.iterations < 100
    # the cycle closes: cooling v⁺_k over interval_k (Eq. 7) gives v⁻_{k+1}, the last back to v⁻_0
    cooled = haff_velocity(cyc.interval_s, cyc.v_plus_m_s, grains=g)
    np.testing.assert_allclose(np.roll(cooled, 1), cyc.v_minus_m_s, rtol=1e-13)
    # and the warming is Eq. (8) per collision: (m/2)(v⁺² − v⁻²) = ΔE_k.  v² ~ 1e2 (m/s)² against
    # 2ΔE/m ~ 0.3: the subtraction loses ~3 digits, hence 1e-12
    np.testing.assert_allclose(0.5 * g.m * (cyc.v_plus_m_s**2 - cyc.v_minus_m_s**2), [1e-8, 2e-8], rtol=1e-12)


def test_thermal_history_converges_to_the_cycle():
    dEs, dts = [7.6e-9, 1.44e-8], [0.0423, 0.0577]
    cyc = thermal_cycle(dEs, dts)
    hist = thermal_history(dEs * 50, dts * 50, transient=10)
    # the start is forgotten after ~2 collisions (factor ~1e-7 each); rounding only
    assert hist.temperature_J == pytest.approx(cyc.temperature_J, rel=1e-12)


def test_negative_energy_is_clamped_and_reported():
    cyc = thermal_cycle([-1e-9, 1e-8], [0.05, 0.05])
    assert cyc.converged and cyc.temperature_J > 0.0
    assert cyc.clamped[0] and "ΔE < 0" in cyc.message
    cold = thermal_cycle([-1e-9], [0.05])
    assert cold.temperature_J == 0.0


# --- the paper's Eqs. (14), (16) against the general cycle -------------------------------------


def test_eq14_eq16_are_two_haff_segments_from_one_v0():
    v0, t21 = 0.5, 0.013
    s = lambda d: haff_square_integral(v0, d)  # noqa: E731
    assert e0_eq14(v0, t21, T) == pytest.approx(0.5 * G0.m * (s(t21) + s(2 * T - t21)) / (2 * T), rel=1e-14)
    assert e0_eq16(v0, t21, T) == pytest.approx(0.5 * G0.m * (s(t21) + s(4 * T - t21)) / (4 * T), rel=1e-14)


def test_eq14_overestimates_the_self_consistent_cycle():
    # small λ: each segment radiates its warming, ∫v² ≈ v⁺/a.  Eq. (14) starts both
    # segments from v₀ = √(2(ΔE₁+ΔE₂)/m); the cycle starts them from √(2ΔE_k/m).
    # Ratio → 2√(ΔE₁+ΔE₂)/(√ΔE₁ + √ΔE₂) ∈ [√2, 2]
    dE1, dE2, t21 = 7.6e-9, 1.44e-8, 0.0423
    r = paper_temperature("II", delta_E_J=[dE1, dE2], interval_s=[t21, 2 * T - t21], stuck=[False, True],
                          plate_period_s=T)
    gen = thermal_cycle([dE1, dE2], [t21, 2 * T - t21]).temperature_J
    expect = 2 * math.sqrt(dE1 + dE2) / (math.sqrt(dE1) + math.sqrt(dE2))
    assert r.applicable and r.equation == "Eq. (14)"
    assert r.temperature_J / gen == pytest.approx(expect, rel=2e-3)  # O(λ/((1−e²)v₀t21)) ≈ 1e-3


def test_paper_temperature_refuses_mismatched_orbits():
    r = paper_temperature("III", delta_E_J=[1e-8, 1e-8], interval_s=[0.05, 0.05], stuck=[False, True],
                          plate_period_s=T)
    assert not r.applicable and math.isnan(r.temperature_J) and "assumes" in r.message
    r = paper_temperature("I", delta_E_J=[1e-8], interval_s=[T], stuck=[True], plate_period_s=T)
    assert r.applicable and r.temperature_J == pytest.approx(thermal_cycle([1e-8], [T]).temperature_J, rel=1e-14)


# --- scaling law: λ → 0 and λ → ∞ ---------------------------------------------------------------


@pytest.mark.parametrize("dEs,dts", [([1e-8], [T]), ([7.6e-9, 1.44e-8], [0.0423, 0.0577]),
                                     ([2e-9, 5e-9, 1e-8], [0.03, 0.1, 0.07])])
def test_small_lambda_asymptote_and_its_correction(dEs, dts):
    Tp = sum(dts)
    errs = []
    for lam in (1e-6, 1e-7, 1e-8):
        g = G0.replace(lam=lam)
        E0 = thermal_cycle(dEs, dts, grains=g).temperature_J
        asym = asymptotic_temperature(dEs, Tp, grains=g)
        corr = asymptotic_correction(dts, grains=g)
        # leading order: relative error O(λ/((1−e²) v₀ Δ)) ≈ 1e-3 at λ = 1e-6 m
        assert E0 / asym == pytest.approx(1.0, rel=3e-3 * lam / 1e-6)
        errs.append(abs((E0 - asym) / corr - 1.0))
    # with the λ² term the remainder is O(λ³): (E0 − asym)/corr → 1 linearly in λ
    assert errs[0] < 1e-2 and errs[1] < errs[0] / 5 and errs[2] < errs[1] / 5


def test_scaling_with_e_and_lambda():
    # E₀ ∝ λ / (1 − e²) in the small-λ regime (the paper's "scaling law")
    base = thermal_cycle([1e-8], [T], grains=G0).temperature_J
    assert thermal_cycle([1e-8], [T], grains=G0.replace(lam=1e-7)).temperature_J / base == pytest.approx(0.1, rel=2e-3)
    e2 = math.sqrt(1 - 0.5 * (1 - 0.95**2))  # halves 1 − e²
    assert thermal_cycle([1e-8], [T], grains=G0.replace(e=e2)).temperature_J / base == pytest.approx(2.0, rel=2e-3)


@pytest.mark.parametrize("dEs,dts", [([1e-8], [T]), ([7.6e-9, 1.44e-8], [0.0423, 0.0577])])
def test_large_lambda_asymptote(dEs, dts):
    # λ ≫ (1−e²) v T_p: E₀ → (m/2)(λP/(m(1−e²)))^{2/3}; relative error O((aΔ v)^{1}) ~ (λ₀/λ)^{1/3}
    P = sum(dEs) / sum(dts)
    r = []
    for lam in (1e2, 1e4, 1e6):
        g = G0.replace(lam=lam)
        r.append(thermal_cycle(dEs, dts, grains=g).temperature_J / weak_cooling_temperature(P, grains=g))
    assert abs(r[2] - 1) < 1e-2 and abs(r[2] - 1) < abs(r[1] - 1) < abs(r[0] - 1)
