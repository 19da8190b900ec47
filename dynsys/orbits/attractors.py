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
3. **Non-periodic attractors** (chaos measured, :mod:`dynsys.orbits.chaos`).  A start that
   is not periodic seeds two continuations of :data:`SAMPLE_STEPS` map steps, one after
   the other, from its last state.  If either ends on a periodic orbit (by recurrence, or
   exactly: two steps that end at rest, ``S``/``C``, are followed by the same state, since
   the ball then leaves at tau_s whatever came before), the orbit is solved as in 2.
   Otherwise the second half of the first continuation is the attractor's sample, the
   overlap of its natural measure with the second's is the transient test, and its
   *extent* is the set of cells it visits on a fixed grid of :data:`EXTENT_CELLS` cells
   over phase [0, 2π) × w⁻ [w_lo, 0] (w_lo: the lowest w⁻ of the census), dilated by one
   cell.  **Membership:** a start belongs to it when at least :data:`EXTENT_SHARE` (90 %)
   of its last states lie in the extent.  **Merging:** two samples are one attractor when
   90 % of either lies in the other's extent.  Its kind is decided from measurements
   (:func:`dynsys.orbits.chaos.verdict`): the Lyapunov spectrum with block standard errors
   from its representative start decides ``"chaotic"`` (λ₁ > 3 errors, the same set from
   both run lengths) or ``"quasi-periodic"`` (λ₁ zero within 3 errors); λ₁ < 0 sends it to a
   search for a long period; anything else is unresolved with its reason.
4. Starts placed by no rule within :data:`MAX_SEEDS` seeds, or whose step failed, or
   not reached within ``max_seconds``, are *unresolved*: counted, with the reason.

