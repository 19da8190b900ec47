"""Locating one pattern's nonsmooth event at a given second parameter (Γ free).

The corrector of :func:`dynsys.orbits.event_loci.continue_event_locus` and of
:meth:`dynsys.orbits.loci.Locus.at` for event loci: the pattern's orbit is solved on the
valid side of a predicted event, continued in Γ to its end, and the end located and
verified by :mod:`dynsys.orbits.events`.  Kept apart from both so that the locus result
(:mod:`dynsys.orbits.loci`) and the locus tracer (:mod:`dynsys.orbits.event_loci`) do not
import each other.

Units: Γ and r dimensionless, phases rad, velocities g/ω, the drag coefficient SI.
"""

from __future__ import annotations

import dataclasses
import time

from dynsys.config.effects import Drag
from dynsys.orbits.branch import NONSMOOTH_KINDS

__all__: list[str] = []


def _effects_at(eff, parameter, p):
    if parameter == "restitution":
        return dataclasses.replace(eff, restitution=float(p))
    return dataclasses.replace(eff, drag=Drag(law=eff.drag.law, coefficient=float(p)))


class _Tracer:
    """Locates the event of one pattern at a given second parameter, starting from a nearby point."""

    def __init__(self, kind, pattern, period, effects, engine, parameter, towards, settings):
        self.kind, self.pattern, self.period = kind, pattern, period
        self.effects, self.engine, self.parameter = effects, engine, parameter
        self.towards = towards  # +1: the event lies above the valid side in Γ, -1 below
        self.settings = settings

    def pattern_at(self, p) -> str:
        """The pattern at the second parameter p: at r = 0 a chatter is a stick (its infinitely many hops
        completed at once), so a chattering orbit's locus reaches the paper's plate as the sticking one."""
        return self.pattern.replace("C", "S") if (self.parameter == "restitution" and p == 0.0) else self.pattern

    def orbit(self, x, gamma, p):
        """The pattern's orbit at (Γ, p) by Newton from x, or None."""
        from dynsys.orbits.family import _Family
        from dynsys.orbits.returnmap import ORBIT_TOL, _solve

        pattern = self.pattern_at(p)
        fam = _Family("gamma", gamma, _effects_at(self.effects, self.parameter, p), self.engine, pattern,
                      self.period, len(pattern))
        mp = fam.map_at(gamma)
        if mp is None or not gamma > 1.0:
            return None
        seed = (float(x[0]), float(x[1]))
        for _ in range(3):  # from x, then from its images (a superstable orbit's image is its next impact)
            orb = _solve(mp, gamma, seed, self.period, len(pattern), ORBIT_TOL, keep_pattern=True)
            if orb.converged and orb.pattern == pattern:
                break
            ms = mp.steps(seed[0], seed[1], gamma, len(pattern), jacobians=False)
            if not ms.ok:
                break
            seed = (float(ms.phase[-1]), float(ms.relative_velocity[-1]))
        else:
            orb = None
        if orb is None or not orb.converged or orb.pattern != pattern:
            # a chattering orbit's fate is decided by its hops, which move with the parameters: the state of
            # the last point need not chatter here; the attractor reached from rest or from x then gives it
            from dynsys.model.records import Start
            from dynsys.orbits.returnmap import find_orbit

            eff = _effects_at(self.effects, self.parameter, p)
            spec = self.engine
            eng = spec if isinstance(spec, str) else (spec.with_effects(eff) if hasattr(spec, "with_effects")
                                                      else spec.name)
            for start in (Start(), Start(phase=float(x[0]))):
                o = find_orbit(gamma, effects=eff, start=start, engine=eng)
                if o.converged and o.pattern == pattern and o.period == self.period:
                    orb = o
                    break
            else:
                return None
        if self.parameter != "gamma":
            orb = dataclasses.replace(orb, effects=mp.effects)
        return orb

    def locate(self, x, g_pred, p, back, deadline):
        """The event at p: ``(SpecialPoint, Branch)`` (the branch's end of this kind), else ``(None, reason)``."""
        from dynsys.orbits.continuation import continue_orbit

        for _ in range(8):  # bounded: the start backs off by 4 each time
            g0 = g_pred - self.towards * back
            if not g0 > 1.0 + 1e-9:
                g0 = 1.0 + 1e-9
            orb = self.orbit(x, g0, p)
            if orb is not None:
                break
            back *= 4.0
        else:
            return None, f"no {self.period}T:{self.pattern_at(p)} orbit next to the predicted event at p = {p!r}"
        span = max(16.0 * back, 0.05)
        rng = (g0, g0 + span) if self.towards > 0 else (max(1.0 + 1e-12, g0 - span), g0)
        from dynsys.orbits.events import LIST_CONTINUATIONS

        left = None if deadline is None else max(deadline - time.monotonic(), 1e-3)
        token = LIST_CONTINUATIONS.set(False)  # the event's place only
        try:
            br = continue_orbit(orb, "gamma", rng, direction="up" if self.towards > 0 else "down", nonsmooth="stop",
                                settings=self.settings, max_seconds=left)
        finally:
            LIST_CONTINUATIONS.reset(token)
        ends = [sp for sp in br.special_points if sp.kind != "range-end"]
        if not ends:
            return None, f"the branch at p = {p!r} reached no event ({br.end}: {br.message})"
        sp = ends[-1]
        smooth = [q for q in ends if q.kind in ("fold", "flip", "neimark-sacker", "branch-point")]
        if smooth:
            return None, (f"at p = {p!r} the {self.period}T:{self.pattern} branch meets a {smooth[0].kind} at Γ = "
                          f"{smooth[0].parameter!r} before its {self.kind}")
        same = sp.kind == self.kind or (self.pattern_at(p) != self.pattern and sp.kind in NONSMOOTH_KINDS)
        if not same or sp.kind not in NONSMOOTH_KINDS:
            return None, (f"at p = {p!r} the {self.period}T:{self.pattern} branch ends in a {sp.kind} at Γ = "
                          f"{sp.parameter!r}, not a {self.kind}")
        return sp, br
