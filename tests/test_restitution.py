"""The ball with restitution r > 0 on the one impact map: step and Jacobian, chattering, runs,
orbits, closed forms, the cascade by continuation, Lyapunov exponents.

References: the mpmath engine of tests/_reference.py extended in
tests/_restitution_reference.py (independent landing solve, 50 digits), the
closed forms derived in docs/restitution.md (dynsys.orbits.closed_forms: oracles
only), and Feigenbaum's constant.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import mpmath as mp
import numpy as np
import pytest

from dynsys._validate import ParameterError
from dynsys.model.chatter import accumulation_time, acceleration_range, chatter_jump
from dynsys.step.flight import Flight
from dynsys.model.hybrid import TWO_PI, takeoff_phase
from dynsys.config.effects import Effects
from dynsys.engines.kernel import KernelEngine
from dynsys.model.records import Start, Status
from dynsys.orbits import closed_forms as CF
from dynsys.orbits.bifurcation import cascade
from dynsys.orbits.lyapunov import lyapunov_exponents
from dynsys.orbits.returnmap import find_orbit, impact_map, solve_orbit
from tests._restitution_reference import ref_hops_accumulation, ref_jacobian, ref_step


def K(r, **kw):
    """The kernel engine of the model with restitution r."""
    return KernelEngine(effects=Effects(restitution=r), **kw)


def step(phi, w, gamma, r):
    return K(r).map_step(phi, gamma, relative_velocity=w)


def run(gamma, r, n, **kw):
    return K(r, **{k: kw.pop(k) for k in ("max_chatter",) if k in kw}).run(gamma, n_impacts=n, **kw)


def flips_of(casc):
    return [p for p in casc.points if p.kind == "period-doubling"]


def period(sig):
    return int(sig.split("T")[0])

FEIGENBAUM_DELTA = 4.669201609102990  # Feigenbaum's constant (OEIS A006890)
JUMP_BOUND = 1e-12
"""The accuracy docs/restitution.md promises for a chatter's accumulation instant (rad): written
here, not imported, so that loosening the code's tolerance fails these tests."""
HOP_BOUND = 100_000
"""The bound on exact hops per chatter that docs/restitution.md documents."""


# --- the map and its exact Jacobian -------------------------------------------------------------

STEP_CASES = [  # (Γ, r, φ, w⁻): instantaneous (I) steps in and outside the take-off window
    (2.5, 0.5, 1.0, -2.0),
    (1.6, 0.5, 0.8, -4.2),
    (3.7, 0.3, 2.5, -1.0),
    (4.2, 0.9, 0.3, -0.5),
    (1.1, 0.8, 5.9, -1.7),
]


@pytest.mark.parametrize("gamma,r,phi,w", STEP_CASES)
def test_step_and_jacobian_match_mpmath(gamma, r, phi, w):
    s = step(phi, w, gamma, r)
    assert s.ok and s.kind == "I"
    t_ref, w_ref = ref_step(gamma, r, phi, w)
    # next impact: the double landing solve is accurate to a few ulps of the phase
    assert abs(s.cycles * TWO_PI + s.phase - float(t_ref)) < 1e-12
    assert abs(s.relative_velocity - float(w_ref)) < 1e-12
    # Jacobian: central differences in 50 digits with h = 1e-18 (error ~1e-36); the
    # double formulas lose at most the conditioning of the landing (~1e-13 relative)
    Jr = np.array([[float(x) for x in row] for row in ref_jacobian(gamma, r, phi, w)])
    J = s.jacobian
    assert np.max(np.abs(J - Jr)) <= 1e-11 * max(1.0, np.max(np.abs(Jr)))


@pytest.mark.parametrize("gamma,r,phi,w", STEP_CASES)
def test_determinant_is_r2_velocity_ratio(gamma, r, phi, w):
    # Liouville on the section h = 0 (docs/restitution.md): det J = r² w⁻_i / w⁻_{i+1}
    s = step(phi, w, gamma, r)
    assert np.linalg.det(s.jacobian) == pytest.approx(r * r * w / s.relative_velocity, rel=1e-12)


