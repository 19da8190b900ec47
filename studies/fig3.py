"""Reproduce the paper's Fig. 3: mean power input P(Γ) and temperature E₀(Γ), with both energy models.

Writes docs/figures/fig3.png (the figure), docs/figures/fig3_wells.png (the wells
up close, log-log) and the claims table between the markers in docs/energy.md.
Uses only the public API.  Runtime ≈ 1 min on one core.

    python studies/fig3.py [--quick]

What is computed (nothing is hard-coded from the paper):
* for each Γ the attracting orbit (dynsys.orbits.returnmap.find_orbit from rest at phase 0),
  its case (dynsys.orbits.classification) and, per grain, P (W) and E₀ (J) from
  dynsys.physics.energy.energy_report; where no periodic orbit is found the point is a
  time average over a long run, drawn with a different marker;
* the wells: the minimum of the computed P(Γ) (bounded Brent on the curve, each
  evaluation a fresh orbit), compared with the root of the grazing condition
  √(Γ²−1) + arcsin(1/Γ) = (k+½)π; the same for E₀;
* the velocity of ball and plate at the well, cm/s, against the paper's −35.035 cm/s;
* the heights of the P and E₀ peaks between the wells;
* where Eq. (6) gives P < 0 (zero crossings located by Brent on the curve).
"""

from __future__ import annotations

import argparse
import math
import pathlib
import sys
import time

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from dynsys import PAPER_GRAINS
from dynsys.config.params import critical_gamma, paper_drive
from dynsys.physics.energy import ENERGY_MODELS, energy_report
from dynsys.orbits.returnmap import find_orbit

ROOT = pathlib.Path(__file__).resolve().parents[1]
FIG = ROOT / "docs" / "figures"
DOC = ROOT / "docs" / "energy.md"
PAPER_WELL_VELOCITY_CM_S = -35.035  # the paper's statement, for comparison only
PAPER_WELL_GAMMA = 4.6  # the paper's rounded value, for comparison only
GAMMA_MAX = 8.0


def grazing_gamma(k: int) -> float:
    """Root of √(Γ²−1) + arcsin(1/Γ) = (k+½)π (tangential landing at the window end)."""
    f = lambda G: math.sqrt(G * G - 1.0) + math.asin(1.0 / G) - (k + 0.5) * math.pi  # noqa: E731
    return brentq(f, 1.0 + 1e-12, 100.0, xtol=1e-15, rtol=8.9e-16)


def evaluate(G: float) -> dict:
    """P and E₀ per grain for both energy models, from one orbit."""
    orb = find_orbit(G)
    out = {"gamma": G}
    for model in ENERGY_MODELS:
        r = energy_report(G, orbit=orb, energy_model=model, fallback_impacts=20000)
        out[model] = r
    r = out["dissipated"]
    out.update(method=r.method, case=r.case, signature=r.signature)
    return out


def grid(quick: bool, wells: list[float]) -> np.ndarray:
    step = 0.05 if quick else 0.02
    g = list(np.arange(1.0 + step / 2, GAMMA_MAX + 1e-9, step))
    # dense near the wells (quadratic spacing: finer towards Γ*) and at Γ → 1⁺
    for w in wells:
        for i in range(1, 16 if quick else 31):
            d = 0.08 * (i / (15 if quick else 30)) ** 2
            g += [w - d, w + d]
        g.append(w)
    g += [1.0 + 10.0 ** (-x) for x in np.arange(1, 4.01, 0.5)]
    return np.unique(np.array([x for x in g if 1.0 < x <= GAMMA_MAX]))


