"""``dynsys continue --gamma G [--restitution R] --range LO HI [--json] [--figure FILE]``: branches of orbits.

Finds the periodic attractors at Γ = G by a census of many starts
(:func:`dynsys.orbits.attractors.attractors`: never one start only), continues
each one's branch both ways in Γ inside [LO, HI] by pseudo-arclength
(:func:`dynsys.continue_orbit`: through folds, into unstable parts, with folds,
flips and nonsmooth events located), and prints the branches with their special
points.  ``--signature`` keeps only the orbits of one signature (e.g. ``1T:I``).
JSON: ``{"gamma", "effects", "engine", "census": {...}, "branches": [Branch.to_dict()], "status"}``.
"""

from __future__ import annotations

from dynsys._io import check_output_file
from dynsys._validate import ParameterError, check_finite, check_positive_int

from . import budget_from_args, effects_from_args, exit_code

NAME = "continue"
HELP = ("continue the branches of the periodic orbits found at one Γ (a census of starts) in Γ through folds, "
        "with their bifurcations and nonsmooth events located")

FLAGS = {"gamma": "--gamma", "to": "--range", "max_seconds": "--max-seconds", "n_starts": "--starts",
         "starts": "--starts", "signature": "--signature"}
"""Python parameter -> flag, for error messages (dynsys.cli)."""


def add_arguments(p) -> None:
    p.add_argument("--gamma", type=float, required=True, help="Γ at which the orbits are found (> 1)")
    p.add_argument("--range", type=float, nargs=2, required=True, metavar=("LO", "HI"),
                   help="Γ range the branches stay in (Γ > 1 is kept: LO <= 1 means down to the model's end)")
    p.add_argument("--restitution", type=float, default=0.0, help="ball-plate restitution r in [0, 1) (default 0)")
    p.add_argument("--signature", default=None, help="continue only the orbits of this signature, e.g. 1T:I")
    p.add_argument("--starts", type=int, default=24,
                   help="the census grid is STARTS × STARTS starts (take-off phase × velocity; default 24)")
    p.add_argument("--figure", default=None, metavar="FILE", help="draw the branch diagram (PNG) here")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    from dynsys.orbits.continuation import census_branches

    gamma = check_finite("--gamma", args.gamma)
    if not gamma > 1.0:
        raise ParameterError("--gamma", args.gamma, "must be > 1")
    lo, hi = (check_finite("--range", v) for v in args.range)
    if not lo < hi:
        raise ParameterError("--range", args.range, "must give LO < HI")
    if not lo <= gamma <= hi:
        raise ParameterError("--range", args.range, f"must contain --gamma {gamma!r}")
    n = check_positive_int("--starts", args.starts)
    if args.figure:
        check_output_file("--figure", args.figure)  # before computing: not a traceback at the end
    secs = budget_from_args(args)  # one deadline for the census and every branch
    effects = effects_from_args(args)
    if effects.drag is not None:  # pragma: no cover - the flag is not offered
        raise ParameterError("--drag", effects.drag, "is not supported here")
    res = census_branches(gamma, (lo, hi), effects=effects, starts=n, signature=args.signature, max_seconds=secs)
    census, branches, status = res.census, res.branches, res.status
    if args.figure:
        from dynsys.explore.continuation_plots import branch_diagram

        branch_diagram(branches, args.figure, title=f"branches of the orbits found at Γ = {gamma:g}, "
                                                    f"r = {effects.restitution:g} (solid: stable, dashed: unstable)")
    if args.json:
        from dynsys.cli import emit_json

        emit_json(res.to_dict())
    else:
        print(f"# Γ = {gamma}, r = {effects.restitution}: {len(census.attractors)} attractor(s) in a census of "
              f"{n}×{n} starts; {len(branches)} branch(es) continued in Γ ∈ [{lo}, {hi}]; status {status.value}")
        for b in branches:
            print(f"# {b!r}")
            for sp in b.special_points:
                if sp.kind != "range-end":
                    print(f"{sp.parameter:20.14f}  {sp.kind:<18} ±{sp.precision:.1e}  {sp.detail}")
            print(f"#   end: {b.message}")
        if args.figure:
            print(f"# figure: {args.figure}")
    return exit_code(status)
