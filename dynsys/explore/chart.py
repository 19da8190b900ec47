"""The (Γ, r) chart of the ball with restitution: fold and flip loci, chattering and grazing boundaries.

:func:`chart` computes, for r in a range (default [0.01, 0.95]):

1. the cascade at one seed restitution (:func:`dynsys.orbits.bifurcation.cascade`,
   continuation and branch switching: the period-1 fold and the flips of the
   period-1, 2, 4, ... orbits, located on their Γ-branches);
2. from each located fold and flip, its locus in (Γ, r) by two-parameter
   continuation (:func:`dynsys.orbits.loci.continue_locus`), ended at the range, at
   Γ = 1, or at a codimension-two point where the locus's orbit grazes or starts to
   chatter;
3. the *chattering boundary*: at each r of a grid, the branch of the chattering
   orbit (one impact per cycle whose rebounds chatter and stick, ``1T:C``, the
   attractor from rest just above Γ = 1) continued up in Γ to its end, located on
   the branch;
4. the *grazing boundary* of the bouncing orbit: at each grid r, the period-1
   bouncing branch continued down from its flip (on the flip locus) to its lower
   end — the fold where it exists as a genuine flight, else a grazing (a flight
   meets the plate tangentially) located on the branch;
5. the cascade's accumulation Γ_∞(r) estimated from the flip loci themselves
   (Γ_∞ ≈ Γ_k + (Γ_k - Γ_{k/2})/(δ_r - 1), δ_r the ratio of the last two flip
   intervals at that r): past it the cascade has reached chaos.

Regions: below the chattering boundary the chattering orbit exists (it coexists
with the bouncing orbits above their lower end: the chart does not say which one
a start reaches — ``dynsys attractors`` does); between the period-1 lower end and
the first flip the period-1 bouncing orbit is stable; between consecutive flips
the period-2, 4, ... orbits; past Γ_∞ chaos reached by the cascade.

Units: Γ and r dimensionless.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from dynsys._budget import as_budget
from dynsys._results import Result, dataset
from dynsys._validate import ParameterError, check_finite, check_positive_int
from dynsys.config.effects import Effects
from dynsys.model.records import Status, worst_status

__all__ = ["Chart", "chart", "CHART_SEED_RESTITUTION", "CHART_BOUNDARY_POINTS", "CHART_MAX_PERIOD"]

CHART_SEED_RESTITUTION: float = 0.5
"""Restitution of the seed cascade whose folds and flips start the loci."""

CHART_BYTES_PER_POINT: int = 2500
"""Bytes the chart holds per boundary r value (its two tasks, their futures and results, the
boundary rows): 2.2 kB measured (peak RSS of ``dynsys chart --boundary-points`` 200 against
200 000, 2-core machine)."""

CHART_MIN_STEPS_PER_POINT: int = 3000
"""Fewest map steps a boundary r value costs: its chattering task's orbit search alone runs
``find_orbit``'s 3000-impact transient (the continuation and the lower end come on top)."""


def _check_size(n_b: int, budget) -> None:
    """Refuse, before any work, a chart whose boundary points cannot fit in memory or in the budget."""
    from dynsys._limits import check_memory, check_run_length

    check_memory("boundary_points", n_b, n_b * CHART_BYTES_PER_POINT,
                 f"{n_b} boundary r values × {CHART_BYTES_PER_POINT} B: two tasks each, their results")
    check_run_length("boundary_points", n_b, engine="kernel", impacts=n_b * CHART_MIN_STEPS_PER_POINT,
                     budget=budget, what=f"{n_b} boundary r values × at least {CHART_MIN_STEPS_PER_POINT} map steps")


_FLOAT_COLUMNS = frozenset({"r", "gamma", "precision", "delta"})
"""The columns of the chart's boundary dicts that hold numbers (a JSON null in them is NaN)."""

_CHART_LONG = {"chattering": "Γ at the end of the chattering orbit's branch (1T:C)",
               "grazing": "Γ at the lower end of the period-1 bouncing branch (fold or grazing)",
               "accumulation": "estimated accumulation Γ∞ of the period-doubling cascade",
               "precision": "bound on the located Γ's error", "delta": "ratio δ_r of the last two flip intervals"}

