"""Bifurcation points along Γ, cascade tables and the orbit-family graph.

Units: Γ dimensionless; phases and flight times in rad of plate phase
(tau = ω t); relative velocities in g/ω.  See ``docs/cascade.md``.

Why the orbit of the take-off phase decides everything
------------------------------------------------------
A completely inelastic impact leaves the ball with the plate's velocity, so
the state after an impact is its phase alone (``docs/model.md``).  A collision
outside the take-off window sticks, and the ball then leaves at the take-off
phase tau_s = arcsin(1/Γ) (Eq. (1)) whatever its history.  Hence

* every attracting orbit with a sticking collision is *the orbit of tau_s*
  (the take-off flight, Eqs. (2)-(4), then the landings that follow, Eqs. (10)-(12))
  closing on itself; it is superstable (multiplier 0);
* a ball started at rest on the plate follows that same orbit, so the
  *itinerary of tau_s* (its sequence of landings) is the motion reached from rest;
* the itinerary changes, as Γ moves, only where one of its landings

  - crosses an edge of the take-off window: the take-off phase tau_s
    (a sticking landing becomes instantaneous: **loss of sticking**; the reverse:
    **onset of sticking**) or the window end tau_e = π - tau_s (an instantaneous
    landing becomes sticking: onset of sticking);
  - has zero relative velocity (**grazing**): the take-off flight reaching the
    plate exactly at tau_e (it then always arrives with the plate's velocity:
    ball and plate are both at height 1 moving at -sqrt(Γ²-1)), or a flight
    becoming tangent to the plate inside the window (a new landing appears);

  or, for an orbit without sticking (never returning to tau_s), where its
  multiplier passes through -1 (**period doubling**).

Each of these is a smooth scalar function of Γ with a simple zero at the event
(a wrapped phase difference, a minimum gap, or λ + 1), so the events are
bracketed on a grid and then solved by ``scipy.optimize.brentq`` to
:data:`ROOT_XTOL`: accurate to rounding, not to the grid.

Closed forms (derivations in ``docs/cascade.md``) are provided as test oracles:
:func:`loss_of_sticking_gamma`, :func:`period_doubling_gamma`,
:func:`grazing_gamma`, :func:`onset_of_sticking_gamma` (period-2n branch,
:func:`doubled_branch`), :func:`virtual_second_flip_gamma`, and
:func:`closed_form_event` (the landing equations of any itinerary solved with
mpmath at :data:`ORACLE_DPS` digits).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import time as _time

import numpy as np

from dynsys._validate import ParameterError, check_finite, check_gamma, check_positive, check_positive_int
from dynsys.model.hybrid import TWO_PI, wrap_phase as _wrap
from dynsys._results import Result
from dynsys.model.records import Status
from dynsys.orbits.closed_forms import (band_range, doubled_branch, grazing_gamma, loss_of_sticking_gamma,  # noqa: F401
                                        onset_of_sticking_gamma, period_doubling_gamma, virtual_second_flip_gamma)


def brentq(*args, **kw):
    """scipy's brentq, imported on first use (``import dynsys`` stays fast)."""
    from scipy.optimize import brentq as _brentq

    return _brentq(*args, **kw)


class _Maps:
    """The model's map on one engine (:class:`dynsys.orbits.returnmap.Map`) and what every
    function of a locate/cascade call asks of it: itineraries, orbit solves, the window
    and flight minima — all the engine's own (its flow, its take-off window)."""

    __slots__ = ("map", "name", "law")

    def __init__(self, engine=None, impact_law=None, effects=None):
        from dynsys.orbits.returnmap import mapper

        self.map = mapper(engine, impact_law, effects)  # a Map passes through
        self.name = self.map.name
        self.law = self.map.law

    def window(self, gamma):
        return self.map.takeoff_window(gamma)

    def itinerary(self, gamma, max_impacts=None):
        return _itinerary(self, gamma, ITINERARY_MAX_IMPACTS if max_impacts is None else max_impacts)

    def solve(self, gamma, seed, period, impacts):
        from dynsys.orbits.returnmap import ORBIT_TOL, _solve

        return _solve(self.map, gamma, (seed, -1.0), period, impacts, ORBIT_TOL)

    def steps(self, phase, gamma, m, jacobians=False):
        return self.map.steps(phase, None, gamma, m, jacobians=jacobians)

    def flight_minimum(self, departure, gamma, s_lo, s_hi):
        return self.map.engine.flight_minimum(departure, gamma, 0.0, s_lo, s_hi)


def _maps(ctx, engine=None, impact_law=None, effects=None):
    return ctx if ctx is not None else _Maps(engine, impact_law, effects)

__all__ = [
    "KINDS",
    "ROOT_XTOL",
    "GRID_STEP",
    "GRID_STEP_MAX",
    "MAX_GRID_POINTS",
    "ITINERARY_MAX_IMPACTS",
    "INTERIOR_TRANSIENT",
    "MAX_INTERIOR_IMPACTS",
    "MAX_SIMPLE_IMPACTS",
    "GRAZING_W_TOL",
    "ORACLE_DPS",
    "MAX_BAND",
    "loss_of_sticking_gamma",
    "period_doubling_gamma",
    "grazing_gamma",
    "doubled_branch",
    "onset_of_sticking_gamma",
    "virtual_second_flip_gamma",
    "closed_form_event",
    "band_range",
    "Landing",
    "Itinerary",
    "itinerary",
    "Probe",
    "probe",
    "BifurcationPoint",
    "locate_transition",
    "locate_loss_of_sticking",
    "locate_period_doubling",
    "locate_onset_of_sticking",
    "locate_grazing",
    "Family",
    "CascadeTable",
    "cascade",
    "family_graph",
    "graph_to_json",
    "write_graphml",
]

KINDS = ("lift-off", "loss-of-sticking", "period-doubling", "onset-of-sticking", "grazing",
         "saddle-node", "chaos-onset", "complex-boundary", "chatter-onset", "chatter-end", "neimark-sacker")
"""Values of :attr:`BifurcationPoint.kind`.

``lift-off`` is Γ = 1 (the ball first leaves the plate); ``chaos-onset`` is an
*estimate* (grid resolution) of the first Γ of a region without a short
attracting orbit and with positive Lyapunov exponent; ``saddle-node`` is the
birth of an orbit without sticking together with an unstable partner (multiplier
+1; e.g. the period-3 window of band 2), located like the others;
``complex-boundary`` is the edge of a simple family towards a complex region
when the event there is none of the above (located by bisection on the
signature only, to :data:`NARROW_TO`).  The others are located to :data:`ROOT_XTOL`.
"""

ROOT_XTOL: float = 1e-14
"""Absolute tolerance on Γ of the final ``brentq`` solve (the event functions
are computed to ~1e-15 with O(1) slopes, so this is the rounding floor)."""

GRID_STEP: float = 5e-3
"""Default Γ step of the bracketing scan in :func:`cascade`.  Families narrower
than this can be missed; they then lie inside a reported complex region."""

GRID_STEP_MAX: float = GRID_STEP
"""Coarsest scan step validated against the default scan in every band: with 0.01 band 3
loses 2 of its 20 points, with 0.02 band 2 loses one (measured).  A coarser
``grid_step`` is computed but its table says ``status=Status.PARTIAL`` and why."""

MAX_GRID_POINTS: int = 200_000
"""Bound on the probes of one cascade scan (~1 ms each): a finer ``grid_step`` is refused."""

ITINERARY_MAX_IMPACTS: int = 64
"""Bound on landings followed from tau_s when looking for the sticking one."""

INTERIOR_TRANSIENT: int = 800
"""Impacts iterated (after the itinerary) before looking for an attracting orbit
without sticking.  Near a flip (|λ| = 1 - ε) the distance shrinks like (1-ε)^k:
800 impacts bring ε = 0.01 (Γ about 0.005 from the flip) to 3e-4 < DETECT_TOL."""

MAX_INTERIOR_IMPACTS: int = 16
"""Largest number of impacts per period looked for in an orbit without sticking."""

SHORT_TRANSIENT: int = 64
"""Impacts of :func:`probe`'s first, short look at an orbit without sticking: most grid
points of a scan are far from a bifurcation (|λ| well below 1), and their iterates recur
within :data:`DETECT_TOL` long before :data:`INTERIOR_TRANSIENT`.  The short look accepts
only a recurrence within DETECT_TOL whose Newton solution is attracting and holds every one
of the last :data:`MAX_INTERIOR_IMPACTS` iterates within DETECT_TOL; anything else (slow
approaches, chaos, long periods) gets the full look, unchanged."""

DETECT_TOL: float = 1e-3
"""Recurrence tolerance (rad) for a candidate orbit without sticking; the
candidate is then solved by Newton (:func:`dynsys.orbits.returnmap.solve_orbit`)."""

LOOSE_MAX_IMPACTS: int = 4
"""Orbits of at most this many impacts are also accepted by :func:`probe` when the
iterates approach them slowly (|λ| near 1) but are within :data:`LOOSE_DETECT_TOL`."""

LOOSE_DETECT_TOL: float = 0.2
"""Distance (rad) within which slowly approached orbits are accepted (see above)."""

MAX_SIMPLE_IMPACTS: int = 3
"""A family is *simple* (gets its own node and located edges) if its orbit has at
most this many collisions per period; longer windows are folded into complex regions."""

GRAZING_W_TOL: float = 1e-6
"""An edge crossing with |relative velocity| below this (g/ω) is a grazing."""

JUMP_TOL: float = 1e-4
"""A change of a flight time (rad) larger than this across a bracket narrower
than :data:`NARROW_TO` is a jump (a landing appeared or disappeared), not motion."""

NARROW_TO: float = 1e-9
"""Width of Γ bracket reached by bisection on the signature before classification."""

MAX_BISECTIONS: int = 60
"""Bound on signature bisections per bracket."""

ORACLE_DPS: int = 40
"""Decimal digits of the mpmath solve in :func:`closed_form_event`."""

MAX_BAND: int = 3
"""Largest band for which :func:`cascade` is provided (Γ up to Γ*_3 ≈ 10.95)."""

_NOT_CONVERGED = "not-converged"
_RTOL = 8.9e-16  # brentq's smallest allowed relative tolerance (4 eps)


# -----------------------------------------------------------------------------
# closed forms (one place: dynsys.orbits.closed_forms; named here as before)
# -----------------------------------------------------------------------------


