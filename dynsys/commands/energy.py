"""``dynsys energy --gamma G [--energy-model NAME] [--json]``: power input P and temperature E₀ at one Γ."""

from __future__ import annotations

from dynsys._limits import check_engine_gamma
from dynsys._validate import check_choice
from dynsys._vocabulary import add, record_file
from dynsys.config.params import PAPER_GRAINS
from dynsys.physics.energy import DEFAULT_ENERGY_MODEL, ENERGY_MODELS, energy_report
from dynsys.physics.thermal import HAFF_GAMMA

from . import DRIVE_FLAGS, drag_engine, drive_from_args, effects_from_args

NAME = "energy"

FLAGS = {**DRIVE_FLAGS, "e": "--e", "lam": "--lam", "m": "--m", "haff_gamma": "--haff-gamma", "energy_model": "--energy-model"}
"""Python parameter -> flag, for error messages (dynsys.cli)."""


def add_arguments(p) -> None:
    add(p, "gamma", required=True)
    add(p, "energy_model", default=DEFAULT_ENERGY_MODEL, note=f"{' | '.join(ENERGY_MODELS)}; dissipated: "
        "(m/2)(V⁻-u)², paper-eq6: Eq. (6) as printed")
    add(p, "haff_gamma", default=HAFF_GAMMA, note="the default is the value implied by Eq. (9)")
    add(p, "frequency", default=None, default_text="20")
    add(p, "g", default=None, default_text="9.80665")
    add(p, "e", default=PAPER_GRAINS.e)
    add(p, "lam", default=PAPER_GRAINS.lam, note="the mean separation of the paper's Haff cooling")
    add(p, "m", default=PAPER_GRAINS.m)
    add(p, "restitution", default=0.0, note="a rebound dissipates (1-r²) of the relative kinetic energy, and Eq. (6) "
        "does not apply")
    add(p, "drag", default=None)
    add(p, "figure", default=None, note="the energy cycle (EnergyReport.plot)")
    add(p, "json", note="keys carry units")
    add(p, "out", type=record_file, note="the --json record, as a .json file")


def compute(args, budget):
    """The energy report of the command line (validated; runs within ``budget``)."""
    model = check_choice("--energy-model", args.energy_model, ENERGY_MODELS)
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
    return energy_report(drive.gamma, drive=drive, grains=grains, energy_model=model, haff_gamma=args.haff_gamma,
                         effects=None if effects.is_paper else effects, engine=engine, max_seconds=budget)


def to_record(rep, args, budget) -> dict:
    """:meth:`EnergyReport.to_dict`."""
    return rep.to_dict()


def notes(rep) -> list:
    """The reason on stderr when the report did not complete."""
    return [] if rep.ok else [f"{rep.status}: {rep.status.message}"]


def show(rep, args) -> None:
    drive = drive_from_args(args)
    grains = PAPER_GRAINS.replace(e=args.e, lam=args.lam, m=args.m)
    case = f"Case {rep.case}" if rep.case != "other" else "no paper case (other)"
    print(f"# Γ = {rep.gamma:g}, f = {drive.frequency_hz:g} Hz, g = {drive.g:g} m/s²; e = {grains.e:g}, "
          f"λ = {grains.lam:g} m, m = {grains.m:g} kg, Haff γ = {rep.haff_gamma:g}; energy model {args.energy_model}")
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
