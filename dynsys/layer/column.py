"""The event loop of the 1-D column: plain scalar Python, compiled by :func:`dynsys.step.compiled.jit`.

Everything here is arithmetic on numpy arrays and floats, so the same source
runs as Python (the benchmark's baseline, ``studies/bench/bench_layer.py``) and
as machine code: :func:`dynsys.step.compiled.jit` compiles :func:`advance` and
:func:`start` together with every dynsys function they call — this module's
helpers, the landing solve :func:`dynsys.step.flight.land_core`, the phase
reduction and take-off rule of :mod:`dynsys.model.hybrid`, the chatter rule of
:mod:`dynsys.model.chatter` — with numba's on-disk cache.  The method is
described in ``docs/layer.md``; :mod:`dynsys.layer.engine` drives the loop.

Coordinates
-----------
Dimensionless (phase τ = ωt in rad, lengths g/ω², velocities g/ω), per unit
grain mass.  Grain i (0 = bottom) is stored by its *reduced* position
``y_i = x_i - d/2 - i d`` (x the centre, d the diameter): hard rods in 1-D move
as point grains in these coordinates, contact with the plate is ``y_0 = Γ sin τ``
and contact of neighbours ``y_i = y_{i+1}``.  Each grain keeps its state
``(Y, V)`` at its own last event time ``TT`` (lazy update); in flight
``y(t) = Y + V (t - TT) - g (t - TT)²/2``.

Times are kept in a *global frame* that is shifted by one plate cycle at every
cycle boundary (Cody-Waite 2π, as :func:`dynsys.model.hybrid.reduce_phase`), so
they stay in [0, 2π].  The lowest free grain's flight is also kept in its own
frame ``(cycle KF, τ0, h0, w0)``, exactly as the kernel engine keeps the
ball's: an undisturbed bottom grain repeats the kernel engine's arithmetic.

Events (an indexed tournament tree over slots, O(log N) per update)
-------------------------------------------------------------------
* slot i < N: neighbours i, i+1 (periodic mode: slot N-1 is the pair N-1, 0).
  Gravity cancels in their relative motion: the collision time is
  ``gap / (v_i - v_{i+1})`` in closed form;
* ``FLOOR``: the lowest free grain meets the floor (the plate, or the stuck
  stack riding on it) — the landing solve :func:`~dynsys.step.flight.land_core`;
  or, during an accepted chatter, its accumulation instant;
* ``DEPART``: the stuck stack leaves at the take-off instant τ_s (Eq. 1);
* ``SAMPLE``, ``CYCLE``: measurement at fixed phases; the end of a plate cycle.
"""

from __future__ import annotations

import math

from dynsys.layer.observables import HIST_BINS, accumulate_distribution, fit_bin, local_bins
from dynsys.model.chatter import accumulation_time, acceleration_range, chatter_bound
from dynsys.model.hybrid import (TWO_PI, _C1, _C2, departs_immediately, excess_acceleration, next_takeoff_split,
                                 reduce_phase)
from dynsys.step.flight import NO_LANDING, land_core

__all__ = ["SINE", "REST", "NONE", "DONE", "CHUNK", "COLLAPSE", "NO_FLOOR_LANDING", "advance", "start",
           "layout", "NFP", "NIP", "NFS", "NIS", "SAMPLE_COLS", "CYCLE_COLS", "EPISODE_COLS", "LOG_COLS", "RANK_COLS",
           "LOCAL_BINS"]

INF = math.inf

# plate modes
SINE = 0  # the sinusoidal plate Γ sin τ, gravity
REST = 1  # a plate at rest at height 0, gravity
NONE = 2  # no plate, no gravity, periodic column of length L (free cooling)

# return codes of advance()
DONE = 0  # the last cycle ended
CHUNK = 1  # the events of this call were used up
COLLAPSE = 2  # inelastic collapse detected
NO_FLOOR_LANDING = 3  # the landing solve found no landing (reported, cannot happen for a valid flight)

# float parameters fp[...]
FP_GAMMA, FP_TAU_S, FP_E, FP_R, FP_TC, FP_G, FP_L, FP_D, FP_GAP, FP_SPAN, FP_CTOL = range(11)
NFP = 11
# int parameters ip[...]
(IP_N, IP_MODE, IP_S, IP_TRANS, IP_END, IP_COLLAPSE, IP_RB, IP_LOGCAP, IP_EPCAP, IP_M, IP_SCAP,
 IP_CCAP) = range(12)
NIP = 12
# float state fs[...]
(FS_NOW, FS_TAU0, FS_H0, FS_W0, FS_FLS, FS_FLW, FS_BURST, FS_RIDE, FS_CIMP, FS_CRIDE, FS_CWORK, FS_CDG,
 FS_CDP, FS_EPLAST, FS_EPSTART, FS_EPMOM, FS_EPWORK, FS_EPC, FS_EPS, FS_EPVB, FS_CHW, FS_CHT, FS_CHY,
 FS_CHV, FS_CHACC, FS_SH, FS_SV, FS_TREC0) = range(28)
NFS = 28
# int state ist[...]
(IS_K, IS_NS, IS_KF, IS_PEND, IS_SJ, IS_DEPK, IS_EVENTS, IS_NCOLL, IS_NIMP, IS_NSAMP, IS_NCYC, IS_NEP,
 IS_EPOPEN, IS_EPNIMP, IS_BURSTN, IS_NLOG, IS_EPLOST, IS_CHKT, IS_KREC0, IS_NCOLL_ALL, IS_NIMP_ALL,
 IS_ITER, IS_NDIRTY, IS_SEQCOLLAPSE) = range(24)
NIS = 24

