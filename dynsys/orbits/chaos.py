"""Chaos measured, not inferred: what a non-periodic set of the impact map is, with its evidence.

A set that no periodic orbit of at most ``max_period_steps`` explains is never called
"aperiodic" by itself.  :func:`verdict` decides, from measurements:

* **chaotic** — λ₁ > :data:`CHAOS_SIGMAS` standard errors above 0 (Lyapunov spectrum over
  blocks, :func:`dynsys.orbits.lyapunov.lyapunov_exponents`, run until the sign of λ₁ is
  decided or :data:`LYAPUNOV_MAX_STEPS`), *and* the same set from two run lengths (the
  transient test below);
* **quasi-periodic** — λ₁ within :data:`CHAOS_SIGMAS` errors of 0 at the longest run (a
  torus of the map: a Neimark-Sacker circle, λ₂ < 0);
* **periodic, of a long period** — λ₁ significantly < 0: a longer record
  (:data:`LONG_RECORD_STEPS`) is searched for periods up to :data:`LONG_PERIOD_STEPS` and the
  orbit solved by Newton;
* **unresolved** with its reason — otherwise (the two run lengths gave different sets, a
  step failed, λ₁ < 0 without a period found, ...): the starts then count as unresolved.

The transient test: from the set's state, two runs of :data:`SAMPLE_STEPS` follow each
other; their second halves' natural measures on a state grid (:data:`MEASURE_CELLS` cells of
phase × w⁻) must overlap by :data:`SAME_SET_OVERLAP` (``Σ min(p, q)``: 1 for one invariant
measure sampled twice, 0 for disjoint sets).  Two samples of one chaotic attractor overlap by
0.87-0.98 on 128² cells (Γ = 1.6 and 1.75, r = 0.5, 2000 states each).  The same overlap
matches chaotic sets across a parameter (:mod:`dynsys.orbits.across`).  Where r > 0 and no
step resets, λ₁ + λ₂ is checked against the area contraction 2 ln r within its error
(``Lyapunov.area_check``).

Units: exponents per map step (natural log), phases rad, velocities g/ω.
"""

from __future__ import annotations

import math

import numpy as np

from dynsys.model.records import Status

__all__ = ["CHAOS_SIGMAS", "SAME_SET_OVERLAP", "MEASURE_CELLS", "LYAPUNOV_MAX_STEPS", "LONG_PERIOD_STEPS",
           "LONG_RECORD_STEPS", "LONG_RESET_STEPS", "LATE_STEPS", "SAMPLE_STATES", "OWN_SHARE", "transient_into", "SET_KINDS", "reset_orbit", "natural_measure", "measure_overlap", "verdict", "Verdict"]

CHAOS_SIGMAS: float = 3.0
"""λ₁ must exceed this many standard errors to call a set chaotic (and lie within it of 0 to call it
quasi-periodic)."""

SAME_SET_OVERLAP: float = 0.5
"""Least overlap ``Σ min(p, q)`` of two natural measures on :data:`MEASURE_CELLS` for one set."""

MEASURE_CELLS: tuple[int, int] = (128, 128)
"""Cells of the measure grid: phase [0, 2π) × w⁻ [w_lo, 0] (w_lo: the census's extent grid)."""

LYAPUNOV_MAX_STEPS: int = 160_000
"""Longest Lyapunov run (map steps) while the sign of λ₁ is undecided (the run is quadrupled up to it)."""

LONG_PERIOD_STEPS: int = 512
"""Longest period (map steps) searched in a set whose λ₁ is negative."""

LONG_RECORD_STEPS: int = 8192
"""Length of the record searched for a long period."""

LATE_STEPS: int = 100_000
"""Map steps of the late run of the transient test: the natural measure of its last
:data:`SAMPLE_STATES` states must overlap the first ones' (a chaotic transient at Γ = 1.3, r = 0.9
stays on a set of its own for up to ~50 000 steps before it falls onto the attractor inside it)."""

SAMPLE_STATES: int = 20_000
"""States of each end of the late run compared (a chaotic set of many cells, λ₁ = 1.3 at Γ = 2.7, r = 0.8,
needs them: its measures from 4000 states overlap by 0.44, from 20 000 by 0.8)."""

SET_KINDS: tuple[str, ...] = ("chaotic", "quasi-periodic", "periodic", "unresolved")
"""What :func:`verdict` can decide (``periodic``: a long period, solved)."""


