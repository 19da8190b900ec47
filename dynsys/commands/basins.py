"""``dynsys basins --gamma G [--restitution R] [--resolution N [M]] [--json] [--figure FILE]``: a basin image.

Which attractor each start of a take-off phase (``--phase-range LO HI``, rad) × take-off
relative velocity (``--velocity-range LO HI``, g/ω) image reaches at Γ
(:func:`dynsys.basins`, ``dynsys/explore/basins.py``): a census finds the attractors, the
pixels run in chunks on a process pool (``--workers``) and are labelled against it.  Prints
the attractor table (kind, signature, fraction of the pixels, multipliers or Lyapunov
exponents with their errors), the unresolved share and the boundary measures (uncertainty
exponent with its 95 % interval, basin entropy and boundary basin entropy; the Wada test
where three or more attractors share boundaries).  ``--json`` prints
:meth:`BasinImage.to_dict` (with ``labels[i][j]``: phase cell i, velocity cell j) plus
``boundary`` and ``parameters``.  Exit status 0 when every pixel was placed, 1 otherwise.
"""

from __future__ import annotations

from dynsys._validate import ParameterError, check_positive_int
from dynsys._vocabulary import add, record_file

from . import drive_from_args, effects_from_args

NAME = "basins"

FLAGS = {"gamma": "--gamma", "frequency_hz": "--frequency", "g": "--g", "resolution": "--resolution",
         "phase": "--phase-range", "velocity": "--velocity-range", "n_steps": "--steps", "workers": "--workers",
         "max_seconds": "--max-seconds", "max_period_steps": "--max-period-steps",
         "census_resolution": "--starts"}
"""Python parameter -> flag, for error messages (dynsys.cli)."""

DEFAULT_RESOLUTION = 256


def add_arguments(p) -> None:
    from dynsys.explore.basins import BASIN_STEPS, CENSUS_RESOLUTION
    from dynsys.orbits.attractors import MAX_PERIOD_STEPS, PHASE_RANGE, VELOCITY_RANGE

    add(p, "gamma", required=True)
    add(p, "restitution", default=0.0)
    add(p, "resolution", default=None, default_text=str(DEFAULT_RESOLUTION))
    add(p, "phase_range", default=PHASE_RANGE, default_text="0 2π")
    add(p, "velocity_range", default=VELOCITY_RANGE, default_text="0 2π")
    add(p, "starts", default=None, default_text=str(CENSUS_RESOLUTION),
        note="of the census that finds the attractors first (at most the image's own)")
    add(p, "steps", default=BASIN_STEPS)
    add(p, "max_period_steps", default=MAX_PERIOD_STEPS)
    add(p, "workers", default=None, default_text="all cores")
    add(p, "frequency", default=None, default_text="20")
    add(p, "g", default=None, default_text="9.80665")
    add(p, "figure", default=None, note="the basin image with each attractor's take-off points")
    add(p, "json")
    add(p, "out", type=record_file, note="the --json record, as a .json file")


def _resolution(args):
    res = args.resolution or [DEFAULT_RESOLUTION]
    if len(res) > 2:
        raise ParameterError("--resolution", res, "takes N (N × N pixels) or N M")
    return (check_positive_int("--resolution", res[0]),
            check_positive_int("--resolution", res[-1]))


def compute(args, budget):
    """The basin image of the command line (validated; runs within ``budget``)."""
    from dynsys.explore.basins import CENSUS_RESOLUTION, basins

    drive = drive_from_args(args)
    effects = effects_from_args(args)
    check_positive_int("--steps", args.steps)
    cs = args.starts or [CENSUS_RESOLUTION]
    if len(cs) > 1 and len(set(cs)) > 1:
        raise ParameterError("--starts", cs, "takes N here (an N × N census)")
    return basins(drive.gamma, effects=effects, phase=tuple(args.phase_range), velocity=tuple(args.velocity_range),
                  resolution=_resolution(args), n_steps=args.steps, max_period_steps=args.max_period_steps,
                  census_resolution=check_positive_int("--starts", cs[0]), workers=args.workers,
                  max_seconds=budget)


