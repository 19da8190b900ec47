"""Benchmark of the one impact map (issue 16): today's step and the compiled one, as ratios in one run.

Baselines run interleaved with what they are compared to, on the same machine at
the same time (the machine's speed changes several-fold within minutes):

* **the map step with its derivative**: the compiled step core
  (:func:`dynsys.step.kernel.step_core` through numba) called from Python once per
  step, and per step inside one compiled composition of 200 steps (how Newton,
  continuation, locators and lanes run it), the same source run as Python (in this
  process), and the kernel engine's ``map_step`` of the code
  before the one map (commit :data:`OLD_REV`, a ``git archive`` run in a child
  process, the same (Γ, φ) inputs, timed there by the same loop);
* ``cascade(1)``, ``cascade(2)`` warm (``branches=False``: the scan-and-locate
  table the old code made; and the default, which also continues every family's
  branch), and the r > 0 cascade to period 64, against the old code's wall time
  in the interleaved child process;
* ``find_orbit`` median over 60 Γ in (1.05, 12);
* a restitution sweep (r = 0.5) on 2 workers: µs per computed impact;
* numba: first compilation (a fresh process with an empty cache directory)
  against loading the cache (a second fresh process), and the numba import;
* ``python -c "import dynsys"`` and ``dynsys orbit --gamma 4 --json`` with a warm cache.

Prints one JSON object (and writes it with ``--json FILE``) with the machine load.
Run: ``python studies/bench/bench_one_map.py [--quick] [--json FILE]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

OLD_REV = "8905bbe"
"""Last commit before the one impact map (issue 16)."""

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, HERE)

from bench_step import STEP_GAMMAS  # noqa: E402  (issue 9's Γ of the step timing and its find_orbit loop)
from bench_step import bench_find_orbit as _find_orbit_times  # noqa: E402
from bench_step import wall_of  # noqa: E402  (a command's best wall time of 3, with this tree on PYTHONPATH)

_CHILD = r'''
import json, sys, time, math
import numpy as np
cmd = json.loads(sys.argv[1])
out = {}
if cmd["what"] == "step":
    from dynsys.engines.kernel import KernelEngine
    eng = KernelEngine()
    work = cmd["work"]
    for g, p in work[:5]:
        eng.map_step(p, g)
    best = math.inf
    for _ in range(cmd["repeat"]):
        t = time.perf_counter()
        for _ in range(cmd["n"]):
            for g, p in work:
                eng.map_step(p, g)
        best = min(best, (time.perf_counter() - t) / (cmd["n"] * len(work)))
    out["s"] = best
elif cmd["what"] == "cascade":
    import dynsys
    kw = {}
    if cmd.get("r"):
        from dynsys.config.effects import Effects
        kw["effects"] = Effects(restitution=cmd["r"])
        band = None
    else:
        band = cmd["band"]
    (dynsys.cascade(band, **kw) if band else dynsys.cascade(**kw))
    t = time.perf_counter()
    (dynsys.cascade(band, **kw) if band else dynsys.cascade(**kw))
    out["s"] = time.perf_counter() - t
print(json.dumps(out))
'''


def load() -> float:
    return os.getloadavg()[0]


def old_tree(tmp) -> str:
    """The package as it was at OLD_REV, extracted into ``tmp`` (needs the git history)."""
    dst = os.path.join(tmp, "old")
    os.makedirs(dst)
    arch = subprocess.run(["git", "-C", ROOT, "archive", OLD_REV, "dynsys"], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", dst], input=arch, check=True)
    return dst


def child(tree, cmd) -> dict:
    env = dict(os.environ, PYTHONPATH=tree, MPLBACKEND="Agg")
    out = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(cmd)], capture_output=True, text=True, env=env,
                         check=True, cwd=tree)
    return json.loads(out.stdout.strip().splitlines()[-1])


def step_work():
    from dynsys.orbits.returnmap import find_orbit

    return [(g, float(p)) for g in STEP_GAMMAS for p in find_orbit(g).phases]


def bench_step(tree, work, n, rounds):
    """(compiled µs, python-form µs, engine map_step µs, old engine µs) best over interleaved rounds."""
    from dynsys.engines.kernel import KernelEngine
    from dynsys.model.hybrid import takeoff_phase
    from dynsys.step import compiled

    compiled.compile_entries()
    K = compiled.kernels(10 ** 9)
    fast = K.map_step
    slow = compiled._PYTHON.map_step
    m = 200
    out = compiled.outputs_compose(m)
    hop = compiled.hop_buffer()
    hb = np.empty((4, 0))
    eng = KernelEngine()
    args = [(p, -1.0, g, takeoff_phase(g), 0.0, 1e-12, 1000, hb) for g, p in work]
    best = {"compiled": math.inf, "compiled_in_composition": math.inf, "python_form": math.inf,
            "engine_map_step": math.inf, "old_engine": math.inf}
    comp = [(p, -1.0, g, takeoff_phase(g), 0.0, 1e-12, 1000, m, hop) for g, p in work]
    for _ in range(rounds):
        t = time.perf_counter()
        for _ in range(n):
            for a in comp:
                K.compose(*a, *out)  # m steps with their derivatives and the monodromy, one call
        best["compiled_in_composition"] = min(best["compiled_in_composition"],
                                              (time.perf_counter() - t) / (n * len(comp) * m))
        for name, fn, k in (("compiled", lambda: [fast(*a) for a in args], n * 20),
                            ("python_form", lambda: [slow(*a) for a in args], n),
                            ("engine_map_step", lambda: [eng.map_step(p, g) for g, p in work], n * 5)):
            t = time.perf_counter()
            for _ in range(k):
                fn()
            best[name] = min(best[name], (time.perf_counter() - t) / (k * len(work)))
        best["old_engine"] = min(best["old_engine"], child(tree, {"what": "step", "work": work, "n": n,
                                                                   "repeat": 1})["s"])
    return {k: v * 1e6 for k, v in best.items()}


def bench_cascades(tree, rounds):
    import dynsys
    from dynsys.config.effects import Effects

    out = {}
    for band in (1, 2):
        dynsys.cascade(band)
        new_s, new_b, old_s = math.inf, math.inf, math.inf
        for _ in range(rounds):
            t = time.perf_counter()
            dynsys.cascade(band, branches=False)
            new_s = min(new_s, time.perf_counter() - t)
            t = time.perf_counter()
            dynsys.cascade(band)
            new_b = min(new_b, time.perf_counter() - t)
            old_s = min(old_s, child(tree, {"what": "cascade", "band": band})["s"])
        out[f"band{band}"] = {"new_scan_s": new_s, "new_with_branches_s": new_b, "old_s": old_s,
                              "ratio_old_to_new_scan": old_s / new_s}
    eff = Effects(restitution=0.5)
    dynsys.cascade(effects=eff)
    new_s, old_s = math.inf, math.inf
    for _ in range(rounds):
        t = time.perf_counter()
        tab = dynsys.cascade(effects=eff)
        new_s = min(new_s, time.perf_counter() - t)
        old_s = min(old_s, child(tree, {"what": "cascade", "r": 0.5})["s"])
    out["r0.5_to_64"] = {"new_s": new_s, "old_s": old_s, "ratio": old_s / new_s,
                         "flips": sum(p.kind == "period-doubling" for p in tab.points)}
    return out


def bench_find_orbit():
    med, mx = _find_orbit_times()  # 60 Γ in (1.05, 12), after one warm-up call
    return {"median_ms": med * 1e3, "max_ms": mx * 1e3}


def bench_sweep(n):
    from dynsys.config.effects import Effects
    from dynsys.explore.sweeps import gamma_grid, sweep

    g = gamma_grid(1.05, 4.0, n)
    res = sweep(g, n_impacts=n // 2, transient=n // 2, workers=2, progress=False, effects=Effects(restitution=0.5))
    t = time.perf_counter()
    res = sweep(g, n_impacts=n // 2, transient=n // 2, workers=2, progress=False, effects=Effects(restitution=0.5))
    wall = time.perf_counter() - t
    return {"us_per_computed_impact": wall / (n * n) * 1e6, "status": str(res.status), "lanes": n, "impacts": n}


def fresh(code, cache_dir) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, PYTHONPATH=ROOT, MPLBACKEND="Agg")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_compile():
    code = ("import json; from dynsys.step import compiled; c = compiled.compile_entries(); "
            "print(json.dumps(c))")
    with tempfile.TemporaryDirectory() as d:
        first = fresh(code, d)
        second = fresh(code, d)
    return {"first_process": first, "second_process": second}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    res = {"load_start": load(), "machine": f"{os.cpu_count()} cores", "old_rev": OLD_REV}
    with tempfile.TemporaryDirectory() as tmp:
        tree = old_tree(tmp)
        work = step_work()
        res["step_us"] = bench_step(tree, work, 2 if a.quick else 10, 2 if a.quick else 4)
        s = res["step_us"]
        res["step_ratios"] = {"old_engine/compiled_in_composition": s["old_engine"] / s["compiled_in_composition"],
                              "old_engine/compiled": s["old_engine"] / s["compiled"],
                              "python_form/compiled": s["python_form"] / s["compiled"],
                              "old_engine/engine_map_step": s["old_engine"] / s["engine_map_step"]}
        res["cascade"] = bench_cascades(tree, 1 if a.quick else 3)
    res["find_orbit"] = bench_find_orbit()
    res["sweep_r0.5"] = bench_sweep(200 if a.quick else 1000)
    res["numba"] = bench_compile()
    res["start_s"] = {"import": wall_of([sys.executable, "-c", "import dynsys"]),
                      "orbit_cli": wall_of([sys.executable, "-m", "dynsys", "orbit", "--gamma", "4", "--json"])}
    res["load_end"] = load()
    print(json.dumps(res, indent=1))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=1)


if __name__ == "__main__":
    main()
