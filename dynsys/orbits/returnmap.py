"""The impact map over any engine, its periodic orbits and their Floquet multipliers.

Units: phases in rad of plate phase (tau = ω t), times in rad, velocities in
g/ω.  The plate is at ``Γ sin tau``; see ``docs/model.md`` and ``docs/orbits.md``.

One map for every effect
------------------------
The state is the impact itself, ``x = (φ, w⁻)``: its phase and landing relative
velocity.  One step of the map (``engine.map_step``, :class:`MapStep`) applies the
impact law ``w⁺ = -r w⁻``, the take-off window rule and, with r > 0, the chatter
rule, then flies to the next impact; the letters of a step are ``I``
(instantaneous, or a rebound that flies off), ``S`` (sticks at once) and ``C``
(its hops accumulate, then it sticks).  The paper's completely inelastic ball
(r = 0) is the same map on the subspace ``w⁺ = 0``: the next impact does not
depend on w⁻, the Jacobian of a step is ``[[a, 0], [b, 0]]`` with
``a = dφ'/dφ = Δ (1 - Γ sin φ)/(-w⁻')``, and the multipliers of a period are
``{0, ∏ a}`` — exactly the saltation-corrected multipliers of the hybrid flow
(the inelastic reset has rank 0 in w).  With r > 0 both multipliers are
nontrivial (``det = r^2m ∏ w⁻_i/w⁻_{i+1}``); a step that sticks (``S``, ``C``)
forgets its input, so any orbit through one is superstable.  Drag changes the
flight and the window, not the map's shape: its steps are heyoka's.

Periodic orbits
---------------
:func:`find_orbit` runs the engine from a start, finds candidate periods from the
recurrence of the impacts, refines each by Newton's method on
``P^m(x) - x`` (2×2, the composed Jacobian of the engine's ``map_steps``) and accepts
the shortest one that is attracting and that the iterates approach: an orbit
*found from one start* (the message says so; other starts can reach other
attractors).  :func:`solve_orbit` is the Newton solve alone, for unstable
orbits and for continuation (:mod:`dynsys.orbits.continuation`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time

import numpy as np

from dynsys._validate import (
    ParameterError,
    check_finite,
    check_gamma,
    check_nonnegative_int,
    check_positive,
    check_positive_int,
)
from dynsys.config.effects import Effects, check_effects
from dynsys.engines.protocol import MapStep, MapSteps, default_engine_name, map_steps, resolve_engine
from dynsys.model.hybrid import TWO_PI, reduce_phase, wrap_phase as _wrap
from dynsys.results import Array, Optional, Record, Result, dataset, encode, record_from_dict
from dynsys.model.records import ImpactRecords, SolverLocal, Start, Status, summarize_array
from dynsys.orbits.closed_forms import flight_locked_orbit, flip_branch  # noqa: F401  (re-exported oracles)
from dynsys.step.impact import ImpactLaw, impact_law_for

__all__ = [
    "orbit_conditioning",
    "MAX_PERIOD",
    "MAX_PERIOD_LIMIT",
    "TRANSIENT",
    "ORBIT_TOL",
    "DETECT_TOL",
    "CANDIDATE_TOL",
    "APPROACH_TOL",
    "NEWTON_MAX_ITER",
    "MARGINAL_TOL",
    "MapStep",
    "MapSteps",
    "Map",
    "mapper",
    "impact_map",
    "TakeoffStep",
    "takeoff_map",
    "iterate_map",
    "map_jacobian",
    "PeriodicOrbit",
    "find_orbit",
    "solve_orbit",
    "follow_orbit",
    "multipliers_of",
    "period_of",
    "flight_locked_orbit",
    "flip_branch",
]

MAX_PERIOD: int = 32
"""Default first bound on the motion period searched by :func:`find_orbit`, plate cycles."""

MAX_PERIOD_LIMIT: int = 128
"""Largest period bound :func:`find_orbit` reaches by doubling its first bound
(:data:`MAX_PERIOD`) when no orbit is found within it, plate cycles (e.g. the 61T
orbit at Γ = 101 needs 64)."""

TRANSIENT: int = 3000
"""Default number of impacts discarded by :func:`find_orbit` before detection.

An attracting orbit with multiplier λ is approached like |λ|^k: 3000 impacts
leave 1e-13 of the initial distance for |λ| = 0.99, and Newton finishes the job
for slower approaches (see :func:`find_orbit`)."""

ORBIT_TOL: float = 1e-11
"""Default Newton tolerance on the return-map residual, rad (phase) and, with r > 0, g/ω
(velocity, relative above 1 g/ω): ``max(|wrap(φ_m - φ)|, |w_m - w|/max(1, |w|))``.

