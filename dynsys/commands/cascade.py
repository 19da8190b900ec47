"""``dynsys cascade [--band N] [--restitution R] [--json]``: located bifurcation points.

r = 0 (the paper's ball): the points of band N of the motion from rest.  r > 0:
the period-doubling cascade of the orbit with one impact per N cycles, by
continuation and branch switching, with Feigenbaum δ estimates.  One table
schema for both (:meth:`dynsys.orbits.bifurcation.CascadeTable.to_dict`).
"""

from __future__ import annotations

from dynsys._validate import check_positive, check_positive_int
from dynsys._vocabulary import add, record_file
from dynsys.orbits.bifurcation import GRID_STEP, MAX_BAND, cascade

from . import drag_engine, effects_from_args

FLAGS = {"band": "--band", "grid_step": "--grid-step"}
"""Python parameter -> flag, for error messages (dynsys.cli)."""

NAME = "cascade"


def add_arguments(p) -> None:
    add(p, "band", default=1, note=f"1..{MAX_BAND} for r = 0")
    add(p, "grid_step", default=GRID_STEP)
    add(p, "restitution", default=0.0, note="r > 0: the period-doubling cascade of the period-N orbit by "
        "continuation, to period 64")
    add(p, "engine", default=None, note="of every map step and orbit solve; kernel: the closed-form step, heyoka: "
        "the integrated flow, much slower", default_text="the model picks: kernel for the paper's model, heyoka "
        "with --drag")
    add(p, "drag", default=None, note="the scan runs on heyoka")
    add(p, "frequency", default=None, default_text="20", note="converts --drag")
    add(p, "figure", default=None, note="the located points along Γ (CascadeTable.plot)")
    add(p, "json")
    add(p, "out", type=record_file, note="the --json record, as a .json file")


def compute(args, budget):
    """The cascade table of the command line (validated; runs within ``budget``)."""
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
    return cascade(args.band, grid_step=args.grid_step, engine=engine, effects=None if effects.is_paper else effects,
                   max_seconds=budget)


def to_record(table, args, budget) -> dict:
    """:meth:`CascadeTable.to_dict` with the effects."""
    d = table.to_dict()
    d["effects"] = effects_from_args(args).to_dict()
    return d


def show(table, args) -> None:
    effects = effects_from_args(args)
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
