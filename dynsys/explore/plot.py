"""Figures (matplotlib): Figs. 1-3 of the paper, the orbit diagrams, and the figure of each result.

Every function draws into what it is given and returns it, as matplotlib's own functions
do: ``ax=`` (one panel; the Axes is returned) or ``fig=`` (several panels; the Figure is
returned).  Given none, it makes a new figure: through pyplot when the program already
imported pyplot (a notebook, a pyplot script: the figure shows there, on ``plt.show()``),
else as a bare :class:`matplotlib.figure.Figure`; this module never imports pyplot, never
selects or switches the backend and never writes a file.  :func:`save_figure` is the one
thin helper that writes a figure (atomically), used by the command line and the scenes.

The figures of single results are :func:`run_result` (a :class:`~dynsys.RunResult`: its
dense trajectory, else its impacts), :func:`impact_records`, :func:`periodic_orbit`
(height against phase over one period, with the plate), :func:`orbit_diagram` (a
:class:`~dynsys.SweepResult`), :func:`cascade_table` and :func:`energy_cycle`; the records'
``.plot(ax=...)`` calls them.  Axes carry units: Γ is
dimensionless, velocities in cm/s (or g/ω, or m/s), time in plate periods T,
heights in mm, power in W per grain, temperature in J per grain.  Reference
lines (Γc1, Γc2, period doubling, grazing) are computed from the closed forms of
``docs/model.md``, never typed in.
"""

from __future__ import annotations

import functools
import math
import os
import sys
import warnings

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from dynsys.model.hybrid import TWO_PI
from dynsys.config.params import Drive, critical_gamma

__all__ = [
    "DPI",
    "CASE_COLORS",
    "save_figure",
    "new_axes",
    "new_figure",
    "reference_gammas",
    "fig1_bifurcation",
    "fig2_trajectories",
    "fig3_energy",
    "stability",
    "return_map",
    "cascade",
    "family_graph",
    "layer_energy",
    "cascade_points",
    "run_result",
    "impact_records",
    "trajectory",
    "periodic_orbit",
    "orbit_diagram",
    "cascade_table",
    "energy_cycle",
]

DPI: int = 200
"""Resolution of the PNG files, dots per inch."""

CASE_COLORS = {"I": "#1f77b4", "II": "#d62728", "III": "#2ca02c", "IV": "#9467bd", "other": "#7f7f7f"}
"""Colour of each case in every figure."""

_STYLE = {
    "font.size": 10,
    "axes.labelsize": 11,
    "axes.titlesize": 11,
    "legend.fontsize": 9,
    "xtick.direction": "in",
    "ytick.direction": "in",
    "xtick.top": True,
    "ytick.right": True,
    "axes.linewidth": 0.8,
    "savefig.bbox": "tight",
    "savefig.pad_inches": 0.05,
}


def _grazing_gamma(k: int) -> float:
    """Γ* of the grazing condition √(Γ²-1) + arcsin(1/Γ) = (k+½)π (docs/model.md)."""
    from scipy.optimize import brentq

    return brentq(lambda G: math.sqrt(G * G - 1.0) + math.asin(1.0 / G) - (k + 0.5) * math.pi,
                  1.0 + 1e-12, 100.0, xtol=1e-15, rtol=8.9e-16)


def reference_gammas(gmax: float = 11.0) -> list[tuple[float, str, str]]:
    """Computed reference Γ values up to ``gmax``: (Γ, label, kind).

    Γcn = √((nπ)²+1) (loss of sticking), √(n²π²+4) (period doubling of the
    flight-locked orbit), and the grazing points Γ*ₖ.
    """
    out = []
    for n in range(1, 6):
        c = critical_gamma(n)
        if c <= gmax:
            out.append((c, f"$\\Gamma_{{c{n}}}$", "loss-of-sticking"))
        pd = math.sqrt((n * math.pi) ** 2 + 4.0)
        if pd <= gmax:
            out.append((pd, f"PD$_{n}$", "period-doubling"))
    for k in range(1, 5):
        g = _grazing_gamma(k)
        if g <= gmax:
            out.append((g, f"$\\Gamma^*_{k}$", "grazing"))
    return sorted(out)


def _refs(ax, lo, hi, *, labels=True, y=1.0):
    """Vertical lines at the computed reference Γ (:func:`reference_gammas`), labelled on top."""
    styles = {"loss-of-sticking": ("k", ":"), "period-doubling": ("#888888", "--"), "grazing": ("#cc6600", "-.")}
    span = hi - lo
    last, level = -math.inf, 0
    for g, lab, kind in reference_gammas(hi):
        if lo <= g <= hi:
            c, ls = styles[kind]
            ax.axvline(g, color=c, ls=ls, lw=0.7, zorder=0)
            if labels:
                # labels closer than 5 % of the axis alternate between two heights
                level = (1 - level) if g - last < 0.05 * span else 0
                last = g
                ax.text(g, y + 0.055 * level, lab, transform=ax.get_xaxis_transform(), ha="center",
                        va="bottom", fontsize=8, color=c, clip_on=False)


def _figure_of(fig_or_ax):
    """The Figure of a Figure, an Axes or a SubFigure."""
    if isinstance(fig_or_ax, Figure):
        return fig_or_ax
    fig = getattr(fig_or_ax, "figure", None)
    while fig is not None and not isinstance(fig, Figure):  # an Axes of a SubFigure
        fig = getattr(fig, "figure", None)
    if fig is None:
        from dynsys._validate import ParameterError

        raise ParameterError("fig", type(fig_or_ax).__name__, "must be a matplotlib Figure or Axes")
    return fig


