"""``dynsys explore [--port P] [--host H] [--open]``: a local web application to click through the model.

The page (``docs/explore.md``): the (Γ, r) chart, where a click or a drag picks (Γ, r); at the
picked point the attractor census, each attractor's orbit, the basin image and the branch
through the picked orbit.  Behind it a JSON API whose answers are the records of the command
line's ``--json`` for the same options, because they are made by the same command functions:

* ``/api/orbit``: ``dynsys orbit --json``;
* ``/api/attractors``: ``dynsys attractors --json``;
* ``/api/basins``: ``dynsys basins --json``;
* ``/api/continue``: ``dynsys continue --json``;
* ``/api/chart``: ``dynsys chart --json`` (kept on disk once completed);

with query parameters named as the command's options (``gamma=1.6&restitution=0.5``,
``max_seconds`` or ``max-seconds``, two values as ``phase_range=0,3.1``),
and, for the page, ``/api/trajectory`` (a kernel run with its dense trajectory from one start:
:func:`dynsys.simulate`), ``/api/basins.png`` (the image of a basin record) and
``/api/python/<endpoint>`` (the Python call and the command line that give the same record).

This module is the command line's side of the explorer: how a query becomes a command's
arguments (the command's own parser, so the options and the one-line refusals are the
command line's), the function a worker runs to make a record (:func:`dynsys.commands.record`, the
function ``--json`` prints: the record is the command line's by construction), and the "copy as
Python" text.  The server, the worker pool and the page are :mod:`dynsys.app`.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import io
import json
import math
import shlex

FLAGS = {"max_seconds": "--max-seconds", "port": "--port", "workers": "--workers"}
"""Python parameter -> flag, for error messages (dynsys.cli)."""

HAS_WORKERS = True

ENDPOINTS: dict[str, str] = {"orbit": "orbit", "attractors": "attractors", "basins": "basins",
                             "continue": "continue", "chart": "chart", "trajectory": "trajectory"}
"""API endpoint -> the ``dynsys`` command (:data:`dynsys.commands.REGISTRY`) that makes its record, or
the page's helper of that name (:data:`HELPERS`)."""

LONG = frozenset({"chart"})
"""Endpoints whose default budget is the server's long one (``--long-seconds``)."""

PATH_TYPES = frozenset({"path", "figure"})
"""Vocabulary types of the options whose value names a file: confined to the cache folder's ``files/``."""

DEFAULT_WORKERS = 2
"""Worker processes of the server (each a warm interpreter with the compiled step loaded)."""


def add_arguments(p) -> None:
    from dynsys._vocabulary import add
    from dynsys.app.cache import default_cache_dir

    add(p, "host", default="127.0.0.1", note="any other address is reachable from the network and is warned "
        "about: the explorer has no authentication")
    add(p, "port", default=0)
    add(p, "open")
    add(p, "workers", default=None, note="each computes one request at a time, warm",
        default_text=f"{DEFAULT_WORKERS}, at most the cores")
    add(p, "cache", default=None, default_text=str(default_cache_dir()))
    add(p, "request_seconds", default=5.0)
    add(p, "long_seconds", default=120.0)
    add(p, "max_request_seconds", default=600.0)
    add(p, "json", note="the server's address as one JSON object on its first line (url, host, port, cache, "
        "workers, pid) instead of the sentence")
    add(p, "max_seconds", default=None, note="a server runs until Ctrl-C unless given: then it stops after S s "
        "(exit 3)", default_text="none")


