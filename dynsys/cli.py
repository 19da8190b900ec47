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
import math
import os
import sys

from dynsys._validate import ParameterError

__all__ = ["main", "COMMANDS", "emit_json"]

COMMANDS = ("simulate", "orbit", "attractors", "cascade", "continuation", "chart", "energy", "layer", "scene", "paper", "explore")


def emit_json(obj) -> None:
    """Print one JSON document (NaN/inf become null) to stdout.

    Objects are indented; a list of numbers is written on one line (through the C
    encoder: 1e5 impact records in ~1 s instead of ~4 s, which a run stopped by its
    budget still has to print).
    """
    sys.stdout.write(_format(_clean(obj), 0))
    sys.stdout.write("\n")


_SCALARS = (float, int, bool, str, type(None))


def _clean(o):
    t = type(o)
    if t is float:
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        if all(type(x) in _SCALARS for x in o):  # a leaf list: one pass, no recursion
            return [None if type(x) is float and not math.isfinite(x) else x for x in o]
        return [_clean(v) for v in o]
    if isinstance(o, float):  # float subclasses
        return float(o) if math.isfinite(o) else None
    return o


def _format(o, level: int) -> str:
    pad, inner = "  " * level, "  " * (level + 1)
    if isinstance(o, dict):
        if not o:
            return "{}"
        items = (f"{inner}{json.dumps(str(k), ensure_ascii=False)}: {_format(v, level + 1)}" for k, v in o.items())
        return "{\n" + ",\n".join(items) + f"\n{pad}}}"
    if isinstance(o, list) and o and not all(type(x) in _SCALARS for x in o):
        return "[\n" + ",\n".join(f"{inner}{_format(v, level + 1)}" for v in o) + f"\n{pad}]"
    return json.dumps(o, allow_nan=False, ensure_ascii=False)


_SUBPARSERS: dict = {}
"""Command name -> its parser (errors about its arguments are reported in its name)."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``dynsys CMD: error: argument --x: ... (dynsys CMD --help)``,
    exit status 2 (the usage block is left to ``--help``)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _build_parser() -> argparse.ArgumentParser:
    from dynsys._version import __version__
    from dynsys.commands import add_budget_argument

    p = _Parser(
        prog="dynsys",
        description="Completely inelastic ball on a vibrating plate (Miao, Sui & Wei, PRE 63, 031304).",
    )
    p.add_argument("--version", action="version", version=f"dynsys {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        try:
            mod = importlib.import_module(f".commands.{name}", __package__)
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.endswith(f"commands.{name}"):
                continue
            raise
        sp = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        _SUBPARSERS[mod.NAME] = sp
        mod.add_arguments(sp)
        add_budget_argument(sp)
        sp.set_defaults(_run=mod.run, _flags=getattr(mod, "FLAGS", {}), _workers=getattr(mod, "HAS_WORKERS", False))
    return p




def main(argv=None) -> int:
    """Entry point of the ``dynsys`` console script; returns the exit status (``docs/status.md``)."""
    from dynsys._budget import process_started

    started = process_started()  # --max-seconds counts from the process's start
    # the command line only writes files: a non-interactive matplotlib backend
    # (inherited by worker processes) unless the user chose one; the library
    # itself never selects a backend (dynsys.explore.plot uses no pyplot)
    os.environ.setdefault("MPLBACKEND", "Agg")
    parser = _build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # said by the command's own parser: "dynsys simulate: error: unrecognized arguments: ..."
        sub = _SUBPARSERS.get(getattr(args, "command", None), parser)
        sub.error(f"unrecognized arguments: {' '.join(extra)}")
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    args._started = started
    from dynsys._budget import OutOfTime
    from dynsys._interrupt import Interrupted, handle_signals

    try:
        with handle_signals():  # SIGTERM like Ctrl-C; a second signal exits at once
            return int(args._run(args) or 0)
    except ParameterError as exc:
        print(f"dynsys {args.command}: error: {_flag_message(exc, args)}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. piped into `head`
        return 0
    except OutOfTime as exc:  # a layer without a result of its own ran out of time (results say so themselves)
        from dynsys.model.records import Status

        for note in [exc.budget.message(), *exc.notes]:
            print(f"dynsys {args.command}: {note}", file=sys.stderr)
        return Status.TIME_LIMIT.exit_code
    except OSError as exc:
        from dynsys._io import WRITE_ERRNOS

        if exc.errno not in WRITE_ERRNOS:
            raise
        # the environment, not the input: a full disk, a folder made read-only mid-run
        # (scenes say which outputs were finished: dynsys._io.OutputError)
        where = getattr(exc, "folder", None) or os.path.dirname(exc.filename or "") or exc.filename or "?"
        print(f"dynsys {args.command}: error: cannot write into {where}: {exc.strerror or exc}"
              + (f"; {exc.note}" if getattr(exc, "note", "") else ""), file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        code = exc.exit_code if isinstance(exc, Interrupted) else 130
        name = exc.args[0] if isinstance(exc, Interrupted) and exc.args else "SIGINT"
        stopped = "; workers stopped" if getattr(args, "_workers", False) else ""
        print(f"dynsys {args.command}: interrupted ({name}){stopped}", file=sys.stderr)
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
