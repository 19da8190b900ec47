"""A Zarr chunk store: each sweep chunk is one Zarr chunk, written by the worker that computed it.

:class:`ZarrStore` implements :class:`dynsys.explore.store.ChunkStore`.  The
sweep's Γ chunks (``chunk_size`` Γ values each) are exactly the Zarr chunks of
the arrays, so every chunk a worker writes is a separate set of files: workers
on a local process pool or on a ``dask.distributed`` cluster write in
parallel without coordination (on a shared file system for remote workers).
The store object holds only a path and the chunk layout, so it pickles to the
workers.

Layout (Zarr format 3, readable as an ``xarray.Dataset`` by
:func:`dynsys.load`, lazily):

===================  =================  ===========================================
array                dimensions         meaning
===================  =================  ===========================================
``gamma``            (gamma,)           Γ (written at :meth:`ZarrStore.open`)
``impact``           (impact,)          index of the recorded impact
``phase`` ...        (gamma, impact)    the chunk arrays of :mod:`dynsys.explore.store`
``ok``               (gamma,)           the lane finished
``chunk_done``       (chunk,)           the chunk is complete (written last)
``chunk_fallbacks``  (chunk,)           bracketing fallbacks of the chunk
===================  =================  ===========================================

Group attributes: ``format`` (:data:`dynsys.explore.labelled.SWEEP_FORMAT`),
``store_format``  (:data:`STORE_FORMAT`), ``meta`` (JSON of everything a resume
must match), ``chunk_size``, the sweep settings (method, n_impacts, transient,
scene), ``status`` and ``message``.  Variables carry ``long_name`` and ``units``.

A chunk counts as complete only once its ``chunk_done`` flag is set, after its
data; Zarr's local store writes each file atomically (temporary file and
rename), so an interrupt leaves complete chunks and unflagged ones, never a
torn file.  Arrays of chunks not written hold the fill values (NaN; 0; False
for ``ok``).  Needs ``pip install dynsys[data]`` (zarr ≥ 3.1).
"""

from __future__ import annotations

import json
import math
import os

import numpy as np

from dynsys._io import LOCK_FILES
from dynsys._validate import ParameterError, check_positive_int
from dynsys.explore.store import CHUNK_ARRAYS
from dynsys.model.records import Status

__all__ = ["STORE_FORMAT", "ZarrStore"]

STORE_FORMAT = "dynsys-zarr-chunks-1"
"""``store_format`` attribute of a :class:`ZarrStore` group."""

_DTYPES = {"phase": "float64", "cycle": "int64", "v_rel": "float64", "stuck": "bool", "flight": "float64",
           "ok": "bool"}
_FILL = {"float64": math.nan, "int64": 0, "bool": False}


def _zarr():
    try:
        import zarr
    except ImportError:  # pragma: no cover - depends on the installation
        raise ImportError("the Zarr store needs zarr: pip install 'dynsys[data]'") from None
    return zarr


