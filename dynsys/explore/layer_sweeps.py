"""Layer sweeps: column runs over a (Γ, N, e, seed) grid, in parallel, chunked and resumable.

One :func:`dynsys.layer.simulate` run per grid point (the 1-D event-driven
column of :mod:`dynsys.layer`), cut into chunks of :data:`DEFAULT_LAYER_CHUNK`
consecutive runs (flattened in the order Γ, N, e, seed), handed to an executor
(a local process pool by default, or anything with ``submit`` such as a
``dask.distributed.Client``) through :func:`dynsys.explore.sweeps.map_tasks`,
and written, chunk by chunk, to an :class:`~dynsys.explore.sweeps.NpzChunkStore`
folder when ``store=`` is given: an interrupted sweep resumes from the chunks
already there (``resume=True``), exactly like a Γ sweep.  The layout depends
only on the grid and ``chunk_size``, so the result is the same on every
executor.

What each run keeps (its :class:`~dynsys.layer.records.LayerResult` reduced to
the numbers a (Γ, N, e) figure needs) is listed in :data:`LAYER_SCALARS` and
:data:`LAYER_SERIES`; units as in the record (dimensionless per grain, SI where
the name says so).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time as _time

import numpy as np

from dynsys._validate import ParameterError, check_gamma, check_nonnegative_int, check_positive_int
from dynsys.explore.sweeps import _as_store, available_workers, map_tasks
from dynsys.model.records import Status, summarize_array

__all__ = ["DEFAULT_LAYER_CHUNK", "LAYER_SCALARS", "LAYER_SERIES", "LayerSweep", "layer_sweep", "alternation",
           "trend"]

DEFAULT_LAYER_CHUNK: int = 4
"""Runs per chunk (one task of the executor): a run of N = 1000 grains takes seconds, so
small chunks keep two cores busy and lose little to an interrupt."""

LAYER_SCALARS: tuple[str, ...] = (
    "power_input", "power_dissipated_grains", "power_dissipated_plate", "power_input_W", "temperature",
    "temperature_sem", "temperature_J", "temperature_trend", "period", "alternation", "mean_gap", "gap_cv", "collision_phase",
    "collision_momentum", "n_collisions", "n_plate_impacts", "n_plate_collisions", "cycles", "elapsed_s",
    "status", "temperature_com", "f2_order", "f2_floor", "stationary", "kurtosis",
)
"""Per-run numbers: powers per grain ((g/ω)²/rad; ``power_input_W`` in W), mean temperature
per grain mass and its block standard error ((g/ω)²; ``temperature_J`` in J), its trend
(:func:`trend`: the last quarter of the record over the first; < 1 still cooling), the
stroboscopic period (cycles, 0 = none), :func:`alternation`, time-averaged mean gap (g/ω²)
and its coefficient of variation, the circular mean phase (rad) and mean momentum per grain
(g/ω) of the layer's plate collisions, counts, recorded cycles, wall time (s), and the
status as its index in ``list(Status)``; the global-COM temperature (``temperature`` is the local
form), the f/2 order parameter of the centre-of-mass height and its noise floor
(:func:`dynsys.layer.observables.subharmonic`), the stationarity verdict of the recorded window (1/0,
:meth:`LayerResult.stationarity`) and the kurtosis of the vertical velocity about the local mean."""

LAYER_SERIES: tuple[str, ...] = ("temperature_phase", "plate_momentum", "strobe_height", "strobe_velocity")
"""Per-run arrays: the temperature's course over the phase bins, and per recorded cycle the
plate's momentum and the stroboscopic centre of mass (for periods and patterns)."""

_STATUSES = list(Status)


def alternation(per_cycle: np.ndarray) -> float:
    """Period-2 indicator of a per-cycle series x_k: mean |x_{k+1} - x_k| / mean |x_k| (0 for period 1)."""
    x = np.asarray(per_cycle, dtype=float)
    if x.size < 3 or not np.any(x):
        return math.nan
    return float(np.mean(np.abs(np.diff(x))) / np.mean(np.abs(x)))


def trend(series: np.ndarray) -> float:
    """Mean of the last quarter of a series over the mean of its first quarter (NaN if too short or 0)."""
    x = np.asarray(series, dtype=float)
    q = x.size // 4
    if q < 1:
        return math.nan
    a, b = float(np.mean(x[:q])), float(np.mean(x[-q:]))
    return b / a if a > 0 else (math.nan if b == 0 else math.inf)


