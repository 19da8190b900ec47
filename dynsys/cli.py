"""The ``dynsys`` command line.

Each subcommand lives in its own module under :mod:`dynsys.commands` and
exposes ``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``.
Bad input is reported as one line on stderr naming the argument and value,
with exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import os
import sys

from dynsys._validate import ParameterError

__all__ = ["main", "COMMANDS", "emit_json"]

COMMANDS = ("simulate", "orbit", "attractors", "cascade", "energy", "scene", "paper")


def emit_json(obj) -> None:
    """Print one JSON document (NaN/inf become null) to stdout."""

    def clean(o):
        if isinstance(o, float):
            return o if o == o and o not in (float("inf"), float("-inf")) else None
        if isinstance(o, dict):
            return {k: clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [clean(v) for v in o]
        return o

    json.dump(clean(obj), sys.stdout, indent=2, allow_nan=False, ensure_ascii=False)
    sys.stdout.write("\n")


def _build_parser() -> argparse.ArgumentParser:
    from dynsys._version import __version__

    p = argparse.ArgumentParser(
        prog="dynsys",
        description="Completely inelastic ball on a vibrating plate (Miao, Sui & Wei, PRE 63, 031304).",
    )
    p.add_argument("--version", action="version", version=f"dynsys {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            mod = importlib.import_module(f".commands.{name}", __package__)
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.endswith(f"commands.{name}"):
                continue
            raise
        sp = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(sp)
        sp.set_defaults(_run=mod.run, _flags=getattr(mod, "FLAGS", {}))
    return p




def main(argv=None) -> int:
    """Entry point of the ``dynsys`` console script; returns the exit status."""
    # the command line only writes files: a non-interactive matplotlib backend
    # (inherited by worker processes) unless the user chose one; the library
    # itself never selects a backend (dynsys.explore.plot uses no pyplot)
    os.environ.setdefault("MPLBACKEND", "Agg")
    parser = _build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    from dynsys._interrupt import Interrupted, handle_signals

    try:
        with handle_signals():  # SIGTERM like Ctrl-C; a second signal exits at once
            return int(args._run(args) or 0)
    except ParameterError as exc:
        print(f"dynsys {args.command}: error: {_flag_message(exc, args)}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. piped into `head`
        return 0
    except KeyboardInterrupt as exc:
        code = exc.exit_code if isinstance(exc, Interrupted) else 130
        name = exc.args[0] if isinstance(exc, Interrupted) and exc.args else "SIGINT"
        print(f"dynsys {args.command}: interrupted ({name}); workers stopped", file=sys.stderr)
        for note in getattr(exc, "notes", []):
            print(f"dynsys {args.command}: {note}", file=sys.stderr)
        # exit now: the work is stopped and reported, and interpreter finalization
        # (joining executor threads, resetting signal handlers) would let a further
        # Ctrl-C end the process by the signal instead of with this status
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(code)


def _flag_message(exc: ParameterError, args) -> str:
    """The error with the Python parameter replaced by the command's flag (``frequency_hz`` -> ``--frequency``)."""
    flags = getattr(args, "_flags", {}) or {}
    flag = flags.get(exc.argument)
    if flag is None:
        return str(exc)
    return f"{flag}={exc.value!r}: {exc.reason}"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
