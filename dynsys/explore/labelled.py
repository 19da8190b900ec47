"""Labelled results: dynsys tables as ``xarray`` datasets, and :func:`load` to reopen them.

The arrays of a sweep have positional meaning (see :mod:`dynsys.explore.store`);
here they get names, dimensions, coordinates and CF-style attributes
(``long_name``, ``units``), so that the scientific Python ecosystem (xarray,
its plotting, netCDF and Zarr files, dask) can work with them:

* :func:`sweep_to_xarray` (also :meth:`dynsys.explore.sweeps.SweepResult.to_xarray`):
  dimensions ``gamma`` (Γ, dimensionless) and ``impact`` (index of the recorded
  impact, counted after the transient);
* :func:`orbits_to_xarray`: a table of periodic orbits along Γ (the scene's
  orbit scan, or a list of :class:`~dynsys.orbits.returnmap.PeriodicOrbit`);
* :func:`cascade_to_xarray`: cascade tables (:func:`dynsys.orbits.bifurcation.cascade`),
  dimensions ``point`` and ``family``;
* :func:`load` reopens a sweep saved as ``.npz`` (:meth:`SweepResult.save`), a
  netCDF file (``ds.to_netcdf(path)``) or a Zarr store (:class:`dynsys.explore.zarr_store.ZarrStore`,
  opened lazily: dask arrays, nothing read until used);
* :func:`sweep_from_xarray` turns a sweep dataset back into a :class:`SweepResult`.

Units follow the model: phases in rad (τ = ωt), velocities in g/ω, Γ
dimensionless ("1").  xarray, zarr and netCDF4 are an optional extra:
``pip install dynsys[data]``.
"""

from __future__ import annotations

import json
import os

import numpy as np

from dynsys._validate import ParameterError
from dynsys.explore.sweeps import (  # noqa: F401  (the sweep's labelled view lives with the sweep)
    COORD_ATTRS,
    SWEEP_DIMS,
    VARIABLE_ATTRS,
    _FORMAT as _NPZ_FORMAT,
    sweep_from_xarray,
    sweep_to_xarray,
)

__all__ = [
    "SWEEP_FORMAT",
    "VARIABLE_ATTRS",
    "COORD_ATTRS",
    "SWEEP_DIMS",
    "require_xarray",
    "sweep_to_xarray",
    "sweep_from_xarray",
    "orbits_to_xarray",
    "cascade_to_xarray",
    "load",
]

SWEEP_FORMAT: str = _NPZ_FORMAT
"""``format`` attribute of a sweep dataset (the format name of the ``.npz`` file, the same content)."""


def require_xarray():
    """Import xarray, or say how to get it (the optional extra ``data``)."""
    try:
        import xarray
    except ImportError:  # pragma: no cover - depends on the installation
        raise ImportError("labelled results need xarray: pip install 'dynsys[data]' "
                          "(xarray, zarr, netCDF4)") from None
    return xarray


