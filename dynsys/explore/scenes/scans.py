"""The orbit scan and the energy per Γ: computations several outputs share (classification,
stability, energy, trajectories, layer), each run once per plan."""

from __future__ import annotations

import dataclasses
import math

from dynsys.config.params import Drive, Grains
from dynsys.explore.scenes.base import Node, _chunks, _eff, _ncores, _only, _task_budget, _warm_analysis, _workers


def _orbit_chunk(gammas, budget=None, effects=None):
    """Worker task: find_orbit + classify for some Γ (the orbit carries its multipliers);
    :data:`dynsys.explore.sweeps.UNFINISHED` if the budget expires first."""
    from dynsys._budget import accepts_budget
    from dynsys.explore.sweeps import UNFINISHED
    from dynsys.orbits.classification import classify
    from dynsys.orbits.returnmap import find_orbit

    kw = {"max_seconds": budget} if budget is not None and accepts_budget(find_orbit) else {}
    out = []
    for g in gammas:
        if budget is not None and budget.expired():
            return UNFINISHED
        o = find_orbit(float(g), effects=effects, **kw)
        c = classify(o)
        row = {"gamma": float(g), "orbit": o, "case": c.case, "signature": c.signature, "reason": c.reason}
        out.append(row)
    return out


def _energy_chunk(rows, grains_kw, drive_kw, energy_model, haff_gamma, budget=None, effects=None):
    """Worker task: P and E₀ per Γ from the orbits found (Fig. 3); :data:`dynsys.explore.sweeps.UNFINISHED`
    if the budget ends it."""
    from dynsys.explore.sweeps import UNFINISHED
    from dynsys.model.records import Status
    from dynsys.physics.energy import energy_report

    grains = Grains(**grains_kw)
    out = []
    for r in rows:
        rep = energy_report(r["gamma"], orbit=r["orbit"], drive=Drive(gamma=r["gamma"], **drive_kw),
                            grains=grains, energy_model=energy_model, haff_gamma=haff_gamma, max_seconds=budget,
                            effects=effects)
        if rep.status == Status.TIME_LIMIT:
            return UNFINISHED
        paper = rep.paper.temperature_J if (rep.paper is not None and rep.paper.applicable) else math.nan
        out.append({"gamma": r["gamma"], "power_W": rep.power_W, "temperature_J": rep.temperature_J,
                    "paper_temperature_J": paper, "method": rep.method, "case": rep.case,
                    "status": rep.status.value})
    return out


def _node_orbits(ctx, deps, *, resolution):
    from dynsys.explore.sweeps import map_tasks

    grid = ctx.scene.grid(resolution)
    ctx.work["orbit_solves"] += int(grid.size)  # each find_orbit computes the multipliers
    chunks = _chunks(list(grid), max(1, math.ceil(grid.size / (4 * (_workers(ctx) or _ncores())))))
    args = [(c, _task_budget(ctx), _eff(ctx)) for c in chunks]
    res = map_tasks(_orbit_chunk, args, sizes=[len(c) for c in chunks], executor=ctx.executor,
                    workers=_workers(ctx), progress=ctx.progress, desc="orbits", unit="Γ", max_seconds=ctx.budget,
                    warm=_warm_analysis)
    return [r for part in res for r in part]


def _node_energy(ctx, deps, *, resolution, energy_model):
    from dynsys.explore.sweeps import map_tasks

    rows = _only(deps)
    sc = ctx.scene
    model = energy_model or sc.energy_model
    ctx.work["thermal_cycles"] += len(rows)
    chunks = _chunks(rows, max(1, math.ceil(len(rows) / (4 * (_workers(ctx) or _ncores())))))
    args = [(c, dataclasses.asdict(sc.grains), sc.drive_kw, model, sc.haff_gamma, _task_budget(ctx), _eff(ctx))
            for c in chunks]
    res = map_tasks(_energy_chunk, args, sizes=[len(c) for c in chunks], executor=ctx.executor,
                    workers=_workers(ctx), progress=ctx.progress, desc="energy", unit="Γ", max_seconds=ctx.budget,
                    warm=_warm_analysis)
    return {"model": model, "rows": [r for part in res for r in part]}


def _node_case_picks(ctx, deps, *, resolution):
    """For each case, the Γ in the middle of the longest run of scan points the classifier gives it."""
    rows = _only(deps)
    picks = {}
    for case in ("I", "II", "III", "IV"):
        best, cur = (0, None, None), None
        for i, r in enumerate(rows):
            if r["case"] == case:
                cur = (cur[0], i) if cur else (i, i)
                if cur[1] - cur[0] + 1 > best[0]:
                    best = (cur[1] - cur[0] + 1, cur[0], cur[1])
            else:
                cur = None
        if best[1] is not None:
            mid = (best[1] + best[2]) // 2
            picks[case] = {"gamma": rows[mid]["gamma"], "run_length": best[0],
                           "interval": (rows[best[1]]["gamma"], rows[best[2]]["gamma"]),
                           "signature": rows[mid]["signature"]}
    return picks


