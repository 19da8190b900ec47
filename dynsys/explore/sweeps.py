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
    A lane whose Newton iteration does not settle within :data:`dynsys.step.limits.NEWTON_MAX_ITER`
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
import contextlib
import dataclasses
import hashlib
import json
import os
import time as _time
from typing import Any, Callable, Sequence

import numpy as np

from dynsys._validate import (ParameterError, check_choice, check_gamma, check_nonnegative_int, check_positive_int,
                              check_real_array)
from dynsys.step.lanes import (  # noqa: F401  (the lane step lives in dynsys.step; re-exported here)
    CFUNC_UNROLL,
    KERNELS,
    LaneState,
    check_kernel,
    check_lane_law,
    LaneStep,
    first_flight as _first_flight,
    initial_state as _initial_state,
    kernels as _kernels,
    lane_map,
    takeoff_params as _takeoff_params,
)
from dynsys.step.limits import NEWTON_MAX_ITER, check_kernel_gamma  # noqa: F401
from dynsys.results import Array, Optional, Record, Result, record_from_dict
from dynsys.model.records import Start, Status, summarize_array
from dynsys._progress import progress_bar
from dynsys._interrupt import interrupted, register_children, unregister_children, worker_init
from dynsys._io import atomic_path
from dynsys._limits import check_engine_gamma, check_memory
from dynsys.explore.store import CHUNK_ARRAYS, ChunkStore, close_store, missed_chunks, store_lock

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
    "NpzChunkStore",
    "sweep_memory",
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

@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class _LaneArrays:
    """The per-lane arrays of every Γ sweep record (:data:`dynsys.explore.store.CHUNK_ARRAYS` and Γ):
    the fields :class:`LaneRecords` and :class:`SweepResult` share, in this order."""

    gamma: np.ndarray
    phase: np.ndarray
    cycle: np.ndarray
    v_rel: np.ndarray
    stuck: np.ndarray
    flight: np.ndarray
    ok: np.ndarray


@dataclasses.dataclass(frozen=True, kw_only=True)
class LaneRecords(_LaneArrays):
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
        Flights the vectorised kernels handed to the scalar solve (0 with ``"numba"``,
        which runs the scalar solve for every flight).
    kernel : str
        The lane kernel that ran (:data:`KERNELS`; "" for engine runs).
    kind : ndarray of uint8 or None
        Impact kinds (:data:`dynsys.model.records.KIND_LETTERS`: I, S, C, c); None: from ``stuck``.
    """

    fallbacks: int = 0
    kernel: str = ""
    kind: np.ndarray | None = None


def run_lanes(
    gammas, *, n_impacts: int, transient: int = 0, start: Start | None = None, kernel: str | None = None,
    impact_law=None, effects=None,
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
    kernel : {"numba", "cfunc", "numpy"}, optional
        See :func:`lane_map` (default ``"numba"`` if importable, else ``"cfunc"``).
        ``"numba"`` runs each lane's whole impact sequence in compiled code: the
        kernel engine's run (:func:`dynsys.step.kernel.lanes_core`), for every
        closed-form effect (restitution with the chatter rule).  The vectorised
        ``"cfunc"`` and ``"numpy"`` kernels serve the paper's model (r = 0).
    impact_law : ImpactLaw, optional
        The impact law (its restitution and window rule; a custom ``departs`` runs
        on the ``"numba"`` kernel's Python form).
    effects : Effects, optional
        The model (default the paper's); drag has no closed form (use method
        ``"engine"`` with heyoka).

    Returns
    -------
    LaneRecords
    """
    g = _gamma_array(gammas)
    for x in g:
        check_kernel_gamma("gamma", float(x))
    n_impacts = check_positive_int("n_impacts", n_impacts)
    transient = check_nonnegative_int("transient", transient)
    start = start if start is not None else Start()
    kernel = check_kernel(kernel)
    law = lane_law(impact_law, effects)
    if kernel == "numba":
        return _run_lanes_core(g, n_impacts, transient, start, law)
    check_lane_law(law)
    impact_law = law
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
                       flight=t(out_fl.T), ok=ok, fallbacks=fallbacks, kernel=kernel)


def lane_law(impact_law=None, effects=None):
    """The ImpactLaw of a lane run from ``impact_law`` and ``effects`` (they must agree; no drag)."""
    from dynsys.step.impact import check_same_restitution, impact_law_for

    if effects is not None and getattr(effects, "drag", None) is not None:
        raise ParameterError("effects", effects, "the lanes have no drag (no closed-form flight): use "
                                                 "method='engine' with engine='heyoka'")
    law = impact_law_for(impact_law if impact_law is not None else effects)
    check_same_restitution(impact_law, law, effects)
    return law


def _run_lanes_core(g, n_impacts, transient, start, law) -> LaneRecords:
    """Every lane's run on :func:`dynsys.step.kernel.lanes_core` (compiled when the work repays it)."""
    from dynsys.model.chatter import CHATTER_TOL, MAX_CHATTER_IMPACTS
    from dynsys.step import compiled, kernel as K

    n = g.shape[0]
    if K.custom_departs(law):
        fn = K.core_for(law, K.lanes_core)
    else:
        fn = compiled.kernels(n * (n_impacts + transient)).lanes
    out = compiled.outputs_run((n, n_impacts))
    code = np.zeros(n, dtype=np.int64)
    n_rec = np.zeros(n, dtype=np.int64)
    cycles = np.zeros(n)
    k0, ph0, on_plate, landing, h0, w0 = start.core_state()
    max_cycles = _default_lane_cycles(float(g.max()), n_impacts + transient, law.restitution)
    fn(np.ascontiguousarray(g, dtype=np.float64), law.restitution, CHATTER_TOL, MAX_CHATTER_IMPACTS, ph0, int(k0),
       h0, w0, on_plate, landing, transient, max_cycles, *out, code, n_rec, cycles, np.empty((4, n_impacts + 1)))
    ph, cy, w, kind, fl, stick, _dep, _ch = out
    ok = (code == K.STEP_OK) & (n_rec == n_impacts)
    bad = ~ok
    if bad.any():
        # a lane that did not finish: its unrecorded impacts are NaN (as the vectorised kernels leave them)
        idx = np.arange(n_impacts)[None, :] >= n_rec[:, None]
        for a in (ph, w, fl):
            a[idx] = np.nan
        cy[idx] = 0
    kind = kind.astype(np.uint8)
    stuck = (kind == K.KIND_S) | (stick > 0.0)
    return LaneRecords(gamma=g, phase=ph, cycle=cy, v_rel=w, stuck=stuck, flight=fl, ok=ok, kernel="numba",
                       kind=kind)


def _default_lane_cycles(gamma_max, n, r):
    from dynsys.engines.runlog import default_max_cycles

    return default_max_cycles(gamma_max, n, r)


def _store(step, j, ph, cy, w, st, fl):
    ph[j] = step.phase
    cy[j] = step.cycle
    w[j] = step.v_rel
    st[j] = step.stuck
    fl[j] = step.flight


