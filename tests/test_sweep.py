"""Tests of dynsys.explore.sweeps: the vectorised lanes against the engines, executors, files."""

from __future__ import annotations

import concurrent.futures as cf
import math

import numpy as np
import pytest

from dynsys import ParameterError, Start, simulate
from dynsys.explore import sweeps as sw
from dynsys.config.params import critical_gamma

# Γ values across [1.05, 8] plus hard spots: Γ -> 1⁺ (short flights, tiny window),
# just around Γc1 and the first flip, next to the grazing point Γ* = 4.6033... of
# docs/model.md (near-tangent second landing), and in the band-2 windows.
GRAZE = 4.6033388487517
HARD = [1.0005, 1.05, 1.7, 2.9, critical_gamma(1) - 1e-6, critical_gamma(1) + 1e-6, 3.5, 3.724, 4.2,
        GRAZE - 1e-4, GRAZE + 1e-4, 5.3, 6.36, 6.8, 7.25, 7.5, 7.9, 8.0, 15.0, 25.0]


def _one_step_error(gamma, engine, kernel, n=120):
    """Largest phase difference (rad) of one lane step from the engine's departures."""
    r = simulate(gamma, n_impacts=n, engine=engine).impacts
    dep = r.takeoff_phase[:-1]
    st = sw.LaneState(gamma=np.full(dep.size, gamma), phase=dep, cycle=np.zeros(dep.size, dtype=np.int64))
    m = sw.lane_map(st, kernel=kernel)
    d = np.abs((m.phase - r.phase[1:] + math.pi) % (2 * math.pi) - math.pi)
    return d.max(), m, r


@pytest.mark.parametrize("kernel", sw.KERNELS)
@pytest.mark.parametrize("engine", ["heyoka", "closed-form"])
def test_lane_map_matches_engines_one_step(kernel, engine):
    # From the same departure, the next impact agrees with both engines to 1e-12 rad
    # for every landing with |w⁻| >= 0.05 g/ω: the engines locate those to ~1e-14 rad.
    # A near-tangent landing (grazing) has a root error ~ eps/|w⁻| in any double
    # method (heyoka's is 4e-12 at |w⁻| = 0.025, next to Γ*), so those are checked
    # against the 50-digit reference instead (test_near_grazing_against_mpmath).
    for g in HARD:
        err, m, r = _one_step_error(g, engine, kernel)
        clean = np.abs(r.v_rel[1:]) >= 0.05 if abs(g - GRAZE) < 1e-3 else np.ones(len(m.phase), dtype=bool)
        d = np.abs((m.phase - r.phase[1:] + math.pi) % (2 * math.pi) - math.pi)
        assert not clean.any() or d[clean].max() <= 1e-12, (g, d[clean].max())
        assert np.array_equal(m.stuck, r.stuck[1:]), g
        # landing velocities: the same root, h' at it (|h''| <= Γ+1 per rad)
        assert np.allclose(m.v_rel[clean], r.v_rel[1:][clean], rtol=0, atol=1e-11 * (g + 1)), g
        # cycles advance the same way (no whole period lost or gained)
        dep_cycle = np.rint((r.takeoff_time[:-1] - r.takeoff_phase[:-1]) / (2 * math.pi)).astype(np.int64)
        assert np.array_equal(m.cycle, r.cycle[1:] - dep_cycle), g


@pytest.mark.parametrize("kernel", sw.KERNELS)
def test_near_grazing_against_mpmath(kernel):
    # The near-tangent landings next to Γ* (|w⁻| ~ 0.02): one lane step from each
    # departure against the 50-digit reference engine, to 1e-12 rad.
    ref = pytest.importorskip("_reference")
    for g in (GRAZE - 1e-4, GRAZE + 1e-4):
        r = simulate(g, n_impacts=12).impacts
        dep = r.takeoff_phase[:-1]
        st = sw.LaneState(gamma=np.full(dep.size, g), phase=dep, cycle=np.zeros(dep.size, dtype=np.int64))
        m = sw.lane_map(st, kernel=kernel)
        for i, phi in enumerate(dep):
            rr = ref.reference_run(g, 1, phase=float(phi))
            err = ref.wrapped_error(int(m.cycle[i]), float(m.phase[i]), rr.impacts[0].time)
            assert err <= 1e-12, (g, i, err, float(m.v_rel[i]))


