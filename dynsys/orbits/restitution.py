"""The ball with restitution r > 0: the 2-D impact map, runs with chattering, orbits, cascade, Lyapunov.

Model (dimensionless; phase tau = ω t in rad, plate Γ sin tau, gravity -1,
lengths g/ω², velocities g/ω; Luck & Mehta, PRE 48, 3988 (1993)): between
impacts the ball flies freely (the paper's Eqs. (3)/(10)); at an impact the
relative velocity ``w = v - Γ cos tau`` obeys ``w⁺ = -r w⁻``.  r = 0 is the
paper's completely inelastic ball (Miao, Sui & Wei, PRE 63, 031304 (2001)).

The map
-------
The state just before an impact is (φ_i, w⁻_i); one step of the map gives
(φ_{i+1}, w⁻_{i+1}).  A step is one of (its letter in orbit patterns):

* ``I``: the ball rebounds with ``w⁺ = -r w⁻`` (or leaves with the plate inside the
  take-off window, Γ sin φ > 1) and flies to the next impact;
* ``C``: the impact is outside the window and its hops chatter: they accumulate
  (rule and bound in :mod:`dynsys.model.chatter`) before the next take-off
  instant tau_s; the ball sticks, takes off at tau_s (Eq. (1)) and flies;
* ``S``: it sticks at once (w⁺ = 0 outside the window: r = 0, or a grazing landing).

The exact Jacobian of an ``I`` step (derivation in docs/restitution.md): with
the departure ``w0 = -r w⁻``, flight time Δ, landing velocity ``w' = w⁻_{i+1}``,
``a0 = Γ sin φ - 1`` and ``a1 = Γ sin(φ+Δ) - 1``, implicit differentiation of
the landing condition ``h(Δ; φ, w0) = 0`` gives

    ∂φ'/∂φ  = (w0 + a0 Δ)/w'              ∂φ'/∂w⁻ = r Δ / w'
    ∂w'/∂φ  = Γ(sin(φ+Δ) - sin φ) + a1 (∂φ'/∂φ - 1)
    ∂w'/∂w⁻ = -r (1 - a1 Δ / w')

and ``det J = r² w⁻_i / w⁻_{i+1}`` (Lyapunov sum 2 ln r per impact).  ``C`` and
``S`` steps end at tau_s whatever the input: their Jacobian is zero.

The flight itself is the closed-form :class:`dynsys.step.flight.Flight`; all
calls go through one adapter, ``_fly`` (one adapter, so the engine behind it can change).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from scipy.optimize import brentq

from dynsys._validate import ParameterError, check_finite, check_positive_int
from dynsys.config.effects import Effects
from dynsys.engines.protocol import MapStep, failed_step
from dynsys.step.kernel import derivatives
from dynsys.model.chatter import CHATTER_TOL, MAX_CHATTER_IMPACTS, HopSequence, follow_hops
from dynsys.step.flight import Flight, find_landing
from dynsys.model.hybrid import (TWO_PI, departs_immediately, next_takeoff_split,
                                 reduce_phase, takeoff_phase)
from dynsys.model.records import Start, Status

__all__ = [
    "KIND_LETTERS",
    "RestitutionStep",
    "restitution_step",
    "RestitutionRun",
    "run_restitution",
    "RestitutionOrbit",
    "solve_orbit_r",
    "find_orbit_r",
    "period_n_orbit",
    "saddle_node_gamma",
    "flip_gamma",
    "CascadePoint",
    "RestitutionCascade",
    "cascade_r",
    "Lyapunov",
    "lyapunov_exponents",
    "attractor_diagram",
    "diagram_start",
]

KIND_LETTERS = {"I": "rebounds (or leaves with the plate) and flies", "C": "chatters, sticks, takes off at tau_s",
                "S": "sticks at once, takes off at tau_s"}
"""Letters of a step (orbit patterns).  Run records also use ``c``: an exact hop inside a chatter."""

NEWTON_MAX_ITER: int = 40
"""Bound on Newton iterations for a periodic orbit."""
ORBIT_TOL: float = 1e-12
"""Residual tolerance of a periodic orbit (rad for the phase; g/ω, relative above 1 g/ω, for the velocity)."""
ROOT_XTOL: float = 1e-13
"""Bracket width (in Γ) at which a flip is located."""
MAX_CASCADE_LEVEL: int = 8
"""Bound on period doublings followed by :func:`cascade_r` (period 2^8)."""
MAX_SCAN_STEPS: int = 2000
"""Bound on the Γ steps of one bracketing scan in :func:`cascade_r`."""


def _check_r(r) -> float:
    """Validated restitution (the one rule lives in :class:`Effects`)."""
    return Effects(restitution=r).restitution


# -----------------------------------------------------------------------------
# the flight adapter (the one place this module calls the flight solver)
# -----------------------------------------------------------------------------


def _fly(gamma: float, tau0: float, w0: float, tau_s: float, h0: float = 0.0):
    """Flight from absolute phase ``tau0`` (rad) with gap h0 (g/ω²) and relative velocity w0 (g/ω).

    Returns ``(ok, duration, w_landing, message)``: flight time (rad) and landing
    relative velocity (g/ω, <= 0).
    """
    _, ph = reduce_phase(tau0)
    land = find_landing(Flight(gamma, ph, h0, w0), tau_s)
    return land.ok, land.duration, land.relative_velocity, land.message


# -----------------------------------------------------------------------------
# one step of the map
# -----------------------------------------------------------------------------


def _jacobian(gamma: float, r: float, dep: float, w0: float, delta: float, w1: float):
    """(∂φ'/∂φ, ∂φ'/∂w⁻, ∂w'/∂φ, ∂w'/∂w⁻) of an instantaneous step (module docstring).

    The formulas are the one step's (:func:`dynsys.step.kernel.derivatives`); only
    the grazing convention (w⁻' = 0: the landing time is not differentiable) is set here.
    """
    if w1 == 0.0:
        inf = math.inf
        return inf, inf, math.nan, math.nan
    a, b, aw, bw = derivatives(gamma, dep, delta, w1, w0, r)
    return a, aw, b, bw


@dataclasses.dataclass(frozen=True)
class RestitutionStep:
    """One step of the r > 0 impact map (:func:`restitution_step`).

    Attributes
    ----------
    step : MapStep
        Phase, cycles, velocity, flight time and the 2×2 Jacobian (``step.jacobian``).
    kind : str
        ``"I"``, ``"C"`` or ``"S"`` (:data:`KIND_LETTERS`).
    hops : HopSequence or None
        For ``"C"``: the exact hops of the chatter, its accumulation phase (absolute,
        relative to the input's cycle) and error bound.
    """

    step: MapStep
    kind: str
    hops: HopSequence | None = None

    @property
    def ok(self) -> bool:
        return self.step.ok


def _instant(gamma, r, ph, w0, tau_s, k_dep=0, kind="I", hops=None, stick=0.0, dep=None, w_minus=None):
    """A step departing at ``dep`` (default ``ph``) with w0; Jacobian zero after sticking."""
    stuck = kind != "I"
    dep = ph if dep is None else dep
    ok, dur, w1, msg = _fly(gamma, dep, w0, tau_s)
    if not ok:
        return RestitutionStep(failed_step(msg, stuck=stuck, stick_time=stick, departure_phase=dep), kind, hops)
    k1, nxt = reduce_phase(dep + dur)
    if stuck:
        d = (0.0, 0.0, 0.0, 0.0)
    else:
        d = _jacobian(gamma, r, dep, w0, dur, w1)
    st = MapStep(ok=True, phase=nxt, cycles=k_dep + k1, relative_velocity=w1, flight_time=dur, stuck=stuck,
                 stick_time=stick, departure_phase=dep, derivative=d[0], velocity_derivative=d[2],
                 derivative_w=d[1], velocity_derivative_w=d[3], message="grazing landing" if w1 == 0.0 else "")
    return RestitutionStep(st, kind, hops)


def _scan(gamma, r, ph, w_minus, tau_s, tol, max_chatter):
    """(HopSequence, k_takeoff, tau_s) of the hops after an impact outside the window."""
    k, ts = next_takeoff_split(ph, gamma, tau_s)
    takeoff = k * TWO_PI + ts

    def hop(t, w0):
        return _fly(gamma, t, w0, tau_s)

    return follow_hops(hop, ph, w_minus, gamma, r, takeoff, tol=tol, max_impacts=max_chatter), k, ts


def restitution_step(phase: float, w_minus: float, gamma: float, r: float, *, tau_s: float | None = None,
                     tol: float = CHATTER_TOL, max_chatter: int = MAX_CHATTER_IMPACTS) -> RestitutionStep:
    """One step (φ_i, w⁻_i) -> (φ_{i+1}, w⁻_{i+1}) of the impact map with restitution r.

    Parameters
    ----------
    phase : float
        Impact phase φ_i, rad (reduced to [0, 2π); ``cycles`` counts from its cycle).
    w_minus : float
        Landing relative velocity w⁻_i <= 0, g/ω.
    gamma : float
        Γ > 1.
    r : float
        Restitution in [0, 1).
    tau_s : float, optional
        Take-off phase (computed from Γ if omitted).
    tol : float
        Chatter error bound accepted (rad), :data:`dynsys.model.chatter.CHATTER_TOL`.
    max_chatter : int
        Bound on exact hops in one chatter; reaching it gives ``ok=False``.

    Returns
    -------
    RestitutionStep
    """
    if not (0.0 <= r < 1.0):  # the cheap form of Effects' rule (hot path)
        _check_r(r)
    if tau_s is None:
        tau_s = takeoff_phase(gamma)
    _, ph = reduce_phase(phase)
    w_plus = -r * w_minus
    if departs_immediately(ph, gamma, tau_s):
        return _instant(gamma, r, ph, w_plus, tau_s)
    if w_plus > 0.0:
        seq, k, ts = _scan(gamma, r, ph, w_minus, tau_s, tol, max_chatter)
        if seq.outcome == "left":
            dur, w1 = seq.durations[0], seq.velocities[0]
            k1, nxt = reduce_phase(ph + dur)
            d = _jacobian(gamma, r, ph, w_plus, dur, w1)
            st = MapStep(ok=True, phase=nxt, cycles=k1, relative_velocity=w1, flight_time=dur, stuck=False,
                         stick_time=0.0, departure_phase=ph, derivative=d[0], velocity_derivative=d[2],
                         derivative_w=d[1], velocity_derivative_w=d[3])
            return RestitutionStep(st, "I", None)
        if seq.outcome != "chatter":
            return RestitutionStep(failed_step(seq.message), "C", seq)
        stick = k * TWO_PI + ts - seq.accumulation_phase
        return _instant(gamma, r, ph, 0.0, tau_s, k_dep=k, kind="C", hops=seq, stick=stick, dep=ts)
    k, ts = next_takeoff_split(ph, gamma, tau_s)
    return _instant(gamma, r, ph, 0.0, tau_s, k_dep=k, kind="S", stick=(k * TWO_PI - ph) + ts, dep=ts)


def _engine_step(engine, phase: float, w_minus: float, gamma: float) -> RestitutionStep:
    """One step of the map on an engine's ``map_step`` (its impact law, its flights: e.g.
    heyoka with restitution and drag, where no closed form exists).  The letter is read
    from the step: not stuck ``I``, stuck after a chatter (message ``"chatter"``) ``C``,
    else ``S``."""
    st = engine.map_step(phase, gamma, relative_velocity=w_minus)
    kind = "I" if not st.stuck else ("C" if st.message == "chatter" else "S")
    return RestitutionStep(st, kind, None)


def _step(gamma, r, ph, w, tau_s, tol=CHATTER_TOL, engine=None) -> RestitutionStep:
    """The map step: the closed-form :func:`restitution_step`, or ``engine``'s."""
    if engine is None:
        return restitution_step(ph, w, gamma, r, tau_s=tau_s, tol=tol)
    return _engine_step(engine, ph, w, gamma)


def _first_impact(gamma: float, start: Start, tau_s: float, engine=None):
    """(ok, cycle, phase, w⁻, message) of the first impact from ``start`` (rad, g/ω)."""
    if engine is not None:
        res = engine.run(gamma, n_impacts=1, start=start)
        if not res.ok or len(res.impacts) == 0:
            return False, 0, math.nan, math.nan, res.message or f"{engine.name} run recorded no impact"
        rec = res.impacts
        return True, int(rec.cycle[0]), float(rec.phase[0]), float(rec.v_rel[0]), ""
    k0, p0 = reduce_phase(start.phase)
    if start.height is not None and start.height == 0.0 and start.velocity < 0.0:
        return True, k0, p0, start.velocity, ""
    if start.height is None or (start.height == 0.0 and start.velocity == 0.0):
        if departs_immediately(p0, gamma, tau_s):
            dep, kd = p0, k0
        else:
            k, dep = next_takeoff_split(p0, gamma, tau_s)
            kd = k0 + k
        h0, w0 = 0.0, 0.0
    else:
        dep, kd, h0, w0 = p0, k0, start.height, start.velocity
    ok, dur, w1, msg = _fly(gamma, dep, w0, tau_s, h0)
    if not ok:
        return False, 0, math.nan, math.nan, msg
    k1, ph = reduce_phase(dep + dur)
    return True, kd + k1, ph, w1, ""


def _settle(gamma: float, r: float, start: Start, transient: int, tau_s: float, engine=None):
    """(ok, phase, w⁻, message) after ``transient`` map steps from the first impact of ``start``."""
    ok, _, ph, w, msg = _first_impact(gamma, start, tau_s, engine)
    if not ok:
        return False, ph, w, msg
    for _ in range(transient):
        s = _step(gamma, r, ph, w, tau_s, engine=engine)
        if not s.ok:
            return False, ph, w, s.step.message
        ph, w = s.step.phase, s.step.relative_velocity
    return True, ph, w, ""


# -----------------------------------------------------------------------------
# runs
# -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class RestitutionRun:
    """Impacts of a run with restitution (:func:`run_restitution`).

    Attributes
    ----------
    gamma, restitution : float
    cycle : numpy.ndarray of int
        Plate cycle of each impact.
    phase : numpy.ndarray
        Impact phase mod 2π, rad.
    v_rel : numpy.ndarray
        Landing relative velocity w⁻, g/ω.
    kind : str
        One letter per impact: ``I``, ``C`` (first impact of a chatter), ``c`` (an
        exact hop inside it), ``S``.
    chatters : tuple of dict
        One per chatter: ``index`` (of its ``C`` impact), ``hops`` (exact hops
        computed), ``accumulation_phase`` (absolute, rad), ``error_bound`` (rad),
        ``takeoff_phase`` (absolute, rad).
    status : Status
    bound_reached : str
        ``""``, ``"chatter"`` (:data:`MAX_CHATTER_IMPACTS`) or ``"cycles"`` (``max_cycles``).
    message : str
    """

    gamma: float
    restitution: float
    cycle: np.ndarray
    phase: np.ndarray
    v_rel: np.ndarray
    kind: str
    chatters: tuple
    status: Status
    bound_reached: str = ""
    message: str = ""

    def __len__(self):
        return len(self.phase)

    @property
    def time(self) -> np.ndarray:
        """Absolute impact instants, rad."""
        return self.cycle * TWO_PI + self.phase


def run_restitution(gamma: float, restitution: float, n_impacts: int, *, start: Start | None = None,
                    max_cycles: float | None = None, tol: float = CHATTER_TOL,
                    max_chatter: int = MAX_CHATTER_IMPACTS) -> RestitutionRun:
    """Simulate ``n_impacts`` impacts (counting the exact hops of chatters) with restitution r.

    Parameters
    ----------
    gamma : float
        Γ > 1.
    restitution : float
        r in [0, 1) (r = 0 is the paper's ball).
    n_impacts : int
        Impacts to record.
    start : Start, optional
        Initial condition (default: at rest on the plate at phase 0).
    max_cycles : float, optional
        Bound on plate cycles; reaching it ends the run with ``TIME_LIMIT``.
    tol, max_chatter
        Chatter tolerance (rad) and bound on exact hops per chatter (reaching it
        ends the run with ``FAILED`` and ``bound_reached="chatter"``).

    Returns
    -------
    RestitutionRun
    """
    r = _check_r(restitution)
    n_impacts = check_positive_int("n_impacts", n_impacts)
    gamma = check_finite("gamma", gamma)
    if not gamma > 1.0:
        raise ParameterError("gamma", gamma, "must be > 1")
    start = Start() if start is None else start
    tau_s = takeoff_phase(gamma)
    cyc, phs, vel, kinds, chatters = [], [], [], [], []
    ok, k, ph, w, msg = _first_impact(gamma, start, tau_s)
    status, bound, message = Status.COMPLETED, "", ""
    if not ok:
        return RestitutionRun(gamma, r, np.zeros(0, int), np.zeros(0), np.zeros(0), "", (), Status.FAILED, "", msg)

    def push(kc, p, v, letter):
        cyc.append(kc)
        phs.append(p)
        vel.append(v)
        kinds.append(letter)

    pending = (k, ph, w)
    while len(phs) < n_impacts:
        k, ph, w = pending
        if max_cycles is not None and k > max_cycles:
            status, bound, message = Status.TIME_LIMIT, "cycles", f"max_cycles={max_cycles} reached"
            break
        w_plus = -r * w
        if not departs_immediately(ph, gamma, tau_s) and w_plus > 0.0:
            seq, kt, ts = _scan(gamma, r, ph, w, tau_s, tol, max_chatter)
            if seq.outcome == "left":
                # every hop of a sequence that leaves is an ordinary I step (their scans
                # would end at the same hop), so record them all at once
                push(k, ph, w, "I")
                for p, v in zip(seq.phases[:-1], seq.velocities[:-1]):
                    kk, pp = reduce_phase(p)
                    push(k + kk, pp, v, "I")
                kk, pp = reduce_phase(seq.phases[-1])
                pending = (k + kk, pp, seq.velocities[-1])
                continue
            if seq.outcome != "chatter":
                push(k, ph, w, "C")
                status = Status.FAILED
                bound = "chatter" if seq.outcome == "bound" else ""
                message = seq.message
                break
            push(k, ph, w, "C")
            chatters.append({"index": len(phs) - 1, "hops": seq.impacts,
                             "accumulation_phase": k * TWO_PI + seq.accumulation_phase,
                             "error_bound": seq.error_bound, "takeoff_phase": (k + kt) * TWO_PI + ts})
            for p, v in zip(seq.phases, seq.velocities):
                kk, pp = reduce_phase(p)
                push(k + kk, pp, v, "c")
            stp = _instant(gamma, r, ph, 0.0, tau_s, k_dep=kt, kind="C", dep=ts)
        else:
            stp = restitution_step(ph, w, gamma, r, tau_s=tau_s, tol=tol, max_chatter=max_chatter)
            push(k, ph, w, stp.kind)
        if not stp.ok:
            status, message = Status.FAILED, stp.step.message
            break
        pending = (k + stp.step.cycles, stp.step.phase, stp.step.relative_velocity)
    n = min(len(phs), n_impacts)
    return RestitutionRun(gamma, r, np.array(cyc[:n], dtype=np.int64), np.array(phs[:n]), np.array(vel[:n]),
                          "".join(kinds[:n]), tuple(c for c in chatters if c["index"] < n), status, bound, message)


# -----------------------------------------------------------------------------
# periodic orbits
# -----------------------------------------------------------------------------


def _wrap(d: float) -> float:
    return (d + math.pi) % TWO_PI - math.pi


@dataclasses.dataclass(frozen=True)
class RestitutionOrbit:
    """A periodic orbit of the r > 0 map, or the statement that none was found.

    Attributes
    ----------
    gamma, restitution : float
    converged : bool
    status : str
        One of :class:`dynsys.model.records.Status`.
    message : str
    period : int or None
        Plate cycles per period.
    pattern : str
        One letter per step (:data:`KIND_LETTERS`); a chatter is one ``C``.
    phases, relative_velocities, flight_times : numpy.ndarray
        At each impact of one period: phase mod 2π (rad), w⁻ (g/ω), flight that
        ends there (rad).
    cycles : numpy.ndarray of int
        Cycle of each impact relative to the first.
    multipliers : numpy.ndarray of complex
        Both eigenvalues of the 2×2 monodromy matrix.
    jacobian : numpy.ndarray
        The monodromy matrix ∏ J_i (2×2).
    residual : float
        max(|Δφ| wrapped (rad), |Δw|/max(1, |w|)) of one period (w in g/ω).
    engine : str
        Whose steps these are: ``"kernel"`` (the closed-form flight) or the engine
        passed to :func:`find_orbit_r` (e.g. ``"heyoka"`` with drag).
    """

    gamma: float
    restitution: float
    converged: bool
    status: Status
    message: str = ""
    period: int | None = None
    pattern: str = ""
    phases: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    relative_velocities: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    flight_times: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    cycles: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, int))
    multipliers: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, complex))
    jacobian: np.ndarray = dataclasses.field(default_factory=lambda: np.full((2, 2), np.nan))
    residual: float = math.nan
    engine: str = "kernel"

    @property
    def signature(self) -> str:
        """``"<period>T:<pattern>"`` or ``"not-converged"``."""
        return f"{self.period}T:{self.pattern}" if self.converged else "not-converged"

    @property
    def chatters(self) -> bool:
        return "C" in self.pattern

    @property
    def stable(self) -> bool:
        return self.converged and bool(np.all(np.abs(self.multipliers) < 1.0))

    @property
    def flip_function(self) -> float:
        """det(J + I) = 1 + tr J + det J: zero at a flip (multiplier -1)."""
        j = self.jacobian
        return 1.0 + j[0, 0] + j[1, 1] + (j[0, 0] * j[1, 1] - j[0, 1] * j[1, 0])


