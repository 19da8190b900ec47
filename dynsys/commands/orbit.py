"""``dynsys orbit --gamma G [--json]``: the attracting periodic orbit at Γ and its case.

JSON keys: ``gamma``, ``converged`` (bool), ``period`` (plate cycles, int or
null), ``impacts_per_period``, ``pattern`` (``S`` sticks, ``I`` instantaneous;
a sticking collision last), ``case`` ("I".."IV" or "other"), ``phases`` (rad
mod 2π), ``relative_velocities`` (V⁻ - u, g/ω), ``multipliers`` (floats, or
[re, im] pairs when complex), plus ``signature``, ``residual`` (rad),
``status``, ``message``, ``reason`` (of the classification), ``flight_times``
(rad), ``parameters`` and ``units``.
"""

from __future__ import annotations

import math

from dynsys._limits import check_engine_gamma, check_phase
from dynsys._validate import check_nonnegative_int, check_positive, check_positive_int
from dynsys.orbits.classification import classify
from dynsys.config.params import Drive
from dynsys.orbits.returnmap import MAX_PERIOD, ORBIT_TOL, TRANSIENT, find_orbit

from . import DRIVE_FLAGS, drive_from_args

NAME = "orbit"
HELP = "find the attracting periodic orbit at one Γ, its Floquet multipliers and its case (I-IV or other)"


FLAGS = {**DRIVE_FLAGS, "max_period": "--max-period", "transient": "--transient", "tol": "--tol", "start": "--start-phase"}
"""Python parameter -> flag, for error messages (dynsys.cli)."""

def add_arguments(p) -> None:
    p.add_argument("--gamma", type=float, required=True, help="dimensionless acceleration Γ = 4π²f²A/g (> 1)")
    p.add_argument("--max-period", type=int, default=MAX_PERIOD,
                   help=f"largest motion period searched, plate cycles (default {MAX_PERIOD})")
    p.add_argument("--transient", type=int, default=TRANSIENT,
                   help=f"impacts discarded before detection (default {TRANSIENT})")
    p.add_argument("--start-phase", type=float, default=0.0,
                   help="phase at which the ball starts at rest on the plate, rad (default 0)")
    p.add_argument("--tol", type=float, default=ORBIT_TOL, help=f"orbit residual tolerance, rad (default {ORBIT_TOL:g})")
    p.add_argument("--engine", choices=["heyoka", "closed-form"], default="heyoka",
                   help="engine of the transient run (default heyoka; refinement is closed-form)")
    p.add_argument("--frequency", type=float, default=None, help="driving frequency f, Hz (default 20; sets SI scales)")
    p.add_argument("--g", type=float, default=None, help="gravitational acceleration, m/s² (default 9.80665)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _multiplier_json(z: complex):
    # a float when real to rounding, else an [re, im] pair
    if abs(z.imag) <= 1e-14 * max(1.0, abs(z)):
        return float(z.real) + 0.0
    return [float(z.real), float(z.imag)]


def orbit_to_dict(orbit, drive: Drive | None = None) -> dict:
    """The JSON object of ``dynsys orbit`` for a :class:`~dynsys.orbits.returnmap.PeriodicOrbit`."""
    cls = classify(orbit)
    rec = orbit.impacts
    units = {"phases": "rad (plate phase ωt mod 2π)", "relative_velocities": "g/ω",
             "flight_times": "rad", "residual": "rad", "period": "plate cycles T"}
    if drive is not None:
        units["velocity_scale_m_s"] = drive.velocity_scale_m_s
        units["time_scale_s"] = 1.0 / drive.omega
    return {
        "gamma": orbit.gamma,
        "converged": bool(orbit.converged),
        "period": orbit.period if orbit.converged else None,
        "impacts_per_period": len(rec) if orbit.converged else None,
        "pattern": orbit.pattern if orbit.converged else None,
        "case": cls.case,
        "phases": rec.phase.tolist(),
        "relative_velocities": rec.v_rel.tolist(),
        "multipliers": [_multiplier_json(complex(z)) for z in orbit.multipliers],
        "signature": orbit.signature,
        "residual": orbit.residual if math.isfinite(orbit.residual) else None,
        "status": orbit.status,
        "message": orbit.message,
        "reason": cls.reason,
        "flight_times": rec.flight_duration.tolist(),
        "units": units,
    }


def run(args) -> int:
    check_positive_int("--max-period", args.max_period)
    check_nonnegative_int("--transient", args.transient)
    check_positive("--tol", args.tol)
    check_phase("--start-phase", args.start_phase)
    drive = drive_from_args(args)
    # the detection run: transient + 2(max_period + 1) + a few impacts (find_orbit)
    check_engine_gamma("--gamma", drive.gamma, args.engine, args.transient + 2 * (args.max_period + 1) + 8,
                       impacts_argument="--transient")
    orbit = find_orbit(drive.gamma, max_period=args.max_period, transient=args.transient, tol=args.tol,
                       start=args.start_phase, engine=args.engine)
    d = orbit_to_dict(orbit, drive)
    d["parameters"] = {**drive.to_dict(), "max_period": args.max_period, "transient": args.transient,
                       "start_phase": args.start_phase, "tol": args.tol, "engine": args.engine}
    if args.json:
        from dynsys.cli import emit_json

        emit_json(d)
        return 0 if orbit.converged else 1
    print(f"# Γ = {drive.gamma:g}: {orbit.signature}, case {d['case']} ({d['reason']})")
    print(f"# status {orbit.status}: {orbit.message}")
    if orbit.converged:
        mult = ", ".join(f"{z.real:.12g}" if abs(z.imag) < 1e-14 else f"{z.real:.12g}{z.imag:+.12g}j"
                         for z in orbit.multipliers)
        print(f"# period {orbit.period} T, {len(orbit.impacts)} collision(s); multipliers [{mult}]; "
              f"residual {orbit.residual:.3g} rad")
        v = drive.velocity_scale_m_s * 100
        print(f"# velocities in g/ω = {v:.6g} cm/s; phases in rad")
        rec = orbit.impacts
        print(f"{'#':>3} {'cycle':>5} {'phase':>18} {'V- - u':>14} {'(cm/s)':>10} {'flight':>12} {'sticks':>6}")
        for i in range(len(rec)):
            print(f"{i:3d} {rec.cycle[i]:5d} {rec.phase[i]:18.15f} {rec.v_rel[i]:14.10f} {rec.v_rel[i] * v:10.4f} "
                  f"{rec.flight_duration[i]:12.9f} {'yes' if rec.stuck[i] else 'no':>6}")
    return 0 if orbit.converged else 1
