"""Work-precision study: what accuracy of the impact phases costs in time.

Every method runs the same orbits in the same process and is compared, impact
by impact, with the mpmath reference of ``tests/_reference.py`` (50 digits,
no shared numerical code with dynsys).  Methods:

* heyoka (:class:`dynsys.engines.heyoka.HeyokaEngine`) at ``tol`` 1e-4 … 1e-16, the default
  (2.2e-16) and ``high_accuracy=True`` (via :class:`dynsys.EngineOptions`);
* the closed-form engine (:class:`dynsys.engines.kernel.KernelEngine`);
* scipy ``solve_ivp`` (RK45, DOP853, Radau, LSODA) at ``rtol`` 1e-3 … 1e-12
  (``atol = rtol``), written here as a faithful baseline: the same gap
  formulation ``h' = w, w' = Γ sin τ - 1`` in the factored form of
  :func:`dynsys.model.hybrid.excess_acceleration`, one ``solve_ivp`` call per flight
  with a terminal, downward impact event ``h = 0`` that is masked (constant 1)
  until the take-off window ends, exactly as the heyoka engine masks it by
  mode; the same impact law (:data:`dynsys.step.impact.INELASTIC`); the time reduced
  mod 2π at every departure; sticking handled by jumping to the next take-off
  instant (:func:`dynsys.model.hybrid.next_takeoff_split`; heyoka finds it by an event,
  which costs it one cheap step).

Error measure: for each Γ in :data:`GAMMAS` (stable orbits, so the error is
the integration error, not a chaotic amplification of it), the largest
``|t_engine - t_reference|`` (rad) over the first :data:`N_ERR` impacts from
rest at phase 0 (transient included).  Derived quantity: the phase of the
flight-locked period-n orbit after :data:`N_FIXED` impacts, against its closed
form ``arccos(nπ/Γ)`` (docs/model.md).  Cost: wall time per impact, measured
on a separate longer run for the fast engines (heyoka, closed form) and on the
error runs themselves for scipy.  heyoka compile time (one integrator per
(tol, high_accuracy) per process) is measured separately and excluded.

Run: ``python studies/work_precision.py`` (~2 min on a quiet machine; ``--replot``
redraws the figures from the JSON of the last run).  Writes
``docs/figures/work_precision.png``, ``docs/figures/work_precision_gamma.png``,
``studies/work_precision.json`` and prints the tables used in docs/accuracy.md.
"""

from __future__ import annotations

import json
import math
import os
import platform
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tests"))

import mpmath as mp  # noqa: E402

import dynsys  # noqa: E402
from dynsys import EngineOptions  # noqa: E402
from dynsys.engines.kernel import KernelEngine as ClosedFormEngine  # noqa: E402
from dynsys.engines.heyoka import DEFAULT_TOL, HeyokaEngine  # noqa: E402
from dynsys.engines.baseline import ScipyFailure, scipy_impacts  # noqa: E402

from _reference import reference_run  # noqa: E402

GAMMAS = (1.5, 2.5, 3.5, 5.0, 6.45)
"""Γ of the error runs: Case I (1.5, 2.5), the flight-locked period-1 orbit
(3.5), Case III (5.0) and the flight-locked period-2 orbit (6.45); all attracting."""

GAMMAS_SCALING = (2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 100.0)
"""Γ of the Γ-dependence table (default engine settings)."""

N_ERR = 20
"""Impacts per Γ compared with the reference."""

N_TIME_FAST = 3000
"""Impacts per Γ of the timing runs of the fast engines."""

TIME_REPEATS = 3
"""Timing runs of the fast engines are repeated; the minimum is reported."""

N_ERR_SCIPY = N_ERR
"""Impacts per Γ compared with the reference for scipy (the same number)."""

N_FIXED = 300
"""Impacts before reading the flight-locked orbit's phase (|λ| ≤ 0.55: converged to far below 1e-16)."""

N_FIXED_SCIPY = 80
"""The same for scipy (0.55**80 = 2e-21: still converged far below any error measured)."""

SCIPY_FIXED_MAX_US = 30_000.0
"""scipy settings slower than this per impact skip the fixed-point run (time budget); reported as None."""

FIXED_CASES = ((3.5, 1), (6.45, 2))
"""(Γ, n) of the flight-locked orbits used for the derived quantity."""

HEYOKA_TOLS = (1e-4, 1e-6, 1e-8, 1e-10, 1e-12, 1e-14, 1e-16, DEFAULT_TOL)
SCIPY_METHODS = ("RK45", "DOP853", "Radau", "LSODA")
SCIPY_RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12)
TARGETS = (1e-6, 1e-10, 1e-13)


