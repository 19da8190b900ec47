"""Global continuation of attractors across Γ and r (issue 27, point 1).

Oracles: a plain census at a value of the path (the continuation's fractions there must be its
own), the closed form of the period-1 orbit's flip with restitution, Γ_pd² = (π(1-r)/(1+r))² +
(2(1+r²)/(1+r)²)² (``dynsys.orbits.closed_forms.flip_gamma``), in Γ and in r (the period-2 orbit
is born there), Newton from the previous value's orbit (a matched orbit is that orbit continued),
and the starts' own labels (the basin flow of a birth).
"""

from __future__ import annotations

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
    """Γ 1.56 … 1.64 (step 0.02) at r = 0.5 with the acceptance's 64 × 64 starts."""
    return dynsys.attractors_across(np.round(np.arange(1.56, 1.641, 0.02), 2), effects=R5, starts=64)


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


def test_the_period_doubling_in_gamma_is_located_on_the_closed_form():
    res = dynsys.attractors_across([1.50, 1.52, 1.54], effects=R5, starts=24)
    born = [e for e in res.of_kind("birth") if e.signature == "2T:II"]
    assert len(born) == 1 and born[0].refined is not None
    sp = born[0].refined
    assert sp["kind"] == "flip" and sp["on"] == "1T:I"
    assert abs(sp["parameter"] - flip_gamma(0.5)) <= 1e-8 and sp["precision"] <= 1e-8
    died = [e for e in res.of_kind("death") if e.signature == "1T:I"]
    assert died and abs(died[0].refined["parameter"] - flip_gamma(0.5)) <= 1e-8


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


def test_a_budget_ends_the_path_keeping_the_values_done():
    res = dynsys.attractors_across(np.linspace(1.3, 1.8, 26), effects=R5, starts=16, max_seconds=1.5, refine=False)
    assert res.status == "time-limit" and 1 <= len(res.values) < 26 and "max_seconds" in res.message
    assert len(res.censuses) == len(res.values) == len(res.ids)