def closed_form_event(kind: str, pattern: str, gamma_guess: float, *, cycles: int | None = None,
                      dps: int = ORACLE_DPS, guess_flights=None, guess_tangency: float | None = None) -> float:
    """Γ of an event of the tau_s itinerary from its landing equations, with mpmath.

    The oracle for located points that have no closed form in elementary
    functions.  Unknowns: Γ and the flight times s_1..s_m of the itinerary's
    first m landings (``m = len(pattern)``), each satisfying the landing
    equation ``Γ sin p (1 - cos s) + Γ cos p (s - sin s) = s²/2`` with
    p_1 = tau_s and p_{i+1} = p_i + s_i (dimensionless Eq. (3)/(10)), plus one
    event condition on the last landing:

    * ``"edge-s"``: it is at the take-off phase, p_m + s_m = tau_s + 2π·cycles;
    * ``"tangency"``: the flight from p_m touches the plate tangentially at s_m
      (gap and its rate both zero; the new landing of a grazing inside the window).

    Parameters
    ----------
    kind : {"edge-s", "tangency"}
    pattern : str
        Letters of the first m landings (all but possibly the last must be "I").
    gamma_guess : float
        Starting Γ (e.g. the located point).
    cycles : int, optional
        For "edge-s": whole periods from take-off to the event landing.
    guess_flights : sequence of float, optional
        Starting flight times (rad); default from :func:`itinerary` at ``gamma_guess``.
    guess_tangency : float, optional
        For "tangency": starting tangency time from p_m (rad).

    Returns
    -------
    float
        Γ to ``dps`` digits, as a float.
    """
    import mpmath as mp

    if kind not in ("edge-s", "tangency"):
        raise ParameterError("kind", kind, "must be 'edge-s' or 'tangency'")
    m = len(pattern)
    gamma_guess = check_gamma("gamma_guess", gamma_guess)
    if guess_flights is None:
        it = itinerary(gamma_guess)
        guess_flights = [st.flight_time for st in it.landings[:m]]
    # a local precision: the caller's global mp.mp.dps is left alone
    with mp.workdps(dps):
        # unknowns: edge-s: Γ, s_1..s_m;  tangency: Γ, s_1..s_{m-1}, t (the m-th flight is
        # the one that touches the plate, at time t after its departure)
        guess = [mp.mpf(gamma_guess)] + [mp.mpf(x) for x in guess_flights[:m]]
        if kind == "tangency":
            if guess_tangency is None:
                raise ParameterError("guess_tangency", guess_tangency, "is required for kind='tangency'")
            guess = guess[:m]
            guess.append(mp.mpf(guess_tangency))

        def landing(G, p, s):
            return G * mp.sin(p) * (1 - mp.cos(s)) + G * mp.cos(p) * (s - mp.sin(s)) - s * s / 2

        def landing_rate(G, p, s):
            return G * mp.sin(p) * mp.sin(s) + G * mp.cos(p) * (1 - mp.cos(s)) - s

        def equations(*x):
            G = x[0]
            ts = mp.asin(1 / G)
            p = ts
            out = []
            if kind == "edge-s":
                for s in x[1:]:
                    out.append(landing(G, p, s))
                    p = p + s
                out.append(p - ts - 2 * mp.pi * cycles)
            else:
                for s in x[1:-1]:
                    out.append(landing(G, p, s))
                    p = p + s
                t = x[-1]
                out.append(landing(G, p, t))
                out.append(landing_rate(G, p, t))
            return out

        sol = mp.findroot(equations, guess, tol=mp.mpf(10) ** (-dps + 5), maxsteps=100)
        return float(sol[0])


# -----------------------------------------------------------------------------
# the itinerary of tau_s
# -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, kw_only=True)
class Landing:
    """One landing of an itinerary.

    Attributes
    ----------
    departure : float
        Departure phase of the flight that ends here, rad in [0, 2π).
    flight_time : float
        Its duration, rad.
    time : float
        Absolute landing time from the first take-off's cycle start, rad
        (the take-off is at tau_s; accumulated with Cody-Waite reductions).
    phase : float
        Landing phase, rad in [0, 2π).
    relative_velocity : float
        V⁻ - u at landing, g/ω (<= 0).
    stuck : bool
        True if this collision sticks (phase outside the take-off window).
    """

    departure: float
    flight_time: float
    time: float
    phase: float
    relative_velocity: float
    stuck: bool


@dataclasses.dataclass(frozen=True, kw_only=True)
class Itinerary:
    """The landings of the orbit of the take-off phase tau_s at one Γ.

    Attributes
    ----------
    gamma : float
    closed : bool
        True if a landing sticks: the orbit returns to tau_s and is periodic
        (superstable), with signature :attr:`signature`.
    period : int or None
        Motion period, plate cycles (None if not closed).
    message : str
    steps : MapSteps
        The composed map steps from the take-off (the landings are built from them).
    n_landings : int
        How many of ``steps`` belong to the itinerary (up to the first sticking
        landing, inclusive, or the bound).
    """

    gamma: float
    closed: bool
    period: int | None
    message: str = ""
    steps: object = None
    n_landings: int = 0

    @classmethod
    def of_steps(cls, gamma, ms, k, closed, period, message=""):
        """The itinerary of the first k landings of the composed steps ``ms`` from the take-off."""
        return cls(gamma=gamma, closed=closed, period=period, message=message, steps=ms, n_landings=k)

    @functools.cached_property
    def landings(self) -> tuple:
        """The landings (:class:`Landing`), built on first use from the composed steps."""
        ms, k = self.steps, self.n_landings
        if ms is None or k == 0:
            return ()
        cyc = np.cumsum(ms.cycles[:k])
        return tuple(Landing(departure=float(ms.departure_phase[j]), flight_time=float(ms.flight_time[j]),
                             time=float(cyc[j]) * TWO_PI + float(ms.phase[j]), phase=float(ms.phase[j]),
                             relative_velocity=float(ms.relative_velocity[j]), stuck=self.closed and j == k - 1)
                     for j in range(k))

    @property
    def last_phase(self) -> float:
        """Phase of the last landing (rad), without building the landings."""
        return float(self.steps.phase[self.n_landings - 1])

    @property
    def pattern(self) -> str:
        return "I" * (self.n_landings - 1) + ("S" if self.closed else "I") if self.n_landings else ""

    @property
    def signature(self) -> str:
        """``"<period>T:<pattern>"`` as :attr:`dynsys.orbits.returnmap.PeriodicOrbit.signature` (closed only)."""
        return f"{self.period}T:{self.pattern}" if self.closed else _NOT_CONVERGED


def itinerary(gamma: float, max_impacts: int = ITINERARY_MAX_IMPACTS, *, engine=None,
              impact_law=None, effects=None) -> Itinerary:
    """Follow the ball from a take-off at the window start (tau_s, Eq. (1)) to its first sticking landing.

    Each landing is one step of ``engine``'s impact map (default: the kernel, the
    closed-form step of :mod:`dynsys.step`); a landing sticks when the engine's
    step from it is ``S`` (its window: the drag's with drag).  Bounded by
    ``max_impacts`` landings; ``closed`` says whether a sticking landing was reached.
    The completely inelastic ball only (the itinerary of tau_s is the r = 0
    cascade's object; with r > 0 the ball rebounds).

    Parameters
    ----------
    gamma : float
        Γ > 1.
    max_impacts : int, default :data:`ITINERARY_MAX_IMPACTS` (64)
    engine, impact_law, effects
        See :func:`dynsys.orbits.returnmap.impact_map`.

    Returns
    -------
    Itinerary
    """
    gamma = check_gamma("gamma", gamma)
    max_impacts = check_positive_int("max_impacts", max_impacts)
    return _itinerary(_Maps(engine, impact_law, effects), gamma, max_impacts)


_ITINERARY_FIRST = 4  # landings tried first (most itineraries close within them)


def _itinerary(ctx, gamma, max_impacts):
    ws, _ = ctx.window(gamma)
    n = min(_ITINERARY_FIRST, max_impacts)
    while True:  # bounded: n grows to max_impacts
        ms = ctx.steps(ws, gamma, n + 1)
        # step 0 is the take-off flight; step j + 1 starts at landing j (its kind: does landing j stick?)
        k = min(ms.n, n)
        kinds = ms.kind
        # the first landing j < k whose step is not instantaneous (step j + 1 starts there)
        head = kinds[1:min(k, ms.n - 1) + 1]
        rest = head.lstrip("I")
        if rest:
            j = len(head) - len(rest)
            # landing j's time (cycles before it, then its phase), plus the stick: the next take-off (ws of a cycle)
            t_land = int(ms.cycles[:j + 1].sum()) * TWO_PI + float(ms.phase[j])
            period = int(round((t_land + float(ms.stick_time[j + 1]) - ws) / TWO_PI))
            return Itinerary.of_steps(gamma, ms, j + 1, True, period)
        if not ms.ok and ms.n <= n:
            return Itinerary.of_steps(gamma, ms, k, False, None, f"landing solve failed: {ms.message}")
        if n >= max_impacts:
            return Itinerary.of_steps(gamma, ms, k, False, None,
                                      f"no sticking landing within {max_impacts} landings (bound reached)")
        n = max_impacts


# -----------------------------------------------------------------------------
# probing the attractor reached from rest
# -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, kw_only=True)
class Probe:
    """The motion reached from rest at one Γ.

    Attributes
    ----------
    gamma : float
    signature : str
        ``"<period>T:<pattern>"`` (the convention of
        :attr:`dynsys.orbits.returnmap.PeriodicOrbit.signature`) or ``"not-converged"``.
    sticking : bool
        The orbit contains a sticking collision (it is the closed tau_s itinerary).
    period, impacts : int or None
        Motion period (plate cycles) and collisions per period.
    multiplier : float
        Nontrivial Floquet multiplier (0 for sticking orbits; NaN if not converged).
    phase : float
        One impact phase of the orbit (rad), a seed for continuation; NaN if none.
    lyapunov : float
        Mean log|dφ'/dφ| over the last iterates (per impact); NaN for sticking orbits.
        Positive for a chaotic attractor.
    itinerary : Itinerary
    """

    gamma: float
    signature: str
    sticking: bool
    period: int | None
    impacts: int | None
    multiplier: float
    phase: float
    lyapunov: float
    itinerary: Itinerary

    @property
    def simple(self) -> bool:
        """Converged with at most :data:`MAX_SIMPLE_IMPACTS` collisions per period."""
        return self.impacts is not None and self.impacts <= MAX_SIMPLE_IMPACTS


