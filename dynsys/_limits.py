"""Bounds on the work and memory of a run, checked before it starts (``docs/limits.md``).

Two kinds of limits, each refused up front with a :class:`~dynsys.ParameterError`
naming the argument (the command-line flag, or the API parameter), the value,
the limit and why:

**Γ per engine.**  A flight from the take-off window lasts up to
``s_max = 2(Γ + 1)`` rad (the parabola falling to the plate's lowest point,
:func:`dynsys.engines.engine.default_max_cycles`), i.e. about Γ/π plate cycles.

* *Every engine* computes the impact phase as ``(departure + s) mod 2π`` in
  double precision, so the phase of a flight is known to no better than
  ``ulp(s_max)``.  Above :func:`max_gamma_rounding` (``ulp(2(Γ+1)) >``
  :data:`PHASE_RESOLUTION`) the impact phase is lost to rounding and the
  result would be noise: refused for every engine.
* *Engines that step through a flight* (heyoka integrates the ODE through every
  plate cycle of a flight) do work proportional to the plate cycles flown: up to
  ``s_max/2π + 1`` per flight.  The kernel (``dynsys.step.flight``) brackets the
  landing where the ball is inside the plate's band, in O(1) time and memory,
  and the lanes hand long flights to it: neither has a per-flight bound.  A flight longer than :data:`MAX_CYCLES_PER_FLIGHT` of the engine
  (about 1 s) is refused, which fixes the engine's largest Γ (:func:`max_gamma`);
  a computation whose impact count is implicit (an orbit search) is also held to
  :data:`MAX_STEPPED_CYCLES` in total (about 10 s).

**Memory.**  Results live in memory (impact records, sweep arrays, the points of
a figure).  :func:`check_memory` compares the bytes a run needs, computed by its
entry point from the dtypes it allocates, with :func:`memory_limit` (the
``DYNSYS_MAX_MEMORY`` environment variable in bytes, else 80 % of the memory
the kernel reports available) and refuses what cannot fit.

Bottom layer: imports only :mod:`dynsys._validate`.
"""

from __future__ import annotations

import math
import os

from dynsys._validate import ParameterError

__all__ = [
    "PHASE_RESOLUTION",
    "MAX_STEPPED_CYCLES",
    "MAX_CYCLES_PER_FLIGHT",
    "max_gamma",
    "MEMORY_FRACTION",
    "max_flight_duration",
    "max_gamma_rounding",
    "cycles_needed",
    "check_engine_gamma",
    "available_memory",
    "memory_limit",
    "check_memory",
    "format_bytes",
    "check_phase",
]

PHASE_RESOLUTION: float = 1e-3
"""Coarsest impact-phase rounding (rad) a result may carry: ``ulp(s_max)`` of the
longest flight must not exceed it.  1e-3 rad is 0.06°, below the resolution of any
figure or orbit test of dynsys (orbits are matched to 1e-9 rad only for Γ < 1e6,
where ``ulp(s_max) < 3e-10``)."""

MAX_CYCLES_PER_FLIGHT: dict = {
    # measured on the shared 2-core machine (docs/limits.md): heyoka ~5 µs per plate
    # cycle of flight.  The kernel's landing solve brackets the landing where the
    # ball is inside the plate's band (dynsys.step.flight, O(1) in the flight's
    # length), and the lanes hand flights longer than LANE_MAX_CYCLES to it: no bound.
    "heyoka": 2.0e5,
    "kernel": None,
    "lanes": None,
}
"""Largest number of plate cycles one flight may last for an engine that steps
through them (about 1 s per impact on the reference machine, ``docs/limits.md``);
this fixes the largest Γ the engine serves (:func:`max_gamma`).  ``None``: the
engine's cost does not grow with the length of a flight."""

MAX_STEPPED_CYCLES: dict = {"heyoka": 1.5e6, "kernel": None}
"""Largest number of plate cycles a computation whose impact count the user did not
choose (an orbit search's 3000-impact transient, the energy fallback run, a scene's
orbit scan per Γ) may step through: about 10 s each on the reference machine."""

MEMORY_FRACTION: float = 0.8
"""Share of the kernel's available memory a run may plan to use."""


def max_flight_duration(gamma: float) -> float:
    """Upper bound on a flight's duration, rad: ``2(Γ + 1)`` (docs/model.md)."""
    return 2.0 * (gamma + 1.0)


def max_gamma_rounding() -> float:
    """Largest Γ whose longest flight still resolves the impact phase to :data:`PHASE_RESOLUTION`.

    ``ulp(x) = 2^(floor(log2 x) - 52)``; the bound is the largest power of two
    ``x = 2^e`` with ``ulp(x) <= PHASE_RESOLUTION``; ``s_max`` must stay below
    ``2^(e+1)`` (the whole binade), so ``Γ + 1 < 2^e``.
    """
    e = math.floor(math.log2(PHASE_RESOLUTION)) + 52  # ulp(2^e) = 2^(e - 52) <= PHASE_RESOLUTION
    return math.nextafter(2.0 ** e, 0.0) - 1.0


def cycles_needed(gamma: float, impacts: int) -> float:
    """Plate cycles ``impacts`` flights at Γ can last at most: ``impacts (s_max/2π + 1)``."""
    return impacts * (max_flight_duration(gamma) / (2.0 * math.pi) + 1.0)


