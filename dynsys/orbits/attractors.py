"""Coexisting attractors of the impact map: which motion each start leads to, and how often.

An answer found from one start (:func:`dynsys.find_orbit`, :func:`dynsys.orbits.lyapunov.lyapunov_exponents`)
is the attractor *of that start*.  :func:`attractors` runs many starts (a grid or a
seeded random set of take-off phase × take-off relative velocity, or drops from
given heights), identifies where each one ends, merges the same attractor reached
from different starts and returns every attractor with its basin fraction and a
representative start; the starts it cannot place are counted and reported.

How a start is placed (every loop bounded)
------------------------------------------
1. **Run.**  Each start is run on the compiled kernel step
   (:func:`dynsys.step.kernel.settle_core`, threads over blocks of starts) for at most
   ``n_steps`` map steps; a start whose states repeat to :data:`SETTLE_TOL` after m <=
   ``max_period_steps`` steps for three periods stops there.  The last
   :func:`ring_size` states of every start are kept.
2. **Periodic orbits** (signature, multipliers).  A start whose last states recur
   after m steps to within :data:`~dynsys.orbits.returnmap.CANDIDATE_TOL` seeds Newton's
   method on ``P^m(x) = x`` from its last state (the orbit solver of
   :mod:`dynsys.orbits.returnmap`, 2×2 for r > 0).  A converged orbit with
   spectral radius <= 1 + ``MARGINAL_TOL`` is an attractor.  **Merging:** two solves are
   the same orbit when their signatures agree and their canonical impacts agree to
   :data:`MERGE_TOL` (1e-8 rad; Newton solves to ``ORBIT_TOL`` = 1e-11, and a solve's
   error is at most its conditioning times that: 1e-8 allows a conditioning of 1000;
   solves of one orbit from 30-40 different starts agree to 4e-14, and distinct orbits
   of one signature lie far apart, ``docs/attractors.md``).  **Membership** is
   ``find_orbit``'s acceptance: a start belongs to the orbit when each of its last
   ``max(2m, 8)`` states (one period, for a start that settled) lies within
   :data:`~dynsys.orbits.returnmap.DETECT_TOL` (1e-3 rad; g/ω relative above 1 g/ω) of a
   point of the orbit, or when all its recorded states lie within ``APPROACH_TOL`` (0.1)
   and the last period is closer than the first (a slow approach, |μ| near 1).  An orbit
   whose pattern has a chatter (``C``) is a *chattering orbit*.
3. **Chaotic (or aperiodic) attractors** (Lyapunov exponents, extent).  A start that
   is not periodic seeds a continuation of :data:`SAMPLE_STEPS` map steps from its
   last state.  If that ends on a periodic orbit (by recurrence, or exactly: two steps
   that end at rest, ``S``/``C``, are followed by the same state, since the ball then
   leaves at tau_s whatever came before), the orbit is solved as in 2.  Otherwise the
   second half of the continuation is the attractor's sample, and its *extent* is the
   set of cells it visits on a fixed grid of :data:`EXTENT_CELLS` cells over phase
   [0, 2π) × w⁻ [w_lo, 0] (w_lo: the lowest w⁻ of the census), dilated by one cell.
   **Membership:** a start belongs to it when at least :data:`EXTENT_SHARE` (90 %) of its
   last states lie in the extent.  **Merging:** two samples are one attractor when
   90 % of either lies in the other's extent.  Its Lyapunov exponents are computed from
   its representative start (:func:`~dynsys.orbits.lyapunov.lyapunov_exponents`); it is
   ``"chaotic"`` if λ₁ > :data:`CHAOS_LAMBDA`, else ``"aperiodic"`` (quasi-periodic, or a
   period beyond the bounds).
4. Starts placed by no rule within :data:`MAX_SEEDS` seeds, or whose step failed, or
   not reached within ``max_seconds``, are *unresolved*: counted, with the reason.

The fractions of the attractors and the unresolved share sum to 1 exactly (they
partition the starts).  The model is the closed-form kernel's: restitution r >= 0
(r = 0 is the paper's completely inelastic ball), no drag.  Units: phases rad,
velocities g/ω, heights g/ω².
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import math
import os
import time as _time

import numpy as np

from dynsys._limits import check_memory, check_phase
from dynsys._validate import (
    ParameterError,
    check_finite,
    check_gamma,
    check_nonnegative_int,
    check_positive_int,
)
from dynsys.config.effects import Effects, check_effects
from dynsys.model.records import Start, Status, multiplier_json
from dynsys.orbits.returnmap import (
    APPROACH_TOL,
    CANDIDATE_NEWTON_ITER,
    CANDIDATE_TOL,
    DETECT_TOL,
    MARGINAL_TOL,
    ORBIT_TOL,
    SETTLED_TOL,
    PeriodicOrbit,
    _failed,
    _minimal_period,
    _newton,
    _solve,
    mapper,
    period_of,
)

__all__ = [
    "DEFAULT_GRID",
    "PHASE_RANGE",
    "VELOCITY_RANGE",
    "CENSUS_STEPS",
    "MAX_PERIOD_STEPS",
    "SETTLE_TOL",
    "SETTLE_MIN",
    "MERGE_TOL",
    "SAMPLE_STEPS",
    "EXTENT_CELLS",
    "EXTENT_SHARE",
    "CHAOS_LAMBDA",
    "CENSUS_LYAPUNOV_STEPS",
    "MAX_SEEDS",
    "MAX_RESET_PERIOD",
    "UNRESOLVED",
    "Starts",
    "Attractor",
    "AttractorCensus",
    "MatchTable",
    "attractors",
    "census_memory",
    "ring_size",
    "run_starts",
    "orbit_from_census",
    "identify_record",
]

DEFAULT_GRID: int = 64
"""Starts per axis of the default census grid (64 × 64 take-off phases × velocities)."""

PHASE_RANGE: tuple[float, float] = (0.0, 2.0 * math.pi)
"""Default range of take-off phases, rad: the whole plate cycle."""

VELOCITY_RANGE: tuple[float, float] = (0.0, 2.0 * math.pi)
"""Default range of take-off relative velocities w0 >= 0, g/ω.

A ball leaving with relative velocity w0 flies about 2·w0 rad (the plate's motion
averages out over a cycle), so w0 up to 2π covers flights of up to ~2 plate cycles:
every motion of period 1 and 2 is launched, and longer ones are reached through them."""

CENSUS_STEPS: int = 500
"""Default bound on the map steps run from each start.  An approach with multiplier
|μ| = 0.9 per step shrinks an O(1) distance below ``DETECT_TOL`` = 1e-3 in 66 steps;
slower approaches still recur to ``CANDIDATE_TOL`` and are solved by Newton, and
starts in a long transient seed a continuation (:data:`SAMPLE_STEPS`)."""

MAX_PERIOD_STEPS: int = 32
"""Largest period in map steps detected in the records of a start (the periods of
``find_orbit``'s default bound; orbits through a step that ends at rest are found
exactly up to :data:`MAX_RESET_PERIOD` steps)."""

SETTLE_TOL: float = SETTLED_TOL
"""A start stops once its states repeat to this (rad; g/ω relative above 1 g/ω) for three
periods: ``find_orbit``'s :data:`~dynsys.orbits.returnmap.SETTLED_TOL` (periodic to rounding)."""

SETTLE_MIN: int = 8
"""Fewest consecutive repetitions before a start stops (``find_orbit``'s recurrence span ``max(2m, 8)``)."""

MERGE_TOL: float = 1e-8
"""Two Newton-solved orbits of one signature are one attractor when their canonical impacts
agree to this (rad; g/ω relative above 1 g/ω): 1000 × ``ORBIT_TOL`` (module docstring)."""

SAMPLE_STEPS: int = 4000
"""Map steps of the continuation of a seed that is not periodic (its second half is the
attractor's sample: 2000 states, about 30 per visited cell of a chaotic band of ~60 cells)."""

EXTENT_CELLS: tuple[int, int] = (64, 64)
"""Cells of the extent grid: phase [0, 2π) × w⁻ [w_lo, 0]."""

EXTENT_SHARE: float = 0.9
"""Share of a start's last states (or of a sample) that must lie in an extent for membership
(or merging): a start on the attractor has all of them there up to the part of the
natural measure the 2000-state sample missed, which the one-cell dilation covers; a
start on another attractor has almost none there."""

