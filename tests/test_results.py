"""The one result vocabulary: Status, to_dict() on every result, reprs that summarise arrays (issue 10)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dynsys.engines.engine import simulate
from dynsys.model.records import ImpactRecords, Status, json_ready, summarize_array
from dynsys.orbits.returnmap import PeriodicOrbit, find_orbit


def roundtrip(d):
    """``d`` through strict JSON (NaN allowed as the CLI's emit_json nulls it)."""
    return json.loads(json.dumps(d, allow_nan=True))


# -----------------------------------------------------------------------------
# Status
# -----------------------------------------------------------------------------


def test_status_values_are_the_saved_strings():
    # the string values are what JSON output and saved sweeps contain: renaming one breaks files
    assert {s.value for s in Status} == {"completed", "time-limit", "failed", "converged", "marginal",
                                         "not-converged", "newton-failed", "run-failed", "partial",
                                         "interrupted", "running", "collapsed", "not-periodic"}
    for s in Status:
        assert s == s.value and f"{s}" == s.value and json.dumps(s) == json.dumps(s.value)
        assert Status(s.value) is s
        assert isinstance(s.message, str) and len(s.message) > 10
    assert [s for s in Status if s.ok] == [Status.COMPLETED, Status.CONVERGED, Status.MARGINAL]


def test_status_one_spelling_and_old_spellings_still_load():
    import re

    for s in Status:  # lower case, words joined by hyphens
        assert re.fullmatch(r"[a-z]+(-[a-z]+)*", s.value), s.value
    # saved before issue 21: the underscore spelling, and cascade tables' "ok"
    assert Status("time_limit") is Status.TIME_LIMIT and Status("TIME_LIMIT") is Status.TIME_LIMIT
    assert Status("not_converged") is Status.NOT_CONVERGED
    assert Status("ok") is Status.COMPLETED
    with pytest.raises(ValueError):
        Status("finished")


def test_exit_codes_follow_the_status():
    assert {s.exit_code for s in Status if s.ok} == {0}
    assert Status.TIME_LIMIT.exit_code == 3 and Status.INTERRUPTED.exit_code == 130
    assert all(s.exit_code == 1 for s in Status if not s.ok and s not in (Status.TIME_LIMIT, Status.INTERRUPTED))


def test_runs_orbits_and_sweeps_share_status():
    from dynsys.explore.sweeps import gamma_grid, sweep

    run = simulate(4.0, n_impacts=4)
    orb = find_orbit(4.0)
    sw = sweep(gamma_grid(2.0, 2.5, 3), n_impacts=4, transient=0, workers=1)
    assert type(run.status) is type(orb.status) is type(sw.status) is Status
    assert (run.status, orb.status, sw.status) == (Status.COMPLETED, Status.CONVERGED, Status.COMPLETED)
    # a string (an old file, or a caller) becomes the member; an unknown one is refused by name
    assert PeriodicOrbit(gamma=2.0, converged=False, status="not-converged").status is Status.NOT_CONVERGED
    from dynsys._validate import ParameterError

    with pytest.raises(ParameterError, match="status"):
        PeriodicOrbit(gamma=2.0, converged=False, status="no-idea")


# -----------------------------------------------------------------------------
# to_dict
# -----------------------------------------------------------------------------


def test_run_to_dict_holds_the_records():
    run = simulate(4.0, n_impacts=6)
    d = roundtrip(run.to_dict())
    assert d["status"] == "completed" and d["gamma"] == 4.0 and d["engine"] == run.engine
    assert set(d["impacts"]) == set(ImpactRecords.fields())
    for f in ImpactRecords.fields():
        want = list(run.impacts.letters) if f == "kind" else getattr(run.impacts, f)
        np.testing.assert_array_equal(np.asarray(d["impacts"][f]), want)
    assert "".join(d["impacts"]["kind"]) == "".join("S" if s else "I" for s in run.impacts.stuck)
    assert d["trajectory"] is None


def test_orbit_to_dict_keeps_every_digit():
    orb = find_orbit(2.0)
    d = roundtrip(orb.to_dict())
    assert d["signature"] == orb.signature and d["case"] == orb.case == "I"
    assert d["phases"] == orb.phases.tolist() and d["status"] == "converged"
    assert all(type(x) is float for x in d["multipliers"])


def test_every_result_has_to_dict():
    from dynsys.orbits.bifurcation import BifurcationPoint, CascadeTable
    from dynsys.physics.energy import energy_report

    pt = BifurcationPoint(gamma=math.sqrt(math.pi ** 2 + 1), kind="loss-of-sticking", before="1T:S", after="1T:I")
    table = CascadeTable(band=1, gamma_range=(1.0, 4.6), points=(pt,), families=())
    rep = energy_report(4.0)
    for obj in (simulate(2.0, n_impacts=2), simulate(2.0, n_impacts=2).impacts, find_orbit(2.0),
                find_orbit(2.0).classification, pt, table, rep):
        d = obj.to_dict()
        assert isinstance(d, dict) and d
        roundtrip(d)  # plain types only
    assert roundtrip(table.to_dict())["points"][0]["gamma"] == pt.gamma


def test_json_ready():
    assert json_ready({"a": np.arange(3), "b": Status.PARTIAL, "c": np.float64(0.5), "z": 1 + 2j,
                       "t": (np.int64(2),)}) == {"a": [0, 1, 2], "b": "partial", "c": 0.5, "z": [1.0, 2.0],
                                                "t": [2]}


# -----------------------------------------------------------------------------
# reprs
# -----------------------------------------------------------------------------


def test_reprs_summarise_arrays():
    from dynsys.explore.sweeps import gamma_grid, sweep

    short, long = simulate(4.0, n_impacts=10), simulate(4.0, n_impacts=2000)
    # the repr's size does not grow with the number of impacts (never every array)
    assert abs(len(repr(long)) - len(repr(short))) < 20
    assert "2000 impacts" in repr(long) and "float64[2000]" in repr(long.impacts)
    sw = sweep(gamma_grid(2.0, 2.5, 40), n_impacts=50, transient=0, workers=1)
    r = repr(sw)
    assert len(r) < 400 and "40 Γ" in r and "float64[40, 50]" in r
    assert repr(ImpactRecords.empty()) == "ImpactRecords(0 impacts)"


def test_summarize_array():
    assert summarize_array(np.array([1.0, 2.0])) == "float64[2] [1, 2]"
    assert summarize_array(np.arange(10.0)) == "float64[10] [0, 1, 2, …, 9]"
    assert summarize_array(np.array([[1.0, np.nan], [3.0, 4.0]])) == "float64[2, 2] in [1, 4], 1 NaN"
    assert summarize_array(np.array([True, False, True])) == "bool[3] 2 True"


def test_progress_policy_terminal_notebook_or_forced(monkeypatch):
    """Long calls draw a bar when a terminal or a notebook kernel watches, never otherwise (issue 10)."""
    import io
    import sys

    from dynsys._progress import progress_bar, want_progress
    from dynsys.orbits.bifurcation import cascade

    monkeypatch.setattr(sys, "stderr", io.StringIO())
    monkeypatch.delitem(sys.modules, "ipykernel", raising=False)
    assert not want_progress(None) and want_progress(True) and not want_progress(False)
    monkeypatch.setitem(sys.modules, "ipykernel", object())
    assert want_progress(None)
    assert progress_bar(False, total=3, desc="x", unit="Γ") is None
    tab = cascade(1, progress=True)  # the bar goes to stderr and reaches the end of the scan
    assert "cascade band 1 (kernel)" in sys.stderr.getvalue() and "100%" in sys.stderr.getvalue()
    assert tab.status == "completed"
