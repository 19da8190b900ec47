"""``[outputs.family_graph]``: the orbit-family graph of the cascade tables (networkx), drawn and
written as GraphML and node-link JSON."""

from __future__ import annotations

import math
import os

from dynsys.explore.scenes.base import _BOTH, _FIGURE, Node, OutputKind, _bands, _Key, _only
from dynsys.explore.scenes.cascade import _bifurcation_module, cascades_node


OPTIONS = {
    "bands": _Key((list,), [1, 2], _bands),
    "file": _Key((str,), "family_graph.png"),
}


def _node_family_graph(ctx, deps, *, bands):
    bif, why = _bifurcation_module()
    tables = _only(deps)
    if bif is None or not hasattr(bif, "family_graph") or any(tables[b] is None for b in bands):
        ctx.notes.append(f"family graph: {why or 'no cascade tables or no dynsys.orbits.bifurcation.family_graph()'}")
        return None
    ctx.work["family_graphs"] += 1
    return bif.family_graph([tables[b] for b in bands])


def _out_family_graph(ctx, deps, *, key, opts):
    from dynsys.explore import plot

    G = deps[key]
    if G is None:
        return
    ctx.save_figure(opts["file"], "orbit-family graph (dynsys.orbits.bifurcation)", lambda: plot.family_graph(G))
    stem = os.path.splitext(opts["file"])[0]
    bif, _ = _bifurcation_module()
    try:
        ctx.save(stem + ".graphml", "orbit-family graph (GraphML)", lambda tmp: bif.write_graphml(G, tmp))
    except Exception as exc:  # pragma: no cover - depends on the bifurcation module
        ctx.notes.append(f"family graph GraphML not written: {exc}")
    if hasattr(bif, "graph_to_json"):
        ctx.save_text(stem + ".json", "orbit-family graph (node-link JSON)", bif.graph_to_json(G))


def _family_table_html(G) -> dict:
    def name(n):
        a = G.nodes[n]
        if n == "rest":
            return "rest"
        return f"{a.get('signature', n)} [{float(a['gamma_lo']):.5f}, {float(a['gamma_hi']):.5f}]"

    rows = [[name(u), name(v), str(a.get("kind", "")), f"{float(a.get('gamma', math.nan)):.12f}"]
            for u, v, a in sorted(G.edges(data=True), key=lambda e: float(e[2].get("gamma", 0.0)))]
    return {"caption": f"edges of the graph ({G.number_of_nodes()} families, {G.number_of_edges()} bifurcations)",
            "head": ["from family (Γ interval)", "to family (Γ interval)", "bifurcation", "Γ"], "rows": rows,
            "numeric": {3}, "nowrap": {2}}


def _report(plan, rep, opts, res, results):
    return [_family_table_html(res)] if res is not None else []


def _plan(plan, scene, o, E):
    bands = tuple(o["bands"])
    c = cascades_node(plan, bands, E)
    dep = plan._add(("family_graph", bands) + E, _node_family_graph, {"bands": bands}, [c])
    return dep, [dep]


KIND = OutputKind(name="family_graph", options=OPTIONS, suffixes=_FIGURE, derived=(".graphml", ".json"), effects=_BOTH,
                  title="Orbit-family graph", plan=_plan, write=_out_family_graph, report=_report)

NODES = {
    "family_graph": Node(fn=_node_family_graph, engine="—", words="orbit-family graph", needed_by="family_graph",
                         engine_of=lambda res: ("from the tables above (no integration)", "—")),
}