def orbits_to_xarray(rows) -> "xarray.Dataset":
    """A table of periodic orbits along Γ as an ``xarray.Dataset`` (dimension ``gamma``).

    Parameters
    ----------
    rows : sequence
        :class:`~dynsys.orbits.returnmap.PeriodicOrbit` objects, or dicts with an
        ``"orbit"`` entry and optionally ``"case"``, ``"signature"``, ``"reason"``
        (the rows of a scene's orbit scan, :class:`~dynsys.explore.scenes.SceneReport`
        ``results``), in any Γ order (sorted here).

    Returns
    -------
    xarray.Dataset
        Per Γ: ``converged``, ``status``, ``period`` (plate cycles, 0 when no
        orbit), ``impacts_per_period``, ``pattern``, ``signature``,
        ``multiplier`` (the nontrivial Floquet multiplier λ, NaN when none),
        ``residual`` (rad), ``engine``, and ``case``/``reason`` when given;
        ``orbit_phase`` (gamma, orbit_impact): the impact phases of one period
        (rad, NaN-padded to the longest period).
    """
    xr = require_xarray()
    items = [(r["orbit"], r) if isinstance(r, dict) else (r, {}) for r in rows]
    if not items:
        raise ParameterError("rows", rows, "must hold at least one orbit")
    items.sort(key=lambda it: it[0].gamma)
    orbs = [o for o, _ in items]
    m = max(1, max(len(o.phases) for o in orbs))
    ph = np.full((len(orbs), m), np.nan)
    for i, o in enumerate(orbs):
        ph[i, : len(o.phases)] = o.phases
    var = {
        "converged": (np.array([bool(o.converged) for o in orbs]), "a periodic orbit was found", "1"),
        "status": (np.array([str(o.status) for o in orbs], dtype=object), "status of the orbit solve", ""),
        "period": (np.array([o.period or 0 for o in orbs], dtype=np.int64),
                   "motion period in plate cycles T (0: no orbit)", "1"),
        "impacts_per_period": (np.array([o.impacts_per_period for o in orbs], dtype=np.int64),
                               "collisions per period", "1"),
        "pattern": (np.array([o.pattern for o in orbs], dtype=object), "S sticks, I instantaneous, per collision", ""),
        "signature": (np.array([o.signature for o in orbs], dtype=object), "orbit signature <period>T:<pattern>", ""),
        "multiplier": (np.array([o.multiplier for o in orbs]), "nontrivial Floquet multiplier λ", "1"),
        "residual": (np.array([o.residual for o in orbs]), "|P^m(φ0) − φ0| of the solved orbit", "rad"),
        "engine": (np.array([o.engine for o in orbs], dtype=object), "engine of the detection run", ""),
    }
    for key, what in (("case", "case of the paper (I-IV) or other"), ("reason", "why this case")):
        if any(key in r for _, r in items):
            var[key] = (np.array([str(r.get(key, "")) for _, r in items], dtype=object), what, "")
    data = {k: ("gamma", v, {"long_name": ln, **({"units": u} if u else {})}) for k, (v, ln, u) in var.items()}
    data["orbit_phase"] = (("gamma", "orbit_impact"), ph, {"long_name": "impact phases of one period (NaN-padded)",
                                                          "units": "rad"})
    coords = {"gamma": ("gamma", np.array([o.gamma for o in orbs]), dict(COORD_ATTRS["gamma"])),
              "orbit_impact": ("orbit_impact", np.arange(m, dtype=np.int64),
                               {"long_name": "index of the collision within one period", "units": "1"})}
    return xr.Dataset(data, coords=coords, attrs={"format": "dynsys-orbits-1"})


def cascade_to_xarray(tables) -> "xarray.Dataset":
    """Cascade tables as an ``xarray.Dataset`` with dimensions ``point`` and ``family``.

    Parameters
    ----------
    tables : CascadeTable or sequence of CascadeTable
        :func:`dynsys.orbits.bifurcation.cascade` results (or their ``to_dict``).

    Returns
    -------
    xarray.Dataset
        Along ``point`` (all bands, increasing Γ): ``gamma`` (Γ of the
        bifurcation), ``band``, ``kind``, ``before``, ``after``, ``located``,
        ``uncertainty`` (bound on the error in Γ), ``landing`` (-1: none),
        ``edge``, ``relative_velocity`` (g/ω), ``detail``.  Along ``family``:
        ``family_signature``, ``family_gamma_lo``, ``family_gamma_hi``,
        ``family_band``, ``family_n_windows``.  Attributes: per band status and
        message (JSON), grid step.
    """
    from dynsys.orbits.bifurcation import CascadeTable

    xr = require_xarray()
    if isinstance(tables, (CascadeTable, dict)):
        tables = [tables]
    tables = [CascadeTable.from_dict(t) if isinstance(t, dict) else t for t in tables]
    if not tables:
        raise ParameterError("tables", tables, "must hold at least one cascade table")
    pts = sorted(((t.band, p) for t in tables for p in t.points), key=lambda bp: (bp[1].gamma, bp[0]))
    fams = sorted(((t.band, f) for t in tables for f in t.families), key=lambda bf: (bf[1].gamma_lo, bf[0]))
    G = ("gamma", "1", "Γ of the bifurcation")

    def col(vals, dtype=None):
        return np.array(vals, dtype=dtype)

    S = object
    point = {
        "gamma": (col([p.gamma for _, p in pts], float), G[2], G[1]),
        "band": (col([b for b, _ in pts], np.int64), "band n of the cascade", "1"),
        "kind": (col([p.kind for _, p in pts], S), "kind of bifurcation", ""),
        "before": (col([p.before for _, p in pts], S), "orbit signature just below Γ", ""),
        "after": (col([p.after for _, p in pts], S), "orbit signature just above Γ", ""),
        "located": (col([bool(p.located) for _, p in pts], bool), "root of an event function (else an estimate)", "1"),
        "uncertainty": (col([p.uncertainty for _, p in pts], float), "bound on the error in Γ", "1"),
        "landing": (col([-1 if p.landing is None else p.landing for _, p in pts], np.int64),
                    "index of the itinerary landing at the event (-1: none)", "1"),
        "edge": (col([p.edge for _, p in pts], S), "window edge or condition of the event", ""),
        "relative_velocity": (col([p.relative_velocity for _, p in pts], float),
                              "landing relative velocity at the event", "g/ω"),
        "detail": (col([p.detail for _, p in pts], S), "what happens", ""),
    }
    family = {
        "family_signature": (col([f.signature for _, f in fams], S), "orbit signature of the family", ""),
        "family_gamma_lo": (col([f.gamma_lo for _, f in fams], float), "lower end of the family's Γ interval", "1"),
        "family_gamma_hi": (col([f.gamma_hi for _, f in fams], float), "upper end of the family's Γ interval", "1"),
        "family_band": (col([f.band for _, f in fams], np.int64), "band of the family", "1"),
        "family_n_windows": (col([f.n_windows for _, f in fams], np.int64),
                             "periodic windows seen in a complex region", "1"),
    }
    data = {k: ("point", v, {"long_name": ln, **({"units": u} if u else {})}) for k, (v, ln, u) in point.items()}
    data.update({k: ("family", v, {"long_name": ln, **({"units": u} if u else {})})
                 for k, (v, ln, u) in family.items()})
    attrs = {"format": "dynsys-cascade-1", "bands": json.dumps([t.band for t in tables]),
             "status": json.dumps({str(t.band): t.status for t in tables}),
             "message": json.dumps({str(t.band): t.message for t in tables}),
             "grid_step": json.dumps({str(t.band): t.grid_step for t in tables})}
    return xr.Dataset(data, coords={"point": np.arange(len(pts)), "family": np.arange(len(fams))}, attrs=attrs)


