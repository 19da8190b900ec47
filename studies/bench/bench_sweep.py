"""Benchmark of Γ sweeps (issue 5 acceptance): lanes vs a plain loop vs scipy, same process.

Sweep: :data:`N_GAMMA` Γ values in [:data:`G_LO`, :data:`G_HI`], :data:`N_IMPACTS`
impacts recorded per Γ after :data:`N_TRANSIENT` discarded, with
:func:`dynsys.explore.sweeps.sweep` (method ``"lanes"``, heyoka ``cfunc`` kernels, a fresh
process pool on all cores: pool start-up, heyoka import and kernel compilation
are all inside the measured wall time).  Printed:

* µs per impact amortised (wall time / impacts), per recorded and per computed
  impact (recorded + transient);
* the speed-up over a plain loop of single-Γ :func:`dynsys.simulate` runs (heyoka
  engine, one process), measured on every :data:`LOOP_STRIDE`-th Γ of the same
  grid with the same impact counts;
* the ratio to scipy ``solve_ivp`` (DOP853, rtol = atol = 1e-12, terminal impact
  event, one call per flight, restart loop) on :data:`SCIPY_GAMMAS` x
  :data:`SCIPY_IMPACTS` impacts;
* the single-process cost of the two lane kernels (numpy vs cfunc), which is
  where the compiled heyoka functions pay or not;
* the cost per event of heyoka's event handling with a Python callback, scalar
  and batch mode (:func:`callback_floor`): the floor of any sweep built on the
  heyoka integrator's events (batch mode, ensemble propagation);
* the validation: one lane step from each engine departure against the heyoka
  engine's next impact, max |Δphase| over :data:`CHECK_GAMMAS` Γ values;
* issue 9's lane target (:func:`lanes_target`): the same sweep with the ``cfunc``
  and the ``numba`` kernel (:mod:`dynsys.step.compiled`), both compiled beforehand,
  :data:`TARGET_REPEATS` runs each alternating, µs per computed impact (500
  transient + 500 recorded per Γ), their ratio, the load (``uptime``) around each
  run, and numba's import / compile / cache-load times measured in fresh processes.

Section 1 (the issue-5 baseline) runs the ``cfunc`` kernel, as before the numba
kernel existed, so its numbers stay comparable with the earlier runs.

Run: ``python studies/bench/bench_sweep.py [--quick] [--json FILE]``.  Timings on
a shared machine vary; every ratio is measured in this one run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

import dynsys
import dynsys.engines.heyoka  # noqa: F401  (section 2 compiles its integrator outside the loop)
from dynsys.engines.baseline import scipy_impacts
from dynsys import simulate
from dynsys.explore import sweeps as sweep
from dynsys.model.hybrid import TWO_PI

N_GAMMA = 1000
G_LO, G_HI = 1.05, 8.0
N_IMPACTS = 500
N_TRANSIENT = 500
LOOP_STRIDE = 5
SCIPY_GAMMAS = (1.5, 2.5, 4.2, 5.5, 6.8)
SCIPY_IMPACTS = 60
CHECK_GAMMAS = 100
KERNEL_LANES = 500
KERNEL_IMPACTS = 200
TARGET_REPEATS = 3
TARGET_US = 0.5  # issue 9: µs per computed impact on 2 cores, 1000 Γ x 1000 impacts


def scipy_run(gamma: float, n_impacts: int, rtol: float = 1e-12):
    """(cycle, phase) of ``n_impacts`` impacts from rest with the shared scipy baseline
    (:func:`dynsys.engines.baseline.scipy_impacts`, DOP853)."""
    return scipy_impacts(gamma, n_impacts, method="DOP853", rtol=rtol, atol=rtol)


def one_step_check(gammas, kernel: str = "cfunc") -> dict:
    """One lane step from each engine departure vs both engines' next impact.

    Returns max |Δphase| (rad) against the heyoka and the closed-form engine, and for
    every departure where the lanes and heyoka differ by more than 1e-12 rad, the
    errors of both against the 50-digit mpmath reference of ``tests/_reference.py``
    (if importable).
    """
    ref = None
    try:
        sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tests"))
        import _reference as ref  # noqa: F811
    except ImportError:  # pragma: no cover - tests folder not present
        pass
    out = {"vs_heyoka": 0.0, "vs_closed_form": 0.0, "disputes": []}
    for g in gammas:
        for eng, key in (("heyoka", "vs_heyoka"), ("closed-form", "vs_closed_form")):
            r = simulate(float(g), n_impacts=60, transient=200, engine=eng).impacts
            dep = r.takeoff_phase[:-1]
            st = sweep.LaneState(gamma=np.full(dep.size, g), phase=dep, cycle=np.zeros(dep.size, dtype=np.int64))
            m = sweep.lane_map(st, kernel=kernel)
            d = np.abs((m.phase - r.phase[1:] + math.pi) % TWO_PI - math.pi)
            out[key] = max(out[key], float(d.max()))
            if eng == "heyoka" and ref is not None:
                dep_cycle = np.rint((r.takeoff_time[:-1] - r.takeoff_phase[:-1]) / TWO_PI).astype(np.int64)
                for i in np.nonzero(d > 1e-12)[0][:3]:
                    t = ref.reference_run(float(g), 1, phase=float(dep[i])).impacts[0].time
                    out["disputes"].append({
                        "gamma": float(g), "v_rel": float(r.v_rel[i + 1]),
                        "lanes_err": ref.wrapped_error(int(m.cycle[i]), float(m.phase[i]), t),
                        "heyoka_err": ref.wrapped_error(int(r.cycle[i + 1] - dep_cycle[i]), float(r.phase[i + 1]), t)})
    return out


def callback_floor(span: float = 3000.0) -> dict:
    """µs per event of heyoka event handling with a Python callback, scalar and batch(4).

    A toy with the same gap equation and a downward ``h = 0`` event whose Python
    callback relaunches the ball (relative velocity set to 1 g/ω, so events keep
    coming).  Any heyoka approach that handles impacts in callbacks (the engine,
    batch mode, ensemble propagation, whose threads share the GIL for callbacks)
    pays at least this per impact; it is the floor the lanes have to beat.
    """
    import heyoka as hy

    h, w = hy.make_vars("h", "w")
    eqs = [(h, w), (w, hy.par[0] * hy.sin(hy.time) - 1.0)]
    n = [0]

    def cb(ta, d_sgn):
        n[0] += 1
        ta.state[1] = 1.0  # relaunch: short flights, many events
        return True

    ta = hy.taylor_adaptive(eqs, [0.1, 2.0], pars=[3.0],
                            t_events=[hy.t_event(h, callback=cb, direction=hy.event_direction.negative)])
    ta.propagate_until(10.0)
    n[0] = 0
    t0 = time.perf_counter()
    ta.propagate_until(10.0 + span)
    scalar = (time.perf_counter() - t0) / max(n[0], 1) * 1e6
    nb = [0]

    def cbb(ta, d_sgn, idx):
        nb[0] += 1
        ta.state[1, idx] = 1.0
        return True

    B = 4
    tb = hy.taylor_adaptive_batch(eqs, np.array([[0.1] * B, [2.0] * B]), pars=np.array([[3.0, 3.1, 3.2, 3.3]]),
                                  t_events=[hy.t_event_batch(h, callback=cbb, direction=hy.event_direction.negative)])
    tb.propagate_until(10.0)
    nb[0] = 0
    t0 = time.perf_counter()
    tb.propagate_until(10.0 + span)
    batch = (time.perf_counter() - t0) / max(nb[0], 1) * 1e6
    return {"scalar_us_per_event": scalar, "scalar_events": n[0], "batch4_us_per_event": batch,
            "batch4_events": nb[0]}


def _uptime() -> str:
    """The load line of ``uptime`` (the machine is shared: say how busy it was)."""
    import subprocess

    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):  # pragma: no cover - no uptime binary
        return "load average %.2f, %.2f, %.2f" % os.getloadavg()


def numba_compile_times() -> dict:
    """numba import and kernel build times (s) in fresh processes: cold (empty cache dir) and warm (cache filled)."""
    import subprocess
    import tempfile

    code = ("import json, time; t = time.perf_counter(); from dynsys.step import compiled; "
            "c = compiled.compile_kernel(); c['total_s'] = time.perf_counter() - t; print(json.dumps(c))")
    out = {}
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=d)
        for key in ("cold", "warm"):
            r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
            out[key] = json.loads(r.stdout.strip().splitlines()[-1]) if r.returncode == 0 else {"error": r.stderr[-500:]}
    return out


def lanes_target(grid, n_imp: int, n_tr: int, workers: int, repeats: int = TARGET_REPEATS) -> dict:
    """µs per computed impact of the lane sweep with the cfunc and numba kernels (same process, alternating).

    Both kernels are built before the timing (their costs are reported apart);
    each timed sweep still starts its process pool (fork) inside the wall time.
    """
    from dynsys.step import compiled

    kernels = ["cfunc"] + (["numba"] if compiled.available() else [])
    build = {}
    for k in kernels:
        t0 = time.perf_counter()
        sweep.run_lanes(grid[:4], n_impacts=2, kernel=k)
        build[k] = time.perf_counter() - t0
    n_all = grid.size * (n_imp + n_tr)
    runs = {k: [] for k in kernels}
    loads = [_uptime()]
    ref = None
    for r in range(repeats):
        for k in (kernels if r % 2 == 0 else kernels[::-1]):
            before = os.getloadavg()[0]
            t0 = time.perf_counter()
            res = sweep.sweep(grid, n_impacts=n_imp, transient=n_tr, workers=workers, engine="kernel" if k == "numba" else k, progress=False)
            wall = time.perf_counter() - t0
            assert res.kernel == k and res.ok.all()
            if k == "numba":
                ref = res if ref is None else ref
                assert res.equal(ref)  # every repeat gives the same bits
            runs[k].append({"wall_s": wall, "us_per_computed_impact": wall / n_all * 1e6,
                            "cpu_us_per_impact": res.worker_cpu_s / n_all * 1e6,
                            "load_before": before, "load_after": os.getloadavg()[0]})
    loads.append(_uptime())
    out = {"kernels": kernels, "build_s_in_process": build, "runs": runs, "uptime": loads,
           "n_gamma": int(grid.size), "impacts_per_gamma": n_imp + n_tr, "transient": n_tr, "workers": workers}
    for k in kernels:
        us = sorted(x["us_per_computed_impact"] for x in runs[k])
        out[f"{k}_us_best"], out[f"{k}_us_median"] = us[0], us[len(us) // 2]
    if "numba" in kernels:
        out["ratio_cfunc_over_numba_median"] = out["cfunc_us_median"] / out["numba_us_median"]
        out["ratio_per_repeat"] = [c["wall_s"] / n["wall_s"] for c, n in zip(runs["cfunc"], runs["numba"])]
        out["numba_compile"] = numba_compile_times()
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="10x smaller sizes (smoke test)")
    ap.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    ap.add_argument("--json", default=None, help="write the numbers to this JSON file")
    ap.add_argument("--target-only", action="store_true", help="only issue 9's lane target (section 6)")
    args = ap.parse_args(argv)
    n_gamma = N_GAMMA // 10 if args.quick else N_GAMMA
    n_imp = N_IMPACTS // 10 if args.quick else N_IMPACTS
    n_tr = N_TRANSIENT // 10 if args.quick else N_TRANSIENT
    grid = np.linspace(G_LO, G_HI, n_gamma)
    workers = args.workers or sweep.available_workers()
    out = {"n_gamma": n_gamma, "n_impacts": n_imp, "transient": n_tr, "workers": workers,
           "cpu_count": os.cpu_count(), "load_avg_before": os.getloadavg()[0]}
    print(f"# sweep: {n_gamma} Γ in [{G_LO}, {G_HI}], {n_imp} impacts each after {n_tr} transient; "
          f"{workers} worker processes; load average {out['load_avg_before']:.2f}", flush=True)
    if args.target_only:
        _print_target(out, lanes_target(grid, n_imp, n_tr, workers))
        if args.json:
            with open(args.json, "w") as f:
                json.dump(out, f, indent=1)
        return out

    # 1. the lane sweep (everything inside the wall time)
    t0 = time.perf_counter()
    res = sweep.sweep(grid, n_impacts=n_imp, transient=n_tr, workers=workers, engine="cfunc", progress=False)
    wall = time.perf_counter() - t0
    rec_imp = n_gamma * n_imp
    all_imp = n_gamma * (n_imp + n_tr)
    out.update(sweep_wall_s=wall, us_per_recorded_impact=wall / rec_imp * 1e6,
               us_per_computed_impact=wall / all_imp * 1e6, sweep_status=res.status, fallbacks=res.fallbacks,
               worker_wall_s=res.worker_s, worker_cpu_s=res.worker_cpu_s,
               cpu_us_per_impact=res.worker_cpu_s / all_imp * 1e6,
               cpu_share=res.worker_cpu_s / max(res.worker_s, 1e-9))
    print(f"lanes sweep (cfunc kernel, compiled inside the wall time): {wall:.2f} s wall -> {out['us_per_recorded_impact']:.3f} µs per recorded impact, "
          f"{out['us_per_computed_impact']:.3f} µs per computed impact (status {res.status}, "
          f"{res.fallbacks} scalar fallbacks)", flush=True)
    print(f"  workers: {res.worker_cpu_s:.2f} s CPU in {res.worker_s:.2f} s of task wall time "
          f"({out['cpu_share']:.0%} of a core each: the machine is shared); CPU cost "
          f"{out['cpu_us_per_impact']:.3f} µs per impact -> {out['cpu_us_per_impact'] / workers:.3f} µs amortised "
          f"on {workers} idle cores", flush=True)

    # 2. plain loop of single-Γ engine runs on a subsample of the same grid
    sub = grid[::LOOP_STRIDE]
    dynsys.engines.heyoka._compiled(dynsys.EngineOptions())  # compile once, outside the loop (favours the loop)
    t0 = time.perf_counter()
    c0 = time.process_time()
    for g in sub:
        simulate(float(g), n_impacts=n_imp, transient=n_tr)
    loop = time.perf_counter() - t0
    loop_cpu = time.process_time() - c0
    loop_us = loop / (sub.size * (n_imp + n_tr)) * 1e6
    loop_cpu_us = loop_cpu / (sub.size * (n_imp + n_tr)) * 1e6
    out.update(loop_gammas=int(sub.size), loop_us_per_impact=loop_us, loop_cpu_us_per_impact=loop_cpu_us,
               speedup_over_loop=loop_us / out["us_per_computed_impact"],
               cpu_speedup_over_loop=loop_cpu_us / out["cpu_us_per_impact"])
    print(f"plain loop of simulate() on {sub.size} Γ (one process): {loop_us:.2f} µs per impact wall "
          f"({loop_cpu_us:.2f} CPU) -> the lane sweep is {out['speedup_over_loop']:.1f}x faster in wall time, "
          f"{out['cpu_speedup_over_loop']:.1f}x in CPU per impact", flush=True)

    # 3. scipy solve_ivp on a subsample
    t0 = time.perf_counter()
    n_sc = 0
    sc_err = 0.0
    for g in SCIPY_GAMMAS:
        cyc, ph = scipy_run(g, SCIPY_IMPACTS)
        n_sc += len(ph)
        ref = simulate(g, n_impacts=SCIPY_IMPACTS).impacts
        sc_err = max(sc_err, float(np.max(np.abs((ph - ref.phase + math.pi) % TWO_PI - math.pi))))
    sc = time.perf_counter() - t0
    # subtract the reference runs' cost (heyoka, ~15 µs/impact) from scipy's time
    t1 = time.perf_counter()
    for g in SCIPY_GAMMAS:
        simulate(g, n_impacts=SCIPY_IMPACTS)
    sc -= time.perf_counter() - t1
    sc_us = sc / n_sc * 1e6
    out.update(scipy_us_per_impact=sc_us, scipy_ratio=sc_us / out["us_per_computed_impact"],
               scipy_max_phase_diff=sc_err)
    print(f"scipy solve_ivp DOP853 rtol=1e-12 on {len(SCIPY_GAMMAS)} Γ x {SCIPY_IMPACTS} impacts: "
          f"{sc_us:.0f} µs per impact -> lanes are {out['scipy_ratio']:.0f}x faster "
          f"(scipy vs heyoka: max |Δphase| {sc_err:.1e} rad)", flush=True)

    # 4. kernels, one process
    g = np.linspace(G_LO, G_HI, KERNEL_LANES)
    for k in sweep.KERNELS:
        sweep.run_lanes(g[:8], n_impacts=2, kernel=k)  # build/compile outside the timing
        t0 = time.perf_counter()
        sweep.run_lanes(g, n_impacts=KERNEL_IMPACTS // (10 if args.quick else 1), kernel=k)
        us = (time.perf_counter() - t0) / (KERNEL_LANES * KERNEL_IMPACTS // (10 if args.quick else 1)) * 1e6
        out[f"kernel_{k}_us_per_impact_1proc"] = us
        print(f"kernel {k}: {us:.3f} µs per impact in one process ({KERNEL_LANES} lanes)", flush=True)

    # 4b. the floor of callback-based heyoka approaches
    fl = callback_floor()
    out.update(callback_floor=fl)
    print(f"heyoka events with a Python callback (toy, relaunch): {fl['scalar_us_per_event']:.2f} µs per event "
          f"scalar, {fl['batch4_us_per_event']:.2f} µs per event in batch mode (4 lanes) -> floor of any "
          "callback-based heyoka sweep (engine, batch, ensemble)", flush=True)

    # 5. validation against the engine
    chk = np.linspace(G_LO, G_HI, CHECK_GAMMAS // (10 if args.quick else 1))
    from dynsys.step import compiled

    for kern in ("cfunc",) + (("numba",) if compiled.available() else ()):
        chk_out = one_step_check(chk, kern)
        sfx = "" if kern == "cfunc" else f"_{kern}"  # the cfunc keys keep their names (the baseline)
        out.update({f"one_step_vs_heyoka_rad{sfx}": chk_out["vs_heyoka"],
                    f"one_step_vs_closed_form_rad{sfx}": chk_out["vs_closed_form"], f"disputes{sfx}": chk_out["disputes"]})
        print(f"validation ({kern} kernel), one lane step from each engine departure, {chk.size} Γ x 59 departures: "
              f"max |Δphase| {chk_out['vs_heyoka']:.2e} rad vs the heyoka engine, {chk_out['vs_closed_form']:.2e} rad "
              "vs the closed-form engine", flush=True)
        for dsp in chk_out["disputes"]:
            print(f"  lanes vs heyoka > 1e-12 at Γ={dsp['gamma']:.6f} (|w⁻|={abs(dsp['v_rel']):.3f}): error against "
                  f"mpmath: lanes {dsp['lanes_err']:.1e}, heyoka {dsp['heyoka_err']:.1e} rad")
    # 6. issue 9: the compiled lanes
    _print_target(out, lanes_target(grid, n_imp, n_tr, workers))
    out["load_avg_after"] = os.getloadavg()[0]
    target = 2.0
    print(f"target <= {target} µs per impact amortised: "
          f"{'met' if out['us_per_computed_impact'] <= target else 'NOT met'} "
          f"({out['us_per_computed_impact']:.3f} per computed, {out['us_per_recorded_impact']:.3f} per recorded)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return out


def _print_target(out: dict, tg: dict) -> None:
    out["lanes_target"] = tg
    n = tg["impacts_per_gamma"]
    print(f"issue 9 lane target: {tg['n_gamma']} Γ x {n} impacts ({tg['transient']} transient + "
          f"{n - tg['transient']} recorded), {tg['workers']} workers, kernels built beforehand "
          f"({', '.join(f'{k} {v:.2f} s' for k, v in tg['build_s_in_process'].items())} in this process)", flush=True)
    for k in tg["kernels"]:
        for r in tg["runs"][k]:
            print(f"  {k:5s}: {r['wall_s']:.3f} s wall -> {r['us_per_computed_impact']:.3f} µs per computed impact "
                  f"(worker CPU {r['cpu_us_per_impact']:.3f} µs/impact; load {r['load_before']:.2f} -> "
                  f"{r['load_after']:.2f})", flush=True)
    print(f"  uptime before: {tg['uptime'][0]}\n  uptime after:  {tg['uptime'][1]}")
    if "numba" in tg["kernels"]:
        c = tg["numba_compile"]
        print(f"  median: cfunc {tg['cfunc_us_median']:.3f}, numba {tg['numba_us_median']:.3f} µs per computed impact "
              f"-> numba {tg['ratio_cfunc_over_numba_median']:.1f}x faster (per repeat: "
              f"{', '.join(f'{x:.1f}' for x in tg['ratio_per_repeat'])}); target <= {TARGET_US} µs: "
              f"{'met' if tg['numba_us_median'] <= TARGET_US else 'NOT met'} (best {tg['numba_us_best']:.3f})")
        for key in ("cold", "warm"):
            v = c[key]
            if "error" in v:
                print(f"  numba build, {key} cache: failed: {v['error']}")
            else:
                print(f"  numba build in a fresh process, {key} cache: import {v['import_s']:.2f} s, "
                      f"{'compile' if key == 'cold' else 'cache load'} {v['compile_s']:.2f} s, "
                      f"total with dynsys import {v['total_s']:.2f} s")
    else:
        print("  numba not installed: only the cfunc kernel measured")


if __name__ == "__main__":
    main()
    sys.exit(0)
