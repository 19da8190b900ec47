"""``dynsys attractors --gamma G [--restitution R] [--json]``: every attractor many starts reach at Γ.

The census of :func:`dynsys.attractors` (``dynsys/orbits/attractors.py``): a grid
(``--starts N [M]``, default 64 × 64) or a seeded random set (``--random COUNT --seed S``)
of take-off phase (``--phase-range LO HI``, rad) × take-off relative velocity
(``--velocity-range LO HI``, g/ω), each start run on the compiled kernel step; each
attractor with its kind (periodic, chattering, chaotic, aperiodic), signature,
multipliers or Lyapunov exponents, basin fraction and a representative start; the
unresolved share.  ``--json`` prints :meth:`AttractorCensus.to_dict` plus
``parameters``.  Exit status 0 when every start was placed, 1 otherwise (the census
is printed either way).
"""

from __future__ import annotations

from dynsys._validate import ParameterError, check_positive_int
from dynsys.orbits.attractors import (
    CENSUS_STEPS,
    DEFAULT_GRID,
    MAX_PERIOD_STEPS,
    PHASE_RANGE,
    VELOCITY_RANGE,
    Starts,
    attractors,
)

from dynsys._vocabulary import add, record_file

from . import drive_from_args, effects_from_args

NAME = "attractors"

FLAGS = {"gamma": "--gamma", "frequency_hz": "--frequency", "g": "--g", "resolution": "--starts",
         "phase": "--phase-range", "velocity": "--velocity-range", "count": "--random", "seed": "--seed",
         "n_steps": "--steps", "workers": "--threads", "max_seconds": "--max-seconds",
         "max_period_steps": "--max-period-steps"}
"""Python parameter -> flag, for error messages (dynsys.cli)."""


def add_arguments(p) -> None:
    add(p, "gamma", required=True)
    add(p, "restitution", default=0.0)
    add(p, "starts", default=None, default_text=str(DEFAULT_GRID))
    add(p, "random", default=None)
    add(p, "seed", default=0, note="of --random")
    add(p, "phase_range", default=PHASE_RANGE, default_text="0 2π")
    add(p, "velocity_range", default=VELOCITY_RANGE, default_text="0 2π")
    add(p, "steps", default=CENSUS_STEPS)
    add(p, "max_period_steps", default=MAX_PERIOD_STEPS)
    add(p, "threads", default=None, note="the census runs its starts on threads (compiled code)",
        default_text="all cores")
    add(p, "frequency", default=None, default_text="20")
    add(p, "g", default=None, default_text="9.80665")
    add(p, "json")
    add(p, "out", type=record_file, note="the --json record, as a .json file")


def _starts(args) -> Starts:
    if args.random is not None:
        if args.starts is not None:
            raise ParameterError("--random", args.random, "give --starts or --random, not both")
        return Starts.random(args.random, seed=args.seed, phase=tuple(args.phase_range),
                             velocity=tuple(args.velocity_range))
    grid = args.starts or [DEFAULT_GRID]
    if len(grid) > 2:
        raise ParameterError("--starts", grid, "takes N (N × N starts) or N M")
    res = grid[0] if len(grid) == 1 else tuple(grid)
    return Starts.grid(res, phase=tuple(args.phase_range), velocity=tuple(args.velocity_range))


def compute(args, budget):
    """The census of the command line (validated; runs within ``budget``)."""
    drive = drive_from_args(args)
    effects = effects_from_args(args)
    check_positive_int("--steps", args.steps)
    return attractors(drive.gamma, effects=effects, starts=_starts(args), n_steps=args.steps,
                      max_period_steps=args.max_period_steps, workers=args.threads, max_seconds=budget)


def to_record(census, args, budget) -> dict:
    """:meth:`AttractorCensus.to_dict` and the command's ``parameters``."""
    drive = drive_from_args(args)
    d = census.to_dict()
    d["parameters"] = {**drive.to_dict(), "restitution": census.effects.restitution, "steps": args.steps,
                       "max_period_steps": args.max_period_steps, "threads": args.threads,
                       "max_seconds": budget.max_seconds}
    return d


def show(census, args) -> None:
    drive = drive_from_args(args)
    effects = census.effects
    print(f"# Γ = {drive.gamma:g}, r = {effects.restitution:g}: {census.n_starts} starts ({census.starts.kind}), "
          f"status {census.status}, {census.elapsed_s:.2f} s")
    print(f"# {census.message}")
    print(f"{'label':>5} {'kind':>10} {'fraction':>9} {'signature':<24} {'multipliers / Lyapunov exponents':<40} "
          f"representative start (phase rad, velocity g/ω)")
    for a in census.attractors:
        if a.orbit is not None:
            what = "μ = " + ", ".join(f"{complex(z):.5g}" for z in a.multipliers)
        else:
            what = "λ = " + ", ".join(f"{x:.4g}" for x in a.exponents)
        sig = a.signature if len(a.signature) <= 24 else a.signature[:21] + "..."
        rep = a.representative
        v = 0.0 if rep.on_plate else rep.velocity
        print(f"{a.label:>5} {a.kind:>10} {a.fraction:>9.2%} {sig:<24} {what:<40} ({rep.phase:.6g}, {v:.6g})")
    print(f"{'':>5} {'unresolved':>10} {census.unresolved_fraction:>9.2%} "
          + "; ".join(f"{n} {why}" for why, n in census.unresolved.items()))