CHART_BOUNDARY_POINTS: int = 24
"""r values (evenly spaced over the range) at which the boundaries are located."""

CHART_MAX_PERIOD: int = 8
"""Largest period whose flip locus the chart follows (periods 1, 2, 4, 8: the flips to 2, 4, 8, 16)."""

_CHATTER_START_GAMMA = 1.02
"""Γ at which the chattering orbit is found from rest to start its branch (just above Γ = 1)."""


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class Chart(Result):
    """The (Γ, r) chart: loci, boundaries, the accumulation estimate.

    Attributes
    ----------
    restitution_range : (float, float)
    loci : tuple of Locus
        The fold locus of the period-1 orbit, then the flip loci by period.
    chattering : dict
        ``r``, ``gamma`` (the end of the chattering orbit's branch at each r; NaN where
        not found), ``kind`` (the special point ending it), ``precision``, ``signature``.
    grazing : dict
        ``r``, ``gamma`` (the lower end of the period-1 bouncing branch), ``kind``
        (``fold`` or ``grazing``), ``precision``.
    accumulation : dict
        ``r``, ``gamma`` (Γ_∞ estimate), ``delta`` (δ_r), ``from_periods``.
    seed : dict
        The seed cascade's r, status and located points.
    status : Status
        The worst of the pieces' statuses.
    message : str
    engine : str
    elapsed_s : float
    """

    restitution_range: tuple
    loci: tuple
    chattering: dict
    grazing: dict
    accumulation: dict
    seed: dict
    status: Status
    message: str
    engine: str = "kernel"
    elapsed_s: float = math.nan
    boundaries: tuple = ()
    """The nonsmooth loci, continued curves from r = 0 (:func:`dynsys.orbits.event_loci.continue_event_locus`):
    the chattering boundary (the end of 1T:C; at r = 0 the sticking orbit's loss of sticking), the
    band-1 grazing (2T:IC; at r = 0 the paper's Γ*_1) and the lower grazing end of the bouncing orbit."""
    codim2: tuple = ()
    """Codimension-two points: where a fold or flip locus ends on a nonsmooth one (its orbit grazes or starts
    to chatter), each with both curves named, and the crossings of the chattering boundary with the
    period-1 flip locus and with the bouncing orbit's lower end (dicts: r, gamma, kind, curves, detail)."""

    _figure = "dynsys.explore.continuation_plots:plot_chart"

    def __post_init__(self):
        from dynsys.orbits.branch import _plain

        put = object.__setattr__
        put(self, "restitution_range", tuple(float(x) for x in self.restitution_range))
        put(self, "loci", tuple(self.loci))
        put(self, "boundaries", tuple(self.boundaries))
        for f in ("chattering", "grazing", "accumulation", "seed"):
            put(self, f, _plain(dict(getattr(self, f))))
        put(self, "codim2", tuple(_plain(dict(c)) for c in self.codim2))
        put(self, "status", Status(self.status))
        put(self, "elapsed_s", float(self.elapsed_s))

    def locus(self, kind: str, period: int):
        """The locus of ``kind`` ("fold" or "flip") of the orbit of ``period`` cycles (None if absent)."""
        return next((L for L in self.loci if L.kind == kind and L.period == period), None)

    def to_dict(self) -> dict:
        """JSON-ready (``dynsys chart --json``; NaN kept as a float, the CLI writes it as null);
        :meth:`from_dict` is its inverse."""
        return {"restitution_range": list(self.restitution_range), "loci": [L.to_dict() for L in self.loci],
                "boundaries": [L.to_dict() for L in self.boundaries], "codim2": [dict(c) for c in self.codim2],
                "chattering": dict(self.chattering), "grazing": dict(self.grazing),
                "accumulation": dict(self.accumulation), "seed": dict(self.seed), "status": self.status.value,
                "message": self.message, "engine": self.engine, "elapsed_s": self.elapsed_s,
                "units": {"gamma": "dimensionless Γ = 4π²f²A/g", "r": "dimensionless restitution"}}

    @classmethod
    def from_dict(cls, d: dict) -> "Chart":
        """The chart back from :meth:`to_dict` (or ``dynsys chart --json``, whose nulls are NaN again)."""
        from dynsys.orbits.loci import Locus

        if isinstance(d, cls):
            return d

        def floats(dd):
            return {k: ([math.nan if x is None else x for x in v] if k in _FLOAT_COLUMNS and isinstance(v, list)
                        else v) for k, v in dd.items()}

        def codim(c):
            return {k: (math.nan if v is None and k in ("r", "gamma") else v) for k, v in c.items()}

        return cls(restitution_range=tuple(float(x) for x in d["restitution_range"]),
                   loci=tuple(Locus.from_dict(L) for L in d["loci"]), chattering=floats(d["chattering"]),
                   grazing=floats(d["grazing"]), accumulation=floats(d["accumulation"]), seed=dict(d["seed"]),
                   status=Status(d["status"]), message=d["message"], engine=d.get("engine", "kernel"),
                   elapsed_s=math.nan if d.get("elapsed_s") is None else float(d["elapsed_s"]),
                   boundaries=tuple(Locus.from_dict(L) for L in d.get("boundaries", ())),
                   codim2=tuple(codim(c) for c in d.get("codim2", ())))

    def to_xarray(self):
        """The chart as an ``xarray.Dataset`` (CF ``long_name``/``units`` on every variable and coordinate).

        The boundaries on the r grid along ``r_chattering``, ``r_grazing`` and ``r_accumulation``; each
        fold/flip locus ``i`` as ``locus<i>_gamma``/``locus<i>_r`` along ``locus<i>_point`` and each
        continued nonsmooth locus as ``boundary<i>_*``; the codimension-two points, the seed cascade and
        the status as attributes."""

        def col(v):
            return np.array([math.nan if x is None else x for x in v], dtype=float)

        variables, coords = {}, {}
        for name, d, extra in (("chattering", self.chattering, ("precision",)), ("grazing", self.grazing, ("precision",)),
                               ("accumulation", self.accumulation, ("delta",))):
            dim = f"r_{name}"
            coords[dim] = ((dim,), col(d["r"]), "1", f"restitution r of the {name} grid")
            variables[f"{name}_gamma"] = ((dim,), col(d["gamma"]), "1", _CHART_LONG[name])
            for k in extra:
                variables[f"{name}_{k}"] = ((dim,), col(d[k]), "1", f"{name}: {_CHART_LONG[k]}")
            if "kind" in d:
                variables[f"{name}_kind"] = ((dim,), np.array(d["kind"], dtype=str), "",
                                             f"{name}: kind of the special point ending the branch")
        for tag, group in (("locus", self.loci), ("boundary", self.boundaries)):
            for i, L in enumerate(group):
                dim = f"{tag}{i}_point"
                what = f"{L.kind} locus of {L.signature}"
                variables[f"{tag}{i}_gamma"] = ((dim,), L.gamma, "1", f"Γ along the {what}")
                variables[f"{tag}{i}_r"] = ((dim,), L.values, "1" if L.parameter == "restitution" else "",
                                            f"{L.parameter} along the {what}")
        return dataset(variables, coords=coords, record=self, attrs={
            "Conventions": "CF-1.8", "title": "(Γ, r) chart of the ball with restitution",
            "restitution_range": list(self.restitution_range), "seed": self.seed, "codim2": list(self.codim2),
            "loci": [f"{L.kind} {L.signature}" for L in self.loci],
            "boundaries": [f"{L.kind} {L.signature}" for L in self.boundaries], "elapsed_s": self.elapsed_s})

    def __repr__(self) -> str:
        loci = ", ".join(f"{L.kind}({L.signature}) r∈[{L.r_range[0]:.4g}, {L.r_range[1]:.4g}]" for L in self.loci)
        return (f"Chart(r in {list(self.restitution_range)}, loci: {loci}; {len(self.chattering['r'])} boundary r "
                f"values; status={self.status.value!r}, {self.elapsed_s:.3g} s)")


