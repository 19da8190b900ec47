"""``dynsys simulate --gamma G [--impacts N] [--transient K] [--json]``: impact records."""

from __future__ import annotations

from dynsys._limits import check_engine_gamma, check_run_length
from dynsys._validate import check_nonnegative_int, check_positive_int
from dynsys.engines.engine import EngineOptions, simulate
from . import DRAG_HELP, DRIVE_FLAGS, budget_from_args, count, drag_engine, drive_from_args, effects_from_args, exit_code



PRINT_SECONDS_JSON = 2.5e-5
"""Seconds to print one impact record as JSON (measured: 1e5 records in 2.1 s); the run's
budget keeps this much per asked-for impact for the printing, up to 30 % of ``--max-seconds``."""

PRINT_SECONDS_TEXT = 1.0e-5
"""Seconds to print one impact record as a text row."""

NAME = "simulate"
HELP = "integrate the hybrid system at one Γ and print its impact records"


FLAGS = {**DRIVE_FLAGS, "n_impacts": "--impacts", "transient": "--transient", "tol": "--tol"}
"""Python parameter -> flag, for error messages (dynsys.cli)."""

def add_arguments(p) -> None:
    p.add_argument("--gamma", type=float, required=True, help="dimensionless acceleration Γ = 4π²f²A/g (> 1)")
    p.add_argument("--impacts", type=count, default=20, help="impacts to record (default 20)")
    p.add_argument("--transient", type=count, default=0, help="impacts to discard first (default 0)")
    p.add_argument("--frequency", type=float, default=None, help="driving frequency f, Hz (default 20)")
    p.add_argument("--g", type=float, default=None, help="gravitational acceleration, m/s² (default 9.80665)")
    p.add_argument("--engine", choices=["heyoka", "kernel", "closed-form"], default="heyoka",
                   help="heyoka: the hybrid ODE integrated with event detection; kernel: the closed-form "
                        "impact step (exact parabolic flights, bracketed landing solve; 'closed-form' is its "
                        "former name) (default heyoka)")
    p.add_argument("--tol", type=float, default=None, help="heyoka tolerance (default 2.22e-16)")
    p.add_argument("--restitution", type=float, default=0.0,
                   help="ball-plate restitution r in [0, 1) (default 0: the paper); r > 0 runs on heyoka, "
                        "chatters jump to their accumulation point (docs/restitution.md)")
    p.add_argument("--drag", default=None, metavar="LAW:COEFF", help=DRAG_HELP)
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    check_positive_int("--impacts", args.impacts)
    check_nonnegative_int("--transient", args.transient)
    budget = budget_from_args(args)
    drive = drive_from_args(args)
    check_engine_gamma("--gamma", drive.gamma, args.engine)  # per flight: the impacts are the user's choice
    # every impact is logged while running (the transient too); --json writes the recorded ones
    # again as text (about twice the records' bytes)
    total = args.impacts + args.transient
    arg, val = ("--transient", args.transient) if args.transient > args.impacts else ("--impacts", args.impacts)
    check_run_length(arg, val, engine=args.engine, impacts=total,
                     records=total + (2 * args.impacts if args.json else 0), budget=budget,
                     what="the run's log" + (" and its JSON text" if args.json else ""))
    opts = EngineOptions(tol=args.tol) if args.tol is not None else None
    effects = effects_from_args(args)
    if not effects.is_paper:
        if args.engine != "heyoka":
            from dynsys._validate import ParameterError

            raise ParameterError("--engine", args.engine, "runs the paper's model only (r = 0, no drag): "
                                                          "use --engine heyoka for --restitution/--drag")
        engine = drag_engine(effects, drive, opts)
        opts = None
    else:
        engine = args.engine
    # printing is inside the budget too: the run ends early enough to print what it recorded
    out_s = args.impacts * (PRINT_SECONDS_JSON if args.json else PRINT_SECONDS_TEXT)
    res = simulate(drive.gamma, n_impacts=args.impacts, transient=args.transient, engine=engine, options=opts,
                   max_seconds=budget.reserve(min(out_s, 0.3 * budget.max_seconds)))
    rec = res.impacts
    if args.json:
        from dynsys.cli import emit_json

        d = res.to_dict()
        emit_json(
            {
                "parameters": {**drive.to_dict(), "impacts": args.impacts, "transient": args.transient,
                               "engine": res.engine, "tol": (opts or EngineOptions()).tol if args.tol is None else args.tol,
                               "effects": effects.to_dict()},
                "status": d["status"],
                "message": d["message"],
                "bound_reached": res.bound_reached,
                "units": {"time": "rad (phase ωt)", "phase": "rad", "velocities": "g/ω",
                          "velocity_scale_m_s": drive.velocity_scale_m_s},
                "impacts": d["impacts"],
            }
        )
    else:
        print(f"# Γ = {drive.gamma:g}, f = {drive.frequency_hz:g} Hz, g = {drive.g:g} m/s², "
              f"A = {drive.amplitude_m * 1e3:.6g} mm; engine {res.engine}; status {res.status.value}")
        if res.message:
            print(f"# {res.message}")
        print(f"# velocities in g/ω = {drive.velocity_scale_m_s * 100:.6g} cm/s; phases in rad")
        print(f"{'#':>5} {'cycle':>7} {'phase':>18} {'V-':>12} {'u':>12} {'V- - u':>12} {'sticks':>6} {'stick dur':>10}")
        for i in range(len(rec)):
            print(f"{i:5d} {rec.cycle[i]:7d} {rec.phase[i]:18.15f} {rec.v_ball[i]:12.6f} {rec.v_plate[i]:12.6f} "
                  f"{rec.v_rel[i]:12.6f} {'yes' if rec.stuck[i] else 'no':>6} {rec.stick_duration[i]:10.6f}")
    return exit_code(res.status)
