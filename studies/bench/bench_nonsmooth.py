"""Benchmark of continuation through nonsmooth events (issue 26), as ratios in one run, interleaved.

* **Switching against stopping**: the paper's ball (r = 0) from one seed, the period-1
  sticking orbit at Γ = 2 continued up to Γ = 8 with ``nonsmooth="continue"`` (one
  :class:`~dynsys.orbits.branch.Branch` of segments: every event located and verified,
  every orbit that meets the branch there listed, flips switched) against the baseline
  of today's stop-at-event branches over the same range: one ``nonsmooth="stop"``
  branch per segment of the switching branch, each started from the segment's second
  point (re-solved) and continued over the segment's Γ interval widened by 1e-3 (so
  that it locates the event that ends it).  Both rounds interleaved; the best of each.
  Acceptance (issue 26): switching ≤ 2 × stopping.
* **The chart** (:func:`dynsys.explore.chart.chart`, default r ∈ [0.01, 0.95], the
  nonsmooth loci continued as curves) on 2 worker processes: seconds against the 60 s
  of the issue, the load quoted; and the number of points on each continued boundary.

Prints JSON with the machine load (start and end); ``--json FILE`` writes it.
Run: ``python studies/bench/bench_nonsmooth.py [--rounds N] [--no-chart] [--json FILE]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time


def _stop_branches(br):
    """The baseline: one stop-at-event branch per segment of ``br`` over its Γ interval (widened by 1e-3)."""
    from dynsys.orbits.continuation import continue_orbit

    out = []
    for k, seg in enumerate(br.segments):
        if len(seg) < 2:
            continue
        i = seg.start + 1
        orb = br.orbit(i)
        if orb is None or not orb.converged:
            continue
        v = br.values[seg.start:seg.stop]
        out.append(continue_orbit(orb, "gamma", (max(1.0 + 1e-9, float(v.min()) - 1e-3), float(v.max()) + 1e-3),
                                  nonsmooth="stop", settings=br.settings))
    return out


def switching_bench(rounds):
    from dynsys.orbits.continuation import continue_orbit
    from dynsys.orbits.returnmap import find_orbit

    seed = find_orbit(2.0)
    br = continue_orbit(seed, "gamma", (2.0, 8.0))  # warm-up (compilation), and the segments of the baseline
    best = {"switching": math.inf, "stop_at_event": math.inf}
    for _ in range(rounds):
        t = time.perf_counter()
        br = continue_orbit(seed, "gamma", (2.0, 8.0))
        best["switching"] = min(best["switching"], time.perf_counter() - t)
        t = time.perf_counter()
        stops = _stop_branches(br)
        best["stop_at_event"] = min(best["stop_at_event"], time.perf_counter() - t)
    return {"seconds": best, "ratio_switching_to_stop": best["switching"] / best["stop_at_event"],
            "segments": list(br.signatures), "points": {"switching": len(br), "stop_at_event": sum(map(len, stops))},
            "events": [(sp.kind, sp.parameter) for sp in br.special_points if sp.kind != "range-end"],
            "acceptance_ratio_max": 2.0}


def chart_bench():
    from dynsys.explore.chart import chart

    load = os.getloadavg()[0]
    t = time.perf_counter()
    ch = chart(workers=2)
    secs = time.perf_counter() - t
    return {"workers_2_s": secs, "load_before": load, "load_after": os.getloadavg()[0], "status": ch.status.value,
            "message": ch.message, "acceptance_s_max": 60.0,
            "boundaries": {f"{B.kind} {B.signature}": {"points": len(B), "r_range": list(B.range)}
                           for B in ch.boundaries},
            "loci": {f"{L.kind} {L.signature}": len(L) for L in ch.loci}, "codim2": len(ch.codim2)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--no-chart", action="store_true")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    res = {"load_start": os.getloadavg()[0], "machine": f"{os.cpu_count()} cores"}
    res["switching"] = switching_bench(a.rounds)
    if not a.no_chart:
        res["chart"] = chart_bench()
    res["load_end"] = os.getloadavg()[0]
    print(json.dumps(res, indent=1))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=1)


if __name__ == "__main__":
    main()
