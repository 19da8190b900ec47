"""The initial conditions of attractor censuses and basin images: take-off grids, random sets, drops.

A start is the ball at a phase (rad) with a gap above the plate (g/ω², 0 on the plate) and a
relative velocity (g/ω).  Grids are the *cell centres* ``lo + (k + ½)·Δ`` of equal cells
(a basin image's pixel centres), row-major over (phase, velocity).  Used by
:mod:`dynsys.orbits.attractors` (the census) and :mod:`dynsys.explore.basins` (images).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from dynsys._limits import check_memory, check_phase
from dynsys._validate import ParameterError, check_finite, check_nonnegative_int, check_positive_int
from dynsys.model.records import Start

__all__ = ["DEFAULT_GRID", "PHASE_RANGE", "VELOCITY_RANGE", "STARTS_BYTES", "Starts", "as_starts", "cell_centres"]

DEFAULT_GRID: int = 64
"""Starts per axis of the default census grid (64 × 64 take-off phases × velocities)."""

PHASE_RANGE: tuple[float, float] = (0.0, 2.0 * math.pi)
"""Default range of take-off phases, rad: the whole plate cycle."""

VELOCITY_RANGE: tuple[float, float] = (0.0, 2.0 * math.pi)
"""Default range of take-off relative velocities w0 >= 0, g/ω.

