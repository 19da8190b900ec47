"""The scene file: its sections, how it is parsed and validated (every error names the key and,
where it can be found, the line and column), and :class:`Scene`.  The ``[outputs.<kind>]``
tables are the output kinds' own (:mod:`dynsys.explore.scenes.registry`)."""

from __future__ import annotations

import dataclasses
import math
import os
import re
import tomllib
from importlib import resources
from typing import Mapping

import numpy as np

from dynsys._validate import ParameterError
from dynsys.config.effects import Drag, Effects
from dynsys.config.params import PAPER_FREQUENCY_HZ, PAPER_GRAINS, STANDARD_GRAVITY, Drive, Grains
from dynsys.explore.report import REPORT_FILE as REPORT_NAME
from dynsys.explore.scenes.base import _NUM, _Key, _gammas, _ge, _gt, _in, _unit_interval
from dynsys.explore.scenes.registry import OUTPUT_KINDS, OUTPUTS
from dynsys.explore.sweeps import SWEEP_ENGINES

__all__ = ["DEFAULT_SCENE", "Scene", "parse_scene", "load_scene", "default_scene_text", "output_files"]

DEFAULT_SCENE = "paper.toml"
"""Name of the embedded default scene (``dynsys/data/paper.toml``): Figs. 1-3 and the Case table."""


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
    "engine": _Key((str,), "", _in("", *SWEEP_ENGINES),
                   "how the sweep runs (dynsys.sweep's engine): kernel (the compiled lanes), heyoka (one run per Γ; "
                   "drag), cfunc or numpy (vectorised lanes of the paper's model)"),
    "method": _Key((str,), "lanes", _in("lanes", "engine"), "former name of engine: lanes = kernel, engine = heyoka"),
    "chunk_size": _Key((int,), 256, _ge(1), "Γ values per task"),
    "workers": _Key((int,), 0, _ge(0), "processes (0: all cores)"),
}


_EFFECTS = {
    "restitution": _Key(_NUM, 0.0, _unit_interval, "ball-plate restitution r (0: the paper)"),
    "drag": _Key((dict,), None, None, "air drag {law = 'linear'|'quadratic', coefficient = ...} (none: vacuum)"),
}


_RUN_METHODS = {"lanes": "kernel", "engine": "heyoka"}
"""The former ``[run] method`` values and the ``[run] engine`` each means (scene files keep working)."""


def _run_engine(ck, raw: dict, run: dict) -> dict:
    """``[run]`` with ``engine`` set: the one switch of the sweep (dynsys.explore.sweeps.SWEEP_ENGINES), from
    ``engine`` or the former ``method`` (``"lanes"``: kernel, ``"engine"``: heyoka); both given must agree."""
    run = dict(run)
    given = run["engine"]
    if "method" in raw:
        meant = _RUN_METHODS[run["method"]]
        if given and given != meant:
            ck.fail(("run", "method"), run["method"], f"means engine = {meant!r}, but run.engine = {given!r}: "
                    "give one of them (method is the former name)")
        given = meant
    run["engine"] = given or "kernel"
    run["method"] = "engine" if run["engine"] == "heyoka" else "lanes"  # the route, as the sweep records it
    return run


_RESERVED_NAMES = frozenset({REPORT_NAME})


def output_files(kind: str, file: str) -> list[str]:
    """Every file name an output of ``kind`` with ``file`` writes (the file, then its companions)."""
    stem = os.path.splitext(file)[0]
    return [file] + [stem + suf for suf in OUTPUTS[kind].derived]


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
    run = _run_engine(ck, data.get("run", {}), run)
    info = {"gamma": g, "value": g_value, "effects": effects, "run": run}
    outs_raw = data.get("outputs", {})
    if not isinstance(outs_raw, dict):
        ck.fail(("outputs",), outs_raw, "must be a table of [outputs.<kind>] tables")
    if not outs_raw:
        ck.fail(("outputs",), None, f"the scene requests no output; add one of [outputs.<kind>], kind in {list(OUTPUT_KINDS)}")
    outputs = {}
    for kind, opts in outs_raw.items():
        if kind not in OUTPUTS:
            ck.fail(("outputs", kind), opts, f"unknown output; allowed: {list(OUTPUT_KINDS)}")
        o = ck.table(opts, ("outputs", kind), OUTPUTS[kind].options)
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
        spec = OUTPUTS[kind]
        if spec.check is not None:  # the kind's own cross-key checks (its module)
            spec.check(ck, kind, o, opts, info)
        suffix = os.path.splitext(o["file"])[1].lower()
        if suffix not in OUTPUTS[kind].suffixes:
            ck.fail(("outputs", kind, "file"), o["file"],
                    f"unsupported suffix {suffix or '(none)'!r} for a {kind} output; use one of "
                    f"{list(OUTPUTS[kind].suffixes)}")
        if o["file"].startswith(".") or o["file"] in _RESERVED_NAMES:
            ck.fail(("outputs", kind, "file"), o["file"],
                    f"reserved name (hidden files and {sorted(_RESERVED_NAMES)} belong to the run)")
        outputs[kind] = o
    for kind in outputs:
        # nothing a scene does not ask for is computed, and nothing it asks for is ignored:
        # an output that cannot honour a selected effect is refused, not run without it
        extra = sorted(set(effects.selected) - OUTPUTS[kind].effects)
        if extra:
            why = OUTPUTS[kind].refused or "computes the paper's model (r = 0, no drag)"
            ck.fail(("outputs", kind), kind, f"{why} and cannot honour [effects] {', '.join(extra)}; remove the effect "
                    f"or the output (outputs that take it: "
                    f"{sorted(k for k, v in OUTPUTS.items() if set(extra) <= v.effects)})")
        if OUTPUTS[kind].check_run is not None:
            OUTPUTS[kind].check_run(ck, kind, outputs[kind], None, info)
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
