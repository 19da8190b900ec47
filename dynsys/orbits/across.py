"""Global continuation of attractors: every attractor followed across Γ (or r), with its basin fraction.

In the manner of Attractors.jl's ``global_continuation`` with ``AttractorSeedContinueMatch``
(src/continuation/continuation_ascm_generic.jl; Datseris, Luiz & Feudel, Nonlinearity 36, 2023):
at each parameter value of the path, in order,

1. **seed**: the previous value's attractors give extra starts (take-off points of their states,
   :data:`SEEDS_PER_ATTRACTOR` each), placed first, so an attractor that continues is found
   even where its basin is small (:func:`dynsys.attractors` with ``seeds=``);
2. **census**: the same fresh starts at every value (default 64 × 64 take-off phase × velocity)
   give the basin fractions, which are those of the fresh starts alone (the seeds are not
   counted: the fractions at a value equal a plain census's there, and with the unresolved
   share they sum to 1);
3. **match** consecutive values (Attractors.jl's ``MatchBySSSetDistance``: the closest pairs
   first, each attractor matched at most once): two periodic orbits are one attractor when
   their signatures agree and their point sets lie within :data:`ORBIT_MATCH` of each other
   (the Hausdorff distance of the state distance, rad; g/ω relative above 1 g/ω); two
   non-periodic sets when their natural measures on the census's extent grid overlap by
   :data:`MEASURE_MATCH` (``MatchByBasinOverlap`` in state space: ``Σ min(p, q)``), or, failing
   that, when most of the starts of one go to the other (basin overlap, :data:`BASIN_MATCH`);
4. **events**: an attractor of the previous value that is not matched *dies* in the interval
   between the two values, one of the next value that is not matched is *born* there (with the
   attractors whose basins it took, from the starts' labels: the basin flow); a non-periodic set
   whose natural measure covers two or more sets of the previous value is a *merger*.  A birth
   or death of a periodic orbit is refined onto the bifurcation continuation locates
   (:func:`dynsys.orbits.continuation.continue_orbit` of the new orbit back into the interval,
   and of the orbits it came from forward: a fold, a flip — the birth of a period-doubled orbit
   on its parent's branch —, a grazing, a loss or onset of sticking, a chatter event) and named;
   one that continuation finds stable through the whole interval is reported as *missed* there
   (a basin below the census's sampling), never as a bifurcation.

Units: Γ and r dimensionless, phases rad, velocities g/ω.
"""

from __future__ import annotations

import dataclasses
import math
import time as _time

import numpy as np

from dynsys._results import Array, Plain, Record, Result, Tuple, dataset, record_from_dict, record_to_dict
from dynsys._validate import ParameterError, check_choice, check_gamma, check_positive_int
from dynsys.config.effects import Effects
from dynsys.model.records import Status

__all__ = ["SEEDS_PER_ATTRACTOR", "ORBIT_MATCH", "MEASURE_MATCH", "BASIN_MATCH", "REFINE_KINDS", "Track",
           "AcrossEvent", "AttractorsAcross", "attractors_across"]

SEEDS_PER_ATTRACTOR: int = 4
"""Take-off points of each attractor seeded at the next value (evenly spread over its states)."""

ORBIT_MATCH: float = 0.5
"""Largest Hausdorff distance (state distance: rad; g/ω relative above 1 g/ω) between the points of two
periodic orbits of one signature at consecutive values for them to be one attractor."""

MEASURE_MATCH: float = 0.2
"""Least overlap of the natural measures (on the census's 64 × 64 extent grid) of two non-periodic sets at
consecutive values for them to be one attractor."""

BASIN_MATCH: float = 0.5
"""Share of one non-periodic set's starts that must reach the other at the next value (basin overlap),
when their measures do not overlap enough, for them to be one attractor."""

REFINE_KINDS: tuple[str, ...] = ("fold", "flip", "neimark-sacker", "grazing", "loss-of-sticking",
                                 "onset-of-sticking", "chatter-onset", "chatter-end", "pattern-change")
"""Special points of a branch that can create or destroy an attracting orbit (a birth or death is refined
onto the first of them in its interval)."""

