"""Which attracting periodic orbit a record of map states has reached: Newton from the record's recurrences.

The record is a time-ordered sequence of impact states (φ rad, w⁻ g/ω) with the cycles and
the kind code of the step that reached each one.  :func:`identify_record` tries the exact
reset rule first (two steps that end at rest, ``S``/``C``, reaching the same state bit for
bit: the ball leaves at tau_s whatever came before, so the motion repeats from there), then
every period m that recurs to ``CANDIDATE_TOL`` in increasing m, each solved by Newton on
``P^m(x) = x`` from the last state (the solver of :mod:`dynsys.orbits.returnmap`); the first
attracting orbit (spectral radius <= 1 + ``MARGINAL_TOL``) is the answer.  Used by the
census (:mod:`dynsys.orbits.attractors`), the chaos verdict (:mod:`dynsys.orbits.chaos`) and
the diagrams.
"""

from __future__ import annotations

import math

import numpy as np

from dynsys.orbits.returnmap import (
    CANDIDATE_NEWTON_ITER,
    MARGINAL_TOL,
    ORBIT_TOL,
    _minimal_period,
    _newton,
    _solve,
    period_of,
)
from dynsys.orbits.settle import MAX_PERIOD_STEPS, _candidates, _recurrences

__all__ = ["MAX_RESET_PERIOD", "identify_record"]

MAX_RESET_PERIOD: int = 1000
"""Longest period, map steps, recognised exactly from two steps that end at rest."""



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