def probe(gamma: float, *, engine=None, impact_law=None, effects=None, _ctx=None) -> Probe:
    """Signature of the attractor reached from rest at Γ (sticking or not).

    1. :func:`itinerary` of tau_s: if it sticks, the orbit is that closed
       itinerary (superstable, multiplier 0).
    2. Otherwise iterate the impact map :data:`INTERIOR_TRANSIENT` more impacts,
       look for a recurrence of m <= :data:`MAX_INTERIOR_IMPACTS` impacts within
       :data:`DETECT_TOL`, and solve it by Newton
       (:func:`dynsys.orbits.returnmap.solve_orbit`); accept an attracting one.
       Else "not-converged", with the Lyapunov exponent of the iterates.
       The iterates are one composed call of the engine's map (compiled on the
       kernel); the last ``4·MAX_INTERIOR_IMPACTS`` are examined.

    ``engine``, ``impact_law`` and ``effects`` as in :func:`dynsys.orbits.returnmap.impact_map`.
    """
    import numpy as np

    gamma = check_gamma("gamma", gamma)
    ctx = _maps(_ctx, engine, impact_law, effects)
    it = ctx.itinerary(gamma)
    if it.closed:
        return Probe(gamma=gamma, signature=it.signature, sticking=True, period=it.period,
                     impacts=it.n_landings, multiplier=0.0, phase=it.last_phase, lyapunov=math.nan, itinerary=it)
    phi = it.last_phase if it.n_landings else ctx.window(gamma)[0]
    quick = _short_look(ctx, gamma, phi, it)
    if quick is not None:
        return quick
    n_keep = 4 * MAX_INTERIOR_IMPACTS
    total = INTERIOR_TRANSIENT + n_keep
    ms = ctx.steps(phi, gamma, total, jacobians=True)
    kinds = ms.kind
    cut = kinds.find("S")
    n_ok = ms.n if cut < 0 else cut
    # failed, or joined the tau_s orbit later than the itinerary bound (a long sticking
    # orbit): only iterates past the transient count (as recorded)
    keep0 = min(INTERIOR_TRANSIENT, n_ok)
    phases = [float(x) for x in ms.phase[keep0:n_ok]]
    cyc = [int(x) for x in np.cumsum(ms.cycles[:n_ok])[keep0:n_ok]] if n_ok else []
    ders = ms.jacobians[keep0:n_ok, 0, 0] if n_ok else []
    logs = [math.log(abs(d)) if d != 0.0 and math.isfinite(d) else None for d in ders]
    if phases:
        phi = phases[-1]
    settled = n_ok == total
    logs = [x for x in logs if x is not None]
    lyap = sum(logs) / len(logs) if logs else math.nan
    N = len(phases)
    if N == n_keep and settled:
        for m in range(1, MAX_INTERIOR_IMPACTS + 1):
            d = max(abs(_wrap(phases[i + m] - phases[i])) for i in range(N - m))
            ncyc = {cyc[i + m] - cyc[i] for i in range(N - m)}
            if d > DETECT_TOL or len(ncyc) != 1:
                continue
            orb = ctx.solve(gamma, phases[-1], ncyc.pop(), m)
            if orb.converged and abs(orb.multiplier) <= 1.0 + 1e-9 and "S" not in orb.pattern:
                return Probe(gamma=gamma, signature=orb.signature, sticking=False, period=orb.period,
                             impacts=len(orb.pattern), multiplier=orb.multiplier,
                             phase=float(orb.phases[0]), lyapunov=lyap, itinerary=it)
        # slow approach (|λ| near 1, close to a flip or fold): accept an attracting
        # short orbit solved from the last iterate if the iterates are closing in on it
        for m in range(1, LOOSE_MAX_IMPACTS + 1):
            ncyc = {cyc[i + m] - cyc[i] for i in range(N - m)}
            if len(ncyc) != 1:
                continue
            orb = ctx.solve(gamma, phases[-1], ncyc.pop(), m)
            if not (orb.converged and abs(orb.multiplier) < 1.0 and "S" not in orb.pattern):
                continue
            dist = lambda p: min(abs(_wrap(p - q)) for q in orb.phases)  # noqa: E731
            d_end = max(dist(p) for p in phases[-m:])
            d_start = max(dist(p) for p in phases[:m])
            if d_end <= LOOSE_DETECT_TOL and d_end < d_start:
                return Probe(gamma=gamma, signature=orb.signature, sticking=False, period=orb.period,
                             impacts=len(orb.pattern), multiplier=orb.multiplier,
                             phase=float(orb.phases[0]), lyapunov=lyap, itinerary=it)
    return Probe(gamma=gamma, signature=_NOT_CONVERGED, sticking=False, period=None, impacts=None,
                 multiplier=math.nan, phase=phi, lyapunov=lyap, itinerary=it)


def _short_look(ctx, gamma, phi, it):
    """:func:`probe`'s first look: :data:`SHORT_TRANSIENT` impacts, then the strict recurrence
    test on 2·MAX_INTERIOR_IMPACTS iterates; a Probe, or None (then the full look decides)."""
    import numpy as np

    n_keep = 2 * MAX_INTERIOR_IMPACTS
    ms = ctx.steps(phi, gamma, SHORT_TRANSIENT + n_keep, jacobians=True)
    if not ms.ok or ms.n < SHORT_TRANSIENT + n_keep or "S" in ms.kind:
        return None
    ph = np.asarray(ms.phase[SHORT_TRANSIENT:])
    cyc = np.cumsum(ms.cycles)[SHORT_TRANSIENT:]
    for m in range(1, MAX_INTERIOR_IMPACTS + 1):
        d = np.abs(np.remainder(ph[m:] - ph[:-m] + math.pi, TWO_PI) - math.pi)
        if d.max() > DETECT_TOL:
            continue
        dc = cyc[m:] - cyc[:-m]
        if dc.min() != dc.max():
            continue
        orb = ctx.solve(gamma, float(ph[-1]), int(dc[0]), m)
        if not (orb.converged and abs(orb.multiplier) <= 1.0 + 1e-9 and "S" not in orb.pattern):
            return None
        near = np.abs(np.remainder(ph[-MAX_INTERIOR_IMPACTS:, None] - orb.phases[None, :] + math.pi, TWO_PI)
                      - math.pi).min(axis=1)
        if near.max() > DETECT_TOL:
            return None
        ders = ms.jacobians[SHORT_TRANSIENT:, 0, 0]
        logs = np.log(np.abs(ders[(ders != 0.0) & np.isfinite(ders)]))
        lyap = float(logs.mean()) if logs.size else math.nan
        return Probe(gamma=gamma, signature=orb.signature, sticking=False, period=orb.period,
                     impacts=len(orb.pattern), multiplier=orb.multiplier, phase=float(orb.phases[0]),
                     lyapunov=lyap, itinerary=it)
    return None


# -----------------------------------------------------------------------------
# located points
# -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, kw_only=True)
class BifurcationPoint:
    """A bifurcation of the motion reached from rest.

    Attributes
    ----------
    gamma : float
        Γ of the point (dimensionless).
    kind : str
        One of :data:`KINDS`.
    before, after : str
        Orbit signatures ``"<period>T:<pattern>"`` just below and above Γ
        (``"rest"`` below lift-off; ``"not-converged"`` for no short attracting orbit).
    located : bool
        True if solved as a root of a smooth event function (to :data:`ROOT_XTOL`);
        False for estimates (``chaos-onset``: grid resolution, see ``uncertainty``).
    uncertainty : float
        Bound on the error in Γ: the final bracket width for located points
        (the grid step for estimates).
    landing : int or None
        Index (from the take-off) of the itinerary landing at which the event happens.
    edge : str
        ``"tau_s"``, ``"tau_e"``, ``"tangency"``, ``"multiplier"`` or "".
    relative_velocity : float
        Landing relative velocity at the event, g/ω (NaN if not applicable).
    detail : str
        What happens, in words.
    phase : float
        An impact phase of the orbit at the event, rad (NaN if not recorded).
    branch : int or None
        Index into the table's ``branches`` of the branch the point was found on.
    """

    gamma: float
    kind: str
    before: str
    after: str
    located: bool = True
    uncertainty: float = 0.0
    landing: int | None = None
    edge: str = ""
    relative_velocity: float = math.nan
    detail: str = ""
    phase: float = math.nan
    branch: int | None = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ParameterError("kind", self.kind, f"must be one of {list(KINDS)}")
        object.__setattr__(self, "gamma", check_finite("gamma", self.gamma))

    def to_dict(self) -> dict:
        """JSON-ready dict (the CLI's point object)."""
        return {"gamma": self.gamma, "kind": self.kind, "before": self.before, "after": self.after,
                "located": self.located, "uncertainty": self.uncertainty, "landing": self.landing,
                "edge": self.edge, "relative_velocity": self.relative_velocity, "detail": self.detail,
                "phase": self.phase, "branch": self.branch}

    def __repr__(self) -> str:
        return (f"BifurcationPoint({self.kind} at Γ = {self.gamma!r} ± {self.uncertainty:.2g}, "
                f"{self.before} -> {self.after})")


class LocateError(RuntimeError):
    """An event could not be bracketed or classified (message says why)."""


def _brent(f, a, b):
    fa, fb = f(a), f(b)
    if fa == 0.0:
        return a, 0.0
    if fb == 0.0:
        return b, 0.0
    if fa * fb > 0.0:
        raise LocateError(f"event function has the same sign at Γ = {a!r} ({fa:.3g}) and {b!r} ({fb:.3g})")
    r = brentq(f, a, b, xtol=ROOT_XTOL, rtol=_RTOL, maxiter=200)
    return r, ROOT_XTOL


def _edge_function(ctx, j: int, edge: str, letters: str):
    """f(Γ) = wrapped (phase of landing j - window edge); prefix letters must match."""

    def f(g):
        it = ctx.itinerary(g, max(j + 1, 1))
        if len(it.landings) <= j or it.pattern[:j] != letters[:j]:
            raise LocateError(f"itinerary at Γ = {g!r} changed before landing {j}")
        ws, we = ctx.window(g)  # the engine's window (the drag's with drag)
        return _wrap(it.landings[j].phase - (ws if edge == "tau_s" else we))

    return f


def _min_gap_function(ctx, j: int, t_guess: float, letters: str, where: bool = False):
    """f(Γ) = local minimum of the gap of flight j near time t_guess (after its departure).

    h'' > 0 only inside the take-off window, so a local minimum of h lies in one
    window interval, where h' is increasing; its root there is unique.  The
    minimum is the engine's (:meth:`flight_minimum`: heyoka's flow on heyoka,
    the closed-form gap on the kernel), in the engine's window.  With
    ``where=True`` the function returns (gap, time of the minimum, window-end time).
    """

    def f(g):
        it = ctx.itinerary(g, max(j, 1)) if j > 0 else None
        if j > 0 and (len(it.landings) < j or it.pattern[:j] != letters[:j]):
            raise LocateError(f"itinerary at Γ = {g!r} changed before flight {j}")
        ws, we = ctx.window(g)
        dep = ws if j == 0 else it.landings[j - 1].phase
        # the window interval [ws + 2πk, we + 2πk] containing dep + t_guess
        k = math.floor((dep + t_guess - ws) / TWO_PI)
        a = max(ws + TWO_PI * k - dep, 1e-12)
        b = we + TWO_PI * k - dep
        h, s = ctx.flight_minimum(dep, g, a, b)
        return (h, s, b) if where else h

    return f