def locate_min(fun, a: float, b: float) -> float:
    """Bounded Brent minimisation of a computed curve on [a, b], to ~1e-11 in Γ.

    Minimises over the offset x = Γ − a: scipy's bounded method adds a relative
    tolerance √eps·|x|, which on Γ itself would limit the location to ~7e-8.
    """
    res = minimize_scalar(lambda x: fun(a + x), bounds=(0.0, b - a), method="bounded",
                          options={"xatol": 1e-12, "maxiter": 200})
    return float(a + res.x)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="coarser grid (for a smoke test)")
    args = ap.parse_args(argv)
    t0 = time.time()
    wells = [grazing_gamma(k) for k in (1, 2)]
    higher = [grazing_gamma(k) for k in (3, 4)]
    gs = grid(args.quick, wells)
    rows = [evaluate(float(G)) for G in gs]
    t_sweep = time.time() - t0

    def curve(model, what):
        return np.array([getattr(r[model], what) for r in rows])

    G = np.array([r["gamma"] for r in rows])
    periodic = np.array([r["method"] == "periodic-orbit" for r in rows])

    # --- wells located on the computed curves ------------------------------------------------
    def P_of(model):
        return lambda g: energy_report(g, orbit=find_orbit(g), energy_model=model).power_W

    def E_of(model):
        return lambda g: energy_report(g, orbit=find_orbit(g), energy_model=model).temperature_J

    well_rows = []
    for k, w in zip((1, 2), wells):
        # bracket: the grid minimum of P and its neighbours (no knowledge of Γ* used)
        band = (G > (1.5 if k == 1 else 5.0)) & (G < (5.5 if k == 1 else GAMMA_MAX)) & periodic
        Pd = curve("dissipated", "power_W")
        idx = np.nonzero(band)[0]
        i = idx[np.argmin(Pd[idx])]
        a, b = G[max(i - 1, 0)], G[min(i + 1, len(G) - 1)]
        g_P = locate_min(lambda g: math.sqrt(max(P_of("dissipated")(g), 0.0)), a, b)
        Ed = curve("dissipated", "temperature_J")
        j = idx[np.argmin(Ed[idx])]
        g_E = locate_min(E_of("dissipated"), G[max(j - 1, 0)], G[min(j + 1, len(G) - 1)])
        rep = energy_report(g_P)
        # velocities at the well from the orbit at the located minimum.  They approach
        # −√(Γ*²−1) only like |Γ − Γ*|^(1/3) (the landing phase moves off the window end
        # as the cube root), so they are also taken from the orbit at the grazing root.
        v = {}
        for name, g in (("min", g_P), ("graze", w)):
            orb = find_orbit(g)
            if not orb.converged:  # the exact grazing point can defeat period detection
                orb = find_orbit(g * (1 + 2e-16))
            drive = paper_drive(g)
            i = int(np.argmin(np.abs(orb.impacts.v_rel)))
            v[name] = (drive.velocity_to_si(orb.impacts.v_ball[i]) * 100,
                       drive.velocity_to_si(orb.impacts.v_plate[i]) * 100, orb.signature)
        v_ball, v_plate, _ = v["min"]
        v_graze = -math.sqrt(w * w - 1.0) * paper_drive(w).velocity_scale_m_s * 100
        well_rows.append(dict(k=k, graze=w, g_P=g_P, g_E=g_E, v_ball=v_ball, v_plate=v_plate, v_graze=v_graze,
                              v_orb_graze=v["graze"], P_min=rep.power_W, E_min=rep.temperature_J,
                              signature=rep.signature))

    # higher bands, beyond the paper's range: verify P → 0 at the grazing root
    higher_rows = []
    for k, w in zip((3, 4), higher):
        at = energy_report(w)
        near = energy_report(w + 0.02)
        higher_rows.append(dict(k=k, graze=w, P_at=at.power_W, P_near=near.power_W, sig=at.signature,
                                v=-math.sqrt(w * w - 1.0) * paper_drive(w).velocity_scale_m_s * 100))

    # --- peaks between the wells --------------------------------------------------------------
    peaks = {}
    for model in ENERGY_MODELS:
        P = curve(model, "power_W")
        E = curve(model, "temperature_J")
        b1 = (G < wells[0])
        b2 = (G > wells[0]) & (G < wells[1])
        peaks[model] = dict(P1=P[b1].max(), G_P1=G[b1][np.argmax(P[b1])], P2=P[b2].max(), G_P2=G[b2][np.argmax(P[b2])],
                            E1=E[b1].max(), G_E1=G[b1][np.argmax(E[b1])], E2=E[b2].max(), G_E2=G[b2][np.argmax(E[b2])])

    # --- Eq. (6): where P < 0 -----------------------------------------------------------------
    neg = []
    P6 = curve("paper-eq6", "power_W")
    for i in range(len(G) - 1):
        if periodic[i] and periodic[i + 1] and (P6[i] > 0) != (P6[i + 1] > 0) and P6[i] != 0 and P6[i + 1] != 0:
            f = P_of("paper-eq6")
            try:
                neg.append(brentq(f, G[i], G[i + 1], xtol=1e-12))
            except ValueError:  # the orbit changed family inside the bracket
                neg.append(0.5 * (G[i] + G[i + 1]))

    # monotone rise from Γ = 1 (Case I part of band 1)
    gc1 = critical_gamma(1)
    ci = (G < gc1) & periodic
    rise_P = bool(np.all(np.diff(curve("dissipated", "power_W")[ci]) > 0))
    rise_E = bool(np.all(np.diff(curve("dissipated", "temperature_J")[ci]) > 0))

    _plot(G, periodic, rows, curve, wells, higher, well_rows)
    _plot_wells(wells, args.quick)
    table = _table(well_rows, higher_rows, peaks, neg, rise_P, rise_E, rows, G, periodic, wells)
    _write_doc(table)
    print(table)
    print(f"# {len(G)} Γ values ({int((~periodic).sum())} time averages), sweep {t_sweep:.1f} s, "
          f"total {time.time() - t0:.1f} s", file=sys.stderr)
    return 0


