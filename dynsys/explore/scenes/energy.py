"""``[outputs.energy]``: Fig. 3, the power input P and the temperature E₀ per grain against Γ
(dynsys.energy_report at every Γ of the orbit scan), and the numbers as CSV."""

from __future__ import annotations

import os

from dynsys.explore.scenes.base import _BOTH, _FIGURE, OutputKind, _ge, _in, _Key
from dynsys.explore.scenes.scans import energy_node


OPTIONS = {
    "resolution": _Key((int,), 0, _ge(0)),
    "energy_model": _Key((str,), "", _in("", "dissipated", "paper-eq6"), "('' : [system].energy_model)"),
    "file": _Key((str,), "fig3_energy.png"),
}


def _out_energy(ctx, deps, *, key, opts):
    from dynsys.explore import plot

    e = deps[key]
    ctx.save_figure(opts["file"], f"Fig. 3: P and E₀ vs Γ ({e['model']} energy model)",
                    lambda: plot.fig3_energy(e["rows"], energy_model=e["model"]))
    csv = ["gamma,power_W,temperature_J,paper_temperature_J,method,case"]
    csv += [f"{r['gamma']!r},{r['power_W']!r},{r['temperature_J']!r},{r['paper_temperature_J']!r},"
            f"{r['method']},{r['case']}" for r in e["rows"]]
    ctx.save_text(os.path.splitext(opts["file"])[0] + ".csv", "P (W/grain) and E₀ (J/grain) per Γ",
                  "\n".join(csv) + "\n")


def _plan(plan, scene, o, E):
    r = o["resolution"] or scene.gamma["resolution"]
    model = o["energy_model"] or scene.energy_model  # '' means [system].energy_model: say which
    dep = energy_node(plan, r, model, E)
    return dep, [dep]


KIND = OutputKind(name="energy", options=OPTIONS, suffixes=_FIGURE, derived=(".csv",), effects=_BOTH,
                  title="Fig. 3: energy input and temperature", plan=_plan, write=_out_energy)
