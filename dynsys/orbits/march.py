"""The march of a continuation: pseudo-arclength steps of one branch segment, its smooth events located.

``_march()`` follows one segment of one step pattern from a point along its tangent
(tangent predictor, Newton corrector with the arclength condition, step control) until an
end: the range, a located nonsmooth event (:mod:`dynsys.orbits.events`), ``stop_at``, the
bounds (``max_steps``, the deadline) or a corrector failure that no event explains.  On the
way it watches the test functions and locates folds (refined on their own equations: the
residual bounds the error), flips, Neimark-Sacker points and the branch point of a doubled
branch (``_locate_smooth()``, ``_refine_fold()``, ``_branch_point()``).  The assembly of
segments into one :class:`~dynsys.orbits.branch.Branch`, the switching at events and flips,
and the public :func:`dynsys.orbits.continuation.continue_orbit` are in
:mod:`dynsys.orbits.continuation`, which imports this module (never the other way).

Units: Γ dimensionless, r dimensionless, phases rad, velocities g/ω.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from dynsys._validate import ParameterError
from dynsys.model.hybrid import reduce_phase, wrap_phase as _wrap
from dynsys.orbits.branch import LOCATE_RTOL, SpecialPoint
from dynsys.orbits.events import _at_known_event, _locate_nonsmooth
from dynsys.orbits.family import (_Augmented, _continuous, _correct, _corrected_at, _point_data, _point_data_at,
                                  _strayed, _tangent)

__all__: list[str] = []


MAX_RESCUES: int = 16
"""Bound on the resumptions of one march past a failed corrector (each from the branch's orbit found
by Newton at fixed p past the failure, ``dynsys.orbits.events._natural_end()``)."""


class _Run:
    """One direction of a segment's march: the points, the special points, the end."""

    def __init__(self, fam, params, lo, hi, deadline, stop_at, flip_ref=None):
        self.fam, self.params, self.lo, self.hi = fam, params, lo, hi
        self.deadline, self.stop_at = deadline, stop_at
        self.flip_ref = flip_ref  # the parent's flip a doubled segment was switched at (its branch point)
        self.u, self.mult, self.stab, self.iters, self.steps, self.fold, self.flip = [], [], [], [], [], [], []
        self.imp_ph, self.imp_w = [], []
        self.special = []
        self.end_point = None  # (corrector tuple, arclength) of a located end's valid side, added with its event
        self.end, self.message = "steps", ""
        self.t_end = None  # the tangent at the last point (the direction the march went)

    def out_of_time(self) -> bool:
        """Whether the march's deadline (``time.monotonic()``) has passed."""
        return self.deadline is not None and time.monotonic() > self.deadline

    def add(self, u, J, ms, it, h):
        self.last = pd = _point_data(J, ms)
        mult, fold, flip, _, _ = pd
        self.u.append(np.array(u))
        self.mult.append(np.asarray(mult, dtype=complex))
        self.stab.append(bool(max(abs(complex(z)) for z in mult) < 1.0))
        self.iters.append(it)
        self.steps.append(h)
        self.fold.append(fold)
        self.flip.append(flip)
        # every impact of the orbit: the steps' ends (rolled at assembly: the last is the first)
        self.imp_ph.append(ms.phase[: self.fam.m])
        self.imp_w.append(ms.relative_velocity[: self.fam.m])


def _end_at(run, sp):
    """``sp`` with the branch's last point at the event added first (the located end's valid side,
    within the event's precision of it), when its locator kept one; the special point then follows it."""
    end, run.end_point = run.end_point, None
    if end is None:
        return sp
    c, s = end
    run.add(c[0], c[2], c[3], c[4], s)
    return dataclasses.replace(sp, index=len(run.u) - 1)


