"""Engines that run the hybrid system: heyoka (default) and closed form.

Both engines implement the same contract,
``run(gamma, *, n_impacts, transient=0, start=Start(), max_cycles=None, dense=0)``
returning a :class:`~dynsys.model.records.RunResult`, and share the impact law
(:func:`inelastic_impact`) and the bookkeeping, so they differ only in how a
flight is followed to its landing:

* :class:`~dynsys.engines.heyoka.HeyokaEngine` (in :mod:`dynsys.engines.heyoka`,
  re-exported here) integrates the flights of :mod:`dynsys.model.hybrid` with
  heyoka's Taylor method and finds impacts by event detection.
* :class:`ClosedFormEngine` evaluates the flight in closed form and solves for
  the landing with the guaranteed bracketing of :func:`dynsys.model.flight.find_landing`.
  It is the independent cross-check.

Every run is bounded: by the number of impacts asked for and by a bound on
plate cycles (:func:`default_max_cycles`), and the result says which bound
ended it.  The integrator time is kept reduced to a few periods (Cody-Waite),
so phases keep full precision over millions of impacts.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

from dynsys.model import hybrid as model
from dynsys._validate import (
    ParameterError,
    check_gamma,
    check_nonnegative_int,
    check_positive,
    check_positive_int,
)
from dynsys.model.flight import Flight, find_landing
from dynsys.model.hybrid import TWO_PI, Mode, reduce_phase
from dynsys.model.records import ImpactRecords, RunResult, Start, Status, Trajectory

__all__ = [
    "DEFAULT_TOL",
    "REDUCE_EVERY",
    "MAX_STEPS_PER_CHUNK",
    "EngineOptions",
    "HeyokaEngine",
    "ClosedFormEngine",
    "inelastic_impact",
    "default_max_cycles",
    "get_engine",
    "simulate",
    "compile_count",
]

_CYCLES_SAFETY = 4.0

# The heyoka engine lives in dynsys.engines.heyoka (it imports the bookkeeping
# below); these names are re-exported lazily for old imports.
_MOVED = ("HeyokaEngine", "EngineOptions", "DEFAULT_TOL", "compile_count", "REDUCE_EVERY",
          "MAX_STEPS_PER_CHUNK", "NEAR_ONE_GAMMA", "SHORT_FIRST_FLIGHT", "START_CONTACT_TOL")


def __getattr__(name):
    if name in _MOVED:
        from dynsys.engines import heyoka as _heyoka

        return getattr(_heyoka, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def default_max_cycles(gamma: float, n_impacts: int) -> float:
    """Default bound on plate cycles for ``n_impacts`` impacts at Γ.

    A flight cannot outlast the time its parabola needs to fall to the plate's
    lowest point, at most ``2(Γ+1)`` rad from a departure at the plate's
    velocity, and a stick lasts less than one cycle; the bound is
    ``_CYCLES_SAFETY`` (4) times ``n_impacts * ((Γ+1)/π + 1)`` plus 10 cycles.
    """
    return _CYCLES_SAFETY * n_impacts * ((gamma + 1.0) / math.pi + 1.0) + 10.0


# -----------------------------------------------------------------------------
# impact law and bookkeeping (shared by both engines)
# -----------------------------------------------------------------------------


def inelastic_impact(phase: float, gamma: float, tau_s: float) -> Mode:
    """Completely inelastic impact with a massive plate: what the ball does next.

    The ball takes the plate's velocity (relative state reset to zero); it
    leaves at once (:attr:`Mode.DEPART`, the paper's instantaneous collision) if
    the plate accelerates downward faster than g, else it sticks
    (:attr:`Mode.STUCK`).  Edge phases follow :func:`dynsys.model.hybrid.departs_immediately`.
    This is the one place the impact law lives; swap it to study other laws.
    """
    return _DEPART if _departs(phase, gamma, tau_s) else _STUCK


_DEPART, _STUCK = Mode.DEPART, Mode.STUCK
_departs = model.departs_immediately


class _Log:
    """Raw event log in (cycle offset, reduced time) pairs."""

    __slots__ = ("imp_k", "imp_t", "imp_tl", "imp_w", "imp_stuck", "dep_k", "dep_t", "dep_tl", "dep_after")

    def __init__(self):
        # times are double-length (t, tl) in the frame of cycle offset k
        self.imp_k, self.imp_t, self.imp_tl, self.imp_w, self.imp_stuck = [], [], [], [], []
        # departures: dep_after[j] = index of the impact it follows (-1: initial)
        self.dep_k, self.dep_t, self.dep_tl, self.dep_after = [], [], [], []

    def impact(self, k, t, tl, w, stuck):
        self.imp_k.append(k)
        self.imp_t.append(t)
        self.imp_tl.append(tl)
        self.imp_w.append(w)
        self.imp_stuck.append(stuck)

    def departure(self, k, t, tl):
        self.dep_k.append(k)
        self.dep_t.append(t)
        self.dep_tl.append(tl)
        self.dep_after.append(len(self.imp_t) - 1)

    def build(self, gamma: float, transient: int) -> ImpactRecords:
        n = len(self.imp_t)
        if n == 0:
            return ImpactRecords.empty()
        kk, ph = model.reduce_phase_array(self.imp_t, self.imp_tl)
        k = np.asarray(self.imp_k, dtype=np.int64) + kk
        time = k * TWO_PI + ph
        u = gamma * np.cos(ph)
        w = np.asarray(self.imp_w, dtype=float)
        stuck = np.asarray(self.imp_stuck, dtype=bool)
        # departures, indexed by the impact they follow (-1: the initial one)
        dk, dph = model.reduce_phase_array(self.dep_t, self.dep_tl)
        dk = dk + np.asarray(self.dep_k, dtype=np.int64)
        after = np.asarray(self.dep_after, dtype=np.int64)
        dep_k = np.full(n + 1, -1, dtype=np.int64)  # slot 0 <-> impact -1
        dep_ph = np.full(n + 1, np.nan)
        have = np.zeros(n + 1, dtype=bool)
        dep_k[after + 1] = dk
        dep_ph[after + 1] = dph
        have[after + 1] = True
        nxt_k, nxt_ph, nxt_ok = dep_k[1:], dep_ph[1:], have[1:]
        to_time = np.where(nxt_ok, nxt_k * TWO_PI + nxt_ph, np.nan)
        stick = np.where(nxt_ok, np.where(stuck, (nxt_k - k) * TWO_PI + (nxt_ph - ph), 0.0), np.nan)
        prv_k, prv_ph, prv_ok = dep_k[:-1], dep_ph[:-1], have[:-1]
        flight = np.where(prv_ok, (k - prv_k) * TWO_PI + (ph - prv_ph), np.nan)
        rec = ImpactRecords(
            time=time,
            cycle=k,
            phase=ph,
            v_ball=u + w,
            v_plate=u,
            v_rel=w,
            stuck=stuck,
            stick_duration=stick,
            takeoff_time=to_time,
            takeoff_phase=np.where(nxt_ok, nxt_ph, np.nan),
            flight_duration=flight,
        )
        return rec[transient:]


def _check_run_args(gamma, n_impacts, transient, start, max_cycles, dense):
    gamma = check_gamma("gamma", gamma)
    n_impacts = check_positive_int("n_impacts", n_impacts)
    transient = check_nonnegative_int("transient", transient)
    if start is None:
        start = Start()
    elif not isinstance(start, Start):
        raise ParameterError("start", start, "must be a dynsys.Start")
    if max_cycles is None:
        max_cycles = default_max_cycles(gamma, n_impacts + transient)
    else:
        max_cycles = check_positive("max_cycles", max_cycles)
    dense = check_nonnegative_int("dense", dense)
    return gamma, n_impacts, transient, start, max_cycles, dense


def _time_limit_message(max_cycles: float, n_done: int, n_target: int) -> str:
    return (
        f"bound reached: {max_cycles:g} plate cycles integrated with {n_done} of "
        f"{n_target} impacts; raise max_cycles to continue"
    )


# -----------------------------------------------------------------------------
# closed-form engine
# -----------------------------------------------------------------------------


class ClosedFormEngine:
    """Closed-form flights with a guaranteed bracketed landing solve.

    Independent of heyoka; used to cross-check it.  Same ``run`` contract as
    :meth:`HeyokaEngine.run` (``dense`` samples the closed-form parabola).
    """

    name = "closed-form"

    def run(
        self,
        gamma: float,
        *,
        n_impacts: int,
        transient: int = 0,
        start: Start | None = None,
        max_cycles: float | None = None,
        dense: int = 0,
        impact_law: Callable = inelastic_impact,
    ) -> RunResult:
        """See :meth:`HeyokaEngine.run`."""
        gamma, n_impacts, transient, start, max_cycles, dense = _check_run_args(
            gamma, n_impacts, transient, start, max_cycles, dense
        )
        g, tau_s, _ = model.gamma_parameters(gamma)
        log = _Log()
        k0, ph0 = reduce_phase(start.phase)
        t = ph0
        offset = k0
        total = n_impacts + transient
        flights = []  # (offset, t_dep, Flight, duration) for dense sampling

        def impact(t, w):
            m = impact_law(t, g, tau_s)
            log.impact(offset, t, 0.0, w, m == Mode.STUCK)
            return m

        # pending departure state: (t_dep, h0, w0) or None if stuck
        if start.on_plate:
            if impact_law(t, g, tau_s) == Mode.DEPART:
                log.departure(offset, t, 0.0)
                pending = (t, 0.0, 0.0)
            else:
                pending = None
        elif start.height == 0.0 and start.velocity < 0.0:
            m = impact(t, start.velocity)
            if m == Mode.DEPART:
                log.departure(offset, t, 0.0)
                pending = (t, 0.0, 0.0)
            else:
                pending = None
        else:
            pending = (t, start.height, start.velocity)

        status, message = Status.COMPLETED, ""
        while len(log.imp_t) < total:
            if pending is None:
                k, t = model.next_takeoff_split(t, g, tau_s)
                offset += k
                log.departure(offset, t, 0.0)
                pending = (t, 0.0, 0.0)
            elapsed = offset - k0 + (t - ph0) / TWO_PI
            if elapsed >= max_cycles:
                status = Status.TIME_LIMIT
                message = _time_limit_message(max_cycles, max(len(log.imp_t) - transient, 0), n_impacts)
                break
            t_dep, h0, w0 = pending
            fl = Flight(g, t_dep, h0, w0)
            land = find_landing(fl, tau_s)
            if not land.ok:
                status, message = Status.FAILED, land.message
                break
            t = t_dep + land.duration
            if offset - k0 + (t - ph0) / TWO_PI > max_cycles:
                status = Status.TIME_LIMIT
                message = _time_limit_message(max_cycles, max(len(log.imp_t) - transient, 0), n_impacts)
                break
            if dense and len(log.imp_t) >= transient:
                flights.append((offset, fl, land.duration))
            m = impact(t, land.relative_velocity)
            k, t = reduce_phase(t)
            offset += k
            if m == Mode.DEPART:
                log.departure(offset, t, 0.0)
                pending = (t, 0.0, 0.0)
            else:
                pending = None
        traj = _sample_closed_form(flights, g, dense, log, transient) if dense else None
        return RunResult(
            status=status,
            message=message,
            gamma=gamma,
            impacts=log.build(g, transient),
            transient=transient,
            trajectory=traj,
            engine=self.name,
            cycles=offset - k0 + (t - ph0) / TWO_PI,
        )


def _sample_closed_form(flights, gamma, per_cycle, log, transient) -> Trajectory | None:
    """Dense samples of the closed-form flights (sticking parts: gap 0)."""
    if not flights:
        return None
    dt = TWO_PI / per_cycle
    t_begin = flights[0][0] * TWO_PI + flights[0][1].tau0
    t_end = flights[-1][0] * TWO_PI + flights[-1][1].tau0 + flights[-1][2]
    grid = np.arange(math.ceil(t_begin / dt), math.floor(t_end / dt) + 1) * dt
    h = np.zeros_like(grid)
    w = np.zeros_like(grid)
    for offset, fl, dur in flights:
        a = offset * TWO_PI + fl.tau0
        sel = (grid >= a) & (grid <= a + dur)
        for i in np.nonzero(sel)[0]:
            s = grid[i] - a
            h[i] = fl.gap(s)
            w[i] = fl.gap_rate(s)
    yp = gamma * np.sin(grid)
    vp = gamma * np.cos(grid)
    return Trajectory(time=grid, ball_position=yp + h, ball_velocity=vp + w, plate_position=yp, plate_velocity=vp, gap=h)


# -----------------------------------------------------------------------------
# convenience
# -----------------------------------------------------------------------------

_ENGINES = ("heyoka", "closed-form")


def get_engine(name: str = "heyoka", options=None, *, effects=None):
    """An engine by name: ``"heyoka"`` (default) or ``"closed-form"``."""
    if name not in _ENGINES:
        raise ParameterError("engine", name, f"must be one of {sorted(_ENGINES)}")
    if name == "heyoka":
        from dynsys.engines.heyoka import HeyokaEngine

        return HeyokaEngine(options, effects=effects)
    if effects is not None and not effects.is_paper:
        raise ParameterError("effects", effects, "the closed-form engine has the paper's model only (no drag, r = 0)")
    return ClosedFormEngine()


def simulate(
    gamma: float,
    *,
    n_impacts: int = 100,
    transient: int = 0,
    start: Start | None = None,
    max_cycles: float | None = None,
    dense: int = 0,
    engine: str = "heyoka",
    options=None,
    effects=None,
) -> RunResult:
    """Run the bouncing ball at Γ and return its impact records.

    Parameters
    ----------
    gamma : float
        Dimensionless acceleration Γ = 4π²f²A/g, > 1.
    n_impacts : int, default 100
        Impacts to record (after ``transient``).
    transient : int, default 0
        Impacts to discard first.
    start : Start, optional
        Initial condition (default: at rest on the plate at phase 0).
    max_cycles : float, optional
        Bound on plate cycles (default :func:`default_max_cycles`).
    dense : int, default 0
        Samples per cycle of a dense trajectory (0: none).
    engine : {"heyoka", "closed-form"}
    options : EngineOptions, optional
        heyoka accuracy options.
    effects : Effects, optional
        The model's effects (default: the paper's); drag needs ``engine="heyoka"``.

    Returns
    -------
    RunResult
        Phases in rad, velocities in g/ω.
    """
    return get_engine(engine, options, effects=effects).run(
        gamma, n_impacts=n_impacts, transient=transient, start=start, max_cycles=max_cycles, dense=dense
    )
