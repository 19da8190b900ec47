"""``dynsys attractors --gamma G [--restitution R] [--json]``: every attractor many starts reach at Γ.

The census of :func:`dynsys.attractors` (``dynsys/orbits/attractors.py``): a grid
(``--grid N [M]``, default 64 × 64) or a seeded random set (``--random COUNT --seed S``)
of take-off phase (``--phase LO HI``, rad) × take-off relative velocity
(``--velocity LO HI``, g/ω), each start run on the compiled kernel step; each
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

from . import budget_from_args, drive_from_args, effects_from_args, exit_code

NAME = "attractors"
HELP = "census of the attractors many starts reach at one Γ, with their basin fractions"

FLAGS = {"gamma": "--gamma", "frequency_hz": "--frequency", "g": "--g", "resolution": "--grid", "phase": "--phase",
         "velocity": "--velocity", "count": "--random", "seed": "--seed", "n_steps": "--steps",
         "workers": "--workers", "max_seconds": "--max-seconds", "max_period_steps": "--max-period-steps"}
"""Python parameter -> flag, for error messages (dynsys.cli)."""


def add_arguments(p) -> None:
    p.add_argument("--gamma", type=float, required=True, help="dimensionless acceleration Γ (> 1)")
    p.add_argument("--restitution", type=float, default=0.0, help="ball-plate restitution r in [0, 1) (default 0)")
    p.add_argument("--grid", type=int, nargs="+", default=None, metavar="N",
                   help=f"N (N × N) or N M starts over phase × velocity (default {DEFAULT_GRID})")
    p.add_argument("--random", type=int, default=None, metavar="COUNT",
                   help="COUNT starts uniform over phase × velocity instead of a grid (seeded: --seed)")
    p.add_argument("--seed", type=int, default=0, help="seed of --random (numpy default_rng; default 0)")
    p.add_argument("--phase", type=float, nargs=2, default=PHASE_RANGE, metavar=("LO", "HI"),
                   help="take-off phases, rad (default 0 2π)")
    p.add_argument("--velocity", type=float, nargs=2, default=VELOCITY_RANGE, metavar=("LO", "HI"),
                   help="take-off relative velocities, g/ω, >= 0 (default 0 2π)")
    p.add_argument("--steps", type=int, default=CENSUS_STEPS,
                   help=f"bound on the map steps per start (default {CENSUS_STEPS})")
    p.add_argument("--max-period-steps", type=int, default=MAX_PERIOD_STEPS,
                   help=f"largest period detected in a start's records, map steps (default {MAX_PERIOD_STEPS})")
    p.add_argument("--workers", type=int, default=None, help="threads (default: all cores)")
    p.add_argument("--frequency", type=float, default=None, help="driving frequency f, Hz (default 20; SI scales)")
    p.add_argument("--g", type=float, default=None, help="gravitational acceleration, m/s² (default 9.80665)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _starts(args) -> Starts:
    if args.random is not None:
        if args.grid is not None:
            raise ParameterError("--random", args.random, "give --grid or --random, not both")
        return Starts.random(args.random, seed=args.seed, phase=tuple(args.phase), velocity=tuple(args.velocity))
    grid = args.grid or [DEFAULT_GRID]
    if len(grid) > 2:
        raise ParameterError("--grid", grid, "takes N or N M")
    res = grid[0] if len(grid) == 1 else tuple(grid)
    return Starts.grid(res, phase=tuple(args.phase), velocity=tuple(args.velocity))


def run(args) -> int:
    drive = drive_from_args(args)
    effects = effects_from_args(args)
    if effects.drag is not None:  # pragma: no cover - the command has no --drag
        raise ParameterError("--drag", args.drag, "a census runs the closed-form step: no drag")
    check_positive_int("--steps", args.steps)
    budget = budget_from_args(args)
    census = attractors(drive.gamma, effects=effects, starts=_starts(args), n_steps=args.steps,
                        max_period_steps=args.max_period_steps, workers=args.workers, max_seconds=budget)
    if args.json:
        from dynsys.cli import emit_json

        d = census.to_dict()
        d["parameters"] = {**drive.to_dict(), "restitution": effects.restitution, "steps": args.steps,
                           "max_period_steps": args.max_period_steps, "workers": args.workers,
                           "max_seconds": budget.max_seconds}
        emit_json(d)
        return exit_code(census.status)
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
    return exit_code(census.status)