def _march(fam, u0, t0, direction, params, lo, hi, deadline, stop_at, flip_ref=None, parent_flip=None) -> _Run:
    """Pseudo-arclength from u0 along direction·t0 until an end (bounded by max_steps).

    ``parent_flip(fam, sp, reach)`` locates the flip of the half-period orbit at a doubled
    branch's vertex (it continues that orbit: :mod:`dynsys.orbits.continuation` passes it, so
    that this module does not import the continuation above it); None: the vertex is located here."""
    run = _Run(fam, params, lo, hi, deadline, stop_at, flip_ref)
    run.parent_flip = parent_flip
    ev = fam.evaluate((u0[0], u0[1]), u0[2])
    if ev is None or not fam.valid(ev[2], u0):
        run.end, run.message = "newton", "the start is not an orbit of the branch's pattern"
        return run
    F, J, ms = ev
    run.add(u0, J, ms, 0, 0.0)
    t = _tangent(J, direction * t0)
    if t is None:
        run.end, run.message = "newton", "the tangent is undefined at the start (singular Jacobian)"
        return run
    run.t_end = t
    u = np.array(u0, dtype=float)
    prev_ms = ms
    h = params.ds
    h_failed = None  # the first step size that failed from u (a singularity ahead: an event)
    rescues = 0  # resumptions past a failed corrector (Newton at fixed p found the orbit there)
    for _ in range(params.max_steps):
        if run.out_of_time():
            run.end = "time"
            return run
        pred = u + h * t
        pred[0] = reduce_phase(pred[0])[1]
        # the range: stop exactly at its end
        if not lo <= pred[2] <= hi:
            bound = hi if pred[2] > hi else lo
            if abs(u[2] - bound) <= LOCATE_RTOL * max(1.0, abs(bound)):
                run.end = "range"
                return run
            frac = (bound - u[2]) / (pred[2] - u[2])
            h_b = h * min(max(frac, 0.0), 1.0)
            pred = u + h_b * t
            pred[0] = reduce_phase(pred[0])[1]
            pred[2] = bound
            c = _correct(fam, pred, None, params.newton_tol, params.newton_max_iter)
            if c is not None and fam.valid(c[3], c[0]) and _continuous(prev_ms, c[3], h_b) and not _strayed(
                    c[0], pred, max(h_b, abs(bound - u[2]))):
                if _smooth_events(run, fam, u, t, h_b, c, params):
                    return run
                run.add(c[0], c[2], c[3], c[4], h_b)
                run.special.append(_range_point(run, c, t))
                run.end = "range"
                return run
            h *= 0.5
            if h < params.ds_min:
                run.end, run.message = "newton", f"no orbit of the branch at its range end p = {bound!r}"
                return run
            continue
        c = _correct(fam, pred, t, params.newton_tol, params.newton_max_iter)
        if c is not None and _strayed(c[0], pred, h):
            c = None  # converged to another solution of the same equations (another branch): a smaller step
        if c is None:
            if h_failed is None:
                h_failed = h
                # the first failure from u: a known event within the step is checked before the halving
                # creeps up on it (next to a grazing the steps shrink as the derivatives grow like 1/w⁻)
                sp = _at_known_event(run, fam, u, t, h, prev_ms, params)
                if sp is not None:
                    run.special.append(_end_at(run, dataclasses.replace(sp, tangent=tuple(float(x) for x in t))))
                    run.end, run.message = "event", sp.detail
                    return run
            h *= 0.5
            if h < params.ds_min:
                # the branch runs into a singularity (at a grazing the landing velocity, and with it
                # the map's derivatives' denominator, goes to zero) or the corrector fails: an event
                # only where one is located and verified (dynsys.orbits.events)
                sp, why, rescue = _locate_nonsmooth(run, fam, u, t, h_failed, prev_ms, params)
                if sp is not None:
                    run.special.append(_end_at(run, sp))
                    run.end, run.message = "event", sp.detail
                    return run
                if run.out_of_time():
                    run.end = "time"  # the budget, not the corrector, ended it
                    return run
                if rescue is None or rescues >= MAX_RESCUES:
                    run.end, run.message = "newton", why + (f" ({rescues} resumptions)" if rescues else "")
                    return run
                c = rescue  # the branch goes on: resume from its orbit past the failure (Newton at fixed p)
                rescues += 1
                h = float(np.linalg.norm(np.asarray(c[0]) - u)) or params.ds_min
            else:
                continue
        u_new, F, J, ms, it = c
        if not fam.valid(ms, u_new) or not _continuous(prev_ms, ms, h):
            # a nonsmooth event between u and the predicted point: locate it, verify it and end here
            sp, why, rescue = _locate_nonsmooth(run, fam, u, t, h, prev_ms, params)
            if sp is not None:
                run.special.append(_end_at(run, sp))
                run.end, run.message = "event", sp.detail
                return run
            if run.out_of_time():
                run.end = "time"
                return run
            if rescue is not None and rescues < MAX_RESCUES:
                c = rescue
                rescues += 1
                u_new, F, J, ms, it = c
            else:
                # no event: the step landed on another pattern without one in between; a smaller step
                h *= 0.5
                if h < params.ds_min:
                    run.end, run.message = "newton", why
                    return run
                continue
        t_new = _tangent(J, t)
        if t_new is None:
            run.end, run.message = "newton", "the tangent is undefined (singular Jacobian)"
            return run
        if _smooth_events(run, fam, u, t, h, c, params, t_new):
            return run
        run.add(u_new, J, ms, it, h)
        u, t, prev_ms = u_new, t_new, ms
        run.t_end = t
        h_failed = None
        h = min(h * params.growth, params.ds_max) if it <= 3 else (h * 0.7 if it >= 6 else h)
        h = max(h, params.ds_min)
    run.end = "steps"
    return run


