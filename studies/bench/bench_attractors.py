"""Benchmark of the continuation of attractors and of the recurrence finder (issue 27 acceptance), one process.

Printed (every ratio is measured in this run, the methods compared run in turn, repeat after
repeat, with the machine's load average beside each number: the machine is shared):

* **continuation vs one census**: ``dynsys.attractors_across`` over 26 Γ in [1.30, 1.80]
  (step 0.02) at r = 0.5 with 64 × 64 starts, against one plain 64 × 64 census at Γ = 1.6
  (target: the continuation ≤ 26 × one census, i.e. seeding and matching cost no more than they
  save); wall and CPU time.  The sum of the 26 plain censuses of the same path (no seeds, no
  matching) is measured too, as the cost of the path without continuation.
* **recurrence finder per step vs the plain compiled map step**: the finder's compiled finite
  state machine (:func:`dynsys.step.recurrence.recurrence_kernel`, the core of
  ``attractors(finder="recurrences")``) on the 64 × 64 starts of Γ = 1.6, r = 0.5 on its
  1024² grid, µs of CPU per map step (its own step counter), against
  :func:`dynsys.step.recurrence.iterate_kernel` (the same step, the same starts, no grid) run the
  same number of steps per start (target: ratio ≤ 1.5).  Both are single-threaded.

Run: ``python studies/bench/bench_attractors.py [--repeat N] [--quick] [--json FILE]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, ROOT)

import dynsys  # noqa: E402

R5 = dynsys.Effects(restitution=0.5)


def load() -> list:
    return [round(x, 2) for x in os.getloadavg()]


def timed(fn):
    w0, c0, l0 = time.perf_counter(), time.process_time(), load()
    out = fn()
    return out, {"wall_s": time.perf_counter() - w0, "cpu_s": time.process_time() - c0, "load_before": l0,
                 "load_after": load()}


def recurrence_setup(gamma, starts):
    """The arrays of one run of the recurrence core, as :func:`dynsys.orbits.recurrences.recurrence_census`
    builds them (grid range from its pilot)."""
    from dynsys.model.chatter import CHATTER_TOL, MAX_CHATTER_IMPACTS
    from dynsys.model.hybrid import takeoff_phase
    from dynsys.orbits import recurrences as RC
    from dynsys.orbits import settle as S
    from dynsys.orbits.starts import as_starts

    st = as_starts(starts)
    ph0, h0, w0 = st.arrays(gamma)
    n = len(st)
    pick = np.unique(np.linspace(0, n - 1, min(n, 256)).round().astype(int))
    pilot, _ = S.run_starts(gamma, 0.5, ph0[pick], h0[pick], w0[pick], n_steps=RC.PILOT_STEPS, max_period_steps=8)
    lows = pilot.w[np.isfinite(pilot.w)]
    w_lo = min(-1.0, 1.25 * float(lows.min()))
    return dict(gamma=gamma, ts=takeoff_phase(gamma), tol=CHATTER_TOL, hops=MAX_CHATTER_IMPACTS,
                ph0=np.ascontiguousarray(ph0), h0=np.ascontiguousarray(h0), w0=np.ascontiguousarray(w0), w_lo=w_lo)


def run_recurrences(s):
    from dynsys.orbits import recurrences as RC
    from dynsys.step.compiled import hop_buffer
    from dynsys.step.recurrence import recurrence_kernel

    i64 = np.int64
    n = s["ph0"].size
    n_phi, n_w = RC.GRID_CELLS
    A, L = RC.MAX_ATTRACTORS, RC.LOCATE_STEPS
    att = [np.zeros((A, L)), np.zeros((A, L)), np.zeros((A, L), dtype=i64), np.zeros((A, L), dtype=i64)]
    att_n = np.zeros(A, dtype=i64)
    sub = [np.zeros(n, dtype=i64) for _ in range(4)]
    counters = np.zeros(3, dtype=i64)
    fn = recurrence_kernel(n * 200)
    c0 = time.process_time()
    fn(s["gamma"], s["ts"], 0.5, s["tol"], s["hops"], s["ph0"], s["h0"], s["w0"], RC.MAX_STEPS, n_phi, n_w,
       s["w_lo"], RC.RECURRENCES, RC.LOCATE_STEPS, RC.ATTRACTOR_STEPS, RC.LOST_STEPS, hop_buffer(),
       np.zeros(n_phi * n_w, dtype=i64), np.zeros(RC.MAX_STEPS + 1, dtype=i64), *att, att_n, *sub, counters)
    cpu = time.process_time() - c0
    return {"cpu_s": cpu, "steps": int(counters[2]), "attractors": int(counters[0]),
            "undecided": int(np.count_nonzero(sub[2] == 1)), "us_per_step": 1e6 * cpu / max(1, int(counters[2]))}


def run_iterate(s, n_steps):
    from dynsys.step.compiled import hop_buffer
    from dynsys.step.recurrence import iterate_kernel

    n = s["ph0"].size
    fn = iterate_kernel(n * n_steps)
    out_ph, out_w = np.empty(n), np.empty(n)
    c0 = time.process_time()
    done = fn(s["gamma"], s["ts"], 0.5, s["tol"], s["hops"], s["ph0"], s["h0"], s["w0"], n_steps, hop_buffer(),
              out_ph, out_w)
    cpu = time.process_time() - c0
    return {"cpu_s": cpu, "steps": int(done), "us_per_step": 1e6 * cpu / max(1, int(done))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="6 Γ and 32 × 32 starts (a smoke run, not the acceptance)")
    ap.add_argument("--no-plain-path", action="store_true", help="skip the 26 plain censuses of the path")
    ap.add_argument("--recurrences-only", action="store_true", help="only the recurrence finder's per-step cost")
    ap.add_argument("--json", default=os.path.join(HERE, "bench_attractors.json"))
    a = ap.parse_args(argv)
    gammas = np.round(np.arange(1.30, 1.801, 0.02), 2) if not a.quick else np.round(np.linspace(1.5, 1.6, 6), 2)
    n = 32 if a.quick else 64
    out = {"machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0]},
           "started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), "gammas": gammas.tolist(), "starts": n,
           "rounds": []}
    # warm-up: compile / load every kernel once (not timed)
    dynsys.attractors(1.6, effects=R5, starts=8)
    s = recurrence_setup(1.6, n)
    run_recurrences(s)
    run_iterate(s, 10)
    s175 = recurrence_setup(1.75, n)  # strong chaos (λ₁ = 0.36): starts that run long before deciding
    run_recurrences(s175)
    if a.recurrences_only:
        out["recurrences"] = []
        for k in range(a.repeat):
            row = {}
            for name, setup in (("1.6", s), ("1.75", s175)):
                rec = run_recurrences(setup)
                it = run_iterate(setup, max(1, round(rec["steps"] / setup["ph0"].size)))
                rec2 = run_recurrences(setup)
                row[name] = {"recurrences": rec, "iterate": it, "recurrences_again": rec2, "load": load(),
                             "ratio": statistics.mean([rec["us_per_step"], rec2["us_per_step"]]) / it["us_per_step"]}
                print(f"Γ = {name}: recurrence core {rec['us_per_step']:.3f}/{rec2['us_per_step']:.3f} µs per step "
                      f"({rec['steps']} steps, {rec['attractors']} attractors, {rec['undecided']} undecided) vs map "
                      f"step {it['us_per_step']:.3f} µs ({it['steps']} steps): ratio {row[name]['ratio']:.2f}; "
                      f"load {row[name]['load']}", flush=True)
            out["recurrences"].append(row)
        if a.json:
            with open(a.json.replace(".json", "_recurrences.json"), "w") as f:
                json.dump(out, f, indent=1)
        return 0
    for k in range(a.repeat):
        rnd = {}
        _, rnd["census"] = timed(lambda: dynsys.attractors(1.6, effects=R5, starts=n))
        res, rnd["across"] = timed(lambda: dynsys.attractors_across(gammas, effects=R5, starts=n))
        rnd["across"]["status"] = str(res.status)
        _, rnd["census_again"] = timed(lambda: dynsys.attractors(1.6, effects=R5, starts=n))
        if not a.no_plain_path:
            _, rnd["plain_path"] = timed(lambda: [dynsys.attractors(float(g), effects=R5, starts=n) for g in gammas])
        rec = run_recurrences(s)
        per_start = max(1, round(rec["steps"] / s["ph0"].size))
        it = run_iterate(s, per_start)
        rec2 = run_recurrences(s)
        rnd["recurrences"], rnd["iterate"], rnd["recurrences_again"] = rec, it, rec2
        rnd["load"] = load()
        one = statistics.mean([rnd["census"]["wall_s"], rnd["census_again"]["wall_s"]])
        one_cpu = statistics.mean([rnd["census"]["cpu_s"], rnd["census_again"]["cpu_s"]])
        rnd["ratio_across_to_census_wall"] = rnd["across"]["wall_s"] / one
        rnd["ratio_across_to_census_cpu"] = rnd["across"]["cpu_s"] / one_cpu
        if "plain_path" in rnd:
            rnd["ratio_across_to_plain_path_wall"] = rnd["across"]["wall_s"] / rnd["plain_path"]["wall_s"]
        rnd["ratio_recurrence_to_map_step"] = statistics.mean([rec["us_per_step"], rec2["us_per_step"]]) / it["us_per_step"]
        out["rounds"].append(rnd)
        print(f"round {k + 1}: one census {one:.2f} s wall ({one_cpu:.2f} s CPU); across {len(gammas)} Γ "
              f"{rnd['across']['wall_s']:.1f} s wall ({rnd['across']['cpu_s']:.1f} s CPU) = "
              f"{rnd['ratio_across_to_census_wall']:.1f}× one census wall, {rnd['ratio_across_to_census_cpu']:.1f}× CPU"
              + (f"; {len(gammas)} plain censuses {rnd['plain_path']['wall_s']:.1f} s (across/plain "
                 f"{rnd['ratio_across_to_plain_path_wall']:.2f})" if "plain_path" in rnd else ""), flush=True)
        print(f"  recurrence core {rec['us_per_step']:.3f}/{rec2['us_per_step']:.3f} µs per step ({rec['steps']} steps, "
              f"{rec['attractors']} attractors, {rec['undecided']} undecided) vs map step {it['us_per_step']:.3f} µs "
              f"({it['steps']} steps): ratio {rnd['ratio_recurrence_to_map_step']:.2f}; load {rnd['load']}", flush=True)
    R = out["rounds"]
    out["summary"] = {
        "across_to_census_wall": [min(r["ratio_across_to_census_wall"] for r in R),
                                  max(r["ratio_across_to_census_wall"] for r in R)],
        "across_to_census_cpu": [min(r["ratio_across_to_census_cpu"] for r in R),
                                 max(r["ratio_across_to_census_cpu"] for r in R)],
        "target_across": float(len(gammas)),
        "recurrence_to_map_step": [min(r["ratio_recurrence_to_map_step"] for r in R),
                                   max(r["ratio_recurrence_to_map_step"] for r in R)],
        "target_recurrence": 1.5,
        "load_range": [min(min(r["census"]["load_before"][0], r["load"][0]) for r in R),
                       max(max(r["census"]["load_before"][0], r["load"][0]) for r in R)],
    }
    print("summary:", json.dumps(out["summary"]))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1, default=lambda x: x if not isinstance(x, float) or math.isfinite(x) else None)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
