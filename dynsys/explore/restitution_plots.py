"""Figures of the ball with restitution r > 0 (used by the restitution scene and studies).

* :func:`gamma_diagram`: attractor over Γ at fixed r, the located flips marked;
* :func:`r_diagram`: attractor over r at fixed Γ;
* :func:`collapse`: the located flips Γ_k(r) of the period-1 cascade against r,
  with the closed form Γ_pd(r) and the paper's r = 0 flip sqrt(π² + 4).

Inputs come from :func:`dynsys.orbits.diagrams.attractor_diagram` and
:func:`dynsys.cascade` with restitution.  Velocities in g/ω, Γ dimensionless.  Each draws into
``ax`` (a new figure when None, :func:`dynsys.explore.plot.new_axes`) and returns the Axes; files
are written by :func:`dynsys.explore.plot.save_figure` (the former ``path`` argument still works
for one release, with a DeprecationWarning).
"""

from __future__ import annotations

import numpy as np

from dynsys.explore.plot import _is_path, _old_path_form, deprecated_path_call, new_axes

__all__ = ["gamma_diagram", "r_diagram", "collapse"]


def _scatter(ax, data, xlabel):
    for p, ws, ks in data:
        if len(ws) == 0:
            continue
        c = np.array([k == "C" for k in ks])
        ax.plot(np.full(np.count_nonzero(~c), p), ws[~c], ",", color="k", alpha=0.6)
        if c.any():
            ax.plot(np.full(np.count_nonzero(c), p), ws[c], ".", ms=1, color="tab:red")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("landing relative velocity w⁻ (g/ω)")


def gamma_diagram(data, cascade, ax=None):
    """Attractor over Γ (``attractor_diagram`` output) at r = ``cascade.restitution``; returns the Axes."""
    if _is_path(ax):  # the former gamma_diagram(data, cascade, path)
        return deprecated_path_call("gamma_diagram", lambda: gamma_diagram(data, cascade), ax)
    ax = new_axes(ax, (8, 5))
    _scatter(ax, data, "Γ")
    for p in cascade.points:
        if p.kind == "period-doubling":
            ax.axvline(p.gamma, color="tab:blue", lw=0.5, alpha=0.5)
    ax.set_title(f"r = {cascade.effects.restitution:g}: period doubling of the period-1 orbit into chaos "
                 "(blue: located flips; red: chattering)", fontsize=10)
    ax.figure.tight_layout()
    return ax


def r_diagram(data, gamma, ax=None):
    """Attractor over r at fixed Γ; returns the Axes."""
    if _is_path(ax):  # the former r_diagram(data, gamma, path)
        return deprecated_path_call("r_diagram", lambda: r_diagram(data, gamma), ax)
    ax = new_axes(ax, (8, 5))
    _scatter(ax, data, "restitution r")
    ax.set_title(f"Γ = {gamma:g}: attractor against r (red: chattering steps)")
    ax.figure.tight_layout()
    return ax


@_old_path_form
def collapse(cascades, ax=None, max_levels: int = 6):
    """The period-1 cascade against r: birth, flips Γ_k(r) and end, with the paper's r = 0 points.

    ``cascades`` maps r -> :class:`dynsys.CascadeTable` (r > 0).
    As r -> 0 the birth (a saddle-node, or a grazing where the orbit becomes a
    genuine flight) tends to the paper's loss of sticking, the first flip to
    sqrt(π² + 4), and the end of the cascade (a flight of the last branch grazes the
    plate; past it the orbit chatters) to the paper's onset of sticking; the further
    flips disappear (``docs/restitution.md``).  Returns the Axes.
    """
    from dynsys.orbits.bifurcation import loss_of_sticking_gamma, onset_of_sticking_gamma, period_doubling_gamma
    from dynsys.orbits.closed_forms import flip_gamma

    rs = sorted(cascades)
    ax = new_axes(ax, (8, 5.5))
    for k in range(max_levels):
        xs, ys = [], []
        for r in rs:
            f = [p.gamma for p in cascades[r].points if p.kind == "period-doubling"]
            if len(f) > k:
                xs.append(r)
                ys.append(f[k])
        ax.plot(xs, ys, "o-", ms=3, label=f"flip {2 ** k}→{2 ** (k + 1)}")
    # the cascade table's non-flip points: the birth enters the seed's family from "none" (a fold)
    # or "other" (a grazing); the end of the last branch leaves to "other"
    for which, mk, lab in (("before", "v", "birth (saddle-node or grazing)"),
                           ("after", "^", "end of the last branch (a grazing: past it the orbit chatters)")):
        pts = [(r, p.gamma) for r in rs for p in cascades[r].points
               if p.kind != "period-doubling" and getattr(p, which) in ("none", "other")]
        if pts:
            ax.plot(*zip(*pts), mk + "--", color="0.4", ms=4, lw=0.7, label=lab)
    rr = np.concatenate([[0.0], np.geomspace(min(rs), max(rs), 200)])
    ax.plot(rr, [flip_gamma(x) for x in rr], "k:", lw=0.8, label="closed form Γ_pd(r)")
    ax.plot([0.0], [period_doubling_gamma(1)], "k*", ms=12, label="r = 0: the paper's flip √(π²+4)")
    ax.plot([0.0], [onset_of_sticking_gamma(1)], "kx", ms=10, label="r = 0: onset of sticking (2T)")
    ax.plot([0.0], [loss_of_sticking_gamma(1)], "k+", ms=12, label="r = 0: loss of sticking (1T)")
    ax.set_xscale("symlog", linthresh=min(rs))
    ax.set_xlabel("restitution r (symlog)")
    ax.set_ylabel("Γ")
    ax.set_title("the period-1 cascade with restitution, and its r → 0 limit")
    ax.legend(fontsize=7)
    ax.figure.tight_layout()
    return ax
