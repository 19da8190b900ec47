"""Strong scaling of the LAMMPS layer on the study's settled layer: 1 vs 2 MPI ranks, interleaved, repeated.

Run:  python studies/bench/bench_lammps.py [--repeats 3] [--cycles 1] [--grains 1000]

The layer is the 3-D study's (``studies/layer_3d.py``: N = 1000 glass spheres of mean diameter 3.9 mm,
±8 % polydispersity, box 14.1 d, Hertz–Mindlin contacts of contact time 3e-4 s, μ = 0.5, e = 0.8, Γ = 4.6
at 20 Hz), settled once for 0.25 s on the plate at rest (one rank) into a restart file; each timed run
starts from that restart file (``run_layer(restart_file=...)``: the settled layer, not a falling one)
and drives ``--cycles`` periods on 1 and on 2 ranks in turn, the order alternating (``mpiexec -n K lmp``
for both, so start-up is paid alike).  Timed: the driven segment alone, from LAMMPS' own "Loop time"
lines in the segment's log (process start excluded; the whole wall time is reported beside it).
Reported: the speed-up t₁/t₂ per repeat, grain-steps per second, and the memory per grain (peak
resident set of the ranks at N and N/4 on one rank: the slope).  The machine has 2 cores shared with
other sessions: the load average is printed with every repeat.  Writes studies/bench/bench_lammps.json.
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


def settled(spec, drive, folder):
    """The study's settled layer (0.25 s on the plate at rest, one rank) as a restart file in ``folder``."""
    run_layer(drive.gamma, spec, drive=drive, cycles=1, transient=0, checkpoint_every=1, settle_s=0.25,
              work_dir=os.path.join(folder, "settle"))
    return os.path.join(folder, "settle", "settled.restart")


def one(spec, drive, restart, ranks, cycles):
    wd = tempfile.mkdtemp(prefix="bench-lammps-")
    stop, peak = threading.Event(), []
    th = threading.Thread(target=_watch_rss, args=(stop, peak), daemon=True)
    th.start()
    t0 = time.perf_counter()
    try:
        r = run_layer(drive.gamma, spec, drive=drive, cycles=cycles, transient=0, checkpoint_every=cycles,
                      restart_file=restart, launcher="mpiexec", ranks=ranks, work_dir=os.path.join(wd, "run"))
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
    ap.add_argument("--grains", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cycles", type=int, default=1)
    a = ap.parse_args(argv)
    N = a.grains
    sys.path.insert(0, os.path.join(ROOT, "studies"))
    import layer_3d as study
    from dynsys.config.params import Drive

    kw = dict(study.SPEC, n_grains=N, depth=study.SPEC["depth"] * N / study.SPEC["n_grains"])
    spec = LayerSpec(restitution=0.8, seed=11, **kw)
    quarter = spec.replace(n_grains=N // 4, depth=spec.depth / 4)
    drive = Drive(gamma=4.6, frequency_hz=study.FREQUENCY_HZ)
    tmp = tempfile.mkdtemp(prefix="bench-lammps-settled-")
    restart, restart_q = settled(spec, drive, os.path.join(tmp, "n")), settled(quarter, drive, os.path.join(tmp, "q"))
    out = {"grains": N, "cycles": a.cycles, "spec": spec.to_dict(), "repeats": [], "cores": os.cpu_count(),
           "gamma": drive.gamma, "start": "the study's settled layer (restart file)",
           "note": "2 cores shared with other sessions; 1- and 2-rank runs interleaved, order alternating"}
    for rep in range(a.repeats):
        row = {"load_before": os.getloadavg()[0]}
        for ranks in ((1, 2) if rep % 2 == 0 else (2, 1)):
            res = one(spec, drive, restart, ranks, a.cycles)
            row[f"ranks{ranks}"] = res
            row[f"steps_per_s_per_grain_{ranks}"] = res["steps"] * N / res["loop_s"]
        row["speedup"] = row["ranks1"]["loop_s"] / row["ranks2"]["loop_s"]
        row["speedup_wall"] = row["ranks1"]["wall_s"] / row["ranks2"]["wall_s"]
        q = one(quarter, drive, restart_q, 1, a.cycles)
        row["quarter"] = q
        row["memory_per_grain_B"] = (row["ranks1"]["peak_rss_B"] - q["peak_rss_B"]) / (N - N // 4)
        row["load_after"] = os.getloadavg()[0]
        out["repeats"].append(row)
        print(json.dumps({k: row[k] for k in ("load_before", "speedup", "speedup_wall", "steps_per_s_per_grain_1",
                                              "steps_per_s_per_grain_2", "memory_per_grain_B", "load_after")}),
              flush=True)
    sp = sorted(r["speedup"] for r in out["repeats"])
    out["speedup_median"], out["speedup_best"] = sp[len(sp) // 2], sp[-1]
    shutil.rmtree(tmp, ignore_errors=True)
    atomic_write_text(os.path.join(HERE, "bench_lammps.json"), json.dumps(out, indent=1))
    print("speed-up 1 -> 2 ranks: median", out["speedup_median"], "best", out["speedup_best"])


if __name__ == "__main__":
    main()
