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


CHART_BOUNDARY_POINTS: int = 24
"""r values (evenly spaced over the range) at which the boundaries are located."""

CHART_MAX_PERIOD: int = 8
"""Largest period whose flip locus the chart follows (periods 1, 2, 4, 8: the flips to 2, 4, 8, 16)."""

_CHATTER_START_GAMMA = 1.02
"""Γ at which the chattering orbit is found from rest to start its branch (just above Γ = 1)."""


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class Chart:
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

    def locus(self, kind: str, period: int):
        """The locus of ``kind`` ("fold" or "flip") of the orbit of ``period`` cycles (None if absent)."""
        return next((L for L in self.loci if L.kind == kind and L.period == period), None)

    def to_dict(self) -> dict:
        """JSON-ready (``dynsys chart --json``)."""

        def clean(d):
            return {k: ([None if isinstance(x, float) and not math.isfinite(x) else x for x in v]
                        if isinstance(v, list) else v) for k, v in d.items()}

        return {"restitution_range": list(self.restitution_range), "loci": [L.to_dict() for L in self.loci],
                "chattering": clean(self.chattering), "grazing": clean(self.grazing),
                "accumulation": clean(self.accumulation), "seed": self.seed, "status": self.status.value,
                "message": self.message, "engine": self.engine, "elapsed_s": self.elapsed_s,
                "units": {"gamma": "dimensionless Γ = 4π²f²A/g", "r": "dimensionless restitution"}}

    def __repr__(self) -> str:
        loci = ", ".join(f"{L.kind}({L.signature}) r∈[{L.r_range[0]:.4g}, {L.r_range[1]:.4g}]" for L in self.loci)
        return (f"Chart(r in {list(self.restitution_range)}, loci: {loci}; {len(self.chattering['r'])} boundary r "
                f"values; status={self.status.value!r}, {self.elapsed_s:.3g} s)")


def _warm():
    """Compile (or load) the kernel's cores before the pool forks: the workers inherit them."""
    from dynsys.step import compiled

    compiled.warm_for_workers()


def _chart_task(task):
    """One piece of the chart (a pool task): a locus, a chattering-orbit end, a bouncing-orbit lower end."""
    from dynsys.orbits.loci import continue_locus

    if task[0] == "locus":
        _, br, sp, rng, secs = task
        return continue_locus(br, sp, to=rng, max_seconds=secs)
    if task[0] == "chatter":
        _, r, g_hi, secs = task
        return _chatter_end(r, g_hi, secs)
    _, r, g_flip, secs = task
    if not math.isfinite(g_flip):
        return math.nan, "no-flip-locus", math.nan
    return _bounce_lower_end(r, g_flip, secs)


def _chatter_end(r, g_hi, max_seconds):
    """(Γ, kind, precision, signature) where the chattering orbit's branch at r ends going up in Γ."""
    from dynsys.orbits.continuation import continue_orbit
    from dynsys.orbits.returnmap import find_orbit

    eff = Effects(restitution=r)
    orb = find_orbit(_CHATTER_START_GAMMA, effects=eff, max_seconds=max_seconds)
    if orb.status == Status.TIME_LIMIT:
        return math.nan, "time", math.nan, "none"
    if not orb.converged or "C" not in orb.pattern:
        return math.nan, "not-found", math.nan, orb.signature if orb.converged else "none"
    br = continue_orbit(orb, "gamma", (_CHATTER_START_GAMMA, g_hi), direction="up", max_seconds=max_seconds)
    ends = [sp for sp in br.special_points if sp.kind != "range-end"]
    if not ends:
        return math.nan, br.end, math.nan, orb.signature
    sp = ends[-1]
    return sp.parameter, sp.kind, sp.precision, orb.signature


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
    br = continue_orbit(orb, "gamma", (1.0 + 1e-9, g0), direction="down", stop_at=("fold",),
                        max_seconds=max_seconds)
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
    if not 0.0 < lo < hi < 1.0:
        raise ParameterError("restitution", restitution, "must give 0 < lo < hi < 1")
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
    t0 = time.perf_counter()

    def left():
        return None if deadline is None else max(deadline - time.monotonic(), 1e-3)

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
    tasks += [("chatter", float(r), g_top, left()) for r in rs]
    out = _map_within(tasks, budget, executor=executor, workers=workers, progress=progress,
                      desc="chart: loci and chattering boundary", unit="task", warm=_warm)
    loci = [o for t, o in zip(tasks, out) if t[0] == "locus" and o is not None]
    if len(loci) < len(seeds):
        statuses.append(Status.TIME_LIMIT)
        notes.append(f"{len(seeds) - len(loci)} of {len(seeds)} loci not computed (max_seconds)")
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
    return Chart(restitution_range=(lo, hi), loci=tuple(loci), chattering=ch, grazing=gz, accumulation=acc,
                 seed=seed, status=status, message=msg, elapsed_s=time.perf_counter() - t0)
