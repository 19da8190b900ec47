"""Energy given to the sphere at each collision, and the mean power input P.

The paper (Miao, Sui & Wei, PRE 63, 031304) treats the granular layer as one
completely inelastic "sphere" of N grains of mass m.  At each collision with
the plate the sphere's velocity jumps from V⁻ to the plate velocity u, and an
energy ΔE is handed to the grains as "internal energy" (their random motion).
Everything here is **per grain**: the paper's Eqs. (6), (8) both carry the
factor N m, so N cancels from v₀ and from E₀ = (m/2)⟨v²⟩ (Eq. 9), and its
P is defined "for each grain".  So ΔE below is (m/2)(…) with m the mass of
one grain.

Two energy models (:data:`ENERGY_MODELS`):

``"dissipated"`` (the default, :data:`DEFAULT_ENERGY_MODEL`)
    ΔE = (m/2)(V⁻ − u)²: the kinetic energy lost in a completely inelastic
    collision with a massive plate.  In the plate frame the ball arrives at
    V⁻ − u and ends at rest, so this is frame independent and ≥ 0; it is the
    energy that actually becomes internal energy.
``"paper-eq6"``
    ΔE = (m/2)(3u² − 4uV⁻ + V⁻²), Eq. (6)/(13) exactly as printed.
    Algebraically (m/2)(u − V⁻)(3u − V⁻) = (m/2)(V⁻ − u)² + m u (u − V⁻):
    the dissipated energy **plus the work m u (u − V⁻) the plate does on the
    ball during the collision** (which goes into the ball's centre-of-mass
    kinetic energy (m/2)(u² − V⁻²) + dissipation, not into internal energy).
    It depends on the frame, is twice the dissipated energy on the
    flight-locked orbit (V⁻ = −u), and is *negative* when 3u < V⁻ < u
    (plate moving down, ball overtaking it by less than twice its speed).

With restitution r > 0 (:class:`dynsys.config.effects.Effects`) the ball
rebounds with ``w⁺ = -r w⁻``: an impact dissipates ``(m/2)(1 - r²)(V⁻ - u)²``,
and an impact after which the ball ends at rest on the plate (the paper's
sticking, a chatter's accumulation) dissipates all of ``(m/2)(V⁻ - u)²`` — for a
chatter counted at its first impact, exact to the accuracy of the chatter rule's
hops (their rebound ratio is r to O(T/|a|), ``dynsys.model.chatter``).  Eq. (6)
is the completely inelastic ball's and is refused with r > 0.

Units: inputs dimensionless (phases rad, velocities g/ω, durations rad of
plate phase) as produced by the engine; outputs SI (J, W, s, m/s), converted
through :class:`dynsys.config.params.Drive`.
"""

from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np

from dynsys._validate import ParameterError, check_choice, check_gamma, check_positive, check_positive_int
from dynsys.model.hybrid import TWO_PI
from dynsys.results import Optional, Record, Result, Tagged, record_from_dict, record_to_dict, tagged
from dynsys.model.records import Status
from dynsys.config.params import PAPER_GRAINS, Drive, Grains, paper_drive

__all__ = [
    "ENERGY_MODELS",
    "DEFAULT_ENERGY_MODEL",
    "PERIOD_CLOSURE_TOL",
    "energy_factor",
    "collision_energy",
    "plate_work",
    "CollisionCycle",
    "PowerInput",
    "mean_power",
    "RunPower",
    "run_mean_power",
    "cycle_from_run",
    "FALLBACK_IMPACTS",
    "EnergyReport",
    "energy_report",
]

ENERGY_MODELS = ("dissipated", "paper-eq6")
"""Names accepted by ``energy_model=``: see the module docstring."""

DEFAULT_ENERGY_MODEL = "dissipated"
"""Default energy model: the energy dissipated in the inelastic collision, (m/2)(V⁻ − u)²."""

PERIOD_CLOSURE_TOL = 1e-9
"""Tolerance (rad) on Σ intervals = 2π n when a cycle is built from records.

The intervals come from differences of accurately reduced phases (errors of a
few ulps of 2π n), so 1e-9 rad only catches records that are not one period."""


def energy_factor(v_ball, v_plate, energy_model: str = DEFAULT_ENERGY_MODEL, *, restitution: float = 0.0,
                  at_rest=None):
    """Energy per collision per unit grain mass, in units of (g/ω)² (or of the inputs²).

    Parameters
    ----------
    v_ball : float or array
        Ball velocity just before impact V⁻ (Eq. (4)/(11)), any velocity unit.
    v_plate : float or array
        Plate velocity at impact u (Eq. (5)/(12)), same unit.
    energy_model : {"dissipated", "paper-eq6"}, default :data:`DEFAULT_ENERGY_MODEL`
    restitution : float, default 0
        Ball-plate restitution r: a rebound keeps ``r²`` of the relative kinetic energy.
    at_rest : bool or array of bool, optional
        Impacts after which the ball ends at rest on the plate (all of it dissipated);
        default: every impact when r = 0, none when r > 0.

    Returns
    -------
    float or ndarray
        ``(1 - r²)(V⁻ − u)²/2`` (``(V⁻ − u)²/2`` at rest; "dissipated") or
        ``(3u² − 4uV⁻ + V⁻²)/2`` ("paper-eq6", Eq. (6)/(13) without the factor m;
        r = 0 only), in velocity unit².  Multiply by the grain mass (kg) with
        velocities in m/s to get J.
    """
    check_choice("energy_model", energy_model, ENERGY_MODELS)
    if restitution and energy_model != "dissipated":
        raise ParameterError("energy_model", energy_model, "is Eq. (6) of the completely inelastic ball (r = 0); "
                                                           "with restitution use 'dissipated'")
    V = np.asarray(v_ball, dtype=float)
    u = np.asarray(v_plate, dtype=float)
    d = u - V  # >= 0 at an impact: the ball approaches the plate
    if energy_model == "dissipated":
        out = 0.5 * d * d
        if restitution:
            kept = restitution * restitution
            rest = np.zeros(np.shape(out), dtype=bool) if at_rest is None else np.asarray(at_rest, dtype=bool)
            out = np.where(rest, out, (1.0 - kept) * out)
    else:
        # factored form of 3u² - 4uV + V²: no cancellation between O(u²) terms
        # when the relative velocity is small (near the grazing point)
        out = 0.5 * d * (3.0 * u - V)
    return out if out.ndim else float(out)