def save_figure(fig_or_ax, path, *, dpi: int = DPI, close: bool = False) -> str:
    """Write the figure of ``fig_or_ax`` (a Figure or an Axes) to ``path``; returns the path.

    The format follows the suffix (``.png``, ``.svg``, ``.pdf``); the file is written under a
    temporary name and renamed when complete (:func:`dynsys._io.atomic_path`), its folder made
    if missing; tight bounding box, :data:`DPI` dots per inch.  ``close`` also closes a figure
    pyplot manages (the command line and the scenes, so that figures do not pile up).  The
    only place dynsys writes a figure.
    """
    from dynsys._io import atomic_path

    fig = _figure_of(fig_or_ax)
    path = os.fspath(path)
    d = os.path.dirname(path)
    if d:
        os.makedirs(d, exist_ok=True)
    fmt = os.path.splitext(path)[1].lstrip(".").lower() or None
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format=fmt, bbox_inches="tight", pad_inches=0.05)
    if close:
        plt = sys.modules.get("matplotlib.pyplot")
        if plt is not None:
            plt.close(fig)
    return path


_save = save_figure  # the name the figure modules of other layers' results used


def new_figure(figsize=None) -> Figure:
    """A new figure in this module's style: pyplot's if the program imported pyplot, else a bare one."""
    plt = sys.modules.get("matplotlib.pyplot")
    with matplotlib.rc_context(_STYLE):
        if plt is not None:
            return plt.figure(figsize=figsize)
        return Figure(figsize=figsize)


def new_axes(ax=None, figsize=None):
    """``ax``, or the one Axes of a :func:`new_figure` when ``ax`` is None."""
    if ax is not None:
        return ax
    fig = new_figure(figsize)
    with matplotlib.rc_context(_STYLE):
        return fig.subplots()


def _panel_figure(fig, figsize):
    """``fig`` (drawn into as it is), or a :func:`new_figure` of ``figsize`` when None."""
    return fig if fig is not None else new_figure(figsize)


def _is_path(x) -> bool:
    return isinstance(x, (str, os.PathLike))


def _old_path_form(fn):
    """Accept the former ``fn(data, path, ...)`` call for one release: draw, save, return the path.

    The second positional argument used to be the PNG file; a path there (instead of an Axes
    or a Figure) draws into a new figure, writes it with :func:`save_figure`, warns, and returns
    the path as before.
    """
    @functools.wraps(fn)
    def wrapper(data, *args, **kw):
        target = args[0] if args else kw.get("path")
        if target is not None and _is_path(target):
            kw.pop("path", None)
            return deprecated_path_call(fn.__name__, lambda: fn(data, *args[1:], **kw), target, stacklevel=3)
        return fn(data, *args, **kw)

    return wrapper


def deprecated_path_call(name: str, draw, path, *, stacklevel: int = 2):
    """The former ``fn(..., path)`` form of a figure function: ``draw()`` into a new figure,
    write it to ``path`` with :func:`save_figure` and return the path (None if nothing was
    drawn), with a DeprecationWarning naming the new form."""
    warnings.warn(f"{name}(..., path) is deprecated: draw with {name}(..., ax=...) (or fig=...), which returns "
                  "what it drew, and write that with dynsys.plot.save_figure(drawn, path)",
                  DeprecationWarning, stacklevel=stacklevel + 1)
    drawn = draw()
    if drawn is None:
        return None
    return save_figure(drawn, path, close=True)


_VEL_UNITS = {"cm/s": 100.0, "m/s": 1.0}


@_old_path_form
def fig1_bifurcation(sw, ax=None, *, quantity: str = "rebound_velocity", units: str = "cm/s", points: int = 0,
                     drive: Drive | None = None, title: str | None = None):
    """Fig. 1: bifurcation diagram of a per-impact quantity against Γ; returns the Axes.

    Parameters
    ----------
    sw : dynsys.explore.sweeps.SweepResult
    ax : matplotlib Axes, optional
        Drawn into (a new figure when None).  The velocity's second scale is a secondary
        axis on its right.
    quantity : str, default "rebound_velocity"
        ``rebound_velocity`` (the velocity with which the ball leaves the plate:
        u for an instantaneous collision, V_s = √(Γ²-1) g/ω, Eq. (2), after a
        sticking one — the paper's Fig. 1), ``phase`` (the impact phase, rad; also
        spelled ``impact_phase``), ``impact_velocity`` (V⁻, Eq. (4)) or
        ``relative_velocity`` (V⁻ - u): the names of :data:`dynsys.explore.sweeps.QUANTITIES`.
    units : {"cm/s", "m/s", "g/omega"}
        Velocity unit of the left axis; the other scale is on the right axis.
    points : int, default 0
        Last impacts per Γ drawn (0: all recorded).
    drive : Drive, optional
        f and g of the SI conversion (default f = 20 Hz, g = 9.80665 m/s²).
    """
    from dynsys.explore.sweeps import canonical_quantity

    drive = drive or Drive(gamma=2.0)
    quantity = canonical_quantity(quantity)
    y = sw.quantity(quantity)
    if points:
        y = y[:, -points:]
    G = np.broadcast_to(sw.gamma[:, None], y.shape)
    ok = np.broadcast_to(sw.ok[:, None], y.shape)
    with matplotlib.rc_context(_STYLE):
        ax = new_axes(ax, (7.0, 4.3))
        is_phase = quantity == "phase"
        scale = 1.0
        if not is_phase and units != "g/omega":
            scale = drive.velocity_scale_m_s * _VEL_UNITS[units]
        npts = int(ok.sum())
        ms = 0.15 if npts > 2e5 else 0.4
        ax.plot(G[ok], (y * scale)[ok], ",", color="k", ms=ms, alpha=0.6, rasterized=True)
        if sw.gamma.max() > sw.gamma.min():  # one Γ: matplotlib picks a range around it (no singular limits)
            ax.set_xlim(sw.gamma.min(), sw.gamma.max())
        ax.set_xlabel(r"dimensionless acceleration $\Gamma = 4\pi^2 f^2 A/g$")
        labels = {
            "rebound_velocity": "rebound velocity",
            "impact_velocity": r"pre-collision velocity $V^-$",
            "relative_velocity": r"relative velocity $V^- - u$",
        }
        if is_phase:
            ax.set_ylabel(r"impact phase $2\pi f t_c$ mod $2\pi$ (rad)")
            ax.set_ylim(0, TWO_PI)
            ax.set_yticks(np.arange(0, 2.01, 0.5) * math.pi)
            ax.set_yticklabels(["0", r"$\pi/2$", r"$\pi$", r"$3\pi/2$", r"$2\pi$"])
        else:
            u = {"cm/s": "cm/s", "m/s": "m/s", "g/omega": r"$g/\omega$"}[units]
            ax.set_ylabel(f"{labels[quantity]} ({u})")
            sec = (drive.velocity_scale_m_s * 100.0) if units == "g/omega" else 1.0 / scale
            ax2 = ax.secondary_yaxis("right", functions=(lambda v, s=sec: v * s, lambda v, s=sec: v / s))
            ax2.set_ylabel(f"{labels[quantity]} " + ("(cm/s)" if units == "g/omega" else r"($g/\omega$)"))
            ax.axhline(0.0, color="#bbbbbb", lw=0.5, zorder=0)
        _refs(ax, sw.gamma.min(), sw.gamma.max())
        if title is None:
            title = (f"f = {drive.frequency_hz:g} Hz, g = {drive.g:g} m/s²; last {y.shape[1]} of "
                     f"{sw.transient + sw.n_impacts} impacts per Γ, {sw.gamma.size} values of Γ")
        ax.set_title(title, fontsize=8.5, pad=22)
        return ax