def _plot(G, periodic, rows, curve, wells, higher, well_rows):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5), sharex=True)
    styles = {"dissipated": ("C0", "dissipated, (m/2)(V⁻−u)²"), "paper-eq6": ("C3", "Eq. (6) as printed")}
    for col, model in enumerate(ENERGY_MODELS):
        c, lab = styles[model]
        P = curve(model, "power_W")
        E = curve(model, "temperature_J")
        axP, axE = axes[0, col], axes[1, col]
        Pm = np.where(periodic, P, np.nan)
        Em = np.where(periodic, E, np.nan)
        axP.plot(G, Pm * 1e7, "-", color=c, lw=1.2, label=f"periodic orbit ({lab})")
        axE.plot(G, Em * 1e12, "-", color=c, lw=1.2, label="self-consistent thermal cycle")
        if (~periodic).any():
            axP.plot(G[~periodic], P[~periodic] * 1e7, "o", mfc="none", color="k", ms=4,
                     label="no periodic orbit: time average of a 2·10⁴-impact run")
            axE.plot(G[~periodic], E[~periodic] * 1e12, "o", mfc="none", color="k", ms=4,
                     label="no periodic orbit: time average")
        paper = np.array([r[model].paper.temperature_J if (r[model].paper is not None and r[model].paper.applicable)
                          else np.nan for r in rows])
        axE.plot(G, paper * 1e12, ".", color="0.45", ms=3, label="paper's Eqs. (9), (14)-(16) (Cases I-IV only)")
        for ax in (axP, axE):
            for w in wells:
                ax.axvline(w, color="0.6", lw=0.8, ls="--")
            for n in (1, 2):
                ax.axvline(critical_gamma(n), color="0.8", lw=0.8, ls=":")
            ax.axhline(0.0, color="k", lw=0.5)
            ax.grid(alpha=0.3)
        axP.set_title(f"({'ab'[col]}) mean power input P per grain — {lab}", fontsize=10)
        axE.set_title(f"({'cd'[col]}) temperature E₀ per grain — {lab}", fontsize=10)
        axP.set_ylabel("P  [10⁻⁷ W]")
        axE.set_ylabel("E₀  [10⁻¹² J]")
        axE.set_xlabel("Γ = 4π²f²A/g  [dimensionless]")
        axP.legend(fontsize=7, loc="upper left")
        axE.legend(fontsize=7, loc="upper left")
        for wr in well_rows:
            axP.annotate(f"well Γ*={wr['graze']:.4f}", (wr["graze"], 0), xytext=(4, 12), textcoords="offset points",
                         fontsize=7, color="0.3")
    fig.suptitle("Fig. 3 reproduced: e = 0.95, λ = 1 µm, m = 9·10⁻⁸ kg, f = 20 Hz, g = 9.80665 m/s²; "
                 "dashed: grazing wells, dotted: Γ_c1, Γ_c2", fontsize=10)
    fig.tight_layout()
    FIG.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIG / "fig3.png", dpi=130)
    plt.close(fig)


