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

import numpy as np

from dynsys.model.hybrid import reduce_phase, wrap_phase as _wrap
from dynsys.orbits.branch import LOCATE_RTOL, SpecialPoint
from dynsys.orbits.family import (_continuous, _correct, _corrected_at, _norm_F, _point_data, _point_data_at,
                                  _tangent)

__all__ = ["KNOWN_EVENTS"]

KNOWN_EVENTS = contextvars.ContextVar("dynsys_known_events", default=())
"""Nonsmooth events already located on the take-off itinerary in Γ (set by the r = 0 cascade for
the branches it follows: its table's points).  Each is a record with ``gamma``, ``kind``, ``before``,
``after``, ``uncertainty``, ``located`` and ``detail`` (:class:`dynsys.orbits.bifurcation.BifurcationPoint`).
A branch whose failed step brackets one of them checks it (``_at_known_event``) instead of
bisecting for it; the checks are the branch's own, so a point that is not the branch's end is
never taken."""

_KNOWN_KINDS = ("loss-of-sticking", "onset-of-sticking", "grazing")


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
        kind, detail, value = _classify_past(fam, ua, ms, cb, ev.gamma + direction * d)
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


def _classify_past(fam, ua, ms, cb, p_past):
    """What ends the branch at its valid end ``ua`` (steps ``ms``): (kind, detail, value) of
    ``_classify_nonsmooth()``, with the pattern on the far side (parameter ``p_past``) taken from
    the corrector's point there (``cb``, or None), else from the valid state stepped past the event."""
    past = None
    mp_b = fam.map_at(p_past)
    if mp_b is not None:
        past = mp_b.steps(float(ua[0]), float(ua[1]), fam.gamma_of(p_past), fam.m, jacobians=False)
    after = [x.kind for x in ((cb[3] if cb is not None else None), past) if x is not None and x.n]
    return _classify_nonsmooth(fam, ua, ms, next((k for k in after if k != fam.pattern), "?"))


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


def _locate_nonsmooth(run, fam, u, t, h, prev_ms, params):
    """Bisection on the arclength of where the branch's pattern or flights change; classified.

    ``[a, b]`` brackets the event in arclength from u (a: an orbit of the branch's
    pattern, continuous with the last point; b: none).  It is halved until its
    image in the parameter, ``|b - a| |t_p|``, is below :data:`LOCATE_RTOL` (or
    the arclength reaches rounding); the parameter at b is the corrector's point
    there when it exists (the same equations, another pattern), else the tangent
    extrapolation from a — either is within O((b - a)²) of the branch.
    """
    known = _at_known_event(run, fam, u, t, h, prev_ms, params)
    if known is not None:
        return known
    a, b = 0.0, h
    ca = None
    ms_a = prev_ms
    ua, ta = np.array(u, dtype=float), np.array(t, dtype=float)
    scale = LOCATE_RTOL * max(1.0, abs(float(u[2])))
    for _ in range(200):  # bounded: halving an arclength bracket to rounding
        if (b - a) * max(abs(float(ta[2])), 1e-12) <= scale or b - a <= 4e-16 * max(h, 1e-300):
            break
        mid = 0.5 * (a + b)
        # predict from the last valid point (short steps: the corrector stays on this branch)
        c = _corrected_at(fam, ua, ta, mid - a, params)
        if c is not None and fam.valid(c[3], c[0]) and _continuous(ms_a, c[3], mid - a):
            t_new = _tangent(c[2], ta)
            a, ca, ms_a = mid, c, c[3]
            ua = np.array(c[0], dtype=float)
            if t_new is not None:
                ta = t_new
        else:
            b = mid
    if ca is None:
        ms, mult = prev_ms, run.mult[-1]
    else:
        ms, mult = ca[3], _point_data(ca[2], ca[3])[0]
        if not _passes_smooth_event(run, ca, t):
            run.end_point = (ca, a)
    pa = float(ua[2])
    cb = _corrected_at(fam, ua, ta, b - a, params)
    pb_lin = pa + (b - a) * float(ta[2])
    pb = float(cb[0][2]) if (cb is not None and abs(float(cb[0][2]) - pb_lin) <= 10.0 * (b - a)) else pb_lin
    kind, detail, value = _classify_past(fam, ua, ms, cb, pb)
    width = abs(pb - pa)
    sp = SpecialPoint(kind=kind, index=len(run.u) - 1, parameter=pa, interval=tuple(sorted((pa, pb))),
                      precision=width, state=(float(ua[0]), float(ua[1])), multipliers=mult,
                      test_values=(value, math.nan), located=width <= 10.0 * scale, detail=detail)
    return _refine_reset_event(fam, sp, 1.0 if pb > pa else -1.0)


_REFINE_REACH = 1e-3
"""How far past a reset branch's last valid point the event is looked for (in Γ)."""


