"""Figures of continuation: branch diagrams, loci and the (Γ, r) chart.

Every figure function takes the result and ``ax=`` (a new figure when None) and returns the
Axes it drew into; the ``*_diagram``/``*_figure`` helpers only write them to a file.

* :func:`plot_branches` / :func:`plot_branch` (``Branch.plot``): branches
  (:class:`dynsys.orbits.branch.Branch`) in (parameter, φ or w⁻) — every impact of each
  orbit, segment by segment (a branch continued through nonsmooth events and switched at
  flips), stable parts solid, unstable parts dashed, special points marked — over a
  brute-force orbit diagram (the attractor followed along the parameter,
  :func:`dynsys.orbits.diagrams.attractor_diagram`); :func:`branch_diagram` writes it;
* :func:`plot_locus` (``Locus.plot``): a locus in (second parameter, Γ);
* :func:`plot_chart` (``Chart.plot``): the (Γ, r) chart (:class:`dynsys.explore.chart.Chart`):
  the fold and flip loci, the chattering and grazing boundaries, the accumulation of the
  cascade, the regions labelled; :func:`chart_figure` writes it.

Velocities in g/ω; Γ and r dimensionless.  No backend is selected here.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["plot_branches", "plot_branch", "plot_locus", "plot_chart", "branch_diagram", "chart_figure",
           "SPECIAL_MARKERS"]

SPECIAL_MARKERS: dict[str, tuple[str, str]] = {
    "fold": ("s", "tab:orange"), "flip": ("o", "tab:blue"), "neimark-sacker": ("D", "tab:purple"),
    "loss-of-sticking": ("^", "tab:green"), "onset-of-sticking": ("v", "tab:green"), "grazing": ("x", "tab:red"),
    "chatter-onset": ("P", "tab:brown"), "chatter-end": ("X", "tab:brown"), "pattern-change": ("*", "tab:gray"),
    "branch-point": ("d", "tab:blue"),
}
"""Special-point kind -> (marker, colour) of the figures (range ends are not marked)."""


def _save(fig, path) -> str:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return str(path)


def _runs(mask):
    """(start, stop) index pairs of the runs of equal values of a boolean array."""
    if len(mask) == 0:
        return []
    cut = np.flatnonzero(np.diff(mask.astype(np.int8))) + 1
    edges = np.concatenate([[0], cut, [len(mask)]])
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def plot_branches(branches, ax=None, *, diagram=None, y: str = "phase", title: str = ""):
    """Branches over a brute-force orbit diagram, drawn into ``ax`` (a new figure when None); returns the Axes.

    Parameters
    ----------
    branches : sequence of Branch
        In one parameter (their ``parameter`` must agree).  A branch of several segments (continued
        through nonsmooth events, switched at flips) is drawn segment by segment, each labelled with
        its signature.
    ax : matplotlib.axes.Axes, optional
    diagram : list, optional
        ``attractor_diagram(..., with_phases=True)`` output ``[(p, w⁻, letters, phases)]``
        drawn as grey dots beneath (chattering steps in red).
    y : {"phase", "velocity"}
        The impact phase (rad, wrapped to (-π, π]: the orbits of a fold meet at
        φ = 0) or the landing relative velocity w⁻ (g/ω; the period-1 orbits of both
        sides of the r > 0 fold share one w⁻, so the phase tells them apart).
    title : str
    """
    import matplotlib.pyplot as plt

    from dynsys._validate import check_choice

    check_choice("y", y, ("phase", "velocity"))

    def wrap(a):
        a = np.asarray(a, dtype=float)
        return a - 2.0 * np.pi * np.floor((a + np.pi) / (2.0 * np.pi)) if y == "phase" else a

    if ax is None:
        _, ax = plt.subplots(figsize=(9, 5.5))
    if diagram:
        for item in diagram:
            p, ws, ks = item[:3]
            vals = wrap(item[3]) if (y == "phase" and len(item) > 3) else ws
            if len(vals) == 0 or (y == "phase" and len(item) < 4):
                continue
            c = np.array([k == "C" for k in ks]) if ks else np.zeros(len(vals), bool)
            ax.plot(np.full(np.count_nonzero(~c), p), vals[~c], ".", ms=1.0, color="0.6", zorder=1)
            if c.any():
                ax.plot(np.full(np.count_nonzero(c), p), vals[c], ".", ms=1.0, color="tab:red", alpha=0.5, zorder=1)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    seen, colour_of = set(), {}
    parameter = None
    for br in branches:
        parameter = br.parameter
        V_all = wrap(br.impact_phases) if y == "phase" else np.asarray(br.impact_velocities, dtype=float)
        segs = getattr(br, "segments", ()) or ()
        pieces = [(s.start, s.stop, s.signature, s.m) for s in segs] or [(0, len(br), br.signature, V_all.shape[1])]
        for start, stop, sig, m in pieces:
            col = colour_of.setdefault(sig, colours[len(colour_of) % len(colours)])
            V = V_all[start:stop, :m]
            vals = np.asarray(br.values[start:stop], dtype=float)
            st = np.asarray(br.stable[start:stop], dtype=bool)
            for a, b in _runs(st):
                stable = bool(st[a])
                lo = max(a - 1, 0)  # join the pieces where stability changes
                for k in range(V.shape[1]):
                    yk = V[lo:b, k].copy()
                    xk = vals[lo:b].copy()
                    if y == "phase" and len(yk) > 1:
                        # break the line where the wrapped phase jumps across ±π
                        jump = np.flatnonzero(np.abs(np.diff(yk)) > np.pi) + 1
                        yk, xk = np.insert(yk, jump, np.nan), np.insert(xk, jump, np.nan)
                    ax.plot(xk, yk, "-" if stable else "--", color=col, lw=1.2 if stable else 0.9,
                            zorder=3, label=(sig if k == 0 and sig not in seen else None))
                    seen.add(sig)
        for sp in br.special_points:
            if sp.kind == "range-end":
                continue
            mk, mc = SPECIAL_MARKERS.get(sp.kind, ("*", "k"))
            lab = sp.kind if sp.kind not in seen else None
            seen.add(sp.kind)
            ax.plot([sp.parameter], [wrap(sp.state[0]) if y == "phase" else sp.state[1]], mk, color=mc, ms=6,
                    mfc="none" if mk not in "xXP+" else mc, zorder=4, label=lab)
    ax.set_xlabel({"gamma": "Γ", "restitution": "restitution r", "drag": "drag coefficient (SI)"}.get(parameter,
                                                                                                      "parameter"))
    ax.set_ylabel("impact phase φ (rad, wrapped to (-π, π])" if y == "phase" else
                  "landing relative velocity w⁻ (g/ω)")
    ax.set_title(title or "branches (solid: stable, dashed: unstable) over the attractor followed from a start "
                          "(grey; red: chattering)", fontsize=9)
    ax.legend(fontsize=7, loc="best", ncol=2)
    return ax


def plot_branch(branch, ax=None, **kw):
    """One branch (:meth:`dynsys.orbits.branch.Branch.plot`): :func:`plot_branches` of it; returns the Axes."""
    return plot_branches([branch], ax, **kw)


def branch_diagram(branches, path, *, diagram=None, y: str = "phase", title: str = "") -> str:
    """Write :func:`plot_branches` to ``path`` (PNG); returns the file written."""
    ax = plot_branches(branches, None, diagram=diagram, y=y, title=title)
    return _save(ax.figure, path)


def plot_locus(locus, ax=None, *, color=None, label=None):
    """A fold, flip or nonsmooth locus in (second parameter, Γ) (:meth:`dynsys.orbits.loci.Locus.plot`);
    its codimension-two ends marked; returns the Axes."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 5))
    colour = color or {"fold": "tab:orange", "flip": "tab:blue"}.get(locus.kind, "tab:red")
    ax.plot(locus.values, locus.gamma, color=colour, lw=1.2, label=label or f"{locus.kind} of {locus.signature}")
    for e in locus.ends:
        if e.kind != "range-end" and "Γ = " in e.detail:
            ax.plot([e.parameter], [float(e.detail.split("Γ = ")[-1].split(",")[0])], "x", color="k", ms=6)
    ax.set_xlabel({"restitution": "restitution r"}.get(locus.parameter, f"{locus.parameter} (SI)"))
    ax.set_ylabel("Γ")
    return ax


