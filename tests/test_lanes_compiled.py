"""The compiled lane kernel (``kernel="numba"``, :mod:`dynsys.step.compiled`).

The kernel is the scalar step's own source compiled (``land_core``, ``reduce_phase``,
``departs_immediately``, ``next_takeoff_split``), with the kernel engine's
bookkeeping.  Compiled without fast-math and calling the same libm, it must give
the kernel engine's bits: the comparisons below are exact (``array_equal``), not
to a tolerance.  The engine itself is checked against the 50-digit mpmath
reference elsewhere; here the lanes are also checked against it directly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynsys.engines.engine import simulate

from dynsys import ParameterError, Start
from dynsys.config.params import critical_gamma
from dynsys.engines.kernel import KernelEngine
from dynsys.explore import sweeps as sw
from dynsys.orbits.bifurcation import grazing_gamma, loss_of_sticking_gamma, period_doubling_gamma
from dynsys.step import compiled, flight, lanes
from dynsys.step.impact import ImpactLaw

numba = pytest.importorskip("numba")

# Γ -> 1⁺ (short flights, a tiny window), both sides of Γc1, next to the band-1
# grazing point Γ*1 (near-tangent landings), band 2 (around the loss of sticking
# and the flip, next to the band-2 grazing point Γ*2), and long flights (large Γ:
# the scalar solve's band stretches)
GAMMAS = [1.0 + 1e-9, 1.0005, 1.05, 2.0, critical_gamma(1) - 1e-6, critical_gamma(1) + 1e-6, 4.2,
          grazing_gamma(1) - 1e-4, grazing_gamma(1) + 1e-4, 5.3, loss_of_sticking_gamma(2) + 1e-6,
          period_doubling_gamma(2) + 1e-3, 7.25, grazing_gamma(2) - 1e-4, grazing_gamma(2) + 1e-4, 15.0, 25.0,
          1e3]


def _engine_records(g, n, transient, start):
    res = KernelEngine().run(float(g), n_impacts=n, transient=transient, start=start)
    assert res.ok and len(res.impacts) == n
    return res.impacts


def _assert_same_as_engine(rec, i, imp):
    assert np.array_equal(rec.phase[i], imp.phase), rec.gamma[i]
    assert np.array_equal(rec.cycle[i], imp.cycle), rec.gamma[i]
    assert np.array_equal(rec.v_rel[i], imp.v_rel), rec.gamma[i]
    assert np.array_equal(rec.stuck[i], imp.stuck), rec.gamma[i]
    # one run core under both (dynsys.step.kernel.run_core): the flights are the same numbers,
    # and NaN in the same place (a start that is itself an impact has no flight before it)
    assert np.array_equal(rec.flight[i], imp.flight_duration, equal_nan=True), rec.gamma[i]
    assert np.isfinite(imp.flight_duration[1:]).all()


def test_bit_for_bit_with_the_kernel_engine():
    # whole runs, chaotic lanes included: any rounding difference would grow along
    # the run, so equality after 400 impacts shows that the compiled step is the engine's
    rec = sw.run_lanes(GAMMAS, n_impacts=300, transient=100, kernel="numba")
    assert rec.kernel == "numba" and rec.ok.all() and rec.fallbacks == 0
    for i, g in enumerate(GAMMAS):
        _assert_same_as_engine(rec, i, _engine_records(g, 300, 100, Start()))


@pytest.mark.parametrize("start", [Start(phase=1.0), Start(phase=2.9), Start(phase=-40.0),
                                   Start(phase=0.3, height=0.7, velocity=0.4),
                                   Start(phase=5.0, height=0.0, velocity=-0.5),
                                   Start(phase=123.4, height=2.0, velocity=-1.0)])
def test_starts_match_the_kernel_engine(start):
    # at rest inside / outside the window, far from phase 0, above the plate, and
    # arriving at the plate (an impact at the start time, recorded as impact 0)
    g = [1.3, 2.7, 4.2, 6.8, 20.0]
    for transient in (0, 3):
        rec = sw.run_lanes(g, n_impacts=40, transient=transient, start=start, kernel="numba")
        assert rec.ok.all()
        for i, x in enumerate(g):
            _assert_same_as_engine(rec, i, _engine_records(x, 40, transient, start))


def test_one_step_lane_map_is_the_scalar_solve():
    # lane_map(kernel="numba") lands every lane with the scalar solve itself
    rng = np.random.default_rng(7)
    g = rng.uniform(1.01, 30.0, 200)
    ts, te = lanes.takeoff_params(g)
    phi = ts + rng.uniform(0.0, 1.0, g.size) * (te - ts)
    m = lanes.lane_map(lanes.LaneState(gamma=g, phase=phi, cycle=np.zeros(g.size, dtype=np.int64)), kernel="numba")
    assert m.fallbacks == 0 and not m.failed.any()
    for i in range(g.size):
        ok, s, w, _, _ = flight.land(float(g[i]), float(phi[i]), 0.0, 0.0, float(ts[i]))
        assert ok and m.flight[i] == s and m.v_rel[i] == w


def test_against_the_mpmath_reference():
    # the first impacts from rest against the 50-digit reference engine: 1e-12 rad
    # (independent arithmetic; errors of a few ulp of the impact time, amplified
    # along the run by the map's derivative, stay far below that over 6 impacts;
    # near Γ*1, |w⁻| ~ 0.02 divides the gap error: still < 1e-12)
    ref = pytest.importorskip("_reference")
    gs = [1.0005, 2.0, grazing_gamma(1) - 1e-4, period_doubling_gamma(2) + 1e-3, 15.0]
    n = 6
    rec = sw.run_lanes(gs, n_impacts=n, kernel="numba")
    for i, g in enumerate(gs):
        rr = ref.reference_run(g, n)
        for j in range(n):
            err = ref.wrapped_error(int(rec.cycle[i, j]), float(rec.phase[i, j]), rr.impacts[j].time)
            assert err <= 1e-12, (g, j, err)


def test_chunk_size_and_executor_independence():
    grid = np.linspace(1.02, 9.0, 61)
    kw = dict(n_impacts=30, transient=20, kernel="numba", progress=False)
    a = sw.sweep(grid, chunk_size=256, workers=1, **kw)
    b = sw.sweep(grid, chunk_size=7, workers=1, **kw)
    c = sw.sweep(grid, chunk_size=16, workers=2, **kw)  # a process pool (forked workers inherit the kernel)
    assert a.kernel == b.kernel == c.kernel == "numba"
    assert a.equal(b) and a.equal(c)
    assert a.to_dict()["kernel"] == "numba"


def test_save_load_keeps_the_kernel(tmp_path):
    res = sw.sweep([2.0, 3.0], n_impacts=5, transient=0, engine="kernel", workers=1, progress=False)
    back = sw.load_sweep(res.save(tmp_path / "s.npz"))
    assert back.kernel == "numba" and back.engine == "kernel" and back.equal(res)
    # the former spelling of one kernel-engine run per Γ runs the kernel engine over the lanes:
    # the same bits as simulate(engine="kernel") (one switch, engine=, since issue 25)
    with pytest.warns(DeprecationWarning, match="engine='kernel'"):
        eng = sw.sweep([2.0], n_impacts=5, transient=0, method="engine", engine="kernel", workers=1, progress=False)
    ref = simulate(2.0, n_impacts=5, transient=0, engine="kernel").impacts
    assert eng.engine == "kernel" and np.array_equal(eng.phase[0], ref.phase)


def test_default_kernel_and_without_numba(monkeypatch):
    assert lanes.default_kernel() == "numba"
    assert sw.sweep([2.0], n_impacts=3, workers=1, progress=False).kernel == "numba"
    monkeypatch.setattr(compiled, "available", lambda: False)
    assert lanes.default_kernel() == "cfunc"
    res = sw.sweep([2.0], n_impacts=3, workers=1, progress=False)
    assert res.kernel == "cfunc"
    with pytest.raises(ParameterError, match="kernel.*numba"):
        sw.run_lanes([2.0], n_impacts=3, kernel="numba")
    with pytest.raises(ParameterError, match="kernel"):
        sw.run_lanes([2.0], n_impacts=3, kernel="fortran")


@pytest.mark.parametrize("r", [0.3, 0.5, 0.9])
def test_restitution_lanes_are_the_kernel_engine(r):
    # the numba lanes run the kernel engine's run core with the chatter rule: bit for bit,
    # chattering lanes (exact hops recorded as impacts) and chaotic ones included
    from dynsys.config.effects import Effects

    eff = Effects(restitution=r)
    gs = [1.05, 1.4, 1.6, 2.0, 3.5]
    rec = sw.run_lanes(gs, n_impacts=300, transient=200, kernel="numba", effects=eff)
    assert rec.ok.all()
    chatter = 0
    for i, g in enumerate(gs):
        res = KernelEngine(effects=eff).run(g, n_impacts=300, transient=200)
        for f, want in (("phase", res.impacts.phase), ("cycle", res.impacts.cycle), ("v_rel", res.impacts.v_rel),
                        ("stuck", res.impacts.stuck), ("kind", res.impacts.kind)):
            assert np.array_equal(getattr(rec, f)[i], want), (g, f)
        chatter += int(np.count_nonzero(rec.kind[i] == 2))
    assert chatter > 0  # the lanes did chatter (else the rule would not be tested)


def test_vectorised_kernels_refuse_what_they_cannot_honour():
    class AlwaysStick(ImpactLaw):
        def departs(self, phase, gamma, tau_s=None):
            return False

    for k in ("cfunc", "numpy"):
        with pytest.raises(ParameterError, match="impact_law"):
            sw.run_lanes([2.0], n_impacts=3, kernel=k, impact_law=ImpactLaw(restitution=0.5))
    # a custom window rule is honoured on the numba lanes (their Python form), refused by the others
    rec = sw.run_lanes([3.5, 4.0], n_impacts=20, kernel="numba", impact_law=AlwaysStick())
    assert rec.stuck.all()
    with pytest.raises(ParameterError, match="impact_law"):
        sw.run_lanes([3.5], n_impacts=3, kernel="cfunc", impact_law=AlwaysStick())


def test_jit_compiles_the_source_and_keys_the_cache_by_the_call_graph(monkeypatch):
    # the Python functions stay Python; the compiled clone is the same code object
    d = compiled.jit(flight.land_core)
    assert d.py_func.__code__ is flight.land_core.__code__ and d.py_func is not flight.land_core
    assert compiled.jit(flight.gap_and_rate).py_func.__code__ is flight.gap_and_rate.__code__
    assert d(2.5, 0.6, 0.0, 0.0, math.asin(1 / 2.5)) == flight.land_core(2.5, 0.6, 0.0, 0.0, math.asin(1 / 2.5))
    # numba's cache sees only the cached function's own file; the fingerprint covers
    # the callees and the constants they freeze (an edit there must be a cache miss)
    fp = compiled._fingerprint(compiled.land_lanes)
    assert compiled._fingerprint(compiled.land_lanes) == fp
    monkeypatch.setattr(flight, "NEWTON_STEP_RTOL", 8e-16)  # a constant read by _concave, two calls down
    assert compiled._fingerprint(compiled.land_lanes) != fp
