"""Cascade tables and the orbit-family graph along Γ: the consumer of the locators and of continuation.

Units: Γ dimensionless; phases and flight times in rad of plate phase
(tau = ω t); relative velocities in g/ω.  See ``docs/cascade.md``.

:func:`cascade` scans a band with the probe of the attractor reached from rest
(:mod:`dynsys.orbits.itinerary`), locates every change of its signature by
brentq on event functions (:mod:`dynsys.orbits.locators`) and continues every
family it finds as a branch (:mod:`dynsys.orbits.continuation`); for r > 0
:func:`restitution_cascade` follows the period-doubling cascade by continuation
and branch switching.  :func:`family_graph` links the families.

Layering inside ``orbits``: itinerary < locators < continuation < bifurcation
(this module) < loci; nothing below imports this module, so the cascade sits
above the continuation it uses.  The names of the itinerary and the locators
are re-exported here (``dynsys.orbits.bifurcation.probe`` etc., as before the
split).

Closed forms (derivations in ``docs/cascade.md``) are provided as test oracles:
:func:`loss_of_sticking_gamma`, :func:`period_doubling_gamma`,
:func:`grazing_gamma`, :func:`onset_of_sticking_gamma` (period-2n branch,
:func:`doubled_branch`), :func:`virtual_second_flip_gamma`, and
:func:`closed_form_event` (the landing equations of any itinerary solved with
mpmath at :data:`ORACLE_DPS` digits).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time as _time

import numpy as np

from dynsys._validate import ParameterError, check_positive, check_positive_int
from dynsys.results import Result
from dynsys.model.records import Status
from dynsys.orbits.closed_forms import (band_range, doubled_branch, grazing_gamma, loss_of_sticking_gamma,  # noqa: F401
                                        onset_of_sticking_gamma, period_doubling_gamma, virtual_second_flip_gamma)
# re-exported: the itinerary's and the locators' public names, as before the split
from dynsys.orbits.itinerary import (INTERIOR_TRANSIENT, ITINERARY_MAX_IMPACTS, MAX_INTERIOR_IMPACTS,  # noqa: F401
                                     MAX_SIMPLE_IMPACTS, ORACLE_DPS, Itinerary, Landing, Probe, _Maps,
                                     _NOT_CONVERGED, closed_form_event, itinerary, probe)
from dynsys.orbits.locators import (GRAZING_W_TOL, GRID_STEP, KINDS, ROOT_XTOL, BifurcationPoint,  # noqa: F401
                                    LocateError, locate_grazing, locate_loss_of_sticking, locate_onset_of_sticking,
                                    locate_period_doubling, locate_transition, model_band_range)

__all__ = [
    "KINDS",
    "ROOT_XTOL",
    "GRID_STEP",
    "GRID_STEP_MAX",
    "MAX_GRID_POINTS",
    "ITINERARY_MAX_IMPACTS",
    "INTERIOR_TRANSIENT",
    "MAX_INTERIOR_IMPACTS",
    "MAX_SIMPLE_IMPACTS",
    "GRAZING_W_TOL",
    "ORACLE_DPS",
    "MAX_BAND",
    "loss_of_sticking_gamma",
    "period_doubling_gamma",
    "grazing_gamma",
    "doubled_branch",
    "onset_of_sticking_gamma",
    "virtual_second_flip_gamma",
    "closed_form_event",
    "band_range",
    "Landing",
    "Itinerary",
    "itinerary",
    "Probe",
    "probe",
    "BifurcationPoint",
    "locate_transition",
    "locate_loss_of_sticking",
    "locate_period_doubling",
    "locate_onset_of_sticking",
    "locate_grazing",
    "Family",
    "CascadeTable",
    "cascade",
    "family_graph",
    "graph_to_json",
    "write_graphml",
]

GRID_STEP_MAX: float = GRID_STEP
"""Coarsest scan step validated against the default scan in every band: with 0.01 band 3
loses 2 of its 20 points, with 0.02 band 2 loses one (measured).  A coarser
``grid_step`` is computed but its table says ``status=Status.PARTIAL`` and why."""

MAX_GRID_POINTS: int = 200_000
"""Bound on the probes of one cascade scan (~1 ms each): a finer ``grid_step`` is refused."""

MAX_BAND: int = 3
"""Largest band for which :func:`cascade` is provided (Γ up to Γ*_3 ≈ 10.95)."""


# -----------------------------------------------------------------------------
# cascades
# -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, kw_only=True)
class Family:
    """A Γ interval on which the motion from rest keeps one signature.

    Attributes
    ----------
    signature : str
        Orbit signature, or ``"complex"`` for a region without a simple family
        (chaotic bands and windows with more than :data:`MAX_SIMPLE_IMPACTS`
        collisions per period).
    gamma_lo, gamma_hi : float
        The interval (located end points, or scan points for complex regions).
    band : int
    n_windows : int
        For complex regions: number of distinct periodic signatures seen on the scan.
    """

    signature: str
    gamma_lo: float
    gamma_hi: float
    band: int
    n_windows: int = 0

    @property
    def key(self) -> str:
        return f"{self.signature}@[{self.gamma_lo:.10f},{self.gamma_hi:.10f}]"


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class CascadeTable(Result):
    """The bifurcation cascade of one band (result of :func:`cascade`).

    Attributes
    ----------
    band : int
    gamma_range : (float, float)
        Band interval (:func:`band_range`).
    points : tuple of BifurcationPoint
        In increasing Γ.
    families : tuple of Family
        The signature intervals between the points.
    status : str
        ``Status.COMPLETED`` or ``Status.PARTIAL`` (some transition could not be located; see message).
    message : str
    grid_step : float
        Γ step of the bracketing scan.
    elapsed_s : float
        Wall time of the computation, s.
    engine : str
        The engine whose map steps and orbit solves produced the points.
    effects : Effects
        The model (restitution, drag).
    branches : tuple of Branch
        The branches followed by continuation (:mod:`dynsys.orbits.continuation`), each
        with how it ended; the points found on one name it (``point.branch``).
    delta : tuple of dict
        Feigenbaum estimates δ_k = (Γ_k - Γ_{k-1})/(Γ_{k+1} - Γ_k), each with the
        three located flips it is made of (``{"delta", "flips", "periods"}``).
    """

    band: int
    gamma_range: tuple
    points: tuple
    families: tuple
    status: Status = Status.COMPLETED
    message: str = ""
    grid_step: float = GRID_STEP
    elapsed_s: float = math.nan
    engine: str = "kernel"
    effects: object = None
    branches: tuple = ()
    delta: tuple = ()

    def __post_init__(self):
        from dynsys.config.effects import Effects

        if self.effects is None:
            object.__setattr__(self, "effects", Effects())
        object.__setattr__(self, "status", Status(self.status))

    _figure = "dynsys.explore.plot:cascade_table"

    def to_xarray(self):
        """The table as an ``xarray.Dataset`` along ``point`` and ``family`` (the layout of
        :func:`dynsys.explore.labelled.cascade_to_xarray`, CF units, engine/effects/status attributes)."""
        from dynsys.results import dataset

        pts, fams = self.points, self.families
        S = object

        def col(vals, dtype=None):
            return np.array(vals, dtype=dtype)

        point = {
            "gamma": (col([p.gamma for p in pts], float), "1", "Γ of the bifurcation"),
            "kind": (col([p.kind for p in pts], S), "", "kind of bifurcation"),
            "before": (col([p.before for p in pts], S), "", "orbit signature just below Γ"),
            "after": (col([p.after for p in pts], S), "", "orbit signature just above Γ"),
            "located": (col([bool(p.located) for p in pts], bool), "1", "root of an event function (else an estimate)"),
            "uncertainty": (col([p.uncertainty for p in pts], float), "1", "bound on the error in Γ"),
            "landing": (col([-1 if p.landing is None else p.landing for p in pts], np.int64), "1",
                        "index of the itinerary landing at the event (-1: none)"),
            "edge": (col([p.edge for p in pts], S), "", "window edge or condition of the event"),
            "relative_velocity": (col([p.relative_velocity for p in pts], float), "g/ω",
                                  "landing relative velocity at the event"),
            "phase": (col([p.phase for p in pts], float), "rad", "an impact phase of the orbit at the event"),
            "detail": (col([p.detail for p in pts], S), "", "what happens"),
        }
        family = {
            "family_signature": (col([f.signature for f in fams], S), "", "orbit signature of the family"),
            "family_gamma_lo": (col([f.gamma_lo for f in fams], float), "1", "lower end of the family's Γ interval"),
            "family_gamma_hi": (col([f.gamma_hi for f in fams], float), "1", "upper end of the family's Γ interval"),
            "family_n_windows": (col([f.n_windows for f in fams], np.int64), "1",
                                 "periodic windows seen in a complex region"),
        }
        variables = {k: (("point",), v, u, ln) for k, (v, u, ln) in point.items()}
        variables.update({k: (("family",), v, u, ln) for k, (v, u, ln) in family.items()})
        return dataset(variables, record=self,
                       coords={"point": (("point",), np.arange(len(pts)), "1", "bifurcation point"),
                               "family": (("family",), np.arange(len(fams)), "1", "orbit family")},
                       attrs={"band": self.band, "gamma_range": list(self.gamma_range), "grid_step": self.grid_step,
                              "elapsed_s": self.elapsed_s, "delta": list(self.delta)})

    @property
    def deltas(self) -> tuple:
        """The δ estimates alone (floats)."""
        return tuple(d["delta"] for d in self.delta)

    def __repr__(self) -> str:
        pts = ", ".join(f"{p.kind}@{p.gamma:.10g}" for p in self.points)
        eff = "" if self.effects.is_paper else f", effects={', '.join(self.effects.selected)}"
        return (f"CascadeTable(band {self.band}{eff}, {len(self.points)} points [{pts}], "
                f"{len(self.branches)} branches, status={self.status!s}, engine={self.engine!r})")

    def __iter__(self):
        return iter(self.points)

    def __len__(self):
        return len(self.points)

    def of_kind(self, kind: str) -> list:
        return [p for p in self.points if p.kind == kind]

    @classmethod
    def from_dict(cls, d: dict) -> "CascadeTable":
        """Inverse of :meth:`to_dict` (e.g. to rebuild tables saved as JSON)."""
        if isinstance(d, cls):
            return d
        fields = {f.name for f in dataclasses.fields(BifurcationPoint)}
        nan_if_none = ("relative_velocity", "phase", "uncertainty")
        pts = tuple(BifurcationPoint(**{k: (math.nan if (k in nan_if_none and v is None) else v)
                                        for k, v in p.items() if k in fields}) for p in d["points"])
        fams = tuple(Family(**f) for f in d["families"])
        from dynsys.config.effects import Effects

        eff = Effects.from_dict(d.get("effects"))
        branches = ()
        if d.get("branch_records"):
            from dynsys.orbits.branch import Branch
            if hasattr(Branch, "from_dict"):
                branches = tuple(Branch.from_dict(b) for b in d["branch_records"])
        elapsed = d.get("elapsed_s")
        return cls(band=d["band"], gamma_range=tuple(d["gamma_range"]), points=pts, families=fams,
                   status=Status(d.get("status", Status.COMPLETED)), message=d.get("message", ""),
                   grid_step=d.get("grid_step", GRID_STEP) if d.get("grid_step") is not None else math.nan,
                   elapsed_s=math.nan if elapsed is None else float(elapsed), engine=d.get("engine", "kernel"),
                   effects=eff, branches=branches, delta=tuple(d.get("delta", ())))

    def to_dict(self) -> dict:
        """``{"band", "points": [...], ...}`` as printed by ``dynsys cascade --json``."""
        return {
            "band": self.band,
            "points": [p.to_dict() for p in self.points],
            "gamma_range": list(self.gamma_range),
            "families": [dataclasses.asdict(f) for f in self.families],
            "status": self.status,
            "message": self.message,
            "grid_step": self.grid_step,
            "elapsed_s": self.elapsed_s,
            "engine": self.engine,
            "effects": self.effects.to_dict(),
            "branches": [_branch_summary(b) for b in self.branches],
            "branch_records": [b.to_dict() for b in self.branches],  # the branches themselves (from_dict)
            "delta": list(self.delta),
            "units": {"gamma": "dimensionless Γ = 4π²f²A/g", "relative_velocity": "g/ω", "phase": "rad"},
        }


def _branch_summary(b) -> dict:
    """A followed branch in a cascade table's JSON: what it was, where it went, how it ended."""
    lo, hi = b.range
    st = np.asarray(b.stable, dtype=bool)
    cut = np.flatnonzero(np.diff(st.astype(np.int8))) + 1
    edges = np.concatenate([[0], cut, [len(st)]]).astype(int)
    unstable = [sorted((float(b.values[a]), float(b.values[e - 1]))) for a, e in zip(edges[:-1], edges[1:])
                if len(st) and not st[a]]
    return {"signature": b.signature, "parameter": b.parameter, "range": [lo, hi], "points": len(b),
            "unstable_points": int(np.count_nonzero(~st)), "unstable_ranges": unstable,
            "special_points": [{"kind": sp.kind, "parameter": sp.parameter, "precision": sp.precision}
                               for sp in b.special_points],
            "end": b.end, "status": b.status.value, "message": b.message}