def _narrow(a: float, b: float, sig: str, sig_fun, anchor: str = "left") -> tuple[float, float]:
    """Bisect [a, b] down to :data:`NARROW_TO` (bounded by :data:`MAX_BISECTIONS`).

    ``anchor="left"`` keeps ``signature(a) == sig`` (finds where the left family
    ends), ``"right"`` keeps ``signature(b) == sig`` (where the right one starts):
    with other windows inside the bracket the two ends differ.
    """
    for _ in range(MAX_BISECTIONS):
        if b - a <= NARROW_TO:
            break
        mid = 0.5 * (a + b)
        same = sig_fun(mid) == sig
        if anchor == "left":
            a, b = (mid, b) if same else (a, mid)
        else:
            a, b = (a, mid) if same else (mid, b)
    return a, b


def locate_transition(a: float, b: float, before: Probe | None = None, after: Probe | None = None,
                      *, anchor: str = "left", engine=None, impact_law=None, _ctx=None) -> BifurcationPoint:
    """Locate the event between Γ = a and Γ = b where the motion from rest changes.

    Procedure:

    1. If the anchored side's orbit has no sticking (an orbit of the map's
       interior), follow it towards the other side by Newton continuation
       (:func:`dynsys.orbits.returnmap.solve_orbit`): a multiplier through -1 is a
       **period doubling** (brentq on λ + 1); a multiplier reaching +1 where the
       orbit ceases to exist is a **saddle-node** (brentq on the extremum of
       P^m(φ) - φ, which touches zero there).
    2. Otherwise bisect the bracket on the signature to :data:`NARROW_TO`
       (keeping the anchored side's signature), compare the tau_s itineraries at
       both ends and take the first landing that changes: its letter flips at a
       window edge (brentq on the wrapped phase difference to tau_s or tau_e:
       loss/onset of sticking, or grazing if its relative velocity vanishes) or
       its flight time jumps (a tangency inside the window: brentq on the
       flight's minimum gap: grazing).

    Parameters
    ----------
    a, b : float
        Bracket, a < b, with different signatures at a and b.
    before, after : Probe, optional
        Probes at a and b if already computed.
    anchor : {"left", "right"}
        The side whose family's boundary is wanted (matters when the bracket
        holds several events, e.g. at the edge of a complex region).
    engine, impact_law
        See :func:`dynsys.orbits.returnmap.impact_map`.
        Every map step, itinerary and orbit solve of the location is the
        engine's (the minimum-gap function of a tangency is the closed-form gap
        from the engine's departure phase).

    Returns
    -------
    BifurcationPoint
        Raises :class:`LocateError` if the change cannot be classified.
    """
    a = check_gamma("a", a)
    b = check_gamma("b", b)
    if not a < b:
        raise ParameterError("b", b, f"must exceed a = {a!r}")
    if anchor not in ("left", "right"):
        raise ParameterError("anchor", anchor, "must be 'left' or 'right'")
    ctx = _maps(_ctx, engine, impact_law)
    pa = before if before is not None else probe(a, _ctx=ctx)
    pb = after if after is not None else probe(b, _ctx=ctx)
    own = pa if anchor == "left" else pb
    other = pb if anchor == "left" else pa
    if not own.sticking and own.period is not None:
        pt = _locate_interior(ctx, own, other)
        if pt is not None:
            return pt
    if own.sticking:
        # a sticking signature is the closed take-off itinerary's: the probe at g has it exactly
        # when the itinerary there does, so the bisection need not look for the other side's orbit
        sig = lambda g: ctx.itinerary(g, own.impacts).signature  # noqa: E731  (it closes within its landings)
    else:
        sig = lambda g: probe(g, _ctx=ctx).signature  # noqa: E731
    a2, b2 = _narrow(a, b, own.signature, sig, anchor)
    before_sig = pa.signature if a2 == a else probe(a2, _ctx=ctx).signature
    after_sig = pb.signature if b2 == b else probe(b2, _ctx=ctx).signature
    ia, ib = ctx.itinerary(a2), ctx.itinerary(b2)
    n = min(len(ia.landings), len(ib.landings))
    for j in range(n):
        la, lb = ia.landings[j], ib.landings[j]
        if abs(la.flight_time - lb.flight_time) > JUMP_TOL:
            # a landing appeared (b earlier) or disappeared (a earlier): tangency
            t_guess = min(la.flight_time, lb.flight_time)
            f = _min_gap_function(ctx, j, t_guess, ia.pattern)
            g, unc = _brent(f, a2, b2)
            appear = lb.flight_time < la.flight_time
            _, s_min, s_end = _min_gap_function(ctx, j, t_guess, ia.pattern, where=True)(g)
            # the minimum sits at the window end (h' < 0 up to it): the tangency is at tau_e
            # (near the triple root h' ≈ c (s - s_e)², so the minimum is found only to ~sqrt(eps))
            at_end = abs(s_min - s_end) < 1e-6
            where = ("at the window end tau_e, where ball and plate then have the same height, velocity and "
                     "acceleration" if at_end else "inside the take-off window")
            return BifurcationPoint(
                gamma=g, kind="grazing", before=before_sig, after=after_sig, uncertainty=unc,
                landing=j, edge="tau_e" if at_end else "tangency", relative_velocity=0.0,
                detail=("flight %d (from the take-off) touches the plate with zero relative velocity %.6f rad "
                        "after its departure, %s: the landing there %s" %
                        (j, t_guess, where,
                         "appears (a new instantaneous collision)" if appear else
                         ("disappears (with the short flight after it; the ball now passes the plate and "
                          "lands later, in the sticking zone)" if at_end else "disappears"))))
        if la.stuck != lb.stuck:
            ws, we = ctx.window(a2)
            da = abs(_wrap(la.phase - ws))
            de = abs(_wrap(la.phase - we))
            edge = "tau_s" if da < de else "tau_e"
            f = _edge_function(ctx, j, edge, ia.pattern)
            g, unc = _brent(f, a2, b2)
            w = ctx.itinerary(g, j + 1).landings[j].relative_velocity
            where = "the take-off phase tau_s" if edge == "tau_s" else "the window end tau_e"
            if abs(w) < GRAZING_W_TOL:
                kind = "grazing"
                detail = f"landing {j} reaches the plate at {where} with zero relative velocity"
            elif la.stuck and not lb.stuck:
                kind = "loss-of-sticking"
                detail = (f"sticking landing {j} reaches {where}: its stick shrinks to zero and the "
                          "collision becomes instantaneous")
            else:
                kind = "onset-of-sticking"
                detail = (f"instantaneous landing {j} leaves the take-off window through {where} "
                          f"(relative velocity {w:.6g} g/ω) and sticks")
            return BifurcationPoint(gamma=g, kind=kind, before=before_sig, after=after_sig, uncertainty=unc,
                                    landing=j, edge=edge, relative_velocity=w, detail=detail)
    if before_sig != after_sig:
        return BifurcationPoint(
            gamma=0.5 * (a2 + b2), kind="complex-boundary", before=before_sig, after=after_sig,
            uncertainty=b2 - a2,
            detail=f"edge of the {own.signature} family towards a region without a simple orbit; no landing of "
                   f"the first {n} changes discretely: located by bisection on the signature only")
    raise LocateError(f"no change found between Γ = {a2!r} and {b2!r} ({before_sig} -> {after_sig})")


def _orbit_at(ctx, gamma, seed_phase, period, impacts):
    """Newton-solved orbit (multiplier, phases) or None if Newton fails."""
    orb = ctx.solve(gamma, seed_phase, period, impacts)
    if not orb.converged or "S" in orb.pattern:
        return None
    return orb


def _section_phase(ctx, orb, gamma):
    """The orbit phase farthest from both window edges (a safe Poincaré section)."""
    ts, te = ctx.window(gamma)
    return max((float(p) for p in orb.phases), key=lambda p: min(abs(_wrap(p - ts)), abs(_wrap(p - te))))


def _composed(ctx, gamma, phi, m):
    """(wrap(P^m(φ) - φ), λ(φ) = ∏ dφ'/dφ) of m impact-map steps from φ; None if a step sticks."""
    from dynsys.model.hybrid import reduce_phase

    ms = ctx.steps(reduce_phase(phi)[1], gamma, m)
    if not ms.ok or "S" in ms.kind:
        return None
    return _wrap(float(ms.phase[-1]) - phi), float(ms.monodromy[0, 0])


def _locate_interior(ctx, own: Probe, other: Probe) -> BifurcationPoint | None:
    """Follow own's orbit (no sticking) towards other.gamma: flip or fold, else None."""
    n_steps = 16
    g0, g1 = own.gamma, other.gamma
    orb = _orbit_at(ctx, g0, own.phase, own.period, own.impacts)
    if orb is None:
        return None
    prev_g, prev_orb = g0, orb
    for i in range(1, n_steps + 1):
        g = g0 + (g1 - g0) * i / n_steps
        nxt = _orbit_at(ctx, g, float(prev_orb.phases[0]), own.period, own.impacts)
        if nxt is None:
            return _locate_fold(ctx, own, prev_g, prev_orb, g, other)
        if (prev_orb.multiplier + 1.0) * (nxt.multiplier + 1.0) <= 0.0:
            seed = [float(prev_orb.phases[0])]

            def f(gg):
                o = _orbit_at(ctx, gg, seed[0], own.period, own.impacts)
                if o is None:
                    raise LocateError(f"{own.signature} orbit lost at Γ = {gg!r} while locating its flip")
                return o.multiplier + 1.0

            r, unc = _brent(f, min(prev_g, g), max(prev_g, g))
            lo_sig, hi_sig = (own.signature, other.signature) if g1 > g0 else (other.signature, own.signature)
            return BifurcationPoint(
                gamma=r, kind="period-doubling", before=lo_sig, after=hi_sig, uncertainty=unc, edge="multiplier",
                detail=f"multiplier of the {own.signature} orbit passes through -1 (an orbit of twice the period "
                       "is born)")
        prev_g, prev_orb = g, nxt
    return None