REFINE_SECONDS: float = 5.0
"""Wall-clock bound of one refinement's continuation, s."""


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class Track(Result):
    """One attractor followed across the path (an id of :class:`AttractorsAcross`).

    Attributes
    ----------
    id : int
    kind : str
        The kind at its first value (``periodic``, ``chattering``, ``chaotic``, ``quasi-periodic``).
    signatures : tuple
        Per value of the path: its signature there, or None where it is absent.
    labels : tuple
        Per value: its label in that value's census, or None.
    fractions : numpy.ndarray
        Per value: its basin fraction (0 where absent or only reached by seeds).
    """

    id: int
    kind: str
    signatures: tuple
    labels: tuple
    fractions: np.ndarray

    @property
    def present(self) -> np.ndarray:
        return np.array([s is not None for s in self.signatures])

    @property
    def signature(self) -> str:
        """Its signature where it first appears."""
        return next(s for s in self.signatures if s is not None)

    _fields = {"signatures": Tuple(), "labels": Tuple(), "fractions": Array(np.float64)}

    def to_dict(self) -> dict:
        """Every field (``from_dict`` is its inverse) and its first ``signature``."""
        return record_to_dict(self, signature=self.signature)


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class AcrossEvent(Result):
    """A birth, death or merger between two consecutive values of the path.

    Attributes
    ----------
    kind : str
        ``"birth"``, ``"death"`` or ``"merger"``.
    ids : tuple of int
        The track(s): the one born or dead; for a merger the merged ones and then the result.
    signature : str
        The attractor's signature (born: at the later value; dead: at the earlier one).
    interval : (float, float)
        The two values it happened between (in the path's order).
    related : dict
        ``track id -> share``: for a birth the tracks whose starts (at the earlier value) it
        took, for a death the tracks its starts went to (the basin flow).
    refined : dict or None
        The special point continuation located for it (``kind``, ``parameter``, ``precision``,
        ``interval``, ``on`` — the signature of the branch it is on —, ``detail``), or None.
    note : str
        How it was refined, or why not.
    """

    kind: str
    ids: tuple
    signature: str
    interval: tuple
    related: dict = dataclasses.field(default_factory=dict)
    refined: dict | None = None
    note: str = ""

    _fields = {"ids": Tuple(int), "interval": Tuple(float), "related": Plain(), "refined": Plain()}

    def to_dict(self) -> dict:
        """Every field (``from_dict`` is its inverse; ``related``'s track ids as strings in JSON)."""
        return {"kind": self.kind, "ids": list(self.ids), "signature": self.signature,
                "interval": [float(x) for x in self.interval],
                "related": {str(k): float(v) for k, v in self.related.items()},
                "refined": None if self.refined is None else dict(self.refined), "note": self.note}

    @classmethod
    def from_dict(cls, d: dict) -> "AcrossEvent":
        if isinstance(d, cls):
            return d
        d = dict(d)
        d["related"] = {int(k): float(v) for k, v in (d.get("related") or {}).items()}
        return record_from_dict(cls, d)


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class AttractorsAcross(Result):
    """Every attractor followed across a parameter path (:func:`attractors_across`).

    Attributes
    ----------
    parameter : str
        ``"gamma"`` or ``"restitution"``.
    values : numpy.ndarray
        The path, in the order followed.
    gamma : float or None
        The fixed Γ of a path in r (None for a path in Γ).
    effects : Effects
        The model (its restitution is the fixed r of a path in Γ).
    censuses : tuple of AttractorCensus
        One per value (seeded by the previous value's attractors).
    ids : tuple of dict
        Per value: census label -> track id.
    tracks : tuple of Track
    events : tuple of AcrossEvent
    status : Status
        ``COMPLETED``; ``PARTIAL`` when a census left starts unresolved; ``TIME_LIMIT``.
    message : str
    elapsed_s : float
    engine : str
    """

    parameter: str
    values: np.ndarray
    gamma: float | None
    effects: Effects
    censuses: tuple
    ids: tuple
    tracks: tuple
    events: tuple
    status: Status
    message: str
    elapsed_s: float = 0.0
    engine: str = "kernel"

    def fractions(self) -> np.ndarray:
        """(values, tracks + 1): each track's basin fraction at each value, the unresolved share last
        (each row sums to 1)."""
        out = np.zeros((len(self.values), len(self.tracks) + 1))
        for j, t in enumerate(self.tracks):
            out[:, j] = t.fractions
        out[:, -1] = [c.unresolved_fraction for c in self.censuses]
        return out

    def track(self, id: int) -> Track:
        for t in self.tracks:
            if t.id == id:
                return t
        raise ParameterError("id", id, f"no track has this id ({[t.id for t in self.tracks]})")

    def at(self, value: float):
        """The census at the value of the path nearest ``value``."""
        return self.censuses[int(np.argmin(np.abs(self.values - value)))]

    def of_kind(self, kind: str) -> list:
        """The events of one kind (``birth``, ``death``, ``merger``)."""
        return [e for e in self.events if e.kind == kind]

    _fields = {"values": Array(np.float64), "effects": Record(Effects),
               "censuses": Tuple(Record("dynsys.orbits.census:AttractorCensus")), "ids": Tuple(Plain()),
               "tracks": Tuple(Record(Track)), "events": Tuple(Record(AcrossEvent)), "status": Status}
    _figure = "dynsys.explore.attractor_plots:across_plot"

    def to_dict(self) -> dict:
        """JSON-ready: one census record per value (each with its ``gamma``, ``attractors`` — each attractor
        with its track ``id`` — and the path's ``parameter`` and ``value``), the tracks, the events, every
        field (``from_dict`` is its inverse) and the ``fractions`` table (values × tracks + unresolved)."""
        recs = []
        for v, c, ids in zip(self.values, self.censuses, self.ids):
            d = c.to_dict()
            d["parameter"], d["value"] = self.parameter, float(v)
            for a in d["attractors"]:
                a["id"] = ids.get(a["label"])
            recs.append(d)
        return {"parameter": self.parameter, "values": [float(v) for v in self.values], "gamma": self.gamma,
                "effects": self.effects.to_dict(), "engine": self.engine, "status": self.status.value,
                "message": self.message, "elapsed_s": self.elapsed_s, "censuses": recs,
                "ids": [{str(k): int(t) for k, t in m.items()} for m in self.ids],
                "tracks": [t.to_dict() for t in self.tracks], "events": [e.to_dict() for e in self.events],
                "fractions": self.fractions().tolist(),
                "matching": {"orbit_distance": ORBIT_MATCH, "measure_overlap": MEASURE_MATCH,
                             "basin_overlap": BASIN_MATCH, "seeds_per_attractor": SEEDS_PER_ATTRACTOR},
                "units": {"values": "1 (Γ or r)", "fractions": "share of the starts"}}

    @classmethod
    def from_dict(cls, d: dict) -> "AttractorsAcross":
        """The path back from :meth:`to_dict` (or ``dynsys attractors-across --json``): equal field by field."""
        if isinstance(d, cls):
            return d
        d = dict(d)
        d["ids"] = [{int(k): int(t) for k, t in m.items()} for m in d.get("ids", [])]
        return record_from_dict(cls, d)

    def to_xarray(self):
        """The fractions as an ``xarray.Dataset``: ``fraction`` (value, track), ``unresolved`` (value), the
        tracks' first signatures and kinds; the events (JSON) and the fixed Γ or r as attributes (CF units)."""
        import json

        name = "gamma" if self.parameter == "gamma" else "restitution"
        long = "plate acceleration Γ" if name == "gamma" else "plate restitution r"
        F = self.fractions()
        return dataset({"fraction": (("value", "track"), F[:, :-1], "1", "basin fraction of the attractor followed"),
                        "unresolved": (("value",), F[:, -1], "1", "share of the starts no rule placed"),
                        "signature": (("track",), np.array([t.signature for t in self.tracks]), "",
                                      "signature where the attractor first appears"),
                        "kind": (("track",), np.array([t.kind for t in self.tracks]), "", "kind of attractor")},
                       coords={"value": (("value",), self.values, "1", long),
                               "track": (("track",), np.array([t.id for t in self.tracks], dtype=np.int64), "",
                                         "id of the attractor followed")},
                       attrs={"parameter": self.parameter, "gamma": self.gamma,
                              "restitution": self.effects.restitution if name == "gamma" else None,
                              "events": json.dumps([e.to_dict() for e in self.events])}, record=self)

    def __repr__(self) -> str:
        ev = ", ".join(f"{k} {len(self.of_kind(k))}" for k in ("birth", "death", "merger"))
        return (f"AttractorsAcross({self.parameter} {self.values[0]:.6g} … {self.values[-1]:.6g}, "
                f"{len(self.values)} values, {len(self.tracks)} attractors; {ev}; status={self.status!s})")


