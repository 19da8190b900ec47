"""The 3-D layer on LAMMPS beside the single ball: P(Γ), E₀(Γ), the centre-of-mass period, the well.

Run:  python studies/layer_3d.py            (one command, end to end; ~15-25 min on 2 shared cores)
      python studies/layer_3d.py --quick    (3 Γ, for a smoke test)

A layer of N = 2000 glass spheres of d = 3.9 mm (f√(d/g) = 0.4 at the paper's f = 20 Hz, the
regime of the experiments and MD the paper compares with), ≈ 5 grains deep, friction μ = 0.5, Hertz contacts of contact time 2e-4 s (T/250 at 20 Hz; the
resolution chosen for the shared 2-core machine, docs/layer-3d.md), e ∈ {0.8, 0.95} between
grains and with the plate, at Γ ∈ {2.5, 3.5, 4.0, 4.5, 5.0, 5.5, 6.5}: settled for 0.2 s, then
5 transient + 6 measured periods each (the resolution chosen for a shared 2-core machine).
Beside it the single completely inelastic ball from dynsys' public API
(``dynsys.energy_report``, ``dynsys.grazing_gamma(1)``), and the 1-D column of issue 19
when ``dynsys.layer.simulate`` exists.

Writes studies/layer_3d.json (every number) and docs/figures/layer_3d_*.png.  Resumable:
the runs live in studies/.layer_3d_runs/ (restart files); an interrupted study run again
continues where it stopped (``--fresh`` starts again).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)

import dynsys  # noqa: E402
from dynsys._io import atomic_write_text  # noqa: E402
from dynsys.config.params import Grains, PAPER_GRAINS  # noqa: E402
from dynsys.explore.lammps_sweep import sweep_layer_3d  # noqa: E402

GAMMAS = [4.5, 4.0, 5.0, 5.5, 3.5, 6.5, 2.5]
"""Γ of the runs, the well's neighbourhood first (a study stopped early still has it); plots sort them."""
RESTITUTIONS = [0.8, 0.95]
N_GRAINS = 2000
F_STAR = 0.4
"""Dimensionless frequency f√(d/g) of Bizon et al.'s MD (PRL 80, 57 (1998), the paper's ref. [10]):
at the paper's f = 20 Hz the grains are d = F_STAR² g/f² = 3.9 mm (glass)."""
DIAMETER_M = F_STAR**2 * dynsys.STANDARD_GRAVITY / dynsys.PAPER_FREQUENCY_HZ**2
SPEC_KW = {"friction": 0.5, "contact": "hertz", "contact_time_s": 2.0e-4, "seed": 7, "diameter_m": DIAMETER_M}
RUN_KW = {"cycles": 6, "transient": 5, "checkpoint_every": 6, "settle_s": 0.2, "samples_per_cycle": 40}


def well(gammas, p, sem, lo=3.7, hi=6.6, rng=None):
    """Vertex of the parabola through the lowest P in [lo, hi] and its two neighbours, with its
    spread when every P moves by its standard error (200 draws) and the grid's half spacing."""
    g, p, sem = map(np.asarray, (gammas, p, sem))
    idx = [i for i in range(len(g)) if lo <= g[i] <= hi]
    if len(idx) < 3:
        return None
    i = min(idx, key=lambda k: p[k])
    i = min(max(i, 1), len(g) - 2)
    sl = slice(i - 1, i + 2)

    def vertex(pp):
        a, b, _ = np.polyfit(g[sl], pp, 2)
        return -b / (2 * a) if a > 0 else g[i]

    v = vertex(p[sl])
    rng = rng or np.random.default_rng(0)
    draws = [vertex(p[sl] + rng.normal(0, 1, 3) * np.nan_to_num(sem[sl])) for _ in range(200)]
    spread = float(np.std(np.clip(draws, g[i - 1], g[i + 1])))
    half = 0.5 * float(np.max(np.diff(g[sl])))
    return {"gamma": float(np.clip(v, g[i - 1], g[i + 1])), "fit_sd": spread, "grid_half_spacing": half,
            "uncertainty": float(math.hypot(spread, half)), "grid_min_gamma": float(g[i]),
            "p_min_over_max": float(p[i] / np.max(p))}


