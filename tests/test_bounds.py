"""Issue 21: bounded for every input, on every path; one status everywhere.

Each acceptance point of the issue is measured here: refusals in one line within
10 s and 1 GB (peak RSS of the child from ``os.wait4``), the wall-clock budget
(``--max-seconds`` / ``max_seconds``) ending work with ``Status.TIME_LIMIT`` and
keeping it, the lock's takeover race, a full disk and a folder made read-only
mid-run, and one status vocabulary in every result and every command's JSON.
"""

from __future__ import annotations

import ast
import json
import math
import multiprocessing as mp
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import dynsys
import dynsys.explore.sweeps
from dynsys._budget import Budget
from dynsys._io import LOCK_NAME, FolderBusy, FolderLock, OutputError, process_start_ticks
from dynsys._limits import MAX_ORBIT_TOL, check_orbit_tol
from dynsys._validate import ParameterError
from dynsys.model.records import Status

ROOT = pathlib.Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
LIMIT_S, LIMIT_BYTES = 10.0, 1.0e9


class Wall(float):
    """A child's wall time in seconds, with its own CPU seconds (user + system, ``os.wait4``) as ``cpu``:
    a refusal's cost is judged on its CPU time, which a loaded machine does not inflate as it does the
    wall time (at load 11 on 2 cores a cold ``python -m dynsys`` took over 10 s of wall for ~2 s of CPU)."""

    cpu: float


def run_measured(args, cwd, *, env=None, timeout=60.0):
    """As :func:`run_cli`, with the child's own peak RSS and CPU time (``os.wait4``)."""
    t0 = time.monotonic()
    p = subprocess.Popen([sys.executable, "-m", "dynsys", *map(str, args)], cwd=cwd, env=env or ENV,
                         stdout=open(os.path.join(cwd, ".out"), "w"), stderr=open(os.path.join(cwd, ".err"), "w"))
    while True:
        pid, status, ru = os.wait4(p.pid, os.WNOHANG)
        if pid:
            break
        if time.monotonic() - t0 > timeout:
            p.kill()
            pid, status, ru = os.wait4(p.pid, 0)
            break
        time.sleep(0.01)
    p.returncode = os.waitstatus_to_exitcode(status)
    wall = Wall(time.monotonic() - t0)
    wall.cpu = ru.ru_utime + ru.ru_stime
    out = pathlib.Path(cwd, ".out").read_text()
    err = pathlib.Path(cwd, ".err").read_text()
    os.remove(os.path.join(cwd, ".out"))
    os.remove(os.path.join(cwd, ".err"))
    return p.returncode, out, err, wall, ru.ru_maxrss * 1024


def one_line(err: str, cmd: str, needle: str):
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err, err
    assert len(lines) == 1, err
    assert lines[0].startswith(f"dynsys {cmd}: error: "), err
    assert needle in lines[0], err


# -----------------------------------------------------------------------------
# every escaping input of the issue: refused in one line, or bounded, within 10 s and 1 GB
# -----------------------------------------------------------------------------

SCENE_IMPACTS = """
[gamma]
value = 4.0
[outputs.impacts]
impacts = 1000000000000
"""

SCENE_TRAJECTORIES = """
[gamma]
value = 4.0
[outputs.trajectories]
gammas = [4.0]
cycles = 100000000
"""


@pytest.mark.parametrize("args, needle", [
    (["simulate", "--gamma", 4, "--impacts", 1, "--transient", 100000000000], "--transient="),
    (["orbit", "--gamma", 4, "--max-period", 100000000], "--max-period="),
    (["simulate", "--gamma", 4, "--impacts", 2, "--frequency", "1e-300"], "--frequency="),
    (["simulate", "--gamma", 4, "--impacts", 2, "--frequency", "1e300"], "--frequency="),
    (["energy", "--gamma", 2.5, "--frequency", "1e-300"], "--frequency="),
    (["orbit", "--gamma", 4, "--tol", 10], "--tol="),
    (["scene", "impacts.toml", "--out", "o1"], "outputs.impacts.impacts="),
    (["scene", "traj.toml", "--out", "o2"], "outputs.trajectories.cycles="),
    (["simulate", "--gamma", 4, "--impacts", "1e12"], "--impacts="),
    (["simulate", "--gamma", 4, "--impacts", 2, "--max-seconds", "nan"], "--max-seconds="),
])
def test_the_issues_inputs_are_refused_in_one_line_quickly(tmp_path, args, needle):
    (tmp_path / "impacts.toml").write_text(SCENE_IMPACTS)
    (tmp_path / "traj.toml").write_text(SCENE_TRAJECTORIES)
    code, out, err, wall, rss = run_measured(args, tmp_path)
    assert code == 2, (code, err)
    one_line(err, args[0], needle)
    # < 10 s of the child's own CPU (the probe's answer), and a wall bound that holds at load 8
    assert wall.cpu < LIMIT_S and wall < 6 * LIMIT_S and rss < LIMIT_BYTES, (wall, wall.cpu, rss)
    assert not any(tmp_path.rglob(".dynsys-tmp-*")) and not any(tmp_path.rglob(LOCK_NAME))


def test_api_huge_gamma_and_transient_refused_at_once():
    t0 = time.monotonic()
    with pytest.raises(ParameterError) as e:
        dynsys.simulate(1e10, n_impacts=1)
    assert e.value.argument == "gamma"
    with pytest.raises(ParameterError) as e:
        dynsys.simulate(4.0, n_impacts=1, transient=10**11)
    assert e.value.argument == "transient" and "memory" in str(e.value)
    with pytest.raises(ParameterError) as e:
        dynsys.Drive(gamma=4.0, frequency_hz=1e-300)
    assert e.value.argument == "frequency_hz"
    with pytest.raises(ParameterError) as e:
        dynsys.energy_report(2.5, frequency_hz=1e300)
    assert e.value.argument == "frequency_hz"
    with pytest.raises(ParameterError) as e:
        dynsys.simulate(4.0, n_impacts=10**400)
    assert e.value.argument == "n_impacts"
    assert time.monotonic() - t0 < 2.0


