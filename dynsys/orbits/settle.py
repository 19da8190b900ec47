"""Running many starts on the compiled census core, and the state distances a census places them with.

:func:`run_starts` runs starts at one Γ on :func:`dynsys.step.kernel.settle_core` (threads
over blocks; each start stops once periodic to rounding) and returns their last states in
time order (:class:`StartRecords`); the numpy helpers below measure recurrences and the
distance of records to an orbit (``find_orbit``'s acceptance), and ``_Grid`` is the
coarse state grid of a chaotic set's extent.  Consumed by :mod:`dynsys.orbits.attractors`
and :mod:`dynsys.explore.basins`.  Units: phases rad, velocities g/ω.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import math
import os
import time as _time

import numpy as np

from dynsys.orbits.returnmap import APPROACH_TOL, CANDIDATE_TOL, DETECT_TOL, SETTLED_TOL

__all__ = ["MAX_PERIOD_STEPS", "SETTLE_TOL", "SETTLE_MIN", "UNRESOLVED", "THREAD_BLOCK", "StartRecords",
           "run_starts", "ring_size", "census_memory"]

MAX_PERIOD_STEPS: int = 32
"""Largest period in map steps detected in the records of a start (the periods of
``find_orbit``'s default bound; orbits through a step that ends at rest are found
exactly up to :data:`MAX_RESET_PERIOD` steps)."""

SETTLE_TOL: float = SETTLED_TOL
"""A start stops once its states repeat to this (rad; g/ω relative above 1 g/ω) for three
periods: ``find_orbit``'s :data:`~dynsys.orbits.returnmap.SETTLED_TOL` (periodic to rounding)."""

SETTLE_MIN: int = 8
"""Fewest consecutive repetitions before a start stops (``find_orbit``'s recurrence span ``max(2m, 8)``)."""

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
    ``stop`` flag, set by a timer thread; an exception on the way out sets it too): the
    starts not run get code -1 (:data:`dynsys.step.kernel.NOT_RUN`).  ``progress``: a bar
    over the starts (``dynsys._progress``).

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