def test_r0_step_is_the_paper_map():
    # r = 0 is the w⁺ = 0 subspace of the same map: an r > 0 engine asked with the paper's
    # law gives the paper's step, and the r -> 0 step tends to it
    from dynsys.step.impact import ImpactLaw

    for gamma in (1.8, 2.9, 3.9, 4.5, 7.0):
        for phi in (0.3, 1.2, 2.0, 4.0):
            a = K(0.5).map_step(phi, gamma, relative_velocity=-1.0, impact_law=ImpactLaw(0.0))
            b = impact_map(phi, gamma)
            assert a.phase == b.phase and a.relative_velocity == b.relative_velocity and a.stuck == b.stuck
            assert a.derivative_w == 0.0 and a.velocity_derivative_w == 0.0


def test_bad_restitution():
    with pytest.raises(ParameterError, match="restitution"):
        step(1.0, -1.0, 2.0, 1.0)
    with pytest.raises(ParameterError, match="restitution"):
        run(2.0, -0.1, 10)
    with pytest.raises(ParameterError, match="relative_velocity"):
        K(0.5).map_step(1.0, 2.0)  # the state is (φ, w⁻): w⁻ is required with r > 0


# --- chattering -----------------------------------------------------------------------------------


def test_chatter_rule_constant_acceleration():
    # a constant a: hops 2w r^k/|a|, sum 2w/(|a|(1-r)) (rule C1)
    assert accumulation_time(0.1, -0.5, 0.5) == pytest.approx(2 * 0.1 / 0.5 / 0.5, rel=1e-15)


def test_acceleration_range_is_exact():
    g = 2.0
    lo, hi = acceleration_range(1.0, 2.0, g)
    xs = np.linspace(1.0, 3.0, 200001)
    assert lo == pytest.approx(np.min(g * np.sin(xs) - 1), abs=1e-9)
    assert hi == pytest.approx(np.max(g * np.sin(xs) - 1), abs=1e-9)


@pytest.mark.parametrize("gamma,r,phi,w_plus", [(2.0, 0.5, 4.0, 2e-7), (3.0, 0.8, 3.5, 1e-9), (1.5, 0.3, 5.0, 1e-6)])
def test_chatter_jump_bound_holds_against_exact_hops(gamma, r, phi, w_plus):
    jump = chatter_jump(phi, w_plus, gamma, r, tol=1e-6)
    assert jump is not None
    acc = ref_hops_accumulation(gamma, r, phi, w_plus)
    err = abs(float(acc - mp.mpf(phi)) - jump.duration)
    # the rigorous bound (C2) covers the exact accumulation (plus double rounding of T0)
    assert err <= jump.error_bound + 1e-15 * jump.duration
    assert jump.lower - 1e-15 <= float(acc - mp.mpf(phi)) <= jump.upper + 1e-15


def test_chatter_at_moderate_gamma():
    # hard case: Γ = 2, r = 0.5 chatters; every chatter bounded and counted, take-off at tau_s
    res = run(2.0, 0.5, 300)
    assert res.status == Status.COMPLETED and res.bound_reached == ""
    assert len(res.chatters) >= 3
    ts = takeoff_phase(2.0)
    for c in res.chatters:
        assert 0 < c["hops"] < 1000
        assert c["error_bound"] <= JUMP_BOUND
        assert c["accumulation_phase"] < c["takeoff_phase"]
        assert math.remainder(c["takeoff_phase"] - ts, TWO_PI) == pytest.approx(0.0, abs=1e-12)
    # hops inside a chatter decay (geometrically, ratio ~ r)
    i = res.chatters[0]["index"]
    v = np.abs(res.impacts.v_rel[i:i + res.chatters[0]["hops"] + 1])
    ratios = v[1:] / v[:-1]
    assert np.all(ratios[2:] < 0.6) and np.all(ratios[2:] > 0.4)


def test_chattering_orbit_says_so():
    orb = find_orbit(2.0, effects=Effects(restitution=0.5))
    assert orb.converged and "C" in orb.pattern and "chatter" in orb.message and orb.chatters
    # after a chatter the map forgets the input: both multipliers vanish
    assert np.all(np.abs(orb.multipliers) < 1e-12)


def test_chatter_bound_is_reported():
    res = run(2.0, 0.5, 300, max_chatter=3)
    assert res.status == Status.FAILED and res.bound_reached == "chatter"
    assert "chatter bound" in res.message and "max_chatter" in res.message
    st = K(0.5, max_chatter=3).map_step(3.5, 2.0, relative_velocity=-0.8)
    assert not st.ok and "chatter bound" in st.message