The refinement continues to the rounding floor; the orbit is reported as
converged when the final residual is at most this (typically it is ~1e-15)."""

DETECT_TOL: float = 1e-3
"""Acceptance distance (rad): the last recorded impacts lie within this of the
refined orbit (else the slower test with :data:`APPROACH_TOL` applies)."""

NEWTON_MAX_ITER: int = 60
"""Bound on Newton iterations in :func:`solve_orbit`."""

MARGINAL_TOL: float = 1e-6
"""An orbit whose largest multiplier has ``| |μ| - 1 | <= MARGINAL_TOL`` is reported with
status ``"marginal"`` (at a bifurcation: convergence of the iterates is algebraic)."""

CANDIDATE_TOL: float = 0.05
"""Recurrence tolerance (rad; g/ω relative for w⁻) for proposing a candidate period to Newton."""

APPROACH_TOL: float = 0.1
"""A stable orbit whose recorded iterates are farther than :data:`DETECT_TOL`
is still accepted if all of them are within this distance (rad) and the
distance shrinks over the record (slow approach near a bifurcation)."""

CANDIDATE_NEWTON_ITER: int = 20
"""Bound on Newton iterations for a candidate in :func:`find_orbit`."""

SETTLE_TRANSIENTS: tuple[int, ...] = (64, 512)
"""Shorter transients tried first by :func:`find_orbit` (impacts): if the motion
recorded after one is periodic to :data:`SETTLED_TOL`, the full transient is not
run (|λ| = 0.9 settles to 1e-13 within ~300 impacts, a sticking orbit at once)."""

SETTLED_TOL: float = 1e-13
"""Recurrence (rad) below which recorded impacts count as periodic to rounding."""

_RECORD_EXTRA = 16
_NEWTON_MAX_STEP = 0.5  # rad: damping of Newton steps (the map is 2π-periodic)

OrbitStatus = Status
"""Deprecated alias of :class:`dynsys.model.records.Status`; not part of the public API."""


# -----------------------------------------------------------------------------
# the map over an engine
# -----------------------------------------------------------------------------


class Map:
    """The impact map of one model on one engine: what every orbit-layer function steps with.

    Built by :func:`mapper` from an engine (name or instance), an impact law and
    the effects; ``engine`` is built for the effects (an instance built for other
    effects is refused), and every step, composition and run goes through it.

    Attributes
    ----------
    engine : Engine
    law : ImpactLaw
        The impact law (restitution r of ``effects``; a custom ``departs`` is passed on).
    effects : Effects
        The model: restitution (from the law) and drag (from the engine).
    name : str
        The engine's name (recorded in every result).
    """

    __slots__ = ("engine", "law", "effects", "name", "_kw", "_compose")

    def __init__(self, engine=None, impact_law=None, effects=None):
        law = None if impact_law is None else impact_law_for(impact_law)
        effects = check_effects(effects)
        if law is not None and law.restitution != 0.0:
            if effects is not None and effects.restitution not in (0.0, law.restitution):
                raise ParameterError("impact_law", impact_law, f"has restitution {law.restitution!r} but effects "
                                                               f"{effects!r} have {effects.restitution!r}")
            effects = dataclasses.replace(effects or Effects(), restitution=law.restitution)
        if effects is None and not isinstance(engine, (str, type(None))):
            effects = getattr(engine, "effects", None)
        self.effects = effects if effects is not None else Effects()
        self.engine = resolve_engine(engine, self.effects)
        own = getattr(self.engine, "impact_law", None)
        self.law = law if law is not None else (own if own is not None else impact_law_for(self.effects))
        self.name = self.engine.name
        # pass the law only when it is not the engine's own (a custom window rule, or an r the
        # engine was not built with): the engine's own law is its fastest path
        same = own is not None and type(own) is type(self.law) and own == self.law
        self._kw = {} if (law is None or same) else {"impact_law": self.law}
        self._compose = getattr(self.engine, "compose", None)

    @property
    def restitution(self) -> float:
        return self.law.restitution

    def step(self, phase: float, w: float, gamma: float) -> MapStep:
        """One step from the impact (phase rad, w⁻ g/ω)."""
        return self.engine.map_step(phase, gamma, relative_velocity=w, **self._kw)

    def steps(self, phase: float, w: float, gamma: float, m: int, jacobians: bool = True) -> MapSteps:
        """``m`` composed steps from (phase, w⁻) (:class:`MapSteps`).

        The orbit layer's inner loop: callers pass a reduced phase, w⁻ <= 0 (or None
        for r = 0) and Γ > 1; the kernel's composition is called without re-checking them.
        """
        fast = self._compose
        if fast is not None:
            return fast(phase, -1.0 if w is None else w, gamma, m, jacobians, self.law)
        if self._kw:
            return _steps_via(self, phase, w, gamma, m, jacobians)
        return map_steps(self.engine, phase, gamma, m, relative_velocity=w, jacobians=jacobians)

    def run(self, gamma: float, n: int, transient: int, start: Start, budget=None):
        """The engine's run with this law (:meth:`Engine.run`); ``budget`` is passed on to an
        engine whose ``run`` takes ``max_seconds``."""
        from dynsys._budget import accepts_budget

        kw = dict(self._kw)
        if budget is not None and budget.limited and accepts_budget(self.engine.run):
            kw["max_seconds"] = budget
        return self.engine.run(gamma, n_impacts=n, transient=transient, start=start, **kw)

    def takeoff_window(self, gamma: float) -> tuple[float, float]:
        """The take-off window (ws, we) of this engine's model at Γ (rad): vacuum (tau_s, π - tau_s), or drag's."""
        own = getattr(self.engine, "takeoff_window", None)
        if own is not None:
            return own(gamma)
        from dynsys.model.hybrid import takeoff_phase

        ts = takeoff_phase(gamma)
        return ts, math.pi - ts


def _steps_via(mp: Map, phase, w, gamma, m, jacobians):
    own = getattr(mp.engine, "map_steps", None)
    if own is not None:
        return own(phase, gamma, m, relative_velocity=w, jacobians=jacobians, **mp._kw)
    from dynsys.step.kernel import steps_record

    return steps_record(_iterate(mp, phase, w, gamma, m), engine=mp.name)


def _iterate(mp: Map, phase, w, gamma, n) -> list:
    """``n`` steps of ``mp`` from (phase, w⁻), each from the last; stops after a failed step."""
    out = []
    p = phase
    for _ in range(n):
        st = mp.step(p, w, gamma)
        out.append(st)
        if not st.ok:
            break
        p, w = st.phase, st.relative_velocity
    return out


def mapper(engine=None, impact_law=None, effects=None) -> Map:
    """The :class:`Map` of ``effects`` on ``engine`` with ``impact_law`` (defaults: the paper's model, kernel)."""
    if isinstance(engine, Map):
        return engine
    return Map(engine, impact_law, effects)


def impact_map(phase: float, gamma: float, *, relative_velocity: float | None = None, engine=None,
               impact_law=None, effects=None) -> MapStep:
    """One application of the impact map from the impact (``phase``, w⁻ = ``relative_velocity``).

    Parameters
    ----------
    phase : float
        Phase of the impact, rad (any real; reduced mod 2π).
    gamma : float
        Γ > 1 (dimensionless).
    relative_velocity : float, optional
        Landing velocity w⁻ <= 0 (g/ω); required with restitution r > 0.
    engine : str or Engine, optional
        Default: the cheapest exact engine for ``effects`` (the kernel without drag).
    impact_law : ImpactLaw, optional
        Default: the engine's (the paper's completely inelastic impact).
    effects : Effects, optional
        The model's effects (default: the paper's).

    Returns
    -------
    MapStep
        Next impact (phase mod 2π rad, cycles, w⁻ g/ω), flight time (rad), kind
        (I, S, C) and the derivatives.
    """
    gamma = check_gamma("gamma", gamma)
    phase = check_finite("phase", phase)
    _, phase = reduce_phase(phase)
    mp = mapper(engine, impact_law, effects)
    return mp.step(phase, _w_of(relative_velocity, mp), gamma)


def _w_of(relative_velocity, mp: Map):
    if relative_velocity is None and mp.restitution == 0.0:
        return None
    from dynsys.engines.kernel import check_relative_velocity

    return check_relative_velocity(relative_velocity, mp.restitution)


@dataclasses.dataclass(frozen=True, kw_only=True)
class TakeoffStep:
    """One application of the take-off map (result of :func:`takeoff_map`), r = 0.

    Attributes
    ----------
    ok : bool
    phase : float
        Phase of the next departure, mod 2π, rad.
    velocity : float
        Ball (= plate) velocity at that departure, Γ cos(phase), g/ω (Eq. (2) at a
        take-off instant; u of Eq. (5)/(12) after an instantaneous collision).
    cycles : int
        Whole plate cycles from this departure to the next.
    landing : MapStep
        The landing in between, as :func:`impact_map` reports the step *from* it.
    landing_phase : float
        Phase of the landing, rad.
    derivative : float
        d(next departure phase)/d(departure phase): the impact-map derivative of
        the flight if the landing is instantaneous, 0 if it sticks.
    message : str
    """

    ok: bool
    phase: float
    velocity: float
    cycles: int
    landing: MapStep | None
    landing_phase: float
    derivative: float
    message: str = ""


def takeoff_map(phase: float, gamma: float, *, engine=None, impact_law=None) -> TakeoffStep:
    """The take-off map of the completely inelastic ball: departure (phase, Γ cos phase) -> next departure.

    The ball leaves the plate at ``phase`` (inside the take-off window, or at
    tau_s) with the plate's velocity, flies (Eq. (3)/(10)), lands, and leaves
    again either at once (landing inside the window) or at the next take-off
    instant tau_s (Eq. (1)).  r = 0 only: with a rebound the departure velocity
    is not the plate's, and the impact map (:func:`impact_map`) is the map.
    """
    gamma = check_gamma("gamma", gamma)
    phase = check_finite("phase", phase)
    _, phase = reduce_phase(phase)
    mp = mapper(engine, impact_law)
    if mp.restitution != 0.0:
        raise ParameterError("impact_law", impact_law, "the take-off map is the r = 0 map: use impact_map")
    ws, we = mp.takeoff_window(gamma)
    if not mp.law.departs(phase, gamma, ws):
        raise ParameterError("phase", phase, "is not a departure phase: outside the take-off window "
                                             f"[{ws!r}, {we!r}] the ball cannot leave")
    fl = mp.step(phase, None, gamma)  # departs at once from `phase`
    if not fl.ok:
        return TakeoffStep(ok=False, phase=math.nan, velocity=math.nan, cycles=0, landing=None,
                           landing_phase=math.nan, derivative=math.nan, message=fl.message)
    nxt = mp.step(fl.phase, fl.relative_velocity, gamma)
    k_stick = 0
    if nxt.stuck:
        k_stick = int(round((fl.phase + nxt.stick_time - nxt.departure_phase) / TWO_PI))
    dep = nxt.departure_phase
    return TakeoffStep(ok=nxt.ok, phase=dep, velocity=gamma * math.cos(dep), cycles=fl.cycles + k_stick,
                       landing=nxt, landing_phase=fl.phase, derivative=0.0 if nxt.stuck else fl.derivative,
                       message=nxt.message)


def iterate_map(phase: float, gamma: float, n: int, *, relative_velocity: float | None = None, engine=None,
                impact_law=None, effects=None) -> list[MapStep]:
    """``n`` successive applications of :func:`impact_map` from (phase, w⁻) (bounded by n).

    Stops early (shorter list, last step ``ok=False``) if a step fails.
    """
    n = check_positive_int("n", n)
    gamma = check_gamma("gamma", gamma)
    _, p = reduce_phase(check_finite("phase", phase))
    mp = mapper(engine, impact_law, effects)
    return _iterate(mp, p, _w_of(relative_velocity, mp), gamma, n)


def map_jacobian(steps) -> np.ndarray:
    """2×2 Jacobian of the (phase, w⁻) impact map over a sequence of steps (later steps on the left)."""
    J = np.eye(2)
    for st in steps:
        J = st.jacobian @ J
    return J


def multipliers_of(M) -> np.ndarray:
    """Eigenvalues of a real 2×2 matrix, in increasing modulus, computed stably.

    For r = 0 (second column zero) this gives ``[0, M00]`` exactly; complex pairs
    come out as a complex array.
    """
    a, b, c, d = float(M[0][0]), float(M[0][1]), float(M[1][0]), float(M[1][1])
    if not all(math.isfinite(x) for x in (a, b, c, d)):
        return np.array([math.nan, math.nan])
    if b == 0.0 or c == 0.0:
        return np.array(sorted((a + 0.0, d + 0.0), key=abs))  # triangular: the diagonal, exactly
    half = 0.5 * (a + d)
    det = a * d - b * c
    disc = (0.5 * (a - d)) ** 2 + b * c  # = half² - det without its cancellation
    if disc >= 0.0:
        root = math.sqrt(disc)
        mu1 = half + math.copysign(root, half)
        mu2 = det / mu1 if mu1 != 0.0 else half - math.copysign(root, half)
        return np.array(sorted((mu1 + 0.0, mu2 + 0.0), key=abs))
    im = math.sqrt(-disc)
    return np.array([complex(half, -im), complex(half, im)])


# -----------------------------------------------------------------------------
# periodic orbits
# -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class PeriodicOrbit(SolverLocal, Result):
    """A periodic orbit of the impact map (or the honest statement that none was found).

    One record for every effect set: the paper's completely inelastic ball, with
    restitution (chattering steps show as ``C``) and with drag.

    Attributes
    ----------
    gamma : float
        Γ (dimensionless).
    converged : bool
        True if a periodic orbit was found with residual <= tolerance (status
        ``CONVERGED`` or ``MARGINAL``).
    status : Status
        ``CONVERGED``, ``MARGINAL``, ``NOT_CONVERGED``, ``NEWTON_FAILED``, ``RUN_FAILED`` or (with
        several starts) ``NOT_PERIODIC``.
    message : str
        What was done and found (always set when not converged); an orbit from
        :func:`find_orbit` says it is the attractor reached from its start.
    period : int or None
        Motion period T_p in plate cycles T (None if not converged).
    impacts : ImpactRecords
        The impacts of exactly one period (the map's states; a chatter is one
        ``C`` impact), time-ordered from cycle 0, rotated so that a step that
        ends at rest (``S``/``C``), if any, comes last.  ``flight_duration[0]``
        is the flight from the last impact (periodicity).  Phases rad, velocities g/ω.
    pattern : str
        One letter per step: ``I``, ``S``, ``C``.
    multipliers : numpy.ndarray
        Floquet multipliers of the (φ, w⁻) map over one period, in increasing
        modulus: ``[0, λ]`` for r = 0; two nontrivial ones for r > 0 (complex
        when a focus).  Real (float64) when both are real.
    jacobian : numpy.ndarray
        The monodromy matrix M = J_m ··· J_1 (2×2).
    gamma_derivative : numpy.ndarray
        ∂P^m/∂Γ at the orbit (rad, g/ω): the parameter column for continuation
        (NaN where the engine has no Γ-derivative).
    residual : float
        ``max(|wrap(φ_m - φ_0)|, |w_m - w_0|/max(1, |w_0|))`` of the engine's map, rad.
    newton_iterations : int
    engine : str
        The engine whose run and map steps produced every number of the orbit.
    effects : Effects
        The model the orbit belongs to.
    hops : numpy.ndarray of int
        Exact hops computed at each ``C`` step (0 elsewhere).
    census : AttractorCensus or None
        Set when :func:`dynsys.find_orbit` was given several ``starts``: every attractor they
        reach, with basin fractions (:func:`dynsys.orbits.attractors.attractors`); None
        for an orbit found from one start.
    largest_basin : dict or None
        With ``census``: the attractor that holds the largest basin among the starts
        (``label``, ``kind``, ``signature``, ``fraction``).  The orbit is returned only
        when it is that attractor; otherwise the record is ``NOT_PERIODIC`` and this
        names the attractor that is (:func:`dynsys.orbits.search.find_orbit`).
    """

    gamma: float
    converged: bool
    status: Status
    message: str = ""
    period: int | None = None
    impacts: ImpactRecords = dataclasses.field(default_factory=ImpactRecords.empty)
    pattern: str = ""
    multipliers: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    jacobian: np.ndarray = dataclasses.field(default_factory=lambda: np.full((2, 2), np.nan))
    gamma_derivative: np.ndarray = dataclasses.field(default_factory=lambda: np.full(2, np.nan))
    residual: float = math.nan
    newton_iterations: int = 0
    engine: str = "kernel"
    effects: Effects = dataclasses.field(default_factory=Effects)
    hops: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    census: object = dataclasses.field(default=None, repr=False)
    largest_basin: dict | None = dataclasses.field(default=None, repr=False)
    solver: object = dataclasses.field(default=None, repr=False, compare=False)
    """The engine instance that solved the orbit (not serialised): a continuation from the orbit
    runs on the same model (e.g. heyoka at the orbit's drive frequency, which converts the drag)."""

    def __post_init__(self):
        try:
            object.__setattr__(self, "status", Status(self.status))
        except ValueError:
            raise ParameterError("status", self.status, f"must be one of {[s.value for s in Status]}") from None
        mult = np.asarray(self.multipliers)
        if np.iscomplexobj(mult) and not np.any(mult.imag):
            mult = np.ascontiguousarray(mult.real)  # real multipliers are reported as reals
        object.__setattr__(self, "multipliers", mult)
        if self.effects is None:
            object.__setattr__(self, "effects", Effects())

    _figure = "dynsys.explore.plot:periodic_orbit"
    _fields = {"multipliers": Array("complex?"), "jacobian": Array(np.float64, 2, (2,)),
               "gamma_derivative": Array(np.float64), "hops": Array(np.int64),
               "census": Optional(Record("dynsys.orbits.attractors:AttractorCensus"))}

    @classmethod
    def from_dict(cls, d: dict) -> "PeriodicOrbit":
        """The orbit back from :meth:`to_dict` (or ``dynsys orbit --json``): equal field by field.

        The view keys (``case``, ``phases``, ``signature``, ``units``, ...) are ignored; the
        period and pattern come from ``candidate_period`` and the impact records, so that an
        orbit that did not converge reloads with what its solve had found.
        """
        if isinstance(d, cls):
            return d
        d = dict(d)
        if "candidate_period" in d:
            d["period"] = d["candidate_period"]
        impacts = ImpactRecords.from_dict(d["impacts"]) if d.get("impacts") is not None else ImpactRecords.empty()
        d["impacts"] = impacts
        if d.get("pattern") is None:
            d["pattern"] = impacts.letters
        if d.get("effects") is not None:
            d["effects"] = Effects.from_dict(d["effects"])
        return record_from_dict(cls, d)

    def to_xarray(self):
        """The orbit as an ``xarray.Dataset``: one period of impacts along ``impact``, the
        multipliers (real and imaginary parts) along ``multiplier``, the monodromy matrix;
        Γ, period, pattern, signature, residual, status, engine and effects as attributes."""
        rec = self.impacts
        mult = np.asarray(self.multipliers, dtype=complex)
        variables = {
            "phase": (("impact",), rec.phase, "rad", "impact phase mod 2π"),
            "v_rel": (("impact",), rec.v_rel, "g/ω", "landing relative velocity w⁻ = V⁻ − u"),
            "flight_duration": (("impact",), rec.flight_duration, "rad", "duration of the flight ending at the impact"),
            "stick_duration": (("impact",), rec.stick_duration, "rad", "time stuck after the impact"),
            "kind": (("impact",), rec.kind, "1", "impact kind: 0 I, 1 S, 2 C"),
            "multiplier_real": (("multiplier",), mult.real, "1", "Floquet multiplier, real part"),
            "multiplier_imag": (("multiplier",), mult.imag, "1", "Floquet multiplier, imaginary part"),
            "jacobian": (("row", "column"), np.asarray(self.jacobian), "", "monodromy matrix of the (φ, w⁻) map"),
            "gamma_derivative": (("row",), np.asarray(self.gamma_derivative), "", "∂P^m/∂Γ (rad, g/ω)"),
        }
        return dataset(variables, record=self, coords={
            "impact": (("impact",), np.arange(len(rec)), "1", "index of the collision within one period")},
            attrs={"gamma": self.gamma, "converged": self.converged, "period": self.period or 0,
                   "pattern": self.pattern, "signature": self.signature, "residual": self.residual,
                   "newton_iterations": self.newton_iterations, "hops": self.hops.tolist()})

    # -- what the orbit is ----------------------------------------------------------

    @property
    def signature(self) -> str:
        """``"<period>T:<pattern>"``, e.g. ``"2T:IS"``; ``"not-converged"`` otherwise."""
        if not self.converged or self.period is None:
            return "not-converged"
        return f"{self.period}T:{self.pattern}"

    @property
    def impacts_per_period(self) -> int:
        """Number of map steps (collisions, a chatter counted once) in one period."""
        return len(self.impacts)

    @property
    def phases(self) -> np.ndarray:
        """Impact phases of one period, rad mod 2π."""
        return self.impacts.phase

    @property
    def relative_velocities(self) -> np.ndarray:
        """Landing relative velocities w⁻ of one period, g/ω."""
        return self.impacts.v_rel

    @property
    def state(self) -> tuple[float, float]:
        """The first impact as a map state ``(phase rad, w⁻ g/ω)``."""
        return float(self.impacts.phase[0]), float(self.impacts.v_rel[0])

    @property
    def restitution(self) -> float:
        return self.effects.restitution

    @property
    def multiplier(self) -> float:
        """The dominant multiplier's real part (λ = ∏ a for r = 0; NaN if not converged)."""
        return float(self.multipliers[-1].real) if len(self.multipliers) else math.nan

    @property
    def spectral_radius(self) -> float:
        """Largest |μ| of the multipliers (NaN if none)."""
        return float(np.max(np.abs(self.multipliers))) if len(self.multipliers) else math.nan

    @property
    def stable(self) -> bool:
        """All |μ| < 1 (attracting)."""
        return bool(len(self.multipliers)) and self.spectral_radius < 1.0

    @property
    def chatters(self) -> bool:
        """A step of the orbit is a chatter (r > 0: the hops accumulate)."""
        return "C" in self.pattern

    @property
    def flip_function(self) -> float:
        """det(M + I) = 1 + tr M + det M: zero at a flip (a multiplier -1)."""
        M = self.jacobian
        return 1.0 + M[0, 0] + M[1, 1] + (M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0])

    @property
    def fold_function(self) -> float:
        """det(M - I) = 1 - tr M + det M: zero at a fold (a multiplier +1)."""
        M = self.jacobian
        return 1.0 - M[0, 0] - M[1, 1] + (M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0])

    @functools.cached_property
    def classification(self):
        """The paper's case of this orbit (:func:`dynsys.orbits.classification.classify`), computed once."""
        from dynsys.orbits.classification import classify

        return classify(self)

    @property
    def case(self) -> str:
        """``"I"``-``"IV"`` or ``"other"``: ``self.classification.case``."""
        return self.classification.case

    def to_dict(self, drive=None) -> dict:
        """JSON-ready dict: the object printed by ``dynsys orbit --json`` (one schema for every effect set).

        Keys: ``gamma``, ``converged``, ``period`` (plate cycles, or None),
        ``impacts_per_period``, ``pattern``, ``case``, ``reason`` (of the
        classification), ``phases`` (rad mod 2π), ``relative_velocities`` (w⁻,
        g/ω), ``flight_times`` (rad), ``multipliers`` (floats, or ``[re, im]``
        pairs), ``spectral_radius``, ``stable``, ``signature``, ``residual``
        (rad, or None), ``newton_iterations``, ``hops`` (exact hops of each
        chatter), ``status``, ``message``, ``engine``, ``effects``, ``census`` (None, or the
        census of several starts) and ``units``.

        Parameters
        ----------
        drive : dynsys.config.params.Drive, optional
            Adds the SI scales (``velocity_scale_m_s``, ``time_scale_s``) to ``units``.
        """
        cls = self.classification
        rec = self.impacts
        units = {"phases": "rad (plate phase ωt mod 2π)", "relative_velocities": "g/ω",
                 "flight_times": "rad", "residual": "rad", "period": "plate cycles T"}
        if drive is not None:
            units["velocity_scale_m_s"] = drive.velocity_scale_m_s
            units["time_scale_s"] = 1.0 / drive.omega
        ok = self.converged
        return {
            "gamma": self.gamma,
            "converged": bool(ok),
            "period": self.period if ok else None,
            "impacts_per_period": len(rec) if ok else None,
            "pattern": self.pattern if ok else None,
            "case": cls.case,
            "reason": cls.reason,
            "phases": rec.phase.tolist(),
            "relative_velocities": rec.v_rel.tolist(),
            "flight_times": rec.flight_duration.tolist(),
            "multipliers": encode(self.multipliers),  # floats, or [re, im] pairs when complex: exact
            "spectral_radius": self.spectral_radius if ok else None,
            "stable": bool(self.stable) if ok else None,
            "signature": self.signature,
            "residual": self.residual if math.isfinite(self.residual) else None,
            "newton_iterations": int(self.newton_iterations),
            "hops": [int(h) for h in self.hops],
            "status": self.status.value,
            "message": self.message,
            "engine": self.engine,
            "effects": self.effects.to_dict(),
            "census": None if self.census is None else self.census.to_dict(),
            "largest_basin": None if self.largest_basin is None else dict(self.largest_basin),
            "units": units,
            # the record itself (PeriodicOrbit.from_dict), beside the views above
            "candidate_period": self.period,
            "impacts": rec.to_dict(),
            "jacobian": encode(np.asarray(self.jacobian)),
            "gamma_derivative": encode(np.asarray(self.gamma_derivative)),
        }

    def __repr__(self) -> str:
        eff = "" if self.effects.is_paper else f", effects={', '.join(self.effects.selected)}"
        if not self.converged:
            return (f"PeriodicOrbit({self.status}, gamma={self.gamma!r}, engine={self.engine!r}{eff}: "
                    f"{self.message[:120]})")
        mult = ", ".join(f"{complex(z):.6g}" if np.iscomplexobj(self.multipliers) else f"{float(z):.6g}"
                         for z in self.multipliers)
        return (f"PeriodicOrbit({self.signature}, gamma={self.gamma!r}, engine={self.engine!r}{eff}, "
                f"multipliers=[{mult}], phases {summarize_array(self.phases)} rad, status={self.status!s})")