CHAOS_LAMBDA: float = 0.01
"""λ₁ (per map step) above which a non-periodic attractor is called chaotic: about three times
the scatter of λ₁ estimated over :data:`CENSUS_LYAPUNOV_STEPS` steps (0.0036 and 0.0024 between
six windows on the chaotic attractors at Γ = 1.6 and 1.75, r = 0.5, whose λ₁ are 0.087 and
0.37; ``docs/attractors.md``)."""

CENSUS_LYAPUNOV_STEPS: int = 10_000
"""Map steps of the Lyapunov exponents of each non-periodic attractor of a census."""

MAX_SEEDS: int = 64
"""Bound on the seeds (Newton solves and continuations of new starts) of one census."""

MAX_RESET_PERIOD: int = 1000
"""Longest period, map steps, recognised exactly from two steps that end at rest."""

UNRESOLVED: int = -1
"""Label of a start that no rule placed (its reason is counted in ``AttractorCensus.unresolved``)."""

_RING_EXTRA = 16


def ring_size(max_period_steps: int) -> int:
    """States kept per start: ``2·(max_period_steps + 1) + 16`` (``find_orbit``'s record length)."""
    return 2 * (int(max_period_steps) + 1) + _RING_EXTRA


def census_memory(n_starts: int, max_period_steps: int = MAX_PERIOD_STEPS) -> int:
    """Bytes a census of ``n_starts`` holds at its peak: the rings (phase, w⁻, cycles, kind: 8 B
    each), their chronological copies, and the recurrence and distance temporaries (≈ 3 more)."""
    K = ring_size(max_period_steps)
    return int(n_starts) * (K * 32 * 2 + K * 8 * 3 + 64)


# -----------------------------------------------------------------------------
# starts
# -----------------------------------------------------------------------------


def _range(name: str, value, *, lo_min: float | None = None, phase: bool = False) -> tuple[float, float]:
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ParameterError(name, value, "must be a pair (lo, hi)") from None
    chk = check_phase if phase else check_finite
    lo, hi = chk(name, lo), chk(name, hi)
    if not lo < hi:
        raise ParameterError(name, value, "must have lo < hi")
    if lo_min is not None and lo < lo_min:
        raise ParameterError(name, value, f"must have lo >= {lo_min:g}")
    return float(lo), float(hi)


def _centres(lo: float, hi: float, n: int) -> np.ndarray:
    """Cell centres of n equal cells of [lo, hi] (a basin image's pixel centres)."""
    return lo + (np.arange(n) + 0.5) * ((hi - lo) / n)


STARTS_BYTES: int = 48
"""Bytes per start that building a :class:`Starts` holds at its peak (phase, height, velocity
and numpy's temporaries, 8 B each)."""


def _check_count(name: str, value, n: int) -> None:
    """Refuse a set of ``n`` starts whose arrays cannot be held (before allocating them)."""
    check_memory(name, value, float(n) * STARTS_BYTES, f"{n} starts × {STARTS_BYTES} B")


