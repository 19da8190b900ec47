"""``[outputs.layer]``: the layer itself, a 1-D event-driven column of N grains per (Γ, N, e, seed)
(dynsys.layer_sweep), its P and E₀ against Γ beside the single ball's."""

from __future__ import annotations

import contextlib
import os

from dynsys.explore.scenes.base import (_FIGURE, _NUM, Node, OutputKind, ParameterError, _ge, _grain_counts, _Key,
                                       _restitutions_closed, _store_path, _workers)
from dynsys.explore.scenes.scans import _node_energy, orbits_node
from dynsys.model.records import Status


OPTIONS = {
    "resolution": _Key((int,), 0, _ge(0), "Γ values (0: [gamma].resolution)"),
    "n_grains": _Key((list,), [10, 100], _grain_counts, "numbers of grains N"),
    "e": _Key((list,), [], _restitutions_closed, "inter-grain restitutions (empty: [system].e)"),
    "cycles": _Key((int,), 100, _ge(1), "plate cycles recorded per run"),
    "transient_cycles": _Key((int,), 50, _ge(0), "plate cycles run before recording"),
    "seeds": _Key((int,), 1, _ge(1), "runs per (Γ, N, e) with different random start velocities"),
    "restitution": _Key(_NUM, 0.0, lambda v: None if 0.0 <= v <= 1.0 else "must lie in [0, 1]",
                        "grain-plate restitution r"),
    "contact_time_s": _Key(_NUM, 1e-5, _ge(0), "TC contact duration t_c, s (0: no TC model)"),
    "spread_m_s": _Key(_NUM, 0.0, _ge(0), "random start velocities about the plate's, m/s"),
    "file": _Key((str,), "layer.png"),
}


def _node_layer(ctx, deps, *, resolution, n_grains, e, cycles, transient_cycles, seeds, restitution, contact_time,
                spread):
    """The layer itself over the scene's Γ grid (:func:`dynsys.explore.layer_sweeps.layer_sweep`), resumable."""
    import shutil

    from dynsys.explore.layer_sweeps import layer_sweep

    sc = ctx.scene
    node = ("layer", resolution, n_grains, e, cycles, transient_cycles, seeds, restitution, contact_time, spread)
    store = _store_path(ctx, node)
    fresh = not os.path.exists(os.path.join(store, "manifest.json"))
    if not fresh and not ctx.resume:
        raise ParameterError("--resume", False,
                             f"an interrupted run left layer chunks in {store}: run again with --resume "
                             "(API: resume=True) to continue it, or remove that folder to start again")
    res = layer_sweep(sc.grid(resolution), n_grains=n_grains, e=e, seeds=seeds, executor=ctx.executor,
                      workers=_workers(ctx), progress=ctx.progress, store=store, resume=ctx.resume, cycles=cycles,
                      transient_cycles=transient_cycles, restitution=restitution, contact_time=contact_time,
                      spread=spread, lam=sc.grains.lam, m=sc.grains.m, frequency_hz=sc.drive_kw["frequency_hz"],
                      g=sc.drive_kw["g"])
    ctx.work["layer_runs"] += int(res.scalars[..., 0].size)
    if res.status != Status.COMPLETED:
        ctx.failures.append(f"layer sweep: {res.status}: {res.message}")
    shutil.rmtree(store, ignore_errors=True)  # the figure and table below hold the result
    with contextlib.suppress(OSError):
        os.rmdir(os.path.dirname(store))
    return res


def _out_layer(ctx, deps, *, key, opts):
    from dynsys.explore import plot
    from dynsys.explore.layer_sweeps import LAYER_SCALARS

    sw = deps[key[0]]
    ball = deps[key[1]]["rows"] if len(key) > 1 else []
    ctx.save_figure(opts["file"], "the layer itself (1-D column) beside the ball: P and E₀ vs Γ",
             lambda: plot.layer_energy(sw, ball))
    cols = [k for k in LAYER_SCALARS if k != "status"]
    lines = ["gamma,n_grains,e,seed,status," + ",".join(cols)]
    st = sw.statuses()
    for i, g in enumerate(sw.gamma):
        for j, n in enumerate(sw.n_grains):
            for m, e in enumerate(sw.e):
                for r in sw.seed:
                    vals = ",".join(repr(float(sw.get(c)[i, j, m, r])) for c in cols)
                    lines.append(f"{float(g)!r},{int(n)},{float(e)!r},{int(r)},{st[i, j, m, r].value},{vals}")
    ctx.save_text(os.path.splitext(opts["file"])[0] + ".csv",
                  "layer runs per (Γ, N, e, seed): powers per grain ((g/ω)²/rad, W), temperature ((g/ω)², J), "
                  "period, counts", "\n".join(lines) + "\n")


def _layer_table(sw) -> dict:
    """One row per (N, e): the layer's P and E₀ range over Γ, its periods, and how the runs ended."""
    import numpy as np

    rows = []
    st = sw.statuses()
    for j, n in enumerate(sw.n_grains):
        for m, e in enumerate(sw.e):
            P = sw.get("power_input_W")[:, j, m, :]
            E = sw.get("temperature_J")[:, j, m, :]
            per = sw.get("period")[:, j, m, :]
            ok = sum(s == Status.COMPLETED for s in st[:, j, m, :].ravel())
            rows.append([str(int(n)), f"{e:g}", f"{np.nanmin(P):.4g} … {np.nanmax(P):.4g}",
                         f"{np.nanmin(E):.4g} … {np.nanmax(E):.4g}",
                         ", ".join(sorted({str(int(p)) for p in per.ravel() if np.isfinite(p)})),
                         f"{ok} of {st[:, j, m, :].size}"])
    return {"caption": f"layer runs over {sw.gamma.size} Γ ({sw.seed.size} seed(s) each; wall time "
                       f"{sw.elapsed_s:.3g} s)", "head": ["N", "e", "P (W/grain)", "E₀ (J/grain)",
                                                          "periods (cycles; 0: none)", "completed"], "rows": rows}


def _report(plan, rep, opts, res, results):
    return [_layer_table(res)] if res is not None else []


def _plan(plan, scene, o, E):
    r = o["resolution"] or scene.gamma["resolution"]
    es = tuple(float(x) for x in (o["e"] or [scene.grains.e]))
    kw = {"resolution": r, "n_grains": tuple(o["n_grains"]), "e": es, "cycles": o["cycles"],
          "transient_cycles": o["transient_cycles"], "seeds": o["seeds"],
          "restitution": float(o["restitution"]), "contact_time": float(o["contact_time_s"]),
          "spread": float(o["spread_m_s"])}
    d = plan._add(("layer", *kw.values()), _node_layer, kw)
    ball = plan._add(("energy", r, ""), _node_energy, {"resolution": r, "energy_model": ""}, [orbits_node(plan, r, E)])
    return (d, ball), [d, ball]


KIND = OutputKind(name="layer", options=OPTIONS, suffixes=_FIGURE, derived=(".csv",),
                  refused="simulates the grains' column with its own restitution key (no [effects])",
                  title="The layer itself: a column of N grains beside the ball", plan=_plan, write=_out_layer,
                  report=_report)

NODES = {
    "layer": Node(fn=_node_layer, engine="—", words="the layer itself: a 1-D event-driven column per (Γ, N, e, seed)",
                  needed_by="layer",
                  engine_of=lambda res: ("column: event-driven grains (dynsys.layer)", "exact events; TC contact time as set")),
}
