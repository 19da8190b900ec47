"""Tests of dynsys.explore.scenes: validation errors with positions, the planner's minimality."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

import dynsys.physics.energy
import dynsys.engines.engine
import dynsys.orbits.returnmap
import dynsys.explore.sweeps
import dynsys.physics.thermal
from dynsys import ParameterError
from dynsys.explore import scenes as sc
from dynsys.cli import main


def _line_of(text: str, needle: str) -> int:
    """1-based line of the first line containing ``needle`` (to check reported positions)."""
    for i, line in enumerate(text.splitlines()):
        if needle in line:
            return i + 1
    raise AssertionError(needle)


# ---------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------

GOOD = """title = "t"
[gamma]
min = 2.0
max = 3.0
resolution = 5
[outputs.bifurcation]
quantity = "impact_phase"
"""

BAD = [
    # (text, key named in the error, line marker or None, reason fragment)
    (GOOD.replace("[gamma]", "colour = 1\n[gamma]"), "colour", "colour", "unknown key"),
    (GOOD.replace('quantity = "impact_phase"', 'quantitty = "impact_phase"'),
     "outputs.bifurcation.quantitty", "quantitty", "unknown key"),
    (GOOD + "[outputs.movie]\n", "outputs.movie", "[outputs.movie]", "unknown output"),
    (GOOD.replace('quantity = "impact_phase"', "quantity = 3"), "outputs.bifurcation.quantity", "quantity",
     "type str"),
    (GOOD.replace("resolution = 5", "resolution = 5.5"), "gamma.resolution", "resolution", "type int"),
    (GOOD.replace("resolution = 5", "resolution = true"), "gamma.resolution", "resolution", "type int"),
    (GOOD.replace("max = 3.0", "max = 1.5"), "gamma.max", "max =", "reversed"),
    (GOOD.replace("min = 2.0", "min = 0.5"), "gamma.min", "min =", "> 1"),
    (GOOD.replace('quantity = "impact_phase"', 'quantity = "speed"'), "outputs.bifurcation.quantity",
     "quantity", "one of"),
    (GOOD + "[system]\ne = 1.0\n", "system.e", "e = 1.0", "[0, 1)"),
    (GOOD + "[outputs.return_map]\ngammas = [2.0, 0.5]\n", "outputs.return_map.gammas", "gammas", "> 1"),
    (GOOD + "[outputs.cascade]\nbands = [0]\n", "outputs.cascade.bands", "bands", "band"),
    (GOOD.replace('quantity = "impact_phase"', 'file = "../x.png"'), "outputs.bifurcation.file", "file",
     "plain file name"),
    ("[gamma]\nvalue = 2.0\nmin = 1.5\n[outputs.bifurcation]\n", "gamma.min", "min", "either"),
    ('[gamma]\nmin = 2.0\nmax = 3.0\n', "outputs", None, "no output"),
]


@pytest.mark.parametrize("text,key,marker,reason", BAD)
def test_malformed_scenes_name_key_and_line(text, key, marker, reason, tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(text)
    with pytest.raises(ParameterError) as ei:
        sc.load_scene(p)
    err = ei.value
    assert err.argument == key
    assert reason in err.reason
    assert str(p) in err.reason
    if marker is not None:
        assert f"line {_line_of(text, marker)}," in err.reason, err.reason


def test_syntax_error_reports_tomllib_position(tmp_path):
    text = GOOD.replace("max = 3.0", "max = 3.0 x")
    p = tmp_path / "s.toml"
    p.write_text(text)
    with pytest.raises(ParameterError) as ei:
        sc.load_scene(p)
    assert ei.value.argument == "scene"
    assert "TOML syntax error" in ei.value.reason
    assert f"line {_line_of(text, 'max = 3.0 x')}, column" in ei.value.reason


def test_cli_reports_one_line_and_exit_2(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text(GOOD.replace("max = 3.0", "max = 1.5"))
    assert main(["scene", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "gamma.max" in err[0] and "line 4" in err[0]
    assert main(["scene", str(tmp_path / "missing.toml")]) == 2


def test_defaults_and_single_gamma():
    s = sc.parse_scene(GOOD)
    assert s.gamma == {"min": 2.0, "max": 3.0, "resolution": 5}
    assert np.allclose(s.grid(), np.linspace(2.0, 3.0, 5))
    assert s.outputs["bifurcation"]["units"] == "cm/s"
    one = sc.parse_scene("[gamma]\nvalue = 4.2\n[outputs.return_map]\n")
    assert one.outputs["return_map"]["gammas"] == [4.2]
    assert list(one.grid()) == [4.2]


def test_default_scene_is_valid_and_shown(capsys):
    s = sc.parse_scene(sc.default_scene_text(), "paper.toml")
    assert {"bifurcation", "trajectories", "classification", "energy"} <= set(s.outputs)
    assert main(["paper", "--show-scene"]) == 0
    assert capsys.readouterr().out == sc.default_scene_text()


# ---------------------------------------------------------------------------
# planner minimality: count what ran
# ---------------------------------------------------------------------------


class _Spy:
    """Counts calls of the expensive entry points; wraps the real functions."""

    def __init__(self, monkeypatch):
        self.calls = {}
        for mod, name in [(dynsys.orbits.returnmap, "find_orbit"), (dynsys.physics.energy, "energy_report"),
                          (dynsys.physics.thermal, "thermal_cycle"), (dynsys.engines.engine, "simulate"),
                          (dynsys.explore.sweeps, "sweep"), (dynsys.explore.sweeps, "run_lanes")]:
            self._wrap(monkeypatch, mod, name)
        real_run = dynsys.engines.engine.HeyokaEngine.run
        spy = self

        def run(self_, *a, **kw):
            key = "dense_runs" if kw.get("dense") else "engine_runs"
            spy.calls[key] = spy.calls.get(key, 0) + 1
            return real_run(self_, *a, **kw)

        monkeypatch.setattr(dynsys.engines.engine.HeyokaEngine, "run", run)

    def _wrap(self, monkeypatch, mod, name):
        real = getattr(mod, name)

        def f(*a, **kw):
            self.calls[name] = self.calls.get(name, 0) + 1
            return real(*a, **kw)

        monkeypatch.setattr(mod, name, f)


BIF_ONLY = """[gamma]
min = 1.5
max = 7.5
resolution = 12
[run]
impacts = 20
transient = 50
[outputs.bifurcation]
"""


def test_bifurcation_scene_runs_only_the_sweep(tmp_path, monkeypatch):
    spy = _Spy(monkeypatch)
    s = sc.parse_scene(BIF_ONLY)
    plan = sc.build_plan(s)
    assert [n[0] for n in plan.computations()] == ["sweep"]
    rep = plan.run(str(tmp_path), workers=1, progress=False)
    assert rep.counts == {"sweep": 1, "out:bifurcation": 1}
    # no dense trajectories, no orbit solves (multipliers), no thermal cycles, no engine runs
    assert spy.calls == {"sweep": 1, "run_lanes": 1}, spy.calls
    assert set(rep.work) == {"lane_sweeps", "impacts"}
    assert rep.work["impacts"] == 12 * 70
    files = {os.path.basename(p) for p, _ in rep.files}
    assert files == {"fig1_bifurcation.png", "fig1_bifurcation.npz"}
    back = dynsys.explore.sweeps.load_sweep(tmp_path / "fig1_bifurcation.npz")
    assert back.scene == BIF_ONLY and back.gamma.size == 12


def test_shared_orbit_scan_and_energy_without_trajectories(tmp_path, monkeypatch):
    # classification, stability and energy on the same grid need one orbit scan;
    # none of them needs a sweep or a dense trajectory.
    spy = _Spy(monkeypatch)
    text = """[gamma]
