"""``[outputs.chart]``: the (Γ, r) chart (dynsys.explore.chart.chart): fold and flip loci by
two-parameter continuation, the chattering and grazing boundaries, the accumulation of the cascade."""

from __future__ import annotations

import json
import math
import os

from dynsys.explore.chart import CHART_BOUNDARY_POINTS, CHART_MAX_PERIOD, CHART_SEED_RESTITUTION
from dynsys.explore.scenes.base import _FIGURE, _NUM, Node, OutputKind, _ge, _Key, _pair, _workers
from dynsys.explore.scenes.branches import BRANCH_POINT_BYTES
from dynsys.model.records import Status


OPTIONS = {
    "restitution": _Key((list,), [0.01, 0.95],
                        lambda v: _pair()(v) or (None if 0.0 < v[0] and v[1] < 1.0 else "must lie in (0, 1)"),
                        "r range [lo, hi] of the chart (it spans r: [effects] restitution is not used)"),
    "max_period": _Key((int,), CHART_MAX_PERIOD,
                       lambda v: None if v >= 1 and not v & (v - 1) else "must be a power of 2 (1, 2, 4, ...)",
                       "flip loci of the orbits of periods 1, 2, 4, ... up to this"),
    "boundary_points": _Key((int,), CHART_BOUNDARY_POINTS, _ge(1),
                            "r values where the chattering and grazing boundaries are located"),
    "seed_restitution": _Key(_NUM, CHART_SEED_RESTITUTION, lambda v: None if 0.0 < v < 1.0 else "must lie in (0, 1)",
                             "r of the cascade whose folds and flips start the loci (inside the range)"),
    "file": _Key((str,), "chart.png"),
}


def _node_chart(ctx, deps, *, lo, hi, max_period, boundary_points, seed_restitution):
    """The (Γ, r) chart (:func:`dynsys.explore.chart.chart`) on the scene's pool."""
    from dynsys.explore.chart import chart

    ch = chart(restitution=(lo, hi), max_period=max_period, boundary_points=boundary_points,
               seed_restitution=seed_restitution, max_seconds=ctx.budget, workers=_workers(ctx),
               executor=ctx.executor, progress=ctx.progress)
    ctx.work["charts"] += 1
    ctx.work["loci"] += len(ch.loci)
    if ch.status != Status.COMPLETED:
        ctx.notes.append(f"chart: {ch.status}: {ch.message}")
    return ch


def _chart_cost(plan, node, kw, nw, gmax):
    """What the computation will do, estimated before it runs (:meth:`Plan._cost`)."""
    from dynsys.orbits.continuation import ContinuationParameters

    # the seed cascade, the loci (one fold, log2(max_period) + 1 flips) and 2 boundary branches per
    # grid r: each at most max_steps points of (newton_max_iter + 1) corrections of one period;
    # only the loci are held (a boundary task returns its end point, not its branch)
    cp, nb, mp = ContinuationParameters(), int(kw["boundary_points"]), int(kw["max_period"])
    loci = 2 + mp.bit_length()
    curves = loci + 2 * nb
    points = curves * 2 * cp.max_steps
    return {"argument": "outputs.chart.boundary_points", "value": nb, "engine": "kernel",
            "impacts": points * (cp.newton_max_iter + 1) * 2 * mp / min(nw, curves),
            "bytes": loci * 2 * cp.max_steps * BRANCH_POINT_BYTES,
            "what": f"the (Γ, r) chart: {curves} loci and boundary branches, periods up to {2 * mp}"}


def _chart_engine(result):
    if result is None:
        return "—", "—"
    return (f"{result.engine}: two-parameter continuation of the loci (r spans its own range; "
            "[effects] restitution not used)", "loci and boundaries located on branches (precision per point)")