def _compose(gamma, r, phi, w, m, tau_s, tol=CHATTER_TOL, engine=None):
    """m steps from (phi, w): (ok, steps, J, phase_abs, w_end, message)."""
    steps, J = [], np.eye(2)
    p, k, ww = phi, 0, w
    for _ in range(m):
        s = _step(gamma, r, p, ww, tau_s, tol, engine)
        if not s.ok:
            return False, steps, J, math.nan, math.nan, s.step.message
        steps.append(s)
        J = s.step.jacobian @ J
        k += s.step.cycles
        p, ww = s.step.phase, s.step.relative_velocity
    return True, steps, J, k * TWO_PI + p, ww, ""


def solve_orbit_r(gamma: float, restitution: float, phase: float, w_minus: float, m: int, *,
                  tol: float = ORBIT_TOL, max_iter: int = NEWTON_MAX_ITER, keep_pattern: bool = True,
                  engine=None) -> RestitutionOrbit:
    """Periodic orbit of m steps near (phase, w⁻) by Newton's method with the exact 2×2 Jacobian.

    Parameters
    ----------
    gamma, restitution : float
        Γ > 1 and r in [0, 1).
    phase, w_minus : float
        Initial guess: impact phase (rad) and landing relative velocity (g/ω).
    m : int
        Steps per period.
    tol : float
        Residual tolerance (rad; g/ω).
    max_iter : int
        Bound on Newton iterations (the status says when it is reached).
    keep_pattern : bool
        Fail if an iterate changes the pattern of the first one.
    engine : Engine, optional
        Take the steps and their Jacobians from ``engine.map_step`` (its impact law
        must be r = ``restitution``; e.g. heyoka with drag) instead of the closed form.

    Returns
    -------
    RestitutionOrbit
    """
    r = _check_r(restitution)
    m = check_positive_int("m", m)
    tau_s = takeoff_phase(gamma)
    x = np.array([reduce_phase(phase)[1], float(w_minus)])
    pattern0 = None
    for it in range(max_iter + 1):
        ok, steps, J, p_end, w_end, msg = _compose(gamma, r, x[0], x[1], m, tau_s, engine=engine)
        if not ok:
            return RestitutionOrbit(gamma, r, False, Status.NEWTON_FAILED, f"step failed: {msg}")
        pattern = "".join(s.kind for s in steps)
        if pattern0 is None:
            pattern0 = pattern
        elif keep_pattern and pattern != pattern0:
            return RestitutionOrbit(gamma, r, False, Status.NEWTON_FAILED,
                                    f"Newton left the pattern {pattern0} (now {pattern})")
        F = np.array([_wrap(p_end - x[0]), w_end - x[1]])
        res = max(abs(F[0]), abs(F[1]) / max(1.0, abs(x[1])))  # rad; relative for |w| > 1 g/ω
        if res <= tol or it == max_iter:
            break
        A = J - np.eye(2)
        try:
            dx = np.linalg.solve(A, -F)
        except np.linalg.LinAlgError:
            return RestitutionOrbit(gamma, r, False, Status.NEWTON_FAILED, "J - I is singular (multiplier 1)")
        scale = max(1.0, abs(dx[0]) / 0.5, abs(dx[1]) / (0.5 * max(abs(x[1]), 1e-3)))
        x = x + dx / scale
        x[0] = reduce_phase(x[0])[1]
        x[1] = min(x[1], 0.0)
    if res > tol:
        return RestitutionOrbit(gamma, r, False, Status.NEWTON_FAILED,
                                f"residual {res:.3g} > tol {tol:g} after {max_iter} Newton iterations", residual=res)
    pattern = "".join(s.kind for s in steps)
    last = max(pattern.rfind("C"), pattern.rfind("S"))
    if 0 <= last < m - 1:
        # canonical rotation (as for r = 0): the sticking step (C or S) last
        st = steps[last].step
        x = np.array([st.phase, st.relative_velocity])
        ok, steps, J, p_end, w_end, msg = _compose(gamma, r, x[0], x[1], m, tau_s, engine=engine)
        if not ok:
            return RestitutionOrbit(gamma, r, False, Status.NEWTON_FAILED, f"step failed: {msg}")
        res = max(abs(_wrap(p_end - x[0])), abs(w_end - x[1]) / max(1.0, abs(x[1])))
    orb = _orbit_record(gamma, r, x, steps, J, res)
    return orb if engine is None else dataclasses.replace(orb, engine=engine.name)


