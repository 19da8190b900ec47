"""Energy per collision (Eq. 6 and dissipated), mean power P, energy_report, `dynsys energy`.

Oracles: algebraic identities of the two energy models, the closed form of the
flight-locked orbit (V⁻ = −nπ, u = nπ in g/ω for every Γ), the grazing
condition √(Γ²−1) + arcsin(1/Γ) = 3π/2 solved here independently, and long
heyoka runs against the Newton-refined orbit.
"""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.optimize import brentq

from dynsys import PAPER_GRAINS, ParameterError, simulate
from dynsys.config.params import paper_drive
from dynsys.cli import main
from dynsys.physics.energy import (
    ENERGY_MODELS,
    CollisionCycle,
    collision_energy,
    cycle_from_run,
    energy_factor,
    energy_report,
    mean_power,
    plate_work,
    run_mean_power,
)
from dynsys.config.params import critical_gamma
from dynsys.orbits.returnmap import find_orbit, flight_locked_orbit

M = PAPER_GRAINS.m
vel = st.floats(min_value=-50.0, max_value=50.0, allow_nan=False)


# --- per collision -----------------------------------------------------------------------


@given(vel, vel)
def test_eq6_is_dissipated_plus_plate_work(V, u):
    # (m/2)(3u² − 4uV + V²) = (m/2)(V − u)² + m u (u − V): three O(m·50²) terms,
    # so compare at a few ulps of the largest
    eq6 = collision_energy(V, u, m=M, energy_model="paper-eq6")
    dis = collision_energy(V, u, m=M, energy_model="dissipated")
    scale = M * (u * u + V * V + abs(u * V)) + 1e-300
    assert abs(eq6 - (dis + plate_work(V, u, m=M))) <= 1e-14 * scale
    # and the printed polynomial itself
    assert abs(eq6 - 0.5 * M * (3 * u * u - 4 * u * V + V * V)) <= 1e-14 * scale


@given(vel, vel)
def test_eq6_sign(V, u):
    # for an impact (V ≤ u) Eq. (6) is negative exactly when 3u < V < u
    if V > u:
        V, u = u, V
    eq6 = energy_factor(V, u, "paper-eq6")
    if 3 * u < V < u:
        assert eq6 < 0.0
    else:
        assert eq6 >= 0.0


@given(vel, vel, vel)
def test_dissipated_is_frame_independent_eq6_is_not(V, u, shift):
    # a Galilean boost changes V and u by the same amount
    d0 = energy_factor(V, u, "dissipated")
    d1 = energy_factor(V + shift, u + shift, "dissipated")
    assert abs(d1 - d0) <= 1e-12 * (1 + d0)  # rounding of V−u after the shift (≤ 150 · eps relative)
    e0 = energy_factor(V, u, "paper-eq6")
    e1 = energy_factor(V + shift, u + shift, "paper-eq6")
    # Eq. (6) changes by the change of the plate work, shift·(u − V)
    assert abs((e1 - e0) - shift * (u - V)) <= 1e-11 * (1 + abs(e0) + abs(e1) + abs(shift * (u - V)))


def test_bad_energy_model_is_rejected():
    with pytest.raises(ParameterError, match="energy_model"):
        energy_factor(0.0, 1.0, "eq7")


def test_cycle_must_close():
    with pytest.raises(ParameterError, match="interval"):
        CollisionCycle(gamma=2.0, period=1, phase=[1.0], v_ball=[-1.0], v_plate=[1.0], interval=[6.0], stuck=[True])


# --- flight-locked orbits: P is a constant of Γ --------------------------------------------


def _flight_locked_gammas(n, k=4):
    lo, hi = critical_gamma(n), math.sqrt((n * math.pi) ** 2 + 4.0)  # loss of sticking .. flip
    return [lo + (hi - lo) * (i + 0.5) / k for i in range(k)]


