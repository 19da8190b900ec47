"""Basin stability: the share of perturbed states of an attractor that come back to it.

Basin stability (Menck, Heitzig, Marwan & Kurths, Nature Physics 9, 89, 2013; Attractors.jl's
``basins_fractions`` of a perturbed ensemble) asks how large a kick an attractor survives.
:func:`basin_stability` draws ``n`` points of the attractor in the take-off plane of a basin
image (phase rad × take-off relative velocity g/ω: :meth:`Attractor.takeoff_points`), moves
each by a uniform perturbation in the square ``[-size, size]²`` (a take-off velocity that
would fall below 0 is drawn again, up to 20 times, then refused), runs them on the census core
and labels them with the census's attractors (:func:`dynsys.orbits.attractors.label_starts`).
The share that returns is the basin stability at that size, with its 95 % Wilson interval;
where the others went is listed too.
"""

from __future__ import annotations

import math

import numpy as np

from dynsys._validate import ParameterError, check_finite, check_nonnegative_int, check_positive_int

__all__ = ["basin_stability", "wilson_interval"]


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a binomial share k/n (95 % for z = 1.96)."""
    if n <= 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def basin_stability(census, attractor, size: float, *, n: int = 1000, seed: int = 0, n_steps: int | None = None,
                    workers: int | None = None) -> dict:
    """The share of ``n`` perturbed points of ``attractor`` that return to it (module docstring).

    Parameters
    ----------
    census : AttractorCensus
        Whose attractors label the perturbed starts (Γ, effects and the bound on steps are its own).
    attractor : int or str
        Its label, or its signature.
    size : float
        Half-width of the square of perturbations (rad in phase, g/ω in take-off velocity), > 0.
    n : int, default 1000
    seed : int, default 0
        Of ``numpy.random.default_rng``.

    Returns
    -------
    dict
        ``basin_stability``, ``interval`` (95 % Wilson), ``n``, ``size``, ``attractor``
        (label, signature), ``to`` (signature -> share of the perturbed starts, ``unresolved``
        included), ``seed``.
    """
    from dynsys.orbits.attractors import UNRESOLVED, label_starts
    from dynsys.orbits.starts import Starts

    a = _pick(census, attractor)
    size = check_finite("size", size)
    if not size > 0:
        raise ParameterError("size", size, "must be > 0 (rad, g/ω)")
    n = check_positive_int("n", n)
    seed = check_nonnegative_int("seed", seed)
    pts = a.takeoff_points(census.gamma, census.effects.restitution)
    if pts.shape[1] == 0:
        raise ParameterError("attractor", attractor, "has no points to perturb")
    rng = np.random.default_rng(seed)
    base = pts[:, rng.integers(0, pts.shape[1], n)]
    ph = base[0] + rng.uniform(-size, size, n)
    v = base[1] + rng.uniform(-size, size, n)
    for _ in range(20):  # bounded redraws of take-off velocities below 0
        bad = v < 0
        if not bad.any():
            break
        v[bad] = base[1, bad] + rng.uniform(-size, size, int(bad.sum()))
    if (v < 0).any():
        raise ParameterError("size", size, f"leaves {int((v < 0).sum())} of {n} take-off velocities below 0 after "
                                           "20 draws (the attractor sits at rest; use a smaller size)")
    starts = Starts.given(list(zip(np.mod(ph, 2 * math.pi).tolist(), v.tolist())))
    labels, atts, reasons = label_starts(census, starts, n_steps=n_steps, workers=workers)
    k = int(np.count_nonzero(labels == a.label))
    to = {}
    for b in atts:
        if b.count:
            to[b.signature] = to.get(b.signature, 0.0) + b.count / n
    unres = int(np.count_nonzero(labels == UNRESOLVED))
    if unres:
        to["unresolved"] = unres / n
    return {"basin_stability": k / n, "interval": wilson_interval(k, n), "n": n, "size": size, "seed": seed,
            "attractor": {"label": a.label, "signature": a.signature, "kind": a.kind}, "to": to,
            "unresolved_reasons": dict(reasons), "gamma": census.gamma, "restitution": census.effects.restitution,
            "units": {"size": "rad (phase) and g/ω (take-off velocity)"}}


def _pick(census, attractor):
    if isinstance(attractor, str):
        got = [a for a in census.attractors if a.signature == attractor]
        if len(got) != 1:
            raise ParameterError("attractor", attractor, f"must name one attractor of the census "
                                                         f"({[a.signature for a in census.attractors]})")
        return got[0]
    return census.attractor(int(attractor))
