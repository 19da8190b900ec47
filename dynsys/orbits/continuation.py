"""Continuation of periodic orbits: branches through folds, bifurcations on branches, switching.

A periodic orbit of the impact map of m steps and n plate cycles solves

    G(x, p) = P^m(x; p) - x = 0,      x = (φ, w⁻), p = Γ, r or the drag coefficient

(phase wrapped; :mod:`dynsys.orbits.returnmap`).  With p free the solutions form
curves — *branches* — that :func:`continue_orbit` follows by pseudo-arclength
continuation (Keller; as AUTO-07p, COCO, BifurcationKit.jl): a tangent predictor
``u + h t`` (t the null vector of the 2×3 Jacobian ``[M - I | ∂P^m/∂p]``, its
two rows' cross product), a Newton corrector on ``G = 0`` with the arclength
condition ``t·(u - u_pred) = 0``, and step-size control.  It passes folds
(turning points in p) and follows unstable orbits.  Every derivative is the
engine's: the kernel's closed-form step derivatives, heyoka's variational
equations.

Events on a branch
------------------
Between consecutive points the test functions are watched and a sign change is
located by ``brentq`` on the arclength (each evaluation a corrector solve):

* **fold** — ``det(M - I)`` (a multiplier +1; the tangent's p-component turns);
* **flip** — ``det(M + I)`` (a multiplier -1: an orbit of twice the period is born);
* **Neimark-Sacker** — ``det M - 1`` while the multipliers are a complex pair.

The map is only piecewise smooth: a branch *ends* where its step pattern or its
flights change discontinuously — a landing reaches an edge of the take-off window
(loss or onset of sticking), a landing's relative velocity or a flight's
minimum gap reaches zero (grazing), a rebound begins or stops to chatter.  There
the corrector finds no orbit of the same pattern; the event is bracketed by
bisection on the arclength to :data:`LOCATE_RTOL` in p, identified by the
quantity that vanishes at its valid end (the edge distance, the landing
velocity, the minimum gap), and reported as a special point with the bracket.
:func:`switch_at_flip` (and the cascades) start the next branch at a flip
(branch switching).

Branches are data (BifurcationKit's ``ContResult``): :class:`Branch` holds
columnar points, special points with their test-function values and the bracket
of the located parameter, the :class:`ContinuationParameters` record and the
algorithm.  Units: Γ dimensionless, r dimensionless, phases rad, velocities g/ω.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from dynsys._budget import as_budget
from dynsys._validate import ParameterError, check_choice, check_finite, check_positive_int
from dynsys.config.effects import Effects
from dynsys.model.hybrid import reduce_phase, wrap_phase as _wrap
from dynsys.model.records import Status, worst_status
from dynsys.orbits.branch import (BRANCH_ENDS, LOCATE_RTOL, PARAMETERS, SPECIAL_KINDS, Branch,  # noqa: F401
                                  ContinuationParameters, SpecialPoint)
from dynsys.orbits.events import (KNOWN_EVENTS, _at_known_event, _classify_nonsmooth,  # noqa: F401
                                  _locate_nonsmooth)
from dynsys.orbits.family import (CORRECTOR_REACH, _continuous, _correct, _corrected_at, _Family,  # noqa: F401
                                  _norm_F, _point_data, _point_data_at, _strayed, _tangent)


__all__ = [
    "PARAMETERS",
    "ContinuationParameters",
    "SpecialPoint",
    "Branch",
    "continue_orbit",
    "switch_at_flip",
    "CensusBranches",
    "census_branches",
    "LOCATE_RTOL",
    "SPECIAL_KINDS",
    "BRANCH_ENDS",
]


class _Run:
    """One direction of a continuation: the points, the special points, the end."""

    def __init__(self, fam, params, lo, hi, deadline, stop_at):
        self.fam, self.params, self.lo, self.hi = fam, params, lo, hi
        self.deadline, self.stop_at = deadline, stop_at
        self.u, self.mult, self.stab, self.iters, self.steps, self.fold, self.flip = [], [], [], [], [], [], []
        self.imp_ph, self.imp_w = [], []
        self.special = []
        self.end_point = None  # (corrector tuple, arclength) of a located end's valid side, added with its event
        self.end, self.message = "steps", ""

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


def _march(fam, u0, t0, direction, params, lo, hi, deadline, stop_at) -> _Run:
    """Pseudo-arclength from u0 along direction·t0 until an end (bounded by max_steps)."""
    run = _Run(fam, params, lo, hi, deadline, stop_at)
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
    u = np.array(u0, dtype=float)
    prev_ms = ms
    h = params.ds
    h_failed = None  # the first step size that failed from u (a singularity ahead: an event)
    for _ in range(params.max_steps):
        if deadline is not None and time.monotonic() > deadline:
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
            if c is not None and fam.valid(c[3], c[0]) and _continuous(prev_ms, c[3], h_b):
                if _smooth_events(run, fam, u, t, h_b, c, params):
                    return run
                run.add(c[0], c[2], c[3], c[4], h_b)
                run.special.append(_range_point(run, c))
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
                    run.special.append(_end_at(run, sp))
                    run.end, run.message = "event", sp.detail
                    return run
            h *= 0.5
            if h < params.ds_min:
                # the branch runs into a singularity (at a grazing the landing velocity, and with it
                # the map's derivatives' denominator, goes to zero): locate where it stops existing
                sp = _locate_nonsmooth(run, fam, u, t, h_failed, prev_ms, params)
                if sp.kind != "pattern-change":
                    run.special.append(_end_at(run, sp))
                    run.end, run.message = "event", sp.detail
                else:
                    run.end = "newton"
                    run.message = f"the corrector failed at the smallest step {params.ds_min:g} from p = {u[2]!r}"
                return run
            continue
        u_new, F, J, ms, it = c
        if not fam.valid(ms, u_new) or not _continuous(prev_ms, ms, h):
            # a nonsmooth event between u and the predicted point: locate it and end here
            sp = _locate_nonsmooth(run, fam, u, t, h, prev_ms, params)
            run.special.append(_end_at(run, sp))
            run.end = "event"
            run.message = sp.detail
            return run
        t_new = _tangent(J, t)
        if t_new is None:
            run.end, run.message = "newton", "the tangent is undefined (singular Jacobian)"
            return run
        if _smooth_events(run, fam, u, t, h, c, params, t_new):
            return run
        run.add(u_new, J, ms, it, h)
        u, t, prev_ms = u_new, t_new, ms
        h_failed = None
        h = min(h * params.growth, params.ds_max) if it <= 3 else (h * 0.7 if it >= 6 else h)
        h = max(h, params.ds_min)
    run.end = "steps"
    return run



def _range_point(run, c):
    u, F, J, ms, it = c
    mult = _point_data(J, ms)[0]
    return SpecialPoint(kind="range-end", index=len(run.u) - 1, parameter=float(u[2]), interval=(float(u[2]),
                        float(u[2])), precision=0.0, state=(float(u[0]), float(u[1])), multipliers=mult,
                        test_values=(math.nan, math.nan), detail="the end of the requested parameter range")


def _smooth_events(run, fam, u, t, h, c, params, t1=None) -> bool:
    """Detect and locate fold / flip / Neimark-Sacker between u (s = 0) and the new point (s = h).

    A fold shows as a sign change of det(M - I) or of the tangent's parameter
    component (a turning point where det(M - I) only touches zero, e.g. the vertex
    of a period-doubled branch at the flip it is born in).  Returns True if the
    branch stops here (``stop_at``, or the vertex where a period-2m branch meets the
    period-m orbit it doubles).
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
        if kind == "fold" and turn and not changes and fam.m % 2 == 0 and _near_doubled(fam, u, 0.05):
            # a turning point where det(M - I) only touches zero, next to the orbit of half the
            # period: the vertex of a doubled branch at the flip it is born in
            sp = _parent_flip(fam, SpecialPoint(kind="fold", index=len(run.u) - 1, parameter=float(u[2]),
                                                interval=(float(u[2]), float(u1[2])), precision=abs(h * t[2]),
                                                state=(float(u[0]), float(u[1])), multipliers=run.mult[-1],
                                                test_values=(math.nan, math.nan)), 2.0 * h)
            run.special.append(sp)
            run.end, run.message = "event", sp.detail
            return True
        if kind == "fold" and turn and not changes:
            sp = _locate_smooth(run, fam, u, t, h, kind, 4, params)  # the tangent's p-component
        elif changes:
            sp = _locate_smooth(run, fam, u, t, h, kind, idx, params)
        else:
            continue
        if sp is None:
            continue
        if kind == "fold" and fam.m % 2 == 0 and _is_doubled(fam, sp):
            # the vertex of a period-doubled branch: it meets the orbit of half its period there,
            # at that orbit's flip, which is located on the half-period branch
            sp = _parent_flip(fam, sp, h * abs(float(t[2])))
            run.special.append(sp)
            run.add(u1, J1, ms1, c[4], h)
            run.end, run.message = "event", sp.detail
            return True
        run.special.append(sp)
        if run.stop_at and kind in run.stop_at:
            run.add(u1, J1, ms1, c[4], h)
            run.end, run.message = "stop", f"stopped at the {kind} (stop_at)"
            stop = True
    return stop


