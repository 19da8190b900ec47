"""dynsys: a ball on a sinusoidally vibrating plate, as a hybrid dynamical system.

The core is the completely inelastic ball of Miao, Sui & Wei, Phys. Rev. E 63,
031304 (2001); restitution (with chattering) and air drag are effects a model
can select (:class:`Effects`).  One obvious entry point per job:

=====================  ===============================================================
:func:`simulate`       impacts from a start (heyoka by default; ``engine="kernel"``)
:func:`find_orbit`     the attracting periodic orbit from a start (or a census of starts), its multipliers and Case I–IV
:func:`attractors`     every attractor many starts reach at one Γ, with basin fractions
:func:`attractors_across`  every attractor followed across Γ (or r): fractions, births, deaths
:func:`basins`         the basin image over take-off phase × velocity (xarray, figure)
:func:`continue_orbit` a branch of periodic orbits through folds, with its bifurcations
:func:`lyapunov_exponents`  both Lyapunov exponents of the impact map
:func:`classify`       Case I–IV or "other" for an orbit (``orbit.case`` is the same)
:func:`cascade`        located bifurcation points of a band (or the r > 0 cascade)
:func:`energy_report`  power input P (W) and granular temperature E₀ (J), Eqs. (6)–(16)
:func:`sweep`          impacts at many Γ, in parallel (:func:`gamma_grid` makes Γ grids)
:func:`layer_sweep`    the granular layer itself (``dynsys.layer.simulate``) over a (Γ, N, e) grid
:func:`run_scene`      a TOML scene: only what its outputs need, plus ``report.html``
:func:`load`           reopen saved results (npz, netCDF, Zarr) as labelled data
:func:`get_engine`     an engine by name (``"kernel"``, ``"heyoka"``)
=====================  ===============================================================

Figures live in :mod:`dynsys.plot`; everything else stays importable from the
layer subpackages (``dynsys.config``, ``model``, ``step``, ``engines``,
``orbits``, ``physics``, ``explore``), documented in the API reference.

Units: SI at the edges (:class:`Drive`, :class:`Grains`, energy and temperature
outputs); inside, phase τ = ωt (rad), lengths g/ω², velocities g/ω.
"""
from __future__ import annotations

import importlib

from dynsys._version import __version__  # noqa: E402  (one place: dynsys/_version.py)