def run(args) -> int:
    import os
    import pathlib
    import sys

    from dynsys._validate import ParameterError, check_positive_int
    from dynsys.app.cache import default_cache_dir
    from dynsys.app.server import Settings, serve

    if not 0 <= args.port <= 65535:
        raise ParameterError("--port", args.port, "must be in 0..65535 (0: a free port)")
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    workers = min(DEFAULT_WORKERS, cores) if args.workers is None else check_positive_int("--workers", args.workers)
    for flag in ("request_seconds", "long_seconds", "max_request_seconds"):
        v = getattr(args, flag)
        if math.isnan(v) or not 0 < v < math.inf:
            raise ParameterError("--" + flag.replace("_", "-"), v, "must be a number of seconds > 0")
    if args.request_seconds > args.max_request_seconds or args.long_seconds > args.max_request_seconds:
        raise ParameterError("--max-request-seconds", args.max_request_seconds,
                             "must be at least --request-seconds and --long-seconds")
    cache = pathlib.Path(args.cache) if args.cache else default_cache_dir()
    from dynsys._io import check_writable_folder

    check_writable_folder("--cache", cache)
    _require_extra()
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(f"dynsys explore: warning: --host {args.host} makes the explorer reachable from other machines; "
              "it has no authentication, and every request can keep a worker busy", file=sys.stderr)
    settings = Settings(host=args.host, port=args.port, workers=workers, cache_dir=cache.resolve(),
                        request_seconds=args.request_seconds, long_seconds=args.long_seconds,
                        max_request_seconds=args.max_request_seconds)
    lifetime = args.max_seconds  # only an explicit --max-seconds ends a server (a person is its bound)
    if lifetime is not None:
        from dynsys._budget import Budget

        lifetime = Budget(lifetime, argument="--max-seconds").max_seconds  # validates: one line on bad input
        lifetime = None if lifetime == math.inf else lifetime

    def announce(line, url):
        if args.json:
            line = json.dumps({"url": url, "host": settings.host, "port": int(url.rsplit(":", 1)[1].strip("/")),
                               "cache": str(settings.cache_dir), "workers": settings.workers, "pid": os.getpid()})
        print(line, flush=True)

    ended = serve(api(), settings, open_browser=args.open, announce=announce, max_seconds=lifetime)
    if ended == "max-seconds":
        print(f"dynsys explore: served for --max-seconds={lifetime:g} s; stopped", file=sys.stderr)
        return 3
    return 0





def _require_extra() -> None:
    from dynsys._validate import ParameterError

    missing = [m for m in ("starlette", "uvicorn", "plotly") if importlib.util.find_spec(m) is None]
    if missing:
        raise ParameterError("explore", "dynsys[explore]",
                             f"needs {', '.join(missing)}: pip install 'dynsys[explore]'")


# -----------------------------------------------------------------------------
# the API: queries -> the commands' arguments -> the commands' records
# -----------------------------------------------------------------------------


def api():
    """The :class:`dynsys.app.server.Api` of the command line's commands."""
    from dynsys.app.server import Api

    return Api(endpoints=tuple(ENDPOINTS), parse=parse_query, run=run_record, python=python_of,
               initializer=warm_worker, disk_cached=frozenset({"chart"}), image_endpoint="basins",
               page=page_defaults())


def page_defaults() -> dict:
    """What the page starts from (the chart's defaults, the census grid, the image sizes)."""
    return {"gamma": 1.6, "restitution": 0.5, "basin_resolution": 64, "basin_refined": 256,
            "branch_range": [1.0, 6.0]}


def command_module(endpoint: str):
    """The module (or the page's helper) whose options and ``compute`` / ``to_record`` serve ``endpoint``."""
    name = ENDPOINTS[endpoint]
    if name in HELPERS:
        return HELPERS[name]
    from . import REGISTRY, module

    if name == "basins" and name not in REGISTRY:
        return _BasinsCommand  # until `dynsys basins` lands (issue 27)
    return module(name)


class _APIParser(argparse.ArgumentParser):
    """A command's own options (as ``dynsys <command>`` builds them), its one-line refusal raised
    (the text :class:`dynsys.cli._Parser` prints) instead of printed."""

    def error(self, message):
        from dynsys.app.server import Refused

        raise Refused(f"{self.prog}: error: {message} (see {self.prog} --help)")

    def exit(self, status=0, message=None):  # pragma: no cover - no --help/--version here
        from dynsys.app.server import Refused

        raise Refused((message or f"{self.prog}: exit {status}").strip())


