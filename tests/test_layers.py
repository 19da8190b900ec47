"""The package's layers: a lower layer never imports a higher one (issue 9 acceptance, issue 10).

Every module under ``dynsys/`` is parsed (``ast``) and every import in it is
checked, including imports inside functions (the lazy imports that keep start-up
fast are still dependencies) and relative imports.  Layer order, lowest first::

    _validate, _io, _version, _limits, _interrupt, _progress, _forms, _budget, _results, _vocabulary, _json < config < model < step < engines < orbits < physics < layer < explore < app < cli, commands, __main__

``dynsys/__init__.py`` is the top (the public API re-exports from every layer)
and is exempt; no other module may import it (``import dynsys`` or
``from dynsys import name`` where name is not a subpackage).  A module in no
layer fails the test too, so that a new module is placed deliberately.
"""

from __future__ import annotations

import ast
import pathlib
import sys

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parent.parent / "dynsys"

LAYERS: tuple[tuple[str, ...], ...] = (
    ("_validate", "_io", "_version", "_limits", "_interrupt", "_progress", "_forms", "_budget", "_results", "_vocabulary", "_json"),
    ("config",),
    ("model",),
    ("step",),
    ("engines",),
    ("orbits",),
    ("physics",),
    ("layer",),  # the event-driven column (issue 19): uses step/model, used by explore
    ("explore", "plot"),  # dynsys/plot.py is the public name of explore/plot.py
    ("app",),  # the explorer's server, worker pool and page (issue 28): handed its commands by commands/explore.py
    ("cli", "commands", "__main__"),
)
"""First component of the module path below ``dynsys`` -> layer (index = rank)."""

RANK = {name: i for i, names in enumerate(LAYERS) for name in names}
TOP = len(LAYERS)  # dynsys/__init__.py