def boundary(image) -> dict:
    """The image's boundary measures: uncertainty exponent, basin entropy and, with three or more
    attractors sharing boundaries, the Wada merging test (None where it does not apply)."""
    from dynsys._validate import ParameterError as _PE

    out = {"uncertainty_exponent": image.uncertainty_exponent(), "basin_entropy": image.basin_entropy(),
           "wada": None}
    try:
        out["wada"] = image.wada()
    except _PE as exc:
        out["wada_note"] = str(exc)
    return out


def to_record(image, args, budget) -> dict:
    """:meth:`BasinImage.to_dict`, the ``boundary`` measures and the command's ``parameters``."""
    drive = drive_from_args(args)
    d = image.to_dict()
    d["boundary"] = boundary(image)
    d["parameters"] = {**drive.to_dict(), "restitution": image.effects.restitution, "resolution": list(image.shape),
                       "steps": args.steps, "workers": args.workers, "max_seconds": budget.max_seconds}
    return d


def draw(image, args, path) -> None:
    from dynsys.explore.plot import save_figure

    save_figure(image.plot(), path, close=True)


def show(image, args) -> None:
    import math

    n, m = image.shape
    print(f"# Γ = {image.gamma:g}, r = {image.effects.restitution:g}: {n} × {m} pixels, status {image.status}, "
          f"{image.elapsed_s:.2f} s")
    print(f"# {image.message}")
    print(f"{'label':>5} {'kind':>14} {'fraction':>9} {'signature':<24} multipliers / Lyapunov exponents")
    for a in image.attractors:
        if a.orbit is not None:
            what = "μ = " + ", ".join(f"{complex(z):.5g}" for z in a.multipliers)
        elif a.lyapunov is not None:
            what = "λ = " + ", ".join(f"{x:.4g} ± {e:.2g}" if math.isfinite(e) else f"{x:.4g}"
                                      for x, e in zip(a.lyapunov.exponents, a.lyapunov.standard_errors))
        else:
            what = ""
        sig = a.signature if len(a.signature) <= 24 else a.signature[:21] + "..."
        print(f"{a.label:>5} {a.kind:>14} {a.fraction:>9.2%} {sig:<24} {what}")
    print(f"{'':>5} {'unresolved':>14} {image.unresolved_fraction:>9.2%} "
          + "; ".join(f"{k} {why}" for why, k in image.unresolved.items()))
    b = boundary(image)
    u, e = b["uncertainty_exponent"], b["basin_entropy"]
    if math.isfinite(u["exponent"]):
        lo, hi = u["interval"]
        print(f"# uncertainty exponent α = {u['exponent']:.3f} (95 %: {lo:.3f} … {hi:.3f}; ε = {u['fit_interval'][0]}"
              f"-{u['fit_interval'][1]} pixels); boundary dimension {u['boundary_dimension']:.3f}")
    else:
        print(f"# uncertainty exponent: {u.get('note', 'not measured')}")
    print(f"# basin entropy S_b = {e['entropy']:.4f} (95 %: {e['entropy_interval'][0]:.4f} … "
          f"{e['entropy_interval'][1]:.4f}), boundary S_bb = {e['boundary_entropy']:.4f} (… "
          f"{e['boundary_entropy_interval'][1]:.4f}) over {e['box']}×{e['box']}-pixel boxes"
          + ("; S_bb > ln 2: fractal" if e["fractal_by_entropy"] else ""))
    if b["wada"] is not None:
        w = b["wada"]
        print(f"# Wada (merging, r = {w['r']} pixel): p = {w['p']:.3f} over {', '.join(w['signatures'])}"
              + (" — one boundary shared by all" if w["wada"] else ""))