class ZarrStore:
    """A :class:`~dynsys.explore.store.ChunkStore` in a Zarr group at ``path`` (see the module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        Folder of the Zarr store (created by :meth:`open`; conventionally ``*.zarr``).
    """

    folder_lock = True
    """:func:`dynsys.explore.sweeps.sweep` locks this store's folder while it runs
    (:class:`dynsys._io.FolderLock`): one sweep per store."""

    def __init__(self, path):
        self.path = os.fspath(path)
        self._chunk_size: int | None = None  # read from the group when unset (in a worker)

    def __repr__(self):
        return f"ZarrStore({self.path!r})"

    def __getstate__(self):  # only the path travels to the workers
        return {"path": self.path, "_chunk_size": self._chunk_size}

    def __setstate__(self, state):
        self.__dict__.update(state)

    # -- helpers ---------------------------------------------------------------
    def _group(self, mode: str):
        return _zarr().open_group(self.path, mode=mode)

    def _exists(self) -> bool:
        return os.path.exists(os.path.join(self.path, "zarr.json"))

    def _layout(self, group) -> tuple[int, int]:
        """(chunk_size, number of Γ) of the stored sweep."""
        return int(group.attrs["chunk_size"]), int(group["gamma"].shape[0])

    def completed(self) -> set[int]:
        """Ids of the chunks whose ``chunk_done`` flag is set."""
        if not self._exists():
            return set()
        done = np.asarray(self._group("r")["chunk_done"][:])
        return {int(i) for i in np.flatnonzero(done)}

    # -- ChunkStore ------------------------------------------------------------
    def open(self, *, gammas, n_impacts: int, chunk_size: int, meta: dict, resume: bool) -> set[int]:
        """Create the store (or check it matches, with ``resume``); return the complete chunk ids.

        Raises
        ------
        ParameterError
            ``store``: the store exists and ``resume`` is False (never
            overwritten), or it holds a different sweep (Γ bits, impacts, chunk
            size or ``meta``), or the folder holds something else.
        """
        from dynsys.explore.labelled import COORD_ATTRS, SWEEP_DIMS, SWEEP_FORMAT, VARIABLE_ATTRS

        zarr = _zarr()
        g = np.ascontiguousarray(gammas, dtype=np.float64).reshape(-1)
        n_impacts = check_positive_int("n_impacts", n_impacts)
        chunk_size = check_positive_int("chunk_size", chunk_size)
        meta_json = json.dumps(meta, sort_keys=True, default=str)
        n_chunks = -(-g.size // chunk_size)
        if self._exists():
            grp = self._group("r+")
            a = grp.attrs
            if a.get("store_format") != STORE_FORMAT:
                raise ParameterError("store", self.path, f"is a Zarr group but not a {STORE_FORMAT} store")
            done = self.completed()
            if not resume:
                raise ParameterError("store", self.path,
                                     f"holds a sweep already (status {a.get('status')}, {len(done)} of "
                                     f"{grp['chunk_done'].shape[0]} chunks): resume it (resume=True) or remove "
                                     "the folder; it is never overwritten")
            stored_g = np.asarray(grp["gamma"][:])
            for what, same in (("Γ values", stored_g.shape == g.shape and
                                 np.array_equal(stored_g.view(np.uint64), g.view(np.uint64))),
                               ("n_impacts", grp["phase"].shape[1] == n_impacts),
                               ("chunk_size", int(a.get("chunk_size", -1)) == chunk_size),
                               ("meta", a.get("meta") == meta_json)):
                if not same:
                    raise ParameterError("store", self.path, f"cannot resume: the stored sweep differs in {what}; "
                                                             "remove the folder to start again")
            a.update({"status": Status.RUNNING.value, "message": ""})
            self._chunk_size = chunk_size
            return done
        if os.path.isdir(self.path) and set(os.listdir(self.path)) - LOCK_FILES:
            raise ParameterError("store", self.path, "exists, is not empty and is not a Zarr store")
        # "a", not "w-": the folder may already hold the sweep's lock (dynsys._io.LOCK_FILES),
        # which "w-" takes for data; no group is there (checked above)
        grp = zarr.open_group(self.path, mode="a")
        for k in CHUNK_ARRAYS:
            dims = SWEEP_DIMS[k]
            shape = (g.size, n_impacts) if len(dims) == 2 else (g.size,)
            chunks = (chunk_size, n_impacts) if len(dims) == 2 else (chunk_size,)
            grp.create_array(k, shape=shape, chunks=chunks, dtype=_DTYPES[k], fill_value=_FILL[_DTYPES[k]],
                             dimension_names=dims, attributes=dict(VARIABLE_ATTRS[k]))
        ga = grp.create_array("gamma", shape=(g.size,), chunks=(max(1, g.size),), dtype="float64",
                              fill_value=math.nan, dimension_names=("gamma",), attributes=dict(COORD_ATTRS["gamma"]))
        ga[:] = g
        ia = grp.create_array("impact", shape=(n_impacts,), chunks=(n_impacts,), dtype="int64", fill_value=0,
                              dimension_names=("impact",), attributes=dict(COORD_ATTRS["impact"]))
        ia[:] = np.arange(n_impacts, dtype=np.int64)
        grp.create_array("chunk_done", shape=(n_chunks,), chunks=(1,), dtype="bool", fill_value=False,
                         dimension_names=("chunk",), attributes={"long_name": "the chunk is complete", "units": "1"})
        grp.create_array("chunk_fallbacks", shape=(n_chunks,), chunks=(1,), dtype="int64", fill_value=0,
                         dimension_names=("chunk",),
                         attributes={"long_name": "flights solved by the bracketing fallback", "units": "1"})
        attrs = {"format": SWEEP_FORMAT, "store_format": STORE_FORMAT, "meta": meta_json, "chunk_size": chunk_size,
                 "status": Status.RUNNING.value, "message": ""}
        for k in ("method", "kernel", "n_impacts", "transient", "scene"):
            if k in meta:
                attrs[k] = meta[k]
        attrs.setdefault("n_impacts", n_impacts)
        grp.attrs.update(attrs)
        self._chunk_size = chunk_size
        return set()

    def write_chunk(self, chunk_id: int, start: int, arrays: dict) -> None:
        """Write chunk ``chunk_id`` (Γ rows ``start ..``) from the worker, then flag it complete.

        ``arrays`` holds :data:`~dynsys.explore.store.CHUNK_ARRAYS` (and
        optionally ``fallbacks``).  The rows must be exactly the chunk's Zarr
        chunk (``start == chunk_id * chunk_size``), so no two writers touch one file.
        """
        grp = self._group("r+")
        cs, n_g = self._layout(grp)
        chunk_id, start = int(chunk_id), int(start)
        n = int(np.shape(arrays["ok"])[0])
        if start != chunk_id * cs or not (0 < n <= cs) or start + n > n_g or (start + n != n_g and n != cs):
            raise ParameterError("start", start, f"chunk {chunk_id} of size {cs} must start at {chunk_id * cs} "
                                                 f"and hold {min(cs, n_g - chunk_id * cs)} Γ values (got {n})")
        for k in CHUNK_ARRAYS:
            grp[k][start : start + n] = np.asarray(arrays[k], dtype=_DTYPES[k])
        if "fallbacks" in arrays:
            grp["chunk_fallbacks"][chunk_id] = int(np.asarray(arrays["fallbacks"]))
        grp["chunk_done"][chunk_id] = True  # last: the chunk is complete

    def read_chunk(self, chunk_id: int) -> dict:
        """The arrays of a complete chunk, with ``start`` and ``fallbacks``."""
        grp = self._group("r")
        cs, n_g = self._layout(grp)
        chunk_id = int(chunk_id)
        if not (0 <= chunk_id < grp["chunk_done"].shape[0]) or not bool(grp["chunk_done"][chunk_id]):
            raise ParameterError("chunk_id", chunk_id, f"is not a complete chunk of {self.path}")
        a, b = chunk_id * cs, min(n_g, (chunk_id + 1) * cs)
        out = {k: np.asarray(grp[k][a:b]) for k in CHUNK_ARRAYS}
        out["start"] = np.int64(a)
        out["fallbacks"] = np.int64(grp["chunk_fallbacks"][chunk_id])
        return out

    def close(self, *, status: str, message: str) -> str:
        """Record the sweep's final status and message; return the store's path."""
        grp = self._group("r+")
        grp.attrs.update({"status": Status(status).value, "message": str(message),
                          "fallbacks": int(np.asarray(grp["chunk_fallbacks"][:]).sum())})
        return self.path
