"""``dynsys layer --gamma G --grains N --e E [--engine column|lammps] [--json]``: the granular layer itself.

Runs :func:`dynsys.layer.simulate`: the event-driven 1-D column of N grains (``docs/layer.md``)
or, with ``--engine lammps``, a 3-D layer of N spheres on LAMMPS (``docs/layer-3d.md``), and
prints its summary: power input and dissipation per grain, granular temperature (the
paper's E₀, J per grain, about the local mean velocity; the global form beside it), the
layer's period and its f/2 order parameter, beside the single ball's P and E₀ at the same Γ
when ``--ball`` is given.  JSON: :meth:`~dynsys.layer.records.LayerResult.to_dict`
(``summary``, ``record``, ``config``, ``drive``, ``grains``, ``units``, and with ``--arrays``
every array).  Exit status 0 if the run completed, 1 otherwise (the message says which
bound ended it).

Every option belongs to one engine or both; an option of the other engine is refused in one
line naming it (``--lam``, ``--m``, ``--spread``, ``--max-events`` are the column's; ``--ranks``,
``--oversubscribe``, ``--friction``, ``--contact``, ``--polydispersity``, ``--work-dir``,
``--resume``, ``--dump``, ``--data``, ``--restart`` LAMMPS').  ``--contact-time`` is both
engines' (the TC duration of the column, the contact time that sets LAMMPS' stiffness), each
with its own default when not given.
"""

from __future__ import annotations

from dynsys._vocabulary import add, record_file

from . import DRIVE_FLAGS, drive_from_args

NAME = "layer"

FLAGS = {**DRIVE_FLAGS, "n_grains": "--grains", "e": "--e", "restitution": "--restitution",
         "contact_time": "--contact-time", "lam": "--lam", "m": "--m", "diameter": "--diameter",
         "spread": "--spread", "seed": "--seed", "cycles": "--cycles", "transient_cycles": "--transient-cycles",
         "samples_per_cycle": "--samples", "max_events": "--max-events", "max_seconds": "--max-seconds",
         "ranks": "--ranks", "friction": "--friction", "work_dir": "--work-dir", "engine": "--engine",
         "contact_time_s": "--contact-time", "diameter_m": "--diameter", "transient": "--transient-cycles",
         "dump": "--dump", "data_file": "--data", "restart_file": "--restart", "contact": "--contact",
         "oversubscribe": "--oversubscribe", "polydispersity": "--polydispersity"}
"""Python parameter -> flag, for error messages (dynsys.cli)."""

COLUMN_ONLY = ("lam", "m", "spread", "max_events")
"""Options of the column alone (refused with ``--engine lammps``)."""

LAMMPS_ONLY = ("ranks", "oversubscribe", "friction", "contact", "polydispersity", "work_dir", "resume", "dump",
               "data", "restart")
"""Options of LAMMPS alone (refused with ``--engine column``)."""