def _orbit_record(gamma, r, x, steps, J, res):
    phases = [x[0]] + [s.step.phase for s in steps[:-1]]
    vels = [x[1]] + [s.step.relative_velocity for s in steps[:-1]]
    flights = [steps[-1].step.flight_time] + [s.step.flight_time for s in steps[:-1]]
    cyc, acc = [0], 0
    for s in steps[:-1]:
        acc += s.step.cycles
        cyc.append(acc)
    period = int(sum(s.step.cycles for s in steps))
    mult = np.linalg.eigvals(J).astype(complex)
    mult = mult[np.argsort(-np.abs(mult), kind="stable")]
    pattern = "".join(s.kind for s in steps)
    status = Status.CONVERGED
    msg = ""
    if "C" in pattern:
        n_hops = [s.hops.impacts for s in steps if s.hops is not None]
        msg = (f"chatters: {pattern.count('C')} chatter(s) per period (infinitely many impacts accumulate; "
               f"{n_hops} exact hops computed before the jump), then sticks until tau_s")
    elif abs(abs(mult[0]) - 1.0) < 1e-6:
        status = Status.MARGINAL
        msg = f"|λ| = {abs(mult[0]):.9g} is 1 to 1e-6: at a bifurcation"
    return RestitutionOrbit(gamma, r, True, status, msg, period, pattern, np.array(phases), np.array(vels),
                            np.array(flights), np.array(cyc, dtype=np.int64), mult, J, res)


