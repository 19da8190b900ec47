"""Γ sweeps: many Γ lanes at once, on all cores, on any executor.

Two methods compute the same impact sequence:

``"lanes"`` (default)
    A vectorised closed-form impact map.  After a completely inelastic impact the
    state is the impact phase alone (``docs/model.md``), and every departure
    happens inside the take-off window ``[tau_s, tau_e)`` with zero gap and zero
    relative velocity.  So each flight starts on a *convex* piece of the gap
    ``h(s)`` (``h'' = Γ sin(φ+s) - 1 > 0``) and then alternates concave /
    convex pieces whose ends are known in closed form,
    ``τ_e + 2πj - φ`` and ``τ_s + 2π(j+1) - φ``.  The landing (the first downward
    zero of ``h``, the paper's Eq. (3)/(10)) is found piece by piece for all Γ
    lanes at once with numpy:

    * a concave piece ``[a, b]`` with ``h(a) > 0`` holds a landing iff
      ``h(b) <= 0``; Newton started at ``b`` then converges monotonically
      (the tangent of a concave function lies above it) and quadratically (the
      root is simple: ``h' < 0`` there);
    * a convex piece holds one iff ``h`` reaches 0 before its minimum; Newton
      started at the piece's left end converges monotonically from the left if
      it does, and proves it does not (an iterate with ``h' >= 0``, or beyond the
      piece end) otherwise.

    No step size is involved, so a near-grazing landing cannot be stepped over.
    A lane whose Newton iteration does not settle within :data:`NEWTON_MAX_ITER`
    (a landing within ~1e-8 of tangency) falls back to the guaranteed bracketing
    solve of :func:`dynsys.model.flight.find_landing` for that one flight, and the
    number of fallbacks is reported.  The gap is evaluated in the
    cancellation-free form of :mod:`dynsys.model.flight`.
``"engine"``
    One :func:`dynsys.engines.engine.simulate` run per Γ (heyoka, or the closed-form
    engine), the reference the lanes are validated against.  Each worker
    process compiles the heyoka integrator once and reuses it for all its Γ.

Work is cut into chunks of :data:`DEFAULT_CHUNK_SIZE` Γ values whose layout
depends only on the number of Γ values and ``chunk_size``, never on the
executor, so the result is bit-for-bit the same on a local process pool, in
this process, or on a ``dask.distributed`` cluster.  Any object with a
``concurrent.futures``-style ``submit(fn, *args)`` returning futures with
``.result()`` is accepted as executor (``ProcessPoolExecutor``,
``dask.distributed.Client``, ...).

Units: phases in rad (τ = ωt), velocities in g/ω; :class:`SweepResult` converts
to SI with a :class:`dynsys.config.params.Drive`.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import hashlib
import json
import math
import os
import sys
import threading
import time as _time
from typing import Any, Callable, Sequence

import numpy as np

from dynsys.model import hybrid as model
from dynsys._validate import ParameterError, check_choice, check_gamma, check_nonnegative_int, check_positive_int
from dynsys.model.flight import Flight, find_landing
from dynsys.model.hybrid import TWO_PI, WINDOW_EDGE_TOL
from dynsys.model.records import Start
from dynsys._interrupt import interrupted, register_children, unregister_children, worker_init
from dynsys._io import atomic_path
from dynsys._limits import check_engine_gamma, check_memory
from dynsys.explore.store import CHUNK_ARRAYS, ChunkStore

__all__ = [
    "DEFAULT_IMPACTS",
    "DEFAULT_TRANSIENT",
    "DEFAULT_CHUNK_SIZE",
    "NEWTON_MAX_ITER",
    "METHODS",
    "LaneState",
    "LaneRecords",
    "SweepResult",
    "KERNELS",
    "CFUNC_UNROLL",
    "lane_map",
    "run_lanes",
    "sweep",
    "load_sweep",
    "gamma_grid",
    "available_workers",
    "map_tasks",
    "NpzChunkStore",
    "sweep_memory",
]

DEFAULT_IMPACTS: int = 500
"""Impacts recorded per Γ by default (after the transient)."""

DEFAULT_TRANSIENT: int = 500
"""Impacts discarded per Γ by default before recording."""

DEFAULT_CHUNK_SIZE: int = 256
"""Γ values per chunk of work (one task of the executor).  Large enough that
numpy's per-call overhead is amortised over the lanes, small enough to feed two
cores with a few chunks for a 1000-value sweep."""

NEWTON_MAX_ITER: int = 60
"""Bound on Newton iterations per piece and lane.  Away from tangency Newton
converges in <= 8 iterations; near a double root (grazing) it halves the error
per step, so 60 iterations reach 1e-18 from an O(1) start.  Lanes that do not
settle fall back to :func:`dynsys.model.flight.find_landing`."""

_MAX_PIECES_SAFETY = 4
"""Extra pieces beyond the bound from the longest possible flight."""

METHODS = ("lanes", "engine")

# Cody-Waite split of 2π (as in dynsys.model.hybrid): k*_C1 is exact for |k| < 2**20
_C1 = float.fromhex("0x1.921fb544p+2")
_C2 = float.fromhex("0x1.0b4611a626331p-32")

# (-1)^(k+1)/(2k+1)!, k = 1..13: series of s - sin s (as dynsys.model.flight)
_S_COEFFS = tuple((-1.0) ** (k + 1) / math.factorial(2 * k + 1) for k in range(1, 14))
_SERIES_LIMIT = 1.5


# -----------------------------------------------------------------------------
# vectorised closed forms
# -----------------------------------------------------------------------------


def _reduce(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised :func:`dynsys.model.hybrid.reduce_phase`: (k int64, phase in [0, 2π))."""
    k = np.floor(tau / TWO_PI)
    r = (tau - k * _C1) - k * _C2
    k = np.where(r < 0.0, k - 1.0, np.where(r >= TWO_PI, k + 1.0, k))
    r = (tau - k * _C1) - k * _C2
    return k.astype(np.int64), r


def _series_s(x: np.ndarray) -> np.ndarray:
    """s - sin s by its Taylor series (for |s| < 1.5; no cancellation)."""
    x2 = x * x
    acc = np.zeros_like(x)
    for c in reversed(_S_COEFFS):
        acc = acc * x2 + c
    return acc * x2 * x


def _gap_terms(s: np.ndarray, sin_p: np.ndarray, cos_p: np.ndarray, a0: np.ndarray, g: np.ndarray):
    """Gap h(s) and rate h'(s) of flights departing with h0 = w0 = 0.

    ``h = a0 s²/2 + Γ sinφ C(s) + Γ cosφ S(s)``, ``h' = a0 s - Γ sinφ S(s) + Γ cosφ (1 - cos s)``
    with ``S = s - sin s``, ``C = 1 - cos s - s²/2`` (dimensionless Eq. (3)/(10)); the
    series is used for s < 1.5 so that short flights keep relative accuracy.
    Units: g/ω² and g/ω.
    """
    half = 0.5 * s
    sh = np.sin(half)
    ch = np.cos(half)
    S = s - 2.0 * sh * ch
    C = 2.0 * sh * sh - 0.5 * s * s
    small = s < _SERIES_LIMIT
    if small.any():
        xs = s[small]
        Ss = _series_s(xs)
        hs = 0.5 * xs
        S[small] = Ss
        C[small] = -2.0 * _series_s(hs) * (hs + np.sin(hs))
    gs = g * sin_p
    gc = g * cos_p
    h = 0.5 * a0 * s * s + gs * C + gc * S
    dh = a0 * s - gs * S + gc * 2.0 * sh * sh
    return h, dh


@dataclasses.dataclass(frozen=True, kw_only=True)
class LaneState:
    """State of many lanes between impacts: each ball is departing the plate.

    Attributes
    ----------
    gamma : ndarray
        Γ of each lane (dimensionless).
    phase : ndarray
        Departure phase φ in [tau_s, tau_e), rad.
    cycle : ndarray of int64
        Plate cycle of the departure.
    """

    gamma: np.ndarray
    phase: np.ndarray
    cycle: np.ndarray