def collision_energy(v_ball_m_s, v_plate_m_s, *, m: float, energy_model: str = DEFAULT_ENERGY_MODEL,
                     restitution: float = 0.0, at_rest=None):
    """Energy ΔE given to one grain at a collision, J (Eq. (6)/(13) or dissipated).

    Parameters
    ----------
    v_ball_m_s, v_plate_m_s : float or array
        V⁻ and u, m/s.
    m : float
        Grain mass, kg.
    energy_model : {"dissipated", "paper-eq6"}
    restitution, at_rest
        As :func:`energy_factor`.

    Returns
    -------
    float or ndarray
        ΔE, J.  "paper-eq6" can be negative (when 3u < V⁻ < u).
    """
    m = check_positive("m", m)
    return m * energy_factor(v_ball_m_s, v_plate_m_s, energy_model, restitution=restitution, at_rest=at_rest)


def plate_work(v_ball_m_s, v_plate_m_s, *, m: float):
    """Work done by the plate on one grain during the collision, m u (u − V⁻), J.

    The difference between Eq. (6) and the dissipated energy:
    ΔE_eq6 = ΔE_dissipated + m u (u − V⁻).  It equals the change of the
    ball's kinetic energy plus the dissipated energy (the plate is massive,
    so its velocity does not change).  Velocities in m/s, m in kg.
    """
    m = check_positive("m", m)
    V = np.asarray(v_ball_m_s, dtype=float)
    u = np.asarray(v_plate_m_s, dtype=float)
    out = m * u * (u - V)
    return out if out.ndim else float(out)


# ---------------------------------------------------------------------------
# one period of a periodic motion, per collision


