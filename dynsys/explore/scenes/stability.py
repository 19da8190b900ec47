"""``[outputs.stability]``: the nontrivial Floquet multiplier of the orbit at every Γ of the
orbit scan, with the flight-locked closed form."""

from __future__ import annotations

from dynsys.explore.scenes.base import _BOTH, _FIGURE, OutputKind, _ge, _Key
from dynsys.explore.scenes.scans import orbits_node


OPTIONS = {
    "resolution": _Key((int,), 0, _ge(0)),
    "file": _Key((str,), "stability.png"),
}


def _out_stability(ctx, deps, *, key, opts):
    from dynsys.explore import plot

    ctx.save_figure(opts["file"], "nontrivial Floquet multiplier λ vs Γ", lambda: plot.stability(deps[key]))


def _report(plan, rep, opts, res, results):
    if not res:
        return []
    n_conv = sum(bool(r["orbit"].converged) for r in res)
    return [{"caption": "orbit solves", "head": ["Γ scanned", "orbits converged", "not converged"],
             "rows": [[str(len(res)), str(n_conv), str(len(res) - n_conv)]]}]


def _plan(plan, scene, o, E):
    dep = orbits_node(plan, o["resolution"], E)
    return dep, [dep]


KIND = OutputKind(name="stability", options=OPTIONS, suffixes=_FIGURE, effects=_BOTH,
                  title="Stability: Floquet multipliers", plan=_plan, write=_out_stability, report=_report)
