"""The grains of a 3-D layer and their contact law: one frozen record, SI units.

:class:`LayerSpec` holds what a LAMMPS run of the layer needs besides the drive
(:class:`dynsys.config.params.Drive`): N spheres of one diameter and density, the
coefficient of restitution between grains and with the plate, the Coulomb friction
coefficient, the normal contact law and its stiffness, the lateral box and the seed.

Contact laws (LAMMPS ``pair_style granular``, ``damping coeff_restitution``, so that
the restitution is the one given, whatever the stiffness):

``"hertz"`` (default)
    F = k_n √R δ^{3/2} (LAMMPS ``hertz k_n``: k_n a δ with the contact radius
    a = √(Rδ)), k_n in Pa, R the effective radius (R/2 between two grains, R at the
    plate).  The elastic contact time at impact speed v is
    t_c = 2.9432 (5 m/(4 k_n √R))^{2/5} v^{-1/5} (m the effective mass: ∫ of the
    Hertz oscillator, 2∫₀¹ dx/√(1 − x^{5/2}) = 2.9432); it grows slowly for slow impacts.
``"hooke"``
    F = k_n δ − η δ̇ (LAMMPS ``hooke``), k_n in N/m, with the contact time of a damped
    linear oscillator of restitution e, t_c = √(m (π² + ln² e)/k_n), independent of v.

The stiffness is given directly (``stiffness=``) or, by default, derived from a contact
time (:data:`CONTACT_TIME_S` at :data:`REFERENCE_SPEED_M_S`, grain on the plate):
soft enough to be affordable, stiff enough that a collision lasts a small fraction of a
plate period (T/500 at 20 Hz).  The time step is the contact time over
:data:`STEPS_PER_CONTACT`, shortened so that one plate period is a whole number of steps
(restart files then fall on the same plate phase).

Friction: Coulomb limit μ (:data:`FRICTION`, μ = 0.5 as in Bizon et al., PRL 80, 57 (1998),
the molecular dynamics the paper compares with) on a tangential spring k_t = (2/7) k_n:
``tangential mindlin`` (the Hertz–Mindlin model) with ``"hertz"``, ``tangential
linear_history`` with ``"hooke"``; no tangential damping, no rolling or twisting resistance.

Polydispersity (``polydispersity`` = w): the diameters are uniform in [d(1 − w), d(1 + w)],
drawn from the seed (``numpy.random.default_rng(seed)``, the same on every rank count), so
that a periodic box does not crystallise; ``diameter_m`` is their mean.  The stiffness is
derived for the mean grain; the time step resolves the smallest one.
"""

from __future__ import annotations

import dataclasses
import math

from dynsys._validate import ParameterError, check_choice, check_finite, check_nonnegative, check_positive, \
    check_positive_int
from dynsys.config.params import PAPER_GRAINS

__all__ = ["LayerSpec", "CONTACT_LAWS", "DENSITY_KG_M3", "CONTACT_TIME_S", "REFERENCE_SPEED_M_S",
           "STEPS_PER_CONTACT", "FRICTION", "DEPTH_LAYERS", "MIN_BOX_D", "HERTZ_TIME_FACTOR", "MAX_POLYDISPERSITY",
           "hertz_damping", "hooke_damping"]

MAX_POLYDISPERSITY: float = 0.3
"""Largest relative half-width of the diameter distribution."""

CONTACT_LAWS = ("hertz", "hooke")

DENSITY_KG_M3: float = 2500.0
"""Default grain density, kg/m³ (soda-lime glass)."""

CONTACT_TIME_S: float = 1.0e-4
"""Default contact time of a grain hitting the plate at :data:`REFERENCE_SPEED_M_S`, s (T/500 at 20 Hz)."""

REFERENCE_SPEED_M_S: float = 0.5
"""Impact speed at which a Hertz contact time is quoted, m/s (≈ 2π g/ω at 20 Hz, the
relative landing speed of the flight-locked orbit)."""

STEPS_PER_CONTACT: int = 20
"""Time steps per contact time (before rounding the plate period to whole steps)."""

FRICTION: float = 0.5
"""Default Coulomb friction coefficient μ between grains and with the plate."""

DEPTH_LAYERS: float = 5.0
"""Default layer depth h = N d²/L² in grain diameters (the lateral box side L follows)."""

MIN_BOX_D: float = 3.0
"""Smallest lateral box side, in diameters (periodic images stay out of contact range)."""

HERTZ_TIME_FACTOR: float = 2.0 * 1.4715637
"""2∫₀¹ dx/√(1 − x^{5/2}): elastic Hertz contact time t_c = factor · δ_max / v."""


def _paper_diameter(density: float) -> float:
    # the diameter of a sphere of the paper's grain mass m = 9e-8 kg at this density
    return (6.0 * PAPER_GRAINS.m / (math.pi * density)) ** (1.0 / 3.0)


