"""Attractor results as objects (issue 25 point 3, issue 27): plot(ax=), to_xarray with CF attributes,
to_dict/from_dict inverses field by field (through JSON too), and the commands' --json records equal to
the API's (``dynsys basins``, ``dynsys attractors-across``).
"""

from __future__ import annotations

import dataclasses
import json

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import dynsys  # noqa: E402
from dynsys import Effects  # noqa: E402
from dynsys._results import _data_fields, same  # noqa: E402

R5 = Effects(restitution=0.5)


@pytest.fixture(scope="module")
def results():
    census = dynsys.attractors(1.6, effects=R5, starts=16)
    image = dynsys.basins(1.6, effects=R5, resolution=(24, 20), census_resolution=12, progress=False, workers=1)
    diagram = dynsys.hysteresis_diagram(np.linspace(1.5, 1.6, 4), effects=R5, census_starts=8)
    across = dynsys.attractors_across([1.50, 1.52, 1.54], effects=R5, starts=12)
    return {"census": census, "image": image, "diagram": diagram, "across": across}


def _field_by_field(a, b, path=""):
    assert type(a) is type(b), path
    for f in _data_fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert same(x, y), f"{path}.{f.name}"


@pytest.mark.parametrize("key", ["census", "image", "diagram", "across"])
def test_from_dict_inverts_to_dict_field_by_field(results, key):
    x = results[key]
    back = type(x).from_dict(x.to_dict())
    _field_by_field(x, back, key)
    assert back == x
    via_json = type(x).from_dict(json.loads(json.dumps(x.to_dict())))
    _field_by_field(x, via_json, key)
    # the equality is not vacuous: a changed label breaks it
    if key in ("census", "image"):
        lab = x.labels.copy()
        lab.flat[0] = lab.flat[0] + 1
        assert dataclasses.replace(x, labels=lab) != x
    for a in getattr(x, "attractors", ()):
        assert type(a).from_dict(a.to_dict()) == a


@pytest.mark.parametrize("key", ["census", "image", "diagram", "across"])
def test_plot_draws_into_the_axes_given_and_writes_no_file(results, key, tmp_path, monkeypatch):
    import matplotlib.pyplot as plt
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    monkeypatch.chdir(tmp_path)
    x = results[key]
    drawn = x.plot()
    assert isinstance(drawn, (Axes, Figure))
    fig, ax = plt.subplots()
    before = len(ax.get_children())
    assert x.plot(ax=ax) is ax
    added = len(ax.get_children()) - before + sum(len(a.get_children()) for a in fig.axes if a is not ax)
    assert added > 0
    assert list(tmp_path.iterdir()) == []
    plt.close("all")


def test_a_reloaded_basin_image_plots(results):
    import matplotlib.pyplot as plt

    img = type(results["image"]).from_dict(json.loads(json.dumps(results["image"].to_dict())))
    fig, ax = plt.subplots()
    img.plot(ax=ax)
    assert ax.images and np.array_equal(ax.images[0].get_array().T, img.labels)  # phase along x
    plt.close("all")


def test_to_xarray_carries_cf_attributes(results):
    pytest.importorskip("xarray")
    ds = results["across"].to_xarray()
    assert ds["fraction"].attrs["units"] == "1" and "long_name" in ds["fraction"].attrs
    assert ds.coords["value"].attrs["long_name"] == "plate acceleration Γ"
    assert np.allclose(ds["fraction"].sum("track") + ds["unresolved"], 1.0)
    assert ds.attrs["dynsys_type"].endswith("AttractorsAcross") and json.loads(ds.attrs["events"])
    c = results["census"].to_xarray()
    assert c["attractor"].attrs["flag_meanings"].split()[-1] == "unresolved"
    assert c["phase"].attrs["units"] == "rad" and c["velocity"].attrs["units"] == "g/ω"
    h = results["diagram"].to_xarray()
    assert h.coords["gamma"].attrs["units"] == "1" and h["signature"].shape[0] == len(results["diagram"].branches)
    im = results["image"].to_xarray()
    assert im.dims == ("phase", "velocity") and im.coords["phase"].attrs["units"] == "rad"


def test_cli_basins_json_is_the_api_record(capsys):
    from dynsys.cli import main

    rc = main(["basins", "--gamma", "1.6", "--restitution", "0.5", "--resolution", "16", "--starts", "16", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert rc == 0 and d["status"] == "completed"
    api = dynsys.basins(1.6, effects=R5, resolution=16, census_resolution=16, progress=False)
    assert d["labels"] == api.labels.tolist() and len(d["labels"]) == 16 and len(d["labels"][0]) == 16
    assert [a["signature"] for a in d["attractors"]] == [a.signature for a in api.attractors]
    assert d["fractions"] == pytest.approx(api.fractions)
    assert d["boundary"]["basin_entropy"]["box"] == 5 and "uncertainty_exponent" in d["boundary"]
    img = dynsys.BasinImage.from_dict(d)
    assert np.array_equal(img.labels, api.labels)
    rc = main(["basins", "--gamma", "1.6", "--restitution", "0.5", "--resolution", "0"])
    assert rc == 2 and "--resolution" in capsys.readouterr().err


def test_cli_attractors_across_json_is_the_api_record(capsys, tmp_path):
    from dynsys.cli import main

    fig = tmp_path / "across.png"
    rc = main(["attractors-across", "--gamma-range", "1.50", "1.54", "--values", "3", "--restitution", "0.5",
               "--starts", "12", "--json", "--figure", str(fig)])
    d = json.loads(capsys.readouterr().out)
    assert rc == 0 and fig.exists() and fig.stat().st_size > 1000
    api = dynsys.attractors_across(np.linspace(1.50, 1.54, 3), effects=R5, starts=12)
    assert d["values"] == pytest.approx(list(api.values)) and len(d["censuses"]) == 3
    assert [[a["signature"] for a in c["attractors"]] for c in d["censuses"]] == \
        [[a.signature for a in c.attractors] for c in api.censuses]
    assert [(e["kind"], e["signature"]) for e in d["events"]] == [(e.kind, e.signature) for e in api.events]
    back = dynsys.AttractorsAcross.from_dict(d)
    assert np.allclose(back.fractions(), api.fractions())
    for bad, flag in ((["--gamma-range", "1.5", "1.6", "--restitution-range", "0.3", "0.4"], "--gamma-range"),
                      (["--restitution-range", "0.3", "0.4"], "--gamma"), (["--gamma-range", "1.5", "1.6",
                                                                            "--values", "1"], "--values")):
        assert main(["attractors-across", *bad]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and flag in err, err
