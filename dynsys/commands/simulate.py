"""``dynsys simulate --gamma G [--impacts N] [--transient K] [--json] [--out FILE.json]``: impact records."""

from __future__ import annotations

from dynsys._limits import check_engine_gamma, check_run_length
from dynsys._validate import check_nonnegative_int, check_positive_int
from dynsys._vocabulary import add, record_file
from dynsys.engines.engine import EngineOptions, simulate

from . import DRIVE_FLAGS, drag_engine, drive_from_args, effects_from_args

PRINT_SECONDS_JSON = 2.5e-5
"""Seconds to print one impact record as JSON (measured: 1e5 records in 2.1 s); the run's
budget keeps this much per asked-for impact for the printing, up to 30 % of ``--max-seconds``."""

PRINT_SECONDS_TEXT = 1.0e-5
"""Seconds to print one impact record as a text row."""

NAME = "simulate"

FLAGS = {**DRIVE_FLAGS, "n_impacts": "--impacts", "transient": "--transient", "tol": "--integrator-tol"}
"""Python parameter -> flag, for error messages (dynsys.cli)."""


def add_arguments(p) -> None:
    add(p, "gamma", required=True)
    add(p, "impacts", default=20)
    add(p, "transient", default=0)
    add(p, "frequency", default=None, default_text="20")
    add(p, "g", default=None, default_text="9.80665")
    add(p, "engine", default="heyoka", note="heyoka: the hybrid ODE integrated with event detection; kernel: the "
        "closed-form impact step (exact parabolic flights, bracketed landing solve)")
    add(p, "integrator_tol", default=None, default_text="2.22e-16")
    add(p, "restitution", default=0.0, note="r > 0 runs on heyoka, chatters jump to their accumulation point "
        "(docs/restitution.md)")
    add(p, "drag", default=None)
    add(p, "figure", default=None, note="the impact record or trajectory (RunResult.plot)")
    add(p, "json")
    add(p, "out", type=record_file, note="the --json record, as a .json file")


def compute(args, budget):
    """The run of the command line (validated; runs within ``budget``, keeping time to print it)."""
    check_positive_int("--impacts", args.impacts)
    check_nonnegative_int("--transient", args.transient)
    drive = drive_from_args(args)
    check_engine_gamma("--gamma", drive.gamma, args.engine)  # per flight: the impacts are the user's choice
    # every impact is logged while running (the transient too); --json writes the recorded ones
    # again as text (about twice the records' bytes)
    total = args.impacts + args.transient
    arg, val = ("--transient", args.transient) if args.transient > args.impacts else ("--impacts", args.impacts)
    as_json = args.json or bool(getattr(args, "out", None))
    check_run_length(arg, val, engine=args.engine, impacts=total,
                     records=total + (2 * args.impacts if as_json else 0), budget=budget,
                     what="the run's log" + (" and its JSON text" if as_json else ""))
    opts = EngineOptions(tol=args.integrator_tol) if args.integrator_tol is not None else None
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
    out_s = args.impacts * (PRINT_SECONDS_JSON if as_json else PRINT_SECONDS_TEXT)
    return simulate(drive.gamma, n_impacts=args.impacts, transient=args.transient, engine=engine, options=opts,
                    max_seconds=budget.reserve(min(out_s, 0.3 * budget.max_seconds)))


def to_record(res, args, budget) -> dict:
    """The run's parameters, status, units and impact records."""
    drive = drive_from_args(args)
    d = res.to_dict()
    tol = EngineOptions().tol if args.integrator_tol is None else args.integrator_tol
    return {
        "parameters": {**drive.to_dict(), "impacts": args.impacts, "transient": args.transient,
                       "engine": res.engine, "tol": tol, "effects": effects_from_args(args).to_dict()},
        "status": d["status"],
        "message": d["message"],
        "bound_reached": res.bound_reached,
        "units": {"time": "rad (phase ωt)", "phase": "rad", "velocities": "g/ω",
                  "velocity_scale_m_s": drive.velocity_scale_m_s},
        "impacts": d["impacts"],
    }


def show(res, args) -> None:
    drive = drive_from_args(args)
    rec = res.impacts
    print(f"# Γ = {drive.gamma:g}, f = {drive.frequency_hz:g} Hz, g = {drive.g:g} m/s², "
          f"A = {drive.amplitude_m * 1e3:.6g} mm; engine {res.engine}; status {res.status.value}")
    if res.message:
        print(f"# {res.message}")
    print(f"# velocities in g/ω = {drive.velocity_scale_m_s * 100:.6g} cm/s; phases in rad")
    print(f"{'#':>5} {'cycle':>7} {'phase':>18} {'V-':>12} {'u':>12} {'V- - u':>12} {'sticks':>6} {'stick dur':>10}")
    for i in range(len(rec)):
        print(f"{i:5d} {rec.cycle[i]:7d} {rec.phase[i]:18.15f} {rec.v_ball[i]:12.6f} {rec.v_plate[i]:12.6f} "
              f"{rec.v_rel[i]:12.6f} {'yes' if rec.stuck[i] else 'no':>6} {rec.stick_duration[i]:10.6f}")