def _canonical_rotation(pattern: str, phases) -> int:
    """Start index of the canonical rotation of a cyclic orbit.

    With steps that end at rest (``S``, ``C``): among rotations ending in one, the
    lexicographically smallest pattern (ties: smallest first phase).  Without:
    the rotation that starts at the smallest phase.  Makes signatures independent
    of where the iteration happened to start.
    """
    m = len(pattern)
    rests = "S" in pattern or "C" in pattern
    best, key = 0, None
    for r in range(m):
        rot = pattern[r:] + pattern[:r]
        if rests and rot[-1] not in "SC":
            continue
        k = (rot, phases[r])
        if key is None or k < key:
            best, key = r, k
    return best


def _residual(x0, end, r2: bool = True) -> float:
    """The orbit residual: the phase's (rad), and with r > 0 the velocity's (g/ω, relative above 1 g/ω).

    For r = 0 the map forgets w⁻, so w⁻ is a function of the phase and not an
    unknown: the residual is the phase's alone.
    """
    dphi = abs(_wrap(end[0] - x0[0]))
    return max(dphi, abs(end[1] - x0[1]) / max(1.0, abs(x0[1]))) if r2 else dphi


_KIND_ARRAYS: dict = {}


def _kind_arrays(pattern: str):
    """(kind codes uint8, stuck bool) of a step pattern, fresh arrays (the pattern's are cached)."""
    hit = _KIND_ARRAYS.get(pattern)
    if hit is None:
        hit = (np.array(["ISCc".index(c) for c in pattern], dtype=np.uint8),
               np.array([c in "SC" for c in pattern], dtype=bool))
        if len(_KIND_ARRAYS) < 1024:
            _KIND_ARRAYS[pattern] = hit
    return hit[0].copy(), hit[1].copy()


