"""The layer result record: one engine-neutral description of a simulated granular layer.

:class:`LayerResult` is what a layer simulation returns, whichever engine made
it: the 1-D event-driven column of :mod:`dynsys.layer` (``engine="column"``) or
a 3-D LAMMPS layer (``engine="lammps"``).  It carries the configuration, how the
run ended (one :class:`~dynsys.model.records.Status`), and what the run
*measured*, in the form the single-ball analysis uses (Miao, Sui & Wei, PRE 63,
031304 (2001): power input P, Eq. (6); temperature E₀, Eqs. (7)-(9)).

Units
-----
Inside the record everything is dimensionless and **per unit grain mass**, as
in the rest of dynsys: time is the plate phase τ = ωt (rad), lengths g/ω²,
velocities g/ω, momenta per grain g/ω, energies per grain (g/ω)², powers per
grain (g/ω)² per rad.  The SI values (m, m/s, J, W per grain) come from the
record's :class:`~dynsys.config.params.Drive` and
:class:`~dynsys.config.params.Grains` (the only SI <-> dimensionless
conversions): :meth:`LayerResult.power_input_W`, :meth:`~LayerResult.temperature_J`,
:meth:`~LayerResult.to_dict` (keys with SI suffixes ``_m``, ``_m_s``, ``_J``, ``_W``).

Heights are measured from the plate's mean position (the plate is at Γ sin τ);
the height of a grain is that of its centre.  The granular temperature is the
kinetic energy of the motion about the *local* mean velocity, per grain and unit
mass (:mod:`dynsys.layer.observables`: equal-count height bins, in each the
mass-weighted least-squares line of the velocity against height, the fitted degrees
of freedom restored): a layer moving as a rigid body or with a velocity linear in
height has none.  ``T · m (g/ω)²`` is that energy in J per grain (the paper's E₀ is its
time average).  The global form T_com = ½⟨(v − V)²⟩ about the centre-of-mass velocity V,
which also counts a collective compression, is kept beside it as ``temperature_com``.

Spec for engines that fill the record
-------------------------------------
An engine builds ``LayerResult(**fields)`` with (S samples, C recorded plate
cycles, K plate collisions, B phase bins, R rank bins):

=========================== ========= ==========================================================
field                       shape     meaning (dimensionless unless said)
=========================== ========= ==========================================================
``engine``                  str       ``"column"`` or ``"lammps"``
``config``                  dict      JSON-ready settings of the run; at least ``gamma``,
                                      ``n_grains``, ``e``, ``restitution`` (grain-plate r),
                                      ``contact_time`` (rad, 0 = none), ``diameter`` (g/ω²),
                                      ``transient_cycles``, ``cycles``, ``samples_per_cycle``;
                                      engines add their own keys
``drive``, ``grains``       records   :class:`Drive` (Γ, f, g) and :class:`Grains` (e, λ, m: λ the
                                      nominal mean separation of the start, m the grain mass);
                                      None for runs without a driven plate (plate at rest, free
                                      cooling) or with e = 1: those have no SI values
``status``, ``message``     Status    how the run ended; ``bound_reached`` says which bound ended
                                      it: ``""``, ``"events"``, ``"cycles"``, ``"seconds"``,
                                      ``"collapse"`` (then ``status`` is ``COLLAPSED``)
``cycles``                  float     plate cycles recorded (after ``transient_cycles``)
``n_collisions``            int       inter-grain collisions in the recorded cycles (None: not
                                      counted, LAMMPS)
``n_plate_impacts``         int       grain-plate impacts in the recorded cycles (None: not counted)
``elapsed_s``               float     wall time of the run, s
``sample_time``             (S,)      sampling instants, rad, counted from the start of the
                                      recording; uniform, ``samples_per_cycle`` per cycle, the
                                      first at a plate phase 0 (mod 2π)
``com_height``              (S,)      centre-of-mass height, g/ω²
``com_velocity``            (S,)      centre-of-mass velocity V, g/ω
``temperature``             (S,)      T about the local mean velocity, (g/ω)² per grain (all
                                      components in 3-D)
``temperature_com``         (S,)      T_com = ½⟨(v − V)²⟩ about the centre of mass, (g/ω)²
``kinetic``                 (S,)      ½⟨v²⟩, (g/ω)² per grain (T + ½V²)
``mean_gap``                (S,)      mean free gap between neighbours (the layer's λ), g/ω²;
                                      optional (NaN, or left empty, if the engine does not define it)
``gap_cv``                  (S,)      coefficient of variation of those gaps (1 for an ideal gas,
                                      > 1 when the grains cluster); optional like ``mean_gap``
``plate_momentum``          (C,)      momentum the plate gave the layer in each cycle, per grain,
                                      g/ω (impulses + the force on grains riding on it)
``plate_impulse``           (C,)      its impulsive part (impacts), g/ω per grain
``plate_work``              (C,)      work done by the plate in each cycle, (g/ω)² per grain
``dissipation_grains``      (C,)      energy lost in inter-grain collisions, (g/ω)² per grain
``dissipation_plate``       (C,)      energy lost at the plate, (g/ω)² per grain
``strobe_height``           (C,)      centre-of-mass height at plate phase 0 of each cycle
``strobe_velocity``         (C,)      centre-of-mass velocity there, g/ω (a Poincaré section:
                                      the layer's period, :meth:`LayerResult.period`)
``collision_start``         (K,)      first contact of each plate collision of the layer, rad
                                      (absolute, counted like ``sample_time``)
``collision_end``           (K,)      its last contact, rad
``collision_phase``         (K,)      its phase: the impulse-weighted mean phase of its contacts,
                                      rad in [0, 2π)
``collision_momentum``      (K,)      momentum it gave the layer, per grain, g/ω
``collision_work``          (K,)      work done by the plate in it, (g/ω)² per grain
``collision_impacts``       (K,)      grain-plate impacts in it (int)
``collision_v_before``      (K,)      centre-of-mass velocity at its first contact, g/ω
``temperature_phase``       (B,)      mean T in phase bin b, [2πb/B, 2π(b+1)/B) of the cycle
``temperature_profile``     (R,)      mean local T of rank bin r (the grains ordered by height,
                                      bottom to top, in R equal groups)
``height_profile``          (R,)      mean height of rank bin r above the plate, g/ω²
``density_profile``         (R,)      grains per unit height in rank bin r (3-D: per unit height
                                      over the whole box), 1/(g/ω²)
``packing_profile``         (R,)      fraction of the height covered by grains in rank bin r
                                      (1-D: n d / span; 3-D: the volume fraction), 1
``velocity_hist``           (H,)      distribution of the vertical velocity about the local mean
                                      in units of its bin's rms: counts in H bins over ±6
``velocity_moments``        (3,)      [count, Σc², Σc⁴] of it (kurtosis ⟨c⁴⟩/⟨c²⟩²: 3 if Gaussian)
``final_height``            (N,)      every grain's height at the end of the run, g/ω² (3-D: the
                                      last snapshot's; bottom to top in 1-D)
``final_velocity``          (N,)      its vertical velocity then, g/ω
``impact_cycle``            (I,)      optional log of single grain-plate impacts (I = 0 unless
                                      asked for): plate cycle (int),
``impact_phase``            (I,)      phase mod 2π (rad),
``impact_grain``            (I,)      grain index from the bottom (int),
``impact_velocity``         (I,)      landing velocity relative to the plate, g/ω
=========================== ========= ==========================================================

A *plate collision of the layer* groups its grain-plate contacts: contacts
closer in time than ``config["collision_gap"]`` (rad; the column uses
:data:`COLLISION_GAP`), or joined by grains riding on the plate, belong to one
collision.  So a compact layer has one collision per landing, like the ball,
and its phases and momenta give the layer's motion a period and a pattern to
compare with the ball's (``docs/layer.md``).

Bottom of the layer subpackage: imports only :mod:`dynsys.config` and
:mod:`dynsys.model` (xarray lazily, for :meth:`LayerResult.to_xarray`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from dynsys._results import Result, type_tag
from dynsys.config.params import Drive, Grains
from dynsys.model.records import Status, json_ready, summarize_array

__all__ = ["ENGINES", "BOUNDS", "COLLISION_GAP", "SAMPLE_FIELDS", "CYCLE_FIELDS", "COLLISION_FIELDS",
           "IMPACT_FIELDS", "LayerResult"]

ENGINES: tuple[str, ...] = ("column", "lammps")
"""Engines that fill a :class:`LayerResult`."""

BOUNDS: tuple[str, ...] = ("", "events", "cycles", "seconds", "collapse")
"""Values of :attr:`LayerResult.bound_reached`: none, the event bound, the cycle bound, the
wall-clock bound (``max_seconds``), or the inelastic-collapse detector."""

COLLISION_GAP: float = 0.2
"""Silence (rad of plate phase, 1/31 of a cycle) that separates two plate collisions of the
layer: grain-plate contacts closer than this, or joined by grains riding on the plate, are one
collision.  Far shorter than any flight of the ball that matters here (a flight shorter than
0.2 rad rises by < Γ·0.2³/6 ≈ 0.01 g/ω²), far longer than the spread of a compact layer's landing."""

