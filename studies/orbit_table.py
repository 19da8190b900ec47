"""Which orbit the dynamics have across Γ: scan, locate the changes, print a table.

Uses only the public API (find_orbit, classify).  Writes a Markdown table of
intervals (Γ from, Γ to, signature, case) to stdout and raw rows to
``docs/figures/orbit_scan.csv``; ``--plot`` draws docs/figures/orbit_scan.png.

    python studies/orbit_table.py [--step 0.005] [--lo 1.005] [--hi 11] [--refine 1e-7] [--plot]
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import time

import numpy as np

from dynsys.orbits.classification import classify
from dynsys.orbits.returnmap import find_orbit


PATTERN_KEY = (
    "Signature `<period>T:<pattern>`: the motion period in plate periods T, then one letter per "
    "collision of one period, `S` = the ball sticks to the plate after the collision, `I` = "
    "instantaneous (it leaves at once), rotated so that a sticking collision comes last. Case: the "
    "paper's Case I–IV (`dynsys.orbits.classification`), else \"other\". Rows are Γ intervals "
    "between located changes (studies/orbit_table.py)."
)
"""The key printed above the table (the letters are defined where the table uses them)."""


def label(g):
    o = find_orbit(float(g))
    return o.signature, classify(o).case, o


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--lo", type=float, default=1.005)
    ap.add_argument("--hi", type=float, default=11.0)
    ap.add_argument("--step", type=float, default=0.005)
    ap.add_argument("--refine", type=float, default=1e-7, help="bisection width of each change (0: none)")
    ap.add_argument("--max-refine-period", type=int, default=6,
                    help="refine only changes between orbits of period <= this (long-period windows: grid only)")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "docs", "figures"))
    ap.add_argument("--plot", action="store_true")
    ap.add_argument("--plot-only", action="store_true", help="redraw the figure from orbit_scan.csv")
    ap.add_argument("--multistart", default="", help="comma-separated Γ: check uniqueness of the attractor "
                    "from 8 random starts (phase, height, velocity, transient) each, then exit")
    a = ap.parse_args()
    if a.multistart:
        from dynsys import Start

        rng = np.random.default_rng(1)
        for g in (float(x) for x in a.multistart.split(",")):
            sigs = {}
            for k in range(8):
                st = (Start(phase=float(rng.uniform(0, 2 * math.pi)), height=float(rng.uniform(0, 3)),
                            velocity=float(rng.uniform(-3, 3))) if k % 2 else float(rng.uniform(0, 2 * math.pi)))
                o = find_orbit(g, start=st, transient=int(rng.integers(500, 4000)))
                sigs[o.signature] = sigs.get(o.signature, 0) + 1
            print(g, sigs, flush=True)
        return
    if a.plot_only:
        with open(os.path.join(a.out, "orbit_scan.csv")) as f:
            r = csv.reader(f)
            next(r)
            rows = [(float(g), s, c, float(l), int(p) if p not in ("", "None") else None, st)
                    for g, s, c, l, p, st in r]
        plot(rows, a.out)
        return
    t0 = time.time()
    gs = np.round(np.arange(a.lo, a.hi + 1e-12, a.step), 10)
    rows = []
    for g in gs:
        s, c, o = label(g)
        rows.append((float(g), s, c, o.multiplier, o.period, o.status))
    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(a.out, "orbit_scan.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["gamma", "signature", "case", "multiplier", "period", "status"])
        w.writerows(rows)
    # intervals of constant signature, with refined edges
    intervals = []
    start = rows[0][0]
    for i in range(1, len(rows) + 1):
        if i == len(rows) or rows[i][1] != rows[i - 1][1]:
            end = rows[i - 1][0]
            intervals.append([start, end, rows[i - 1][1], rows[i - 1][2], rows[i - 1][4]])
            if i < len(rows):
                start = rows[i][0]
    # refine the edge between consecutive intervals by bisection on the signature
    edges = []
    for k in range(len(intervals) - 1):
        lo, hi = intervals[k][1], intervals[k + 1][0]
        sl, sh = intervals[k][2], intervals[k + 1][2]
        pl, ph = intervals[k][4] or 99, intervals[k + 1][4] or 99
        if a.refine > 0 and max(pl, ph) <= a.max_refine_period:
            it = 0
            while hi - lo > a.refine and it < 60:
                mid = 0.5 * (lo + hi)
                s = label(mid)[0]
                if s == sl:
                    lo = mid
                elif s == sh:
                    hi = mid
                else:
                    break  # a third orbit in between: leave the bracket as is
                it += 1
        edges.append((lo, hi))
    print(PATTERN_KEY + "\n")
    print("| Γ from | Γ to | signature | case | period |")
    print("|---|---|---|---|---|")
    for k, iv in enumerate(intervals):
        g_from = edges[k - 1][1] if k > 0 else iv[0]
        g_to = edges[k][0] if k < len(edges) else iv[1]
        print(f"| {g_from:.7f} | {g_to:.7f} | {iv[2]} | {iv[3]} | {iv[4]} |")
    print(f"\n{len(rows)} grid points, {time.time() - t0:.0f} s")
    if a.plot:
        plot(rows, a.out)


def plot(rows, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 3.8))
    colors = {"I": "C0", "II": "C1", "III": "C2", "IV": "C3", "other": "0.55"}
    for case, col in colors.items():
        pts = [(g, p) for g, s, c, lam, p, st in rows if p and c == case]
        if pts:
            x, y = zip(*pts)
            ax.plot(x, y, "s", ms=2.5, color=col, label=f"case {case}")
    nc = [g for g, s, c, lam, p, st in rows if not p]
    if nc:
        ax.plot(nc, [0.7] * len(nc), "x", color="k", ms=5, label="not converged (period > 32)")
    ax.set_yscale("log", base=2)
    ax.set_yticks([1, 2, 3, 4, 5, 6, 8, 12, 16, 24, 32])
    ax.set_yticklabels(["1", "2", "3", "4", "5", "6", "8", "12", "16", "24", "32"])
    ax.set_ylim(0.6, 40)
    ax.set_xlabel("Γ")
    ax.set_ylabel("motion period T_p / T")
    ax.set_title("attracting orbit of the completely inelastic ball (find_orbit, ΔΓ = grid step)", fontsize=9)
    ax.legend(fontsize=7, ncol=6, loc="upper left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "orbit_scan.png"), dpi=130)


if __name__ == "__main__":
    main()
