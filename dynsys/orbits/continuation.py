"""Continuation of periodic orbits: branches through folds, nonsmooth events and flips, as data.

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

* **fold** — ``det(M - I)`` (a multiplier +1; the tangent's p-component turns),
  refined by Newton on the fold's own equations (G, det(M - I)) = 0, whose residual
  bounds its error (``precision``);
* **flip** — ``det(M + I)`` (a multiplier -1: an orbit of twice the period is born);
* **Neimark-Sacker** — ``det M - 1`` while the multipliers are a complex pair;
* **branch point** — where a period-doubled branch turns at the flip of the orbit of
  half its period (its orbit is that orbit run twice).

The map is only piecewise smooth: where a landing reaches an edge of the take-off
window (loss or onset of sticking), a landing's relative velocity or a flight's
minimum gap reaches zero (grazing), or a rebound begins or stops to chatter, the
branch's step pattern changes.  The event is bracketed by bisection, verified on
both sides and classified (:mod:`dynsys.orbits.events`); a corrector that fails
where no event is verified ends the branch ``newton`` and never makes a special point.

Multi-segment branches (COCO ``hspo``)
--------------------------------------
By default (``nonsmooth="continue"``) a branch goes on through each nonsmooth event
onto the orbit of the new pattern that meets it there (same state, new itinerary:
:func:`dynsys.orbits.events.far_side`), followed back to the event from the far side
(it must end there: no stray onto another branch) and onward; and at each flip it
also follows the doubled branch (branch switching, :func:`switch_at_flip`), while
the parent goes on unstable.  The result is one :class:`Branch` of
:class:`~dynsys.orbits.branch.Segment` s.  ``nonsmooth="stop"`` ends the branch at
its first nonsmooth event and does not switch (the behaviour before issue 26).

The march of one segment (predictor, corrector, step control, the smooth events located
on it) is :mod:`dynsys.orbits.march`; this module starts the marches, switches at events
and flips and assembles the segments.

Units: Γ dimensionless, r dimensionless, phases rad, velocities g/ω.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from dynsys._budget import as_budget
from dynsys._validate import ParameterError, check_choice, check_finite, check_positive_int
from dynsys.config.effects import Effects
from dynsys.model.hybrid import wrap_phase as _wrap
from dynsys.model.records import Status, worst_status
from dynsys.orbits.branch import (BRANCH_ENDS, LOCATE_RTOL, NONSMOOTH_KINDS, PARAMETERS, SPECIAL_KINDS,  # noqa: F401
                                  Branch, ContinuationParameters, Segment, SpecialPoint)
from dynsys.orbits.events import (KNOWN_EVENTS, _at_known_event, _classify_nonsmooth,  # noqa: F401
                                  _locate_nonsmooth, _reset_family, _reset_point_at, far_side)
from dynsys.orbits.family import (CORRECTOR_REACH, _Augmented, _continuous, _correct, _corrected_at,  # noqa: F401
                                  _Family, _norm_F, _point_data, _point_data_at, _strayed, _tangent)

from dynsys.orbits.march import (MAX_RESCUES, _Run, _branch_point, _end_at, _locate_smooth,  # noqa: F401
                                 _march as _march_segment, _refine_fold, _smooth_events)

__all__ = [
    "PARAMETERS",
    "ContinuationParameters",
    "SpecialPoint",
    "Segment",
    "Branch",
    "continue_orbit",
    "switch_at_flip",
    "CensusBranches",
    "census_branches",
    "LOCATE_RTOL",
    "SPECIAL_KINDS",
    "BRANCH_ENDS",
    "NONSMOOTH_MODES",
    "MAX_SEGMENTS",
    "MAX_PERIOD_FACTOR",
    "MAX_IMPACTS",
]

NONSMOOTH_MODES: tuple[str, ...] = ("continue", "stop")
"""``continue_orbit(nonsmooth=)``: go on through nonsmooth events (and switch at flips), or stop at them."""

MAX_SEGMENTS: int = 32
"""Default bound on the segments of one branch (each event's continuations and each switched flip add one)."""

MAX_PERIOD_FACTOR: int = 8
"""Default ``max_period``: flips are switched onto the doubled branch up to this times the seed's period."""

MAX_IMPACTS: int = 16
"""Default bound on the impacts per period of the orbits a branch is continued onto (events, flips)."""

def _parent_flip(fam, sp, reach):
    """The flip of the half-period orbit next to the vertex ``sp`` of a doubled branch, located on its branch."""
    half = fam.m // 2
    parent = fam.like(fam.pattern[:half], fam.period // 2)
    orb = parent.solve_at(sp.state, sp.parameter)
    if orb is None:
        return None
    p0 = sp.parameter
    lo, hi = p0 - 2.0 * reach - 1e-6, p0 + 2.0 * reach + 1e-6
    if fam.parameter == "gamma":
        lo = max(lo, 1.0 + 1e-12)
    st = ContinuationParameters(ds=max(reach / 20.0, 1e-9), ds_min=1e-13, ds_max=max(reach / 4.0, 1e-8))
    try:
        br = continue_orbit(orb, fam.parameter, (lo, hi), settings=st, engine=fam.engine_spec, nonsmooth="stop")
    except ParameterError:
        return None
    flips = br.of_kind("flip")
    return min(flips, key=lambda q: abs(q.parameter - p0)) if flips else None


def _march(*args, **kw):
    """``dynsys.orbits.march._march()`` with the half-period orbit's flip located by continuing it here."""
    return _march_segment(*args, parent_flip=_parent_flip, **kw)


def _range_around(to, p0: float, what: str) -> tuple[float, float]:
    """The range ``to`` (a pair, or one end with ``p0`` the other) as (lo, hi), checked to contain ``p0``."""
    if isinstance(to, (int, float)) and not isinstance(to, bool):
        t = check_finite("to", to)
        lo, hi = (t, p0) if t < p0 else (p0, t)
    else:
        try:
            pair = tuple(to)
        except TypeError:
            raise ParameterError("to", to, "must be a number or a pair (lo, hi)") from None
        if len(pair) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in pair):
            raise ParameterError("to", to, "must be a number or a pair (lo, hi)")
        lo, hi = (check_finite("to", v) for v in pair)  # a NaN or an infinity is named as such
    if not lo < hi:
        raise ParameterError("to", to, "must give lo < hi")
    if not lo <= p0 <= hi:
        raise ParameterError("to", to, f"must contain {what} = {p0!r}")
    return lo, hi


def _stop_kinds(stop_at) -> tuple:
    """``stop_at`` as a tuple of kinds (one kind may be given as a string)."""
    kinds = (stop_at,) if isinstance(stop_at, str) else tuple(stop_at)
    for k in kinds:
        check_choice("stop_at", k, SPECIAL_KINDS)
    return kinds


def _seed_of_branch(br: Branch):
    """The orbit at a branch's seed (its point of arclength 0, else its first), solved again on the branch's model."""
    if not len(br):
        raise ParameterError("orbit", repr(br), "is an empty Branch: there is no point to continue from")
    arc = np.asarray(br.arclength, dtype=float)
    i = int(np.nanargmin(np.abs(arc))) if np.isfinite(arc).any() else 0
    orb = br.orbit(i)
    if orb is None or not orb.converged:
        raise ParameterError("orbit", repr(br), f"has a seed point ({br.parameter} = {float(br.values[i])!r}) that "
                                                "does not solve again")
    return orb


def continue_orbit(orbit, parameter: str = "gamma", to=None, *, direction: str = "both",
                   settings: ContinuationParameters | None = None, stop_at=(), max_seconds: float | None = None,
                   engine=None, nonsmooth: str = "continue", max_period: int | None = None,
                   max_segments: int = MAX_SEGMENTS, max_impacts: int = MAX_IMPACTS) -> Branch:
    """Follow a periodic orbit's branch in a parameter by pseudo-arclength continuation.

    Parameters
    ----------
    orbit : PeriodicOrbit or Branch
        A converged orbit (stable or not); its pattern and period define the seed's segment.  A
        :class:`Branch` (also one reloaded with ``Branch.from_dict`` or ``dynsys.load``) is
        continued again from its seed (its point at arclength 0, re-solved on its own model:
        effects, engine, fixed Γ) with its own ``settings`` unless others are given, so over a
        wider range it gives the original's points and then the next ones, and a reloaded branch
        continues exactly as the original.  ``parameter`` must be the branch's.
    parameter : {"gamma", "restitution", "drag"}
        The free parameter: Γ, the restitution r, or the drag coefficient (SI).
    to : float or (float, float)
        The range to stay in: ``(lo, hi)``, or one end (the branch then runs toward it only).
    direction : {"both", "up", "down"}
        Which way from the orbit (in the parameter at the start).
    settings : ContinuationParameters, optional
    stop_at : str or tuple of str
        Special-point kinds at which to stop (e.g. ``"flip"`` or ``("flip", "fold")``).
    max_seconds : float, optional
        Wall-clock budget; the branch then ends with ``Status.TIME_LIMIT``, keeping its points.
    engine : str or Engine, optional
        Default: the orbit's engine.
    nonsmooth : {"continue", "stop"}, default "continue"
        ``"continue"``: through each nonsmooth event onto the orbit of the new pattern that
        meets the branch's there (every such orbit is listed on the event's special point,
        with why it was or was not followed), and at each flip onto the doubled branch too
        (the parent goes on); the branch is then made of segments.  ``"stop"``: end at the
        first nonsmooth event and never switch.
    max_period : int, optional
        Flips are switched onto the doubled branch while its period is at most this
        (default :data:`MAX_PERIOD_FACTOR` times the seed's).
    max_segments : int, default :data:`MAX_SEGMENTS`
        Bound on the segments; a continuation it leaves unfollowed makes the branch ``PARTIAL``.
    max_impacts : int, default :data:`MAX_IMPACTS`
        Continuations and doubled branches with more impacts per period are listed, not followed
        (past a chatter's end the orbits that meet it have dozens of small hops per cycle, each
        count ending at the grazing of its last hop).

    Returns
    -------
    Branch
        The seed's segment first (its down part reversed, then its up part), then the segments
        reached from it, each from its join outward.
    """
    from dynsys.orbits.returnmap import PeriodicOrbit

    if isinstance(orbit, Branch):
        if parameter != orbit.parameter:
            raise ParameterError("parameter", parameter, f"must be the branch's own ({orbit.parameter!r}) to continue "
                                                         "a Branch")
        orbit, settings = _seed_of_branch(orbit), orbit.settings if settings is None else settings
    if not isinstance(orbit, PeriodicOrbit) or not orbit.converged:
        raise ParameterError("orbit", f"<{type(orbit).__name__}>", "must be a converged dynsys.PeriodicOrbit")
    check_choice("parameter", parameter, PARAMETERS)
    check_choice("direction", direction, ("both", "up", "down"))
    check_choice("nonsmooth", nonsmooth, NONSMOOTH_MODES)
    settings = ContinuationParameters() if settings is None else settings
    if not isinstance(settings, ContinuationParameters):
        raise ParameterError("settings", settings, "must be a ContinuationParameters")
    stop_at = _stop_kinds(stop_at)
    max_segments = check_positive_int("max_segments", max_segments)
    max_impacts = check_positive_int("max_impacts", max_impacts)
    max_period = (MAX_PERIOD_FACTOR * orbit.period if max_period is None
                  else check_positive_int("max_period", max_period))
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
    pieces = [_Piece(fam, runs.get("down"), runs.get("up"), None, None, 1.0)]
    notes = []
    if nonsmooth == "continue":
        _grow(pieces, settings, lo, hi, deadline, stop_at, max_period, max_segments, notes, max_impacts)
    return _assemble(pieces, settings, orbit, parameter, time.perf_counter() - t_start, notes)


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


# -----------------------------------------------------------------------------
# multi-segment branches: through nonsmooth events, switched at flips
# -----------------------------------------------------------------------------


class _Piece:
    """A segment under construction: its family and two runs — ``first`` (marched toward the segment's
    first point: the seed's down part, or a child's march back to the event that joins it) and
    ``second`` (outward) — its parent piece and the parent's special point that joins it."""

    def __init__(self, fam, first, second, parent, join, sign, joins=None):
        self.fam, self.first, self.second = fam, first, second
        self.parent, self.join, self.sign = parent, join, sign  # join: (run, index in run.special) of the parent
        self.children_at_end = set()  # which of this piece's runs ended at an event that a child continues
        self.joins = joins  # (join distance, child's end special point) for a child
        self.flip_child = False  # switched at a flip (its first run goes back to the branch point)


def _grow(pieces, params, lo, hi, deadline, stop_at, max_period, max_segments, notes, max_impacts=MAX_IMPACTS):
    """Follow every continuation of the pieces' events and flips (breadth first, bounded by max_segments)."""
    k = 0
    while k < len(pieces):  # bounded: each piece is visited once and adds at most max_segments in all
        pc = pieces[k]
        outward = [pc.first, pc.second] if pc.parent is None else [pc.second]
        if pc.parent is not None and pc.first is not None and pc.first.end == "event" and pc.flip_child:
            outward.append(pc.first)  # a doubled branch that meets an event before its branch point
        for run in [r for r in (pc.first, pc.second) if r is not None]:
            for j, sp in enumerate(run.special):
                if sp.kind == "flip" and sp.located and "flip" not in stop_at:
                    if 2 * pc.fam.period > max_period or 2 * pc.fam.m > max_impacts:
                        why = (f"not switched: its period exceeds max_period = {max_period}"
                               if 2 * pc.fam.period > max_period else
                               f"not switched: its {2 * pc.fam.m} impacts exceed max_impacts = {max_impacts}")
                        run.special[j] = dataclasses.replace(sp, continuations=({
                            "signature": f"{2 * pc.fam.period}T", "followed": False, "continuous": False,
                            "why": why},))
                        continue
                    _switch_child(pieces, k, run, j, params, lo, hi, deadline, stop_at, max_segments, notes)
        for run in outward:
            if run is None or run.end != "event" or not run.special or run.special[-1].kind not in NONSMOOTH_KINDS:
                continue
            _event_children(pieces, k, run, params, lo, hi, deadline, stop_at, max_segments, notes, max_impacts)
        k += 1


def _time_left(deadline) -> bool:
    return deadline is None or time.monotonic() < deadline


def _switch_child(pieces, k, run, j, params, lo, hi, deadline, stop_at, max_segments, notes):
    """The doubled branch switched at the flip ``run.special[j]`` of piece k, as a child piece."""
    pc, sp = pieces[k], run.special[j]
    fam = pc.fam
    entry = {"signature": f"{2 * fam.period}T", "parameter": sp.parameter, "followed": False, "continuous": False}
    if len(pieces) >= max_segments or not _time_left(deadline):
        why = "not followed: max_segments reached" if len(pieces) >= max_segments else "not followed: out of time"
        notes.append(f"the doubled branch at the flip p = {sp.parameter!r} was {why[4:]}")
        run.special[j] = dataclasses.replace(sp, continuations=(dict(entry, why=why),))
        if len(pieces) >= max_segments:
            pc.capped = True
        return
    sw = _switch(fam, sp, amplitudes=CLOSE_SWITCH_AMPLITUDES, offsets=CLOSE_SWITCH_OFFSETS)
    if sw is None:
        run.special[j] = dataclasses.replace(sp, continuations=(dict(
            entry, why="no orbit of twice the period found next to the flip (switch_at_flip)"),))
        return
    o2, q = sw
    fam2 = fam.like(o2.pattern, o2.period)
    u1 = np.array([o2.phases[0], o2.relative_velocities[0], q], dtype=float)
    away = 1.0 if q > sp.parameter else -1.0
    entry.update(signature=o2.signature, parameter=q, state=[float(u1[0]), float(u1[1])], side="past",
                 stable=bool(o2.stable), continuous=True)
    t = _seed_tangent(fam2, u1, away)
    if t is None or _on_pieces(pieces, fam2, u1):
        why = "its tangent is undefined" if t is None else "already on a segment of the branch"
        run.special[j] = dataclasses.replace(sp, continuations=(dict(entry, why=why),))
        return
    back = _march(fam2, u1, t, -1.0, params, lo, hi, deadline, (), flip_ref=sp)
    fwd = _march(fam2, u1, t, 1.0, params, lo, hi, deadline, stop_at, flip_ref=sp)
    reached = back.end == "branch-point"
    why = ("switched (switch_at_flip): followed back to its branch point at the flip and onward" if reached else
           f"switched (switch_at_flip); followed back toward the flip it ended {back.end!r}: {back.message}")
    run.special[j] = dataclasses.replace(sp, continuations=(dict(entry, followed=True, why=why),))
    pieces.append(_Piece(fam2, back, fwd, k, (run, j), _side_sign(pc, run)))
    pieces[-1].flip_child = True


def _event_children(pieces, k, run, params, lo, hi, deadline, stop_at, max_segments, notes, max_impacts=MAX_IMPACTS):
    """The orbits of other patterns that meet piece k's at the event ending ``run``, followed as child pieces."""
    pc = pieces[k]
    fam = pc.fam
    j = len(run.special) - 1
    sp = run.special[j]
    u_end = np.array(run.u[-1], dtype=float)
    t_end = run.t_end if run.t_end is not None else np.array(sp.tangent or (0.0, 0.0, 1.0))
    direction = 1.0 if float(t_end[2]) >= 0.0 else -1.0
    cands = list(sp.continuations) if sp.continuations else list(far_side(fam, u_end, sp.parameter, direction))
    out = []
    for c in cands:
        c = dict(c)
        if not c.get("continuous"):
            out.append(c)
            continue
        if len(c["pattern"]) > max_impacts:
            c["why"] = f"meets the event's orbit; not followed: its {len(c['pattern'])} impacts exceed max_impacts = {max_impacts}"
            out.append(c)
            continue
        if len(pieces) >= max_segments or not _time_left(deadline):
            c["why"] = "not followed: max_segments reached" if len(pieces) >= max_segments else "not followed: out of time"
            if len(pieces) >= max_segments:
                pc.capped = True
            notes.append(f"the {c['signature']} orbit past the {sp.kind} at p = {sp.parameter!r} was {c['why'][4:]}")
            out.append(c)
            continue
        fam2 = fam.like(c["pattern"], c["period"])
        away = 1.0 if c["parameter"] > sp.parameter else -1.0
        for u1 in _child_seeds(fam2, c, sp.parameter, away):  # bounded: a few offsets from the event
            t = _seed_tangent(fam2, u1, away)
            if t is None or _on_pieces(pieces, fam2, u1):
                break
            back, fwd = _back_and_forth(fam2, u1, t, sp.parameter, away, params, lo, hi, deadline, stop_at)
            if len(fwd.u) >= 3 or fwd.end in ("range", "time", "stop"):
                break  # next to some events (a grazing) the family's derivatives blow up: seed farther
        if t is None or _on_pieces(pieces, fam2, u1):
            c["why"] = "its tangent is undefined" if t is None else "already on a segment of the branch"
            out.append(c)
            continue
        d = abs(float(u1[2]) - sp.parameter)
        pad = 4.0 * d + 1e3 * LOCATE_RTOL * max(1.0, abs(sp.parameter))
        end_sp = back.special[-1] if back.special else None
        through = False
        if back.end == "range":
            # the new pattern's branch passes through the event point (it exists on both sides, and the old
            # orbit ends on it there): it is followed from the event onward, its part before the event cut
            keep = 0
            while keep < len(back.u) and away * (float(back.u[keep][2]) - sp.parameter) >= 0.0:
                keep += 1
            if keep == 0:
                c["why"] = "its branch passes through the event but has no point past it"
                out.append(c)
                continue
            _truncate(back, keep)
            end_sp = dataclasses.replace(sp, precision=max(sp.precision, 8.0 * math.ulp(sp.parameter)))
            back.special = [end_sp]
            back.end, through = "event", True
        if back.end != "event" or end_sp is None or abs(end_sp.parameter - sp.parameter) > pad:
            c["why"] = (f"its branch, followed back toward the event, ended {back.end!r} "
                        f"{'' if end_sp is None else 'at p = %r ' % end_sp.parameter}(not at the event): another "
                        "branch")
            out.append(c)
            continue
        gap = _snap_join(fam, run, j, fam2, back, sp if sp.precision <= end_sp.precision else end_sp, params)
        c.update(followed=True, why=(
            "meets the event's orbit; its branch passes through the event (it exists on both sides; the old orbit "
            "ends on it there) and is followed from the event onward" if through else
            f"meets the event's orbit; its own branch ends at the event at p = {end_sp.parameter!r} ({end_sp.kind}) "
            "and goes on past it"), join_distance=gap)
        out.append(c)
        back.special.pop()  # the same event, seen from the new segment: the parent's special point names it
        pieces.append(_Piece(fam2, back, fwd, k, (run, j), _side_sign(pc, run), joins=(gap, end_sp)))
        pc.children_at_end.add(id(run))
    run.special[j] = dataclasses.replace(sp, continuations=tuple(out))


def _snapped(fam, u, p, params):
    """The orbit of ``fam`` at parameter p next to the point u (a corrector tuple), or None: the take-off
    itinerary for a reset orbit, else Newton at fixed p from u, continuous with it (1e-6)."""
    if _reset_family(fam):
        c = _reset_point_at(fam, fam.signature, p, u)
    else:
        c = _correct(fam, np.array([u[0], u[1], p], dtype=float), None, params.newton_tol, params.newton_max_iter)
    if c is None or not fam.valid(c[3], c[0]):
        return None
    if not _reset_family(fam) and abs(_wrap(float(c[0][0]) - float(u[0]))) + abs(float(c[0][1]) - float(u[1])) > 1e-6:
        return None  # Newton went to another orbit (a reset orbit is the unique take-off itinerary)
    return c


def _snap_join(fam, run, j, fam2, back, sp, params) -> float:
    """Move both sides of a nonsmooth join next to the located event p* and return their distance.

    Each side's last point is re-solved at p* ∓ d (d the event's precision, at least 8 ulp):
    the parent's end (``run``, its end special point ``run.special[j]``) and the child's first
    point (``back``'s last).  The bisections left them up to 1e-12 relative from p*, where an
    orbit whose state moves fast with p (next to a loss of sticking) differs by more than its
    precision; the join distance is ``_join_distance()`` of the two (the impacts of the
    orbit with fewer, each to the nearest of the other's)."""
    p = sp.parameter  # the better located of the event's two sightings (the parent's, the child's)
    d = max(sp.precision, 8.0 * math.ulp(p))
    ua, ub = np.array(run.u[-1]), np.array(back.u[-1])
    side_a = 1.0 if float(ua[2]) <= p else -1.0
    side_b = 1.0 if float(ub[2]) <= p else -1.0
    ca = _snapped(fam, ua, p - side_a * d, params)
    if ca is not None and abs(float(ca[0][2]) - p) < abs(float(ua[2]) - p):
        run.add(ca[0], ca[2], ca[3], ca[4], float(np.linalg.norm(np.asarray(ca[0]) - ua)))
        run.special[j] = dataclasses.replace(run.special[j], index=len(run.u) - 1)
    cb = _snapped(fam2, ub, p - side_b * d, params)
    if cb is not None and abs(float(cb[0][2]) - p) < abs(float(ub[2]) - p):
        back.add(cb[0], cb[2], cb[3], cb[4], float(np.linalg.norm(np.asarray(cb[0]) - ub)))
    return _join_distance(fam, run.u[-1], fam2, back.u[-1])


def _child_seeds(fam2, cand, p_event, away):
    """Seeds of a child segment: the far-side orbit ``cand``, then the same family solved farther from the event
    (offsets 1e-6 and 1e-4 relative: where the family's derivatives, which blow up at some events, are tame)."""
    u1 = np.array([cand["state"][0], cand["state"][1], cand["parameter"]], dtype=float)
    yield u1
    for rel in (1e-6, 1e-4):
        p = p_event + away * rel * max(1.0, abs(p_event))
        if away * (p - float(u1[2])) <= 0.0:
            continue
        orb = fam2.solve_at((float(u1[0]), float(u1[1])), p)
        if orb is None or orb.period != fam2.period:
            return
        u1 = np.array([orb.phases[0], orb.relative_velocities[0], p], dtype=float)
        yield u1


def _back_and_forth(fam2, u1, t, p_event, away, params, lo, hi, deadline, stop_at):
    """A child segment's two marches from its seed u1: back to the event (it must end there) and onward."""
    d = abs(float(u1[2]) - p_event)
    pad = 4.0 * d + 1e3 * LOCATE_RTOL * max(1.0, abs(p_event))
    lo_b, hi_b = (max(lo, p_event - pad), hi) if away > 0 else (lo, min(hi, p_event + pad))
    ds_b = max(min(params.ds, 2.0 * d / max(abs(float(t[2])), 1e-3)), 1e-15)
    back_params = dataclasses.replace(params, ds=ds_b, ds_min=min(params.ds_min, ds_b, 1e-3 * d),
                                      ds_max=max(params.ds_max, ds_b))
    back = _march(fam2, u1, t, -1.0, back_params, lo_b, hi_b, deadline, ())
    fwd = _march(fam2, u1, t, 1.0, params, lo, hi, deadline, stop_at)
    return back, fwd


def _truncate(run, keep):
    """Keep a run's first ``keep`` points (their columns) and drop its special points past them."""
    for attr in ("u", "mult", "stab", "iters", "steps", "fold", "flip", "imp_ph", "imp_w"):
        setattr(run, attr, getattr(run, attr)[:keep])
    run.special = [sp for sp in run.special if sp.index < keep - 1]
    run.end_point = None


def _side_sign(pc, run) -> float:
    """The direction of the arclength of piece ``pc`` along ``run`` (its first run runs backward)."""
    return -pc.sign if run is pc.first else pc.sign


def _seed_tangent(fam, u, away):
    """The tangent of ``fam`` at u oriented so that its parameter component points ``away`` (or None)."""
    ev = fam.evaluate((float(u[0]), float(u[1])), float(u[2]))
    if ev is None or not fam.valid(ev[2], u):
        return None
    t = _tangent(ev[1])
    if t is None:
        return None
    return t if t[2] * away >= 0.0 else -t


def _on_pieces(pieces, fam, u) -> bool:
    """Is u (a state of ``fam``'s pattern) already a point of a piece of the same signature?"""
    sig = fam.signature
    for pc in pieces:
        if pc.fam.signature != sig:
            continue
        for run in (pc.first, pc.second):
            if run is None or len(run.u) < 2:
                continue
            U = np.array(run.u)
            lo, hi = U[:, 2].min(), U[:, 2].max()
            if lo - 1e-9 <= u[2] <= hi + 1e-9:
                d = np.min(np.abs(np.remainder(U[:, 0] - u[0] + math.pi, 2 * math.pi) - math.pi)
                           + np.abs(U[:, 2] - u[2]))
                if d <= 1e-4:
                    return True
    return False


def _join_distance(fam_a, ua, fam_b, ub) -> float:
    """How far apart two orbits' impacts are at a join: the largest distance of an impact of the
    orbit with fewer impacts to the nearest of the other's (phases rad; with r > 0 velocities too)."""
    from dynsys.orbits.events import _dist, _impacts

    r2 = (fam_a.effects.restitution if fam_a.parameter != "restitution" else float(ua[2])) > 0.0
    A, B = _impacts(fam_a, ua), _impacts(fam_b, ub)
    few, many = (A, B) if len(A) <= len(B) else (B, A)
    keep = [x for x in few if not r2 or abs(x[1]) > 1e-6] or few
    return float(max(min(_dist(x, y, r2) for y in many) for x in keep) + abs(float(ua[2]) - float(ub[2])))


def _arc(run) -> np.ndarray:
    """Cumulative pseudo-arclength along a run's points (phase differences wrapped)."""
    if run is None or not run.u:
        return np.zeros(0)
    U = np.array(run.u)
    d = np.diff(U, axis=0)
    if len(d):
        d[:, 0] = np.remainder(d[:, 0] + math.pi, 2 * math.pi) - math.pi
    return np.concatenate([[0.0], np.cumsum(np.sqrt(np.sum(d * d, axis=1)))])


def _assemble(pieces, settings, orbit, parameter, elapsed, notes=()) -> Branch:
    """The pieces as one Branch: columns, segments, special points (each naming its segment), ends."""
    cols = {k: [] for k in ("u", "mult", "stab", "iters", "steps", "fold", "flip", "imp_ph", "imp_w")}
    seg_of, arc = [], []
    special, segments, owner = [], [], {}
    m_max = max(pc.fam.m for pc in pieces)
    join_arc = {}  # (id(run), index of special point) -> arclength of the join
    for k, pc in enumerate(pieces):
        first, second = pc.first, pc.second
        parts = []
        if first is not None:
            n1 = len(first.u)
            parts.append((first, list(range(n1 - 1, -1, -1))))
        if second is not None:
            parts.append((second, list(range(1 if first is not None else 0, len(second.u)))))
        base = 0.0 if pc.parent is None else join_arc.get((id(pc.join[0]), pc.join[1]), 0.0)
        a1, a2 = _arc(first), _arc(second)
        S1 = float(a1[-1]) if len(a1) else 0.0
        start = len(seg_of)
        for run, idx in parts:
            for i in idx:
                for key in cols:
                    cols[key].append(getattr(run, key)[i])
                seg_of.append(k)
                if pc.parent is None:  # the seed's segment: 0 at the seed, negative on its down side
                    arc.append(-a1[i] if run is first else a2[i])
                else:  # a child's: from its join (the end of its first run) outward
                    arc.append(base + pc.sign * ((S1 - a1[i]) if run is first else (S1 + a2[i])))
        # special points: global indices; the first run's are reversed
        n_first = len(first.u) if first is not None else 0
        offset = n_first - 1 if first is not None else 0
        for run, flip_idx in ((first, True), (second, False)):
            if run is None:
                continue
            for j, sp in enumerate(run.special):
                i = max(n_first - 2 - sp.index, 0) if flip_idx else offset + sp.index
                new = dataclasses.replace(sp, index=start + min(i, len(seg_of) - start - 1), segment=k)
                owner[(id(run), j)] = new
                special.append(new)
                ai = start + min(i, len(seg_of) - start - 1)
                join_arc[(id(run), j)] = arc[ai] if ai < len(arc) else base
        first_end = ("start" if first is None else first.end) if pc.parent is None else "join"
        first_msg = (first.message if first is not None else "") if pc.parent is None else ""
        if pc.parent is not None and first is not None and (
                first.end != "branch-point" if pc.flip_child else first.end != "event"):
            first_end, first_msg = first.end, first.message  # a doubled branch that does not reach its vertex
        last = second if second is not None else None
        last_end = "start" if last is None else ("join" if id(last) in pc.children_at_end else last.end)
        if first is not None and id(first) in pc.children_at_end:
            first_end = "join"
        segments.append(Segment(start=start, stop=len(seg_of), pattern=pc.fam.pattern, period=pc.fam.period,
                                parent=pc.parent, joined_by=None, first_end=first_end, last_end=last_end,
                                first_message=first_msg, last_message="" if last is None else last.message))
    U = np.array(cols["u"], dtype=float).reshape(-1, 3)
    n = len(U)

    def pad(rows):
        out = np.full((n, m_max), math.nan)
        for i, row in enumerate(rows):
            row = np.asarray(row, dtype=float)
            out[i, :len(row)] = np.roll(row, 1)  # the steps' ends: the last is the first impact
        return out

    outer = []
    for k, s in enumerate(segments):
        for e, msg in ((s.first_end, s.first_message), (s.last_end, s.last_message)):
            if e not in ("join", "start"):
                outer.append((k, e, msg))
    ends = [e for _, e, _ in outer]
    capped = any(getattr(pc, "capped", False) for pc in pieces)
    end = "range" if all(e == "range" for e in ends) else next(e for e in ends if e != "range")
    if capped and end == "range":
        end = "segments"
    msgs = []
    for k, s in enumerate(segments):
        for which, e, msg in (("down", s.first_end, s.first_message), ("up", s.last_end, s.last_message)):
            if e in ("join", "start"):
                continue
            if k == 0:
                label = which if len(segments) == 1 else f"{which} ({s.signature})"
            else:
                label = f"segment {k} ({s.signature})"
            msgs.append(f"{label}: {BRANCH_ENDS[e]}" + (f" ({msg})" if msg else ""))
    msgs.extend(notes)
    status = (Status.TIME_LIMIT if "time" in ends else
              Status.PARTIAL if (capped or any(e in ("steps", "newton", "segments") for e in ends))
              else Status.COMPLETED)
    special.sort(key=lambda sp: (sp.segment, sp.index))
    # the joins: the index (after the sort) of the parent's special point of each child
    where = {id(sp): i for i, sp in enumerate(special)}
    segments = [dataclasses.replace(s, joined_by=where.get(id(owner.get((id(pieces[k].join[0]), pieces[k].join[1])))))
                if pieces[k].parent is not None else s for k, s in enumerate(segments)]
    fam0 = pieces[0].fam
    return Branch(parameter=parameter, values=U[:, 2], phase=U[:, 0], relative_velocity=U[:, 1],
                  multipliers=np.array(cols["mult"], dtype=complex).reshape(-1, 2),
                  stable=np.array(cols["stab"], dtype=bool), newton_iterations=np.array(cols["iters"], dtype=np.int64),
                  step=np.array(cols["steps"], dtype=float), fold_test=np.array(cols["fold"], dtype=float),
                  flip_test=np.array(cols["flip"], dtype=float), impact_phases=pad(cols["imp_ph"]),
                  impact_velocities=pad(cols["imp_w"]), pattern=fam0.pattern, period=fam0.period,
                  special_points=tuple(special), status=status, end=end, message="; ".join(msgs),
                  gamma=orbit.gamma, effects=orbit.effects,
                  engine=orbit.engine if isinstance(fam0.engine_spec, str) else fam0.engine_spec.name,
                  settings=settings, elapsed_s=elapsed, segment=np.array(seg_of, dtype=np.int64),
                  segments=tuple(segments), arclength=np.array(arc, dtype=float),
                  solver=None if isinstance(fam0.engine_spec, str) else fam0.engine_spec)


SWITCH_OFFSETS: tuple = (1e-3, 1e-2)
"""Where past a flip :func:`switch_at_flip` seeds the doubled orbit: these times max(0.05 |p|, 1e-3)."""

CLOSE_SWITCH_OFFSETS: tuple = (2e-5, 2e-4) + SWITCH_OFFSETS
"""The multi-segment branch's offsets: first close to the flip (a doubled branch can be short: at r = 0
the 8T born at the 4T:III flip of band 2 meets an onset of sticking 8e-5 above it)."""


CLOSE_SWITCH_AMPLITUDES: tuple = (1e-3, 1e-4, 1e-2)
"""The multi-segment branch's seed amplitudes along the flip's eigenvector (close to the flip the doubled
orbit lies at O(sqrt(offset)) from the parent's)."""


def _switch(fam, point, amplitudes=(1e-3, 3e-3, 1e-2, 3e-4, 3e-2, 1e-4, 0.1), offsets=SWITCH_OFFSETS):
    """(orbit, parameter) of twice the period next to the flip ``point`` of family ``fam``, or None."""
    from dynsys.orbits.returnmap import ORBIT_TOL, _solve

    p = point.parameter
    x = point.state
    mp = fam.map_at(p)
    if mp is None:
        return None
    ms = mp.steps(x[0], x[1], fam.gamma_of(p), fam.m)
    vals, vecs = np.linalg.eig(ms.monodromy)
    v = np.real(vecs[:, int(np.argmin(np.abs(vals + 1.0)))])
    v = v / np.hypot(*v)
    m = fam.m
    for eps_rel in offsets:
        for side in (1.0, -1.0):
            q = p + side * eps_rel * max(abs(p) * 0.05, 1e-3)
            mq = fam.map_at(q)
            if mq is None or (fam.parameter == "gamma" and not q > 1.0):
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


def switch_at_flip(branch: Branch, point: SpecialPoint, *, amplitudes=(1e-3, 3e-3, 1e-2, 3e-4, 3e-2, 1e-4, 0.1)):
    """The orbit of twice the period born at a flip of ``branch`` (branch switching).

    Seeds Newton for the 2m-step orbit at a parameter just past the flip, on each
    side, at ``x* ± a v`` (v the eigenvector of the multiplier -1, a from
    ``amplitudes``), and returns ``(orbit, parameter)``: the first orbit found that is
    not the period-m orbit run twice; None if none is found.  The flip's segment
    (``point.segment``) gives the family; a ``branch-point`` (where a doubled branch
    meets its parent) is not a flip of the branch it lies on and is refused.
    """
    if point.kind != "flip":
        raise ParameterError("point", point.kind, "must be a flip of the branch")
    return _switch(_Family.of_branch(branch, point.segment), point, amplitudes)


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