min = 2.0
max = 6.0
resolution = 6
[outputs.classification]
[outputs.stability]
[outputs.energy]
"""
    plan = sc.build_plan(sc.parse_scene(text))
    kinds = [n[0] for n in plan.computations()]
    assert sorted(kinds) == ["energy", "orbits"]
    rep = plan.run(str(tmp_path), workers=1, progress=False)
    assert rep.counts["orbits"] == 1
    assert spy.calls.get("find_orbit") == 6
    assert spy.calls.get("energy_report") == 6
    assert "dense_runs" not in spy.calls and "sweep" not in spy.calls and "run_lanes" not in spy.calls
    rows = json.loads((tmp_path / "cases.json").read_text())
    assert [r["gamma"] for r in rows] == list(np.linspace(2.0, 6.0, 6))


def test_trajectories_pick_gamma_by_classifier(tmp_path, monkeypatch):
    # Fig. 2's Γ per case comes from the classifier scan; re-classifying the picked
    # Γ independently must give the same case.  One dense run per case, nothing else.
    from dynsys.orbits.search import classify_gamma

    spy = _Spy(monkeypatch)
    text = """[gamma]
min = 1.5
max = 7.1
resolution = 25
[outputs.trajectories]
cases = ["I", "II", "III", "IV"]
"""
    plan = sc.build_plan(sc.parse_scene(text))
    assert [n[0] for n in plan.computations()] == ["orbits", "case_picks", "trajectories"]
    rep = plan.run(str(tmp_path), workers=1, progress=False)
    assert spy.calls["dense_runs"] == 4
    assert "energy_report" not in spy.calls and "sweep" not in spy.calls
    picks = rep.results[("case_picks", 25)]
    assert set(picks) == {"I", "II", "III", "IV"}
    for case, p in picks.items():
        assert classify_gamma(p["gamma"]).case == case
    assert (tmp_path / "fig2_trajectories.png").stat().st_size > 10_000


def test_run_scene_small_outputs(tmp_path):
    text = """[gamma]
