"""Scenes: a TOML file says what to compute; a planner runs only that.

A scene declares the system (drive and grains), the Γ range and what the user
wants to see (``[outputs.<kind>]`` tables).  :func:`load_scene` parses and
validates it (every error is a :class:`~dynsys.ParameterError` naming the key
and, where it can be found, the line and column in the file);
:func:`build_plan` turns the requested outputs into a ``networkx`` DAG of
computations, and :meth:`Plan.run` executes the nodes in topological order.
Only nodes that some requested output depends on are in the graph, so a scene
that asks for a bifurcation diagram runs one lane sweep and nothing else: no
dense trajectories, no periodic-orbit solves (no multipliers), no thermal
cycles.  Each run counts what it executed (:attr:`SceneReport.counts`).

Format (every key optional except where noted; ``docs/scenes.md`` has the
reference and examples)::

    title = "..."
    [system]      frequency_hz, g, e, lambda_m, m_kg, energy_model, haff_gamma
    [gamma]       value = 4.2   or   min, max, resolution   (or both: value inside the range)
    [run]         impacts, transient, method ("lanes"|"engine"), chunk_size, workers
    [effects]     restitution (r in [0, 1)), drag = {law, coefficient}   (docs/restitution.md; every
                  output computes with them or is refused in one line: _EFFECTS_SUPPORTED)
    [outputs.bifurcation]    quantity, units, points, resolution, file  (Fig. 1)
    [outputs.trajectories]   cases, cycles, samples_per_cycle, scan_resolution, gammas, file  (Fig. 2)
    [outputs.classification] resolution, file                       (Case I-IV table)
    [outputs.energy]         resolution, energy_model, file         (Fig. 3: P and E₀)
    [outputs.stability]      resolution, file                       (multipliers vs Γ)
    [outputs.return_map]     gammas, impacts, transient, file
    [outputs.impacts]        gammas, impacts, transient, file       (impact records)
    [outputs.cascade]        bands, file                            (bifurcation cascade table)
    [outputs.family_graph]   bands, file                            (orbit-family graph)
    [outputs.restitution_gamma]    resolution, transient, keep, file  (attractor over Γ at [effects].restitution)
    [outputs.restitution_r]        gamma, r_min, r_max, resolution, transient, keep, file  (over r at fixed Γ)
    [outputs.restitution_collapse] restitutions, file                 (cascade flips against r)
    [outputs.layer]          resolution, n_grains, e, cycles, transient_cycles, seeds, restitution,
                             contact_time_s, spread_m_s, file    (the layer itself: dynsys.layer, P and E₀ vs Γ)
    [outputs.attractors]     gammas, resolution, steps, follow, file  (census of coexisting attractors)
    [outputs.basins]         gamma, phase, velocity, resolution, steps, file  (basin image)
    [outputs.branches]       gamma, range, starts, signature, y, file  (census at Γ, each orbit continued in Γ)
    [outputs.chart]          restitution, max_period, boundary_points, seed_restitution, file
                             (the (Γ, r) chart; it spans r: [effects] restitution does not enter it)

Units: Γ dimensionless, f in Hz, g in m/s², λ in m, m in kg; figures carry
their units on the axes.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import json
import math
import os
import re
import time as _time
import tomllib
from importlib import resources
from typing import Any, Callable, Mapping

import networkx as nx
import numpy as np

from dynsys._validate import ParameterError
from dynsys.config.effects import Drag, Effects
from dynsys.config.params import PAPER_FREQUENCY_HZ, PAPER_GRAINS, STANDARD_GRAVITY, Drive, Grains
from dynsys.explore.chart import CHART_BOUNDARY_POINTS, CHART_MAX_PERIOD, CHART_SEED_RESTITUTION
from dynsys.model.records import Status

__all__ = [
    "OUTPUT_KINDS",
    "DEFAULT_SCENE",
    "Scene",
    "Plan",
    "SceneReport",
    "load_scene",
    "parse_scene",
    "default_scene_text",
    "build_plan",
    "run_scene",
]

DEFAULT_SCENE = "paper.toml"
"""Name of the embedded default scene (``dynsys/data/paper.toml``): Figs. 1-3 and the Case table."""

TRAJECTORY_TRANSIENT: int = 2000
"""Impacts discarded before the dense trajectories of Fig. 2 (the orbit found by
:func:`dynsys.orbits.returnmap.find_orbit` after its own 3000-impact transient is reached
well within this from rest at phase 0, except within ~1e-3 of a bifurcation,
which the mid-interval choice of Γ avoids)."""

# -----------------------------------------------------------------------------
# schema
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


_TOP = {"title": _Key((str,), "dynsys scene")}

_SYSTEM = {
    "frequency_hz": _Key(_NUM, PAPER_FREQUENCY_HZ, _gt(0), "driving frequency f, Hz"),
    "g": _Key(_NUM, STANDARD_GRAVITY, _gt(0), "gravitational acceleration, m/s²"),
    "e": _Key(_NUM, PAPER_GRAINS.e, _unit_interval, "restitution coefficient of the grains"),
    "lambda_m": _Key(_NUM, PAPER_GRAINS.lam, _gt(0), "mean grain separation λ, m"),
    "m_kg": _Key(_NUM, PAPER_GRAINS.m, _gt(0), "grain mass, kg"),
    "energy_model": _Key((str,), "dissipated", _in("dissipated", "paper-eq6"), "energy per collision"),
    "haff_gamma": _Key(_NUM, 1.0, _gt(0), "γ of the Haff cooling law Eq. (7)"),
}

_GAMMA = {
    "value": _Key(_NUM, None, _gt(1), "a single Γ"),
    "min": _Key(_NUM, None, _gt(1), "lowest Γ of the range"),
    "max": _Key(_NUM, None, _gt(1), "highest Γ of the range"),
    "resolution": _Key((int,), 400, _ge(1), "Γ values in the range"),
}

_RUN = {
    "impacts": _Key((int,), 200, _ge(1), "impacts recorded per Γ in the sweep"),
    "transient": _Key((int,), 1000, _ge(0), "impacts discarded per Γ first"),
    "method": _Key((str,), "lanes", _in("lanes", "engine"), "sweep method"),
    "chunk_size": _Key((int,), 256, _ge(1), "Γ values per task"),
    "workers": _Key((int,), 0, _ge(0), "processes (0: all cores)"),
}

_EFFECTS = {
    "restitution": _Key(_NUM, 0.0, _unit_interval, "ball-plate restitution r (0: the paper)"),
    "drag": _Key((dict,), None, None, "air drag {law = 'linear'|'quadratic', coefficient = ...} (none: vacuum)"),
}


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


_OUTPUTS: dict[str, dict[str, _Key]] = {
    "bifurcation": {
        "quantity": _Key((str,), "rebound_velocity",
                         _in("rebound_velocity", "phase", "impact_phase", "impact_velocity", "relative_velocity"),
                         "per-impact quantity (dynsys.explore.sweeps.QUANTITIES; impact_phase: the other name of phase)"),
        "units": _Key((str,), "cm/s", _in("cm/s", "m/s", "g/omega")),
        "points": _Key((int,), 0, _ge(0), "last impacts plotted per Γ (0: all recorded)"),
        "resolution": _Key((int,), 0, _ge(0), "Γ values of the sweep (0: [gamma].resolution)"),
        "file": _Key((str,), "fig1_bifurcation.png"),
    },
    "trajectories": {
        "cases": _Key((list,), ["I", "II", "III", "IV"], _cases),
        "cycles": _Key((int,), 4, _ge(1), "plate cycles shown"),
        "samples_per_cycle": _Key((int,), 200, _ge(8)),
        "scan_resolution": _Key((int,), 0, _ge(0), "Γ scan for the classifier (0: [gamma].resolution)"),
        "gammas": _Key((list,), [], None, "draw these Γ instead of one per case (each classified)"),
        "file": _Key((str,), "fig2_trajectories.png"),
    },
    "classification": {
        "resolution": _Key((int,), 0, _ge(0), "Γ values classified (0: [gamma].resolution)"),
        "file": _Key((str,), "cases.md"),
    },
    "energy": {
        "resolution": _Key((int,), 0, _ge(0)),
        "energy_model": _Key((str,), "", _in("", "dissipated", "paper-eq6"), "('' : [system].energy_model)"),
        "file": _Key((str,), "fig3_energy.png"),
    },
    "stability": {
        "resolution": _Key((int,), 0, _ge(0)),
        "file": _Key((str,), "stability.png"),
    },
    "return_map": {
        "gammas": _Key((list,), [], None),
        "impacts": _Key((int,), 400, _ge(2)),
        "transient": _Key((int,), 200, _ge(0)),
        "file": _Key((str,), "return_map.png"),
    },
    "impacts": {
        "gammas": _Key((list,), [], None),
        "impacts": _Key((int,), 20, _ge(1)),
        "transient": _Key((int,), 0, _ge(0)),
        "file": _Key((str,), "impacts.json"),
    },
    "cascade": {
        "bands": _Key((list,), [1, 2], _bands),
        "file": _Key((str,), "cascade.md"),
    },
    "family_graph": {
        "bands": _Key((list,), [1, 2], _bands),
        "file": _Key((str,), "family_graph.png"),
    },
    "restitution_gamma": {
        "resolution": _Key((int,), 0, _ge(0), "Γ values (0: [gamma].resolution)"),
        "transient": _Key((int,), 300, _ge(0), "map steps dropped per Γ"),
        "keep": _Key((int,), 120, _ge(1), "map steps plotted per Γ"),
        "file": _Key((str,), "restitution_gamma.png"),
    },
    "restitution_r": {
        "gamma": _Key(_NUM, 1.6, _gt(1), "Γ of the diagram"),
        "r_min": _Key(_NUM, 0.2, _unit_interval),
        "r_max": _Key(_NUM, 0.9, _unit_interval),
        "resolution": _Key((int,), 300, _ge(2), "r values"),
        "transient": _Key((int,), 200, _ge(0)),
        "keep": _Key((int,), 80, _ge(1)),
        "file": _Key((str,), "restitution_r.png"),
    },
    "restitution_collapse": {
        "restitutions": _Key((list,), [0.5, 0.2, 0.1, 0.05, 0.02, 0.01, 0.001, 1e-4, 1e-6], _restitutions),
        "file": _Key((str,), "restitution_collapse.png"),
    },
    "layer": {
        "resolution": _Key((int,), 0, _ge(0), "Γ values (0: [gamma].resolution)"),
        "n_grains": _Key((list,), [10, 100], _grain_counts, "numbers of grains N"),
        "e": _Key((list,), [], _restitutions_closed, "inter-grain restitutions (empty: [system].e)"),
        "cycles": _Key((int,), 100, _ge(1), "plate cycles recorded per run"),
        "transient_cycles": _Key((int,), 50, _ge(0), "plate cycles run before recording"),
        "seeds": _Key((int,), 1, _ge(1), "runs per (Γ, N, e) with different random start velocities"),
        "restitution": _Key(_NUM, 0.0, lambda v: None if 0.0 <= v <= 1.0 else "must lie in [0, 1]",
                            "grain-plate restitution r"),
        "contact_time_s": _Key(_NUM, 1e-5, _ge(0), "TC contact duration t_c, s (0: no TC model)"),
        "spread_m_s": _Key(_NUM, 0.0, _ge(0), "random start velocities about the plate's, m/s"),
        "file": _Key((str,), "layer.png"),
    },
    "attractors": {
        "gammas": _Key((list,), [], None, "Γ of the censuses (default [gamma].value)"),
        "resolution": _Key((int,), 64, _ge(1), "starts per axis (take-off phase × velocity)"),
        "steps": _Key((int,), 500, _ge(1), "bound on the map steps per start"),
        "follow": _Key((bool,), False, None, "also follow every attractor up and down over the [gamma] range"),
        "file": _Key((str,), "attractors.md"),
    },
    "basins": {
        "gamma": _Key(_NUM, 0.0, lambda v: None if v == 0.0 or v > 1.0 else "must be > 1 (0: [gamma].value)",
                      "Γ of the image (0: [gamma].value)"),
        "phase": _Key((list,), [0.0, 2.0 * math.pi], _pair(), "take-off phases [lo, hi], rad"),
        "velocity": _Key((list,), [0.0, 2.0 * math.pi], _pair(0.0), "take-off relative velocities [lo, hi], g/ω"),
        "resolution": _Key((int, list), 256, _pixels, "pixels: n, or [n_phase, n_velocity]"),
        "steps": _Key((int,), 300, _ge(1), "bound on the map steps per pixel"),
        "file": _Key((str,), "basins.png"),
    },
    "branches": {
        "gamma": _Key(_NUM, 0.0, lambda v: None if v == 0.0 or v > 1.0 else "must be > 1 (0: [gamma].value)",
                      "Γ where the orbits are found by a census (0: [gamma].value)"),
        "range": _Key((list,), [], lambda v: None if not v else _pair()(v),
                      "Γ range [lo, hi] the branches stay in (empty: [gamma] min, max)"),
        "starts": _Key((int,), 16, _ge(2), "census grid per axis (starts × starts; never one start)"),
        "signature": _Key((str,), "", None, "continue only the orbits of this signature, e.g. '1T:I' ('': all)"),
        "y": _Key((str,), "velocity", _in("velocity", "phase"), "branch diagram's ordinate: w⁻ or the impact phase"),
        "file": _Key((str,), "branches.png"),
    },
    "chart": {
        "restitution": _Key((list,), [0.01, 0.95],
                            lambda v: _pair()(v) or (None if 0.0 < v[0] and v[1] < 1.0 else "must lie in (0, 1)"),
                            "r range [lo, hi] of the chart (it spans r: [effects] restitution is not used)"),
        "max_period": _Key((int,), CHART_MAX_PERIOD,
                           lambda v: None if v >= 1 and not v & (v - 1) else "must be a power of 2 (1, 2, 4, ...)",
                           "flip loci of the orbits of periods 1, 2, 4, ... up to this"),
        "boundary_points": _Key((int,), CHART_BOUNDARY_POINTS, _ge(1),
                                "r values where the chattering and grazing boundaries are located"),
        "seed_restitution": _Key(_NUM, CHART_SEED_RESTITUTION, lambda v: None if 0.0 < v < 1.0 else "must lie in (0, 1)",
                                 "r of the cascade whose folds and flips start the loci (inside the range)"),
        "file": _Key((str,), "chart.png"),
    },
}

OUTPUT_KINDS: tuple[str, ...] = tuple(_OUTPUTS)
"""Names of the ``[outputs.<kind>]`` tables a scene may request."""

_BOTH = frozenset({"restitution", "drag"})
_EFFECTS_SUPPORTED: dict[str, frozenset] = {
    # the paper's outputs, computed with the scene's effects by the layers below (issue 16):
    # sweeps (restitution on the lanes; drag with [run] method = "engine", on heyoka), orbit
    # searches, energy, engine runs, cascades
    "trajectories": frozenset({"drag"}),  # heyoka's dense output serves no r > 0
    "bifurcation": _BOTH, "classification": _BOTH, "energy": _BOTH, "stability": _BOTH,
    "impacts": _BOTH, "cascade": _BOTH, "family_graph": _BOTH,
    "return_map": frozenset({"restitution"}),  # the compiled lanes: closed-form flights, no drag
    "restitution_gamma": frozenset({"restitution"}),
    "restitution_r": frozenset({"restitution"}),
    "restitution_collapse": frozenset({"restitution"}),
    "attractors": frozenset({"restitution"}),
    "basins": frozenset({"restitution"}),
    "branches": frozenset({"restitution"}),
    "chart": frozenset({"restitution"}),  # allowed, not used: the chart spans r (its own range)
}
"""Effects (:attr:`dynsys.Effects.selected`) each output kind computes with; a kind is refused
(in one line naming it) when ``[effects]`` selects an effect outside its set."""

_EFFECTS_REFUSED: dict[str, str] = {
    "return_map": "runs on the compiled lanes (closed-form flights, no drag)",
    "trajectories": "draws heyoka's dense output, which has no restitution r > 0 (its chatter is a Zeno sequence)",
    "layer": "simulates the grains' column with its own restitution key (no [effects])",
    "restitution_gamma": "follows the closed-form restitution map (no drag)",
    "restitution_r": "follows the closed-form restitution map (no drag)",
    "restitution_collapse": "computes cascades of the closed-form restitution map (no drag)",
    "attractors": "runs censuses on the compiled closed-form step (no drag)",
    "basins": "runs on the compiled closed-form step (no drag)",
    "branches": "continues orbits of the compiled closed-form step (no drag)",
    "chart": "spans r on the compiled closed-form step (no drag)",
}
"""Why a kind cannot honour an effect outside :data:`_EFFECTS_SUPPORTED` (the refusal's words)."""

_FIGURE = (".png", ".svg", ".pdf")
_SUFFIXES: dict[str, tuple[str, ...]] = {
    "bifurcation": _FIGURE, "trajectories": _FIGURE, "energy": _FIGURE, "stability": _FIGURE,
    "return_map": _FIGURE, "family_graph": _FIGURE,
    "classification": (".md",), "cascade": (".md",), "impacts": (".json",),
    "restitution_gamma": _FIGURE, "restitution_r": _FIGURE, "restitution_collapse": _FIGURE, "layer": _FIGURE,
    "attractors": (".md",), "basins": _FIGURE, "branches": _FIGURE, "chart": _FIGURE,
}
"""File suffixes each output kind can write (checked at validation, before any compute)."""

_DERIVED: dict[str, tuple[str, ...]] = {
    "bifurcation": (".npz",), "classification": (".json",), "energy": (".csv",),
    "cascade": (".png",), "family_graph": (".graphml", ".json"),
    "restitution_gamma": ("_cascade.json",), "restitution_collapse": (".json",), "layer": (".csv",),
    "attractors": (".json", ".png", "_follow.png"), "basins": (".json", ".npz"),
    "branches": (".json",), "chart": (".json",),
}
"""Files written beside an output's ``file``: same stem, these suffixes."""

from dynsys.explore.report import REPORT_FILE as REPORT_NAME  # noqa: E402  (one name for the report file)
"""The scene report written beside the outputs (dynsys.explore.report)."""

_RESERVED_NAMES = frozenset({REPORT_NAME})


def output_files(kind: str, file: str) -> list[str]:
    """Every file name an output of ``kind`` with ``file`` writes (the file, then its companions)."""
    stem = os.path.splitext(file)[0]
    return [file] + [stem + suf for suf in _DERIVED.get(kind, ())]


# -----------------------------------------------------------------------------
# parsing and validation
# -----------------------------------------------------------------------------


def _locate(text: str, path: tuple[str, ...]) -> tuple[int, int] | None:
    """Best-effort (line, column) of a key in TOML text (tomllib gives none).

    Looks for ``key =`` inside the table ``[a.b]`` (or the top level), and for
    the table header itself when ``path`` names a table.
    """
    if not text:
        return None
    lines = text.splitlines()
    table: tuple[str, ...] = ()
    header = re.compile(r"^\s*\[\s*([A-Za-z0-9_.\s\"-]+?)\s*\]\s*(#.*)?$")
    for i, line in enumerate(lines):
        m = header.match(line)
        if m:
            table = tuple(p.strip().strip('"') for p in m.group(1).split("."))
            if table == path:
                return i + 1, line.index("[") + 1
            continue
        if table == path[:-1]:
            km = re.match(r"^(\s*)([A-Za-z0-9_\"-]+)\s*=", line)
            if km and km.group(2).strip('"') == path[-1]:
                return i + 1, len(km.group(1)) + 1
    # dotted keys or inline tables: fall back to the first mention of the last key
    for i, line in enumerate(lines):
        m = re.search(r"(?<![A-Za-z0-9_])" + re.escape(path[-1]) + r"\s*=", line)
        if m:
            return i + 1, m.start() + 1
    return None


class _Checker:
    def __init__(self, text: str, source: str):
        self.text = text
        self.source = source

    def fail(self, path: tuple[str, ...], value, reason: str):
        where = _locate(self.text, path)
        pos = f" ({self.source}, line {where[0]}, column {where[1]})" if where else f" ({self.source})"
        raise ParameterError(".".join(path), value, reason + pos)

    def table(self, data, path, schema: Mapping[str, _Key]) -> dict:
        if not isinstance(data, dict):
            self.fail(path, data, "must be a table")
        for k in data:
            if k not in schema:
                self.fail(path + (k,), data[k], f"unknown key; allowed: {sorted(schema)}")
        out = {}
        for k, spec in schema.items():
            if k not in data:
                out[k] = spec.default
                continue
            v = data[k]
            ok = isinstance(v, spec.types) and not (isinstance(v, bool) and bool not in spec.types)
            if not ok:
                names = "number" if spec.types == _NUM else "/".join(t.__name__ for t in spec.types)
                self.fail(path + (k,), v, f"must be of type {names}, not {type(v).__name__}")
            if isinstance(v, float) and not math.isfinite(v):
                self.fail(path + (k,), v, "must be finite")
            if spec.check is not None:
                reason = spec.check(v)
                if reason:
                    self.fail(path + (k,), v, reason)
            out[k] = float(v) if (spec.types == _NUM) else v
        return out


@dataclasses.dataclass(frozen=True, kw_only=True)
class Scene:
    """A validated scene.

    Attributes
    ----------
    title : str
    drive_kw : dict
        ``frequency_hz`` (Hz) and ``g`` (m/s²) of the :class:`dynsys.Drive`.
    grains : Grains
    energy_model : str
    haff_gamma : float
    gamma : dict
        ``min``, ``max`` (dimensionless) and ``resolution`` (a single ``value``
        is min = max with resolution 1; a ``value`` given with a range is kept
        as ``value``: the Γ of the single-Γ outputs, inside the range).
    run : dict
        Sweep settings: impacts, transient, method, chunk_size, workers.
    outputs : dict
        ``kind -> options`` for every requested output, defaults filled in.
    text : str
        The TOML source (stored with every saved result).
    source : str
        File name, or ``"<string>"``.
    effects : Effects
        ``[effects]``: restitution and drag (default: the paper's model).
    """

    title: str
    drive_kw: dict
    grains: Grains
    energy_model: str
    haff_gamma: float
    gamma: dict
    run: dict
    outputs: dict
    text: str
    source: str
    effects: Effects = dataclasses.field(default_factory=Effects)

    def drive(self, gamma: float) -> Drive:
        """The drive at Γ (f, g from ``[system]``)."""
        return Drive(gamma=gamma, **self.drive_kw)

    def grid(self, resolution: int = 0) -> np.ndarray:
        """Γ values of the scene's range (``resolution`` 0: the scene's own)."""
        from dynsys.explore.sweeps import gamma_grid

        n = resolution or self.gamma["resolution"]
        if self.gamma["min"] == self.gamma["max"]:
            return np.array([self.gamma["min"]])
        return gamma_grid(self.gamma["min"], self.gamma["max"], n)


def parse_scene(text: str, source: str = "<string>") -> Scene:
    """Parse and validate scene TOML text (see the module docstring for the format).

    Raises
    ------
    ParameterError
        Naming the key (``section.key``) and the line and column: tomllib's for a
        syntax error, located in the text for unknown keys, wrong types and bad
        values (Γ range reversed, Γ <= 1, ...).
    """
    if not isinstance(text, str):
        raise ParameterError("scene", text, "must be TOML text (str)")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"line (\d+), column (\d+)", msg)
        pos = f"line {m.group(1)}, column {m.group(2)}" if m else "position unknown"
        raise ParameterError("scene", source, f"TOML syntax error: {msg} ({source}, {pos})") from None
    ck = _Checker(text, source)
    sections = {"title", "system", "gamma", "run", "outputs", "effects"}
    for k in data:
        if k not in sections:
            ck.fail((k,), data[k], f"unknown key; allowed: {sorted(sections)}")
    top = ck.table({k: data[k] for k in ("title",) if k in data}, (), _TOP)
    system = ck.table(data.get("system", {}), ("system",), _SYSTEM)
    gamma = ck.table(data.get("gamma", {}), ("gamma",), _GAMMA)
    run = ck.table(data.get("run", {}), ("run",), _RUN)
    eff = ck.table(data.get("effects", {}), ("effects",), _EFFECTS)
    try:
        drag = None if eff["drag"] is None else Drag(**eff["drag"])
        effects = Effects(restitution=eff["restitution"], drag=drag)
    except TypeError as exc:
        ck.fail(("effects", "drag"), eff["drag"], f"must be {{law = ..., coefficient = ...}} ({exc})")
    except ParameterError as exc:
        ck.fail(("effects", "drag" if exc.argument.startswith("drag") else exc.argument), exc.value, exc.reason)
    given = [k for k in ("min", "max") if k in data.get("gamma", {})]
    ranged = bool(given)
    if gamma["value"] is not None and len(given) == 1:
        ck.fail(("gamma", given[0]), gamma[given[0]], "give either gamma.value alone, or gamma.min and gamma.max "
                "(with gamma.value inside the range for the single-Γ outputs)")
    if gamma["value"] is not None and not ranged:
        g = {"min": gamma["value"], "max": gamma["value"], "resolution": 1}
    else:
        if gamma["min"] is None or gamma["max"] is None:
            missing = "min" if gamma["min"] is None else "max"
            ck.fail(("gamma", missing) if "gamma" in data else ("gamma",), None,
                    "required: give gamma.value, or gamma.min and gamma.max")
        if gamma["max"] < gamma["min"]:
            ck.fail(("gamma", "max"), gamma["max"], f"Γ range reversed: must be >= gamma.min = {gamma['min']!r}")
        g = {"min": gamma["min"], "max": gamma["max"], "resolution": gamma["resolution"]}
        if gamma["value"] is not None:
            g["value"] = gamma["value"]
        if gamma["value"] is not None and not gamma["min"] <= gamma["value"] <= gamma["max"]:
            # value and a range: the Γ of the single-Γ outputs, inside the range of the others
            ck.fail(("gamma", "value"), gamma["value"],
                    f"must lie in the range [gamma.min, gamma.max] = [{gamma['min']!r}, {gamma['max']!r}]")
    g_value = gamma["value"]  # the Γ of the single-Γ outputs (None: a range only)
    outs_raw = data.get("outputs", {})
    if not isinstance(outs_raw, dict):
        ck.fail(("outputs",), outs_raw, "must be a table of [outputs.<kind>] tables")
    if not outs_raw:
        ck.fail(("outputs",), None, f"the scene requests no output; add one of [outputs.<kind>], kind in {list(OUTPUT_KINDS)}")
    outputs = {}
    for kind, opts in outs_raw.items():
        if kind not in _OUTPUTS:
            ck.fail(("outputs", kind), opts, f"unknown output; allowed: {list(OUTPUT_KINDS)}")
        o = ck.table(opts, ("outputs", kind), _OUTPUTS[kind])
        if "gammas" in o and not (kind == "trajectories" and not o["gammas"]):
            if not o["gammas"]:
                if g_value is not None:
                    o["gammas"] = [g_value]
                else:
                    ck.fail(("outputs", kind, "gammas"), o["gammas"], "required when [gamma] is a range")
            reason = _gammas(o["gammas"])
            if reason:
                ck.fail(("outputs", kind, "gammas"), o["gammas"], reason)
            o["gammas"] = [float(x) for x in o["gammas"]]
        if os.path.basename(o["file"]) != o["file"] or not o["file"] or o["file"] in (".", ".."):
            ck.fail(("outputs", kind, "file"), o["file"], "must be a plain file name (written in the output folder)")
        if kind in ("restitution_gamma",) and effects.restitution == 0.0:
            ck.fail(("outputs", kind), opts, "needs [effects] restitution > 0")
        if kind == "basins":
            if o["gamma"] == 0.0:
                if g_value is None:
                    ck.fail(("outputs", kind, "gamma"), None, "required when [gamma] is a range")
                o["gamma"] = g_value
            o["phase"], o["velocity"] = [float(x) for x in o["phase"]], [float(x) for x in o["velocity"]]
            o["resolution"] = [o["resolution"]] * 2 if isinstance(o["resolution"], int) else list(o["resolution"])
        if kind == "branches":
            if o["gamma"] == 0.0:
                if g_value is None:
                    ck.fail(("outputs", kind, "gamma"), None, "required when [gamma] has no value")
                o["gamma"] = g_value
            if not o["range"]:
                if g["min"] == g["max"]:
                    ck.fail(("outputs", kind, "range"), None, "required when [gamma] is not a range (min < max)")
                o["range"] = [g["min"], g["max"]]
            o["range"] = [float(x) for x in o["range"]]
            if not o["range"][0] <= o["gamma"] <= o["range"][1]:
                ck.fail(("outputs", kind, "range"), o["range"], f"must contain outputs.branches.gamma = {o['gamma']!r}")
        if kind == "chart":
            o["restitution"] = [float(x) for x in o["restitution"]]
            if not o["restitution"][0] <= o["seed_restitution"] <= o["restitution"][1]:
                ck.fail(("outputs", kind, "seed_restitution"), o["seed_restitution"],
                        f"must lie in outputs.chart.restitution = {o['restitution']!r}")
        if kind == "attractors" and o["follow"] and g["min"] == g["max"]:
            ck.fail(("outputs", kind, "follow"), True,
                    "needs a [gamma] range (min < max) to follow the attractors over")
        if kind == "restitution_r" and not o["r_min"] < o["r_max"]:
            ck.fail(("outputs", kind, "r_max"), o["r_max"], f"must be > r_min = {o['r_min']!r}")
        suffix = os.path.splitext(o["file"])[1].lower()
        if suffix not in _SUFFIXES[kind]:
            ck.fail(("outputs", kind, "file"), o["file"],
                    f"unsupported suffix {suffix or '(none)'!r} for a {kind} output; use one of {list(_SUFFIXES[kind])}")
        if o["file"].startswith(".") or o["file"] in _RESERVED_NAMES:
            ck.fail(("outputs", kind, "file"), o["file"],
                    f"reserved name (hidden files and {sorted(_RESERVED_NAMES)} belong to the run)")
        outputs[kind] = o
    for kind in outputs:
        # nothing a scene does not ask for is computed, and nothing it asks for is ignored:
        # an output that cannot honour a selected effect is refused, not run without it
        extra = sorted(set(effects.selected) - _EFFECTS_SUPPORTED.get(kind, frozenset()))
        if extra:
            why = _EFFECTS_REFUSED.get(kind, "computes the paper's model (r = 0, no drag)")
            ck.fail(("outputs", kind), kind, f"{why} and cannot honour [effects] {', '.join(extra)}; remove the effect "
                    f"or the output (outputs that take it: "
                    f"{sorted(k for k, v in _EFFECTS_SUPPORTED.items() if set(extra) <= v)})")
        if kind == "bifurcation" and effects.drag is not None and run["method"] == "lanes":
            ck.fail(("run", "method"), "lanes", "the lanes of outputs.bifurcation have closed-form flights and no "
                    "drag, and [effects] selects drag: set [run] method = \"engine\" (heyoka integrates the drag)")
    owner: dict[str, str] = {}
    for kind, o in outputs.items():
        for name in output_files(kind, o["file"]):
            key = name.casefold()  # case-insensitive file systems collide too
            if key in owner:
                ck.fail(("outputs", kind, "file"), o["file"],
                        f"writes {name!r}, which outputs.{owner[key]} writes too; give one of them another file")
            owner[key] = kind
    try:
        grains = Grains(e=system["e"], lam=system["lambda_m"], m=system["m_kg"])
    except ParameterError as exc:  # pragma: no cover - checked above
        ck.fail(("system", exc.argument), exc.value, exc.reason)
    return Scene(
        title=top["title"],
        drive_kw={"frequency_hz": system["frequency_hz"], "g": system["g"]},
        grains=grains,
        energy_model=system["energy_model"],
        haff_gamma=system["haff_gamma"],
        gamma=g,
        run=run,
        outputs=outputs,
        text=text,
        source=source,
        effects=effects,
    )


