"""Figures of a simulated granular layer (:class:`dynsys.layer.records.LayerResult`).

:func:`layer_result` is what ``LayerResult.plot(ax=None, quantity=...)`` calls (the record names
it in its ``_figure``, so :mod:`dynsys.layer` does not import this layer): one array of the record
against time in plate cycles, drawn into the Axes given (or a new figure's), which it returns.
No file is written (:func:`dynsys.plot.save_figure` writes one) and no backend is selected.
Units: the record's own (lengths g/ω², velocities g/ω, energies (g/ω)² per grain mass; the
paper's Eqs. (6)-(9) in those units), time in plate cycles (τ/2π).
"""

from __future__ import annotations

import math

import matplotlib
import numpy as np

from dynsys.explore.plot import _STYLE, new_axes


def layer_result(res, ax=None, *, quantity: str = "com_height", **kw):
    """Draw ``quantity`` of the layer run ``res`` against time in plate cycles.

    Parameters
    ----------
    res : LayerResult
        The run.
    ax : matplotlib.axes.Axes, optional
        Drawn into; a new figure's Axes when None.
    quantity : str
        A sample array (``"com_height"``, ``"com_velocity"``, ``"temperature"``,
        ``"temperature_com"``, ``"kinetic"``, ...: against the sample time) or a per-cycle array
        (``"plate_work"``, ``"dissipation_grains"``, ...: against the cycle index).
    **kw
        Passed to ``ax.plot`` (a label naming the engine, Γ and N is set unless given).

    Returns
    -------
    matplotlib.axes.Axes
        The Axes drawn into (its last line is ``quantity``).
    """
    from dynsys._validate import check_choice
    from dynsys.layer.records import _ATTRS, CYCLE_FIELDS, SAMPLE_FIELDS

    check_choice("quantity", quantity, SAMPLE_FIELDS[1:] + CYCLE_FIELDS)
    with matplotlib.rc_context(_STYLE):
        ax = new_axes(ax, (6.0, 3.6))
        y = getattr(res, quantity)
        if quantity in SAMPLE_FIELDS:
            x = res.sample_time / (2.0 * math.pi)
        else:
            x = np.arange(y.size, dtype=float)
        kw.setdefault("label", f"{quantity} ({res.engine}, Γ={res.gamma:g}, N={res.n_grains})")
        ax.plot(x, y, **kw)
        ax.set_xlabel("time (plate cycles)")
        name, unit = _ATTRS[quantity]
        ax.set_ylabel(f"{name} ({unit})")
        ax.set_title(f"layer ({res.engine}), Γ = {res.gamma:.4g}, N = {res.n_grains}, e = {res.e:g}: {res.status}",
                     fontsize=9)
    return ax