def find_orbit_r(gamma: float, restitution: float, *, max_period: int = 64, transient: int = 2000,
                 start: Start | None = None, tol: float = ORBIT_TOL, engine=None) -> RestitutionOrbit:
    """The attracting periodic orbit reached from ``start`` (default: rest at phase 0).

    Runs ``transient`` steps of the map, looks for the smallest number of steps m
    (period <= ``max_period`` plate cycles) after which the state repeats to 1e-7,
    and refines the orbit with :func:`solve_orbit_r`.

    ``engine`` (optional): take the first impact, the steps and their Jacobians
    from that engine (``engine.run``, ``engine.map_step``; its impact law must be
    r = ``restitution``), e.g. :class:`dynsys.engines.heyoka.HeyokaEngine` with
    restitution and drag, which has no closed form.

    Returns
    -------
    RestitutionOrbit
        ``status="not-converged"`` if no short orbit was found (chaos or a longer period).
    """
    r = _check_r(restitution)
    check_positive_int("max_period", max_period)
    start = Start() if start is None else start
    tau_s = takeoff_phase(gamma)
    ok, ph, w, msg = _settle(gamma, r, start, transient, tau_s, engine)
    if not ok:
        return RestitutionOrbit(gamma, r, False, Status.RUN_FAILED, msg)
    x0 = (ph, w)
    cyc = 0
    for m in range(1, 4 * max_period + 1):
        s = _step(gamma, r, ph, w, tau_s, engine=engine)
        if not s.ok:
            return RestitutionOrbit(gamma, r, False, Status.RUN_FAILED, s.step.message)
        ph, w = s.step.phase, s.step.relative_velocity
        cyc += s.step.cycles
        if cyc > max_period:
            break
        if abs(_wrap(ph - x0[0])) < 1e-7 and abs(w - x0[1]) < 1e-7 * max(1.0, abs(w)):
            orb = solve_orbit_r(gamma, r, x0[0], x0[1], m, tol=tol, engine=engine)
            if orb.converged:
                return orb
            return dataclasses.replace(orb, status=Status.NEWTON_FAILED)
    return RestitutionOrbit(gamma, r, False, Status.NOT_CONVERGED,
                            f"no periodic orbit of period <= {max_period} T after {transient} transient steps "
                            "(chaotic, or a longer period)")


