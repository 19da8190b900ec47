"""The recurrence finder's core: many starts iterated on a state grid, attractors found by their cells.

In the manner of Attractors.jl's ``AttractorsViaRecurrences`` (now ``BasinMapRecurrences``,
src/mapping/recurrences/finite_state_machine.jl; Datseris & Wagemakers, Chaos 32, 023104, 2022):
the impact map's state (φ mod 2π, w⁻) is binned on a grid of ``n_phi × n_w`` cells over phase
[0, 2π) × w⁻ [w_lo, 0], and one finite state machine runs each start in turn on one shared
array of cell labels (0 unvisited, -1 visited by the current start, a >= 1 a cell of
attractor a):

* **search**: a step into an unvisited cell marks it and resets the recurrence count; a step
  into a cell this start visited before adds one; after ``recurrences`` consecutive revisits
  the start is on an attractor, which gets the next id;
* **locate**: the next ``locate_steps`` steps mark their cells with the new id and store their
  states (the attractor's sample) — a cell of another attractor met then is counted
  (``conflicts``: the grid is too coarse to tell the two apart);
* **hit**: ``attractor_steps`` consecutive steps into cells of one existing attractor assign
  the start to it (a step elsewhere breaks the run);
* **lost**: more than ``lost_steps`` consecutive steps below w_lo, or no decision within
  ``max_steps``, or a failed step, leave the start unresolved with its code.

After each start its visited cells are cleared.  Every loop is bounded; the core is plain
arithmetic over the step of :mod:`dynsys.step.kernel` (``advance``, ``first_impact``), so it is
compiled by :func:`dynsys.step.compiled.jit` from this source (:func:`recurrence_kernel`), the
derivatives left out (``no_derivatives``: the states bit for bit those of ``step_core``).
:func:`iterate_core` is the plain compiled map loop of the same steps (the benchmark's baseline).
Units: phases rad, velocities g/ω.
"""

from __future__ import annotations

import math

from dynsys._forms import rebind
from dynsys.step.kernel import STEP_OK, advance, first_impact, no_derivatives

__all__ = ["RC_ATTRACTOR", "RC_MAX_STEPS", "RC_LOST", "RC_STEP_FAILED", "RC_FULL", "recurrence_core",
           "iterate_core", "recurrence_kernel", "iterate_kernel"]

RC_ATTRACTOR: int = 0
"""Outcome code: the start was assigned to an attractor (or found a new one)."""

RC_MAX_STEPS: int = 1
"""Outcome code: no decision within ``max_steps`` map steps."""

RC_LOST: int = 2
"""Outcome code: more than ``lost_steps`` consecutive states below the grid (w⁻ < w_lo)."""

RC_STEP_FAILED: int = 3
"""Outcome code: a map step failed (its code is in ``out_fail``)."""

RC_FULL: int = 4
"""Outcome code: a new attractor was found but the table of attractors is full."""