def _refine_reset_event(fam, sp, direction):
    """Locate a nonsmooth end of a branch that resets (its pattern has an ``S``, r = 0) on the itinerary.

    Such an orbit is the itinerary of the take-off phase (its state does not depend on
    where it started), which exists on both sides of the event: the event functions of
    :func:`dynsys.orbits.bifurcation.locate_transition` (a landing's distance to a
    window edge, a flight's minimum gap) change sign across it and are solved by
    brentq, so the point is located to rounding even where the corrector stops short
    (next to a grazing the branch's derivatives grow like 1/w⁻).  Otherwise (or if the
    itinerary does not bracket the event within :data:`_REFINE_REACH`) ``sp`` is
    returned unchanged.
    """
    if fam.parameter != "gamma" or fam.effects.restitution != 0.0 or "S" not in fam.pattern:
        return sp
    from dynsys.orbits import itinerary as B, locators as BL

    ctx = B._Maps(fam.map_at(sp.parameter))
    sig = f"{fam.period}T:{fam.pattern}"
    a = sp.parameter
    m = fam.m  # the branch's orbit closes within its m landings: a longer itinerary is another signature
    try:
        if ctx.itinerary(a, m).signature != sig:
            return sp
        step = max(abs(sp.interval[1] - sp.interval[0]), 1e-10)
        b = None
        for _ in range(64):  # bounded: the step doubles up to the reach
            c = a + direction * step
            if not c > 1.0:
                return sp
            if ctx.itinerary(c, m).signature != sig:
                b = c
                break
            a_new = c
            if abs(a_new - sp.parameter) > _REFINE_REACH:
                return sp
            a = a_new
            step *= 2.0
        if b is None:
            return sp
        lo, hi = (a, b) if direction > 0 else (b, a)
        pt = BL.locate_transition(lo, hi, anchor="left" if direction > 0 else "right", _ctx=ctx)
    except (BL.LocateError, RuntimeError, ValueError):
        return sp
    kinds = {"loss-of-sticking": "loss-of-sticking", "onset-of-sticking": "onset-of-sticking",
             "grazing": "grazing", "period-doubling": "flip", "saddle-node": "fold",
             "complex-boundary": "pattern-change"}
    return dataclasses.replace(sp, kind=kinds.get(pt.kind, sp.kind), parameter=pt.gamma,
                               interval=(pt.gamma - pt.uncertainty, pt.gamma + pt.uncertainty),
                               precision=2.0 * pt.uncertainty, located=pt.located, detail=_on_itinerary(pt))


def _classify_nonsmooth(fam, u, ms, after):
    """What vanishes at the valid end of a nonsmooth event: (kind, detail, value).

    ``after`` is the step pattern found just past the event ("?" if none)."""
    mp = fam.map_at(u[2])
    g = fam.gamma_of(u[2])
    ws, we = mp.takeoff_window(g)
    phases = [u[0]] + list(ms.phase[:-1])
    vels = [u[1]] + list(ms.relative_velocity[:-1])
    cand = []
    for i, (p, w) in enumerate(zip(phases, vels)):
        cand.append((abs(_wrap(p - ws)), "tau_s", i, _wrap(p - ws)))
        cand.append((abs(_wrap(p - we)), "tau_e", i, _wrap(p - we)))
        cand.append((abs(w), "velocity", i, w))
    dist, what, i, value = min(cand, key=lambda c: c[0])
    letter = fam.pattern[i] if i < len(fam.pattern) else "?"
    new = "C" in after and "C" not in fam.pattern
    gone = "C" in fam.pattern and "C" not in after and after != "?"
    then = {True: "; past it the orbit chatters (its pattern gains C: the r > 0 form of an onset of sticking)",
            False: ""}[new]
    if dist > 1e-6:
        # no impact of the orbit is at a window edge or lands with w⁻ = 0: a flight touches the
        # plate tangentially inside the window (a landing appears or vanishes)
        return "grazing", (f"a flight of the {fam.period}T:{fam.pattern} orbit touches the plate tangentially "
                           f"(a landing appears or vanishes){then}; pattern after: {after}"), math.nan
    if new or gone:
        kind = "chatter-onset" if new else "chatter-end"
        return kind, (f"impact {i} of the {fam.period}T:{fam.pattern} orbit reaches "
                      f"{'the take-off phase' if what == 'tau_s' else 'the window end' if what == 'tau_e' else 'zero velocity'}"
                      f" and its rebound {'starts' if new else 'stops'} to chatter; pattern after: {after}"), float(value)
    if what == "velocity" or abs(vels[i]) < 1e-6:
        return "grazing", (f"impact {i} of the {fam.period}T:{fam.pattern} orbit lands with zero relative "
                           f"velocity ({'at the window end' if what == 'tau_e' else 'grazing'}); pattern after: "
                           f"{after}"), float(vels[i])
    if what == "tau_s":
        kind = "loss-of-sticking" if letter in "SC" else "onset-of-sticking"
    else:
        kind = "onset-of-sticking" if letter == "I" else "loss-of-sticking"
    edge = "the take-off phase tau_s" if what == "tau_s" else "the window end tau_e"
    return kind, (f"impact {i} of the {fam.period}T:{fam.pattern} orbit reaches {edge} (w⁻ = {vels[i]:.6g} g/ω); "
                  f"pattern after: {after}"), float(value)