def trajectory(run, ax=None, *, cycles: int | None = 4, drive_kw: dict | None = None, color: str = "C0",
               title: str | None = None, t0: float | None = None):
    """Heights of ball (dashed) and plate (solid) against time for one run; returns the Axes.

    Parameters
    ----------
    run : RunResult
        With a dense trajectory (``simulate(..., dense=n)``).
    ax : matplotlib Axes, optional
    cycles : int or None, default 4
        Plate cycles shown (None: the whole trajectory).
    drive_kw : dict, optional
        ``frequency_hz``, ``g`` of the SI axes (height in mm, time in plate periods T).
    color : str
        Colour of the ball.
    title : str, optional
    t0 : float, optional
        Start of the window, rad (default: the cycle of the first departure after a
        sticking collision, so that panels of different runs begin the same way).
    """
    drive_kw = drive_kw or {}
    with matplotlib.rc_context(_STYLE):
        ax = new_axes(ax, (7.0, 3.0))
        traj = run.trajectory
        if traj is None or run.impacts is None or len(run.impacts) == 0:
            ax.text(0.5, 0.5, "no trajectory (run with dense=...)", transform=ax.transAxes, ha="center")
            return ax
        drv = Drive(gamma=run.gamma, **drive_kw)
        rec = run.impacts
        if t0 is None:
            t0 = rec.takeoff_time[0]
            if rec.stuck.any():
                t0 = rec.takeoff_time[np.argmax(rec.stuck)]
            if not math.isfinite(t0):
                t0 = traj.time[0]
            t0 = math.floor(t0 / TWO_PI) * TWO_PI
        show = cycles if cycles is not None else (traj.time[-1] - t0) / TWO_PI
        sel = (traj.time >= t0) & (traj.time <= t0 + show * TWO_PI)
        t = (traj.time[sel] - t0) / TWO_PI
        mm = drv.length_scale_m * 1e3
        ax.plot(t, traj.plate_position[sel] * mm, "-", color="k", lw=1.0, label="plate")
        ax.plot(t, traj.ball_position[sel] * mm, "--", color=color, lw=1.2, label="sphere")
        imp = (rec.time >= t0) & (rec.time <= t0 + show * TWO_PI)
        ti = (rec.time[imp] - t0) / TWO_PI
        yi = run.gamma * np.sin(rec.time[imp]) * mm  # on the plate: its position Γ sin τ (g/ω²)
        ax.plot(ti[rec.stuck[imp]], yi[rec.stuck[imp]], "o", ms=3.5, mfc="none", mec="k", label="sticking collision")
        ax.plot(ti[~rec.stuck[imp]], yi[~rec.stuck[imp]], "x", ms=4, color="k", label="instantaneous collision")
        ax.set_xlim(0, show)
        ax.set_xlabel(r"time $t$ ($T = 1/f$)")
        ax.set_ylabel("height (mm)")
        if title is not None:
            ax.set_title(title, fontsize=9)
        return ax


@_old_path_form
def fig2_trajectories(tr: dict, fig=None, *, cycles: int = 4, drive_kw: dict | None = None):
    """Fig. 2: heights of ball (dashed) and plate (solid) against time for Cases I-IV; returns the Figure.

    Parameters
    ----------
    tr : dict
        case -> {"gamma", "run" (RunResult with a dense trajectory), "signature",
        "cycles" (plate cycles to show), "period"}; Γ picked by the classifier.
    fig : matplotlib Figure, optional
        Drawn into (one panel per case; a new figure when None).
    cycles : int
        Plate cycles shown when an entry has no ``cycles``.
    drive_kw : dict, optional
        ``frequency_hz``, ``g`` for the SI axes (height in mm, time in T).
    """
    drive_kw = drive_kw or {}
    cases = list(tr)
    n = len(cases)
    ncol = 2 if n > 1 else 1
    nrow = math.ceil(n / ncol)
    with matplotlib.rc_context(_STYLE):
        fig = _panel_figure(fig, (7.0, 2.5 * nrow + 0.3))
        axes = fig.subplots(nrow, ncol, squeeze=False)
        for i, (ax, case) in enumerate(zip(axes.flat, cases)):
            e = tr[case]
            tag = f"({'abcdefgh'[i]}) " if i < 8 else ""
            label = e.get("label", f"Case {case}: Γ = {e['gamma']:.4f}, orbit {e['signature']}")
            trajectory(e["run"], ax, cycles=e.get("cycles", cycles), drive_kw=drive_kw,
                       color=CASE_COLORS.get(case, "C0"), title=tag + label)
        for ax in list(axes.flat)[n:]:
            ax.set_visible(False)
        from matplotlib.lines import Line2D

        handles = [Line2D([], [], color="k", lw=1.0, ls="-"), Line2D([], [], color="0.35", lw=1.2, ls="--"),
                   Line2D([], [], ls="", marker="o", ms=3.5, mfc="none", mec="k"),
                   Line2D([], [], ls="", marker="x", ms=4, color="k")]
        fig.legend(handles, ["plate", "sphere", "sticking collision", "instantaneous collision"],
                   loc="lower center", ncol=4, frameon=False, bbox_to_anchor=(0.5, -0.01))
        f = drive_kw.get("frequency_hz", 20.0)
        how = "" if any("label" in tr[c] for c in cases) else "; Γ of each case chosen by the classifier"
        fig.suptitle(f"Trajectories of the sphere (dashed) and the plate (solid), f = {f:g} Hz{how}", fontsize=9)
        fig.tight_layout(rect=(0, 0.05, 1, 0.97))
        return fig


