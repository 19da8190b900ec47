"""Figures of coexisting attractors: basin images, censuses, attractors followed in Γ, across a path.

Functions of (result, ax) that draw into the Axes (or Figure) given, or a new one, and return
what they drew (no file written: :func:`dynsys.plot.save_figure` writes it); the records' own
``.plot(ax=None)`` call them:

* :func:`basin_plot` (``BasinImage.plot``): a basin image (:func:`dynsys.basins`) with each
  attractor drawn on it;
* :func:`census_plot` (``AttractorCensus.plot``): the attractors of a census in the impact plane
  (φ, w⁻);
* :func:`censuses_plot`: the basin fractions of several censuses against Γ (stacked bars);
* :func:`hysteresis_plot` (``HysteresisDiagram.plot``): every branch of
  :func:`dynsys.orbits.diagrams.hysteresis_diagram`, up and down, with the coexistence shaded;
* :func:`across_plot` (``AttractorsAcross.plot``): the fractions against the parameter (stacked
  area, one colour per attractor followed) and the attractors' diagram (periodic orbits as
  lines, chaotic sets as point clouds) sharing the parameter axis.

The former ``*_figure(result, path)`` forms still draw and write the file, with a
DeprecationWarning (one release).

Drawing an attractor on a basin image: the image's axes are the take-off phase and the
take-off relative velocity of a start; an impact (φ, w⁻) of an attractor whose law is
``I`` is followed by exactly such a take-off, at φ with velocity ``-r w⁻``, and one
whose law is ``S``/``C`` by a take-off at rest at tau_s.  Those take-off points are the
attractor's own points in the image's coordinates (a start there repeats the
attractor), so each lies in its own basin.  Figures are
:class:`matplotlib.figure.Figure` objects (no pyplot: no backend is selected).  Units:
phases rad, velocities g/ω, Γ dimensionless.
"""

from __future__ import annotations

import math

import matplotlib
import matplotlib.patches
import numpy as np

from dynsys.explore.plot import _STYLE, _old_path_form, new_axes, new_figure

__all__ = ["ATTRACTOR_COLORS", "UNRESOLVED_COLOR", "FAMILY_COLORS", "MAX_FAMILIES", "takeoff_points", "basin_plot",
           "census_plot", "censuses_plot", "hysteresis_plot", "across_plot", "attractor_plot", "basin_figure", "census_figure",
           "censuses_figure", "hysteresis_figure"]

ATTRACTOR_COLORS = ("#4e79a7", "#f28e2b", "#59a14f", "#e15759", "#b07aa1", "#76b7b2", "#edc948", "#9c755f",
                    "#ff9da7", "#bab0ac")
"""Colour of the attractor with label k (cycled): basins, points and legend entries."""

UNRESOLVED_COLOR = "#ffffff"
"""Colour of the unresolved pixels (white)."""


def _color(k: int) -> str:
    return ATTRACTOR_COLORS[k % len(ATTRACTOR_COLORS)]


def _label(a) -> str:
    sig = a.signature if len(a.signature) <= 22 else a.signature[:19] + "…"
    if a.orbit is not None:
        mu = max(abs(complex(z)) for z in a.multipliers)
        extra = f"|μ|max {mu:.3g}"
    elif a.lyapunov is not None:
        extra = f"λ₁ {a.lyapunov.exponents[0]:.3g}"
    else:
        extra = ""
    kind = "" if a.kind == a.signature else f"{a.kind}, "
    return f"{sig} ({kind}{extra}): {a.fraction:.1%}"


def takeoff_points(attractor, gamma: float, r: float) -> np.ndarray:
    """(2, n) take-off points (phase rad, relative velocity g/ω) of an attractor's states
    (:meth:`dynsys.orbits.census.Attractor.takeoff_points`)."""
    return attractor.takeoff_points(gamma, r)


