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
  process's start time, the host and the wall time.  A second run into the folder is refused with a
  message naming the holder; a lock whose process no longer exists, or whose pid now
  names another process (another start time), is stale and is taken over, atomically.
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
    "WRITE_ERRNOS",
    "OutputError",
    "LOCK_NAME",
    "GUARD_NAME",
    "LOCK_FILES",
    "FolderLock",
    "FolderBusy",
    "atomic_path",
    "atomic_open",
    "atomic_write_text",
    "check_writable_folder",
    "check_output_file",
    "temp_name",
    "is_temp_name",
    "remove_temporaries",
    "process_start_ticks",
    "process_start_time",
    "lock_is_stale",
]

WRITE_ERRNOS: frozenset = frozenset({errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EPERM, errno.EDQUOT,
                                     errno.EFBIG, errno.EIO})
"""errnos of an output that could not be written for reasons of the environment (a full
disk or quota, a folder made read-only or inaccessible mid-run, an I/O error): reported
in one line naming the folder (exit 1), never a traceback."""


class OutputError(OSError):
    """Writing an output failed (one of :data:`WRITE_ERRNOS`); says where, what and what was kept.

    Attributes
    ----------
    folder : str
        The output folder.
    file : str
        The file that did not fit (its final name, never a temporary).
    written : list of str
        Outputs finished before the failure (complete files: every file is written
        atomically, so nothing half-written is left).
    note : str
        One line: what did not fit and the finished outputs.
    """

    def __init__(self, errno_: int, strerror: str, *, folder: str, file: str, written=()):
        super().__init__(errno_, strerror, file)
        self.folder = folder
        self.file = file
        self.written = list(written)
        kept = ", ".join(os.path.basename(p) for p in self.written) or "none"
        self.note = f"did not fit: {os.path.basename(file) or file}; finished outputs (complete, kept): {kept}"

    def __str__(self) -> str:
        return f"cannot write into {self.folder}: {self.strerror}; {self.note}"


LOCK_NAME = ".dynsys.lock"
"""Name of the lock file a run keeps in its output folder while it runs."""

GUARD_NAME = LOCK_NAME + ".takeover"
"""Name of the takeover guard (an empty file, ``flock``-ed while a stale lock is replaced;
created only when a stale lock is found, and left in place: removing a file others may
be waiting to lock would let two of them in)."""

LOCK_FILES = frozenset({LOCK_NAME, GUARD_NAME})
"""Files of the locking protocol in a locked folder (not outputs, not chunks)."""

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
        except OSError as exc:
            if exc.errno in WRITE_ERRNOS and not isinstance(exc, OutputError):
                # name the file the user asked for, not the temporary
                raise OSError(exc.errno, exc.strerror, final) from None
            raise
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


def check_output_file(argument: str, path) -> str:
    """Prove that a file can be written at ``path`` before computing it: its folder is created if
    needed and proved writable (:func:`check_writable_folder`), and ``path`` is not a folder; returns it."""
    path = os.fspath(path)
    if os.path.isdir(path):
        raise ParameterError(argument, path, "is a folder, not a file name")
    check_writable_folder(argument, os.path.dirname(path) or ".")
    return path


class FolderBusy(ParameterError):
    """Another live run holds the output folder's lock."""


def process_start_ticks(pid: int) -> int | None:
    """Start time of process ``pid`` in clock ticks after boot (``/proc/<pid>/stat`` field 22),
    or None (no such process, or not Linux).  With the pid it names one process for good:
    a pid reused by an unrelated process has another start time."""
    try:
        with open(f"/proc/{int(pid)}/stat", "rb") as f:
            data = f.read()
    except (OSError, ValueError):
        return None
    # field 2 (the command) is in parentheses and may hold spaces or ')': split after the last ')'
    rest = data[data.rfind(b")") + 2:].split()
    try:
        return int(rest[19])  # fields 3.. follow: field 22 is rest[22 - 3]
    except (IndexError, ValueError):
        return None


def _boot_time() -> float | None:
    """Wall-clock time of the boot (``btime`` of ``/proc/stat``), s since the epoch."""
    try:
        with open("/proc/stat", encoding="ascii") as f:
            for line in f:
                if line.startswith("btime "):
                    return float(line.split()[1])
    except (OSError, ValueError):
        pass
    return None


def process_start_time(pid: int) -> float | None:
    """Wall-clock start time of process ``pid`` (s since the epoch, ~1 s resolution), or None."""
    ticks = process_start_ticks(pid)
    boot = _boot_time()
    if ticks is None or boot is None:
        return None
    return boot + ticks / os.sysconf("SC_CLK_TCK")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    except (OverflowError, ValueError):  # not a pid at all
        return False
    return True


_START_SLACK_S = 2.0
"""A lock written at wall time ``started`` cannot belong to a process that started more
than this later (the start time has ~1 s resolution; the lock is written just after start)."""


def lock_is_stale(held: dict, host: str) -> bool:
    """Whether the lock content ``held`` (read from a ``.dynsys.lock``) names no running dynsys run.

    On the same host: its pid is gone, or the pid now belongs to another process (its
    start time, ``/proc/<pid>/stat`` field 22, differs from the one the lock recorded, or,
    for a lock without it, the process started after the lock was written).  A lock of
    another host is never stale (nothing can be checked from here); one without a pid
    (unreadable, empty) is stale.
    """
    pid = held.get("pid")
    if not isinstance(pid, int) or isinstance(pid, bool):
        return True
    if held.get("host") != host:
        return False
    if not _pid_alive(pid):
        return True
    recorded = held.get("pid_start")
    now = process_start_ticks(pid)
    if isinstance(recorded, int) and now is not None:
        return now != recorded
    started, began = held.get("started"), process_start_time(pid)
    if isinstance(started, (int, float)) and began is not None:
        return began > started + _START_SLACK_S
    return False