@_old_path_form
def fig3_energy(rows: list[dict], fig=None, *, energy_model: str = "dissipated"):
    """Fig. 3: (a) mean power input P per grain (W) and (b) temperature E₀ (J) against Γ; returns the Figure.

    ``fig``: drawn into (two panels; a new figure when None).

    ``rows``: dicts with ``gamma``, ``power_W``, ``temperature_J`` (self-consistent
    thermal cycle, :mod:`dynsys.physics.thermal`), ``paper_temperature_J`` (the paper's
    Eq. (9)/(14)/(15)/(16) for the case, NaN where it does not apply),
    ``method`` (periodic-orbit / time-average) and ``case``.
    """
    g = np.array([r["gamma"] for r in rows])
    P = np.array([r["power_W"] for r in rows])
    E = np.array([r["temperature_J"] for r in rows])
    Ep = np.array([r["paper_temperature_J"] for r in rows])
    avg = np.array([r["method"] != "periodic-orbit" for r in rows])
    case = np.array([r["case"] for r in rows])
    def scale(y):
        top = np.nanmax(y) if np.isfinite(y).any() and np.nanmax(y) > 0 else 1.0
        e = int(math.floor(math.log10(top)))
        return 10.0 ** e, e

    sP, eP = scale(P)
    sE, eE = scale(E)
    with matplotlib.rc_context(_STYLE):
        fig = _panel_figure(fig, (7.0, 6.4))
        (a1, a2) = fig.subplots(2, 1, sharex=True)
        for ax, y, s_, lab in ((a1, P / sP, sP, rf"power input $P$ ($10^{{{eP}}}$ W/grain)"),
                               (a2, E / sE, sE, rf"temperature $E_0$ ($10^{{{eE}}}$ J/grain)")):
            ax.plot(g, y, "-", color="k", lw=0.8, zorder=1)
            for c in ("I", "II", "III", "IV", "other"):
                m = (case == c) & ~avg
                if m.any():
                    ax.plot(g[m], y[m], "o", ms=2.2, color=CASE_COLORS[c],
                            label=f"Case {c}" if c != "other" else "other periodic orbit", zorder=2)
            if avg.any():
                ax.plot(g[avg], y[avg], "s", ms=2.2, mfc="none", mec="#555555",
                        label="time average (no periodic orbit)", zorder=2)
            ax.set_ylabel(lab)
            top_all = np.nanmax(y) if ax is a1 else np.nanmax(np.concatenate([y, (Ep / sE)[np.isfinite(Ep)]]))
            ax.set_ylim(0, top_all * 1.1)
            _refs(ax, g.min(), g.max(), labels=ax is a1)
            # wells: local minima of the curve that fall below 5 % of its maximum (located, not typed in)
            top = np.nanmax(y)
            for i in range(1, len(y) - 1):
                if y[i] <= y[i - 1] and y[i] <= y[i + 1] and y[i] < 0.05 * top:
                    left = g[i] > 0.5 * (g.min() + g.max())
                    ax.annotate(f"well (grid min.)\nΓ ≈ {g[i]:.3f}", (g[i], y[i]),
                                xytext=(g[i] + (-0.15 if left else 0.15), 0.3 * top), ha="right" if left else "left",
                                fontsize=7, arrowprops={"arrowstyle": "-", "lw": 0.5, "color": "#555555"})
        fin = np.isfinite(Ep)
        if fin.any():
            a2.plot(g[fin], Ep[fin] / sE, "x", ms=2.5, mew=0.6, color="#cc6600",
                    label="paper's Eq. (9)/(14)/(15)/(16)", zorder=3)
        h1, l1 = a1.get_legend_handles_labels()
        h2, l2 = a2.get_legend_handles_labels()
        extra = [(h, l) for h, l in zip(h2, l2) if l not in l1]
        hh = h1 + [h for h, _ in extra]
        ll = l1 + [l for _, l in extra]
        fig.legend(hh, ll, loc="lower center", ncol=4, frameon=False, fontsize=8, bbox_to_anchor=(0.5, 0.0))
        a1.text(0.99, 0.95, "(a)", transform=a1.transAxes, ha="right", va="top")
        a2.text(0.99, 0.95, "(b)", transform=a2.transAxes, ha="right", va="top")
        a2.set_xlabel(r"dimensionless acceleration $\Gamma$")
        if g.max() > g.min():  # one Γ: matplotlib picks a range around it (no singular limits)
            a2.set_xlim(g.min(), g.max())
        a1.set_title(f"energy per collision: {energy_model}; {len(g)} values of Γ", fontsize=8.5, pad=22)
        fig.tight_layout(rect=(0, 0.07, 1, 1))
        return fig


