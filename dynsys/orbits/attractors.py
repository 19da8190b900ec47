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
import time as _time

import numpy as np

from dynsys._limits import check_memory
from dynsys._validate import ParameterError, check_gamma, check_positive_int
from dynsys.config.effects import Effects, check_effects
from dynsys.model.records import Status
from dynsys.orbits.chaos import CHAOS_SIGMAS, SAME_SET_OVERLAP
from dynsys.orbits.census import EXTENT_SHARE, KINDS, Attractor, AttractorCensus, MatchTable
from dynsys.orbits.classifier import (  # noqa: F401  (re-exported: the census's placement)
    CENSUS_LYAPUNOV_STEPS,
    EXTENT_CELLS,
    MAX_SEEDS,
    MERGE_TOL,
    SAMPLE_STEPS,
    _Classifier,
    _decide_sets,
    _extent_grid,
    _Found,
    _reasons_text,
    _resettle,
    _same_orbit,
    _step_failure,
)
from dynsys.orbits.identify import MAX_RESET_PERIOD, identify_record  # noqa: F401  (re-exported)
from dynsys.orbits.returnmap import CANDIDATE_TOL, DETECT_TOL, ORBIT_TOL, mapper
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
               seeds=None, progress: bool | None = None, finder: str = "settle",
               _records_out: list | None = None) -> AttractorCensus:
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
    finder : {"settle", "recurrences"}, default "settle"
        ``"settle"``: the census above.  ``"recurrences"``: the recurrence finder on a state grid
        (:mod:`dynsys.orbits.recurrences`, as Attractors.jl's ``AttractorsViaRecurrences``),
        the same records; ``n_steps`` is then its bound per start (default
        :data:`dynsys.orbits.recurrences.MAX_STEPS`) and ``seeds`` is refused.

    Returns
    -------
    AttractorCensus
    """
    t0 = _time.perf_counter()
    from dynsys._validate import check_choice

    finder = check_choice("finder", finder, ("settle", "recurrences"))
    gamma = check_gamma("gamma", gamma)
    from dynsys.step.limits import check_kernel_gamma

    check_kernel_gamma("gamma", gamma)
    effects = _effects(effects)
    st = as_starts(starts)
    if finder == "recurrences":
        if seeds is not None:
            raise ParameterError("seeds", "given", "are a census's (finder='settle'); the recurrence finder finds "
                                                   "attractors from its starts alone")
        from dynsys.orbits.recurrences import MAX_STEPS, recurrence_census

        return recurrence_census(gamma, effects, st, max_steps=MAX_STEPS if n_steps == CENSUS_STEPS else n_steps,
                                 max_seconds=max_seconds, lyapunov_steps=lyapunov_steps)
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
    verdicts = _decide_sets(found, starts, labels, gamma, effects, lyap_n, reasons, mp, grid)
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
            v = _decide_sets([f], sd, lab, gamma, effects, lyap_n, {}, mp, None).get(f.label)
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
            _decide_sets(new, st, labels, gamma, effects, CENSUS_LYAPUNOV_STEPS, reasons, mp, census.grid)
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
