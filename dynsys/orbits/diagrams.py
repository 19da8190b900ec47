"""Orbit diagrams: the attractor followed along a parameter path (any effects).

:func:`attractor_diagram` iterates the impact map at each parameter value of a
path, starting each value from the previous one's final state (so the diagram
follows one attractor, and hysteresis shows when the path is run up and down);
it records the landing velocities and the step letters (``C`` marks chattering).
The iterations are one composed call of the engine's map per value (compiled on
the kernel).

:func:`hysteresis_diagram` follows *every* attractor a census finds at the ends of a
Γ path: up from each attractor at the lowest Γ, down from each at the highest; at
every Γ each branch's attractor is identified (its Newton-solved orbit, or, measured by
:func:`dynsys.orbits.chaos.verdict`, "chaotic", "quasi-periodic", a long period, or
"unresolved"), so the Γ intervals where branches hold different attractors — where
attractors coexist — and the jumps of a branch (hysteresis) are data
(:meth:`HysteresisDiagram.coexistence`).  Units: velocities g/ω, phases rad.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dynsys._results import Array, Optional, Record, Result, Tuple, dataset, record_to_dict
from dynsys._validate import ParameterError, check_gamma, check_nonnegative_int, check_positive_int
from dynsys.config.effects import Effects
from dynsys.model.records import Start, Status

__all__ = ["attractor_diagram", "diagram_start", "FollowedBranch", "HysteresisDiagram", "hysteresis_diagram",
           "departure_start", "family"]


def diagram_start(gamma: float, r: float) -> tuple[float, float]:
    """A start (phase rad, w⁻ g/ω) for :func:`attractor_diagram` at (Γ, r).

    The period-1 bouncing orbit solved by Newton from its closed form (a guess:
    :func:`dynsys.orbits.closed_forms.period_n_orbit`) when it exists there as a
    genuine flight (the cascade's branch), else the first impact of the ball
    released at rest at phase 0.
    """
    from dynsys.orbits.closed_forms import period_n_orbit
    from dynsys.orbits.returnmap import ORBIT_TOL, _solve, mapper

    gamma = check_gamma("gamma", gamma)
    mp = mapper(None, None, Effects(restitution=r))
    if r > 0.0:
        cf = period_n_orbit(gamma, r, 1)
        if cf["exists"] and cf["genuine"]:
            orb = _solve(mp, gamma, (cf["phase"], cf["w_minus"]), 1, 1, ORBIT_TOL)
            if orb.converged:
                return orb.state
    res = mp.run(gamma, 1, 0, Start())
    if not res.ok:
        raise RuntimeError(res.message)
    return float(res.impacts.phase[0]), float(res.impacts.v_rel[0])


def attractor_diagram(params, gamma_r, start, *, transient: int = 300, keep: int = 120, engine=None,
                      with_phases: bool = False) -> list:
    """The attractor along a path in (Γ, r), followed: ``[(param, w⁻ array, letters)]``.

    Parameters
    ----------
    params : sequence of float
        The path parameter (Γ or r), in order.
    gamma_r : callable
        ``param -> (Γ, r)``.
    start : (float, float)
        Impact phase (rad) and w⁻ (g/ω) at the first parameter; each next
        parameter starts from the previous final state (restarted from ``start``
        if a step failed).
    transient, keep : int
        Steps dropped, then kept, per parameter.
    engine : str, optional
        Default: the kernel.
    with_phases : bool, default False
        Also return the kept impact phases (rad, in [0, 2π)) as a fourth item.

    Returns
    -------
    list of (float, numpy.ndarray, str) or (float, numpy.ndarray, str, numpy.ndarray)
        Kept landing velocities (g/ω) and step letters (``C`` marks chattering)
        (and phases).
    """
    out = []
    for p, ms in _follow(params, gamma_r, start, transient, keep, engine):
        if ms is None:
            out.append((float(p), np.zeros(0), "") + ((np.zeros(0),) if with_phases else ()))
        else:
            item = (float(p), ms.relative_velocity[transient:].copy(), ms.kind[transient:])
            out.append(item + ((ms.phase[transient:].copy(),) if with_phases else ()))
    return out


def _follow(params, gamma_r, start, transient, keep, engine=None):
    """Yield ``(param, MapSteps or None)``: transient + keep steps at each parameter from the previous
    final state (from ``start`` at the first, and again after a failed step: then None)."""
    from dynsys.orbits.returnmap import mapper

    keep = check_positive_int("keep", keep)
    transient = check_nonnegative_int("transient", transient)
    ph, w = start
    maps = {}
    for p in params:
        gamma, r = gamma_r(p)
        mp = maps.get(r)
        if mp is None:
            mp = maps[r] = mapper(engine, None, Effects(restitution=r))
        ms = mp.steps(ph, w, gamma, transient + keep, jacobians=False)
        if not ms.ok or ms.n < transient + keep:
            yield p, None
            ph, w = start
            continue
        yield p, ms
        ph, w = ms.end


def departure_start(phase: float, w_minus: float, law: str, r: float) -> Start:
    """The take-off :class:`dynsys.Start` that repeats the flight after the impact (phase rad, w⁻ g/ω).

    ``law`` is the letter of the step from that impact: ``I`` leaves at the phase with
    relative velocity ``-r w⁻`` (at rest if that is 0); ``S``/``C`` rest on the plate
    from that phase (they leave at the next take-off instant).  A single-start run from
    it (``find_orbit(start=...)``) follows the same motion: the independent check of a
    followed branch.
    """
    v = -r * w_minus if law == "I" else 0.0
    if v > 0.0:
        return Start(phase=float(phase), height=0.0, velocity=float(v))
    return Start(phase=float(phase))


def family(signature: str) -> str:
    """``"chattering"`` for an orbit through a chatter (a ``C`` in its pattern), else the signature itself."""
    head, sep, pattern = signature.partition(":")
    return "chattering" if sep and "C" in pattern else signature


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class FollowedBranch(Result):
    """One attractor followed along Γ (each Γ from the previous one's final state).

    Attributes
    ----------
    direction : str
        ``"up"`` (increasing Γ) or ``"down"``.
    origin : str
        Signature of the census attractor it starts on (at its first Γ).
    gammas : numpy.ndarray
        Γ in the order followed.
    signatures : tuple of str
        At each Γ: the orbit's signature (Newton from the kept states; a long period found by
        the chaos test's longer record), ``"chaotic"`` or ``"quasi-periodic"`` (measured:
        :func:`dynsys.orbits.chaos.verdict` from the last kept state), ``"unresolved"``, or
        ``"failed"`` (a step failed; the branch restarted from its origin state).
    velocities : tuple of numpy.ndarray
        The kept landing velocities w⁻ (g/ω) at each Γ.
    letters : tuple of str
        The kinds of the kept steps (``C`` marks chattering).
    representatives : tuple of Start or None
        At each Γ the take-off start of the followed motion (:func:`departure_start` of
        the last kept state): a single-start run from it is the independent check.
    """

    direction: str
    origin: str
    gammas: np.ndarray
    signatures: tuple
    velocities: tuple
    letters: tuple
    representatives: tuple

    def signature_at(self, gamma: float) -> str:
        i = int(np.argmin(np.abs(self.gammas - gamma)))
        return self.signatures[i]

    _fields = {"gammas": Array(np.float64), "signatures": Tuple(str), "velocities": Tuple(Array(np.float64)),
               "letters": Tuple(str), "representatives": Tuple(Optional(Record(Start)))}

    def to_dict(self) -> dict:
        """Every field (``from_dict`` is its inverse)."""
        return record_to_dict(self)

    def __repr__(self) -> str:
        return (f"FollowedBranch({self.direction} from {self.origin}, Γ {self.gammas[0]:.6g} → "
                f"{self.gammas[-1]:.6g}, {len(set(self.signatures))} signatures)")


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class HysteresisDiagram(Result):
    """Every attractor of the ends of a Γ path followed up and down (:func:`hysteresis_diagram`).

    Attributes
    ----------
    gammas : numpy.ndarray
        The path, increasing.
    effects : Effects
    branches : tuple of FollowedBranch
    censuses : tuple of AttractorCensus
        The censuses at the lowest and the highest Γ whose attractors the branches start on.
    transient, keep : int
        Map steps dropped, then kept, per Γ.
    status : Status
        ``COMPLETED``, or ``PARTIAL`` if a branch had a failed step.
    message : str
    engine : str
    """

    gammas: np.ndarray
    effects: Effects
    branches: tuple
    censuses: tuple
    transient: int
    keep: int
    status: Status
    message: str
    engine: str = "kernel"

    def signatures(self, group: bool = False) -> list:
        """At each Γ of ``gammas``, the set of signatures the branches hold (failed steps left out);
        with ``group``, their :func:`family` instead."""
        out = [set() for _ in self.gammas]
        for b in self.branches:
            for g, sig in zip(b.gammas, b.signatures):
                if sig != "failed":
                    out[int(np.argmin(np.abs(self.gammas - g)))].add(family(sig) if group else sig)
        return out

    def coexistence(self, group: bool = True) -> list:
        """The Γ intervals where the branches hold different attractors: runs of consecutive Γ of the
        path with the same set of two or more signatures, ``{"gamma": (lo, hi), "signatures": [...],
        "points": n}`` (edges uncertain by one Γ step).

        ``group`` (default) counts every orbit through a chatter as one family ``"chattering"``
        (:func:`family`): past Γ ≈ 1.6 at r = 0.5 the chattering branch is a different
        long orbit (n bounces, then a chatter) at almost every Γ, which would cut every
        interval into single points; ``group=False`` gives the intervals by exact signature."""
        sets = self.signatures(group)
        out = []
        cur = None
        for g, s in zip(self.gammas, sets):
            key = tuple(sorted(s)) if len(s) >= 2 else None
            if key is not None and cur is not None and cur["signatures"] == list(key):
                cur["gamma"] = (cur["gamma"][0], float(g))
                cur["points"] += 1
                continue
            if cur is not None:
                out.append(cur)
                cur = None
            if key is not None:
                cur = {"gamma": (float(g), float(g)), "signatures": list(key), "points": 1}
        if cur is not None:
            out.append(cur)
        return out

    def jumps(self) -> list:
        """Where a branch changes attractor between consecutive Γ: ``(direction, Γ before, Γ after,
        signature before, signature after)`` (period doublings and other bifurcations included)."""
        out = []
        for b in self.branches:
            for i in range(1, len(b.gammas)):
                if b.signatures[i] != b.signatures[i - 1]:
                    out.append((b.direction, float(b.gammas[i - 1]), float(b.gammas[i]), b.signatures[i - 1],
                                b.signatures[i]))
        return out

    _fields = {"gammas": Array(np.float64), "effects": Record(Effects), "branches": Tuple(Record(FollowedBranch)),
               "censuses": Tuple(Record("dynsys.orbits.census:AttractorCensus")), "status": Status}
    _figure = "dynsys.explore.attractor_plots:hysteresis_plot"

    def to_dict(self) -> dict:
        """Every field (``from_dict`` is its inverse) and the views ``coexistence`` and
        ``coexistence_by_signature``."""
        return record_to_dict(self, coexistence=[{**c, "gamma": list(c["gamma"])} for c in self.coexistence()],
                              coexistence_by_signature=[{**c, "gamma": list(c["gamma"])}
                                                        for c in self.coexistence(False)])

    def to_xarray(self):
        """The branches as an ``xarray.Dataset`` (dims ``branch``, ``gamma``): the signature each holds at
        each Γ, its direction and origin; the coexistence intervals (JSON) as an attribute."""
        import json

        n = len(self.gammas)
        sig = np.full((len(self.branches), n), "", dtype=object)
        for k, b in enumerate(self.branches):
            for g, x in zip(b.gammas, b.signatures):
                sig[k, int(np.argmin(np.abs(self.gammas - g)))] = x
        return dataset({"signature": (("branch", "gamma"), sig.astype(str), "", "the attractor the branch holds"),
                        "direction": (("branch",), np.array([b.direction for b in self.branches]), "",
                                      "up (increasing Γ) or down"),
                        "origin": (("branch",), np.array([b.origin for b in self.branches]), "",
                                   "the census attractor it starts on")},
                       coords={"gamma": (("gamma",), self.gammas, "1", "plate acceleration Γ")},
                       attrs={"coexistence": json.dumps([{**c, "gamma": list(c["gamma"])} for c in self.coexistence()]),
                              "transient": self.transient, "keep": self.keep}, record=self)

    def __repr__(self) -> str:
        co = "; ".join(f"[{c['gamma'][0]:.4g}, {c['gamma'][1]:.4g}]: {' + '.join(c['signatures'])}"
                       for c in self.coexistence()[:4])
        return (f"HysteresisDiagram(Γ {self.gammas[0]:.6g} … {self.gammas[-1]:.6g}, {len(self.branches)} branches, "
                f"coexistence {co or 'none'}; status={self.status!s})")


def _measured(mp, gamma, effects, ph, w) -> str:
    """What a branch that no short period explains holds at Γ: the chaos verdict from its last state."""
    from dynsys.orbits.attractors import CENSUS_LYAPUNOV_STEPS
    from dynsys.orbits.chaos import verdict

    v = verdict(gamma, effects, n_steps=CENSUS_LYAPUNOV_STEPS, same_set=None, mp=mp, state=(float(ph), float(w)))
    return v.orbit.signature if v.kind == "periodic" else v.kind


def hysteresis_diagram(gammas, *, effects: Effects | None = None, transient: int = 300, keep: int = 120,
                       census_starts: int = 16, max_period_steps: int | None = None) -> HysteresisDiagram:
    """Follow every attractor of the path's two ends up and down in Γ (module docstring).

    Parameters
    ----------
    gammas : sequence of float
        The path (sorted increasing here; at least two Γ > 1).
    effects : Effects, optional
        The model (closed-form: restitution r >= 0, no drag).
    transient, keep : int
        Map steps dropped, then kept (and identified), per Γ.
    census_starts : int, default 16
        Starts per axis of the censuses (:func:`dynsys.attractors`) at the lowest and the
        highest Γ whose attractors the branches start on.
    max_period_steps : int, optional
        Largest period identified in the kept states (default: the census's, at most keep/2).

    Returns
    -------
    HysteresisDiagram
    """
    from dynsys.orbits.attractors import MAX_PERIOD_STEPS, _effects, attractors, identify_record
    from dynsys.orbits.returnmap import mapper

    g = np.asarray(gammas, dtype=float).reshape(-1)
    if g.size < 2:
        raise ParameterError("gammas", list(g), "must hold at least two Γ (a path)")
    for x in g:
        check_gamma("gammas", float(x))
    g = np.sort(g)
    effects = _effects(effects)
    keep = check_positive_int("keep", keep)
    transient = check_nonnegative_int("transient", transient)
    census_starts = check_positive_int("census_starts", census_starts)
    max_m = min(MAX_PERIOD_STEPS if max_period_steps is None else check_positive_int("max_period_steps",
                                                                                      max_period_steps),
                max(1, keep // 2))
    r = effects.restitution
    mp = mapper(None, None, effects)
    censuses = (attractors(float(g[0]), effects=effects, starts=census_starts),
                attractors(float(g[-1]), effects=effects, starts=census_starts))
    branches = []
    failed = 0
    for direction, census, path in (("up", censuses[0], g), ("down", censuses[1], g[::-1])):
        for a in census.attractors:
            if a.orbit is not None:
                x0 = a.orbit.state
            else:
                x0 = (float(a.sample[0, -1]), float(a.sample[1, -1]))
            sigs, vels, lets, reps = [], [], [], []
            for p, ms in _follow(path, lambda x: (x, r), x0, transient, keep):
                if ms is None:
                    failed += 1
                    sigs.append("failed")
                    vels.append(np.zeros(0))
                    lets.append("")
                    reps.append(None)
                    continue
                ph, w = ms.phase[transient:], ms.relative_velocity[transient:]
                kinds = ms.kind[transient:]
                codes = np.array(["ISC".index(c) for c in kinds], dtype=np.int64)
                orb = identify_record(mp, float(p), ph, w, ms.cycles[transient:], codes, max_m)
                sigs.append(orb.signature if orb is not None else _measured(mp, float(p), effects, ph[-1], w[-1]))
                vels.append(np.array(w))
                lets.append(kinds)
                # the last kept state whose law is known: the one before the last (its step is the last)
                reps.append(departure_start(float(ph[-2]), float(w[-2]), kinds[-1], r) if ph.size > 1 else None)
            branches.append(FollowedBranch(direction=direction, origin=a.signature,
                                           gammas=np.array(path, dtype=float), signatures=tuple(sigs),
                                           velocities=tuple(vels), letters=tuple(lets),
                                           representatives=tuple(reps)))
    status = Status.PARTIAL if failed else Status.COMPLETED
    diag = HysteresisDiagram(gammas=g, effects=effects, branches=tuple(branches), censuses=censuses,
                             transient=transient, keep=keep, status=status, message="", engine=mp.name)
    co = diag.coexistence()
    msg = (f"{len(branches)} branches ({sum(b.direction == 'up' for b in branches)} up from the census at Γ = "
           f"{g[0]:g}, {sum(b.direction == 'down' for b in branches)} down from Γ = {g[-1]:g}); "
           f"{len(co)} coexistence interval(s)" + (f"; {failed} failed steps (restarted)" if failed else ""))
    return dataclasses.replace(diag, message=msg)

