"""``dynsys orbit --gamma G [--json]``: the attracting periodic orbit at Γ and its case.

One JSON schema for every effect set (:meth:`dynsys.orbits.returnmap.PeriodicOrbit.to_dict`):
``gamma``, ``converged`` (bool), ``period`` (plate cycles, int or null),
``impacts_per_period``, ``pattern`` (``S`` sticks, ``I`` instantaneous, ``C``
chatters; a step that ends at rest last), ``case`` ("I".."IV" or "other"),
``reason``, ``phases`` (rad mod 2π), ``relative_velocities`` (V⁻ - u, g/ω),
``flight_times`` (rad), ``multipliers`` (floats, or [re, im] pairs when
complex), ``spectral_radius``, ``stable``, ``signature``, ``residual``,
``newton_iterations``, ``hops``, ``status``, ``message``, ``engine`` (the engine
whose numbers these are), ``effects``, ``parameters`` and ``units``.
"""

from __future__ import annotations

from dynsys._budget import call_stoppable
from dynsys._limits import MAX_ORBIT_TOL, check_orbit_search, check_orbit_tol, check_phase
from dynsys._validate import check_nonnegative_int, check_positive_int
from dynsys.orbits.returnmap import MAX_PERIOD, MAX_PERIOD_LIMIT, ORBIT_TOL, TRANSIENT
from dynsys.orbits.search import find_orbit

from . import DRAG_HELP, DRIVE_FLAGS, budget_from_args, count, drag_engine, drive_from_args, effects_from_args, exit_code

NAME = "orbit"
HELP = "find the attracting periodic orbit at one Γ, its Floquet multipliers and its case (I-IV or other)"


FLAGS = {**DRIVE_FLAGS, "max_period": "--max-period", "transient": "--transient", "tol": "--tol", "start": "--start-phase"}
FLAGS.update({"starts": "--starts", "resolution": "--starts"})
"""Python parameter -> flag, for error messages (dynsys.cli)."""