# -----------------------------------------------------------------------------
# closed forms: the orbit with one impact per n cycles
# -----------------------------------------------------------------------------


def _flight_locked_c(r: float, n: int) -> float:
    """Γ cos φ of the orbit with one impact per n cycles: nπ(1 - r)/(1 + r)."""
    return n * math.pi * (1.0 - r) / (1.0 + r)


def saddle_node_gamma(r: float, n: int = 1) -> float:
    """Γ_sn = nπ(1 - r)/(1 + r): birth of the orbit with one impact per n cycles (docs/restitution.md)."""
    return _flight_locked_c(_check_r(r), check_positive_int("n", n))


def flip_gamma(r: float, n: int = 1) -> float:
    """Γ_pd with Γ² = (nπ(1-r)/(1+r))² + (2(1+r²)/(1+r)²)²: flip of the stable branch (docs/restitution.md)."""
    r = _check_r(r)
    c = _flight_locked_c(r, check_positive_int("n", n))
    return math.hypot(c, 2.0 * (1.0 + r * r) / (1.0 + r) ** 2)


def period_n_orbit(gamma: float, r: float, n: int = 1, branch: int = 1) -> dict:
    """Closed form of the orbit with one impact per n cycles (flight Δ = 2πn).

    The ball leaves with absolute velocity nπ (it must return to the same plate
    phase after 2πn), so ``w⁺ = nπ - Γ cos φ``, ``w⁻ = -nπ - Γ cos φ``, and
    ``w⁺ = -r w⁻`` gives Γ cos φ = nπ(1-r)/(1+r).

    Parameters
    ----------
    gamma, r : float
    n : int
    branch : {1, -1}
        Sign of sin φ: +1 is the branch that is stable above the saddle-node.

    Returns
    -------
    dict
        ``exists`` (Γ >= Γ_sn), ``phase`` (rad), ``w_minus`` (g/ω), ``trace``,
        ``det`` (= r²) of the Jacobian, ``genuine`` (the first landing of the flight
        from φ is at 2πn: the ball stays above the plate; checked with the landing solve).
    """
    r = _check_r(r)
    c = _flight_locked_c(r, n)
    if gamma < c:
        return {"exists": False}
    phi = branch * math.acos(c / gamma)
    phi = phi % TWO_PI
    s_ = gamma * math.sin(phi)
    u = 1.0 + r
    w_minus = -(n * math.pi + c)
    tau_s = takeoff_phase(gamma)
    ok, dur, _, _ = _fly(gamma, phi, n * math.pi - c, tau_s)
    return {"exists": True, "phase": phi, "w_minus": w_minus, "w_plus": n * math.pi - c,
            "trace": 1.0 + r * r - s_ * u * u, "det": r * r,
            "genuine": bool(ok and abs(dur - TWO_PI * n) < 1e-9 * n)}