The fractions of the attractors and the unresolved share sum to 1 exactly (they
partition the starts).  The model is the closed-form kernel's: restitution r >= 0
(r = 0 is the paper's completely inelastic ball), no drag.  Units: phases rad,
velocities g/ω, heights g/ω².
"""

from __future__ import annotations

import dataclasses
import math
import time as _time

import numpy as np

from dynsys._limits import check_memory
from dynsys._validate import ParameterError, check_gamma, check_positive_int
from dynsys.config.effects import Effects, check_effects
from dynsys.model.records import Status
from dynsys.orbits.chaos import CHAOS_SIGMAS, SAME_SET_OVERLAP
from dynsys.orbits.census import EXTENT_SHARE, KINDS, Attractor, AttractorCensus, MatchTable
from dynsys.orbits.identify import MAX_RESET_PERIOD, _orbit_from_record, identify_record  # noqa: F401
from dynsys.orbits.returnmap import (
    CANDIDATE_NEWTON_ITER,
    CANDIDATE_TOL,
    DETECT_TOL,
    MARGINAL_TOL,
    ORBIT_TOL,
    PeriodicOrbit,
    _minimal_period,
    _newton,
    _solve,
    mapper,
    period_of,
)
from dynsys.orbits.settle import (  # noqa: F401  (re-exported: the census's core, for basins and tests)
    MAX_PERIOD_STEPS,
    SETTLE_MIN,
    SETTLE_TOL,
    THREAD_BLOCK,
    UNRESOLVED,
    StartRecords,
    _cores,
    _dist,
    _dphi,
    _Grid,
    _on_orbit,
    _recurrences,
    _candidates,
    _state_distance,
    _unroll,
    census_memory,
    ring_size,
    run_starts,
)
from dynsys.orbits.starts import (  # noqa: F401  (re-exported)
    DEFAULT_GRID,
    PHASE_RANGE,
    STARTS_BYTES,
    VELOCITY_RANGE,
    Starts,
    _centres,
    _check_count,
    _range,
    _shape,
    as_starts,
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
        "CENSUS_LYAPUNOV_STEPS",
    "MAX_SEEDS",
    "MAX_RESET_PERIOD",
    "UNRESOLVED",
    "KINDS",
    "Starts",
    "Attractor",
    "AttractorCensus",
    "MatchTable",
    "attractors",
    "census_memory",
    "ring_size",
    "run_starts",
    "identify_record",
]

CENSUS_STEPS: int = 500
"""Default bound on the map steps run from each start.  An approach with multiplier
|μ| = 0.9 per step shrinks an O(1) distance below ``DETECT_TOL`` = 1e-3 in 66 steps;
slower approaches still recur to ``CANDIDATE_TOL`` and are solved by Newton, and
starts in a long transient seed a continuation (:data:`SAMPLE_STEPS`)."""


MERGE_TOL: float = 1e-8
"""Two Newton-solved orbits of one signature are one attractor when their canonical impacts
agree to this (rad; g/ω relative above 1 g/ω): 1000 × ``ORBIT_TOL`` (module docstring)."""

SAMPLE_STEPS: int = 4000
"""Map steps of the continuation of a seed that is not periodic (its second half is the
attractor's sample: 2000 states, about 30 per visited cell of a chaotic band of ~60 cells)."""


EXTENT_CELLS: tuple[int, int] = (64, 64)
"""Cells of the extent grid: phase [0, 2π) × w⁻ [w_lo, 0]."""


CENSUS_LYAPUNOV_STEPS: int = 20_000
"""First Lyapunov run (map steps, 20 blocks) of each non-periodic attractor of a census; quadrupled while
the sign of λ₁ is not decided to :data:`~dynsys.orbits.chaos.CHAOS_SIGMAS` standard errors
(:func:`dynsys.orbits.chaos.verdict`)."""

MAX_SEEDS: int = 64
"""Bound on the seeds (Newton solves and continuations of new starts) of one census."""


# -----------------------------------------------------------------------------
# the classifier
# -----------------------------------------------------------------------------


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
    same_set: float | None = None
    """Overlap of the natural measures of two run lengths (the transient test, :mod:`dynsys.orbits.chaos`)."""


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
        idx = idx[rec.period[idx] == 0]  # a start periodic to rounding is on an orbit, never on a non-periodic set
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

    def _add_sample(self, ph, w, kinds, seed: int, same_set: float | None = None) -> _Found:
        occ = self.grid.extent(ph, w)
        for a in self.found:
            if a.occ is None:
                continue
            if self.grid.share(a.occ, ph, w) >= EXTENT_SHARE or self.grid.share(occ, a.sample[0], a.sample[1]) \
                    >= EXTENT_SHARE:
                return a
        # its kind is decided from measurements when the census is assembled (dynsys.orbits.chaos.verdict)
        a = _Found(label=self._next_label(), kind="undecided", signature="undecided",
                   sample=np.vstack([ph, w, kinds.astype(float)]), occ=occ, seed=seed, same_set=same_set)
        self.found.append(a)
        return a

    def _continue(self, x0):
        """Runs of SAMPLE_STEPS map steps from x0, one after the other (the transient test):
        ('orbit', orb) | ('sample', ph, w, kinds, same_set) | ('failed', why).

        A periodic orbit in the second half of a run is solved (after the first run: a long
        transient ended).  Otherwise the first run's second half is the sample, and ``same_set``
        the overlap of the natural measures of two consecutive runs
        (:func:`dynsys.orbits.chaos.measure_overlap`); when it is below
        :data:`~dynsys.orbits.chaos.SAME_SET_OVERLAP` the pair is run again 4× and 16× longer
        (a set of many cells is undersampled by 2000 states; a transient stays apart or ends).
        """
        from dynsys.orbits.chaos import SAME_SET_OVERLAP, measure_overlap, natural_measure

        x = x0
        sample = None
        same = 0.0
        for length in (SAMPLE_STEPS, 4 * SAMPLE_STEPS, 16 * SAMPLE_STEPS):  # bounded: three pairs of runs
            half = length // 2
            runs = []
            for _ in range(2):
                ms = self.mp.steps(x[0], x[1], self.gamma, length, jacobians=False)
                if not ms.ok or ms.n < length:
                    return ("failed", f"continuation: {ms.message}")
                codes = np.frombuffer(ms.kind.encode("ascii"), dtype=np.uint8)
                kind = np.select([codes == ord("S"), codes == ord("C")], [1, 2], 0)
                ph, w, cy = ms.phase[half:], ms.relative_velocity[half:], ms.cycles[half:]
                orb = identify_record(self.mp, self.gamma, ph, w, cy, kind[half:], self.max_m)
                if orb is not None:
                    return ("orbit", orb)
                runs.append((ph, w, kind))
                x = ms.end
            if sample is None:
                ph, w, kind = runs[0]
                # the sample's kinds are those of the law at each state (the step from it), as an orbit's pattern
                sample = (np.array(ph[:-1]), np.array(w[:-1]), kind[half + 1:])
            same = measure_overlap(natural_measure(self.grid, runs[0][0], runs[0][1]),
                                   natural_measure(self.grid, runs[1][0], runs[1][1]))
            if same >= SAME_SET_OVERLAP:
                break
        return ("sample", *sample, same)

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
                          else self._add_sample(got[1], got[2], got[3], int(i), got[4]))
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
               seeds=None, progress: bool | None = None, _records_out: list | None = None) -> AttractorCensus:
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
        First Lyapunov run (map steps) of each non-periodic attractor.
    seeds : Starts or sequence, optional
        Extra starts placed *before* ``starts`` (the states of a neighbouring parameter's
        attractors, :func:`dynsys.orbits.across.attractors_across`): the attractors they reach
        are known when the starts are placed, and an attractor that only seeds reach is listed
        with ``count`` 0 (``evidence["found_by"] = "seed"``).  They are not counted in the
        fractions, which stay those of ``starts``.
    progress : bool, optional
        A bar over the starts on stderr (default: when a terminal or a notebook watches,
        ``dynsys._progress``).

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
    seeded = None
    if seeds is not None:
        sd = as_starts(seeds)
        sph, sh, sw = sd.arrays(gamma)
        srec, _ = run_starts(gamma, effects.restitution, sph, sh, sw, n_steps=n_steps,
                             max_period_steps=max_period_steps, workers=workers, deadline=deadline)
        slabels = np.full(len(sd), UNRESOLVED, dtype=np.int64)
        cls.place(srec, slabels, {}, extend=False)
        cls.seeds = 0  # the starts get their own bound of seeds (the whole stays bounded: 2 × MAX_SEEDS)
        seeded = (sd, slabels)
    cls.place(rec, labels, reasons)
    raw = labels.copy()
    atts, labels = _records(cls.found, st, labels, rec.steps, gamma, effects, lyap_n, cls.grid, reasons, mp)
    if seeded is not None:
        atts = atts + _seed_only(cls.found, atts, seeded, raw, gamma, effects, lyap_n, mp)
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
           "chaos_sigmas": CHAOS_SIGMAS, "same_set_overlap": SAME_SET_OVERLAP, "sample_steps": SAMPLE_STEPS,
           "max_seeds": MAX_SEEDS}
    if _records_out is not None:  # the starts' run records, for a caller that uses them too (basins)
        _records_out.append(rec)
    return AttractorCensus(gamma=gamma, effects=effects, engine="kernel", starts=st, n_steps=n_steps,
                           attractors=atts, labels=labels, unresolved=reasons, status=status, message=msg,
                           steps_computed=int(rec.computed), elapsed_s=_time.perf_counter() - t0, tolerances=tol,
                           grid=cls.grid)


