"""``dynsys energy --gamma G [--energy-model NAME] [--json]``: power input P and temperature E₀ at one Γ."""

from __future__ import annotations

import sys

from dynsys._limits import check_engine_gamma
from dynsys._validate import check_choice
from dynsys.physics.energy import DEFAULT_ENERGY_MODEL, ENERGY_MODELS, energy_report
from dynsys.config.params import PAPER_GRAINS
from dynsys.physics.thermal import HAFF_GAMMA

from . import DRAG_HELP, DRIVE_FLAGS, budget_from_args, drag_engine, drive_from_args, effects_from_args, exit_code

NAME = "energy"
HELP = "mean power input P (W) and granular temperature E₀ (J) per grain at one Γ (paper Eqs. 6-16)"


FLAGS = {**DRIVE_FLAGS, "e": "--e", "lam": "--lam", "m": "--m", "haff_gamma": "--haff-gamma", "energy_model": "--energy-model"}
"""Python parameter -> flag, for error messages (dynsys.cli)."""

def add_arguments(p) -> None:
    p.add_argument("--gamma", type=float, required=True, help="dimensionless acceleration Γ = 4π²f²A/g (> 1)")
    p.add_argument("--energy-model", default=DEFAULT_ENERGY_MODEL, metavar="NAME",
                   help=f"energy per collision: {' | '.join(ENERGY_MODELS)} (default {DEFAULT_ENERGY_MODEL}: "
                        "(m/2)(V⁻-u)²; paper-eq6: Eq. (6) as printed)")
    p.add_argument("--haff-gamma", type=float, default=HAFF_GAMMA,
                   help=f"Haff constant γ of Eq. (7) (default {HAFF_GAMMA:g}, the value implied by Eq. (9))")
    p.add_argument("--frequency", type=float, default=None, help="driving frequency f, Hz (default 20)")
    p.add_argument("--g", type=float, default=None, help="gravitational acceleration, m/s² (default 9.80665)")
    p.add_argument("--e", type=float, default=PAPER_GRAINS.e, help=f"restitution of the grains (default {PAPER_GRAINS.e})")
    p.add_argument("--lam", type=float, default=PAPER_GRAINS.lam,
                   help=f"mean grain separation λ, m (default {PAPER_GRAINS.lam:g})")
    p.add_argument("--m", type=float, default=PAPER_GRAINS.m, help=f"grain mass, kg (default {PAPER_GRAINS.m:g})")
    p.add_argument("--restitution", type=float, default=0.0,
                   help="ball-plate restitution r in [0, 1) (default 0: the paper); a rebound dissipates (1-r²) of "
                        "the relative kinetic energy, and Eq. (6) does not apply")
    p.add_argument("--drag", default=None, metavar="LAW:COEFF", help=DRAG_HELP)
    p.add_argument("--json", action="store_true", help="print one JSON object (keys carry units)")


def run(args) -> int:
    model = check_choice("--energy-model", args.energy_model, ENERGY_MODELS)
    budget = budget_from_args(args)
    drive = drive_from_args(args)
    grains = PAPER_GRAINS.replace(e=args.e, lam=args.lam, m=args.m)
    from dynsys.orbits.returnmap import MAX_PERIOD, TRANSIENT
    from dynsys.physics.energy import FALLBACK_IMPACTS, FALLBACK_TRANSIENT

    # worst case: the orbit search, then (no periodic orbit) the time-average run
    check_engine_gamma("--gamma", drive.gamma, "heyoka",
                       TRANSIENT + 2 * (MAX_PERIOD + 1) + 8 + FALLBACK_IMPACTS + FALLBACK_TRANSIENT,
                       impacts_argument="the orbit search and time-average run")
    effects = effects_from_args(args)
    engine = drag_engine(effects, drive) if effects.drag is not None else None
    rep = energy_report(drive.gamma, drive=drive, grains=grains, energy_model=model, haff_gamma=args.haff_gamma,
                        effects=None if effects.is_paper else effects, engine=engine, max_seconds=budget)
    if args.json:
        from dynsys.cli import emit_json

        emit_json(rep.to_dict())
        return _status(rep)
    case = f"Case {rep.case}" if rep.case != "other" else "no paper case (other)"
    print(f"# Γ = {rep.gamma:g}, f = {drive.frequency_hz:g} Hz, g = {drive.g:g} m/s²; e = {grains.e:g}, "
          f"λ = {grains.lam:g} m, m = {grains.m:g} kg, Haff γ = {rep.haff_gamma:g}; energy model {model}")
    print(f"# orbit {rep.signature}: {case}; {rep.method}; status {rep.status}")
    print(f"# {rep.message}")
    print(f"mean power input P     = {rep.power_W:.10g} W per grain")
    how = "self-consistent thermal cycle" if rep.periodic else "time average of the thermal history along the run"
    print(f"temperature E0         = {rep.temperature_J:.10g} J per grain ({how})")
    if rep.paper is not None and rep.paper.applicable:
        print(f"temperature E0, paper  = {rep.paper.temperature_J:.10g} J per grain ({rep.paper.equation})")
    elif rep.paper is not None:
        print(f"# paper formula: {rep.paper.message}")
    if rep.periodic:
        print(f"λ→0 asymptote of E0    = {rep.asymptotic_temperature_J:.10g} J per grain")
        print(f"{'#':>3} {'phase/rad':>12} {'sticks':>6} {'V-/(m/s)':>12} {'u/(m/s)':>12} {'dE/J':>14} "
              f"{'v0/(m/s)':>12} {'interval/s':>12}")
        for i, c in enumerate(rep.collisions()):
            print(f"{i:3d} {c['phase']:12.9f} {'yes' if c['sticks'] else 'no':>6} {c['v_ball_m_s']:12.6f} "
                  f"{c['v_plate_m_s']:12.6f} {c['delta_E_J']:14.6e} {c['v0_m_s']:12.6f} {c['interval_s']:12.6f}")
    return _status(rep)


def _status(rep) -> int:
    """The exit status of the report's status (docs/status.md); a reason on stderr if not completed."""
    if not rep.ok:
        print(f"dynsys energy: {rep.status}: {rep.status.message}", file=sys.stderr)
    return exit_code(rep.status)
