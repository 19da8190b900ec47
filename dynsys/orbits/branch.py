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
from dynsys._results import Result, dataset, encode
from dynsys.model.records import SolverLocal, Status, multiplier_json

__all__ = ["PARAMETERS", "LOCATE_RTOL", "SPECIAL_KINDS", "NONSMOOTH_KINDS", "BRANCH_ENDS", "ContinuationParameters",
           "SpecialPoint", "Segment", "Branch"]

PARAMETERS: tuple[str, ...] = ("gamma", "restitution", "drag")
"""Continuation parameters: Γ, the restitution r, the drag coefficient (SI, as :class:`Drag`)."""

LOCATE_RTOL: float = 1e-12
"""Relative width (in the parameter) to which special points are bracketed."""

SPECIAL_KINDS: tuple[str, ...] = ("fold", "flip", "neimark-sacker", "branch-point", "loss-of-sticking",
                                  "onset-of-sticking", "grazing", "chatter-onset", "chatter-end", "pattern-change",
                                  "range-end")
"""Kinds of :class:`SpecialPoint`.  ``branch-point``: where a period-doubled branch meets the orbit of
half its period, at that orbit's flip (the doubled orbit is the half-period one run twice there)."""

NONSMOOTH_KINDS: tuple[str, ...] = ("loss-of-sticking", "onset-of-sticking", "grazing", "chatter-onset",
                                    "chatter-end", "pattern-change")
"""The kinds of a nonsmooth event (a change of the orbit's step pattern or flights)."""

