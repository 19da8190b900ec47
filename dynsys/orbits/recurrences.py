"""The recurrence-based finder: a census whose attractors are found and told apart by their state-grid cells.

``dynsys.attractors(..., finder="recurrences")`` (in the manner of Attractors.jl's
``AttractorsViaRecurrences``; the finite state machine is :mod:`dynsys.step.recurrence`): every
start is iterated on one shared grid of cells of the impact state (φ, w⁻) until it revisits
:data:`RECURRENCES` cells of its own in a row (a new attractor, whose next
:data:`LOCATE_STEPS` states mark its cells and are kept as its sample) or steps
:data:`ATTRACTOR_STEPS` times in a row into the cells of a known one; the map steps to that
decision are the start's convergence time.  Two chaotic sets are two attractors exactly when
their cells differ, never through a dilated box.

Each attractor the machine found is then identified from its sample with the census's own
tools: a periodic orbit solved by Newton from the sample's recurrences
(:func:`dynsys.orbits.identify.identify_record`; long periods through a reset by the chaos
test's longer record), or a non-periodic set decided from measurements
(:func:`dynsys.orbits.chaos.verdict`: Lyapunov spectrum with errors, the same set from two run
lengths).  The result is an :class:`~dynsys.orbits.census.AttractorCensus` with the same records
as the default census (``engine`` ``"kernel"``, ``tolerances["finder"] = "recurrences"``), so
basin images, figures and the continuation across a parameter take either.

Units: phases rad, velocities g/ω.
"""

from __future__ import annotations

import math
import time as _time

import numpy as np

from dynsys._validate import ParameterError, check_positive_int
from dynsys.model.records import Status

__all__ = ["GRID_CELLS", "PILOT_STEPS", "RECURRENCES", "LOCATE_STEPS", "ATTRACTOR_STEPS", "LOST_STEPS", "MAX_STEPS",
           "MAX_ATTRACTORS", "MIN_CELLS", "RECURRENCE_BLOCK", "COARSEN_SHARE", "recurrence_census"]

GRID_CELLS: tuple[int, int] = (1024, 1024)
"""Cells of the state grid: phase [0, 2π) × w⁻ [w_lo, 0] (w_lo: 25 % below the lowest landing of a pilot run,
:data:`PILOT_STEPS` steps of up to 256 of the starts)."""

PILOT_STEPS: int = 300
"""Map steps of the pilot run that sets the grid's w⁻ range."""

RECURRENCES: int = 100
"""Consecutive revisits of a start's own cells that make it an attractor (Attractors.jl's
``consecutive_recurrences``)."""

LOCATE_STEPS: int = 1000
"""Steps that mark a new attractor's cells and form its sample (``attractor_locate_steps``)."""

ATTRACTOR_STEPS: int = 10
"""Consecutive steps into one known attractor's cells that assign a start to it (Attractors.jl's
``consecutive_attractor_steps`` is 2: with 2, the starts of the 14-step orbit at Γ = 1.6, r = 0.5, whose points
lie beside cells of the chaotic attractor, join it; with 10 the census of 64 × 64 starts is the default
census's, start for start at 1024² cells)."""

LOST_STEPS: int = 20
"""Consecutive states below the grid that leave a start unresolved (``consecutive_lost_steps``)."""

MAX_STEPS: int = 5_000
"""Bound on the map steps per start (then unresolved: no decision, after the coarser grids)."""

MAX_ATTRACTORS: int = 64
"""Bound on the attractors of one census."""

MIN_CELLS: int = 16
"""Coarsest grid side (cells) the finder falls back to."""

RECURRENCE_BLOCK: int = 64
"""Starts per call of the core; a block in which more than :data:`COARSEN_SHARE` of the starts reach no
decision coarsens the grid (by 2 per axis, down to :data:`MIN_CELLS`) and runs again, and the grid stays
coarse for the rest."""

COARSEN_SHARE: float = 0.25
"""Share of undecided starts in a block that coarsens the grid (a chaotic set of more cells than the bound
of steps can revisit: at Γ = 2.7, r = 0.8, λ₁ = 1.34, every start decides on 32² cells, 41 % on 64²)."""

_REASONS = {1: "no decision within the bound of map steps", 2: "left the grid (w⁻ below its range)",
            4: f"more than {MAX_ATTRACTORS} attractors"}


