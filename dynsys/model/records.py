"""Result objects of a run: impact records, trajectories, status.

Units: phases and times in rad of plate phase (tau = ω t), velocities in g/ω,
lengths in g/ω².  Convert with :class:`dynsys.config.params.Drive`.
"""

from __future__ import annotations

import dataclasses
import enum

import numpy as np

from dynsys._results import Array, Optional, Plain, Record, Result, Tuple, dataset, encode, record_from_dict

__all__ = ["Status", "worst_status", "SolverLocal", "Start", "ImpactRecords", "Trajectory", "RunResult", "json_ready", "summarize_array"]


# -----------------------------------------------------------------------------
# shared helpers of every result's to_dict() and repr
# -----------------------------------------------------------------------------


def multiplier_json(z) -> float | list:
    """A Floquet multiplier for JSON: a float when real to rounding, else ``[re, im]``.

    "Real to rounding" is ``|Im z| <= 1e-14 max(1, |z|)``: the imaginary part an
    eigenvalue solver leaves on a real eigenvalue of a well-conditioned 2x2 matrix.
    """
    z = complex(z)
    if abs(z.imag) <= 1e-14 * max(1.0, abs(z)):
        return float(z.real) + 0.0
    return [float(z.real), float(z.imag)]


def json_ready(value):
    """``value`` with numpy arrays/scalars, enums, tuples and dataclasses made plain
    (:func:`dynsys._results.encode`, the one encoder of every result's ``to_dict``).

    Arrays become (nested) lists, numpy scalars Python numbers, :class:`Status`
    its string value, dataclasses ``dict`` (through their own ``to_dict`` when
    they have one).  Floats stay floats (NaN included: the CLI's ``emit_json``
    writes NaN as null).  Complex numbers become ``[re, im]``.
    """
    return encode(value)


def summarize_array(a, n: int = 3) -> str:
    """A short text for an array in a repr: dtype, shape and a few numbers.

    1-D arrays show their first ``n`` and last value; larger arrays their range
    (NaN counted); boolean arrays how many are True.  Never every element.
    """
    a = np.asarray(a)
    head = f"{a.dtype}{list(a.shape)}"
    if a.size == 0:
        return head
    if a.dtype == bool:
        return f"{head} {int(a.sum())} True"
    if a.ndim == 1 and a.size <= n + 1:
        return head + " [" + ", ".join(_num(x) for x in a) + "]"
    if a.ndim == 1:
        return head + " [" + ", ".join(_num(x) for x in a[:n]) + f", …, {_num(a[-1])}]"
    if np.iscomplexobj(a) or not np.issubdtype(a.dtype, np.number):
        return head
    finite = a[np.isfinite(a)] if np.issubdtype(a.dtype, np.floating) else a.ravel()
    text = head + (f" in [{_num(finite.min())}, {_num(finite.max())}]" if finite.size else " all NaN")
    if finite.size != a.size:
        text += f", {a.size - finite.size} NaN"
    return text


def _num(x) -> str:
    if isinstance(x, (complex, np.complexfloating)):
        return f"{complex(x):.4g}"
    if isinstance(x, (np.integer, int, np.bool_, bool)):
        return str(int(x))
    return f"{float(x):.6g}"


