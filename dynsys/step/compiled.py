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

        def save_overload(self, sig, data):
            if _DEFERRED is not None:  # a compile-ahead child: every file is written at the end, at once
                _DEFERRED.append((self, sig, data))
                return
            super().save_overload(sig, data)

    return _SourceCache


_DEFERRED: list | None = None
"""In a compile-ahead child (:func:`_child_main`): the cache entries compiled so far, written
to numba's cache only when all are compiled (:func:`_publish`), so that a child stopped by a
deadline or an interrupt leaves no file behind, neither half-written nor a partial set."""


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


WAIT_WORK: int = 2_000_000
"""Map steps of one job above which a process with a cold cache waits for the compile instead
of running the Python form meanwhile: ~13 µs a Python step makes 2 000 000 steps ~26 s of
Python, more than the ~15-20 s a cold compile takes (2-core machine)."""

LOAD_MIN_SECONDS: float = 1.0
"""Loading the compiled step from numba's cache costs ~0.3 s (import) + ~0.5 s (registries),
more under load, and cannot be stopped: with less of the active budget left than this, the
work goes on in the Python form instead (the budget's own polling ends it)."""


def kernels(work: int = 0, *, wait: bool | None = None, budget=None) -> _Kernels:
    """The analysis step's entry points, compiled or Python (:data:`JIT_WORK_THRESHOLD`).

    Parameters
    ----------
    work : int
        Map steps the caller is about to take (an estimate): a large job uses the
        compiled step, loading numba's cache now, or, when the cache is cold, compiling
        it ahead in a child process (:func:`prepare`).
    wait : bool, optional
        With a cold cache: True waits for the compile (until ``budget`` ends; then the
        Python form), False takes the Python form now and the compiled one from a later
        call once the child has finished (a caller that asks again between blocks).
        Default: wait only when ``work`` >= :data:`WAIT_WORK`.
    budget : Budget, optional
        The deadline of the caller (default: :func:`dynsys._budget.active`).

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
    if wait is None:
        wait = policy == "always" or work >= WAIT_WORK
    if not prepare("analysis", wait=wait, budget=budget):
        _PY_WORK[0] += work
        return _PYTHON
    _build_analysis()
    return _KERNEL["entries"]


def warm_for_workers(budget=None) -> None:
    """Before a pool forks workers that run the analysis step: load the compiled entry points
    (by the :data:`JIT_ENV` policy, as for a job of :data:`JIT_WORK_THRESHOLD` steps; a cold cache
    is compiled ahead and waited for until ``budget`` ends) and import scipy.optimize (the closed
    forms' brentq), so the forked workers inherit both.

    A fresh worker otherwise pays numba's import and cache load (~0.8 s), scipy's import and
    its first 20 000 steps in Python, each: a scene's two-band cascade took 7.8 s on 2 workers
    against 1.1 s in one warm process (2-core machine, load 4).
    """
    kernels(JIT_WORK_THRESHOLD, wait=True, budget=budget)
    import scipy.optimize  # noqa: F401


def compile_entries(budget=None) -> dict:
    """Compile (or load from numba's cache) the analysis entry points once per process; their costs (s).

    A cold cache is compiled in a child process (:func:`prepare`) and then loaded here;
    ``{"import_s": numba import, "compile_s": the child's compile and this load, "cached":
    already loaded in this process, "ahead_s": the child's share}``.  With a ``budget`` (default:
    the active one) that ends first: :class:`dynsys._budget.OutOfTime`.
    """
    from dynsys._budget import OutOfTime, active

    with _LOCK:
        if "entries" in _KERNEL:
            return {"import_s": 0.0, "compile_s": 0.0, "cached": True, "ahead_s": 0.0}
    t0 = time.perf_counter()
    import numba  # noqa: F401  (timed apart from the compilation)

    t1 = time.perf_counter()
    b = budget if budget is not None else active()
    if not prepare("analysis", wait=True, budget=b):
        raise OutOfTime(b, [f"{GROUPS['analysis']['label']}: not finished within the budget"])
    ta = time.perf_counter()
    _build_analysis()
    t2 = time.perf_counter()
    _COSTS.update(import_s=t1 - t0, compile_s=t2 - t1, ahead_s=ta - t1)
    return {"import_s": t1 - t0, "compile_s": t2 - t1, "cached": False, "ahead_s": ta - t1}


_COSTS: dict = {}


def _build_analysis() -> None:
    """The analysis group in this process: jit and first calls (numba compiles, or loads its cache)."""
    with _BUILD_LOCK:
        if "entries" in _KERNEL and "land" in _KERNEL:
            return
        fns = tuple(jit(f) for f in ENTRY_POINTS)
        _warm(fns)
        one_step = jit(land_lanes)
        one_step(np.array([2.0]), np.array([0.6]), np.array([0.5]), np.empty(1), np.empty(1),
                 np.zeros(1, dtype=np.bool_))
        with _LOCK:
            _KERNEL["land"] = one_step
            _KERNEL["entries"] = _Kernels(True, fns)
        _stamp_built("analysis")


_BUILD_LOCK = threading.RLock()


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
           np.empty((1, 2), dtype=i64), np.empty(1, dtype=i64), np.empty(1, dtype=i64), np.empty(1, dtype=i64),
           np.zeros(1, dtype=i64))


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
    landings (:func:`land_lanes`), built with the analysis entry points
    (:func:`compile_entries`): ``{"import_s": numba import, "compile_s":
    compile or cache load, "cached": whether they were already built}``.
    """
    costs = compile_entries()
    return {"import_s": costs["import_s"], "compile_s": costs["compile_s"], "cached": costs["cached"]}


def landings(gamma: np.ndarray, phase: np.ndarray, tau_s: np.ndarray):
    """Flight times (rad), landing velocities (g/ω) and failures of lanes departing from rest at ``phase``."""
    compile_kernel()
    n = gamma.shape[0]
    s, w, failed = np.empty(n), np.empty(n), np.zeros(n, dtype=np.bool_)
    f64 = np.float64
    _KERNEL["land"](np.ascontiguousarray(gamma, dtype=f64), np.ascontiguousarray(phase, dtype=f64),
                    np.ascontiguousarray(tau_s, dtype=f64), s, w, failed)
    return s, w, failed


# -----------------------------------------------------------------------------
# compiling ahead: a cold cache is compiled in a child process, inside the budget
# -----------------------------------------------------------------------------
#
# A cold compile of the analysis step takes ~15-20 s and cannot be stopped once numba is
# in it; its cache load ~0.8 s.  Both used to happen outside every --max-seconds.  Now:
#
# * a *stamp* (a small JSON file beside numba's cache, keyed by the call-graph fingerprints,
#   numba, numpy and Python) says that numba's cache holds a group's compiled code, so a
#   process learns "warm or cold" without importing numba;
# * warm: the code is loaded in this process, unless less than LOAD_MIN_SECONDS of the
#   active budget is left (then the Python form: the same bits, slower, polled);
# * cold: a child process compiles the group (one per machine and group, under an flock)
#   while this process runs the Python form (a caller that asks again between blocks, such
#   as a census, switches to the compiled form once the child has finished) or waits for it,
#   until the budget ends;
# * the child writes nothing until everything is compiled (numba's saves are deferred), then
#   writes every cache file and the stamp with its termination signals blocked: a child
#   stopped by a deadline or an interrupt leaves no cache file behind, half-written or not;
# * the child lives as long as the longest budget of the work waiting for it (a watchdog
#   thread stops it at that deadline and at exit), ignores SIGINT, and exits within 0.1 s
#   once its parent is gone.

GROUPS: dict = {}
"""Compile-ahead groups: name -> {"functions", "build", "label"} (:func:`register_group`)."""


def register_group(name: str, *, functions, build: str, label: str) -> None:
    """Declare a set of functions compiled together (``functions``: their Python forms, whose
    fingerprints key the stamp; ``build``: ``"module:function"`` that jits and calls them once,
    run by the child and, to load the cache, by the process itself; ``label``: its progress bar)."""
    GROUPS[name] = {"functions": tuple(functions), "build": build, "label": label}


register_group("analysis", functions=ENTRY_POINTS + (land_lanes,), build="dynsys.step.compiled:_build_analysis",
               label="compiling the analysis step, once per machine")

_AHEAD: dict = {}
_KEYS: dict = {}
_READY: set = set()
_AHEAD_LOCK = threading.RLock()
_PUBLISH_LOCK = threading.Lock()
AHEAD_ENV: str = "DYNSYS_JIT_AHEAD"
"""``DYNSYS_JIT_AHEAD=0`` compiles a cold cache in this process, as before compile-ahead (benchmarks)."""


def _numba_version() -> str:
    try:
        from importlib.metadata import version

        return version("numba")
    except Exception:  # noqa: BLE001 - no metadata: the key still changes with the sources
        return "?"


def group_key(name: str) -> str:
    """The stamp key of a group: its call graphs' fingerprints, numba, numpy, Python, the cache folder."""
    k = _KEYS.get(name)
    if k is None:
        import os
        import sys

        h = hashlib.sha256(name.encode())
        for f in GROUPS[name]["functions"]:
            h.update(_fingerprint(f).encode())
        for part in (_numba_version(), np.__version__, sys.version, sys.implementation.cache_tag or "",
                     os.environ.get("NUMBA_CACHE_DIR", ""), os.path.dirname(os.path.abspath(__file__))):
            h.update(b"\0" + str(part).encode())
        k = _KEYS[name] = h.hexdigest()
    return k


def stamp_dir() -> str:
    """Where the stamps and locks live: ``$NUMBA_CACHE_DIR/dynsys-jit`` when numba's cache is moved
    there, else ``~/.cache/dynsys/jit`` (a temporary folder when neither is writable)."""
    import os
    import tempfile

    root = os.environ.get("NUMBA_CACHE_DIR")
    if root:
        cands = [os.path.join(root, "dynsys-jit")]
    else:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        cands = [os.path.join(base, "dynsys", "jit")]
    cands.append(os.path.join(tempfile.gettempdir(), f"dynsys-jit-{os.getuid() if hasattr(os, 'getuid') else 0}"))
    for d in cands:
        try:
            os.makedirs(d, exist_ok=True)
            if os.access(d, os.W_OK):
                return d
        except OSError:
            continue
    return cands[-1]


def _stamp_path(name: str) -> str:
    import os

    return os.path.join(stamp_dir(), f"{name}-{group_key(name)[:20]}.json")


def _lock_path(name: str) -> str:
    return _stamp_path(name)[:-5] + ".lock"


def ready(name: str) -> bool:
    """Whether numba's cache holds the group's compiled code (its stamp and every index it lists)."""
    if name in _READY:
        return True
    import json
    import os

    try:
        with open(_stamp_path(name), encoding="utf-8") as f:
            data = json.load(f)
    except (OSError, ValueError):
        return False
    if data.get("key") != group_key(name) or not data.get("indexes"):
        return False
    if not all(os.path.exists(p) for p in data["indexes"]):
        return False
    _READY.add(name)
    return True


def _reachable(fns) -> list:
    """The dispatchers of ``fns`` and of every dynsys function they call (built by :func:`jit`)."""
    seen, todo = set(), list(fns)
    while todo:
        f = todo.pop()
        if f in seen:
            continue
        seen.add(f)
        todo.extend(_callees(f).values())
    return [_JITTED[f] for f in seen if f in _JITTED]


def _write_stamp(name: str) -> bool:
    """Write the group's stamp (the index files numba's cache holds for it); False if there are none."""
    import json
    import os

    from dynsys._io import atomic_write_text

    paths = []
    for d in _reachable(GROUPS[name]["functions"]):
        cf = getattr(getattr(d, "_cache", None), "_cache_file", None)
        p = getattr(cf, "_index_path", None)
        if p and os.path.exists(p):
            paths.append(p)
    if not paths:
        return False
    try:
        atomic_write_text(_stamp_path(name), json.dumps({"group": name, "key": group_key(name),
                                                         "indexes": sorted(paths), "written": time.time()}))
    except OSError:
        return False
    _READY.add(name)
    return True


def _stamp_built(name: str) -> None:
    """After a build in this process (a compile or a cache load): the stamp, if missing."""
    if _DEFERRED is None and not ready(name):
        _write_stamp(name)


def _lock_held(name: str) -> bool:
    """Whether another process holds the group's compile lock (a compile under way)."""
    import fcntl
    import os

    try:
        fd = os.open(_lock_path(name), os.O_RDWR | os.O_CREAT, 0o644)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)  # closing releases the probe's lock
    return False


def _mine(name: str):
    import os

    st = _AHEAD.get(name)
    return st if st is not None and st["owner"] == os.getpid() else None


def _start(name: str, deadline: float) -> dict | None:
    """Start (or keep) this process's compile child for ``name``, to live until ``deadline``."""
    import os
    import subprocess
    import sys
    import tempfile

    with _AHEAD_LOCK:
        st = _mine(name)
        if st is not None and st["proc"] is not None and st["proc"].poll() is None:
            if deadline > st["deadline"]:
                st["deadline"] = deadline  # a later budget wants it too
                st["wake"].set()
            return st
        if st is not None and st.get("failed"):
            return st
        if _lock_held(name):
            return None  # another process compiles it: wait for its stamp
        root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        env = dict(os.environ)
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        code = "import sys\nfrom dynsys.step.compiled import _child_main\nsys.exit(_child_main(*sys.argv[1:]))"
        log = tempfile.TemporaryFile()
        try:
            proc = subprocess.Popen([sys.executable, "-c", code, name, GROUPS[name]["build"], str(os.getpid())],
                                    stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=log, env=env,
                                    close_fds=True)
        except OSError as exc:
            log.close()
            st = _AHEAD[name] = {"owner": os.getpid(), "proc": None, "failed": f"cannot start: {exc}"}
            return st
        st = _AHEAD[name] = {"owner": os.getpid(), "proc": proc, "log": log, "t0": time.monotonic(),
                             "deadline": deadline, "wake": threading.Event(), "failed": ""}
        _ensure_atexit()
        threading.Thread(target=_watch, args=(name, st), name=f"dynsys-compile-{name}", daemon=True).start()
        return st


def _watch(name: str, st: dict) -> None:
    """The child's watchdog (a daemon thread): a progress bar, and the child stopped at its deadline."""
    from dynsys._progress import progress_bar

    proc = st["proc"]
    bar = progress_bar(None, total=None, desc=GROUPS[name]["label"], unit="s",
                       bar_format="{desc}: {elapsed}")
    try:
        while proc.poll() is None:
            now = time.monotonic()
            if now >= st["deadline"]:
                _stop(st)
                return
            st["wake"].wait(min(st["deadline"] - now, 0.25))
            st["wake"].clear()
            if bar is not None:
                bar.refresh()
    finally:
        if bar is not None:
            bar.close()


def _stop(st: dict) -> None:
    """Stop a compile child: SIGTERM (it ends at once, or right after writing the cache if it is
    writing it), SIGKILL after 5 s."""
    import subprocess

    proc = st.get("proc")
    if proc is None or proc.poll() is not None:
        return
    st["stopped"] = True
    proc.terminate()
    try:
        proc.wait(5.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(2.0)


def stop_compiles() -> None:
    """Stop this process's compile children (at exit; the command line after its work)."""
    import os

    for st in list(_AHEAD.values()):
        if st.get("owner") == os.getpid():
            _stop(st)


_ATEXIT = [False]


def _ensure_atexit() -> None:
    if not _ATEXIT[0]:
        import atexit

        atexit.register(stop_compiles)
        _ATEXIT[0] = True


def _child_failed(st: dict) -> str:
    """Why the child ended without the stamp (its exit code and the last line of its stderr)."""
    log = st.get("log")
    tail = ""
    if log is not None:
        try:
            log.seek(0)
            lines = [ln for ln in log.read().decode("utf-8", "replace").splitlines() if ln.strip()]
            tail = lines[-1] if lines else ""
        except (OSError, ValueError):
            pass
    rc = st["proc"].returncode if st.get("proc") is not None else None
    return f"the compile-ahead child ended with code {rc}" + (f": {tail}" if tail else "")


def prepare(name: str, *, wait: bool, budget=None) -> bool:
    """Make a group's compiled code loadable in this process; True when the caller may build it here now.

    Warm cache (:func:`ready`): True, unless less than :data:`LOAD_MIN_SECONDS` of ``budget``
    (default :func:`dynsys._budget.active`) is left.  Cold: the child compiles it
    (:func:`_start`); ``wait=False`` returns False at once (use the Python form meanwhile),
    ``wait=True`` waits until the cache is warm (True) or the budget ends (False, the child
    stopped).  When compiling ahead is impossible (``DYNSYS_JIT_AHEAD=0``, the child failed, the
    cache is not writable): True without a limit (the caller compiles in-process, as numba
    always did), False with one (a compile cannot be stopped).
    """
    import os

    from dynsys._budget import active

    b = budget if budget is not None else active()
    if name in _READY or ready(name):
        return not b.limited or b.remaining() >= LOAD_MIN_SECONDS
    if os.environ.get(AHEAD_ENV, "1").strip() == "0":
        return not b.limited
    deadline = b.deadline
    st = _start(name, deadline)
    while True:
        if ready(name):
            return not b.limited or b.remaining() >= LOAD_MIN_SECONDS
        if st is not None and st.get("failed"):
            return not b.limited
        if st is not None and st["proc"].poll() is not None:
            if ready(name):
                continue
            st["failed"] = "" if st.get("stopped") else _child_failed(st)
            if not st["failed"]:  # stopped by its deadline: start again for a later budget
                _AHEAD.pop(name, None)
                st = _start(name, deadline) if not b.expired() else None
                if st is None and b.expired():
                    return False
                continue
            return not b.limited
        if not wait or b.expired():
            return False
        if st is None and not _lock_held(name):  # the other compiler is gone without a stamp
            st = _start(name, deadline)
            continue
        time.sleep(min(0.05, max(b.remaining(), 0.001)))


def _child_main(name: str, build: str, parent: str) -> int:
    """The compile-ahead child: compile the group, then write numba's cache files and the stamp at once."""
    import fcntl
    import importlib
    import os
    import signal

    global _DEFERRED
    parent_pid = int(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a terminal's Ctrl-C is the parent's to handle
    signal.signal(signal.SIGTERM, signal.SIG_DFL)

    def orphaned():
        while True:
            time.sleep(0.1)
            if os.getppid() != parent_pid:
                with _PUBLISH_LOCK:  # never in the middle of writing the cache
                    os._exit(1)

    if os.getppid() != parent_pid:
        return 1
    threading.Thread(target=orphaned, daemon=True).start()
    mod_name, _, fn_name = build.partition(":")
    module = importlib.import_module(mod_name)
    if name not in GROUPS:
        return 4
    lock = os.open(_lock_path(name), os.O_RDWR | os.O_CREAT, 0o644)
    fcntl.flock(lock, fcntl.LOCK_EX)  # one compile per machine and group (released when we exit)
    if ready(name):
        return 0
    _DEFERRED = []
    getattr(module, fn_name)()
    return 0 if _publish(name) else 3


def _publish(name: str) -> bool:
    """Write the deferred cache entries and the stamp, with SIGTERM/SIGINT/SIGHUP blocked."""
    import signal

    global _DEFERRED
    with _PUBLISH_LOCK:
        blocked = {signal.SIGTERM, signal.SIGINT, signal.SIGHUP}
        old = signal.pthread_sigmask(signal.SIG_BLOCK, blocked)
        try:
            entries, _DEFERRED = _DEFERRED or [], None
            for cache, sig, data in entries:
                try:
                    cache.save_overload(sig, data)
                except OSError:
                    pass  # an unwritable cache: that entry is compiled again next time
            return _write_stamp(name)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