def _locate_fold(ctx, own: Probe, g_in: float, orb, g_out: float, other: Probe) -> BifurcationPoint | None:
    """Saddle-node between g_in (orbit exists) and g_out (Newton fails).

    At fixed Γ, F(φ) = P^m(φ) - φ has the stable and the unstable orbit as
    roots, with F' = λ - 1 of opposite signs; between them F has an extremum
    (λ(φ) = 1) that moves through zero at the fold.  f(Γ) = F(φ_c(Γ)) with
    φ_c the root of λ(φ) - 1 near the orbit is smooth and changes sign.
    """
    m = own.impacts
    phi0 = _section_phase(ctx, orb, g_in)
    width = 0.3

    def phic(g):
        def lam1(p):
            r = _composed(ctx, g, p, m)
            if r is None:
                raise LocateError("the composed map sticks near the fold")
            return r[1] - 1.0
        # the sign change of λ - 1 nearest to phi0 on a grid of 2k intervals over phi0 ± width,
        # the intervals taken outward from phi0 until none left can hold a nearer root (the same
        # brackets and the same root as scanning them all: most calls stop within a few)
        k = 30
        pts = [phi0 + width * (i - k) / k for i in range(2 * k + 1)]
        vals = {}

        def val(i):
            if i not in vals:
                try:
                    vals[i] = lam1(pts[i])
                except LocateError:
                    vals[i] = None
            return vals[i]

        # interval i is [pts[i], pts[i+1]]; its nearest point to phi0 lies (i - k) or (k - 1 - i) steps away
        order = sorted(range(2 * k), key=lambda i: (max(i - k, k - 1 - i, 0), i))
        best, best_key = None, None
        for i in order:
            near = width * max(i - k, k - 1 - i, 0) / k
            if best is not None and near > abs(best - phi0):
                break
            va, vb = val(i), val(i + 1)
            if va is None or vb is None or va * vb > 0.0:
                continue
            c = brentq(lam1, pts[i], pts[i + 1], xtol=1e-15, rtol=_RTOL, maxiter=200)
            key = (abs(c - phi0), i)
            if best_key is None or key < best_key:
                best, best_key = c, key
        if best is None:
            raise LocateError(f"no extremum of P^{m}(φ) - φ near φ = {phi0:.6f} at Γ = {g!r}")
        return best

    def f(g):
        return _composed(ctx, g, phic(g), m)[0]

    try:
        r, unc = _brent(f, min(g_in, g_out), max(g_in, g_out))
    except (LocateError, RuntimeError, ValueError):
        return None
    born_right = g_out < g_in  # the orbit exists above the fold
    return BifurcationPoint(
        gamma=r, kind="saddle-node", before=(other.signature if born_right else own.signature),
        after=(own.signature if born_right else other.signature), uncertainty=unc, edge="multiplier",
        detail=f"the {own.signature} orbit and an unstable partner {'are born' if born_right else 'merge and vanish'}"
               " (multiplier +1; tangent bifurcation)")


def model_band_range(band: int, *, engine=None, effects=None, _ctx=None) -> tuple[float, float]:
    """Γ interval of band n *of the engine's model*: from its grazing Γ*_{n-1} (1 for n = 1) to Γ*_n.

    The paper's model has the closed form :func:`band_range`.  With drag the take-off
    window and flight change, and Γ*_k is located on the engine's own flow: the root
    of the wrapped distance between the take-off flight's landing and the window
    end (the flight from ws lands at we + 2πk with zero relative velocity), by
    brentq to :data:`ROOT_XTOL` from a bracket around the vacuum value.
    """
    band = check_positive_int("band", band)
    ctx = _maps(_ctx, engine, None, effects)
    if ctx.map.effects.drag is None:
        return band_range(band)

    def located(k):
        if k == 0:
            return 1.0
        g0 = grazing_gamma(k)
        f = _edge_function(ctx, 0, "tau_e", "")
        for half in (0.05, 0.15, 0.4):
            a, b = max(g0 - half, 1.0 + 1e-6), g0 + half
            try:
                fa, fb = f(a), f(b)
            except LocateError:
                continue
            if fa * fb < 0.0 and max(abs(fa), abs(fb)) < 3.0:  # a sign change, not the wrap at ±π
                return _brent(f, a, b)[0]
        raise LocateError(f"the band-{k} grazing of this model was not bracketed within ±0.4 of the vacuum Γ*_{k}")

    return located(band - 1), located(band)


def _require_band(n):
    n = check_positive_int("n", n)
    return n


def locate_loss_of_sticking(n: int, *, engine=None, impact_law=None, effects=None) -> BifurcationPoint:
    """Numerically locate the loss of sticking of the period-n sticking orbit (oracle: Γ_cn).

    No closed form is used: band n is scanned with :func:`probe` (step
    4·:data:`GRID_STEP`) for the first change away from nT:S, and the change is
    solved by :func:`locate_transition` (brentq on the wrapped phase difference
    between the take-off flight's landing and tau_s).
    """
    n = _require_band(n)
    return _locate_first(_Maps(engine, impact_law, effects), n, lambda p: p.signature == f"{n}T:S",
                         lambda p: p.signature != f"{n}T:S")


def locate_period_doubling(n: int, *, engine=None, impact_law=None, effects=None) -> BifurcationPoint:
    """Numerically locate the flip of the flight-locked period-n orbit (oracle: sqrt(n²π²+4))."""
    n = _require_band(n)
    return _locate_first(_Maps(engine, impact_law, effects), n, lambda p: p.signature == f"{n}T:I",
                         lambda p: p.signature == f"{2 * n}T:II")


def locate_onset_of_sticking(n: int, *, engine=None, impact_law=None, effects=None) -> BifurcationPoint:
    """Numerically locate the onset of sticking of the period-2n orbit (oracle: :func:`onset_of_sticking_gamma`)."""
    n = _require_band(n)
    return _locate_first(_Maps(engine, impact_law, effects), n, lambda p: p.signature == f"{2 * n}T:II",
                         lambda p: p.signature == f"{2 * n}T:IS")


def locate_grazing(k: int, *, engine=None, impact_law=None, effects=None) -> BifurcationPoint:
    """Numerically locate the grazing at the end of band k (oracle: :func:`grazing_gamma`)."""
    k = _require_band(k)
    lo, hi = band_range(k)
    # bracket by the itinerary alone: the first landing goes from I (before tau_e) to S
    target = f"{k + 1}T:S"
    return _locate_first(_Maps(engine, impact_law, effects), k, lambda p: p.signature != target, lambda p: p.signature == target,
                         lo=hi - 0.2, hi=min(hi + 0.2, grazing_gamma(k + 1) - 1e-3))


def _locate_first(ctx, n, is_before, is_after, lo=None, hi=None, step=GRID_STEP * 4):
    """Scan the band with a coarse step for the first before->after change; locate it."""
    blo, bhi = band_range(n)
    lo = blo + 1e-9 if lo is None else lo
    hi = bhi if hi is None else hi
    steps = int(math.ceil((hi - lo) / step))
    prev = probe(lo, _ctx=ctx)
    for i in range(1, steps + 1):
        g = lo + (hi - lo) * i / steps
        cur = probe(g, _ctx=ctx)
        if is_before(prev) and is_after(cur):
            return locate_transition(prev.gamma, cur.gamma, prev, cur, _ctx=ctx)
        prev = cur
    raise LocateError(f"no such transition found in band {n} (Γ in [{lo}, {hi}])")


