"""The ``dynsys`` command line.

Each subcommand lives in its own module under :mod:`dynsys.commands` (listed in
:data:`dynsys.commands.REGISTRY`, imported only when that command runs) and builds its
options from the one vocabulary (``dynsys._vocabulary``, ``docs/cli.md``).  Bad input
is reported as one line on stderr naming the argument and value, with exit status 2,
never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys

from dynsys._validate import ParameterError

__all__ = ["main", "emit_json", "format_json", "build_parser", "parse_args", "CommandLineError"]

from dynsys._json import emit_json, format_json  # noqa: E402  (one writer of JSON below both cli and commands)


_SUBPARSERS: dict = {}
"""Command name -> its parser (errors about its arguments are reported in its name)."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``dynsys CMD: error: argument --x: ... (dynsys CMD --help)``,
    exit status 2 (the usage block is left to ``--help``)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class CommandLineError(ParameterError):
    """A command line argparse refused (:func:`parse_args`); its text is the line the CLI prints."""

    def __init__(self, prog: str, message: str):
        super().__init__(prog, None, message)
        self.line = f"{prog}: error: {message}"

    def __str__(self) -> str:
        return self.line

    def __reduce__(self):
        return (type(self), (self.argument, self.reason))


class _RaisingParser(_Parser):
    def error(self, message):
        raise CommandLineError(self.prog, message)


def command_of(argv) -> str | None:
    """The command a command line names: its first word that is not an option (None if none)."""
    for word in argv:
        if not word.startswith("-"):
            return word
    return None


def build_parser(commands=None, parser_class=_Parser) -> argparse.ArgumentParser:
    """The ``dynsys`` parser with the options of ``commands`` (names; None: every command).

    Every command is listed with its help, but only the named commands' modules are imported
    and their options built (``dynsys --help`` imports no command module)."""
    from dynsys._version import __version__
    from dynsys.commands import REGISTRY, load

    wanted = set(REGISTRY) if commands is None else set(commands)
    p = parser_class(
        prog="dynsys",
        description="Completely inelastic ball on a vibrating plate (Miao, Sui & Wei, PRE 63, 031304). "
                    "Start here: docs/index.md; every option: docs/cli.md.",
    )
    p.add_argument("--version", action="version", version=f"dynsys {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=parser_class)
    for name, cmd in REGISTRY.items():
        sp = sub.add_parser(name, help=cmd.help, description=cmd.help)
        _SUBPARSERS[name] = sp
        if name in wanted:
            load(name, sp)
    return p


def parse_args(argv):
    """Parse a ``dynsys`` command line without exiting: the namespace the command runs on
    (for :func:`dynsys.commands.record`), or :class:`CommandLineError` (its text is the
    CLI's one-line error).  ``parse_args(["orbit", "--gamma", "4"])``."""
    argv = list(argv)
    parser = build_parser([command_of(argv)] if command_of(argv) else (), parser_class=_RaisingParser)
    args = parser.parse_args(argv)
    if not getattr(args, "_module", None):
        raise CommandLineError("dynsys", "name a command (dynsys --help)")
    return args


def main(argv=None) -> int:
    """Entry point of the ``dynsys`` console script; returns the exit status (``docs/status.md``).

    Only the named command's module is imported.  A signal at any moment — while that
    module (and numpy, numba, heyoka behind it) is still importing, while parsing or
    running — ends the command with one line and 130 (SIGINT) or 143 (SIGTERM)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    name = command_of(argv)
    from dynsys._interrupt import handle_signals, raise_if_received

    args = None
    try:
        with handle_signals():  # SIGTERM like Ctrl-C; a second signal exits at once
            # the command line only writes files: a non-interactive matplotlib backend
            # (inherited by worker processes) unless the user chose one; the library
            # itself never selects a backend (dynsys.explore.plot uses no pyplot)
            os.environ.setdefault("MPLBACKEND", "Agg")
            parser = build_parser([name] if name else ())
            raise_if_received()  # a signal an extension swallowed while the command imported
            args, extra = parser.parse_known_args(argv)
            if extra:  # said by the command's own parser: "dynsys simulate: error: unrecognized arguments: ..."
                sub = _SUBPARSERS.get(getattr(args, "command", None), parser)
                sub.error(f"unrecognized arguments: {' '.join(extra)}")
            if not getattr(args, "_module", None):
                parser.print_help()
                return 2
            from dynsys._budget import process_started

            args._started = process_started()  # --max-seconds counts from the process's start (/proc)
            if getattr(args, "json", False):  # a bar on the terminal would be mixed into the document
                from dynsys._progress import silenced

                with silenced():  # for this command only (main() may run in-process: tests, notebooks)
                    return _run(args)
            return _run(args)
    except KeyboardInterrupt as exc:
        _interrupted(exc, name, args)
    except ParameterError as exc:
        if _signalled():
            _interrupted(_signalled(), name, args)
        print(f"dynsys {args.command if args else name}: error: {_flag_message(exc, args)}", file=sys.stderr)
        return 2
    except Exception:
        if _signalled():  # the consequence of the signal (an import it broke), not a failure of its own
            _interrupted(_signalled(), name, args)
        raise


def _signalled():
    """The :class:`Interrupted` of a signal already caught in this process, or None."""
    from dynsys._interrupt import Interrupted, received

    signum = received()
    return None if signum is None else Interrupted(signum)


def _run(args) -> int:
    from dynsys._budget import OutOfTime

    try:
        from dynsys.commands import run

        return int(run(args) or 0)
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


def _interrupted(exc: KeyboardInterrupt, name, args):
    """One line (and the notes of what was finished), then exit 130/143 at once."""
    from dynsys._interrupt import Interrupted

    code = exc.exit_code if isinstance(exc, Interrupted) else 130
    signame = exc.args[0] if isinstance(exc, Interrupted) and exc.args else "SIGINT"
    stopped = "; workers stopped" if getattr(args, "_workers", False) else ""
    print(f"dynsys{' ' + name if name else ''}: interrupted ({signame}){stopped}", file=sys.stderr)
    for note in getattr(exc, "notes", []):
        print(f"dynsys {name}: {note}", file=sys.stderr)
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
