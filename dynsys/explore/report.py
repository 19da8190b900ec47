"""The HTML report of a scene run: one self-contained file a person opens.

:meth:`dynsys.explore.scenes.Plan.run` ends by writing ``report.html`` beside
the other outputs.  The file needs no network and no other file: the figures
are embedded as PNG data URIs, the styles are inline, and there is no script.
It holds, per requested output, its figures and tables (the Case I-IV table
with the paper's ranges beside the computed ones, the cascade table with the
closed forms beside the located points, the orbit-family graph), then the
provenance of the run: package versions, the scene as given, the parameters
in SI and in the dimensionless units of the model (phase ωt in rad, lengths
g/ω², velocities g/ω), the engine and accuracy preset and the wall time of
every computation, and what the planner skipped.

Two steps, so that the writing can be made atomic elsewhere:
:func:`report_data` collects everything into a plain dict (numbers, strings,
the figures' bytes), :func:`write_report` renders and writes it.  Every piece
of text is escaped with ``html.escape``.  ``docs/report.md`` describes the
page.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import importlib
import math
import os
import platform
import struct
import sys

from dynsys.model.records import Status

__all__ = ["REPORT_FILE", "report_data", "render_report", "write_report"]

REPORT_FILE = "report.html"
"""Name of the report in the output folder."""

TOC_MIN_OUTPUTS = 3
"""A table of contents is shown when the scene requests at least this many outputs."""

_VERSIONS = ("dynsys", "heyoka", "numpy", "scipy", "networkx", "matplotlib")

# What each planner node computes, in words (node kinds of dynsys.explore.scenes).
_NODE_WORDS = {
    "sweep": "Γ sweep of impacts (Fig. 1)",
    "orbits": "periodic orbit, Floquet multipliers and case at every scanned Γ",
    "energy": "energy input P and temperature E₀ per Γ (Fig. 3)",
    "case_picks": "one Γ per case for the trajectories",
    "trajectories": "dense trajectories of the picked Γ (Fig. 2)",
    "trajectories_at": "dense trajectories at the given Γ (Fig. 2)",
    "return_map": "return map iterates",
    "impacts": "impact records",
    "cascades": "bifurcation cascade per band",
    "family_graph": "orbit-family graph",
    "layer": "the layer itself: a 1-D event-driven column per (Γ, N, e, seed)",
    "attractors": "census of coexisting attractors (many starts per Γ)",
    "follow": "every attractor followed up and down in Γ",
    "basins": "basin image (take-off phase × velocity)",
    "branches": "census of starts at one Γ, each periodic orbit's branch continued in Γ (folds, flips, events)",
    "chart": "(Γ, r) chart: fold and flip loci by two-parameter continuation, chattering and grazing boundaries",
}

# What the planner can run, and which requested output would make it run.
_NODE_NEEDED_BY = {
    "sweep": "bifurcation",
    "orbits": "classification, stability, energy or trajectories",
    "energy": "energy",
    "case_picks": "trajectories (without gammas)",
    "trajectories": "trajectories (without gammas)",
    "trajectories_at": "trajectories (with gammas)",
    "return_map": "return_map",
    "impacts": "impacts",
    "cascades": "cascade or family_graph",
    "family_graph": "family_graph",
    "layer": "layer",
    "attractors": "attractors",
    "follow": "attractors (with follow = true)",
    "basins": "basins",
    "branches": "branches",
    "chart": "chart",
}

_SCENE_EFFECT_KINDS = frozenset({"sweep", "orbits", "energy", "trajectories", "trajectories_at", "return_map",
                                 "impacts", "cascades"})
"""Computations that run with the scene's [effects] (the others say their own effects, or have none)."""

_SECTION_TITLES = {
    "bifurcation": "Fig. 1: bifurcation diagram",
    "trajectories": "Fig. 2: trajectories",
    "classification": "Cases I–IV",
    "energy": "Fig. 3: energy input and temperature",
    "stability": "Stability: Floquet multipliers",
    "return_map": "Return map",
    "impacts": "Impact records",
    "cascade": "Bifurcation cascade",
    "family_graph": "Orbit-family graph",
    "layer": "The layer itself: a column of N grains beside the ball",
    "attractors": "Coexisting attractors",
    "basins": "Basins of attraction",
    "branches": "Branches: continuation in Γ",
    "chart": "The (Γ, r) chart",
}


# -----------------------------------------------------------------------------
# collecting
# -----------------------------------------------------------------------------