def _range_point(run, c, t=None):
    u, F, J, ms, it = c
    mult = _point_data(J, ms)[0]
    tan = _tangent(J, t)
    return SpecialPoint(kind="range-end", index=len(run.u) - 1, parameter=float(u[2]), interval=(float(u[2]),
                        float(u[2])), precision=0.0, state=(float(u[0]), float(u[1])), multipliers=mult,
                        test_values=(math.nan, math.nan), detail="the end of the requested parameter range",
                        tangent=() if tan is None else tuple(float(x) for x in tan))


def _smooth_events(run, fam, u, t, h, c, params, t1=None) -> bool:
    """Detect and locate fold / flip / Neimark-Sacker / branch point between u (s = 0) and the new point (s = h).

    A fold shows as a sign change of det(M - I) or of the tangent's parameter
    component.  Where a period-2m' branch turns next to the orbit of half its period
    (det(M - I) only touches zero there) it is a **branch point**: the vertex where the
    doubled branch meets its parent at the parent's flip; the march ends there with the
    vertex as its last point.  Returns True if the branch stops here (``stop_at`` or a
    branch point).
    """
    if not params.detect:
        return False
    u1, F1, J1, ms1, _ = c
    _, fold0, flip0, det0, cplx0 = _point_data_at(run)
    mult1, fold1, flip1, det1, cplx1 = _point_data(J1, ms1)
    stop = False
    turn = t1 is not None and t[2] * t1[2] < 0.0
    for kind, a, b, idx in (("fold", fold0, fold1, 1), ("flip", flip0, flip1, 2),
                            ("neimark-sacker", det0 - 1.0 if cplx0 else math.nan,
                             det1 - 1.0 if cplx1 else math.nan, 3)):
        changes = math.isfinite(a) and math.isfinite(b) and a * b <= 0.0 and not (a == 0.0 and b == 0.0)
        vertex = kind == "fold" and fam.m % 2 == 0 and (turn or changes) and _near_doubled(fam, u, 0.05)
        if vertex:
            sp, cv = _locate_smooth(run, fam, u, t, h, "branch-point", 4 if turn else 1, params)
            # next to the vertex the doubled orbit is the half-period one run twice to O(sqrt(p - p*)): the
            # tangent's root locates it only to ~1e-5 in the state (the Jacobian is rank-deficient there)
            if cv is None or _near_doubled(fam, cv[0], 1e-3):
                sp, point = _branch_point(run, fam, sp, h * abs(float(t[2])), cv)
                if point is not None:
                    run.add(point[0], point[2], point[3], point[4], float(np.linalg.norm(point[0] - u)))
                sp = dataclasses.replace(sp, index=max(len(run.u) - 2, 0) if point is not None else len(run.u) - 1)
                run.special.append(sp)
                run.end, run.message = "branch-point", sp.detail
                return True
        if kind == "fold" and turn and not changes:
            sp, _ = _locate_smooth(run, fam, u, t, h, kind, 4, params)  # the tangent's p-component
        elif changes:
            sp, _ = _locate_smooth(run, fam, u, t, h, kind, idx, params)
        else:
            continue
        if sp is None:
            continue
        run.special.append(sp)
        if run.stop_at and kind in run.stop_at:
            run.add(u1, J1, ms1, c[4], h)
            run.end, run.message = "stop", f"stopped at the {kind} (stop_at)"
            stop = True
    return stop


