"""Named limits of the closed-form step (one place; ``docs/limits.md`` explains them).

Every loop of the step is bounded by one of these, and every input the step
cannot answer meaningfully in floating point is refused with a
:class:`~dynsys._validate.ParameterError` naming the limit.
"""

from __future__ import annotations

import math

from dynsys._limits import max_gamma_rounding
from dynsys._validate import ParameterError, check_gamma

__all__ = [
    "KERNEL_MAX_GAMMA",
    "NEWTON_MAX_ITER",
    "BISECT_MAX_ITER",
    "BAND_PIECES_MAX",
    "check_kernel_gamma",
]

KERNEL_MAX_GAMMA: float = max_gamma_rounding()
"""Largest Γ the closed-form step accepts: :func:`dynsys._limits.max_gamma_rounding`
(2⁴² − 1 ≈ 4.4e12), the one bound every engine shares.

A flight from the plate lasts up to ~2(Γ+1) rad and its gap is a sum of terms of
size ~Γ·s ~ 2Γ², so the landing time carries an absolute rounding error of
~ulp(2Γ²)/|w⁻| ~ ulp(Γ) rad; the bound keeps ulp of the longest flight below the
phase resolution :data:`dynsys._limits.PHASE_RESOLUTION` (1e-3 rad).  Beyond
2**53 ≈ 9e15 the landing phase mod 2π would be noise, and Γ² (in the parabola's
fall time) would overflow at ~1.3e154."""

NEWTON_MAX_ITER: int = 60
"""Bound on monotone Newton iterations per convex or concave piece.  Away from
tangency Newton converges in <= 8 iterations; near a double root (grazing) it
halves the error per step, so 60 iterations reach ~1e-18 from an O(1) start.
A piece that has not settled falls back to the guaranteed bracket."""

BISECT_MAX_ITER: int = 2200
"""Bound on bisection steps of the guaranteed-bracket fallback: halving any
bracket of doubles reaches adjacent doubles in at most ~2100 steps."""

BAND_PIECES_MAX: int = 16
"""Bound on convex/concave pieces examined in one of the (at most two) stretches
of a flight where the ball is inside the plate's band [-Γ, Γ].  A stretch is at
most 2π long (the plate sweeps the whole band once per cycle, so a ball inside
it is met within one cycle) and holds at most 4 pieces; the rest is margin."""


def check_kernel_gamma(name: str, gamma) -> float:
    """Γ > 1 and at most :data:`KERNEL_MAX_GAMMA` (else a ParameterError naming why)."""
    g = check_gamma(name, gamma)
    if g > KERNEL_MAX_GAMMA:
        raise ParameterError(
            name, gamma,
            f"must be <= KERNEL_MAX_GAMMA = {KERNEL_MAX_GAMMA:.6g} for the closed-form step: flights last ~2Γ rad and "
            f"the landing phase carries a rounding error ~ulp(Γ) rad ({math.ulp(g):.3g} rad here), so the phase "
            "mod 2π would be meaningless",
        )
    return g