SAMPLE_FIELDS: tuple[str, ...] = ("sample_time", "com_height", "com_velocity", "temperature", "temperature_com",
                                  "kinetic", "mean_gap", "gap_cv")
"""Per-sample arrays (dimension ``sample``)."""

CYCLE_FIELDS: tuple[str, ...] = ("plate_momentum", "plate_impulse", "plate_work", "dissipation_grains",
                                 "dissipation_plate", "strobe_height", "strobe_velocity")
"""Per-cycle arrays (dimension ``cycle``)."""

COLLISION_FIELDS: tuple[str, ...] = ("collision_start", "collision_end", "collision_phase", "collision_momentum",
                                     "collision_work", "collision_impacts", "collision_v_before")
"""Per plate collision arrays (dimension ``collision``)."""

IMPACT_FIELDS: tuple[str, ...] = ("impact_cycle", "impact_phase", "impact_grain", "impact_velocity")
"""The optional log of single grain-plate impacts (dimension ``impact``)."""

PROFILE_FIELDS: tuple[str, ...] = ("temperature_profile", "height_profile", "density_profile", "packing_profile")
"""Per rank bin arrays (dimension ``rank_bin``)."""

_ATTRS = {
    "sample_time": ("time since the start of the recording", "rad"),
    "com_height": ("centre-of-mass height above the plate's mean position", "g/ω²"),
    "com_velocity": ("centre-of-mass velocity V", "g/ω"),
    "temperature": ("granular temperature about the local mean velocity per grain mass", "(g/ω)²"),
    "temperature_com": ("granular temperature about the centre-of-mass velocity per grain mass", "(g/ω)²"),
    "kinetic": ("kinetic energy ½⟨v²⟩ per grain mass", "(g/ω)²"),
    "mean_gap": ("mean free gap between neighbours", "g/ω²"),
    "gap_cv": ("coefficient of variation of the gaps between neighbours", "1"),
    "plate_momentum": ("momentum from the plate per grain in the cycle", "g/ω"),
    "plate_impulse": ("impulsive part of plate_momentum", "g/ω"),
    "plate_work": ("work by the plate per grain mass in the cycle", "(g/ω)²"),
    "dissipation_grains": ("energy lost in grain-grain collisions per grain mass", "(g/ω)²"),
    "dissipation_plate": ("energy lost at the plate per grain mass", "(g/ω)²"),
    "strobe_height": ("centre-of-mass height at plate phase 0", "g/ω²"),
    "strobe_velocity": ("centre-of-mass velocity at plate phase 0", "g/ω"),
    "collision_start": ("first contact of the layer's plate collision", "rad"),
    "collision_end": ("last contact of the layer's plate collision", "rad"),
    "collision_phase": ("impulse-weighted phase of the collision", "rad"),
    "collision_momentum": ("momentum from the plate per grain in the collision", "g/ω"),
    "collision_work": ("work by the plate per grain mass in the collision", "(g/ω)²"),
    "collision_impacts": ("grain-plate impacts in the collision", "1"),
    "collision_v_before": ("centre-of-mass velocity at the collision's first contact", "g/ω"),
    "temperature_phase": ("mean temperature in the phase bin", "(g/ω)²"),
    "temperature_profile": ("mean temperature of the rank bin (bottom to top)", "(g/ω)²"),
    "height_profile": ("mean height of the rank bin above the plate", "g/ω²"),
    "density_profile": ("grains per unit height in the rank bin", "1/(g/ω²)"),
    "packing_profile": ("fraction of the height (1-D) or volume (3-D) filled by grains in the rank bin", "1"),
    "velocity_hist": ("vertical velocity about the local mean, in its bin's rms: counts", "1"),
    "velocity_moments": ("count, sum of c², sum of c⁴ of that distribution", "1"),
    "final_height": ("height of the grain at the end of the run above the plate's mean position", "g/ω²"),
    "final_velocity": ("vertical velocity of the grain at the end of the run", "g/ω"),
    "impact_cycle": ("plate cycle of the grain-plate impact", "1"),
    "impact_phase": ("phase of the grain-plate impact mod 2π", "rad"),
    "impact_grain": ("index of the impacting grain (0 = bottom)", "1"),
    "impact_velocity": ("landing velocity relative to the plate", "g/ω"),
}
_DIMS = {**{k: "sample" for k in SAMPLE_FIELDS}, **{k: "cycle" for k in CYCLE_FIELDS},
         **{k: "collision" for k in COLLISION_FIELDS}, **{k: "impact" for k in IMPACT_FIELDS},
         "temperature_phase": "phase_bin", **{k: "rank_bin" for k in PROFILE_FIELDS},
         "velocity_hist": "velocity_bin", "velocity_moments": "moment", "final_height": "grain",
         "final_velocity": "grain"}