def test_drive_scales_bound_is_where_si_numbers_stop_being_finite():
    # inside the range every SI result of a run is a finite number; outside, one line names f
    d = dynsys.Drive(gamma=4.0, frequency_hz=1e-70)
    assert math.isfinite(d.amplitude_m) and d.length_scale_m > 0
    rep = dynsys.energy_report(2.5, frequency_hz=1e-30)
    assert rep.status == Status.COMPLETED and math.isfinite(rep.power_W) and rep.power_W > 0
    for f in (1e-100, 1e100):  # g/ω² = 2.5e199 m, 2.5e-201 m: their squares are not doubles
        with pytest.raises(ParameterError, match="frequency_hz=.*g/ω²"):
            dynsys.Drive(gamma=4.0, frequency_hz=f)
    with pytest.raises(ParameterError) as e:
        dynsys.Drive(gamma=4.0, g=1e-300)
    assert e.value.argument == "g"


def test_orbit_tolerance_bound_is_where_orbits_stop_being_certified():
    # at the bound the orbit is still found (2T:IS at Γ = 4); a coarser tol answered "not-converged"
    assert dynsys.find_orbit(4.0, tol=MAX_ORBIT_TOL).signature == "2T:IS"
    assert check_orbit_tol("tol", 1e-12) == 1e-12
    with pytest.raises(ParameterError, match="too coarse"):
        check_orbit_tol("--tol", 10 * MAX_ORBIT_TOL)


# -----------------------------------------------------------------------------
# the wall-clock budget
# -----------------------------------------------------------------------------

def test_simulate_ends_at_its_budget_and_keeps_what_it_recorded():
    dynsys.simulate(4.0, n_impacts=4)  # compile outside the budget
    t0 = time.monotonic()
    res = dynsys.simulate(4.0, n_impacts=250_000, max_seconds=0.3)  # ~1.2 s of work, floor 0.25 s
    wall = time.monotonic() - t0
    assert res.status == Status.TIME_LIMIT and res.bound_reached == "seconds"
    assert wall < 0.3 + 0.5, wall
    n = len(res.impacts)
    assert 0 < n < 250_000 and f"{n} of 250000 impacts recorded" in res.message
    # what was kept is the run itself: the same impacts as an unbudgeted run of that length
    ref = dynsys.simulate(4.0, n_impacts=n)
    assert np.array_equal(res.impacts.phase, ref.impacts.phase)
    assert np.array_equal(res.impacts.cycle, ref.impacts.cycle)


def test_an_engine_that_does_not_poll_is_stopped_at_the_deadline_in_a_worker():
    # the kernel's run loop takes no budget yet: simulate runs it where the deadline can stop it
    # 3·10⁶ impacts: ~1.3 s even when the forked worker inherits the loaded kernel (600 000 took
    # 0.23 s then, and completed, once an earlier test had loaded every compiled entry)
    t0 = time.monotonic()
    res = dynsys.simulate(4.0, n_impacts=3_000_000, engine="kernel", max_seconds=0.5)
    assert time.monotonic() - t0 < 0.5 + 2.5  # the deadline, then SIGTERM/join of the worker
    assert res.status == Status.TIME_LIMIT and res.bound_reached == "seconds" and len(res.impacts) == 0
    assert "nothing kept" in res.message
    # one that finishes in time is the engine's own result, bit for bit
    a = dynsys.simulate(4.0, n_impacts=500, engine="kernel", max_seconds=30)
    b = dynsys.simulate(4.0, n_impacts=500, engine="kernel")
    assert a.status == Status.COMPLETED and np.array_equal(a.impacts.phase, b.impacts.phase)


def test_call_stoppable_raises_the_workers_exception():
    from dynsys._budget import call_stoppable

    with pytest.raises(ZeroDivisionError):
        call_stoppable(divmod, (1, 0), Budget(10))
    assert call_stoppable(divmod, (7, 2), Budget(10)) == (3, 1)
    from dynsys._validate import check_positive

    with pytest.raises(ParameterError) as e:  # a refusal in the worker is the same refusal here
        call_stoppable(check_positive, ("--grid-step", -1.0), Budget(10))
    assert e.value.argument == "--grid-step" and e.value.value == -1.0


def test_budget_ends_a_restitution_run_too():
    eff = dynsys.Effects(restitution=0.5)
    res = dynsys.simulate(4.0, n_impacts=250_000, effects=eff, max_seconds=0.3)
    assert res.status == Status.TIME_LIMIT and res.bound_reached == "seconds" and len(res.impacts) > 0


def test_a_run_that_cannot_finish_in_its_budget_is_refused_before_it_starts():
    t0 = time.monotonic()
    with pytest.raises(ParameterError) as e:
        dynsys.simulate(4.0, n_impacts=10**7, max_seconds=1.0)
    assert e.value.argument == "n_impacts" and "at least" in e.value.reason
    assert time.monotonic() - t0 < 0.5


def test_simulate_command_budget_exit_code_and_json(tmp_path):
    allowed = 3.0 + max(0.0, _startup_s(tmp_path, ("scene", "long.toml", "--plan")) - 1.0)
    code, out, err, wall, rss = run_measured(
        ["simulate", "--gamma", 4, "--impacts", 400000, "--max-seconds", 1.5, "--json"], tmp_path)
    doc = json.loads(out)
    assert code == Status.TIME_LIMIT.exit_code == 3, err
    assert doc["status"] == "time-limit" and doc["bound_reached"] == "seconds"
    assert 0 < len(doc["impacts"]["phase"]) < 400000
    assert wall < allowed, (wall, allowed)