def _versions() -> dict:
    """Versions of the libraries, from their installed metadata (importing them to read
    ``__version__`` costs ~1 s for matplotlib and heyoka, which a run stopped by its
    budget cannot afford); a module found only on the path falls back to the import."""
    from importlib import metadata

    from dynsys._version import __version__

    out = {"python": platform.python_version(), "dynsys": __version__}  # the code that ran, not the installed one
    for name in _VERSIONS:
        if name in out:
            continue
        try:
            out[name] = metadata.version(name)
            continue
        except metadata.PackageNotFoundError:
            pass
        try:
            mod = importlib.import_module(name)
            out[name] = str(getattr(mod, "__version__", "unknown"))
        except ImportError:
            out[name] = "not installed"
    return out


_IMAGE_TYPES = {".png": "image/png", ".svg": "image/svg+xml"}
"""Figure files embedded as data URIs (a PDF figure is linked, not embedded)."""


def _png_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) in pixels from a PNG's IHDR chunk, None if not a PNG."""
    if len(data) >= 24 and data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR":
        return struct.unpack(">II", data[16:24])
    return None


def _preset_of(engine: str) -> str:
    """Name of the accuracy preset the scene's runs used (scenes pass no engine options)."""
    from dynsys.engines.accuracy import PRESETS
    from dynsys.engines.heyoka import DEFAULT_TOL

    for name, p in PRESETS.items():
        if p.engine == engine and (p.options is None or p.options.tol == DEFAULT_TOL):
            tol = f", tol = {p.options.tol:.3g}" if p.options is not None else ""
            return f"preset “{name}” ({engine}{tol})"
    return f"{engine}, custom options"


def _engine_of(kind: str, result) -> tuple[str, str]:
    """(engine, accuracy) of a computation, read from its result where it records them."""
    engines: set[str] = set()
    if kind == "sweep" and result is not None:
        if result.method == "lanes":
            return "lanes: vectorised closed-form impact map", "closed form + Newton to rounding"
        engines = {"heyoka"}  # the sweep's engine method runs dynsys.simulate's default engine
    elif kind == "orbits" and result:
        engines = {str(r["orbit"].engine) for r in result if getattr(r["orbit"], "engine", "")}
    elif kind == "energy" and result:
        import collections

        n = collections.Counter(r["method"] for r in result["rows"])
        # "periodic-orbit": one period of the orbit found; "time-average": a long run on the
        # orbits' engine, the kernel (physics/energy.py)
        eng = ", ".join(f"{m} ({k} Γ)" for m, k in sorted(n.items()))
        return eng, (_preset_of("kernel") if n.get("time-average") else "from the orbits above")
    elif kind in ("trajectories", "trajectories_at") and result:
        engines = {str(v["run"].engine) for v in result.values()}
    elif kind == "impacts" and result:
        engines = {str(r.engine) for r in result}
    elif kind == "return_map":
        return "lanes: vectorised closed-form impact map", "closed form + Newton to rounding"
    elif kind == "cascades":
        from dynsys.orbits.bifurcation import ROOT_XTOL

        return "closed-form impact map + brentq", f"roots to ROOT_XTOL = {ROOT_XTOL:g} in Γ"
    elif kind == "layer":
        return "column: event-driven grains (dynsys.layer)", "exact events; TC contact time as set"
    elif kind in ("attractors", "basins", "follow"):
        return ("kernel: the compiled closed-form step (many starts; Newton for the orbits)",
                "orbits to ORBIT_TOL = 1e-11; basins as in docs/attractors.md")
    elif kind == "branches" and result is not None:
        from dynsys.orbits.continuation import LOCATE_RTOL

        engines = sorted({str(b.engine) for b in result.branches}) or ["kernel"]
        return (f"{', '.join(engines)}: census on the compiled step, pseudo-arclength continuation "
                f"({_effects_text(result.effects)})",
                f"special points located to LOCATE_RTOL = {LOCATE_RTOL:g} relative in Γ")
    elif kind == "chart" and result is not None:
        return (f"{result.engine}: two-parameter continuation of the loci (r spans its own range; "
                "[effects] restitution not used)", "loci and boundaries located on branches (precision per point)")
    elif kind in ("family_graph", "case_picks"):
        return "from the tables above (no integration)", "—"
    if not engines:
        return "—", "—"
    return ", ".join(sorted(engines)), ", ".join(_preset_of(e) for e in sorted(engines))


def _node_label(node) -> str:
    if node[0] == "out":
        return f"write output “{node[1]}”"
    params = ", ".join(repr(p) if isinstance(p, (str, tuple)) else str(p) for p in node[1:])
    return f"{node[0]}({params})"


