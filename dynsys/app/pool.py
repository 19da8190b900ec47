"""A bounded pool of worker processes whose running jobs can be cancelled, shared fairly by sessions.

Why processes, and why not ``concurrent.futures.ProcessPoolExecutor``: a request of the
explorer runs compiled code (numba, heyoka) that a thread cannot stop, and an executor can only
cancel a job that has not started.  Here each worker is a long-lived process (spawned, so the
server's threads and event loop are never forked) that keeps its numba and heyoka compile
caches warm between jobs; a job is cancelled by SIGINT to its worker, which the job's own
interrupt handling (:func:`dynsys._interrupt.handle_signals`, the same the command line uses)
turns into a clean stop of the job and of any pool it started — the worker stays warm and
takes the next job.  A worker that does not answer within the pool's ``grace_s`` of the
SIGINT is killed with its process group (its own pools' workers included) and replaced.

Scheduling: each job belongs to a *session* (a browser page) and a *slot* (a panel of that
page).  A new job in an occupied (session, slot) cancels the older one, queued or running
("a newer request from the same page cancels an older one").  A free worker takes the next job
of the session served least recently, so a page that sends many requests cannot starve
another (round robin over sessions); every job has a deadline after which it is stopped even
if its own budget did not end it.

The workers run in their own session (``setsid``: a Ctrl-C in the server's terminal reaches
the server only, which then stops them), die with the server (``PR_SET_PDEATHSIG``) and are
stopped by :meth:`WorkerPool.close` (SIGTERM to each process group, SIGKILL after a grace).

This module knows nothing about dynsys' commands: a job is a picklable callable and its
arguments (the command line layer hands in the functions, :mod:`dynsys.commands.explore`).
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import dataclasses
import itertools
import math
import multiprocessing
import os
import signal
import threading
import time
import traceback

__all__ = ["Outcome", "WorkerPool", "DEFAULT_GRACE_S", "MAX_QUEUED_PER_SESSION"]

DEFAULT_GRACE_S: float = 1.5
"""Seconds a worker has to end a cancelled job (after SIGINT) before it is killed and replaced;
also the slack past a job's deadline before the pool stops it."""

MAX_QUEUED_PER_SESSION: int = 16
"""Jobs one session may have waiting; more are refused (the page never needs as many)."""

STOP_TIMEOUT_S: float = 5.0
"""Seconds :meth:`WorkerPool.close` waits for a worker after SIGTERM before SIGKILL."""


@dataclasses.dataclass
class Outcome:
    """How a job ended.

    ``kind``: ``"result"`` (``value`` is what the callable returned), ``"cancelled"``
    (superseded by a newer job of its slot, or its client went away), ``"time-limit"`` (the
    pool stopped it past its deadline), ``"error"`` (the callable raised: ``message`` is the
    traceback's last line, ``detail`` the traceback), ``"worker-died"``, ``"busy"`` (refused:
    too many queued) or ``"closed"`` (the pool is shutting down).
    """

    kind: str
    value: object = None
    message: str = ""
    detail: str = ""
    worker: int | None = None
    queued_s: float = 0.0
    run_s: float = 0.0


@dataclasses.dataclass(eq=False)
class _Job:
    id: int
    fn: object
    args: tuple
    session: str
    slot: str | None
    deadline: float
    future: asyncio.Future
    submitted: float = dataclasses.field(default_factory=time.monotonic)
    started: float | None = None
    worker: "_Worker | None" = None
    stopping: str | None = None  # why the pool stops it ("cancelled" / "time-limit")
    stop_message: str = ""


