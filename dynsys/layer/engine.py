"""Running the column: configuration, bounds, the compiled loop, and the result record.

Two entry points:

* :func:`simulate` — the layer on the sinusoidal plate, SI at the edges
  (:class:`~dynsys.config.params.Drive`, :class:`~dynsys.config.params.Grains`):
  ``dynsys.layer.simulate(3.0, n_grains=100, e=0.95)``;
* :func:`run_column` — the same loop from a dimensionless :class:`ColumnConfig`,
  which also serves a plate at rest (``plate="rest"``) and a periodic column
  without plate or gravity (``plate="none"``, free cooling): the verification
  set-ups of ``tests/test_layer*.py``.

Both return a :class:`~dynsys.layer.records.LayerResult`.  The event loop is
:mod:`dynsys.layer.column`, compiled by :func:`dynsys.step.compiled.jit` (numba,
on-disk cache); ``compiled=False`` runs the same source as Python.

Bounds
------
Every run is bounded three ways, and the result says which bound ended it
(``bound_reached``): the plate cycles asked for (``cycles``: the run
*completes* there), the events (``max_events``, default
:data:`DEFAULT_MAX_EVENTS`: ``"events"``, status TIME_LIMIT) and the wall clock
(``max_seconds``: ``"seconds"``, status TIME_LIMIT, what was done is kept).  The
loop runs in chunks of :data:`CHUNK_EVENTS` events between which the clock is
read.  Before a run starts, its memory (:func:`run_memory`) is checked against
:func:`dynsys._limits.check_memory`, and the sampling work (N grains × samples)
against :data:`MAX_SAMPLE_WORK`.  ``max_seconds`` accepts a number of seconds or
any deadline object with ``expired()`` (such as the shared budget of
``dynsys._budget`` once that lands); the bound is implemented here.

Inelastic collapse: without the TC model (``contact_time=0``) a column of
inelastic grains can collide infinitely often in finite time (McNamara & Young
1992).  The loop counts the events that happen within :data:`COLLAPSE_SPAN` rad
of each other; more than ``collapse_events`` (default max(10⁴, N(N+1)), above
the N(N+1)/2 collisions of the longest zero-time cascade the TC model allows)
ends the run with :attr:`Status.COLLAPSED`.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time

import numpy as np

from dynsys._limits import check_memory
from dynsys._validate import (ParameterError, check_choice, check_finite, check_nonnegative,
                              check_nonnegative_int, check_positive, check_positive_int)
from dynsys.config.params import PAPER_FREQUENCY_HZ, PAPER_GRAINS, STANDARD_GRAVITY, Drive, Grains
from dynsys.layer import column as col
from dynsys.layer.observables import HIST_BINS
from dynsys.layer.records import COLLISION_GAP, LayerResult
from dynsys.model.chatter import CHATTER_TOL
from dynsys.model.hybrid import takeoff_phase
from dynsys.model.records import Status

__all__ = [
    "PLATES",
    "DEFAULT_CONTACT_TIME_S",
    "DEFAULT_CYCLES",
    "DEFAULT_TRANSIENT_CYCLES",
    "DEFAULT_SAMPLES_PER_CYCLE",
    "DEFAULT_PROFILE_BINS",
    "DEFAULT_MAX_EVENTS",
    "CHUNK_EVENTS",
    "COLLAPSE_SPAN",
    "MAX_SAMPLE_WORK",
    "ColumnStart",
    "ColumnConfig",
    "compile_column",
    "run_column",
    "run_memory",
    "simulate",
]

PLATES: tuple[str, ...] = ("sine", "rest", "none")
"""Floors of :class:`ColumnConfig`: the sinusoidal plate Γ sin τ; a plate at rest (gravity);
none (no gravity, periodic column: free cooling)."""

DEFAULT_CONTACT_TIME_S: float = 1.0e-5
"""TC contact duration t_c, s: the Hertz contact time of mm-sized glass beads at ~0.1 m/s
(Luding & McNamara, Granular Matter 1, 113 (1998), use contact times of this order).  At
f = 20 Hz it is 1.26e-3 rad.  A collision is elastic when either grain had a contact (with a
grain or the plate) less than t_c before."""

DEFAULT_CYCLES: int = 200
"""Plate cycles recorded by default (after the transient)."""

DEFAULT_TRANSIENT_CYCLES: int = 50
"""Plate cycles run before recording, by default."""

DEFAULT_SAMPLES_PER_CYCLE: int = 32
"""Samples of the layer per plate cycle (also the phase bins of the temperature's course)."""

DEFAULT_PROFILE_BINS: int = 10
"""Rank bins of the temperature's height profile (capped at N)."""

DEFAULT_MAX_EVENTS: int = 10**10
"""Events (collisions, plate impacts, samples, cycle ends) a run may process by default
(about half an hour at the measured 5-10 million events per second)."""

CHUNK_EVENTS: int = 200_000
"""Events per call of the compiled loop; the clock is read between calls (~20-40 ms apart)."""

COLLAPSE_SPAN: float = 1e-9
"""Time span (rad; 8 ps at 20 Hz) within which piling-up events count towards collapse."""

MAX_SAMPLE_WORK: float = 5e10
"""Largest N × (samples of the run) accepted (each sample visits every grain; ~100 s of work)."""

_EVENT_BYTES = 8


@dataclasses.dataclass(frozen=True, kw_only=True)
class ColumnStart:
    """Initial state of the column, dimensionless.

    Parameters
    ----------
    phase : float, default 0.0
        Start phase τ₀ in [0, 2π), rad.
    gap : float, default 0.0
        Free gap between neighbours (surface to surface), g/ω²; the bottom grain
        touches the floor.  ``plate="none"``: ignored (grains are spread uniformly at
        random over the periodic length).
    spread : float, default 0.0
        Standard deviation of the grains' random velocities about the floor's
        (``plate="none"``: about 0, total momentum removed), g/ω.
    seed : int, default 0
        Seed of the random velocities (numpy ``default_rng``).
    positions, velocities : tuple of float, optional
        Explicit reduced positions (``y_i = x_i - d/2 - i d``, non-decreasing) and
        velocities; override ``gap`` and ``spread``.
    """

    phase: float = 0.0
    gap: float = 0.0
    spread: float = 0.0
    seed: int = 0
    positions: tuple | None = None
    velocities: tuple | None = None

    def __post_init__(self):
        ph = check_finite("phase", self.phase)
        if not 0.0 <= ph < 2.0 * math.pi:
            raise ParameterError("phase", self.phase, "must be in [0, 2π)")
        object.__setattr__(self, "phase", ph)
        object.__setattr__(self, "gap", check_nonnegative("gap", self.gap))
        object.__setattr__(self, "spread", check_nonnegative("spread", self.spread))
        object.__setattr__(self, "seed", check_nonnegative_int("seed", self.seed))
        for name in ("positions", "velocities"):
            v = getattr(self, name)
            if v is not None:
                a = np.asarray(v, dtype=float)
                if a.ndim != 1 or not np.all(np.isfinite(a)):
                    raise ParameterError(name, v, "must be a 1-D sequence of finite numbers")
                object.__setattr__(self, name, tuple(float(x) for x in a))
        if self.positions is not None and np.any(np.diff(self.positions) < 0.0):
            raise ParameterError("positions", self.positions, "must be non-decreasing (the grains are ordered)")


@dataclasses.dataclass(frozen=True, kw_only=True)
class ColumnConfig:
    """The column, dimensionless (phase rad, lengths g/ω², velocities g/ω); frozen, keyword-only, validated.

    Parameters
    ----------
    n_grains : int
        N >= 1.
    e : float
        Inter-grain restitution in [0, 1].
    gamma : float, default 0.0
        Γ of the sinusoidal plate (> 1 for ``plate="sine"``; ignored otherwise).
    plate : {"sine", "rest", "none"}, default "sine"
        :data:`PLATES`.
    restitution : float, default 0.0
        Grain-plate restitution r in [0, 1] (0: the paper's plate; the ball sticks).
    contact_time : float, default 0.0
        TC contact duration t_c, rad (0: no TC model).
    diameter : float, default 0.0
        Grain diameter d, g/ω² (0: point grains).  In 1-D it only shifts heights.
    length : float, default 0.0
        Free length of the periodic column (``plate="none"``; > 0 there), g/ω²: the
        circumference minus N d.
    cycles, transient_cycles : int
        Recorded plate cycles (2π rad each; >= 1) and cycles run before recording.
    samples_per_cycle : int
        Samples per cycle (>= 1).
    profile_bins : int
        Rank bins of the height profile (capped at N).
    collision_gap : float
        :data:`dynsys.layer.records.COLLISION_GAP` (rad).
    collapse_events : int, optional
        Events within :data:`COLLAPSE_SPAN` that mean collapse (default max(10⁴, N(N+1))).
    chatter_tol : float
        Largest error bound (rad) of an accepted chatter jump
        (:data:`dynsys.model.chatter.CHATTER_TOL`).
    """

    n_grains: int
    e: float
    gamma: float = 0.0
    plate: str = "sine"
    restitution: float = 0.0
    contact_time: float = 0.0
    diameter: float = 0.0
    length: float = 0.0
    cycles: int = DEFAULT_CYCLES
    transient_cycles: int = 0
    samples_per_cycle: int = DEFAULT_SAMPLES_PER_CYCLE
    profile_bins: int = DEFAULT_PROFILE_BINS
    collision_gap: float = COLLISION_GAP
    collapse_events: int | None = None
    chatter_tol: float = CHATTER_TOL

    def __post_init__(self):
        n = check_positive_int("n_grains", self.n_grains)
        object.__setattr__(self, "n_grains", n)
        object.__setattr__(self, "e", _unit("e", self.e, "inter-grain restitution"))
        object.__setattr__(self, "plate", check_choice("plate", self.plate, PLATES))
        object.__setattr__(self, "restitution", _unit("restitution", self.restitution, "grain-plate restitution"))
        if self.plate == "sine":
            from dynsys.step.limits import check_kernel_gamma

            check_kernel_gamma("gamma", self.gamma)
            object.__setattr__(self, "gamma", float(self.gamma))
        else:
            object.__setattr__(self, "gamma", 0.0)
        object.__setattr__(self, "contact_time", check_nonnegative("contact_time", self.contact_time))
        object.__setattr__(self, "diameter", check_nonnegative("diameter", self.diameter))
        if self.plate == "none":
            object.__setattr__(self, "length", check_positive("length", self.length))
        else:
            object.__setattr__(self, "length", 0.0)
        object.__setattr__(self, "cycles", check_positive_int("cycles", self.cycles))
        object.__setattr__(self, "transient_cycles", check_nonnegative_int("transient_cycles", self.transient_cycles))
        object.__setattr__(self, "samples_per_cycle", check_positive_int("samples_per_cycle", self.samples_per_cycle))
        object.__setattr__(self, "profile_bins", check_positive_int("profile_bins", self.profile_bins))
        object.__setattr__(self, "collision_gap", check_positive("collision_gap", self.collision_gap))
        if self.collapse_events is None:
            object.__setattr__(self, "collapse_events", max(10_000, n * (n + 1)))
        else:
            object.__setattr__(self, "collapse_events", check_positive_int("collapse_events", self.collapse_events))
        object.__setattr__(self, "chatter_tol", check_positive("chatter_tol", self.chatter_tol))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _unit(name, value, what) -> float:
    x = check_finite(name, value)
    if not 0.0 <= x <= 1.0:
        raise ParameterError(name, value, f"{what} must lie in [0, 1]")
    return x


# -----------------------------------------------------------------------------
# the compiled loop (one per process), and its pure-Python twin
# -----------------------------------------------------------------------------

_LOCK = threading.Lock()
_COMPILED: dict = {}


def compile_column(budget=None) -> dict:
    """Compile (or load from numba's cache) the column's loop once per process; returns its costs.

    ``{"import_s": numba import, "compile_s": compile or cache load of the loop and
    every dynsys function it calls, "cached": already built in this process}``.  A cold
    cache is compiled ahead in a child process and waited for until ``budget`` (default: the
    active one, :mod:`dynsys._budget`) ends, then :class:`dynsys._budget.OutOfTime`
    (:func:`dynsys.step.compiled.prepare`).
    """
    from dynsys._budget import OutOfTime, active
    from dynsys.step.compiled import GROUPS, prepare

    with _LOCK:
        if "advance" in _COMPILED:
            return {"import_s": 0.0, "compile_s": 0.0, "cached": True}
    t0 = time.perf_counter()
    import numba  # noqa: F401  (timed apart from the compilation)

    t1 = time.perf_counter()
    b = budget if budget is not None else active()
    if not prepare("column", wait=True, budget=b):
        raise OutOfTime(b, [f"{GROUPS['column']['label']}: not finished within the budget"])
    _build_column()
    t2 = time.perf_counter()
    return {"import_s": t1 - t0, "compile_s": t2 - t1, "cached": False}


def _build_column() -> None:
    """The column's loop compiled in this process (a compile, or numba's cache loaded): jit, a tiny run."""
    from dynsys.step.compiled import jit

    with _LOCK:
        if "advance" in _COMPILED:
            return
        adv, st = jit(col.advance), jit(col.start)
        # first calls on a tiny column: numba compiles (or loads from its cache) now
        cfg = ColumnConfig(n_grains=2, e=0.5, gamma=3.0, cycles=1, samples_per_cycle=2, contact_time=1e-3)
        _run(cfg, ColumnStart(gap=0.1), adv, st, max_events=10_000, deadline=None, progress=False,
             record_impacts=2)
        _COMPILED["advance"], _COMPILED["start"] = adv, st
    from dynsys.step.compiled import _stamp_built

    _stamp_built("column")


def _register_column() -> None:
    from dynsys.step.compiled import register_group

    register_group("column", functions=(col.advance, col.start), build="dynsys.layer.engine:_build_column",
                   label="compiling the layer's event loop, once per machine")


_register_column()


def _loop(compiled: bool, budget=None):
    """(advance, start, compiled?): the compiled loop when it is loaded or loadable now; else the
    Python form (the same source), while a cold cache is compiled ahead (``_run`` switches to the
    compiled form between chunks once it is ready)."""
    from dynsys.step.compiled import available, prepare

    if not compiled:
        return col.advance, col.start, False
    if "advance" not in _COMPILED:
        if not available() or not prepare("column", wait=False, budget=budget):
            return col.advance, col.start, False
        _build_column()
    return _COMPILED["advance"], _COMPILED["start"], True


# -----------------------------------------------------------------------------
# bounds
# -----------------------------------------------------------------------------


def run_memory(config: ColumnConfig, record_impacts: int = 0) -> int:
    """Bytes a run allocates: grain arrays and event tree O(N), records O(cycles)."""
    n = config.n_grains
    m, *_ = col.layout(n)
    grains = n * (5 * 8 + 1) + m * 8 * 3
    samples = config.cycles * config.samples_per_cycle * col.SAMPLE_COLS * 8
    cycles = config.cycles * col.CYCLE_COLS * 8
    episodes = _episode_capacity(config) * col.EPISODE_COLS * 8
    bins = (config.samples_per_cycle * 2 + min(config.profile_bins, n) * col.RANK_COLS + HIST_BINS + 3) * 8 \
        + 4 * n * 8
    return grains + samples + cycles + episodes + bins + record_impacts * col.LOG_COLS * 8


def _episode_capacity(config: ColumnConfig) -> int:
    # contacts more than collision_gap apart make new collisions: at most 2π/gap + 1 per cycle
    per_cycle = math.floor(2.0 * math.pi / config.collision_gap) + 1
    return config.cycles * per_cycle + 16


def _check_bounds(config: ColumnConfig, record_impacts: int) -> None:
    need = run_memory(config, record_impacts)
    check_memory("cycles", config.cycles, need,
                 f"{config.n_grains} grains, {config.cycles} cycles × {config.samples_per_cycle} samples")
    work = float(config.n_grains) * (config.cycles + config.transient_cycles) * config.samples_per_cycle
    if work > MAX_SAMPLE_WORK:
        raise ParameterError("samples_per_cycle", config.samples_per_cycle,
                             f"N × samples = {work:.3g} grain visits exceeds MAX_SAMPLE_WORK = {MAX_SAMPLE_WORK:.3g} "
                             "(each sample visits every grain): fewer cycles or samples")


class _Deadline:
    """A wall-clock bound (until the shared ``dynsys._budget`` lands: any object with ``expired()`` works too)."""

    def __init__(self, max_seconds):
        self.limit = max_seconds
        if max_seconds is None or hasattr(max_seconds, "expired"):
            self.end = None
        else:
            x = check_positive("max_seconds", max_seconds)
            self.end = time.monotonic() + x

    def expired(self) -> bool:
        if self.limit is None:
            return False
        if self.end is None:
            return bool(self.limit.expired())
        return time.monotonic() >= self.end

    def message(self) -> str:
        lim = self.limit if self.end is not None else getattr(self.limit, "max_seconds", self.limit)
        return f"wall-clock bound max_seconds={lim} s reached"


# -----------------------------------------------------------------------------
# runs
# -----------------------------------------------------------------------------


def _initial_state(config: ColumnConfig, start: ColumnStart):
    """Reduced positions, velocities and on-floor flags at the start phase."""
    n = config.n_grains
    rng = np.random.default_rng(start.seed)
    ph = start.phase
    if config.plate == "sine":
        yp, up = config.gamma * math.sin(ph), config.gamma * math.cos(ph)
    else:
        yp, up = 0.0, 0.0
    if config.plate == "none":
        y = np.sort(rng.uniform(0.0, config.length, n))
        v = rng.normal(0.0, start.spread, n) if start.spread > 0 else np.zeros(n)
        if n > 1:
            v -= v.mean()
    else:
        y = yp + start.gap * np.arange(n)
        w = rng.normal(0.0, start.spread, n) if start.spread > 0 else np.zeros(n)
        v = up + w
    if start.positions is not None:
        if len(start.positions) != n:
            raise ParameterError("positions", len(start.positions), f"must hold n_grains = {n} values")
        y = np.array(start.positions, dtype=float)
    if start.velocities is not None:
        if len(start.velocities) != n:
            raise ParameterError("velocities", len(start.velocities), f"must hold n_grains = {n} values")
        v = np.array(start.velocities, dtype=float)
    if config.plate != "none" and y[0] < yp:
        raise ParameterError("positions", float(y[0]), f"the bottom grain starts below the floor ({yp:.17g})")
    on_floor = np.zeros(n, dtype=np.bool_)
    if config.plate != "none":
        for i in range(n):
            if y[i] == yp and v[i] == up:
                on_floor[i] = True
            else:
                break
    return np.ascontiguousarray(y), np.ascontiguousarray(v), on_floor


def _run(config, start, adv, st, *, max_events, deadline, progress, record_impacts, compiled=True, switch=None):
    """The loop and its arrays; returns the raw state for :func:`_record`.

    ``switch``: called between chunks while the loop runs as Python, returns the compiled
    ``advance`` once it is ready (else None): the same source, so the same bits."""
    n = config.n_grains
    m, *_ = col.layout(n)
    fp = np.zeros(col.NFP)
    ip = np.zeros(col.NIP, dtype=np.int64)
    mode = {"sine": col.SINE, "rest": col.REST, "none": col.NONE}[config.plate]
    fp[col.FP_GAMMA] = config.gamma
    fp[col.FP_TAU_S] = takeoff_phase(config.gamma) if mode == col.SINE else 0.0
    fp[col.FP_E] = config.e
    fp[col.FP_R] = config.restitution
    fp[col.FP_TC] = config.contact_time
    fp[col.FP_G] = 0.0 if mode == col.NONE else 1.0
    fp[col.FP_L] = config.length
    fp[col.FP_D] = config.diameter
    fp[col.FP_GAP] = config.collision_gap
    fp[col.FP_SPAN] = COLLAPSE_SPAN
    fp[col.FP_CTOL] = config.chatter_tol
    rb = min(config.profile_bins, n)
    ip[col.IP_N] = n
    ip[col.IP_MODE] = mode
    ip[col.IP_S] = config.samples_per_cycle
    ip[col.IP_TRANS] = config.transient_cycles
    ip[col.IP_END] = config.transient_cycles + config.cycles
    ip[col.IP_COLLAPSE] = config.collapse_events
    ip[col.IP_RB] = rb
    ip[col.IP_LOGCAP] = record_impacts
    ip[col.IP_EPCAP] = _episode_capacity(config)
    ip[col.IP_M] = m
    ip[col.IP_SCAP] = config.cycles * config.samples_per_cycle + 1
    ip[col.IP_CCAP] = config.cycles
    fs = np.zeros(col.NFS)
    ist = np.zeros(col.NIS, dtype=np.int64)
    Y, V, on_floor = _initial_state(config, start)
    TT = np.zeros(n)
    LAST = np.zeros(n)
    tk = np.zeros(m)
    tw = np.zeros(2 * m, dtype=np.int64)
    dirty = np.zeros(n + 16, dtype=np.int64)  # slots to re-predict: at most N + 4 at the start, < 16 per event
    nkey = np.zeros(4)
    samples = np.full((ip[col.IP_SCAP], col.SAMPLE_COLS), np.nan)
    cyc = np.zeros((config.cycles, col.CYCLE_COLS))
    eps = np.zeros((ip[col.IP_EPCAP], col.EPISODE_COLS))
    phase_acc = np.zeros((config.samples_per_cycle, 2))
    rank_acc = np.zeros((rb, col.RANK_COLS))
    log = np.zeros((record_impacts, col.LOG_COLS))
    scratch = np.zeros((4, n))
    scratch[3] = 1.0  # the grains' masses (equal, per unit grain mass)
    vdist = np.zeros(HIST_BINS + 3)
    t0 = time.perf_counter()
    status, bound, message = Status.COMPLETED, "", ""
    if not st(fp, ip, fs, ist, Y, V, TT, LAST, tk, tw, dirty, nkey, on_floor, float(start.phase)):
        status, message = Status.FAILED, "the first landing solve found no landing"
    bar = None
    if status == Status.COMPLETED:
        from dynsys._progress import progress_bar

        bar = progress_bar(progress, total=config.transient_cycles + config.cycles,
                           desc=f"column N={n}", unit="cycle")
    shown = 0
    chunk = CHUNK_EVENTS if compiled else CHUNK_EVENTS // 100
    try:
        while status == Status.COMPLETED:
            left = max_events - int(ist[col.IS_ITER])
            if left <= 0:
                status, bound = Status.TIME_LIMIT, "events"
                message = f"event bound max_events={max_events} reached"
                break
            if switch is not None and not compiled:
                fast = switch()
                if fast is not None:
                    adv, compiled, chunk = fast, True, CHUNK_EVENTS
            code = adv(fp, ip, fs, ist, Y, V, TT, LAST, tk, tw, dirty, nkey, samples, cyc, eps, phase_acc,
                       rank_acc, log, scratch, vdist, min(left, chunk))
            if bar is not None and ist[col.IS_K] > shown:
                bar.update(int(ist[col.IS_K]) - shown)
                shown = int(ist[col.IS_K])
            if code == col.DONE:
                break
            if code == col.COLLAPSE:
                status, bound = Status.COLLAPSED, "collapse"
                message = (f"inelastic collapse at cycle {int(ist[col.IS_K])}, phase {fs[col.FS_NOW]:.12g} rad: "
                           f"more than {config.collapse_events} events within {COLLAPSE_SPAN:g} rad "
                           "(the TC model, contact_time > 0, prevents it)")
                break
            if code == col.NO_FLOOR_LANDING:
                status, message = Status.FAILED, "the landing solve found no landing (see dynsys.step.flight)"
                break
            if deadline is not None and deadline.expired():
                status, bound, message = Status.TIME_LIMIT, "seconds", deadline.message()
                break
    finally:
        if bar is not None:
            bar.close()
    elapsed = time.perf_counter() - t0
    return dict(fp=fp, ip=ip, fs=fs, ist=ist, Y=Y, V=V, TT=TT, samples=samples, cyc=cyc, eps=eps, phase_acc=phase_acc,
                rank_acc=rank_acc, log=log, vdist=vdist, status=status, bound=bound, message=message, elapsed=elapsed)


def _record(config, start, raw, *, engine_config, drive, grains) -> LayerResult:
    n = config.n_grains
    ist, fs = raw["ist"], raw["fs"]
    if ist[col.IS_EPOPEN] == 1:  # the open plate collision at the end
        col._close_episode(fs, ist, raw["eps"], raw["ip"])
    ns = int(ist[col.IS_NSAMP])
    smp = raw["samples"][:ns]
    nc = int(ist[col.IS_NCYC])
    cyc = raw["cyc"][:nc] / n
    cyc[:, 5:] *= n  # the strobe columns are not per-grain sums
    ne = int(ist[col.IS_NEP])
    eps = raw["eps"][:ne].copy()
    eps[:, 3:5] /= n
    pa = raw["phase_acc"]
    ra = raw["rank_acc"]
    with np.errstate(invalid="ignore", divide="ignore"):
        t_phase = pa[:, 0] / pa[:, 1]
        t_prof = ra[:, 0] / ra[:, 2]
        h_prof = ra[:, 1] / ra[:, 2]
        d_prof = np.where(ra[:, 4] > 0, ra[:, 3] / ra[:, 4], np.nan)
    p_prof = d_prof * config.diameter if config.diameter > 0 else np.zeros_like(d_prof)
    nl = int(ist[col.IS_NLOG])
    log = raw["log"][:nl]
    k = int(ist[col.IS_K])
    recorded = 0.0
    if k >= config.transient_cycles:
        recorded = (k - int(ist[col.IS_KREC0])) + (fs[col.FS_NOW] - fs[col.FS_TREC0]) / (2.0 * math.pi)
        recorded = min(max(recorded, 0.0), float(config.cycles))
    message = raw["message"]
    if ist[col.IS_EPLOST]:
        message = (message + "; " if message else "") + f"{int(ist[col.IS_EPLOST])} plate collisions not recorded"
    cfg = {**config.to_dict(), **engine_config, "start": dataclasses.asdict(start),
           "events": int(ist[col.IS_ITER])}
    # the grains at the end of the run (heights of their centres above the plate's mean, velocities)
    now = float(fs[col.FS_NOW])
    fin = [col._state(i, now, raw["fp"], raw["ip"], ist, raw["Y"], raw["V"], raw["TT"]) for i in range(n)]
    final_x = np.array([y + config.diameter * (0.5 + i) for i, (y, _v) in enumerate(fin)])
    final_v = np.array([v for _y, v in fin])
    return LayerResult(
        engine="column", config=cfg, drive=drive, grains=grains, status=raw["status"], message=message,
        bound_reached=raw["bound"], cycles=recorded, n_collisions=int(ist[col.IS_NCOLL]),
        n_plate_impacts=int(ist[col.IS_NIMP]), elapsed_s=raw["elapsed"],
        sample_time=smp[:, 0], com_height=smp[:, 1], com_velocity=smp[:, 2], temperature=smp[:, 3],
        temperature_com=smp[:, 4], kinetic=smp[:, 5], mean_gap=smp[:, 6], gap_cv=smp[:, 7],
        plate_momentum=cyc[:, 0], plate_impulse=cyc[:, 1], plate_work=cyc[:, 2], dissipation_grains=cyc[:, 3],
        dissipation_plate=cyc[:, 4], strobe_height=cyc[:, 5], strobe_velocity=cyc[:, 6],
        collision_start=eps[:, 0], collision_end=eps[:, 1], collision_phase=eps[:, 2],
        collision_momentum=eps[:, 3], collision_work=eps[:, 4], collision_impacts=eps[:, 5].astype(np.int64),
        collision_v_before=eps[:, 6], temperature_phase=t_phase, temperature_profile=t_prof,
        height_profile=h_prof, density_profile=d_prof, packing_profile=p_prof,
        impact_cycle=log[:, 0].astype(np.int64), impact_phase=log[:, 1],
        impact_grain=log[:, 2].astype(np.int64), impact_velocity=log[:, 3],
        velocity_hist=raw["vdist"][:HIST_BINS].copy(), velocity_moments=raw["vdist"][HIST_BINS:].copy(),
        final_height=final_x, final_velocity=final_v,
    )


def run_column(config: ColumnConfig, start: ColumnStart | None = None, *, max_events: int | None = None,
               max_seconds=None, progress: bool | None = None, record_impacts: int = 0,
               compiled: bool = True, drive: Drive | None = None, grains: Grains | None = None,
               engine_config: dict | None = None) -> LayerResult:
    """Run the event-driven column from a dimensionless configuration.

    Parameters
    ----------
    config : ColumnConfig
    start : ColumnStart, optional
        Default: the grains at rest on the floor, in contact, at phase 0.
    max_events : int, optional
        Bound on events (default :data:`DEFAULT_MAX_EVENTS`).
    max_seconds : float, optional
        Wall-clock bound, s, or any object with ``expired()`` (module docstring).
    progress : bool, optional
        tqdm bar of plate cycles on stderr (default: when a terminal watches).
    record_impacts : int, default 0
        Keep the first this many grain-plate impacts (cycle, phase, grain, w⁻) in the record.
    compiled : bool, default True
        False runs the same loop as Python (slow; the benchmark's baseline).
    drive, grains : optional
        SI scales stored in the record (:func:`simulate` passes them).
    engine_config : dict, optional
        Extra settings stored in the record's ``config``.

    Returns
    -------
    LayerResult
    """
    if not isinstance(config, ColumnConfig):
        raise ParameterError("config", config, "must be a dynsys.layer.ColumnConfig")
    start = ColumnStart() if start is None else start
    if not isinstance(start, ColumnStart):
        raise ParameterError("start", start, "must be a dynsys.layer.ColumnStart")
    max_events = DEFAULT_MAX_EVENTS if max_events is None else check_positive_int("max_events", max_events)
    record_impacts = check_nonnegative_int("record_impacts", record_impacts)
    _check_bounds(config, record_impacts)
    deadline = _Deadline(max_seconds) if max_seconds is not None else None
    from dynsys._budget import Budget, as_budget

    budget = max_seconds if isinstance(max_seconds, Budget) else (
        as_budget(max_seconds) if isinstance(max_seconds, (int, float)) else None)
    adv, st, fast = _loop(bool(compiled), budget)

    def switch():
        a, _, ok = _loop(True, budget)
        return a if ok else None

    raw = _run(config, start, adv, st, max_events=max_events, deadline=deadline, progress=progress,
               record_impacts=record_impacts, compiled=fast, switch=switch if compiled and not fast else None)
    return _record(config, start, raw, engine_config=engine_config or {}, drive=drive, grains=grains)


def simulate(gamma: float, *, n_grains: int, e: float, restitution: float = 0.0,
             contact_time: float = DEFAULT_CONTACT_TIME_S, diameter: float = 0.0, lam: float = PAPER_GRAINS.lam,
             m: float = PAPER_GRAINS.m, spread: float = 0.0, seed: int = 0, phase: float = 0.0,
             frequency_hz: float = PAPER_FREQUENCY_HZ, g: float = STANDARD_GRAVITY, cycles: int = DEFAULT_CYCLES,
             transient_cycles: int = DEFAULT_TRANSIENT_CYCLES, samples_per_cycle: int = DEFAULT_SAMPLES_PER_CYCLE,
             profile_bins: int = DEFAULT_PROFILE_BINS, max_events: int | None = None, max_seconds=None,
             progress: bool | None = None, record_impacts: int = 0) -> LayerResult:
    """A column of N grains on the sinusoidal plate, SI at the edges (issue 19).

    Parameters
    ----------
    gamma : float
        Γ = 4π²f²A/g (> 1).
    n_grains : int
        N >= 1.
    e : float
        Inter-grain restitution in [0, 1].
    restitution : float, default 0.0
        Grain-plate restitution r in [0, 1] (0: the paper's plate).
    contact_time : float, default :data:`DEFAULT_CONTACT_TIME_S` (1e-5 s)
        TC contact duration t_c, s; 0 switches the TC model off.
    diameter : float, default 0.0
        Grain diameter d, m (0: point grains; in 1-D it only shifts heights).
    lam : float, default ``PAPER_GRAINS.lam`` (1 µm)
        Mean free gap λ between neighbours at the start, m (the grains start at rest
        relative to the plate, stacked with this gap, the bottom one on the plate).
    m : float, default ``PAPER_GRAINS.m`` (9e-8 kg)
        Grain mass, kg (only the SI values of energies and powers depend on it).
    spread : float, default 0.0
        Standard deviation of random start velocities about the plate's, m/s.
    seed : int, default 0
        Seed of those velocities.
    phase : float, default 0.0
        Start phase in [0, 2π), rad.
    frequency_hz, g : float
        Drive frequency (Hz) and gravity (m/s²) (:class:`~dynsys.config.params.Drive`).
    cycles, transient_cycles, samples_per_cycle, profile_bins : int
        Recorded plate cycles, cycles before recording, samples per cycle, rank bins.
    max_events, max_seconds, progress, record_impacts
        As :func:`run_column`.

    Returns
    -------
    LayerResult
        ``engine="column"``; SI through its ``drive`` and ``grains`` (``grains`` is None for e = 1).
    """
    drive = Drive(gamma=gamma, frequency_hz=frequency_hz, g=g)
    e = _unit("e", e, "inter-grain restitution")
    lam = check_positive("lam", lam)
    m = check_positive("m", m)
    grains = Grains(e=e, lam=lam, m=m) if e < 1.0 else None
    tc = check_nonnegative("contact_time", contact_time)
    config = ColumnConfig(
        n_grains=n_grains, e=e, gamma=drive.gamma, plate="sine", restitution=restitution,
        contact_time=drive.time_from_si(tc), diameter=drive.length_from_si(check_nonnegative("diameter", diameter)),
        cycles=cycles, transient_cycles=transient_cycles, samples_per_cycle=samples_per_cycle,
        profile_bins=profile_bins)
    start = ColumnStart(phase=phase, gap=drive.length_from_si(lam),
                        spread=drive.velocity_from_si(check_nonnegative("spread", spread)), seed=seed)
    extra = {"contact_time_s": tc, "diameter_m": diameter, "lam_m": lam, "m_kg": m, "spread_m_s": spread,
             "frequency_hz": drive.frequency_hz, "g_m_s2": drive.g}
    return run_column(config, start, max_events=max_events, max_seconds=max_seconds, progress=progress,
                      record_impacts=record_impacts, drive=drive, grains=grains, engine_config=extra)
