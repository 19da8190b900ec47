"""One vocabulary for the command line, the scenes and the web explorer (issue 25).

Every option of every ``dynsys`` command is a *concept* of :data:`CONCEPTS`: its option
name, the type of its value, its meaning and units, the keyword that carries it in the
Python API, the scene key it is written as, and its old spellings.  Commands build their
options with :func:`add` (``add(parser, "gamma", required=True)``), so the same concept has
the same name, type and meaning in every command; ``tests/test_vocabulary.py`` walks every
parser against this table, and ``docs/cli.md`` is generated from the parsers
(``python -m dynsys.commands._reference``).  The web explorer names its HTTP query
parameters as the options (without the dashes).

The naming rule: an option is its API keyword with ``-`` for ``_`` (``--max-seconds`` is
``max_seconds=``, ``--starts`` is ``starts=``, ``--e`` is the grains' ``e``), except where
one word of the API names two things: ranges are ``--<quantity>-range LO HI`` (the API's
``phase=(lo, hi)`` is ``--phase-range``), and ``--workers`` is always processes (a census's
threads are ``--threads``).

Old spellings are accepted for one release with a one-line note on stderr ("--grid is the
old name of --starts; it will go in the next release"); they live in the ``old`` field of
their concept (option names) and in :data:`OLD_VALUES` (values such as ``closed-form``)
and nowhere else.  An old option name is registered only on a parser that does not use
that name for a concept of its own (``--restitution`` is the old name of
``--restitution-range`` on ``chart`` only).

Pure data and small helpers: this module imports only the standard library.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections import namedtuple

__all__ = ["Concept", "CONCEPTS", "ENGINES", "OLD_VALUES", "figure_formats", "RECORD_FORMATS", "add",
           "add_old_names", "concept_of", "count", "option_of", "argv_from_params", "NEXT_RELEASE"]

NEXT_RELEASE = "it will go in the next release"
"""What an old spelling's note says about its future."""


class Concept(namedtuple("Concept", "key option type meaning units api old scene choices metavar")):
    """One concept of the command line: one option name, one type, one meaning.

    Attributes
    ----------
    key : str
        The concept's name and its ``argparse`` destination (``args.<key>``).
    option : str
        The option (``--gamma``); a positional argument's name has no dashes.
    type : str
        ``float``, ``count`` (a whole number, also written ``1e6``), ``text``, ``flag``
        (no value), ``choice`` (one of a list), ``range`` (two floats LO HI), ``path``
        (a file or folder to write), ``figure`` (an image file, its format checked while
        parsing), ``starts`` (N, or N M).
    meaning : str
        One line: what the value is (each command may add a note and its default).
    units : str
        Units of the value ("" when dimensionless or not a quantity).
    api : str
        The Python keyword that takes it (``effects=Effects(restitution=...)``, ``starts=``).
    old : tuple of str
        Old option names still accepted (with a note) for one release.
    scene : str
        The scene-file key of the concept (``[effects].restitution``), "" if scenes have none.
    choices : tuple of str
        The values of a ``choice`` (engines: :data:`ENGINES`, chosen by job).
    metavar : str or tuple of str or None
        How ``--help`` shows the value (``G``, ``LO HI``).
    """

    __slots__ = ()

    @property
    def positional(self) -> bool:
        return not self.option.startswith("-")


ENGINES: dict[str, tuple[str, ...]] = {
    "ball": ("kernel", "heyoka"),  # the one map's engines: the closed-form step, the integrated flow
    "layer": ("column", "lammps"),  # the layer's engines: the 1-D event-driven column, 3-D spheres on LAMMPS
}
"""The engine choices of each job, one list each (``--engine``)."""

OLD_VALUES: dict[str, dict[str, str]] = {
    "engine": {"closed-form": "kernel"},  # the kernel's former name
}
"""Concept -> {old value: its current name}: accepted with a note for one release."""

def figure_formats() -> tuple[str, ...]:
    """The file extensions matplotlib writes here (``FigureCanvasBase.get_supported_filetypes()``:
    it depends on matplotlib's version and Pillow's); imports matplotlib, so it is asked only
    when a command is given ``--figure``."""
    from matplotlib.backend_bases import FigureCanvasBase

    return tuple(sorted(FigureCanvasBase.get_supported_filetypes()))

RECORD_FORMATS = ("json",)
"""File extensions ``--out FILE`` writes a command's record in (the ``--json`` record)."""


def _c(key, option, type, meaning, units="", api="", old=(), scene="", choices=(), metavar=None) -> Concept:
    return Concept(key, option, type, meaning, units, api, tuple(old), scene, tuple(choices), metavar)