SAMPLE_COLS = 8  # time since the recording began, COM height, COM velocity, T (local), T_com, ½⟨v²⟩, mean gap, its CV
RANK_COLS = 5  # local-T sum, height sum, grains, line-density sum, samples with a finite line density
LOCAL_BINS = 10  # equal-count bins of the local mean (dynsys.layer.observables.DEFAULT_LOCAL_BINS)
CYCLE_COLS = 7  # momentum, impulse, work, dissipation grains, dissipation plate, strobe height, velocity
EPISODE_COLS = 7  # start, end, phase, momentum, work, impacts, COM velocity before
LOG_COLS = 4  # cycle, phase, grain, landing relative velocity


def layout(n_grains: int) -> tuple[int, int, int, int, int]:
    """(tree leaves M, FLOOR, DEPART, SAMPLE, CYCLE slot indices) for N grains."""
    m = 1
    while m < n_grains + 4:
        m *= 2
    return m, n_grains, n_grains + 1, n_grains + 2, n_grains + 3


# -----------------------------------------------------------------------------
# the tournament tree: tw[p] is the leaf of smallest key below node p (root 1)
# -----------------------------------------------------------------------------


def _mark(slot, key, ist, dirty, nkey, n):
    """Ask the loop to re-predict ``slot`` before the next event (pairs: ``key`` ignored, the
    collision time is computed there; FLOOR, DEPART, SAMPLE, CYCLE: ``key`` is the new time)."""
    k = ist[IS_NDIRTY]
    dirty[k] = slot
    ist[IS_NDIRTY] = k + 1
    if slot >= n:
        nkey[slot - n] = key


def _mark_pair(i, ip, ist, dirty, nkey):
    """Mark the pair slot of neighbours (i, i+1) (periodic: wrapped; else only 0 <= i < N-1)."""
    n = ip[IP_N]
    if ip[IP_MODE] == NONE:
        if n > 1:
            _mark(i % n, 0.0, ist, dirty, nkey, n)
    elif 0 <= i < n - 1:
        _mark(i, 0.0, ist, dirty, nkey, n)


def _tree_build(tk, tw, m):
    for i in range(m):
        tw[m + i] = i
    for p in range(m - 1, 0, -1):
        a = tw[2 * p]
        b = tw[2 * p + 1]
        tw[p] = a if tk[a] <= tk[b] else b


# -----------------------------------------------------------------------------
# grains
# -----------------------------------------------------------------------------


def _at(i, t, Y, V, TT, g):
    """(y, v) of a free grain at time t (its parabola from its last event)."""
    dt = t - TT[i]
    return Y[i] + (V[i] - 0.5 * g * dt) * dt, V[i] - g * dt


def _plate(t, fp, mode):
    """(position, velocity) of the floor at t: Γ sin t, Γ cos t (a plate at rest or none: 0, 0)."""
    if mode == SINE:
        gam = fp[FP_GAMMA]
        return gam * math.sin(t), gam * math.cos(t)
    return 0.0, 0.0


def _state(i, t, fp, ip, ist, Y, V, TT):
    """(y, v) of grain i at t, stuck or free (a grain in an accepted chatter rides with the floor)."""
    ns = ist[IS_NS]
    if i < ns or (i == ns and ist[IS_PEND] == 1):
        return _plate(t, fp, ip[IP_MODE])
    return _at(i, t, Y, V, TT, fp[FP_G])


# -----------------------------------------------------------------------------
# the floor: landing of the lowest free grain
# -----------------------------------------------------------------------------


def _rest_landing(h0, w0):
    """Landing on a plate at rest at 0 with gravity: (s, w⁻) from gap h0 >= 0, relative velocity w0."""
    if h0 <= 0.0 and w0 <= 0.0:
        return 0.0, w0
    disc = math.sqrt(w0 * w0 + 2.0 * h0)
    if w0 >= 0.0:
        return w0 + disc, -disc
    return 2.0 * h0 / (disc - w0), -disc


def _floor_global(tt, kf, k):
    """Own-frame time tt of cycle kf as a time of the global frame of cycle k."""
    dk = kf - k
    return (tt + dk * _C1) + dk * _C2


def _floor_solve(fp, ip, fs, ist, dirty, nkey):
    """Landing of the lowest free grain from its origin (KF, τ0, h0, w0); schedules FLOOR. False: none found."""
    n = ip[IP_N]
    if ist[IS_NS] >= n:
        _mark(n, INF, ist, dirty, nkey, n)
        return True
    tau0, h0, w0 = fs[FS_TAU0], fs[FS_H0], fs[FS_W0]
    if ip[IP_MODE] == SINE:
        code, s, w, _grazing = land_core(fp[FP_GAMMA], tau0, h0, w0, fp[FP_TAU_S])
        if code == NO_LANDING:
            return False
    else:
        s, w = _rest_landing(h0, w0)
    fs[FS_FLS] = s
    fs[FS_FLW] = w
    t = _floor_global(tau0 + s, ist[IS_KF], ist[IS_K])
    _mark(n, t if t > fs[FS_NOW] else fs[FS_NOW], ist, dirty, nkey, n)
    return True


def _floor_from_state(fp, ip, fs, ist, Y, V, TT, dirty, nkey):
    """The lowest free grain's flight origin from its present state (after anything disturbed it)."""
    now = fs[FS_NOW]
    kf = ist[IS_NS]
    if kf >= ip[IP_N]:
        return _floor_solve(fp, ip, fs, ist, dirty, nkey)
    y, v = _at(kf, now, Y, V, TT, fp[FP_G])
    yp, up = _plate(now, fp, ip[IP_MODE])
    h0 = y - yp
    if h0 < 0.0:
        h0 = 0.0  # a rounding-level overlap is contact
    ist[IS_KF] = ist[IS_K]
    fs[FS_TAU0] = now
    fs[FS_H0] = h0
    fs[FS_W0] = v - up
    return _floor_solve(fp, ip, fs, ist, dirty, nkey)


