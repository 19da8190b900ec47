"""``[outputs.impacts]``: the impact records of engine runs at given Γ, as JSON (SI scales beside)."""

from __future__ import annotations

import json

from dynsys.explore.scenes.base import _BOTH, Node, OutputKind, _ge, _Key, _timed_run


OPTIONS = {
    "gammas": _Key((list,), [], None),
    "impacts": _Key((int,), 20, _ge(1)),
    "transient": _Key((int,), 0, _ge(0)),
    "file": _Key((str,), "impacts.json"),
}


def _node_impacts(ctx, deps, *, gammas, impacts, transient):
    out = []
    for g in gammas:
        out.append(_timed_run(ctx, g, n_impacts=impacts, transient=transient, engine=NODES["impacts"].engine))
        ctx.work["engine_runs"] += 1
    return out


def _impacts_cost(plan, node, kw, nw, gmax):
    """What the computation will do, estimated before it runs (:meth:`Plan._cost`)."""
    from dynsys._limits import RECORD_BYTES_PER_IMPACT

    gs, m, t = kw["gammas"], int(kw["impacts"]), int(kw["transient"])
    arg = "outputs.impacts.transient" if t > m else "outputs.impacts.impacts"
    return {"argument": arg, "value": t if t > m else m, "engine": "heyoka", "impacts": len(gs) * (m + t),
            "bytes": (m + t) * RECORD_BYTES_PER_IMPACT + len(gs) * m * IMPACT_JSON_BYTES,
            "what": f"impact records at {len(gs)} Γ and their JSON"}


def _impacts_limits(plan, node, kw, gmax):
    from dynsys._limits import check_engine_gamma

    for g in kw["gammas"]:
        check_engine_gamma("outputs.impacts.gammas", g, "heyoka")


def _impacts_engine(result):
    from dynsys.explore.scenes.base import _preset_of

    engines = {str(r.engine) for r in result or ()}
    if not engines:
        return "—", "—"
    return ", ".join(sorted(engines)), ", ".join(_preset_of(e) for e in sorted(engines))


def _out_impacts(ctx, deps, *, key, opts):
    runs = deps[key]
    doc = []
    for r in runs:
        d = ctx.scene.drive(r.gamma)
        doc.append({"gamma": r.gamma, "status": r.status.value, "message": r.message, "engine": r.engine,
                    "effects": ctx.scene.effects.to_dict(), "transient": r.transient,
                    "velocity_scale_m_s": d.velocity_scale_m_s, "impacts": r.impacts.to_dict()})
        if not r.ok:
            ctx.failures.append(f"impacts at Γ = {r.gamma!r}: {r.status}: {r.message}")
    ctx.save_text(opts["file"], "impact records (JSON)",
                  json.dumps({"units": {"time": "rad (ωt)", "phase": "rad", "velocities": "g/ω"}, "runs": doc},
                             indent=1))


def _report(plan, rep, opts, res, results):
    if not res:
        return []
    return [{"caption": "runs", "head": ["Γ", "status", "impacts", "engine", "message"],
             "rows": [[f"{r.gamma:.6g}", str(r.status.value), str(len(r.impacts)), str(r.engine), str(r.message)]
                      for r in res]}]


def _plan(plan, scene, o, E):
    dep = plan._add(("impacts", tuple(o["gammas"]), o["impacts"], o["transient"]) + E, _node_impacts,
                    {"gammas": tuple(o["gammas"]), "impacts": o["impacts"], "transient": o["transient"]})
    return dep, [dep]


KIND = OutputKind(name="impacts", options=OPTIONS, suffixes=(".json",), effects=_BOTH, title="Impact records",
                  plan=_plan, write=_out_impacts, report=_report)

NODES = {
    "impacts": Node(fn=_node_impacts, engine="heyoka", scene_effects=True, cost=_impacts_cost, limits=_impacts_limits,
                    engine_of=_impacts_engine, words="impact records", needed_by="impacts"),
}

IMPACT_JSON_BYTES = 1_000
"""Bytes per recorded impact while ``impacts.json`` is made: the records' lists of Python
floats (11 fields × ~32 B) and the JSON text (~11 × 22 characters), with their copies."""
