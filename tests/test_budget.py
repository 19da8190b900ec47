"""dynsys._budget: the wall-clock deadline every long computation polls (issue 21)."""

from __future__ import annotations

import math
import pickle
import time

import pytest

from dynsys._budget import UNLIMITED, Budget, as_budget
from dynsys._validate import ParameterError


def test_expires_after_its_seconds_and_not_before():
    b = Budget(0.2)
    assert b.limited and not b.expired()
    assert 0.0 < b.remaining() <= 0.2
    time.sleep(0.25)
    assert b.expired() and b.remaining() == 0.0
    assert b.elapsed() >= 0.25


def test_started_in_the_past_counts():
    b = Budget(1.0, started=time.monotonic() - 2.0)  # the command line's start instant
    assert b.expired()


@pytest.mark.parametrize("bad", [0, -1.0, math.nan, "2", True, None.__class__])
def test_bad_values_name_the_argument(bad):
    with pytest.raises(ParameterError) as e:
        Budget(bad, argument="--max-seconds")
    assert e.value.argument == "--max-seconds"


def test_none_and_inf_are_no_limit():
    assert as_budget(None) is UNLIMITED and not UNLIMITED.limited and not UNLIMITED.expired()
    inf = as_budget(math.inf)
    assert not inf.limited and inf.remaining() == math.inf
    b = Budget(5)
    assert as_budget(b) is b  # a shared deadline is passed on as it is


def test_pickle_carries_the_remaining_seconds():
    b = Budget(0.5, argument="--max-seconds")
    time.sleep(0.2)
    c = pickle.loads(pickle.dumps(b))
    assert c.argument == "--max-seconds" and c.max_seconds == 0.5
    assert c.remaining() <= b.remaining() + 0.01  # not a fresh 0.5 s
    assert c.remaining() < 0.35
    time.sleep(c.remaining() + 0.01)
    assert c.expired()
    assert not pickle.loads(pickle.dumps(UNLIMITED)).limited


def test_a_pickled_budget_counts_the_time_before_it_is_unpickled():
    # a pool's task waits in its queue between pickling and unpickling: that wait is spent too
    # (with the seconds alone, the deadline restarted when a worker took the task up)
    b = Budget(0.5)
    data = pickle.dumps(b)
    time.sleep(0.3)  # queued
    c = pickle.loads(data)
    left_b = b.remaining()
    left_c = c.remaining()  # read second: a stall between the two reads cannot fail the comparison
    assert left_c <= left_b + 0.01, (left_c, left_b)
    time.sleep(c.remaining() + 0.01)
    assert c.expired() and b.expired()


def test_within_takes_the_earlier_deadline():
    outer = Budget(100.0, argument="--max-seconds")
    inner = outer.within(0.05, argument="max_seconds")
    assert inner.argument == "max_seconds" and inner.deadline < outer.deadline
    assert outer.within(1000.0) is outer


def test_loop_ends_by_iterations_or_by_time():
    lp = UNLIMITED.loop(5)
    assert list(lp) == [0, 1, 2, 3, 4] and lp.exhausted and lp.count == 5
    b = Budget(0.1)
    lp = b.loop(10**9)
    for _ in lp:
        time.sleep(0.01)
    assert lp.expired and 5 <= lp.count < 20
    lp = Budget(10.0).loop(10)
    for i in lp:
        break
    assert lp.ended_by == ""  # left by the body


def test_message_names_the_argument_and_what_was_kept():
    b = Budget(2, argument="--max-seconds")
    m = b.message("14 of 94 chunks kept")
    assert m == "wall-clock budget reached: --max-seconds=2 s; 14 of 94 chunks kept"


# -----------------------------------------------------------------------------
# the first compile is inside the budget (issue 25 point 5): an empty numba cache
# -----------------------------------------------------------------------------