def _parameters(scene) -> list[tuple[str, str, str, str]]:
    """Rows (quantity, symbol, SI, dimensionless) of the scene's system and Γ range."""
    from dynsys.config.params import Drive

    g_lo, g_hi = scene.gamma["min"], scene.gamma["max"]
    d_lo, d_hi = Drive(gamma=g_lo, **scene.drive_kw), Drive(gamma=g_hi, **scene.drive_kw)
    L, V, T = d_lo.length_scale_m, d_lo.velocity_scale_m_s, d_lo.time_scale_s
    gr = scene.grains
    rng = (lambda a, b, f: f(a) if a == b else f"{f(a)} … {f(b)}")
    return [
        ("driving frequency", "f", f"{d_lo.frequency_hz:.6g} Hz", "—"),
        ("angular frequency", "ω = 2πf", f"{d_lo.omega:.6g} rad/s", "1 (time unit 1/ω)"),
        ("plate period", "T = 1/f", f"{d_lo.period_s:.6g} s", "2π rad of phase ωt"),
        ("gravity", "g", f"{d_lo.g:.6g} m/s²", "1"),
        ("length unit", "g/ω²", f"{L:.6g} m ({L * 1e3:.4g} mm)", "1"),
        ("velocity unit", "g/ω", f"{V:.6g} m/s", "1"),
        ("time unit", "1/ω", f"{T:.6g} s", "1"),
        ("dimensionless acceleration", "Γ = Aω²/g", "—", rng(g_lo, g_hi, lambda x: f"{x:.6g}")),
        ("plate amplitude", "A = Γ g/ω²", rng(d_lo.amplitude_m, d_hi.amplitude_m, lambda x: f"{x * 1e3:.4g} mm"),
         rng(g_lo, g_hi, lambda x: f"{x:.6g}")),
        ("Γ values of the range", "[gamma].resolution", "—", str(scene.gamma["resolution"])),
        ("restitution of the grains", "e", f"{gr.e:.6g}", f"{gr.e:.6g}"),
        ("mean grain separation", "λ", f"{gr.lam:.6g} m", f"{gr.lam / L:.6g}"),
        ("grain mass", "m", f"{gr.m:.6g} kg", "—"),
        ("energy per collision", "[system].energy_model", scene.energy_model, "—"),
        ("Haff cooling exponent", "γ (Eq. (7))", f"{scene.haff_gamma:.6g}", f"{scene.haff_gamma:.6g}"),
    ]


def _figures_of(files, stem: str) -> tuple[list, list]:
    """(figures, other files) among ``files`` whose name starts with ``stem``."""
    figs, other = [], []
    for path, what in files:
        base = os.path.basename(path)
        if os.path.splitext(base)[0] != stem:
            continue
        ext = os.path.splitext(base)[1].lower()
        if ext in _IMAGE_TYPES and os.path.isfile(path):
            with open(path, "rb") as f:
                data = f.read()
            figs.append({"file": base, "what": what, "data": data, "mime": _IMAGE_TYPES[ext],
                         "size": _png_size(data)})
        else:
            other.append({"file": base, "what": what,
                          "bytes": os.path.getsize(path) if os.path.exists(path) else None})
    return figs, other


def _dep(plan, kind):
    preds = list(plan.graph.predecessors(("out", kind)))
    own = [p for p in preds if p[0] == kind]  # an output with several inputs: its own computation
    return (own or preds or [None])[0]


