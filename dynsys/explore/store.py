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

Besides these, :func:`~dynsys.explore.sweeps.sweep` passes the 0-d int64 array
``fallbacks`` (flights of the chunk solved by the scalar fallback); a store
should keep it and return it from :meth:`ChunkStore.read_chunk` (a resumed
sweep whose store does not counts those chunks' fallbacks as unknown and says so).

Contract used by :func:`~dynsys.explore.sweeps.sweep`: the store object is
pickled to the worker processes (or dask workers), and each worker calls
:meth:`ChunkStore.write_chunk` for its own chunk, so ``write_chunk`` must be safe
to call from several processes at once for different chunks; :meth:`ChunkStore.open`
and :meth:`ChunkStore.close` run in the calling process only.
"""

from __future__ import annotations

import contextlib
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["CHUNK_ARRAYS", "ChunkStore", "close_store", "missed_chunks", "store_lock"]

CHUNK_ARRAYS: tuple[str, ...] = ("phase", "cycle", "v_rel", "stuck", "flight", "ok")
"""Names of the arrays every chunk carries (see the module docstring)."""


@runtime_checkable
class ChunkStore(Protocol):
    """Where a sweep writes its chunks (see the module docstring)."""

    def open(self, *, gammas: np.ndarray, n_impacts: int, chunk_size: int, meta: dict, resume: bool) -> set[int]:
        """Prepare the store for a sweep; return the ids of chunks already complete.

        ``meta`` holds everything that must match for a resume (method,
        n_impacts, transient, start, engine, kernel; not the scene text, which
        does not change the bits).  With ``resume=False``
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


def close_store(store, status, message: str) -> None:
    """Close ``store`` (if any) with ``status`` and ``message`` on the way out of an interrupt or an error.

    The run is already ending with that exception: a store that cannot be closed then (a full disk,
    a folder gone read-only) must not replace it, so its own error is suppressed.
    """
    if store is None:
        return
    with contextlib.suppress(Exception):
        store.close(status=status, message=message)


def missed_chunks(store, have, n_chunks: int) -> list[int]:
    """Ids (< ``n_chunks``) of the chunks ``store`` holds that are not in ``have``, in order.

    At a deadline the pool is stopped while a worker may still finish writing its chunk: what
    the store holds is what finished, so the caller reads these back into its result.
    """
    if store is None or not hasattr(store, "completed"):
        return []
    return sorted(c for c in set(store.completed()) - set(have) if 0 <= c < n_chunks)


@contextlib.contextmanager
def store_lock(store, *, argument: str = "store", what: str = ""):
    """Hold the folder lock of ``store`` (:class:`dynsys._io.FolderLock`) for the block, if it asks for
    one (``folder_lock = True``: the npz, zarr and basin stores): one run per store, a second one
    (another process, or this one) is refused naming the holder.  A store already locked by an
    enclosing block of this process is not locked again (``store.lock_held``)."""
    if store is None or not getattr(store, "folder_lock", False) or getattr(store, "lock_held", False):
        yield store
        return
    from dynsys._io import FolderLock, check_writable_folder

    check_writable_folder(argument, store.path)
    with FolderLock(argument, store.path, what=what):
        store.lock_held = True
        try:
            yield store
        finally:
            store.lock_held = False
