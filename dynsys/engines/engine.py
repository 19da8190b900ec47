"""``simulate()``: the one entry point that runs the hybrid system at one Γ.

The engines themselves live in their own modules and implement the
:class:`dynsys.engines.protocol.Engine` interface (``run`` and ``map_step``):

* :class:`dynsys.engines.heyoka.HeyokaEngine` integrates the hybrid ODE of
  :mod:`dynsys.model.hybrid` with heyoka's Taylor method and event detection; it
  is the engine for effects without a closed form (drag) and the independent
  check of the kernel;
* :class:`dynsys.engines.kernel.KernelEngine` is the closed-form step of
  :mod:`dynsys.step` (exact for the paper's model; the analysis layer's default).

Both share the impact law object (:data:`inelastic_impact`,
:mod:`dynsys.step.impact`) and the run bookkeeping (:mod:`dynsys.engines.runlog`).
Every run is bounded: by the number of impacts asked for and by a bound on plate
cycles (:func:`default_max_cycles`), and the result says which bound ended it.
"""

from __future__ import annotations

from dynsys.engines.protocol import get_engine  # noqa: F401  (re-exported: the one way to build an engine)
from dynsys.engines.runlog import default_max_cycles  # noqa: F401  (re-exported)
from dynsys.model.records import RunResult, Start
from dynsys.step.impact import INELASTIC

__all__ = ["inelastic_impact", "default_max_cycles", "get_engine", "simulate", "run_within"]

inelastic_impact = INELASTIC
"""The paper's completely inelastic impact (:data:`dynsys.step.impact.INELASTIC`)."""

# names that moved to their engine's module, resolved lazily for old imports
_MOVED = {
    "HeyokaEngine": "dynsys.engines.heyoka", "EngineOptions": "dynsys.engines.heyoka",
    "DEFAULT_TOL": "dynsys.engines.heyoka", "compile_count": "dynsys.engines.heyoka",
    "REDUCE_EVERY": "dynsys.engines.heyoka", "MAX_STEPS_PER_CHUNK": "dynsys.engines.heyoka",
    "NEAR_ONE_GAMMA": "dynsys.engines.heyoka", "SHORT_FIRST_FLIGHT": "dynsys.engines.heyoka",
    "START_CONTACT_TOL": "dynsys.engines.heyoka",
    "ClosedFormEngine": "dynsys.engines.kernel",  # the kernel's former name
}


def __getattr__(name):
    if name in _MOVED:
        import importlib

        mod = importlib.import_module(_MOVED[name])
        return getattr(mod, "KernelEngine" if name == "ClosedFormEngine" else name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def simulate(
    gamma: float,
    *,
    n_impacts: int = 100,
    transient: int = 0,
    start: Start | None = None,
    max_cycles: float | None = None,
    dense: int = 0,
    engine="heyoka",
    options=None,
    effects=None,
    max_seconds=None,
) -> RunResult:
    """Run the bouncing ball at Γ and return its impact records.

    Parameters
    ----------
    gamma : float
        Dimensionless acceleration Γ = 4π²f²A/g, > 1.
    n_impacts : int, default 100
        Impacts to record (after ``transient``).
    transient : int, default 0
        Impacts to discard first.
    start : Start, optional
        Initial condition (default: at rest on the plate at phase 0).
    max_cycles : float, optional
        Bound on plate cycles (default :func:`default_max_cycles`).
    dense : int, default 0
        Samples per cycle of a dense trajectory (0: none).
    engine : {"heyoka", "kernel"} or Engine, default "heyoka"
        ``simulate`` integrates the flow with heyoka unless told otherwise (the
        analysis layer, maps, orbits and cascades, defaults to the kernel);
        ``"kernel"`` is the closed-form step (``"closed-form"``: its former name).
    options : EngineOptions, optional
        heyoka accuracy options.
    effects : Effects, optional
        The model's effects (default: the paper's); drag needs ``engine="heyoka"``.
    max_seconds : float, Budget or None, default None
        Wall-clock budget (:mod:`dynsys._budget`; None: no limit while running).
        The run ends with ``Status.TIME_LIMIT`` (``bound_reached="seconds"``) when it
        expires, keeping the impacts recorded so far.

    Returns
    -------
    RunResult
        Phases in rad, velocities in g/ω.

    Raises
    ------
    ParameterError
        Before anything runs: a Γ the engine cannot serve, or ``n_impacts +
        transient`` impacts (all logged) that need more memory than the limit or
        more time than ``max_seconds`` even at the fastest per-impact cost
        (:func:`dynsys.engines.runlog.check_run`; without ``max_seconds``, more
        than a day: :data:`dynsys._limits.UNBUDGETED_SECONDS`).
    """
    from dynsys._budget import as_budget
    from dynsys.engines.runlog import _check_run_args, check_run

    if isinstance(engine, str):
        eng = get_engine(engine, options, effects=effects)
    else:
        from dynsys.engines.protocol import resolve_engine

        eng = resolve_engine(engine, effects)
    budget = as_budget(max_seconds)
    gamma, n_impacts, transient, start, max_cycles, dense = _check_run_args(
        gamma, n_impacts, transient, start, max_cycles, dense)
    check_run(eng.name, gamma, n_impacts, transient, budget)
    return run_within(eng, gamma, budget, n_impacts=n_impacts, transient=transient, start=start,
                      max_cycles=max_cycles, dense=dense)


def run_within(engine, gamma: float, budget, **kw) -> RunResult:
    """``engine.run(gamma, **kw)`` within ``budget`` (a :class:`dynsys._budget.Budget`).

    An engine whose ``run`` takes ``max_seconds`` polls it itself (heyoka); another one
    (the kernel, until it polls) runs in a worker process the deadline stops
    (``_run_stoppable``); an unlimited budget runs it here.  For callers that hold an
    engine already (``simulate``, ``energy_report``'s time-average run).
    """
    from dynsys._budget import accepts_budget

    if accepts_budget(engine.run):
        return engine.run(gamma, max_seconds=budget, **kw)
    if budget.limited:
        return _run_stoppable(engine, gamma, kw, budget)
    return engine.run(gamma, **kw)


def _run_task(engine, gamma, kw):
    return engine.run(gamma, **kw)


def _run_stoppable(engine, gamma: float, kw: dict, budget) -> RunResult:
    """A run of an engine that does not poll a budget, in a worker process the deadline can stop.

    The engine's own loop cannot be interrupted part-way, so a run the deadline stops keeps
    nothing (``TIME_LIMIT``, no impacts, the message says so); a run that finishes in time is
    the engine's result unchanged.  (Used until every engine polls ``max_seconds`` itself.)
    """
    from dynsys._budget import OutOfTime, call_stoppable

    try:
        return call_stoppable(_run_task, (engine, gamma, kw), budget)
    except OutOfTime:
        from dynsys.model.records import ImpactRecords, Status

        return RunResult(status=Status.TIME_LIMIT, gamma=gamma, impacts=ImpactRecords.empty(),
                         transient=kw.get("transient", 0), engine=engine.name, bound_reached="seconds",
                         effects=getattr(engine, "effects", None),
                         message=budget.message(f"the {engine.name} engine's run cannot be stopped part-way: "
                                                f"stopped in its worker process, nothing kept of its "
                                                f"{kw['n_impacts']} impacts"))
