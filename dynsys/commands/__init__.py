"""Subcommands of the ``dynsys`` command line, one module each (see :mod:`dynsys.cli`).

:data:`REGISTRY` names every command, its module and its one-line help, so that
``dynsys --help`` lists them without importing one.  A command module exposes
``add_arguments(parser)`` (its options, built with ``dynsys._vocabulary.add``) and
either ``compute(args, budget) -> result``, ``to_record(result, args, budget) -> dict`` and
``show(result, args)`` (optionally ``draw(result, args, path)`` for ``--figure``, else the
result's ``plot()`` is drawn, and ``notes(result) -> list[str]`` for stderr), which :func:`run` turns into the command
(``--json``, ``--out FILE.json``, ``--figure FILE`` handled once, here), or a ``run(args)``
of its own (``scene``, ``paper``).  :func:`record` gives the JSON record of a parsed
command line without printing (the web explorer answers with it).
"""

from collections import namedtuple

from dynsys._vocabulary import count  # noqa: F401  (the commands' count type, one definition)


class Command(namedtuple("Command", "name module help")):
    """One ``dynsys`` command: its name, its module under dynsys.commands and its one-line help
    (a named tuple: ``dynsys --help`` imports no dataclasses)."""

    __slots__ = ()


REGISTRY: dict[str, Command] = {c.name: c for c in (
    Command("simulate", "simulate", "integrate the hybrid system at one Γ and print its impact records"),
    Command("orbit", "orbit", "find the attracting periodic orbit at one Γ, its Floquet multipliers and its case "
                              "(I-IV or other)"),
    Command("attractors", "attractors", "census of the attractors many starts reach at one Γ, with their basin "
                                        "fractions"),
    Command("basins", "basins", "basin image at one Γ: which attractor each take-off phase × velocity reaches, with "
                                "the attractor table, fractions and boundary measures"),
    Command("attractors-across", "across", "every attractor followed across a path in Γ (or r): basin fractions, "
                                           "births, deaths and mergers, refined onto located bifurcations"),
    Command("cascade", "cascade", "bifurcation cascade: band N of the motion from rest (r = 0, Γ*_{N-1} < Γ <= Γ*_N), "
                                  "or with --restitution R the period-doubling cascade of the period-N orbit "
                                  "(default N = 1)"),
    Command("continue", "continuation", "continue the branches of the periodic orbits found at one Γ (a census of "
                                        "starts) in Γ through folds, with their bifurcations and nonsmooth events "
                                        "located"),
    Command("chart", "chart", "the (Γ, r) chart: fold and flip loci by two-parameter continuation, chattering and "
                              "grazing boundaries"),
    Command("energy", "energy", "mean power input P (W) and granular temperature E₀ (J) per grain at one Γ "
                                "(paper Eqs. 6-16)"),
    Command("layer", "layer", "simulate the granular layer itself: a 1-D column of N grains on the plate "
                              "(event-driven, docs/layer.md)"),
    Command("scene", "scene", "run a scene file (TOML): compute only what its requested outputs need and write them"),
    Command("paper", "paper", "reproduce Figs. 1-3 and the Case I-IV table of Miao, Sui & Wei (2001) into a folder"),
    Command("explore", "explore", "a local web application: the (Γ, r) chart, the attractors, orbits, basins and "
                                  "branches at the point you click, from a JSON API that answers with the commands' "
                                  "--json records (docs/explore.md)"),
)}
"""Command name -> :class:`Command`, in the order ``dynsys --help`` lists them."""


def module(name: str):
    """The module of command ``name`` (imported now)."""
    import importlib

    return importlib.import_module(f"dynsys.commands.{REGISTRY[name].module}")


