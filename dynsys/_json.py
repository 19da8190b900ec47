"""The JSON the command line prints (``--json``) and writes (``--out FILE.json``): NaN and
infinities as null, objects indented, lists of numbers on one line.  Below both
:mod:`dynsys.cli` and :mod:`dynsys.commands` (which used to import it from the cli: an import
circle); ``dynsys.cli.emit_json`` and ``format_json`` are these."""

from __future__ import annotations

import json
import math
import sys

__all__ = ["emit_json", "format_json"]


def emit_json(obj) -> None:
    """Print one JSON document (NaN/inf become null) to stdout.

    Objects are indented; a list of numbers is written on one line (through the C
    encoder: 1e5 impact records in ~1 s instead of ~4 s, which a run stopped by its
    budget still has to print).
    """
    sys.stdout.write(format_json(obj))


def format_json(obj) -> str:
    """The JSON text :func:`emit_json` prints (and ``--out FILE.json`` writes), with its newline."""
    return _format(_clean(obj), 0) + "\n"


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