@dataclasses.dataclass(frozen=True, kw_only=True)
class LaneStep:
    """One impact of every lane (result of :func:`lane_map`).

    Attributes
    ----------
    phase : ndarray
        Impact phase mod 2π, rad.
    cycle : ndarray of int64
        Plate cycle of the impact.
    v_rel : ndarray
        Relative landing velocity V⁻ - u (<= 0), g/ω.
    stuck : ndarray of bool
        The ball sticks (else it leaves at once: instantaneous collision).
    flight : ndarray
        Duration of the flight that ended at this impact, rad.
    next : LaneState
        The departures that follow (take-off at tau_s after a stick).
    fallbacks : int
        Lanes solved by the scalar bracketing fallback.
    failed : ndarray of bool
        Lanes where no landing was found (reported, never expected).
    """

    phase: np.ndarray
    cycle: np.ndarray
    v_rel: np.ndarray
    stuck: np.ndarray
    flight: np.ndarray
    next: LaneState
    fallbacks: int
    failed: np.ndarray


# -- Newton on one piece, two interchangeable backends ------------------------


class _NumpyKernels:
    """The piece solvers in plain numpy (one numpy call per operation)."""

    name = "numpy"

    @staticmethod
    def gap(s, sp, cp, a0, g):
        return _gap_terms(s, sp, cp, a0, g)

    @staticmethod
    def concave(s, lo, sp, cp, a0, g):
        """Newton from the right end of a concave piece (h(s) <= 0): (s, h'(s), converged)."""
        h, dh = _gap_terms(s, sp, cp, a0, g)
        conv = h == 0.0
        for _ in range(NEWTON_MAX_ITER):
            act = ~conv
            if not act.any():
                break
            # h <= 0 and h' < 0: the step moves left, monotonically (concave)
            step = h / np.where(dh < 0.0, dh, -1.0)
            s_new = s - step
            accept = act & (s_new < s) & (s_new > lo)
            # a step that does not move left is at rounding level
            conv = conv | (act & (~accept | (np.abs(step) <= _STEP_RTOL * s)))
            s = np.where(accept, s_new, s)
            h, dh = _gap_terms(s, sp, cp, a0, g)
        return s, dh, conv

    @staticmethod
    def convex(s, hi, sp, cp, a0, g):
        """Newton from the left end of a convex piece (h(s) > 0, h'(s) < 0).

        Returns (s, h'(s), found, none): ``found`` a landing at s, ``none`` proof
        that the piece holds no landing; neither: not settled.
        """
        h, dh = _gap_terms(s, sp, cp, a0, g)
        found = np.zeros(s.shape, dtype=bool)
        none = np.zeros(s.shape, dtype=bool)
        for _ in range(NEWTON_MAX_ITER):
            act = ~(found | none)
            if not act.any():
                break
            # h' >= 0 with h > 0: the minimum is passed above zero
            up = act & (dh >= 0.0) & (h > 0.0)
            zero = act & (h <= 0.0)
            none |= up
            found |= zero
            act = act & ~up & ~zero
            step = h / np.where(dh < 0.0, dh, -1.0)
            s_new = s - step
            # the tangent (below a convex h) is still > 0 at the piece end
            beyond = act & (s_new > hi)
            none |= beyond
            act = act & ~beyond
            # h > 0 and h' < 0: the step moves right, monotonically (convex)
            accept = act & (s_new > s)
            found |= act & (~accept | (np.abs(step) <= _STEP_RTOL * s_new))
            s = np.where(accept, s_new, s)
            h, dh = _gap_terms(s, sp, cp, a0, g)
        return s, dh, found, none


    def concave_piece(self, a, b, sp, cp, a0, g):
        """Landing on the concave piece [a, b] (h(a) > 0): (hit, s, h'(s), converged)."""
        hb, dhb = _gap_terms(b, sp, cp, a0, g)
        hit = hb <= 0.0
        idx = np.nonzero(hit)[0]
        s0 = b[idx]
        s, dh, conv = self.concave(s0, a[idx], sp[idx], cp[idx], a0[idx], g[idx])
        return hit, idx, s, dh, conv

    def convex_piece(self, a, c, sp, cp, a0, g):
        """Landing on the convex piece [a, c] (h(a) > 0): (lanes tried, s, h'(s), found, none)."""
        ha, dha = _gap_terms(a, sp, cp, a0, g)
        hc, dhc = _gap_terms(c, sp, cp, a0, g)
        cand = ~_convex_excluded(a, c, ha, dha, hc, dhc)
        idx = np.nonzero(cand)[0]
        s, dh, found, none = self.convex(a[idx], c[idx], sp[idx], cp[idx], a0[idx], g[idx])
        return idx, s, dh, found, none


def _convex_excluded(a, c, ha, dha, hc, dhc):
    """Lanes whose convex piece [a, c] provably holds no landing (h(a) > 0).

    h'(a) >= 0: h increases.  h'(c) <= 0: h decreases throughout, a landing iff
    h(c) <= 0.  Otherwise the two end tangents, which lie below the convex h,
    meet at a value L <= min h: L > 0 excludes a landing.
    """
    dec = dha < 0.0
    den = np.where(dec & (dhc > 0.0), dha - dhc, -1.0)
    xstar = (hc - ha + dha * a - dhc * c) / den
    low = ha + dha * (xstar - a)
    return ~dec | ((dhc <= 0.0) & (hc > 0.0)) | ((dhc > 0.0) & (low > 0.0))


_STEP_RTOL = 4e-16
"""Relative Newton step (a few ulp) below which an iterate is converged."""

CFUNC_UNROLL: int = 6
"""Newton steps fused into one compiled heyoka function call."""


def _hy_gap(hy, s, sp, cp, a0, g):
    """:func:`_gap_terms` as heyoka expressions (``select`` for the series)."""

    def series(x):
        x2 = x * x
        acc = hy.expression(_S_COEFFS[-1])
        for c in reversed(_S_COEFFS[:-1]):
            acc = acc * x2 + c
        return acc * x2 * x

    half = 0.5 * s
    sh, ch = hy.sin(half), hy.cos(half)
    small = hy.lt(s, _SERIES_LIMIT)
    S = hy.select(small, series(s), s - 2.0 * sh * ch)
    C = hy.select(small, -2.0 * series(half) * (half + sh), 2.0 * sh * sh - 0.5 * s * s)
    h = 0.5 * a0 * s * s + g * sp * C + g * cp * S
    dh = a0 * s - g * sp * S + g * cp * 2.0 * sh * sh
    return h, dh