value = 4.2
[outputs.impacts]
impacts = 5
[outputs.return_map]
impacts = 50
"""
    rep = sc.run_scene(sc.parse_scene(text), str(tmp_path), workers=1, progress=False)
    doc = json.loads((tmp_path / "impacts.json").read_text())
    assert doc["runs"][0]["gamma"] == 4.2 and len(doc["runs"][0]["impacts"]["phase"]) == 5
    assert rep.counts == {"impacts": 1, "return_map": 1, "out:impacts": 1, "out:return_map": 1}
    summary = rep.summary()
    listed = [ln for ln in summary.splitlines()[1:] if ln.startswith("  /")]
    assert f"wrote {len(listed)} files" in summary and len(listed) == 3  # two outputs and the report (issue 21)


def test_trajectories_at_given_gammas(tmp_path, monkeypatch):
    # with `gammas`, Fig. 2 draws those Γ (each classified for its label): no scan
    spy = _Spy(monkeypatch)
    text = "[gamma]\nmin = 2.0\nmax = 8.0\n[outputs.trajectories]\ngammas = [2.5, 5.0]\n"
    plan = sc.build_plan(sc.parse_scene(text))
    assert [n[0] for n in plan.computations()] == ["trajectories_at"]
    rep = plan.run(str(tmp_path), workers=1, progress=False)
    assert spy.calls["find_orbit"] == 2 and spy.calls["dense_runs"] == 2
    labels = [e["label"] for e in rep.results[plan.computations()[0]].values()]
    assert labels[0].startswith("Γ = 2.5000: Case I") and labels[1].startswith("Γ = 5.0000: Case III")


# -----------------------------------------------------------------------------
# the package (issue 25 point 7): one module per output kind, one table; [run] engine
# -----------------------------------------------------------------------------


def test_every_output_kind_is_one_module_registered_in_one_table():
    import pathlib

    from dynsys.explore.scenes import registry

    assert sc.OUTPUT_KINDS == tuple(registry.OUTPUTS)
    doc = (pathlib.Path(__file__).resolve().parent.parent / "docs" / "scenes.md").read_text(encoding="utf-8")
    for kind, spec in registry.OUTPUTS.items():
        own = f"dynsys.explore.scenes.{kind}"
        # its options, plan, writer and report section live side by side in its own module
        assert spec.plan.__module__ == own and spec.write.__module__ == own, kind
        assert spec.report is None or spec.report.__module__ == own, kind
        assert "file" in spec.options and spec.suffixes and spec.title, kind
        assert f"[outputs.{kind}]" in doc, kind
    # every computation a plan can hold is a registered Node with its function
    for name, node in registry.NODES.items():
        assert callable(node.fn) and node.fn.__module__.startswith("dynsys.explore.scenes."), name
    plan = sc.build_plan(sc.parse_scene(sc.default_scene_text()))
    for n in plan.graph:
        assert n[0] == "out" or plan.graph.nodes[n]["fn"] is registry.NODES[n[0]].fn, n


def test_run_engine_is_the_sweeps_one_switch_and_method_still_reads():
    base = "[gamma]\nmin = 2.0\nmax = 3.0\nresolution = 4\n[outputs.bifurcation]\n[run]\n"
    assert sc.parse_scene(base).run["engine"] == "kernel"
    assert sc.parse_scene(base + 'engine = "heyoka"\n').run["engine"] == "heyoka"
    assert sc.parse_scene(base + 'method = "engine"\n').run["engine"] == "heyoka"  # the former spelling
    assert sc.parse_scene(base + 'method = "lanes"\n').run["engine"] == "kernel"
    with pytest.raises(ParameterError) as ei:
        sc.parse_scene(base + 'engine = "heyoka"\nmethod = "lanes"\n')
    assert ei.value.argument == "run.method" and "engine" in ei.value.reason
    with pytest.raises(ParameterError, match="run.engine"):
        sc.parse_scene(base + 'engine = "fortran"\n')
    # the sweep node's key keeps the route's name (chunk-store folders of before), and the run uses the engine
    plan = sc.build_plan(sc.parse_scene(base + 'engine = "numpy"\n'))
    (node,) = [n for n in plan.computations() if n[0] == "sweep"]
    assert node[4:] == ("lanes", "numpy") and plan.graph.nodes[node]["kw"]["engine"] == "numpy"


def test_a_numpy_engine_scene_runs_the_numpy_lanes(tmp_path):
    text = "[gamma]\nmin = 2.0\nmax = 3.0\nresolution = 4\n[run]\nimpacts = 5\ntransient = 5\nengine = \"numpy\"\n" \
           "[outputs.bifurcation]\n"
    rep = sc.run_scene(sc.parse_scene(text), str(tmp_path), workers=1, progress=False, report=False)
    (sw,) = [v for n, v in rep.results.items() if n[0] == "sweep"]
    assert sw.engine == "numpy" and sw.kernel == "numpy"
    from dynsys.explore.sweeps import sweep

    assert sw.equal(sweep(sw.gamma, n_impacts=5, transient=5, engine="numpy", workers=1, progress=False))