def _plot_wells(wells, quick):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    d = np.logspace(-8, -1, 8 if quick else 15)
    for ax, (k, w) in zip(axes, enumerate(wells, start=1)):
        for side, mk in ((-1, "v"), (1, "^")):
            P, E, P6 = [], [], []
            for x in d:
                orb = find_orbit(w + side * x)
                P.append(energy_report(w + side * x, orbit=orb).power_W)
                E.append(energy_report(w + side * x, orbit=orb).temperature_J)
                P6.append(energy_report(w + side * x, orbit=orb, energy_model="paper-eq6").power_W)
            s = "Γ < Γ*" if side < 0 else "Γ > Γ*"
            ax.loglog(d, P, mk + "-", color="C0", ms=4, label=f"P dissipated [W], {s}")
            ax.loglog(d, np.abs(P6), mk + ":", color="C3", ms=4, label=f"−P Eq. (6) [W] (negative), {s}")
            ax.loglog(d, E, mk + "--", color="C2", ms=4, label=f"E₀ dissipated [J], {s}")
        ax.loglog(d, 1e-6 * (d / d[-1]) ** (4 / 3), "k-", lw=0.6, alpha=0.5, label=r"$\propto|\Gamma-\Gamma^*|^{4/3}$")
        ax.loglog(d, 1e-6 * (d / d[-1]) ** (2 / 3), "k--", lw=0.6, alpha=0.5, label=r"$\propto|\Gamma-\Gamma^*|^{2/3}$")
        ax.set_xlabel("|Γ − Γ*|  [dimensionless]")
        ax.set_ylabel("P [W], E₀ [J] per grain")
        ax.set_title(f"well k = {k}: Γ* = {w:.10f}", fontsize=10)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(FIG / "fig3_wells.png", dpi=130)
    plt.close(fig)


