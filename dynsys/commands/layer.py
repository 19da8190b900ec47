"""``dynsys layer --gamma G --grains N --e E [--json]``: the granular layer itself (a 1-D column of N grains).

Runs :func:`dynsys.layer.simulate` (the event-driven column, ``docs/layer.md``)
and prints its summary: power input and dissipation per grain, granular
temperature (the paper's E₀, J per grain), the layer's period and its plate
collisions, beside the single ball's P and E₀ at the same Γ when ``--ball``
is given.  JSON: ``summary`` (status, counts, powers in (g/ω)²/rad and W, the
temperature in (g/ω)² and J, period), ``config``, ``drive``, ``grains``,
``units``, and with ``--arrays`` every array of the
:class:`~dynsys.layer.records.LayerResult`.  Exit status 0 if the run
completed, 1 otherwise (the message says which bound ended it).
"""

from __future__ import annotations

from dynsys._validate import check_nonnegative, check_positive

from . import DRIVE_FLAGS, drive_from_args

NAME = "layer"
HELP = "simulate the granular layer itself: a 1-D column of N grains on the plate (event-driven, docs/layer.md)"

FLAGS = {**DRIVE_FLAGS, "n_grains": "--grains", "e": "--e", "restitution": "--restitution",
         "contact_time": "--contact-time", "lam": "--lam", "m": "--m", "diameter": "--diameter",
         "spread": "--spread", "seed": "--seed", "cycles": "--cycles", "transient_cycles": "--transient",
         "samples_per_cycle": "--samples", "max_events": "--max-events", "max_seconds": "--max-seconds"}
"""Python parameter -> flag, for error messages (dynsys.cli)."""


def add_arguments(p) -> None:
    from dynsys.config.params import PAPER_GRAINS
    from dynsys.layer.engine import (DEFAULT_CONTACT_TIME_S, DEFAULT_CYCLES, DEFAULT_SAMPLES_PER_CYCLE,
                                     DEFAULT_TRANSIENT_CYCLES)

    p.add_argument("--gamma", type=float, required=True, help="dimensionless acceleration Γ = 4π²f²A/g (> 1)")
    p.add_argument("--grains", type=int, required=True, help="number of grains N (>= 1)")
    p.add_argument("--e", type=float, required=True, help="restitution between grains, in [0, 1]")
    p.add_argument("--restitution", type=float, default=0.0,
                   help="grain-plate restitution r in [0, 1] (default 0: the paper's completely inelastic plate)")
    p.add_argument("--contact-time", type=float, default=DEFAULT_CONTACT_TIME_S,
                   help=f"TC model contact duration t_c, s (default {DEFAULT_CONTACT_TIME_S:g}; 0: no TC model, "
                        "inelastic collapse then ends the run)")
    p.add_argument("--lam", type=float, default=PAPER_GRAINS.lam,
                   help=f"gap λ between grains at the start, m (default {PAPER_GRAINS.lam:g})")
    p.add_argument("--m", type=float, default=PAPER_GRAINS.m, help=f"grain mass, kg (default {PAPER_GRAINS.m:g})")
    p.add_argument("--diameter", type=float, default=0.0, help="grain diameter, m (default 0: point grains)")
    p.add_argument("--spread", type=float, default=0.0, help="random start velocities about the plate's, m/s (default 0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random start velocities (default 0)")
    p.add_argument("--cycles", type=int, default=DEFAULT_CYCLES, help=f"plate cycles recorded (default {DEFAULT_CYCLES})")
    p.add_argument("--transient", type=int, default=DEFAULT_TRANSIENT_CYCLES,
                   help=f"plate cycles run before recording (default {DEFAULT_TRANSIENT_CYCLES})")
    p.add_argument("--samples", type=int, default=DEFAULT_SAMPLES_PER_CYCLE,
                   help=f"samples per plate cycle (default {DEFAULT_SAMPLES_PER_CYCLE})")
    p.add_argument("--max-events", type=int, default=None, help="bound on events (default 1e10)")
    p.add_argument("--max-seconds", type=float, default=None, help="wall-clock bound, s (default none)")
    p.add_argument("--frequency", type=float, default=None, help="driving frequency f, Hz (default 20)")
    p.add_argument("--g", type=float, default=None, help="gravitational acceleration, m/s² (default 9.80665)")
    p.add_argument("--ball", action="store_true",
                   help="also print the single ball's P and E₀ at this Γ (dynsys.energy_report, same e, λ, m)")
    p.add_argument("--arrays", action="store_true", help="with --json: include every array of the record")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    from dynsys.layer.engine import simulate

    drive = drive_from_args(args)
    if args.max_seconds is not None:
        check_positive("--max-seconds", args.max_seconds)
    check_nonnegative("--spread", args.spread)
    res = simulate(drive.gamma, n_grains=args.grains, e=args.e, restitution=args.restitution,
                   contact_time=args.contact_time, diameter=args.diameter, lam=args.lam, m=args.m,
                   spread=args.spread, seed=args.seed, frequency_hz=drive.frequency_hz, g=drive.g,
                   cycles=args.cycles, transient_cycles=args.transient, samples_per_cycle=args.samples,
                   max_events=args.max_events, max_seconds=args.max_seconds)
    ball = _ball(res, args) if args.ball else None
    if args.json:
        from dynsys.cli import emit_json

        d = res.to_dict(arrays=args.arrays)
        if ball is not None:
            d["ball"] = ball
        emit_json(d)
        return 0 if res.ok else 1
    s = res.summary()
    print(f"# Γ = {drive.gamma:g}, f = {drive.frequency_hz:g} Hz; N = {args.grains}, e = {args.e:g}, "
          f"r = {args.restitution:g}, t_c = {args.contact_time:g} s; engine column; status {s['status']}")
    if res.message:
        print(f"# {res.message}")
    print(f"# {s['cycles']:g} cycles recorded: {s['n_collisions']} collisions, {s['n_plate_impacts']} plate impacts, "
          f"{s['n_plate_collisions']} plate collisions of the layer; {res.elapsed_s:.3g} s")
    print(f"power input P          = {s['power_input_W']:.6g} W per grain ({s['power_input']:.6g} (g/ω)²/rad)")
    print(f"dissipated             = {s['power_dissipated_grains_W']:.6g} W between grains, "
          f"{s['power_dissipated_plate_W']:.6g} W at the plate")
    print(f"temperature E0         = {s['temperature_J']:.6g} J per grain ({s['temperature']:.6g} ± "
          f"{s['temperature_sem']:.2g} (g/ω)²)")
    print(f"period                 = {s['period'] or 'none detected'} (stroboscopic centre of mass)")
    if ball is not None:
        print(f"single ball            : P = {ball['power_W']:.6g} W, E0 = {ball['temperature_J']:.6g} J "
              f"({ball['signature']}, {ball['method']})")
    return 0 if res.ok else 1


def _ball(res, args) -> dict:
    """The single ball's P and E₀ at the run's Γ (the package's public API)."""
    from dynsys.physics.energy import energy_report

    grains = res.grains
    if grains is None:  # e = 1: the ball's Haff closure has no e = 1
        return {"power_W": float("nan"), "temperature_J": float("nan"), "signature": "", "method": "e = 1"}
    rep = energy_report(res.gamma, drive=res.drive, grains=grains)
    return {"power_W": rep.power_W, "temperature_J": rep.temperature_J, "signature": rep.signature,
            "method": rep.method}
