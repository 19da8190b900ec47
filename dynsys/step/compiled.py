"""The impact step compiled with numba: one definition, in machine code for every layer.

The cores of :mod:`dynsys.step.kernel` — the map step with its derivatives
(:func:`~dynsys.step.kernel.step_core`), their composition
(:func:`~dynsys.step.kernel.compose_core`: Newton, continuation, locators,
cascades, Lyapunov exponents), a run (:func:`~dynsys.step.kernel.run_core`: the
kernel engine), many Γ lanes (:func:`~dynsys.step.kernel.lanes_core`: sweeps)
many starts (:func:`~dynsys.step.kernel.starts_core`: censuses, basins) and the
continuation's Newton corrector (:func:`~dynsys.step.kernel.correct_core`) —
are plain float arithmetic with bounded loops.  :func:`jit` compiles that
*existing* source with ``numba.njit``: it clones each function with its module
globals rebound to the compiled clones of the dynsys functions it calls (found
from its code object, recursively: the landing solve
:func:`dynsys.step.flight.land_core`, the phase reduction, the window rule, the
chatter rule of :mod:`dynsys.model.chatter`), so the Python functions stay plain
Python and run unchanged as the uncompiled form.  Compiled with ``fastmath`` off
(no contraction into FMA, no reassociation) and calling the same libm
functions, the compiled step gives the bits of the Python form
(``tests/test_compiled_step.py``, ``tests/test_lanes_compiled.py``).

When it runs compiled
---------------------
Starting numba in a fresh process costs about 0.3 s (import) and 0.45 s (its
first cached function loads the compiler's registries), against ~13 µs per
Python map step; :func:`kernels` therefore hands out the compiled forms once a
job announces enough work, or once the process has done that much on the Python
path (:data:`JIT_WORK_THRESHOLD`), or when they are already loaded; the
``DYNSYS_JIT`` environment variable (:data:`JIT_ENV`) forces ``always`` or
``never``.  The numbers do not depend on the choice.  Compiled code is cached
on disk (numba's ``cache=True``, next to the sources in ``__pycache__``), keyed
also by a fingerprint of the whole call graph (``_fingerprint``), so a
second process loads instead of compiling; :func:`compile_entries` returns the
costs.

Without an importable numba, :func:`available` is False: every layer runs the
Python form (and the sweep lanes may use the ``hy.cfunc`` kernel of
:mod:`dynsys.step.lanes`).  Units: phases rad, velocities g/ω, gaps g/ω².
"""

from __future__ import annotations

import hashlib
import importlib.util
import marshal
import math
import threading
import time
import types

import numpy as np

from dynsys._forms import callees
from dynsys.model.hybrid import takeoff_phase
from dynsys.step.flight import NO_LANDING, land_core
from dynsys._forms import rebind
from dynsys.step.kernel import (HOP_BUFFER, compose_core, correct_core, lanes_core, no_derivatives, run_core,
                                settle_core, starts_core, step_core)

__all__ = ["available", "jit", "compile_kernel", "land_lanes", "landings",
           "ENTRY_POINTS", "outputs_compose", "outputs_run", "hop_buffer", "JIT_ENV",
           "JIT_WORK_THRESHOLD", "jit_policy", "kernels", "compile_entries", "SETTLE_STATES"]

_LOCK = threading.Lock()
_JITTED: dict = {}
_KERNEL: dict = {}
_AVAILABLE: dict = {}


def available() -> bool:
    """Is numba importable (the ``"numba"`` lane kernel usable)?

    Tries the import (once per process, ~0.2 s): an installed numba that cannot
    load, e.g. one older than the installed numpy, counts as absent.
    """
    ok = _AVAILABLE.get("numba")
    if ok is None:
        try:
            ok = importlib.util.find_spec("numba") is not None
            if ok:
                import numba  # noqa: F401
        except Exception:  # noqa: BLE001 - any failure to load means: use the cfunc kernel
            ok = False
        _AVAILABLE["numba"] = ok
    return ok


_callees = callees  # the dynsys functions a function calls (dynsys._forms, one definition)