def report_data(plan, rep) -> dict:
    """Everything the report shows, as a plain dict.

    Parameters
    ----------
    plan : dynsys.explore.scenes.Plan
        The plan that ran (its scene and graph).
    rep : dynsys.explore.scenes.SceneReport
        What the run did (files, timings, results, notes).

    Returns
    -------
    dict
        Keys ``title``, ``generated``, ``elapsed_s``, ``sections`` (one per
        requested output: ``kind``, ``title``, ``figures`` with their PNG bytes,
        ``files``, ``tables``), ``versions``, ``scene_text``, ``scene_source``,
        ``parameters``, ``run``, ``computations`` (node, what, engine, accuracy,
        wall time in s), ``skipped``, ``not_requested``, ``notes``, ``failures``, ``work``.
    """
    from dynsys.explore.scenes import OUTPUT_KINDS, case_table

    scene = plan.scene
    results = rep.results
    used_files: set[str] = set()
    sections = []
    for kind, opts in scene.outputs.items():
        stem = os.path.splitext(opts["file"])[0]
        figs, other = _figures_of(rep.files, stem)
        used_files.update(f["file"] for f in figs + other)
        dep = _dep(plan, kind)
        res = results.get(dep)
        tables = []
        if kind == "bifurcation" and res is not None:
            tables.append(_sweep_table(res))
        elif kind == "classification" and res:
            tables.append(_case_table_html(case_table(res)))
        elif kind == "stability" and res:
            n_conv = sum(bool(r["orbit"].converged) for r in res)
            tables.append({"caption": "orbit solves", "head": ["Γ scanned", "orbits converged", "not converged"],
                           "rows": [[str(len(res)), str(n_conv), str(len(res) - n_conv)]]})
        elif kind == "trajectories" and res:
            tables.append({"caption": "Γ drawn", "head": ["label", "Γ", "orbit", "cycles shown"],
                           "rows": [[str(k), f"{v['gamma']:.6f}", str(v["signature"]), str(v["cycles"])]
                                    for k, v in res.items()]})
        elif kind == "impacts" and res:
            tables.append({"caption": "runs", "head": ["Γ", "status", "impacts", "engine", "message"],
                           "rows": [[f"{r.gamma:.6g}", str(r.status.value), str(len(r.impacts)), str(r.engine),
                                     str(r.message)] for r in res]})
        elif kind == "cascade" and res:
            from dynsys.explore.plot import cascade_points

            tables.append(_cascade_table_html(res, opts["bands"], cascade_points))
        elif kind == "family_graph" and res is not None:
            tables.append(_family_table_html(res))
        elif kind == "layer" and res is not None:
            tables.append(_layer_table(res))
        elif kind == "attractors" and res:
            tables.append(_attractor_table_html(res))
            follow = [results.get(p) for p in plan.graph.predecessors(("out", kind)) if p[0] == "follow"]
            if follow and follow[0] is not None:
                tables.append(_coexistence_table_html(follow[0]))
        elif kind == "basins" and res is not None:
            tables.append(_attractor_table_html([res], basins=True))
        elif kind == "branches" and res is not None:
            tables.append(_branches_table_html(res))
        elif kind == "chart" and res is not None:
            tables.extend(_chart_tables_html(res))
        sections.append({"kind": kind, "id": f"out-{kind}", "title": _SECTION_TITLES.get(kind, kind),
                         "figures": figs, "files": other, "tables": tables})
    loose = [{"file": os.path.basename(p), "what": w, "bytes": os.path.getsize(p) if os.path.exists(p) else None}
             for p, w in rep.files if os.path.basename(p) not in used_files]
    comps = []
    for node, dt in rep.timings.items():
        kind = node[0]
        if kind == "out":
            eng, acc, what = "—", "—", f"writes {', '.join(_files_of(rep.files, scene.outputs[node[1]]['file']))}"
        else:
            eng, acc = _engine_of(kind, results.get(node))
            if kind in _SCENE_EFFECT_KINDS:  # which effects produced the number, beside the engine
                eng = f"{eng}; effects: {_effects_text(scene.effects)}"
            what = _NODE_WORDS.get(kind, kind)
        comps.append({"node": _node_label(node), "what": what, "engine": eng, "accuracy": acc, "wall_s": float(dt)})
    planned = {n[0] for n in plan.graph if n[0] != "out"}
    skipped = [{"node": k, "what": _NODE_WORDS[k], "needed_by": _NODE_NEEDED_BY[k]}
               for k in _NODE_WORDS if k not in planned]
    return {
        "title": scene.title,
        "generated": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC"),
        "elapsed_s": float(rep.elapsed_s),
        "out_dir": os.path.abspath(rep.out_dir),
        "sections": sections,
        "loose_files": loose,
        "versions": _versions(),
        "command": " ".join(os.path.basename(a) if i == 0 else a for i, a in enumerate(sys.argv)),
        "scene_text": scene.text,
        "scene_source": scene.source,
        "parameters": _parameters(scene),
        "run": dict(scene.run),
        "computations": comps,
        "skipped": skipped,
        "not_requested": [k for k in OUTPUT_KINDS if k not in scene.outputs],
        "notes": list(rep.notes),
        "failures": list(getattr(rep, "failures", ()) or ()),  # computations that raised (the run went on)
        "work": dict(rep.work),
    }


def _files_of(files, name):
    stem = os.path.splitext(name)[0]
    return [os.path.basename(p) for p, _ in files if os.path.splitext(os.path.basename(p))[0] == stem] or ["nothing"]


