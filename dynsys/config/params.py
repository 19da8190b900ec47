"""Physical parameters and the SI <-> dimensionless conversions.

Inside dynsys everything is dimensionless: time is the plate phase ``tau = ω t``
(rad), lengths are in units of ``g/ω²`` and velocities in units of ``g/ω``.  In
these units the plate position is ``Γ sin tau``, its velocity ``Γ cos tau`` and
the ball's free-flight acceleration is ``-1``.  SI units appear only at the
edges; this module is the single place that converts between the two.

Defaults are named constants, quoted in the docstrings:

* :data:`STANDARD_GRAVITY` = 9.80665 m/s² (CGPM 1901 standard gravity).  The
  paper does not state its g; see ``docs/model.md`` for the check against its
  −35.035 cm/s at the energy well.
* :data:`PAPER_FREQUENCY_HZ` = 20 Hz, :data:`PAPER_GRAINS` = (e = 0.95,
  λ = 0.001 mm, m = 9×10⁻⁵ g), the parameter set of the paper's Fig. 3.
"""

from __future__ import annotations

import dataclasses
import math
import sys

from dynsys._validate import check_gamma, check_positive, check_restitution

__all__ = [
    "STANDARD_GRAVITY",
    "PAPER_FREQUENCY_HZ",
    "Drive",
    "Grains",
    "PAPER_GRAINS",
    "paper_drive",
    "critical_gamma",
    "SCALE_RANGE",
]

STANDARD_GRAVITY: float = 9.80665
"""Default gravitational acceleration g, m/s² (standard gravity)."""

PAPER_FREQUENCY_HZ: float = 20.0
"""Driving frequency f of the paper's numerical example, Hz."""

