"""``[outputs.restitution_r]``: the attractor over r at a fixed Γ (by continuation along r)."""

from __future__ import annotations

from dynsys.explore.scenes.base import _FIGURE, _NUM, OutputKind, _ge, _gt, _Key, _unit_interval
from dynsys.explore.scenes.restitution_gamma import diagram_node


OPTIONS = {
    "gamma": _Key(_NUM, 1.6, _gt(1), "Γ of the diagram"),
    "r_min": _Key(_NUM, 0.2, _unit_interval),
    "r_max": _Key(_NUM, 0.9, _unit_interval),
    "resolution": _Key((int,), 300, _ge(2), "r values"),
    "transient": _Key((int,), 200, _ge(0)),
    "keep": _Key((int,), 80, _ge(1)),
    "file": _Key((str,), "restitution_r.png"),
}


def _out_restitution_r(ctx, deps, *, key, opts):
    from dynsys.explore import restitution_plots

    ctx.save_figure(opts["file"], f"attractor over r at Γ = {opts['gamma']:g}",
             lambda: restitution_plots.r_diagram(deps[key], opts["gamma"]))


def _plan(plan, scene, o, E):
    kw = {"path": "r", "gamma": o["gamma"], "r": None, "lo": o["r_min"], "hi": o["r_max"],
          "resolution": o["resolution"], "transient": o["transient"], "keep": o["keep"]}
    dep = diagram_node(plan, kw)
    return dep, [dep]


def _check(ck, kind, o, raw, info):
    if not o["r_min"] < o["r_max"]:
        ck.fail(("outputs", kind, "r_max"), o["r_max"], f"must be > r_min = {o['r_min']!r}")


KIND = OutputKind(name="restitution_r", options=OPTIONS, suffixes=_FIGURE, effects=frozenset({"restitution"}),
                  refused="follows the closed-form restitution map (no drag)", title="restitution_r", plan=_plan,
                  write=_out_restitution_r, check=_check)
