"""Branches as data: the records of a continuation (BifurcationKit's ``ContResult``, COCO's branch data).

:class:`ContinuationParameters` (the settings record), :class:`SpecialPoint` (a
located point with its test functions and bracket), :class:`Branch` (columnar
points, special points, how each end ended) and the constants naming their
kinds and ends.  The algorithm that fills them is :mod:`dynsys.orbits.continuation`;
this module computes nothing (``Branch.orbit`` and ``Branch.at`` re-solve a point
through :mod:`dynsys.orbits.family`, imported when called).  Units: Γ
dimensionless, r dimensionless, phases rad, velocities g/ω.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from dynsys._validate import ParameterError, check_finite, check_positive, check_positive_int
from dynsys.config.effects import Effects
from dynsys.model.hybrid import wrap_phase as _wrap
from dynsys.model.records import SolverLocal, Status, multiplier_json

__all__ = ["PARAMETERS", "LOCATE_RTOL", "SPECIAL_KINDS", "BRANCH_ENDS", "ContinuationParameters", "SpecialPoint",
           "Branch"]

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
        from dynsys.orbits.family import _Family

        fam = _Family.of_branch(self)
        return fam.orbit((float(self.phase[i]), float(self.relative_velocity[i])), float(self.values[i]))

    def at(self, value: float) -> list:
        """Every orbit of the branch at parameter ``value`` (a folded branch crosses it more than once).

        Each crossing between consecutive points is solved on the hyperplane
        ``p = value`` (Newton at fixed parameter from the nearer point).
        """
        value = check_finite("value", value)
        from dynsys.orbits.family import _Family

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