def _safe_jump(kf, now, w_plus, ph, upper, fp, ip, ist, Y, V, TT):
    """Can grain kf+1 reach the chattering grain kf before the chatter ends (T_hi)?  True if not.

    The chatter stays below the first hop's apex H = w⁺²/(2|a_hi|) (rebounds shrink);
    grain kf+1 is safe if the floor's gap to it stays above H for the whole bound T_hi.
    """
    j = kf + 1
    if j >= ip[IP_N]:
        return True
    mode = ip[IP_MODE]
    if mode == SINE:
        _a_lo, a_hi = acceleration_range(ph, upper, fp[FP_GAMMA])
    else:
        a_hi = -1.0
    if not a_hi < 0.0:
        return False
    apex = w_plus * w_plus / (-2.0 * a_hi)
    y, v = _at(j, now, Y, V, TT, fp[FP_G])
    yp, up = _plate(now, fp, mode)
    h = y - yp - apex
    if not h > 0.0:
        return False
    if mode == SINE:
        code, s, _w, _grazing = land_core(fp[FP_GAMMA], now, h, v - up, fp[FP_TAU_S])
        if code == NO_LANDING:
            return False
    else:
        s, _w = _rest_landing(h, v - up)
    return s > upper


# -----------------------------------------------------------------------------
# accounting: riding grains, plate collisions of the layer, samples
# -----------------------------------------------------------------------------


def _recording(ip, ist):
    return ist[IS_K] >= ip[IP_TRANS]


def _abs_time(t, ist, fs):
    """Time t of the global frame counted from the start of the recording, rad."""
    return (ist[IS_K] - ist[IS_KREC0]) * TWO_PI + t - fs[FS_TREC0]


def _com_velocity(t, fp, ip, ist, Y, V, TT):
    n = ip[IP_N]
    acc = 0.0
    for i in range(n):
        acc += _state(i, t, fp, ip, ist, Y, V, TT)[1]
    return acc / n


def _contact(t, impulse, work, phase, fp, ip, fs, ist, Y, V, TT, eps):
    """A contact of the floor at t: it joins the open plate collision of the layer or opens one."""
    if not _recording(ip, ist):
        return
    ta = _abs_time(t, ist, fs)
    if ist[IS_EPOPEN] == 1 and ist[IS_NS] == 0 and ta - fs[FS_EPLAST] > fp[FP_GAP]:
        _close_episode(fs, ist, eps, ip)
    if ist[IS_EPOPEN] == 0:
        ist[IS_EPOPEN] = 1
        ist[IS_EPNIMP] = 0
        fs[FS_EPSTART] = ta
        fs[FS_EPMOM] = 0.0
        fs[FS_EPWORK] = 0.0
        fs[FS_EPC] = 0.0
        fs[FS_EPS] = 0.0
        fs[FS_EPVB] = _com_velocity(t, fp, ip, ist, Y, V, TT)
    fs[FS_EPMOM] += impulse
    fs[FS_EPWORK] += work
    fs[FS_EPC] += impulse * math.cos(phase)
    fs[FS_EPS] += impulse * math.sin(phase)
    ist[IS_EPNIMP] += 1
    fs[FS_EPLAST] = ta


def _close_episode(fs, ist, eps, ip):
    """Write the open plate collision of the layer (if there is room; else count it as lost)."""
    ist[IS_EPOPEN] = 0
    k = ist[IS_NEP]
    if k >= ip[IP_EPCAP]:
        ist[IS_EPLOST] += 1
        return
    ph = math.atan2(fs[FS_EPS], fs[FS_EPC])
    if ph < 0.0:
        ph += TWO_PI
    eps[k, 0] = fs[FS_EPSTART]
    eps[k, 1] = fs[FS_EPLAST]
    eps[k, 2] = ph
    eps[k, 3] = fs[FS_EPMOM]
    eps[k, 4] = fs[FS_EPWORK]
    eps[k, 5] = ist[IS_EPNIMP]
    eps[k, 6] = fs[FS_EPVB]
    ist[IS_NEP] = k + 1


def _ride(t, fp, ip, fs, ist):
    """Momentum and work the plate gives the stuck stack from the last account to t (closed form).

    The force on n riding grains is n(1 - Γ sin τ) per unit mass (units g): impulse
    n[(t - t₀) + Γ(cos t - cos t₀)], work n[Γ(sin t - sin t₀) - Γ²(sin²t - sin²t₀)/2].
    """
    t0 = fs[FS_RIDE]
    fs[FS_RIDE] = t
    ns = ist[IS_NS]
    if ns == 0 or not t > t0:
        return
    g = fp[FP_G]
    if ip[IP_MODE] == SINE:
        gam = fp[FP_GAMMA]
        s0, s1 = math.sin(t0), math.sin(t)
        imp = ns * (g * (t - t0) + gam * (math.cos(t) - math.cos(t0)))
        work = ns * (g * gam * (s1 - s0) - 0.5 * gam * gam * (s1 * s1 - s0 * s0))
    else:
        imp = ns * g * (t - t0)
        work = 0.0
    fs[FS_CRIDE] += imp
    fs[FS_CWORK] += work
    if ist[IS_EPOPEN] == 1 and _recording(ip, ist):
        fs[FS_EPMOM] += imp
        fs[FS_EPWORK] += work
        fs[FS_EPLAST] = _abs_time(t, ist, fs)


