"""``[outputs.branches]``: a census of starts at one Γ, then every periodic attractor's branch
continued in Γ (dynsys.orbits.continuation.census_branches, as ``dynsys continue``)."""

from __future__ import annotations

import json
import os

from dynsys.explore.scenes.attractors import FOLLOW_BRANCHES_BOUND
from dynsys.explore.scenes.base import (_FIGURE, _NUM, Node, OutputKind, ParameterError, _effects_key, _effects_text,
                                       _ge, _in, _Key, _pair)
from dynsys.model.records import Status


OPTIONS = {
    "gamma": _Key(_NUM, 0.0, lambda v: None if v == 0.0 or v > 1.0 else "must be > 1 (0: [gamma].value)",
                  "Γ where the orbits are found by a census (0: [gamma].value)"),
    "range": _Key((list,), [], lambda v: None if not v else _pair()(v),
                  "Γ range [lo, hi] the branches stay in (empty: [gamma] min, max)"),
    "starts": _Key((int,), 16, _ge(2), "census grid per axis (starts × starts; never one start)"),
    "signature": _Key((str,), "", None, "continue only the orbits of this signature, e.g. '1T:I' ('': all)"),
    "y": _Key((str,), "velocity", _in("velocity", "phase"), "branch diagram's ordinate: w⁻ or the impact phase"),
    "file": _Key((str,), "branches.png"),
}


def _node_branches(ctx, deps, *, gamma, lo, hi, starts, signature, effects):
    """A census of starts at Γ, then every periodic attractor's branch continued in Γ inside [lo, hi]
    (:func:`dynsys.orbits.continuation.census_branches`, as ``dynsys continue``)."""
    from dynsys.orbits.continuation import census_branches

    try:
        res = census_branches(gamma, (lo, hi), effects=ctx.scene.effects, starts=starts, signature=signature or None,
                              max_seconds=ctx.budget)
    except ParameterError as exc:
        if exc.argument != "signature":
            raise
        raise ValueError(f"outputs.branches.signature = {signature!r} {exc.reason}") from None
    ctx.work["censuses"] += 1
    ctx.work["map_steps"] += res.census.steps_computed
    ctx.work["branches"] += len(res.branches)
    ctx.work["branch_points"] += sum(len(b) for b in res.branches)
    if res.status != Status.COMPLETED:
        ctx.notes.append(f"branches at Γ = {gamma:g}: {res.status}: census {res.census.status}; "
                         + "; ".join(f"{b.signature}: {b.status}" for b in res.branches))
    return res


def _branches_cost(plan, node, kw, nw, gmax):
    """What the computation will do, estimated before it runs (:meth:`Plan._cost`)."""
    from dynsys.orbits.attractors import CENSUS_STEPS, census_memory
    from dynsys.orbits.continuation import ContinuationParameters

    # the census (n² starts × CENSUS_STEPS), then at most FOLLOW_BRANCHES_BOUND branches, each
    # at most max_steps points per direction, each point's Newton iterations one period of map steps
    # (period <= BRANCH_PERIOD_BOUND impacts), held as BRANCH_POINT_BYTES per point
    n, cp = int(kw["starts"]), ContinuationParameters()
    points = FOLLOW_BRANCHES_BOUND * 2 * cp.max_steps
    return {"argument": "outputs.branches.starts", "value": n, "engine": "kernel",
            "impacts": n * n * CENSUS_STEPS + points * (cp.newton_max_iter + 1) * BRANCH_PERIOD_BOUND,
            "bytes": census_memory(n * n) + points * BRANCH_POINT_BYTES,
            "what": f"a census of {n}×{n} starts and its branches continued in Γ"}


def _branches_limits(plan, node, kw, gmax):
    from dynsys.step.limits import check_kernel_gamma

    check_kernel_gamma("outputs.branches.range", kw["hi"])


def _branches_engine(result):
    if result is None:
        return "—", "—"
    from dynsys.orbits.continuation import LOCATE_RTOL

    engines = sorted({str(b.engine) for b in result.branches}) or ["kernel"]
    return (f"{', '.join(engines)}: census on the compiled step, pseudo-arclength continuation "
            f"({_effects_text(result.effects)})",
            f"special points located to LOCATE_RTOL = {LOCATE_RTOL:g} relative in Γ")


