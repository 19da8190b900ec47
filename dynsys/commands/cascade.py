"""``dynsys cascade [--band N] [--restitution R] [--json]``: located bifurcation points.

r = 0 (the paper's ball): the points of band N of the motion from rest.  r > 0:
the period-doubling cascade of the orbit with one impact per N cycles, by
continuation and branch switching, with Feigenbaum δ estimates.  One table
schema for both (:meth:`dynsys.orbits.bifurcation.CascadeTable.to_dict`).
"""

from __future__ import annotations

from dynsys._validate import check_positive, check_positive_int
from dynsys.orbits.bifurcation import GRID_STEP, MAX_BAND, cascade

from . import DRAG_HELP, budget_from_args, drag_engine, effects_from_args, exit_code

FLAGS = {"band": "--band", "grid_step": "--grid-step"}
"""Python parameter -> flag, for error messages (dynsys.cli)."""

NAME = "cascade"
HELP = ("bifurcation cascade: band N of the motion from rest (r = 0, Γ*_{N-1} < Γ <= Γ*_N), or with --restitution R "
        "the period-doubling cascade of the period-N orbit (default N = 1)")


def add_arguments(p) -> None:
    p.add_argument("--band", type=int, default=1,
                   help=f"band number, 1..{MAX_BAND} for r = 0; with --restitution: cycles per impact of the "
                        "first orbit (default 1)")
    p.add_argument("--grid-step", type=float, default=GRID_STEP,
                   help=f"Γ step of the bracketing scan (default {GRID_STEP:g})")
    p.add_argument("--restitution", type=float, default=0.0,
                   help="ball-plate restitution r in [0, 1) (default 0); r > 0: the period-doubling cascade of the "
                        "period-N orbit by continuation, to period 64")
    p.add_argument("--engine", choices=["kernel", "heyoka"], default=None,
                   help="engine of every map step and orbit solve (default: the model picks, kernel for the paper's model, heyoka with --drag; kernel: the closed-form step; "
                        "heyoka: the integrated flow, much slower)")
    p.add_argument("--drag", default=None, metavar="LAW:COEFF", help=DRAG_HELP + "; the scan runs on heyoka")
    p.add_argument("--frequency", type=float, default=None, help="driving frequency f, Hz (default 20; converts --drag)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    effects = effects_from_args(args)
    engine = args.engine
    if effects.drag is not None:
        from dynsys._validate import ParameterError
        from dynsys.config.params import Drive

        if engine not in (None, "heyoka"):
            raise ParameterError("--engine", engine, "has no drag (no closed form): use --engine heyoka")
        kw = {} if args.frequency is None else {"frequency_hz": args.frequency}
        engine = drag_engine(effects, Drive(gamma=2.0, **kw))  # Γ unused: only f and g convert the drag
    check_positive_int("--band", args.band)
    check_positive("--grid-step", args.grid_step)
    # cascade() polls the budget between its probes and shares it with its branches (what it located is kept)
    table = cascade(args.band, grid_step=args.grid_step, engine=engine, effects=None if effects.is_paper else effects,
                    max_seconds=budget_from_args(args))
    if args.json:
        from dynsys.cli import emit_json

        d = table.to_dict()
        d["effects"] = effects.to_dict()
        emit_json(d)
    else:
        lo, hi = table.gamma_range
        eff = "" if effects.is_paper else f"; effects {effects.to_dict()}"
        print(f"# band {table.band}: Γ in ({lo:.13f}, {hi:.13f}]; status {table.status}; "
              f"scan step {table.grid_step:g}; engine {table.engine}{eff}; {table.elapsed_s:.1f} s")
        if table.message:
            print(f"# {table.message}")
        print(f"{'Γ':>18}  {'kind':<18} {'before':<16} {'after':<16} note")
        for p in table.points:
            g = f"{p.gamma:18.13f}" if p.located else f"{p.gamma:11.6f} (est.)"
            print(f"{g}  {p.kind:<18} {p.before:<16} {p.after:<16} {p.detail}")
        for b in table.branches:
            print(f"# branch {b.signature}: Γ in [{b.range[0]:.10f}, {b.range[1]:.10f}], {len(b)} points, end {b.end}")
        if table.delta:
            print("# Feigenbaum δ estimates: " + ", ".join(
                f"{d['delta']:.6f} (flips {', '.join(f'{x:.10f}' for x in d['flips'])})" for d in table.delta))
    return exit_code(table.status)