CASCADE_MIN_POINTS: int = 4
"""Scan points the grid must put inside the narrowest interval between the band's
closed-form events (its ends Γ*_{n-1}, Γ*_n, the loss of sticking Γ_cn and the flip
sqrt(n²π²+4)); a coarser grid cannot resolve the band and is refused."""

def cascade(band: int | None = None, *, grid_step: float = GRID_STEP, engine=None, impact_law=None,
            effects=None, progress: bool | None = None, max_period: int = 64, branches: bool = True,
            max_seconds=None) -> CascadeTable:
    """The bifurcation cascade of the motion from rest in band n (Γ*_{n-1} < Γ <= Γ*_n).

    1. Probe the attractor reached from rest (:func:`probe`) on a grid of step
       ``grid_step`` over the band (plus a margin past Γ*_n).
    2. Runs of equal *simple* signature (at most :data:`MAX_SIMPLE_IMPACTS`
       collisions per period) become families; the others are merged into
       complex regions.
    3. Each change between neighbouring grid points that bounds a simple family
       is located by :func:`locate_transition` (brentq, to :data:`ROOT_XTOL`).
       A complex region gets a ``chaos-onset`` estimate at its first grid point
       with positive Lyapunov exponent and no short attracting orbit.

    Parameters
    ----------
    band : int
        1 <= band <= :data:`MAX_BAND`.
    grid_step : float, default :data:`GRID_STEP` (5e-3)
    engine, impact_law
        See :func:`dynsys.orbits.returnmap.impact_map`.
        The table records the engine.
    progress : bool, optional
        Progress bar over the scan (default: when a terminal or a notebook is watching;
        the scan is ~1 s on the kernel, ~15 s on heyoka).
    branches : bool, default True
        r = 0: also continue the branches of the band's families without a sticking
        collision (pseudo-arclength, through their flips into their unstable parts,
        and the doubled branches born there); the table lists them (``branches``)
        and each point found on one names it (``point.branch``).
    max_period : int, default 64
        r > 0: the cascade is followed up to the flip that creates this period.
    effects : Effects, optional
        The model's effects (default: the paper's).  With restitution r > 0 the
        cascade is that of the orbit with one impact per ``band`` cycles (default
        1) up to period 64, with Feigenbaum δ estimates:
        :func:`restitution_cascade` (continuation and branch switching).  Drag has no closed form:
        the engine is heyoka built with the drag term.
    max_seconds : float, Budget or None, default None
        Wall-clock budget (:mod:`dynsys._budget`).  r = 0: polled between the scan's
        probes (a scan it ends returns no points, status ``TIME_LIMIT``) and shared by
        the branches (a branch it ends stops there, the table is ``TIME_LIMIT``);
        r > 0: shared by the continuations (:func:`restitution_cascade`).

    Returns
    -------
    CascadeTable
        One table for every effect set (r > 0: ``branches`` and ``delta`` are filled).
    """
    from dynsys.config.effects import Effects, check_effects

    effects = check_effects(effects)
    if impact_law is not None and getattr(impact_law, "restitution", 0.0) > 0.0:
        effects = Effects(restitution=impact_law.restitution, drag=None if effects is None else effects.drag)
        impact_law = None
    if effects is not None and effects.restitution > 0.0:
        return restitution_cascade(effects, n=1 if band is None else check_positive_int("band", band),
                                   engine=engine, max_period=max_period, max_seconds=max_seconds)
    if band is None:
        raise ParameterError("band", band, "is required for the r = 0 cascade (1..%d)" % MAX_BAND)
    band = check_positive_int("band", band)
    if band > MAX_BAND:
        raise ParameterError("band", band, f"cascades are provided for bands 1..{MAX_BAND}")
    grid_step = check_positive("grid_step", grid_step)
    if not math.isfinite(1.0 / grid_step):  # a subnormal step: its point count is not a number
        raise ParameterError("grid_step", grid_step, "too small: 1/step overflows a double")
    from dynsys._budget import as_budget

    budget = as_budget(max_seconds)
    ctx = _Maps(engine, impact_law, effects)
    lo, hi = model_band_range(band, _ctx=ctx)
    events = sorted({lo, hi} | {x for x in (loss_of_sticking_gamma(band), period_doubling_gamma(band)) if lo < x < hi})
    finest = min(b - a for a, b in zip(events, events[1:]))
    if grid_step > finest / CASCADE_MIN_POINTS:
        raise ParameterError("grid_step", grid_step, f"too coarse to resolve band {band}: its closed-form events "
                             f"{', '.join(f'{x:.4f}' for x in events)} lie {finest:.4f} apart, and the scan needs "
                             f"{CASCADE_MIN_POINTS} points between them: grid_step <= {finest / CASCADE_MIN_POINTS:.4g}")
    t0 = _time.perf_counter()
    g_lo = lo + 1e-9
    g_hi = hi + min(0.05, 0.5 * (model_band_range(band + 1, _ctx=ctx)[1] - hi))
    n = math.ceil((g_hi - g_lo) / grid_step)
    if n > MAX_GRID_POINTS:
        raise ParameterError("grid_step", grid_step, f"too fine: needs {n:.3g} probes of band {band}, more than "
                                                     f"MAX_GRID_POINTS = {MAX_GRID_POINTS}")
    n = int(n)
    from dynsys._progress import progress_bar

    bar = progress_bar(progress, total=n + 1, desc=f"cascade band {band} ({ctx.name})", unit="Γ")
    probes = []
    try:
        for i in range(n + 1):
            if budget.expired():
                return CascadeTable(band=band, gamma_range=(lo, hi), points=(), families=(),
                                    status=Status.TIME_LIMIT, grid_step=grid_step, engine=ctx.name,
                                    effects=ctx.map.effects, elapsed_s=_time.perf_counter() - t0,
                                    message=budget.message(f"the scan ended after {i} of {n + 1} probes: "
                                                           "nothing located"))
            probes.append(probe(g_lo + (g_hi - g_lo) * i / n, _ctx=ctx))
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    # blocks: maximal runs of one simple signature ("family"), or of anything else ("complex")
    blocks = []  # [kind, i0, i1, signature]
    for i, p in enumerate(probes):
        kind = "family" if p.simple else "complex"
        key = p.signature if kind == "family" else "complex"
        if blocks and blocks[-1][0] == kind and blocks[-1][3] == key:
            blocks[-1][2] = i
        else:
            blocks.append([kind, i, i, key])
    points, problems = [], []
    if band == 1:
        points.append(BifurcationPoint(gamma=1.0, kind="lift-off", before="rest", after=probes[0].signature,
                                       detail="Γ sin tau = 1 first has a root (Eq. (1)): the ball starts to leave "
                                              "the plate once per cycle"))
    # located Γ of the lower and upper end of every block (None: not located)
    ends = [[None, None] for _ in blocks]
    ends[0][0] = lo

    def locate(i, anchor):
        pa, pb = probes[i], probes[i + 1]
        try:
            return locate_transition(pa.gamma, pb.gamma, pa, pb, anchor=anchor, _ctx=ctx)
        except (LocateError, RuntimeError, ValueError) as exc:
            problems.append(f"Γ in [{pa.gamma:.6f}, {pb.gamma:.6f}] {pa.signature} -> {pb.signature}: {exc}")
            return None

    for k in range(len(blocks) - 1):
        left, right = blocks[k], blocks[k + 1]
        i = left[2]
        if left[0] == "family":
            # where the left family ends (for family|family this is the shared event)
            pt = locate(i, "left")
            if pt is not None:
                points.append(pt)
                ends[k][1] = pt.gamma
                ends[k + 1][0] = pt.gamma
        else:
            # complex|family: where the right family starts
            pt = locate(i, "right")
            if pt is not None:
                points.append(pt)
                ends[k][1] = pt.gamma
                ends[k + 1][0] = pt.gamma
        if right[0] == "complex":
            # chaos-onset estimate: first grid point without a short orbit and with λ_Lyap > 0
            for j in range(right[1], right[2] + 1):
                p = probes[j]
                if p.signature == _NOT_CONVERGED and p.lyapunov > 0.0:
                    points.append(BifurcationPoint(
                        gamma=p.gamma, kind="chaos-onset", before=probes[j - 1].signature, after=_NOT_CONVERGED,
                        located=False, uncertainty=probes[j].gamma - probes[j - 1].gamma,
                        detail="estimate: first scan point without an attracting orbit of <= %d impacts and "
                               "with Lyapunov exponent %.3g per impact (> 0)" % (MAX_INTERIOR_IMPACTS, p.lyapunov)))
                    break
    # points located past the band end (in the margin scanned to bracket the
    # grazing at Γ*_n) belong to the next band: dropped, and the message says so
    beyond = [p for p in points if p.gamma > hi + 1e-9]
    points = [p for p in points if p.gamma <= hi + 1e-9]
    points.sort(key=lambda p: p.gamma)
    families = []
    for k, blk in enumerate(blocks):
        e0 = ends[k][0] if ends[k][0] is not None else probes[blk[1]].gamma
        e1 = ends[k][1] if ends[k][1] is not None else min(hi, probes[blk[2]].gamma)
        e0, e1 = max(e0, lo), min(e1, hi)
        if not e0 < e1:
            continue
        if blk[0] == "family":
            families.append(Family(signature=blk[3], gamma_lo=e0, gamma_hi=e1, band=band))
        else:
            sigs = {probes[j].signature for j in range(blk[1], blk[2] + 1)} - {_NOT_CONVERGED}
            families.append(Family(signature="complex", gamma_lo=e0, gamma_hi=e1, band=band, n_windows=len(sigs)))
    notes = list(problems)
    if grid_step > GRID_STEP_MAX:
        notes.append(f"grid_step {grid_step:g} is coarser than GRID_STEP_MAX = {GRID_STEP_MAX:g}: families "
                     "narrower than the step can be missing (status partial)")
    status = Status.COMPLETED if not notes else Status.PARTIAL
    if beyond:
        notes.append("located beyond the band end Γ*_%d = %.12g (left to band %d): %s" % (
            band, hi, band + 1, ", ".join(f"{p.kind} at Γ = {p.gamma:.12g}" for p in beyond)))
    brs = []
    if branches:
        from dynsys.orbits.continuation import KNOWN_EVENTS

        # the branches end at the events the table has located (checked on each branch, not assumed),
        # and at the grazing where the band starts (located here: it is the previous band's point)
        start = _band_start_event(ctx, band, lo, probes[0]) if band > 1 else None
        token = KNOWN_EVENTS.set(tuple(points) + tuple(beyond) + ((start,) if start is not None else ()))
        try:
            brs, bnotes = _band_branches(ctx, blocks, probes, lo, g_hi, budget)
        finally:
            KNOWN_EVENTS.reset(token)
        notes.extend(bnotes)
        if any(b.end == "time" for b in brs) or (budget.limited and budget.expired()):
            status = Status.TIME_LIMIT
            notes.append(budget.message("branches stopped"))
        points = [_on_branch(p, brs) for p in points]
    return CascadeTable(band=band, gamma_range=(lo, hi), points=tuple(points), families=tuple(families),
                        status=status, message="; ".join(notes), grid_step=grid_step,
                        elapsed_s=_time.perf_counter() - t0, engine=ctx.name, effects=ctx.map.effects,
                        branches=tuple(brs))