def test_r099_bounded():
    # hard case: r = 0.99 (slow decay; thousands of hops per chatter if any); bounded, honest
    res = run(2.0, 0.99, 2000)
    assert res.status in (Status.COMPLETED, Status.FAILED)
    assert len(res.impacts) == 2000 or res.bound_reached == "chatter"
    assert all(c["hops"] <= HOP_BOUND for c in res.chatters)
    # a slow chatter: small rebound outside the window decays by 1% per hop
    res = run(2.0, 0.99, 3000, start=Start(phase=4.0, height=0.0, velocity=-0.01))
    assert res.status == Status.COMPLETED
    c = res.chatters[0]
    assert 500 < c["hops"] < 5000 and c["error_bound"] <= JUMP_BOUND
    # rule C1 from the start (a ≈ Γ sin 4 - 1) is right to O(T²); the accumulation precedes tau_s
    t0 = 4.0 + accumulation_time(0.99 * 0.01, 2.0 * math.sin(4.0) - 1.0, 0.99)
    assert abs(c["accumulation_phase"] - t0) < 0.2 and c["accumulation_phase"] < c["takeoff_phase"]


def test_r_tiny_is_the_paper_model():
    # hard case: r = 1e-12; every sticking of the paper is a chatter with no exact hop
    g = 3.9
    a = run(g, 1e-12, 40)
    b = run(g, 0.0, 40)
    assert a.status == Status.COMPLETED
    assert np.max(np.abs(a.impacts.time - b.impacts.time)) < 1e-9
    assert set(a.impacts.letters) <= {"I", "C"} and a.impacts.letters.replace("C", "S") == b.impacts.letters


def test_r_to_zero_first_order():
    # the r > 0 run converges to the r = 0 model with order 1 (w⁺ = r|w⁻| shifts each flight by O(r))
    g, n = 4.3, 12
    ref = run(g, 0.0, n)
    errs = []
    rs = [1e-3, 1e-4, 1e-5, 1e-6]
    for r in rs:
        res = run(g, r, 4 * n)
        letters = res.impacts.letters
        keep = np.array([k != "c" for k in letters])  # exact hops inside chatters have no r = 0 counterpart
        kinds = "".join(k for k in letters if k != "c")[:n]
        assert kinds.replace("C", "S") == ref.impacts.letters
        errs.append(np.max(np.abs(res.impacts.time[keep][:n] - ref.impacts.time)))
    slopes = np.diff(np.log(errs)) / np.diff(np.log(rs))
    assert np.all(np.abs(slopes - 1.0) < 0.05), slopes


def test_r0_run_matches_paper_map():
    # r = 0 through the restitution code = the paper's map iterated (independent implementation)
    g = 4.3
    res = run(g, 0.0, 20)
    ph = res.impacts.phase[0]
    for i in range(1, 20):
        s = impact_map(ph, g)
        assert s.phase == pytest.approx(res.impacts.phase[i], abs=1e-11)
        ph = s.phase


def test_grazing_with_restitution():
    # hard case: a flight that touches the plate tangentially inside the window
    # (w⁻ = 0 there, so w⁺ = 0 and the ball goes on along the same parabola)
    g, r = 3.0, 0.5
    phi_l = 1.2  # Γ sin φ - 1 > 0: tangency from above is possible only in the window
    assert g * math.sin(phi_l) > 1
    t0 = phi_l - 0.5
    fl = Flight(g, phi_l)  # the tangent flight through (φ_l, h=0, w=0), evaluated backwards
    h0, w0 = fl.gap(t0 - phi_l), fl.gap_rate(t0 - phi_l)
    assert h0 > 0
    res = run(g, r, 5, start=Start(phase=t0, height=h0, velocity=w0))
    assert res.status == Status.COMPLETED
    # the next real impact (after the graze, if it was detected) is that of the flight from φ_l with w0 = 0
    t_ref, _ = ref_step(g, 0.0, phi_l, -1.0)  # r = 0: departure from contact at φ_l
    times = res.impacts.time
    j = 1 if abs(times[0] - phi_l) < 1e-6 else 0
    assert abs(times[j] - float(t_ref)) < 1e-7  # a double root: sqrt(eps) resolution of the graze