def _reasons_text(reasons: dict) -> str:
    return "; ".join(f"{v} {k}" for k, v in sorted(reasons.items(), key=lambda kv: -kv[1]))


def _same_orbit(o1, o2) -> bool:
    """One orbit: same signature and canonical impacts within :data:`MERGE_TOL`."""
    if o1.signature != o2.signature or len(o1.phases) != len(o2.phases):
        return False
    d = _dist(np.asarray(o1.phases), np.asarray(o1.relative_velocities), np.asarray(o2.phases),
              np.asarray(o2.relative_velocities))
    return float(d.max()) <= MERGE_TOL


def _decide_sets(found, starts, labels, gamma, effects, lyap_n, reasons, mp=None) -> dict:
    """Decide every non-periodic set present in ``labels`` (:func:`dynsys.orbits.chaos.verdict`), in place.

    A chaotic or quasi-periodic set takes that kind; a long period becomes (or joins) a
    periodic attractor; an unresolved set's starts become :data:`UNRESOLVED`, counted in
    ``reasons`` with the verdict's reason.  Returns ``label -> Verdict``.
    """
    from dynsys.orbits.chaos import verdict

    out = {}
    for a in list(found):
        if a.orbit is not None:
            continue
        members = np.flatnonzero(labels == a.label)
        if members.size == 0:
            continue
        rep = a.seed if np.any(members == a.seed) else int(members[0])
        v = verdict(gamma, effects, starts.start(rep, gamma), n_steps=lyap_n, same_set=a.same_set, mp=mp)
        out[a.label] = v
        if v.kind == "unresolved":
            why = f"non-periodic set not resolved: {v.reason}"
            reasons[why] = reasons.get(why, 0) + int(members.size)
            labels[members] = UNRESOLVED
        elif v.kind == "periodic":
            twin = next((b for b in found if b.orbit is not None and _same_orbit(b.orbit, v.orbit)), None)
            if twin is not None:
                labels[members] = twin.label
            else:
                a.orbit = v.orbit
                a.kind = "chattering" if "C" in v.orbit.pattern else "periodic"
                a.signature = v.orbit.signature
        else:
            a.kind = a.signature = v.kind
    return out


