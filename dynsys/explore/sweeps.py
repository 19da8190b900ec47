"""Γ sweeps: many Γ lanes at once, on all cores, on any executor.

Two methods compute the same impact sequence:

``"lanes"`` (default)
    A vectorised closed-form impact map.  After a completely inelastic impact the
    state is the impact phase alone (``docs/model.md``), and every departure
    happens inside the take-off window ``[tau_s, tau_e)`` with zero gap and zero
    relative velocity.  So each flight starts on a *convex* piece of the gap
    ``h(s)`` (``h'' = Γ sin(φ+s) - 1 > 0``) and then alternates concave /
    convex pieces whose ends are known in closed form,
    ``τ_e + 2πj - φ`` and ``τ_s + 2π(j+1) - φ``.  The landing (the first downward
    zero of ``h``, the paper's Eq. (3)/(10)) is found piece by piece for all Γ
    lanes at once with numpy:

    * a concave piece ``[a, b]`` with ``h(a) > 0`` holds a landing iff
      ``h(b) <= 0``; Newton started at ``b`` then converges monotonically
      (the tangent of a concave function lies above it) and quadratically (the
      root is simple: ``h' < 0`` there);
    * a convex piece holds one iff ``h`` reaches 0 before its minimum; Newton
      started at the piece's left end converges monotonically from the left if
      it does, and proves it does not (an iterate with ``h' >= 0``, or beyond the
      piece end) otherwise.

    No step size is involved, so a near-grazing landing cannot be stepped over.
    A lane whose Newton iteration does not settle within :data:`NEWTON_MAX_ITER`
    (a landing within ~1e-8 of tangency) falls back to the guaranteed bracketing
    solve of :func:`dynsys.step.flight.find_landing` for that one flight, and the
    number of fallbacks is reported.  The gap is evaluated in the
    cancellation-free form of :mod:`dynsys.step.flight`.
``"engine"``
    One :func:`dynsys.engines.engine.simulate` run per Γ (heyoka, or the closed-form
    engine), the reference the lanes are validated against.  Each worker
    process compiles the heyoka integrator once and reuses it for all its Γ.

Work is cut into chunks of :data:`DEFAULT_CHUNK_SIZE` Γ values whose layout
depends only on the number of Γ values and ``chunk_size``, never on the
executor, so the result is bit-for-bit the same on a local process pool, in
this process, or on a ``dask.distributed`` cluster.  Any object with a
``concurrent.futures``-style ``submit(fn, *args)`` returning futures with
``.result()`` is accepted as executor (``ProcessPoolExecutor``,
``dask.distributed.Client``, ...).

Units: phases in rad (τ = ωt), velocities in g/ω; :class:`SweepResult` converts
to SI with a :class:`dynsys.config.params.Drive`.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import json
import math
import os
import sys
import threading
import time as _time
from typing import Any, Callable, Sequence

import numpy as np

from dynsys.model import hybrid as model
from dynsys._validate import ParameterError, check_choice, check_gamma, check_nonnegative_int, check_positive_int
from dynsys.model.hybrid import TWO_PI
from dynsys.step.lanes import (  # noqa: F401  (the lane step lives in dynsys.step; re-exported here)
    CFUNC_UNROLL,
    KERNELS,
    LaneState,
    LaneStep,
    first_flight as _first_flight,
    initial_state as _initial_state,
    kernels as _kernels,
    lane_map,
    takeoff_params as _takeoff_params,
)
from dynsys.step.limits import NEWTON_MAX_ITER, check_kernel_gamma  # noqa: F401
from dynsys.model.records import Start, Status, summarize_array

__all__ = [
    "DEFAULT_IMPACTS",
    "DEFAULT_TRANSIENT",
    "DEFAULT_CHUNK_SIZE",
    "NEWTON_MAX_ITER",
    "METHODS",
    "LaneState",
    "LaneRecords",
    "SweepResult",
    "KERNELS",
    "CFUNC_UNROLL",
    "lane_map",
    "run_lanes",
    "sweep",
    "load_sweep",
    "gamma_grid",
    "available_workers",
    "map_tasks",
]

DEFAULT_IMPACTS: int = 500
"""Impacts recorded per Γ by default (after the transient)."""

DEFAULT_TRANSIENT: int = 500
"""Impacts discarded per Γ by default before recording."""

DEFAULT_CHUNK_SIZE: int = 256
"""Γ values per chunk of work (one task of the executor).  Large enough that
numpy's per-call overhead is amortised over the lanes, small enough to feed two
cores with a few chunks for a 1000-value sweep."""

METHODS = ("lanes", "engine")

@dataclasses.dataclass(frozen=True, kw_only=True)
class LaneRecords:
    """Impacts of many Γ lanes, arrays of shape (n_gamma, n_impacts).

    Attributes
    ----------
    gamma : ndarray, shape (n_gamma,)
    phase : ndarray
        Impact phase mod 2π, rad.
    cycle : ndarray of int64
        Plate cycle of each impact.
    v_rel : ndarray
        V⁻ - u, g/ω.
    stuck : ndarray of bool
    flight : ndarray
        Duration of the flight ending at the impact, rad.
    ok : ndarray of bool, shape (n_gamma,)
        The lane produced all impacts.
    fallbacks : int
        Flights solved by the scalar bracketing fallback.
    """

    gamma: np.ndarray
    phase: np.ndarray
    cycle: np.ndarray
    v_rel: np.ndarray
    stuck: np.ndarray
    flight: np.ndarray
    ok: np.ndarray
    fallbacks: int = 0


def run_lanes(
    gammas, *, n_impacts: int, transient: int = 0, start: Start | None = None, kernel: str = "cfunc",
    impact_law=None,
) -> LaneRecords:
    """Iterate :func:`lane_map` for many Γ at once in this process.

    Parameters
    ----------
    gammas : array_like
        Γ values (> 1).
    n_impacts : int
        Impacts recorded per lane, after ``transient`` (bounds the loop).
    transient : int, default 0
    start : Start, optional
        Initial condition (default at rest on the plate at phase 0, as
        :func:`dynsys.engines.engine.simulate`).  A start above the plate is flown to
        its first landing with :func:`dynsys.step.flight.find_landing`.
    kernel : {"cfunc", "numpy"}, default "cfunc"
        See :func:`lane_map`.
    impact_law : ImpactLaw, optional
        See :func:`lane_map` (the lanes serve r = 0).

    Returns
    -------
    LaneRecords
    """
    g = np.asarray(gammas, dtype=float).reshape(-1)
    for x in g:
        check_kernel_gamma("gamma", float(x))
    n_impacts = check_positive_int("n_impacts", n_impacts)
    transient = check_nonnegative_int("transient", transient)
    start = start if start is not None else Start()
    n = g.shape[0]
    # filled one impact (a row) at a time, contiguous; returned as (n_gamma, n_impacts)
    shape = (n_impacts, n)
    out_ph = np.empty(shape)
    out_cy = np.empty(shape, dtype=np.int64)
    out_w = np.empty(shape)
    out_st = np.empty(shape, dtype=bool)
    out_fl = np.empty(shape)
    ok = np.ones(n, dtype=bool)
    fallbacks = 0
    state = _initial_state(g, start)
    i0 = 0
    if state is None:
        # first flight from a height: scalar, then the lanes take over
        step = _first_flight(g, start)
        fallbacks += n
        i0 = 1
        if transient == 0:
            _store(step, 0, out_ph, out_cy, out_w, out_st, out_fl)
        state = step.next
        ok &= ~step.failed
    total = n_impacts + transient
    for i in range(i0, total):  # bounded: one impact per lane per pass
        step = lane_map(state, kernel=kernel, impact_law=impact_law)
        fallbacks += step.fallbacks
        ok &= ~step.failed
        j = i - transient
        if j >= 0:
            _store(step, j, out_ph, out_cy, out_w, out_st, out_fl)
        state = step.next
        if step.failed.any():
            # freeze failed lanes at a harmless take-off so the others go on
            state = LaneState(
                gamma=g,
                phase=np.where(step.failed, _takeoff_params(g)[0], state.phase),
                cycle=np.where(step.failed, 0, state.cycle),
            )
    t = np.ascontiguousarray
    return LaneRecords(gamma=g, phase=t(out_ph.T), cycle=t(out_cy.T), v_rel=t(out_w.T), stuck=t(out_st.T),
                       flight=t(out_fl.T), ok=ok, fallbacks=fallbacks)


def _store(step, j, ph, cy, w, st, fl):
    ph[j] = step.phase
    cy[j] = step.cycle
    w[j] = step.v_rel
    st[j] = step.stuck
    fl[j] = step.flight


# -----------------------------------------------------------------------------
# per-Γ engine runs (reference method)
# -----------------------------------------------------------------------------


def _run_engine_chunk(gammas, n_impacts, transient, start, engine) -> LaneRecords:
    from dynsys.engines.engine import simulate

    g = np.asarray(gammas, dtype=float)
    n = g.shape[0]
    shape = (n, n_impacts)
    ph = np.full(shape, np.nan)
    cy = np.zeros(shape, dtype=np.int64)
    w = np.full(shape, np.nan)
    st = np.zeros(shape, dtype=bool)
    fl = np.full(shape, np.nan)
    ok = np.zeros(n, dtype=bool)
    for i, x in enumerate(g):
        res = simulate(float(x), n_impacts=n_impacts, transient=transient, start=start, engine=engine)
        r = res.impacts
        m = len(r)
        ph[i, :m], cy[i, :m], w[i, :m], st[i, :m], fl[i, :m] = r.phase, r.cycle, r.v_rel, r.stuck, r.flight_duration
        ok[i] = res.ok and m == n_impacts
    return LaneRecords(gamma=g, phase=ph, cycle=cy, v_rel=w, stuck=st, flight=fl, ok=ok)


def _chunk_task(method, gammas, n_impacts, transient, start, engine, kernel="cfunc"):
    """One unit of work (top level, so it pickles to worker processes)."""
    t0 = _time.perf_counter()
    c0 = _time.process_time()
    if method == "lanes":
        rec = run_lanes(gammas, n_impacts=n_impacts, transient=transient, start=start, kernel=kernel)
    else:
        rec = _run_engine_chunk(gammas, n_impacts, transient, start, engine)
    return rec, _time.perf_counter() - t0, _time.process_time() - c0


# -----------------------------------------------------------------------------
# the sweep
# -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, kw_only=True)
class SweepResult:
    """Impacts of a Γ sweep.

    Attributes
    ----------
    gamma : ndarray, shape (n_gamma,)
    phase, v_rel, flight : ndarray, shape (n_gamma, n_impacts)
        Impact phase (rad), relative landing velocity V⁻ - u (g/ω), duration of
        the flight ending at the impact (rad).
    cycle : ndarray of int64
    stuck : ndarray of bool
    ok : ndarray of bool, shape (n_gamma,)
    method : str
    n_impacts, transient : int
    fallbacks : int
        Flights the lanes method solved with the scalar bracketing fallback.
    elapsed_s : float
        Wall time of the sweep, s.
    worker_s : float
        Sum of the workers' wall times on their tasks, s.
    worker_cpu_s : float
        Sum of the workers' CPU times on their tasks, s (less than ``worker_s``
        when the machine is shared).
    scene : str
        Text of the scene that made the sweep ("" if none).
    status : Status
        ``Status.COMPLETED`` or ``Status.PARTIAL`` (some lane did not finish).
    message : str
    """

    gamma: np.ndarray
    phase: np.ndarray
    cycle: np.ndarray
    v_rel: np.ndarray
    stuck: np.ndarray
    flight: np.ndarray
    ok: np.ndarray
    method: str
    n_impacts: int
    transient: int
    fallbacks: int = 0
    elapsed_s: float = 0.0
    worker_s: float = 0.0
    worker_cpu_s: float = 0.0
    scene: str = ""
    status: Status = Status.COMPLETED
    message: str = ""

    def __post_init__(self):
        object.__setattr__(self, "status", Status(self.status))  # a saved file stores the string value

    def __repr__(self) -> str:
        return (f"SweepResult({self.gamma.size} Γ in [{self.gamma.min():.6g}, {self.gamma.max():.6g}] × "
                f"{self.n_impacts} impacts, status={self.status!s}, method={self.method!r}, "
                f"phase {summarize_array(self.phase)}, ok {summarize_array(self.ok)}, elapsed {self.elapsed_s:.3g} s)"
                if self.gamma.size else f"SweepResult(0 Γ, status={self.status!s})")

    def to_dict(self) -> dict:
        """JSON-ready summary (no per-impact arrays: :meth:`save` writes those): Γ grid,
        sizes, status (string value), message, method, counts and timings (s)."""
        return {"gamma": self.gamma.tolist(), "n_gamma": int(self.gamma.size), "n_impacts": self.n_impacts,
                "transient": self.transient, "method": self.method, "status": self.status.value,
                "message": self.message, "lanes_ok": int(np.count_nonzero(self.ok)), "fallbacks": self.fallbacks,
                "elapsed_s": self.elapsed_s, "worker_s": self.worker_s, "worker_cpu_s": self.worker_cpu_s}

    # -- derived quantities (dimensionless; g/ω) -------------------------------
    @property
    def v_plate(self) -> np.ndarray:
        """Plate velocity u = Γ cos(phase) at each impact, g/ω (Eq. (5)/(12))."""
        return self.gamma[:, None] * np.cos(self.phase)

    @property
    def v_ball(self) -> np.ndarray:
        """Ball velocity before impact V⁻ = u + (V⁻ - u), g/ω (Eq. (4)/(11))."""
        return self.v_plate + self.v_rel

    @property
    def rebound_velocity(self) -> np.ndarray:
        """Velocity with which the ball leaves the plate after each impact, g/ω.

        The plate velocity u for an instantaneous collision; the take-off
        velocity ``V_s = sqrt(Γ² - 1)`` (Eq. (2)) after a sticking one.
        """
        vs = np.sqrt((self.gamma - 1.0) * (self.gamma + 1.0))[:, None]
        return np.where(self.stuck, vs, self.v_plate)

    def quantity(self, name: str) -> np.ndarray:
        """A per-impact array by name: ``rebound_velocity``, ``impact_phase``,
        ``impact_velocity`` (V⁻), ``relative_velocity`` (V⁻ - u) or ``plate_velocity``."""
        check_choice("quantity", name, QUANTITIES)
        return {
            "rebound_velocity": lambda: self.rebound_velocity,
            "impact_phase": lambda: self.phase,
            "impact_velocity": lambda: self.v_ball,
            "relative_velocity": lambda: self.v_rel,
            "plate_velocity": lambda: self.v_plate,
        }[name]()

    def save(self, path) -> str:
        """Write the sweep to ``path`` (.npz) with its scene text embedded; returns the path."""
        meta = {
            "method": self.method,
            "n_impacts": self.n_impacts,
            "transient": self.transient,
            "fallbacks": self.fallbacks,
            "elapsed_s": self.elapsed_s,
            "worker_s": self.worker_s,
            "worker_cpu_s": self.worker_cpu_s,
            "status": self.status,
            "message": self.message,
            "format": _FORMAT,
        }
        path = os.fspath(path)
        np.savez_compressed(
            path,
            gamma=self.gamma,
            phase=self.phase,
            cycle=self.cycle,
            v_rel=self.v_rel,
            stuck=self.stuck,
            flight=self.flight,
            ok=self.ok,
            scene=np.array(self.scene),
            meta=np.array(json.dumps(meta)),
        )
        return path if path.endswith(".npz") else path + ".npz"

    def equal(self, other: "SweepResult") -> bool:
        """Bit-for-bit equality of all arrays (NaN equal to NaN)."""
        return all(
            np.array_equal(getattr(self, f), getattr(other, f), equal_nan=f not in ("cycle", "stuck", "ok"))
            for f in ("gamma", "phase", "cycle", "v_rel", "stuck", "flight", "ok")
        )

    def to_xarray(self, *, quantities=()):
        """This sweep as a labelled ``xarray.Dataset`` (coordinates Γ and impact index, units as attributes).

        See :func:`dynsys.explore.labelled.sweep_to_xarray`; needs ``pip install dynsys[data]``.
        """
        from dynsys.explore.labelled import sweep_to_xarray

        return sweep_to_xarray(self, quantities=quantities)


QUANTITIES = ("rebound_velocity", "impact_phase", "impact_velocity", "relative_velocity", "plate_velocity")
_FORMAT = "dynsys-sweep-1"


def load_sweep(path) -> SweepResult:
    """Re-open a sweep written by :meth:`SweepResult.save` (scene text included)."""
    with np.load(os.fspath(path), allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        if meta.get("format") != _FORMAT:
            raise ParameterError("path", os.fspath(path), f"not a {_FORMAT} file")
        return SweepResult(
            gamma=z["gamma"],
            phase=z["phase"],
            cycle=z["cycle"],
            v_rel=z["v_rel"],
            stuck=z["stuck"],
            flight=z["flight"],
            ok=z["ok"],
            scene=str(z["scene"]),
            method=meta["method"],
            n_impacts=meta["n_impacts"],
            transient=meta["transient"],
            fallbacks=meta["fallbacks"],
            elapsed_s=meta["elapsed_s"],
            worker_s=meta["worker_s"],
            worker_cpu_s=meta.get("worker_cpu_s", 0.0),
            status=meta["status"],
            message=meta["message"],
        )


def gamma_grid(lo: float, hi: float, n: int) -> np.ndarray:
    """``n`` equally spaced Γ in [lo, hi] (validated: 1 < lo <= hi)."""
    lo = check_gamma("gamma_min", lo)
    hi = check_gamma("gamma_max", hi)
    n = check_positive_int("resolution", n)
    if hi < lo:
        raise ParameterError("gamma_max", hi, f"must be >= gamma_min={lo!r}")
    return np.linspace(lo, hi, n) if n > 1 else np.array([lo])


def available_workers() -> int:
    """Cores this process may use (``os.sched_getaffinity`` where available)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def _want_progress(progress) -> bool:
    if progress is None:
        return sys.stderr.isatty()
    return bool(progress)


