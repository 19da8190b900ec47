"""The README's tour runs as written (issue 10): its python blocks, in order, in one namespace.

Each line's comment states a result; the checks below hold the tour to the ones that
are numbers of the model (closed forms, the classifier, engine names), so a README
that drifts from the package fails here.
"""

from __future__ import annotations

import math
import pathlib
import re

import pytest

README = pathlib.Path(__file__).resolve().parent.parent / "README.md"


def _blocks():
    return re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)


def test_readme_tour_runs_and_says_what_it_computes():
    pytest.importorskip("xarray")
    blocks = _blocks()
    assert blocks, "the README has no python block"
    ns: dict = {}
    for code in blocks:
        exec(compile(code, str(README), "exec"), ns)  # noqa: S102 - the README is ours
    dynsys = ns["dynsys"]
    orbit = ns["orbit"]
    assert orbit.signature == "2T:IS" and list(orbit.multipliers) == [0.0, 0.0] and orbit.engine == "kernel"
    assert dynsys.classify(orbit).case == orbit.case == "II"
    # √(π²+4): the closed form the comment quotes, to rounding
    assert abs(dynsys.period_doubling_gamma(1) - math.sqrt(math.pi**2 + 4)) < 4e-16 * 4
    assert ns["res"].status == dynsys.Status.COMPLETED and len(ns["rec"].phase) == 10
    assert ns["sw"].to_xarray().sizes["gamma"] == 50
    assert dynsys.find_orbit(3.0, effects=ns["drag"]).engine == "heyoka"
    # the layer on the paper's plate is the ball (docs/layer.md); on a returning plate it is warm
    layer, warm = ns["layer"], ns["warm"]
    assert layer.ok and abs(layer.power_input_W() / dynsys.energy_report(3.0).power_W - 1.0) < 1e-12
    assert layer.temperature_J() < 1e-30 < warm.temperature_J() and warm.engine == "column"
    assert {"2T:II", "chaotic"} <= set(ns["census"].signatures)
    assert abs(sum(ns["census"].fractions.values()) - 1.0) < 1e-12
    # the branch through the fold: closed forms K = π(1−r)/(1+r), √(K² + S²) as oracles
    K, S = math.pi / 3, 2 * 1.25 / 2.25
    br = ns["br"]  # it switches at the flip (issue 26): the seed segment's own points; then the doubled branches
    sp = {p.kind: p.parameter for p in br.special_points if br.segments[p.segment].signature == "1T:I"}
    assert br.signatures[:2] == ("1T:I", "2T:II"), br.signatures
    assert abs(sp["fold"] - K) < 1e-10 and abs(sp["flip"] - math.hypot(K, S)) < 1e-10
    assert ns["br"].stable.any() and not ns["br"].stable.all()
