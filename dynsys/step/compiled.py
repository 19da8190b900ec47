"""The lanes compiled with numba: each Γ lane runs all its impacts in machine code.

The vectorised lanes of :mod:`dynsys.step.lanes` advance every lane by one impact
per pass and pay numpy's bookkeeping (masks, gathers, scatters) per impact.
Here the loop runs the other way round: for one lane after another, the whole
impact sequence is computed inside one compiled function, with no Python or
numpy call per impact.

One definition, compiled
------------------------
Nothing of the step is written again here.  :func:`jit` compiles the *existing*
scalar source with ``numba.njit``: the landing solve
:func:`dynsys.step.flight.land_core` (with the gap :func:`~dynsys.step.flight.gap_and_rate`,
the monotone Newton pieces and the bracket fallback it calls), the phase
reduction :func:`dynsys.model.hybrid.reduce_phase`, the impact law's edge rule
:func:`dynsys.model.hybrid.departs_immediately` and the take-off
:func:`dynsys.model.hybrid.next_takeoff_split`.  It clones each function with its
module globals rebound to the compiled clones of the functions it calls (found
from its code object, recursively), so the Python functions themselves stay
plain Python.  The only new code is the loop :func:`lane_loop`: the bookkeeping of
:class:`dynsys.engines.kernel.KernelEngine` (impact, stick or depart, take-off)
for one lane after another.  Compiled with ``fastmath`` off (no contraction
into FMA, no reassociation) and calling the same libm ``sin``/``cos``/``atan2``,
the compiled step gives the bits of the kernel engine's scalar step
(``tests/test_lanes_compiled.py`` checks it bit for bit).

Cost: the first use in a process compiles (a few s) or loads numba's on-disk
cache (``cache=True``, next to the sources in ``__pycache__``; ~0.1 s) after
importing numba (~0.3 s); :func:`compile_kernel` returns those times.

Requires the optional dependency numba (``pip install dynsys[fast]``); without it
:func:`available` is False and the lanes use the ``hy.cfunc`` kernel.
Units: phases rad, velocities g/ω, gaps g/ω².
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

from dynsys.model.hybrid import departs_immediately, next_takeoff_split, reduce_phase, takeoff_phase
from dynsys.step.flight import NO_LANDING, land_core
from dynsys._forms import rebind
from dynsys.step.kernel import (HOP_BUFFER, compose_core, lanes_core, no_derivatives, run_core, settle_core,
                                starts_core, step_core)

__all__ = ["available", "jit", "compile_kernel", "lane_loop", "land_lanes", "run_lanes_compiled", "landings",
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


def _callees(fn):
    """The dynsys functions that ``fn`` calls through its module globals."""
    out = {}
    for name in fn.__code__.co_names:
        v = fn.__globals__.get(name)
        if isinstance(v, types.FunctionType) and (v.__module__ or "").startswith("dynsys"):
            out[name] = v
    return out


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


def lane_loop(gamma, ph0, k0, height, velocity, on_plate, transient, out_ph, out_cy, out_w, out_st, out_fl, ok):
    """All impacts of every lane, one lane after another (compiled by :func:`jit`).

    The bookkeeping of :meth:`dynsys.engines.kernel.KernelEngine.run` for the
    impact law ``w⁺ = 0`` (the lanes serve r = 0): fly
    (:func:`~dynsys.step.flight.land_core`), reduce the impact time to (cycle,
    phase) (:func:`~dynsys.model.hybrid.reduce_phase`), depart at once or stick
    until the next take-off (:func:`~dynsys.model.hybrid.departs_immediately`,
    :func:`~dynsys.model.hybrid.next_takeoff_split`).

    Parameters
    ----------
    gamma : ndarray, shape (n,)
        Γ of each lane.
    ph0 : float
        Start phase reduced to [0, 2π), rad; ``k0`` (int) its whole cycles.
    height, velocity : float
        Start gap (g/ω²) and relative velocity (g/ω); ignored if ``on_plate``.
    on_plate : bool
        The ball starts at rest on the plate (it departs at once or sticks).
    transient : int
        Impacts computed and not recorded, per lane.
    out_ph, out_cy, out_w, out_st, out_fl : ndarray, shape (n, n_impacts)
        Filled: impact phase mod 2π (rad), cycle, landing relative velocity
        (g/ω), stuck, duration of the flight ending at the impact (rad).
    ok : ndarray of bool, shape (n,)
        Set False where a landing solve failed; that lane's remaining records
        are NaN (cycle 0, not stuck).

    Returns
    -------
    int
        Impacts computed (the loop bound: ``n * (transient + n_impacts)``).
    """
    n, n_rec = out_ph.shape
    total = transient + n_rec
    done = 0
    for i in range(n):
        g = gamma[i]
        ts = takeoff_phase(g)
        t, cyc, h0, w0 = ph0, k0, height, velocity
        if on_plate:
            h0, w0 = 0.0, 0.0
            if not departs_immediately(t, g, ts):
                k, t = next_takeoff_split(t, g, ts)
                cyc += k
        ok[i] = True
        for j in range(total):  # bounded: one impact per pass
            code, s, w, _grazing = land_core(g, t, h0, w0, ts)
            if code == NO_LANDING:
                ok[i] = False
                for m in range(max(j - transient, 0), n_rec):
                    out_ph[i, m] = math.nan
                    out_cy[i, m] = 0
                    out_w[i, m] = math.nan
                    out_st[i, m] = False
                    out_fl[i, m] = math.nan
                break
            done += 1
            t_imp = t + s
            k, ph = reduce_phase(t_imp)
            cyc += k
            # the impact law (w⁺ = 0), on the unreduced impact time as the engine
            dep = departs_immediately(t_imp, g, ts)
            m = j - transient
            if m >= 0:
                out_ph[i, m] = ph
                out_cy[i, m] = cyc
                out_w[i, m] = w
                out_st[i, m] = not dep
                out_fl[i, m] = s
            h0, w0 = 0.0, 0.0
            if dep:
                t = ph
            else:
                k, t = next_takeoff_split(ph, g, ts)
                cyc += k
    return done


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

ENTRY_POINTS: tuple = (step_core, compose_core, run_core, lanes_core, starts_core, SETTLE_STATES)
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

    __slots__ = ("compiled", "map_step", "compose", "run", "lanes", "starts", "settle")

    def __init__(self, compiled, fns):
        self.compiled = compiled
        self.map_step, self.compose, self.run, self.lanes, self.starts, self.settle = fns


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
        ``.map_step``, ``.compose``, ``.run``, ``.lanes``, ``.starts``, ``.settle``
        (:data:`ENTRY_POINTS`) and ``.compiled``.
    """
    hit = _KERNEL.get("entries")
    if hit is not None:
        return hit
    policy = jit_policy()
    if policy == "never" or not available():
        _PY_WORK[0] += work
        return _PYTHON
    if policy == "auto" and work < JIT_WORK_THRESHOLD and _PY_WORK[0] < JIT_WORK_THRESHOLD:
        _PY_WORK[0] += max(work, 1)
        return _PYTHON
    compile_entries()
    return _KERNEL["entries"]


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
    map_step, compose, run, lanes, starts, settle = fns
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
    """Build the compiled lane loop once per process; returns its costs (s).

    ``{"import_s": numba import, "compile_s": compile or cache load of the loop
    and the step it calls, "cached": whether it was already built}``.
    """
    with _LOCK:
        if "loop" in _KERNEL:
            return {"import_s": 0.0, "compile_s": 0.0, "cached": True}
    t0 = time.perf_counter()
    import numba  # noqa: F401  (timed apart from the compilation)

    t1 = time.perf_counter()
    loop, one_step = jit(lane_loop), jit(land_lanes)
    # first calls on a tiny problem: numba compiles (or loads from its cache) now
    one = np.ones((1, 1))
    loop(np.array([2.0]), 0.0, 0, 0.0, 0.0, True, 1, one, np.zeros((1, 1), dtype=np.int64), one.copy(),
         np.zeros((1, 1), dtype=np.bool_), one.copy(), np.ones(1, dtype=np.bool_))
    one_step(np.array([2.0]), np.array([0.6]), np.array([0.5]), np.empty(1), np.empty(1), np.zeros(1, dtype=np.bool_))
    t2 = time.perf_counter()
    with _LOCK:
        _KERNEL["loop"], _KERNEL["land"] = loop, one_step
    return {"import_s": t1 - t0, "compile_s": t2 - t1, "cached": False}