def _parent_flip(fam, sp, reach):
    """The flip of the half-period orbit next to the vertex ``sp`` of a doubled branch, located on its branch."""
    half = fam.m // 2
    detail = (f"the {fam.period}T:{fam.pattern} branch turns where its orbit is the period-{fam.period // 2} "
              "orbit run twice: the flip it is born in (a multiplier of that orbit passes -1)")
    parent = _Family(fam.parameter, fam.gamma, fam.effects, fam.engine_spec, fam.pattern[:half], fam.period // 2,
                     half)
    orb = parent.solve_at(sp.state, sp.parameter)
    if orb is not None:
        p0 = sp.parameter
        lo, hi = p0 - 2.0 * reach - 1e-6, p0 + 2.0 * reach + 1e-6
        if fam.parameter == "gamma":
            lo = max(lo, 1.0 + 1e-12)
        st = ContinuationParameters(ds=max(reach / 20.0, 1e-9), ds_min=1e-13, ds_max=max(reach / 4.0, 1e-8))
        try:
            br = continue_orbit(orb, fam.parameter, (lo, hi), settings=st, engine=fam.engine_spec)
        except ParameterError:
            br = None
        flips = [] if br is None else br.of_kind("flip")
        if flips:
            f = min(flips, key=lambda q: abs(q.parameter - p0))
            return dataclasses.replace(f, index=sp.index, detail=detail + " (located on the half-period branch)")
    return dataclasses.replace(sp, kind="flip", located=False, detail=detail + " (not located on the half-period "
                                                                               "branch: the vertex's bracket)")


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