class Status(enum.StrEnum):
    """How a computation ended: one vocabulary for every result of dynsys.

    A ``str`` enum: members compare equal to their values (``Status.CONVERGED ==
    "converged"``), format as their values and serialise to JSON as them, so
    saved files and string comparisons keep working.  Each member carries a
    one-line explanation in ``.message`` and the exit code of a command that
    ends with it in ``.exit_code`` (``docs/status.md`` is the one table).

    Values are lower case with hyphens.  ``Status("time_limit")`` (the spelling
    saved before) and ``Status("ok")`` (old cascade tables) still load: any
    underscore reads as a hyphen, ``"ok"`` as ``COMPLETED``.

    ============== =============== ==== ========================================
    member         value           exit used by
    ============== =============== ==== ========================================
    COMPLETED      "completed"     0    runs, sweeps, scenes, energy reports
    CONVERGED      "converged"     0    periodic orbits
    MARGINAL       "marginal"      0    periodic orbits
    PARTIAL        "partial"       1    sweeps, scenes, cascades
    TIME_LIMIT     "time-limit"    3    runs, sweeps, scenes, energy reports
    FAILED         "failed"        1    runs, scenes, energy reports
    NOT_CONVERGED  "not-converged" 1    periodic orbits
    NEWTON_FAILED  "newton-failed" 1    periodic orbits
    RUN_FAILED     "run-failed"    1    periodic orbits, energy reports
    NOT_PERIODIC   "not-periodic"  1    find_orbit(starts=): the largest basin is not an orbit's
    INTERRUPTED    "interrupted"   130  sweeps' chunk stores (SIGINT; 143 SIGTERM)
    RUNNING        "running"       1    a chunk store being written
    COLLAPSED      "collapsed"     1    layer runs (:mod:`dynsys.layer`)
    ============== =============== ==== ========================================
    """

    def __new__(cls, value: str, message: str, exit_code: int = 1):
        obj = str.__new__(cls, value)
        obj._value_ = value
        obj.message = message
        obj.exit_code = exit_code
        return obj

    # runs (dynsys.engines), sweeps, scenes, energy reports
    COMPLETED = "completed", "everything requested was computed", 0
    TIME_LIMIT = ("time-limit", "a bound on the work was reached first (plate cycles, or the wall-clock budget "
                                "max_seconds / --max-seconds); what was finished is kept", 3)
    FAILED = "failed", "the computation failed; see the result's message", 1
    # periodic orbits (dynsys.orbits.returnmap)
    CONVERGED = "converged", "periodic orbit found with residual <= tolerance (attracting, or solved)", 0
    MARGINAL = "marginal", "converged, but |λ| is within MARGINAL_TOL of 1 (at a bifurcation)", 0
    NOT_CONVERGED = "not-converged", "no attracting orbit of period <= the bound was found", 1
    NEWTON_FAILED = "newton-failed", "Newton did not reach the tolerance (or left the orbit's pattern / period)", 1
    RUN_FAILED = "run-failed", "the underlying engine run did not complete; see the result's message", 1
    NOT_PERIODIC = ("not-periodic", "the attractor with the largest basin among the starts is not a periodic orbit "
                                    "(largest_basin names it; the periodic attractors are in the census)", 1)
    # sweeps (dynsys.explore.sweeps), scenes, cascades
    PARTIAL = "partial", "some part did not finish (lanes of a sweep, points of a scan); see the result's message", 1
    # chunk stores of resumable sweeps (dynsys.explore.store)
    INTERRUPTED = "interrupted", "stopped by a signal (SIGINT, SIGTERM); finished parts are kept", 130
    RUNNING = "running", "being computed (a chunk store whose run has not ended)", 1
    # layer runs (dynsys.layer)
    COLLAPSED = ("collapsed", "inelastic collapse: collisions piled up without time advancing (no TC model); "
                              "what came before is kept", 1)

    @classmethod
    def _missing_(cls, value):
        if isinstance(value, str):
            v = value.strip().lower().replace("_", "-")
            if v == "ok":  # cascade tables written before one Status
                return cls.COMPLETED
            for m in cls:
                if m.value == v:
                    return m
        return None

    @property
    def ok(self) -> bool:
        """True for the statuses of a usable result (completed, converged, marginal)."""
        return self in (Status.COMPLETED, Status.CONVERGED, Status.MARGINAL)


class SolverLocal:
    """Mixin of the results that keep the engine instance that made them in ``solver``.

    The instance (an integrator is not data) stays in its process: a pickle drops it, so a
    result sent from a worker arrives with ``solver=None`` (its ``engine`` name stays).
    """

    def __getstate__(self):
        state = dict(self.__dict__)
        state["solver"] = None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)