LONG_SCENE = """
title = "a long sweep"
[gamma]
min = 2.0
max = 4.0
resolution = 4000
[run]
impacts = 100
transient = 4000
chunk_size = 128
[outputs.bifurcation]
file = "fig1.png"
"""


def _startup_s(tmp_path, args=("--version",)) -> float:
    """Wall time of a command that computes nothing (``--plan``, ``--version``) now: the start-up
    and imports on this machine at this load."""
    return min(run_measured(list(args), tmp_path)[3] for _ in range(2))


def test_max_seconds_2_ends_a_long_scene_in_3_s_keeping_resumable_chunks(tmp_path):
    (tmp_path / "long.toml").write_text(LONG_SCENE)
    # the issue's 3 s on an ordinary machine; on a loaded one, what the load adds to a start-up
    # beyond 1 s is not time the budget overran (the machine is shared by several sessions)
    allowed = 3.0 + max(0.0, _startup_s(tmp_path, ("scene", "long.toml", "--plan")) - 1.0)
    out_dir = tmp_path / "out"

    def stored():
        return sorted(p.name for p in out_dir.glob(".dynsys-chunks/*/chunk-*.npz"))

    code, out, err, wall, rss = run_measured(["scene", "long.toml", "--out", "out", "--max-seconds", 2, "--json",
                                              "--workers", 2], tmp_path)
    assert out.strip(), (code, err)
    doc = json.loads(out)
    assert code == 3 and doc["status"] == "time-limit", (code, err)
    assert wall <= allowed, (wall, allowed)
    assert len(list(out_dir.glob(".dynsys-chunks/*/manifest.json"))) == 1
    assert not (out_dir / "fig1.npz").exists()  # a partial sweep is not written out
    assert any("--resume" in n for n in doc["notes"]), doc["notes"]
    assert not any(out_dir.rglob(".dynsys-tmp-*")) and not (out_dir / LOCK_NAME).exists()
    # without --resume the kept work is not discarded by surprise
    code, _, err, _, _ = run_measured(["scene", "long.toml", "--out", "out"], tmp_path)
    assert code == 2 and "--resume" in err
    # resumed under budgets: the chunks kept only grow (a loaded machine may keep none in 2 s)
    kept = stored()
    for seconds in (4, 8, 16):
        if kept:
            break
        code, out, err, _, _ = run_measured(["scene", "long.toml", "--out", "out", "--resume", "--json",
                                             "--max-seconds", seconds, "--workers", 2], tmp_path)
        assert code in (0, 3), err
        assert set(kept) <= set(stored())
        kept = stored()
    assert 0 < len(kept) < 32, kept
    code, out, err, wall, _ = run_measured(["scene", "long.toml", "--out", "out", "--resume", "--json",
                                            "--max-seconds", 300], tmp_path, timeout=300)
    doc = json.loads(out)
    assert code == 0 and doc["status"] == "completed", err
    assert any(f"resumed: {len(kept)} of 32 chunks read back" in n for n in doc["notes"]), doc["notes"]
    sw = dynsys.explore.sweeps.load_sweep(out_dir / "fig1.npz")
    assert sw.ok.all() and sw.status == Status.COMPLETED
    # lanes are independent and bit-identical: a kept chunk's and a resumed chunk's lanes as computed alone
    first = int(kept[0][6:-4])
    rows = sorted({first * 128, first * 128 + 127, 3999})
    ref = dynsys.explore.sweeps.run_lanes(sw.gamma[rows], n_impacts=100, transient=4000)
    assert np.array_equal(ref.phase, sw.phase[rows]) and np.array_equal(ref.cycle, sw.cycle[rows])


def test_sweep_api_budget_keeps_finished_chunks_and_resumes_bit_for_bit(tmp_path):
    g = dynsys.gamma_grid(2.0, 4.0, 4096)
    store = tmp_path / "store"
    dynsys.sweep(g[:2], n_impacts=2, transient=2, workers=1)  # compile the lanes outside the budget
    # the budget is measured in chunks, not seconds: at load 5-8 a chunk took 1.3 s and a fixed
    # 2.5 s ended with 0 of 64 chunks; four chunks' time (and the pool's start) keeps a few, not all 64
    t = time.monotonic()
    dynsys.sweep(g[:64], n_impacts=50, transient=6000, workers=1)
    budget = 1.0 + 4.0 * (time.monotonic() - t)
    part = dynsys.sweep(g, n_impacts=50, transient=6000, chunk_size=64, workers=2, store=store, max_seconds=budget)
    assert part.status == Status.TIME_LIMIT and "resume with resume=True" in part.message
    done = len(list(store.glob("chunk-*.npz")))
    assert 0 < done < 64 and part.ok.sum() == done * 64
    assert np.isnan(part.phase[~part.ok]).all()
    full = dynsys.sweep(g, n_impacts=50, transient=6000, chunk_size=64, workers=2, store=store, resume=True)
    assert full.status == Status.COMPLETED and full.ok.all()
    ok = part.ok
    assert np.array_equal(full.phase[ok], part.phase[ok])  # the kept lanes are the final ones
    ref = dynsys.explore.sweeps.run_lanes(g[[0, 2000, 4095]], n_impacts=50, transient=6000)
    assert np.array_equal(ref.phase, full.phase[[0, 2000, 4095]])


def test_energy_report_status_and_budget():
    ok = dynsys.energy_report(2.5)
    assert ok.status == Status.COMPLETED and ok.to_dict()["status"] == "completed"
    assert len(repr(ok)) < 400  # compact: not every nested record
    # a Γ without a short periodic orbit uses the time average: a tiny budget ends it
    t0 = time.monotonic()
    rep = dynsys.energy_report(7.439, max_seconds=0.5, fallback_impacts=2_000_000)
    assert time.monotonic() - t0 < 3.0
    assert rep.status in (Status.TIME_LIMIT, Status.COMPLETED)
    if rep.method == "time-average":
        assert rep.status == Status.TIME_LIMIT and "wall-clock budget" in rep.message


