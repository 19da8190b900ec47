"""The API reference (docs/api) builds from the docstrings with no warning and no broken reference.

Runs ``python -m sphinx -b html -W --keep-going -n docs/api <tmp>``: ``-W`` makes every
warning an error, ``-n`` (nitpicky) reports every cross-reference that does not
resolve.  Skipped when Sphinx is not installed, except under CI (``CI`` set), where a
missing Sphinx is a failure: ``.ci/run`` installs ``.[test,docs]``.
"""

from __future__ import annotations

import importlib.util
import os
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent


def test_api_reference_builds(tmp_path):
    if importlib.util.find_spec("sphinx") is None:
        if os.environ.get("CI"):
            pytest.fail("CI is set but Sphinx is not installed: install the docs extra (pip install -e '.[docs]')")
        pytest.skip("Sphinx not installed (pip install -e '.[docs]')")
    out = subprocess.run(
        [sys.executable, "-m", "sphinx", "-b", "html", "-W", "--keep-going", "-n", "-q",
         str(ROOT / "docs" / "api"), str(tmp_path / "html")],
        capture_output=True, text=True, cwd=ROOT, timeout=600,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    assert out.returncode == 0, f"sphinx build failed:\n{out.stderr[-6000:]}"
    index = (tmp_path / "html" / "index.html").read_text(encoding="utf-8")
    # every public module has a page, linked from the index
    pages = {p.stem for p in (tmp_path / "html" / "generated").glob("*.html")}
    for mod in ("dynsys.model.records", "dynsys.orbits.returnmap", "dynsys.engines.engine", "dynsys.explore.plot"):
        assert mod in pages and f"generated/{mod}.html" in index
    # and every name of dynsys.__all__ is in the public table
    import dynsys

    for name in dynsys.__all__:
        assert name in index, name


# -- every command the README and docs show exists and runs (issue 25 point 6) ---------------------

import json  # noqa: E402
import re  # noqa: E402
import shlex  # noqa: E402
import time  # noqa: E402

DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
_FENCE = re.compile(r"^```[^\n]*\n(.*?)^```", re.S | re.M)
_SPAN = re.compile(r"`(dynsys [^`]+)`")


def _words(line: str) -> list[str] | None:
    """The command line of a shown ``dynsys ...`` line (a leading ``$`` and a trailing comment
    dropped), or None when the line is not a command (an error message: ``dynsys scene: error``)."""
    line = line.strip()
    if line.startswith("$ "):
        line = line[2:]
    if not line.startswith("dynsys "):
        return None
    line = re.split(r"\s+#\s", line, maxsplit=1)[0]
    line = line.split(" > ")[0]  # a redirection: `dynsys paper --show-scene > my.toml`
    try:
        words = shlex.split(line)[1:]
    except ValueError:
        return None
    if not words or words[0].endswith(":") or not re.fullmatch(r"[a-z][a-z-]*", words[0]):
        return None  # "dynsys scene: error: ..." is output, not a command
    return words


def shown_commands() -> list[tuple[str, int, list[str]]]:
    """(file, line, words) of every ``dynsys`` command in a code block of the README and docs."""
    out = []
    for path in DOCS:
        if path.name == "cli.md":  # generated from the parsers themselves
            continue
        text = path.read_text(encoding="utf-8")
        for m in _FENCE.finditer(text):
            first = text[:m.start(1)].count("\n") + 1
            for i, line in enumerate(m.group(1).splitlines()):
                words = _words(line)
                if words is not None:
                    out.append((path.name, first + i, words))
    return out


def mentioned_commands() -> list[tuple[str, list[str]]]:
    """(file, words) of every inline ``dynsys ...`` span of the README and docs."""
    out = []
    for path in DOCS:
        if path.name == "cli.md":
            continue
        for m in _SPAN.finditer(path.read_text(encoding="utf-8")):
            words = _words(m.group(1))
            if words is not None:
                out.append((path.name, words))
    return out


def _unknown(words: list[str]) -> list[str]:
    """The options of ``words`` that its command does not have (old names included: they are known)."""
    from dynsys.cli import build_parser
    from dynsys.cli import _SUBPARSERS

    build_parser([words[0]])
    known = set(_SUBPARSERS[words[0]]._option_string_actions)
    return [w for w in words[1:] if w.startswith("--") and w.split("=")[0] not in known]


LOGS = {"fuzz-findings.md"}
"""Pages that record commands as they were run (old option names stay as run there)."""


def documented_problems() -> list[str]:
    """Every shown or mentioned command, option or old option name the parsers do not have."""
    from dynsys._vocabulary import CONCEPTS
    from dynsys.cli import _SUBPARSERS
    from dynsys.commands import REGISTRY

    old = {o for c in CONCEPTS.values() for o in c.old}
    bad = []
    for where, words in [(f"{f}:{n}", w) for f, n, w in shown_commands()] + \
            [(f, w) for f, w in mentioned_commands()]:
        if words[0] not in REGISTRY:
            bad.append(f"{where}: dynsys {' '.join(words)}: no command {words[0]!r}")
            continue
        missing = _unknown(words)
        if missing:
            bad.append(f"{where}: dynsys {' '.join(words)}: no option {missing}")
        p = _SUBPARSERS[words[0]]
        stale = [w for w in words[1:] if w in old and getattr(p._option_string_actions.get(w), "old_name_of", None)]
        if stale and where.split(":")[0] not in LOGS:
            bad.append(f"{where}: dynsys {' '.join(words)}: old name(s) {stale}")
    return bad


def test_every_documented_command_and_option_exists():
    """A command or option the README or a docs page shows, in a block or inline, that the
    parsers do not have fails here; so does an old option name (docs speak the current one)."""
    shown = shown_commands()
    assert len(shown) >= 30 and {w[0] for _, _, w in shown} >= {"simulate", "orbit", "cascade", "energy", "scene",
                                                                   "paper", "attractors", "continue", "chart",
                                                                   "layer"}
    bad = documented_problems()
    assert not bad, "\n".join(bad)


def test_the_check_fails_on_a_removed_command(monkeypatch):
    import dynsys.commands

    # a copy without it (delitem would put it back at the end: the registry's order is docs/cli.md's)
    monkeypatch.setattr(dynsys.commands, "REGISTRY", {k: v for k, v in dynsys.commands.REGISTRY.items() if k != "chart"})
    bad = documented_problems()
    assert bad and all("no command 'chart'" in b for b in bad), bad


def test_the_check_fails_on_a_removed_option(monkeypatch):
    import dynsys.commands.orbit as orbit

    original = orbit.add_arguments

    def without_json(p):
        original(p)
        action = p._option_string_actions.pop("--json")
        p._actions.remove(action)

    from dynsys.cli import build_parser

    monkeypatch.setattr(orbit, "add_arguments", without_json)
    build_parser(["orbit"])
    assert _unknown(["orbit", "--gamma", "4", "--json"]) == ["--json"]


SCENE = """title = "docs check"
[gamma]
value = 4.0
[outputs.impacts]
impacts = 3
"""

LONG = {"paper", "chart", "explore"}
"""Commands that run minutes whole (``explore`` serves until Ctrl-C; and ``layer --engine lammps``):
in the default suite they run with --max-seconds 8 (exit 3 with what they finished, or 0); the slow
set runs them whole."""


def _prepared(words: list[str], tmp) -> list[str]:
    """The shown command with its placeholders made real: a scene file, output folders in tmp."""
    out = []
    for w in words:
        if w in ("my_scene.toml", "my.toml"):
            (tmp / "my.toml").write_text(SCENE)
            w = str(tmp / "my.toml")
        elif w in ("DIR", "results/", "restitution/", "my-output/", "chart.png"):
            w = str(tmp / w.rstrip("/"))
        elif "/" in w and (ROOT / w).exists():  # a file of the repository (dynsys/data/restitution.toml)
            w = str(ROOT / w)
        elif w.endswith(".restart") and not (tmp / w).exists():  # an earlier run's segment (layer-3d.md)
            w = _small_restart(tmp)
        out.append(w)
    return out


def _small_restart(tmp) -> str:
    """A LAMMPS restart file of a short run of a few grains, standing for the shown earlier run's
    segment (``run0/seg-NNNNNN.restart``): the shown command then starts from a real restart file."""
    work = tmp / "run0-small"
    p = subprocess.run([sys.executable, "-m", "dynsys", "layer", "--engine", "lammps", "--gamma", "3", "--grains",
                        "50", "--e", "0.9", "--cycles", "1", "--work-dir", str(work)], capture_output=True,
                       text=True, cwd=tmp, env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    return str(sorted(work.glob("seg-*.restart"))[-1])


def _run_shown(words, tmp, max_seconds=None):
    argv = _prepared(words, tmp)
    if max_seconds is not None and "--max-seconds" not in argv:
        argv += ["--max-seconds", str(max_seconds)]
    t = time.monotonic()
    p = subprocess.run([sys.executable, "-m", "dynsys", *argv], capture_output=True, text=True, cwd=tmp,
                       env={**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg", "BROWSER": "true",
                            "DYNSYS_EXPLORE_CACHE": str(tmp / "explore-cache")},  # --open opens nothing
                       timeout=1800)
    return p, time.monotonic() - t


def _check_ran(p, words, allowed=(0, 1)):
    shown = "dynsys " + " ".join(words)
    assert "Traceback" not in p.stderr, (shown, p.stderr[-2000:])
    assert p.returncode in allowed, (shown, p.returncode, p.stderr[-2000:])
    if "--json" in words and p.returncode in (0, 1, 3) and "--plan" not in words and "--show-scene" not in words:
        doc = json.loads(p.stdout)
        assert "status" in doc or "summary" in doc, shown


def _cases(long: bool):
    from dynsys.commands import REGISTRY

    seen, out = set(), []
    for f, n, words in shown_commands():
        key = tuple(words)
        is_long = ((words[0] in LONG and not {"--show-scene", "--plan"} & set(words)) or "restitution.toml" in words[1]
                   or (words[0] == "layer" and "lammps" in words))  # a LAMMPS layer: 40-200 s whole
        if key in seen or is_long != long or words[0] not in REGISTRY:
            continue
        seen.add(key)
        out.append(pytest.param(words, id=f"{f}:{n}"))
    return out


@pytest.mark.parametrize("words", _cases(long=False))
def test_every_shown_command_runs(words, tmp_path):
    """Each command a README or docs block shows runs as shown (placeholders made real) and ends
    in 0 or 1 (1: its result says why, e.g. a census with unresolved starts), never a traceback."""
    p, _ = _run_shown(words, tmp_path)
    if "bad.toml" in words:  # shown as refused input: one line naming the file, exit 2
        assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "bad.toml" in p.stderr
        return
    _check_ran(p, words)


@pytest.mark.parametrize("words", _cases(long=True))
def test_every_long_shown_command_starts_and_keeps_its_budget(words, tmp_path):
    p, wall = _run_shown(words, tmp_path, max_seconds=8)
    _check_ran(p, words, allowed=(0, 1, 3))
    assert wall < 8 + 10, wall  # ends near its budget (generous: start-up and numba's cache load at load 8)


@pytest.mark.slow
@pytest.mark.parametrize("words", [c for c in _cases(long=True) if c.values[0][0] != "explore"])
def test_every_long_shown_command_runs_whole(words, tmp_path):  # (a server never ends whole)
    p, _ = _run_shown(words, tmp_path)
    _check_ran(p, words)


def test_index_is_a_path_through_every_command():
    """docs/index.md: install -> the paper -> an orbit -> a branch -> attractors -> the layer, in
    that order, each step with its command; every command in the table with a page that exists;
    its python runs as written and says what it computes."""
    from dynsys.commands import REGISTRY

    text = (ROOT / "docs" / "index.md").read_text(encoding="utf-8")
    steps = [text.index(h) for h in ("## 1. Install", "## 2. The paper", "## 3. One orbit", "## 4. A branch",
                                     "## 5. Every attractor", "## 6. The layer")]
    assert steps == sorted(steps)
    for name in REGISTRY:
        row = next((ln for ln in text.splitlines() if ln.startswith(f"| `dynsys {name}` |")), None)
        assert row is not None, f"docs/index.md has no row for dynsys {name}"
        pages = re.findall(r"\]\(([^)#]+)\)", row)
        assert pages and all((ROOT / "docs" / p).exists() for p in pages), (name, pages)
    for link in re.findall(r"\]\(([^)#:]+)(?:#[^)]*)?\)", text):  # every relative link resolves
        assert (ROOT / "docs" / link).exists(), link
    ns: dict = {}
    for code in re.findall(r"```python\n(.*?)```", text, flags=re.S):
        exec(compile(code, "docs/index.md", "exec"), ns)  # noqa: S102 - our own page
    assert (ns["orbit"].signature, ns["orbit"].case) == ("2T:IS", "II")
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "docs/index.md" in readme.split("\n## ")[0]  # linked before the first section of the README


def test_readme_has_exactly_two_set_up_commands_at_the_top():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    setup = readme.split("## Set-up on a fresh machine", 1)[1].split("\n## ", 1)[0]
    assert readme.split("\n## ", 1)[1].startswith("Set-up on a fresh machine")  # the first section
    blocks = re.findall(r"```bash\n(.*?)```", setup, flags=re.S)
    assert [b.strip() for b in blocks] == ["python -m pip install -e . && dynsys paper",
                                          'python -m pip install -e ".[test,lammps,explore]" && python -m pytest -q']


_TIME = re.compile(r"(?<![\w.])~?\d+(?:\.\d+)?\s?(?:s|ms|µs|min)\b")
_SOURCED = ("load", "bench", "performance.md", "budget", "--max-seconds", "max_seconds", "over 10 s")


def speed_problems(files) -> list[str]:
    """Wall times in ``files`` ({name: text}) quoted with neither their load nor their benchmark
    (nor as a budget or a default, which are not speeds)."""
    bad = []
    for name, text in files.items():
        notes = " ".join(re.findall(r"^\\\*.*?(?:\n\n|\Z)", text, flags=re.S | re.M))  # "\* `studies/...`"
        for para in re.split(r"\n\s*\n", text):
            for m in _TIME.finditer(para):
                context = para[max(0, m.start() - 300): m.end() + 300]
                if re.match(r"\s?\w*\*(?!\*)", para[m.end():]):  # a footnote's mark ("0.14 s warm*"), not bold
                    context = notes
                if not any(k in context for k in _SOURCED) and "default" not in context:
                    bad.append(f"{name}: {m.group(0)!r} in: {para[max(0, m.start() - 60): m.end() + 40]!r}")
    return bad


def test_speed_numbers_say_their_machine_and_load():
    """A wall time in the README, the start-here page or scenes.md is quoted with its load or its
    benchmark (or is a budget, not a speed); the README's "cascade(2) ~1 s" and scenes.md's "under
    2 min on 2 cores" were neither (the check finds them in the previous text)."""
    names = ("README.md", "docs/index.md", "docs/scenes.md")
    assert speed_problems({n: (ROOT / n).read_text(encoding="utf-8") for n in names}) == []
    before = {"README.md": "dynsys.cascade(2).points   # located bifurcations of band 2 (~1 s)\n",
              "docs/scenes.md": "$ dynsys paper   # -> ./dynsys-paper-output/ (under 2 min on 2 cores)\n"}
    assert len(speed_problems(before)) == 2