def recurrence_census(gamma: float, effects, starts, *, grid=GRID_CELLS, max_steps: int = MAX_STEPS,
                      max_seconds=None, lyapunov_steps: int | None = None):
    """The census by the recurrence finder (module docstring); see :func:`dynsys.attractors` (``finder=``).

    Parameters
    ----------
    gamma : float
    effects : Effects
        Closed-form (no drag), as the census.
    starts : Starts
    grid : (int, int), default :data:`GRID_CELLS`
        Cells along phase and w⁻.
    max_steps : int, default :data:`MAX_STEPS`
    max_seconds : float or Budget, optional
        Checked before the run and before each attractor is identified.

    Returns
    -------
    AttractorCensus
    """
    from dynsys._budget import as_budget
    from dynsys.model.chatter import CHATTER_TOL, MAX_CHATTER_IMPACTS
    from dynsys.model.hybrid import takeoff_phase
    from dynsys.orbits import classifier as A
    from dynsys.orbits import settle as S
    from dynsys.orbits import starts as ST
    from dynsys.orbits.census import Attractor, AttractorCensus
    from dynsys.orbits.chaos import transient_into, verdict
    from dynsys.orbits.identify import identify_record
    from dynsys.orbits.returnmap import mapper
    from dynsys.step.compiled import hop_buffer
    from dynsys.step.recurrence import recurrence_kernel

    t0 = _time.perf_counter()
    try:
        n_phi, n_w = (check_positive_int("grid", int(x)) for x in grid)
    except (TypeError, ValueError):
        raise ParameterError("grid", grid, "must be a pair (cells along phase, cells along w⁻)") from None
    max_steps = check_positive_int("max_steps", max_steps)
    lyap_n = A.CENSUS_LYAPUNOV_STEPS if lyapunov_steps is None else check_positive_int("lyapunov_steps",
                                                                                       lyapunov_steps)
    budget = as_budget(max_seconds)
    st = ST.as_starts(starts)
    n = len(st)
    r = effects.restitution
    ts = takeoff_phase(gamma)
    ph0, h0, w0 = st.arrays(gamma)
    # the grid's w⁻ range: a pilot of up to 256 starts run PILOT_STEPS steps on the census core; 25 % below
    # the lowest landing it met (at least -1 g/ω)
    pick = np.unique(np.linspace(0, n - 1, min(n, 256)).round().astype(int)) if n else np.zeros(0, dtype=int)
    pilot, _ = S.run_starts(gamma, r, ph0[pick], h0[pick], w0[pick], n_steps=PILOT_STEPS, max_period_steps=8)
    lows = pilot.w[np.isfinite(pilot.w)]
    w_lo = min(-1.0, 1.25 * float(lows.min())) if lows.size else -1.0
    i64 = np.int64
    att = [np.zeros((MAX_ATTRACTORS, LOCATE_STEPS)) for _ in range(2)] + \
        [np.zeros((MAX_ATTRACTORS, LOCATE_STEPS), dtype=i64) for _ in range(2)]
    att_n = np.zeros(MAX_ATTRACTORS, dtype=i64)
    label, steps, code, fail = (np.zeros(n, dtype=i64) for _ in range(4))
    level_of = np.zeros(n, dtype=i64)
    counters = np.zeros(3, dtype=i64)
    fn = recurrence_kernel(n * 200)
    hb = hop_buffer()
    scratch = np.zeros(max_steps + 1, dtype=i64)
    shapes = [(n_phi, n_w)]
    while min(shapes[-1]) // 2 >= MIN_CELLS:
        shapes.append((shapes[-1][0] // 2, shapes[-1][1] // 2))
    level = 0
    cells = np.zeros(shapes[0][0] * shapes[0][1], dtype=i64)

    def run(idx):
        sub = [np.zeros(idx.size, dtype=i64) for _ in range(4)]
        fn(gamma, ts, r, CHATTER_TOL, MAX_CHATTER_IMPACTS, np.ascontiguousarray(ph0[idx]),
           np.ascontiguousarray(h0[idx]), np.ascontiguousarray(w0[idx]), max_steps, shapes[level][0],
           shapes[level][1], w_lo, RECURRENCES, LOCATE_STEPS, ATTRACTOR_STEPS, LOST_STEPS, hb, cells, scratch,
           *att, att_n, *sub, counters)
        label[idx], steps[idx], code[idx], fail[idx] = sub
        level_of[idx] = level

    def coarser():
        """The next coarser grid, with every attractor found so far marked from its stored states."""
        nonlocal level, cells
        level += 1
        a, b = shapes[level]
        cells = np.zeros(a * b, dtype=i64)
        for k in range(int(counters[0])):
            m = int(att_n[k])
            ph, w = att[0][k, :m], att[1][k, :m]
            ok = w >= w_lo
            ia = np.floor(ph[ok] / (2.0 * math.pi) * a).astype(i64) % a
            ib = np.clip(np.floor((w[ok] - w_lo) / -w_lo * b).astype(i64), 0, b - 1)
            c = ia * b + ib
            clash = (cells[c] != 0) & (cells[c] != k + 1)
            counters[1] += int(np.count_nonzero(clash))
            cells[c[~clash]] = k + 1

    # blocks of starts; a block whose starts mostly reach no decision (a set of more cells than the
    # bound of steps can revisit: strong chaos on a fine grid) coarsens the grid for the rest
    for a0 in range(0, n, RECURRENCE_BLOCK):
        idx = np.arange(a0, min(n, a0 + RECURRENCE_BLOCK))
        run(idx)
        while np.mean(code[idx] == 1) > COARSEN_SHARE and level + 1 < len(shapes):
            coarser()
            run(idx)
    undecided = np.flatnonzero((code == 1) & (level_of < level))
    if undecided.size:  # starts left undecided on a finer grid get the final one
        run(undecided)
    mp = mapper(None, None, effects)
    grid_ext = S._Grid(A.EXTENT_CELLS[0], A.EXTENT_CELLS[1], w_lo)
    reasons: dict = {}
    labels = np.full(n, S.UNRESOLVED, dtype=i64)
    entries = []  # (fsm id, kind, signature, orbit, sample, verdict)
    transients = []  # (members, verdict) of sets the late run left
    late = False
    for k in range(int(counters[0])):
        members = np.flatnonzero(label == k + 1)
        if members.size == 0:
            continue
        if budget.limited and budget.expired():
            late = True
            reasons["not identified: time limit"] = reasons.get("not identified: time limit", 0) + members.size
            continue
        m = int(att_n[k])
        ph, w, cy, kd = att[0][k, :m], att[1][k, :m], att[2][k, :m], att[3][k, :m]
        orb = identify_record(mp, gamma, ph, w, cy, kd, S.MAX_PERIOD_STEPS)
        v = None
        if orb is None:
            cls = A._Classifier(mp, gamma, grid_ext, S.MAX_PERIOD_STEPS)
            got = cls._continue((float(ph[-1]), float(w[-1])))
            if got[0] == "orbit":
                orb = got[1]
            elif got[0] == "failed":
                reasons[got[1]] = reasons.get(got[1], 0) + members.size
                continue
            else:
                v = verdict(gamma, effects, n_steps=lyap_n, same_set=got[4], mp=mp,
                            state=(float(ph[-1]), float(w[-1])), grid=grid_ext)
                if v.kind == "unresolved" and v.evidence.get("late_state") is not None:
                    transients.append((members, v))  # placed once every attractor is known
                    continue
                if v.kind == "unresolved":
                    why = f"non-periodic set not resolved: {v.reason}"
                    reasons[why] = reasons.get(why, 0) + members.size
                    continue
                if v.kind == "periodic":
                    orb = v.orbit
        if orb is not None:
            twin = next((e for e in entries if e[3] is not None and A._same_orbit(e[3], orb)), None)
            if twin is not None:
                labels[members] = twin[0]
                continue
            o = orb
            sample = np.vstack([np.asarray(o.phases, dtype=float), np.asarray(o.relative_velocities, dtype=float),
                                np.array(["ISC".index(c) for c in o.pattern], dtype=float)])
            kind = "chattering" if "C" in o.pattern else "periodic"
            entries.append((k + 1, kind, o.signature, o, sample, v))
        else:
            sample = np.vstack([ph[:-1], w[:-1], kd[1:].astype(float)])
            entries.append((k + 1, v.kind, v.kind, None, sample, v))
        labels[members] = k + 1
    if transients:  # a chaotic transient's starts go on to the attractor its late run reached
        found = [A._Found(label=e[0], kind=e[1], signature=e[2], orbit=e[3], sample=None if e[3] is not None else e[4],
                          occ=None if e[3] is not None else grid_ext.extent(e[4][0], e[4][1])) for e in entries]
        for members, v in transients:
            target = A._resettle(mp, gamma, v.evidence["late_state"], found, grid_ext, -1)
            if target is None:
                why = f"non-periodic set not resolved: {v.reason}"
                reasons[why] = reasons.get(why, 0) + members.size
            else:
                labels[members] = target
    # a set whose late run stays inside another set's extent (leaving its own part) is a transient into it
    sets = [e for e in entries if e[3] is None and e[5] is not None]
    occ = {e[0]: grid_ext.extent(e[4][0], e[4][1]) for e in sets}
    for e in sets:
        for f in sets:
            if f is not e and transient_into(grid_ext, e[4], e[5].late, occ[f[0]]) and not \
                    transient_into(grid_ext, f[4], f[5].late, occ[e[0]]):
                labels[labels == e[0]] = f[0]
                e[5].evidence["went_on_to"] = f[0]
                break
    for c, why in _REASONS.items():
        k = int(np.count_nonzero(code == c))
        if k:
            reasons[why] = reasons.get(why, 0) + k
    for i in np.flatnonzero(code == 3):
        why = A._step_failure(int(fail[i]))
        reasons[why] = reasons.get(why, 0) + 1
    counts = {e[0]: int(np.count_nonzero(labels == e[0])) for e in entries}
    entries = [e for e in entries if counts[e[0]]]
    entries.sort(key=lambda e: (-counts[e[0]], e[0]))
    new = np.full(n, S.UNRESOLVED, dtype=i64)
    atts = []
    for lab, (fid, kind, sig, orb, sample, v) in enumerate(entries):
        members = np.flatnonzero(labels == fid)
        new[members] = lab
        rep = int(members[np.argmin(steps[members])])
        ev = dict(v.evidence, verdict=v.kind, reason=v.reason) if v is not None else {}
        ev["convergence_steps"] = {"median": float(np.median(steps[members])), "max": int(steps[members].max())}
        ext = {"phase": (float(sample[0].min()), float(sample[0].max())),
               "relative_velocity": (float(sample[1].min()), float(sample[1].max())),
               "cells": int(np.count_nonzero(cells == fid)), "grid": list(shapes[level])}
        atts.append(Attractor(label=lab, kind=kind, signature=sig, count=counts[fid], fraction=counts[fid] / n,
                              representative=st.start(rep, gamma), representative_index=rep, orbit=orb,
                              lyapunov=v.lyapunov if v is not None else None, extent=ext, sample=sample,
                              evidence=ev))
    n_unres = int(np.count_nonzero(new == S.UNRESOLVED))
    status = Status.TIME_LIMIT if late else (Status.PARTIAL if n_unres else Status.COMPLETED)
    msg = (f"{len(atts)} attractor(s) from {n} starts ({st.kind}) at Γ = {gamma:g}" + (f", r = {r:g}" if r else "")
           + " by recurrences on a " + f"{n_phi}×{n_w} state grid"
           + (f" (then {shapes[level][0]}×{shapes[level][1]}: starts reached no decision on the finer one)"
              if level else "") + ": "
           + ", ".join(f"{a.signature} {a.fraction:.2%}" for a in atts) + f"; unresolved {n_unres / n:.2%}"
           + (f" ({A._reasons_text(reasons)})" if reasons else "")
           + (f"; {int(counters[1])} located cells belonged to another attractor (grid too coarse there)"
              if counters[1] else ""))
    tol = {"finder": "recurrences", "grid_cells": [n_phi, n_w], "final_grid_cells": list(shapes[level]), "w_lo": w_lo, "recurrences": RECURRENCES,
           "locate_steps": LOCATE_STEPS, "attractor_steps": ATTRACTOR_STEPS, "lost_steps": LOST_STEPS,
           "max_steps": max_steps, "merge": A.MERGE_TOL, "conflicts": int(counters[1]),
           "convergence_steps_median": float(np.median(steps)) if n else 0.0}
    return AttractorCensus(gamma=gamma, effects=effects, engine="kernel", starts=st, n_steps=max_steps,
                           attractors=tuple(atts), labels=new, unresolved=reasons, status=status, message=msg,
                           steps_computed=int(counters[2]), elapsed_s=_time.perf_counter() - t0, tolerances=tol,
                           grid=grid_ext)