# Every public name is imported from its module on first use (module-level
# __getattr__, PEP 562): ``import dynsys`` loads no numpy, scipy, heyoka,
# networkx or matplotlib, and a command pays only for what it uses.
_PUBLIC: dict[str, tuple[str, str]] = {
    # entry points
    "simulate": ("dynsys.engines.engine", "simulate"),
    "find_orbit": ("dynsys.orbits.search", "find_orbit"),
    "attractors": ("dynsys.orbits.attractors", "attractors"),
    "attractors_across": ("dynsys.orbits.across", "attractors_across"),
    "basins": ("dynsys.explore.basins", "basins"),
    "hysteresis_diagram": ("dynsys.orbits.diagrams", "hysteresis_diagram"),
    "classify": ("dynsys.orbits.classification", "classify"),
    "cascade": ("dynsys.orbits.bifurcation", "cascade"),
    "energy_report": ("dynsys.physics.energy", "energy_report"),
    "sweep": ("dynsys.explore.sweeps", "sweep"),
    "layer_sweep": ("dynsys.explore.layer_sweeps", "layer_sweep"),
    "gamma_grid": ("dynsys.explore.sweeps", "gamma_grid"),
    "run_scene": ("dynsys.explore.scenes", "run_scene"),
    "load": ("dynsys.explore.labelled", "load"),
    "get_engine": ("dynsys.engines.engine", "get_engine"),
    "continue_orbit": ("dynsys.orbits.continuation", "continue_orbit"),
    "lyapunov_exponents": ("dynsys.orbits.lyapunov", "lyapunov_exponents"),
    # configuration records
    "Drive": ("dynsys.config.params", "Drive"),
    "Grains": ("dynsys.config.params", "Grains"),
    "Effects": ("dynsys.config.effects", "Effects"),
    "Drag": ("dynsys.config.effects", "Drag"),
    "Start": ("dynsys.model.records", "Start"),
    "EngineOptions": ("dynsys.engines.heyoka", "EngineOptions"),
    # results and their one status vocabulary
    "Status": ("dynsys.model.records", "Status"),
    "RunResult": ("dynsys.model.records", "RunResult"),
    "ImpactRecords": ("dynsys.model.records", "ImpactRecords"),
    "PeriodicOrbit": ("dynsys.orbits.returnmap", "PeriodicOrbit"),
    "Starts": ("dynsys.orbits.starts", "Starts"),
    "AttractorCensus": ("dynsys.orbits.census", "AttractorCensus"),
    "AttractorsAcross": ("dynsys.orbits.across", "AttractorsAcross"),
    "Attractor": ("dynsys.orbits.census", "Attractor"),
    "BasinImage": ("dynsys.explore.basins", "BasinImage"),
    "HysteresisDiagram": ("dynsys.orbits.diagrams", "HysteresisDiagram"),
    "Classification": ("dynsys.orbits.classification", "Classification"),
    "CascadeTable": ("dynsys.orbits.bifurcation", "CascadeTable"),
    "BifurcationPoint": ("dynsys.orbits.bifurcation", "BifurcationPoint"),
    "Branch": ("dynsys.orbits.continuation", "Branch"),
    "SpecialPoint": ("dynsys.orbits.continuation", "SpecialPoint"),
    "ContinuationParameters": ("dynsys.orbits.continuation", "ContinuationParameters"),
    "Lyapunov": ("dynsys.orbits.lyapunov", "Lyapunov"),
    "MapStep": ("dynsys.step.kernel", "MapStep"),
    "EnergyReport": ("dynsys.physics.energy", "EnergyReport"),
    "SweepResult": ("dynsys.explore.sweeps", "SweepResult"),
    "LayerResult": ("dynsys.layer.records", "LayerResult"),
    "LayerSweep": ("dynsys.explore.layer_sweeps", "LayerSweep"),
    "SceneReport": ("dynsys.explore.scenes", "SceneReport"),
    "ParameterError": ("dynsys._validate", "ParameterError"),
    # closed forms of the dynamics (docs/cascade.md)
    "loss_of_sticking_gamma": ("dynsys.orbits.bifurcation", "loss_of_sticking_gamma"),
    "period_doubling_gamma": ("dynsys.orbits.bifurcation", "period_doubling_gamma"),
    "onset_of_sticking_gamma": ("dynsys.orbits.bifurcation", "onset_of_sticking_gamma"),
    "grazing_gamma": ("dynsys.orbits.bifurcation", "grazing_gamma"),
    # named defaults
    "STANDARD_GRAVITY": ("dynsys.config.params", "STANDARD_GRAVITY"),
    "PAPER_FREQUENCY_HZ": ("dynsys.config.params", "PAPER_FREQUENCY_HZ"),
    "PAPER_GRAINS": ("dynsys.config.params", "PAPER_GRAINS"),
}

__all__ = [*_PUBLIC, "__version__"]

_SUBPACKAGES = ("config", "model", "step", "engines", "orbits", "physics", "layer", "explore", "plot", "cli",
                "commands")


def __getattr__(name: str):
    if name in _PUBLIC:
        mod, attr = _PUBLIC[name]
        value = getattr(importlib.import_module(mod), attr)
        globals()[name] = value  # cache: the next access is a plain attribute
        return value
    if name in _SUBPACKAGES:
        return importlib.import_module(f"dynsys.{name}")
    raise AttributeError(f"module 'dynsys' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_PUBLIC) | set(_SUBPACKAGES))