# -----------------------------------------------------------------------------
# the lock
# -----------------------------------------------------------------------------

def test_lock_held_by_a_live_unrelated_pid_is_taken_over(tmp_path):
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        time.sleep(0.05)
        ticks = process_start_ticks(other.pid)
        assert ticks is not None
        host = os.uname().nodename
        # recorded with another start time: the pid was reused by an unrelated process
        (tmp_path / LOCK_NAME).write_text(json.dumps({"pid": other.pid, "pid_start": ticks - 1, "host": host}))
        with FolderLock("--out", tmp_path) as lock:
            assert lock.stale["pid"] == other.pid
        # an old lock without the start time, written before that process started
        (tmp_path / LOCK_NAME).write_text(json.dumps({"pid": other.pid, "host": host, "started": time.time() - 3600}))
        with FolderLock("--out", tmp_path) as lock:
            assert lock.stale["pid"] == other.pid
        # the same pid *and* start time: a live run, refused
        (tmp_path / LOCK_NAME).write_text(json.dumps({"pid": other.pid, "pid_start": ticks, "host": host}))
        with pytest.raises(FolderBusy, match=f"pid {other.pid}"):
            FolderLock("--out", tmp_path).acquire()
    finally:
        other.kill()
        other.wait()


def _contender(folder, barrier, results, hold):
    lock = FolderLock("--out", folder, what="contender")
    barrier.wait()
    try:
        lock.acquire()
    except FolderBusy:
        results.put("busy")
        hold.wait()
        return
    results.put("won")
    hold.wait()  # keep it until every contender has tried
    lock.release()


@pytest.mark.parametrize("round_", range(12))
def test_two_takeovers_race_and_exactly_one_wins(tmp_path, round_):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / LOCK_NAME).write_text(json.dumps({"pid": dead.pid, "host": os.uname().nodename}))
    ctx = mp.get_context("fork")
    n = 2 + round_ % 3  # two, three or four takers at once
    barrier, results, hold = ctx.Barrier(n), ctx.Queue(), ctx.Event()
    procs = [ctx.Process(target=_contender, args=(str(tmp_path), barrier, results, hold)) for _ in range(n)]
    for p in procs:
        p.start()
    got = [results.get(timeout=20) for _ in range(n)]
    hold.set()
    for p in procs:
        p.join(10)
    assert got.count("won") == 1, got
    assert not (tmp_path / LOCK_NAME).exists()


def _stop(p, seconds=120.0):
    """End a helper process of a test: SIGINT, then SIGKILL if it has not ended within ``seconds``
    (a loaded machine: the test's verdict does not depend on how fast the helper stops)."""
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
        try:
            p.wait(seconds)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(30)


def _wait_for(path, p, seconds=300.0) -> bool:
    """Wait until ``path`` exists while ``p`` runs (its start-up takes ~10x longer at load 8)."""
    t_end = time.monotonic() + seconds
    while not path.exists() and time.monotonic() < t_end and p.poll() is None:
        time.sleep(0.05)
    return path.exists()


def test_two_resumers_of_one_store_one_is_refused(tmp_path):
    """The holder runs until the test stops it (a sweep far longer than the test, so it still holds
    the lock when the second resumer comes, at any load): the second one is refused naming it."""
    store = tmp_path / "store"
    code = ("import dynsys; dynsys.sweep(dynsys.gamma_grid(2.0, 4.0, 20000), n_impacts=50, transient=5000, "
            f"workers=1, chunk_size=64, store={str(store)!r})")
    p = subprocess.Popen([sys.executable, "-c", code], env=ENV)
    try:
        assert _wait_for(store / LOCK_NAME, p), p.poll()
        with pytest.raises(FolderBusy, match="store=.*another dynsys run"):
            dynsys.sweep(dynsys.gamma_grid(2.0, 4.0, 20000), n_impacts=50, transient=5000, workers=1, chunk_size=64,
                         store=store, resume=True)
        assert p.poll() is None  # the holder was still running: the refusal was the lock's
    finally:
        _stop(p)


def test_two_processes_on_one_basin_store_one_is_refused(tmp_path):
    """The basin store takes the sweeps' lock: a second image into it is refused before its census
    (it was not: two processes wrote into one store)."""
    from dynsys.config.effects import Effects

    store = tmp_path / "basins"
    code = ("import dynsys; from dynsys.config.effects import Effects; "
            "dynsys.basins(1.6, effects=Effects(restitution=0.5), resolution=(1024, 1024), n_steps=2000, "
            f"chunk_size=64, workers=1, store={str(store)!r})")
    p = subprocess.Popen([sys.executable, "-c", code], env=ENV)
    try:
        assert _wait_for(store / LOCK_NAME, p), p.poll()
        t0 = time.monotonic()
        with pytest.raises(FolderBusy, match="store=.*another dynsys run.*basin image"):
            dynsys.basins(1.6, effects=Effects(restitution=0.5), resolution=(1024, 1024), n_steps=2000, chunk_size=64,
                          workers=1, store=store, resume=True)
        assert time.monotonic() - t0 < 5.0  # refused before its census, not after
        assert p.poll() is None
    finally:
        _stop(p)
    # this process's own second call on a store it is filling is refused too
    from dynsys.explore.basins import BasinStore
    from dynsys.explore.store import store_lock

    with store_lock(BasinStore(tmp_path / "b2"), what="test"):
        with pytest.raises(FolderBusy):
            dynsys.basins(1.6, resolution=8, store=tmp_path / "b2", workers=1)