@dataclasses.dataclass(frozen=True, kw_only=True)
class LayerSpec:
    """N spheres on a plate, in a laterally periodic square box (SI units).

    Parameters
    ----------
    n_grains : int
        Number of spheres N (>= 1).
    restitution : float, default ``PAPER_GRAINS.e`` (0.95)
        Normal coefficient of restitution e between grains, in (0, 1) (LAMMPS needs e > 0).
    wall_restitution : float, optional
        Grain-plate restitution (default: ``restitution``).
    friction : float, default :data:`FRICTION` (0.5)
        Coulomb friction coefficient μ >= 0 (grains and plate).
    density_kg_m3 : float, default :data:`DENSITY_KG_M3`
    diameter_m : float, optional
        Default: the diameter that gives the paper's grain mass m = 9e-8 kg at this density
        (0.41 mm for glass).
    contact : {"hertz", "hooke"}, default "hertz"
    stiffness : float, optional
        k_n (Pa for Hertz, N/m for Hooke).  Default: from ``contact_time_s``.
    contact_time_s : float, default :data:`CONTACT_TIME_S`
        Used only without ``stiffness``: the grain-plate contact time at
        :data:`REFERENCE_SPEED_M_S` that sets k_n.
    depth : float, default :data:`DEPTH_LAYERS`
        Layer depth h = N d²/L² (in diameters) that sets the box side L = d √(N/h).
    box_side_m : float, optional
        Lateral box side L, m (overrides ``depth``).
    polydispersity : float, default 0.0
        Relative half-width w of the uniform diameter distribution [d(1 − w), d(1 + w)]
        (0 <= w <= :data:`MAX_POLYDISPERSITY`).
    seed : int, default 1
        Seed of the start (grain places, diameters, hot-start velocities; same seed, one rank: the same run).
    """

    n_grains: int
    restitution: float = PAPER_GRAINS.e
    wall_restitution: float | None = None
    friction: float = FRICTION
    density_kg_m3: float = DENSITY_KG_M3
    diameter_m: float | None = None
    contact: str = "hertz"
    stiffness: float | None = None
    contact_time_s: float = CONTACT_TIME_S
    depth: float = DEPTH_LAYERS
    box_side_m: float | None = None
    polydispersity: float = 0.0
    seed: int = 1

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        set_("n_grains", check_positive_int("n_grains", self.n_grains))
        for name in ("restitution", "wall_restitution"):
            v = getattr(self, name)
            if v is None:
                continue
            x = check_finite(name, v)
            if not 0.0 < x < 1.0:
                raise ParameterError(name, v, "must lie in (0, 1): LAMMPS' coeff_restitution damping needs e > 0")
            set_(name, x)
        if self.wall_restitution is None:
            set_("wall_restitution", self.restitution)
        set_("friction", check_nonnegative("friction", self.friction))
        set_("density_kg_m3", check_positive("density_kg_m3", self.density_kg_m3))
        if self.diameter_m is None:
            set_("diameter_m", _paper_diameter(self.density_kg_m3))
        set_("diameter_m", check_positive("diameter_m", self.diameter_m))
        set_("contact", check_choice("contact", self.contact, CONTACT_LAWS))
        set_("contact_time_s", check_positive("contact_time_s", self.contact_time_s))
        if self.stiffness is not None:
            set_("stiffness", check_positive("stiffness", self.stiffness))
        set_("depth", check_positive("depth", self.depth))
        w = check_nonnegative("polydispersity", self.polydispersity)
        if w > MAX_POLYDISPERSITY:
            raise ParameterError("polydispersity", self.polydispersity, f"must be <= {MAX_POLYDISPERSITY:g}")
        set_("polydispersity", w)
        if self.box_side_m is not None:
            set_("box_side_m", check_positive("box_side_m", self.box_side_m))
        if self.box_m < MIN_BOX_D * self.diameter_m:
            arg, val = ("box_side_m", self.box_side_m) if self.box_side_m is not None else ("depth", self.depth)
            raise ParameterError(arg, val, f"gives a box side {self.box_m:.3g} m < {MIN_BOX_D:g} diameters: a grain "
                                           "would touch its own periodic image (lower depth or give box_side_m)")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 1 <= self.seed < 2**31:
            raise ParameterError("seed", self.seed, "must be an integer in [1, 2^31)")

    # -- derived -----------------------------------------------------------------
    @property
    def radius_m(self) -> float:
        return 0.5 * self.diameter_m

    @property
    def mass_kg(self) -> float:
        """Mass of one grain m = ρ π d³/6, kg."""
        return self.density_kg_m3 * math.pi * self.diameter_m**3 / 6.0

    @property
    def box_m(self) -> float:
        """Lateral box side L, m."""
        if self.box_side_m is not None:
            return self.box_side_m
        return self.diameter_m * math.sqrt(self.n_grains / self.depth)

    @property
    def layer_depth(self) -> float:
        """N d²/L², in diameters (the square-packing depth of the layer)."""
        return self.n_grains * self.diameter_m**2 / self.box_m**2

    @property
    def k_n(self) -> float:
        """Normal stiffness k_n (Pa for Hertz, N/m for Hooke)."""
        if self.stiffness is not None:
            return self.stiffness
        m, R, t, e = self.mass_kg, self.radius_m, self.contact_time_s, self.wall_restitution
        if self.contact == "hooke":
            return m * (math.pi**2 + math.log(e) ** 2) / t**2
        # invert t_c = F (5 m/(4 K))^{2/5} v^{-1/5}, K = k_n √R
        K = 5.0 * m / 4.0 * (HERTZ_TIME_FACTOR / (t * REFERENCE_SPEED_M_S ** 0.2)) ** 2.5
        return K / math.sqrt(R)

    @property
    def diameter_range_m(self) -> tuple[float, float]:
        """(smallest, largest) diameter, m."""
        w = self.polydispersity
        return self.diameter_m * (1.0 - w), self.diameter_m * (1.0 + w)

    def diameters(self):
        """The N diameters of the start, m (seeded: :class:`numpy.random.Generator` of ``seed``)."""
        import numpy as np

        if self.polydispersity == 0.0:
            return np.full(self.n_grains, self.diameter_m)
        rng = np.random.default_rng([self.seed, 1])
        w = self.polydispersity
        return self.diameter_m * rng.uniform(1.0 - w, 1.0 + w, self.n_grains)

    def contact_time(self, speed_m_s: float = REFERENCE_SPEED_M_S, *, pair: bool = False,
                     diameter_m: float | None = None) -> float:
        """Contact time, s, of a grain hitting the plate (or, ``pair=True``, another grain) at ``speed_m_s``.

        Hertz: the elastic value (undamped; the damping of LAMMPS' ``coeff_restitution`` lengthens it
        by a factor that depends only on e, measured in ``docs/layer-3d.md``).  Hooke: the damped value.
        """
        v = check_positive("speed_m_s", speed_m_s)
        scale = 1.0 if diameter_m is None else diameter_m / self.diameter_m
        m = self.mass_kg * scale**3 / (2.0 if pair else 1.0)
        R = self.radius_m * scale / (2.0 if pair else 1.0)
        e = self.restitution if pair else self.wall_restitution
        if self.contact == "hooke":
            return math.sqrt(m * (math.pi**2 + math.log(e) ** 2) / self.k_n)
        K = self.k_n * math.sqrt(R)
        return HERTZ_TIME_FACTOR * (5.0 * m * v * v / (4.0 * K)) ** 0.4 / v

    def timestep(self, period_s: float) -> tuple[float, int]:
        """(dt, steps per plate period): dt <= t_c / :data:`STEPS_PER_CONTACT`, T an exact multiple.

        t_c is the shorter of the grain-plate and grain-grain contact times at
        :data:`REFERENCE_SPEED_M_S` (a Hertz contact at 4 m/s, t_c ∝ v^{-1/5}, still gets 13 steps).
        """
        d_min = self.diameter_range_m[0]
        t_c = min(self.contact_time(diameter_m=d_min), self.contact_time(pair=True, diameter_m=d_min))
        n = max(1, math.ceil(period_s * STEPS_PER_CONTACT / t_c))
        return period_s / n, n

    def replace(self, **changes) -> "LayerSpec":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """SI parameters and the derived ones (mass, box, k_n, contact times), for JSON output."""
        return {
            "n_grains": self.n_grains, "restitution": self.restitution, "wall_restitution": self.wall_restitution,
            "friction": self.friction, "density_kg_m3": self.density_kg_m3, "diameter_m": self.diameter_m,
            "mass_kg": self.mass_kg, "contact": self.contact, "k_n": self.k_n,
            "k_n_units": "Pa (F = k_n sqrt(R) delta^1.5)" if self.contact == "hertz" else "N/m",
            "contact_time_s": self.contact_time(), "contact_time_speed_m_s": REFERENCE_SPEED_M_S,
            "pair_contact_time_s": self.contact_time(pair=True), "box_side_m": self.box_m,
            "layer_depth": self.layer_depth, "polydispersity": self.polydispersity, "seed": self.seed,
        }


def hertz_damping(e: float) -> float:
    """LAMMPS' ``damping coeff_restitution`` prefactor for a Hertz contact of restitution e:
    the damping coefficient is η = β √(m_eff F_el/δ), β = −√(3/2)·2√(5/6) ln e / √(π² + ln² e)
    (``gran_sub_mod_damping.cpp``)."""
    le = math.log(e)
    return -math.sqrt(1.5) * 2.0 * math.sqrt(5.0 / 6.0) * le / math.sqrt(math.pi**2 + le * le)


def hooke_damping(e: float) -> float:
    """The same prefactor for a Hooke contact: −2 ln e / √(π² + ln² e) (η = β √(m_eff k_n))."""
    le = math.log(e)
    return -2.0 * le / math.sqrt(math.pi**2 + le * le)
