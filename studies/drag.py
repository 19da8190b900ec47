"""What air drag does to the paper's ball: the period-doubling of the period-1 orbit and the wells of P.

Usage::

    python studies/drag.py [--json docs/figures/drag.json] [--quick]

Everything here runs on the heyoka engine (there is no closed form with drag;
the variational ``map_step`` gives the derivative Newton needs).

Drag coefficients (printed, and derived in docs/drag.md)
---------------------------------------------------------
The paper's grain (dynsys.config.params.PAPER_GRAINS): m = 9e-8 kg.  The paper
gives no size; a soda-lime glass bead (ρ_s = 2500 kg/m³) of that mass has radius
a = (3m / 4πρ_s)^(1/3).  Air at 20 °C: μ = 1.81e-5 Pa s, ρ_air = 1.204 kg/m³.

* Stokes (linear) drag on a sphere: F = 6πμ a v, so b = 6πμa/m (1/s);
* Newton (quadratic) drag: F = ½ ρ_air C_d π a² v², C_d = 0.47, so
  k = ρ_air C_d π a² / (2m) (1/m).

The ball's Reynolds number Re = ρ_air |v| 2a / μ is O(1-10) here, between the
two regimes, so both laws are shown; the true drag lies between them.

Measurements
------------
1. The flip (period doubling) of the period-1 orbit (one flight of 2π per
   cycle, instantaneous collisions): in vacuum at Γ = sqrt(π² + 4) (closed form,
   d φ'/dφ = 1 - sqrt(Γ² - π²) = -1).  With drag: the orbit by Newton on the
   heyoka map step, the flip by the secant method on dφ'/dφ + 1 = 0.  Shift
   versus coefficient (0, paper, 10×, 100×).
2. The wells of the mean power input P (Fig. 3(a)): P(Γ) from long heyoka
   runs (run_mean_power), the Γ of its minimum near 4.6 (band-1 well), in
   vacuum and with the paper-grain drag.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

from dynsys.engines.heyoka import HeyokaEngine
from dynsys.config.effects import Drag, Effects
from dynsys.config.params import PAPER_FREQUENCY_HZ, PAPER_GRAINS, STANDARD_GRAVITY
from dynsys.model.hybrid import TWO_PI
from dynsys.physics.energy import run_mean_power

RHO_GLASS = 2500.0  # kg/m³, soda-lime glass (assumed: the paper gives the mass, not the material)
MU_AIR = 1.81e-5  # Pa s, air at 20 °C
RHO_AIR = 1.204  # kg/m³, air at 20 °C, 1 atm
CD_SPHERE = 0.47  # Newton-regime drag coefficient of a sphere


def grain_drag(m: float = PAPER_GRAINS.m):
    """(radius m, Stokes b 1/s, quadratic k 1/m) for a glass sphere of mass m (kg)."""
    a = (3.0 * m / (4.0 * math.pi * RHO_GLASS)) ** (1.0 / 3.0)
    b = 6.0 * math.pi * MU_AIR * a / m
    k = RHO_AIR * CD_SPHERE * math.pi * a * a / (2.0 * m)
    return a, b, k


def _wrap(d):
    return (d + math.pi) % TWO_PI - math.pi


def period1_orbit(eng, gamma, phi0, tol=1e-14, max_iter=50):
    """Fixed point of the impact map with one cycle per flight, by Newton (heyoka derivative).

    Returns (phase, derivative) or None if Newton did not converge (bounded)."""
    phi = phi0
    for _ in range(max_iter):
        m = eng.map_step(phi, gamma)
        if not m.ok or m.stuck:
            return None
        g = _wrap(m.phase + TWO_PI * (m.cycles - 1) - phi)  # φ' - φ on the one-cycle branch
        step = g / (m.derivative - 1.0)
        phi -= step
        if abs(step) < tol:
            m = eng.map_step(phi, gamma)
            return phi, m.derivative
    return None


def flip_gamma(eng, g_start=3.6, dg=0.02, tol=1e-12, max_scan=200, max_iter=60):
    """Γ where the period-1 orbit's multiplier crosses -1.

    Scans Γ upward from ``g_start`` in steps ``dg`` (at most ``max_scan``),
    continuing the orbit (each Newton starts from the previous phase), until
    the multiplier + 1 changes sign; then regula falsi (Illinois) on the
    bracket.  Every loop is bounded; RuntimeError if no crossing is found.
    """
    state = {"phi": math.acos(math.pi / g_start)}

    def f(g):
        orb = period1_orbit(eng, g, state["phi"])
        if orb is None:
            orb = period1_orbit(eng, g, math.acos(min(1.0, math.pi / g)))
        if orb is None:
            raise RuntimeError(f"period-1 orbit not found at Γ={g}")
        state["phi"] = orb[0]
        return orb[1] + 1.0

    a = g_start
    fa = f(a)
    if fa <= 0.0:
        raise RuntimeError(f"already past the flip at Γ={a}")
    for _ in range(max_scan):
        b = a + dg
        fb = f(b)
        if fb <= 0.0:
            break
        a, fa = b, fb
    else:
        raise RuntimeError("no flip found in the scan")
    for _ in range(max_iter):  # regula falsi with the Illinois modification
        c = b - fb * (b - a) / (fb - fa)
        fc = f(c)
        if abs(fc) < 1e-15 or abs(b - a) < tol:
            return c
        if fc * fb < 0:
            a, fa = b, fb
        else:
            fa *= 0.5
        b, fb = c, fc
    return b


def power_curve(eng, gammas, n_impacts, transient):
    out = []
    for g in gammas:
        res = eng.run(g, n_impacts=n_impacts, transient=transient)
        if not res.ok or len(res.impacts) < 2:
            out.append(math.nan)
            continue
        out.append(run_mean_power(res.impacts, gamma=g).power_W)
    return np.array(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None)
    ap.add_argument("--quick", action="store_true", help="coarser Γ grid for P (smoke run)")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    f = PAPER_FREQUENCY_HZ
    omega = TWO_PI * f
    a, b, k = grain_drag()
    beta = b / omega
    kappa = k * STANDARD_GRAVITY / omega**2
    v_scale = STANDARD_GRAVITY / omega
    re = RHO_AIR * (4.0 * v_scale) * 2 * a / MU_AIR
    print(f"paper grain m = {PAPER_GRAINS.m:g} kg, glass radius a = {a * 1e3:.4f} mm, f = {f:g} Hz")
    print(f"Stokes b = {b:.4f} 1/s  -> β = b/ω = {beta:.3e};  quadratic k = {k:.4f} 1/m -> κ = k g/ω² = {kappa:.3e}")
    print(f"Reynolds number at |v| = 4 g/ω = {4 * v_scale:.3f} m/s: Re = {re:.1f}")

    out = {"grain": {"m_kg": PAPER_GRAINS.m, "radius_m": a, "rho_glass": RHO_GLASS, "mu_air": MU_AIR,
                     "rho_air": RHO_AIR, "cd": CD_SPHERE, "reynolds_at_4v": re},
           "linear_b_per_s": b, "beta": beta, "quadratic_k_per_m": k, "kappa": kappa, "flip": [], "wells": {}}

    g_flip0 = math.sqrt(math.pi**2 + 4.0)
    eng0 = HeyokaEngine()
    gf = flip_gamma(eng0)
    print(f"\nflip of the period-1 orbit, vacuum: heyoka {gf:.12f}, closed form sqrt(π²+4) = {g_flip0:.12f}, "
          f"|Δ| = {abs(gf - g_flip0):.1e}")
    out["flip"].append({"law": None, "scale": 0, "gamma": gf, "closed_form": g_flip0})
    for law, si in (("linear", b), ("quadratic", k)):
        for scale in (1.0, 10.0, 100.0):
            eng = HeyokaEngine(effects=Effects(drag=Drag(law=law, coefficient=si * scale)))
            try:
                g = flip_gamma(eng)
            except RuntimeError as exc:
                print(f"  {law:9s} drag × {scale:5g}: {exc}")
                out["flip"].append({"law": law, "scale": scale, "coefficient_si": si * scale, "error": str(exc)})
                continue
            print(f"  {law:9s} drag × {scale:5g} (coef {si * scale:.4g} SI, {eng.drag_coefficient:.3e} dimensionless):"
                  f" Γ_flip = {g:.9f}, shift {g - gf:+.3e} ({(g - gf) / eng.drag_coefficient:+.3f} per unit coefficient)")
            out["flip"].append({"law": law, "scale": scale, "coefficient_si": si * scale,
                                "coefficient": eng.drag_coefficient, "gamma": g, "shift": g - gf})

    # the band-1 well of P (relative velocity -> 0 near Γ = 4.6)
    step = 0.01 if args.quick else 0.0025
    gammas = np.arange(4.40, 4.80 + 1e-9, step)
    n, tr = (200, 200) if args.quick else (400, 400)
    curves = {"vacuum": power_curve(eng0, gammas, n, tr)}
    for law, si in (("linear", b), ("quadratic", k)):
        curves[law] = power_curve(HeyokaEngine(effects=Effects(drag=Drag(law=law, coefficient=si))), gammas, n, tr)
    print("\nband-1 well of P (mean power input per grain, W):")
    for name, p in curves.items():
        i = int(np.nanargmin(p))
        print(f"  {name:9s}: minimum P = {p[i]:.3e} W at Γ = {gammas[i]:.4f} (grid {step}); "
              f"P(4.40) = {p[0]:.3e} W, P(4.80) = {p[-1]:.3e} W")
        out["wells"][name] = {"gamma_min": float(gammas[i]), "p_min_W": float(p[i]),
                              "gammas": gammas.tolist(), "P_W": [float(x) for x in p]}
    out["seconds"] = time.perf_counter() - t_start
    out["load_average"] = os.getloadavg()[0]
    print(f"\n{out['seconds']:.1f} s (load average {out['load_average']:.2f})")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return out


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
