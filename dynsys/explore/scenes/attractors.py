"""``[outputs.attractors]``: censuses of coexisting attractors at given Γ (dynsys.attractors: many
starts, basin fractions), optionally every attractor followed up and down over the Γ range."""

from __future__ import annotations

import json
import os

import numpy as np

from dynsys.config.effects import Effects
from dynsys.explore.scenes.base import Node, OutputKind, _ge, _isolated, _Key, _workers
from dynsys.model.records import Status


OPTIONS = {
    "gammas": _Key((list,), [], None, "Γ of the censuses (default [gamma].value)"),
    "resolution": _Key((int,), 64, _ge(1), "starts per axis (take-off phase × velocity)"),
    "steps": _Key((int,), 500, _ge(1), "bound on the map steps per start"),
    "follow": _Key((bool,), False, None, "also follow every attractor up and down over the [gamma] range"),
    "file": _Key((str,), "attractors.md"),
}


def _node_attractors(ctx, deps, *, gammas, resolution, steps, r):
    """A census of coexisting attractors at each Γ (dynsys.attractors, threads over the starts)."""
    from dynsys.orbits.attractors import attractors

    out = []
    for g in gammas:
        c = attractors(g, effects=Effects(restitution=r), starts=resolution, n_steps=steps, workers=_workers(ctx),
                       max_seconds=ctx.budget)
        ctx.work["censuses"] += 1
        ctx.work["map_steps"] += c.steps_computed
        if c.status != Status.COMPLETED:
            ctx.notes.append(f"attractors at Γ = {g:g}: {c.status}: unresolved {c.unresolved_fraction:.2%} "
                             f"({', '.join(f'{n} {k}' for k, n in c.unresolved.items())})")
        out.append(c)
    return out


def _node_follow(ctx, deps, *, lo, hi, resolution, r):
    """Every attractor of the ends of the scene's Γ range followed up and down (hysteresis, coexistence)."""
    ctx.work["hysteresis_diagrams"] += 1
    # it does not poll a budget: isolated where the deadline can stop it
    return _isolated(ctx, _follow_task, lo, hi, resolution, r, desc="attractors followed")


def _follow_task(lo, hi, resolution, r):
    from dynsys.orbits.diagrams import hysteresis_diagram

    return hysteresis_diagram(np.linspace(lo, hi, resolution), effects=Effects(restitution=r))


def _attractors_cost(plan, node, kw, nw, gmax):
    """What the computation will do, estimated before it runs (:meth:`Plan._cost`)."""
    from dynsys.orbits.attractors import census_memory

    n, steps = int(kw["resolution"]), int(kw["steps"])
    ng = max(1, len(kw["gammas"]))
    return {"argument": "outputs.attractors.resolution", "value": n, "engine": "kernel",
            "impacts": ng * n * n * steps, "bytes": census_memory(n * n),
            "what": f"censuses of {n}×{n} starts at {ng} Γ"}


def _follow_cost(plan, node, kw, nw, gmax):
    """What the computation will do, estimated before it runs (:meth:`Plan._cost`)."""
    from dynsys.orbits.attractors import census_memory

    # two censuses of 16×16 starts (hysteresis_diagram's default), then every attractor found
    # (at most a few; FOLLOW_BRANCHES_BOUND) followed over the path with 300 + 120 steps per Γ
    n = int(kw["resolution"])
    return {"argument": "gamma.resolution", "value": n, "engine": "kernel",
            "impacts": 2 * 256 * 500 + FOLLOW_BRANCHES_BOUND * n * (300 + 120),
            "bytes": census_memory(256) + FOLLOW_BRANCHES_BOUND * n * 120 * 24,
            "what": f"every attractor followed over {n} Γ, up and down"}


def _attractors_limits(plan, node, kw, gmax):
    from dynsys.step.limits import check_kernel_gamma

    for g in kw.get("gammas", ()) or (kw.get("gamma") or kw.get("hi"),):
        check_kernel_gamma(f"outputs.{'attractors' if node[0] == 'follow' else node[0]}.gamma", g)