# -----------------------------------------------------------------------------
# matching
# -----------------------------------------------------------------------------


def _hausdorff(a, b) -> float:
    """Hausdorff distance between two orbits' point sets (the census's state distance)."""
    from dynsys.orbits.settle import _dist

    pa, wa = np.asarray(a.phases, dtype=float), np.asarray(a.relative_velocities, dtype=float)
    pb, wb = np.asarray(b.phases, dtype=float), np.asarray(b.relative_velocities, dtype=float)
    d = _dist(pa[:, None], wa[:, None], pb[None, :], wb[None, :])
    return float(max(d.min(axis=1).max(), d.min(axis=0).max()))


def _measure(census, a) -> np.ndarray:
    from dynsys.orbits.chaos import natural_measure

    return natural_measure(census.grid, a.sample[0], a.sample[1], cells=(census.grid.n_phi, census.grid.n_w))


def _flow(prev, nxt) -> np.ndarray:
    """(labels of prev + 1, labels of next + 1) counts of the starts going from one label to the other
    (the last row and column: unresolved)."""
    na, nb = len(prev.attractors), len(nxt.attractors)
    F = np.zeros((na + 1, nb + 1), dtype=np.int64)
    la = np.where(prev.labels < 0, na, prev.labels)
    lb = np.where(nxt.labels < 0, nb, nxt.labels)
    np.add.at(F, (la, lb), 1)
    return F


