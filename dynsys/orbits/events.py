"""Nonsmooth events of a branch: where its step pattern or flights change (grazing, sticking, chattering).

The impact map is only piecewise smooth.  A branch of one pattern ends where a
landing reaches an edge of the take-off window (loss or onset of sticking), a
landing's relative velocity or a flight's minimum gap reaches zero (grazing) or a
rebound starts or stops to chatter.  This module brackets such an event by
bisection on the arclength (``_locate_nonsmooth()``), classifies it by what
vanishes at its valid end (``_classify_nonsmooth()``), checks events already
located on the take-off itinerary (:data:`KNOWN_EVENTS`, ``_at_known_event()``)
and refines the ends of sticking branches on it (``_refine_reset_event()``).
It imports the itinerary and the locators (below it), never the cascade.
Units: Γ and r dimensionless, phases rad, velocities g/ω.
"""

from __future__ import annotations

import contextvars
import dataclasses
import math
import time

import numpy as np

from dynsys.model.hybrid import TWO_PI, reduce_phase, wrap_phase as _wrap
from dynsys.orbits.branch import LOCATE_RTOL, SpecialPoint
from dynsys.orbits.family import (_continuous, _correct, _norm_F, _point_data, _point_data_at, _strayed,
                                  _tangent)

__all__ = ["KNOWN_EVENTS", "far_side", "Q_RATIO", "Q_ABS", "FAR_OFFSETS"]

KNOWN_EVENTS = contextvars.ContextVar("dynsys_known_events", default=())
"""Nonsmooth events already located on the take-off itinerary in Γ (set by the r = 0 cascade for
the branches it follows: its table's points).  Each is a record with ``gamma``, ``kind``, ``before``,
``after``, ``uncertainty``, ``located`` and ``detail`` (:class:`dynsys.orbits.bifurcation.BifurcationPoint`).
A branch whose failed step brackets one of them checks it (``_at_known_event``) instead of
bisecting for it; the checks are the branch's own, so a point that is not the branch's end is
never taken."""

_KNOWN_KINDS = ("loss-of-sticking", "onset-of-sticking", "grazing")

OUT_OF_TIME = "the wall-clock budget ran out while the event was being verified"
"""The reason ``_locate_nonsmooth()`` gives when the march's deadline passed during it (the march
then ends ``"time"``): a budget's end, not a verdict on the event."""


def _at_known_event(run, fam, u, t, h, prev_ms, params):
    """The branch's end at a known event (:data:`KNOWN_EVENTS`) inside the failed step, or None.

    The step from u (arclength h along t) ends past the branch's valid part; a known
    event P of the branch's signature (below it when the parameter increases, above it
    when it decreases) whose Γ lies in the step's span is the end if the branch has an
    orbit of its pattern, continuous with u, at P - d and none at P + d (d =
    :data:`LOCATE_RTOL` relative, each a Newton solve at fixed Γ): the end is then
    bracketed to 2d, as by the bisection, at a fraction of its cost, and placed at P
    (located to its own uncertainty on the event functions of the itinerary).
    """
    known = KNOWN_EVENTS.get()
    if not known or fam.parameter != "gamma" or fam.effects.restitution != 0.0 or abs(float(t[2])) < 1e-9:
        return None
    sig = f"{fam.period}T:{fam.pattern}"
    reset = "S" in fam.pattern
    direction = 1.0 if t[2] > 0.0 else -1.0
    p0 = float(u[2])
    # the step's reach in the parameter (its linear span; the branch's curvature can carry it a little further)
    span = h * abs(float(t[2]))
    reach = _KNOWN_REACH * span + LOCATE_RTOL * max(1.0, abs(p0))
    if reset:
        # a reset orbit is the take-off itinerary at every Γ: the event is looked for as far as
        # _refine_reset_event looks (the corrector can stall short of a grazing, where the
        # derivatives grow like 1/w⁻), the itinerary keeping the branch's signature on the way
        reach = max(reach, _REFINE_REACH)
    for ev in known:
        if ev.kind not in _KNOWN_KINDS or not ev.located or not 0.0 <= direction * (ev.gamma - p0) <= reach:
            continue
        if (ev.before if direction > 0.0 else ev.after) != sig:
            continue
        d = LOCATE_RTOL * max(1.0, abs(ev.gamma))
        if not ev.uncertainty <= d:
            continue

        def at(p):
            if reset:
                return _reset_point_at(fam, sig, p, u)
            pred = u + min(max((p - p0) / float(t[2]), 0.0), _KNOWN_REACH * h) * t
            pred[0] = reduce_phase(pred[0])[1]
            pred[2] = p
            return _correct(fam, pred, None, params.newton_tol, params.newton_max_iter)

        if reset and not _itinerary_keeps(fam, sig, p0, ev.gamma - direction * d, max(span, 1e-10)):
            continue
        ca = at(ev.gamma - direction * d)
        if ca is None or not fam.valid(ca[3], ca[0]) or not _continuous(prev_ms, ca[3], h):
            continue
        if _passes_smooth_event(run, ca, t):
            continue  # a fold, flip or Neimark-Sacker point lies before P: the march must find it
        cb = at(ev.gamma + direction * d)
        if cb is not None and fam.valid(cb[3], cb[0]) and _continuous(ca[3], cb[3], 2.0 * d):
            continue  # the branch goes on past P: P is not its end
        ua, ms = ca[0], ca[3]
        mult = _point_data(ca[2], ms)[0]
        run.end_point = (ca, abs(float(ca[0][2]) - p0) / abs(float(t[2])))
        after = cb[3].kind if cb is not None and cb[3].kind != fam.pattern else _stepped_pattern(
            fam, ua, ev.gamma + direction * d)
        kind, detail, value = _classify_nonsmooth(fam, ua, ms, after)
        if reset:
            # its orbit is the take-off itinerary, whose event P is (as in _refine_reset_event)
            kind, detail = ev.kind, _on_itinerary(ev)
        return SpecialPoint(kind=kind, index=len(run.u) - 1, parameter=float(ev.gamma),
                            interval=(ev.gamma - d, ev.gamma + d), precision=2.0 * d, state=(float(ua[0]), float(ua[1])),
                            multipliers=mult, test_values=(value, math.nan), located=True, detail=detail)
    return None