def _census_engine(result):
    return ("kernel: the compiled closed-form step (many starts; Newton for the orbits)",
            "orbits to ORBIT_TOL = 1e-11; basins as in docs/attractors.md")


def attractor_rows(censuses) -> list:
    """Rows (dicts) of the attractor table of some censuses: Γ, label, kind, signature, fraction (of
    the starts), multipliers or Lyapunov exponents, representative start; one row of the unresolved
    share per Γ.  Used by the markdown table and the HTML report."""
    rows = []
    for c in censuses:
        for a in c.attractors:
            if a.orbit is not None:
                what = "μ = " + ", ".join(_complex_text(z) for z in a.multipliers)
            else:
                what = "λ = " + ", ".join(f"{x:.4g}" for x in a.exponents)
            rep = a.representative
            rows.append({"gamma": c.gamma, "label": a.label, "kind": a.kind, "signature": a.signature,
                         "fraction": a.fraction, "what": what,
                         "start": f"({rep.phase:.6g} rad, {0.0 if rep.on_plate else rep.velocity:.6g} g/ω)"})
        rows.append({"gamma": c.gamma, "label": -1, "kind": "unresolved", "signature": "—",
                     "fraction": c.unresolved_fraction,
                     "what": "; ".join(f"{n} {k}" for k, n in c.unresolved.items()) or "none", "start": "—"})
    return rows


def _complex_text(z) -> str:
    z = complex(z)
    if abs(z.imag) <= 1e-14 * max(1.0, abs(z)):
        return f"{z.real:.6g}"
    return f"{z.real:.6g}{z.imag:+.6g}i"


def _out_attractors(ctx, deps, *, key, opts):
    from dynsys.explore import attractor_plots

    cens = deps[key[0]]
    follow = deps[key[1]] if len(key) > 1 else None
    stem = os.path.splitext(opts["file"])[0]
    lines = [f"# Coexisting attractors ({ctx.scene.title})", "",
             f"Census of {cens[0].n_starts} starts per Γ ({cens[0].starts!r}), at most {opts['steps']} map steps "
             f"each, on the compiled kernel step (r = {cens[0].effects.restitution:g}); fractions are the shares "
             "of the starts that reach each attractor (docs/attractors.md).", "",
             "| Γ | kind | signature | basin fraction | multipliers / Lyapunov exponents | representative start |",
             "|---|---|---|---|---|---|"]
    for row in attractor_rows(cens):
        sig = row["signature"] if len(row["signature"]) <= 40 else row["signature"][:37] + "..."
        lines.append(f"| {row['gamma']:.6g} | {row['kind']} | {sig} | {row['fraction']:.2%} | {row['what']} | "
                     f"{row['start']} |")
    if follow is not None:
        lines += ["", f"Followed up and down over Γ in [{follow.gammas[0]:g}, {follow.gammas[-1]:g}] "
                      f"({len(follow.branches)} branches): coexistence intervals", ""]
        for c in follow.coexistence():
            lines.append(f"* [{c['gamma'][0]:.4f}, {c['gamma'][1]:.4f}] ({c['points']} Γ): "
                         + " + ".join(c["signatures"]))
    ctx.save_text(opts["file"], "attractor census table", "\n".join(lines) + "\n")
    doc = {"censuses": [c.to_dict() for c in cens]}
    if follow is not None:
        doc["follow"] = follow.to_dict()
    from dynsys.model.records import json_ready

    ctx.save_text(stem + ".json", "attractor censuses (JSON)", json.dumps(json_ready(doc), indent=1, default=str,
                                                                          allow_nan=True))
    ctx.save(stem + ".png", "attractors in the impact plane" if len(cens) == 1 else "basin fractions against Γ",
             lambda tmp: attractor_plots.censuses_figure(cens, tmp))
    if follow is not None:
        ctx.save(stem + "_follow.png", "attractors followed up and down in Γ (coexistence shaded)",
                 lambda tmp: attractor_plots.hysteresis_figure(follow, tmp))