def test_a_basin_image_stopped_during_its_census_resumes(tmp_path):
    """A budget that ends during the census left the store with the partial census's table, and the
    resume failed ("stored sweep differs in meta (table_sha256)"): now nothing is stored then, and the
    resume gives the image of an uninterrupted run."""
    from dynsys.config.effects import Effects

    e = Effects(restitution=0.5)
    cut = dynsys.basins(1.6, effects=e, resolution=16, store=tmp_path / "s", max_seconds=1e-3, workers=1)
    assert cut.status == Status.TIME_LIMIT and cut.census.status == Status.TIME_LIMIT
    back = dynsys.basins(1.6, effects=e, resolution=16, store=tmp_path / "s", resume=True, workers=1)
    ref = dynsys.basins(1.6, effects=e, resolution=16, workers=1)
    assert back.status == Status.COMPLETED and np.array_equal(back.labels, ref.labels)
    assert [a.signature for a in back.attractors] == [a.signature for a in ref.attractors]


def test_the_chart_refuses_a_boundary_too_large_at_once(tmp_path):
    """``chart --boundary-points 1000000000`` grew ~160 MB/s past 7 GB; now one line, at once."""
    code, out, err, wall, rss = run_measured(["chart", "--boundary-points", 1000000000], tmp_path)
    assert code == 2, err
    one_line(err, "chart", "--boundary-points=1000000000: needs about")
    # < 10 s of the child's own CPU (the probe's answer), and a wall bound that holds at load 8
    assert wall.cpu < LIMIT_S and wall < 6 * LIMIT_S and rss < LIMIT_BYTES, (wall, wall.cpu, rss)
    from dynsys.explore.chart import chart

    with pytest.raises(ParameterError) as e:  # and by the time it would need at least, within a budget
        chart(boundary_points=200000, max_seconds=8)
    assert e.value.argument == "boundary_points" and "at least" in e.value.reason


def test_lyapunov_steps_beyond_memory_are_refused_by_the_estimate():
    """``lyapunov_exponents(4.0, n_steps=10**15)`` raised numpy's _ArrayMemoryError."""
    t0 = time.monotonic()
    with pytest.raises(ParameterError) as e:
        dynsys.lyapunov_exponents(4.0, n_steps=10**15)
    assert e.value.argument == "n_steps" and "memory" in e.value.reason
    assert time.monotonic() - t0 < LIMIT_S


def test_a_census_of_starts_that_never_settle_ends_at_its_budget():
    """A block of starts runs in compiled code that cannot poll the clock; with a huge step bound a
    chaotic start ran far past the budget (``attractors --steps 1e15 --max-seconds 5``: 11 s).  The
    core's stop flag ends it: TIME_LIMIT within the budget plus a margin relative to it."""
    from dynsys.step.compiled import compile_entries

    compile_entries()  # the compiled step loaded (its load is not the census's overrun)
    budget = 2.0
    t0 = time.monotonic()
    c = dynsys.attractors(1.6, effects=dynsys.Effects(restitution=0.5), starts=16, n_steps=10**12, max_seconds=budget)
    wall = time.monotonic() - t0
    assert c.status == Status.TIME_LIMIT and c.steps_computed > 0  # it ran, and was stopped
    assert wall < budget * 2.5, wall  # ~budget + the classification of what finished


def test_a_stopped_pool_leaves_no_manager_thread_for_the_exit_to_race():
    """``chart --workers 1`` once printed "Exception ignored ... OSError: [Errno 9] Bad file
    descriptor" at exit: the interpreter's exit hook wrote to the wake-up pipe of a stopped pool
    while its manager thread was closing it.  Stopping a pool now waits for that thread (slowed down
    here so that the race window is wide)."""
    import concurrent.futures as cf
    import concurrent.futures.process as cfp

    from dynsys._interrupt import worker_init
    from dynsys.explore.sweeps import _stop_pool

    slow = cfp._ExecutorManagerThread.join_executor_internals

    def slowed(self):
        time.sleep(0.5)
        return slow(self)

    cfp._ExecutorManagerThread.join_executor_internals = slowed
    try:
        pool = cf.ProcessPoolExecutor(max_workers=1, initializer=worker_init)
        futs = [pool.submit(time.sleep, 30) for _ in range(3)]
        time.sleep(0.5)
        manager = pool._executor_manager_thread
        assert manager is not None and manager.is_alive()
        _stop_pool(pool)
        assert not manager.is_alive()
        assert all(f.done() for f in futs)
    finally:
        cfp._ExecutorManagerThread.join_executor_internals = slow


def test_stopping_a_pool_with_half_a_result_in_its_pipe_ends_its_manager_thread():
    """fuzz api #709 (seed 27182): a worker stopped while it wrote its result left part of a message in
    the result pipe; the manager thread waited in recv() for the rest, and the interpreter's exit joined
    it for ever (4 of 188 runs at load 3). Here the half message is written by hand: a length header for
    1000 bytes and 3 of them. _stop_pool must end the manager thread (it closes this process's write end,
    and recv() sees EOF); before, the thread stayed blocked and the join below timed out."""
    import concurrent.futures as cf
    import os
    import struct

    from dynsys._interrupt import worker_init
    from dynsys.explore.sweeps import _stop_pool

    pool = cf.ProcessPoolExecutor(max_workers=1, initializer=worker_init)
    futs = [pool.submit(time.sleep, 30) for _ in range(2)]
    time.sleep(0.5)
    manager = pool._executor_manager_thread
    assert manager is not None and manager.is_alive()
    # the write end this process holds (a multiprocessing Connection): a header and 3 of its 1000 bytes
    os.write(pool._result_queue._writer.fileno(), struct.pack("!i", 1000) + b"abc")
    time.sleep(0.3)  # the manager wakes on the readable pipe and blocks in recv()
    _stop_pool(pool)
    manager.join(10.0)  # generous under load; the fix ends it at once
    assert not manager.is_alive()
    assert all(f.done() for f in futs)