def add_arguments(p) -> None:
    from dynsys.config.params import PAPER_GRAINS
    from dynsys.layer.engine import DEFAULT_CONTACT_TIME_S, DEFAULT_CYCLES, DEFAULT_SAMPLES_PER_CYCLE, \
        DEFAULT_TRANSIENT_CYCLES
    from dynsys.layer.lammps.spec import CONTACT_TIME_S, FRICTION

    add(p, "gamma", required=True)
    add(p, "grains", default=None, note="required, except with --data/--restart (then the file's count)")
    add(p, "e", required=True, note="in [0, 1]")
    add(p, "restitution", default=None, note="of the grains on the plate, in [0, 1]; with --engine lammps: e, and "
        "it must be > 0", default_text="0: the paper's completely inelastic plate")
    add(p, "contact_time", default=None, note="column: the TC duration (0: no TC model, inelastic collapse then "
        "ends the run); lammps: the contact time that sets the stiffness",
        default_text=f"{DEFAULT_CONTACT_TIME_S:g} (column), {CONTACT_TIME_S:g} (lammps)")
    add(p, "lam", default=None, note="column: the gap between grains at the start", default_text=f"{PAPER_GRAINS.lam:g}")
    add(p, "m", default=None, note="column", default_text=f"{PAPER_GRAINS.m:g}")
    add(p, "diameter", default=None, note="column: 0 is point grains; lammps: the mean diameter",
        default_text="0 (column), the paper's grain mass at glass density (lammps)")
    add(p, "spread", default=None, note="column", default_text="0")
    add(p, "seed", default=0, note="of the random start (lammps: seed + 1)")
    from dynsys.layer.lammps.runner import DEFAULT_CYCLES as L_CYCLES, DEFAULT_TRANSIENT as L_TRANSIENT

    add(p, "cycles", default=None, default_text=f"{DEFAULT_CYCLES} (column), {L_CYCLES} (lammps)")
    add(p, "transient_cycles", default=None, default_text=f"{DEFAULT_TRANSIENT_CYCLES} (column), {L_TRANSIENT} (lammps)")
    add(p, "samples", default=None, note="lammps: rounded down to a multiple of 4",
        default_text=f"{DEFAULT_SAMPLES_PER_CYCLE} (column), 40 (lammps)")
    add(p, "max_events", default=None, note="column", default_text="1e10")
    add(p, "frequency", default=None, default_text="20")
    add(p, "g", default=None, default_text="9.80665")
    add(p, "ball")
    add(p, "arrays")
    add(p, "engine", job="layer", default="column", note="column: the 1-D event-driven column; lammps: a 3-D layer "
        "of spheres on LAMMPS (needs dynsys[lammps]; friction, docs/layer-3d.md)")
    add(p, "ranks", default=None, note="lammps; at most the cores available without --oversubscribe",
        default_text="1")
    add(p, "oversubscribe", note="lammps")
    add(p, "friction", default=None, note="lammps", default_text=f"{FRICTION:g}")
    add(p, "contact", default=None, note="lammps", default_text="hertz")
    add(p, "polydispersity", default=None, note="lammps", default_text="0")
    add(p, "work_dir", default=None, note="lammps (the inputs of every segment are written there; an interrupted run "
        "resumes with --resume)")
    add(p, "resume", note="lammps: the run in --work-dir")
    add(p, "dump", default=None, note="lammps")
    add(p, "data", default=None, note="lammps")
    add(p, "restart", default=None, note="lammps")
    add(p, "json")
    add(p, "out", type=record_file, note="the --json record, as a .json file")


def _given(args, key) -> bool:
    v = getattr(args, key, None)
    return v is not None and v is not False


def _refuse_other_engine(args) -> None:
    from dynsys._validate import ParameterError
    from dynsys._vocabulary import CONCEPTS

    other = COLUMN_ONLY if args.engine == "lammps" else LAMMPS_ONLY
    for key in other:
        if _given(args, key):
            mine = "the column's (--engine column)" if args.engine == "lammps" else "LAMMPS' (--engine lammps)"
            raise ParameterError(CONCEPTS[key].option, getattr(args, key), f"is an option of {mine}, "
                                 f"not of --engine {args.engine}")


class _Run:
    """A layer run and, with ``--ball``, the single ball's P and E₀ beside it (the command's result)."""

    def __init__(self, result, ball):
        self.result, self.ball = result, ball
        self.status = result.status

    def plot(self, ax=None, **kw):
        return self.result.plot(ax=ax, **kw)


def compute(args, budget):
    """The layer run of the command line (validated; runs within ``budget``), with the ball's P and E₀."""
    res = _compute(args, budget)
    return _Run(res, _ball(res) if args.ball else None)


