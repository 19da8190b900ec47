"""``[outputs.return_map]``: the return map φₙ₊₁ against φₙ at given Γ, from the compiled lanes."""

from __future__ import annotations

import numpy as np

from dynsys.explore.scenes.base import _FIGURE, Node, OutputKind, _eff, _ge, _isolated, _Key
from dynsys.explore.scenes.bifurcation import FIG_BYTES_PER_POINT


OPTIONS = {
    "gammas": _Key((list,), [], None),
    "impacts": _Key((int,), 400, _ge(2)),
    "transient": _Key((int,), 200, _ge(0)),
    "file": _Key((str,), "return_map.png"),
}


def _lanes_task(gammas, impacts, transient, effects=None):
    from dynsys.explore.sweeps import run_lanes

    return run_lanes(np.asarray(gammas), n_impacts=impacts, transient=transient, effects=effects)


def _node_return_map(ctx, deps, *, gammas, impacts, transient):
    ctx.work["lane_sweeps"] += 1
    return _isolated(ctx, _lanes_task, tuple(gammas), impacts, transient, _eff(ctx), desc="return map")


def _return_map_cost(plan, node, kw, nw, gmax):
    """What the computation will do, estimated before it runs (:meth:`Plan._cost`)."""
    from dynsys.explore.sweeps import sweep_memory

    gs, m, t = kw["gammas"], int(kw["impacts"]), int(kw["transient"])
    arg = "outputs.return_map.transient" if t > m else "outputs.return_map.impacts"
    return {"argument": arg, "value": t if t > m else m, "engine": "lanes", "impacts": len(gs) * (m + t),
            "bytes": sweep_memory(len(gs), m) + len(gs) * m * FIG_BYTES_PER_POINT,
            "what": f"return maps at {len(gs)} Γ"}


def _return_map_limits(plan, node, kw, gmax):
    from dynsys._limits import check_engine_gamma

    for g in kw["gammas"]:
        check_engine_gamma("outputs.return_map.gammas", g, "lanes")


def _out_return_map(ctx, deps, *, key, opts):
    from dynsys.explore import plot

    ctx.save_figure(opts["file"], "return map φₙ₊₁ vs φₙ", lambda: plot.return_map(deps[key]))


def _plan(plan, scene, o, E):
    dep = plan._add(("return_map", tuple(o["gammas"]), o["impacts"], o["transient"]) + E, _node_return_map,
                    {"gammas": tuple(o["gammas"]), "impacts": o["impacts"], "transient": o["transient"]})
    return dep, [dep]


KIND = OutputKind(name="return_map", options=OPTIONS, suffixes=_FIGURE, effects=frozenset({"restitution"}),
                  refused="runs on the compiled lanes (closed-form flights, no drag)",
                  title="Return map", plan=_plan, write=_out_return_map)

NODES = {
    "return_map": Node(fn=_node_return_map, engine="lanes", scene_effects=True, cost=_return_map_cost,
                       limits=_return_map_limits, words="return map iterates", needed_by="return_map",
                       engine_of=lambda res: ("lanes: vectorised closed-form impact map",
                                              "closed form + Newton to rounding")),
}
