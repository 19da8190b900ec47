"""A wall-clock budget: the one deadline every long computation polls (``docs/limits.md``).

Estimates made before a run starts (:mod:`dynsys._limits`) refuse what cannot
fit; a :class:`Budget` ends what runs longer than the user allows.  A long call
takes ``max_seconds=`` (a number of seconds, ``None`` for no limit, or a
:class:`Budget` to share one deadline among several calls), every command takes
``--max-seconds`` (default :data:`DEFAULT_MAX_SECONDS`), and the work ends with
:attr:`dynsys.model.records.Status.TIME_LIMIT`, keeping what was finished and
saying so in the result's message.

Use
---
Convert the argument once at the entry point, then poll::

    from dynsys._budget import as_budget

    def long_call(..., max_seconds=None):
        budget = as_budget(max_seconds)          # validates; None -> no limit
        for i in budget.loop(MAX_STEPS):         # bounded twice: steps and time
            ...
            if done:
                break
        else:
            ...                                  # the loop ran out (see .ended_by)

or, in a hot loop, poll :meth:`Budget.expired` every few hundred iterations
(``time.monotonic`` costs ~50 ns; the heyoka run loop polls once per
:data:`POLL_EVERY` impacts and once per long-flight reduction, never per
Taylor step).  Pass the same :class:`Budget` object down to inner calls so that
they share one deadline (:meth:`Budget.within` gives an inner call a tighter
one).  A budget pickles as its *remaining* seconds and the wall-clock instant they end
at, so a process-pool or dask worker gets the deadline that is left when it takes the task
up (time spent in the pool's queue counts).

Bottom layer: imports only :mod:`dynsys._validate` and :mod:`dynsys._io`.
"""

from __future__ import annotations

import contextlib
import contextvars
import math
import time as _time

from dynsys._validate import ParameterError, _as_real

__all__ = ["DEFAULT_MAX_SECONDS", "POLL_EVERY", "Budget", "BoundedLoop", "as_budget", "UNLIMITED",
           "default_max_seconds", "accepts_budget", "OutOfTime", "process_started", "call_stoppable",
           "active", "scope", "set_process_budget"]

DEFAULT_MAX_SECONDS: float = 3600.0
"""Wall-clock budget of a ``dynsys`` command when ``--max-seconds`` is not given, s
(one hour: more than any command of the paper's scene needs on a 2-core machine;
``--max-seconds inf`` lifts it).  The Python API has no default limit
(``max_seconds=None``): a script chooses its own."""

def process_started() -> float:
    """``time.monotonic()`` at which this process started (Linux: ``/proc/self/stat`` field 22
    against ``CLOCK_BOOTTIME``, 10 ms resolution), else now.  The command line's budget
    counts from here, so the interpreter's start-up is inside ``--max-seconds``."""
    import os

    from dynsys._io import process_start_ticks

    now = _time.monotonic()
    ticks = process_start_ticks(os.getpid())
    if ticks is None or not hasattr(_time, "CLOCK_BOOTTIME"):
        return now
    age = _time.clock_gettime(_time.CLOCK_BOOTTIME) - ticks / os.sysconf("SC_CLK_TCK")
    return now - min(max(0.0, age), 3600.0)


def default_max_seconds() -> float:
    """The commands' budget when ``--max-seconds`` is not given: ``DYNSYS_MAX_SECONDS``
    (seconds, ``inf`` for none) if set, else :data:`DEFAULT_MAX_SECONDS`."""
    import os

    env = os.environ.get("DYNSYS_MAX_SECONDS")
    if not env:
        return DEFAULT_MAX_SECONDS
    try:
        x = float(env)
    except ValueError:
        raise ParameterError("DYNSYS_MAX_SECONDS", env, "must be a number of seconds (inf: no limit)") from None
    if math.isnan(x) or not x > 0.0:
        raise ParameterError("DYNSYS_MAX_SECONDS", env, "must be a number of seconds > 0 (inf: no limit)")
    return x


