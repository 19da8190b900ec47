"""``[outputs.basins]``: a basin image over take-off phase × velocity at one Γ (dynsys.basins),
resumable through a chunk store in the output folder."""

from __future__ import annotations

import json
import math
import os

import numpy as np

from dynsys.config.effects import Effects
from dynsys.explore.scenes.attractors import _attractor_table_html, _attractors_limits, _census_engine
from dynsys.explore.scenes.base import (_FIGURE, _NUM, Node, OutputKind, ParameterError, _drop_store, _ge, _Key, _pair,
                                       _pixels, _store_path, _workers)
from dynsys.model.records import Status


OPTIONS = {
    "gamma": _Key(_NUM, 0.0, lambda v: None if v == 0.0 or v > 1.0 else "must be > 1 (0: [gamma].value)",
                  "Γ of the image (0: [gamma].value)"),
    "phase": _Key((list,), [0.0, 2.0 * math.pi], _pair(), "take-off phases [lo, hi], rad"),
    "velocity": _Key((list,), [0.0, 2.0 * math.pi], _pair(0.0), "take-off relative velocities [lo, hi], g/ω"),
    "resolution": _Key((int, list), 256, _pixels, "pixels: n, or [n_phase, n_velocity]"),
    "steps": _Key((int,), 300, _ge(1), "bound on the map steps per pixel"),
    "file": _Key((str,), "basins.png"),
}


def _basin_store_key(gamma, phase, velocity, resolution, steps, r) -> tuple:
    """The chunk-store folder name parts of a basin image (flat: no spaces or brackets in the name)."""
    return ("basins", f"{gamma:.17g}", *(f"{x:.17g}" for x in (*phase, *velocity)), *resolution, steps, f"{r:.17g}")


def _node_basins(ctx, deps, *, gamma, phase, velocity, resolution, steps, r):
    """A basin image on the executor, resumable through a chunk store in the output folder."""
    from dynsys.explore.basins import basins

    store = _store_path(ctx, _basin_store_key(gamma, phase, velocity, resolution, steps, r))
    fresh = not os.path.exists(os.path.join(store, "manifest.json"))
    if not fresh and not ctx.resume:
        raise ParameterError("--resume", False,
                             f"an interrupted run left basin chunks in {store}: run again with --resume "
                             "(API: resume=True) to continue it, or remove that folder to start again")
    os.makedirs(os.path.dirname(store), exist_ok=True)
    img = basins(gamma, effects=Effects(restitution=r), phase=phase, velocity=velocity, resolution=resolution,
                 n_steps=steps, executor=ctx.executor, workers=_workers(ctx), progress=ctx.progress, store=store,
                 resume=ctx.resume, max_seconds=ctx.budget)
    if not fresh:
        ctx.notes.append(f"basin image resumed from {store}: {img.message}")
    if img.status != Status.COMPLETED:
        ctx.notes.append(f"basins at Γ = {gamma:g}: {img.status}: {img.message}")
    ctx.work["basin_pixels"] += int(img.labels.size)
    ctx.work["map_steps"] += img.steps_computed
    return img


def _basins_cost(plan, node, kw, nw, gmax):
    """What the computation will do, estimated before it runs (:meth:`Plan._cost`)."""
    from dynsys.explore.basins import DEFAULT_CHUNK_SIZE, basin_memory

    n, m = kw["resolution"]
    steps = int(kw["steps"])
    return {"argument": "outputs.basins.resolution", "value": n * m, "engine": "kernel",
            "impacts": n * m * steps / min(nw, n * m), "bytes": basin_memory(n * m, DEFAULT_CHUNK_SIZE, nw),
            "what": f"a basin image of {n}×{m} pixels"}


def _out_basins(ctx, deps, *, key, opts):
    from dynsys.explore import attractor_plots
    from dynsys.model.records import json_ready

    img = deps[key]
    stem = os.path.splitext(opts["file"])[0]
    ctx.save(opts["file"], f"basin image at Γ = {img.gamma:g} ({img.shape[0]}×{img.shape[1]} starts)",
             lambda tmp: attractor_plots.basin_figure(img, tmp))
    ctx.save_text(stem + ".json", "basin image: attractor table and settings (JSON)",
                  json.dumps(json_ready(img.to_dict()), indent=1, default=str))

    def npz(tmp):
        np.savez_compressed(tmp, labels=img.labels, steps=img.steps, period=img.period, phase=img.phase,
                            velocity=img.velocity, attractors=np.array(json.dumps(img.table(), default=str)))

    ctx.save(stem + ".npz", "basin image arrays (labels, steps, period; phase and velocity axes)", npz)
    _drop_store(ctx, _basin_store_key(img.gamma, opts["phase"], opts["velocity"], opts["resolution"], opts["steps"],
                                      img.effects.restitution))


def _report(plan, rep, opts, res, results):
    return [_attractor_table_html([res], basins=True)] if res is not None else []


def _plan(plan, scene, o, E):
    kw = {"gamma": o["gamma"], "phase": tuple(o["phase"]), "velocity": tuple(o["velocity"]),
          "resolution": tuple(o["resolution"]), "steps": o["steps"], "r": scene.effects.restitution}
    dep = plan._add(("basins", *kw.values()), _node_basins, kw)
    return dep, [dep]


def _check(ck, kind, o, raw, info):
    if o["gamma"] == 0.0:
        if info["value"] is None:
            ck.fail(("outputs", kind, "gamma"), None, "required when [gamma] is a range")
        o["gamma"] = info["value"]
    o["phase"], o["velocity"] = [float(x) for x in o["phase"]], [float(x) for x in o["velocity"]]
    o["resolution"] = [o["resolution"]] * 2 if isinstance(o["resolution"], int) else list(o["resolution"])


KIND = OutputKind(name="basins", options=OPTIONS, suffixes=_FIGURE, derived=(".json", ".npz"),
                  effects=frozenset({"restitution"}), refused="runs on the compiled closed-form step (no drag)",
                  title="Basins of attraction", plan=_plan, write=_out_basins, check=_check, report=_report)

NODES = {
    "basins": Node(fn=_node_basins, engine="kernel", cost=_basins_cost, limits=_attractors_limits,
                   engine_of=_census_engine, words="basin image (take-off phase × velocity)", needed_by="basins"),
}