# --- orbits and closed forms ----------------------------------------------------------------------


@pytest.mark.parametrize("r,n,gamma", [(0.5, 1, 1.3), (0.5, 2, 2.5), (0.8, 1, 1.06), (0.2, 3, 6.5)])
def test_period_n_orbit_closed_form(r, n, gamma):
    cf = CF.period_n_orbit(gamma, r, n)
    assert cf["exists"] and cf["genuine"]
    orb = solve_orbit(gamma, cf["phase"] + 0.01, n, 1, relative_velocity=cf["w_minus"] * 1.01,
                      effects=Effects(restitution=r))
    assert orb.converged and orb.period == n and type(orb).__name__ == "PeriodicOrbit"
    assert orb.phases[0] == pytest.approx(cf["phase"], abs=1e-12)
    assert orb.relative_velocities[0] == pytest.approx(cf["w_minus"], abs=1e-12)
    assert np.trace(orb.jacobian) == pytest.approx(cf["trace"], abs=1e-11)
    assert np.linalg.det(orb.jacobian) == pytest.approx(r * r, abs=1e-12)


@pytest.mark.parametrize("r,n", [(0.5, 1), (0.5, 2), (0.8, 1), (0.3, 1), (0.1, 2)])
def test_flight_is_genuine_at_the_flip(r, n):
    # the ball stays above the plate during the whole flight of 2πn (dense check of the gap)
    g = CF.flip_gamma(r, n)
    cf = CF.period_n_orbit(g, r, n)
    s = np.linspace(1e-6, TWO_PI * n - 1e-6, 200001)
    phi = cf["phase"]
    h = n * math.pi * s - s * s / 2 + g * np.sin(phi) - g * np.sin(phi + s)
    assert np.min(h) > 0 and cf["genuine"]


@pytest.mark.parametrize("r,n", [(0.5, 1), (0.3, 1), (0.8, 1), (0.5, 2), (0.2, 2)])
def test_flip_located_matches_closed_form(r, n):
    casc = cascade(n, effects=Effects(restitution=r), max_period=2)
    flips = flips_of(casc)
    assert flips and period(flips[0].before) == n and period(flips[0].after) == 2 * n
    assert abs(flips[0].gamma - CF.flip_gamma(r, n)) <= 1e-10
    assert flips[0].uncertainty <= 1e-9


def test_r0_flip_is_papers():
    # r -> 0: Γ_pd -> sqrt((nπ)² + 4), the paper's period doubling (Eq. of docs/orbits.md)
    from dynsys.orbits.bifurcation import period_doubling_gamma

    for n in (1, 2, 3):
        assert CF.flip_gamma(0.0, n) == pytest.approx(period_doubling_gamma(n), abs=1e-12)


@pytest.mark.parametrize("r,n", [(0.5, 1), (0.4, 1), (0.5, 2)])
def test_saddle_node_is_located_on_the_branch(r, n):
    # the fold is located by continuation (brentq on det(M - I) along the arclength), never
    # pasted: it equals the closed form nπ(1-r)/(1+r) to 1e-10, the branch turns there (the
    # node/focus and the saddle), and the orbit at the fold is the closed form's (φ = 0)
    gsn = CF.saddle_node_gamma(r, n)
    casc = cascade(n, effects=Effects(restitution=r), max_period=2)
    (sn,) = [p for p in casc.points if p.kind == "saddle-node"]
    assert abs(sn.gamma - gsn) <= 1e-10 and sn.uncertainty <= 1e-10 and sn.located
    assert abs(math.remainder(sn.phase, TWO_PI)) < 1e-5
    down = casc.branches[sn.branch]
    (fold,) = down.of_kind("fold")
    assert fold.test_values[0] * fold.test_values[1] < 0  # det(M - I) changes sign there


def test_birth_is_the_fold_nearest_the_seed():
    # the branch continued down from the seed passes its fold onto the saddle, which goes on to
    # other events (r = 0.05: a grazing at Γ ≈ 2.8875, above the fold; r = 0.1: a second turn and
    # flips of the saddle): the family is born at the fold where the seed's own branch turns
    # (reporting the saddle's far end instead put a grazing, or an unlocated flip, in its place)
    for r in (0.05, 0.1):
        casc = cascade(effects=Effects(restitution=r), max_period=2)
        first = casc.points[0]
        assert first.kind == "saddle-node" and first.located, (r, casc.points)
        assert abs(first.gamma - CF.saddle_node_gamma(r)) <= 1e-10
        assert all(p.located for p in casc.points)