POLL_EVERY: int = 64
"""Iterations between two polls of the clock in a hot loop (the heyoka run loop:
64 impacts, ~0.3 ms at the paper's Γ; long flights are polled as they are reduced)."""


class Budget:
    """A wall-clock deadline, cheap to poll (``time.monotonic``).

    Parameters
    ----------
    max_seconds : float or None, default None
        Seconds allowed from ``started`` (> 0; ``None`` or ``inf``: no limit).
    argument : str, default "max_seconds"
        The name the user gave it (``--max-seconds``, ``max_seconds``): errors and
        the time-limit message name it.
    started : float, optional
        ``time.monotonic()`` at which the budget started (default: now).  The
        command line passes the instant ``dynsys`` started, so that start-up
        time counts.

    Attributes
    ----------
    max_seconds : float
        ``math.inf`` when unlimited.
    deadline : float
        ``time.monotonic()`` at which the budget is spent (``math.inf``: never).
    """

    __slots__ = ("max_seconds", "argument", "started", "deadline")

    def __init__(self, max_seconds: float | None = None, *, argument: str = "max_seconds",
                 started: float | None = None):
        if max_seconds is None:
            x = math.inf
        else:
            x = _as_real(argument, max_seconds)
            if math.isnan(x) or not x > 0.0:
                raise ParameterError(argument, max_seconds, "must be a number of seconds > 0 (inf: no limit)")
        self.max_seconds = x
        self.argument = argument
        self.started = _time.monotonic() if started is None else float(started)
        self.deadline = self.started + x  # inf stays inf

    # -- polling ---------------------------------------------------------------------
    @property
    def limited(self) -> bool:
        """False for a budget without a limit."""
        return self.deadline != math.inf

    def expired(self) -> bool:
        """True once the deadline has passed (always False when unlimited)."""
        return _time.monotonic() >= self.deadline

    def remaining(self) -> float:
        """Seconds left (>= 0; ``inf`` when unlimited)."""
        return max(0.0, self.deadline - _time.monotonic())

    def elapsed(self) -> float:
        """Seconds since the budget started."""
        return _time.monotonic() - self.started

    def within(self, max_seconds: float | None, *, argument: str | None = None) -> "Budget":
        """A budget that ends at the earlier of this deadline and ``max_seconds`` from now.

        For an inner call that must also stop on its own limit; the result names
        whichever argument sets the earlier deadline.
        """
        inner = Budget(max_seconds, argument=argument or self.argument)
        return inner if inner.deadline < self.deadline else self

    def reserve(self, seconds: float) -> "Budget":
        """A budget for the work that ends ``seconds`` earlier, leaving them for what must follow
        (a command printing its result); the same budget when unlimited or ``seconds <= 0``."""
        if not self.limited or not seconds > 0:
            return self
        b = Budget(None, argument=self.argument, started=self.started)
        b.max_seconds = self.max_seconds
        b.deadline = self.deadline - float(seconds)
        return b

    def loop(self, max_iterations: int, *, every: int = 1) -> "BoundedLoop":
        """``range(max_iterations)`` that also stops when the budget expires (see :class:`BoundedLoop`)."""
        return BoundedLoop(self, max_iterations, every=every)

    # -- reporting -------------------------------------------------------------------
    def message(self, what: str = "") -> str:
        """One line for a result's message: which budget ended the work and what was kept.

        ``what`` says what was finished (``"14 of 94 chunks kept in DIR"``).
        """
        head = f"wall-clock budget reached: {self.argument}={_fmt(self.max_seconds)} s"
        return f"{head}; {what}" if what else head

    def __repr__(self) -> str:
        if not self.limited:
            return f"Budget(no limit, {self.argument})"
        return f"Budget({self.argument}={_fmt(self.max_seconds)} s, {self.remaining():.3g} s left)"

    # a budget crosses a process boundary as the seconds it has left and the wall-clock (epoch) instant
    # they end at: a task waits in a pool's queue between its pickling and its unpickling, and that
    # wait counts (with the seconds alone, each queued task's deadline restarted when a worker took it up)
    def __reduce__(self):
        if not self.limited:
            return (_rebuild, (self.max_seconds, self.argument, None))
        left = self.remaining()
        return (_rebuild, (self.max_seconds, self.argument, left, _time.time() + left))


