"""``[outputs.restitution_collapse]``: the located flips of the period-1 cascade against r, with the
closed form and the paper's r = 0 points (the r → 0 limit)."""

from __future__ import annotations

import os

from dynsys.explore.scenes.base import _FIGURE, OutputKind, _Key, _restitutions
from dynsys.explore.scenes.restitution_gamma import _write_restitution_tables, cascades_r_node


OPTIONS = {
    "restitutions": _Key((list,), [0.5, 0.2, 0.1, 0.05, 0.02, 0.01, 0.001, 1e-4, 1e-6], _restitutions),
    "file": _Key((str,), "restitution_collapse.png"),
}


def _out_restitution_collapse(ctx, deps, *, key, opts):
    from dynsys.explore import restitution_plots

    cascades = deps[key]
    ctx.save_figure(opts["file"], "period-1 cascade against r, and the paper's r = 0 flip",
             lambda: restitution_plots.collapse(cascades))
    _write_restitution_tables(ctx, cascades, os.path.splitext(opts["file"])[0] + ".json")


def _plan(plan, scene, o, E):
    dep = cascades_r_node(plan, tuple(float(x) for x in o["restitutions"]))
    return dep, [dep]


KIND = OutputKind(name="restitution_collapse", options=OPTIONS, suffixes=_FIGURE, derived=(".json",),
                  effects=frozenset({"restitution"}),
                  refused="computes cascades of the closed-form restitution map (no drag)",
                  title="restitution_collapse", plan=_plan, write=_out_restitution_collapse)
