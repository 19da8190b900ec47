"""Labelled results (dynsys.explore.labelled) and the Zarr chunk store (dynsys.explore.zarr_store).

Round trips (npz, netCDF, Zarr) must give back the sweep bit for bit: every
float array is compared through its uint64 view, so even NaN payloads and the
sign of zero must survive.  The acceptance case is a 1000 Γ × 500 impact sweep
whose chunks are written to Zarr by the workers of a dask ``LocalCluster``,
reopened lazily and compared with the in-memory sweep.
"""

from __future__ import annotations

import inspect
import math
import os

import numpy as np
import pytest

xr = pytest.importorskip("xarray", reason="the `data` extra (xarray, zarr, netCDF4)")
pytest.importorskip("zarr", reason="the `data` extra (xarray, zarr, netCDF4)")

from dynsys import ParameterError  # noqa: E402
from dynsys.explore import labelled as lb  # noqa: E402
from dynsys.explore.store import CHUNK_ARRAYS, ChunkStore  # noqa: E402
from dynsys.explore.sweeps import QUANTITIES, gamma_grid, map_tasks, sweep  # noqa: E402
from dynsys.explore.zarr_store import ZarrStore  # noqa: E402
from dynsys.model.records import Start  # noqa: E402

ACCEPT_GAMMAS = 1000
ACCEPT_IMPACTS = 500
ACCEPT_TRANSIENT = 100
ACCEPT_CHUNK = 128


def _bits(a) -> np.ndarray:
    """The array's raw bits (float64 as uint64, others as they are)."""
    a = np.asarray(a)
    return a.view(np.uint64) if a.dtype == np.float64 else a


def _same_bits(sw_a, sw_b):
    for k in ("gamma",) + CHUNK_ARRAYS:
        a, b = np.asarray(getattr(sw_a, k)), np.asarray(getattr(sw_b, k))
        assert a.dtype == b.dtype and a.shape == b.shape, k
        assert np.array_equal(_bits(a), _bits(b)), k


@pytest.fixture(scope="module")
def small():
    return sweep(gamma_grid(1.5, 6.5, 37), n_impacts=25, transient=50, workers=1, chunk_size=10, scene="t = 1\n")


def test_to_xarray_labels(small):
    ds = small.to_xarray(quantities=("rebound_velocity", "plate_velocity"))
    assert dict(ds.sizes) == {"gamma": 37, "impact": 25}
    assert np.array_equal(ds["gamma"].values, small.gamma)
    assert np.array_equal(ds["impact"].values, np.arange(25))
    for k in CHUNK_ARRAYS:
        assert ds[k].dims == lb.SWEEP_DIMS[k]
        assert ds[k].values is getattr(small, k) or np.shares_memory(ds[k].values, getattr(small, k))
    for name in list(ds.data_vars) + list(ds.coords):
        assert ds[name].attrs["long_name"] and "units" in ds[name].attrs, name
    assert ds["phase"].attrs["units"] == "rad" and ds["v_rel"].attrs["units"] == "g/ω"
    # the derived quantity is the one formula of SweepResult.quantity (V = Γ cos φ, or √(Γ²-1) after sticking)
    g = small.gamma[:, None]
    u = g * np.cos(small.phase)
    assert np.array_equal(ds["plate_velocity"].values, u)
    assert np.array_equal(ds["rebound_velocity"].values, np.where(small.stuck, np.sqrt((g - 1) * (g + 1)), u))
    assert ds.attrs["format"] == lb.SWEEP_FORMAT and ds.attrs["n_impacts"] == 25 and ds.attrs["scene"] == "t = 1\n"
    # labelled selection by Γ: the row of that Γ
    i = 17
    assert np.array_equal(ds["phase"].sel(gamma=small.gamma[i]).values, small.phase[i])
    assert set(QUANTITIES) <= set(lb.VARIABLE_ATTRS)


def test_npz_and_netcdf_round_trip(small, tmp_path):
    back = lb.sweep_from_xarray(lb.load(small.save(tmp_path / "s.npz")))
    _same_bits(small, back)
    nc = tmp_path / "s.nc"
    small.to_xarray().to_netcdf(nc)
    ds = lb.load(nc)
    assert ds["stuck"].dtype == bool and ds["cycle"].dtype == np.int64
    back = lb.sweep_from_xarray(ds)
    _same_bits(small, back)
    assert (back.method, back.n_impacts, back.transient, back.scene) == ("lanes", 25, 50, "t = 1\n")
    ds.close()