def _is_zarr(path: str) -> bool:
    return os.path.isdir(path) and any(os.path.exists(os.path.join(path, f)) for f in ("zarr.json", ".zgroup"))


def load(path, **open_kw):
    """Reopen a saved result: as the object it was when the file says its type, else as an ``xarray.Dataset``.

    Parameters
    ----------
    path : str or os.PathLike
        * a result's ``save(path)`` (a ``.json`` file tagged ``dynsys-record-1`` with its type,
          :mod:`dynsys.results`): the object (``RunResult``, ``PeriodicOrbit``, ``Branch``, ...),
          equal field by field to the one saved;
        * a Zarr store (a folder with ``zarr.json`` or ``.zgroup``, e.g. written
          by :class:`dynsys.explore.zarr_store.ZarrStore`): opened **lazily**
          with ``xarray.open_zarr`` (dask arrays; nothing is read until used);
        * a netCDF file (``.nc``, ``.nc4``, ``.cdf``, ``.netcdf``): ``xarray.open_dataset``
          (values read on access);
        * an ``.npz`` sweep (:meth:`SweepResult.save`): read and labelled by
          :func:`sweep_to_xarray`.
    **open_kw
        Passed to ``xarray.open_zarr`` / ``xarray.open_dataset`` (e.g. ``chunks``).

    Returns
    -------
    Result or xarray.Dataset
        A record for a record file; for a sweep: the layout of :func:`sweep_to_xarray`
        (:func:`sweep_from_xarray` gives back a :class:`SweepResult`).

    Raises
    ------
    ParameterError
        If ``path`` does not exist or is none of these formats.
    """
    try:
        p = os.fspath(path)
    except TypeError:
        raise ParameterError("path", path, "must be a path (str or os.PathLike)") from None
    if not os.path.exists(p):
        raise ParameterError("path", p, "does not exist")
    from dynsys.results import is_record_file, load_record

    if is_record_file(p):  # a result's save(): the object it was, by its type tag
        return load_record(p)
    xr = require_xarray()
    if _is_zarr(p):
        try:
            return xr.open_zarr(p, consolidated=False, **open_kw)
        except (OSError, ValueError, KeyError) as exc:
            raise ParameterError("path", p, f"cannot open the Zarr store: {type(exc).__name__}: {exc}") from None
    low = p.lower()
    if os.path.isfile(p) and low.endswith((".nc", ".nc4", ".cdf", ".netcdf")):
        try:
            return xr.open_dataset(p, **open_kw)
        except (OSError, ValueError) as exc:  # not netCDF (xarray finds no backend), truncated, ...
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ParameterError("path", p, f"cannot read a netCDF file: {type(exc).__name__}: {first}") from None
    if os.path.isfile(p) and low.endswith(".npz"):
        from dynsys.explore.sweeps import load_sweep

        return sweep_to_xarray(load_sweep(p))
    raise ParameterError("path", p, "is not a Zarr store, a netCDF file (.nc), an .npz sweep or a saved result (.json)")
