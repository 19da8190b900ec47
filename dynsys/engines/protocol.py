"""The engine interface every engine implements, and the registry that names them.

A *map wraps a flow* (DynamicalSystems.jl): the return maps, orbit solvers,
locators and cascades of :mod:`dynsys.orbits` are written against this
interface only, so they run on any engine.  An engine does two things:

* :meth:`Engine.run` — integrate impacts from a start (the flow);
* :meth:`Engine.map_step` — one application of the impact map from an impact at
  a given phase, *with its derivative* (for Newton's method and multipliers).

Registry
--------
:data:`ENGINES` maps a name to ``"module:Class"``; classes are imported on first
use, so naming an engine never loads heyoka or scipy.  :func:`get_engine`
builds one; :func:`default_engine_name` picks the cheapest engine that is exact
for the effects selected.

Units: phases in rad (plate phase ωt), velocities in g/ω.
"""

from __future__ import annotations

import importlib
from typing import Protocol, runtime_checkable

from dynsys._validate import ParameterError
from dynsys.step.kernel import MapStep, failed_step

__all__ = ["MapStep", "failed_step", "Engine", "ENGINES", "get_engine", "resolve_engine", "default_engine_name", "engine_names"]


@runtime_checkable
class Engine(Protocol):
    """What an engine provides (see the module docstring).

    Attributes
    ----------
    name : str
        Registry name, recorded in every result the engine's numbers go into.
    """

    name: str

    def run(self, gamma: float, *, n_impacts: int, transient: int = 0, start=None,
            max_cycles: float | None = None, dense: int = 0):
        """Impacts from ``start`` (:class:`dynsys.model.records.Start`): a :class:`RunResult`."""
        ...

    def map_step(self, phase: float, gamma: float, *, relative_velocity: float = -1.0,
                 impact_law=None) -> MapStep:
        """One impact-map step from an impact at ``phase`` (rad) with landing velocity w⁻ (g/ω).

        ``impact_law`` (a :class:`dynsys.step.impact.ImpactLaw`) overrides the engine's own.
        """
        ...


ENGINES: dict[str, str] = {
    "kernel": "dynsys.engines.kernel:KernelEngine",
    "heyoka": "dynsys.engines.heyoka:HeyokaEngine",
    "closed-form": "dynsys.engines.kernel:KernelEngine",
}
"""Engine name -> ``"module:Class"`` (imported on first use).

Roles: ``"kernel"`` is the closed-form step (:mod:`dynsys.step`), exact for the
paper's model and the default; ``"heyoka"`` integrates the hybrid ODE with event
detection (the independent check, and the engine for effects without a closed
form, such as drag).  ``"closed-form"`` is the kernel's former name (same class;
results say ``"kernel"``)."""


def engine_names() -> tuple[str, ...]:
    """The registered engine names."""
    return tuple(ENGINES)


def _engine_class(name: str):
    if name not in ENGINES:
        raise ParameterError("engine", name, f"must be one of {sorted(ENGINES)}")
    mod, cls = ENGINES[name].split(":")
    return getattr(importlib.import_module(mod), cls)


_INSTANCES: dict = {}


def get_engine(name: str = "heyoka", options=None, *, effects=None) -> Engine:
    """A new engine by registry name, configured for ``effects`` (and heyoka ``options``).

    Only heyoka integrates effects without a closed form (drag, and restitution
    with drag): asking another engine for drag, or for options, is an error
    naming the argument (never ignored).
    """
    cls = _engine_class(name)
    kw = {}
    if effects is not None and not effects.is_paper:
        if name != "heyoka" and effects.drag is not None:
            raise ParameterError("effects", effects, f"engine {name!r} has no drag: use engine='heyoka'")
        if name == "heyoka":
            kw["effects"] = effects
        elif effects.restitution > 0.0:
            raise ParameterError("effects", effects,
                                 f"engine {name!r} runs r = 0 only; r > 0 orbits and runs are in dynsys.orbits.restitution")
    if options is not None:
        if name != "heyoka":
            raise ParameterError("options", options, f"engine {name!r} takes no options")
        return cls(options, **kw)
    return cls(**kw)


def resolve_engine(engine=None, effects=None) -> Engine:
    """An Engine from a registry name, an Engine instance, or None (the default for ``effects``).

    Named engines are built once per process per ``effects`` and reused (they hold
    no run state).
    """
    if engine is None:
        engine = default_engine_name(effects)
    if isinstance(engine, str):
        key = (engine, None if effects is None or effects.is_paper else effects)
        hit = _INSTANCES.get(key)
        if hit is None:
            hit = _INSTANCES[key] = get_engine(engine, effects=key[1])
        return hit
    if hasattr(engine, "run") and hasattr(engine, "map_step") and hasattr(engine, "name"):
        return engine
    raise ParameterError("engine", engine, f"must be an engine name {sorted(ENGINES)} or an Engine instance")


def default_engine_name(effects=None) -> str:
    """The cheapest registered engine that is exact for ``effects`` (default: the paper's model).

    The kernel is exact where the flight has a closed form (no drag: r = 0 here,
    r > 0 in :mod:`dynsys.orbits.restitution`'s 2-D map on the kernel's flight);
    heyoka integrates everything else: drag, with or without restitution (its
    r > 0 runs chatter by the same rule, :mod:`dynsys.model.chatter`).
    """
    drag = getattr(effects, "drag", None)
    if drag is None:
        return "kernel"
    return "heyoka"
