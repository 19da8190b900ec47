"""The itinerary of the take-off phase and the motion reached from rest (the r = 0 ball's object).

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
bracketed on a grid and solved by ``brentq`` (:mod:`dynsys.orbits.locators`).

This module holds the itinerary (:func:`itinerary`), the probe of the attractor
reached from rest (:func:`probe`) and the mpmath oracle of an itinerary's events
(:func:`closed_form_event`).  It is the lowest of the r = 0 modules: the locators,
the continuation (which refines a sticking branch's ends on the itinerary) and the
cascade (:mod:`dynsys.orbits.bifurcation`) import it; it imports none of them.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from dynsys._validate import ParameterError, check_gamma, check_positive_int
from dynsys.model.hybrid import TWO_PI, wrap_phase as _wrap

__all__ = ["ITINERARY_MAX_IMPACTS", "INTERIOR_TRANSIENT", "MAX_INTERIOR_IMPACTS", "SHORT_TRANSIENT", "DETECT_TOL",
           "LOOSE_MAX_IMPACTS", "LOOSE_DETECT_TOL", "MAX_SIMPLE_IMPACTS", "ORACLE_DPS", "closed_form_event",
           "Landing", "Itinerary", "itinerary", "Probe", "probe"]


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
ORACLE_DPS: int = 40
"""Decimal digits of the mpmath solve in :func:`closed_form_event`."""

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