# -----------------------------------------------------------------------------
# per-Γ engine runs (reference method)
# -----------------------------------------------------------------------------


def _run_engine_chunk(gammas, n_impacts, transient, start, engine, effects=None, budget=None) -> LaneRecords | None:
    """One engine run per Γ; None if the budget ended one of them (the chunk is then not finished)."""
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
        if budget is not None and budget.expired():
            return None
        kw = {} if effects is None or effects.is_paper else {"effects": effects}
        res = simulate(float(x), n_impacts=n_impacts, transient=transient, start=start, engine=engine,
                       max_seconds=budget, **kw)
        if res.bound_reached == "seconds":
            return None
        r = res.impacts
        m = len(r)
        ph[i, :m], cy[i, :m], w[i, :m], st[i, :m], fl[i, :m] = r.phase, r.cycle, r.v_rel, r.stuck, r.flight_duration
        ok[i] = res.ok and m == n_impacts
    return LaneRecords(gamma=g, phase=ph, cycle=cy, v_rel=w, stuck=st, flight=fl, ok=ok)


def _chunk_task(method, gammas, n_impacts, transient, start, engine, kernel=None, effects=None, budget=None):
    """One unit of work (top level, so it pickles to worker processes); ``rec`` None if
    the budget ended it (the compiled lanes run a chunk to its end: only between chunks)."""
    t0 = _time.perf_counter()
    c0 = _time.process_time()
    if method == "lanes":
        rec = run_lanes(gammas, n_impacts=n_impacts, transient=transient, start=start, kernel=kernel,
                        effects=effects)
    else:
        rec = _run_engine_chunk(gammas, n_impacts, transient, start, engine, effects, budget)
    return rec, _time.perf_counter() - t0, _time.process_time() - c0


