"""Strong scaling of the LAMMPS layer: 1 vs 2 MPI ranks at N = 10⁴, interleaved, repeated.

Run:  python studies/bench/bench_lammps.py [--grains 10000] [--repeats 3] [--cycles 1]

Each repeat runs the same driven layer (Γ = 4, e = 0.8, μ = 0.5, Hertz, the paper's grains;
contact time 1e-3 s = T/50, soft so that a timed period is 1 150 steps: the cost per step and
grain hardly depends on it) on 1 and on 2 ranks in turn, the order alternating
(``mpiexec -n K lmp`` for both, so start-up is paid alike).  Timed: the driven segment
alone, from LAMMPS' own "Loop time" lines in the segment's log (settling and process
start excluded; the whole wall time is reported beside it).  Reported: the speed-up
t₁/t₂ per repeat, steps per second per grain, and the memory per grain (peak resident
set of the ranks, sampled every 0.25 s, at N and N/4 on one rank: the slope).  The
machine has 2 cores shared with other sessions: the load average is printed with every
repeat.  Writes studies/bench/bench_lammps.json.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import sys
import tempfile
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, ROOT)

from dynsys._io import atomic_write_text  # noqa: E402
from dynsys.layer.lammps import LayerSpec, run_layer  # noqa: E402


def _watch_rss(stop, out):
    import psutil

    me = psutil.Process(os.getpid())
    peak = 0
    while not stop.is_set():  # bounded by the run it watches
        tot = 0
        for c in me.children(recursive=True):
            try:
                if c.name().startswith("lmp"):
                    tot += c.memory_info().rss
            except psutil.Error:
                pass
        peak = max(peak, tot)
        time.sleep(0.25)
    out.append(peak)


def one(spec, ranks, cycles):
    wd = tempfile.mkdtemp(prefix="bench-lammps-")
    stop, peak = threading.Event(), []
    th = threading.Thread(target=_watch_rss, args=(stop, peak), daemon=True)
    th.start()
    t0 = time.perf_counter()
    try:
        r = run_layer(4.0, spec, cycles=cycles, transient=0, checkpoint_every=cycles, settle_s=0.02,
                      launcher="mpiexec", ranks=ranks, work_dir=os.path.join(wd, "run"))
        wall = time.perf_counter() - t0
        with open(os.path.join(wd, "run", "seg-000000.log"), encoding="utf-8") as f:
            loop = sum(float(m.group(1)) for m in re.finditer(r"Loop time of ([0-9.eE+-]+) on", f.read()))
    finally:
        stop.set()
        th.join()
        shutil.rmtree(wd, ignore_errors=True)
    return {"loop_s": loop, "wall_s": wall, "steps": r.steps_per_cycle * cycles, "peak_rss_B": peak[0],
            "status": str(r.status)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grains", type=int, default=10000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cycles", type=int, default=1)
    a = ap.parse_args(argv)
    N = a.grains
    spec = LayerSpec(n_grains=N, restitution=0.8, friction=0.5, contact_time_s=1e-3, seed=11)
    quarter = spec.replace(n_grains=N // 4)
    out = {"grains": N, "cycles": a.cycles, "spec": spec.to_dict(), "repeats": [], "cores": os.cpu_count(),
           "note": "2 cores shared with other sessions; 1- and 2-rank runs interleaved, order alternating"}
    for rep in range(a.repeats):
        row = {"load_before": os.getloadavg()[0]}
        for ranks in ((1, 2) if rep % 2 == 0 else (2, 1)):
            res = one(spec, ranks, a.cycles)
            row[f"ranks{ranks}"] = res
            row[f"steps_per_s_per_grain_{ranks}"] = res["steps"] * N / res["loop_s"]
        row["speedup"] = row["ranks1"]["loop_s"] / row["ranks2"]["loop_s"]
        row["speedup_wall"] = row["ranks1"]["wall_s"] / row["ranks2"]["wall_s"]
        q = one(quarter, 1, a.cycles)
        row["quarter"] = q
        row["memory_per_grain_B"] = (row["ranks1"]["peak_rss_B"] - q["peak_rss_B"]) / (N - N // 4)
        row["load_after"] = os.getloadavg()[0]
        out["repeats"].append(row)
        print(json.dumps({k: row[k] for k in ("load_before", "speedup", "speedup_wall", "steps_per_s_per_grain_1",
                                              "steps_per_s_per_grain_2", "memory_per_grain_B", "load_after")}),
              flush=True)
    sp = sorted(r["speedup"] for r in out["repeats"])
    out["speedup_median"], out["speedup_best"] = sp[len(sp) // 2], sp[-1]
    atomic_write_text(os.path.join(HERE, "bench_lammps.json"), json.dumps(out, indent=1))
    print("speed-up 1 -> 2 ranks: median", out["speedup_median"], "best", out["speedup_best"])


if __name__ == "__main__":
    main()
