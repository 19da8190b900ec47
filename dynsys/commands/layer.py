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

from dynsys._validate import check_nonnegative

from dynsys._vocabulary import add, record_file

from . import DRIVE_FLAGS, drive_from_args

NAME = "layer"

FLAGS = {**DRIVE_FLAGS, "n_grains": "--grains", "e": "--e", "restitution": "--restitution",
         "contact_time": "--contact-time", "lam": "--lam", "m": "--m", "diameter": "--diameter",
         "spread": "--spread", "seed": "--seed", "cycles": "--cycles", "transient_cycles": "--transient-cycles",
         "samples_per_cycle": "--samples", "max_events": "--max-events", "max_seconds": "--max-seconds",
         "ranks": "--ranks", "friction": "--friction", "work_dir": "--work-dir", "engine": "--engine",
         "contact_time_s": "--contact-time", "diameter_m": "--diameter", "transient": "--transient-cycles"}
"""Python parameter -> flag, for error messages (dynsys.cli)."""


def add_arguments(p) -> None:
    from dynsys.config.params import PAPER_GRAINS
    from dynsys.layer.engine import (DEFAULT_CONTACT_TIME_S, DEFAULT_CYCLES, DEFAULT_SAMPLES_PER_CYCLE,
                                     DEFAULT_TRANSIENT_CYCLES)

    add(p, "gamma", required=True)
    add(p, "grains", required=True)
    add(p, "e", required=True, note="in [0, 1]")
    add(p, "restitution", default=None, note="of the grains on the plate, in [0, 1]; with --engine lammps: e, and "
        "it must be > 0", default_text="0: the paper's completely inelastic plate")
    add(p, "contact_time", default=DEFAULT_CONTACT_TIME_S, note="0: no TC model, inelastic collapse then ends the run")
    add(p, "lam", default=PAPER_GRAINS.lam, note="the gap between grains at the start")
    add(p, "m", default=PAPER_GRAINS.m)
    add(p, "diameter", default=0.0, note="0: point grains")
    add(p, "spread", default=0.0)
    add(p, "seed", default=0, note="of the random start velocities")
    add(p, "cycles", default=DEFAULT_CYCLES)
    add(p, "transient_cycles", default=DEFAULT_TRANSIENT_CYCLES)
    add(p, "samples", default=DEFAULT_SAMPLES_PER_CYCLE)
    add(p, "max_events", default=None, default_text="1e10")
    add(p, "frequency", default=None, default_text="20")
    add(p, "g", default=None, default_text="9.80665")
    add(p, "ball")
    add(p, "arrays")
    add(p, "engine", job="layer", default="column", note="column: the 1-D event-driven column; lammps: a 3-D layer "
        "of spheres on LAMMPS (needs dynsys[lammps]; Hertz contacts, friction, docs/layer-3d.md)")
    add(p, "ranks", default=1, note="--engine lammps")
    add(p, "friction", default=0.5, note="--engine lammps")
    add(p, "work_dir", default=None, note="--engine lammps (an interrupted run resumes with --resume)")
    add(p, "resume", note="--engine lammps: the run in --work-dir")
    add(p, "json")
    add(p, "out", type=record_file, note="the --json record, as a .json file")


class _Run:
    """A layer run and, with ``--ball``, the single ball's P and E₀ beside it (the command's result)."""

    def __init__(self, result, ball):
        self.result, self.ball = result, ball
        self.status = result.status

    def plot(self, ax=None, **kw):
        return self.result.plot(ax=ax, **kw)


