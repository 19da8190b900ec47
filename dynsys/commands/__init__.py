"""Subcommands of the ``dynsys`` command line, one module each (see :mod:`dynsys.cli`)."""


DRIVE_FLAGS = {"gamma": "--gamma", "frequency_hz": "--frequency", "g": "--g"}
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