@_old_path_form
def stability(rows: list[dict], ax=None):
    """Nontrivial Floquet multiplier λ of the attracting orbit against Γ (λ = ±1 dotted); returns the Axes.

    ``rows``: dicts with ``gamma``, ``case`` and ``orbit`` (a PeriodicOrbit), the orbit scan of a scene.
    """
    with matplotlib.rc_context(_STYLE):
        ax = new_axes(ax, (7.0, 3.6))
        for c in ("I", "II", "III", "IV", "other"):
            pts = [(r["gamma"], r["orbit"].multiplier) for r in rows if r["case"] == c and r["orbit"].converged]
            if pts:
                x, y = np.array(pts).T
                ax.plot(x, y, "o", ms=2.2, color=CASE_COLORS[c], label=f"Case {c}" if c != "other" else "other")
        g = [r["gamma"] for r in rows]
        # closed form of the flight-locked period-n orbit (docs/model.md):
        # λ = 1 - sqrt(Γ² - n²π²) from Γcn (λ = 0) to the flip sqrt(n²π² + 4) (λ = -1)
        for n in range(1, 4):
            lo, hi = critical_gamma(n), math.sqrt((n * math.pi) ** 2 + 4.0)
            if lo < max(g):
                x = np.linspace(lo, min(hi, max(g)), 100)
                ax.plot(x, 1.0 - np.sqrt(x * x - (n * math.pi) ** 2), "-", color="k", lw=0.7,
                        label=r"$1-\sqrt{\Gamma^2-n^2\pi^2}$ (flight-locked)" if n == 1 else None, zorder=3)
        for v in (-1.0, 1.0):
            ax.axhline(v, color="k", ls=":", lw=0.7)
        if max(g) > min(g):  # one Γ: matplotlib picks a range around it (no singular limits)
            ax.set_xlim(min(g), max(g))
        ax.set_ylim(-1.3, 1.55)
        _refs(ax, min(g), max(g))
        ax.set_xlabel(r"$\Gamma$")
        ax.set_ylabel(r"multiplier $\lambda = \prod\, d\varphi_{i+1}/d\varphi_i$")
        ax.legend(loc="upper center", ncol=3, frameon=False, fontsize=8)
        return ax


@_old_path_form
def return_map(rec, fig=None):
    """Return map φₙ₊₁ against φₙ (impact phases, rad) for each Γ of a
    :class:`~dynsys.explore.sweeps.LaneRecords` (or a SweepResult); returns the Figure (one panel per Γ)."""
    k = rec.gamma.size
    ncol = min(k, 3)
    nrow = math.ceil(k / ncol)
    with matplotlib.rc_context(_STYLE):
        fig = _panel_figure(fig, (2.6 * ncol + 0.4, 2.6 * nrow + 0.2))
        axes = fig.subplots(nrow, ncol, squeeze=False)
        for i, ax in enumerate(axes.flat):
            if i >= k:
                ax.set_visible(False)
                continue
            ph = rec.phase[i]
            st = rec.stuck[i]
            ax.plot(ph[:-1][~st[:-1]], ph[1:][~st[:-1]], ".", ms=2, color="C3", label="after instantaneous")
            ax.plot(ph[:-1][st[:-1]], ph[1:][st[:-1]], ".", ms=2, color="C0", label="after sticking")
            ax.plot([0, TWO_PI], [0, TWO_PI], ":", color="#999999", lw=0.7)
            ax.set_xlim(0, TWO_PI)
            ax.set_ylim(0, TWO_PI)
            ax.set_title(f"Γ = {rec.gamma[i]:.4g}", fontsize=9)
            ax.set_xlabel(r"$\varphi_n$ (rad)")
            ax.set_ylabel(r"$\varphi_{n+1}$ (rad)")
            ax.set_aspect("equal")
        axes.flat[0].legend(loc="upper left", fontsize=7, frameon=False)
        fig.tight_layout()
        return fig


_KIND_STYLE = {
    "lift-off": ("v", "#7f7f7f"),
    "loss-of-sticking": ("o", "k"),
    "period-doubling": ("s", "C3"),
    "onset-of-sticking": ("^", "C0"),
    "grazing": ("D", "#cc6600"),
}


def _families(t):
    """(signature, Γ_lo, Γ_hi) of a cascade table (object or its JSON form)."""
    fams = t.get("families", []) if isinstance(t, dict) else getattr(t, "families", ())
    out = []
    for f in fams:
        if not isinstance(f, dict):
            f = {"signature": f.signature, "gamma_lo": f.gamma_lo, "gamma_hi": f.gamma_hi}
        out.append((str(f["signature"]), float(f["gamma_lo"]), float(f["gamma_hi"])))
    return out


@_old_path_form
def cascade(tables, ax=None):
    """The bifurcation cascade as a staircase: one row per orbit family, in Γ order; returns the
    Axes (None, drawing nothing, when the tables hold no family and no point).

    Each family of the cascade tables (:func:`dynsys.orbits.bifurcation.cascade`) is a
    bar over its Γ interval, labelled with its signature ``<period>T:<pattern>``;
    each located bifurcation point is a marker (by kind) where one family hands
    over to the next.  Γ is dimensionless.
    """

    tables = [t for t in tables if t is not None]
    fams = [f for t in tables for f in _families(t)]
    pts = sorted((p for t in tables for p in cascade_points(t)), key=lambda p: p["gamma"])
    if not fams and not pts:
        return None
    fams.sort(key=lambda f: f[1])
    n = len(fams)
    with matplotlib.rc_context(_STYLE):
        ax = new_axes(ax, (7.0, 1.0 + 0.27 * max(n, 4)))
        for i, (sig, lo, hi) in enumerate(fams):
            y = -i
            col = "#bbbbbb" if sig == "complex" else "#335577"
            ax.plot([lo, hi], [y, y], "-", color=col, lw=3.0, solid_capstyle="butt")
            ax.text(hi + 0.04, y, sig if len(sig) <= 18 else sig[:16] + "…", va="center", fontsize=7)
        seen = set()
        for p in pts:
            i = min(range(n), key=lambda k: abs(fams[k][1] - p["gamma"])) if n else 0
            y = -i + 0.5 if n else 0
            m, c = _KIND_STYLE.get(p["kind"], ("x", "C7"))
            lab = p["kind"] if p["kind"] not in seen else None
            seen.add(p["kind"])
            ax.plot(p["gamma"], y, m, color=c, mfc="none" if m != "x" else c, ms=5, mew=1.1, label=lab)
        ax.set_yticks([])
        ax.set_xlabel(r"$\Gamma$")
        hi = max([f[2] for f in fams] + [p["gamma"] for p in pts])
        ax.set_xlim(min([1.0] + [f[1] for f in fams]) - 0.1, hi + 0.9)
        ax.set_ylim(-n + 0.3, 1.2)
        ax.grid(axis="x", color="#e5e5e5", lw=0.5)
        ax.legend(loc="lower left", frameon=False, fontsize=8)
        bands = ", ".join(str(t.get("band") if isinstance(t, dict) else getattr(t, "band", "?")) for t in tables)
        ax.set_title(f"bifurcation cascade of the motion from rest, band(s) {bands}: orbit families "
                     "(bars) and the points between them", fontsize=8.5)
        return ax