def load_scene(path) -> Scene:
    """Read and validate a scene file (``.toml``)."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as exc:
        raise ParameterError("scene", path, f"cannot read the file: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError("scene", path, f"not UTF-8 text (byte {exc.start})") from None
    return parse_scene(text, source=path)


def default_scene_text() -> str:
    """TOML text of the embedded default scene (:data:`DEFAULT_SCENE`)."""
    return resources.files("dynsys").joinpath("data", DEFAULT_SCENE).read_text(encoding="utf-8")


# -----------------------------------------------------------------------------
# computations (nodes of the plan)
# -----------------------------------------------------------------------------


class _Ctx:
    """What node functions get: the scene, run options, the budget and a counter of work done."""

    def __init__(self, scene: Scene, out_dir: str, executor, workers, progress, budget=None):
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


def _orbit_chunk(gammas, budget=None, effects=None):
    """Worker task: find_orbit + classify for some Γ (the orbit carries its multipliers);
    :data:`dynsys.explore.sweeps.UNFINISHED` if the budget expires first."""
    from dynsys._budget import accepts_budget
    from dynsys.explore.sweeps import UNFINISHED
    from dynsys.orbits.classification import classify
    from dynsys.orbits.returnmap import find_orbit

    kw = {"max_seconds": budget} if budget is not None and accepts_budget(find_orbit) else {}
    out = []
    for g in gammas:
        if budget is not None and budget.expired():
            return UNFINISHED
        o = find_orbit(float(g), effects=effects, **kw)
        c = classify(o)
        row = {"gamma": float(g), "orbit": o, "case": c.case, "signature": c.signature, "reason": c.reason}
        out.append(row)
    return out


def _energy_chunk(rows, grains_kw, drive_kw, energy_model, haff_gamma, budget=None, effects=None):
    """Worker task: P and E₀ per Γ from the orbits found (Fig. 3); :data:`dynsys.explore.sweeps.UNFINISHED`
    if the budget ends it."""
    from dynsys.explore.sweeps import UNFINISHED
    from dynsys.model.records import Status
    from dynsys.physics.energy import energy_report

    grains = Grains(**grains_kw)
    out = []
    for r in rows:
        rep = energy_report(r["gamma"], orbit=r["orbit"], drive=Drive(gamma=r["gamma"], **drive_kw),
                            grains=grains, energy_model=energy_model, haff_gamma=haff_gamma, max_seconds=budget,
                            effects=effects)
        if rep.status == Status.TIME_LIMIT:
            return UNFINISHED
        paper = rep.paper.temperature_J if (rep.paper is not None and rep.paper.applicable) else math.nan
        out.append({"gamma": r["gamma"], "power_W": rep.power_W, "temperature_J": rep.temperature_J,
                    "paper_temperature_J": paper, "method": rep.method, "case": rep.case,
                    "status": rep.status.value})
    return out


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


def _node_sweep(ctx, deps, *, resolution, impacts, transient, method, chunk_size):
    from dynsys.explore.sweeps import sweep

    ctx.work["lane_sweeps" if method == "lanes" else "engine_sweeps"] += 1
    store = _store_path(ctx, ("sweep", resolution, impacts, transient, method) + _eff_suffix(ctx.scene.effects))
    fresh = not os.path.exists(os.path.join(store, "manifest.json"))
    if not fresh and not ctx.resume:
        raise ParameterError("--resume", False,
                             f"an unfinished run (interrupted, or stopped by its time limit) left sweep chunks in "
                             f"{store}: run again with --resume "
                             "(API: resume=True) to continue it, or remove that folder to start again")
    res = sweep(ctx.scene.grid(resolution), n_impacts=impacts, transient=transient, method=method,
                chunk_size=chunk_size, executor=ctx.executor, workers=_workers(ctx), progress=ctx.progress,
                scene=ctx.scene.text, store=store, resume=ctx.resume, max_seconds=ctx.budget, effects=_eff(ctx))
    if not fresh:
        ctx.notes.append(f"sweep resumed from {store}: {res.message}")
    if res.status == Status.TIME_LIMIT:
        # the finished chunks stay in the store (not written out, not dropped): --resume continues
        from dynsys._budget import OutOfTime
        from dynsys.explore.sweeps import RESUME_NOTE

        raise OutOfTime(ctx.budget, [res.message.replace(f"; {RESUME_NOTE}", "")])  # Plan.run says how to resume
    if res.status != Status.COMPLETED:
        ctx.failures.append(f"sweep Γ resolution {resolution}: {res.status}: {res.message}")
    ctx.work["impacts"] += int(res.gamma.size) * (impacts + transient)
    return res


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


def _node_orbits(ctx, deps, *, resolution):
    from dynsys.explore.sweeps import map_tasks

    grid = ctx.scene.grid(resolution)
    ctx.work["orbit_solves"] += int(grid.size)  # each find_orbit computes the multipliers
    chunks = _chunks(list(grid), max(1, math.ceil(grid.size / (4 * (_workers(ctx) or _ncores())))))
    args = [(c, _task_budget(ctx), _eff(ctx)) for c in chunks]
    res = map_tasks(_orbit_chunk, args, sizes=[len(c) for c in chunks], executor=ctx.executor,
                    workers=_workers(ctx), progress=ctx.progress, desc="orbits", unit="Γ", max_seconds=ctx.budget,
                    warm=_warm_analysis)
    return [r for part in res for r in part]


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


def _node_energy(ctx, deps, *, resolution, energy_model):
    from dynsys.explore.sweeps import map_tasks

    rows = _only(deps)
    sc = ctx.scene
    model = energy_model or sc.energy_model
    ctx.work["thermal_cycles"] += len(rows)
    chunks = _chunks(rows, max(1, math.ceil(len(rows) / (4 * (_workers(ctx) or _ncores())))))
    args = [(c, dataclasses.asdict(sc.grains), sc.drive_kw, model, sc.haff_gamma, _task_budget(ctx), _eff(ctx))
            for c in chunks]
    res = map_tasks(_energy_chunk, args, sizes=[len(c) for c in chunks], executor=ctx.executor,
                    workers=_workers(ctx), progress=ctx.progress, desc="energy", unit="Γ", max_seconds=ctx.budget,
                    warm=_warm_analysis)
    return {"model": model, "rows": [r for part in res for r in part]}


def _node_case_picks(ctx, deps, *, resolution):
    """For each case, the Γ in the middle of the longest run of scan points the classifier gives it."""
    rows = _only(deps)
    picks = {}
    for case in ("I", "II", "III", "IV"):
        best, cur = (0, None, None), None
        for i, r in enumerate(rows):
            if r["case"] == case:
                cur = (cur[0], i) if cur else (i, i)
                if cur[1] - cur[0] + 1 > best[0]:
                    best = (cur[1] - cur[0] + 1, cur[0], cur[1])
            else:
                cur = None
        if best[1] is not None:
            mid = (best[1] + best[2]) // 2
            picks[case] = {"gamma": rows[mid]["gamma"], "run_length": best[0],
                           "interval": (rows[best[1]]["gamma"], rows[best[2]]["gamma"]),
                           "signature": rows[mid]["signature"]}
    return picks


NODE_ENGINES: dict[str, str] = {
    "sweep": "lanes", "orbits": "kernel", "energy": "kernel", "case_picks": "—", "trajectories": "heyoka",
    "trajectories_at": "heyoka+kernel", "return_map": "lanes", "impacts": "heyoka", "cascades": "kernel",
    "family_graph": "—", "restitution_cascades": "kernel", "restitution_diagram": "kernel",
    "attractors": "kernel", "follow": "kernel", "basins": "kernel", "branches": "kernel", "chart": "kernel",
}
"""Engine of each computation of a plan, as ``--plan`` shows it: ``lanes`` (the compiled
closed-form step of the sweeps; ``[run].method = "engine"``: heyoka), ``kernel`` (the orbit
searches and, where no orbit converged, the energy's time-average run), ``heyoka`` (engine
runs), ``heyoka+kernel`` (trajectories at given Γ: the orbit search on the kernel, the run on
heyoka).  The computations that run an engine themselves take it from here (``trajectories``,
``trajectories_at``, ``impacts``: the first name), so the plan cannot say one engine and the
run use another."""


ANALYSIS_NODES = frozenset({"orbits", "energy", "cascades"})
"""Computations whose engine is the analysis engine built from the scene's effects
(:func:`dynsys.engines.protocol.default_engine_name`: the kernel, heyoka with drag)."""


def _timed_run(ctx, gamma, *, engine, **kw):
    """``simulate`` with the scene's budget; a run the budget ended stops the scene
    (:class:`dynsys._budget.OutOfTime`, the run's impacts are not written)."""
    from dynsys._budget import OutOfTime
    from dynsys.engines.engine import simulate

    res = simulate(gamma, engine=engine.split("+")[0], max_seconds=ctx.budget, effects=_eff(ctx), **kw)
    if res.bound_reached == "seconds":
        raise OutOfTime(ctx.budget, [f"run at Γ = {gamma!r}: {res.message}"])
    return res


def _node_trajectories(ctx, deps, *, resolution, cases, cycles, samples_per_cycle):
    picks = _only(deps)
    out = {}
    for case in cases:
        p = picks.get(case)
        if p is None:
            ctx.notes.append(f"trajectories: the classifier labelled no scanned Γ as Case {case}")
            continue
        period = int(p["signature"].split("T")[0])
        per_period = max(1, len(p["signature"].split(":")[1]))
        # show two motion periods, at least `cycles` plate cycles; record one period more
        shown = max(cycles, 2 * period)
        n = math.ceil((shown + 2 * period) * per_period / period) + 2
        res = _timed_run(ctx, p["gamma"], n_impacts=n, transient=TRAJECTORY_TRANSIENT, dense=samples_per_cycle,
                         engine=NODE_ENGINES["trajectories"])
        ctx.work["dense_trajectories"] += 1
        out[case] = {"gamma": p["gamma"], "run": res, "signature": p["signature"], "cycles": shown,
                     "period": period, "interval": p["interval"]}
    return out


def _node_trajectories_at(ctx, deps, *, gammas, cycles, samples_per_cycle):
    """Dense trajectories at given Γ, each labelled with its orbit and case."""
    from dynsys._budget import accepts_budget
    from dynsys.orbits.classification import classify
    from dynsys.orbits.returnmap import find_orbit

    out = {}
    kw = {"max_seconds": ctx.budget} if ctx.budget.limited and accepts_budget(find_orbit) else {}
    for g in gammas:
        o = find_orbit(g, effects=_eff(ctx), **kw)
        ctx.work["orbit_solves"] += 1
        c = classify(o)
        period = o.period or 1
        per_period = max(1, len(o.pattern))
        shown = max(cycles, 2 * period) if o.converged else cycles
        n = math.ceil((shown + 2 * period) * per_period / period) + 2 if o.converged else 4 * shown + 4
        res = _timed_run(ctx, g, n_impacts=n, transient=TRAJECTORY_TRANSIENT, dense=samples_per_cycle,
                         engine=NODE_ENGINES["trajectories_at"])
        ctx.work["dense_trajectories"] += 1
        out[f"Γ={g:g}"] = {"gamma": g, "run": res, "signature": c.signature, "cycles": shown, "period": period,
                           "label": f"Γ = {g:.4f}: " + (f"Case {c.case}" if c.case != "other" else "other") +
                                    f", orbit {c.signature}"}
    return out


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


def _lanes_task(gammas, impacts, transient, effects=None):
    from dynsys.explore.sweeps import run_lanes

    return run_lanes(np.asarray(gammas), n_impacts=impacts, transient=transient, effects=effects)


def _node_return_map(ctx, deps, *, gammas, impacts, transient):
    ctx.work["lane_sweeps"] += 1
    return _isolated(ctx, _lanes_task, tuple(gammas), impacts, transient, _eff(ctx), desc="return map")


def _node_impacts(ctx, deps, *, gammas, impacts, transient):
    out = []
    for g in gammas:
        out.append(_timed_run(ctx, g, n_impacts=impacts, transient=transient, engine=NODE_ENGINES["impacts"]))
        ctx.work["engine_runs"] += 1
    return out


def _bifurcation_module():
    try:
        from dynsys.orbits import bifurcation
    except ImportError as exc:
        return None, f"dynsys.orbits.bifurcation is not available ({exc})"
    return bifurcation, ""


def _cascade_task(band, effects=None):
    """Worker task: one band's cascade table (dynsys.orbits.bifurcation.cascade) with the scene's effects."""
    from dynsys.orbits import bifurcation

    return bifurcation.cascade(int(band), effects=effects)


def _node_cascades(ctx, deps, *, bands):
    from dynsys.explore.sweeps import map_tasks

    bif, why = _bifurcation_module()
    if bif is None or not hasattr(bif, "cascade"):
        ctx.notes.append(f"cascade: {why or 'dynsys.orbits.bifurcation has no cascade()'}")
        return {b: None for b in bands}
    ctx.work["cascades"] += len(bands)
    res = map_tasks(_cascade_task, [(b, _eff(ctx)) for b in bands], executor=ctx.executor, workers=_workers(ctx),
                    progress=ctx.progress, desc="cascades", unit="band", max_seconds=ctx.budget, warm=_warm_analysis)
    return dict(zip(bands, res))


def _node_family_graph(ctx, deps, *, bands):
    bif, why = _bifurcation_module()
    tables = _only(deps)
    if bif is None or not hasattr(bif, "family_graph") or any(tables[b] is None for b in bands):
        ctx.notes.append(f"family graph: {why or 'no cascade tables or no dynsys.orbits.bifurcation.family_graph()'}")
        return None
    ctx.work["family_graphs"] += 1
    return bif.family_graph([tables[b] for b in bands])


def _restitution_cascade_task(r):
    """The period-1 cascade (dynsys.cascade with restitution: continuation and switching) at r."""
    from dynsys.config.effects import Effects
    from dynsys.orbits.bifurcation import cascade

    return cascade(effects=Effects(restitution=r))


def _node_restitution_cascades(ctx, deps, *, restitutions):
    """The period-1 cascade (:func:`_restitution_cascade_task`) at each r, isolated (it does not poll a budget)."""
    ctx.work["cascades"] += len(restitutions)
    return {r: _isolated(ctx, _restitution_cascade_task, r, desc="cascade r > 0") for r in restitutions}


def _node_restitution_diagram(ctx, deps, **kw):
    ctx.work["restitution_diagrams"] += 1
    return _isolated(ctx, _restitution_diagram_task, *kw.values(), desc="attractor diagram")


def _restitution_diagram_task(path, gamma, r, lo, hi, resolution, transient, keep):
    """Attractor along Γ (``path="gamma"``, at r) or along r (``path="r"``, at Γ), by continuation."""
    from dynsys.orbits.diagrams import attractor_diagram, diagram_start

    if path == "gamma":
        params = np.linspace(lo, hi, resolution)
        return attractor_diagram(params, lambda g: (g, r), diagram_start(lo, r), transient=transient, keep=keep)
    params = np.linspace(hi, lo, resolution)  # from large r, where the period-1 orbit lives, downwards
    return attractor_diagram(params, lambda x: (gamma, x), diagram_start(gamma, hi), transient=transient, keep=keep)


def _node_attractors(ctx, deps, *, gammas, resolution, steps, r):
    """A census of coexisting attractors at each Γ (dynsys.attractors, threads over the starts)."""
    from dynsys.orbits.attractors import attractors

    out = []
    for g in gammas:
        c = attractors(g, effects=Effects(restitution=r), starts=resolution, n_steps=steps, workers=_workers(ctx),
                       max_seconds=ctx.budget)
        ctx.work["censuses"] += 1
        ctx.work["map_steps"] += c.steps_computed
        if c.status != Status.COMPLETED:
            ctx.notes.append(f"attractors at Γ = {g:g}: {c.status}: unresolved {c.unresolved_fraction:.2%} "
                             f"({', '.join(f'{n} {k}' for k, n in c.unresolved.items())})")
        out.append(c)
    return out


def _node_follow(ctx, deps, *, lo, hi, resolution, r):
    """Every attractor of the ends of the scene's Γ range followed up and down (hysteresis, coexistence)."""
    ctx.work["hysteresis_diagrams"] += 1
    # it does not poll a budget: isolated where the deadline can stop it
    return _isolated(ctx, _follow_task, lo, hi, resolution, r, desc="attractors followed")


def _follow_task(lo, hi, resolution, r):
    from dynsys.orbits.diagrams import hysteresis_diagram

    return hysteresis_diagram(np.linspace(lo, hi, resolution), effects=Effects(restitution=r))


def _basin_store_key(gamma, phase, velocity, resolution, steps, r) -> tuple:
    """The chunk-store folder name parts of a basin image (flat: no spaces or brackets in the name)."""
    return ("basins", f"{gamma:.17g}", *(f"{x:.17g}" for x in (*phase, *velocity)), *resolution, steps, f"{r:.17g}")


def _node_basins(ctx, deps, *, gamma, phase, velocity, resolution, steps, r):
    """A basin image on the executor, resumable through a chunk store in the output folder."""
    from dynsys.explore.basins import basins

    store = _store_path(ctx, _basin_store_key(gamma, phase, velocity, resolution, steps, r))
    fresh = not os.path.exists(os.path.join(store, "manifest.json"))
    if not fresh and not ctx.resume:
        raise ParameterError("--resume", False,
                             f"an interrupted run left basin chunks in {store}: run again with --resume "
                             "(API: resume=True) to continue it, or remove that folder to start again")
    os.makedirs(os.path.dirname(store), exist_ok=True)
    img = basins(gamma, effects=Effects(restitution=r), phase=phase, velocity=velocity, resolution=resolution,
                 n_steps=steps, executor=ctx.executor, workers=_workers(ctx), progress=ctx.progress, store=store,
                 resume=ctx.resume, max_seconds=ctx.budget)
    if not fresh:
        ctx.notes.append(f"basin image resumed from {store}: {img.message}")
    if img.status != Status.COMPLETED:
        ctx.notes.append(f"basins at Γ = {gamma:g}: {img.status}: {img.message}")
    ctx.work["basin_pixels"] += int(img.labels.size)
    ctx.work["map_steps"] += img.steps_computed
    return img


def _node_branches(ctx, deps, *, gamma, lo, hi, starts, signature, effects):
    """A census of starts at Γ, then every periodic attractor's branch continued in Γ inside [lo, hi]
    (:func:`dynsys.orbits.continuation.census_branches`, as ``dynsys continue``)."""
    from dynsys.orbits.continuation import census_branches

    try:
        res = census_branches(gamma, (lo, hi), effects=ctx.scene.effects, starts=starts, signature=signature or None,
                              max_seconds=ctx.budget)
    except ParameterError as exc:
        if exc.argument != "signature":
            raise
        raise ValueError(f"outputs.branches.signature = {signature!r} {exc.reason}") from None
    ctx.work["censuses"] += 1
    ctx.work["map_steps"] += res.census.steps_computed
    ctx.work["branches"] += len(res.branches)
    ctx.work["branch_points"] += sum(len(b) for b in res.branches)
    if res.status != Status.COMPLETED:
        ctx.notes.append(f"branches at Γ = {gamma:g}: {res.status}: census {res.census.status}; "
                         + "; ".join(f"{b.signature}: {b.status}" for b in res.branches))
    return res


def _node_chart(ctx, deps, *, lo, hi, max_period, boundary_points, seed_restitution):
    """The (Γ, r) chart (:func:`dynsys.explore.chart.chart`) on the scene's pool."""
    from dynsys.explore.chart import chart

    ch = chart(restitution=(lo, hi), max_period=max_period, boundary_points=boundary_points,
               seed_restitution=seed_restitution, max_seconds=ctx.budget, workers=_workers(ctx),
               executor=ctx.executor, progress=ctx.progress)
    ctx.work["charts"] += 1
    ctx.work["loci"] += len(ch.loci)
    if ch.status != Status.COMPLETED:
        ctx.notes.append(f"chart: {ch.status}: {ch.message}")
    return ch


# -- output nodes --------------------------------------------------------------


def _out_bifurcation(ctx, deps, *, key, opts):
    from dynsys.explore import plot

    sw = deps[key]
    stem = os.path.splitext(opts["file"])[0]
    ctx.save_figure(opts["file"], f"Fig. 1: {opts['quantity'].replace('_', ' ')} vs Γ",
                    lambda: plot.fig1_bifurcation(sw, quantity=opts["quantity"], units=opts["units"],
                                                  points=opts["points"], drive=ctx.scene.drive(2.0), title=None))
    ctx.save(stem + ".npz", "sweep arrays with the scene text (dynsys.explore.sweeps.load_sweep)", sw.save)
    _drop_store(ctx, key)


def _out_trajectories(ctx, deps, *, key, opts):
    from dynsys.explore import plot

    tr = deps[key]
    if not tr:
        ctx.notes.append("trajectories: nothing to draw")
        return
    what = ", ".join(tr) if opts["gammas"] else "Cases " + ", ".join(tr)
    ctx.save_figure(opts["file"], "Fig. 2: ball and plate trajectories, " + what,
                    lambda: plot.fig2_trajectories(tr, cycles=opts["cycles"], drive_kw=ctx.scene.drive_kw))


def _paper_ranges():
    """The paper's Γ ranges of Cases I-IV, with its 4.6 computed (grazing, docs/model.md)."""
    from scipy.optimize import brentq

    from dynsys.config.params import critical_gamma

    def graze(k):
        return brentq(lambda G: math.sqrt(G * G - 1) + math.asin(1 / G) - (k + 0.5) * math.pi, 1.0 + 1e-12, 50.0,
                      xtol=1e-15, rtol=8.9e-16)

    c1, c2, c3 = critical_gamma(1), critical_gamma(2), critical_gamma(3)
    g46 = graze(1)
    return {
        "I": (1.0, c1, "1 < Γ < Γc1"),
        "II": (c1, g46, "Γc1 < Γ < 4.6"),
        "III": (g46, c2, "4.6 < Γ < Γc2"),
        "IV": (c2, c3, "Γc2 < Γ < Γcert < Γc3"),
    }


def _case_intervals(rows):
    """Contiguous scan intervals per case: {case: [(Γ_first, Γ_last, n_points)]}."""
    out = collections.defaultdict(list)
    cur = None
    for r in rows:
        if cur and cur[0] == r["case"]:
            cur[2] = r["gamma"]
            cur[3] += 1
        else:
            if cur:
                out[cur[0]].append(tuple(cur[1:]))
            cur = [r["case"], r["gamma"], r["gamma"], 1]
    if cur:
        out[cur[0]].append(tuple(cur[1:]))
    return out


def case_table(rows) -> dict:
    """The Case I-IV table: the classifier's Γ intervals beside the paper's ranges.

    Parameters
    ----------
    rows : list of dict
        Classified scan points (``gamma``, ``case``, ``signature``), in increasing Γ.

    Returns
    -------
    dict
        ``grid`` (the scanned Γ), ``step`` (smallest Γ step), ``cases`` (one dict
        per case I-IV: ``case``, ``period``, ``pattern``, ``intervals`` [(Γ_first,
        Γ_last, n_points)], ``paper`` (the paper's range in words), ``paper_lo``,
        ``paper_hi`` (that range computed), ``inside`` {orbit: n_points} of other
        orbits found inside it) and ``others`` {signature: n_points} of scan
        points no case describes.  Used by the markdown table and the HTML report.
    """
    from dynsys.orbits.classification import CASE_DEFINITIONS

    ranges = _paper_ranges()
    iv = _case_intervals(rows)
    grid = np.array([r["gamma"] for r in rows])
    cases = []
    for case in ("I", "II", "III", "IV"):
        per, pat = CASE_DEFINITIONS[case]
        lo, hi, txt = ranges[case]
        inside = collections.Counter(r["signature"] if r["case"] == "other" else f"Case {r['case']}"
                                     for r in rows if lo < r["gamma"] < hi and r["case"] != case)
        cases.append({"case": case, "period": per, "pattern": pat, "intervals": list(iv.get(case, [])),
                      "paper": txt, "paper_lo": lo, "paper_hi": hi, "inside": dict(sorted(inside.items()))})
    others = collections.Counter(r["signature"] for r in rows if r["case"] == "other")
    return {"grid": grid, "step": float(np.diff(grid).min()) if grid.size > 1 else 0.0, "cases": cases,
            "others": dict(sorted(others.items()))}


def _out_classification(ctx, deps, *, key, opts):
    rows = deps[key]
    tab = case_table(rows)
    grid, dg = tab["grid"], tab["step"]
    lines = [f"# Cases I–IV found by the classifier ({ctx.scene.title})", "",
             f"Γ scan: {grid.size} values in [{grid[0]:.6g}, {grid[-1]:.6g}] (step {dg:.4g}); "
             "each interval below is a run of consecutive scan points with that case "
             "(edges uncertain by one step).", "",
             "| case | definition | Γ intervals (classifier) | paper's range | paper's range, computed | "
             "other orbits found inside the paper's range |",
             "|---|---|---|---|---|---|"]
    for c in tab["cases"]:
        ints = "; ".join(f"[{a:.4f}, {b:.4f}] ({n} pts)" for a, b, n in c["intervals"]) or "none found"
        inside_txt = ", ".join(f"{k} ({n} pts)" for k, n in c["inside"].items()) or "none"
        lines.append(f"| {c['case']} | {c['period']}T, pattern {c['pattern']} | {ints} | {c['paper']} | "
                     f"({c['paper_lo']:.4f}, {c['paper_hi']:.4f}) | {inside_txt} |")
    lines += ["", "Other orbits (signature: scan points): " +
              (", ".join(f"{s}: {n}" for s, n in tab["others"].items()) or "none"), ""]
    ctx.save_text(opts["file"], "Case I–IV table (classifier vs the paper's Γ ranges)", "\n".join(lines) + "\n")
    ctx.save_text(os.path.splitext(opts["file"])[0] + ".json", "classification of every scanned Γ",
                  json.dumps([{k: r[k] for k in ("gamma", "case", "signature", "reason")} for r in rows], indent=1))


def _out_energy(ctx, deps, *, key, opts):
    from dynsys.explore import plot

    e = deps[key]
    ctx.save_figure(opts["file"], f"Fig. 3: P and E₀ vs Γ ({e['model']} energy model)",
                    lambda: plot.fig3_energy(e["rows"], energy_model=e["model"]))
    csv = ["gamma,power_W,temperature_J,paper_temperature_J,method,case"]
    csv += [f"{r['gamma']!r},{r['power_W']!r},{r['temperature_J']!r},{r['paper_temperature_J']!r},"
            f"{r['method']},{r['case']}" for r in e["rows"]]
    ctx.save_text(os.path.splitext(opts["file"])[0] + ".csv", "P (W/grain) and E₀ (J/grain) per Γ",
                  "\n".join(csv) + "\n")


def _out_stability(ctx, deps, *, key, opts):
    from dynsys.explore import plot

    ctx.save_figure(opts["file"], "nontrivial Floquet multiplier λ vs Γ", lambda: plot.stability(deps[key]))


def _out_return_map(ctx, deps, *, key, opts):
    from dynsys.explore import plot

    ctx.save_figure(opts["file"], "return map φₙ₊₁ vs φₙ", lambda: plot.return_map(deps[key]))


def _out_impacts(ctx, deps, *, key, opts):
    runs = deps[key]
    doc = []
    for r in runs:
        d = ctx.scene.drive(r.gamma)
        doc.append({"gamma": r.gamma, "status": r.status.value, "message": r.message, "engine": r.engine,
                    "effects": ctx.scene.effects.to_dict(), "transient": r.transient,
                    "velocity_scale_m_s": d.velocity_scale_m_s, "impacts": r.impacts.to_dict()})
        if not r.ok:
            ctx.failures.append(f"impacts at Γ = {r.gamma!r}: {r.status}: {r.message}")
    ctx.save_text(opts["file"], "impact records (JSON)",
                  json.dumps({"units": {"time": "rad (ωt)", "phase": "rad", "velocities": "g/ω"}, "runs": doc},
                             indent=1))


def _out_cascade(ctx, deps, *, key, opts):
    from dynsys.explore.plot import cascade_points

    got = deps[key]
    tables = [(b, got[b]) for b in opts["bands"]]
    lines = ["# Bifurcation cascade", "", "| band | Γ | kind | before | after |", "|---|---|---|---|---|"]
    have = False
    for b, t in tables:
        for pt in cascade_points(t):
            have = True
            lines.append(f"| {b} | {pt['gamma']:.12f} | {pt['kind']} | {pt['before']} | {pt['after']} |")
    if not have:
        lines.append("| – | – | cascade not available | – | – |")
    ctx.save_text(opts["file"], "cascade table (dynsys.orbits.bifurcation)", "\n".join(lines) + "\n")
    from dynsys.explore import plot

    if have and hasattr(plot, "cascade"):
        ctx.save_figure(os.path.splitext(opts["file"])[0] + ".png", "cascade figure",
                        lambda: plot.cascade([t for _, t in tables]))


def _out_family_graph(ctx, deps, *, key, opts):
    from dynsys.explore import plot

    G = deps[key]
    if G is None:
        return
    ctx.save_figure(opts["file"], "orbit-family graph (dynsys.orbits.bifurcation)", lambda: plot.family_graph(G))
    stem = os.path.splitext(opts["file"])[0]
    bif, _ = _bifurcation_module()
    try:
        ctx.save(stem + ".graphml", "orbit-family graph (GraphML)", lambda tmp: bif.write_graphml(G, tmp))
    except Exception as exc:  # pragma: no cover - depends on the bifurcation module
        ctx.notes.append(f"family graph GraphML not written: {exc}")
    if hasattr(bif, "graph_to_json"):
        ctx.save_text(stem + ".json", "orbit-family graph (node-link JSON)", bif.graph_to_json(G))


def attractor_rows(censuses) -> list:
    """Rows (dicts) of the attractor table of some censuses: Γ, label, kind, signature, fraction (of
    the starts), multipliers or Lyapunov exponents, representative start; one row of the unresolved
    share per Γ.  Used by the markdown table and the HTML report."""
    rows = []
    for c in censuses:
        for a in c.attractors:
            if a.orbit is not None:
                what = "μ = " + ", ".join(_complex_text(z) for z in a.multipliers)
            else:
                what = "λ = " + ", ".join(f"{x:.4g}" for x in a.exponents)
            rep = a.representative
            rows.append({"gamma": c.gamma, "label": a.label, "kind": a.kind, "signature": a.signature,
                         "fraction": a.fraction, "what": what,
                         "start": f"({rep.phase:.6g} rad, {0.0 if rep.on_plate else rep.velocity:.6g} g/ω)"})
        rows.append({"gamma": c.gamma, "label": -1, "kind": "unresolved", "signature": "—",
                     "fraction": c.unresolved_fraction,
                     "what": "; ".join(f"{n} {k}" for k, n in c.unresolved.items()) or "none", "start": "—"})
    return rows


def _complex_text(z) -> str:
    z = complex(z)
    if abs(z.imag) <= 1e-14 * max(1.0, abs(z)):
        return f"{z.real:.6g}"
    return f"{z.real:.6g}{z.imag:+.6g}i"


def _out_attractors(ctx, deps, *, key, opts):
    from dynsys.explore import attractor_plots

    cens = deps[key[0]]
    follow = deps[key[1]] if len(key) > 1 else None
    stem = os.path.splitext(opts["file"])[0]
    lines = [f"# Coexisting attractors ({ctx.scene.title})", "",
             f"Census of {cens[0].n_starts} starts per Γ ({cens[0].starts!r}), at most {opts['steps']} map steps "
             f"each, on the compiled kernel step (r = {cens[0].effects.restitution:g}); fractions are the shares "
             "of the starts that reach each attractor (docs/attractors.md).", "",
             "| Γ | kind | signature | basin fraction | multipliers / Lyapunov exponents | representative start |",
             "|---|---|---|---|---|---|"]
    for row in attractor_rows(cens):
        sig = row["signature"] if len(row["signature"]) <= 40 else row["signature"][:37] + "..."
        lines.append(f"| {row['gamma']:.6g} | {row['kind']} | {sig} | {row['fraction']:.2%} | {row['what']} | "
                     f"{row['start']} |")
    if follow is not None:
        lines += ["", f"Followed up and down over Γ in [{follow.gammas[0]:g}, {follow.gammas[-1]:g}] "
                      f"({len(follow.branches)} branches): coexistence intervals", ""]
        for c in follow.coexistence():
            lines.append(f"* [{c['gamma'][0]:.4f}, {c['gamma'][1]:.4f}] ({c['points']} Γ): "
                         + " + ".join(c["signatures"]))
    ctx.save_text(opts["file"], "attractor census table", "\n".join(lines) + "\n")
    doc = {"censuses": [c.to_dict() for c in cens]}
    if follow is not None:
        doc["follow"] = follow.to_dict()
    from dynsys.model.records import json_ready

    ctx.save_text(stem + ".json", "attractor censuses (JSON)", json.dumps(json_ready(doc), indent=1, default=str,
                                                                          allow_nan=True))
    ctx.save(stem + ".png", "attractors in the impact plane" if len(cens) == 1 else "basin fractions against Γ",
             lambda tmp: attractor_plots.censuses_figure(cens, tmp))
    if follow is not None:
        ctx.save(stem + "_follow.png", "attractors followed up and down in Γ (coexistence shaded)",
                 lambda tmp: attractor_plots.hysteresis_figure(follow, tmp))


def _out_basins(ctx, deps, *, key, opts):
    from dynsys.explore import attractor_plots
    from dynsys.model.records import json_ready

    img = deps[key]
    stem = os.path.splitext(opts["file"])[0]
    ctx.save(opts["file"], f"basin image at Γ = {img.gamma:g} ({img.shape[0]}×{img.shape[1]} starts)",
             lambda tmp: attractor_plots.basin_figure(img, tmp))
    ctx.save_text(stem + ".json", "basin image: attractor table and settings (JSON)",
                  json.dumps(json_ready(img.to_dict()), indent=1, default=str))

    def npz(tmp):
        np.savez_compressed(tmp, labels=img.labels, steps=img.steps, period=img.period, phase=img.phase,
                            velocity=img.velocity, attractors=np.array(json.dumps(img.table(), default=str)))

    ctx.save(stem + ".npz", "basin image arrays (labels, steps, period; phase and velocity axes)", npz)
    _drop_store(ctx, _basin_store_key(img.gamma, opts["phase"], opts["velocity"], opts["resolution"], opts["steps"],
                                      img.effects.restitution))


def _out_branches(ctx, deps, *, key, opts):
    from dynsys.explore import continuation_plots
    from dynsys.model.records import json_ready

    res = deps[key]
    stem = os.path.splitext(opts["file"])[0]
    r = res.effects.restitution
    title = (f"branches of the orbits found at Γ = {res.gamma:g}, r = {r:g} (solid: stable, dashed: unstable)")
    if res.branches:
        ctx.save(opts["file"], f"branch diagram: {len(res.branches)} branch(es) from a census at Γ = {res.gamma:g}",
                 lambda tmp: continuation_plots.branch_diagram(list(res.branches), tmp, y=opts["y"], title=title))
    else:
        ctx.notes.append(f"branches: the census at Γ = {res.gamma:g} found no periodic attractor to continue")
    ctx.save_text(stem + ".json", "census and branches with their special points (JSON)",
                  json.dumps(json_ready(res.to_dict()), indent=1, default=str))


def _out_chart(ctx, deps, *, key, opts):
    from dynsys.explore import continuation_plots
    from dynsys.model.records import json_ready

    ch = deps[key]
    stem = os.path.splitext(opts["file"])[0]
    lo, hi = ch.restitution_range
    ctx.save(opts["file"], f"(Γ, r) chart: fold and flip loci, chattering and grazing boundaries, r in [{lo:g}, {hi:g}]",
             lambda tmp: continuation_plots.chart_figure(ch, tmp))
    ctx.save_text(stem + ".json", "the (Γ, r) chart: loci, boundaries, accumulation estimate (JSON)",
                  json.dumps(json_ready(ch.to_dict()), indent=1, default=str))


def _write_restitution_tables(ctx, cascades, name):
    ctx.save_text(name, "period-1 cascade tables with restitution (points, Feigenbaum δ estimates)",
                  json.dumps({str(r): c.to_dict() for r, c in cascades.items()}, indent=1))


def _out_restitution_gamma(ctx, deps, *, key, opts):
    from dynsys.explore import restitution_plots

    diagram, cascades = deps[key[0]], deps[key[1]]
    (casc,) = cascades.values()
    ctx.save_figure(opts["file"], f"attractor over Γ at r = {casc.effects.restitution:g} (cascade into chaos)",
             lambda: restitution_plots.gamma_diagram(diagram, casc))
    _write_restitution_tables(ctx, cascades, os.path.splitext(opts["file"])[0] + "_cascade.json")


def _out_restitution_r(ctx, deps, *, key, opts):
    from dynsys.explore import restitution_plots

    ctx.save_figure(opts["file"], f"attractor over r at Γ = {opts['gamma']:g}",
             lambda: restitution_plots.r_diagram(deps[key], opts["gamma"]))


def _out_restitution_collapse(ctx, deps, *, key, opts):
    from dynsys.explore import restitution_plots

    cascades = deps[key]
    ctx.save_figure(opts["file"], "period-1 cascade against r, and the paper's r = 0 flip",
             lambda: restitution_plots.collapse(cascades))
    _write_restitution_tables(ctx, cascades, os.path.splitext(opts["file"])[0] + ".json")


# -----------------------------------------------------------------------------
# planner
# -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, kw_only=True)
class SceneReport:
    """What :meth:`Plan.run` did.

    Attributes
    ----------
    files : list of (path, description)
    counts : dict
        Node kind -> number of executions (``"sweep"``, ``"orbits"``, ...,
        ``"out:<kind>"``).
    work : dict
        Work units: ``lane_sweeps``, ``impacts``, ``orbit_solves`` (each computes
        Floquet multipliers), ``thermal_cycles``, ``dense_trajectories``,
        ``engine_runs``, ``cascades``, ``family_graphs``.
    timings : dict
        Node -> wall time, s.
    notes : list of str
        Things that could not be produced and why.
    elapsed_s : float
    out_dir : str
    results : dict
        Node -> its result (sweeps, orbit rows, picks, ...), for use from Python.
    report : str
        Path of the HTML report of the run (:mod:`dynsys.explore.report`; "" if
        none was written).
    status : Status
        ``COMPLETED``; ``TIME_LIMIT`` (the budget ``max_seconds`` ended the run: the
        outputs finished are written, a sweep's finished chunks are kept for
        ``--resume``, the notes say what was not run); ``PARTIAL`` (a computation
        failed, the independent outputs were written); ``FAILED`` (nothing could be
        written).
    """

    files: list
    counts: dict
    work: dict
    timings: dict
    notes: list
    elapsed_s: float
    out_dir: str
    results: dict = dataclasses.field(default_factory=dict, repr=False)
    replaced: list = dataclasses.field(default_factory=list)
    failures: list = dataclasses.field(default_factory=list)
    report: str = ""
    status: Status = Status.COMPLETED

    def __post_init__(self):
        object.__setattr__(self, "status", Status(self.status))

    @property
    def ok(self) -> bool:
        """Every computation succeeded and every output was written (:attr:`Status.COMPLETED`)."""
        return self.status == Status.COMPLETED and not self.failures

    def __repr__(self) -> str:
        extra = f", {len(self.failures)} failed" if self.failures else ""
        return (f"SceneReport(status={self.status!s}, {len(self.files) + bool(self.report)} files in "
                f"{self.out_dir!r}, {sum(self.counts.values())} computations, {len(self.notes)} notes{extra}, "
                f"elapsed {self.elapsed_s:.3g} s)")

    def summary(self) -> str:
        n = len(self.files) + (1 if self.report else 0)
        lines = [f"wrote {n} file{'s' if n != 1 else ''} to {self.out_dir} in {self.elapsed_s:.1f} s"
                 f" (status {self.status}):"]
        for p, what in self.files:
            lines.append(f"  {p}  —  {what}" + ("  (replaced the previous file)" if p in self.replaced else ""))
        if self.report:
            lines.append(f"  {self.report}  —  HTML report of this run (one file, open in a browser)")
        for n in self.notes:
            lines.append(f"  note: {n}")
        for n in self.failures:
            lines.append(f"  FAILED: {n}")
        return "\n".join(lines)


def _node_layer(ctx, deps, *, resolution, n_grains, e, cycles, transient_cycles, seeds, restitution, contact_time,
                spread):
    """The layer itself over the scene's Γ grid (:func:`dynsys.explore.layer_sweeps.layer_sweep`), resumable."""
    import shutil

    from dynsys.explore.layer_sweeps import layer_sweep

    sc = ctx.scene
    node = ("layer", resolution, n_grains, e, cycles, transient_cycles, seeds, restitution, contact_time, spread)
    store = _store_path(ctx, node)
    fresh = not os.path.exists(os.path.join(store, "manifest.json"))
    if not fresh and not ctx.resume:
        raise ParameterError("--resume", False,
                             f"an interrupted run left layer chunks in {store}: run again with --resume "
                             "(API: resume=True) to continue it, or remove that folder to start again")
    res = layer_sweep(sc.grid(resolution), n_grains=n_grains, e=e, seeds=seeds, executor=ctx.executor,
                      workers=_workers(ctx), progress=ctx.progress, store=store, resume=ctx.resume, cycles=cycles,
                      transient_cycles=transient_cycles, restitution=restitution, contact_time=contact_time,
                      spread=spread, lam=sc.grains.lam, m=sc.grains.m, frequency_hz=sc.drive_kw["frequency_hz"],
                      g=sc.drive_kw["g"])
    ctx.work["layer_runs"] += int(res.scalars[..., 0].size)
    if res.status != Status.COMPLETED:
        ctx.failures.append(f"layer sweep: {res.status}: {res.message}")
    shutil.rmtree(store, ignore_errors=True)  # the figure and table below hold the result
    with contextlib.suppress(OSError):
        os.rmdir(os.path.dirname(store))
    return res


def _out_layer(ctx, deps, *, key, opts):
    from dynsys.explore import plot
    from dynsys.explore.layer_sweeps import LAYER_SCALARS

    sw = deps[key[0]]
    ball = deps[key[1]]["rows"] if len(key) > 1 else []
    ctx.save_figure(opts["file"], "the layer itself (1-D column) beside the ball: P and E₀ vs Γ",
             lambda: plot.layer_energy(sw, ball))
    cols = [k for k in LAYER_SCALARS if k != "status"]
    lines = ["gamma,n_grains,e,seed,status," + ",".join(cols)]
    st = sw.statuses()
    for i, g in enumerate(sw.gamma):
        for j, n in enumerate(sw.n_grains):
            for m, e in enumerate(sw.e):
                for r in sw.seed:
                    vals = ",".join(repr(float(sw.get(c)[i, j, m, r])) for c in cols)
                    lines.append(f"{float(g)!r},{int(n)},{float(e)!r},{int(r)},{st[i, j, m, r].value},{vals}")
    ctx.save_text(os.path.splitext(opts["file"])[0] + ".csv",
                  "layer runs per (Γ, N, e, seed): powers per grain ((g/ω)²/rad, W), temperature ((g/ω)², J), "
                  "period, counts", "\n".join(lines) + "\n")


_COMPUTE = {
    "sweep": _node_sweep,
    "orbits": _node_orbits,
    "energy": _node_energy,
    "case_picks": _node_case_picks,
    "trajectories": _node_trajectories,
    "trajectories_at": _node_trajectories_at,
    "return_map": _node_return_map,
    "impacts": _node_impacts,
    "cascades": _node_cascades,
    "family_graph": _node_family_graph,
    "restitution_cascades": _node_restitution_cascades,
    "restitution_diagram": _node_restitution_diagram,
    "layer": _node_layer,
    "attractors": _node_attractors,
    "follow": _node_follow,
    "basins": _node_basins,
    "branches": _node_branches,
    "chart": _node_chart,
}

_OUTPUT_FN = {
    "bifurcation": _out_bifurcation,
    "trajectories": _out_trajectories,
    "classification": _out_classification,
    "energy": _out_energy,
    "stability": _out_stability,
    "return_map": _out_return_map,
    "impacts": _out_impacts,
    "cascade": _out_cascade,
    "family_graph": _out_family_graph,
    "restitution_gamma": _out_restitution_gamma,
    "restitution_r": _out_restitution_r,
    "restitution_collapse": _out_restitution_collapse,
    "layer": _out_layer,
    "attractors": _out_attractors,
    "basins": _out_basins,
    "branches": _out_branches,
    "chart": _out_chart,
}


class Plan:
    """A DAG of computations for a scene (``networkx.DiGraph``).

    Nodes are tuples: computations ``(kind, *params)`` with attributes
    ``fn`` and ``kw``, and outputs ``("out", kind)``.  An edge ``a -> b`` means
    b needs a's result.  Build with :func:`build_plan`; only nodes some output
    needs are present, and equal computations requested by two outputs are one
    node.
    """

    def __init__(self, scene: Scene):
        self.scene = scene
        self.graph = nx.DiGraph()

    def _add(self, node, fn, kw, deps=()):
        if node not in self.graph:
            self.graph.add_node(node, fn=fn, kw=kw)
        for d in deps:
            self.graph.add_edge(d, node)
        return node

    def computations(self) -> list:
        """Computation nodes in execution order."""
        return [n for n in nx.topological_sort(self.graph) if n[0] != "out"]

    def run(self, out_dir: str = ".", *, executor=None, workers: int | None = None,
            progress: bool | None = None, resume: bool = False, out_argument: str = "out_dir",
            report: bool = True, max_seconds=None) -> SceneReport:
        """Execute the plan in topological order, write the outputs into ``out_dir``.

        Before any computation the plan's memory and Γ limits are checked
        (:meth:`check_limits`), the folder is created and proved writable, and a
        lock is taken on it (:class:`dynsys._io.FolderLock`: a second run into the
        same folder is refused).  Policy for an existing folder: files this run
        writes replace their previous versions atomically (listed in
        ``SceneReport.replaced``); other files are left alone.

        Parameters
        ----------
        out_dir : str
            Folder for the files (created).
        executor : concurrent.futures-style executor, optional
            Runs the parallel parts (sweeps, orbit scans); default a process pool.
        workers : int, optional
            Processes of the default pool (default ``[run].workers`` or all cores).
        progress : bool, optional
            Progress bars (default: only on a terminal).
        resume : bool, default False
            Continue sweeps an interrupted run left in ``out_dir`` (their finished
            chunks are read back; the result equals an uninterrupted run bit for bit).
        out_argument : str
            Name of ``out_dir`` in error messages (``--out`` from the command line).
        report : bool, default True
            Also write ``out_dir/report.html`` (:mod:`dynsys.explore.report`).
        max_seconds : float, Budget or None, default None
            Wall-clock budget of the whole run (:mod:`dynsys._budget`; None: no
            limit while running).  Every computation is checked against it before
            the run starts (:meth:`check_limits`); when it expires the run stops,
            writes the outputs already finished and the report, keeps a sweep's
            finished chunks in ``out_dir/.dynsys-chunks`` and returns with status
            ``TIME_LIMIT`` (``resume=True`` continues).

        Raises
        ------
        ParameterError
            Limits exceeded, folder not writable or locked by another run.
        dynsys._io.OutputError
            An output could not be written (full disk, folder made read-only):
            names the folder, the file and the outputs finished before it (every
            file is written atomically: nothing half-written is left).
        dynsys._interrupt.Interrupted
            On SIGINT/SIGTERM; its notes list what was finished and written.
        """
        from dynsys._budget import OutOfTime, as_budget
        from dynsys._interrupt import interrupted
        from dynsys._io import WRITE_ERRNOS, FolderLock, OutputError, check_writable_folder, remove_temporaries

        budget = as_budget(max_seconds)
        self.check_limits(budget=budget)
        check_writable_folder(out_argument, out_dir)
        ctx = _Ctx(self.scene, out_dir, executor, workers, progress, budget)
        ctx.resume = bool(resume)
        results: dict = {}
        counts = collections.Counter()
        timings = {}
        t_all = _time.perf_counter()
        with FolderLock(out_argument, out_dir, what=f"scene {self.scene.source}") as lock:
            if lock.stale:
                ctx.notes.append(f"took over a stale lock of pid {lock.stale.get('pid')} (no longer running)")
            remove_temporaries(out_dir)  # left by a killed run (the lock says none is running)
            failed: set = set()
            node = None
            status = Status.COMPLETED

            def kept_chunks():
                return any(n[0] == "sweep" and os.path.isdir(_store_path(ctx, n)) for n in self.graph
                           if n not in results)

            def output_error(exc, where):
                name = exc.filename or where
                return OutputError(exc.errno, exc.strerror or str(exc), folder=os.path.abspath(out_dir),
                                   file=os.fspath(name), written=[p for p, _ in ctx.files])

            try:
                # an output is written as soon as its computations are done, so that an
                # interrupt or the budget keeps every file whose inputs were finished
                for node in nx.lexicographical_topological_sort(self.graph, key=_outputs_first):
                    a = self.graph.nodes[node]
                    preds = list(self.graph.predecessors(node))
                    if any(d in failed for d in preds):
                        failed.add(node)
                        continue
                    if budget.expired():
                        raise OutOfTime(budget)
                    if node[0] == "out" and budget.remaining() < _output_reserve(node[1]):
                        # drawing a figure cannot be stopped part-way: not started this close to the end
                        raise OutOfTime(budget, [f"output {node[1]} not started: it needs about "
                                                 f"{_output_reserve(node[1]):g} s, {budget.remaining():.2g} s "
                                                 f"were left"])
                    deps = {d: results[d] for d in preds}
                    t0 = _time.perf_counter()
                    try:
                        results[node] = a["fn"](ctx, deps, **a["kw"])
                    except (ParameterError, OutOfTime, OutputError):
                        raise
                    except OSError as exc:
                        if exc.errno in WRITE_ERRNOS:  # the folder, not the computation: stop here
                            raise output_error(exc, _node_name(node)) from None
                        failed.add(node)
                        ctx.failures.append(f"{_node_name(node)}: {type(exc).__name__}: {exc}")
                        continue
                    except Exception as exc:  # one failed computation does not stop the independent ones
                        failed.add(node)
                        ctx.failures.append(f"{_node_name(node)}: {type(exc).__name__}: {exc}")
                        continue
                    timings[node] = _time.perf_counter() - t0
                    counts["out:" + node[1] if node[0] == "out" else node[0]] += 1
            except OutOfTime as exc:
                status = Status.TIME_LIMIT
                not_run = [_node_name(n) for n in self.graph if n not in results and n not in failed and n != node]
                ctx.notes.extend(exc.notes)
                ctx.notes.append(f"{budget.message()} during {_node_name(node)} (stopped); "
                                 f"not run: {', '.join(not_run) or 'nothing'}"
                                 + ("; the finished sweep chunks are kept: run again with --resume to continue"
                                    if kept_chunks() else ""))
            except KeyboardInterrupt as exc:
                from dynsys.explore.sweeps import RESUME_NOTE

                done = [_node_name(n) for n in results]
                note = (f"scene interrupted during {_node_name(node)}; finished: {', '.join(done) or 'nothing'}; "
                        f"files written: {', '.join(os.path.basename(p) for p, _ in ctx.files) or 'none'}")
                if kept_chunks():
                    note += "; finished sweep chunks are kept: run again with --resume (API: resume=True) to continue"
                exc = interrupted(exc)
                exc.notes = [n.replace(f"; {RESUME_NOTE}", "") for n in exc.notes]  # said once, below, for --resume
                raise interrupted(exc, note) from None
            if status == Status.COMPLETED and ctx.failures:
                status = Status.PARTIAL if ctx.files else Status.FAILED
            rep = SceneReport(files=ctx.files, counts=dict(counts), work=dict(ctx.work), timings=timings,
                              notes=ctx.notes, elapsed_s=_time.perf_counter() - t_all, out_dir=out_dir,
                              results={n: r for n, r in results.items() if n[0] != "out"},
                              replaced=ctx.replaced, failures=ctx.failures, status=status)
            if report:  # the HTML report of everything above (explore/report.py), written atomically
                from dynsys.explore.report import report_data, write_report

                path = os.path.join(out_dir, REPORT_NAME)
                existed = os.path.exists(path)
                try:
                    written = write_report(report_data(self, rep), path)
                except OSError as exc:
                    if exc.errno in WRITE_ERRNOS:
                        raise output_error(exc, path) from None
                    raise
                if existed:
                    ctx.replaced.append(path)
                rep = dataclasses.replace(rep, report=written, elapsed_s=_time.perf_counter() - t_all)
        return rep

    def memory_estimate(self) -> dict:
        """Bytes each computation of the plan will hold at its peak: ``{node name: bytes}``.

        A sweep holds its arrays (:func:`dynsys.explore.sweeps.sweep_memory`); its
        figure computes the plotted quantity over every recorded impact (three
        float64 temporaries: cos, Γ cos, the selection) and hands matplotlib x
        and y of every plotted point (float64, copied twice on the way to the
        Agg path: :data:`FIG_BYTES_PER_POINT`).  Orbit scans hold the Γ grid
        and one row per Γ (:data:`ORBIT_ROW_BYTES`).  Engine runs (impacts,
        trajectories) hold their log (:data:`dynsys._limits.RECORD_BYTES_PER_IMPACT`
        per impact), the impacts output its JSON (:data:`IMPACT_JSON_BYTES`), the
        trajectories their samples (:data:`SAMPLE_BYTES`); a return map its lanes.
        ``studies/bench/bench_memory.py`` compares these with measured peaks.
        """
        out = {}
        for node in self.graph:
            cost = self._cost(node)
            if cost is not None and cost["bytes"]:
                out[_node_name(node)] = cost["bytes"]
        return out

    def _cost(self, node) -> dict | None:
        """What a computation will do, estimated before it runs (worst case over what it may meet):
        ``argument`` and ``value`` (the input that sets its length, as the scene names it),
        ``engine``, ``impacts`` (computed; divided among the workers where it runs on a pool),
        ``bytes`` (held at its peak), ``what``.  None for computations without a length of
        their own (cascade tables and the family graph are bounded inside dynsys.orbits)."""
        from dynsys._limits import RECORD_BYTES_PER_IMPACT, cycles_needed, orbit_search_impacts
        from dynsys.explore.sweeps import available_workers, sweep_memory
        from dynsys.orbits.returnmap import MAX_PERIOD_LIMIT, TRANSIENT
        from dynsys.physics.energy import FALLBACK_IMPACTS, FALLBACK_TRANSIENT

        sc = self.scene
        kw = self.graph.nodes[node]["kw"]
        kind = node[0]
        nw = sc.run["workers"] or available_workers()
        gmax = sc.gamma["max"]
        if kind == "sweep":
            n, m, t = int(kw["resolution"]), int(kw["impacts"]), int(kw["transient"])
            pts = m
            if ("out", "bifurcation") in self.graph.successors(node):
                pts = sc.outputs["bifurcation"]["points"] or m
            held = sweep_memory(n, m) + n * m * 3 * 8 + n * min(pts, m) * FIG_BYTES_PER_POINT
            lanes = kw["method"] == "lanes"
            if not lanes:
                held += min(nw, n) * (m + t) * RECORD_BYTES_PER_IMPACT
            # name the largest of the three factors of its length
            arg, val = max(((self._resolution_key(node), n), ("run.impacts", m), ("run.transient", t)),
                           key=lambda kv: kv[1])
            return {"argument": arg, "value": val, "engine": "lanes" if lanes else "heyoka",
                    "impacts": n * (m + t) / min(nw, n), "bytes": held, "what": f"a sweep of {n} Γ"}
        if kind == "orbits":
            n = int(kw["resolution"])
            per = orbit_search_impacts(MAX_PERIOD_LIMIT, TRANSIENT)
            return {"argument": self._resolution_key(node), "value": n, "engine": "kernel",
                    "impacts": n * per / min(nw, n), "bytes": n * (8 + ORBIT_ROW_BYTES),
                    "what": f"an orbit scan of {n} Γ"}
        if kind == "energy":
            n = int(kw["resolution"])
            per = FALLBACK_IMPACTS + FALLBACK_TRANSIENT
            return {"argument": self._resolution_key(node), "value": n, "engine": "kernel",
                    "impacts": n * per / min(nw, n), "bytes": min(nw, n) * per * RECORD_BYTES_PER_IMPACT,
                    "what": f"P and E₀ at {n} Γ (a time-average run where no orbit converged)"}
        if kind in ("trajectories", "trajectories_at"):
            gs = kw.get("gammas") or (gmax,) * len(kw["cases"])
            cyc, spc = int(kw["cycles"]), int(kw["samples_per_cycle"])
            # at most one impact per plate cycle (one take-off window per cycle), period <= MAX_PERIOD_LIMIT;
            # an orbit that did not converge is drawn with 4 impacts per cycle shown (scenes._node_trajectories_at)
            n = 4 * max(cyc, 2 * MAX_PERIOD_LIMIT) + 2 * MAX_PERIOD_LIMIT + 4
            samples = max(spc * cycles_needed(g, n) for g in gs)
            return {"argument": "outputs.trajectories.cycles", "value": cyc, "engine": "heyoka",
                    "impacts": len(gs) * (n + TRAJECTORY_TRANSIENT),
                    "bytes": (n + TRAJECTORY_TRANSIENT) * RECORD_BYTES_PER_IMPACT + samples * SAMPLE_BYTES,
                    "what": f"dense trajectories at {len(gs)} Γ, {spc} samples per cycle"}
        if kind == "impacts":
            gs, m, t = kw["gammas"], int(kw["impacts"]), int(kw["transient"])
            arg = "outputs.impacts.transient" if t > m else "outputs.impacts.impacts"
            return {"argument": arg, "value": t if t > m else m, "engine": "heyoka", "impacts": len(gs) * (m + t),
                    "bytes": (m + t) * RECORD_BYTES_PER_IMPACT + len(gs) * m * IMPACT_JSON_BYTES,
                    "what": f"impact records at {len(gs)} Γ and their JSON"}
        if kind == "return_map":
            gs, m, t = kw["gammas"], int(kw["impacts"]), int(kw["transient"])
            arg = "outputs.return_map.transient" if t > m else "outputs.return_map.impacts"
            return {"argument": arg, "value": t if t > m else m, "engine": "lanes", "impacts": len(gs) * (m + t),
                    "bytes": sweep_memory(len(gs), m) + len(gs) * m * FIG_BYTES_PER_POINT,
                    "what": f"return maps at {len(gs)} Γ"}
        if kind == "restitution_diagram":
            n, t, k = int(kw["resolution"]), int(kw["transient"]), int(kw["keep"])
            which = "restitution_gamma" if kw["path"] == "gamma" else "restitution_r"
            arg, val = (f"outputs.{which}.transient", t) if t > k else (f"outputs.{which}.keep", k)
            return {"argument": arg, "value": val, "engine": "kernel", "impacts": n * (t + k),
                    "bytes": n * k * (16 + FIG_BYTES_PER_POINT), "what": f"an attractor diagram of {n} points"}
        if kind == "attractors":
            from dynsys.orbits.attractors import census_memory

            n, steps = int(kw["resolution"]), int(kw["steps"])
            ng = max(1, len(kw["gammas"]))
            return {"argument": "outputs.attractors.resolution", "value": n, "engine": "kernel",
                    "impacts": ng * n * n * steps, "bytes": census_memory(n * n),
                    "what": f"censuses of {n}×{n} starts at {ng} Γ"}
        if kind == "basins":
            from dynsys.explore.basins import DEFAULT_CHUNK_SIZE, basin_memory

            n, m = kw["resolution"]
            steps = int(kw["steps"])
            return {"argument": "outputs.basins.resolution", "value": n * m, "engine": "kernel",
                    "impacts": n * m * steps / min(nw, n * m), "bytes": basin_memory(n * m, DEFAULT_CHUNK_SIZE, nw),
                    "what": f"a basin image of {n}×{m} pixels"}
        if kind == "branches":
            from dynsys.orbits.attractors import CENSUS_STEPS, census_memory
            from dynsys.orbits.continuation import ContinuationParameters

            # the census (n² starts × CENSUS_STEPS), then at most FOLLOW_BRANCHES_BOUND branches, each
            # at most max_steps points per direction, each point's Newton iterations one period of map steps
            # (period <= BRANCH_PERIOD_BOUND impacts), held as BRANCH_POINT_BYTES per point
            n, cp = int(kw["starts"]), ContinuationParameters()
            points = FOLLOW_BRANCHES_BOUND * 2 * cp.max_steps
            return {"argument": "outputs.branches.starts", "value": n, "engine": "kernel",
                    "impacts": n * n * CENSUS_STEPS + points * (cp.newton_max_iter + 1) * BRANCH_PERIOD_BOUND,
                    "bytes": census_memory(n * n) + points * BRANCH_POINT_BYTES,
                    "what": f"a census of {n}×{n} starts and its branches continued in Γ"}
        if kind == "chart":
            from dynsys.orbits.continuation import ContinuationParameters

            # the seed cascade, the loci (one fold, log2(max_period) + 1 flips) and 2 boundary branches per
            # grid r: each at most max_steps points of (newton_max_iter + 1) corrections of one period;
            # only the loci are held (a boundary task returns its end point, not its branch)
            cp, nb, mp = ContinuationParameters(), int(kw["boundary_points"]), int(kw["max_period"])
            loci = 2 + mp.bit_length()
            curves = loci + 2 * nb
            points = curves * 2 * cp.max_steps
            return {"argument": "outputs.chart.boundary_points", "value": nb, "engine": "kernel",
                    "impacts": points * (cp.newton_max_iter + 1) * 2 * mp / min(nw, curves),
                    "bytes": loci * 2 * cp.max_steps * BRANCH_POINT_BYTES,
                    "what": f"the (Γ, r) chart: {curves} loci and boundary branches, periods up to {2 * mp}"}
        if kind == "follow":
            from dynsys.orbits.attractors import census_memory

            # two censuses of 16×16 starts (hysteresis_diagram's default), then every attractor found
            # (at most a few; FOLLOW_BRANCHES_BOUND) followed over the path with 300 + 120 steps per Γ
            n = int(kw["resolution"])
            return {"argument": "gamma.resolution", "value": n, "engine": "kernel",
                    "impacts": 2 * 256 * 500 + FOLLOW_BRANCHES_BOUND * n * (300 + 120),
                    "bytes": census_memory(256) + FOLLOW_BRANCHES_BOUND * n * 120 * 24,
                    "what": f"every attractor followed over {n} Γ, up and down"}
        return None

    def _resolution_key(self, node) -> str:
        """The scene key that set a computation's Γ resolution: ``gamma.resolution``, or the
        ``outputs.<kind>.resolution`` (``scan_resolution``) of an output that needs it."""
        res = self.graph.nodes[node]["kw"].get("resolution")
        if res == self.scene.gamma["resolution"]:
            return "gamma.resolution"
        for kind, o in self.scene.outputs.items():
            for key in ("resolution", "scan_resolution"):
                if o.get(key) == res:
                    return f"outputs.{kind}.{key}"
        return "gamma.resolution"  # pragma: no cover - every resolution comes from one of these

    def check_limits(self, *, budget=None) -> None:
        """Refuse, before computing, a plan that cannot fit in memory or time, or asks an engine for a Γ it cannot serve.

        Memory: the sum of :meth:`memory_estimate` (the computations' results are
        held until the run ends).  Time: every computation's impacts
        (``Plan._cost``) at the floor :data:`dynsys._limits.MIN_SECONDS_PER_IMPACT`,
        one by one and all together, against ``budget`` (:mod:`dynsys._budget`;
        None: a day, :data:`dynsys._limits.UNBUDGETED_SECONDS`).  Every error names
        the scene key that sets the length (``outputs.impacts.impacts``,
        ``gamma.resolution``, ...).
        """
        from dynsys._limits import (MIN_SECONDS_PER_IMPACT, check_engine_gamma, check_memory, check_run_length,
                                    format_bytes)
        from dynsys.orbits.returnmap import MAX_PERIOD, TRANSIENT
        from dynsys.physics.energy import FALLBACK_IMPACTS, FALLBACK_TRANSIENT

        sc = self.scene
        gmax = sc.gamma["max"]
        orbit_impacts = TRANSIENT + 2 * (MAX_PERIOD + 1) + 8
        for node in self.graph:  # Γ first: a Γ no engine serves is the first thing to fix
            kw = self.graph.nodes[node]["kw"]
            if node[0] == "sweep":
                check_engine_gamma("gamma.max", gmax, "lanes" if kw["method"] == "lanes" else "heyoka")
            elif node[0] == "orbits":
                check_engine_gamma("gamma.max", gmax, "kernel", orbit_impacts,
                                   impacts_argument="the orbit search's transient")
            elif node[0] == "energy":
                check_engine_gamma("gamma.max", gmax, "heyoka", orbit_impacts + FALLBACK_IMPACTS + FALLBACK_TRANSIENT,
                                   impacts_argument="the energy fallback run")
            elif node[0] in ("impacts", "return_map"):
                for g in kw["gammas"]:
                    check_engine_gamma(f"outputs.{node[0]}.gammas", g, "lanes" if node[0] == "return_map" else "heyoka")
            elif node[0] in ("attractors", "basins", "follow"):
                from dynsys.step.limits import check_kernel_gamma

                for g in kw.get("gammas", ()) or (kw.get("gamma") or kw.get("hi"),):
                    check_kernel_gamma(f"outputs.{'attractors' if node[0] == 'follow' else node[0]}.gamma", g)
            elif node[0] == "branches":
                from dynsys.step.limits import check_kernel_gamma

                check_kernel_gamma("outputs.branches.range", kw["hi"])
            elif node[0] == "trajectories_at":
                for g in kw["gammas"]:
                    check_engine_gamma("outputs.trajectories.gammas", g, "heyoka", orbit_impacts + TRAJECTORY_TRANSIENT,
                                       impacts_argument="the orbit search and trajectory transient")
            elif node[0] == "trajectories":
                check_engine_gamma("gamma.max", gmax, "heyoka", orbit_impacts + TRAJECTORY_TRANSIENT,
                                   impacts_argument="the trajectory transient")
        costs = {n: c for n in self.graph if (c := self._cost(n)) is not None}
        for n, c in costs.items():  # each one alone: the error names its own key
            check_run_length(c["argument"], c["value"], engine=c["engine"], impacts=c["impacts"],
                             records=c["bytes"], record_bytes=1, budget=budget, what=c["what"])
        if costs:
            total = sum(c["bytes"] for c in costs.values())
            big = max(costs, key=lambda n: costs[n]["bytes"])
            check_memory(costs[big]["argument"], costs[big]["value"], total,
                         f"the whole scene; largest part: {_node_name(big)}, {format_bytes(costs[big]['bytes'])}")
            seconds = {n: c["impacts"] * MIN_SECONDS_PER_IMPACT[c["engine"]] for n, c in costs.items()}
            slow = max(seconds, key=seconds.get)
            c = costs[slow]
            check_run_length(c["argument"], c["value"], engine=c["engine"],
                             impacts=sum(seconds.values()) / MIN_SECONDS_PER_IMPACT[c["engine"]], budget=budget,
                             what="the whole scene")


FOLLOW_BRANCHES_BOUND = 16
"""Branches the run-length estimate of ``[outputs.attractors] follow = true`` allows for (the
attractors of the path's two ends; the censuses of docs/attractors.md find at most 5)."""

BRANCH_PERIOD_BOUND = 16
"""Map steps per Newton correction the run-length estimate of ``[outputs.branches]`` allows for
(the period of the orbits a census finds; dynsys.orbits.attractors' rings hold at most 64)."""

BRANCH_POINT_BYTES = 1_000
"""Bytes per continuation point of a branch (state, parameter, multipliers, test functions,
impact phases and velocities of one period, and their JSON)."""

FIG_BYTES_PER_POINT = 6 * 8
"""Bytes matplotlib holds per point of a bifurcation figure: x and y (float64), the
masked copies and the Agg path (see :meth:`Plan.memory_estimate`)."""

IMPACT_JSON_BYTES = 1_000
"""Bytes per recorded impact while ``impacts.json`` is made: the records' lists of Python
floats (11 fields × ~32 B) and the JSON text (~11 × 22 characters), with their copies."""

SAMPLE_BYTES = 100
"""Bytes per sample of a dense trajectory: six float64 arrays, a mask and the segment's
evaluation (``dynsys.engines.heyoka._sample_dense``)."""

ORBIT_ROW_BYTES = 70_000
"""Bytes of one row of an orbit scan (the PeriodicOrbit with its impact records,
multipliers and messages, its classification): 67 kB held per row, measured with
``tracemalloc`` over 60 rows across Γ in [1.2, 7.8] (``docs/limits.md``)."""


FIGURE_RESERVE_S: float = 2.0
"""Seconds of the budget an output that draws a figure needs left to be started: matplotlib's
import and one figure take ~0.5-1.5 s on the reference machine (several times that under
load), and cannot be stopped part-way.  Text outputs (tables, JSON) need none."""


def _output_reserve(kind: str) -> float:
    return FIGURE_RESERVE_S if set(_SUFFIXES[kind]) & set(_FIGURE) or kind == "cascade" else 0.0


def _outputs_first(node) -> str:
    """Sort key among nodes ready to run: outputs first, then computations (stable by name)."""
    return ("0" if node[0] == "out" else "1") + repr(node)


def _node_name(node) -> str:
    if node is None:
        return "start"
    if node[0] == "out":
        return f"output {node[1]}"
    return node[0] + ("(" + ", ".join(str(x) for x in node[1:]) + ")" if len(node) > 1 else "")


def build_plan(scene: Scene) -> Plan:
    """The minimal DAG of computations for the scene's requested outputs."""
    plan = Plan(scene)
    run = scene.run
    res0 = scene.gamma["resolution"]
    E = _eff_suffix(scene.effects)  # two scenes with different effects share no node (nor chunk store)

    def orbits(resolution):
        r = resolution or res0
        return plan._add(("orbits", r) + E, _node_orbits, {"resolution": r})

    for kind, o in scene.outputs.items():
        out = ("out", kind)
        if kind == "bifurcation":
            r = o["resolution"] or res0
            dep = plan._add(("sweep", r, run["impacts"], run["transient"], run["method"]) + E, _node_sweep,
                            {"resolution": r, "impacts": run["impacts"], "transient": run["transient"],
                             "method": run["method"], "chunk_size": run["chunk_size"]})
        elif kind in ("classification", "stability"):
            dep = orbits(o["resolution"])
        elif kind == "energy":
            r = o["resolution"] or res0
            model = o["energy_model"] or scene.energy_model  # '' means [system].energy_model: say which
            dep = plan._add(("energy", r, model) + E, _node_energy, {"resolution": r, "energy_model": model}, [orbits(r)])
        elif kind == "trajectories" and o["gammas"]:
            gs = tuple(o["gammas"])
            dep = plan._add(("trajectories_at", gs, o["cycles"], o["samples_per_cycle"]) + E, _node_trajectories_at,
                            {"gammas": gs, "cycles": o["cycles"], "samples_per_cycle": o["samples_per_cycle"]})
        elif kind == "trajectories":
            r = o["scan_resolution"] or res0
            picks = plan._add(("case_picks", r) + E, _node_case_picks, {"resolution": r}, [orbits(r)])
            dep = plan._add(("trajectories", r, tuple(o["cases"]), o["cycles"], o["samples_per_cycle"]) + E,
                            _node_trajectories, {"resolution": r, "cases": tuple(o["cases"]),
                                                 "cycles": o["cycles"], "samples_per_cycle": o["samples_per_cycle"]},
                            [picks])
        elif kind == "return_map":
            dep = plan._add(("return_map", tuple(o["gammas"]), o["impacts"], o["transient"]) + E, _node_return_map,
                            {"gammas": tuple(o["gammas"]), "impacts": o["impacts"], "transient": o["transient"]})
        elif kind == "impacts":
            dep = plan._add(("impacts", tuple(o["gammas"]), o["impacts"], o["transient"]) + E, _node_impacts,
                            {"gammas": tuple(o["gammas"]), "impacts": o["impacts"], "transient": o["transient"]})
        elif kind == "cascade":
            bands = tuple(o["bands"])
            dep = plan._add(("cascades", bands) + E, _node_cascades, {"bands": bands})
        elif kind == "family_graph":
            bands = tuple(o["bands"])
            c = plan._add(("cascades", bands) + E, _node_cascades, {"bands": bands})
            dep = plan._add(("family_graph", bands) + E, _node_family_graph, {"bands": bands}, [c])
        elif kind == "restitution_gamma":
            r = scene.effects.restitution
            res = o["resolution"] or res0
            kw = {"path": "gamma", "gamma": None, "r": r, "lo": scene.gamma["min"], "hi": scene.gamma["max"],
                  "resolution": res, "transient": o["transient"], "keep": o["keep"]}
            d = plan._add(("restitution_diagram", *kw.values()), _node_restitution_diagram, kw)
            c = plan._add(("restitution_cascades", (r,)), _node_restitution_cascades, {"restitutions": (r,)})
            plan._add(out, _OUTPUT_FN[kind], {"key": (d, c), "opts": o}, [d, c])
            continue
        elif kind == "restitution_r":
            kw = {"path": "r", "gamma": o["gamma"], "r": None, "lo": o["r_min"], "hi": o["r_max"],
                  "resolution": o["resolution"], "transient": o["transient"], "keep": o["keep"]}
            dep = plan._add(("restitution_diagram", *kw.values()), _node_restitution_diagram, kw)
        elif kind == "layer":
            r = o["resolution"] or res0
            es = tuple(float(x) for x in (o["e"] or [scene.grains.e]))
            kw = {"resolution": r, "n_grains": tuple(o["n_grains"]), "e": es, "cycles": o["cycles"],
                  "transient_cycles": o["transient_cycles"], "seeds": o["seeds"],
                  "restitution": float(o["restitution"]), "contact_time": float(o["contact_time_s"]),
                  "spread": float(o["spread_m_s"])}
            d = plan._add(("layer", *kw.values()), _node_layer, kw)
            ball = plan._add(("energy", r, ""), _node_energy, {"resolution": r, "energy_model": ""}, [orbits(r)])
            plan._add(out, _OUTPUT_FN[kind], {"key": (d, ball), "opts": o}, [d, ball])
            continue
        elif kind == "restitution_collapse":
            rs = tuple(float(x) for x in o["restitutions"])
            dep = plan._add(("restitution_cascades", rs), _node_restitution_cascades, {"restitutions": rs})
        elif kind == "attractors":
            r = scene.effects.restitution
            kw = {"gammas": tuple(o["gammas"]), "resolution": o["resolution"], "steps": o["steps"], "r": r}
            c = plan._add(("attractors", *kw.values()), _node_attractors, kw)
            deps = [c]
            if o["follow"]:
                fk = {"lo": scene.gamma["min"], "hi": scene.gamma["max"], "resolution": res0, "r": r}
                deps.append(plan._add(("follow", *fk.values()), _node_follow, fk))
            plan._add(out, _OUTPUT_FN[kind], {"key": tuple(deps), "opts": o}, deps)
            continue
        elif kind == "basins":
            kw = {"gamma": o["gamma"], "phase": tuple(o["phase"]), "velocity": tuple(o["velocity"]),
                  "resolution": tuple(o["resolution"]), "steps": o["steps"], "r": scene.effects.restitution}
            dep = plan._add(("basins", *kw.values()), _node_basins, kw)
        elif kind == "branches":
            kw = {"gamma": o["gamma"], "lo": o["range"][0], "hi": o["range"][1], "starts": o["starts"],
                  "signature": o["signature"], "effects": _effects_key(scene.effects)}
            dep = plan._add(("branches", *kw.values()), _node_branches, kw)
        elif kind == "chart":
            kw = {"lo": o["restitution"][0], "hi": o["restitution"][1], "max_period": o["max_period"],
                  "boundary_points": o["boundary_points"], "seed_restitution": o["seed_restitution"]}
            dep = plan._add(("chart", *kw.values()), _node_chart, kw)
        else:  # pragma: no cover - the schema admits no other kind
            raise ParameterError("outputs", kind, "unknown output")
        plan._add(out, _OUTPUT_FN[kind], {"key": dep, "opts": o}, [dep])
    return plan


def run_scene(scene: Scene | str, out_dir: str, **run_kw) -> SceneReport:
    """Load (if a path), plan and run a scene; see :meth:`Plan.run` (``resume=True`` continues
    an interrupted run's sweeps)."""
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    return build_plan(scene).run(out_dir, **run_kw)