def _band_start_event(ctx, band, lo, first):
    """The grazing at the start of band n > 1 (Γ*_{n-1}), located on the take-off itinerary, or None.

    The band's first family (sticking) is born there from the previous band's last one; the
    event is bracketed from just below ``lo`` (the band's start: the model's Γ*_{n-1}) to the
    scan's first probe and located like every table point (:func:`locate_transition`, anchored
    on the band's side).  Only the branches use it (the previous band's table lists it).
    """
    if not first.sticking:
        return None
    a = lo - 1e-3
    try:
        pa = probe(a, _ctx=ctx)
        if pa.signature == first.signature:
            return None
        pt = locate_transition(a, first.gamma, pa, first, anchor="right", _ctx=ctx)
    except (LocateError, RuntimeError, ValueError):
        return None
    return pt if pt.kind == "grazing" and pt.after == first.signature else None


BRANCH_MATCH_TOL: float = 1e-9
"""A located point of the scan and a special point of a branch within this (in Γ) are the same event."""


STICKING_DS_MAX: float = 0.5
"""Largest arclength step of the cascade's sticking branches (the default ``ds_max`` is 0.05).

A sticking orbit is the take-off itinerary, superstable (multipliers 0) and a smooth
function of Γ between its nonsmooth ends: it has no fold or flip to step over, and the
corrector's reach (:data:`dynsys.orbits.continuation.CORRECTOR_REACH`) still bounds each
step.  Its ends are located as on any branch, so the points do not depend on the step
(``tests/test_continuation.py``); the branch has fewer points (1T:S of band 1: 103 instead of 383)."""