def recurrence_core(gamma, tau_s, r, tol, max_hops, ph0, h0, w0, max_steps, n_phi, n_w, w_lo, recurrences,
                    locate_steps, attractor_steps, lost_steps, hopbuf, grid, visited, att_ph, att_w, att_cy,
                    att_kind, att_n, out_label, out_steps, out_code, out_fail, counters):
    """The finite state machine over every start, in order (module docstring); plain arithmetic.

    ``grid`` (int64, n_phi·n_w) holds the cell labels and persists across calls; ``visited``
    (int64, >= max_steps) is scratch; ``att_ph``/``att_w``/``att_cy``/``att_kind`` (A, locate_steps)
    receive each new attractor's states (with the cycles and the kind code of the step that reached
    each) and ``att_n`` (A) their count, ``counters[0]`` is the number of
    attractors so far (ids 1 .. counters[0]), ``counters[1]`` counts located cells that
    belonged to another attractor, ``counters[2]`` the map steps taken.  Per start:
    ``out_label`` (attractor id, 0 none), ``out_steps`` (map steps to the decision: the
    convergence time), ``out_code`` (RC_*), ``out_fail`` (the failed step's code).
    """
    two_pi = 2.0 * math.pi
    span = -w_lo
    n_att_max = att_ph.shape[0]
    for i in range(ph0.shape[0]):
        out_label[i] = 0
        out_fail[i] = 0
        code, ph, w = first_impact(gamma, tau_s, ph0[i], h0[i], w0[i])
        if code != STEP_OK:
            out_code[i] = RC_STEP_FAILED
            out_fail[i] = code
            out_steps[i] = 0
            continue
        n_vis = 0
        rec = 0
        hit_label = 0
        hits = 0
        lost = 0
        locating = 0
        located = 0
        new_id = 0
        decided = RC_MAX_STEPS
        cy, kd = 0, 0
        pend, pend_n = 0, 0
        j = 0
        while j < max_steps or locating:  # bounded: a location ends after locate_steps steps
            # the cell of the current state
            if w < w_lo:
                cell = -1
            else:
                a = int(math.floor(ph / two_pi * n_phi)) % n_phi
                b = int(math.floor((w - w_lo) / span * n_w))
                if b >= n_w:
                    b = n_w - 1
                if b < 0:
                    b = 0
                cell = a * n_w + b
            if locating:
                if cell >= 0:
                    lab = grid[cell]
                    if lab == 0 or lab == -1:
                        grid[cell] = new_id
                    elif lab != new_id:
                        counters[1] += 1
                if located < att_ph.shape[1]:
                    att_ph[new_id - 1, located] = ph
                    att_w[new_id - 1, located] = w
                    att_cy[new_id - 1, located] = cy
                    att_kind[new_id - 1, located] = kd
                    located += 1
                    att_n[new_id - 1] = located
                if located >= locate_steps:
                    out_label[i] = new_id
                    decided = RC_ATTRACTOR
                    break
            elif cell < 0:
                lost += 1
                if lost > lost_steps:
                    decided = RC_LOST
                    break
            else:
                lost = 0
                lab = grid[cell]
                if lab >= 1:
                    if lab == hit_label:
                        hits += 1
                    else:
                        hit_label = lab
                        hits = 1
                    rec = 0
                    if hits >= attractor_steps:
                        out_label[i] = lab
                        decided = RC_ATTRACTOR
                        break
                else:
                    hit_label = 0
                    hits = 0
                    if lab == 0:
                        grid[cell] = -1
                        visited[n_vis] = cell
                        n_vis += 1
                        rec = 0
                    else:
                        rec += 1
                        if rec >= recurrences:
                            if counters[0] >= n_att_max:
                                decided = RC_FULL
                                break
                            counters[0] += 1
                            new_id = counters[0]
                            locating = 1
                            grid[cell] = new_id
                            att_ph[new_id - 1, 0] = ph
                            att_w[new_id - 1, 0] = w
                            att_cy[new_id - 1, 0] = cy
                            att_kind[new_id - 1, 0] = kd
                            located = 1
                            att_n[new_id - 1] = 1
            out, pend, pend_n = advance(ph, w, gamma, tau_s, r, tol, max_hops, hopbuf, pend, pend_n)
            j += 1
            if out[0] != STEP_OK:
                decided = RC_STEP_FAILED
                out_fail[i] = out[0]
                break
            ph, w = out[2], out[4]
            cy, kd = out[3], out[1]
        counters[2] += j
        out_steps[i] = j
        out_code[i] = decided
        for q in range(n_vis):  # clear this start's visited cells (those not taken by an attractor)
            if grid[visited[q]] == -1:
                grid[visited[q]] = 0
    return counters[2]


def iterate_core(gamma, tau_s, r, tol, max_hops, ph0, h0, w0, n_steps, hopbuf, out_ph, out_w):
    """Each start iterated ``n_steps`` map steps (no grid, no records): the plain map loop of the same steps.

    Writes each start's last state; returns the steps taken."""
    done = 0
    for i in range(ph0.shape[0]):
        code, ph, w = first_impact(gamma, tau_s, ph0[i], h0[i], w0[i])
        if code != STEP_OK:
            out_ph[i] = math.nan
            out_w[i] = math.nan
            continue
        pend, pend_n = 0, 0
        for _ in range(n_steps):
            out, pend, pend_n = advance(ph, w, gamma, tau_s, r, tol, max_hops, hopbuf, pend, pend_n)
            done += 1
            if out[0] != STEP_OK:
                break
            ph, w = out[2], out[4]
        out_ph[i] = ph
        out_w[i] = w
    return done


RECURRENCE_STATES = rebind(recurrence_core, flight_derivatives=no_derivatives)
""":func:`recurrence_core` computing no derivatives (the states are the step's bit for bit)."""

ITERATE_STATES = rebind(iterate_core, flight_derivatives=no_derivatives)
""":func:`iterate_core` computing no derivatives (the baseline of the recurrence finder's cost)."""

_JIT: dict = {}


def _kernel(fn, compiled: bool):
    if not compiled:
        return fn
    got = _JIT.get(fn)
    if got is None:
        from dynsys.step.compiled import jit

        got = _JIT[fn] = jit(fn)
    return got


def recurrence_kernel(work: int = 0):
    """:data:`RECURRENCE_STATES`, compiled when the analysis step is (``dynsys.step.compiled.kernels(work)``)."""
    from dynsys.step.compiled import kernels

    return _kernel(RECURRENCE_STATES, kernels(work).compiled)


def iterate_kernel(work: int = 0):
    """:data:`ITERATE_STATES`, compiled when the analysis step is."""
    from dynsys.step.compiled import kernels

    return _kernel(ITERATE_STATES, kernels(work).compiled)
