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
