"""Locators of the events of the motion from rest along Γ (r = 0 and drag): brentq on event functions.

Units: Γ dimensionless; phases and flight times in rad of plate phase
(tau = ω t); relative velocities in g/ω.  See ``docs/cascade.md``.

Each event of the take-off itinerary (:mod:`dynsys.orbits.itinerary`) is a
smooth scalar function of Γ with a simple zero at the event (a wrapped phase
difference to a window edge, a flight's minimum gap, or λ + 1), so the events
are bracketed on a grid and then solved by ``scipy.optimize.brentq`` to
:data:`ROOT_XTOL`: accurate to rounding, not to the grid
(:func:`locate_transition`, :func:`locate_loss_of_sticking`, ...).  The closed
forms (:mod:`dynsys.orbits.closed_forms`) are the tests' oracles, never inputs.
The continuation (:mod:`dynsys.orbits.continuation`) refines a sticking
branch's ends with :func:`locate_transition`; the cascade
(:mod:`dynsys.orbits.bifurcation`) locates its table with it.  This module
imports neither.
"""

from __future__ import annotations

import dataclasses
import math

from dynsys._validate import ParameterError, check_finite, check_gamma, check_positive_int
from dynsys.model.hybrid import TWO_PI, wrap_phase as _wrap
from dynsys.orbits.closed_forms import band_range, grazing_gamma
from dynsys.orbits.itinerary import Probe, _Maps, _maps, brentq, probe

__all__ = ["KINDS", "ROOT_XTOL", "GRID_STEP", "GRAZING_W_TOL", "JUMP_TOL", "NARROW_TO", "MAX_BISECTIONS",
           "BifurcationPoint", "LocateError", "locate_transition", "model_band_range", "locate_loss_of_sticking",
           "locate_period_doubling", "locate_onset_of_sticking", "locate_grazing"]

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
"""Default Γ step of the bracketing scan in :func:`~dynsys.orbits.bifurcation.cascade`.  Families narrower
than this can be missed; they then lie inside a reported complex region."""

GRID_STEP_MAX: float = GRID_STEP
"""Coarsest scan step validated against the default scan in every band: with 0.01 band 3
loses 2 of its 20 points, with 0.02 band 2 loses one (measured).  A coarser
``grid_step`` is computed but its table says ``status=Status.PARTIAL`` and why."""


GRAZING_W_TOL: float = 1e-6
"""An edge crossing with |relative velocity| below this (g/ω) is a grazing."""

JUMP_TOL: float = 1e-4
"""A change of a flight time (rad) larger than this across a bracket narrower
than :data:`NARROW_TO` is a jump (a landing appeared or disappeared), not motion."""

NARROW_TO: float = 1e-9
"""Width of Γ bracket reached by bisection on the signature before classification."""

MAX_BISECTIONS: int = 60
"""Bound on signature bisections per bracket."""

_RTOL = 8.9e-16  # brentq's smallest allowed relative tolerance (4 eps)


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
