"""Tests of dynsys.explore.plot: reference lines computed right, figures written with units."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynsys import simulate
from dynsys.step.flight import Flight
from dynsys.model.hybrid import takeoff_phase
from dynsys.explore import plot
from dynsys.explore import sweeps as sw
from dynsys.model.hybrid import TWO_PI


def test_reference_gammas_are_the_model_events():
    refs = {lab: g for g, lab, _ in plot.reference_gammas(8.0)}
    # grazing Γ*_1: the take-off flight returns to the plate exactly at the window end
    # tau_e + 2π with zero relative velocity (docs/model.md); checked with the
    # closed-form flight of dynsys.step.flight (tolerances: the flight's gap and rate are
    # O(10) sums evaluated in double, 1e-12 absolute)
    g = refs["$\\Gamma^*_1$"]
    ts = takeoff_phase(g)
    fl = Flight(g, ts)
    s = (math.pi - ts + TWO_PI) - ts
    assert abs(fl.gap(s)) < 1e-12 and abs(fl.gap_rate(s)) < 1e-12
    # the paper's Γc1 and Γc2 = sqrt((nπ)²+1): the take-off flight lasts n periods exactly
    for n in (1, 2):
        g = refs[f"$\\Gamma_{{c{n}}}$"]
        assert abs(Flight(g, takeoff_phase(g)).gap(TWO_PI * n)) < 1e-12
    # period doubling of the flight-locked orbit: the motion is period 1 just below,
    # period 2 just above (engine runs; 1e-3 away so the flip's slow approach is done)
    from dynsys.orbits.returnmap import find_orbit

    g = refs["PD$_1$"]
    assert find_orbit(g - 1e-3).period == 1 and find_orbit(g + 1e-3).period == 2


def _labels(fig):
    out = []
    for ax in fig.axes:
        for a in [ax] + list(ax.child_axes):  # secondary axes are children
            out += [a.get_xlabel(), a.get_ylabel()]
    return " | ".join(out)


def test_fig1_units_and_both_scales(tmp_path):
    res = sw.sweep(np.linspace(1.2, 7.8, 40), n_impacts=20, transient=100, workers=1, progress=False)
    ax = plot.fig1_bifurcation(res)
    lab = _labels(ax.figure)
    assert "(cm/s)" in lab and "g/\\omega" in lab and "\\Gamma" in lab
    p = plot.save_figure(ax, tmp_path / "f1.png")
    assert (tmp_path / "f1.png").stat().st_size > 20_000 and p.endswith("f1.png")
    for q in ("phase", "impact_phase"):  # one name, and the other the scene files used
        assert "(rad)" in _labels(plot.fig1_bifurcation(res, quantity=q).figure)
    # the plotted rebound velocities are the sweep's, converted with g/ω = 7.80 cm/s
    line = ax.lines[0]
    y = np.asarray(line.get_ydata())
    from dynsys import Drive

    scale = Drive(gamma=2.0).velocity_scale_m_s * 100
    assert np.allclose(np.sort(y), np.sort((res.rebound_velocity * scale).ravel()))


def test_fig2_fig3_and_others_draw_into_what_they_are_given(tmp_path):
    from matplotlib.figure import Figure

    runs = {}
    for case, g, sig in (("I", 2.0, "1T:S"), ("III", 5.5, "2T:S")):
        r = simulate(g, n_impacts=6, transient=200, dense=100)
        runs[case] = {"gamma": g, "run": r, "signature": sig, "cycles": 4, "period": 1}
    fig = Figure()
    assert plot.fig2_trajectories(runs, fig) is fig and len(fig.axes) == 2
    lab = _labels(fig)
    assert "height (mm)" in lab and "T = 1/f" in lab
    rows = [{"gamma": g, "power_W": 1e-7 * g, "temperature_J": 1e-12 * g, "paper_temperature_J": math.nan,
             "method": "periodic-orbit", "case": "I"} for g in np.linspace(1.1, 3.0, 20)]
    f3 = plot.fig3_energy(rows)
    lab = _labels(f3)
    assert "W/grain" in lab and "J/grain" in lab
    rec = sw.run_lanes([2.0, 7.5], n_impacts=50)
    rm = plot.return_map(rec)
    assert "(rad)" in _labels(rm) and len(rm.axes) == 2  # one panel per Γ
    for name, f in (("f2.png", fig), ("f3.png", f3), ("rm.png", rm)):
        plot.save_figure(f, tmp_path / name)
        assert (tmp_path / name).stat().st_size > 10_000


def test_the_former_path_form_still_writes_and_warns(tmp_path):
    res = sw.sweep(np.linspace(1.2, 4.0, 8), n_impacts=10, transient=50, workers=1, progress=False)
    with pytest.warns(DeprecationWarning, match="save_figure"):
        p = plot.fig1_bifurcation(res, tmp_path / "old.png", quantity="impact_phase")
    assert p == str(tmp_path / "old.png") and (tmp_path / "old.png").stat().st_size > 5_000


def test_drawing_into_an_axes_writes_no_file_and_selects_no_backend(tmp_path, monkeypatch):
    import sys

    import matplotlib

    monkeypatch.chdir(tmp_path)
    before = matplotlib.get_backend() if "matplotlib.pyplot" in sys.modules else None
    from matplotlib.figure import Figure

    fig = Figure()
    ax = fig.subplots()
    run = simulate(2.0, n_impacts=6, transient=200, dense=50, engine="kernel")
    n0 = len(ax.lines)
    assert plot.trajectory(run, ax) is ax and len(ax.lines) - n0 == 4  # plate, ball, two kinds of impact
    assert list(tmp_path.iterdir()) == []
    if before is not None:
        assert matplotlib.get_backend() == before
