"""Loci of nonsmooth events in (Γ, r) and (Γ, drag): grazing, sticking-window and chatter curves.

A nonsmooth event of a periodic orbit (a grazing, the onset or loss of sticking, the
onset or end of chattering: :mod:`dynsys.orbits.events`) is a codimension-one point of a
Γ-branch; with a second parameter p (r, or the drag coefficient) free it traces a curve,
the event's *locus*.  :func:`continue_event_locus` follows it by natural-parameter
continuation in p with a secant predictor in Γ (as one follows a fold with a located
fold at each step when no augmented system is at hand): at each step the branch's
orbit is solved on the valid side of the predicted event, continued in Γ to its end and
the end located and verified as on any branch (bisection, the vanishing quantity or the
change of the orbit's own steps, the old pattern's absence past it) — so every point of
the locus is a converged, located event, with its precision.  Steps adapt so that
adjacent points lie within ``ds_max`` in (Γ, p).  The event functions of a chatter's end
are not smooth scalar functions of the state (its hops decide it), which is why the locus
is traced through located events rather than by an augmented Newton system.

A locus ends at the range of p, where Γ reaches the model's domain, where the event
changes its kind or the branch meets a smooth bifurcation first (a **codimension-two
point**: e.g. a fold locus ending on a grazing locus), each located by bisection in p,
or at a bound.  It is a :class:`dynsys.orbits.loci.Locus` (``kind`` the event's kind,
``test`` the vanishing quantity at each point, ``precision`` each point's bracket).

Units: Γ and r dimensionless, phases rad, velocities g/ω, the drag coefficient SI.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from dynsys._budget import as_budget
from dynsys._validate import ParameterError, check_choice, check_finite
from dynsys.model.records import Status
from dynsys.orbits.branch import NONSMOOTH_KINDS, Branch, ContinuationParameters, SpecialPoint
from dynsys.orbits.event_tracer import _Tracer
from dynsys.orbits.loci import LOCUS_ENDS, Locus

__all__ = ["continue_event_locus", "EVENT_LOCUS_PARAMETERS", "EVENT_LOCUS_ALGORITHM"]

EVENT_LOCUS_PARAMETERS: tuple[str, ...] = ("restitution", "drag")
"""The second free parameter of an event locus (Γ is the first)."""

EVENT_LOCUS_ALGORITHM: str = ("natural-parameter continuation of a located nonsmooth event in the second parameter "
                              "(secant predictor in Γ; corrector: the branch's orbit continued in Γ to its end, "
                              "located and verified by dynsys.orbits.events)")

_BACK_MIN: float = 1e-4
"""Smallest distance in Γ before the predicted event at which each step's orbit is solved."""