def _build_orbit(mp: Map, gamma, x0, ms: MapSteps, status, message, residual, iterations) -> PeriodicOrbit:
    """Assemble a PeriodicOrbit from the m composed steps starting at the impact x0 = (φ, w⁻)."""
    m = ms.n
    pattern = ms.kind
    r = _canonical_rotation(pattern, [x0[0]] + np.asarray(ms.phase[:-1]).tolist()) if m > 1 else 0
    if r:
        # re-run the chain from the rotated first impact so that the records are
        # one consistent chain and the residual refers to impact 0
        x_r = (float(ms.phase[r - 1]), float(ms.relative_velocity[r - 1]))
        again = mp.steps(x_r[0], x_r[1], gamma, m)
        if again.ok and again.kind == pattern[r:] + pattern[:r]:
            res_again = _residual(x_r, again.end, mp.restitution > 0.0)
            if res_again <= max(residual, 1e-15) * 4 or res_again <= 1e-14:
                x0, ms, residual = x_r, again, res_again
    period = period_of(x0[0], ms)
    if mp.restitution == 0.0:
        # the map forgets w⁻: impact 0's landing velocity is the one the chain closes with
        x0 = (x0[0], float(ms.relative_velocity[-1]))
    # one period's records, impact 0 first (the arrays of the steps shifted by one)
    ph = np.empty(m)
    ph[0] = x0[0]
    ph[1:] = ms.phase[:-1]
    w = np.empty(m)
    w[0] = x0[1]
    w[1:] = ms.relative_velocity[:-1]
    cycle = np.zeros(m, dtype=np.int64)
    np.cumsum(ms.cycles[:-1], out=cycle[1:])
    time = cycle * TWO_PI + ph
    u = gamma * np.cos(ph)
    kinds, stuck = _kind_arrays(ms.kind)
    stick = np.asarray(ms.stick_time, dtype=float)
    flight = np.empty(m)
    flight[0] = ms.flight_time[-1]
    flight[1:] = ms.flight_time[:-1]
    rec = ImpactRecords(time=time, cycle=cycle, phase=ph, v_ball=u + w, v_plate=u, v_rel=w, stuck=stuck,
                        stick_duration=stick, takeoff_time=time + stick, takeoff_phase=np.asarray(ms.departure_phase),
                        flight_duration=flight, kind=kinds)
    M = np.asarray(ms.monodromy, dtype=float)
    mult = multipliers_of(M)
    mods = [abs(complex(z)) for z in mult]
    rho = max(mods) if all(math.isfinite(x) for x in mods) else math.nan
    if status == Status.CONVERGED and "C" not in ms.kind and "S" not in ms.kind and abs(rho - 1.0) <= MARGINAL_TOL:
        status = Status.MARGINAL
        message = (message + "; " if message else "") + (
            f"|μ| = {rho:.9f} is within {MARGINAL_TOL:g} of 1: at a bifurcation")
    if "C" in ms.kind:
        note = (f"chatters: {ms.kind.count('C')} chatter(s) per period (infinitely many impacts accumulate; "
                f"{[int(h) for h in ms.hops if h]} exact hops computed before the jump), then sticks until tau_s")
        message = note + ("; " + message if message else "")
    converged = status in (Status.CONVERGED, Status.MARGINAL)
    return PeriodicOrbit(gamma=gamma, converged=converged, status=status, message=message, period=period,
                         impacts=rec, pattern=ms.kind, multipliers=mult, jacobian=M,
                         gamma_derivative=np.asarray(ms.gamma_derivative, dtype=float), residual=residual,
                         newton_iterations=iterations, engine=mp.name, effects=mp.effects,
                         hops=np.asarray(ms.hops, dtype=np.int64), solver=mp.engine)