def test_load_rejects(tmp_path):
    with pytest.raises(ParameterError, match="does not exist"):
        lb.load(tmp_path / "nothing.zarr")
    (tmp_path / "x.txt").write_text("x")
    with pytest.raises(ParameterError, match="not a Zarr store"):
        lb.load(tmp_path / "x.txt")
    with pytest.raises(ParameterError, match="not a dynsys-sweep-1"):
        lb.sweep_from_xarray(xr.Dataset())


# ---------------------------------------------------------------------------
# the Zarr store
# ---------------------------------------------------------------------------


def _store_chunk(store, chunk_id, start, gammas, n_impacts, transient):
    """Worker task: compute one chunk and write it to the store from the worker (returns its pid)."""
    from dynsys.explore.sweeps import _chunk_task

    rec, _, _ = _chunk_task("lanes", gammas, n_impacts, transient, Start(), "heyoka", None)  # default kernel, as sweep()
    store.write_chunk(chunk_id, start, {**{k: getattr(rec, k) for k in CHUNK_ARRAYS}, "fallbacks": rec.fallbacks})
    return os.getpid()


def _meta(n_impacts, transient):
    return {"method": "lanes", "n_impacts": n_impacts, "transient": transient, "scene": ""}


def _chunk_args(store, g, cs, n_impacts, transient, ids=None):
    bounds = [(i, min(i + cs, g.size)) for i in range(0, g.size, cs)]
    ids = range(len(bounds)) if ids is None else ids
    return [(store, c, bounds[c][0], g[bounds[c][0]:bounds[c][1]], n_impacts, transient) for c in ids]


def test_zarr_store_protocol_and_resume(small, tmp_path):
    g, cs, n, tr = small.gamma, 10, small.n_impacts, small.transient
    store = ZarrStore(tmp_path / "s.zarr")
    assert isinstance(store, ChunkStore)
    assert store.open(gammas=g, n_impacts=n, chunk_size=cs, meta=_meta(n, tr), resume=False) == set()
    # "interrupted": only chunks 0 and 2 of 4 written
    for a in _chunk_args(store, g, cs, n, tr, ids=[0, 2]):
        _store_chunk(*a)
    store.close(status="interrupted", message="stopped")
    ds = lb.load(store.path)
    assert ds.attrs["status"] == "interrupted" and ds["chunk_done"].values.tolist() == [True, False, True, False]
    assert not ds["ok"].values[10:20].any() and np.isnan(ds["phase"].values[10:20]).all()  # fill values
    with pytest.raises(ParameterError, match="never overwritten"):
        ZarrStore(store.path).open(gammas=g, n_impacts=n, chunk_size=cs, meta=_meta(n, tr), resume=False)
    with pytest.raises(ParameterError, match="differs in meta"):
        ZarrStore(store.path).open(gammas=g, n_impacts=n, chunk_size=cs, meta=_meta(n, tr + 1), resume=True)
    with pytest.raises(ParameterError, match="differs in Γ"):
        ZarrStore(store.path).open(gammas=g + 1e-15, n_impacts=n, chunk_size=cs, meta=_meta(n, tr), resume=True)
    with pytest.raises(ParameterError, match="differs in chunk_size"):
        ZarrStore(store.path).open(gammas=g, n_impacts=n, chunk_size=cs + 1, meta=_meta(n, tr), resume=True)
    # resume: the complete chunks come back as written, the rest are computed
    again = ZarrStore(store.path)
    done = again.open(gammas=g, n_impacts=n, chunk_size=cs, meta=_meta(n, tr), resume=True)
    assert done == {0, 2}
    c2 = again.read_chunk(2)
    assert int(c2["start"]) == 20 and np.array_equal(_bits(c2["phase"]), _bits(small.phase[20:30]))
    with pytest.raises(ParameterError, match="not a complete chunk"):
        again.read_chunk(1)
    # the rest on a local process pool: each worker process writes its own chunk
    pids = map_tasks(_store_chunk, _chunk_args(again, g, cs, n, tr, ids=sorted({0, 1, 2, 3} - done)), workers=2)
    assert os.getpid() not in pids
    again.close(status="completed", message="")
    back = lb.sweep_from_xarray(lb.load(store.path))
    _same_bits(small, back)
    assert back.status == "completed" and back.fallbacks == small.fallbacks
    # a chunk must be exactly its Zarr chunk (no two writers share a file)
    with pytest.raises(ParameterError, match="must start at"):
        again.write_chunk(1, 11, {k: getattr(small, k)[11:21] for k in CHUNK_ARRAYS})


