"""Return maps, periodic orbits and their Floquet multipliers.

Units: phases in rad of plate phase (tau = ω t), times in rad, velocities in
g/ω.  The plate is at ``Γ sin tau``; see ``docs/model.md`` and ``docs/orbits.md``.

The impact map
--------------
A completely inelastic impact leaves the ball with the plate's velocity, so the
state just after an impact is its phase ``φ`` alone.  :func:`impact_map` is one
application of the map ``φ_i -> φ_{i+1}``:

* if ``φ`` is inside the take-off window ``(tau_s, tau_e)`` (Γ sin φ > 1) the
  ball leaves at once (the paper's *instantaneous* collision); otherwise it
  sticks until the next take-off instant ``tau_s`` (Eq. (1));
* it then flies (Eqs. (3)/(10)) until the next landing (Eqs. (4)/(11)).

For an instantaneous departure with flight time Δ and landing relative velocity
``w⁻ = V⁻ - u < 0`` (implicit differentiation of the gap ``h(Δ; φ) = 0``)::

    dφ_{i+1}/dφ_i = Δ (1 - Γ sin φ_i) / (-w⁻)

and after a sticking collision the derivative is 0: the take-off phase does not
depend on where the ball stuck.  The full impact map acts on ``(φ, w⁻)``; the
pre-impact velocity is destroyed by the inelastic impact, so its Jacobian per
step is ``[[a, 0], [b, 0]]`` (``a`` the phase derivative above, ``b = dw⁻_{i+1}/dφ_i``)
and the Floquet multipliers of a period are ``{0, ∏ a}``.  These are exactly the
saltation-corrected multipliers of the hybrid flow: the saltation matrix of the
inelastic reset ``(h, w) -> (0, 0)`` has rank 0 in ``w``, which is where the 0
comes from.

Periodic orbits
---------------
:func:`find_orbit` iterates the dynamics after a transient, finds candidate
periods from the recurrence of the impact phases, refines each candidate by
Newton's method on ``P^m(φ) - φ`` (``m`` impacts, ``n`` plate cycles) and accepts
the shortest one that is attracting and that the iterates actually approach.
:func:`solve_orbit` is the Newton solve alone, so unstable orbits can be found
and followed in Γ (:func:`continue_orbit`).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from dynsys.model import hybrid as model
from dynsys._validate import (
    ParameterError,
    check_finite,
    check_gamma,
    check_nonnegative_int,
    check_positive,
    check_positive_int,
)
from dynsys.model.hybrid import TWO_PI, reduce_phase, wrap_phase as _wrap
from dynsys.engines.protocol import MapStep, default_engine_name, resolve_engine
from dynsys.model.records import ImpactRecords, Start, Status, multiplier_json
from dynsys.step.impact import impact_law_for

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
    "impact_map",
    "TakeoffStep",
    "takeoff_map",
    "iterate_map",
    "map_jacobian",
    "PeriodicOrbit",
    "find_orbit",
    "solve_orbit",
    "continue_orbit",
    "flight_locked_orbit",
    "flip_branch",
]

MAX_PERIOD_R: int = 64
"""Default period bound of the r > 0 search (:func:`dynsys.orbits.restitution.find_orbit_r`)."""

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
"""Default Newton tolerance on the return-map residual ``|P^m(φ) - φ|``, rad.