def _failed(mp: Map, gamma, status, message, residual=math.nan, iterations=0) -> PeriodicOrbit:
    return PeriodicOrbit(gamma=gamma, converged=False, status=status, message=message, residual=residual,
                         newton_iterations=iterations, engine=mp.name, effects=mp.effects)


NEWTON_OUT_OF_TIME = "the wall-clock budget ran out during Newton"
"""The message of a Newton solve stopped by its ``deadline`` (a method's end, not an orbit's absence)."""


def _newton(mp: Map, gamma, x, m, tol, max_iter=None, keep_pattern=False, deadline=None):
    """Newton on F(x) = P^m(x) - x (phase wrapped), to the rounding floor.

    Returns ``(x, steps, residual, iterations, message)``.  Always takes at least
    one step (an orbit through a step that ends at rest is then exact: M = 0, the
    step lands on P^m(x)), and continues while the residual decreases, so the
    returned residual is the smallest reached; bounded by ``max_iter`` and, when
    given, by ``deadline`` (``time.monotonic()``, polled before each iteration's m map
    steps: past a chatter's end one iteration can cost 0.1 s), which ends it with
    :data:`NEWTON_OUT_OF_TIME` unless the residual is already within ``tol``.
    """
    if max_iter is None:
        max_iter = NEWTON_MAX_ITER
    best = None  # (res, x, steps)
    pattern0 = None
    r0 = mp.restitution
    for it in range(max_iter):
        if deadline is not None and time.monotonic() > deadline:
            if best is not None and best[0] <= tol:
                break
            return x, None, math.nan, it, NEWTON_OUT_OF_TIME
        ms = mp.steps(x[0], x[1], gamma, m)
        if not ms.ok:
            if best is not None:
                break
            return x, None, math.nan, it, f"a map step failed during Newton: {ms.message}"
        if pattern0 is None:
            pattern0 = ms.kind
        elif keep_pattern and ms.kind != pattern0:
            return x, None, math.nan, it, f"Newton left the pattern {pattern0} (now {ms.kind})"
        end = ms.end
        res = _residual(x, end, r0 > 0.0)
        if best is not None and res >= best[0] and best[0] <= tol:
            break  # rounding floor reached
        if best is None or res < best[0]:
            best = (res, x, ms)
        if res == 0.0:
            break
        F0, F1 = _wrap(end[0] - x[0]), end[1] - x[1]
        M = ms.monodromy
        a, b, c, d = M[0, 0] - 1.0, M[0, 1], M[1, 0], M[1, 1] - 1.0
        if r0 == 0.0:
            # the w⁻ component follows the phase: a 1-D Newton on the phase (a = λ - 1)
            if not math.isfinite(a) or a == 0.0:
                return best[1], best[2], best[0], it, f"Newton derivative λ-1 = {a!r} unusable"
            dphi = -F0 / a
            dw = 0.0
        else:
            det = a * d - b * c
            if not math.isfinite(det) or det == 0.0:
                return best[1], best[2], best[0], it, "M - I is singular (a multiplier 1)"
            dphi = -(d * F0 - b * F1) / det
            dw = -(-c * F0 + a * F1) / det
        scale = max(1.0, abs(dphi) / _NEWTON_MAX_STEP, abs(dw) / (0.5 * max(abs(x[1]), 1e-3)) if r0 else 1.0)
        _, p_new = reduce_phase(x[0] + dphi / scale)
        w_new = min(x[1] + dw / scale, 0.0) if r0 else end[1]
        new = (p_new, w_new)
        if new == x:
            break
        x = new
    else:
        if best[0] > tol:
            return best[1], best[2], best[0], max_iter, f"Newton bound of {max_iter} iterations reached"
    return best[1], best[2], best[0], it, ""


