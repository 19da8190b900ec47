"""Output files that are never half-written, output folders that are never shared by surprise.

Three rules every writer of dynsys follows (``docs/limits.md``):

* **Atomic files.**  An output is written to a hidden temporary name in the
  same folder (same file system, same suffix, so ``savefig`` and ``np.savez``
  pick the right format) and renamed over the final name only once it is
  complete and flushed to disk (:func:`atomic_path`, :func:`atomic_open`).
  An interrupt or a crash leaves the previous file, or none, never a truncated
  one; the temporary is removed on any exception.
* **One run per folder.**  A run takes :class:`FolderLock` on its output folder:
  a file ``.dynsys.lock`` created exclusively (written, then hard-linked to its name) holding the pid, the
  host and the start time.  A second run into the folder is refused with a
  message naming the holder; a lock whose process no longer exists (same host)
  is stale and is taken over.
* **Writable before computing.**  :func:`check_writable_folder` creates the
  folder and a probe file in it before any computation, so a read-only mount,
  ``/proc`` or a path below a regular file fails at once with one line.

This module sits at the bottom layer (it imports only :mod:`dynsys._validate`).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import socket
import time as _time

from dynsys._validate import ParameterError

__all__ = [
    "LOCK_NAME",
    "FolderLock",
    "FolderBusy",
    "atomic_path",
    "atomic_open",
    "atomic_write_text",
    "check_writable_folder",
    "temp_name",
    "is_temp_name",
    "remove_temporaries",
]

LOCK_NAME = ".dynsys.lock"
"""Name of the lock file a run keeps in its output folder while it runs."""

_TMP_PREFIX = ".dynsys-tmp-"


def temp_name(final: str) -> str:
    """Temporary path beside ``final``: hidden, unique to this process, same suffix.

    The suffix is kept so that writers choosing the format from the name
    (matplotlib's ``savefig``, ``np.savez`` appending ``.npz``) write the final format.
    """
    folder, base = os.path.split(os.fspath(final))
    return os.path.join(folder, f"{_TMP_PREFIX}{os.getpid()}-{_time.monotonic_ns()}-{base}")


def is_temp_name(name: str) -> bool:
    """Whether a file name is one of :func:`temp_name`'s (left over only by a killed process)."""
    return os.path.basename(name).startswith(_TMP_PREFIX)


def remove_temporaries(folder) -> list[str]:
    """Remove the temporaries killed writers left in ``folder``; return their names.

    Call only while no other process writes into ``folder`` (its lock held, or
    its writers stopped).
    """
    gone = []
    with contextlib.suppress(OSError):
        for name in os.listdir(folder):
            if is_temp_name(name):
                with contextlib.suppress(OSError):
                    os.remove(os.path.join(folder, name))
                    gone.append(name)
    return gone


def _fsync_dir(folder: str) -> None:
    try:
        fd = os.open(folder or ".", os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(final, *, missing_ok: bool = False):
    """Context manager yielding a temporary path; renamed to ``final`` on success.

    The caller writes the complete file to the yielded path (by any means:
    ``savefig``, ``np.savez``, ``networkx.write_graphml``).  On leaving the block
    without an exception the file is fsynced and renamed over ``final``
    (``os.replace``, atomic on POSIX); on an exception (an interrupt included)
    the temporary is removed and ``final`` is untouched.  A writer that
    produced no file is an error, unless ``missing_ok`` (then nothing happens).
    """
    final = os.fspath(final)
    tmp = temp_name(final)
    try:
        yield tmp
        if not os.path.exists(tmp):
            if missing_ok:
                return
            raise OSError(errno.ENOENT, "the writer produced no file", tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, final)
        _fsync_dir(os.path.dirname(final))
    finally:
        if os.path.exists(tmp):
            with contextlib.suppress(OSError):
                os.remove(tmp)


@contextlib.contextmanager
def atomic_open(final, mode: str = "w", encoding: str | None = "utf-8"):
    """``open`` for writing, atomically: the file appears complete under ``final`` or not at all."""
    if "b" in mode:
        encoding = None
    with atomic_path(final) as tmp:
        with open(tmp, mode, encoding=encoding) as f:
            yield f
            f.flush()


def atomic_write_text(final, text: str) -> str:
    """Write ``text`` (UTF-8) to ``final`` atomically; return the path."""
    with atomic_open(final, "w") as f:
        f.write(text)
    return os.fspath(final)


def check_writable_folder(argument: str, folder) -> str:
    """Create ``folder`` if needed and prove it writable; return its path.

    Raises
    ------
    ParameterError
        Naming ``argument`` (``--out``, ``out_dir``), the folder and the reason
        (exists as a file, read-only file system, permission denied, ...).
    """
    folder = os.fspath(folder)
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise ParameterError(argument, folder, "exists and is not a folder")
    try:
        os.makedirs(folder, exist_ok=True)
        probe = temp_name(os.path.join(folder, "probe"))
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        os.close(fd)
        os.remove(probe)
    except OSError as exc:
        why = exc.strerror or str(exc)
        if isinstance(exc, (NotADirectoryError, FileExistsError)):
            why = f"{why} (a part of the path is a file)"
        raise ParameterError(argument, folder, f"output folder not writable: {why}") from None
    return folder


class FolderBusy(ParameterError):
    """Another live run holds the output folder's lock."""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


class FolderLock:
    """Exclusive lock of an output folder for the duration of one run.

    ``with FolderLock("--out", folder, what="dynsys scene x.toml"):`` creates
    ``folder/.dynsys.lock`` by ``os.link`` of a complete temporary (atomic, fails if it exists)
    holding ``{"pid", "host", "started", "what"}``.  If the file exists and its
    process is alive (or on another host) :class:`FolderBusy` is raised naming
    the holder; if its process is gone (same host) the lock is stale: it is
    removed and taken (``stale`` then says whose it was).  The lock is removed on
    exit, interrupts included; a killed run leaves a stale lock, which the next
    run takes over.
    """

    def __init__(self, argument: str, folder, *, what: str = ""):
        self.argument = argument
        self.folder = os.fspath(folder)
        self.path = os.path.join(self.folder, LOCK_NAME)
        self.what = what
        self.stale: dict | None = None
        self._held = False

    def _read(self) -> dict:
        try:
            with open(self.path, encoding="utf-8") as f:
                return json.loads(f.read() or "{}")
        except (OSError, ValueError):
            return {}

    def acquire(self) -> "FolderLock":
        info = {"pid": os.getpid(), "host": socket.gethostname(), "started": _time.time(), "what": self.what}
        for _ in range(3):  # bounded: create, or (stale) remove and create again
            # the lock appears complete: written under a temporary name, then hard-linked
            # to its name (link fails if the name exists, atomically)
            tmp = temp_name(self.path)
            try:
                with open(tmp, "w", encoding="utf-8") as f:
                    json.dump(info, f)
                os.link(tmp, self.path)
            except FileExistsError:
                held = self._read()
                pid = held.get("pid")
                same_host = held.get("host") == info["host"]
                if isinstance(pid, int) and (not same_host or _pid_alive(pid)):
                    raise FolderBusy(self.argument, self.folder,
                                     f"another dynsys run (pid {pid} on {held.get('host')}, "
                                     f"{held.get('what') or 'unknown command'}) is writing into this folder; "
                                     f"wait for it or choose another folder (lock file {self.path})") from None
                if self._read() == held:  # still the stale one (not just taken over by another run)
                    self.stale = held
                    with contextlib.suppress(FileNotFoundError):
                        os.remove(self.path)
                continue
            except OSError as exc:
                raise ParameterError(self.argument, self.folder,
                                     f"cannot lock the output folder: {exc.strerror}") from None
            finally:
                with contextlib.suppress(OSError):
                    os.remove(tmp)
            self._held = True
            return self
        raise FolderBusy(self.argument, self.folder, f"could not take the lock {self.path} (contended)")

    def release(self) -> None:
        if self._held:
            self._held = False
            if self._read().get("pid") == os.getpid():
                with contextlib.suppress(FileNotFoundError):
                    os.remove(self.path)

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
        return False
