"""What every output kind of a scene is built from: option keys, the registry's two record types
(:class:`OutputKind`, :class:`Node`) and the context a computation runs in (:class:`_Ctx`).

An output kind (``[outputs.<kind>]``) is one module of this package: its options, the files it
writes, the effects it honours, how it plans its computations, how it writes its files and what
its section of ``report.html`` shows, side by side, registered in one table
(:mod:`dynsys.explore.scenes.registry`).  Its computations are :class:`Node` records: the
function, its words for the report and ``--plan``, its engine, its cost estimate (memory and
run length, checked before a run) and its Γ limits.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import math
import os
from typing import Any, Callable

from dynsys._validate import ParameterError  # noqa: F401  (the kind modules raise it)

# -----------------------------------------------------------------------------
# option keys
# -----------------------------------------------------------------------------

_NUM = (int, float)


@dataclasses.dataclass(frozen=True)
class _Key:
    types: tuple
    default: Any
    check: Callable[[Any], str | None] | None = None  # returns a reason if invalid
    doc: str = ""


def _gt(x0):
    return lambda v: None if v > x0 else f"must be > {x0}"


def _ge(x0):
    return lambda v: None if v >= x0 else f"must be >= {x0}"


def _in(*choices):
    return lambda v: None if v in choices else f"must be one of {list(choices)}"


def _unit_interval(v):
    return None if 0.0 <= v < 1.0 else "must lie in [0, 1)"


def _gammas(v):
    if not v:
        return "must hold at least one Γ"
    for x in v:
        if isinstance(x, bool) or not isinstance(x, _NUM) or not math.isfinite(x) or not x > 1.0:
            return f"every Γ must be a number > 1 (got {x!r})"
    return None


def _positive_ints(what):
    """Validator of a non-empty list of integers >= 1 (bands, numbers of grains)."""
    def check(v):
        if not v:
            return f"must hold at least one {what}"
        for x in v:
            if isinstance(x, bool) or not isinstance(x, int) or x < 1:
                return f"every {what} must be an integer >= 1 (got {x!r})"
        return None

    return check


_bands = _positive_ints("band")


_grain_counts = _positive_ints("N")


def _restitutions_closed(v):
    for x in v:
        if isinstance(x, bool) or not isinstance(x, _NUM) or not 0.0 <= x <= 1.0:
            return f"every e must be a number in [0, 1] (got {x!r})"
    return None


def _cases(v):
    allowed = ("I", "II", "III", "IV")
    if not v:
        return "must hold at least one case"
    for x in v:
        if x not in allowed:
            return f"every case must be one of {list(allowed)} (got {x!r})"
    return None


def _pair(lo_min=None):
    def check(v):
        if len(v) != 2 or any(isinstance(x, bool) or not isinstance(x, _NUM) or not math.isfinite(x) for x in v):
            return "must be a pair [lo, hi] of finite numbers"
        if not v[0] < v[1]:
            return "must have lo < hi"
        if lo_min is not None and v[0] < lo_min:
            return f"must have lo >= {lo_min:g}"
        return None

    return check


def _pixels(v):
    if isinstance(v, bool):
        return "must be an integer >= 1 or a pair [n_phase, n_velocity]"
    if isinstance(v, int):
        return None if v >= 1 else "must be >= 1"
    if len(v) != 2 or any(isinstance(x, bool) or not isinstance(x, int) or x < 1 for x in v):
        return "must be an integer >= 1 or a pair [n_phase, n_velocity] of integers >= 1"
    return None


def _restitutions(v):
    if not v:
        return "must hold at least one restitution"
    for x in v:
        if isinstance(x, bool) or not isinstance(x, _NUM) or not (0.0 < x < 1.0):
            return f"every restitution must be a number in (0, 1) (got {x!r})"
    return None


_BOTH = frozenset({"restitution", "drag"})


_FIGURE = (".png", ".svg", ".pdf")


# -----------------------------------------------------------------------------
# the registry's records
# -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, kw_only=True)
class OutputKind:
    """One ``[outputs.<name>]`` kind: everything about it in one place.

    Attributes
    ----------
    name : str
    options : dict
        Its keys: name -> :class:`_Key` (type, default, check, words).
    suffixes : tuple of str
        File suffixes its ``file`` may have (checked before any compute).
    title : str
        Heading of its section of ``report.html``.
    plan : callable
        ``plan(plan, scene, opts, E) -> (key, deps)``: adds its computations (``E``: the
        effects suffix of node keys) and returns what its output node gets as ``key`` and the
        nodes it depends on.
    write : callable
        ``write(ctx, deps, *, key, opts)``: the output node (writes its files).
    derived : tuple of str
        Companion files beside ``file``: same stem, these suffixes.
    effects : frozenset
        Effects (:attr:`dynsys.Effects.selected`) it computes with.
    refused : str
        Why it cannot honour the others (the refusal's words).
    check : callable, optional
        ``check(ck, kind, opts, raw, info)``: cross-key checks while the scene is parsed
        (``info``: ``gamma`` dict, ``value`` (the single Γ or None), ``effects``, ``run``).
    check_run : callable, optional
        The same, after every output's effects were checked (checks against ``[run]``).
    report : callable, optional
        ``report(plan, rep, opts, res, results) -> list of tables`` (``res``: the result of its
        own computation, see :func:`dynsys.explore.scenes.sections.report_data`).
    draws : bool, optional
        Whether writing it draws a figure (it then needs :data:`FIGURE_RESERVE_S` of the budget
        left to start); default: a figure suffix among ``suffixes``.
    """

    name: str
    options: dict
    suffixes: tuple
    title: str
    plan: Callable
    write: Callable
    derived: tuple = ()
    effects: frozenset = frozenset()
    refused: str = ""
    check: Callable | None = None
    check_run: Callable | None = None
    report: Callable | None = None
    draws: bool | None = None

    @property
    def figure(self) -> bool:
        return bool(set(self.suffixes) & set(_FIGURE)) if self.draws is None else self.draws


@dataclasses.dataclass(frozen=True, kw_only=True)
class Node:
    """A kind of computation of a plan (the first element of its node key).

    Attributes
    ----------
    fn : callable
        ``fn(ctx, deps, **kw)``, its result kept for the outputs.
    engine : str
        The engine ``--plan`` shows (``lanes``, ``kernel``, ``heyoka``, ``heyoka+kernel``, ``—``).
    words, needed_by : str
        What it computes and which requested output makes it run (the report; "" for none).
    scene_effects : bool
        It runs with the scene's ``[effects]`` (the report says them beside the engine).
    analysis : bool
        Its engine is the analysis engine built from the effects (the kernel; heyoka with drag).
    cost : callable, optional
        ``cost(plan, node, kw, nw, gmax) -> dict | None``: argument, value, engine, impacts,
        bytes, what (:meth:`dynsys.explore.scenes.Plan.check_limits`).
    limits : callable, optional
        ``limits(plan, node, kw, gmax)``: refuses a Γ its engine cannot serve.
    engine_of : callable, optional
        ``engine_of(result) -> (engine, accuracy)`` for the report (default "—").
    """

    fn: Callable
    engine: str = "—"
    words: str = ""
    needed_by: str = ""
    scene_effects: bool = False
    analysis: bool = False
    cost: Callable | None = None
    limits: Callable | None = None
    engine_of: Callable | None = None


# -----------------------------------------------------------------------------
# the context of a run, and what computations share
# -----------------------------------------------------------------------------

class _Ctx:
    """What node functions get: the scene, run options, the budget and a counter of work done."""

    def __init__(self, scene, out_dir: str, executor, workers, progress, budget=None):
        from dynsys._budget import as_budget

        self.budget = as_budget(budget)
        self.scene = scene
        self.out_dir = out_dir
        self.executor = executor
        self.workers = workers
        self.progress = progress
        self.work = collections.Counter()
        self.files: list[tuple[str, str]] = []
        self.notes: list[str] = []

        self.replaced: list[str] = []
        self.failures: list[str] = []
        self.resume = False

    def path(self, name: str) -> str:
        return os.path.join(self.out_dir, name)

    def wrote(self, path: str, what: str):
        self.files.append((path, what))

    def save(self, name: str, what: str, writer: Callable[[str], Any]) -> str | None:
        """Write ``name`` atomically: ``writer(tmp_path)`` writes the whole file, which is then renamed.

        Returns the final path, or None if the writer wrote nothing (e.g. an
        empty figure).  A file that existed before is listed in ``replaced``.
        """
        from dynsys._io import atomic_path

        final = self.path(name)
        existed = os.path.exists(final)
        with atomic_path(final, missing_ok=True) as tmp:
            writer(tmp)
            made = os.path.exists(tmp)
        if not made:
            return None
        if existed:
            self.replaced.append(final)
        self.wrote(final, what)
        return final

    def save_figure(self, name: str, what: str, draw: Callable[[], Any]) -> str | None:
        """Write the figure ``draw()`` returns (a Figure or an Axes; None: nothing to draw) as
        ``name``, atomically, with :func:`dynsys.explore.plot.save_figure` (the one writer)."""
        from dynsys.explore.plot import save_figure

        drawn = draw()
        if drawn is None:
            return None
        return self.save(name, what, lambda tmp: save_figure(drawn, tmp, close=True))

    def save_text(self, name: str, what: str, text: str) -> str:
        def w(tmp):
            with open(tmp, "w", encoding="utf-8") as f:
                f.write(text)

        return self.save(name, what, w)


def _eff(ctx):
    """The scene's effects as the layers below take them: None for the paper's model (their default)."""
    return None if ctx.scene.effects.is_paper else ctx.scene.effects


def _eff_suffix(effects) -> tuple:
    """What a node key adds for the scene's effects: nothing for the paper's model (the default
    scene's nodes and chunk stores keep their names), else :func:`_effects_key`."""
    return () if effects.is_paper else (_effects_key(effects),)


def _only(deps):
    """The one input of a computation that has one."""
    (v,) = deps.values()
    return v


def _workers(ctx):
    return ctx.workers or (ctx.scene.run["workers"] or None)


def _chunks(items, n):
    return [items[i : i + n] for i in range(0, len(items), n)]


CHUNKS_DIR = ".dynsys-chunks"
"""Folder (inside the output folder) of the chunk stores of a scene's sweeps while they run."""


def _effects_key(effects) -> str:
    """A flat, file-name-safe text of the effects for node keys and chunk-store folders
    (``"paper"``, ``"r0.5"``, ``"r0.5_drag-linear-0.777"``): two scenes with different
    effects never share a node or a store."""
    if effects.is_paper:
        return "paper"
    parts = [f"r{effects.restitution:.17g}"] if effects.restitution > 0.0 else []
    if effects.drag is not None:
        parts.append(f"drag-{effects.drag.law}-{effects.drag.coefficient:.17g}")
    return "_".join(parts)


def _store_path(ctx, node) -> str:
    return os.path.join(ctx.out_dir, CHUNKS_DIR, "-".join(str(x) for x in node))


def _drop_store(ctx, node) -> None:
    """Remove a sweep's chunk store once its result is saved (the .npz then holds it all)."""
    import shutil

    if node[0] not in ("sweep", "basins"):
        return
    path = _store_path(ctx, node)
    shutil.rmtree(path, ignore_errors=True)
    with contextlib.suppress(OSError):
        os.rmdir(os.path.dirname(path))  # only if empty


def _warm_analysis():
    """The workers of orbit scans, energies and cascades inherit the compiled analysis step."""
    from dynsys.step.compiled import warm_for_workers

    warm_for_workers()


def _task_budget(ctx):
    """The budget handed to worker tasks (None when unlimited: nothing to poll)."""
    return ctx.budget if ctx.budget.limited else None


def _ncores():
    from dynsys.explore.sweeps import available_workers

    return available_workers()


def _timed_run(ctx, gamma, *, engine, **kw):
    """``simulate`` with the scene's budget; a run the budget ended stops the scene
    (:class:`dynsys._budget.OutOfTime`, the run's impacts are not written)."""
    from dynsys._budget import OutOfTime
    from dynsys.engines.engine import simulate

    res = simulate(gamma, engine=engine.split("+")[0], max_seconds=ctx.budget, effects=_eff(ctx), **kw)
    if res.bound_reached == "seconds":
        raise OutOfTime(ctx.budget, [f"run at Γ = {gamma!r}: {res.message}"])
    return res


def _isolated(ctx, fn, *args, desc=""):
    """``fn(*args)`` here, or, with a limited budget, in one worker process that the
    deadline can stop (``fn`` must be a module-level function): for computations that
    do not poll the budget themselves (compiled lanes, dynsys.orbits' searches)."""
    if not ctx.budget.limited:
        return fn(*args)
    from dynsys.explore.sweeps import map_tasks

    return map_tasks(fn, [args], executor=ctx.executor, workers=1, progress=False, desc=desc or fn.__name__,
                     warm=_warm_analysis,
                     max_seconds=ctx.budget)[0]


def _effects_text(effects) -> str:
    """The effects in words: ``r = 0.5, linear drag 0.777`` (``the paper's model`` for none)."""
    if effects is None or effects.is_paper:
        return "the paper's model: r = 0, no drag"
    parts = [f"r = {effects.restitution:g}"]
    if effects.drag is not None:
        parts.append(f"{effects.drag.law} drag {effects.drag.coefficient:g}")
    return ", ".join(parts)


def _preset_of(engine: str) -> str:
    """Name of the accuracy preset the scene's runs used (scenes pass no engine options)."""
    from dynsys.engines.accuracy import PRESETS
    from dynsys.engines.heyoka import DEFAULT_TOL

    for name, p in PRESETS.items():
        if p.engine == engine and (p.options is None or p.options.tol == DEFAULT_TOL):
            tol = f", tol = {p.options.tol:.3g}" if p.options is not None else ""
            return f"preset “{name}” ({engine}{tol})"
    return f"{engine}, custom options"