_TABLE = (
    # the drive and the ball
    _c("gamma", "--gamma", "float", "dimensionless plate acceleration Γ = 4π²f²A/g (> 1)", "", "gamma",
       scene="[gamma].value", metavar="G"),
    _c("frequency", "--frequency", "float", "driving frequency f (sets the SI scales)", "Hz",
       "Drive(frequency_hz=)", scene="[system].frequency_hz", metavar="F"),
    _c("g", "--g", "float", "gravitational acceleration", "m/s²", "Drive(g=)", scene="[system].g"),
    _c("restitution", "--restitution", "float",
       "plate restitution r: a rebound off the plate leaves with w⁺ = -r w⁻ (0: the paper's completely inelastic "
       "ball)", "", "effects=Effects(restitution=)", scene="[effects].restitution", metavar="R"),
    _c("drag", "--drag", "text",
       "air drag on the ball, LAW:COEFFICIENT: linear:b (Stokes, b in 1/s) or quadratic:k (k in 1/m); no closed "
       "form, so heyoka integrates it (docs/drag.md)", "", "effects=Effects(drag=Drag(law, coefficient))",
       scene="[effects].drag", metavar="LAW:COEFF"),
    _c("engine", "--engine", "choice", "the engine whose numbers these are", "", "engine=", choices=ENGINES["ball"]),
    # the grains
    _c("e", "--e", "float", "restitution e between grains (the paper's e)", "", "Grains(e=), e=", scene="[system].e",
       metavar="E"),
    _c("lam", "--lam", "float", "grain separation λ", "m", "Grains(lam=), lam=", scene="[system].lambda_m"),
    _c("m", "--m", "float", "grain mass", "kg", "Grains(m=), m=", scene="[system].m_kg"),
    # ranges: --<quantity>-range LO HI
    _c("gamma_range", "--gamma-range", "range", "Γ range [LO, HI]", "", "to=(lo, hi)", old=("--range",),
       scene="[outputs.branches].range", metavar=("LO", "HI")),
    _c("restitution_range", "--restitution-range", "range", "plate restitution range [LO, HI]", "",
       "restitution=(lo, hi)", old=("--restitution",), scene="[outputs.chart].restitution", metavar=("LO", "HI")),
    _c("phase_range", "--phase-range", "range", "take-off phases [LO, HI]", "rad", "phase=(lo, hi)",
       old=("--phase",), scene="[outputs.basins].phase", metavar=("LO", "HI")),
    _c("velocity_range", "--velocity-range", "range", "take-off relative velocities [LO, HI], >= 0", "g/ω",
       "velocity=(lo, hi)", old=("--velocity",), scene="[outputs.basins].velocity", metavar=("LO", "HI")),
    # starts and searches
    _c("starts", "--starts", "starts",
       "the starts of a census: N gives N × N (take-off phase × velocity), N M gives N phases × M velocities",
       "", "starts=", old=("--grid",), scene="[outputs.branches].starts", metavar="N"),
    _c("resolution", "--resolution", "starts",
       "pixels of a basin image: N gives N × N (take-off phase × velocity), N M gives N phases × M velocities", "",
       "resolution=", scene="[outputs.basins].resolution", metavar="N"),
    _c("values", "--values", "count", "values of a path, evenly spaced over its range (both ends included)", "",
       "values=numpy.linspace(lo, hi, N)", metavar="N"),
    _c("no_refine", "--no-refine", "flag", "do not refine births and deaths onto the bifurcations continuation "
       "locates", "", "refine=False"),
    _c("random", "--random", "count", "COUNT starts drawn uniformly over phase × velocity instead of a grid "
       "(seeded by --seed)", "", "starts=Starts.random(count)", metavar="COUNT"),
    _c("seed", "--seed", "count", "seed of the random numbers (numpy default_rng)", "", "seed="),
    _c("start_phase", "--start-phase", "float", "phase at which the ball starts at rest on the plate", "rad",
       "start="),
    _c("signature", "--signature", "text", "only the orbits of this signature, e.g. 1T:I", "", "signature="),
    _c("impacts", "--impacts", "count", "impacts recorded", "", "n_impacts=", metavar="N"),
    _c("transient", "--transient", "count", "impacts discarded before recording", "", "transient=", metavar="K"),
    _c("max_period", "--max-period", "count", "largest motion period", "plate cycles", "max_period=", metavar="N"),
    _c("steps", "--steps", "count", "bound on the map steps of each start", "", "n_steps=", metavar="N"),
    _c("max_period_steps", "--max-period-steps", "count", "largest period detected in a start's records",
       "map steps", "max_period_steps="),
    _c("tol", "--tol", "float", "orbit residual tolerance", "rad", "tol="),
    _c("integrator_tol", "--integrator-tol", "float", "heyoka's integration tolerance (relative and absolute)",
       "", "options=EngineOptions(tol=)", old=("--tol",)),
    # cascades, branches and charts
    _c("band", "--band", "count", "band number N: for r = 0 the band Γ*_{N-1} < Γ <= Γ*_N, with --restitution: "
       "cycles per impact of the first orbit", "", "band=", metavar="N"),
    _c("grid_step", "--grid-step", "float", "Γ step of the bracketing scan", "", "grid_step="),
    _c("boundary_points", "--boundary-points", "count", "r values at which the boundaries are located", "",
       "boundary_points="),
    _c("seed_restitution", "--seed-restitution", "float", "r of the cascade that starts the loci", "",
       "seed_restitution="),
    # energy
    _c("energy_model", "--energy-model", "text", "energy per collision", "", "energy_model=", metavar="NAME",
       scene="[system].energy_model"),
    _c("haff_gamma", "--haff-gamma", "float", "Haff constant γ of the paper's Eq. (7)", "", "haff_gamma="),
    # the layer
    _c("grains", "--grains", "count", "number of grains N (>= 1)", "", "n_grains=", metavar="N"),
    _c("contact_time", "--contact-time", "float", "contact duration t_c of the TC model", "s", "contact_time="),
    _c("diameter", "--diameter", "float", "grain diameter", "m", "diameter="),
    _c("spread", "--spread", "float", "random start velocities about the plate's", "m/s", "spread="),
    _c("cycles", "--cycles", "count", "plate cycles recorded", "plate cycles", "cycles="),
    _c("transient_cycles", "--transient-cycles", "count", "plate cycles run before recording", "plate cycles",
       "transient_cycles=", old=("--transient",)),
    _c("samples", "--samples", "count", "samples per plate cycle", "", "samples_per_cycle="),
    _c("max_events", "--max-events", "count", "bound on the events of the run", "", "max_events="),
    _c("ball", "--ball", "flag", "also the single ball's P and E₀ at this Γ (dynsys.energy_report, same e, λ, m)",
       "", "energy_report()"),
    _c("arrays", "--arrays", "flag", "with --json: every array of the record too", "", "to_dict(arrays=True)"),
    _c("ranks", "--ranks", "count", "MPI ranks of LAMMPS (mpiexec -n K lmp)", "", "ranks="),
    _c("friction", "--friction", "float", "Coulomb friction μ between spheres", "", "friction="),
    _c("work_dir", "--work-dir", "path", "folder of the restart files", "", "work_dir=", metavar="DIR"),
    _c("dump", "--dump", "path", "write the trajectory there: one LAMMPS dump custom frame a sample (id type radius "
       "mass x y z vx vy vz omegax omegay omegaz; OVITO reads it)", "", "dump=", metavar="FILE"),
    _c("data", "--data", "path", "start from this LAMMPS data file (atom_style sphere)", "", "data_file=",
       metavar="FILE"),
    _c("restart", "--restart", "path", "start from this LAMMPS restart file", "", "restart_file=", metavar="FILE"),
    _c("contact", "--contact", "choice", "the contact law of the spheres: Hertz-Mindlin or Hooke (linear)", "",
       "contact=", choices=("hertz", "hooke")),
    _c("oversubscribe", "--oversubscribe", "flag", "allow more MPI ranks than cores (MPICH ranks busy-wait)", "",
       "oversubscribe=True"),
    _c("polydispersity", "--polydispersity", "float", "relative half-width w of the uniform diameter distribution "
       "[d(1 - w), d(1 + w)]", "", "polydispersity="),
    # running: budget, parallelism, output
    _c("max_seconds", "--max-seconds", "float", "wall-clock budget of the command", "s", "max_seconds=",
       metavar="S"),
    _c("workers", "--workers", "count", "worker processes of the local pool", "", "workers=",
       scene="[run].workers", metavar="N"),
    _c("threads", "--threads", "count", "threads of this process", "", "workers=", old=("--workers",), metavar="N"),
    _c("resume", "--resume", "flag", "continue the run an interrupted (or time-limited) run left behind", "",
       "resume=True"),
    _c("no_progress", "--no-progress", "flag", "no progress bars (default: only on a terminal, never with --json)",
       "", "progress=False"),
    _c("json", "--json", "flag", "print one JSON object (the command's record) on stdout", ""),
    _c("out", "--out", "path", "where the results are written", "", "", metavar="PATH"),
    _c("figure", "--figure", "figure", "draw the result into this image file (its extension is the format: "
       + ", ".join(("png", "pdf", "svg", "...")) + ")", "", ".plot()", metavar="FILE"),
    # the explorer (dynsys explore, docs/explore.md): its server, and the page's starts
    _c("start_velocity", "--start-velocity", "float", "velocity of the ball relative to the plate at the start "
       "(>= 0 at a take-off)", "g/ω", "start=Start(velocity=)"),
    _c("start_height", "--start-height", "float", "gap between the ball and the plate at the start", "g/ω²",
       "start=Start(height=)"),
    _c("resolution", "--resolution", "starts", "pixels of an image: N gives N × N (take-off phase × velocity), N M "
       "gives N phases × M velocities", "", "resolution=", scene="[outputs.basins].resolution", metavar="N"),
    _c("host", "--host", "text", "address the server binds (127.0.0.1: this machine only)", "", "", metavar="HOST"),
    _c("port", "--port", "count", "TCP port of the server (0: a free port, printed at start)", "", "", metavar="P"),
    _c("open", "--open", "flag", "open the page in the default browser", ""),
    _c("cache", "--cache", "path", "the explorer's cache folder: the chart kept on disk and the files a request may "
       "write; nothing else is read or written on a request's behalf", "", "", metavar="DIR"),
    _c("request_seconds", "--request-seconds", "float", "default budget of one interactive API request (a "
       "request's max_seconds overrides it)", "s", "", metavar="S"),
    _c("long_seconds", "--long-seconds", "float", "default budget of the API's chart (computed once, then kept on "
       "disk)", "s", "", metavar="S"),
    _c("max_request_seconds", "--max-request-seconds", "float", "the largest max_seconds one API request may ask "
       "for", "s", "", metavar="S"),
    # scenes
    _c("file", "file", "text", "scene file (TOML; docs/scenes.md)", ""),
    _c("plan", "--plan", "flag", "print the plan of computations and exit", ""),
    _c("show_scene", "--show-scene", "flag", "print the embedded scene (TOML) and exit", ""),
)

