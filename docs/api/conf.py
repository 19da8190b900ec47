"""Sphinx configuration of the dynsys API reference (built from the numpydoc docstrings).

Build (CI does this through ``tests/test_docs.py``; warnings are errors and every
cross-reference must resolve)::

    python -m sphinx -b html -W --keep-going -n docs/api <out-dir>

The module pages are generated here, at build time, from the package tree
(``generated/``, not committed), so that every public module is documented and a
new module needs no edit of this folder: one page per module whose dotted path
has no component starting with ``_``, ordered by layer (see ``tests/test_layers.py``).
"""

from __future__ import annotations

import importlib
import inspect
import pathlib
import re
import sys

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent.parent
sys.path.insert(0, str(ROOT))

import dynsys  # noqa: E402

project = "dynsys"
author = "dynsys authors"
release = version = dynsys.__version__
copyright = "2026, dynsys authors"

extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.mathjax"]
exclude_patterns = ["_build"]
html_theme = "alabaster"
html_static_path: list[str] = []

# numpydoc style only
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
napoleon_preprocess_types = True
napoleon_attr_annotations = True

# every public (no leading underscore) member defined in a module, documented or not in
# its __all__: docstrings refer to constants and helper classes that __all__ leaves out
autodoc_default_options = {"members": True, "show-inheritance": True, "member-order": "bysource",
                           "ignore-module-all": True}
autodoc_typehints = "description"
autodoc_typehints_format = "short"
autodoc_member_order = "bysource"
autodoc_preserve_defaults = True

nitpicky = True
# Only types of third-party libraries (and Python's typing vocabulary) that have no page
# here: no intersphinx, because CI builds offline.  Every dynsys name must resolve.
_THIRD_PARTY = [
    "numpy.ndarray", "ndarray", "np.ndarray", "numpy.dtype", "numpy.random.Generator",
    "numpy.typing.ArrayLike", "array_like", "array-like", "ArrayLike",
    "networkx.DiGraph", "nx.DiGraph", "DiGraph",
    "matplotlib.figure.Figure", "Figure",
    "heyoka.taylor_adaptive", "heyoka.expression", "hy.expression", "heyoka.cfunc",
    "concurrent.futures.Executor", "Executor", "Future",
    "xarray.Dataset", "xarray.DataArray", "zarr.Group",
    "mpmath.mpf",
    "tqdm.tqdm",
]
_PYTHON = [
    "float", "int", "str", "bool", "complex", "dict", "list", "tuple", "set", "bytes", "object",
    "None", "callable", "Callable", "Sequence", "Iterable", "Iterator", "Mapping", "Any", "Protocol",
    "os.PathLike", "PathLike", "pathlib.Path", "Path", "enum.Enum", "enum.StrEnum", "StrEnum",
    "RuntimeError", "ValueError", "Exception", "KeyboardInterrupt", "optional", "default", "type",
    "typing.Protocol", "collections.Counter", "concurrent.futures.Future", "True", "False",
    "enum.IntEnum", "IntEnum", "dataclasses.dataclass", "argparse.ArgumentParser", "argparse.Namespace",
]
nitpick_ignore = [(role, name) for name in _THIRD_PARTY + _PYTHON
                  for role in ("py:class", "py:obj", "py:data", "py:func", "py:meth", "py:exc", "py:mod")]
# numpydoc's type vocabulary, which napoleon turns into references although it names no
# object: array shapes ("ndarray, shape (n_gamma, n_impacts)"), numpy dtypes, and the
# generic words of the numpydoc guide ("sequence of float", "callable", "path-like").
nitpick_ignore_regex = [
    (r"py:class", r"\(?shape \(.*|.*\)|\(.*"),
    (r"py:class", r"(numpy\.)?(u?int(8|16|32|64)|float(32|64)|complex(64|128)|bool_?)"),
    (r"py:class", r"(sequence|iterable|mapping|callable|path-like|file-like|scalar|array|tuples?|"
                  r"lists?|dicts?|floats?|ints?|strings?|pairs?|arrays?|any)"),
    (r"py:class", r".*-style executor"),
]


# -----------------------------------------------------------------------------
# generated pages: one per public module, ordered by layer
# -----------------------------------------------------------------------------

LAYERS = ["config", "model", "step", "engines", "orbits", "physics", "layer", "explore", "cli"]
"""Subpackages (and ``cli``) in layer order, lowest first (``tests/test_layers.py``)."""


DOCUMENTED_PRIVATE = {"dynsys._limits", "dynsys._io", "dynsys._interrupt", "dynsys._budget"}
"""Private modules whose contents are part of the documented contract (docs/limits.md):
the limits every entry point enforces, atomic writes and the folder lock, interrupts."""


def public_modules() -> list[str]:
    """Every module and subpackage whose path has no private component, plus the private
    modules that define a name of ``dynsys.__all__`` (e.g. ``ParameterError``)."""
    pkg = ROOT / "dynsys"
    defining = {getattr(getattr(dynsys, n), "__module__", None) for n in dynsys.__all__}
    out = []
    for p in sorted(pkg.rglob("*.py")):
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        name = ".".join(parts)
        if len(parts) < 2 or "__pycache__" in parts or parts[-1] == "__main__":
            continue
        if any(x.startswith("_") for x in parts) and name not in defining and name not in DOCUMENTED_PRIVATE:
            continue
        out.append(name)
    rank = {name: i for i, name in enumerate(LAYERS)}
    return sorted(out, key=lambda m: (rank.get(m.split(".")[1], -1 if m.split(".")[1].startswith("_") else len(LAYERS)), m))


def _title(text: str, ch: str = "=") -> str:
    return f"{text}\n{ch * len(text)}\n"