def test_scalar_fallback_gives_the_same_impacts(monkeypatch):
    # With the Newton bound cut to 2 iterations most flights go to the bracketing
    # fallback (dynsys.step.flight.land); the impacts are the same to rounding
    # (1e-12 rad: two independent root solvers of the same gap function).
    g = np.linspace(1.1, 7.9, 30)
    ref = sw.run_lanes(g, n_impacts=15, kernel="numpy")
    assert ref.fallbacks == 0
    import dynsys.step.lanes as lanes

    monkeypatch.setattr(lanes, "NEWTON_MAX_ITER", 2)
    fb = sw.run_lanes(g, n_impacts=15, kernel="numpy")
    assert fb.fallbacks > 0 and fb.ok.all()
    assert np.abs(fb.phase - ref.phase).max() <= 1e-12
    assert np.array_equal(fb.stuck, ref.stuck)


def test_kernels_agree():
    # the cfunc (SLEEF sin/cos) and numpy kernels solve the same equations: they
    # agree to rounding (a few ulp of the O(10) flight time, amplified along the run
    # only through the map's derivative, so compare the first 5 impacts)
    g = np.linspace(1.05, 8.0, 97)
    a = sw.run_lanes(g, n_impacts=5, kernel="cfunc")
    b = sw.run_lanes(g, n_impacts=5, kernel="numpy")
    assert np.abs(a.phase - b.phase).max() <= 1e-12
    assert np.array_equal(a.stuck, b.stuck)


def test_runs_match_engine_on_attracting_orbits():
    # On attracting periodic orbits the lane run and the engine stay together over
    # many impacts (errors contract), so whole runs agree to 1e-11 rad.
    gs = [1.5, 2.5, 3.5, 4.2, 5.5, 6.9]
    rec = sw.run_lanes(gs, n_impacts=300, transient=0)
    for i, g in enumerate(gs):
        r = simulate(g, n_impacts=300).impacts
        assert np.array_equal(rec.cycle[i], r.cycle)
        assert np.array_equal(rec.stuck[i], r.stuck)
        assert np.abs(rec.phase[i] - r.phase).max() <= 1e-11


def test_rebound_velocity_closed_forms():
    # docs/model.md: on the sticking orbit (Case I, Γ < Γc1) the ball leaves at
    # V_s = sqrt(Γ²-1) (Eq. 2); on the flight-locked band-1 orbit (Γc1 < Γ < sqrt(π²+4))
    # it leaves with the plate velocity u = π.  Tolerances: the V_s branch is
    # evaluated from the same formula (exact); u = Γ cos φ with φ from the root
    # solve (1e-12).
    res = sw.sweep([2.0, 3.5], n_impacts=50, transient=3000, workers=1, progress=False)
    v = res.rebound_velocity
    assert np.all(res.stuck[0]) and np.allclose(v[0], math.sqrt(3.0), rtol=0, atol=0)
    assert not res.stuck[1].any() and np.allclose(v[1], math.pi, rtol=0, atol=1e-12)
    # and the impact velocity V⁻ = -π, V⁻ - u = -2π on the flight-locked orbit
    assert np.allclose(res.v_ball[1], -math.pi, atol=1e-12)
    assert np.allclose(res.v_rel[1], -2 * math.pi, atol=1e-12)


