"""Benchmark of the attractor census and the basin image (issue 18 acceptance), one process.

Printed (every ratio is measured in this run, the machine load with it; the machine is
shared, so the methods compared run in turn, repeat after repeat):

* the per-step cost of the kernel's map step: ``KernelEngine.map_step`` (one Python call
  per step), its compiled composition ``map_steps`` (the step Newton and the diagrams
  use) and the census core :func:`dynsys.step.kernel.settle_core` (the same step, with
  the on-line periodicity test), µs of CPU per map step on the chaotic attractor of
  Γ = 1.6, r = 0.5 (the pixels that never settle);
* the 64 × 64 census at Γ = 1.6, r = 0.5 (target ≤ 2 s on 2 cores): wall time, and
  the CPU time of its starts;
* the 512 × 512 basin image at Γ = 1.6, r = 0.5 with at most 300 map steps per start
  on 2 workers (target ≤ 20 s): wall time, the workers' CPU time, the map steps the
  chunks computed, and so their per-step cost beside the kernel's; where the time
  goes (census first, chunks, leftovers) from the image's own counters;
* the compile (or cache load) time of the step, apart.

Run: ``python studies/bench/bench_basins.py [--quick] [--repeat N] [--json FILE]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, ROOT)

import dynsys  # noqa: E402


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def step_costs(states, gamma, r, n_steps):
    """µs of CPU per map step: the engine's map_step, map_steps (compiled compose), settle_core."""
    from dynsys.model.chatter import CHATTER_TOL, MAX_CHATTER_IMPACTS
    from dynsys.model.hybrid import takeoff_phase
    from dynsys.step.compiled import hop_buffer, kernels

    eng = dynsys.get_engine("kernel", effects=dynsys.Effects(restitution=r)) if _takes_effects() else None
    if eng is None:
        from dynsys.engines.kernel import KernelEngine

        eng = KernelEngine(effects=dynsys.Effects(restitution=r))
    out = {}
    # one Python call per step
    c0 = time.process_time()
    k = 0
    for ph, w in states[:20]:
        for _ in range(n_steps // 10):
            st = eng.map_step(ph, gamma, relative_velocity=w)
            ph, w = st.phase, st.relative_velocity
            k += 1
    out["map_step_us"] = (time.process_time() - c0) / k * 1e6
    # the compiled composition
    c0 = time.process_time()
    k = 0
    for ph, w in states:
        ms = eng.map_steps(ph, gamma, n_steps, relative_velocity=w, jacobians=False)
        k += ms.n
    out["map_steps_us"] = (time.process_time() - c0) / k * 1e6
    # the census core (take-off starts on the attractor: its impacts' departures)
    ks = kernels(10 ** 9)
    n = len(states)
    ph0 = np.array([p for p, _ in states])
    w0 = np.array([-r * w for _, w in states])
    K, i64 = 82, np.int64
    o = [np.empty((n, K)), np.empty((n, K)), np.empty((n, K), dtype=i64), np.empty((n, K), dtype=i64),
         np.empty(n, dtype=i64), np.empty(n, dtype=i64), np.empty(n, dtype=i64)]
    c0 = time.process_time()
    done = ks.settle(gamma, takeoff_phase(gamma), r, CHATTER_TOL, MAX_CHATTER_IMPACTS, ph0, np.zeros(n), w0, n_steps,
                     32, 1e-13, 8, hop_buffer(), np.zeros(33, dtype=i64), *o, np.zeros(1, dtype=i64))
    out["settle_us"] = (time.process_time() - c0) / done * 1e6
    out["settled_starts"] = int(np.count_nonzero(o[6]))
    return out


def _takes_effects() -> bool:
    import inspect

    return "effects" in inspect.signature(dynsys.get_engine).parameters


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a 128 × 128 image (smoke test)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", default=os.path.join(HERE, "bench_basins.json"))
    args = ap.parse_args(argv)
    from dynsys.step.compiled import compile_entries

    gamma, r = 1.6, 0.5
    eff = dynsys.Effects(restitution=r)
    res = 128 if args.quick else 512
    report = {"machine": {"cpus": os.cpu_count(), "load_start": load(), "note": "2 cores shared with other sessions"}}
    t = time.perf_counter()
    report["compile"] = {**compile_entries(), "wall_s": time.perf_counter() - t}
    print(f"# load {load()}; compile/cache load of the step: {report['compile']}", flush=True)
    census = dynsys.attractors(gamma, effects=eff, starts=32)
    chaos = next(a for a in census.attractors if a.kind == "chaotic")
    states = [(float(p), float(w)) for p, w in zip(chaos.sample[0][::20], chaos.sample[1][::20])][:80]
    rows = []
    for rep in range(args.repeat):
        row = {"load": load()}
        row.update(step_costs(states, gamma, r, 300))
        t = time.perf_counter()
        c = dynsys.attractors(gamma, effects=eff, starts=64, workers=2)
        row["census_64_s"] = time.perf_counter() - t
        row["census_steps"] = c.steps_computed
        row["census_summary"] = c.summary()
        t = time.perf_counter()
        img = dynsys.basins(gamma, effects=eff, resolution=res, n_steps=300, workers=2, progress=False)
        row["image_s"] = time.perf_counter() - t
        row["image_worker_s"] = img.worker_s
        row["image_worker_cpu_s"] = img.worker_cpu_s
        row["image_steps"] = img.steps_computed
        row["image_us_per_step_cpu"] = img.worker_cpu_s / max(1, img.steps_computed) * 1e6
        row["image_census_s"] = img.census.elapsed_s
        row["image_fractions"] = img.fractions
        row["image_status"] = img.status.value
        row["ratio_image_step_to_map_steps"] = row["image_us_per_step_cpu"] / row["map_steps_us"]
        rows.append(row)
        print(f"# repeat {rep}: load {row['load']}", flush=True)
        print(f"  map step: map_step {row['map_step_us']:.3f} µs (one Python call), map_steps "
              f"{row['map_steps_us']:.3f} µs (compiled), settle_core {row['settle_us']:.3f} µs per step (CPU)",
              flush=True)
        print(f"  census 64×64: {row['census_64_s']:.2f} s wall ({row['census_steps']} steps): "
              f"{row['census_summary']}", flush=True)
        print(f"  image {res}×{res} ≤300 steps, 2 workers: {row['image_s']:.2f} s wall (census first "
              f"{row['image_census_s']:.2f} s), workers {row['image_worker_s']:.1f} s wall / "
              f"{row['image_worker_cpu_s']:.1f} s CPU for {row['image_steps']} steps = "
              f"{row['image_us_per_step_cpu']:.3f} µs per step (×{row['ratio_image_step_to_map_steps']:.2f} the "
              f"compiled map step)", flush=True)
    report["repeats"] = rows
    best = min(rows, key=lambda x: x["image_s"])
    report["best"] = {"census_64_s": min(x["census_64_s"] for x in rows), "image_s": best["image_s"],
                      "image_us_per_step_cpu": best["image_us_per_step_cpu"],
                      "cpu_bound_image_s": best["image_worker_cpu_s"] / 2 + best["image_census_s"]}
    report["machine"]["load_end"] = load()
    print(f"# best: census {report['best']['census_64_s']:.2f} s (target 2 s), image {best['image_s']:.2f} s "
          f"(target 20 s); CPU-bound estimate for 2 free cores {report['best']['cpu_bound_image_s']:.1f} s; "
          f"load {load()}", flush=True)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(report, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
