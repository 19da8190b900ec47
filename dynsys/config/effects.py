"""Effects: the optional pieces of the hybrid model a run or a scene selects.

The paper's ball (Miao, Sui & Wei 2001) is completely inelastic and flies in
vacuum: ``Effects()`` (restitution 0, no drag) is exactly that model, and it is
the default everywhere.  Each effect is a piece of the hybrid system; engines
build, compile and integrate only the pieces selected (``docs/effects.md``).

Units: the drag coefficient is given in SI (as a user measures it) and made
dimensionless with the drive, like every other quantity (:mod:`dynsys.config.params`):

* linear drag, ``dv/dt = -g - b v`` with ``b`` in 1/s:  ``dv̂/dτ = -1 - β v̂``,
  ``β = b/ω`` (dimensionless);
* quadratic drag, ``dv/dt = -g - k |v| v`` with ``k`` in 1/m:
  ``dv̂/dτ = -1 - κ |v̂| v̂``, ``κ = k g/ω²`` (dimensionless).

The restitution ``r`` is the ball-plate coefficient: ``w⁺ = -r w⁻`` for the
relative velocity at an impact.  It is a different parameter from the grains'
``e`` of the Haff cooling law (Eq. 7), which :class:`dynsys.config.params.Grains` holds.
"""

from __future__ import annotations

import dataclasses
import math

from dynsys._validate import ParameterError, check_choice, check_finite

__all__ = ["DRAG_LAWS", "Drag", "Effects", "PAPER_EFFECTS", "check_effects"]

DRAG_LAWS: tuple[str, ...] = ("linear", "quadratic")
"""Air-drag laws: ``"linear"`` (Stokes, coefficient b in 1/s), ``"quadratic"``
(Newton, coefficient k in 1/m)."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class Drag:
    """Air drag on the ball in flight.

    Parameters
    ----------
    law : {"linear", "quadratic"}
        ``"linear"``: deceleration ``b v`` (b in 1/s).  ``"quadratic"``:
        deceleration ``k |v| v`` (k in 1/m).
    coefficient : float
        b (1/s) or k (1/m), >= 0.  Zero is allowed (the drag-free limit) but an
        :class:`Effects` with a zero coefficient still builds the drag term.
    """

    law: str
    coefficient: float

    def __post_init__(self):
        check_choice("drag.law", self.law, DRAG_LAWS)
        c = check_finite("drag.coefficient", self.coefficient)
        if c < 0.0:
            raise ParameterError("drag.coefficient", self.coefficient, "must be >= 0 (1/s for linear, 1/m for quadratic drag)")
        object.__setattr__(self, "coefficient", c)

    def dimensionless(self, *, frequency_hz: float, g: float) -> float:
        """β = b/ω (linear) or κ = k g/ω² (quadratic), dimensionless."""
        omega = 2.0 * math.pi * frequency_hz
        if self.law == "linear":
            return self.coefficient / omega
        return self.coefficient * g / (omega * omega)


@dataclasses.dataclass(frozen=True, kw_only=True)
class Effects:
    """The effects a model is built from.

    Parameters
    ----------
    restitution : float, default 0.0
        Ball-plate coefficient of restitution r in [0, 1): ``w⁺ = -r w⁻``.
        r = 0 is the paper's completely inelastic ball.
    drag : Drag or None, default None
        Air drag in flight; None is vacuum (the paper).
    """

    restitution: float = 0.0
    drag: Drag | None = None

    def __post_init__(self):
        r = check_finite("restitution", self.restitution)
        if not (0.0 <= r < 1.0):
            raise ParameterError(
                "restitution", self.restitution,
                "must lie in [0, 1): r = 0 is the completely inelastic ball, r >= 1 never settles",
            )
        object.__setattr__(self, "restitution", r)
        if self.drag is not None and not isinstance(self.drag, Drag):
            raise ParameterError("drag", self.drag, "must be a dynsys.Drag or None")

    @property
    def is_paper(self) -> bool:
        """True for the paper's model: r = 0 and no drag."""
        return self.restitution == 0.0 and self.drag is None

    @property
    def selected(self) -> tuple[str, ...]:
        """Names of the effects beyond the paper's model, e.g. ``("restitution", "drag")``."""
        out = []
        if self.restitution > 0.0:
            out.append("restitution")
        if self.drag is not None:
            out.append("drag")
        return tuple(out)

    def to_dict(self) -> dict:
        """``{"restitution": r, "drag": None | {"law", "coefficient"}}``; :meth:`from_dict` is its inverse."""
        return {
            "restitution": self.restitution,
            "drag": None if self.drag is None else {"law": self.drag.law, "coefficient": self.drag.coefficient},
        }

    @classmethod
    def from_dict(cls, d) -> "Effects":
        """The effects back from :meth:`to_dict` (None or ``{}``: the paper's model)."""
        if isinstance(d, cls):
            return d
        d = d or {}
        drag = d.get("drag")
        return cls(restitution=d.get("restitution", 0.0),
                   drag=None if drag is None else (drag if isinstance(drag, Drag) else Drag(**drag)))


PAPER_EFFECTS = Effects()
"""The paper's model: completely inelastic (r = 0), no drag."""


def check_effects(effects, *, argument: str = "effects", default=None):
    """``effects`` if it is an :class:`Effects`, ``default`` for None; else one line naming the argument."""
    if effects is None:
        return default
    if not isinstance(effects, Effects):
        raise ParameterError(argument, effects, "must be a dynsys.Effects")
    return effects
