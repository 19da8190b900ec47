"""Clean interrupts: SIGINT/SIGTERM stop the work, the workers and the process, saying what was done.

* :class:`Interrupted` (a :class:`KeyboardInterrupt`) carries the signal and
  notes added on the way up (``"3 of 8 tasks finished"``, ``"chunks kept in
  DIR; resume with --resume"``, the files written).  Its :attr:`Interrupted.exit_code` is
  the shell convention 128 + signal: 130 for SIGINT, 143 for SIGTERM.
* :func:`handle_signals` (used by the command line) turns SIGTERM into the
  same exception as Ctrl-C, and makes a *second* signal exit at once: it kills
  the worker processes registered with :func:`register_children` (by pid, only
  ours) and calls ``os._exit``.
* :func:`worker_init` is the initializer of dynsys' process pools: workers
  draw no progress bars (the parent does), ignore SIGINT (a terminal sends
  Ctrl-C to the whole process group; the parent alone decides, cancels the
  queue and terminates them) and, on Linux, die
  with their parent (``PR_SET_PDEATHSIG``), so even a parent killed with
  SIGKILL leaves no worker behind.

Bottom layer: imports nothing from dynsys.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

__all__ = ["Interrupted", "interrupted", "handle_signals", "register_children", "unregister_children",
           "worker_init", "kill_children", "received", "raise_if_received"]


class Interrupted(KeyboardInterrupt):
    """The run was stopped by a signal; ``notes`` say what was finished."""

    def __init__(self, signum: int = signal.SIGINT, notes=None):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)
        self.notes: list[str] = list(notes or [])

    @property
    def exit_code(self) -> int:
        """128 + the signal number (130 for SIGINT, 143 for SIGTERM)."""
        return 128 + self.signum


def interrupted(exc: BaseException, note: str | None = None) -> Interrupted:
    """``exc`` (a KeyboardInterrupt) as an :class:`Interrupted`, with ``note`` appended."""
    out = exc if isinstance(exc, Interrupted) else Interrupted(signal.SIGINT)
    if note:
        out.notes.append(note)
    return out


_CHILDREN: set[int] = set()
_CHILD_LOCK = threading.Lock()
_STATE = {"first": None}


def register_children(pids) -> None:
    """Remember worker pids (ours) so that a second signal can kill them at once."""
    with _CHILD_LOCK:
        _CHILDREN.update(int(p) for p in pids if p)


def unregister_children(pids) -> None:
    with _CHILD_LOCK:
        _CHILDREN.difference_update(int(p) for p in pids if p)


def kill_children() -> None:
    """SIGKILL every registered worker (pids this process started)."""
    with _CHILD_LOCK:
        pids = list(_CHILDREN)
    for pid in pids:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)


def _handler(signum, frame):
    if _STATE.get("pid") not in (None, os.getpid()):
        # a forked worker before worker_init replaced this inherited handler (a pool stopped
        # while its workers start): SIGTERM ends it quietly, as SIG_DFL would, SIGINT is ignored;
        # raising Interrupted there printed a traceback from the pool's initializer
        if signum == signal.SIGTERM:
            os._exit(128 + int(signum))
        return
    if _STATE["first"] is not None:
        # second signal: no more cleanup, exit now
        kill_children()
        with contextlib.suppress(Exception):
            sys.stderr.write(f"\ndynsys: {signal.Signals(signum).name} again: exiting at once\n")
            sys.stderr.flush()
        os._exit(128 + int(_STATE["first"]))
    _STATE["first"] = signum
    raise Interrupted(signum)


def received() -> int | None:
    """The signal :func:`handle_signals` caught in this process, or None.  An exception that
    follows it is its consequence: a C extension importing when the signal came can turn the
    :class:`Interrupted` raised inside it into another error (heyoka's import of sympy leaves
    an ``AttributeError``), and the command line reports the signal, not that error."""
    return _STATE["first"] if _STATE.get("pid") == os.getpid() else None


def raise_if_received() -> None:
    """Raise :class:`Interrupted` if a signal was caught and swallowed on its way (a C
    extension's import can drop the exception entirely: the command would then go on)."""
    signum = received()
    if signum is not None:
        raise Interrupted(signum)


@contextlib.contextmanager
def handle_signals():
    """SIGINT and SIGTERM raise :class:`Interrupted` in the main thread; a second one exits at once.

    The previous handlers come back when the block ends normally; after an
    interrupt the exiting handler stays installed for the rest of the process.
    """
    if threading.current_thread() is not threading.main_thread():  # pragma: no cover - signals need the main thread
        yield
        return
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    _STATE["first"] = None
    _STATE["pid"] = os.getpid()  # the handler acts in this process only (not in forked workers)
    for s in old:
        signal.signal(s, _handler)
    try:
        yield
    finally:
        if _STATE["first"] is None:
            for s, h in old.items():
                signal.signal(s, h)
        # after an interrupt the hard-exit handler stays: a further signal while the
        # caller reports and the interpreter shuts down exits at once, same status


def worker_init() -> None:
    """Initializer of a worker process (see the module docstring)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    # the parent draws the progress bars (dynsys._progress): a worker's would interleave with them
    os.environ["DYNSYS_PROGRESS"] = "never"
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            PR_SET_PDEATHSIG = 1
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
            if os.getppid() == 1:  # the parent died before prctl took effect
                os._exit(1)
