"""The paper's question on a real layer: where the 3-D layer's energy well and f/2 state lie against the ball's.

Run (resumable across sessions; one LAMMPS rank, one run at a time, under ``nice -n 19``):

    python studies/layer_3d.py run [--max-hours H] [--only GROUP]   # the next unfinished runs
    python studies/layer_3d.py analyse                               # the analysis, figures, table
    python studies/layer_3d.py status                                # what is done, what is left

Stop: ``kill <pid>`` (SIGTERM; the pid is in studies/.layer_3d_runs/driver.pid): the run in
flight stops at once (no rank is left, its finished segments are kept) and the next ``run``
continues it from its last restart file.  Every finished run is added to
``studies/layer_3d.json`` atomically (the whole file rewritten through a temporary name):
one record per run with its Γ, e, seed, start, its stationarity verdict and every per-period
sample (the plate's work, the dissipation between grains and at the plate, the balance
residual, the local and global temperature, the stroboscopic height), so that every number
of ``docs/layer-3d.md`` can be derived again.  The runs' folders (``studies/.layer_3d_runs/``,
not in git: restart files, per-segment series and snapshot reductions) let ``analyse``
recompute from the raw series.

The layer (``docs/layer-3d.md`` has the budget): N = 1000 glass spheres of mean diameter
d = 3.9 mm (f√(d/g) = 0.4 at the paper's f = 20 Hz, Bizon et al.'s MD regime), uniform
polydispersity ±8 % (no crystallisation in the periodic box), box 14.1 d × 14.1 d, depth
≈ 5 d, friction μ = 0.5, Hertz–Mindlin contacts of contact time 3·10⁻⁴ s (T/167), e between
grains and at the plate alike.  Each run: started from a gas of 0.3 m/s on a seeded jittered
lattice (hot start; a few cold starts, settled 0.25 s, beside them), then 8 transient + 20 measured
periods; if the measured window is not stationary (``dynsys.layer.observables.stationarity``
on the per-period work, temperature and stroboscopic height), 12 more periods and the window
moves to the last 20, at most twice; a run still drifting is kept and flagged, never used as
a state.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)

from dynsys._io import atomic_write_text  # noqa: E402

STORE = os.path.join(HERE, "layer_3d.json")
RUNS = os.path.join(HERE, ".layer_3d_runs")
F_STAR = 0.4
FREQUENCY_HZ = 20.0
G = 9.80665
DIAMETER_M = F_STAR**2 * G / FREQUENCY_HZ**2
SPEC = {"n_grains": 1000, "friction": 0.5, "contact": "hertz", "contact_time_s": 3.0e-4, "diameter_m": DIAMETER_M,
        "polydispersity": 0.08, "depth": 5.0}
RUN = {"transient": 8, "cycles": 20, "checkpoint_every": 4, "samples_per_cycle": 20}
SETTLE_S = 0.25
EXTEND = 12
MAX_EXTENSIONS = 2
SEEDS = (1, 2, 3)
FINE = [round(4.0 + 0.1 * k, 2) for k in range(13)]  # 4.0 ... 5.2
COARSE_08 = [2.5, 3.5, 6.5]
COARSE_095 = [2.5, 3.5, 4.5, 5.5, 7.0]
E_SCAN = (0.6, 0.9)  # with 0.8 and 0.95: four e at Γ = E_SCAN_GAMMA
E_SCAN_GAMMA = 3.5
COLD = [(4.2, 1), (4.6, 1), (5.0, 1), (4.6, 2)]
START = "hot"
"""The start of the grid's runs: a hot gas relaxes to the driven state within a few periods, the settled
layer warms over tens of periods near the well (a pilot cold run at Γ = 4.6 was still warming, 13 % over
its last 20 of 48 periods); cold starts at COLD compare the two."""


def tasks() -> list[dict]:
    """Every planned run, in the order they run: the e = 0.8 fine grid seed by seed (a study stopped
    early has every Γ of it), then the coarse grids of e = 0.8 and 0.95, the e scan, cold starts."""
    out = []

    def add(group, gamma, e, seed, start=START, **extra):
        tid = f"{group}-e{e:g}-g{gamma:.2f}-s{seed}-{start}" + "".join(f"-{k}{v:g}" for k, v in extra.items())
        out.append({"id": tid, "group": group, "gamma": float(gamma), "e": float(e), "seed": int(seed),
                    "start": start, **extra})

    for seed in SEEDS:
        # the well's neighbourhood first, then outward
        for g in sorted(FINE, key=lambda x: abs(x - 4.6)):
            add("fine", g, 0.8, seed)
    for seed in SEEDS:
        for g in COARSE_08:
            add("coarse", g, 0.8, seed)
        for g in COARSE_095:
            add("coarse", g, 0.95, seed)
    for seed in SEEDS:
        for e in E_SCAN:
            add("escan", E_SCAN_GAMMA, e, seed)
    for g, seed in COLD:
        add("cold", g, 0.8, seed, start="cold")
    return out


# -----------------------------------------------------------------------------
# one run
# -----------------------------------------------------------------------------


def _spec(task):
    from dynsys.layer.lammps import LayerSpec

    kw = dict(SPEC)
    kw.update({k: task[k] for k in ("n_grains", "depth") if k in task})
    return LayerSpec(restitution=task["e"], seed=task["seed"], **kw)


def _drive(task):
    from dynsys.config.params import Drive

    return Drive(gamma=task["gamma"], frequency_hz=task.get("frequency_hz", FREQUENCY_HZ), g=G)


def _run(task, transient, max_seconds):
    from dynsys.layer.lammps import run_layer

    spec, drive = _spec(task), _drive(task)
    wd = os.path.join(RUNS, task["id"])
    os.makedirs(wd, exist_ok=True)
    resume = os.path.exists(os.path.join(wd, "manifest.json"))
    kw = dict(start=task["start"])
    if task["start"] == "cold":
        kw["settle_s"] = SETTLE_S
    return run_layer(drive.gamma, spec, drive=drive, transient=transient, cycles=RUN["cycles"],
                     checkpoint_every=RUN["checkpoint_every"], samples_per_cycle=RUN["samples_per_cycle"],
                     work_dir=wd, resume=resume, max_seconds=max_seconds, progress=False, **kw)


def record(task, run, extensions, stat, elapsed) -> dict:
    """The run's JSON record (SI, per grain): settings, verdicts, every per-period sample."""
    from dynsys.layer.lammps import measure

    full = dataclasses.replace(run, transient=0, cycles=run.transient + run.cycles)
    pp = measure.per_period(full)
    s = measure.summary(run)
    prof = run.profile
    d = run.spec.diameter_m
    settled_z = run.settled.get("com_z_m", math.nan)
    keep = lambda a: [float(x) for x in np.asarray(a)]  # noqa: E731
    out = {k: task[k] for k in task}
    out.update({
        "status": str(run.status), "message": run.message, "n_grains": run.spec.n_grains,
        "window": [run.transient, run.transient + run.cycles], "extensions": extensions,
        "stationary": bool(stat.stationary), "stationarity": stat.to_dict(),
        "per_period": pp, "samples_per_cycle": run.samples_per_cycle,
        "power_W": s["power_W"], "power_W_sem": s["power_W_sem"],
        "dissipated_grains_W": s["dissipated_grains_W"], "dissipated_plate_W": s["dissipated_plate_W"],
        "dissipated_plate_friction_W": s["dissipated_plate_friction_W"],
        "temperature_J": s["temperature_J"], "temperature_J_sem": s["temperature_J_sem"],
        "temperature_z_J": s["temperature_z_J"], "temperature_com_J": s["temperature_com_J"],
        "balance_max_rel": s["balance_max_rel"], "com_period": s["com_period"],
        "com_period_residual": s["com_period_residual"], "f2": s["f2"], "kurtosis_z": s["kurtosis_z"],
        "kurtosis_h": s["kurtosis_h"], "collisions_per_period": s["collisions_per_period"],
        "flight_fraction": s["flight_fraction"],
        "com_rise_m": float(np.mean(run.com_z[run.measured] - run.plate_z[run.measured]) - settled_z)
        if run.start == "cold" else math.nan,
        "com_height_above_plate_m": float(np.mean(run.com_z[run.measured] - run.plate_z[run.measured])),
        "settled": {k: (float(v) if isinstance(v, (int, float, np.floating)) else v) for k, v in run.settled.items()},
        "profile": {"height_d": keep(prof["height_m"] / d), "volume_fraction": keep(prof["volume_fraction"]),
                    "temperature_J": keep(prof["temperature_J"]), "count": keep(prof["count"])} if prof else {},
        "spec": run.spec.to_dict(), "dt_s": run.dt, "steps_per_cycle": run.steps_per_cycle,
        "elapsed_s": elapsed, "loadavg": list(os.getloadavg()), "lammps_version": run.lammps_version,
        "finished": time.strftime("%Y-%m-%d %H:%M:%S"),
    })
    return out


