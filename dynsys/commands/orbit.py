"""``dynsys orbit --gamma G [--json]``: the attracting periodic orbit at Γ and its case.

One JSON schema for every effect set (:meth:`dynsys.orbits.returnmap.PeriodicOrbit.to_dict`):
``gamma``, ``converged`` (bool), ``period`` (plate cycles, int or null),
``impacts_per_period``, ``pattern`` (``S`` sticks, ``I`` instantaneous, ``C``
chatters; a step that ends at rest last), ``case`` ("I".."IV" or "other"),
``reason``, ``phases`` (rad mod 2π), ``relative_velocities`` (V⁻ - u, g/ω),
``flight_times`` (rad), ``multipliers`` (floats, or [re, im] pairs when
complex), ``spectral_radius``, ``stable``, ``signature``, ``residual``,
``newton_iterations``, ``hops``, ``status``, ``message``, ``engine`` (the engine
whose numbers these are), ``effects``, ``parameters`` and ``units``.
"""

from __future__ import annotations

from dynsys._budget import call_stoppable
from dynsys._limits import MAX_ORBIT_TOL, check_orbit_search, check_orbit_tol, check_phase
from dynsys._validate import check_nonnegative_int, check_positive_int
from dynsys._vocabulary import add, record_file
from dynsys.orbits.returnmap import MAX_PERIOD, MAX_PERIOD_LIMIT, ORBIT_TOL, TRANSIENT
from dynsys.orbits.search import find_orbit

from . import DRIVE_FLAGS, drag_engine, drive_from_args, effects_from_args

NAME = "orbit"

FLAGS = {**DRIVE_FLAGS, "max_period": "--max-period", "transient": "--transient", "tol": "--tol", "start": "--start-phase"}
FLAGS.update({"starts": "--starts", "resolution": "--starts"})
"""Python parameter -> flag, for error messages (dynsys.cli)."""


def add_arguments(p) -> None:
    add(p, "gamma", required=True)
    add(p, "max_period", default=None, default_text=f"{MAX_PERIOD}, doubled up to {MAX_PERIOD_LIMIT} while no "
        "orbit is found; an explicit value is kept", note="the largest searched")
    add(p, "transient", default=TRANSIENT)
    add(p, "start_phase", default=0.0)
    add(p, "tol", default=ORBIT_TOL, note=f"at most {MAX_ORBIT_TOL:g}, coarser cannot certify an orbit")
    add(p, "engine", default=None, note="of the whole search: transient run, Newton refinement and multipliers; "
        "kernel: the closed-form step, heyoka: the integrated flow",
        default_text="the model picks: kernel for the paper's model, heyoka with --drag")
    add(p, "frequency", default=None, default_text="20")
    add(p, "g", default=None, default_text="9.80665")
    add(p, "restitution", default=0.0, note="r > 0 rebounds, chatters show as C")
    add(p, "drag", default=None)
    add(p, "starts", default=None, note="search from these starts instead of one: the orbit with the largest "
        "basin, the others in \"census\" (dynsys attractors; kernel only)")
    add(p, "figure", default=None, note="the orbit over one period with the plate (PeriodicOrbit.plot)")
    add(p, "json")
    add(p, "out", type=record_file, note="the --json record, as a .json file")


def compute(args, budget):
    """The orbit of the command line (validated; runs within ``budget``)."""
    if args.starts is not None:
        return _census_orbit(args, budget)
    if args.max_period is not None:
        check_positive_int("--max-period", args.max_period)
    check_nonnegative_int("--transient", args.transient)
    check_orbit_tol("--tol", args.tol)
    check_phase("--start-phase", args.start_phase)
    drive = drive_from_args(args)
    effects = effects_from_args(args)
    engine = args.engine
    if effects.drag is not None:
        if engine not in (None, "heyoka"):
            from dynsys._validate import ParameterError

            raise ParameterError("--engine", engine, "has no drag (no closed form): use --engine heyoka")
        engine = drag_engine(effects, drive)
    # the detection run: transient + 2(max_period + 1) + a few impacts (find_orbit)
    from dynsys.engines.protocol import default_engine_name

    engine_name = args.engine or default_engine_name(effects)
    check_orbit_search(drive.gamma, max_period=args.max_period or MAX_PERIOD_LIMIT, transient=args.transient,
                       engine=engine_name, budget=budget, implicit=args.max_period is None, gamma_argument="--gamma",
                       period_argument="--max-period", transient_argument="--transient")
    # find_orbit does not poll a budget yet: it runs where --max-seconds can stop it (exit 3, nothing kept)
    return call_stoppable(find_orbit, (drive.gamma,), budget, max_period=args.max_period, transient=args.transient,
                          tol=args.tol, start=args.start_phase, engine=engine,
                          effects=None if effects.is_paper else effects)