def _reset_point_at(fam, sig, p, near):
    """The branch point of a reset family (r = 0, a pattern with ``S``) at Γ = p, from the take-off itinerary.

    Such an orbit is the itinerary of tau_s (no Newton: next to a grazing a Newton solve at
    fixed Γ can fall onto another pattern); its impact nearest ``near`` in phase is the
    branch's first.  Returns the corrector's tuple (u, F, J, steps, 0) or None.
    """
    from dynsys.orbits import itinerary as B

    mp = fam.map_at(p)
    it = B._Maps(mp).itinerary(p, fam.m)  # a sticking orbit of m impacts closes within m landings
    if not it.closed or it.signature != sig:
        return None
    lands = it.landings
    j = min(range(len(lands)), key=lambda k: abs(_wrap(lands[k].phase - float(near[0]))))
    x = (float(lands[j].phase), float(lands[j].relative_velocity))
    ev = fam.evaluate(x, p)
    if ev is None or _norm_F(ev[0], x) > 1e-9:
        return None
    return np.array((x[0], x[1], p)), ev[0], ev[1], ev[2], 0


def _itinerary_keeps(fam, sig, p0, p1, step) -> bool:
    """Does the take-off itinerary keep signature ``sig`` at Γ = p0 + (p1 - p0)·(step·2^k)/|p1 - p0|
    (the points of ``_refine_reset_event()``'s doubling walk) up to p1?"""
    from dynsys.orbits import itinerary as B

    dist = abs(p1 - p0)
    direction = 1.0 if p1 > p0 else -1.0
    s = step
    for _ in range(64):  # bounded: the step doubles up to the distance
        if s >= dist:
            return True
        g = p0 + direction * s
        if B._Maps(fam.map_at(g)).itinerary(g, fam.m).signature != sig:
            return False
        s *= 2.0
    return True


def _on_itinerary(pt) -> str:
    """The detail of a branch end located on the take-off itinerary (a table point or a refinement's)."""
    return f"{pt.detail} (located on the take-off itinerary; {pt.before} -> {pt.after})"


_KNOWN_REACH = 1.5
"""How far (in the failed step's parameter span) a known event may lie and still be tried as the end."""


def _passes_smooth_event(run, c, t) -> bool:
    """Does a test function change sign (or the tangent turn) between the last point and ``c``?"""
    _, fold0, flip0, det0, cplx0 = _point_data_at(run)
    _, fold1, flip1, det1, cplx1 = _point_data(c[2], c[3])
    t1 = _tangent(c[2], t)
    if t1 is None or t[2] * t1[2] < 0.0:
        return True
    return fold0 * fold1 <= 0.0 or flip0 * flip1 <= 0.0 or cplx0 != cplx1 or (
        cplx0 and (det0 - 1.0) * (det1 - 1.0) <= 0.0)


Q_RATIO: float = 1e-3
"""A quantity of the orbit vanishes at a bracket's valid end when it has fallen there to this
fraction of its value at the bracket's start (or below :data:`Q_ABS`), keeping its sign and
decreasing on the way (checked at the bracket's middle valid point too)."""

Q_ABS: float = 1e-7
"""Absolute size (rad, g/ω, g/ω²) below which a quantity counts as zero at a valid end."""

OLD_PATTERN_REACH: tuple = (10.0, 1e-9)
"""Where past a bracket the branch's own pattern is looked for by Newton at fixed parameter (a
multiple of the bracket width, and a width relative to max(1, |p|)): found there, continuous with
the valid end, the pattern goes on and the bracket is a failure of the corrector, not an event."""


def _departures(ms):
    d = getattr(ms, "departure", None)
    return d if d is not None else getattr(ms, "departure_phase")


def _interior_gap(fm, dep, g, w0, s, ws, we):
    """The least interior local minimum of the gap over a flight (from ``dep`` with w0, duration s), or None.

    A local minimum of the gap lies where the ball's relative acceleration -1 + Γ sin τ is
    positive, inside a take-off window interval [ws + 2πk, we + 2πk]; in each one the
    engine's ``flight_minimum`` finds where the gap's rate crosses zero upward.  The
    departure (rate w0 >= 0) and the landing (rate w⁻ < 0) are ends, not minima."""
    best = None
    k = math.floor((dep - we) / TWO_PI)
    for _ in range(int(s / TWO_PI) + 3):  # bounded: the window intervals the flight spans
        a, b = ws + TWO_PI * k - dep, we + TWO_PI * k - dep
        k += 1
        if a >= s:
            break
        lo, hi = max(a, 0.0), min(b, s)
        if not hi - lo > 1e-9:
            continue
        hmin, smin = fm(dep, g, w0, lo, hi)
        if lo < smin < hi and math.isfinite(hmin):
            best = hmin if best is None else min(best, hmin)
    return best


def _quantities(fam, u, ms) -> dict:
    """What must stay nonzero for the orbit at u (steps ``ms``) to keep its pattern: ``{(what, i): value}``.

    For each impact i: its phase's distance to the take-off phase (``tau_s``) and to the
    window end (``tau_e``), wrapped (rad); its landing velocity (``velocity``, g/ω); and the
    least interior minimum of the gap over the flight from it (``gap``, g/ω²; a flight
    without one has none).  A nonsmooth event is where one of them reaches zero: a
    window edge (sticking, chatter), a landing with zero velocity or a flight that touches
    the plate (grazing)."""
    p = float(u[2])
    mp = fam.map_at(p)
    if mp is None:
        return {}
    g = fam.gamma_of(p)
    ws, we = mp.takeoff_window(g)
    r = p if fam.parameter == "restitution" else fam.effects.restitution
    m = fam.m
    ph = [float(u[0])] + [float(x) for x in ms.phase[:m - 1]]
    w = [float(u[1])] + [float(x) for x in ms.relative_velocity[:m - 1]]
    dep = _departures(ms)
    fm = getattr(mp.engine, "flight_minimum", None)
    q = {}
    for i in range(m):
        q[("tau_s", i)] = _wrap(ph[i] - ws)
        q[("tau_e", i)] = _wrap(ph[i] - we)
        q[("velocity", i)] = w[i]
        if fm is None or i >= len(ms.kind):
            continue
        if ms.kind[i] == "I":
            d0, w0 = ph[i], (r * abs(w[i]) if r > 0.0 else 0.0)
        else:
            d0, w0 = float(dep[i]), 0.0
        try:
            gm = _interior_gap(fm, d0, g, w0, float(ms.flight_time[i]), ws, we)
        except (ValueError, RuntimeError, ArithmeticError):
            gm = None
        if gm is not None:
            q[("gap", i)] = gm
    return q


def _reference(fam, run, p_end):
    """The quantities of the branch at its last point at least 1e-7 relative before ``p_end`` (or its first)."""
    if run is None or not run.u:
        return {}
    scale = max(1.0, abs(float(p_end)))
    for u in reversed(run.u):
        if abs(float(u[2]) - float(p_end)) >= 1e-7 * scale or u is run.u[0]:
            ev = fam.evaluate((float(u[0]), float(u[1])), float(u[2]))
            return {} if ev is None else _quantities(fam, u, ev[2])
    return {}