def worst_status(statuses) -> "Status":
    """The status of a whole made of parts: the most severe one that occurs, in the
    order INTERRUPTED, FAILED, RUN_FAILED, NEWTON_FAILED, COLLAPSED, TIME_LIMIT,
    PARTIAL, NOT_CONVERGED, RUNNING; COMPLETED if all parts are usable (or there are none).

    Used by scenes (their computations) and sweeps (their chunks).
    """
    order = (Status.INTERRUPTED, Status.FAILED, Status.RUN_FAILED, Status.NEWTON_FAILED, Status.COLLAPSED,
             Status.TIME_LIMIT,
             Status.PARTIAL, Status.NOT_CONVERGED, Status.NOT_PERIODIC, Status.RUNNING)
    got = {Status(s) for s in statuses}
    for s in order:
        if s in got:
            return s
    return Status.COMPLETED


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
        from dynsys._limits import check_phase
        from dynsys._validate import ParameterError, check_finite, check_nonnegative

        # a phase whose double cannot be reduced mod 2π to the phase resolution is refused here,
        # for every path that starts a run (dynsys._limits.check_phase: |phase| < 2**43)
        object.__setattr__(self, "phase", check_phase("phase", self.phase))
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

    def core_state(self) -> tuple:
        """The start as the run cores take it (:func:`dynsys.step.kernel.run_core`, ``lanes_core``):
        ``(k0, phase0, on_plate, landing, h0, w0)``: whole cycles and the phase reduced mod 2π
        (:func:`dynsys.model.hybrid.reduce_phase`), at rest on the plate, landing now (height 0
        with a downward relative velocity: the start is an impact), the gap (g/ω²) and the
        relative velocity (g/ω)."""
        from dynsys.model.hybrid import reduce_phase

        k0, ph0 = reduce_phase(self.phase)
        on_plate = bool(self.on_plate)
        landing = (not on_plate) and self.height == 0.0 and self.velocity < 0.0
        h0 = 0.0 if on_plate else float(self.height)
        w0 = 0.0 if on_plate else float(self.velocity)
        return k0, ph0, on_plate, landing, h0, w0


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
    "kind",
)

KIND_LETTERS: str = "ISCc"
"""Letters of the impact kind codes of :attr:`ImpactRecords.kind` (0 ``I`` instantaneous or a
rebound that flies off, 1 ``S`` sticks at once, 2 ``C`` the first impact of a chatter, 3 ``c`` an
exact hop inside a chatter); the codes of :data:`dynsys.step.kernel.KIND_I` etc."""


_DTYPES = {"time": np.float64, "cycle": np.int64, "phase": np.float64, "v_ball": np.float64,
           "v_plate": np.float64, "v_rel": np.float64, "stuck": np.bool_, "stick_duration": np.float64,
           "takeoff_time": np.float64, "takeoff_phase": np.float64, "flight_duration": np.float64,
           "kind": np.uint8}
"""dtype of each per-impact array of :class:`ImpactRecords`."""

_IMPACT_ATTRS = {
    "time": ("rad", "impact instant τ = 2π·cycle + phase"),
    "cycle": ("1", "plate cycle of the impact"),
    "phase": ("rad", "impact phase mod 2π"),
    "v_ball": ("g/ω", "ball velocity before the impact V⁻"),
    "v_plate": ("g/ω", "plate velocity at the impact u"),
    "v_rel": ("g/ω", "landing relative velocity V⁻ − u"),
    "stuck": ("1", "the ball sticks after the impact"),
    "stick_duration": ("rad", "time stuck after the impact"),
    "takeoff_time": ("rad", "absolute phase of the departure that follows"),
    "takeoff_phase": ("rad", "departure phase mod 2π"),
    "flight_duration": ("rad", "duration of the flight ending at the impact"),
    "kind": ("1", "impact kind: 0 I, 1 S, 2 C, 3 c (KIND_LETTERS)"),
}
"""``units`` and ``long_name`` of each per-impact array (xarray views)."""


def _impact_variables(rec, dim: str = "impact") -> dict:
    return {f: ((dim,), getattr(rec, f), *_IMPACT_ATTRS[f]) for f in _FIELDS}