def _out_branches(ctx, deps, *, key, opts):
    from dynsys.explore import continuation_plots
    from dynsys.model.records import json_ready

    res = deps[key]
    stem = os.path.splitext(opts["file"])[0]
    r = res.effects.restitution
    title = (f"branches of the orbits found at Γ = {res.gamma:g}, r = {r:g} (solid: stable, dashed: unstable)")
    if res.branches:
        ctx.save(opts["file"], f"branch diagram: {len(res.branches)} branch(es) from a census at Γ = {res.gamma:g}",
                 lambda tmp: continuation_plots.branch_diagram(list(res.branches), tmp, y=opts["y"], title=title))
    else:
        ctx.notes.append(f"branches: the census at Γ = {res.gamma:g} found no periodic attractor to continue")
    ctx.save_text(stem + ".json", "census and branches with their special points (JSON)",
                  json.dumps(json_ready(res.to_dict()), indent=1, default=str))


def _branches_table_html(res) -> dict:
    """One row per special point of every branch (its signature, kind, Γ, precision, detail), and one per
    branch end (why it ended)."""
    rows = []
    for b in res.branches:
        for sp in b.special_points:
            if sp.kind != "range-end":
                rows.append([b.signature, sp.kind, f"{sp.parameter:.13f}", f"{sp.precision:.1e}", sp.detail])
        lo, hi = b.range
        rows.append([b.signature, f"end: {b.end}", f"{lo:.6g} … {hi:.6g}", "—", b.message])
    c = res.census
    found = ", ".join(f"{a.signature} ({a.kind}, {a.fraction:.1%})" for a in c.attractors) or "none"
    note = (f"Orbits found by a census of {c.n_starts} starts at Γ = {res.gamma:g} (status {c.status}): {found}; "
            f"other starts may reach others. Each periodic one continued in Γ ∈ [{res.range[0]:g}, "
            f"{res.range[1]:g}] ({_effects_text(res.effects)}); status {res.status.value}.")
    return {"caption": "special points and branch ends", "id": "branch-table", "cards": True,
            "head": ["branch", "kind", "Γ", "precision (Γ)", "detail"], "rows": rows, "note": note,
            "numeric": {2, 3}}


def _report(plan, rep, opts, res, results):
    return [_branches_table_html(res)] if res is not None else []


def _plan(plan, scene, o, E):
    kw = {"gamma": o["gamma"], "lo": o["range"][0], "hi": o["range"][1], "starts": o["starts"],
          "signature": o["signature"], "effects": _effects_key(scene.effects)}
    dep = plan._add(("branches", *kw.values()), _node_branches, kw)
    return dep, [dep]


def _check(ck, kind, o, raw, info):
    g = info["gamma"]
    if o["gamma"] == 0.0:
        if info["value"] is None:
            ck.fail(("outputs", kind, "gamma"), None, "required when [gamma] has no value")
        o["gamma"] = info["value"]
    if not o["range"]:
        if g["min"] == g["max"]:
            ck.fail(("outputs", kind, "range"), None, "required when [gamma] is not a range (min < max)")
        o["range"] = [g["min"], g["max"]]
    o["range"] = [float(x) for x in o["range"]]
    if not o["range"][0] <= o["gamma"] <= o["range"][1]:
        ck.fail(("outputs", kind, "range"), o["range"], f"must contain outputs.branches.gamma = {o['gamma']!r}")


KIND = OutputKind(name="branches", options=OPTIONS, suffixes=_FIGURE, derived=(".json",),
                  effects=frozenset({"restitution"}), refused="continues orbits of the compiled closed-form step (no drag)",
                  title="Branches: continuation in Γ", plan=_plan, write=_out_branches, check=_check, report=_report)

NODES = {
    "branches": Node(fn=_node_branches, engine="kernel", cost=_branches_cost, limits=_branches_limits,
                     engine_of=_branches_engine,
                     words="census of starts at one Γ, each periodic orbit's branch continued in Γ (folds, flips, events)",
                     needed_by="branches"),
}

BRANCH_PERIOD_BOUND = 16
"""Map steps per Newton correction the run-length estimate of ``[outputs.branches]`` allows for
(the period of the orbits a census finds; dynsys.orbits.attractors' rings hold at most 64)."""


BRANCH_POINT_BYTES = 1_000
"""Bytes per continuation point of a branch (state, parameter, multipliers, test functions,
impact phases and velocities of one period, and their JSON)."""
