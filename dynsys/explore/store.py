"""Chunk stores: where a sweep puts each finished chunk as it goes.

A sweep splits its Γ grid into contiguous chunks; each chunk, once computed, is
handed to a *store*.  A store that persists chunks makes a sweep resumable (an
interrupted sweep re-opened with ``resume=True`` skips the chunks already
written) and lets workers write in parallel (each chunk is its own file or Zarr
chunk).  Every store implements :class:`ChunkStore`; the formats live in their
own modules (npz directory: :mod:`dynsys.explore.sweeps`; Zarr: an optional
extra, ``pip install dynsys[data]``).

Arrays of a chunk (Γ indices ``start .. start + n - 1``):

==========  =====================  ========  ====================================
name        shape                  dtype     meaning (units)
==========  =====================  ========  ====================================
``phase``   (n, n_impacts)         float64   impact phase mod 2π (rad)
``cycle``   (n, n_impacts)         int64     whole plate cycles of each impact
``v_rel``   (n, n_impacts)         float64   landing relative velocity V⁻ - u (g/ω)
``stuck``   (n, n_impacts)         bool      the impact sticks
``flight``  (n, n_impacts)         float64   duration of the flight ending there (rad)
``ok``      (n,)                   bool      the lane finished all its impacts
==========  =====================  ========  ====================================

Dimensions for labelled (xarray) views: ``("gamma", "impact")`` and ``("gamma",)``.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["CHUNK_ARRAYS", "ChunkStore"]

CHUNK_ARRAYS: tuple[str, ...] = ("phase", "cycle", "v_rel", "stuck", "flight", "ok")
"""Names of the arrays every chunk carries (see the module docstring)."""


@runtime_checkable
class ChunkStore(Protocol):
    """Where a sweep writes its chunks (see the module docstring)."""

    def open(self, *, gammas: np.ndarray, n_impacts: int, chunk_size: int, meta: dict, resume: bool) -> set[int]:
        """Prepare the store for a sweep; return the ids of chunks already complete.

        ``meta`` holds everything that must match for a resume (method, n_impacts,
        transient, start, effects, engine, the scene text).  With ``resume=False``
        an existing store is an error (never overwritten by surprise); with
        ``resume=True`` a store whose ``gammas`` or ``meta`` differ is an error.
        """
        ...

    def write_chunk(self, chunk_id: int, start: int, arrays: dict[str, np.ndarray]) -> None:
        """Write one finished chunk atomically (a reader never sees half a chunk)."""
        ...

    def read_chunk(self, chunk_id: int) -> dict[str, np.ndarray]:
        """Read back one complete chunk (for resume)."""
        ...

    def close(self, *, status: str, message: str) -> str:
        """Record the sweep's final status; return the store's path."""
        ...
