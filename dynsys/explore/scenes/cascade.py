"""``[outputs.cascade]``: the located bifurcation points of bands of the cascade from rest (dynsys.cascade),
as a markdown table and a staircase figure."""

from __future__ import annotations

import os

from dynsys.explore.scenes.base import _BOTH, Node, OutputKind, _bands, _eff, _Key, _warm_analysis, _workers
from dynsys.model.records import Status


OPTIONS = {
    "bands": _Key((list,), [1, 2], _bands),
    "file": _Key((str,), "cascade.md"),
}


def _bifurcation_module():
    try:
        from dynsys.orbits import bifurcation
    except ImportError as exc:
        return None, f"dynsys.orbits.bifurcation is not available ({exc})"
    return bifurcation, ""


def _cascade_task(band, effects=None):
    """Worker task: one band's cascade table (dynsys.orbits.bifurcation.cascade) with the scene's effects."""
    from dynsys.orbits import bifurcation

    return bifurcation.cascade(int(band), effects=effects)


def _node_cascades(ctx, deps, *, bands):
    from dynsys.explore.sweeps import map_tasks

    bif, why = _bifurcation_module()
    if bif is None or not hasattr(bif, "cascade"):
        ctx.notes.append(f"cascade: {why or 'dynsys.orbits.bifurcation has no cascade()'}")
        return {b: None for b in bands}
    ctx.work["cascades"] += len(bands)
    res = map_tasks(_cascade_task, [(b, _eff(ctx)) for b in bands], executor=ctx.executor, workers=_workers(ctx),
                    progress=ctx.progress, desc="cascades", unit="band", max_seconds=ctx.budget, warm=_warm_analysis)
    return dict(zip(bands, res))


def _out_cascade(ctx, deps, *, key, opts):
    from dynsys.explore.plot import cascade_points

    got = deps[key]
    tables = [(b, got[b]) for b in opts["bands"]]
    lines = ["# Bifurcation cascade", "", "| band | Γ | kind | before | after |", "|---|---|---|---|---|"]
    have = False
    for b, t in tables:
        for pt in cascade_points(t):
            have = True
            lines.append(f"| {b} | {pt['gamma']:.12f} | {pt['kind']} | {pt['before']} | {pt['after']} |")
    if not have:
        lines.append("| – | – | cascade not available | – | – |")
    ctx.save_text(opts["file"], "cascade table (dynsys.orbits.bifurcation)", "\n".join(lines) + "\n")
    from dynsys.explore import plot

    if have and hasattr(plot, "cascade"):
        ctx.save_figure(os.path.splitext(opts["file"])[0] + ".png", "cascade figure",
                        lambda: plot.cascade([t for _, t in tables]))


def _closed_forms():
    from dynsys.orbits import bifurcation as bif

    return {"loss-of-sticking": bif.loss_of_sticking_gamma, "period-doubling": bif.period_doubling_gamma,
            "onset-of-sticking": bif.onset_of_sticking_gamma, "grazing": bif.grazing_gamma}


def _cascade_table_html(got: dict, bands, cascade_points) -> dict:
    """Located points; where a band has one point of a kind with a closed form, that form beside it."""
    forms = _closed_forms()
    rows = []
    status = []
    for b in bands:
        t = got.get(b)
        pts = cascade_points(t)
        for p in pts:
            same = [q for q in pts if q["kind"] == p["kind"]]
            cf, diff = "—", "—"
            if p["kind"] in forms and len(same) == 1:
                x = forms[p["kind"]](int(b))
                cf, diff = f"{x:.12f}", f"{p['gamma'] - x:+.1e}"
            rows.append([str(b), f"{p['gamma']:.12f}", str(p["kind"]), str(p["before"]), str(p["after"]), cf, diff])
        if t is None:
            status.append(f"band {b}: not available")
        elif not Status(getattr(t, "status", Status.COMPLETED)).ok:
            status.append(f"band {b}: {t.status} ({t.message})")
    from dynsys.orbits.bifurcation import ROOT_XTOL

    note = (f"Located points are roots of smooth event functions (brentq to {ROOT_XTOL:g} in Γ); the closed form is the "
            "band's formula for that kind (dynsys.orbits.bifurcation) where the band has one point of the kind. " +
            (" ".join(status) if status else "All bands complete."))
    return {"caption": "located bifurcation points", "id": "cascade-table",
            "head": ["band", "Γ (located)", "kind", "before", "after", "Γ (closed form)", "located − closed form"],
            "rows": rows, "note": note, "numeric": {1, 5, 6}, "nowrap": {2, 3, 4}}


def _cascades_engine(result):
    from dynsys.orbits.bifurcation import ROOT_XTOL

    return "closed-form impact map + brentq", f"roots to ROOT_XTOL = {ROOT_XTOL:g} in Γ"


def _report(plan, rep, opts, res, results):
    if not res:
        return []
    from dynsys.explore.plot import cascade_points

    return [_cascade_table_html(res, opts["bands"], cascade_points)]


def cascades_node(plan, bands, E):
    return plan._add(("cascades", bands) + E, _node_cascades, {"bands": bands})


def _plan(plan, scene, o, E):
    dep = cascades_node(plan, tuple(o["bands"]), E)
    return dep, [dep]


KIND = OutputKind(name="cascade", options=OPTIONS, suffixes=(".md",), derived=(".png",), effects=_BOTH,
                  title="Bifurcation cascade", plan=_plan, write=_out_cascade, report=_report, draws=True)

NODES = {
    "cascades": Node(fn=_node_cascades, engine="kernel", scene_effects=True, analysis=True, engine_of=_cascades_engine,
                     words="bifurcation cascade per band", needed_by="cascade or family_graph"),
}
