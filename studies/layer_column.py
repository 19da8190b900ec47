"""The 1-D column's findings restated with their starts, seeds and uncertainty (issue 29), and set beside
the literature (Clément et al. 1993; Luding et al. 1994).

Run:  python studies/layer_column.py [--quick] [--workers N]

Writes studies/layer_column.json (every number) and the block between the markers of docs/layer.md.

Parts (the column of ``dynsys.layer.simulate``: point grains, TC contact time 10 µs, 20 Hz; temperatures
about the local mean velocity, ``dynsys.layer.observables``):

A. **Cold against warm starts at each Γ** on the paper's plate (r = 0): N ∈ {10, 100}, e ∈ {0.9, 0.95},
   a near-compact start (gap 10 µm, 5 mm/s) and a hot one (gap 0.1 mm, 0.2 m/s), 4 seeds each; every run
   classified condensed / cooling / warm, with its stationarity verdict.
B. **The f/2 test on warm columns** over Γ 4.2–5.0 (step 0.1): the spectral order parameter of the
   centre-of-mass height with its noise floor, hot starts, r = 0 and r = e, N = 10 and 100, 3 seeds.
C. **Free cooling with honest uncertainty**: Haff's exponent α and the constant γ of Eq. (7) from
   ensembles of periodic rings (N = 100, 40 seeds), over three fit windows and two methods, with
   bootstrap intervals over the seeds; the local and the global temperature.
D. **Against the literature**: the condensed → fluidized crossover against Γ, N and e (the column's
   temperature in units of the plate's ½(Aω)², its crossing of 0.05, against N(1 − e)); the
   centre-of-mass rise in the fluidized regime against the plate velocity v₀ = Aω (at fixed Γ, by
   changing f) and N, fitted with bootstrap intervals.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)

import dynsys  # noqa: E402
from dynsys._io import atomic_write_text  # noqa: E402
from dynsys.explore.sweeps import map_tasks  # noqa: E402
from dynsys.layer import ColumnConfig, ColumnStart, run_column  # noqa: E402
from dynsys.layer import observables as ob  # noqa: E402

DOC = os.path.join(ROOT, "docs", "layer.md")
BEGIN, END = "<!-- layer-column:begin -->", "<!-- layer-column:end -->"
COLD_T = 1e-20  # (g/ω)²: below it a column is condensed (rounding leaves ~1e-28)
STARTS = {"cold": {"lam": 1e-5, "spread": 0.005}, "hot": {"lam": 1e-4, "spread": 0.2}}


def _run(kw):
    """One column run (module level: it pickles) reduced to the numbers the parts need."""
    kw = dict(kw)
    res = dynsys.layer.simulate(kw.pop("gamma"), **kw)
    f2 = res.f2()
    st = res.stationarity()
    T = res.temperature
    q = T.size // 4
    trend = float(np.mean(T[-q:]) / np.mean(T[:q])) if q and np.mean(T[:q]) > 0 else math.nan
    d = res.drive
    return {"status": res.status.value, "T": res.temperature_mean(), "T_com": res.temperature_com_mean(),
            "T_J": res.temperature_J(), "P_W": res.power_input_W(), "trend": trend, "f2_order": f2.order,
            "f2_floor": f2.floor, "f2_state": f2.state, "stationary": st.stationary, "reason": st.reason,
            "com_height": float(np.mean(res.com_height)), "length_scale_m": d.length_scale_m,
            "velocity_scale_m_s": d.velocity_scale_m_s, "kurtosis": res.kurtosis()}


def classify(r) -> str:
    if r["status"] != "completed":
        return r["status"]
    if not r["T"] > COLD_T:
        return "condensed"
    if np.isfinite(r["trend"]) and r["trend"] < 0.5:
        return "cooling"
    return "warm"


# -- A: cold against warm starts --------------------------------------------------------------------


def part_a(q, workers):
    gam = [1.5, 2.5, 3.5, 4.2, 4.4, 4.6, 4.8, 5.0, 5.5, 6.5, 7.5] if not q else [2.5, 4.6, 6.5]
    ns, es, seeds = ((10, 100), (0.9, 0.95), range(4)) if not q else ((10,), (0.9,), range(2))
    args, keys = [], []
    for g in gam:
        for n in ns:
            for e in es:
                for start, skw in STARTS.items():
                    for s in seeds:
                        args.append({"gamma": g, "n_grains": n, "e": e, "restitution": 0.0, "seed": s, "cycles": 60,
                                     "transient_cycles": 60, "lam": skw["lam"], "spread": skw["spread"]})
                        keys.append((g, n, e, start, s))
    out = map_tasks(_run, [(k,) for k in args], workers=workers, progress=True, desc="A: cold and warm starts", unit="run")
    rows = []
    for (g, n, e, start, s), r in zip(keys, out):
        rows.append({"gamma": g, "n": n, "e": e, "start": start, "seed": s, "state": classify(r),
                     "stationary": r["stationary"], "T_J": r["T_J"], "P_W": r["P_W"]})
    return rows


# -- B: the f/2 test on warm columns ---------------------------------------------------------------


def part_b(q, workers):
    gam = np.round(np.arange(4.2, 5.01, 0.1), 2) if not q else [4.2, 4.6, 5.0]
    args, keys = [], []
    for r_ in ("0", "e"):
        for n in ((10, 100) if not q else (10,)):
            for g in gam:
                for s in range(3 if not q else 1):
                    args.append({"gamma": float(g), "n_grains": n, "e": 0.9, "restitution": 0.0 if r_ == "0" else 0.9,
                                 "seed": s, "cycles": 64, "transient_cycles": 60, "lam": 1e-4, "spread": 0.2})
                    keys.append((r_, n, float(g), s))
    out = map_tasks(_run, [(k,) for k in args], workers=workers, progress=True, desc="B: f/2 on warm columns", unit="run")
    return [{"plate": r_, "n": n, "gamma": g, "seed": s, "state": classify(r), "f2_order": r["f2_order"],
             "f2_floor": r["f2_floor"], "f2_state": r["f2_state"], "stationary": r["stationary"]}
            for (r_, n, g, s), r in zip(keys, out)]


# -- C: free cooling --------------------------------------------------------------------------------


def _ring(n, e, cycles, samples, seed):
    cfg = ColumnConfig(n_grains=n, e=e, plate="none", length=float(n), cycles=cycles, samples_per_cycle=samples,
                       contact_time=1e-7)
    res = run_column(cfg, ColumnStart(spread=1.0, seed=seed))
    return res.sample_time, res.temperature, res.temperature_com


def _haff(t, T, lo, hi):
    from scipy.optimize import curve_fit

    sel = (t >= lo) & (t <= hi) & (T > 0)

    def model(t_, a, b, alpha):
        return a - alpha * np.log1p(t_ / b)

    p, _ = curve_fit(model, t[sel], np.log(T[sel]), p0=(math.log(T[sel][0]), max(lo, 1.0), 2.0),
                     bounds=([-50.0, 1e-3, 0.1], [50.0, 1e7, 6.0]), maxfev=20000)
    return float(p[2]), float(p[1]), math.exp(p[0])


def _slope(t, T, lo, hi):
    """The local exponent −d ln T / d ln(t) at late times (method 2: no t₀ fitted), by least squares."""
    sel = (t >= lo) & (t <= hi) & (T > 0)
    return float(-np.polyfit(np.log(t[sel]), np.log(T[sel]), 1)[0])


def part_c(q, workers):
    seeds = 40 if not q else 8
    windows = ((1.0, 10.0), (3.0, 30.0), (5.0, 40.0))
    out = []
    rng = np.random.default_rng(0)
    for e in (0.99, 0.95, 0.9):
        t0g = math.sqrt(math.pi) / (1.0 - e * e)  # Haff's t₀ for Gaussian velocities at unit density
        cycles = int(math.ceil(40.0 * t0g / (2.0 * math.pi)))
        runs = map_tasks(_ring, [(100, e, cycles, 4, s) for s in range(seeds)], workers=workers, progress=True,
                         desc=f"C: free cooling e={e}", unit="run")
        t = runs[0][0]
        for form, k in (("local", 1), ("global", 2)):
            Ts = np.array([r[k] for r in runs])
            row = {"e": e, "form": form, "seeds": seeds, "t0_gauss": t0g, "fits": []}
            for lo, hi in windows:
                def fit(idx):
                    T = Ts[idx].mean(axis=0)
                    a, t0f, T0 = _haff(t, T, lo * t0g, hi * t0g)
                    gam = 1.0 / ((1.0 - e * e) * math.sqrt(2.0 * T0) * t0f)
                    return a, t0f, gam, _slope(t, T, 0.5 * hi * t0g, hi * t0g)

                a, t0f, gam, sl = fit(np.arange(seeds))
                boot = [fit(rng.integers(0, seeds, seeds)) for _ in range(100 if not q else 20)]
                row["fits"].append({"window_t0": [lo, hi], "alpha": a, "alpha_ci": ob.bootstrap_ci([b[0] for b in boot]),
                                    "t0": t0f, "gamma": gam, "gamma_ci": ob.bootstrap_ci([b[2] for b in boot]),
                                    "late_slope": sl, "late_slope_ci": ob.bootstrap_ci([b[3] for b in boot])})
            al = [f["alpha"] for f in row["fits"]] + [f["late_slope"] for f in row["fits"]]
            row["alpha_spread"] = [float(min(al)), float(max(al))]
            gs = [f["gamma"] for f in row["fits"]]
            row["gamma_spread"] = [float(min(gs)), float(max(gs))]
            out.append(row)
    return out


# -- D: against the literature ----------------------------------------------------------------------


def part_d(q, workers):
    # D1: the crossover against Γ, N and e (r = e: a plate of the beads' material)
    gam = [1.2, 1.6, 2.0, 2.5, 3.0, 4.0, 5.0, 6.5, 8.0] if not q else [1.5, 3.0, 6.0]
    ns = (5, 10, 20, 40) if not q else (5, 20)
    es = (0.7, 0.8, 0.9, 0.95) if not q else (0.8, 0.95)
    args, keys = [], []
    for g in gam:
        for n in ns:
            for e in es:
                for s in range(3 if not q else 1):
                    args.append({"gamma": g, "n_grains": n, "e": e, "restitution": e, "seed": s, "cycles": 60,
                                 "transient_cycles": 60, "lam": 1e-4, "spread": 0.05})
                    keys.append((g, n, e, s))
    out = map_tasks(_run, [(k,) for k in args], workers=workers, progress=True, desc="D1: crossover", unit="run")
    cross = {}
    for (g, n, e, s), r in zip(keys, out):
        theta = 2.0 * r["T"] / g**2  # ½(Aω)² = Γ²/2 (g/ω)²
        cross.setdefault((n, e), {}).setdefault(g, []).append(theta)
    crossover = []
    for (n, e), by_g in sorted(cross.items()):
        pts = {g: [math.log10(max(x, 1e-30)) for x in v] for g, v in by_g.items()}
        o = ob.onset_fit(pts, threshold=math.log10(0.05), draws=300)
        crossover.append({"n": n, "e": e, "n_1_minus_e": n * (1 - e), "gamma_c": o["gamma"],
                          "ci": o["confidence_interval"],
                          "theta": {str(g): float(np.mean(v)) for g, v in sorted(by_g.items())}})
    # D2: the centre-of-mass rise in the fluidized regime against v₀ (f at fixed Γ) and N
    G = 8.0
    fs = (10.0, 20.0, 40.0)
    ns2 = (5, 10, 20, 40) if not q else (5, 20)
    args, keys = [], []
    for f in fs:
        for n in ns2:
            for s in range(3 if not q else 1):
                args.append({"gamma": G, "n_grains": n, "e": 0.9, "restitution": 0.9, "seed": s, "cycles": 60,
                             "transient_cycles": 60, "lam": 1e-4, "spread": 0.05, "frequency_hz": f})
                keys.append((f, n, s))
    out = map_tasks(_run, [(k,) for k in args], workers=workers, progress=True, desc="D2: rise against v0 and N", unit="run")
    rows = []
    for (f, n, s), r in zip(keys, out):
        v0 = G * r["velocity_scale_m_s"]  # Aω = Γ g/ω
        rows.append({"f": f, "n": n, "seed": s, "v0_m_s": v0, "rise_m": r["com_height"] * r["length_scale_m"]})
    rng = np.random.default_rng(1)

    def fit(rr):
        X = np.array([[1.0, math.log(r["v0_m_s"]), -math.log(r["n"])] for r in rr])
        y = np.array([math.log(r["rise_m"]) for r in rr])
        c, a, b = np.linalg.lstsq(X, y, rcond=None)[0]
        return float(a), float(b)

    ok = [r for r in rows if r["rise_m"] > 0]
    a, b = fit(ok)
    boot = [fit([ok[j] for j in rng.integers(0, len(ok), len(ok))]) for _ in range(1000)]
    scaling = {"gamma": G, "e": 0.9, "restitution": 0.9, "alpha": a, "alpha_ci": ob.bootstrap_ci([x[0] for x in boot]),
               "beta": b, "beta_ci": ob.bootstrap_ci([x[1] for x in boot]), "rows": rows}
    return {"crossover": crossover, "scaling": scaling}


# -- the report -------------------------------------------------------------------------------------


def _f(x, p=3):
    return "—" if x is None or not np.isfinite(x) else f"{x:.{p}g}"


def report(res) -> str:
    L = [f"*Generated by `python studies/layer_column.py` in {res['elapsed_s']:.0f} s (load average "
         f"{res['load'][0]:.1f} → {res['load'][1]:.1f} on the shared 2-core machine).*", ""]
    # A
    a = res["A"]
    L += ["**A. Cold and warm starts on the paper's plate (r = 0)**: per (Γ, N, e) the runs that end warm, "
          "cooling or condensed, of 4 seeds each start (near-compact: gap 10 µm, 5 mm/s; hot: gap 0.1 mm, 0.2 m/s; "
          "60 transient + 60 recorded cycles; in brackets the warm runs whose window is stationary).", "",
          "| Γ | N | e | near-compact start: warm / cooling / condensed | hot start: warm / cooling / condensed |",
          "|---|---|---|---|---|"]
    keys = sorted({(r["gamma"], r["n"], r["e"]) for r in a})
    for g, n, e in keys:
        cells = []
        for start in ("cold", "hot"):
            rs = [r for r in a if (r["gamma"], r["n"], r["e"], r["start"]) == (g, n, e, start)]
            w = [r for r in rs if r["state"] == "warm"]
            cells.append(f"{len(w)} ({sum(r['stationary'] for r in w)}) / {sum(r['state'] == 'cooling' for r in rs)} / "
                         f"{sum(r['state'] == 'condensed' for r in rs)}")
        L.append(f"| {g:g} | {n} | {e:g} | {cells[0]} | {cells[1]} |")
    # B
    b = res["B"]
    L += ["", "**B. The f/2 test on warm columns** (hot starts, e = 0.9; the spectral order parameter of the centre-of-"
          "mass height over 64 cycles, log₁₀(order/floor) per seed; ≥ 1 is an f/2 state, ≤ 0.48 none; "
          "c = condensed, w = warm):", "",
          "| plate | N | " + " | ".join(f"Γ={g:g}" for g in sorted({r["gamma"] for r in b})) + " |",
          "|---|---|" + "---|" * len({r["gamma"] for r in b})]
    for plate in ("0", "e"):
        for n in sorted({r["n"] for r in b}):
            cells = []
            for g in sorted({r["gamma"] for r in b}):
                rs = [r for r in b if (r["plate"], r["n"], r["gamma"]) == (plate, n, g)]
                cells.append(", ".join(
                    (f"{math.log10(r['f2_order'] / r['f2_floor']):.1f}" if r["f2_order"] > 0 and r["f2_floor"] > 0
                     else "—") + ("w" if r["state"] == "warm" else "c" if r["state"] == "condensed" else "~")
                    for r in rs))
            L.append(f"| r = {'0' if plate == '0' else 'e = 0.9'} | {n} | " + " | ".join(cells) + " |")
    # C
    L += ["", "**C. Free cooling** (periodic rings, N = 100, unit mean free gap, 40 seeds; T = T₀(1 + t/t₀)^−α fitted "
          "on three windows; the late slope −d ln T/d ln t over the second half of each window as a second method; "
          "95 % bootstrap intervals over the seeds):", "",
          "| e | temperature | window (t₀) | α | 95 % CI | late slope | γ of Eq. (7) | 95 % CI |", "|---|---|---|---|---|---|---|---|"]
    for row in res["C"]:
        for f in row["fits"]:
            L.append(f"| {row['e']:g} | {row['form']} | {f['window_t0'][0]:g}–{f['window_t0'][1]:g} | {f['alpha']:.3f} | "
                     f"[{_f(f['alpha_ci'][0], 4)}, {_f(f['alpha_ci'][1], 4)}] | {f['late_slope']:.3f} | "
                     f"{f['gamma']:.3f} | [{_f(f['gamma_ci'][0])}, {_f(f['gamma_ci'][1])}] |")
    L += ["", "Spread over windows and methods (the systematic uncertainty): " + "; ".join(
        f"e = {r['e']:g} ({r['form']}): α ∈ [{r['alpha_spread'][0]:.3f}, {r['alpha_spread'][1]:.3f}], "
        f"γ ∈ [{r['gamma_spread'][0]:.3f}, {r['gamma_spread'][1]:.3f}]" for r in res["C"]) + "."]
    # D
    d = res["D"]
    L += ["", "**D. Against the literature.** Crossover (r = e): Γ_c where the column's temperature reaches 5 % of the "
          "plate's ½(Aω)² (mean of 3 seeds, bootstrap 95 % interval), against N(1 − e):", "",
          "| N | e | N(1 − e) | Γ_c | 95 % CI |", "|---|---|---|---|---|"]
    for c in sorted(d["crossover"], key=lambda c: c["n_1_minus_e"]):
        L.append(f"| {c['n']} | {c['e']:g} | {c['n_1_minus_e']:.2f} | {_f(c['gamma_c'], 3)} | "
                 f"[{_f(c['ci'][0])}, {_f(c['ci'][1])}] |")
    s = d["scaling"]
    L += ["", f"Centre-of-mass rise in the fluidized regime (Γ = {s['gamma']:g}, e = r = {s['e']:g}, f = 10, 20, 40 Hz, "
          f"N = 5–40, 3 seeds): rise ∝ v₀^α / N^β with **α = {s['alpha']:.3f}** [{_f(s['alpha_ci'][0], 4)}, "
          f"{_f(s['alpha_ci'][1], 4)}], **β = {s['beta']:.3f}** [{_f(s['beta_ci'][0], 4)}, {_f(s['beta_ci'][1], 4)}]."]
    return "\n".join(L) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--parts", default="ABCD")
    a = ap.parse_args(argv)
    t0 = time.time()
    load0 = os.getloadavg()[0]
    dynsys.layer.compile_column()
    path = os.path.join(HERE, "layer_column" + ("_quick" if a.quick else "") + ".json")
    res = {}
    if os.path.exists(path):
        with open(path, encoding="utf-8") as f:
            res = json.load(f)
    for part, fn in (("A", part_a), ("B", part_b), ("C", part_c), ("D", part_d)):
        if part in a.parts:
            res[part] = fn(a.quick, a.workers)
            res["elapsed_s"] = time.time() - t0
            res["load"] = [load0, os.getloadavg()[0]]
            atomic_write_text(path, json.dumps(res, indent=1, default=float))
    res["elapsed_s"] = time.time() - t0
    res["load"] = [load0, os.getloadavg()[0]]
    atomic_write_text(path, json.dumps(res, indent=1, default=float))
    if all(k in res for k in "ABCD"):
        text = report(res)
        if not a.quick:
            with open(DOC, encoding="utf-8") as f:
                doc = f.read()
            if BEGIN in doc:
                i, j = doc.index(BEGIN) + len(BEGIN), doc.index(END)
                atomic_write_text(DOC, doc[:i] + "\n" + text + doc[j:])
        print(text)


if __name__ == "__main__":
    main()