def _shape(name: str, resolution) -> tuple[int, int]:
    if isinstance(resolution, (int, np.integer)) and not isinstance(resolution, bool):
        n = check_positive_int(name, int(resolution))
        return n, n
    try:
        n, m = resolution
    except (TypeError, ValueError):
        raise ParameterError(name, resolution, "must be a positive int or a pair (n_phase, n_velocity)") from None
    return check_positive_int(name, n), check_positive_int(name, m)


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class Starts:
    """The initial conditions of a census (build with :meth:`grid`, :meth:`random`, :meth:`drops`, :meth:`given`).

    Start i is the ball at phase ``phase[i]`` (rad) with gap ``height[i]`` (g/ω², 0 on
    the plate) and relative velocity ``velocity[i]`` (g/ω).  A take-off start has
    height 0 and ``velocity >= 0`` (0: at rest on the plate, leaving at once inside the
    take-off window, else at the next take-off instant).  A drop has height > 0 and
    is released at rest in the laboratory: its relative velocity is ``-Γ cos(phase)``,
    set at the census's Γ (``velocity`` is NaN until then).

    Attributes
    ----------
    kind : str
        ``"grid"``, ``"random"``, ``"drops"`` or ``"given"``.
    phase, height, velocity : numpy.ndarray
    shape : tuple
        ``(n_phase, n_velocity)`` of a grid (``(n_phase, n_height)`` of drops), else ``(n,)``.
    ranges : dict
        The ranges sampled (rad, g/ω, g/ω²).
    seed : int or None
        Seed of a random set (numpy's default generator).
    """

    kind: str
    phase: np.ndarray
    height: np.ndarray
    velocity: np.ndarray
    shape: tuple
    ranges: dict
    seed: int | None = None

    def __len__(self) -> int:
        return int(self.phase.size)

    @classmethod
    def grid(cls, resolution=DEFAULT_GRID, *, phase=PHASE_RANGE, velocity=VELOCITY_RANGE) -> "Starts":
        """``n × m`` take-off starts at the cell centres of phase × velocity (``resolution`` n or (n, m)).

        Index ``i = a·m + b`` is phase cell a, velocity cell b (row-major over (phase, velocity)).
        """
        n, m = _shape("resolution", resolution)
        _check_count("resolution", resolution, n * m)
        p = _range("phase", phase, phase=True)
        v = _range("velocity", velocity, lo_min=0.0)
        ph = np.repeat(_centres(*p, n), m)
        w = np.tile(_centres(*v, m), n)
        return cls(kind="grid", phase=ph, height=np.zeros(ph.size), velocity=w, shape=(n, m),
                   ranges={"phase": p, "velocity": v})

    @classmethod
    def random(cls, count: int, *, seed: int = 0, phase=PHASE_RANGE, velocity=VELOCITY_RANGE) -> "Starts":
        """``count`` take-off starts uniform in phase × velocity, from ``numpy.random.default_rng(seed)``."""
        count = check_positive_int("count", count)
        _check_count("count", count, count)
        seed = check_nonnegative_int("seed", seed)
        p = _range("phase", phase, phase=True)
        v = _range("velocity", velocity, lo_min=0.0)
        rng = np.random.default_rng(seed)
        ph = rng.uniform(p[0], p[1], count)
        w = rng.uniform(v[0], v[1], count)
        return cls(kind="random", phase=ph, height=np.zeros(count), velocity=w, shape=(count,),
                   ranges={"phase": p, "velocity": v}, seed=seed)

    @classmethod
    def drops(cls, resolution=DEFAULT_GRID, *, height, phase=PHASE_RANGE) -> "Starts":
        """``n × m`` drops at rest (in the laboratory) from heights in ``height`` (g/ω², lo > 0) at phases
        in ``phase`` (rad)."""
        n, m = _shape("resolution", resolution)
        _check_count("resolution", resolution, n * m)
        p = _range("phase", phase, phase=True)
        h = _range("height", height)
        if not h[0] > 0.0:
            raise ParameterError("height", height, "must have lo > 0 (a drop starts above the plate)")
        ph = np.repeat(_centres(*p, n), m)
        hh = np.tile(_centres(*h, m), n)
        return cls(kind="drops", phase=ph, height=hh, velocity=np.full(ph.size, np.nan), shape=(n, m),
                   ranges={"phase": p, "height": h})

    @classmethod
    def given(cls, starts) -> "Starts":
        """Explicit starts: :class:`dynsys.Start` records, or ``(phase rad, take-off velocity g/ω)`` pairs."""
        ph, hh, ww = [], [], []
        try:
            items = list(starts)
        except TypeError:
            raise ParameterError("starts", starts, "must be a sequence of dynsys.Start or (phase, velocity) pairs") \
                from None
        if not items:
            raise ParameterError("starts", starts, "must hold at least one start")
        for s in items:
            if isinstance(s, Start):
                check_phase("starts", s.phase)
                ph.append(s.phase)
                hh.append(0.0 if s.on_plate else float(s.height))
                ww.append(0.0 if s.on_plate else s.velocity)
            else:
                try:
                    p, v = s
                except (TypeError, ValueError):
                    raise ParameterError("starts", s, "each start must be a dynsys.Start or a (phase, velocity) "
                                                      "pair") from None
                p, v = check_phase("starts", p), check_finite("starts", v)
                if v < 0.0:
                    raise ParameterError("starts", s, "a take-off velocity must be >= 0 (use a dynsys.Start with "
                                                      "a height for a ball in flight)")
                ph.append(p)
                hh.append(0.0)
                ww.append(v)
        return cls(kind="given", phase=np.array(ph, dtype=float), height=np.array(hh, dtype=float),
                   velocity=np.array(ww, dtype=float), shape=(len(ph),), ranges={})

    def arrays(self, gamma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(phase reduced to [0, 2π), gap, relative velocity)`` of every start at Γ (drops get ``-Γ cos φ``)."""
        ph = np.mod(self.phase, 2.0 * math.pi)
        ph = np.where(ph >= 2.0 * math.pi, 0.0, ph)
        w = self.velocity
        if self.kind == "drops":
            w = -gamma * np.cos(self.phase)
        return np.ascontiguousarray(ph), np.ascontiguousarray(self.height, dtype=float), np.ascontiguousarray(w)

    def start(self, i: int, gamma: float | None = None) -> Start:
        """Start i as a :class:`dynsys.Start` (for ``find_orbit``, ``lyapunov_exponents``, ``simulate``)."""
        i = int(i)
        h = float(self.height[i])
        w = float(self.velocity[i]) if self.kind != "drops" else -float(gamma) * math.cos(float(self.phase[i]))
        if h == 0.0 and w == 0.0:
            return Start(phase=float(self.phase[i]))
        return Start(phase=float(self.phase[i]), height=h, velocity=w)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "count": len(self), "shape": list(self.shape),
                "ranges": {k: list(v) for k, v in self.ranges.items()}, "seed": self.seed,
                "units": {"phase": "rad", "velocity": "g/ω (relative, at take-off)", "height": "g/ω²"}}

    def __repr__(self) -> str:
        rng = ", ".join(f"{k} [{a:.6g}, {b:.6g}]" for k, (a, b) in self.ranges.items())
        return f"Starts({self.kind}, {len(self)} starts" + (f", shape {self.shape}" if self.kind in ("grid", "drops")
                                                             else "") + (f", {rng}" if rng else "") + ")"


def as_starts(starts) -> Starts:
    """``starts`` as a :class:`Starts`: None (the default grid), an int n or (n, m) (a grid), a Starts,
    or a sequence of :class:`dynsys.Start` / ``(phase, velocity)`` pairs."""
    if starts is None:
        return Starts.grid()
    if isinstance(starts, Starts):
        return starts
    if isinstance(starts, Start):
        return Starts.given([starts])
    grid = isinstance(starts, (int, np.integer)) and not isinstance(starts, bool)
    grid = grid or (isinstance(starts, tuple) and len(starts) == 2 and
                    all(isinstance(x, (int, np.integer)) and not isinstance(x, bool) for x in starts))
    if grid:
        n, m = _shape("resolution", starts)
        _check_count("starts", starts, n * m)  # the caller's argument is starts
        return Starts.grid((n, m))
    return Starts.given(starts)


# -----------------------------------------------------------------------------
# running the starts (the compiled on-line reduction, threads over blocks)
# -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class StartRecords:
    """The last states of many starts in time order (:func:`run_starts`).

    ``phase``, ``w`` (N, K): phase mod 2π (rad), w⁻ (g/ω), NaN before a start's first
    state; ``cycles``, ``kind`` (N, K): the cycles and kind code of the step that reached
    each state; ``code`` (N,): :data:`dynsys.step.kernel.STEP_OK` or the failure;
    ``steps`` (N,): map steps taken; ``period`` (N,): the m it settled with (0: did not).
    """

    phase: np.ndarray
    w: np.ndarray
    cycles: np.ndarray
    kind: np.ndarray
    code: np.ndarray
    steps: np.ndarray
    period: np.ndarray
    computed: int

    def __len__(self):
        return int(self.code.size)


def _unroll(ring, steps, fill):
    """Ring rows (state j at column j % K) in time order, ``fill`` before the first state."""
    N, K = ring.shape
    j = steps[:, None] - (K - 1) + np.arange(K)[None, :]
    valid = j >= 0
    out = np.take_along_axis(ring, np.where(valid, j % K, 0), axis=1)
    if fill is not None:
        out = np.where(valid, out, fill)
    return out


def _settle_block(fn, gamma, tau_s, r, tol, max_hops, ph0, h0, w0, n_steps, max_m, K, stop):
    from dynsys.step.compiled import hop_buffer

    n = ph0.shape[0]
    i64 = np.int64
    out = (np.empty((n, K)), np.empty((n, K)), np.empty((n, K), dtype=i64), np.empty((n, K), dtype=i64),
           np.empty(n, dtype=i64), np.empty(n, dtype=i64), np.empty(n, dtype=i64))
    done = fn(gamma, tau_s, r, tol, max_hops, ph0, h0, w0, n_steps, max_m, SETTLE_TOL, SETTLE_MIN, hop_buffer(),
              np.zeros(max_m + 1, dtype=i64), *out, stop)
    return out, int(done)


THREAD_BLOCK: int = 256
"""Starts per block of the threads of :func:`run_starts` (the compiled core releases the GIL)."""


PYTHON_BLOCK: int = 8
"""Starts per block while the step runs as Python (a cold numba cache compiling ahead, or
``DYNSYS_JIT=never``): ~9 ms a start at the census's defaults, so the deadline and the
compiled form are looked at every ~0.1 s."""


def run_starts(gamma: float, r: float, ph0, h0, w0, *, n_steps: int, max_period_steps: int = MAX_PERIOD_STEPS,
               workers: int | None = None, deadline: float | None = None,
               progress: bool | None = False) -> tuple[StartRecords, int]:
    """Run many starts at Γ on the compiled step (:func:`dynsys.step.kernel.settle_core`); their last states.

    Blocks of :data:`THREAD_BLOCK` starts run on ``workers`` threads (default: the cores
    available) when the step is compiled; every start's arithmetic is its own, so the
    result does not depend on the blocks or the threads.  While the compiled step is not
    loaded (a cold cache compiling ahead in a child process, ``dynsys.step.compiled``)
    blocks of :data:`PYTHON_BLOCK` starts run on its Python form, and the compiled form
    takes over once it is ready.  ``deadline`` (``time.monotonic()``) stops starting new
    blocks, and a start still running then is stopped within ~1000 map steps (the core's
    ``stop`` flag, set by a timer thread; an interrupt sets it too): the starts not run get
    code -1 (:data:`dynsys.step.kernel.NOT_RUN`).  ``progress``: a bar over the starts
    (:mod:`dynsys._progress`).

    Returns
    -------
    (StartRecords, int)
        The records in time order, and how many starts were run.
    """
    from dynsys._budget import Budget
    from dynsys._progress import tracked
    from dynsys.model.chatter import CHATTER_TOL, MAX_CHATTER_IMPACTS
    from dynsys.model.hybrid import takeoff_phase
    from dynsys.step.compiled import kernels
    from dynsys.step.kernel import NOT_RUN

    n = int(ph0.shape[0])
    K = ring_size(max_period_steps)
    budget = None
    if deadline is not None:
        budget = Budget(None, argument="deadline")
        budget.deadline = float(deadline)
    ks = kernels(n * n_steps, wait=False, budget=budget)
    ts = takeoff_phase(gamma)
    i64 = np.int64
    ring_ph, ring_w = np.full((n, K), np.nan), np.full((n, K), np.nan)
    ring_cy, ring_k = np.zeros((n, K), dtype=i64), np.zeros((n, K), dtype=i64)
    code, steps, period = np.full(n, -1, dtype=i64), np.zeros(n, dtype=i64), np.zeros(n, dtype=i64)
    done = [0, 0]

    stop = np.zeros(1, dtype=i64)  # set at the deadline (a timer thread) or on the way out of an exception

    def one(fn, a, b):
        if stop[0] or (deadline is not None and _time.monotonic() > deadline):
            return a, b, None, 0
        out, d = _settle_block(fn, gamma, ts, r, CHATTER_TOL, MAX_CHATTER_IMPACTS, ph0[a:b], h0[a:b], w0[a:b],
                               n_steps, max_period_steps, K, stop)
        return a, b, out, d

    def take(res):
        a, b, out, d = res
        if out is None:
            return False
        ring_ph[a:b], ring_w[a:b], ring_cy[a:b], ring_k[a:b], code[a:b], steps[a:b], period[a:b] = out
        cut = np.flatnonzero(code[a:b] == NOT_RUN) + a  # stopped by the flag: nothing of them is kept
        ring_ph[cut], ring_w[cut], ring_cy[cut], ring_k[cut] = np.nan, np.nan, 0, 0
        done[0] += d
        done[1] += b - a - cut.size
        bar.update(b - a - cut.size)
        return cut.size == 0

    nw = workers if workers is not None else _cores()
    timer = None
    if deadline is not None:
        import threading

        timer = threading.Timer(max(0.0, deadline - _time.monotonic()), stop.fill, args=(1,))
        timer.daemon = True
        timer.start()
    with contextlib.ExitStack() as stack:
        stack.callback(stop.fill, 1)  # threads still running a block end it within ~1000 steps
        if timer is not None:
            stack.callback(timer.cancel)
        bar = stack.enter_context(tracked(progress, total=n, desc=f"census Γ={gamma:g}", unit="start"))
        a = 0
        while a < n and not ks.compiled:  # the Python form, until the compiled one is ready
            if not take(one(ks.settle, a, min(a + PYTHON_BLOCK, n))):
                a = n
                break
            a = min(a + PYTHON_BLOCK, n)
            ks = kernels((n - a) * n_steps, wait=False, budget=budget)
        blocks = [(b0, min(b0 + THREAD_BLOCK, n)) for b0 in range(a, n, THREAD_BLOCK)]
        fn = ks.settle
        if nw > 1 and len(blocks) > 1:
            with cf.ThreadPoolExecutor(max_workers=min(nw, len(blocks))) as ex:
                for res in ex.map(lambda ab: one(fn, *ab), blocks):
                    take(res)
        else:
            for b0, b1 in blocks:
                if not take(one(fn, b0, b1)):
                    break
    rec = StartRecords(phase=_unroll(ring_ph, steps, np.nan), w=_unroll(ring_w, steps, np.nan),
                       cycles=_unroll(ring_cy, steps, 0), kind=_unroll(ring_k, steps, 0), code=code, steps=steps,
                       period=period, computed=done[0])
    return rec, done[1]


def _cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


# -----------------------------------------------------------------------------
# distances, recurrences, extents (numpy over many starts)
# -----------------------------------------------------------------------------


def _dphi(a, b):
    """|a - b| wrapped to [0, π] (rad), for phases reduced to [0, 2π)."""
    d = np.abs(a - b)
    return np.minimum(d, 2.0 * math.pi - d)


def _dist(ph_a, w_a, ph_b, w_b):
    """The map-state distance of returnmap's residual: max(|Δφ| wrapped, |Δw⁻|/max(1, |w⁻|))."""
    return np.maximum(_dphi(ph_a, ph_b), np.abs(w_a - w_b) / np.maximum(1.0, np.abs(w_a)))


def _recurrences(ph, w, max_m: int) -> np.ndarray:
    """Recurrence distance of every m = 1 .. max_m per row: (N, max_m + 1), column 0 and missing ones inf.

    The recurrence of m is the largest distance between state j and state j - m over
    the last ``min(K - m, max(2m, 8))`` states (``find_orbit``'s candidate test).
    """
    N, K = ph.shape
    D = np.full((N, max_m + 1), np.inf)
    for m in range(1, max_m + 1):
        span = min(K - m, max(2 * m, 8))
        if span <= 0:
            break
        d = _dist(ph[:, K - span:], w[:, K - span:], ph[:, K - span - m:K - m], w[:, K - span - m:K - m])
        D[:, m] = np.where(np.isnan(d), np.inf, d).max(axis=1)
    return D


def _candidates(D_row, settled: int) -> list:
    """Periods (map steps) to try by Newton, in order: the settled one, then every m recurring to
    ``CANDIDATE_TOL`` in increasing m (``find_orbit``'s order)."""
    out = [settled] if settled > 0 else []
    out += [m for m in range(1, D_row.size) if D_row[m] <= CANDIDATE_TOL and m != settled]
    return out


def _state_distance(ph, w, pts_ph, pts_w, reach: float) -> np.ndarray:
    """Distance of every state (rows × columns) to the nearest point of an orbit, exact up to ``reach``.

    The state distance is returnmap's residual: ``max(|Δφ| wrapped, |Δw⁻|/max(1, |w⁻|))``.  When
    the orbit's phases are more than 2·reach apart, a point within ``reach`` of a state is one
    of its two neighbours in phase (``searchsorted``); otherwise every point is compared, one
    at a time (memory of one state array).  NaN for a missing state.
    """
    order = np.argsort(pts_ph)
    sp, sw = pts_ph[order], pts_w[order]
    p = sp.size
    scale = np.maximum(1.0, np.abs(w))
    gaps = np.diff(np.concatenate([sp, sp[:1] + 2.0 * math.pi]))
    if p > 1 and gaps.min() <= 2.0 * reach:
        d = np.full(ph.shape, np.inf)
        for q in range(p):
            d = np.minimum(d, np.maximum(_dphi(ph, sp[q]), np.abs(w - sw[q]) / scale))
    else:
        j = np.searchsorted(sp, np.where(np.isnan(ph), 0.0, ph))
        j0, j1 = (j - 1) % p, j % p
        d = np.minimum(np.maximum(_dphi(ph, sp[j0]), np.abs(w - sw[j0]) / scale),
                       np.maximum(_dphi(ph, sp[j1]), np.abs(w - sw[j1]) / scale))
    return np.where(np.isnan(ph), np.nan, d)


def _on_orbit(ph, w, periods, pts_ph, pts_w) -> np.ndarray:
    """Per row of a record: does it lie on the orbit?  ``find_orbit``'s acceptance of an orbit:

    * a row that settled (``periods > 0``): every state of its last period within
      :data:`~dynsys.orbits.returnmap.DETECT_TOL` of a point of the orbit (the transient before
      is not tested);
    * otherwise its last ``max(2m, 8)`` states within DETECT_TOL (m: the orbit's steps), or —
      a slow approach — its states recur after m steps to ``CANDIDATE_TOL`` (the test that
      seeds Newton), every state of the record lies within
      :data:`~dynsys.orbits.returnmap.APPROACH_TOL` and the last m are closer than the first m.
      (Without the recurrence a chaotic record passing near an orbit's points would count.)
    """
    m = pts_ph.size
    d = _state_distance(ph, w, pts_ph, pts_w, APPROACH_TOL)
    N, K = d.shape
    have = np.isfinite(d)
    L = np.where(periods > 0, np.minimum(periods, K), min(K, max(2 * m, SETTLE_MIN)))
    cols = np.arange(K)[None, :] >= (K - L)[:, None]
    near = np.all((d <= DETECT_TOL) | ~have | ~cols, axis=1) & np.any(have & cols, axis=1)
    full = have.all(axis=1) & (periods == 0)
    if K >= 2 * m and full.any():
        dd = np.where(have, d, np.inf)
        approach = full & (dd.max(axis=1) <= APPROACH_TOL) & (dd[:, -m:].max(axis=1) < dd[:, :m].max(axis=1))
        if approach.any():
            rows = np.flatnonzero(approach)
            approach[rows] = _recurrences(ph[rows], w[rows], m)[:, m] <= CANDIDATE_TOL
        near |= approach
    return near


@dataclasses.dataclass(frozen=True)
class _Grid:
    """The extent grid: phase [0, 2π) in n_phi cells, w⁻ [w_lo, 0] in n_w cells (edges clip)."""

    n_phi: int
    n_w: int
    w_lo: float

    def cells(self, ph, w) -> np.ndarray:
        """Flat cell index of each state (-1 for NaN)."""
        ok = np.isfinite(ph) & np.isfinite(w)
        i = np.floor(np.where(ok, ph, 0.0) / (2.0 * math.pi) * self.n_phi).astype(np.int64) % self.n_phi
        j = np.floor((np.where(ok, w, 0.0) - self.w_lo) / -self.w_lo * self.n_w).astype(np.int64)
        j = np.clip(j, 0, self.n_w - 1)
        return np.where(ok, i * self.n_w + j, -1)

    def extent(self, ph, w) -> np.ndarray:
        """Boolean occupancy (n_phi·n_w,) of the states, dilated by one cell (phase periodic)."""
        occ = np.zeros((self.n_phi, self.n_w), dtype=bool)
        c = self.cells(ph, w)
        c = c[c >= 0]
        occ.flat[c] = True
        out = occ.copy()
        for dp in (-1, 0, 1):
            sh = np.roll(occ, dp, axis=0)
            out |= sh
            out[:, 1:] |= sh[:, :-1]
            out[:, :-1] |= sh[:, 1:]
        return out.ravel()

    def share(self, occ, ph, w) -> np.ndarray:
        """Per row of (ph, w): the share of its finite states that lie in the occupancy ``occ``."""
        c = self.cells(ph, w)
        ok = c >= 0
        inside = occ[np.where(ok, c, 0)] & ok
        n = ok.sum(axis=-1)
        return np.where(n > 0, inside.sum(axis=-1) / np.maximum(n, 1), 0.0)


# -----------------------------------------------------------------------------
# records
# -----------------------------------------------------------------------------

KINDS = ("periodic", "chattering", "chaotic", "aperiodic")
"""Kinds of attractor: a periodic orbit (bouncing, or sticking with ``S``), a periodic orbit
with a chatter (``C``), a chaotic attractor (λ₁ > :data:`CHAOS_LAMBDA`), a non-periodic one."""


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class Attractor:
    """One attractor of a census.

    Attributes
    ----------
    label : int
        Its label in the census's (and a basin image's) label arrays.
    kind : str
        One of :data:`KINDS`.
    signature : str
        ``"2T:II"`` for an orbit; ``"chaotic"`` / ``"aperiodic"`` otherwise.
    count, fraction : int, float
        Starts that reach it, and their share of all starts (its basin fraction).
    representative : Start
        A start of the census that reaches it (for periodic orbits the one that settled
        first): ``find_orbit(..., start=representative)`` and
        ``lyapunov_exponents(..., start=representative)`` reproduce it from that start alone.
    representative_index : int
    orbit : PeriodicOrbit or None
        The Newton-solved orbit (multipliers, pattern, phases).
    lyapunov : Lyapunov or None
        Exponents from the representative start (non-periodic attractors).
    extent : dict
        ``phase`` and ``relative_velocity`` ranges (rad, g/ω) of its points or sample, and
        ``cells`` (visited cells of the extent grid; 0 for an orbit).
    sample : numpy.ndarray
        (3, n): phase (rad), w⁻ (g/ω) and the kind code (0 ``I``, 1 ``S``, 2 ``C``) of the step
        from each state: the orbit's impacts, or the sample of a non-periodic attractor.
    """

    label: int
    kind: str
    signature: str
    count: int
    fraction: float
    representative: Start
    representative_index: int
    orbit: PeriodicOrbit | None = None
    lyapunov: object = None
    extent: dict = dataclasses.field(default_factory=dict)
    sample: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((3, 0)))

    @property
    def multipliers(self) -> np.ndarray:
        """The orbit's Floquet multipliers (empty for a non-periodic attractor)."""
        return self.orbit.multipliers if self.orbit is not None else np.zeros(0)

    @property
    def exponents(self) -> tuple:
        """Lyapunov exponents (per map step) of a non-periodic attractor; () for an orbit."""
        return tuple(self.lyapunov.exponents) if self.lyapunov is not None else ()

    def to_dict(self) -> dict:
        rep = self.representative
        d = {"label": self.label, "kind": self.kind, "signature": self.signature, "count": self.count,
             "fraction": self.fraction,
             "representative": {"index": self.representative_index, "phase": rep.phase,
                                "height": 0.0 if rep.on_plate else rep.height,
                                "velocity": 0.0 if rep.on_plate else rep.velocity},
             "extent": {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.extent.items()}}
        if self.orbit is not None:
            o = self.orbit
            d["multipliers"] = [multiplier_json(z) for z in o.multipliers]
            d["multiplier_product"] = multiplier_json(complex(np.prod(o.multipliers)))
            d["spectral_radius"] = o.spectral_radius
            d["orbit"] = o.to_dict()
        if self.lyapunov is not None:
            d["lyapunov_exponents"] = [float(x) for x in self.lyapunov.exponents]
            d["lyapunov"] = self.lyapunov.to_dict()
        return d

    def __repr__(self) -> str:
        what = self.signature
        if self.orbit is not None:
            mult = ", ".join(f"{complex(z):.4g}" if np.iscomplexobj(self.multipliers) else f"{float(z):.4g}"
                             for z in self.multipliers)
            what += f" μ=[{mult}]"
        elif self.lyapunov is not None:
            what += " λ=(" + ", ".join(f"{x:.4g}" for x in self.lyapunov.exponents) + ")"
        return f"Attractor({self.label}: {what}, {self.fraction:.2%} of starts)"


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class MatchTable:
    """What places a state record on a known attractor, as plain arrays (pickles to workers).

    ``periodic``: per label, ``(label, m, phases, relative_velocities)`` of the orbit;
    ``extents``: per label, ``(label, occupancy)`` on ``grid``.
    """

    periodic: tuple
    extents: tuple
    grid: _Grid

    def labels(self, rec: StartRecords) -> np.ndarray:
        """Label of each record (:data:`UNRESOLVED` where none matches): orbits first, in table order."""
        n = len(rec)
        lab = np.full(n, UNRESOLVED, dtype=np.int64)
        ok = rec.code == 0
        for label, _m, pph, pw in self.periodic:
            free = np.flatnonzero(ok & (lab == UNRESOLVED))
            if free.size == 0:
                break
            lab[free[_on_orbit(rec.phase[free], rec.w[free], rec.period[free], pph, pw)]] = label
        for label, occ in self.extents:
            free = np.flatnonzero(ok & (lab == UNRESOLVED))
            if free.size == 0:
                break
            s = self.grid.share(occ, rec.phase[free], rec.w[free])
            lab[free[s >= EXTENT_SHARE]] = label
        return lab

    def to_dict(self) -> dict:
        return {"periodic": [{"label": int(a), "m": int(m), "phases": p.tolist(), "relative_velocities": w.tolist()}
                             for a, m, p, w in self.periodic],
                "extents": [{"label": int(a), "cells": np.flatnonzero(o).tolist()} for a, o in self.extents],
                "grid": dataclasses.asdict(self.grid)}


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class AttractorCensus:
    """Where many starts end at one Γ (:func:`attractors`).

    Attributes
    ----------
    gamma : float
    effects : Effects
    engine : str
        ``"kernel"``: the compiled closed-form step ran the starts, Newton and the continuations.
    starts : Starts
    n_steps : int
        Bound on the map steps per start.
    attractors : tuple of Attractor
        By decreasing basin fraction (label order is discovery order).
    labels : numpy.ndarray
        Per start: the label of its attractor, or :data:`UNRESOLVED`.
    unresolved : dict
        ``reason -> count`` of the starts no rule placed.
    status : Status
        ``COMPLETED`` (every start placed), ``PARTIAL`` (some unresolved: ``unresolved``),
        ``TIME_LIMIT`` (``max_seconds`` ended the run; the starts not run are unresolved).
    message : str
    steps_computed : int
        Map steps computed for the starts (the continuations and Lyapunov runs not counted).
    elapsed_s : float
    tolerances : dict
        The tolerances used (rad; g/ω relative above 1 g/ω).
    grid : object
        The extent grid (phase × w⁻ cells).
    """

    gamma: float
    effects: Effects
    engine: str
    starts: Starts
    n_steps: int
    attractors: tuple
    labels: np.ndarray
    unresolved: dict
    status: Status
    message: str
    steps_computed: int
    elapsed_s: float
    tolerances: dict
    grid: object = None

    @property
    def n_starts(self) -> int:
        return int(self.labels.size)

    @property
    def unresolved_count(self) -> int:
        return int(sum(self.unresolved.values()))

    @property
    def unresolved_fraction(self) -> float:
        return self.unresolved_count / max(1, self.n_starts)

    @property
    def fractions(self) -> dict:
        """``signature -> basin fraction`` (attractors of one signature summed), and ``"unresolved"``."""
        out: dict = {}
        for a in self.attractors:
            out[a.signature] = out.get(a.signature, 0.0) + a.fraction
        out["unresolved"] = self.unresolved_fraction
        return out

    @property
    def signatures(self) -> list:
        return [a.signature for a in self.attractors]

    def attractor(self, label: int) -> Attractor:
        """The attractor with ``label``."""
        for a in self.attractors:
            if a.label == label:
                return a
        raise ParameterError("label", label,
                             f"no attractor has this label (labels {[a.label for a in self.attractors]})")

    def periodic(self) -> list:
        """The attractors that are periodic orbits (``orbit`` set)."""
        return [a for a in self.attractors if a.orbit is not None]

    def match_table(self) -> MatchTable:
        """The :class:`MatchTable` of this census's attractors (for basin images)."""
        per, ext = [], []
        for a in self.attractors:
            if a.orbit is not None:
                per.append((a.label, len(a.orbit.pattern), np.ascontiguousarray(a.orbit.phases, dtype=float),
                            np.ascontiguousarray(a.orbit.relative_velocities, dtype=float)))
            elif a.sample.size:
                ext.append((a.label, self.grid.extent(a.sample[0], a.sample[1])))
        return MatchTable(periodic=tuple(per), extents=tuple(ext), grid=self.grid)

    def summary(self) -> str:
        """One line per attractor and the unresolved share."""
        parts = [f"{a.signature} {a.fraction:.1%}" for a in self.attractors]
        parts.append(f"unresolved {self.unresolved_fraction:.1%}")
        return ", ".join(parts)

    def to_dict(self) -> dict:
        """JSON-ready: the object ``dynsys attractors --json`` prints."""
        total = sum(a.fraction for a in self.attractors) + self.unresolved_fraction
        return {"gamma": self.gamma, "effects": self.effects.to_dict(), "engine": self.engine,
                "status": self.status.value, "message": self.message, "n_starts": self.n_starts,
                "starts": self.starts.to_dict(), "n_steps": self.n_steps,
                "attractors": [a.to_dict() for a in self.attractors],
                "unresolved": {"count": self.unresolved_count, "fraction": self.unresolved_fraction,
                               "reasons": dict(self.unresolved)},
                "fractions_sum": total, "steps_computed": self.steps_computed, "elapsed_s": self.elapsed_s,
                "tolerances": dict(self.tolerances),
                "units": {"phase": "rad", "relative_velocity": "g/ω", "height": "g/ω²",
                          "lyapunov_exponents": "per map step (natural log)"}}

    def __repr__(self) -> str:
        return (f"AttractorCensus(gamma={self.gamma!r}, {self.n_starts} starts, {len(self.attractors)} attractors: "
                f"{self.summary()}; status={self.status!s})")