def _run_lammps(args, drive, budget):
    """``--engine lammps``: the 3-D layer (:func:`dynsys.layer.lammps.record.simulate`)."""
    from dynsys._validate import ParameterError, check_positive_int

    check_positive_int("--ranks", args.ranks)
    for flag, used in (("--spread", args.spread != 0.0), ("--max-events", args.max_events is not None)):
        if used:
            raise ParameterError(flag, getattr(args, flag[2:].replace("-", "_")), "is a column option (--engine column)")
    if args.resume and args.work_dir is None:
        raise ParameterError("--resume", True, "needs --work-dir (the folder holding the run)")
    try:
        return _simulate_lammps(args, drive, budget)
    except ParameterError as exc:  # LayerSpec's names: restitution is --e, wall_restitution --restitution
        flag = {"restitution": "--e", "wall_restitution": "--restitution"}.get(exc.argument)
        if flag is None:
            raise
        raise ParameterError(flag, exc.value, exc.reason) from None


def _simulate_lammps(args, drive, budget):
    from dynsys.layer.engine import DEFAULT_CONTACT_TIME_S
    from dynsys.layer.lammps.record import simulate

    return simulate(drive.gamma, n_grains=args.grains, e=args.e, restitution=args.restitution,
                    friction=args.friction,
                    contact_time=None if args.contact_time == DEFAULT_CONTACT_TIME_S else args.contact_time,
                    diameter=args.diameter or None, frequency_hz=drive.frequency_hz, g=drive.g, cycles=args.cycles,
                    transient_cycles=args.transient_cycles, samples_per_cycle=args.samples - args.samples % 4 or 4,
                    seed=max(1, args.seed), ranks=args.ranks, work_dir=args.work_dir, resume=args.resume,
                    max_seconds=budget)


def compute(args, budget):
    """The layer run of the command line (validated; runs within ``budget``), with the ball's P and E₀."""
    from dynsys.layer.engine import simulate

    drive = drive_from_args(args)
    check_nonnegative("--spread", args.spread)
    if args.engine == "lammps":
        res = _run_lammps(args, drive, budget)
    else:
        if args.ranks != 1 or args.work_dir is not None or args.resume:
            from dynsys._validate import ParameterError

            raise ParameterError("--ranks" if args.ranks != 1 else "--work-dir", args.ranks if args.ranks != 1
                                 else args.work_dir, "is a LAMMPS option (--engine lammps)")
        res = simulate(drive.gamma, n_grains=args.grains, e=args.e,
                       restitution=0.0 if args.restitution is None else args.restitution,
                       contact_time=args.contact_time, diameter=args.diameter, lam=args.lam, m=args.m,
                       spread=args.spread, seed=args.seed, frequency_hz=drive.frequency_hz, g=drive.g,
                       cycles=args.cycles, transient_cycles=args.transient_cycles, samples_per_cycle=args.samples,
                       max_events=args.max_events, max_seconds=budget)
    return _Run(res, _ball(res, args) if args.ball else None)


def to_record(run, args, budget) -> dict:
    """:meth:`LayerResult.to_dict` (every array with --arrays) and, with --ball, the ball's P and E₀."""
    d = run.result.to_dict(arrays=args.arrays)
    if run.ball is not None:
        d["ball"] = run.ball
    return d


def show(run, args) -> None:
    res, ball = run.result, run.ball
    drive = drive_from_args(args)
    s = res.summary()
    cfg = res.config
    print(f"# Γ = {drive.gamma:g}, f = {drive.frequency_hz:g} Hz; N = {args.grains}, e = {args.e:g}, "
          f"r = {cfg['restitution']:g}, t_c = {cfg['contact_time'] / drive.omega:g} s; engine {res.engine}"
          + (f" on {cfg['ranks']} rank(s)" if res.engine == "lammps" else "") + f"; status {s['status']}")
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


def _ball(res, args) -> dict:
    """The single ball's P and E₀ at the run's Γ (the package's public API)."""
    from dynsys.physics.energy import energy_report

    grains = res.grains
    if grains is None:  # e = 1: the ball's Haff closure has no e = 1
        return {"power_W": float("nan"), "temperature_J": float("nan"), "signature": "", "method": "e = 1"}
    rep = energy_report(res.gamma, drive=res.drive, grains=grains)
    return {"power_W": rep.power_W, "temperature_J": rep.temperature_J, "signature": rep.signature,
            "method": rep.method}
