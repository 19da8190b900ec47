"""The layer itself against the single-ball model (issue 19): a 1-D column of N grains on the plate.

    python studies/layer_vs_ball.py [--quick] [--workers W]

Writes docs/figures/layer_*.png and the findings between the markers of
docs/layer.md.  Every run goes through the public API: the column is
``dynsys.layer.simulate`` / ``dynsys.layer_sweep`` (the event-driven loop of
``dynsys.layer``, on a process pool with progress bars), the ball's numbers come
from ``dynsys.energy_report`` and its characteristic accelerations from the
closed forms ``dynsys.period_doubling_gamma(1)`` and ``dynsys.grazing_gamma(1)``.
Nothing from the paper is typed in.

Parts (resolution and why: docs/layer.md, "How the study was run"):

1. the paper's plate (grain-plate restitution r = 0): N ∈ {1, 10, 100, 1000},
   e ∈ {0.5, 0.9, 0.95}, Γ on a grid in (1, 8): P(Γ) and E₀(Γ) against the ball's;
   whether a hot start condenses, and how fast;
2. a plate of the grains' own material (r = e): the same grid (N = 1000 with one
   seed), P and E₀ with the spread of seeds; the layer's period doubling (a
   period-2 order parameter of the per-cycle plate momentum) and its energy well
   (the minimum of P) on fine Γ grids, against the ball's closed forms;
3. cooling: free cooling of a periodic column (Haff's exponent, t₀ and the
   constant γ of Eq. (7), the role of λ and of the grain diameter, when
   clustering begins), and the cooling of the driven layer between its plate
   collisions compared with Eq. (7) with the measured λ and γ;
4. E₀ against e and the measured λ (the paper's scaling E₀ ∝ λ/(1 − e²)).
"""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import dynsys  # noqa: E402
from dynsys.explore.sweeps import map_tasks  # noqa: E402
from dynsys.layer import ColumnConfig, ColumnStart, run_column  # noqa: E402

FIG = ROOT / "docs" / "figures"
DOC = ROOT / "docs" / "layer.md"
BEGIN, END = "<!-- layer-findings:begin -->", "<!-- layer-findings:end -->"

LAM = 1e-5  # m: the start gap (10 µm); forgotten within the transient (part 1 measures how fast)
SPREAD = 0.005  # m/s: random start velocities (0.064 g/ω at 20 Hz), to break the start's symmetry
PLATE = dynsys.Drive(gamma=2.0)  # f = 20 Hz, g = 9.80665 m/s²: only its scales are used here


# -----------------------------------------------------------------------------
# the ball
# -----------------------------------------------------------------------------


def _ball_task(gamma, e):
    rep = dynsys.energy_report(float(gamma), grains=dynsys.PAPER_GRAINS.replace(e=float(e)))
    return rep.power_W, rep.temperature_J, rep.signature


def ball_curves(gammas, es, workers, progress):
    args = [(g, e) for e in es for g in gammas]
    out = map_tasks(_ball_task, args, workers=workers, progress=progress, desc="ball (energy_report)", unit="Γ")
    P = np.array([o[0] for o in out]).reshape(len(es), len(gammas))
    E = np.array([o[1] for o in out]).reshape(len(es), len(gammas))
    return P[0], E  # P does not depend on e


# -----------------------------------------------------------------------------
# free cooling (part 3)
# -----------------------------------------------------------------------------


def _ring_task(n, e, cycles, samples, seed, free_gap, diameter, tc):
    cfg = ColumnConfig(n_grains=n, e=e, plate="none", length=free_gap * n, diameter=diameter, cycles=cycles,
                       samples_per_cycle=samples, contact_time=tc)
    res = run_column(cfg, ColumnStart(spread=1.0, seed=seed))
    return res.sample_time, res.temperature, res.gap_cv, res.n_collisions, res.status.value


def haff_fit(t, T, lo, hi):
    """(α, t₀, T₀) of T = T₀ (1 + t/t₀)^-α fitted on lo <= t <= hi (log T, least squares)."""
    from scipy.optimize import curve_fit

    sel = (t >= lo) & (t <= hi) & (T > 0)

    def model(t_, a, b, alpha):
        return a - alpha * np.log1p(t_ / b)

    p, c = curve_fit(model, t[sel], np.log(T[sel]), p0=(math.log(T[sel][0]), max(lo, 1.0), 2.0),
                     bounds=([-50.0, 1e-3, 0.1], [50.0, 1e7, 6.0]), maxfev=20000)
    return p[2], p[1], math.exp(p[0]), math.sqrt(c[2, 2])


