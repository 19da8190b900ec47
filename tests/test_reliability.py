"""Reliability (issue 13): bounded inputs, clean interrupts, atomic outputs, folder locks, resume.

Subprocess tests run the real command line (``dynsys.cli.main``) with this tree first on
the path.  Time bounds are generous for a loaded 2-core machine but still meaningful: an
interrupt must end the run within :data:`EXIT_WITHIN_S` of the signal (the issue's 5 s,
plus the interpreter's shutdown under load), where the bug it guards against took 20+ s
or never ended.
"""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import psutil
import pytest

from dynsys._interrupt import Interrupted
from dynsys._io import LOCK_NAME, FolderBusy, FolderLock, atomic_open, atomic_path, check_writable_folder
from dynsys._limits import check_engine_gamma, max_gamma, max_gamma_rounding
from dynsys._validate import ParameterError
from dynsys.explore import sweeps as sw
from dynsys.explore.scenes import parse_scene

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXIT_WITHIN_S = 5.0
ENV = {**os.environ, "PYTHONPATH": ROOT, "MPLBACKEND": "Agg"}
DYNSYS = [sys.executable, "-c", "import sys; from dynsys.cli import main; sys.exit(main())"]


def cli(*args, timeout=120, **kw):
    return subprocess.run([*DYNSYS, *args], capture_output=True, text=True,
                          env=ENV, timeout=timeout, **kw)


def one_line_error(p, needle):
    err = p.stderr.strip()
    assert p.returncode == 2, (p.returncode, err[-2000:])
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    assert needle in err, err


# -----------------------------------------------------------------------------
# atomic files, folder lock, writable folder
# -----------------------------------------------------------------------------


def test_atomic_write_interrupted_keeps_the_previous_file(tmp_path):
    f = tmp_path / "impacts.json"
    f.write_text('{"old": 1}')
    with pytest.raises(KeyboardInterrupt):
        with atomic_open(f) as fh:
            fh.write('{"new": ')
            raise KeyboardInterrupt
    assert f.read_text() == '{"old": 1}'
    assert os.listdir(tmp_path) == ["impacts.json"]  # no temporary left
    z = tmp_path / "a.npz"
    with atomic_path(z) as tmp:
        np.savez(tmp, a=np.arange(3))  # the temporary keeps the suffix: savez adds no second .npz
    assert np.load(z)["a"].tolist() == [0, 1, 2]