def _circular_mean(phases, weights) -> float:
    if phases.size == 0:
        return math.nan
    c = float(np.sum(weights * np.cos(phases)))
    s = float(np.sum(weights * np.sin(phases)))
    return math.atan2(s, c) % (2.0 * math.pi)


def _reduce(res) -> tuple[np.ndarray, list[np.ndarray]]:
    """The numbers of :data:`LAYER_SCALARS` and arrays of :data:`LAYER_SERIES` of one run."""
    pg, pp = res.power_dissipated()
    row = {
        "power_input": res.power_input(), "power_dissipated_grains": pg, "power_dissipated_plate": pp,
        "power_input_W": res.power_input_W(), "temperature": res.temperature_mean(),
        "temperature_sem": res.temperature_sem(), "temperature_J": res.temperature_J(),
        "temperature_trend": trend(res.temperature), "period": res.period(),
        "alternation": alternation(res.plate_momentum),
        "mean_gap": float(np.nanmean(res.mean_gap)) if np.any(np.isfinite(res.mean_gap)) else math.nan,
        "gap_cv": float(np.nanmean(res.gap_cv)) if np.any(np.isfinite(res.gap_cv)) else math.nan,
        "collision_phase": _circular_mean(res.collision_phase, res.collision_momentum),
        "collision_momentum": float(np.mean(res.collision_momentum)) if res.collision_momentum.size else math.nan,
        "n_collisions": res.n_collisions, "n_plate_impacts": res.n_plate_impacts,
        "n_plate_collisions": res.collision_start.size, "cycles": res.cycles, "elapsed_s": res.elapsed_s,
        "status": _STATUSES.index(res.status), "temperature_com": res.temperature_com_mean(),
    }
    f2 = res.f2()
    row.update({"f2_order": f2.order, "f2_floor": f2.floor, "stationary": float(res.stationarity().stationary),
                "kurtosis": res.kurtosis()})
    return np.array([row[k] for k in LAYER_SCALARS], dtype=float), [getattr(res, k) for k in LAYER_SERIES]


def _layer_chunk(store, chunk_id, start, tasks, settings, sizes):
    """Worker task: the runs of one chunk (module level: it pickles), written to the store by the worker."""
    from dynsys.layer.engine import simulate

    n_s, n_c = sizes
    out = {"scalars": np.full((len(tasks), len(LAYER_SCALARS)), np.nan),
           **{k: np.full((len(tasks), n_s if k == "temperature_phase" else n_c), np.nan) for k in LAYER_SERIES},
           "message": np.array([""] * len(tasks), dtype=object)}
    for i, (g, n, e, seed) in enumerate(tasks):
        res = simulate(float(g), n_grains=int(n), e=float(e), seed=int(seed), **settings)
        row, series = _reduce(res)
        out["scalars"][i] = row
        for k, a in zip(LAYER_SERIES, series):
            out[k][i, :a.size] = a
        out["message"][i] = res.message
    out["message"] = out["message"].astype(str)
    if store is not None:
        store.write_chunk(chunk_id, start, out)
    return out


