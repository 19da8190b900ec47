"""Basin images: which attractor each start of a phase × velocity grid reaches, on all cores.

:func:`basins` labels every pixel of an ``n × m`` grid of take-off phase × take-off
relative velocity with the attractor its start reaches at one Γ:

1. a census (:func:`dynsys.attractors`) on a coarser grid of the same ranges
   (:data:`CENSUS_RESOLUTION` per axis) finds the attractors and their
   :class:`~dynsys.orbits.attractors.MatchTable`;
2. the pixels are cut into chunks of :data:`DEFAULT_CHUNK_SIZE` starts (row-major over
   (phase, velocity)); each chunk runs on the compiled kernel step
   (:func:`dynsys.step.kernel.settle_core`, stopping each start once it repeats to
   rounding) and is labelled against the table *in the worker*, which returns only
   labels, steps, settled periods and outcome codes.  The chunks run on the
   executor of the sweeps (:func:`dynsys.explore.sweeps.map_tasks`: a local process
   pool, this process, or a ``dask.distributed`` client), with their progress bar,
   and are written to a chunk store as they finish (:class:`BasinStore`, the
   sweeps' :class:`~dynsys.explore.sweeps.NpzChunkStore` format), so an interrupted
   image resumes (``resume=True``) and gives the identical array;
3. pixels no known attractor claims are re-run in this process and placed by the
   census's classifier (new attractors are added to the table; the rest stays
   unresolved, with its reason).

The chunk layout depends only on the grid and ``chunk_size``, and each start's
arithmetic is its own, so the image is the same to the last bit on one worker, on a
process pool and on a dask cluster.  Units: phases rad, velocities g/ω.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import time as _time

import numpy as np

from dynsys._interrupt import interrupted
from dynsys._io import atomic_path
from dynsys._limits import check_memory, format_bytes
from dynsys._results import Array, Plain, Record, Result, Tuple, record_from_dict
from dynsys._validate import ParameterError, check_positive_int
from dynsys.config.effects import Effects
from dynsys.explore.store import close_store, missed_chunks, store_lock
from dynsys.model.records import Status
from dynsys.orbits import attractors as A

__all__ = ["BASIN_STEPS", "CENSUS_RESOLUTION", "DEFAULT_CHUNK_SIZE", "BasinImage", "BasinStore", "basins",
           "basin_memory"]

BASIN_STEPS: int = 300
"""Default bound on the map steps per pixel (a pixel stops earlier once periodic to rounding)."""

CENSUS_RESOLUTION: int = 64
"""Starts per axis of the census that finds the attractors before the image (at most the image's own)."""

DEFAULT_CHUNK_SIZE: int = 8192
"""Pixels per chunk (one task): 16 rows of a 512-pixel image, ~20 MB of state rings in the worker."""

_CHUNK_ARRAYS = ("labels", "steps", "period", "code")
_FORMAT = "dynsys-basins-1"


def basin_memory(n_pixels: int, chunk_size: int, workers: int, max_period_steps: int = A.MAX_PERIOD_STEPS) -> int:
    """Bytes an image holds at its peak: four int64 arrays per pixel here, and in each worker a
    chunk's census peak (:func:`dynsys.orbits.attractors.census_memory`)."""
    return int(n_pixels) * 4 * 8 + int(workers) * A.census_memory(min(chunk_size, n_pixels), max_period_steps)


class BasinStore:
    """A chunk store for basin images: the sweeps' :class:`~dynsys.explore.sweeps.NpzChunkStore`
    (manifest, one ``.npz`` per chunk written atomically, resume checks) with the image's arrays.

    The manifest's ``gamma`` array (``n_gamma``, ``gamma_sha256``) holds the phase of every pixel
    (the chunk layout is over pixels); everything else a resume must match (Γ, effects, the
    velocity axis, steps, the attractor table) is in its ``meta``.
    """

    folder_lock = True
    """:func:`basins` locks this store's folder while it runs (:func:`dynsys.explore.store.store_lock`,
    the sweeps' lock): one image per store."""

    def __init__(self, path):
        from dynsys.explore.sweeps import NpzChunkStore

        self._npz = NpzChunkStore(path)
        self.path = self._npz.path
        self.lock_held = False

    def __repr__(self):
        return f"BasinStore({self.path!r})"

    def completed(self) -> set[int]:
        return self._npz.completed()

    def open(self, *, keys, n_steps, chunk_size, meta, resume) -> set[int]:
        return self._npz.open(gammas=keys, n_impacts=n_steps, chunk_size=chunk_size, meta=meta, resume=resume)

    def write_chunk(self, chunk_id, start, arrays):
        with atomic_path(self._npz._chunk_path(chunk_id)) as tmp:
            np.savez(tmp, start=np.int64(start), **{k: np.asarray(arrays[k]) for k in _CHUNK_ARRAYS})

    def read_chunk(self, chunk_id):
        return self._npz.read_chunk(chunk_id)

    def close(self, *, status, message):
        return self._npz.close(status=status, message=message)


def _as_store(store):
    if store is None or isinstance(store, BasinStore):
        return store
    if isinstance(store, (str, os.PathLike)):
        return BasinStore(store)
    raise ParameterError("store", store, "must be a folder path or a dynsys.explore.basins.BasinStore")


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class BasinImage(Result):
    """Which attractor each pixel's start reaches (:func:`basins`).

    Attributes
    ----------
    gamma : float
    effects : Effects
    engine : str
        ``"kernel"`` (the compiled closed-form step).
    phase, velocity : numpy.ndarray
        Pixel centres: take-off phase (rad) and take-off relative velocity (g/ω).
    labels : numpy.ndarray of int64, shape (n_phase, n_velocity)
        The attractor's label (its index in ``attractors``), or -1 (unresolved).
    steps, period : numpy.ndarray of int64
        Map steps run per pixel, and the period it settled with (0: it did not).
    attractors : tuple of Attractor
        With their basin fractions over the image, by decreasing fraction.
    census : AttractorCensus
        The census that found the attractors first.
    unresolved : dict
        ``reason -> pixels``.
    status : Status
        ``COMPLETED``, ``PARTIAL`` (some pixels unresolved) or ``TIME_LIMIT``.
    message : str
    n_steps, chunk_size : int
    elapsed_s, worker_s, worker_cpu_s : float
        Wall time, and the workers' wall and CPU time on their chunks, s.
    steps_computed : int
        Map steps the chunks computed.
    """

    gamma: float
    effects: Effects
    engine: str
    phase: np.ndarray
    velocity: np.ndarray
    labels: np.ndarray
    steps: np.ndarray
    period: np.ndarray
    attractors: tuple
    census: object
    unresolved: dict
    status: Status
    message: str
    n_steps: int
    chunk_size: int
    elapsed_s: float = 0.0
    worker_s: float = 0.0
    worker_cpu_s: float = 0.0
    steps_computed: int = 0

    @property
    def shape(self) -> tuple:
        return self.labels.shape

    @property
    def unresolved_fraction(self) -> float:
        """Share of the pixels no attractor claims."""
        return float(np.count_nonzero(self.labels == A.UNRESOLVED)) / max(1, self.labels.size)

    @property
    def fractions(self) -> dict:
        """``signature -> fraction of the pixels`` and ``"unresolved"`` (they sum to 1)."""
        out: dict = {}
        for a in self.attractors:
            out[a.signature] = out.get(a.signature, 0.0) + a.fraction
        out["unresolved"] = self.unresolved_fraction
        return out

    def equal(self, other: "BasinImage") -> bool:
        """Bit-for-bit equality of the labels, steps and periods (and the attractor signatures)."""
        return (all(np.array_equal(getattr(self, k), getattr(other, k)) for k in ("labels", "steps", "period"))
                and [a.signature for a in self.attractors] == [a.signature for a in other.attractors])

    def table(self) -> list:
        """One dict per attractor (``to_dict`` without the orbit's impact records), for attributes and reports."""
        rows = []
        for a in self.attractors:
            d = a.to_dict()
            d.pop("orbit", None)
            d.pop("lyapunov", None)
            rows.append(d)
        return rows

    _fields = {"effects": Record(Effects), "phase": Array(np.float64), "velocity": Array(np.float64),
               "labels": Array(np.int64, 2), "steps": Array(np.int64, 2), "period": Array(np.int64, 2),
               "attractors": Tuple(Record(A.Attractor)), "census": Record(A.AttractorCensus), "unresolved": Plain(),
               "status": Status}
    _figure = "dynsys.explore.attractor_plots:basin_plot"

    def to_dict(self) -> dict:
        """JSON-ready: every field (``from_dict`` is its inverse; ``labels[i][j]`` is phase cell i,
        velocity cell j; ``phase``/``velocity`` the pixel centres) and the views ``shape``,
        ``fractions``, ``unresolved`` (count, fraction, reasons) and ``units``."""
        n = self.labels.size
        return {"gamma": self.gamma, "effects": self.effects.to_dict(), "engine": self.engine,
                "status": self.status.value, "message": self.message, "shape": list(self.shape),
                "phase": self.phase.tolist(), "velocity": self.velocity.tolist(), "n_steps": self.n_steps,
                "chunk_size": self.chunk_size, "attractors": [a.to_dict() for a in self.attractors],
                "fractions": self.fractions,
                "unresolved": {"count": int(np.count_nonzero(self.labels == A.UNRESOLVED)),
                               "fraction": float(np.count_nonzero(self.labels == A.UNRESOLVED)) / max(1, n),
                               "reasons": dict(self.unresolved)},
                "labels": self.labels.tolist(), "steps": self.steps.tolist(), "period": self.period.tolist(),
                "census": self.census.to_dict(),
                "elapsed_s": self.elapsed_s, "worker_s": self.worker_s, "worker_cpu_s": self.worker_cpu_s,
                "steps_computed": self.steps_computed,
                "units": {"phase": "rad (take-off)", "velocity": "g/ω (take-off, relative)"}}

    @classmethod
    def from_dict(cls, d: dict) -> "BasinImage":
        """The image back from :meth:`to_dict` (or ``dynsys basins --json``): equal field by field; it plots."""
        if isinstance(d, cls):
            return d
        d = dict(d)
        u = d.get("unresolved")
        if isinstance(u, dict) and "reasons" in u and "count" in u:
            d["unresolved"] = dict(u["reasons"])
        return record_from_dict(cls, d)

    def to_xarray(self):
        """The labels as an ``xarray.DataArray`` (dims ``phase``, ``velocity``), the attractor table in ``attrs``.

        CF-style: ``flag_values`` / ``flag_meanings`` name each label (``-1`` unresolved),
        ``attractors`` is the JSON table (kind, signature, fraction, multipliers or
        Lyapunov exponents, representative start), plus Γ, r, the engine and the status.
        Needs ``pip install dynsys[data]``.
        """
        from dynsys.explore.labelled import require_xarray

        xr = require_xarray()
        meanings = " ".join(_flag_word(a) for a in self.attractors)
        attrs = {"long_name": "attractor reached from the take-off start", "units": "1",
                 "flag_values": np.array([a.label for a in self.attractors] + [A.UNRESOLVED], dtype=np.int64),
                 "flag_meanings": (meanings + " unresolved").strip(),
                 "attractors": json.dumps(self.table(), ensure_ascii=False, allow_nan=False, default=_jsonable),
                 "gamma": self.gamma, "restitution": self.effects.restitution, "engine": self.engine,
                 "n_steps": self.n_steps, "status": self.status.value, "message": self.message,
                 "format": _FORMAT}
        return xr.DataArray(
            self.labels, dims=("phase", "velocity"), name="attractor", attrs=attrs,
            coords={"phase": ("phase", self.phase, {"long_name": "take-off phase", "units": "rad"}),
                    "velocity": ("velocity", self.velocity,
                                 {"long_name": "take-off relative velocity", "units": "g/ω"})})

    # -- basin boundaries (dynsys.explore.basin_measures) ------------------------------------------
    def uncertainty_exponent(self, eps=None) -> dict:
        """α of the fraction of uncertain pixels f(ε) ∝ ε^α, with its 95 % interval and fit interval
        (:func:`dynsys.explore.basin_measures.uncertainty_exponent`; phase periodic)."""
        from dynsys.explore.basin_measures import uncertainty_exponent

        return {**uncertainty_exponent(self.labels, eps, periodic=self._periodic()), "shape": list(self.shape)}

    def basin_entropy(self, box: int | None = None) -> dict:
        """Basin entropy S_b and boundary basin entropy S_bb with their intervals
        (:func:`dynsys.explore.basin_measures.basin_entropy`)."""
        from dynsys.explore.basin_measures import BASIN_ENTROPY_BOX, basin_entropy

        return {**basin_entropy(self.labels, BASIN_ENTROPY_BOX if box is None else box), "shape": list(self.shape)}

    def wada(self, r: int = 1, attractors=None) -> dict:
        """The merging test of the Wada property over three or more attractors
        (:func:`dynsys.explore.basin_measures.wada_merge`; signatures added)."""
        from dynsys.explore.basin_measures import wada_merge

        d = wada_merge(self.labels, r, periodic=self._periodic(), attractors=attractors)
        names = {a.label: a.signature for a in self.attractors}
        d["signatures"] = [names.get(k, str(k)) for k in d["attractors"]]
        return d

    def basin_stability(self, attractor, size: float, *, n: int = 1000, seed: int = 0) -> dict:
        """The share of ``n`` perturbed points of ``attractor`` (label or signature) that return to it, with
        its 95 % interval (:func:`dynsys.orbits.stability.basin_stability` on the image's attractors)."""
        from dynsys.orbits.stability import basin_stability

        census = dataclasses.replace(self.census, attractors=self.attractors, n_steps=self.n_steps)
        return basin_stability(census, attractor, size, n=n, seed=seed)

    def _periodic(self) -> tuple:
        """The phase axis wraps when the image spans the whole plate cycle."""
        two_pi = 2.0 * math.pi
        span = (self.phase[-1] - self.phase[0]) * self.shape[0] / max(1, self.shape[0] - 1)
        return (bool(abs(span - two_pi) <= 1e-9 * two_pi), False)

    def __repr__(self) -> str:
        parts = ", ".join(f"{k} {v:.1%}" for k, v in self.fractions.items())
        return (f"BasinImage(gamma={self.gamma!r}, {self.shape[0]}×{self.shape[1]} pixels: {parts}; "
                f"status={self.status!s}, {self.elapsed_s:.3g} s)")


def _from_census(census, rec, p, v, n, m, n_steps, chunk_size, t0) -> "BasinImage":
    """The image of a census whose starts are the image's pixels (no chunks: the census placed every pixel)."""
    gamma, effects = census.gamma, census.effects
    r = effects.restitution
    n_unres = int(np.count_nonzero(census.labels == A.UNRESOLVED))
    msg = (f"{n}×{m} pixels at Γ = {gamma:g}" + (f", r = {r:g}" if r else "") + ": "
           + ", ".join(f"{a.signature} {a.fraction:.2%}" for a in census.attractors)
           + f"; unresolved {n_unres / max(1, n * m):.2%}"
           + (f" ({A._reasons_text(census.unresolved)})" if census.unresolved else "")
           + "; the census of the image's own starts placed every pixel")
    return BasinImage(gamma=gamma, effects=effects, engine="kernel", phase=A._centres(*p, n),
                      velocity=A._centres(*v, m), labels=census.labels.reshape(n, m).copy(),
                      steps=rec.steps.reshape(n, m).copy(), period=rec.period.reshape(n, m).copy(),
                      attractors=census.attractors, census=census, unresolved=dict(census.unresolved),
                      status=census.status, message=msg, n_steps=n_steps, chunk_size=chunk_size,
                      elapsed_s=_time.perf_counter() - t0, steps_computed=int(rec.computed))


def _flag_word(a) -> str:
    sig = a.signature.replace(":", "_")
    return f"{a.label}_{sig}" if len(sig) <= 24 else f"{a.label}_{sig[:24]}"


def _jsonable(x):
    if isinstance(x, (np.generic,)):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return str(x)


def _basin_chunk(store, chunk_id, start, gamma, r, ph0, h0, w0, n_steps, max_m, table, deadline):
    """Worker task: one chunk of pixels run and labelled (written to the store by the worker)."""
    t0 = _time.perf_counter()
    c0 = _time.process_time()
    if deadline is not None and _time.time() > deadline:
        return None, 0.0, 0.0, 0
    rec, _ = A.run_starts(gamma, r, ph0, h0, w0, n_steps=n_steps, max_period_steps=max_m, workers=1)
    arrays = {"labels": table.labels(rec), "steps": rec.steps, "period": rec.period, "code": rec.code}
    if store is not None:
        store.write_chunk(chunk_id, start, arrays)
    return arrays, _time.perf_counter() - t0, _time.process_time() - c0, int(rec.computed)


def _table_digest(table) -> str:
    return hashlib.sha256(json.dumps(table.to_dict(), sort_keys=True).encode()).hexdigest()


def basins(gamma: float, *, effects: Effects | None = None, phase=A.PHASE_RANGE, velocity=A.VELOCITY_RANGE,
           resolution=(256, 256), n_steps: int = BASIN_STEPS, max_period_steps: int = A.MAX_PERIOD_STEPS,
           census_resolution: int = CENSUS_RESOLUTION, chunk_size: int = DEFAULT_CHUNK_SIZE, executor=None,
           workers: int | None = None, progress: bool | None = None, store=None, resume: bool = False,
           max_seconds: float | None = None) -> BasinImage:
    """The basin image at Γ over take-off phase × take-off velocity (module docstring).

    Parameters
    ----------
    gamma : float
        Γ > 1.
    effects : Effects, optional
        The model (default the paper's r = 0); drag is refused (no closed-form step).
    phase : (float, float), default (0, 2π)
        Take-off phases, rad.
    velocity : (float, float), default (0, 2π)
        Take-off relative velocities, g/ω (lo >= 0).
    resolution : int or (int, int), default (256, 256)
        Pixels along phase and along velocity.
    n_steps : int, default :data:`BASIN_STEPS`
        Bound on the map steps per pixel.
    max_period_steps : int
        Largest period (map steps) detected in a pixel's records.
    census_resolution : int, default :data:`CENSUS_RESOLUTION`
        Starts per axis of the census that finds the attractors first.
    chunk_size : int, default :data:`DEFAULT_CHUNK_SIZE`
        Pixels per task; the result does not depend on it.
    executor, workers, progress
        As :func:`dynsys.sweep` (a process pool of all cores by default, or a dask client).
    store : str, os.PathLike or BasinStore, optional
        Where each finished chunk is written (a folder); ``resume=True`` continues it.
    max_seconds : float, optional
        Wall-clock bound: chunks not started by then are left out (unresolved, status
        ``TIME_LIMIT``; with a store, a resume completes them).

    Returns
    -------
    BasinImage

    Raises
    ------
    ParameterError
        Bad arguments (one line naming the argument); more memory than the limit; a store
        that holds something else.
    dynsys._interrupt.Interrupted
        On SIGINT/SIGTERM: the workers are stopped; the store keeps the finished chunks.
    """
    from dynsys.explore.sweeps import available_workers, map_tasks

    t0 = _time.perf_counter()
    from dynsys._validate import check_gamma
    from dynsys.step.limits import check_kernel_gamma

    gamma = check_kernel_gamma("gamma", check_gamma("gamma", gamma))
    effects = A._effects(effects)
    p = A._range("phase", phase, phase=True)
    v = A._range("velocity", velocity, lo_min=0.0)
    n, m = A._shape("resolution", resolution)
    n_steps = check_positive_int("n_steps", n_steps)
    max_period_steps = check_positive_int("max_period_steps", max_period_steps)
    census_resolution = check_positive_int("census_resolution", census_resolution)
    chunk_size = check_positive_int("chunk_size", chunk_size)
    if workers is not None:
        workers = check_positive_int("workers", workers)
    from dynsys._budget import as_budget

    budget = as_budget(max_seconds)  # seconds, a shared Budget (a scene's), or None
    # wall-clock time (not monotonic): the deadline travels to the workers' processes
    deadline = _time.time() + budget.remaining() if budget.limited else None
    N = n * m
    nw = workers or available_workers()
    need = basin_memory(N, chunk_size, nw, max_period_steps)
    check_memory("resolution", (n, m), need, f"{n}×{m} pixels × 32 B, and {nw} worker(s) × a chunk of "
                                            f"{min(chunk_size, N)} starts ({format_bytes(need)} in all)")
    starts = A.Starts.grid((n, m), phase=p, velocity=v)
    store = _as_store(store)
    if store is not None and not store.lock_held:
        # one image per store, as one sweep per store: a second process is refused before its census
        with store_lock(store, what=f"basin image of {n}×{m} pixels at Γ = {gamma:g} (pid {os.getpid()})"):
            return basins(gamma, effects=effects, phase=p, velocity=v, resolution=(n, m), n_steps=n_steps,
                          max_period_steps=max_period_steps, census_resolution=census_resolution,
                          chunk_size=chunk_size, executor=executor, workers=workers, progress=progress, store=store,
                          resume=resume, max_seconds=budget)
    # 1. the attractors, from a census on a coarser grid of the same ranges
    cshape = (min(n, census_resolution), min(m, census_resolution))
    recs: list = []
    census = A.attractors(gamma, effects=effects, starts=A.Starts.grid(cshape, phase=p, velocity=v),
                          n_steps=n_steps, max_period_steps=max_period_steps, workers=workers,
                          max_seconds=budget, _records_out=recs)  # the image's one deadline covers its census too
    if cshape == (n, m) and store is None and census.status != Status.TIME_LIMIT:
        # the census ran exactly the image's starts (its grid is the image's): its labels are the image
        return _from_census(census, recs[0], p, v, n, m, n_steps, chunk_size, t0)
    table = census.match_table()
    # 2. the pixels, in chunks, labelled in the workers
    ph0, h0, w0 = starts.arrays(gamma)
    bounds = [(a, min(a + chunk_size, N)) for a in range(0, N, chunk_size)]
    if census.status == Status.TIME_LIMIT:
        # the budget ended the census: its table is partial, so no pixel is labelled against it and
        # the store is left as it was (a resume runs the whole census again and finds the same table)
        return _unlabelled(gamma, effects, p, v, n, m, census, n_steps, chunk_size, t0,
                           f"{n}×{m} pixels at Γ = {gamma:g}: {budget.argument} = {budget.max_seconds:g} s left all "
                           f"{len(bounds)} chunks out: it ended the census before the pixels ({census.message})"
                           + ("; nothing stored: resume runs the census again" if store is not None else ""))
    meta = {"format": _FORMAT, "gamma": gamma, "effects": effects.to_dict(), "velocity": v, "phase": p,
            "shape": [n, m], "n_steps": n_steps, "max_period_steps": max_period_steps,
            "census_resolution": census_resolution, "table_sha256": _table_digest(table)}
    meta = json.loads(json.dumps(meta))
    done = store.open(keys=np.ascontiguousarray(starts.phase), n_steps=n_steps, chunk_size=chunk_size, meta=meta,
                      resume=bool(resume)) if store is not None else set()
    done = {c for c in done if 0 <= c < len(bounds)}
    out = {k: np.full(N, A.UNRESOLVED if k == "labels" else (-1 if k == "code" else 0), dtype=np.int64)
           for k in _CHUNK_ARRAYS}
    def read_back(cid):
        a, b = bounds[cid]
        arr = store.read_chunk(cid)
        if int(arr.get("start", a)) != a or any(np.shape(arr[k]) != (b - a,) for k in _CHUNK_ARRAYS):
            raise ParameterError("store", store.path, f"chunk {cid} does not match the image")
        for k in _CHUNK_ARRAYS:
            out[k][a:b] = arr[k]

    for cid in sorted(done):
        read_back(cid)
    got = set()  # chunks of this call collected from the workers
    todo = [c for c in range(len(bounds)) if c not in done]
    r = effects.restitution
    args = [(store, c, bounds[c][0], gamma, r, ph0[bounds[c][0]:bounds[c][1]], h0[bounds[c][0]:bounds[c][1]],
             w0[bounds[c][0]:bounds[c][1]], n_steps, max_period_steps, table, deadline) for c in todo]
    acc = {"wall": 0.0, "cpu": 0.0, "steps": 0, "skipped": 0}

    def collect(i, res):
        arrays, wall, cpu, computed = res
        if arrays is None:
            acc["skipped"] += 1
            return
        a, b = bounds[todo[i]]
        for k in _CHUNK_ARRAYS:
            out[k][a:b] = arrays[k]
        got.add(todo[i])
        acc["wall"] += wall
        acc["cpu"] += cpu
        acc["steps"] += computed

    def warm():
        from dynsys.step.compiled import compile_entries

        compile_entries()  # before a fork pool starts: the workers inherit the compiled step

    from dynsys._budget import OutOfTime

    try:
        map_tasks(_basin_chunk, args, sizes=[bounds[c][1] - bounds[c][0] for c in todo], executor=executor,
                  workers=workers, progress=progress, desc="basins", unit="start", warm=warm, on_result=collect,
                  max_seconds=budget)
    except OutOfTime as exc:
        # the pool was stopped at the deadline: the chunks it had not finished are left out
        # (as those a worker skipped itself), what finished is kept
        acc["skipped"] += len(todo) - len(exc.done)
        if store is not None:
            from dynsys._io import remove_temporaries

            remove_temporaries(store.path)  # a chunk a stopped worker was writing
            # a chunk a worker finished writing after the deadline stopped the collection is kept too
            for cid in missed_chunks(store, done | got, len(bounds)):
                read_back(cid)
                acc["skipped"] -= 1
    except KeyboardInterrupt as exc:
        note = "basin image interrupted: nothing kept (pass store= to make it resumable)"
        if store is not None:
            from dynsys._io import remove_temporaries

            remove_temporaries(store.path)
            note = (f"basin image interrupted: {len(store.completed())} of {len(bounds)} chunks kept in "
                    f"{store.path}; resume with resume=True")
            close_store(store, Status.INTERRUPTED, note)
        raise interrupted(exc, note) from None
    except BaseException as exc:
        close_store(store, Status.FAILED, f"{type(exc).__name__}: {exc}")
        raise
    # 3. pixels no known attractor claims: placed by the census's classifier (deterministic: index order)
    labels = out["labels"]
    reasons: dict = {}
    left = np.flatnonzero((labels == A.UNRESOLVED) & (out["code"] == 0))
    found = A._found_of(census.attractors, census.grid)
    if left.size:
        rec, _ = A.run_starts(gamma, r, ph0[left], h0[left], w0[left], n_steps=n_steps,
                              max_period_steps=max_period_steps, workers=workers)
        cls = A._Classifier(A.mapper(None, None, effects), gamma, census.grid, max_period_steps, None, found,
                            workers=workers)
        sub = np.full(left.size, A.UNRESOLVED, dtype=np.int64)
        cls.place(rec, sub, reasons)
        labels[left] = sub
        found = cls.found
    bad = np.flatnonzero(out["code"] != 0)
    for i in bad:
        c = int(out["code"][i])
        why = "not run: time limit" if c < 0 else A._step_failure(c)
        reasons[why] = reasons.get(why, 0) + 1
    atts, new_labels = A._records(found, starts, labels, out["steps"], gamma, effects, A.CENSUS_LYAPUNOV_STEPS,
                                  census.grid, reasons)
    n_unres = int(np.count_nonzero(new_labels == A.UNRESOLVED))
    timed_out = acc["skipped"] > 0 or any("time limit" in k for k in reasons)
    status = Status.TIME_LIMIT if timed_out else (Status.PARTIAL if n_unres else Status.COMPLETED)
    msg = (f"{n}×{m} pixels at Γ = {gamma:g}" + (f", r = {r:g}" if r else "") + ": "
           + ", ".join(f"{a.signature} {a.fraction:.2%}" for a in atts) + f"; unresolved {n_unres / N:.2%}"
           + (f" ({A._reasons_text(reasons)})" if reasons else "")
           + f"; {left.size} pixels placed after the census's table")
    if done:
        msg += f"; resumed: {len(done)} of {len(bounds)} chunks read back"
    if acc["skipped"]:
        msg += f"; {budget.argument} = {budget.max_seconds:g} s left {acc['skipped']} of {len(bounds)} chunks out"
    if store is not None:
        store.close(status=str(status), message=msg)
    return BasinImage(gamma=gamma, effects=effects, engine="kernel", phase=A._centres(*p, n),
                      velocity=A._centres(*v, m), labels=new_labels.reshape(n, m), steps=out["steps"].reshape(n, m),
                      period=out["period"].reshape(n, m), attractors=atts, census=census, unresolved=reasons,
                      status=status, message=msg, n_steps=n_steps, chunk_size=chunk_size,
                      elapsed_s=_time.perf_counter() - t0, worker_s=acc["wall"], worker_cpu_s=acc["cpu"],
                      steps_computed=acc["steps"])


def _unlabelled(gamma, effects, p, v, n, m, census, n_steps, chunk_size, t0, msg) -> BasinImage:
    """The image of a run whose budget ended during the census: every pixel unresolved, not run."""
    N = n * m
    return BasinImage(gamma=gamma, effects=effects, engine="kernel", phase=A._centres(*p, n),
                      velocity=A._centres(*v, m), labels=np.full((n, m), A.UNRESOLVED, dtype=np.int64),
                      steps=np.zeros((n, m), dtype=np.int64), period=np.zeros((n, m), dtype=np.int64), attractors=(),
                      census=census, unresolved={"not run: time limit": N}, status=Status.TIME_LIMIT, message=msg,
                      n_steps=n_steps, chunk_size=chunk_size, elapsed_s=_time.perf_counter() - t0, worker_s=0.0,
                      worker_cpu_s=0.0, steps_computed=0)