The refinement continues to the rounding floor; the orbit is reported as
converged when the final residual is at most this (typically it is ~1e-15)."""

DETECT_TOL: float = 1e-3
"""Acceptance distance (rad): the last recorded impacts lie within this of the
refined orbit (else the slower test with :data:`APPROACH_TOL` applies)."""

NEWTON_MAX_ITER: int = 60
"""Bound on Newton iterations in :func:`solve_orbit`."""

MARGINAL_TOL: float = 1e-6
"""An orbit with ``| |λ| - 1 | <= MARGINAL_TOL`` is reported with status
``"marginal"`` (at a bifurcation: convergence of the iterates is algebraic)."""

CANDIDATE_TOL: float = 0.05
"""Recurrence tolerance (rad) for proposing a candidate period to Newton."""

APPROACH_TOL: float = 0.1
"""A stable orbit whose recorded iterates are farther than :data:`DETECT_TOL`
is still accepted if all of them are within this distance (rad) and the
distance shrinks over the record (slow approach near a bifurcation)."""

CANDIDATE_NEWTON_ITER: int = 20
"""Bound on Newton iterations for a candidate in :func:`find_orbit`."""

_RECORD_EXTRA = 16
_NEWTON_MAX_STEP = 0.5  # rad: damping of Newton steps (the map is 2π-periodic)


OrbitStatus = Status
"""Deprecated alias of :class:`dynsys.model.records.Status` (the one status vocabulary of runs,
orbits and sweeps); kept so that older code keeps working, not part of the public API."""


# -----------------------------------------------------------------------------
# the impact map
# -----------------------------------------------------------------------------


def mapper(engine=None, impact_law=None):
    """(engine, f) with ``f(phase, Γ) -> MapStep`` one step of ``engine``'s impact map.

    ``engine`` is a registry name or an Engine (default: the kernel for the paper's
    model); ``impact_law`` an :class:`dynsys.step.impact.ImpactLaw` (default: the
    engine's own, the paper's inelastic impact).  Every map, solver and locator
    of the orbit layer takes its steps through this, and only through
    ``engine.map_step``.
    """
    eng = resolve_engine(engine)
    if impact_law is None:
        return eng, eng.map_step
    law = impact_law_for(impact_law)

    def f(phase, gamma):
        return eng.map_step(phase, gamma, impact_law=law)

    return eng, f


def impact_map(phase: float, gamma: float, *, engine=None, impact_law=None) -> MapStep:
    """One application of the 1-D impact map (state after an inelastic impact = its phase).

    The collision at ``phase`` is instantaneous if the phase is inside the
    take-off window (Γ sin φ > 1), else the ball sticks until the next take-off
    instant tau_s = arcsin(1/Γ) (Eq. (1)); the flight that follows is the
    paper's Eq. (3)/(10), ending at the landing of Eq. (4)/(11).

    Parameters
    ----------
    phase : float
        Phase of the impact, rad (any real; reduced mod 2π).
    gamma : float
        Γ > 1 (dimensionless).
    engine : str or Engine, optional
        ``"kernel"`` (default for the paper's model): the closed-form step of
        :mod:`dynsys.step` (exact to rounding).  ``"heyoka"``: the step on the
        heyoka flow.  Any :class:`dynsys.engines.protocol.Engine`.
    impact_law : ImpactLaw, optional
        Default: the paper's completely inelastic impact.

    Returns
    -------
    MapStep
        Next phase (mod 2π, rad), cycles elapsed, landing relative velocity (g/ω),
        flight time (rad), stuck flag and the derivatives.
    """
    gamma = check_gamma("gamma", gamma)
    phase = check_finite("phase", phase)
    _, phase = reduce_phase(phase)
    return mapper(engine, impact_law)[1](phase, gamma)


@dataclasses.dataclass(frozen=True, kw_only=True)
class TakeoffStep:
    """One application of the take-off map (result of :func:`takeoff_map`).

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
        The landing in between, as :func:`impact_map` reports the step *from*
        it (its ``stuck`` says whether the landing sticks).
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
    """The take-off map: departure (phase, velocity Γ cos phase) -> next departure.

    The ball leaves the plate at ``phase`` (inside the take-off window, or at
    tau_s) with the plate's velocity, flies (Eq. (3)/(10)), lands, and leaves
    again either at once (landing inside the window) or at the next take-off
    instant tau_s (Eq. (1)).  Same engines as :func:`impact_map`.

    Parameters
    ----------
    phase : float
        Departure phase, rad (reduced mod 2π); must be a departure phase, i.e.
        inside the closed take-off window [tau_s, tau_e].
    gamma : float
        Γ > 1.

    Returns
    -------
    TakeoffStep
    """
    gamma = check_gamma("gamma", gamma)
    phase = check_finite("phase", phase)
    _, phase = reduce_phase(phase)
    tau_s = model.takeoff_phase(gamma)
    if not impact_law_for(impact_law).departs(phase, gamma, tau_s):
        raise ParameterError("phase", phase, "is not a departure phase: outside the take-off window "
                                             f"[{tau_s!r}, {math.pi - tau_s!r}] the ball cannot leave")
    _, f = mapper(engine, impact_law)
    fl = f(phase, gamma)  # departs at once from `phase`
    if not fl.ok:
        return TakeoffStep(ok=False, phase=math.nan, velocity=math.nan, cycles=0, landing=None,
                           landing_phase=math.nan, derivative=math.nan, message=fl.message)
    nxt = f(fl.phase, gamma)
    k_stick = 0
    if nxt.stuck:
        k_stick, _ = model.next_takeoff_split(fl.phase, gamma, tau_s)
    dep = nxt.departure_phase
    return TakeoffStep(ok=nxt.ok, phase=dep, velocity=gamma * math.cos(dep), cycles=fl.cycles + k_stick,
                       landing=nxt, landing_phase=fl.phase, derivative=0.0 if nxt.stuck else fl.derivative,
                       message=nxt.message)


def iterate_map(phase: float, gamma: float, n: int, *, engine=None, impact_law=None) -> list[MapStep]:
    """``n`` successive applications of :func:`impact_map` from ``phase`` (bounded by n).

    Stops early (shorter list, last step ``ok=False``) if a step fails.
    """
    n = check_positive_int("n", n)
    gamma = check_gamma("gamma", gamma)
    _, p = reduce_phase(check_finite("phase", phase))
    return _iterate(mapper(engine, impact_law)[1], p, gamma, n)


def _iterate(f, p, gamma, n):
    out = []
    for _ in range(n):
        st = f(p, gamma)
        out.append(st)
        if not st.ok:
            break
        p = st.phase
    return out


def map_jacobian(steps) -> np.ndarray:
    """2×2 Jacobian of the full (phase, w⁻) impact map over a sequence of steps.

    Each step contributes ``[[a, 0], [b, 0]]`` (a = dφ'/dφ, b = dw⁻'/dφ); the
    product is returned (later steps on the left).  Its eigenvalues are the
    Floquet multipliers ``{0, ∏ a}``.
    """
    J = np.eye(2)
    for st in steps:
        J = np.array([[st.derivative, 0.0], [st.velocity_derivative, 0.0]]) @ J
    return J


# -----------------------------------------------------------------------------
# periodic orbits
# -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class PeriodicOrbit:
    """A periodic orbit of the impact map (or the honest statement that none was found).

    Attributes
    ----------
    gamma : float
        Γ (dimensionless).
    converged : bool
        True if a periodic orbit was found with residual <= tolerance (status
        ``"converged"`` or ``"marginal"``).
    status : Status
        ``CONVERGED``, ``MARGINAL``, ``NOT_CONVERGED``, ``NEWTON_FAILED`` or
        ``RUN_FAILED`` (a string value is converted to the member).
    message : str
        Human-readable explanation (always set when not converged).
    period : int or None
        Motion period T_p in plate cycles T (None if not converged).
    impacts : ImpactRecords
        The collisions of exactly one period, time-ordered, times relative to the
        first one's cycle (cycle 0), rotated so that a sticking collision, if any,
        comes last.  ``flight_duration[0]`` is the flight from the last impact
        (periodicity).  Phases rad, velocities g/ω.
    pattern : str
        One letter per collision, same order: ``S`` sticks, ``I`` instantaneous.
    multipliers : numpy.ndarray
        Floquet multipliers of the full (phase, w⁻) impact map over one period,
        in increasing modulus: ``[0, λ]`` with ``λ = ∏ dφ_{i+1}/dφ_i``.  Real
        (float64) when every multiplier is real, complex otherwise.
    residual : float
        ``|P^m(φ_0) - φ_0|`` wrapped, rad, evaluated with the engine's map.
    engine : str
        The engine whose run and map steps produced every number of the orbit.
    """

    gamma: float
    converged: bool
    status: Status
    message: str = ""
    period: int | None = None
    impacts: ImpactRecords = dataclasses.field(default_factory=ImpactRecords.empty)
    pattern: str = ""
    multipliers: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    residual: float = math.nan
    engine: str = "closed-form"

    def __post_init__(self):
        try:
            object.__setattr__(self, "status", Status(self.status))
        except ValueError:
            raise ParameterError("status", self.status, f"must be one of {[s.value for s in Status]}") from None
        mult = np.asarray(self.multipliers)
        if np.iscomplexobj(mult) and not np.any(mult.imag):
            mult = np.ascontiguousarray(mult.real)  # real multipliers are reported as reals
        object.__setattr__(self, "multipliers", mult)

    @property
    def signature(self) -> str:
        """``"<period>T:<pattern>"``, e.g. ``"2T:IS"``; ``"not-converged"`` otherwise."""
        if not self.converged or self.period is None:
            return "not-converged"
        return f"{self.period}T:{self.pattern}"

    @property
    def impacts_per_period(self) -> int:
        """Number of collisions in one period."""
        return len(self.impacts)

    @property
    def phases(self) -> np.ndarray:
        """Impact phases of one period, rad mod 2π."""
        return self.impacts.phase

    @property
    def multiplier(self) -> float:
        """The nontrivial multiplier λ = ∏ a (NaN if not converged)."""
        return float(self.multipliers[-1].real) if len(self.multipliers) else math.nan

    @property
    def stable(self) -> bool:
        """|λ| < 1 (attracting)."""
        return bool(len(self.multipliers)) and abs(self.multipliers[-1]) < 1.0

    @functools.cached_property
    def classification(self):
        """The paper's case of this orbit (:func:`dynsys.orbits.classification.classify`), computed once.

        Returns
        -------
        dynsys.orbits.classification.Classification
        """
        from dynsys.orbits.classification import classify

        return classify(self)

    @property
    def case(self) -> str:
        """``"I"``-``"IV"`` or ``"other"``: ``self.classification.case``."""
        return self.classification.case

    def to_dict(self, drive=None) -> dict:
        """JSON-ready dict: the object printed by ``dynsys orbit --json``.

        Keys: ``gamma``, ``converged``, ``period`` (plate cycles, or None),
        ``impacts_per_period``, ``pattern``, ``case``, ``phases`` (rad mod 2π),
        ``relative_velocities`` (V⁻ - u, g/ω), ``multipliers`` (floats, or
        ``[re, im]`` pairs when complex), ``signature``, ``residual`` (rad, or
        None), ``status`` (string value), ``message``, ``reason`` (of the
        classification), ``flight_times`` (rad) and ``units``.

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
        return {
            "gamma": self.gamma,
            "converged": bool(self.converged),
            "period": self.period if self.converged else None,
            "impacts_per_period": len(rec) if self.converged else None,
            "pattern": self.pattern if self.converged else None,
            "case": cls.case,
            "phases": rec.phase.tolist(),
            "relative_velocities": rec.v_rel.tolist(),
            "multipliers": [multiplier_json(z) for z in self.multipliers],
            "signature": self.signature,
            "residual": self.residual if math.isfinite(self.residual) else None,
            "status": self.status.value,
            "message": self.message,
            "reason": cls.reason,
            "flight_times": rec.flight_duration.tolist(),
            "engine": self.engine,
            "units": units,
        }


def _canonical_rotation(pattern: str, phases) -> int:
    """Start index of the canonical rotation of a cyclic orbit.

    With sticking collisions: among rotations ending in S, the lexicographically
    smallest pattern (ties: smallest first phase).  Without: the rotation that
    starts at the smallest phase.  Makes signatures independent of where the
    iteration happened to start.
    """
    m = len(pattern)
    best, key = 0, None
    for r in range(m):
        rot = pattern[r:] + pattern[:r]
        if "S" in pattern and rot[-1] != "S":
            continue
        k = (rot, phases[r])
        if key is None or k < key:
            best, key = r, k
    return best


def _build_orbit(gamma, phi0, steps, status, message, residual, engine, f) -> PeriodicOrbit:
    """Assemble a PeriodicOrbit from the m steps starting at impact phase phi0."""
    m = len(steps)
    phases = [phi0] + [st.phase for st in steps[:-1]]
    pattern = "".join("S" if st.stuck else "I" for st in steps)
    r = _canonical_rotation(pattern, phases)
    steps = steps[r:] + steps[:r]
    phases = phases[r:] + phases[:r]
    pattern = pattern[r:] + pattern[:r]
    if r:
        # re-run the chain from the rotated first impact so that the records
        # are one consistent chain and the residual refers to impact 0
        again = _steps_from(f, phases[0], gamma, m)
        if again is not None and "".join("S" if st.stuck else "I" for st in again) == pattern:
            res_again = abs(_wrap(again[-1].phase - phases[0]))
            if res_again <= max(residual, 1e-15) * 4 or res_again <= 1e-14:
                steps = again
                phases = [phases[0]] + [st.phase for st in again[:-1]]
                residual = res_again
    period = int(sum(st.cycles for st in steps))
    # step i goes from impact i to impact i+1; impact i's landing data are in step i-1
    cycle = np.zeros(m, dtype=np.int64)
    for i in range(1, m):
        cycle[i] = cycle[i - 1] + steps[i - 1].cycles
    ph = np.asarray(phases, dtype=float)
    time = cycle * TWO_PI + ph
    w = np.array([steps[i - 1].relative_velocity for i in range(m)])
    u = gamma * np.cos(ph)
    stuck = np.array([st.stuck for st in steps], dtype=bool)
    stick = np.array([st.stick_time for st in steps])
    to_phase = np.array([st.departure_phase for st in steps])
    to_time = time + stick
    flight = np.array([steps[i - 1].flight_time for i in range(m)])
    rec = ImpactRecords(time=time, cycle=cycle, phase=ph, v_ball=u + w, v_plate=u, v_rel=w, stuck=stuck,
                        stick_duration=stick, takeoff_time=to_time, takeoff_phase=to_phase,
                        flight_duration=flight)
    J = map_jacobian(steps)
    mult = np.linalg.eigvals(J).astype(complex)
    mult = mult[np.argsort(np.abs(mult), kind="stable")]
    lam = float(np.prod([st.derivative for st in steps])) + 0.0  # + 0.0: no -0 from 0·(negative)
    # the eigen-solver returns 0 and the (1,1) entry; keep the exactly computed product
    mult = np.array([0.0, lam], dtype=complex) if np.all(np.isfinite(mult)) else mult
    if status == OrbitStatus.CONVERGED and abs(abs(lam) - 1.0) <= MARGINAL_TOL:
        status = OrbitStatus.MARGINAL
        message = (message + "; " if message else "") + (
            f"|λ| = {abs(lam):.9f} is within {MARGINAL_TOL:g} of 1: at a bifurcation")
    converged = status in (OrbitStatus.CONVERGED, OrbitStatus.MARGINAL)
    return PeriodicOrbit(gamma=gamma, converged=converged, status=status, message=message,
                         period=period, impacts=rec, pattern=pattern, multipliers=mult,
                         residual=residual, engine=engine)


def _steps_from(f, phi0, gamma, m):
    steps = _iterate(f, phi0, gamma, m)
    if len(steps) < m or not steps[-1].ok:
        return None
    return steps


def _newton(f, gamma, phi, m, tol, max_iter=None):
    """Newton on F(φ) = wrap(P^m(φ) - φ), to the rounding floor.

    Returns (phi, steps, residual, iterations, message).  Always takes at least
    one step (an orbit with a sticking collision is then exact: F' = -1 and the
    step lands on P^m(φ)), and continues while the residual decreases, so the
    returned residual is the smallest reached; bounded by NEWTON_MAX_ITER.
    """
    if max_iter is None:
        max_iter = NEWTON_MAX_ITER
    best = None  # (res, phi, steps)
    for it in range(max_iter):
        steps = _steps_from(f, phi, gamma, m)
        if steps is None:
            if best is not None:
                break
            return phi, None, math.nan, it, "a map step failed during Newton"
        res = abs(_wrap(steps[-1].phase - phi))
        if best is not None and res >= best[0] and best[0] <= tol:
            break  # rounding floor reached
        if best is None or res < best[0]:
            best = (res, phi, steps)
        if res == 0.0:
            break
        r = _wrap(steps[-1].phase - phi)
        lam = math.prod(st.derivative for st in steps)
        denom = lam - 1.0
        if not math.isfinite(denom) or denom == 0.0:
            return best[1], best[2], best[0], it, f"Newton derivative λ-1 = {denom!r} unusable"
        dphi = -r / denom
        if abs(dphi) > _NEWTON_MAX_STEP:
            dphi = math.copysign(_NEWTON_MAX_STEP, dphi)
        _, new = reduce_phase(phi + dphi)
        if new == phi:
            break
        phi = new
    else:
        if best[0] > tol:
            return best[1], best[2], best[0], max_iter, f"Newton bound of {max_iter} iterations reached"
    return best[1], best[2], best[0], it, ""


def solve_orbit(gamma: float, phase_guess: float, period: int, n_impacts: int, *,
                tol: float = ORBIT_TOL, engine=None, impact_law=None) -> PeriodicOrbit:
    """Solve ``P^m(φ) = φ`` (m = ``n_impacts``, spanning ``period`` plate cycles) by Newton.

    Finds stable and unstable orbits alike (no iteration of the dynamics), so
    families can be followed through their bifurcations (:func:`continue_orbit`).
    Newton steps are damped to at most 0.5 rad and bounded by
    :data:`NEWTON_MAX_ITER`; the map is ``engine``'s (:func:`impact_map`), and the
    orbit records that engine.

    Parameters
    ----------
    gamma : float
        Γ > 1.
    phase_guess : float
        Guess for the phase of one impact of the orbit, rad.
    period : int
        Motion period n, plate cycles (the orbit must span exactly n cycles).
    n_impacts : int
        Collisions per period m.
    tol : float, default :data:`ORBIT_TOL` (1e-11)
        Accepted residual |P^m(φ) - φ|, rad.
    engine, impact_law
        See :func:`impact_map`.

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
    eng, f = mapper(engine, impact_law)
    return _solve(f, eng.name, gamma, phase_guess, period, n_impacts, tol)


def _solve(f, name, gamma, phase_guess, period, n_impacts, tol, max_iter=None):
    _, phi = reduce_phase(phase_guess)
    phi, steps, res, it, msg = _newton(f, gamma, phi, n_impacts, tol, max_iter)
    if steps is None or msg or not res <= tol:
        return PeriodicOrbit(gamma=gamma, converged=False, status=OrbitStatus.NEWTON_FAILED,
                             message=msg or f"residual {res:.3g} rad > tol {tol:g}", residual=res, engine=name)
    cyc = sum(st.cycles for st in steps)
    if cyc != period:
        return PeriodicOrbit(gamma=gamma, converged=False, status=OrbitStatus.NEWTON_FAILED,
                             message=f"Newton converged to an orbit of {n_impacts} impacts spanning {cyc} "
                                     f"cycles, not {period}", residual=res, engine=name)
    mp = _minimal_period(phi, steps, tol)
    if mp < n_impacts:
        return PeriodicOrbit(gamma=gamma, converged=False, status=OrbitStatus.NEWTON_FAILED,
                             message=f"Newton converged to an orbit of minimal period {mp} impacts "
                                     f"(asked for {n_impacts})", residual=res, engine=name)
    return _build_orbit(gamma, phi, steps, OrbitStatus.CONVERGED, f"Newton: {it} iterations", res, name, f)


def _minimal_period(phi0, steps, tol) -> int:
    m = len(steps)
    phases = [phi0] + [st.phase for st in steps[:-1]]
    for d in range(1, m):
        if m % d == 0 and all(abs(_wrap(phases[(i + d) % m] - phases[i])) <= 1e3 * max(tol, 1e-13)
                              for i in range(m)):
            return d
    return m


def _as_start(start) -> Start:
    if start is None:
        return Start()
    if isinstance(start, Start):
        return start
    return Start(phase=check_finite("start", start))


def find_orbit(gamma: float, *, max_period: int | None = None, transient: int = TRANSIENT,
               tol: float = ORBIT_TOL, start=None, engine=None, impact_law=None,
               period_limit: int | None = None, effects=None) -> PeriodicOrbit:
    """The attracting periodic orbit reached from ``start``, or an honest "not converged".

    Procedure (every loop bounded):

    1. run the engine for ``transient`` impacts (or only one of the shorter
       :data:`SETTLE_TRANSIENTS` if the recorded motion is then already periodic
       to :data:`SETTLED_TOL`: the longer transient could change nothing), then record
       ``2·(max_period + 1) + 16`` more (each take-off window holds at most one
       departure, so a period of n cycles has at most n impacts);
    2. for every m (impacts per period) whose last recorded phases recur after m
       impacts to within :data:`CANDIDATE_TOL` with a constant number
       n <= max_period of cycles, in increasing m: Newton on ``P^m(φ) - φ`` from
       the last recorded impact (at most :data:`CANDIDATE_NEWTON_ITER`
       iterations); a hit of shorter minimal period is reduced to it, and
       multiples of a failed m that recur no better are skipped;
    3. accept the first orbit that (a) has residual <= ``tol``, (b) is attracting,
       |λ| <= 1 + :data:`MARGINAL_TOL`, and (c) is where the iterates go: the last
       recorded impacts lie within :data:`DETECT_TOL` of it, or all recorded
       impacts lie within :data:`APPROACH_TOL` and their distance shrinks.

    Near a bifurcation (|λ| -> 1) the iterates approach slowly (algebraically at
    the bifurcation itself); (c) still accepts the orbit, Newton returns it to
    full precision, and status ``"marginal"`` flags |λ| within MARGINAL_TOL of 1.
    Just past a flip the accepted orbit can be the marginally unstable parent
    (λ slightly below -1): its period-doubled orbit is then solved for and
    reported instead.  Chaotic motion, or a period > ``max_period`` (long-period
    windows, intermittency below a fold), never yields a short period: an
    unstable orbit found by Newton is rejected by (b), a ghost by (a) or (c);
    the result is ``converged=False`` with status ``"not-converged"`` and a
    message listing what was rejected.

    4. if nothing was accepted, the period bound is doubled (fresh run with a
       longer record) up to ``period_limit``; the message says which bound ended
       the search.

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
        ``max_period`` itself (an explicit bound is kept: no doubling).
    transient : int, default :data:`TRANSIENT` (3000)
        Impacts discarded before detection.
    tol : float, default :data:`ORBIT_TOL` (1e-11)
        Residual accepted for the refined orbit, rad.
    start : float or Start, optional
        Initial phase (ball at rest on the plate) or a :class:`dynsys.Start`;
        default at rest at phase 0.
    engine : str or Engine, optional
        Engine of the transient run *and* of the Newton refinement and
        multipliers (default: the kernel for the paper's model); the orbit records it.
    impact_law : ImpactLaw, optional
        Default: the paper's completely inelastic impact.
    effects : Effects, optional
        The model's effects (default: the paper's).  Restitution r > 0 makes the
        map 2-D: the search is :func:`dynsys.orbits.restitution.find_orbit_r`
        (its result carries both multipliers and marks chattering); with drag as
        well its steps and Jacobians are heyoka's (``HeyokaEngine.map_step``).
        Drag has no closed form: the engine is heyoka built with the drag term.

    Returns
    -------
    PeriodicOrbit
        (:class:`dynsys.orbits.restitution.RestitutionOrbit` for r > 0.)
    """
    gamma = check_gamma("gamma", gamma)
    if effects is not None and not effects.is_paper:
        if effects.restitution > 0.0:
            from dynsys.orbits.restitution import find_orbit_r

            kw = {} if transient == TRANSIENT else {"transient": transient}
            if effects.drag is not None:
                # no closed form: the 2-D map's steps and Jacobians are heyoka's (map_step, r > 0)
                eng = resolve_engine("heyoka" if engine is None else engine, effects)
                orb = find_orbit_r(gamma, effects.restitution, max_period=max_period or MAX_PERIOD_R,
                                   start=_as_start(start), tol=tol, engine=eng, **kw)
                return dataclasses.replace(orb, engine=eng.name)
            return find_orbit_r(gamma, effects.restitution, max_period=max_period or MAX_PERIOD_R, start=start,
                                tol=tol, **kw)
        engine = resolve_engine("heyoka" if engine is None else engine, effects)
    if period_limit is None:
        period_limit = MAX_PERIOD_LIMIT if max_period is None else max_period
    max_period = MAX_PERIOD if max_period is None else check_positive_int("max_period", max_period)
    period_limit = max(check_positive_int("period_limit", period_limit), max_period)
    transient = check_nonnegative_int("transient", transient)
    tol = check_positive("tol", tol)
    st = _as_start(start)
    eng, f = mapper(engine, impact_law)
    law = None if impact_law is None else impact_law_for(impact_law)
    cap = max_period
    while True:  # bounded: the cap doubles up to period_limit
        orb = _find_within(eng, f, law, gamma, cap, transient, tol, st)
        if orb.converged or orb.status == OrbitStatus.RUN_FAILED:
            if cap > max_period:
                orb = dataclasses.replace(orb, message=orb.message + f"; found after raising the period bound "
                                                                     f"from {max_period} to {cap} plate cycles")
            return orb
        if cap >= period_limit:
            bound = ("period_limit" if period_limit > max_period else "max_period")
            return dataclasses.replace(orb, message=orb.message + f"; the search ended at its bound {bound} = "
                                                                 f"{period_limit} plate cycles")
        cap = min(2 * cap, period_limit)


SETTLE_TRANSIENTS: tuple[int, ...] = (64, 512)
"""Shorter transients tried first by :func:`find_orbit` (impacts): if the motion
recorded after one is periodic to :data:`SETTLED_TOL`, the full transient is not
run (|λ| = 0.9 settles to 1e-13 within ~300 impacts, a sticking orbit at once)."""

SETTLED_TOL: float = 1e-13
"""Recurrence (rad) below which recorded impacts count as periodic to rounding."""


def _run(eng, law, gamma, n, transient, st):
    kw = {} if law is None else {"impact_law": law}
    return eng.run(gamma, n_impacts=n, transient=transient, start=st, **kw)


def periodic_to_rounding(phases, cycles, max_impacts: int) -> bool:
    """Do the recorded impacts repeat after some m <= ``max_impacts`` impacts to :data:`SETTLED_TOL`?

    ``cycles`` (the impacts' plate cycles) must then also advance by a constant
    number per m impacts.  Used to cut transients short: a state periodic to
    rounding is where a longer transient would end as well.
    """
    N = len(phases)
    for m in range(1, min(max_impacts, N // 2) + 1):
        if all(abs(_wrap(phases[i + m] - phases[i])) <= SETTLED_TOL for i in range(N - m)) and \
                len({int(cycles[i + m] - cycles[i]) for i in range(N - m)}) == 1:
            return True
    return False


def _find_within(eng, f, law, gamma, max_period, transient, tol, st) -> PeriodicOrbit:
    """Steps 1-3 of :func:`find_orbit` with one period bound."""
    engine = eng.name
    n_rec = 2 * (max_period + 1) + _RECORD_EXTRA
    res = None
    for short in SETTLE_TRANSIENTS:
        if short >= transient:
            break
        r = _run(eng, law, gamma, n_rec, short, st)
        if not r.ok:
            break
        if periodic_to_rounding(r.impacts.phase, r.impacts.cycle, max_period):
            res, transient = r, short
            break
    if res is None:
        res = _run(eng, law, gamma, n_rec, transient, st)
    fallback = ""
    fallback_name = default_engine_name()
    if not res.ok and engine != fallback_name:
        # an integrating engine can miss landings whose gap stays below its absolute
        # tolerance (heyoka at Γ -> 1⁺, flights ~1e-4 rad); the default (closed-form)
        # engine brackets every landing.  The whole search is then that engine's,
        # and the result says so.
        fallback = f"{engine} run failed ({res.message}); the search was repeated with the {fallback_name} engine; "
        eng, f = mapper(fallback_name, law)
        engine = eng.name
        res = _run(eng, law, gamma, n_rec, transient, st)
    if not res.ok:
        return PeriodicOrbit(gamma=gamma, converged=False, status=OrbitStatus.RUN_FAILED,
                             message=f"{fallback}engine run failed: {res.message}", engine=engine)
    rec = res.impacts
    ph = rec.phase
    cyc = rec.cycle
    N = len(ph)
    rejected = []
    tried = set()
    failed = {}  # m -> recurrence distance of candidates whose Newton failed
    for m in range(1, max_period + 1):
        # compare the last block of phases with the block m impacts earlier
        span = min(N - m, max(2 * m, 8))
        if span <= 0:
            break
        i0 = N - m - span
        d = max(abs(_wrap(ph[i + m] - ph[i])) for i in range(i0, N - m))
        ncyc = {int(cyc[i + m] - cyc[i]) for i in range(i0, N - m)}
        if d > CANDIDATE_TOL or len(ncyc) != 1:
            continue
        # a multiple of a failed candidate that recurs no better is the same
        # ghost (e.g. the slow passage near a fold): do not chase it again
        if any(m % f == 0 and d >= 0.5 * df for f, df in failed.items()):
            continue
        n = ncyc.pop()
        if n > max_period:
            break
        phi0 = float(ph[-1])
        # candidates are close to their orbit: a Newton that needs more than
        # CANDIDATE_NEWTON_ITER steps is chasing a ghost (e.g. near a fold)
        _, steps, resid, _, msg = _newton(f, gamma, phi0, m, tol, CANDIDATE_NEWTON_ITER)
        if steps is None or msg or not resid <= tol:
            rejected.append(f"m={m}: {msg or f'residual {resid:.2g}'}")
            failed[m] = d
            continue
        # Newton may land on an orbit of shorter minimal period (e.g. a slowly
        # approached period-1 orbit seen as period 2 near a flip): use that one
        mp = _minimal_period(steps[-1].phase, steps, tol)
        m_eff = mp
        n_eff = sum(st.cycles for st in steps[:mp])
        if (m_eff, n_eff) in tried:
            continue
        tried.add((m_eff, n_eff))
        orb = _solve(f, engine, gamma, phi0, n_eff, m_eff, tol)
        if not orb.converged:
            rejected.append(f"m={m_eff}: {orb.message}")
            continue
        lam = abs(orb.multipliers[-1])
        if lam > 1.0 + MARGINAL_TOL:
            rejected.append(f"{orb.signature} unstable (|λ| = {lam:.4g})")
            continue
        # (d) the iterates are at the orbit, or demonstrably approaching it
        dist = np.array([min(abs(_wrap(p - q)) for q in orb.phases) for p in ph])
        last = float(dist[-m_eff:].max())
        first = float(dist[:m_eff].max())
        if last <= DETECT_TOL:
            note = f"iterates within {last:.2g} rad"
        elif dist.max() <= APPROACH_TOL and last < first:
            note = (f"iterates still {last:.2g} rad away but approaching (from {first:.2g} over {N} impacts; "
                    f"slow convergence, |λ| = {lam:.6f})")
        else:
            rejected.append(f"{orb.signature}: iterates {last:.2g} rad away and not approaching")
            continue
        if orb.multiplier < -1.0 and 2 * n_eff <= max_period:
            # just past a flip (|λ| - 1 <= MARGINAL_TOL): the attractor is the
            # period-doubled orbit of width ~sqrt(Γ - Γ_flip), which the
            # iterates cannot yet resolve from the marginal fixed point
            doubled = _doubled_orbit(f, engine, gamma, orb, n_eff, m_eff, tol)
            if doubled is not None:
                orb = doubled
                note += "; the period-m orbit is marginally unstable (λ < -1): its period-doubled orbit is reported"
        msg = f"{fallback}attracting orbit after {transient} transient impacts; {orb.message}; {note}"
        if orb.status != OrbitStatus.CONVERGED:
            msg += "; " + orb.message.split("; ")[-1]
        return dataclasses.replace(orb, message=msg, engine=engine)
    why = "; ".join(rejected[:4])
    return PeriodicOrbit(gamma=gamma, converged=False, status=OrbitStatus.NOT_CONVERGED,
                         message=f"{fallback}not converged: chaotic or period > {max_period} plate cycles "
                                 f"(after {transient} transient impacts)" + (f"; rejected: {why}" if why else ""),
                         engine=engine)


def _doubled_orbit(f, engine, gamma, orb, n, m, tol):
    """The stable period-2m orbit next to a marginally unstable (λ < -1) period-m orbit, or None."""
    for off in (1e-4, 1e-3, 1e-2):
        for sgn in (1.0, -1.0):
            d = _solve(f, engine, gamma, float(orb.phases[0]) + sgn * off, 2 * n, 2 * m, tol)
            if d.converged and abs(d.multipliers[-1]) <= 1.0 + MARGINAL_TOL:
                return d
    return None


def continue_orbit(orbit: PeriodicOrbit, gammas, *, tol: float = ORBIT_TOL, engine=None,
                   impact_law=None) -> list[PeriodicOrbit]:
    """Follow an orbit family in Γ by natural-parameter continuation.

    Each solve starts from the previous solution's first phase (same period and
    number of impacts).  Stops at the first Γ where Newton fails or the
    collision pattern changes (a sticking/instantaneous switch is a bifurcation
    of the family); the list holds the orbits solved up to there.
    """
    if not isinstance(orbit, PeriodicOrbit) or not orbit.converged:
        raise ParameterError("orbit", orbit, "must be a converged PeriodicOrbit")
    out = []
    prev = orbit
    for g in gammas:
        nxt = solve_orbit(g, float(prev.phases[0]), prev.period, prev.impacts_per_period, tol=tol,
                          engine=engine if engine is not None else orbit.engine, impact_law=impact_law)
        if not nxt.converged or nxt.pattern != prev.pattern:
            break
        out.append(nxt)
        prev = nxt
    return out


# -----------------------------------------------------------------------------
# closed forms (test oracles; derivations in docs/orbits.md)
# -----------------------------------------------------------------------------


def orbit_conditioning(orbit: PeriodicOrbit, *, engine=None) -> float:
    """How much a landing's error can grow within one period of ``orbit`` (dimensionless).

    The largest product of |dφ'/dφ| (:func:`impact_map` derivatives, rad/rad) over
    consecutive impacts of the period since the last stick; a stick resets it (the
    take-off phase tau_s does not depend on the landing).  Two double-precision
    engines can agree on the orbit's phases only to about this times a few ulp of a
    landing time (``docs/orbits.md``, ``studies/orbit_agreement.py``).  1 for an orbit
    whose every impact sticks.
    """
    prod, best = 1.0, 1.0
    # twice round: a run of instantaneous impacts may wrap past the period's end
    for p in list(orbit.phases) * 2:
        st = impact_map(float(p), orbit.gamma, engine=engine)
        prod = 1.0 if st.stuck else prod * abs(st.derivative)
        best = max(best, prod)
    return best


def flight_locked_orbit(gamma: float, n: int = 1) -> dict:
    """Closed form of the flight-locked period-n orbit (one instantaneous impact per n cycles).

    The flight lasts exactly 2πn: ``Γ cos φ* = nπ``, ``w⁻ = -2nπ`` and
    ``λ = 1 - sqrt(Γ² - n²π²)``; it exists for Γ >= Γ_cn = sqrt(n²π² + 1).

    Returns
    -------
    dict
        ``phase`` (rad), ``relative_velocity`` (g/ω), ``multiplier``.
    """
    gamma = check_gamma("gamma", gamma)
    n = check_positive_int("n", n)
    c = n * math.pi
    if gamma * gamma < c * c + 1.0:
        raise ParameterError("gamma", gamma, f"the flight-locked period-{n} orbit needs Γ >= sqrt(n²π²+1)")
    return {"phase": math.acos(c / gamma), "relative_velocity": -2.0 * c,
            "multiplier": 1.0 - math.sqrt(gamma * gamma - c * c)}


def flip_branch(delta: float, n: int = 1) -> dict:
    """Closed form (parametrised by δ) of the period-2n orbit born at the flip of the flight-locked period-n orbit.

    Two instantaneous impacts at ``φ̄ ∓ δ/2`` with flights ``L + δ`` and
    ``L - δ`` (``L = 2πn``).  Because ``sin(φ + L ± δ) = sin(φ ± δ)``, the two
    landing conditions h = 0 (Eq. (3)/(10)) are linear in ``c = Γ cos φ̄`` and
    ``s = Γ sin φ̄`` for fixed δ::

        2L cos(δ/2) c + 2δ sin(δ/2) s = L² + δ²
        (2δ cos(δ/2) - 4 sin(δ/2)) c + 2L sin(δ/2) s = 2Lδ

    so Γ = sqrt(c² + s²) and φ̄ = atan2(s, c).  As δ -> 0, c -> nπ, s -> 2 and
    Γ -> sqrt(n²π² + 4), the flip point.  The multiplier is the product of the two
    map derivatives Δ(1 - Γ sin φ)/(-w⁻).  Valid (as an orbit of the dynamics)
    while both landings stay inside the take-off window and are first landings;
    the lower landing reaches the take-off phase at the onset of sticking, where
    the multiplier passes through 0.

    Parameters
    ----------
    delta : float
        Half the difference of the two flight times, rad (δ != 0).
    n : int, default 1
        Band: the parent orbit has one impact every n plate cycles.

    Returns
    -------
    dict
        ``gamma``, ``phases`` (φ̄ - δ/2, φ̄ + δ/2; rad), ``flights`` (L + δ from
        the first, L - δ from the second; rad), ``relative_velocities`` (landing
        w⁻ at the two impacts, same order as ``phases``; g/ω), ``multiplier``,
        ``excess_low`` (Γ sin(φ̄ - δ/2) - 1: zero at the onset of sticking).
    """
    delta = check_finite("delta", delta)
    n = check_positive_int("n", n)
    if delta == 0.0:
        raise ParameterError("delta", delta, "must be != 0 (δ = 0 is the flip point itself)")
    L = TWO_PI * n
    ch, sh = math.cos(0.5 * delta), math.sin(0.5 * delta)
    a11, a12, b1 = 2 * L * ch, 2 * delta * sh, L * L + delta * delta
    # 2δ cos(δ/2) - 4 sin(δ/2) = -4 (sin x - x cos x), x = δ/2, is O(δ³): series for small δ
    x = 0.5 * delta
    if abs(x) < 0.1:
        # sin x - x cos x = x³/3 - x⁵/30 + x⁷/840 - x⁹/45360 + x¹¹/3991680
        x2 = x * x
        smc = x * x2 * (1 / 3 - x2 * (1 / 30 - x2 * (1 / 840 - x2 * (1 / 45360 - x2 / 3991680))))
    else:
        smc = math.sin(x) - x * math.cos(x)
    a21, a22, b2 = -4.0 * smc, 2 * L * sh, 2 * L * delta
    det = a11 * a22 - a12 * a21
    c = (b1 * a22 - a12 * b2) / det
    s = (a11 * b2 - a21 * b1) / det
    gamma = math.hypot(c, s)
    phib = math.atan2(s, c)
    p1, p2 = phib - 0.5 * delta, phib + 0.5 * delta
    d1, d2 = L + delta, L - delta
    w1 = gamma * math.cos(p1) - d1 - gamma * math.cos(p2)  # landing at p2 after flight d1
    w2 = gamma * math.cos(p2) - d2 - gamma * math.cos(p1)  # landing at p1 after flight d2
    a1 = d1 * (1 - gamma * math.sin(p1)) / (-w1)
    a2 = d2 * (1 - gamma * math.sin(p2)) / (-w2)
    return {"gamma": gamma, "phases": (p1, p2), "flights": (d1, d2), "relative_velocities": (w2, w1),
            "multiplier": a1 * a2, "excess_low": s * ch - c * sh - 1.0}
