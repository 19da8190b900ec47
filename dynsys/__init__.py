"""dynsys: a completely inelastic ball on a sinusoidally vibrating plate.

The model of Miao, Sui & Wei, Phys. Rev. E 63, 031304 (2001), as a hybrid ODE
integrated by heyoka, with return maps, bifurcations, the paper's Cases I-IV,
energy input and granular temperature.

Units: SI at the edges (:mod:`dynsys.params`, energy and temperature outputs);
inside, phase tau = ω t (rad), lengths g/ω², velocities g/ω.
"""

from ._validate import ParameterError
from .engine import (
    DEFAULT_TOL,
    ClosedFormEngine,
    EngineOptions,
    HeyokaEngine,
    default_max_cycles,
    get_engine,
    inelastic_impact,
    simulate,
)
from .flight import Flight, find_landing
from .model import Mode, takeoff_phase, window_end_phase
from .params import (
    PAPER_FREQUENCY_HZ,
    PAPER_GRAINS,
    STANDARD_GRAVITY,
    Drive,
    Grains,
    critical_gamma,
    paper_drive,
)
from .records import ImpactRecords, RunResult, Start, Status, Trajectory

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
]
