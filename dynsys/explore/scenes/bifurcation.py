"""``[outputs.bifurcation]``: Fig. 1, a per-impact quantity against Γ from a sweep of the scene's
Γ range (dynsys.sweep), and the sweep's arrays beside it (``.npz``, ``dynsys.load``)."""

from __future__ import annotations

import os

from dynsys._validate import ParameterError
from dynsys.explore.scenes.base import (_BOTH, _FIGURE, Node, OutputKind, _drop_store, _eff, _eff_suffix, _ge,
                                       _in, _Key, _store_path, _workers)
from dynsys.model.records import Status


OPTIONS = {
    "quantity": _Key((str,), "rebound_velocity",
                     _in("rebound_velocity", "phase", "impact_phase", "impact_velocity", "relative_velocity"),
                     "per-impact quantity (dynsys.explore.sweeps.QUANTITIES; impact_phase: the other name of phase)"),
    "units": _Key((str,), "cm/s", _in("cm/s", "m/s", "g/omega")),
    "points": _Key((int,), 0, _ge(0), "last impacts plotted per Γ (0: all recorded)"),
    "resolution": _Key((int,), 0, _ge(0), "Γ values of the sweep (0: [gamma].resolution)"),
    "file": _Key((str,), "fig1_bifurcation.png"),
}


def _node_sweep(ctx, deps, *, resolution, impacts, transient, engine, chunk_size):
    from dynsys.explore.sweeps import sweep

    ctx.work["engine_sweeps" if engine == "heyoka" else "lane_sweeps"] += 1
    how = ("engine" if engine == "heyoka" else "lanes",) + (() if engine in ("kernel", "heyoka") else (engine,))
    store = _store_path(ctx, ("sweep", resolution, impacts, transient) + how + _eff_suffix(ctx.scene.effects))
    fresh = not os.path.exists(os.path.join(store, "manifest.json"))
    if not fresh and not ctx.resume:
        raise ParameterError("--resume", False,
                             f"an unfinished run (interrupted, or stopped by its time limit) left sweep chunks in "
                             f"{store}: run again with --resume "
                             "(API: resume=True) to continue it, or remove that folder to start again")
    res = sweep(ctx.scene.grid(resolution), n_impacts=impacts, transient=transient, engine=engine,
                chunk_size=chunk_size, executor=ctx.executor, workers=_workers(ctx), progress=ctx.progress,
                scene=ctx.scene.text, store=store, resume=ctx.resume, max_seconds=ctx.budget, effects=_eff(ctx))
    if not fresh:
        ctx.notes.append(f"sweep resumed from {store}: {res.message}")
    if res.status == Status.TIME_LIMIT:
        # the finished chunks stay in the store (not written out, not dropped): --resume continues
        from dynsys._budget import OutOfTime
        from dynsys.explore.sweeps import RESUME_NOTE

        raise OutOfTime(ctx.budget, [res.message.replace(f"; {RESUME_NOTE}", "")])  # Plan.run says how to resume
    if res.status != Status.COMPLETED:
        ctx.failures.append(f"sweep Γ resolution {resolution}: {res.status}: {res.message}")
    ctx.work["impacts"] += int(res.gamma.size) * (impacts + transient)
    return res


def _sweep_cost(plan, node, kw, nw, gmax):
    """What the computation will do, estimated before it runs (:meth:`Plan._cost`)."""
    from dynsys._limits import RECORD_BYTES_PER_IMPACT
    from dynsys.explore.sweeps import sweep_memory

    sc = plan.scene
    n, m, t = int(kw["resolution"]), int(kw["impacts"]), int(kw["transient"])
    pts = m
    if ("out", "bifurcation") in plan.graph.successors(node):
        pts = sc.outputs["bifurcation"]["points"] or m
    held = sweep_memory(n, m) + n * m * 3 * 8 + n * min(pts, m) * FIG_BYTES_PER_POINT
    lanes = kw["engine"] != "heyoka"
    if not lanes:
        held += min(nw, n) * (m + t) * RECORD_BYTES_PER_IMPACT
    # name the largest of the three factors of its length
    arg, val = max(((plan._resolution_key(node), n), ("run.impacts", m), ("run.transient", t)),
                   key=lambda kv: kv[1])
    return {"argument": arg, "value": val, "engine": "lanes" if lanes else "heyoka",
            "impacts": n * (m + t) / min(nw, n), "bytes": held, "what": f"a sweep of {n} Γ"}