# -----------------------------------------------------------------------------
# the period-doubling cascade
# -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class CascadePoint:
    """A located bifurcation of the period-1 family with restitution.

    Attributes
    ----------
    gamma : float
        Γ of the point.
    kind : str
        ``"saddle-node"``, ``"grazing"`` (the orbit becomes a genuine flight: at small
        r the fold's orbit would pass through the plate), ``"period-doubling"``, or
        the end of the cascade: ``"onset-of-sticking"`` (an impact of the orbit starts
        to chatter) or ``"complex-boundary"`` (another change of pattern); the
        vocabulary of :data:`dynsys.orbits.bifurcation.KINDS`.
    before, after : int or None
        Period (plate cycles) of the attracting orbit just below / above Γ.
    uncertainty : float
        Width of the final sign-change bracket of det(J + I), in Γ.
    phase, w_minus : float
        A point of the orbit at Γ (rad, g/ω).
    detail : str
        What happens, in words (for the end of a branch).
    """

    gamma: float
    kind: str
    before: int | None
    after: int | None
    uncertainty: float
    phase: float = math.nan
    w_minus: float = math.nan
    detail: str = ""

    def __post_init__(self):
        for f in ("gamma", "uncertainty", "phase", "w_minus"):
            object.__setattr__(self, f, float(getattr(self, f)))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class RestitutionCascade:
    """Result of :func:`cascade_r`: ``points``, ``delta`` (Feigenbaum estimates), status."""

    restitution: float
    points: tuple
    delta: tuple
    status: str
    message: str
    elapsed_s: float

    def to_dict(self) -> dict:
        return {"restitution": self.restitution, "points": [p.to_dict() for p in self.points],
                "delta": list(self.delta), "status": str(self.status), "message": self.message,
                "elapsed_s": self.elapsed_s,
                "units": {"gamma": "dimensionless Γ = 4π²f²A/g", "phase": "rad", "w_minus": "g/ω"}}


class _BranchEnd(RuntimeError):
    """The continued orbit ends (pattern change, e.g. a chatter begins) before it flips."""

    def __init__(self, gamma, orbit, width, why):
        super().__init__(f"the {len(orbit.pattern)}-step orbit ends at Γ = {gamma:.15g}: {why}")
        self.gamma, self.orbit, self.width, self.why = gamma, orbit, width, why


def _collapsed(orb, m) -> bool:
    """True if an orbit of m steps (m even) is the m/2-step orbit run twice (continuation fell back)."""
    if m % 2 or m < 2 or not orb.converged:
        return False
    h = m // 2
    return math.hypot(_wrap(orb.phases[0] - orb.phases[h]),
                      orb.relative_velocities[0] - orb.relative_velocities[h]) < 1e-7


def _flip_bracket(gamma_a, r, orb, m, step, gamma_max, max_steps=MAX_SCAN_STEPS):
    """Scan Γ upward from ``gamma_a`` (orbit ``orb`` of m steps, det(J+I) > 0) to a sign change."""
    ga, oa = gamma_a, orb
    h, h_max = step, 8.0 * step  # bounded growth: continuation with small steps stays on the branch
    for _ in range(max_steps):
        if ga >= gamma_max:
            raise RuntimeError(f"no flip of the {m}-step orbit for Γ in [{gamma_a:.15g}, {gamma_max:.6g}]: "
                               "the cascade ends here")
        gb = min(ga + h, gamma_max)
        ob = solve_orbit_r(gb, r, oa.phases[0], oa.relative_velocities[0], m)
        if not ob.converged or ob.pattern != oa.pattern or _collapsed(ob, m):
            h *= 0.5
            if h < 1e-14:
                raise _BranchEnd(ga, oa, 2 * h, ob.message if not ob.converged else
                                 f"the pattern changes from {oa.pattern} to {ob.pattern}")
            continue
        if ob.flip_function <= 0.0:
            return ga, oa, gb, ob
        ga, oa = gb, ob
        h = min(1.5 * h, h_max)
    raise RuntimeError(f"no flip of the {m}-step orbit within {max_steps} scan steps from Γ = {gamma_a:.15g}")