@dataclasses.dataclass(frozen=True, eq=False)
class ImpactRecords(Result):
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
    kind : uint8
        What the impact is (:data:`KIND_LETTERS`): 0 ``I``, 1 ``S``, 2 ``C`` (a chatter
        begins: with r > 0 its hops accumulate before tau_s), 3 ``c`` (an exact hop of
        a chatter).  Derived from ``stuck`` (``S`` / ``I``) when not given.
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
    kind: np.ndarray | None = None

    def __post_init__(self):
        if self.kind is None:
            object.__setattr__(self, "kind", np.asarray(self.stuck, dtype=np.uint8))
        else:
            object.__setattr__(self, "kind", np.asarray(self.kind, dtype=np.uint8))

    @property
    def letters(self) -> str:
        """The kinds as letters (``"ISCc"``), one per impact."""
        return "".join(KIND_LETTERS[int(k)] for k in self.kind)

    def __len__(self) -> int:
        return int(self.time.shape[0])

    def __getitem__(self, idx) -> "ImpactRecords":
        return ImpactRecords(*(getattr(self, f)[idx] for f in _FIELDS))

    @classmethod
    def empty(cls) -> "ImpactRecords":
        """Records of no impact (every array of length 0, dtypes as documented)."""
        f = np.zeros(0)
        return cls(f, np.zeros(0, dtype=np.int64), f, f, f, f, np.zeros(0, dtype=bool), f, f, f, f,
                   np.zeros(0, dtype=np.uint8))

    @classmethod
    def fields(cls) -> tuple[str, ...]:
        """Names of the per-impact arrays, in order (the keys of :meth:`to_dict`)."""
        return _FIELDS

    _figure = "dynsys.explore.plot:impact_records"

    def to_dict(self) -> dict:
        """One plain list per field (JSON-ready, NaN kept), keys as :meth:`fields`; ``kind`` as
        letters.  :meth:`from_dict` is its inverse."""
        d = {f: getattr(self, f).tolist() for f in _FIELDS}
        d["kind"] = list(self.letters)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "ImpactRecords":
        """The records back from :meth:`to_dict` (dtypes as documented; ``kind`` from letters or codes)."""
        if isinstance(d, cls):
            return d
        kind = d.get("kind")
        if kind is not None and len(kind) and isinstance(kind[0], str):
            kind = [KIND_LETTERS.index(k) for k in kind]
        arrays = {f: Array(_DTYPES[f])(d[f]) for f in _FIELDS if f != "kind"}
        return cls(**arrays, kind=None if kind is None else np.asarray(kind, dtype=np.uint8))

    def to_xarray(self):
        """The impacts as an ``xarray.Dataset`` along ``impact`` (CF ``units`` and ``long_name``)."""
        return dataset(_impact_variables(self), coords={"impact": (("impact",), np.arange(len(self)), "1",
                                                                   "index of the impact")}, record=self)

    def __repr__(self) -> str:
        n = len(self)
        if n == 0:
            return "ImpactRecords(0 impacts)"
        return (f"ImpactRecords({n} impact{'s' if n != 1 else ''}, cycles {int(self.cycle[0])}..{int(self.cycle[-1])}, "
                f"{int(np.count_nonzero(self.stuck))} stuck; phase {summarize_array(self.phase)} rad; "
                f"v_rel {summarize_array(self.v_rel)} g/ω)")


@dataclasses.dataclass(frozen=True, eq=False)
class Trajectory(Result):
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

    _TRAJ_ATTRS = {
        "ball_position": ("g/ω²", "ball height"), "ball_velocity": ("g/ω", "ball velocity"),
        "plate_position": ("g/ω²", "plate height Γ sin τ"), "plate_velocity": ("g/ω", "plate velocity"),
        "gap": ("g/ω²", "ball height above the plate (as integrated)"),
    }

    def to_xarray(self):
        """The samples as an ``xarray.Dataset`` along ``time`` (rad), CF ``units`` and ``long_name``."""
        return dataset({k: (("time",), getattr(self, k), *v) for k, v in self._TRAJ_ATTRS.items()},
                       coords={"time": (("time",), self.time, "rad", "plate phase τ = ωt")}, record=self)

    def __repr__(self) -> str:
        return (f"Trajectory({len(self.time)} samples, time {summarize_array(self.time)} rad, "
                f"gap {summarize_array(self.gap)} g/ω²)")


