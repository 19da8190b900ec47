"""Peak memory per impact: ``simulate --impacts N`` and an M-point scene (issue 13).

Each measurement runs in a fresh subprocess and takes the peak resident set
(``ru_maxrss``) *minus* the same process's peak just before the measured call
(after the imports and a 10-impact warm-up run); the bytes per impact are the
slope of that between a run of N/10 and one of N impacts, so fixed costs
(matplotlib's first figure, compiled kernels) cancel.  That difference is what the entry points' memory estimates predict
(``dynsys._limits.RECORD_BYTES_PER_IMPACT``,
``dynsys.explore.scenes.Plan.memory_estimate``), so the table prints the ratio
measured / estimated: above 1 the estimate is optimistic.

Usage::

    python studies/bench/bench_memory.py                       # 10^7 impacts, 10^6-point scene
    python studies/bench/bench_memory.py --impacts 1000000 --scene-points 200000   # quicker

Timings are wall times on a shared machine (the load is printed); only the
memory figures are the result.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

_SIMULATE = r"""
import json, resource, sys, time
from dynsys.engines.engine import simulate
simulate(3.9, n_impacts=10, engine=sys.argv[2])
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
r = simulate(3.9, n_impacts=int(sys.argv[1]), engine=sys.argv[2], max_cycles=1e300)
dt = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"base_kb": base, "peak_kb": peak, "seconds": dt, "impacts": len(r.impacts), "status": r.status.value}))
"""

_SCENE = r"""
import json, resource, sys, tempfile, time
from dynsys.explore.scenes import build_plan, parse_scene
from dynsys.explore.sweeps import run_lanes
n_gamma, impacts, transient = map(int, sys.argv[1:4])
text = f'''
[gamma]
min = 1.2
max = 7.8
[run]
impacts = {impacts}
transient = {transient}
[outputs.bifurcation]
resolution = {n_gamma}
file = "fig.png"
'''
plan = build_plan(parse_scene(text))
est = sum(plan.memory_estimate().values())
run_lanes([2.0, 3.0], n_impacts=3)  # compile the kernels before the baseline
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
with tempfile.TemporaryDirectory() as d:
    rep = plan.run(d, workers=1, progress=False)
dt = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"base_kb": base, "peak_kb": peak, "seconds": dt, "impacts": n_gamma * impacts,
                  "estimate_bytes": est, "ok": rep.ok}))
"""


def _run(code, *args):
    env = {**os.environ, "PYTHONPATH": ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""), "MPLBACKEND": "Agg",
           "DYNSYS_MAX_MEMORY": "1e15"}
    p = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True, env=env,
                       check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--impacts", type=int, default=10_000_000, help="impacts of the simulate run")
    ap.add_argument("--engine", default="heyoka", choices=["heyoka", "closed-form"])
    ap.add_argument("--scene-points", type=int, default=1_000_000, help="recorded impacts of the scene (Γ × impacts)")
    ap.add_argument("--scene-impacts", type=int, default=100, help="recorded impacts per Γ of the scene")
    ap.add_argument("--json", default="", help="also write the results to this file")
    a = ap.parse_args(argv)
    from dynsys._limits import format_bytes
    from dynsys._limits import RECORD_BYTES_PER_IMPACT

    load = os.getloadavg()
    rows = []
    # the slope between a run of N/10 and one of N impacts: fixed costs (the figure,
    # matplotlib's first draw, heyoka's compiled integrator) cancel
    s1 = _run(_SIMULATE, max(1, a.impacts // 10), a.engine)
    s = _run(_SIMULATE, a.impacts, a.engine)
    per = ((s["peak_kb"] - s["base_kb"]) - (s1["peak_kb"] - s1["base_kb"])) * 1024 / max(1, s["impacts"] - s1["impacts"])
    rows.append({"what": f"simulate --impacts {a.impacts} ({a.engine}, Γ = 3.9)", "bytes_per_impact": per,
                 "estimate_per_impact": RECORD_BYTES_PER_IMPACT, "peak": s["peak_kb"] * 1024, "seconds": s["seconds"],
                 "status": s["status"]})
    n_gamma = max(10, a.scene_points // a.scene_impacts)
    c1 = _run(_SCENE, n_gamma // 10, a.scene_impacts, 100)
    c = _run(_SCENE, n_gamma, a.scene_impacts, 100)
    d_imp = c["impacts"] - c1["impacts"]
    per = ((c["peak_kb"] - c["base_kb"]) - (c1["peak_kb"] - c1["base_kb"])) * 1024 / d_imp
    rows.append({"what": f"scene: bifurcation of {n_gamma} Γ × {a.scene_impacts} impacts ({c['impacts']:.3g} points)",
                 "bytes_per_impact": per, "estimate_per_impact": (c["estimate_bytes"] - c1["estimate_bytes"]) / d_imp,
                 "peak": c["peak_kb"] * 1024, "seconds": c["seconds"], "status": "ok" if c["ok"] else "failed"})
    print(f"# load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores")
    print(f"{'measurement':<62} {'B/impact':>9} {'estimate':>9} {'ratio':>6} {'peak':>9} {'time/s':>7}")
    for r in rows:
        print(f"{r['what']:<62} {r['bytes_per_impact']:9.1f} {r['estimate_per_impact']:9.1f} "
              f"{r['bytes_per_impact'] / r['estimate_per_impact']:6.2f} {format_bytes(r['peak']):>9} {r['seconds']:7.1f}")
    if a.json:
        with open(a.json, "w", encoding="utf-8") as f:
            json.dump({"load": load, "rows": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
