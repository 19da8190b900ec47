"""Run bookkeeping shared by every engine: argument checks, the cycle bound, the event log.

An engine records impacts and departures as (cycle offset, reduced time) pairs
in a ``_Log``; ``_Log.build`` turns them into
:class:`~dynsys.model.records.ImpactRecords` (phases reduced with Cody-Waite, so
they keep full precision over millions of impacts).
"""

from __future__ import annotations

import math

import numpy as np

from dynsys._validate import (
    ParameterError,
    check_gamma,
    check_nonnegative_int,
    check_positive,
    check_positive_int,
)
from dynsys.model import hybrid as model
from dynsys.model.hybrid import TWO_PI
from dynsys.model.records import ImpactRecords, Start

__all__ = ["default_max_cycles", "check_run"]

_CYCLES_SAFETY = 4.0

MAX_CYCLES_BOUND: float = 2.0**53
"""Largest ``max_cycles`` a run accepts: plate cycles beyond 2**53 are not exact in a double."""


def default_max_cycles(gamma: float, n_impacts: int, restitution: float = 0.0) -> float:
    """Default bound on plate cycles for ``n_impacts`` impacts at Γ (restitution r).

    A flight cannot outlast the time its parabola needs to fall to the plate's
    lowest point, at most ``2(Γ+1)`` rad from a departure at the plate's
    velocity, and a stick lasts less than one cycle.  A rebound leaves faster:
    ``v⁺ = u + r|w⁻|``, and the velocities a rebounding ball reaches stay below
    ``Γ(1+r)/(1-r)``, so flights scale with ``1/(1-r)``.  The bound is
    ``_CYCLES_SAFETY`` (4) times ``n_impacts * ((Γ+1)/(π(1-r)) + 1)`` plus 10 cycles.
    """
    return _CYCLES_SAFETY * n_impacts * ((gamma + 1.0) / (math.pi * (1.0 - restitution)) + 1.0) + 10.0




class _Log:
    """Raw event log in (cycle offset, reduced time) pairs."""

    __slots__ = ("imp_k", "imp_t", "imp_tl", "imp_w", "imp_stuck", "dep_k", "dep_t", "dep_tl", "dep_after")

    def __init__(self):
        # times are double-length (t, tl) in the frame of cycle offset k
        self.imp_k, self.imp_t, self.imp_tl, self.imp_w, self.imp_stuck = [], [], [], [], []
        # departures: dep_after[j] = index of the impact it follows (-1: initial);
        # an impact that is not stuck departs at once and needs no entry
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

    def build(self, gamma: float, transient: int, kinds=None) -> ImpactRecords:
        """The records (after ``transient`` impacts); ``kinds``: letters per impact (``"ISCc"``), else from stuck."""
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
        # an impact that is not stuck departs at once: its departure is the impact
        # itself, so engines need not log it (explicit departures below override)
        free = np.flatnonzero(~stuck) + 1
        dep_k[free] = k[free - 1]
        dep_ph[free] = ph[free - 1]
        have[free] = True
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
            kind=None if kinds is None else np.array(["ISCc".index(c) for c in kinds[:n]], dtype=np.uint8),
        )
        return rec[transient:]


def _check_run_args(gamma, n_impacts, transient, start, max_cycles, dense, restitution=0.0):
    gamma = check_gamma("gamma", gamma)
    n_impacts = check_positive_int("n_impacts", n_impacts)
    transient = check_nonnegative_int("transient", transient)
    if start is None:
        start = Start()
    elif not isinstance(start, Start):
        raise ParameterError("start", start, "must be a dynsys.Start")
    if max_cycles is None:
        max_cycles = default_max_cycles(gamma, n_impacts + transient, restitution)
    else:
        max_cycles = check_positive("max_cycles", max_cycles)
        if max_cycles > MAX_CYCLES_BOUND:
            raise ParameterError("max_cycles", max_cycles,
                                 f"must be <= 2**53 = {MAX_CYCLES_BOUND:.6g} plate cycles: the run's time frames "
                                 "count cycles exactly in doubles (the default bound follows from the impacts)")
    dense = check_nonnegative_int("dense", dense)
    return gamma, n_impacts, transient, start, max_cycles, dense


def check_run(engine: str, gamma: float, n_impacts: int, transient: int, budget=None) -> None:
    """The limits of one engine run, checked before it starts (every engine's ``run`` calls it).

    Γ for the engine (:func:`dynsys._limits.check_engine_gamma`: the phase rounding, and
    the per-flight cycles of an engine that steps through them), then the
    ``transient + n_impacts`` impacts, every one logged, against memory and the
    wall-clock budget (:func:`dynsys._limits.check_run_length`), naming
    ``transient`` or ``n_impacts``, whichever is larger.  ``budget``: a
    :class:`dynsys._budget.Budget`, seconds, or None (no limit).
    """
    from dynsys._limits import check_engine_gamma, check_run_length

    check_engine_gamma("gamma", gamma, engine)
    total = n_impacts + transient
    arg, val = ("transient", transient) if transient > n_impacts else ("n_impacts", n_impacts)
    check_run_length(arg, val, engine=engine, impacts=total, records=total, budget=budget)


def _budget_message(budget, n_done: int, n_target: int) -> str:
    return budget.message(f"{n_done} of {n_target} impacts recorded (kept)")


def _time_limit_message(max_cycles: float, n_done: int, n_target: int) -> str:
    return (
        f"bound reached: {max_cycles:g} plate cycles integrated with {n_done} of "
        f"{n_target} impacts; raise max_cycles to continue"
    )




def map_step_from_run(engine, phase: float, gamma: float, relative_velocity: float = -1.0, impact_law=None):
    """One impact-map step made from a two-impact ``engine.run`` (for engines without their own).

    The ball arrives at the plate at ``phase`` with ``relative_velocity`` (< 0);
    the engine applies its impact law at the start and records the next impact,
    whose phase, flight time and landing velocity are the engine's numbers.  The
    derivative is the closed-form expression of :func:`dynsys.step.kernel.derivatives`
    evaluated on them (not an independent derivative of the engine's flow).
    """
    from dynsys.step.kernel import MapStep, derivatives, failed_step

    kw = {} if impact_law is None else {"impact_law": impact_law}
    res = engine.run(gamma, n_impacts=2, start=Start(phase=phase, height=0.0, velocity=relative_velocity), **kw)
    rec = res.impacts
    if not res.ok or len(rec) < 2:
        return failed_step(res.message or f"{engine.name} run did not record the next impact",
                           stuck=bool(rec.stuck[0]) if len(rec) else False)
    stuck = bool(rec.stuck[0])
    dep = float(rec.takeoff_phase[0])
    delta = float(rec.flight_duration[1])
    w = float(rec.v_rel[1])
    a, b, _, _ = (0.0, 0.0, 0.0, 0.0) if stuck else derivatives(gamma, dep, delta, w)
    return MapStep(ok=True, phase=float(rec.phase[1]), cycles=int(rec.cycle[1] - rec.cycle[0]),
                   relative_velocity=w, flight_time=delta, stuck=stuck,
                   stick_time=float(rec.stick_duration[0]), departure_phase=dep, derivative=a,
                   velocity_derivative=b)