class _Worker:
    """The parent's handle on one worker process."""

    def __init__(self, pool: "WorkerPool", index: int):
        self.pool = pool
        self.index = index
        # spawned (the server's threads and event loop are not forked) and not daemonic: a job
        # may start a pool of its own (a basin image, the chart), which a daemon may not
        ctx = multiprocessing.get_context("spawn")
        self.conn, child = ctx.Pipe(duplex=True)
        self.process = ctx.Process(target=_worker_main, args=(child, pool.initializer), daemon=False,
                                   name=f"dynsys-explore-worker-{index}")
        self.state = "starting"  # starting -> warming -> idle <-> busy -> dead
        self.info: object = None  # what the initializer returned (warm-up costs)
        self.job: _Job | None = None
        self.started_at = time.monotonic()
        self.kill_handle: asyncio.TimerHandle | None = None
        self.process.start()
        child.close()
        self.pid = self.process.pid
        self.reader = threading.Thread(target=self._read, name=f"dynsys-explore-reader-{index}", daemon=True)
        self.reader.start()

    def _read(self):
        """Blocking reads of the worker's messages, handed to the event loop (one thread per worker)."""
        loop = self.pool.loop
        while True:
            try:
                msg = self.conn.recv()
            except (EOFError, OSError):
                msg = ("dead", None, None)
            except Exception as exc:  # an unpicklable answer: the job failed, the stream may be lost
                msg = ("dead", None, f"unreadable answer: {exc!r}")
            with contextlib.suppress(RuntimeError):  # the loop is closed: the server is gone
                loop.call_soon_threadsafe(self.pool._on_message, self, msg)
            if msg[0] == "dead":
                return

    def interrupt(self):
        with contextlib.suppress(OSError):
            os.kill(self.pid, signal.SIGINT)

    def kill(self):
        """SIGKILL the worker's process group (it and every process it started)."""
        with contextlib.suppress(OSError):
            os.killpg(self.pid, signal.SIGKILL)
        with contextlib.suppress(OSError):
            os.kill(self.pid, signal.SIGKILL)


