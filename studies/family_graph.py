"""The orbit-family graph of bands 1-3: nodes are families, edges bifurcations.

Writes docs/figures/family_graph.png, family_graph.json (node-link) and
family_graph.graphml.  Uses only the public API (dynsys.orbits.bifurcation).  Reuses
the tables cached by studies/cascade.py if present.

    python studies/family_graph.py [--cache FILE]
"""

from __future__ import annotations

import argparse
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import networkx as nx  # noqa: E402

from dynsys.orbits.bifurcation import family_graph, graph_to_json, write_graphml  # noqa: E402

from cascade import tables  # noqa: E402  (studies/cascade.py: the same cached cascade tables)

HERE = os.path.dirname(os.path.abspath(__file__))
FIG = os.path.join(HERE, "..", "docs", "figures")
EDGE_COLORS = {"lift-off": "0.5", "loss-of-sticking": "tab:blue", "period-doubling": "tab:red",
               "onset-of-sticking": "tab:green", "grazing": "tab:purple", "saddle-node": "tab:orange",
               "complex-boundary": "tab:brown"}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cache", default="/tmp/dynsys_cascade_tables.json")
    args = ap.parse_args()
    G = family_graph(tables(args.cache))
    with open(os.path.join(FIG, "family_graph.json"), "w") as fh:
        fh.write(graph_to_json(G))
    write_graphml(G, os.path.join(FIG, "family_graph.graphml"))
    # layout: x = order along Γ (the families form a chain), y alternates to make room for labels
    order = list(nx.topological_sort(G))
    # one row per band (a family that starts a band is drawn in it), x = order in the band
    pos, count = {}, {}
    for n in order:
        b = max(G.nodes[n]["band"], 1)
        i = count.get(b, 0)
        count[b] = i + 1
        pos[n] = (1.25 * i, -2.0 * b + (i % 2) * 0.75)
    fig, ax = plt.subplots(figsize=(15, 8))
    for u, v, d in G.edges(data=True):
        x0, y0 = pos[u]
        x1, y1 = pos[v]
        ax.annotate("", xy=(x1, y1), xytext=(x0, y0),
                    arrowprops=dict(arrowstyle="->", color=EDGE_COLORS.get(d["kind"], "k"), lw=1.4))
        ax.text(0.5 * (x0 + x1), 0.5 * (y0 + y1) - 0.12, f"{d['gamma']:.4f}", fontsize=6, ha="center",
                color=EDGE_COLORS.get(d["kind"], "k"))
    for n in order:
        a = G.nodes[n]
        x, y = pos[n]
        lab = "rest" if n == "rest" else (
            f"{a['signature']}\n[{a['gamma_lo']:.3f}, {a['gamma_hi']:.3f}]" if not a["complex"]
            else f"complex ({a['n_windows']} windows)\n[{a['gamma_lo']:.3f}, {a['gamma_hi']:.3f}]")
        face = "0.85" if a.get("complex") else ["w", "#e8f0ff", "#e8ffe8", "#fff0e0"][a["band"] % 4]
        ax.text(x, y, lab, ha="center", va="center", fontsize=6.5,
                bbox=dict(boxstyle="round", fc=face, ec="0.4"))
    for k, c in EDGE_COLORS.items():
        ax.plot([], [], color=c, label=k)
    ax.legend(loc="lower right", fontsize=7, ncol=4)
    ax.set_xlim(-0.8, 1.25 * max(count.values()) - 0.4)
    ax.set_ylim(-6.6, -0.8)
    for b in count:
        ax.text(-0.7, -2.0 * b + 0.35, f"band {b}", fontsize=9, ha="right", rotation=90, va="center")
    ax.axis("off")
    ax.set_title("Orbit families of the motion from rest (signature = period T : collision pattern, "
                 "Γ interval) and the bifurcations between them (Γ on the arrows)", fontsize=9)
    fig.tight_layout()
    fig.savefig(os.path.join(FIG, "family_graph.png"), dpi=140)
    print(f"{G.number_of_nodes()} families, {G.number_of_edges()} bifurcation edges")


if __name__ == "__main__":
    main()