# -----------------------------------------------------------------------------
# the sweep
# -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class SweepResult(_LaneArrays, Result):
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
        ``"lanes"`` (every lane at once) or ``"engine"`` (one engine run per Γ): the route
        ``engine`` took (kept in saved files).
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
    kernel : str
        Lane kernel that ran (``"numba"``, ``"cfunc"``, ``"numpy"``; "" for the engine method).
    status : Status
        ``Status.COMPLETED`` or ``Status.PARTIAL`` (some lane did not finish).
    message : str
    effects : Effects or None
        The model the impacts belong to (None: the paper's).
    engine : str
        How the sweep ran (:data:`SWEEP_ENGINES`: ``"kernel"``, ``"heyoka"``, ``"cfunc"``,
        ``"numpy"``); read from ``method`` and ``kernel`` for files saved before it existed.
    """

    method: str
    n_impacts: int
    transient: int
    fallbacks: int = 0
    elapsed_s: float = 0.0
    worker_s: float = 0.0
    worker_cpu_s: float = 0.0
    scene: str = ""
    kernel: str = ""
    status: Status = Status.COMPLETED
    message: str = ""
    effects: Any = None
    engine: str = ""

    _figure = "dynsys.explore.plot:orbit_diagram"
    _fields = {"gamma": Array(np.float64), "phase": Array(np.float64, 2), "cycle": Array(np.int64, 2),
               "v_rel": Array(np.float64, 2), "stuck": Array(np.bool_, 2), "flight": Array(np.float64, 2),
               "ok": Array(np.bool_), "effects": Optional(Record("dynsys.config.effects:Effects"))}

    def __post_init__(self):
        object.__setattr__(self, "status", Status(self.status))  # a saved file stores the string value
        if not self.engine:  # a sweep saved before the one switch: its route names the engine
            eng = {"numba": "kernel", "cfunc": "cfunc", "numpy": "numpy"}.get(self.kernel, "kernel") \
                if self.method == "lanes" else "heyoka"
            object.__setattr__(self, "engine", eng)

    def __repr__(self) -> str:
        return (f"SweepResult({self.gamma.size} Γ in [{self.gamma.min():.6g}, {self.gamma.max():.6g}] × "
                f"{self.n_impacts} impacts, status={self.status!s}, method={self.method!r}, "
                f"phase {summarize_array(self.phase)}, ok {summarize_array(self.ok)}, elapsed {self.elapsed_s:.3g} s)"
                if self.gamma.size else f"SweepResult(0 Γ, status={self.status!s})")

    def to_dict(self, *, arrays: bool = True) -> dict:
        """JSON-ready dict: Γ grid, sizes, status (string value), message, engine, method, kernel,
        counts, timings (s), effects, the scene text and, with ``arrays`` (default), the
        per-impact arrays (``phase``, ``cycle``, ``v_rel``, ``stuck``, ``flight``: one list per Γ)
        and ``ok``; :meth:`from_dict` is its inverse.  ``arrays=False``: the summary only."""
        d = {"gamma": self.gamma.tolist(), "n_gamma": int(self.gamma.size), "n_impacts": self.n_impacts,
             "transient": self.transient, "engine": self.engine, "method": self.method, "kernel": self.kernel,
             "status": self.status.value, "message": self.message, "lanes_ok": int(np.count_nonzero(self.ok)),
             "fallbacks": self.fallbacks, "elapsed_s": self.elapsed_s, "worker_s": self.worker_s,
             "worker_cpu_s": self.worker_cpu_s, "effects": None if self.effects is None else self.effects.to_dict(),
             "scene": self.scene}
        if arrays:
            d.update({k: getattr(self, k).tolist() for k in CHUNK_ARRAYS})
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "SweepResult":
        """The sweep back from :meth:`to_dict` (with its arrays), equal field by field."""
        missing = [k for k in CHUNK_ARRAYS if k not in d]
        if missing and not isinstance(d, cls):
            raise ParameterError("d", sorted(d), f"holds no arrays {missing}: it is a to_dict(arrays=False) summary")
        return record_from_dict(cls, d)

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
        """A per-impact array by name (:data:`QUANTITIES`): ``rebound_velocity``, ``phase``
        (the impact phase, rad; ``impact_phase`` is its other name), ``impact_velocity`` (V⁻),
        ``relative_velocity`` (V⁻ - u) or ``plate_velocity``."""
        name = canonical_quantity(name)
        return {
            "rebound_velocity": lambda: self.rebound_velocity,
            "phase": lambda: self.phase,
            "impact_velocity": lambda: self.v_ball,
            "relative_velocity": lambda: self.v_rel,
            "plate_velocity": lambda: self.v_plate,
        }[name]()

    def save(self, path) -> str:
        """Write the sweep to ``path`` (.npz) with its scene text embedded; returns the path."""
        meta = {
            "engine": self.engine,
            "method": self.method,
            "kernel": self.kernel,
            "effects": None if self.effects is None else self.effects.to_dict(),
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
        if not path.endswith(".npz"):
            path += ".npz"
        # written under a temporary name and renamed when complete (dynsys._io)
        with atomic_path(path) as tmp:
            np.savez_compressed(
                tmp,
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
        return path

    def equal(self, other: "SweepResult") -> bool:
        """Bit-for-bit equality of all arrays (NaN equal to NaN)."""
        return all(
            np.array_equal(getattr(self, f), getattr(other, f), equal_nan=f not in ("cycle", "stuck", "ok"))
            for f in ("gamma", "phase", "cycle", "v_rel", "stuck", "flight", "ok")
        )

    def to_xarray(self, *, quantities=()):
        """This sweep as a labelled ``xarray.Dataset`` (coordinates Γ and impact index, units as attributes).

        See :func:`sweep_to_xarray`; needs ``pip install dynsys[data]``.
        """
        return sweep_to_xarray(self, quantities=quantities)


QUANTITIES = ("rebound_velocity", "phase", "impact_velocity", "relative_velocity", "plate_velocity")
"""Names of the per-impact quantities of a sweep (:meth:`SweepResult.quantity`), the same in
xarray views (:func:`dynsys.explore.labelled.sweep_to_xarray`), figures (``fig1_bifurcation``),
scenes (``[outputs.bifurcation] quantity``) and reports.  The impact phase is ``phase`` as in
every record (:class:`dynsys.ImpactRecords`); :data:`QUANTITY_ALIASES` are its other names."""

QUANTITY_ALIASES: dict[str, str] = {"impact_phase": "phase"}
"""Other names still accepted (scene files and figures used ``impact_phase``)."""


def canonical_quantity(name) -> str:
    """The :data:`QUANTITIES` name of ``name`` (an alias resolved); ParameterError if unknown."""
    name = QUANTITY_ALIASES.get(name, name) if isinstance(name, str) else name
    return check_choice("quantity", name, QUANTITIES)
_FORMAT = "dynsys-sweep-1"


def load_sweep(path) -> SweepResult:
    """Re-open a sweep written by :meth:`SweepResult.save` (scene text included).

    A missing, truncated or foreign file is a :class:`ParameterError` naming ``path``.
    """
    import zipfile

    p = os.fspath(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("format") != _FORMAT:
                raise ParameterError("path", p, f"not a {_FORMAT} file")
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
                kernel=meta.get("kernel", ""),
                engine=meta.get("engine", ""),
                effects=_effects_from(meta.get("effects")),
                n_impacts=meta["n_impacts"],
                transient=meta["transient"],
                fallbacks=meta["fallbacks"],
                elapsed_s=meta["elapsed_s"],
                worker_s=meta["worker_s"],
                worker_cpu_s=meta.get("worker_cpu_s", 0.0),
                status=meta["status"],
                message=meta["message"],
            )
    except ParameterError:
        raise
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise ParameterError("path", p, f"cannot read a complete {_FORMAT} file: {type(exc).__name__}: {exc}") \
            from None


# -----------------------------------------------------------------------------
# labelled views (xarray): dynsys.explore.labelled re-exports these
# -----------------------------------------------------------------------------

# names, dimensions and meanings of the chunk arrays: dynsys/explore/store.py
VARIABLE_ATTRS: dict[str, dict[str, str]] = {
    "phase": {"long_name": "impact phase mod 2π", "units": "rad"},
    "cycle": {"long_name": "whole plate cycles of the impact", "units": "1"},
    "v_rel": {"long_name": "landing relative velocity V⁻ − u", "units": "g/ω"},
    "stuck": {"long_name": "the impact sticks", "units": "1"},
    "flight": {"long_name": "duration of the flight ending at the impact", "units": "rad"},
    "ok": {"long_name": "the Γ lane finished all its impacts", "units": "1"},
    # derived quantities (SweepResult.quantity)
    "rebound_velocity": {"long_name": "velocity leaving the plate after the impact", "units": "g/ω"},
    "impact_phase": {"long_name": "impact phase mod 2π", "units": "rad"},  # the other name of "phase"
    "impact_velocity": {"long_name": "ball velocity before the impact V⁻", "units": "g/ω"},
    "relative_velocity": {"long_name": "landing relative velocity V⁻ − u", "units": "g/ω"},
    "plate_velocity": {"long_name": "plate velocity at the impact u = Γ cos φ", "units": "g/ω"},
}
"""``long_name`` and ``units`` of every variable a sweep dataset may hold."""

COORD_ATTRS: dict[str, dict[str, str]] = {
    "gamma": {"long_name": "acceleration Γ = Aω²/g", "units": "1"},  # short: xarray wraps labels at 30 characters
    "impact": {"long_name": "index of the recorded impact (after the transient)", "units": "1"},
}
"""Attributes of the coordinates of a sweep dataset."""

SWEEP_DIMS: dict[str, tuple[str, ...]] = {k: ("gamma",) if k == "ok" else ("gamma", "impact")
                                          for k in CHUNK_ARRAYS}
"""Dimensions of each chunk array in labelled views (:mod:`dynsys.explore.store`)."""

_SWEEP_META = ("engine", "method", "kernel", "n_impacts", "transient", "fallbacks", "elapsed_s", "worker_s", "worker_cpu_s",
               "status", "message", "scene")


def sweep_to_xarray(sw, *, quantities=()) -> "xarray.Dataset":
    """A :class:`~dynsys.explore.sweeps.SweepResult` as an ``xarray.Dataset``.

    Parameters
    ----------
    sw : SweepResult
    quantities : sequence of str, optional
        Derived per-impact quantities to add (names of
        :data:`dynsys.explore.sweeps.QUANTITIES`, e.g. ``"rebound_velocity"``),
        computed by :meth:`SweepResult.quantity`.

    Returns
    -------
    xarray.Dataset
        Coordinates ``gamma`` (Γ) and ``impact`` (0 .. n_impacts-1, after the
        transient); variables ``phase``, ``cycle``, ``v_rel``, ``stuck``,
        ``flight`` (gamma, impact) and ``ok`` (gamma), each with ``long_name``
        and ``units``; the sweep's settings and status as dataset attributes
        (``format``, method, kernel, n_impacts, transient, fallbacks, times in s,
        status, message, scene).  The arrays are the sweep's own (no copy).
    """
    try:
        import xarray as xr
    except ImportError:  # pragma: no cover - depends on the installation
        raise ImportError("labelled results need xarray: pip install 'dynsys[data]' (xarray, zarr, netCDF4)") from None
    n_g, n_i = sw.phase.shape
    data = {k: (SWEEP_DIMS[k], getattr(sw, k), dict(VARIABLE_ATTRS[k])) for k in CHUNK_ARRAYS}
    for q in quantities:
        q = canonical_quantity(q)
        if q not in data:  # "phase" is a chunk array already
            data[q] = (("gamma", "impact"), sw.quantity(q), dict(VARIABLE_ATTRS[q]))
    coords = {"gamma": ("gamma", sw.gamma, dict(COORD_ATTRS["gamma"])),
              "impact": ("impact", np.arange(n_i, dtype=np.int64), dict(COORD_ATTRS["impact"]))}
    from dynsys.results import attr_value, type_tag

    attrs = {"format": _FORMAT, "dynsys_type": type_tag(sw), **{k: getattr(sw, k) for k in _SWEEP_META},
             "effects": attr_value(None if sw.effects is None else sw.effects.to_dict())}
    attrs = {k: (int(v) if isinstance(v, (bool, np.bool_)) else v) for k, v in attrs.items()}  # netCDF: no bool attrs
    return xr.Dataset(data, coords=coords, attrs=attrs)


def sweep_from_xarray(ds):
    """The :class:`~dynsys.explore.sweeps.SweepResult` of a sweep dataset (reads lazy arrays).

    Accepts what :func:`sweep_to_xarray` makes and what :func:`dynsys.explore.labelled.load` opens (an
    ``.npz``, netCDF or Zarr sweep).  Settings come from the dataset
    attributes; a Zarr store's per-chunk ``chunk_fallbacks`` are summed.
    """
    a = ds.attrs
    if a.get("format") != _FORMAT:
        raise ParameterError("ds", a.get("format"), f"not a {_FORMAT} dataset (attribute 'format')")
    missing = [k for k in ("gamma",) + CHUNK_ARRAYS if k not in ds.variables]
    if missing:
        raise ParameterError("ds", sorted(ds.variables), f"a sweep dataset needs the variables {missing}")
    fallbacks = a.get("fallbacks")
    if fallbacks is None and "chunk_fallbacks" in ds:
        fallbacks = int(ds["chunk_fallbacks"].values.sum())
    return SweepResult(
        gamma=np.asarray(ds["gamma"].values),
        **{k: np.asarray(ds[k].values) for k in CHUNK_ARRAYS},
        method=str(a["method"]), kernel=str(a.get("kernel", "")), engine=str(a.get("engine", "")),
        n_impacts=int(a["n_impacts"]),
        transient=int(a["transient"]),
        fallbacks=int(fallbacks or 0), elapsed_s=float(a.get("elapsed_s", 0.0)),
        worker_s=float(a.get("worker_s", 0.0)), worker_cpu_s=float(a.get("worker_cpu_s", 0.0)),
        scene=str(a.get("scene", "")), status=Status(a.get("status", Status.COMPLETED)), message=str(a.get("message", "")),
        effects=_effects_from(json.loads(a["effects"])) if a.get("effects") else None,
    )



def _effects_from(d):
    """An Effects from its to_dict() (None stays None: the paper's model)."""
    if d is None:
        return None
    from dynsys.config.effects import Drag, Effects

    drag = d.get("drag")
    return Effects(restitution=d.get("restitution", 0.0), drag=None if drag is None else Drag(**drag))


def _gamma_array(gammas) -> np.ndarray:
    """Γ values as a flat float64 array, or a ParameterError naming ``gammas`` (strings refused,
    as :func:`dynsys.simulate` refuses them: :func:`dynsys._validate.check_real_array`)."""
    return check_real_array("gammas", gammas)


def gamma_grid(lo: float, hi: float, n: int) -> np.ndarray:
    """``n`` equally spaced Γ in [lo, hi] (validated: 1 < lo <= hi; the grid must fit in memory)."""
    lo = check_gamma("gamma_min", lo)
    hi = check_gamma("gamma_max", hi)
    n = check_positive_int("resolution", n)
    check_memory("resolution", n, 8.0 * n, f"{n} Γ values × 8 B")
    if hi < lo:
        raise ParameterError("gamma_max", hi, f"must be >= gamma_min={lo!r}")
    return np.linspace(lo, hi, n) if n > 1 else np.array([lo])


def available_workers() -> int:
    """Cores this process may use (``os.sched_getaffinity`` where available)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


# -----------------------------------------------------------------------------
# chunk stores (the ChunkStore interface is dynsys.explore.store)
# -----------------------------------------------------------------------------

_CHUNK_FORMAT = "dynsys-chunks-1"

_CHUNK_DTYPES = {"phase": np.float64, "cycle": np.int64, "v_rel": np.float64, "stuck": np.bool_,
                 "flight": np.float64, "ok": np.bool_}


def sweep_memory(n_gamma: int, n_impacts: int) -> int:
    """Bytes of the arrays of a sweep result: n_gamma × (n_impacts × per-impact itemsizes + ok + Γ)."""
    per_impact = sum(np.dtype(_CHUNK_DTYPES[k]).itemsize for k in CHUNK_ARRAYS if k != "ok")
    return int(n_gamma) * (int(n_impacts) * per_impact + np.dtype(np.bool_).itemsize + 8)


class NpzChunkStore:
    """A :class:`~dynsys.explore.store.ChunkStore` in a folder: one ``.npz`` per chunk.

    Layout of ``path/``: ``manifest.json`` (format, Γ count and SHA-256 of the
    Γ bytes, ``n_impacts``, ``chunk_size``, ``meta``, ``status``, ``message``),
    ``gamma.npy`` (the exact Γ), and ``chunk-NNNNNN.npz`` for every finished
    chunk (its arrays, ``start`` and ``fallbacks``).  Every file is written to a
    temporary name and renamed when complete (:mod:`dynsys._io`), so a chunk
    file that exists is complete and an interrupt loses at most the chunks in
    flight.  The store only holds a path, so it pickles to worker processes
    and dask workers (which then need the folder: local, or a shared file
    system); each chunk is its own file, so writers never contend.
    """

    folder_lock = True
    """:func:`dynsys.explore.sweeps.sweep` locks this store's folder while it runs
    (:class:`dynsys._io.FolderLock`): one sweep per store."""

    def __init__(self, path):
        self.path = os.fspath(path)

    def __repr__(self):
        return f"NpzChunkStore({self.path!r})"

    def _chunk_path(self, chunk_id: int) -> str:
        return os.path.join(self.path, f"chunk-{int(chunk_id):06d}.npz")

    def _manifest(self) -> dict | None:
        mp = os.path.join(self.path, "manifest.json")
        if not os.path.exists(mp):
            return None
        try:
            with open(mp, encoding="utf-8") as f:
                return json.load(f)
        except (OSError, ValueError) as exc:
            raise ParameterError("store", self.path, f"unreadable manifest.json ({exc})") from None

    def _write_manifest(self, man: dict) -> None:
        from dynsys._io import atomic_write_text

        atomic_write_text(os.path.join(self.path, "manifest.json"), json.dumps(man, indent=1, sort_keys=True))

    def completed(self) -> set[int]:
        """Ids of the chunk files present (each complete: written atomically)."""
        out = set()
        if os.path.isdir(self.path):
            for name in os.listdir(self.path):
                if name.startswith("chunk-") and name.endswith(".npz"):
                    with contextlib.suppress(ValueError):
                        out.add(int(name[6:-4]))
        return out

    def open(self, *, gammas, n_impacts, chunk_size, meta, resume):
        g = np.ascontiguousarray(gammas, dtype=np.float64)
        digest = hashlib.sha256(g.tobytes()).hexdigest()
        want = {"format": _CHUNK_FORMAT, "n_gamma": int(g.size), "gamma_sha256": digest,
                "n_impacts": int(n_impacts), "chunk_size": int(chunk_size), "meta": meta}
        man = self._manifest()
        if man is not None:
            from dynsys._io import remove_temporaries

            remove_temporaries(self.path)  # a killed run's half-written chunks (no writer runs yet)
            done = self.completed()
            if not resume:
                raise ParameterError(
                    "store", self.path,
                    f"holds a sweep already (status {man.get('status')}, {len(done)} of "
                    f"{-(-man.get('n_gamma', 0) // max(1, man.get('chunk_size', 1)))} chunks): "
                    "resume it (resume=True, --resume) or remove the folder; it is never overwritten")
            for k, v in want.items():
                if man.get(k) != v:
                    if k == "meta":
                        diff = sorted(x for x in set(v) | set(man.get(k) or {})
                                      if (man.get(k) or {}).get(x) != v.get(x))
                        k = f"meta ({', '.join(diff)})"
                    raise ParameterError("store", self.path,
                                         f"cannot resume: the stored sweep differs in {k}; remove the folder "
                                         "to start again")
            man["status"], man["message"] = Status.RUNNING.value, ""
            self._write_manifest(man)
            return done
        from dynsys._io import LOCK_FILES

        if os.path.isdir(self.path) and set(os.listdir(self.path)) - LOCK_FILES:
            raise ParameterError("store", self.path, "exists, is not empty and holds no sweep manifest")
        from dynsys._io import check_writable_folder

        check_writable_folder("store", self.path)
        with atomic_path(os.path.join(self.path, "gamma.npy")) as tmp:
            np.save(tmp, g)
        self._write_manifest({**want, "status": Status.RUNNING.value, "message": ""})
        return set()

    def write_chunk(self, chunk_id, start, arrays):
        # every array the chunk carries: a Γ sweep's CHUNK_ARRAYS and fallbacks, a layer
        # sweep's measurements (dynsys.explore.layer_sweeps)
        with atomic_path(self._chunk_path(chunk_id)) as tmp:
            np.savez(tmp, start=np.int64(start), **{k: np.asarray(v) for k, v in arrays.items()})

    def read_chunk(self, chunk_id):
        import zipfile

        try:
            with np.load(self._chunk_path(chunk_id), allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise ParameterError("store", self.path, f"chunk {chunk_id} unreadable ({exc}); remove it") from None

    def close(self, *, status, message):
        man = self._manifest() or {}
        man["status"], man["message"] = Status(status).value, message
        self._write_manifest(man)
        return self.path


def _as_store(store) -> ChunkStore | None:
    if store is None:
        return None
    if isinstance(store, (str, os.PathLike)):
        return NpzChunkStore(store)
    if not isinstance(store, ChunkStore):
        raise ParameterError("store", store, "must be a folder path or a dynsys.explore.store.ChunkStore")
    return store


def _stored_chunk_task(store, chunk_id, start, method, gammas, n_impacts, transient, start_, engine, kernel,
                       effects=None, budget=None):
    """Worker task: one chunk (:func:`_chunk_task`), written to the store by the worker itself.

    A chunk the budget cut short is neither stored nor returned (:data:`UNFINISHED`):
    a chunk file that exists is always a complete chunk, so a resume recomputes it.
    """
    rec, wall, cpu = _chunk_task(method, gammas, n_impacts, transient, start_, engine, kernel, effects, budget)
    if rec is None:
        return UNFINISHED
    if store is not None:
        store.write_chunk(chunk_id, start, {"phase": rec.phase, "cycle": rec.cycle, "v_rel": rec.v_rel,
                                            "stuck": rec.stuck, "flight": rec.flight, "ok": rec.ok,
                                            "fallbacks": np.int64(rec.fallbacks)})
    return rec, wall, cpu


def sweep(
    gammas: Sequence[float],
    *,
    n_impacts: int = DEFAULT_IMPACTS,
    transient: int = DEFAULT_TRANSIENT,
    start: Start | None = None,
    engine: str | None = None,
    executor: Any = None,
    workers: int | None = None,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    progress: bool | None = None,
    scene: str = "",
    store: Any = None,
    resume: bool = False,
    effects=None,
    max_seconds=None,
    method: str | None = None,
    kernel: str | None = None,
) -> SweepResult:
    """Impacts at many Γ, in parallel; resumable with a chunk store; bounded in time.

    Parameters
    ----------
    gammas : sequence of float
        Γ values (> 1), dimensionless.
    n_impacts : int, default :data:`DEFAULT_IMPACTS` (500)
        Impacts recorded per Γ after the transient.
    transient : int, default :data:`DEFAULT_TRANSIENT` (500)
    start : Start, optional
        Initial condition, the same for every Γ (default at rest at phase 0).
    engine : {"kernel", "heyoka", "cfunc", "numpy"}, default "kernel"
        How the sweep runs (:data:`SWEEP_ENGINES`, the one switch; default ``"kernel"``, ``"cfunc"``
        if numba cannot be imported): ``"kernel"`` runs the
        kernel engine over all lanes at once (its run core compiled: bit for bit
        ``simulate(engine="kernel")`` at each Γ, every closed-form effect); ``"heyoka"`` one
        heyoka run per Γ (the independent check, and the engine of drag); ``"cfunc"`` and
        ``"numpy"`` the vectorised lanes of the paper's model (r = 0, no drag; module
        docstring).  ``"closed-form"`` is the old name of ``"kernel"``.  The result's
        ``engine`` says which ran.
    executor : concurrent.futures-style executor, optional
        Anything with ``submit(fn, *args)`` (``ProcessPoolExecutor``,
        ``dask.distributed.Client``).  Default: a process pool of ``workers``
        processes, or this process if ``workers == 1`` or there is one chunk.
    workers : int, optional
        Processes of the default pool (default: all cores available).
    chunk_size : int, default :data:`DEFAULT_CHUNK_SIZE` (256)
        Γ values per task.  Each lane's arithmetic is independent of the
        others, so the result is the same to the last bit for every
        ``chunk_size`` and executor (``tests/test_reliability.py``).
    progress : bool, optional
        tqdm progress bar on stderr (default: only if stderr is a terminal).
    scene : str
        Scene text stored with the result (see :mod:`dynsys.explore.scenes`).
    store : str, os.PathLike or ChunkStore, optional
        Where each finished chunk is written as it completes (a path: an
        :class:`NpzChunkStore` folder).  The workers write their own chunks.
    resume : bool, default False
        Continue the sweep in ``store``: chunks already there are read back, not
        recomputed (the store must hold the same Γ, impacts and settings).
        Without it an existing store is an error, never overwritten.  A store is
        locked (:class:`dynsys._io.FolderLock`) while the sweep runs, so two
        resumers of one store cannot delete each other's temporaries: the second
        is refused.
    effects : Effects, optional
        The model (default the paper's).  Restitution runs on the ``"numba"``
        lanes with the chatter rule (every exact hop of a chatter is an impact, as in
        the kernel engine's runs); drag needs ``method="engine"``, ``engine="heyoka"``.
    max_seconds : float, Budget or None, default None
        Wall-clock budget (:mod:`dynsys._budget`; None: no limit while running).
        A sweep that cannot finish in it even at the fastest per-impact cost is
        refused before it starts; one that runs out returns with status
        ``TIME_LIMIT``: the chunks finished are in the result (``ok`` True on their
        lanes, NaN elsewhere) and in the store, and ``resume=True`` continues it.
        The lanes method checks the budget between chunks (a compiled chunk runs to
        its end; a pool's workers are stopped at the deadline), the engine method
        also inside every run.
    method, kernel : str, optional
        Deprecated (one release): the former switches, ``method="lanes"`` with
        ``kernel="numba" | "cfunc" | "numpy"`` and ``method="engine"`` with ``engine="heyoka" |
        "kernel"``; translated to ``engine=`` with a DeprecationWarning.

    Returns
    -------
    SweepResult
        Bit-for-bit the same with or without a store, interrupted and resumed or not.

    Raises
    ------
    ParameterError
        Bad arguments; a Γ the method cannot serve (:mod:`dynsys._limits`); a
        result that does not fit in memory; a store that does not match.
    dynsys._interrupt.Interrupted
        On SIGINT/SIGTERM (a :class:`KeyboardInterrupt`): queued chunks are
        cancelled, the workers stopped; its ``notes`` say how many chunks the
        store holds and how to resume.
    """
    g = _gamma_array(gammas)
    if g.size == 0:
        raise ParameterError("gammas", list(gammas), "must hold at least one Γ")
    for x in g:
        check_gamma("gamma", float(x))
    n_impacts = check_positive_int("n_impacts", n_impacts)
    transient = check_nonnegative_int("transient", transient)
    engine = sweep_engine(engine, method=method, kernel=kernel)
    method, kernel = _ENGINE_METHOD[engine]
    if kernel is not None:
        kernel = check_kernel(kernel)
    chunk_size = check_positive_int("chunk_size", chunk_size)
    if workers is not None:
        workers = check_positive_int("workers", workers)
    if start is None:
        start = Start()
    elif not isinstance(start, Start):
        raise ParameterError("start", start, "must be a dynsys.Start")
    from dynsys._budget import OutOfTime, as_budget
    from dynsys._limits import RECORD_BYTES_PER_IMPACT, check_run_length
    from dynsys.config.effects import Effects, check_effects

    effects = check_effects(effects, default=Effects())
    if method == "lanes":
        if effects.drag is not None:
            raise ParameterError("engine", engine, "has no drag (no closed-form flight): use engine='heyoka'")
        lane_law(None, effects)
        if effects.restitution > 0.0 and kernel != "numba":
            raise ParameterError("engine", engine, "the vectorised lanes serve the paper's model (r = 0); "
                                                   "restitution runs on engine='kernel'")
    budget = as_budget(max_seconds)
    eng_name = "lanes" if method == "lanes" else engine
    check_engine_gamma("gammas", float(g.max()), eng_name)
    need = sweep_memory(g.size, n_impacts)
    check_memory("gammas", f"{g.size} values", need,
                 f"{g.size} Γ × {n_impacts} impacts × {need // max(1, g.size * n_impacts)} B per impact")
    # time: every lane runs transient + n_impacts impacts; the engine method also logs
    # them all in each worker's run (one Γ at a time per worker)
    arg, val = ("transient", transient) if transient > n_impacts else ("n_impacts", n_impacts)
    n_workers = 1 if executor is not None else (workers or available_workers())
    check_run_length(arg, val, engine=eng_name, impacts=g.size * (n_impacts + transient) / max(1, n_workers),
                     records=0 if method == "lanes" else n_workers * (n_impacts + transient),
                     record_bytes=RECORD_BYTES_PER_IMPACT, budget=budget,
                     what=f"{g.size} Γ, {n_workers} worker(s)")
    store = _as_store(store)
    # one sweep per store: a second resumer is refused (it would remove this one's
    # temporaries, and this one its); the lock is the output folders' (dynsys._io)
    with store_lock(store, what=f"sweep of {g.size} Γ (pid {os.getpid()})"):
        return _sweep(g, store, n_impacts=n_impacts, transient=transient, start=start, method=method,
                      engine=engine, kernel=kernel, executor=executor, workers=workers, chunk_size=chunk_size,
                      progress=progress, scene=scene, resume=resume, budget=budget, effects=effects)


SWEEP_ENGINES: tuple[str, ...] = ("kernel", "heyoka", "cfunc", "numpy")
"""How a sweep runs: the values of :func:`sweep`'s ``engine`` (see there)."""

_ENGINE_METHOD: dict[str, tuple[str, str | None]] = {
    "kernel": ("lanes", "numba"), "heyoka": ("engine", None), "cfunc": ("lanes", "cfunc"), "numpy": ("lanes", "numpy"),
}
"""engine -> (method, lane kernel): the internal route, and what a chunk store's meta records."""


def sweep_engine(engine=None, *, method=None, kernel=None) -> str:
    """The one switch of :func:`sweep` (:data:`SWEEP_ENGINES`), from ``engine`` or the former
    ``method``/``kernel`` keywords (deprecated: a DeprecationWarning says the new spelling)."""
    import warnings

    if method is None and kernel is None:
        if engine is None:  # the kernel's compiled lanes; without numba (a broken install) the cfunc lanes
            return "kernel" if check_kernel(None) == "numba" else check_kernel(None)
        if engine == "closed-form":  # the kernel's old name everywhere
            return "kernel"
        return check_choice("engine", engine, SWEEP_ENGINES)
    m = check_choice("method", "lanes" if method is None else method, METHODS)
    if m == "engine":
        if kernel is not None:
            raise ParameterError("kernel", kernel, "is the lanes' kernel; method='engine' runs an engine per Γ")
        e = check_choice("engine", "heyoka" if engine is None else engine, ("kernel", "heyoka", "closed-form"))
        new = "heyoka" if e == "heyoka" else "kernel"  # the kernel engine per Γ gives the lanes' bits
    else:
        if engine not in (None, "kernel", "closed-form"):
            raise ParameterError("engine", engine, "is not used by method='lanes' (the lanes are the kernel's); "
                                                   "pass engine= alone: one of " + str(list(SWEEP_ENGINES)))
        k = check_choice("kernel", "numba" if kernel is None else kernel, KERNELS)
        new = "kernel" if k == "numba" else k
    warnings.warn(f"sweep(method={method!r}{f', kernel={kernel!r}' if kernel is not None else ''}"
                  f"{f', engine={engine!r}' if engine is not None else ''}) is deprecated: use sweep(engine={new!r})",
                  DeprecationWarning, stacklevel=3)
    return new


RESUME_NOTE = "resume with resume=True"
"""The last words of a sweep's note when it stops with chunks kept (a scene replaces them
with its own, naming --resume)."""


def _sweep(g, store, *, n_impacts, transient, start, method, engine, kernel, executor, workers, chunk_size,
           progress, scene, resume, budget, effects) -> SweepResult:
    """The body of :func:`sweep` (arguments validated, the store locked)."""
    from dynsys._budget import OutOfTime

    bounds = [(i, min(i + chunk_size, g.size)) for i in range(0, g.size, chunk_size)]
    meta = {"method": method, "n_impacts": n_impacts, "transient": transient,
            "start": json.loads(json.dumps(dataclasses.asdict(start), default=str)),
            "engine": engine if method == "engine" else "", "kernel": kernel if method == "lanes" else ""}
    if not effects.is_paper:
        meta["effects"] = effects.to_dict()
    done = store.open(gammas=g, n_impacts=n_impacts, chunk_size=chunk_size, meta=meta, resume=bool(resume)) \
        if store is not None else set()
    done = {c for c in done if 0 <= c < len(bounds)}

    shape = (g.size, n_impacts)
    out = {"phase": np.empty(shape), "cycle": np.empty(shape, dtype=np.int64), "v_rel": np.empty(shape),
           "stuck": np.empty(shape, dtype=bool), "flight": np.empty(shape), "ok": np.empty(g.size, dtype=bool)}
    fallbacks = [0]
    unknown_fb = [0]

    def read_back(cid):
        a, b = bounds[cid]
        arr = store.read_chunk(cid)
        if int(arr.get("start", a)) != a or arr["phase"].shape != (b - a, n_impacts):
            raise ParameterError("store", getattr(store, "path", store), f"chunk {cid} does not match the sweep")
        for k in CHUNK_ARRAYS:
            out[k][a:b] = arr[k]
        if "fallbacks" in arr:
            fallbacks[0] += int(arr["fallbacks"])
        else:
            unknown_fb[0] += 1

    for cid in sorted(done):
        read_back(cid)
    todo = [cid for cid in range(len(bounds)) if cid not in done]
    args = [(store, cid, bounds[cid][0], method, g[bounds[cid][0]:bounds[cid][1]], n_impacts, transient, start,
             engine, kernel, None if effects.is_paper else effects, budget if budget.limited else None) for cid in todo]
    times = [0.0, 0.0]
    finished = set(done)

    def collect(i, res):
        rec, wall, cpu = res
        a, b = bounds[todo[i]]
        for k in CHUNK_ARRAYS:
            out[k][a:b] = getattr(rec, k)
        fallbacks[0] += rec.fallbacks
        times[0] += wall
        times[1] += cpu
        finished.add(todo[i])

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
    status, message = None, ""
    try:
        map_tasks(_stored_chunk_task, args, sizes=[bounds[c][1] - bounds[c][0] for c in todo], executor=executor,
                  workers=workers, progress=progress, desc=f"sweep ({engine})", unit="Γ", warm=warm,
                  on_result=collect, max_seconds=budget)
    except OutOfTime as exc:
        # the queue is cancelled and our workers stopped: drop what they were writing,
        # keep every finished chunk (in the result and in the store)
        if getattr(store, "folder_lock", False) and executor is None:
            from dynsys._io import remove_temporaries

            remove_temporaries(store.path)
        # a worker can finish writing its chunk after the deadline stopped the collection
        for cid in missed_chunks(store, finished, len(bounds)):
            read_back(cid)
            finished.add(cid)
        kept = (f"{len(finished)} of {len(bounds)} chunks kept in {store.path if hasattr(store, 'path') else store}; "
                f"{RESUME_NOTE}") if store is not None else \
            f"{len(finished)} of {len(bounds)} chunks finished (pass store= to make a sweep resumable)"
        status, message = Status.TIME_LIMIT, budget.message(kept)
    except KeyboardInterrupt as exc:
        if store is None:
            note = "sweep interrupted: nothing kept (pass store= to make a sweep resumable)"
        else:
            if isinstance(store, NpzChunkStore):  # the workers are stopped: drop what they were writing
                from dynsys._io import remove_temporaries

                remove_temporaries(store.path)
            n_done = len(store.completed()) if hasattr(store, "completed") else None
            held = f"{n_done} of {len(bounds)} chunks" if n_done is not None else "the finished chunks"
            note = f"sweep interrupted: {held} kept in {getattr(store, 'path', store)}; {RESUME_NOTE}"
        close_store(store, Status.INTERRUPTED, note)
        raise interrupted(exc, note) from None
    except BaseException as exc:
        close_store(store, Status.FAILED, f"{type(exc).__name__}: {exc}")
        raise
    elapsed = _time.perf_counter() - t0
    ok = out["ok"]
    if status is None:
        status = Status.COMPLETED if ok.all() else Status.PARTIAL
        message = "" if ok.all() else f"{int((~ok).sum())} of {ok.size} Γ values did not finish: see .ok"
    else:  # the lanes of unfinished chunks: not computed
        for cid in range(len(bounds)):
            if cid not in finished:
                a, b = bounds[cid]
                for k, fill in (("phase", np.nan), ("v_rel", np.nan), ("flight", np.nan), ("cycle", 0),
                                ("stuck", False), ("ok", False)):
                    out[k][a:b] = fill
    if done:
        message = (message + "; " if message else "") + f"resumed: {len(done)} of {len(bounds)} chunks read back"
        if unknown_fb[0]:
            message += f" ({unknown_fb[0]} without a fallback count)"
    if store is not None:
        store.close(status=status, message=message)
    return SweepResult(
        gamma=g, phase=out["phase"], cycle=out["cycle"], v_rel=out["v_rel"], stuck=out["stuck"],
        flight=out["flight"], ok=ok, method=method, n_impacts=n_impacts, transient=transient,
        fallbacks=fallbacks[0], elapsed_s=elapsed, worker_s=times[0], worker_cpu_s=times[1],
        scene=scene, kernel=kernel if method == "lanes" else "", status=status, message=message,
        effects=effects, engine=engine,
    )


STOP_TIMEOUT_S: float = 2.0
"""Seconds a worker gets to end after SIGTERM before it is killed (interrupts)."""


def _stop_pool(pool: cf.ProcessPoolExecutor) -> None:
    """Cancel the queue of ``pool`` and stop its workers now (SIGTERM, then SIGKILL)."""
    procs = list(getattr(pool, "_processes", {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)  # shutdown() forgets it
    results = getattr(pool, "_result_queue", None)  # and this
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    deadline = _time.monotonic() + STOP_TIMEOUT_S
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(max(0.0, deadline - _time.monotonic()))
    for p in procs:
        with contextlib.suppress(Exception):
            if p.is_alive():
                p.kill()
                p.join(1.0)
    unregister_children(p.pid for p in procs)
    # a worker stopped while it wrote a result leaves part of a message in the result pipe: the manager
    # thread then waits in recv() for the rest for ever (this process holds the pipe's write end too), and
    # the interpreter's exit joins that thread (fuzz api #709 of seed 27182: a sweep under max_seconds=1.09
    # hung at exit in 4 of 188 runs at load 3, its stack in concurrent.futures' _python_exit). Closing our
    # write end once the workers are gone turns that wait into EOF: the manager sees a broken pool and ends
    with contextlib.suppress(Exception):
        results._writer.close()
    # the pool's manager thread closes its wake-up pipe once it sees the workers gone; left running, it
    # raced the interpreter's exit hook writing to that pipe ("Exception ignored ... OSError: [Errno 9]
    # Bad file descriptor", chart --workers 1): wait for it here
    if manager is not None:
        with contextlib.suppress(Exception):
            manager.join(STOP_TIMEOUT_S)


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
    on_result: Callable[[int, Any], None] | None = None,
    max_seconds=None,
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
    on_result : callable, optional
        ``on_result(i, result)`` as each task finishes (in completion order); the
        results are then not kept (the list returned holds None), so a caller
        can place them and free the memory at once.
    max_seconds : float, Budget or None, default None
        Wall-clock budget (:mod:`dynsys._budget`).  Polled between tasks (in this
        process) or while waiting for them (a pool); when it expires the queued
        tasks are cancelled and the default pool's workers stopped, as on an
        interrupt, and :class:`dynsys._budget.OutOfTime` is raised with the finished
        tasks' indices and results.  A task that returns :data:`UNFINISHED` (it ran
        out of time itself) counts as not finished.

    Raises
    ------
    dynsys._budget.OutOfTime
        When the budget expires first (see ``max_seconds``).
    dynsys._interrupt.Interrupted
        On SIGINT/SIGTERM: queued tasks are cancelled (dask futures too), the
        default pool's workers are terminated (SIGTERM, SIGKILL after
        :data:`STOP_TIMEOUT_S`); ``notes`` say how many tasks had finished.
        The workers of the default pool ignore SIGINT and die with this process
        (:func:`dynsys._interrupt.worker_init`).
    """
    from dynsys._budget import OutOfTime, as_budget

    budget = as_budget(max_seconds)
    sizes = list(sizes) if sizes is not None else [1] * len(args)
    if budget.limited and args and budget.expired():  # spent already: starting (and stopping) a pool costs
        raise OutOfTime(budget, [f"{desc or 'tasks'}: 0 of {len(args)} tasks finished"],  # ~0.2 s each
                        done=(), results=[None] * len(args))
    own_pool = None
    ex = executor
    if ex is None:
        nw = workers if workers is not None else available_workers()
        nw = min(nw, len(args))
        # with a budget even one worker is a separate process: compiled code (the numba
        # lanes, an orbit search) cannot poll the clock, but a worker can be stopped
        if nw > 1 or (budget.limited and args):
            nw = max(1, nw)
            import multiprocessing

            if (warm is not None and multiprocessing.get_start_method(allow_none=False) == "fork"
                    and budget.remaining() > WARM_MIN_SECONDS):
                warm()  # (near a deadline each worker compiles for itself: a worker can be stopped)
            own_pool = cf.ProcessPoolExecutor(max_workers=nw, initializer=worker_init)
            ex = own_pool
    results: list = [None] * len(args)
    n_done = 0
    bar = None
    futs: list = []
    done: list[int] = []

    def take(i, r):
        nonlocal n_done
        if isinstance(r, str) and r == UNFINISHED:  # compared by value: it may come from another process
            return
        n_done += 1
        done.append(i)
        if on_result is not None:
            on_result(i, r)
        else:
            results[i] = r
        if bar is not None:
            bar.update(sizes[i])

    bar = progress_bar(progress, total=int(sum(sizes)), desc=desc, unit=unit)
    try:
        if ex is None:
            for i, a in enumerate(args):
                if budget.expired():
                    raise OutOfTime(budget)
                take(i, fn(*a))
            if n_done < len(args):  # a task ran out of time itself
                raise OutOfTime(budget)
        else:
            for i, a in enumerate(args):
                # submitting is not free (~0.1 ms a task with a process pool): a long task list stops
                # being submitted when the budget expires (the rest count as not finished)
                if budget.limited and i % 256 == 255 and budget.expired():
                    break
                futs.append(ex.submit(fn, *a))
            if own_pool is not None:
                register_children(p.pid for p in getattr(own_pool, "_processes", {}).values())
            order = {id(f): i for i, f in enumerate(futs)}
            native = all(isinstance(f, cf.Future) for f in futs)
            if not budget.limited:
                it = cf.as_completed(futs) if native else _completed_any(futs)
            else:
                it = _completed_by(futs, budget, native)
            for f in it:
                take(order[id(f)], f.result())
            if n_done < len(args):  # the budget expired first (or a task ran out of time itself)
                raise OutOfTime(budget)
    except OutOfTime as exc:
        _cancel(futs, executor, own_pool)
        own_pool = None
        exc.notes.append(f"{desc or 'tasks'}: {n_done} of {len(args)} tasks finished")
        exc.done = tuple(sorted(done))
        exc.results = results
        raise
    except KeyboardInterrupt as exc:
        _cancel(futs, executor, own_pool)
        own_pool = None
        raise interrupted(exc, f"{desc or 'tasks'}: {n_done} of {len(args)} tasks finished") from None
    except BaseException:
        for f in futs:
            with contextlib.suppress(Exception):
                f.cancel()
        if own_pool is not None:
            _stop_pool(own_pool)
            own_pool = None
        raise
    finally:
        if bar is not None:
            bar.close()
        if own_pool is not None:
            unregister_children(p.pid for p in getattr(own_pool, "_processes", {}).values())
            own_pool.shutdown()
    return results


WARM_MIN_SECONDS: float = 30.0
"""``map_tasks`` compiles the workers' kernels in this process before the pool forks
(``warm``) only when more of the budget is left than this: compiling cannot be stopped,
while a worker compiling for itself is stopped at the deadline."""

def _cancel(futs, executor, own_pool) -> None:
    """Cancel the queued tasks (dask: the running ones too) and stop our own pool's workers."""
    for f in futs:
        with contextlib.suppress(Exception):
            f.cancel()
    if executor is not None and hasattr(executor, "cancel") and futs:
        with contextlib.suppress(Exception):
            executor.cancel(futs)  # dask.distributed.Client: cancel queued and running tasks
    if own_pool is not None:
        _stop_pool(own_pool)


UNFINISHED = "dynsys.explore.sweeps.UNFINISHED"
"""What a task of :func:`map_tasks` returns when it ran out of time before finishing
(a string, so that it pickles by value from any worker)."""


def _completed_by(futs, budget, native: bool):
    """Futures in completion order until ``budget`` expires (then the generator ends)."""
    pending = list(futs)
    if native:
        left = set(pending)
        while left:
            got, left = cf.wait(left, timeout=budget.remaining(), return_when=cf.FIRST_COMPLETED)
            yield from got
            if left and budget.expired():
                return
        return
    while pending:  # foreign futures (dask): poll them
        still = []
        for f in pending:
            if f.done():
                yield f
            else:
                still.append(f)
        pending = still
        if pending:
            if budget.expired():
                return
            _time.sleep(min(0.05, budget.remaining()))


def _completed_any(futs):
    """Futures of another library (dask): use its as_completed if it has one."""
    try:
        from distributed import as_completed  # type: ignore

        return as_completed(futs)
    except Exception:  # pragma: no cover - non-dask foreign futures
        return iter(futs)
