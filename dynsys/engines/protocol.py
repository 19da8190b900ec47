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

import dataclasses
import importlib
import math
from typing import Protocol, runtime_checkable

from dynsys._validate import ParameterError

__all__ = ["MapStep", "Engine", "ENGINES", "get_engine", "default_engine_name", "engine_names"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class MapStep:
    """One application of the impact map (result of :func:`impact_map`).

    Attributes
    ----------
    ok : bool
        False if the landing solve or the engine run failed (see ``message``).
    phase : float
        Phase of the next impact, mod 2π, rad.
    cycles : int
        Whole plate cycles from the input impact to the next one: the next impact
        is at absolute phase ``2π·cycles + phase`` when the input impact is at
        its phase in [0, 2π).
    relative_velocity : float
        Landing relative velocity ``w⁻ = V⁻ - u`` of the next impact (<= 0), g/ω.
    flight_time : float
        Duration Δ of the flight that ends at the next impact, rad.
    stuck : bool
        True if the *input* collision sticks (the ball waits for the take-off
        instant tau_s, Eq. (1)); False if it is instantaneous.
    stick_time : float
        Time spent stuck after the input collision, rad (0 if instantaneous).
    departure_phase : float
        Phase of the departure (mod 2π), rad: the input phase, or tau_s.
    derivative : float
        dφ_{i+1}/dφ_i = Δ (1 - Γ sin φ_i)/(-w⁻) (0 after sticking); ±inf at a
        grazing landing (w⁻ = 0).
    velocity_derivative : float
        dw⁻_{i+1}/dφ_i, g/ω per rad (0 after sticking).
    derivative_w, velocity_derivative_w : float
        dφ_{i+1}/dw⁻_i (rad per g/ω) and dw⁻_{i+1}/dw⁻_i: zero for the completely
        inelastic impact (it forgets w⁻); nonzero with restitution r > 0.
    message : str
    """

    ok: bool
    phase: float
    cycles: int
    relative_velocity: float
    flight_time: float
    stuck: bool
    stick_time: float
    departure_phase: float
    derivative: float
    velocity_derivative: float
    derivative_w: float = 0.0
    velocity_derivative_w: float = 0.0
    message: str = ""

    @property
    def jacobian(self):
        """2x2 Jacobian of (φ, w⁻) -> (φ', w⁻') (rows: φ', w⁻'; columns: φ, w⁻).

        For the completely inelastic impact the pre-impact velocity is destroyed,
        so the second column is zero and the multipliers are {0, derivative}.
        """
        import numpy as np

        return np.array([[self.derivative, self.derivative_w], [self.velocity_derivative, self.velocity_derivative_w]])


def failed_step(message: str, *, stuck: bool = False, stick_time: float = math.nan,
                departure_phase: float = math.nan) -> MapStep:
    """A :class:`MapStep` with ``ok=False`` and NaN numbers (one place for the failure shape)."""
    nan = math.nan
    return MapStep(ok=False, phase=nan, cycles=0, relative_velocity=nan, flight_time=nan, stuck=stuck,
                   stick_time=stick_time, departure_phase=departure_phase, derivative=nan,
                   velocity_derivative=nan, message=message)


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

    def map_step(self, phase: float, gamma: float, *, relative_velocity: float = -1.0) -> MapStep:
        """One impact-map step from an impact at ``phase`` (rad) with landing velocity w⁻ (g/ω)."""
        ...


ENGINES: dict[str, str] = {
    "heyoka": "dynsys.engines.heyoka:HeyokaEngine",
    "closed-form": "dynsys.engines.engine:ClosedFormEngine",
}
"""Engine name -> ``"module:Class"`` (imported on first use)."""


def engine_names() -> tuple[str, ...]:
    """The registered engine names."""
    return tuple(ENGINES)


def _engine_class(name: str):
    if name not in ENGINES:
        raise ParameterError("engine", name, f"must be one of {sorted(ENGINES)}")
    mod, cls = ENGINES[name].split(":")
    return getattr(importlib.import_module(mod), cls)


def get_engine(name: str = "heyoka", **options) -> Engine:
    """An engine by registry name, built with ``options`` (engine-specific keywords)."""
    return _engine_class(name)(**options)


def default_engine_name(effects=None) -> str:
    """The cheapest registered engine that is exact for ``effects`` (default: the paper's model).

    A closed-form engine is exact where the flight has a closed form (no drag);
    heyoka integrates everything else.
    """
    drag = getattr(effects, "drag", None)
    if drag is None and "kernel" in ENGINES:
        return "kernel"
    if drag is None:
        return "closed-form"
    return "heyoka"