def run_task(task, max_seconds=None):
    """Run (or continue) one task to a stationary window or its last extension; None if stopped by the clock."""
    from dynsys.layer.lammps import measure

    t0 = time.time()
    transient = RUN["transient"]
    ext = 0
    while True:  # bounded: MAX_EXTENSIONS + 1 passes
        left = None if max_seconds is None else max_seconds - (time.time() - t0)
        if left is not None and left <= 0:
            return None
        run = _run(task, transient, left)
        if not run.ok:
            if run.status.value == "time_limit":
                return None
            return record(task, run, ext, _not(run.message), time.time() - t0)
        s = measure.summary(run)
        from dynsys.layer.observables import Stationarity

        stat = Stationarity(**s["stationarity"])
        if stat.stationary or ext >= MAX_EXTENSIONS:
            return record(task, run, ext, stat, time.time() - t0)
        ext += 1
        transient += EXTEND


def _not(msg):
    from dynsys.layer.observables import Stationarity

    return Stationarity(False, {}, {}, 0, f"run failed: {msg}")


# -----------------------------------------------------------------------------
# the store
# -----------------------------------------------------------------------------


def load() -> dict:
    if os.path.exists(STORE):
        with open(STORE, encoding="utf-8") as f:
            return json.load(f)
    return {"what": "3-D layer on LAMMPS against the single inelastic ball (studies/layer_3d.py)",
            "settings": {"spec": SPEC, "run": RUN, "settle_s": SETTLE_S, "extend": EXTEND,
                         "max_extensions": MAX_EXTENSIONS, "frequency_hz": FREQUENCY_HZ},
            "runs": [], "analysis": {}}