def flags_of(parser) -> dict:
    """Python parameter -> option of a command's parser, from the vocabulary: each concept's
    name and its plain API keyword (``n_steps=`` -> ``--steps``), for errors raised below
    the command line (dynsys.cli names the option, not the keyword)."""
    from dynsys._vocabulary import CONCEPTS

    out = {"max_seconds": "--max-seconds"}
    for action in parser._actions:
        key = getattr(action, "concept", None)
        if key is None or not action.option_strings:
            continue
        c = CONCEPTS[key]
        out.setdefault(key, c.option)
        api = c.api.rstrip("=")
        if api.isidentifier():
            out.setdefault(api, c.option)
    return out


def load(name: str, parser) -> None:
    """Import command ``name`` and build its options into ``parser`` (with --max-seconds and the old names)."""
    from dynsys._vocabulary import add_old_names

    mod = module(name)
    mod.add_arguments(parser)
    if "--max-seconds" not in parser._option_string_actions:
        add_budget_argument(parser)
    add_old_names(parser)
    flags = flags_of(parser)
    flags.update(getattr(mod, "FLAGS", {}))
    parser.set_defaults(_module=mod, _flags=flags, _workers=getattr(mod, "HAS_WORKERS", False))


def record(args, budget=None):
    """The command's JSON record of a parsed command line and its status, without printing:
    ``(dict, Status)``, the same record ``--json`` prints (``args`` from
    :func:`dynsys.cli.parse_args`; ``budget`` a :class:`dynsys._budget.Budget`, default
    that of ``--max-seconds``)."""
    from dynsys.model.records import Status

    mod = args._module
    if not hasattr(mod, "compute"):
        raise TypeError(f"dynsys {args.command} writes files, it has no record")
    budget = budget if budget is not None else budget_from_args(args)
    result = mod.compute(args, budget)
    return mod.to_record(result, args, budget), Status(result.status)


def draw(mod, result, args, path) -> None:
    """``--figure PATH``: the command's own ``draw``, else the result's ``plot()`` written by
    :func:`dynsys.plot.save_figure` (the one figure writer)."""
    if hasattr(mod, "draw"):
        mod.draw(result, args, path)
        return
    from dynsys.explore.plot import save_figure

    save_figure(result.plot(), path, close=True)


def run(args) -> int:
    """Run a parsed command: compute, then --figure, --out and --json or the text (docs/cli.md)."""
    import sys

    mod = args._module
    if not hasattr(mod, "compute"):
        return mod.run(args)
    from dynsys._io import check_output_file

    figure = getattr(args, "figure", None)
    out = getattr(args, "out", None)
    for flag, path in (("--figure", figure), ("--out", out)):
        if path:
            check_output_file(flag, path)  # before computing: not a traceback at the end
    budget = budget_from_args(args)
    result = mod.compute(args, budget)
    from dynsys._interrupt import raise_if_received

    raise_if_received()  # a Ctrl-C that a C extension swallowed while importing (heyoka's sympy)
    if figure:
        draw(mod, result, args, figure)
    rec = mod.to_record(result, args, budget) if (out or args.json) else None
    if out:
        from dynsys._io import atomic_write_text
        from dynsys._json import format_json

        atomic_write_text(out, format_json(rec))
    if args.json:
        from dynsys._json import emit_json

        emit_json(rec)
    else:
        mod.show(result, args)
        for flag, path in (("figure", figure), ("record", out)):
            if path:
                print(f"# {flag}: {path}")
    for line in getattr(mod, "notes", lambda r: [])(result):
        print(f"dynsys {args.command}: {line}", file=sys.stderr)
    return exit_code(result.status)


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


MAX_SECONDS_HELP = ("default {default:g}: DYNSYS_MAX_SECONDS if set, else "
                    "dynsys._budget.DEFAULT_MAX_SECONDS; inf: none.  A run that cannot finish in it is refused "
                    "before it starts; one that runs out stops, keeps what it finished and exits 3 (docs/status.md)")


def add_budget_argument(p) -> None:
    """``--max-seconds`` (every command has it; :func:`load` adds it)."""
    from dynsys._vocabulary import add

    add(p, "max_seconds", default=None, note=MAX_SECONDS_HELP.format(default=_default_max_seconds()))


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
