"""Figures 1 and 2 of docs/ from the embedded default scene (public API only).

Runs ``dynsys/data/paper.toml`` (what ``dynsys paper`` runs) into a temporary
folder, copies Fig. 1 (rebound velocity vs Γ) and Fig. 2 (trajectories of Cases
I-IV, Γ picked by the classifier) to ``docs/figures/``, draws the impact-phase
version of Fig. 1 from the saved sweep, and prints the report and the Case table.

Run: ``python studies/paper_figures.py`` (~2 min on 2 cores).
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile

from dynsys.explore import plot
from dynsys.explore.scenes import default_scene_text, parse_scene, run_scene
from dynsys.explore.sweeps import load_sweep

HERE = os.path.dirname(os.path.abspath(__file__))
FIG_DIR = os.path.join(HERE, "..", "docs", "figures")


def main() -> int:
    os.makedirs(FIG_DIR, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        rep = run_scene(parse_scene(default_scene_text(), "paper.toml"), tmp, progress=False)
        print(rep.summary())
        print("counts:", rep.counts)
        print("work:", rep.work)
        for name in ("fig1_rebound_velocity.png", "fig2_trajectories.png"):
            shutil.copy(os.path.join(tmp, name), os.path.join(FIG_DIR, name))
            print("->", os.path.join("docs", "figures", name))
        sw = load_sweep(os.path.join(tmp, "fig1_rebound_velocity.npz"))
        p = plot.save_figure(plot.fig1_bifurcation(sw, quantity="phase"), os.path.join(FIG_DIR, "fig1_impact_phase.png"))
        print("->", os.path.relpath(p, os.path.join(HERE, "..")))
        with open(os.path.join(tmp, "cases.md"), encoding="utf-8") as f:
            print(f.read())
        picks = rep.results[[k for k in rep.results if k[0] == "case_picks"][0]]
        for case, p in picks.items():
            print(f"Fig. 2 Case {case}: Γ = {p['gamma']:.6f} (middle of the classifier's run "
                  f"[{p['interval'][0]:.4f}, {p['interval'][1]:.4f}], orbit {p['signature']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