def _branch_point(run, fam, sp, reach, cv=None):
    """The branch point at the vertex ``sp`` of a doubled branch, at the parent's flip: ``(sp, point)``.

    A doubled segment switched at a flip knows it (``run.flip_ref``); otherwise the flip of the
    half-period orbit is located on its own branch continued over the vertex's neighbourhood.
    The point is the flip's orbit run twice (the doubled family's orbit there: the join of the
    two branches), else the vertex located here (``cv``); the precision bounds both the
    flip's and its distance to the vertex located on this branch."""
    detail = (f"branch point: the {fam.period}T:{fam.pattern} branch turns where its orbit is the period-"
              f"{fam.period // 2} orbit run twice, at that orbit's flip (a multiplier of it passes -1)")
    ref = run.flip_ref
    if ref is not None and abs(ref.parameter - sp.parameter) > 10.0 * reach + 1e-6:
        ref = None  # another vertex than the flip this segment was switched at
    if ref is None:
        ref = run.parent_flip(fam, sp, reach) if getattr(run, "parent_flip", None) else None
        where = "located on the half-period branch" if ref is not None else "not located on the half-period branch"
    else:
        where = "the parent's flip it was switched at"
    if ref is None:
        return dataclasses.replace(sp, kind="branch-point", located=False, detail=f"{detail} ({where})"), cv
    # the branch point is the parent's flip (there the doubled orbit collapses onto the parent's run
    # twice); the vertex located on this branch checks it to its own noise (~sqrt(eps) in the state)
    gap = abs(ref.parameter - sp.parameter)
    prec = ref.precision
    point = cv
    x = np.array([ref.state[0], ref.state[1], ref.parameter], dtype=float)
    ev = fam.evaluate((x[0], x[1]), x[2])
    mult = sp.multipliers
    if ev is not None and fam.valid(ev[2], x):
        point = (x, ev[0], ev[1], ev[2], 0)
        mult = _point_data(ev[1], ev[2])[0]
    sp = dataclasses.replace(sp, kind="branch-point", parameter=ref.parameter, state=(float(x[0]), float(x[1])),
                             interval=(ref.parameter - prec, ref.parameter + prec), precision=prec, multipliers=mult,
                             located=ref.located and gap <= 1e-6 * max(1.0, abs(ref.parameter)),
                             detail=f"{detail} ({where}; the vertex on this branch at {sp.parameter!r})")
    return sp, point


def _is_doubled(fam, sp) -> bool:
    """Is the orbit at ``sp`` (2m' steps) the m'-step orbit run twice (to 1e-6 rad)?"""
    return _near_doubled(fam, (sp.state[0], sp.state[1], sp.parameter), 1e-6)


