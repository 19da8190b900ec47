"""The heyoka engine, ``simulate()`` and the engine options.

* :class:`HeyokaEngine` integrates the gap equations of :mod:`dynsys.model.hybrid`
  with heyoka's Taylor method and finds impacts, take-offs and window ends by
  event detection.  One integrator is compiled per (tol, high_accuracy) per
  process and reused for every Γ (Γ, tau_s, tau_e are runtime parameters).
* The closed-form engine is the kernel, :class:`dynsys.engines.kernel.KernelEngine`
  (``ClosedFormEngine`` is its former name, resolved lazily from here).

Both implement the :class:`dynsys.engines.protocol.Engine` interface
(``run(gamma, *, n_impacts, transient=0, start=Start(), max_cycles=None, dense=0)``
returning a :class:`~dynsys.model.records.RunResult`, and ``map_step``), share the
impact law object (:data:`inelastic_impact`, :mod:`dynsys.step.impact`) and the run
bookkeeping (:mod:`dynsys.engines.runlog`).

Every run is bounded: by the number of impacts asked for and by a bound on
plate cycles (:func:`default_max_cycles`), and the result says which bound
ended it.  The integrator time is kept reduced to a few periods (Cody-Waite),
so phases keep full precision over millions of impacts.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from typing import Callable

import numpy as np

from dynsys.model import hybrid as model
from dynsys._validate import (
    ParameterError,
    check_positive,
)
from dynsys.step.flight import Flight, find_landing
from dynsys.step.impact import INELASTIC
from dynsys.engines.runlog import _Log, _check_run_args, _time_limit_message, default_max_cycles  # noqa: F401
from dynsys.model.hybrid import TWO_PI, Mode, reduce_phase
from dynsys.model.records import RunResult, Start, Status, Trajectory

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

DEFAULT_TOL: float = 2.220446049250313e-16
"""Default heyoka tolerance: double-precision machine epsilon (heyoka's own default)."""

REDUCE_EVERY: float = 4.0 * TWO_PI
"""After an impact past this integrator time (rad), the run pauses to reduce the
time to [0, 2π); keeps ``sin(t)`` accurate to ~1e-15 rad at any cycle count."""

MAX_STEPS_PER_CHUNK: int = 200_000
"""Bound on Taylor steps in one propagate call (between two time reductions)."""


NEAR_ONE_GAMMA: float = 1e-6
"""Below Γ - 1 = NEAR_ONE_GAMMA, flights are integrated with steps of at most four
take-off-window widths (see :meth:`HeyokaEngine.run`)."""

SHORT_FIRST_FLIGHT: float = 1e-6
"""A first flight from contact shorter than this (rad) is solved in closed form."""

START_CONTACT_TOL: float = 1e-12
"""A start whose height above the plate is at most this times ``gap_scale(Γ)``
(g/ω²) has its first flight solved in closed form: its landing, if any, comes
within ~1e-6 rad, closer to the start than heyoka's event detection resolves."""


# -----------------------------------------------------------------------------
# impact law and bookkeeping (shared by both engines)
# -----------------------------------------------------------------------------


inelastic_impact = INELASTIC
"""The paper's completely inelastic impact (:data:`dynsys.step.impact.INELASTIC`):
callable as ``law(phase, Γ, tau_s) -> Mode`` by the engines' impact callbacks."""

_DEPART, _STUCK = Mode.DEPART, Mode.STUCK
_departs = model.departs_immediately


# -----------------------------------------------------------------------------
# heyoka engine
# -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, kw_only=True)
class EngineOptions:
    """Accuracy settings of the heyoka engine.

    Parameters
    ----------
    tol : float, default :data:`DEFAULT_TOL` (2.22e-16)
        heyoka's tolerance (mixed absolute/relative).  Must be in (0, 1).
    high_accuracy : bool, default False
        heyoka's ``high_accuracy`` mode (compensated summation; slower).
    """

    tol: float = DEFAULT_TOL
    high_accuracy: bool = False

    def __post_init__(self):
        tol = check_positive("tol", self.tol)
        if not tol < 1.0:
            raise ParameterError("tol", self.tol, "must be < 1")
        object.__setattr__(self, "tol", tol)
        if not isinstance(self.high_accuracy, bool):
            raise ParameterError("high_accuracy", self.high_accuracy, "must be True or False")


class _Ctx:
    """Mutable per-run state reached by the callbacks."""

    __slots__ = (
        "log", "gamma", "tau_s", "scale", "fine_dt", "pars", "state", "offset", "n", "n_target", "impact_law", "mode",
    )


class _ImpactCB:
    """Impact (FLIGHT): record, apply the impact law, switch to DEPART or STUCK.

    Runs once per impact, so it is written for speed: appends are inlined and
    the default impact law is called directly.
    """

    def __init__(self):
        self.ctx = None

    def __call__(self, ta, d_sgn):
        c = self.ctx
        t, tl = ta.dtime
        st = c.state
        log = c.log
        k = c.offset
        log.imp_k.append(k)
        log.imp_t.append(t)
        log.imp_tl.append(tl)
        log.imp_w.append(float(st[1]) * c.scale)
        st[0] = 0.0
        st[1] = 0.0
        p = c.pars
        p[_P_FLIGHT] = 0.0
        law = c.impact_law
        if law is None:
            depart = _departs(t + tl, c.gamma, c.tau_s)
        else:
            depart = law(t + tl, c.gamma, c.tau_s) is Mode.DEPART
        if depart:
            p[_P_DEPART] = 1.0
            c.mode = _M_DEPART
            log.imp_stuck.append(False)
            log.dep_k.append(k)
            log.dep_t.append(t)
            log.dep_tl.append(tl)
            log.dep_after.append(len(log.imp_t) - 1)
        else:
            p[_P_STUCK] = 1.0
            c.mode = _M_STUCK
            log.imp_stuck.append(True)
        c.n += 1
        return c.n < c.n_target and t < REDUCE_EVERY and not c.fine_dt


class _EdgeCB:
    """Take-off (in STUCK, Eq. (1)) or window end (in DEPART): one shared event."""

    def __init__(self):
        self.ctx = None

    def __call__(self, ta, d_sgn):
        c = self.ctx
        p = c.pars
        if c.mode == _M_STUCK:
            # take-off: the relative state is already exactly zero while stuck
            p[_P_STUCK] = 0.0
            p[_P_DEPART] = 1.0
            c.mode = _M_DEPART
            t, tl = ta.dtime
            c.log.departure(c.offset, t, tl)
            if c.fine_dt:
                return False  # the outer loop switches to short steps for the flight
        else:
            p[_P_DEPART] = 0.0
            p[_P_FLIGHT] = 1.0
            c.mode = _M_FLIGHT
        return True


_P_FLIGHT, _P_DEPART, _P_STUCK = model.PAR_FLIGHT, model.PAR_DEPART, model.PAR_STUCK
_M_FLIGHT, _M_DEPART, _M_STUCK = int(Mode.FLIGHT), int(Mode.DEPART), int(Mode.STUCK)


_CACHE: dict = {}
_CACHE_LOCK = threading.Lock()
_COMPILES = [0]


def compile_count() -> int:
    """How many heyoka integrators this process has compiled (for tests/benchmarks)."""
    return _COMPILES[0]


def _compiled(opts: EngineOptions):
    key = (opts.tol, opts.high_accuracy)
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
        if hit is not None:
            return hit
        import heyoka as hy

        eq = model.build_equations()
        neg = hy.event_direction.negative
        # cooldown 0: every event masks itself by switching mode in its callback,
        # so there is no root to re-detect; an automatic cooldown would hide the
        # genuine second impact of a very short flight.
        events = [
            hy.t_event(eq["impact"], callback=_ImpactCB(), direction=neg, cooldown=0.0),
            hy.t_event(eq["edge"], callback=_EdgeCB(), cooldown=0.0),
        ]
        ta = hy.taylor_adaptive(
            eq["sys"],
            [0.0, 0.0],
            pars=[2.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0],
            t_events=events,
            tol=opts.tol,
            high_accuracy=opts.high_accuracy,
        )
        _COMPILES[0] += 1
        ctx = _Ctx()
        for ev in ta.t_events:
            ev.callback.ctx = ctx
        # views stay valid for the integrator's lifetime
        ctx.state = ta.state
        ctx.pars = ta.pars
        hit = (ta, ctx, threading.Lock())
        _CACHE[key] = hit
        return hit


class HeyokaEngine:
    """The hybrid system integrated by heyoka (Taylor method with event detection).

    Parameters
    ----------
    options : EngineOptions, optional
        Tolerance and accuracy mode; default :class:`EngineOptions()`
        (tol = :data:`DEFAULT_TOL`).

    Notes
    -----
    The integrator is compiled on first use and cached per process for each
    distinct ``options``; runs at different Γ reuse it (Γ is ``hy.par[0]``).
    A run holds a lock on the shared integrator: use processes, not threads,
    for parallel sweeps.
    """

    name = "heyoka"

    def __init__(self, options: EngineOptions | None = None):
        if options is None:
            options = EngineOptions()
        elif not isinstance(options, EngineOptions):
            raise ParameterError("options", options, "must be a dynsys.EngineOptions")
        self.options = options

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
        """Run until ``transient + n_impacts`` impacts or ``max_cycles`` cycles.

        Parameters
        ----------
        gamma : float
            Γ > 1 (dimensionless).
        n_impacts : int
            Impacts to record after the transient (>= 1).
        transient : int, default 0
            Impacts to run and discard first.
        start : Start, optional
            Initial condition; default: at rest on the plate at phase 0.
        max_cycles : float, optional
            Bound on plate cycles; default :func:`default_max_cycles`.
        dense : int, default 0
            Samples per plate cycle of a dense trajectory over the recorded part
            (0: none; dense output is only computed when asked for).
        impact_law : callable, default :func:`inelastic_impact`

        Returns
        -------
        RunResult
        """
        gamma, n_impacts, transient, start, max_cycles, dense = _check_run_args(
            gamma, n_impacts, transient, start, max_cycles, dense
        )
        if getattr(impact_law, "restitution", 0.0):
            # the callbacks here apply w⁺ = 0 only: refuse rather than silently drop r
            raise ParameterError("impact_law", impact_law, "this heyoka engine integrates the completely inelastic "
                                                           "impact (r = 0) only; use engine='kernel' for r > 0")
        import heyoka as hy

        ta, ctx, lock = _compiled(self.options)
        with lock:
            return self._run(hy, ta, ctx, gamma, n_impacts, transient, start, max_cycles, dense, impact_law)

    def map_step(self, phase: float, gamma: float, *, relative_velocity: float = -1.0, impact_law=None):
        """One impact-map step on the heyoka flow (a two-impact run; see
        :func:`dynsys.engines.runlog.map_step_from_run`).  Interim until the
        variational-equation derivative lands (docs/engine-heyoka.md)."""
        from dynsys.engines.runlog import map_step_from_run

        _, phase = reduce_phase(phase)
        return map_step_from_run(self, phase, gamma, relative_velocity, impact_law)

    def _run(self, hy, ta, ctx, gamma, n_impacts, transient, start, max_cycles, dense, impact_law):
        g, tau_s, tau_e = model.gamma_parameters(gamma)
        log = _Log()
        sigma = model.gap_scale(g)
        # None selects the inlined default law in the impact callback
        law = None if impact_law is inelastic_impact else impact_law
        ctx.log, ctx.gamma, ctx.tau_s, ctx.impact_law, ctx.scale = log, g, tau_s, law, sigma
        ctx.n = 0
        pars, st = ctx.pars, ctx.state
        pars[model.PAR_GAMMA], pars[model.PAR_TAU_S], pars[model.PAR_TAU_E] = g, tau_s, tau_e
        pars[model.PAR_INV_SCALE] = 1.0 / sigma
        # Γ → 1⁺: flights last ~ the window width (1e-5 rad at Γ-1 = 1e-11) while a
        # Taylor step is ~1 rad, and heyoka's polynomial root finder fails on event
        # polynomials spanning that many orders of magnitude.  Below
        # NEAR_ONE_GAMMA the steps of each flight are bounded by 4 window widths
        # (sticks keep long steps: the run pauses at every take-off and impact).
        ctx.fine_dt = 4.0 * (tau_e - tau_s) if g - 1.0 < NEAR_ONE_GAMMA else 0.0
        k0, ph0 = reduce_phase(start.phase)
        ctx.offset = k0
        ta.time = ph0
        total = n_impacts + transient

        def set_mode(m):
            pars[model.PAR_FLIGHT], pars[model.PAR_DEPART], pars[model.PAR_STUCK] = model.mode_parameters(m)
            ctx.mode = int(m)

        st[0] = 0.0
        st[1] = 0.0
        if start.on_plate:
            if impact_law(ph0, g, tau_s) == Mode.DEPART:
                set_mode(Mode.DEPART)
                log.departure(k0, ph0, 0.0)
            else:
                set_mode(Mode.STUCK)
        elif start.height == 0.0 and start.velocity < 0.0:
            # hits the plate at the start instant: apply the impact law here,
            # not through an event root at the start time
            set_mode(Mode.FLIGHT)
            st[1] = start.velocity / sigma
            ctx.n_target = total
            ta.t_events[0].callback(ta, 0)
        elif start.height <= START_CONTACT_TOL * sigma:
            # In contact, or nearly, and not moving into the plate.  The gap has
            # a root at (or next to) the start, where heyoka's root finding is
            # ill-posed: a later root in the same step can be missed.
            fl = Flight(g, ph0, start.height, start.velocity)
            land = find_landing(fl, tau_s)
            if start.height == 0.0 and land.duration > SHORT_FIRST_FLIGHT:
                # leaves upwards.  Inside the window h'' > 0 until tau_e: DEPART
                # as after an instantaneous collision.  Outside it the gap stays
                # >= w s/2 > 0 for s <= w/(Γ+1) (|h''| <= Γ+1): fly that long with
                # the impact event disarmed, then arm it unless the window has
                # begun (then the window end arms it).
                set_mode(Mode.DEPART)
                st[1] = start.velocity / sigma
                ctx.n_target = total
                if not model.in_takeoff_window(ph0, g):
                    ta.propagate_until(ph0 + start.velocity / (g + 1.0))
                    if ctx.mode == Mode.DEPART and not model.in_takeoff_window(ta.time, g):
                        set_mode(Mode.FLIGHT)
            else:
                # a landing closer to the start than event detection resolves
                # (or a start 1e-300 above the plate): this flight in closed form
                set_mode(Mode.FLIGHT)
                k, ph = reduce_phase(ph0 + land.duration)
                ctx.offset += k
                ta.time = ph
                st[1] = min(land.relative_velocity, 0.0) / sigma
                ctx.n_target = total
                ta.t_events[0].callback(ta, 0)
        else:
            set_mode(Mode.FLIGHT)
            st[0] = start.height / sigma
            st[1] = start.velocity / sigma

        status, message = Status.COMPLETED, ""
        samples = []
        phases = [(transient, False), (total, dense > 0)] if (dense and transient) else [(total, dense > 0)]
        for target, want_dense in phases:
            ctx.n_target = target
            while ctx.n < target:
                elapsed = ctx.offset - k0 + (ta.time - ph0) / TWO_PI
                remaining = max_cycles - elapsed
                if remaining <= 0.0:
                    status = Status.TIME_LIMIT
                    message = _time_limit_message(max_cycles, max(ctx.n - transient, 0), n_impacts)
                    break
                t_from = ta.time
                t_bound = t_from + remaining * TWO_PI
                # long flights are cut into chunks too, so that sin(t) is never
                # evaluated at a large t (ulp(t) would become a phase error)
                t_stop = min(t_bound, REDUCE_EVERY + TWO_PI)
                kw = {}
                if ctx.fine_dt and ctx.mode != Mode.STUCK:
                    kw["max_delta_t"] = ctx.fine_dt
                res = ta.propagate_until(t_stop, max_steps=MAX_STEPS_PER_CHUNK, c_output=want_dense, **kw)
                oc = res[0]
                if want_dense and res[4] is not None:
                    samples.append((ctx.offset, t_from, ta.time, res[4]))
                if oc == hy.taylor_outcome.time_limit and t_stop == t_bound:
                    status = Status.TIME_LIMIT
                    message = _time_limit_message(max_cycles, max(ctx.n - transient, 0), n_impacts)
                    break
                if oc == hy.taylor_outcome.step_limit:
                    status = Status.FAILED
                    message = f"heyoka reached {MAX_STEPS_PER_CHUNK} steps without an impact (Γ={gamma!r})"
                    break
                if oc == hy.taylor_outcome.err_nf_state:
                    status = Status.FAILED
                    message = f"heyoka produced a non-finite state (Γ={gamma!r})"
                    break
                # stopped by the impact callback or at a chunk end: reduce the
                # time (the equations are 2π-periodic in t) and go on
                hi, lo = ta.dtime
                k, ph = reduce_phase(hi)
                s_ = ph + lo  # renormalise the double-length pair
                ta.dtime = (s_, lo - (s_ - ph))
                ctx.offset += k
            if status != Status.COMPLETED:
                break

        cycles = ctx.offset - k0 + (ta.time - ph0) / TWO_PI
        traj = _sample_dense(samples, g, dense, sigma) if dense else None
        ctx.log = None
        return RunResult(
            status=status,
            message=message,
            gamma=gamma,
            impacts=log.build(g, transient),
            transient=transient,
            trajectory=traj,
            engine=self.name,
            cycles=cycles,
        )


def _sample_dense(samples, gamma, per_cycle, sigma=1.0) -> Trajectory | None:
    ts, hs, ws = [], [], []
    dt = TWO_PI / per_cycle
    for offset, t0, t1, co in samples:
        base = offset * TWO_PI
        # grid aligned to whole fractions of a cycle in absolute time
        first = math.ceil((base + t0) / dt - 1e-12)
        last = math.floor((base + t1) / dt + 1e-12)
        if last < first:
            continue
        grid_abs = np.arange(first, last + 1) * dt
        grid = grid_abs - base
        grid = np.clip(grid, t0, t1)
        # evaluate on the whole grid at once (a scalar call returns a view of a
        # buffer that the next call overwrites)
        vals = np.array(co(np.ascontiguousarray(grid, dtype=float)), copy=True).reshape(len(grid), -1)
        ts.append(grid_abs)
        hs.append(vals[:, 0] * sigma)
        ws.append(vals[:, 1] * sigma)
    if not ts:
        return None
    t = np.concatenate(ts)
    h = np.concatenate(hs)
    w = np.concatenate(ws)
    t, idx = np.unique(t, return_index=True)
    h, w = h[idx], w[idx]
    yp = gamma * np.sin(t)
    vp = gamma * np.cos(t)
    return Trajectory(time=t, ball_position=yp + h, ball_velocity=vp + w, plate_position=yp, plate_velocity=vp, gap=h)


# -----------------------------------------------------------------------------
# convenience
# -----------------------------------------------------------------------------

def get_engine(name: str = "heyoka", options: EngineOptions | None = None):
    """An engine by registry name (:data:`dynsys.engines.protocol.ENGINES`); ``options`` for heyoka."""
    from dynsys.engines.protocol import get_engine as _get

    if name == "heyoka":
        return HeyokaEngine(options)
    return _get(name)


def __getattr__(name):
    # the closed-form engine is the kernel (issue 9); imported lazily (no import cycle)
    if name == "ClosedFormEngine":
        from dynsys.engines.kernel import KernelEngine

        return KernelEngine
    raise AttributeError(name)


def simulate(
    gamma: float,
    *,
    n_impacts: int = 100,
    transient: int = 0,
    start: Start | None = None,
    max_cycles: float | None = None,
    dense: int = 0,
    engine="heyoka",
    options: EngineOptions | None = None,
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
    engine : {"heyoka", "kernel"} or an Engine, default "heyoka"
        ``simulate`` integrates the flow with heyoka unless told otherwise (the
        analysis layer, maps, orbits and cascades, defaults to the kernel);
        ``"kernel"`` is the closed-form step (``"closed-form"``: its former name).
    options : EngineOptions, optional
        heyoka accuracy options.

    Returns
    -------
    RunResult
        Phases in rad, velocities in g/ω.
    """
    from dynsys.engines.protocol import resolve_engine

    eng = HeyokaEngine(options) if engine == "heyoka" else resolve_engine(engine)
    return eng.run(
        gamma, n_impacts=n_impacts, transient=transient, start=start, max_cycles=max_cycles, dense=dense
    )
