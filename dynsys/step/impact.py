"""The impact law as an object: what the ball does when it meets the plate.

The plate is infinitely massive, so an impact changes only the ball's velocity
relative to the plate: ``w⁺ = -r w⁻`` with the restitution r of
:class:`dynsys.config.effects.Effects` (r = 0: the paper's completely inelastic
ball).  A ball left with ``w⁺ = 0`` moves with the plate; it leaves at once if
the plate accelerates downward faster than g (inside the take-off window: the
paper's *instantaneous* collision), else it sticks until the next take-off
phase tau_s (Eq. (1)); the edge rule is :func:`dynsys.model.hybrid.departs_immediately`.

Every layer receives the law (engines, maps, itineraries, locators, sweeps,
energy) through this one object, so swapping it changes all of them.  The
default :data:`INELASTIC` is the paper's.  With r > 0 the ball bounces
(``w⁺ > 0``); the chattering sequence that follows, and its end in a stick, is
handled by the chatter rule of :mod:`dynsys.model.chatter`, inside every engine's step.
A subclass may replace the window rule (:meth:`ImpactLaw.departs`); every engine
then consults it (the kernel on its Python form).
"""

from __future__ import annotations

import dataclasses
import math

from dynsys._validate import ParameterError, check_finite
from dynsys.model.hybrid import TWO_PI, WINDOW_EDGE_TOL, Mode, departs_immediately

__all__ = ["ImpactLaw", "INELASTIC", "impact_law_for", "check_same_restitution"]


@dataclasses.dataclass(frozen=True)
class ImpactLaw:
    """Impact with a massive plate: ``w⁺ = -r w⁻``, then depart or stick.

    Parameters
    ----------
    restitution : float, default 0.0
        r in [0, 1) (dimensionless).  0 is the completely inelastic ball.
    """

    restitution: float = 0.0

    def __post_init__(self):
        r = check_finite("restitution", self.restitution)
        if not 0.0 <= r < 1.0:
            raise ParameterError("restitution", self.restitution, "must lie in [0, 1)")
        object.__setattr__(self, "restitution", r)

    @property
    def name(self) -> str:
        return "inelastic" if self.restitution == 0.0 else f"restitution r={self.restitution:g}"

    def rebound(self, w_minus: float) -> float:
        """Relative velocity after the impact, ``w⁺ = -r w⁻`` (g/ω; >= 0 for a landing)."""
        return -self.restitution * w_minus

    def departs(self, phase: float, gamma: float, tau_s: float | None = None) -> bool:
        """Does a ball at rest on the plate (w⁺ = 0) at this phase leave at once?"""
        return departs_immediately(phase, gamma, tau_s)

    def departs_array(self, phase, gamma, tau_s, tau_e):
        """Vectorised :meth:`departs` (numpy arrays; the same edge rule)."""
        import numpy as np

        def wrapped(d):
            d = np.fmod(d, TWO_PI)
            d = np.where(d > math.pi, d - TWO_PI, d)
            return np.where(d <= -math.pi, d + TWO_PI, d)

        near_s = np.abs(wrapped(phase - tau_s)) <= WINDOW_EDGE_TOL
        near_e = np.abs(wrapped(phase - tau_e)) <= WINDOW_EDGE_TOL
        inside = -2.0 * gamma * np.sin(0.5 * (phase - tau_s)) * np.sin(0.5 * (phase - tau_e)) > 0.0
        return near_s | (~near_e & inside)

    def __call__(self, phase: float, gamma: float, tau_s: float) -> Mode:
        """The mode after an impact with w⁺ = 0 (the engines' callback form; this law's :meth:`departs`)."""
        return Mode.DEPART if self.departs(phase, gamma, tau_s) else Mode.STUCK

    @property
    def custom(self) -> bool:
        """Does this law replace the paper's window rule with its own :meth:`departs`?"""
        return type(self).departs is not ImpactLaw.departs


INELASTIC = ImpactLaw()
"""The paper's completely inelastic impact (r = 0)."""


def impact_law_for(law=None) -> ImpactLaw:
    """The :class:`ImpactLaw` for ``law``: None (the paper's), an ImpactLaw, or an Effects record."""
    if law is None:
        return INELASTIC
    if isinstance(law, ImpactLaw):
        return law
    r = getattr(law, "restitution", None)
    if r is not None and not callable(r):
        return INELASTIC if r == 0.0 else ImpactLaw(restitution=r)
    raise ParameterError("impact_law", law, "must be a dynsys.step.impact.ImpactLaw or an Effects record")


def check_same_restitution(impact_law, law: ImpactLaw, effects) -> None:
    """Refuse an ``impact_law`` (as given; ``law`` is its :class:`ImpactLaw`) and ``effects`` that
    name different restitutions, in one line naming both (a caller that takes either)."""
    if impact_law is not None and effects is not None and law.restitution != effects.restitution:
        raise ParameterError("impact_law", impact_law, f"has restitution {law.restitution!r} but effects "
                                                       f"{effects!r} have {effects.restitution!r}")
