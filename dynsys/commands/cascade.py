"""``dynsys cascade --band N [--json]``: the located bifurcation points of band N."""

from __future__ import annotations

import math

from dynsys._validate import check_positive, check_positive_int
from dynsys.orbits.bifurcation import GRID_STEP, MAX_BAND, cascade

from dynsys._budget import call_stoppable

from . import DRAG_HELP, budget_from_args, drag_engine, effects_from_args, exit_code

FLAGS = {"band": "--band", "grid_step": "--grid-step"}
"""Python parameter -> flag, for error messages (dynsys.cli)."""

NAME = "cascade"
HELP = "bifurcation cascade of the motion from rest in band N (Γ*_{N-1} < Γ <= Γ*_N)"


def add_arguments(p) -> None:
    p.add_argument("--band", type=int, default=None,
                   help=f"band number, 1..{MAX_BAND} (required with r = 0; with --restitution R > 0 the period-1 "
                        "cascade is computed instead)")
    p.add_argument("--grid-step", type=float, default=GRID_STEP,
                   help=f"Γ step of the bracketing scan (default {GRID_STEP:g})")
    p.add_argument("--restitution", type=float, default=0.0,
                   help="ball-plate restitution r in (0, 1): the period-1 orbit's period-doubling cascade "
                        "(dynsys.orbits.restitution; --band is for r = 0)")
    p.add_argument("--engine", choices=["kernel", "heyoka"], default=None,
                   help="engine of every map step and orbit solve (default: the model picks, kernel for the paper's model, heyoka with --drag; kernel: the closed-form step; "
                        "heyoka: the integrated flow, much slower)")
    p.add_argument("--drag", default=None, metavar="LAW:COEFF", help=DRAG_HELP + "; the scan runs on heyoka")
    p.add_argument("--frequency", type=float, default=None, help="driving frequency f, Hz (default 20; converts --drag)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    effects = effects_from_args(args)
    if effects.restitution > 0.0:
        if effects.drag is not None:
            from dynsys._validate import ParameterError

            raise ParameterError("--drag", args.drag, "with --restitution > 0 has no engine yet (docs/drag.md)")
        from dynsys.commands._restitution import run_cascade_command

        return run_cascade_command(args)
    engine = args.engine
    if effects.drag is not None:
        from dynsys._validate import ParameterError
        from dynsys.config.params import Drive

        if engine not in (None, "heyoka"):
            raise ParameterError("--engine", engine, "has no drag (no closed form): use --engine heyoka")
        kw = {} if args.frequency is None else {"frequency_hz": args.frequency}
        engine = drag_engine(effects, Drive(gamma=2.0, **kw))  # Γ unused: only f and g convert the drag
    if args.band is None:
        from dynsys._validate import ParameterError

        raise ParameterError("--band", None, "is required (or give --restitution R > 0)")
    check_positive_int("--band", args.band)
    check_positive("--grid-step", args.grid_step)
    if not math.isfinite(1.0 / args.grid_step):  # a subnormal step: its point count is not a number
        from dynsys._validate import ParameterError

        raise ParameterError("--grid-step", args.grid_step, "too small: 1/step overflows a double")
    # cascade() does not poll a budget yet: it runs where --max-seconds can stop it (exit 3, nothing kept)
    table = call_stoppable(cascade, (args.band,), budget_from_args(args), grid_step=args.grid_step, engine=engine)
    if args.json:
        from dynsys.cli import emit_json

        d = table.to_dict()
        d["effects"] = effects.to_dict()
        emit_json(d)
    else:
        lo, hi = table.gamma_range
        print(f"# band {table.band}: Γ in ({lo:.13f}, {hi:.13f}]; status {table.status}; "
              f"scan step {table.grid_step:g}; engine {table.engine}; {table.elapsed_s:.1f} s")
        if table.message:
            print(f"# {table.message}")
        print(f"{'Γ':>18}  {'kind':<18} {'before':<16} {'after':<16} note")
        for p in table.points:
            g = f"{p.gamma:18.13f}" if p.located else f"{p.gamma:11.6f} (est.)"
            print(f"{g}  {p.kind:<18} {p.before:<16} {p.after:<16} {p.detail}")
    return exit_code(table.status)