def _match(prev, nxt, F) -> dict:
    """prev label -> next label: the closest pairs first, each matched once (module docstring)."""
    from dynsys.orbits.chaos import measure_overlap

    cand = []
    for a in prev.attractors:
        for b in nxt.attractors:
            if a.orbit is not None and b.orbit is not None:
                if a.signature == b.signature:
                    d = _hausdorff(a.orbit, b.orbit)
                    if d <= ORBIT_MATCH:
                        cand.append((d, a.label, b.label))
            elif a.orbit is None and b.orbit is None and a.sample.size and b.sample.size:
                ov = measure_overlap(_measure(prev, a), _measure(nxt, b))
                if ov >= MEASURE_MATCH:
                    cand.append((1.0 - ov, a.label, b.label))
                else:
                    share = F[a.label, b.label] / max(1, F[a.label].sum())
                    if share >= BASIN_MATCH:
                        cand.append((2.0 - share, a.label, b.label))
    cand.sort()
    out, used = {}, set()
    for _d, la, lb in cand:
        if la in out or lb in used:
            continue
        out[la] = lb
        used.add(lb)
    return out


# -----------------------------------------------------------------------------
# refinement of births and deaths onto located bifurcations
# -----------------------------------------------------------------------------


def _branch_points(orbit, parameter, lo, hi, direction, budget_s):
    """Special points of ``orbit``'s branch (continued in ``direction`` within [lo, hi]) of REFINE_KINDS, and
    the branch (or None and the reason)."""
    from dynsys.orbits.continuation import continue_orbit

    try:
        br = continue_orbit(orbit, parameter, to=(lo, hi), direction=direction, max_seconds=budget_s)
    except (ParameterError, RuntimeError, ValueError, FloatingPointError, ZeroDivisionError) as exc:
        return [], None, f"continuation of {orbit.signature} failed: {exc}"
    return [sp for sp in br.special_points if sp.kind in REFINE_KINDS], br, ""


def _in(p, lo, hi, slack):
    return lo - slack <= p <= hi + slack


def _sp_dict(sp, on) -> dict:
    return {"kind": sp.kind, "parameter": float(sp.parameter), "precision": float(sp.precision),
            "interval": [float(x) for x in sp.interval], "located": bool(sp.located), "on": on,
            "detail": sp.detail}