def _warm():
    """Compile (or load) the kernel's cores before the pool forks: the workers inherit them."""
    from dynsys.step import compiled

    compiled.warm_for_workers()


def _left(wall_deadline):
    """Seconds left to a wall-clock deadline (``time.time()``: comparable across a pool's processes), or None."""
    return None if wall_deadline is None else wall_deadline - time.time()


def _chart_task(task):
    """One piece of the chart (a pool task): a locus, a chattering-orbit end, a bouncing-orbit lower end.

    The task's last item is the chart's wall-clock deadline (not a duration: a task that starts late
    in the pool gets only what is left).  A locus whose start is refused (its point is not a fold or
    flip to the corrector's tolerance) comes back as ``("locus-failed", reason)``: a status, not an error."""
    from dynsys._validate import ParameterError
    from dynsys.orbits.loci import continue_locus

    secs = _left(task[-1])
    if secs is not None and secs <= 0.0:
        return None  # the deadline passed before the task started
    if task[0] == "locus":
        _, br, sp, rng, _ = task
        try:
            return continue_locus(br, sp, to=rng, max_seconds=secs)
        except ParameterError as exc:
            return "locus-failed", f"the {sp.kind} locus of {br.segments[sp.segment].signature} at Γ = " \
                                   f"{sp.parameter!r} was not started: {exc}"
    if task[0] == "chatter":
        _, r, g_hi, _ = task
        return _chatter_end(r, g_hi, secs)
    if task[0] == "boundary":
        _, which, r_seed, hi, g_hi, _ = task
        try:
            return _boundary_locus(which, r_seed, hi, g_hi, secs)
        except ParameterError as exc:
            return "locus-failed", f"the {which} locus was not started: {exc}"
    _, r, g_flip, _ = task
    if not math.isfinite(g_flip):
        return math.nan, "no-flip-locus", math.nan
    return _bounce_lower_end(r, g_flip, secs)


