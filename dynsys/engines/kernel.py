"""The kernel engine: the closed-form impact step of :mod:`dynsys.step`, for every closed-form effect.

Each flight is the closed-form parabola of :mod:`dynsys.step.flight` and its
landing the monotone-Newton solve with a guaranteed bracket; impacts follow the
impact law ``w⁺ = -r w⁻`` with the take-off window rule, and with r > 0 the
chatter rule of :mod:`dynsys.model.chatter` (a rigorous jump to the accumulation
point of a Zeno sequence of hops).  No time stepping is involved, so a run costs
O(1) per impact at any Γ up to :data:`dynsys.step.limits.KERNEL_MAX_GAMMA`.

The engine runs the cores of :mod:`dynsys.step.kernel` — compiled with numba
when the job is large enough to repay starting the compiler, else as Python:
the same source and the same bits (:func:`dynsys.step.compiled.kernels`).  A
custom :class:`~dynsys.step.impact.ImpactLaw` that overrides ``departs`` runs on
the Python form with that rule (:func:`dynsys.step.kernel.core_for`).

It is the default engine for every model without drag
(:func:`dynsys.engines.protocol.default_engine_name`); heyoka integrates the same
model as an ODE with events and is the independent check.  Registry names:
``"kernel"`` (and ``"closed-form"``, the name this engine had before issue 9).
"""

from __future__ import annotations

import math

import numpy as np

from dynsys._validate import ParameterError, check_finite, check_positive, check_positive_int
from dynsys.config.effects import Effects, check_effects
from dynsys.engines.runlog import _check_run_args, _time_limit_message
from dynsys.model import hybrid as model
from dynsys.model.chatter import CHATTER_TOL, MAX_CHATTER_IMPACTS
from dynsys.model.hybrid import TWO_PI, reduce_phase
from dynsys.model.records import ImpactRecords, RunResult, Start, Status, Trajectory
from dynsys.step import compiled, kernel as K
from dynsys.step.flight import Flight
from dynsys.step.impact import ImpactLaw, check_same_restitution, impact_law_for
from dynsys.step.limits import check_kernel_gamma

__all__ = ["KernelEngine", "check_relative_velocity"]


class _ModeLaw(ImpactLaw):
    """A legacy impact law ``law(phase, Γ, tau_s) -> Mode`` as an ImpactLaw (r = 0, its ``departs``)."""

    def __init__(self, fn):
        super().__init__(0.0)
        object.__setattr__(self, "_fn", fn)

    def departs(self, phase, gamma, tau_s=None):
        return self._fn(phase, gamma, tau_s) == model.Mode.DEPART


def _law(impact_law):
    """An ImpactLaw from an ImpactLaw, an Effects, a legacy mode function or None."""
    if callable(impact_law) and not hasattr(impact_law, "departs"):
        return _ModeLaw(impact_law)
    law = impact_law_for(impact_law)
    if type(law).rebound is not ImpactLaw.rebound:
        raise ParameterError("impact_law", law, "overrides rebound(): the impact law is w⁺ = -r w⁻ with its "
                                                "restitution r; customise departs() (the window rule) instead")
    return law


def check_relative_velocity(relative_velocity, r: float) -> float:
    """The landing velocity w⁻ of a map state (g/ω, <= 0); required when it matters (r > 0)."""
    if relative_velocity is None:
        if r > 0.0:
            raise ParameterError("relative_velocity", None, "is required with restitution r > 0: the map's state "
                                                            "is (phase, w⁻) and the rebound is -r w⁻")
        return -1.0
    w = check_finite("relative_velocity", relative_velocity)
    if w > 0.0:
        raise ParameterError("relative_velocity", relative_velocity, "must be <= 0 (a landing: the ball meets the "
                                                                    "plate from above)")
    return w


