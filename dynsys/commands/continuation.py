"""``dynsys continue --gamma G [--restitution R] --gamma-range LO HI [--json] [--figure FILE]``: branches of orbits.

Finds the periodic attractors at Γ = G by a census of many starts
(:func:`dynsys.orbits.attractors.attractors`: never one start only), continues
each one's branch both ways in Γ inside [LO, HI] by pseudo-arclength
(:func:`dynsys.continue_orbit`: through folds, into unstable parts, with folds,
flips and nonsmooth events located), and prints the branches with their special
points.  ``--signature`` keeps only the orbits of one signature (e.g. ``1T:I``).
JSON: ``{"gamma", "effects", "engine", "census": {...}, "branches": [Branch.to_dict()], "status"}``.
"""

from __future__ import annotations

from dynsys._validate import ParameterError, check_finite, check_positive_int
from dynsys._vocabulary import add, record_file

from . import effects_from_args

NAME = "continue"

FLAGS = {"gamma": "--gamma", "to": "--gamma-range", "max_seconds": "--max-seconds", "n_starts": "--starts",
         "starts": "--starts", "signature": "--signature"}
"""Python parameter -> flag, for error messages (dynsys.cli)."""


def add_arguments(p) -> None:
    add(p, "gamma", required=True, note="at which the orbits are found")
    add(p, "gamma_range", required=True, note="the branches stay in it (Γ > 1 is kept: LO <= 1 means down to the "
        "model's end)")
    add(p, "restitution", default=0.0)
    add(p, "signature", default=None, note="continue only these")
    add(p, "starts", default=[24], default_text="24", note="an N × N census")
    add(p, "figure", default=None, note="the branch diagram")
    add(p, "json")
    add(p, "out", type=record_file, note="the --json record, as a .json file")


def compute(args, budget):
    """The census and its branches of the command line (validated; runs within ``budget``)."""
    from dynsys.orbits.continuation import census_branches

    gamma = check_finite("--gamma", args.gamma)
    if not gamma > 1.0:
        raise ParameterError("--gamma", args.gamma, "must be > 1")
    lo, hi = (check_finite("--gamma-range", v) for v in args.gamma_range)
    if not lo < hi:
        raise ParameterError("--gamma-range", args.gamma_range, "must give LO < HI")
    if not lo <= gamma <= hi:
        raise ParameterError("--gamma-range", args.gamma_range, f"must contain --gamma {gamma!r}")
    n = _starts(args)
    effects = effects_from_args(args)
    # one deadline for the census and every branch
    return census_branches(gamma, (lo, hi), effects=effects, starts=n, signature=args.signature, max_seconds=budget)


def _starts(args) -> int:
    if len(args.starts) > 2 or len(set(args.starts)) > 1:
        raise ParameterError("--starts", args.starts, "takes N here (an N × N census)")
    return check_positive_int("--starts", args.starts[0])


def to_record(res, args, budget) -> dict:
    """:meth:`CensusBranches.to_dict`."""
    return res.to_dict()


def draw(res, args, path) -> None:
    from dynsys.explore.continuation_plots import branch_diagram

    branch_diagram(res.branches, path, title=f"branches of the orbits found at Γ = {args.gamma:g}, "
                                             f"r = {args.restitution:g} (solid: stable, dashed: unstable)")


def show(res, args) -> None:
    census, branches, status = res.census, res.branches, res.status
    n = _starts(args)
    lo, hi = args.gamma_range
    print(f"# Γ = {args.gamma}, r = {args.restitution}: {len(census.attractors)} attractor(s) in a census of "
          f"{n}×{n} starts; {len(branches)} branch(es) continued in Γ ∈ [{lo}, {hi}]; status {status.value}")
    for b in branches:
        print(f"# {b!r}")
        for sp in b.special_points:
            if sp.kind != "range-end":
                print(f"{sp.parameter:20.14f}  {sp.kind:<18} ±{sp.precision:.1e}  {sp.detail}")
        print(f"#   end: {b.message}")