def solve_orbit(gamma: float, phase_guess: float, period: int, n_impacts: int, *,
                relative_velocity: float | None = None, tol: float = ORBIT_TOL, engine=None, impact_law=None,
                effects=None, keep_pattern: bool = False, max_iter: int = NEWTON_MAX_ITER) -> PeriodicOrbit:
    """Solve ``P^m(x) = x`` (m = ``n_impacts`` steps, spanning ``period`` plate cycles) by Newton.

    Finds stable and unstable orbits alike (no iteration of the dynamics), so
    families can be followed through their bifurcations
    (:mod:`dynsys.orbits.continuation`).  The Jacobian is the composed 2×2
    derivative of the engine's map (for r = 0 a 1-D Newton on the phase); steps
    are damped to at most 0.5 rad and bounded by ``max_iter``.

    Parameters
    ----------
    gamma : float
        Γ > 1.
    phase_guess : float
        Guess for the phase of one impact of the orbit, rad.
    period : int
        Motion period n, plate cycles (the orbit must span exactly n cycles).
    n_impacts : int
        Map steps per period m.
    relative_velocity : float, optional
        Guess for that impact's w⁻ (g/ω); required with r > 0.
    tol : float, default :data:`ORBIT_TOL` (1e-11)
        Accepted residual (rad; g/ω).
    engine, impact_law, effects
        See :func:`impact_map`.
    keep_pattern : bool
        Fail if an iterate changes the step pattern of the first one.
    max_iter : int

    Returns
    -------
    PeriodicOrbit
        ``converged`` with status "converged"/"marginal", or status
        "newton-failed" with the reason (including a solution with the wrong
        number of cycles or a shorter minimal period).
    """
    gamma = check_gamma("gamma", gamma)
    phase_guess = check_finite("phase_guess", phase_guess)
    period = check_positive_int("period", period)
    n_impacts = check_positive_int("n_impacts", n_impacts)
    tol = check_positive("tol", tol)
    max_iter = check_positive_int("max_iter", max_iter)
    mp = mapper(engine, impact_law, effects)
    w = _w_of(relative_velocity, mp)
    return _solve(mp, gamma, (phase_guess, -1.0 if w is None else w), period, n_impacts, tol, max_iter,
                  keep_pattern)


def _solve(mp: Map, gamma, x, period, n_impacts, tol, max_iter=None, keep_pattern=False,
           deadline=None) -> PeriodicOrbit:
    _, p = reduce_phase(x[0])
    x = (p, x[1])
    x, ms, res, it, msg = _newton(mp, gamma, x, n_impacts, tol, max_iter, keep_pattern, deadline)
    if msg == NEWTON_OUT_OF_TIME:
        return _failed(mp, gamma, Status.TIME_LIMIT, msg, res, it)
    if ms is None or msg or not res <= tol:
        return _failed(mp, gamma, Status.NEWTON_FAILED, msg or f"residual {res:.3g} > tol {tol:g}", res, it)
    if period_of(x[0], ms) != period:
        return _failed(mp, gamma, Status.NEWTON_FAILED, f"Newton converged to an orbit of {n_impacts} impacts "
                                                        f"spanning {period_of(x[0], ms)} cycles, not {period}", res, it)
    mper = _minimal_period(x, ms, tol, mp.restitution > 0.0)
    if mper < n_impacts:
        return _failed(mp, gamma, Status.NEWTON_FAILED, f"Newton converged to an orbit of minimal period {mper} "
                                                        f"impacts (asked for {n_impacts})", res, it)
    return _build_orbit(mp, gamma, x, ms, Status.CONVERGED, f"Newton: {it} iterations", res, it)


def period_of(phase0: float, ms: MapSteps) -> int:
    """Plate cycles the steps ``ms`` from an impact at ``phase0`` advance, counted through the 0/2π
    cut: ``round(total_cycles + (φ_end - φ_0)/2π)`` (an orbit whose phase sits at the cut has
    steps of ±1 cycle with the same motion)."""
    return int(round(ms.total_cycles + (float(ms.phase[-1]) - phase0) / TWO_PI))


def _minimal_period(x0, ms: MapSteps, tol, r2: bool = True) -> int:
    """The smallest d dividing m after which the states repeat (phases; with r > 0 also w⁻)."""
    m = ms.n
    phases = [x0[0]] + list(ms.phase[:-1])
    vels = [ms.relative_velocity[-1] if not r2 else x0[1]] + list(ms.relative_velocity[:-1])
    eps = 1e3 * max(tol, 1e-13)
    for d in range(1, m):
        if m % d == 0 and all(abs(_wrap(phases[(i + d) % m] - phases[i])) <= eps and
                              (not r2 or abs(vels[(i + d) % m] - vels[i]) <= eps * max(1.0, abs(vels[i])))
                              for i in range(m)):
            return d
    return m


def _as_start(start) -> Start:
    if start is None:
        return Start()
    if isinstance(start, Start):
        return start
    return Start(phase=check_finite("start", start))