# -----------------------------------------------------------------------------
# the classifier
# -----------------------------------------------------------------------------


def _attracting_orbit(mp, gamma, x0, m: int, n: int):
    """The attracting orbit of m steps (n cycles) Newton reaches from x0 (``find_orbit``'s solve), or (None, why)."""
    orb = _solve(mp, gamma, x0, max(1, n), m, ORBIT_TOL)
    if not orb.converged:
        x, ms, resid, _, msg = _newton(mp, gamma, x0, m, ORBIT_TOL, CANDIDATE_NEWTON_ITER)
        if ms is None or msg or not resid <= ORBIT_TOL:
            return None, msg or f"Newton residual {resid:.2g}"
        m_eff = _minimal_period(x, ms, ORBIT_TOL, mp.restitution > 0.0)
        n_eff = int(sum(ms.cycles[:m_eff]))
        orb = _solve(mp, gamma, x, max(1, n_eff), m_eff, ORBIT_TOL)
        if not orb.converged:
            return None, orb.message
    if not orb.spectral_radius <= 1.0 + MARGINAL_TOL:
        return None, f"{orb.signature} unstable (spectral radius {orb.spectral_radius:.4g})"
    return orb, ""


def _orbit_from_record(mp, gamma, ph, w, cy, D_row, settled: int):
    """Newton from a record's last state for each candidate period (:func:`_candidates`): the first
    attracting orbit, or None.

    As in ``find_orbit``, a multiple of a failed period that recurs no better is skipped
    (the same ghost of a near-recurrence).
    """
    failed: dict = {}
    x0 = (float(ph[-1]), float(w[-1]))
    have = int(np.count_nonzero(np.isfinite(ph)))
    for m in _candidates(D_row, settled):
        if m < D_row.size and any(m % f == 0 and D_row[m] >= 0.5 * df for f, df in failed.items()):
            continue
        if m < have:
            n = int(round(int(cy[-m:].sum()) + (ph[-1] - ph[-1 - m]) / (2.0 * math.pi)))
        else:  # a period longer than the record (found exactly by the reset rule): count its cycles
            ms = mp.steps(x0[0], x0[1], gamma, m, jacobians=False)
            if not ms.ok:
                failed[m] = math.inf
                continue
            n = period_of(x0[0], ms)
        orb, _why = _attracting_orbit(mp, gamma, x0, m, n)
        if orb is not None:
            return orb
        failed[m] = D_row[m] if m < D_row.size else math.inf
    return None