@pytest.mark.parametrize("n", [1, 2])
def test_flight_locked_power_is_constant(n):
    # closed form: one impact per n periods with V⁻ − u = −2nπ g/ω, so
    # P = (m/2)(2nπ g/ω)² / (nT) for "dissipated" and, with V⁻ = −nπ, u = nπ,
    # (m/2)·8n²π²(g/ω)²/(nT) = twice that for Eq. (6)
    drive = paper_drive(3.5)
    vs = drive.velocity_scale_m_s
    P_dis = 0.5 * M * (2 * n * math.pi * vs) ** 2 / (n * drive.period_s)
    for G in _flight_locked_gammas(n):
        orb = find_orbit(G)
        assert orb.converged and orb.period == n and orb.pattern == "I", orb.message
        cyc = CollisionCycle.from_orbit(orb)
        p = mean_power(cyc).power_W
        p6 = mean_power(cyc, energy_model="paper-eq6").power_W
        # the orbit's w⁻ is a Newton root of the closed-form gap, accurate to a few
        # ulps of 2nπ; squaring doubles the relative error: 1e-13 leaves ~50 ulps
        assert p == pytest.approx(P_dis, rel=1e-13, abs=0)
        assert p6 == pytest.approx(2 * P_dis, rel=1e-13, abs=0)


def test_flight_locked_closed_form_cycle():
    # the same constant without any integration: build the cycle from the closed form
    drive = paper_drive(3.5)
    for G in _flight_locked_gammas(1, 3):
        fl = flight_locked_orbit(G, 1)
        u = G * math.cos(fl["phase"])
        cyc = CollisionCycle(gamma=G, period=1, phase=[fl["phase"]], v_ball=[u + fl["relative_velocity"]],
                             v_plate=[u], interval=[2 * math.pi], stuck=[False])
        p = mean_power(cyc).power_W
        # u = Γ cos(arccos(π/Γ)) = π to rounding (a few ulps)
        assert p == pytest.approx(0.5 * M * (2 * math.pi * drive.velocity_scale_m_s) ** 2 * 20.0, rel=1e-14)


# --- grazing: P and E₀ vanish ----------------------------------------------------------------


def _grazing_gamma(k):
    # take-off at τ_s, tangential landing at the window end τ_e + 2πk (docs/model.md)
    return brentq(lambda G: math.sqrt(G * G - 1) + math.asin(1 / G) - (k + 0.5) * math.pi,
                  1.0 + 1e-12, 50.0, xtol=1e-15, rtol=8.9e-16)


@pytest.mark.parametrize("k", [1, 2])
def test_power_and_temperature_vanish_at_grazing(k):
    Gs = _grazing_gamma(k)
    ref = energy_report(Gs + 0.05)  # a generic point of the same sticking band
    at = energy_report(Gs)
    # at Γ* the landing relative velocity is 0 to rounding of the landing root (|w⁻| ≲ 1e-7 g/ω
    # would give P/P_ref ≲ 1e-14); allow 1e-12
    assert at.power_W <= 1e-12 * ref.power_W
    assert at.temperature_J <= 1e-6 * ref.temperature_J  # E₀ ~ v₀² there: (1e-6)² ≪ 1e-6
    # on both sides P → 0 like |Γ − Γ*|^(4/3): the landing at Γ* is at the window end,
    # where relative velocity AND relative acceleration vanish, so the gap near it is
    # h ≈ a·δ + b·s³, the landing velocity ∝ s² ∝ δ^(2/3) and ΔE ∝ δ^(4/3)
    for side in (-1, 1):
        p1 = energy_report(Gs + side * 1e-6).power_W
        p2 = energy_report(Gs + side * 1e-5).power_W
        assert p1 > 0.0 and p2 > 0.0
        # ratio 10^(4/3) = 21.54; 5 % covers the next order (relative O(δ^(1/3)) ≈ 1-2 %)
        assert p2 / p1 == pytest.approx(10 ** (4 / 3), rel=0.05), (side, p2 / p1)


def test_eq6_power_is_negative_next_to_the_well():
    # u ≈ −√(Γ*²−1) < 0 and V⁻ → u: 3u < V⁻ < u, so Eq. (6) takes energy out
    Gs = _grazing_gamma(1)
    for d in (-1e-4, 1e-4):
        assert energy_report(Gs + d, energy_model="paper-eq6").power_W < 0.0
        assert energy_report(Gs + d, energy_model="dissipated").power_W > 0.0


