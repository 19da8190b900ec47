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
  plate cycle of a flight; the closed-form engine, until its landing solve no
  longer walks the cycles, ``model/flight.py``; the lane sweep, piece by piece)
  do work proportional to the plate cycles flown.  A run needs at most
  ``impacts · (s_max/2π + 1)`` cycles; above :data:`MAX_STEPPED_CYCLES` of the
  engine it is refused with the estimate.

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
    "MEMORY_FRACTION",
    "max_flight_duration",
    "max_gamma_rounding",
    "cycles_needed",
    "check_engine_gamma",
    "available_memory",
    "memory_limit",
    "check_memory",
    "format_bytes",
]

PHASE_RESOLUTION: float = 1e-3
"""Coarsest impact-phase rounding (rad) a result may carry: ``ulp(s_max)`` of the
longest flight must not exceed it.  1e-3 rad is 0.06°, below the resolution of any
figure or orbit test of dynsys (orbits are matched to 1e-9 rad only for Γ < 1e6,
where ``ulp(s_max) < 3e-10``)."""

MAX_STEPPED_CYCLES: dict = {
    # measured on the shared 2-core machine (docs/limits.md): heyoka ~5 µs per plate
    # cycle of flight, the closed-form cycle walk ~40 µs, the lanes ~2 µs per lane-cycle
    "heyoka": 1.5e6,
    "closed-form": 2.5e5,
    "lanes": 5.0e6,
}
"""Largest number of plate cycles an engine is asked to step through in one run
(about 10 s of work each on the reference machine, ``docs/limits.md``).  ``None``
means the engine's cost does not grow with the cycles of a flight."""

MEMORY_FRACTION: float = 0.8
"""Share of the kernel's available memory a run may plan to use."""


def max_flight_duration(gamma: float) -> float:
    """Upper bound on a flight's duration, rad: ``2(Γ + 1)`` (docs/model.md)."""
    return 2.0 * (gamma + 1.0)


def max_gamma_rounding() -> float:
    """Largest Γ whose longest flight still resolves the impact phase to :data:`PHASE_RESOLUTION`.

    ``ulp(x) = 2^(floor(log2 x) - 52)``; the bound is the largest power of two
    ``x`` with ``ulp(x) <= PHASE_RESOLUTION``, times 2 (all of the binade), mapped
    back through ``s_max = 2(Γ + 1)``.
    """
    e = math.floor(math.log2(PHASE_RESOLUTION)) + 52  # ulp(2^e) = 2^(e - 52) <= PHASE_RESOLUTION
    return 0.5 * 2.0 ** (e + 1) - 1.0


def cycles_needed(gamma: float, impacts: int) -> float:
    """Plate cycles ``impacts`` flights at Γ can last at most: ``impacts (s_max/2π + 1)``."""
    return impacts * (max_flight_duration(gamma) / (2.0 * math.pi) + 1.0)


def check_engine_gamma(argument: str, gamma: float, engine: str, impacts: int, *,
                       impacts_argument: str = "n_impacts") -> float:
    """Refuse a Γ the engine cannot serve (see the module docstring); return Γ.

    Parameters
    ----------
    argument : str
        Name of Γ as the user gave it (``--gamma``, ``gamma``, ``gamma.max``).
    gamma : float
        Γ (> 1), dimensionless.  For a range, the largest.
    engine : str
        ``"heyoka"``, ``"closed-form"`` or ``"lanes"`` (key of :data:`MAX_STEPPED_CYCLES`).
    impacts : int
        Flights the run computes (transient included).
    """
    gmax = max_gamma_rounding()
    if gamma > gmax:
        raise ParameterError(
            argument, gamma,
            f"too large for double precision: a flight lasts up to 2(Γ+1) = {max_flight_duration(gamma):.3g} rad, "
            f"whose rounding ulp = {math.ulp(max_flight_duration(gamma)):.3g} rad exceeds the phase resolution "
            f"{PHASE_RESOLUTION:g} rad; every engine serves Γ <= {gmax:.6g}")
    bound = MAX_STEPPED_CYCLES.get(engine)
    if bound is not None:
        need = cycles_needed(gamma, impacts)
        if need > bound:
            g_ok = (bound / impacts - 1.0) * math.pi - 1.0
            raise ParameterError(
                argument, gamma,
                f"the {engine} engine steps through every plate cycle of a flight (~Γ/π per flight): "
                f"{impacts} impacts need up to {need:.3g} cycles, above its bound {bound:.3g} "
                f"(dynsys._limits.MAX_STEPPED_CYCLES, ~10 s); with {impacts} impacts it serves Γ <= {g_ok:.4g}; "
                f"ask for fewer impacts ({impacts_argument}) or another engine")
    return gamma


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
