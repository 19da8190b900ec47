"""The OLD pure-Python step (before issue 9), frozen for the benchmark's baseline only.

A verbatim copy of ``dynsys/model/flight.py``'s landing solve (brentq per piece,
breakpoints per plate cycle) and ``returnmap._map_closed_form`` as they were at
commit d4e84b0, so ``bench_step.py`` can time the old step, the kernel and heyoka
in one process.  Not part of the package; nothing imports it but the benchmark.
"""

import dataclasses
import math

from scipy.optimize import brentq

from dynsys.model.hybrid import TWO_PI, WINDOW_EDGE_TOL, excess_acceleration

__all__ = ["s_minus_sin", "one_minus_cos_minus_half_sq", "Flight", "Landing", "find_landing"]

_SERIES_LIMIT = 1.5
_TINY_W = 1e-100  # g/ω; below it a flight from contact is solved to leading order
# (-1)^(k+1) / (2k+1)!, k = 1..13, for s - sin s
_S_COEFFS = tuple((-1.0) ** (k + 1) / math.factorial(2 * k + 1) for k in range(1, 14))


def s_minus_sin(s: float) -> float:
    """``s - sin s`` without cancellation for small s (dimensionless)."""
    if abs(s) >= _SERIES_LIMIT:
        return s - math.sin(s)
    x2 = s * s
    acc = 0.0
    for c in reversed(_S_COEFFS):
        acc = acc * x2 + c
    return acc * x2 * s


def one_minus_cos_minus_half_sq(s: float) -> float:
    """``1 - cos s - s²/2`` without cancellation, via ``-2 S(s/2)(s/2 + sin(s/2))``."""
    half = 0.5 * s
    return -2.0 * s_minus_sin(half) * (half + math.sin(half))


@dataclasses.dataclass(frozen=True, slots=True)
class Flight:
    """A free flight starting at phase ``tau0`` (rad).

    Attributes
    ----------
    gamma : float
        Γ (dimensionless).
    tau0 : float
        Departure phase, rad.  Keep it reduced (|tau0| < a few 2π) for accuracy.
    h0 : float
        Gap at departure, g/ω² (>= 0).
    w0 : float
        Relative velocity ball - plate at departure, g/ω.
    """

    gamma: float
    tau0: float
    h0: float = 0.0
    w0: float = 0.0

    def gap(self, s: float) -> float:
        """Gap h(s), g/ω² (dimensionless Eq. (3)/(10), left minus right side)."""
        g, t0 = self.gamma, self.tau0
        a0 = excess_acceleration(t0, g)
        return (
            self.h0
            + self.w0 * s
            + 0.5 * a0 * s * s
            + g * math.sin(t0) * one_minus_cos_minus_half_sq(s)
            + g * math.cos(t0) * s_minus_sin(s)
        )

    def gap_rate(self, s: float) -> float:
        """Relative velocity h'(s) = V(s) - u(s), g/ω (Eq. (4)/(11) minus plate velocity)."""
        g, t0 = self.gamma, self.tau0
        a0 = excess_acceleration(t0, g)
        half = 0.5 * s
        return (
            self.w0
            + a0 * s
            - g * math.sin(t0) * s_minus_sin(s)
            + g * math.cos(t0) * 2.0 * math.sin(half) ** 2
        )

    def gap_accel(self, s: float) -> float:
        """h''(s) = Γ sin(tau0 + s) - 1, units g."""
        return excess_acceleration(self.tau0 + s, self.gamma)

    def ball_velocity(self, s: float) -> float:
        """Absolute ball velocity V(s) = V0 - s, g/ω (Eq. (4)/(11))."""
        return self.gamma * math.cos(self.tau0) + self.w0 - s

    def ball_position(self, s: float) -> float:
        """Absolute ball height, g/ω² (left side of Eq. (3)/(10))."""
        g, t0 = self.gamma, self.tau0
        return g * math.sin(t0) + self.h0 + (g * math.cos(t0) + self.w0) * s - 0.5 * s * s

    def max_duration(self) -> float:
        """Bound on the flight time (rad): the parabola reaches -Γ (plate's lowest point)."""
        g, t0 = self.gamma, self.tau0
        y0 = g * math.sin(t0) + self.h0
        v0 = g * math.cos(t0) + self.w0
        smax = v0 + math.sqrt(v0 * v0 + 2.0 * (y0 + g))
        return smax * (1.0 + 1e-12) + 1e-9


@dataclasses.dataclass(frozen=True, slots=True)
class Landing:
    """Result of :func:`find_landing`.

    Attributes
    ----------
    ok : bool
        False only if no sign change was found (cannot happen for a valid
        flight; reported rather than hidden).
    duration : float
        Flight time s (rad); the impact phase is ``tau0 + duration``.
    relative_velocity : float
        h'(s) at landing, g/ω (<= 0).
    grazing : bool
        The landing is at a local minimum of the gap (tangential contact).
    message : str
    """

    ok: bool
    duration: float
    relative_velocity: float
    grazing: bool
    message: str = ""


