"""Subcommands of the ``dynsys`` command line, one module each (see :mod:`dynsys.cli`)."""


DRIVE_FLAGS = {"gamma": "--gamma", "frequency_hz": "--frequency", "g": "--g", "max_seconds": "--max-seconds"}
"""Python parameter -> command-line flag, for errors raised by :class:`dynsys.Drive` (see dynsys.cli)."""


def drive_from_args(args):
    """The :class:`dynsys.Drive` of a command's ``--gamma``, ``--frequency`` and ``--g``.

    Options left unset keep the Drive defaults (20 Hz, 9.80665 m/s²); validation
    (and its error naming the argument) is the Drive's own.
    """
    from dynsys.config.params import Drive

    kw = {"gamma": args.gamma}
    if getattr(args, "frequency", None) is not None:
        kw["frequency_hz"] = args.frequency
    if getattr(args, "g", None) is not None:
        kw["g"] = args.g
    return Drive(**kw)


DRAG_HELP = ("air drag on the ball: LAW:COEFFICIENT, linear:b (Stokes, b in 1/s) or quadratic:k "
             "(k in 1/m); no closed form, so heyoka integrates it (docs/drag.md)")


def effects_from_args(args):
    """The :class:`dynsys.Effects` of a command's ``--restitution`` and ``--drag`` flags.

    Errors name the flag and the value (``--drag=linear:x: ...``), never the Python field.
    """
    from dynsys._validate import ParameterError
    from dynsys.config.effects import Drag, Effects

    drag = None
    spec = getattr(args, "drag", None)
    if spec is not None:
        law, sep, coeff = spec.partition(":")
        try:
            c = float(coeff)
        except ValueError:
            c = None
        if not sep or c is None:
            raise ParameterError("--drag", spec, "must be LAW:COEFFICIENT, e.g. linear:0.777 (1/s) or quadratic:0.414 (1/m)")
        try:
            drag = Drag(law=law, coefficient=c)
        except ParameterError as exc:
            raise ParameterError("--drag", spec, exc.reason) from None
    r = getattr(args, "restitution", 0.0) or 0.0
    try:
        return Effects(restitution=r, drag=drag)
    except ParameterError as exc:
        raise ParameterError("--restitution", r, exc.reason) from None


def drag_engine(effects, drive, options=None):
    """The heyoka engine built for ``effects`` (drag, restitution) at the drive's frequency and g
    (a drag coefficient is in SI and is made dimensionless with them)."""
    from dynsys.engines.heyoka import HeyokaEngine

    return HeyokaEngine(options, effects=effects, frequency_hz=drive.frequency_hz, g=drive.g)


def count(text: str) -> int:
    """argparse type of a count (impacts, periods, workers): an integer, also written
    as an integral float (``1e6``); anything else is refused by argparse, naming the flag."""
    import argparse
    import math

    try:
        return int(text)
    except ValueError:
        pass
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid count: {text!r} (an integer, e.g. 200 or 1e6)") from None
    if not math.isfinite(x) or x != int(x):
        raise argparse.ArgumentTypeError(f"invalid count: {text!r} (a whole number, e.g. 200 or 1e6)")
    return int(x)


MAX_SECONDS_HELP = ("wall-clock budget of the command, s (default {default:g}: DYNSYS_MAX_SECONDS if set, else "
                    "dynsys._budget.DEFAULT_MAX_SECONDS; inf: none).  A run that cannot finish in it is refused "
                    "before it starts; one that runs out stops, keeps what it finished and exits 3 (docs/status.md)")


def add_budget_argument(p) -> None:
    """``--max-seconds`` (every command has it; dynsys.cli adds it)."""
    p.add_argument("--max-seconds", type=float, default=None, metavar="S",
                   help=MAX_SECONDS_HELP.format(default=_default_max_seconds()))


def _default_max_seconds() -> float:
    from dynsys._budget import DEFAULT_MAX_SECONDS, default_max_seconds
    from dynsys._validate import ParameterError

    try:
        return default_max_seconds()
    except ParameterError:  # reported when the command runs (budget_from_args)
        return DEFAULT_MAX_SECONDS


def budget_from_args(args):
    """The :class:`dynsys._budget.Budget` of ``--max-seconds``, started when ``dynsys`` started."""
    from dynsys._budget import Budget, default_max_seconds

    from dynsys._budget import set_process_budget

    value = args.max_seconds if getattr(args, "max_seconds", None) is not None else default_max_seconds()
    budget = Budget(value, argument="--max-seconds", started=getattr(args, "_started", None))
    set_process_budget(budget)  # what a layer not handed it ends by too (the first compile: dynsys.step.compiled)
    return budget


def exit_code(status) -> int:
    """The command's exit status for a result's status (the table of docs/status.md)."""
    from dynsys.model.records import Status

    return Status(status).exit_code