@dataclasses.dataclass(frozen=True, kw_only=True)
class CollisionCycle:
    """One period of a periodic motion, as plain per-collision data (dimensionless).

    Build it with :meth:`from_arrays`, :meth:`from_impacts` or :meth:`from_orbit`
    (which check that the intervals add up to the period).

    Attributes
    ----------
    gamma : float
        Γ (dimensionless).
    period : int
        Period of the motion in plate cycles n (T_p = n T).
    phase : ndarray
        Impact phases mod 2π, rad, in time order.
    v_ball : ndarray
        V⁻ per collision, g/ω.
    v_plate : ndarray
        u per collision, g/ω.
    interval : ndarray
        Time from each collision to the next one (cyclically; the last to the
        first of the next period), rad of plate phase: the stick after the
        collision plus the following flight.  Sums to 2π n.
    stuck : ndarray of bool
        True where the ball ends at rest on the plate after the collision (a stick,
        or a chatter's accumulation).
    restitution : float, default 0
        Ball-plate restitution of the motion (0: the paper's ball).
    """

    gamma: float
    period: int
    phase: np.ndarray
    v_ball: np.ndarray
    v_plate: np.ndarray
    interval: np.ndarray
    stuck: np.ndarray
    restitution: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "gamma", check_gamma("gamma", self.gamma))
        object.__setattr__(self, "period", check_positive_int("period", self.period))
        arrs = {}
        for name in ("phase", "v_ball", "v_plate", "interval"):
            a = np.atleast_1d(np.asarray(getattr(self, name), dtype=float))
            if a.ndim != 1 or not np.all(np.isfinite(a)):
                raise ParameterError(name, getattr(self, name), "must be a 1-D array of finite numbers")
            arrs[name] = a
        stuck = np.atleast_1d(np.asarray(self.stuck, dtype=bool))
        k = arrs["phase"].shape[0]
        if k == 0:
            raise ParameterError("phase", self.phase, "a cycle needs at least one collision")
        for name, a in list(arrs.items()) + [("stuck", stuck)]:
            if a.shape[0] != k:
                raise ParameterError(name, getattr(self, name), f"must have {k} entries (one per collision)")
        if np.any(arrs["interval"] <= 0.0):
            raise ParameterError("interval", self.interval, "every interval between collisions must be > 0")
        total = float(np.sum(arrs["interval"]))
        if abs(total - TWO_PI * self.period) > PERIOD_CLOSURE_TOL * max(1, self.period):
            raise ParameterError(
                "interval",
                self.interval,
                f"intervals add up to {total!r} rad, not 2π·period = {TWO_PI * self.period!r} rad",
            )
        for name, a in arrs.items():
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        stuck.setflags(write=False)
        object.__setattr__(self, "stuck", stuck)

    @property
    def n_collisions(self) -> int:
        """Collisions per period."""
        return int(self.phase.shape[0])

    @property
    def v_rel(self) -> np.ndarray:
        """V⁻ − u per collision, g/ω (≤ 0)."""
        return self.v_ball - self.v_plate

    @classmethod
    def from_arrays(cls, *, gamma, period, phase, v_ball, v_plate, flight, stick, stuck=None):
        """Build from per-collision arrays.

        Parameters
        ----------
        gamma : float
        period : int
            Motion period n, plate cycles.
        phase, v_ball, v_plate : array
            rad, g/ω, g/ω.
        flight : array
            Duration of the flight that *ends* at each collision, rad.
        stick : array
            Time stuck to the plate *after* each collision, rad (0 if it left at once).
        stuck : array of bool, optional
            Default: ``stick > 0``.
        """
        flight = np.atleast_1d(np.asarray(flight, dtype=float))
        stick = np.atleast_1d(np.asarray(stick, dtype=float))
        if flight.shape != stick.shape:
            raise ParameterError("flight", flight, "flight and stick must have one entry per collision")
        if stuck is None:
            stuck = stick > 0.0
        # the interval after collision k is its stick plus the flight that ends at k+1
        interval = stick + np.roll(flight, -1)
        return cls(gamma=gamma, period=period, phase=phase, v_ball=v_ball, v_plate=v_plate,
                   interval=interval, stuck=stuck)

    @classmethod
    def from_impacts(cls, impacts, *, gamma: float, period: int, restitution: float = 0.0):
        """Build from :class:`dynsys.model.records.ImpactRecords` covering exactly one period.

        Intervals are taken from the accurately reduced (cycle, phase) pairs,
        the last one closing the period: ``t₁ + 2π n − t_K``.
        """
        period = check_positive_int("period", period)
        k = len(impacts)
        if k == 0:
            raise ParameterError("impacts", impacts, "no impacts: cannot build a cycle")
        cyc = np.asarray(impacts.cycle, dtype=np.int64)
        ph = np.asarray(impacts.phase, dtype=float)
        interval = np.empty(k)
        interval[:-1] = (cyc[1:] - cyc[:-1]) * TWO_PI + (ph[1:] - ph[:-1])
        interval[-1] = (cyc[0] + period - cyc[-1]) * TWO_PI + (ph[0] - ph[-1])
        return cls(gamma=gamma, period=period, phase=ph, v_ball=impacts.v_ball, v_plate=impacts.v_plate,
                   interval=interval, stuck=impacts.stuck, restitution=restitution)

    @classmethod
    def from_orbit(cls, orbit):
        """Build from a converged ``dynsys.orbits.returnmap.PeriodicOrbit`` (one period of impacts)."""
        if not getattr(orbit, "converged", False):
            raise ParameterError("orbit", getattr(orbit, "message", orbit),
                                 "the periodic orbit did not converge: no cycle to build")
        return cls.from_impacts(orbit.impacts, gamma=orbit.gamma, period=int(orbit.period),
                                restitution=orbit.effects.restitution)


@dataclasses.dataclass(frozen=True, kw_only=True)
class PowerInput:
    """Energy input over one period of a periodic motion, per grain (SI).

    Attributes
    ----------
    gamma : float
    energy_model : str
    period_s : float
        Motion period T_p = n/f, s.
    delta_E_J : ndarray
        Energy given to one grain at each collision, J.
    v_ball_m_s, v_plate_m_s : ndarray
        V⁻ and u per collision, m/s.
    total_J : float
        Σ ΔE over the period, J.
    power_W : float
        Mean power input per grain P = Σ ΔE / T_p, W (the paper's P, Fig. 3(a)).
    """

    gamma: float
    energy_model: str
    period_s: float
    delta_E_J: np.ndarray
    v_ball_m_s: np.ndarray
    v_plate_m_s: np.ndarray
    total_J: float
    power_W: float


def mean_power(
    cycle: CollisionCycle,
    *,
    drive: Drive | None = None,
    grains: Grains = PAPER_GRAINS,
    energy_model: str = DEFAULT_ENERGY_MODEL,
) -> PowerInput:
    """Mean power input per grain P for a periodic motion (Fig. 3(a)), W.

    P = (1/T_p) Σ_k ΔE_k with T_p = n T the motion period and ΔE_k the energy
    per grain of collision k (Eq. (6)/(13) or dissipated, see module docstring).

    Parameters
    ----------
    cycle : CollisionCycle
        One period of the motion (dimensionless).
    drive : Drive, optional
        Sets f and g (the SI scales); default :func:`dynsys.config.params.paper_drive` at
        ``cycle.gamma`` (f = 20 Hz, g = 9.80665 m/s²).
    grains : Grains, default :data:`dynsys.config.params.PAPER_GRAINS`
        Only the grain mass m (kg) is used here.
    energy_model : {"dissipated", "paper-eq6"}

    Returns
    -------
    PowerInput
    """
    drive = _drive_for(cycle.gamma, drive)
    check_choice("energy_model", energy_model, ENERGY_MODELS)
    v_b = drive.velocity_to_si(cycle.v_ball)
    v_p = drive.velocity_to_si(cycle.v_plate)
    dE = np.atleast_1d(collision_energy(v_b, v_p, m=grains.m, energy_model=energy_model,
                                        restitution=cycle.restitution, at_rest=cycle.stuck))
    period_s = cycle.period * drive.period_s
    total = float(math.fsum(dE))
    return PowerInput(gamma=cycle.gamma, energy_model=energy_model, period_s=period_s, delta_E_J=dE,
                      v_ball_m_s=np.atleast_1d(v_b), v_plate_m_s=np.atleast_1d(v_p), total_J=total,
                      power_W=total / period_s)