class WorkerPool:
    """``size`` worker processes running jobs for sessions (module docstring).

    Parameters
    ----------
    size : int
        Worker processes (the most jobs that run at once).
    initializer : callable, optional
        Picklable; run once in each worker before its first job (e.g. loading the compiled
        step); what it returns is kept as the worker's ``info`` (shown by :meth:`status`).
    grace_s : float, default :data:`DEFAULT_GRACE_S`
    """

    def __init__(self, size: int, *, initializer=None, grace_s: float = DEFAULT_GRACE_S,
                 max_queued_per_session: int = MAX_QUEUED_PER_SESSION):
        if not (isinstance(size, int) and size >= 1):
            raise ValueError(f"size must be a positive int, got {size!r}")
        self.size = size
        self.initializer = initializer
        self.grace_s = float(grace_s)
        self.max_queued = int(max_queued_per_session)
        self.loop: asyncio.AbstractEventLoop | None = None
        self.workers: list[_Worker] = []
        self._pending: dict[str, collections.deque] = {}
        self._served: dict[str, float] = {}
        self._slots: dict[tuple, _Job] = {}
        self._ids = itertools.count(1)
        self._closing = False
        self.replaced = 0  # workers killed and replaced (a cancel or a deadline they did not honour)
        self.completed = 0

    # -- life cycle --------------------------------------------------------------
    def start(self, loop=None) -> "WorkerPool":
        """Spawn the workers (they warm up in the background; jobs wait for a ready worker)."""
        self.loop = loop or asyncio.get_running_loop()
        self.workers = [_Worker(self, i) for i in range(self.size)]
        return self

    def close(self, timeout: float = STOP_TIMEOUT_S) -> None:
        """Stop every worker and its process group: SIGTERM, then SIGKILL after ``timeout`` s;
        unfinished jobs end as ``"closed"``.  Safe to call twice, from any thread."""
        self._closing = True
        for w in self.workers:
            with contextlib.suppress(OSError):
                os.killpg(w.pid, signal.SIGTERM)
            with contextlib.suppress(Exception):
                w.conn.send(None)
        end = time.monotonic() + timeout
        for w in self.workers:
            w.process.join(max(0.0, end - time.monotonic()))
            if w.process.is_alive():
                w.kill()
                w.process.join(timeout)
            # the worker's own children (a pool it had started) go with its group
            with contextlib.suppress(OSError):
                os.killpg(w.pid, signal.SIGKILL)
        for w in self.workers:
            with contextlib.suppress(Exception):
                w.conn.close()
        jobs = [j for q in self._pending.values() for j in q] + [w.job for w in self.workers if w.job]
        self._pending.clear()
        for j in jobs:
            self._finish(j, Outcome("closed", message="the explorer is shutting down"))

    def pids(self) -> list[int]:
        return [w.pid for w in self.workers]

    def status(self) -> dict:
        """JSON-ready: each worker's state (``starting``, ``warming``, ``idle``, ``busy``), what its
        warm-up cost, and the jobs waiting per session."""
        now = time.monotonic()
        return {"size": self.size, "replaced": self.replaced, "completed": self.completed,
                "workers": [{"index": w.index, "pid": w.pid, "state": w.state, "info": w.info,
                             "for_s": now - (w.job.started if w.job and w.job.started else w.started_at)}
                            for w in self.workers],
                "queued": {s: len(q) for s, q in self._pending.items() if q}}

    # -- jobs --------------------------------------------------------------------
    async def run(self, fn, args: tuple = (), *, session: str = "", slot: str | None = None,
                  deadline: float = math.inf) -> Outcome:
        """Run ``fn(*args)`` in a worker; returns its :class:`Outcome`.

        ``deadline`` (``time.monotonic()``): the pool stops the job ``grace_s`` after it
        (the callable's own budget should end it first).  Cancelling the awaiting task (a
        client that went away) cancels the job.
        """
        if self._closing:
            return Outcome("closed", message="the explorer is shutting down")
        q = self._pending.setdefault(session, collections.deque())
        if slot is not None and (old := self._slots.get((session, slot))) is not None:
            self.cancel(old, "superseded by a newer request from the same page")
        if len(q) >= self.max_queued:
            return Outcome("busy", message=f"more than {self.max_queued} requests of this page are waiting")
        job = _Job(next(self._ids), fn, tuple(args), session, slot, float(deadline), self.loop.create_future())
        q.append(job)
        if slot is not None:
            self._slots[(session, slot)] = job
        if math.isfinite(job.deadline):  # a job still waiting at its deadline is answered then
            self.loop.call_at(self._loop_time(job.deadline), self._expired_in_queue, job)
        self._dispatch()
        try:
            return await asyncio.shield(job.future)
        except asyncio.CancelledError:
            self.cancel(job, "the client went away")
            raise

    def cancel(self, job: _Job, reason: str = "cancelled") -> None:
        """Cancel a queued job at once; stop a running one (SIGINT, then kill after the grace)."""
        if job.future.done():
            return
        if job.worker is None:
            with contextlib.suppress(ValueError):
                self._pending.get(job.session, collections.deque()).remove(job)
            self._finish(job, Outcome("cancelled", message=reason))
            return
        self._stop(job, "cancelled", reason)

    def _stop(self, job: _Job, kind: str, reason: str) -> None:
        if job.stopping is not None:
            return
        job.stopping, job.stop_message = kind, reason
        w = job.worker
        # the client hears at once; the worker is free once it has stopped (or been replaced)
        self._finish(job, Outcome(kind, message=reason, worker=w.index, queued_s=job.started - job.submitted,
                                  run_s=time.monotonic() - job.started))
        w.interrupt()
        w.kill_handle = self.loop.call_later(self.grace_s, self._kill_stuck, w, job)

    def _kill_stuck(self, w: _Worker, job: _Job) -> None:
        if w.job is job and w.state == "busy":
            self.replaced += 1
            w.kill()  # its reader sees EOF: _on_message("dead") replaces it

    def _finish(self, job: _Job, outcome: Outcome) -> None:
        if job.slot is not None and self._slots.get((job.session, job.slot)) is job:
            del self._slots[(job.session, job.slot)]
        if not job.future.done():
            job.future.set_result(outcome)

    def _dispatch(self) -> None:
        if self._closing:
            return
        for w in self.workers:
            if w.state != "idle":
                continue
            ready = [s for s, q in self._pending.items() if q]
            if not ready:
                return
            session = min(ready, key=lambda s: self._served.get(s, -math.inf))
            job = self._pending[session].popleft()
            self._served[session] = time.monotonic()
            job.worker, job.started = w, time.monotonic()
            w.job, w.state = job, "busy"
            try:
                w.conn.send((job.id, job.fn, job.args))
            except Exception as exc:  # an unpicklable job, or the worker just died
                w.job, w.state = None, "idle" if w.process.is_alive() else "dead"
                self._finish(job, Outcome("error", message=f"cannot send the job: {exc!r}", worker=w.index))
                continue
            if math.isfinite(job.deadline):
                self.loop.call_at(self._loop_time(job.deadline + self.grace_s), self._overdue, job)

    def _expired_in_queue(self, job: _Job) -> None:
        if job.worker is None and not job.future.done():
            with contextlib.suppress(ValueError):
                self._pending.get(job.session, collections.deque()).remove(job)
            states = ", ".join(sorted({w.state for w in self.workers}))
            self._finish(job, Outcome("time-limit", message=f"no worker was free within the budget "
                                      f"(waited {time.monotonic() - job.submitted:.3g} s; workers {states})",
                                      queued_s=time.monotonic() - job.submitted))

    def _loop_time(self, monotonic: float) -> float:
        return self.loop.time() + (monotonic - time.monotonic())

    def _overdue(self, job: _Job) -> None:
        if job.worker is not None and job.worker.job is job and not job.future.done():
            self._stop(job, "time-limit", "the job did not end within its budget and was stopped")

    def _on_message(self, w: _Worker, msg) -> None:
        kind, job_id, payload = msg
        if kind == "state":
            w.state, w.info = job_id, payload
            if w.state == "idle":
                self._dispatch()
            return
        job = w.job
        if kind == "dead":
            self._replace(w, payload)
            return
        if job is None or job.id != job_id:  # a late answer of a job already given up
            return
        if w.kill_handle is not None:
            w.kill_handle.cancel()
            w.kill_handle = None
        w.job, w.state = None, "idle"
        self.completed += 1
        times = dict(worker=w.index, queued_s=job.started - job.submitted, run_s=time.monotonic() - job.started)
        if kind == "result":
            self._finish(job, Outcome("result", value=payload, **times))
        elif kind == "cancelled":
            self._finish(job, Outcome(job.stopping or "cancelled", message=job.stop_message or "interrupted",
                                      **times))
        else:
            last = (payload or "").strip().splitlines()[-1:] or ["error"]
            self._finish(job, Outcome("error", message=last[0], detail=payload or "", **times))
        self._dispatch()

    def _replace(self, w: _Worker, why) -> None:
        job = w.job
        w.state, w.job = "dead", None
        with contextlib.suppress(Exception):
            w.process.join(1.0)
        code = w.process.exitcode
        if job is not None:
            self._finish(job, Outcome("worker-died", message=f"the worker process ended (exit code {code})"
                                      + (f": {why}" if why else ""), worker=w.index))
        if self._closing:
            return
        with contextlib.suppress(OSError):
            os.killpg(w.pid, signal.SIGKILL)  # anything it had started
        with contextlib.suppress(Exception):
            w.conn.close()
        self.workers[w.index] = _Worker(self, w.index)