def _rebuild(max_seconds, argument, remaining, ends_at=None):
    b = Budget(None, argument=argument)
    b.max_seconds = max_seconds
    if remaining is not None:
        if ends_at is not None:  # the earlier of the two: never longer than what was left when sent
            remaining = min(remaining, max(0.0, ends_at - _time.time()))
        b.deadline = b.started + remaining
    return b


def _fmt(x: float) -> str:
    return "inf" if x == math.inf else f"{x:g}"


UNLIMITED = Budget(None)
"""A budget that never expires (what ``max_seconds=None`` means)."""


def as_budget(max_seconds=None, *, argument: str = "max_seconds") -> Budget:
    """The :class:`Budget` of a ``max_seconds=`` argument.

    ``None`` (no limit) -> :data:`UNLIMITED`; a :class:`Budget` is returned as it
    is (a shared deadline); a number of seconds (> 0, ``inf`` allowed) starts a new
    budget now.  Anything else is a :class:`~dynsys.ParameterError` naming ``argument``.
    """
    if max_seconds is None:
        return UNLIMITED
    if isinstance(max_seconds, Budget):
        return max_seconds
    return Budget(max_seconds, argument=argument)


# -----------------------------------------------------------------------------
# the active budget: what work that was not handed a budget (a compile, a cache
# load, a wait inside a lower layer) must still end by
# -----------------------------------------------------------------------------

_ACTIVE: contextvars.ContextVar = contextvars.ContextVar("dynsys_active_budget", default=None)
_PROCESS: list = [None]


def set_process_budget(budget: Budget | None) -> None:
    """The budget of this whole process (the command line's ``--max-seconds``; None: none).

    A process-wide deadline, inherited by forked workers (``time.monotonic`` is the
    same clock in every process of the machine)."""
    _PROCESS[0] = budget if budget is None or budget.limited else None


@contextlib.contextmanager
def scope(budget: Budget):
    """``with scope(budget):`` makes ``budget`` the :func:`active` one for the block (this thread's
    context), for the layers below that are not handed it: the compile of the analysis step
    (:mod:`dynsys.step.compiled`) waits at most until its deadline."""
    token = _ACTIVE.set(budget)
    try:
        yield budget
    finally:
        _ACTIVE.reset(token)


def active() -> Budget:
    """The budget the work running now must end by: the earlier of the innermost :func:`scope`
    and the process's (:func:`set_process_budget`); :data:`UNLIMITED` when neither is set."""
    a, p = _ACTIVE.get(), _PROCESS[0]
    if a is None or not a.limited:
        return p if p is not None else (a if a is not None else UNLIMITED)
    return a if p is None or a.deadline <= p.deadline else p


class OutOfTime(Exception):
    """The budget expired inside a layer that cannot return a partial result itself
    (a pool of tasks: :func:`dynsys.explore.sweeps.map_tasks`).

    Like :class:`dynsys._interrupt.Interrupted`, it carries ``notes`` (what was
    finished, added on the way up); the layer that owns the result catches it and
    returns that result with :attr:`~dynsys.model.records.Status.TIME_LIMIT`
    (a sweep keeps its finished chunks; a scene its finished outputs).
    ``done`` holds the indices of the tasks that finished, ``results`` their results.
    """

    def __init__(self, budget: Budget, notes=None, *, done=(), results=None):
        super().__init__(budget.message())
        self.budget = budget
        self.notes: list[str] = list(notes or [])
        self.done = tuple(done)
        self.results = results


