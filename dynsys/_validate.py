"""Input validation in one place.

Every public entry point funnels its arguments through these helpers so that a
bad value always produces the same kind of error: a :class:`ParameterError`
whose message names the argument and repeats the offending value.  Nothing is
clamped or coerced silently.
"""

from __future__ import annotations

import math
import numbers

__all__ = [
    "ParameterError",
    "check_finite",
    "check_positive",
    "check_gamma",
    "check_restitution",
    "check_positive_int",
    "check_nonnegative_int",
    "check_nonnegative",
    "check_choice",
    "check_file_format",
    "MAX_COUNT",
]


class ParameterError(ValueError):
    """A user-supplied argument is invalid.

    Attributes
    ----------
    argument : str
        Name of the offending argument, as the user spelled it.
    value : object
        The value that was rejected.
    """

    def __init__(self, argument: str, value: object, reason: str):
        self.argument = argument
        self.value = value
        self.reason = reason
        super().__init__(f"{argument}={value!r}: {reason}")

    def __reduce__(self):
        # rebuilt from its three parts (a worker process raises it, the parent re-raises it)
        return (type(self), (self.argument, self.value, self.reason))


def _as_real(name: str, value: object) -> float:
    if type(value) is float:  # the common case, before the abstract-class checks (inner loops validate Γ)
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(name, value, "must be a real number")
    try:
        return float(value)
    except OverflowError:  # an int beyond the largest double (10**400)
        raise ParameterError(name, _short(value), "too large for a double (> 1.8e308)") from None


def _short(value) -> object:
    """A huge int as a short text for messages (its repr may have hundreds of digits)."""
    text = repr(value)
    return value if len(text) <= 40 else f"{text[:12]}...({len(text)} digits)"


def check_finite(name: str, value: object) -> float:
    """Return ``value`` as a float, or raise if it is not a finite real number."""
    x = _as_real(name, value)
    if not math.isfinite(x):
        raise ParameterError(name, value, "must be finite (got NaN or infinity)")
    return x


def check_positive(name: str, value: object) -> float:
    """Finite and strictly positive."""
    x = check_finite(name, value)
    if not x > 0.0:
        raise ParameterError(name, value, "must be > 0")
    return x


def check_nonnegative(name: str, value: object) -> float:
    """Finite and >= 0."""
    x = check_finite(name, value)
    if not x >= 0.0:
        raise ParameterError(name, value, "must be >= 0")
    return x


def check_gamma(name: str, value: object) -> float:
    """Dimensionless acceleration amplitude Γ = 4π²f²A/g; must exceed 1.

    For Γ ≤ 1 the plate's downward acceleration never reaches g, so a ball
    resting on it never leaves: there are no flights and no impacts to compute.
    """
    x = check_finite(name, value)
    if not x > 1.0:
        raise ParameterError(
            name,
            value,
            "must be > 1: for Γ ≤ 1 the plate's acceleration never reaches -g, "
            "so the ball never leaves the plate and there is nothing to simulate",
        )
    return x


def check_restitution(name: str, value: object) -> float:
    """Coefficient of restitution of the grains, in [0, 1)."""
    x = check_finite(name, value)
    if not (0.0 <= x < 1.0):
        raise ParameterError(
            name, value, "must lie in [0, 1): the Haff cooling law (Eq. 7) needs 1 - e² > 0"
        )
    return x


MAX_COUNT: int = 2**63 - 1
"""Largest count (impacts, periods, Γ values, ...) any argument may hold: the largest
int64, the type dynsys counts in.  Larger values are refused here, before any limit
(memory, time) is computed from them."""


def check_positive_int(name: str, value: object) -> int:
    """A strictly positive integer, at most :data:`MAX_COUNT` (bools are rejected)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ParameterError(name, value, "must be a positive integer")
    if value <= 0:
        raise ParameterError(name, value, "must be a positive integer (>= 1)")
    if value > MAX_COUNT:
        raise ParameterError(name, _short(value), f"too large: at most {MAX_COUNT} (2**63 - 1)")
    return int(value)


def check_nonnegative_int(name: str, value: object) -> int:
    """An integer >= 0, at most :data:`MAX_COUNT` (bools are rejected)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ParameterError(name, value, "must be a non-negative integer")
    if value < 0:
        raise ParameterError(name, value, "must be a non-negative integer (>= 0)")
    if value > MAX_COUNT:
        raise ParameterError(name, _short(value), f"too large: at most {MAX_COUNT} (2**63 - 1)")
    return int(value)


def check_choice(name: str, value: object, choices) -> str:
    """One of a fixed set of strings."""
    if value not in choices:
        raise ParameterError(name, value, f"must be one of {sorted(choices)}")
    return value


def check_file_format(name: str, path: object, formats, what: str = "the file") -> str:
    """A file name whose extension is one of ``formats`` (``"png"``, ``"json"``: the format is
    the extension), checked before anything is written or computed."""
    import os

    text = os.fspath(path)
    ext = os.path.splitext(text)[1][1:].lower()
    if ext not in formats:
        given = f"'.{ext}'" if ext else "no extension"
        raise ParameterError(name, text, f"has {given}: {what}'s format is its extension, one of "
                                         + ", ".join(f".{x}" for x in formats))
    return text


def check_real_array(name: str, values: object):
    """A flat float64 array of the real numbers in ``values`` (a number or a sequence of them).

    Strings, bools, None and complex numbers are refused in one line naming the argument
    (``sweep('4.0')`` is refused as ``simulate('4')`` is), not converted.
    """
    import numpy as np

    if isinstance(values, (str, bytes)):
        raise ParameterError(name, values, "must be a real number or a sequence of real numbers, not a string")
    try:
        raw = np.asarray(values)
    except (TypeError, ValueError) as exc:
        raise ParameterError(name, _short(values), f"must be a sequence of real numbers ({exc})") from None
    if raw.dtype.kind in "fiu":
        return np.asarray(raw, dtype=np.float64).reshape(-1)
    if raw.dtype.kind in "OUSb" or raw.dtype.kind == "c":
        for x in raw.reshape(-1).tolist() if raw.dtype.kind != "O" else list(raw.reshape(-1)):
            if isinstance(x, (bool, str, bytes)) or not isinstance(x, numbers.Real) or isinstance(x, np.bool_):
                shown = values if len(repr(values)) < 200 else type(values).__name__
                raise ParameterError(name, shown, f"must hold real numbers only (found {x!r}, a {type(x).__name__})")
    try:
        return np.asarray(raw, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ParameterError(name, _short(values), f"must be a sequence of real numbers ({exc})") from None