_PARSERS: dict = {}


def parser_of(endpoint: str):
    """The argparse parser of the command behind ``endpoint``: :func:`dynsys.commands.load` builds it
    as the command line does (options from the vocabulary, --max-seconds, the old names)."""
    p = _PARSERS.get(endpoint)
    if p is None:
        from . import add_budget_argument, flags_of, load

        name = ENDPOINTS[endpoint]
        mod = command_module(endpoint)
        if isinstance(mod, type):  # a page helper (or the basins stand-in): no registry entry
            p = _APIParser(prog=f"dynsys {name}" if name == "basins" else f"dynsys explore /api/{endpoint}")
            mod.add_arguments(p)
            add_budget_argument(p)
            p.set_defaults(_module=mod, _flags={**flags_of(p), **mod.FLAGS}, _workers=False)
        else:
            p = _APIParser(prog=f"dynsys {name}")
            load(name, p)
        _PARSERS[endpoint] = p
    return p


def _options(p) -> dict:
    return {s: a for a in p._actions for s in a.option_strings}


def parse_query(endpoint: str, items, settings):
    """A query string's ``(key, value)`` items as the command's arguments (a
    :class:`dynsys.app.server.Request`), or :class:`dynsys.app.server.Refused` with the command
    line's one-line message.

    A key is the option without its dashes (``gamma``, ``max_seconds`` or ``max-seconds``); a
    flag takes ``1``/``true`` (or no value) and ``0``/``false``; an option of several values
    takes them comma-separated (``phase=0,3.14``) or repeated.  ``--json`` is always given, and
    ``--max-seconds`` is the server's default budget when the query gives none.  An option that
    names a file must name one inside the cache folder.
    """
    from dynsys.app.cache import PathRefused, inside
    from dynsys.app.server import Refused, Request

    p = parser_of(endpoint)
    opts = _options(p)
    grouped: dict = {}
    order = []
    for key, value in items:
        k = "--" + key.strip().replace("_", "-")
        if k not in grouped:
            order.append(k)
            grouped[k] = []
        grouped[k].append(value)
    argv: list = []
    for k in order:
        if k == "--json":
            continue
        values = grouped[k]
        a = opts.get(k)
        if a is None:  # the parser says "unrecognized arguments", as the command line does
            argv += [f"{k}={v}" for v in values]
            continue
        if a.nargs == 0:  # a flag
            for v in values:
                if v.lower() in ("", "1", "true", "yes", "on"):
                    argv.append(k)
                elif v.lower() not in ("0", "false", "no", "off"):
                    p.error(f"argument {k}: ignored explicit argument {v!r}")
            continue
        if _concept_type(a) in PATH_TYPES:
            out = []
            for v in values:
                try:
                    out.append(str(inside(settings.cache_dir / "files", v)))
                except PathRefused as exc:
                    raise Refused(f"{p.prog}: error: {k}={v!r}: {exc.reason} ({settings.cache_dir / 'files'}): "
                                  "a request writes no file elsewhere") from None
            values = out
        if a.nargs not in (None, "?"):
            argv.append(k)
            for v in values:
                argv += [x for x in v.split(",")] if "," in v or v else [v]
        else:
            if len(values) > 1 and a.nargs is None and not isinstance(a, argparse._AppendAction):
                p.error(f"argument {k}: given {len(values)} times ({', '.join(map(repr, values))})")
            argv += [f"{k}={v}" for v in values]
    from dynsys._validate import ParameterError

    import contextlib

    try:
        with contextlib.redirect_stderr(io.StringIO()):  # an old name's note: the worker's answer carries it
            ns, extra = p.parse_known_args(argv)
    except ParameterError as exc:  # a converter of the vocabulary that refuses in its own words
        raise Refused(f"{p.prog}: error: {exc}") from None
    if extra:
        p.error(f"unrecognized arguments: {' '.join(extra)}")
    default = settings.long_seconds if endpoint in LONG else settings.request_seconds
    if ns.max_seconds is None:
        argv += ["--max-seconds", f"{default:g}"]
        seconds = default
    else:
        seconds = ns.max_seconds
        if seconds > settings.max_request_seconds:
            raise Refused(f"{p.prog}: error: --max-seconds={seconds!r}: more than this explorer allows a request "
                          f"({settings.max_request_seconds:g} s: dynsys explore --max-request-seconds)")
        if not (seconds > 0 and math.isfinite(seconds)):
            seconds = default  # the command refuses it itself (its own message); the pool's bound stays
    argv.append("--json")
    cache_argv = _strip(argv, ("--max-seconds", "--workers", "--threads"))  # a completed chart depends on none
    name = ENDPOINTS[endpoint]
    cmd = ("(the page's helper) " if name in HELPERS else f"dynsys {name} ") + shlex.join(argv)
    return Request(endpoint=endpoint, prog=p.prog, argv=tuple(argv), max_seconds=float(seconds), command=cmd,
                   cache_argv=tuple(cache_argv))