# -----------------------------------------------------------------------------
# scipy baseline
# -----------------------------------------------------------------------------


def scipy_run(gamma: float, n_impacts: int, method: str, rtol: float, atol: float | None = None):
    """Impact (cycle, phase) arrays from the shared scipy baseline (:mod:`dynsys.engines.baseline`)."""
    return scipy_impacts(gamma, n_impacts, method=method, rtol=rtol, atol=atol)


# -----------------------------------------------------------------------------
# error against the reference
# -----------------------------------------------------------------------------


def errors(cycles, phases, ref) -> np.ndarray:
    """|engine time - reference time| per impact, rad, formed in mpmath."""
    out = []
    with mp.workdps(50):
        for c, p, r in zip(cycles, phases, ref.impacts):
            out.append(float(abs(mp.mpf(int(c)) * 2 * mp.pi + mp.mpf(float(p)) - r.time)))
    return np.array(out)


def fixed_phase_error(phase: float, gamma: float, n: int) -> float:
    """|phase - arccos(nπ/Γ)| (rad): the flight-locked orbit's closed form (docs/model.md)."""
    with mp.workdps(50):
        return float(abs(mp.mpf(phase) - mp.acos(n * mp.pi / mp.mpf(gamma))))


def local_takeoff_error(gamma: float, run_fn, ref) -> float:
    """Error of the first impact from rest (one take-off flight: no inherited error), rad."""
    c, p = run_fn(gamma, 1)
    return errors(c, p, ref)[0]


# -----------------------------------------------------------------------------
# methods
# -----------------------------------------------------------------------------


def engine_fn(eng):
    """(gamma, n) -> (cycles, phases) of a dynsys engine from rest; raises if the run fails."""

    def run(gamma, n):
        r = eng.run(gamma, n_impacts=n)
        if not r.ok:
            raise RuntimeError(r.message)
        return r.impacts.cycle, r.impacts.phase

    return run


def heyoka_fn(opts):
    return engine_fn(HeyokaEngine(opts))


def closed_form_fn():
    return engine_fn(ClosedFormEngine())


def measure(name, label, fn, refs, time_n, param, n_err=N_ERR, n_fixed=N_FIXED, fixed_max_us=math.inf):
    """One work-precision point: max error, fixed-point error, µs per impact."""
    errs = []
    t_err = 0.0
    for g in GAMMAS:
        t0 = time.perf_counter()
        c, p = fn(g, n_err)
        t_err += time.perf_counter() - t0
        errs.append(errors(c, p, refs[g]).max())
    if time_n:
        # best of TIME_REPEATS: the machine is shared, the minimum is the least disturbed
        best = math.inf
        for _ in range(TIME_REPEATS):
            t0 = time.perf_counter()
            for g in GAMMAS:
                fn(g, time_n)
            best = min(best, time.perf_counter() - t0)
        us = best / (time_n * len(GAMMAS)) * 1e6
    else:
        us = t_err / (n_err * len(GAMMAS)) * 1e6
    fixed = []
    if us <= fixed_max_us:
        for g, n in FIXED_CASES:
            c, p = fn(g, n_fixed)
            fixed.append(fixed_phase_error(float(p[-1]), g, n))
    pt = {
        "method": name,
        "label": label,
        "param": param,
        "max_error": float(max(errs)),
        "error_by_gamma": {str(g): float(e) for g, e in zip(GAMMAS, errs)},
        "fixed_point_error": float(max(fixed)) if fixed else None,
        "us_per_impact": us,
    }
    fx = f"{pt['fixed_point_error']:.2e}" if fixed else "skipped"
    print(f"  {label:34s} err {pt['max_error']:.2e}  fixed {fx}  {us:10.1f} µs/impact", flush=True)
    return pt


def cost_at(points, target):
    """Cost (µs/impact) at which the method reaches max error ``target``.

    Interpolated log-log on the measured Pareto front (points sorted by cost,
    keeping only those that improve on every cheaper one); None if never reached.
    """
    pts = sorted(points, key=lambda p: p["us_per_impact"])
    front = []
    best = math.inf
    for p in pts:
        if p["max_error"] < best:
            front.append(p)
            best = p["max_error"]
    for i, p in enumerate(front):
        if p["max_error"] <= target:
            if i == 0:
                return p["us_per_impact"], "at or below the cheapest point"
            q = front[i - 1]
            x0, x1 = math.log(q["max_error"]), math.log(p["max_error"])
            y0, y1 = math.log(q["us_per_impact"]), math.log(p["us_per_impact"])
            f = (math.log(target) - x0) / (x1 - x0)
            return math.exp(y0 + f * (y1 - y0)), "interpolated"
    return None, f"not reached (best {best:.1e})"