def _drive_for(gamma: float, drive: Drive | None) -> Drive:
    if drive is None:
        return paper_drive(gamma)
    if not isinstance(drive, Drive):
        raise ParameterError("drive", drive, "must be a dynsys.Drive")
    if drive.gamma != gamma:
        raise ParameterError("drive", drive, f"drive.gamma={drive.gamma!r} differs from the cycle's Γ={gamma!r}")
    return drive


# ---------------------------------------------------------------------------
# long runs (no periodic orbit: chaos, slow transients)


@dataclasses.dataclass(frozen=True, kw_only=True)
class RunPower:
    """Time-averaged energy input along a recorded run (any motion, periodic or not).

    Attributes
    ----------
    gamma : float
    energy_model : str
    n_collisions : int
        Collisions counted.
    duration_s : float
        Time from the first recorded impact to the last, s.
    total_J : float
        Σ ΔE over the impacts after the first, J per grain.
    power_W : float
        total_J / duration_s, W per grain.
    delta_E_J : ndarray
        ΔE per recorded impact, J.
    interval_s : ndarray
        Time from each impact to the next, s (one fewer than impacts).
    """

    gamma: float
    energy_model: str
    n_collisions: int
    duration_s: float
    total_J: float
    power_W: float
    delta_E_J: np.ndarray
    interval_s: np.ndarray


def run_mean_power(
    impacts,
    *,
    gamma: float,
    drive: Drive | None = None,
    grains: Grains = PAPER_GRAINS,
    energy_model: str = DEFAULT_ENERGY_MODEL,
    restitution: float = 0.0,
) -> RunPower:
    """Time-averaged power input per grain along a run, W.

    P = Σ_{i=2..N} ΔE_i / (t_N − t_1): the energy of the impacts that end the
    N − 1 recorded intervals, over their total duration.  For a periodic motion
    sampled over whole periods this equals :func:`mean_power`; for chaotic
    motion it is the ergodic average (converging like 1/√N).

    Parameters
    ----------
    impacts : ImpactRecords
        At least two impacts (time-ordered, as from :func:`dynsys.simulate`); with
        r > 0 every exact hop of a chatter is one, and the one that ends at rest
        dissipates what is left.
    gamma : float
    drive, grains, energy_model
        As in :func:`mean_power`.
    restitution : float, default 0
        The run's ball-plate restitution (its engine's ``effects.restitution``).
    """
    gamma = check_gamma("gamma", gamma)
    drive = _drive_for(gamma, drive)
    if len(impacts) < 2:
        raise ParameterError("impacts", len(impacts), "need at least two impacts to average over time")
    v_b = drive.velocity_to_si(np.asarray(impacts.v_ball))
    v_p = drive.velocity_to_si(np.asarray(impacts.v_plate))
    dE = collision_energy(v_b, v_p, m=grains.m, energy_model=energy_model, restitution=restitution,
                          at_rest=impacts.stuck)
    cyc = np.asarray(impacts.cycle, dtype=np.int64)
    ph = np.asarray(impacts.phase, dtype=float)
    d_tau = (cyc[1:] - cyc[:-1]) * TWO_PI + (ph[1:] - ph[:-1])
    interval_s = drive.time_to_si(d_tau)
    duration = float(math.fsum(interval_s))
    total = float(math.fsum(dE[1:]))
    return RunPower(gamma=gamma, energy_model=energy_model, n_collisions=len(impacts) - 1,
                    duration_s=duration, total_J=total, power_W=total / duration,
                    delta_E_J=np.asarray(dE), interval_s=interval_s)


CYCLE_SEARCH_TOL = 1e-10
"""Phase tolerance (rad) for :func:`cycle_from_run` to call a run periodic."""