def _concept_type(action) -> str:
    from dynsys._vocabulary import CONCEPTS

    c = CONCEPTS.get(getattr(action, "concept", None) or action.dest)
    return c.type if c is not None else ""


def _strip(argv, flags) -> list:
    out, skip = [], False
    for x in argv:
        if skip:
            skip = False
            continue
        if x in flags:
            skip = True
            continue
        if any(x.startswith(f + "=") for f in flags):
            continue
        out.append(x)
    return out


def run_record(endpoint: str, argv, started: float) -> dict:
    """In a worker: the record ``dynsys <command> <argv>`` prints, with its exit code, or its error.

    The command runs as :func:`dynsys.cli.main` runs it: its budget counts from ``started`` (the
    request's arrival), :func:`dynsys.commands.record` gives its ``--json`` record (the text
    :func:`dynsys.cli.format_json` prints, read back), or :func:`dynsys.commands.run` when the
    query asks for files (``--figure``, ``--out``); a refusal is the command line's one line
    (:func:`dynsys.cli._flag_message`), running out of time without a record is exit 3 with the
    budget's line.  A KeyboardInterrupt (the pool's cancel) propagates.
    """
    import contextlib

    from dynsys._budget import OutOfTime
    from dynsys._validate import ParameterError
    from dynsys.app.server import Refused
    from dynsys.cli import _flag_message, format_json
    from dynsys.model.records import Status

    from . import budget_from_args, record, run

    p = parser_of(endpoint)
    out, err = io.StringIO(), io.StringIO()  # an old option's note goes to stderr, as on the command line
    try:
        with contextlib.redirect_stderr(err):
            args = p.parse_args(list(argv))
    except Refused as exc:
        return {"exit_code": 2, "error": exc.message, "status": "invalid-input"}
    args._started = started
    args.command = ENDPOINTS[endpoint]
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            if getattr(args, "figure", None) or getattr(args, "out", None):
                code = int(run(args) or 0)
                text = out.getvalue()
            else:
                rec, status = record(args, budget_from_args(args))
                code, text = Status(status).exit_code, format_json(rec)
    except ParameterError as exc:
        return {"exit_code": 2, "error": f"{p.prog}: error: {_flag_message(exc, args)}", "status": "invalid-input"}
    except OutOfTime as exc:
        lines = [exc.budget.message(), *exc.notes]
        return {"exit_code": Status.TIME_LIMIT.exit_code, "status": Status.TIME_LIMIT.value,
                "error": "; ".join(f"{p.prog}: {x}" for x in lines)}
    finally:
        from dynsys._budget import set_process_budget

        set_process_budget(None)  # the worker lives on: this request's deadline must not bind the next
    if not text.strip():
        return {"exit_code": code, "error": err.getvalue().strip() or f"{p.prog}: printed no record",
                "status": "failed"}
    return {"exit_code": code, "record": json.loads(text), "notes": err.getvalue().strip()}


