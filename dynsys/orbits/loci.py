"""Two-parameter continuation of fold and flip loci: codimension-one curves in (Γ, r).

A fold (flip) of a periodic orbit of m steps is a solution of the augmented system

    G(x, Γ, r) = P^m(x; Γ, r) - x = 0,       g(x, Γ, r) = det(M ∓ I) = 0,

x = (φ, w⁻), M = ∂P^m/∂x the monodromy (``-`` for a fold: a multiplier +1; ``+``
for a flip: a multiplier -1).  Three equations in four unknowns: with Γ and r
both free the solutions form a curve, the fold or flip *locus*, which
:func:`continue_locus` follows by pseudo-arclength continuation (as AUTO-07p's
two-parameter continuation of limit points and period doublings, MatCont's
``LP``/``PD`` curves): tangent predictor (the null vector of the 3×4 Jacobian),
Newton corrector with the arclength condition, step control.

The first two rows of the Jacobian are the map's own exact derivatives (the
kernel's closed-form step derivatives with their Γ and r columns).  The row of
``g`` needs second derivatives of the map; they are central differences of the
exact monodromy (MatCont's default for the test function's gradient).  They
enter only the Newton matrix, never the residual: the corrector converges to
the exact root of ``(G, g)`` — computed from exact derivatives — and a located
locus point satisfies ``|G| <= newton_tol`` and ``|g| <= newton_tol`` whatever the
differences' error (it changes the convergence rate, not the root).

Like a branch, a locus is piecewise smooth: it ends where the orbit's step pattern
or flights change (a flight grazes the plate, an impact starts to chatter), at a
codimension-two point located by bisection on the arclength and classified as on
a branch (``dynsys.orbits.events._classify_nonsmooth()``); where Γ
reaches the model's domain Γ > 1; at the end of the requested r range; or at a
bound (steps, Newton, wall clock).  Units: Γ and r dimensionless, phases rad,
velocities g/ω.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from dynsys._budget import as_budget
from dynsys._results import Result, dataset
from dynsys._validate import ParameterError, check_choice, check_finite
from dynsys.config.effects import Effects
from dynsys.model.hybrid import reduce_phase, wrap_phase as _wrap
from dynsys.model.records import SolverLocal, Status, multiplier_json
from dynsys.orbits.branch import _UNITS, Branch, ContinuationParameters, SpecialPoint, _complex, _float, _plain
from dynsys.orbits.events import _classify_nonsmooth
from dynsys.orbits.family import CORRECTOR_REACH, FD_STEP, _Augmented, _continuous, _Family, _null

__all__ = ["Locus", "LOCUS_KINDS", "LOCUS_PARAMETERS", "LOCUS_ENDS", "GAMMA_DOMAIN_MIN", "FD_STEP", "continue_locus"]

LOCUS_KINDS: tuple[str, ...] = ("fold", "flip")
"""Codimension-one points whose loci :func:`continue_locus` follows."""

LOCUS_ENDS: dict[str, str] = {
    "range": "the second parameter reached the end of the requested range",
    "domain": "Γ reached the model's domain end Γ = 1 (a take-off window needs Γ > 1)",
    "event": "a nonsmooth event the locus cannot pass (the orbit's pattern or flights change: a codimension-two point)",
    "steps": "the bound on continuation steps (ContinuationParameters.max_steps) was reached",
    "newton": "the corrector did not converge even at the smallest step (ContinuationParameters.ds_min)",
    "time": "the wall-clock budget (max_seconds) ran out",
}
"""Why one direction of a locus ended, with its message."""

GAMMA_DOMAIN_MIN: float = 1.0 + 1e-9
"""Smallest Γ a locus is followed to (the model needs Γ > 1; a locus reaching it ends ``domain``)."""

_NAMES = {"restitution": "r", "drag": "drag coefficient"}

_LOCATE_R = 1e-12
"""Width in r (relative) to which a locus's nonsmooth end is bracketed."""


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class Locus(SolverLocal, Result):
    """A fold or flip locus in (Γ, r): columnar points, its ends, how it was computed.

    Attributes
    ----------
    kind : str
        ``"fold"`` (a multiplier +1) or ``"flip"`` (-1), :data:`LOCUS_KINDS`.
    pattern : str
        Step pattern of the orbit along the locus; ``period`` its plate cycles.
    parameter : str
        The second free parameter: ``"restitution"`` (r) or ``"drag"`` (the drag
        coefficient, SI as :class:`~dynsys.config.effects.Drag`).
    gamma, values : ndarray
        The points: Γ and the second parameter (ordered by arclength, the second
        parameter increasing at the start); ``restitution`` is ``values`` for an
        r-locus.
    phase, relative_velocity : ndarray
        The orbit's first impact (rad, g/ω).
    multipliers : ndarray
        Multipliers (complex), in increasing modulus; one is ±1 to the corrector's tolerance.
    test : ndarray
        ``g = det(M ∓ I)`` at every point (≤ ``settings.newton_tol``).
    newton_iterations, step : ndarray
    ends : tuple of SpecialPoint
        One per direction (``parameter`` = r at the end, ``state`` the orbit there,
        ``detail`` names Γ): a codimension-two point (``grazing``, ``chatter-onset``, ...)
        or ``range-end``.
    end : dict
        ``{"down": key, "up": key}`` of :data:`LOCUS_ENDS`.
    status : Status
        ``COMPLETED`` when both ends are the range, ``PARTIAL`` otherwise, ``TIME_LIMIT``.
    message : str
    effects : Effects
        The effects at the start (its restitution is the start's r; r varies).
    engine : str
    settings : ContinuationParameters
    seed : (float, float)
        (Γ, r) of the special point the locus was started from.
    """

    kind: str
    pattern: str
    period: int
    gamma: np.ndarray
    values: np.ndarray
    phase: np.ndarray
    relative_velocity: np.ndarray
    multipliers: np.ndarray
    test: np.ndarray
    newton_iterations: np.ndarray
    step: np.ndarray
    ends: tuple
    end: dict
    status: Status
    message: str
    effects: Effects
    engine: str
    settings: ContinuationParameters
    seed: tuple
    parameter: str = "restitution"
    algorithm: str = ("pseudo-arclength on (G, det(M ∓ I)) = 0 with two parameters free (tangent predictor, Newton "
                      "corrector: exact map derivatives, central differences of the monodromy for the test row)")
    elapsed_s: float = math.nan
    precision: np.ndarray = None
    """Each point's bound on its Γ error (an event locus: the located event's precision; NaN for a fold or flip
    locus, whose points solve their equations to ``settings.newton_tol``)."""
    method: str = "augmented"
    """``"augmented"`` (Newton on (G, det(M ∓ I)), :func:`continue_locus`) or ``"event"`` (located nonsmooth events,
    :func:`dynsys.orbits.event_loci.continue_event_locus`)."""
    towards: float = 1.0
    """An event locus: +1 if the event lies above its orbit's valid side in Γ, -1 below."""
    solver: object = dataclasses.field(default=None, repr=False, compare=False)

    _figure = "dynsys.explore.continuation_plots:plot_locus"

    def __post_init__(self):
        put = object.__setattr__
        n = len(np.asarray(self.gamma))
        for f in ("gamma", "values", "phase", "relative_velocity", "test", "step"):
            put(self, f, np.asarray(getattr(self, f), dtype=np.float64).reshape(n))
        put(self, "multipliers", np.asarray(self.multipliers, dtype=np.complex128).reshape(n, -1))
        put(self, "newton_iterations", np.asarray(self.newton_iterations, dtype=np.int64).reshape(n))
        put(self, "status", Status(self.status))
        put(self, "period", int(self.period))
        put(self, "ends", tuple(self.ends))
        put(self, "end", _plain(dict(self.end)))
        put(self, "seed", tuple(float(x) for x in self.seed))
        put(self, "elapsed_s", float(self.elapsed_s))
        put(self, "towards", float(self.towards))
        if self.precision is None:
            put(self, "precision", np.full(n, math.nan))
        put(self, "precision", np.asarray(self.precision, dtype=np.float64).reshape(n))

    def __len__(self) -> int:
        return len(self.gamma)

    @property
    def signature(self) -> str:
        return f"{self.period}T:{self.pattern}"

    @property
    def restitution(self) -> np.ndarray:
        """The r of every point (an r-locus), else the constant r of the effects."""
        if self.parameter == "restitution":
            return self.values
        return np.full(len(self.values), self.effects.restitution)

    @property
    def range(self) -> tuple[float, float]:
        """The second parameter's range covered."""
        return float(np.min(self.values)), float(np.max(self.values))

    r_range = range

    def at(self, r: float) -> list:
        """Γ of every locus point at the second parameter ``r`` (solved there: Newton on (G, g) with it fixed).

        A locus that turns in the parameter crosses a value more than once; each
        crossing between consecutive points is solved from the nearer point.  Empty
        if ``r`` is outside the locus.
        """
        r = check_finite("r", r)
        if self.method == "event":
            return self._event_at(r)
        aug = _Augmented(self.kind, self.effects, self.solver if self.solver is not None else self.engine,
                         self.pattern, self.period, self.parameter)
        out = []
        v = self.values
        for i in range(len(v) - 1):
            lo, hi = sorted((v[i], v[i + 1]))
            if lo <= r <= hi and (r != v[i + 1] or i + 1 == len(v) - 1):
                j = i if abs(v[i] - r) <= abs(v[i + 1] - r) else i + 1
                u = np.array([self.phase[j], self.relative_velocity[j], self.gamma[j], r])
                c = aug.correct(u, None, self.settings)
                if c is not None and not any(abs(c[0][2] - g) < 1e-9 for g in out):
                    out.append(float(c[0][2]))
        return out

    def _event_at(self, r):
        """An event locus at r: the event located there from the nearer point of each crossing."""
        from dynsys.orbits.event_tracer import _Tracer

        tracer = _Tracer(self.kind, self.pattern, self.period, self.effects,
                         self.solver if self.solver is not None else self.engine, self.parameter, self.towards,
                         ContinuationParameters(ds=1e-3, ds_max=0.01))
        out = []
        v = self.values
        for i in range(len(v) - 1):
            lo, hi = sorted((v[i], v[i + 1]))
            if lo <= r <= hi and (r != v[i + 1] or i + 1 == len(v) - 1):
                j = i if abs(v[i] - r) <= abs(v[i + 1] - r) else i + 1
                if r == v[j]:
                    g = float(self.gamma[j])
                else:
                    g_pred = float(self.gamma[i] + (self.gamma[i + 1] - self.gamma[i]) * (r - v[i]) / (v[i + 1] - v[i]))
                    sp, _ = tracer.locate((self.phase[j], self.relative_velocity[j]), g_pred, r,
                                          max(1e-4, abs(float(self.gamma[i + 1] - self.gamma[i]))), None)
                    if sp is None:
                        continue
                    g = float(sp.parameter)
                if not any(abs(g - q) < 1e-9 for q in out):
                    out.append(g)
        return out

    def to_dict(self) -> dict:
        """JSON-ready (``dynsys chart --json``)."""
        return {"kind": self.kind, "signature": self.signature, "pattern": self.pattern, "period": self.period,
                "parameter": self.parameter,
                "points": {"gamma": self.gamma.tolist(), self.parameter: self.values.tolist(),
                           "phase": self.phase.tolist(), "relative_velocity": self.relative_velocity.tolist(),
                           "multipliers": [[multiplier_json(z) for z in row] for row in self.multipliers],
                           "test": self.test.tolist(), "newton_iterations": self.newton_iterations.tolist(),
                           "step": self.step.tolist()},
                "ends": [sp.to_dict() for sp in self.ends], "end": dict(self.end), "status": self.status.value,
                "message": self.message, "effects": self.effects.to_dict(), "engine": self.engine,
                "settings": self.settings.to_dict(), "seed": list(self.seed), "algorithm": self.algorithm,
                "elapsed_s": self.elapsed_s, "method": self.method, "towards": self.towards,
                "precision": [None if not math.isfinite(x) else float(x) for x in self.precision],
                "units": {"gamma": "dimensionless Γ = 4π²f²A/g", "restitution": "dimensionless r",
                          "phase": "rad", "relative_velocity": "g/ω"}}

    @classmethod
    def from_dict(cls, d: dict) -> "Locus":
        """Inverse of :meth:`to_dict`: the locus as data (no engine instance: ``engine`` names it)."""
        if isinstance(d, cls):
            return d
        P = d["points"]
        parameter = d.get("parameter", "restitution")
        n = len(P["gamma"])

        def arr(key, dtype=float):
            return np.array([_float(x) for x in P[key]] if dtype is float else P[key], dtype=dtype) if n else \
                np.zeros(0, dtype=dtype)

        mult = np.array([[_complex(z) for z in row] for row in P["multipliers"]], dtype=complex).reshape(n, -1)
        return cls(kind=d["kind"], pattern=d["pattern"], period=int(d["period"]), gamma=arr("gamma"),
                   values=arr(parameter), phase=arr("phase"), relative_velocity=arr("relative_velocity"),
                   multipliers=mult, test=arr("test"), newton_iterations=arr("newton_iterations", np.int64),
                   step=arr("step"), ends=tuple(SpecialPoint.from_dict(e) for e in d["ends"]), end=dict(d["end"]),
                   status=Status(d["status"]), message=d["message"], effects=Effects.from_dict(d.get("effects")),
                   engine=d["engine"], settings=ContinuationParameters.from_dict(d["settings"]),
                   seed=tuple(float(x) for x in d["seed"]), parameter=parameter,
                   algorithm=d.get("algorithm", cls.algorithm), elapsed_s=_float(d.get("elapsed_s")),
                   precision=np.array([_float(x) for x in d.get("precision", [None] * n)], dtype=float),
                   method=d.get("method", "augmented"), towards=float(d.get("towards", 1.0)))

    def to_xarray(self):
        """The points as an ``xarray.Dataset`` over ``point`` with CF attributes (needs the ``dynsys[data]`` extra)."""
        mult = np.asarray(self.multipliers)
        pt = ("point",)
        name = _NAMES.get(self.parameter, self.parameter)
        variables = {
            "gamma": (pt, self.gamma, "1", "dimensionless plate acceleration Γ of the locus point"),
            self.parameter: (pt, self.values, "1" if self.parameter == "restitution" else "",
                             f"second free parameter ({name}) of the locus point"),
            "phase": (pt, self.phase, "rad", "phase of the orbit's first impact"),
            "relative_velocity": (pt, self.relative_velocity, "g/ω", "landing relative velocity of the first impact"),
            "multiplier_re": (("point", "k"), mult.real, "1", "Floquet multipliers, real part"),
            "multiplier_im": (("point", "k"), mult.imag, "1", "Floquet multipliers, imaginary part"),
            "test": (pt, self.test, "1", "the locus's vanishing quantity at the point"),
            "newton_iterations": (pt, self.newton_iterations, "1", "corrector iterations"),
            "precision": (pt, self.precision, "1", "bound on the point's error in Γ (NaN: solved to newton_tol)"),
        }
        coords = {"point": (pt, np.arange(len(self.gamma)), "1", "index of the locus point"),
                  "k": (("k",), np.arange(mult.shape[1] if mult.ndim == 2 else 2), "1", "index of the multiplier")}
        return dataset(variables, coords=coords, record=self, attrs={
            "Conventions": "CF-1.8", "kind": self.kind, "signature": self.signature, "parameter": self.parameter,
            "parameter_units": _UNITS[self.parameter], "end": self.end,
            "ends": [e.to_dict() for e in self.ends], "settings": self.settings.to_dict(), "seed": list(self.seed),
            "algorithm": self.algorithm, "method": self.method, "towards": self.towards})

    def __repr__(self) -> str:
        lo, hi = self.range if len(self) else (math.nan, math.nan)
        name = "r" if self.parameter == "restitution" else self.parameter
        ends = ", ".join(f"{e.kind}@{name}={e.parameter:.10g}" for e in self.ends)
        return (f"Locus({self.kind} of {self.signature}, {len(self)} points, {name} in [{lo:.10g}, {hi:.10g}], "
                f"ends: {ends}; status={self.status.value!r}, engine={self.engine!r})")