def _vanishing(fam, hist, run=None):
    """The quantity that vanishes at the valid end of a bisection: ``(key, value, ratio)`` or None.

    ``hist`` are the bisection's valid points ``(s, u, steps)`` from the bracket's start (the
    branch's last point) to its valid end.  The quantity must keep its sign and reach, at one
    of the last three points, at most :data:`Q_RATIO` of its value at the bracket's start (and
    not grow through the middle point) — or be at most :data:`Q_ABS` there when it was at
    least 1e3 times larger at an earlier branch point (next to a tangency the steps shrink
    and the least gap sits at a rounding-level number across the whole bracket)."""
    if len(hist) < 2:
        # no valid point past the branch's last: it stands at the event itself when a quantity is zero to
        # rounding there (<= Q_ABS) and was 1e3 times larger, or absent (a minimum the flight had not yet
        # formed), at an earlier branch point
        q_end = _quantities(fam, hist[0][1], hist[0][2])
        qr = _reference(fam, run, hist[0][1][2])
        best = None
        for key, v in q_end.items():
            vr = qr.get(key)
            if abs(v) <= Q_ABS and (vr is None or (vr * v >= 0.0 and abs(vr) >= 1e3 * abs(v))):
                ratio = 0.0 if vr is None else abs(v) / abs(vr)
                if best is None or abs(v) < abs(best[1]):
                    best = (key, float(v), float(ratio))
        return best
    ends = [_quantities(fam, h[1], h[2]) for h in hist[-3:]]
    q0 = _quantities(fam, hist[0][1], hist[0][2])
    qm = _quantities(fam, hist[len(hist) // 2][1], hist[len(hist) // 2][2]) if len(hist) > 4 else {}
    qr = None
    best = None
    for key in ends[-1]:
        vals = [q[key] for q in ends if key in q and math.isfinite(q[key])]
        if not vals:
            continue
        v = min(vals, key=abs)
        v0 = q0.get(key)
        # a quantity absent at the bracket's start (a flight's interior minimum that formed on the way)
        # counts as vanishing when it is zero to rounding at the end
        ratio = 0.0 if (v0 is None and abs(v) <= Q_ABS) else math.inf
        if v0 is not None and math.isfinite(v0) and v * v0 >= 0.0 and abs(v) <= abs(v0):
            ratio = abs(v) / abs(v0) if v0 != 0.0 else 0.0
            vm = qm.get(key)
            if vm is not None and not (abs(v) <= abs(vm) <= abs(v0) and vm * v0 >= 0.0):
                ratio = math.inf
        if not ratio <= Q_RATIO and abs(v) <= Q_ABS:
            if qr is None:
                qr = _reference(fam, run, hist[-1][1][2])
            vr = qr.get(key)
            if vr is not None and vr * v >= 0.0 and abs(vr) >= 1e3 * abs(v):
                ratio = abs(v) / abs(vr)
        if not ratio <= Q_RATIO:
            continue
        if best is None or ratio < best[2] or (ratio == best[2] and abs(v) < abs(best[1])):
            best = (key, float(v), float(ratio))
    return best


def _old_continues(fam, ua, pa, pb, ms_a=None):
    """Does the branch's own pattern go on past the bracket [pa, pb] (Newton at fixed p, continuous with ua:
    its state within 1e-6 and its flights without a jump)?  The parameter where it was found, or None."""
    width = abs(pb - pa)
    sign = 1.0 if pb >= pa else -1.0
    for d in (OLD_PATTERN_REACH[0] * width, OLD_PATTERN_REACH[1] * max(1.0, abs(pa))):
        p = pa + sign * max(d, 4.0 * width)
        try:
            orb = fam.solve_at((float(ua[0]), float(ua[1])), p)
        except (ValueError, ArithmeticError):
            orb = None
        if orb is None or orb.period != fam.period:
            continue
        dist = max(abs(_wrap(float(orb.phases[0]) - float(ua[0]))),
                   abs(float(orb.relative_velocities[0]) - float(ua[1])) / max(1.0, abs(float(ua[1]))))
        if dist > 1e-6 + 1e3 * abs(p - pa):
            continue
        if ms_a is not None:
            mp = fam.map_at(p)
            ms_b = mp.steps(float(orb.phases[0]), float(orb.relative_velocities[0]), fam.gamma_of(p), fam.m,
                            jacobians=False)
            if not ms_b.ok or not _continuous(ms_a, ms_b, abs(p - pa)):
                continue
        return p
    return None


JUMP_TOL: float = 1e-4
"""A flight time (rad) that changes by more than this across a bracket of the parameter is a jump:
a landing appeared or vanished (a grazing)."""


def _pattern_change(fam, ua, pa, pb):
    """How the steps from the valid end's state change across the bracket: ``(i, before, after, what, steps)``
    or None (``steps`` the letters of the two periods at pb).

    Two periods of steps from ``ua`` at p = pa (the branch's pattern twice) and at p = pb:
    the first step whose letter differs (``what="letter"``: a window edge crossed, a chatter
    begun or ended) or whose flight jumps by more than :data:`JUMP_TOL` (``"flight"``: a
    landing appeared or vanished), or a step that fails at pb (``"failed"``).  At a
    genuine event the orbit's own steps change across its bracket; where the corrector
    merely failed they keep their pattern and flights (None)."""
    mpa, mpb = fam.map_at(pa), fam.map_at(pb)
    if mpa is None or mpb is None or (fam.parameter == "gamma" and not min(pa, pb) > 1.0):
        return None
    x0, x1 = float(ua[0]), float(ua[1])
    sa = mpa.steps(x0, x1, fam.gamma_of(pa), 2 * fam.m, jacobians=False)
    sb = mpb.steps(x0, x1, fam.gamma_of(pb), 2 * fam.m, jacobians=False)
    ka, kb = fam.pattern * 2, sb.kind
    for i in range(min(len(ka), len(kb), sa.n, sb.n)):
        if ka[i] != kb[i]:
            return i, ka[i], kb[i], "letter", kb
        if abs(float(sa.flight_time[i]) - float(sb.flight_time[i])) > JUMP_TOL:
            return i, ka[i], kb[i], "flight", kb
    if sb.n < sa.n:
        return sb.n, ka[sb.n] if sb.n < len(ka) else "?", "?", "failed", kb
    return None


def _bisect(fam, u, t, h, prev_ms, params):
    """Bisection on the arclength of where the branch stops: ``(a, b, ua, ta, ms_a, ca, hist)``.

    ``[a, b]`` brackets the end in arclength from u (a: an orbit of the branch's pattern,
    continuous with the last point and within the corrector's reach of its prediction — never
    a point of another branch; b: none).  It is halved until its image in the parameter,
    ``|b - a| |t_p|``, is below :data:`LOCATE_RTOL` relative (or the arclength reaches rounding)."""
    a, b = 0.0, h
    ca = None
    ms_a = prev_ms
    ua, ta = np.array(u, dtype=float), np.array(t, dtype=float)
    hist = [(0.0, ua, prev_ms)]
    scale = LOCATE_RTOL * max(1.0, abs(float(u[2])))
    for _ in range(200):  # bounded: halving an arclength bracket to rounding
        if (b - a) * max(abs(float(ta[2])), 1e-12) <= scale or b - a <= 4e-16 * max(h, 1e-300):
            break
        mid = 0.5 * (a + b)
        s = mid - a
        pred = ua + s * ta
        pred[0] = reduce_phase(pred[0])[1]
        # predict from the last valid point (short steps: the corrector stays on this branch)
        c = _correct(fam, pred, ta, params.newton_tol, params.newton_max_iter)
        if (c is not None and not _strayed(c[0], pred, s) and fam.valid(c[3], c[0])
                and _continuous(ms_a, c[3], s)):
            t_new = _tangent(c[2], ta)
            a, ca, ms_a = mid, c, c[3]
            ua = np.array(c[0], dtype=float)
            if t_new is not None:
                ta = t_new
            hist.append((a, ua, ms_a))
        else:
            b = mid
    return a, b, ua, ta, ms_a, ca, hist


def _locate_nonsmooth(run, fam, u, t, h, prev_ms, params):
    """Locate where the branch's pattern or flights change between u and u + h t, and verify it.

    Returns ``(SpecialPoint, "", None)`` for a verified event, else ``(None, why, c)``: the
    corrector's failure, never a special point — ``c`` the branch's orbit found past it by
    Newton at fixed p (``_natural_end()``), from which the march resumes, or None (the
    branch then ends ``newton``).

    1. A known event of the take-off itinerary inside the step is checked (``_at_known_event``).
    2. Bisection on the arclength (``_bisect()``), never onto another branch.
    3. Verified on both sides: the branch's own pattern does not go on past the bracket
       (``_old_continues()``), and a quantity of the orbit vanishes at the valid end
       (``_vanishing()``: a window edge, a landing velocity, a flight's interior gap)
       or an orbit of another pattern, continuous with it, exists just past it
       (:func:`far_side`).  Its kind is the vanishing quantity's.
    The orbits of other patterns found on the way are listed (``SpecialPoint.continuations``);
    the continuation (:mod:`dynsys.orbits.continuation`) looks for them where none were needed.
    """
    known = _at_known_event(run, fam, u, t, h, prev_ms, params)
    if known is not None:
        return known, "", None
    a, b, ua, ta, ms_a, ca, hist = _bisect(fam, u, t, h, prev_ms, params)
    if run.out_of_time():
        return None, OUT_OF_TIME, None
    pa = float(ua[2])
    pb = pa + (b - a) * float(ta[2])
    direction = 1.0 if pb >= pa else -1.0
    pt = _itinerary_event(fam, pa, abs(pb - pa), direction)
    if pt is not None and pt.located:
        # a reset orbit: the event is located and checked on the take-off itinerary; the branch's
        # last point is the itinerary's orbit on the event's valid side (the corrector may stop short)
        d = LOCATE_RTOL * max(1.0, abs(pt.gamma))
        end = _reset_point_at(fam, f"{fam.period}T:{fam.pattern}", pt.gamma - direction * d, ua)
        if end is not None:  # a reset orbit is superstable: no fold or flip can lie on the way
            run.end_point = (end, a + abs(float(end[0][2]) - pa) / max(abs(float(ta[2])), 1e-12))
            ua, ms_e = end[0], end[3]
            mult = _point_data(end[2], ms_e)[0]
        else:
            ms_e = ms_a
            mult = _point_data(ca[2], ca[3])[0] if ca is not None else run.mult[-1]
        after = pt.after if direction > 0 else pt.before
        value = _classify_nonsmooth(fam, ua, ms_e, after)[2]
        return SpecialPoint(kind=_ITINERARY_KINDS.get(pt.kind, "pattern-change"), index=len(run.u) - 1,
                            parameter=pt.gamma, interval=(pt.gamma - pt.uncertainty, pt.gamma + pt.uncertainty),
                            precision=2.0 * pt.uncertainty, state=(float(ua[0]), float(ua[1])), multipliers=mult,
                            test_values=(value, math.nan), located=True, detail=_on_itinerary(pt),
                            tangent=tuple(float(x) for x in ta)), "", None
    # the pseudo-arclength corrector can fail short of the end (next to a grazing the derivatives grow
    # like 1/w⁻): the orbit is followed on by Newton at fixed p, to where it ends or far enough to resume
    slope = max(100.0, float(np.hypot(ta[0], ta[1])) / max(abs(float(ta[2])), 1e-300))
    nat = _natural_end(fam, ua, ms_a, pa, direction, params, (run.lo, run.hi), min(slope, 1e9))
    if run.out_of_time():
        return None, OUT_OF_TIME, None
    if nat is not None and nat[0] == "continues":
        return None, (f"the corrector failed at the smallest step from p = {pa!r}, but the branch's {fam.period}T:"
                      f"{fam.pattern} orbit exists past it (Newton at fixed p = {float(nat[1][0][2])!r}): a failure "
                      "of the corrector, not an event"), nat[1]
    if nat is not None and len(nat[1][2]):
        ca, pb, more = nat[1]
        ua, ms_a, pa = np.array(ca[0], dtype=float), ca[3], float(ca[0][2])
        a += abs(pa - float(hist[-1][1][2])) / max(abs(float(ta[2])), 1e-12)
        hist = hist + more
    cont = _old_continues(fam, ua, pa, pb, ms_a)
    if run.out_of_time():
        return None, OUT_OF_TIME, None
    if cont is not None:
        return None, (f"the corrector failed at the smallest step from p = {pa!r}, but the branch's {fam.period}T:"
                      f"{fam.pattern} orbit exists past it (Newton at fixed p = {cont!r}): a failure of the corrector, "
                      "not an event"), None
    van = _vanishing(fam, hist, run)
    change = _pattern_change(fam, ua, pa, pb)
    if van is None and change is None:
        # the corrector's last orbit can sit short of where the steps change (a chatter's fate is decided
        # by its hops, each an event of its own): look a little farther, and widen the bracket to it
        width = max(abs(pb - pa), LOCATE_RTOL * max(1.0, abs(pa)))
        for k in (10.0, 100.0, 1e3, 1e4):
            q = pa + direction * k * width
            if abs(q - pa) > 1e-7 * max(1.0, abs(pa)):
                break
            change = _pattern_change(fam, ua, pa, q)
            if change is not None:
                # the least q at which the steps from ua change, by bisection: the bracket's far end
                a_q = pa + direction * (k / 10.0 if k > 10.0 else 1.0) * width
                for _ in range(60):  # bounded: to LOCATE_RTOL
                    if abs(q - a_q) <= LOCATE_RTOL * max(1.0, abs(pa)):
                        break
                    mq = 0.5 * (a_q + q)
                    cm = _pattern_change(fam, ua, pa, mq)
                    if cm is None:
                        a_q = mq
                    else:
                        q, change = mq, cm
                pb = q
                break
    # the orbits past the event: the event's check when nothing else shows it, else what follows it
    # (an event locus that only needs the event's place skips them: LIST_CONTINUATIONS)
    cands = far_side(fam, ua, pa, direction, ms=ms_a, deadline=run.deadline) if (
        LIST_CONTINUATIONS.get() or (van is None and change is None)) else ()
    if run.out_of_time():  # the budget ran out while the orbits past it were searched: no verdict
        return None, OUT_OF_TIME, None
    if van is None and change is None and not any(c["continuous"] for c in cands):
        return None, (f"the corrector failed at the smallest step from p = {pa!r}: no quantity of the "
                      f"{fam.period}T:{fam.pattern} orbit vanishes there, its steps keep their pattern and flights "
                      "across the bracket and no orbit of another pattern meets it (not a verified event)"), None
    if ca is not None and not _passes_smooth_event(run, ca, t):
        run.end_point = (ca, a)
    mult = _point_data(ca[2], ca[3])[0] if ca is not None else run.mult[-1]
    after = (next((c["pattern"] for c in cands if c["continuous"]), None)
             or (change[4][change[0] - change[0] % fam.m:][:fam.m] if change is not None else None)
             or _stepped_pattern(fam, ua, pb))
    kind, detail, value = _classify(fam, ua, ms_a, after, van, change)
    width = abs(pb - pa)
    scale = LOCATE_RTOL * max(1.0, abs(pa))
    p_ev, interval, precision = pa, tuple(sorted((pa, pb))), width
    if kind == "grazing":
        refined = _tangential_landing(fam, ua, pa, direction, width)
        if refined is not None:
            p_ev, precision, note = refined
            interval = (p_ev - precision, p_ev + precision)
            detail += f"; {note}"
    sp = SpecialPoint(kind=kind, index=len(run.u) - 1, parameter=p_ev, interval=interval,
                      precision=precision, state=(float(ua[0]), float(ua[1])), multipliers=mult,
                      test_values=(value, math.nan), located=precision <= 10.0 * scale, detail=detail,
                      tangent=tuple(float(x) for x in ta), continuations=tuple(cands))
    return sp, "", None


TANGENTIAL_W: float = 0.05
"""Largest landing velocity (g/ω) at a grazing's valid end for it to be read as a landing that becomes tangential
at the window end (``_tangential_landing()``)."""

TANGENTIAL_EDGE: float = 0.05
"""Largest distance (rad) of that landing from the window end tau_e."""

TANGENTIAL_STEP: float = 2e-5
"""Spacing (relative to max(1, |p|)) of the four valid-side orbits whose window-end gap is extrapolated to zero."""


def _window_end_gap(orb, i, we) -> float:
    """The gap (g/ω²) at the window end tau_e of the free flight that lands at impact i of ``orb`` (vacuum flight:
    departure phase and velocity from the landing's own phase, duration and velocity)."""
    imp = orb.impacts
    g = float(orb.gamma)
    s_l = float(imp.flight_duration[i])
    phi_l = float(imp.phase[i])
    phi_d = phi_l - s_l
    w_l = float(imp.v_rel[i])
    # h'(s) = (Γ cos φ_d + w0) - s - Γ cos(φ_d + s): w0 from h'(s_l) = w_l
    w0 = w_l + s_l + g * math.cos(phi_d + s_l) - g * math.cos(phi_d)
    s_e = s_l + _wrap(we - phi_l)
    return g * math.sin(phi_d) + (g * math.cos(phi_d) + w0) * s_e - 0.5 * s_e * s_e - g * math.sin(phi_d + s_e)


def _tangential_landing(fam, ua, pa, direction, width):
    """A grazing where a landing reaches the window end tau_e with zero velocity, located on a smooth function:
    ``(p, bound, note)``, or None.

    There the landing is a triple root of the flight's gap (the relative acceleration vanishes at
    tau_e too): its time, and with it every bisection decision, carries a rounding error that grows
    like |w⁻|^(-1/2) ~ |p - p*|^(-1/3), so a bisection bracket narrows to ~1e-8 only and its width is
    no error bound.  The gap of the same free flight *at the window end* is a smooth function of p
    with a simple zero at the event.  It is read at four valid-side orbits (Newton at fixed p, 1..4 ×
    :data:`TANGENTIAL_STEP` before the bracket) and the cubic and quadratic through them are solved
    for zero; the event is the cubic's root, its bound the two roots' difference (the truncation
    error of the lower order) plus 8 eps.  None (the bisection's bracket stands) at r = 0 (located
    on the take-off itinerary there), with drag (the vacuum flight is used), for a landing not
    near zero velocity or not at the window end, an orbit that changes pattern on the way, or a
    root out of reach of the samples."""
    if fam.effects.drag is not None or (fam.parameter == "gamma" and fam.effects.restitution == 0.0):
        return None
    x = (float(ua[0]), float(ua[1]))
    orb = fam.solve_at(x, pa)
    if orb is None or not len(orb.impacts):
        return None
    mp = fam.map_at(pa)
    w0 = np.abs(np.asarray(orb.impacts.v_rel, dtype=float))
    i0 = int(np.argmin(w0))
    we0 = mp.takeoff_window(fam.gamma_of(pa))[1]
    if not (w0[i0] <= TANGENTIAL_W and abs(_wrap(float(orb.impacts.phase[i0]) - we0)) <= TANGENTIAL_EDGE):
        return None
    d = TANGENTIAL_STEP * max(1.0, abs(pa))
    ps, hs = [], []
    for k in (1, 2, 3, 4):
        p = pa - direction * k * d
        o = fam.solve_at(x, p)
        if o is None or len(o.impacts) != len(orb.impacts):
            return None
        wk = np.abs(np.asarray(o.impacts.v_rel, dtype=float))
        i = int(np.argmin(wk))
        ps.append(p)
        hs.append(_window_end_gap(o, i, fam.map_at(p).takeoff_window(fam.gamma_of(p))[1]))
    ps, hs = np.array(ps), np.array(hs)
    if not (np.all(np.sign(hs) == np.sign(hs[0])) and np.all(np.diff(np.abs(hs)) > 0.0)):
        return None  # the gap at tau_e keeps its sign on the valid side and grows away from the event
    ref = ps[0]
    roots = []
    for deg, idx in ((3, slice(0, 4)), (2, slice(0, 3))):
        rr = np.roots(np.polyfit((ps[idx] - ref) / d, hs[idx], deg))
        rr = rr[np.abs(rr.imag) <= 1e-9].real
        rr = rr[(direction * rr >= -0.5) & (np.abs(rr) <= 4.0)]  # on the event's side, within the samples' reach
        if not len(rr):
            return None
        roots.append(ref + d * float(rr[np.argmin(np.abs(rr))]))
    p_ev = roots[0]
    bound = abs(roots[0] - roots[1]) + 8.0 * np.finfo(float).eps * max(1.0, abs(p_ev))
    if abs(p_ev - pa) > 100.0 * width + 2.0 * d:
        return None
    return p_ev, bound, (f"placed where the gap at the window end of the landing flight, extrapolated from 4 valid-side "
                         f"orbits {d:.1g} apart (cubic), vanishes; the bisection's bracket "
                         f"[{min(pa, pa + direction * width)!r}, {max(pa, pa + direction * width)!r}] is only as good "
                         "as the tangential landing's time")


NATURAL_REACH: float = 1e-6
"""How far (relative to max(1, |p|)) past a failed corrector the branch's orbit is followed by Newton at
fixed p before the march resumes from it."""


def _fixed_point(fam, u, ms_prev, p, params, slope=100.0):
    """The family's orbit at fixed p by Newton from u, continuous with it (state within 1e-6 + 1e3 |Δp|, flights
    without a jump): the corrector's tuple, or None.

    Its tolerance is the larger of ``newton_tol`` and the orbit solver's ``ORBIT_TOL`` (1e-11): next to a
    grazing the landing time of a near-tangent flight carries a rounding error that grows like 1/|w⁻|, and
    the residual stalls above 1e-12 where the orbit plainly exists."""
    from dynsys.orbits.returnmap import ORBIT_TOL

    c = _correct(fam, np.array([float(u[0]), float(u[1]), p]), None, max(params.newton_tol, ORBIT_TOL),
                 params.newton_max_iter)
    if c is None or not fam.valid(c[3], c[0]):
        return None
    dp = abs(p - float(u[2]))
    if abs(_wrap(float(c[0][0]) - float(u[0]))) + abs(float(c[0][1]) - float(u[1])) > 1e-6 + 10.0 * slope * dp:
        return None  # farther than the branch's own slope carries it: another orbit
    if not _continuous(ms_prev, c[3], dp):
        return None
    # a residual within the tolerance is not enough next to the end: the orbit's next period must keep
    # the pattern too (a superstable orbit's image can already have left it)
    two = fam.map_at(p).steps(float(c[0][0]), float(c[0][1]), fam.gamma_of(p), 2 * fam.m, jacobians=False)
    return c if two.ok and two.kind == fam.pattern * 2 else None


def _natural_end(fam, ua, ms_a, pa, direction, params, rng=None, slope=100.0):
    """Follow the branch's orbit past a failed corrector by Newton at fixed p (natural-parameter steps).

    Steps growing by 4 from 10·LOCATE_RTOL: ``("continues", c)`` once the orbit is found
    :data:`NATURAL_REACH` past pa (the march resumes from it), else the end bracketed by
    bisection on p to LOCATE_RTOL: ``("bracket", (c, p_b, hist))`` (c the last orbit, p_b
    the first parameter without one, hist the valid points on the way).  None if no step succeeds."""
    scale = max(1.0, abs(pa))
    tol = LOCATE_RTOL * scale
    bound = None if rng is None else (rng[1] if direction > 0 else rng[0])
    u, ms, last, hist = np.array(ua, dtype=float), ms_a, None, []
    ev = fam.evaluate((float(u[0]), float(u[1])), float(u[2]))
    if ev is not None:
        last = (u, ev[0], ev[1], ev[2], 0)  # the valid end itself
    d, bad = tol, None
    for _ in range(64):  # bounded: d grows by 4 up to NATURAL_REACH
        p = pa + direction * d
        at_bound = bound is not None and direction * (p - bound) >= 0.0
        if at_bound:
            p = bound  # the march's range ends first: the orbit there ends the branch at its range
        c = _fixed_point(fam, u, ms, p, params, slope)
        if c is not None and at_bound:
            return "continues", c
        if c is None:
            bad = p
            break
        last, u, ms = c, np.array(c[0], dtype=float), c[3]
        hist.append((0.0, u, ms))
        if d >= NATURAL_REACH * scale:
            return "continues", c
        d *= 4.0
    if last is None or bad is None:
        return None
    lo_p = float(last[0][2])
    for _ in range(200):  # bounded: bisection of [lo_p, bad] to LOCATE_RTOL
        if abs(bad - lo_p) <= tol:
            break
        mid = 0.5 * (lo_p + bad)
        c = _fixed_point(fam, u, ms, mid, params, slope)
        if c is None:
            bad = mid
        else:
            last, u, ms, lo_p = c, np.array(c[0], dtype=float), c[3], mid
            hist.append((0.0, u, ms))
    return "bracket", (last, bad, hist)


def _stepped_pattern(fam, ua, p):
    """The step pattern of the valid state stepped at parameter p (past the event), or "?"."""
    mp = fam.map_at(p)
    if mp is None or (fam.parameter == "gamma" and not p > 1.0):
        return "?"
    ms = mp.steps(float(ua[0]), float(ua[1]), fam.gamma_of(p), fam.m, jacobians=False)
    return ms.kind if ms.n else "?"


LIST_CONTINUATIONS = contextvars.ContextVar("dynsys_list_continuations", default=True)
"""Whether a located event lists the orbits that meet it past the event (:func:`far_side`) when its
verification did not need them; an event locus, which follows only the event's place, turns it off."""

FAR_OFFSETS: tuple = (1e-9, 1e-7, 1e-5)
"""Offsets past an event (relative to max(1, |p|)) at which the orbits of the new pattern are looked for."""

FAR_STEPS: int = 64
"""Steps from each impact of the event's orbit in which a return is looked for (past a chatter's end
the orbit that meets it can have dozens of small hops per cycle)."""


def far_side(fam, ua, p_event, direction, ms=None, offsets=FAR_OFFSETS, deadline=None) -> tuple:
    """The orbits of other patterns that meet the branch's orbit at an event: a tuple of dicts.

    From every impact of the event's orbit (state ``ua``) the map is stepped at
    p = p_event + direction·δ (δ from ``offsets``, the first that finds any), and every
    return of the steps to that impact's neighbourhood is solved by Newton at fixed p
    (:func:`dynsys.orbits.returnmap.solve_orbit`'s core): an orbit of another signature
    whose impacts meet the event's (every impact of each within min(100·sqrt(δ) + 1e-7, 1e-2) of one
    of the other's, but a landing with a vanishing velocity: the square-root law of a grazing) is a
    continuation past the event.  If none exists past the event, the same side is
    searched (a nonsmooth fold: the new pattern exists where the old one does).
    Each dict: ``signature``, ``pattern``, ``period``, ``parameter``, ``state`` (φ, w⁻),
    ``side`` (``"past"`` or ``"before"``), ``stable``, ``continuous`` (bool), ``why``.
    Past ``deadline`` (``time.monotonic()``) the search stops and returns what it found (the
    caller sees the deadline and ends on the budget: the search is not an event's verdict).
    """
    from dynsys.orbits.returnmap import ORBIT_TOL, _solve, period_of

    m = fam.m
    p_event = float(p_event)
    olds = _impacts(fam, ua, ms)
    r2 = (fam.effects.restitution if fam.parameter != "restitution" else p_event) > 0.0
    sig0 = f"{fam.period}T:{fam.pattern}"
    out = []
    for side_name, sign in (("past", direction), ("before", -direction)):
        for rel in offsets:
            p = p_event + sign * rel * max(1.0, abs(p_event))
            mp = fam.map_at(p)
            if mp is None or (fam.parameter == "gamma" and not p > 1.0):
                continue
            g = fam.gamma_of(p)
            tol = min(100.0 * math.sqrt(rel * max(1.0, abs(p_event))) + 1e-7, 1e-2)
            found = {}
            seeds = list(olds)
            for x in olds:  # and their images at p: an impact on the event's boundary may straddle it
                one = mp.steps(x[0], x[1], g, 1, jacobians=False)
                if one.n:
                    seeds.append((float(one.phase[0]), float(one.relative_velocity[0])))
            for x in seeds:
                if any(c["continuous"] for c in found.values()):
                    break  # found from an earlier impact: the orbit that meets the event's passes most of them
                if deadline is not None and time.monotonic() > deadline:
                    return tuple(out) + tuple(found.values())
                ms_f = mp.steps(x[0], x[1], g, max(2 * m + 4, FAR_STEPS), jacobians=False)
                for k in range(1, ms_f.n + 1):
                    end = (float(ms_f.phase[k - 1]), float(ms_f.relative_velocity[k - 1]))
                    if _dist(end, x, r2) > max(tol, 1e-3):
                        continue
                    if deadline is not None and time.monotonic() > deadline:
                        # each return's Newton solve costs ~0.1 s (dozens of hops past a chatter's end): polled
                        # per solve, not per seed, or one seed's returns overran a 4.9 s budget by 2.5 s (fuzz)
                        return tuple(out) + tuple(found.values())
                    n_k = period_of(x[0], _Prefix(ms_f, k))
                    if n_k < 1:
                        continue
                    orb = _solve(mp, g, x, n_k, k, ORBIT_TOL, deadline=deadline)
                    if not orb.converged or orb.signature == sig0:
                        continue  # not an orbit of k steps, or the old one: a later return
                    if orb.signature in found:
                        break
                    new = list(zip(orb.phases, orb.relative_velocities))
                    cont = _meets(olds, new, tol, r2, fam.pattern, orb.pattern)
                    found[orb.signature] = {
                        "signature": orb.signature, "pattern": orb.pattern, "period": int(orb.period),
                        "parameter": p, "state": [float(orb.phases[0]), float(orb.relative_velocities[0])],
                        "side": side_name, "stable": bool(orb.stable), "continuous": cont, "followed": False,
                        "why": ("meets the event's orbit" if cont else
                                f"found by Newton from the event's orbit, but its impacts are not within {tol:.2g} "
                                "of it: another branch")}
                    break
            if found:
                out.extend(found.values())
                break
        if any(c["continuous"] for c in out):
            break
    return tuple(out)


class _Prefix:
    """The first k of some composed steps (what :func:`period_of` reads)."""

    def __init__(self, ms, k):
        self.total_cycles = int(np.sum(ms.cycles[:k]))
        self.phase = ms.phase[:k]


def _impacts(fam, ua, ms=None):
    """Every impact (φ, w⁻) of the orbit at the state ua (its m steps from ua)."""
    x0 = (float(ua[0]), float(ua[1]))
    if ms is None:
        mp = fam.map_at(float(ua[2]))
        ms = mp.steps(x0[0], x0[1], fam.gamma_of(float(ua[2])), fam.m, jacobians=False)
    return [x0] + [(float(a), float(b)) for a, b in zip(ms.phase[:fam.m - 1], ms.relative_velocity[:fam.m - 1])]


def _dist(x, y, r2) -> float:
    d = abs(_wrap(x[0] - y[0]))
    return max(d, abs(x[1] - y[1]) / max(1.0, abs(y[1]))) if r2 else d


def _meets(olds, new, tol, r2, old_pattern="", new_pattern="") -> bool:
    """Do the impacts of two orbits meet: every impact of each near one of the other's, except landings
    with a vanishing velocity (|w⁻| <= tol: the one a grazing adds or removes)?  An orbit with a chatter
    (``C``) holds its hops inside that step: the other orbit's impacts may add them (a chatter that
    ends or begins), so only the chattering orbit's impacts must be the other's."""
    def covered(a, b):
        return all(min(_dist(x, y, r2) for y in b) <= tol for x in a if abs(x[1]) > tol)

    c_old, c_new = "C" in old_pattern, "C" in new_pattern
    if c_old != c_new:
        return covered(olds, new) if c_old else covered(new, olds)
    return covered(olds, new) and covered(new, olds)


_REFINE_REACH = 1e-3
"""How far past a reset branch's last valid point the event is looked for (in Γ)."""


def _reset_family(fam) -> bool:
    """A family whose orbit is the take-off itinerary (r = 0, a sticking impact, Γ free)."""
    return fam.parameter == "gamma" and fam.effects.restitution == 0.0 and "S" in fam.pattern


def _itinerary_event(fam, p_start, width, direction):
    """The event ending a reset family's branch, located on the take-off itinerary, or None.

    Such an orbit is the itinerary of the take-off phase (its state does not depend on
    where it started), which exists on both sides of the event: the event functions of
    :func:`dynsys.orbits.locators.locate_transition` (a landing's distance to a window
    edge, a flight's minimum gap) change sign across it and are solved by brentq, so the
    point is located to rounding even where the corrector stops short (next to a grazing
    the branch's derivatives grow like 1/w⁻).  The itinerary must keep the branch's
    signature at ``p_start`` and lose it within ``_REFINE_REACH`` in ``direction``
    (steps doubling from ``width``): that is the event's check on both sides."""
    if not _reset_family(fam):
        return None
    from dynsys.orbits import itinerary as B, locators as BL

    ctx = B._Maps(fam.map_at(p_start))
    sig = f"{fam.period}T:{fam.pattern}"
    a = p_start
    m = fam.m  # the branch's orbit closes within its m landings: a longer itinerary is another signature
    try:
        if ctx.itinerary(a, m).signature != sig:
            return None
        step = max(width, 1e-10)
        b = None
        for _ in range(64):  # bounded: the step doubles up to the reach
            c = a + direction * step
            if not c > 1.0:
                return None
            if ctx.itinerary(c, m).signature != sig:
                b = c
                break
            if abs(c - p_start) > _REFINE_REACH:
                return None
            a = c
            step *= 2.0
        if b is None:
            return None
        lo, hi = (a, b) if direction > 0 else (b, a)
        pt = BL.locate_transition(lo, hi, anchor="left" if direction > 0 else "right", _ctx=ctx)
    except (BL.LocateError, RuntimeError, ValueError):
        return None
    return pt


_ITINERARY_KINDS = {"loss-of-sticking": "loss-of-sticking", "onset-of-sticking": "onset-of-sticking",
                    "grazing": "grazing", "period-doubling": "flip", "saddle-node": "fold",
                    "complex-boundary": "pattern-change"}


def _refine_reset_event(fam, sp, direction):
    """``sp`` placed where ``_itinerary_event()`` locates it (unchanged if it does not)."""
    pt = _itinerary_event(fam, sp.parameter, abs(sp.interval[1] - sp.interval[0]), direction)
    if pt is None:
        return sp
    return dataclasses.replace(sp, kind=_ITINERARY_KINDS.get(pt.kind, sp.kind), parameter=pt.gamma,
                               interval=(pt.gamma - pt.uncertainty, pt.gamma + pt.uncertainty),
                               precision=2.0 * pt.uncertainty, located=pt.located, detail=_on_itinerary(pt))


def _classify(fam, u, ms, after, van, change=None):
    """(kind, detail, value) of a verified event at the valid end u: from the quantity that vanishes.

    ``van`` is ``_vanishing()``'s ``(key, value, ratio)`` or None (then the event is the
    change of the orbit's steps across the bracket, ``_pattern_change()``, or a change of
    pattern verified by the orbit that meets it past the event); ``after`` the pattern past it."""
    sig = f"{fam.period}T:{fam.pattern}"
    new = "C" in after and "C" not in fam.pattern
    gone = "C" in fam.pattern and "C" not in after and after != "?"
    if van is None and change is not None:
        i, a, b, what = change[:4]
        i = i % fam.m
        if what == "flight":
            return "grazing", (f"the flight from impact {i} of the {sig} orbit jumps across the event (a landing "
                               f"appears or vanishes: a flight grazes the plate); pattern after: {after}"), math.nan
        kinds = {("C", "I"): ("chatter-end", "stops chattering: its rebound's hops leave the plate"),
                 ("I", "C"): ("chatter-onset", "starts to chatter: its rebound's hops accumulate and stick"),
                 ("S", "I"): ("loss-of-sticking", "no longer sticks"), ("I", "S"): ("onset-of-sticking", "sticks"),
                 ("S", "C"): ("chatter-onset", "chatters"), ("C", "S"): ("chatter-end", "sticks without chatter")}
        kind, words = kinds.get((a, b), ("pattern-change", f"changes its step from {a} to {b}"))
        return kind, (f"impact {i} of the {sig} orbit {words} across the event (its step {a} -> {b}); pattern "
                      f"after: {after}"), math.nan
    if van is None:
        kind = "chatter-onset" if new else "chatter-end" if gone else "pattern-change"
        return kind, (f"the {sig} orbit changes its pattern (no window edge, landing velocity or flight gap of it "
                      f"vanishes; an orbit of pattern {after} meets it past the event)"), math.nan
    (what, i), value, _ = van
    letter = fam.pattern[i] if i < len(fam.pattern) else "?"
    then = "; past it the orbit chatters (its pattern gains C: the r > 0 form of an onset of sticking)" if new else ""
    if what == "gap" and len(after) == len(fam.pattern) and letter == "I" and after[i:i + 1] == "S":
        # the flight lands at the window start tau_s, where the plate's acceleration is -g: the gap's
        # double root is the landing reaching the take-off phase and the orbit sticks past it, the same
        # impacts, one more sticking phase: an onset of sticking (with drag the gap vanishes first)
        return "onset-of-sticking", (f"impact {i} of the {sig} orbit reaches the take-off phase tau_s (the flight "
                                     f"touches the plate there, least gap {value:.3g} g/ω² -> 0) and sticks; "
                                     f"pattern after: {after}"), value
    if what == "gap":
        return "grazing", (f"flight {i} of the {sig} orbit touches the plate tangentially inside the window (its "
                           f"least gap {value:.3g} g/ω² -> 0: a landing appears){then}; pattern after: {after}"), value
    if what == "velocity":
        return "grazing", (f"impact {i} of the {sig} orbit lands with zero relative velocity (w⁻ = {value:.3g} g/ω "
                           f"-> 0){then}; pattern after: {after}"), value
    if new or gone:
        kind = "chatter-onset" if new else "chatter-end"
        edge = "the take-off phase" if what == "tau_s" else "the window end"
        return kind, (f"impact {i} of the {sig} orbit reaches {edge} and its rebound {'starts' if new else 'stops'} "
                      f"to chatter; pattern after: {after}"), value
    if what == "tau_s":
        kind = "loss-of-sticking" if letter in "SC" else "onset-of-sticking"
    else:
        kind = "onset-of-sticking" if letter == "I" else "loss-of-sticking"
    edge = "the take-off phase tau_s" if what == "tau_s" else "the window end tau_e"
    w = float(u[1]) if i == 0 else float(ms.relative_velocity[i - 1])
    return kind, (f"impact {i} of the {sig} orbit reaches {edge} (w⁻ = {w:.6g} g/ω); pattern after: {after}"), value


def _classify_nonsmooth(fam, u, ms, after):
    """What vanishes at the valid end u of a nonsmooth event (steps ``ms``): (kind, detail, value).

    The smallest of the orbit's quantities (``_quantities()``, in their own units) when it is
    below 1e-6, else a pattern change (``after`` the pattern past the event, "?" if none)."""
    q = _quantities(fam, u, ms)
    key = min(q, key=lambda k: abs(q[k])) if q else None
    van = (key, q[key], 0.0) if key is not None and abs(q[key]) <= 1e-6 else None
    return _classify(fam, u, ms, after, van)
