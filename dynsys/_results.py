"""Results as plain data, as xarray datasets and as figures: the one helper every result record uses.

A result record is a frozen dataclass (:class:`dynsys.RunResult`, :class:`dynsys.PeriodicOrbit`,
:class:`dynsys.CascadeTable`, ...).  Mixing in :class:`Result` gives it

* ``to_dict()`` / ``from_dict(d)``, inverses of each other: every field under its own name,
  encoded by :func:`encode` (arrays as nested lists, complex numbers as ``[re, im]``, enums as
  their values, tuples as lists, nested records as their own ``to_dict``, NaN kept as a float).
  ``from_dict`` decodes each field by its *spec* (:class:`Array`, :class:`Tuple`,
  :class:`Record`, :class:`Optional`, a type such as ``float`` or :class:`dynsys.Status`),
  inferred from the field's annotation unless the class names one in ``_fields``; keys that
  are not fields (views such as ``signature`` or ``units`` a class adds for the JSON
  reader) are ignored.  A ``None`` read for a float field is NaN (the CLI's JSON writes NaN
  as ``null``);
* ``save(path)`` and :func:`load_record` (``dynsys.load``): the ``to_dict`` in a JSON file
  with the record's type as a tag, read back as the object it was;
* value equality (``==``: same type, every field equal, arrays by dtype, shape and value,
  NaN equal to NaN); records keep their identity hash;
* ``plot(ax=None, **kw)``: the figure function named by the class's ``_figure``
  (``"module:function"``) is imported when called and draws into ``ax`` (a new figure when
  None); it returns the Axes or Figure it drew into and never writes a file;
* :func:`dataset`, the builder of ``to_xarray()``: CF-style ``long_name`` and ``units`` on
  every variable and coordinate, and the record's engine, effects, status and type as
  dataset attributes.

Why names instead of imports (a documented dependency inversion): records live in low layers
(``model``, ``orbits``, ``physics``, ``layer``) and their figures in ``explore``, which a lower
layer never imports (``tests/test_layers.py``).  ``_figure`` names the function as a string,
resolved by :mod:`importlib` at call time, so the record stays importable without matplotlib
and the figure code stays in its layer; :func:`load_record` resolves a file's type tag the
same way, for ``dynsys.`` modules only.  This module imports nothing from dynsys at import
time (it sits in the lowest layer).
"""

from __future__ import annotations

import dataclasses
import enum
import importlib
import json
import math
import os
import types
import typing
from typing import Any, ClassVar

import numpy as np

__all__ = [
    "RECORD_FORMAT",
    "Result",
    "Array",
    "Tuple",
    "Record",
    "Optional",
    "Plain",
    "Tagged",
    "tagged",
    "encode",
    "decode",
    "record_to_dict",
    "record_from_dict",
    "same",
    "save_record",
    "load_record",
    "is_record_file",
    "type_tag",
    "draw",
    "dataset",
    "attr_value",
]

RECORD_FORMAT: str = "dynsys-record-1"
"""``format`` of a file written by :meth:`Result.save` (JSON: format, type, data)."""


# -----------------------------------------------------------------------------
# encoding (to plain data)
# -----------------------------------------------------------------------------


