"""``dynsys chart [--restitution LO HI] [--max-period N] [--json] [--figure FILE]``: the (Γ, r) chart.

The fold locus of the period-1 orbit and the flip loci of the period-1, 2, 4, ...
orbits continued in (Γ, r) with both parameters free
(:func:`dynsys.orbits.loci.continue_locus`), the chattering and grazing boundaries
located at a grid of r, and the cascade's accumulation estimated from the loci
(:func:`dynsys.explore.chart.chart`).  JSON: :meth:`dynsys.explore.chart.Chart.to_dict`.
"""

from __future__ import annotations

from dynsys._io import check_output_file
from dynsys._validate import check_positive_int

from . import budget_from_args, exit_code

NAME = "chart"
HELP = "the (Γ, r) chart: fold and flip loci by two-parameter continuation, chattering and grazing boundaries"

FLAGS = {"restitution": "--restitution", "max_period": "--max-period", "boundary_points": "--boundary-points",
         "seed_restitution": "--seed-restitution", "max_seconds": "--max-seconds", "workers": "--workers"}
"""Python parameter -> flag, for error messages (dynsys.cli)."""


def add_arguments(p) -> None:
    from dynsys.explore.chart import CHART_BOUNDARY_POINTS, CHART_MAX_PERIOD, CHART_SEED_RESTITUTION

    p.add_argument("--restitution", type=float, nargs=2, default=(0.01, 0.95), metavar=("LO", "HI"),
                   help="the r range (default 0.01 0.95)")
    p.add_argument("--max-period", type=int, default=CHART_MAX_PERIOD,
                   help=f"flip loci of the orbits of periods 1, 2, 4, ... up to this (default {CHART_MAX_PERIOD})")
    p.add_argument("--boundary-points", type=int, default=CHART_BOUNDARY_POINTS,
                   help=f"r values at which the boundaries are located (default {CHART_BOUNDARY_POINTS})")
    p.add_argument("--seed-restitution", type=float, default=CHART_SEED_RESTITUTION,
                   help=f"r of the cascade that starts the loci (default {CHART_SEED_RESTITUTION})")
    p.add_argument("--workers", type=int, default=None, help="processes of the local pool (default: all cores)")
    p.add_argument("--figure", default=None, metavar="FILE", help="draw the chart (PNG) here")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    from dynsys.explore.chart import chart

    workers = None if args.workers is None else check_positive_int("--workers", args.workers)
    if args.figure:
        check_output_file("--figure", args.figure)  # before computing: not a traceback at the end
    secs = budget_from_args(args)
    ch = chart(restitution=tuple(args.restitution), max_period=args.max_period,
               seed_restitution=args.seed_restitution, boundary_points=args.boundary_points, max_seconds=secs,
               workers=workers)
    if args.figure:
        from dynsys.explore.continuation_plots import chart_figure

        chart_figure(ch, args.figure)
    if args.json:
        from dynsys.cli import emit_json

        emit_json(ch.to_dict())
    else:
        print(f"# {ch!r}")
        print(f"# {ch.message}")
        for L in ch.loci:
            print(f"# {L!r}")
            for e in L.ends:
                print(f"#   end: {e.kind} at r = {e.parameter:.12g}: {e.detail}")
        print(f"{'r':>10} {'chattering Γ':>16} {'lower end Γ':>16} {'kind':<12} {'Γ∞':>12} {'δ_r':>8}")
        acc = dict(zip(ch.accumulation["r"], zip(ch.accumulation["gamma"], ch.accumulation["delta"])))
        for i, r in enumerate(ch.chattering["r"]):
            ga, d = acc.get(r, (float("nan"), float("nan")))
            print(f"{r:10.5f} {ch.chattering['gamma'][i]:16.12f} {ch.grazing['gamma'][i]:16.12f} "
                  f"{ch.grazing['kind'][i]:<12} {ga:12.8f} {d:8.4f}")
        if args.figure:
            print(f"# figure: {args.figure}")
    return exit_code(ch.status)