def warm_worker() -> dict:
    """A worker's warm-up: the commands imported and the compiled step loaded (compiled once per
    machine: the first time this takes ~15-30 s, which the page shows), then one tiny census."""
    import time

    from dynsys._progress import silence

    silence()  # a worker's stderr is the server's terminal: no progress bars there
    t0 = time.perf_counter()
    for e in ENDPOINTS:
        command_module(e)
        parser_of(e)
    t1 = time.perf_counter()
    from dynsys.step.compiled import compile_entries

    costs = compile_entries()
    t2 = time.perf_counter()
    from dynsys.config.effects import Effects
    from dynsys.orbits.attractors import Starts, attractors

    attractors(1.6, effects=Effects(restitution=0.5), starts=Starts.grid(2), workers=1)
    t3 = time.perf_counter()
    return {"import_s": t1 - t0, "compile_s": t2 - t1, "census_s": t3 - t2, "numba": costs}


# -----------------------------------------------------------------------------
# "copy as Python": the API call that gives the same record
# -----------------------------------------------------------------------------


def _effects_src(r) -> str:
    return f"dynsys.Effects(restitution={float(r or 0.0)!r})"


def _changed(p, ns, dests) -> dict:
    """The options of ``dests`` whose values differ from the parser's defaults."""
    out = {}
    for a in p._actions:
        if a.dest in dests and getattr(ns, a.dest) != a.default:
            out[a.dest] = getattr(ns, a.dest)
    return out


def python_of(endpoint: str, argv) -> str:
    """Python source that computes the record of ``endpoint`` for ``argv`` with the ``dynsys`` API
    (``record`` is the dict ``--json`` prints, without the command's ``parameters``)."""
    p = parser_of(endpoint)
    ns = p.parse_args(list(argv))
    budget = f", max_seconds={ns.max_seconds!r}" if ns.max_seconds is not None else ""
    eff = _effects_src(getattr(ns, "restitution", 0.0))
    lines = ["import dynsys"]
    if endpoint == "orbit":
        names = {"start_phase": "start", "starts": "starts"}
        ch = _changed(p, ns, {"max_period", "transient", "start_phase", "tol", "engine", "starts"})
        if "starts" in ch:
            ch["starts"] = _grid(ch["starts"])
        kw = "".join(f", {names.get(k, k)}={v!r}" for k, v in ch.items())
        lines += [f"drive = {_drive_src(ns)}",
                  f"orbit = dynsys.find_orbit(drive.gamma, effects={eff}{kw})",
                  "record = orbit.to_dict(drive)",
                  "print(orbit.signature, orbit.case, orbit.multipliers)"]
        if ns.drag:
            lines.insert(1, f"# --drag {ns.drag}: effects=dynsys.Effects(restitution=..., drag=dynsys.Drag(...)), "
                            "on heyoka (docs/drag.md)")
    elif endpoint == "attractors":
        lines.append("from dynsys.orbits.attractors import Starts")
        rng = f"phase={tuple(ns.phase_range)!r}, velocity={tuple(ns.velocity_range)!r}"
        starts = (f"Starts.random({ns.random!r}, seed={ns.seed!r}, {rng})" if ns.random is not None else
                  f"Starts.grid({_grid(ns.starts)!r}, {rng})")
        names = {"steps": "n_steps", "threads": "workers"}
        kw = "".join(f", {names.get(k, k)}={v!r}" for k, v in
                     _changed(p, ns, {"steps", "max_period_steps", "threads"}).items())
        lines += [f"census = dynsys.attractors({ns.gamma!r}, effects={eff}, starts={starts}{kw}{budget})",
                  "record = census.to_dict()", "print(census.fractions)"]
    elif endpoint == "basins":
        names = {"steps": "n_steps"}
        kw = "".join(f", {names.get(k, k)}={v!r}" for k, v in
                     _changed(p, ns, {"steps", "max_period_steps", "workers"}).items())
        rng = "".join(f", {k}={tuple(getattr(ns, k + '_range'))!r}" for k in ("phase", "velocity")
                      if getattr(ns, k + "_range") != _default(p, k + "_range"))
        lines += [f"image = dynsys.basins({ns.gamma!r}, effects={eff}, resolution={_grid(ns.resolution)!r}"
                  f"{rng}{kw}{budget})",
                  "record = image.to_dict()", "print(image.fractions)  # image.labels: the attractor of each pixel"]
    elif endpoint == "continue":
        lo, hi = ns.gamma_range
        sig = f", signature={ns.signature!r}" if ns.signature else ""
        lines += ["from dynsys.orbits.continuation import census_branches",
                  f"result = census_branches({ns.gamma!r}, ({lo!r}, {hi!r}), effects={eff}, "
                  f"starts={_grid(ns.starts)!r}{sig}{budget})",
                  "record = result.to_dict()", "for branch in result.branches:", "    print(branch)"]
    elif endpoint == "chart":
        ch = _changed(p, ns, {"max_period", "boundary_points", "seed_restitution", "workers"})
        kw = "".join(f", {k}={v!r}" for k, v in ch.items())
        lines += ["from dynsys.explore.chart import chart",
                  f"ch = chart(restitution={tuple(ns.restitution_range)!r}{kw}{budget})", "record = ch.to_dict()",
                  "print(ch)"]
    elif endpoint == "trajectory":
        lines += [f"run = dynsys.simulate({ns.gamma!r}, n_impacts={ns.impacts!r}, transient={ns.transient!r}, "
                  f"start={_start_src(ns)}, dense={ns.samples!r}, engine='kernel', effects={eff}{budget})",
                  "record = run.to_dict()  # run.trajectory: time (rad), ball and plate positions (g/ω²)"]
    return "\n".join(lines) + "\n"


