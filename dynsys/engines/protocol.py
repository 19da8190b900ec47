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
from dynsys.step.kernel import MapStep, MapSteps, failed_step, steps_record

__all__ = ["MapStep", "MapSteps", "failed_step", "Engine", "ENGINES", "get_engine", "resolve_engine",
           "default_engine_name", "engine_names", "map_steps", "check_engine_effects"]


@runtime_checkable
class Engine(Protocol):
    """What an engine provides (see the module docstring).

    Attributes
    ----------
    name : str
        Registry name, recorded in every result the engine's numbers go into.
    effects : Effects
        The effects the engine's model was built from (restitution, drag).
    """

    name: str
    effects: object

    def run(self, gamma: float, *, n_impacts: int, transient: int = 0, start=None,
            max_cycles: float | None = None, dense: int = 0):
        """Impacts from ``start`` (:class:`dynsys.model.records.Start`): a :class:`RunResult`."""
        ...

    def map_step(self, phase: float, gamma: float, *, relative_velocity: float | None = None,
                 impact_law=None) -> MapStep:
        """One impact-map step from the impact (``phase`` rad, w⁻ = ``relative_velocity`` g/ω).

        The map's state is (φ, w⁻) for every effect set; the paper's r = 0 map
        forgets w⁻ (it may be omitted then).  ``impact_law`` (a
        :class:`dynsys.step.impact.ImpactLaw`) overrides the engine's own.
        """
        ...


def map_steps(engine, phase: float, gamma: float, m: int, *, relative_velocity: float | None = None,
              jacobians: bool = True) -> MapSteps:
    """``m`` composed map steps of ``engine`` from (phase, w⁻) (:class:`dynsys.step.kernel.MapSteps`).

    The engine's own ``map_steps`` when it has one (the kernel's compiled
    composition), else its ``map_step`` applied m times and composed here.
    """
    own = getattr(engine, "map_steps", None)
    if own is not None:
        return own(phase, gamma, m, relative_velocity=relative_velocity, jacobians=jacobians)
    steps = []
    p, w = phase, relative_velocity
    for _ in range(m):
        st = engine.map_step(p, gamma, relative_velocity=w)
        steps.append(st)
        if not st.ok:
            break
        p, w = st.phase, st.relative_velocity
    return steps_record(steps, engine=engine.name)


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
    """A new engine by registry name, built for ``effects`` (and heyoka ``options``).

    The kernel serves every effect with a closed-form flight (restitution, with
    chattering); only heyoka integrates drag.  Asking another engine for drag, or
    for options, is an error naming the argument (never ignored).
    """
    cls = _engine_class(name)
    kw = {}
    if effects is not None and not effects.is_paper:
        if name != "heyoka" and effects.drag is not None:
            raise ParameterError("effects", effects, f"engine {name!r} has no drag: use engine='heyoka'")
        kw["effects"] = effects
    if options is not None:
        if name != "heyoka":
            raise ParameterError("options", options, f"engine {name!r} takes no options")
        return cls(options, **kw)
    return cls(**kw)


def check_engine_effects(engine, effects) -> None:
    """Refuse an engine instance whose model differs from the call's ``effects`` (both named)."""
    from dynsys.config.effects import Effects

    want = Effects() if effects is None else effects
    have = getattr(engine, "effects", None)
    if have is None:
        if not want.is_paper:
            raise ParameterError("engine", engine, f"has no effects attribute, and the call asks for {want!r}: "
                                                   "an engine must say which model it integrates")
        return
    if have != want:
        raise ParameterError("engine", f"<{getattr(engine, 'name', type(engine).__name__)} engine>",
                             f"was built with {have!r} but the call asks for {want!r}: build the engine with the "
                             "same effects, or pass its name")


def resolve_engine(engine=None, effects=None) -> Engine:
    """An Engine from a registry name, an Engine instance, or None (the default for ``effects``).

    Named engines are built once per process per ``effects`` and reused (they hold
    no run state).  An instance must have been built with the same ``effects``
    (:func:`check_engine_effects`); with ``effects=None`` an instance is taken
    with its own.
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
        if effects is not None:
            check_engine_effects(engine, effects)
        return engine
    raise ParameterError("engine", engine, f"must be an engine name {sorted(ENGINES)} or an Engine instance")


def default_engine_name(effects=None) -> str:
    """The cheapest registered engine that is exact for ``effects`` (default: the paper's model).

    The kernel is exact where the flight has a closed form (no drag; any
    restitution, with the chatter rule of :mod:`dynsys.model.chatter`); heyoka
    integrates everything else: drag, with or without restitution (its r > 0 runs
    chatter by the same rule).
    """
    drag = getattr(effects, "drag", None)
    if drag is None:
        return "kernel"
    return "heyoka"