def basin_plot(image, ax=None, *, title: str | None = None):
    """The basin image with each attractor's take-off points drawn on it; returns the Axes.

    Parameters
    ----------
    image : BasinImage
        From :func:`dynsys.basins` (or reloaded: ``BasinImage.from_dict``).
    ax : optional
        The matplotlib Axes to draw into (a new figure when None).
    title : str, optional
        Default: Γ, r and the pixel count.
    """
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    atts = image.attractors
    k = len(atts)
    colors = [UNRESOLVED_COLOR] + [_color(i) for i in range(k)]
    cmap = ListedColormap(colors)
    norm = BoundaryNorm(np.arange(-1.5, k + 0.5, 1.0), cmap.N)
    r = image.effects.restitution
    with matplotlib.rc_context(_STYLE):
        ax = new_axes(ax, (7.6, 6.4))
        dp = (image.phase[-1] - image.phase[0]) / max(1, image.phase.size - 1) if image.phase.size > 1 else 1.0
        dv = (image.velocity[-1] - image.velocity[0]) / max(1, image.velocity.size - 1) \
            if image.velocity.size > 1 else 1.0
        ext = (image.phase[0] - dp / 2, image.phase[-1] + dp / 2, image.velocity[0] - dv / 2,
               image.velocity[-1] + dv / 2)
        ax.imshow(image.labels.T, origin="lower", extent=ext, aspect="auto", cmap=cmap, norm=norm,
                  interpolation="nearest")
        handles = []
        for a in atts:
            pts = takeoff_points(a, image.gamma, r)
            inside = ((pts[0] >= ext[0]) & (pts[0] <= ext[1]) & (pts[1] >= ext[2]) & (pts[1] <= ext[3]))
            many = pts.shape[1] > 60
            ax.plot(pts[0][inside], pts[1][inside], "." if many else "o", ms=2.5 if many else 5,
                    color="k" if many else _color(a.label), mec="k", mew=0.6, alpha=0.5 if many else 1.0,
                    clip_on=True)
            handles.append(Patch(facecolor=_color(a.label), edgecolor="0.3", label=_label(a)))
        unres = float(np.count_nonzero(image.labels < 0)) / max(1, image.labels.size)
        handles.append(Patch(facecolor=UNRESOLVED_COLOR, edgecolor="0.3", label=f"unresolved: {unres:.1%}"))
        handles.append(Line2D([], [], ls="", marker="o", mfc="w", mec="k", label="the attractors' take-off points"))
        ax.set_xlabel("take-off phase φ₀ (rad)")
        ax.set_ylabel("take-off relative velocity w₀ (g/ω)")
        ax.set_xlim(ext[0], ext[1])
        ax.set_ylim(ext[2], ext[3])
        if title is None:
            n, m = image.labels.shape
            title = (f"basins at Γ = {image.gamma:g}, r = {r:g}: {n}×{m} starts, ≤ {image.n_steps} map steps each "
                     f"({image.engine})")
        ax.set_title(title, fontsize=10)
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncols=2, fontsize=7,
                  frameon=False)
        return ax


def census_plot(census, ax=None, *, title: str | None = None):
    """The attractors of a census in the impact plane (phase, w⁻), with their basin fractions; returns the Axes."""
    with matplotlib.rc_context(_STYLE):
        ax = new_axes(ax, (7.2, 5.2))
        for a in census.attractors:
            s = a.sample
            many = s.shape[1] > 60
            ax.plot(s[0], s[1], "." if many else "o", ms=1.5 if many else 6, color=_color(a.label),
                    mec="k" if not many else _color(a.label), mew=0.5, label=_label(a))
        ax.set_xlim(0.0, 2.0 * math.pi)
        ax.set_xlabel("impact phase φ (rad)")
        ax.set_ylabel("landing relative velocity w⁻ (g/ω)")
        if title is None:
            title = (f"attractors at Γ = {census.gamma:g}, r = {census.effects.restitution:g} "
                     f"({census.n_starts} starts; unresolved {census.unresolved_fraction:.1%})")
        ax.set_title(title, fontsize=10)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncols=2, fontsize=7, frameon=False, markerscale=2)
        return ax


FAMILY_COLORS = {"chattering": "#3b3b3b", "chaotic": "#b07aa1", "quasi-periodic": "#d3d3d3",
                 "other periodic orbits": "#9c755f"}
"""Fixed colours of the families every scan shows (the periodic signatures take :data:`ATTRACTOR_COLORS`)."""

MAX_FAMILIES: int = 8
"""Periodic signatures given their own colour in a scan figure (by total basin fraction); the rest are
drawn as "other periodic orbits"."""