def ball_curves(gammas, e, m):
    out = {"gamma": [], "power_W": [], "temperature_J": [], "period": []}
    grains = Grains(e=e, lam=PAPER_GRAINS.lam, m=m)
    for g in gammas:
        r = dynsys.energy_report(float(g), grains=grains)
        out["gamma"].append(float(g))
        out["power_W"].append(float(r.power_W))
        out["temperature_J"].append(float(r.temperature_J))
        out["period"].append(int(r.period) if r.period else 0)
    return out


def column_curves(gammas, e, m):
    """The 1-D column of issue 19 (dynsys.layer.simulate with its defaults, the paper's plate r = 0 and
    point grains; 100 grains of the layer's grain mass m), when this checkout has it."""
    try:
        import dynsys.layer as layer
        sim = layer.simulate
    except (ImportError, AttributeError):
        return None
    out = {"gamma": [], "power_W": [], "temperature_J": []}
    for g in gammas:
        try:
            r = sim(float(g), n_grains=100, e=e, m=m)
            s = r.summary()
            out["gamma"].append(float(g))
            out["power_W"].append(float(s["power_input_W"]))
            out["temperature_J"].append(float(s["temperature_J"]))
            out.setdefault("period", []).append(int(s["period"]))
        except Exception as exc:  # the column's API may differ: say so, do not guess
            return {"error": f"{type(exc).__name__}: {exc}"}
    return out


def figures(res, ball, figdir, column=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g46 = dynsys.grazing_gamma(1)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for e, st in zip(RESTITUTIONS, ("o-", "s-")):
        rows = [r for r in res if r["e"] == e and r["status"] == "completed"]
        g = [r["gamma"] for r in rows]
        axes[0].errorbar(g, [r["power_W"] for r in rows], [r["power_W_sem"] for r in rows], fmt=st,
                         label=f"3-D layer N={N_GRAINS}, e={e} (LAMMPS)", capsize=2)
        axes[1].errorbar(g, [r["temperature_J"] for r in rows], [r["temperature_J_sem"] for r in rows], fmt=st,
                         label=f"3-D layer, e={e}", capsize=2)
    b = ball[str(RESTITUTIONS[-1])]
    axes[0].plot(b["gamma"], b["power_W"], "k-", lw=1, label="single inelastic ball (kernel)")
    for e, mk in zip(RESTITUTIONS, ("^", "v")):
        c = (column or {}).get(str(e))
        if c and "gamma" in c and c["gamma"]:
            axes[0].plot(c["gamma"], c["power_W"], mk, color="gray", ms=5, label=f"1-D column N=100, e={e}")
            axes[1].plot(c["gamma"], c["temperature_J"], mk, color="gray", ms=5, label=f"1-D column N=100, e={e}")
    for e in RESTITUTIONS:
        bb = ball[str(e)]
        axes[1].plot(bb["gamma"], bb["temperature_J"], "k-" if e == RESTITUTIONS[-1] else "k--", lw=1,
                     label=f"ball E₀ (Eq. 9-16), e={e}, λ=1 µm")
    for ax in axes:
        ax.axvline(g46, color="gray", ls=":", label=f"ball's well Γ={g46:.4f}")
        ax.set_xlabel("Γ")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("P per grain (W)")
    axes[1].set_ylabel("E₀ per grain (J)")
    axes[1].set_yscale("log")
    fig.tight_layout()
    fig.savefig(os.path.join(figdir, "layer_3d_power_temperature.png"), dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for e, st in zip(RESTITUTIONS, ("o-", "s-")):
        rows = [r for r in res if r["e"] == e and r["status"] == "completed"]
        axes[0].plot([r["gamma"] for r in rows], [r["com_period"] for r in rows], st, label=f"layer e={e}")
        for r in rows:
            z = np.asarray(r["strobe_com_z_m"][RUN_KW["transient"]:]) * 1e3
            axes[1].plot(np.full(z.size, r["gamma"]) + (0.04 if e == 0.95 else -0.04), z, "." if e == 0.8 else "x",
                         color="C0" if e == 0.8 else "C1", ms=4)
    axes[0].plot(ball["0.95"]["gamma"], ball["0.95"]["period"], "k-", lw=1, label="ball's period (T)")
    axes[0].set_ylabel("centre-of-mass period (plate periods; 0 = none ≤ 8)")
    axes[1].set_ylabel("stroboscopic z_cm at ωt' = 2πk (mm)")
    for ax in axes:
        ax.axvline(g46, color="gray", ls=":")
        ax.set_xlabel("Γ")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(figdir, "layer_3d_period.png"), dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4.2))
    for r in res:
        if r["e"] != 0.95 or r["status"] != "completed" or r["gamma"] not in (2.5, 4.5, 6.5):
            continue
        p = r["profile"]
        h = np.asarray(p["height"]) / r["spec"]["diameter_m"]
        t = np.asarray(p["temp"], dtype=float)
        ok = np.asarray(p["count"]) > 0.5
        ax.plot(h[ok], t[ok], label=f"Γ={r['gamma']}")
    ax.set_xlabel("height above the plate (grain diameters)")
    ax.set_ylabel("½m⟨|v − V|²⟩ per grain (J)")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.set_title("temperature profile, e = 0.95")
    fig.tight_layout()
    fig.savefig(os.path.join(figdir, "layer_3d_profile.png"), dpi=110)
    plt.close(fig)