def _fingerprint(fn) -> str:
    """SHA-256 of the code of ``fn`` and of every dynsys function it calls (transitively),
    with the constants they read from their module globals.

    numba's cache checks only the source file of the function it caches, but a
    compiled function carries its callees' code, and module constants are frozen
    into it: the fingerprint, added to the cache key, makes an edit of any callee
    (or of a constant such as ``NEWTON_MAX_ITER``) a cache miss.
    """
    h = hashlib.sha256()
    seen: set = set()
    todo = [fn]
    while todo:
        f = todo.pop()
        if f in seen:
            continue
        seen.add(f)
        h.update(f"{f.__module__}.{f.__qualname__}".encode())
        h.update(marshal.dumps(f.__code__))
        for name in f.__code__.co_names:
            v = f.__globals__.get(name)
            if isinstance(v, (bool, int, float, str, tuple)):
                h.update(repr((name, v)).encode())
        todo.extend(_callees(f).values())
    return h.hexdigest()


def _source_cache(numba):
    """numba's FunctionCache with ``_fingerprint`` in its index key (None if numba's internals moved)."""
    try:
        from numba.core.caching import FunctionCache
    except ImportError:  # pragma: no cover - numba internals renamed
        return None

    class _SourceCache(FunctionCache):
        def __init__(self, py_func, fingerprint):
            super().__init__(py_func)
            self._fingerprint = fingerprint

        def _index_key(self, sig, codegen):
            return super()._index_key(sig, codegen) + (self._fingerprint,)

    return _SourceCache


def jit(fn):
    """``numba.njit(fn)`` of the same source, with the dynsys functions it calls compiled too.

    ``fn`` is cloned (same code object, a copy of its module globals in which
    every dynsys function it calls is replaced by its compiled clone), so ``fn``
    itself is left untouched.  Compiled once per process (``nogil=True``), with
    numba's on-disk cache keyed also by ``_fingerprint`` of the whole call
    graph (without a usable cache class: no disk cache).  Module constants are
    frozen at compile time (numba's rule for globals).
    """
    import numba

    with _LOCK:
        return _jit_locked(fn, numba)


def _jit_locked(fn, numba):
    d = _JITTED.get(fn)
    if d is not None:
        return d
    ns = dict(fn.__globals__)
    clone = types.FunctionType(fn.__code__, ns, fn.__name__, fn.__defaults__, fn.__closure__)
    clone.__qualname__ = fn.__qualname__
    clone.__module__ = fn.__module__
    clone.__doc__ = fn.__doc__
    d = numba.njit(nogil=True)(clone)
    cache = _source_cache(numba)
    if cache is not None:
        d._cache = cache(clone, _fingerprint(fn))  # Dispatcher.enable_caching with the fingerprint
    _JITTED[fn] = d  # before the callees: recursion terminates on cycles
    for name, callee in _callees(fn).items():
        ns[name] = _jit_locked(callee, numba)
    return d


def land_lanes(gamma, phase, tau_s, s_out, w_out, failed):
    """One landing per lane from rest on the plate at ``phase`` (compiled by :func:`jit`).

    The one-step form used by :func:`dynsys.step.lanes.lane_map`: ``s_out`` the
    flight time (rad), ``w_out`` the landing relative velocity (g/ω) of
    :func:`~dynsys.step.flight.land_core`; ``failed`` where it found none.
    Returns the number of failures.
    """
    n_failed = 0
    for i in range(gamma.shape[0]):
        code, s, w, _grazing = land_core(gamma[i], phase[i], 0.0, 0.0, tau_s[i])
        s_out[i] = s
        w_out[i] = w
        failed[i] = code == NO_LANDING
        if code == NO_LANDING:
            s_out[i] = math.nan
            w_out[i] = math.nan
            n_failed += 1
    return n_failed


# -----------------------------------------------------------------------------
# the analysis step's entry points (one definition: dynsys.step.kernel's cores)
# -----------------------------------------------------------------------------


SETTLE_STATES = rebind(settle_core, flight_derivatives=no_derivatives)
"""The census core :func:`~dynsys.step.kernel.settle_core` that computes no derivatives (it keeps only
states): the same source with :func:`~dynsys.step.kernel.no_derivatives` in place of the flight's
derivatives (``dynsys._forms.rebind``), bit for bit the same states."""

ENTRY_POINTS: tuple = (step_core, compose_core, run_core, lanes_core, starts_core, correct_core, SETTLE_STATES)
"""The functions :func:`kernels` serves compiled (or as Python, the same source): the cores of
:mod:`dynsys.step.kernel` with the paper's window rule (``.settle`` is :data:`SETTLE_STATES`)."""

JIT_ENV: str = "DYNSYS_JIT"
"""Environment variable choosing when the analysis step runs compiled: ``"auto"``
(default), ``"always"`` or ``"never"``."""

