"""Figures and numbers of docs/continuation.md (public API only).

1. ``branches_r05.png``: r = 0.5, the cascade's branches (the period-1 orbit through
   its fold onto the saddle, the doubled branches) and the chattering orbit's
   branch, over the attractor followed from a start;
2. ``branches_r0_band1.png``: the paper's ball, band 1: every family's branch,
   the flight-locked orbit's unstable part past its flip;
3. ``chart.png``: the (Γ, r) chart;
4. ``branches_r0_one_seed.png``: the paper's ball from one seed: the period-1 sticking orbit
   at Γ = 2 continued up to Γ = 8 as one branch of segments, through every loss and onset
   of sticking, flip (the parent goes on unstable, the doubled branch is switched onto) and
   grazing, over the motion from rest followed up in Γ.

Writes ``continuation_figures.json`` (the located points, the loci's ends, the
boundaries, δ_r, timings) next to the figures.
Usage: ``python studies/continuation_figures.py [--out docs/figures] [--quick] [--only one-seed]``.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

import numpy as np


def main(argv=None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import dynsys
    from dynsys import Effects
    from dynsys.explore.chart import chart
    from dynsys.explore.continuation_plots import branch_diagram, chart_figure
    from dynsys.orbits import closed_forms as CF
    from dynsys.orbits.diagrams import attractor_diagram, diagram_start

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/figures")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", choices=("one-seed",), default=None, help="draw only this figure")
    a = ap.parse_args(argv)
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    res = {}
    t = time.perf_counter()
    seed = dynsys.find_orbit(2.0)
    one = dynsys.continue_orbit(seed, "gamma", (2.0, 8.0))
    res["r0_one_seed"] = {"segments": list(one.signatures), "points": len(one), "status": one.status.value,
                          "end": one.end, "seconds": time.perf_counter() - t,
                          "events": [(sp.kind, sp.parameter, sp.precision, one.segments[sp.segment].signature)
                                     for sp in one.special_points if sp.kind != "range-end"]}
    data1 = attractor_diagram(np.linspace(2.0, 8.0, 200 if a.quick else 900), lambda g: (g, 0.0),
                              diagram_start(2.0, 0.0), with_phases=True)
    branch_diagram([one], out / "branches_r0_one_seed.png", diagram=data1,
                   title="r = 0 from one seed: 1T:S at Γ = 2 continued to 8, one branch of segments\n"
                         "(dashed: unstable; grey: the motion followed up in Γ)")
    if a.only == "one-seed":
        path = out / "continuation_figures_one_seed.json"
        path.write_text(json.dumps(res, indent=1, default=float))
        print(json.dumps(res["r0_one_seed"], indent=1, default=float))
        return 0
    r = 0.5
    t = time.perf_counter()
    casc = dynsys.cascade(effects=Effects(restitution=r), max_period=8)
    chat = dynsys.find_orbit(1.05, effects=Effects(restitution=r))
    bc = dynsys.continue_orbit(chat, "gamma", (1.0001, 1.75))
    res["r05"] = {"points": [{"kind": p.kind, "gamma": p.gamma, "before": p.before, "after": p.after,
                              "uncertainty": p.uncertainty} for p in casc.points],
                  "closed_forms": {"fold": CF.saddle_node_gamma(r), "flip": CF.flip_gamma(r)},
                  "chattering_orbit": {"signature": bc.signature, "end": [(sp.kind, sp.parameter, sp.precision)
                                                                          for sp in bc.special_points]},
                  "seconds": time.perf_counter() - t}
    data = attractor_diagram(np.linspace(1.01, 1.75, 150 if a.quick else 500), lambda g: (g, r),
                             diagram_start(1.01, r), with_phases=True)
    branch_diagram(list(casc.branches) + [bc], out / "branches_r05.png", diagram=data,
                   title="r = 0.5: the period-1 orbit through its fold (saddle dashed), the doubled branches, the "
                         "chattering orbit 1T:C; grey: the attractor followed up from Γ = 1.01 (a chattering start)")
    t = time.perf_counter()
    c0 = dynsys.cascade(1)
    res["r0_band1"] = {"branches": [{"signature": b.signature, "range": list(b.range), "end": b.end,
                                     "unstable_points": int(np.count_nonzero(~b.stable)),
                                     "special_points": [(sp.kind, sp.parameter) for sp in b.special_points]}
                                    for b in c0.branches], "seconds": time.perf_counter() - t}
    data0 = attractor_diagram(np.linspace(1.05, 4.7, 150 if a.quick else 500), lambda g: (g, 0.0),
                              diagram_start(1.05, 0.0), with_phases=True)
    branch_diagram(list(c0.branches), out / "branches_r0_band1.png", diagram=data0,
                   title="the paper's ball, band 1: every family's branch (the flight-locked 1T:I unstable past its "
                         "flip, dashed); grey: the motion from rest followed up in Γ")
    t = time.perf_counter()
    ch = chart(boundary_points=8 if a.quick else 24, max_period=4 if a.quick else 8)
    res["chart"] = {"seconds": time.perf_counter() - t, "status": ch.status.value,
                    "loci": [{"kind": L.kind, "signature": L.signature, "points": len(L), "r_range": list(L.r_range),
                              "ends": [(e.kind, e.parameter, e.detail) for e in L.ends]} for L in ch.loci],
                    "chattering": ch.chattering, "grazing": ch.grazing, "accumulation": ch.accumulation}
    flip1 = ch.locus("flip", 1)
    rs = np.linspace(0.01, 0.95, 50)
    res["chart"]["flip1_max_error_vs_closed_form"] = float(max(abs(flip1.at(float(x))[0] - CF.flip_gamma(float(x)))
                                                               for x in rs))
    chart_figure(ch, out / "chart.png")
    (out / "continuation_figures.json").write_text(json.dumps(res, indent=1, default=float))
    print(json.dumps({k: v.get("seconds") for k, v in res.items()}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