# --- independent methods ---------------------------------------------------------------------


@pytest.mark.parametrize("G", [2.0, 4.0, 5.5, 6.9, 7.2])
def test_orbit_power_matches_long_run(G):
    orb = find_orbit(G)
    assert orb.converged, orb.message
    run = simulate(G, n_impacts=12 * len(orb.impacts) + 1, transient=500)
    cyc_run = cycle_from_run(run.impacts, gamma=G)
    assert cyc_run is not None and cyc_run.period == orb.period
    for model in ENERGY_MODELS:
        p_orb = mean_power(CollisionCycle.from_orbit(orb), energy_model=model).power_W
        p_cyc = mean_power(cyc_run, energy_model=model).power_W
        p_avg = run_mean_power(run.impacts, gamma=G, energy_model=model).power_W
        # heyoka (tol 2.2e-16) vs Newton on the closed-form map: phases agree to ~1e-13,
        # velocities to ~1e-12 relative; the run covers exactly 12 periods
        assert p_cyc == pytest.approx(p_orb, rel=1e-10)
        assert p_avg == pytest.approx(p_orb, rel=1e-10)


def test_report_for_chaos_is_a_labelled_time_average():
    # Γ = 7.44 lies in the window of long-period orbits between the 4T and 3T sticking bands
    orb = find_orbit(7.44)
    if orb.converged:
        pytest.skip(f"Γ = 7.44 converged to {orb.signature}; no chaotic point to test here")
    r = energy_report(7.44, orbit=orb, fallback_impacts=4000)
    assert r.method == "time-average" and r.case == "other" and r.period is None
    assert r.power_W > 0 and r.temperature_J > 0
    assert r.to_dict()["collisions"] == []


# --- CLI --------------------------------------------------------------------------------------


def test_cli_json(capsys):
    assert main(["energy", "--gamma", "4.0", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("gamma", "case", "period", "parameters", "power_W", "temperature_J", "collisions", "units"):
        assert key in d
    assert d["case"] == "II" and d["period"] == 2 and len(d["collisions"]) == 2
    assert set(d["parameters"]) >= {"f_hz", "g_m_s2", "e", "lambda_m", "m_kg"}
    c = d["collisions"][0]
    assert set(c) >= {"phase", "delta_E_J", "v0_m_s"}
    # the JSON's P is Σ ΔE over the period
    assert d["power_W"] == pytest.approx(sum(x["delta_E_J"] for x in d["collisions"]) * 20.0 / 2, rel=1e-14)


def test_cli_text_and_errors(capsys):
    assert main(["energy", "--gamma", "2.0", "--energy-model", "paper-eq6"]) == 0
    out = capsys.readouterr().out
    assert "W" in out and "J" in out and "Case I" in out
    assert main(["energy", "--gamma", "2.0", "--energy-model", "bogus"]) == 2
    assert "energy" in capsys.readouterr().err
    assert main(["energy", "--gamma", "0.5"]) == 2
    assert "gamma" in capsys.readouterr().err


@pytest.mark.parametrize("n", [1, 2])
def test_flight_locked_temperature_has_a_closed_asymptote(n):
    # λ → 0 on the flight-locked band-n orbit: ΔE = (m/2)(2nπ g/ω)² once per nT, so
    # E₀ → λ/((1−e²)nT)·√(mΔE/2) = λ m π (g/ω) / ((1−e²) T), the same for every n and Γ
    G = _flight_locked_gammas(n, 3)[1]
    grains = PAPER_GRAINS.replace(lam=1e-9)
    drive = paper_drive(G)
    closed = grains.lam * grains.m * math.pi * drive.velocity_scale_m_s / ((1 - grains.e**2) * drive.period_s)
    r = energy_report(G, grains=grains)
    assert r.signature == f"{n}T:I"
    # next order is −λ/((1−e²) v₀ nT) ≈ −4e-7 relative (docs/energy.md); allow 1e-6
    assert r.temperature_J == pytest.approx(closed, rel=1e-6)
    assert r.asymptotic_temperature_J == pytest.approx(closed, rel=1e-13)  # only the orbit's rounding