def sweep(
    gammas: Sequence[float],
    *,
    n_impacts: int = DEFAULT_IMPACTS,
    transient: int = DEFAULT_TRANSIENT,
    start: Start | None = None,
    method: str = "lanes",
    engine: str = "heyoka",
    kernel: str = "cfunc",
    executor: Any = None,
    workers: int | None = None,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    progress: bool | None = None,
    scene: str = "",
) -> SweepResult:
    """Impacts at many Γ, in parallel.

    Parameters
    ----------
    gammas : sequence of float
        Γ values (> 1), dimensionless.
    n_impacts : int, default :data:`DEFAULT_IMPACTS` (500)
        Impacts recorded per Γ after the transient.
    transient : int, default :data:`DEFAULT_TRANSIENT` (500)
    start : Start, optional
        Initial condition, the same for every Γ (default at rest at phase 0).
    method : {"lanes", "engine"}, default "lanes"
        Vectorised closed-form lanes, or one engine run per Γ (module docstring).
    engine : {"heyoka", "kernel"}, default "heyoka"
        Engine of the ``"engine"`` method (as :func:`dynsys.engines.engine.simulate`).
    kernel : {"cfunc", "numpy"}, default "cfunc"
        Newton backend of the ``"lanes"`` method (:func:`lane_map`).
    executor : concurrent.futures-style executor, optional
        Anything with ``submit(fn, *args)`` (``ProcessPoolExecutor``,
        ``dask.distributed.Client``).  Default: a process pool of ``workers``
        processes, or this process if ``workers == 1`` or there is one chunk.
    workers : int, optional
        Processes of the default pool (default: all cores available).
    chunk_size : int, default :data:`DEFAULT_CHUNK_SIZE` (256)
        Γ values per task.  The chunk layout alone fixes the arithmetic, so any
        executor gives the same bits for the same ``chunk_size``.
    progress : bool, optional
        tqdm progress bar on stderr (default: only if stderr is a terminal).
    scene : str
        Scene text stored with the result (see :mod:`dynsys.explore.scenes`).

    Returns
    -------
    SweepResult
    """
    g = np.asarray(gammas, dtype=float).reshape(-1)
    if g.size == 0:
        raise ParameterError("gammas", list(gammas), "must hold at least one Γ")
    for x in g:
        check_gamma("gamma", float(x))
    n_impacts = check_positive_int("n_impacts", n_impacts)
    transient = check_nonnegative_int("transient", transient)
    method = check_choice("method", method, METHODS)
    engine = check_choice("engine", engine, ("kernel", "heyoka", "closed-form"))
    kernel = check_choice("kernel", kernel, KERNELS)
    chunk_size = check_positive_int("chunk_size", chunk_size)
    if workers is not None:
        workers = check_positive_int("workers", workers)
    if start is None:
        start = Start()
    elif not isinstance(start, Start):
        raise ParameterError("start", start, "must be a dynsys.Start")
    chunks = [g[i : i + chunk_size] for i in range(0, g.size, chunk_size)]
    args = [(method, c, n_impacts, transient, start, engine, kernel) for c in chunks]

    warm = None
    if method == "lanes":
        # compile the lane kernels (~1 s with the heyoka import) once, before a
        # default (fork) pool starts: the workers inherit them instead of each
        # compiling its own (checked bit for bit in tests/test_sweep.py)
        def warm():
            _kernels(kernel)
    elif engine == "heyoka":
        def warm():
            import heyoka  # noqa: F401  (import once, inherited by the workers)
    t0 = _time.perf_counter()
    results = map_tasks(_chunk_task, args, sizes=[len(c) for c in chunks], executor=executor, workers=workers,
                        progress=progress, desc=f"sweep ({method})", unit="Γ", warm=warm)
    elapsed = _time.perf_counter() - t0
    recs = [r[0] for r in results]
    ok = np.concatenate([r.ok for r in recs])
    status = Status.COMPLETED if ok.all() else Status.PARTIAL
    message = "" if ok.all() else f"{int((~ok).sum())} of {ok.size} Γ values did not finish: see .ok"
    return SweepResult(
        gamma=g,
        phase=np.concatenate([r.phase for r in recs]),
        cycle=np.concatenate([r.cycle for r in recs]),
        v_rel=np.concatenate([r.v_rel for r in recs]),
        stuck=np.concatenate([r.stuck for r in recs]),
        flight=np.concatenate([r.flight for r in recs]),
        ok=ok,
        method=method,
        n_impacts=n_impacts,
        transient=transient,
        fallbacks=sum(r.fallbacks for r in recs),
        elapsed_s=elapsed,
        worker_s=sum(r[1] for r in results),
        worker_cpu_s=sum(r[2] for r in results),
        scene=scene,
        status=status,
        message=message,
    )