def test_cascade_to_period_64_and_feigenbaum():
    casc = cascade(effects=Effects(restitution=0.5))
    assert casc.status == "completed"
    flips = flips_of(casc)
    assert [period(p.after) for p in flips] == [2, 4, 8, 16, 32, 64]
    assert all(p.uncertainty <= 1e-9 for p in flips)
    assert all(b.gamma > a.gamma for a, b in zip(flips, flips[1:]))
    # δ estimates converge to Feigenbaum's δ; the last one (from periods 8-64) to ~1e-2
    assert abs(casc.deltas[-1] - FEIGENBAUM_DELTA) < 0.02
    assert abs(casc.deltas[-1] - FEIGENBAUM_DELTA) < abs(casc.deltas[0] - FEIGENBAUM_DELTA)
    # each δ is made of its own three consecutive located flips (a shifted index fails)
    g = [p.gamma for p in flips]
    assert len(casc.delta) == len(g) - 2
    for k, d in enumerate(casc.delta):
        assert d["flips"] == (g[k], g[k + 1], g[k + 2])
        assert d["delta"] == (g[k + 1] - g[k]) / (g[k + 2] - g[k + 1])
        assert d["periods"] == tuple(period(p.before) for p in flips[k:k + 3])


def test_flip_multiplier_is_minus_one():
    casc = cascade(effects=Effects(restitution=0.5), max_period=8)
    p = flips_of(casc)[-1]
    m = period(p.before)
    orb = solve_orbit(p.gamma, p.phase, m, m, relative_velocity=p.relative_velocity, effects=Effects(restitution=0.5))
    assert orb.converged
    assert np.min(np.abs(orb.multipliers + 1.0)) < 1e-8


# --- Lyapunov exponents ---------------------------------------------------------------------------


def test_lyapunov_sum_on_chaotic_attractor():
    # on the chaotic band past the cascade (no chattering there): λ1 > 0 and
    # λ1 + λ2 equals the telescoped sum 2 ln r + ln|w0/wN|/N exactly (QR vs det formula)
    r = 0.5
    L = lyapunov_exponents(1.71, effects=Effects(restitution=r), n_steps=3000, start=Start(phase=0.04, height=0.0, velocity=-4.478))
    assert L.kind_counts["C"] == 0 and L.resets == 0
    assert L.exponents[0] > 0.05
    assert sum(L.exponents) == pytest.approx(L.sum_law, abs=1e-12)
    # on an attractor w stays bounded away from 0, so the sum -> 2 ln r per impact
    assert abs(sum(L.exponents) - 2 * math.log(r)) < 10.0 / L.n_steps


# --- command line ---------------------------------------------------------------------------------


def _cli(*args):
    out = subprocess.run([sys.executable, "-m", "dynsys.cli", *args], capture_output=True, text=True, timeout=600)
    return out.returncode, out.stdout, out.stderr


def test_cli_orbit_restitution():
    rc, out, err = _cli("orbit", "--gamma", "1.4", "--restitution", "0.5", "--json")
    assert rc == 0, err
    d = json.loads(out)
    for k in ("period", "impacts_per_period", "pattern", "phases", "relative_velocities", "multipliers"):
        assert k in d
    assert d["period"] == 1 and d["pattern"] == "C" and len(d["multipliers"]) == 2
    assert d["engine"] == "kernel" and d["effects"]["restitution"] == 0.5
    rc0, out0, _ = _cli("orbit", "--gamma", "4.0", "--json")
    assert set(json.loads(out0)) == set(d)  # one schema with or without restitution
    rc, out, err = _cli("orbit", "--gamma", "2.0", "--restitution", "0.5", "--json")
    d = json.loads(out)
    assert "C" in d["pattern"] and "chatter" in d["message"]


