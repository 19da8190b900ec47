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
YC_GAMMA = 6.5
YC = [(20.0, 1000), (15.0, 1000), (30.0, 1000), (20.0, 600), (20.0, 1600)]
"""(f, N) of the centre-of-mass rise at Γ = YC_GAMMA against v₀ = Γg/ω and N (Yang & Candela's scaling),
cold starts (the settled layer's centre of mass is the reference), the box as the grid's (14.1 d)."""
START = "hot"
"""The start of the grid's runs: a hot gas relaxes to the driven state within a few periods, the settled
layer warms over tens of periods near the well (a pilot cold run at Γ = 4.6 was still warming, 13 % over
its last 20 of 48 periods); cold starts at COLD compare the two."""


def tasks() -> list[dict]:
    """Every planned run, in the order they run: the e = 0.8 fine grid seed by seed (a study stopped
    early has every Γ of it), then the coarse grids of e = 0.8 and 0.95, the e scan, cold starts."""
    out = []

    def add(group, gamma, e, seed, start=START, **extra):
        short = {"frequency_hz": "f", "n_grains": "n"}
        tid = f"{group}-e{e:g}-g{gamma:.2f}-s{seed}-{start}" + "".join(f"-{short.get(k, k)}{v:g}"
                                                                      for k, v in extra.items())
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
    for seed in (1, 2):
        for f, n in YC:
            add("yc", YC_GAMMA, 0.8, seed, start="cold", frequency_hz=f, n_grains=n)
    return out


# -----------------------------------------------------------------------------
# one run
# -----------------------------------------------------------------------------


def _spec(task):
    from dynsys.layer.lammps import LayerSpec

    kw = dict(SPEC)
    if "n_grains" in task:  # the grid's box (depth 5 for 1000 grains): more grains, a deeper layer
        kw["n_grains"] = int(task["n_grains"])
        kw["depth"] = SPEC["depth"] * task["n_grains"] / SPEC["n_grains"]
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


def record(task, run, extensions, stat, elapsed, cpu=math.nan) -> dict:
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
        "elapsed_s": elapsed, "cpu_s": cpu, "periods_run": run.transient + run.cycles,
        "loadavg": list(os.getloadavg()), "lammps_version": run.lammps_version,
        "finished": time.strftime("%Y-%m-%d %H:%M:%S"),
    })
    return out


def run_task(task, max_seconds=None):
    """Run (or continue) one task to a stationary window or its last extension; None if stopped by the clock."""
    from dynsys.layer.lammps import measure

    t0 = time.time()
    c0 = time.process_time()  # LAMMPS runs in this process: its CPU time is counted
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
            return record(task, run, ext, _not(run.message), time.time() - t0, time.process_time() - c0)
        s = measure.summary(run)
        from dynsys.layer.observables import Stationarity

        stat = Stationarity(**s["stationarity"])
        if stat.stationary or ext >= MAX_EXTENSIONS:
            return record(task, run, ext, stat, time.time() - t0, time.process_time() - c0)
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


class _store_lock:
    """An exclusive lock on the store (fcntl on a side file) for its load-modify-save, so drivers on
    disjoint seeds and an ``analyse`` never lose each other's records."""

    def __enter__(self):
        import fcntl

        os.makedirs(RUNS, exist_ok=True)
        self._f = open(os.path.join(RUNS, "store.lock"), "w")
        fcntl.flock(self._f, fcntl.LOCK_EX)
        return self

    def __exit__(self, *exc):
        import fcntl

        fcntl.flock(self._f, fcntl.LOCK_UN)
        self._f.close()
        return False


def save(store: dict) -> None:
    atomic_write_text(STORE, json.dumps(store, indent=1, allow_nan=True) + "\n")


def cmd_run(a):
    if not a.no_nice:
        os.nice(19 - os.nice(0))
    os.makedirs(RUNS, exist_ok=True)
    pidfile = os.path.join(RUNS, "driver.pid" if not a.seeds else f"driver-s{'-'.join(map(str, a.seeds))}.pid")
    atomic_write_text(pidfile, f"{os.getpid()}\n")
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
            if a.seeds and task["seed"] not in a.seeds:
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
            with _store_lock():  # another driver or analyse may be rewriting it
                store = load()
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
            os.remove(pidfile)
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
    r.add_argument("--only", nargs="*", default=None, help="groups: fine coarse escan cold yc")
    r.add_argument("--seeds", nargs="*", type=int, default=None,
                   help="only these seeds (two drivers, one per core, on disjoint seeds share the store)")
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


# -----------------------------------------------------------------------------
# the analysis
# -----------------------------------------------------------------------------