def _sweep_table(sw) -> dict:
    return {"caption": "the sweep", "cards": True, "head": ["Γ values", "Γ range", "impacts recorded per Γ", "transient", "method",
                                             "bracketing fallbacks", "status", "wall time", "worker CPU time"],
            "rows": [[str(sw.gamma.size), f"{sw.gamma.min():.6g} … {sw.gamma.max():.6g}", str(sw.n_impacts),
                      str(sw.transient), str(sw.method), str(sw.fallbacks),
                      str(sw.status) + (f": {sw.message}" if sw.message else ""), f"{sw.elapsed_s:.3g} s",
                      f"{sw.worker_cpu_s:.3g} s"]]}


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


def _case_table_html(tab) -> dict:
    rows = []
    for c in tab["cases"]:
        ints = "; ".join(f"[{a:.4f}, {b:.4f}] ({n} pts)" for a, b, n in c["intervals"]) or "none found"
        inside = ", ".join(f"{k} ({n} pts)" for k, n in c["inside"].items()) or "none"
        rows.append([c["case"], f"{c['period']}T, pattern {c['pattern']}", ints, c["paper"],
                     f"({c['paper_lo']:.4f}, {c['paper_hi']:.4f})", inside])
    g = tab["grid"]
    note = (f"Γ scan: {g.size} values in [{g[0]:.6g}, {g[-1]:.6g}] (step {tab['step']:.4g}); an interval is a run "
            "of consecutive scan points with that case (edges uncertain by one step). Other orbits: " +
            (", ".join(f"{s} ({n} pts)" for s, n in tab["others"].items()) or "none") + ".")
    return {"caption": "the classifier's Γ intervals beside the paper's ranges", "id": "case-table", "cards": True,
            "head": ["case", "definition", "Γ intervals (classifier)", "paper's range", "paper's range, computed",
                     "other orbits inside the paper's range"], "rows": rows, "note": note}


def _attractor_table_html(items, basins: bool = False) -> dict:
    """The attractors of censuses (or of a basin image): kind, signature, basin fraction, multipliers or
    Lyapunov exponents, representative start; the unresolved share."""
    from dynsys.explore.scenes import attractor_rows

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


def _effects_text(effects) -> str:
    """The effects in words: ``r = 0.5, linear drag 0.777`` (``the paper's model`` for none)."""
    if effects is None or effects.is_paper:
        return "the paper's model: r = 0, no drag"
    parts = [f"r = {effects.restitution:g}"]
    if effects.drag is not None:
        parts.append(f"{effects.drag.law} drag {effects.drag.coefficient:g}")
    return ", ".join(parts)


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


def _coexistence_table_html(diag) -> dict:
    rows = [[f"{c['gamma'][0]:.4f}", f"{c['gamma'][1]:.4f}", str(c["points"]), " + ".join(c["signatures"])]
            for c in diag.coexistence()]
    return {"caption": "Γ intervals where the followed attractors differ (coexistence)", "id": "coexistence-table",
            "head": ["Γ from", "Γ to", "Γ points", "attractors (orbits through a chatter counted as one family)"],
            "rows": rows or [["—", "—", "0", "none"]], "numeric": {0, 1, 2},
            "note": diag.message + "; edges uncertain by one Γ step."}


def _closed_forms():
    from dynsys.orbits import bifurcation as bif

    return {"loss-of-sticking": bif.loss_of_sticking_gamma, "period-doubling": bif.period_doubling_gamma,
            "onset-of-sticking": bif.onset_of_sticking_gamma, "grazing": bif.grazing_gamma}


def _cascade_table_html(got: dict, bands, cascade_points) -> dict:
    """Located points; where a band has one point of a kind with a closed form, that form beside it."""
    forms = _closed_forms()
    rows = []
    status = []
    for b in bands:
        t = got.get(b)
        pts = cascade_points(t)
        for p in pts:
            same = [q for q in pts if q["kind"] == p["kind"]]
            cf, diff = "—", "—"
            if p["kind"] in forms and len(same) == 1:
                x = forms[p["kind"]](int(b))
                cf, diff = f"{x:.12f}", f"{p['gamma'] - x:+.1e}"
            rows.append([str(b), f"{p['gamma']:.12f}", str(p["kind"]), str(p["before"]), str(p["after"]), cf, diff])
        if t is None:
            status.append(f"band {b}: not available")
        elif not Status(getattr(t, "status", Status.COMPLETED)).ok:
            status.append(f"band {b}: {t.status} ({t.message})")
    from dynsys.orbits.bifurcation import ROOT_XTOL

    note = (f"Located points are roots of smooth event functions (brentq to {ROOT_XTOL:g} in Γ); the closed form is the "
            "band's formula for that kind (dynsys.orbits.bifurcation) where the band has one point of the kind. " +
            (" ".join(status) if status else "All bands complete."))
    return {"caption": "located bifurcation points", "id": "cascade-table",
            "head": ["band", "Γ (located)", "kind", "before", "after", "Γ (closed form)", "located − closed form"],
            "rows": rows, "note": note, "numeric": {1, 5, 6}, "nowrap": {2, 3, 4}}