class _CfuncKernels:
    """The same piece solvers compiled with ``hy.cfunc`` over all lanes at once.

    :data:`CFUNC_UNROLL` guarded Newton steps are fused into one compiled call
    (flags are 0/1 expressions, the guards ``hy.select``), so Python runs once
    per ``CFUNC_UNROLL`` steps instead of ~30 numpy calls per step.  Compiled
    once per process on first use (~1 s).
    """

    name = "cfunc"

    def __init__(self):
        import heyoka as hy

        s, lo, hi, sp, cp, a0, g, f1, f2 = hy.make_vars("s", "lo", "hi", "sp", "cp", "a0", "g", "f1", "f2")

        def absx(x):
            return hy.select(hy.lt(x, 0.0), -x, x)

        h, dh = _hy_gap(hy, s, sp, cp, a0, g)
        self._gap = hy.cfunc([h, dh], vars=[s, sp, cp, a0, g])

        def concave_steps(x, conv, lo):
            for _ in range(CFUNC_UNROLL):
                h, dh = _hy_gap(hy, x, sp, cp, a0, g)
                step = h / hy.select(hy.lt(dh, 0.0), dh, hy.expression(-1.0))
                xn = x - step
                acc = (1.0 - conv) * hy.lt(xn, x) * hy.gt(xn, lo)
                small = hy.lte(absx(step), _STEP_RTOL * x)
                conv = conv + (1.0 - conv) * (1.0 - acc * (1.0 - small))
                x = hy.select(acc, xn, x)
            return x, conv

        def convex_steps(x, found, none, hi_):
            for _ in range(CFUNC_UNROLL):
                h, dh = _hy_gap(hy, x, sp, cp, a0, g)
                act = (1.0 - found) * (1.0 - none)
                up = act * hy.gte(dh, 0.0) * hy.gt(h, 0.0)
                zero = act * hy.lte(h, 0.0)
                none = none + up
                found = found + zero
                act = act * (1.0 - up) * (1.0 - zero)
                step = h / hy.select(hy.lt(dh, 0.0), dh, hy.expression(-1.0))
                xn = x - step
                beyond = act * hy.gt(xn, hi_)
                none = none + beyond
                act = act * (1.0 - beyond)
                acc = act * hy.gt(xn, x)
                small = hy.lte(absx(step), _STEP_RTOL * xn)
                found = found + act * (1.0 - acc * (1.0 - small))
                x = hy.select(acc, xn, x)
            return x, found, none

        # concave: inputs s, lo, ..., conv (f1)
        x, conv = concave_steps(s, f1, lo)
        _, dh = _hy_gap(hy, x, sp, cp, a0, g)
        self._concave = hy.cfunc([x, dh, conv], vars=[s, lo, sp, cp, a0, g, f1])

        # convex: inputs s, hi, ..., found (f1), none (f2)
        x, found, none = convex_steps(s, f1, f2, hi)
        _, dh = _hy_gap(hy, x, sp, cp, a0, g)
        self._convex = hy.cfunc([x, dh, found, none], vars=[s, hi, sp, cp, a0, g, f1, f2])

        zero_ = hy.expression(0.0)
        # concave piece [lo, hi] from scratch: end test, then Newton from hi (monotone)
        hb, _ = _hy_gap(hy, hi, sp, cp, a0, g)
        hit = hy.lte(hb, 0.0)
        x0 = hi
        x, conv = concave_steps(x0, 1.0 - hit, lo)
        _, dh = _hy_gap(hy, x, sp, cp, a0, g)
        self._concave_piece = hy.cfunc([hit, x, dh, conv], vars=[lo, hi, sp, cp, a0, g])
        # convex piece [lo, hi] from scratch: exclusion test, Newton from lo
        ha, dha = _hy_gap(hy, lo, sp, cp, a0, g)
        hc, dhc = _hy_gap(hy, hi, sp, cp, a0, g)
        dec = hy.lt(dha, 0.0)
        both = dec * hy.gt(dhc, 0.0)
        den = hy.select(both, dha - dhc, hy.expression(-1.0))
        xstar = (hc - ha + dha * lo - dhc * hi) / den
        low = ha + dha * (xstar - lo)
        excl = (1.0 - dec) + dec * hy.lte(dhc, 0.0) * hy.gt(hc, 0.0) + both * hy.gt(low, 0.0)
        x, found, none = convex_steps(lo, zero_ + 0.0 * lo, excl, hi)
        _, dh = _hy_gap(hy, x, sp, cp, a0, g)
        self._convex_piece = hy.cfunc([excl, x, dh, found, none], vars=[lo, hi, sp, cp, a0, g])
        # a compiled function evaluates full SIMD batches with vector math and the
        # remainder with scalar libm, whose sin/cos may differ in the last bit: pad
        # every call to whole batches so that a lane's bits never depend on how
        # many other lanes share its chunk (result independent of chunk_size)
        for name in ("_gap", "_concave", "_convex", "_concave_piece", "_convex_piece"):
            setattr(self, name, _whole_batches(getattr(self, name), _SIMD_PAD))

    def gap(self, s, sp, cp, a0, g):
        out = self._gap(np.stack([s, sp, cp, a0, g]))
        return out[0], out[1]

    def concave(self, s, lo, sp, cp, a0, g):
        buf = np.stack([s, lo, sp, cp, a0, g, np.zeros_like(s)])
        dh = None
        for _ in range(-(-NEWTON_MAX_ITER // CFUNC_UNROLL)):
            out = self._concave(buf)
            buf[0], buf[6] = out[0], out[2]
            dh = out[1]
            if out[2].all():
                break
        return buf[0].copy(), dh, buf[6] != 0.0

    def convex(self, s, hi, sp, cp, a0, g):
        z = np.zeros_like(s)
        buf = np.stack([s, hi, sp, cp, a0, g, z, z])
        dh = None
        for _ in range(-(-NEWTON_MAX_ITER // CFUNC_UNROLL)):
            out = self._convex(buf)
            buf[0], buf[6], buf[7] = out[0], out[2], out[3]
            dh = out[1]
            if ((out[2] != 0.0) | (out[3] != 0.0)).all():
                break
        return buf[0].copy(), dh, buf[6] != 0.0, buf[7] != 0.0


    def concave_piece(self, a, b, sp, cp, a0, g):
        out = self._concave_piece(np.stack([a, b, sp, cp, a0, g]))
        hit = out[0] != 0.0
        idx = np.nonzero(hit)[0]
        s, dh, conv = out[1][idx], out[2][idx], out[3][idx] != 0.0
        left = np.nonzero(~conv)[0]
        if left.size:
            # the few lanes Newton has not settled yet: continue on them only
            j = idx[left]
            s2, dh2, c2 = self.concave(s[left], a[j], sp[j], cp[j], a0[j], g[j])
            s[left], dh[left], conv[left] = s2, dh2, c2
        return hit, idx, s, dh, conv

    def convex_piece(self, a, c, sp, cp, a0, g):
        out = self._convex_piece(np.stack([a, c, sp, cp, a0, g]))
        idx = np.nonzero(out[0] == 0.0)[0]
        s, dh = out[1][idx], out[2][idx]
        found, none = out[3][idx] != 0.0, out[4][idx] != 0.0
        left = np.nonzero(~(found | none))[0]
        if left.size:
            j = idx[left]
            s2, dh2, f2, n2 = self.convex(s[left], c[j], sp[j], cp[j], a0[j], g[j])
            s[left], dh[left], found[left], none[left] = s2, dh2, f2, n2
        return idx, s, dh, found, none

_SIMD_PAD = 8
"""Columns of a compiled-function call are padded to a multiple of this (a multiple
of every SIMD width of doubles up to AVX-512)."""


def _whole_batches(f, width):
    """``f(buf)`` with ``buf``'s columns padded (by repeating the last) to a multiple of ``width``."""

    def call(buf):
        n = buf.shape[1]
        m = -(-n // width) * width
        if m == n:
            return f(buf)
        return f(np.concatenate([buf, np.repeat(buf[:, -1:], m - n, axis=1)], axis=1))[:, :n]

    return call


KERNELS = ("cfunc", "numpy")
_KERNEL_CACHE: dict = {}


_KERNEL_LOCK = threading.Lock()


def _kernels(name: str):
    """The piece solvers by name, built once per process (thread-safe)."""
    with _KERNEL_LOCK:
        k = _KERNEL_CACHE.get(name)
        if k is None:
            k = _CfuncKernels() if name == "cfunc" else _NumpyKernels()
            _KERNEL_CACHE[name] = k
        return k


def _landing(phi, g, tau_s, tau_e, kern):
    """Flight times s (rad) and landing velocities (g/ω) of lanes departing at ``phi``."""
    n = phi.shape[0]
    sin_p = np.sin(phi)
    cos_p = np.cos(phi)
    a0 = -2.0 * g * np.sin(0.5 * (phi - tau_s)) * np.sin(0.5 * (phi - tau_e))
    s_out = np.full(n, np.nan)
    w_out = np.full(n, np.nan)
    todo = np.arange(n)
    # bound on pieces from the longest possible flight, Flight.max_duration()
    v0 = g * cos_p
    smax = v0 + np.sqrt(v0 * v0 + 2.0 * (g * sin_p + g))
    n_pieces = int(np.ceil(np.max(smax) / math.pi)) + _MAX_PIECES_SAFETY if n else 0
    fallback = np.zeros(n, dtype=bool)
    for j in range(n_pieces):
        if todo.size == 0:
            break
        # piece j+1: concave [tau_e + 2πq, tau_s + 2π(q+1)] for even j, convex
        # [tau_s + 2π(q+1), tau_e + 2π(q+1)] for odd j (q = j // 2), minus φ;
        # piece 0, [0, tau_e - φ], is convex from h = h' = 0 and holds no landing
        q = j // 2
        p_, g_, ts_, te_ = phi[todo], g[todo], tau_s[todo], tau_e[todo]
        sp, cp, a_ = sin_p[todo], cos_p[todo], a0[todo]
        if j % 2 == 0:
            a = (te_ + q * TWO_PI) - p_
            b = (ts_ + (q + 1) * TWO_PI) - p_
            hit, idx, s, dh, conv = kern.concave_piece(a, b, sp, cp, a_, g_)
            if idx.size == 0:
                continue
            lanes = todo[idx]
            s_out[lanes] = s
            w_out[lanes] = np.minimum(dh, 0.0)
            fallback[lanes[~conv]] = True
            todo = todo[~hit]
        else:
            a = (ts_ + (q + 1) * TWO_PI) - p_
            c = (te_ + (q + 1) * TWO_PI) - p_
            idx, s, dh, found, none = kern.convex_piece(a, c, sp, cp, a_, g_)
            if idx.size == 0:
                continue
            unresolved = ~(found | none)
            land = found | unresolved
            lanes = todo[idx]
            s_out[lanes[land]] = s[land]
            w_out[lanes[land]] = np.minimum(dh[land], 0.0)
            fallback[lanes[unresolved]] = True
            keep = np.ones(todo.size, dtype=bool)
            keep[idx[land]] = False
            todo = todo[keep]
    failed = np.zeros(n, dtype=bool)
    fallback[todo] = True
    n_fb = 0
    for i in np.nonzero(fallback)[0]:
        land = find_landing(Flight(float(g[i]), float(phi[i])), float(tau_s[i]))
        n_fb += 1
        if land.ok:
            s_out[i] = land.duration
            w_out[i] = land.relative_velocity
        else:
            failed[i] = True
    return s_out, w_out, n_fb, failed


def _departs(phase, g, tau_s, tau_e):
    """Vectorised :func:`dynsys.model.hybrid.departs_immediately` (same edge rule)."""

    def wrapped(d):
        d = np.fmod(d, TWO_PI)
        d = np.where(d > math.pi, d - TWO_PI, d)
        return np.where(d <= -math.pi, d + TWO_PI, d)

    near_s = np.abs(wrapped(phase - tau_s)) <= WINDOW_EDGE_TOL
    near_e = np.abs(wrapped(phase - tau_e)) <= WINDOW_EDGE_TOL
    inside = -2.0 * g * np.sin(0.5 * (phase - tau_s)) * np.sin(0.5 * (phase - tau_e)) > 0.0
    return near_s | (~near_e & inside)


def _takeoff_params(g):
    tau_s = np.arctan2(1.0, np.sqrt((g - 1.0) * (g + 1.0)))
    return tau_s, math.pi - tau_s


def lane_map(state: LaneState, *, kernel: str = "cfunc") -> LaneStep:
    """The impact map of :mod:`dynsys.engines.engine`, applied to every lane at once.

    Parameters
    ----------
    state : LaneState
        Departures (phase in the take-off window, zero relative velocity).
    kernel : {"cfunc", "numpy"}, default "cfunc"
        Backend of the Newton solves: heyoka compiled functions or numpy.

    Returns
    -------
    LaneStep
        The next impact of each lane (Eqs. (3)-(5) / (10)-(12) in
        dimensionless form) and the departure that follows it.
    """
    g = state.gamma
    tau_s, tau_e = _takeoff_params(g)
    kern = _kernels(check_choice("kernel", kernel, KERNELS))
    s, w, n_fb, failed = _landing(state.phase, g, tau_s, tau_e, kern)
    k, ph = _reduce(state.phase + s)
    cyc = state.cycle + k
    dep = _departs(ph, g, tau_s, tau_e)
    # after a stick the ball leaves at the next take-off instant (next_takeoff_split)
    nxt_cycle = np.where(dep, cyc, np.where(ph - tau_s > WINDOW_EDGE_TOL, cyc + 1, cyc))
    nxt_phase = np.where(dep, ph, tau_s)
    return LaneStep(
        phase=ph,
        cycle=cyc,
        v_rel=w,
        stuck=~dep,
        flight=s,
        next=LaneState(gamma=g, phase=nxt_phase, cycle=nxt_cycle),
        fallbacks=n_fb,
        failed=failed,
    )


def _initial_state(g: np.ndarray, start: Start):
    """Departures of the first flight from ``start`` (at rest: stick until tau_s)."""
    tau_s, tau_e = _takeoff_params(g)
    k0, ph0 = model.reduce_phase(start.phase)
    n = g.shape[0]
    ph0a = np.full(n, ph0)
    if not start.on_plate:
        return None
    dep = _departs(ph0a, g, tau_s, tau_e)
    cyc = np.where(dep, k0, np.where(ph0 - tau_s > WINDOW_EDGE_TOL, k0 + 1, k0)).astype(np.int64)
    return LaneState(gamma=g, phase=np.where(dep, ph0a, tau_s), cycle=cyc)


@dataclasses.dataclass(frozen=True, kw_only=True)
class LaneRecords:
    """Impacts of many Γ lanes, arrays of shape (n_gamma, n_impacts).

    Attributes
    ----------
    gamma : ndarray, shape (n_gamma,)
    phase : ndarray
        Impact phase mod 2π, rad.
    cycle : ndarray of int64
        Plate cycle of each impact.
    v_rel : ndarray
        V⁻ - u, g/ω.
    stuck : ndarray of bool
    flight : ndarray
        Duration of the flight ending at the impact, rad.
    ok : ndarray of bool, shape (n_gamma,)
        The lane produced all impacts.
    fallbacks : int
        Flights solved by the scalar bracketing fallback.
    """

    gamma: np.ndarray
    phase: np.ndarray
    cycle: np.ndarray
    v_rel: np.ndarray
    stuck: np.ndarray
    flight: np.ndarray
    ok: np.ndarray
    fallbacks: int = 0


def run_lanes(
    gammas, *, n_impacts: int, transient: int = 0, start: Start | None = None, kernel: str = "cfunc"
) -> LaneRecords:
    """Iterate :func:`lane_map` for many Γ at once in this process.

    Parameters
    ----------
    gammas : array_like
        Γ values (> 1).
    n_impacts : int
        Impacts recorded per lane, after ``transient`` (bounds the loop).
    transient : int, default 0
    start : Start, optional
        Initial condition (default at rest on the plate at phase 0, as
        :func:`dynsys.engines.engine.simulate`).  A start above the plate is flown to
        its first landing with :func:`dynsys.model.flight.find_landing`.
    kernel : {"cfunc", "numpy"}, default "cfunc"
        See :func:`lane_map`.

    Returns
    -------
    LaneRecords
    """
    g = np.asarray(gammas, dtype=float).reshape(-1)
    for x in g:
        check_gamma("gamma", float(x))
    n_impacts = check_positive_int("n_impacts", n_impacts)
    transient = check_nonnegative_int("transient", transient)
    start = start if start is not None else Start()
    n = g.shape[0]
    shape = (n, n_impacts)
    out_ph = np.empty(shape)
    out_cy = np.empty(shape, dtype=np.int64)
    out_w = np.empty(shape)
    out_st = np.empty(shape, dtype=bool)
    out_fl = np.empty(shape)
    ok = np.ones(n, dtype=bool)
    fallbacks = 0
    state = _initial_state(g, start)
    i0 = 0
    if state is None:
        # first flight from a height: scalar, then the lanes take over
        step = _first_flight(g, start)
        fallbacks += n
        i0 = 1
        if transient == 0:
            _store(step, 0, out_ph, out_cy, out_w, out_st, out_fl)
        state = step.next
        ok &= ~step.failed
    total = n_impacts + transient
    for i in range(i0, total):  # bounded: one impact per lane per pass
        step = lane_map(state, kernel=kernel)
        fallbacks += step.fallbacks
        ok &= ~step.failed
        j = i - transient
        if j >= 0:
            _store(step, j, out_ph, out_cy, out_w, out_st, out_fl)
        state = step.next
        if step.failed.any():
            # freeze failed lanes at a harmless take-off so the others go on
            state = LaneState(
                gamma=g,
                phase=np.where(step.failed, _takeoff_params(g)[0], state.phase),
                cycle=np.where(step.failed, 0, state.cycle),
            )
    return LaneRecords(gamma=g, phase=out_ph, cycle=out_cy, v_rel=out_w, stuck=out_st, flight=out_fl, ok=ok,
                       fallbacks=fallbacks)


def _store(step, j, ph, cy, w, st, fl):
    ph[:, j] = step.phase
    cy[:, j] = step.cycle
    w[:, j] = step.v_rel
    st[:, j] = step.stuck
    fl[:, j] = step.flight


def _first_flight(g, start: Start) -> LaneStep:
    n = g.shape[0]
    tau_s, tau_e = _takeoff_params(g)
    k0, ph0 = model.reduce_phase(start.phase)
    s = np.empty(n)
    w = np.empty(n)
    failed = np.zeros(n, dtype=bool)
    for i in range(n):
        if start.height == 0.0 and start.velocity < 0.0:
            s[i], w[i] = 0.0, start.velocity
            continue
        land = find_landing(Flight(float(g[i]), ph0, start.height, start.velocity), float(tau_s[i]))
        s[i], w[i], failed[i] = land.duration, land.relative_velocity, not land.ok
    k, ph = _reduce(ph0 + s)
    cyc = k0 + k
    dep = _departs(ph, g, tau_s, tau_e)
    nxt_cycle = np.where(dep, cyc, np.where(ph - tau_s > WINDOW_EDGE_TOL, cyc + 1, cyc))
    return LaneStep(phase=ph, cycle=cyc, v_rel=w, stuck=~dep, flight=s,
                    next=LaneState(gamma=g, phase=np.where(dep, ph, tau_s), cycle=nxt_cycle),
                    fallbacks=n, failed=failed)


# -----------------------------------------------------------------------------
# per-Γ engine runs (reference method)
# -----------------------------------------------------------------------------


def _run_engine_chunk(gammas, n_impacts, transient, start, engine) -> LaneRecords:
    from dynsys.engines.engine import simulate

    g = np.asarray(gammas, dtype=float)
    n = g.shape[0]
    shape = (n, n_impacts)
    ph = np.full(shape, np.nan)
    cy = np.zeros(shape, dtype=np.int64)
    w = np.full(shape, np.nan)
    st = np.zeros(shape, dtype=bool)
    fl = np.full(shape, np.nan)
    ok = np.zeros(n, dtype=bool)
    for i, x in enumerate(g):
        res = simulate(float(x), n_impacts=n_impacts, transient=transient, start=start, engine=engine)
        r = res.impacts
        m = len(r)
        ph[i, :m], cy[i, :m], w[i, :m], st[i, :m], fl[i, :m] = r.phase, r.cycle, r.v_rel, r.stuck, r.flight_duration
        ok[i] = res.ok and m == n_impacts
    return LaneRecords(gamma=g, phase=ph, cycle=cy, v_rel=w, stuck=st, flight=fl, ok=ok)


def _chunk_task(method, gammas, n_impacts, transient, start, engine, kernel="cfunc"):
    """One unit of work (top level, so it pickles to worker processes)."""
    t0 = _time.perf_counter()
    c0 = _time.process_time()
    if method == "lanes":
        rec = run_lanes(gammas, n_impacts=n_impacts, transient=transient, start=start, kernel=kernel)
    else:
        rec = _run_engine_chunk(gammas, n_impacts, transient, start, engine)
    return rec, _time.perf_counter() - t0, _time.process_time() - c0


# -----------------------------------------------------------------------------
# the sweep
# -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, kw_only=True)
class SweepResult:
    """Impacts of a Γ sweep.

    Attributes
    ----------
    gamma : ndarray, shape (n_gamma,)
    phase, v_rel, flight : ndarray, shape (n_gamma, n_impacts)
        Impact phase (rad), relative landing velocity V⁻ - u (g/ω), duration of
        the flight ending at the impact (rad).
    cycle : ndarray of int64
    stuck : ndarray of bool
    ok : ndarray of bool, shape (n_gamma,)
    method : str
    n_impacts, transient : int
    fallbacks : int
        Flights the lanes method solved with the scalar bracketing fallback.
    elapsed_s : float
        Wall time of the sweep, s.
    worker_s : float
        Sum of the workers' wall times on their tasks, s.
    worker_cpu_s : float
        Sum of the workers' CPU times on their tasks, s (less than ``worker_s``
        when the machine is shared).
    scene : str
        Text of the scene that made the sweep ("" if none).
    status : str
        ``"completed"`` or ``"partial"`` (some lane did not finish).
    message : str
    """

    gamma: np.ndarray
    phase: np.ndarray
    cycle: np.ndarray
    v_rel: np.ndarray
    stuck: np.ndarray
    flight: np.ndarray
    ok: np.ndarray
    method: str
    n_impacts: int
    transient: int
    fallbacks: int = 0
    elapsed_s: float = 0.0
    worker_s: float = 0.0
    worker_cpu_s: float = 0.0
    scene: str = ""
    status: str = "completed"
    message: str = ""

    # -- derived quantities (dimensionless; g/ω) -------------------------------
    @property
    def v_plate(self) -> np.ndarray:
        """Plate velocity u = Γ cos(phase) at each impact, g/ω (Eq. (5)/(12))."""
        return self.gamma[:, None] * np.cos(self.phase)

    @property
    def v_ball(self) -> np.ndarray:
        """Ball velocity before impact V⁻ = u + (V⁻ - u), g/ω (Eq. (4)/(11))."""
        return self.v_plate + self.v_rel

    @property
    def rebound_velocity(self) -> np.ndarray:
        """Velocity with which the ball leaves the plate after each impact, g/ω.

        The plate velocity u for an instantaneous collision; the take-off
        velocity ``V_s = sqrt(Γ² - 1)`` (Eq. (2)) after a sticking one.
        """
        vs = np.sqrt((self.gamma - 1.0) * (self.gamma + 1.0))[:, None]
        return np.where(self.stuck, vs, self.v_plate)

    def quantity(self, name: str) -> np.ndarray:
        """A per-impact array by name: ``rebound_velocity``, ``impact_phase``,
        ``impact_velocity`` (V⁻), ``relative_velocity`` (V⁻ - u) or ``plate_velocity``."""
        check_choice("quantity", name, QUANTITIES)
        return {
            "rebound_velocity": lambda: self.rebound_velocity,
            "impact_phase": lambda: self.phase,
            "impact_velocity": lambda: self.v_ball,
            "relative_velocity": lambda: self.v_rel,
            "plate_velocity": lambda: self.v_plate,
        }[name]()

    def save(self, path) -> str:
        """Write the sweep to ``path`` (.npz) with its scene text embedded; returns the path."""
        meta = {
            "method": self.method,
            "n_impacts": self.n_impacts,
            "transient": self.transient,
            "fallbacks": self.fallbacks,
            "elapsed_s": self.elapsed_s,
            "worker_s": self.worker_s,
            "worker_cpu_s": self.worker_cpu_s,
            "status": self.status,
            "message": self.message,
            "format": _FORMAT,
        }
        path = os.fspath(path)
        if not path.endswith(".npz"):
            path += ".npz"
        # written under a temporary name and renamed when complete (dynsys._io)
        with atomic_path(path) as tmp:
            np.savez_compressed(
                tmp,
                gamma=self.gamma,
                phase=self.phase,
                cycle=self.cycle,
                v_rel=self.v_rel,
                stuck=self.stuck,
                flight=self.flight,
                ok=self.ok,
                scene=np.array(self.scene),
                meta=np.array(json.dumps(meta)),
            )
        return path

    def equal(self, other: "SweepResult") -> bool:
        """Bit-for-bit equality of all arrays (NaN equal to NaN)."""
        return all(
            np.array_equal(getattr(self, f), getattr(other, f), equal_nan=f not in ("cycle", "stuck", "ok"))
            for f in ("gamma", "phase", "cycle", "v_rel", "stuck", "flight", "ok")
        )


QUANTITIES = ("rebound_velocity", "impact_phase", "impact_velocity", "relative_velocity", "plate_velocity")
_FORMAT = "dynsys-sweep-1"


def load_sweep(path) -> SweepResult:
    """Re-open a sweep written by :meth:`SweepResult.save` (scene text included).

    A missing, truncated or foreign file is a :class:`ParameterError` naming ``path``.
    """
    import zipfile

    p = os.fspath(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("format") != _FORMAT:
                raise ParameterError("path", p, f"not a {_FORMAT} file")
            return SweepResult(
                gamma=z["gamma"],
                phase=z["phase"],
                cycle=z["cycle"],
                v_rel=z["v_rel"],
                stuck=z["stuck"],
                flight=z["flight"],
                ok=z["ok"],
                scene=str(z["scene"]),
                method=meta["method"],
                n_impacts=meta["n_impacts"],
                transient=meta["transient"],
                fallbacks=meta["fallbacks"],
                elapsed_s=meta["elapsed_s"],
                worker_s=meta["worker_s"],
                worker_cpu_s=meta.get("worker_cpu_s", 0.0),
                status=meta["status"],
                message=meta["message"],
            )
    except ParameterError:
        raise
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise ParameterError("path", p, f"cannot read a complete {_FORMAT} file: {type(exc).__name__}: {exc}") \
            from None


def gamma_grid(lo: float, hi: float, n: int) -> np.ndarray:
    """``n`` equally spaced Γ in [lo, hi] (validated: 1 < lo <= hi)."""
    lo = check_gamma("gamma_min", lo)
    hi = check_gamma("gamma_max", hi)
    n = check_positive_int("resolution", n)
    if hi < lo:
        raise ParameterError("gamma_max", hi, f"must be >= gamma_min={lo!r}")
    return np.linspace(lo, hi, n) if n > 1 else np.array([lo])


def available_workers() -> int:
    """Cores this process may use (``os.sched_getaffinity`` where available)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def _want_progress(progress) -> bool:
    if progress is None:
        return sys.stderr.isatty()
    return bool(progress)


# -----------------------------------------------------------------------------
# chunk stores (the ChunkStore interface is dynsys.explore.store)
# -----------------------------------------------------------------------------

_CHUNK_FORMAT = "dynsys-chunks-1"

_CHUNK_DTYPES = {"phase": np.float64, "cycle": np.int64, "v_rel": np.float64, "stuck": np.bool_,
                 "flight": np.float64, "ok": np.bool_}


def sweep_memory(n_gamma: int, n_impacts: int) -> int:
    """Bytes of the arrays of a sweep result: n_gamma × (n_impacts × per-impact itemsizes + ok + Γ)."""
    per_impact = sum(np.dtype(_CHUNK_DTYPES[k]).itemsize for k in CHUNK_ARRAYS if k != "ok")
    return int(n_gamma) * (int(n_impacts) * per_impact + np.dtype(np.bool_).itemsize + 8)


class NpzChunkStore:
    """A :class:`~dynsys.explore.store.ChunkStore` in a folder: one ``.npz`` per chunk.

    Layout of ``path/``: ``manifest.json`` (format, Γ count and SHA-256 of the
    Γ bytes, ``n_impacts``, ``chunk_size``, ``meta``, ``status``, ``message``),
    ``gamma.npy`` (the exact Γ), and ``chunk-NNNNNN.npz`` for every finished
    chunk (its arrays, ``start`` and ``fallbacks``).  Every file is written to a
    temporary name and renamed when complete (:mod:`dynsys._io`), so a chunk
    file that exists is complete and an interrupt loses at most the chunks in
    flight.  The store only holds a path, so it pickles to worker processes
    and dask workers (which then need the folder: local, or a shared file
    system); each chunk is its own file, so writers never contend.
    """

    def __init__(self, path):
        self.path = os.fspath(path)

    def __repr__(self):
        return f"NpzChunkStore({self.path!r})"

    def _chunk_path(self, chunk_id: int) -> str:
        return os.path.join(self.path, f"chunk-{int(chunk_id):06d}.npz")

    def _manifest(self) -> dict | None:
        mp = os.path.join(self.path, "manifest.json")
        if not os.path.exists(mp):
            return None
        try:
            with open(mp, encoding="utf-8") as f:
                return json.load(f)
        except (OSError, ValueError) as exc:
            raise ParameterError("store", self.path, f"unreadable manifest.json ({exc})") from None

    def _write_manifest(self, man: dict) -> None:
        from dynsys._io import atomic_write_text

        atomic_write_text(os.path.join(self.path, "manifest.json"), json.dumps(man, indent=1, sort_keys=True))

    def completed(self) -> set[int]:
        """Ids of the chunk files present (each complete: written atomically)."""
        out = set()
        if os.path.isdir(self.path):
            for name in os.listdir(self.path):
                if name.startswith("chunk-") and name.endswith(".npz"):
                    with contextlib.suppress(ValueError):
                        out.add(int(name[6:-4]))
        return out

    def open(self, *, gammas, n_impacts, chunk_size, meta, resume):
        g = np.ascontiguousarray(gammas, dtype=np.float64)
        digest = hashlib.sha256(g.tobytes()).hexdigest()
        want = {"format": _CHUNK_FORMAT, "n_gamma": int(g.size), "gamma_sha256": digest,
                "n_impacts": int(n_impacts), "chunk_size": int(chunk_size), "meta": meta}
        man = self._manifest()
        if man is not None:
            from dynsys._io import remove_temporaries

            remove_temporaries(self.path)  # a killed run's half-written chunks (no writer runs yet)
            done = self.completed()
            if not resume:
                raise ParameterError(
                    "store", self.path,
                    f"holds a sweep already (status {man.get('status')}, {len(done)} of "
                    f"{-(-man.get('n_gamma', 0) // max(1, man.get('chunk_size', 1)))} chunks): "
                    "resume it (resume=True, --resume) or remove the folder; it is never overwritten")
            for k, v in want.items():
                if man.get(k) != v:
                    if k == "meta":
                        diff = sorted(x for x in set(v) | set(man.get(k) or {})
                                      if (man.get(k) or {}).get(x) != v.get(x))
                        k = f"meta ({', '.join(diff)})"
                    raise ParameterError("store", self.path,
                                         f"cannot resume: the stored sweep differs in {k}; remove the folder "
                                         "to start again")
            man["status"], man["message"] = "running", ""
            self._write_manifest(man)
            return done
        if os.path.isdir(self.path) and os.listdir(self.path):
            raise ParameterError("store", self.path, "exists, is not empty and holds no sweep manifest")
        from dynsys._io import check_writable_folder

        check_writable_folder("store", self.path)
        with atomic_path(os.path.join(self.path, "gamma.npy")) as tmp:
            np.save(tmp, g)
        self._write_manifest({**want, "status": "running", "message": ""})
        return set()

    def write_chunk(self, chunk_id, start, arrays):
        extra = {k: np.asarray(arrays[k]) for k in arrays if k not in CHUNK_ARRAYS}
        with atomic_path(self._chunk_path(chunk_id)) as tmp:
            np.savez(tmp, start=np.int64(start), **{k: np.asarray(arrays[k]) for k in CHUNK_ARRAYS}, **extra)

    def read_chunk(self, chunk_id):
        import zipfile

        try:
            with np.load(self._chunk_path(chunk_id), allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise ParameterError("store", self.path, f"chunk {chunk_id} unreadable ({exc}); remove it") from None

    def close(self, *, status, message):
        man = self._manifest() or {}
        man["status"], man["message"] = status, message
        self._write_manifest(man)
        return self.path


def _as_store(store) -> ChunkStore | None:
    if store is None:
        return None
    if isinstance(store, (str, os.PathLike)):
        return NpzChunkStore(store)
    if not isinstance(store, ChunkStore):
        raise ParameterError("store", store, "must be a folder path or a dynsys.explore.store.ChunkStore")
    return store


def _stored_chunk_task(store, chunk_id, start, method, gammas, n_impacts, transient, start_, engine, kernel):
    """Worker task: one chunk (:func:`_chunk_task`), written to the store by the worker itself."""
    rec, wall, cpu = _chunk_task(method, gammas, n_impacts, transient, start_, engine, kernel)
    if store is not None:
        store.write_chunk(chunk_id, start, {"phase": rec.phase, "cycle": rec.cycle, "v_rel": rec.v_rel,
                                            "stuck": rec.stuck, "flight": rec.flight, "ok": rec.ok,
                                            "fallbacks": np.int64(rec.fallbacks)})
    return rec, wall, cpu


def sweep(
    gammas: Sequence[float],
    *,
    n_impacts: int = DEFAULT_IMPACTS,
    transient: int = DEFAULT_TRANSIENT,
    start: Start | None = None,
    method: str = "lanes",
    engine: str = "heyoka",
    kernel: str = "cfunc",
    executor: Any = None,
    workers: int | None = None,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    progress: bool | None = None,
    scene: str = "",
    store: Any = None,
    resume: bool = False,
) -> SweepResult:
    """Impacts at many Γ, in parallel; resumable with a chunk store.

    Parameters
    ----------
    gammas : sequence of float
        Γ values (> 1), dimensionless.
    n_impacts : int, default :data:`DEFAULT_IMPACTS` (500)
        Impacts recorded per Γ after the transient.
    transient : int, default :data:`DEFAULT_TRANSIENT` (500)
    start : Start, optional
        Initial condition, the same for every Γ (default at rest at phase 0).
    method : {"lanes", "engine"}, default "lanes"
        Vectorised closed-form lanes, or one engine run per Γ (module docstring).
    engine : {"heyoka", "closed-form"}, default "heyoka"
        Engine of the ``"engine"`` method.
    kernel : {"cfunc", "numpy"}, default "cfunc"
        Newton backend of the ``"lanes"`` method (:func:`lane_map`).
    executor : concurrent.futures-style executor, optional
        Anything with ``submit(fn, *args)`` (``ProcessPoolExecutor``,
        ``dask.distributed.Client``).  Default: a process pool of ``workers``
        processes, or this process if ``workers == 1`` or there is one chunk.
    workers : int, optional
        Processes of the default pool (default: all cores available).
    chunk_size : int, default :data:`DEFAULT_CHUNK_SIZE` (256)
        Γ values per task.  Each lane's arithmetic is independent of the
        others, so the result is the same to the last bit for every
        ``chunk_size`` and executor (``tests/test_reliability.py``).
    progress : bool, optional
        tqdm progress bar on stderr (default: only if stderr is a terminal).
    scene : str
        Scene text stored with the result (see :mod:`dynsys.explore.scenes`).
    store : str, path or ChunkStore, optional
        Where each finished chunk is written as it completes (a path: an
        :class:`NpzChunkStore` folder).  The workers write their own chunks.
    resume : bool, default False
        Continue the sweep in ``store``: chunks already there are read back, not
        recomputed (the store must hold the same Γ, impacts and settings).
        Without it an existing store is an error, never overwritten.

    Returns
    -------
    SweepResult
        Bit-for-bit the same with or without a store, interrupted and resumed or not.

    Raises
    ------
    ParameterError
        Bad arguments; a Γ the method cannot serve (:mod:`dynsys._limits`); a
        result that does not fit in memory; a store that does not match.
    Interrupted
        On SIGINT/SIGTERM (a :class:`KeyboardInterrupt`): queued chunks are
        cancelled, the workers stopped; its ``notes`` say how many chunks the
        store holds and how to resume.
    """
    g = np.asarray(gammas, dtype=float).reshape(-1)
    if g.size == 0:
        raise ParameterError("gammas", list(gammas), "must hold at least one Γ")
    for x in g:
        check_gamma("gamma", float(x))
    n_impacts = check_positive_int("n_impacts", n_impacts)
    transient = check_nonnegative_int("transient", transient)
    method = check_choice("method", method, METHODS)
    engine = check_choice("engine", engine, ("heyoka", "closed-form"))
    kernel = check_choice("kernel", kernel, KERNELS)
    chunk_size = check_positive_int("chunk_size", chunk_size)
    if workers is not None:
        workers = check_positive_int("workers", workers)
    if start is None:
        start = Start()
    elif not isinstance(start, Start):
        raise ParameterError("start", start, "must be a dynsys.Start")
    check_engine_gamma("gammas", float(g.max()), "lanes" if method == "lanes" else engine)
    need = sweep_memory(g.size, n_impacts)
    check_memory("gammas", f"{g.size} values", need,
                 f"{g.size} Γ × {n_impacts} impacts × {need // max(1, g.size * n_impacts)} B per impact")
    store = _as_store(store)
    bounds = [(i, min(i + chunk_size, g.size)) for i in range(0, g.size, chunk_size)]
    meta = {"method": method, "n_impacts": n_impacts, "transient": transient,
            "start": json.loads(json.dumps(dataclasses.asdict(start), default=str)),
            "engine": engine if method == "engine" else "", "kernel": kernel if method == "lanes" else ""}
    done = store.open(gammas=g, n_impacts=n_impacts, chunk_size=chunk_size, meta=meta, resume=bool(resume)) \
        if store is not None else set()
    done = {c for c in done if 0 <= c < len(bounds)}

    shape = (g.size, n_impacts)
    out = {"phase": np.empty(shape), "cycle": np.empty(shape, dtype=np.int64), "v_rel": np.empty(shape),
           "stuck": np.empty(shape, dtype=bool), "flight": np.empty(shape), "ok": np.empty(g.size, dtype=bool)}
    fallbacks = [0]
    unknown_fb = [0]
    for cid in sorted(done):
        a, b = bounds[cid]
        arr = store.read_chunk(cid)
        if int(arr.get("start", a)) != a or arr["phase"].shape != (b - a, n_impacts):
            raise ParameterError("store", getattr(store, "path", store), f"chunk {cid} does not match the sweep")
        for k in CHUNK_ARRAYS:
            out[k][a:b] = arr[k]
        if "fallbacks" in arr:
            fallbacks[0] += int(arr["fallbacks"])
        else:
            unknown_fb[0] += 1
    todo = [cid for cid in range(len(bounds)) if cid not in done]
    args = [(store, cid, bounds[cid][0], method, g[bounds[cid][0]:bounds[cid][1]], n_impacts, transient, start,
             engine, kernel) for cid in todo]
    times = [0.0, 0.0]

    def collect(i, res):
        rec, wall, cpu = res
        a, b = bounds[todo[i]]
        for k in CHUNK_ARRAYS:
            out[k][a:b] = getattr(rec, k)
        fallbacks[0] += rec.fallbacks
        times[0] += wall
        times[1] += cpu

    warm = None
    if method == "lanes":
        # compile the lane kernels (~1 s with the heyoka import) once, before a
        # default (fork) pool starts: the workers inherit them instead of each
        # compiling its own (checked bit for bit in tests/test_sweep.py)
        def warm():
            _kernels(kernel)
    elif engine == "heyoka":
        def warm():
            import heyoka  # noqa: F401  (import once, inherited by the workers)
    t0 = _time.perf_counter()
    try:
        map_tasks(_stored_chunk_task, args, sizes=[bounds[c][1] - bounds[c][0] for c in todo], executor=executor,
                  workers=workers, progress=progress, desc=f"sweep ({method})", unit="Γ", warm=warm,
                  on_result=collect)
    except KeyboardInterrupt as exc:
        if store is None:
            note = "sweep interrupted: nothing kept (pass store= to make a sweep resumable)"
        else:
            if isinstance(store, NpzChunkStore):  # the workers are stopped: drop what they were writing
                from dynsys._io import remove_temporaries

                remove_temporaries(store.path)
            n_done = len(store.completed()) if hasattr(store, "completed") else None
            held = f"{n_done} of {len(bounds)} chunks" if n_done is not None else "the finished chunks"
            note = f"sweep interrupted: {held} kept in {getattr(store, 'path', store)}; resume with resume=True"
        if store is not None:
            with contextlib.suppress(Exception):
                store.close(status="interrupted", message=note)
        raise interrupted(exc, note) from None
    except BaseException as exc:
        if store is not None:
            with contextlib.suppress(Exception):
                store.close(status="failed", message=f"{type(exc).__name__}: {exc}")
        raise
    elapsed = _time.perf_counter() - t0
    ok = out["ok"]
    status = "completed" if ok.all() else "partial"
    message = "" if ok.all() else f"{int((~ok).sum())} of {ok.size} Γ values did not finish: see .ok"
    if done:
        message = (message + "; " if message else "") + f"resumed: {len(done)} of {len(bounds)} chunks read back"
        if unknown_fb[0]:
            message += f" ({unknown_fb[0]} without a fallback count)"
    if store is not None:
        store.close(status=status, message=message)
    return SweepResult(
        gamma=g, phase=out["phase"], cycle=out["cycle"], v_rel=out["v_rel"], stuck=out["stuck"],
        flight=out["flight"], ok=ok, method=method, n_impacts=n_impacts, transient=transient,
        fallbacks=fallbacks[0], elapsed_s=elapsed, worker_s=times[0], worker_cpu_s=times[1],
        scene=scene, status=status, message=message,
    )


STOP_TIMEOUT_S: float = 2.0
"""Seconds a worker gets to end after SIGTERM before it is killed (interrupts)."""


def _stop_pool(pool: cf.ProcessPoolExecutor) -> None:
    """Cancel the queue of ``pool`` and stop its workers now (SIGTERM, then SIGKILL)."""
    procs = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    deadline = _time.monotonic() + STOP_TIMEOUT_S
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(max(0.0, deadline - _time.monotonic()))
    for p in procs:
        with contextlib.suppress(Exception):
            if p.is_alive():
                p.kill()
                p.join(1.0)
    unregister_children(p.pid for p in procs)


def map_tasks(
    fn: Callable,
    args: Sequence[tuple],
    *,
    sizes: Sequence[int] | None = None,
    executor: Any = None,
    workers: int | None = None,
    progress: bool | None = None,
    desc: str = "",
    unit: str = "it",
    warm: Callable | None = None,
    on_result: Callable[[int, Any], None] | None = None,
) -> list:
    """``[fn(*a) for a in args]``, in parallel, results in the order of ``args``.

    Parameters
    ----------
    fn : callable
        A picklable (module-level) function.
    args : sequence of tuples
        Arguments of each task.
    sizes : sequence of int, optional
        Items per task, for the progress bar (default 1 each).
    executor : concurrent.futures-style executor, optional
        Anything with ``submit(fn, *args)`` returning futures with ``.result()``
        (``ProcessPoolExecutor``, ``dask.distributed.Client``).  Default: a
        process pool of ``workers`` processes (all cores), or this process for
        one worker or one task.
    workers : int, optional
    progress : bool, optional
        tqdm bar on stderr; default only when stderr is a terminal.
    warm : callable, optional
        Called in this process before the default pool forks its workers (e.g.
        to compile kernels once, which the forked workers then inherit).
    on_result : callable, optional
        ``on_result(i, result)`` as each task finishes (in completion order); the
        results are then not kept (the list returned holds None), so a caller
        can place them and free the memory at once.

    Raises
    ------
    Interrupted
        On SIGINT/SIGTERM: queued tasks are cancelled (dask futures too), the
        default pool's workers are terminated (SIGTERM, SIGKILL after
        :data:`STOP_TIMEOUT_S`); ``notes`` say how many tasks had finished.
        The workers of the default pool ignore SIGINT and die with this process
        (:func:`dynsys._interrupt.worker_init`).
    """
    sizes = list(sizes) if sizes is not None else [1] * len(args)
    own_pool = None
    ex = executor
    if ex is None:
        nw = workers if workers is not None else available_workers()
        nw = min(nw, len(args))
        if nw > 1:
            import multiprocessing

            if warm is not None and multiprocessing.get_start_method(allow_none=False) == "fork":
                warm()
            own_pool = cf.ProcessPoolExecutor(max_workers=nw, initializer=worker_init)
            ex = own_pool
    results: list = [None] * len(args)
    n_done = 0
    bar = None
    futs: list = []

    def take(i, r):
        nonlocal n_done
        n_done += 1
        if on_result is not None:
            on_result(i, r)
        else:
            results[i] = r
        if bar is not None:
            bar.update(sizes[i])

    if _want_progress(progress):
        from tqdm.auto import tqdm

        bar = tqdm(total=int(sum(sizes)), desc=desc, unit=unit, file=sys.stderr)
    try:
        if ex is None:
            for i, a in enumerate(args):
                take(i, fn(*a))
        else:
            futs = [ex.submit(fn, *a) for a in args]
            if own_pool is not None:
                register_children(p.pid for p in getattr(own_pool, "_processes", {}).values())
            order = {id(f): i for i, f in enumerate(futs)}
            it = cf.as_completed(futs) if all(isinstance(f, cf.Future) for f in futs) else _completed_any(futs)
            for f in it:
                take(order[id(f)], f.result())
    except KeyboardInterrupt as exc:
        for f in futs:
            with contextlib.suppress(Exception):
                f.cancel()
        if executor is not None and hasattr(executor, "cancel") and futs:
            with contextlib.suppress(Exception):
                executor.cancel(futs)  # dask.distributed.Client: cancel queued and running tasks
        if own_pool is not None:
            _stop_pool(own_pool)
            own_pool = None
        raise interrupted(exc, f"{desc or 'tasks'}: {n_done} of {len(args)} tasks finished") from None
    except BaseException:
        for f in futs:
            with contextlib.suppress(Exception):
                f.cancel()
        if own_pool is not None:
            _stop_pool(own_pool)
            own_pool = None
        raise
    finally:
        if bar is not None:
            bar.close()
        if own_pool is not None:
            unregister_children(p.pid for p in getattr(own_pool, "_processes", {}).values())
            own_pool.shutdown()
    return results


def _completed_any(futs):
    """Futures of another library (dask): use its as_completed if it has one."""
    try:
        from distributed import as_completed  # type: ignore

        return as_completed(futs)
    except Exception:  # pragma: no cover - non-dask foreign futures
        return iter(futs)