def free_cooling(workers, progress, quick):
    """Haff's exponent, t₀ and γ from ensembles of small rings; λ and d; clustering in large rings."""
    out = {"ensembles": [], "lam": [], "cluster": []}
    seeds = 8 if quick else 40
    for e in (0.99, 0.95, 0.9):
        t0 = math.sqrt(math.pi) / (1.0 - e * e)  # Haff's t₀ for Gaussian velocities at unit density
        cycles = int(math.ceil(30.0 * t0 / (2.0 * math.pi)))
        args = [(100, e, cycles, 4, s, 1.0, 0.0, 1e-7) for s in range(seeds)]
        runs = map_tasks(_ring_task, args, workers=workers, progress=progress, desc=f"free cooling e={e}",
                         unit="run")
        t = runs[0][0]
        Ts = np.array([r[1] for r in runs])
        T = Ts.mean(axis=0)
        alpha, t0f, T0f, da = haff_fit(t, T, 3.0 * t0, 30.0 * t0)
        alpha_early, *_ = haff_fit(t, T, 0.0, 3.0 * t0)
        # seed-to-seed uncertainty: fits on two halves of the ensemble
        halves = [haff_fit(t, Ts[i::2].mean(axis=0), 3.0 * t0, 30.0 * t0)[0] for i in (0, 1)]
        v0 = math.sqrt(2.0 * T0f)
        gamma = 1.0 / ((1.0 - e * e) * v0 * t0f)  # λ = 1: t₀ = λ/((1 - e²) γ v₀)
        out["ensembles"].append({"e": e, "seeds": seeds, "alpha": alpha, "alpha_err": max(da, abs(halves[0] - halves[1])),
                                 "alpha_early": alpha_early, "t0": t0f, "t0_gauss": t0, "gamma": gamma,
                                 "gap_cv_max": float(np.max(np.mean([r[2] for r in runs], axis=0))),
                                 "t": t, "T": T, "T0": T0f})
    # λ and the diameter: the free gap is what sets the cooling rate (1-D hard rods = point grains)
    e = 0.99
    t0 = math.sqrt(math.pi) / (1.0 - e * e)
    cycles = int(math.ceil(30.0 * t0 / (2.0 * math.pi)))
    for free_gap, d in ((1.0, 0.0), (2.0, 0.0), (1.0, 1.0), (0.5, 3.0)):
        args = [(100, e, int(cycles * free_gap) + 1, 4, s, free_gap, d, 1e-7) for s in range(seeds // 2)]
        runs = map_tasks(_ring_task, args, workers=workers, progress=progress, desc=f"λ = {free_gap}, d = {d}",
                         unit="run")
        t = runs[0][0]
        T = np.mean([r[1] for r in runs], axis=0)
        alpha, t0f, T0f, _ = haff_fit(t, T, 3.0 * t0 * free_gap, 30.0 * t0 * free_gap)
        g = free_gap / ((1.0 - e * e) * math.sqrt(2.0 * T0f) * t0f)
        out["lam"].append({"free_gap": free_gap, "diameter": d, "alpha": alpha, "t0": t0f, "gamma": g})
    # clustering in large rings: the gaps' coefficient of variation leaves the ideal gas's 1
    n_big = 4000 if quick else 20000
    for e in (0.99, 0.95, 0.9):
        t0 = math.sqrt(math.pi) / (1.0 - e * e)
        cycles = int(math.ceil(40.0 * t0 / (2.0 * math.pi)))
        out["cluster"].append((e, t0, cycles))
    args = [(n_big, e, cycles, 16, 0, 1.0, 0.0, 1e-7) for e, t0, cycles in out["cluster"]]
    runs = map_tasks(_ring_task, args, workers=workers, progress=progress, desc=f"clustering N={n_big}", unit="run")
    clus = []
    for (e, t0, _), (t, T, cv, ncoll, st) in zip(out["cluster"], runs):
        over = np.nonzero(cv > 1.5)[0]
        t_c = float(t[over[0]]) if over.size else math.nan
        # deviation from the small rings (same e, same start distribution, no room to cluster), 10 %
        ref = next(x for x in out["ensembles"] if x["e"] == e)
        homog = np.interp(t, ref["t"], ref["T"], right=np.nan)
        dev = np.nonzero(np.abs(T / homog - 1.0) > 0.10)[0]
        t_d = float(t[dev[0]]) if dev.size else math.nan
        late = t > 0.5 * t[-1]
        slope = float(np.polyfit(np.log(t[late]), np.log(T[late]), 1)[0])
        clus.append({"e": e, "n": n_big, "t0": t0, "t_cluster": t_c, "t_deviation": t_d, "late_slope": slope,
                     "collisions_per_grain": ncoll / n_big, "status": st, "t": t, "T": T, "cv": cv})
    out["cluster"] = clus
    return out


# -----------------------------------------------------------------------------
# analysis helpers
# -----------------------------------------------------------------------------


def period2(series, block=20):
    """Period-2 order parameter of a per-cycle series: mean over blocks of |Σ(-1)^k (x_k - x̄)| / Σ|x_k - x̄|.

    1 for a clean alternation, ~ 1/√block for noise, 0 for period 1.
    """
    x = np.asarray(series, dtype=float)
    x = x[np.isfinite(x)]
    vals = []
    for a in range(0, x.size - block + 1, block):
        y = x[a:a + block] - x[a:a + block].mean()
        den = np.sum(np.abs(y))
        if den > 1e-12 * max(1.0, np.max(np.abs(x))):
            vals.append(abs(np.sum(y * (-1.0) ** np.arange(block))) / den)
        else:
            vals.append(0.0)
    return float(np.mean(vals)) if vals else math.nan


def _driven_cooling_task(gamma, n, e):
    """Phase course of T in a driven layer (r = e): Haff fit after its maximum."""
    res = dynsys.layer.simulate(gamma, n_grains=n, e=e, restitution=e, cycles=60, transient_cycles=30, lam=LAM,
                                spread=SPREAD, samples_per_cycle=64)
    return res.temperature_phase, float(np.nanmean(res.mean_gap)), res.temperature_mean(), res.collision_phase


def driven_cooling(cases, workers, progress):
    runs = map_tasks(_driven_cooling_task, cases, workers=workers, progress=progress, desc="driven cooling",
                     unit="run")
    out = []
    for (g, n, e), (tp, lam, tm, cph) in zip(cases, runs):
        b = tp.size
        phase = (np.arange(b) + 0.5) * 2.0 * math.pi / b
        k = int(np.argmax(tp))
        # decay from the maximum over the next half cycle (the layer's flight)
        idx = (k + np.arange(b // 2)) % b
        t = np.arange(b // 2) * 2.0 * math.pi / b
        T = tp[idx]
        try:
            alpha, t0f, T0f, _ = haff_fit(t, T, 0.0, t[-1])
            # Haff with the exponent 2 and λ the measured mean gap: γ from t₀
            from scipy.optimize import curve_fit

            def m2(t_, a, b_):
                return a - 2.0 * np.log1p(t_ / b_)

            p, _ = curve_fit(m2, t, np.log(T), p0=(math.log(T[0]), 1.0), bounds=([-50, 1e-4], [50, 1e6]))
            t0_2 = p[1]
            gam = lam / ((1.0 - e * e) * math.sqrt(2.0 * math.exp(p[0])) * t0_2)
        except (RuntimeError, ValueError):
            alpha, gam, t0_2 = math.nan, math.nan, math.nan
        out.append({"gamma": g, "n": n, "e": e, "lam": lam, "alpha": alpha, "gamma_haff": gam, "t0": t0_2,
                    "peak_phase": phase[k], "ratio": float(np.max(tp) / max(np.min(tp), 1e-300)), "phase": phase,
                    "T": tp, "T_mean": tm})
    return out


# -----------------------------------------------------------------------------
# figures
# -----------------------------------------------------------------------------


def _refs(ax, pd, well):
    ax.axvline(pd, color="#888888", ls="--", lw=0.8)
    ax.axvline(well, color="#cc6600", ls="-.", lw=0.8)


def fig_energy(path, title, gam, P_ball, E_ball, es, sw_list, pd, well):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.2, 7.0))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    a1.plot(gam, P_ball, "k-", lw=1.2, label="single ball (energy_report)")
    styles = {0.5: ":", 0.9: "--", 0.95: "-"}
    for j, e in enumerate(es):
        a2.plot(gam, E_ball[j], "k" + styles[e], lw=1.0, label=f"ball, paper's closure, e = {e:g}")
    colors = {1: "#7f7f7f", 10: "#1f77b4", 100: "#d62728", 1000: "#2ca02c"}
    for sw in sw_list:
        P = sw.get("power_input_W")
        E = sw.get("temperature_J")
        for jn, n in enumerate(sw.n_grains):
            for je, e in enumerate(sw.e):
                y = P[:, jn, je, :]
                err = np.nanstd(y, axis=1) if y.shape[1] > 1 else None
                a1.errorbar(sw.gamma, np.nanmean(y, axis=1), yerr=err, fmt="o", ms=2.5, color=colors[int(n)],
                            alpha=0.75, capsize=1.2, label=f"layer N = {int(n)}" if je == 0 else None)
                z = np.nanmean(E[:, jn, je, :], axis=1)
                a2.plot(sw.gamma, np.where(z > 0, z, np.nan), marker="o", ms=2.5, color=colors[int(n)], alpha=0.75,
                        ls=styles[e], lw=0.6)
    for ax in (a1, a2):
        _refs(ax, pd, well)
    a1.set_ylabel("power input P (W/grain)")
    a2.set_ylabel("temperature $E_0$ (J/grain)")
    a2.set_yscale("log")
    a2.set_xlabel(r"$\Gamma$")
    a1.set_title(title, fontsize=9)
    h, lab = a1.get_legend_handles_labels()
    seen = {}
    for hh, ll in zip(h, lab):
        seen.setdefault(ll, hh)
    a1.legend(list(seen.values()), list(seen), fontsize=7, ncol=2, frameon=False)
    a2.legend(fontsize=7, frameon=False, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=130)


def fig_pd_well(path, fine_pd, fine_well, pd, well, P_ball_pd, P_ball_well):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.2, 6.4))
    a1, a2 = fig.subplots(2, 1)
    for sw, col in fine_pd:
        order = np.array([[[[period2(sw.series["plate_momentum"][i, j, k, s]) for s in range(sw.seed.size)]
                            for k in range(sw.e.size)] for j in range(sw.n_grains.size)] for i in range(sw.gamma.size)])
        for j, n in enumerate(sw.n_grains):
            if int(n) == 1:
                continue  # drawn as the ball
            y = order[:, j, 0, :]
            a1.errorbar(sw.gamma, y.mean(axis=1), yerr=y.std(axis=1), fmt="o-", ms=3, lw=0.7, color=col[j],
                        capsize=1.5, label=f"layer N = {int(n)}, {sw.settings.get('label', '')}")
    a1.plot(P_ball_pd[0], P_ball_pd[1], "k-", lw=1.0, label="single ball (N = 1 column, r = 0)")
    a1.axvline(pd, color="#888888", ls="--", lw=0.8)
    a1.set_ylabel("period-2 order parameter\nof the plate momentum")
    a1.legend(fontsize=7, frameon=False)
    for sw, col in fine_well:
        P = sw.get("power_input_W")
        for j, n in enumerate(sw.n_grains):
            y = P[:, j, 0, :]
            a2.errorbar(sw.gamma, y.mean(axis=1), yerr=y.std(axis=1), fmt="o-", ms=3, lw=0.7, color=col[j],
                        capsize=1.5, label=f"layer N = {int(n)}, {sw.settings.get('label', '')}")
    a2.plot(P_ball_well[0], P_ball_well[1], "k-", lw=1.0, label="single ball")
    a2.axvline(well, color="#cc6600", ls="-.", lw=0.8)
    a2.set_ylabel("power input P (W/grain)")
    a2.set_xlabel(r"$\Gamma$")
    a2.legend(fontsize=7, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=130)


def fig_cooling(path, fc, dc):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.2, 8.4))
    a1, a2, a3 = fig.subplots(3, 1)
    for x in fc["ensembles"]:
        t = x["t"] / x["t0"]
        a1.loglog(1.0 + t, x["T"], "-", lw=1.0, label=f"N = 100 rings, e = {x['e']:g} ({x['seeds']} seeds)")
        a1.loglog(1.0 + t, x["T0"] * (1.0 + t) ** -x["alpha"], "k:", lw=0.8)
    for c in fc["cluster"]:
        a1.loglog(1.0 + c["t"] / c["t0"], c["T"], "--", lw=0.8, label=f"N = {c['n']} ring, e = {c['e']:g}")
        a2.semilogx(1.0 + c["t"] / c["t0"], c["cv"], "-", lw=0.8, label=f"N = {c['n']}, e = {c['e']:g}")
    a1.set_xlabel(r"$1 + t/t_0$")
    a1.set_ylabel(r"$T = \frac{1}{2}\langle (v-V)^2\rangle$ ((g/ω)²)")
    a1.legend(fontsize=7, frameon=False)
    a1.set_title("free cooling (no plate, no gravity); dotted: Haff fits", fontsize=9)
    a2.axhline(1.0, color="k", lw=0.6)
    a2.axhline(1.5, color="k", lw=0.6, ls=":")
    a2.set_xlabel(r"$1 + t/t_0$")
    a2.set_ylabel("gap coefficient of variation")
    a2.legend(fontsize=7, frameon=False)
    for d in dc:
        a3.semilogy(d["phase"], d["T"], "-", lw=0.9, label=f"Γ = {d['gamma']:g}, N = {d['n']}, e = r = {d['e']:g}")
    a3.set_xlabel("plate phase (rad)")
    a3.set_ylabel("T ((g/ω)²)")
    a3.set_title("driven layer: the temperature over one cycle (phase bins)", fontsize=9)
    a3.legend(fontsize=7, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=130)