def _near_doubled(fam, u, tol) -> bool:
    """Is the 2m'-step orbit at u = (φ, w⁻, p) within ``tol`` (rad) of the m'-step orbit run twice?"""
    mp = fam.map_at(u[2])
    if mp is None:
        return False
    h = fam.m // 2
    ms = mp.steps(float(u[0]), float(u[1]), fam.gamma_of(u[2]), fam.m, jacobians=False)
    if not ms.ok:
        return False
    d = abs(_wrap(float(ms.phase[h - 1]) - u[0]))
    if fam.effects.restitution > 0.0:
        d = max(d, abs(float(ms.relative_velocity[h - 1]) - u[1]))
    return d < tol


def _test_value(idx, J, ms, t_prev=None):
    if idx == 4:
        t = _tangent(J, t_prev)
        return math.nan if t is None else float(t[2])
    _, fold, flip, det, cplx = _point_data(J, ms)
    if idx == 1:
        return fold
    if idx == 2:
        return flip
    return det - 1.0 if cplx else math.nan


_DETAILS = {"fold": "a multiplier reaches +1: the branch turns (a saddle-node of orbits)",
            "flip": "a multiplier passes -1: an orbit of twice the period branches off",
            "neimark-sacker": "a complex pair of multipliers crosses the unit circle",
            "branch-point": "the branch turns"}


def _locate_smooth(run, fam, u, t, h, kind, idx, params):
    """brentq on the arclength of a test function's sign change: ``(SpecialPoint, corrector tuple)``.

    The precision is the bracket's image in the parameter plus the parameter error the
    corrector's residual leaves (one Newton step's p-component); a fold is refined by
    Newton on its own equations (``_refine_fold()``), whose residual bounds its error.
    A point that cannot be located is returned with ``located=False`` and no tuple."""
    def not_located(why):  # the step's bracket, said as a detection without a location
        return SpecialPoint(kind=kind, index=len(run.u) - 1, parameter=float(u[2]), interval=(float(u[2]),
                            float(u[2] + h * t[2])), precision=abs(h * t[2]), state=(float(u[0]), float(u[1])),
                            multipliers=run.mult[-1], test_values=(math.nan, math.nan), located=False,
                            detail=f"{kind} detected, not located: {why}",
                            tangent=tuple(float(x) for x in t)), None

    if run.out_of_time():  # before scipy.optimize's first import (0.3-0.9 s, not stoppable)
        return not_located("the wall-clock budget ran out before it was located")
    from scipy.optimize import brentq

    cache = {}

    def f(s):
        if run.out_of_time():  # each evaluation is a corrector solve: the locator ends on the march's deadline
            raise _LocateFailed("the wall-clock budget ran out while it was being located")
        c = _corrected_at(fam, u, t, s, params)
        if c is None or not fam.valid(c[3], c[0]):
            raise _LocateFailed(f"no branch point at arclength {s!r} while locating a {kind}")
        cache[s] = c
        return _test_value(idx, c[2], c[3], t)

    tol_s = max(LOCATE_RTOL * max(1.0, abs(u[2])) / max(abs(t[2]), 1e-3), 4e-16 * h)
    try:
        fa, fb = f(0.0), f(h)
        if fa == 0.0:
            s = 0.0
        elif fb == 0.0:
            s = h
        else:
            s = brentq(f, 0.0, h, xtol=tol_s, rtol=8.9e-16, maxiter=100)
            f(s)
        # the bracket in p: the root in s lies within s ± tol_s
        ends = [cache[s][0][2]]
        for q in (max(s - tol_s, 0.0), min(s + tol_s, h)):
            if q not in cache:
                f(q)
            ends.append(cache[q][0][2])
    except (_LocateFailed, ValueError) as exc:
        return not_located(exc)
    c = cache[s]
    uc = np.array(c[0], dtype=float)
    lo_p, hi_p = float(min(ends)), float(max(ends))
    tan = _tangent(c[2], t)
    p, prec, state = float(uc[2]), (hi_p - lo_p) + _residual_shift(c, tan), (float(uc[0]), float(uc[1]))
    located = True
    if kind == "fold":
        ref = _refine_fold(fam, uc, params)
        if ref is not None:
            (x0, x1, p_ref), bound = ref
            # the bracket of the sign change holds the fold; the refined root is the error bound's centre
            p, state, prec = p_ref, (x0, x1), bound
            lo_p, hi_p = p - prec, p + prec
        else:
            # the bracket in p collapses at a turning point: bound by the arclength bracket and the branch's
            # curvature there (|p - p*| <= |t_p| tol_s + κ tol_s²), plus the residual's shift
            kappa = 1.0
            prec = abs(float(t[2])) * tol_s + kappa * tol_s * tol_s + _residual_shift(c, tan)
            lo_p, hi_p = p - prec, p + prec
    mult = _point_data(c[2], c[3])[0]
    return SpecialPoint(kind=kind, index=len(run.u) - 1, parameter=p, interval=(lo_p, hi_p),
                        precision=prec, state=state, multipliers=mult, test_values=(float(fa), float(fb)),
                        detail=_DETAILS[kind], located=located,
                        tangent=() if tan is None else tuple(float(x) for x in tan)), c