def _locate_flip(ga, oa, gb, ob, r, m):
    """Root of det(J+I) along Γ in [ga, gb] (orbits continued by Newton from the nearer end)."""
    seeds = {"a": (ga, oa), "b": (gb, ob)}

    def f(g):
        near = seeds["a"] if abs(g - seeds["a"][0]) < abs(g - seeds["b"][0]) else seeds["b"]
        o = solve_orbit_r(g, r, near[1].phases[0], near[1].relative_velocities[0], m)
        if not o.converged:
            raise RuntimeError(f"orbit lost at Γ = {g:.15g} while locating a flip: {o.message}")
        v = o.flip_function
        seeds["a" if v > 0 else "b"] = (g, o)
        return v

    g = brentq(f, ga, gb, xtol=ROOT_XTOL, rtol=8.9e-16, maxiter=200)
    f(g)
    width = abs(seeds["b"][0] - seeds["a"][0])
    return g, seeds["a"][1], max(width, ROOT_XTOL)


def _doubled(gamma, r, orb, m):
    """The orbit of 2m steps born at a flip, just past it (Newton from amplitude guesses)."""
    vals, vecs = np.linalg.eig(orb.jacobian)
    v = np.real(vecs[:, int(np.argmin(np.abs(vals + 1.0)))])
    v = v / np.hypot(*v)
    base = np.array([orb.phases[0], orb.relative_velocities[0]])
    for amp in (1e-3, 3e-3, 1e-2, 3e-4, 3e-2, 1e-4, 1e-1):
        for sign in (1.0, -1.0):
            x = base + sign * amp * v
            o = solve_orbit_r(gamma, r, x[0], min(x[1], 0.0), 2 * m, keep_pattern=False)
            if not o.converged:
                continue
            d = math.hypot(_wrap(o.phases[0] - o.phases[m]), o.relative_velocities[0] - o.relative_velocities[m])
            if d > 1e-7:
                return o
    return None


def cascade_r(restitution: float, *, max_period: int = 64, n: int = 1) -> RestitutionCascade:
    """The period-doubling cascade of the orbit with one impact per n cycles, to ``max_period``.

    Starts on the closed-form orbit (:func:`period_n_orbit`) above its saddle-node,
    locates the flip of each orbit as the root of det(J + I) along Γ (the orbit
    continued by Newton), switches to the doubled orbit and repeats.

    Parameters
    ----------
    restitution : float
        r in (0, 1).
    max_period : int
        Stop after the flip that creates this period (a power of 2 times n).
    n : int
        Cycles per impact of the first orbit.

    Returns
    -------
    RestitutionCascade
        ``points`` (saddle-node if Γ_sn > 1, then the flips), ``delta``: the estimates
        δ_k = (Γ_k - Γ_{k-1})/(Γ_{k+1} - Γ_k) from consecutive flips.
    """
    t0 = time.perf_counter()
    r = _check_r(restitution)
    if r == 0.0:
        raise ParameterError("restitution", r, "must be > 0 (r = 0: dynsys cascade --band N)")
    check_positive_int("max_period", max_period)
    points = []
    g_sn = saddle_node_gamma(r, n)
    g0 = max(g_sn, 1.0) * (1.0 + 1e-12)

    def genuine(g):
        return period_n_orbit(g, r, n)["genuine"]

    if genuine(g0):
        if g_sn > 1.0:
            points.append(CascadePoint(g_sn, "saddle-node", None, n, 0.0, 0.0,
                                       -(n * math.pi + _flight_locked_c(r, n))))
        g = g0 + 1e-3
    else:
        # near the fold at small r the rebound w⁺ = nπ - Γ cos φ is small and the ball
        # lands early: the orbit becomes a genuine flight only at a grazing (tangency)
        # of the flight with the plate, located here by bisection on the landing solve
        lo, hi = g0, None
        for k in range(1, MAX_SCAN_STEPS + 1):
            gk = g0 + 0.01 * k
            if genuine(gk):
                hi = gk
                break
            lo = gk
        if hi is None:
            return RestitutionCascade(r, (), (), Status.PARTIAL, f"the period-{n} orbit is no genuine flight up to "
                                      f"Γ = {lo:.6g}", time.perf_counter() - t0)
        while hi - lo > ROOT_XTOL:
            mid = 0.5 * (lo + hi)
            if genuine(mid):
                hi = mid
            else:
                lo = mid
        cf = period_n_orbit(hi, r, n)
        points.append(CascadePoint(hi, "grazing", None, n, hi - lo, cf["phase"], cf["w_minus"]))
        g = hi + 1e-3
    cf = period_n_orbit(g, r, n)
    orb = solve_orbit_r(g, r, cf["phase"], cf["w_minus"], 1)
    if not orb.converged:
        return RestitutionCascade(r, tuple(points), (), Status.PARTIAL, f"period-{n} orbit not found: {orb.message}",
                                  time.perf_counter() - t0)
    m, step, status, message = 1, 0.01, Status.COMPLETED, ""
    g_first = g
    flips = []
    try:
        while orb.period < max_period and len(flips) < MAX_CASCADE_LEVEL:
            reach = 3.0 if not flips else 20.0 * (flips[-1] - (flips[-2] if len(flips) > 1 else g_first))
            ga, oa, gb, ob = _flip_bracket(g, r, orb, m, step, g + reach)
            gf, of, width = _locate_flip(ga, oa, gb, ob, r, m)
            flips.append(gf)
            gap = gf - flips[-2] if len(flips) > 1 else gf - g
            eps = max(0.01 * gap, 1e-12)
            g_new = gf + eps
            base = solve_orbit_r(g_new, r, of.phases[0], of.relative_velocities[0], m)
            new = _doubled(g_new, r, base if base.converged else of, m) if base.converged else None
            if new is None:
                points.append(CascadePoint(gf, "period-doubling", of.period, None, width, of.phases[0],
                                           of.relative_velocities[0]))
                status, message = Status.PARTIAL, f"doubled orbit not found after the flip at Γ = {gf:.15g}"
                break
            points.append(CascadePoint(gf, "period-doubling", of.period, new.period, width, of.phases[0],
                                       of.relative_velocities[0]))
            orb, g, m = new, g_new, 2 * m
            step = gap / 4.0 / 20.0
    except _BranchEnd as end:
        # the cascade ends: the orbit changes its pattern (at small r a chatter begins,
        # the r > 0 form of the paper's onset of sticking); located by step halving
        kind = "onset-of-sticking" if "C" in end.why else "complex-boundary"
        points.append(CascadePoint(end.gamma, kind, end.orbit.period, None, end.width, end.orbit.phases[0],
                                   end.orbit.relative_velocities[0], end.why))
        status, message = (Status.COMPLETED if orb.period >= max_period else Status.PARTIAL), str(end)
    except RuntimeError as exc:
        status, message = Status.PARTIAL, str(exc)
    deltas = tuple((flips[i] - flips[i - 1]) / (flips[i + 1] - flips[i]) for i in range(1, len(flips) - 1))
    return RestitutionCascade(r, tuple(points), deltas, status, message, time.perf_counter() - t0)