# -----------------------------------------------------------------------------
# the study
# -----------------------------------------------------------------------------


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny grids (a smoke test; the docs need the full run)")
    ap.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    q = args.quick
    workers = args.workers
    prog = not args.no_progress
    t_start = time.perf_counter()
    load0 = os.getloadavg()[0]
    dynsys.layer.compile_column()
    pd = dynsys.period_doubling_gamma(1)
    well = dynsys.grazing_gamma(1)
    es = (0.5, 0.9, 0.95)
    ns = (1, 10, 100, 1000)
    gam = np.round(np.linspace(1.2, 7.9, 8 if q else 36), 4)
    gam_re = np.round(np.linspace(1.25, 7.85, 6 if q else 16), 4)
    cyc, tr = (12, 10) if q else (40, 40)
    cyc_re, tr_re = (12, 10) if q else (60, 30)
    base = dict(lam=LAM, spread=SPREAD, progress=prog, workers=workers)
    findings = {}
    timings = {}

    # -- the ball --------------------------------------------------------------------------------
    t0 = time.perf_counter()
    P_ball, E_ball = ball_curves(gam, es, workers, prog)
    P_ball_re, E_ball_re = ball_curves(gam_re, es, workers, prog)
    timings["ball"] = time.perf_counter() - t0

    # -- 1. the paper's plate, r = 0 --------------------------------------------------------------
    t0 = time.perf_counter()
    sw0 = dynsys.layer_sweep(gam, n_grains=ns if not q else (1, 10, 100), e=es, seeds=1, cycles=cyc,
                             transient_cycles=tr, restitution=0.0, **base)
    P0 = sw0.get("power_input_W")[..., 0]
    rel = np.abs(P0 / P_ball[:, None, None] - 1.0)
    findings["r0"] = {"max_rel_P": float(np.nanmax(rel)), "max_T": float(np.nanmax(sw0.get("temperature_J"))),
                      "status": sorted({s.value for s in sw0.statuses().ravel()}), "runs": int(P0.size), "ns": sw0.n_grains,
                      "elapsed": sw0.elapsed_s}
    # hot starts: do they condense, and how fast?
    hot = []
    for n in (10, 100) if q else (10, 100, 1000):
        for g in (2.0, 3.5, 5.5):
            res = dynsys.layer.simulate(g, n_grains=n, e=0.9, restitution=0.0, lam=1e-4, spread=0.2, cycles=60,
                                        transient_cycles=0, samples_per_cycle=8)
            cold = np.nonzero(res.temperature < 1e-20)[0]
            hot.append({"n": n, "gamma": g, "T_start": float(res.temperature[0]),
                        "cycles_to_condense": float(res.sample_time[cold[0]] / (2 * math.pi)) if cold.size else math.nan,
                        "P_rel": abs(res.power_input_W() / dynsys.energy_report(g).power_W - 1.0)})
    findings["hot"] = hot
    timings["r=0"] = time.perf_counter() - t0

    # -- 2. a plate of the grains' material, r = e ------------------------------------------------
    t0 = time.perf_counter()
    sws_re = []
    for e in es:
        sws_re.append(dynsys.layer_sweep(gam_re, n_grains=(1, 10, 100), e=(e,), seeds=2 if q else 3,
                                         cycles=cyc_re, transient_cycles=tr_re, restitution=e, **base))
        if not q:
            sws_re.append(dynsys.layer_sweep(gam_re, n_grains=(1000,), e=(e,), seeds=1, cycles=cyc_re,
                                             transient_cycles=tr_re, restitution=e, **base))
    timings["r=e"] = time.perf_counter() - t0
    re_rows = []
    for sw in sws_re:
        for j, n in enumerate(sw.n_grains):
            e = float(sw.e[0])
            P = sw.get("power_input_W")[:, j, 0, :]
            E = sw.get("temperature_J")[:, j, 0, :]
            lam_m = PLATE.length_to_si(sw.get("mean_gap")[:, j, 0, :])
            ok = np.isfinite(P).all(axis=1)
            re_rows.append({"n": int(n), "e": e, "P": P.mean(axis=1), "P_sd": P.std(axis=1), "E": E.mean(axis=1),
                            "E_sd": E.std(axis=1), "lam": lam_m.mean(axis=1), "ok": ok,
                            "status": sorted({s.value for s in sw.statuses()[:, j].ravel()})})
    findings["re"] = re_rows

    # fine grids around the ball's period doubling and well (r = e = 0.9; N = 10, 100)
    t0 = time.perf_counter()
    g_pd = np.round(np.linspace(3.0, 4.4, 6 if q else 15), 4)
    g_well = np.round(np.linspace(4.2, 5.2, 5 if q else 11), 4)
    fine = dict(n_grains=(10, 100), e=(0.9,), seeds=2 if q else 3, cycles=cyc_re if q else 100,
                transient_cycles=tr_re, **base)
    sw_pd = dynsys.layer_sweep(g_pd, restitution=0.9, **fine)
    sw_well = dynsys.layer_sweep(g_well, restitution=0.9, **fine)
    sw_pd0 = dynsys.layer_sweep(g_pd, restitution=0.0, **{**fine, "seeds": 1, "n_grains": (1, 10, 100)})
    timings["fine"] = time.perf_counter() - t0
    pdr = []
    for sw, lab in ((sw_pd, "r = e = 0.9"), (sw_pd0, "r = 0, e = 0.9")):
        sw.settings["label"] = lab
        for j, n in enumerate(sw.n_grains):
            order = np.array([[period2(sw.series["plate_momentum"][i, j, 0, s]) for s in range(sw.seed.size)]
                              for i in range(sw.gamma.size)])
            m = order.mean(axis=1)
            above = np.nonzero(m > 0.5)[0]
            pdr.append({"label": lab, "n": int(n), "gamma": sw.gamma, "order": m, "sd": order.std(axis=1),
                        "first_above": float(sw.gamma[above[0]]) if above.size else math.nan})
    findings["pd"] = pdr
    wl = []
    sw_well.settings["label"] = "r = e = 0.9"
    for j, n in enumerate(sw_well.n_grains):
        P = sw_well.get("power_input_W")[:, j, 0, :]
        mins = [float(sw_well.gamma[np.argmin(P[:, s])]) for s in range(P.shape[1])]
        wl.append({"n": int(n), "gamma_min": float(np.mean(mins)), "sd": float(np.std(mins)),
                   "P_min": float(np.min(P.mean(axis=1))), "P_max": float(np.max(P.mean(axis=1)))})
    findings["well"] = wl
    # the ball's order parameter: the N = 1 column at r = 0, which is the kernel engine's ball (tests/test_layer.py)
    ball_pd_order = (g_pd, [period2(sw_pd0.series["plate_momentum"][i, 0, 0, 0]) for i in range(g_pd.size)])
    ball_well = (g_well, [dynsys.energy_report(float(g)).power_W for g in g_well])

    # -- 4. E₀ against e at a fixed plate (r = 0.9) -------------------------------------------------
    t0 = time.perf_counter()
    sw_e = dynsys.layer_sweep((2.5, 5.5), n_grains=(100,), e=es, seeds=2 if q else 3, cycles=cyc_re,
                              transient_cycles=tr_re, restitution=0.9, **base)
    findings["e_fixed_r"] = {"gamma": sw_e.gamma, "E": sw_e.get("temperature_J")[:, 0, :, :],
                             "lam": PLATE.length_to_si(sw_e.get("mean_gap")[:, 0, :, :])}
    timings["e at fixed r"] = time.perf_counter() - t0

    # -- 3. cooling -------------------------------------------------------------------------------
    t0 = time.perf_counter()
    fc = free_cooling(workers, prog, q)
    cases = [(3.0, 100, 0.9), (5.5, 100, 0.9), (3.0, 1000, 0.9), (5.5, 1000, 0.95)] if not q else [(3.0, 100, 0.9)]
    dc = driven_cooling(cases, workers, prog)
    timings["cooling"] = time.perf_counter() - t0

    # -- figures ----------------------------------------------------------------------------------
    FIG.mkdir(parents=True, exist_ok=True)
    fig_energy(FIG / "layer_r0.png", "the paper's plate (r = 0): layer (markers) and ball (black)", gam, P_ball, E_ball,
               es, [sw0], pd, well)
    fig_energy(FIG / "layer_re.png", "a plate of the grains' material (r = e): layer (markers) and the paper's "
               "ball (black)", gam_re, P_ball_re, E_ball_re, es, sws_re, pd, well)
    fig_pd_well(FIG / "layer_pd_well.png", [(sw_pd, ("#1f77b4", "#d62728")),
                                            (sw_pd0, ("#000000", "#9ecae1", "#fc9272"))],
                [(sw_well, ("#1f77b4", "#d62728"))], pd, well, ball_pd_order, ball_well)
    fig_cooling(FIG / "layer_cooling.png", fc, dc)
    elapsed = time.perf_counter() - t_start
    text = report(findings, fc, dc, pd, well, gam, gam_re, es, sws_re, E_ball_re, timings, elapsed, load0,
                  os.getloadavg()[0], q, (cyc, tr, cyc_re, tr_re))
    if q:
        print(text)
        return
    doc = DOC.read_text(encoding="utf-8")
    a, b = doc.index(BEGIN) + len(BEGIN), doc.index(END)
    DOC.write_text(doc[:a] + "\n" + text + "\n" + doc[b:], encoding="utf-8")
    print(text)
    print(f"wrote {DOC} and docs/figures/layer_*.png in {elapsed:.0f} s")