@_old_path_form
def family_graph(G, ax=None, *, per_row: int = 5):
    """Draw an orbit-family graph (networkx): nodes are families, edges bifurcations; returns the Axes.

    Nodes (``signature``, Γ interval ``gamma_lo``-``gamma_hi`` as produced by
    :func:`dynsys.orbits.bifurcation.family_graph`) are laid out in Γ order, snaking over
    rows of ``per_row`` nodes; edges carry the bifurcation kind and its Γ.
    """
    import networkx as nx

    def lo_of(n):
        a = G.nodes[n]
        return float(a.get("gamma_lo", a.get("lo", 0.0)))

    order = sorted(G.nodes, key=lo_of)
    pos = {}
    for i, n in enumerate(order):
        r, c = divmod(i, per_row)
        x = c if r % 2 == 0 else per_row - 1 - c
        pos[n] = (float(x), -1.35 * r)
    nrow = (len(order) - 1) // per_row + 1
    with matplotlib.rc_context(_STYLE):
        ax = new_axes(ax, (8.0, 0.8 + 1.25 * nrow))
        labels = {}
        colors = []
        for n in G.nodes:
            a = G.nodes[n]
            sig = str(a.get("signature", n))
            if len(sig) > 14:
                sig = sig[:13] + "…"
            lo, hi = a.get("gamma_lo"), a.get("gamma_hi")
            labels[n] = sig + (f"\n{float(lo):.4f}–{float(hi):.4f}" if lo is not None and hi is not None else "")
            colors.append("#eeeeee" if a.get("complex") else "#e8f0fa")
        # boxes sized to their text: labels with a bbox instead of fixed-size node markers
        for n, col in zip(G.nodes, colors):
            x, y = pos[n]
            ax.text(x, y, labels[n], ha="center", va="center", fontsize=6.5, zorder=3,
                    bbox={"boxstyle": "round,pad=0.4", "fc": col, "ec": "#334466", "lw": 0.8})
        ecol = [_KIND_STYLE.get(a.get("kind"), ("", "C7"))[1] for _, _, a in G.edges(data=True)]
        nx.draw_networkx_edges(G, pos, ax=ax, arrows=True, arrowsize=9, node_size=2600, node_shape="s",
                               edge_color=ecol, width=1.1)
        for u, v, a in G.edges(data=True):
            (x0, y0), (x1, y1) = pos[u], pos[v]
            txt = str(a.get("kind", ""))
            if a.get("gamma") is not None:
                txt += f"\nΓ = {float(a['gamma']):.5f}"
            if abs(y0 - y1) < 1e-9:  # same row: label above the arrow
                ax.text(0.5 * (x0 + x1), y0 + 0.16, txt, ha="center", va="bottom", fontsize=5.5)
            else:  # row change: label beside the vertical arrow
                ax.text(x0 + 0.08, 0.5 * (y0 + y1), txt, ha="left", va="center", fontsize=5.5)
        ax.set_xlim(-0.6, per_row - 0.4)
        ax.set_ylim(-1.35 * (nrow - 1) - 0.45, 0.55)
        ax.set_axis_off()
        ax.set_title("orbit families (node: signature and Γ interval) and the bifurcations between them "
                     "(edges, in Γ order)", fontsize=8.5)
        return ax


def cascade_points(table) -> list[dict]:
    """Points of a cascade table as dicts (accepts the JSON form or objects with attributes)."""
    if table is None:
        return []
    if hasattr(table, "to_dict"):
        table = table.to_dict()
    pts = table.get("points", []) if isinstance(table, dict) else getattr(table, "points", table)
    out = []
    for p in pts:
        if not isinstance(p, dict):
            p = {k: getattr(p, k) for k in ("gamma", "kind", "before", "after")}
        out.append(p)
    return out