# -----------------------------------------------------------------------------
# a full disk, a folder made read-only mid-run
# -----------------------------------------------------------------------------

SMALL_SCENE = """
[gamma]
value = 4.2
[outputs.cascade]
bands = [1]
[outputs.impacts]
impacts = 4000
"""


def _mount_tmpfs(path, size):
    path.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True)
    return r.returncode == 0


@pytest.mark.skipif(not sys.platform.startswith("linux") or os.geteuid() != 0, reason="needs root to mount a tmpfs")
def test_full_disk_one_line_names_the_folder_lists_finished_outputs(tmp_path):
    disk = tmp_path / "disk"
    if not _mount_tmpfs(disk, "120k"):
        pytest.skip("cannot mount a tmpfs here")
    try:
        (tmp_path / "s.toml").write_text(SMALL_SCENE)
        code, out, err, wall, _ = run_measured(["scene", "s.toml", "--out", disk / "out", "--workers", 1], tmp_path)
        assert code == 1, (code, err)
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert len(lines) == 1 and "Traceback" not in err, err
        assert f"cannot write into {disk / 'out'}: No space left on device" in lines[0]
        assert "did not fit: impacts.json" in lines[0] and "cascade.md, cascade.png" in lines[0]
        names = sorted(p.name for p in (disk / "out").iterdir())
        assert names == ["cascade.md", "cascade.png"], names  # nothing half-written, no temporary, the lock released
        png = (disk / "out" / "cascade.png").read_bytes()
        assert png.startswith(b"\x89PNG") and png.endswith(b"IEND\xaeB`\x82")
    finally:
        subprocess.run(["umount", str(disk)], check=False)


def test_folder_made_read_only_mid_run_is_one_error_with_the_finished_outputs(tmp_path, monkeypatch):
    import errno

    import dynsys._io as io_mod
    from dynsys.explore import scenes

    real = os.replace
    calls = []

    def replace(src, dst, *a, **k):  # the folder turns read-only after the first output is in place
        if str(dst).startswith(str(tmp_path / "out")) and calls:
            raise OSError(errno.EROFS, "Read-only file system", src)
        calls.append(dst)
        return real(src, dst, *a, **k)

    monkeypatch.setattr(io_mod.os, "replace", replace)
    with pytest.raises(OutputError) as e:
        scenes.run_scene(scenes.parse_scene(SMALL_SCENE), str(tmp_path / "out"), workers=1, progress=False)
    monkeypatch.setattr(io_mod.os, "replace", real)
    exc = e.value
    assert exc.errno == errno.EROFS and exc.folder == str(tmp_path / "out")
    assert [os.path.basename(p) for p in exc.written] == [os.path.basename(calls[0])]
    assert "did not fit" in str(exc) and os.path.basename(exc.file) in str(exc)
    left = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert left == [os.path.basename(calls[0])], left  # no temporary, no lock


# -----------------------------------------------------------------------------
# one status everywhere
# -----------------------------------------------------------------------------

STATUS_WORDS = {s.value for s in Status} | {"ok", "time_limit", "not_converged", "newton_failed", "run_failed"}


def _status_strings(path: pathlib.Path, root: pathlib.Path = ROOT) -> list[str]:
    """Where a status is written as a string, not as a :class:`Status` member: comparisons with,
    assignments of, ``status=`` keywords and ``"status"`` dict values of Status words."""
    tree = ast.parse(path.read_text(encoding="utf-8"))

    def word(n):
        if isinstance(n, (ast.Tuple, ast.List, ast.Set)):
            return any(word(e) for e in n.elts)
        return isinstance(n, ast.Constant) and isinstance(n.value, str) and n.value in STATUS_WORDS

    def target(n):
        if isinstance(n, ast.Name):
            return n.id == "status" or n.id.endswith("_status")
        if isinstance(n, ast.Attribute):
            return n.attr == "status"
        if isinstance(n, ast.Subscript):
            return isinstance(n.slice, ast.Constant) and n.slice.value == "status"
        if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute) and n.func.attr == "get":
            return bool(n.args) and isinstance(n.args[0], ast.Constant) and n.args[0].value == "status"
        return False

    out = []
    for node in ast.walk(tree):
        bad = False
        if isinstance(node, ast.Compare):
            sides = [node.left, *node.comparators]
            bad = any(word(x) for x in sides) and any(target(x) for x in sides)
        elif isinstance(node, ast.Dict):
            bad = any(isinstance(k, ast.Constant) and k.value == "status" and word(v)
                      for k, v in zip(node.keys, node.values))
        elif isinstance(node, ast.keyword):
            bad = node.arg == "status" and word(node.value)
        elif isinstance(node, ast.Assign):
            bad = word(node.value) and any(target(t) for t in node.targets)
        elif isinstance(node, ast.Call) and target(node) and len(node.args) == 2:
            bad = word(node.args[1])  # .get("status", "completed")
        if bad:
            out.append(f"{path.relative_to(root)}:{node.lineno}: {ast.unparse(node)[:90]}")
    return out


def test_no_status_string_outside_status():
    """The whole package: a status is a Status member, never its string (dynsys/model/records.py
    defines them).  Files of the lead's rewrite (dynsys/orbits, commands/_restitution.py) are
    covered too: they must pass after the merge."""
    found = []
    for path in sorted((ROOT / "dynsys").rglob("*.py")):
        if path == ROOT / "dynsys" / "model" / "records.py":
            continue
        found += _status_strings(path)
    assert not found, "\n".join(found)


def test_the_status_scan_can_fail(tmp_path):
    p = tmp_path / "x.py"
    p.write_text("if t.status != 'ok':\n    pass\nd = {'status': 'failed'}\nr = R(status='time_limit')\n"
                 "s = a.get('status', 'completed')\nok = t.status == Status.COMPLETED\n")
    assert len(_status_strings(p, tmp_path)) == 4


