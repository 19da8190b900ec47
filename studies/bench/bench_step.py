"""Benchmark of the one impact step (issue 9 acceptance): old pure-Python step, kernel, heyoka, one process.

Printed (every ratio is measured in this run; the machine load is printed with it):

* one impact-map step from band-1 and band-2 orbit phases: the OLD pure-Python
  step (``_old_step.py``: brentq per piece, a breakpoint list per plate cycle,
  frozen at commit d4e84b0), the kernel (:class:`dynsys.engines.kernel.KernelEngine`)
  and heyoka (:meth:`HeyokaEngine.map_step`), µs per step and ratios;
* ``cascade(1)`` and ``cascade(2)`` warm wall time on the kernel, and the largest
  difference of their located Γ from the regression fixture
  ``tests/data/cascade_points_v1.json`` (computed with the old code; its
  ``elapsed_s`` is the old wall time on this machine at load ~1);
* ``find_orbit`` median and max over 60 Γ in (1.05, 12);
* the lanes: µs per computed impact for 1000 Γ × 1000 impacts (500 transient +
  500 recorded) with :func:`dynsys.explore.sweeps.sweep` on 2 workers, pool
  start-up included: the first sweep of the process (kernel compilation included)
  and a second, warm one;
* start-up: ``python -c "import dynsys"`` and ``dynsys orbit --gamma 4 --json``
  wall time (fresh processes; best of 3);
* with ``--paper``: ``dynsys paper`` wall time from a cold process.

Run: ``python studies/bench/bench_step.py [--quick] [--paper] [--json FILE]``.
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

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, HERE)

import _old_step  # noqa: E402

from dynsys.engines.protocol import get_engine  # noqa: E402
from dynsys.model.hybrid import takeoff_phase  # noqa: E402
from dynsys.orbits.bifurcation import cascade  # noqa: E402
from dynsys.orbits.returnmap import find_orbit  # noqa: E402

STEP_GAMMAS = (2.5, 3.5, 4.0, 6.45, 7.3)
FIXTURE = os.path.join(ROOT, "tests", "data", "cascade_points_v1.json")


def load() -> str:
    return open("/proc/loadavg").read().split()[0] if os.path.exists("/proc/loadavg") else "?"


def best(fn, repeat=3):
    out = math.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        out = min(out, time.perf_counter() - t)
    return out


def step_inputs():
    """(Γ, phase) pairs: the impact phases of the attracting orbit at each Γ."""
    pairs = []
    for g in STEP_GAMMAS:
        o = find_orbit(g)
        pairs += [(g, float(p)) for p in o.phases]
    return pairs


def bench_steps(pairs, n):
    kern = get_engine("kernel")
    hey = get_engine("heyoka")
    hey.map_step(pairs[0][1], pairs[0][0])  # compile
    out = {}
    work = [(g, p, takeoff_phase(g)) for g, p in pairs]
    out["old"] = best(lambda: [_old_step.old_map(p, g, ts) for _ in range(n) for g, p, ts in work]) / (n * len(work))
    out["kernel"] = best(lambda: [kern.map_step(p, g) for _ in range(n) for g, p, _ in work]) / (n * len(work))
    nh = max(1, n // 20)
    out["heyoka"] = best(lambda: [hey.map_step(p, g) for _ in range(nh) for g, p, _ in work], 1) / (nh * len(work))
    # agreement of the three on the next phase
    d_old = max(abs(_old_step.old_map(p, g, ts)[0] - kern.map_step(p, g).phase) for g, p, ts in work)
    d_hey = max(abs(math.remainder(hey.map_step(p, g).phase - kern.map_step(p, g).phase, 2 * math.pi))
                for g, p, _ in work)
    return out, d_old, d_hey


def bench_cascades():
    fix = json.load(open(FIXTURE))
    out = {}
    for band in (1, 2):
        cascade(band)  # warm (imports, caches)
        t = time.perf_counter()
        tab = cascade(band)
        wall = time.perf_counter() - t
        ref = fix[str(band)]["points"]
        same = len(ref) == len(tab.points) and all(p.kind == q["kind"] for p, q in zip(tab.points, ref))
        dmax = max(abs(p.gamma - q["gamma"]) for p, q in zip(tab.points, ref))
        out[band] = {"wall_s": wall, "old_wall_s": fix[str(band)]["elapsed_s"], "same_kinds": same,
                     "max_dgamma": dmax, "status": tab.status}
    return out


def bench_find_orbit():
    gs = np.linspace(1.05, 12.0, 62)[1:-1]
    find_orbit(3.0)
    ts = []
    for g in gs:
        t = time.perf_counter()
        find_orbit(float(g))
        ts.append(time.perf_counter() - t)
    return float(np.median(ts)), float(np.max(ts))


def bench_lanes(n_gamma, n_imp):
    from dynsys.explore.sweeps import gamma_grid, sweep

    g = gamma_grid(1.05, 8.0, n_gamma)
    t = time.perf_counter()
    res = sweep(g, n_impacts=n_imp // 2, transient=n_imp // 2, workers=2, progress=False)
    wall = time.perf_counter() - t
    return wall / (n_gamma * n_imp) * 1e6, res.status


def wall_of(cmd, repeat=3):
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""), MPLBACKEND="Agg")
    out = math.inf
    for _ in range(repeat):
        t = time.perf_counter()
        subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        out = min(out, time.perf_counter() - t)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, 200 Γ x 200 impacts for the lanes")
    ap.add_argument("--paper", action="store_true", help="also time `dynsys paper` from a cold process")
    ap.add_argument("--json", default=None, help="write the numbers to this file")
    a = ap.parse_args(argv)
    res = {"load_start": load()}
    print(f"# bench_step: load average {res['load_start']} (uptime: {os.popen('uptime').read().strip()})")
    pairs = step_inputs()
    steps, d_old, d_hey = bench_steps(pairs, 5 if a.quick else 40)
    res["step_us"] = {k: v * 1e6 for k, v in steps.items()}
    print(f"one map step ({len(pairs)} orbit phases, Γ in {STEP_GAMMAS}): old pure-Python {steps['old'] * 1e6:.1f} µs, "
          f"kernel {steps['kernel'] * 1e6:.1f} µs, heyoka {steps['heyoka'] * 1e6:.1f} µs -> kernel "
          f"{steps['old'] / steps['kernel']:.1f}x the old step, {steps['heyoka'] / steps['kernel']:.1f}x heyoka; "
          f"max |Δphase| kernel-old {d_old:.2g}, kernel-heyoka {d_hey:.2g} rad")
    cas = bench_cascades()
    res["cascade"] = cas
    for b, c in cas.items():
        print(f"cascade({b}) warm: {c['wall_s']:.2f} s (old code {c['old_wall_s']:.1f} s at load ~1: "
              f"{c['old_wall_s'] / c['wall_s']:.0f}x); same points: {c['same_kinds']}, max |ΔΓ| {c['max_dgamma']:.2g}; "
              f"status {c['status']}")
    med, mx = bench_find_orbit()
    res["find_orbit_ms"] = {"median": med * 1e3, "max": mx * 1e3}
    print(f"find_orbit over 60 Γ in (1.05, 12): median {med * 1e3:.1f} ms, max {mx * 1e3:.0f} ms")
    n = 200 if a.quick else 1000
    us, st = bench_lanes(n, n)
    us_warm, _ = bench_lanes(n, n)
    res["lanes_us_per_computed_impact"] = {"first": us, "warm": us_warm}
    print(f"lanes: {n} Γ x {n} impacts on 2 workers: {us:.3f} µs per computed impact for the first sweep of "
          f"the process (heyoka import and kernel compilation included), {us_warm:.3f} µs warm (status {st})")
    t_imp = wall_of([sys.executable, "-c", "import dynsys"])
    t_orb = wall_of([sys.executable, "-m", "dynsys.cli", "orbit", "--gamma", "4", "--json"])
    res["start_s"] = {"import": t_imp, "orbit_cli": t_orb}
    print(f"start-up: python -c 'import dynsys' {t_imp:.2f} s; dynsys orbit --gamma 4 --json {t_orb:.2f} s (best of 3)")
    if a.paper:
        with tempfile.TemporaryDirectory() as d:
            t_pap = wall_of([sys.executable, "-m", "dynsys.cli", "paper", "--out", os.path.join(d, "p"),
                             "--no-progress"], repeat=1)
        res["paper_s"] = t_pap
        print(f"dynsys paper (cold process): {t_pap:.1f} s")
    res["load_end"] = load()
    print(f"# load average at the end {res['load_end']}")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=1)


if __name__ == "__main__":
    main()