# -----------------------------------------------------------------------------
# cascades
# -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, kw_only=True)
class Family:
    """A Γ interval on which the motion from rest keeps one signature.

    Attributes
    ----------
    signature : str
        Orbit signature, or ``"complex"`` for a region without a simple family
        (chaotic bands and windows with more than :data:`MAX_SIMPLE_IMPACTS`
        collisions per period).
    gamma_lo, gamma_hi : float
        The interval (located end points, or scan points for complex regions).
    band : int
    n_windows : int
        For complex regions: number of distinct periodic signatures seen on the scan.
    """

    signature: str
    gamma_lo: float
    gamma_hi: float
    band: int
    n_windows: int = 0

    @property
    def key(self) -> str:
        return f"{self.signature}@[{self.gamma_lo:.10f},{self.gamma_hi:.10f}]"


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class CascadeTable(Result):
    """The bifurcation cascade of one band (result of :func:`cascade`).

    Attributes
    ----------
    band : int
    gamma_range : (float, float)
        Band interval (:func:`band_range`).
    points : tuple of BifurcationPoint
        In increasing Γ.
    families : tuple of Family
        The signature intervals between the points.
    status : str
        ``Status.COMPLETED`` or ``Status.PARTIAL`` (some transition could not be located; see message).
    message : str
    grid_step : float
        Γ step of the bracketing scan.
    elapsed_s : float
        Wall time of the computation, s.
    engine : str
        The engine whose map steps and orbit solves produced the points.
    effects : Effects
        The model (restitution, drag).
    branches : tuple of Branch
        The branches followed by continuation (:mod:`dynsys.orbits.continuation`), each
        with how it ended; the points found on one name it (``point.branch``).
    delta : tuple of dict
        Feigenbaum estimates δ_k = (Γ_k - Γ_{k-1})/(Γ_{k+1} - Γ_k), each with the
        three located flips it is made of (``{"delta", "flips", "periods"}``).
    """

    band: int
    gamma_range: tuple
    points: tuple
    families: tuple
    status: Status = Status.COMPLETED
    message: str = ""
    grid_step: float = GRID_STEP
    elapsed_s: float = math.nan
    engine: str = "kernel"
    effects: object = None
    branches: tuple = ()
    delta: tuple = ()

    def __post_init__(self):
        from dynsys.config.effects import Effects

        if self.effects is None:
            object.__setattr__(self, "effects", Effects())
        object.__setattr__(self, "status", Status(self.status))

    _figure = "dynsys.explore.plot:cascade_table"

    def to_xarray(self):
        """The table as an ``xarray.Dataset`` along ``point`` and ``family`` (the layout of
        :func:`dynsys.explore.labelled.cascade_to_xarray`, CF units, engine/effects/status attributes)."""
        from dynsys._results import dataset

        pts, fams = self.points, self.families
        S = object

        def col(vals, dtype=None):
            return np.array(vals, dtype=dtype)

        point = {
            "gamma": (col([p.gamma for p in pts], float), "1", "Γ of the bifurcation"),
            "kind": (col([p.kind for p in pts], S), "", "kind of bifurcation"),
            "before": (col([p.before for p in pts], S), "", "orbit signature just below Γ"),
            "after": (col([p.after for p in pts], S), "", "orbit signature just above Γ"),
            "located": (col([bool(p.located) for p in pts], bool), "1", "root of an event function (else an estimate)"),
            "uncertainty": (col([p.uncertainty for p in pts], float), "1", "bound on the error in Γ"),
            "landing": (col([-1 if p.landing is None else p.landing for p in pts], np.int64), "1",
                        "index of the itinerary landing at the event (-1: none)"),
            "edge": (col([p.edge for p in pts], S), "", "window edge or condition of the event"),
            "relative_velocity": (col([p.relative_velocity for p in pts], float), "g/ω",
                                  "landing relative velocity at the event"),
            "phase": (col([p.phase for p in pts], float), "rad", "an impact phase of the orbit at the event"),
            "detail": (col([p.detail for p in pts], S), "", "what happens"),
        }
        family = {
            "family_signature": (col([f.signature for f in fams], S), "", "orbit signature of the family"),
            "family_gamma_lo": (col([f.gamma_lo for f in fams], float), "1", "lower end of the family's Γ interval"),
            "family_gamma_hi": (col([f.gamma_hi for f in fams], float), "1", "upper end of the family's Γ interval"),
            "family_n_windows": (col([f.n_windows for f in fams], np.int64), "1",
                                 "periodic windows seen in a complex region"),
        }
        variables = {k: (("point",), v, u, ln) for k, (v, u, ln) in point.items()}
        variables.update({k: (("family",), v, u, ln) for k, (v, u, ln) in family.items()})
        return dataset(variables, record=self,
                       coords={"point": (("point",), np.arange(len(pts)), "1", "bifurcation point"),
                               "family": (("family",), np.arange(len(fams)), "1", "orbit family")},
                       attrs={"band": self.band, "gamma_range": list(self.gamma_range), "grid_step": self.grid_step,
                              "elapsed_s": self.elapsed_s, "delta": list(self.delta)})

    @property
    def deltas(self) -> tuple:
        """The δ estimates alone (floats)."""
        return tuple(d["delta"] for d in self.delta)

    def __repr__(self) -> str:
        pts = ", ".join(f"{p.kind}@{p.gamma:.10g}" for p in self.points)
        eff = "" if self.effects.is_paper else f", effects={', '.join(self.effects.selected)}"
        return (f"CascadeTable(band {self.band}{eff}, {len(self.points)} points [{pts}], "
                f"{len(self.branches)} branches, status={self.status!s}, engine={self.engine!r})")

    def __iter__(self):
        return iter(self.points)

    def __len__(self):
        return len(self.points)

    def of_kind(self, kind: str) -> list:
        return [p for p in self.points if p.kind == kind]

    @classmethod
    def from_dict(cls, d: dict) -> "CascadeTable":
        """Inverse of :meth:`to_dict` (e.g. to rebuild tables saved as JSON)."""
        if isinstance(d, cls):
            return d
        fields = {f.name for f in dataclasses.fields(BifurcationPoint)}
        nan_if_none = ("relative_velocity", "phase", "uncertainty")
        pts = tuple(BifurcationPoint(**{k: (math.nan if (k in nan_if_none and v is None) else v)
                                        for k, v in p.items() if k in fields}) for p in d["points"])
        fams = tuple(Family(**f) for f in d["families"])
        from dynsys.config.effects import Effects

        eff = Effects.from_dict(d.get("effects"))
        branches = ()
        if d.get("branch_records"):
            from dynsys._results import _resolve

            Branch = _resolve("dynsys.orbits.continuation:Branch")  # the continuation layer, above this module
            if hasattr(Branch, "from_dict"):
                branches = tuple(Branch.from_dict(b) for b in d["branch_records"])
        elapsed = d.get("elapsed_s")
        return cls(band=d["band"], gamma_range=tuple(d["gamma_range"]), points=pts, families=fams,
                   status=Status(d.get("status", Status.COMPLETED)), message=d.get("message", ""),
                   grid_step=d.get("grid_step", GRID_STEP) if d.get("grid_step") is not None else math.nan,
                   elapsed_s=math.nan if elapsed is None else float(elapsed), engine=d.get("engine", "kernel"),
                   effects=eff, branches=branches, delta=tuple(d.get("delta", ())))

    def to_dict(self) -> dict:
        """``{"band", "points": [...], ...}`` as printed by ``dynsys cascade --json``."""
        return {
            "band": self.band,
            "points": [p.to_dict() for p in self.points],
            "gamma_range": list(self.gamma_range),
            "families": [dataclasses.asdict(f) for f in self.families],
            "status": self.status,
            "message": self.message,
            "grid_step": self.grid_step,
            "elapsed_s": self.elapsed_s,
            "engine": self.engine,
            "effects": self.effects.to_dict(),
            "branches": [_branch_summary(b) for b in self.branches],
            "branch_records": [b.to_dict() for b in self.branches],  # the branches themselves (from_dict)
            "delta": list(self.delta),
            "units": {"gamma": "dimensionless Γ = 4π²f²A/g", "relative_velocity": "g/ω", "phase": "rad"},
        }


def _branch_summary(b) -> dict:
    """A followed branch in a cascade table's JSON: what it was, where it went, how it ended."""
    lo, hi = b.range
    st = np.asarray(b.stable, dtype=bool)
    cut = np.flatnonzero(np.diff(st.astype(np.int8))) + 1
    edges = np.concatenate([[0], cut, [len(st)]]).astype(int)
    unstable = [sorted((float(b.values[a]), float(b.values[e - 1]))) for a, e in zip(edges[:-1], edges[1:])
                if len(st) and not st[a]]
    return {"signature": b.signature, "parameter": b.parameter, "range": [lo, hi], "points": len(b),
            "unstable_points": int(np.count_nonzero(~st)), "unstable_ranges": unstable,
            "special_points": [{"kind": sp.kind, "parameter": sp.parameter, "precision": sp.precision}
                               for sp in b.special_points],
            "end": b.end, "status": b.status.value, "message": b.message}


CASCADE_MIN_POINTS: int = 4
"""Scan points the grid must put inside the narrowest interval between the band's
closed-form events (its ends Γ*_{n-1}, Γ*_n, the loss of sticking Γ_cn and the flip
sqrt(n²π²+4)); a coarser grid cannot resolve the band and is refused."""

