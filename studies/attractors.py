"""Coexisting attractors and their basins: the figures and numbers of ``docs/attractors.md`` (public API only).

1. the census at Γ = 1.6, r = 0.5 (64 × 64 take-off starts) and its basin image
   (``attractors_basins_g1.6_r0.5.png``), and the images at Γ = 1.4 (r = 0.5) and
   Γ = 1.9 (r = 0.3), where a chattering orbit coexists with the bouncing period-1 orbit;
2. every attractor of Γ = 1.3 followed up and of Γ = 1.8 followed down at r = 0.5
   (``attractors_follow_r0.5.png``) with its coexistence intervals;
3. basin fractions against Γ at r = 0.5 (``attractors_fractions_r0.5.png``) and the
   number of attractors against Γ for several r;
4. the paper's ball (r = 0): censuses over the bands Γ in (1, 12] with take-off starts
   and with drops from heights, to measure whether its attractors ever coexist.

Usage: ``python studies/attractors.py [--out docs/figures] [--quick]``; writes
``attractors.json`` with every number quoted in the document.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import time

import numpy as np


def _census_row(c) -> dict:
    return {"gamma": c.gamma, "r": c.effects.restitution, "n_starts": c.n_starts, "status": c.status.value,
            "attractors": [{"signature": a.signature, "kind": a.kind, "fraction": a.fraction,
                            "multipliers": [[complex(z).real, complex(z).imag] for z in a.multipliers],
                            "exponents": list(a.exponents),
                            "representative": [a.representative.phase,
                                               0.0 if a.representative.on_plate else a.representative.velocity]}
                           for a in c.attractors],
            "unresolved": c.unresolved_fraction, "reasons": dict(c.unresolved), "elapsed_s": c.elapsed_s}


def main(argv=None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import dynsys
    from dynsys.explore import attractor_plots as P

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/figures")
    ap.add_argument("--quick", action="store_true", help="coarse grids (smoke test)")
    ap.add_argument("--parts", default="1234", help="which parts to run (e.g. 34); the others' numbers are kept "
                                                    "from an existing attractors.json")
    args = ap.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    q = args.quick
    t0 = time.perf_counter()
    summary: dict = {"machine_note": "2 shared cores; timings are wall times under the load of other sessions"}
    old = out / "attractors.json"
    if args.parts != "1234" and old.exists():
        summary = json.loads(old.read_text(encoding="utf-8"))
    parts = set(args.parts)

    # 1. censuses and basin images at the three points
    for g, r, res in ((1.6, 0.5, 512), (1.4, 0.5, 256), (1.9, 0.3, 256)) if "1" in parts else ():
        eff = dynsys.Effects(restitution=r)
        c = dynsys.attractors(g, effects=eff, starts=32 if q else 64)
        summary[f"census_g{g}_r{r}"] = _census_row(c)
        img = dynsys.basins(g, effects=eff, resolution=64 if q else res, progress=False)
        P.basin_figure(img, out / f"attractors_basins_g{g}_r{r}.png")
        summary[f"basins_g{g}_r{r}"] = {"shape": list(img.shape), "fractions": img.fractions,
                                        "status": img.status.value, "elapsed_s": img.elapsed_s,
                                        "message": img.message}
        print(f"Γ = {g}, r = {r}: {c.summary()}; image {img.shape} in {img.elapsed_s:.1f} s", flush=True)
    if "1" in parts:
        P.census_figure(dynsys.attractors(1.6, effects=dynsys.Effects(restitution=0.5), starts=64),
                        out / "attractors_census_g1.6_r0.5.png")
    if "2" in parts:
        _follow(dynsys, P, out, q, summary)
    if "3" in parts:
        _scans(dynsys, P, out, q, summary)
    if "4" in parts:
        _paper_ball(dynsys, P, out, q, summary)
    summary["elapsed_s"] = time.perf_counter() - t0
    with open(out / "attractors.json", "w", encoding="utf-8") as f:
        json.dump(summary, f, indent=1, default=lambda x: None if isinstance(x, float) and not math.isfinite(x)
                  else str(x))
    print(f"done in {summary['elapsed_s']:.0f} s", flush=True)
    return 0


def _follow(dynsys, P, out, q, summary):
    """2. every attractor of the ends followed up and down."""
    d = dynsys.hysteresis_diagram(np.linspace(1.3, 1.8, 26 if q else 101), effects=dynsys.Effects(restitution=0.5))
    P.hysteresis_figure(d, out / "attractors_follow_r0.5.png")
    summary["follow_r0.5"] = {"coexistence": [{**c, "gamma": list(c["gamma"])} for c in d.coexistence()],
                              "coexistence_by_signature": [{**c, "gamma": list(c["gamma"])}
                                                           for c in d.coexistence(False)][:40],
                              "branches": [b.to_dict() for b in d.branches], "message": d.message}
    print(d, flush=True)


def _scans(dynsys, P, out, q, summary):
    """3. basin fractions and attractor counts against Γ, r > 0."""
    scans = {}
    for r in (0.3, 0.5, 0.8):
        gs = np.linspace(1.05, 3.0, 40 if q else 196)
        cs = [dynsys.attractors(float(g), effects=dynsys.Effects(restitution=r), starts=16 if q else 32) for g in gs]
        scans[r] = cs
        if r == 0.5:
            P.censuses_figure(cs, out / "attractors_fractions_r0.5.png")
        n_att = [len(c.attractors) for c in cs]
        summary[f"scan_r{r}"] = {"gammas": gs.tolist(), "n_attractors": n_att,
                                 "unresolved": [c.unresolved_fraction for c in cs],
                                 "coexisting_share": float(np.mean(np.array(n_att) > 1)),
                                 "max_attractors": int(max(n_att)),
                                 "signatures": [c.signatures for c in cs]}
        print(f"r = {r}: {np.mean(np.array(n_att) > 1):.0%} of the Γ have more than one attractor "
              f"(at most {max(n_att)})", flush=True)


def _paper_ball(dynsys, P, out, q, summary):
    """4. the paper's ball: r = 0 over the bands, take-off starts and drops."""
    gs0 = np.linspace(1.01, 12.0, 100 if q else 1099)
    rows0 = []
    for g in gs0:
        c = dynsys.attractors(float(g), starts=16 if q else 32)
        dr = dynsys.attractors(float(g), starts=dynsys.Starts.drops(8 if q else 16, height=(0.05, 2.0 * g)))
        sigs = sorted(set(c.signatures) | set(dr.signatures))
        rows0.append({"gamma": float(g), "takeoff": c.signatures, "drops": dr.signatures, "union": sigs,
                      "unresolved": max(c.unresolved_fraction, dr.unresolved_fraction)})
    multi0 = [r_ for r_ in rows0 if len(r_["union"]) > 1]
    P.censuses_figure([dynsys.attractors(float(g), starts=16 if q else 32) for g in gs0[::max(1, gs0.size // 60)]],
                      out / "attractors_fractions_r0.png")
    summary["scan_r0"] = {"n_gamma": int(gs0.size), "gamma_range": [float(gs0[0]), float(gs0[-1])],
                          "starts_per_gamma": (16 if q else 32) ** 2 + (8 if q else 16) ** 2,
                          "gammas_with_several_attractors": multi0,
                          "max_unresolved": max(r_["unresolved"] for r_ in rows0),
                          "signatures_seen": sorted({s for r_ in rows0 for s in r_["union"]})[:200]}
    print(f"r = 0: {len(multi0)} of {gs0.size} Γ with more than one attractor", flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