def _locate_smooth(run, fam, u, t, h, kind, idx, params):
    """brentq on the arclength of a test function's sign change: a SpecialPoint (or None)."""
    from scipy.optimize import brentq

    cache = {}

    def f(s):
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
        return SpecialPoint(kind=kind, index=len(run.u) - 1, parameter=float(u[2]), interval=(float(u[2]),
                            float(u[2] + h * t[2])), precision=abs(h * t[2]), state=(float(u[0]), float(u[1])),
                            multipliers=run.mult[-1], test_values=(math.nan, math.nan), located=False,
                            detail=f"{kind} detected, not located: {exc}")
    c = cache[s]
    p = float(c[0][2])
    lo_p, hi_p = float(min(ends)), float(max(ends))
    mult = _point_data(c[2], c[3])[0]
    details = {"fold": "a multiplier reaches +1: the branch turns (a saddle-node of orbits)",
               "flip": "a multiplier passes -1: an orbit of twice the period branches off",
               "neimark-sacker": "a complex pair of multipliers crosses the unit circle"}
    return SpecialPoint(kind=kind, index=len(run.u) - 1, parameter=p, interval=(lo_p, hi_p),
                        precision=hi_p - lo_p, state=(float(c[0][0]), float(c[0][1])), multipliers=mult,
                        test_values=(float(fa), float(fb)), detail=details[kind])


class _LocateFailed(RuntimeError):
    pass


# -----------------------------------------------------------------------------
# the entry point
# -----------------------------------------------------------------------------


def _range_around(to, p0: float, what: str) -> tuple[float, float]:
    """The range ``to`` (a pair, or one end with ``p0`` the other) as (lo, hi), checked to contain ``p0``."""
    if isinstance(to, (int, float)):
        t = check_finite("to", to)
        lo, hi = (t, p0) if t < p0 else (p0, t)
    else:
        try:
            lo, hi = (check_finite("to", v) for v in to)
        except (TypeError, ValueError):
            raise ParameterError("to", to, "must be a number or a pair (lo, hi)") from None
    if not lo < hi:
        raise ParameterError("to", to, "must give lo < hi")
    if not lo <= p0 <= hi:
        raise ParameterError("to", to, f"must contain {what} = {p0!r}")
    return lo, hi


