"""The census's classifier: start records placed on attractors, new ones solved (orbits) or sampled (sets).

``_Classifier`` is the placement of :func:`dynsys.orbits.attractors.attractors` (module docstring
there: membership, merging, seeds, the extended pass, bounds); ``_decide_sets`` the decision of
the non-periodic sets from measurements (:mod:`dynsys.orbits.chaos`), with the transient test's
resettling of a set's starts onto the attractor its late run reaches (``_resettle``).  Shared by
the default census, basin images (:mod:`dynsys.explore.basins`), the recurrence finder
(:mod:`dynsys.orbits.recurrences`) and :func:`dynsys.orbits.attractors.label_starts`; it imports
none of them.  Units: phases rad, velocities g/ω.
"""

from __future__ import annotations

import dataclasses
import time as _time

import numpy as np

from dynsys.orbits.census import EXTENT_SHARE
from dynsys.orbits.chaos import transient_into
from dynsys.orbits.identify import _orbit_from_record, identify_record
from dynsys.orbits.returnmap import PeriodicOrbit, mapper
from dynsys.orbits.settle import (
    MAX_PERIOD_STEPS,
    UNRESOLVED,
    StartRecords,
    _dist,
    _Grid,
    _on_orbit,
    _recurrences,
    ring_size,
    run_starts,
)

__all__ = ["MERGE_TOL", "SAMPLE_STEPS", "EXTENT_CELLS", "CENSUS_LYAPUNOV_STEPS", "MAX_SEEDS"]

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


def _reasons_text(reasons: dict) -> str:
    return "; ".join(f"{v} {k}" for k, v in sorted(reasons.items(), key=lambda kv: -kv[1]))


def _same_orbit(o1, o2) -> bool:
    """One orbit: same signature and canonical impacts within :data:`MERGE_TOL`."""
    if o1.signature != o2.signature or len(o1.phases) != len(o2.phases):
        return False
    d = _dist(np.asarray(o1.phases), np.asarray(o1.relative_velocities), np.asarray(o2.phases),
              np.asarray(o2.relative_velocities))
    return float(d.max()) <= MERGE_TOL


def _resettle(mp, gamma, x, found, grid, exclude) -> int | None:
    """The label of the found attractor a state ``x`` goes on to (None if none, or ``x`` is None): a record of
    :data:`SAMPLE_STEPS` map steps from it, on an orbit (``find_orbit``'s acceptance) or, for a record
    that is not periodic to rounding, in a non-periodic set's extent."""
    if x is None or grid is None:
        return None
    ms = mp.steps(float(x[0]), float(x[1]), gamma, SAMPLE_STEPS, jacobians=False)
    if not ms.ok or ms.n < SAMPLE_STEPS:
        return None
    ph, w = ms.phase[None, -ring_size(MAX_PERIOD_STEPS):], ms.relative_velocity[None, -ring_size(MAX_PERIOD_STEPS):]
    for f in found:
        if f.label == exclude:
            continue
        if f.orbit is not None:
            if _on_orbit(ph, w, np.zeros(1, dtype=np.int64), np.asarray(f.orbit.phases, dtype=float),
                         np.asarray(f.orbit.relative_velocities, dtype=float))[0]:
                return f.label
        elif f.occ is not None and grid.share(f.occ, ms.phase[-2000:], ms.relative_velocity[-2000:]) >= EXTENT_SHARE:
            return f.label
    return None


def _decide_sets(found, starts, labels, gamma, effects, lyap_n, reasons, mp=None, grid=None) -> dict:
    """Decide every non-periodic set present in ``labels`` (:func:`dynsys.orbits.chaos.verdict`), in place.

    A chaotic or quasi-periodic set takes that kind; a long period becomes (or joins) a
    periodic attractor; an unresolved set's starts become :data:`UNRESOLVED`, counted in
    ``reasons`` with the verdict's reason.  Returns ``label -> Verdict``.
    """
    from dynsys.orbits.chaos import verdict

    mp = mp if mp is not None else mapper(None, None, effects)
    out = {}
    for a in list(found):
        if a.orbit is not None:
            continue
        members = np.flatnonzero(labels == a.label)
        if members.size == 0:
            continue
        rep = a.seed if np.any(members == a.seed) else int(members[0])
        v = verdict(gamma, effects, starts.start(rep, gamma), n_steps=lyap_n, same_set=a.same_set, mp=mp,
                    grid=grid)
        out[a.label] = v
        target = (_resettle(mp, gamma, v.evidence.get("late_state"), found, grid, a.label)
                  if v.kind == "unresolved" else None)
        if target is not None:
            # a chaotic transient: its starts go on to the attractor the late run reached
            labels[members] = target
            v.evidence["went_on_to"] = target
        elif v.kind == "unresolved":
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
    # a set whose late run stays inside another set's extent, leaving the part of its own sample outside
    # it, is a transient into that set (dynsys.orbits.chaos.transient_into): its starts go there
    sets = [a for a in found if a.orbit is None and a.label in out and out[a.label].kind != "unresolved"
            and np.any(labels == a.label)]
    if grid is not None:
        for a in sets:
            for b in sets:
                if b is a or a.sample is None or b.occ is None:
                    continue
                if transient_into(grid, a.sample, out[a.label].late, b.occ) and not \
                        transient_into(grid, b.sample, out[b.label].late, a.occ):
                    labels[labels == a.label] = b.label
                    out[a.label].evidence["went_on_to"] = b.label
                    break
    return out