def censuses_plot(censuses, ax=None):
    """One census: :func:`census_plot`; several: their basin fractions against Γ (stacked bars); returns the Axes.

    Orbits through a chatter are one family, ``"chattering"``
    (:func:`dynsys.orbits.diagrams.family`); the :data:`MAX_FAMILIES` periodic signatures with
    the largest total fraction have their own colour, the others are "other periodic orbits".
    """
    censuses = list(censuses)
    if len(censuses) == 1:
        return census_plot(censuses[0], ax)
    from dynsys.orbits.diagrams import family

    total: dict = {}
    for c in censuses:
        for a in c.attractors:
            f = family(a.signature)
            total[f] = total.get(f, 0.0) + a.fraction
    fixed = [f for f in ("chattering", "chaotic", "quasi-periodic") if f in total]
    per = sorted((f for f in total if f not in fixed), key=lambda f: -total[f])
    own, rest = per[:MAX_FAMILIES], per[MAX_FAMILIES:]

    def key(sig):
        f = family(sig)
        return "other periodic orbits" if f in rest else f

    order = fixed + own + (["other periodic orbits"] if rest else []) + ["unresolved"]
    palette = [c for c in ATTRACTOR_COLORS if c not in FAMILY_COLORS.values()]
    colors = {**{f: palette[i % len(palette)] for i, f in enumerate(own)}, **FAMILY_COLORS,
              "unresolved": UNRESOLVED_COLOR}
    gam = np.array([c.gamma for c in censuses])
    many = len(censuses) > 12
    with matplotlib.rc_context(_STYLE):
        ax = new_axes(ax, (8.4, 4.4))
        x = gam if many else np.arange(len(censuses))
        width = float(np.min(np.diff(np.sort(gam)))) if many else 0.8
        bottom = np.zeros(len(censuses))
        for f in order:
            h = np.array([c.unresolved_fraction if f == "unresolved" else
                          sum(a.fraction for a in c.attractors if key(a.signature) == f) for c in censuses])
            ax.bar(x, h, bottom=bottom, width=width, color=colors[f], edgecolor="0.3" if not many else "none",
                   lw=0.5, label=f if len(f) <= 22 else f[:21] + "…")
            bottom += h
        if not many:
            ax.set_xticks(x, [f"{c.gamma:g}" for c in censuses])
        ax.set_xlabel("Γ")
        ax.set_ylabel("basin fraction (share of the starts)")
        ax.set_ylim(0.0, 1.0)
        ax.set_title(f"coexisting attractors, r = {censuses[0].effects.restitution:g} "
                     f"({censuses[0].n_starts} starts per Γ; orbits through a chatter as one family)", fontsize=9)
        ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=7, frameon=False)
        return ax