def test_truncated_sweep_file_is_a_one_line_error(tmp_path):
    res = sw.sweep([2.0, 3.0], n_impacts=5, transient=0, workers=1, progress=False)
    p = res.save(tmp_path / "s.npz")
    data = open(p, "rb").read()
    open(p, "wb").write(data[: len(data) // 2])
    with pytest.raises(ParameterError, match="^path="):
        sw.load_sweep(p)


def test_folder_lock_refuses_a_second_run_and_takes_over_a_stale_lock(tmp_path):
    with FolderLock("--out", tmp_path, what="first"):
        with pytest.raises(FolderBusy, match="another dynsys run .*first"):
            FolderLock("--out", tmp_path, what="second").acquire()
    assert not (tmp_path / LOCK_NAME).exists()
    # a lock left by a process that no longer exists is stale
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / LOCK_NAME).write_text(json.dumps({"pid": dead.pid, "host": os.uname().nodename}))
    with FolderLock("--out", tmp_path) as lock:
        assert lock.stale["pid"] == dead.pid


@pytest.mark.parametrize("where", ["afile/sub", "/proc/dynsys-out"])
def test_unwritable_output_folder_is_refused_before_computing(tmp_path, where):
    (tmp_path / "afile").write_text("x")
    path = where if where.startswith("/") else str(tmp_path / where)
    with pytest.raises(ParameterError, match="--out"):
        check_writable_folder("--out", path)
    scene = tmp_path / "s.toml"
    scene.write_text('[gamma]\nvalue = 3.0\n[outputs.impacts]\n')
    t0 = time.perf_counter()
    p = cli("scene", str(scene), "--out", path)
    one_line_error(p, "--out=")
    assert time.perf_counter() - t0 < 60


# -----------------------------------------------------------------------------
# scene validation: suffixes and collisions before any computation
# -----------------------------------------------------------------------------


@pytest.mark.parametrize("toml, needle", [
    ('[outputs.bifurcation]\nfile = "fig.txt"\n', "unsupported suffix '.txt'"),
    ('[outputs.classification]\nfile = "x.md"\n[outputs.cascade]\nfile = "x.md"\n', "which outputs.classification writes too"),
    ('[outputs.cascade]\nfile = "f.md"\n[outputs.family_graph]\nfile = "f.png"\n', "'f.png'"),
    ('[outputs.stability]\nfile = "report.html"\n', "unsupported suffix"),
    ('[outputs.stability]\nfile = ".dynsys.lock.png"\n', "reserved name"),
])
def test_scene_output_names_checked_at_validation(toml, needle):
    with pytest.raises(ParameterError) as exc:
        parse_scene('[gamma]\nmin = 2.0\nmax = 3.0\n' + toml)
    assert needle in str(exc.value)


# -----------------------------------------------------------------------------
# bounds on Γ, memory, grid steps; one-line errors
# -----------------------------------------------------------------------------


def test_engine_gamma_bounds_follow_from_rounding_and_cycles():
    g = max_gamma_rounding()
    # the longest flight 2(Γ+1) still resolves the phase to 1e-3 rad just below the bound, not above
    assert np.spacing(2 * (g + 1)) <= 1e-3 < np.spacing(2 * (2 * g + 1))
    for engine in ("heyoka", "kernel", "closed-form", "lanes"):
        gm = max_gamma(engine)
        check_engine_gamma("gamma", 0.999 * gm, engine)
        with pytest.raises(ParameterError, match="gamma="):
            check_engine_gamma("gamma", 1.001 * gm, engine)


@pytest.mark.parametrize("args, needle", [
    (["orbit", "--gamma", "4", "--start-phase", "1e300"], "--start-phase=1e+300"),
    (["energy", "--gamma", "2.5", "--lam", "1e300"], "--lam=1e+300"),
    (["energy", "--gamma", "2.5", "--frequency", "-1"], "--frequency=-1.0"),
    (["energy", "--gamma", "2.5", "--haff-gamma", "0"], "--haff-gamma=0.0"),
    (["simulate", "--gamma", "1e308"], "--gamma=1e+308"),
    (["simulate", "--gamma", "3", "--impacts", "1000000000000"], "--impacts=1000000000000"),
    (["cascade", "--band", "1", "--grid-step", "1e-300"], "--grid-step=1e-300: too fine"),
    (["cascade", "--band", "1", "--grid-step", "1"], "--grid-step=1.0: too coarse"),
    (["cascade", "--band", "1", "--grid-step", "0.5"], "--grid-step=0.5: too coarse"),
])
def test_bad_inputs_are_one_line_errors(args, needle):
    one_line_error(cli(*args, timeout=60), needle)


def test_api_bad_inputs_name_the_argument():
    from dynsys.orbits.bifurcation import cascade, period_doubling_gamma

    with pytest.raises(ParameterError, match="^n="):
        period_doubling_gamma(10 ** 300)
    with pytest.raises(ParameterError, match="^grid_step=1"):
        cascade(1, grid_step=1.0)
    with pytest.raises(ParameterError, match="^gammas=.*needs about"):
        sw.sweep(np.full(10 ** 6, 2.0), n_impacts=10 ** 6, workers=1)


def test_huge_scene_refused_before_computing(tmp_path):
    scene = tmp_path / "big.toml"
    scene.write_text("[gamma]\nmin = 2.0\nmax = 3.0\nresolution = 1000000000000\n[outputs.bifurcation]\n")
    p = cli("scene", str(scene), "--out", str(tmp_path / "o"))
    one_line_error(p, "needs about")
    assert not (tmp_path / "o").exists()


GAMMAS = [1e3, 1e6, 1e10, 1e308]


def _bounded(cmd, gamma):
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.perf_counter()
    p = cli(cmd, "--gamma", repr(gamma), timeout=120)
    dt = time.perf_counter() - t0
    peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    assert "Traceback" not in p.stderr, p.stderr[-2000:]
    # finished (0, or 1 for "no orbit / run failed", with its message) or refused in one line (2)
    assert p.returncode in (0, 1, 2), p.returncode
    if p.returncode == 2:
        assert len(p.stderr.strip().splitlines()) == 1
    assert dt < 20.0, f"{cmd} at Γ={gamma:g} took {dt:.1f} s"  # 10 s idle; load margin
    assert max(peak_kb, before) < 1_000_000 or peak_kb == before, f"{peak_kb} kB"
    return p


@pytest.mark.parametrize("gamma", [1e10, 1e308])
@pytest.mark.parametrize("cmd", ["simulate", "orbit", "energy"])
def test_huge_gamma_served_or_refused_at_once(cmd, gamma):
    """Above every engine's bound (1e308) refused; 1e10 is refused by heyoka (``simulate``'s
    default, ~Γ/π cycles per flight) and served by the kernel (``orbit``: O(1) landings)."""
    p = _bounded(cmd, gamma)
    if gamma > max_gamma("kernel") or cmd == "simulate":
        assert p.returncode == 2 and "--gamma=" in p.stderr
    elif cmd == "orbit":
        assert p.returncode in (0, 1) and "Γ = 1e+10" in p.stdout, p.stdout[-500:]
    else:  # energy: refused, or answered honestly
        assert p.returncode in (0, 1, 2)


@pytest.mark.slow
@pytest.mark.parametrize("gamma", [1e3, 1e6])
@pytest.mark.parametrize("cmd", ["simulate", "orbit", "energy"])
def test_large_gamma_bounded(cmd, gamma):
    _bounded(cmd, gamma)


# -----------------------------------------------------------------------------
# sweeps: chunk-size independence, stores, resume
# -----------------------------------------------------------------------------

G = np.linspace(1.05, 9.5, 61)


@pytest.mark.parametrize("kernel", ["cfunc", "numpy"])
def test_sweep_bits_do_not_depend_on_chunk_size(kernel):
    ref = sw.sweep(G, n_impacts=20, transient=40, chunk_size=256, workers=1, progress=False, kernel=kernel)
    for cs in (1, 7, 13):
        assert sw.sweep(G, n_impacts=20, transient=40, chunk_size=cs, workers=1, progress=False,
                        kernel=kernel).equal(ref), cs


def test_resume_equals_uninterrupted_bit_for_bit(tmp_path):
    ref = sw.sweep(G, n_impacts=20, transient=40, chunk_size=64, workers=1, progress=False)
    st = tmp_path / "chunks"
    full = sw.sweep(G, n_impacts=20, transient=40, chunk_size=8, workers=2, progress=False, store=st)
    assert full.equal(ref)
    for cid in (0, 3, 7):  # as if interrupted before these chunks were written
        os.remove(st / f"chunk-{cid:06d}.npz")
    with pytest.raises(ParameterError, match="resume"):
        sw.sweep(G, n_impacts=20, transient=40, chunk_size=8, workers=1, progress=False, store=st)
    back = sw.sweep(G, n_impacts=20, transient=40, chunk_size=8, workers=1, progress=False, store=st, resume=True)
    assert back.equal(ref) and "5 of 8 chunks read back" in back.message
    with pytest.raises(ParameterError, match="differs in n_impacts"):
        sw.sweep(G, n_impacts=21, transient=40, chunk_size=8, workers=1, progress=False, store=st, resume=True)


# -----------------------------------------------------------------------------
# interrupts (subprocesses)
# -----------------------------------------------------------------------------


def _scene(tmp_path, resolution=6000):
    p = tmp_path / "sweep.toml"
    p.write_text(textwrap.dedent(f"""
        [gamma]
        min = 1.2
        max = 7.8
        [run]
        impacts = 50
        transient = 1500
        chunk_size = 64
        [outputs.bifurcation]
        resolution = {resolution}
        points = 20
        file = "fig.png"
    """))
    return p


def _wait_for(cond, timeout, what):
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def _descendants(pid):
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def _alive(procs):
    out = []
    for c in procs:
        try:
            if c.is_running() and c.status() != psutil.STATUS_ZOMBIE:
                out.append(c)
        except psutil.NoSuchProcess:
            pass
    return out


def _start_scene(tmp_path, out, *extra, resolution=6000):
    return subprocess.Popen([*DYNSYS, "scene", str(_scene(tmp_path, resolution)), "--out", str(out),
                             "--workers", "2", "--no-progress", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)


def _interrupt(proc, out, signals, gap=0.3):
    chunks = out / ".dynsys-chunks"
    _wait_for(lambda: chunks.exists() and any(f.name.startswith("chunk-") for d in chunks.iterdir()
                                              for f in d.iterdir()), 180, "the first chunk")
    kids = _descendants(proc.pid)
    t0 = time.monotonic()
    for i, s in enumerate(signals):
        if i:
            time.sleep(gap)
        proc.send_signal(s)
    try:
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    dt = time.monotonic() - t0
    time.sleep(0.2)
    return dt, err, kids


def _no_partial_files(folder, temporaries=False):
    """Every file under its final name is complete; no temporary is left unless ``temporaries``."""
    for root, _, files in os.walk(folder):
        for f in files:
            if f.startswith(".dynsys-tmp-"):
                assert temporaries, f
                continue
            if f.endswith(".npz"):
                with np.load(os.path.join(root, f)) as z:
                    z.files  # a complete zip
            if f.endswith(".json"):
                with open(os.path.join(root, f)) as fh:
                    json.load(fh)


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_stops_a_scene_cleanly_and_resume_completes_it_bit_for_bit(tmp_path, sig, code):
    out = tmp_path / "out"
    proc = _start_scene(tmp_path, out)
    dt, err, kids = _interrupt(proc, out, [sig])
    assert proc.returncode == code, err[-3000:]
    assert dt < EXIT_WITHIN_S + 3.0, f"exit took {dt:.1f} s"
    assert kids and not _alive(kids), "a worker survived"
    assert "Traceback" not in err and "chunks kept" in err and "--resume" in err
    assert not (out / LOCK_NAME).exists()
    assert not (out / "fig.npz").exists()  # the sweep did not finish: no result file at all
    _no_partial_files(out)
    # without --resume the kept chunks are never overwritten
    p = cli("scene", str(_scene(tmp_path)), "--out", str(out), "--no-progress")
    one_line_error(p, "--resume")
    p = cli("scene", str(_scene(tmp_path)), "--out", str(out), "--no-progress", "--workers", "2", "--resume",
            timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    back = sw.load_sweep(out / "fig.npz")
    sc = parse_scene(_scene(tmp_path).read_text())
    ref = sw.sweep(sc.grid(6000), n_impacts=50, transient=1500, chunk_size=1000, workers=2, progress=False)
    assert back.equal(ref)
    assert not (out / ".dynsys-chunks").exists()  # dropped once the .npz holds the result


@pytest.mark.slow
def test_second_sigint_exits_at_once(tmp_path):
    out = tmp_path / "out"
    proc = _start_scene(tmp_path, out)
    dt, err, kids = _interrupt(proc, out, [signal.SIGINT, signal.SIGINT], gap=0.05)
    assert proc.returncode == 130
    assert dt < EXIT_WITHIN_S
    assert not _alive(kids)
    # "at once" may cut a write short: its temporary stays (the final name is intact) and the
    # next run removes it
    _no_partial_files(out, temporaries=True)
    p = cli("scene", str(_scene(tmp_path)), "--out", str(out), "--no-progress", "--workers", "2", "--resume",
            timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    _no_partial_files(out)


def test_sigterm_to_an_api_sweep_leaves_no_worker(tmp_path):
    """No handler installed (plain Python): SIGTERM kills the parent; its pool workers die with it
    (PR_SET_PDEATHSIG) and the chunk files already written are complete."""
    script = textwrap.dedent(f"""
        import numpy as np
        from dynsys.explore.sweeps import sweep
        sweep(np.linspace(1.2, 7.8, 4000), n_impacts=20, transient=1500, chunk_size=32, workers=2,
              progress=False, store={str(tmp_path / 'st')!r})
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=ENV)
    st = tmp_path / "st"
    _wait_for(lambda: st.exists() and any(f.name.startswith("chunk-") for f in st.iterdir()), 180, "a chunk")
    kids = _descendants(proc.pid)
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGTERM
    _wait_for(lambda: not _alive(kids), EXIT_WITHIN_S, "the workers to die with their parent")
    _no_partial_files(st, temporaries=True)


def test_sigint_stops_an_api_sweep(tmp_path):
    script = textwrap.dedent(f"""
        import sys, numpy as np
        from dynsys.explore.sweeps import sweep
        from dynsys._interrupt import Interrupted
        try:
            sweep(np.linspace(1.2, 7.8, 4000), n_impacts=20, transient=1500, chunk_size=32, workers=2,
                  progress=False, store={str(tmp_path / 'st')!r})
        except Interrupted as exc:
            print("|".join(exc.notes)); sys.exit(130)
        sys.exit(0)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=ENV)
    st = tmp_path / "st"
    _wait_for(lambda: st.exists() and any(f.name.startswith("chunk-") for f in st.iterdir()), 180, "a chunk")
    kids = _descendants(proc.pid)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    outp, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err[-3000:]
    assert time.monotonic() - t0 < EXIT_WITHIN_S + 3.0
    assert not _alive(kids)
    assert "chunks kept in" in outp and "resume=True" in outp
    man = json.loads((st / "manifest.json").read_text())
    assert man["status"] == "interrupted"
    _no_partial_files(st)


def test_two_runs_into_one_folder_one_is_refused(tmp_path):
    out = tmp_path / "out"
    # 60 000 Γ take ~25 s on 2 cores: A must still hold the lock after B's whole start-up and refusal,
    # even on a fast machine (at 6 000 Γ, ~6 s, a CI run once saw A finish first and exit 0).
    a = _start_scene(tmp_path, out, resolution=60000)
    try:
        _wait_for(lambda: (out / LOCK_NAME).exists(), 120, "the lock")
        other = tmp_path / "other.toml"
        other.write_text('[gamma]\nvalue = 3.0\n[outputs.impacts]\nfile = "fig.json"\n')
        b = cli("scene", str(other), "--out", str(out), "--no-progress")
        one_line_error(b, "another dynsys run")
        assert not (out / "fig.json").exists()
    finally:
        a.send_signal(signal.SIGINT)
        out_a, err_a = a.communicate(timeout=60)
    # (a CI run once saw 0 here: what A said is kept with the failure)
    assert a.returncode == 130, (a.returncode, out_a[-1500:], err_a[-1500:])
    _no_partial_files(out)


def test_failed_scene_exits_nonzero(tmp_path, monkeypatch):
    from dynsys.explore import scenes

    sc = parse_scene('[gamma]\nvalue = 3.0\n[outputs.impacts]\n[outputs.classification]\n')

    def boom(*a, **k):
        raise RuntimeError("engine exploded")

    monkeypatch.setattr(scenes, "_node_impacts", boom)
    plan = scenes.build_plan(sc)
    for n in plan.graph:
        if n[0] == "impacts":
            plan.graph.nodes[n]["fn"] = boom
    rep = plan.run(str(tmp_path), workers=1, progress=False)
    assert not rep.ok and "engine exploded" in rep.failures[0]
    assert (tmp_path / "cases.md").exists() and not (tmp_path / "impacts.json").exists()


def test_existing_folder_files_are_replaced_and_listed(tmp_path):
    from dynsys.explore.scenes import build_plan

    sc = parse_scene('[gamma]\nvalue = 3.0\n[outputs.impacts]\nimpacts = 3\n')
    (tmp_path / "impacts.json").write_text("old")
    (tmp_path / "mine.txt").write_text("keep")
    rep = build_plan(sc).run(str(tmp_path), workers=1, progress=False)
    assert rep.ok and rep.replaced == [str(tmp_path / "impacts.json")]
    assert json.loads((tmp_path / "impacts.json").read_text())["runs"][0]["gamma"] == 3.0
    assert (tmp_path / "mine.txt").read_text() == "keep"
    assert "replaced the previous file" in rep.summary()


def test_interrupted_is_a_keyboard_interrupt_with_shell_codes():
    assert issubclass(Interrupted, KeyboardInterrupt)
    assert Interrupted(signal.SIGINT).exit_code == 130 and Interrupted(signal.SIGTERM).exit_code == 143


def test_dask_tasks_write_their_own_chunks_and_resume(tmp_path):
    distributed = pytest.importorskip("distributed")
    ref = sw.sweep(G, n_impacts=20, transient=40, chunk_size=8, workers=1, progress=False)
    st = tmp_path / "dask-chunks"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        full = sw.sweep(G, n_impacts=20, transient=40, chunk_size=8, executor=client, progress=False, store=st)
        assert full.equal(ref) and len(list(st.glob("chunk-*.npz"))) == 8
        os.remove(st / "chunk-000005.npz")
        back = sw.sweep(G, n_impacts=20, transient=40, chunk_size=8, executor=client, progress=False, store=st,
                        resume=True)
    assert back.equal(ref) and "7 of 8 chunks read back" in back.message


@pytest.mark.slow
def test_sigint_stops_a_dask_sweep(tmp_path):
    pytest.importorskip("distributed")
    st = tmp_path / "st"
    script = textwrap.dedent(f"""
        import sys, numpy as np, distributed
        from dynsys.explore.sweeps import sweep
        from dynsys._interrupt import Interrupted
        if __name__ == "__main__":
            code = 0
            with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                          dashboard_address=None) as c, distributed.Client(c) as cl:
                try:
                    sweep(np.linspace(1.2, 7.8, 4000), n_impacts=20, transient=1500, chunk_size=32, executor=cl,
                          progress=False, store={str(st)!r})
                except Interrupted as exc:
                    print("|".join(exc.notes), flush=True)
                    code = 130
            sys.exit(code)
    """)
    (tmp_path / "run.py").write_text(script)
    proc = subprocess.Popen([sys.executable, str(tmp_path / "run.py")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ENV)
    _wait_for(lambda: st.exists() and any(f.name.startswith("chunk-") for f in st.iterdir()), 180, "a chunk")
    kids = _descendants(proc.pid)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    outp, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-3000:]
    assert time.monotonic() - t0 < EXIT_WITHIN_S + 5.0  # + closing the cluster
    time.sleep(0.5)
    assert not _alive(kids)
    assert "chunks kept in" in outp
    # a dask task running when the cluster closed may leave its temporary; the next open removes it
    _no_partial_files(st, temporaries=True)
    back = sw.sweep(np.linspace(1.2, 7.8, 4000), n_impacts=20, transient=1500, chunk_size=32, workers=2,
                    progress=False, store=st, resume=True)
    _no_partial_files(st)
    assert back.status == "completed"


_EARLY_SIGTERM = r"""
import concurrent.futures as cf, os, signal, sys
from dynsys._interrupt import handle_signals, worker_init

def init():  # the pool is stopped while this worker starts: SIGTERM before worker_init
    os.kill(os.getpid(), signal.SIGTERM)
    worker_init()

with handle_signals():
    ex = cf.ProcessPoolExecutor(max_workers=1, initializer=init)
    try:
        ex.submit(abs, -1).result()
    except cf.process.BrokenProcessPool:
        print("broken")
    ex.shutdown()
"""


def test_sigterm_to_a_worker_before_its_initializer_is_quiet(tmp_path):
    """A pool stopped at a deadline while its workers started printed "Exception in initializer ...
    Interrupted: SIGTERM" (the forked worker still had the parent's handler; fuzz: dynsys chart
    --max-seconds 3).  The inherited handler now ends a worker as SIG_DFL would."""
    p = subprocess.run([sys.executable, "-c", _EARLY_SIGTERM], capture_output=True, text=True, timeout=60,
                       cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert "Traceback" not in p.stderr and "Interrupted" not in p.stderr, p.stderr
    assert p.stdout.strip() == "broken" and p.returncode == 0, (p.stdout, p.stderr)