def test_zarr_on_dask_cluster_reopens_lazily_bit_for_bit(tmp_path):
    """Acceptance: 1000 Γ × 500 impacts, chunks written by dask workers, reopened lazily, equal bit for bit."""
    distributed = pytest.importorskip("distributed")
    import cloudpickle
    import dask.array as da

    g = gamma_grid(1.05, 8.0, ACCEPT_GAMMAS)
    mem = sweep(g, n_impacts=ACCEPT_IMPACTS, transient=ACCEPT_TRANSIENT, chunk_size=ACCEPT_CHUNK, workers=1)
    path = tmp_path / "accept.zarr"
    store = ZarrStore(path)
    # the workers import dynsys, not this test module: ship the task by value
    import sys

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    try:
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                      silence_logs=40) as cluster, distributed.Client(cluster) as client:
            worker_pids = set(client.run(os.getpid).values())
            if "store" in inspect.signature(sweep).parameters:  # the sweep wires stores itself (reliability)
                res = sweep(g, n_impacts=ACCEPT_IMPACTS, transient=ACCEPT_TRANSIENT, chunk_size=ACCEPT_CHUNK,
                            executor=client, store=store)
                _same_bits(mem, res)
                pids = worker_pids
            else:
                store.open(gammas=g, n_impacts=ACCEPT_IMPACTS, chunk_size=ACCEPT_CHUNK,
                           meta=_meta(ACCEPT_IMPACTS, ACCEPT_TRANSIENT), resume=False)
                pids = set(map_tasks(_store_chunk, _chunk_args(store, g, ACCEPT_CHUNK, ACCEPT_IMPACTS,
                                                               ACCEPT_TRANSIENT), executor=client))
                store.close(status="completed", message="")
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert pids <= worker_pids and os.getpid() not in pids  # written by the workers, not here
    ds = lb.load(path)
    # lazy: dask arrays with the store's chunking, nothing read yet
    for k in ("phase", "cycle", "v_rel", "stuck", "flight"):
        assert isinstance(ds[k].data, da.Array) and ds[k].data.chunksize == (ACCEPT_CHUNK, ACCEPT_IMPACTS), k
    one = ds["phase"].isel(gamma=slice(0, 5)).values  # reads one chunk only
    assert np.array_equal(_bits(one), _bits(mem.phase[:5]))
    assert bool(ds["chunk_done"].all()) and ds.attrs["status"] == "completed"
    _same_bits(mem, lb.sweep_from_xarray(ds))
    assert lb.sweep_from_xarray(ds).fallbacks == mem.fallbacks


# ---------------------------------------------------------------------------
# orbit and cascade tables
# ---------------------------------------------------------------------------


