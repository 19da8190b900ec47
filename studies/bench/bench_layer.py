"""Benchmark of the layer's event loop (issue 19): compiled against the same loop as Python.

    python studies/bench/bench_layer.py [--quick]

* **Speed.**  The event loop of :mod:`dynsys.layer.column` compiled by
  ``dynsys.step.compiled.jit`` (numba) against the *same source* run as Python
  (``run_column(..., compiled=False)``), in this process, interleaved (every repeat
  runs every method on every set-up in turn, so a slow spell of the shared machine
  spoils one repeat, not one method), best of the repeats.  Rates are collision events
  (inter-grain collisions + grain-plate impacts) per second of this process's CPU time,
  i.e. per core (the wall time is reported too; the machine is shared).
* **Memory.**  tracemalloc peak of a short run at N = 10³, 10⁴, 10⁵ (the grain arrays
  and the event tree are O(N); the records are O(cycles) and kept tiny here): bytes per grain.
* **Compilation.**  A fresh process with an empty numba cache (``NUMBA_CACHE_DIR`` in a
  temporary folder) compiles the loop; a second process with that cache loads it.
  Compile (or load) time is reported apart from run time.

Writes ``studies/bench/bench_layer.json``; ``docs/layer.md`` quotes it.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import subprocess
import sys
import tempfile
import time
import tracemalloc

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT))

from dynsys.layer.engine import ColumnConfig, ColumnStart, compile_column, run_column  # noqa: E402


def setups():
    """(name, config, start, events for the compiled run, events for the Python run)."""
    return [
        ("elastic gas on a plate at rest, N = 100 (e = r = 1)",
         ColumnConfig(n_grains=100, e=1.0, plate="rest", restitution=1.0, cycles=20_000, samples_per_cycle=1),
         ColumnStart(gap=0.1, spread=3.0, seed=1), 5_000_000, 30_000),
        ("driven fluid column, N = 100, Γ = 4, e = r = 0.9, TC 1e-5 s",
         ColumnConfig(n_grains=100, e=0.9, gamma=4.0, restitution=0.9, contact_time=1.2566e-3, cycles=20_000,
                      samples_per_cycle=1),
         ColumnStart(gap=0.01, spread=0.1, seed=1), 5_000_000, 30_000),
        ("elastic periodic ring (no plate, no gravity), N = 100",
         ColumnConfig(n_grains=100, e=1.0, plate="none", length=100.0, cycles=20_000, samples_per_cycle=1),
         ColumnStart(spread=1.0, seed=1), 5_000_000, 30_000),
    ]


def one(cfg, start, events, compiled):
    c0, w0 = time.process_time(), time.perf_counter()
    res = run_column(cfg, start, max_events=events, compiled=compiled)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    coll = res.n_collisions + res.n_plate_impacts
    return {"collision_events": coll, "events": res.config["events"], "cpu_s": cpu, "wall_s": wall,
            "rate_per_cpu_s": coll / cpu, "rate_per_wall_s": coll / wall}


def speed(repeats):
    out = []
    table = {name: {"compiled": [], "python": []} for name, *_ in setups()}
    for _ in range(repeats):
        for name, cfg, start, n_fast, n_slow in setups():
            table[name]["compiled"].append(one(cfg, start, n_fast, True))
            table[name]["python"].append(one(cfg, start, n_slow, False))
    for name, d in table.items():
        best_c = max(d["compiled"], key=lambda r: r["rate_per_cpu_s"])
        best_p = max(d["python"], key=lambda r: r["rate_per_cpu_s"])
        out.append({"setup": name, "compiled": best_c, "python": best_p,
                    "ratio": best_c["rate_per_cpu_s"] / best_p["rate_per_cpu_s"]})
    return out


def by_size(ns, repeats):
    """The driven fluid column (Γ = 4, e = r = 0.9, TC 10 µs at 20 Hz, hot start) at N grains, compiled:
    collision events per CPU second, the sizes interleaved, best of the repeats (issue 29's N = 10², 10³, 10⁴)."""
    table = {n: [] for n in ns}
    for _ in range(repeats):
        for n in ns:
            cfg = ColumnConfig(n_grains=n, e=0.9, gamma=4.0, restitution=0.9, contact_time=1.2566e-3, cycles=20_000,
                               samples_per_cycle=1, profile_bins=1)
            table[n].append(one(cfg, ColumnStart(gap=0.01, spread=0.1, seed=1), 3_000_000, True))
    return [{"n_grains": n, "best": max(r, key=lambda x: x["rate_per_cpu_s"]), "runs": r} for n, r in table.items()]


def memory(ns):
    rows = []
    for n in ns:
        cfg = ColumnConfig(n_grains=n, e=0.9, gamma=3.0, restitution=0.9, contact_time=1e-3, cycles=2,
                           samples_per_cycle=1, profile_bins=1)
        tracemalloc.start()
        run_column(cfg, ColumnStart(gap=0.01, spread=0.05, seed=1), max_events=20 * n)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        rows.append({"n_grains": n, "peak_bytes": peak, "bytes_per_grain": peak / n})
    return rows


_CHILD = ("import json, time, sys; sys.path.insert(0, %r); t = time.perf_counter(); "
          "from dynsys.layer.engine import compile_column; c = compile_column(); "
          "c['process_s'] = time.perf_counter() - t; print(json.dumps(c))")


def compilation():
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        runs = []
        for label in ("fresh cache: compile", "second process: load from cache"):
            p = subprocess.run([sys.executable, "-c", _CHILD % str(ROOT)], capture_output=True, text=True, env=env,
                               timeout=1200, check=True)
            runs.append({"process": label, **json.loads(p.stdout.strip().splitlines()[-1])})
        return runs


def load():
    try:
        return os.getloadavg()
    except OSError:  # pragma: no cover
        return (float("nan"),) * 3


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one repeat, N up to 10⁴")
    args = ap.parse_args(argv)
    before = load()
    comp = compilation()
    compile_column()
    sp = speed(1 if args.quick else 3)
    sizes = by_size((100, 1000, 10_000), 1 if args.quick else 3)
    mem = memory((1000, 10_000) if args.quick else (1000, 10_000, 100_000))
    after = load()
    doc = {"machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "python": platform.python_version(),
                       "load_before": before, "load_after": after,
                       "note": "shared 2-core machine: other sessions ran at the same time"},
           "compilation": comp, "speed": sp, "by_size": sizes, "memory": mem}
    (HERE / "bench_layer.json").write_text(json.dumps(doc, indent=1) + "\n")
    print(f"load average before {before[0]:.2f}, after {after[0]:.2f} (shared machine)")
    for c in comp:
        print(f"{c['process']:34s} numba import {c['import_s']:.2f} s, compile/load {c['compile_s']:.2f} s")
    for r in sp:
        print(f"{r['setup']}: compiled {r['compiled']['rate_per_cpu_s'] / 1e6:.2f} M/s per core "
              f"({r['compiled']['rate_per_wall_s'] / 1e6:.2f} M/s wall), Python "
              f"{r['python']['rate_per_cpu_s'] / 1e3:.1f} k/s, ratio {r['ratio']:.0f}")
    for r in sizes:
        print(f"driven fluid column N = {r['n_grains']:>6}: {r['best']['rate_per_cpu_s'] / 1e6:.2f} M collision "
              f"events/s per core ({r['best']['rate_per_wall_s'] / 1e6:.2f} M/s wall)")
    for m in mem:
        print(f"N = {m['n_grains']:>6}: peak {m['peak_bytes'] / 1e6:.2f} MB, {m['bytes_per_grain']:.0f} B per grain")


if __name__ == "__main__":
    main()