def _refine(kind, att, p_from, p_to, parameter, related, budget_s):
    """(refined dict or None, note) for the birth (att at p_to, absent at p_from) or death (att at p_from,
    absent at p_to) of a periodic orbit (module docstring)."""
    lo, hi = min(p_from, p_to), max(p_from, p_to)
    slack = 1e-9 * max(1.0, abs(hi))
    here = p_to if kind == "birth" else p_from  # where the orbit exists
    towards = "down" if (p_from if kind == "birth" else p_to) < here else "up"
    span = hi - lo
    lo_c, hi_c = (lo - 0.5 * span, hi) if towards == "down" else (lo, hi + 0.5 * span)
    if parameter == "restitution":
        lo_c, hi_c = max(lo_c, 0.0), min(hi_c, 0.999999)
    sps, br, why = _branch_points(att.orbit, parameter, lo_c, hi_c, towards, budget_s)
    inside = [sp for sp in sps if _in(sp.parameter, lo, hi, slack)]
    # a period-doubled orbit is born (a parent dies) at the parent's flip: look on the related orbits' branches
    if kind == "birth":
        for parent in related:
            if parent.orbit is None or len(att.orbit.pattern) != 2 * len(parent.orbit.pattern):
                continue
            psp, _pbr, _w = _branch_points(parent.orbit, parameter, lo_c if towards == "up" else lo,
                                           hi if towards == "up" else hi_c, "up" if towards == "down" else "down",
                                           budget_s)
            flips = [sp for sp in psp if sp.kind == "flip" and _in(sp.parameter, lo, hi, slack)]
            if flips:
                return _sp_dict(flips[0], parent.signature), (f"born at the flip of {parent.signature} "
                                                              f"(period doubling), located on its branch")
    if inside:
        sp = min(inside, key=lambda s: abs(s.parameter - here))  # the first one met from where it exists
        return _sp_dict(sp, att.signature), (f"{'born' if kind == 'birth' else 'dies'} at a {sp.kind} of its own "
                                             f"branch, located by continuation")
    if br is None:
        return None, why
    reach = (float(br.values.min()), float(br.values.max())) if len(br.values) else (here, here)
    stable = bool(np.all(br.stable)) if len(br.stable) else False
    if _in(lo, reach[0], reach[1], slack) and _in(hi, reach[0], reach[1], slack) and stable:
        return None, (f"missed, not a bifurcation: continuation finds {att.signature} stable through "
                      f"[{lo:.10g}, {hi:.10g}] (its basin was below the census's sampling at the other end)")
    return None, (f"not refined: the branch of {att.signature} spans [{reach[0]:.10g}, {reach[1]:.10g}] with no "
                  f"special point in the interval ({br.end}: {br.message[:120]})")


# -----------------------------------------------------------------------------
# the entry point
# -----------------------------------------------------------------------------


def _seeds_of(census, n: int) -> list:
    """Take-off starts (phase, velocity) of every attractor of a census: ``n`` evenly spread points each."""
    out = []
    r = census.effects.restitution
    for a in census.attractors:
        pts = a.takeoff_points(census.gamma, r)
        if pts.shape[1] == 0:
            continue
        idx = np.unique(np.linspace(0, pts.shape[1] - 1, min(n, pts.shape[1])).round().astype(int))
        for i in idx:
            out.append((float(np.mod(pts[0, i], 2.0 * math.pi)), float(max(pts[1, i], 0.0))))
    return out