@dataclasses.dataclass(frozen=True, kw_only=True)
class LayerSweep:
    """Column runs over a grid (:func:`layer_sweep`).

    Attributes
    ----------
    gamma, n_grains, e, seed : ndarray
        The grid's axes (Γ; N; inter-grain restitution; seed index).
    scalars : ndarray
        :data:`LAYER_SCALARS` of every run, shape (Γ, N, e, seed, scalar) (:meth:`get` by name).
    series : dict
        :data:`LAYER_SERIES`, each an array of shape (Γ, N, e, seed, length) (NaN-padded).
    messages : ndarray
        The runs' messages (str), shape (Γ, N, e, seed).
    settings : dict
        The :func:`dynsys.layer.simulate` keywords shared by every run.
    status : Status
        COMPLETED when every run completed, else PARTIAL.
    message : str
    elapsed_s : float
    """

    gamma: np.ndarray
    n_grains: np.ndarray
    e: np.ndarray
    seed: np.ndarray
    scalars: np.ndarray
    series: dict
    messages: np.ndarray
    settings: dict
    status: Status = Status.COMPLETED
    message: str = ""
    elapsed_s: float = 0.0

    def get(self, name: str) -> np.ndarray:
        """One of :data:`LAYER_SCALARS` over the grid, shape (Γ, N, e, seed)."""
        if name not in LAYER_SCALARS:
            raise ParameterError("name", name, f"must be one of {list(LAYER_SCALARS)}")
        return self.scalars[..., LAYER_SCALARS.index(name)]

    def statuses(self) -> np.ndarray:
        """The status of every run (object array of :class:`Status`)."""
        codes = self.get("status")
        return np.vectorize(lambda c: _STATUSES[int(c)] if np.isfinite(c) else Status.FAILED, otypes=[object])(codes)

    def to_xarray(self):
        """The sweep as an ``xarray.Dataset`` with dimensions gamma, n_grains, e, seed (and the series' own)."""
        try:
            import xarray as xr
        except ImportError:  # pragma: no cover - depends on the installation
            raise ImportError("LayerSweep.to_xarray needs xarray: pip install 'dynsys[data]'") from None
        dims = ("gamma", "n_grains", "e", "seed")
        data = {k: (dims, self.get(k)) for k in LAYER_SCALARS if k != "status"}
        data["status"] = (dims, self.statuses().astype(str))
        for k, a in self.series.items():
            data[k] = (dims + ("phase_bin" if k == "temperature_phase" else "cycle",), a)
        coords = {"gamma": self.gamma, "n_grains": self.n_grains, "e": self.e, "seed": self.seed}
        attrs = {"format": "dynsys-layer-sweep-1", "status": self.status.value, "message": self.message,
                 "elapsed_s": self.elapsed_s,
                 **{f"setting_{k}": (v if isinstance(v, (int, float, str)) else str(v)) for k, v in self.settings.items()}}
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def to_dict(self) -> dict:
        """JSON-ready: the grid, settings, status, and every scalar as nested lists (dims gamma, n_grains, e, seed)."""
        return {"gamma": self.gamma.tolist(), "n_grains": self.n_grains.tolist(), "e": self.e.tolist(),
                "seed": self.seed.tolist(), "settings": self.settings, "status": self.status.value,
                "message": self.message, "elapsed_s": self.elapsed_s,
                "scalars": {k: self.get(k).tolist() for k in LAYER_SCALARS}}

    def __repr__(self) -> str:
        return (f"LayerSweep({self.gamma.size} Γ × N {self.n_grains.tolist()} × e {self.e.tolist()} × "
                f"{self.seed.size} seeds, status={self.status!s}, P {summarize_array(self.get('power_input'))}, "
                f"elapsed {self.elapsed_s:.3g} s)")