def continue_orbit(orbit, parameter: str = "gamma", to=None, *, direction: str = "both",
                   settings: ContinuationParameters | None = None, stop_at=(), max_seconds: float | None = None,
                   engine=None) -> Branch:
    """Follow a periodic orbit's branch in a parameter by pseudo-arclength continuation.

    Parameters
    ----------
    orbit : PeriodicOrbit
        A converged orbit (stable or not); its pattern and period define the branch.
    parameter : {"gamma", "restitution", "drag"}
        The free parameter: Γ, the restitution r, or the drag coefficient (SI).
    to : float or (float, float)
        The range to stay in: ``(lo, hi)``, or one end (the branch then runs toward it only).
    direction : {"both", "up", "down"}
        Which way from the orbit (in the parameter at the start).
    settings : ContinuationParameters, optional
    stop_at : tuple of str
        Special-point kinds at which to stop (e.g. ``("flip",)``).
    max_seconds : float, optional
        Wall-clock budget; the branch then ends with ``Status.TIME_LIMIT``, keeping its points.
    engine : str or Engine, optional
        Default: the orbit's engine.

    Returns
    -------
    Branch
        Both directions joined in order of arclength (the down part first).
    """
    from dynsys.orbits.returnmap import PeriodicOrbit

    if not isinstance(orbit, PeriodicOrbit) or not orbit.converged:
        raise ParameterError("orbit", f"<{type(orbit).__name__}>", "must be a converged dynsys.PeriodicOrbit")
    check_choice("parameter", parameter, PARAMETERS)
    check_choice("direction", direction, ("both", "up", "down"))
    settings = ContinuationParameters() if settings is None else settings
    if not isinstance(settings, ContinuationParameters):
        raise ParameterError("settings", settings, "must be a ContinuationParameters")
    for k in stop_at:
        check_choice("stop_at", k, SPECIAL_KINDS)
    eff = orbit.effects
    if parameter == "drag" and eff.drag is None:
        raise ParameterError("parameter", parameter, "needs an orbit with drag (effects.drag)")
    p0 = {"gamma": orbit.gamma, "restitution": eff.restitution,
          "drag": eff.drag.coefficient if eff.drag is not None else math.nan}[parameter]
    lo, hi = _range(parameter, to, p0)
    budget = as_budget(max_seconds)  # seconds, a shared Budget, or None (dynsys._budget)
    deadline = time.monotonic() + budget.remaining() if budget.limited else None
    t_start = time.perf_counter()
    own = orbit.solver if orbit.solver is not None else orbit.engine  # the orbit's own engine (its drive)
    fam = _Family(parameter, orbit.gamma, eff, engine if engine is not None else own, orbit.pattern,
                  orbit.period, len(orbit.pattern))
    u0 = np.array([orbit.phases[0], orbit.relative_velocities[0], p0], dtype=float)
    ev = fam.evaluate((u0[0], u0[1]), u0[2])
    if ev is None:
        raise ParameterError("orbit", orbit.signature, "is not an orbit of its own map here (re-solve it first)")
    t0 = _tangent(ev[1])
    if t0 is None:
        raise ParameterError("orbit", orbit.signature, "has a singular Jacobian [M - I | ∂P/∂p]: cannot continue")
    if t0[2] < 0.0:
        t0 = -t0
    runs = {}
    for sign, name in ((-1.0, "down"), (1.0, "up")):
        if direction in (name, "both"):
            runs[name] = _march(fam, u0, t0, sign, settings, lo, hi, deadline, stop_at)
    return _assemble(fam, runs, settings, orbit, parameter, time.perf_counter() - t_start)


def _range(parameter, to, p0):
    if to is None:
        raise ParameterError("to", to, "is required: the parameter range (lo, hi) or one end")
    lo, hi = _range_around(to, p0, f"the orbit's {parameter}")
    if parameter == "gamma" and lo <= 1.0:
        lo = 1.0 + 1e-12  # Γ > 1: the model needs a take-off window
    if parameter == "restitution":
        if lo < 0.0 or hi >= 1.0:
            raise ParameterError("to", to, "must lie in [0, 1) for the restitution")
    if parameter == "drag" and lo < 0.0:
        raise ParameterError("to", to, "must be >= 0 for a drag coefficient")
    return lo, hi