def _family_table_html(G) -> dict:
    def name(n):
        a = G.nodes[n]
        if n == "rest":
            return "rest"
        return f"{a.get('signature', n)} [{float(a['gamma_lo']):.5f}, {float(a['gamma_hi']):.5f}]"

    rows = [[name(u), name(v), str(a.get("kind", "")), f"{float(a.get('gamma', math.nan)):.12f}"]
            for u, v, a in sorted(G.edges(data=True), key=lambda e: float(e[2].get("gamma", 0.0)))]
    return {"caption": f"edges of the graph ({G.number_of_nodes()} families, {G.number_of_edges()} bifurcations)",
            "head": ["from family (Γ interval)", "to family (Γ interval)", "bifurcation", "Γ"], "rows": rows,
            "numeric": {3}, "nowrap": {2}}


# -----------------------------------------------------------------------------
# rendering
# -----------------------------------------------------------------------------

_CSS = """
:root { --fg: #1b1f24; --muted: #57606a; --line: #d0d7de; --bg-alt: #f6f8fa; --accent: #0b5cad; }
* { box-sizing: border-box; }
html { -webkit-text-size-adjust: 100%; }
body { margin: 0; color: var(--fg); background: #fff; line-height: 1.5;
       font: 16px/1.5 system-ui, -apple-system, "Segoe UI", Roboto, "Noto Sans", "DejaVu Sans", sans-serif; }
main { max-width: 64rem; margin: 0 auto; padding: 1rem 1rem 3rem; }
header { border-bottom: 1px solid var(--line); margin-bottom: 1rem; }
h1 { font-size: 1.5rem; line-height: 1.25; margin: 0.5rem 0; }
h2 { font-size: 1.25rem; margin: 2rem 0 0.5rem; padding-top: 0.5rem; border-top: 1px solid var(--line); }
h3 { font-size: 1.05rem; margin: 1.25rem 0 0.4rem; }
p.meta, .note, figcaption, p.tcap { color: var(--muted); font-size: 0.9rem; }
.phone-only { display: none; }
a { color: var(--accent); }
nav.toc { background: var(--bg-alt); border: 1px solid var(--line); border-radius: 6px; padding: 0.5rem 1rem; }
nav.toc ol { margin: 0.25rem 0; padding-left: 1.25rem; columns: 2 16rem; }
figure { margin: 1rem 0; }
.figbox { overflow-x: auto; -webkit-overflow-scrolling: touch; }
figure img { display: block; max-width: 100%; height: auto; border: 1px solid var(--line); background: #fff; }
.scroll { overflow-x: auto; -webkit-overflow-scrolling: touch; margin: 0.5rem 0 1rem; }
table { border-collapse: collapse; font-size: 0.9rem; }
p.tcap { margin: 0.75rem 0 0.25rem; }
th, td { border: 1px solid var(--line); padding: 0.3rem 0.5rem; text-align: left; vertical-align: top; }
th { background: var(--bg-alt); font-weight: 600; }
td.nowrap { white-space: nowrap; }
td.num { font-variant-numeric: tabular-nums; font-family: ui-monospace, "DejaVu Sans Mono", monospace;
         white-space: nowrap; text-align: right; }
tbody tr:nth-child(even) td { background: #fbfcfd; }
pre { background: var(--bg-alt); border: 1px solid var(--line); border-radius: 6px; padding: 0.75rem;
      overflow-x: auto; font-size: 0.85rem; line-height: 1.4; }
ul.files { padding-left: 1.25rem; }
@media (min-width: 40.01rem) {
  figure img { width: auto; max-height: 92vh; }  /* a tall figure (Fig. 3) fits the screen */
}
@media (max-width: 40rem) {
  body { font-size: 15px; }
  main { padding: 0.75rem 0.6rem 2rem; }
  h1 { font-size: 1.3rem; }
  table { font-size: 0.8rem; }
  th, td { padding: 0.25rem 0.35rem; }
  table.cards, table.cards tbody, table.cards tr, table.cards td { display: block; }
  table.cards thead { display: none; }
  table.cards tr { border: 1px solid var(--line); border-radius: 6px; margin: 0 0 0.6rem; padding: 0.3rem 0.5rem; }
  table.cards td { border: none; padding: 0.1rem 0; text-align: left; white-space: normal; background: none; }
  table.cards td::before { content: attr(data-label) ": "; font-weight: 600; color: var(--muted); }
  table.cards tbody tr:nth-child(even) td { background: none; }
  table.cards td.num::before { font-family: system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif; }
  /* figures at ~1.4 times the phone's width (their text legible), panned sideways */
  figure img { width: 36rem; max-width: none; }
  .phone-only { display: inline; }
}
@media print {
  body { font-size: 10pt; }
  main { max-width: none; padding: 0; }
  nav.toc { display: none; }
  h2 { break-after: avoid; page-break-after: avoid; border-top: none; }
  figure, table, pre, tr { break-inside: avoid; page-break-inside: avoid; }
  figure img { max-width: 100%; max-height: 22cm; width: auto; border: none; }
  .phone-only { display: none; }
  .scroll { overflow: visible; }
  a { color: inherit; text-decoration: none; }
  pre { white-space: pre-wrap; }
}
"""