def natural_measure(grid, ph, w, cells=MEASURE_CELLS) -> np.ndarray:
    """The normalised histogram (flat, ``cells[0]·cells[1]``) of the states (ph rad, w⁻ g/ω) on the measure grid
    over the ``grid``'s w⁻ range (phase periodic; w⁻ clipped to the range)."""
    from dynsys.orbits.settle import _Grid

    g = _Grid(int(cells[0]), int(cells[1]), float(grid.w_lo))
    c = g.cells(np.asarray(ph, dtype=float), np.asarray(w, dtype=float))
    c = c[c >= 0]
    h = np.bincount(c, minlength=g.n_phi * g.n_w).astype(float)
    tot = h.sum()
    return h / tot if tot > 0 else h


def measure_overlap(p: np.ndarray, q: np.ndarray) -> float:
    """``Σ min(p, q)`` of two normalised histograms: 1 for one measure, 0 for disjoint supports."""
    return float(np.minimum(p, q).sum())


class Verdict:
    """What a non-periodic set is (:func:`verdict`): ``kind`` (one of :data:`SET_KINDS`), ``reason``, the
    ``lyapunov`` record, the ``orbit`` (a long period) and the ``evidence`` dict (JSON-ready)."""

    __slots__ = ("kind", "reason", "lyapunov", "orbit", "evidence", "late")

    def __init__(self, kind, reason, lyapunov=None, orbit=None, evidence=None, late=None):
        self.kind, self.reason, self.lyapunov, self.orbit = kind, reason, lyapunov, orbit
        self.evidence = dict(evidence or {})
        self.late = late  # (phases, w⁻) of the late run's last SAMPLE_STATES states, or None

    def __repr__(self):
        return f"Verdict({self.kind}: {self.reason})"


def _fmt(lam):
    e = lam.standard_errors[0]
    return f"λ₁ = {lam.exponents[0]:.4g} ± {e:.2g}" if math.isfinite(e) else f"λ₁ = {lam.exponents[0]:.4g}"