def to_record(orbit, args, budget) -> dict:
    """:meth:`PeriodicOrbit.to_dict` and the command's ``parameters``."""
    drive = drive_from_args(args)
    effects = effects_from_args(args)
    d = orbit.to_dict(drive)
    if args.starts is not None:
        d["parameters"] = {**drive.to_dict(), "starts": _starts(args), "engine": orbit.engine,
                           "effects": effects.to_dict()}
    else:
        d["parameters"] = {**drive.to_dict(), "max_period": args.max_period or MAX_PERIOD,
                           "transient": args.transient, "start_phase": args.start_phase, "tol": args.tol,
                           "engine": orbit.engine, "effects": effects.to_dict()}
    return d


def show(orbit, args) -> None:
    drive = drive_from_args(args)
    if args.starts is not None:
        print(f"# Γ = {drive.gamma:g}: {orbit.signature} ({orbit.status}); {orbit.message}")
        return
    d = orbit.to_dict(drive)
    print(f"# Γ = {drive.gamma:g}: {orbit.signature}, case {d['case']} ({d['reason']})")
    print(f"# status {orbit.status}: {orbit.message}")
    if orbit.converged:
        mult = ", ".join(f"{z:.12g}" for z in orbit.multipliers)
        print(f"# period {orbit.period} T, {len(orbit.impacts)} collision(s); multipliers [{mult}]; "
              f"residual {orbit.residual:.3g} rad")
        v = drive.velocity_scale_m_s * 100
        print(f"# velocities in g/ω = {v:.6g} cm/s; phases in rad")
        rec = orbit.impacts
        print(f"{'#':>3} {'cycle':>5} {'phase':>18} {'V- - u':>14} {'(cm/s)':>10} {'flight':>12} {'kind':>4}")
        for i in range(len(rec)):
            print(f"{i:3d} {rec.cycle[i]:5d} {rec.phase[i]:18.15f} {rec.v_rel[i]:14.10f} {rec.v_rel[i] * v:10.4f} "
                  f"{rec.flight_duration[i]:12.9f} {orbit.pattern[i]:>4}")


def _starts(args):
    """``--starts N [M]``: N, or (N, M), each checked."""
    from dynsys._validate import ParameterError

    if len(args.starts) > 2:
        raise ParameterError("--starts", args.starts, "takes N (N × N starts) or N M")
    n = [check_positive_int("--starts", v) for v in args.starts]
    return n[0] if len(n) == 1 or n[0] == n[1] else tuple(n)


def _census_orbit(args, budget):
    """``--starts N``: the census of N × N starts (find_orbit(starts=N)); the same JSON schema."""
    from dynsys._validate import ParameterError

    given = [f for f, v in (("--start-phase", args.start_phase != 0.0), ("--engine", args.engine is not None),
                            ("--drag", args.drag is not None), ("--max-period", args.max_period is not None),
                            ("--transient", args.transient != TRANSIENT), ("--tol", args.tol != ORBIT_TOL)) if v]
    if given:
        raise ParameterError("--starts", args.starts, f"is a census on the kernel: drop {', '.join(given)}")
    starts = _starts(args)
    drive = drive_from_args(args)
    effects = effects_from_args(args)
    return find_orbit(drive.gamma, effects=None if effects.is_paper else effects, starts=starts, max_seconds=budget)