def _sample(j, fp, ip, fs, ist, Y, V, TT, samples, phase_acc, rank_acc, scratch, vdist):
    """Measure the layer at the present time (sample j of the cycle): COM, the local and global
    temperatures (:mod:`dynsys.layer.observables`), mean gap, the profiles and the velocity distribution."""
    now = fs[FS_NOW]
    n = ip[IP_N]
    d = fp[FP_D]
    mode = ip[IP_MODE]
    yp, _up = _plate(now, fp, mode)
    sx = 0.0
    sv = 0.0
    sv2 = 0.0
    y_lo = 0.0
    y_prev = 0.0
    sg2 = 0.0
    rb = ip[IP_RB]
    vs = scratch[0]
    xs = scratch[1]
    res = scratch[2]
    ms = scratch[3]
    for i in range(n):
        y, v = _state(i, now, fp, ip, ist, Y, V, TT)
        vs[i] = v
        x = y + d * (0.5 + i)
        xs[i] = x
        sx += x
        sv += v
        sv2 += v * v
        rank_acc[(i * rb) // n, 1] += x - yp
        if i == 0:
            y_lo = y
        else:
            sg2 += (y - y_prev) * (y - y_prev)
        y_prev = y
    n_gaps = n - 1
    span_y = y_prev - y_lo
    if mode == NONE:  # the gap across the periodic boundary closes the ring
        last = fp[FP_L] - span_y
        sg2 += last * last
        span_y = fp[FP_L]
        n_gaps = n
    com_h = sx / n
    com_v = sv / n
    tcom = 0.0
    for i in range(n):
        dv = vs[i] - com_v
        tcom += 0.5 * dv * dv
    # the local temperature: equal-count bins of the grains (ordered by height), a line in each
    nb = local_bins(n, LOCAL_BINS)
    linear = n >= 8
    tsum = 0.0
    for b in range(nb):
        lo = (b * n) // nb
        hi = ((b + 1) * n) // nb
        e, _sm, p = fit_bin(xs, vs, ms, lo, hi, res, linear)
        tsum += e
        accumulate_distribution(res, ms, lo, hi, e, vdist[:HIST_BINS], vdist[HIST_BINS:])
        k = hi - lo
        f = k / (k - p) if linear and k > p else 1.0
        for i in range(lo, hi):
            rank_acc[(i * rb) // n, 0] += 0.5 * res[i] * res[i] * f
    for r in range(rb):
        lo = (r * n) // rb
        hi = ((r + 1) * n) // rb
        rank_acc[r, 2] += hi - lo
        if hi - lo >= 2 and xs[hi - 1] > xs[lo]:
            rank_acc[r, 3] += (hi - lo - 1) / (xs[hi - 1] - xs[lo])
            rank_acc[r, 4] += 1.0
    temp = tsum / n
    phase_acc[j, 0] += temp
    phase_acc[j, 1] += 1.0
    k = ist[IS_NSAMP]
    if k < ip[IP_SCAP]:
        samples[k, 0] = _abs_time(now, ist, fs)
        samples[k, 1] = com_h
        samples[k, 2] = com_v
        samples[k, 3] = temp
        samples[k, 4] = tcom / n
        samples[k, 5] = 0.5 * sv2 / n
        if n_gaps > 0:
            mean_gap = span_y / n_gaps
            samples[k, 6] = mean_gap
            var = sg2 / n_gaps - mean_gap * mean_gap
            samples[k, 7] = math.sqrt(var if var > 0.0 else 0.0) / mean_gap if mean_gap > 0.0 else math.nan
        else:
            samples[k, 6] = math.nan
            samples[k, 7] = math.nan
        ist[IS_NSAMP] = k + 1
    if j == 0:
        fs[FS_SH] = com_h
        fs[FS_SV] = com_v


# -----------------------------------------------------------------------------
# the events other than pair collisions (those run inline in advance())
# -----------------------------------------------------------------------------


def _schedule_departure(fp, ip, ist, dirty, nkey, kt):
    """The stuck stack leaves at the next take-off instant: cycle KF + kt, phase τ_s (SINE only)."""
    if ip[IP_MODE] != SINE:
        return
    ist[IS_DEPK] = ist[IS_KF] + kt
    _mark(ip[IP_N] + 1, _floor_global(fp[FP_TAU_S], ist[IS_DEPK], ist[IS_K]), ist, dirty, nkey, ip[IP_N])


def _stick(fp, ip, fs, ist, Y, V, TT, dirty, nkey, ph):
    """The lowest free grain joins the stuck stack now (its floor phase ph, own frame)."""
    now = fs[FS_NOW]
    _ride(now, fp, ip, fs, ist)
    ist[IS_NS] += 1
    if ist[IS_NS] == 1 and ip[IP_MODE] == SINE:
        kt, _ts = next_takeoff_split(ph, fp[FP_GAMMA], fp[FP_TAU_S])
        _schedule_departure(fp, ip, ist, dirty, nkey, kt)
    _mark_pair(ist[IS_NS] - 1, ip, ist, dirty, nkey)
    return _floor_from_state(fp, ip, fs, ist, Y, V, TT, dirty, nkey)


def _log(ist, ip, log, cycle, ph, grain, w):
    k = ist[IS_NLOG]
    if k < ip[IP_LOGCAP]:
        log[k, 0] = cycle
        log[k, 1] = ph
        log[k, 2] = grain
        log[k, 3] = w
        ist[IS_NLOG] = k + 1


def _accumulate(fp, ip, fs, ist, Y, V, TT, LAST, dirty, nkey, eps):
    """The end of an accepted chatter: the grain is at rest on the floor and joins the stack."""
    now = fs[FS_NOW]
    kf = ist[IS_NS]
    g = fp[FP_G]
    ist[IS_PEND] = 0
    ya, ua = _plate(now, fp, ip[IP_MODE])
    imp = (ua - fs[FS_CHV]) + g * (now - fs[FS_CHT])
    diss = 0.5 * fs[FS_CHW] * fs[FS_CHW]  # the hop energy (exact for a constant field, docs/layer.md)
    work = (0.5 * ua * ua + g * ya) - (0.5 * fs[FS_CHV] * fs[FS_CHV] + g * fs[FS_CHY]) + diss
    fs[FS_CIMP] += imp
    fs[FS_CWORK] += work
    fs[FS_CDP] += diss
    _contact(now, imp, work, now, fp, ip, fs, ist, Y, V, TT, eps)
    Y[kf] = ya
    V[kf] = ua
    TT[kf] = now
    LAST[kf] = now
    _ride(now, fp, ip, fs, ist)
    ist[IS_NS] += 1
    if ist[IS_NS] == 1:
        _schedule_departure(fp, ip, ist, dirty, nkey, ist[IS_CHKT])
    _mark_pair(kf, ip, ist, dirty, nkey)
    return _floor_from_state(fp, ip, fs, ist, Y, V, TT, dirty, nkey)


def _rebound(fp, ip, fs, ist, Y, V, TT, dirty, nkey, kf, ph, w_plus, r, yp, up, inside, allow_jump):
    """Grain kf leaves the floor now with relative velocity w⁺ > 0 (its own frame: cycle KF, phase ph):
    the chatter rule's jump where it is allowed and safe, else a hop to its next landing."""
    now = fs[FS_NOW]
    n = ip[IP_N]
    mode = ip[IP_MODE]
    gam = fp[FP_GAMMA]
    tau_s = fp[FP_TAU_S]
    if allow_jump and not inside and r < 1.0:
        if mode == SINE:
            kt, ts = next_takeoff_split(ph, gam, tau_s)
            ok, t_acc, _err, _lo, upper = chatter_bound(ph, w_plus, gam, r, fp[FP_CTOL])
            jump = ok and ph + t_acc < kt * TWO_PI + ts
        else:
            kt = 0
            t_acc = accumulation_time(w_plus, -1.0, r)  # a constant field: (C1) is exact
            upper = t_acc
            jump = True
        if jump and _safe_jump(kf, now, w_plus, ph, upper, fp, ip, ist, Y, V, TT):
            ist[IS_PEND] = 1
            ist[IS_CHKT] = kt
            fs[FS_CHW] = w_plus
            fs[FS_CHT] = now
            fs[FS_CHY] = yp
            fs[FS_CHV] = up + w_plus
            fs[FS_CHACC] = ph + t_acc
            t = _floor_global(ph + t_acc, ist[IS_KF], ist[IS_K])
            _mark(n, t if t > now else now, ist, dirty, nkey, n)
            return True
    fs[FS_TAU0] = ph
    fs[FS_H0] = 0.0
    fs[FS_W0] = w_plus
    return _floor_solve(fp, ip, fs, ist, dirty, nkey)


def _floor_event(fp, ip, fs, ist, Y, V, TT, LAST, dirty, nkey, eps, log, scratch):
    """The lowest free grain meets the floor now (or its accepted chatter accumulates)."""
    if ist[IS_PEND] == 1:
        return _accumulate(fp, ip, fs, ist, Y, V, TT, LAST, dirty, nkey, eps)
    now = fs[FS_NOW]
    mode = ip[IP_MODE]
    kf = ist[IS_NS]
    tt = fs[FS_TAU0] + fs[FS_FLS]  # the impact time in the grain's own frame (the kernel's t_dep + s)
    k, ph = reduce_phase(tt)
    ist[IS_KF] += k
    w_minus = fs[FS_FLW]
    yp, up = _plate(ph, fp, mode)
    gam = fp[FP_GAMMA]
    tau_s = fp[FP_TAU_S]
    r = fp[FP_R]
    if kf > 0 and r > 0.0 and fp[FP_E] < 1.0 and w_minus < 0.0:
        # a landing on the stuck stack: w⁺ = −r w⁻ holds only when the whole cascade is elastic (TC:
        # the landing grain or the stack's top had a contact within t_c); else resolve the sequence
        tc = fp[FP_TC]
        if not (now - LAST[kf] < tc or now - LAST[kf - 1] < tc):
            return _stack_sequence(fp, ip, fs, ist, Y, V, TT, LAST, dirty, nkey, eps, log, scratch, ph, w_minus, yp,
                                   up)
    w_plus = -r * w_minus
    inside = mode == SINE and departs_immediately(ph, gam, tau_s)
    if w_plus > 0.0 and not inside:
        # TC at the floor: a rebound whose hop (2w⁺/|a|) is shorter than the contact duration
        # is no rebound: the grain stays in contact (resting contact, the TC model's static limit)
        a = excess_acceleration(ph, gam, tau_s) if mode == SINE else -1.0
        if 2.0 * w_plus <= -a * fp[FP_TC]:
            w_plus = 0.0
            r = 0.0
    imp = w_plus - w_minus
    work = imp * up
    fs[FS_CIMP] += imp
    fs[FS_CWORK] += work
    fs[FS_CDP] += 0.5 * (1.0 - r * r) * w_minus * w_minus
    ist[IS_NIMP_ALL] += 1
    if _recording(ip, ist):
        ist[IS_NIMP] += 1
    _log(ist, ip, log, ist[IS_KF], ph, kf, w_minus)
    _contact(now, imp, work, ph, fp, ip, fs, ist, Y, V, TT, eps)
    Y[kf] = yp
    TT[kf] = now
    LAST[kf] = now  # a contact (TC counts the plate too)
    V[kf] = up + w_plus
    _mark_pair(kf, ip, ist, dirty, nkey)
    if w_plus > 0.0:
        return _rebound(fp, ip, fs, ist, Y, V, TT, dirty, nkey, kf, ph, w_plus, r, yp, up, inside, True)
    if mode == SINE and departs_immediately(tt, gam, tau_s):
        fs[FS_TAU0] = ph
        fs[FS_H0] = 0.0
        fs[FS_W0] = 0.0
        return _floor_solve(fp, ip, fs, ist, dirty, nkey)
    return _stick(fp, ip, fs, ist, Y, V, TT, dirty, nkey, ph)


def _stack_sequence(fp, ip, fs, ist, Y, V, TT, LAST, dirty, nkey, eps, log, scratch, ph, w_minus, yp, up):
    """Grain ns lands on the stuck stack of grains 0..ns−1 (all in contact, at the plate's velocity):
    the collision sequence it starts, resolved collision by collision (docs/layer.md).

    Velocities relative to the plate u (the stack 0, the landing grain w⁻ < 0); the contacts
    are resolved in sweeps, down from the landing grain to the plate and back up, each contact
    that approaches (by more than 1e-15 |w⁻|) taking one binary collision (restitution e, or 1
    under TC when either grain had a contact within t_c: every grain this cascade has touched),
    the plate its restitution r, until none approaches.  The grains left at rest on the plate
    (|u| <= 1e-12 |w⁻|, the limit of the Zeno sequences a bottom cascade can make) form the new
    stack; the lowest one that moves leaves the floor like a rebound.  More collisions than
    ``collapse_events`` is inelastic collapse (the run says so).
    """
    now = fs[FS_NOW]
    n = ip[IP_N]
    ns = ist[IS_NS]
    e = fp[FP_E]
    r = fp[FP_R]
    tc = fp[FP_TC]
    u = scratch[2]
    touched = scratch[1]
    for i in range(ns):
        u[i] = 0.0
        touched[i] = 1.0 if now - LAST[i] < tc else 0.0
    u[ns] = w_minus
    touched[ns] = 1.0 if now - LAST[ns] < tc else 0.0
    tol = 1e-15 * -w_minus
    imp = 0.0
    dissp = 0.0
    dissg = 0.0
    ncol = 0
    nimp = 0
    limit = ip[IP_COLLAPSE]
    changed = True
    while changed:  # bounded: more than `limit` collisions end the run (collapse)
        changed = False
        for i in range(ns - 1, -1, -1):  # down, from the landing grain to the plate
            rel = u[i] - u[i + 1]
            if rel > tol:
                ee = 1.0 if tc > 0.0 and (touched[i] > 0.0 or touched[i + 1] > 0.0) else e
                dv = 0.5 * (1.0 + ee) * rel
                u[i] -= dv
                u[i + 1] += dv
                dissg += 0.25 * (1.0 - ee * ee) * rel * rel
                touched[i] = 1.0
                touched[i + 1] = 1.0
                ncol += 1
                changed = True
        if u[0] < -tol:
            w0 = u[0]
            u[0] = -r * w0
            imp += u[0] - w0
            dissp += 0.5 * (1.0 - r * r) * w0 * w0
            touched[0] = 1.0
            nimp += 1
            changed = True
        for i in range(ns):  # and back up
            rel = u[i] - u[i + 1]
            if rel > tol:
                ee = 1.0 if tc > 0.0 and (touched[i] > 0.0 or touched[i + 1] > 0.0) else e
                dv = 0.5 * (1.0 + ee) * rel
                u[i] -= dv
                u[i + 1] += dv
                dissg += 0.25 * (1.0 - ee * ee) * rel * rel
                touched[i] = 1.0
                touched[i + 1] = 1.0
                ncol += 1
                changed = True
        if ncol + nimp > limit:
            ist[IS_SEQCOLLAPSE] = 1
            return False
    _ride(now, fp, ip, fs, ist)  # the riding force up to now, on the old stack
    cut = 1e-12 * -w_minus
    ns_new = 0
    while ns_new <= ns and u[ns_new] <= cut:  # bounded by ns + 1
        u[ns_new] = 0.0
        ns_new += 1
    for i in range(ns + 1):
        Y[i] = yp
        V[i] = up + u[i]
        TT[i] = now
        if touched[i] > 0.0:
            LAST[i] = now
    # the incoming grain's landing, and the plate's impulse and work in the cascade
    fs[FS_CIMP] += imp
    fs[FS_CWORK] += imp * up
    fs[FS_CDP] += dissp
    fs[FS_CDG] += dissg
    ist[IS_NIMP_ALL] += nimp
    ist[IS_NCOLL_ALL] += ncol
    if _recording(ip, ist):
        ist[IS_NIMP] += nimp
        ist[IS_NCOLL] += ncol
    ist[IS_BURSTN] += ncol + nimp
    _log(ist, ip, log, ist[IS_KF], ph, ns, w_minus)
    if nimp > 0:
        _contact(now, imp, imp * up, ph, fp, ip, fs, ist, Y, V, TT, eps)
    ist[IS_NS] = ns_new
    for i in range(ns_new - 1 if ns_new > 0 else 0, ns + 1):
        _mark_pair(i, ip, ist, dirty, nkey)
    if ns_new == 0:
        _mark(n + 1, INF, ist, dirty, nkey, n)  # the stack dissolved: no departure
    if ns_new > ns:
        return _floor_from_state(fp, ip, fs, ist, Y, V, TT, dirty, nkey)  # the landing grain joined the stack
    kf = ns_new
    w_plus = u[kf]
    mode = ip[IP_MODE]
    a = excess_acceleration(ph, fp[FP_GAMMA], fp[FP_TAU_S]) if mode == SINE else -1.0
    if 2.0 * w_plus <= -a * tc:
        # TC at the floor: a hop shorter than the contact duration is no hop; the grain stays
        # in contact (its kinetic energy relative to the floor is lost there)
        fs[FS_CIMP] -= w_plus
        fs[FS_CWORK] -= w_plus * up
        fs[FS_CDP] += 0.5 * w_plus * w_plus
        V[kf] = up
        ist[IS_NS] = kf + 1
        if kf == 0:
            kt, _ts = next_takeoff_split(ph, fp[FP_GAMMA], fp[FP_TAU_S])
            _schedule_departure(fp, ip, ist, dirty, nkey, kt)
        _mark_pair(kf, ip, ist, dirty, nkey)
        return _floor_from_state(fp, ip, fs, ist, Y, V, TT, dirty, nkey)
    # the chatter jump only off the plate itself (off a stack the rebounds are not the plate's r)
    return _rebound(fp, ip, fs, ist, Y, V, TT, dirty, nkey, kf, ph, w_plus, r, yp, up, False, kf == 0)


def _depart(fp, ip, fs, ist, Y, V, TT, dirty, nkey):
    """The stuck stack leaves the plate at τ_s as one block (zero relative velocities)."""
    now = fs[FS_NOW]
    _ride(now, fp, ip, fs, ist)
    gam = fp[FP_GAMMA]
    ts = fp[FP_TAU_S]
    yp = gam * math.sin(ts)
    up = gam * math.cos(ts)
    ns = ist[IS_NS]
    for i in range(ns):
        Y[i] = yp
        V[i] = up
        TT[i] = now
    ist[IS_NS] = 0
    ist[IS_KF] = ist[IS_DEPK]
    fs[FS_TAU0] = ts
    fs[FS_H0] = 0.0
    fs[FS_W0] = 0.0
    n = ip[IP_N]
    _mark(n + 1, INF, ist, dirty, nkey, n)
    _mark_pair(ns - 1, ip, ist, dirty, nkey)
    return _floor_solve(fp, ip, fs, ist, dirty, nkey)


def _end_cycle(fp, ip, fs, ist, TT, LAST, tk, tw, cyc, dirty, nkey):
    """The cycle boundary: close the cycle's accounts, shift the frame by 2π, sample phase 0 next."""
    now = fs[FS_NOW]
    _ride(now, fp, ip, fs, ist)
    if _recording(ip, ist):
        k = ist[IS_NCYC]
        if k < ip[IP_CCAP]:
            cyc[k, 0] = fs[FS_CIMP] + fs[FS_CRIDE]
            cyc[k, 1] = fs[FS_CIMP]
            cyc[k, 2] = fs[FS_CWORK]
            cyc[k, 3] = fs[FS_CDG]
            cyc[k, 4] = fs[FS_CDP]
            cyc[k, 5] = fs[FS_SH]
            cyc[k, 6] = fs[FS_SV]
            ist[IS_NCYC] = k + 1
    for q in (FS_CIMP, FS_CRIDE, FS_CWORK, FS_CDG, FS_CDP):
        fs[q] = 0.0
    # every stored time moves back by 2π (Cody-Waite: as dynsys.model.hybrid.reduce_phase)
    n = ip[IP_N]
    m = ip[IP_M]
    for i in range(n):
        TT[i] = (TT[i] - _C1) - _C2
        if LAST[i] > -INF:
            LAST[i] = (LAST[i] - _C1) - _C2
    for i in range(m):
        if tk[i] < INF:
            tk[i] = (tk[i] - _C1) - _C2
    for q in (FS_NOW, FS_BURST, FS_RIDE, FS_CHT):
        fs[q] = (fs[q] - _C1) - _C2
    ist[IS_K] += 1
    if ist[IS_K] == ip[IP_TRANS] and ip[IP_TRANS] > 0:
        ist[IS_KREC0] = ist[IS_K]
        fs[FS_TREC0] = 0.0
    ist[IS_SJ] = 0
    _mark(n + 3, TWO_PI, ist, dirty, nkey, n)
    _mark(n + 2, fs[FS_NOW] if fs[FS_NOW] > 0.0 else 0.0, ist, dirty, nkey, n)


# -----------------------------------------------------------------------------
# the loop
# -----------------------------------------------------------------------------


def advance(fp, ip, fs, ist, Y, V, TT, LAST, tk, tw, dirty, nkey, samples, cyc, eps, phase_acc, rank_acc, log,
            scratch, vdist, max_events):
    """Process up to ``max_events`` events; returns ``DONE``, ``CHUNK``, ``COLLAPSE`` or
    ``NO_FLOOR_LANDING`` (the module docstring has the layout).

    Each pass first re-predicts the slots the last event touched (``dirty``): the one
    place where collision times are computed and the event tree is repaired.  The
    binary collision itself is written out here too (it is the hot path: a call of a
    compiled helper with many arrays costs more than the collision).
    """
    n = ip[IP_N]
    m = ip[IP_M]
    mode = ip[IP_MODE]
    floor = n
    depart = n + 1
    sample = n + 2
    span = fp[FP_SPAN]
    limit = ip[IP_COLLAPSE]
    g = fp[FP_G]
    e = fp[FP_E]
    tc = fp[FP_TC]
    length = fp[FP_L]
    periodic = mode == NONE
    half_loss = 0.25 * (1.0 - e * e)
    kick = 0.5 * (1.0 + e)
    for _ in range(max_events):  # bounded: the caller's chunk of events
        now = fs[FS_NOW]
        # -- re-predict what the last event touched, and repair the tree ------------------
        for q in range(ist[IS_NDIRTY]):
            slot = dirty[q]
            if slot < floor:
                # neighbours (slot, slot+1): gravity cancels, the gap closes linearly
                key = INF
                ns = ist[IS_NS]
                if slot > ns or (slot == ns and ist[IS_PEND] == 0):
                    j = slot + 1
                    if j == n:
                        j = 0
                    dti = now - TT[slot]
                    dtj = now - TT[j]
                    vi = V[slot] - g * dti
                    vj = V[j] - g * dtj
                    closing = vi - vj
                    if closing > 0.0:
                        gap = (Y[j] + (V[j] - 0.5 * g * dtj) * dtj) - (Y[slot] + (V[slot] - 0.5 * g * dti) * dti)
                        if j == 0:
                            gap += length
                        key = now if gap <= 0.0 else now + gap / closing
            else:
                key = nkey[slot - floor]
            if key != tk[slot]:
                tk[slot] = key
                p = (m + slot) >> 1
                while p >= 1:
                    a = tw[2 * p]
                    b = tw[2 * p + 1]
                    w = a if tk[a] <= tk[b] else b
                    if tw[p] == w and w != slot:
                        break  # this subtree's minimum is unchanged, so are its ancestors'
                    tw[p] = w
                    p >>= 1
        ist[IS_NDIRTY] = 0
        # -- the next event -------------------------------------------------------------------
        ist[IS_ITER] += 1
        slot = tw[1]
        t = tk[slot]
        if t < now:
            t = now
        fs[FS_NOW] = t
        if slot <= floor:
            ist[IS_EVENTS] += 1
            if t - fs[FS_BURST] > span:
                fs[FS_BURST] = t
                ist[IS_BURSTN] = 0
            ist[IS_BURSTN] += 1
            if ist[IS_BURSTN] > limit:
                return COLLAPSE
        if slot < floor:
            # binary collision of neighbours (i, j); TC: elastic if either had a contact within t_c
            i = slot
            j = i + 1
            if j == n:
                j = 0
            dti = t - TT[i]
            dtj = t - TT[j]
            yi = Y[i] + (V[i] - 0.5 * g * dti) * dti
            yj = Y[j] + (V[j] - 0.5 * g * dtj) * dtj
            vi = V[i] - g * dti
            vj = V[j] - g * dtj
            if j > i and yj < yi:
                yi = 0.5 * (yi + yj)  # a rounding-level overlap: put them in contact
                yj = yi
            Y[i] = yi
            Y[j] = yj
            TT[i] = t
            TT[j] = t
            if e == 1.0 or t - LAST[i] < tc or t - LAST[j] < tc:
                V[i] = vj  # elastic, equal masses: the velocities are exchanged, exactly
                V[j] = vi
            else:
                rel = vi - vj
                dv = kick * rel
                V[i] = vi - dv
                V[j] = vj + dv
                fs[FS_CDG] += half_loss * rel * rel
            LAST[i] = t
            LAST[j] = t
            ist[IS_NCOLL_ALL] += 1
            if ist[IS_K] >= ip[IP_TRANS]:
                ist[IS_NCOLL] += 1
            nd = ist[IS_NDIRTY]
            if periodic:
                dirty[nd] = (i + n - 1) % n
                dirty[nd + 1] = i
                dirty[nd + 2] = j
                ist[IS_NDIRTY] = nd + 3
            else:
                if i > 0:
                    dirty[nd] = i - 1
                    nd += 1
                dirty[nd] = i
                nd += 1
                if j < n - 1:
                    dirty[nd] = j
                    nd += 1
                ist[IS_NDIRTY] = nd
                if i == ist[IS_NS]:
                    if not _floor_from_state(fp, ip, fs, ist, Y, V, TT, dirty, nkey):
                        return NO_FLOOR_LANDING
        elif slot == floor:
            if not _floor_event(fp, ip, fs, ist, Y, V, TT, LAST, dirty, nkey, eps, log, scratch):
                if ist[IS_SEQCOLLAPSE] == 1:
                    return COLLAPSE
                return NO_FLOOR_LANDING
        elif slot == depart:
            if not _depart(fp, ip, fs, ist, Y, V, TT, dirty, nkey):
                return NO_FLOOR_LANDING
        elif slot == sample:
            j = ist[IS_SJ]
            if _recording(ip, ist):
                _sample(j, fp, ip, fs, ist, Y, V, TT, samples, phase_acc, rank_acc, scratch, vdist)
            j += 1
            ist[IS_SJ] = j
            _mark(sample, TWO_PI * j / ip[IP_S] if j < ip[IP_S] else INF, ist, dirty, nkey, n)
        else:
            _end_cycle(fp, ip, fs, ist, TT, LAST, tk, tw, cyc, dirty, nkey)
            if ist[IS_K] >= ip[IP_END]:
                return DONE
    return CHUNK


def start(fp, ip, fs, ist, Y, V, TT, LAST, tk, tw, dirty, nkey, on_floor, phase0):
    """Initial events from positions ``Y`` and velocities ``V`` at phase ``phase0`` (cycle 0).

    ``on_floor[i]`` marks the bottom grains that start at rest on the floor (in
    contact, with its velocity); they stick unless the plate is in its take-off
    window.  Every slot is marked for :func:`advance` to predict.  Returns False if
    the first landing solve failed.
    """
    n = ip[IP_N]
    m = ip[IP_M]
    mode = ip[IP_MODE]
    fs[FS_NOW] = phase0
    fs[FS_RIDE] = phase0
    fs[FS_BURST] = phase0
    fs[FS_TREC0] = phase0 if ip[IP_TRANS] == 0 else 0.0
    for i in range(n):
        TT[i] = phase0
        LAST[i] = -INF
    for i in range(m):
        tk[i] = INF
    _tree_build(tk, tw, m)
    ns = 0
    if mode != NONE:
        stays = mode == REST or not departs_immediately(phase0, fp[FP_GAMMA], fp[FP_TAU_S])
        while ns < n and on_floor[ns] and stays:
            ns += 1
    ist[IS_NS] = ns
    ist[IS_KF] = 0
    ist[IS_NDIRTY] = 0
    if ns > 0 and mode == SINE:
        kt, _ts = next_takeoff_split(phase0, fp[FP_GAMMA], fp[FP_TAU_S])
        _schedule_departure(fp, ip, ist, dirty, nkey, kt)
    for i in range(n):
        _mark_pair(i, ip, ist, dirty, nkey)
    ok = True
    if mode != NONE:
        ok = _floor_from_state(fp, ip, fs, ist, Y, V, TT, dirty, nkey)
    s = ip[IP_S]
    j = int(math.ceil(phase0 * s / TWO_PI))
    ist[IS_SJ] = j
    _mark(n + 2, TWO_PI * j / s if j < s else INF, ist, dirty, nkey, n)
    _mark(n + 3, TWO_PI, ist, dirty, nkey, n)
    return ok