_NUM_CLASS = ' class="num"'
_NOWRAP = ' class="nowrap"'


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _table(t: dict) -> str:
    num = t.get("numeric", set())
    nowrap = t.get("nowrap", set())  # columns of words that must not break at their hyphens
    out = []
    # the caption stays outside the scrolling box, so a phone shows all of it
    if t.get("caption"):
        out.append(f'<p class="tcap">{_e(t["caption"])}</p>')
    # "cards": on a phone each row becomes a block of "header: value" lines (CSS below)
    attrs = (f' id="{_e(t["id"])}"' if t.get("id") else "") + (' class="cards"' if t.get("cards") else "")
    out.append(f'<div class="scroll"><table{attrs}>')
    head = t["head"]
    out.append("<thead><tr>" + "".join(f'<th scope="col">{_e(h)}</th>' for h in head) + "</tr></thead><tbody>")
    for r in t["rows"]:
        out.append("<tr>" + "".join(f'<td{_NUM_CLASS if i in num else (_NOWRAP if i in nowrap else "")} '
                                    f'data-label="{_e(head[i])}">{_e(c)}</td>' for i, c in enumerate(r)) + "</tr>")
    out.append("</tbody></table></div>")
    if t.get("note"):
        out.append(f'<p class="note">{_e(t["note"])}</p>')
    return "\n".join(out)


def _figure(f: dict) -> str:
    uri = f"data:{f['mime']};base64," + base64.b64encode(f["data"]).decode("ascii")
    size = ""
    if f.get("size"):
        w, h = f["size"]
        size = f' width="{int(w)}" height="{int(h)}"'
    return (f'<figure><div class="figbox"><img src="{uri}"{size} alt="{_e(f["what"])}" loading="eager" '
            f'decoding="sync"></div><figcaption>{_e(f["what"])} (<a href="{_e(f["file"])}">{_e(f["file"])}</a>)'
            '<span class="phone-only"> · swipe sideways to see all of it</span></figcaption></figure>')


def _files(items) -> str:
    if not items:
        return ""
    li = []
    for f in items:
        size = "" if f.get("bytes") is None else f" ({_size(f['bytes'])})"
        li.append(f'<li><a href="{_e(f["file"])}">{_e(f["file"])}</a>{_e(size)}: {_e(f["what"])}</li>')
    return '<ul class="files">' + "".join(li) + "</ul>"


def _size(n: int) -> str:
    for unit in ("B", "kB", "MB"):
        if n < 1000 or unit == "MB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000.0
    return f"{n} B"  # pragma: no cover


