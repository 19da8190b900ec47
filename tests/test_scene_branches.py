"""Scene outputs [outputs.branches] and [outputs.chart] (issue 17 item 5), and the scene's [effects]
threaded through the paper's outputs (issue 16 item 3).

Oracles are closed forms of the r > 0 period-1 orbit (fold K = π(1−r)/(1+r), flip √(K² + S²) with
S = 2(1+r²)/(1+r)², docs/restitution.md) and independent calls of the layers below (find_orbit,
energy_report, simulate), never the scene code itself.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from dynsys import ParameterError
from dynsys.explore import scenes as sc


def _fold(r):
    return math.pi * (1 - r) / (1 + r)


def _flip(r):
    K, S = _fold(r), 2 * (1 + r * r) / (1 + r) ** 2
    return math.hypot(K, S)


BRANCHES = """title = "branches at r = 0.5"
[effects]
restitution = 0.5
[gamma]
value = 1.2
min = 1.01
max = 2.0
[outputs.branches]
starts = 8
"""

CHART = """title = "chart"
[gamma]
value = 1.5
[outputs.chart]
restitution = [0.3, 0.6]
max_period = 2
boundary_points = 3
"""


def test_closed_forms_are_the_documented_numbers():
    # the oracles themselves, against the numbers quoted in issue 17 (typed in, not computed by dynsys)
    assert _fold(0.5) == pytest.approx(1.0471975511965979, abs=1e-15)
    assert _flip(0.5) == pytest.approx(1.526823700519061, abs=1e-14)


@pytest.fixture(scope="module")
def branches_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("branches")
    rep = sc.build_plan(sc.parse_scene(BRANCHES)).run(str(out), workers=1, progress=False)
    return out, rep


def test_branches_scene_locates_fold_and_flip(branches_run):
    out, rep = branches_run
    assert rep.status == sc.Status.COMPLETED and not rep.failures
    doc = json.loads((out / "branches.json").read_text())
    assert doc["effects"]["restitution"] == 0.5 and doc["engine"] == "kernel"
    assert doc["census"]["starts"] == 64 and doc["census"]["attractors"]
    (b,) = [b for b in doc["branches"] if b["signature"] == "1T:I"]
    folds = [sp["parameter"] for sp in b["special_points"] if sp["kind"] == "fold"]
    flips = [sp["parameter"] for sp in b["special_points"] if sp["kind"] == "flip"]
    assert len(folds) == 1 and abs(folds[0] - _fold(0.5)) <= 1e-10
    assert len(flips) == 1 and abs(flips[0] - _flip(0.5)) <= 1e-9
    assert (out / "branches.png").stat().st_size > 1000
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "Branches: continuation in Γ" in html and "special points and branch ends" in html
    assert f"{folds[0]:.13f}" in html and f"{flips[0]:.13f}" in html
    assert "end: range" in html  # the branch ends are listed, with why they ended


def test_branches_report_says_engine_and_effects(branches_run):
    from dynsys.explore.scenes.sections import report_data

    out, rep = branches_run
    plan = sc.build_plan(sc.parse_scene(BRANCHES))
    comps = {c["node"]: c for c in report_data(plan, rep)["computations"]}
    (row,) = [c for n, c in comps.items() if n.startswith("branches(")]
    assert "kernel" in row["engine"] and "r = 0.5" in row["engine"]


def test_chart_scene_flip_locus_is_the_closed_form(tmp_path):
    rep = sc.build_plan(sc.parse_scene(CHART)).run(str(tmp_path), workers=1, progress=False)
    assert rep.status == sc.Status.COMPLETED and not rep.failures
    doc = json.loads((tmp_path / "chart.json").read_text())
    assert doc["restitution_range"] == [0.3, 0.6]
    (flip1,) = [L for L in doc["loci"] if L["kind"] == "flip" and L["period"] == 1]
    rs, gs = flip1["points"]["restitution"], flip1["points"]["gamma"]
    assert len(rs) >= 5 and min(rs) == pytest.approx(0.3) and max(rs) == pytest.approx(0.6)
    worst = max(abs(g - _flip(r)) for r, g in zip(rs, gs))
    assert worst <= 1e-9, worst
    assert (tmp_path / "chart.png").exists()
    html = (tmp_path / "report.html").read_text(encoding="utf-8")
    assert "The (Γ, r) chart" in html and "loci in (Γ, r)" in html and "restitution is not used" in html


@pytest.mark.parametrize("table, key, value, fragment", [
    ("branches", "starts", "1", ">= 2"),
    ("branches", "y", '"speed"', "one of"),
    ("branches", "range", "[2.0, 1.5]", "lo < hi"),
    ("branches", "gamma", "0.5", "> 1"),
    ("branches", "range", "[1.3, 2.0]", "must contain"),
    ("chart", "restitution", "[0.3, 1.2]", "(0, 1)"),
    ("chart", "max_period", "3", "power of 2"),
    ("chart", "boundary_points", "0", ">= 1"),
    ("chart", "seed_restitution", "0.9", "must lie in"),
])
def test_bad_values_refused_in_one_line(table, key, value, fragment):
    base = re.sub(rf"^{key} = .*\n", "", BRANCHES if table == "branches" else CHART, flags=re.M)
    text = base.replace(f"[outputs.{table}]\n", f"[outputs.{table}]\n{key} = {value}\n")
    with pytest.raises(ParameterError) as ei:
        sc.parse_scene(text)
    msg = str(ei.value)
    assert f"outputs.{table}.{key}" in msg and fragment in msg and "\n" not in msg


@pytest.mark.parametrize("table", ["branches", "chart"])
def test_drag_refused_for_branches_and_chart(table):
    text = (BRANCHES if table == "branches" else CHART) + '[effects.drag]\nlaw = "linear"\ncoefficient = 0.5\n'
    text = text.replace("[effects]\nrestitution = 0.5\n", "")
    with pytest.raises(ParameterError) as ei:
        sc.parse_scene(text)
    msg = str(ei.value)
    assert f"outputs.{table}" in msg and "drag" in msg and "\n" not in msg


def test_branches_only_scene_runs_no_sweep_and_no_orbit_scan():
    plan = sc.build_plan(sc.parse_scene(BRANCHES))
    kinds = {n[0] for n in plan.computations()}
    assert kinds == {"branches"}
    cost = plan._cost(plan.computations()[0])
    assert cost["argument"] == "outputs.branches.starts" and cost["impacts"] > 64 * 500


def test_signature_not_found_fails_the_output_not_the_run(tmp_path):
    text = BRANCHES.replace("starts = 8", 'starts = 8\nsignature = "7T:IIIIIII"')
    rep = sc.build_plan(sc.parse_scene(text)).run(str(tmp_path), workers=1, progress=False, report=False)
    assert rep.status == sc.Status.FAILED
    assert any("outputs.branches.signature" in f and "1T:I" in f for f in rep.failures)


# ---------------------------------------------------------------------------
# [effects] through the paper's outputs (issue 16 item 3)
# ---------------------------------------------------------------------------

EFFECTS = """title = "paper outputs at r = 0.5"
[effects]
restitution = 0.5
[gamma]
value = 1.4
min = 1.4
max = 2.5
resolution = 2
[run]
impacts = 60
transient = 100
[outputs.bifurcation]
[outputs.classification]
[outputs.energy]
[outputs.impacts]
impacts = 30
[outputs.cascade]
bands = [1]
[outputs.return_map]
impacts = 60
transient = 100
"""


def _chatter_ratios(v_rel, chattering):
    """|w⁻| of consecutive chattering landings, divided: each hop lands with r times the previous
    relative speed as the hops shrink (the plate barely moves during one)."""
    v = np.abs(np.asarray(v_rel))
    return [v[i + 1] / v[i] for i in range(len(v) - 1)
            if chattering[i] and chattering[i + 1] and 0 < v[i + 1] < v[i] < 1e-2]


@pytest.fixture(scope="module")
def effects_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("effects")
    plan = sc.build_plan(sc.parse_scene(EFFECTS))
    rep = plan.run(str(out), workers=1, progress=False)
    return out, plan, rep


def _result(rep, kind):
    (r,) = [v for n, v in rep.results.items() if n[0] == kind]
    return r


def test_effects_nodes_are_keyed_by_the_effects():
    a = sc.build_plan(sc.parse_scene(EFFECTS))
    b = sc.build_plan(sc.parse_scene(EFFECTS.replace("restitution = 0.5", "restitution = 0.3")))
    assert not set(a.computations()) & set(b.computations())
    sweep_a = [n for n in a.computations() if n[0] == "sweep"][0]
    sweep_b = [n for n in b.computations() if n[0] == "sweep"][0]
    ctx = type("C", (), {"out_dir": "o"})()
    assert sc._store_path(ctx, sweep_a) != sc._store_path(ctx, sweep_b)
    # the paper's model keeps its node names (and chunk-store folders) of before
    paper = sc.build_plan(sc.parse_scene(sc.default_scene_text()))
    (sw,) = [n for n in paper.computations() if n[0] == "sweep"]
    assert len(sw) == 5 and sw[-1] == "lanes"


def test_effects_sweep_chatters(effects_run):
    from dynsys.explore.sweeps import sweep

    out, plan, rep = effects_run
    assert rep.status == sc.Status.COMPLETED and not rep.failures
    sw = _result(rep, "sweep")
    assert sw.effects.restitution == 0.5
    # at r = 0.5 the motion from rest chatters: landing speeds shrink by r from hop to hop
    v = np.abs(sw.v_rel[0])
    ratios = [v[i + 1] / v[i] for i in range(v.size - 1) if 0 < v[i] < 1e-2 and v[i + 1] < v[i]]
    assert len(ratios) >= 5 and max(abs(x - 0.5) for x in ratios) < 1e-2
    # the paper's ball (r = 0) at the same Γ sticks at every impact, with one landing speed
    s0 = sweep([1.4], n_impacts=60, transient=100, workers=1, progress=False)
    assert s0.stuck.all() and np.ptp(s0.v_rel) < 1e-9
    assert not sw.stuck[0].all()
    with np.load(out / "fig1_bifurcation.npz", allow_pickle=False) as z:  # the saved sweep records its effects
        assert json.loads(str(z["meta"]))["effects"] == {"restitution": 0.5, "drag": None}


def test_effects_orbit_scan_carries_restitution(effects_run):
    from dynsys import Effects
    from dynsys.orbits.returnmap import find_orbit

    out, plan, rep = effects_run
    row = _result(rep, "orbits")[0]
    assert row["gamma"] == 1.4
    o = row["orbit"]
    assert o.effects.restitution == 0.5 and o.converged and "C" in o.pattern
    ref = find_orbit(1.4, effects=Effects(restitution=0.5))
    assert np.max(np.abs(np.asarray(o.phases) - np.asarray(ref.phases))) <= 1e-11
    paper = find_orbit(1.4)
    assert paper.signature != o.signature  # the r = 0 ball sticks (1T:S); ignoring r would give that
    doc = json.loads((out / "cases.json").read_text())
    assert doc[0]["case"] == "other" and "r = 0.5" in doc[0]["reason"]
    assert all(r["orbit"].effects.restitution == 0.5 for r in _result(rep, "orbits"))


def test_effects_energy_uses_restitution(effects_run):
    from dynsys import Effects
    from dynsys.physics.energy import energy_report

    out, plan, rep = effects_run
    row = _result(rep, "energy")["rows"][1]
    assert row["gamma"] == 2.5
    # at Γ = 1.4 the r = 0.5 ball chatters into sticking, which dissipates what sticking does at r = 0
    # (the same P); at Γ = 2.5 it bounces (6T:IIIIIC) and keeps part of its energy at each bounce
    ref = energy_report(2.5, effects=Effects(restitution=0.5))
    paper = energy_report(2.5)
    assert row["power_W"] == pytest.approx(ref.power_W, rel=1e-9)
    assert abs(row["power_W"] - paper.power_W) > 0.05 * abs(paper.power_W)


def test_effects_cascade_locates_the_r_fold_and_flip(effects_run):
    out, plan, rep = effects_run
    table = _result(rep, "cascades")[1]
    folds = [p.gamma for p in table.points if p.kind == "saddle-node"]
    flips = [p.gamma for p in table.points if p.kind == "period-doubling" and p.before == "1T:I"]
    assert len(folds) == 1 and abs(folds[0] - _fold(0.5)) <= 1e-10
    assert len(flips) == 1 and abs(flips[0] - _flip(0.5)) <= 1e-9


def test_effects_impacts_chatter_on_heyoka(effects_run):
    out, plan, rep = effects_run
    (run,) = json.loads((out / "impacts.json").read_text())["runs"]
    assert run["engine"] == "heyoka" and run["effects"]["restitution"] == 0.5
    im = run["impacts"]
    assert sum(k in ("C", "c") for k in im["kind"]) >= 5  # r = 0 has no chattering landing
    ratios = _chatter_ratios(im["v_rel"], [k == "c" for k in im["kind"]])
    assert ratios and max(abs(x - 0.5) for x in ratios) < 2e-2


def test_effects_return_map_lanes_chatter(effects_run):
    out, plan, rep = effects_run
    lanes = _result(rep, "return_map")
    v = np.abs(np.asarray(lanes.v_rel)[0])
    ratios = [v[i + 1] / v[i] for i in range(v.size - 1) if 0 < v[i] < 1e-2 and v[i + 1] < v[i]]
    assert len(ratios) >= 3 and max(abs(x - 0.5) for x in ratios) < 1e-2


def test_effects_named_in_the_computations_table(effects_run):
    from dynsys.explore.scenes.sections import report_data

    out, plan, rep = effects_run
    comps = report_data(plan, rep)["computations"]
    for kind in ("sweep", "orbits", "energy", "impacts", "cascades", "return_map"):
        (row,) = [c for c in comps if c["node"].startswith(kind + "(")]
        assert "effects: r = 0.5" in row["engine"], (kind, row["engine"])


DRAG = """title = "drag"
[effects]
drag = {law = "linear", coefficient = 0.5}
[gamma]
value = 3.0
[run]
impacts = 20
transient = 20
[outputs.bifurcation]
"""


def test_drag_on_the_lanes_refused_in_one_line():
    with pytest.raises(ParameterError) as ei:
        sc.parse_scene(DRAG)
    msg = str(ei.value)
    assert ei.value.argument == "run.engine" and 'engine = "heyoka"' in msg and "\n" not in msg
    with pytest.raises(ParameterError) as ei:
        sc.parse_scene(DRAG.replace("[outputs.bifurcation]", "[outputs.return_map]"))
    assert ei.value.argument == "outputs.return_map" and "drag" in str(ei.value)
    with pytest.raises(ParameterError) as ei:
        sc.parse_scene(EFFECTS + "[outputs.trajectories]\n")
    assert ei.value.argument == "outputs.trajectories" and "restitution" in str(ei.value)


def test_drag_with_the_engine_method_runs_on_heyoka(tmp_path):
    from dynsys import Drag, Effects
    from dynsys.engines.engine import simulate
    from dynsys.explore.scenes.sections import report_data

    text = DRAG.replace("transient = 20", 'transient = 20\nmethod = "engine"') + "[outputs.impacts]\nimpacts = 10\n"
    plan = sc.build_plan(sc.parse_scene(text))
    rep = plan.run(str(tmp_path), workers=1, progress=False)
    assert rep.status == sc.Status.COMPLETED and not rep.failures
    sw = _result(rep, "sweep")
    assert sw.method == "engine" and sw.effects.drag == Drag(law="linear", coefficient=0.5)
    (run,) = json.loads((tmp_path / "impacts.json").read_text())["runs"]
    assert run["engine"] == "heyoka" and run["effects"]["drag"] == {"law": "linear", "coefficient": 0.5}
    drag = simulate(3.0, engine="heyoka", n_impacts=10, effects=Effects(drag=Drag(law="linear", coefficient=0.5)))
    vac = simulate(3.0, engine="heyoka", n_impacts=10)
    ph = np.asarray(run["impacts"]["phase"])
    assert np.max(np.abs(ph - drag.impacts.phase)) <= 1e-9
    assert np.max(np.abs(ph - vac.impacts.phase)) > 1e-4  # ignoring the drag would give the vacuum impacts
    comps = report_data(plan, rep)["computations"]
    for kind in ("sweep", "impacts"):
        (row,) = [c for c in comps if c["node"].startswith(kind + "(")]
        assert "heyoka" in row["engine"] and "linear drag 0.5" in row["engine"], row["engine"]
