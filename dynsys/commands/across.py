"""``dynsys attractors-across --gamma-range LO HI [--values N] [--restitution R] [--json] [--figure FILE]``.

Every attractor followed across a path (:func:`dynsys.attractors_across`,
``dynsys/orbits/across.py``): a census at each of ``--values`` evenly spaced values (default
26) seeded by the previous value's attractors, attractors matched across values, births,
deaths and mergers listed with the interval where each happened and, for periodic orbits,
refined onto the bifurcation continuation locates (``--no-refine`` skips it).  A path in Γ
(``--gamma-range``, at ``--restitution``) or in r (``--restitution-range``, at ``--gamma``).
``--json`` prints :meth:`AttractorsAcross.to_dict` (one census record per value, each
attractor with its track ``id``; the tracks; the events) plus ``parameters``; ``--figure``
draws the fractions (stacked) and the attractors' diagram.  Exit status 0 when every start
of every census was placed, 1 otherwise, 3 at the budget.
"""

from __future__ import annotations

from dynsys._validate import ParameterError, check_finite, check_positive_int
from dynsys._vocabulary import add, record_file

from . import effects_from_args

NAME = "attractors-across"

FLAGS = {"values": "--values", "gamma": "--gamma", "max_seconds": "--max-seconds", "starts": "--starts",
         "n_steps": "--steps", "workers": "--threads", "restitution": "--restitution"}
"""Python parameter -> flag, for error messages (dynsys.cli)."""

DEFAULT_VALUES = 26


def add_arguments(p) -> None:
    from dynsys.orbits.attractors import CENSUS_STEPS, DEFAULT_GRID

    add(p, "gamma_range", default=None, note="a path in Γ (at --restitution)")
    add(p, "restitution_range", default=None, note="a path in r (at --gamma)")
    add(p, "values", default=DEFAULT_VALUES)
    add(p, "gamma", default=None, note="the fixed Γ of a path in r")
    add(p, "restitution", default=0.0, note="the fixed r of a path in Γ")
    add(p, "starts", default=None, default_text=str(DEFAULT_GRID), note="the fresh starts of every census")
    add(p, "steps", default=CENSUS_STEPS)
    add(p, "threads", default=None, default_text="all cores")
    add(p, "no_refine")
    add(p, "figure", default=None, note="fractions against the parameter and the attractors' diagram")
    add(p, "json")
    add(p, "out", type=record_file, note="the --json record, as a .json file")


def _path(args):
    import numpy as np

    if (args.gamma_range is None) == (args.restitution_range is None):
        raise ParameterError("--gamma-range", args.gamma_range, "give a path: --gamma-range LO HI or "
                                                                "--restitution-range LO HI (one of them)")
    n = check_positive_int("--values", args.values)
    if n < 2:
        raise ParameterError("--values", n, "must be >= 2 (a path)")
    flag, rng = (("--gamma-range", args.gamma_range) if args.gamma_range is not None
                 else ("--restitution-range", args.restitution_range))
    lo, hi = (check_finite(flag, v) for v in rng)
    if lo == hi:
        raise ParameterError(flag, rng, "must give LO != HI")
    return ("gamma" if args.gamma_range is not None else "restitution"), np.linspace(lo, hi, n)


def _starts(args):
    from dynsys.orbits.attractors import DEFAULT_GRID

    s = args.starts or [DEFAULT_GRID]
    if len(s) > 2:
        raise ParameterError("--starts", s, "takes N (N × N starts) or N M")
    return s[0] if len(s) == 1 else (s[0], s[1])


def compute(args, budget):
    """The path of the command line (validated; runs within ``budget``)."""
    from dynsys.orbits.across import attractors_across

    parameter, values = _path(args)
    effects = effects_from_args(args)
    if parameter == "gamma":
        if args.gamma is not None:
            raise ParameterError("--gamma", args.gamma, "is the path's parameter: give --gamma-range alone")
        gamma = None
    else:
        if args.gamma is None:
            raise ParameterError("--gamma", None, "is required for a path in r (--restitution-range)")
        gamma = args.gamma
    return attractors_across(values, parameter=parameter, gamma=gamma, effects=effects, starts=_starts(args),
                             n_steps=check_positive_int("--steps", args.steps), refine=not args.no_refine,
                             workers=args.threads, max_seconds=budget)


def to_record(res, args, budget) -> dict:
    """:meth:`AttractorsAcross.to_dict` and the command's ``parameters``."""
    d = res.to_dict()
    d["parameters"] = {"parameter": res.parameter, "values": args.values, "gamma": res.gamma,
                       "restitution": args.restitution if res.parameter == "gamma" else None,
                       "starts": list(args.starts or []), "steps": args.steps, "refine": not args.no_refine,
                       "threads": args.threads, "max_seconds": budget.max_seconds}
    return d


def draw(res, args, path) -> None:
    from dynsys.explore.plot import save_figure

    save_figure(res.plot(), path, close=True)


def show(res, args) -> None:
    name = "Γ" if res.parameter == "gamma" else "r"
    fixed = (f"r = {res.effects.restitution:g}" if res.parameter == "gamma" else f"Γ = {res.gamma:g}")
    print(f"# {res.message}")
    print(f"# {name} from {res.values[0]:g} to {res.values[-1]:g} ({len(res.values)} values) at {fixed}; "
          f"status {res.status}, {res.elapsed_s:.1f} s")
    print(f"{name:>8}  " + "  ".join(f"#{t.id}" for t in res.tracks) + "  unresolved")
    F = res.fractions()
    for v, row in zip(res.values, F):
        print(f"{v:>8.4g}  " + "  ".join(f"{x:>{len(str(t.id)) + 1}.0%}" if x else " " * (len(str(t.id)) + 1)
                                         for x, t in zip(row[:-1], res.tracks)) + f"  {row[-1]:.1%}")
    print("# tracks: " + "; ".join(f"#{t.id} {t.signature[:20]} ({t.kind})" for t in res.tracks))
    for e in res.events:
        lo, hi = e.interval
        where = (f" at {e.refined['kind']} {name} = {e.refined['parameter']:.12g} (± {e.refined['precision']:.1g}, on "
                 f"{e.refined['on'][:20]})" if e.refined else "")
        print(f"  {e.kind:<6} #{'+#'.join(str(i) for i in e.ids)} {e.signature[:24]:<24} in ({lo:g}, {hi:g}){where}"
              + (f"; {e.note}" if e.note and not e.refined else ""))
