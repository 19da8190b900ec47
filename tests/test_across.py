"""Global continuation of attractors across Γ and r (issue 27, point 1).

Oracles: a plain census at a value of the path (the continuation's fractions there must be its
own), the closed form of the period-1 orbit's flip with restitution, Γ_pd² = (π(1-r)/(1+r))² +
(2(1+r²)/(1+r)²)² (``dynsys.orbits.closed_forms.flip_gamma``), in Γ and in r (the period-2 orbit
is born there), Newton from the previous value's orbit (a matched orbit is that orbit continued),
and the starts' own labels (the basin flow of a birth).
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import dynsys
from dynsys import Effects, ParameterError
from dynsys.orbits import across as X
from dynsys.orbits.closed_forms import flip_gamma

R5 = Effects(restitution=0.5)


@pytest.fixture(scope="module")
def around16():
    """The acceptance's path: Γ 1.30 … 1.80 (step 0.02, 26 values) at r = 0.5 with 64 × 64 starts (~30 s)."""
    return dynsys.attractors_across(np.round(np.arange(1.30, 1.801, 0.02), 2), effects=R5, starts=64)


def test_the_fractions_at_1_6_are_a_plain_census_s(around16):
    res = around16
    plain = dynsys.attractors(1.6, effects=R5, starts=64)
    k = int(np.argmin(np.abs(res.values - 1.6)))
    seeded = res.censuses[k]
    assert seeded.gamma == pytest.approx(1.6)
    got = {}
    for a in seeded.attractors:
        got[a.signature] = got.get(a.signature, 0.0) + a.fraction
    for a in plain.attractors:  # every attractor of the plain census, with its fraction ± 0.01
        assert abs(got.get(a.signature, 0.0) - a.fraction) <= 0.01, (a.signature, got)
    assert len(plain.attractors) >= 5
    F = res.fractions()
    assert np.allclose(F.sum(axis=1), 1.0, atol=1e-12)  # with the unresolved share, at every Γ
    d = res.to_dict()
    assert len(d["censuses"]) == len(res.values)
    for rec, v in zip(d["censuses"], res.values):
        assert rec["gamma"] == pytest.approx(v) and rec["value"] == pytest.approx(v)
        assert all(isinstance(a["id"], int) for a in rec["attractors"])
    json.dumps(d)


def test_matched_orbits_are_the_same_orbit_continued(around16):
    from dynsys.orbits.returnmap import ORBIT_TOL, _solve, mapper

    res = around16
    mp = mapper(None, None, R5)
    checked = 0
    for t in res.tracks:
        for k in range(1, len(res.values)):
            if t.labels[k - 1] is None or t.labels[k] is None:
                continue
            a = res.censuses[k - 1].attractor(t.labels[k - 1])
            b = res.censuses[k].attractor(t.labels[k])
            if a.orbit is None:
                continue
            o = a.orbit
            nxt = _solve(mp, float(res.values[k]), o.state, o.period, len(o.pattern), ORBIT_TOL)
            assert nxt.converged and nxt.signature == b.signature
            assert X._hausdorff(nxt, b.orbit) < 1e-8  # Newton from the earlier orbit lands on the matched one
            checked += 1
    assert checked >= 3


def test_births_and_deaths_have_intervals_and_named_located_bifurcations(around16):
    res = around16
    assert res.of_kind("birth") and res.of_kind("death")
    for e in res.events:
        lo, hi = min(e.interval), max(e.interval)
        assert (lo, hi) in {(float(a), float(b)) for a, b in zip(res.values[:-1], res.values[1:])}
        if e.refined is not None:
            assert e.refined["kind"] in X.REFINE_KINDS and e.refined["precision"] <= 1e-8
            assert lo - 1e-8 <= e.refined["parameter"] <= hi + 1e-8, e
    births = [e for e in res.of_kind("birth") if e.refined is not None]
    assert births and all(e.refined["located"] for e in births)
    # the basin flow of a birth is the starts' own labels
    e = next(e for e in res.of_kind("birth") if e.related)
    k = int(np.flatnonzero(res.values == max(e.interval))[0])
    lab = next(la for la, t in res.ids[k].items() if t == e.ids[0])
    prev = res.censuses[k - 1]
    members = res.censuses[k].labels == lab
    for tid, share in e.related.items():
        la = next(x for x, t in res.ids[k - 1].items() if t == tid)
        assert share == pytest.approx(np.count_nonzero(prev.labels[members] == la) / members.sum())


def test_the_period_doubling_in_gamma_is_located_on_the_closed_form(around16):
    res = around16
    born = [e for e in res.of_kind("birth") if e.signature == "2T:II"]
    assert len(born) == 1 and born[0].refined is not None
    sp = born[0].refined
    assert sp["kind"] == "flip" and sp["on"] == "1T:I"
    assert abs(sp["parameter"] - flip_gamma(0.5)) <= 1e-8 and sp["precision"] <= 1e-8
    died = [e for e in res.of_kind("death") if e.signature == "1T:I"]
    assert died and abs(died[0].refined["parameter"] - flip_gamma(0.5)) <= 1e-8


