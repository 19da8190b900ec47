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

import contextvars
import dataclasses
import math
import time

import numpy as np

from dynsys._budget import as_budget
from dynsys._validate import ParameterError, check_choice, check_finite, check_positive, check_positive_int
from dynsys.config.effects import Drag, Effects
from dynsys.model.hybrid import reduce_phase, wrap_phase as _wrap
from dynsys.model.records import SolverLocal, Status, multiplier_json, worst_status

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

PARAMETERS: tuple[str, ...] = ("gamma", "restitution", "drag")
"""Continuation parameters: Γ, the restitution r, the drag coefficient (SI, as :class:`Drag`)."""

LOCATE_RTOL: float = 1e-12
"""Relative width (in the parameter) to which special points are bracketed."""

SPECIAL_KINDS: tuple[str, ...] = ("fold", "flip", "neimark-sacker", "loss-of-sticking", "onset-of-sticking",
                                  "grazing", "chatter-onset", "chatter-end", "pattern-change", "range-end")
"""Kinds of :class:`SpecialPoint`."""

BRANCH_ENDS: dict[str, str] = {
    "range": "the parameter reached the end of the requested range",
    "event": "a nonsmooth event the branch cannot pass (its pattern or flights change; see the last special point)",
    "steps": "the bound on continuation steps (ContinuationParameters.max_steps) was reached",
    "newton": "the corrector did not converge even at the smallest step (ContinuationParameters.ds_min)",
    "time": "the wall-clock budget (max_seconds) ran out",
    "stop": "stopped at a special point, as asked (stop_at)",
}
"""Why a branch ended (:attr:`Branch.end`), with its message."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class ContinuationParameters:
    """The record of a continuation's settings (BifurcationKit's ``ContinuationPar``).

    Parameters
    ----------
    ds : float, default 1e-3
        First arclength step (in the units of (φ rad, w⁻ g/ω, p)).
    ds_min, ds_max : float, default 1e-9, 0.05
        Bounds of the step size; a corrector that fails at ``ds_min`` ends the branch.
    max_steps : int, default 10000
        Bound on continuation steps per direction.
    newton_tol : float, default 1e-12
        Corrector tolerance on ``|G|`` (rad; g/ω relative above 1 g/ω).
    newton_max_iter : int, default 10
        Bound on corrector iterations per step.
    growth : float, default 1.5
        Step growth after an easy step (<= 3 iterations).
    detect : bool, default True
        Detect and locate folds, flips and Neimark-Sacker points.
    """

    ds: float = 1e-3
    ds_min: float = 1e-9
    ds_max: float = 0.05
    max_steps: int = 10_000
    newton_tol: float = 1e-12
    newton_max_iter: int = 10
    growth: float = 1.5
    detect: bool = True

    def __post_init__(self):
        for f in ("ds", "ds_min", "ds_max", "newton_tol", "growth"):
            object.__setattr__(self, f, check_positive(f, getattr(self, f)))
        for f in ("max_steps", "newton_max_iter"):
            object.__setattr__(self, f, check_positive_int(f, getattr(self, f)))
        if not self.ds_min <= self.ds <= self.ds_max:
            raise ParameterError("ds", self.ds, f"must lie in [ds_min, ds_max] = [{self.ds_min}, {self.ds_max}]")
        if not self.growth > 1.0:
            raise ParameterError("growth", self.growth, "must be > 1")
        if not isinstance(self.detect, bool):
            raise ParameterError("detect", self.detect, "must be True or False")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True, kw_only=True)
class SpecialPoint:
    """A located special point of a branch.

    Attributes
    ----------
    kind : str
        One of :data:`SPECIAL_KINDS`.
    index : int
        Index of the branch point just before it.
    parameter : float
        The located parameter value.
    interval : (float, float)
        The final bracket of the parameter.
    precision : float
        Its width (the bound on the error of ``parameter``).
    state : (float, float)
        (φ rad, w⁻ g/ω) of the orbit's first impact at the point.
    multipliers : numpy.ndarray
        The multipliers there.
    test_values : (float, float)
        The test function at the bracket's ends (smooth events: of opposite signs;
        nonsmooth events: the vanishing quantity at the valid end, and NaN).
    located : bool
        True when bracketed to :data:`LOCATE_RTOL`.
    detail : str
    """

    kind: str
    index: int
    parameter: float
    interval: tuple
    precision: float
    state: tuple
    multipliers: np.ndarray
    test_values: tuple
    located: bool = True
    detail: str = ""

    def to_dict(self) -> dict:
        return {"kind": self.kind, "index": self.index, "parameter": self.parameter, "interval": list(self.interval),
                "precision": self.precision, "state": list(self.state),
                "multipliers": [multiplier_json(z) for z in np.asarray(self.multipliers)],
                "test_values": [None if not math.isfinite(v) else v for v in self.test_values],
                "located": self.located, "detail": self.detail}


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class Branch(SolverLocal):
    """A branch of periodic orbits (columnar points, special points, how it ended).

    Attributes
    ----------
    parameter : str
        ``"gamma"``, ``"restitution"`` or ``"drag"`` (:data:`PARAMETERS`).
    values : ndarray
        The parameter at each point (Γ, r, or the drag coefficient in SI).
    phase, relative_velocity : ndarray
        The orbit's first impact at each point (rad, g/ω).
    multipliers : ndarray
        Multipliers (complex), in increasing modulus.
    stable : ndarray
    newton_iterations : ndarray
    step : ndarray
        Arclength step that reached each point (0 for the first).
    fold_test, flip_test : ndarray
        det(M - I) and det(M + I) at each point.
    impact_phases, impact_velocities : ndarray
        Every impact of the orbit at each point, shape (points, m) (rad, g/ω; column 0
        is the first impact, ``phase`` and ``relative_velocity``).
    pattern : str
        The step pattern of every orbit of the branch.
    period : int
        Plate cycles per period.
    special_points : tuple of SpecialPoint
    status : Status
        ``COMPLETED`` (each end is a property of the branch: the range end, a nonsmooth event
        the family cannot pass, or a ``stop_at`` point), ``PARTIAL`` (an end set by a bound of
        the computation: ``steps`` or ``newton``), or ``TIME_LIMIT``.
    end : str
        A key of :data:`BRANCH_ENDS`; ``message`` says more.
    message : str
    gamma, effects : float, Effects
        The fixed parameters (Γ is the varying one when ``parameter == "gamma"``).
    engine : str
    settings : ContinuationParameters
    algorithm : str
    elapsed_s : float
    """

    parameter: str
    values: np.ndarray
    phase: np.ndarray
    relative_velocity: np.ndarray
    multipliers: np.ndarray
    stable: np.ndarray
    newton_iterations: np.ndarray
    step: np.ndarray
    fold_test: np.ndarray
    flip_test: np.ndarray
    impact_phases: np.ndarray
    impact_velocities: np.ndarray
    pattern: str
    period: int
    special_points: tuple
    status: Status
    end: str
    message: str
    gamma: float
    effects: Effects
    engine: str
    settings: ContinuationParameters
    algorithm: str = "pseudo-arclength (tangent predictor, Newton corrector, step control)"
    elapsed_s: float = math.nan
    solver: object = dataclasses.field(default=None, repr=False, compare=False)
    """The engine instance of the continuation (not serialised, not pickled): re-solving a point,
    switching at a flip or following a locus runs on the same model."""

    def __len__(self) -> int:
        return len(self.values)

    @property
    def signature(self) -> str:
        return f"{self.period}T:{self.pattern}"

    @property
    def range(self) -> tuple[float, float]:
        return float(np.min(self.values)), float(np.max(self.values))

    def of_kind(self, kind: str) -> list:
        return [sp for sp in self.special_points if sp.kind == kind]

    def orbit(self, i: int):
        """The :class:`~dynsys.orbits.returnmap.PeriodicOrbit` at point ``i`` (solved again there)."""
        fam = _Family.of_branch(self)
        return fam.orbit((float(self.phase[i]), float(self.relative_velocity[i])), float(self.values[i]))

    def at(self, value: float) -> list:
        """Every orbit of the branch at parameter ``value`` (a folded branch crosses it more than once).

        Each crossing between consecutive points is solved on the hyperplane
        ``p = value`` (Newton at fixed parameter from the nearer point).
        """
        value = check_finite("value", value)
        fam = _Family.of_branch(self)
        out = []
        v = self.values
        for i in range(len(v) - 1):
            lo, hi = sorted((v[i], v[i + 1]))
            if lo <= value <= hi and (value != v[i + 1] or i + 1 == len(v) - 1):
                j = i if abs(v[i] - value) <= abs(v[i + 1] - value) else i + 1
                orb = fam.solve_at((float(self.phase[j]), float(self.relative_velocity[j])), value)
                if orb is not None and orb.converged and not any(
                        abs(_wrap(orb.phases[0] - o.phases[0])) < 1e-9 for o in out):
                    out.append(orb)
        return out

    def to_dict(self) -> dict:
        """JSON-ready (``dynsys continue --json``)."""
        return {
            "parameter": self.parameter, "signature": self.signature, "pattern": self.pattern, "period": self.period,
            "points": {"values": self.values.tolist(), "phase": self.phase.tolist(),
                       "relative_velocity": self.relative_velocity.tolist(),
                       "multipliers": [[multiplier_json(z) for z in row] for row in self.multipliers],
                       "stable": self.stable.tolist(), "newton_iterations": self.newton_iterations.tolist(),
                       "step": self.step.tolist(), "fold_test": self.fold_test.tolist(),
                       "flip_test": self.flip_test.tolist(), "impact_phases": self.impact_phases.tolist(),
                       "impact_velocities": self.impact_velocities.tolist()},
            "special_points": [sp.to_dict() for sp in self.special_points],
            "status": self.status.value, "end": self.end, "message": self.message,
            "gamma": self.gamma, "effects": self.effects.to_dict(), "engine": self.engine,
            "settings": self.settings.to_dict(), "algorithm": self.algorithm, "elapsed_s": self.elapsed_s,
            "units": {"values": _UNITS[self.parameter], "phase": "rad", "relative_velocity": "g/ω"},
        }

    def to_xarray(self):
        """The points as an ``xarray.Dataset`` over ``point`` (needs the ``dynsys[data]`` extra)."""
        try:
            import xarray as xr
        except ImportError as exc:  # pragma: no cover - the extra is installed in tests
            raise ParameterError("xarray", None, "is needed for Branch.to_xarray: pip install 'dynsys[data]'") from exc
        mult = np.asarray(self.multipliers)
        ds = xr.Dataset(
            {"phase": ("point", self.phase, {"units": "rad"}),
             "relative_velocity": ("point", self.relative_velocity, {"units": "g/ω"}),
             "multiplier_re": (("point", "k"), mult.real), "multiplier_im": (("point", "k"), mult.imag),
             "stable": ("point", self.stable), "newton_iterations": ("point", self.newton_iterations),
             "step": ("point", self.step), "fold_test": ("point", self.fold_test),
             "flip_test": ("point", self.flip_test),
             "impact_phases": (("point", "impact"), self.impact_phases, {"units": "rad"}),
             "impact_velocities": (("point", "impact"), self.impact_velocities, {"units": "g/ω"})},
            coords={self.parameter: ("point", self.values, {"units": _UNITS[self.parameter]}),
                    "point": np.arange(len(self.values)), "k": [0, 1],
                    "impact": np.arange(self.impact_phases.shape[1] if self.impact_phases.ndim == 2 else 0)})
        import json

        ds.attrs.update(signature=self.signature, status=self.status.value, end=self.end, message=self.message,
                        engine=self.engine, effects=json.dumps(self.effects.to_dict()), gamma=self.gamma,
                        special_points=json.dumps([sp.to_dict() for sp in self.special_points]),
                        settings=json.dumps(self.settings.to_dict()), algorithm=self.algorithm)
        return ds

    def __repr__(self) -> str:
        sps = ", ".join(f"{sp.kind}@{sp.parameter:.10g}" for sp in self.special_points) or "none"
        lo, hi = self.range if len(self.values) else (math.nan, math.nan)
        return (f"Branch({self.signature}, {len(self.values)} points, {self.parameter} in [{lo:.10g}, {hi:.10g}], "
                f"special points: {sps}; end={self.end!r}, engine={self.engine!r})")


_UNITS = {"gamma": "dimensionless Γ = 4π²f²A/g", "restitution": "dimensionless r",
          "drag": "SI drag coefficient (1/s linear, 1/m quadratic)"}


# -----------------------------------------------------------------------------
# the family G(x, p) = P^m(x; p) - x on an engine
# -----------------------------------------------------------------------------


class _Family:
    """The orbit equations of one pattern, with the parameter free."""

    def __init__(self, parameter, gamma, effects, engine, pattern, period, m):
        self.parameter = parameter
        self.gamma = gamma
        self.effects = effects
        self.engine_spec = engine
        self.pattern = pattern
        self.period = period
        self.m = m
        self._maps = {}
        self._buf = None

    @classmethod
    def of_branch(cls, br: Branch):
        spec = br.solver if br.solver is not None else br.engine
        return cls(br.parameter, br.gamma, br.effects, spec, br.pattern, br.period, len(br.pattern))

    def map_at(self, p):
        """The returnmap.Map of the model at parameter p (cached per value)."""
        from dynsys.orbits.returnmap import mapper

        key = p if self.parameter != "gamma" else None
        mp = self._maps.get(key)
        if mp is None:
            if self.parameter == "gamma":
                eff = self.effects
            elif self.parameter == "restitution":
                if not 0.0 <= p < 1.0:
                    return None
                eff = dataclasses.replace(self.effects, restitution=p)
            else:
                if p < 0.0:
                    return None
                eff = dataclasses.replace(self.effects, drag=Drag(law=self.effects.drag.law, coefficient=p))
            spec = self.engine_spec
            if isinstance(spec, str):
                mp = mapper(spec, None, eff)
            elif hasattr(spec, "with_effects"):
                mp = mapper(spec.with_effects(eff), None, eff)
            else:
                mp = mapper(spec.name, None, eff)
            if len(self._maps) > 64:
                self._maps.clear()
            self._maps[key] = mp
        return mp

    def gamma_of(self, p):
        return p if self.parameter == "gamma" else self.gamma

    def evaluate(self, x, p):
        """(F (2,), J (2, 3), MapSteps) of G at (x, p), or None if the map fails or leaves the pattern."""
        if (self.parameter == "gamma" and not p > 1.0) or not (x[1] <= 0.0 and math.isfinite(x[0])):
            return None  # no model there (Γ <= 1), or not an impact (w⁻ > 0): the corrector steps back
        mp = self.map_at(p)
        if mp is None:
            return None
        g = self.gamma_of(p)
        raw = getattr(mp.engine, "compose_raw", None)
        if raw is not None and not mp._kw:
            ms = self._fast(raw, x, g, mp)
            if ms is None:
                return None
        else:
            ms = mp.steps(x[0], x[1], g, self.m, jacobians=False)
            if not ms.ok:
                return None
        end = ms.end
        F = np.array([_wrap(end[0] - x[0]), end[1] - x[1]])
        M = ms.monodromy
        if self.parameter == "gamma":
            dp = ms.gamma_derivative
            own = getattr(mp.engine, "parameter_derivative", None)
            if own is not None and not np.isfinite(dp).all():  # steps without their Γ column (heyoka's)
                dp = own(x, g, self.m, "gamma")
        elif self.parameter == "restitution":
            dp = ms.r_derivative
        else:
            dp = _drag_derivative(mp, x, g, self.m)
        J = np.array([[M[0, 0] - 1.0, M[0, 1], dp[0]], [M[1, 0], M[1, 1] - 1.0, dp[1]]])
        return F, J, ms

    def _fast(self, raw, x, g, mp):
        """The kernel's composition into this family's own arrays: a light record (no MapSteps)."""
        from dynsys.step import compiled
        from dynsys.step.kernel import STEP_OK, pattern_of

        if self._buf is None:
            self._buf = compiled.outputs_compose(self.m, False)
        out = self._buf
        code, n, m00, m01, m10, m11, p0, p1, q0, q1, cyc = raw(x[0], x[1], g, self.m, out, mp.law)
        if code != STEP_OK:
            return None
        return _Raw(out, self.m, (m00, m01, m10, m11), (p0, p1), (q0, q1), cyc, pattern_of(out[4][:self.m]))

    def corrector(self):
        """The compiled corrector for this family (kernel engine, Γ or r free, plain window rule), or None."""
        if self.parameter == "drag":
            return None
        c = getattr(self, "_corr", False)
        if c is not False:
            return c
        self._corr = None
        mp = self.map_at(0.0 if self.parameter == "gamma" else self.effects.restitution)  # Γ: p unused
        if mp is not None and getattr(mp.engine, "compose_raw", None) is not None and not mp._kw \
                and not _custom(mp.law):
            self._corr = _Corrector(self, mp.engine, mp.law, 0 if self.parameter == "gamma" else 1)
        return self._corr

    def valid(self, ms, x=None) -> bool:
        """Same step pattern and period (cycles counted across the 0/2π cut of the phases)."""
        if ms.kind != self.pattern:
            return False
        if x is None:
            return ms.total_cycles == self.period
        from dynsys.orbits.returnmap import period_of

        return period_of(x[0], ms) == self.period

    def orbit(self, x, p):
        from dynsys.orbits.returnmap import ORBIT_TOL, _solve

        mp = self.map_at(p)
        return _solve(mp, self.gamma_of(p), x, self.period, self.m, ORBIT_TOL, keep_pattern=True)

    def solve_at(self, x, p):
        """Newton at fixed parameter p from x (the orbit, or None)."""
        orb = self.orbit(x, p)
        if not orb.converged or orb.pattern != self.pattern:
            return None
        return orb


def _custom(law) -> bool:
    from dynsys.step.kernel import custom_departs

    return custom_departs(law)


class _Corrector:
    """The compiled Newton corrector (:func:`dynsys.step.kernel.correct_core`) of one family."""

    def __init__(self, fam, engine, law, which):
        from dynsys.step import compiled

        self.fam, self.engine, self.which = fam, engine, which
        self.r = law.restitution
        self.out = compiled.outputs_compose(fam.m, False)
        self.res = np.empty(12)
        self.hop = compiled.hop_buffer()
        self.fn = compiled.kernels(engine._work(fam.m * 40, law)).correct

    def __call__(self, u_pred, t, tol, max_iter):
        from dynsys.step.kernel import CORRECT_CONVERGED, pattern_of

        fam, out, res = self.fam, self.out, self.res
        t0, t1, t2 = (0.0, 0.0, 0.0) if t is None else (float(t[0]), float(t[1]), float(t[2]))
        g = fam.gamma if self.which == 1 else 0.0
        code, it = self.fn(float(u_pred[0]), float(u_pred[1]), float(u_pred[2]), t0, t1, t2, self.which, g, self.r,
                           self.engine.chatter_tol, self.engine.max_chatter, fam.m, tol, max_iter, self.hop, *out, res)
        if code != CORRECT_CONVERGED:
            return None
        u0, u1, u2, f0, f1, m00, m01, m10, m11, c0, c1, cyc = res.tolist()
        nan2 = (math.nan, math.nan)
        ms = _Raw(out, fam.m, (m00, m01, m10, m11), (c0, c1) if self.which == 0 else nan2,
                  (c0, c1) if self.which == 1 else nan2, cyc, pattern_of(out[4][:fam.m]))
        J = np.array(((m00 - 1.0, m01, c0), (m10, m11 - 1.0, c1)))
        return np.array((u0, u1, u2)), np.array((f0, f1)), J, ms, int(it)


class _Raw:
    """What the continuation reads of an m-step composition (copies of the family's reused arrays)."""

    __slots__ = ("phase", "relative_velocity", "cycles", "flight_time", "kind", "total_cycles", "monodromy",
                 "gamma_derivative", "r_derivative", "n", "ok", "_pd")

    def __init__(self, out, m, mono, pcol, rcol, cyc, kind):
        self.phase = out[0][:m].copy()
        self.relative_velocity = out[1][:m].copy()
        self.cycles = out[2][:m].copy()
        self.flight_time = out[3][:m].copy()
        self.kind = kind
        self.total_cycles = int(cyc)
        self.monodromy = np.array(((mono[0], mono[1]), (mono[2], mono[3])))
        self.gamma_derivative = np.array(pcol)
        self.r_derivative = np.array(rcol)
        self.n = m
        self.ok = True
        self._pd = None

    @property
    def end(self):
        return float(self.phase[-1]), float(self.relative_velocity[-1])


def _drag_derivative(mp, x, gamma, m):
    """∂P^m/∂(drag coefficient, SI) at x: the engine's variational column (heyoka's parameter_derivative; NaN without one)."""
    own = getattr(mp.engine, "parameter_derivative", None)
    if own is None:
        return np.array([math.nan, math.nan])
    return own(x, gamma, m, "drag")


def _norm_F(F, x) -> float:
    return max(abs(float(F[0])), abs(float(F[1])) / max(1.0, abs(float(x[1]))))


def _tangent(J, prev=None):
    """Unit null vector of the 2×3 Jacobian (the cross product of its rows), oriented like ``prev``."""
    # on Python floats (the same IEEE operations as on numpy scalars, without their per-operation cost)
    (a0, a1, a2), (b0, b1, b2) = J.tolist() if isinstance(J, np.ndarray) else J
    t0, t1, t2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    n = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    if not math.isfinite(n) or n == 0.0:
        return None
    t0, t1, t2 = t0 / n, t1 / n, t2 / n
    if prev is not None:
        p0, p1, p2 = prev.tolist() if isinstance(prev, np.ndarray) else prev
        if t0 * p0 + t1 * p1 + t2 * p2 < 0.0:
            t0, t1, t2 = -t0, -t1, -t2
    return np.array((t0, t1, t2))


def _correct(fam, u_pred, t, tol, max_iter):
    """Newton on [G(u); t·(u - u_pred)] = 0 from u_pred: (u, F, J, ms, iterations) or None.

    ``t`` None corrects at fixed parameter (natural continuation on p = u_pred[2]).
    On the kernel engine (Γ or r free, the paper's window rule) the whole corrector is
    one compiled call (:func:`dynsys.step.kernel.correct_core`); otherwise the loop
    runs here on the engine's compositions.
    """
    fast = fam.corrector()
    if fast is not None:
        return fast(u_pred, t, tol, max_iter)
    u = np.array(u_pred, dtype=float)
    for it in range(1, max_iter + 1):
        ev = fam.evaluate((u[0], u[1]), u[2])
        if ev is None:
            return None
        F, J, ms = ev
        res = _norm_F(F, u)
        if t is None:
            A = J[:, :2]
            rhs = -F
            try:
                d = np.linalg.solve(A, rhs)
            except np.linalg.LinAlgError:
                return None
            d = np.array([d[0], d[1], 0.0])
        else:
            A = np.vstack([J, t])
            diff = u - u_pred
            diff[0] = _wrap(diff[0])  # phases are reduced mod 2π: the arclength condition must not see the wrap
            rhs = np.array([-F[0], -F[1], -float(t @ diff)])
            try:
                d = np.linalg.solve(A, rhs)
            except np.linalg.LinAlgError:
                return None
        if not np.all(np.isfinite(d)):
            return None
        if res <= tol and np.max(np.abs(d)) <= 1e3 * tol:
            return u, F, J, ms, it
        u = u + d
        u[0] = reduce_phase(u[0])[1]
    ev = fam.evaluate((u[0], u[1]), u[2])
    if ev is not None and _norm_F(ev[0], u) <= tol:
        return u, ev[0], ev[1], ev[2], max_iter
    return None


def _point_data(J, ms):
    """(multipliers, fold test det(M - I), flip test det(M + I), det M, complex?), kept on ``ms``."""
    hit = getattr(ms, "_pd", None)
    if hit is not None:
        return hit
    from dynsys.orbits.returnmap import multipliers_of

    M = ms.monodromy
    mult = multipliers_of(M)
    a, b, c, d = float(M[0, 0]), float(M[0, 1]), float(M[1, 0]), float(M[1, 1])
    tr = a + d
    det = a * d - b * c
    out = (mult, 1.0 - tr + det, 1.0 + tr + det, det, np.iscomplexobj(mult))
    try:
        ms._pd = out
    except (AttributeError, TypeError, dataclasses.FrozenInstanceError):
        pass
    return out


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


CORRECTOR_REACH: float = 0.5
"""Largest distance from the prediction, in steps, a corrected point may lie (max norm, phase wrapped).

The corrector moves orthogonally to the tangent, by O(h²) times the branch's curvature;
a point farther than this is a solution of another branch (e.g. an orbit of half the
period run twice) and the step is halved."""


def _strayed(u, pred, h) -> bool:
    d = max(abs(_wrap(float(u[0]) - float(pred[0]))), abs(float(u[1]) - float(pred[1])),
            abs(float(u[2]) - float(pred[2])))
    return d > CORRECTOR_REACH * h + 1e-10


def _continuous(prev_ms, ms, h) -> bool:
    """No flight of the orbit jumps between two branch points (a landing appeared or vanished)."""
    a, b = ms.flight_time, prev_ms.flight_time
    if len(a) <= 8:
        jump = max(abs(float(x) - float(y)) for x, y in zip(a, b))
    else:
        jump = float(np.max(np.abs(np.asarray(a) - np.asarray(b))))
    return jump <= max(0.05, 50.0 * h)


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


def _point_data_at(run):
    """The last point's (multipliers, fold test, flip test, det M, complex?)."""
    last = getattr(run, "last", None)
    if last is not None:
        return last
    i = len(run.u) - 1
    mult = run.mult[i]
    cplx = bool(np.any(np.abs(mult.imag) > 0.0))
    return mult, run.fold[i], run.flip[i], complex(mult[0] * mult[1]).real, cplx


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


def _corrected_at(fam, u, t, s, params):
    """The branch point at arclength s from u along t (corrector on the hyperplane through u + s t)."""
    pred = u + s * t
    pred[0] = reduce_phase(pred[0])[1]
    return _correct(fam, pred, t, params.newton_tol, params.newton_max_iter)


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
    from dynsys.orbits import bifurcation as B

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
    (the points of :func:`_refine_reset_event`'s doubling walk) up to p1?"""
    from dynsys.orbits import bifurcation as B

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
    :func:`_classify_nonsmooth`, with the pattern on the far side (parameter ``p_past``) taken from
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
    from dynsys.orbits import bifurcation as B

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
        pt = B.locate_transition(lo, hi, anchor="left" if direction > 0 else "right", _ctx=ctx)
    except (B.LocateError, RuntimeError, ValueError):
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