JIT_WORK_THRESHOLD: int = 20_000
"""Map steps after which ``"auto"`` switches a process to the compiled step.

Starting numba in a fresh process costs ~0.3 s (import) plus ~0.45 s (its first
cached function loads the compiler's registries; measured on the 2-core machine,
``docs/performance.md``); the Python step costs ~13 µs.  Below ~20 000 steps
(~0.25 s of Python) a job finishes sooner uncompiled, so ``"auto"`` compiles when a
job announces at least this much work, or once the process has done this much
on the Python path, or when the compiled step is already loaded.  The numbers do
not depend on the choice: the compiled step is the same source with the same
floating-point operations (fastmath off), bit for bit
(``tests/test_compiled_step.py``)."""

_PY_WORK = [0]


class _Kernels:
    """The entry points in one form: ``compiled`` True (numba) or False (the Python source)."""

    __slots__ = ("compiled", "map_step", "compose", "run", "lanes", "starts", "correct", "settle")

    def __init__(self, compiled, fns):
        self.compiled = compiled
        self.map_step, self.compose, self.run, self.lanes, self.starts, self.correct, self.settle = fns


_PYTHON = _Kernels(False, ENTRY_POINTS)


def jit_policy() -> str:
    """The value of :data:`JIT_ENV` (``"auto"`` when unset); a bad value is an error naming it."""
    import os

    from dynsys._validate import ParameterError

    v = os.environ.get(JIT_ENV, "auto").strip().lower() or "auto"
    if v not in ("auto", "always", "never"):
        raise ParameterError(JIT_ENV, v, "must be 'auto', 'always' or 'never'")
    return v


def kernels(work: int = 0) -> _Kernels:
    """The analysis step's entry points, compiled or Python (:data:`JIT_WORK_THRESHOLD`).

    Parameters
    ----------
    work : int
        Map steps the caller is about to take (an estimate): a large job compiles
        (or loads numba's cache) now.

    Returns
    -------
    object
        ``.map_step``, ``.compose``, ``.run``, ``.lanes``, ``.starts``, ``.correct``, ``.settle``
        (:data:`ENTRY_POINTS`) and ``.compiled``.
    """
    hit = _KERNEL.get("entries")
    if hit is not None:
        return hit
    policy = jit_policy()
    # the work test first: a small job never pays numba's import (~0.3 s) to learn it is there
    if policy == "never" or (policy == "auto" and work < JIT_WORK_THRESHOLD and _PY_WORK[0] < JIT_WORK_THRESHOLD):
        _PY_WORK[0] += max(work, 1)
        return _PYTHON
    if not available():
        _PY_WORK[0] += work
        return _PYTHON
    compile_entries()
    return _KERNEL["entries"]


def warm_for_workers() -> None:
    """Before a pool forks workers that run the analysis step: load the compiled entry points
    (by the :data:`JIT_ENV` policy, as for a job of :data:`JIT_WORK_THRESHOLD` steps) and import
    scipy.optimize (the closed forms' brentq), so the forked workers inherit both.

    A fresh worker otherwise pays numba's import and cache load (~0.8 s), scipy's import and
    its first 20 000 steps in Python, each: a scene's two-band cascade took 7.8 s on 2 workers
    against 1.1 s in one warm process (2-core machine, load 4).
    """
    kernels(JIT_WORK_THRESHOLD)
    import scipy.optimize  # noqa: F401


def compile_entries() -> dict:
    """Compile (or load from numba's cache) the analysis entry points once per process; their costs (s)."""
    with _LOCK:
        if "entries" in _KERNEL:
            return {"import_s": 0.0, "compile_s": 0.0, "cached": True}
    t0 = time.perf_counter()
    import numba  # noqa: F401  (timed apart from the compilation)

    t1 = time.perf_counter()
    fns = tuple(jit(f) for f in ENTRY_POINTS)
    _warm(fns)
    t2 = time.perf_counter()
    with _LOCK:
        _KERNEL["entries"] = _Kernels(True, fns)
    _COSTS.update(import_s=t1 - t0, compile_s=t2 - t1)
    return {"import_s": t1 - t0, "compile_s": t2 - t1, "cached": False}


_COSTS: dict = {}