A ball leaving with relative velocity w0 flies about 2·w0 rad (the plate's motion
averages out over a cycle), so w0 up to 2π covers flights of up to ~2 plate cycles:
every motion of period 1 and 2 is launched, and longer ones are reached through them."""


def _range(name: str, value, *, lo_min: float | None = None, phase: bool = False) -> tuple[float, float]:
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ParameterError(name, value, "must be a pair (lo, hi)") from None
    chk = check_phase if phase else check_finite
    lo, hi = chk(name, lo), chk(name, hi)
    if not lo < hi:
        raise ParameterError(name, value, "must have lo < hi")
    if lo_min is not None and lo < lo_min:
        raise ParameterError(name, value, f"must have lo >= {lo_min:g}")
    return float(lo), float(hi)


def _centres(lo: float, hi: float, n: int) -> np.ndarray:
    """Cell centres of n equal cells of [lo, hi] (a basin image's pixel centres)."""
    return lo + (np.arange(n) + 0.5) * ((hi - lo) / n)


STARTS_BYTES: int = 48
"""Bytes per start that building a :class:`Starts` holds at its peak (phase, height, velocity
and numpy's temporaries, 8 B each)."""


def _check_count(name: str, value, n: int) -> None:
    """Refuse a set of ``n`` starts whose arrays cannot be held (before allocating them)."""
    check_memory(name, value, float(n) * STARTS_BYTES, f"{n} starts × {STARTS_BYTES} B")


def _shape(name: str, resolution) -> tuple[int, int]:
    if isinstance(resolution, (int, np.integer)) and not isinstance(resolution, bool):
        n = check_positive_int(name, int(resolution))
        return n, n
    try:
        n, m = resolution
    except (TypeError, ValueError):
        raise ParameterError(name, resolution, "must be a positive int or a pair (n_phase, n_velocity)") from None
    return check_positive_int(name, n), check_positive_int(name, m)


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class Starts:
    """The initial conditions of a census (build with :meth:`grid`, :meth:`random`, :meth:`drops`, :meth:`given`).

    Start i is the ball at phase ``phase[i]`` (rad) with gap ``height[i]`` (g/ω², 0 on
    the plate) and relative velocity ``velocity[i]`` (g/ω).  A take-off start has
    height 0 and ``velocity >= 0`` (0: at rest on the plate, leaving at once inside the
    take-off window, else at the next take-off instant).  A drop has height > 0 and
    is released at rest in the laboratory: its relative velocity is ``-Γ cos(phase)``,
    set at the census's Γ (``velocity`` is NaN until then).

    Attributes
    ----------
    kind : str
        ``"grid"``, ``"random"``, ``"drops"`` or ``"given"``.
    phase, height, velocity : numpy.ndarray
    shape : tuple
        ``(n_phase, n_velocity)`` of a grid (``(n_phase, n_height)`` of drops), else ``(n,)``.
    ranges : dict
        The ranges sampled (rad, g/ω, g/ω²).
    seed : int or None
        Seed of a random set (numpy's default generator).
    """

    kind: str
    phase: np.ndarray
    height: np.ndarray
    velocity: np.ndarray
    shape: tuple
    ranges: dict
    seed: int | None = None

    def __len__(self) -> int:
        return int(self.phase.size)

    @classmethod
    def grid(cls, resolution=DEFAULT_GRID, *, phase=PHASE_RANGE, velocity=VELOCITY_RANGE) -> "Starts":
        """``n × m`` take-off starts at the cell centres of phase × velocity (``resolution`` n or (n, m)).

        Index ``i = a·m + b`` is phase cell a, velocity cell b (row-major over (phase, velocity)).
        """
        n, m = _shape("resolution", resolution)
        _check_count("resolution", resolution, n * m)
        p = _range("phase", phase, phase=True)
        v = _range("velocity", velocity, lo_min=0.0)
        ph = np.repeat(_centres(*p, n), m)
        w = np.tile(_centres(*v, m), n)
        return cls(kind="grid", phase=ph, height=np.zeros(ph.size), velocity=w, shape=(n, m),
                   ranges={"phase": p, "velocity": v})

    @classmethod
    def random(cls, count: int, *, seed: int = 0, phase=PHASE_RANGE, velocity=VELOCITY_RANGE) -> "Starts":
        """``count`` take-off starts uniform in phase × velocity, from ``numpy.random.default_rng(seed)``."""
        count = check_positive_int("count", count)
        _check_count("count", count, count)
        seed = check_nonnegative_int("seed", seed)
        p = _range("phase", phase, phase=True)
        v = _range("velocity", velocity, lo_min=0.0)
        rng = np.random.default_rng(seed)
        ph = rng.uniform(p[0], p[1], count)
        w = rng.uniform(v[0], v[1], count)
        return cls(kind="random", phase=ph, height=np.zeros(count), velocity=w, shape=(count,),
                   ranges={"phase": p, "velocity": v}, seed=seed)

    @classmethod
    def drops(cls, resolution=DEFAULT_GRID, *, height, phase=PHASE_RANGE) -> "Starts":
        """``n × m`` drops at rest (in the laboratory) from heights in ``height`` (g/ω², lo > 0) at phases
        in ``phase`` (rad)."""
        n, m = _shape("resolution", resolution)
        _check_count("resolution", resolution, n * m)
        p = _range("phase", phase, phase=True)
        h = _range("height", height)
        if not h[0] > 0.0:
            raise ParameterError("height", height, "must have lo > 0 (a drop starts above the plate)")
        ph = np.repeat(_centres(*p, n), m)
        hh = np.tile(_centres(*h, m), n)
        return cls(kind="drops", phase=ph, height=hh, velocity=np.full(ph.size, np.nan), shape=(n, m),
                   ranges={"phase": p, "height": h})

    @classmethod
    def given(cls, starts) -> "Starts":
        """Explicit starts: :class:`dynsys.Start` records, or ``(phase rad, take-off velocity g/ω)`` pairs."""
        ph, hh, ww = [], [], []
        try:
            items = list(starts)
        except TypeError:
            raise ParameterError("starts", starts, "must be a sequence of dynsys.Start or (phase, velocity) pairs") \
                from None
        if not items:
            raise ParameterError("starts", starts, "must hold at least one start")
        for s in items:
            if isinstance(s, Start):
                check_phase("starts", s.phase)
                ph.append(s.phase)
                hh.append(0.0 if s.on_plate else float(s.height))
                ww.append(0.0 if s.on_plate else s.velocity)
            else:
                try:
                    p, v = s
                except (TypeError, ValueError):
                    raise ParameterError("starts", s, "each start must be a dynsys.Start or a (phase, velocity) "
                                                      "pair") from None
                p, v = check_phase("starts", p), check_finite("starts", v)
                if v < 0.0:
                    raise ParameterError("starts", s, "a take-off velocity must be >= 0 (use a dynsys.Start with "
                                                      "a height for a ball in flight)")
                ph.append(p)
                hh.append(0.0)
                ww.append(v)
        return cls(kind="given", phase=np.array(ph, dtype=float), height=np.array(hh, dtype=float),
                   velocity=np.array(ww, dtype=float), shape=(len(ph),), ranges={})

    def arrays(self, gamma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(phase reduced to [0, 2π), gap, relative velocity)`` of every start at Γ (drops get ``-Γ cos φ``)."""
        ph = np.mod(self.phase, 2.0 * math.pi)
        ph = np.where(ph >= 2.0 * math.pi, 0.0, ph)
        w = self.velocity
        if self.kind == "drops":
            w = -gamma * np.cos(self.phase)
        return np.ascontiguousarray(ph), np.ascontiguousarray(self.height, dtype=float), np.ascontiguousarray(w)

    def start(self, i: int, gamma: float | None = None) -> Start:
        """Start i as a :class:`dynsys.Start` (for ``find_orbit``, ``lyapunov_exponents``, ``simulate``)."""
        i = int(i)
        h = float(self.height[i])
        w = float(self.velocity[i]) if self.kind != "drops" else -float(gamma) * math.cos(float(self.phase[i]))
        if h == 0.0 and w == 0.0:
            return Start(phase=float(self.phase[i]))
        return Start(phase=float(self.phase[i]), height=h, velocity=w)

    def to_dict(self) -> dict:
        """JSON-ready: kind, count, shape, ranges and seed (a grid, random set or drops is rebuilt from them
        bit for bit); explicit starts (``given``) also carry their phase, height and velocity."""
        d = {"kind": self.kind, "count": len(self), "shape": list(self.shape),
             "ranges": {k: list(v) for k, v in self.ranges.items()}, "seed": self.seed,
             "units": {"phase": "rad", "velocity": "g/ω (relative, at take-off)", "height": "g/ω²"}}
        if self.kind == "given":
            d.update(phase=self.phase.tolist(), height=self.height.tolist(), velocity=self.velocity.tolist())
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Starts":
        """The starts back from :meth:`to_dict` (rebuilt by their kind: equal array for array)."""
        if isinstance(d, cls):
            return d
        kind = d.get("kind")
        rng = {k: tuple(v) for k, v in (d.get("ranges") or {}).items()}
        shape = tuple(d.get("shape") or ())
        if kind == "grid":
            return cls.grid(shape, **rng)
        if kind == "random":
            return cls.random(int(d["count"]), seed=int(d["seed"]), **rng)
        if kind == "drops":
            return cls.drops(shape, height=rng["height"], phase=rng["phase"])
        if kind == "given":
            return cls(kind="given", phase=np.asarray(d["phase"], dtype=float), height=np.asarray(d["height"],
                       dtype=float), velocity=np.asarray(d["velocity"], dtype=float), shape=(len(d["phase"]),),
                       ranges={})
        raise ParameterError("starts", kind, "must be a Starts.to_dict (kind grid, random, drops or given)")

    def __repr__(self) -> str:
        rng = ", ".join(f"{k} [{a:.6g}, {b:.6g}]" for k, (a, b) in self.ranges.items())
        return f"Starts({self.kind}, {len(self)} starts" + (f", shape {self.shape}" if self.kind in ("grid", "drops")
                                                             else "") + (f", {rng}" if rng else "") + ")"


def as_starts(starts) -> Starts:
    """``starts`` as a :class:`Starts`: None (the default grid), an int n or (n, m) (a grid), a Starts,
    or a sequence of :class:`dynsys.Start` / ``(phase, velocity)`` pairs."""
    if starts is None:
        return Starts.grid()
    if isinstance(starts, Starts):
        return starts
    if isinstance(starts, Start):
        return Starts.given([starts])
    grid = isinstance(starts, (int, np.integer)) and not isinstance(starts, bool)
    grid = grid or (isinstance(starts, tuple) and len(starts) == 2 and
                    all(isinstance(x, (int, np.integer)) and not isinstance(x, bool) for x in starts))
    if grid:
        n, m = _shape("resolution", starts)
        _check_count("starts", starts, n * m)  # the caller's argument is starts
        return Starts.grid((n, m))
    return Starts.given(starts)



cell_centres = _centres
"""Public name of the cell-centre rule (``lo + (k + ½)·(hi - lo)/n``)."""
