"""High-precision reference engine (mpmath) for tests and studies.

An implementation of the completely inelastic bouncing ball that shares no
numerical code with :mod:`dynsys.engines.engine` or :mod:`dynsys.step.flight`: every
quantity is an ``mpmath.mpf`` at :data:`DEFAULT_DPS` (50) significant digits,
the input Γ (a binary double) is taken exactly, and no phase reduction is ever
needed because 50 digits leave ~45 digits of phase at 10⁵ cycles.

Model (dimensionless, see docs/model.md): phase ``tau = ω t`` (rad), lengths
g/ω², velocities g/ω.  In flight after a departure at ``tau0`` with gap ``h0``
and relative velocity ``w0`` the gap is (the paper's Eqs. (3)/(10), left minus
right side)

    h(s) = h0 + w0 s + (Γ sin tau0 - 1) s²/2 + Γ sin tau0 (1 - cos s - s²/2)
           + Γ cos tau0 (s - sin s),

``h''(s) = Γ sin(tau0 + s) - 1`` changes sign only at ``tau_s + 2πk`` and
``tau_e + 2πk`` (``tau_s = asin(1/Γ)``, Eq. (1); ``tau_e = π - tau_s``), so
``h'`` is monotone between those instants and has at most one root there;
the roots of ``h'`` split the flight into pieces on which ``h`` is monotone,
and the landing is the root of ``h`` on the first piece where it goes from
positive to non-positive.  Roots are bracketed by bisection and polished by
Newton's method inside the bracket, to ~``10**-(dps-5)``.

Impact law: the ball takes the plate velocity; it leaves at once if
``Γ sin tau > 1`` or ``tau`` is a take-off instant (exactly, in 50 digits),
else it sticks until the next ``tau_s + 2πk``.  No tolerance at the window
edges: the reference is the exact law.

This is deliberately slow (~ms per impact); use it for a few hundred impacts.
"""

from __future__ import annotations

import dataclasses

import mpmath as mp

__all__ = ["DEFAULT_DPS", "RefImpact", "RefRun", "reference_run", "reference_gap", "wrapped_error"]

DEFAULT_DPS: int = 50
"""Working precision (decimal digits).  30+ digits are required for the
studies; 50 leaves margin for the cancellation in ``s - sin s`` of short
flights (Γ → 1⁺: flights of 5e-6 rad lose ~11 digits)."""

_MAX_PIECES = 100_000
"""Bound on monotone pieces examined in one flight (a flight cannot cross more
than ~2(Γ+1)/π cycles; this bound is never reached for Γ ≤ 10⁴)."""


@dataclasses.dataclass(frozen=True)
class RefImpact:
    """One impact of the reference run.

    Attributes
    ----------
    time : mpmath.mpf
        Absolute impact instant, rad.
    v_rel : mpmath.mpf
        Relative landing velocity V⁻ - u, g/ω (<= 0).
    stuck : bool
        True if the ball sticks after the impact.
    takeoff_time : mpmath.mpf
        Departure that follows (``time`` for an instantaneous collision), rad.
    flight_duration : mpmath.mpf or None
        Flight that ended here, rad.
    """

    time: object
    v_rel: object
    stuck: bool
    takeoff_time: object
    flight_duration: object

    @property
    def phase(self) -> float:
        """Impact phase mod 2π, rounded to a double (rad)."""
        return float(mp.fmod(self.time, 2 * mp.pi))

    @property
    def cycle(self) -> int:
        return int(mp.floor(self.time / (2 * mp.pi)))


@dataclasses.dataclass(frozen=True)
class RefRun:
    """Result of :func:`reference_run`: ``impacts`` (list of RefImpact), ``gamma`` (mpf), ``ok``, ``message``."""

    gamma: object
    impacts: list
    ok: bool
    message: str


