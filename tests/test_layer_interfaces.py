"""Interfaces of the layer (issue 19): the record, the command line, sweeps and the scene output."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import dynsys
from dynsys.cli import main
from dynsys.layer import LayerResult, simulate
from dynsys.model.records import Status


@pytest.fixture(scope="module")
def run():
    from dynsys.layer.engine import compile_column

    compile_column()
    return simulate(3.2, n_grains=20, e=0.9, restitution=0.5, spread=0.01, cycles=30, transient_cycles=10,
                    samples_per_cycle=16, profile_bins=4)


def test_record_shapes_units_and_views(run):
    s = run.summary()
    assert run.engine == "column" and run.ok and s["status"] == "completed"
    assert run.sample_time.size == 30 * 16 and run.plate_work.size == 30
    assert run.temperature_phase.size == 16 and run.temperature_profile.size == 4
    assert run.collision_start.size == run.collision_phase.size > 0
    # SI through the Drive and Grains the record carries (the only conversions)
    d, gr = run.drive, run.grains
    assert run.power_input_W() == pytest.approx(run.power_input() * gr.m * d.velocity_scale_m_s ** 2 * d.omega,
                                                rel=1e-15)
    assert run.temperature_J() == pytest.approx(run.temperature_mean() * gr.m * d.velocity_scale_m_s ** 2, rel=1e-15)
    # the time course and the profile average to the mean temperature (equal counts per bin)
    assert np.mean(run.temperature_phase) == pytest.approx(run.temperature_mean(), rel=1e-12)
    assert np.mean(run.temperature_profile) == pytest.approx(run.temperature_mean(), rel=1e-12)
    # plate momentum per cycle: impulses plus riding; the layer's weight over a cycle is 2π
    # (g/ω per grain), which the plate must supply on average
    assert np.mean(run.plate_momentum) == pytest.approx(2.0 * math.pi, rel=0.05)
    text = json.dumps(run.to_dict(), allow_nan=True)
    assert '"engine": "column"' in text
    ds = run.to_xarray()  # CF: SI units as UDUNITS strings
    assert ds.temperature.attrs["units"] == "J" and ds.sizes["sample"] == 480 and ds.attrs["engine"] == "column"
    assert ds.attrs["Conventions"] == "CF-1.8" and ds.time.attrs["units"] == "s"
    assert ds.com_height.attrs["units"] == "m" and ds.com_velocity.attrs["units"] == "m s-1"
    np.testing.assert_allclose(ds.temperature.values, run.temperature * gr.m * d.velocity_scale_m_s ** 2, rtol=1e-15)
    np.testing.assert_allclose(ds.time.values, run.sample_time / d.omega, rtol=1e-15)
    dl = run.to_xarray(units="dimensionless")
    assert dl.temperature.attrs["units"] == "1" and dl.temperature.attrs["scale"] == "(g/ω)²"
    assert np.array_equal(dl.temperature.values, run.temperature)
    assert "LayerResult(engine='column'" in repr(run) and len(repr(run)) < 600


def test_to_dict_and_from_dict_are_inverses_field_by_field(run):
    import dataclasses

    back = LayerResult.from_dict(json.loads(json.dumps(run.to_dict(), allow_nan=True)))
    for f in dataclasses.fields(LayerResult):
        a, b = getattr(run, f.name), getattr(back, f.name)
        if isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True), f.name
        elif f.name == "config":
            assert json.dumps(a, default=str, sort_keys=True) == json.dumps(b, default=str, sort_keys=True)
        else:
            assert a == b, f.name
    assert back.summary()["power_input"] == run.summary()["power_input"]
    with pytest.raises(dynsys.ParameterError, match="arrays=True"):
        LayerResult.from_dict(run.to_dict(arrays=False))


def test_plot_draws_on_the_given_axes_and_returns_them(run, tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    monkeypatch.chdir(tmp_path)
    fig = Figure()
    ax = fig.subplots()
    assert run.plot(ax, color="C3") is ax
    line = ax.lines[-1]
    assert line.get_color() == "C3"
    assert np.array_equal(line.get_ydata(), run.com_height)
    assert np.allclose(line.get_xdata(), run.sample_time / (2 * math.pi))
    assert run.plot(ax, quantity="plate_work") is ax
    assert np.array_equal(ax.lines[-1].get_ydata(), run.plate_work)
    with pytest.raises(dynsys.ParameterError, match="quantity"):
        run.plot(ax, quantity="nonsense")
    own = run.plot()  # a new figure's Axes, and no file written
    assert isinstance(own, Axes) and own is not ax and np.array_equal(own.lines[-1].get_ydata(), run.com_height)
    assert list(tmp_path.iterdir()) == []


def test_record_speaks_dynsys_results(run, tmp_path):
    """to_dict/from_dict inverse field by field (directly, through JSON, and through the CLI's JSON that
    writes NaN as null), save -> dynsys.load, and to_xarray's CF attributes with engine, status, effects."""
    d = run.to_dict()
    for got in (LayerResult.from_dict(d), LayerResult.from_dict(json.loads(json.dumps(d))),
                LayerResult.from_dict(json.loads(json.dumps(d).replace("NaN", "null")))):
        assert got == run
        for f in dataclasses.fields(run):
            a, b = getattr(run, f.name), getattr(got, f.name)
            if isinstance(a, np.ndarray):
                assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=True), f.name
            else:
                assert type(a) is type(b) and (a == b or a != a), f.name
    changed = dict(d, arrays=dict(d["arrays"], com_height=[x + 1e-12 for x in d["arrays"]["com_height"]]))
    assert LayerResult.from_dict(changed) != run  # the comparison sees one changed array
    p = run.save(tmp_path / "layer")
    back = dynsys.load(p)
    assert type(back) is LayerResult and back == run
    ds = run.to_xarray()
    for name in list(ds.data_vars) + list(ds.coords):
        assert "long_name" in ds[name].attrs and "units" in ds[name].attrs, name
    assert ds.attrs["engine"] == run.engine == "column" and ds.attrs["status"] == "completed"
    assert ds.attrs["dynsys_type"].endswith("LayerResult")
    eff = json.loads(ds.attrs["effects"])
    assert eff["e"] == run.e and eff["restitution"] == run.config["restitution"]
    assert ds["com_height"].attrs["units"] == "m"