def _out_chart(ctx, deps, *, key, opts):
    from dynsys.explore import continuation_plots
    from dynsys.model.records import json_ready

    ch = deps[key]
    stem = os.path.splitext(opts["file"])[0]
    lo, hi = ch.restitution_range
    ctx.save(opts["file"], f"(Γ, r) chart: fold and flip loci, chattering and grazing boundaries, r in [{lo:g}, {hi:g}]",
             lambda tmp: continuation_plots.chart_figure(ch, tmp))
    ctx.save_text(stem + ".json", "the (Γ, r) chart: loci, boundaries, accumulation estimate (JSON)",
                  json.dumps(json_ready(ch.to_dict()), indent=1, default=str))


def _chart_tables_html(ch) -> list:
    """The loci (kind, orbit, r range, how each end ended) and the accumulation estimate."""
    rows = []
    for L in ch.loci:
        ends = "; ".join(f"{e.kind} at r = {e.parameter:.6g}" for e in L.ends) or L.message
        rows.append([L.kind, f"{L.signature} (period {L.period})", f"{L.r_range[0]:.6g} … {L.r_range[1]:.6g}",
                     ends, str(getattr(L.status, "value", L.status))])
    lo, hi = ch.restitution_range
    tabs = [{"caption": "loci in (Γ, r)", "id": "chart-loci", "cards": True,
             "head": ["locus", "orbit", "r range", "ends", "status"], "rows": rows,
             "note": f"r spans [{lo:g}, {hi:g}] (the chart's own range: [effects] restitution is not used); seed "
                     f"cascade at r = {ch.seed['restitution']:g}; status {ch.status.value}: {ch.message}"}]
    acc = ch.accumulation
    g = [x for x in acc["gamma"] if x is not None and math.isfinite(x)]
    d = [x for x in acc["delta"] if x is not None and math.isfinite(x)]
    if g:
        row = [str(len(acc["r"])), f"{min(acc['r']):.6g} … {max(acc['r']):.6g}", f"{min(g):.8g} … {max(g):.8g}",
               f"{min(d):.6g} … {max(d):.6g}" if d else "—", ", ".join(str(p) for p in acc["from_periods"])]
    else:
        row = ["0", "—", "—", "—", "none: fewer than three flip loci (raise max_period)"]
    tabs.append({"caption": "accumulation of the cascade Γ∞(r), from the last three flip loci",
                 "id": "chart-accumulation", "head": ["r values", "r range", "Γ∞", "δ_r", "from the flip loci of periods"],
                 "rows": [row]})
    return tabs


def _report(plan, rep, opts, res, results):
    return list(_chart_tables_html(res)) if res is not None else []


def _plan(plan, scene, o, E):
    kw = {"lo": o["restitution"][0], "hi": o["restitution"][1], "max_period": o["max_period"],
          "boundary_points": o["boundary_points"], "seed_restitution": o["seed_restitution"]}
    dep = plan._add(("chart", *kw.values()), _node_chart, kw)
    return dep, [dep]


def _check(ck, kind, o, raw, info):
    o["restitution"] = [float(x) for x in o["restitution"]]
    if not o["restitution"][0] <= o["seed_restitution"] <= o["restitution"][1]:
        ck.fail(("outputs", kind, "seed_restitution"), o["seed_restitution"],
                f"must lie in outputs.chart.restitution = {o['restitution']!r}")


KIND = OutputKind(name="chart", options=OPTIONS, suffixes=_FIGURE, derived=(".json",),
                  effects=frozenset({"restitution"}),  # allowed, not used: the chart spans r (its own range)
                  refused="spans r on the compiled closed-form step (no drag)", title="The (Γ, r) chart", plan=_plan,
                  write=_out_chart, check=_check, report=_report)

NODES = {
    "chart": Node(fn=_node_chart, engine="kernel", cost=_chart_cost, engine_of=_chart_engine,
                  words="(Γ, r) chart: fold and flip loci by two-parameter continuation, chattering and grazing boundaries",
                  needed_by="chart"),
}
