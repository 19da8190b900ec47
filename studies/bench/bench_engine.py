"""Single-Γ engine benchmark: µs per impact, heyoka vs scipy solve_ivp (same run).

Usage::

    python studies/bench/bench_engine.py [--impacts N] [--scipy-impacts M] [--out docs/performance.md]
                                         [--json out.json]

For each Γ of a fixed set (Cases I-IV and the flight-locked orbit) it runs

* dynsys's heyoka engine at the default tolerance (eps = 2.2e-16) and at 1e-10,
* dynsys's closed-form engine (scalar Python; the cross-check, not a fast path),
* scipy ``solve_ivp`` (DOP853 at rtol 1e-10, atol 1e-12) on the same gap equations
  with a terminal impact event and a restart loop (the baseline users know), as
  implemented once for all studies in :mod:`dynsys.engines.baseline`.
It also times, on heyoka: Python round trips per flight (``round_trips``),
``HeyokaEngine.map_step`` (the variational step), and drag's cost per impact
(linear and quadratic drag at the paper's grains, ``docs/drag.md``) as a ratio
to the drag-free run at the same Γ.

``--restitution`` (or ``--only-restitution``) adds the cost per impact with
restitution r > 0 (issue 11): the kernel engine
(:class:`dynsys.engines.kernel.KernelEngine` with ``Effects(restitution=r)``,
closed-form flights on the one impact map's step core) against
heyoka (:class:`HeyokaEngine` with ``Effects(restitution=r)``, every flight and
hop integrated), both counting the exact hops of chatters as impacts, and heyoka
with restitution + drag (no closed form) as a ratio to heyoka drag-free.

All timings in one process; heyoka's compile time is measured separately (the first
run in a fresh process) and excluded from µs/impact, since the integrator is
compiled once per process.  The on-disk cache ~/.cache/heyoka only stores
LLVM's object code for identical IR, so the first-run figure is reported as
"compile (this process)" and may be lower on a warm cache.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time

import numpy as np

from dynsys import EngineOptions
from dynsys.engines.heyoka import HeyokaEngine
from dynsys.engines.kernel import KernelEngine as ClosedFormEngine
from dynsys.config.effects import Drag, Effects
from dynsys.engines.baseline import scipy_impacts
from dynsys.engines.heyoka import compile_count, round_trips
from dynsys.model.hybrid import TWO_PI

# paper-grain drag coefficients (derivation in docs/drag.md / studies/drag.py)
DRAG_LINEAR_PER_S = 0.777
DRAG_QUADRATIC_PER_M = 0.41

GAMMAS = (2.0, 3.5, 4.0, 4.7, 6.5, 7.0)


def scipy_run(G, n_impacts, rtol=1e-10, atol=1e-12, method="DOP853"):
    """Impact phases (mod 2π) from the shared scipy baseline (:mod:`dynsys.engines.baseline`)."""
    return scipy_impacts(G, n_impacts, method=method, rtol=rtol, atol=atol)[1]


def wrapdiff(a, b):
    d = np.mod(a - b, TWO_PI)
    return np.minimum(d, TWO_PI - d)


RESTITUTION_CASES = ((1.4, 0.5), (2.0, 0.5), (3.5, 0.5), (2.0, 0.9), (2.0, 0.99))
"""(Γ, r) of the r > 0 rows: chattering every few impacts (1.4, 2.0 at r = 0.5), a
non-chattering attractor (3.5), long chaotic flights (r = 0.9, 0.99)."""


def bench_restitution(n_impacts: int, repeats: int):
    """Rows (Γ, r, µs kernel, µs heyoka, heyoka/kernel, µs linear drag, µs quadratic drag,
    trips per impact, chatters, hops per chatter, |Δt| over 50 impacts, the three statuses,
    µs per map step: kernel map_step, heyoka map_step) for :data:`RESTITUTION_CASES`."""
    from dynsys.engines.kernel import KernelEngine
    from dynsys.step import compiled

    def best(fn):
        out = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            r = fn()
            out.append(time.perf_counter() - t0)
        return min(out), r

    rows = []
    for G, r in RESTITUTION_CASES:
        mc = 1e7  # long chaotic flights at r -> 1: the bound is not what ends these runs
        eng = HeyokaEngine(effects=Effects(restitution=r))
        eng.run(G, n_impacts=2)  # compiled already (same integrator as r = 0); warm the caches
        ker = KernelEngine(effects=Effects(restitution=r))
        compiled.compile_entries()  # the kernel engine's compiled run core (numba), loaded before timing
        ker.run(G, n_impacts=2)
        tk, rk = best(lambda: ker.run(G, n_impacts=n_impacts, max_cycles=mc).impacts)
        trips0 = round_trips()
        th, rh = best(lambda: eng.run(G, n_impacts=n_impacts, max_cycles=mc))
        trips = (round_trips() - trips0) / (repeats * n_impacts)
        drag = {}
        for law, coef in (("linear", DRAG_LINEAR_PER_S), ("quadratic", DRAG_QUADRATIC_PER_M)):
            e = HeyokaEngine(effects=Effects(restitution=r, drag=Drag(law=law, coefficient=coef)))
            e.run(G, n_impacts=2)
            td, rd = best(lambda: e.run(G, n_impacts=n_impacts, max_cycles=mc))
            drag[law] = (td / len(rd.impacts) * 1e6, rd.status.value)
        # one step of the 2-D map with its Jacobian, from the same impacts: the kernel's
        # map_step (closed form) vs HeyokaEngine.map_step (variational integrator)
        pts = list(zip(rk.phase[:300], rk.v_rel[:300]))
        tks, _ = best(lambda: [ker.map_step(p, G, relative_velocity=w) for p, w in pts])
        ths, _ = best(lambda: [eng.map_step(p, G, relative_velocity=w) for p, w in pts])
        map_us = (tks / len(pts) * 1e6, ths / len(pts) * 1e6)
        n_ch = len(rh.chatters)
        hops = float(np.mean([c["hops"] for c in rh.chatters])) if n_ch else 0.0
        nk, nh = len(rk), len(rh.impacts)
        m = min(nk, nh, 50)
        dt50 = float(np.max(np.abs(rh.impacts.time[:m] - rk.time[:m])))
        rows.append((G, r, tk / nk * 1e6, th / nh * 1e6, (th / nh) / (tk / nk), drag["linear"][0],
                     drag["quadratic"][0], trips, n_ch, hops, dt50, rh.status.value, drag["linear"][1],
                     drag["quadratic"][1], map_us[0], map_us[1]))
    return rows


def print_restitution(rows, fh=None):
    hdr = (f"{'Γ':>4} {'r':>5} {'kernel µs':>10} {'heyoka µs':>10} {'hey/kern':>9} {'lin µs':>8} {'lin/0':>6} "
           f"{'quad µs':>8} {'quad/0':>6} {'trips':>6} {'chatters':>8} {'hops':>6} {'|Δt| 50':>8} {'map k':>7} {'map h':>7}")
    print(hdr + "   (µs per impact, exact hops counted; lin/0, quad/0: drag cost / heyoka drag-free)")
    for x in rows:
        print(f"{x[0]:4.1f} {x[1]:5.2f} {x[2]:10.2f} {x[3]:10.2f} {x[4]:9.2f} {x[5]:8.2f} {x[5] / x[3]:6.2f} "
              f"{x[6]:8.2f} {x[6] / x[3]:6.2f} {x[7]:6.2f} {x[8]:8d} {x[9]:6.1f} {x[10]:8.1e} {x[14]:7.1f} {x[15]:7.1f}"
              + ("" if x[11] == x[12] == x[13] == "completed" else f"  status {x[11]}/{x[12]}/{x[13]}"))
    if fh is not None:
        fh.write("| Γ | r | kernel engine µs/impact | heyoka µs/impact | heyoka / kernel | heyoka + linear drag µs | linear / drag-free | heyoka + quadratic drag µs | quadratic / drag-free | propagate calls per impact | chatters | exact hops per chatter | max \|Δt\| first 50 impacts (rad) | map step µs (a C step includes its hops): kernel map_step | map step µs: heyoka map_step |\n")
        fh.write("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n")
        for x in rows:
            fh.write(f"| {x[0]:.1f} | {x[1]:.2f} | {x[2]:.2f} | {x[3]:.2f} | {x[4]:.2f} | {x[5]:.2f} | {x[5] / x[3]:.2f} | "
                     f"{x[6]:.2f} | {x[6] / x[3]:.2f} | {x[7]:.2f} | {x[8]} | {x[9]:.1f} | {x[10]:.1e} | "
                     f"{x[14]:.1f} | {x[15]:.1f} |\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--impacts", type=int, default=10000, help="impacts per heyoka timing (default 10000)")
    ap.add_argument("--scipy-impacts", type=int, default=200, help="impacts per scipy timing (default 200)")
    ap.add_argument("--repeats", type=int, default=7, help="best of N (default 7)")
    ap.add_argument("--out", default=None, help="write a markdown table here")
    ap.add_argument("--json", default=None, help="write the numbers as JSON here")
    ap.add_argument("--restitution", action="store_true", help="add the r > 0 rows (kernel vs heyoka, drag)")
    ap.add_argument("--only-restitution", action="store_true", help="only the r > 0 rows")
    ap.add_argument("--r-impacts", type=int, default=3000, help="impacts per r > 0 timing (default 3000)")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    if args.only_restitution:
        HeyokaEngine().run(2.0, n_impacts=2)  # compile outside the timings
        rows = bench_restitution(args.r_impacts, args.repeats)
        load_after = os.getloadavg()
        print_restitution(rows)
        load = f"load average before {load_before[0]:.2f}, after {load_after[0]:.2f} ({os.cpu_count()} cores)"
        print(load)
        if args.out:
            with open(args.out, "w") as fh:
                fh.write("<!-- written by studies/bench/bench_engine.py --only-restitution -->\n")
                fh.write(f"Machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
                         f"heyoka {__import__('heyoka').__version__}; {args.r_impacts} impacts per run, best of "
                         f"{args.repeats}; {load}.\n\n")
                print_restitution(rows, fh)
        if args.json:
            with open(args.json, "w") as fh:
                json.dump({"load_average": [load_before[0], load_after[0]], "cpus": os.cpu_count(),
                           "restitution_rows": rows}, fh, indent=1)
        return rows

    t0 = time.perf_counter()
    HeyokaEngine().run(2.0, n_impacts=2)
    compile_default = time.perf_counter() - t0
    t0 = time.perf_counter()
    HeyokaEngine(EngineOptions(tol=1e-10)).run(2.0, n_impacts=2)
    compile_1e10 = time.perf_counter() - t0

    def best(fn):
        out = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            r = fn()
            out.append(time.perf_counter() - t0)
        return min(out), r

    def interleaved_best(fns):
        """(best time, last result) of each callable; the callables run in turn in every repeat."""
        out = [[math.inf, None] for _ in fns]
        for _ in range(args.repeats):
            for slot, fn in zip(out, fns):
                t0 = time.perf_counter()
                r = fn()
                slot[0] = min(slot[0], time.perf_counter() - t0)
                slot[1] = r
        return [tuple(x) for x in out]

    # variational integrator (map_step) and the drag integrators: compiled here, timed apart
    t0 = time.perf_counter()
    HeyokaEngine().map_step(1.0, 4.0)
    compile_var = time.perf_counter() - t0
    drag_engines = {
        "linear": HeyokaEngine(effects=Effects(drag=Drag(law="linear", coefficient=DRAG_LINEAR_PER_S))),
        "quadratic": HeyokaEngine(effects=Effects(drag=Drag(law="quadratic", coefficient=DRAG_QUADRATIC_PER_M))),
    }
    compile_drag = {}
    for law, eng in drag_engines.items():
        t0 = time.perf_counter()
        eng.run(2.0, n_impacts=2)
        compile_drag[law] = time.perf_counter() - t0
    print(f"compile (this process): map_step variational {compile_var:.3f} s, drag linear "
          f"{compile_drag['linear']:.3f} s, quadratic {compile_drag['quadratic']:.3f} s")

    rows = []
    print(f"compile (this process): default {compile_default:.3f} s, tol=1e-10 {compile_1e10:.3f} s; "
          f"integrators compiled: {compile_count()}")
    hdr = (f"{'Γ':>5} {'heyoka eps':>11} {'heyoka 1e-10':>13} {'closed-form':>12} {'scipy DOP853':>13} {'ratio':>8} "
           f"{'ratio 1e-10':>11} {'max |Δφ|':>9} {'trips':>6} {'map µs':>8} {'lin/0':>7} {'quad/0':>7}")
    print(hdr + "   (µs per impact; trips = propagate calls per flight; lin/0, quad/0 = drag cost ratio)")
    n, ns = args.impacts, args.scipy_impacts
    # Every repeat times every method at every Γ in turn (a slow spell of a shared
    # machine, seconds long, then spoils one repeat of everything instead of all
    # repeats of one Γ); each figure is the best of the repeats.
    timed = []
    for G in GAMMAS:
        timed += [lambda G=G: HeyokaEngine().run(G, n_impacts=n),
                  lambda G=G: HeyokaEngine(EngineOptions(tol=1e-10)).run(G, n_impacts=n),
                  lambda G=G: ClosedFormEngine().run(G, n_impacts=max(ns, 500)),
                  lambda G=G: scipy_run(G, ns)]
    results = interleaved_best(timed)
    for i, G in enumerate(GAMMAS):
        trips0 = round_trips()
        rh = HeyokaEngine().run(G, n_impacts=n)
        trips = (round_trips() - trips0) / n
        (th, _), (th10, _), (tc, _), (ts, ph_s) = results[4 * i:4 * i + 4]
        us_h = th / n * 1e6
        us_h10 = th10 / n * 1e6
        us_c = tc / max(ns, 500) * 1e6
        us_s = ts / ns * 1e6
        dphi = float(np.max(wrapdiff(rh.impacts.phase[:ns], ph_s)))
        nm = 2000
        tm, _ = best(lambda: [HeyokaEngine().map_step(0.1 + 6.0 * i / nm, G) for i in range(nm)])
        us_map = tm / nm * 1e6
        drag_us = {}
        for law, eng in drag_engines.items():
            td, _ = best(lambda: eng.run(G, n_impacts=n))
            drag_us[law] = td / n * 1e6
        rows.append((G, us_h, us_h10, us_c, us_s, us_s / us_h, us_s / us_h10, dphi, trips, us_map,
                     drag_us["linear"], drag_us["quadratic"]))
        print(f"{G:5.2f} {us_h:11.2f} {us_h10:13.2f} {us_c:12.1f} {us_s:13.1f} {us_s / us_h:8.0f} {us_s / us_h10:11.0f} "
              f"{dphi:9.1e} {trips:6.3f} {us_map:8.1f} {drag_us['linear'] / us_h:7.2f} {drag_us['quadratic'] / us_h:7.2f}")
    r_rows = bench_restitution(args.r_impacts, args.repeats) if args.restitution else []
    if r_rows:
        print_restitution(r_rows)
    load_after = os.getloadavg()
    print(f"load average before {load_before[0]:.2f}, after {load_after[0]:.2f} ({os.cpu_count()} cores)")
    if args.out:
        with open(args.out, "w") as fh:
            fh.write("<!-- written by studies/bench/bench_engine.py -->\n")
            fh.write(f"Machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
                     f"heyoka {__import__('heyoka').__version__}, scipy {__import__('scipy').__version__}. "
                     f"heyoka: {args.impacts} impacts per run; scipy: {args.scipy_impacts}; best of {args.repeats}. "
                     f"Compile (first run in the process): {compile_default:.2f} s (eps), {compile_1e10:.2f} s (1e-10).\n\n")
            fh.write(f"Load average {load_before[0]:.2f} before, {load_after[0]:.2f} after ({os.cpu_count()} cores).\n\n")
            fh.write("| Γ | heyoka tol=eps µs/impact | heyoka tol=1e-10 | closed-form | scipy DOP853 rtol=1e-10 | scipy / heyoka(eps) | scipy / heyoka(1e-10) | max phase diff heyoka–scipy (rad) | propagate calls per flight | map_step µs | linear drag / vacuum | quadratic drag / vacuum |\n")
            fh.write("|---|---|---|---|---|---|---|---|---|---|---|---|\n")
            for r in rows:
                fh.write(f"| {r[0]:.2f} | {r[1]:.2f} | {r[2]:.2f} | {r[3]:.1f} | {r[4]:.0f} | {r[5]:.0f}× | {r[6]:.0f}× | {r[7]:.1e} | {r[8]:.3f} | {r[9]:.1f} | {r[10] / r[1]:.2f} | {r[11] / r[1]:.2f} |\n")
            if r_rows:
                fh.write("\n")
                print_restitution(r_rows, fh)
    if args.json:
        keys = ("gamma", "us_heyoka_eps", "us_heyoka_1e10", "us_closed_form", "us_scipy_dop853", "ratio_eps",
                "ratio_1e10", "max_dphi", "trips_per_flight", "us_map_step", "us_drag_linear", "us_drag_quadratic")
        with open(args.json, "w") as fh:
            json.dump({"compile_s": {"eps": compile_default, "1e-10": compile_1e10, "variational": compile_var,
                                     **{f"drag_{k}": v for k, v in compile_drag.items()}},
                       "load_average": [load_before[0], load_after[0]], "cpus": os.cpu_count(),
                       "rows": [dict(zip(keys, r)) for r in rows]}, fh, indent=1)
    return rows


if __name__ == "__main__":
    main()