def cascade(band: int | None = None, *, grid_step: float = GRID_STEP, engine=None, impact_law=None,
            effects=None, progress: bool | None = None, max_period: int = 64, branches: bool = True,
            max_seconds=None) -> CascadeTable:
    """The bifurcation cascade of the motion from rest in band n (Γ*_{n-1} < Γ <= Γ*_n).

    1. Probe the attractor reached from rest (:func:`probe`) on a grid of step
       ``grid_step`` over the band (plus a margin past Γ*_n).
    2. Runs of equal *simple* signature (at most :data:`MAX_SIMPLE_IMPACTS`
       collisions per period) become families; the others are merged into
       complex regions.
    3. Each change between neighbouring grid points that bounds a simple family
       is located by :func:`locate_transition` (brentq, to :data:`ROOT_XTOL`).
       A complex region gets a ``chaos-onset`` estimate at its first grid point
       with positive Lyapunov exponent and no short attracting orbit.

    Parameters
    ----------
    band : int
        1 <= band <= :data:`MAX_BAND`.
    grid_step : float, default :data:`GRID_STEP` (5e-3)
    engine, impact_law
        See :func:`dynsys.orbits.returnmap.impact_map`.
        The table records the engine.
    progress : bool, optional
        Progress bar over the scan (default: when a terminal or a notebook is watching;
        the scan is ~1 s on the kernel, ~15 s on heyoka).
    branches : bool, default True
        r = 0: also continue the branches of the band's families without a sticking
        collision (pseudo-arclength, through their flips into their unstable parts,
        and the doubled branches born there); the table lists them (``branches``)
        and each point found on one names it (``point.branch``).
    max_period : int, default 64
        r > 0: the cascade is followed up to the flip that creates this period.
    effects : Effects, optional
        The model's effects (default: the paper's).  With restitution r > 0 the
        cascade is that of the orbit with one impact per ``band`` cycles (default
        1) up to period 64, with Feigenbaum δ estimates:
        :func:`restitution_cascade` (continuation and branch switching).  Drag has no closed form:
        the engine is heyoka built with the drag term.
    max_seconds : float, Budget or None, default None
        Wall-clock budget (:mod:`dynsys._budget`).  r = 0: polled between the scan's
        probes (a scan it ends returns no points, status ``TIME_LIMIT``) and shared by
        the branches (a branch it ends stops there, the table is ``TIME_LIMIT``);
        r > 0: shared by the continuations (:func:`restitution_cascade`).

    Returns
    -------
    CascadeTable
        One table for every effect set (r > 0: ``branches`` and ``delta`` are filled).
    """
    from dynsys.config.effects import Effects, check_effects

    effects = check_effects(effects)
    if impact_law is not None and getattr(impact_law, "restitution", 0.0) > 0.0:
        effects = Effects(restitution=impact_law.restitution, drag=None if effects is None else effects.drag)
        impact_law = None
    if effects is not None and effects.restitution > 0.0:
        return restitution_cascade(effects, n=1 if band is None else check_positive_int("band", band),
                                   engine=engine, max_period=max_period, max_seconds=max_seconds)
    if band is None:
        raise ParameterError("band", band, "is required for the r = 0 cascade (1..%d)" % MAX_BAND)
    band = check_positive_int("band", band)
    if band > MAX_BAND:
        raise ParameterError("band", band, f"cascades are provided for bands 1..{MAX_BAND}")
    grid_step = check_positive("grid_step", grid_step)
    if not math.isfinite(1.0 / grid_step):  # a subnormal step: its point count is not a number
        raise ParameterError("grid_step", grid_step, "too small: 1/step overflows a double")
    from dynsys._budget import as_budget

    budget = as_budget(max_seconds)
    ctx = _Maps(engine, impact_law, effects)
    lo, hi = model_band_range(band, _ctx=ctx)
    events = sorted({lo, hi} | {x for x in (loss_of_sticking_gamma(band), period_doubling_gamma(band)) if lo < x < hi})
    finest = min(b - a for a, b in zip(events, events[1:]))
    if grid_step > finest / CASCADE_MIN_POINTS:
        raise ParameterError("grid_step", grid_step, f"too coarse to resolve band {band}: its closed-form events "
                             f"{', '.join(f'{x:.4f}' for x in events)} lie {finest:.4f} apart, and the scan needs "
                             f"{CASCADE_MIN_POINTS} points between them: grid_step <= {finest / CASCADE_MIN_POINTS:.4g}")
    t0 = _time.perf_counter()
    g_lo = lo + 1e-9
    g_hi = hi + min(0.05, 0.5 * (model_band_range(band + 1, _ctx=ctx)[1] - hi))
    n = math.ceil((g_hi - g_lo) / grid_step)
    if n > MAX_GRID_POINTS:
        raise ParameterError("grid_step", grid_step, f"too fine: needs {n:.3g} probes of band {band}, more than "
                                                     f"MAX_GRID_POINTS = {MAX_GRID_POINTS}")
    n = int(n)
    from dynsys._progress import progress_bar

    bar = progress_bar(progress, total=n + 1, desc=f"cascade band {band} ({ctx.name})", unit="Γ")
    probes = []
    try:
        for i in range(n + 1):
            if budget.expired():
                return CascadeTable(band=band, gamma_range=(lo, hi), points=(), families=(),
                                    status=Status.TIME_LIMIT, grid_step=grid_step, engine=ctx.name,
                                    effects=ctx.map.effects, elapsed_s=_time.perf_counter() - t0,
                                    message=budget.message(f"the scan ended after {i} of {n + 1} probes: "
                                                           "nothing located"))
            probes.append(probe(g_lo + (g_hi - g_lo) * i / n, _ctx=ctx))
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    # blocks: maximal runs of one simple signature ("family"), or of anything else ("complex")
    blocks = []  # [kind, i0, i1, signature]
    for i, p in enumerate(probes):
        kind = "family" if p.simple else "complex"
        key = p.signature if kind == "family" else "complex"
        if blocks and blocks[-1][0] == kind and blocks[-1][3] == key:
            blocks[-1][2] = i
        else:
            blocks.append([kind, i, i, key])
    points, problems = [], []
    if band == 1:
        points.append(BifurcationPoint(gamma=1.0, kind="lift-off", before="rest", after=probes[0].signature,
                                       detail="Γ sin tau = 1 first has a root (Eq. (1)): the ball starts to leave "
                                              "the plate once per cycle"))
    # located Γ of the lower and upper end of every block (None: not located)
    ends = [[None, None] for _ in blocks]
    ends[0][0] = lo

    def locate(i, anchor):
        pa, pb = probes[i], probes[i + 1]
        try:
            return locate_transition(pa.gamma, pb.gamma, pa, pb, anchor=anchor, _ctx=ctx)
        except (LocateError, RuntimeError, ValueError) as exc:
            problems.append(f"Γ in [{pa.gamma:.6f}, {pb.gamma:.6f}] {pa.signature} -> {pb.signature}: {exc}")
            return None

    for k in range(len(blocks) - 1):
        left, right = blocks[k], blocks[k + 1]
        i = left[2]
        if left[0] == "family":
            # where the left family ends (for family|family this is the shared event)
            pt = locate(i, "left")
            if pt is not None:
                points.append(pt)
                ends[k][1] = pt.gamma
                ends[k + 1][0] = pt.gamma
        else:
            # complex|family: where the right family starts
            pt = locate(i, "right")
            if pt is not None:
                points.append(pt)
                ends[k][1] = pt.gamma
                ends[k + 1][0] = pt.gamma
        if right[0] == "complex":
            # chaos-onset estimate: first grid point without a short orbit and with λ_Lyap > 0
            for j in range(right[1], right[2] + 1):
                p = probes[j]
                if p.signature == _NOT_CONVERGED and p.lyapunov > 0.0:
                    points.append(BifurcationPoint(
                        gamma=p.gamma, kind="chaos-onset", before=probes[j - 1].signature, after=_NOT_CONVERGED,
                        located=False, uncertainty=probes[j].gamma - probes[j - 1].gamma,
                        detail="estimate: first scan point without an attracting orbit of <= %d impacts and "
                               "with Lyapunov exponent %.3g per impact (> 0)" % (MAX_INTERIOR_IMPACTS, p.lyapunov)))
                    break
    # points located past the band end (in the margin scanned to bracket the
    # grazing at Γ*_n) belong to the next band: dropped, and the message says so
    beyond = [p for p in points if p.gamma > hi + 1e-9]
    points = [p for p in points if p.gamma <= hi + 1e-9]
    points.sort(key=lambda p: p.gamma)
    families = []
    for k, blk in enumerate(blocks):
        e0 = ends[k][0] if ends[k][0] is not None else probes[blk[1]].gamma
        e1 = ends[k][1] if ends[k][1] is not None else min(hi, probes[blk[2]].gamma)
        e0, e1 = max(e0, lo), min(e1, hi)
        if not e0 < e1:
            continue
        if blk[0] == "family":
            families.append(Family(signature=blk[3], gamma_lo=e0, gamma_hi=e1, band=band))
        else:
            sigs = {probes[j].signature for j in range(blk[1], blk[2] + 1)} - {_NOT_CONVERGED}
            families.append(Family(signature="complex", gamma_lo=e0, gamma_hi=e1, band=band, n_windows=len(sigs)))
    notes = list(problems)
    if grid_step > GRID_STEP_MAX:
        notes.append(f"grid_step {grid_step:g} is coarser than GRID_STEP_MAX = {GRID_STEP_MAX:g}: families "
                     "narrower than the step can be missing (status partial)")
    status = Status.COMPLETED if not notes else Status.PARTIAL
    if beyond:
        notes.append("located beyond the band end Γ*_%d = %.12g (left to band %d): %s" % (
            band, hi, band + 1, ", ".join(f"{p.kind} at Γ = {p.gamma:.12g}" for p in beyond)))
    brs = []
    if branches:
        from dynsys.orbits.continuation import KNOWN_EVENTS

        # the branches end at the events the table has located (checked on each branch, not assumed),
        # and at the grazing where the band starts (located here: it is the previous band's point)
        start = _band_start_event(ctx, band, lo, probes[0]) if band > 1 else None
        token = KNOWN_EVENTS.set(tuple(points) + tuple(beyond) + ((start,) if start is not None else ()))
        try:
            brs, bnotes = _band_branches(ctx, blocks, probes, lo, g_hi, budget)
        finally:
            KNOWN_EVENTS.reset(token)
        notes.extend(bnotes)
        if any(b.end == "time" for b in brs) or (budget.limited and budget.expired()):
            status = Status.TIME_LIMIT
            notes.append(budget.message("branches stopped"))
        points = [_on_branch(p, brs) for p in points]
    return CascadeTable(band=band, gamma_range=(lo, hi), points=tuple(points), families=tuple(families),
                        status=status, message="; ".join(notes), grid_step=grid_step,
                        elapsed_s=_time.perf_counter() - t0, engine=ctx.name, effects=ctx.map.effects,
                        branches=tuple(brs))


def _band_start_event(ctx, band, lo, first):
    """The grazing at the start of band n > 1 (Γ*_{n-1}), located on the take-off itinerary, or None.

    The band's first family (sticking) is born there from the previous band's last one; the
    event is bracketed from just below ``lo`` (the band's start: the model's Γ*_{n-1}) to the
    scan's first probe and located like every table point (:func:`locate_transition`, anchored
    on the band's side).  Only the branches use it (the previous band's table lists it).
    """
    if not first.sticking:
        return None
    a = lo - 1e-3
    try:
        pa = probe(a, _ctx=ctx)
        if pa.signature == first.signature:
            return None
        pt = locate_transition(a, first.gamma, pa, first, anchor="right", _ctx=ctx)
    except (LocateError, RuntimeError, ValueError):
        return None
    return pt if pt.kind == "grazing" and pt.after == first.signature else None


BRANCH_MATCH_TOL: float = 1e-9
"""A located point of the scan and a special point of a branch within this (in Γ) are the same event."""


STICKING_DS_MAX: float = 0.5
"""Largest arclength step of the cascade's sticking branches (the default ``ds_max`` is 0.05).

A sticking orbit is the take-off itinerary, superstable (multipliers 0) and a smooth
function of Γ between its nonsmooth ends: it has no fold or flip to step over, and the
corrector's reach (:data:`dynsys.orbits.continuation.CORRECTOR_REACH`) still bounds each
step.  Its ends are located as on any branch, so the points do not depend on the step
(``tests/test_continuation.py``); the branch has fewer points (1T:S of band 1: 103 instead of 383)."""

