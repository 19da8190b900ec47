"""One sphere on the wiggling plate against the single ball (issue 20's validation).

A single LAMMPS sphere started at rest on the plate at the drive's start (plate phase
τ = −π/2) is compared with dynsys' ball from the same start: its landings (contact
onsets after a free flight longer than :data:`MAIN_FLIGHT_RAD`) and the take-offs that
start those flights, against the ball's, event for event.  The ball has the sphere's restitution as LAMMPS
realises it (measured from the sphere's own rebounds, ``e_eff``; the nominal e of
``coeff_restitution`` is also reported): the kernel engine's one impact map (with its
chatter rule for r > 0, every exact hop an impact).  What is left is the
effect of the finite contact duration t_c: the phase differences should be O(ω t_c) and
shrink with t_c (``docs/layer-3d.md``, ``tests/test_layer_lammps.py``).
"""

from __future__ import annotations

import math

import numpy as np

from dynsys.layer.lammps.measure import plate_collisions
from dynsys.layer.lammps.runner import run_layer
from dynsys.layer.lammps.spec import LayerSpec
from dynsys.model.records import Start

__all__ = ["MIN_FLIGHT_RAD", "MAIN_FLIGHT_RAD", "sphere_vs_ball", "ball_events"]

MIN_FLIGHT_RAD: float = 0.05
"""Shortest free flight (rad) that separates two contacts (shorter hops of a chatter merge into one
soft contact)."""

MAIN_FLIGHT_RAD: float = 1.0
"""Flights longer than this (rad) are the main flights whose landings and take-offs are compared."""


def ball_events(gamma: float, r: float, n_cycles: int) -> tuple[np.ndarray, np.ndarray]:
    """(landings, take-offs) of the ball from rest on the plate at τ = 3π/2 (= −π/2 + 2π): the
    absolute phases τ of the impacts ending a flight longer than :data:`MAIN_FLIGHT_RAD`, and of
    the departures starting one."""
    from dynsys.config.effects import Effects
    from dynsys.engines.engine import simulate

    start = Start(phase=1.5 * math.pi)
    # the kernel engine's one map: with r > 0 every exact hop of a chatter is an impact, and each
    # impact's take-off time is its departure (at once after a rebound, at tau_s after a stick)
    res = simulate(gamma, n_impacts=(4 if r == 0.0 else 60) * n_cycles, engine="kernel", start=start,
                   max_cycles=n_cycles + 3, effects=Effects(restitution=r))
    t = res.impacts.time
    off = np.r_[1.5 * math.pi, res.impacts.takeoff_time]
    land, toff = [], []
    for ti in t:
        prev = off[off < ti]
        if prev.size and ti - prev[-1] > MAIN_FLIGHT_RAD:
            land.append(ti)
            toff.append(prev[-1])
    return np.asarray(land), np.asarray(toff)


def sphere_vs_ball(gamma: float, *, contact_time_s: float, restitution: float = 0.1, cycles: int = 8,
                   contact: str = "hertz", samples_per_cycle: int = 400, launcher: str = "auto") -> dict:
    """Run one sphere at Γ and compare its landings and take-offs with the ball's (module docstring).

    Returns a dict: ``contact_time_s`` (mean measured duration of the landings' contacts that end
    in a rebound), ``omega_tc`` (ω × it, rad), ``e_nominal``, ``e_eff`` (mean −w⁺/w⁻ of those
    contacts), ``landing_error_max``, ``takeoff_error_max`` (rad, over the matched events),
    ``n_compared``, the phase lists, and the run's energy balance (max relative residual).
    """
    from dynsys.layer.lammps.measure import energy_balance

    spec = LayerSpec(n_grains=1, restitution=restitution, friction=0.0, depth=1.0 / 9.0, contact=contact,
                     contact_time_s=contact_time_s)
    run = run_layer(gamma, spec, cycles=cycles, transient=0, samples_per_cycle=samples_per_cycle,
                    checkpoint_every=cycles, settle_s=0.02, launcher=launcher)
    if not run.ok:
        raise RuntimeError(f"the LAMMPS run failed: {run.message}")
    col = plate_collisions(run)
    w = run.drive.omega
    clock = lambda t: w * np.asarray(t) + 1.5 * math.pi  # noqa: E731  (absolute phase, the ball's clock)
    on, end = clock(col.onset), clock(col.end)
    prev_end = np.r_[1.5 * math.pi, end[:-1]]
    next_on = np.r_[on[1:], np.inf]
    main = on - prev_end > MAIN_FLIGHT_RAD
    rebound = main & (next_on - end > MIN_FLIGHT_RAD) & (next_on - end < MAIN_FLIGHT_RAD)
    durations = (col.end - col.onset)[rebound]
    e_eff = float(np.mean(-col.v_rel_after[rebound] / col.v_rel[rebound])) if rebound.any() else 0.0
    bl, bo = ball_events(gamma, e_eff if restitution > 0 else 0.0, cycles)
    horizon = 1.5 * math.pi + 2 * math.pi * cycles - 0.5
    ll, lo = on[main], prev_end[main]
    ll, lo = ll[ll < horizon], lo[ll < horizon]
    n = min(ll.size, bl.size)
    el, eo = ll[:n] - bl[:n], lo[:n] - bo[:n]
    bal = energy_balance(run, measured_only=False)
    return {"gamma": gamma, "contact": contact, "contact_time_nominal_s": contact_time_s,
            "contact_time_s": float(np.mean(durations)) if durations.size else math.nan,
            "omega_tc": float(w * np.mean(durations)) if durations.size else math.nan,
            "e_nominal": restitution, "e_eff": e_eff,
            "landing_error_max": float(np.max(np.abs(el))) if n else math.nan,
            "takeoff_error_max": float(np.max(np.abs(eo[1:]))) if n > 1 else math.nan,
            "n_compared": int(n), "sphere_landings": ll[:n].tolist(), "ball_landings": bl[:n].tolist(),
            "sphere_takeoffs": lo[:n].tolist(), "ball_takeoffs": bo[:n].tolist(),
            "balance_max_rel": float(np.max(bal.relative)), "steps_per_cycle": run.steps_per_cycle}