def layer_energy(sw, ball_rows: list[dict] = (), fig=None):
    """The layer beside the ball: (a) power input P and (b) temperature E₀ per grain against Γ;
    returns the Figure (``fig``: drawn into, a new figure when None).

    ``sw`` is a :class:`~dynsys.explore.layer_sweeps.LayerSweep` (one curve per (N, e),
    the mean over seeds with the spread of the seeds as error bars); ``ball_rows`` the
    single ball's rows of Fig. 3 (dicts with ``gamma``, ``power_W``, ``temperature_J``),
    drawn in black.  The ball's E₀ uses the paper's closure (Eqs. 7-9) with the scene's
    λ and e; the layer's is measured (½m⟨(v−V)²⟩, time-averaged).
    """
    if _is_path(fig):  # the former layer_energy(sw, ball_rows, path)
        return deprecated_path_call("layer_energy", lambda: layer_energy(sw, ball_rows), fig)
    g = sw.gamma
    P = sw.get("power_input_W")
    E = sw.get("temperature_J")
    with matplotlib.rc_context(_STYLE):
        fig = _panel_figure(fig, (7.0, 6.4))
        a1, a2 = fig.subplots(2, 1, sharex=True)
        if ball_rows:
            bg = np.array([r["gamma"] for r in ball_rows])
            a1.plot(bg, [r["power_W"] for r in ball_rows], "-", color="k", lw=0.9, label="single ball (Fig. 3)")
            a2.plot(bg, [r["temperature_J"] for r in ball_rows], "-", color="k", lw=0.9,
                    label="single ball, paper's closure")
        colors = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf", "#7f7f7f")
        k = 0
        for j, n in enumerate(sw.n_grains):
            for m, e in enumerate(sw.e):
                c = colors[k % len(colors)]
                k += 1
                for ax, y in ((a1, P[:, j, m, :]), (a2, E[:, j, m, :])):
                    mean = np.nanmean(y, axis=1) if y.shape[1] > 1 else y[:, 0]
                    err = np.nanstd(y, axis=1) if y.shape[1] > 1 else None
                    ax.errorbar(g, mean, yerr=err, fmt="o-", ms=2.4, lw=0.7, color=c, capsize=1.5,
                                label=f"layer N = {int(n)}, e = {e:g}")
        a1.set_ylabel("power input $P$ (W/grain)")
        a2.set_ylabel("temperature $E_0$ (J/grain)")
        a2.set_yscale("symlog", linthresh=1e-16)
        for ax in (a1, a2):
            _refs(ax, g.min(), g.max(), labels=ax is a1)
        a2.set_xlabel(r"dimensionless acceleration $\Gamma$")
        a2.set_xlim(g.min(), g.max())
        h, lab = a1.get_legend_handles_labels()
        fig.legend(h, lab, loc="lower center", ncol=3, frameon=False, fontsize=7.5, bbox_to_anchor=(0.5, 0.0))
        st = sw.settings
        a1.set_title(f"1-D event-driven column: r = {st.get('restitution', 0.0):g}, t_c = {st.get('contact_time', '1e-05')} s, "
                     f"{st.get('cycles', '')} cycles, {sw.seed.size} seed(s)", fontsize=8, pad=22)
        fig.tight_layout(rect=(0, 0.1, 1, 1))
        return fig


# -----------------------------------------------------------------------------
# the figure of one result (the records' .plot(ax=...): dynsys._results.draw)
# -----------------------------------------------------------------------------

_KIND_MARKERS = {0: ("x", "k", "I: instantaneous"), 1: ("o", "C0", "S: sticks"), 2: ("^", "C3", "C: chatter begins"),
                 3: (".", "C1", "c: hop of a chatter")}


def impact_records(rec, ax=None, *, title: str | None = None):
    """Impacts in the impact plane: phase mod 2π (rad) against the landing relative velocity
    w⁻ = V⁻ − u (g/ω), one marker per kind (I, S, C, c); returns the Axes."""
    with matplotlib.rc_context(_STYLE):
        ax = new_axes(ax, (5.5, 4.0))
        kind = np.asarray(rec.kind)
        for k, (m, c, lab) in _KIND_MARKERS.items():
            sel = kind == k
            if sel.any():
                ax.plot(rec.phase[sel], rec.v_rel[sel], m, ms=3.5, color=c, mfc="none" if m == "o" else c,
                        ls="", label=lab)
        ax.set_xlim(0, TWO_PI)
        ax.set_xticks(np.arange(0, 2.01, 0.5) * math.pi)
        ax.set_xticklabels(["0", r"$\pi/2$", r"$\pi$", r"$3\pi/2$", r"$2\pi$"])
        ax.set_xlabel(r"impact phase $\varphi$ mod $2\pi$ (rad)")
        ax.set_ylabel(r"landing relative velocity $w^- = V^- - u$ ($g/\omega$)")
        if len(rec):
            ax.legend(loc="best", fontsize=7, frameon=False)
        ax.set_title(title if title is not None else f"{len(rec)} impact{'s' if len(rec) != 1 else ''}",
                     fontsize=9)
        return ax


def run_result(res, ax=None, *, cycles: int | None = None, drive_kw: dict | None = None, what: str = "auto"):
    """A :class:`~dynsys.RunResult`: its dense trajectory (heights of ball and plate against
    time, :func:`trajectory`) when it has one, else its impacts (:func:`impact_records`);
    returns the Axes.

    ``what``: ``"auto"``, ``"trajectory"`` or ``"impacts"``; ``cycles``: plate cycles of the
    trajectory shown (None: all of it).
    """
    from dynsys._validate import check_choice

    what = check_choice("what", what, ("auto", "trajectory", "impacts"))
    head = f"Γ = {res.gamma:.6g}, engine {res.engine or '?'}, {res.status}"
    if what == "trajectory" or (what == "auto" and res.trajectory is not None):
        return trajectory(res, ax, cycles=cycles, drive_kw=drive_kw, title=head)
    return impact_records(res.impacts, ax, title=f"{head}: {len(res.impacts)} impacts")