@dataclasses.dataclass(frozen=True, eq=False)
class RunResult(Result):
    """Outcome of a bounded run.

    Attributes
    ----------
    status : Status
        ``COMPLETED``, ``TIME_LIMIT`` or ``FAILED``.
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
    chatters : tuple of dict
        Restitution r > 0 only (else empty): one dict per chatter among the
        recorded impacts (``index``, ``hops``, ``accumulation_phase`` and
        ``takeoff_phase`` absolute in rad, ``error_bound`` rad).
    bound_reached : str
        ``""``, or which bound ended the run: ``"chatter"`` (exact hops per chatter,
        :data:`dynsys.model.chatter.MAX_CHATTER_IMPACTS`), ``"cycles"`` (``max_cycles``) or
        ``"seconds"`` (the wall-clock budget ``max_seconds``).
    effects : Effects or None
        The model of the run (the engine's effects; None for a record made without an engine).
    """

    status: Status
    message: str
    gamma: float
    impacts: ImpactRecords
    transient: int = 0
    trajectory: Trajectory | None = None
    engine: str = ""
    cycles: float = 0.0
    chatters: tuple = ()
    bound_reached: str = ""
    effects: object = None

    _figure = "dynsys.explore.plot:run_result"
    _fields = {"chatters": Tuple(Plain()), "effects": Optional(Record("dynsys.config.effects:Effects"))}

    def __post_init__(self):
        object.__setattr__(self, "status", Status(self.status))

    @property
    def ok(self) -> bool:
        """True if the run completed (:attr:`Status.COMPLETED`)."""
        return self.status == Status.COMPLETED

    @classmethod
    def from_dict(cls, d: dict) -> "RunResult":
        """The run back from :meth:`to_dict` (or its JSON), equal to the original field by field."""
        return record_from_dict(cls, d)

    def to_xarray(self):
        """The run as an ``xarray.Dataset``: the impacts along ``impact`` and, with a dense
        trajectory, its samples along ``sample`` (coordinate ``sample_time``, rad); CF units;
        Γ, engine, status, message, cycles, transient, bound and the chatters as attributes."""
        variables = _impact_variables(self.impacts)
        coords = {"impact": (("impact",), np.arange(len(self.impacts)), "1", "index of the recorded impact")}
        if self.trajectory is not None:
            tr = self.trajectory
            for k, (u, ln) in Trajectory._TRAJ_ATTRS.items():
                variables[k] = (("sample",), getattr(tr, k), u, ln)
            coords["sample_time"] = (("sample",), tr.time, "rad", "plate phase τ = ωt of the sample")
        return dataset(variables, coords=coords, record=self,
                       attrs={"gamma": self.gamma, "cycles": self.cycles, "transient": self.transient,
                              "bound_reached": self.bound_reached, "chatters": list(self.chatters)})

    def to_dict(self) -> dict:
        """JSON-ready dict: status (string value), message, gamma, engine, cycles,
        transient, ``impacts`` (:meth:`ImpactRecords.to_dict`) and ``trajectory``
        (one list per field, or None).  Units as in the attributes.  :meth:`from_dict`
        is its inverse."""
        return {
            "status": self.status.value if isinstance(self.status, Status) else str(self.status),
            "message": self.message,
            "gamma": self.gamma,
            "engine": self.engine,
            "cycles": self.cycles,
            "transient": self.transient,
            "chatters": json_ready(list(self.chatters)),
            "bound_reached": self.bound_reached,
            "impacts": self.impacts.to_dict(),
            "trajectory": None if self.trajectory is None else json_ready(dataclasses.asdict(self.trajectory)),
            "effects": None if self.effects is None else self.effects.to_dict(),
        }

    def __repr__(self) -> str:
        traj = "" if self.trajectory is None else f", trajectory={len(self.trajectory.time)} samples"
        msg = f", message={self.message!r}" if self.message else ""
        return (f"RunResult(status={self.status!s}, gamma={self.gamma!r}, engine={self.engine!r}, "
                f"cycles={self.cycles:.6g}, transient={self.transient}, impacts={self.impacts!r}{traj}{msg})")
