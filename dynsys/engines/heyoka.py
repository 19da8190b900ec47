"""The heyoka engine: the hybrid system integrated by heyoka's Taylor method.

Event scheme (``docs/engine-heyoka.md``)
----------------------------------------
Only flights are integrated.  A flight starts at a departure with the ball on
the plate (gap h = 0, relative velocity w = 0) and ends at the impact event
``h = 0`` (downward), a *terminal* event without a callback: ``propagate_until``
returns at the landing, and Python applies the impact law.  What follows an
impact is known without integrating:

* inside the take-off window the collision is instantaneous and the next
  flight departs at once;
* otherwise the ball sticks until the next take-off instant 2πk + tau_s
  (Eq. (1)), in closed form (:func:`dynsys.model.hybrid.next_takeoff_split`):
  sticking is never integrated.

So a flight costs one ``propagate_until`` round trip.  The impact event is
armed from the departure instant, where the gap has a double root (triple
after a stick).  heyoka does not report that root (its direction is not
downward), but it can miss a *second* root in a step whose start is a root;
every step is therefore bounded by :data:`MAX_STEP` and the event is armed at
once only when the landing cannot come within the first step: a flight from a
departure at phase φ lasts at least 2(tau_e - φ) (h'' > 0 until tau_e), so the
event is armed at once if tau_e - φ >= :data:`ARM_AT_ONCE`.  Later departures
(and Γ → 1, where the whole window is shorter) fly masked to tau_e first (a
second round trip), where h > 0 and h' > 0 make the start of the next step
regular.

Restitution r > 0 (``docs/engine-heyoka.md``): the impact law's rebound
``w⁺ = -r w⁻`` starts the next flight from contact with w⁺ > 0; the impact event
is disarmed for ``w⁺/(2A)`` (A >= |h''|), after which the gap is regular.
Outside the take-off window the hops are followed by the one chatter rule
(:func:`dynsys.model.chatter.follow_hops`) with this engine's flights; with drag
its bound uses :func:`dynsys.model.drag.contact_acceleration_range`.

Compile once: one integrator per (tol, high_accuracy, drag law) per process,
reused for every Γ and coefficient (Γ, tau_s, tau_e, 1/σ and the drag
coefficient are ``hy.par`` runtime parameters); a second, variational one
(``hy.var_ode_sys``, derivatives with respect to the initial state and time)
serves :meth:`HeyokaEngine.map_step`, and a third adds the derivatives with
respect to Γ (through the plate scale λ) and the drag coefficient, for the
map step's parameter columns (:meth:`HeyokaEngine.parameter_derivative`).

Units: phase tau = ωt (rad), lengths g/ω², velocities g/ω.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from typing import Callable

import numpy as np

from dynsys._budget import POLL_EVERY, as_budget
from dynsys._validate import ParameterError, check_finite, check_gamma, check_positive, check_positive_int
from dynsys.config.effects import Effects
from dynsys.engines import runlog as _common
from dynsys.engines.protocol import MapStep, failed_step
from dynsys.model import hybrid as model
from dynsys.model.drag import takeoff_window
from dynsys.step.flight import Flight, find_landing
from dynsys.model.hybrid import TWO_PI, WINDOW_EDGE_TOL, Mode, reduce_phase
from dynsys.model.records import RunResult, Start, Status, Trajectory
from dynsys.model.chatter import CHATTER_TOL, MAX_CHATTER_IMPACTS, follow_hops
from dynsys.model.drag import contact_acceleration_range, window_start_derivatives
from dynsys.step.impact import INELASTIC, ImpactLaw, impact_law_for

__all__ = [
    "DEFAULT_TOL",
    "MIN_TOL",
    "MAX_STEP",
    "ARM_AT_ONCE",
    "EngineOptions",
    "HeyokaEngine",
    "compile_count",
    "round_trips",
    "compiled_system",
    "departs_in_window",
]

DEFAULT_TOL: float = 2.220446049250313e-16
"""Default heyoka tolerance: double-precision machine epsilon (heyoka's own default)."""

MIN_TOL: float = 1e-20
"""Smallest accepted heyoka tolerance.  Below double precision's 2.2e-16 a smaller tolerance adds
no accuracy, only Taylor order (heyoka's order is ⌈−ln(tol)/2⌉ + 1: 20 at eps, 24 at 1e-20), and the
JIT compile grows with the order: 5e-324 asked for order 374 and ran past 60 s and 1.4 GB compiling
(fuzz cli #1339 of seed 31337).  1e-20 keeps the sub-epsilon tolerances of the work-precision study
(1e-16) and of the fuzz (1e-18) with a margin; more digits need ``high_accuracy=True``."""

REDUCE_EVERY: float = 4.0 * TWO_PI
"""A flight still going at integrator time REDUCE_EVERY + 2π (rad) pauses so the time
can be reduced to [0, 2π) (keeps ``sin(t)`` accurate to ~1e-15 rad); departures
after a stick start at tau_s, others are reduced from :data:`REDUCE_AT` on."""

REDUCE_AT: float = 2.0 * TWO_PI
"""An instantaneous collision at integrator time >= this (rad) reduces the time to
[0, 2π) before the next flight (earlier ones depart at the landing time itself,
saving a time reset); with REDUCE_EVERY the time stays below ~6π in every
flight of band-1/band-2 orbits."""

MAX_STEPS_PER_CHUNK: int = 200_000
"""Bound on Taylor steps in one propagate call."""

MAX_STEP: float = 1.1
"""Bound on every Taylor step, rad.  heyoka's own steps for this system are
0.8-1.04 rad at tol = eps (0.5-0.7 at 1e-10), so the bound costs little; it
makes the first step after a departure provably shorter than the flight when
the impact event is armed at once (see :data:`ARM_AT_ONCE`)."""

ARM_AT_ONCE: float = 0.625 * MAX_STEP
"""A departure at phase φ arms the impact event at once when tau_e - φ >= this
(rad): the flight then lasts >= 2(tau_e - φ) >= 1.25 MAX_STEP, beyond the first
step (measured: flight / (tau_e - φ) >= 2.000 for Γ in [1.001, 100])."""

NEAR_ONE_GAMMA: float = 1e-6
"""Below Γ - 1 = NEAR_ONE_GAMMA, flights are integrated with steps of at most four
take-off-window widths (heyoka's polynomial root finder fails on event
polynomials spanning the many orders of magnitude between a 1e-5 rad flight
and a 1 rad step)."""

SHORT_FIRST_FLIGHT: float = 1e-6
"""A first flight from contact shorter than this (rad) is solved in closed form."""

START_CONTACT_TOL: float = 1e-12
"""A start whose height above the plate is at most this times ``gap_scale(Γ)``
(g/ω²) has its first flight solved in closed form (vacuum only): its landing,
if any, comes closer to the start than event detection resolves."""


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
        if tol < MIN_TOL:
            raise ParameterError("tol", self.tol, f"must be >= {MIN_TOL:g}: below double precision's "
                                 "2.2e-16 a smaller tolerance adds Taylor order (and compile time), not accuracy")
        object.__setattr__(self, "tol", tol)
        if not isinstance(self.high_accuracy, bool):
            raise ParameterError("high_accuracy", self.high_accuracy, "must be True or False")


# -----------------------------------------------------------------------------
# compiled integrators (once per process per structure)
# -----------------------------------------------------------------------------

_CACHE: dict = {}
_CACHE_LOCK = threading.Lock()
_COMPILES = [0]


_TRIPS = [0]


def compile_count() -> int:
    """How many heyoka integrators this process has compiled (for tests/benchmarks)."""
    return _COMPILES[0]


def round_trips() -> int:
    """How many ``propagate_until`` calls (Python round trips) :meth:`HeyokaEngine.run`
    has made in this process (for tests/benchmarks: at most one per flight except
    late departures, see the module docstring)."""
    return _TRIPS[0]


class _Compiled:
    __slots__ = ("ta", "eq", "lock", "rhs", "x_in", "f_out", "loaded", "oc_impact", "oc_apex", "oc_time",
                 "oc_steps", "oc_nf", "osc", "n_sys", "n_args", "col_lam", "col_drag", "var0")


def _structure(effects: Effects):
    """The part of the effects that changes the compiled system (coefficients do not)."""
    return None if effects.drag is None else effects.drag.law


def _compiled(opts: EngineOptions, effects: Effects | None = None, variational: bool = False,
              factored: bool = False, parameters: bool = False) -> _Compiled:
    """The integrator for (options, effects structure, form of the excess acceleration),
    compiled on first use.

    ``variational``: with the sensitivities to the initial state (and, on the
    time-explicit factored form, the initial time); ``parameters`` adds those to
    the plate scale λ (the Γ columns, ``build_equations(gamma_scale=True)``) and to
    the dimensionless drag coefficient (with drag): a separate, larger integrator,
    used only when a caller asks for parameter derivatives."""
    effects = Effects() if effects is None else effects
    parameters = bool(parameters) and bool(variational)
    key = (opts.tol, opts.high_accuracy, _structure(effects), variational, factored, parameters)
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
        if hit is not None:
            return hit
        import heyoka as hy

        # both integrators carry sin/cos of the phase as state (the oscillator form:
        # no sine series per step, and no rounding of a growing time argument)
        eq = model.build_equations(effects, factored=factored, oscillator=True, gamma_scale=parameters)
        neg = hy.event_direction.negative
        # cooldown 0 on the impact: a run never restarts at a landing (the state is
        # reset to contact, where the event has no downward root), and an automatic
        # cooldown would hide the genuine second impact of a very short flight.
        events = [hy.t_event(eq["impact"], direction=neg, cooldown=0.0)]
        if eq["apex"] is not None:
            events.append(hy.t_event(eq["apex"], direction=neg))
        pars = [2.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0] + [0.0] * (eq["n_pars"] - model.N_PARS)
        if parameters:
            pars[eq["par_gamma_scale"]] = 1.0  # λ = 1: the model itself (only its derivative is wanted)
        sys = eq["sys"]
        n_sys = len(sys)
        col_lam = col_drag = None
        if variational:
            # the oscillator form is autonomous: derivatives with respect to h0 and w0 only,
            # the initial time's column is a combination of these two (see _map_step);
            # the time-explicit form differentiates the initial time too
            args = list(eq["vars"]) + ([] if eq["oscillator"] else [hy.time])
            if parameters:
                col_lam = len(args)
                args.append(hy.par[eq["par_gamma_scale"]])
                if eq["par_drag"] is not None:
                    col_drag = len(args)
                    args.append(hy.par[eq["par_drag"]])
            sys = hy.var_ode_sys(sys, args, order=1)
            n_args = len(args)
            n_state = n_sys * (1 + n_args)
        else:
            n_args = 0
            n_state = n_sys
        ta = hy.taylor_adaptive(sys, [0.0] * n_state,
                                pars=pars, t_events=events, tol=opts.tol, high_accuracy=opts.high_accuracy)
        _COMPILES[0] += 1
        c = _Compiled()
        c.ta, c.eq, c.lock = ta, eq, threading.Lock()
        c.osc = eq["oscillator"]
        c.n_sys, c.n_args, c.col_lam, c.col_drag = n_sys, n_args, col_lam, col_drag
        # the variational part at a departure: ∂(h, w)/∂(h0, w0) = I, every other column 0
        # (the time column of the factored form is set per departure)
        var0 = np.zeros(n_state)
        if variational:
            var0[n_sys] = 1.0
            var0[n_sys + n_args + 1] = 1.0
        c.var0 = var0
        rhs_vars = [v for v, _ in eq["sys"]]  # (h, w) or (h, w, S, C)
        c.rhs = hy.cfunc([eq["sys"][0][1], eq["sys"][1][1]], rhs_vars) if variational else None
        c.x_in, c.f_out = np.zeros(len(rhs_vars)), np.zeros(2)
        c.loaded = None
        c.oc_impact = hy.taylor_outcome(-1)  # terminal event 0 stopped the integration (-i-1)
        c.oc_apex = hy.taylor_outcome(-2)
        c.oc_time = hy.taylor_outcome.time_limit
        c.oc_steps = hy.taylor_outcome.step_limit
        c.oc_nf = hy.taylor_outcome.err_nf_state
        _CACHE[key] = c
        return c


def _factored(gamma: float) -> bool:
    return gamma - 1.0 < model.NEAR_ONE_FORM


def compiled_system(options: EngineOptions | None = None, effects: Effects | None = None, gamma: float = 4.0):
    """The compiled integrator's right-hand side, as heyoka holds it (for inspection and tests).

    Returns the list of (variable, expression) pairs of the integrator that
    :class:`HeyokaEngine` with these options and effects runs at ``gamma``, and
    its number of runtime parameters: ``(sys, n_pars)``.
    """
    c = _compiled(options or EngineOptions(), effects, factored=_factored(gamma))
    return c.ta.sys, len(c.ta.pars)


# -----------------------------------------------------------------------------
# the engine
# -----------------------------------------------------------------------------


class HeyokaEngine:
    """The hybrid system integrated by heyoka (Taylor method with event detection).

    Parameters
    ----------
    options : EngineOptions, optional
        Tolerance and accuracy mode; default :class:`EngineOptions()`
        (tol = :data:`DEFAULT_TOL`).
    effects : Effects, optional
        The model's effects (default: the paper's, no drag).  Drag is
        compiled into the system; its coefficient is made dimensionless with
        ``frequency_hz`` and ``g``.  Restitution r > 0: :meth:`run` integrates
        every flight and hop, chattering by :mod:`dynsys.model.chatter` (see
        ``docs/engine-heyoka.md``); :meth:`map_step` is the 2-D map
        step with its 2×2 variational Jacobian.
    frequency_hz, g : float
        Drive frequency (Hz) and gravity (m/s²) for the drag coefficient's
        conversion (defaults: the paper's 20 Hz and standard gravity).
    max_chatter : int, default :data:`dynsys.model.chatter.MAX_CHATTER_IMPACTS`
        Bound on the exact hops of one chatter (r > 0).
    chatter_tol : float, default :data:`dynsys.model.chatter.CHATTER_TOL`
        Largest accepted error bound (rad) of the jump to the accumulation point.

    Notes
    -----
    The integrator is compiled on first use and cached per process for each
    distinct (options, drag law); runs at different Γ reuse it (Γ is
    ``hy.par[0]``).  A run holds a lock on the shared integrator: use
    processes, not threads, for parallel sweeps.
    """

    name = "heyoka"

    def __init__(self, options: EngineOptions | None = None, *, effects: Effects | None = None,
                 frequency_hz: float | None = None, g: float | None = None,
                 max_chatter: int = MAX_CHATTER_IMPACTS, chatter_tol: float = CHATTER_TOL):
        from dynsys.config.params import PAPER_FREQUENCY_HZ, STANDARD_GRAVITY

        if options is None:
            options = EngineOptions()
        elif not isinstance(options, EngineOptions):
            raise ParameterError("options", options, "must be a dynsys.EngineOptions")
        if effects is None:
            effects = Effects()
        elif not isinstance(effects, Effects):
            raise ParameterError("effects", effects, "must be a dynsys.config.effects.Effects")
        self.options = options
        self.effects = effects
        self.frequency_hz = check_positive("frequency_hz", PAPER_FREQUENCY_HZ if frequency_hz is None else frequency_hz)
        self.g = check_positive("g", STANDARD_GRAVITY if g is None else g)
        d = effects.drag
        self.drag_law = None if d is None else d.law
        self.drag_coefficient = 0.0 if d is None else d.dimensionless(frequency_hz=self.frequency_hz, g=self.g)
        """Dimensionless drag coefficient β = b/ω or κ = k g/ω² (0 without drag)."""
        self.max_chatter = check_positive_int("max_chatter", max_chatter)
        """Bound on the exact hops of one chatter (r > 0); reaching it ends the run FAILED
        with ``bound_reached="chatter"``."""
        self.chatter_tol = check_positive("chatter_tol", chatter_tol)
        """Largest accepted error bound (rad) of a jump to the accumulation point (C2)."""
        self.impact_law = impact_law_for(effects)
        """The impact law of ``effects`` (:class:`dynsys.step.impact.ImpactLaw`, w⁺ = -r w⁻)."""

    def __repr__(self):
        return f"HeyokaEngine(options={self.options!r}, effects={self.effects!r})"

    # -- setup shared by run and map_step --------------------------------------

    def _load(self, c: _Compiled, gamma: float):
        """Load Γ's runtime parameters; return (sigma, window start, window end)."""
        key = (gamma, self.drag_coefficient)
        if c.loaded is not None and c.loaded[0] == key:
            c.ta.pars[model.PAR_FLIGHT] = 1.0
            return c.loaded[1]
        g, tau_s, tau_e = model.gamma_parameters(gamma)
        sigma = model.gap_scale(g)
        p = c.ta.pars
        p[model.PAR_GAMMA], p[model.PAR_TAU_S], p[model.PAR_TAU_E] = g, tau_s, tau_e
        p[model.PAR_INV_SCALE] = 1.0 / sigma
        p[model.PAR_FLIGHT] = 1.0
        if not c.eq["factored"]:
            # Γ sin tau_s = 1 and Γ cos tau_s = sqrt(Γ² - 1) of the shifted form
            # (tau_s = atan2(1, sqrt(Γ² - 1)), so these are its exact coefficients)
            p[c.eq["par_a"]] = 1.0
            p[c.eq["par_b"]] = math.sqrt((g - 1.0) * (g + 1.0))
        if c.eq["par_drag"] is not None:
            p[c.eq["par_drag"]] = self.drag_coefficient
        ws, we = takeoff_window(g, self.drag_law, self.drag_coefficient)
        c.loaded = (key, (sigma, ws, we))
        return sigma, ws, we

    # -- runs --------------------------------------------------------------------

    def run(
        self,
        gamma: float,
        *,
        n_impacts: int,
        transient: int = 0,
        start: Start | None = None,
        max_cycles: float | None = None,
        dense: int = 0,
        impact_law: Callable = INELASTIC,
        max_seconds=None,
    ) -> RunResult:
        """Run until ``transient + n_impacts`` impacts, ``max_cycles`` cycles or ``max_seconds``.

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
            Bound on plate cycles; default :func:`dynsys.engines.engine.default_max_cycles`.
        dense : int, default 0
            Samples per plate cycle of a dense trajectory over the recorded part
            (0: none).  Sticking intervals are sampled with gap 0.
        impact_law : ImpactLaw or callable, optional
            Default: the engine's, from ``effects.restitution``.  An
            :class:`dynsys.step.impact.ImpactLaw` (r > 0: the bouncing run
            below), or ``law(phase, gamma, tau_s) -> Mode`` for r = 0; the paper's
            law is inlined (and, with drag, uses the drag-modified window).
        max_seconds : float, Budget or None, default None
            Wall-clock budget (:func:`dynsys._budget.as_budget`; None: no limit).
            The run polls it every :data:`dynsys._budget.POLL_EVERY` impacts and at
            every time reduction of a long flight (never per Taylor step); when it
            expires the run ends with TIME_LIMIT, ``bound_reached="seconds"``, and
            keeps the impacts recorded so far.  Before starting, the run's length
            is checked against it and against memory
            (:func:`dynsys.engines.runlog.check_run`).

        Returns
        -------
        RunResult
            With r > 0 every exact hop is an impact (counted as in
            :meth:`dynsys.engines.kernel.KernelEngine.run`), ``chatters`` lists
            the jumps to accumulation points with their error bounds, and a
            chatter that reaches ``max_chatter`` hops ends the run FAILED with
            ``bound_reached="chatter"``; ``max_cycles`` gives TIME_LIMIT with
            ``bound_reached="cycles"``.  ``dense`` is refused for r > 0.
        """
        law = self.impact_law if impact_law is INELASTIC else impact_law
        gamma, n_impacts, transient, start, max_cycles, dense = _common._check_run_args(
            gamma, n_impacts, transient, start, max_cycles, dense, getattr(law, "restitution", 0.0)
        )
        budget = as_budget(max_seconds)
        _common.check_run(self.name, gamma, n_impacts, transient, budget)
        c = _compiled(self.options, self.effects, factored=_factored(gamma))
        if getattr(law, "restitution", 0.0) > 0.0:
            if dense:
                raise ParameterError("dense", dense, "dense output is not implemented for restitution r > 0 (use dense=0)")
            with c.lock:
                return self._run_bouncing(c, gamma, n_impacts, transient, start, max_cycles, law, budget)
        if dense:
            _check_dense(gamma, n_impacts, max_cycles, dense)
        with c.lock:
            return self._run(c, gamma, n_impacts, transient, start, max_cycles, dense, impact_law, budget)

    def _run(self, c, gamma, n_impacts, transient, start, max_cycles, dense, impact_law, budget):
        ta = c.ta
        st, pars = ta.state, ta.pars
        sigma, ws, we = self._load(c, gamma)
        g = gamma
        tau_s_vac = model.takeoff_phase(g)
        # the paper's law (or an impact-law object with r = 0) is inlined below
        r = getattr(impact_law, "restitution", None)
        if r not in (None, 0.0):  # run() routes r > 0 to _run_bouncing
            raise ParameterError("impact_law", impact_law, "r > 0 is run by HeyokaEngine._run_bouncing")
        # a custom window rule (an ImpactLaw subclass, or a legacy mode function) is consulted
        # at every impact; the paper's own is inlined (with drag, on the drag's window)
        custom = getattr(impact_law, "custom", None)
        law = None if (impact_law is INELASTIC or (r == 0.0 and custom is False)) else impact_law
        quad = c.eq["par_drag_sign"]
        log = _common._Log()
        imp_k, imp_t, imp_tl, imp_w, imp_stuck = log.imp_k, log.imp_t, log.imp_tl, log.imp_w, log.imp_stuck
        dep_k, dep_t, dep_tl, dep_after = log.dep_k, log.dep_t, log.dep_tl, log.dep_after
        fine = 4.0 * (we - ws) if g - 1.0 < NEAR_ONE_GAMMA else 0.0
        max_dt = min(MAX_STEP, fine) if fine else MAX_STEP
        arm_at_once = ARM_AT_ONCE if not fine else math.inf
        edge_lo, edge_hi = ws + WINDOW_EDGE_TOL, we - WINDOW_EDGE_TOL
        ws_lo = ws - WINDOW_EDGE_TOL
        ws_hi_wrap = TWO_PI + ws_lo
        total = n_impacts + transient
        k0, ph0 = reduce_phase(start.phase)
        oc_apex, oc_time = c.oc_apex, c.oc_time
        propagate = ta.propagate_until

        def departs(ph):
            if law is not None:
                return law(ph, g, tau_s_vac) is Mode.DEPART
            return departs_in_window(ph, ws, we)

        samples = _DenseGrid(dense, sigma) if dense else None
        status, message = Status.COMPLETED, ""
        want_dense = dense > 0 and transient == 0
        offset = k0
        n = 0

        def impact(t, tl, w):
            """Record an impact at frame time (t, tl), apply the law; return the
            departure (cycles to add, (hi, lo) reduced time) or None (run over, stuck)."""
            imp_k.append(offset)
            imp_t.append(t)
            imp_tl.append(tl)
            imp_w.append(w)
            if departs(t + tl):
                imp_stuck.append(False)
                k, ph = reduce_phase(t)
                hi = ph + tl  # renormalise the double-length pair
                dep = (hi, tl - (hi - ph))
            else:
                imp_stuck.append(True)
                if n + 1 >= total:
                    return None  # the run ends stuck: no take-off recorded
                k, hi = self._takeoff(t + tl, g, ws)
                dep = (hi, 0.0)
            dep_k.append(offset + k)
            dep_t.append(dep[0])
            dep_tl.append(dep[1])
            dep_after.append(len(imp_t) - 1)
            return k, dep

        def takeoff_from_rest(ph):
            k, hi = (0, ph) if departs(ph) else self._takeoff(ph, g, ws)
            dep_k.append(offset + k)
            dep_t.append(hi)
            dep_tl.append(0.0)
            dep_after.append(-1)
            return k, (hi, 0.0)

        # ---- the first flight ------------------------------------------------
        st[0] = 0.0
        st[1] = 0.0
        pars[model.PAR_FLIGHT] = 1.0
        _set_clock(c, ph0)
        departure = None  # (hi, lo): a departure from contact is pending
        if start.on_plate:
            k, departure = takeoff_from_rest(ph0)
            offset += k
        elif start.height == 0.0 and start.velocity < 0.0:
            # hits the plate at the start instant: the impact law here, not an event root
            nxt = impact(ph0, 0.0, start.velocity)
            n = 1
            if nxt is not None:
                offset += nxt[0]
                departure = nxt[1]
        elif start.height <= START_CONTACT_TOL * sigma and self.drag_law is None:
            fl = Flight(g, ph0, start.height, start.velocity)
            land = find_landing(fl, tau_s_vac)
            if start.height == 0.0 and land.duration > SHORT_FIRST_FLIGHT:
                # leaves upwards: the gap stays >= w s/2 > 0 for s <= w/(Γ+1)
                # (|h''| <= Γ+1); fly that long disarmed, and on to the window end if
                # the window has begun by then (h'' > 0 there)
                st[1] = start.velocity / sigma
                t_arm = ph0 + start.velocity / (g + 1.0)
                _, ph_arm = reduce_phase(t_arm)
                if departs(ph_arm):
                    t_arm += _window_rest(ph_arm, we)
                pars[model.PAR_FLIGHT] = 0.0
                res = propagate(t_arm, max_delta_t=max_dt, c_output=want_dense)
                pars[model.PAR_FLIGHT] = 1.0
                _TRIPS[0] += 1
                if want_dense and res[4] is not None:
                    samples.add(offset, ph0, ta.time, res[4])
                if res[0] != oc_time:
                    status, message = _failure(res[0], c, gamma)
            else:
                # a landing closer to the start than event detection resolves:
                # this flight in closed form
                k, ph = reduce_phase(ph0 + land.duration)
                offset += k
                _set_clock(c, ph)
                nxt = impact(ph, 0.0, min(land.relative_velocity, 0.0))
                n = 1
                if nxt is not None:
                    offset += nxt[0]
                    departure = nxt[1]
        else:
            st[0] = start.height / sigma
            st[1] = start.velocity / sigma
        if quad is not None and departure is None:
            pars[quad] = 1.0 if start.velocity + g * math.cos(ph0) > 0.0 else -1.0

        # ---- flights: one propagate per flight ------------------------------
        # The loop is the hot path of every heyoka run: a flight is one propagate
        # call, and what follows an impact is applied at once (the state reset to
        # contact, the time reduced if needed, a stick's take-off in closed form),
        # so the next pass goes straight back into heyoka.  The cycle bound is a
        # frame time, t_bound, moved only when the frame's cycle offset changes.
        phases = [(transient, False), (total, True)] if (dense and transient) else [(total, dense > 0)]
        t_lim = REDUCE_EVERY + TWO_PI
        trips = 0
        p_flight = model.PAR_FLIGHT
        t_bound = ph0 + max_cycles * TWO_PI - (offset - k0) * TWO_PI

        def late_leg(t_now, ph_now, want_dense):
            """Fly disarmed from a late departure to the window end (h'' > 0 until
            then: no landing), where the gap is regular; returns (trips, status, message)."""
            t_end = min(t_now + (we - ph_now), t_bound)
            pars[p_flight] = 0.0
            legs = 0
            for _ in range(2):  # bounded: quadratic drag's apex flip, then the leg's end
                legs += 1
                t_leg = ta.time
                res = propagate(t_end, 0, max_dt, None, False, want_dense)
                if want_dense and res[4] is not None:
                    samples.add(offset, t_leg, ta.time, res[4])
                if res[0] != oc_apex:
                    break
                pars[quad] = -1.0
            pars[p_flight] = 1.0
            if res[0] != oc_time:
                return legs, *_failure(res[0], c, gamma)
            if t_end >= t_bound:
                return legs, Status.TIME_LIMIT, ""
            return legs, Status.COMPLETED, ""

        def start_flight(t_now, ph_now, want_dense):
            """Set up a flight from contact at frame time t_now (phase ph_now); returns
            (trips, status, message) of the disarmed leg a late departure needs."""
            st[0] = 0.0
            st[1] = 0.0
            if quad is not None:
                pars[quad] = 1.0 if math.cos(t_now) > 0.0 else -1.0
                ta.reset_cooldowns()
            if t_now >= t_bound:
                return 0, Status.TIME_LIMIT, ""
            if 0.0 < we - ph_now < arm_at_once:
                return late_leg(t_now, ph_now, want_dense)
            return 0, Status.COMPLETED, ""

        osc, tau_par, sin, cos, floor = c.osc, float(pars[model.PAR_TAU_S]), math.sin, math.cos, math.floor
        scaled = sigma != 1.0  # sigma = 1 for Γ >= 2: no numpy product per impact
        if status == Status.COMPLETED:  # the first flight's set-up did not fail
            if departure is not None:
                _set_clock(c, *departure)
                legs, status, message = start_flight(departure[0], departure[0], phases[0][1])
                trips += legs
            elif ta.time >= t_bound:
                status = Status.TIME_LIMIT
        n_before = n  # each impact found below ended one propagate call
        t_stop = t_bound if t_bound < t_lim else t_lim
        # the wall-clock budget is polled between passes of POLL_EVERY impacts (and
        # at each time reduction of a long flight), never inside a pass: an
        # unlimited budget makes one pass per phase, so the hot loop is unchanged
        timed = budget.limited

        def out_of_budget():
            # a dense run stops early enough to assemble its trajectory inside the budget as well
            return budget.remaining() <= (samples.assembly_s() if samples is not None else 0.0)
        per_pass = POLL_EVERY if timed else total + 1
        out_of_time = False
        for target, want_dense in phases:
            if status != Status.COMPLETED:
                break
            while n < target:
                stop = n + per_pass if n + per_pass < target else target
                while n < stop:
                    if want_dense:
                        t_now = ta.time
                        res = propagate(t_stop, MAX_STEPS_PER_CHUNK, max_dt, None, False, True)
                        if res[4] is not None:
                            samples.add(offset, t_now, ta.time, res[4])
                    else:  # three arguments: pybind11 converts fewer (~50 ns a call)
                        res = propagate(t_stop, MAX_STEPS_PER_CHUNK, max_dt)
                    oc = res[0]
                    if oc.value == -1:  # the impact event (index 0) stopped it: oc == oc_impact, cheaper
                        t, tl = ta.dtime
                        w = st[1] * sigma if scaled else st[1]
                        n += 1
                        imp_k.append(offset)
                        imp_t.append(t)
                        imp_tl.append(tl)
                        imp_w.append(w)
                        kt = floor(t / TWO_PI)
                        ph = t - TWO_PI * kt + tl
                        if law is None:
                            # departs_in_window(t + tl, ws, we), inlined (the hot path)
                            leaves = (ph >= ws_lo if ph <= edge_lo else ph < edge_hi) or ph >= ws_hi_wrap
                        else:
                            leaves = departs(ph)
                        if leaves:
                            # an instantaneous collision: the next flight departs at the
                            # landing (the log infers this departure from the impact)
                            imp_stuck.append(False)
                            if t >= REDUCE_AT:
                                k, ph = reduce_phase(t)
                                hi = ph + tl  # renormalise the double-length pair
                                ta.dtime = (hi, tl - (hi - ph))
                                if osc:  # the oscillator restarts from the reduced time
                                    u = (ph - tau_par) + tl
                                    st[2] = sin(u)
                                    st[3] = cos(u)
                                offset += k
                                t_bound -= k * TWO_PI
                                t_stop = t_bound if t_bound < t_lim else t_lim
                                t = hi
                                if t >= t_bound:  # the shifted bound can round below the time
                                    status = Status.TIME_LIMIT
                                    break
                            st[0] = 0.0
                            st[1] = 0.0
                            if quad is not None or 0.0 < we - ph < arm_at_once:
                                legs, status, message = start_flight(t, ph, want_dense)
                                trips += legs
                                if status != Status.COMPLETED:
                                    break
                            continue
                        imp_stuck.append(True)
                        if n >= total:
                            continue  # the run ends stuck: no take-off recorded
                        if law is None:
                            # Eq. (1): the next take-off at 2πk + ws, next_takeoff_split's rule
                            # on the phase reduced above (the window rule leaves every impact
                            # within WINDOW_EDGE_TOL of ws, so this reduction's rounding
                            # cannot change k)
                            k = kt + 1 if ph > ws else kt
                            hi = ws
                        else:
                            k, hi = self._takeoff(t + tl, g, ws)
                        offset += k
                        t_bound -= k * TWO_PI
                        t_stop = t_bound if t_bound < t_lim else t_lim
                        ta.time = hi  # (hi, 0.0)
                        if osc:
                            u = hi - tau_par
                            if u == 0.0:  # the vacuum take-off phase tau_s itself
                                st[2] = 0.0
                                st[3] = 1.0
                            else:
                                st[2] = sin(u)
                                st[3] = cos(u)
                        dep_k.append(offset)
                        dep_t.append(hi)
                        dep_tl.append(0.0)
                        dep_after.append(n - 1)
                        st[0] = 0.0
                        st[1] = 0.0
                        if quad is not None or hi >= t_bound or 0.0 < we - hi < arm_at_once:
                            legs, status, message = start_flight(hi, hi, want_dense)
                            trips += legs
                            if status != Status.COMPLETED:
                                break
                        continue
                    trips += 1  # a propagate that ended without an impact
                    if oc == oc_apex:
                        pars[quad] = -1.0  # the ball's velocity changed sign: drag now points up
                        continue
                    if oc == oc_time:
                        if t_stop == t_bound:
                            status = Status.TIME_LIMIT
                            break
                        # a long flight: reduce the time and go on (2π-periodic equations)
                        k = _set_reduced_time(c, *ta.dtime)
                        offset += k
                        t_bound -= k * TWO_PI
                        t_stop = t_bound if t_bound < t_lim else t_lim
                        if ta.time >= t_bound:
                            status = Status.TIME_LIMIT
                            break
                        if timed and out_of_budget():  # a long flight: polled every 4 cycles
                            status, out_of_time = Status.TIME_LIMIT, True
                            break
                        continue
                    status, message = _failure(oc, c, gamma)
                    break
                if status != Status.COMPLETED:
                    break
                if timed and out_of_budget():
                    status, out_of_time = Status.TIME_LIMIT, True
                    break
            if status != Status.COMPLETED:
                break
        _TRIPS[0] += trips + (n - n_before)
        if out_of_time:
            message = _common._budget_message(budget, max(n - transient, 0), n_impacts)
        elif status == Status.TIME_LIMIT:
            message = _common._time_limit_message(max_cycles, max(n - transient, 0), n_impacts)
        cycles = offset - k0 + (ta.time - ph0) / TWO_PI
        traj = samples.trajectory(g) if dense else None
        return RunResult(
            status=status,
            message=message,
            gamma=gamma,
            impacts=log.build(g, transient),
            transient=transient,
            trajectory=traj,
            engine=self.name,
            cycles=cycles,
            bound_reached="seconds" if out_of_time else ("cycles" if status == Status.TIME_LIMIT else ""),
            effects=self.effects,
        )

    # -- restitution r > 0 ----------------------------------------------------------

    def _hop(self, c, sigma, g, we, t0, w0, t_bound, max_dt, arm_at_once):
        """One flight from contact at frame time t0 (rad, 0 <= t0 < ~4π) with relative
        velocity w0 >= 0 (g/ω), integrated by heyoka to the impact event.

        Returns ``(code, landing, w_landing, cycles, trips, message)``: code 0 (landed),
        1 (t_bound reached: the cycle bound) or 2 (failed); ``landing`` the (hi, lo)
        landing time in the frame reduced by ``cycles`` whole cycles.

        The gap has a root at the departure.  With w0 > 0 (a rebound) the event is
        disarmed for s_arm = w0/(2A), A >= |h''| on the leg (Γ + 1 plus the drag at
        |v| <= Γ + w0): there ``h >= w0 s_arm - A s_arm²/2 > 0`` and ``h' >= w0/2 > 0``,
        so the armed integration starts at a regular point, and the landing
        (after >= 2 w0/A) is not skipped.  With w0 = 0 (a take-off) the module's
        rule for late departures applies.
        """
        ta = c.ta
        st, pars = ta.state, ta.pars
        _set_clock(c, t0)
        st[0] = 0.0
        st[1] = w0 / sigma
        quad = c.eq["par_drag_sign"]
        if quad is not None:
            pars[quad] = 1.0 if w0 + g * math.cos(t0) > 0.0 else -1.0
        ta.reset_cooldowns()
        trips = 0
        t_arm = None
        if w0 > 0.0:
            v = g + w0
            drag = 0.0 if self.drag_law is None else self.drag_coefficient * (v if self.drag_law == "linear" else v * v)
            t_arm = t0 + w0 / (2.0 * (g + 1.0 + drag))
        else:
            ph = t0 - TWO_PI * math.floor(t0 / TWO_PI)
            if 0.0 < we - ph < arm_at_once:
                t_arm = t0 + (we - ph)
        if t_arm is not None:
            pars[model.PAR_FLIGHT] = 0.0
            for _ in range(2):  # bounded: quadratic drag's apex flip (once per flight), then the leg's end
                res = ta.propagate_until(min(t_arm, t_bound), max_delta_t=max_dt)
                trips += 1
                if res[0] != c.oc_apex:
                    break
                pars[quad] = -1.0
            pars[model.PAR_FLIGHT] = 1.0
            if res[0] != c.oc_time:
                return 2, None, 0.0, 0, trips, _failure(res[0], c, g)[1]
            if t_arm >= t_bound:
                return 1, None, 0.0, 0, trips, ""
        code, land, w1, cycles, n, msg = _to_impact(c, sigma, g, t0, t_bound, max_dt)
        return code, land, w1, cycles, trips + n, msg

    def _chatter_acceleration(self, gamma: float):
        """The chatter rule's acceleration bounds for this engine's flight: None in vacuum
        (the rule's own), else :func:`dynsys.model.drag.contact_acceleration_range` with the drag."""
        if self.drag_law is None:
            return None
        law, coef = self.drag_law, self.drag_coefficient

        def accel(t0, length, w_max):
            return contact_acceleration_range(t0, length, w_max, gamma, law, coef)

        return accel

    def _run_bouncing(self, c, gamma, n_impacts, transient, start, max_cycles, law: ImpactLaw,
                      budget=None) -> RunResult:
        """A run with restitution r > 0 (``docs/engine-heyoka.md``).

        Every flight, including each exact hop of a chatter, is a heyoka flight
        (:meth:`_hop`).  At an impact the law gives ``w⁺ = law.rebound(w⁻)``.  Inside
        the take-off window the ball flies off with w⁺; outside it the hops are
        followed by :func:`dynsys.model.chatter.follow_hops` (the one chatter rule,
        with this engine's flights and, with drag, the drag's acceleration bounds):
        they leave (every hop an ordinary impact) or chatter (jump to the
        accumulation point, stick, take off at the window start ws) or reach the
        bound (FAILED, ``bound_reached="chatter"``).  Impacts are counted as in
        :meth:`dynsys.engines.kernel.KernelEngine.run`: every exact hop is one.
        """
        sigma, ws, we = self._load(c, gamma)
        g = gamma
        r = law.restitution
        tol, max_chatter = self.chatter_tol, self.max_chatter
        fine = 4.0 * (we - ws) if g - 1.0 < NEAR_ONE_GAMMA else 0.0
        max_dt = min(MAX_STEP, fine) if fine else MAX_STEP
        arm_at_once = ARM_AT_ONCE if not fine else math.inf
        total = n_impacts + transient
        k0, ph0 = reduce_phase(start.phase)
        t_end_abs = ph0 + max_cycles * TWO_PI  # the cycle bound, absolute (frame of cycle k0)
        log = _common._Log()
        kinds: list[str] = []
        chatters: list[dict] = []
        status, message, bound = Status.COMPLETED, "", ""
        trips = [0]
        accel = self._chatter_acceleration(g)

        def fly(k, t0, w0):
            """Flight from (cycle k, frame time t0): (code, k, t_landing, w⁻, msg)."""
            code, land, w1, kk, n_trips, msg = self._hop(c, sigma, g, we, t0, w0,
                                                          t_end_abs - (k - k0) * TWO_PI, max_dt, arm_at_once)
            trips[0] += n_trips
            if code != 0:
                return code, k, math.nan, math.nan, msg
            kr, ph = reduce_phase(land[0])
            return 0, k + kk + kr, ph + land[1], min(w1, 0.0), ""

        def hops_from(kc):
            def hop(t, w0):
                # a chatter hop from frame time t of cycle kc
                code, kk, t1, w1, msg = fly(kc, t, w0)
                if code != 0:
                    return False, math.nan, math.nan, msg or "cycle bound reached inside a chatter"
                return True, (kk - kc) * TWO_PI + t1 - t, w1, ""
            return hop

        def takeoff(k, ph):
            kt, ts = self._takeoff(ph, g, ws)
            return k + kt, ts

        # ---- the first impact -------------------------------------------------
        # pending: (cycle, phase in [0, 2π), w⁻), an impact to apply the law to
        if start.on_plate:
            if departs_in_window(ph0, ws, we):
                kd, td = k0, ph0
            else:
                kd, td = takeoff(k0, ph0)
            log.departure(kd, td, 0.0)
            code, kk, t1, w1, msg = fly(kd, td, 0.0)
        elif start.height == 0.0 and start.velocity < 0.0:
            code, kk, t1, w1, msg = 0, k0, ph0, start.velocity, ""
        else:
            # a flying start: integrated from its state (a root at the start only if h = 0,
            # w > 0, which the hop's disarmed leg handles)
            if start.height == 0.0:
                log.departure(k0, ph0, 0.0)
                code, kk, t1, w1, msg = fly(k0, ph0, start.velocity)
            else:
                log.departure(k0, ph0, 0.0)
                code, land, w1, kc, n_trips, msg = self._hop_from(c, sigma, g, ph0, start, t_end_abs, max_dt)
                trips[0] += n_trips
                kk, t1 = k0, math.nan
                if code == 0:
                    kr, p = reduce_phase(land[0])
                    kk, t1, w1 = k0 + kc + kr, p + land[1], min(w1, 0.0)
        pending, status, bound, message = _landed(code, kk, t1, w1, msg, status, bound, message)

        def record(k, t, w, letter, stuck=False):
            log.impact(k, t, 0.0, w, stuck)
            kinds.append(letter)

        # ---- impacts ------------------------------------------------------------
        timed = budget is not None and budget.limited
        while pending is not None and len(kinds) < total:
            if timed and budget.expired():  # each pass is at least one heyoka flight: polled every pass
                status, bound = Status.TIME_LIMIT, "seconds"
                break
            k, ph, w = pending
            pending = None
            w_plus = law.rebound(w)
            if departs_in_window(ph, ws, we):
                record(k, ph, w, "I")
                log.departure(k, ph, 0.0)
                code, kk, t1, w1, msg = fly(k, ph, w_plus)
            elif w_plus > 0.0:
                kt, ts = takeoff(k, ph)
                seq = follow_hops(hops_from(k), ph, w, g, r, ws, tol=tol, max_impacts=max_chatter, acceleration=accel)
                if seq.outcome == "left":
                    # every hop of a sequence that leaves is an ordinary impact
                    record(k, ph, w, "I")
                    log.departure(k, ph, 0.0)
                    for p, v in zip(seq.phases[:-1], seq.velocities[:-1]):
                        kk, pp = reduce_phase(p)
                        record(k + kk, pp, v, "I")
                        log.departure(k + kk, pp, 0.0)
                    kk, pp = reduce_phase(seq.phases[-1])
                    pending = (k + kk, pp, seq.velocities[-1])
                    continue
                if seq.outcome != "chatter":
                    record(k, ph, w, "C")
                    for p, v in zip(seq.phases, seq.velocities):
                        kk, pp = reduce_phase(p)
                        record(k + kk, pp, v, "c")
                    status, message = Status.FAILED, seq.message
                    if seq.outcome == "bound":
                        bound = "chatter"
                    elif "cycle bound" in seq.message:
                        status, bound, message = Status.TIME_LIMIT, "cycles", ""
                    break
                record(k, ph, w, "C", stuck=not seq.phases)
                chatters.append({"index": len(kinds) - 1, "hops": seq.impacts,
                                 "accumulation_phase": k * TWO_PI + seq.accumulation_phase,
                                 "error_bound": seq.error_bound, "takeoff_phase": kt * TWO_PI + ts})
                if seq.phases:
                    log.departure(k, ph, 0.0)
                for j, (p, v) in enumerate(zip(seq.phases, seq.velocities)):
                    kk, pp = reduce_phase(p)
                    last = j == len(seq.phases) - 1
                    record(k + kk, pp, v, "c", stuck=last)
                    if not last:
                        log.departure(k + kk, pp, 0.0)
                if len(kinds) >= total:
                    break
                log.departure(kt, ts, 0.0)
                code, kk, t1, w1, msg = fly(kt, ts, 0.0)
            else:
                record(k, ph, w, "S", stuck=True)
                if len(kinds) >= total:
                    break
                kt, ts = takeoff(k, ph)
                log.departure(kt, ts, 0.0)
                code, kk, t1, w1, msg = fly(kt, ts, 0.0)
            pending, status, bound, message = _landed(code, kk, t1, w1, msg, status, bound, message)
        _TRIPS[0] += trips[0]
        n_rec = min(len(kinds), total)
        if bound == "seconds":
            message = _common._budget_message(budget, max(n_rec - transient, 0), n_impacts)
        elif status == Status.TIME_LIMIT:
            message = _common._time_limit_message(max_cycles, max(n_rec - transient, 0), n_impacts)
        if len(kinds) > total:
            # a sequence recorded past the target: keep exactly `total` impacts
            _truncate_log(log, total)
        if pending is not None:
            t_last = pending[0] * TWO_PI + pending[1]
        elif log.imp_t:
            t_last = log.imp_k[-1] * TWO_PI + log.imp_t[-1]
        else:
            t_last = k0 * TWO_PI + ph0
        # a run ended by the cycle bound integrated up to it
        cycles = max_cycles if bound == "cycles" else (t_last - (k0 * TWO_PI + ph0)) / TWO_PI
        kept = tuple(dict(ch, index=ch["index"] - transient) for ch in chatters
                     if transient <= ch["index"] < total)
        return RunResult(status=status, message=message, gamma=gamma, impacts=log.build(g, transient, kinds),
                         transient=transient, engine=self.name, cycles=cycles, chatters=kept,
                         bound_reached=bound, effects=self.effects)

    def _hop_from(self, c, sigma, g, ph0, start, t_end_abs, max_dt):
        """The first flight of a start above the plate (h > 0): integrated from its state."""
        ta = c.ta
        st, pars = ta.state, ta.pars
        _set_clock(c, ph0)
        st[0] = start.height / sigma
        st[1] = start.velocity / sigma
        quad = c.eq["par_drag_sign"]
        if quad is not None:
            pars[quad] = 1.0 if start.velocity + g * math.cos(ph0) > 0.0 else -1.0
        ta.reset_cooldowns()
        pars[model.PAR_FLIGHT] = 1.0
        return _to_impact(c, sigma, g, ph0, t_end_abs, max_dt)

    @staticmethod
    def _takeoff(t: float, gamma: float, ws: float) -> tuple[int, float]:
        """Next take-off at or after time t: (whole cycles, ws), Eq. (1) in closed form
        (:func:`dynsys.model.hybrid.next_takeoff_split` on the window start ws, which
        is tau_s in vacuum and the drag-modified take-off phase with drag)."""
        return model.next_takeoff_split(t, gamma, ws)

    # -- the model's geometry -------------------------------------------------------

    def takeoff_window(self, gamma: float) -> tuple[float, float]:
        """The take-off window (ws, we) at Γ (rad): vacuum (tau_s, π - tau_s), with drag its own
        (:func:`dynsys.model.drag.takeoff_window`)."""
        gamma = check_gamma("gamma", gamma)
        return takeoff_window(gamma, self.drag_law, self.drag_coefficient)

    def flight_minimum(self, departure: float, gamma: float, w0: float, s_lo: float, s_hi: float):
        """The local minimum of the gap of a flight, from heyoka's own flow (dense output).

        The flight leaves the plate at ``departure`` (rad) with relative velocity w0
        (g/ω) and is integrated with the impact event disarmed up to ``s_hi`` rad;
        the gap's rate h' is then solved for zero in [s_lo, s_hi] on heyoka's
        continuous output (brentq).  Returns ``(h_min g/ω², s_min rad)`` as
        :meth:`dynsys.engines.kernel.KernelEngine.flight_minimum`.
        """
        from scipy.optimize import brentq

        gamma = check_gamma("gamma", gamma)
        c = _compiled(self.options, self.effects, factored=_factored(gamma))
        with c.lock:
            sigma, ws, we = self._load(c, gamma)
            ta = c.ta
            st, pars = ta.state, ta.pars
            _, dep = reduce_phase(float(departure))
            _set_clock(c, dep)
            st[0], st[1] = 0.0, float(w0) / sigma
            quad = c.eq["par_drag_sign"]
            if quad is not None:
                pars[quad] = 1.0 if w0 + gamma * math.cos(dep) > 0.0 else -1.0
            ta.reset_cooldowns()
            pars[model.PAR_FLIGHT] = 0.0
            pieces = []
            try:
                for _ in range(3):  # bounded: at most one apex flip of quadratic drag
                    res = ta.propagate_until(dep + s_hi, max_delta_t=MAX_STEP, c_output=True)
                    if res[4] is not None:
                        pieces.append(res[4])
                    if res[0] != c.oc_apex:
                        break
                    pars[quad] = -1.0
            finally:
                pars[model.PAR_FLIGHT] = 1.0
            if res[0] != c.oc_time:
                raise RuntimeError(f"heyoka flight for the gap minimum stopped: {_failure(res[0], c, gamma)[1]}")

        def state(s):
            t = dep + s
            for co in pieces:
                lo, hi = co.bounds
                if min(lo, hi) - 1e-12 <= t <= max(lo, hi) + 1e-12:
                    return np.array(co(t), copy=True)
            return np.array(pieces[-1](t), copy=True)

        def rate(s):
            return float(state(s)[1]) * sigma

        da, db = rate(s_lo), rate(s_hi)
        if da >= 0.0:
            s = s_lo
        elif db <= 0.0:
            s = s_hi
        else:
            s = brentq(rate, s_lo, s_hi, xtol=1e-15, rtol=8.9e-16, maxiter=200)
        return float(state(s)[0]) * sigma, s

    # -- one map step with its derivative -----------------------------------------

    def with_effects(self, effects: Effects) -> "HeyokaEngine":
        """The same engine (options, frequency, g, chatter bounds) built for other ``effects``."""
        return HeyokaEngine(self.options, effects=effects, frequency_hz=self.frequency_hz, g=self.g,
                            max_chatter=self.max_chatter, chatter_tol=self.chatter_tol)

    def map_step(self, phase: float, gamma: float, *, relative_velocity: float | None = None,
                 impact_law=None, parameters: bool = False) -> MapStep:
        """One impact-map step from an impact at ``phase``, with its derivative.

        The ball meets the plate at ``phase`` (rad) with landing velocity
        ``relative_velocity`` (g/ω; the completely inelastic impact forgets it).
        It departs at once inside the take-off window, else at the next
        take-off instant (closed form), and heyoka's variational integrator
        (``hy.var_ode_sys`` with respect to the initial state and the initial
        time) follows the flight to the impact event.  The derivative is

            dφ'/dφ = dt_L/dt0 = -(∂h/∂t0)/(∂h/∂t)  at the landing t_L,
            dw⁻'/dφ = ∂w/∂t0 + ẇ(t_L) dt_L/dt0,

        the saltation of the impact event (its time moves with the initial
        time); after a stick the take-off phase does not depend on the impact
        phase (saltation at take-off: zero), so both derivatives are 0.  In
        vacuum this equals the closed form Δ (1 - Γ sin φ)/(-w⁻)
        (``docs/engine-heyoka.md``).

        The Γ columns (``parameters=True``) come from the same
        flight's variational equations with respect to the plate scale λ
        (``build_equations(gamma_scale=True)``: ∂/∂Γ = (1/Γ) ∂/∂λ at λ = 1)
        through the same saltation at the landing,

            dφ'/dΓ = -(∂h/∂Γ)/w⁻',   dw⁻'/dΓ = ∂w/∂Γ + ẇ(t_L) dφ'/dΓ,

        and after a stick (S, C) the departure's move with the window start,
        (dt_L/dt0, dw⁻'/dt0) · dws/dΓ (``window_start_derivatives``; it vanishes
        to first order: the take-off starts with zero relative acceleration).

        impact_law : ImpactLaw, optional
            Default: the engine's (``effects.restitution``).  With r > 0 the
            rebound is ``w⁺ = law.rebound(w⁻)`` and the step is one of the 2-D
            map's (letters of :mod:`dynsys.step.kernel`): ``I`` (flies
            off with w⁺ inside the window, or its hops leave), ``C`` (the hops
            chatter: :func:`dynsys.model.chatter.follow_hops` on heyoka's
            flights, then stick and take off at ws), ``S`` (w⁺ = 0 outside the
            window).  The w⁻ column of the Jacobian comes from the variational
            state ∂x/∂w₀ with w₀ = -r w⁻:

                dφ'/dw⁻ = r (∂h/∂w₀)/w⁻',   dw⁻'/dw⁻ = -r (∂w/∂w₀ - ẇ(t_L) (∂h/∂w₀)/w⁻'),

            (vacuum: ∂h/∂w₀ = Δ, ∂w/∂w₀ = 1, the closed form of
            :func:`dynsys.step.kernel.derivatives`); after a stick it is 0.
            A chatter that reaches ``max_chatter`` hops gives ``ok=False``.
        parameters : bool, default False
            True: fill ``derivative_gamma``, ``velocity_derivative_gamma`` (rad, g/ω
            per unit Γ), integrating the flight with a second variational
            integrator that also carries the parameter columns (16 variables
            instead of 12, 20 with drag; 2-16 % more CPU per step,
            ``studies/bench/bench_heyoka_parameters.py``).  False (the default)
            leaves them NaN and runs the integrator of the initial state only,
            exactly as before they existed (its steps and bits are unchanged).
            Compositions ask through :meth:`parameter_derivative`.

        Returns
        -------
        MapStep
            Phase of the next impact mod 2π (rad), cycles, its landing relative
            velocity (g/ω), flight time and stick time (rad), stuck flag and
            departure phase, and the derivatives (``derivative`` rad/rad,
            ``velocity_derivative`` g/ω per rad; the w⁻ column
            ``derivative_w``, ``velocity_derivative_w`` is 0 for r = 0; the Γ
            and r columns).  ``message`` is ``"chatter"`` for a C step (stuck
            after the hops).
        """
        from dynsys.engines.kernel import check_relative_velocity

        gamma = check_gamma("gamma", gamma)
        phase = check_finite("phase", phase)
        law = self.impact_law if impact_law is None else impact_law_for(impact_law)
        r = law.restitution
        w_minus = check_relative_velocity(relative_velocity, r)
        _, phase = reduce_phase(phase)
        return self._step(phase, gamma, w_minus, law, bool(parameters))[0]

    def parameter_derivative(self, x, gamma: float, m: int, name: str, *, impact_law=None) -> np.ndarray:
        """∂P^m/∂p of the m-fold map from the impact x = (φ rad, w⁻ g/ω), p = Γ or the drag coefficient.

        The per-step columns G_i = ∂(φ', w⁻')/∂p of the map steps
        (``map_step(..., parameters=True)``: the variational integrator with the
        parameter columns), chained through their Jacobians J_i: P_0 = 0,
        P_i = J_i P_{i-1} + G_i (the composition's derivative at fixed x;
        ``docs/engine-heyoka.md``).  What continuation in Γ and in the drag
        coefficient reads (:func:`dynsys.orbits.continuation.continue_orbit`).

        Parameters
        ----------
        x : (float, float)
            The impact: phase (rad) and landing velocity w⁻ (g/ω; ignored for r = 0).
        gamma : float
            Γ > 1.
        m : int
            Number of map steps composed (>= 1).
        name : {"gamma", "drag"}
            ``"gamma"``: ∂/∂Γ (the same as ``map_steps(...).gamma_derivative``).
            ``"drag"``: ∂/∂(the drag coefficient in the engine's SI units, as
            ``effects.drag.coefficient``: b in 1/s, k in 1/m).  The engine works
            with the dimensionless β = b/ω or κ = k g/ω² (:attr:`drag_coefficient`),
            so its column is multiplied by dβ/db = 1/ω or dκ/dk = g/ω².
        impact_law : ImpactLaw, optional
            Default: the engine's (as :meth:`map_step`).

        Returns
        -------
        numpy.ndarray
            Shape (2,): (∂φ^m/∂p rad, ∂w⁻^m/∂p g/ω) per unit of p; NaN if a step fails.
        """
        from dynsys._validate import check_choice
        from dynsys.config.effects import Drag
        from dynsys.engines.kernel import check_relative_velocity

        check_choice("name", name, ("gamma", "drag"))
        gamma = check_gamma("gamma", gamma)
        m = check_positive_int("m", m)
        d = self.effects.drag
        if name == "drag" and d is None:
            raise ParameterError("name", name, "needs an engine with drag (effects.drag)")
        law = self.impact_law if impact_law is None else impact_law_for(impact_law)
        phase = check_finite("x[0]", float(x[0]))
        w = check_relative_velocity(None if x[1] is None else float(x[1]), law.restitution)
        _, phase = reduce_phase(phase)
        # dβ/db (linear) or dκ/dk (quadratic): the conversion is linear in the coefficient
        scale = 1.0 if d is None else Drag(law=d.law, coefficient=1.0).dimensionless(frequency_hz=self.frequency_hz,
                                                                                      g=self.g)
        P = np.zeros(2)
        for _ in range(m):
            st, pd = self._step(phase, gamma, w, law, True)
            if not st.ok:
                return np.full(2, np.nan)
            G = ((st.derivative_gamma, st.velocity_derivative_gamma) if name == "gamma"
                 else (pd[0] * scale, pd[1] * scale))
            P = st.jacobian @ P + np.asarray(G, dtype=float)
            phase, w = st.phase, st.relative_velocity
        return P

    def _step(self, phase, gamma, w_minus, law, parameters):
        """:meth:`map_step` on validated arguments: (MapStep, (∂φ'/∂c, ∂w⁻'/∂c) or None), c the
        dimensionless drag coefficient (parameters=True; (0, 0) without drag)."""
        r = law.restitution
        c = _compiled(self.options, self.effects, variational=True, factored=_factored(gamma), parameters=parameters)
        if r == 0.0:
            with c.lock:
                depart = None
                if law.custom:
                    depart = bool(law.departs(phase, gamma, self._load(c, gamma)[1]))
                return self._map_step(c, phase, gamma, w_minus=w_minus, depart=depart)
        w_plus = law.rebound(min(w_minus, 0.0))
        sigma, ws, we = self._load(c, gamma)
        if departs_in_window(phase, ws, we) or not w_plus > 0.0:
            with c.lock:
                return self._map_step(c, phase, gamma, w_plus, r, w_minus=w_minus)
        # outside the window with a rebound: the hops, on the plain integrator
        cp = _compiled(self.options, self.effects, factored=_factored(gamma))
        with cp.lock:
            sigma_p, _, _ = self._load(cp, gamma)
            fine = 4.0 * (we - ws) if gamma - 1.0 < NEAR_ONE_GAMMA else 0.0
            max_dt = min(MAX_STEP, fine) if fine else MAX_STEP
            arm = ARM_AT_ONCE if not fine else math.inf
            kt, ts = self._takeoff(phase, gamma, ws)

            def hop(t, w0):
                t_bound = t + 2.0 * (gamma + 1.0 + w0) + TWO_PI + 10.0  # beyond any flight (as _map_step)
                code, land, w1, kk, _, msg = self._hop(cp, sigma_p, gamma, we, t, w0, t_bound, max_dt, arm)
                if code != 0:
                    return False, math.nan, math.nan, msg or "no landing before the flight bound"
                return True, kk * TWO_PI + land[0] + land[1] - t, min(w1, 0.0), ""

            seq = follow_hops(hop, phase, w_minus, gamma, r, ws, tol=self.chatter_tol,
                              max_impacts=self.max_chatter, acceleration=self._chatter_acceleration(gamma))
        if seq.outcome == "left":
            with c.lock:
                return self._map_step(c, phase, gamma, w_plus, r, depart=True, w_minus=w_minus)
        if seq.outcome != "chatter":
            return failed_step(seq.message, stuck=False, kind="C"), None
        with c.lock:
            st, pd = self._map_step(c, phase, gamma, 0.0, r, depart=False)
        if st.ok:
            # a C step: from the impact to the take-off (the chatter and the rest after it)
            st = dataclasses.replace(st, kind="C", hops=seq.impacts, accumulation_time=seq.accumulation_phase - phase,
                                     accumulation_error=seq.error_bound, message="chatter")
        return st, pd

    def _map_step(self, c, phase, gamma, w0=0.0, r=0.0, depart=None, w_minus=-1.0):
        """The variational flight of one map step: from ``phase`` with rebound w0 (g/ω) if the
        ball departs (``depart``; default: the window rule), else from the next take-off."""
        ta = c.ta
        st, pars = ta.state, ta.pars
        sigma, ws, we = self._load(c, gamma)
        g = gamma
        fine = 4.0 * (we - ws) if g - 1.0 < NEAR_ONE_GAMMA else 0.0
        max_dt = min(MAX_STEP, fine) if fine else MAX_STEP
        if depart is None:
            depart = departs_in_window(phase, ws, we)
        if depart:
            k0, dep, stuck, stick = 0, phase, False, 0.0
        else:
            k0, dep = self._takeoff(phase, g, ws)
            stuck = True
            stick = (k0 * TWO_PI - phase) + dep
            w0 = 0.0
        # contact at t0 = dep with w0; variational state: ∂x/∂x0 = I, ∂x/∂t0 = -f(x0, t0)
        w0_s = w0 / sigma
        quad = c.eq["par_drag_sign"]
        if quad is not None:
            pars[quad] = 1.0 if w0 + g * math.cos(dep) > 0.0 else -1.0
        ta.dtime = (dep, 0.0)
        x, f = c.x_in, c.f_out
        x[0], x[1] = 0.0, w0_s
        st[:] = c.var0  # ∂(h, w)/∂(h0, w0) = I; the parameter columns start at 0
        st[1] = w0_s
        if c.osc:
            u = dep - pars[model.PAR_TAU_S]
            x[2], x[3] = math.sin(u), math.cos(u)
            c.rhs(x, pars=pars, time=dep, outputs=f)
            # ∂/∂h0 and ∂/∂w0 columns; moving t0 with (h0, w0) fixed moves the
            # oscillator along its own flow, so ∂x/∂t0 = Φ (x0'(t0) - F(x0)) =
            # Φ (-w0, -a0, 0, 0): -w0 times the h0 column minus a0 times the w0 column
            st[2], st[3] = x[2], x[3]
        else:
            c.rhs(x, pars=pars, time=dep, outputs=f)
            na = c.n_args
            st[4], st[4 + na] = -f[0], -f[1]  # the t0 column (argument 2): -f(x0, t0)
        f0_dep, f1_dep = float(f[0]), float(f[1])
        ta.reset_cooldowns()  # the apex event's cooldown from the previous flight
        # beyond any flight: the parabola from w0 reaches the plate's lowest point -Γ
        t_bound = dep + 2.0 * (g + 1.0 + w0) + TWO_PI + 10.0
        rest = we - dep
        t_arm = None
        if w0 > 0.0:
            v = g + w0  # the rebound's disarmed leg (see _hop)
            drag = 0.0 if self.drag_law is None else self.drag_coefficient * (v if self.drag_law == "linear" else v * v)
            t_arm = dep + w0 / (2.0 * (g + 1.0 + drag))
        elif 0.0 < rest < (ARM_AT_ONCE if not fine else math.inf):
            t_arm = we
        if t_arm is not None:
            pars[model.PAR_FLIGHT] = 0.0
            for _ in range(2):  # bounded: quadratic drag's apex flip, then the leg's end
                res = ta.propagate_until(t_arm, max_delta_t=max_dt)
                if res[0] != c.oc_apex:
                    break
                pars[quad] = -1.0
            pars[model.PAR_FLIGHT] = 1.0
            if res[0] != c.oc_time:
                return failed_step(_failure(res[0], c, g)[1], stuck=stuck, stick_time=stick, departure_phase=dep), None
        while True:  # bounded: at most one apex event, then the impact or the bound
            res = ta.propagate_until(t_bound, max_delta_t=max_dt, max_steps=MAX_STEPS_PER_CHUNK)
            if res[0] == c.oc_apex:
                pars[quad] = -1.0
                continue
            break
        if res[0] != c.oc_impact:
            msg = "no landing before the flight bound" if res[0] == c.oc_time else _failure(res[0], c, g)[1]
            return failed_step(msg, stuck=stuck, stick_time=stick, departure_phase=dep), None
        t, tl = ta.dtime
        w_s = float(st[1])
        delta = (t - dep) + tl
        k1, nxt = reduce_phase(t)
        nxt += tl
        if nxt >= TWO_PI:
            k1, nxt = k1 + 1, nxt - TWO_PI
        elif nxt < 0.0:
            k1, nxt = k1 - 1, nxt + TWO_PI
        w = w_s * sigma
        aw = bw = ar = br = 0.0
        n, na = c.n_sys, c.n_args
        # ∂x_i/∂arg_j is state n + i na + j (heyoka's order: by variable, then by argument)
        h_h0, h_w0, w_h0, w_w0 = float(st[n]), float(st[n + 1]), float(st[n + na]), float(st[n + na + 1])
        if c.osc:
            h_t0 = -f0_dep * h_h0 - f1_dep * h_w0
            w_t0 = -f0_dep * w_h0 - f1_dep * w_w0
            x[2], x[3] = st[2], st[3]
        else:
            h_t0, w_t0 = float(st[n + 2]), float(st[n + na + 2])
        pg = pd = None  # (∂φ'/∂p, ∂w⁻'/∂p) for p = Γ and the dimensionless drag coefficient
        if stuck and c.col_lam is None:
            a = b = 0.0  # the take-off phase does not depend on the impact phase
        elif w_s == 0.0:
            a, b = (0.0, 0.0) if stuck else (-math.copysign(math.inf, h_t0), math.nan)
            if r and not stuck:
                aw, bw = math.inf, math.nan
            if c.col_lam is not None:
                pg = pd = (math.inf, math.nan)
        else:
            # the impact event h(t_L) = 0: dt_L/dq = -(∂h/∂q)/(∂h/∂t), ∂h/∂t = w⁻' (saltation)
            x[0], x[1] = 0.0, w_s
            c.rhs(x, pars=pars, time=t + tl, outputs=f)
            wdot = float(f[1])  # ẇ at the landing (scaled)

            def landing(h_q, w_q):
                """(dt_L/dq, dw⁻'/dq) of the landing from the flow's ∂(h, w)/∂q at t_L (scaled)."""
                a_q = -h_q / w_s
                return a_q, (w_q + wdot * a_q) * sigma

            a_t, b_t = landing(h_t0, w_t0)  # the departure time's column
            if stuck:
                a = b = 0.0  # the take-off phase does not depend on the impact phase
            else:
                a, b = a_t, b_t
                # w0 = -r w⁻: the w0 column of the variational state, chained (and ∂/∂r = -w⁻ ∂/∂w0)
                phi_w0 = -h_w0 / w_s / sigma
                w_w0_tot = w_w0 - wdot * h_w0 / w_s
                if r:
                    aw = -r * phi_w0
                    bw = -r * w_w0_tot
                ar, br = -w_minus * phi_w0, -w_minus * w_w0_tot
            if c.col_lam is not None:
                # Γ: the flow's λ column (∂/∂Γ = (1/Γ) ∂/∂λ, build_equations(gamma_scale=True)),
                # plus, after a stick, the departure's move dws/dΓ through the t0 column
                j = c.col_lam
                pg = landing(float(st[n + j]) / g, float(st[n + na + j]) / g)
                jd = c.col_drag
                pd = (0.0, 0.0) if jd is None else landing(float(st[n + jd]), float(st[n + na + jd]))
                if stuck:
                    dws_g, dws_c = window_start_derivatives(g, self.drag_law, self.drag_coefficient, ws)
                    pg = (pg[0] + a_t * dws_g, pg[1] + b_t * dws_g)
                    pd = (pd[0] + a_t * dws_c, pd[1] + b_t * dws_c)
        ag, bg = (math.nan, math.nan) if pg is None else pg
        step = MapStep(ok=True, phase=nxt, cycles=k0 + k1, relative_velocity=w, flight_time=delta, stuck=stuck,
                       stick_time=stick, departure_phase=dep, derivative=a, velocity_derivative=b,
                       derivative_w=aw, velocity_derivative_w=bw, derivative_gamma=ag, velocity_derivative_gamma=bg,
                       derivative_r=ar, velocity_derivative_r=br,
                       kind="S" if stuck else "I", grazing=w_s == 0.0,
                       message="grazing landing" if w_s == 0.0 else "")
        return step, pd


def departs_in_window(phase: float, ws: float, we: float) -> bool:
    """The inelastic impact law on a take-off window (ws, we) (rad): does a ball meeting
    the plate at ``phase`` leave at once?

    :func:`dynsys.model.hybrid.departs_immediately` generalised to a window that is
    not symmetric about π/2 (drag): inside (ws, we) yes; within
    :data:`~dynsys.model.hybrid.WINDOW_EDGE_TOL` of ws it leaves, of we it sticks.
    """
    ph = phase - TWO_PI * math.floor(phase / TWO_PI)
    if ph <= ws + WINDOW_EDGE_TOL:
        return ph >= ws - WINDOW_EDGE_TOL or ph >= TWO_PI + ws - WINDOW_EDGE_TOL
    return ph < we - WINDOW_EDGE_TOL


def _to_impact(c, sigma, g, t0, t_bound, max_dt):
    """Propagate an armed flight (started at frame time t0) to the impact event or t_bound.

    Returns ``(code, landing, w_landing, cycles, trips, message)`` as
    :meth:`HeyokaEngine._hop`.  Bounded: each pass ends at the impact, at t_bound,
    at a failure, at the (single) apex flip of quadratic drag, or reduces the time
    by >= 4 cycles of the finite distance to t_bound.
    """
    ta = c.ta
    st, pars = ta.state, ta.pars
    quad = c.eq["par_drag_sign"]
    cycles, trips = 0, 0
    t_lim = REDUCE_EVERY + TWO_PI
    for _ in range(int(max(t_bound - t0, 0.0) / REDUCE_EVERY) + 4):
        t_stop = min(t_bound - cycles * TWO_PI, t_lim)
        res = ta.propagate_until(t_stop, max_delta_t=max_dt, max_steps=MAX_STEPS_PER_CHUNK)
        trips += 1
        oc = res[0]
        if oc == c.oc_impact:
            return 0, ta.dtime, float(st[1]) * sigma, cycles, trips, ""
        if oc == c.oc_apex:
            pars[quad] = -1.0
            continue
        if oc == c.oc_time:
            if t_stop != t_lim:
                return 1, None, 0.0, cycles, trips, ""
            cycles += _set_reduced_time(c, *ta.dtime)
            continue
        return 2, None, 0.0, cycles, trips, _failure(oc, c, g)[1]
    return 2, None, 0.0, cycles, trips, "flight loop bound reached"


def _landed(code, k, t, w, msg, status, bound, message):
    """A flight's outcome in a bouncing run: (pending impact or None, status, bound, message)."""
    if code == 0:
        kr, p = reduce_phase(t)
        return (k + kr, p, w), status, bound, message
    if code == 1:
        return None, Status.TIME_LIMIT, "cycles", message
    return None, Status.FAILED, bound, msg


def _truncate_log(log, n: int) -> None:
    """Keep the first n impacts of a run log (and the departures that follow them)."""
    for name in ("imp_k", "imp_t", "imp_tl", "imp_w", "imp_stuck"):
        del getattr(log, name)[n:]
    keep = [j for j, a in enumerate(log.dep_after) if a < n]
    for name in ("dep_k", "dep_t", "dep_tl", "dep_after"):
        lst = getattr(log, name)
        lst[:] = [lst[j] for j in keep]


def _window_rest(ph: float, we: float) -> float:
    """Time (rad) from phase ph (mod 2π, inside the window) to the window end."""
    return we - ph if ph <= we else we + TWO_PI - ph


def _set_clock(c: _Compiled, hi: float, lo: float = 0.0) -> None:
    """Set the run integrator's double-length time (hi, lo) (rad) and, in the
    oscillator form, its S = sin(tau - tau_s), C = cos(tau - tau_s) to match."""
    ta = c.ta
    ta.dtime = (hi, lo)
    if c.osc:
        u = (hi - ta.pars[model.PAR_TAU_S]) + lo
        st = ta.state
        st[2] = math.sin(u)
        st[3] = math.cos(u)


def _set_reduced_time(c: _Compiled, hi: float, lo: float) -> int:
    """Reduce the integrator's double-length time to [0, 2π) (resetting the
    oscillator from it); return the whole cycles removed."""
    if 0.0 <= hi < TWO_PI:
        return 0
    k, ph = reduce_phase(hi)
    s = ph + lo  # renormalise the double-length pair
    _set_clock(c, s, lo - (s - ph))
    return k


def _failure(oc, c, gamma) -> tuple[Status, str]:
    if oc == c.oc_steps:
        return Status.FAILED, f"heyoka reached {MAX_STEPS_PER_CHUNK} steps without an impact (Γ={gamma!r})"
    if oc == c.oc_nf:
        return Status.FAILED, f"heyoka produced a non-finite state (Γ={gamma!r})"
    return Status.FAILED, f"heyoka stopped with {oc!r} (Γ={gamma!r})"


DENSE_BYTES_PER_POINT = 72
"""Memory of one dense point: the trajectory's seven arrays and the two chunks they are made from."""


def _check_dense(gamma: float, n_impacts: int, max_cycles: float, dense: int) -> None:
    """Refuse before the run a dense trajectory that cannot fit in memory: ``dense`` points a cycle
    over at most ``min(max_cycles, cycles_needed(Γ, n_impacts))`` cycles (the flights' bound)."""
    from dynsys._limits import MEMORY_CHECK_MIN_BYTES, check_memory, cycles_needed

    points = dense * min(float(max_cycles), cycles_needed(gamma, n_impacts)) + 1.0
    need = points * DENSE_BYTES_PER_POINT
    if need > MEMORY_CHECK_MIN_BYTES:
        check_memory("dense", dense, need, f"{points:.3g} dense points (dense × the cycles {n_impacts} flights at "
                     f"Γ = {gamma:g} can last) × {DENSE_BYTES_PER_POINT} B; lower dense or n_impacts")


class _DenseGrid:
    """Dense samples on a grid of ``per_cycle`` points per cycle, evaluated flight by flight.

    Each propagate's continuous output is evaluated at once on the grid points of its interval
    and dropped: holding every flight's Taylor coefficients to sample them at the end cost
    ~70 kB per plate cycle at Γ = 18 (1 500 impacts, ``dense=10``: 0.8 GB, 6.6 s after the
    budget had run out).  The points are those of one grid ``k·2π/per_cycle`` from the first
    interval's start to the last one's end; a point on the boundary of two intervals takes the
    later one's value, and points no interval covers (a stuck ball) have gap 0."""

    def __init__(self, per_cycle: int, sigma: float):
        self.dt = TWO_PI / per_cycle
        self.sigma = sigma
        self.first = None  # the grid's first k
        self.end = None  # the last interval's end (absolute time)
        self.k_next = None  # the next k not yet written
        self.h, self.w = [], []  # chunks of values, k = first ... k_next - 1

    def add(self, offset, t0, t1, co) -> None:
        dt = self.dt
        base = offset * TWO_PI
        if self.first is None:
            self.first = math.ceil((base + t0) / dt - 1e-12)
            self.k_next = self.first
        self.end = base + t1
        lo_t, hi_t = base + t0 - 1e-12, base + t1 + 1e-12
        k_lo = max(self.first, math.ceil(lo_t / dt) - 1)
        while float(k_lo) * dt < lo_t:  # the first grid point at or after lo_t (as searchsorted finds it)
            k_lo += 1
        k_hi = math.floor(hi_t / dt) + 1
        while k_hi >= k_lo and float(k_hi) * dt > hi_t:  # the last one at or before hi_t
            k_hi -= 1
        if k_hi < k_lo:
            return
        if k_lo < self.k_next:  # the boundary point(s) of the previous interval: this one's values
            self._drop(self.k_next - k_lo)
        elif k_lo > self.k_next:  # points no interval covered: the ball was stuck
            gap = np.zeros(k_lo - self.k_next)
            self.h.append(gap)
            self.w.append(gap)
        t = np.arange(k_lo, k_hi + 1) * dt
        grid = np.clip(t - base, t0, t1)
        vals = np.array(co(np.ascontiguousarray(grid, dtype=float)), copy=True).reshape(len(grid), -1)
        self.h.append(vals[:, 0] * self.sigma)
        self.w.append(vals[:, 1] * self.sigma)
        self.k_next = k_hi + 1

    ASSEMBLY_S_PER_POINT = 3e-7
    """Time to put one point into the trajectory at the end (concatenation, the plate's sin and
    cos, the sums; measured 2e-7 s at load 2 on 20 million points): what a timed run keeps back."""

    def assembly_s(self) -> float:
        n = 0 if self.first is None else self.k_next - self.first
        return n * self.ASSEMBLY_S_PER_POINT

    def _drop(self, m: int) -> None:
        while m > 0:  # bounded: m points off the last chunks
            last = len(self.h[-1])
            if last <= m:
                self.h.pop()
                self.w.pop()
                m -= last
            else:
                self.h[-1], self.w[-1] = self.h[-1][:-m], self.w[-1][:-m]
                m = 0

    def trajectory(self, gamma) -> Trajectory | None:
        if self.first is None:
            return None
        last = math.floor(self.end / self.dt + 1e-12)
        if last + 1 > self.k_next:
            pad = np.zeros(last + 1 - self.k_next)
            self.h.append(pad)
            self.w.append(pad)
        elif last + 1 < self.k_next:
            self._drop(self.k_next - (last + 1))
        h = np.concatenate(self.h) if self.h else np.zeros(0)
        w = np.concatenate(self.w) if self.w else np.zeros(0)
        t = np.arange(self.first, last + 1) * self.dt
        yp = gamma * np.sin(t)
        vp = gamma * np.cos(t)
        return Trajectory(time=t, ball_position=yp + h, ball_velocity=vp + w, plate_position=yp, plate_velocity=vp, gap=h)