def test_cli_cascade_restitution():
    rc, out, err = _cli("cascade", "--restitution", "0.5", "--json")
    assert rc == 0, err
    d = json.loads(out)
    pd = [p for p in d["points"] if p["kind"] == "period-doubling"]
    assert [period(p["after"]) for p in pd] == [2, 4, 8, 16, 32, 64]
    assert all(p["uncertainty"] <= 1e-9 for p in pd)
    assert len(d["delta"]) == 4 and len(d["branches"]) == 7


def test_small_r_cascade_ends_in_a_grazing():
    # r -> 0: the flip tends to the paper's sqrt(π²+4); the doubled orbit no longer doubles
    # again: a flight of it grazes the plate and past it the orbit chatters (the r > 0 form
    # of the paper's onset of sticking).  The period-1 orbit is born, going up in Γ, where
    # its flight stops touching the plate (a grazing, below the fold it would have in r).
    from dynsys.orbits.bifurcation import period_doubling_gamma

    casc = cascade(effects=Effects(restitution=0.001))
    kinds = [p.kind for p in casc.points]
    assert kinds == ["grazing", "period-doubling", "grazing"]
    flip = casc.points[1]
    assert abs(flip.gamma - CF.flip_gamma(0.001)) < 1e-10
    assert abs(flip.gamma - period_doubling_gamma(1)) < 1e-2  # O(r) from the paper's flip
    end = casc.points[2]
    assert end.before == "2T:II" and "chatter" in end.detail and end.uncertainty < 1e-9
    # at the lower grazing the closed-form orbit becomes a genuine flight (the oracle: 1e-9 both ways)
    g = casc.points[0].gamma
    assert CF.period_n_orbit(g + 1e-9, 0.001)["genuine"] and not CF.period_n_orbit(g - 1e-9, 0.001)["genuine"]
    assert casc.status == Status.PARTIAL and "without a flip" in casc.message


# --- scene ----------------------------------------------------------------------------------------


def test_restitution_scene_small(tmp_path):
    from dynsys.explore.scenes import build_plan, parse_scene

    text = """
title = "restitution smoke"
[effects]
restitution = 0.5
[gamma]
min = 1.5
max = 1.72
resolution = 12
[outputs.restitution_gamma]
transient = 50
keep = 20
[outputs.restitution_r]
gamma = 1.6
resolution = 6
transient = 20
keep = 10
[outputs.restitution_collapse]
restitutions = [0.5, 0.1]
"""
    scene = parse_scene(text)
    assert scene.effects.restitution == 0.5 and scene.effects.drag is None
    rep = build_plan(scene).run(str(tmp_path), progress=False)
    names = sorted(p.split("/")[-1] for p, _ in rep.files)
    assert names == ["restitution_collapse.json", "restitution_collapse.png", "restitution_gamma.png",
                     "restitution_gamma_cascade.json", "restitution_r.png"]
    tab = json.loads((tmp_path / "restitution_gamma_cascade.json").read_text())
    assert [period(p["after"]) for p in tab["0.5"]["points"] if p["kind"] == "period-doubling"] == [2, 4, 8, 16, 32, 64]
    # the cascade nodes are shared: r = 0.5 once for the Γ diagram, the collapse table separately
    assert rep.counts["restitution_cascades"] == 2


def test_restitution_scene_validation():
    from dynsys.explore.scenes import parse_scene

    base = '[gamma]\nmin = 1.5\nmax = 1.7\n[outputs.restitution_gamma]\n'
    with pytest.raises(ParameterError, match="restitution > 0"):
        parse_scene(base)
    with pytest.raises(ParameterError, match="effects.restitution"):
        parse_scene("[effects]\nrestitution = 1.2\n" + base)
    with pytest.raises(ParameterError, match="effects.drag"):
        parse_scene('[effects]\nrestitution = 0.5\ndrag = {law = "cubic", coefficient = 1.0}\n' + base)
    # a well-formed drag is parsed, and refused by an output that would ignore it (never run without it)
    with pytest.raises(ParameterError, match="cannot honour \\[effects\\] drag"):
        parse_scene('[effects]\nrestitution = 0.5\ndrag = {law = "linear", coefficient = 0.1}\n' + base)