CONCEPTS: dict[str, Concept] = {c.key: c for c in _TABLE}
"""Concept name -> :class:`Concept`: the one table."""

_BY_OPTION = {c.option: c for c in _TABLE}


def concept_of(option: str) -> Concept:
    """The concept an option names (``--gamma`` -> CONCEPTS["gamma"]); KeyError if none."""
    return _BY_OPTION[option]


def option_of(key: str) -> str:
    """The option of a concept (``"max_seconds"`` -> ``"--max-seconds"``)."""
    return CONCEPTS[key].option


# --- value types -----------------------------------------------------------------------------

def count(text: str) -> int:
    """argparse type of a count (impacts, periods, workers): an integer, also written as an
    integral float (``1e6``); anything else is refused by argparse, naming the option."""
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


def _format_type(formats, what: str, text: str) -> str:
    from dynsys._validate import ParameterError, check_file_format

    try:
        return check_file_format("", text, formats, what)
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(f"{text!r} {exc.reason}") from None


def figure_file(text: str) -> str:
    """argparse type of ``--figure FILE``: an image file matplotlib can write, judged by its
    extension while the command line is parsed (before any computation;
    :func:`dynsys._validate.check_file_format`)."""
    return _format_type(figure_formats(), "the figure", text)


def record_file(text: str) -> str:
    """argparse type of ``--out FILE`` where a command writes its record: a ``.json`` file."""
    return _format_type(RECORD_FORMATS, "the record", text)