class BoundedLoop:
    """Iterate ``0, 1, ..., max_iterations - 1`` while a budget lasts.

    ``for i in budget.loop(n):`` runs the body at most ``n`` times and stops
    early, before an iteration, once the budget has expired (polled every
    ``every`` iterations).  After the loop ``ended_by`` says why it ended:
    ``""`` (the body left with ``break``, or it is still running),
    ``"iterations"`` (``n`` reached) or ``"time"`` (the budget expired);
    ``count`` is the number of iterations started.
    """

    __slots__ = ("budget", "max_iterations", "every", "ended_by", "count")

    def __init__(self, budget: Budget, max_iterations: int, *, every: int = 1):
        if isinstance(max_iterations, bool) or int(max_iterations) != max_iterations or max_iterations < 0:
            raise ParameterError("max_iterations", max_iterations, "must be an integer >= 0")
        if isinstance(every, bool) or int(every) != every or every < 1:
            raise ParameterError("every", every, "must be an integer >= 1")
        self.budget = budget
        self.max_iterations = int(max_iterations)
        self.every = int(every)
        self.ended_by = ""
        self.count = 0

    @property
    def expired(self) -> bool:
        """The budget ended the loop."""
        return self.ended_by == "time"

    @property
    def exhausted(self) -> bool:
        """The iteration bound ended the loop."""
        return self.ended_by == "iterations"

    def __iter__(self):
        b, every = self.budget, self.every
        poll = b.limited
        for i in range(self.max_iterations):
            if poll and i % every == 0 and b.expired():
                self.ended_by = "time"
                return
            self.count = i + 1
            yield i
        self.ended_by = "iterations"


def accepts_budget(fn) -> bool:
    """Whether ``fn`` takes ``max_seconds=`` (so a caller passes its budget on only to
    functions that poll it; the others are bounded by their own limits and checked
    between calls)."""
    import inspect

    try:
        return "max_seconds" in inspect.signature(fn).parameters
    except (TypeError, ValueError):  # pragma: no cover - builtins without a signature
        return False


def call_stoppable(fn, args: tuple, budget: Budget, **kwargs):
    """``fn(*args, **kwargs)`` in a forked worker process that the budget's deadline stops.

    For code that cannot poll the clock (a compiled loop, a library call): the result
    comes back pickled; when the deadline passes first the worker is terminated
    (SIGTERM, then SIGKILL) and :class:`OutOfTime` is raised: nothing of its work is
    kept.  An exception in the worker is raised here again; so is one in sending its
    result (a result that does not pickle).  Arguments are not pickled (the worker is
    forked).  The worker ignores
    SIGINT and dies with this process (:func:`dynsys._interrupt.worker_init`); an
    interrupt here stops it too.  Unlimited budget: called here, directly.
    """
    if not budget.limited:
        return fn(*args, **kwargs)
    import multiprocessing

    from dynsys._interrupt import register_children, unregister_children

    ctx = multiprocessing.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_stoppable_child, args=(send, fn, args, kwargs), daemon=True)
    proc.start()
    send.close()
    register_children([proc.pid])
    try:
        if recv.poll(budget.remaining()):
            ok, value = recv.recv()
            proc.join(5.0)
            if ok:
                return value
            raise value
        raise OutOfTime(budget, [f"{getattr(fn, '__name__', 'the call')}: stopped in its worker process"])
    except EOFError:  # the worker died without an answer
        raise RuntimeError(f"the worker process running {getattr(fn, '__name__', fn)} died "
                           f"(exit code {proc.exitcode})") from None
    finally:
        if proc.is_alive():
            proc.terminate()
            proc.join(2.0)
            if proc.is_alive():
                proc.kill()
                proc.join(1.0)
        unregister_children([proc.pid])
        recv.close()


def _stoppable_child(send, fn, args, kwargs):
    from dynsys._interrupt import worker_init

    worker_init()
    try:
        out = (True, fn(*args, **kwargs))
    except BaseException as exc:  # noqa: BLE001 - handed to the parent, raised there
        out = (False, exc)
    try:
        try:
            send.send(out)
        except Exception as exc:  # noqa: BLE001 - a result (or exception) that does not pickle
            send.send((False, RuntimeError(f"the worker's result could not be sent back: {type(exc).__name__}: {exc}")))
    finally:
        send.close()