def continue_event_locus(branch: Branch, point: SpecialPoint, *, parameter: str = "restitution", to=(0.01, 0.95),
                         ds: float = 0.005, ds_max: float = 0.02, ds_min: float = 1e-7, max_steps: int = 2000,
                         settings: ContinuationParameters | None = None, max_seconds=None):
    """Follow a nonsmooth event of a Γ-branch as a curve in (Γ, p), both ways from its seed.

    Parameters
    ----------
    branch : Branch
        A branch continued in Γ (``parameter == "gamma"``).
    point : SpecialPoint
        One of its located nonsmooth events (:data:`dynsys.orbits.branch.NONSMOOTH_KINDS`).
    parameter : {"restitution", "drag"}
        The second free parameter.
    to : (float, float)
        Its range (r in [0, 1); a drag coefficient >= 0).
    ds, ds_max, ds_min : float
        First, largest and smallest distance in (Γ, p) between adjacent points.
    max_steps : int
        Bound on the points per direction.
    settings : ContinuationParameters, optional
        Of each step's one-parameter branch (default: ``ds_max = 0.01``).
    max_seconds : float, optional
        Wall-clock budget (the locus then ends ``time``).

    Returns
    -------
    Locus
        ``kind`` the event's kind; its ``ends`` the range, the domain, or the codimension-two
        points where the event changes its kind or a smooth bifurcation of the branch comes
        first (located by bisection in p to 1e-9 relative).
    """
    if not isinstance(branch, Branch) or branch.parameter != "gamma":
        raise ParameterError("branch", getattr(branch, "parameter", branch), "must be a Branch continued in gamma")
    if not isinstance(point, SpecialPoint):
        raise ParameterError("point", f"<{type(point).__name__}>", "must be a SpecialPoint of the branch")
    check_choice("point", point.kind, NONSMOOTH_KINDS)
    if not point.precision <= 1e-8 * max(1.0, abs(point.parameter)):
        raise ParameterError("point", point.kind, f"is bracketed only to {point.precision:.2g}: too wide to start "
                                                  "a locus")
    check_choice("parameter", parameter, EVENT_LOCUS_PARAMETERS)
    try:
        lo, hi = (check_finite("to", v) for v in to)
    except (TypeError, ValueError):
        raise ParameterError("to", to, "must be a pair (lo, hi)") from None
    if parameter == "restitution" and not 0.0 <= lo < hi < 1.0:
        raise ParameterError("to", to, "must give 0 <= lo < hi < 1 (restitution)")
    if parameter == "drag":
        if branch.effects.drag is None:
            raise ParameterError("parameter", parameter, "needs a branch with drag (effects.drag)")
        if not 0.0 <= lo < hi:
            raise ParameterError("to", to, "must give 0 <= lo < hi (drag coefficient, SI)")
    p0 = branch.effects.restitution if parameter == "restitution" else branch.effects.drag.coefficient
    if not lo <= p0 <= hi:
        raise ParameterError("to", to, f"must contain the branch's {parameter} = {p0!r}")
    settings = ContinuationParameters(ds=1e-3, ds_max=0.01) if settings is None else settings
    budget = as_budget(max_seconds)
    deadline = time.monotonic() + budget.remaining() if budget.limited else None
    t_start = time.perf_counter()
    seg = branch.segments[point.segment]
    towards = 1.0 if (point.tangent[2] if len(point.tangent) == 3 else 1.0) >= 0.0 else -1.0
    spec = branch.solver if branch.solver is not None else branch.engine
    tracer = _Tracer(point.kind, seg.pattern, seg.period, branch.effects, spec, parameter, towards, settings)
    seed = (float(point.parameter), float(p0), (float(point.state[0]), float(point.state[1])), point)

    runs = {}
    for sign, name in ((-1.0, "down"), (1.0, "up")):
        runs[name] = _trace(tracer, seed, sign, lo, hi, ds, ds_max, ds_min, max_steps, deadline)
    down, up = runs["down"], runs["up"]
    pts = list(reversed(down["points"])) + up["points"][1:]
    ends = tuple(e for e in (down["end_point"], up["end_point"]) if e is not None)
    end = {"down": down["end"], "up": up["end"]}
    if "time" in end.values():
        status = Status.TIME_LIMIT
    elif all(v in ("range", "domain", "event") for v in end.values()):
        status = Status.COMPLETED
    else:
        status = Status.PARTIAL
    msgs = [f"{n}: {LOCUS_ENDS[r['end']]}" + (f" ({r['message']})" if r["message"] else "") for n, r in runs.items()]
    G = np.array([q[0] for q in pts])
    P = np.array([q[1] for q in pts])
    mult = np.array([np.asarray(q[3].multipliers, dtype=complex) for q in pts]).reshape(-1, 2)
    steps = np.concatenate([[0.0], np.hypot(np.diff(G), np.diff(P))]) if len(pts) else np.zeros(0)
    return Locus(kind=point.kind, pattern=seg.pattern, period=seg.period, gamma=G, values=P, parameter=parameter,
                 phase=np.array([q[2][0] for q in pts]), relative_velocity=np.array([q[2][1] for q in pts]),
                 multipliers=mult, test=np.array([q[3].test_values[0] for q in pts], dtype=float),
                 newton_iterations=np.array([q[4] for q in pts], dtype=np.int64), step=steps, ends=ends, end=end,
                 status=status, message="; ".join(msgs), effects=branch.effects,
                 engine=spec if isinstance(spec, str) else spec.name,
                 settings=dataclasses.replace(settings, ds=ds, ds_min=ds_min, ds_max=ds_max, max_steps=max_steps),
                 seed=(float(point.parameter), float(p0)), algorithm=EVENT_LOCUS_ALGORITHM,
                 elapsed_s=time.perf_counter() - t_start, solver=None if isinstance(spec, str) else spec,
                 precision=np.array([q[3].precision for q in pts], dtype=float), method="event", towards=towards)


