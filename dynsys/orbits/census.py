"""The records of an attractor census: :class:`Attractor`, :class:`AttractorCensus`, :class:`MatchTable`.

Built by :func:`dynsys.orbits.attractors.attractors` (and the recurrence finder, and the
continuation across a parameter); read by basin images, figures and the command line.
Units: phases rad, velocities g/ω, Lyapunov exponents per map step.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dynsys._validate import ParameterError
from dynsys.config.effects import Effects
from dynsys.model.records import Start, Status, multiplier_json
from dynsys.orbits.returnmap import PeriodicOrbit
from dynsys.orbits.settle import UNRESOLVED, StartRecords, _Grid, _on_orbit
from dynsys.orbits.starts import Starts

__all__ = ["KINDS", "EXTENT_SHARE", "Attractor", "AttractorCensus", "MatchTable"]

EXTENT_SHARE: float = 0.9
"""Share of a start's last states (or of a sample) that must lie in an extent for membership
(or merging): a start on the attractor has all of them there up to the part of the
natural measure the 2000-state sample missed, which the one-cell dilation covers; a
start on another attractor has almost none there."""

KINDS = ("periodic", "chattering", "chaotic", "aperiodic")
"""Kinds of attractor: a periodic orbit (bouncing, or sticking with ``S``), a periodic orbit
with a chatter (``C``), a chaotic attractor (λ₁ > :data:`CHAOS_LAMBDA`), a non-periodic one."""


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class Attractor:
    """One attractor of a census.

    Attributes
    ----------
    label : int
        Its label in the census's (and a basin image's) label arrays.
    kind : str
        One of :data:`KINDS`.
    signature : str
        ``"2T:II"`` for an orbit; ``"chaotic"`` / ``"aperiodic"`` otherwise.
    count, fraction : int, float
        Starts that reach it, and their share of all starts (its basin fraction).
    representative : Start
        A start of the census that reaches it (for periodic orbits the one that settled
        first): ``find_orbit(..., start=representative)`` and
        ``lyapunov_exponents(..., start=representative)`` reproduce it from that start alone.
    representative_index : int
    orbit : PeriodicOrbit or None
        The Newton-solved orbit (multipliers, pattern, phases).
    lyapunov : Lyapunov or None
        Exponents from the representative start (non-periodic attractors).
    extent : dict
        ``phase`` and ``relative_velocity`` ranges (rad, g/ω) of its points or sample, and
        ``cells`` (visited cells of the extent grid; 0 for an orbit).
    sample : numpy.ndarray
        (3, n): phase (rad), w⁻ (g/ω) and the kind code (0 ``I``, 1 ``S``, 2 ``C``) of the step
        from each state: the orbit's impacts, or the sample of a non-periodic attractor.
    """

    label: int
    kind: str
    signature: str
    count: int
    fraction: float
    representative: Start
    representative_index: int
    orbit: PeriodicOrbit | None = None
    lyapunov: object = None
    extent: dict = dataclasses.field(default_factory=dict)
    sample: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((3, 0)))

    @property
    def multipliers(self) -> np.ndarray:
        """The orbit's Floquet multipliers (empty for a non-periodic attractor)."""
        return self.orbit.multipliers if self.orbit is not None else np.zeros(0)

    @property
    def exponents(self) -> tuple:
        """Lyapunov exponents (per map step) of a non-periodic attractor; () for an orbit."""
        return tuple(self.lyapunov.exponents) if self.lyapunov is not None else ()

    def to_dict(self) -> dict:
        rep = self.representative
        d = {"label": self.label, "kind": self.kind, "signature": self.signature, "count": self.count,
             "fraction": self.fraction,
             "representative": {"index": self.representative_index, "phase": rep.phase,
                                "height": 0.0 if rep.on_plate else rep.height,
                                "velocity": 0.0 if rep.on_plate else rep.velocity},
             "extent": {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.extent.items()}}
        if self.orbit is not None:
            o = self.orbit
            d["multipliers"] = [multiplier_json(z) for z in o.multipliers]
            d["multiplier_product"] = multiplier_json(complex(np.prod(o.multipliers)))
            d["spectral_radius"] = o.spectral_radius
            d["orbit"] = o.to_dict()
        if self.lyapunov is not None:
            d["lyapunov_exponents"] = [float(x) for x in self.lyapunov.exponents]
            d["lyapunov"] = self.lyapunov.to_dict()
        return d

    def __repr__(self) -> str:
        what = self.signature
        if self.orbit is not None:
            mult = ", ".join(f"{complex(z):.4g}" if np.iscomplexobj(self.multipliers) else f"{float(z):.4g}"
                             for z in self.multipliers)
            what += f" μ=[{mult}]"
        elif self.lyapunov is not None:
            what += " λ=(" + ", ".join(f"{x:.4g}" for x in self.lyapunov.exponents) + ")"
        return f"Attractor({self.label}: {what}, {self.fraction:.2%} of starts)"


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class MatchTable:
    """What places a state record on a known attractor, as plain arrays (pickles to workers).

    ``periodic``: per label, ``(label, m, phases, relative_velocities)`` of the orbit;
    ``extents``: per label, ``(label, occupancy)`` on ``grid``.
    """

    periodic: tuple
    extents: tuple
    grid: _Grid

    def labels(self, rec: StartRecords) -> np.ndarray:
        """Label of each record (:data:`UNRESOLVED` where none matches): orbits first, in table order."""
        n = len(rec)
        lab = np.full(n, UNRESOLVED, dtype=np.int64)
        ok = rec.code == 0
        for label, _m, pph, pw in self.periodic:
            free = np.flatnonzero(ok & (lab == UNRESOLVED))
            if free.size == 0:
                break
            lab[free[_on_orbit(rec.phase[free], rec.w[free], rec.period[free], pph, pw)]] = label
        for label, occ in self.extents:
            free = np.flatnonzero(ok & (lab == UNRESOLVED))
            if free.size == 0:
                break
            s = self.grid.share(occ, rec.phase[free], rec.w[free])
            lab[free[s >= EXTENT_SHARE]] = label
        return lab

    def to_dict(self) -> dict:
        return {"periodic": [{"label": int(a), "m": int(m), "phases": p.tolist(), "relative_velocities": w.tolist()}
                             for a, m, p, w in self.periodic],
                "extents": [{"label": int(a), "cells": np.flatnonzero(o).tolist()} for a, o in self.extents],
                "grid": dataclasses.asdict(self.grid)}


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class AttractorCensus:
    """Where many starts end at one Γ (:func:`attractors`).

    Attributes
    ----------
    gamma : float
    effects : Effects
    engine : str
        ``"kernel"``: the compiled closed-form step ran the starts, Newton and the continuations.
    starts : Starts
    n_steps : int
        Bound on the map steps per start.
    attractors : tuple of Attractor
        By decreasing basin fraction (label order is discovery order).
    labels : numpy.ndarray
        Per start: the label of its attractor, or :data:`UNRESOLVED`.
    unresolved : dict
        ``reason -> count`` of the starts no rule placed.
    status : Status
        ``COMPLETED`` (every start placed), ``PARTIAL`` (some unresolved: ``unresolved``),
        ``TIME_LIMIT`` (``max_seconds`` ended the run; the starts not run are unresolved).
    message : str
    steps_computed : int
        Map steps computed for the starts (the continuations and Lyapunov runs not counted).
    elapsed_s : float
    tolerances : dict
        The tolerances used (rad; g/ω relative above 1 g/ω).
    grid : object
        The extent grid (phase × w⁻ cells).
    """

    gamma: float
    effects: Effects
    engine: str
    starts: Starts
    n_steps: int
    attractors: tuple
    labels: np.ndarray
    unresolved: dict
    status: Status
    message: str
    steps_computed: int
    elapsed_s: float
    tolerances: dict
    grid: object = None

    @property
    def n_starts(self) -> int:
        return int(self.labels.size)

    @property
    def unresolved_count(self) -> int:
        return int(sum(self.unresolved.values()))

    @property
    def unresolved_fraction(self) -> float:
        return self.unresolved_count / max(1, self.n_starts)

    @property
    def fractions(self) -> dict:
        """``signature -> basin fraction`` (attractors of one signature summed), and ``"unresolved"``."""
        out: dict = {}
        for a in self.attractors:
            out[a.signature] = out.get(a.signature, 0.0) + a.fraction
        out["unresolved"] = self.unresolved_fraction
        return out

    @property
    def signatures(self) -> list:
        return [a.signature for a in self.attractors]

    def attractor(self, label: int) -> Attractor:
        """The attractor with ``label``."""
        for a in self.attractors:
            if a.label == label:
                return a
        raise ParameterError("label", label,
                             f"no attractor has this label (labels {[a.label for a in self.attractors]})")

    def periodic(self) -> list:
        """The attractors that are periodic orbits (``orbit`` set)."""
        return [a for a in self.attractors if a.orbit is not None]

    def match_table(self) -> MatchTable:
        """The :class:`MatchTable` of this census's attractors (for basin images)."""
        per, ext = [], []
        for a in self.attractors:
            if a.orbit is not None:
                per.append((a.label, len(a.orbit.pattern), np.ascontiguousarray(a.orbit.phases, dtype=float),
                            np.ascontiguousarray(a.orbit.relative_velocities, dtype=float)))
            elif a.sample.size:
                ext.append((a.label, self.grid.extent(a.sample[0], a.sample[1])))
        return MatchTable(periodic=tuple(per), extents=tuple(ext), grid=self.grid)

    def summary(self) -> str:
        """One line per attractor and the unresolved share."""
        parts = [f"{a.signature} {a.fraction:.1%}" for a in self.attractors]
        parts.append(f"unresolved {self.unresolved_fraction:.1%}")
        return ", ".join(parts)

    def to_dict(self) -> dict:
        """JSON-ready: the object ``dynsys attractors --json`` prints."""
        total = sum(a.fraction for a in self.attractors) + self.unresolved_fraction
        return {"gamma": self.gamma, "effects": self.effects.to_dict(), "engine": self.engine,
                "status": self.status.value, "message": self.message, "n_starts": self.n_starts,
                "starts": self.starts.to_dict(), "n_steps": self.n_steps,
                "attractors": [a.to_dict() for a in self.attractors],
                "unresolved": {"count": self.unresolved_count, "fraction": self.unresolved_fraction,
                               "reasons": dict(self.unresolved)},
                "fractions_sum": total, "steps_computed": self.steps_computed, "elapsed_s": self.elapsed_s,
                "tolerances": dict(self.tolerances),
                "units": {"phase": "rad", "relative_velocity": "g/ω", "height": "g/ω²",
                          "lyapunov_exponents": "per map step (natural log)"}}

    def __repr__(self) -> str:
        return (f"AttractorCensus(gamma={self.gamma!r}, {self.n_starts} starts, {len(self.attractors)} attractors: "
                f"{self.summary()}; status={self.status!s})")