class KernelEngine:
    """The closed-form step as an engine (``run``, ``map_step``, ``map_steps``; module docstring).

    Parameters
    ----------
    impact_law : ImpactLaw or Effects, optional
        The impact law (default: the paper's completely inelastic impact).
    effects : Effects, optional
        The model's effects: restitution r (``w⁺ = -r w⁻``, with chattering).  Drag
        has no closed-form flight: refused (use ``engine="heyoka"``).
    chatter_tol : float, default :data:`dynsys.model.chatter.CHATTER_TOL`
        Largest accepted error bound (rad) of a jump to a chatter's accumulation point.
    max_chatter : int, default :data:`dynsys.model.chatter.MAX_CHATTER_IMPACTS`
        Bound on the exact hops of one chatter; reaching it fails the step / ends the run.
    """

    name = "kernel"

    def __init__(self, impact_law=None, *, effects: Effects | None = None, chatter_tol: float = CHATTER_TOL,
                 max_chatter: int = MAX_CHATTER_IMPACTS):
        if check_effects(effects) is not None:
            if effects.drag is not None:
                raise ParameterError("effects", effects, "engine 'kernel' has no drag (no closed-form flight): "
                                                         "use engine='heyoka'")
        law = _law(impact_law if impact_law is not None else effects)
        check_same_restitution(impact_law, law, effects)
        self.impact_law = law
        self.effects = Effects(restitution=law.restitution)
        self.chatter_tol = check_positive("chatter_tol", chatter_tol)
        self.max_chatter = check_positive_int("max_chatter", max_chatter)

    def __repr__(self):
        return f"KernelEngine(effects={self.effects!r})"

    def with_effects(self, effects: Effects) -> "KernelEngine":
        """The same engine (chatter bounds) built for other ``effects`` (drag refused)."""
        return KernelEngine(effects=effects, chatter_tol=self.chatter_tol, max_chatter=self.max_chatter)

    # -- the map -------------------------------------------------------------------

    def _use(self, law, work):
        """(law, cores): the compiled or Python cores for ``law`` (its own window rule: Python)."""
        law = self.impact_law if law is None else _law(law)
        if K.custom_departs(law):
            return law, None
        return law, compiled.kernels(self._work(work, law))

    def _work(self, steps: int, law) -> int:
        """The work of ``steps`` map steps for :func:`dynsys.step.compiled.kernels`: landings, hops included.

        With r > 0 a step may chatter: its hops (about log(chatter_tol)/log r of them,
        at most ``max_chatter``) each cost a landing solve, so the step counts as that many.
        """
        r = law.restitution
        if r == 0.0:
            return steps
        hops = self.max_chatter if r >= 1.0 - 1e-12 else min(self.max_chatter,
                                                              int(math.log(self.chatter_tol) / math.log(r)) + 1)
        return steps * (1 + hops)

    def map_step(self, phase: float, gamma: float, *, relative_velocity: float | None = None,
                 impact_law=None) -> K.MapStep:
        """One impact-map step (closed form) with its derivatives.

        Parameters
        ----------
        phase : float
            Impact phase φ, rad (any real; reduced mod 2π).
        gamma : float
            Γ > 1.
        relative_velocity : float, optional
            Landing velocity w⁻ <= 0 (g/ω) of the impact; required with r > 0 (the
            paper's r = 0 map forgets it).
        impact_law : ImpactLaw, optional
            Overrides the engine's.

        Returns
        -------
        MapStep
        """
        gamma = check_kernel_gamma("gamma", gamma)
        phase = check_finite("phase", phase)
        law, cores = self._use(impact_law, 1)
        w = check_relative_velocity(relative_velocity, law.restitution)
        _, phase = reduce_phase(phase)
        return K.step(phase, gamma, model.takeoff_phase(gamma), law, w, tol=self.chatter_tol,
                      max_hops=self.max_chatter, core=None if cores is None else cores.map_step)

    def map_steps(self, phase: float, gamma: float, m: int, *, relative_velocity: float | None = None,
                  jacobians: bool = True, impact_law=None) -> K.MapSteps:
        """``m`` successive map steps from the impact (phase, w⁻), with the derivatives of their composition.

        One call into the (compiled) :func:`dynsys.step.kernel.compose_core`: what
        Newton's method, continuation and the locators take per iteration.  Units
        as :meth:`map_step`; ``jacobians`` False skips the per-step Jacobians (the
        monodromy matrix and the parameter columns are always returned).
        """
        gamma = check_kernel_gamma("gamma", gamma)
        phase = check_finite("phase", phase)
        m = check_positive_int("m", m)
        law = self.impact_law if impact_law is None else _law(impact_law)
        w = check_relative_velocity(relative_velocity, law.restitution)
        _, phase = reduce_phase(phase)
        return self.compose(phase, w, gamma, m, jacobians, law)

    def compose_raw(self, phase: float, w: float, gamma: float, m: int, out, law=None):
        """The composition's raw outputs into the caller's arrays ``out`` (:func:`dynsys.step.compiled.outputs_compose`).

        For inner loops that evaluate the same m-step map many times (continuation):
        no record is built and the arrays are reused.  Returns the tuple of
        :func:`dynsys.step.kernel.compose_core`.
        """
        law = self.impact_law if law is None else law
        fn = K.core_for(law, K.compose_core) if K.custom_departs(law) else compiled.kernels(self._work(m, law)).compose
        return fn(phase, w, gamma, model.takeoff_phase(gamma), law.restitution, self.chatter_tol, self.max_chatter,
                  m, compiled.hop_buffer(), *out)

    def compose(self, phase: float, w: float, gamma: float, m: int, jacobians: bool = True, law=None) -> K.MapSteps:
        """:meth:`map_steps` for callers that have validated their arguments (phase reduced, w⁻ <= 0).

        The orbit layer's inner loops (Newton, continuation, locators) call this:
        one compiled call and one record, no argument checks.
        """
        law = self.impact_law if law is None else law
        if K.custom_departs(law):
            fn = K.core_for(law, K.compose_core)
        else:
            fn = compiled.kernels(self._work(m, law)).compose
        out = compiled.outputs_compose(m, jacobians)
        code, n, m00, m01, m10, m11, p0, p1, q0, q1, cyc = fn(
            phase, w, gamma, model.takeoff_phase(gamma), law.restitution, self.chatter_tol, self.max_chatter, m,
            compiled.hop_buffer(), *out)
        return K.map_steps_record(code, n, out, (m00, m01, m10, m11), (p0, p1), (q0, q1), cyc, engine=self.name,
                                  with_jacobians=jacobians)

    # -- the model's geometry -------------------------------------------------------

    def takeoff_window(self, gamma: float) -> tuple[float, float]:
        """The take-off window (tau_s, tau_e) at Γ (rad): Γ sin tau > 1 inside (Eq. (1))."""
        ts = model.takeoff_phase(check_kernel_gamma("gamma", gamma))
        return ts, math.pi - ts

    def flight_minimum(self, departure: float, gamma: float, w0: float, s_lo: float, s_hi: float):
        """The local minimum of the gap of the flight from ``departure`` (rad) with relative velocity w0 (g/ω).

        Looked for where the gap's rate h' crosses zero upward in [s_lo, s_hi] (rad
        after the departure; h' increases there when the interval lies in one take-off
        window, where h'' > 0).  Returns ``(h_min g/ω², s_min rad)``: at an end of the
        interval when h' does not change sign in it.  The closed-form gap
        (:class:`dynsys.step.flight.Flight`) solved with brentq.
        """
        from scipy.optimize import brentq

        fl = Flight(check_kernel_gamma("gamma", gamma), float(departure), 0.0, float(w0))
        da, db = fl.gap_rate(s_lo), fl.gap_rate(s_hi)
        if da >= 0.0:
            s = s_lo
        elif db <= 0.0:
            s = s_hi
        else:
            s = brentq(fl.gap_rate, s_lo, s_hi, xtol=1e-15, rtol=8.9e-16, maxiter=200)
        return fl.gap(s), s

    # -- runs ----------------------------------------------------------------------

    def run(self, gamma: float, *, n_impacts: int, transient: int = 0, start: Start | None = None,
            max_cycles: float | None = None, dense: int = 0, impact_law=None) -> RunResult:
        """Impacts from ``start`` (same contract as :meth:`dynsys.engines.heyoka.HeyokaEngine.run`).

        With r > 0 every exact hop is an impact (kind ``c``; a chatter's first impact
        is ``C``), ``chatters`` lists the jumps to accumulation points with their error
        bounds, and a chatter that reaches ``max_chatter`` hops ends the run FAILED
        with ``bound_reached="chatter"``.  ``dense`` samples the closed-form flights
        (per plate cycle; times at rest have gap 0).
        """
        r_law = (self.impact_law if impact_law is None else _law(impact_law)).restitution
        gamma, n_impacts, transient, start, max_cycles, dense = _check_run_args(
            gamma, n_impacts, transient, start, max_cycles, dense, r_law
        )
        check_kernel_gamma("gamma", gamma)
        law, cores = self._use(impact_law, n_impacts + transient)
        r = law.restitution
        tau_s = model.takeoff_phase(gamma)
        k0, ph0, on_plate, landing, h0, w0 = start.core_state()
        # dense output samples the flight that ends at the first recorded impact too: record the
        # impact before it (the last transient one) and drop it afterwards
        extra = 1 if (dense and transient > 0) else 0
        out = compiled.outputs_run((n_impacts + extra,))
        fn = K.core_for(law, K.run_core) if cores is None else cores.run
        code, n_rec, done, cycles, bound = fn(gamma, tau_s, r, self.chatter_tol, self.max_chatter, ph0, int(k0), h0,
                                              w0, on_plate, landing, transient - extra, float(max_cycles), *out,
                                              np.empty((4, n_impacts + extra + 1)))
        full = _records(out, int(n_rec), gamma)
        rec = full[extra:]
        n_rec = max(int(n_rec) - extra, 0)
        out = tuple(a[extra:] for a in out)
        status, message, bound_reached = Status.COMPLETED, "", ""
        if bound:
            status, bound_reached = Status.TIME_LIMIT, "cycles"
            message = _time_limit_message(max_cycles, int(n_rec), n_impacts)
        elif code == K.STEP_CHATTER_BOUND:
            status, bound_reached = Status.FAILED, "chatter"
            message = f"chatter bound of {self.max_chatter} exact hops reached (max_chatter)"
        elif code != K.STEP_OK:
            status, message = Status.FAILED, K.STEP_MESSAGES[int(code)]
        ch = out[7][: int(n_rec)]
        chatters = tuple({"index": int(i), "hops": int(ch[i, 0]), "accumulation_phase": float(ch[i, 1]),
                          "error_bound": float(ch[i, 2]), "takeoff_phase": float(ch[i, 3])}
                         for i in np.flatnonzero(rec.kind == K.KIND_C) if math.isfinite(ch[i, 0]))
        traj = None
        if dense:
            first = None
            if not extra and not landing:
                # the first flight leaves from the start: at once, or at the next take-off
                if on_plate:
                    k, dep = (0, ph0) if law.departs(ph0, gamma, tau_s) else model.next_takeoff_split(ph0, gamma, tau_s)
                    first = ((k0 + k) * TWO_PI + dep, dep, 0.0, 0.0)
                else:
                    first = (k0 * TWO_PI + ph0, ph0, h0, w0)
            traj = _sample_closed_form(full, gamma, r, dense, first)
        return RunResult(status=status, message=message, gamma=gamma, impacts=rec, transient=transient,
                         trajectory=traj, engine=self.name, cycles=float(cycles), chatters=chatters,
                         bound_reached=bound_reached, effects=self.effects)


