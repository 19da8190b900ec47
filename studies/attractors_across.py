"""Attractors across Γ at r = 0.5, chaos measured and basin boundaries quantified: the figure and numbers of
``docs/attractors.md`` (issue 27; public API only).

1. ``dynsys.attractors_across`` over Γ ∈ [1.30, 1.80], step 0.02, r = 0.5, 64 × 64 take-off starts:
   the fractions-against-Γ figure (``attractors_across_r0.5.png``: stacked fractions and the
   attractors' diagram), every event with its interval and refinement, and the check of the
   acceptance at Γ = 1.6 against a plain 64 × 64 census there;
2. the chaotic attractor of Γ = 1.75 (census of 32 × 32 starts): λ₁, λ₂ with their standard
   errors and λ₁ + λ₂ against 2 ln r;
3. the boundary measures of the 256 × 256 basin image at (1.6, 0.5) and of the smooth
   coexistence at (1.4, 0.5): uncertainty exponent with its interval, basin entropy and boundary
   basin entropy with theirs, the Wada merging test.

Usage: ``python studies/attractors_across.py [--out docs/figures] [--quick]``; writes
``attractors_across.json`` beside the figure with every number quoted in the document.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import time

import numpy as np


def main(argv=None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import dynsys

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(pathlib.Path(__file__).resolve().parent.parent / "docs" / "figures"))
    ap.add_argument("--quick", action="store_true", help="6 Γ, 24 × 24 starts, 64² images (smoke run)")
    a = ap.parse_args(argv)
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    R5 = dynsys.Effects(restitution=0.5)
    n = 24 if a.quick else 64
    gammas = np.round(np.arange(1.30, 1.801, 0.02), 2) if not a.quick else np.round(np.linspace(1.5, 1.6, 6), 2)
    rec: dict = {"started": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "load_start": os.getloadavg()}

    # 1. the continuation
    t0 = time.perf_counter()
    res = dynsys.attractors_across(gammas, effects=R5, starts=n)
    rec["across"] = {"values": res.values.tolist(), "starts": n, "status": str(res.status),
                     "elapsed_s": time.perf_counter() - t0, "tracks": len(res.tracks),
                     "max_row_sum_error": float(np.abs(res.fractions().sum(axis=1) - 1).max()),
                     "max_unresolved": float(res.fractions()[:, -1].max()),
                     "table": [{"gamma": float(v), "attractors": [[ids.get(x.label), x.signature, x.kind, x.fraction]
                                                                  for x in c.attractors],
                                "unresolved": c.unresolved_fraction}
                               for v, c, ids in zip(res.values, res.censuses, res.ids)],
                     "events": [e.to_dict() for e in res.events]}
    fig = res.plot()
    fig.savefig(out / "attractors_across_r0.5.png", dpi=130)
    if 1.6 in set(np.round(res.values, 10)):
        plain = dynsys.attractors(1.6, effects=R5, starts=n)
        seeded = res.at(1.6)
        got: dict = {}
        for x in seeded.attractors:
            got[x.signature] = got.get(x.signature, 0.0) + x.fraction
        rec["at_1.6"] = [{"signature": x.signature, "plain": x.fraction, "across": got.get(x.signature, 0.0)}
                         for x in plain.attractors]
    print(res, flush=True)

    # 2. chaos at 1.75
    c = dynsys.attractors(1.75, effects=R5, starts=32 if not a.quick else 16)
    ch = [x for x in c.attractors if x.kind == "chaotic"]
    if ch:
        lam = ch[0].lyapunov
        rec["chaos_1.75"] = {"fraction": ch[0].fraction, "exponents": list(lam.exponents),
                             "standard_errors": list(lam.standard_errors), "blocks": lam.blocks,
                             "n_steps": lam.n_steps, "resets": lam.resets, "sum": float(sum(lam.exponents)),
                             "sum_standard_error": lam.sum_standard_error,
                             "two_ln_r": 2 * math.log(0.5), "area_check": lam.area_check,
                             "same_set_overlap": ch[0].evidence.get("same_set_overlap")}

    # 3. boundaries
    rec["boundaries"] = {}
    for g, res_px in ((1.6, 256), (1.4, 256)):
        img = dynsys.basins(g, effects=R5, resolution=res_px if not a.quick else 64, progress=False)
        u = img.uncertainty_exponent()
        e = img.basin_entropy()
        d = {"shape": list(img.shape), "fractions": img.fractions, "uncertainty": u, "entropy": e}
        if len(img.attractors) >= 3:
            d["wada"] = img.wada(r=1)
        rec["boundaries"][str(g)] = d
    rec["load_end"] = os.getloadavg()
    with open(out / "attractors_across.json", "w") as f:
        json.dump(rec, f, indent=1, default=lambda x: None if isinstance(x, float) and not math.isfinite(x) else
                  (list(x) if isinstance(x, tuple) else str(x)))
    print(json.dumps({k: rec[k] for k in ("at_1.6", "chaos_1.75") if k in rec}, indent=1, default=str))
    for g, d in rec["boundaries"].items():
        print(g, {k: d["uncertainty"][k] for k in ("exponent", "interval", "fit_interval")},
              {k: d["entropy"].get(k) for k in ("entropy", "entropy_interval", "boundary_entropy",
                                                 "boundary_entropy_interval")})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