def _end_point(kind, g, p, x, sp, detail, interval=None, located=True):
    iv = (p, p) if interval is None else tuple(sorted(interval))
    return SpecialPoint(kind=kind, index=0, parameter=float(p), interval=iv, precision=iv[1] - iv[0],
                        state=(float(x[0]), float(x[1])), multipliers=np.asarray(sp.multipliers), located=located,
                        test_values=(math.nan, math.nan), detail=f"{detail} (at Γ = {float(g)!r}, p = {float(p)!r})")


def _trace(tracer, seed, sign, lo, hi, ds, ds_max, ds_min, max_steps, deadline):
    """One direction of an event locus: ``{"points", "end", "message", "end_point"}``."""
    g, p, x, sp = seed
    pts = [(g, p, x, sp, 0)]
    out = {"points": pts, "end": "steps", "message": "", "end_point": None}
    h = min(ds, 1e-3)  # a short first step: the secant slope is not known yet
    slope = 0.0  # dΓ/dp along the locus (secant of the last two points)
    for _ in range(max_steps):
        if deadline is not None and time.monotonic() > deadline:
            out["end"] = "time"
            return out
        g, p, x, sp, _ = pts[-1]
        bound = hi if sign > 0 else lo
        if abs(p - bound) <= 1e-14 * max(1.0, abs(bound)):
            out["end"], out["end_point"] = "range", _end_point("range-end", g, p, x, sp, "the end of the requested range")
            return out
        # a step of h in (Γ, p): dp = h / sqrt(1 + slope²), clipped at the range's end
        dp = h / math.sqrt(1.0 + slope * slope)
        p_new = p + sign * dp
        if sign * (p_new - bound) > 0.0:
            p_new = bound
        g_pred = g + slope * (p_new - p)
        back = max(_BACK_MIN, 4.0 * abs(slope * (p_new - p)) * 0.1, 1e-3 * abs(p_new - p))
        found, info = tracer.locate(x, g_pred, p_new, back, deadline)
        if found is not None and math.hypot(found.parameter - g, p_new - p) <= ds_max:
            pts.append((float(found.parameter), float(p_new), found.state, found, len(info)))
            slope = (found.parameter - g) / (p_new - p)
            h = min(h * 1.5, ds_max)
            continue
        if found is not None:  # the event moved more than ds_max: a smaller step
            h = 0.5 * math.hypot(found.parameter - g, p_new - p) / 1.5
        else:
            h *= 0.5
        if h < ds_min:
            # the event ends between p and p_new: a codimension-two point (another event or a smooth
            # bifurcation comes first), located by bisection in p
            return _codim2(tracer, pts, sign, p_new, info, out, deadline)
    return out


def _codim2(tracer, pts, sign, p_bad, why, out, deadline):
    """Bisect in p between the locus's last point and p_bad (where its event was not found): the end."""
    g, p, x, sp, _ = pts[-1]
    a, b = p, p_bad
    reason = why
    for _ in range(60):  # bounded: bisection to 1e-9 relative
        if abs(b - a) <= 1e-9 * max(1.0, abs(a)):
            break
        if deadline is not None and time.monotonic() > deadline:
            break
        mid = 0.5 * (a + b)
        g_pred = g if len(pts) < 2 else g + (g - pts[-2][0]) / (p - pts[-2][1]) * (mid - p)
        found, info = tracer.locate(x, g_pred, mid, _BACK_MIN, deadline)
        if found is not None:
            a = mid
            pts.append((float(found.parameter), float(mid), found.state, found, len(info)))
            g, p, x, sp = float(found.parameter), mid, found.state, found
        else:
            b, reason = mid, info
    out["end"] = "event"
    out["message"] = f"the {tracer.kind} locus ends: {reason}"
    out["end_point"] = _end_point("pattern-change", g, a, x, sp, f"codimension-two point: {reason}", interval=(a, b),
                                  located=abs(b - a) <= 1e-9 * max(1.0, abs(a)) * 1.01)
    return out