def test_every_result_type_carries_a_status_member(tmp_path):
    from dynsys.explore.scenes import parse_scene, run_scene

    results = [
        dynsys.simulate(4.0, n_impacts=3),
        dynsys.find_orbit(4.0),
        dynsys.energy_report(2.5),
        dynsys.sweep(dynsys.gamma_grid(2.0, 3.0, 4), n_impacts=3, transient=3, workers=1),
        dynsys.cascade(1),
        run_scene(parse_scene("[gamma]\nvalue = 4.0\n[outputs.impacts]\nimpacts = 3\n"), str(tmp_path / "s"),
                  workers=1, progress=False),
    ]
    # this round's results: censuses, basin images, followed attractors, branches, loci, the chart, the layer
    r5 = dynsys.Effects(restitution=0.5)
    census = dynsys.attractors(1.4, effects=r5, starts=6)
    br = dynsys.continue_orbit(next(a.orbit for a in census.attractors if a.signature == "1T:I"), "gamma", (1.2, 1.6))
    from dynsys.explore.chart import chart
    from dynsys.orbits.diagrams import hysteresis_diagram
    from dynsys.orbits.loci import continue_locus

    results += [census, dynsys.basins(1.4, effects=r5, resolution=6, n_steps=50, workers=1), br,
                continue_locus(br, br.of_kind("flip")[0], to=(0.45, 0.55)),
                chart(restitution=(0.4, 0.6), max_period=2, boundary_points=2, workers=1),
                hysteresis_diagram([1.3, 1.4], effects=r5, census_starts=4),
                dynsys.layer.simulate(3.0, n_grains=3, e=0.9, cycles=2, transient_cycles=1)]
    for r in results:
        assert isinstance(r.status, Status), (type(r).__name__, r.status)
        d = r.to_dict() if hasattr(r, "to_dict") else None
        if d is not None and "status" in d:
            assert d["status"] in {s.value for s in Status}, (type(r).__name__, d["status"])


@pytest.mark.parametrize("args", [
    ["simulate", "--gamma", 4, "--impacts", 3, "--json"],
    ["orbit", "--gamma", 4, "--json"],
    ["energy", "--gamma", 2.5, "--json"],
    ["cascade", "--band", 1, "--json"],
    ["scene", "s.toml", "--out", "out", "--json"],
    ["attractors", "--gamma", 1.4, "--restitution", 0.5, "--starts", 6, "--json"],
    ["continue", "--gamma", 1.4, "--restitution", 0.5, "--gamma-range", 1.3, 1.5, "--starts", 6, "--json"],
    ["chart", "--restitution-range", 0.4, 0.6, "--max-period", 2, "--boundary-points", 2, "--workers", 1, "--json"],
    ["layer", "--gamma", 3, "--grains", 3, "--e", 0.9, "--cycles", 2, "--transient-cycles", 1, "--json"],
])
def test_every_commands_json_status_is_a_status_and_sets_the_exit_code(tmp_path, args):
    (tmp_path / "s.toml").write_text("[gamma]\nvalue = 4.0\n[outputs.impacts]\nimpacts = 3\n")
    code, out, err, _, _ = run_measured(args, tmp_path, timeout=120)
    doc = json.loads(out)
    assert doc["status"] in {s.value for s in Status}, doc["status"]
    assert code == Status(doc["status"]).exit_code, (code, doc["status"], err)


def test_scene_report_repr_is_compact_and_plan_engines_are_truthful(tmp_path):
    from dynsys.commands.scene import format_plan
    from dynsys.explore.scenes import build_plan, parse_scene, run_scene

    text = "[gamma]\nvalue = 4.0\n[outputs.impacts]\nimpacts = 3\n[outputs.energy]\n"
    plan = build_plan(parse_scene(text))
    lines = format_plan(plan).splitlines()
    impacts = next(ln for ln in lines if ln.strip().startswith("impacts "))
    energy = next(ln for ln in lines if ln.strip().startswith("energy "))
    assert "engine='heyoka'" in impacts
    assert "energy_model='dissipated'" in energy  # the default, said (not '')
    rep = run_scene(parse_scene(text), str(tmp_path / "o"), workers=1, progress=False)
    doc = json.loads((tmp_path / "o" / "impacts.json").read_text())
    assert doc["runs"][0]["engine"] == "heyoka" == rep.results[next(n for n in rep.results if n[0] == "impacts")][0].engine
    assert len(repr(rep)) < 300


def test_cascade_status_in_the_report_is_not_a_problem(tmp_path):
    from dynsys.explore.scenes import parse_scene, run_scene

    rep = run_scene(parse_scene("[gamma]\nvalue = 4.0\n[outputs.cascade]\nbands = [1]\n"), str(tmp_path),
                    workers=1, progress=False)
    html = (tmp_path / "report.html").read_text()
    assert rep.status == Status.COMPLETED
    assert "All bands complete." in html and "band 1: completed" not in html


def test_kernel_survives_xarray_netcdf_and_zarr_round_trips(tmp_path):
    pytest.importorskip("xarray")
    from dynsys.explore.labelled import load, sweep_from_xarray
    from dynsys.explore.zarr_store import ZarrStore

    sw = dynsys.sweep(dynsys.gamma_grid(2.0, 3.0, 6), n_impacts=4, transient=4, workers=1)
    assert sw.kernel
    sw.to_xarray().to_netcdf(tmp_path / "a.nc")
    assert sweep_from_xarray(load(tmp_path / "a.nc")).kernel == sw.kernel
    sw.save(tmp_path / "b.npz")
    assert sweep_from_xarray(load(tmp_path / "b.npz")).kernel == sw.kernel
    dynsys.sweep(dynsys.gamma_grid(2.0, 3.0, 6), n_impacts=4, transient=4, workers=1,
                 store=ZarrStore(tmp_path / "c.zarr"))
    assert sweep_from_xarray(load(tmp_path / "c.zarr")).kernel == sw.kernel