def test_embedded_restitution_scene_parses():
    from importlib import resources

    from dynsys.explore.scenes import build_plan, parse_scene

    text = resources.files("dynsys").joinpath("data", "restitution.toml").read_text(encoding="utf-8")
    scene = parse_scene(text, source="restitution.toml")
    kinds = {n[1] for n in build_plan(scene).graph if n[0] == "out"}
    assert kinds == {"restitution_gamma", "restitution_r", "restitution_collapse"}


def test_cascade_limit_r_to_zero():
    # as r -> 0 the r > 0 period-1 family tends to the paper's band 1 (docs/restitution.md):
    # birth -> loss of sticking, flip -> sqrt(π²+4) (order r), end (a chatter begins) ->
    # onset of sticking (order r^(1/2), measured: the error drops 10x per 100x in r)
    from dynsys.orbits.bifurcation import loss_of_sticking_gamma, onset_of_sticking_gamma, period_doubling_gamma

    ends, births = [], []
    rs = [1e-4, 1e-6, 1e-8]
    for r in rs:
        casc = cascade(effects=Effects(restitution=r))
        birth, flip, end = casc.points
        assert (birth.kind, flip.kind, end.kind) == ("grazing", "period-doubling", "grazing")
        assert abs(flip.gamma - CF.flip_gamma(r)) < 1e-10
        # Γ_pd(r) = Γ_pd(0) (1 - 2r + O(r²)) from the closed form
        assert abs(flip.gamma - period_doubling_gamma(1)) < 2.01 * period_doubling_gamma(1) * r
        ends.append(end.gamma - onset_of_sticking_gamma(1))
        births.append(loss_of_sticking_gamma(1) - birth.gamma)
    assert all(e > 0 for e in ends) and all(b > 0 for b in births)
    slopes = np.diff(np.log(ends)) / np.diff(np.log(rs))
    assert np.all(np.abs(slopes - 0.5) < 0.05), slopes
    assert births[-1] < 1e-3


def test_cli_bad_restitution():
    for cmd in (["orbit", "--gamma", "2"], ["cascade"]):
        rc, out, err = _cli(*cmd, "--restitution", "1.2")
        assert rc != 0 and "--restitution" in err and "1.2" in err


def test_second_flip_against_mpmath():
    # the located flip 2 -> 4 (r = 0.5) checked with the independent 50-digit map: the period-2
    # orbit there has a multiplier -1 (Γ is located to 1e-13, |dλ/dΓ| ~ 10: |λ + 1| ~ 1e-12)
    from tests._restitution_reference import ref_orbit_multipliers

    casc = cascade(effects=Effects(restitution=0.5), max_period=4)
    p = flips_of(casc)[1]
    assert (p.before, p.after) == ("2T:II", "4T:IIII")
    _, _, ev = ref_orbit_multipliers(p.gamma, 0.5, p.phase, p.relative_velocity, 2)
    assert min(abs(complex(z) + 1.0) for z in ev) < 1e-9


def test_run_matches_mpmath_through_a_chatter():
    # Γ = 2, r = 0.5 from rest: the impacts up to the first chatter follow the 50-digit map;
    # after the chatter the ball takes off at tau_s and the next landing is the reference
    # flight from tau_s with w0 = 0 (r = 0 in ref_step)
    g, r = 2.0, 0.5
    res = run(g, r, 60)
    rec = res.impacts
    c = res.chatters[0]
    i0 = c["index"]
    t, w = mp.mpf(rec.time[0]), mp.mpf(rec.v_rel[0])
    for i in range(1, i0 + c["hops"] + 1):  # ordinary impacts, then the chatter's exact hops
        t, w = ref_step(g, r, t, w)
        assert abs(float(t) - rec.time[i]) < 1e-10
        # relative: the hops' velocities shrink geometrically (double landing solves: ~1e-16 per step)
        assert abs(float(w) - rec.v_rel[i]) < 1e-9 * abs(float(w)) + 1e-13
    j = i0 + c["hops"] + 1  # first impact after the chatter's exact hops
    assert rec.letters[i0] == "C" and rec.letters[j - 1] == "c" and rec.letters[j] != "c"
    assert rec.stuck[j - 1] and rec.takeoff_time[j - 1] == pytest.approx(c["takeoff_phase"], abs=1e-12)
    t_land, _ = ref_step(g, 0.0, c["takeoff_phase"], -1.0)
    assert abs(float(t_land) - rec.time[j]) < 1e-10
