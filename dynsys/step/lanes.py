"""The impact step over many Γ lanes at once (vectorised form of :mod:`dynsys.step`).

Every lane departs from rest on the plate (inelastic impacts), so its flight is
``h = a0 s²/2 + Γ sin φ C(s) + Γ cos φ S(s)`` (:mod:`dynsys.step.flight`: the same
formulas, evaluated as numpy arrays or compiled as heyoka expressions).  The
landing is the same monotone Newton per convex/concave piece as the scalar
solve: piece 0 ``[0, tau_e - φ]`` is convex from h = h' = 0 and holds no
landing; then concave ``[tau_e + 2πq, tau_s + 2π(q+1)] - φ`` (a landing iff h ≤ 0
at its end; Newton from the end) and convex ``[tau_s, tau_e] + 2π(q+1) - φ``
(Newton from its start, or excluded by its end tangents) alternate.  Lanes that
do not settle fall back to the scalar :func:`dynsys.step.flight.land`.

Two interchangeable backends run the Newton iterations: ``"cfunc"`` (heyoka
compiled functions, :data:`CFUNC_UNROLL` fused steps per call) and ``"numpy"``.
A third kernel, ``"numba"`` (the default when numba is importable,
:func:`default_kernel`), runs no vectorised pieces at all: it is the scalar
landing solve :func:`dynsys.step.flight.land_core` compiled with numba, lane
after lane (:mod:`dynsys.step.compiled`; whole runs keep each lane in compiled
code for all its impacts).  Units: phases rad, velocities g/ω.
"""

from __future__ import annotations

import dataclasses
import math
import threading

import numpy as np

from dynsys._validate import ParameterError, check_choice
from dynsys.model import hybrid as model
from dynsys.model.hybrid import TWO_PI, WINDOW_EDGE_TOL, reduce_phase_array
from dynsys.model.records import Start
from dynsys.step.flight import NEWTON_STEP_RTOL, gap_and_rate_array, gap_and_rate_expr, land as _land
from dynsys.step.impact import INELASTIC, impact_law_for
from dynsys.step.limits import NEWTON_MAX_ITER

__all__ = ["LaneState", "LaneStep", "KERNELS", "CFUNC_UNROLL", "LANE_MAX_CYCLES", "kernels", "default_kernel",
           "check_kernel", "check_lane_law", "lane_map", "initial_state", "first_flight", "takeoff_params"]

_MAX_PIECES_SAFETY = 4
"""Extra pieces beyond the bound from the longest possible flight."""

LANE_MAX_CYCLES: float = 8.0
"""Flights that can last longer than this many plate cycles (Γ ≳ 24) are solved by the
scalar landing solve, O(1) per flight, instead of walking every piece in the lanes."""


def _gap(s, gs, gc, a0):
    """(h, h') of lanes departing from rest on the plate (numpy form of the one gap)."""
    return gap_and_rate_array(s, 0.0, 0.0, a0, gs, gc)


def _hy_gap(hy, s, gs, gc, a0):
    """(h, h') of a departure from rest as heyoka expressions (the same gap)."""
    return gap_and_rate_expr(hy, s, 0.0, 0.0, a0, gs, gc)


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
    def gap(s, gs, gc, a0):
        return _gap(s, gs, gc, a0)

    @staticmethod
    def concave(s, lo, gs, gc, a0):
        """Newton from the right end of a concave piece (h(s) <= 0): (s, h'(s), converged)."""
        h, dh = _gap(s, gs, gc, a0)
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
            conv = conv | (act & (~accept | (np.abs(step) <= NEWTON_STEP_RTOL * s)))
            s = np.where(accept, s_new, s)
            h, dh = _gap(s, gs, gc, a0)
        return s, dh, conv

    @staticmethod
    def convex(s, hi, gs, gc, a0):
        """Newton from the left end of a convex piece (h(s) > 0, h'(s) < 0).

        Returns (s, h'(s), found, none): ``found`` a landing at s, ``none`` proof
        that the piece holds no landing; neither: not settled.
        """
        h, dh = _gap(s, gs, gc, a0)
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
            found |= act & (~accept | (np.abs(step) <= NEWTON_STEP_RTOL * s_new))
            s = np.where(accept, s_new, s)
            h, dh = _gap(s, gs, gc, a0)
        return s, dh, found, none


    def concave_piece(self, a, b, gs, gc, a0):
        """Landing on the concave piece [a, b] (h(a) > 0): (hit, s, h'(s), converged)."""
        hb, dhb = _gap(b, gs, gc, a0)
        hit = hb <= 0.0
        idx = np.nonzero(hit)[0]
        s0 = b[idx]
        s, dh, conv = self.concave(s0, a[idx], gs[idx], gc[idx], a0[idx])
        return hit, idx, s, dh, conv

    def convex_piece(self, a, c, gs, gc, a0):
        """Landing on the convex piece [a, c] (h(a) > 0): (lanes tried, s, h'(s), found, none)."""
        ha, dha = _gap(a, gs, gc, a0)
        hc, dhc = _gap(c, gs, gc, a0)
        cand = ~_convex_excluded(a, c, ha, dha, hc, dhc)
        idx = np.nonzero(cand)[0]
        s, dh, found, none = self.convex(a[idx], c[idx], gs[idx], gc[idx], a0[idx])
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