class _LocusRun:
    def __init__(self):
        self.u, self.mult, self.test, self.iters, self.steps = [], [], [], [], []
        self.end_point = None
        self.end, self.message = "steps", ""

    def add(self, u, R, ms, it, h):
        from dynsys.orbits.returnmap import multipliers_of

        self.u.append(np.array(u, dtype=float))
        self.mult.append(np.asarray(multipliers_of(ms.monodromy), dtype=complex))
        self.test.append(float(R[2]))
        self.iters.append(int(it))
        self.steps.append(float(h))


def _end_point(aug, kind, u, ms, detail, value=math.nan, interval=None, located=True):
    from dynsys.orbits.returnmap import multipliers_of

    r = float(u[3])
    iv = (r, r) if interval is None else tuple(sorted(interval))
    return SpecialPoint(kind=kind, index=0, parameter=r, interval=iv, precision=iv[1] - iv[0],
                        state=(float(u[0]), float(u[1])), multipliers=np.asarray(multipliers_of(ms.monodromy)),
                        test_values=(value, math.nan), located=located,
                        detail=f"{detail} (at Γ = {float(u[2])!r}, {_NAMES[aug.parameter]} = {r!r})")


def _march_locus(aug, u0, t0, sign, settings, lo, hi, deadline) -> _LocusRun:
    run = _LocusRun()
    c0 = aug.correct(u0, None, settings)
    if c0 is None:
        run.end, run.message = "newton", "the start is not a point of the locus"
        return run
    u, R, J, ms, it = c0
    run.add(u, R, ms, it, 0.0)
    t = _null(J, sign * t0)
    if t is None:
        run.end, run.message = "newton", "the tangent is undefined at the start"
        return run
    h = settings.ds
    for _ in range(settings.max_steps):
        if deadline is not None and time.monotonic() > deadline:
            run.end = "time"
            return run
        pred = u + h * t
        pred[0] = reduce_phase(pred[0])[1]
        over_r = not lo <= pred[3] <= hi
        over_g = pred[2] < GAMMA_DOMAIN_MIN
        if over_r or over_g:
            # stop exactly at the end: r at its bound (corrector with r fixed), or Γ at the domain end
            if over_r:
                bound = hi if pred[3] > hi else lo
                if abs(u[3] - bound) <= 1e-14:
                    run.end, run.end_point = "range", _end_point(aug, "range-end", u, ms,
                                                                 "the end of the requested range")
                    return run
                frac = (bound - u[3]) / (pred[3] - u[3])
                p = u + h * min(max(frac, 0.0), 1.0) * t
                p[3] = bound
                c = aug.correct(p, None, settings)
                kind, end, what = "range-end", "range", "the end of the requested range"
            else:
                frac = (GAMMA_DOMAIN_MIN - u[2]) / (pred[2] - u[2])
                p = u + h * min(max(frac, 0.0), 1.0) * t
                p[2] = GAMMA_DOMAIN_MIN
                c = aug.correct(p, None, settings, fixed=2)  # the locus point at the domain end, Γ held
                kind, end, what = "range-end", "domain", "Γ reached the model's domain end"
            if c is not None and aug.valid(c[3], c[0]) and _continuous(ms, c[3], h):
                run.add(c[0], c[1], c[3], c[4], h)
                run.end, run.end_point = end, _end_point(aug, kind, c[0], c[3], what)
                return run
            h *= 0.5
            if h < settings.ds_min:
                run.end, run.message = "newton", "no locus point at the end of the range"
                return run
            continue
        c = aug.correct(pred, t, settings)
        if c is not None and float(np.max(np.abs(np.r_[_wrap(c[0][0] - pred[0]), c[0][1:] - pred[1:]]))) > \
                CORRECTOR_REACH * h + 1e-10:
            c = None  # another solution of the same equations: a smaller step
        ok = c is not None and aug.valid(c[3], c[0]) and _continuous(ms, c[3], h)
        if not ok:
            h *= 0.5
            if h < settings.ds_min:
                run.end_point = _locate_locus_end(aug, u, t, 2.0 * h, ms, settings)
                run.end = "event" if run.end_point.kind != "pattern-change" else "newton"
                run.message = run.end_point.detail
                return run
            continue
        u_new, R, J, ms_new, it = c
        t_new = _null(J, t)
        if t_new is None:
            run.end, run.message = "newton", "the tangent is undefined (singular Jacobian)"
            return run
        run.add(u_new, R, ms_new, it, h)
        u, t, ms = u_new, t_new, ms_new
        h = min(h * settings.growth, settings.ds_max) if it <= 3 else (h * 0.7 if it >= 6 else h)
        h = max(h, settings.ds_min)
    run.end = "steps"
    return run