def periodic_to_rounding(phases, cycles, max_impacts: int, vels=None, budget=None) -> bool:
    """Do the recorded impacts repeat after some m <= ``max_impacts`` impacts to :data:`SETTLED_TOL`?

    ``cycles`` (the impacts' plate cycles) must then also advance by a constant
    number per m impacts; ``vels`` (w⁻), when given, must repeat too.  Used to cut
    transients short: a state periodic to rounding is where a longer transient
    would end as well.  A ``budget`` that runs out ends the test with False (polled every
    1024 candidate periods: each costs up to N operations).
    """
    N = len(phases)
    for m in range(1, min(max_impacts, N // 2) + 1):
        if budget is not None and m % 1024 == 0 and budget.expired():
            return False
        if all(abs(_wrap(phases[i + m] - phases[i])) <= SETTLED_TOL for i in range(N - m)) and \
                len({int(cycles[i + m] - cycles[i]) for i in range(N - m)}) == 1 and \
                (vels is None or all(abs(vels[i + m] - vels[i]) <= SETTLED_TOL * max(1.0, abs(vels[i]))
                                     for i in range(N - m))):
            return True
    return False


def find_orbit(gamma: float, *, max_period: int | None = None, transient: int = TRANSIENT,
               tol: float = ORBIT_TOL, start=None, engine=None, impact_law=None,
               period_limit: int | None = None, effects=None, max_seconds=None) -> PeriodicOrbit:
    """The attracting periodic orbit reached from ``start``, or an honest "not converged".

    Procedure (every loop bounded):

    1. run the engine for ``transient`` impacts (or only one of the shorter
       :data:`SETTLE_TRANSIENTS` if the recorded motion is then already periodic
       to :data:`SETTLED_TOL`), then record ``2·(max_period + 1) + 16`` more map
       states (impacts; the exact hops inside a chatter are not map states);
    2. for every m (steps per period) whose last recorded states recur after m
       steps to within :data:`CANDIDATE_TOL` with a constant number n <=
       max_period of cycles, in increasing m: Newton on ``P^m(x) - x`` from the
       last recorded state (at most :data:`CANDIDATE_NEWTON_ITER` iterations); a
       hit of shorter minimal period is reduced to it, and multiples of a failed
       m that recur no better are skipped;
    3. accept the first orbit that (a) has residual <= ``tol``, (b) is attracting,
       spectral radius <= 1 + :data:`MARGINAL_TOL`, and (c) is where the iterates
       go: the last recorded impacts lie within :data:`DETECT_TOL` of it, or all
       lie within :data:`APPROACH_TOL` and their distance shrinks;
    4. if nothing was accepted, the period bound is doubled (fresh run with a
       longer record) up to ``period_limit``; the message says which bound ended
       the search.

    Near a bifurcation the iterates approach slowly; (c) still accepts the orbit,
    Newton returns it to full precision, and status ``"marginal"`` flags a
    multiplier within MARGINAL_TOL of the unit circle.  Just past a flip the
    accepted orbit can be the marginally unstable parent: its period-doubled orbit
    is then solved for and reported instead.  Chaotic motion or a longer period
    gives ``converged=False`` with status ``"not-converged"`` and a message listing
    what was rejected.  The answer is the attractor reached from ``start``: other
    starts can reach others (the message says so; ``dynsys.attractors`` makes
    the census).

    Parameters
    ----------
    gamma : float
        Γ > 1.
    max_period : int, optional
        First bound on the motion period searched, plate cycles; default
        :data:`MAX_PERIOD` (32).
    period_limit : int, optional
        Largest bound reached by doubling ``max_period``; default
        :data:`MAX_PERIOD_LIMIT` (128) when ``max_period`` is not given, else
        ``max_period`` itself.
    transient : int, default :data:`TRANSIENT` (3000)
        Impacts discarded before detection.
    tol : float, default :data:`ORBIT_TOL` (1e-11)
        Residual accepted for the refined orbit (rad; g/ω).
    start : float or Start, optional
        Initial phase (ball at rest on the plate) or a :class:`dynsys.Start`;
        default at rest at phase 0.
    engine : str or Engine, optional
        Engine of the transient run *and* of the Newton refinement and
        multipliers (default: the kernel unless the model has drag); the orbit records it.
    impact_law : ImpactLaw, optional
        Default: the engine's; ``ImpactLaw(r)`` is the same model as ``Effects(restitution=r)``.
    effects : Effects, optional
        The model's effects (default: the paper's).  Restitution r > 0 makes the
        map 2-D (both multipliers nontrivial, chattering steps ``C``); drag has no
        closed form: the engine is heyoka built with the drag term.
    max_seconds : float, Budget or None, default None
        Wall-clock budget (:mod:`dynsys._budget`).  The search is refused at once if its
        detection run cannot fit in it (:func:`dynsys._limits.check_orbit_search`); it is
        polled between candidate periods and between raised period bounds, and a search it
        ends returns status ``TIME_LIMIT``.

    Returns
    -------
    PeriodicOrbit
    """
    from dynsys._budget import as_budget
    from dynsys._limits import check_orbit_search, check_orbit_tol

    gamma = check_gamma("gamma", gamma)
    implicit = max_period is None
    if period_limit is None:
        period_limit = MAX_PERIOD_LIMIT if max_period is None else max_period
    max_period = MAX_PERIOD if max_period is None else check_positive_int("max_period", max_period)
    period_limit = max(check_positive_int("period_limit", period_limit), max_period)
    transient = check_nonnegative_int("transient", transient)
    tol = check_orbit_tol("tol", tol)
    budget = as_budget(max_seconds)
    st = _as_start(start)
    mp = mapper(engine, impact_law, effects)
    # the longest detection run it may reach, against memory, the budget and the engine's Γ range
    check_orbit_search(gamma, max_period=period_limit, transient=transient, engine=mp.name, budget=budget,
                       implicit=implicit)
    cap = max_period
    while True:  # bounded: the cap doubles up to period_limit
        orb = _find_within(mp, gamma, cap, transient, tol, st, budget)
        if orb.status == Status.TIME_LIMIT:
            return orb
        if orb.converged or orb.status == Status.RUN_FAILED:
            if cap > max_period:
                orb = dataclasses.replace(orb, message=orb.message + f"; found after raising the period bound "
                                                                     f"from {max_period} to {cap} plate cycles")
            return orb
        if cap >= period_limit:
            bound = ("period_limit" if period_limit > max_period else "max_period")
            return dataclasses.replace(orb, message=orb.message + f"; the search ended at its bound {bound} = "
                                                                 f"{period_limit} plate cycles")
        cap = min(2 * cap, period_limit)


def _last_state(res):
    """The last recorded impact of a run as a map state (phase rad, w⁻ g/ω)."""
    rec = res.impacts
    return float(rec.phase[-1]), float(rec.v_rel[-1])


def _start_note(st: Start) -> str:
    if st.on_plate:
        return f"from rest on the plate at phase {st.phase:g} rad"
    return f"from the start (phase {st.phase:g} rad, gap {st.height:g} g/ω², velocity {st.velocity:g} g/ω)"


_RECORD_CHUNK = (32, 1 << 16)
"""Steps of the first and the largest piece of a detection record composed under a limited
budget (the budget is polled between pieces; a piece's steps double from the first size: a
heyoka step at Γ ~ 10⁴ takes ~10 ms, a kernel step ~1 µs)."""


@dataclasses.dataclass(frozen=True)
class _Recorded:
    """The fields of :class:`MapSteps` the orbit search reads, for a record composed in pieces."""

    ok: bool
    message: str
    phase: np.ndarray
    relative_velocity: np.ndarray
    cycles: np.ndarray


def _record(mp: Map, gamma, transient, st, n_rec, budget=None):
    """(run, MapSteps of n_rec map states after ``transient`` impacts of the run from ``st``).

    Under a limited ``budget`` the transient run gets it and the record is composed in
    pieces (:data:`_RECORD_CHUNK`) with the budget polled between them: the record then
    ends early when the budget does (the caller checks ``budget.expired()``)."""
    res = mp.run(gamma, 1, transient, st, budget)
    if not res.ok or len(res.impacts) == 0:
        return res, None
    x = _last_state(res)
    if budget is None or not budget.limited or n_rec <= _RECORD_CHUNK[0]:
        return res, mp.steps(x[0], x[1], gamma, n_rec, jacobians=False)
    parts, done, size = [], 0, _RECORD_CHUNK[0]
    p, w = x
    while done < n_rec:  # bounded: n_rec steps in pieces of >= _RECORD_CHUNK[0]
        if budget.expired():
            return res, None
        ms = mp.steps(p, w, gamma, min(size, n_rec - done), jacobians=False)
        parts.append(ms)
        if not ms.ok:
            break
        done += len(ms.phase)
        p, w = float(ms.phase[-1]), float(ms.relative_velocity[-1])
        size = min(2 * size, _RECORD_CHUNK[1])
    cat = lambda name: np.concatenate([getattr(q, name)[:len(q.phase)] for q in parts])  # noqa: E731
    return res, _Recorded(ok=parts[-1].ok, message=parts[-1].message, phase=cat("phase"),
                          relative_velocity=cat("relative_velocity"), cycles=cat("cycles"))


def _out_of_time(mp: Map, gamma, budget, st, what: str):
    """The search's result when ``budget`` ended it (None while there is time)."""
    if budget is None or not budget.expired():
        return None
    return _failed(mp, gamma, Status.TIME_LIMIT, budget.message(f"the orbit search ended {what} {_start_note(st)}"))


def _find_within(mp: Map, gamma, max_period, transient, tol, st, budget=None) -> PeriodicOrbit:
    """Steps 1-3 of :func:`find_orbit` with one period bound."""
    n_rec = 2 * (max_period + 1) + _RECORD_EXTRA
    r2 = mp.restitution > 0.0
    res = ms = None
    for short in SETTLE_TRANSIENTS:
        if short >= transient:
            break
        res_s, ms_s = _record(mp, gamma, short, st, n_rec, budget)
        if (late := _out_of_time(mp, gamma, budget, st, f"in its detection run (transient {short})")) is not None:
            return late
        if ms_s is None or not ms_s.ok:
            break
        if periodic_to_rounding(ms_s.phase, np.cumsum(ms_s.cycles), max_period,
                                ms_s.relative_velocity if r2 else None, budget=budget):
            res, ms, transient = res_s, ms_s, short
            break
    if ms is None:
        res, ms = _record(mp, gamma, transient, st, n_rec, budget)
    if (late := _out_of_time(mp, gamma, budget, st, f"in its detection run (transient {transient})")) is not None:
        return late
    fallback = ""
    fallback_name = default_engine_name(mp.effects)
    failed_run = ms is None or not ms.ok
    if failed_run and mp.name != fallback_name:
        # an integrating engine can miss landings whose gap stays below its absolute
        # tolerance (heyoka at Γ -> 1⁺, flights ~1e-4 rad); the default (closed-form)
        # engine brackets every landing.  The whole search is then that engine's.
        why = res.message if ms is None else ms.message
        fallback = f"{mp.name} run failed ({why}); the search was repeated with the {fallback_name} engine; "
        mp = mapper(fallback_name, mp.law if mp._kw else None, mp.effects)
        res, ms = _record(mp, gamma, transient, st, n_rec, budget)
        if (late := _out_of_time(mp, gamma, budget, st, "in its detection run")) is not None:
            return late
    if ms is None or not ms.ok:
        why = res.message if ms is None else ms.message
        return _failed(mp, gamma, Status.RUN_FAILED, f"{fallback}engine run failed: {why}")
    ph, ww, cyc = ms.phase, ms.relative_velocity, np.cumsum(ms.cycles)
    N = len(ph)
    rejected = []
    tried = set()
    failed = {}  # m -> recurrence distance of candidates whose Newton failed
    for m in range(1, max_period + 1):
        if budget is not None and budget.expired():
            return _failed(mp, gamma, Status.TIME_LIMIT, budget.message(
                f"the orbit search ended at candidate period m = {m} of {max_period} {_start_note(st)}"))
        span = min(N - m, max(2 * m, 8))
        if span <= 0:
            break
        i0 = N - m - span
        d = max(abs(_wrap(ph[i + m] - ph[i])) for i in range(i0, N - m))
        if r2:
            d = max(d, max(abs(ww[i + m] - ww[i]) / max(1.0, abs(ww[i])) for i in range(i0, N - m)))
        ncyc = {int(cyc[i + m] - cyc[i]) for i in range(i0, N - m)}
        if d > CANDIDATE_TOL or len(ncyc) != 1:
            continue
        # a multiple of a failed candidate that recurs no better is the same ghost
        if any(m % f == 0 and d >= 0.5 * df for f, df in failed.items()):
            continue
        n = ncyc.pop()
        if n > max_period:
            break
        x0 = (float(ph[-1]), float(ww[-1]))
        x, ms, resid, _, msg = _newton(mp, gamma, x0, m, tol, CANDIDATE_NEWTON_ITER)
        if ms is None or msg or not resid <= tol:
            rejected.append(f"m={m}: {msg or f'residual {resid:.2g}'}")
            failed[m] = d
            continue
        # Newton may land on an orbit of shorter minimal period: use that one
        m_eff = _minimal_period(x, ms, tol, r2)
        n_eff = int(sum(ms.cycles[:m_eff]))
        if (m_eff, n_eff) in tried:
            continue
        tried.add((m_eff, n_eff))
        orb = _solve(mp, gamma, x0, n_eff, m_eff, tol)
        if not orb.converged:
            rejected.append(f"m={m_eff}: {orb.message}")
            continue
        rho = orb.spectral_radius
        if rho > 1.0 + MARGINAL_TOL:
            rejected.append(f"{orb.signature} unstable (spectral radius {rho:.4g})")
            continue
        dist = np.array([min(abs(_wrap(p - q)) for q in orb.phases) for p in ph])
        last = float(dist[-m_eff:].max())
        first = float(dist[:m_eff].max())
        if last <= DETECT_TOL:
            note = f"iterates within {last:.2g} rad"
        elif dist.max() <= APPROACH_TOL and last < first:
            note = (f"iterates still {last:.2g} rad away but approaching (from {first:.2g} over {N} impacts; "
                    f"slow convergence, spectral radius {rho:.6f})")
        else:
            rejected.append(f"{orb.signature}: iterates {last:.2g} rad away and not approaching")
            continue
        if orb.multiplier < -1.0 and 2 * n_eff <= max_period:
            doubled = _doubled_orbit(mp, gamma, orb, n_eff, m_eff, tol)
            if doubled is not None:
                orb = doubled
                note += "; the period-m orbit is marginally unstable (μ < -1): its period-doubled orbit is reported"
        msg = (f"{fallback}attracting orbit reached {_start_note(st)} after {transient} transient impacts "
               f"(other starts can reach other attractors); {orb.message}; {note}")
        return dataclasses.replace(orb, message=msg)
    why = "; ".join(rejected[:4])
    return _failed(mp, gamma, Status.NOT_CONVERGED,
                   f"{fallback}not converged {_start_note(st)}: chaotic or period > {max_period} plate cycles "
                   f"(after {transient} transient impacts)" + (f"; rejected: {why}" if why else "")
                   + "; other starts can reach other attractors (find_orbit(starts=...), dynsys.attractors)")


def _doubled_orbit(mp: Map, gamma, orb, n, m, tol):
    """The stable period-2m orbit next to a marginally unstable (μ < -1) period-m orbit, or None."""
    x = orb.state
    for off in (1e-4, 1e-3, 1e-2):
        for sgn in (1.0, -1.0):
            d = _solve(mp, gamma, (x[0] + sgn * off, x[1]), 2 * n, 2 * m, tol)
            if d.converged and d.spectral_radius <= 1.0 + MARGINAL_TOL:
                return d
    return None


def follow_orbit(orbit: PeriodicOrbit, gammas, *, tol: float = ORBIT_TOL, engine=None,
                 impact_law=None) -> list[PeriodicOrbit]:
    """Follow an orbit family in Γ by natural-parameter continuation (no folds: see
    :func:`dynsys.orbits.continuation.continue_orbit` for pseudo-arclength branches).

    Each solve starts from the previous solution's first impact (same period and
    number of steps).  Stops at the first Γ where Newton fails or the step
    pattern changes; the list holds the orbits solved up to there.
    """
    if not isinstance(orbit, PeriodicOrbit) or not orbit.converged:
        raise ParameterError("orbit", orbit, "must be a converged PeriodicOrbit")
    mp = mapper(engine if engine is not None else orbit.engine, impact_law, orbit.effects)
    out = []
    prev = orbit
    for g in gammas:
        g = check_gamma("gammas", g)
        nxt = _solve(mp, g, prev.state, prev.period, prev.impacts_per_period, tol)
        if not nxt.converged or nxt.pattern != prev.pattern:
            break
        out.append(nxt)
        prev = nxt
    return out


continue_orbit = follow_orbit  # the name before pseudo-arclength continuation (dynsys.continue_orbit)


def orbit_conditioning(orbit: PeriodicOrbit, *, engine=None) -> float:
    """How much a landing's error can grow within one period of ``orbit`` (dimensionless).

    The largest product of |dφ'/dφ| (rad/rad) over consecutive steps of the period
    since the last step that ends at rest (it resets the product: the take-off
    phase tau_s does not depend on the landing).  Two double-precision engines can
    agree on the orbit's phases only to about this times a few ulp of a landing
    time (``docs/orbits.md``).  1 for an orbit whose every step sticks.
    """
    mp = mapper(engine if engine is not None else orbit.engine, None, orbit.effects)
    prod, best = 1.0, 1.0
    # twice round: a run of instantaneous impacts may wrap past the period's end
    for p, w in list(zip(orbit.phases, orbit.relative_velocities)) * 2:
        st = mp.step(float(p), float(w), orbit.gamma)
        prod = 1.0 if st.stuck else prod * abs(st.derivative)
        best = max(best, prod)
    return best


_ = ImpactLaw  # the type of impact_law arguments (documented above)