def test_start_above_plate_matches_engine():
    start = Start(phase=0.3, height=0.5, velocity=1.0)
    rec = sw.run_lanes([2.2, 5.0], n_impacts=20, start=start)
    for i, g in enumerate([2.2, 5.0]):
        r = simulate(g, n_impacts=20, start=start).impacts
        assert np.abs(rec.phase[i] - r.phase).max() <= 1e-11
        assert np.array_equal(rec.cycle[i], r.cycle)


def test_engine_method_is_simulate():
    g = [1.7, 4.4]
    res = sw.sweep(g, n_impacts=30, transient=10, engine="heyoka", workers=1, progress=False)
    for i, x in enumerate(g):
        r = simulate(x, n_impacts=30, transient=10).impacts
        assert np.array_equal(res.phase[i], r.phase) and np.array_equal(res.cycle[i], r.cycle)


def test_process_pool_equals_in_process():
    g = np.linspace(1.1, 7.9, 23)
    a = sw.sweep(g, n_impacts=40, transient=40, chunk_size=6, workers=1, progress=False)
    with cf.ProcessPoolExecutor(2) as ex:
        b = sw.sweep(g, n_impacts=40, transient=40, chunk_size=6, executor=ex, progress=False)
    assert a.equal(b)


def test_dask_local_cluster_bit_for_bit():
    distributed = pytest.importorskip("distributed")
    g = np.linspace(1.05, 8.0, 30)
    local = sw.sweep(g, n_impacts=50, transient=50, chunk_size=8, workers=1, progress=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        remote = sw.sweep(g, n_impacts=50, transient=50, chunk_size=8, executor=client, progress=False)
    assert remote.equal(local)
    assert remote.phase.tobytes() == local.phase.tobytes()


def test_save_load_roundtrip(tmp_path):
    res = sw.sweep([1.5, 4.0, 6.0], n_impacts=10, transient=5, workers=1, progress=False,
                   scene='title = "t"\n')
    p = res.save(tmp_path / "s.npz")
    back = sw.load_sweep(p)
    assert back.equal(res)
    assert back.scene == 'title = "t"\n'
    assert (back.method, back.n_impacts, back.transient) == ("lanes", 10, 5)
    np.savez(tmp_path / "other.npz", x=np.zeros(2), meta=np.array('{"format": "x"}'))
    with pytest.raises(ParameterError, match="path"):
        sw.load_sweep(tmp_path / "other.npz")


def test_progress_bar_and_validation(capsys):
    res = sw.sweep([2.0, 3.0], n_impacts=3, transient=0, workers=1, progress=True)
    assert res.status == "completed" and "sweep" in capsys.readouterr().err
    with pytest.raises(ParameterError, match="gamma"):
        sw.sweep([2.0, 0.9], workers=1)
    with pytest.raises(ParameterError, match="gammas"):
        sw.sweep([], workers=1)
    with pytest.raises(ParameterError, match="method"):
        sw.sweep([2.0], method="fast", workers=1)
    with pytest.raises(ParameterError, match="gamma_max"):
        sw.gamma_grid(3.0, 2.0, 10)


@pytest.mark.parametrize("kernel", ["cfunc", "numpy"])
@pytest.mark.parametrize("transient", [0, 1, 7])
def test_vectorised_lanes_are_the_kernel_engine_impact_by_impact(kernel, transient):
    # the same transient on both sides, impact i against impact i: an off-by-one in the
    # lanes' recording (or in the transient count) fails; phases to 1e-12 rad (the
    # vectorised Newton and the scalar solve differ in the last bits only), cycles and
    # stuck flags exactly
    from dynsys.engines.kernel import KernelEngine

    gs = [1.3, 2.0, 3.5, 4.0, 4.7, 6.5, 7.0]
    rec = sw.run_lanes(gs, n_impacts=40, transient=transient, kernel=kernel)
    for i, g in enumerate(gs):
        ref = KernelEngine().run(g, n_impacts=40, transient=transient).impacts
        assert np.array_equal(rec.cycle[i], ref.cycle), g
        assert np.array_equal(rec.stuck[i], ref.stuck), g
        assert np.max(np.abs(rec.phase[i] - ref.phase)) <= 1e-12, g
        assert np.max(np.abs(rec.v_rel[i] - ref.v_rel)) <= 1e-11, g


def test_map_tasks_stops_submitting_at_its_budget():
    """Submitting to a process pool costs ~0.1 ms a task: 108 691 one-start basin chunks under
    max_seconds=0.31 spent 11 s submitting before the deadline was looked at (fuzz api #623)."""
    import time

    from dynsys._budget import OutOfTime

    n = 60_000
    t0 = time.monotonic()
    with pytest.raises(OutOfTime) as e:
        sw.map_tasks(abs, [(-i,) for i in range(n)], workers=2, max_seconds=0.2)
    wall = time.monotonic() - t0
    assert wall < 0.2 + 1.5, wall
    assert len(e.value.done) < n
    # a short list under a budget that holds still runs every task
    assert sw.map_tasks(abs, [(-i,) for i in range(300)], workers=2, max_seconds=60) == list(range(300))


# -----------------------------------------------------------------------------
# one switch (issue 25 point 2): engine= says how a sweep runs; strings are refused as simulate refuses them
# -----------------------------------------------------------------------------


def test_the_one_switch_runs_what_it_names():
    g = np.array([2.0, 4.2, 6.5])
    kw = dict(n_impacts=12, transient=40, workers=1, progress=False)
    ker = sw.sweep(g, engine="kernel", **kw)
    hey = sw.sweep(g, engine="heyoka", **kw)
    cf_ = sw.sweep(g, engine="cfunc", **kw)
    assert (ker.engine, ker.kernel, hey.engine, hey.method, cf_.engine, cf_.kernel) == \
           ("kernel", "numba", "heyoka", "engine", "cfunc", "cfunc")
    for i, x in enumerate(g):  # each is the engine it names, run by run
        k = simulate(float(x), n_impacts=12, transient=40, engine="kernel").impacts
        h = simulate(float(x), n_impacts=12, transient=40, engine="heyoka").impacts
        np.testing.assert_array_equal(ker.phase[i], k.phase)  # the kernel's bits
        np.testing.assert_array_equal(hey.phase[i], h.phase)  # heyoka's bits
        assert np.max(np.abs(cf_.phase[i] - k.phase)) < 1e-9  # the vectorised lanes: the same orbit
    assert sw.sweep(g, engine="closed-form", **kw).equal(ker)  # the kernel's old name


def test_the_former_switches_warn_and_mean_the_same():
    g = [2.0, 5.5]
    kw = dict(n_impacts=8, transient=20, workers=1, progress=False)
    ref = sw.sweep(g, engine="numpy", **kw)
    with pytest.warns(DeprecationWarning, match=r"sweep\(engine='numpy'\)"):
        assert sw.sweep(g, kernel="numpy", **kw).equal(ref)
    with pytest.warns(DeprecationWarning, match=r"sweep\(engine='heyoka'\)"):
        assert sw.sweep(g, method="engine", **kw).engine == "heyoka"
    with pytest.raises(ParameterError, match="engine"):  # a contradiction is refused, not guessed
        sw.sweep(g, method="lanes", engine="heyoka", **kw)
    with pytest.raises(ParameterError) as ei:
        sw.sweep(g, engine="lanes2", **kw)
    assert ei.value.argument == "engine"


@pytest.mark.parametrize("bad", ["4.0", ["4.0"], np.array(["4.0", "5.0"]), [True, 2.0], [2.0, None], [3 + 0j]])
def test_sweep_refuses_what_simulate_refuses(bad):
    with pytest.raises(ParameterError) as ei:
        sw.sweep(bad, n_impacts=3, transient=0, workers=1, progress=False)
    assert ei.value.argument == "gammas" and "\n" not in str(ei.value)
    with pytest.raises(ParameterError):
        simulate("4", n_impacts=3)  # the behaviour the sweep now shares
