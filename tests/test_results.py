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


# -----------------------------------------------------------------------------
# results as data and figures (issue 25 point 3): to_dict/from_dict inverses, save/load,
# to_xarray with CF attributes, plot(ax=) drawing into the Axes given and writing nothing
# -----------------------------------------------------------------------------


def fields_equal(a, b, path="x"):
    """Field-by-field equality written here, independently of dynsys.results.same: arrays by
    dtype, shape and value (NaN equal to NaN), floats NaN-aware, nested dataclasses recursed.
    Returns the path of the first difference, or ""."""
    import dataclasses
    import enum

    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        if type(a) is not type(b):
            return f"{path}: {type(a).__name__} vs {type(b).__name__}"
        for f in dataclasses.fields(a):
            if f.name == "solver":  # the engine instance: not data, never serialised
                continue
            got = fields_equal(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
            if got:
                return got
        return ""
    if isinstance(a, np.ndarray):
        if not isinstance(b, np.ndarray) or a.dtype != b.dtype or a.shape != b.shape:
            return f"{path}: {getattr(a, 'dtype', '?')}{getattr(a, 'shape', '')} vs " \
                   f"{getattr(b, 'dtype', type(b).__name__)}{getattr(b, 'shape', '')}"
        if a.dtype.kind in "fc":
            ok = np.array_equal(a, b, equal_nan=True)
        else:
            ok = np.array_equal(a, b)
        return "" if ok else f"{path}: values differ"
    if isinstance(a, enum.Enum):
        return "" if (type(a) is type(b) and a is b) else f"{path}: {a!r} vs {b!r}"
    if isinstance(a, float):
        same = (isinstance(b, float) and (a == b or (math.isnan(a) and math.isnan(b))))
        return "" if same else f"{path}: {a!r} vs {b!r}"
    if isinstance(a, (list, tuple)):
        if not isinstance(b, (list, tuple)) or len(a) != len(b):
            return f"{path}: lengths differ"
        for i, (x, y) in enumerate(zip(a, b)):
            got = fields_equal(x, y, f"{path}[{i}]")
            if got:
                return got
        return ""
    if isinstance(a, dict):
        if not isinstance(b, dict) or set(a) != set(b):
            return f"{path}: keys differ"
        for k in a:
            got = fields_equal(a[k], b[k], f"{path}[{k!r}]")
            if got:
                return got
        return ""
    return "" if (type(a) is type(b) or {type(a), type(b)} <= {int, float}) and a == b else f"{path}: {a!r} vs {b!r}"


def check_record(x, tmp_path, monkeypatch, *, kw=None):
    """The issue-25 acceptance points for one result ``x``."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    import dynsys

    monkeypatch.chdir(tmp_path)
    before = set(tmp_path.iterdir())
    cls = type(x)
    # to_dict / from_dict are inverses, directly and through JSON (NaN allowed)
    for d in (x.to_dict(), roundtrip(x.to_dict())):
        back = cls.from_dict(d)
        assert fields_equal(x, back) == "", fields_equal(x, back)
        assert back == x
    # save -> dynsys.load gives the object back (its type from the tag in the file)
    p = x.save(tmp_path / "saved")
    again = dynsys.load(p)
    if cls.__name__ == "SweepResult":  # an .npz sweep loads as a Dataset (as before), load_sweep as itself
        from dynsys.explore.sweeps import load_sweep, sweep_from_xarray

        assert type(again).__name__ == "Dataset"
        assert fields_equal(x, load_sweep(p)) == "" and sweep_from_xarray(again).equal(x)
    else:
        assert type(again) is cls and fields_equal(x, again) == ""
    os.remove(p)
    # to_xarray: CF attributes on every variable and coordinate; engine, effects, status as attributes
    ds = x.to_xarray()
    arrays = [ds[n] for n in list(ds.data_vars) + list(ds.coords)] if hasattr(ds, "data_vars") else \
        [ds] + [ds.coords[n] for n in ds.coords]
    for arr in arrays:
        assert "long_name" in arr.attrs or "standard_name" in arr.attrs, arr.name
    if "dynsys_type" in ds.attrs:
        assert ds.attrs["dynsys_type"].endswith(cls.__name__)
    if hasattr(x, "status"):
        assert ds.attrs["status"] == str(x.status.value)
    if getattr(x, "engine", ""):
        assert ds.attrs["engine"] == x.engine
    if getattr(x, "effects", None) is not None:
        assert "effects" in ds.attrs or "restitution" in ds.attrs
    # plot(): a new Figure/Axes; plot(ax=ax): drawn into ax; no file written anywhere
    drawn = x.plot(**(kw or {}))
    assert isinstance(drawn, (Axes, Figure))
    fig = Figure()
    ax = fig.subplots()
    n0 = len(ax.get_children())
    assert x.plot(ax=ax, **(kw or {})) is ax
    assert len(ax.get_children()) > n0
    assert set(tmp_path.iterdir()) == before
    return ax


import os  # noqa: E402


def test_a_changed_field_is_seen_by_the_comparison():
    # the comparison above can fail: one changed digit, one changed dtype
    run = simulate(2.0, n_impacts=4, engine="kernel")
    d = run.to_dict()
    d["impacts"]["phase"][2] += 1e-15
    assert fields_equal(run, type(run).from_dict(d)) != "" and type(run).from_dict(d) != run
    other = ImpactRecords.from_dict({**run.impacts.to_dict(), "cycle": [float(c) for c in run.impacts.cycle]})
    assert other == run.impacts  # dtypes are the documented ones whatever the JSON numbers look like
    assert fields_equal(run.impacts, ImpactRecords(*(getattr(run.impacts, f) for f in ImpactRecords.fields()[:-1]),
                                                   kind=run.impacts.kind + 0)) == ""


def test_run_results_round_trip_plot_and_label(tmp_path, monkeypatch):
    import dynsys

    dense = simulate(2.0, n_impacts=6, transient=20, dense=50, engine="kernel")
    ax = check_record(dense, tmp_path, monkeypatch)
    assert ax.get_ylabel() == "height (mm)" and len(ax.lines) >= 2  # the trajectory: plate and ball
    chatter = simulate(3.0, n_impacts=40, transient=100, engine="kernel", effects=dynsys.Effects(restitution=0.4))
    assert chatter.chatters  # dicts inside a tuple survive the round trip
    ax = check_record(chatter, tmp_path, monkeypatch)
    assert "relative velocity" in ax.get_ylabel()  # no trajectory: the impact plane
    ds = chatter.to_xarray()
    assert ds["phase"].attrs["units"] == "rad" and ds["v_rel"].attrs["units"] == "g/ω"
    assert ds.attrs["engine"] == "kernel" and json.loads(ds.attrs["effects"])["restitution"] == 0.4
    np.testing.assert_array_equal(ds["phase"].values, chatter.impacts.phase)
    check_record(chatter.impacts, tmp_path, monkeypatch)
    tr = dense.trajectory  # a part of the run: data and labelled, drawn by the run
    assert type(tr).from_dict(roundtrip(tr.to_dict())) == tr and tr.to_xarray()["gap"].attrs["units"] == "g/ω²"


def test_periodic_orbits_round_trip_and_draw_one_period(tmp_path, monkeypatch):
    import dynsys

    orb = find_orbit(5.5)
    check_record(orb, tmp_path, monkeypatch)
    # two periods drawn: the impacts are the orbit's, the ball's curve (a dense run of the
    # orbit's engine, not the orbit's own numbers) passes through them on the plate (height
    # Γ sin φ) and repeats itself one period later
    ax = orb.plot(periods=2)
    marks = [ln for ln in ax.lines if ln.get_linestyle() in ("None", "")]
    xm = np.concatenate([ln.get_xdata() for ln in marks])
    assert np.allclose(np.sort(np.mod(xm, 2 * math.pi)), np.sort(np.tile(orb.phases, 2)), atol=1e-12)
    ball = next(ln for ln in ax.lines if ln.get_label() == "ball")
    x, y = np.asarray(ball.get_xdata()), np.asarray(ball.get_ydata())
    span = 2 * math.pi * orb.period
    assert x[0] <= xm.min() and x[-1] >= xm.min() + 2 * span - 1e-9 and x[-1] - x[0] < 2 * span + 0.1
    assert np.allclose(np.interp(xm, x, y), orb.gamma * np.sin(xm), atol=0.02 * orb.gamma)
    first = x[x + span <= x[-1]]
    assert first.size > 50 and np.allclose(np.interp(first + span, x, y), np.interp(first, x, y),
                                           atol=1e-6 * np.ptp(y))
    for g, eff in ((3.0, dynsys.Effects(restitution=0.3)), (7.44, None)):  # a chatter; no orbit found
        o = find_orbit(g, effects=eff)
        check_record(o, tmp_path, monkeypatch)
    nc = find_orbit(7.44)
    assert not nc.converged and PeriodicOrbit.from_dict(roundtrip(nc.to_dict())).period == nc.period


def test_sweeps_round_trip_and_draw_the_orbit_diagram(tmp_path, monkeypatch):
    from dynsys.explore.sweeps import SweepResult, sweep

    sw = sweep(np.linspace(1.2, 4.5, 12), n_impacts=15, transient=50, workers=1, progress=False)
    ax = check_record(sw, tmp_path, monkeypatch)
    assert ax.get_xlim() == (sw.gamma.min(), sw.gamma.max())
    summary = sw.to_dict(arrays=False)
    assert "phase" not in summary and summary["engine"] == "kernel"
    with pytest.raises(Exception, match="summary"):
        SweepResult.from_dict(summary)


def test_cascade_tables_round_trip_and_draw(tmp_path, monkeypatch):
    from dynsys.orbits.bifurcation import BifurcationPoint, CascadeTable, Family

    pts = (BifurcationPoint(gamma=math.sqrt(math.pi ** 2 + 1), kind="loss-of-sticking", before="1T:S",
                            after="1T:I", landing=0, edge="tau_s"),
           BifurcationPoint(gamma=math.sqrt(math.pi ** 2 + 4), kind="period-doubling", before="1T:I",
                            after="2T:II", uncertainty=1e-13, relative_velocity=-1.5, phase=0.25))
    fams = (Family(signature="1T:S", gamma_lo=1.0, gamma_hi=pts[0].gamma, band=1),
            Family(signature="1T:I", gamma_lo=pts[0].gamma, gamma_hi=pts[1].gamma, band=1))
    table = CascadeTable(band=1, gamma_range=(1.0, 4.6), points=pts, families=fams, elapsed_s=0.0,
                         delta=({"delta": 4.5, "flips": (1.0, 2.0, 3.0), "periods": (1, 2, 4)},))
    ax = check_record(table, tmp_path, monkeypatch)
    assert len(ax.lines) >= 4  # two family bars, two points


def test_energy_reports_round_trip_and_draw(tmp_path, monkeypatch):
    from dynsys.physics.energy import energy_report

    for g in (4.0, 7.44):  # one period of an orbit; a time average (no orbit)
        rep = energy_report(g)
        ax = check_record(rep, tmp_path, monkeypatch)
        assert "J/grain" in ax.get_xlabel() + ax.get_ylabel()


# -----------------------------------------------------------------------------
# issue 25's acceptance, across every result type of point 3 (owners wire their own with
# dynsys.results; a type not wired yet is an expected failure naming its owner)
# -----------------------------------------------------------------------------

def _r05():
    from dynsys import Effects

    return Effects(restitution=0.5)


def _small_chart():
    from dynsys.explore.chart import chart

    return chart(restitution=(0.3, 0.6), max_period=1, boundary_points=2, seed_restitution=0.5, workers=1,
                 progress=False)


def _small_branch():
    from dynsys.orbits.continuation import continue_orbit

    return continue_orbit(find_orbit(2.0), to=(1.9, 3.0))


RESULT_TYPES = {
    # type: (module:Class, owner, factory, plot keywords)
    "RunResult": ("dynsys.model.records:RunResult", "results",
                  lambda: simulate(2.0, n_impacts=6, transient=20, dense=40, engine="kernel"), {}),
    "PeriodicOrbit": ("dynsys.orbits.returnmap:PeriodicOrbit", "results", lambda: find_orbit(5.5), {}),
    "SweepResult": ("dynsys.explore.sweeps:SweepResult", "results",
                    lambda: __import__("dynsys").sweep(np.linspace(1.2, 4.5, 8), n_impacts=10, transient=30,
                                                       workers=1, progress=False), {}),
    "CascadeTable": ("dynsys.orbits.bifurcation:CascadeTable", "results",
                     lambda: __import__("dynsys").cascade(1), {}),
    "Branch": ("dynsys.orbits.branch:Branch", "continuation", _small_branch, {}),
    "Chart": ("dynsys.explore.chart:Chart", "continuation", _small_chart, {}),
    "AttractorCensus": ("dynsys.orbits.census:AttractorCensus", "attractors",
                        lambda: __import__("dynsys").attractors(1.6, effects=_r05(), starts=6, n_steps=150, workers=1),
                        {}),
    "BasinImage": ("dynsys.explore.basins:BasinImage", "attractors",
                   lambda: __import__("dynsys").basins(1.6, effects=_r05(), resolution=(8, 8), n_steps=120, workers=1,
                                                       census_resolution=6, progress=False), {}),
    "HysteresisDiagram": ("dynsys.orbits.diagrams:HysteresisDiagram", "attractors",
                          lambda: __import__("dynsys.orbits.diagrams", fromlist=["x"]).hysteresis_diagram(
                              np.linspace(1.3, 1.6, 3), effects=_r05(), census_starts=4, transient=40, keep=15), {}),
    "LayerResult": ("dynsys.layer.records:LayerResult", "layer",
                    lambda: __import__("dynsys.layer", fromlist=["x"]).simulate(3.0, n_grains=3, e=0.9, cycles=5), {}),
}


def _wired(cls) -> str:
    """"" when the class speaks dynsys.results, else what it lacks."""
    missing = [m for m in ("to_dict", "from_dict", "to_xarray", "plot", "save") if not hasattr(cls, m)]
    if not getattr(cls, "_figure", ""):
        missing.append("_figure")
    return ", ".join(missing)


@pytest.mark.parametrize("name", list(RESULT_TYPES))
def test_every_result_type_plots_labels_and_round_trips(name, tmp_path, monkeypatch):
    import importlib

    path, owner, make, kw = RESULT_TYPES[name]
    mod, _, attr = path.partition(":")
    cls = getattr(importlib.import_module(mod), attr)
    lacks = _wired(cls)
    if name == "CascadeTable" and not lacks:  # its branches reload as Branches
        from dynsys.orbits.branch import Branch

        lacks = _wired(Branch) and f"Branch (of its branches): {_wired(Branch)}"
        owner = "continuation"
    if lacks:
        pytest.xfail(f"{name} does not speak dynsys.results yet (lacks {lacks}): the {owner} helper wires it")
    x = make()
    assert type(x) is cls
    check_record(x, tmp_path, monkeypatch, kw=kw)


def test_a_reloaded_branch_continues_as_the_original(tmp_path):
    from dynsys.orbits.branch import Branch
    from dynsys.orbits.continuation import continue_orbit

    if _wired(Branch):
        pytest.xfail(f"Branch does not speak dynsys.results yet (lacks {_wired(Branch)}): the continuation helper")
    br = _small_branch()
    back = Branch.from_dict(roundtrip(br.to_dict()))
    assert back == br and back.solver is None
    try:
        a = continue_orbit(br, to=(1.8, 3.2))
    except Exception as exc:  # continue_orbit takes an orbit; a branch's end is the continuation helper's API
        pytest.xfail(f"continue_orbit does not take a Branch yet ({type(exc).__name__}: {exc})")
    b = continue_orbit(back, to=(1.8, 3.2))
    for f in ("values", "phase", "relative_velocity", "stable"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    assert [(s.kind, s.parameter) for s in a.special_points] == [(s.kind, s.parameter) for s in b.special_points]