_HELD: list = []
"""Notes held back while the command line runs (:func:`held_notes`); empty: print at once."""


def _note(prog: str, text: str) -> None:
    line = f"{prog}: note: {text}"
    if _HELD:
        _HELD[-1].append(line)
    else:
        print(line, file=sys.stderr)


class held_notes:
    """Hold the old-name notes of one command line; :meth:`flush` prints them (the CLI does when the
    command did not refuse its input: a refusal is one line, ``dynsys CMD: error: ...``, alone)."""

    def __enter__(self):
        self.lines: list[str] = []
        _HELD.append(self.lines)
        return self

    def flush(self) -> None:
        for line in self.lines:
            print(line, file=sys.stderr)
        self.lines.clear()

    def __exit__(self, *exc):
        _HELD.remove(self.lines)
        return False


class _Choice:
    """argparse type of a choice with old values: the old value's current name, with a note."""

    def __init__(self, key: str, prog: str):
        self.key, self.prog = key, prog
        self.__name__ = key  # argparse names the type in its messages

    def __call__(self, text: str) -> str:
        new = OLD_VALUES.get(self.key, {}).get(text)
        if new is None:
            return text
        _note(self.prog, f"{option_of(self.key)} {text} is the old name of {option_of(self.key)} {new}; "
                         f"{NEXT_RELEASE}")
        return new