def cycle_from_run(impacts, *, gamma: float, max_collisions: int = 64, tol: float = CYCLE_SEARCH_TOL):
    """The shortest period of a run that has settled on a periodic motion.

    An independent alternative to the Newton solve of ``dynsys.orbits.returnmap``
    (used in tests and as a fallback): looks for the smallest K such that the
    last K impacts repeat the K before them (phases within ``tol`` rad, same
    sticking pattern, whole number of cycles apart).

    Parameters
    ----------
    impacts : ImpactRecords
        A run after its transient; needs at least 2K impacts.
    gamma : float
    max_collisions : int, default 64
        Largest K tried (the bound of the search).
    tol : float, default :data:`CYCLE_SEARCH_TOL` (1e-10 rad)

    Returns
    -------
    CollisionCycle or None
        The last K impacts as a cycle (ending, if possible, with a sticking
        collision), or None if no period ≤ ``max_collisions`` was found.
    """
    gamma = check_gamma("gamma", gamma)
    max_collisions = check_positive_int("max_collisions", max_collisions)
    n = len(impacts)
    ph = np.asarray(impacts.phase)
    st = np.asarray(impacts.stuck)
    cyc = np.asarray(impacts.cycle)
    for K in range(1, min(max_collisions, n // 2) + 1):
        a, b = slice(n - 2 * K, n - K), slice(n - K, n)
        d = np.abs(ph[b] - ph[a])
        d = np.minimum(d, TWO_PI - d)
        if np.all(d <= tol) and np.array_equal(st[a], st[b]):
            period = int(cyc[n - 1] - cyc[n - 1 - K])
            if period < 1:
                continue
            seg = impacts[n - K:n]
            # rotate so that a sticking collision comes last (the paper's order)
            if np.any(seg.stuck) and not seg.stuck[-1]:
                last = int(np.nonzero(seg.stuck)[0][-1])
                seg = impacts[n - 2 * K + last + 1:n - K + last + 1]
            return CollisionCycle.from_impacts(seg, gamma=gamma, period=period)
    return None


# ---------------------------------------------------------------------------
# everything at one Γ: orbit, case, P, E₀ (the API behind `dynsys energy`)

FALLBACK_IMPACTS = 20000
"""Impacts of the long run used for time averages when no periodic orbit is found.

Chaotic averages converge like 1/√N: 2e4 impacts give P to ~1 % (≈ 0.3 s of run)."""

FALLBACK_TRANSIENT = 1000
"""Impacts discarded before the time average of a non-periodic run."""


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class EnergyReport(Result):
    """Energy input and temperature at one Γ (per grain, SI).

    Attributes
    ----------
    gamma : float
    method : str
        ``"periodic-orbit"`` (one period of the attracting orbit from
        ``dynsys.orbits.returnmap.find_orbit``) or ``"time-average"`` (no periodic orbit
        found: averages over a long run, labelled as such everywhere).
    message : str
    case : str
        Paper case "I"-"IV" or "other" (``dynsys.orbits.classification``).
    signature : str
        ``"<n>T:<pattern>"`` or ``"not-converged"``.
    period : int or None
        Motion period in plate cycles.
    drive : Drive
    grains : Grains
    energy_model : str
    haff_gamma : float
    power : PowerInput or RunPower
    power_W : float
        Mean power input per grain P, W.
    temperature_J : float
        E₀ from the self-consistent thermal cycle (or the thermal history along
        the run for ``"time-average"``), J per grain.
    thermal : ThermalCycle or ThermalHistory
    paper : PaperTemperature or None
        E₀ from the paper's equation for the case (None for "time-average").
    asymptotic_temperature_J : float
        λ → 0 asymptote of E₀ (:func:`dynsys.physics.thermal.asymptotic_temperature`), J
        (NaN for "time-average").
    cycle : CollisionCycle or None
    engine : str
        The engine whose numbers these are.
    effects : Effects or None
        The model (None: the paper's).
    status : Status
        ``COMPLETED`` (P and E₀ are finite numbers); ``TIME_LIMIT`` (the budget
        ``max_seconds`` ended the work: a time average over the collisions recorded
        until then, or NaN if there were too few); ``RUN_FAILED`` (no periodic orbit
        and the long run failed: NaN); ``FAILED`` (P or E₀ is not a finite number).
        The message says why.
    """

    gamma: float
    method: str
    message: str
    case: str
    signature: str
    period: int | None
    drive: Drive
    grains: Grains
    energy_model: str
    haff_gamma: float
    power: object
    power_W: float
    temperature_J: float
    thermal: object
    paper: object
    asymptotic_temperature_J: float
    cycle: CollisionCycle | None
    engine: str = ""
    effects: object = None
    status: Status = Status.COMPLETED

    def __post_init__(self):
        object.__setattr__(self, "status", Status(self.status))

    _figure = "dynsys.explore.plot:energy_cycle"
    _fields = {"power": Tagged(), "thermal": Tagged(), "paper": Tagged(), "cycle": Tagged(),
               "drive": Record(Drive), "grains": Record(Grains),
               "effects": Optional(Record("dynsys.config.effects:Effects"))}

    @classmethod
    def from_dict(cls, d: dict) -> "EnergyReport":
        """The report back from :meth:`to_dict` (its ``power``, ``thermal``, ``paper`` and
        ``cycle`` records with their types), equal field by field; views (``parameters``,
        ``collisions``, ``units``, ...) are not read."""
        return record_from_dict(cls, d)

    def to_xarray(self):
        """The collisions of one period (a time average: its per-impact ΔE) as an
        ``xarray.Dataset``; P, E₀, case, signature, method, engine, effects and status as
        attributes (CF units)."""
        from dynsys.results import dataset

        variables, coords = {}, {}
        if self.periodic and self.cycle is not None:
            c = self.cycle
            variables = {"phase": (("collision",), c.phase, "rad", "impact phase mod 2π"),
                         "delta_E_J": (("collision",), np.asarray(self.power.delta_E_J), "J",
                                       "energy the collision takes from the plate, per grain"),
                         "interval_s": (("collision",), self.drive.time_to_si(c.interval), "s",
                                        "time to the next collision"),
                         "stuck": (("collision",), c.stuck, "1", "the ball sticks after the collision")}
            coords = {"collision": (("collision",), np.arange(c.n_collisions), "1", "collision of the period")}
        elif self.power is not None and hasattr(self.power, "delta_E_J"):
            variables = {"delta_E_J": (("collision",), np.asarray(self.power.delta_E_J), "J",
                                       "energy the collision takes from the plate, per grain")}
        return dataset(variables, coords=coords, record=self, attrs={
            "gamma": self.gamma, "method": self.method, "case": self.case, "signature": self.signature,
            "period": self.period or 0, "power_W": self.power_W, "power_W_units": "W per grain",
            "temperature_J": self.temperature_J, "temperature_J_units": "J per grain",
            "energy_model": self.energy_model, "drive": self.drive.to_dict(), "grains": self.grains.to_dict()})

    @property
    def ok(self) -> bool:
        """True if P and E₀ were computed (:attr:`Status.COMPLETED`)."""
        return self.status == Status.COMPLETED

    @property
    def periodic(self) -> bool:
        return self.method == "periodic-orbit"

    def __repr__(self) -> str:
        msg = f", message={self.message[:120] + ('…' if len(self.message) > 120 else '')!r}" if self.message else ""
        return (f"EnergyReport(status={self.status!s}, gamma={self.gamma!r}, method={self.method!r}, "
                f"signature={self.signature!r}, case={self.case!r}, power_W={self.power_W:.6g}, "
                f"temperature_J={self.temperature_J:.6g}, energy_model={self.energy_model!r}{msg})")

    def collisions(self) -> list[dict]:
        """Per collision of one period (empty for a time average): phase (rad), ΔE (J), v₀ (m/s), …"""
        if not self.periodic:
            return []
        c, p, th = self.cycle, self.power, self.thermal
        return [
            {
                "phase": float(c.phase[k]),
                "delta_E_J": float(p.delta_E_J[k]),
                "v0_m_s": float(th.v_plus_m_s[k]),
                "v_before_m_s": float(th.v_minus_m_s[k]),
                "v_ball_m_s": float(p.v_ball_m_s[k]),
                "v_plate_m_s": float(p.v_plate_m_s[k]),
                "sticks": bool(c.stuck[k]),
                "interval_s": float(self.drive.time_to_si(c.interval[k])),
            }
            for k in range(c.n_collisions)
        ]

    def to_dict(self) -> dict:
        """JSON-ready dictionary (keys carry their units)."""
        d = {
            "gamma": self.gamma,
            "status": self.status.value,
            "method": self.method,
            "message": self.message,
            "case": self.case,
            "signature": self.signature,
            "period": self.period,
            "energy_model": self.energy_model,
            "parameters": {
                "f_hz": self.drive.frequency_hz,
                "g_m_s2": self.drive.g,
                "e": self.grains.e,
                "lambda_m": self.grains.lam,
                "m_kg": self.grains.m,
                "haff_gamma": self.haff_gamma,
                "amplitude_m": self.drive.amplitude_m,
            },
            "power_W": self.power_W,
            "temperature_J": self.temperature_J,
            "asymptotic_temperature_J": self.asymptotic_temperature_J,
            "paper_temperature": None if self.paper is None else {
                "equation": self.paper.equation, "applicable": self.paper.applicable,
                "v0_m_s": self.paper.v0_m_s, "temperature_J": self.paper.temperature_J,
                "message": self.paper.message},
            "collisions": self.collisions(),
            "engine": self.engine,
            "effects": None if self.effects is None else self.effects.to_dict(),
            "units": {"gamma": "1", "phase": "rad (ωt mod 2π)", "period": "plate cycles T = 1/f",
                      "power_W": "W per grain", "temperature_J": "J per grain", "delta_E_J": "J per grain",
                      "v0_m_s": "m/s", "interval_s": "s"},
        }
        if not self.periodic:
            d["time_average"] = None if self.power is None else {
                "n_collisions": self.power.n_collisions, "duration_s": self.power.duration_s}
        # the record itself (EnergyReport.from_dict), beside the views above
        d.update({"drive": self.drive.to_dict(), "grains": self.grains.to_dict(), "haff_gamma": self.haff_gamma,
                  "power": tagged(self.power), "thermal": tagged(self.thermal), "paper": tagged(self.paper),
                  "cycle": tagged(self.cycle)})
        return d


def energy_report(
    gamma: float,
    *,
    drive: Drive | None = None,
    grains: Grains = PAPER_GRAINS,
    energy_model: str = DEFAULT_ENERGY_MODEL,
    haff_gamma: float | None = None,
    orbit=None,
    fallback_impacts: int = FALLBACK_IMPACTS,
    frequency_hz: float | None = None,
    engine=None,
    impact_law=None,
    effects=None,
    max_seconds=None,
    **find_orbit_kw,
) -> EnergyReport:
    """P and E₀ at one Γ: find the attracting orbit, classify it, compute P and E₀ (per grain, SI).

    Parameters
    ----------
    gamma : float
        Γ > 1.
    drive : Drive, optional
        f and g; default the paper's (f = 20 Hz, g = 9.80665 m/s²).
    grains : Grains, default :data:`dynsys.config.params.PAPER_GRAINS`
    energy_model : {"dissipated", "paper-eq6"}, default :data:`DEFAULT_ENERGY_MODEL`
    haff_gamma : float, default :data:`dynsys.physics.thermal.HAFF_GAMMA` (1)
    orbit : PeriodicOrbit, optional
        Use this orbit instead of calling ``find_orbit``.
    fallback_impacts : int, default :data:`FALLBACK_IMPACTS`
        Length of the run averaged over when no periodic orbit is found.
    frequency_hz : float, optional
        Drive frequency f (Hz), a shorthand for ``drive=Drive(gamma=gamma,
        frequency_hz=f)``; not together with ``drive``.
    engine, impact_law : optional
        Engine and impact law of the orbit search and of the fallback run
        (:func:`dynsys.orbits.returnmap.find_orbit`; default the kernel and the
        paper's inelastic impact).
    effects : Effects, optional
        The model (restitution, drag; default the paper's): the orbit, the fallback
        run and the energies are the model's (module docstring).
    max_seconds : float, Budget or None, default None
        Wall-clock budget of the whole report (:mod:`dynsys._budget`; None: no
        limit), shared by the orbit search (when it takes one) and the fallback
        run; when it ends the work the report says so (``status`` TIME_LIMIT).
        The fallback run's length is checked against it before anything starts.
    **find_orbit_kw
        Passed to :func:`dynsys.orbits.returnmap.find_orbit`.

    Returns
    -------
    EnergyReport
        With a ``status`` (:class:`EnergyReport`): a failure is a status and a
        message with NaN numbers, not an exception.
    """
    from dynsys._budget import accepts_budget, as_budget
    from dynsys._limits import check_engine_gamma, check_run_length
    from dynsys.physics import thermal
    from dynsys.orbits.classification import classify
    from dynsys.orbits.returnmap import find_orbit

    gamma = check_gamma("gamma", gamma)
    if frequency_hz is not None:
        if drive is not None:
            raise ParameterError("frequency_hz", frequency_hz, "give either drive or frequency_hz, not both")
        drive = Drive(gamma=gamma, frequency_hz=frequency_hz)
    drive = _drive_for(gamma, drive)
    check_choice("energy_model", energy_model, ENERGY_MODELS)
    haff_gamma = thermal.HAFF_GAMMA if haff_gamma is None else check_positive("haff_gamma", haff_gamma)
    fallback_impacts = check_positive_int("fallback_impacts", fallback_impacts)
    budget = as_budget(max_seconds)
    fb_engine = getattr(engine, "name", engine) or "kernel"
    check_engine_gamma("gamma", gamma, str(fb_engine))  # the orbit search and the fallback run
    check_run_length("fallback_impacts", fallback_impacts, engine=str(fb_engine),
                     impacts=fallback_impacts + FALLBACK_TRANSIENT, records=fallback_impacts + FALLBACK_TRANSIENT,
                     budget=budget, what="the time-average run used when no periodic orbit is found")
    _check_energy_scale(drive, grains)
    _check_thermal_scale(grains, haff_gamma)
    if orbit is None:
        if budget.limited and accepts_budget(find_orbit):
            find_orbit_kw["max_seconds"] = budget
        orbit = find_orbit(gamma, engine=engine, impact_law=impact_law, effects=effects, **find_orbit_kw)
    elif getattr(orbit, "gamma", None) != gamma:
        raise ParameterError("orbit", orbit, f"orbit.gamma differs from gamma={gamma!r}")
    r = orbit.effects.restitution
    if r and energy_model != "dissipated":
        raise ParameterError("energy_model", energy_model, "is Eq. (6) of the completely inelastic ball (r = 0); "
                                                           "with restitution use 'dissipated'")
    cls = classify(orbit)
    common = dict(gamma=gamma, drive=drive, grains=grains, energy_model=energy_model, haff_gamma=haff_gamma,
                  engine=orbit.engine, effects=orbit.effects)
    if orbit.converged:
        cyc = CollisionCycle.from_orbit(orbit)
        pw = mean_power(cyc, drive=drive, grains=grains, energy_model=energy_model)
        dt = drive.time_to_si(cyc.interval)
        th = thermal.thermal_cycle(pw.delta_E_J, dt, grains=grains, haff_gamma=haff_gamma)
        paper = thermal.paper_temperature(cls.case, delta_E_J=pw.delta_E_J, interval_s=dt, stuck=cyc.stuck,
                                          plate_period_s=drive.period_s, grains=grains, haff_gamma=haff_gamma)
        asym = thermal.asymptotic_temperature(pw.delta_E_J, pw.period_s, grains=grains, haff_gamma=haff_gamma)
        msg = f"{orbit.message}; thermal cycle: {th.message}"
        status, msg = _finite_status(Status.COMPLETED, msg, pw.power_W, th.temperature_J)
        return EnergyReport(method="periodic-orbit", message=msg, case=cls.case, signature=cls.signature,
                            period=int(orbit.period), power=pw, power_W=pw.power_W, temperature_J=th.temperature_J,
                            thermal=th, paper=paper, asymptotic_temperature_J=asym, cycle=cyc, status=status,
                            **common)
    from dynsys.orbits.returnmap import _as_start, mapper

    failed = dict(method="time-average", case=cls.case, signature=cls.signature, period=None, power=None,
                  power_W=math.nan, temperature_J=math.nan, thermal=None, paper=None,
                  asymptotic_temperature_J=math.nan, cycle=None, **common)
    if budget.expired():
        return EnergyReport(status=Status.TIME_LIMIT, message=f"{orbit.message}; " + budget.message(
            "no periodic orbit, and no time left for the time-average run"), **failed)
    from dynsys.engines.engine import run_within

    # the model's map (engine built for the orbit's effects, the call's law), run within the budget
    mp = mapper(engine if engine is not None else orbit.engine, impact_law, orbit.effects)
    res = run_within(mp.engine, gamma, budget, n_impacts=fallback_impacts, transient=FALLBACK_TRANSIENT,
                     start=_as_start(find_orbit_kw.get("start")), **mp._kw)
    timed_out = res.status == Status.TIME_LIMIT and res.bound_reached == "seconds"
    if len(res.impacts) < MIN_AVERAGE_IMPACTS or not (res.ok or timed_out):
        status = Status.TIME_LIMIT if timed_out else Status.RUN_FAILED
        return EnergyReport(status=status, message=f"{orbit.message}; no periodic orbit, and the time-average run "
                            f"{'ran out of time' if timed_out else 'failed'} after {len(res.impacts)} recorded "
                            f"impacts: {res.message}", **failed)
    rp = run_mean_power(res.impacts, gamma=gamma, drive=drive, grains=grains, energy_model=energy_model,
                        restitution=r)
    # impact i warms the sphere, which then cools for the interval to impact i+1
    hist = thermal.thermal_history(rp.delta_E_J[:-1], rp.interval_s, grains=grains, haff_gamma=haff_gamma,
                                   transient=10)
    msg = (f"{orbit.message}; P and E₀ are time averages over {rp.n_collisions} collisions "
           f"({rp.duration_s:.4g} s) after {FALLBACK_TRANSIENT} transient impacts")
    status = Status.COMPLETED
    if timed_out:
        status = Status.TIME_LIMIT
        msg += f" (of {fallback_impacts} asked for: {res.message})"
    status, msg = _finite_status(status, msg, rp.power_W, hist.temperature_J)
    return EnergyReport(method="time-average", message=msg, case=cls.case, signature=cls.signature, period=None,
                        power=rp, power_W=rp.power_W, temperature_J=hist.temperature_J, thermal=hist, paper=None,
                        asymptotic_temperature_J=math.nan, cycle=None, status=status, **common)


MIN_AVERAGE_IMPACTS: int = 12
"""Fewest recorded impacts a time average is taken over (the thermal history drops
its first 10); a run stopped by the budget with fewer gives NaN and TIME_LIMIT."""


def _finite_status(status: Status, message: str, power_W: float, temperature_J: float):
    """``FAILED`` with the reason when P or E₀ is not a finite number, else ``status``."""
    if math.isfinite(power_W) and math.isfinite(temperature_J):
        return status, message
    bad = " and ".join(n for n, x in (("P", power_W), ("E0", temperature_J)) if not math.isfinite(x))
    return Status.FAILED, f"{message}; {bad} is not a finite number"


def _check_thermal_scale(grains, haff_gamma) -> None:
    """Refuse a λ whose thermal balance overflows (or underflows) a double.

    The time-averaged energy of the Haff cycle carries the factor ``(λ/a)²`` with the
    cooling coefficient ``a = (1-e²)γ/λ`` (``dynsys.physics.thermal``), i.e.
    ``λ⁴/((1-e²)γ)²`` m⁴; it must stay below sqrt(largest double) so that its
    products with speeds and times do not overflow.
    """
    from dynsys.physics.thermal import cooling_rate

    a = cooling_rate(grains, haff_gamma)
    limit, floor = math.sqrt(sys.float_info.max), math.sqrt(sys.float_info.min)
    ratio = grains.lam / a if 0 < a < math.inf else (math.inf if a <= 0 else 0.0)
    if not (floor < ratio * ratio < limit):
        c = (1.0 - grains.e * grains.e) * haff_gamma
        k = c * c  # (not c ** 2: float ** raises OverflowError where * gives inf)
        if not (floor < k < limit):  # the cooling constant itself, not λ
            raise ParameterError("haff_gamma", haff_gamma,
                                 f"the Haff cooling constant ((1-e²)γ)² = {k:.3g} (e = {grains.e:g}) leaves "
                                 f"[{floor:.2g}, {limit:.2g}]: the thermal balance cannot be computed in doubles")
        lam_min, lam_max = (floor * k) ** 0.25, (limit * k) ** 0.25
        raise ParameterError("lam", grains.lam,
                             f"the thermal balance's scale (λ/a)² with a = (1-e²)γ/λ = {a:.3g} 1/m "
                             f"{'overflows' if ratio * ratio >= limit else 'underflows'} a double; with e = "
                             f"{grains.e:g} and γ = {haff_gamma:g} λ must lie in ({lam_min:.3g}, {lam_max:.3g}) m")


def _check_energy_scale(drive: Drive, grains: Grains) -> None:
    """Refuse a grain mass whose collision energies m (Γ g/ω)² would overflow or vanish.

    The largest energy per collision is of order (m/2)(2Γ g/ω)² (relative speeds up to
    ~2Γ g/ω); it must be a normal double, and so must its square root's products with
    the thermal cycle's rates: the bound is :data:`dynsys.config.params.SCALE_RANGE`.
    """
    from dynsys.config.params import SCALE_RANGE

    lo, hi = SCALE_RANGE
    u = 2.0 * drive.gamma * drive.velocity_scale_m_s
    e = 0.5 * grains.m * u * u
    if not (lo <= e <= hi):
        raise ParameterError("m", grains.m,
                             f"the collision energy scale (m/2)(2Γ g/ω)² = {e:.3g} J must lie in [{lo:.2g}, "
                             f"{hi:.2g}] (dynsys.config.params.SCALE_RANGE) so that P and E₀ stay finite")