def _records(found, starts: Starts, labels: np.ndarray, steps: np.ndarray, gamma, effects, lyap_n, grid,
             reasons: dict | None = None, mp=None):
    """The Attractor records of the labels, by decreasing count, relabelled 0, 1, ...; and the new labels.

    Non-periodic sets are decided first (:func:`_decide_sets`: chaos measured, never inferred;
    the starts of an unresolved set are counted in ``reasons``).  Representatives: for an
    orbit the member that settled in the fewest steps (ties: the lowest index); for a sample
    the seed when it is a member.
    """
    reasons = {} if reasons is None else reasons
    labels = np.array(labels, dtype=np.int64, copy=True)
    verdicts = _decide_sets(found, starts, labels, gamma, effects, lyap_n, reasons, mp)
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
        v = verdicts.get(a.label)
        if a.orbit is not None and v is None:
            rep = int(members[np.argmin(steps[members])])
        else:
            rep = a.seed if np.any(members == a.seed) else int(members[0])
        start = starts.start(rep, gamma)
        lyap = v.lyapunov if v is not None else None
        evidence = dict(v.evidence, verdict=v.kind, reason=v.reason) if v is not None else {}
        if a.orbit is not None:
            o = a.orbit
            ph, w = np.asarray(o.phases, dtype=float), np.asarray(o.relative_velocities, dtype=float)
            codes = np.array(["ISC".index(c) for c in o.pattern], dtype=float)
            sample = np.vstack([ph, w, codes])
            extent = {"phase": (float(ph.min()), float(ph.max())),
                      "relative_velocity": (float(w.min()), float(w.max())), "cells": 0}
        else:
            sample = a.sample
            extent = {"phase": (float(sample[0].min()), float(sample[0].max())),
                      "relative_velocity": (float(sample[1].min()), float(sample[1].max())),
                      "cells": int(np.count_nonzero(grid.extent(sample[0], sample[1])))}
        out.append(Attractor(label=k, kind=a.kind, signature=a.signature, count=counts[a.label],
                             fraction=counts[a.label] / n, representative=start, representative_index=rep,
                             orbit=a.orbit, lyapunov=lyap, extent=extent, sample=sample, evidence=evidence))
    return tuple(out), new


def _seed_only(found, atts, seeded, raw, gamma, effects, lyap_n, mp) -> tuple:
    """Attractor records (count 0) of the attractors only the seeds reached, labelled after ``atts``.

    ``raw``: the starts' labels before :func:`_records` (an entry with a start there is in ``atts``).
    """
    sd, slabels = seeded
    used = set(np.unique(raw[raw != UNRESOLVED]).tolist())
    extra = []
    for f in found:
        members = np.flatnonzero(slabels == f.label)
        if members.size == 0 or f.label in used:
            continue
        if f.orbit is not None and any(b.orbit is not None and _same_orbit(b.orbit, f.orbit) for b in atts):
            continue
        v = None
        if f.orbit is None:
            lab = np.where(slabels == f.label, f.label, UNRESOLVED)
            v = _decide_sets([f], sd, lab, gamma, effects, lyap_n, {}, mp).get(f.label)
            if v is None or v.kind == "unresolved":
                continue
        if f.orbit is not None:
            o = f.orbit
            sample = np.vstack([np.asarray(o.phases, dtype=float), np.asarray(o.relative_velocities, dtype=float),
                                np.array(["ISC".index(c) for c in o.pattern], dtype=float)])
        else:
            sample = f.sample
        ev = dict(v.evidence, verdict=v.kind, reason=v.reason) if v is not None else {}
        ev["found_by"] = "seed"
        extra.append(Attractor(label=len(atts) + len(extra), kind=f.kind, signature=f.signature, count=0,
                               fraction=0.0, representative=sd.start(int(members[0]), gamma), representative_index=-1,
                               orbit=f.orbit, lyapunov=v.lyapunov if v is not None else None, sample=sample,
                               evidence=ev,
                               extent={"phase": (float(sample[0].min()), float(sample[0].max())),
                                       "relative_velocity": (float(sample[1].min()), float(sample[1].max())),
                                       "cells": 0}))
    return tuple(extra)