def _residual_shift(c, tan) -> float:
    """|Δp| of one more Newton step from the corrected point ``c`` (its residual's shift of the parameter)."""
    u, F, J, ms, it = c
    if tan is None:
        return 0.0
    A = np.vstack([J, tan])
    try:
        d = np.linalg.solve(A, np.array([-F[0], -F[1], 0.0]))
    except np.linalg.LinAlgError:
        return 0.0
    return float(abs(d[2])) if np.isfinite(d[2]) else 0.0


_EPS = 2.220446049250313e-16


def _refine_fold(fam, u, params):
    """The fold near u by Newton on (G, det(M - I)) = 0 with the other parameters held, and its error bound.

    Returns ``((φ, w⁻, p), bound)`` or None.  The bound is the parameter component of the
    linearised distance to the exact root, |(J⁻¹ (R + ε))_p|: R the residual left, ε the
    rounding of the computed equations (64 eps·(1 + ‖M‖) in G, 64 eps·(1 + ‖M‖)² in the
    determinant, each relative to its scale); at a fold the bracket of a sign change in p
    collapses (p is extremal along the branch), so this is what bounds the error."""
    eff = fam.effects
    if fam.parameter == "gamma":
        other = "drag" if eff.drag is not None else "restitution"
        q = eff.drag.coefficient if other == "drag" else eff.restitution
        u4, fixed, ip = [float(u[0]), float(u[1]), float(u[2]), q], 3, 2
    else:
        other = fam.parameter
        u4, fixed, ip = [float(u[0]), float(u[1]), float(fam.gamma), float(u[2])], 2, 3
    try:
        aug = _Augmented("fold", eff, fam.engine_spec, fam.pattern, fam.period, other)
        c = aug.correct(np.array(u4), None, params, fixed=fixed)
    except (ParameterError, ValueError, ArithmeticError, np.linalg.LinAlgError):
        return None
    if c is None or not aug.valid(c[3], c[0]):
        return None
    us, R, J, ms, it = c
    free = [i for i in range(4) if i != fixed]
    try:
        row = np.linalg.inv(J[:, free])[free.index(ip)]
    except np.linalg.LinAlgError:
        return None
    Mn = float(np.max(np.abs(ms.monodromy)))
    g = float(us[2])
    floor = np.array([64 * _EPS * (1.0 + Mn) * max(1.0, abs(float(us[0]))),
                      64 * _EPS * (1.0 + Mn) * max(1.0, abs(float(us[1])), g),
                      64 * _EPS * (1.0 + Mn) ** 2])
    bound = float(abs(row @ R) + np.abs(row) @ floor)
    if not math.isfinite(bound) or abs(float(us[ip]) - float(u[2])) > 1e-6 * max(1.0, abs(float(u[2]))):
        return None  # Newton went elsewhere (another fold of the same pattern)
    return (float(us[0]), float(us[1]), float(us[ip])), bound


class _LocateFailed(RuntimeError):
    pass


# -----------------------------------------------------------------------------
# the entry point
# -----------------------------------------------------------------------------
