"""The input fuzz harness (studies/fuzz.py, issue 21) on a sample: it must find nothing.

Every case is a child process (a command line, or one public API call) with random
valid-looking and invalid inputs; a case fails on a traceback, more than 10 s or
1 GB, a half-written file or left-over lock, a process left behind, a refusal that
is not one line naming its argument, or a status outside ``dynsys.Status``.  The
default suite runs the first cases of the acceptance seed; ``-m slow`` runs more.
The acceptance run (2000 + 2000 cases) is in docs/fuzz.md.
"""

from __future__ import annotations

import importlib.util
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _harness():
    spec = importlib.util.spec_from_file_location("dynsys_fuzz_study", ROOT / "studies" / "fuzz.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _check(n_cli, n_api, seed):
    fz = _harness()
    results = fz.run(n_cli, n_api, seed=seed, workers=2, progress=False)
    assert len(results) == n_cli + n_api
    failed = [f"{r['kind']} #{r['i']}: {r['failures']}\n    {r['repro']}" for r in results if r["failures"]]
    assert not failed, "\n".join(failed)
    # the sample exercises both sides: refusals and results that ran
    outcomes = {r["outcome"] for r in results}
    assert "refused" in outcomes and "ok" in outcomes, outcomes


def test_fuzz_sample_finds_nothing():
    _check(16, 16, seed=21)


@pytest.mark.slow
def test_fuzz_larger_sample_finds_nothing():
    _check(200, 200, seed=22)


def test_the_harness_can_fail(tmp_path):
    """Its judge flags a traceback, a slow or fat run, a temporary left and a multi-line refusal."""
    fz = _harness()
    (tmp_path / ".dynsys-tmp-1-2-x.png").write_bytes(b"\x89PNG")
    (tmp_path / "a.json").write_text("{not json")
    res = {"exit": 1, "wall_s": 12.0, "maxrss": 2e9, "stdout": "", "killed": False, "orphan": True,
           "stderr": "Traceback (most recent call last):\n  File x\nValueError: boom\n"}
    bad = fz.judge({"argv": ["simulate", "--gamma", "4"]}, res, str(tmp_path))
    kinds = {b.split(":")[0].split(" (")[0] for b in bad}
    assert {"traceback", "slow", "memory", "orphan", "half-written"} <= kinds, bad
    res = {"exit": 2, "wall_s": 0.5, "maxrss": 5e7, "stdout": "", "killed": False, "orphan": False,
           "stderr": "usage: dynsys simulate [-h]\ndynsys simulate: error: argument --gamma: required\n"}
    assert any(b.startswith("not-one-line") for b in fz.judge({"argv": ["simulate"]}, res, str(tmp_path / "none")))