BEGIN, END = "<!-- layer-3d-study:begin -->", "<!-- layer-3d-study:end -->"


def verdict(r) -> dict:
    """The stationarity of a run's measured window judged again from its stored per-period samples with
    the current :func:`dynsys.layer.observables.stationarity` (the driver's verdict, made when the run
    ended, is kept in the record as ``stationary``; the analysis uses this one).  The same series and
    branch split as :func:`dynsys.layer.lammps.measure.summary`: work, local temperature, stroboscopic
    height, per branch when the run is an f/2 state."""
    from dynsys.layer import observables as ob

    if r.get("status") != "completed" or "window" not in r:
        return {"stationary": False, "reason": r.get("message", "not completed")}
    stat = ob.stationarity({"work": _window(r, "work_J"), "temperature": _window(r, "temperature_J"),
                            "strobe_z": _window(r, "strobe_z_m")}, period=2 if r["f2"]["state"] == "f/2" else 1)
    return {"stationary": bool(stat.stationary), "reason": stat.reason}


def _runs(store, *, e=None, group=None, start=None, stationary=True):
    out = []
    for r in store["runs"]:
        if r.get("status") != "completed":
            continue
        if e is not None and abs(r["e"] - e) > 1e-12:
            continue
        if group is not None and r["group"] not in group:
            continue
        if start is not None and r["start"] != start:
            continue
        if stationary is not None and verdict(r)["stationary"] != stationary:
            continue
        out.append(r)
    return out


def _window(r, key):
    a, b = r["window"]
    return np.asarray(r["per_period"][key][a:b], dtype=float)


def _ball(gammas, e, m):
    import dynsys
    from dynsys.config.params import Grains, PAPER_GRAINS

    grains = Grains(e=e, lam=PAPER_GRAINS.lam, m=m)
    out = []
    for g in gammas:
        rep = dynsys.energy_report(float(g), grains=grains)
        out.append({"gamma": float(g), "power_W": float(rep.power_W), "temperature_J": float(rep.temperature_J)})
    return out


