"""The install a new machine runs (issue 25): supported Pythons, and CI's one-line verdict when a
dependency breaks ``pip install -e .`` (the fresh installs themselves run in ``.ci/fresh_install.py``,
from ``.ci/run``)."""
from __future__ import annotations

import importlib.util
import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _fresh_install():
    spec = importlib.util.spec_from_file_location("fresh_install", ROOT / ".ci" / "fresh_install.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_a_failed_source_build_is_named_in_one_line():
    # the real failure of heyoka 7.15.0 on CPython 3.11 (no wheel; CMake cannot find fmt)
    log = (ROOT / "tests" / "data" / "pip_install_heyoka_cp311.log").read_text()
    line = _fresh_install().culprit(log)
    assert line.startswith("heyoka:") and "source" in line and "\n" not in line


def test_resolution_failures_are_named():
    fi = _fresh_install()
    log = ("ERROR: Could not find a version that satisfies the requirement numba>=99 (from dynsys) "
           "(from versions: 0.60.0)\nERROR: No matching distribution found for numba>=99\n")
    assert fi.culprit(log).startswith("numba")
    assert fi.culprit("something else went wrong") == "pip failed (see the log)"


def test_supported_versions_agree_with_requires_python():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    versions = _fresh_install().supported_versions()
    lowest = re.fullmatch(r">=\s*(3\.\d+)", meta["requires-python"].strip()).group(1)
    assert versions[0] == lowest
    assert "3.13" in versions  # the newest CPython this machine (and heyoka's wheels) have


def test_ci_runs_the_fresh_install_before_the_tests():
    run = (ROOT / ".ci" / "run").read_text()
    assert "fresh_install.py" in run
    assert run.index("fresh_install.py") < run.index("pytest")


def test_ci_runs_the_readmes_test_command_exactly():
    """The brief: `.ci/run` runs that same test command (the README's second set-up command)."""
    import re
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    setup = readme.split("## Set-up on a fresh machine", 1)[1].split("\n## ", 1)[0]
    command = re.findall(r"```bash\n(.*?)```", setup, flags=re.S)[1].strip()
    lines = [ln.strip() for ln in (ROOT / ".ci" / "run").read_text().splitlines()
             if ln.strip() and not ln.lstrip().startswith("#")]
    assert lines[-1] == command
