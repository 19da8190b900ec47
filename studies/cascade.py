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

from dynsys.orbits.bifurcation import BifurcationPoint, CascadeTable, band_range, cascade, itinerary  # noqa: E402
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
    """The cascade tables of bands 1-3, each refined by :func:`refine_complex` (cached)."""
    if cache and os.path.exists(cache):
        with open(cache) as fh:
            return [CascadeTable.from_dict(d) for d in json.load(fh)]
    out = [refine_complex(cascade(n)) for n in (1, 2, 3)]
    if cache:
        with open(cache, "w") as fh:
            json.dump([t.to_dict() for t in out], fh)
    return out


_KINDS = {"flip": "period-doubling", "fold": "saddle-node", "loss-of-sticking": "loss-of-sticking",
          "onset-of-sticking": "onset-of-sticking", "grazing": "grazing"}


def refine_complex(table):
    """``table`` with each simple family that the 5e-3 scan missed at the edge of a complex region put back.

    A located point whose orbit past it (``after``) is simple (at most ``MAX_SIMPLE_IMPACTS``
    collisions per period) but is followed by a ``complex`` family has that orbit living for
    less than the scan step (band 2: 4T:III for 2.5e-4 after the loss of sticking at 7.2201).  It is
    continued from the family below the point up through the point (``continue_orbit``, through
    nonsmooth events and switched at flips), and the end of its segment — the event where it leaves,
    located on the branch — splits the complex family: the simple family up to the event, then the
    complex region from it.  So the table's rows and the family graph name the same families."""
    import dataclasses

    from dynsys.orbits.bifurcation import MAX_SIMPLE_IMPACTS, Family
    from dynsys.orbits.continuation import continue_orbit
    from dynsys.orbits.returnmap import find_orbit

    fams, pts = list(table.families), list(table.points)
    k = 0
    while k + 1 < len(fams):  # bounded: each pass moves on by one family (a split adds one, passed next)
        k += 1
        f, below = fams[k], fams[k - 1]
        if f.signature != "complex" or below.signature == "complex":
            continue
        p = next((q for q in pts if q.located and abs(q.gamma - f.gamma_lo) <= 1e-9), None)
        if p is None or p.after in ("complex", below.signature) or len(p.after.split(":")[-1]) > MAX_SIMPLE_IMPACTS:
            continue
        seed = find_orbit(0.5 * (below.gamma_lo + below.gamma_hi))
        if not (seed.converged and seed.signature == below.signature):
            continue
        br = continue_orbit(seed, "gamma", (seed.gamma, f.gamma_hi), direction="up", max_segments=8)
        seg = next((i for i, sg in enumerate(br.segments) if sg.signature == p.after), None)
        if seg is None:
            continue
        ends = [sp for sp in br.special_points if sp.segment == seg and sp.kind in _KINDS
                and sp.parameter > p.gamma + 1e-12]
        if not ends:
            continue
        e = min(ends, key=lambda sp: sp.parameter)
        nxt = next((br.segments[i].signature for i, sg in enumerate(br.segments)
                    if sg.joined_by is not None and br.special_points[sg.joined_by] is e), "complex")
        if e.kind == "flip":
            nxt = next((sg.signature for sg in br.segments if sg.parent == seg and sg.period == 2 * br.segments[
                seg].period), nxt)
        fams[k:k + 1] = [Family(signature=p.after, gamma_lo=p.gamma, gamma_hi=e.parameter, band=f.band),
                         dataclasses.replace(f, gamma_lo=e.parameter)]
        pts.append(BifurcationPoint(gamma=e.parameter, kind=_KINDS[e.kind], before=p.after, after=nxt, located=True,
                                    uncertainty=e.precision, edge="multiplier" if e.kind in ("flip", "fold") else "",
                                    phase=e.state[0], detail=f"located on the continued branch of {p.after} "
                                                             f"(studies/cascade.py refine_complex): {e.detail}"))
    pts.sort(key=lambda q: q.gamma)
    return dataclasses.replace(table, families=tuple(fams), points=tuple(pts))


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
