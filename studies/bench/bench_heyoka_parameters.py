"""Cost of heyoka's map step with its parameter columns (∂/∂Γ, ∂/∂drag), as RATIOS.

Baseline (same process, interleaved): :meth:`dynsys.engines.heyoka.HeyokaEngine.map_step`
with ``parameters=False``, the default (the variational integrator of the initial
state only, 12 variables on the oscillator form).  Measured: ``parameters=True`` (a second
integrator whose variational equations also carry the plate scale λ and, with
drag, the drag coefficient: 16 variables in vacuum, 20 with drag).

Each case iterates the map from an impact of the period-1 orbit (an I step:
one flight per step) and from an impact outside the take-off window (an S step:
the stick is closed form, the take-off flight is integrated), at Γ on both forms
of the plate term (Γ = 1.3 factored and time-explicit, Γ = 2, 3.5, 6.5 the
oscillator form).  Compile time is spent before the timing (both integrators are
compiled and cached once per process).  Times are the process's CPU time (the machine
is shared: wall time also counts the time other sessions hold the cores).

Prints one JSON object with the machine load (``os.getloadavg``): the machine is
shared, so compare ratios, not absolute times.  Last: what a continuation evaluation of
``[M - I | ∂P/∂Γ]`` costs on heyoka against the composition alone (the drag model's
1T:I orbit, two steps), and one continuation in Γ timed whole.
``python studies/bench/bench_heyoka_parameters.py``
"""

from __future__ import annotations

import json
import math
import os
import platform
import sys
import time


def _interleaved(fns, repeat=21):
    """Best CPU time per unit of each function, run in turn (bench_restitution's, on the
    process's CPU time: the machine is shared, wall time counts the others' sessions too)."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_restitution import _interleaved as interleaved

    return interleaved(fns, repeat, clock=time.process_time)


def main() -> int:
    from dynsys import Drag, Effects
    from dynsys.engines.heyoka import HeyokaEngine

    load0 = os.getloadavg()
    n = 200
    rows = []
    cases = [("vacuum", Effects()), ("linear drag b=0.777 1/s", Effects(drag=Drag(law="linear", coefficient=0.777)))]
    for label, eff in cases:
        eng = HeyokaEngine(effects=eff)
        for gamma in (1.3, 2.0, 3.5, 6.5):
            # the period-1 orbit's impact (vacuum: cos φ = π/Γ where it exists; else any I phase)
            ph_i = math.acos(math.pi / gamma) if gamma > math.pi else 1.2
            for kind, ph0 in (("I", ph_i), ("S", 4.0)):
                for p in (False, True):  # compile both before timing
                    eng.map_step(ph0, gamma, parameters=p)

                def run(p, ph0=ph0, gamma=gamma, eng=eng, kind=kind):
                    ph = ph0
                    for _ in range(n):
                        st = eng.map_step(ph, gamma, parameters=p)
                        # an I case stays on its orbit's impacts; an S case restarts outside the window
                        ph = st.phase if kind == "I" else ph0
                    return n

                t0, t1 = _interleaved([lambda: run(False), lambda: run(True)])
                rows.append({"effects": label, "gamma": gamma, "step": kind, "without_us": t0 * 1e6,
                             "with_parameters_us": t1 * 1e6, "ratio": t1 / t0})
    # what continuation pays per evaluation of [M - I | ∂P/∂p] on heyoka: the composition (the
    # default map steps) and then the engine's parameter column (the flights again, larger system)
    import dynsys
    from dynsys.orbits.returnmap import mapper

    eff = cases[1][1]
    eng = HeyokaEngine(effects=eff)
    orb = dynsys.find_orbit(3.5, effects=eff, engine=eng)
    mp = mapper(eng, None, eff)
    x = (float(orb.phases[0]), float(orb.relative_velocities[0]))

    def compose():
        for _ in range(n):
            mp.steps(x[0], x[1], 3.5, 2, jacobians=False)
        return n

    def evaluate():
        for _ in range(n):
            mp.steps(x[0], x[1], 3.5, 2, jacobians=False)
            eng.parameter_derivative(x, 3.5, 2, "gamma")
        return n

    t0, t1 = _interleaved([compose, evaluate])
    t = time.perf_counter()
    br = dynsys.continue_orbit(orb, "gamma", (3.3, 4.0), engine=eng)
    cont = {"orbit": orb.signature, "points": len(br), "wall_s": time.perf_counter() - t,
            "composition_us": t0 * 1e6, "composition_and_gamma_column_us": t1 * 1e6, "ratio": t1 / t0}
    out = {"machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
           "loadavg_before": load0, "rows": rows, "continuation_evaluation_m2": cont,
           "loadavg_after": os.getloadavg()}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