def save(store: dict) -> None:
    atomic_write_text(STORE, json.dumps(store, indent=1, allow_nan=True) + "\n")


def cmd_run(a):
    if not a.no_nice:
        os.nice(19 - os.nice(0))
    os.makedirs(RUNS, exist_ok=True)
    atomic_write_text(os.path.join(RUNS, "driver.pid"), f"{os.getpid()}\n")
    from dynsys._interrupt import Interrupted

    t_end = None if a.max_hours is None else time.time() + 3600 * a.max_hours
    done_runs = 0
    try:
        for task in tasks():
            store = load()
            if any(r["id"] == task["id"] for r in store["runs"]):
                continue
            if a.only and task["group"] not in a.only:
                continue
            if a.max_runs is not None and done_runs >= a.max_runs:
                break
            left = None if t_end is None else t_end - time.time()
            if left is not None and left <= 60:
                break
            print(f"{time.strftime('%H:%M:%S')} {task['id']} (load {os.getloadavg()[0]:.1f})", flush=True)
            rec = run_task(task, left)
            if rec is None:
                print(f"{time.strftime('%H:%M:%S')} {task['id']}: time budget reached, resumable", flush=True)
                break
            store = load()  # another analyse may have rewritten it meanwhile
            store["runs"] = [r for r in store["runs"] if r["id"] != rec["id"]] + [rec]
            save(store)
            done_runs += 1
            print(f"{time.strftime('%H:%M:%S')} {task['id']}: {rec['status']}, stationary {rec['stationary']} "
                  f"(ext {rec['extensions']}), P {rec['power_W']:.4g} W, f2 {rec['f2']['state']}, "
                  f"{rec['elapsed_s']:.0f} s", flush=True)
    except Interrupted as exc:
        print(f"{time.strftime('%H:%M:%S')} interrupted: {exc}", flush=True)
        return 130
    finally:
        try:
            os.remove(os.path.join(RUNS, "driver.pid"))
        except OSError:
            pass
    return 0


def cmd_status(a):
    store = load()
    have = {r["id"] for r in store["runs"]}
    todo = [t for t in tasks() if t["id"] not in have]
    print(f"{len(have)} runs finished, {len(todo)} left; next: {[t['id'] for t in todo[:5]]}")
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run the next unfinished runs (resumable)")
    r.add_argument("--max-hours", type=float, default=None)
    r.add_argument("--max-runs", type=int, default=None)
    r.add_argument("--only", nargs="*", default=None, help="groups: fine coarse escan cold")
    r.add_argument("--no-nice", action="store_true")
    sub.add_parser("status")
    sub.add_parser("analyse")
    a = ap.parse_args(argv)
    if a.cmd == "run":
        from dynsys._interrupt import handle_signals

        with handle_signals():
            return cmd_run(a)
    if a.cmd == "status":
        return cmd_status(a)
    return cmd_analyse(a)


def cmd_analyse(a):
    raise SystemExit("analyse: not written yet")


if __name__ == "__main__":
    sys.exit(main())