def hysteresis_plot(diagram, ax=None, *, fig=None, title: str | None = None):
    """Every branch of a hysteresis diagram, and the attractor each holds at each Γ; returns the Figure
    (or, given ``ax``, the top panel alone drawn into it, and that Axes).

    Top: the kept landing velocities w⁻ (g/ω) against Γ, one colour per branch (up from
    each attractor of the lowest Γ, down from each of the highest), chatters marked;
    bottom: one row per branch, coloured by the family of its attractor at each Γ
    (:func:`dynsys.orbits.diagrams.family`); grey bands where the branches differ
    (attractors coexist).
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from dynsys.orbits.diagrams import family

    g = diagram.gammas
    step = float(np.min(np.diff(g))) if g.size > 1 else 1.0
    fams = []
    for b in diagram.branches:
        for sig in b.signatures:
            f = family(sig)
            if f not in fams and f != "failed":
                fams.append(f)
    fam_color = {f: _color(i + 3) for i, f in enumerate(fams)}
    fam_color.update({"chattering": "#333333", "quasi-periodic": "#bbbbbb", "unresolved": "#eeeeee"})
    with matplotlib.rc_context(_STYLE):
        given = ax
        if ax is None:
            fig = fig if fig is not None else new_figure((8.0, 6.4))
            ax, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=(3.0, 1.0))
        else:
            fig, ax2 = ax.figure, None
        for c in diagram.coexistence():
            for a_ in (ax, ax2) if ax2 is not None else (ax,):
                a_.axvspan(c["gamma"][0] - step / 2, c["gamma"][1] + step / 2, color="0.92", lw=0, zorder=0)
        nb = len(diagram.branches)
        leg = []
        for k, b in enumerate(diagram.branches):
            col = _color(k)
            off = (k - (nb - 1) / 2) * 0.6 * step / max(1, nb)
            xs, ys, xc, yc = [], [], [], []
            for gg, ws, ks in zip(b.gammas, b.velocities, b.letters):
                if len(ws) == 0:
                    continue
                # the law at a kept state is the letter of the step from it (the next letter)
                chat = np.array([c == "C" for c in ks[1:]] + [False])
                xs.append(np.full(ws.size, gg + off))
                ys.append(ws)
                xc.append(np.full(int(chat.sum()), gg + off))
                yc.append(ws[chat])
            arrow = "↑" if b.direction == "up" else "↓"
            if xs:
                ax.plot(np.concatenate(xs), np.concatenate(ys), ".", ms=1.2, color=col)
                ax.plot(np.concatenate(xc), np.concatenate(yc), "x", ms=2.5, mew=0.6, color="k")
            leg.append(Line2D([], [], ls="", marker="o", ms=4, color=col,
                              label=f"{arrow} {b.direction} from {b.origin[:18]}"))
            for gg, sig in zip(b.gammas, b.signatures) if ax2 is not None else ():
                f = family(sig)
                ax2.add_patch(matplotlib.patches.Rectangle((gg - step / 2, k - 0.4), step, 0.8, lw=0,
                                                           color=fam_color.get(f, "w")))
        leg.append(Line2D([], [], ls="", marker="x", ms=4, color="k", label="the impact chatters (C)"))
        ax.set_ylabel("landing relative velocity w⁻ (g/ω)")
        ax.legend(handles=leg, fontsize=7, loc="lower left")
        if ax2 is None:
            ax.set_xlabel("Γ")
            ax.set_title(title or f"r = {diagram.effects.restitution:g}: attractors followed up and down", fontsize=10)
            return given
        ax2.set_ylim(-0.6, nb - 0.4)
        ticks = [("↑ " if b.direction == "up" else "↓ ") + b.origin[:12] for b in diagram.branches]
        ax2.set_yticks(range(nb), ticks, fontsize=7)
        ax2.set_xlim(g[0] - step, g[-1] + step)
        ax2.set_xlabel("Γ")
        handles = [Patch(color=fam_color[f], label=f if len(f) <= 16 else f[:15] + "…") for f in fams]
        ax2.legend(handles=handles + [Patch(color="0.92", label="coexistence")], fontsize=7,
                   ncols=min(6, len(handles) + 1), loc="upper center", bbox_to_anchor=(0.5, -0.45), frameon=False)
        if title is None:
            title = (f"r = {diagram.effects.restitution:g}: the attractors of Γ = {g[0]:g} followed up, "
                     f"those of Γ = {g[-1]:g} down ({diagram.engine})")
        ax.set_title(title, fontsize=10)
        fig.set_layout_engine("constrained")
        return fig


def across_plot(res, ax=None, *, title: str | None = None, quantity: str = "relative_velocity"):
    """Fractions against the parameter and the attractors' diagram of an :class:`AttractorsAcross`.

    With ``ax`` None: a Figure of two panels sharing the parameter axis — above, each attractor
    followed (a track) as a band of its basin fraction, stacked, the unresolved share on top;
    below, the attractors at each value (periodic orbits as lines through their points,
    chaotic and quasi-periodic sets as point clouds) in the landing velocity w⁻ (g/ω; or the
    impact phase with ``quantity="phase"``); births and deaths refined onto bifurcations
    marked.  With an Axes: the stacked fractions there and the diagram on its twin y-axis (one
    set of axes); returns that Axes.
    """
    from dynsys.orbits.diagrams import family

    vals = np.asarray(res.values, dtype=float)
    order = np.argsort(vals)
    x = vals[order]
    F = res.fractions()[order]
    name = "Γ" if res.parameter == "gamma" else "r"
    colors = {t.id: _track_color(t, k, family) for k, t in enumerate(res.tracks)}
    with matplotlib.rc_context(_STYLE):
        if ax is None:
            fig = new_figure((8.4, 7.0))
            top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(1.0, 1.3))
            out = fig
        else:
            top, bottom, out = ax, ax.twinx(), ax
        ys = [F[:, j] for j in range(len(res.tracks))] + [F[:, -1]]
        labels = [f"#{t.id} {t.signature[:16]}" for t in res.tracks] + ["unresolved"]
        cols = [colors[t.id] for t in res.tracks] + ["#ffffff"]
        top.stackplot(x, *ys, colors=cols, edgecolor="0.4", linewidth=0.3, alpha=0.85 if ax is not None else 1.0)
        top.set_ylim(0.0, 1.0)
        top.set_xlim(x[0], x[-1])
        top.set_ylabel("basin fraction")
        for e in res.events:
            if e.refined is not None and e.kind == "birth":
                top.axvline(e.refined["parameter"], color="k", lw=0.6, ls=":")
        key = 1 if quantity != "phase" else 0
        for k, (v, c, ids) in enumerate(zip(res.values, res.censuses, res.ids)):
            for a in c.attractors:
                col = colors.get(ids.get(a.label), "0.5")
                s = a.sample
                if not s.size:
                    continue
                if a.orbit is None:
                    y = s[key][:: max(1, s.shape[1] // 400)]
                    bottom.plot(np.full(y.size, v), y, ".", ms=0.8, color=col, alpha=0.5)
        for t in res.tracks:  # orbits as lines: each point of the orbit (sorted) joined across values
            xs, pts = [], []
            for k, lab in enumerate(t.labels):
                if lab is None:
                    continue
                a = res.censuses[k].attractor(lab)
                if a.orbit is None:
                    continue
                xs.append(res.values[k])
                pts.append(np.sort(a.sample[key]))
            if not xs:
                continue
            m = min(p.size for p in pts)
            P = np.array([p[:m] for p in pts])
            srt = np.argsort(xs)
            bottom.plot(np.asarray(xs)[srt], P[srt], "-", lw=1.0, color=colors[t.id], marker="o", ms=2)
        bottom.set_ylabel("impact phase φ (rad)" if key == 0 else "landing relative velocity w⁻ (g/ω)")
        (bottom if ax is None else top).set_xlabel(name)
        if title is None:
            fixed = (f"r = {res.effects.restitution:g}" if res.parameter == "gamma" else f"Γ = {res.gamma:g}")
            title = (f"attractors across {name} at {fixed}: {len(res.tracks)} followed, "
                     f"{len(res.of_kind('birth'))} births ({res.censuses[0].n_starts} starts per value)")
        top.set_title(title, fontsize=9)
        handles = [matplotlib.patches.Patch(facecolor=c, edgecolor="0.4", label=lab)
                   for c, lab in zip(cols, labels)][:24]
        top.legend(handles=handles, loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=6, frameon=False)
        if ax is None:
            fig.set_layout_engine("constrained")
    return out


def _track_color(t, k, family):
    if t.kind in FAMILY_COLORS and t.kind != "chattering":
        return FAMILY_COLORS[t.kind]
    if "C" in t.signature.partition(":")[2]:  # the chattering family: greys
        return ("#3b3b3b", "#5a5a5a", "#7a7a7a", "#999999")[k % 4]
    return _color(k)


basin_figure = _old_path_form(basin_plot)
census_figure = _old_path_form(census_plot)
censuses_figure = _old_path_form(censuses_plot)
hysteresis_figure = _old_path_form(hysteresis_plot)


def attractor_plot(attractor, ax=None):
    """One attractor's states in the impact plane (phase rad, w⁻ g/ω); returns the Axes."""
    with matplotlib.rc_context(_STYLE):
        ax = new_axes(ax, (6.0, 4.0))
        s = attractor.sample
        many = s.shape[1] > 60
        ax.plot(s[0], s[1], "." if many else "o", ms=1.5 if many else 6, color=_color(attractor.label),
                mec="k" if not many else _color(attractor.label), mew=0.5, label=_label(attractor))
        ax.set_xlim(0.0, 2.0 * math.pi)
        ax.set_xlabel("impact phase φ (rad)")
        ax.set_ylabel("landing relative velocity w⁻ (g/ω)")
        ax.legend(fontsize=7, frameon=False)
        return ax