def _locate_locus_end(aug, u, t, h, ms, settings):
    """Bisection on the arclength of where the locus's orbit changes its pattern or flights; classified."""
    a, b = 0.0, h
    ua, ta, ms_a = np.array(u, dtype=float), np.array(t, dtype=float), ms
    for _ in range(200):  # bounded: halving an arclength bracket to rounding
        width_r = (b - a) * max(abs(float(ta[3])), 1e-12)
        width_g = (b - a) * max(abs(float(ta[2])), 1e-12)
        if max(width_r, width_g) <= _LOCATE_R or b - a <= 4e-16 * max(h, 1e-300):
            break
        mid = 0.5 * (a + b)
        pred = ua + (mid - a) * ta
        pred[0] = reduce_phase(pred[0])[1]
        c = aug.correct(pred, ta, settings)
        if c is not None and aug.valid(c[3], c[0]) and _continuous(ms_a, c[3], mid - a):
            tn = _null(c[2], ta)
            a, ua, ms_a = mid, np.array(c[0], dtype=float), c[3]
            if tn is not None:
                ta = tn
        else:
            b = mid
    r_b = float(ua[3] + (b - a) * ta[3])
    # the pattern just past the end: the valid state stepped at the far end's parameters
    after = "?"
    far = ua + (b - a) * ta
    mp = aug.fam.map_at(float(far[3]))
    if mp is not None and far[2] > 1.0:
        past = mp.steps(float(ua[0]), float(ua[1]), float(far[2]), aug.m, jacobians=False)
        if past.n:
            after = past.kind
    eff = aug.fam.effects
    if aug.parameter == "restitution":
        eff = dataclasses.replace(eff, restitution=float(ua[3]))
        spec = aug.fam.engine_spec
    else:
        eff = dataclasses.replace(eff, drag=dataclasses.replace(eff.drag, coefficient=float(ua[3])))
        spec = aug.fam.map_at(float(ua[3])).engine  # the engine built at that coefficient (its drive kept)
    fam_g = _Family("gamma", float(ua[2]), eff, spec, aug.pattern, aug.period, aug.m)
    kind, detail, value = _classify_nonsmooth(fam_g, (ua[0], ua[1], ua[2]), ms_a, after)
    located = abs(r_b - float(ua[3])) <= 10.0 * _LOCATE_R
    return _end_point(aug, kind, ua, ms_a, f"the {aug.kind} locus ends: {detail}", value,
                      (float(ua[3]), r_b), located)


