"""Kernel and heyoka periodic orbits against each other and against the mpmath reference.

Usage::

    python studies/orbit_agreement.py [--n 25] [--lo 1.2] [--hi 11.5] [--out docs/orbit-agreement.md]

For each Γ of a grid, :func:`dynsys.find_orbit` on the ``kernel`` engine and on the
``heyoka`` engine (its map step integrated by heyoka's variational integrator) give
the orbit's impact phases; the table lists their largest difference and, for
orbits with a stick (the period restarts at the take-off phase tau_s, so the
orbit is the run from tau_s), each engine's largest error against the 50-digit
reference of ``tests/_reference.py`` over one period.

It also lists the orbit's *conditioning*: the product of |dφ'/dφ| over the
instantaneous impacts of the period (the factor by which a 1-ulp error of the
first landing grows before the stick resets it).  Double-precision engines can
only agree to about (conditioning) × (a few ulp of the landing time); that is
the bound the table checks.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tests"))

from dynsys import find_orbit  # noqa: E402
from dynsys.orbits.returnmap import orbit_conditioning  # noqa: E402
from dynsys.model.hybrid import TWO_PI, takeoff_phase  # noqa: E402

from _reference import reference_run, wrapped_error  # noqa: E402


def reference_errors(orbit, gamma):
    """Largest |phase - reference| (rad) over the orbit's impacts, for an orbit with a stick."""
    import mpmath as mp

    n = len(orbit.phases)
    ref = reference_run(gamma, n, phase=takeoff_phase(gamma))
    ref_ph = [float(mp.fmod(x.time, 2 * mp.pi)) for x in ref.impacts]
    err = 0.0
    for p in orbit.phases:
        d = min(min(abs(p - r), TWO_PI - abs(p - r)) for r in ref_ph)
        err = max(err, d)
    return err


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=25)
    ap.add_argument("--lo", type=float, default=1.2)
    ap.add_argument("--hi", type=float, default=11.5)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    rows = []
    for g in np.round(np.linspace(a.lo, a.hi, a.n), 4):
        g = float(g)
        k = find_orbit(g)
        h = find_orbit(g, engine="heyoka")
        if k.phases is None or h.phases is None or len(k.phases) != len(h.phases):
            rows.append((g, k.signature, None, None, None, None, k.engine, h.engine))
            continue
        d = float(np.max(np.abs(np.asarray(k.phases) - np.asarray(h.phases))))
        cond = orbit_conditioning(k)
        if "S" in k.pattern:
            ek, eh = reference_errors(k, g), reference_errors(h, g)
        else:
            ek = eh = None
        rows.append((g, k.signature, d, cond, ek, eh, k.engine, h.engine))
        print(f"{g:8.4f} {k.signature:>14s} |Δ| {d:.2e}  conditioning {cond:9.1f}  "
              + (f"kernel-ref {ek:.1e} heyoka-ref {eh:.1e}" if ek is not None else "(no stick: no reference)"),
              flush=True)
    if a.out:
        with open(a.out, "w") as fh:
            fh.write("<!-- written by studies/orbit_agreement.py -->\n")
            fh.write("| Γ | orbit | max \\|φ_kernel − φ_heyoka\\| (rad) | conditioning | kernel − mpmath | heyoka − mpmath |\n")
            fh.write("|---|---|---|---|---|---|\n")
            for g, sig, d, cond, ek, eh, _, _ in rows:
                f = (lambda x: "—" if x is None else f"{x:.1e}")
                fh.write(f"| {g:.4f} | {sig} | {f(d)} | {'—' if cond is None else f'{cond:.0f}'} | {f(ek)} | {f(eh)} |\n")
    return rows


if __name__ == "__main__":
    main()
