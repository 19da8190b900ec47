"""The orbit search from one start or from many: :func:`find_orbit` (``dynsys.find_orbit``).

One start: the engine's run and periodic-orbit detection of
:func:`dynsys.orbits.returnmap.find_orbit` (the attractor *of that start*).  Several
``starts``: the attractor census (:func:`dynsys.orbits.attractors.attractors`), and the
answer is honest about which attractor holds the largest basin:

* when a periodic orbit holds the largest basin among the starts, it is returned
  (its own status, ``CONVERGED`` or ``MARGINAL``), with the census in ``.census``, the
  others named in the message and ``.largest_basin`` naming it;
* when a chaotic (or other non-periodic) attractor holds it, no orbit is returned as
  "the" answer: the record's status is ``NOT_PERIODIC`` (not a failure of the search: the
  answer is not a periodic orbit), ``.largest_basin`` names that
  attractor (kind, signature, fraction) and the message names the periodic attractor
  with the largest basin, which stays at ``.census.periodic()[0].orbit``.

This module sits above both the return map and the census (it imports both; neither
imports it), so :mod:`dynsys.orbits.returnmap`, :mod:`~dynsys.orbits.attractors`,
:mod:`~dynsys.orbits.classification` and :mod:`~dynsys.orbits.lyapunov` form no import
circle.  Units: phases rad, velocities g/ω.
"""

from __future__ import annotations

import dataclasses

from dynsys._validate import ParameterError
from dynsys.model.records import Status
from dynsys.orbits import returnmap as _rm
from dynsys.orbits.returnmap import ORBIT_TOL, TRANSIENT, PeriodicOrbit

__all__ = ["find_orbit", "orbit_from_census", "classify_gamma"]


def find_orbit(gamma: float, *, max_period: int | None = None, transient: int = TRANSIENT, tol: float = ORBIT_TOL,
               start=None, engine=None, impact_law=None, period_limit: int | None = None, effects=None, starts=None,
               max_seconds=None) -> PeriodicOrbit:
    """The attracting periodic orbit from ``start`` — or, with ``starts``, the census's answer (module docstring).

    Parameters
    ----------
    gamma : float
        Γ > 1.
    max_period, transient, tol, start, engine, impact_law, period_limit, effects, max_seconds
        As :func:`dynsys.orbits.returnmap.find_orbit` (one start).
    starts : optional
        Several starts instead of one: an int n (an n × n grid of take-off phase ×
        velocity), ``(n, m)``, a :class:`dynsys.Starts`, or a sequence of
        :class:`dynsys.Start`.  Then only ``gamma``, ``effects`` and ``max_seconds`` may be
        given (the census chooses its runs and tolerances, on the kernel).

    Returns
    -------
    PeriodicOrbit
        With ``starts``: ``.census`` (every attractor and its basin fraction) and
        ``.largest_basin``; the orbit only when it holds the largest basin.
    """
    if starts is None:
        return _rm.find_orbit(gamma, max_period=max_period, transient=transient, tol=tol, start=start, engine=engine,
                              impact_law=impact_law, period_limit=period_limit, effects=effects,
                              max_seconds=max_seconds)
    if (start, engine, impact_law, max_period, period_limit) != (None,) * 5 or (transient, tol) != (TRANSIENT,
                                                                                                 ORBIT_TOL):
        raise ParameterError("starts", starts, "give starts with gamma and effects alone: the census chooses "
                                               "its own runs and tolerances, on the kernel")
    return orbit_from_census(gamma, starts, effects=effects, max_seconds=max_seconds)


def _named(a) -> dict:
    return {"label": int(a.label), "kind": a.kind, "signature": a.signature, "fraction": float(a.fraction),
            "count": int(a.count)}


def orbit_from_census(gamma: float, starts, *, effects=None, max_seconds=None) -> PeriodicOrbit:
    """What :func:`find_orbit` returns with ``starts=``: the periodic orbit when it holds the largest
    basin, else a ``NOT_CONVERGED`` record naming the attractor that does (module docstring)."""
    from dynsys.orbits.attractors import attractors

    census = attractors(gamma, effects=effects, starts=starts, max_seconds=max_seconds)
    others = "; ".join(f"{a.signature} ({a.fraction:.1%})" for a in census.attractors)
    note = (f"{len(census.attractors)} attractor(s) from {census.n_starts} starts: {others}; unresolved "
            f"{census.unresolved_fraction:.1%} (the census is in .census)")
    mp = _rm.mapper(None, None, census.effects)
    if not census.attractors:
        bad = Status.TIME_LIMIT if census.status == Status.TIME_LIMIT else Status.NOT_CONVERGED
        orb = _rm._failed(mp, census.gamma, bad, f"no start reached an attractor: {note}")
        return dataclasses.replace(orb, census=census)
    top = census.attractors[0]  # by decreasing basin (ties: discovery order)
    per = census.periodic()
    if top.orbit is None:
        best = (f"the periodic attractor with the largest basin is {per[0].signature} ({per[0].fraction:.1%}), "
                f"at .census.periodic()[0].orbit" if per else "no start reached a periodic orbit")
        bad = Status.TIME_LIMIT if census.status == Status.TIME_LIMIT else Status.NOT_PERIODIC
        orb = _rm._failed(mp, census.gamma, bad,
                          f"the largest basin among the starts is the {top.kind} attractor's ({top.fraction:.1%}), "
                          f"not a periodic orbit's: {best}; {note}")
        return dataclasses.replace(orb, census=census, largest_basin=_named(top))
    o = top.orbit
    msg = (f"the attractor with the largest basin ({top.fraction:.1%} of the starts; representative start phase "
           f"{top.representative.phase:g} rad) among {note}; {o.message}")
    return dataclasses.replace(o, message=msg, census=census, largest_basin=_named(top))


def classify_gamma(gamma: float, **kw):
    """``classify(find_orbit(gamma, **kw))``: keyword arguments go to :func:`find_orbit`."""
    from dynsys.orbits.classification import classify

    return classify(find_orbit(gamma, **kw))
