"""Figures (matplotlib): Figs. 1-3 of the paper and the orbit diagrams.

Every function writes one PNG and returns its path.  The figures are made as
:class:`matplotlib.figure.Figure` objects without pyplot, so importing or calling
this module never selects or switches the matplotlib backend (``plt.show()`` in
a notebook keeps working) and opens no window; the ``dynsys`` command line
chooses a non-interactive backend itself.  Axes carry units: Γ is
dimensionless, velocities in cm/s (or g/ω, or m/s), time in plate periods T,
heights in mm, power in W per grain, temperature in J per grain.  Reference
lines (Γc1, Γc2, period doubling, grazing) are computed from the closed forms of
``docs/model.md``, never typed in.
"""

from __future__ import annotations

import math
import os

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from dynsys.model.hybrid import TWO_PI
from dynsys.config.params import Drive, critical_gamma

__all__ = [
    "DPI",
    "CASE_COLORS",
    "reference_gammas",
    "fig1_bifurcation",
    "fig2_trajectories",
    "fig3_energy",
    "stability",
    "return_map",
    "cascade",
    "family_graph",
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


def _save(fig, path) -> str:
    path = os.fspath(path)
    d = os.path.dirname(path)
    if d:
        os.makedirs(d, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


_VEL_UNITS = {"cm/s": 100.0, "m/s": 1.0}


def fig1_bifurcation(sw, path, *, quantity: str = "rebound_velocity", units: str = "cm/s", points: int = 0,
                     drive: Drive | None = None, title: str | None = None) -> str:
    """Fig. 1: bifurcation diagram of a per-impact quantity against Γ.

    Parameters
    ----------
    sw : dynsys.explore.sweeps.SweepResult
    path : str
        PNG file.
    quantity : str, default "rebound_velocity"
        ``rebound_velocity`` (the velocity with which the ball leaves the plate:
        u for an instantaneous collision, V_s = √(Γ²-1) g/ω, Eq. (2), after a
        sticking one — the paper's Fig. 1), ``impact_phase`` (rad),
        ``impact_velocity`` (V⁻, Eq. (4)) or ``relative_velocity`` (V⁻ - u).
    units : {"cm/s", "m/s", "g/omega"}
        Velocity unit of the left axis; the other scale is on the right axis.
    points : int, default 0
        Last impacts per Γ drawn (0: all recorded).
    drive : Drive, optional
        f and g of the SI conversion (default f = 20 Hz, g = 9.80665 m/s²).
    """
    drive = drive or Drive(gamma=2.0)
    y = sw.quantity(quantity)
    if points:
        y = y[:, -points:]
    G = np.broadcast_to(sw.gamma[:, None], y.shape)
    ok = np.broadcast_to(sw.ok[:, None], y.shape)
    with matplotlib.rc_context(_STYLE):
        fig = Figure(figsize=(7.0, 4.3))
        ax = fig.subplots()
        is_phase = quantity == "impact_phase"
        scale = 1.0
        if not is_phase and units != "g/omega":
            scale = drive.velocity_scale_m_s * _VEL_UNITS[units]
        npts = int(ok.sum())
        ms = 0.15 if npts > 2e5 else 0.4
        ax.plot(G[ok], (y * scale)[ok], ",", color="k", ms=ms, alpha=0.6, rasterized=True)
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
        return _save(fig, path)


def fig2_trajectories(tr: dict, path, *, cycles: int = 4, drive_kw: dict | None = None) -> str:
    """Fig. 2: heights of ball (dashed) and plate (solid) against time for Cases I-IV.

    Parameters
    ----------
    tr : dict
        case -> {"gamma", "run" (RunResult with a dense trajectory), "signature",
        "cycles" (plate cycles to show), "period"}; Γ picked by the classifier.
    path : str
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
        fig = Figure(figsize=(7.0, 2.5 * nrow + 0.3))
        axes = fig.subplots(nrow, ncol, squeeze=False)
        for ax, case in zip(axes.flat, cases):
            e = tr[case]
            run = e["run"]
            traj = run.trajectory
            drv = Drive(gamma=e["gamma"], **drive_kw)
            show = e.get("cycles", cycles)
            if traj is None or run.impacts is None or len(run.impacts) == 0:
                ax.text(0.5, 0.5, "no trajectory", transform=ax.transAxes, ha="center")
                continue
            # start the window at the first departure after a sticking collision (or a
            # cycle boundary), so every panel begins the same way
            rec = run.impacts
            t0 = rec.takeoff_time[0]
            if rec.stuck.any():
                t0 = rec.takeoff_time[np.argmax(rec.stuck)]
            t0 = math.floor(t0 / TWO_PI) * TWO_PI
            sel = (traj.time >= t0) & (traj.time <= t0 + show * TWO_PI)
            t = (traj.time[sel] - t0) / TWO_PI
            mm = drv.length_scale_m * 1e3
            ax.plot(t, traj.plate_position[sel] * mm, "-", color="k", lw=1.0, label="plate")
            ax.plot(t, traj.ball_position[sel] * mm, "--", color=CASE_COLORS.get(case, "C0"), lw=1.2,
                    label="sphere")
            imp = (rec.time >= t0) & (rec.time <= t0 + show * TWO_PI)
            ti = (rec.time[imp] - t0) / TWO_PI
            yi = e["gamma"] * np.sin(rec.time[imp]) * mm
            ax.plot(ti[rec.stuck[imp]], yi[rec.stuck[imp]], "o", ms=3.5, mfc="none", mec="k", label="sticking collision")
            ax.plot(ti[~rec.stuck[imp]], yi[~rec.stuck[imp]], "x", ms=4, color="k", label="instantaneous collision")
            ax.set_xlim(0, show)
            i = cases.index(case)
            tag = f"({'abcdefgh'[i]}) " if i < 8 else ""
            ax.set_title(tag + e.get("label", f"Case {case}: Γ = {e['gamma']:.4f}, orbit {e['signature']}"),
                         fontsize=9)
            ax.set_xlabel(r"time $t$ ($T = 1/f$)")
            ax.set_ylabel("height (mm)")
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
        return _save(fig, path)


def fig3_energy(rows: list[dict], path, *, energy_model: str = "dissipated") -> str:
    """Fig. 3: (a) mean power input P per grain (W) and (b) temperature E₀ (J) against Γ.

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
        fig = Figure(figsize=(7.0, 6.4))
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
        return _save(fig, path)


def stability(rows: list[dict], path) -> str:
    """Nontrivial Floquet multiplier λ of the attracting orbit against Γ (λ = ±1 dotted)."""
    with matplotlib.rc_context(_STYLE):
        fig = Figure(figsize=(7.0, 3.6))
        ax = fig.subplots()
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
        return _save(fig, path)


def return_map(rec, path) -> str:
    """Return map φₙ₊₁ against φₙ (impact phases, rad) for each Γ of a :class:`~dynsys.explore.sweeps.LaneRecords`."""
    k = rec.gamma.size
    ncol = min(k, 3)
    nrow = math.ceil(k / ncol)
    with matplotlib.rc_context(_STYLE):
        fig = Figure(figsize=(2.6 * ncol + 0.4, 2.6 * nrow + 0.2))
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
        return _save(fig, path)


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


def cascade(tables, path) -> str | None:
    """The bifurcation cascade as a staircase: one row per orbit family, in Γ order.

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
        fig = Figure(figsize=(7.0, 1.0 + 0.27 * max(n, 4)))
        ax = fig.subplots()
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
        return _save(fig, path)


def family_graph(G, path, *, per_row: int = 5) -> str:
    """Draw an orbit-family graph (networkx): nodes are families, edges bifurcations.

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
        fig = Figure(figsize=(8.0, 0.8 + 1.25 * nrow))
        ax = fig.subplots()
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
        return _save(fig, path)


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


def layer_energy(sw, ball_rows: list[dict], path) -> str:
    """The layer beside the ball: (a) power input P and (b) temperature E₀ per grain against Γ.

    ``sw`` is a :class:`~dynsys.explore.layer_sweeps.LayerSweep` (one curve per (N, e),
    the mean over seeds with the spread of the seeds as error bars); ``ball_rows`` the
    single ball's rows of Fig. 3 (dicts with ``gamma``, ``power_W``, ``temperature_J``),
    drawn in black.  The ball's E₀ uses the paper's closure (Eqs. 7-9) with the scene's
    λ and e; the layer's is measured (½m⟨(v−V)²⟩, time-averaged).
    """
    g = sw.gamma
    P = sw.get("power_input_W")
    E = sw.get("temperature_J")
    with matplotlib.rc_context(_STYLE):
        fig = Figure(figsize=(7.0, 6.4))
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
        return _save(fig, path)