def check_engine_gamma(argument: str, gamma: float, engine: str, impacts: int | None = None, *,
                       impacts_argument: str = "n_impacts") -> float:
    """Refuse a Γ the engine cannot serve (see the module docstring); return Γ.

    Parameters
    ----------
    argument : str
        Name of Γ as the user gave it (``--gamma``, ``gamma``, ``gamma.max``).
    gamma : float
        Γ (> 1), dimensionless.  For a range, the largest.
    engine : str
        ``"heyoka"``, ``"kernel"`` (``"closed-form"``: its former name) or ``"lanes"``.
    impacts : int, optional
        Flights a run computes *by default* (an orbit search's transient): their
        total cycles are held to :data:`MAX_STEPPED_CYCLES`.  Omitted when the
        user chose the number of impacts (the time is then the impacts asked for
        times a per-flight cost that :data:`MAX_CYCLES_PER_FLIGHT` bounds).
    impacts_argument : str
        The argument that sets ``impacts``, for the message.
    """
    engine = _ENGINE_ALIASES.get(engine, engine)
    gmax = max_gamma_rounding()
    if gamma > gmax:
        raise ParameterError(
            argument, gamma,
            f"too large for double precision: a flight lasts up to 2(Γ+1) = {max_flight_duration(gamma):.3g} rad, "
            f"whose rounding ulp = {math.ulp(max_flight_duration(gamma)):.3g} rad exceeds the phase resolution "
            f"{PHASE_RESOLUTION:g} rad; every engine serves Γ <= {gmax:.6g}")
    per_flight = cycles_needed(gamma, 1)
    cap = MAX_CYCLES_PER_FLIGHT.get(engine)
    if cap is not None and per_flight > cap:
        raise ParameterError(
            argument, gamma,
            f"the {engine} engine steps through every plate cycle of a flight: a flight at this Γ lasts up to "
            f"{per_flight:.3g} cycles (2(Γ+1)/2π), above its bound {cap:.3g} per flight "
            f"(dynsys._limits.MAX_CYCLES_PER_FLIGHT, ~1 s per impact); it serves Γ <= {max_gamma(engine):.6g}")
    bound = MAX_STEPPED_CYCLES.get(engine)
    if impacts is not None and bound is not None:
        need = cycles_needed(gamma, impacts)
        if need > bound:
            n_ok = int(bound // per_flight)
            raise ParameterError(
                argument, gamma,
                f"the {engine} engine steps through every plate cycle of a flight (~Γ/π per flight): the "
                f"{impacts} impacts of this computation need up to {need:.3g} cycles, above its bound {bound:.3g} "
                f"(dynsys._limits.MAX_STEPPED_CYCLES, ~10 s); at this Γ it serves {n_ok} impacts "
                f"({impacts_argument}), or use another engine")
    return gamma


_ENGINE_ALIASES = {"closed-form": "kernel"}  # the kernel's former name


def max_gamma(engine: str) -> float:
    """Largest Γ the engine serves: rounding bound, and its cycles-per-flight bound."""
    engine = _ENGINE_ALIASES.get(engine, engine)
    g = max_gamma_rounding()
    cap = MAX_CYCLES_PER_FLIGHT.get(engine)
    if cap is not None:
        g = min(g, (cap - 1.0) * math.pi - 1.0)  # cycles_needed(Γ, 1) = (Γ + 1)/π + 1
    return g


def check_phase(argument: str, value: object) -> float:
    """A phase (rad) whose double still resolves the phase mod 2π to :data:`PHASE_RESOLUTION`."""
    from dynsys._validate import check_finite

    x = check_finite(argument, value)
    if math.ulp(x) > PHASE_RESOLUTION:
        bound = 2.0 ** (math.floor(math.log2(PHASE_RESOLUTION)) + 53)
        raise ParameterError(argument, value,
                             f"|phase| too large: its rounding ulp = {math.ulp(x):.3g} rad exceeds the phase resolution "
                             f"{PHASE_RESOLUTION:g} rad, so the phase mod 2π is unknown; |phase| must be < {bound:.6g}")
    return x


def available_memory() -> int | None:
    """Bytes the kernel reports available (``MemAvailable``, Linux), or None if unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:  # other POSIX
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover
        return None


def memory_limit() -> tuple[float, str]:
    """The bytes a run may plan to use, and where that limit comes from."""
    env = os.environ.get("DYNSYS_MAX_MEMORY")
    if env:
        try:
            v = float(env)
        except ValueError:
            raise ParameterError("DYNSYS_MAX_MEMORY", env, "must be a number of bytes") from None
        if not v > 0:
            raise ParameterError("DYNSYS_MAX_MEMORY", env, "must be > 0")
        return v, "DYNSYS_MAX_MEMORY"
    avail = available_memory()
    if avail is None:  # pragma: no cover
        return math.inf, "unknown available memory"
    return MEMORY_FRACTION * avail, f"{MEMORY_FRACTION:.0%} of the available memory"


def format_bytes(n: float) -> str:
    """``n`` bytes in B/kB/MB/GB/TB (powers of 1000)."""
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if abs(n) < 1000.0 or unit == "PB":
            return f"{n:.3g} {unit}"
        n /= 1000.0
    return f"{n:.3g} PB"  # pragma: no cover


def check_memory(argument: str, value: object, need_bytes: float, what: str) -> float:
    """Refuse a run that needs more than :func:`memory_limit`; return ``need_bytes``.

    ``what`` says what the memory is for (``"1e12 impacts × 72 B per impact record"``).
    """
    limit, source = memory_limit()
    if need_bytes > limit:
        raise ParameterError(
            argument, value,
            f"needs about {format_bytes(need_bytes)} of memory ({what}), more than the limit "
            f"{format_bytes(limit)} ({source}); reduce it, or raise DYNSYS_MAX_MEMORY")
    return need_bytes