def _compute(args, budget):
    from dynsys._validate import ParameterError, check_nonnegative

    _refuse_other_engine(args)
    drive = drive_from_args(args)
    if args.engine == "lammps":
        return _run_lammps(args, drive, budget)
    if args.grains is None:
        raise ParameterError("--grains", None, "is required (the number of grains N)")
    from dynsys.config.params import PAPER_GRAINS
    from dynsys.layer.engine import (DEFAULT_CONTACT_TIME_S, DEFAULT_CYCLES, DEFAULT_SAMPLES_PER_CYCLE,
                                     DEFAULT_TRANSIENT_CYCLES, simulate)

    spread = 0.0 if args.spread is None else check_nonnegative("--spread", args.spread)
    return simulate(drive.gamma, n_grains=args.grains, e=args.e,
                    restitution=0.0 if args.restitution is None else args.restitution,
                    contact_time=DEFAULT_CONTACT_TIME_S if args.contact_time is None else args.contact_time,
                    diameter=0.0 if args.diameter is None else args.diameter,
                    lam=PAPER_GRAINS.lam if args.lam is None else args.lam,
                    m=PAPER_GRAINS.m if args.m is None else args.m, spread=spread, seed=args.seed,
                    frequency_hz=drive.frequency_hz, g=drive.g,
                    cycles=DEFAULT_CYCLES if args.cycles is None else args.cycles,
                    transient_cycles=DEFAULT_TRANSIENT_CYCLES if args.transient_cycles is None else args.transient_cycles,
                    samples_per_cycle=DEFAULT_SAMPLES_PER_CYCLE if args.samples is None else args.samples,
                    max_events=args.max_events, max_seconds=budget)


def _run_lammps(args, drive, budget):
    """``--engine lammps``: the 3-D layer (:func:`dynsys.layer.lammps.record.simulate`)."""
    from dynsys._validate import ParameterError

    if args.resume and args.work_dir is None:
        raise ParameterError("--resume", True, "needs --work-dir (the folder holding the run)")
    n = args.grains
    start_file = args.data or args.restart
    if start_file is not None:
        from dynsys.layer.lammps.runner import probe_state

        flag = "--data" if args.data else "--restart"
        try:
            info = probe_state(start_file, "data" if args.data else "restart")
        except ParameterError:
            raise
        except Exception as exc:
            why = (str(exc).strip().splitlines() or [type(exc).__name__])[-1]
            raise ParameterError(flag, start_file, f"LAMMPS cannot read it: {why}") from None
        if n is not None and n != info["n_grains"]:
            raise ParameterError("--grains", n, f"differs from the {info['n_grains']} grains of {flag} {start_file}")
        n = info["n_grains"]
        (x0, x1), _, _ = info["box"]
        extra = {"box_side_m": x1 - x0, "diameter_m": info["mean_diameter_m"],
                 "density_kg_m3": info["mean_density_kg_m3"]}
    elif n is None:
        raise ParameterError("--grains", None, "is required (the number of spheres N), or --data/--restart")
    else:
        extra = {}
    if args.diameter is not None:
        extra["diameter_m"] = args.diameter
    for key in ("contact", "polydispersity"):
        if getattr(args, key) is not None:
            extra[key] = getattr(args, key)
    from dynsys.layer.lammps.record import simulate
    from dynsys.layer.lammps.runner import DEFAULT_CYCLES, DEFAULT_TRANSIENT

    samples = 40 if args.samples is None else args.samples
    try:
        return simulate(drive.gamma, n_grains=n, e=args.e, restitution=args.restitution,
                        friction=0.5 if args.friction is None else args.friction, contact_time=args.contact_time,
                        frequency_hz=drive.frequency_hz, g=drive.g,
                        cycles=DEFAULT_CYCLES if args.cycles is None else args.cycles,
                        transient_cycles=DEFAULT_TRANSIENT if args.transient_cycles is None else args.transient_cycles,
                        samples_per_cycle=samples - samples % 4 or 4,
                        seed=args.seed + 1, ranks=1 if args.ranks is None else args.ranks,
                        oversubscribe=args.oversubscribe, work_dir=args.work_dir, resume=args.resume,
                        max_seconds=budget, dump=args.dump, data_file=args.data, restart_file=args.restart,
                        resume_hint="--resume", **extra)
    except ParameterError as exc:  # the API's names, as the command line spells them
        flag = {"restitution": "--e", "wall_restitution": "--restitution", "contact_time_s": "--contact-time",
                "diameter_m": "--diameter", "data_file": "--data", "restart_file": "--restart", "seed": "--seed",
                "n_grains": "--grains", "depth": "--grains",
                "box_side_m": "--data" if args.data else "--restart"}.get(exc.argument)
        if flag is None:
            raise
        value = n if exc.argument == "depth" else exc.value
        raise ParameterError(flag, value, exc.reason if exc.argument != "depth" else
                             "too few spheres for a layer 5 diameters deep in a box at least 3 diameters wide") from None


