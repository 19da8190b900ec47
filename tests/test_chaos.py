"""Chaos measured, not inferred (issue 27, point 2): Lyapunov spectra with block errors, the area
contraction, the transient test and the verdicts.

Oracles: the exact sum law λ₁ + λ₂ = 2 ln r + (boundary term) of an area-contracting map with no
reset (``det J = r² w⁻_i/w⁻_{i+1}``), an independent estimate of λ₁ from the separation of two
nearby trajectories of the map itself (no Jacobians, no QR), the scatter of independent runs
against the stated standard error, and the exact reset rule iterated independently.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import dynsys
from dynsys import Effects, Start
from dynsys.orbits import attractors as A
from dynsys.orbits import chaos as C
from dynsys.orbits.lyapunov import lyapunov_exponents

R5 = Effects(restitution=0.5)


@pytest.fixture(scope="module")
def census175():
    return dynsys.attractors(1.75, effects=R5, starts=32)


def _chaotic(c):
    got = [a for a in c.attractors if a.kind == "chaotic"]
    assert len(got) == 1, c
    return got[0]


def _separation_exponent(gamma, effects, x, n, d0=1e-9):
    """λ₁ from two trajectories d0 apart, renormalised every step (the map only: no Jacobians, no QR)."""
    mp = A.mapper(None, None, effects)
    a = np.array(x, dtype=float)
    b = a + np.array([d0, 0.0])
    total = 0.0
    for _ in range(n):
        ma = mp.steps(a[0], a[1], gamma, 1, jacobians=False)
        mb = mp.steps(b[0], b[1], gamma, 1, jacobians=False)
        a = np.array(ma.end)
        e = np.array(mb.end) - a
        e[0] = (e[0] + math.pi) % (2 * math.pi) - math.pi
        d = math.hypot(*e)
        total += math.log(d / d0)
        b = a + e * (d0 / d)
    return total / n


def test_lyapunov_at_1_75_with_its_error_and_the_area_contraction(census175):
    ch = _chaotic(census175)
    lam = ch.lyapunov
    l1, l2 = lam.exponents
    e1 = lam.standard_errors[0]
    assert math.isfinite(e1) and 0 < e1 < 0.02 and lam.blocks == 20 and lam.resets == 0
    assert l1 > C.CHAOS_SIGMAS * e1  # chaotic with its error, not by a threshold
    # no step chatters on it: λ₁ + λ₂ = 2 ln r within its error (Liouville on the impact section)
    assert lam.area_contraction == pytest.approx(2 * math.log(0.5), abs=1e-15)
    assert abs(l1 + l2 - 2 * math.log(0.5)) <= 3 * lam.sum_standard_error and lam.area_check is True
    d = ch.to_dict()
    assert d["lyapunov_standard_errors"][0] == pytest.approx(e1) and d["evidence"]["verdict"] == "chaotic"
    # an independent estimate: two nearby trajectories of the map, renormalised (no derivatives)
    x = (float(ch.sample[0, -1]), float(ch.sample[1, -1]))
    n = 4000
    lfd = _separation_exponent(1.75, R5, x, n)
    err = e1 * math.sqrt(lam.n_steps / n)  # the error of an n-step estimate
    assert abs(lfd - l1) <= 4 * math.hypot(err, e1), (lfd, l1, err)


def test_the_stated_error_matches_the_scatter_of_independent_runs(census175):
    # eight members of the chaotic basin, each its own run (transient included): independent estimates
    ch = _chaotic(census175)
    members = np.flatnonzero(census175.labels == ch.label)[::37][:8]
    runs = [lyapunov_exponents(1.75, effects=R5, n_steps=5000, start=census175.starts.start(int(i))) for i in members]
    l1 = np.array([r.exponents[0] for r in runs])
    se = np.mean([r.standard_errors[0] for r in runs])
    ratio = l1.std(ddof=1) / se
    assert 0.35 < ratio < 2.0, (ratio, l1, se)  # 8 runs: the chi-square 95 % band of the ratio is [0.46, 1.5]


def test_block_errors_depend_on_the_blocks():
    st = Start(phase=0.3, height=0.0, velocity=3.0)
    one = lyapunov_exponents(1.75, effects=R5, n_steps=6000, start=st, blocks=1)
    many = lyapunov_exponents(1.75, effects=R5, n_steps=6000, start=st, blocks=12)
    assert one.exponents == many.exponents  # the same run
    assert math.isnan(one.standard_errors[0]) and math.isfinite(many.standard_errors[0])
    assert many.blocks == 12 and len(many.block_exponents) == 12
    # the blocks' mean is the run's exponent (equal blocks of 500 steps)
    assert np.mean([b[0] for b in many.block_exponents]) == pytest.approx(many.exponents[0], rel=1e-12)


def test_the_old_positional_call_warns_and_gives_the_same_numbers():
    st = Start(phase=0.3, height=0.0, velocity=3.0)
    new = lyapunov_exponents(1.75, effects=R5, n_steps=3000, start=st)
    with pytest.warns(DeprecationWarning, match="effects="):
        old = lyapunov_exponents(1.75, 0.5, 3000, start=st)
    with pytest.warns(DeprecationWarning):
        kw = lyapunov_exponents(1.75, restitution=0.5, n_steps=3000, start=st)
    assert old.exponents == new.exponents == kw.exponents
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lyapunov_exponents(1.75, effects=R5, n_steps=100, start=st)  # the new form is silent
    with pytest.raises(dynsys.ParameterError, match="positional"):
        lyapunov_exponents(1.75, 0.5, 3000, 5)


def _fake(l1, e1, resets=0):
    from dynsys.orbits.lyapunov import Lyapunov

    def fake(gamma, *, effects=None, n_steps=0, start=None, **kw):
        return Lyapunov(gamma=gamma, exponents=(l1, -1.5), n_steps=n_steps, kind_counts={"I": n_steps},
                        resets=resets, bouncing_exponents=(l1, -1.5), sum_law=None, status=dynsys.Status.COMPLETED,
                        message="", engine="kernel", effects=effects, start=start or Start(),
                        standard_errors=(e1, e1), blocks=20, sum_standard_error=e1)
    return fake


@pytest.mark.parametrize("l1,e1,same,kind", [(0.1, 0.002, 0.9, "chaotic"), (0.001, 0.002, 0.9, "quasi-periodic"),
                                             (0.1, 0.002, 0.2, "unresolved"), (-0.05, 0.002, 0.9, "unresolved")])
def test_verdicts_follow_the_measurements(monkeypatch, l1, e1, same, kind):
    import dynsys.orbits.lyapunov as L

    monkeypatch.setattr(L, "lyapunov_exponents", _fake(l1, e1))
    monkeypatch.setattr(C, "_long_period", lambda *a: None)  # no period found
    v = C.verdict(1.6, R5, Start(), n_steps=1000, same_set=same)
    assert v.kind == kind, v
    if kind == "unresolved":
        assert ("transient" in v.reason) == (same < C.SAME_SET_OVERLAP)
    assert v.evidence["same_set_overlap"] == same and v.evidence["standard_errors"][0] == e1


def test_the_transient_test_tells_one_set_from_another(census175):
    c16 = dynsys.attractors(1.6, effects=R5, starts=24)
    ch = _chaotic(c16)
    mp = A.mapper(None, None, R5)
    x = (float(ch.sample[0, -1]), float(ch.sample[1, -1]))
    ms = mp.steps(x[0], x[1], 1.6, 8000, jacobians=False)
    p1 = C.natural_measure(c16.grid, ms.phase[:4000], ms.relative_velocity[:4000])
    p2 = C.natural_measure(c16.grid, ms.phase[4000:], ms.relative_velocity[4000:])
    assert C.measure_overlap(p1, p2) >= C.SAME_SET_OVERLAP
    assert C.measure_overlap(p1, p1) == pytest.approx(1.0)
    p2t = next(a for a in c16.attractors if a.signature == "2T:II")
    q = C.natural_measure(c16.grid, p2t.sample[0], p2t.sample[1])
    assert C.measure_overlap(p1, q) < 0.05  # the period-2 orbit is another set
    assert ch.evidence["same_set_overlap"] >= C.SAME_SET_OVERLAP


def test_a_long_period_through_a_reset_is_found_by_a_longer_run():
    # r = 0.8, Γ = 2.0: one reset per ~1900 steps, beyond the census's rings; the chaos test's
    # longer record finds two resets that reach the same state, and says the period is
    # rounding-sensitive (the bouncing steps between resets separate at λ > 0)
    r8 = Effects(restitution=0.8)
    c = dynsys.attractors(2.0, effects=r8, starts=6)
    assert len(c.attractors) == 1 and c.unresolved_fraction == 0.0
    a = c.attractors[0]
    assert a.kind == "chattering" and a.evidence["rounding_sensitive"] is True
    m = len(a.orbit.pattern)
    assert m > A.MAX_RESET_PERIOD and a.orbit.pattern.count("C") >= 1
    # independent: the engine's run from the representative start, then the map iterated: the resets
    # recur exactly every m steps, each followed by the same state bit for bit
    mp = A.mapper(None, None, r8)
    res = mp.run(2.0, 1, 3000, a.representative)
    x = (float(res.impacts.phase[-1]), float(res.impacts.v_rel[-1]))
    ms = mp.steps(x[0], x[1], 2.0, 5 * m, jacobians=False)
    k = np.frombuffer(ms.kind.encode(), dtype=np.uint8)
    idx = np.flatnonzero(k == ord("C"))
    first = idx[idx >= 0][0]
    nxt = idx[idx > first][0]
    assert nxt - first == m  # one chatter per period
    assert ms.phase[first] == ms.phase[nxt] and ms.relative_velocity[first] == ms.relative_velocity[nxt]
