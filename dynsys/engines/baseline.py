"""The scipy baseline: the same hybrid system with ``solve_ivp``, events and restarts.

Benchmarks and the work-precision study measure dynsys against this one
implementation, so that "scipy" means the same thing everywhere.  It integrates
the same gap equations as :class:`dynsys.engines.heyoka.HeyokaEngine` (``h' = w``,
``w' = Γ sin τ - 1`` in the factored form of
:func:`dynsys.model.hybrid.excess_acceleration`), one ``solve_ivp`` call per flight with
a terminal downward event ``h = 0`` that is masked (the constant 1) until the
take-off window ends, exactly as the engine masks it by mode; the same impact
law (:func:`dynsys.engines.engine.inelastic_impact`); the time reduced mod 2π at every
departure.  A stuck ball jumps to the next take-off instant analytically (the
engine finds it by an event), which favours scipy slightly.  Each flight is
bounded by the closed-form maximum flight time, and a flight without an impact
raises :class:`ScipyFailure` rather than returning a wrong sequence.

Units: phases in rad, time in rad of plate phase.
"""

from __future__ import annotations

import math

import numpy as np

from dynsys._validate import check_gamma, check_positive, check_positive_int
from dynsys.step.flight import Flight
from dynsys.model.hybrid import TWO_PI, excess_acceleration, next_takeoff_split, reduce_phase, takeoff_phase
from dynsys.step.impact import impact_law_for

__all__ = ["ScipyFailure", "scipy_impacts", "SCIPY_DEFAULT_METHOD"]

SCIPY_DEFAULT_METHOD = "DOP853"
"""The explicit Runge-Kutta method users reach for at tight tolerances."""


class ScipyFailure(RuntimeError):
    """``solve_ivp`` found no impact in a flight (or failed)."""


def scipy_impacts(
    gamma: float,
    n_impacts: int,
    *,
    method: str = SCIPY_DEFAULT_METHOD,
    rtol: float = 1e-10,
    atol: float | None = None,
    impact_law=None,
) -> tuple[np.ndarray, np.ndarray]:
    """Impacts from rest at phase 0 (as ``dynsys.Start()``) with ``solve_ivp``.

    Parameters
    ----------
    gamma : float
        Γ > 1.
    n_impacts : int
        Number of impacts (>= 1).
    method : str, default :data:`SCIPY_DEFAULT_METHOD`
        Any ``solve_ivp`` method ("RK45", "DOP853", "Radau", "LSODA", ...).
    rtol : float, default 1e-10
    atol : float, optional
        Defaults to ``rtol``.
    impact_law : ImpactLaw, optional
        The impact law (default: the paper's inelastic impact; r = 0 only here).

    Returns
    -------
    cycles : ndarray of int64
        Plate cycle of each impact.
    phases : ndarray of float
        Impact phase mod 2π, rad.
    """
    from scipy.integrate import solve_ivp

    gamma = check_gamma("gamma", gamma)
    n_impacts = check_positive_int("n_impacts", n_impacts)
    rtol = check_positive("rtol", rtol)
    atol = rtol if atol is None else check_positive("atol", atol)
    tau_s = takeoff_phase(gamma)
    tau_e = math.pi - tau_s

    def rhs(t, y):
        return (y[1], excess_acceleration(t, gamma, tau_s))

    cycles, phases = [], []
    offset, t = 0, 0.0
    law = impact_law_for(impact_law)
    if law.restitution:
        raise ValueError("the scipy baseline integrates the completely inelastic ball (r = 0) only")
    stuck = not law.departs(0.0, gamma, tau_s)
    for _ in range(n_impacts):
        if stuck:
            k, t = next_takeoff_split(t, gamma, tau_s)
            offset += k
        # the window end after this departure: the impact event is masked until then
        t_end_window = tau_e + TWO_PI * math.floor((t - tau_e) / TWO_PI + 1.0)

        def impact(tt, y, _te=t_end_window):
            return y[0] if tt >= _te else 1.0

        impact.terminal = True
        impact.direction = -1
        smax = Flight(gamma, t).max_duration() * 1.01 + 1.0
        sol = solve_ivp(rhs, (t, t + smax), [0.0, 0.0], method=method, rtol=rtol, atol=atol, events=impact)
        if sol.status != 1 or len(sol.t_events[0]) == 0:
            raise ScipyFailure(f"{method} rtol={rtol:g}: no impact found at Γ={gamma}: {sol.message}")
        k, ph = reduce_phase(float(sol.t_events[0][0]))
        offset += k
        cycles.append(offset)
        phases.append(ph)
        t = ph
        stuck = not law.departs(ph, gamma, tau_s)
    return np.array(cycles, dtype=np.int64), np.array(phases)