def add_arguments(p) -> None:
    p.add_argument("--gamma", type=float, required=True, help="dimensionless acceleration Γ = 4π²f²A/g (> 1)")
    p.add_argument("--max-period", type=count, default=None,
                   help=f"largest motion period searched, plate cycles (default {MAX_PERIOD}, doubled up to "
                        f"{MAX_PERIOD_LIMIT} while no orbit is found; an explicit value is kept)")
    p.add_argument("--transient", type=count, default=TRANSIENT,
                   help=f"impacts discarded before detection (default {TRANSIENT})")
    p.add_argument("--start-phase", type=float, default=0.0,
                   help="phase at which the ball starts at rest on the plate, rad (default 0)")
    p.add_argument("--tol", type=float, default=ORBIT_TOL, help=f"orbit residual tolerance, rad (default {ORBIT_TOL:g}; at most {MAX_ORBIT_TOL:g}, "
                        "coarser cannot certify an orbit)")
    p.add_argument("--engine", choices=["kernel", "heyoka"], default=None,
                   help="engine of the whole search: transient run, Newton refinement and multipliers "
                        "(default: the model picks, kernel for the paper's model, heyoka with --drag; kernel: the closed-form step; heyoka: the integrated flow)")
    p.add_argument("--frequency", type=float, default=None, help="driving frequency f, Hz (default 20; sets SI scales)")
    p.add_argument("--g", type=float, default=None, help="gravitational acceleration, m/s² (default 9.80665)")
    p.add_argument("--restitution", type=float, default=0.0,
                   help="ball-plate restitution r in [0, 1) (default 0: the paper); r > 0 rebounds, chatters show as C")
    p.add_argument("--drag", default=None, metavar="LAW:COEFF", help=DRAG_HELP)
    p.add_argument("--starts", type=int, default=None, metavar="N",
                   help="search from an N × N grid of take-off phase × velocity instead of one start: the orbit "
                        "with the largest basin, the others in \"census\" (dynsys attractors; kernel only)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    if args.starts is not None:
        return _run_starts(args)
    if args.max_period is not None:
        check_positive_int("--max-period", args.max_period)
    check_nonnegative_int("--transient", args.transient)
    check_orbit_tol("--tol", args.tol)
    check_phase("--start-phase", args.start_phase)
    budget = budget_from_args(args)
    drive = drive_from_args(args)
    effects = effects_from_args(args)
    engine = args.engine
    if effects.drag is not None:
        if engine not in (None, "heyoka"):
            from dynsys._validate import ParameterError

            raise ParameterError("--engine", engine, "has no drag (no closed form): use --engine heyoka")
        engine = drag_engine(effects, drive)
    # the detection run: transient + 2(max_period + 1) + a few impacts (find_orbit)
    from dynsys.engines.protocol import default_engine_name

    engine_name = args.engine or default_engine_name(effects)
    check_orbit_search(drive.gamma, max_period=args.max_period or MAX_PERIOD_LIMIT, transient=args.transient,
                       engine=engine_name, budget=budget, implicit=args.max_period is None, gamma_argument="--gamma",
                       period_argument="--max-period", transient_argument="--transient")
    # find_orbit does not poll a budget yet: it runs where --max-seconds can stop it (exit 3, nothing kept)
    orbit = call_stoppable(find_orbit, (drive.gamma,), budget, max_period=args.max_period, transient=args.transient,
                           tol=args.tol, start=args.start_phase, engine=engine,
                           effects=None if effects.is_paper else effects)
    d = orbit.to_dict(drive)
    d["parameters"] = {**drive.to_dict(), "max_period": args.max_period or MAX_PERIOD, "transient": args.transient,
                       "start_phase": args.start_phase, "tol": args.tol, "engine": orbit.engine,
                       "effects": effects.to_dict()}
    if args.json:
        from dynsys.cli import emit_json

        emit_json(d)
        return exit_code(orbit.status)
    print(f"# Γ = {drive.gamma:g}: {orbit.signature}, case {d['case']} ({d['reason']})")
    print(f"# status {orbit.status}: {orbit.message}")
    if orbit.converged:
        mult = ", ".join(f"{z:.12g}" for z in orbit.multipliers)
        print(f"# period {orbit.period} T, {len(orbit.impacts)} collision(s); multipliers [{mult}]; "
              f"residual {orbit.residual:.3g} rad")
        v = drive.velocity_scale_m_s * 100
        print(f"# velocities in g/ω = {v:.6g} cm/s; phases in rad")
        rec = orbit.impacts
        print(f"{'#':>3} {'cycle':>5} {'phase':>18} {'V- - u':>14} {'(cm/s)':>10} {'flight':>12} {'kind':>4}")
        for i in range(len(rec)):
            print(f"{i:3d} {rec.cycle[i]:5d} {rec.phase[i]:18.15f} {rec.v_rel[i]:14.10f} {rec.v_rel[i] * v:10.4f} "
                  f"{rec.flight_duration[i]:12.9f} {orbit.pattern[i]:>4}")
    return exit_code(orbit.status)


def _run_starts(args) -> int:
    """``--starts N``: the census of N × N starts (find_orbit(starts=N)); the same JSON schema."""
    from dynsys._validate import ParameterError

    given = [f for f, v in (("--start-phase", args.start_phase != 0.0), ("--engine", args.engine is not None),
                            ("--drag", args.drag is not None), ("--max-period", args.max_period is not None),
                            ("--transient", args.transient != TRANSIENT), ("--tol", args.tol != ORBIT_TOL)) if v]
    if given:
        raise ParameterError("--starts", args.starts, f"is a census on the kernel: drop {', '.join(given)}")
    check_positive_int("--starts", args.starts)
    drive = drive_from_args(args)
    effects = effects_from_args(args)
    orbit = find_orbit(drive.gamma, effects=None if effects.is_paper else effects, starts=args.starts)
    d = orbit.to_dict(drive)
    d["parameters"] = {**drive.to_dict(), "starts": args.starts, "engine": orbit.engine,
                       "effects": effects.to_dict()}
    if args.json:
        from dynsys.cli import emit_json

        emit_json(d)
    else:
        print(f"# Γ = {drive.gamma:g}: {orbit.signature} ({orbit.status}); {orbit.message}")
    return exit_code(orbit.status)
