"""mpmath reference for the ball with restitution r > 0 (tests only).

Shares no numerical code with the one impact map (:mod:`dynsys.step.kernel`) or
:mod:`dynsys.step.flight`: the landing is the mpmath root finding of the
flight function in :mod:`tests._reference` (bisection + Newton on monotone
pieces, 50 digits), and the impact law ``w⁺ = -r w⁻`` is applied in mpmath.
Units: phase rad, velocities g/ω.
"""

from __future__ import annotations

import mpmath as mp

from tests._reference import DEFAULT_DPS, _landing

__all__ = ["ref_step", "ref_jacobian", "ref_hops_accumulation"]


def ref_step(gamma, r, phase, w_minus, dps: int = DEFAULT_DPS):
    """(absolute next impact phase, next w⁻) after a rebound at ``phase`` (mpf, rad and g/ω)."""
    with mp.workdps(dps):
        G, r, phi, w = mp.mpf(gamma), mp.mpf(r), mp.mpf(phase), mp.mpf(w_minus)
        eps = mp.mpf(10) ** (-(dps - 5))
        land = _landing(G, mp.asin(1 / G), phi, mp.mpf(0), -r * w, eps)
        if land is None:
            raise RuntimeError("reference landing not found")
        s, w1 = land
        return phi + s, w1


def ref_jacobian(gamma, r, phase, w_minus, h="1e-18", dps: int = DEFAULT_DPS):
    """2×2 Jacobian of the reference step by central differences in ``dps`` digits (error O(h²))."""
    with mp.workdps(dps):
        h = mp.mpf(h)
        phi, w = mp.mpf(phase), mp.mpf(w_minus)
        fp = ref_step(gamma, r, phi + h, w, dps)
        fm = ref_step(gamma, r, phi - h, w, dps)
        gp = ref_step(gamma, r, phi, w + h, dps)
        gm = ref_step(gamma, r, phi, w - h, dps)
        return [[(fp[0] - fm[0]) / (2 * h), (gp[0] - gm[0]) / (2 * h)],
                [(fp[1] - fm[1]) / (2 * h), (gp[1] - gm[1]) / (2 * h)]]


def ref_hops_accumulation(gamma, r, phase, w_plus, w_stop="1e-25", max_hops: int = 5000, dps: int = DEFAULT_DPS):
    """Absolute phase where exact hops from contact (upward w_plus) accumulate, in mpmath.

    Hops are solved exactly until the rebound velocity is below ``w_stop``; the
    remainder (< 2 w_stop/(|a|(1-r)), far below double precision) is added by rule C1.
    """
    with mp.workdps(dps):
        G, r, t, w0 = mp.mpf(gamma), mp.mpf(r), mp.mpf(phase), mp.mpf(w_plus)
        eps = mp.mpf(10) ** (-(dps - 5))
        tau_s = mp.asin(1 / G)
        for _ in range(max_hops):
            if w0 < mp.mpf(w_stop):
                a = G * mp.sin(t) - 1
                return t + 2 * w0 / (-a * (1 - r))
            land = _landing(G, tau_s, t, mp.mpf(0), w0, eps)
            s, w1 = land
            t, w0 = t + s, -r * w1
        raise RuntimeError("hops did not accumulate")


def ref_orbit_multipliers(gamma, r, phase, w_minus, m: int, dps: int = DEFAULT_DPS, iters: int = 8):
    """Newton in mpmath on the m-step reference map from (phase, w⁻); returns (phase, w⁻, eigenvalues).

    The Jacobian is the product of :func:`ref_jacobian` (central differences in
    ``dps`` digits); the periodicity condition is in absolute phase modulo 2π.
    """
    with mp.workdps(dps):
        two_pi = 2 * mp.pi
        x = mp.matrix([mp.mpf(phase), mp.mpf(w_minus)])
        for _ in range(iters):
            J = mp.eye(2)
            p, w = x[0], x[1]
            for _ in range(m):
                Ji = mp.matrix(ref_jacobian(gamma, r, p, w, dps=dps))
                J = Ji * J
                t, w = ref_step(gamma, r, p, w, dps)
                p = t
            dphi = p - x[0]
            dphi -= two_pi * mp.nint(dphi / two_pi)
            F = mp.matrix([dphi, w - x[1]])
            dx = mp.lu_solve(J - mp.eye(2), -F)
            x = x + dx
            if mp.norm(dx) < mp.mpf(10) ** (-(dps - 15)):
                break
        ev = mp.eig(J)[0]
        return x[0], x[1], ev
