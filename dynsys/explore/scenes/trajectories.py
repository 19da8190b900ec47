"""``[outputs.trajectories]``: Fig. 2, dense trajectories of ball and plate, at one Γ per case
(picked from the orbit scan) or at given Γ."""

from __future__ import annotations

import math

from dynsys.explore.scenes.base import (_FIGURE, Node, OutputKind, _cases, _eff, _ge, _Key, _only, _timed_run)
from dynsys.explore.scenes.scans import _node_case_picks, orbits_node


TRAJECTORY_TRANSIENT: int = 2000
"""Impacts discarded before the dense trajectories of Fig. 2 (the orbit found by
:func:`dynsys.orbits.returnmap.find_orbit` after its own 3000-impact transient is reached
well within this from rest at phase 0, except within ~1e-3 of a bifurcation,
which the mid-interval choice of Γ avoids)."""

OPTIONS = {
    "cases": _Key((list,), ["I", "II", "III", "IV"], _cases),
    "cycles": _Key((int,), 4, _ge(1), "plate cycles shown"),
    "samples_per_cycle": _Key((int,), 200, _ge(8)),
    "scan_resolution": _Key((int,), 0, _ge(0), "Γ scan for the classifier (0: [gamma].resolution)"),
    "gammas": _Key((list,), [], None, "draw these Γ instead of one per case (each classified)"),
    "file": _Key((str,), "fig2_trajectories.png"),
}


def _node_trajectories(ctx, deps, *, resolution, cases, cycles, samples_per_cycle):
    picks = _only(deps)
    out = {}
    for case in cases:
        p = picks.get(case)
        if p is None:
            ctx.notes.append(f"trajectories: the classifier labelled no scanned Γ as Case {case}")
            continue
        period = int(p["signature"].split("T")[0])
        per_period = max(1, len(p["signature"].split(":")[1]))
        # show two motion periods, at least `cycles` plate cycles; record one period more
        shown = max(cycles, 2 * period)
        n = math.ceil((shown + 2 * period) * per_period / period) + 2
        res = _timed_run(ctx, p["gamma"], n_impacts=n, transient=TRAJECTORY_TRANSIENT, dense=samples_per_cycle,
                         engine=NODES["trajectories"].engine)
        ctx.work["dense_trajectories"] += 1
        out[case] = {"gamma": p["gamma"], "run": res, "signature": p["signature"], "cycles": shown,
                     "period": period, "interval": p["interval"]}
    return out


def _node_trajectories_at(ctx, deps, *, gammas, cycles, samples_per_cycle):
    """Dense trajectories at given Γ, each labelled with its orbit and case."""
    from dynsys._budget import accepts_budget
    from dynsys.orbits.classification import classify
    from dynsys.orbits.returnmap import find_orbit

    out = {}
    kw = {"max_seconds": ctx.budget} if ctx.budget.limited and accepts_budget(find_orbit) else {}
    for g in gammas:
        o = find_orbit(g, effects=_eff(ctx), **kw)
        ctx.work["orbit_solves"] += 1
        c = classify(o)
        period = o.period or 1
        per_period = max(1, len(o.pattern))
        shown = max(cycles, 2 * period) if o.converged else cycles
        n = math.ceil((shown + 2 * period) * per_period / period) + 2 if o.converged else 4 * shown + 4
        res = _timed_run(ctx, g, n_impacts=n, transient=TRAJECTORY_TRANSIENT, dense=samples_per_cycle,
                         engine=NODES["trajectories_at"].engine)
        ctx.work["dense_trajectories"] += 1
        out[f"Γ={g:g}"] = {"gamma": g, "run": res, "signature": c.signature, "cycles": shown, "period": period,
                           "label": f"Γ = {g:.4f}: " + (f"Case {c.case}" if c.case != "other" else "other") +
                                    f", orbit {c.signature}"}
    return out


def _trajectories_cost(plan, node, kw, nw, gmax):
    """What the computation will do, estimated before it runs (:meth:`Plan._cost`)."""
    from dynsys._limits import RECORD_BYTES_PER_IMPACT
    from dynsys._limits import cycles_needed
    from dynsys.orbits.returnmap import MAX_PERIOD_LIMIT

    gs = kw.get("gammas") or (gmax,) * len(kw["cases"])
    cyc, spc = int(kw["cycles"]), int(kw["samples_per_cycle"])
    # at most one impact per plate cycle (one take-off window per cycle), period <= MAX_PERIOD_LIMIT;
    # an orbit that did not converge is drawn with 4 impacts per cycle shown (scenes._node_trajectories_at)
    n = 4 * max(cyc, 2 * MAX_PERIOD_LIMIT) + 2 * MAX_PERIOD_LIMIT + 4
    samples = max(spc * cycles_needed(g, n) for g in gs)
    return {"argument": "outputs.trajectories.cycles", "value": cyc, "engine": "heyoka",
            "impacts": len(gs) * (n + TRAJECTORY_TRANSIENT),
            "bytes": (n + TRAJECTORY_TRANSIENT) * RECORD_BYTES_PER_IMPACT + samples * SAMPLE_BYTES,
            "what": f"dense trajectories at {len(gs)} Γ, {spc} samples per cycle"}


