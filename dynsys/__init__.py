"""dynsys: a completely inelastic ball on a sinusoidally vibrating plate.

The model of Miao, Sui & Wei, Phys. Rev. E 63, 031304 (2001), as a hybrid ODE
integrated by heyoka, with return maps, bifurcations, the paper's Cases I-IV,
energy input and granular temperature.

Units: SI at the edges (:mod:`dynsys.params`, energy and temperature outputs);
inside, phase tau = ω t (rad), lengths g/ω², velocities g/ω.
"""

from dynsys._validate import ParameterError
from dynsys.engines.engine import (
    DEFAULT_TOL,
    ClosedFormEngine,
    EngineOptions,
    HeyokaEngine,
    default_max_cycles,
    get_engine,
    inelastic_impact,
    simulate,
)
from dynsys.step.flight import Flight, find_landing
from dynsys.model.hybrid import Mode, takeoff_phase, window_end_phase
from dynsys.config.params import (
    PAPER_FREQUENCY_HZ,
    PAPER_GRAINS,
    STANDARD_GRAVITY,
    Drive,
    Grains,
    critical_gamma,
    paper_drive,
)
from dynsys.model.records import ImpactRecords, RunResult, Start, Status, Trajectory
from dynsys.orbits.returnmap import (
    MAX_PERIOD,
    ORBIT_TOL,
    TRANSIENT,
    MapStep,
    OrbitStatus,
    PeriodicOrbit,
    TakeoffStep,
    continue_orbit,
    find_orbit,
    flight_locked_orbit,
    flip_branch,
    impact_map,
    iterate_map,
    solve_orbit,
    takeoff_map,
)
from dynsys.orbits.bifurcation import (
    BifurcationPoint,
    CascadeTable,
    Family,
    cascade,
    family_graph,
    grazing_gamma,
    itinerary,
    locate_transition,
    loss_of_sticking_gamma,
    onset_of_sticking_gamma,
    period_doubling_gamma,
)
# `sweep` and `classify` stay module names (dynsys.sweep.sweep, dynsys.classify.classify):
# re-exporting the functions under the same names would shadow the submodules.
from dynsys.explore.sweeps import LaneState, SweepResult, lane_map, load_sweep, run_lanes
from dynsys.explore.scenes import Plan, Scene, SceneReport, build_plan, default_scene_text, load_scene, parse_scene, run_scene
from dynsys.orbits.classification import CASE_DEFINITIONS, CASES, Classification, classify_gamma
from dynsys.physics.energy import (
    DEFAULT_ENERGY_MODEL,
    ENERGY_MODELS,
    CollisionCycle,
    EnergyReport,
    collision_energy,
    energy_report,
    mean_power,
    run_mean_power,
)
from dynsys.physics.thermal import (
    HAFF_GAMMA,
    ThermalCycle,
    asymptotic_temperature,
    e0_eq9,
    e0_eq14,
    e0_eq15,
    e0_eq16,
    paper_temperature,
    thermal_cycle,
    thermal_history,
    v0_eq8,
    weak_cooling_temperature,
)

__version__ = "0.1.0"

__all__ = [
    "ParameterError",
    "DEFAULT_TOL",
    "ClosedFormEngine",
    "EngineOptions",
    "HeyokaEngine",
    "default_max_cycles",
    "get_engine",
    "inelastic_impact",
    "simulate",
    "Flight",
    "find_landing",
    "Mode",
    "takeoff_phase",
    "window_end_phase",
    "PAPER_FREQUENCY_HZ",
    "PAPER_GRAINS",
    "STANDARD_GRAVITY",
    "Drive",
    "Grains",
    "critical_gamma",
    "paper_drive",
    "ImpactRecords",
    "RunResult",
    "Start",
    "Status",
    "Trajectory",
    # return maps and periodic orbits
    "MAX_PERIOD",
    "ORBIT_TOL",
    "TRANSIENT",
    "MapStep",
    "OrbitStatus",
    "PeriodicOrbit",
    "TakeoffStep",
    "continue_orbit",
    "find_orbit",
    "flight_locked_orbit",
    "flip_branch",
    "impact_map",
    "iterate_map",
    "solve_orbit",
    "takeoff_map",
    # bifurcations
    "BifurcationPoint",
    "CascadeTable",
    "Family",
    "cascade",
    "family_graph",
    "grazing_gamma",
    "itinerary",
    "locate_transition",
    "loss_of_sticking_gamma",
    "onset_of_sticking_gamma",
    "period_doubling_gamma",
    # sweeps and scenes
    "LaneState",
    "SweepResult",
    "lane_map",
    "load_sweep",
    "run_lanes",
    "Plan",
    "Scene",
    "SceneReport",
    "build_plan",
    "default_scene_text",
    "load_scene",
    "parse_scene",
    "run_scene",
    # classification
    "CASE_DEFINITIONS",
    "CASES",
    "Classification",
    "classify_gamma",
    # energy and temperature
    "DEFAULT_ENERGY_MODEL",
    "ENERGY_MODELS",
    "CollisionCycle",
    "EnergyReport",
    "collision_energy",
    "energy_report",
    "mean_power",
    "run_mean_power",
    "HAFF_GAMMA",
    "ThermalCycle",
    "asymptotic_temperature",
    "e0_eq9",
    "e0_eq14",
    "e0_eq15",
    "e0_eq16",
    "paper_temperature",
    "thermal_cycle",
    "thermal_history",
    "v0_eq8",
    "weak_cooling_temperature",
]
