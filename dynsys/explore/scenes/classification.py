"""``[outputs.classification]``: the Case I-IV table, the classifier's Γ intervals over the orbit
scan beside the paper's ranges (computed), as markdown and JSON."""

from __future__ import annotations

import collections
import json
import math
import os

import numpy as np

from dynsys.explore.scenes.base import _BOTH, OutputKind, _ge, _Key
from dynsys.explore.scenes.scans import orbits_node


OPTIONS = {
    "resolution": _Key((int,), 0, _ge(0), "Γ values classified (0: [gamma].resolution)"),
    "file": _Key((str,), "cases.md"),
}


def _paper_ranges():
    """The paper's Γ ranges of Cases I-IV, with its 4.6 computed (grazing, docs/model.md)."""
    from scipy.optimize import brentq

    from dynsys.config.params import critical_gamma

    def graze(k):
        return brentq(lambda G: math.sqrt(G * G - 1) + math.asin(1 / G) - (k + 0.5) * math.pi, 1.0 + 1e-12, 50.0,
                      xtol=1e-15, rtol=8.9e-16)

    c1, c2, c3 = critical_gamma(1), critical_gamma(2), critical_gamma(3)
    g46 = graze(1)
    return {
        "I": (1.0, c1, "1 < Γ < Γc1"),
        "II": (c1, g46, "Γc1 < Γ < 4.6"),
        "III": (g46, c2, "4.6 < Γ < Γc2"),
        "IV": (c2, c3, "Γc2 < Γ < Γcert < Γc3"),
    }


def _case_intervals(rows):
    """Contiguous scan intervals per case: {case: [(Γ_first, Γ_last, n_points)]}."""
    out = collections.defaultdict(list)
    cur = None
    for r in rows:
        if cur and cur[0] == r["case"]:
            cur[2] = r["gamma"]
            cur[3] += 1
        else:
            if cur:
                out[cur[0]].append(tuple(cur[1:]))
            cur = [r["case"], r["gamma"], r["gamma"], 1]
    if cur:
        out[cur[0]].append(tuple(cur[1:]))
    return out


def case_table(rows) -> dict:
    """The Case I-IV table: the classifier's Γ intervals beside the paper's ranges.

    Parameters
    ----------
    rows : list of dict
        Classified scan points (``gamma``, ``case``, ``signature``), in increasing Γ.

    Returns
    -------
    dict
        ``grid`` (the scanned Γ), ``step`` (smallest Γ step), ``cases`` (one dict
        per case I-IV: ``case``, ``period``, ``pattern``, ``intervals`` [(Γ_first,
        Γ_last, n_points)], ``paper`` (the paper's range in words), ``paper_lo``,
        ``paper_hi`` (that range computed), ``inside`` {orbit: n_points} of other
        orbits found inside it) and ``others`` {signature: n_points} of scan
        points no case describes.  Used by the markdown table and the HTML report.
    """
    from dynsys.orbits.classification import CASE_DEFINITIONS

    ranges = _paper_ranges()
    iv = _case_intervals(rows)
    grid = np.array([r["gamma"] for r in rows])
    cases = []
    for case in ("I", "II", "III", "IV"):
        per, pat = CASE_DEFINITIONS[case]
        lo, hi, txt = ranges[case]
        inside = collections.Counter(r["signature"] if r["case"] == "other" else f"Case {r['case']}"
                                     for r in rows if lo < r["gamma"] < hi and r["case"] != case)
        cases.append({"case": case, "period": per, "pattern": pat, "intervals": list(iv.get(case, [])),
                      "paper": txt, "paper_lo": lo, "paper_hi": hi, "inside": dict(sorted(inside.items()))})
    others = collections.Counter(r["signature"] for r in rows if r["case"] == "other")
    return {"grid": grid, "step": float(np.diff(grid).min()) if grid.size > 1 else 0.0, "cases": cases,
            "others": dict(sorted(others.items()))}


def _out_classification(ctx, deps, *, key, opts):
    rows = deps[key]
    tab = case_table(rows)
    grid, dg = tab["grid"], tab["step"]
    lines = [f"# Cases I–IV found by the classifier ({ctx.scene.title})", "",
             f"Γ scan: {grid.size} values in [{grid[0]:.6g}, {grid[-1]:.6g}] (step {dg:.4g}); "
             "each interval below is a run of consecutive scan points with that case "
             "(edges uncertain by one step).", "",
             "| case | definition | Γ intervals (classifier) | paper's range | paper's range, computed | "
             "other orbits found inside the paper's range |",
             "|---|---|---|---|---|---|"]
    for c in tab["cases"]:
        ints = "; ".join(f"[{a:.4f}, {b:.4f}] ({n} pts)" for a, b, n in c["intervals"]) or "none found"
        inside_txt = ", ".join(f"{k} ({n} pts)" for k, n in c["inside"].items()) or "none"
        lines.append(f"| {c['case']} | {c['period']}T, pattern {c['pattern']} | {ints} | {c['paper']} | "
                     f"({c['paper_lo']:.4f}, {c['paper_hi']:.4f}) | {inside_txt} |")
    lines += ["", "Other orbits (signature: scan points): " +
              (", ".join(f"{s}: {n}" for s, n in tab["others"].items()) or "none"), ""]
    ctx.save_text(opts["file"], "Case I–IV table (classifier vs the paper's Γ ranges)", "\n".join(lines) + "\n")
    ctx.save_text(os.path.splitext(opts["file"])[0] + ".json", "classification of every scanned Γ",
                  json.dumps([{k: r[k] for k in ("gamma", "case", "signature", "reason")} for r in rows], indent=1))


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


def _report(plan, rep, opts, res, results):
    return [_case_table_html(case_table(res))] if res else []


def _plan(plan, scene, o, E):
    dep = orbits_node(plan, o["resolution"], E)
    return dep, [dep]


KIND = OutputKind(name="classification", options=OPTIONS, suffixes=(".md",), derived=(".json",), effects=_BOTH,
                  title="Cases I–IV", plan=_plan, write=_out_classification, report=_report)
