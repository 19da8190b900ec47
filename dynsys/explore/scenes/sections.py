"""The sections of a scene's ``report.html``: :func:`report_data` collects, per requested output,
its figures and the tables its kind's module makes (:attr:`OutputKind.report`), then the
provenance of the run (versions, the scene, the parameters in SI and dimensionless units, every
computation's engine, accuracy and wall time, what the planner skipped).  The page itself is
rendered by :mod:`dynsys.explore.report`, which knows nothing of scenes."""

from __future__ import annotations

import datetime as _dt
import os
import sys

from dynsys.explore.report import _IMAGE_TYPES, _png_size, _versions
from dynsys.explore.scenes.base import _effects_text, _preset_of
from dynsys.explore.scenes.registry import NODES, OUTPUT_KINDS, OUTPUTS

__all__ = ["report_data"]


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
        spec = OUTPUTS[kind]
        tables = list(spec.report(plan, rep, opts, res, results)) if spec.report is not None else []
        sections.append({"kind": kind, "id": f"out-{kind}", "title": OUTPUTS[kind].title,
                         "figures": figs, "files": other, "tables": tables})
    loose = [{"file": os.path.basename(p), "what": w, "bytes": os.path.getsize(p) if os.path.exists(p) else None}
             for p, w in rep.files if os.path.basename(p) not in used_files]
    comps = []
    for node, dt in rep.timings.items():
        kind = node[0]
        if kind == "out":
            eng, acc, what = "—", "—", f"writes {', '.join(_files_of(rep.files, scene.outputs[node[1]]['file']))}"
        else:
            spec = NODES.get(kind)
            eng, acc = (spec.engine_of(results.get(node)) if spec is not None and spec.engine_of is not None
                        else ("—", "—"))
            if spec is not None and spec.scene_effects:  # which effects produced the number, beside the engine
                eng = f"{eng}; effects: {_effects_text(scene.effects)}"
            what = spec.words if spec is not None and spec.words else kind
        comps.append({"node": _node_label(node), "what": what, "engine": eng, "accuracy": acc, "wall_s": float(dt)})
    planned = {n[0] for n in plan.graph if n[0] != "out"}
    skipped = [{"node": k, "what": n.words, "needed_by": n.needed_by}
               for k, n in NODES.items() if n.words and k not in planned]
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
