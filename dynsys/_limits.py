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

**Run length.**  Every input that sets how long a run is (impacts, transients,
periods, cycles, Γ values of a sweep, a scene's outputs) is counted before the
run starts by :func:`check_run_length`: the records it keeps against the memory
limit, and the impacts it computes times :data:`MIN_SECONDS_PER_IMPACT` (a floor,
below the fastest cost measured) against the wall-clock budget
(:mod:`dynsys._budget`).  A run refused by it could not finish in time on any
machine we know; one that passes is still stopped by the budget while it runs.
:func:`check_orbit_search` applies it to an orbit search (``find_orbit``'s
``max_period`` and ``transient``), :func:`check_orbit_tol` bounds a tolerance
that could not certify an orbit.

Bottom layer: imports only :mod:`dynsys._validate` and :mod:`dynsys._budget`.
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
    "RECORD_BYTES_PER_IMPACT",
    "MIN_SECONDS_PER_IMPACT",
    "UNBUDGETED_SECONDS",
    "check_run_length",
    "orbit_search_impacts",
    "check_orbit_search",
    "MAX_ORBIT_TOL",
    "check_orbit_tol",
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


# -----------------------------------------------------------------------------
# run length: every input that sets how much is computed, counted before starting
# -----------------------------------------------------------------------------

RECORD_BYTES_PER_IMPACT: int = 400
"""Bytes an engine run holds per impact it logs (transient impacts included: the
engines log every impact and drop the transient when they build the records): the
Python lists the run appends to (a float or int object and a list slot, ~32 B, per
field of an impact) and the arrays of :class:`dynsys.model.records.ImpactRecords`
they become (8 B per field).  Measured: 371-387 B per impact
(``studies/bench/bench_memory.py``, heyoka; the slope between N/10 and N impacts)."""

MEMORY_CHECK_MIN_BYTES: float = 1e6
"""Runs that hold less than this (bytes) are not checked against memory: the check
reads ``/proc/meminfo`` (~20 µs), which a search calling many short runs should not
pay for sizes no machine refuses."""

MIN_SECONDS_PER_IMPACT: dict = {"heyoka": 1.0e-6, "kernel": 5.0e-8, "lanes": 1.0e-8}
"""Floor of the wall time of one impact (one lane-impact for ``"lanes"``), s: about a
fifth of the fastest cost measured on the reference machine (heyoka 4.4-6 µs per
impact at the paper's Γ, the kernel's Python step 12-15 µs, a numba lane
0.34 µs; ``docs/limits.md``), with room for a compiled kernel and a faster machine.
:func:`check_run_length` refuses a run whose impacts times this floor exceed the
budget: such a run cannot finish in time."""

UNBUDGETED_SECONDS: float = 86400.0
"""Time limit of :func:`check_run_length` for an API call without ``max_seconds``
(one day): a run that needs more even at :data:`MIN_SECONDS_PER_IMPACT` is refused,
so that a mistyped length fails at once.  An explicit ``max_seconds=math.inf``
lifts it."""


def check_run_length(argument: str, value: object, *, engine: str, impacts: float, records: float = 0,
                     record_bytes: float = RECORD_BYTES_PER_IMPACT, budget=None, what: str = "") -> None:
    """Refuse, before it starts, a run that cannot fit in memory or cannot finish within its budget.

    Parameters
    ----------
    argument : str
        The input that makes the run long, as the user named it (``--transient``,
        ``n_impacts``, ``outputs.impacts.impacts``): the error names it.
    value : object
        Its value, for the message.
    engine : str
        ``"heyoka"``, ``"kernel"`` (``"closed-form"``) or ``"lanes"``: the floor of
        :data:`MIN_SECONDS_PER_IMPACT` that applies.
    impacts : float
        Impacts the run computes (transients included; lane-impacts summed over
        every Γ for a sweep).
    records : float, default 0
        Impacts whose records are held in memory at once (an engine run: every
        impact it computes; a sweep: Γ × recorded impacts, see ``record_bytes``).
    record_bytes : float, default :data:`RECORD_BYTES_PER_IMPACT`
        Bytes per held record.
    budget : Budget, float or None
        The wall-clock budget (:func:`dynsys._budget.as_budget`).  ``None``: the
        API's default, held to :data:`UNBUDGETED_SECONDS`; an unlimited
        ``Budget(math.inf)``: no time check.
    what : str
        What the run is, for the message (``"the orbit search's detection run"``).

    Raises
    ------
    ParameterError
        Naming ``argument``: the memory needed (:func:`check_memory`) or the
        least time needed, the budget and how to change either.
    """
    from dynsys._budget import UNLIMITED, as_budget

    engine = _ENGINE_ALIASES.get(engine, engine)
    if float(records) * float(record_bytes) > MEMORY_CHECK_MIN_BYTES:
        check_memory(argument, value, float(records) * float(record_bytes),
                     f"{float(records):.3g} impact records × {float(record_bytes):g} B"
                     + (f", {what}" if what else ""))
    floor = MIN_SECONDS_PER_IMPACT.get(engine, min(MIN_SECONDS_PER_IMPACT.values()))
    need = float(impacts) * floor
    b = as_budget(budget)
    if b is UNLIMITED:
        limit, name = UNBUDGETED_SECONDS, "the limit of a call without max_seconds (dynsys._limits.UNBUDGETED_SECONDS)"
        how = "pass max_seconds=math.inf to run it anyway"
    elif b.limited:
        # the whole budget, not what is left of it: the refusal depends on the request, not on
        # how long the start-up took on a loaded machine (a run that starts late ends TIME_LIMIT)
        limit, name = b.max_seconds, f"the wall-clock budget {b.argument}={b.max_seconds:g} s"
        how = f"raise {b.argument}"
    else:
        return
    if need > limit:
        raise ParameterError(
            argument, value,
            f"needs at least {need:.3g} s ({float(impacts):.3g} impacts × {floor * 1e6:g} µs, the least an impact "
            f"costs on the {engine} engine), more than {name}; reduce it, or {how}")


def orbit_search_impacts(max_period: int, transient: int) -> int:
    """Impacts of an orbit search's detection run: ``transient + 2(max_period + 1) + 16``.

    ``find_orbit`` runs ``transient`` impacts, then records ``2(max_period + 1) + 16``
    (a period of n plate cycles has at most n impacts, and two periods are compared).
    """
    return int(transient) + 2 * (int(max_period) + 1) + 16


def check_orbit_search(gamma: float, *, max_period: int, transient: int, engine: str, budget=None,
                       implicit: bool = False, gamma_argument: str = "gamma",
                       period_argument: str = "max_period", transient_argument: str = "transient") -> None:
    """Refuse an orbit search (``find_orbit``) too long for memory, time or the engine.

    Call it at the entry of ``find_orbit`` (with the largest period bound the
    search may reach, ``period_limit``) and of the commands that search orbits.
    Checks Γ for the engine (:func:`check_engine_gamma`; with ``implicit=True``,
    the default settings the user did not choose, the search's cycles are held
    to :data:`MAX_STEPPED_CYCLES` as well), then the detection run's impacts,
    all logged, against memory and the budget (:func:`check_run_length`), naming
    the period bound or the transient, whichever makes the run long.
    """
    n = orbit_search_impacts(max_period, transient)
    check_engine_gamma(gamma_argument, gamma, engine, n if implicit else None,
                       impacts_argument=f"{period_argument} and {transient_argument}")
    arg, val = (transient_argument, transient) if transient > 2 * max_period else (period_argument, max_period)
    check_run_length(arg, val, engine=engine, impacts=n, records=n, budget=budget,
                     what="the orbit search's detection run")


MAX_ORBIT_TOL: float = 1e-6
"""Largest orbit residual tolerance (rad) that can certify a periodic orbit.

The search compares the phases of a candidate orbit to ``1e3 × tol`` to find its
minimal period; above 1e-6 rad that comparison is coarser than
:data:`PHASE_RESOLUTION` (1e-3 rad), so distinct impacts merge and a true orbit is
rejected (``dynsys orbit --gamma 4 --tol 1e-3`` answered "not-converged" where the
orbit is 2T:IS).  There is no useful lower bound: a residual can be exactly 0."""


def check_orbit_tol(argument: str, tol: object) -> float:
    """A positive orbit tolerance no larger than :data:`MAX_ORBIT_TOL`; returns it."""
    from dynsys._validate import check_positive

    x = check_positive(argument, tol)
    if x > MAX_ORBIT_TOL:
        raise ParameterError(argument, tol,
                             f"too coarse to certify an orbit: must be <= {MAX_ORBIT_TOL:g} rad (dynsys._limits."
                             f"MAX_ORBIT_TOL; the minimal-period test compares phases to 1e3 × tol, which must stay "
                             f"within the phase resolution {PHASE_RESOLUTION:g} rad)")
    return x