def _found_of(attractors_, grid) -> list:
    """Attractor records back as the classifier's entries (to continue a census on more starts)."""
    out = []
    for a in attractors_:
        occ = None if a.orbit is not None else grid.extent(a.sample[0], a.sample[1])
        out.append(_Found(label=a.label, kind=a.kind, signature=a.signature, orbit=a.orbit,
                          sample=None if a.orbit is not None else a.sample, occ=occ, seed=-1,
                          same_set=a.evidence.get("same_set_overlap") if a.orbit is None else None))
    return out





def label_starts(census: AttractorCensus, starts, *, n_steps: int | None = None, workers: int | None = None):
    """Label more starts with the attractors of ``census`` (its labels; new attractors get new labels).

    The starts run on the census core; records that match a known attractor (its
    :class:`MatchTable`) take its label, the others are placed by the census's classifier (a
    new attractor is added and decided as in a census).  Returns ``(labels, attractors,
    reasons)``: the label per start (:data:`UNRESOLVED` where none), the census's attractors
    followed by any new ones (their ``count``/``fraction`` over these starts), and the
    unresolved reasons.
    """
    st = as_starts(starts)
    gamma, effects = census.gamma, census.effects
    n_steps = census.n_steps if n_steps is None else check_positive_int("n_steps", n_steps)
    ph0, h0, w0 = st.arrays(gamma)
    rec, _ = run_starts(gamma, effects.restitution, ph0, h0, w0, n_steps=n_steps, workers=workers)
    labels = census.match_table().labels(rec)
    reasons: dict = {}
    left = np.flatnonzero((labels == UNRESOLVED) & (rec.code == 0))
    known = {a.label for a in census.attractors}
    found = _found_of(census.attractors, census.grid)
    if left.size:
        mp = mapper(None, None, effects)
        cls = _Classifier(mp, gamma, census.grid, MAX_PERIOD_STEPS, None, found, workers=workers)
        sub = np.full(left.size, UNRESOLVED, dtype=np.int64)
        sub_rec = StartRecords(phase=rec.phase[left], w=rec.w[left], cycles=rec.cycles[left], kind=rec.kind[left],
                               code=rec.code[left], steps=rec.steps[left], period=rec.period[left], computed=0)
        cls.place(sub_rec, sub, reasons)
        labels[left] = sub
        found = cls.found
        new = [a for a in found if a.label not in known and np.any(labels == a.label)]
        for a in new:  # seeds were indices of the re-run records
            a.seed = int(left[a.seed]) if 0 <= a.seed < left.size else -1
        if new:
            _decide_sets(new, st, labels, gamma, effects, CENSUS_LYAPUNOV_STEPS, reasons, mp)
    for i in np.flatnonzero(rec.code != 0):
        c = int(rec.code[i])
        why = "not run: time limit" if c < 0 else _step_failure(c)
        reasons[why] = reasons.get(why, 0) + 1
    n = max(1, labels.size)
    atts = []
    for a in census.attractors:
        k = int(np.count_nonzero(labels == a.label))
        atts.append(dataclasses.replace(a, count=k, fraction=k / n))
    for a in found:
        if a.label not in known and np.any(labels == a.label):
            k = int(np.count_nonzero(labels == a.label))
            i = int(np.flatnonzero(labels == a.label)[0])
            atts.append(Attractor(label=a.label, kind=a.kind, signature=a.signature, count=k, fraction=k / n,
                                  representative=st.start(i, gamma), representative_index=i, orbit=a.orbit,
                                  sample=a.sample if a.sample is not None else np.zeros((3, 0))))
    return labels, tuple(atts), reasons
