"""``dynsys scene FILE.toml [--out DIR] [--workers N] [--no-progress] [--plan] [--json]``: run any scene."""

from __future__ import annotations

import os

from dynsys._validate import check_nonnegative_int

from dynsys._vocabulary import add

from . import budget_from_args, exit_code

NAME = "scene"

DEFAULT_OUT = "dynsys-scene-output"
"""Output folder of ``dynsys scene`` when --out is not given."""

HAS_WORKERS = True
"""The command runs worker processes (an interrupt says they were stopped)."""


def add_arguments(p) -> None:
    add(p, "file")
    add(p, "out", default=None, note="the output folder", default_text=f"./{DEFAULT_OUT}")
    add_run_arguments(p)


def add_run_arguments(p) -> None:
    """Options shared with ``dynsys paper``."""
    add(p, "workers", default=None, note="0: all cores, as in a scene", default_text="the scene's [run].workers")
    add(p, "no_progress")
    add(p, "plan")
    add(p, "json", note="describing what was written")
    add(p, "resume", note="the sweeps an interrupted run left in the output folder (docs/limits.md)")


def execute(scene, out_dir: str, args) -> int:
    """Plan and run ``scene``; print the plan (--plan), a JSON report (--json) or a summary."""
    from dynsys.explore.scenes import build_plan

    workers = args.workers
    if workers is not None:
        check_nonnegative_int("--workers", workers)
        if workers == 0:  # as [run].workers = 0: every core
            from dynsys.explore.sweeps import available_workers

            workers = available_workers()
    budget = budget_from_args(args)
    plan = build_plan(scene)
    if args.plan:
        if args.json:
            from dynsys.cli import emit_json

            emit_json(plan_to_dict(plan))
        else:
            print(format_plan(plan))
        return 0
    # limits, a writable folder and its lock are checked inside run(), before any computation
    rep = plan.run(out_dir, workers=workers, progress=False if args.no_progress else None,
                   resume=bool(getattr(args, "resume", False)), out_argument="--out", max_seconds=budget)
    if args.json:
        from dynsys.cli import emit_json

        emit_json({"scene": scene.source, "title": scene.title, "out_dir": os.path.abspath(out_dir),
                   "elapsed_s": rep.elapsed_s, "report": os.path.abspath(rep.report) if rep.report else None,
                   "files": [{"path": os.path.abspath(p), "what": w, "replaced": p in rep.replaced}
                             for p, w in rep.files],
                   "counts": rep.counts, "work": rep.work, "notes": rep.notes, "failures": rep.failures,
                   "status": rep.status.value})
    else:
        if rep.report:  # first line: the one file to open
            print(f"report: {os.path.abspath(rep.report)}")
        print(f"{scene.title}")
        print(rep.summary())
    return exit_code(rep.status)


def plan_to_dict(plan) -> dict:
    """The plan as JSON (``--plan --json``): the model, every computation with its parameters,
    engine and the outputs that need it, in execution order, and the memory estimate (bytes)."""
    from dynsys.engines.protocol import default_engine_name
    from dynsys.model.records import json_ready

    eff = plan.scene.effects
    comps = []
    for n, kw, eng, needed in _plan_rows(plan):
        comps.append({"computation": n[0], "parameters": json_ready(kw), "engine": eng, "needed_by": needed})
    return {"scene": plan.scene.source, "title": plan.scene.title,
            "model": {"effects": eff.to_dict(), "analysis_engine": default_engine_name(eff)},
            "computations": comps, "outputs": [n[1] for n in plan.graph if n[0] == "out"],
            "memory_bytes": plan.memory_estimate()}


def _plan_rows(plan):
    """(node, parameters, engine, outputs needing it) of every computation, in execution order."""
    from dynsys.explore.scenes import ANALYSIS_NODES, NODE_ENGINES

    for n in plan.computations():
        kw = dict(plan.graph.nodes[n]["kw"])
        eng = NODE_ENGINES.get(n[0], "—")
        if n[0] in ANALYSIS_NODES:  # the orbit searches' engine is built from the effects (drag: heyoka)
            from dynsys.engines.protocol import default_engine_name

            eng = default_engine_name(plan.scene.effects)
        if n[0] == "sweep":
            eng = "heyoka" if kw.get("engine") == "heyoka" else "lanes"
        needed = sorted({m[1] for m in plan.graph.successors(n) if m[0] == "out"}
                        | {m[0] for m in plan.graph.successors(n) if m[0] != "out"})
        yield n, kw, eng, needed


def format_plan(plan) -> str:
    """The plan as labelled rows: one computation per line with its parameters
    (``name=value``) and the outputs that need it, then the outputs."""
    comps = plan.computations()
    width = max((len(n[0]) for n in comps), default=0)
    from dynsys.engines.protocol import default_engine_name

    eff = plan.scene.effects
    drag = "no drag" if eff.drag is None else f"{eff.drag.law} drag {eff.drag.coefficient:g} (SI)"
    rows = [f"model: restitution r = {eff.restitution:g}, {drag} (effects selected: "
            f"{', '.join(eff.selected) or 'none, the paper’s model'}); analysis engine: {default_engine_name(eff)} "
            f"(the cheapest exact for these effects); each computation's engine below",
            f"plan: {len(comps)} computation(s), in execution order"]
    for n, kw, eng, needed in _plan_rows(plan):
        kw["engine"] = eng
        params = " ".join(f"{k}={list(v) if isinstance(v, tuple) else repr(v) if isinstance(v, str) else v}"
                          for k, v in kw.items())
        rows.append(f"  {n[0]:<{width}}  {params}" + (f"  -> {', '.join(needed)}" if needed else ""))
    rows.append("outputs: " + ", ".join(n[1] for n in plan.graph if n[0] == "out"))
    return "\n".join(rows)


def run(args) -> int:
    from dynsys.explore.scenes import load_scene

    scene = load_scene(args.file)
    return execute(scene, args.out or DEFAULT_OUT, args)