def _assemble(fam, runs, settings, orbit, parameter, elapsed) -> Branch:
    down, up = runs.get("down"), runs.get("up")
    parts = []
    special = []
    # order: the down run reversed, then the up run without its start (the same point)
    if down is not None:
        n_down = len(down.u)
        parts.append((down, list(range(n_down - 1, -1, -1))))
        for sp in down.special:
            special.append(dataclasses.replace(sp, index=max(n_down - 2 - sp.index, 0)))
    base = len(down.u) - 1 if down is not None else 0
    if up is not None:
        parts.append((up, list(range(1 if down is not None else 0, len(up.u)))))
        for sp in up.special:
            special.append(dataclasses.replace(sp, index=base + sp.index))

    def col(attr, dtype=float):
        out = []
        for run, idx in parts:
            seq = getattr(run, attr)
            out.extend(seq[i] for i in idx)
        return np.array(out, dtype=dtype)

    U = col("u")
    ends = [r for r in (down, up) if r is not None]
    end = "range" if all(r.end == "range" for r in ends) else next(r.end for r in ends if r.end != "range")
    msgs = [f"{name}: {BRANCH_ENDS[r.end]}" + (f" ({r.message})" if r.message else "")
            for name, r in (("down", down), ("up", up)) if r is not None]
    # a branch that reaches its range, ends at a nonsmooth event it cannot pass (the family ends
    # there: grazing, a chatter) or stops where asked is complete; one cut short by a bound is not
    worst = [r.end for r in ends]
    status = (Status.TIME_LIMIT if "time" in worst else
              Status.PARTIAL if ("steps" in worst or "newton" in worst) else Status.COMPLETED)
    special.sort(key=lambda sp: sp.index)
    return Branch(parameter=parameter, values=U[:, 2], phase=U[:, 0], relative_velocity=U[:, 1],
                  multipliers=col("mult", complex).reshape(-1, 2), stable=col("stab", bool),
                  newton_iterations=col("iters", np.int64), step=col("steps"), fold_test=col("fold"),
                  flip_test=col("flip"), impact_phases=np.roll(col("imp_ph").reshape(-1, fam.m), 1, axis=1),
                  impact_velocities=np.roll(col("imp_w").reshape(-1, fam.m), 1, axis=1), pattern=fam.pattern, period=fam.period, special_points=tuple(special),
                  status=status, end=end, message="; ".join(msgs), gamma=orbit.gamma, effects=orbit.effects,
                  engine=orbit.engine if isinstance(fam.engine_spec, str) else fam.engine_spec.name,
                  settings=settings, elapsed_s=elapsed,
                  solver=None if isinstance(fam.engine_spec, str) else fam.engine_spec)


def switch_at_flip(branch: Branch, point: SpecialPoint, *, amplitudes=(1e-3, 3e-3, 1e-2, 3e-4, 3e-2, 1e-4, 0.1)):
    """The orbit of twice the period born at a flip of ``branch`` (branch switching).

    Seeds Newton for the 2m-step orbit at a parameter just past the flip, on each
    side, at ``x* ± a v`` (v the eigenvector of the multiplier -1, a from
    ``amplitudes``), and returns the first orbit found that is not the period-m
    orbit run twice; None if none is found.
    """
    from dynsys.orbits.returnmap import ORBIT_TOL, _solve

    if point.kind != "flip":
        raise ParameterError("point", point.kind, "must be a flip of the branch")
    fam = _Family.of_branch(branch)
    p = point.parameter
    x = point.state
    mp = fam.map_at(p)
    ms = mp.steps(x[0], x[1], fam.gamma_of(p), fam.m)
    vals, vecs = np.linalg.eig(ms.monodromy)
    v = np.real(vecs[:, int(np.argmin(np.abs(vals + 1.0)))])
    v = v / np.hypot(*v)
    m = fam.m
    for eps_rel in (1e-3, 1e-2):
        for side in (1.0, -1.0):
            q = p + side * eps_rel * max(abs(p) * 0.05, 1e-3)
            mq = fam.map_at(q)
            if mq is None:
                continue
            for a in amplitudes:
                for sign in (1.0, -1.0):
                    seed = (x[0] + sign * a * v[0], min(x[1] + sign * a * v[1], 0.0))
                    o = _solve(mq, fam.gamma_of(q), seed, 2 * fam.period, 2 * m, ORBIT_TOL)
                    if not o.converged:
                        continue
                    d = math.hypot(_wrap(o.phases[0] - o.phases[m]),
                                   o.relative_velocities[0] - o.relative_velocities[m])
                    if d > 1e-7:
                        if fam.parameter != "gamma":
                            o = dataclasses.replace(o, effects=mq.effects)
                        return o, q
    return None


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class CensusBranches:
    """The periodic attractors found at one Γ by a census of starts, each continued in Γ.

    Made by :func:`census_branches` (``dynsys continue`` and the scene output
    ``[outputs.branches]``).

    Attributes
    ----------
    gamma : float
        Γ of the census (dimensionless).
    range : (float, float)
        Γ range the branches stay in.
    effects : Effects
    census : dynsys.orbits.attractors.AttractorCensus
        Every attractor the starts reached (also chaotic ones, which have no branch).
    branches : tuple of Branch
        One per periodic attractor continued, in the census's order.
    status : Status
        The worst of the census's and the branches' statuses.
    """

    gamma: float
    range: tuple
    effects: Effects
    census: object
    branches: tuple
    status: Status

    def census_summary(self) -> dict:
        """The census as JSON: starts, status, the attractors (signature, kind, basin fraction), and a note."""
        c = self.census
        return {"starts": int(c.n_starts), "status": Status(c.status).value,
                "attractors": [{"signature": a.signature, "kind": a.kind, "fraction": a.fraction}
                               for a in c.attractors],
                "note": "orbits found from a census of starts; other starts may reach others"}

    def to_dict(self) -> dict:
        """JSON-ready: ``gamma``, ``range``, ``effects``, ``engine``, ``census``, ``branches``, ``status``."""
        # the engine that produced the numbers: the census's, and each branch's (all the same today: the
        # census runs on the kernel and its orbits carry it into their continuation)
        engines = sorted({str(self.census.engine)} | {b.engine for b in self.branches})
        return {"gamma": self.gamma, "range": list(self.range), "effects": self.effects.to_dict(),
                "engine": engines[0] if len(engines) == 1 else engines, "census": self.census_summary(),
                "branches": [b.to_dict() for b in self.branches], "status": self.status.value}