def _band_branches(ctx, blocks, probes, lo, hi, budget=None):
    """The branches of the band's families, continued both ways.

    Every family of the scan is continued by pseudo-arclength
    (:func:`dynsys.orbits.continuation.continue_orbit`) over the band: families
    without a sticking collision through their flips into their unstable
    continuation (which no scan of the attractor from rest can see), the doubled
    branch born at each flip too when the scan has not found it (branch switching);
    sticking families (superstable, multiplier 0, for as long as they exist) to
    their ends, located on the take-off itinerary.
    """
    from dynsys.orbits.continuation import ContinuationParameters, continue_orbit, switch_at_flip

    out, notes = [], []
    sticking = ContinuationParameters(ds_max=STICKING_DS_MAX)

    def have(sig, g):
        return any(b.signature == sig and b.range[0] - 1e-9 <= g <= b.range[1] + 1e-9 for b in out)

    def born(flip, period):
        # a branch of twice the period already meets this flip (its vertex was located there)
        return any(b.period == 2 * period and any(abs(q.parameter - flip.parameter) <= BRANCH_MATCH_TOL
                                                  for q in b.of_kind("flip")) for b in out)

    seeds = []
    for blk in blocks:
        if blk[0] != "family":
            continue
        p = probes[(blk[1] + blk[2]) // 2]
        seeds.append((p.gamma, p.phase, p.period, p.impacts, blk[3], None))
    for _ in range(3 * len(seeds) + 4):  # bounded: each seed once, plus the doubled branches found
        if not seeds:
            break
        g, phase, period, impacts, sig, parent = seeds.pop(0)
        if have(sig, g) or (parent is not None and born(parent, period // 2)):
            continue
        if budget is not None and budget.expired():
            notes.append(f"branch of {sig} at Γ = {g:.6f} not started: out of time")
            continue
        orb = ctx.solve(g, phase, period, impacts)
        if not orb.converged:
            notes.append(f"branch of {sig} at Γ = {g:.6f} not started: {orb.message}")
            continue
        try:
            br = continue_orbit(orb, "gamma", (lo, hi), engine=ctx.map.engine, max_seconds=budget,
                                settings=sticking if "S" in orb.pattern else None)
        except ParameterError as exc:
            notes.append(f"branch of {sig} at Γ = {g:.6f} not continued: {exc}")
            continue
        out.append(br)
        for sp in br.of_kind("flip"):
            if "turns where" in sp.detail or born(sp, br.period):
                continue  # the vertex of this doubled branch (its parent's flip), or a doubled branch known
            sw = switch_at_flip(br, sp)
            if sw is not None and not have(sw[0].signature, sw[1]):
                o2, g2 = sw
                seeds.append((g2, float(o2.phases[0]), o2.period, o2.impacts_per_period, o2.signature, sp))
    return out, notes


def _on_branch(p, brs):
    """The point with ``branch`` set to the branch whose special point it is (within :data:`BRANCH_MATCH_TOL`)."""
    for i, b in enumerate(brs):
        for sp in b.special_points:
            if sp.kind != "range-end" and abs(sp.parameter - p.gamma) <= BRANCH_MATCH_TOL:
                return dataclasses.replace(p, branch=i)
    return p


CASCADE_MIN_POINTS: int = 4


# -----------------------------------------------------------------------------
# the r > 0 cascade: continuation and branch switching
# -----------------------------------------------------------------------------

CASCADE_MAX_LEVEL: int = 8
"""Bound on period doublings followed by the r > 0 cascade (period 2^8 n)."""

_SP_KIND = {"fold": "saddle-node", "flip": "period-doubling", "neimark-sacker": "neimark-sacker",
            "loss-of-sticking": "loss-of-sticking", "onset-of-sticking": "onset-of-sticking", "grazing": "grazing",
            "chatter-onset": "chatter-onset", "chatter-end": "chatter-end", "pattern-change": "complex-boundary"}


def _seed_orbit(mp, n, r):
    """The period-n bouncing orbit (one impact per n cycles) at some Γ, by Newton.

    The closed form (:func:`dynsys.orbits.closed_forms.period_n_orbit`) gives only the
    Newton guess and the Γ interval to try (between its fold and flip); the orbit is
    the map's.  Returns (Γ, orbit) or None.
    """
    from dynsys.orbits.closed_forms import flip_gamma, period_n_orbit, saddle_node_gamma
    from dynsys.orbits.returnmap import ORBIT_TOL, _solve

    g_sn, g_pd = max(saddle_node_gamma(r, n), 1.0), flip_gamma(r, n)
    for frac in (0.5, 0.7, 0.3, 0.85, 0.15, 0.95):
        g = g_sn + frac * (g_pd - g_sn)
        cf = period_n_orbit(g, r, n)
        if not cf["exists"]:
            continue
        orb = _solve(mp, g, (cf["phase"], cf["w_minus"]), n, 1, ORBIT_TOL)
        if orb.converged and orb.pattern == "I" and orb.period == n:
            return g, orb
    return None


def _point_from(sp, br, before, after, index):
    kind = _SP_KIND.get(sp.kind, "complex-boundary")
    return BifurcationPoint(gamma=sp.parameter, kind=kind, before=before, after=after, located=sp.located,
                            uncertainty=max(sp.precision, 0.0), edge="multiplier" if kind in (
                                "saddle-node", "period-doubling", "neimark-sacker") else "",
                            detail=sp.detail, phase=float(sp.state[0]), relative_velocity=float(sp.state[1]),
                            branch=index)


def restitution_cascade(effects, n: int = 1, *, engine=None, max_period: int = 64,
                        max_seconds: float | None = None) -> CascadeTable:
    """The period-doubling cascade of the orbit with one impact per n cycles, r > 0, by continuation.

    1. the period-n bouncing orbit is solved by Newton (from its closed form, a guess only);
    2. its branch is continued down in Γ (pseudo-arclength,
       :func:`dynsys.orbits.continuation.continue_orbit`) through its fold — the
       saddle-node where it is born with an unstable partner, whose branch is then
       followed back up to the seed's Γ — or to the nonsmooth event that ends it (at
       small r a grazing), and up to its flip;
    3. at each flip the period-doubled orbit is found (branch switching,
       :func:`dynsys.orbits.continuation.switch_at_flip`) and its branch continued
       up to its own flip, until the flip that creates ``max_period``·n or a branch
       ends otherwise (at small r a chatter begins: the r > 0 form of the paper's
       onset of sticking).

    Every point is located on a branch (fold and flip by brentq on det(M ∓ I)
    along the arclength), never taken from a closed form.

    Returns
    -------
    CascadeTable
        ``points`` (saddle-node or the branch's lower end, then the flips, then how
        the last branch ended), ``branches`` (each followed branch and how it ended),
        ``delta`` (δ estimates with their flips).
    """
    from dynsys.orbits.continuation import ContinuationParameters, continue_orbit, switch_at_flip
    from dynsys.orbits.returnmap import mapper

    t0 = _time.perf_counter()
    r = effects.restitution
    max_period = check_positive_int("max_period", max_period)
    from dynsys._budget import as_budget

    budget = as_budget(max_seconds)  # seconds, a shared Budget, or None (dynsys._budget)
    deadline = _time.monotonic() + budget.remaining() if budget.limited else None
    mp = mapper(engine, None, effects)
    seed = _seed_orbit(mp, n, r)
    table = dict(band=n, engine=mp.name, effects=mp.effects, grid_step=math.nan)
    if seed is None:
        return CascadeTable(gamma_range=(math.nan, math.nan), points=(), families=(), status=Status.PARTIAL,
                            message=f"the period-{n} bouncing orbit was not found by Newton", elapsed_s=
                            _time.perf_counter() - t0, **table)
    g0, orb = seed
    from dynsys.orbits.closed_forms import flip_gamma

    span = flip_gamma(r, n) - max(1.0, g0 * 0.5)
    lo, hi = 1.0 + 1e-9, g0 + 3.0 * max(span, 0.5)
    settings = ContinuationParameters(ds=min(1e-3, 0.01 * span), ds_max=max(0.02 * span, 1e-6))
    left = lambda: None if deadline is None else max(deadline - _time.monotonic(), 1e-3)  # noqa: E731
    # down through the fold onto the saddle branch (its unstable partner), back up to g0
    down = continue_orbit(orb, "gamma", (lo, g0), direction="down", settings=settings, max_seconds=left())
    branches = [down]
    points = []
    sig = orb.signature
    low = [sp for sp in down.special_points if sp.kind != "range-end"]
    if low:
        # the down part is stored far end first: the event nearest the seed (the highest index)
        # is where the family is born (its fold), not an event further along the saddle
        sp = max(low, key=lambda s: s.index)
        points.append(_point_from(sp, down, "none" if sp.kind == "fold" else "other", sig, 0))
    up = continue_orbit(orb, "gamma", (g0, hi), direction="up", settings=settings, stop_at=("flip",),
                        max_seconds=left())
    branches.append(up)
    flips, periods = [], []
    status, message = Status.COMPLETED, ""
    cur, period = up, n
    for level in range(CASCADE_MAX_LEVEL + 1):  # bounded: one flip per level
        fl = cur.of_kind("flip")
        if not fl:
            ends = [sp for sp in cur.special_points if sp.kind not in ("range-end",)]
            if ends:
                sp = ends[-1]
                points.append(_point_from(sp, cur, cur.signature, "other", len(branches) - 1))
            status = Status.COMPLETED if period >= max_period * n else Status.PARTIAL
            message = (f"the {cur.signature} branch ends without a flip: {cur.message}" if status == Status.PARTIAL
                       else "")
            break
        sp = fl[0]
        flips.append(sp.parameter)
        periods.append(period)
        sw = switch_at_flip(cur, sp) if period * 2 <= max_period * n * 2 else None
        new_sig = sw[0].signature if sw is not None else f"{2 * period}T"
        points.append(_point_from(sp, cur, cur.signature, new_sig, len(branches) - 1))
        if period * 2 >= max_period * n:
            break
        if sw is None:
            status, message = Status.PARTIAL, f"the doubled orbit was not found after the flip at Γ = {sp.parameter!r}"
            break
        o2, g2 = sw
        gap = sp.parameter - (flips[-2] if len(flips) > 1 else g0)
        st2 = ContinuationParameters(ds=max(gap / 200.0, 1e-10), ds_min=1e-13, ds_max=max(gap / 8.0, 1e-9))
        cur = continue_orbit(o2, "gamma", (g2, g2 + 20.0 * abs(gap) + 1e-6), direction="up", settings=st2,
                             stop_at=("flip",), max_seconds=left())
        branches.append(cur)
        period *= 2
        if cur.status == Status.TIME_LIMIT:
            status, message = Status.TIME_LIMIT, "the wall-clock budget ran out"
            break
    deltas = tuple({"delta": (flips[i] - flips[i - 1]) / (flips[i + 1] - flips[i]),
                    "flips": (flips[i - 1], flips[i], flips[i + 1]),
                    "periods": (periods[i - 1], periods[i], periods[i + 1])}
                   for i in range(1, len(flips) - 1))
    points.sort(key=lambda p: p.gamma)
    fams = tuple(Family(signature=b.signature, gamma_lo=float(b.values[b.stable].min()),
                        gamma_hi=float(b.values[b.stable].max()), band=n)
                 for b in branches if np.any(b.stable))
    rng = (points[0].gamma, points[-1].gamma) if points else (math.nan, math.nan)
    return CascadeTable(gamma_range=rng, points=tuple(points), families=fams, status=status, message=message,
                        elapsed_s=_time.perf_counter() - t0, branches=tuple(branches), delta=deltas, **table)


# -----------------------------------------------------------------------------
# the orbit-family graph
# -----------------------------------------------------------------------------


def family_graph(tables):
    """Directed graph of orbit families (nodes) and bifurcations (edges) along Γ.

    Parameters
    ----------
    tables : iterable of CascadeTable
        Usually ``[cascade(n) for n in (1, 2, 3)]``.

    Returns
    -------
    networkx.DiGraph
        Node id ``"<signature>@[lo,hi]"`` with attributes ``signature``,
        ``gamma_lo``, ``gamma_hi``, ``band``, ``complex`` (bool), ``n_windows``;
        an edge from the family below to the family above each located point
        with attributes ``kind``, ``gamma``, ``detail``.  Families continuing
        across a band boundary are merged.  A node ``"rest"`` precedes lift-off.
    """
    import networkx as nx

    G = nx.DiGraph()
    fams = []
    for t in tables:
        for f in t.families:
            if fams and fams[-1].signature == f.signature and abs(fams[-1].gamma_hi - f.gamma_lo) < 1e-9:
                prev = fams.pop()
                f = Family(signature=f.signature, gamma_lo=prev.gamma_lo, gamma_hi=f.gamma_hi, band=prev.band,
                           n_windows=f.n_windows)
            fams.append(f)
    pts = sorted((p for t in tables for p in t.points), key=lambda p: p.gamma)
    G.add_node("rest", signature="rest", gamma_lo=0.0, gamma_hi=1.0, band=0, complex=False, n_windows=0)
    for f in fams:
        G.add_node(f.key, signature=f.signature, gamma_lo=f.gamma_lo, gamma_hi=f.gamma_hi, band=f.band,
                   complex=f.signature == "complex", n_windows=f.n_windows)
    nodes = ["rest"] + [f.key for f in fams]
    los = [0.0] + [f.gamma_lo for f in fams]
    for p in pts:
        if not p.located:
            continue
        # the family that starts at this point, and the one before it
        k = min(range(len(los)), key=lambda i: abs(los[i] - p.gamma))
        if k == 0 or abs(los[k] - p.gamma) > 1e-9:
            continue
        G.add_edge(nodes[k - 1], nodes[k], kind=p.kind, gamma=p.gamma, detail=p.detail)
    return G


def graph_to_json(G) -> str:
    """The family graph as node-link JSON (networkx.node_link_data)."""
    import networkx as nx

    return json.dumps(nx.node_link_data(G, edges="edges"), indent=2)


def write_graphml(G, path) -> None:
    """Write the family graph as GraphML (all attributes are str/float/int/bool)."""
    import networkx as nx

    nx.write_graphml(G, path)