def encode(value):
    """``value`` as plain Python data (JSON-ready except NaN and infinities, which stay floats).

    Arrays become nested lists (complex elements ``[re, im]``; object arrays element by
    element), numpy scalars Python numbers, enums their value, tuples lists, records their
    ``to_dict()`` (other dataclasses a dict of their fields), dict keys strings.
    """
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, (int, float)):
        return value
    if isinstance(value, complex):
        return [value.real, value.imag]
    if isinstance(value, np.ndarray):
        if np.iscomplexobj(value):
            return np.stack([value.real, value.imag], axis=-1).tolist()
        if value.dtype == object:
            return [encode(v) for v in value.tolist()] if value.ndim == 1 else [encode(v) for v in value]
        return value.tolist()
    if isinstance(value, np.generic):
        return encode(value.item())
    if isinstance(value, dict):
        return {str(k): encode(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [encode(v) for v in value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        if hasattr(value, "to_dict"):
            return value.to_dict()
        return {f.name: encode(getattr(value, f.name)) for f in dataclasses.fields(value)}
    return value


# -----------------------------------------------------------------------------
# decoding specs
# -----------------------------------------------------------------------------


class Plain:
    """Spec of a field kept as decoded JSON (dicts, lists, numbers, strings)."""

    def __call__(self, v):
        return v

    def __repr__(self):
        return "Plain()"


@dataclasses.dataclass(frozen=True)
class Array:
    """Spec of an array field.

    ``dtype`` None (the default, and what an ``np.ndarray`` annotation implies) takes the dtype
    the data has (lists of bools, ints or floats: bool, int64, float64).  ``dtype`` ``"complex?"`` reads a complex array when the data holds ``[re, im]`` pairs at
    its leaves (one more axis than ``ndim``), else a float64 array (multipliers: real when
    all are real).  ``tail`` is the shape after the first axis, kept for empty arrays.
    """

    dtype: Any = None
    ndim: int = 1
    tail: tuple = ()

    def __call__(self, v):
        if v is None:
            return None
        if isinstance(v, np.ndarray):
            return v
        dtype = self.dtype
        if dtype is None:  # as the data says: lists of bools, ints or floats (tolist() of bool, int64, float64)
            return np.asarray(_nan_list(v))
        if isinstance(dtype, str) and dtype == "complex?":
            a = np.asarray(_nan_list(v), dtype=np.float64)
            if a.ndim == self.ndim + 1 and a.shape[-1] == 2:
                return np.ascontiguousarray(a[..., 0] + 1j * a[..., 1])
            dtype = np.float64
        if np.issubdtype(np.dtype(dtype), np.complexfloating):
            a = np.asarray(_nan_list(v), dtype=np.float64)
            if a.size == 0:
                return np.zeros((0,) + tuple(self.tail), dtype=dtype)
            return np.ascontiguousarray(a[..., 0] + 1j * a[..., 1]).astype(dtype)
        if np.dtype(dtype) == object:
            out = np.empty(len(v), dtype=object)
            out[:] = list(v)
            return out
        if np.issubdtype(np.dtype(dtype), np.floating):
            v = _nan_list(v)
        a = np.asarray(v, dtype=dtype)
        if a.size == 0 and (self.ndim > 1 or self.tail):
            a = a.reshape((0,) + tuple(self.tail or (0,) * (self.ndim - 1)))
        return a


def _nan_list(v):
    """Nested lists with None (NaN written as null) read as NaN."""
    if v is None:
        return math.nan
    if isinstance(v, list):
        return [_nan_list(x) for x in v]
    return v


@dataclasses.dataclass(frozen=True)
class Tuple:
    """Spec of a tuple field whose items decode by ``item``."""

    item: Any = None

    def __call__(self, v):
        if v is None:
            return None
        return tuple(decode(x, self.item) for x in v)


@dataclasses.dataclass(frozen=True)
class Record:
    """Spec of a nested record: ``cls.from_dict`` (``cls`` a class or a ``"module:Class"`` name)."""

    cls: Any

    def __call__(self, v):
        if v is None:
            return None
        cls = _resolve(self.cls) if isinstance(self.cls, str) else self.cls
        if isinstance(v, cls):
            return v
        if hasattr(cls, "from_dict"):
            return cls.from_dict(v)
        return record_from_dict(cls, v)


@dataclasses.dataclass(frozen=True)
class Tagged:
    """Spec of a field that holds one of several record types: written by :func:`tagged`
    (``{"type": "module.Class", ...fields}``), read back as that class."""

    def __call__(self, v):
        if v is None or not isinstance(v, dict):
            return v
        cls = _resolve(v["type"])
        body = {k: x for k, x in v.items() if k != "type"}
        return cls.from_dict(body) if hasattr(cls, "from_dict") else record_from_dict(cls, body)


def tagged(obj):
    """A record with its type (for :class:`Tagged` fields): ``{"type": "module.Class", **fields}``."""
    if obj is None:
        return None
    body = obj.to_dict() if isinstance(obj, Result) else record_to_dict(obj)
    return {"type": type_tag(obj), **body}


@dataclasses.dataclass(frozen=True)
class Optional:
    """Spec of a field that may be None."""

    spec: Any

    def __call__(self, v):
        return None if v is None else decode(v, self.spec)


def decode(value, spec=None):
    """``value`` (plain data) decoded by ``spec``: a spec object, a type, or None (as it is)."""
    if spec is None or spec is Any or spec is object:
        return value
    if isinstance(spec, (Array, Tuple, Record, Optional, Plain, Tagged)):
        return spec(value)
    if callable(spec) and not isinstance(spec, type):
        return spec(value)
    if isinstance(spec, type):
        if issubclass(spec, enum.Enum):
            return value if isinstance(value, spec) else spec(value)
        if spec is float:
            return math.nan if value is None else float(value)
        if spec is bool:
            return value if value is None else bool(value)
        if spec is int:
            return value if value is None else int(value)
        if spec is str:
            return value if value is None else str(value)
        if spec is complex:
            return value if value is None or isinstance(value, complex) else complex(*value)
        if spec is tuple:
            return value if value is None else tuple(value)
        if spec is np.ndarray:
            return Array()(value)
        if dataclasses.is_dataclass(spec):
            return Record(spec)(value)
    return value


def _spec_of_hint(hint):
    """The spec an annotation implies (None: keep the value as it is)."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1:
            inner = _spec_of_hint(args[0])
            return None if inner is None else Optional(inner)
        return None
    if origin is tuple:
        args = typing.get_args(hint)
        return Tuple(_spec_of_hint(args[0]) if args else None)
    if hint is np.ndarray:
        return Array()
    if isinstance(hint, type) and (hint in (float, int, bool, str, tuple, complex) or issubclass(hint, enum.Enum)
                                   or dataclasses.is_dataclass(hint)):
        return hint
    return None


_HINTS: dict = {}


def _specs(cls) -> dict:
    """Field name -> spec of a record class: its ``_fields`` over what the annotations imply."""
    got = _HINTS.get(cls)
    if got is None:
        try:
            hints = typing.get_type_hints(cls)
        except Exception:  # an annotation that does not resolve: decode by the class's _fields only
            hints = {}
        got = {name: _spec_of_hint(h) for name, h in hints.items()}
        for klass in reversed(cls.__mro__):
            got.update(getattr(klass, "__dict__", {}).get("_fields", {}) or {})
        _HINTS[cls] = got
    return got


# -----------------------------------------------------------------------------
# records
# -----------------------------------------------------------------------------

_NOT_DATA = frozenset({"solver"})
"""Fields that are never data: the engine instance a result keeps in its process."""


def _data_fields(obj_or_cls, exclude=()):
    skip = _NOT_DATA | set(exclude) | set(getattr(obj_or_cls, "_not_data", ()))
    return [f for f in dataclasses.fields(obj_or_cls) if f.name not in skip]


def record_to_dict(obj, *, exclude=(), **views) -> dict:
    """Every data field of the dataclass ``obj`` encoded (:func:`encode`), then ``views`` added.

    ``views`` are extra keys for a reader (``signature=...``, ``units=...``); a view named
    like a field replaces its encoded value, so it must encode it the same way.
    """
    d = {f.name: encode(getattr(obj, f.name)) for f in _data_fields(obj, exclude)}
    d.update(views)
    return d


def record_from_dict(cls, d: dict, **specs):
    """The record of class ``cls`` from its ``to_dict``: each init field present in ``d`` decoded
    by ``specs[name]``, else by the class's ``_fields`` or annotation; other keys ignored."""
    if isinstance(d, cls):
        return d
    if not isinstance(d, dict):
        from dynsys._validate import ParameterError

        raise ParameterError("d", type(d).__name__, f"must be a dict (the to_dict of a {cls.__name__})")
    known = _specs(cls)
    kw = {}
    for f in _data_fields(cls):
        if not f.init or f.name not in d:
            continue
        spec = specs.get(f.name, known.get(f.name))
        kw[f.name] = decode(d[f.name], spec)
    return cls(**kw)


def same(a, b) -> bool:
    """Value equality of results: same type and every data field equal (arrays by dtype, shape
    and value with NaN equal to NaN; floats NaN equal to NaN; nested records, tuples, lists and
    dicts item by item)."""
    if a is b:
        return True
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        if not (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)):
            return False
        if a.dtype != b.dtype or a.shape != b.shape:
            return False
        if a.dtype == object:
            return all(same(x, y) for x, y in zip(a.ravel(), b.ravel()))
        try:
            return bool(np.array_equal(a, b, equal_nan=True))
        except TypeError:  # dtypes without NaN (bool, int, str)
            return bool(np.array_equal(a, b))
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        if type(a) is not type(b):
            return False
        return all(same(getattr(a, f.name), getattr(b, f.name)) for f in _data_fields(a))
    if isinstance(a, enum.Enum) or isinstance(b, enum.Enum):
        return a == b
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, (list, tuple)):  # a tuple inside plain data reads back as a list
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    try:
        return bool(a == b)
    except Exception:
        return False


def type_tag(obj_or_cls) -> str:
    """``"module.Class"`` of a record (the type tag of its saved file)."""
    cls = obj_or_cls if isinstance(obj_or_cls, type) else type(obj_or_cls)
    return f"{cls.__module__}.{cls.__qualname__}"


def _resolve(name: str):
    """The object a ``"module:attr"`` or ``"module.attr"`` name gives (``dynsys.`` modules only)."""
    mod, sep, attr = name.partition(":")
    if not sep:
        mod, _, attr = name.rpartition(".")
    if not (mod == "dynsys" or mod.startswith("dynsys.")):
        from dynsys._validate import ParameterError

        raise ParameterError("type", name, "names no dynsys module")
    try:
        return getattr(importlib.import_module(mod), attr)
    except (ImportError, AttributeError) as exc:
        from dynsys._validate import ParameterError

        raise ParameterError("type", name, f"is not a dynsys name ({type(exc).__name__}: {exc})") from None


def save_record(obj, path) -> str:
    """Write ``obj.to_dict()`` as JSON with its type tag (atomically); returns the path.

    The file is ``{"format": RECORD_FORMAT, "type": "module.Class", "data": {...}}``; NaN and
    infinities are written as JSON's ``NaN``/``Infinity`` extensions (Python's json reads them).
    """
    from dynsys._io import atomic_write_text

    path = os.fspath(path)
    if not path.endswith(".json"):
        path += ".json"
    doc = {"format": RECORD_FORMAT, "type": type_tag(obj), "data": obj.to_dict()}
    atomic_write_text(path, json.dumps(doc, allow_nan=True, default=_json_default))
    return path


def _json_default(x):
    got = encode(x)
    if got is x:
        return str(x)
    return got


def is_record_file(path) -> bool:
    """Whether ``path`` is a JSON file written by :meth:`Result.save` (reads its start only)."""
    p = os.fspath(path)
    if not (os.path.isfile(p) and p.lower().endswith(".json")):
        return False
    try:
        with open(p, encoding="utf-8") as f:
            head = f.read(200)
    except (OSError, UnicodeDecodeError):
        return False
    return f'"format": "{RECORD_FORMAT}"' in head


def load_record(path):
    """The record a file of :meth:`Result.save` holds, as the object it was (its type from the tag)."""
    from dynsys._validate import ParameterError

    p = os.fspath(path)
    try:
        with open(p, encoding="utf-8") as f:
            doc = json.load(f)
    except (OSError, ValueError) as exc:
        raise ParameterError("path", p, f"cannot read a {RECORD_FORMAT} file: {type(exc).__name__}: {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != RECORD_FORMAT or "type" not in doc:
        raise ParameterError("path", p, f"not a {RECORD_FORMAT} file (no format and type tag)")
    cls = _resolve(doc["type"])
    if not hasattr(cls, "from_dict"):
        raise ParameterError("path", p, f"type {doc['type']} has no from_dict")
    return cls.from_dict(doc["data"])


class Result:
    """Mixin of result records: ``to_dict``/``from_dict``, ``save``, value ``==``, ``plot``.

    Subclasses are frozen dataclasses declared with ``eq=False`` (so that this ``__eq__``,
    not the generated tuple comparison, serves them: it handles arrays and NaN).  They may set

    * ``_fields``: field name -> decoding spec where the annotation says too little
      (an array's dtype, a nested record behind ``object``, a tuple of records);
    * ``_not_data``: fields that are not data (never written);
    * ``_figure``: ``"module:function"`` of the figure function, ``fn(result, ax=None, **kw)``.
    """

    _fields: ClassVar[dict] = {}
    _not_data: ClassVar[tuple] = ()
    _figure: ClassVar[str] = ""

    def to_dict(self) -> dict:
        """Every field as plain data (JSON-ready but NaN); :meth:`from_dict` is its inverse."""
        return record_to_dict(self)

    @classmethod
    def from_dict(cls, d: dict):
        """The record back from :meth:`to_dict` (or its JSON): equal to the original field by field."""
        return record_from_dict(cls, d)

    def save(self, path) -> str:
        """Write the record to ``path`` (JSON with its type tag); ``dynsys.load(path)`` gives it back."""
        return save_record(self, path)

    def __eq__(self, other):
        if type(other) is not type(self):
            return NotImplemented
        return same(self, other)

    __hash__ = object.__hash__  # records are compared by value and hashed by identity

    def plot(self, ax=None, **kw):
        """Draw this result into ``ax`` (a new figure when None) and return the Axes (or Figure).

        Never writes a file and never selects a matplotlib backend: save with
        :func:`dynsys.plot.save_figure` (or ``ax.figure.savefig``).  Keywords go to the
        figure function (see its docstring: ``type(x)._figure``).
        """
        return draw(self, ax=ax, **kw)


def draw(result, ax=None, **kw):
    """Call the figure function a result's class names in ``_figure`` (imported now)."""
    name = getattr(type(result), "_figure", "")
    if not name:
        raise TypeError(f"{type(result).__name__} has no figure (no _figure names a figure function)")
    return _resolve(name)(result, ax=ax, **kw)


# -----------------------------------------------------------------------------
# xarray
# -----------------------------------------------------------------------------


def attr_value(v):
    """A value netCDF can store as an attribute: numbers and strings as they are, bools as
    ints, None as "", everything else (dicts, lists, records) as JSON text."""
    if isinstance(v, enum.Enum):
        return str(v.value)
    if isinstance(v, (bool, np.bool_)):
        return int(v)
    if isinstance(v, (int, float, str, np.integer, np.floating)):
        return v
    if v is None:
        return ""
    return json.dumps(encode(v), allow_nan=True, default=str)


def dataset(variables: dict, *, coords: dict | None = None, attrs: dict | None = None, record=None):
    """An ``xarray.Dataset`` with CF-style attributes.

    Parameters
    ----------
    variables, coords : dict
        ``name -> (dims, values, units, long_name)`` (``units`` "" for none; "1" for
        dimensionless numbers, as CF asks).
    attrs : dict, optional
        Dataset attributes (converted by :func:`attr_value`).
    record : Result, optional
        Adds its type (``dynsys_type``) and, where it has them, ``engine``, ``effects`` (JSON)
        and ``status`` as dataset attributes.
    """
    try:
        import xarray as xr
    except ImportError:  # pragma: no cover - depends on the installation
        raise ImportError("labelled results need xarray: pip install 'dynsys[data]' (xarray, zarr, netCDF4)") from None

    def var(spec):
        dims, values, units, long_name = spec
        a = {"long_name": long_name}
        if units:
            a["units"] = units
        return (dims, values, a)

    out_attrs = {}
    if record is not None:
        out_attrs["dynsys_type"] = type_tag(record)
        for k in ("engine", "effects", "status", "message"):
            if hasattr(record, k):
                v = getattr(record, k)
                out_attrs[k] = attr_value(v.to_dict() if hasattr(v, "to_dict") else v)
    for k, v in (attrs or {}).items():
        out_attrs[k] = attr_value(v)
    return xr.Dataset({k: var(v) for k, v in variables.items()},
                      coords={k: var(v) for k, v in (coords or {}).items()}, attrs=out_attrs)