def census_branches(gamma: float, to, *, effects: Effects | None = None, starts: int = 24,
                    signature: str | None = None, max_seconds=None) -> CensusBranches:
    """Find the periodic attractors at Γ by a census of starts and continue each one's branch in Γ.

    Never one start: :func:`dynsys.orbits.attractors.attractors` runs a grid of
    ``starts`` × ``starts`` starts (take-off phase × velocity), and every periodic
    attractor it finds is continued both ways inside ``to`` by
    :func:`continue_orbit` (through folds, into unstable parts, special points
    located).

    Parameters
    ----------
    gamma : float
        Γ of the census (> 1, inside ``to``).
    to : (float, float)
        Γ range (lo < hi) the branches stay in.
    effects : Effects, optional
        Default the paper's model.  The census's step serves restitution; no drag.
    starts : int, default 24
        Census grid per axis (>= 2).
    signature : str, optional
        Continue only the orbits of this signature (e.g. ``"1T:I"``).
    max_seconds : float or Budget, optional
        One budget for the census and every branch (:mod:`dynsys._budget`).

    Returns
    -------
    CensusBranches

    Raises
    ------
    ParameterError
        Bad input, or ``signature`` not among the orbits the census found (naming them).
    """
    from dynsys.orbits.attractors import attractors

    gamma = check_finite("gamma", gamma)
    if not gamma > 1.0:
        raise ParameterError("gamma", gamma, "must be > 1")
    lo, hi = _range_around(to, gamma, "gamma")
    n = check_positive_int("starts", starts)
    if n < 2:
        raise ParameterError("starts", starts, "must be >= 2 (a census, never one start)")
    effects = Effects() if effects is None else effects
    budget = as_budget(max_seconds)  # one deadline for the census and every branch
    census = attractors(gamma, effects=effects, starts=(n, n), max_seconds=budget)
    orbits = [a.orbit for a in census.attractors if a.orbit is not None]
    if signature:
        orbits = [o for o in orbits if o.signature == signature]
        if not orbits:
            found = ", ".join(a.signature for a in census.attractors) or "none"
            raise ParameterError("signature", signature, f"is not among the orbits found at Γ = {gamma} ({found})")
    branches = tuple(continue_orbit(o, "gamma", (lo, hi), max_seconds=budget) for o in orbits)
    status = worst_status([Status(census.status)] + [b.status for b in branches])
    return CensusBranches(gamma=gamma, range=(lo, hi), effects=effects, census=census, branches=branches,
                          status=status)