def test_record_is_engine_neutral():
    # what an engine without per-grain gaps (LAMMPS) fills: the optional arrays become NaN
    r = LayerResult(engine="lammps", config={"gamma": 3.0, "n_grains": 5, "e": 0.9}, drive=dynsys.Drive(gamma=3.0),
                    grains=dynsys.Grains(e=0.9, lam=1e-6, m=1e-7), status="completed",
                    sample_time=np.arange(3.0), com_height=np.ones(3), com_velocity=np.zeros(3),
                    temperature=np.ones(3), kinetic=np.ones(3))
    assert np.all(np.isnan(r.mean_gap)) and r.mean_gap.size == 3
    with pytest.raises(dynsys.ParameterError, match="engine"):
        LayerResult(engine="other", config={}, drive=None, grains=None, status="completed")
    with pytest.raises(dynsys.ParameterError):
        LayerResult(engine="column", config={}, drive=None, grains=None, status="completed",
                    sample_time=np.arange(3.0), com_height=np.ones(2))


def test_cli_layer_json(capsys):
    assert main(["layer", "--gamma", "3", "--grains", "100", "--e", "0.95", "--cycles", "20", "--transient-cycles", "5",
                 "--json", "--ball"]) == 0
    d = json.loads(capsys.readouterr().out)
    s = d["summary"]
    assert s["engine"] == "column" and s["n_grains"] == 100 and s["status"] == "completed"
    # a column started nearly in contact condenses: its P is the ball's (docs/layer.md)
    assert s["power_input_W"] == pytest.approx(d["ball"]["power_W"], rel=1e-9)
    assert d["config"]["contact_time_s"] == 1e-5 and d["units"]["velocity"] == "g/ω"


@pytest.mark.parametrize("args, flag", [
    (["--grains", "0", "--e", "0.9"], "--grains"), (["--grains", "10", "--e", "2"], "--e"),
    (["--grains", "10", "--e", "0.9", "--lam", "-1"], "--lam"),
    (["--grains", "10", "--e", "0.9", "--contact-time", "-1"], "--contact-time"),
])
def test_cli_bad_input_is_one_line(args, flag, capsys):
    assert main(["layer", "--gamma", "3", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and flag in err


def test_layer_sweep_is_chunked_resumable_and_executor_independent(tmp_path):
    kw = dict(n_grains=(1, 8), e=(0.5, 0.9), seeds=2, cycles=12, transient_cycles=4, spread=0.02, restitution=0.5,
              progress=False)
    g = [2.0, 3.3, 4.6]
    local = dynsys.layer_sweep(g, workers=1, **kw)
    pooled = dynsys.layer_sweep(g, workers=2, store=tmp_path / "s", **kw)
    assert local.status == Status.COMPLETED and local.scalars.shape[:4] == (3, 2, 2, 2)
    names = [k for k in ("power_input", "temperature", "period", "n_collisions")]
    for k in names:
        assert np.array_equal(local.get(k), pooled.get(k), equal_nan=True), k
    again = dynsys.layer_sweep(g, workers=1, store=tmp_path / "s", resume=True, **kw)
    assert "resumed" in again.message and np.array_equal(again.get("power_input"), local.get("power_input"))
    with pytest.raises(dynsys.ParameterError, match="store"):
        dynsys.layer_sweep(g, workers=1, store=tmp_path / "s", **kw)  # never overwritten
    ds = local.to_xarray()
    assert ds.power_input.dims == ("gamma", "n_grains", "e", "seed")
    # one grain has no motion about its centre of mass, and its runs do not depend on e
    assert np.all(local.get("temperature")[:, 0] == 0.0)
    assert np.array_equal(local.get("power_input")[:, 0, 0], local.get("power_input")[:, 0, 1])


def test_scene_layer_output_and_report(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text('title = "layer"\n[gamma]\nmin = 2.0\nmax = 4.0\nresolution = 3\n'
                     '[outputs.layer]\nn_grains = [1, 6]\ne = [0.9]\ncycles = 10\ntransient_cycles = 4\n'
                     'restitution = 0.5\nspread_m_s = 0.001\n')
    rep = dynsys.run_scene(str(scene), str(tmp_path / "out"), workers=1, progress=False)
    assert rep.ok, rep.failures
    names = {p.split("/")[-1] for p, _ in rep.files}
    assert {"layer.png", "layer.csv"} <= names
    rows = (tmp_path / "out" / "layer.csv").read_text().splitlines()
    assert len(rows) == 1 + 3 * 2 and rows[0].startswith("gamma,n_grains,e,seed,status,power_input")
    html = (tmp_path / "out" / "report.html").read_text()
    assert "The layer itself" in html and "layer runs over 3 Γ" in html
    assert not (tmp_path / "out" / ".dynsys-chunks").exists()
    bad = tmp_path / "b.toml"
    bad.write_text('[gamma]\nvalue = 3.0\n[outputs.layer]\nn_grains = [0]\n')
    with pytest.raises(dynsys.ParameterError, match="n_grains"):
        dynsys.run_scene(str(bad), str(tmp_path / "o2"))
