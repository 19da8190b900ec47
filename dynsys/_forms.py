"""One source, several forms: a function cloned with some of the names it calls rebound.

The impact step is written once as plain arithmetic that calls a few named pieces
by their module-global names: the take-off window rule ``departs``, an exact
flight ``hop``, the chatter rule's acceleration bound ``contact_acceleration``.
:func:`rebind` makes a copy of such a function (same code object) whose globals
give some of those names other values — a custom impact law's ``departs``, the
heyoka engine's flights, the drag's bound — and clones, the same way, every
dynsys function on the call path that reaches a rebound name.  The original
functions are untouched, and :mod:`dynsys.step.compiled` compiles the same code
objects with numba (its clones rebind callees to their compiled forms).

Bottom layer: imports nothing from dynsys.
"""

from __future__ import annotations

import types

__all__ = ["callees", "rebind", "clone"]


def callees(fn) -> dict:
    """The dynsys functions that ``fn`` calls through its module globals: ``{name: function}``."""
    out = {}
    for name in fn.__code__.co_names:
        v = fn.__globals__.get(name)
        if isinstance(v, types.FunctionType) and (v.__module__ or "").startswith("dynsys"):
            out[name] = v
    return out


def clone(fn, namespace: dict):
    """A copy of ``fn`` (same code, defaults and closure) whose globals are ``namespace``."""
    c = types.FunctionType(fn.__code__, namespace, fn.__name__, fn.__defaults__, fn.__closure__)
    c.__qualname__ = fn.__qualname__
    c.__module__ = fn.__module__
    c.__doc__ = fn.__doc__
    c.__kwdefaults__ = fn.__kwdefaults__
    return c


def _reaches(fn, names: frozenset, seen: set) -> bool:
    """Does ``fn``, or a dynsys function it calls (transitively), use one of ``names`` as a global?"""
    if fn in seen:
        return False
    seen.add(fn)
    if names & set(fn.__code__.co_names):
        return True
    return any(_reaches(c, names, seen) for c in callees(fn).values())


def rebind(fn, **names):
    """``fn`` with the global names ``names`` rebound, on the whole call path that uses them.

    Every dynsys function that ``fn`` calls and that (transitively) uses one of the
    names is cloned with the same rebinding; the others are shared.  Returns ``fn``
    itself when no function on the path uses any of the names.

    Examples
    --------
    ``rebind(compose_core, departs=law.departs)`` is the composition of map steps
    with a custom impact law's window rule.
    """
    keys = frozenset(names)
    if not _reaches(fn, keys, set()):
        return fn
    memo: dict = {}

    def go(f):
        hit = memo.get(f)
        if hit is not None:
            return hit
        ns = dict(f.__globals__)
        c = clone(f, ns)
        memo[f] = c
        for n in keys & set(f.__code__.co_names):
            ns[n] = names[n]
        for n, g in callees(f).items():
            if n not in keys and _reaches(g, keys, set()):
                ns[n] = go(g)
        return c

    return go(fn)