def _gap_terms(G, tau0, h0, w0):
    st, ct = mp.sin(tau0), mp.cos(tau0)
    a0 = G * st - 1

    def h(s):
        return h0 + w0 * s + a0 * s * s / 2 + G * st * (1 - mp.cos(s) - s * s / 2) + G * ct * (s - mp.sin(s))

    def dh(s):
        return w0 + a0 * s - G * st * (s - mp.sin(s)) + G * ct * (1 - mp.cos(s))

    def ddh(s):
        return G * mp.sin(tau0 + s) - 1

    return h, dh, ddh


def reference_gap(gamma, tau0, s, h0=0, w0=0, dps: int = DEFAULT_DPS):
    """Gap h(s) (g/ω²) of a flight from ``tau0`` after ``s`` rad, in ``dps`` digits."""
    with mp.workdps(dps):
        h, _, _ = _gap_terms(mp.mpf(gamma), mp.mpf(tau0), mp.mpf(h0), mp.mpf(w0))
        return h(mp.mpf(s))


def _root(f, df, a, b, fa, fb, eps):
    """Root of f in [a, b] with f(a), f(b) of opposite signs (or one zero)."""
    if fa == 0:
        return a
    if fb == 0:
        return b
    # bisection down to ~1e-17 relative: inside that, Newton converges
    # quadratically for a simple root; a (near-)double root keeps bisecting
    for _ in range(400):
        m = (a + b) / 2
        fm = f(m)
        if fm == 0:
            return m
        if (fm < 0) == (fa < 0):
            a, fa = m, fm
        else:
            b, fb = m, fm
        if b - a < mp.mpf("1e-17") * (1 + abs(b)):
            break
    x = (a + b) / 2
    for _ in range(60):
        d = df(x)
        if d == 0:
            break
        x2 = x - f(x) / d
        if not (a <= x2 <= b):
            # Newton left the bracket: fall back to bisection for this step
            m = (a + b) / 2
            fm = f(m)
            if (fm < 0) == (fa < 0):
                a, fa = m, fm
            else:
                b, fb = m, fm
            x2 = (a + b) / 2
        if abs(x2 - x) <= eps * (1 + abs(x2)):
            return x2
        x = x2
        fx = f(x)
        if fx == 0:
            return x
        if (fx < 0) == (fa < 0):
            a, fa = x, fx
        else:
            b, fb = x, fx
        if b - a <= eps * (1 + abs(b)):
            return (a + b) / 2
    return x


def _landing(G, tau_s, tau0, h0, w0, eps):
    """(duration, v_rel) of the flight from tau0, or None if none was found."""
    h, dh, ddh = _gap_terms(G, tau0, h0, w0)
    two_pi = 2 * mp.pi
    tau_e = mp.pi - tau_s
    # bound: the ball's parabola reaches the plate's lowest point -Γ
    y0 = G * mp.sin(tau0) + h0
    v0 = G * mp.cos(tau0) + w0
    smax = (v0 + mp.sqrt(v0 * v0 + 2 * (y0 + G))) * (1 + mp.mpf("1e-20")) + mp.mpf("1e-20")
    pts = [mp.mpf(0)]
    for r in (tau_s, tau_e):
        k = mp.floor((tau0 - r) / two_pi) + 1
        while True:
            s = r + k * two_pi - tau0
            if s >= smax:
                break
            if s > 0:
                pts.append(s)
            k += 1
            if len(pts) > _MAX_PIECES:
                return None
    pts.append(smax)
    pts.sort()
    pieces = []
    for a, b in zip(pts[:-1], pts[1:]):
        da, db = dh(a), dh(b)
        if da * db < 0:
            c = _root(dh, ddh, a, b, da, db, eps)
            pieces += [(a, c), (c, b)]
        else:
            pieces.append((a, b))
    ha = h(pieces[0][0])
    if ha <= 0:
        w = dh(mp.mpf(0))
        if w < 0:
            return mp.mpf(0), w
        ha = mp.mpf(0)
    for a, b in pieces:
        hb = h(b)
        if ha > 0 and hb <= 0:
            s = _root(h, dh, a, b, ha, hb, eps)
            return s, min(dh(s), mp.mpf(0))
        ha = hb
    return None