def _reset_period(ph, w, kinds) -> int:
    """The exact period of a record whose last two steps that end at rest (``S``/``C``, kind codes
    1, 2) reach the same state bit for bit (the ball leaves at tau_s whatever came before); 0 if none."""
    resets = np.flatnonzero(np.asarray(kinds) > 0)
    if resets.size < 2:
        return 0
    i1, i2 = int(resets[-2]), int(resets[-1])
    if ph[i1] == ph[i2] and w[i1] == w[i2] and i2 - i1 <= MAX_RESET_PERIOD:
        return i2 - i1
    return 0


def identify_record(mp, gamma: float, ph, w, cy, kinds, max_period_steps: int = MAX_PERIOD_STEPS):
    """The attracting periodic orbit a record of map states (time order) has reached, or None.

    The exact reset rule first (two steps that end at rest reach the same state), then every period recurring to
    ``CANDIDATE_TOL`` in the record, each solved by Newton from the last state.  ``kinds``
    holds the kind code of the step that reached each state.
    """
    ph, w, cy = np.asarray(ph, dtype=float), np.asarray(w, dtype=float), np.asarray(cy)
    settled = _reset_period(ph, w, kinds)
    D = _recurrences(ph[None, :], w[None, :], min(max_period_steps, ph.size - 1))[0]
    return _orbit_from_record(mp, gamma, ph, w, cy, D, settled)


