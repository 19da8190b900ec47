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
    from dynsys.explore.report import report_data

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