def verdict(gamma: float, effects, start=None, *, n_steps: int, same_set: float | None, mp=None,
            max_steps: int = LYAPUNOV_MAX_STEPS, state=None, grid=None) -> Verdict:
    """Decide what the non-periodic set reached from ``start`` is (module docstring).

    Parameters
    ----------
    gamma : float
    effects : Effects
    start : Start
        A start on (in the basin of) the set: the Lyapunov run is the engine's run from it.
    state : (float, float), optional
        Instead of ``start``: a map state (φ rad, w⁻ g/ω) on the set, iterated from there.
    n_steps : int
        First Lyapunov run, map steps (quadrupled while the sign of λ₁ is undecided, up to ``max_steps``).
    same_set : float or None
        Overlap of the set's natural measures from two run lengths (None: not measured).
    mp : Map, optional
        The census's map (kernel) for the long-period search.
    grid : optional
        The census's extent grid (its w⁻ range) for the late run's measures (default: from the run).

    Returns
    -------
    Verdict
    """
    from dynsys.orbits.lyapunov import exponents_from_state, lyapunov_exponents
    from dynsys.orbits.returnmap import mapper

    mp = mp if mp is not None else mapper(None, None, effects)
    n = int(n_steps)
    while True:  # bounded: n quadruples up to max_steps
        if state is not None:
            lam = exponents_from_state(mp, gamma, state, n)
        else:
            lam = lyapunov_exponents(gamma, effects=effects, n_steps=n, start=start)
        l1, e1 = float(lam.exponents[0]), float(lam.standard_errors[0])
        decided = math.isfinite(e1) and abs(l1) > CHAOS_SIGMAS * e1
        if decided or n >= max_steps or lam.status != Status.COMPLETED or not math.isfinite(l1):
            break
        n = min(4 * n, max_steps)
    ev = {"lyapunov_exponents": [float(x) for x in lam.exponents],
          "standard_errors": [float(x) if math.isfinite(x) else None for x in lam.standard_errors],
          "lyapunov_steps": lam.n_steps, "blocks": lam.blocks, "sigmas": CHAOS_SIGMAS,
          "sum": float(sum(lam.exponents)) if all(math.isfinite(x) for x in lam.exponents) else None,
          "sum_standard_error": (float(lam.sum_standard_error) if math.isfinite(lam.sum_standard_error) else None),
          "area_contraction": lam.area_contraction, "area_check": lam.area_check, "resets": lam.resets,
          "same_set_overlap": same_set, "same_set_threshold": SAME_SET_OVERLAP}
    if lam.status != Status.COMPLETED:
        return Verdict("unresolved", f"the Lyapunov run failed: {lam.message}", lam, None, ev)
    if lam.resets:
        # a step that ends at rest forgets its input: two of them that reach the same state bit for bit
        # close an exact period, which a long record finds (the census's rings hold only short ones)
        orb, note = reset_orbit(mp, gamma, _state(mp, gamma, lam, state))
        ev["bouncing_exponents"] = [float(x) for x in lam.bouncing_exponents]
        if orb is not None:
            ev["rounding_sensitive"] = "moves under a rounding-level change" in note
            return Verdict("periodic", note, lam, orb, ev)
        return Verdict("unresolved", note, lam, None, ev)
    if same_set is not None and same_set < SAME_SET_OVERLAP:
        return Verdict("unresolved", f"a transient: two run lengths reach different sets (measure overlap "
                                     f"{same_set:.2f} < {SAME_SET_OVERLAP})", lam, None, ev)
    late = _late(mp, gamma, _state(mp, gamma, lam, state), grid)
    tail = None
    if late is not None:
        ev["late_overlap"], ev["late_steps"] = late[0], LATE_STEPS
        ev["late_state"] = [late[1], late[2]]
        tail = late[3]
        if late[0] < SAME_SET_OVERLAP:
            return Verdict("unresolved", f"a transient: after {LATE_STEPS} steps the motion is on another set "
                                         f"(measure overlap {late[0]:.2f} < {SAME_SET_OVERLAP}; it went on from "
                                         f"the state in evidence['late_state'])", lam, None, ev, tail)
    if not math.isfinite(e1):
        return Verdict("unresolved", f"no standard error of λ₁ ({lam.message})", lam, None, ev)
    if l1 > CHAOS_SIGMAS * e1:
        return Verdict("chaotic", f"{_fmt(lam)} > {CHAOS_SIGMAS:g} standard errors over {lam.n_steps} steps",
                       lam, None, ev, tail)
    if abs(l1) <= CHAOS_SIGMAS * e1:
        return Verdict("quasi-periodic", f"{_fmt(lam)}: zero within {CHAOS_SIGMAS:g} standard errors over "
                                         f"{lam.n_steps} steps (λ₂ = {lam.exponents[1]:.4g})", lam, None, ev, tail)
    orb = _long_period(mp, gamma, _state(mp, gamma, lam, state))
    if orb is not None:
        return Verdict("periodic", f"{_fmt(lam)} < 0: a period of {len(orb.pattern)} steps, found on a record of "
                                   f"{LONG_RECORD_STEPS} steps", lam, orb, ev)
    return Verdict("unresolved", f"{_fmt(lam)} < 0 but no attracting period <= {LONG_PERIOD_STEPS} steps found on "
                                 f"{LONG_RECORD_STEPS} steps (a longer period or a slow approach)", lam, None, ev)


LONG_RESET_STEPS: int = 100_000
"""Longest record (map steps) searched for two resets that reach the same state bit for bit."""


def _state(mp, gamma, lam, state):
    """The map state to search from: ``state``, or the impact after 1000 impacts of the engine's run from the
    Lyapunov run's start (None if that run failed)."""
    from dynsys.orbits.returnmap import _as_start

    if state is not None:
        return (float(state[0]), float(state[1]))
    res = mp.run(gamma, 1, 1000, _as_start(lam.start))
    if not res.ok or len(res.impacts) == 0:
        return None
    return (float(res.impacts.phase[-1]), float(res.impacts.v_rel[-1]))