def _event_place(fn, *args, **kw):
    """``fn(*args, **kw)`` with the orbits past each event not listed (``events.LIST_CONTINUATIONS``): the chart
    needs an end's place, kind and precision; the event is still verified on both sides (the orbits past it
    are looked for when nothing else shows it).  Past a chatter's end those orbits have dozens of hops per
    cycle, and listing them was most of the chart's time (48 of 81 s, 24 boundary r, profiled)."""
    from dynsys.orbits.events import LIST_CONTINUATIONS

    token = LIST_CONTINUATIONS.set(False)
    try:
        return fn(*args, **kw)
    finally:
        LIST_CONTINUATIONS.reset(token)


def _chatter_end(r, g_hi, max_seconds):
    """(Γ, kind, precision, signature) where the chattering orbit's branch at r ends going up in Γ."""
    from dynsys.orbits.continuation import continue_orbit
    from dynsys.orbits.returnmap import find_orbit

    eff = Effects(restitution=r)
    orb = find_orbit(_CHATTER_START_GAMMA, effects=eff, max_seconds=max_seconds)
    if orb.status == Status.TIME_LIMIT:
        return math.nan, "time", math.nan, "none"
    # r = 0 (the paper's plate): the chattering orbit's limit is the sticking orbit (its chatter of
    # infinitely many hops completed at once), which ends at its loss of sticking
    if not orb.converged or not ("C" in orb.pattern or (r == 0.0 and "S" in orb.pattern)):
        return math.nan, "not-found", math.nan, orb.signature if orb.converged else "none"
    br = _event_place(continue_orbit, orb, "gamma", (_CHATTER_START_GAMMA, g_hi), direction="up",
                      max_seconds=max_seconds, nonsmooth="stop")
    ends = [sp for sp in br.special_points if sp.kind != "range-end"]
    if not ends:
        return math.nan, br.end, math.nan, orb.signature
    sp = ends[-1]
    return sp.parameter, sp.kind, sp.precision, orb.signature