class FolderLock:
    """Exclusive lock of an output folder (or a sweep's chunk store) for the duration of one run.

    ``with FolderLock("--out", folder, what="dynsys scene x.toml"):`` creates
    ``folder/.dynsys.lock`` by ``os.link`` of a complete temporary (atomic, fails if it
    exists) holding ``{"pid", "pid_start", "host", "started", "what", "token"}``.  If
    the file exists and names a live run (:func:`lock_is_stale`: same pid *and* the same
    process start time, or another host) :class:`FolderBusy` is raised naming the
    holder.  A stale lock is taken over without a window between the check and the
    replacement: under an exclusive ``flock`` of ``folder/.dynsys.lock.takeover`` (the
    kernel releases it if its holder dies, so it can never go stale itself) the lock
    file is read again and, if it is still the same stale file (same inode and
    content), replaced by this run's lock with one atomic ``os.replace``; a racing
    taker that got the guard second finds the fresh lock and is refused.  ``stale``
    then says whose the lock was.  The lock is removed on exit (only if it is still
    this run's, by its token), interrupts included; a killed run leaves a stale
    lock, which the next run takes over.
    """

    def __init__(self, argument: str, folder, *, what: str = ""):
        self.argument = argument
        self.folder = os.fspath(folder)
        self.path = os.path.join(self.folder, LOCK_NAME)
        self.what = what
        self.stale: dict | None = None
        self._held = False
        self._token = ""

    def _read(self) -> dict:
        return self._read_stat()[1]

    def _read_stat(self) -> tuple[int | None, dict]:
        """(inode, content) of the lock file, read through one descriptor; (None, {}) if absent."""
        try:
            with open(self.path, encoding="utf-8") as f:
                ino = os.fstat(f.fileno()).st_ino
                text = f.read()
        except OSError:
            return None, {}
        try:
            data = json.loads(text or "{}")
        except ValueError:
            data = {}
        return ino, data if isinstance(data, dict) else {}

    def _write_temp(self, info: dict) -> str:
        tmp = temp_name(self.path)
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(info, f)
            f.flush()
            os.fsync(f.fileno())
        return tmp

    def _busy(self, held: dict) -> FolderBusy:
        return FolderBusy(self.argument, self.folder,
                          f"another dynsys run (pid {held.get('pid')} on {held.get('host')}, "
                          f"{held.get('what') or 'unknown command'}) is writing into this folder; "
                          f"wait for it or choose another folder (lock file {self.path})")

    def acquire(self) -> "FolderLock":
        me = socket.gethostname()
        self._token = f"{os.getpid()}-{_time.monotonic_ns()}-{os.urandom(4).hex()}"
        info = {"pid": os.getpid(), "pid_start": process_start_ticks(os.getpid()), "host": me,
                "started": _time.time(), "what": self.what, "token": self._token}
        for _ in range(8):  # bounded: create, or take a stale lock over (a few rounds under contention)
            try:
                tmp = self._write_temp(info)
            except OSError as exc:
                raise ParameterError(self.argument, self.folder,
                                     f"cannot lock the output folder: {exc.strerror}") from None
            try:
                try:
                    os.link(tmp, self.path)  # the lock appears complete, or not at all
                except FileExistsError:
                    pass
                except FileNotFoundError:  # our temporary was removed (a holder cleaning up): again
                    continue
                else:
                    self._held = True
                    return self
                ino, held = self._read_stat()
                if ino is None:
                    continue  # released meanwhile: try again
                if not lock_is_stale(held, me):
                    raise self._busy(held) from None
                if self._take_over(ino, held, tmp):
                    self.stale = held
                    self._held = True
                    return self
            except OSError as exc:
                if isinstance(exc, FolderBusy):
                    raise
                raise ParameterError(self.argument, self.folder,
                                     f"cannot lock the output folder: {exc.strerror}") from None
            finally:
                with contextlib.suppress(OSError):
                    os.remove(tmp)
        raise FolderBusy(self.argument, self.folder, f"could not take the lock {self.path} (contended)")

    def _take_over(self, ino: int, held: dict, tmp: str) -> bool:
        """Replace the stale lock (inode ``ino``, content ``held``) by ``tmp`` under the
        takeover guard; False if the lock file changed meanwhile (then look again)."""
        import fcntl

        guard = os.open(os.path.join(self.folder, GUARD_NAME), os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(guard, fcntl.LOCK_EX)  # released by the kernel when we close it or die
            ino2, held2 = self._read_stat()
            if ino2 != ino or held2 != held:
                return False  # taken over (or released) by another run while we waited
            os.replace(tmp, self.path)  # atomic: the stale file becomes ours in one step
            return True
        finally:
            os.close(guard)

    def release(self) -> None:
        if self._held:
            self._held = False
            if self._read().get("token") == self._token:
                with contextlib.suppress(FileNotFoundError):
                    os.remove(self.path)

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
        return False