def _orbits_cost(plan, node, kw, nw, gmax):
    """What the computation will do, estimated before it runs (:meth:`Plan._cost`)."""
    from dynsys._limits import orbit_search_impacts
    from dynsys.orbits.returnmap import MAX_PERIOD_LIMIT
    from dynsys.orbits.returnmap import TRANSIENT

    n = int(kw["resolution"])
    per = orbit_search_impacts(MAX_PERIOD_LIMIT, TRANSIENT)
    return {"argument": plan._resolution_key(node), "value": n, "engine": "kernel",
            "impacts": n * per / min(nw, n), "bytes": n * (8 + ORBIT_ROW_BYTES),
            "what": f"an orbit scan of {n} Γ"}


def _energy_cost(plan, node, kw, nw, gmax):
    """What the computation will do, estimated before it runs (:meth:`Plan._cost`)."""
    from dynsys._limits import RECORD_BYTES_PER_IMPACT
    from dynsys.physics.energy import FALLBACK_IMPACTS
    from dynsys.physics.energy import FALLBACK_TRANSIENT

    n = int(kw["resolution"])
    per = FALLBACK_IMPACTS + FALLBACK_TRANSIENT
    return {"argument": plan._resolution_key(node), "value": n, "engine": "kernel",
            "impacts": n * per / min(nw, n), "bytes": min(nw, n) * per * RECORD_BYTES_PER_IMPACT,
            "what": f"P and E₀ at {n} Γ (a time-average run where no orbit converged)"}


def _orbits_limits(plan, node, kw, gmax):
    from dynsys._limits import check_engine_gamma
    from dynsys.orbits.returnmap import MAX_PERIOD, TRANSIENT

    check_engine_gamma("gamma.max", gmax, "kernel", TRANSIENT + 2 * (MAX_PERIOD + 1) + 8,
                       impacts_argument="the orbit search's transient")


def _energy_limits(plan, node, kw, gmax):
    from dynsys._limits import check_engine_gamma
    from dynsys.orbits.returnmap import MAX_PERIOD, TRANSIENT
    from dynsys.physics.energy import FALLBACK_IMPACTS, FALLBACK_TRANSIENT

    check_engine_gamma("gamma.max", gmax, "heyoka",
                       TRANSIENT + 2 * (MAX_PERIOD + 1) + 8 + FALLBACK_IMPACTS + FALLBACK_TRANSIENT,
                       impacts_argument="the energy fallback run")


def _orbits_engine(result):
    from dynsys.explore.scenes.base import _preset_of

    engines = {str(r["orbit"].engine) for r in result or () if getattr(r["orbit"], "engine", "")}
    if not engines:
        return "—", "—"
    return ", ".join(sorted(engines)), ", ".join(_preset_of(e) for e in sorted(engines))


def _energy_engine(result):
    import collections

    from dynsys.explore.scenes.base import _preset_of

    if not result:
        return "—", "—"
    n = collections.Counter(r["method"] for r in result["rows"])
    # "periodic-orbit": one period of the orbit found; "time-average": a long run on the
    # orbits' engine, the kernel (physics/energy.py)
    eng = ", ".join(f"{m} ({k} Γ)" for m, k in sorted(n.items()))
    return eng, (_preset_of("kernel") if n.get("time-average") else "from the orbits above")


def orbits_node(plan, resolution, E):
    """The orbit scan at ``resolution`` Γ (0: the scene's), added once per plan."""
    r = resolution or plan.scene.gamma["resolution"]
    return plan._add(("orbits", r) + E, _node_orbits, {"resolution": r})


def energy_node(plan, resolution, model, E):
    """P and E₀ at ``resolution`` Γ from the orbit scan there."""
    return plan._add(("energy", resolution, model) + E, _node_energy, {"resolution": resolution, "energy_model": model},
                     [orbits_node(plan, resolution, E)])


NODES = {
    "orbits": Node(fn=_node_orbits, engine="kernel", analysis=True, scene_effects=True, cost=_orbits_cost,
                   limits=_orbits_limits, engine_of=_orbits_engine,
                   words="periodic orbit, Floquet multipliers and case at every scanned Γ",
                   needed_by="classification, stability, energy or trajectories"),
    "energy": Node(fn=_node_energy, engine="kernel", analysis=True, scene_effects=True, cost=_energy_cost,
                   limits=_energy_limits, engine_of=_energy_engine,
                   words="energy input P and temperature E₀ per Γ (Fig. 3)", needed_by="energy"),
    "case_picks": Node(fn=_node_case_picks, engine="—", engine_of=lambda res: ("from the tables above (no integration)", "—"),
                       words="one Γ per case for the trajectories", needed_by="trajectories (without gammas)"),
}


ORBIT_ROW_BYTES = 70_000
"""Bytes of one row of an orbit scan (the PeriodicOrbit with its impact records,
multipliers and messages, its classification): 67 kB held per row, measured with
``tracemalloc`` over 60 rows across Γ in [1.2, 7.8] (``docs/limits.md``)."""