def _default(p, dest):
    for a in p._actions:
        if a.dest == dest:
            return a.default
    return None


def _grid(g):
    if isinstance(g, (list, tuple)):
        return g[0] if len(g) == 1 else tuple(g)
    return 64 if g is None else g


def _drive_src(ns) -> str:
    kw = f"gamma={ns.gamma!r}"
    if getattr(ns, "frequency", None) is not None:
        kw += f", frequency_hz={ns.frequency!r}"
    if getattr(ns, "g", None) is not None:
        kw += f", g={ns.g!r}"
    return f"dynsys.Drive({kw})"


def _start_src(ns) -> str:
    if ns.start_height == 0.0 and ns.start_velocity == 0.0:
        return f"dynsys.Start(phase={ns.start_phase!r})"
    return f"dynsys.Start(phase={ns.start_phase!r}, height={ns.start_height!r}, velocity={ns.start_velocity!r})"


# -----------------------------------------------------------------------------
# the page's helpers, written as commands (options from the vocabulary, compute, to_record)
# -----------------------------------------------------------------------------


class _TrajectoryCommand:
    """``/api/trajectory``: one start's run on the kernel with its dense trajectory (the page draws a
    basin pixel's start, and an attractor's orbit as height over time): :func:`dynsys.simulate`."""

    FLAGS = {"gamma": "--gamma", "n_impacts": "--impacts", "transient": "--transient", "dense": "--samples",
             "phase": "--start-phase", "height": "--start-height", "velocity": "--start-velocity"}

    @staticmethod
    def add_arguments(p) -> None:
        from dynsys._vocabulary import add

        add(p, "gamma", required=True)
        add(p, "restitution", default=0.0)
        add(p, "start_phase", default=0.0, note="with --start-height and --start-velocity: any start")
        add(p, "start_velocity", default=0.0)
        add(p, "start_height", default=0.0)
        add(p, "impacts", default=40)
        add(p, "transient", default=0)
        add(p, "samples", default=48, note="of the dense trajectory")
        add(p, "frequency", default=None)
        add(p, "g", default=None)
        add(p, "json")

    @staticmethod
    def compute(args, budget):
        from dynsys._validate import check_positive_int
        from dynsys.engines.engine import simulate
        from dynsys.model.records import Start

        from . import drive_from_args, effects_from_args

        check_positive_int("--impacts", args.impacts)
        check_positive_int("--samples", args.samples)
        drive = drive_from_args(args)
        effects = effects_from_args(args)
        start = (Start(phase=args.start_phase) if args.start_height == 0.0 and args.start_velocity == 0.0 else
                 Start(phase=args.start_phase, height=args.start_height, velocity=args.start_velocity))
        return simulate(drive.gamma, n_impacts=args.impacts, transient=args.transient, start=start,
                        dense=args.samples, engine="kernel", effects=None if effects.is_paper else effects,
                        max_seconds=budget)

    @staticmethod
    def to_record(res, args, budget) -> dict:
        from . import drive_from_args, effects_from_args

        drive, effects = drive_from_args(args), effects_from_args(args)
        d = res.to_dict()
        d["effects"] = effects.to_dict()
        d["parameters"] = {**drive.to_dict(), "impacts": args.impacts, "transient": args.transient,
                           "start": {"phase": args.start_phase, "height": args.start_height,
                                     "velocity": args.start_velocity},
                           "samples": args.samples, "engine": res.engine, "effects": effects.to_dict()}
        d["units"] = {"time": "rad (phase ωt)", "phase": "rad", "velocities": "g/ω", "positions": "g/ω²",
                      "velocity_scale_m_s": drive.velocity_scale_m_s}
        return d

    @staticmethod
    def show(res, args) -> None:  # pragma: no cover - the API prints JSON only
        print(res)