_TYPES = {"float": float, "count": count, "text": str, "range": float, "path": str, "figure": figure_file,
          "starts": count}
_NARGS = {"range": 2, "starts": "+"}


# --- building parsers ----------------------------------------------------------------------------

_UNSET = object()


def _default_text(value) -> str:
    if isinstance(value, (tuple, list)):
        return " ".join(_default_text(v) for v in value)
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def add(parser, key: str, *, default=_UNSET, required: bool = False, note: str = "", default_text: str = "",
        job: str = "ball", type=None):
    """Add the option of concept ``key`` to an ``argparse`` parser; returns the action.

    The help is the concept's meaning and units, then the command's ``note``, then its
    default (``default_text`` when the value alone does not say it).  ``job`` chooses the
    engine list (:data:`ENGINES`); ``type`` replaces the value's converter where a command
    checks more while parsing (``--out`` as a record file) and must keep the concept's type
    name (the vocabulary test checks it).
    """
    c = CONCEPTS[key]
    kw: dict = {}
    if c.type == "flag":
        kw["action"] = "store_true"
    else:
        kw["type"] = type or (_Choice(key, parser.prog) if c.type == "choice" else _TYPES[c.type])
        if c.type in _NARGS:
            kw["nargs"] = _NARGS[c.type]
        if c.metavar is not None:
            kw["metavar"] = c.metavar
        if c.type == "choice":
            kw["choices"] = ENGINES[job] if key == "engine" else c.choices
    if default is not _UNSET:
        kw["default"] = default
    if required:
        kw["required"] = True
    text = c.meaning + (f", {c.units}" if c.units and c.type not in ("flag",) else "")
    if note:
        text += f"; {note}"
    shown = default_text or ("" if default is _UNSET or default is None or c.type == "flag"
                             else _default_text(default))
    if shown:
        text += f" (default {shown})"
    text = text.replace("%", "%%")  # argparse formats help with %
    if c.positional:
        action = parser.add_argument(c.key, help=text, **kw)
    else:
        action = parser.add_argument(c.option, dest=c.key, help=text, **kw)
    action.concept = c.key
    action.job = job
    return action


class _OldName(argparse.Action):
    """An old option name: stores into the new option's destination, with a one-line note."""

    def __init__(self, option_strings, dest, new: str = "", **kw):
        self.new = new
        super().__init__(option_strings, dest, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        _note(parser.prog, f"{option_string} is the old name of {self.new}; {NEXT_RELEASE}")
        setattr(namespace, self.dest, True if self.nargs == 0 else values)


def add_old_names(parser) -> list:
    """Register the old names of the concepts ``parser`` has (hidden from ``--help``), each
    only where the parser does not use the name itself; returns the actions added."""
    taken = set(parser._option_string_actions)
    added = []
    for action in list(parser._actions):
        key = getattr(action, "concept", None)
        if key is None:
            continue
        for old in CONCEPTS[key].old:
            if old in taken:
                continue
            alias = parser.add_argument(old, dest=action.dest, action=_OldName, new=action.option_strings[0],
                                        nargs=0 if action.nargs == 0 else action.nargs, type=action.type,
                                        choices=action.choices, help=argparse.SUPPRESS)
            alias.old_name_of = key
            taken.add(old)
            added.append(alias)
    return added


def argv_from_params(params: dict) -> list[str]:
    """A command line from named values, the explorer's query parameters: ``{"gamma": "4",
    "json": True, "gamma-range": ["1", "2"]}`` -> ``["--gamma", "4", "--json", "--gamma-range",
    "1", "2"]``.  Names are options without their dashes (``gamma_range`` is accepted too); a
    flag is given by a true value, a value None is left out (the option's default); an unknown name is a ``ParameterError``."""
    from dynsys._validate import ParameterError

    argv: list[str] = []
    for name, value in params.items():
        key = name.replace("-", "_")
        c = CONCEPTS.get(key)
        if c is None:
            raise ParameterError(name, value, "is no option of dynsys (docs/cli.md)")
        if c.type == "flag":
            if value in (True, "1", "true", "on", "yes", ""):
                argv.append(c.option)
            continue
        if value is None:
            continue
        values = [value] if isinstance(value, (str, int, float)) else list(value)
        if c.positional:
            argv.extend(str(v) for v in values)
        else:
            argv.append(c.option)
            argv.extend(str(v) for v in values)
    return argv
