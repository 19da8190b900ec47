"""``[outputs.restitution_gamma]``: the attractor over Γ at ``[effects] restitution`` (by
continuation along Γ), with the located flips of its period-1 cascade; and the computations the
other restitution outputs share."""

from __future__ import annotations

import json
import os

import numpy as np

from dynsys.explore.scenes.base import _FIGURE, Node, OutputKind, _ge, _isolated, _Key
from dynsys.explore.scenes.bifurcation import FIG_BYTES_PER_POINT


OPTIONS = {
    "resolution": _Key((int,), 0, _ge(0), "Γ values (0: [gamma].resolution)"),
    "transient": _Key((int,), 300, _ge(0), "map steps dropped per Γ"),
    "keep": _Key((int,), 120, _ge(1), "map steps plotted per Γ"),
    "file": _Key((str,), "restitution_gamma.png"),
}


def _restitution_cascade_task(r):
    """The period-1 cascade (dynsys.cascade with restitution: continuation and switching) at r."""
    from dynsys.config.effects import Effects
    from dynsys.orbits.bifurcation import cascade

    return cascade(effects=Effects(restitution=r))


def _node_restitution_cascades(ctx, deps, *, restitutions):
    """The period-1 cascade (:func:`_restitution_cascade_task`) at each r, isolated (it does not poll a budget)."""
    ctx.work["cascades"] += len(restitutions)
    return {r: _isolated(ctx, _restitution_cascade_task, r, desc="cascade r > 0") for r in restitutions}


def _node_restitution_diagram(ctx, deps, **kw):
    ctx.work["restitution_diagrams"] += 1
    return _isolated(ctx, _restitution_diagram_task, *kw.values(), desc="attractor diagram")


def _restitution_diagram_task(path, gamma, r, lo, hi, resolution, transient, keep):
    """Attractor along Γ (``path="gamma"``, at r) or along r (``path="r"``, at Γ), by continuation."""
    from dynsys.orbits.diagrams import attractor_diagram, diagram_start

    if path == "gamma":
        params = np.linspace(lo, hi, resolution)
        return attractor_diagram(params, lambda g: (g, r), diagram_start(lo, r), transient=transient, keep=keep)
    params = np.linspace(hi, lo, resolution)  # from large r, where the period-1 orbit lives, downwards
    return attractor_diagram(params, lambda x: (gamma, x), diagram_start(gamma, hi), transient=transient, keep=keep)


def _diagram_cost(plan, node, kw, nw, gmax):
    """What the computation will do, estimated before it runs (:meth:`Plan._cost`)."""
    n, t, k = int(kw["resolution"]), int(kw["transient"]), int(kw["keep"])
    which = "restitution_gamma" if kw["path"] == "gamma" else "restitution_r"
    arg, val = (f"outputs.{which}.transient", t) if t > k else (f"outputs.{which}.keep", k)
    return {"argument": arg, "value": val, "engine": "kernel", "impacts": n * (t + k),
            "bytes": n * k * (16 + FIG_BYTES_PER_POINT), "what": f"an attractor diagram of {n} points"}


def _write_restitution_tables(ctx, cascades, name):
    ctx.save_text(name, "period-1 cascade tables with restitution (points, Feigenbaum δ estimates)",
                  json.dumps({str(r): c.to_dict() for r, c in cascades.items()}, indent=1))


def _out_restitution_gamma(ctx, deps, *, key, opts):
    from dynsys.explore import restitution_plots

    diagram, cascades = deps[key[0]], deps[key[1]]
    (casc,) = cascades.values()
    ctx.save_figure(opts["file"], f"attractor over Γ at r = {casc.effects.restitution:g} (cascade into chaos)",
             lambda: restitution_plots.gamma_diagram(diagram, casc))
    _write_restitution_tables(ctx, cascades, os.path.splitext(opts["file"])[0] + "_cascade.json")


def diagram_node(plan, kw):
    return plan._add(("restitution_diagram", *kw.values()), _node_restitution_diagram, kw)


def cascades_r_node(plan, rs):
    return plan._add(("restitution_cascades", rs), _node_restitution_cascades, {"restitutions": rs})


def _plan(plan, scene, o, E):
    r = scene.effects.restitution
    kw = {"path": "gamma", "gamma": None, "r": r, "lo": scene.gamma["min"], "hi": scene.gamma["max"],
          "resolution": o["resolution"] or scene.gamma["resolution"], "transient": o["transient"], "keep": o["keep"]}
    d = diagram_node(plan, kw)
    c = cascades_r_node(plan, (r,))
    return (d, c), [d, c]


def _check(ck, kind, o, raw, info):
    if info["effects"].restitution == 0.0:
        ck.fail(("outputs", kind), raw, "needs [effects] restitution > 0")


KIND = OutputKind(name="restitution_gamma", options=OPTIONS, suffixes=_FIGURE, derived=("_cascade.json",),
                  effects=frozenset({"restitution"}), refused="follows the closed-form restitution map (no drag)",
                  title="restitution_gamma", plan=_plan, write=_out_restitution_gamma, check=_check)

NODES = {
    "restitution_cascades": Node(fn=_node_restitution_cascades, engine="kernel"),
    "restitution_diagram": Node(fn=_node_restitution_diagram, engine="kernel", cost=_diagram_cost),
}