class _BasinsCommand:
    """``/api/basins`` until ``dynsys basins`` lands (issue 27): :func:`dynsys.basins` at Γ, r with
    the image's labels in the record (``labels[i][j]``: phase cell i, velocity cell j)."""

    FLAGS = {"gamma": "--gamma", "resolution": "--resolution", "phase": "--phase-range",
             "velocity": "--velocity-range", "n_steps": "--steps", "max_period_steps": "--max-period-steps",
             "workers": "--workers"}

    @staticmethod
    def add_arguments(p) -> None:
        from dynsys._vocabulary import add
        from dynsys.explore.basins import BASIN_STEPS
        from dynsys.orbits.attractors import MAX_PERIOD_STEPS, PHASE_RANGE, VELOCITY_RANGE

        add(p, "gamma", required=True)
        add(p, "restitution", default=0.0)
        add(p, "resolution", default=[64])
        add(p, "phase_range", default=PHASE_RANGE)
        add(p, "velocity_range", default=VELOCITY_RANGE)
        add(p, "steps", default=BASIN_STEPS)
        add(p, "max_period_steps", default=MAX_PERIOD_STEPS)
        add(p, "workers", default=None)
        add(p, "json")

    @staticmethod
    def compute(args, budget):
        from dynsys._validate import ParameterError
        from dynsys.explore.basins import basins

        from . import effects_from_args

        if len(args.resolution) > 2:
            raise ParameterError("--resolution", args.resolution, "takes N or N M")
        res = args.resolution[0] if len(args.resolution) == 1 else tuple(args.resolution)
        return basins(args.gamma, effects=effects_from_args(args), resolution=res, phase=tuple(args.phase_range),
                      velocity=tuple(args.velocity_range), n_steps=args.steps,
                      max_period_steps=args.max_period_steps, workers=args.workers, progress=False,
                      max_seconds=budget)

    @staticmethod
    def to_record(img, args, budget) -> dict:
        d = img.to_dict()
        d["labels"] = img.labels.tolist()
        d["parameters"] = {"gamma": args.gamma, "restitution": img.effects.restitution, "resolution": list(img.shape),
                           "steps": args.steps, "max_period_steps": args.max_period_steps, "workers": args.workers,
                           "max_seconds": budget.max_seconds}
        return d

    @staticmethod
    def show(img, args) -> None:  # pragma: no cover - the API prints JSON only
        print(img)


HELPERS = {"trajectory": _TrajectoryCommand}
"""The page's helpers (not commands of the command line)."""