def reset_orbit(mp, gamma, x):
    """The exact periodic orbit through a reset on a record of :data:`LONG_RESET_STEPS` steps from the map
    state ``x`` (φ rad, w⁻ g/ω), or None; and a note saying what was found.

    A step that ends at rest (``S``/``C``) forgets its input, so the first state reached twice by
    such steps closes the period exactly.  The orbit is assembled from the steps themselves
    (its monodromy is exactly 0: the reset); when the bouncing steps between the resets separate
    nearby motions (bouncing λ₁ > 0) the note says that the period is exact in the kernel's
    arithmetic but a rounding-level change of the state moves it.
    """
    from dynsys.orbits.lyapunov import exponents_from_state
    from dynsys.orbits.returnmap import _build_orbit

    if x is None:
        return None, "the run from the start failed"
    ms = mp.steps(x[0], x[1], gamma, LONG_RESET_STEPS, jacobians=False)
    codes = np.frombuffer(ms.kind.encode("ascii"), dtype=np.uint8)
    seen: dict = {}
    first = period = -1
    for i in np.flatnonzero(codes != ord("I")).tolist():
        key = (float(ms.phase[i]), float(ms.relative_velocity[i]))
        if key in seen:
            first, period = seen[key], i - seen[key]
            break
        seen[key] = i
    if period < 0:
        return None, (f"steps reset (λ = -inf) but no two resets in {ms.n} steps reach the same state (no exact "
                      f"period through a reset)")
    x0 = (float(ms.phase[first]), float(ms.relative_velocity[first]))
    per = mp.steps(x0[0], x0[1], gamma, period, jacobians=True)
    if not per.ok or per.end != x0:
        return None, f"the period of {period} steps through a reset did not close when recomputed"
    lb = exponents_from_state(mp, gamma, x0, period).bouncing_exponents[0]
    note = (f"periodic through a reset: two resets {period} steps apart reach the same state bit for bit "
            f"(on a record of {ms.n} steps)")
    if math.isfinite(lb) and lb > 0.0:
        note += (f"; between resets the bouncing steps separate at λ = {lb:.3g} per step, so the period is exact in "
                 f"the kernel's arithmetic but moves under a rounding-level change")
    orb = _build_orbit(mp, gamma, x0, per, Status.CONVERGED, note, 0.0, 0)
    z = np.zeros(2)
    import dataclasses

    return dataclasses.replace(orb, multipliers=z, jacobian=np.zeros((2, 2)), message=note), note


OWN_SHARE: float = 0.05
"""Least share of a set's sample outside another set's extent for :func:`transient_into` to test it."""


def transient_into(grid, sample, late, occ_other) -> bool:
    """Is a set (its ``sample`` states) a transient into another set of extent ``occ_other``?  When at least
    :data:`OWN_SHARE` of the sample lies outside that extent and no state of its late run does: the motion
    left the part of its set that was its own (a chaotic saddle around a smaller attractor)."""
    if late is None or occ_other is None:
        return False
    own = 1.0 - float(grid.share(occ_other, sample[0], sample[1]))
    after = 1.0 - float(grid.share(occ_other, late[0], late[1]))
    return own >= OWN_SHARE and after == 0.0


def _late(mp, gamma, x, grid):
    """(overlap of the first and last SAMPLE_STATES states' measures, last φ, last w⁻, (the last states' φ, w⁻))
    of LATE_STEPS steps from x, or None (x unknown, or the run failed)."""
    from dynsys.orbits.settle import _Grid

    if x is None:
        return None
    ms = mp.steps(x[0], x[1], gamma, LATE_STEPS, jacobians=False)
    if not ms.ok or ms.n < LATE_STEPS:
        return None
    ph, w = ms.phase, ms.relative_velocity
    if grid is None:
        grid = _Grid(64, 64, min(-1.0, 1.05 * float(np.min(w))))
    p = natural_measure(grid, ph[:SAMPLE_STATES], w[:SAMPLE_STATES])
    q = natural_measure(grid, ph[-SAMPLE_STATES:], w[-SAMPLE_STATES:])
    return (measure_overlap(p, q), float(ph[-1]), float(w[-1]),
            (np.array(ph[-SAMPLE_STATES:]), np.array(w[-SAMPLE_STATES:])))


def _long_period(mp, gamma, x):
    """The attracting orbit of a long record from the map state x, periods up to LONG_PERIOD_STEPS."""
    from dynsys.orbits.identify import identify_record

    if x is None:
        return None
    ms = mp.steps(x[0], x[1], gamma, LONG_RECORD_STEPS, jacobians=False)
    if not ms.ok:
        return None
    codes = np.frombuffer(ms.kind.encode("ascii"), dtype=np.uint8)
    kinds = np.select([codes == ord("S"), codes == ord("C")], [1, 2], 0)
    half = LONG_RECORD_STEPS // 2
    return identify_record(mp, gamma, ms.phase[half:], ms.relative_velocity[half:], ms.cycles[half:], kinds[half:],
                           LONG_PERIOD_STEPS)
