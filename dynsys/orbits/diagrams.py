"""Orbit diagrams: the attractor followed along a parameter path (any effects).

:func:`attractor_diagram` iterates the impact map at each parameter value of a
path, starting each value from the previous one's final state (so the diagram
follows one attractor, and hysteresis shows when the path is run up and down);
it records the landing velocities and the step letters (``C`` marks chattering).
The iterations are one composed call of the engine's map per value (compiled on
the kernel).  Units: velocities g/ω, phases rad.
"""

from __future__ import annotations

import numpy as np

from dynsys._validate import check_gamma, check_nonnegative_int, check_positive_int
from dynsys.config.effects import Effects
from dynsys.model.records import Start

__all__ = ["attractor_diagram", "diagram_start"]


def diagram_start(gamma: float, r: float) -> tuple[float, float]:
    """A start (phase rad, w⁻ g/ω) for :func:`attractor_diagram` at (Γ, r).

    The period-1 bouncing orbit solved by Newton from its closed form (a guess:
    :func:`dynsys.orbits.closed_forms.period_n_orbit`) when it exists there as a
    genuine flight (the cascade's branch), else the first impact of the ball
    released at rest at phase 0.
    """
    from dynsys.orbits.closed_forms import period_n_orbit
    from dynsys.orbits.returnmap import ORBIT_TOL, _solve, mapper

    gamma = check_gamma("gamma", gamma)
    mp = mapper(None, None, Effects(restitution=r))
    if r > 0.0:
        cf = period_n_orbit(gamma, r, 1)
        if cf["exists"] and cf["genuine"]:
            orb = _solve(mp, gamma, (cf["phase"], cf["w_minus"]), 1, 1, ORBIT_TOL)
            if orb.converged:
                return orb.state
    res = mp.run(gamma, 1, 0, Start())
    if not res.ok:
        raise RuntimeError(res.message)
    return float(res.impacts.phase[0]), float(res.impacts.v_rel[0])


def attractor_diagram(params, gamma_r, start, *, transient: int = 300, keep: int = 120, engine=None,
                      with_phases: bool = False) -> list:
    """The attractor along a path in (Γ, r), followed: ``[(param, w⁻ array, letters)]``.

    Parameters
    ----------
    params : sequence of float
        The path parameter (Γ or r), in order.
    gamma_r : callable
        ``param -> (Γ, r)``.
    start : (float, float)
        Impact phase (rad) and w⁻ (g/ω) at the first parameter; each next
        parameter starts from the previous final state (restarted from ``start``
        if a step failed).
    transient, keep : int
        Steps dropped, then kept, per parameter.
    engine : str, optional
        Default: the kernel.
    with_phases : bool, default False
        Also return the kept impact phases (rad, in [0, 2π)) as a fourth item.

    Returns
    -------
    list of (float, numpy.ndarray, str) or (float, numpy.ndarray, str, numpy.ndarray)
        Kept landing velocities (g/ω) and step letters (``C`` marks chattering)
        (and phases).
    """
    from dynsys.orbits.returnmap import mapper

    keep = check_positive_int("keep", keep)
    transient = check_nonnegative_int("transient", transient)
    out = []
    ph, w = start
    maps = {}
    for p in params:
        gamma, r = gamma_r(p)
        mp = maps.get(r)
        if mp is None:
            mp = maps[r] = mapper(engine, None, Effects(restitution=r))
        ms = mp.steps(ph, w, gamma, transient + keep, jacobians=False)
        if not ms.ok or ms.n < transient + keep:
            out.append((float(p), np.zeros(0), "") + ((np.zeros(0),) if with_phases else ()))
            ph, w = start
            continue
        item = (float(p), ms.relative_velocity[transient:].copy(), ms.kind[transient:])
        out.append(item + ((ms.phase[transient:].copy(),) if with_phases else ()))
        ph, w = ms.end
    return out