def _records(out, n: int, gamma: float) -> ImpactRecords:
    """ImpactRecords of the first n impacts written by :func:`dynsys.step.kernel.run_core`."""
    ph, cy, w, kind, fl, stick, dep, _ = (a[:n] for a in out)
    kind = kind.astype(np.uint8)
    time = cy * TWO_PI + ph
    u = gamma * np.cos(ph)
    stuck = (kind == K.KIND_S) | (stick > 0.0)
    return ImpactRecords(time=time, cycle=cy.copy(), phase=ph.copy(), v_ball=u + w, v_plate=u, v_rel=w.copy(),
                         stuck=stuck, stick_duration=stick.copy(), takeoff_time=time + stick,
                         takeoff_phase=dep.copy(), flight_duration=fl.copy(), kind=kind)


def _sample_closed_form(rec: ImpactRecords, gamma: float, r: float, per_cycle: int, first=None) -> Trajectory | None:
    """Dense samples of the closed-form flights between impacts (at rest: gap 0).

    The flights are those that end at ``rec[1:]`` (each leaves at the departure after
    the impact before it), and with ``first = (t_abs, phase, h0, w0)`` also the one
    from that departure to ``rec[0]``.
    """
    n = len(rec)
    legs = []
    if first is not None and n:
        legs.append((first[0], first[1], first[2], first[3], rec.time[0]))
    for i in range(n - 1):
        w0 = -r * rec.v_rel[i] if (r > 0.0 and rec.stick_duration[i] == 0.0) else 0.0
        legs.append((rec.takeoff_time[i], float(rec.takeoff_phase[i]), 0.0, w0, rec.time[i + 1]))
    if not legs:
        return None
    dt = TWO_PI / per_cycle
    grid = np.arange(math.ceil(legs[0][0] / dt), math.floor(legs[-1][4] / dt) + 1) * dt
    h = np.zeros_like(grid)
    w = np.zeros_like(grid)
    for t_dep, ph_dep, h0, w0, t_land in legs:
        _, ph_dep = reduce_phase(ph_dep)
        fl = Flight(gamma, ph_dep, h0, w0)
        sel = np.flatnonzero((grid >= t_dep) & (grid <= t_land))
        for j in sel:
            s = grid[j] - t_dep
            h[j] = fl.gap(s)
            w[j] = fl.gap_rate(s)
    yp = gamma * np.sin(grid)
    vp = gamma * np.cos(grid)
    return Trajectory(time=grid, ball_position=yp + h, ball_velocity=vp + w, plate_position=yp, plate_velocity=vp,
                      gap=h)
