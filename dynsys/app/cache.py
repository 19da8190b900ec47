"""The explorer's cache folder: the only place a request may make the server read or write a file.

* :func:`inside` resolves a name a request gives (a ``figure=`` of the API) to a path inside
  the folder's ``files/`` part, or refuses it: absolute paths, ``..``, NUL bytes, and links
  that lead outside are refused before anything is opened (the check is on the resolved real
  path, so a symbolic link planted inside the folder cannot lead out either).
* :class:`RecordCache` keeps finished records on disk under names made from a digest of what
  produced them (the command's arguments, the dynsys version and a fingerprint of its source
  code), never from a name the request gives: the (Γ, r) chart is computed once per machine
  and code version, then served from the disk.

Writes are atomic (:func:`dynsys._io.atomic_write_text`): a server stopped mid-write leaves no
half-written record.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import pathlib

__all__ = ["default_cache_dir", "inside", "RecordCache", "code_fingerprint", "PathRefused"]


class PathRefused(ValueError):
    """A path a request gave that does not stay inside the cache folder (``reason`` says why)."""

    def __init__(self, value, reason: str):
        super().__init__(f"{value!r}: {reason}")
        self.value = value
        self.reason = reason


def default_cache_dir() -> pathlib.Path:
    """``$DYNSYS_EXPLORE_CACHE``, else ``$XDG_CACHE_HOME/dynsys/explore``, else ``~/.cache/dynsys/explore``."""
    env = os.environ.get("DYNSYS_EXPLORE_CACHE")
    if env:
        return pathlib.Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return pathlib.Path(base) / "dynsys" / "explore"


def inside(folder, name: str) -> pathlib.Path:
    """``folder / name`` if that stays inside ``folder`` once resolved; else :class:`PathRefused`.

    ``name`` must be relative, without ``..`` parts or NUL bytes; the resolved real path
    (links followed) must lie in the resolved folder.
    """
    if not isinstance(name, str) or not name:
        raise PathRefused(name, "must be a file name")
    if "\x00" in name:
        raise PathRefused(name, "must not contain NUL bytes")
    p = pathlib.PurePosixPath(name)
    if p.is_absolute() or name.startswith("~") or "\\" in name:
        raise PathRefused(name, "must be a name relative to the explorer's cache folder")
    if any(part == ".." for part in p.parts):
        raise PathRefused(name, "must not leave the explorer's cache folder ('..')")
    root = pathlib.Path(os.path.realpath(folder))
    target = pathlib.Path(os.path.realpath(root / p))
    if target != root and root not in target.parents:
        raise PathRefused(name, "leads outside the explorer's cache folder (a link)")
    if target == root:
        raise PathRefused(name, "must name a file inside the explorer's cache folder")
    return target


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """SHA-256 over the source of every dynsys module (the explorer's own excepted): a cached record
    is recomputed when the code that made it changes, even without a version bump."""
    root = pathlib.Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root)
        if rel.parts[0] == "app" or "__pycache__" in rel.parts:
            continue
        h.update(str(rel).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


class RecordCache:
    """Finished records kept as JSON files in ``folder/records/<kind>-<digest>.json``."""

    def __init__(self, folder):
        self.folder = pathlib.Path(folder)
        self.records = self.folder / "records"

    def key(self, kind: str, argv) -> str:
        from dynsys._version import __version__

        blob = json.dumps([kind, list(argv), __version__, code_fingerprint()], sort_keys=True)
        return f"{kind}-{hashlib.sha256(blob.encode()).hexdigest()[:32]}"

    def path(self, key: str) -> pathlib.Path:
        return self.records / f"{key}.json"

    def get(self, key: str):
        """The record stored under ``key``, or None (missing or unreadable: recomputed)."""
        try:
            with open(self.path(key), encoding="utf-8") as f:
                return json.load(f)
        except (OSError, ValueError):
            return None

    def put(self, key: str, record) -> pathlib.Path:
        from dynsys._io import atomic_write_text

        self.records.mkdir(parents=True, exist_ok=True)
        path = self.path(key)
        atomic_write_text(path, json.dumps(record, allow_nan=False, ensure_ascii=False))
        return path