BOUNDARY_SEEDS: dict = {"chattering": None, "band-1 grazing": 0.001, "lower grazing": 0.01}
"""r at which each nonsmooth locus of the chart is seeded (None: the chart's seed restitution).  The band-1
grazing (the chattering 2T:IC's flight at the window end, the r > 0 form of the paper's Γ*_1) is reached by
the multi-segment branch of the period-1 orbit at small r (1T:I -> 2T:II -> 2T:IC); the bouncing orbit's
lower end is a grazing only below the fold locus's codimension-two end (r ≈ 0.0205)."""


def _boundary_seed(which, r, g_hi, max_seconds):
    """(branch, special point) of the event that seeds the nonsmooth locus ``which`` at restitution r."""
    from dynsys.orbits import closed_forms as CF
    from dynsys.orbits.continuation import continue_orbit
    from dynsys.orbits.returnmap import find_orbit, solve_orbit

    eff = Effects(restitution=r)
    if which == "chattering":
        orb = find_orbit(_CHATTER_START_GAMMA, effects=eff, max_seconds=max_seconds)
        if not orb.converged or "C" not in orb.pattern:
            return None
        br = _event_place(continue_orbit, orb, "gamma", (_CHATTER_START_GAMMA, g_hi), direction="up",
                          nonsmooth="stop", max_seconds=max_seconds)
        ends = [sp for sp in br.special_points if sp.kind not in ("range-end",)]
        return (br, ends[-1]) if ends else None
    g_flip = CF.flip_gamma(r)
    g0 = g_flip - 0.05 if which == "band-1 grazing" else g_flip - 1e-3
    cf = CF.period_n_orbit(g0, r, 1)
    if not cf.get("exists"):
        return None
    orb = solve_orbit(g0, cf["phase"], 1, 1, relative_velocity=cf["w_minus"], effects=eff)
    if not orb.converged or orb.pattern != "I":
        return None
    if which == "lower grazing":
        br = _event_place(continue_orbit, orb, "gamma", (1.0 + 1e-9, g0), direction="down", nonsmooth="stop",
                          max_seconds=max_seconds)
        ends = br.of_kind("grazing")
        return (br, ends[0]) if ends else None
    br = continue_orbit(orb, "gamma", (g0, 6.0), direction="up", max_period=2, max_seconds=max_seconds)
    ends = [sp for sp in br.of_kind("grazing") if "C" in br.segments[sp.segment].pattern]
    return (br, ends[0]) if ends else None


def _boundary_locus(which, r_seed, hi, g_hi, max_seconds):
    """The chart's nonsmooth locus ``which``, continued from its seed over r in [0, hi]."""
    from dynsys.orbits.event_loci import continue_event_locus

    seed = _boundary_seed(which, r_seed, g_hi, max_seconds)
    if seed is None:
        return "locus-failed", f"the {which} locus was not started: its event was not found at r = {r_seed}"
    br, sp = seed
    return continue_event_locus(br, sp, to=(0.0, max(hi, r_seed)), max_seconds=max_seconds)


def _bounce_lower_end(r, g_flip, max_seconds):
    """(Γ, kind, precision): the lower end of the period-1 bouncing branch at r, continued down from its flip."""
    from dynsys.orbits import closed_forms as CF
    from dynsys.orbits.continuation import continue_orbit
    from dynsys.orbits.returnmap import solve_orbit

    eff = Effects(restitution=r)
    g0 = g_flip - 1e-3
    # the Newton seed only (the orbit is solved by the map): one impact per cycle, w⁻ from the flight of 2π
    seed = CF.period_n_orbit(g0, r, 1)
    if not seed.get("exists"):
        return math.nan, "not-found", math.nan
    orb = solve_orbit(g0, seed["phase"], 1, 1, relative_velocity=seed["w_minus"], effects=eff)
    if not orb.converged or orb.pattern != "I":
        return math.nan, "not-found", math.nan
    br = _event_place(continue_orbit, orb, "gamma", (1.0 + 1e-9, g0), direction="down", stop_at=("fold",),
                      nonsmooth="stop", max_seconds=max_seconds)
    ends = [sp for sp in br.special_points if sp.kind in ("fold", "grazing", "chatter-onset", "onset-of-sticking")]
    if not ends:
        if br.end == "range":
            return 1.0, "domain-end", 0.0  # the bouncing orbit exists down to Γ = 1 (its fold is below)
        return math.nan, br.end, math.nan
    sp = ends[0]
    return sp.parameter, sp.kind, sp.precision