def to_record(run, args, budget) -> dict:
    """:meth:`LayerResult.to_dict` (every array with ``--arrays``), and the ball's P and E₀ with ``--ball``."""
    d = run.result.to_dict(arrays=args.arrays)
    if run.ball is not None:
        d["ball"] = run.ball
    return d


def notes(run) -> list:
    """The reason on stderr when the run did not complete."""
    res = run.result
    return [] if res.ok else [f"{res.status}: {res.message or res.status.message}"]


def show(run, args) -> None:
    res, ball = run.result, run.ball
    drive = res.drive
    s = res.summary()
    cfg = res.config
    tc = cfg.get("contact_time", 0.0) / drive.omega if drive is not None else float("nan")
    print(f"# Γ = {drive.gamma:g}, f = {drive.frequency_hz:g} Hz; N = {res.n_grains}, e = {res.e:g}, "
          f"r = {cfg['restitution']:g}, t_c = {tc:g} s; engine {res.engine}"
          + (f" on {cfg['ranks']} rank(s)" if res.engine == "lammps" else "") + f"; status {s['status']}")
    if res.message:
        print(f"# {res.message}")
    coll = "not counted" if s["n_collisions"] is None else s["n_collisions"]
    imp = "not counted" if s["n_plate_impacts"] is None else s["n_plate_impacts"]
    print(f"# {s['cycles']:g} cycles recorded: collisions {coll}, plate impacts {imp}, "
          f"{s['n_plate_collisions']} plate collisions of the layer; {res.elapsed_s:.3g} s")
    print(f"power input P          = {s['power_input_W']:.6g} W per grain ({s['power_input']:.6g} (g/ω)²/rad)")
    print(f"dissipated             = {s['power_dissipated_grains_W']:.6g} W between grains, "
          f"{s['power_dissipated_plate_W']:.6g} W at the plate")
    print(f"temperature E0         = {s['temperature_J']:.6g} J per grain ({s['temperature']:.6g} ± "
          f"{s['temperature_sem']:.2g} (g/ω)²; about the local mean velocity)")
    print(f"temperature, global    = {s['temperature_com_J']:.6g} J per grain (about the centre of mass)")
    f2 = s["f2"]
    print(f"period                 = {s['period'] or 'none detected'} (stroboscopic centre of mass); f/2 order "
          f"{f2['order']:.3g} (floor {f2['floor']:.2g}: {f2['state']})")
    st = s["stationarity"]
    print(f"stationary             = {'yes' if st['stationary'] else 'no: ' + st['reason']}")
    if ball is not None:
        print(f"single ball            : P = {ball['power_W']:.6g} W, E0 = {ball['temperature_J']:.6g} J "
              f"({ball['signature']}, {ball['method']})")


def _ball(res) -> dict:
    """The single ball's P and E₀ at the run's Γ (the package's public API)."""
    from dynsys.physics.energy import energy_report

    grains = res.grains
    if grains is None:  # e = 1: the ball's Haff closure has no e = 1
        return {"power_W": float("nan"), "temperature_J": float("nan"), "signature": "", "method": "e = 1"}
    rep = energy_report(res.gamma, drive=res.drive, grains=grains)
    return {"power_W": rep.power_W, "temperature_J": rep.temperature_J, "signature": rep.signature,
            "method": rep.method}
