"""How a user meets the package: ``python -m dynsys``, the CLI's help and plan text, matplotlib's backend (issue 10)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from dynsys.cli import main


def _env(**extra):
    env = dict(os.environ)
    env.pop("MPLBACKEND", None)
    env.update(extra)
    return env


def test_python_dash_m_dynsys_is_the_cli():
    out = subprocess.run([sys.executable, "-m", "dynsys", "orbit", "--gamma", "4", "--json"],
                         capture_output=True, text=True, env=_env(), timeout=120)
    assert out.returncode == 0, out.stderr
    assert '"case": "II"' in out.stdout
    bad = subprocess.run([sys.executable, "-m", "dynsys", "orbit", "--gamma", "0.5"],
                         capture_output=True, text=True, env=_env(), timeout=120)
    assert bad.returncode == 2 and "gamma" in bad.stderr


def test_import_never_switches_the_backend():
    # a notebook's (here: svg) backend survives importing and using the plotting module
    code = ("import matplotlib, os, tempfile; matplotlib.use('svg')\n"
            "import dynsys.explore.plot as p\n"
            "from dynsys.orbits.returnmap import find_orbit\n"
            "rows = [{'gamma': g, 'case': o.case, 'orbit': o} for g in (2.0, 4.0) for o in [find_orbit(g)]]\n"
            "path = p.stability(rows, os.path.join(tempfile.mkdtemp(), 's.png'))\n"
            "print(os.path.getsize(path) > 1000, matplotlib.get_backend())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_env(), timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", "svg"]


def test_cli_selects_a_non_interactive_backend():
    code = ("import os, sys, dynsys.cli\n"
            "dynsys.cli.main(['orbit', '--gamma', '2'])\n"
            "print(os.environ['MPLBACKEND'], file=sys.stderr)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_env(), timeout=120)
    assert out.stderr.strip().splitlines()[-1] == "Agg"


def test_simulate_engine_has_help(capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--engine {kernel,heyoka}" in text and "heyoka: the hybrid ODE" in text and "kernel: the closed-form" in text


def test_scene_plan_prints_labelled_rows(capsys):
    from dynsys.explore.scenes import build_plan, parse_scene, default_scene_text

    assert main(["paper", "--plan"]) == 0
    out = capsys.readouterr().out.splitlines()
    plan = build_plan(parse_scene(default_scene_text()))
    comps = plan.computations()
    # the model line names the effects and the engine the planner picks for them (issue 11)
    assert out[0].startswith("model: restitution r = 0, no drag") and "engine: kernel" in out[0]
    assert out[1].startswith(f"plan: {len(comps)} computation")
    rows = out[2:2 + len(comps)]
    for row, node in zip(rows, comps):
        # name, then name=value for every parameter: no bare tuples
        assert row.split()[0] == node[0]
        for k in plan.graph.nodes[node]["kw"]:
            assert f" {k}=" in row
        assert "(" not in row.split("->")[0]
    assert out[-1].startswith("outputs: ")