BRANCH_ENDS: dict[str, str] = {
    "range": "the parameter reached the end of the requested range",
    "event": "a nonsmooth event the branch cannot pass (its pattern or flights change; see the last special point)",
    "steps": "the bound on continuation steps (ContinuationParameters.max_steps) was reached",
    "newton": "the corrector did not converge even at the smallest step (ContinuationParameters.ds_min)",
    "time": "the wall-clock budget (max_seconds) ran out",
    "stop": "stopped at a special point, as asked (stop_at)",
    "branch-point": "the branch meets the branch of half its period (its vertex: the orbit is the half-period one "
                    "run twice; see the branch-point special point)",
    "segments": "the bound on segments (max_segments) was reached: the event's continuation was not followed",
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
        Corrector tolerance on ``|G|``: the phase residual (rad) and the velocity residual
        relative to max(1, |w⁻|, Γ) g/ω (the landing velocity is a difference of O(Γ) plate
        velocities and carries their rounding).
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
        """Every setting by its name (JSON-ready); :meth:`from_dict` is its inverse."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ContinuationParameters":
        """Inverse of :meth:`to_dict`."""
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


def _json_float(v):
    return None if v is None or not math.isfinite(v) else float(v)


def _float(v):
    return math.nan if v is None else float(v)


def _complex(z) -> complex:
    """Inverse of :func:`multiplier_json` (a float, or ``[re, im]``)."""
    return complex(z[0], z[1]) if isinstance(z, (list, tuple)) else complex(float(z), 0.0)


def _floats(t) -> tuple:
    return tuple(_float(x) for x in t)


def _plain(x):
    """``x`` as the plain data its JSON reads back as (tuples as lists, numpy numbers as Python ones, NaN kept):
    the dicts of a result are held in this form so that a reloaded result equals the original field by field."""
    x = encode(x)
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class SpecialPoint(Result):
    """A located special point of a branch.

    Attributes
    ----------
    kind : str
        One of :data:`SPECIAL_KINDS`.
    index : int
        Index of the branch point just before it (smooth points: ``values[index]`` and
        ``values[index + 1]`` bracket ``parameter``; a nonsmooth end: its valid side).
    parameter : float
        The located parameter value.
    interval : (float, float)
        The final bracket of the parameter.
    precision : float
        A bound on the error of ``parameter``: the bracket's width, and for a fold (where the
        bracket in the parameter collapses) the bound from the residual of the fold's own
        equations (``docs/continuation.md``, "Precision").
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
    tangent : tuple of float
        The unit tangent (dφ, dw⁻, dp) of the branch at the point (empty if not recorded).
    segment : int
        The index of the :class:`Segment` the point lies on.
    continuations : tuple of dict
        At a nonsmooth event or a flip: the orbits that meet the branch's there (``signature``,
        ``parameter``, ``state``, ``side``, ``stable``, ``continuous``, ``followed``, ``why``).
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
    tangent: tuple = ()
    segment: int = 0
    continuations: tuple = ()

    def __post_init__(self):
        # one type per field whatever made the point (numpy scalars, lists, real multipliers): a point read
        # back from its to_dict is then equal to the original field by field
        put = object.__setattr__
        put(self, "index", int(self.index))
        put(self, "parameter", float(self.parameter))
        put(self, "precision", float(self.precision))
        put(self, "located", bool(self.located))
        put(self, "segment", int(self.segment))
        for f in ("interval", "state", "test_values", "tangent"):
            put(self, f, _floats(getattr(self, f)))
        put(self, "multipliers", np.array(np.asarray(self.multipliers), dtype=np.complex128).reshape(-1))
        put(self, "continuations", tuple(_plain(dict(c)) for c in self.continuations))

    def to_dict(self) -> dict:
        return {"kind": self.kind, "index": self.index, "parameter": self.parameter, "interval": list(self.interval),
                "precision": self.precision, "state": list(self.state),
                "multipliers": [multiplier_json(z) for z in np.asarray(self.multipliers)],
                "test_values": [_json_float(v) for v in self.test_values],
                "located": self.located, "detail": self.detail, "tangent": list(self.tangent),
                "segment": self.segment, "continuations": [dict(c) for c in self.continuations]}

    @classmethod
    def from_dict(cls, d: dict) -> "SpecialPoint":
        """Inverse of :meth:`to_dict`."""
        return cls(kind=d["kind"], index=int(d["index"]), parameter=float(d["parameter"]),
                   interval=tuple(float(x) for x in d["interval"]), precision=float(d["precision"]),
                   state=tuple(float(x) for x in d["state"]),
                   multipliers=np.array([_complex(z) for z in d["multipliers"]], dtype=complex),
                   test_values=tuple(_float(v) for v in d["test_values"]), located=bool(d["located"]),
                   detail=d.get("detail", ""), tangent=tuple(float(x) for x in d.get("tangent", ())),
                   segment=int(d.get("segment", 0)), continuations=tuple(dict(c) for c in d.get("continuations", ())))


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class Segment(Result):
    """A piece of a branch with one step pattern (COCO ``hspo``'s segment signature).

    Attributes
    ----------
    start, stop : int
        Its points are ``start <= i < stop`` of the branch's columns, in the order of the path
        from its first point (where it joins its parent) outward.
    pattern : str
        The step pattern of every orbit of the segment; ``period`` its plate cycles.
    parent : int or None
        The segment it continues (None for the seed's segment).
    joined_by : int or None
        Index into the branch's ``special_points`` of the event that joins it to its parent (a
        nonsmooth event, or the flip where a doubled branch is switched onto).
    first_end, last_end : str
        How the segment ends at its first and last point: ``"join"`` (joined to another segment)
        or a key of :data:`BRANCH_ENDS`.
    first_message, last_message : str
    """

    start: int
    stop: int
    pattern: str
    period: int
    parent: int | None = None
    joined_by: int | None = None
    first_end: str = "range"
    last_end: str = "range"
    first_message: str = ""
    last_message: str = ""

    @property
    def signature(self) -> str:
        return f"{self.period}T:{self.pattern}"

    @property
    def m(self) -> int:
        return len(self.pattern)

    def __len__(self) -> int:
        return self.stop - self.start

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["signature"] = self.signature
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Segment":
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