def main():
    t_start = time.perf_counter()
    load_start = os.getloadavg()
    out_json = os.path.join(ROOT, "studies", "work_precision.json")
    fig_dir = os.path.join(ROOT, "docs", "figures")
    os.makedirs(fig_dir, exist_ok=True)
    cache = os.path.expanduser("~/.cache/heyoka")
    cache_state = "absent"
    if os.path.isdir(cache):
        size = sum(os.path.getsize(os.path.join(cache, f)) for f in os.listdir(cache))
        cache_state = f"present ({size / 1e6:.1f} MB) - heyoka's on-disk JIT cache; left as found"
    print(f"heyoka {__import__('heyoka').__version__}, ~/.cache/heyoka: {cache_state}", flush=True)

    print("reference (mpmath, 50 digits) ...", flush=True)
    t0 = time.perf_counter()
    refs = {g: reference_run(g, N_ERR) for g in GAMMAS}
    refs_scaling = {g: reference_run(g, 1) for g in GAMMAS_SCALING}
    t_ref = time.perf_counter() - t0
    print(f"  {t_ref:.1f} s", flush=True)

    points = []
    compile_times = {}
    print("heyoka", flush=True)
    hey_opts = [EngineOptions(tol=t) for t in HEYOKA_TOLS] + [EngineOptions(high_accuracy=True)]
    for opts in hey_opts:
        c0 = dynsys.engines.heyoka.compile_count()
        t0 = time.perf_counter()
        HeyokaEngine(opts).run(2.0, n_impacts=1)
        dt = time.perf_counter() - t0
        label = f"tol={opts.tol:.1e}" + (" high_acc" if opts.high_accuracy else "")
        if opts.tol == DEFAULT_TOL:
            label += " (default)"
        compile_times[label] = {"seconds": dt, "compiled": dynsys.engines.heyoka.compile_count() - c0}
        name = "heyoka high_accuracy" if opts.high_accuracy else "heyoka"
        points.append(measure(name, "heyoka " + label, heyoka_fn(opts), refs, N_TIME_FAST,
                              {"tol": opts.tol, "high_accuracy": opts.high_accuracy}))
    print("closed form", flush=True)
    points.append(measure("closed-form", "closed-form", closed_form_fn(), refs, N_TIME_FAST // 10, {}))

    for method in SCIPY_METHODS:
        print(f"scipy {method}", flush=True)
        for rtol in SCIPY_RTOLS:
            def fn(g, n, _m=method, _r=rtol):
                return scipy_run(g, n, _m, _r)

            try:
                points.append(measure(f"scipy {method}", f"scipy {method} rtol={rtol:.0e}", fn, refs, 0,
                                      {"rtol": rtol, "atol": rtol}, n_err=N_ERR_SCIPY,
                                      n_fixed=N_FIXED_SCIPY, fixed_max_us=SCIPY_FIXED_MAX_US))
            except ScipyFailure as exc:
                print("   ", exc, flush=True)
                points.append({"method": f"scipy {method}", "label": f"scipy {method} rtol={rtol:.0e}",
                               "param": {"rtol": rtol}, "failed": str(exc)})

    # Γ dependence of the default settings: error of one take-off flight (no
    # inherited error) and of the flight-locked orbits, and cost per impact
    print("Γ dependence (first take-off flight from rest)", flush=True)
    scaling = []
    fns = {
        "heyoka default": heyoka_fn(EngineOptions()),
        "heyoka high_accuracy": heyoka_fn(EngineOptions(high_accuracy=True)),
        "closed-form": closed_form_fn(),
        "scipy DOP853 rtol=1e-12": lambda g, n: scipy_run(g, n, "DOP853", 1e-12),
    }
    for g in GAMMAS_SCALING:
        row = {"gamma": g}
        for name, fn in fns.items():
            row[name] = float(local_takeoff_error(g, fn, refs_scaling[g]))
        t0 = time.perf_counter()
        fns["heyoka default"](g, 1000)
        row["heyoka default us/impact"] = (time.perf_counter() - t0) / 1000 * 1e6
        flight = float(refs_scaling[g].impacts[0].flight_duration)
        row["flight_rad"] = flight
        print("  Γ={gamma:6.1f} flight {f:7.2f} rad: ".format(gamma=g, f=flight)
              + "  ".join(f"{k} {v:.1e}" for k, v in row.items() if k not in ("gamma", "flight_rad")), flush=True)
        scaling.append(row)

    table = {}
    methods = []
    for p in points:
        if "failed" not in p and p["method"] not in methods:
            methods.append(p["method"])
    for m in methods:
        pts = [p for p in points if p["method"] == m and "failed" not in p]
        table[m] = {f"{t:.0e}": cost_at(pts, t) for t in TARGETS}

    result = {
        "machine": platform.platform(),
        "load_average_start": load_start,
        "load_average_end": os.getloadavg(),
        "python": sys.version.split()[0],
        "heyoka_cache": cache_state,
        "gammas": GAMMAS,
        "n_err": N_ERR,
        "reference_seconds": t_ref,
        "compile_seconds": compile_times,
        "points": points,
        "cost_at_error": table,
        "gamma_dependence": scaling,
        "wall_seconds": time.perf_counter() - t_start,
    }
    with open(out_json, "w") as f:
        json.dump(result, f, indent=1)

    print("\ncost (µs/impact) at max impact-phase error (log-log interpolation on the measured Pareto front)")
    print("| method | " + " | ".join(f"error {t:.0e}" for t in TARGETS) + " |")
    print("|---|" + "---|" * len(TARGETS))
    for m, row in table.items():
        cells = []
        for t in TARGETS:
            v, how = row[f"{t:.0e}"]
            cells.append(f"{v:.3g}" if v is not None else how)
        print(f"| {m} | " + " | ".join(cells) + " |")
    print("\ncompile times:", {k: round(v["seconds"], 3) for k, v in compile_times.items()})
    plot(points, scaling, fig_dir)
    print(f"done in {time.perf_counter() - t_start:.0f} s")


def plot(points, scaling, fig_dir):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 6))
    styles = {
        "heyoka": ("C0", "o-"),
        "heyoka high_accuracy": ("C0", "*"),
        "closed-form": ("k", "D"),
        "scipy RK45": ("C1", "s-"),
        "scipy DOP853": ("C2", "^-"),
        "scipy Radau": ("C3", "v-"),
        "scipy LSODA": ("C4", "x-"),
    }
    for m, (col, st) in styles.items():
        pts = [p for p in points if p["method"] == m and "failed" not in p]
        if not pts:
            continue
        x = [p["max_error"] for p in pts]
        y = [p["us_per_impact"] for p in pts]
        ax.loglog(x, y, st, color=col, label=m, ms=8 if st == "*" else 5)
        if m == "heyoka":
            for p in pts:
                tol = p["param"]["tol"]
                if tol < 1e-12 and tol != DEFAULT_TOL:
                    continue  # 1e-14, 1e-16 sit on top of the default: label only that one
                text = "default (2.2e-16)" if tol == DEFAULT_TOL else f"tol {tol:.0e}"
                ax.annotate(text, (p["max_error"], p["us_per_impact"]), fontsize=7, rotation=45,
                            xytext=(2, 4), textcoords="offset points", color=col)
    for t in TARGETS:
        ax.axvline(t, color="0.8", lw=0.8, zorder=0)
    ax.set_xlabel("max |impact time error| vs mpmath reference (rad)")
    ax.set_ylabel("wall time per impact (µs)")
    ax.set_title(f"Work-precision, Γ ∈ {{{', '.join(str(g) for g in GAMMAS)}}}, {N_ERR} impacts each")
    ax.invert_xaxis()
    ax.legend(fontsize=8)
    ax.grid(True, which="major", alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(fig_dir, "work_precision.png"), dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4.5))
    g = [r["gamma"] for r in scaling]
    for name, st in (("heyoka default", "o-"), ("heyoka high_accuracy", "*--"), ("closed-form", "D-"),
                     ("scipy DOP853 rtol=1e-12", "^-")):
        ax.loglog(g, [max(r[name], 1e-17) for r in scaling], st, label=name)
    gg = np.array(g)
    ax.loglog(gg, 2 * DEFAULT_TOL * gg**2, "k:", label="2εΓ², ε = 2.2e-16 (guide)")
    ax.set_xlabel("Γ")
    ax.set_ylabel("error of the first take-off flight's landing (rad)")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(fig_dir, "work_precision_gamma.png"), dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    if "--replot" in sys.argv:
        # redraw the figures from the last run's JSON (no measurement)
        with open(os.path.join(ROOT, "studies", "work_precision.json")) as f:
            d = json.load(f)
        plot(d["points"], d["gamma_dependence"], os.path.join(ROOT, "docs", "figures"))
    else:
        main()