def _f(x, p=4):
    return "—" if not np.isfinite(x) else f"{x:.{p}g}"


def report(findings, fc, dc, pd, well, gam, gam_re, es, sws_re, E_ball_re, timings, elapsed, load0, load1, q, cyc):
    L = []
    r0 = findings["r0"]
    L.append(f"*Generated by `studies/layer_vs_ball.py` in {elapsed / 60:.1f} min on the shared 2-core machine "
             f"(load average {load0:.1f} at the start, {load1:.1f} at the end); parts: "
             + ", ".join(f"{k} {v:.0f} s" for k, v in timings.items()) + ".*")
    L.append("")
    L.append("### 1. The paper's plate (r = 0): the layer is the ball")
    L.append("")
    L.append(f"{r0['runs']} runs (N ∈ {{{', '.join(str(int(n)) for n in r0['ns'])}}} × e ∈ {{0.5, 0.9, 0.95}} × {gam.size} Γ in "
             f"[{gam[0]:g}, {gam[-1]:g}], {cyc[1]} transient + {cyc[0]} recorded cycles, start gap 10 µm, random "
             f"start velocities 5 mm/s): statuses {', '.join(r0['status'])}.")
    L.append("")
    L.append(f"* P of the layer / P of the ball − 1: largest |·| = **{r0['max_rel_P']:.2g}** over all runs "
             "(rounding): the column's power input is the ball's at every Γ, for every N and e.")
    L.append(f"* E₀ of the layer: largest value **{r0['max_T']:.2g} J** per grain (rounding of zero). "
             "The layer is cold: the energy the plate collision takes from the centre of mass is not turned "
             "into random motion at all.")
    L.append("* Hot starts (λ = 0.1 mm, start velocities 0.2 m/s, e = 0.9) condense too:")
    L.append("")
    L.append("| N | Γ | T at the start ((g/ω)²) | cycles until T < 1e-20 (g/ω)² | \\|P/P_ball − 1\\| |")
    L.append("|---|---|---|---|---|")
    for h in findings["hot"]:
        L.append(f"| {h['n']} | {h['gamma']:g} | {_f(h['T_start'])} | {_f(h['cycles_to_condense'], 3)} | "
                 f"{_f(h['P_rel'], 2)} |")
    L.append("")
    L.append("### 2. A plate of the grains' material (r = e): a warm layer")
    L.append("")
    L.append(f"Γ ∈ {{{', '.join(f'{g:g}' for g in gam_re)}}}; {cyc[3]} transient + {cyc[2]} recorded cycles; "
             "3 seeds for N ≤ 100 (mean ± standard deviation of the seeds), one for N = 1000.  P in 10⁻⁷ W and "
             "E₀ in 10⁻¹² J per grain; the ball (r = 0) beside it.")
    L.append("")
    head = "| N | e | " + " | ".join(f"Γ={g:g}" for g in gam_re[::3]) + " |"
    L.append(head)
    L.append("|---|---|" + "---|" * len(gam_re[::3]))
    idx = slice(None, None, 3)
    L.append("| ball | | " + " | ".join(f"P {p * 1e7:.3g}" for p in
                                        [dynsys.energy_report(float(g)).power_W for g in gam_re[idx]]) + " |")
    for row in findings["re"]:
        cells = [f"P {p * 1e7:.3g}±{s * 1e7:.1g}, E₀ {t * 1e12:.3g}" for p, s, t in
                 zip(row["P"][idx], row["P_sd"][idx], row["E"][idx])]
        L.append(f"| {row['n']} | {row['e']:g} | " + " | ".join(cells) + " |")
    L.append("")
    # scaling: E₀ against λ/(1 - e²), and against the paper's closure with the measured λ and γ
    gamma_free = next(x["gamma"] for x in fc["ensembles"] if x["e"] == 0.99)
    xs, ys, ratio = [], [], []
    for row in findings["re"]:
        if row["n"] < 10:
            continue
        for i, g in enumerate(gam_re):
            lam = row["lam"][i]
            if not (np.isfinite(lam) and lam > 0 and row["E"][i] > 0):
                continue
            xs.append(lam / (1.0 - row["e"] ** 2))
            ys.append(row["E"][i])
            try:
                rep = dynsys.energy_report(float(g), grains=dynsys.PAPER_GRAINS.replace(e=row["e"], lam=float(lam)),
                                           haff_gamma=gamma_free)
                ratio.append(row["E"][i] / rep.temperature_J)
            except dynsys.ParameterError:
                pass
    slope = float(np.polyfit(np.log(xs), np.log(ys), 1)[0]) if len(xs) > 3 else math.nan
    corr = float(np.corrcoef(np.log(xs), np.log(ys))[0, 1]) if len(xs) > 3 else math.nan
    L.append(f"* E₀ rises with e (table): E₀(0.5) ≤ E₀(0.9) ≤ E₀(0.95) in "
             f"{sum(1 for n in (10, 100, 1000) for i in range(gam_re.size) if _rises(findings['re'], n, i))} of "
             f"{3 * gam_re.size} (N, Γ) cells.  With r = e the plate's restitution rises with e too; at a fixed "
             "plate (r = 0.9, N = 100, mean ± sd of seeds; E₀ in 10⁻¹² J, measured λ in µm):")
    ef = findings["e_fixed_r"]
    L.append("")
    L.append("| Γ | " + " | ".join(f"e = {e:g}" for e in es) + " |")
    L.append("|---|" + "---|" * len(es))
    for i, g in enumerate(ef["gamma"]):
        L.append(f"| {g:g} | " + " | ".join(
            f"E₀ {ef['E'][i, k].mean() * 1e12:.3g} ± {ef['E'][i, k].std() * 1e12:.2g}, λ {ef['lam'][i, k].mean() * 1e6:.3g}"
            for k in range(len(es))) + " |")
    L.append("")
    L.append(f"* E₀ against the measured λ/(1 − e²) (λ the layer's own mean gap, {len(xs)} runs with N ≥ 10): "
             f"log-log slope **{_f(slope, 3)}** (correlation {_f(corr, 3)}); the paper's λ → 0 asymptote has slope 1.")
    if ratio:
        r = np.array(ratio)
        L.append(f"* The paper's closure (Eqs. 7-9 as the self-consistent cycle of `energy_report`) evaluated with "
                 f"the measured λ and the measured γ = {gamma_free:.3f}: layer E₀ / closure E₀ has median "
                 f"**{np.median(r):.3g}** (range {np.min(r):.3g} … {np.max(r):.3g}).")
    L.append("")
    L.append("**Period doubling.** Period-2 order parameter of the per-cycle plate momentum (1: clean "
             "alternation, ≈ 0.2 for noise over 20-cycle blocks, 0: period 1); the ball doubles at "
             f"Γ = {pd:.4f} (`dynsys.period_doubling_gamma(1)`).")
    L.append("")
    L.append("| plate | N | first Γ with order > 0.5 | order parameter over Γ = " +
             ", ".join(f"{g:g}" for g in findings["pd"][0]["gamma"]) + " |")
    L.append("|---|---|---|---|")
    for p in findings["pd"]:
        L.append(f"| {p['label']} | {p['n']} | {_f(p['first_above'], 4)} | " +
                 ", ".join(f"{o:.2f}" for o in p["order"]) + " |")
    L.append("")
    L.append(f"**Energy well.** Minimum of the layer's P on Γ ∈ [4.2, 5.2] (step 0.1; mean ± sd over seeds); "
             f"the ball's well is at Γ* = {well:.4f} (`dynsys.grazing_gamma(1)`).")
    L.append("")
    L.append("| plate | N | Γ of min P | min P (W) | max P on the grid (W) |")
    L.append("|---|---|---|---|---|")
    for w in findings["well"]:
        L.append(f"| r = e = 0.9 | {w['n']} | {w['gamma_min']:.3f} ± {w['sd']:.2f} | {w['P_min']:.3g} | "
                 f"{w['P_max']:.3g} |")
    L.append("")
    L.append("### 3. Cooling")
    L.append("")
    L.append("Free cooling, periodic column of N = 100 at unit mean free gap (λ = 1 g/ω²), no plate, no gravity, "
             "uniform random positions and Gaussian velocities; ensembles of seeds; fit T = T₀(1 + t/t₀)^−α.")
    L.append("")
    L.append("| e | seeds | α, t ∈ [3, 30] t₀ | α, t < 3 t₀ | t₀ fitted / Gaussian estimate | γ of Eq. (7) | "
             "largest gap CV |")
    L.append("|---|---|---|---|---|---|---|")
    for x in fc["ensembles"]:
        L.append(f"| {x['e']:g} | {x['seeds']} | {x['alpha']:.4f} ± {x['alpha_err']:.4f} | {x['alpha_early']:.3f} | "
                 f"{x['t0'] / x['t0_gauss']:.3f} | {x['gamma']:.4f} | {x['gap_cv_max']:.2f} |")
    L.append("")
    L.append("The role of λ and of the diameter d (e = 0.99): the cooling is set by the *free* gap")
    L.append("")
    L.append("| free gap λ | diameter d | α | t₀ | γ |")
    L.append("|---|---|---|---|---|")
    for x in fc["lam"]:
        L.append(f"| {x['free_gap']:g} | {x['diameter']:g} | {x['alpha']:.4f} | {x['t0']:.2f} | {x['gamma']:.4f} |")
    L.append("")
    L.append("When clustering begins (one large ring per e, same start distribution): the gaps' coefficient of "
             "variation passes 1.5 (an ideal gas has 1), and T leaves the small rings' ensemble mean (N = 100, "
             "above) by 10 %:")
    L.append("")
    L.append("| e | N | t₀ | gap CV > 1.5 at t/t₀ | T off the small rings by 10 % at t/t₀ | late slope d ln T/d ln t | "
             "collisions per grain |")
    L.append("|---|---|---|---|---|---|---|")
    for c in fc["cluster"]:
        L.append(f"| {c['e']:g} | {c['n']} | {c['t0']:.1f} | {_f(c['t_cluster'] / c['t0'], 3)} | "
                 f"{_f(c['t_deviation'] / c['t0'], 3)} | {c['late_slope']:.3f} | {c['collisions_per_grain']:.3g} |")
    L.append("")
    L.append("Cooling of the driven layer (r = e) over a cycle: Haff fits of the phase-binned T from its maximum "
             "over the next half cycle, with λ the layer's measured mean gap:")
    L.append("")
    L.append("| Γ | N | e = r | measured λ (g/ω²) | T max/min over the cycle | free α | γ (α = 2, measured λ) |")
    L.append("|---|---|---|---|---|---|---|")
    for d in dc:
        L.append(f"| {d['gamma']:g} | {d['n']} | {d['e']:g} | {d['lam']:.3g} | {d['ratio']:.3g} | "
                 f"{_f(d['alpha'], 3)} | {_f(d['gamma_haff'], 3)} |")
    return "\n".join(L)


def _rises(rows, n, i):
    vals = {r["e"]: r["E"][i] for r in rows if r["n"] == n}
    return len(vals) == 3 and vals[0.95] >= vals[0.9] >= vals[0.5] and vals[0.95] > 0


if __name__ == "__main__":
    main()