# -----------------------------------------------------------------------------
# Lyapunov exponents
# -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Lyapunov:
    """Lyapunov exponents of the impact map (per impact), :func:`lyapunov_exponents`.

    Attributes
    ----------
    exponents : (float, float)
        λ₁ >= λ₂ per impact (QR method); -inf when a step sticks (zero Jacobian).
    n_steps : int
    log_velocity_ratio : float
        ln|w⁻_0 / w⁻_N| over the steps used.
    telescoped_sum : float
        2 ln r + ln|w⁻_0/w⁻_N| / N: the exact value of λ₁ + λ₂ (det J_i = r² w⁻_i/w⁻_{i+1}).
    pattern_counts : dict
        Number of I, C, S steps.
    """

    exponents: tuple
    n_steps: int
    log_velocity_ratio: float
    telescoped_sum: float
    pattern_counts: dict


def lyapunov_exponents(gamma: float, restitution: float, n_steps: int, *, transient: int = 1000,
                       start: Start | None = None) -> Lyapunov:
    """Both Lyapunov exponents of the 2-D impact map by the QR method (per impact).

    Parameters
    ----------
    gamma, restitution : float
    n_steps : int
        Steps averaged (after ``transient`` discarded).
    start : Start, optional

    Returns
    -------
    Lyapunov
    """
    r = _check_r(restitution)
    check_positive_int("n_steps", n_steps)
    start = Start() if start is None else start
    tau_s = takeoff_phase(gamma)
    ok, ph, w, msg = _settle(gamma, r, start, transient, tau_s)
    if not ok:
        raise RuntimeError(msg)
    w0 = w
    Q = np.eye(2)
    sums = np.zeros(2)
    counts = {"I": 0, "C": 0, "S": 0}
    for _ in range(n_steps):
        s = restitution_step(ph, w, gamma, r, tau_s=tau_s)
        if not s.ok:
            raise RuntimeError(s.step.message)
        counts[s.kind] += 1
        Q, R = np.linalg.qr(s.step.jacobian @ Q)
        d = np.abs(np.diag(R))
        with np.errstate(divide="ignore"):
            sums += np.log(d)
        ph, w = s.step.phase, s.step.relative_velocity
    lam = tuple(sorted((sums / n_steps).tolist(), reverse=True))
    lvr = math.log(abs(w0 / w)) if w != 0.0 else math.inf
    tel = 2.0 * math.log(r) + lvr / n_steps if r > 0 else -math.inf
    return Lyapunov(lam, n_steps, lvr, tel, counts)


# -----------------------------------------------------------------------------
# bifurcation diagrams (attractor along a parameter path)
# -----------------------------------------------------------------------------


def diagram_start(gamma: float, r: float) -> tuple[float, float]:
    """A start (phase rad, w⁻ g/ω) for :func:`attractor_diagram` at (Γ, r).

    The closed-form orbit with one impact per cycle if it exists there as a genuine
    flight (the cascade's branch), else the first impact of the ball released at
    rest at phase 0.
    """
    cf = period_n_orbit(gamma, r, 1)
    if cf["exists"] and cf["genuine"]:
        return cf["phase"], cf["w_minus"]
    ok, _, ph, w, msg = _first_impact(gamma, Start(), takeoff_phase(gamma))
    if not ok:
        raise RuntimeError(msg)
    return ph, w


def attractor_diagram(params, gamma_r, start, *, transient: int = 300, keep: int = 120) -> list:
    """The attractor along a path in (Γ, r), by continuation: ``[(param, w⁻ array, kinds)]``.

    Parameters
    ----------
    params : sequence of float
        The path parameter (Γ or r), in order.
    gamma_r : callable
        ``param -> (Γ, r)``.
    start : (float, float)
        Impact phase (rad) and w⁻ (g/ω) at the first parameter; each next
        parameter starts from the previous final state (restarted from ``start``
        if a step failed).
    transient, keep : int
        Steps dropped, then kept, per parameter.

    Returns
    -------
    list of (float, numpy.ndarray, str)
        Kept landing velocities (g/ω) and step letters (``C`` marks chattering).
    """
    check_positive_int("keep", keep)
    out = []
    ph, w = start
    for p in params:
        gamma, r = gamma_r(p)
        tau_s = takeoff_phase(gamma)
        ws, ks = [], []
        for i in range(transient + keep):
            s = restitution_step(ph, w, gamma, r, tau_s=tau_s)
            if not s.ok:
                ph, w = start
                break
            ph, w = s.step.phase, s.step.relative_velocity
            if i >= transient:
                ws.append(w)
                ks.append(s.kind)
        out.append((float(p), np.array(ws), "".join(ks)))
    return out