def _n_unstable(multipliers) -> np.ndarray:
    """The number of multipliers outside the unit circle at each point (BifurcationKit's ``n_unstable``)."""
    mult = np.asarray(multipliers)
    return np.count_nonzero(np.abs(mult) > 1.0, axis=1).astype(np.int64) if mult.size else np.zeros(0, np.int64)


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class Branch(SolverLocal, Result):
    """A branch of periodic orbits: columnar points, segments, special points, how it ended.

    A branch continued through nonsmooth events (grazing, sticking, chattering) and switched
    at flips is made of :class:`Segment` s, each of one step pattern: the columns hold every
    segment's points, ``segment`` names each point's, and each segment names the event that
    joins it to its parent.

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
        Arclength step that reached each point (0 for a segment's first).
    arclength : ndarray
        Signed pseudo-arclength of each point from the seed (negative on the down side), in the
        units of (φ rad, w⁻ g/ω, p); a segment continues its parent's at the join.
    fold_test, flip_test : ndarray
        det(M - I) and det(M + I) at each point.
    impact_phases, impact_velocities : ndarray
        Every impact of the orbit at each point, shape (points, max m) (rad, g/ω; column 0
        is the first impact, ``phase`` and ``relative_velocity``; NaN past a segment's m).
    segment : ndarray
        The segment index of each point.
    segments : tuple of Segment
    pattern : str
        The step pattern of the seed's segment (``segments[0]``); ``period`` its plate cycles.
    special_points : tuple of SpecialPoint
    status : Status
        ``COMPLETED`` (each end is a property of the branch: the range end, a nonsmooth event
        the family cannot pass, a branch point or a ``stop_at`` point), ``PARTIAL`` (an end set
        by a bound of the computation: ``steps``, ``newton``, ``segments``), or ``TIME_LIMIT``.
    end : str
        A key of :data:`BRANCH_ENDS`: ``"range"`` when every outer end reached the range, else
        the first other; ``message`` says how each end ended.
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
    segment: np.ndarray = None
    segments: tuple = ()
    arclength: np.ndarray = None
    algorithm: str = "pseudo-arclength (tangent predictor, Newton corrector, step control)"
    elapsed_s: float = math.nan
    solver: object = dataclasses.field(default=None, repr=False, compare=False)
    """The engine instance of the continuation (not serialised, not pickled): re-solving a point,
    switching at a flip or following a locus runs on the same model."""

    _figure = "dynsys.explore.continuation_plots:plot_branch"

    def __post_init__(self):
        put = object.__setattr__
        n = len(np.asarray(self.values))
        for f in ("values", "phase", "relative_velocity", "step", "fold_test", "flip_test"):
            put(self, f, np.asarray(getattr(self, f), dtype=np.float64).reshape(n))
        put(self, "multipliers", np.asarray(self.multipliers, dtype=np.complex128).reshape(n, -1))
        put(self, "stable", np.asarray(self.stable, dtype=bool).reshape(n))
        put(self, "newton_iterations", np.asarray(self.newton_iterations, dtype=np.int64).reshape(n))
        for f in ("impact_phases", "impact_velocities"):
            put(self, f, np.asarray(getattr(self, f), dtype=np.float64).reshape(n, -1))
        put(self, "status", Status(self.status))
        put(self, "period", int(self.period))
        put(self, "gamma", float(self.gamma))
        put(self, "elapsed_s", float(self.elapsed_s))
        put(self, "special_points", tuple(self.special_points))
        if self.segment is not None:
            put(self, "segment", np.asarray(self.segment, dtype=np.int64).reshape(n))
        if self.arclength is not None:
            put(self, "arclength", np.asarray(self.arclength, dtype=np.float64).reshape(n))
        if self.segment is None:
            object.__setattr__(self, "segment", np.zeros(n, dtype=np.int64))
        if not self.segments:
            object.__setattr__(self, "segments", (Segment(start=0, stop=n, pattern=self.pattern, period=self.period,
                                                          first_end=self.end, last_end=self.end),))
        if self.arclength is None:
            object.__setattr__(self, "arclength", np.full(n, math.nan))

    def __len__(self) -> int:
        return len(self.values)

    @property
    def signature(self) -> str:
        """The seed segment's signature (``"<period>T:<pattern>"``)."""
        return f"{self.period}T:{self.pattern}"

    @property
    def signatures(self) -> tuple:
        """Every segment's signature, in segment order."""
        return tuple(s.signature for s in self.segments)

    @property
    def n_unstable(self) -> np.ndarray:
        """The number of multipliers outside the unit circle at each point (BifurcationKit's ``n_unstable``;
        in ``to_dict()``'s points and ``to_xarray()``)."""
        return _n_unstable(self.multipliers)

    @property
    def range(self) -> tuple[float, float]:
        return float(np.min(self.values)), float(np.max(self.values))

    def of_kind(self, kind: str, signature: str | None = None) -> list:
        """The special points of ``kind`` (on the segments of ``signature`` only, if given)."""
        return [sp for sp in self.special_points if sp.kind == kind and (
            signature is None or self.segments[sp.segment].signature == signature)]

    def segment_of(self, i: int) -> Segment:
        """The segment of point ``i``."""
        return self.segments[int(self.segment[i])]

    def points_of(self, k: int) -> slice:
        """The slice of segment ``k``'s points."""
        s = self.segments[k]
        return slice(s.start, s.stop)

    def _family(self, k: int):
        from dynsys.orbits.family import _Family

        return _Family.of_branch(self, k)

    def orbit(self, i: int):
        """The :class:`~dynsys.orbits.returnmap.PeriodicOrbit` at point ``i`` (solved again there)."""
        fam = self._family(int(self.segment[i]))
        return fam.orbit((float(self.phase[i]), float(self.relative_velocity[i])), float(self.values[i]))

    def at(self, value: float) -> list:
        """Every orbit of the branch at parameter ``value`` (a folded branch crosses it more than once).

        Each crossing between consecutive points of one segment is solved on the hyperplane
        ``p = value`` (Newton at fixed parameter from the nearer point).
        """
        value = check_finite("value", value)
        out = []
        v = self.values
        for k, seg in enumerate(self.segments):
            fam = None
            for i in range(seg.start, seg.stop - 1):
                lo, hi = sorted((v[i], v[i + 1]))
                if lo <= value <= hi and (value != v[i + 1] or i + 1 == seg.stop - 1):
                    j = i if abs(v[i] - value) <= abs(v[i + 1] - value) else i + 1
                    fam = fam or self._family(k)
                    orb = fam.solve_at((float(self.phase[j]), float(self.relative_velocity[j])), value)
                    if orb is not None and orb.converged and not any(
                            o.signature == orb.signature and abs(_wrap(orb.phases[0] - o.phases[0])) < 1e-9
                            for o in out):
                        out.append(orb)
        return out

    def to_dict(self) -> dict:
        """JSON-ready (``dynsys continue --json``); :meth:`from_dict` is its inverse."""
        return {
            "parameter": self.parameter, "signature": self.signature, "pattern": self.pattern, "period": self.period,
            "signatures": list(self.signatures),
            "points": {"values": self.values.tolist(), "phase": self.phase.tolist(),
                       "relative_velocity": self.relative_velocity.tolist(),
                       "multipliers": [[multiplier_json(z) for z in row] for row in self.multipliers],
                       "stable": self.stable.tolist(), "n_unstable": self.n_unstable.tolist(),
                       "newton_iterations": self.newton_iterations.tolist(),
                       "step": self.step.tolist(), "arclength": [_json_float(x) for x in self.arclength],
                       "fold_test": self.fold_test.tolist(), "flip_test": self.flip_test.tolist(),
                       "impact_phases": [[_json_float(x) for x in row] for row in self.impact_phases],
                       "impact_velocities": [[_json_float(x) for x in row] for row in self.impact_velocities],
                       "segment": self.segment.tolist()},
            "segments": [s.to_dict() for s in self.segments],
            "special_points": [sp.to_dict() for sp in self.special_points],
            "status": self.status.value, "end": self.end, "message": self.message,
            "gamma": self.gamma, "effects": self.effects.to_dict(), "engine": self.engine,
            "settings": self.settings.to_dict(), "algorithm": self.algorithm, "elapsed_s": _json_float(self.elapsed_s),
            "units": {"values": _UNITS[self.parameter], "phase": "rad", "relative_velocity": "g/ω",
                      "arclength": "(rad, g/ω, parameter) pseudo-arclength"},
        }

    @classmethod
    def from_dict(cls, d: dict) -> "Branch":
        """Inverse of :meth:`to_dict`: the branch as data (no engine instance: ``engine`` names it).

        A reloaded branch re-solves, continues and switches exactly as the original
        (``orbit(i)``, :func:`dynsys.continue_orbit`, :func:`dynsys.orbits.continuation.switch_at_flip`).
        """
        if isinstance(d, cls):
            return d
        P = d["points"]
        n = len(P["values"])

        def arr(key, dtype=float):
            return np.array(P[key], dtype=dtype) if n else np.zeros(0, dtype=dtype)

        def table(key):
            rows = [[_float(x) for x in row] for row in P[key]]
            return np.array(rows, dtype=float).reshape(n, -1) if n else np.zeros((0, 0))

        eff = Effects.from_dict(d.get("effects"))
        mult = np.array([[_complex(z) for z in row] for row in P["multipliers"]], dtype=complex).reshape(n, 2)
        return cls(parameter=d["parameter"], values=arr("values"), phase=arr("phase"),
                   relative_velocity=arr("relative_velocity"), multipliers=mult, stable=arr("stable", bool),
                   newton_iterations=arr("newton_iterations", np.int64), step=arr("step"),
                   fold_test=arr("fold_test"), flip_test=arr("flip_test"), impact_phases=table("impact_phases"),
                   impact_velocities=table("impact_velocities"), pattern=d["pattern"], period=int(d["period"]),
                   special_points=tuple(SpecialPoint.from_dict(sp) for sp in d["special_points"]),
                   status=Status(d["status"]), end=d["end"], message=d["message"], gamma=float(d["gamma"]),
                   effects=eff, engine=d["engine"], settings=ContinuationParameters.from_dict(d["settings"]),
                   segment=np.array(P.get("segment", [0] * n), dtype=np.int64),
                   segments=tuple(Segment.from_dict(s) for s in d.get("segments", ())),
                   arclength=np.array([_float(x) for x in P.get("arclength", [None] * n)], dtype=float),
                   algorithm=d.get("algorithm", cls.algorithm), elapsed_s=_float(d.get("elapsed_s")))

    def to_xarray(self):
        """The points as an ``xarray.Dataset`` over ``point`` with CF attributes (needs ``dynsys[data]``).

        Every variable and coordinate carries ``long_name`` (and ``units``); the engine, effects and
        status are attributes, the special points (with their tangents) and segments JSON attributes
        (``special_points``, ``segments``); :meth:`from_xarray` reads the branch back."""
        mult = np.asarray(self.multipliers)
        pt = ("point",)
        m = self.impact_phases.shape[1] if self.impact_phases.ndim == 2 else 0
        variables = {
            "phase": (pt, self.phase, "rad", "phase of the orbit's first impact"),
            "relative_velocity": (pt, self.relative_velocity, "g/ω", "landing relative velocity of the first impact"),
            "multiplier_re": (("point", "k"), mult.real, "1", "Floquet multipliers, real part"),
            "multiplier_im": (("point", "k"), mult.imag, "1", "Floquet multipliers, imaginary part"),
            "stable": (pt, self.stable, "1", "all multipliers inside the unit circle"),
            "n_unstable": (pt, self.n_unstable, "1", "number of multipliers outside the unit circle"),
            "newton_iterations": (pt, self.newton_iterations, "1", "corrector iterations"),
            "step": (pt, self.step, "1", "arclength step that reached the point"),
            "arclength": (pt, self.arclength, "1", "signed pseudo-arclength from the seed in (rad, g/ω, parameter)"),
            "fold_test": (pt, self.fold_test, "1", "fold test function det(M - I)"),
            "flip_test": (pt, self.flip_test, "1", "flip test function det(M + I)"),
            "segment": (pt, self.segment, "1", "index of the point's segment"),
            "impact_phases": (("point", "impact"), self.impact_phases, "rad", "phase of every impact"),
            "impact_velocities": (("point", "impact"), self.impact_velocities, "g/ω",
                                  "landing relative velocity of every impact"),
        }
        coords = {
            self.parameter: (pt, self.values, _UNITS_CF[self.parameter], _LONG[self.parameter]),
            "point": (pt, np.arange(len(self.values)), "1", "index of the branch point"),
            "k": (("k",), np.arange(mult.shape[1] if mult.ndim == 2 else 2), "1", "index of the multiplier"),
            "impact": (("impact",), np.arange(m), "1", "index of the impact within one period"),
        }
        return dataset(variables, coords=coords, record=self, attrs={
            "Conventions": "CF-1.8", "title": f"branch of {self.signature} in {self.parameter}",
            "parameter": self.parameter, "signature": self.signature, "signatures": list(self.signatures),
            "pattern": self.pattern, "period": self.period, "end": self.end, "gamma": self.gamma,
            "special_points": [sp.to_dict() for sp in self.special_points],
            "segments": [sg.to_dict() for sg in self.segments], "settings": self.settings.to_dict(),
            "algorithm": self.algorithm, "elapsed_s": self.elapsed_s, "parameter_units": _UNITS[self.parameter]})

    @classmethod
    def from_xarray(cls, ds) -> "Branch":
        """The branch back from :meth:`to_xarray` (equal to the original field by field)."""
        import json

        a = ds.attrs
        parameter = a["parameter"]
        mult = ds["multiplier_re"].values + 1j * ds["multiplier_im"].values
        d = {"parameter": parameter, "pattern": a["pattern"], "period": int(a["period"]),
             "points": {"values": ds[parameter].values.tolist(), "phase": ds["phase"].values.tolist(),
                        "relative_velocity": ds["relative_velocity"].values.tolist(),
                        "multipliers": [[[z.real, z.imag] for z in row] for row in mult],
                        "stable": ds["stable"].values.tolist(),
                        "newton_iterations": ds["newton_iterations"].values.tolist(),
                        "step": ds["step"].values.tolist(), "arclength": ds["arclength"].values.tolist(),
                        "fold_test": ds["fold_test"].values.tolist(), "flip_test": ds["flip_test"].values.tolist(),
                        "impact_phases": ds["impact_phases"].values.tolist(),
                        "impact_velocities": ds["impact_velocities"].values.tolist(),
                        "segment": ds["segment"].values.tolist()},
             "segments": json.loads(a["segments"]), "special_points": json.loads(a["special_points"]),
             "status": a["status"], "end": a["end"], "message": a.get("message", ""), "gamma": float(a["gamma"]),
             "effects": json.loads(a["effects"]), "engine": a["engine"], "settings": json.loads(a["settings"]),
             "algorithm": a["algorithm"], "elapsed_s": float(a["elapsed_s"])}
        return cls.from_dict(d)

    def __repr__(self) -> str:
        sps = ", ".join(f"{sp.kind}@{sp.parameter:.10g}" for sp in self.special_points) or "none"
        lo, hi = self.range if len(self.values) else (math.nan, math.nan)
        segs = "" if len(self.segments) <= 1 else f", segments {' -> '.join(self.signatures)}"
        return (f"Branch({self.signature}, {len(self.values)} points, {self.parameter} in [{lo:.10g}, {hi:.10g}]"
                f"{segs}, special points: {sps}; end={self.end!r}, engine={self.engine!r})")


_LONG = {"gamma": "dimensionless plate acceleration Γ", "restitution": "coefficient of restitution r",
         "drag": "drag coefficient"}


_UNITS_CF = {"gamma": "1", "restitution": "1", "drag": ""}
"""CF ``units`` of each parameter (the drag coefficient's SI unit depends on its law: see ``parameter_units``)."""

_UNITS = {"gamma": "dimensionless Γ = 4π²f²A/g", "restitution": "dimensionless r",
          "drag": "SI drag coefficient (1/s linear, 1/m quadratic)"}