# -----------------------------------------------------------------------------
# the worker process
# -----------------------------------------------------------------------------


def _worker_main(conn, initializer) -> None:
    """A worker: its own session, SIGINT ignored between jobs and turned into a clean stop during one."""
    from dynsys._interrupt import handle_signals, worker_init

    with contextlib.suppress(OSError):
        os.setsid()  # a Ctrl-C in the server's terminal is the server's to handle
    worker_init()  # SIGINT ignored, SIGTERM default, dies with the server (Linux)
    conn.send(("state", "warming", None))
    info = None
    if initializer is not None:
        try:
            info = initializer()
        except Exception as exc:  # a failed warm-up: the jobs still run (and compile when they must)
            info = {"warm_up_error": repr(exc)}
    conn.send(("state", "idle", info))
    while True:
        job_id, out = None, None
        try:
            msg = conn.recv()
            if msg is None:
                return
            job_id, fn, args = msg
            try:
                with handle_signals():  # SIGINT/SIGTERM -> Interrupted, as in the command line
                    out = ("result", job_id, fn(*args))
            except KeyboardInterrupt:
                out = ("cancelled", job_id, None)
            except Exception:
                out = ("error", job_id, traceback.format_exc(limit=8))
            finally:
                # from here no signal interrupts the answer being written
                signal.signal(signal.SIGINT, signal.SIG_IGN)
                signal.signal(signal.SIGTERM, signal.SIG_DFL)
        except KeyboardInterrupt:  # a cancel that arrived as the job ended
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            out = ("cancelled", job_id, None) if job_id is not None and out is None else out
        except (EOFError, OSError):
            return
        if out is not None:
            try:
                conn.send(out)
            except (EOFError, OSError, BrokenPipeError):
                return
            except Exception as exc:  # the result would not pickle
                conn.send(("error", job_id, f"the result could not be sent: {exc!r}"))