def module_name(path: pathlib.Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def rank_of(module: str) -> int | None:
    """Layer of a ``dynsys...`` module name (TOP for the package itself, None if unassigned)."""
    parts = module.split(".")
    if parts[0] != "dynsys":
        raise ValueError(module)
    if len(parts) == 1:
        return TOP
    return RANK.get(parts[1])


def is_package(path: pathlib.Path) -> bool:
    return path.name == "__init__.py"


def _from_module(node: ast.ImportFrom, package: str) -> str:
    """The absolute module of ``from <module> import ...`` written in ``package`` (relative levels resolved)."""
    if not node.level:
        return node.module or ""
    base = package.split(".")
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports_of(path: pathlib.Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of every ``dynsys`` import in the file, at any depth."""
    name = module_name(path)
    package = name if is_package(path) else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "dynsys"]
        elif isinstance(node, ast.ImportFrom):
            mod = _from_module(node, package)
            if mod.split(".")[0] != "dynsys":
                continue
            for a in node.names:
                # `from dynsys.x import y` imports the submodule dynsys.x.y when there is one
                sub = f"{mod}.{a.name}"
                out.append((node.lineno, sub if _exists(sub) else mod))
    return out


def _exists(module: str) -> bool:
    p = PACKAGE.parent.joinpath(*module.split("."))
    return p.with_suffix(".py").is_file() or (p / "__init__.py").is_file()


MODULES = sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def test_every_module_has_a_layer():
    unassigned = [module_name(p) for p in MODULES if p != PACKAGE / "__init__.py" and rank_of(module_name(p)) is None]
    assert not unassigned, f"modules in no layer (add them to LAYERS in {__file__}): {unassigned}"


@pytest.mark.parametrize("path", [p for p in MODULES if p != PACKAGE / "__init__.py"],
                         ids=lambda p: module_name(p))
def test_no_upward_import(path):
    me = module_name(path)
    mine = rank_of(me)
    if mine is None:
        pytest.skip("no layer (reported by test_every_module_has_a_layer)")
    bad = []
    for line, mod in imports_of(path):
        r = rank_of(mod)
        if r is None:
            bad.append(f"line {line}: {mod} (in no layer)")
        elif r > mine:
            what = "the top-level package" if r == TOP else f"layer {'/'.join(LAYERS[r])}"
            bad.append(f"line {line}: {mod} ({what})")
    assert not bad, f"{me} (layer {'/'.join(LAYERS[mine])}) imports a higher layer: " + "; ".join(bad)


def test_the_checker_sees_lazy_and_relative_imports(tmp_path, monkeypatch):
    # the parser must find imports inside functions and resolve relative ones,
    # or the test above could pass while checking nothing
    pkg = tmp_path / "dynsys"
    (pkg / "model").mkdir(parents=True)
    (pkg / "explore").mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "model" / "__init__.py").write_text("")
    (pkg / "explore" / "__init__.py").write_text("")
    (pkg / "explore" / "plot.py").write_text("")
    src = pkg / "model" / "m.py"
    src.write_text("def f():\n    from ..explore import plot\n    import dynsys\n    from dynsys import model\n")
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", pkg)
    found = imports_of(src)
    assert found == [(2, "dynsys.explore.plot"), (3, "dynsys"), (4, "dynsys.model")]
    assert [rank_of(m) for _, m in found] == [RANK["explore"], TOP, RANK["model"]]


# -----------------------------------------------------------------------------
# one step: no layer above step/ and engines/ flies, lands or applies the impact law itself
# -----------------------------------------------------------------------------

ANALYSIS_LAYERS = ("orbits", "physics", "explore", "plot", "cli", "commands")
"""Layers above step/ and engines/: they take every flight, landing and impact from an engine
(or from the step layer's cores), never from the model's flight helpers.  ``dynsys.layer`` is
not one: its column is an event-driven engine of its own (N grains), built like the engines on
the step layer's landing core and the model's chatter rule."""

FLIGHT_HELPERS: dict[str, frozenset | None] = {
    # whole modules that implement a flight or a landing
    "dynsys.step.flight": None,
    "dynsys.model.drag": None,
    # the model's flight and impact-law helpers (the geometric constants are fine)
    "dynsys.model.hybrid": frozenset({"departs_immediately", "next_takeoff", "next_takeoff_split",
                                      "excess_acceleration", "in_takeoff_window", "build_equations", "gap_scale",
                                      "mode_parameters"}),
    # the chatter rule's loop and tests (its tolerance constants are fine)
    "dynsys.model.chatter": frozenset({"follow_hops", "hops_core", "jump_core", "chatter_jump", "accumulation_time",
                                       "acceleration_range", "vacuum_acceleration", "hop", "contact_acceleration"}),
}
"""Module -> names an analysis layer may not use from it (None: the whole module)."""


def flight_helper_uses(path: pathlib.Path) -> list[str]:
    """Uses of :data:`FLIGHT_HELPERS` in a file: ``from m import name``, ``import m`` and ``m.name``."""
    name = module_name(path)
    package = name if is_package(path) else name.rpartition(".")[0]
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    bad, aliases = [], {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            mod = _from_module(node, package)
            for a in node.names:
                sub = f"{mod}.{a.name}"
                if sub in FLIGHT_HELPERS:  # from dynsys.step import flight
                    if FLIGHT_HELPERS[sub] is None:
                        bad.append(f"line {node.lineno}: {sub}")
                    aliases[a.asname or a.name] = sub
                elif mod in FLIGHT_HELPERS:
                    forbidden = FLIGHT_HELPERS[mod]
                    if forbidden is None or a.name in forbidden or a.name == "*":
                        bad.append(f"line {node.lineno}: {mod}.{a.name}")
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name in FLIGHT_HELPERS:
                    if FLIGHT_HELPERS[a.name] is None:
                        bad.append(f"line {node.lineno}: {a.name}")
                    aliases[a.asname or a.name] = a.name
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases:
            forbidden = FLIGHT_HELPERS[aliases[node.value.id]]
            if forbidden is not None and node.attr in forbidden:
                bad.append(f"line {node.lineno}: {aliases[node.value.id]}.{node.attr}")
    return bad


@pytest.mark.parametrize("path", [p for p in MODULES if p != PACKAGE / "__init__.py"
                                  and module_name(p).split(".")[1] in ANALYSIS_LAYERS], ids=lambda p: module_name(p))
def test_analysis_layers_use_no_flight_helpers(path):
    bad = flight_helper_uses(path)
    assert not bad, (f"{module_name(path)} flies, lands or applies the impact law itself (take it from an engine "
                     f"or the step layer's cores): " + "; ".join(bad))


def test_the_flight_helper_check_can_fail(tmp_path, monkeypatch):
    # the three ways an analysis module could reach a flight helper are all caught
    pkg = tmp_path / "dynsys"
    (pkg / "orbits").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "orbits" / "__init__.py").write_text("")
    src = pkg / "orbits" / "m.py"
    src.write_text("from dynsys.model.hybrid import TWO_PI, departs_immediately\n"
                   "from dynsys.model import hybrid as model\n"
                   "from dynsys.step import flight\n"
                   "x = model.next_takeoff_split\n"
                   "y = model.reduce_phase\n")
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", pkg)
    found = flight_helper_uses(src)
    assert found == ["line 1: dynsys.model.hybrid.departs_immediately", "line 3: dynsys.step.flight",
                     "line 4: dynsys.model.hybrid.next_takeoff_split"]


# -----------------------------------------------------------------------------
# no import circles (issue 25 point 7): inside a layer too, lazy imports included
# -----------------------------------------------------------------------------


def import_graph(package=None):
    """Module -> the dynsys modules it imports (every import in the file, at any depth)."""
    import networkx as nx

    G = nx.DiGraph()
    for path in sorted(p for p in (package or PACKAGE).rglob("*.py") if "__pycache__" not in p.parts):
        me = module_name(path)
        G.add_node(me)
        for _line, mod in imports_of(path):
            if mod != me:
                G.add_edge(me, mod)
    return G


def test_no_import_circles():
    import networkx as nx

    G = import_graph()
    circles = sorted(nx.simple_cycles(G), key=len)
    assert not circles, "import circles (a lazy import counts: it is still a dependency): " + "; ".join(
        " -> ".join(c) for c in circles[:10])


def test_the_circle_check_sees_a_lazy_circle(tmp_path, monkeypatch):
    import networkx as nx

    pkg = tmp_path / "dynsys"
    (pkg / "explore").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "explore" / "__init__.py").write_text("")
    (pkg / "explore" / "a.py").write_text("from dynsys.explore import b\n")
    (pkg / "explore" / "b.py").write_text("def f():\n    from dynsys.explore.a import x\n")
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", pkg)
    cycles = list(nx.simple_cycles(import_graph(pkg)))
    assert sorted(map(sorted, cycles)) == [["dynsys.explore.a", "dynsys.explore.b"]]