def _attractor_table_html(items, basins: bool = False) -> dict:
    """The attractors of censuses (or of a basin image): kind, signature, basin fraction, multipliers or
    Lyapunov exponents, representative start; the unresolved share."""
    rows = [[f"{r['gamma']:.6g}", r["kind"], r["signature"] if len(r["signature"]) <= 40 else r["signature"][:37] + "…",
             f"{r['fraction']:.2%}", r["what"], r["start"]]
            for r in attractor_rows(items)]
    first = items[0]
    if basins:
        n, m = first.shape
        note = (f"{n}×{m} starts, at most {first.n_steps} map steps each ({first.engine}); status {first.status}: "
                f"{first.message}. Fractions are shares of the pixels.")
    else:
        note = (f"{first.n_starts} starts per Γ ({first.starts!r}), at most {first.n_steps} map steps each "
                f"({first.engine}); fractions are shares of the starts; the unresolved share is listed per Γ.")
    return {"caption": "attractors and their basins", "id": "basin-table" if basins else "attractor-table",
            "cards": True,
            "head": ["Γ", "kind", "signature", "basin fraction", "multipliers / Lyapunov exponents",
                     "representative start (phase, velocity)"], "rows": rows, "note": note, "numeric": {0, 3}}


def _coexistence_table_html(diag) -> dict:
    rows = [[f"{c['gamma'][0]:.4f}", f"{c['gamma'][1]:.4f}", str(c["points"]), " + ".join(c["signatures"])]
            for c in diag.coexistence()]
    return {"caption": "Γ intervals where the followed attractors differ (coexistence)", "id": "coexistence-table",
            "head": ["Γ from", "Γ to", "Γ points", "attractors (orbits through a chatter counted as one family)"],
            "rows": rows or [["—", "—", "0", "none"]], "numeric": {0, 1, 2},
            "note": diag.message + "; edges uncertain by one Γ step."}


def _report(plan, rep, opts, res, results):
    if not res:
        return []
    tables = [_attractor_table_html(res)]
    follow = [results.get(p) for p in plan.graph.predecessors(("out", "attractors")) if p[0] == "follow"]
    if follow and follow[0] is not None:
        tables.append(_coexistence_table_html(follow[0]))
    return tables


def _plan(plan, scene, o, E):
    r = scene.effects.restitution
    kw = {"gammas": tuple(o["gammas"]), "resolution": o["resolution"], "steps": o["steps"], "r": r}
    c = plan._add(("attractors", *kw.values()), _node_attractors, kw)
    deps = [c]
    if o["follow"]:
        fk = {"lo": scene.gamma["min"], "hi": scene.gamma["max"], "resolution": scene.gamma["resolution"], "r": r}
        deps.append(plan._add(("follow", *fk.values()), _node_follow, fk))
    return tuple(deps), deps


def _check(ck, kind, o, raw, info):
    g = info["gamma"]
    if o["follow"] and g["min"] == g["max"]:
        ck.fail(("outputs", kind, "follow"), True, "needs a [gamma] range (min < max) to follow the attractors over")


KIND = OutputKind(name="attractors", options=OPTIONS, suffixes=(".md",), derived=(".json", ".png", "_follow.png"),
                  effects=frozenset({"restitution"}), refused="runs censuses on the compiled closed-form step (no drag)",
                  title="Coexisting attractors", plan=_plan, write=_out_attractors, check=_check, report=_report)

NODES = {
    "attractors": Node(fn=_node_attractors, engine="kernel", cost=_attractors_cost, limits=_attractors_limits,
                       engine_of=_census_engine, words="census of coexisting attractors (many starts per Γ)",
                       needed_by="attractors"),
    "follow": Node(fn=_node_follow, engine="kernel", cost=_follow_cost, limits=_attractors_limits,
                   engine_of=_census_engine, words="every attractor followed up and down in Γ",
                   needed_by="attractors (with follow = true)"),
}

FOLLOW_BRANCHES_BOUND = 16
"""Branches the run-length estimate of ``[outputs.attractors] follow = true`` allows for (the
attractors of the path's two ends; the censuses of docs/attractors.md find at most 5)."""