def _map_within(tasks, budget, **kw) -> list:
    """The results of the chart's ``tasks`` on ``map_tasks`` under ``budget``: None for a task the
    deadline left unfinished (the pool is then stopped, and a compile-ahead ``warm`` is skipped near
    the deadline, by ``map_tasks``)."""
    from dynsys._budget import OutOfTime
    from dynsys.explore.sweeps import map_tasks

    try:
        return map_tasks(_chart_task, [(t,) for t in tasks], max_seconds=budget, **kw)
    except OutOfTime as exc:
        done = set(exc.done)
        return [r if i in done else None for i, r in enumerate(exc.results)]


def chart(*, restitution=(0.01, 0.95), max_period: int = CHART_MAX_PERIOD,
          seed_restitution: float = CHART_SEED_RESTITUTION, boundary_points: int = CHART_BOUNDARY_POINTS,
          max_seconds: float | None = None, workers: int | None = None, executor=None,
          progress: bool | None = None) -> Chart:
    """The (Γ, r) chart of the period-doubling cascade of the ball with restitution.

    Parameters
    ----------
    restitution : (float, float), default (0.01, 0.95)
        The r range, inside (0, 1).
    max_period : int, default :data:`CHART_MAX_PERIOD` (8)
        Flip loci of the orbits of periods 1, 2, 4, ... up to this (a power of 2).
    seed_restitution : float, default :data:`CHART_SEED_RESTITUTION` (0.5)
        r of the cascade whose located points start the loci (inside the range).
    boundary_points : int, default :data:`CHART_BOUNDARY_POINTS` (24)
        r values at which the chattering and grazing boundaries are located.
    max_seconds : float, optional
        Wall-clock budget: what is not reached is left out and the status is ``time-limit``.
    workers, executor, progress
        As :func:`dynsys.explore.sweeps.map_tasks`: the loci and the boundary points
        are independent tasks on a local process pool (all cores by default) or a
        dask client.

    Returns
    -------
    Chart
    """
    from dynsys.orbits.bifurcation import cascade

    try:
        lo, hi = (check_finite("restitution", v) for v in restitution)
    except (TypeError, ValueError):
        raise ParameterError("restitution", restitution, "must be a pair (lo, hi)") from None
    if not 0.0 <= lo < hi < 1.0:
        raise ParameterError("restitution", restitution, "must give 0 <= lo < hi < 1 (r = 0: the paper's plate)")
    max_period = check_positive_int("max_period", max_period)
    if max_period & (max_period - 1):
        raise ParameterError("max_period", max_period, "must be a power of 2 (the cascade's periods)")
    seed_r = check_finite("seed_restitution", seed_restitution)
    if not lo <= seed_r <= hi:
        raise ParameterError("seed_restitution", seed_r, f"must lie in the range [{lo}, {hi}]")
    n_b = check_positive_int("boundary_points", boundary_points)
    budget = as_budget(max_seconds)  # seconds, a shared Budget, or None (dynsys._budget)
    _check_size(n_b, budget)
    deadline = time.monotonic() + budget.remaining() if budget.limited else None
    wall = time.time() + budget.remaining() if budget.limited else None  # the tasks' deadline, in any process
    t0 = time.perf_counter()

    def left():
        return wall

    statuses, notes = [], []
    casc = cascade(1, effects=Effects(restitution=seed_r), max_period=2 * max_period, max_seconds=budget)
    statuses.append(Status(casc.status))
    seeds = []
    for p in casc.points:
        if p.branch is None:
            continue
        br = casc.branches[p.branch]
        kind = {"saddle-node": "fold", "period-doubling": "flip"}.get(p.kind)
        if kind is None or (kind == "fold" and br.period != 1) or br.period > max_period:
            continue
        sps = [sp for sp in br.of_kind(kind) if abs(sp.parameter - p.gamma) <= 1e-9 * max(1.0, p.gamma)]
        if sps:
            seeds.append((br, sps[0]))
    rs = np.linspace(lo, hi, n_b)
    g_top = max((float(sp.parameter) for _, sp in seeds), default=4.0) + 2.5  # above the seed's points
    # stage 1 (in parallel): the loci, and the chattering orbit's branch at each grid r
    tasks = [("locus", br, sp, (lo, hi), left()) for br, sp in seeds]
    tasks += [("boundary", which, seed_r if r_b is None else r_b, hi, g_top, left())
              for which, r_b in BOUNDARY_SEEDS.items() if which != "lower grazing" or lo < 0.0205]
    tasks += [("chatter", float(r), g_top, left()) for r in rs]
    out = _map_within(tasks, budget, executor=executor, workers=workers, progress=progress,
                      desc="chart: loci and chattering boundary", unit="task", warm=_warm)
    failed = [o[1] for t, o in zip(tasks, out) if t[0] in ("locus", "boundary") and isinstance(o, tuple)
              and o[0] == "locus-failed"]
    loci = [o for t, o in zip(tasks, out) if t[0] == "locus" and o is not None and not isinstance(o, tuple)]
    bounds = [o for t, o in zip(tasks, out) if t[0] == "boundary" and o is not None and not isinstance(o, tuple)]
    statuses += [L.status for L in bounds]
    if failed:
        statuses.append(Status.PARTIAL)
        notes.extend(failed)
    n_loci = sum(1 for t in tasks if t[0] in ("locus", "boundary"))
    if len(loci) + len(bounds) + len(failed) < n_loci:
        statuses.append(Status.TIME_LIMIT)
        notes.append(f"{n_loci - len(loci) - len(bounds) - len(failed)} of {n_loci} loci not computed (max_seconds)")
    statuses += [L.status for L in loci]
    out = [(math.nan, "time", math.nan, "none") if o is None and t[0] == "chatter" else o for t, o in zip(tasks, out)]
    flips = sorted((L for L in loci if L.kind == "flip"), key=lambda L: L.period)
    ch = {"r": [], "gamma": [], "kind": [], "precision": [], "signature": []}
    for t, o in zip(tasks, out):
        if t[0] == "chatter":
            for k, v in zip(("r", "gamma", "kind", "precision", "signature"), (t[1],) + tuple(o)):
                ch[k].append(v)
    # stage 2: the bouncing orbit's lower end at each grid r, from its flip on the flip locus
    flip1 = flips[0] if flips and flips[0].period == 1 else None
    starts = [(float(r), (flip1.at(float(r)) or [math.nan])[0] if flip1 is not None else math.nan) for r in rs]
    out2 = _map_within([("lower", r, g, left()) for r, g in starts], budget, executor=executor, workers=workers,
                       progress=progress, desc="chart: lower end of the bouncing orbit", unit="task", warm=_warm)
    gz = {"r": [r for r, _ in starts], "gamma": [], "kind": [], "precision": []}
    for o in out2:
        if o is None:
            o = (math.nan, "time", math.nan)
        for k, v in zip(("gamma", "kind", "precision"), o):
            gz[k].append(v)
    for name, d in (("chattering", ch), ("grazing", gz)):
        if deadline is not None and any(k == "time" for k in d["kind"]):
            statuses.append(Status.TIME_LIMIT)
            notes.append(f"the {name} boundary was not completed (max_seconds)")
    # the accumulation from the last three flip loci (computed, not Feigenbaum's constant)
    acc = {"r": [], "gamma": [], "delta": [], "from_periods": [L.period for L in flips[-3:]]}
    if len(flips) >= 3:
        a, b, c = flips[-3:]
        for r in rs:
            if deadline is not None and time.monotonic() > deadline:
                statuses.append(Status.TIME_LIMIT)
                notes.append(f"the accumulation estimate stopped at r = {float(r):.4g} (max_seconds)")
                break
            ga, gb, gc = (L.at(float(r)) for L in (a, b, c))
            if ga and gb and gc and gc[0] != gb[0]:
                d = (gb[0] - ga[0]) / (gc[0] - gb[0])
                acc["r"].append(float(r))
                acc["delta"].append(d)
                acc["gamma"].append(gc[0] + (gc[0] - gb[0]) / (d - 1.0) if d > 1.0 else math.nan)
    else:
        notes.append("fewer than three flip loci: no accumulation estimate")
    status = worst_status(statuses)
    seed = {"restitution": seed_r, "status": getattr(casc.status, "value", casc.status),
            "points": [{"kind": p.kind, "gamma": p.gamma, "before": p.before, "after": p.after} for p in casc.points]}
    msg = "; ".join(notes) if notes else (f"{len(loci)} loci from the cascade at r = {seed_r}; boundaries at "
                                          f"{len(rs)} r values")
    codim2 = _codim2_points(loci, bounds, deadline)
    return Chart(restitution_range=(lo, hi), loci=tuple(loci), chattering=ch, grazing=gz, accumulation=acc,
                 seed=seed, status=status, message=msg, elapsed_s=time.perf_counter() - t0, boundaries=tuple(bounds),
                 codim2=codim2)


