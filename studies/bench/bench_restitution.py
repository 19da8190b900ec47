"""Cost of restitution r > 0 on the kernel engine's one map, as RATIOS to the r = 0 step.

The map is one definition for every r (:func:`dynsys.step.kernel.step_core`); what
r > 0 adds is the rebound's flight from contact with w⁺ = -r w⁻ and, outside the
take-off window, the chatter rule (exact hops, the bound (C2), the jump).  This
measures that extra cost against the r = 0 step at the same Γ, in one process,
the methods interleaved (best of ``--repeat`` rounds):

* ``I`` steps of the r > 0 map on the chaotic band (Γ = 1.71, r = 0.5: no chatter),
  against the r = 0 map at the same Γ (its sticking orbit: ``S`` steps), per step,
  in one composition of :data:`M` steps (:meth:`KernelEngine.map_steps`, how Newton,
  continuation and the locators run the map) — the compiled form and the same
  source as Python (``dynsys.step.compiled``);
* the map with chattering (Γ = 2, r = 0.5: ``C`` steps, each with its exact hops),
  per step, both forms;
* one public ``KernelEngine.map_step`` call per step (argument checks and the
  record included), r = 0.5 against r = 0;
* runs (:meth:`KernelEngine.run`, compiled) per recorded impact, exact hops
  included: r = 0.5 with chattering and r = 0.99, against the r = 0 run at Γ = 2.

Prints one JSON object with the machine load (``os.getloadavg``): the machine is
shared, so compare ratios, not absolute times.
Run: ``python studies/bench/bench_restitution.py [--repeat N] [--json FILE]``.
"""

from __future__ import annotations

import argparse
import json
import os
import time

M = 2000
"""Map steps per composition (and recorded impacts per run)."""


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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)

    from dynsys.config.effects import Effects
    from dynsys.engines.kernel import KernelEngine
    from dynsys.model.hybrid import takeoff_phase
    from dynsys.model.records import Start
    from dynsys.step import compiled

    load0 = os.getloadavg()
    costs = compiled.compile_entries()  # numba import + compile or cache load, reported apart
    k0, k5, k99 = KernelEngine(), KernelEngine(effects=Effects(restitution=0.5)), \
        KernelEngine(effects=Effects(restitution=0.99))

    def attractor(eng, gamma):
        res = eng.run(gamma, n_impacts=1, transient=500)
        return float(res.impacts.phase[-1]), float(res.impacts.v_rel[-1])

    # r = 0.5 at Γ = 1.71: a start on the chaotic band whose 2000 steps are all I (counted below)
    cases = {"r0_G1.71": (k0, 1.71, attractor(k0, 1.71)), "r0.5_G1.71": (k5, 1.71, (0.04, -4.478)),
             "r0.5_G2": (k5, 2.0, attractor(k5, 2.0))}
    kinds = {}
    for name, (eng, g, (ph, w)) in cases.items():
        ms = eng.map_steps(ph, g, M, relative_velocity=w, jacobians=False)
        kinds[name] = {k: ms.kind.count(k) for k in "ISC"}
        kinds[name]["hops"] = int(ms.hops.sum())
    hb = compiled.hop_buffer()

    def composed(form, name):
        eng, g, (ph, w) = cases[name]
        ts, r = takeoff_phase(g), eng.effects.restitution
        out = compiled.outputs_compose(M)

        def fn():
            form.compose(ph, w, g, ts, r, eng.chatter_tol, eng.max_chatter, M, hb, *out)
            return M
        return fn

    def per_call(name, n=200):
        eng, g, (ph, w) = cases[name]
        wk = w if eng.effects.restitution > 0.0 else None

        def fn():
            p, v = ph, wk
            for _ in range(n):
                s = eng.map_step(p, g, relative_velocity=v)
                p = s.phase
                v = s.relative_velocity if wk is not None else None
            return n
        return fn

    def run(eng, gamma, start=None):
        def fn():
            res = eng.run(gamma, n_impacts=M, start=start)
            fn.chatters = len(res.chatters)
            return len(res.impacts)
        return fn

    fast, slow = compiled.kernels(10 ** 9), compiled._PYTHON
    fns = {f"{form_name}:{name}": composed(form, name)
           for form_name, form in (("compiled", fast), ("python", slow)) for name in cases}
    fns.update({f"map_step_call:{name}": per_call(name) for name in ("r0_G1.71", "r0.5_G1.71")})
    runs = {"run:r0_G2": run(k0, 2.0), "run:r0.5_G2": run(k5, 2.0), "run:r0.99_G2": run(k99, 2.0, Start(phase=0.0))}
    fns.update(runs)
    names = list(fns)
    best = _interleaved([fns[k] for k in names], a.repeat)
    us = {k: v * 1e6 for k, v in zip(names, best)}
    ratios = {}
    for form_name in ("compiled", "python"):
        base = us[f"{form_name}:r0_G1.71"]
        ratios[f"{form_name}: r0.5 I step / r0 step (G 1.71)"] = us[f"{form_name}:r0.5_G1.71"] / base
        ratios[f"{form_name}: r0.5 chattering map step / r0 step"] = us[f"{form_name}:r0.5_G2"] / base
    ratios["python / compiled, r0.5 I step"] = us["python:r0.5_G1.71"] / us["compiled:r0.5_G1.71"]
    ratios["map_step call: r0.5 / r0 (G 1.71)"] = us["map_step_call:r0.5_G1.71"] / us["map_step_call:r0_G1.71"]
    ratios["run r0.5 (chatter, exact hops) / run r0, per impact (G 2)"] = us["run:r0.5_G2"] / us["run:r0_G2"]
    ratios["run r0.99 / run r0, per impact (G 2)"] = us["run:r0.99_G2"] / us["run:r0_G2"]
    out = {"us_per_unit": us, "ratios": ratios, "step_kinds_in_composition": kinds,
           "chatters_in_run": {k: getattr(fn, "chatters", None) for k, fn in runs.items()},
           "numba": costs, "machine": f"{os.cpu_count()} cores (shared)", "loadavg_before": load0,
           "loadavg_after": os.getloadavg(), "steps": M, "repeat": a.repeat}
    print(json.dumps(out, indent=1))
    if a.json:
        with open(a.json, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
