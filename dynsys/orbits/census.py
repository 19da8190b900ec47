"""The records of an attractor census: :class:`Attractor`, :class:`AttractorCensus`, :class:`MatchTable`.

Built by :func:`dynsys.orbits.attractors.attractors` (and the recurrence finder, and the
continuation across a parameter); read by basin images, figures and the command line.
Units: phases rad, velocities g/ω, Lyapunov exponents per map step.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dynsys._results import Array, Optional, Plain, Record, Result, Tuple, dataset, encode, record_from_dict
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

KINDS = ("periodic", "chattering", "chaotic", "quasi-periodic")
"""Kinds of attractor: a periodic orbit (bouncing, or sticking with ``S``), a periodic orbit
with a chatter (``C``), a chaotic attractor (λ₁ > 0 by more than its error bound, the same set
from two run lengths), a quasi-periodic one (λ₁ zero within its error).  "Aperiodic" is never a
kind: a set that is none of these is unresolved, with its reason (:mod:`dynsys.orbits.chaos`)."""


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class Attractor(Result):
    """One attractor of a census.

    Attributes
    ----------
    label : int
        Its label in the census's (and a basin image's) label arrays.
    kind : str
        One of :data:`KINDS`.
    signature : str
        ``"2T:II"`` for an orbit; ``"chaotic"`` / ``"quasi-periodic"`` otherwise.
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
        Exponents with their block standard errors from the representative start (non-periodic
        attractors).
    extent : dict
        ``phase`` and ``relative_velocity`` ranges (rad, g/ω) of its points or sample, and
        ``cells`` (visited cells of the extent grid; 0 for an orbit).
    sample : numpy.ndarray
        (3, n): phase (rad), w⁻ (g/ω) and the kind code (0 ``I``, 1 ``S``, 2 ``C``) of the step
        from each state: the orbit's impacts, or the sample of a non-periodic attractor.
    evidence : dict
        For a non-periodic attractor (or a long period found by the chaos test): the verdict
        and its measurements (λ with standard errors, steps, blocks, λ₁ + λ₂ against 2 ln r,
        the measure overlap of two run lengths; :func:`dynsys.orbits.chaos.verdict`).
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
    evidence: dict = dataclasses.field(default_factory=dict)

    @property
    def multipliers(self) -> np.ndarray:
        """The orbit's Floquet multipliers (empty for a non-periodic attractor)."""
        return self.orbit.multipliers if self.orbit is not None else np.zeros(0)

    def takeoff_points(self, gamma: float, r: float) -> np.ndarray:
        """(2, n) take-off points (phase rad, relative velocity g/ω) of its states: after an impact whose law
        is ``I`` the ball leaves at its phase with ``-r w⁻``; after ``S``/``C`` it leaves at rest at tau_s.
        A start there repeats the attractor (the coordinates of a basin image)."""
        from dynsys.model.hybrid import takeoff_phase

        ph, w, kind = self.sample[0], self.sample[1], self.sample[2]
        rest = kind > 0
        return np.vstack([np.where(rest, takeoff_phase(gamma), ph), np.where(rest, 0.0, -r * w)])

    @property
    def exponents(self) -> tuple:
        """Lyapunov exponents (per map step) of a non-periodic attractor; () for an orbit."""
        return tuple(self.lyapunov.exponents) if self.lyapunov is not None else ()

    _fields = {"representative": Record(Start), "orbit": Optional(Record("dynsys.orbits.returnmap:PeriodicOrbit")),
               "lyapunov": Optional(Record("dynsys.orbits.lyapunov:Lyapunov")), "extent": Plain(),
               "sample": Array(np.float64, 2), "evidence": Plain()}
    _figure = "dynsys.explore.attractor_plots:attractor_plot"

    def to_dict(self) -> dict:
        """Every field (``from_dict`` is its inverse) and, for a reader, ``multipliers``,
        ``multiplier_product``, ``spectral_radius`` of an orbit and ``lyapunov_exponents`` with their
        ``lyapunov_standard_errors`` of a non-periodic set."""
        rep = self.representative
        d = {"label": self.label, "kind": self.kind, "signature": self.signature, "count": self.count,
             "fraction": self.fraction,
             "representative": {"index": self.representative_index, "phase": rep.phase, "height": rep.height,
                                "velocity": rep.velocity},
             "representative_index": self.representative_index,
             "extent": {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.extent.items()},
             "sample": encode(self.sample), "evidence": dict(self.evidence),
             "orbit": None, "lyapunov": None}
        if self.orbit is not None:
            o = self.orbit
            d["multipliers"] = [multiplier_json(z) for z in o.multipliers]
            d["multiplier_product"] = multiplier_json(complex(np.prod(o.multipliers)))
            d["spectral_radius"] = o.spectral_radius
            d["orbit"] = o.to_dict()
        if self.lyapunov is not None:
            d["lyapunov_exponents"] = [float(x) for x in self.lyapunov.exponents]
            d["lyapunov_standard_errors"] = [float(x) if np.isfinite(x) else None
                                             for x in self.lyapunov.standard_errors]
            d["lyapunov"] = self.lyapunov.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Attractor":
        """The attractor back from :meth:`to_dict`: equal field by field."""
        if isinstance(d, cls):
            return d
        d = dict(d)
        rep = dict(d.get("representative") or {})
        d.setdefault("representative_index", rep.pop("index", -1))
        rep.pop("index", None)
        d["representative"] = Start(**rep)
        return record_from_dict(cls, d)

    def to_xarray(self):
        """The attractor's states as an ``xarray.Dataset`` along ``point`` (phase rad, w⁻ g/ω, the law's kind code)."""
        s = self.sample
        return dataset({"phase": (("point",), s[0], "rad", "impact phase"),
                        "relative_velocity": (("point",), s[1], "g/ω", "landing relative velocity w⁻"),
                        "kind": (("point",), s[2].astype(np.int64), "1", "law of the step from it: 0 I, 1 S, 2 C")},
                       attrs={"label": self.label, "kind": self.kind, "signature": self.signature,
                              "fraction": self.fraction, "count": self.count}, record=None)

    def __repr__(self) -> str:
        what = self.signature
        if self.orbit is not None:
            mult = ", ".join(f"{complex(z):.4g}" if np.iscomplexobj(self.multipliers) else f"{float(z):.4g}"
                             for z in self.multipliers)
            what += f" μ=[{mult}]"
        elif self.lyapunov is not None:
            lam, err = self.lyapunov.exponents, self.lyapunov.standard_errors
            what += " λ=(" + ", ".join(f"{x:.4g}" + (f"±{e:.1g}" if np.isfinite(e) else "")
                                       for x, e in zip(lam, err)) + ")"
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
            # a record periodic to rounding is on an orbit, never on a non-periodic set
            free = np.flatnonzero(ok & (lab == UNRESOLVED) & (rec.period == 0))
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
class AttractorCensus(Result):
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

    _fields = {"effects": Record(Effects), "starts": Record(Starts), "attractors": Tuple(Record(Attractor)),
               "labels": Array(np.int64), "unresolved": Plain(), "tolerances": Plain(),
               "grid": Optional(Record(_Grid)), "status": Status}
    _figure = "dynsys.explore.attractor_plots:census_plot"

    def to_dict(self) -> dict:
        """JSON-ready: the object ``dynsys attractors --json`` prints, every field (``from_dict`` is its
        inverse; ``labels`` per start, ``grid`` the extent grid) and the views ``n_starts``,
        ``fractions``, ``fractions_sum``, ``unresolved`` (count, fraction, reasons) and ``units``."""
        total = sum(a.fraction for a in self.attractors) + self.unresolved_fraction
        return {"gamma": self.gamma, "effects": self.effects.to_dict(), "engine": self.engine,
                "status": self.status.value, "message": self.message, "n_starts": self.n_starts,
                "starts": self.starts.to_dict(), "n_steps": self.n_steps,
                "attractors": [a.to_dict() for a in self.attractors],
                "unresolved": {"count": self.unresolved_count, "fraction": self.unresolved_fraction,
                               "reasons": dict(self.unresolved)},
                "fractions": self.fractions, "fractions_sum": total, "steps_computed": self.steps_computed,
                "elapsed_s": self.elapsed_s, "tolerances": dict(self.tolerances),
                "labels": self.labels.tolist(),
                "grid": None if self.grid is None else dataclasses.asdict(self.grid),
                "units": {"phase": "rad", "relative_velocity": "g/ω", "height": "g/ω²",
                          "lyapunov_exponents": "per map step (natural log)"}}

    @classmethod
    def from_dict(cls, d: dict) -> "AttractorCensus":
        """The census back from :meth:`to_dict` (or ``dynsys attractors --json``): equal field by field."""
        if isinstance(d, cls):
            return d
        d = dict(d)
        u = d.get("unresolved")
        if isinstance(u, dict) and "reasons" in u and "count" in u:
            d["unresolved"] = dict(u["reasons"])
        if "labels" not in d:
            raise ParameterError("d", "no labels", "must be an AttractorCensus.to_dict (with the labels of its starts)")
        return record_from_dict(cls, d)

    def to_xarray(self):
        """The census as an ``xarray.Dataset`` along ``start``: each start's take-off phase, height,
        velocity and attractor label (CF ``flag_values``/``flag_meanings``); the attractor table
        (JSON), Γ, r, the engine and the status as attributes."""
        import json

        ph, h, w = self.starts.arrays(self.gamma)
        meanings = " ".join(f"{a.label}_{a.signature.replace(':', '_')[:24]}" for a in self.attractors)
        table = [{k: v for k, v in a.to_dict().items() if k not in ("orbit", "lyapunov", "sample")}
                 for a in self.attractors]
        ds = dataset({"attractor": (("start",), self.labels, "1", "attractor reached from the start"),
                      "phase": (("start",), ph, "rad", "take-off phase"),
                      "height": (("start",), h, "g/ω²", "gap above the plate at the start"),
                      "velocity": (("start",), w, "g/ω", "take-off relative velocity")},
                     attrs={"gamma": self.gamma, "restitution": self.effects.restitution, "n_steps": self.n_steps,
                            "attractors": json.dumps(table, default=str), "starts_kind": self.starts.kind,
                            "unresolved_fraction": self.unresolved_fraction}, record=self)
        ds["attractor"].attrs.update(flag_values=np.array([a.label for a in self.attractors] + [UNRESOLVED]),
                                     flag_meanings=(meanings + " unresolved").strip())
        return ds

    def __repr__(self) -> str:
        return (f"AttractorCensus(gamma={self.gamma!r}, {self.n_starts} starts, {len(self.attractors)} attractors: "
                f"{self.summary()}; status={self.status!s})")