def analyse(store) -> dict:
    """Every derived number of the study from its records (the per-period samples), with intervals."""
    import dynsys
    from dynsys.layer import observables as ob

    T = 1.0 / FREQUENCY_HZ
    res = {"ball_flip_gamma": dynsys.period_doubling_gamma(1), "ball_well_gamma": dynsys.grazing_gamma(1),
           "runs": len(store["runs"]), "runs_planned": len(tasks()),
           "not_stationary": [r["id"] for r in store["runs"] if not verdict(r)["stationary"]],
           "verdicts_changed": {r["id"]: {"driver": bool(r["stationary"]), **verdict(r)} for r in store["runs"]
                                if bool(r["stationary"]) != verdict(r)["stationary"]},
           "failed": [r["id"] for r in store["runs"] if r.get("status") != "completed"]}
    rng = np.random.default_rng(0)
    for e in (0.8, 0.95):
        runs = _runs(store, e=e, group=("fine", "coarse"), start=START)
        grid = {}
        for r in runs:
            grid.setdefault(round(r["gamma"], 4), []).append(r)
        rows = []
        for g in sorted(grid):
            rs = grid[g]
            p = [np.mean(_window(r, "work_J")) / T for r in rs]
            t = [np.mean(_window(r, "temperature_J")) for r in rs]
            tc = [np.mean(_window(r, "temperature_com_J")) for r in rs]
            f2 = [math.log10(max(r["f2"]["ratio"], 1e-3)) for r in rs if math.isfinite(r["f2"]["ratio"])]
            boot = []
            for _ in range(1000):  # runs, then moving blocks of 4 periods in each (an f/2 state alternates)
                pick = [rs[j] for j in rng.integers(0, len(rs), len(rs))]
                vals = []
                for r in pick:
                    w_ = _window(r, "work_J")
                    starts = rng.integers(0, w_.size - 3, w_.size // 4)
                    vals.append(np.mean(np.concatenate([w_[k:k + 4] for k in starts])) / T)
                boot.append(np.mean(vals))
            rows.append({"gamma": g, "runs": len(rs), "seeds": sorted({r["seed"] for r in rs}),
                         "power_W": float(np.mean(p)), "power_W_sd": float(np.std(p, ddof=1)) if len(p) > 1 else math.nan,
                         "power_W_ci": ob.bootstrap_ci(boot), "temperature_J": float(np.mean(t)),
                         "temperature_com_J": float(np.mean(tc)), "f2_log10_ratio": f2,
                         "f2_states": [r["f2"]["state"] for r in rs],
                         "kurtosis_z": float(np.mean([r["kurtosis_z"] for r in rs])),
                         "balance_max_rel": float(max(r["balance_max_rel"] for r in rs))})
        pts = {row["gamma"]: [_window(r, "work_J") / T for r in grid[row["gamma"]]] for row in rows
               if 4.0 - 1e-9 <= row["gamma"] <= 5.2 + 1e-9 and len(grid[row["gamma"]]) > 0}
        well = ob.well_fit(pts) if len(pts) >= 3 else {"gamma": math.nan, "confidence_interval": [math.nan, math.nan],
                                                     "width": math.nan, "reason": "fewer than 3 Γ measured"}
        onset_pts = {row["gamma"]: row["f2_log10_ratio"] for row in rows if row["f2_log10_ratio"]}
        onset = ob.onset_fit(onset_pts) if len(onset_pts) >= 2 else {
            "gamma": math.nan, "confidence_interval": [math.nan, math.nan], "width": math.nan,
            "reason": "fewer than 2 Γ measured"}
        m = runs[0]["spec"]["mass_kg"] if runs else SPEC["density_kg_m3"] * math.pi * DIAMETER_M**3 / 6 \
            if "density_kg_m3" in SPEC else 2500 * math.pi * DIAMETER_M**3 / 6
        # the temperature well (the paper's second well) by the same fit, on the local temperature per period
        pts_t = {row["gamma"]: [_window(r, "temperature_J") for r in grid[row["gamma"]]] for row in rows
                 if 4.0 - 1e-9 <= row["gamma"] <= 5.2 + 1e-9}
        twell = ob.well_fit(pts_t) if len(pts_t) >= 3 else {"gamma": math.nan, "confidence_interval":
                                                            [math.nan, math.nan], "width": math.nan,
                                                            "reason": "fewer than 3 Γ measured"}
        ball = _ball([row["gamma"] for row in rows], e, m) if rows else []
        # the well's depth: the lowest mean P over the highest on [4.0, 5.2], the layer's and the ball's at the same Γ
        inside = [(row, b) for row, b in zip(rows, ball) if 4.0 - 1e-9 <= row["gamma"] <= 5.2 + 1e-9]
        depth = {"layer": min(r["power_W"] for r, _ in inside) / max(r["power_W"] for r, _ in inside),
                 "ball": min(b["power_W"] for _, b in inside) / max(b["power_W"] for _, b in inside),
                 "gammas": [r["gamma"] for r, _ in inside]} if len(inside) >= 2 else {}
        res[f"e={e:g}"] = {"grid": rows, "energy_well": well, "temperature_well": twell, "well_depth": depth,
                           "f2_onset": onset, "ball": ball}
    # E₀ against e at one Γ
    es = {}
    for r in _runs(store, group=("fine", "coarse", "escan"), start=START):
        if abs(r["gamma"] - E_SCAN_GAMMA) < 1e-9:
            es.setdefault(r["e"], []).append(float(np.mean(_window(r, "temperature_J"))))
    if es:
        m = store["runs"][0]["spec"]["mass_kg"]
        ball = {e: _ball([E_SCAN_GAMMA], e, m)[0]["temperature_J"] for e in es}
        rows = [{"e": e, "runs": len(v), "temperature_J": float(np.mean(v)),
                 "temperature_J_sd": float(np.std(v, ddof=1)) if len(v) > 1 else math.nan,
                 "ball_temperature_J": ball[e]} for e, v in sorted(es.items())]
        x = np.log([1.0 / (1.0 - r["e"] ** 2) for r in rows])
        y = np.log([r["temperature_J"] for r in rows])
        slope = float(np.polyfit(x, y, 1)[0]) if len(rows) >= 2 else math.nan
        xb = np.log([r["ball_temperature_J"] for r in rows])
        res["e_scan"] = {"gamma": E_SCAN_GAMMA, "rows": rows, "log_slope_vs_1_over_1_minus_e2": slope,
                         "ball_log_slope": float(np.polyfit(x, xb, 1)[0]) if len(rows) >= 2 else math.nan}
    # Yang & Candela: the centre-of-mass rise against v₀ and N
    yc = [r for r in _runs(store, group=("yc",), start="cold") if math.isfinite(r.get("com_rise_m", math.nan))]
    if yc:
        rows = []
        for r in yc:
            f = r.get("frequency_hz", FREQUENCY_HZ)
            v0 = r["gamma"] * G / (2 * math.pi * f)
            rows.append({"id": r["id"], "v0_m_s": v0, "n_grains": r["n_grains"], "rise_m": r["com_rise_m"],
                         "seed": r["seed"], "frequency_hz": f})
        res["yang_candela"] = {"rows": rows, **_yc_fit(rows, rng)}
    return res


def _yc_fit(rows, rng) -> dict:
    """log rise = c + α log v₀ − β log N, least squares; intervals by resampling the runs."""
    from dynsys.layer import observables as ob

    def fit(rr):
        X = np.array([[1.0, math.log(r["v0_m_s"]), -math.log(r["n_grains"])] for r in rr])
        y = np.array([math.log(r["rise_m"]) for r in rr])
        if np.linalg.matrix_rank(X) < 3 or np.any(~np.isfinite(y)):
            return math.nan, math.nan
        c, a, b = np.linalg.lstsq(X, y, rcond=None)[0]
        return float(a), float(b)

    ok = [r for r in rows if r["rise_m"] > 0]
    a, b = fit(ok)
    boot = [fit([ok[j] for j in rng.integers(0, len(ok), len(ok))]) for _ in range(2000)]
    return {"alpha": a, "beta": b, "alpha_ci": ob.bootstrap_ci([x[0] for x in boot]),
            "beta_ci": ob.bootstrap_ci([x[1] for x in boot]), "runs_used": len(ok),
            "method": "least squares of log rise on log v0 and log N; bootstrap over the runs"}


def _fmt(x, p=3):
    return "—" if x is None or not np.isfinite(x) else f"{x:.{p}g}"


def markdown(store, res) -> str:
    lines = [f"*Generated by `python studies/layer_3d.py analyse` from {res['runs']} of {res['runs_planned']} "
             f"planned runs ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}); "
             f"{len(res['not_stationary'])} runs flagged not stationary (left out), {len(res['failed'])} failed.*"
             + (f" Stationarity judged again on the stored windows with the current test: "
                + "; ".join(f"{k} {'stationary' if v['stationary'] else 'not stationary'} (the driver said "
                            f"{'stationary' if v['driver'] else 'not'}{': ' + v['reason'] if v['reason'] else ''})"
                            for k, v in res["verdicts_changed"].items()) + "."
                if res.get("verdicts_changed") else ""), ""]
    for e in (0.8, 0.95):
        d = res.get(f"e={e:g}")
        if not d or not d["grid"]:
            continue
        lines += [f"**e = {e:g}** (grains and plate; hot starts; mean over the stationary runs, the bootstrap 95 % "
                  "interval over runs and periods; ball: `dynsys.energy_report` with the layer's grain mass)", "",
                  "| Γ | runs (seeds) | P (W/grain) | 95 % CI | E₀ local (J) | E₀ global-COM (J) | f/2: log₁₀(order/floor) "
                  "| kurtosis v_z | P ball (W) | E₀ ball (J) |", "|" + "---|" * 10]
        for row, b in zip(d["grid"], d["ball"]):
            ci = row["power_W_ci"]
            f2 = ", ".join(f"{x:.1f}" for x in row["f2_log10_ratio"])
            lines.append(f"| {row['gamma']:g} | {row['runs']} ({','.join(map(str, row['seeds']))}) | "
                         f"{_fmt(row['power_W'], 4)} | [{_fmt(ci[0])}, {_fmt(ci[1])}] | {_fmt(row['temperature_J'])} | "
                         f"{_fmt(row['temperature_com_J'])} | {f2} | {_fmt(row['kurtosis_z'])} | "
                         f"{_fmt(b['power_W'])} | {_fmt(b['temperature_J'])} |")
        w, o = d["energy_well"], d["f2_onset"]
        tw, dp = d.get("temperature_well", {"gamma": math.nan, "confidence_interval": [math.nan] * 2}), d.get("well_depth")
        lines += ["", f"* energy well (quadratic vertex near the grid minimum, bootstrap over runs and periods): "
                  f"Γ = {_fmt(w['gamma'], 4)}, 95 % CI [{_fmt(w['confidence_interval'][0], 4)}, "
                  f"{_fmt(w['confidence_interval'][1], 4)}] (width {_fmt(w['width'], 2)})"
                  + (f"; {w['reason']}" if w.get("reason") else "") + f"; Γ used {w.get('gammas_used')}; "
                  f"{w.get('outside', 0)} of {w.get('draws', 0)} resamples beyond them or without a minimum; the ball's "
                  f"well {res['ball_well_gamma']:.4f}",
                  f"* temperature well (the same fit on the local E₀ per period): Γ = {_fmt(tw['gamma'], 4)}, 95 % CI "
                  f"[{_fmt(tw['confidence_interval'][0], 4)}, {_fmt(tw['confidence_interval'][1], 4)}]"
                  + (f"; {tw['reason']}" if tw.get("reason") else ""),
                  (f"* the well's depth (lowest over highest mean P at the Γ measured in [4.0, 5.2], {len(dp['gammas'])} Γ): "
                   f"layer {_fmt(dp['layer'])}, single ball at the same Γ {_fmt(dp['ball'])}" if dp else
                   "* the well's depth: fewer than 2 Γ measured"),
                  f"* f/2 onset (the mean log₁₀(order/floor) over runs crossing 1, i.e. 10 × the floor): Γ = "
                  f"{_fmt(o['gamma'], 4)}, 95 % CI [{_fmt(o['confidence_interval'][0], 4)}, "
                  f"{_fmt(o['confidence_interval'][1], 4)}]" + (f" ({o['reason']})" if "reason" in o else "")
                  + f"; the ball's flip {res['ball_flip_gamma']:.4f}", ""]
    if "e_scan" in res:
        es = res["e_scan"]
        lines += [f"**E₀ against e at Γ = {es['gamma']:g}**: " + "; ".join(
            f"e = {r['e']:g}: {_fmt(r['temperature_J'])} J ({r['runs']} runs; ball {_fmt(r['ball_temperature_J'])})"
            for r in es["rows"]) + f".  Log-log slope against 1/(1 − e²): layer {_fmt(es['log_slope_vs_1_over_1_minus_e2'])}, "
                  f"the paper's closure {_fmt(es['ball_log_slope'])}.", ""]
    if "yang_candela" in res:
        y = res["yang_candela"]
        lines += [f"**Centre-of-mass rise at Γ = {YC_GAMMA:g}** ({y['runs_used']} cold runs): rise ∝ v₀^α / N^β with "
                  f"α = {_fmt(y['alpha'])} [{_fmt(y['alpha_ci'][0])}, {_fmt(y['alpha_ci'][1])}], "
                  f"β = {_fmt(y['beta'])} [{_fmt(y['beta_ci'][0])}, {_fmt(y['beta_ci'][1])}] (Yang & Candela: "
                  "α = 1.0 ± 0.2, β = 0.5 ± 0.1).", ""]
    return "\n".join(lines) + "\n"


def figures(store, res):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dynsys.explore.plot import save_figure

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for e, mk in ((0.8, "o"), (0.95, "s")):
        d = res.get(f"e={e:g}")
        if not d or not d["grid"]:
            continue
        g = [r["gamma"] for r in d["grid"]]
        p = np.array([r["power_W"] for r in d["grid"]])
        ci = np.array([r["power_W_ci"] for r in d["grid"]])
        axes[0].errorbar(g, p, yerr=[p - ci[:, 0], ci[:, 1] - p], fmt=mk + "-", capsize=2,
                         label=f"3-D layer, e = {e:g} (LAMMPS, 95 % CI)")
        axes[0].plot(g, [b["power_W"] for b in d["ball"]], "k--" if e == 0.8 else "k:", lw=1,
                     label=f"single inelastic ball (e = {e:g} grains)")
        for r in d["grid"]:
            axes[1].plot([r["gamma"]] * len(r["f2_log10_ratio"]), r["f2_log10_ratio"], mk, color="C0" if e == 0.8 else "C1",
                         ms=4)
        w = d["energy_well"]
        if np.isfinite(w["gamma"]):
            axes[0].axvspan(*w["confidence_interval"], color="C0" if e == 0.8 else "C1", alpha=0.15)
    for ax in axes:
        ax.axvline(res["ball_well_gamma"], color="gray", ls=":", label="ball's well 4.6033")
        ax.axvline(res["ball_flip_gamma"], color="gray", ls="-.", label="ball's flip 3.7242")
        ax.set_xlabel("Γ")
    axes[1].axhline(1.0, color="k", lw=0.8, label="10 × the noise floor")
    axes[0].set_ylabel("P per grain (W)")
    axes[1].set_ylabel("log₁₀ (f/2 order / noise floor), per run")
    axes[0].legend(fontsize=7)
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, os.path.join(ROOT, "docs", "figures", "layer_3d_power_f2.png"))


def cmd_analyse(a):
    store = load()
    res = analyse(store)
    with _store_lock():
        store = load()
        store["analysis"] = res
        save(store)
    text = markdown(store, res)
    doc = os.path.join(ROOT, "docs", "layer-3d.md")
    with open(doc, encoding="utf-8") as f:
        t = f.read()
    if BEGIN in t and END in t:
        i, j = t.index(BEGIN) + len(BEGIN), t.index(END)
        atomic_write_text(doc, t[:i] + "\n" + text + t[j:])
    figures(store, res)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