def plot_chart(chart, ax=None, *, title: str = ""):
    """The (Γ, r) chart drawn into ``ax`` (a new figure when None): loci, boundaries, regions (r on the
    horizontal axis, Γ vertical); returns the Axes (:meth:`dynsys.explore.chart.Chart.plot`)."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(8, 6))
    lo, hi = chart.restitution_range
    flips = sorted((L for L in chart.loci if L.kind == "flip"), key=lambda L: L.period)
    fold = next((L for L in chart.loci if L.kind == "fold"), None)
    if fold is not None:
        ax.plot(fold.restitution, fold.gamma, color="tab:orange", lw=1.6, label="fold of the period-1 orbit")
    for L in flips:
        ax.plot(L.restitution, L.gamma, color="tab:blue", lw=1.2 if L.period == 1 else 0.9,
                label="flip loci (period 1, 2, 4, ... doubles)" if L is flips[0] else None)
        for e in L.ends:
            if e.kind != "range-end":
                g = float(e.detail.split("Γ = ")[-1].split(",")[0]) if "Γ = " in e.detail else None
                if g is not None:
                    ax.plot([e.parameter], [g], "x", color="tab:red", ms=6)
    ch = chart.chattering
    r_c, g_c = np.asarray(ch["r"], float), np.asarray(ch["gamma"], float)
    ok = np.isfinite(g_c)
    if ok.any():
        ax.plot(r_c[ok], g_c[ok], "-", color="tab:brown", lw=1.4, label="chattering boundary (end of the 1T:C orbit)")
        ax.fill_between(r_c[ok], 1.0, g_c[ok], color="tab:brown", alpha=0.08)
    gz = chart.grazing
    r_g, g_g = np.asarray(gz["r"], float), np.asarray(gz["gamma"], float)
    graz = np.array([k == "grazing" for k in gz["kind"]]) & np.isfinite(g_g)
    if graz.any():
        ax.plot(r_g[graz], g_g[graz], "x-", color="tab:red", lw=1.0, ms=4,
                label="grazing end of the bouncing orbit")
    styles = {"chatter-end": ("tab:brown", "-", "chattering boundary: continued locus (to r = 0: loss of sticking)"),
              "grazing": ("tab:purple", "-", None)}
    for B in getattr(chart, "boundaries", ()):
        col, ls, lab = styles.get(B.kind, ("tab:gray", "-", None))
        if B.kind == "grazing":
            lab = (f"grazing of {B.signature}" + (" (band 1: Γ*_1 at r = 0)" if "C" in B.pattern else
                                                   " (lower end of the bouncing orbit)"))
        ax.plot(B.values, B.gamma, ls, color=col if "C" in B.pattern or B.kind != "grazing" else "tab:red",
                lw=1.1, alpha=0.9, label=lab)
    for c in getattr(chart, "codim2", ()):
        if math.isfinite(c.get("gamma", math.nan)):
            ax.plot([c["r"]], [c["gamma"]], "o" if c["kind"] == "crossing" else "*", color="k", ms=5,
                    mfc="none" if c["kind"] == "crossing" else "k")
    acc = chart.accumulation
    if acc["r"]:
        ax.plot(acc["r"], acc["gamma"], ":", color="k", lw=1.2, label="accumulation Γ∞ (estimated from the loci)")
    # labels of the regions at the middle of the range
    rm = 0.5 * (lo + hi)
    levels = []
    if fold is not None and fold.at(rm):
        levels.append(fold.at(rm)[0])
    else:
        levels.append(1.0)
    for L in flips:
        g = L.at(rm)
        if g:
            levels.append(g[0])
    names = ["period 1"] + [f"period {2 * L.period}" for L in flips]
    for k in range(len(levels) - 1):
        if levels[k + 1] - levels[k] > 0.04:
            ax.text(rm, 0.5 * (levels[k] + levels[k + 1]), names[k], fontsize=8, ha="center", va="center")
    if acc["r"]:
        i = int(np.argmin(np.abs(np.asarray(acc["r"]) - rm)))
        ax.text(acc["r"][i], acc["gamma"][i] + 0.15, "chaos (cascade reached)", fontsize=8, ha="center")
    if ok.any():
        i = int(np.argmin(np.abs(r_c - rm)))
        ax.text(r_c[i], 1.0 + 0.25 * (g_c[i] - 1.0), "chattering orbit exists", fontsize=8, ha="center",
                color="tab:brown")
    bounds = getattr(chart, "boundaries", ())
    ax.set_xlim(min([lo] + [float(np.min(B.values)) for B in bounds]), hi)
    ax.set_ylim(1.0, max(3.5, float(np.nanmax(g_c)) + 0.2 if ok.any() else 3.5,
                         max((float(np.max(L.gamma)) for L in chart.loci), default=3.0) + 0.2,
                         max((float(np.max(B.gamma)) for B in bounds), default=3.0) + 0.2))
    ax.set_xlabel("restitution r")
    ax.set_ylabel("Γ")
    ax.set_title(title or "(Γ, r) chart of the ball with restitution: loci by two-parameter continuation", fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    return ax


def chart_figure(chart, path, *, title: str = "") -> str:
    """Write :func:`plot_chart` to ``path`` (PNG); returns the file written."""
    return _save(plot_chart(chart, None, title=title).figure, path)
