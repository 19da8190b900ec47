"""One vocabulary (issue 25, point 2): every option of every command is a concept of
dynsys/_vocabulary.py, with the table's name, type, shape and meaning; docs/cli.md is the
parsers' text; old spellings work with one note; the JSON record of a command line is the
same whether printed, written with --out or asked for by the web explorer (record()).

The checker is written here from the table's fields (not from dynsys.commands.load), and a
test feeds it a command that renames an option, to show that it fails then.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import pathlib
import subprocess
import sys

import pytest

from dynsys import _vocabulary as vocab
from dynsys.cli import build_parser, main, parse_args
from dynsys.commands import REGISTRY

ROOT = pathlib.Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}

_CONVERTERS = {"float": float, "count": vocab.count, "text": str, "range": float, "path": str,
               "figure": vocab.figure_file, "starts": vocab.count}
_SHAPES = {"range": 2, "starts": "+"}


def problems_of(name: str, parser: argparse.ArgumentParser) -> list[str]:
    """Every way the options of command ``name`` leave the vocabulary (empty: none)."""
    out = []
    for a in parser._actions:
        if isinstance(a, argparse._HelpAction):
            continue
        opt = a.option_strings[0] if a.option_strings else a.dest
        if a.help == argparse.SUPPRESS:  # an old name: exactly one of the table's, of the concept it stores into
            c = vocab.CONCEPTS.get(a.dest)
            if c is None or a.option_strings[0] not in c.old:
                out.append(f"{name}: hidden option {opt} is no old name of the table")
            continue
        c = vocab.CONCEPTS.get(a.dest)
        if c is None:
            out.append(f"{name}: {opt} (dest {a.dest}) is outside the vocabulary")
            continue
        want = [c.option] if not c.positional else []
        if list(a.option_strings) != want:
            out.append(f"{name}: {opt} is not the table's {c.option} for {c.key}")
        if not (a.help or "").startswith(c.meaning.replace("%", "%%")):
            out.append(f"{name}: the help of {opt} does not start with the concept's meaning")
        if c.type == "flag":
            if not isinstance(a, argparse._StoreTrueAction):
                out.append(f"{name}: {opt} should be a flag")
            continue
        if c.type == "choice":
            if tuple(a.choices or ()) not in (set(vocab.ENGINES.values()) if c.key == "engine" else {c.choices}):
                out.append(f"{name}: {opt} choices {a.choices} are none of the table's lists")
        elif c.key == "out" and a.type is vocab.record_file:
            pass  # a record's file (.json) is a path checked while parsing
        elif a.type is not _CONVERTERS[c.type]:
            out.append(f"{name}: {opt} converts its value with {a.type}, not as a {c.type}")
        if a.nargs != _SHAPES.get(c.type):
            out.append(f"{name}: {opt} takes nargs={a.nargs!r}, the table says {_SHAPES.get(c.type)!r}")
    return out


@pytest.fixture(scope="module")
def parsers():
    from dynsys.commands._reference import parsers as all_parsers

    return all_parsers()


def test_every_option_of_every_command_is_the_tables(parsers):
    assert set(parsers) == set(REGISTRY)
    found = [p for name, parser in parsers.items() for p in problems_of(name, parser)]
    assert not found, "\n".join(found)
    # the explorer's API endpoints that are no command (its page's helpers) name their queries so too
    from dynsys.commands.explore import ENDPOINTS, parser_of

    api = {f"/api/{e}": parser_of(e) for e, name in ENDPOINTS.items() if name not in REGISTRY}
    found = [p for name, parser in api.items() for p in problems_of(name, parser)]
    assert not found, "\n".join(found)
    # every concept is used somewhere, and the shared ones where the issue names them
    used = {a.dest for p in [*parsers.values(), *api.values()] for a in p._actions if getattr(a, "concept", None)}
    assert set(vocab.CONCEPTS) <= used, set(vocab.CONCEPTS) - used
    has = {name: {a.dest for a in p._actions} for name, p in parsers.items()}
    for name in REGISTRY:
        assert {"json", "max_seconds"} <= has[name], name
    for name in ("orbit", "attractors", "continue"):
        assert "starts" in has[name], name
    for name in ("simulate", "orbit", "attractors", "cascade", "continue", "chart", "energy", "layer"):
        assert "out" in has[name], name


def test_the_check_fails_when_one_command_renames_an_option(parsers, monkeypatch):
    """A command that spells a concept its own way (``--grid`` for the starts, as attractors did)
    or adds an option outside the table is caught, naming the command and the option."""
    import dynsys.commands as commands
    import dynsys.commands.attractors as attractors

    original = attractors.add_arguments

    def renamed(p):
        original(p)
        starts = p._option_string_actions.pop("--starts")
        starts.option_strings = ["--grid"]
        p._option_string_actions["--grid"] = starts

    monkeypatch.setattr(attractors, "add_arguments", renamed)
    p = argparse.ArgumentParser(prog="dynsys attractors")
    commands.load("attractors", p)
    assert problems_of("attractors", p) == ["attractors: --grid is not the table's --starts for starts"]

    def outside(p):
        original(p)
        p.add_argument("--n-starts", type=int)

    monkeypatch.setattr(attractors, "add_arguments", outside)
    p = argparse.ArgumentParser(prog="dynsys attractors")
    commands.load("attractors", p)
    assert problems_of("attractors", p) == ["attractors: --n-starts (dest n_starts) is outside the vocabulary"]


def test_docs_cli_md_is_the_parsers_text():
    from dynsys.commands._reference import markdown

    assert (ROOT / "docs" / "cli.md").read_text(encoding="utf-8") == markdown(), \
        "docs/cli.md is stale: python -m dynsys.commands._reference > docs/cli.md"


def test_every_format_matplotlib_writes_is_a_figure_file(tmp_path):
    import matplotlib.pyplot as plt

    assert {"png", "pdf", "svg"} <= set(vocab.figure_formats())
    for ext in ("png", "svg", "pdf"):
        assert vocab.figure_file(f"a/b.{ext.upper()}") == f"a/b.{ext.upper()}"
        fig = plt.figure()
        fig.savefig(tmp_path / f"f.{ext}")  # what the type accepts, matplotlib writes
        plt.close(fig)
    for bad in ("out.txt", "chart", "x.png.json"):
        with pytest.raises(argparse.ArgumentTypeError, match="format is its extension"):
            vocab.figure_file(bad)


def test_scene_keys_of_the_table_exist():
    """The scene key a concept names is a key of the scene schema (explore/scenes/: the sections of
    schema.py, each output kind's OPTIONS)."""
    from dynsys.explore.scenes import schema
    from dynsys.explore.scenes.registry import OUTPUTS

    sections = {"system": schema._SYSTEM, "gamma": schema._GAMMA, "run": schema._RUN, "effects": schema._EFFECTS}
    sections.update({f"outputs.{k}": v.options for k, v in OUTPUTS.items()})
    for c in vocab.CONCEPTS.values():
        if c.scene:
            table, key = c.scene.strip("[").split("].")
            assert key in sections[table], (c.key, c.scene)


def _cli(*argv, **kw):
    return subprocess.run([sys.executable, "-m", "dynsys", *argv], capture_output=True, text=True, env=ENV,
                          timeout=300, **kw)


def test_old_names_work_with_one_note_each(capsys):
    new = main(["attractors", "--gamma", "1.4", "--restitution", "0.5", "--starts", "6", "--phase-range", "0", "3",
                "--json"])
    d_new = json.loads(capsys.readouterr().out)
    old = main(["attractors", "--gamma", "1.4", "--restitution", "0.5", "--grid", "6", "--phase", "0", "3", "--json"])
    cap = capsys.readouterr()
    d_old = json.loads(cap.out)
    assert new == old == 0
    for d in (d_new, d_old):
        d.pop("elapsed_s", None)
    assert d_old == d_new  # the same census: the old names store into the new options
    notes = cap.err.strip().splitlines()
    assert notes == ["dynsys attractors: note: --grid is the old name of --starts; it will go in the next release",
                     "dynsys attractors: note: --phase is the old name of --phase-range; it will go in the next "
                     "release"]
    # an old value: the kernel's former name
    assert main(["simulate", "--gamma", "3.5", "--impacts", "2", "--engine", "closed-form", "--json"]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["parameters"]["engine"] == "kernel"
    assert cap.err.strip() == ("dynsys simulate: note: --engine closed-form is the old name of --engine kernel; "
                               "it will go in the next release")


def test_an_old_name_is_not_registered_where_the_command_uses_it(parsers):
    # --restitution is the old name of --restitution-range on chart, and itself on orbit
    assert parsers["chart"]._option_string_actions["--restitution"].dest == "restitution_range"
    assert parsers["orbit"]._option_string_actions["--restitution"].dest == "restitution"
    # --transient: the layer's old name of --transient-cycles; simulate's own option
    assert parsers["layer"]._option_string_actions["--transient"].dest == "transient_cycles"
    assert parsers["simulate"]._option_string_actions["--transient"].dest == "transient"


def test_a_figure_in_an_unknown_format_is_refused_before_computing(tmp_path):
    """``continue --figure out.txt`` computed 10-24 s, then ended in a ValueError traceback;
    the format is now the argument's type: argparse refuses it while parsing."""
    for argv in (["continue", "--gamma", "2.5", "--gamma-range", "2", "3", "--figure", "out.txt"],
                 ["chart", "--figure", "chart"]):
        p = _cli(*argv, cwd=tmp_path)
        lines = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1, p.stderr
        assert lines[0].startswith(f"dynsys {argv[0]}: error: argument --figure: "), lines
        assert ".png" in lines[0] and not list(tmp_path.iterdir())


def test_out_writes_the_json_record(tmp_path, capsys):
    path = tmp_path / "sub" / "run.json"
    assert main(["simulate", "--gamma", "3.5", "--impacts", "4", "--transient", "80", "--out", str(path)]) == 0
    text = capsys.readouterr().out
    assert f"# record: {path}" in text and "V- - u" in text  # the text output, and the file
    rec = json.loads(path.read_text())
    assert main(["simulate", "--gamma", "3.5", "--impacts", "4", "--transient", "80", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == rec
    assert len(rec["impacts"]["phase"]) == 4
    with pytest.raises(SystemExit) as e:  # a record is .json: argparse refuses it
        main(["orbit", "--gamma", "4", "--out", str(tmp_path / "o.txt")])
    assert e.value.code == 2 and "argument --out:" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [
    ["orbit", "--gamma", "4"],
    ["orbit", "--gamma", "1.6", "--restitution", "0.5", "--starts", "8"],
    ["attractors", "--gamma", "1.4", "--restitution", "0.5", "--starts", "6"],
    ["continue", "--gamma", "1.4", "--restitution", "0.5", "--gamma-range", "1.3", "1.5", "--starts", "6"],
    ["cascade", "--band", "1"],
    ["energy", "--gamma", "2.5"],
    ["simulate", "--gamma", "3.5", "--impacts", "5"],
    ["layer", "--gamma", "3", "--grains", "10", "--e", "0.9", "--ball"],
])
def test_record_is_the_json_the_cli_prints(argv):
    """What the web explorer answers (parse_args + record, no printing) is the --json record."""
    from dynsys.commands import record
    from dynsys.model.records import Status

    p = _cli(*argv, "--json")
    printed = json.loads(p.stdout)
    d, status = record(parse_args(argv))
    assert isinstance(status, Status) and status.exit_code == p.returncode
    from dynsys.cli import format_json

    got = json.loads(format_json(d))
    assert _timeless(got) == _timeless(printed)


def _timeless(doc):
    """The record without its wall times (elapsed_s at any depth)."""
    if isinstance(doc, dict):
        return {k: _timeless(v) for k, v in doc.items() if k != "elapsed_s"}
    if isinstance(doc, list):
        return [_timeless(v) for v in doc]
    return doc


def test_parse_args_refuses_in_one_line_without_exiting():
    from dynsys.cli import CommandLineError

    with pytest.raises(CommandLineError) as e:
        parse_args(["orbit", "--gamma", "x"])
    assert str(e.value).startswith("dynsys orbit: error: argument --gamma: invalid float value: 'x'")
    with pytest.raises(CommandLineError):
        parse_args(["orbit", "--no-such-option", "1"])


def test_argv_from_params_names_options_as_the_table():
    from dynsys._validate import ParameterError

    argv = vocab.argv_from_params({"gamma": "1.4", "restitution": 0.5, "gamma-range": ["1.3", "1.5"],
                                   "starts": 6, "json": True, "plan": False, "figure": None})
    assert argv == ["--gamma", "1.4", "--restitution", "0.5", "--gamma-range", "1.3", "1.5", "--starts", "6",
                    "--json"]
    args = parse_args(["continue", *argv])
    assert args.gamma_range == [1.3, 1.5] and args.starts == [6] and args.json
    with pytest.raises(ParameterError, match="grid"):
        vocab.argv_from_params({"grid": 6})  # old names are the command line's, not the explorer's


def test_the_api_takes_effects_and_no_restitution_shorthand():
    """Effects are always ``effects=``: no public function takes both ``effects=`` and a
    ``restitution=`` shorthand, and every public entry point whose physics depends on the
    effects takes ``effects=`` (docs/cli.md says so)."""
    import dynsys

    both, missing = [], []
    for name in dynsys.__all__:
        obj = getattr(dynsys, name)
        if not callable(obj) or isinstance(obj, type):
            continue
        try:
            params = inspect.signature(obj).parameters
        except (TypeError, ValueError):
            continue
        if "effects" in params and "restitution" in params:
            both.append(name)
    for name in ("simulate", "find_orbit", "attractors", "basins", "hysteresis_diagram", "cascade",
                 "energy_report", "sweep", "lyapunov_exponents", "get_engine"):
        if "effects" not in inspect.signature(getattr(dynsys, name)).parameters:
            missing.append(name)
    assert not missing, missing
    # lyapunov_exponents keeps its old restitution= (and positional r) for one release, with a warning
    assert set(both) <= {"lyapunov_exponents"}, set(both)
    import warnings

    from dynsys.orbits.lyapunov import lyapunov_exponents

    with pytest.warns(DeprecationWarning, match="effects"):
        old = lyapunov_exponents(1.2, restitution=0.5, n_steps=400, transient=100)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        new = lyapunov_exponents(1.2, effects=dynsys.Effects(restitution=0.5), n_steps=400, transient=100)
    assert old.exponents == pytest.approx(new.exponents, abs=0) and new.effects.restitution == 0.5


FIGURES = {
    "simulate": ["--gamma", "3.5", "--impacts", "6"],
    "orbit": ["--gamma", "4.2"],
    "cascade": ["--band", "1"],
    "energy": ["--gamma", "2.5"],
    "continue": ["--gamma", "2.5", "--gamma-range", "2", "3", "--starts", "4"],
}


def test_every_command_whose_result_draws_takes_figure(parsers):
    """--figure on every command whose result has a figure (its class's plot()) and on those that
    draw their own (continue, chart)."""
    import dynsys.commands as commands

    drawn = {name for name, p in parsers.items() if "--figure" in p._option_string_actions}
    assert set(FIGURES) | {"chart"} <= drawn, drawn
    for name in drawn:
        mod = commands.module(name)
        assert hasattr(mod, "draw") or name in FIGURES, name  # a command draws itself or its result's plot()


@pytest.mark.parametrize("name", sorted(FIGURES))
def test_figure_writes_the_results_plot(name, tmp_path):
    path = tmp_path / "f.png"
    p = _cli(name, *FIGURES[name], "--figure", str(path), "--json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["status"]  # the record is printed as without --figure
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000
    assert sorted(x.name for x in tmp_path.iterdir()) == ["f.png"]  # no temporary left behind