def _end_gamma(e):
    return float(e.detail.split("Γ = ")[-1].split(",")[0]) if "Γ = " in e.detail else math.nan


def _codim2_points(loci, bounds, deadline) -> tuple:
    """The chart's codimension-two points: the nonsmooth ends of its fold and flip loci (each on the
    grazing or chatter locus of its own orbit), and the crossings of the chattering boundary with the
    period-1 flip locus and the bouncing orbit's lower end (bisection in r on the two loci to 1e-9)."""
    out = []
    for L in loci:
        for e in L.ends:
            if e.kind in ("range-end",):
                continue
            out.append({"r": float(e.parameter), "gamma": _end_gamma(e), "kind": f"{L.kind}-{e.kind}",
                        "curves": [f"{L.kind} locus of {L.signature}", f"{e.kind} locus of {L.signature}"],
                        "precision": float(e.precision), "detail": e.detail})
    chat = next((B for B in bounds if "C" in B.pattern and B.period == 1), None)
    others = [(L, f"{L.kind} locus of {L.signature}") for L in loci if L.period == 1]
    for L, name in others if chat is not None else ():
        lo, hi = max(L.range[0], chat.range[0]), min(L.range[1], chat.range[1])
        rs = np.linspace(lo, hi, 25)
        if deadline is not None and time.monotonic() > deadline:
            break

        def diff(r):
            a, b = chat.at(float(r)), L.at(float(r))
            return (a[0] - b[0]) if a and b else math.nan

        vals = [diff(r) for r in rs]
        for (ra, va), (rb, vb) in zip(zip(rs, vals), zip(rs[1:], vals[1:])):
            if not (math.isfinite(va) and math.isfinite(vb)) or va * vb > 0.0:
                continue
            for _ in range(40):  # bounded: bisection in r to 1e-9
                if rb - ra <= 1e-9:
                    break
                rm = 0.5 * (ra + rb)
                vm = diff(rm)
                if not math.isfinite(vm):
                    break
                ra, va, rb, vb = (rm, vm, rb, vb) if va * vm > 0.0 else (ra, va, rm, vm)
            g = chat.at(float(ra))
            out.append({"r": float(0.5 * (ra + rb)), "gamma": g[0] if g else math.nan, "kind": "crossing",
                        "curves": [f"{chat.kind} locus of {chat.signature} (chattering boundary)", name],
                        "precision": float(rb - ra),
                        "detail": "the chattering orbit and the bouncing one coexist on one side: two orbits' "
                                  "boundaries cross (not one orbit's codimension-two point)"})
    return tuple(out)