def attractors_across(values, *, parameter: str = "gamma", gamma: float | None = None,
                      effects: Effects | None = None, starts=None, n_steps: int | None = None,
                      seeds_per_attractor: int = SEEDS_PER_ATTRACTOR, refine: bool = True,
                      workers: int | None = None, max_seconds=None, progress=None) -> AttractorsAcross:
    """Every attractor followed across a path in Γ (or r), with births, deaths and mergers (module docstring).

    Parameters
    ----------
    values : sequence of float
        The path, in the order to follow (Γ > 1, or r in [0, 1)); at least two values.
    parameter : {"gamma", "restitution"}
    gamma : float, optional
        The fixed Γ of a path in r (required then; refused for a path in Γ).
    effects : Effects, optional
        The model (closed-form; its restitution is the fixed r of a path in Γ, and is replaced
        by each value of a path in r).
    starts : optional
        The fresh starts of every census (as :func:`dynsys.attractors`; default 64 × 64).
    n_steps : int, optional
        Bound on the map steps per start (the census's default).
    seeds_per_attractor : int, default :data:`SEEDS_PER_ATTRACTOR`
        Starts seeded from each attractor of the previous value (0: no seeding).
    refine : bool, default True
        Refine the births and deaths of periodic orbits onto located bifurcations.
    workers : int, optional
        Threads of each census.
    max_seconds : float or Budget, optional
        Wall-clock bound of the whole path: the values not reached are left out (status
        ``TIME_LIMIT``; the result holds the values done).
    progress : bool, optional
        A progress bar over the values (default: when a terminal watches).

    Returns
    -------
    AttractorsAcross
    """
    from dynsys._budget import as_budget
    from dynsys._progress import progress_bar
    from dynsys.orbits.attractors import CENSUS_STEPS, _effects, attractors
    from dynsys.step.limits import check_kernel_gamma

    t0 = _time.perf_counter()
    parameter = check_choice("parameter", parameter, ("gamma", "restitution"))
    try:
        vals = np.asarray([float(v) for v in values], dtype=float)
    except (TypeError, ValueError):
        raise ParameterError("values", values, "must be a sequence of numbers") from None
    if vals.size < 2:
        raise ParameterError("values", list(vals), "must hold at least two values (a path)")
    base = _effects(effects)
    if parameter == "gamma":
        if gamma is not None:
            raise ParameterError("gamma", gamma, "is the path's parameter here: give values, not gamma")
        for v in vals:
            check_kernel_gamma("values", check_gamma("values", float(v)))
    else:
        if gamma is None:
            raise ParameterError("gamma", gamma, "is required for a path in restitution")
        gamma = check_kernel_gamma("gamma", check_gamma("gamma", gamma))
        for v in vals:
            try:
                Effects(restitution=float(v))  # r in [0, 1)
            except ParameterError as exc:
                raise ParameterError("values", float(v), exc.reason) from None
    seeds_per_attractor = int(seeds_per_attractor)
    if seeds_per_attractor < 0:
        raise ParameterError("seeds_per_attractor", seeds_per_attractor, "must be >= 0")
    n_steps = CENSUS_STEPS if n_steps is None else check_positive_int("n_steps", n_steps)
    budget = as_budget(max_seconds)
    censuses, ids, tracks_rows = [], [], {}
    events: list = []
    next_id = 0
    prev = None
    timed_out = False
    bar = progress_bar(progress, total=int(vals.size), desc="attractors across", unit="value")
    try:
        for k, v in enumerate(vals):
            if budget.limited and budget.expired():
                timed_out = True
                break
            g = float(v) if parameter == "gamma" else float(gamma)
            eff = base if parameter == "gamma" else dataclasses.replace(base, restitution=float(v))
            seeds = _seeds_of(prev, seeds_per_attractor) if (prev is not None and seeds_per_attractor) else None
            c = attractors(g, effects=eff, starts=starts, n_steps=n_steps, workers=workers, max_seconds=budget,
                           seeds=seeds or None)
            lab2id: dict = {}
            m: dict = {}
            if prev is not None:
                F = _flow(prev, c)
                m = _match(prev, c, F)
                for la, lb in m.items():
                    lab2id[lb] = ids[-1][la]
            for b in c.attractors:
                if b.label not in lab2id:
                    lab2id[b.label] = next_id
                    next_id += 1
            if prev is not None:
                _events(events, prev, c, ids[-1], lab2id, m, F, float(vals[k - 1]), float(v))
            censuses.append(c)
            ids.append(lab2id)
            prev = c
            if bar is not None:
                bar.update(1)
            if c.status == Status.TIME_LIMIT:
                timed_out = True
                break
    finally:
        if bar is not None:
            bar.close()
    done = vals[:len(censuses)]
    tracks = _tracks(censuses, ids, next_id)
    if refine:
        events = [_refined(e, censuses, ids, done, parameter, budget) for e in events]
    events = tuple(sorted(events, key=lambda e: (min(e.interval), e.kind != "death", e.ids)))
    unres = any(c.unresolved_count for c in censuses)
    status = Status.TIME_LIMIT if timed_out else (Status.PARTIAL if unres else Status.COMPLETED)
    n_b, n_d, n_m = (sum(e.kind == x for e in events) for x in ("birth", "death", "merger"))
    msg = (f"{len(tracks)} attractor(s) over {len(done)} of {vals.size} values of {parameter} "
           f"({done[0]:g} … {done[-1]:g}): {n_b} birth(s), {n_d} death(s), {n_m} merger(s); "
           f"{sum(1 for e in events if e.refined)} refined onto located bifurcations")
    if timed_out:
        msg += f"; {budget.argument} = {budget.max_seconds:g} s ended the path"
    return AttractorsAcross(parameter=parameter, values=np.array(done, dtype=float),
                            gamma=None if parameter == "gamma" else gamma, effects=base, censuses=tuple(censuses),
                            ids=tuple(ids), tracks=tracks, events=events, status=status, message=msg,
                            elapsed_s=_time.perf_counter() - t0)