def reference_run(
    gamma: float,
    n_impacts: int,
    *,
    phase: float = 0.0,
    height: float | None = None,
    velocity: float = 0.0,
    dps: int = DEFAULT_DPS,
) -> RefRun:
    """Run the reference engine for ``n_impacts`` impacts (bounded).

    Parameters
    ----------
    gamma : float
        Γ > 1, taken exactly (the binary double).
    n_impacts : int
        Impacts to compute.
    phase, height, velocity : float
        Initial condition as in :class:`dynsys.Start`: phase (rad), gap (g/ω²,
        None = at rest on the plate), relative velocity (g/ω).
    dps : int, default :data:`DEFAULT_DPS`

    Returns
    -------
    RefRun
    """
    with mp.workdps(dps):
        G = mp.mpf(gamma)
        if not G > 1:
            raise ValueError(f"gamma={gamma!r}: must be > 1")
        eps = mp.mpf(10) ** (-(dps - 5))
        tau_s = mp.asin(1 / G)
        two_pi = 2 * mp.pi
        t = mp.mpf(phase)
        impacts: list[RefImpact] = []

        def departs(tau):
            x = G * mp.sin(tau) - 1
            if x > 0:
                return True
            # exactly on a take-off instant (to working precision): leaves
            return abs(mp.fmod(tau - tau_s, two_pi)) < eps or abs(mp.fmod(tau - tau_s, two_pi) - two_pi) < eps

        def next_takeoff(tau):
            k = mp.ceil((tau - tau_s) / two_pi - eps)
            return tau_s + k * two_pi

        pending = None  # (t_dep, h0, w0) or None when stuck
        last_flight = None
        if height is None or (height == 0 and velocity == 0):
            pending = (t, mp.mpf(0), mp.mpf(0)) if departs(t) else None
        elif height == 0 and velocity < 0:
            st = not departs(t)
            to = next_takeoff(t) if st else t
            impacts.append(RefImpact(t, mp.mpf(velocity), st, to, None))
            pending = None if st else (t, mp.mpf(0), mp.mpf(0))
            t = to
        else:
            pending = (t, mp.mpf(height), mp.mpf(velocity))
        while len(impacts) < n_impacts:
            if pending is None:
                t = next_takeoff(t)
                pending = (t, mp.mpf(0), mp.mpf(0))
            t0, h0, w0 = pending
            land = _landing(G, tau_s, t0, h0, w0, eps)
            if land is None:
                return RefRun(G, impacts, False, f"no landing found after departure at {mp.nstr(t0, 20)}")
            s, w = land
            t = t0 + s
            last_flight = s
            st = not departs(t)
            to = next_takeoff(t) if st else t
            impacts.append(RefImpact(t, w, st, to, last_flight))
            pending = None if st else (t, mp.mpf(0), mp.mpf(0))
        return RefRun(G, impacts, True, "")


def wrapped_error(cycle: int, phase: float, ref_time) -> float:
    """|(2π·cycle + phase) - ref_time| evaluated in high precision (rad).

    ``cycle`` and ``phase`` are an engine's record (exact integer and a double);
    the difference is formed in mpmath so that it is not limited by ulp(time).
    """
    with mp.workdps(DEFAULT_DPS):
        return float(abs(mp.mpf(int(cycle)) * 2 * mp.pi + mp.mpf(float(phase)) - ref_time))


# -----------------------------------------------------------------------------
# linear drag (tests only): dv/dt = -g - b v, dimensionless v' = -1 - β v
# -----------------------------------------------------------------------------


