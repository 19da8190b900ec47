"""The 3-D layer study's stored data (``studies/layer_3d.json``) against issue 29's acceptance.

The study runs for hours on LAMMPS (``python studies/layer_3d.py run``); these tests read what it stored:
one record per run with its per-period samples, enough seeds at every study point, and the derived
numbers (``analyse``) re-derived here with plain numpy from those samples, so a stored number that the
samples do not give fails.  The verdict ``docs/layer-3d.md`` states is checked against the JSON's well.
"""

from __future__ import annotations

import json
import math
import pathlib
import re

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
STUDY = ROOT / "studies" / "layer_3d.json"


@pytest.fixture(scope="module")
def study():
    return json.loads(STUDY.read_text())


def _grid_runs(study, e):
    return [r for r in study["runs"] if r["group"] in ("fine", "coarse") and r["e"] == e and r["start"] == "hot"]


def test_one_record_per_run_with_its_verdict_and_per_period_work(study):
    ids = [r["id"] for r in study["runs"]]
    assert len(ids) == len(set(ids)) == study["analysis"]["runs"]
    for r in study["runs"]:
        assert {"gamma", "e", "seed", "stationary"} <= set(r), r["id"]
        assert isinstance(r["stationary"], bool)
        w = r["per_period"]["work_J"]
        a, b = r["window"]
        assert 0 <= a < b <= len(w) and all(math.isfinite(x) for x in w), r["id"]


@pytest.mark.parametrize("e", [0.8, 0.95])
def test_three_seeds_at_every_study_point(study, e):
    seeds: dict = {}
    for r in _grid_runs(study, e):
        seeds.setdefault(round(r["gamma"], 4), set()).add(r["seed"])
    assert seeds and all(len(s) >= 3 for s in seeds.values()), seeds
    if e == 0.8:
        fine = [g for g in seeds if 4.0 - 1e-9 <= g <= 5.2 + 1e-9]
        assert len(fine) >= 12 and max(np.diff(sorted(fine))) <= 0.1 + 1e-9, sorted(fine)


def test_the_grid_means_follow_from_the_per_period_samples(study):
    # independent of analyse(): mean work per period over each stationary run's window, times f
    f = study["settings"]["frequency_hz"]
    not_stationary = set(study["analysis"]["not_stationary"])
    for e in (0.8, 0.95):
        by_g: dict = {}
        for r in _grid_runs(study, e):
            if r["id"] in not_stationary:
                continue
            a, b = r["window"]
            by_g.setdefault(round(r["gamma"], 4), []).append(np.mean(r["per_period"]["work_J"][a:b]) * f)
        rows = study["analysis"][f"e={e}"]["grid"]
        assert [row["gamma"] for row in rows] == sorted(by_g)
        for row in rows:
            p = by_g[row["gamma"]]
            assert row["runs"] == len(p)
            assert row["power_W"] == pytest.approx(np.mean(p), rel=1e-12)
            lo, hi = row["power_W_ci"]
            assert lo <= row["power_W"] <= hi  # a computed interval around the mean, not a grid spacing


def test_the_well_and_the_onset_carry_computed_intervals_and_the_doc_states_the_verdict(study):
    an = study["analysis"]["e=0.8"]
    well, onset = an["energy_well"], an["f2_onset"]
    for x in (well, onset):
        lo, hi = x["confidence_interval"]
        assert lo <= x["gamma"] <= hi and x["width"] == pytest.approx(hi - lo, rel=1e-12)
        assert x["level"] == 0.95
    # the well's width is not the grid's spacing (0.1) or half of it: it comes from the bootstrap
    assert not math.isclose(well["width"], 0.1) and not math.isclose(well["width"], 0.05)
    doc = (ROOT / "docs" / "layer-3d.md").read_text()
    sec = doc[doc.index("### Whether the paper's \"a little above 4.6\" holds"):]
    sec = sec[:sec.index("\n## ")]
    lo, hi = well["confidence_interval"]
    assert f"Γ = {well['gamma']:.2f}, 95 % CI\n[{lo:.2f}, {hi:.2f}]" in sec or \
        f"Γ = {well['gamma']:.2f}, 95 % CI [{lo:.2f}, {hi:.2f}]" in sec.replace("\n", " ")
    verdict = re.search(r"\*\*(Not resolvable|Confirmed|Refuted)[^*]*\((\d\.\d+) in Γ\)", sec)
    assert verdict is not None, "the doc states no verdict with its width"
    assert float(verdict.group(2)) == pytest.approx(well["width"], abs=0.005)
    # "not resolvable" must match the data: the interval holds both 4.6033 and values above it
    if verdict.group(1) == "Not resolvable":
        assert lo <= study["analysis"]["ball_well_gamma"] <= hi and hi > 4.62
