"""Bifurcation diagram of the motion from rest, with the located cascade points.

Writes docs/figures/cascade.png (Γ from 1 to Γ*_3: impact phases and relative
impact velocities) and docs/figures/cascade_band2.png (zoom on band 2's
complex part), and prints the cascade tables as Markdown.  Uses only the
public API (dynsys.orbits.bifurcation, dynsys.orbits.returnmap).

    python studies/cascade.py [--points N] [--cache FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from dynsys.orbits.bifurcation import CascadeTable, band_range, cascade, itinerary  # noqa: E402
from dynsys.orbits.returnmap import iterate_map  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
FIG = os.path.join(HERE, "..", "docs", "figures")
KEEP = 48  # impacts drawn per Γ for motions without sticking (after the itinerary)
TRANSIENT = 400  # impacts iterated before drawing them
COLORS = {"loss-of-sticking": "tab:blue", "period-doubling": "tab:red", "onset-of-sticking": "tab:green",
          "grazing": "tab:purple", "saddle-node": "tab:orange", "chaos-onset": "k", "lift-off": "0.5",
          "complex-boundary": "tab:brown"}


def attractor(gamma):
    """Impact phases (rad) and relative velocities (g/ω) of the motion from rest."""
    it = itinerary(gamma)
    if it.closed:
        return [x.phase for x in it.landings], [x.relative_velocity for x in it.landings]
    steps = iterate_map(it.landings[-1].phase, gamma, TRANSIENT + KEEP)[-KEEP:]
    return [s.phase for s in steps], [s.relative_velocity for s in steps]


def tables(cache):
    if cache and os.path.exists(cache):
        with open(cache) as fh:
            return [CascadeTable.from_dict(d) for d in json.load(fh)]
    out = [cascade(n) for n in (1, 2, 3)]
    if cache:
        with open(cache, "w") as fh:
            json.dump([t.to_dict() for t in out], fh)
    return out


def diagram(ax_phase, ax_w, gammas, tabs, xlim):
    G, P, W = [], [], []
    for g in gammas:
        ph, w = attractor(g)
        G += [g] * len(ph)
        P += ph
        W += w
    ax_phase.plot(G, P, ",", color="k", alpha=0.6, rasterized=True)
    ax_w.plot(G, np.abs(W), ",", color="k", alpha=0.6, rasterized=True)
    seen = set()
    for t in tabs:
        for p in t.points:
            if not (xlim[0] <= p.gamma <= xlim[1]):
                continue
            lab = p.kind if p.kind not in seen else None
            seen.add(p.kind)
            ls = ":" if not p.located else "-"
            for ax in (ax_phase, ax_w):
                ax.axvline(p.gamma, color=COLORS.get(p.kind, "0.3"), lw=0.7, ls=ls, alpha=0.8,
                           label=lab if ax is ax_phase else None)
    ax_phase.set_ylabel("impact phase ωt mod 2π (rad)")
    ax_phase.set_ylim(0, 2 * math.pi)
    ax_w.set_ylabel("|V⁻ − u| at impact (g/ω)")
    ax_w.set_xlabel("Γ = 4π²f²A/g")
    for ax in (ax_phase, ax_w):
        ax.set_xlim(*xlim)
    ax_phase.legend(loc="upper left", fontsize=7, ncol=4, framealpha=0.9)


def markdown(tabs):
    lines = []
    for t in tabs:
        lo, hi = t.gamma_range
        lines.append(f"\n**Band {t.band}** (Γ*_{t.band - 1} = {lo:.10f} < Γ ≤ Γ*_{t.band} = {hi:.10f})\n")
        lines.append("| Γ | kind | before | after | where |")
        lines.append("|---|---|---|---|---|")
        for p in t.points:
            g = f"{p.gamma:.12f}" if p.located else f"≈ {p.gamma:.3f} (estimate)"
            where = {"tau_s": f"landing {p.landing} at τ_s", "tau_e": f"landing {p.landing} at τ_e",
                     "tangency": f"flight {p.landing} tangent", "multiplier": "multiplier"}.get(p.edge, "")
            lines.append(f"| {g} | {p.kind} | {p.before} | {p.after} | {where} |")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=2500, help="Γ samples of the full diagram")
    ap.add_argument("--cache", default="/tmp/dynsys_cascade_tables.json")
    args = ap.parse_args()
    t0 = time.perf_counter()
    tabs = tables(args.cache)
    t1 = time.perf_counter()
    lo, hi = 1.0 + 1e-6, band_range(3)[1]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(11, 7), sharex=True)
    diagram(a1, a2, np.linspace(lo, hi, args.points), tabs, (1.0, hi))
    a1.set_title("Motion from rest: impact phases and impact velocities; lines: located bifurcations "
                 "(dotted: estimates)", fontsize=9)
    fig.tight_layout()
    fig.savefig(os.path.join(FIG, "cascade.png"), dpi=130)
    b2 = tabs[1]
    zlo = [p.gamma for p in b2.points if p.kind == "period-doubling"][0] - 0.05
    zhi = b2.gamma_range[1] + 0.02
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(11, 7), sharex=True)
    diagram(a1, a2, np.linspace(zlo, zhi, args.points), tabs, (zlo, zhi))
    a1.set_title("Band 2 after the flip: sticking, grazing, windows and the period-3 saddle-node", fontsize=9)
    fig.tight_layout()
    fig.savefig(os.path.join(FIG, "cascade_band2.png"), dpi=130)
    print(markdown(tabs))
    print(f"\n# cascade tables {t1 - t0:.1f} s (cached: {args.cache}); "
          f"diagrams {time.perf_counter() - t1:.1f} s; per-band: "
          + ", ".join(f"{t.band}: {t.elapsed_s:.1f} s" for t in tabs))


if __name__ == "__main__":
    main()