def _warm(fns):
    """First calls on tiny problems: numba compiles (or loads from its cache) every entry now."""
    map_step, compose, run, lanes, starts, correct, settle = fns
    e = np.empty((4, 0))
    hb = hop_buffer()
    ts = takeoff_phase(2.0)
    map_step(0.5, -1.0, 2.0, ts, 0.5, 1e-12, 10, e)
    o = outputs_compose(1)
    compose(0.5, -1.0, 2.0, ts, 0.5, 1e-12, 10, 1, hb, *o)
    r = outputs_run((1,))
    run(2.0, ts, 0.5, 1e-12, 10, 0.0, 0, 0.0, 0.0, True, False, 0, 10.0, *r, np.empty((4, 2)))
    r2 = outputs_run((1, 1))
    lanes(np.array([2.0]), 0.5, 1e-12, 10, 0.0, 0, 0.0, 0.0, True, False, 0, 10.0, *r2,
          np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64), np.zeros(1), np.empty((4, 2)))
    starts(2.0, ts, 0.5, 1e-12, 10, np.array([0.5]), np.array([1.0]), 1, hb, np.empty((1, 1)), np.empty((1, 1)),
           np.empty((1, 1), dtype=np.int64), np.empty((1, 1), dtype=np.int64), np.empty(1, dtype=np.int64))
    oc = outputs_compose(1)
    correct(0.5, -1.0, 2.0, 0.0, 0.0, 1.0, 0, 2.0, 0.5, 1e-12, 10, 1, 1e-12, 2, hb, *oc, np.empty(12))
    i64 = np.int64
    settle(2.0, ts, 0.5, 1e-12, 10, np.array([0.5]), np.array([0.0]), np.array([1.0]), 2, 1, 1e-13, 8, hb,
           np.zeros(2, dtype=i64), np.empty((1, 2)), np.empty((1, 2)), np.empty((1, 2), dtype=i64),
           np.empty((1, 2), dtype=i64), np.empty(1, dtype=i64), np.empty(1, dtype=i64), np.empty(1, dtype=i64))


def hop_buffer():
    """A scratch buffer for the iterating cores' reuse of hop sequences (shape (4, HOP_BUFFER))."""
    return np.empty((4, HOP_BUFFER))


def outputs_compose(m: int, jacobian: bool = True):
    """The output arrays of :func:`dynsys.step.kernel.compose_core` for m steps."""
    return (np.empty(m), np.empty(m), np.empty(m, dtype=np.int64), np.empty(m), np.empty(m, dtype=np.int64),
            np.empty(m, dtype=np.int64), np.empty(m), np.empty(m), np.empty(m, dtype=np.bool_),
            np.empty((m if jacobian else 0, 8)))


def outputs_run(shape):
    """The output arrays of :func:`dynsys.step.kernel.run_core` (shape (n,)) or lanes_core (shape (lanes, n))."""
    return (np.empty(shape), np.empty(shape, dtype=np.int64), np.empty(shape), np.empty(shape, dtype=np.int64),
            np.empty(shape), np.empty(shape), np.empty(shape), np.empty(shape + (4,)))


def compile_kernel() -> dict:
    """Build the compiled lane kernels once per process; returns their costs (s).

    The whole-run lanes (:func:`dynsys.step.kernel.lanes_core`) and the one-step
    landings (:func:`land_lanes`): ``{"import_s": numba import, "compile_s":
    compile or cache load, "cached": whether they were already built}``.
    """
    with _LOCK:
        if "land" in _KERNEL and "entries" in _KERNEL:
            return {"import_s": 0.0, "compile_s": 0.0, "cached": True}
    costs = compile_entries()
    t1 = time.perf_counter()
    one_step = jit(land_lanes)
    one_step(np.array([2.0]), np.array([0.6]), np.array([0.5]), np.empty(1), np.empty(1), np.zeros(1, dtype=np.bool_))
    with _LOCK:
        _KERNEL["land"] = one_step
    return {"import_s": costs["import_s"], "compile_s": costs["compile_s"] + time.perf_counter() - t1,
            "cached": costs["cached"]}


def landings(gamma: np.ndarray, phase: np.ndarray, tau_s: np.ndarray):
    """Flight times (rad), landing velocities (g/ω) and failures of lanes departing from rest at ``phase``."""
    compile_kernel()
    n = gamma.shape[0]
    s, w, failed = np.empty(n), np.empty(n), np.zeros(n, dtype=np.bool_)
    f64 = np.float64
    _KERNEL["land"](np.ascontiguousarray(gamma, dtype=f64), np.ascontiguousarray(phase, dtype=f64),
                    np.ascontiguousarray(tau_s, dtype=f64), s, w, failed)
    return s, w, failed