def _band_branches(ctx, blocks, probes, lo, hi, budget=None):
    """The branches of the band's families, continued both ways.

    Every family of the scan is continued by pseudo-arclength
    (:func:`dynsys.orbits.continuation.continue_orbit`) over the band: families
    without a sticking collision through their flips into their unstable
    continuation (which no scan of the attractor from rest can see), the doubled
    branch born at each flip too when the scan has not found it (branch switching);
    sticking families (superstable, multiplier 0, for as long as they exist) to
    their ends, located on the take-off itinerary.
    """
    from dynsys.orbits.continuation import ContinuationParameters, continue_orbit, switch_at_flip

    out, notes = [], []
    sticking = ContinuationParameters(ds_max=STICKING_DS_MAX)

    def have(sig, g):
        return any(b.signature == sig and b.range[0] - 1e-9 <= g <= b.range[1] + 1e-9 for b in out)

    def born(flip, period):
        # a branch of twice the period already meets this flip (its branch point was located there)
        return any(b.period == 2 * period and any(abs(q.parameter - flip.parameter) <= BRANCH_MATCH_TOL
                                                  for q in b.of_kind("branch-point")) for b in out)

    seeds = []
    for blk in blocks:
        if blk[0] != "family":
            continue
        p = probes[(blk[1] + blk[2]) // 2]
        seeds.append((p.gamma, p.phase, p.period, p.impacts, blk[3], None))
    for _ in range(3 * len(seeds) + 4):  # bounded: each seed once, plus the doubled branches found
        if not seeds:
            break
        g, phase, period, impacts, sig, parent = seeds.pop(0)
        if have(sig, g) or (parent is not None and born(parent, period // 2)):
            continue
        if budget is not None and budget.expired():
            notes.append(f"branch of {sig} at Γ = {g:.6f} not started: out of time")
            continue
        orb = ctx.solve(g, phase, period, impacts)
        if not orb.converged:
            notes.append(f"branch of {sig} at Γ = {g:.6f} not started: {orb.message}")
            continue
        try:
            br = continue_orbit(orb, "gamma", (lo, hi), engine=ctx.map.engine, max_seconds=budget, nonsmooth="stop",
                                settings=sticking if "S" in orb.pattern else None)
        except ParameterError as exc:
            notes.append(f"branch of {sig} at Γ = {g:.6f} not continued: {exc}")
            continue
        out.append(br)
        for sp in br.of_kind("flip"):
            if born(sp, br.period):
                continue  # a doubled branch known
            sw = switch_at_flip(br, sp)
            if sw is not None and not have(sw[0].signature, sw[1]):
                o2, g2 = sw
                seeds.append((g2, float(o2.phases[0]), o2.period, o2.impacts_per_period, o2.signature, sp))
    return out, notes


def _on_branch(p, brs):
    """The point with ``branch`` set to the branch whose special point it is (within :data:`BRANCH_MATCH_TOL`)."""
    for i, b in enumerate(brs):
        for sp in b.special_points:
            if sp.kind != "range-end" and abs(sp.parameter - p.gamma) <= BRANCH_MATCH_TOL:
                return dataclasses.replace(p, branch=i)
    return p


CASCADE_MIN_POINTS: int = 4


# -----------------------------------------------------------------------------
# the r > 0 cascade: continuation and branch switching
# -----------------------------------------------------------------------------

CASCADE_MAX_LEVEL: int = 8
"""Bound on period doublings followed by the r > 0 cascade (period 2^8 n)."""

_SP_KIND = {"fold": "saddle-node", "flip": "period-doubling", "neimark-sacker": "neimark-sacker",
            "loss-of-sticking": "loss-of-sticking", "onset-of-sticking": "onset-of-sticking", "grazing": "grazing",
            "chatter-onset": "chatter-onset", "chatter-end": "chatter-end", "pattern-change": "complex-boundary"}


NEXT_FLIP_REACH: float = 4.0
"""Past two flips of the r > 0 cascade the doubled branch is followed this many times the last flip
interval beyond its flip (the intervals shrink by δ_r > 1: 4.6 dissipative, 8.7 as r -> 1)."""


def _seed_orbit(mp, n, r, deadline=None):
    """The period-n bouncing orbit (one impact per n cycles) at some Γ, by Newton.

    The closed form (:func:`dynsys.orbits.closed_forms.period_n_orbit`) gives only the
    Newton guess and the Γ interval to try (between its fold and flip); the orbit is
    the map's.  Returns (Γ, orbit) or None; past ``deadline`` (``time.monotonic()``)
    the Newton solves stop and None is returned (the caller sees the deadline).
    """
    from dynsys.orbits.closed_forms import flip_gamma, period_n_orbit, saddle_node_gamma
    from dynsys.orbits.returnmap import ORBIT_TOL, _solve

    g_sn, g_pd = max(saddle_node_gamma(r, n), 1.0), flip_gamma(r, n)
    for frac in (0.5, 0.7, 0.3, 0.85, 0.15, 0.95):
        g = g_sn + frac * (g_pd - g_sn)
        cf = period_n_orbit(g, r, n)
        if not cf["exists"]:
            continue
        orb = _solve(mp, g, (cf["phase"], cf["w_minus"]), n, 1, ORBIT_TOL, deadline=deadline)
        if orb.converged and orb.pattern == "I" and orb.period == n:
            return g, orb
        if orb.status == Status.TIME_LIMIT:
            return None
    return None


def _point_from(sp, br, before, after, index):
    kind = _SP_KIND.get(sp.kind, "complex-boundary")
    return BifurcationPoint(gamma=sp.parameter, kind=kind, before=before, after=after, located=sp.located,
                            uncertainty=max(sp.precision, 0.0), edge="multiplier" if kind in (
                                "saddle-node", "period-doubling", "neimark-sacker") else "",
                            detail=sp.detail, phase=float(sp.state[0]), relative_velocity=float(sp.state[1]),
                            branch=index)


def restitution_cascade(effects, n: int = 1, *, engine=None, max_period: int = 64,
                        max_seconds: float | None = None) -> CascadeTable:
    """The period-doubling cascade of the orbit with one impact per n cycles, r > 0, by continuation.

    1. the period-n bouncing orbit is solved by Newton (from its closed form, a guess only);
    2. its branch is continued down in Γ (pseudo-arclength,
       :func:`dynsys.orbits.continuation.continue_orbit`) through its fold — the
       saddle-node where it is born with an unstable partner, whose branch is then
       followed back up to the seed's Γ — or to the nonsmooth event that ends it (at
       small r a grazing), and up to its flip;
    3. at each flip the period-doubled orbit is found (branch switching,
       :func:`dynsys.orbits.continuation.switch_at_flip`) and its branch continued
       up to its own flip, until the flip that creates ``max_period``·n or a branch
       ends otherwise (at small r a chatter begins: the r > 0 form of the paper's
       onset of sticking).

    Every point is located on a branch (fold and flip by brentq on det(M ∓ I)
    along the arclength), never taken from a closed form.

    Returns
    -------
    CascadeTable
        ``points`` (saddle-node or the branch's lower end, then the flips, then how
        the last branch ended), ``branches`` (each followed branch and how it ended),
        ``delta`` (δ estimates with their flips).
    """
    from dynsys.orbits.continuation import ContinuationParameters, continue_orbit, switch_at_flip
    from dynsys.orbits.returnmap import mapper

    t0 = _time.perf_counter()
    r = effects.restitution
    max_period = check_positive_int("max_period", max_period)
    from dynsys._budget import as_budget

    budget = as_budget(max_seconds)  # seconds, a shared Budget, or None (dynsys._budget)
    deadline = _time.monotonic() + budget.remaining() if budget.limited else None
    mp = mapper(engine, None, effects)
    seed = _seed_orbit(mp, n, r, deadline)
    table = dict(band=n, engine=mp.name, effects=mp.effects, grid_step=math.nan)
    if seed is None and budget.expired():
        return CascadeTable(gamma_range=(math.nan, math.nan), points=(), families=(), status=Status.TIME_LIMIT,
                            message=budget.message(f"the period-{n} bouncing orbit was still being solved by "
                                                   "Newton"), elapsed_s=_time.perf_counter() - t0, **table)
    if seed is None:
        return CascadeTable(gamma_range=(math.nan, math.nan), points=(), families=(), status=Status.PARTIAL,
                            message=f"the period-{n} bouncing orbit was not found by Newton", elapsed_s=
                            _time.perf_counter() - t0, **table)
    g0, orb = seed
    from dynsys.orbits.closed_forms import flip_gamma

    span = flip_gamma(r, n) - max(1.0, g0 * 0.5)
    lo, hi = 1.0 + 1e-9, g0 + 3.0 * max(span, 0.5)
    settings = ContinuationParameters(ds=min(1e-3, 0.01 * span), ds_max=max(0.02 * span, 1e-6))
    left = lambda: None if deadline is None else max(deadline - _time.monotonic(), 1e-3)  # noqa: E731
    # down through the fold onto the saddle branch (its unstable partner), back up to g0
    down = continue_orbit(orb, "gamma", (lo, g0), direction="down", settings=settings, max_seconds=left(),
                          nonsmooth="stop")
    branches = [down]
    points = []
    sig = orb.signature
    low = [sp for sp in down.special_points if sp.kind != "range-end"]
    if low:
        # the down part is stored far end first: the event nearest the seed (the highest index)
        # is where the family is born (its fold), not an event further along the saddle
        sp = max(low, key=lambda s: s.index)
        points.append(_point_from(sp, down, "none" if sp.kind == "fold" else "other", sig, 0))
    up = continue_orbit(orb, "gamma", (g0, hi), direction="up", settings=settings, stop_at=("flip",), nonsmooth="stop",
                        max_seconds=left())
    branches.append(up)
    flips, periods = [], []
    status, message = Status.COMPLETED, ""
    cur, period = up, n
    for level in range(CASCADE_MAX_LEVEL + 1):  # bounded: one flip per level
        fl = cur.of_kind("flip")
        if not fl:
            ends = [sp for sp in cur.special_points if sp.kind not in ("range-end",)]
            if ends:
                sp = ends[-1]
                points.append(_point_from(sp, cur, cur.signature, "other", len(branches) - 1))
            status = Status.COMPLETED if period >= max_period * n else Status.PARTIAL
            if status == Status.PARTIAL and cur.status == Status.TIME_LIMIT:
                status = Status.TIME_LIMIT  # the budget ended the branch, not the branch's own end
            message = (f"the {cur.signature} branch ends without a flip: {cur.message}" if status != Status.COMPLETED
                       else "")
            break
        sp = fl[0]
        flips.append(sp.parameter)
        periods.append(period)
        sw = switch_at_flip(cur, sp) if period * 2 <= max_period * n * 2 else None
        new_sig = sw[0].signature if sw is not None else f"{2 * period}T"
        points.append(_point_from(sp, cur, cur.signature, new_sig, len(branches) - 1))
        if period * 2 >= max_period * n:
            break
        if sw is None:
            status, message = Status.PARTIAL, f"the doubled orbit was not found after the flip at Γ = {sp.parameter!r}"
            break
        o2, g2 = sw
        # the doubled branch's range from the flip sequence: past the first flip the next one can lie
        # anywhere up to the cascade's range (as r -> 1 the 2 -> 4 flip is ~50 times farther from the
        # period-1 flip than the seed is: r = 0.95); past two flips the intervals shrink (δ > 1), and
        # four times the last interval holds the next one
        if len(flips) > 1:
            gap = sp.parameter - flips[-2]
            top = sp.parameter + NEXT_FLIP_REACH * gap
        else:
            gap = sp.parameter - g0
            top = hi
        st2 = ContinuationParameters(ds=max(gap / 200.0, 1e-10), ds_min=1e-13,
                                     ds_max=max(gap / 8.0, (top - g2) / 200.0, 1e-9))
        cur = continue_orbit(o2, "gamma", (g2, max(top, g2 + 1e-6)), direction="up", settings=st2,
                             nonsmooth="stop", stop_at=("flip",), max_seconds=left())
        branches.append(cur)
        period *= 2
        if cur.status == Status.TIME_LIMIT:
            status, message = Status.TIME_LIMIT, "the wall-clock budget ran out"
            break
    deltas = tuple({"delta": (flips[i] - flips[i - 1]) / (flips[i + 1] - flips[i]),
                    "flips": (flips[i - 1], flips[i], flips[i + 1]),
                    "periods": (periods[i - 1], periods[i], periods[i + 1])}
                   for i in range(1, len(flips) - 1))
    points.sort(key=lambda p: p.gamma)
    fams = tuple(Family(signature=b.signature, gamma_lo=float(b.values[b.stable].min()),
                        gamma_hi=float(b.values[b.stable].max()), band=n)
                 for b in branches if np.any(b.stable))
    rng = (points[0].gamma, points[-1].gamma) if points else (math.nan, math.nan)
    return CascadeTable(gamma_range=rng, points=tuple(points), families=fams, status=status, message=message,
                        elapsed_s=_time.perf_counter() - t0, branches=tuple(branches), delta=deltas, **table)


# -----------------------------------------------------------------------------
# the orbit-family graph
# -----------------------------------------------------------------------------


def family_graph(tables):
    """Directed graph of orbit families (nodes) and bifurcations (edges) along Γ.

    Parameters
    ----------
    tables : iterable of CascadeTable
        Usually ``[cascade(n) for n in (1, 2, 3)]``.

    Returns
    -------
    networkx.DiGraph
        Node id ``"<signature>@[lo,hi]"`` with attributes ``signature``,
        ``gamma_lo``, ``gamma_hi``, ``band``, ``complex`` (bool), ``n_windows``;
        an edge from the family below to the family above each located point
        with attributes ``kind``, ``gamma``, ``detail``.  Families continuing
        across a band boundary are merged.  A node ``"rest"`` precedes lift-off.
    """
    import networkx as nx

    G = nx.DiGraph()
    fams = []
    for t in tables:
        for f in t.families:
            if fams and fams[-1].signature == f.signature and abs(fams[-1].gamma_hi - f.gamma_lo) < 1e-9:
                prev = fams.pop()
                f = Family(signature=f.signature, gamma_lo=prev.gamma_lo, gamma_hi=f.gamma_hi, band=prev.band,
                           n_windows=f.n_windows)
            fams.append(f)
    pts = sorted((p for t in tables for p in t.points), key=lambda p: p.gamma)
    G.add_node("rest", signature="rest", gamma_lo=0.0, gamma_hi=1.0, band=0, complex=False, n_windows=0)
    for f in fams:
        G.add_node(f.key, signature=f.signature, gamma_lo=f.gamma_lo, gamma_hi=f.gamma_hi, band=f.band,
                   complex=f.signature == "complex", n_windows=f.n_windows)
    nodes = ["rest"] + [f.key for f in fams]
    los = [0.0] + [f.gamma_lo for f in fams]
    for p in pts:
        if not p.located:
            continue
        # the family that starts at this point, and the one before it
        k = min(range(len(los)), key=lambda i: abs(los[i] - p.gamma))
        if k == 0 or abs(los[k] - p.gamma) > 1e-9:
            continue
        G.add_edge(nodes[k - 1], nodes[k], kind=p.kind, gamma=p.gamma, detail=p.detail)
    return G


def graph_to_json(G) -> str:
    """The family graph as node-link JSON (networkx.node_link_data)."""
    import networkx as nx

    return json.dumps(nx.node_link_data(G, edges="edges"), indent=2)


def write_graphml(G, path) -> None:
    """Write the family graph as GraphML (all attributes are str/float/int/bool)."""
    import networkx as nx

    nx.write_graphml(G, path)