_ARRAYS = SAMPLE_FIELDS + CYCLE_FIELDS + COLLISION_FIELDS + ("temperature_phase",) + PROFILE_FIELDS + IMPACT_FIELDS \
    + ("velocity_hist", "velocity_moments", "final_height", "final_velocity")
_INTS = ("collision_impacts", "impact_cycle", "impact_grain")
_OPTIONAL_SAMPLES = ("mean_gap", "gap_cv")
_SCALARS = ("engine", "bound_reached", "cycles", "n_collisions", "n_plate_impacts", "elapsed_s")
# SI conversions of each unit (to_xarray(units="si")): factor name of the record and the CF unit
_SI = {"rad": (None, "rad"), "g/ω²": ("length", "m"), "g/ω": ("velocity", "m s-1"), "(g/ω)²": ("energy", "J"),
       "1": (None, "1"), "1/(g/ω²)": ("per_length", "m-1")}
_TWO_PI = 2.0 * math.pi


def _f64(a):
    return np.ascontiguousarray(a, dtype=np.float64)


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class LayerResult(Result):
    """A simulated layer: configuration, status and what was measured (module docstring).

    Construct with keywords (every array field of the module docstring's table);
    arrays are stored as contiguous numpy arrays (float64; ``collision_impacts``,
    ``impact_cycle`` and ``impact_grain`` int64).  Derived numbers (:meth:`power_input`, :meth:`temperature_mean`, ...)
    are dimensionless per grain; the ``*_J`` / ``*_W`` methods give SI.

    It speaks :mod:`dynsys.results`: ``==`` compares field by field (arrays by dtype, shape and
    value, NaN equal to NaN), :meth:`to_dict`/:meth:`from_dict` are inverses (also through
    JSON), ``save(path)`` writes a tagged JSON file that ``dynsys.load`` reads back as the record,
    :meth:`plot` draws into ``ax`` (:func:`dynsys.explore.layer_plots.layer_result`).
    """

    _figure = "dynsys.explore.layer_plots:layer_result"

    engine: str
    config: dict
    drive: Drive | None
    grains: Grains | None
    status: Status
    message: str = ""
    bound_reached: str = ""
    cycles: float = 0.0
    n_collisions: int | None = 0
    n_plate_impacts: int | None = 0
    elapsed_s: float = 0.0
    sample_time: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    com_height: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    com_velocity: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    temperature: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    temperature_com: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    kinetic: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    mean_gap: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    gap_cv: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    plate_momentum: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    plate_impulse: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    plate_work: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    dissipation_grains: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    dissipation_plate: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    strobe_height: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    strobe_velocity: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    collision_start: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    collision_end: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    collision_phase: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    collision_momentum: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    collision_work: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    collision_impacts: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    collision_v_before: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    temperature_phase: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    temperature_profile: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    height_profile: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    density_profile: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    packing_profile: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    impact_cycle: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    impact_phase: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    impact_grain: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    impact_velocity: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    velocity_hist: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    velocity_moments: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    final_height: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    final_velocity: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))

    def __post_init__(self):
        from dynsys._validate import ParameterError

        if self.engine not in ENGINES:
            raise ParameterError("engine", self.engine, f"must be one of {list(ENGINES)}")
        if self.bound_reached not in BOUNDS:
            raise ParameterError("bound_reached", self.bound_reached, f"must be one of {list(BOUNDS)}")
        object.__setattr__(self, "status", Status(self.status))
        # plain data (numpy scalars as Python numbers, tuples as lists): what the JSON gives back
        object.__setattr__(self, "config", json_ready(dict(self.config)))
        for k in ("cycles", "elapsed_s"):
            object.__setattr__(self, k, float(getattr(self, k)))
        object.__setattr__(self, "message", str(self.message))
        for k in _ARRAYS:
            a = getattr(self, k)
            a = np.ascontiguousarray(a, dtype=np.int64) if k in _INTS else _f64(a)
            object.__setattr__(self, k, a)
        for k in _OPTIONAL_SAMPLES + ("temperature_com",):  # an engine that does not define them leaves them empty
            if getattr(self, k).size == 0 and self.sample_time.size:
                object.__setattr__(self, k, np.full(self.sample_time.size, np.nan))
        for k in ("density_profile", "packing_profile"):
            if getattr(self, k).size == 0 and self.temperature_profile.size:
                object.__setattr__(self, k, np.full(self.temperature_profile.size, np.nan))
        for k in ("n_collisions", "n_plate_impacts"):
            v = getattr(self, k)
            if v is not None:
                object.__setattr__(self, k, int(v))
        for group in (SAMPLE_FIELDS, CYCLE_FIELDS, COLLISION_FIELDS, IMPACT_FIELDS, PROFILE_FIELDS,
                      ("final_height", "final_velocity")):
            sizes = {getattr(self, k).shape for k in group}
            if len(sizes) != 1:
                raise ParameterError(group[0], {k: getattr(self, k).shape for k in group},
                                     "arrays of one dimension must have one length")

    # -- status ---------------------------------------------------------------------
    @property
    def ok(self) -> bool:
        """True if the run did all it was asked (:attr:`Status.COMPLETED`)."""
        return self.status == Status.COMPLETED

    @property
    def n_grains(self) -> int:
        return int(self.config["n_grains"])

    @property
    def gamma(self) -> float:
        """Γ of the plate (0 for a plate at rest or none)."""
        return float(self.config.get("gamma", 0.0))

    @property
    def e(self) -> float:
        """Inter-grain restitution."""
        return float(self.config["e"])

    # -- derived numbers, dimensionless per grain -----------------------------------
    def _per_rad(self, per_cycle: np.ndarray) -> float:
        """Mean per rad of a per-cycle series over whole periods of the layer's motion.

        A periodic layer (:meth:`period` p > 0) is averaged over the last whole number of
        periods recorded (a window of 40 cycles of a period-3 motion would weigh one
        impact in 40 twice: a 2.5 % error); otherwise over every recorded cycle.
        """
        if not per_cycle.size:
            return math.nan
        p = self.period()
        if p > 1 and per_cycle.size >= p:
            per_cycle = per_cycle[per_cycle.size % p:]
        return float(np.sum(per_cycle) / (_TWO_PI * per_cycle.size))

    def power_input(self) -> float:
        """Mean power input per grain, (g/ω)² per rad: the plate's work over the recorded cycles
        (whole periods of a periodic layer)."""
        return self._per_rad(self.plate_work)

    def power_dissipated(self) -> tuple[float, float]:
        """(inter-grain, plate) mean dissipated power per grain, (g/ω)² per rad."""
        return self._per_rad(self.dissipation_grains), self._per_rad(self.dissipation_plate)

    def temperature_mean(self) -> float:
        """Time-averaged granular temperature per grain mass (the paper's E₀ / m), (g/ω)²."""
        return float(np.mean(self.temperature)) if self.temperature.size else math.nan

    def temperature_com_mean(self) -> float:
        """Time average of the global form T_com (about the centre of mass), (g/ω)²."""
        t = self.temperature_com
        return float(np.mean(t)) if t.size and np.all(np.isfinite(t)) else math.nan

    def kurtosis(self) -> float:
        """Kurtosis ⟨c⁴⟩/⟨c²⟩² of the vertical velocity about the local mean (3 for a Gaussian; NaN if none)."""
        from dynsys.layer.observables import kurtosis

        return kurtosis(self.velocity_moments) if self.velocity_moments.size == 3 else math.nan

    def f2(self):
        """The subharmonic (f/2) order parameter of the centre-of-mass height with its noise floor
        (:func:`dynsys.layer.observables.subharmonic`)."""
        from dynsys.layer.observables import subharmonic

        return subharmonic(self.com_height, int(self.config.get("samples_per_cycle", 1)))

    def per_cycle_temperature(self) -> np.ndarray:
        """Mean temperature (local form) of each recorded cycle's samples, (g/ω)²."""
        S = int(self.config.get("samples_per_cycle", 1))
        n = self.temperature.size // S
        return self.temperature[:n * S].reshape(n, S).mean(axis=1) if n else np.zeros(0)

    def stationarity(self):
        """Is the recorded window stationary?  The per-cycle work, temperature and stroboscopic
        height tested for drift (:func:`dynsys.layer.observables.stationarity`; on both branches
        of an f/2 state)."""
        from dynsys.layer.observables import stationarity

        n = min(self.plate_work.size, self.strobe_height.size)
        tc = self.per_cycle_temperature()
        series = {"plate_work": self.plate_work[:n], "strobe_height": self.strobe_height[:n]}
        if tc.size >= n and n:
            series["temperature"] = tc[:n]
        return stationarity(series, period=2 if self.f2().state == "f/2" else 1)

    def temperature_sem(self, blocks: int = 10) -> float:
        """Standard error of :meth:`temperature_mean` from ``blocks`` consecutive blocks, (g/ω)²."""
        t = self.temperature
        if t.size < 2 * blocks:
            return math.nan
        b = t[: t.size - t.size % blocks].reshape(blocks, -1).mean(axis=1)
        return float(b.std(ddof=1) / math.sqrt(blocks))

    def period(self, *, max_period: int = 16, rtol: float = 1e-6) -> int:
        """Period of the layer's motion in plate cycles from the stroboscopic centre of mass, or 0.

        The smallest p <= ``max_period`` with ``|x_{k+p} - x_k| <= rtol · scale`` for
        every recorded cycle (x the stroboscopic height and velocity, scale their
        spread plus 1 g/ω); 0 if none (a noisy or chaotic layer: use the momentum
        pattern of ``collision_momentum`` instead).
        """
        h, v = self.strobe_height, self.strobe_velocity
        n = h.size
        scale = float(np.ptp(h) + np.ptp(v) + 1.0) if n else 1.0
        for p in range(1, max_period + 1):
            if n < 2 * p + 1:
                break
            if max(np.max(np.abs(h[p:] - h[:-p])), np.max(np.abs(v[p:] - v[:-p]))) <= rtol * scale:
                return p
        return 0

    # -- SI -------------------------------------------------------------------------
    def _energy_J(self) -> float:
        """m (g/ω)², J (NaN without a drive and grains)."""
        if self.drive is None or self.grains is None:
            return math.nan
        return self.grains.m * self.drive.velocity_scale_m_s ** 2

    def _power_W(self) -> float:
        return self._energy_J() * (self.drive.omega if self.drive is not None else math.nan)

    def power_input_W(self) -> float:
        """:meth:`power_input` per grain in W (m (g/ω)² ω)."""
        return self.power_input() * self._power_W()

    def power_dissipated_W(self) -> tuple[float, float]:
        """:meth:`power_dissipated` per grain in W."""
        s = self._power_W()
        a, b = self.power_dissipated()
        return a * s, b * s

    def temperature_J(self) -> float:
        """:meth:`temperature_mean` in J per grain: ½m⟨(v−V)²⟩ (the paper's E₀)."""
        return self.temperature_mean() * self._energy_J()

    # -- views ----------------------------------------------------------------------
    def summary(self) -> dict:
        """Scalars of the run (JSON-ready): status, counts, P, dissipation, E₀, period; SI and dimensionless."""
        pg, pp = self.power_dissipated()
        wg, wp = self.power_dissipated_W()
        return {
            "engine": self.engine, "status": self.status.value, "message": self.message,
            "bound_reached": self.bound_reached, "gamma": self.gamma, "n_grains": self.n_grains,
            "cycles": self.cycles, "n_collisions": self.n_collisions, "n_plate_impacts": self.n_plate_impacts,
            "n_plate_collisions": int(self.collision_start.size), "elapsed_s": self.elapsed_s,
            "power_input": self.power_input(), "power_input_W": self.power_input_W(),
            "power_dissipated_grains": pg, "power_dissipated_plate": pp,
            "power_dissipated_grains_W": wg, "power_dissipated_plate_W": wp,
            "temperature": self.temperature_mean(), "temperature_sem": self.temperature_sem(),
            "temperature_J": self.temperature_J(), "temperature_com": self.temperature_com_mean(),
            "temperature_com_J": self.temperature_com_mean() * self._energy_J(), "period": self.period(),
            "kurtosis": self.kurtosis(), "f2": self.f2().to_dict(), "stationarity": self.stationarity().to_dict(),
        }

    def to_dict(self, *, arrays: bool = True) -> dict:
        """JSON-ready: ``status`` and ``message`` (as every result's), ``summary`` (:meth:`summary`),
        ``record`` (the record's own scalars: engine, bound_reached, cycles, n_collisions,
        n_plate_impacts, elapsed_s), ``config``, ``drive`` and ``grains`` (SI), ``units``, and
        (``arrays=True``) every array of the record as a list, keyed by its field name.
        :meth:`from_dict` is its inverse (``arrays=True``)."""
        dr = self.drive
        d = {"status": self.status.value, "message": self.message, "summary": self.summary(),
             "record": {k: getattr(self, k) for k in _SCALARS},
             "config": json_ready(self.config),
             "drive": None if dr is None else dr.to_dict(),
             "grains": None if self.grains is None else self.grains.to_dict(),
             "units": {"time": "rad (phase ωt)", "length": "g/ω²", "velocity": "g/ω",
                       "energy": "(g/ω)² per grain mass",
                       "length_scale_m": math.nan if dr is None else dr.length_scale_m,
                       "velocity_scale_m_s": math.nan if dr is None else dr.velocity_scale_m_s,
                       "energy_scale_J": self._energy_J(), "power_scale_W": self._power_W()}}
        if arrays:
            d["arrays"] = {k: getattr(self, k).tolist() for k in _ARRAYS}
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "LayerResult":
        """The record from :meth:`to_dict` (``arrays=True``), field by field (the summary is derived
        again, not read)."""
        from dynsys._validate import ParameterError

        if not isinstance(d, dict) or "arrays" not in d or "record" not in d:
            raise ParameterError("d", type(d).__name__, "must be a LayerResult.to_dict() with arrays=True")
        dr, gr = d.get("drive"), d.get("grains")
        drive = None if dr is None else Drive(gamma=dr["gamma"], frequency_hz=dr["frequency_hz"], g=dr["g_m_s2"])
        grains = None if gr is None else Grains(e=gr["e"], lam=gr["lambda_m"], m=gr["m_kg"])
        rec = dict(d["record"])
        return cls(config=dict(d["config"]), drive=drive, grains=grains, status=Status(d["status"]),
                   message=d.get("message", ""), **rec,
                   **{k: np.asarray(v, dtype=np.int64 if k in _INTS else np.float64) for k, v in d["arrays"].items()
                      if k in _ARRAYS})

    def to_xarray(self, *, units: str = "si"):
        """The record as an ``xarray.Dataset`` with CF-1.8 attributes: one variable per array
        (dimensions ``sample``, ``cycle``, ``collision``, ``phase_bin``, ``rank_bin``, ``impact``,
        ``velocity_bin``, ``moment``; ``long_name``, ``units``), the summary, drive and grains as
        dataset attributes, a ``time`` coordinate of the samples.

        ``units="si"`` (default when the record has a drive and grains): lengths in m, velocities
        in m s-1, energies in J per grain, times in s (UDUNITS strings, as CF asks); ``"dimensionless"``:
        the record's own units (units "1", the scale in each variable's ``scale`` attribute).
        Needs xarray (``pip install 'dynsys[data]'``).
        """
        from dynsys._validate import check_choice

        check_choice("units", units, ("si", "dimensionless"))
        try:
            import xarray as xr
        except ImportError:  # pragma: no cover - depends on the installation
            raise ImportError("LayerResult.to_xarray needs xarray: pip install 'dynsys[data]'") from None
        si = units == "si" and self.drive is not None and self.grains is not None
        dr = self.drive
        scales = {} if not si else {"length": dr.length_scale_m, "velocity": dr.velocity_scale_m_s,
                                     "energy": self._energy_J(), "per_length": 1.0 / dr.length_scale_m}
        data = {}
        for k in _ARRAYS:
            name, unit = _ATTRS[k]
            a = getattr(self, k)
            attrs = {"long_name": name}
            factor_name, cf = _SI[unit]
            if k in ("plate_work", "dissipation_grains", "dissipation_plate", "collision_work"):
                factor_name, cf = "energy", "J"
            if k in ("plate_momentum", "plate_impulse", "collision_momentum"):
                factor_name, cf = "velocity", "m s-1"
                attrs["comment"] = "momentum per grain mass (a velocity)"
            if si and factor_name is not None:
                a = a * scales[factor_name]
                attrs["units"] = cf
            elif factor_name is None:
                attrs["units"] = cf
            else:
                attrs["units"] = "1"
                attrs["scale"] = unit
            data[k] = (_DIMS[k], a, attrs)
        nb = self.temperature_phase.size
        coords = {"phase_bin": ("phase_bin", (np.arange(nb) + 0.5) * (_TWO_PI / max(nb, 1)),
                                {"long_name": "phase of the bin centre", "units": "rad"})}
        if si:
            coords["time"] = ("sample", self.sample_time / dr.omega,
                              {"standard_name": "time", "long_name": "time since the start of the recording",
                               "units": "s"})
        attrs = {"Conventions": "CF-1.8", "title": f"dynsys layer run ({self.engine})",
                 "source": f"dynsys.layer, engine {self.engine}", "units_system": "SI" if si else "dimensionless"}
        extra = {}
        if self.drive is not None:
            extra.update({f"drive_{a}": b for a, b in self.drive.to_dict().items()})
        if self.grains is not None:
            extra.update({f"grains_{a}": b for a, b in self.grains.to_dict().items()})
        for k, v in {**self.summary(), **extra}.items():
            if isinstance(v, dict):
                v = __import__("json").dumps(json_ready(v))
            attrs[k] = int(v) if isinstance(v, (bool, np.bool_)) else ("" if v is None else v)
        attrs["config"] = __import__("json").dumps(json_ready(self.config))
        attrs["dynsys_type"] = type_tag(self)
        attrs["engine"], attrs["status"] = self.engine, str(self.status.value)
        attrs["effects"] = __import__("json").dumps(json_ready(self.physics()))
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def physics(self) -> dict:
        """The physics the engine put in (the layer's counterpart of a ball run's ``Effects``): grain
        and plate restitution, and per engine its contact model (column: TC duration, gap, spread;
        LAMMPS: contact law, friction, contact time, polydispersity).  Read from :attr:`config`."""
        c = self.config
        if self.engine == "column":
            return {k: c[k] for k in ("e", "restitution", "contact_time", "lam", "diameter", "spread") if k in c}
        sp = c.get("spec") or {}
        out = {k: c[k] for k in ("e", "restitution") if k in c}
        out.update({k: sp[k] for k in ("wall_restitution", "contact", "friction", "contact_time_s", "polydispersity",
                                       "diameter_m", "density_kg_m3") if k in sp})
        return out

    def plot(self, ax=None, *, quantity: str = "com_height", **kw):
        """Draw ``quantity`` (a sample or cycle array: ``"com_height"``, ``"temperature"``,
        ``"temperature_com"``, ``"plate_work"``, ...) against time in plate cycles into ``ax`` (a new
        figure's Axes when None) and return that Axes; ``kw`` go to ``ax.plot``.  Writes no file
        (:func:`dynsys.explore.layer_plots.layer_result`)."""
        return super().plot(ax=ax, quantity=quantity, **kw)

    def __repr__(self) -> str:
        msg = f", message={self.message!r}" if self.message else ""
        return (f"LayerResult(engine={self.engine!r}, Γ={self.gamma:.6g}, N={self.n_grains}, "
                f"e={self.e:g}, status={self.status!s}, cycles={self.cycles:.6g}, "
                f"collisions={self.n_collisions}, plate impacts={self.n_plate_impacts}, "
                f"plate collisions={self.collision_start.size}; P={self.power_input():.6g} (g/ω)²/rad, "
                f"T={self.temperature_mean():.6g} (g/ω)²; temperature {summarize_array(self.temperature)}{msg})")