LOCUS_PARAMETERS: tuple[str, ...] = ("restitution", "drag")
"""The second free parameter of a locus (Γ is the first)."""


def continue_locus(branch: Branch, point: SpecialPoint, *, parameter: str = "restitution", to=(0.01, 0.95),
                   settings: ContinuationParameters | None = None, max_seconds: float | None = None) -> Locus:
    """Follow the fold or flip ``point`` of a Γ-branch as a curve in (Γ, p), both ways.

    Parameters
    ----------
    branch : Branch
        A branch continued in Γ (``parameter == "gamma"``): on the kernel engine for
        p = r (the Γ and r columns of the map's derivative are the kernel's closed
        forms), on heyoka for p = the drag coefficient (its variational columns,
        :meth:`dynsys.engines.heyoka.HeyokaEngine.parameter_derivative`).
    point : SpecialPoint
        One of its located ``fold`` or ``flip`` points (:data:`LOCUS_KINDS`).
    parameter : {"restitution", "drag"}
        The second free parameter (:data:`LOCUS_PARAMETERS`).
    to : (float, float)
        Its range: inside [0, 1) for r; >= 0 for a drag coefficient (SI, as ``Drag``).
    settings : ContinuationParameters, optional
        Step sizes are in the units of (φ rad, w⁻ g/ω, Γ, p).  Default ``ds=1e-3,
        ds_max=0.02`` (r), ``ds=1e-2, ds_max=0.1`` (drag).
    max_seconds : float, optional
        Wall-clock budget (the locus then ends ``time``, ``Status.TIME_LIMIT``).

    Returns
    -------
    Locus
    """
    if not isinstance(branch, Branch):
        raise ParameterError("branch", f"<{type(branch).__name__}>", "must be a dynsys Branch")
    if branch.parameter != "gamma":
        raise ParameterError("branch", branch.parameter, "must be continued in gamma (a Γ-branch)")
    if not isinstance(point, SpecialPoint):
        raise ParameterError("point", f"<{type(point).__name__}>", "must be a SpecialPoint of the branch")
    check_choice("point", point.kind, LOCUS_KINDS)
    if not point.located:
        raise ParameterError("point", point.kind, "was not located (its bracket is too wide to start a locus)")
    check_choice("parameter", parameter, LOCUS_PARAMETERS)
    eng = branch.engine if isinstance(branch.engine, str) else branch.engine.name
    spec = branch.solver if branch.solver is not None else eng
    if parameter == "restitution":
        if eng != "kernel":
            raise ParameterError("branch", eng, "must be on the kernel engine for an r-locus (the only one with Γ "
                                                "and r derivative columns)")
        if branch.effects.drag is not None:
            raise ParameterError("branch", "drag", "has drag: follow its locus in the drag coefficient instead")
    else:
        if branch.effects.drag is None:
            raise ParameterError("parameter", parameter, "needs a branch with drag (effects.drag)")
        mp = _Family.of_branch(branch).map_at(branch.effects.drag.coefficient)
        if mp is None or getattr(mp.engine, "parameter_derivative", None) is None:
            raise ParameterError("branch", eng, "must be on an engine with parameter derivatives (heyoka)")
    try:
        lo, hi = (check_finite("to", v) for v in to)
    except (TypeError, ValueError):
        raise ParameterError("to", to, "must be a pair (lo, hi)") from None
    if parameter == "restitution" and not (0.0 <= lo < hi < 1.0):
        raise ParameterError("to", to, "must give 0 <= lo < hi < 1 (restitution)")
    if parameter == "drag" and not (0.0 <= lo < hi):
        raise ParameterError("to", to, "must give 0 <= lo < hi (drag coefficient, SI)")
    r0 = branch.effects.restitution if parameter == "restitution" else branch.effects.drag.coefficient
    if not lo <= r0 <= hi:
        raise ParameterError("to", to, f"must contain the branch's {parameter} = {r0!r}")
    if settings is None:
        settings = (ContinuationParameters(ds=1e-3, ds_max=0.02) if parameter == "restitution"
                    else ContinuationParameters(ds=1e-2, ds_max=0.1))
    if not isinstance(settings, ContinuationParameters):
        raise ParameterError("settings", settings, "must be a ContinuationParameters")
    budget = as_budget(max_seconds)  # seconds, a shared Budget, or None (dynsys._budget)
    deadline = time.monotonic() + budget.remaining() if budget.limited else None
    t_start = time.perf_counter()
    aug = _Augmented(point.kind, branch.effects, spec, branch.pattern, branch.period, parameter)
    u0 = np.array([point.state[0], point.state[1], point.parameter, r0], dtype=float)
    c0 = aug.correct(u0, None, settings)
    if c0 is None:
        raise ParameterError("point", point.kind, f"at Γ = {point.parameter!r} is not a {point.kind} of "
                                                  f"{branch.signature} to the corrector's tolerance")
    t0 = _null(c0[2])
    if t0 is None:
        raise ParameterError("point", point.kind, "has an undefined locus tangent (singular augmented Jacobian)")
    if t0[3] < 0.0:
        t0 = -t0
    runs = {name: _march_locus(aug, c0[0], t0, sign, settings, lo, hi, deadline)
            for sign, name in ((-1.0, "down"), (1.0, "up"))}
    down, up = runs["down"], runs["up"]
    idx = [(down, i) for i in range(len(down.u) - 1, -1, -1)] + [(up, i) for i in range(1, len(up.u))]

    def col(attr, dtype=float):
        return np.array([getattr(run, attr)[i] for run, i in idx], dtype=dtype)

    U = col("u").reshape(-1, 4)
    ends = tuple(r.end_point for r in (down, up) if r.end_point is not None)
    end = {"down": down.end, "up": up.end}
    if "time" in end.values():
        status = Status.TIME_LIMIT
    elif all(v in ("range", "domain", "event") for v in end.values()):
        status = Status.COMPLETED  # every end is a property of the locus (not a bound of the computation)
    else:
        status = Status.PARTIAL
    msgs = [f"{name}: {LOCUS_ENDS[r.end]}" + (f" ({r.message})" if r.message else "") for name, r in runs.items()]
    return Locus(kind=point.kind, pattern=branch.pattern, period=branch.period, gamma=U[:, 2], values=U[:, 3],
                 parameter=parameter, solver=None if isinstance(spec, str) else spec,
                 phase=U[:, 0], relative_velocity=U[:, 1], multipliers=col("mult", complex).reshape(-1, 2),
                 test=col("test"), newton_iterations=col("iters", np.int64), step=col("steps"), ends=ends, end=end,
                 status=status, message="; ".join(msgs), effects=branch.effects, engine=eng, settings=settings,
                 seed=(float(point.parameter), float(r0)), elapsed_s=time.perf_counter() - t_start)