def periodic_orbit(orbit, ax=None, *, periods: int = 1, samples: int = 200, drive=None):
    """A periodic orbit over ``periods`` periods with the plate: heights against the plate phase; returns the Axes.

    The curve is a dense run of the orbit's own engine (``orbit.solver``, else the engine it
    names, built for its effects) from its first impact state, so every effect the orbit
    was solved with is drawn (restitution's hops, drag); the impacts of the orbit are marked
    by kind.  Heights in g/ω² (mm with a ``drive``), the phase ωt in rad from the start of the
    cycle of the first impact.  An orbit that did not converge draws its status.
    """
    from dynsys._validate import check_positive_int
    from dynsys.engines.protocol import get_engine
    from dynsys.model.records import Start

    periods = check_positive_int("periods", periods)
    samples = check_positive_int("samples", samples)
    with matplotlib.rc_context(_STYLE):
        ax = new_axes(ax, (7.0, 3.4))
        if not orbit.converged or not len(orbit.impacts):
            ax.text(0.5, 0.5, f"no periodic orbit: {orbit.status}", transform=ax.transAxes, ha="center")
            ax.set_title(f"Γ = {orbit.gamma:.6g}: {orbit.message[:90]}", fontsize=8)
            return ax
        eng = orbit.solver if orbit.solver is not None else get_engine(orbit.engine, effects=orbit.effects)
        rec = orbit.impacts
        phi0, w0 = float(rec.phase[0]), float(rec.v_rel[0])
        start = Start(phase=phi0, height=0.0, velocity=w0 if w0 < 0.0 else 0.0)
        span = TWO_PI * orbit.period * periods
        # one period as transient, so that the samples begin with the flight that ends at the
        # first recorded impact (a dense run samples it), and the stick after it is drawn too
        per = len(rec) + int(np.sum(orbit.hops))
        run = eng.run(orbit.gamma, n_impacts=periods * per + 2, transient=per, start=start, dense=samples,
                      max_cycles=orbit.period * (periods + 1) + 2)
        scale, unit = 1.0, r"$g/\omega^2$"
        if drive is not None:
            scale, unit = drive.length_scale_m * 1e3, "mm"
        t0 = TWO_PI * orbit.period  # the run's first period was its transient
        phi0 = phi0 + t0
        traj = run.trajectory
        if traj is not None:
            pad = TWO_PI / samples  # one sample beyond each end: the curve reaches the end impacts
            sel = (traj.time >= phi0 - pad) & (traj.time <= phi0 + span + pad)
            x = traj.time[sel] - t0
            ax.plot(x, traj.plate_position[sel] * scale, "-", color="k", lw=1.0, label="plate")
            ax.plot(x, traj.ball_position[sel] * scale, "--", color="C0", lw=1.2, label="ball")
        times = np.concatenate([rec.cycle * TWO_PI + rec.phase + p * TWO_PI * orbit.period for p in range(periods)])
        kinds = np.tile(np.asarray(rec.kind), periods)
        for k, (m, c, lab) in _KIND_MARKERS.items():
            s_ = kinds == k
            if s_.any():
                ax.plot(times[s_], orbit.gamma * np.sin(times[s_]) * scale, m, ms=4, color=c,
                        mfc="none" if m == "o" else c, ls="", label=lab)
        ax.set_xlim(phi0 - t0, phi0 - t0 + span)
        ax.set_xlabel(r"plate phase $\omega t$ (rad)")
        ax.set_ylabel(f"height ({unit})")
        eff = "" if orbit.effects.is_paper else ", " + ", ".join(orbit.effects.selected)
        ax.set_title(f"{orbit.signature} at Γ = {orbit.gamma:.6g} (engine {orbit.engine}{eff}); "
                     f"|μ|max = {orbit.spectral_radius:.4g}", fontsize=9)
        ax.legend(loc="upper right", fontsize=7, frameon=False)
        return ax


def orbit_diagram(sw, ax=None, **kw):
    """A :class:`~dynsys.SweepResult` as an orbit diagram against Γ (:func:`fig1_bifurcation`,
    keywords passed on); returns the Axes."""
    return fig1_bifurcation(sw, ax, **kw)


def cascade_table(table, ax=None):
    """A :class:`~dynsys.CascadeTable` as the staircase of :func:`cascade`; returns the Axes
    (an empty one, saying so, for a table without families or points)."""
    drawn = cascade([table], ax)
    if drawn is None:
        ax = new_axes(ax, (7.0, 2.0))
        ax.text(0.5, 0.5, f"band {table.band}: no family and no point ({table.status})", transform=ax.transAxes,
                ha="center")
        return ax
    return drawn


def energy_cycle(rep, ax=None):
    """An :class:`~dynsys.physics.energy.EnergyReport`: the energy ΔE each collision of the period
    takes from the plate (J per grain) at its impact phase, stuck collisions filled; for a time
    average, the histogram of ΔE over the run.  Returns the Axes."""
    with matplotlib.rc_context(_STYLE):
        ax = new_axes(ax, (6.0, 3.6))
        head = (f"Γ = {rep.gamma:.6g}, {rep.signature} (Case {rep.case}): P = {rep.power_W:.4g} W, "
                f"E₀ = {rep.temperature_J:.4g} J per grain")
        if rep.periodic and rep.cycle is not None:
            c, p = rep.cycle, rep.power
            dE = np.asarray(p.delta_E_J)
            ax.vlines(c.phase, 0.0, dE, color="C0", lw=1.2)
            ax.plot(c.phase[c.stuck], dE[c.stuck], "o", color="C0", ms=5, label="sticks after")
            ax.plot(c.phase[~c.stuck], dE[~c.stuck], "o", color="C0", mfc="none", ms=5, label="leaves at once")
            ax.axhline(0.0, color="#bbbbbb", lw=0.6)
            ax.set_xlim(0, TWO_PI)
            ax.set_xticks(np.arange(0, 2.01, 0.5) * math.pi)
            ax.set_xticklabels(["0", r"$\pi/2$", r"$\pi$", r"$3\pi/2$", r"$2\pi$"])
            ax.set_xlabel(r"impact phase $\varphi$ (rad)")
            ax.set_ylabel(r"energy per collision $\Delta E$ (J/grain)")
            ax.legend(loc="best", fontsize=7, frameon=False)
        elif rep.power is not None and len(getattr(rep.power, "delta_E_J", ())):
            ax.hist(np.asarray(rep.power.delta_E_J), bins=50, color="C0")
            ax.set_xlabel(r"energy per collision $\Delta E$ (J/grain)")
            ax.set_ylabel("collisions")
            head += f"; time average over {rep.power.n_collisions} collisions"
        else:
            ax.text(0.5, 0.5, f"no energy computed: {rep.status}", transform=ax.transAxes, ha="center")
        ax.set_title(head, fontsize=8.5)
        return ax