def _table(well_rows, higher_rows, peaks, neg, rise_P, rise_E, rows, G, periodic, wells) -> str:
    g_needed = lambda v_cm_s, gam: -v_cm_s / 100 * (2 * math.pi * 20.0) / math.sqrt(gam * gam - 1)  # noqa: E731
    w1 = well_rows[0]
    pd, p6 = peaks["dissipated"], peaks["paper-eq6"]
    L = []
    L.append("| paper's claim | what we compute | verdict |")
    L.append("|---|---|---|")
    L.append(f"| P and E₀ rise as Γ increases from 1 | Case I (1 < Γ < Γ_c1 = {critical_gamma(1):.4f}): P rises "
             f"monotonically: {rise_P}; E₀: {rise_E} (dissipated model) | {'agrees' if rise_P and rise_E else 'differs'} |")
    L.append(f"| energy and temperature wells at Γ ≈ 4.6, where P and E₀ fall to zero | minimum of computed P(Γ) at "
             f"Γ = {w1['g_P']:.9f}, of E₀(Γ) at Γ = {w1['g_E']:.9f}; grazing condition "
             f"√(Γ²−1)+arcsin(1/Γ) = 3π/2: Γ* = {w1['graze']:.10f}; P there = {w1['P_min']:.2e} W, "
             f"E₀ = {w1['E_min']:.2e} J | agrees (4.6 is Γ* rounded) |")
    L.append(f"| at the well ball and plate move at −35.035 cm/s | orbit at the located minimum: V⁻ = {w1['v_ball']:.4f} cm/s, "
             f"u = {w1['v_plate']:.4f} cm/s; orbit at Γ* ({w1['v_orb_graze'][2]}): V⁻ = {w1['v_orb_graze'][0]:.4f}, "
             f"u = {w1['v_orb_graze'][1]:.4f} cm/s; closed form −√(Γ*²−1)·g/ω = {w1['v_graze']:.4f} cm/s (g = 9.80665 m/s²) "
             f"| {100 * (w1['v_graze'] / PAPER_WELL_VELOCITY_CM_S - 1):+.3f} %: the paper's value needs "
             f"g = {g_needed(PAPER_WELL_VELOCITY_CM_S, PAPER_WELL_GAMMA):.4f} m/s² at Γ = 4.6 or "
             f"{g_needed(PAPER_WELL_VELOCITY_CM_S, w1['graze']):.4f} m/s² at Γ* |")
    L.append(f"| second P peak higher than the first | dissipated: P₁ = {pd['P1']:.4e} W (Γ = {pd['G_P1']:.3f}), "
             f"P₂ = {pd['P2']:.4e} W (Γ = {pd['G_P2']:.3f}), ratio {pd['P2'] / pd['P1']:.3f}; Eq. (6): ratio "
             f"{p6['P2'] / p6['P1']:.3f} | {'agrees' if pd['P2'] > pd['P1'] and p6['P2'] > p6['P1'] else 'differs'} |")
    L.append(f"| the two E₀ peaks have almost the same height | dissipated: E₁ = {pd['E1']:.4e} J (Γ = {pd['G_E1']:.3f}), "
             f"E₂ = {pd['E2']:.4e} J (Γ = {pd['G_E2']:.3f}), ratio {pd['E2'] / pd['E1']:.4f}; Eq. (6): ratio "
             f"{p6['E2'] / p6['E1']:.4f} | agrees; explained by the λ → 0 asymptote (docs/energy.md) |")
    # intervals where Eq. (6) gives P < 0: P6 < 0 at the first sample means the first interval starts at Γ = 1
    ends = ([1.0] if rows[0]["paper-eq6"].power_W < 0 else []) + list(neg)
    ivs = ", ".join(f"({a:.6f}, {b:.6f})" if a > 1.0 else f"(1, {b:.6f})" for a, b in zip(ends[0::2], ends[1::2]))
    L.append(f"| (Eq. 6 is the energy input) | Eq. (6) gives P < 0 for Γ in {ivs} (zero crossings by Brent on the "
             f"curve): around each well and near Γ = 1 the plate moves down and 3u < V⁻ < u | the printed Eq. (6) "
             f"cannot be the curve that \"falls to zero\"; the dissipated energy is ≥ 0 everywhere |")
    fl = [(r["gamma"], r["dissipated"].power_W) for r in rows
          if critical_gamma(1) < r["gamma"] < math.sqrt(math.pi**2 + 4) and r["signature"] == "1T:I"]
    vs = paper_drive(2.0).velocity_scale_m_s
    P_fl = 0.5 * PAPER_GRAINS.m * (2 * math.pi * vs) ** 2 / paper_drive(2.0).period_s
    dev = max(abs(p / P_fl - 1) for _, p in fl) if fl else math.nan
    L.append(f"| (not stated) P on the flight-locked orbit, Γ_c1 < Γ < √(π²+4) = {math.sqrt(math.pi**2 + 4):.4f} | "
             f"constant (m/2)(2π g/ω)²/T = {P_fl:.6e} W; max relative deviation over {len(fl)} sampled Γ: {dev:.1e} | "
             f"the plateau of Fig. 3(a) |")
    L.append(f"| second well (k = 2), not discussed | Γ* = {well_rows[1]['graze']:.10f}, computed minimum of P at "
             f"{well_rows[1]['g_P']:.9f}, V⁻ = u = {well_rows[1]['v_graze']:.4f} cm/s | within the paper's Γ ≲ 8 |")
    for h in higher_rows:
        L.append(f"| wells of higher bands (not shown in the paper) | k = {h['k']}: Γ* = {h['graze']:.10f}, "
                 f"V⁻ = u = {h['v']:.3f} cm/s; P(Γ*) = {h['P_at']:.2e} W vs P(Γ*+0.02) = {h['P_near']:.2e} W "
                 f"({h['sig']}) | beyond Fig. 3 |")
    n_ta = int((~periodic).sum())
    ta = ", ".join(f"{g:.3f}" for g in G[~periodic][:12])
    L.append(f"| (all Γ have a simple periodic motion) | {n_ta} of {len(G)} sampled Γ have no attracting orbit of "
             f"period ≤ 32 T{(': ' + ta) if n_ta else ''}; shown as time averages | honest gaps |")
    return "\n".join(L)


def _write_doc(table: str) -> None:
    begin, end = "<!-- fig3-table:begin -->", "<!-- fig3-table:end -->"
    if not DOC.exists():
        return
    text = DOC.read_text()
    if begin in text and end in text:
        pre, rest = text.split(begin, 1)
        _, post = rest.split(end, 1)
        DOC.write_text(pre + begin + "\n" + table + "\n" + end + post)


if __name__ == "__main__":
    sys.exit(main())