def test_orbits_to_xarray_multiplier_closed_form(tmp_path):
    from dynsys.orbits.bifurcation import loss_of_sticking_gamma, period_doubling_gamma
    from dynsys.orbits.classification import classify
    from dynsys.orbits.returnmap import find_orbit

    # between Γc1 and the flip the attractor is the flight-locked period-1 orbit,
    # Γ cos φ* = π, with multiplier λ = 1 - sqrt(Γ² - π²) (docs/model.md)
    lo, hi = loss_of_sticking_gamma(1), period_doubling_gamma(1)
    gs = [lo + 0.3 * (hi - lo), lo + 0.7 * (hi - lo), 2.0]
    rows = []
    for gm in gs:
        o = find_orbit(gm, engine="closed-form")
        c = classify(o)
        rows.append({"orbit": o, "case": c.case, "signature": c.signature, "reason": c.reason})
    ds = lb.orbits_to_xarray(rows[::-1])  # sorted by Γ whatever the input order
    assert np.all(np.diff(ds["gamma"].values) > 0)
    locked = ds.sel(gamma=gs[:2])
    lam = 1.0 - np.sqrt(np.asarray(gs[:2]) ** 2 - math.pi ** 2)
    # the multiplier is a product of closed-form derivatives at the Newton-solved orbit (residual ≤ 1e-11 rad)
    assert np.allclose(locked["multiplier"].values, lam, rtol=0, atol=1e-9)
    assert list(locked["signature"].values) == ["1T:I", "1T:I"] and list(locked["period"].values) == [1, 1]
    assert ds.sel(gamma=2.0)["case"].item() == "I" and ds.sel(gamma=2.0)["multiplier"].item() == 0.0
    assert ds["orbit_phase"].attrs["units"] == "rad"
    # Γ cos φ* = π for the locked orbit's phase
    assert np.allclose(np.asarray(gs[:2]) * np.cos(locked["orbit_phase"].values[:, 0]), math.pi, atol=1e-9)
    nc = tmp_path / "orbits.nc"
    ds.to_netcdf(nc)
    back = lb.load(nc)
    assert list(back["signature"].values) == list(ds["signature"].values)
    back.close()


def test_cascade_to_xarray(tmp_path):
    from dynsys.orbits.bifurcation import (BifurcationPoint, CascadeTable, Family, loss_of_sticking_gamma,
                                           period_doubling_gamma)

    c1, pd = loss_of_sticking_gamma(1), period_doubling_gamma(1)
    t = CascadeTable(band=1, gamma_range=(1.0, 4.6), status="completed", points=(
        BifurcationPoint(gamma=pd, kind="period-doubling", before="1T:I", after="2T:II", edge="multiplier"),
        BifurcationPoint(gamma=c1, kind="loss-of-sticking", before="1T:S", after="1T:I", landing=1, edge="tau_s"),
    ), families=(Family(signature="1T:S", gamma_lo=1.0, gamma_hi=c1, band=1),
                 Family(signature="1T:I", gamma_lo=c1, gamma_hi=pd, band=1)))
    ds = lb.cascade_to_xarray(t)
    assert dict(ds.sizes) == {"point": 2, "family": 2}
    assert ds["gamma"].values.tolist() == [c1, pd]  # sorted by Γ
    assert ds["kind"].values.tolist() == ["loss-of-sticking", "period-doubling"]
    assert ds["landing"].values.tolist() == [1, -1]
    assert ds["family_gamma_hi"].values.tolist() == [c1, pd]
    d2 = lb.cascade_to_xarray([t.to_dict()])  # the JSON form converts too
    assert d2["gamma"].values.tolist() == [c1, pd]
    nc = tmp_path / "c.nc"
    ds.to_netcdf(nc)
    back = lb.load(nc)
    assert back["before"].values.tolist() == ["1T:S", "1T:I"] and back["located"].dtype == bool
    back.close()


@pytest.mark.skipif("store" not in inspect.signature(sweep).parameters,
                    reason="sweep(store=, resume=) comes with the resumable sweeps (reliability branch)")
def test_sweep_resumes_a_zarr_store(small, tmp_path):
    """sweep(store=ZarrStore) then resume after chunks were lost: equal to the in-memory sweep bit for bit."""
    path = tmp_path / "r.zarr"
    kw = dict(n_impacts=small.n_impacts, transient=small.transient, chunk_size=10, workers=1, scene=small.scene)
    _same_bits(small, sweep(small.gamma, store=ZarrStore(path), **kw))
    # "interrupted": chunks 1 and 3 never finished (flag cleared, data garbage)
    import zarr

    grp = zarr.open_group(str(path), mode="r+")
    for c in (1, 3):
        grp["chunk_done"][c] = False
        grp["phase"][10 * c : 10 * c + 10] = -1.0
    assert ZarrStore(path).completed() == {0, 2}
    _same_bits(small, sweep(small.gamma, store=ZarrStore(path), resume=True, **kw))
    _same_bits(small, lb.sweep_from_xarray(lb.load(path)))
