"""The r > 0 branch of ``dynsys orbit`` and ``dynsys cascade`` (``--restitution R``).

Not a command of its own: :mod:`dynsys.commands.orbit` and
:mod:`dynsys.commands.cascade` dispatch here when R > 0.  JSON keys of the
orbit are those of r = 0 (see :func:`orbit_to_dict`);
the cascade gives ``points`` (``gamma``, ``kind``, ``before``, ``after`` in
plate cycles, ``uncertainty``) and ``delta`` (Feigenbaum estimates).
"""

from __future__ import annotations

import math

from dynsys.model.records import Status, multiplier_json
from dynsys.orbits.returnmap import MAX_PERIOD
from dynsys.orbits.restitution import cascade_r, find_orbit_r


def orbit_to_dict(orbit) -> dict:
    """The JSON object of ``dynsys orbit --restitution R`` (the keys of r = 0, plus ``restitution``, ``chatters``)."""
    conv = orbit.converged
    reason = ("Cases I-IV are defined for the paper's r = 0 ball" if conv
              else f"no periodic orbit: {orbit.message or orbit.status}")
    return {
        "gamma": orbit.gamma, "restitution": orbit.restitution, "converged": bool(conv),
        "period": orbit.period if conv else None,
        "impacts_per_period": len(orbit.pattern) if conv else None,
        "pattern": orbit.pattern if conv else None, "case": "other", "chatters": orbit.chatters,
        "phases": orbit.phases.tolist(), "relative_velocities": orbit.relative_velocities.tolist(),
        "multipliers": [multiplier_json(z) for z in orbit.multipliers],
        "signature": orbit.signature,
        "residual": orbit.residual if math.isfinite(orbit.residual) else None,
        "status": orbit.status, "message": orbit.message, "reason": reason,
        "flight_times": orbit.flight_times.tolist(),
        "units": {"phases": "rad (plate phase ωt mod 2π)", "relative_velocities": "g/ω", "flight_times": "rad",
                  "residual": "rad (velocity part relative above 1 g/ω)", "period": "plate cycles T"},
    }


def _restitution_flag(value) -> float:
    """``--restitution`` validated by the one rule of :class:`dynsys.config.effects.Effects`, named as the flag."""
    from dynsys._validate import ParameterError
    from dynsys.config.effects import Effects

    try:
        return Effects(restitution=value).restitution
    except ParameterError as exc:
        raise ParameterError("--restitution", value, exc.reason) from None


def run_orbit_command(args, drive) -> int:
    """``dynsys orbit --gamma G --restitution R`` (R > 0)."""
    from dynsys.model.records import Start

    _restitution_flag(args.restitution)
    orbit = find_orbit_r(drive.gamma, args.restitution, max_period=args.max_period or MAX_PERIOD, transient=args.transient,
                         start=Start(phase=args.start_phase))
    d = orbit_to_dict(orbit)
    d["units"]["velocity_scale_m_s"] = drive.velocity_scale_m_s
    d["units"]["time_scale_s"] = 1.0 / drive.omega
    d["parameters"] = {**drive.to_dict(), "restitution": args.restitution, "max_period": args.max_period or MAX_PERIOD,
                       "transient": args.transient, "start_phase": args.start_phase, "engine": "kernel"}
    # the r > 0 map steps the kernel's closed-form flight (dynsys.step.flight) with the chatter rule
    d["engine"] = "kernel"
    d["effects"] = {"restitution": args.restitution, "drag": None}
    if args.json:
        from dynsys.cli import emit_json

        emit_json(d)
        return 0 if orbit.converged else 1
    print(f"# Γ = {drive.gamma:g}, r = {args.restitution:g}: {orbit.signature}")
    print(f"# status {orbit.status}: {orbit.message}")
    if orbit.converged:
        print(f"# period {orbit.period} T, {len(orbit.pattern)} step(s); multipliers {d['multipliers']} "
              f"(a float, or [re, im]); residual {orbit.residual:.3g}")
        print(f"{'#':>3} {'cycle':>5} {'phase':>18} {'w-':>14} {'flight':>12} kind")
        for i, k in enumerate(orbit.pattern):
            print(f"{i:3d} {orbit.cycles[i]:5d} {orbit.phases[i]:18.15f} {orbit.relative_velocities[i]:14.10f} "
                  f"{orbit.flight_times[i]:12.9f} {k}")
    return 0 if orbit.converged else 1


def run_cascade_command(args) -> int:
    """``dynsys cascade --restitution R`` (R > 0): the period-1 orbit's cascade to period 64."""
    _restitution_flag(args.restitution)
    table = cascade_r(args.restitution)
    if args.json:
        from dynsys.cli import emit_json

        d = table.to_dict()
        d["engine"] = "kernel"
        d["effects"] = {"restitution": args.restitution, "drag": None}
        emit_json(d)
    else:
        print(f"# r = {table.restitution:g}: status {table.status}; {table.elapsed_s:.1f} s")
        if table.message:
            print(f"# {table.message}")
        print(f"{'Γ':>18}  {'kind':<16} {'before':>6} {'after':>6}  uncertainty")
        for p in table.points:
            print(f"{p.gamma:18.14f}  {p.kind:<16} {str(p.before):>6} {str(p.after):>6}  {p.uncertainty:.1e}")
        print("# Feigenbaum δ estimates: " + ", ".join(f"{d:.6f}" for d in table.delta))
    return 0 if table.status == Status.COMPLETED else 1