def test_every_refined_flip_is_a_multiplier_crossing_minus_one(around16):
    # independent of continuation's locator: Newton solves of the orbit the flip is on, 1e-8 either side of
    # the refined Γ, have a real multiplier on either side of -1 (a period doubling happens between them)
    from dynsys.orbits.returnmap import ORBIT_TOL, _solve, mapper

    res = around16
    mp = mapper(None, None, R5)
    checked = 0
    for e in res.events:
        sp = e.refined
        if sp is None or sp["kind"] != "flip":
            continue
        lo, hi = min(e.interval), max(e.interval)
        # the orbit the flip is on, from the end of the interval where the census holds it, walked by plain
        # Newton steps (natural continuation, 16 steps) to 1e-8 before the flip, then 2e-8 across it: located to 1e-8
        g_star = sp["parameter"]
        o = None
        for end in (lo, hi):
            c = res.censuses[int(np.flatnonzero(res.values == end)[0])]
            o = o or next((a.orbit for a in c.attractors if a.orbit is not None and a.signature == sp["on"]), None)
            if o is not None:
                break
        assert o is not None, e
        # a birth "on the half-period branch": the orbit branches off its half (an unstable orbit run twice)
        half = "half-period branch" in sp.get("detail", "")
        period, m = (o.period // 2, len(o.pattern) // 2) if half else (o.period, len(o.pattern))
        near = g_star - 1e-8 if end < g_star else g_star + 1e-8
        far = g_star + 1e-8 if end < g_star else g_star - 1e-8
        state = o.state
        side = []
        for g in [*np.linspace(end, near, 17)[1:], far]:
            x = _solve(mp, float(g), state, period, m, ORBIT_TOL)
            assert x.converged and len(x.pattern) == m and (half or x.signature == sp["on"]), (e, g, x)
            state = x.state if g != far else state
            if g in (near, far):
                mu = np.asarray(x.multipliers, dtype=complex)
                real = mu[np.abs(mu.imag) < 1e-12].real
                side.append(real.min() + 1.0 if real.size else math.nan)
        assert side[0] * side[1] < 0, (e.signature, sp, side)
        checked += 1
    assert checked >= 8  # the cascade 1T:I -> 2T:II -> 4T -> 8T and the others of the path


def test_every_refined_fold_is_where_the_orbit_ends_with_a_multiplier_one(around16):
    # independent of continuation's locator: walked by plain Newton steps from the census's orbit to 1e-6 and
    # 1e-8 inside the fold, the orbit's multiplier nearest +1 closes in as the square root of the distance;
    # 1e-8 beyond the fold Newton finds no orbit of that pattern near it
    from dynsys.orbits.returnmap import ORBIT_TOL, _solve, mapper
    from dynsys.orbits.settle import _dist

    res = around16
    mp = mapper(None, None, R5)
    checked = 0
    for e in res.events:
        sp = e.refined
        if sp is None or sp["kind"] != "fold":
            continue
        end = max(e.interval) if e.kind == "birth" else min(e.interval)
        c = res.censuses[int(np.flatnonzero(res.values == end)[0])]
        o = next(a.orbit for a in c.attractors if a.orbit is not None and a.signature == sp["on"])
        g_star = sp["parameter"]
        sign = 1.0 if end > g_star else -1.0
        state = o.state
        gap = {}
        for g in [*np.linspace(end, g_star + sign * 1e-6, 17)[1:], g_star + sign * 1e-8]:
            x = _solve(mp, float(g), state, o.period, len(o.pattern), ORBIT_TOL)
            assert x.converged and x.signature == sp["on"], (e, g, x)
            state = x.state
            gap[float(g)] = float(np.min(np.abs(np.asarray(x.multipliers, dtype=complex) - 1.0)))
        d6, d8 = gap[float(g_star + sign * 1e-6)], gap[float(g_star + sign * 1e-8)]
        # |μ - 1| ∝ sqrt(Γ - Γ*) at a fold: 10× from 1e-6 to 1e-8; were Γ* off by 1e-8 the ratio would be 7.1
        assert d8 < 1e-2 and 7.0 <= d6 / d8 <= 12.0, (e.signature, d6, d8)
        y = _solve(mp, float(g_star - sign * 1e-8), state, o.period, len(o.pattern), ORBIT_TOL)
        assert not (y.converged and y.signature == sp["on"]
                    and float(_dist(np.asarray(y.state[0]), np.asarray(y.state[1]), np.asarray(state[0]),
                                    np.asarray(state[1]))) < 1e-3), (e.signature, y)
        checked += 1
    assert checked >= 3  # 1T:II, 1T:III, 3T:III are born at folds on this path


def test_orbits_whose_period_is_exact_only_in_rounding_are_followed_as_sets():
    # at r = 0.8, Γ = 2.0 and 2.02 the attractor is an orbit through a reset of thousands of map steps whose
    # bouncing steps separate (λ ≈ 1.15): its period changes under a rounding-level change, so two values give
    # two signatures; matched by their measures they are one attractor followed, not a death and a birth
    res = dynsys.attractors_across([2.0, 2.02], effects=Effects(restitution=0.8), starts=16)
    a, b = (c.attractors[0] for c in res.censuses)
    assert a.signature != b.signature and a.fraction > 0.9 and b.fraction > 0.9
    assert a.evidence["rounding_sensitive"] and b.evidence["rounding_sensitive"]
    assert a.evidence["bouncing_exponents"][0] > 0.5
    assert res.ids[0][a.label] == res.ids[1][b.label] and not res.events, res.events
    # the same two as orbits (the flag ignored): no match, a death and a birth
    plain = [dataclasses.replace(x, evidence={**x.evidence, "rounding_sensitive": False}) for x in (a, b)]
    assert X._orbit_like(plain[0]) and not X._orbit_like(a)
    F = X._flow(*res.censuses)
    assert X._match(*res.censuses, F) == {a.label: b.label}
    p0, p1 = (dataclasses.replace(c, attractors=(x,) + tuple(c.attractors[1:])) for c, x in zip(res.censuses, plain))
    assert X._match(p0, p1, F) == {}


def test_the_same_in_restitution():
    from scipy.optimize import brentq

    r_pd = brentq(lambda r: flip_gamma(r) - 1.6, 0.05, 0.95, xtol=1e-15)  # 0.46998...
    res = dynsys.attractors_across([0.44, 0.46, 0.48, 0.50], parameter="restitution", gamma=1.6, starts=24)
    assert res.parameter == "restitution" and [c.effects.restitution for c in res.censuses] == [0.44, 0.46, 0.48, 0.5]
    assert all(c.gamma == 1.6 for c in res.censuses)
    born = [e for e in res.of_kind("birth") if e.signature == "2T:II"]
    assert born and born[0].refined["kind"] == "flip"
    assert abs(born[0].refined["parameter"] - r_pd) <= 1e-8
    assert born[0].interval == (0.46, 0.48)


def test_seeds_find_what_the_fresh_starts_miss():
    # a coarse grid misses small basins at Γ = 1.6; seeds from the neighbour's attractors keep them
    coarse = dynsys.attractors(1.6, effects=R5, starts=6)
    rich = dynsys.attractors(1.6, effects=R5, starts=64)
    seeds = X._seeds_of(rich, 4)
    seeded = dynsys.attractors(1.6, effects=R5, starts=6, seeds=seeds)
    missing = set(rich.signatures) - set(coarse.signatures)
    assert missing, coarse
    only = [a for a in seeded.attractors if a.evidence.get("found_by") == "seed"]
    assert only and {a.signature for a in only} <= missing and all(a.count == 0 for a in only)
    assert np.array_equal(seeded.labels >= 0, coarse.labels >= 0)
    assert sum(a.fraction for a in seeded.attractors) + seeded.unresolved_fraction == pytest.approx(1.0)
    res = dynsys.attractors_across([1.58, 1.6], effects=R5, starts=6, seeds_per_attractor=0)
    assert not any(a.evidence.get("found_by") == "seed" for c in res.censuses for a in c.attractors)


def test_bad_paths_are_one_line_errors():
    with pytest.raises(ParameterError, match="values"):
        dynsys.attractors_across([1.6], effects=R5)
    with pytest.raises(ParameterError, match="gamma"):
        dynsys.attractors_across([0.3, 0.4], parameter="restitution")
    with pytest.raises(ParameterError, match="gamma"):
        dynsys.attractors_across([1.5, 1.6], gamma=1.5)
    with pytest.raises(ParameterError, match="parameter"):
        dynsys.attractors_across([1.5, 1.6], parameter="drag")
    with pytest.raises(ParameterError, match="values"):
        dynsys.attractors_across([0.5, 1.5], parameter="restitution", gamma=1.6)


def test_a_budget_ends_the_path_keeping_the_values_done(monkeypatch):
    # The deadline is made to pass after the third census, whatever the machine's speed: a budget measured
    # from a census (7207830) still let the whole path finish on a loaded CI machine (a census's time varies
    # by more than the path's length between calls), and a fixed one (1.5 s) let none finish on another.
    # Ignoring the budget, the path would run all 26 values and end "completed".
    import time

    from dynsys._budget import Budget
    from dynsys.orbits import attractors as A

    budget = Budget(3600.0)
    real, calls = A.attractors, []

    def census(*a, **kw):
        assert kw["max_seconds"] is budget  # the path's one deadline reaches each census
        c = real(*a, **kw)
        calls.append(c)
        if len(calls) == 3:
            budget.deadline = time.monotonic()  # the budget runs out here
        return c

    monkeypatch.setattr(A, "attractors", census)  # across.py imports it at call time
    res = dynsys.attractors_across(np.linspace(1.3, 1.8, 26), effects=R5, starts=16, max_seconds=budget,
                                   refine=False)
    assert res.status == "time-limit" and "max_seconds" in res.message, res.message
    assert len(calls) == 3 and len(res.values) == 3, (len(calls), res.values)
    np.testing.assert_array_equal(res.values, np.linspace(1.3, 1.8, 26)[:3])
    assert len(res.censuses) == len(res.values) == len(res.ids)
    assert all(c.status == "completed" for c in res.censuses)  # the values done are kept whole
