"""Figures of the ball with restitution r > 0 (public API only).

1. ``restitution_gamma.png``: attractor over Γ at fixed r: the period-doubling
   cascade of the period-1 orbit into chaos, the located flips marked;
2. ``restitution_r.png``: attractor over r at fixed Γ;
3. ``restitution_collapse.png``: the located flips Γ_k(r) against r, with the
   paper's r = 0 flip sqrt(π² + 4).

The embedded scene ``dynsys/data/restitution.toml`` makes the same figures with
``dynsys scene dynsys/data/restitution.toml --out DIR`` (docs/restitution.md);
this script also writes their numbers to ``restitution_figures.json``.

Usage: ``python studies/restitution_figures.py [--out docs/figures] [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

import numpy as np

R_LIST = (0.6, 0.5, 0.4, 0.3, 0.2, 0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001, 3e-4, 1e-4, 1e-5, 1e-6, 1e-8)


def main(argv=None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import dynsys
    from dynsys.explore import restitution_plots as rp
    from dynsys.explore.plot import save_figure
    from dynsys.orbits.closed_forms import flip_gamma
    from dynsys.orbits.diagrams import attractor_diagram, diagram_start

    def cascade_at(r):
        """The period-1 cascade at restitution r (continuation and branch switching, kernel engine)."""
        return dynsys.cascade(effects=dynsys.Effects(restitution=r))

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/figures")
    ap.add_argument("--r", type=float, default=0.5, help="restitution of the Γ diagram")
    ap.add_argument("--gamma", type=float, default=1.6, help="Γ of the r diagram")
    ap.add_argument("--quick", action="store_true", help="coarse grids (smoke test)")
    args = ap.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    n = 60 if args.quick else 500
    t0 = time.perf_counter()
    summary = {}

    r = args.r
    casc = cascade_at(r)
    g_lo = max(1.0 + 1e-9, flip_gamma(r) - 0.15)  # the closed-form flip: only where the diagram starts
    gammas = np.linspace(g_lo, casc.points[-1].gamma + 0.08, n)
    # start on the period-1 orbit solved by Newton (the closed form is its guess), else from rest
    data = attractor_diagram(gammas, lambda g: (g, r), diagram_start(g_lo, r))
    save_figure(rp.gamma_diagram(data, casc), out / "restitution_gamma.png")
    summary["gamma_diagram"] = {"r": r, "engine": casc.engine,
                                "flips": [p.gamma for p in casc.points if p.kind == "period-doubling"],
                                "delta": [d["delta"] for d in casc.delta]}

    g = args.gamma
    rs = np.linspace(0.9, 0.2, n)  # from large r, where the period-1 orbit lives, downwards
    data = attractor_diagram(rs, lambda rr: (g, rr), diagram_start(g, rs[0]), transient=200, keep=80)
    save_figure(rp.r_diagram(data, g), out / "restitution_r.png")

    cascades = {rr: cascade_at(rr) for rr in (R_LIST[1::4] if args.quick else R_LIST)}
    save_figure(rp.collapse(cascades), out / "restitution_collapse.png")
    summary["collapse"] = [c.to_dict() for c in cascades.values()]
    summary["elapsed_s"] = time.perf_counter() - t0
    (out / "restitution_figures.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