def _events(events, prev, nxt, prev_ids, lab2id, m, F, p0, p1) -> None:
    """Deaths (previous attractors without a match), births (next ones without one) and mergers (a non-periodic
    next set whose extent holds >= 2 previous sets), with the basin flow of their starts (``F``)."""
    from dynsys.orbits.chaos import natural_measure

    for a in prev.attractors:
        if a.label in m:
            continue
        row = F[a.label]
        tot = max(1, int(row.sum()))
        into = {lab2id[int(lb)]: float(row[lb]) / tot for lb in np.flatnonzero(row[:-1])}
        events.append(AcrossEvent(kind="death", ids=(prev_ids[a.label],), signature=a.signature, interval=(p0, p1),
                                  related=into, note="" if row.sum() else "reached by seeds only at the earlier value"))
    matched_next = set(m.values())
    for b in nxt.attractors:
        if b.label in matched_next:
            continue
        col = F[:, b.label]
        tot = max(1, int(col.sum()))
        came = {prev_ids[int(la)]: float(col[la]) / tot for la in np.flatnonzero(col[:-1])}
        events.append(AcrossEvent(kind="birth", ids=(lab2id[b.label],), signature=b.signature, interval=(p0, p1),
                                  related=came, note="found by the seeds only (no fresh start reaches it)"
                                  if b.evidence.get("found_by") == "seed" else ""))
    for b in nxt.attractors:
        if b.orbit is not None or not b.sample.size:
            continue
        occ = nxt.grid.extent(b.sample[0], b.sample[1])
        covered = []
        for a in prev.attractors:
            if not a.sample.size:
                continue
            pa = natural_measure(nxt.grid, a.sample[0], a.sample[1], cells=(nxt.grid.n_phi, nxt.grid.n_w))
            if float(pa[occ].sum()) >= 0.5:
                covered.append(a)
        if len(covered) >= 2:
            events.append(AcrossEvent(kind="merger", ids=tuple(prev_ids[a.label] for a in covered) +
                                      (lab2id[b.label],), signature=b.signature, interval=(p0, p1),
                                      related={prev_ids[a.label]: 1.0 for a in covered},
                                      note=f"the {b.kind} set at {p1:g} holds the sets of "
                                           + ", ".join(a.signature for a in covered)))


def _tracks(censuses, ids, n) -> tuple:
    out = []
    for tid in range(n):
        sigs, labs, fr, kind = [], [], np.zeros(len(censuses)), None
        for k, (c, m) in enumerate(zip(censuses, ids)):
            lab = next((la for la, t in m.items() if t == tid), None)
            if lab is None:
                sigs.append(None)
                labs.append(None)
                continue
            a = c.attractor(lab)
            kind = kind or a.kind
            sigs.append(a.signature)
            labs.append(int(lab))
            fr[k] = a.fraction
        out.append(Track(id=tid, kind=kind or "", signatures=tuple(sigs), labels=tuple(labs), fractions=fr))
    return tuple(out)


def _refined(e: AcrossEvent, censuses, ids, values, parameter, budget) -> AcrossEvent:
    """The event with its located bifurcation (births and deaths of periodic orbits)."""
    if e.kind == "merger":
        return dataclasses.replace(e, note=e.note or "a merger of non-periodic sets (a crisis: not a continuation "
                                                     "event)")
    p0, p1 = e.interval
    k1 = int(np.flatnonzero(values == p1)[0])
    here = censuses[k1] if e.kind == "birth" else censuses[k1 - 1]
    m = ids[k1] if e.kind == "birth" else ids[k1 - 1]
    lab = next(la for la, t in m.items() if t == e.ids[0])
    att = here.attractor(lab)
    if att.orbit is None:
        return dataclasses.replace(e, note=(e.note + "; " if e.note else "") +
                                   f"a {att.kind} set: its {e.kind} is a crisis, not a continuation event")
    if budget.limited and budget.expired():
        return dataclasses.replace(e, note=(e.note + "; " if e.note else "") + "not refined: the budget ran out")
    related = []
    if e.kind == "birth":
        other = censuses[k1 - 1]
        om = ids[k1 - 1]
        for tid in sorted(e.related, key=lambda t: -e.related[t]):
            la = next((x for x, t in om.items() if t == tid), None)
            if la is not None:
                related.append(other.attractor(la))
    secs = REFINE_SECONDS if not budget.limited else max(0.1, min(REFINE_SECONDS, budget.remaining()))
    refined, note = _refine(e.kind, att, p0, p1, parameter, related, secs)
    return dataclasses.replace(e, refined=refined, note=(e.note + "; " if e.note else "") + note)
