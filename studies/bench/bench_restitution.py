"""Cost per impact of the r > 0 map on the closed-form path, as RATIOS to the r = 0 map.

Baseline (same process): :func:`dynsys.orbits.returnmap.impact_map` (the
paper's r = 0 closed-form map).  Measured:

* ``I`` steps of the r > 0 map on the chaotic band (Γ = 1.71, r = 0.5: no chatter),
  against the r = 0 map at the same Γ;
* a run with chattering (Γ = 2, r = 0.5): cost per recorded impact (exact hops
  included) and per chatter;
* r = 0.99 (long chatter sequences, if any).

Prints one JSON object with the machine load (``os.getloadavg``): the machine is
shared, so compare ratios, not absolute times.  ``python studies/bench/bench_restitution.py``
"""

from __future__ import annotations

import json
import os
import time


def _interleaved(fns, repeat=5, clock=time.perf_counter):
    """Best time per unit of each function, the functions run in turn ``repeat`` times.

    Interleaving spreads the load of the shared machine over all of them alike.
    ``clock``: wall time by default; ``time.process_time`` leaves out the time other
    sessions hold the cores (bench_heyoka_parameters.py).
    """
    best = [float("inf")] * len(fns)
    for _ in range(repeat):
        for i, fn in enumerate(fns):
            t = clock()
            n = fn()
            best[i] = min(best[i], (clock() - t) / n)
    return best


def main() -> int:
    from dynsys.model.records import Start
    from dynsys.orbits.restitution import restitution_step, run_restitution
    from dynsys.orbits.returnmap import impact_map

    load0 = os.getloadavg()
    n = 2000

    def base():
        ph = 0.04
        for _ in range(n):
            ph = impact_map(ph, 1.71).phase  # r = 0 at the same Γ: one landing solve per step
        return n

    def steps_r():
        ph, w = 0.04, -4.478
        for _ in range(n):
            s = restitution_step(ph, w, 1.71, 0.5)
            ph, w = s.step.phase, s.step.relative_velocity
        return n

    def chatter_run():
        run = run_restitution(2.0, 0.5, n)
        chatter_run.chatters = len(run.chatters)
        return len(run)

    def r099():
        run = run_restitution(2.0, 0.99, n, start=Start(phase=0.0))
        return len(run)

    t_base, t_r, t_ch, t_99 = _interleaved([base, steps_r, chatter_run, r099], repeat=3)
    out = {
        "baseline_r0_impact_map_us": t_base * 1e6,
        "ratio_r05_I_step": t_r / t_base,
        "ratio_r05_chatter_run_per_impact": t_ch / t_base,
        "chatters_in_run": chatter_run.chatters,
        "ratio_r099_run_per_impact": t_99 / t_base,
        "loadavg_before": load0,
        "loadavg_after": os.getloadavg(),
    }
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