def render_report(data: dict) -> str:
    """The report page (HTML5 text) for the dict of :func:`report_data`."""
    secs = data["sections"]
    toc_items = [(s["id"], s["title"]) for s in secs] + [("provenance", "Provenance"),
                                                           ("computations", "Computations and wall times"),
                                                           ("skipped", "What the planner skipped"),
                                                           ("scene", "The scene as given")]
    body = [f"<header><h1>{_e(data['title'])}</h1>",
            f'<p class="meta">dynsys {_e(data["versions"].get("dynsys", "?"))} · generated {_e(data["generated"])} · '
            f"{len(secs)} requested output{'s' if len(secs) != 1 else ''} · total wall time "
            f"{data['elapsed_s']:.1f} s · folder <code>{_e(data['out_dir'])}</code></p></header>"]
    if data.get("failures"):
        body.append('<p class="note"><strong>Failed computations</strong> (their outputs are missing): ' +
                    " ".join(_e(n) + "." for n in data["failures"]) + "</p>")
    if data["notes"]:
        body.append('<p class="note"><strong>Notes:</strong> ' + " ".join(_e(n) + "." for n in data["notes"]) + "</p>")
    if len(secs) >= TOC_MIN_OUTPUTS:
        body.append('<nav class="toc" aria-label="contents"><strong>Contents</strong><ol>' +
                    "".join(f'<li><a href="#{_e(i)}">{_e(t)}</a></li>' for i, t in toc_items) + "</ol></nav>")
    for s in secs:
        body.append(f'<section id="{_e(s["id"])}"><h2>{_e(s["title"])}</h2>')
        body.extend(_figure(f) for f in s["figures"])
        body.extend(_table(t) for t in s["tables"])
        if s["files"]:
            body.append("<h3>Data files</h3>" + _files(s["files"]))
        if not (s["figures"] or s["tables"] or s["files"]):
            body.append('<p class="note">Nothing was produced for this output (see the notes above).</p>')
        body.append("</section>")
    v = data["versions"]
    body.append('<section id="provenance"><h2>Provenance</h2>' + _table({
        "caption": "software and invocation", "head": ["item", "version or value"],
        "rows": [[k, x] for k, x in v.items()] + [["command", data["command"]], ["scene", data["scene_source"]]]}))
    body.append("<h3>Parameters</h3>" + _table({
        "caption": "SI values and the model's dimensionless units (phase ωt in rad, lengths g/ω², velocities g/ω)",
        "head": ["quantity", "symbol", "SI", "dimensionless"], "rows": [list(r) for r in data["parameters"]],
        "cards": True}))
    body.append("<h3>Run settings</h3>" + _table({"head": ["[run] key", "value"],
                                                  "rows": [[k, x] for k, x in data["run"].items()]}))
    if data["work"]:
        body.append("<h3>Work done</h3>" + _table({"head": ["unit", "count"],
                                                   "rows": [[k, x] for k, x in sorted(data["work"].items())],
                                                   "numeric": {1}}))
    body.append("</section>")
    body.append('<section id="computations"><h2>Computations and wall times</h2>' + _table({
        "caption": "every node of the plan, in the order it ran (wall time under the machine's load at the time)",
        "head": ["node", "what", "engine", "accuracy", "wall time (s)"], "cards": True,
        "rows": [[c["node"], c["what"], c["engine"], c["accuracy"], f"{c['wall_s']:.3f}"]
                 for c in data["computations"]], "numeric": {4}}) +
                f'<p class="note">Sum of the nodes: {sum(c["wall_s"] for c in data["computations"]):.1f} s; '
                f'the whole run: {data["elapsed_s"]:.1f} s.</p></section>')
    sk = data["skipped"]
    body.append('<section id="skipped"><h2>What the planner skipped</h2>'
                '<p>The planner runs only what a requested output needs. Not run:</p>' +
                (_table({"head": ["computation", "what it computes", "would run for the output"], "cards": True,
                         "rows": [[s["node"], s["what"], s["needed_by"]] for s in sk]}) if sk else
                 "<p>nothing: every kind of computation was needed.</p>") +
                "<p>Outputs not requested: " + (_e(", ".join(data["not_requested"])) or "none") + ".</p>" +
                ("<h3>Other files written</h3>" + _files(data["loose_files"]) if data["loose_files"] else "") +
                "</section>")
    body.append(f'<section id="scene"><h2>The scene as given</h2><p class="meta">{_e(data["scene_source"])}</p>'
                f"<pre>{_e(data['scene_text'])}</pre></section>")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            '<meta name="viewport" content="width=device-width, initial-scale=1">'
            # no request may leave the file: forbid everything but inline styles and data: images
            "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; img-src data:; "
            "style-src 'unsafe-inline'\">"
            f"<title>{_e(data['title'])} · dynsys report</title><style>{_CSS}</style></head>\n<body><main>\n" +
            "\n".join(body) + "\n</main></body></html>\n")


def write_report(report_data: dict, path) -> str:
    """Render the report (:func:`render_report`) and write it to ``path``; returns the path."""
    text = render_report(report_data)
    from dynsys._io import atomic_write_text

    return atomic_write_text(os.fspath(path), text)
