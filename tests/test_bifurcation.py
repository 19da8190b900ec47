"""Bifurcation points, cascade tables, family graph and the ``dynsys cascade`` CLI.

Every located point of bands 1 and 2 is compared with an independent oracle:
an elementary closed form (Γ_cn, the flip sqrt(n²π²+4), the grazing equation,
the period-2n branch of :func:`doubled_branch`) or the landing equations of its
itinerary solved with mpmath at 40 digits.  The located points come from
brentq on event functions built on :func:`dynsys.step.flight.find_landing` and
never use these oracles.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import mpmath as mp
import pytest

from dynsys.orbits import bifurcation as bf
from dynsys.orbits.returnmap import solve_orbit

# Acceptance tolerance of issue 3.  The located points are brentq roots to 1e-14
# of functions computed to ~1e-15 with O(1) slopes, so 1e-9 leaves 5 orders of margin.
TOL = 1e-9


@pytest.fixture(scope="module")
def band1():
    return bf.cascade(1)


@pytest.fixture(scope="module")
def band2_cli():
    """`dynsys cascade --band 2 --json` run once: its output and wall time."""
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "dynsys.cli", "cascade", "--band", "2", "--json"],
                         capture_output=True, text=True, timeout=300)
    return out, time.perf_counter() - t0


def _points(band1, band2_cli):
    pts = [p.to_dict() for p in band1.points]
    pts += json.loads(band2_cli[0].stdout)["points"]
    return pts


def _tangency_time(gamma, j, appears):
    """Flight time of landing j next to a grazing, on the side where that landing exists."""
    g = gamma + 1e-7 if appears else gamma - 1e-7
    return bf.itinerary(g, j + 1).landings[j].flight_time


def _fold_oracle(gamma_guess, period, phase_guess):
    """Saddle-node of a 2-impact orbit without sticking, from its equations in mpmath.

    Unknowns Γ, φ1, s1 (s2 = 2π·period - s1): both landing equations and
    λ1 λ2 = 1 with λ_i = s_i (1 - Γ sin φ_i)/(-w_i) (docs/model.md).
    """
    mp.mp.dps = 40
    orb = solve_orbit(gamma_guess + 1e-4, phase_guess, period, 2)
    p1 = float(orb.phases[0])
    s1 = float(orb.impacts.flight_duration[1])
    P = 2 * mp.pi * period

    def land(G, p, s):
        return G * mp.sin(p) * (1 - mp.cos(s)) + G * mp.cos(p) * (s - mp.sin(s)) - s * s / 2

    def lam(G, p, s):
        w = G * mp.cos(p) - s - G * mp.cos(p + s)
        return s * (1 - G * mp.sin(p)) / (-w)

    def eqs(G, p, s):
        return [land(G, p, s), land(G, p + s, P - s), lam(G, p, s) * lam(G, p + s, P - s) - 1]

    sol = mp.findroot(eqs, [mp.mpf(gamma_guess), mp.mpf(p1), mp.mpf(s1)], tol=mp.mpf(10) ** -35)
    return float(sol[0])


def _oracle(p):
    """Independent value of a located point, or None if only a property check applies."""
    g, kind, before, after = p["gamma"], p["kind"], p["before"], p["after"]
    per = int(before.split("T:")[0]) if "T:" in before else None
    if kind == "lift-off":
        return 1.0
    if kind == "loss-of-sticking" and before.endswith(":S"):
        return bf.loss_of_sticking_gamma(per)
    if kind == "period-doubling" and before.endswith(":I"):
        return bf.period_doubling_gamma(per)
    if kind == "onset-of-sticking" and before.endswith(":II") and per % 2 == 0:
        return bf.onset_of_sticking_gamma(per // 2)
    if kind == "onset-of-sticking" and before.endswith(":II"):
        return bf.closed_form_event("edge-s", "II", g, cycles=per)
    if kind == "grazing" and p["edge"] == "tau_e":
        return bf.grazing_gamma(int(after.split("T:")[0]) - 1)
    if kind == "grazing" and p["edge"] == "tangency":
        j = p["landing"]
        pat = "I" * (j + 1)
        t = _tangency_time(g, j, "disappears" not in p["detail"])
        return bf.closed_form_event("tangency", pat, g, guess_tangency=t)
    if kind == "loss-of-sticking" and p["edge"] == "tau_s":
        j = p["landing"]
        return bf.closed_form_event("edge-s", "I" * j + "S", g, cycles=per)
    if kind == "saddle-node" and after.endswith(":II"):
        pr = bf.probe(g + 1e-4)
        return _fold_oracle(g, int(after.split("T:")[0]), pr.phase)
    return None


def test_band1_sequence(band1):
    """Band 1 in order: lift-off, loss of sticking, ONE flip, onset of sticking, grazing."""
    assert band1.status == "completed", band1.message
    assert [p.kind for p in band1.points] == ["lift-off", "loss-of-sticking", "period-doubling",
                                              "onset-of-sticking", "grazing"]
    assert [(p.before, p.after) for p in band1.points][1:] == [
        ("1T:S", "1T:I"), ("1T:I", "2T:II"), ("2T:II", "2T:IS"), ("2T:IS", "2T:S")]


def test_every_located_point_matches_its_oracle(band1, band2_cli):
    """Acceptance: every located point in bands 1 and 2 vs its closed form to <= 1e-9."""
    pts = [p for p in _points(band1, band2_cli) if p["located"]]
    unchecked = []
    for p in pts:
        ref = _oracle(p)
        if ref is None:
            unchecked.append(p)
            continue
        assert abs(p["gamma"] - ref) <= TOL, (p, ref)
    # the only located points without an oracle are flips of orbits that are not
    # flight-locked (no closed form); check the defining property instead:
    # the orbit's multiplier is -1 there (to 1e-9: λ has slope O(10) in Γ)
    for p in unchecked:
        assert p["kind"] == "period-doubling", p
        per = int(p["before"].split("T:")[0])
        m = len(p["before"].split("T:")[1])
        pr = bf.probe(p["gamma"] - 2e-4)
        orb = solve_orbit(p["gamma"], pr.phase, per, m)
        assert orb.converged and abs(orb.multiplier + 1.0) < 1e-9, (p, orb.multiplier)
    assert len(pts) - len(unchecked) >= 14


def test_no_second_flip_no_feigenbaum_ratio():
    """The doubled branch sticks (λ = 0) before its multiplier could reach -1.

    So the period-doubling 'cascade' stops after one flip in each band and no
    Feigenbaum ratio exists: the virtual second flip of the continued branch
    lies beyond the onset of sticking, where the branch is outside the window.
    """
    for n in (1, 2, 3):
        g_flip, g_on = bf.period_doubling_gamma(n), bf.onset_of_sticking_gamma(n)
        g_virt = bf.virtual_second_flip_gamma(n)
        assert g_flip < g_on < g_virt
        # along the physical part of the branch, λ decreases from 1 to 0, never to -1
        for d in (1e-3, 0.05, 0.2):
            b = bf.doubled_branch(d, n)
            if b["gamma"] < g_on:
                assert 0.0 < b["multiplier"] < 1.0


def test_onset_branch_vs_mpmath_itinerary():
    """The two onset oracles (δ-branch closed form; mpmath landing equations) agree to 1e-12."""
    for n in (1, 2):
        g = bf.onset_of_sticking_gamma(n)
        assert abs(bf.closed_form_event("edge-s", "II", g, cycles=2 * n) - g) < 1e-12


def test_paper_says_period_doubling_at_gamma_cn_but_it_is_sticking_loss(band1):
    """At Γ_c1 the motion stays period 1 (sticking is lost); it doubles at sqrt(π²+4)."""
    p = {q.kind: q for q in band1.points}
    assert p["loss-of-sticking"].after == "1T:I"
    assert p["period-doubling"].gamma - p["loss-of-sticking"].gamma > 0.4


def test_cli_contract_and_time(band2_cli):
    """`dynsys cascade --band 2 --json`: exit 0, the contract keys, < 60 s (acceptance)."""
    out, wall = band2_cli
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert doc["band"] == 2
    assert isinstance(doc["points"], list) and doc["points"]
    allowed = set(bf.KINDS)
    for p in doc["points"]:
        assert {"gamma", "kind", "before", "after"} <= set(p)
        assert isinstance(p["gamma"], float) and p["kind"] in allowed
        assert isinstance(p["before"], str) and isinstance(p["after"], str)
    gam = [p["gamma"] for p in doc["points"]]
    assert gam == sorted(gam)
    kinds = {p["kind"] for p in doc["points"]}
    assert {"loss-of-sticking", "period-doubling", "onset-of-sticking", "grazing"} <= kinds
    # the machine is shared by several jobs; wall time includes interpreter start-up
    assert wall < 60.0


def test_cli_rejects_bad_band():
    out = subprocess.run([sys.executable, "-m", "dynsys.cli", "cascade", "--band", "0"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "--band" in out.stderr and "Traceback" not in out.stderr


def test_family_graph_roundtrip(band1, tmp_path):
    import networkx as nx

    G = bf.family_graph([band1])
    sigs = [G.nodes[n]["signature"] for n in nx.topological_sort(G)]
    assert sigs == ["rest", "1T:S", "1T:I", "2T:II", "2T:IS"]
    kinds = [d["kind"] for _, _, d in G.edges(data=True)]
    assert sorted(kinds) == sorted(["lift-off", "loss-of-sticking", "period-doubling", "onset-of-sticking"])
    doc = json.loads(bf.graph_to_json(G))
    assert len(doc["nodes"]) == G.number_of_nodes() and len(doc["edges"]) == G.number_of_edges()
    path = tmp_path / "g.graphml"
    bf.write_graphml(G, path)
    H = nx.read_graphml(path)
    assert H.number_of_edges() == G.number_of_edges()


def test_point_record_validates():
    with pytest.raises(ValueError, match="kind"):
        bf.BifurcationPoint(gamma=2.0, kind="flip", before="a", after="b")
    with pytest.raises(ValueError, match="band"):
        bf.cascade(4)


@pytest.mark.parametrize("band", [1, 2])
def test_cascade_refuses_effects_that_are_not_effects(band):
    """cascade(2, effects='x') raised AttributeError ('str' object has no attribute 'restitution'),
    a traceback (fuzz seed 21 api #438): it is one line naming the argument, as find_orbit's is."""
    import dynsys

    for bad in ("x", 0.5, {"restitution": 0.5}):
        with pytest.raises(dynsys.ParameterError) as e:
            dynsys.cascade(band, effects=bad, max_seconds=5)
        assert e.value.argument == "effects" and "dynsys.Effects" in e.value.reason
        with pytest.raises(dynsys.ParameterError) as e:
            dynsys.find_orbit(2.0, effects=bad)
        assert e.value.argument == "effects"
