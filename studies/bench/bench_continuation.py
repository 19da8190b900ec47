"""Benchmark of continuation (issue 17): a 1000-point branch and the (Γ, r) chart, as ratios in one run.

* **A 1000-point branch**: the period-1 orbit at r = 0.5 continued from Γ = 1.2
  through its fold to Γ = 2 with the step held at a size that gives ~1000 points (1007)
  (``ds = ds_max``), with the compiled corrector
  (:func:`dynsys.step.kernel.correct_core`, the default on the kernel) and, as the
  baseline interleaved with it, the same continuation with the corrector loop run
  in Python on the kernel's compiled compositions (what the engine-neutral path
  does).  Seconds per branch and per point, and their ratio.
* **The chart** (:func:`dynsys.explore.chart.chart`, periods 1-8, 24 boundary r)
  on 2 worker processes, and on 1 as the baseline.

Prints JSON with the machine load; ``--json FILE`` writes it.
Run: ``python studies/bench/bench_continuation.py [--quick] [--json FILE]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time


def branch_bench(rounds):
    import dynsys.orbits.continuation as C
    from dynsys import Effects
    from dynsys.orbits import closed_forms as CF
    from dynsys.orbits.returnmap import solve_orbit
    from dynsys.step import compiled

    compiled.compile_entries()
    cf = CF.period_n_orbit(1.2, 0.5, 1)
    orb = solve_orbit(1.2, cf["phase"], 1, 1, relative_velocity=cf["w_minus"], effects=Effects(restitution=0.5))
    st = C.ContinuationParameters(ds=3.0e-3, ds_max=3.0e-3, ds_min=1e-9)  # ~1000 points (1007)
    C.continue_orbit(orb, "gamma", (1.0, 2.0), settings=st)
    best = {"compiled_corrector": math.inf, "python_corrector": math.inf}
    points = {}
    orig = C._Family.corrector
    for _ in range(rounds):
        for name in best:
            if name == "python_corrector":
                C._Family.corrector = lambda self: None  # the engine-neutral loop of _correct
            try:
                t = time.perf_counter()
                br = C.continue_orbit(orb, "gamma", (1.0, 2.0), settings=st)
                best[name] = min(best[name], time.perf_counter() - t)
            finally:
                C._Family.corrector = orig
            points[name] = len(br)
    return {"points": points, "seconds": best, "us_per_point": {k: v / points[k] * 1e6 for k, v in best.items()},
            "ratio_python_to_compiled": best["python_corrector"] / best["compiled_corrector"],
            "special_points": [(sp.kind, sp.parameter) for sp in br.special_points]}


def chart_bench(quick):
    from dynsys.explore.chart import chart

    kw = dict(boundary_points=6, max_period=4) if quick else {}
    out = {}
    for w in (2, 1):
        t = time.perf_counter()
        ch = chart(workers=w, **kw)
        out[f"workers_{w}_s"] = time.perf_counter() - t
        out["status"] = ch.status.value
    out["ratio_1_to_2_workers"] = out["workers_1_s"] / out["workers_2_s"]
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    res = {"load_start": os.getloadavg()[0], "machine": f"{os.cpu_count()} cores"}
    res["branch"] = branch_bench(1 if a.quick else 3)
    res["chart"] = chart_bench(a.quick)
    res["load_end"] = os.getloadavg()[0]
    print(json.dumps(res, indent=1))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=1)


if __name__ == "__main__":
    main()
