"""The granular layer itself: N grains on the vibrating plate (issue 19).

The single-ball model of Miao, Sui & Wei (PRE 63, 031304 (2001)) replaces a
layer by one completely inelastic sphere.  This subpackage simulates the layer,
to test that model (``docs/layer.md``):

* :func:`~dynsys.layer.engine.simulate` — a column of N grains on the sinusoidal plate,
  SI at the edges;
* :func:`~dynsys.layer.engine.run_column` — the same event loop from a dimensionless
  :class:`~dynsys.layer.engine.ColumnConfig` (also a plate at rest, or a periodic column
  without plate: free cooling);
* :class:`~dynsys.layer.records.LayerResult` — the engine-neutral record of a layer run
  (column or LAMMPS).

Modules: :mod:`~dynsys.layer.records` (the record), :mod:`~dynsys.layer.column` (the
event loop, compiled by :func:`dynsys.step.compiled.jit`), :mod:`~dynsys.layer.engine`
(configuration, bounds, runs).  Sweeps over (Γ, N, e) on a process pool or dask, chunked
and resumable, are :func:`dynsys.explore.layer_sweeps.layer_sweep` (``dynsys.layer_sweep``).

Layer order: above ``physics``, below ``explore`` (``tests/test_layers.py``).
"""

from __future__ import annotations

import importlib

_PUBLIC = {
    "run_column": "dynsys.layer.engine",
    "compile_column": "dynsys.layer.engine",
    "ColumnConfig": "dynsys.layer.engine",
    "ColumnStart": "dynsys.layer.engine",
    "DEFAULT_CONTACT_TIME_S": "dynsys.layer.engine",
    "LayerResult": "dynsys.layer.records",
}

__all__ = ["simulate"] + list(_PUBLIC)

LAYER_ENGINES: tuple[str, ...] = ("column", "lammps")
"""Engines of a layer run: the 1-D event-driven column, the 3-D layer on LAMMPS (``dynsys[lammps]``)."""


def simulate(gamma: float, *, engine: str = "column", **kw):
    """A layer run on ``engine``, as a :class:`~dynsys.layer.records.LayerResult` (SI at the edges).

    ``"column"``: :func:`dynsys.layer.engine.simulate` (N grains in 1-D); ``"lammps"``:
    :func:`dynsys.layer.lammps.record.simulate` (N spheres in 3-D, MPI ranks).  The keywords
    are the chosen engine's own.
    """
    from dynsys._validate import check_choice

    check_choice("engine", engine, LAYER_ENGINES)
    if engine == "lammps":
        from dynsys.layer.lammps.record import simulate as run
    else:
        from dynsys.layer.engine import simulate as run
    return run(gamma, **kw)


def __getattr__(name: str):
    if name in _PUBLIC:
        value = getattr(importlib.import_module(_PUBLIC[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'dynsys.layer' has no attribute {name!r}")