# -----------------------------------------------------------------------------
# the small trip-ups
# -----------------------------------------------------------------------------

def test_small_trip_ups(tmp_path):
    code, out, err, _, _ = run_measured(["cascade", "--help"], tmp_path)
    # --band's help says what it means for each model and its default (r = 0: the band; r > 0: cycles per impact)
    helptext = " ".join(out.split())
    assert "band number" in helptext and "with --restitution: cycles per impact" in helptext and "(default 1)" in helptext
    # --workers 0 means all cores, as workers = 0 in a scene
    (tmp_path / "s.toml").write_text("[gamma]\nvalue = 4.0\n[outputs.impacts]\nimpacts = 3\n")
    code, out, err, _, _ = run_measured(["scene", "s.toml", "--out", "o", "--workers", 0], tmp_path)
    assert code == 0, err
    # "wrote N files" counts what it lists (two outputs... here one, and the report)
    listed = [ln for ln in out.splitlines() if ln.startswith("  /") or ln.startswith("  o/")]
    assert f"wrote {len(listed)} file" in out, out
    # only commands with workers say they stopped them
    p = subprocess.Popen([sys.executable, "-m", "dynsys", "simulate", "--gamma", "4", "--impacts", "3000000"],
                         env={**ENV, "DYNSYS_MAX_MEMORY": "1e12"}, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True)
    time.sleep(2.5)
    p.send_signal(signal.SIGINT)
    err = p.communicate(timeout=30)[1]
    assert p.returncode == 130 and "interrupted (SIGINT)" in err and "workers stopped" not in err, err


def test_a_chunk_written_after_the_deadline_is_in_the_result(tmp_path, monkeypatch):
    # a worker can finish writing its chunk after the deadline stopped the collection (a CI run
    # saw 36 chunk files and 35 chunks in the result): the result reads back what the store holds
    from dynsys._budget import OutOfTime
    import dynsys.explore.sweeps as S

    def late(fn, args, **kw):
        fn(*args[0])  # the first chunk's task runs and writes its file; its result is never collected
        raise OutOfTime(kw["max_seconds"])

    monkeypatch.setattr(S, "map_tasks", late)
    g = dynsys.gamma_grid(2.0, 3.0, 128)
    part = dynsys.sweep(g, n_impacts=5, transient=5, chunk_size=64, workers=1, store=tmp_path / "st",
                        max_seconds=100.0)
    assert part.status == Status.TIME_LIMIT and "1 of 2 chunks kept" in part.message
    assert part.ok[:64].all() and not part.ok[64:].any()
    monkeypatch.undo()
    ref = dynsys.sweep(g[:64], n_impacts=5, transient=5)
    assert np.array_equal(part.phase[:64], ref.phase) and np.array_equal(part.cycle[:64], ref.cycle)


def test_a_spent_budget_starts_no_pool(monkeypatch):
    # `dynsys chart --max-seconds 5` ended 1.4 s late at load 8: its cascade spent the budget, and
    # each of its two task lists still started a process pool and stopped it (~0.2 s each)
    import concurrent.futures as cf

    import dynsys.explore.sweeps as S
    from dynsys._budget import Budget, OutOfTime

    def no_pool(*a, **k):
        raise AssertionError("a pool was started with the budget spent")

    monkeypatch.setattr(cf, "ProcessPoolExecutor", no_pool)
    spent = Budget(1.0, started=time.monotonic() - 2.0)
    for workers in (1, 2):
        with pytest.raises(OutOfTime) as e:
            S.map_tasks(abs, [(-1,), (-2,)], workers=workers, max_seconds=spent, desc="x")
        assert e.value.done == () and e.value.results == [None, None] and "x: 0 of 2" in e.value.notes[0]
    assert S.map_tasks(abs, [(-1,), (-2,)], workers=1) == [1, 2]  # no budget: runs here, no pool


def test_a_census_whose_budget_is_spent_before_it_starts_loads_no_compiled_code():
    # `dynsys attractors --max-seconds 1` took 3.4 s at load 7: the start-up spent the budget, and
    # the census still imported numba (0.8 s) and looked for its kernels before noticing
    code = ("import sys, time, numpy as np\n"
            "from dynsys.orbits.settle import run_starts\n"
            "from dynsys.step.kernel import NOT_RUN\n"
            "rec, k = run_starts(1.6, 0.5, np.zeros(5), np.zeros(5), np.ones(5), n_steps=100,"
            " deadline=time.monotonic() - 1.0)\n"
            "assert k == 0 and rec.computed == 0 and (rec.code == NOT_RUN).all(), (k, rec.code)\n"
            "assert 'numba' not in sys.modules\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.returncode == 0, out.stderr


@pytest.mark.parametrize("worker", [True, False])
def test_a_worker_starts_no_compile_child_of_its_own(tmp_path, worker):
    # a scene's pool worker, stopped at the deadline, left its compile child running after dynsys
    # had exited (fuzz cli #2 of seed 2512: an orphan; the container's init reaped it 1.8 s later):
    # a worker builds in-process, and only a process that is not a worker compiles ahead
    code = ("import sys\n"
            "from dynsys._budget import Budget\n"
            + ("from dynsys._interrupt import worker_init; worker_init()\n" if worker else "")
            + "from dynsys.step import compiled as c\n"
            "assert not c.ready('analysis')\n"
            "here = c.prepare('analysis', wait=False, budget=Budget(30.0))\n"
            "child = [st for st in c._AHEAD.values() if st.get('proc') is not None]\n"
            "c.stop_compiles()\n"
            "print(here, len(child))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_CACHE_DIR": str(tmp_path / "numba")})
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == (["True", "0"] if worker else ["False", "1"]), out.stdout