def _trajectories_limits(plan, node, kw, gmax):
    from dynsys._limits import check_engine_gamma
    from dynsys.orbits.returnmap import MAX_PERIOD, TRANSIENT

    orbit_impacts = TRANSIENT + 2 * (MAX_PERIOD + 1) + 8
    if node[0] == "trajectories_at":
        for g in kw["gammas"]:
            check_engine_gamma("outputs.trajectories.gammas", g, "heyoka", orbit_impacts + TRAJECTORY_TRANSIENT,
                               impacts_argument="the orbit search and trajectory transient")
    else:
        check_engine_gamma("gamma.max", gmax, "heyoka", orbit_impacts + TRAJECTORY_TRANSIENT,
                           impacts_argument="the trajectory transient")


def _trajectories_engine(result):
    from dynsys.explore.scenes.base import _preset_of

    engines = {str(v["run"].engine) for v in (result or {}).values()}
    if not engines:
        return "—", "—"
    return ", ".join(sorted(engines)), ", ".join(_preset_of(e) for e in sorted(engines))


def _out_trajectories(ctx, deps, *, key, opts):
    from dynsys.explore import plot

    tr = deps[key]
    if not tr:
        ctx.notes.append("trajectories: nothing to draw")
        return
    what = ", ".join(tr) if opts["gammas"] else "Cases " + ", ".join(tr)
    ctx.save_figure(opts["file"], "Fig. 2: ball and plate trajectories, " + what,
                    lambda: plot.fig2_trajectories(tr, cycles=opts["cycles"], drive_kw=ctx.scene.drive_kw))


def _report(plan, rep, opts, res, results):
    if not res:
        return []
    return [{"caption": "Γ drawn", "head": ["label", "Γ", "orbit", "cycles shown"],
             "rows": [[str(k), f"{v['gamma']:.6f}", str(v["signature"]), str(v["cycles"])] for k, v in res.items()]}]


def _plan(plan, scene, o, E):
    if o["gammas"]:
        gs = tuple(o["gammas"])
        dep = plan._add(("trajectories_at", gs, o["cycles"], o["samples_per_cycle"]) + E, _node_trajectories_at,
                        {"gammas": gs, "cycles": o["cycles"], "samples_per_cycle": o["samples_per_cycle"]})
        return dep, [dep]
    r = o["scan_resolution"] or scene.gamma["resolution"]
    picks = plan._add(("case_picks", r) + E, _node_case_picks, {"resolution": r}, [orbits_node(plan, r, E)])
    dep = plan._add(("trajectories", r, tuple(o["cases"]), o["cycles"], o["samples_per_cycle"]) + E,
                    _node_trajectories, {"resolution": r, "cases": tuple(o["cases"]),
                                         "cycles": o["cycles"], "samples_per_cycle": o["samples_per_cycle"]},
                    [picks])
    return dep, [dep]


KIND = OutputKind(name="trajectories", options=OPTIONS, suffixes=_FIGURE, effects=frozenset({"drag"}),
                  refused="draws heyoka's dense output, which has no restitution r > 0 (its chatter is a Zeno sequence)",
                  title="Fig. 2: trajectories", plan=_plan, write=_out_trajectories, report=_report)

NODES = {
    "trajectories": Node(fn=_node_trajectories, engine="heyoka", scene_effects=True, cost=_trajectories_cost,
                         limits=_trajectories_limits, engine_of=_trajectories_engine,
                         words="dense trajectories of the picked Γ (Fig. 2)", needed_by="trajectories (without gammas)"),
    "trajectories_at": Node(fn=_node_trajectories_at, engine="heyoka+kernel", scene_effects=True,
                            cost=_trajectories_cost, limits=_trajectories_limits, engine_of=_trajectories_engine,
                            words="dense trajectories at the given Γ (Fig. 2)", needed_by="trajectories (with gammas)"),
}

SAMPLE_BYTES = 100
"""Bytes per sample of a dense trajectory: six float64 arrays, a mask and the segment's
evaluation (``dynsys.engines.heyoka._DenseGrid``, flight by flight)."""