import json  # noqa: E402
import os  # noqa: E402
import pathlib  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _cold_env(cache) -> dict:
    """An environment with an empty numba cache of its own (and its own stamps)."""
    return {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg", "NUMBA_CACHE_DIR": str(cache),
            "DYNSYS_JIT": "auto", "DYNSYS_PROGRESS": "never"}


def _compile_children(cache) -> list[int]:
    """Live compile-ahead children (dynsys.step.compiled._child_main) working on ``cache``."""
    out = []
    for d in pathlib.Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes()
            if b"_child_main" not in cmd:
                continue
            env = (d / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if f"NUMBA_CACHE_DIR={cache}".encode() in env:
            out.append(int(d.name))
    return out


def _cache_files(cache) -> list[str]:
    """Files in the numba cache folder other than the compile lock (which holds nothing)."""
    return sorted(str(p.relative_to(cache)) for p in pathlib.Path(cache).rglob("*")
                  if p.is_file() and not p.name.endswith(".lock"))


def _startup_s(env) -> float:
    """Wall time of ``dynsys --version`` now: the start-up and imports at this load."""
    best = math.inf
    for _ in range(2):
        t0 = time.monotonic()
        subprocess.run([sys.executable, "-m", "dynsys", "--version"], env=env, capture_output=True, timeout=120)
        best = min(best, time.monotonic() - t0)
    return best


def _gone(cache, within: float = 2.0) -> list[int]:
    """The compile children still alive after ``within`` s (they exit within 0.1 s of their parent)."""
    t_end = time.monotonic() + within
    while _compile_children(cache) and time.monotonic() < t_end:
        time.sleep(0.05)
    return _compile_children(cache)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_cold_cache_census_ends_in_its_budget_with_exit_3_and_leaves_nothing(tmp_path):
    """``dynsys attractors --max-seconds 3`` with an empty numba cache took 15.8-24 s (the compile was
    outside the budget); now it ends at the budget with exit 3 and a status, the starts run meanwhile
    in the Python form are kept, and neither the compile child nor a cache file is left."""
    cache = tmp_path / "numba"
    env = _cold_env(cache)
    # the budget counts from the process's start; on a loaded machine what the load adds to the
    # start-up and to the report after the deadline scales like a start-up, so the margin does too
    before = _startup_s(env)
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-m", "dynsys", "attractors", "--gamma", "1.6", "--restitution", "0.5",
                        "--max-seconds", "3", "--json"], env=env, capture_output=True, text=True, timeout=120)
    wall = time.monotonic() - t0
    # the load is read on both sides of the run (it changes while the run goes): the larger start-up
    allowed = 4.0 + 1.5 * max(0.0, max(before, _startup_s(env)) - 0.8)
    assert p.returncode == 3, p.stderr
    doc = json.loads(p.stdout)
    assert doc["status"] == "time-limit" and "--max-seconds = 3 s ended the census" in doc["message"], doc["message"]
    assert wall <= allowed, (wall, allowed)
    assert _gone(cache) == []
    assert _cache_files(cache) == []  # the child writes nothing until all is compiled


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_cold_cache_is_compiled_ahead_while_the_census_runs_and_gives_the_same_census(tmp_path):
    """With time enough, the child's compile lands in the cache while the census runs the Python form;
    the census then switches to the compiled form (same source, same bits: the same census as a warm
    process), the stamp is written, and the next process loads the cache instead of compiling."""
    import dynsys
    from dynsys.config.effects import Effects

    cache = tmp_path / "numba"
    env = _cold_env(cache)
    code = ("import json, dynsys\nfrom dynsys.config.effects import Effects\nfrom dynsys.step import compiled\n"
            "c = dynsys.attractors(1.6, effects=Effects(restitution=0.5), starts=48, max_seconds=600)\n"
            "print(json.dumps({'status': str(c.status), 'labels': c.labels.tolist(), "
            "'sigs': [a.signature for a in c.attractors], 'compiled': compiled._KERNEL.get('entries') is not None, "
            "'python_steps': compiled._PY_WORK[0], 'ready': compiled.ready('analysis')}))")
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    got = json.loads(p.stdout)
    assert got["ready"] and got["compiled"] and got["python_steps"] > 0, got  # both forms ran
    warm = dynsys.attractors(1.6, effects=Effects(restitution=0.5), starts=48)
    assert got["status"] == str(warm.status) and got["sigs"] == [a.signature for a in warm.attractors]
    assert got["labels"] == warm.labels.tolist()
    assert _gone(cache) == []
    assert [f for f in _cache_files(cache) if ".tmp." in f] == []
    stamps = list((cache / "dynsys-jit").glob("analysis-*.json"))
    assert len(stamps) == 1
    indexes = json.loads(stamps[0].read_text())["indexes"]
    assert len(indexes) >= 7 and all(os.path.exists(i) for i in indexes)
    # the next process: warm, loads in about a second (not a compile of 15-20 s)
    load = ("import json, time\nfrom dynsys.step import compiled\nt = time.perf_counter()\n"
            "ready = compiled.ready('analysis')\nc = compiled.compile_entries()\n"
            "print(json.dumps({'ready': ready, 'ahead_s': c['ahead_s'], 'compiled': compiled.kernels(10**9).compiled}))")
    q = subprocess.run([sys.executable, "-c", load], env=env, capture_output=True, text=True, timeout=300)
    assert q.returncode == 0, q.stderr
    info = json.loads(q.stdout)
    assert info["ready"] and info["compiled"] and info["ahead_s"] < 0.5, info
    assert _compile_children(cache) == []
    # a stamp whose cache files are gone is cold again
    os.remove(indexes[0])
    r = subprocess.run([sys.executable, "-c", "from dynsys.step import compiled; print(compiled.ready('analysis'))"],
                       env=env, capture_output=True, text=True, timeout=300)
    assert r.stdout.strip() == "False", r.stderr


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_an_interrupt_during_the_first_compile_leaves_no_process_and_no_cache_file(tmp_path):
    cache = tmp_path / "numba"
    env = _cold_env(cache)
    p = subprocess.Popen([sys.executable, "-m", "dynsys", "attractors", "--gamma", "1.6", "--restitution", "0.5",
                          "--max-seconds", "600"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # the signal arrives while the work runs: the compile child is alive (it compiles for ~15-20 s)
        t_end = time.monotonic() + 60
        while not _compile_children(cache) and time.monotonic() < t_end and p.poll() is None:
            time.sleep(0.05)
        assert _compile_children(cache), "the compile child never started"
        time.sleep(0.5)
        assert p.poll() is None
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err, err
    assert _gone(cache) == []
    assert _cache_files(cache) == []


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_cold_cache_chart_ends_in_its_budget(tmp_path):
    """``dynsys chart --max-seconds 5`` with an empty cache: <= 6 s on an idle machine (the margin
    grows with the load as a start-up does)."""
    cache = tmp_path / "numba"
    env = _cold_env(cache)
    before = _startup_s(env)
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-m", "dynsys", "chart", "--max-seconds", "5", "--json"], env=env,
                       capture_output=True, text=True, timeout=120)
    wall = time.monotonic() - t0
    # the load is read on both sides of the run (it changes while the run goes): the larger start-up
    allowed = 6.0 + 1.5 * max(0.0, max(before, _startup_s(env)) - 0.8)
    assert p.returncode == 3, p.stderr
    assert json.loads(p.stdout)["status"] == "time-limit"
    assert wall <= allowed, (wall, allowed)
    assert _gone(cache) == []
    # the chart's pool workers build in-process (a worker starts no compile child: 9d0067e), and numba
    # writes each function's cache as it is compiled, through a temporary name and a rename: a worker
    # stopped at the deadline may leave whole files, never a temporary one nor a stamp without them
    files = _cache_files(cache)
    assert [f for f in files if ".tmp." in f] == [], files
    for stamp in (cache / "dynsys-jit").glob("*.json"):
        assert all(os.path.exists(i) for i in json.loads(stamp.read_text())["indexes"]), stamp