def _public_table() -> str:
    """The names of ``dynsys.__all__``: the name, where it is documented, its summary line."""
    rows = []
    for name in dynsys.__all__:
        obj = getattr(dynsys, name)
        mod = getattr(obj, "__module__", None) if (inspect.isclass(obj) or inspect.isfunction(obj)) else None
        if mod:
            kind = "class" if inspect.isclass(obj) else "func"
            ref = f":py:{kind}:`{mod}.{obj.__qualname__}`"
            doc = (inspect.getdoc(obj) or "").strip().split("\n\n")[0].replace("\n", " ")
            # roles in a summary are relative to the object's module: here, plain literals
            doc = re.sub(r":[a-z:]+:`~?([^`]+)`", r"``\1``", doc)
        else:
            home = next((m for m in public_modules() if getattr(importlib.import_module(m), name, None) is obj
                         and name in vars(importlib.import_module(m))), None)
            ref = f":py:data:`{home}.{name}`" if home else ""
            doc = f"``{obj!r}``" if isinstance(obj, (int, float, str)) else ""
        rows.append(f"   * - ``{name}``\n     - {ref}\n     - {doc}")
    return (".. list-table::\n   :header-rows: 1\n   :widths: 20 35 45\n\n"
            "   * - name\n     - documented as\n     - summary\n" + "\n".join(rows) + "\n")


def _numpydoc_has_no_inline_attribute_types() -> None:
    """numpydoc writes no ``type: text`` first line in the docstring of a constant or a
    property, but napoleon reads one (e.g. "Air-drag laws: ..." becomes the type "Air-drag
    laws").  Keep the first line as description."""
    from sphinx.ext.napoleon.docstring import NumpyDocstring

    def _consume_inline_attribute(self):
        lines = [self._lines.next(), *self._dedent(self._consume_to_end())]
        return "", self.__class__(lines, self._config).lines()

    NumpyDocstring._consume_inline_attribute = _consume_inline_attribute


_numpydoc_has_no_inline_attribute_types()


def _resolve_dynsys_names(app, env, node, contnode):
    """Resolve a dynsys name written short or through a re-export (``Start``,
    ``dynsys.simulate``, ``RunResult``) to the one place it is documented.

    Only an unambiguous match inside the package is linked; anything else stays
    a warning (a broken reference fails the build)."""
    if node.get("refdomain") != "py":
        return None
    target = node["reftarget"].lstrip("~.")
    if target.startswith("dynsys."):
        obj = getattr(dynsys, target.split(".", 1)[1], None) if target.count(".") == 1 else None
        if obj is not None and getattr(obj, "__module__", None):
            target = f"{obj.__module__}.{obj.__qualname__}"
    domain = env.get_domain("py")

    def unique(t):
        c = [n for n in domain.objects if n.startswith("dynsys.") and (n == t or n.endswith("." + t))]
        return c[0] if len(c) == 1 else None

    full = unique(target)
    if full is None and "." in target:
        # an attribute without its own entry (an enum member, a classmethod without a
        # docstring): link to its class, but only if the attribute really exists
        owner, _, attr = target.rpartition(".")
        full_owner = unique(owner)
        if full_owner is None or not hasattr(_import_object(full_owner), attr):
            return None
        return domain.resolve_xref(env, node["refdoc"], app.builder, "obj", full_owner, node, contnode)
    if full is None:
        return None
    return domain.resolve_xref(env, node["refdoc"], app.builder, node["reftype"], full, node, contnode)


def _import_object(dotted: str):
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for p in parts[i:]:
            obj = getattr(obj, p, None)
        return obj
    return None


_LITERAL = re.compile(r"(``.+?``|`[^`]*`)")


def _escape_abs_bars(app, what, name, obj, options, lines):
    """The docstrings write absolute values as ``|λ|`` (plain text, readable in ``help()``);
    in reStructuredText ``|x|`` is a substitution.  Escape bars outside literals, literal
    blocks, grid tables and line blocks."""
    literal_indent = None
    for i, line in enumerate(lines):
        stripped = line.lstrip()
        indent = len(line) - len(stripped)
        if literal_indent is not None:
            if stripped and indent <= literal_indent:
                literal_indent = None
            else:
                continue
        if stripped.endswith("::"):
            literal_indent = indent
        grid_row = stripped.startswith("+") or (stripped.startswith("|") and stripped.rstrip().endswith("|"))
        if "|" not in line or grid_row or stripped.startswith("| "):  # grid table, line block
            continue
        parts = _LITERAL.split(line)
        lines[i] = "".join(p if k % 2 else p.replace("|", "\\|") for k, p in enumerate(parts))


def setup(app):
    app.connect("missing-reference", _resolve_dynsys_names)
    app.connect("autodoc-process-docstring", _escape_abs_bars)


def write_pages() -> None:
    gen = HERE / "generated"
    gen.mkdir(exist_ok=True)
    for old in gen.glob("*.rst"):
        old.unlink()
    mods = public_modules()
    for m in mods:
        try:
            importlib.import_module(m)
        except ModuleNotFoundError as exc:
            if (exc.name or "").split(".")[0] == "dynsys":
                raise  # a broken package import fails the build
            # a module of an optional extra whose dependency is not installed here
            (gen / f"{m}.rst").write_text(_title(f"``{m}``") + f"\nNot documented in this build: it needs the "
                                          f"optional package ``{exc.name}``, which is not installed.\n")
            continue
        (gen / f"{m}.rst").write_text(_title(f"``{m}``") + f"\n.. automodule:: {m}\n")
    toc = "\n".join(f"   generated/{m}" for m in mods)
    (gen / "modules.inc").write_text(f".. toctree::\n   :maxdepth: 1\n\n{toc}\n")
    (gen / "public.inc").write_text(_public_table())


write_pages()
