"""Figures of the ball with restitution r > 0 (public API of dynsys.orbits.restitution only).

1. ``restitution_gamma.png``: bifurcation diagram over Γ at fixed r (the
   period-doubling cascade of the period-1 orbit into chaos; located flips marked).
2. ``restitution_r.png``: bifurcation diagram over r at fixed Γ.
3. ``restitution_collapse.png``: the located flips Γ_k(r) of the cascade against r,
   and the paper's r = 0 flip sqrt(π² + 4) (the single flip of band 1).

Each diagram point: the map is iterated from the previous parameter's final state
(continuation of the attractor), ``TRANSIENT`` steps dropped, ``KEEP`` plotted
(landing relative velocity w⁻, g/ω; chatters shown in red).

Usage: ``python studies/restitution_figures.py [--out docs/figures] [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import time

import numpy as np

TRANSIENT = 300
KEEP = 120


def _diagram(params, make, start):
    """[(param, w⁻ values, kinds)] iterating restitution_step with continuation."""
    from dynsys.orbits.restitution import restitution_step

    out = []
    ph, w = start
    for p in params:
        gamma, r = make(p)
        ws, ks = [], []
        ok = True
        for i in range(TRANSIENT + KEEP):
            s = restitution_step(ph, w, gamma, r)
            if not s.ok:
                ok = False
                break
            ph, w = s.step.phase, s.step.relative_velocity
            if i >= TRANSIENT:
                ws.append(w)
                ks.append(s.kind)
        if not ok:
            ph, w = start
        out.append((p, np.array(ws), "".join(ks)))
    return out


def _plot_diagram(ax, data, xlabel):
    for p, ws, ks in data:
        if len(ws) == 0:
            continue
        c = np.array([k == "C" for k in ks])
        ax.plot(np.full(np.count_nonzero(~c), p), ws[~c], ",", color="k", alpha=0.6)
        if c.any():
            ax.plot(np.full(np.count_nonzero(c), p), ws[c], ",", color="tab:red")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("landing relative velocity w⁻ (g/ω)")


def main(argv=None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dynsys.orbits.bifurcation import onset_of_sticking_gamma, period_doubling_gamma
    from dynsys.orbits.restitution import cascade_r, flip_gamma, period_n_orbit

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/figures")
    ap.add_argument("--r", type=float, default=0.5, help="restitution of the Γ diagram")
    ap.add_argument("--gamma", type=float, default=1.6, help="Γ of the r diagram")
    ap.add_argument("--quick", action="store_true", help="coarse grids (smoke test)")
    args = ap.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    n = 60 if args.quick else 600
    t0 = time.perf_counter()
    summary = {}

    # 1. over Γ at fixed r, from the period-1 orbit just above the saddle-node
    r = args.r
    casc = cascade_r(r)
    g_lo = max(1.0 + 1e-9, flip_gamma(r) - 0.15)
    cf = period_n_orbit(g_lo, r)
    gammas = np.linspace(g_lo, casc.points[-1].gamma + 0.06, n)
    data = _diagram(gammas, lambda g: (g, r), (cf["phase"], cf["w_minus"]))
    fig, ax = plt.subplots(figsize=(8, 5))
    _plot_diagram(ax, data, "Γ")
    for p in casc.points:
        if p.kind == "period-doubling":
            ax.axvline(p.gamma, color="tab:blue", lw=0.5, alpha=0.5)
    ax.set_title(f"r = {r:g}: period doubling of the period-1 orbit into chaos (blue: located flips)")
    fig.tight_layout()
    fig.savefig(out / "restitution_gamma.png", dpi=150)
    plt.close(fig)
    summary["gamma_diagram"] = {"r": r, "flips": [p.gamma for p in casc.points if p.kind == "period-doubling"],
                                "delta": list(casc.delta)}

    # 2. over r at fixed Γ (from r large, where the period-1 orbit exists, downwards)
    g = args.gamma
    rs = np.linspace(0.95, 0.2, n)
    cf = period_n_orbit(g, rs[0])
    data = _diagram(rs, lambda rr: (g, rr), (cf["phase"], cf["w_minus"]))
    fig, ax = plt.subplots(figsize=(8, 5))
    _plot_diagram(ax, data, "restitution r")
    ax.set_title(f"Γ = {g:g}: attractor against r (red: chattering steps)")
    fig.tight_layout()
    fig.savefig(out / "restitution_r.png", dpi=150)
    plt.close(fig)

    # 3. the cascade's flips against r, and the r = 0 flip of the paper
    r_list = [0.6, 0.5, 0.4, 0.3, 0.2, 0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001] if not args.quick else [0.5, 0.2, 0.05]
    rows = []
    for rr in r_list:
        c = cascade_r(rr)
        rows.append((rr, [p.gamma for p in c.points if p.kind == "period-doubling"], c.status))
    fig, ax = plt.subplots(figsize=(8, 5))
    for k in range(6):
        xs = [rr for rr, f, _ in rows if len(f) > k]
        ys = [f[k] for rr, f, _ in rows if len(f) > k]
        ax.plot(xs, ys, "o-", ms=3, label=f"flip {2 ** k}→{2 ** (k + 1)}")
    rr = np.linspace(0.0, 0.6, 200)
    ax.plot(rr, [flip_gamma(x) for x in rr], "k:", lw=0.8, label="closed form Γ_pd(r)")
    ax.plot([0.0], [period_doubling_gamma(1)], "k*", ms=12, label="r = 0: the paper's flip √(π²+4)")
    ax.plot([0.0], [onset_of_sticking_gamma(1)], "kx", ms=10, label="r = 0: onset of sticking of 2T:II")
    ax.set_xscale("symlog", linthresh=1e-3)
    ax.set_xlabel("restitution r (symlog)")
    ax.set_ylabel("Γ")
    ax.set_title("cascade of the period-1 orbit as r → 0")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "restitution_collapse.png", dpi=150)
    plt.close(fig)
    summary["collapse"] = [{"r": rr, "flips": f, "status": st} for rr, f, st in rows]
    summary["elapsed_s"] = time.perf_counter() - t0
    (out / "restitution_figures.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps({k: v for k, v in summary.items() if k != "collapse"}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
