"""``dynsys chart [--restitution-range LO HI] [--max-period N] [--json] [--figure FILE]``: the (Γ, r) chart.

The fold locus of the period-1 orbit and the flip loci of the period-1, 2, 4, ...
orbits continued in (Γ, r) with both parameters free
(:func:`dynsys.orbits.loci.continue_locus`), the chattering and grazing boundaries
located at a grid of r, and the cascade's accumulation estimated from the loci
(:func:`dynsys.explore.chart.chart`).  JSON: :meth:`dynsys.explore.chart.Chart.to_dict`.
"""

from __future__ import annotations

from dynsys._validate import check_positive_int
from dynsys._vocabulary import add, record_file

NAME = "chart"

FLAGS = {"restitution": "--restitution-range", "max_period": "--max-period", "boundary_points": "--boundary-points",
         "seed_restitution": "--seed-restitution", "max_seconds": "--max-seconds", "workers": "--workers"}
"""Python parameter -> flag, for error messages (dynsys.cli)."""

def add_arguments(p) -> None:
    from dynsys.explore.chart import CHART_BOUNDARY_POINTS, CHART_MAX_PERIOD, CHART_SEED_RESTITUTION

    add(p, "restitution_range", default=(0.01, 0.95), note="of the chart")
    add(p, "max_period", default=CHART_MAX_PERIOD, note="flip loci of the orbits of periods 1, 2, 4, ... up to this")
    add(p, "boundary_points", default=CHART_BOUNDARY_POINTS)
    add(p, "seed_restitution", default=CHART_SEED_RESTITUTION)
    add(p, "workers", default=None, default_text="all cores")
    add(p, "figure", default=None, note="the chart")
    add(p, "json")
    add(p, "out", type=record_file, note="the --json record, as a .json file")


def compute(args, budget):
    """The chart of the command line (validated; runs within ``budget``)."""
    from dynsys.explore.chart import chart

    workers = None if args.workers is None else check_positive_int("--workers", args.workers)
    return chart(restitution=tuple(args.restitution_range), max_period=args.max_period,
                 seed_restitution=args.seed_restitution, boundary_points=args.boundary_points, max_seconds=budget,
                 workers=workers)


def to_record(ch, args, budget) -> dict:
    """:meth:`dynsys.explore.chart.Chart.to_dict`."""
    return ch.to_dict()


def draw(ch, args, path) -> None:
    from dynsys.explore.continuation_plots import chart_figure

    chart_figure(ch, path)


def show(ch, args) -> None:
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