def ref_linear_drag_window_start(gamma, beta, dps: int = DEFAULT_DPS):
    """Take-off phase with linear drag, in mpmath: the root of Γ sin τ - 1 - β Γ cos τ = 0 in (0, π/2 + atan β).

    Derived here independently of dynsys.model.drag: Γ sin τ - βΓ cos τ =
    Γ sqrt(1+β²) sin(τ - atan β), so τ_s = atan β + asin(1/(Γ sqrt(1+β²))).
    """
    with mp.workdps(dps):
        G, b = mp.mpf(gamma), mp.mpf(beta)
        return mp.atan(b) + mp.asin(1 / (G * mp.sqrt(1 + b * b)))


def ref_linear_drag_gap(gamma, beta, tau0, s, dps: int = DEFAULT_DPS):
    """Gap (g/ω²) a time s after leaving the plate at rest relative to it at phase tau0, with linear drag.

    v(t) = (v0 + 1/β) e^{-βt} - 1/β, y(t) = y0 + (v0 + 1/β)(1 - e^{-βt})/β - t/β with
    y0 = Γ sin tau0, v0 = Γ cos tau0 (the plate's height and velocity at departure).
    """
    with mp.workdps(dps):
        G, b, t0, t = mp.mpf(gamma), mp.mpf(beta), mp.mpf(tau0), mp.mpf(s)
        y0, v0 = G * mp.sin(t0), G * mp.cos(t0)
        y = y0 + (v0 + 1 / b) * (1 - mp.exp(-b * t)) / b - t / b
        return y - G * mp.sin(t0 + t)


# -----------------------------------------------------------------------------
# issue 29: a grain landing on a stuck stack, collision by collision
# -----------------------------------------------------------------------------


def stack_collision_sequence(k: int, e: float, r: float, w_minus: float, *, touched=None, tc: bool = False,
                             max_collisions: int = 10**7):
    """Velocities (relative to the plate, bottom first) after a grain lands at w⁻ < 0 on k grains at rest on
    the plate, all in contact: the explicit collision sequence, one binary collision or plate contact at a
    time, in the column's order (sweeps down from the landing grain to the plate and back up, a contact
    taking part when it approaches by more than 1e-15 |w⁻|).

    Written out independently of ``dynsys.layer.column`` (lists, no arrays): each pair collision of equal
    masses keeps the momentum and leaves the relative velocity times −e (−1 under TC: ``tc`` and either
    grain already touched in the cascade, or ``touched`` at the start), each plate contact reverses the
    bottom grain's velocity times r.  Grains within 1e-12 |w⁻| of rest at the bottom end at rest.
    Returns (velocities, collisions, plate contacts).
    """
    u = [0.0] * k + [w_minus]
    hit = [False] * (k + 1) if touched is None else list(touched)
    tol = 1e-15 * abs(w_minus)
    ncol = nimp = 0

    def pair(i):
        nonlocal ncol
        vi, vj = u[i], u[i + 1]
        if vi - vj <= tol:
            return False
        ee = 1.0 if tc and (hit[i] or hit[i + 1]) else e
        # momentum kept, relative velocity times -ee
        mean = 0.5 * (vi + vj)
        rel_after = -ee * (vi - vj)
        u[i], u[i + 1] = mean + 0.5 * rel_after, mean - 0.5 * rel_after
        hit[i] = hit[i + 1] = True
        ncol += 1
        return True

    while ncol + nimp < max_collisions:
        moved = False
        for i in reversed(range(k)):
            moved |= pair(i)
        if u[0] < -tol:
            u[0] = -r * u[0]
            hit[0] = True
            nimp += 1
            moved = True
        for i in range(k):
            moved |= pair(i)
        if not moved:
            break
    else:
        raise RuntimeError("the collision sequence did not end (inelastic collapse)")
    cut = 1e-12 * abs(w_minus)
    for i in range(k + 1):
        if u[i] > cut:
            break
        u[i] = 0.0
    return u, ncol, nimp