def layer_sweep(gammas, *, n_grains=(100,), e=(0.95,), seeds: int = 1, executor=None, workers: int | None = None,
                chunk_size: int = DEFAULT_LAYER_CHUNK, progress: bool | None = None, store=None, resume: bool = False,
                **settings) -> LayerSweep:
    """Column runs at every (Γ, N, e, seed) of a grid, on a pool or dask, chunked and resumable.

    Parameters
    ----------
    gammas : sequence of float
        Γ values (> 1).
    n_grains : sequence of int
        N values (>= 1).
    e : sequence of float
        Inter-grain restitutions in [0, 1].
    seeds : int, default 1
        Runs per (Γ, N, e) with seeds 0 .. seeds-1 of the random start velocities
        (``spread=`` in ``settings``; without a spread the seeds repeat one run).
    executor, workers, progress
        As :func:`dynsys.explore.sweeps.sweep` (default: a process pool on all cores).
    chunk_size : int, default :data:`DEFAULT_LAYER_CHUNK`
        Runs per task.
    store : str or os.PathLike or NpzChunkStore, optional
        Folder where each finished chunk is written by its worker.
    resume : bool, default False
        Continue the sweep in ``store`` (the grid and settings must match).
    **settings
        Keywords of :func:`dynsys.layer.simulate` shared by every run (``cycles``,
        ``transient_cycles``, ``restitution``, ``contact_time``, ``lam``, ``spread``,
        ``max_seconds`` per run, ...).

    Returns
    -------
    LayerSweep
    """
    from dynsys.layer.engine import DEFAULT_CYCLES, DEFAULT_SAMPLES_PER_CYCLE, compile_column

    g = np.array([check_gamma("gammas", x) for x in np.atleast_1d(np.asarray(gammas, dtype=float))])
    ns = np.array([check_positive_int("n_grains", int(x) if float(x).is_integer() else x)
                   for x in np.atleast_1d(n_grains)], dtype=np.int64)
    es = np.atleast_1d(np.asarray(e, dtype=float))
    seeds = check_positive_int("seeds", seeds)
    chunk_size = check_positive_int("chunk_size", chunk_size)
    for bad in ("gamma", "n_grains", "e", "seed"):
        if bad in settings:
            raise ParameterError(bad, settings[bad], "is a grid axis of layer_sweep: pass gammas=, n_grains=, e=, seeds=")
    for k in ("cycles", "samples_per_cycle"):
        if k in settings:
            check_positive_int(k, settings[k])
    if "transient_cycles" in settings:
        check_nonnegative_int("transient_cycles", settings["transient_cycles"])
    from dynsys.layer.engine import simulate

    # validate every setting once, on the cheapest run, before any work is sent out
    probe = {k: v for k, v in settings.items() if k not in ("cycles", "transient_cycles")}
    simulate(float(g[0]), n_grains=1, e=float(es[0]), cycles=1, transient_cycles=0, **probe)
    n_c = settings.get("cycles", DEFAULT_CYCLES)
    n_s = settings.get("samples_per_cycle", DEFAULT_SAMPLES_PER_CYCLE)
    tasks = list(itertools.product(g.tolist(), ns.tolist(), es.tolist(), range(seeds)))
    bounds = [(i, min(i + chunk_size, len(tasks))) for i in range(0, len(tasks), chunk_size)]
    st = _as_store(store)
    meta = {"kind": "layer", "n_grains": ns.tolist(), "e": es.tolist(), "seeds": seeds,
            "settings": {k: (v if isinstance(v, (int, float, str, bool)) or v is None else repr(v))
                         for k, v in sorted(settings.items())}}
    flat_g = np.array([t[0] for t in tasks])
    done = st.open(gammas=flat_g, n_impacts=n_c, chunk_size=chunk_size, meta=meta, resume=bool(resume)) \
        if st is not None else set()
    n_t = len(tasks)
    scal = np.full((n_t, len(LAYER_SCALARS)), np.nan)
    ser = {k: np.full((n_t, n_s if k == "temperature_phase" else n_c), np.nan) for k in LAYER_SERIES}
    msgs = np.array([""] * n_t, dtype=object)

    def place(a, arrays):
        b = a + arrays["scalars"].shape[0]
        scal[a:b] = arrays["scalars"]
        for k in LAYER_SERIES:
            ser[k][a:b] = arrays[k]
        msgs[a:b] = arrays["message"]

    for cid in sorted(done):
        place(bounds[cid][0], st.read_chunk(cid))
    todo = [c for c in range(len(bounds)) if c not in done]
    args = [(st, c, bounds[c][0], tasks[bounds[c][0]:bounds[c][1]], settings, (n_s, n_c)) for c in todo]
    t0 = _time.perf_counter()
    try:
        map_tasks(_layer_chunk, args, sizes=[bounds[c][1] - bounds[c][0] for c in todo], executor=executor,
                  workers=workers if workers is not None else min(available_workers(), max(1, len(todo))),
                  progress=progress, desc="layer sweep", unit="run", warm=compile_column,
                  on_result=lambda i, arrays: place(bounds[todo[i]][0], arrays))
    except BaseException as exc:
        if st is not None:
            import contextlib

            with contextlib.suppress(Exception):
                st.close(status=Status.INTERRUPTED if isinstance(exc, KeyboardInterrupt) else Status.FAILED,
                         message=f"{type(exc).__name__}: {exc}")
        raise
    elapsed = _time.perf_counter() - t0
    codes = scal[:, LAYER_SCALARS.index("status")]
    n_ok = int(np.sum(codes == _STATUSES.index(Status.COMPLETED)))
    status = Status.COMPLETED if n_ok == n_t else Status.PARTIAL
    message = "" if status == Status.COMPLETED else f"{n_t - n_ok} of {n_t} runs did not complete: see statuses()"
    if done:
        message = (message + "; " if message else "") + f"resumed: {len(done)} of {len(bounds)} chunks read back"
    if st is not None:
        st.close(status=status.value, message=message)
    shape = (g.size, ns.size, es.size, seeds)
    return LayerSweep(gamma=g, n_grains=ns, e=es, seed=np.arange(seeds), scalars=scal.reshape(shape + (-1,)),
                      series={k: v.reshape(shape + (-1,)) for k, v in ser.items()},
                      messages=msgs.astype(str).reshape(shape), settings=dict(settings), status=status,
                      message=message, elapsed_s=elapsed)