def landings(gamma: np.ndarray, phase: np.ndarray, tau_s: np.ndarray):
    """Flight times (rad), landing velocities (g/ω) and failures of lanes departing from rest at ``phase``."""
    compile_kernel()
    n = gamma.shape[0]
    s, w, failed = np.empty(n), np.empty(n), np.zeros(n, dtype=np.bool_)
    f64 = np.float64
    _KERNEL["land"](np.ascontiguousarray(gamma, dtype=f64), np.ascontiguousarray(phase, dtype=f64),
                    np.ascontiguousarray(tau_s, dtype=f64), s, w, failed)
    return s, w, failed


def run_lanes_compiled(gamma: np.ndarray, *, n_impacts: int, transient: int, start):
    """Impacts of every lane with the compiled loop: arrays of shape (n, n_impacts).

    Parameters
    ----------
    gamma : ndarray, shape (n,)
        Γ values, already validated (1 < Γ <= KERNEL_MAX_GAMMA).
    n_impacts, transient : int
        Validated counts.
    start : Start
        Initial condition, the same for every lane.

    Returns
    -------
    tuple
        ``(phase, cycle, v_rel, stuck, flight, ok, computed)``: phase mod 2π
        (rad), cycle (int64), landing relative velocity (g/ω), stuck (bool),
        flight duration (rad), ``ok`` per lane, impacts computed.
    """
    compile_kernel()
    loop = _KERNEL["loop"]
    n = gamma.shape[0]
    shape = (n, n_impacts)
    ph = np.empty(shape)
    cy = np.empty(shape, dtype=np.int64)
    w = np.empty(shape)
    st = np.empty(shape, dtype=np.bool_)
    fl = np.empty(shape)
    ok = np.ones(n, dtype=np.bool_)
    k0, ph0 = reduce_phase(start.phase)
    on_plate = bool(start.on_plate)
    height = 0.0 if on_plate else float(start.height)
    velocity = 0.0 if on_plate else float(start.velocity)
    done = loop(np.ascontiguousarray(gamma, dtype=np.float64), float(ph0), int(k0), height, velocity, on_plate,
                int(transient), ph, cy, w, st, fl, ok)
    return ph, cy, w, st, fl, ok, int(done)