def markdown(out) -> str:
    """The study's table and findings as Markdown (pasted into docs/layer-3d.md)."""
    lines = ["| Γ | e | P layer (W/grain) | ± | E₀ layer (J/grain) | ± | c.o.m. period | collisions/period | "
             "flight fraction | balance max | P ball (W) | E₀ ball (J) |", "|" + "---|" * 12]
    ball = out["ball"]
    for r in out["layer"]:
        if r["status"] != "completed":
            lines.append(f"| {r['gamma']} | {r['e']} | {r['status']}: {r['message'][:60]} |" + " |" * 9)
            continue
        b = ball[str(r["e"])]
        i = int(np.argmin(np.abs(np.asarray(b["gamma"]) - r["gamma"])))
        lines.append(f"| {r['gamma']} | {r['e']} | {r['power_W']:.3g} | {r['power_W_sem']:.2g} | "
                     f"{r['temperature_J']:.3g} | {r['temperature_J_sem']:.2g} | {r['com_period'] or 'none'} | "
                     f"{r['collisions_per_period']:.2f} | {r['flight_fraction']:.2f} | {r['balance_max_rel']:.1g} | "
                     f"{b['power_W'][i]:.3g} (Γ={b['gamma'][i]:.3g}) | {b['temperature_J'][i]:.3g} |")
    lines.append("")
    for e, f in out["findings"].items():
        w = f["energy_well"]
        lines.append(f"* e = {e}: energy well (P minimum) at Γ = "
                     + (f"{w['gamma']:.2f} ± {w['uncertainty']:.2f} (grid minimum {w['grid_min_gamma']}, "
                        f"P_min/P_max = {w['p_min_over_max']:.2f})" if w else "not located (too few Γ)")
                     + f"; f/2 (period-2 centre of mass) at Γ = {f['f2_gammas'] or 'none of the grid'}; "
                     f"ball's well {out['ball_grazing_gamma']:.4f}.")
    c = out["cost"]
    lines.append(f"* cost: {c['cpu_s_layer_runs']:.0f} s summed over the {out['grid']['runs_finished']} runs "
                 f"(each run's wall time in its worker, 2 workers; load average at the end "
                 f"{c['loadavg_end'][0]:.1f} on 2 shared cores).")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 Γ values, 3+3 periods (a smoke test)")
    ap.add_argument("--fresh", action="store_true", help="discard the stored runs and start again")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--collect", action="store_true",
                    help="write the outputs from the runs finished so far (a study stopped early), run nothing")
    a = ap.parse_args(argv)
    gammas = [2.5, 4.5, 6.5] if a.quick else GAMMAS
    run_kw = dict(RUN_KW, cycles=3, transient=3, checkpoint_every=3) if a.quick else RUN_KW
    store = os.path.join(HERE, ".layer_3d_runs" + ("_quick" if a.quick else ""))
    if a.fresh and os.path.isdir(store):
        shutil.rmtree(store)
    t0 = time.time()
    load0 = os.getloadavg()
    if a.collect:
        import glob

        res = []
        for p in sorted(glob.glob(os.path.join(store, "task-*.json"))):
            with open(p, encoding="utf-8") as f:
                res.append(json.load(f))
    else:
        res = sweep_layer_3d(gammas, n_grains=(N_GRAINS,), restitutions=RESTITUTIONS, spec_kw=SPEC_KW,
                             run_kw=run_kw, store=store, resume=True, workers=a.workers, progress=True)
    res = sorted(res, key=lambda r: (r["e"], r["gamma"]))
    t_layer = time.time() - t0
    m = res[0]["spec"]["mass_kg"]
    bg = np.linspace(1.05, 7.95, 47)
    ball = {str(e): ball_curves(bg, e, m) for e in RESTITUTIONS}
    column = {str(e): column_curves(sorted(gammas), e, m) for e in RESTITUTIONS}
    g46 = dynsys.grazing_gamma(1)
    findings = {}
    for e in RESTITUTIONS:
        rows = [r for r in res if r["e"] == e and r["status"] == "completed"]
        g = [r["gamma"] for r in rows]
        w = well(g, [r["power_W"] for r in rows], [r["power_W_sem"] for r in rows])
        wt = well(g, [r["temperature_J"] for r in rows], [r["temperature_J_sem"] for r in rows])
        p2 = [r["gamma"] for r in rows if r["com_period"] == 2]
        half = 0.5 * float(np.min(np.diff(g))) if len(g) > 1 else math.nan
        findings[str(e)] = {
            "energy_well": w, "temperature_well": wt,
            "energy_well_minus_ball": None if w is None else w["gamma"] - g46,
            "f2_gammas": p2,
            "f2_range": None if not p2 else [min(p2), max(p2)],
            "period_by_gamma": {str(r["gamma"]): r["com_period"] for r in rows},
            "balance_max_rel": max(r["balance_max_rel"] for r in rows) if rows else None,
            "grid_half_spacing_min": half,
        }
    bw = ball["0.95"]
    i = int(np.argmin([p if 3.7 < gg < 6.5 else np.inf for gg, p in zip(bw["gamma"], bw["power_W"])]))
    out = {
        "what": "3-D layer on LAMMPS vs the single inelastic ball (studies/layer_3d.py)",
        "grid": {"gammas": sorted(gammas), "restitutions": RESTITUTIONS, "n_grains": N_GRAINS,
                 "runs_finished": len(res), "runs_planned": len(gammas) * len(RESTITUTIONS)},
        "spec_kw": SPEC_KW, "run_kw": run_kw, "ball_grazing_gamma": g46,
        "ball_power_min_on_grid": {"gamma": bw["gamma"][i], "power_W": bw["power_W"][i]},
        "layer": res, "ball": ball, "column": column, "findings": findings,
        "cost": {"layer_wall_s": t_layer, "total_wall_s": time.time() - t0, "loadavg_start": load0,
                 "loadavg_end": os.getloadavg(), "cpu_s_layer_runs": sum(r["elapsed_s"] for r in res),
                 "note": "elapsed_s per run is wall time inside each worker; the machine has 2 shared cores"},
    }
    figdir = os.path.join(ROOT, "docs", "figures")
    os.makedirs(figdir, exist_ok=True)
    figures(res, ball, figdir, column)
    name = "layer_3d_quick.json" if a.quick else "layer_3d.json"
    atomic_write_text(os.path.join(HERE, name), json.dumps(out, indent=1, default=float))
    atomic_write_text(os.path.join(HERE, name.replace(".json", ".md")), markdown(out))
    print(markdown(out))
    print(f"layer runs {t_layer:.0f} s wall; total {time.time() - t0:.0f} s; load {load0} -> {os.getloadavg()}")


if __name__ == "__main__":
    main()