CFUNC_UNROLL: int = 6
"""Newton steps fused into one compiled heyoka function call."""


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

        s, lo, hi, gs, gc, a0, f1, f2 = hy.make_vars("s", "lo", "hi", "gs", "gc", "a0", "f1", "f2")

        def absx(x):
            return hy.select(hy.lt(x, 0.0), -x, x)

        h, dh = _hy_gap(hy, s, gs, gc, a0)
        self._gap = hy.cfunc([h, dh], vars=[s, gs, gc, a0])

        def concave_steps(x, conv, lo):
            for _ in range(CFUNC_UNROLL):
                h, dh = _hy_gap(hy, x, gs, gc, a0)
                step = h / hy.select(hy.lt(dh, 0.0), dh, hy.expression(-1.0))
                xn = x - step
                acc = (1.0 - conv) * hy.lt(xn, x) * hy.gt(xn, lo)
                small = hy.lte(absx(step), NEWTON_STEP_RTOL * x)
                conv = conv + (1.0 - conv) * (1.0 - acc * (1.0 - small))
                x = hy.select(acc, xn, x)
            return x, conv

        def convex_steps(x, found, none, hi_):
            for _ in range(CFUNC_UNROLL):
                h, dh = _hy_gap(hy, x, gs, gc, a0)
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
                small = hy.lte(absx(step), NEWTON_STEP_RTOL * xn)
                found = found + act * (1.0 - acc * (1.0 - small))
                x = hy.select(acc, xn, x)
            return x, found, none

        # concave: inputs s, lo, ..., conv (f1)
        x, conv = concave_steps(s, f1, lo)
        _, dh = _hy_gap(hy, x, gs, gc, a0)
        self._concave = hy.cfunc([x, dh, conv], vars=[s, lo, gs, gc, a0, f1])

        # convex: inputs s, hi, ..., found (f1), none (f2)
        x, found, none = convex_steps(s, f1, f2, hi)
        _, dh = _hy_gap(hy, x, gs, gc, a0)
        self._convex = hy.cfunc([x, dh, found, none], vars=[s, hi, gs, gc, a0, f1, f2])

        zero_ = hy.expression(0.0)
        # concave piece [lo, hi] from scratch: end test, then Newton from hi (monotone)
        hb, _ = _hy_gap(hy, hi, gs, gc, a0)
        hit = hy.lte(hb, 0.0)
        x0 = hi
        x, conv = concave_steps(x0, 1.0 - hit, lo)
        _, dh = _hy_gap(hy, x, gs, gc, a0)
        self._concave_piece = hy.cfunc([hit, x, dh, conv], vars=[lo, hi, gs, gc, a0])
        # convex piece [lo, hi] from scratch: exclusion test, Newton from lo
        ha, dha = _hy_gap(hy, lo, gs, gc, a0)
        hc, dhc = _hy_gap(hy, hi, gs, gc, a0)
        dec = hy.lt(dha, 0.0)
        both = dec * hy.gt(dhc, 0.0)
        den = hy.select(both, dha - dhc, hy.expression(-1.0))
        xstar = (hc - ha + dha * lo - dhc * hi) / den
        low = ha + dha * (xstar - lo)
        excl = (1.0 - dec) + dec * hy.lte(dhc, 0.0) * hy.gt(hc, 0.0) + both * hy.gt(low, 0.0)
        x, found, none = convex_steps(lo, zero_ + 0.0 * lo, excl, hi)
        _, dh = _hy_gap(hy, x, gs, gc, a0)
        self._convex_piece = hy.cfunc([excl, x, dh, found, none], vars=[lo, hi, gs, gc, a0])
        # a compiled function evaluates full SIMD batches with vector math and the
        # remainder with scalar libm, whose sin/cos may differ in the last bit: pad
        # every call to whole batches so that a lane's bits never depend on how
        # many other lanes share its chunk (result independent of chunk_size)
        for name in ("_gap", "_concave", "_convex", "_concave_piece", "_convex_piece"):
            setattr(self, name, _whole_batches(getattr(self, name), _SIMD_PAD))

    def gap(self, s, gs, gc, a0):
        out = self._gap(np.stack([s, gs, gc, a0]))
        return out[0], out[1]

    def concave(self, s, lo, gs, gc, a0):
        buf = np.stack([s, lo, gs, gc, a0, np.zeros_like(s)])
        dh = None
        for _ in range(-(-NEWTON_MAX_ITER // CFUNC_UNROLL)):
            out = self._concave(buf)
            buf[0], buf[5] = out[0], out[2]
            dh = out[1]
            if out[2].all():
                break
        return buf[0].copy(), dh, buf[5] != 0.0

    def convex(self, s, hi, gs, gc, a0):
        z = np.zeros_like(s)
        buf = np.stack([s, hi, gs, gc, a0, z, z])
        dh = None
        for _ in range(-(-NEWTON_MAX_ITER // CFUNC_UNROLL)):
            out = self._convex(buf)
            buf[0], buf[5], buf[6] = out[0], out[2], out[3]
            dh = out[1]
            if ((out[2] != 0.0) | (out[3] != 0.0)).all():
                break
        return buf[0].copy(), dh, buf[5] != 0.0, buf[6] != 0.0


    def concave_piece(self, a, b, gs, gc, a0):
        out = self._concave_piece(np.stack([a, b, gs, gc, a0]))
        hit = out[0] != 0.0
        idx = np.nonzero(hit)[0]
        s, dh, conv = out[1][idx], out[2][idx], out[3][idx] != 0.0
        left = np.nonzero(~conv)[0]
        if left.size:
            # the few lanes Newton has not settled yet: continue on them only
            j = idx[left]
            s2, dh2, c2 = self.concave(s[left], a[j], gs[j], gc[j], a0[j])
            s[left], dh[left], conv[left] = s2, dh2, c2
        return hit, idx, s, dh, conv

    def convex_piece(self, a, c, gs, gc, a0):
        out = self._convex_piece(np.stack([a, c, gs, gc, a0]))
        idx = np.nonzero(out[0] == 0.0)[0]
        s, dh = out[1][idx], out[2][idx]
        found, none = out[3][idx] != 0.0, out[4][idx] != 0.0
        left = np.nonzero(~(found | none))[0]
        if left.size:
            j = idx[left]
            s2, dh2, f2, n2 = self.convex(s[left], c[j], gs[j], gc[j], a0[j])
            s[left], dh[left], found[left], none[left] = s2, dh2, f2, n2
        return idx, s, dh, found, none

class _NumbaKernels:
    """The scalar landing solve :func:`dynsys.step.flight.land_core` compiled with numba, one lane after another.

    Not a piece solver: each lane's landing is the scalar solve itself
    (:mod:`dynsys.step.compiled`), so no lane is handed to a fallback.  Whole
    runs (:func:`dynsys.explore.sweeps.run_lanes`) use the compiled lane loop
    instead of :func:`lane_map`.
    """

    name = "numba"

    def __init__(self):
        from dynsys.step import compiled

        self.costs = compiled.compile_kernel()
        self.landings = compiled.landings


KERNELS = ("numba", "cfunc", "numpy")
"""Lane kernels: ``"numba"`` (the scalar step compiled, whole lanes in machine code;
needs numba), ``"cfunc"`` (vectorised, heyoka compiled Newton steps), ``"numpy"``."""
_KERNEL_CACHE: dict = {}


_KERNEL_LOCK = threading.Lock()


def default_kernel() -> str:
    """``"numba"`` when numba is importable, else ``"cfunc"``."""
    from dynsys.step import compiled

    return "numba" if compiled.available() else "cfunc"


def check_kernel(kernel) -> str:
    """The kernel name (None: :func:`default_kernel`), validated; ParameterError if unknown or unavailable."""
    if kernel is None:
        return default_kernel()
    kernel = check_choice("kernel", kernel, KERNELS)
    if kernel == "numba":
        from dynsys.step import compiled

        if not compiled.available():
            raise ParameterError("kernel", kernel, "needs numba (a core dependency: reinstall dynsys); use 'cfunc'")
    return kernel


def kernels(name: str):
    """The lane kernel by name, built (compiled) once per process (thread-safe)."""
    with _KERNEL_LOCK:
        k = _KERNEL_CACHE.get(name)
        if k is None:
            k = {"numba": _NumbaKernels, "cfunc": _CfuncKernels, "numpy": _NumpyKernels}[name]()
            _KERNEL_CACHE[name] = k
        return k


def _landing(phi, g, tau_s, tau_e, kern):
    """Flight times s (rad) and landing velocities (g/ω) of lanes departing at ``phi``."""
    if kern.name == "numba":
        s_out, w_out, failed = kern.landings(g, phi, tau_s)
        return s_out, w_out, 0, failed
    n = phi.shape[0]
    gsin = g * np.sin(phi)
    gcos = g * np.cos(phi)
    a0 = -2.0 * g * np.sin(0.5 * (phi - tau_s)) * np.sin(0.5 * (phi - tau_e))
    s_out = np.full(n, np.nan)
    w_out = np.full(n, np.nan)
    # bound on pieces from the longest possible flight, Flight.max_duration(); flights
    # that could outlast LANE_MAX_CYCLES plate cycles (large Γ) go to the scalar solve,
    # which examines only the stretches where the ball is inside the plate's band
    v0 = gcos
    smax = v0 + np.sqrt(v0 * v0 + 2.0 * (gsin + g))
    long_ = smax > LANE_MAX_CYCLES * TWO_PI
    fallback = long_.copy()
    todo = np.nonzero(~long_)[0]
    n_pieces = int(np.ceil(np.max(smax[todo]) / math.pi)) + _MAX_PIECES_SAFETY if todo.size else 0
    for j in range(n_pieces):
        if todo.size == 0:
            break
        # piece j+1: concave [tau_e + 2πq, tau_s + 2π(q+1)] for even j, convex
        # [tau_s + 2π(q+1), tau_e + 2π(q+1)] for odd j (q = j // 2), minus φ;
        # piece 0, [0, tau_e - φ], is convex from h = h' = 0 and holds no landing
        q = j // 2
        p_, ts_, te_ = phi[todo], tau_s[todo], tau_e[todo]
        gs_, gc_, a_ = gsin[todo], gcos[todo], a0[todo]
        if j % 2 == 0:
            a = (te_ + q * TWO_PI) - p_
            b = (ts_ + (q + 1) * TWO_PI) - p_
            hit, idx, s, dh, conv = kern.concave_piece(a, b, gs_, gc_, a_)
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
            idx, s, dh, found, none = kern.convex_piece(a, c, gs_, gc_, a_)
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
        ok, s, w, _, _ = _land(float(g[i]), float(phi[i]), 0.0, 0.0, float(tau_s[i]))
        n_fb += 1
        if ok:
            s_out[i] = s
            w_out[i] = w
        else:
            failed[i] = True
    return s_out, w_out, n_fb, failed


def check_lane_law(impact_law):
    """The :class:`ImpactLaw` of ``impact_law``; ParameterError unless the vectorised lanes honour it.

    They serve the completely inelastic impact (r = 0) with the paper's window rule;
    a custom ``departs`` or r > 0 runs on ``kernel="numba"`` (the kernel engine's
    run core), never silently on a rule the lanes do not apply.
    """
    law = impact_law_for(impact_law)
    if law.restitution:
        raise ParameterError("impact_law", law, "the vectorised lanes serve the completely inelastic impact "
                                                "(r = 0) only: restitution runs on kernel='numba'")
    if law.custom:
        raise ParameterError("impact_law", f"<{type(law).__name__}>", "has its own window rule, which the "
                                                                     "vectorised lanes do not apply: use kernel='numba'")
    return law


def takeoff_params(g):
    tau_s = np.arctan2(1.0, np.sqrt((g - 1.0) * (g + 1.0)))
    return tau_s, math.pi - tau_s


def lane_map(state: LaneState, *, kernel: str | None = None, impact_law=None) -> LaneStep:
    """The impact map of :mod:`dynsys.step.kernel`, applied to every lane at once.

    Parameters
    ----------
    state : LaneState
        Departures (phase in the take-off window, zero relative velocity).
    kernel : {"numba", "cfunc", "numpy"}, optional
        Backend of the landing solves (:data:`KERNELS`; default :func:`default_kernel`):
        the scalar solve compiled with numba, or the vectorised Newton pieces as heyoka
        compiled functions or numpy.
    impact_law : ImpactLaw, optional
        Default: the paper's inelastic impact (lanes serve r = 0: every departure
        is from rest on the plate).

    Returns
    -------
    LaneStep
        The next impact of each lane (Eqs. (3)-(5) / (10)-(12) in
        dimensionless form) and the departure that follows it.
    """
    g = state.gamma
    tau_s, tau_e = takeoff_params(g)
    kern = kernels(check_kernel(kernel))
    law = check_lane_law(impact_law)
    s, w, n_fb, failed = _landing(state.phase, g, tau_s, tau_e, kern)
    k, ph = reduce_phase_array(state.phase + s)
    cyc = state.cycle + k
    dep = law.departs_array(ph, g, tau_s, tau_e)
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


def initial_state(g: np.ndarray, start: Start):
    """Departures of the first flight from ``start`` (at rest: stick until tau_s)."""
    tau_s, tau_e = takeoff_params(g)
    k0, ph0 = model.reduce_phase(start.phase)
    n = g.shape[0]
    ph0a = np.full(n, ph0)
    if not start.on_plate:
        return None
    dep = INELASTIC.departs_array(ph0a, g, tau_s, tau_e)
    cyc = np.where(dep, k0, np.where(ph0 - tau_s > WINDOW_EDGE_TOL, k0 + 1, k0)).astype(np.int64)
    return LaneState(gamma=g, phase=np.where(dep, ph0a, tau_s), cycle=cyc)




def first_flight(g: np.ndarray, start: Start) -> LaneStep:
    """The first impact of every lane from a start above (or arriving at) the plate (scalar solves)."""
    n = g.shape[0]
    tau_s, tau_e = takeoff_params(g)
    k0, ph0 = model.reduce_phase(start.phase)
    s = np.empty(n)
    w = np.empty(n)
    failed = np.zeros(n, dtype=bool)
    for i in range(n):
        if start.height == 0.0 and start.velocity < 0.0:
            s[i], w[i] = 0.0, start.velocity
            continue
        ok, s[i], w[i], _, _ = _land(float(g[i]), ph0, start.height, start.velocity, float(tau_s[i]))
        failed[i] = not ok
    k, ph = reduce_phase_array(ph0 + s)
    cyc = k0 + k
    dep = INELASTIC.departs_array(ph, g, tau_s, tau_e)
    nxt_cycle = np.where(dep, cyc, np.where(ph - tau_s > WINDOW_EDGE_TOL, cyc + 1, cyc))
    return LaneStep(phase=ph, cycle=cyc, v_rel=w, stuck=~dep, flight=s,
                    next=LaneState(gamma=g, phase=np.where(dep, ph, tau_s), cycle=nxt_cycle),
                    fallbacks=n, failed=failed)
