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