@dataclasses.dataclass
class _Found:
    """An attractor while the census is being built (mutable)."""

    label: int
    kind: str
    signature: str
    orbit: PeriodicOrbit | None = None
    sample: np.ndarray | None = None
    occ: np.ndarray | None = None
    seed: int = -1


class _Classifier:
    """Places start records on attractors, solving or sampling new ones from seeds (module docstring)."""

    def __init__(self, mp, gamma, grid: _Grid, max_m: int, deadline=None, found=(), workers=None):
        self.mp = mp
        self.workers = workers
        self.gamma = gamma
        self.grid = grid
        self.max_m = max_m
        self.deadline = deadline
        self.found: list[_Found] = list(found)
        self.r2 = mp.restitution > 0.0
        self.seeds = 0
        self.notes: list[str] = []

    # -- membership ---------------------------------------------------------
    def _match(self, a: _Found, rec: StartRecords, idx: np.ndarray) -> np.ndarray:
        """The indices among ``idx`` whose records lie on attractor ``a``."""
        if idx.size == 0:
            return idx
        if a.orbit is not None:
            near = _on_orbit(rec.phase[idx], rec.w[idx], rec.period[idx], np.asarray(a.orbit.phases, dtype=float),
                             np.asarray(a.orbit.relative_velocities, dtype=float))
            return idx[near]
        s = self.grid.share(a.occ, rec.phase[idx], rec.w[idx])
        return idx[s >= EXTENT_SHARE]

    # -- new attractors -----------------------------------------------------
    def _add_orbit(self, orb: PeriodicOrbit, seed: int) -> _Found:
        """The found attractor for ``orb``: an existing one if it is the same orbit (:data:`MERGE_TOL`)."""
        for a in self.found:
            o = a.orbit
            if o is not None and o.signature == orb.signature and len(o.phases) == len(orb.phases):
                d = _dist(np.asarray(o.phases), np.asarray(o.relative_velocities), np.asarray(orb.phases),
                          np.asarray(orb.relative_velocities))
                if float(d.max()) <= MERGE_TOL:
                    return a
        kind = "chattering" if "C" in orb.pattern else "periodic"
        a = _Found(label=self._next_label(), kind=kind, signature=orb.signature, orbit=orb, seed=seed)
        self.found.append(a)
        return a

    def _next_label(self) -> int:
        return 1 + max((a.label for a in self.found), default=-1)

    def _add_sample(self, ph, w, kinds, seed: int) -> _Found:
        occ = self.grid.extent(ph, w)
        for a in self.found:
            if a.occ is None:
                continue
            if self.grid.share(a.occ, ph, w) >= EXTENT_SHARE or self.grid.share(occ, a.sample[0], a.sample[1]) \
                    >= EXTENT_SHARE:
                return a
        a = _Found(label=self._next_label(), kind="aperiodic", signature="aperiodic",
                   sample=np.vstack([ph, w, kinds.astype(float)]), occ=occ, seed=seed)
        self.found.append(a)
        return a

    def _continue(self, x0):
        """SAMPLE_STEPS map steps from x0: ('orbit', orb) | ('sample', ph, w, kinds) | ('failed', why)."""
        ms = self.mp.steps(x0[0], x0[1], self.gamma, SAMPLE_STEPS, jacobians=False)
        if not ms.ok or ms.n < SAMPLE_STEPS:
            return ("failed", f"continuation: {ms.message}")
        codes = np.frombuffer(ms.kind.encode("ascii"), dtype=np.uint8)
        kind = np.select([codes == ord("S"), codes == ord("C")], [1, 2], 0)
        half = SAMPLE_STEPS // 2
        ph, w, cy = ms.phase[half:], ms.relative_velocity[half:], ms.cycles[half:]
        orb = identify_record(self.mp, self.gamma, ph, w, cy, kind[half:], self.max_m)
        if orb is not None:
            return ("orbit", orb)
        # the sample's kinds are those of the law at each state (the step from it), as an orbit's pattern
        return ("sample", np.array(ph[:-1]), np.array(w[:-1]), kind[half + 1:])

    # -- the census ---------------------------------------------------------
    def place(self, rec: StartRecords, labels: np.ndarray, reasons: dict, extend: bool = True) -> None:
        """Fill ``labels`` (UNRESOLVED entries) for the records; count the unresolved ``reasons``.

        Seeds (at most half of :data:`MAX_SEEDS` with ``extend``) place the starts one
        attractor at a time; the starts still pending then are run :data:`SAMPLE_STEPS`
        steps further, all at once on the compiled step (a slow approach, |μ| near 1, or a
        long transient), and placed again with the seeds left.
        """
        bad = np.flatnonzero(rec.code != 0)
        for i in bad:
            c = int(rec.code[i])
            why = "not run: time limit" if c < 0 else _step_failure(c)
            reasons[why] = reasons.get(why, 0) + 1
        free = np.flatnonzero((rec.code == 0) & (labels == UNRESOLVED))
        for a in self.found:  # known attractors first
            hit = self._match(a, rec, free)
            labels[hit] = a.label
            free = np.flatnonzero((rec.code == 0) & (labels == UNRESOLVED))
        settled = rec.period > 0
        # seeds in order: settled to rounding (the quickest first), then the rest; ties by index
        pending = set(free.tolist())
        order = sorted(pending, key=lambda i: (0, int(rec.steps[i]), i) if settled[i] else (1, 0, i))
        for i in order:
            if i not in pending:
                continue
            if self.deadline is not None and _time.monotonic() > self.deadline:
                break
            if self.seeds >= (MAX_SEEDS // 2 if extend else MAX_SEEDS):
                break
            self.seeds += 1
            x0 = (float(rec.phase[i, -1]), float(rec.w[i, -1]))
            target = None
            D = _recurrences(rec.phase[i:i + 1], rec.w[i:i + 1], self.max_m)[0]
            orb = _orbit_from_record(self.mp, self.gamma, rec.phase[i], rec.w[i], rec.cycles[i], D, int(rec.period[i]))
            if orb is not None and _on_orbit(rec.phase[i:i + 1], rec.w[i:i + 1], rec.period[i:i + 1],
                                             np.asarray(orb.phases, dtype=float),
                                             np.asarray(orb.relative_velocities, dtype=float))[0]:
                target = self._add_orbit(orb, int(i))
            if target is None:
                got = self._continue(x0)
                if got[0] == "failed":
                    pending.discard(i)
                    reasons[got[1]] = reasons.get(got[1], 0) + 1
                    labels[i] = UNRESOLVED
                    continue
                target = (self._add_orbit(got[1], int(i)) if got[0] == "orbit"
                          else self._add_sample(got[1], got[2], got[3], int(i)))
            labels[i] = target.label
            pending.discard(i)
            idx = np.array(sorted(pending), dtype=np.int64)
            for j in self._match(target, rec, idx):
                labels[j] = target.label
                pending.discard(int(j))
        late = self.deadline is not None and _time.monotonic() > self.deadline
        if pending and extend and not late:
            idx = np.array(sorted(pending), dtype=np.int64)
            more = self._extended(rec, idx)
            sub = np.full(idx.size, UNRESOLVED, dtype=np.int64)
            self.place(more, sub, reasons, extend=False)
            labels[idx] = sub
            return
        if pending:
            why = "not placed: time limit" if late else f"not placed: bound of {MAX_SEEDS} seeds reached"
            reasons[why] = reasons.get(why, 0) + len(pending)

    def _extended(self, rec: StartRecords, idx: np.ndarray) -> StartRecords:
        """The records of starts ``idx`` run :data:`SAMPLE_STEPS` map steps further (compiled, threads).

        They continue from the departure after their last state but one, whose law is the
        kind of the last step: ``I`` leaves at its phase with ``-r w⁻``, ``S``/``C`` rests
        there until tau_s (as :func:`dynsys.orbits.diagrams.departure_start`).
        """
        r = self.mp.restitution
        ph, w, law = rec.phase[idx, -2], rec.w[idx, -2], rec.kind[idx, -1]
        w0 = np.where(law == 0, -r * w, 0.0)
        more, _ = run_starts(self.gamma, r, np.ascontiguousarray(ph), np.zeros(idx.size), np.ascontiguousarray(w0),
                             n_steps=SAMPLE_STEPS, max_period_steps=self.max_m, workers=self.workers,
                             deadline=self.deadline)
        return more


def _step_failure(code: int) -> str:
    from dynsys.step.kernel import STEP_MESSAGES

    return f"map step failed: {STEP_MESSAGES[code] if 0 <= code < len(STEP_MESSAGES) else code}"


def _extent_grid(rec: StartRecords) -> _Grid:
    """The census's extent grid: w⁻ down to 5 % below the lowest w⁻ recorded (at least -1 g/ω)."""
    w = rec.w[np.isfinite(rec.w)]
    lo = float(w.min()) if w.size else -1.0
    return _Grid(EXTENT_CELLS[0], EXTENT_CELLS[1], min(-1.0, 1.05 * lo))


# -----------------------------------------------------------------------------
# the entry point
# -----------------------------------------------------------------------------


def _effects(effects) -> Effects:
    effects = check_effects(effects, default=Effects())
    if effects.drag is not None:
        raise ParameterError("effects", effects, "has drag: a census runs the compiled closed-form step, which has "
                                                 "no drag (run single starts with find_orbit on heyoka instead)")
    return effects


def attractors(gamma: float, *, effects: Effects | None = None, starts=None, n_steps: int = CENSUS_STEPS,
               max_period_steps: int = MAX_PERIOD_STEPS, workers: int | None = None,
               max_seconds: float | None = None, lyapunov_steps: int = CENSUS_LYAPUNOV_STEPS,
               progress: bool | None = None) -> AttractorCensus:
    """The attractors many starts reach at Γ, with their basin fractions (module docstring).

    Parameters
    ----------
    gamma : float
        Γ > 1 (dimensionless).
    effects : Effects, optional
        The model (default: the paper's r = 0); restitution r in [0, 1).  Drag is refused
        (no closed-form step).
    starts : Starts, int, (int, int) or sequence, optional
        Default: a :data:`DEFAULT_GRID` × :data:`DEFAULT_GRID` grid of take-off phase in
        :data:`PHASE_RANGE` × take-off relative velocity in :data:`VELOCITY_RANGE`; an int n
        or a pair (n, m) is such a grid; :meth:`Starts.random`, :meth:`Starts.drops`, or a
        sequence of :class:`dynsys.Start` / ``(phase, velocity)`` pairs.
    n_steps : int, default :data:`CENSUS_STEPS`
        Bound on the map steps per start (a start stops earlier once periodic to rounding).
    max_period_steps : int, default :data:`MAX_PERIOD_STEPS`
        Largest period (map steps) detected in a start's records.
    workers : int, optional
        Threads running blocks of starts (default: the cores available).
    max_seconds : float, optional
        Wall-clock bound: no new block of starts and no new seed after it (status
        ``TIME_LIMIT``; the rest is counted unresolved).
    lyapunov_steps : int, default :data:`CENSUS_LYAPUNOV_STEPS`
        Steps of the Lyapunov exponents of each non-periodic attractor.
    progress : bool, optional
        A bar over the starts on stderr (default: when a terminal or a notebook watches,
        :mod:`dynsys._progress`).

    Returns
    -------
    AttractorCensus
    """
    t0 = _time.perf_counter()
    gamma = check_gamma("gamma", gamma)
    from dynsys.step.limits import check_kernel_gamma

    check_kernel_gamma("gamma", gamma)
    effects = _effects(effects)
    st = as_starts(starts)
    n_steps = check_positive_int("n_steps", n_steps)
    max_period_steps = check_positive_int("max_period_steps", max_period_steps)
    if workers is not None:
        workers = check_positive_int("workers", workers)
    lyap_n = check_positive_int("lyapunov_steps", lyapunov_steps)
    from dynsys._budget import as_budget

    budget = as_budget(max_seconds)  # seconds, a shared Budget (a scene's, a command's), or None
    deadline = _time.monotonic() + budget.remaining() if budget.limited else None
    n = len(st)
    check_memory("starts", f"{n} starts", census_memory(n, max_period_steps),
                 f"{n} starts × {ring_size(max_period_steps)} states × 4 arrays of 8 B, copies and temporaries")
    ph0, h0, w0 = st.arrays(gamma)
    rec, n_run = run_starts(gamma, effects.restitution, ph0, h0, w0, n_steps=n_steps,
                            max_period_steps=max_period_steps, workers=workers, deadline=deadline,
                            progress=progress)
    mp = mapper(None, None, effects)
    cls = _Classifier(mp, gamma, _extent_grid(rec), max_period_steps, deadline, workers=workers)
    labels = np.full(n, UNRESOLVED, dtype=np.int64)
    reasons: dict = {}
    cls.place(rec, labels, reasons)
    atts, labels = _records(cls.found, st, labels, rec.steps, gamma, effects, lyap_n, cls.grid)
    n_unres = int(np.count_nonzero(labels == UNRESOLVED))
    timed_out = n_run < n or any("time limit" in k for k in reasons)
    status = Status.TIME_LIMIT if timed_out else (Status.PARTIAL if n_unres else Status.COMPLETED)
    msg = (f"{len(atts)} attractor(s) from {n} starts ({st.kind}) at Γ = {gamma:g}"
           + (f", r = {effects.restitution:g}" if effects.restitution else "") + ": "
           + ", ".join(f"{a.signature} {a.fraction:.2%}" for a in atts)
           + f"; unresolved {n_unres / n:.2%}" + (f" ({_reasons_text(reasons)})" if reasons else ""))
    if status == Status.TIME_LIMIT:
        msg += f"; {budget.argument} = {budget.max_seconds:g} s ended the census ({n_run} of {n} starts run)"
    tol = {"settle": SETTLE_TOL, "candidate": CANDIDATE_TOL, "detect": DETECT_TOL, "merge": MERGE_TOL,
           "orbit": ORBIT_TOL, "extent_share": EXTENT_SHARE, "extent_cells": list(EXTENT_CELLS),
           "chaos_lambda": CHAOS_LAMBDA, "sample_steps": SAMPLE_STEPS, "max_seeds": MAX_SEEDS}
    return AttractorCensus(gamma=gamma, effects=effects, engine="kernel", starts=st, n_steps=n_steps,
                           attractors=atts, labels=labels, unresolved=reasons, status=status, message=msg,
                           steps_computed=int(rec.computed), elapsed_s=_time.perf_counter() - t0, tolerances=tol,
                           grid=cls.grid)


def _reasons_text(reasons: dict) -> str:
    return "; ".join(f"{v} {k}" for k, v in sorted(reasons.items(), key=lambda kv: -kv[1]))


def _records(found, starts: Starts, labels: np.ndarray, steps: np.ndarray, gamma, effects, lyap_n, grid):
    """The Attractor records of the labels, by decreasing count, relabelled 0, 1, ...; and the new labels.

    Representatives: for an orbit the member that settled in the fewest steps (ties: the
    lowest index); for a sample the seed when it is a member.  Non-periodic attractors
    get their Lyapunov exponents from the representative start.
    """
    from dynsys.orbits.lyapunov import lyapunov_exponents

    n = labels.size
    present = [a for a in found if np.any(labels == a.label)]
    counts = {a.label: int(np.count_nonzero(labels == a.label)) for a in present}
    present.sort(key=lambda a: (-counts[a.label], a.label))
    lut = {a.label: k for k, a in enumerate(present)}
    new = np.full(n, UNRESOLVED, dtype=np.int64)
    out = []
    for a in present:
        k = lut[a.label]
        members = np.flatnonzero(labels == a.label)
        new[members] = k
        if a.orbit is not None:
            rep = int(members[np.argmin(steps[members])])
        else:
            rep = a.seed if np.any(members == a.seed) else int(members[0])
        start = starts.start(rep, gamma)
        lyap = None
        kind, sig = a.kind, a.signature
        if a.orbit is not None:
            o = a.orbit
            ph, w = np.asarray(o.phases, dtype=float), np.asarray(o.relative_velocities, dtype=float)
            codes = np.array(["ISC".index(c) for c in o.pattern], dtype=float)
            sample = np.vstack([ph, w, codes])
            extent = {"phase": (float(ph.min()), float(ph.max())),
                      "relative_velocity": (float(w.min()), float(w.max())), "cells": 0}
        else:
            sample = a.sample
            lyap = lyapunov_exponents(gamma, n_steps=lyap_n, effects=effects, start=start)
            kind = "chaotic" if float(lyap.exponents[0]) > CHAOS_LAMBDA else "aperiodic"
            sig = kind
            extent = {"phase": (float(sample[0].min()), float(sample[0].max())),
                      "relative_velocity": (float(sample[1].min()), float(sample[1].max())),
                      "cells": int(np.count_nonzero(grid.extent(sample[0], sample[1])))}
        out.append(Attractor(label=k, kind=kind, signature=sig, count=counts[a.label], fraction=counts[a.label] / n,
                             representative=start, representative_index=rep, orbit=a.orbit, lyapunov=lyap,
                             extent=extent, sample=sample))
    return tuple(out), new


def _found_of(attractors_, grid) -> list:
    """Attractor records back as the classifier's entries (to continue a census on more starts)."""
    out = []
    for a in attractors_:
        occ = None if a.orbit is not None else grid.extent(a.sample[0], a.sample[1])
        out.append(_Found(label=a.label, kind=a.kind, signature=a.signature, orbit=a.orbit,
                          sample=None if a.orbit is not None else a.sample, occ=occ, seed=-1))
    return out


# -----------------------------------------------------------------------------
# find_orbit with several starts
# -----------------------------------------------------------------------------


def orbit_from_census(gamma: float, starts, *, effects=None, max_seconds=None) -> PeriodicOrbit:
    """The periodic attractor with the largest basin among ``starts``, carrying the whole census.

    What :func:`dynsys.find_orbit` returns when given ``starts=``: the orbit (with its
    ``census`` of every attractor found, and a message naming the others and their
    fractions), or a not-converged record with the census when no start reaches a
    periodic orbit.
    """
    census = attractors(gamma, effects=effects, starts=starts, max_seconds=max_seconds)
    others = "; ".join(f"{a.signature} ({a.fraction:.1%})" for a in census.attractors)
    note = (f"{len(census.attractors)} attractor(s) from {census.n_starts} starts: {others}; unresolved "
            f"{census.unresolved_fraction:.1%} (the census is in .census)")
    per = census.periodic()
    if not per:
        mp = mapper(None, None, census.effects)
        bad = Status.TIME_LIMIT if census.status == Status.TIME_LIMIT else Status.NOT_CONVERGED
        orb = _failed(mp, census.gamma, bad, f"no start reached a periodic orbit: {note}")
        return dataclasses.replace(orb, census=census)
    best = per[0]
    o = best.orbit
    msg = (f"the periodic attractor with the largest basin ({best.fraction:.1%} of the starts; representative "
           f"start phase {best.representative.phase:g} rad) among {note}; {o.message}")
    return dataclasses.replace(o, message=msg, census=census)

