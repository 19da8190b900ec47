"""The scaling law: E₀ against λ and e (log-log), with its two asymptotes.

Writes docs/figures/scaling.png and the slope table between the markers in
docs/energy.md.  Uses only the public API; runtime a few seconds.

    python studies/scaling.py

For one orbit of each of the paper's Cases I-IV (Γ = 2.0, 4.0, 5.5, 6.9 with the
paper's f = 20 Hz) the per-collision energies and intervals are fixed by the
dynamics (they do not depend on the grains except through m), so E₀ is a
function of λ and e only through the thermal cycle:

* λ ≪ (1 − e²) v₀ Δ:  E₀ → λ/((1 − e²)γ T_p) Σ_k √(m ΔE_k/2)     (slope 1 in λ, −1 in 1−e²)
* λ ≫ (1 − e²) v₀ T_p: E₀ → (m/2) (λ P/(m (1 − e²)γ))^{2/3}       (slope 2/3, −2/3)
"""

from __future__ import annotations

import math
import pathlib
import sys

import numpy as np

from dynsys import PAPER_GRAINS
from dynsys.config.params import paper_drive
from dynsys.physics.energy import energy_report
from dynsys.physics.thermal import asymptotic_correction, asymptotic_temperature, thermal_cycle, weak_cooling_temperature

ROOT = pathlib.Path(__file__).resolve().parents[1]
FIG = ROOT / "docs" / "figures"
DOC = ROOT / "docs" / "energy.md"
CASE_GAMMAS = {"I": 2.0, "II": 4.0, "III": 5.5, "IV": 6.9}


def slope(x, y):
    """Least-squares slope of log y against log x."""
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def main() -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lams = np.logspace(-10, 2, 49)  # m
    one_m_e2 = np.logspace(-4, 0, 41)  # 1 − e², e from 0.99995 to 0
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    rows = []
    for c, (case, G) in enumerate(CASE_GAMMAS.items()):
        rep = energy_report(G)
        if rep.case != case:
            print(f"warning: Γ = {G} is {rep.case} ({rep.signature}), not Case {case}", file=sys.stderr)
        dE = rep.power.delta_E_J
        dt = paper_drive(G).time_to_si(rep.cycle.interval)
        Tp, P = rep.power.period_s, rep.power_W
        E = np.array([thermal_cycle(dE, dt, grains=PAPER_GRAINS.replace(lam=x)).temperature_J for x in lams])
        small = np.array([asymptotic_temperature(dE, Tp, grains=PAPER_GRAINS.replace(lam=x)) for x in lams])
        large = np.array([weak_cooling_temperature(P, grains=PAPER_GRAINS.replace(lam=x)) for x in lams])
        col = f"C{c}"
        ax = axes[0]
        ax.loglog(lams, E, "-", color=col, label=f"Case {case} (Γ = {G}, {rep.signature})")
        ax.loglog(lams, small, "--", color=col, lw=0.8)
        ax.loglog(lams, large, ":", color=col, lw=0.8)
        # relative error of the asymptote with and without the λ² correction
        corr = np.array([asymptotic_correction(dt, grains=PAPER_GRAINS.replace(lam=x)) for x in lams])
        m = lams < 1e-4
        axes[2].loglog(lams[m], np.abs(E[m] / small[m] - 1), "-", color=col, label=f"Case {case}: |E₀/asymptote − 1|")
        axes[2].loglog(lams[m], np.abs((E[m] - small[m] - corr[m]) / small[m]), "--", color=col,
                       label=f"Case {case}: with λ² term")
        # against 1 − e² at the paper's λ
        es = np.sqrt(1 - one_m_e2)
        Ee = np.array([thermal_cycle(dE, dt, grains=PAPER_GRAINS.replace(e=float(e))).temperature_J for e in es])
        axes[1].loglog(one_m_e2, Ee, "-", color=col, label=f"Case {case}")
        axes[1].loglog(one_m_e2, [asymptotic_temperature(dE, Tp, grains=PAPER_GRAINS.replace(e=float(e))) for e in es],
                       "--", color=col, lw=0.8)
        v0 = float(np.max(rep.thermal.v_plus_m_s))
        lam_c = (1 - PAPER_GRAINS.e**2) * v0 * Tp
        rows.append(dict(case=case, G=G, sig=rep.signature, s_small=slope(lams[lams < 1e-7], E[lams < 1e-7]),
                         s_large=slope(lams[lams > 10], E[lams > 10]),
                         s_e=slope(one_m_e2[one_m_e2 > 1e-2], Ee[one_m_e2 > 1e-2]),
                         ratio=rep.temperature_J / rep.asymptotic_temperature_J, lam_c=lam_c,
                         paper=(rep.paper.temperature_J / rep.temperature_J) if rep.paper and rep.paper.applicable
                         else math.nan))
    ax = axes[0]
    ax.axvline(PAPER_GRAINS.lam, color="0.5", lw=0.8, ls="-.")
    ax.text(PAPER_GRAINS.lam, ax.get_ylim()[0] * 10, " paper's λ", fontsize=7, color="0.4")
    ax.set_xlabel("λ, mean grain separation  [m]")
    ax.set_ylabel("E₀ per grain  [J]")
    ax.set_title("(a) E₀ vs λ (e = 0.95); dashed: λ→0 asymptote, dotted: λ→∞", fontsize=9)
    ax.legend(fontsize=7)
    axes[1].set_xlabel("1 − e²  [dimensionless]")
    axes[1].set_ylabel("E₀ per grain  [J]")
    axes[1].set_title("(b) E₀ vs 1 − e² (λ = 1 µm); dashed: λ/(1−e²) asymptote", fontsize=9)
    axes[1].legend(fontsize=7)
    axes[2].set_xlabel("λ  [m]")
    axes[2].set_ylabel("relative error  [dimensionless]")
    axes[2].set_title("(c) small-λ asymptote: error O(λ), with the λ² term O(λ²)", fontsize=9)
    axes[2].legend(fontsize=6)
    for a in axes:
        a.grid(alpha=0.3, which="both")
    fig.tight_layout()
    FIG.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIG / "scaling.png", dpi=130)
    plt.close(fig)

    L = ["| case | Γ | orbit | slope dlnE₀/dlnλ, λ < 1e-7 m | slope, λ > 10 m | slope dlnE₀/dln(1−e²) | "
         "E₀/asymptote at λ = 1 µm | crossover (1−e²)v₀T_p [m] | paper's formula / cycle |",
         "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        L.append(f"| {r['case']} | {r['G']} | {r['sig']} | {r['s_small']:.5f} | {r['s_large']:.4f} | {r['s_e']:.4f} | "
                 f"{r['ratio']:.5f} | {r['lam_c']:.3g} | {r['paper']:.4f} |")
    table = "\n".join(L)
    begin, end = "<!-- scaling-table:begin -->", "<!-- scaling-table:end -->"
    if DOC.exists():
        text = DOC.read_text()
        if begin in text and end in text:
            pre, rest = text.split(begin, 1)
            _, post = rest.split(end, 1)
            DOC.write_text(pre + begin + "\n" + table + "\n" + end + post)
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