SCALE_RANGE: tuple[float, float] = (math.sqrt(sys.float_info.min), math.sqrt(sys.float_info.max))
"""Range (SI) each derived scale of a :class:`Drive` must lie in: ω (rad/s), g/ω (m/s)
and g/ω² (m).  About 1.5e-154 .. 1.3e154: the scale *and
its square* (energies carry (g/ω)², powers ω³) are then normal doubles, so no SI
number of a result overflows to inf or underflows to 0 merely because of the units."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class Drive:
    """The sinusoidal drive of the plate, ``z_p(t) = A sin(2π f t)``.

    Parameters
    ----------
    gamma : float
        Dimensionless acceleration amplitude Γ = 4π²f²A/g (the paper's control
        parameter).  Must be > 1.
    frequency_hz : float, default :data:`PAPER_FREQUENCY_HZ` (20 Hz)
        Driving frequency f, Hz.  Must be > 0.
    g : float, default :data:`STANDARD_GRAVITY` (9.80665 m/s²)
        Gravitational acceleration, m/s².  Must be > 0.

    Notes
    -----
    The amplitude A (m) is derived, never stored: ``A = Γ g / (2π f)²``.
    """

    gamma: float
    frequency_hz: float = PAPER_FREQUENCY_HZ
    g: float = STANDARD_GRAVITY

    def __post_init__(self):
        object.__setattr__(self, "gamma", check_gamma("gamma", self.gamma))
        object.__setattr__(self, "frequency_hz", check_positive("frequency_hz", self.frequency_hz))
        object.__setattr__(self, "g", check_positive("g", self.g))
        self._check_scales()

    def _check_scales(self) -> None:
        """Refuse a frequency (or g) whose derived scales leave :data:`SCALE_RANGE`.

        The error names ``frequency_hz`` (the CLI maps it to ``--frequency``) when ω
        itself, or ω² through g/ω², is out of range at an ordinary g; ``g`` when the
        frequency alone would be fine.
        """
        from dynsys._validate import ParameterError

        lo, hi = SCALE_RANGE
        omega = 2.0 * math.pi * self.frequency_hz
        # (the amplitude A = Γ g/ω² is then finite for every Γ the engines serve:
        # Γ <= 4.4e12, dynsys._limits.max_gamma_rounding; larger Γ are refused there)
        scales = (("ω = 2πf", omega, "rad/s"), ("g/ω", self.g / omega, "m/s"), ("g/ω²", self.g / omega / omega, "m"))
        for name, x, unit in scales:
            if not (lo <= x <= hi):
                f_alone = lo <= omega <= hi and lo <= STANDARD_GRAVITY / omega / omega <= hi
                arg, val = ("g", self.g) if f_alone and name != "ω = 2πf" else ("frequency_hz", self.frequency_hz)
                raise ParameterError(
                    arg, val,
                    f"out of range: the derived scale {name} = {x:.3g} {unit} (f = {self.frequency_hz:g} Hz, "
                    f"g = {self.g:g} m/s², Γ = {self.gamma:g}) must lie in [{lo:.2g}, {hi:.2g}] so that SI "
                    f"results stay finite (dynsys.config.params.SCALE_RANGE)")

    # -- derived scales -------------------------------------------------------
    @property
    def omega(self) -> float:
        """Angular frequency ω = 2π f, rad/s."""
        return 2.0 * math.pi * self.frequency_hz

    @property
    def period_s(self) -> float:
        """Plate period T = 1/f, s."""
        return 1.0 / self.frequency_hz

    @property
    def amplitude_m(self) -> float:
        """Driving amplitude A = Γ g/ω², m."""
        return self.gamma * self.length_scale_m

    @property
    def length_scale_m(self) -> float:
        """Unit of dimensionless length, g/ω², m."""
        return self.g / self.omega / self.omega  # (ω² may overflow where g/ω/ω does not)

    @property
    def velocity_scale_m_s(self) -> float:
        """Unit of dimensionless velocity, g/ω, m/s."""
        return self.g / self.omega

    @property
    def time_scale_s(self) -> float:
        """Unit of dimensionless time (one radian of phase), 1/ω, s."""
        return 1.0 / self.omega

    # -- conversions ----------------------------------------------------------
    def velocity_to_si(self, v):
        """Dimensionless velocity (g/ω) -> m/s."""
        return v * self.velocity_scale_m_s

    def velocity_from_si(self, v_m_s):
        """m/s -> dimensionless velocity (g/ω)."""
        return v_m_s / self.velocity_scale_m_s

    def length_to_si(self, x):
        """Dimensionless length (g/ω²) -> m."""
        return x * self.length_scale_m

    def length_from_si(self, x_m):
        """m -> dimensionless length (g/ω²)."""
        return x_m / self.length_scale_m

    def time_to_si(self, tau):
        """Phase (rad) -> time, s."""
        return tau * self.time_scale_s

    def time_from_si(self, t_s):
        """Time (s) -> phase (rad)."""
        return t_s * self.omega

    def replace(self, **changes) -> "Drive":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """SI parameters and derived amplitude, for JSON output."""
        return {
            "gamma": self.gamma,
            "frequency_hz": self.frequency_hz,
            "g_m_s2": self.g,
            "amplitude_m": self.amplitude_m,
        }

    @classmethod
    def from_dict(cls, d: dict) -> "Drive":
        """The drive back from :meth:`to_dict` (the derived ``amplitude_m`` is not read)."""
        if isinstance(d, cls):
            return d
        return cls(gamma=d["gamma"], frequency_hz=d["frequency_hz"], g=d["g_m_s2"] if "g_m_s2" in d else d["g"])


@dataclasses.dataclass(frozen=True, kw_only=True)
class Grains:
    """The grains that make up the "sphere" (the granular layer).

    Parameters
    ----------
    e : float
        Coefficient of restitution between grains, in [0, 1).
    lam : float
        Mean grain separation λ, m (Eq. 7).  Must be > 0.
    m : float
        Mass of one grain, kg.  Must be > 0.
    """

    e: float
    lam: float
    m: float

    def __post_init__(self):
        object.__setattr__(self, "e", check_restitution("e", self.e))
        object.__setattr__(self, "lam", check_positive("lam", self.lam))
        object.__setattr__(self, "m", check_positive("m", self.m))

    def replace(self, **changes) -> "Grains":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """SI parameters, for JSON output."""
        return {"e": self.e, "lambda_m": self.lam, "m_kg": self.m}

    @classmethod
    def from_dict(cls, d: dict) -> "Grains":
        """The grains back from :meth:`to_dict`."""
        if isinstance(d, cls):
            return d
        return cls(e=d["e"], lam=d["lambda_m"] if "lambda_m" in d else d["lam"], m=d["m_kg"] if "m_kg" in d else d["m"])


PAPER_GRAINS = Grains(e=0.95, lam=1.0e-6, m=9.0e-8)
"""The paper's grains: e = 0.95, λ = 0.001 mm = 1e-6 m, m = 9×10⁻⁵ g = 9e-8 kg."""


def paper_drive(gamma: float) -> Drive:
    """The paper's drive (f = 20 Hz, g = :data:`STANDARD_GRAVITY`) at a given Γ."""
    return Drive(gamma=gamma, frequency_hz=PAPER_FREQUENCY_HZ, g=STANDARD_GRAVITY)


def critical_gamma(n: int) -> float:
    """The paper's n-th critical acceleration Γ_cn = [(nπ)² + 1]^{1/2}.

    At Γ_cn a ball that takes off at the take-off phase flies exactly n plate
    periods and lands at the next take-off instant: the sticking interval of
    the period-n sticking orbit shrinks to zero.  (Derived in ``docs/model.md``;
    the paper states it without derivation.)
    """
    if isinstance(n, bool) or int(n) != n or n < 1:
        from dynsys._validate import ParameterError

        raise ParameterError("n", n, "must be a positive integer")
    return math.hypot(n * math.pi, 1.0)