def map_tasks(
    fn: Callable,
    args: Sequence[tuple],
    *,
    sizes: Sequence[int] | None = None,
    executor: Any = None,
    workers: int | None = None,
    progress: bool | None = None,
    desc: str = "",
    unit: str = "it",
    warm: Callable | None = None,
) -> list:
    """``[fn(*a) for a in args]``, in parallel, results in the order of ``args``.

    Parameters
    ----------
    fn : callable
        A picklable (module-level) function.
    args : sequence of tuples
        Arguments of each task.
    sizes : sequence of int, optional
        Items per task, for the progress bar (default 1 each).
    executor : concurrent.futures-style executor, optional
        Anything with ``submit(fn, *args)`` returning futures with ``.result()``
        (``ProcessPoolExecutor``, ``dask.distributed.Client``).  Default: a
        process pool of ``workers`` processes (all cores), or this process for
        one worker or one task.
    workers : int, optional
    progress : bool, optional
        tqdm bar on stderr; default only when stderr is a terminal.
    warm : callable, optional
        Called in this process before the default pool forks its workers (e.g.
        to compile kernels once, which the forked workers then inherit).
    """
    sizes = list(sizes) if sizes is not None else [1] * len(args)
    own_pool = None
    ex = executor
    if ex is None:
        nw = workers if workers is not None else available_workers()
        nw = min(nw, len(args))
        if nw > 1:
            import multiprocessing

            if warm is not None and multiprocessing.get_start_method(allow_none=False) == "fork":
                warm()
            own_pool = cf.ProcessPoolExecutor(max_workers=nw)
            ex = own_pool
    results: list = [None] * len(args)
    bar = None
    if _want_progress(progress):
        from tqdm.auto import tqdm

        bar = tqdm(total=int(sum(sizes)), desc=desc, unit=unit, file=sys.stderr)
    try:
        if ex is None:
            for i, a in enumerate(args):
                results[i] = fn(*a)
                if bar is not None:
                    bar.update(sizes[i])
        else:
            futs = [ex.submit(fn, *a) for a in args]
            order = {id(f): i for i, f in enumerate(futs)}
            it = cf.as_completed(futs) if all(isinstance(f, cf.Future) for f in futs) else _completed_any(futs)
            for f in it:
                i = order[id(f)]
                results[i] = f.result()
                if bar is not None:
                    bar.update(sizes[i])
    finally:
        if bar is not None:
            bar.close()
        if own_pool is not None:
            own_pool.shutdown()
    return results


def _completed_any(futs):
    """Futures of another library (dask): use its as_completed if it has one."""
    try:
        from distributed import as_completed  # type: ignore

        return as_completed(futs)
    except Exception:  # pragma: no cover - non-dask foreign futures
        return iter(futs)
