"""An independent bouncing-ball map for the tests (r > 0, flights only, no sticking, no chatter).

Shares no code with :mod:`dynsys`: the flight's gap is written out here, its first
root is bracketed on a dense grid (numpy) and polished with scipy's brentq, and the
step's 2×2 Jacobian is the implicit-function derivative of the landing condition,
derived here by hand:

    gap       h(s) = w⁺ s - s²/2 + Γ (sin φ + s cos φ - sin(φ + s)),   w⁺ = -r w⁻,
    landing   h(s) = 0 (first root s > 0),  φ' = φ + s,  w⁻' = h'(s),
    ∂s/∂φ  = -h_φ/h'(s),   h_φ = Γ (cos φ - s sin φ - cos(φ + s)),
    ∂s/∂w⁻ = r s/h'(s),
    ∂w⁻'/∂φ  = Γ (sin(φ + s) - sin φ) + h''(s) ∂s/∂φ,     h''(s) = -1 + Γ sin(φ + s),
    ∂w⁻'/∂w⁻ = -r + h''(s) ∂s/∂w⁻.

:func:`flip_gamma` is the reference method of the continuation tests: at fixed Γ
the m-step orbit by Newton's method (this map, this Jacobian), and Γ by brentq on
``det(M + I)`` — no continuation, no branch switching, no dynsys.  Units: phase
rad, velocities g/ω.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

TWO_PI = 2.0 * math.pi


def _gap(s, gamma, phi, w_plus):
    return w_plus * s - 0.5 * s * s + gamma * (math.sin(phi) + s * math.cos(phi) - np.sin(phi + s))


def step(gamma, r, phi, w_minus, s_max=None):
    """(φ' absolute, w⁻', J 2×2) of one bounce from an impact at ``phi`` with landing velocity ``w_minus``."""
    w_plus = -r * w_minus
    if s_max is None:
        s_max = 2.0 * (w_plus + 2.0 * gamma) + TWO_PI
    # the first root: a grid fine enough that no flight of the tests dips below and back within a cell
    s = np.linspace(0.0, s_max, 20001)[1:]
    h = _gap(s, gamma, phi, w_plus)
    k = int(np.argmax(h < 0.0))
    if not h[k] < 0.0:
        raise RuntimeError("no landing within s_max")
    a = s[k - 1] if k > 0 else 1e-12
    f = lambda x: float(_gap(x, gamma, phi, w_plus))  # noqa: E731
    sl = brentq(f, a, s[k], xtol=1e-16, rtol=8.9e-16, maxiter=200)
    c1, s1 = math.cos(phi + sl), math.sin(phi + sl)
    w1 = w_plus - sl + gamma * (math.cos(phi) - c1)
    h_phi = gamma * (math.cos(phi) - sl * math.sin(phi) - c1)
    ds_dphi = -h_phi / w1
    ds_dw = r * sl / w1
    hpp = -1.0 + gamma * s1
    J = np.array([[1.0 + ds_dphi, ds_dw],
                  [gamma * (s1 - math.sin(phi)) + hpp * ds_dphi, -r + hpp * ds_dw]])
    return phi + sl, w1, J


def orbit(gamma, r, phi, w_minus, m, iters=30, tol=1e-12):
    """Newton on the m-step map: (φ, w⁻, M) of the periodic orbit (phase mod 2π), or None.

    Converged when the residual is below ``tol`` (rad; g/ω relative above 1 g/ω) and
    stops decreasing: the rounding floor of an m-step composition grows with m.
    """
    x = np.array([phi, w_minus], dtype=float)
    best = None
    for _ in range(iters):
        p, w = x
        M = np.eye(2)
        for _ in range(m):
            p, w, J = step(gamma, r, p, w)
            p %= TWO_PI  # the phase mod 2π: sin and cos of a reduced argument keep full precision
            M = J @ M
        dp = p - x[0]
        dp -= TWO_PI * round(dp / TWO_PI)
        F = np.array([dp, w - x[1]])
        res = max(abs(F[0]), abs(F[1]) / max(1.0, abs(x[1])))
        if best is not None and res >= best[0] and best[0] <= tol:
            return best[1]
        if best is None or res < best[0]:
            best = (res, (x[0] % TWO_PI, x[1], M))
        x = x + np.linalg.solve(M - np.eye(2), -F)
    return best[1] if best is not None and best[0] <= tol else None


def flip_gamma(r, m, bracket, guess):
    """Γ where the m-step orbit near ``guess`` = (φ, w⁻) has a multiplier -1, by brentq inside ``bracket``.

    Raises ValueError if det(M + I) does not change sign over the bracket (the flip is not there).
    """
    state = {"x": tuple(guess)}

    def g(gamma):
        o = orbit(gamma, r, state["x"][0], state["x"][1], m)
        if o is None:
            raise RuntimeError(f"reference Newton failed at Γ = {gamma!r}")
        state["x"] = (o[0], o[1])
        M = o[2]
        return 1.0 + np.trace(M) + np.linalg.det(M)

    return brentq(g, bracket[0], bracket[1], xtol=1e-15, rtol=8.9e-16, maxiter=100)