def _breakpoints(fl: Flight, smax: float, tau_s: float) -> list[float]:
    """Times in (0, smax) where h'' changes sign: tau0 + s in {tau_s, tau_e} + 2πk."""
    tau_e = math.pi - tau_s
    out = []
    for r in (tau_s, tau_e):
        k = math.floor((fl.tau0 - r) / TWO_PI) + 1
        while True:
            s = (r + k * TWO_PI) - fl.tau0
            if s >= smax:
                break
            # a sign change of h'' at the very start does not split anything
            if s > WINDOW_EDGE_TOL:
                out.append(s)
            k += 1
    out.sort()
    return out


def _root(f, a, b, fa, fb):
    """Root of f in [a, b] given a sign change; Brent, then bisection if Brent stalls.

    Bisection on doubles terminates (at most ~2100 halvings reach adjacent
    doubles), so this always returns; Brent is only the fast path.
    """
    if fa == 0.0:
        return a
    if fb == 0.0:
        return b
    try:
        return brentq(f, a, b, xtol=1e-300, rtol=8.9e-16, maxiter=500)
    except RuntimeError:
        pass
    for _ in range(2200):
        m = 0.5 * (a + b)
        if m <= a or m >= b:
            break
        fm = f(m)
        if fm == 0.0:
            return m
        if (fm < 0.0) == (fa < 0.0):
            a, fa = m, fm
        else:
            b = m
    return b


def find_landing(fl: Flight, tau_s: float | None = None) -> Landing:
    """First downward zero of the gap after departure (the next impact).

    Parameters
    ----------
    fl : Flight
        The flight (departure phase, gap and relative velocity).
    tau_s : float, optional
        Take-off phase; computed from Γ if omitted.

    Returns
    -------
    Landing
        ``duration`` in rad, ``relative_velocity`` in g/ω.
    """
    from dynsys.model.hybrid import takeoff_phase

    if tau_s is None:
        tau_s = takeoff_phase(fl.gamma)
    a0 = excess_acceleration(fl.tau0, fl.gamma, tau_s)
    if fl.h0 == 0.0 and 0.0 < fl.w0 < _TINY_W and a0 < 0.0:
        # from contact with a vanishing upward velocity: w0 s + a0 s²/2 = 0 to
        # relative O(s); the general path would underflow s² (w0 < 1e-160)
        return Landing(True, 2.0 * fl.w0 / -a0, -fl.w0, False, "vanishing upward velocity: leading-order landing")
    smax = fl.max_duration()
    pts = [0.0] + _breakpoints(fl, smax, tau_s) + [smax]
    # split at the roots of h' so that h is monotone on every piece
    pieces = []
    for a, b in zip(pts[:-1], pts[1:]):
        da, db = fl.gap_rate(a), fl.gap_rate(b)
        if da * db < 0.0:
            c = _root(fl.gap_rate, a, b, da, db)
            pieces.append((a, c))
            pieces.append((c, b))
        else:
            pieces.append((a, b))
    ha = fl.gap(0.0)
    if ha <= 0.0:
        # In contact at the start: an impact now only if the gap closes
        # immediately.  h is monotone on the first piece, so its sign at the
        # piece's end decides (covers the double/triple roots at departure).
        w = fl.gap_rate(0.0)
        if w < 0.0 or (w == 0.0 and fl.gap(pieces[0][1]) < 0.0):
            return Landing(True, 0.0, min(w, 0.0), False, "impact at the start time")
        ha = 0.0
    for a, b in pieces:
        hb = fl.gap(b)
        if ha > 0.0 and hb <= 0.0:
            s = _root(fl.gap, a, b, ha, hb)
            # one Newton correction: brentq leaves the bracket end, Newton the nearest double
            d = fl.gap_rate(s)
            if d < 0.0:
                s2 = s - fl.gap(s) / d
                if a < s2 <= b and abs(fl.gap(s2)) < abs(fl.gap(s)):
                    s = s2
            d = fl.gap_rate(s)
            grazing = d >= 0.0 or (hb == 0.0 and abs(d) < 1e-14)
            return Landing(True, s, min(d, 0.0), grazing, "")
        ha = hb
    return Landing(False, smax, 0.0, False, "no landing found before the parabola passed -Γ")


def old_map(phase, gamma, tau_s):
    """returnmap._map_closed_form as of d4e84b0: (next phase, cycles, w⁻, stuck)."""
    from dynsys.model.hybrid import departs_immediately, next_takeoff_split, reduce_phase

    k0 = 0
    if departs_immediately(phase, gamma, tau_s):
        dep, stuck = phase, False
    else:
        k0, dep = next_takeoff_split(phase, gamma, tau_s)
        stuck = True
    land = find_landing(Flight(gamma, dep), tau_s)
    k1, nxt = reduce_phase(dep + land.duration)
    return nxt, k0 + k1, land.relative_velocity, stuck
