"""The kernel engine: the closed-form impact step of :mod:`dynsys.step`, exact for the paper's model.

Each flight is the closed-form parabola of :mod:`dynsys.step.flight` and its
landing the monotone-Newton solve with a guaranteed bracket; impacts follow the
impact law object (:class:`dynsys.step.impact.ImpactLaw`).  No time stepping is
involved, so a run costs O(1) per impact at any Γ up to
:data:`dynsys.step.limits.KERNEL_MAX_GAMMA`.  It is the default engine for models
without drag (:func:`dynsys.engines.protocol.default_engine_name`); heyoka
integrates the same model as an ODE with events and is the independent check.

Registry names: ``"kernel"`` (and ``"closed-form"``, the name this engine had
before issue 9: the same class).
"""

from __future__ import annotations

import math

import numpy as np

from dynsys.engines.runlog import _check_run_args, _Log, _time_limit_message
from dynsys.model import hybrid as model
from dynsys.model.hybrid import TWO_PI, reduce_phase
from dynsys.model.records import RunResult, Start, Status, Trajectory
from dynsys.step.flight import Flight, land
from dynsys.step.impact import impact_law_for
from dynsys.step.kernel import MapStep, step
from dynsys.step.limits import check_kernel_gamma
from dynsys._validate import check_finite

__all__ = ["KernelEngine"]


class KernelEngine:
    """The closed-form step as an engine (``run`` and ``map_step``; see the module docstring).

    Parameters
    ----------
    impact_law : ImpactLaw or Effects, optional
        The impact law (default: the paper's completely inelastic impact).
    """

    name = "kernel"

    def __init__(self, impact_law=None):
        self.impact_law = impact_law_for(impact_law)

    def map_step(self, phase: float, gamma: float, *, relative_velocity: float = -1.0, impact_law=None) -> MapStep:
        """One impact-map step (closed form) with its derivative; ``phase`` in rad (any real)."""
        gamma = check_kernel_gamma("gamma", gamma)
        phase = check_finite("phase", phase)
        law = self.impact_law if impact_law is None else impact_law_for(impact_law)
        _, phase = reduce_phase(phase)
        return step(phase, gamma, model.takeoff_phase(gamma), law, relative_velocity)

    def run(self, gamma: float, *, n_impacts: int, transient: int = 0, start: Start | None = None,
            max_cycles: float | None = None, dense: int = 0, impact_law=None) -> RunResult:
        """Impacts from ``start`` (same contract as :meth:`dynsys.engines.heyoka.HeyokaEngine.run`).

        ``dense`` samples the closed-form parabola (per plate cycle); sticks have gap 0.
        """
        gamma, n_impacts, transient, start, max_cycles, dense = _check_run_args(
            gamma, n_impacts, transient, start, max_cycles, dense
        )
        check_kernel_gamma("gamma", gamma)
        law = self.impact_law if impact_law is None else impact_law
        if callable(law) and not hasattr(law, "departs"):
            # a legacy mode function (phase, Γ, tau_s) -> Mode
            fn = law
            law = impact_law_for(None)
            departs = lambda t, g, ts: fn(t, g, ts) == model.Mode.DEPART  # noqa: E731
        else:
            law = impact_law_for(law)
            departs = law.departs
        r = law.restitution
        g, tau_s, _ = model.gamma_parameters(gamma)
        log = _Log()
        k0, ph0 = reduce_phase(start.phase)
        t = ph0
        offset = k0
        total = n_impacts + transient
        flights = []  # (offset, Flight, duration) for dense sampling

        def impact(t, w):
            """Record an impact at t with landing velocity w; the pending departure or None (stick)."""
            wp = -r * w if r else 0.0
            if wp > 0.0:
                log.impact(offset, t, 0.0, w, False)
                return (t, 0.0, wp)
            dep = departs(t, g, tau_s)
            log.impact(offset, t, 0.0, w, not dep)
            return (t, 0.0, 0.0) if dep else None

        # pending departure state: (t_dep, h0, w0) or None if stuck
        if start.on_plate:
            pending = (t, 0.0, 0.0) if departs(t, g, tau_s) else None
        elif start.height == 0.0 and start.velocity < 0.0:
            pending = impact(t, start.velocity)
        else:
            pending = (t, start.height, start.velocity)
        if pending is not None and (start.on_plate or start.height == 0.0 and start.velocity < 0.0):
            log.departure(offset, t, 0.0)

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
            ok, s, w, _, msg = land(g, t_dep, h0, w0, tau_s)
            if not ok:
                status, message = Status.FAILED, msg
                break
            t = t_dep + s
            if offset - k0 + (t - ph0) / TWO_PI > max_cycles:
                status = Status.TIME_LIMIT
                message = _time_limit_message(max_cycles, max(len(log.imp_t) - transient, 0), n_impacts)
                break
            if dense and len(log.imp_t) >= transient:
                flights.append((offset, Flight(g, t_dep, h0, w0), s))
            k, t_red = reduce_phase(t)
            pending = impact(t, w)
            t = t_red
            offset += k
            if pending is not None:
                pending = (t, 0.0, pending[2])
                log.departure(offset, t, 0.0)
        traj = _sample_closed_form(flights, g, dense) if dense else None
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


def _sample_closed_form(flights, gamma, per_cycle) -> Trajectory | None:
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