def _sweep_limits(plan, node, kw, gmax):
    from dynsys._limits import check_engine_gamma

    check_engine_gamma("gamma.max", gmax, "heyoka" if kw["engine"] == "heyoka" else "lanes")


def _sweep_engine(result):
    if result is None:
        return "—", "—"
    if result.method == "lanes":
        return "lanes: vectorised closed-form impact map", "closed form + Newton to rounding"
    from dynsys.explore.scenes.base import _preset_of

    return "heyoka", _preset_of("heyoka")  # one heyoka run per Γ (sweep engine="heyoka")


def _out_bifurcation(ctx, deps, *, key, opts):
    from dynsys.explore import plot

    sw = deps[key]
    stem = os.path.splitext(opts["file"])[0]
    ctx.save_figure(opts["file"], f"Fig. 1: {opts['quantity'].replace('_', ' ')} vs Γ",
                    lambda: plot.fig1_bifurcation(sw, quantity=opts["quantity"], units=opts["units"],
                                                  points=opts["points"], drive=ctx.scene.drive(2.0), title=None))
    ctx.save(stem + ".npz", "sweep arrays with the scene text (dynsys.explore.sweeps.load_sweep)", sw.save)
    _drop_store(ctx, key)


def _sweep_table(sw) -> dict:
    return {"caption": "the sweep", "cards": True, "head": ["Γ values", "Γ range", "impacts recorded per Γ", "transient", "engine",
                                             "bracketing fallbacks", "status", "wall time", "worker CPU time"],
            "rows": [[str(sw.gamma.size), f"{sw.gamma.min():.6g} … {sw.gamma.max():.6g}", str(sw.n_impacts),
                      str(sw.transient), str(sw.engine), str(sw.fallbacks),
                      str(sw.status) + (f": {sw.message}" if sw.message else ""), f"{sw.elapsed_s:.3g} s",
                      f"{sw.worker_cpu_s:.3g} s"]]}


def _report(plan, rep, opts, res, results):
    return [_sweep_table(res)] if res is not None else []


def _plan(plan, scene, o, E):
    run = scene.run
    r = o["resolution"] or scene.gamma["resolution"]
    # the key names the sweep's route ("lanes", "engine": the chunk-store folders of before) and the
    # engine only where the route does not say it (the vectorised lanes)
    how = (run["method"],) + (() if run["engine"] in ("kernel", "heyoka") else (run["engine"],))
    dep = plan._add(("sweep", r, run["impacts"], run["transient"]) + how + E, _node_sweep,
                    {"resolution": r, "impacts": run["impacts"], "transient": run["transient"],
                     "engine": run["engine"], "chunk_size": run["chunk_size"]})
    return dep, [dep]


def _check_run(ck, kind, o, raw, info):
    run = info["run"]
    if info["effects"].drag is not None and run["engine"] != "heyoka":
        ck.fail(("run", "engine"), run["engine"], "the lanes of outputs.bifurcation have closed-form flights and no "
                "drag, and [effects] selects drag: set [run] engine = \"heyoka\" (the former spelling: method = "
                "\"engine\"; heyoka integrates the drag)")


KIND = OutputKind(name="bifurcation", options=OPTIONS, suffixes=_FIGURE, derived=(".npz",), effects=_BOTH,
                  title="Fig. 1: bifurcation diagram", plan=_plan, write=_out_bifurcation, check_run=_check_run,
                  report=_report)

NODES = {
    "sweep": Node(fn=_node_sweep, engine="lanes", scene_effects=True, cost=_sweep_cost, limits=_sweep_limits,
                  engine_of=_sweep_engine, words="Γ sweep of impacts (Fig. 1)", needed_by="bifurcation"),
}


FIG_BYTES_PER_POINT = 6 * 8
"""Bytes matplotlib holds per point of a bifurcation figure: x and y (float64), the
masked copies and the Agg path (see :meth:`Plan.memory_estimate`)."""
