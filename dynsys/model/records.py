"""Result objects of a run: impact records, trajectories, status.

Units: phases and times in rad of plate phase (tau = ω t), velocities in g/ω,
lengths in g/ω².  Convert with :class:`dynsys.config.params.Drive`.
"""

from __future__ import annotations

import dataclasses
import enum

import numpy as np

__all__ = ["Status", "Start", "ImpactRecords", "Trajectory", "RunResult"]


class Status(str, enum.Enum):
    """How a run ended."""

    COMPLETED = "completed"
    """All requested impacts were recorded."""
    TIME_LIMIT = "time_limit"
    """The bound on plate cycles was reached first."""
    FAILED = "failed"
    """The integrator or the landing solve failed; see the message."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class Start:
    """Initial condition of a run.

    Parameters
    ----------
    phase : float, default 0.0
        Initial plate phase tau0, rad.
    height : float or None, default None
        Ball height above the plate (the gap), g/ω².  ``None`` (or 0 with
        ``velocity`` 0) puts the ball at rest on the plate.
    velocity : float, default 0.0
        Ball velocity relative to the plate, g/ω (ignored for a ball at rest).
    """

    phase: float = 0.0
    height: float | None = None
    velocity: float = 0.0

    def __post_init__(self):
        from dynsys._validate import ParameterError, check_finite, check_nonnegative

        object.__setattr__(self, "phase", check_finite("phase", self.phase))
        if self.height is not None:
            try:
                h = check_nonnegative("height", self.height)
            except ParameterError as exc:
                raise ParameterError(
                    "height", self.height, "must be >= 0 (the ball cannot start below the plate)"
                ) from exc
            object.__setattr__(self, "height", h)
        object.__setattr__(self, "velocity", check_finite("velocity", self.velocity))

    @property
    def on_plate(self) -> bool:
        """True if the ball starts in contact with the plate, at rest relative to it."""
        return self.height is None or (self.height == 0.0 and self.velocity == 0.0)


_FIELDS = (
    "time",
    "cycle",
    "phase",
    "v_ball",
    "v_plate",
    "v_rel",
    "stuck",
    "stick_duration",
    "takeoff_time",
    "takeoff_phase",
    "flight_duration",
)


@dataclasses.dataclass(frozen=True)
class ImpactRecords:
    """One entry per impact, as numpy arrays of equal length.

    Attributes
    ----------
    time : float64
        Impact instant tau = 2π·cycle + phase, rad.
    cycle : int64
        Plate cycle index of the impact (floor(tau / 2π)).
    phase : float64
        Impact phase mod 2π, rad.  Accurate to double precision at any cycle
        (computed from the reduced integrator time, not from ``time``).
    v_ball : float64
        Ball velocity just before impact V⁻, g/ω (Eq. (4)/(11)).
    v_plate : float64
        Plate velocity u at impact, g/ω (Eq. (5)/(12)).
    v_rel : float64
        Relative velocity V⁻ - u (<= 0), g/ω.
    stuck : bool
        True if the ball stuck to the plate after this impact; False for an
        *instantaneous* collision (left at once, with velocity u).
    stick_duration : float64
        Time spent stuck after the impact, rad (0 for instantaneous).
    takeoff_time : float64
        Absolute phase of the departure that follows, rad (= ``time`` for an
        instantaneous collision).  NaN if the run ended before it.
    takeoff_phase : float64
        ``takeoff_time`` mod 2π, rad.
    flight_duration : float64
        Length of the flight that ended at this impact, rad (NaN for the first
        impact if the run did not start with a departure).
    """

    time: np.ndarray
    cycle: np.ndarray
    phase: np.ndarray
    v_ball: np.ndarray
    v_plate: np.ndarray
    v_rel: np.ndarray
    stuck: np.ndarray
    stick_duration: np.ndarray
    takeoff_time: np.ndarray
    takeoff_phase: np.ndarray
    flight_duration: np.ndarray

    def __len__(self) -> int:
        return int(self.time.shape[0])

    def __getitem__(self, idx) -> "ImpactRecords":
        return ImpactRecords(*(getattr(self, f)[idx] for f in _FIELDS))

    @classmethod
    def empty(cls) -> "ImpactRecords":
        f = np.zeros(0)
        return cls(f, np.zeros(0, dtype=np.int64), f, f, f, f, np.zeros(0, dtype=bool), f, f, f, f)

    @classmethod
    def fields(cls) -> tuple[str, ...]:
        return _FIELDS

    def to_dict(self) -> dict:
        """Plain lists (JSON-ready)."""
        return {f: getattr(self, f).tolist() for f in _FIELDS}


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """Dense samples of ball and plate, only computed when asked for.

    Attributes
    ----------
    time : float64
        Sample instants, rad.
    ball_position, plate_position : float64
        Heights, g/ω².
    ball_velocity, plate_velocity : float64
        Velocities, g/ω.
    gap : float64
        ``ball_position - plate_position`` as integrated (relative
        coordinates), g/ω²; the accurate way to check penetration.
    """

    time: np.ndarray
    ball_position: np.ndarray
    ball_velocity: np.ndarray
    plate_position: np.ndarray
    plate_velocity: np.ndarray
    gap: np.ndarray


@dataclasses.dataclass(frozen=True)
class RunResult:
    """Outcome of a bounded run.

    Attributes
    ----------
    status : Status
    message : str
        Human-readable explanation (always set when status is not COMPLETED).
    gamma : float
        Γ of the run.
    impacts : ImpactRecords
        Recorded impacts (after the transient).
    transient : int
        Number of impacts discarded before recording.
    trajectory : Trajectory or None
        Dense samples, if requested.
    engine : str
        Which engine produced the run ("heyoka" or "closed-form").
    cycles : float
        Plate cycles integrated.
    """

    status: Status
    message: str
    gamma: float
    impacts: ImpactRecords
    transient: int = 0
    trajectory: Trajectory | None = None
    engine: str = ""
    cycles: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status == Status.COMPLETED
