"""The explorer's JSON API against the command line (issue 28): a live ``dynsys explore`` server.

Every answer is compared with what ``dynsys <command> --json`` prints for the same options (run
as its own process), refusals with the command line's one-line message; the budget, the
cancellation of older requests, the fairness between pages, the cache folder's confinement and
Ctrl-C are checked on the running server (psutil for the processes).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import threading
import time

import pytest

from _explorer import Server, cli, extra_or_skip, get, without_timings

psutil = pytest.importorskip("psutil")


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    extra_or_skip()
    cache = tmp_path_factory.mktemp("explore-cache")
    s = Server(cache, "--port", "0", "--workers", "2", "--request-seconds", "5")
    try:
        s.wait_ready()
        yield s
    finally:
        s.stop()


def _cli_json(*args):
    r = cli(*args, "--json")
    assert r.stdout.strip(), r.stderr
    return json.loads(r.stdout), r.returncode


def _cli_error(*args):
    r = cli(*args)
    assert r.returncode == 2, (r.returncode, r.stdout[-500:], r.stderr)
    return r.stderr.strip()


# -- the records are the command line's ------------------------------------------------------


def test_orbit_is_the_cli_record(server):
    status, rec, hdr = get(server.url + "api/orbit", {"gamma": 4})
    assert status == 200, rec
    want, code = _cli_json("orbit", "--gamma", "4")
    assert code == 0
    assert without_timings(rec) == without_timings(want)
    assert set(rec) == set(want)
    assert rec["engine"] == "kernel" and rec["signature"] == "2T:IS"
    assert hdr["X-Dynsys-Exit-Code"] == "0"
    assert hdr["X-Dynsys-Command"].startswith("dynsys orbit --gamma=4 ")


def test_attractors_fractions_are_the_cli_census(server):
    q = {"gamma": 1.6, "restitution": 0.5, "starts": 24}
    status, rec, _ = get(server.url + "api/attractors", q)
    assert status == 200, rec
    want, _ = _cli_json("attractors", "--gamma", "1.6", "--restitution", "0.5", "--starts", "24")
    assert rec["status"] == want["status"] == "completed"
    assert [(a["signature"], a["fraction"]) for a in rec["attractors"]] == \
           [(a["signature"], a["fraction"]) for a in want["attractors"]]
    assert without_timings(rec) == without_timings(want)


def test_continue_is_the_cli_record(server):
    q = {"gamma": 1.6, "restitution": 0.5, "gamma_range": "1.5,1.7", "starts": 8, "signature": "2T:II"}
    status, rec, _ = get(server.url + "api/continue", q)
    assert status == 200, rec
    want, _ = _cli_json("continue", "--gamma", "1.6", "--restitution", "0.5", "--gamma-range", "1.5", "1.7",
                        "--starts", "8", "--signature", "2T:II")
    assert without_timings(rec) == without_timings(want)
    assert [b["signature"] for b in rec["branches"]] == ["2T:II"]


def test_an_old_option_name_works_with_the_clis_note(server):
    status, rec, hdr = get(server.url + "api/attractors", {"gamma": 1.6, "restitution": 0.5, "grid": 8})
    assert status == 200 and rec["n_starts"] == 64
    r = cli("attractors", "--gamma", "1.6", "--restitution", "0.5", "--grid", "8", "--json")
    assert hdr["X-Dynsys-Notes"] == " | ".join(r.stderr.strip().splitlines()) and "--starts" in hdr["X-Dynsys-Notes"]


def test_options_of_several_values_and_flags(server):
    # two values comma-separated or repeated, as --phase LO HI; the same census either way
    a = get(server.url + "api/attractors", [("gamma", 1.6), ("restitution", 0.5), ("starts", 12),
                                             ("phase_range", "0,3.0")])[1]
    b = get(server.url + "api/attractors", [("gamma", 1.6), ("restitution", 0.5), ("starts", 12),
                                             ("phase_range", "0"), ("phase_range", "3.0")])[1]
    want, _ = _cli_json("attractors", "--gamma", "1.6", "--restitution", "0.5", "--starts", "12", "--phase-range", "0", "3.0")
    assert without_timings(a) == without_timings(b) == without_timings(want)
    assert a["starts"]["ranges"]["phase"] == [0.0, 3.0]


@pytest.mark.parametrize("args", [("--gamma", "nan"), ("--gamma", "0.5"), ("--gamma", "x"), ("--gamma", "4", "--foo", "2"),
                                  ("--gamma", "4", "--tol", "-1")])
def test_bad_input_is_400_with_the_cli_message(server, args):
    query = {}
    i = 0
    while i < len(args):
        query[args[i][2:].replace("-", "_")] = args[i + 1]
        i += 2
    status, body, _ = get(server.url + "api/orbit", query)
    assert status == 400
    line = _cli_error("orbit", *[a if not a.startswith("--") else a for a in args])
    # the command line wrote "--foo 2", the query "--foo=2": the same refusal
    assert body["error"] == line.replace("--foo 2", "--foo=2")
    assert body["exit_code"] == 2 and "\n" not in body["error"]


def test_basins_past_the_memory_estimate_are_refused_before_running(server):
    t0 = time.monotonic()
    status, body, _ = get(server.url + "api/basins", {"gamma": 1.6, "restitution": 0.5, "resolution": 100000})
    assert status == 400, body
    assert body["error"].startswith("dynsys basins: error: --resolution=")
    assert "memory" in body["error"] and "GB" in body["error"]
    assert time.monotonic() - t0 < 30  # refused by the estimate, not by running out of memory


def test_a_request_past_its_budget_answers_the_time_limit_status(server):
    # 400 × 400 starts take ~40 s on 2 cores: a 0.5 s budget ends them
    t0 = time.monotonic()
    status, rec, hdr = get(server.url + "api/attractors", {"gamma": 1.6, "restitution": 0.5, "starts": 400,
                                                             "max_seconds": 0.5})
    took = time.monotonic() - t0
    assert rec["status"] == "time-limit", (status, rec if not isinstance(rec, dict) else rec.get("message"))
    if status == 200:  # the census's own record: what finished, with the budget's message
        assert "wall-clock budget" in rec["message"] and rec["unresolved"]["count"] > 0
        assert hdr["X-Dynsys-Exit-Code"] == "3"
    else:
        assert status == 504 and "budget" in rec["error"]
    assert took < 0.5 + 20.0  # judged with a wide margin (a loaded machine); the run needs ~40 s


def test_the_default_budget_is_the_servers(server):
    rec = get(server.url + "api/attractors", {"gamma": 1.6, "restitution": 0.5, "starts": 4})[1]
    assert rec["parameters"]["max_seconds"] == 5.0  # --request-seconds 5
    status, body, _ = get(server.url + "api/attractors", {"gamma": 1.6, "starts": 4, "max_seconds": 10 ** 6})
    assert status == 400 and "--max-request-seconds" in body["error"]


# -- the cache folder -----------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["../outside.png", "/tmp/dynsys-explore-outside.png", "a/../../outside.png",
                                  "~/outside.png", "files/../../x.png"])
def test_a_path_parameter_cannot_leave_the_cache_folder(server, name, tmp_path):
    before = set(os.listdir(server.cache.parent))
    status, body, _ = get(server.url + "api/continue", {"gamma": 1.6, "restitution": 0.5, "gamma_range": "1.5,1.7",
                                                          "figure": name})
    assert status == 400, body
    assert body["error"].startswith("dynsys continue: error: --figure=") and "cache folder" in body["error"]
    assert set(os.listdir(server.cache.parent)) == before
    assert not os.path.exists("/tmp/dynsys-explore-outside.png")


def test_a_link_inside_the_cache_folder_cannot_lead_out(server, tmp_path):
    files = server.cache / "files"
    files.mkdir(parents=True, exist_ok=True)
    link = files / "out"
    if not link.exists():
        link.symlink_to(tmp_path, target_is_directory=True)
    status, body, _ = get(server.url + "api/continue", {"gamma": 1.6, "restitution": 0.5, "gamma_range": "1.5,1.7",
                                                          "figure": "out/branch.png"})
    assert status == 400 and "outside" in body["error"], body
    assert not (tmp_path / "branch.png").exists()


def test_a_file_option_writes_inside_the_cache_folder(server):
    status, rec, _ = get(server.url + "api/continue", {"gamma": 1.6, "restitution": 0.5, "gamma_range": "1.5,1.7",
                                                         "figure": "branches/b.png", "starts": 8})
    assert status == 200, rec
    assert (server.cache / "files" / "branches" / "b.png").stat().st_size > 1000


def test_the_chart_is_computed_once_then_read_from_the_disk(server):
    q = {"restitution_range": "0.3,0.6", "boundary_points": 3, "max_period": 2}
    s1, r1, h1 = get(server.url + "api/chart", q)
    assert s1 == 200 and r1["status"] == "completed", r1
    want, _ = _cli_json("chart", "--restitution-range", "0.3", "0.6", "--boundary-points", "3", "--max-period", "2")
    assert without_timings(r1) == without_timings(want)
    files = list((server.cache / "records").glob("chart-*.json"))
    assert files, "the completed chart is kept on disk"
    s2, r2, h2 = get(server.url + "api/chart", q)
    assert h1["X-Dynsys-Source"] == "worker" and h2["X-Dynsys-Source"] == "disk"
    assert r2 == r1


# -- the pool: budgets, cancellation, fairness ----------------------------------------------------


def _wait(pred, timeout, what):
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout} s: {what}")
        time.sleep(0.05)


def _busy(server):
    return [w for w in server.status()["pool"]["workers"] if w["state"] == "busy"]


def test_a_newer_request_of_the_page_cancels_the_older_and_its_worker_is_free(server):
    page = {"X-Dynsys-Session": "page-A", "X-Dynsys-Slot": "census"}
    slow = {"gamma": 1.6, "restitution": 0.5, "starts": 400, "max_seconds": 60}
    replaced = server.status()["pool"]["replaced"]
    out = {}
    t = threading.Thread(target=lambda: out.setdefault("old", get(server.url + "api/attractors", slow, headers=page)))
    t.start()
    _wait(lambda: _busy(server), 30, "the slow census started")
    time.sleep(0.3)  # it is running (compiled code) when the newer request comes
    t0 = time.monotonic()
    status, rec, _ = get(server.url + "api/orbit", {"gamma": 4, "max_seconds": 5}, headers=page)
    assert status == 200 and rec["signature"] == "2T:IS"
    assert time.monotonic() - t0 < 5 + 10  # within its own budget, with a wide margin
    t.join(60)
    s_old, body_old, _ = out["old"]
    assert s_old == 409 and body_old["status"] == "cancelled" and "newer request" in body_old["error"]
    _wait(lambda: not _busy(server), 15, "the cancelled census's worker is free")
    st = server.status()["pool"]
    # stopped by SIGINT, the worker stayed (warm), unless it did not stop within the grace
    assert st["replaced"] - replaced <= 1


def test_a_client_that_goes_away_cancels_its_request(server):
    host, port = server.url.split("//")[1].strip("/").rsplit(":", 1)
    sock = socket.create_connection((host, int(port)), timeout=10)
    sock.sendall(b"GET /api/attractors?gamma=1.6&restitution=0.5&starts=400&max_seconds=60 HTTP/1.1\r\n"
                 b"Host: x\r\n\r\n")
    _wait(lambda: _busy(server), 30, "the slow census started")
    sock.close()
    t0 = time.monotonic()
    _wait(lambda: not _busy(server), 20, "the worker freed after the client left")
    assert time.monotonic() - t0 < 20  # the census alone needs ~40 s


def test_two_pages_are_each_answered_and_one_cannot_starve_the_other(server):
    done = []
    lock = threading.Lock()

    def ask(page, i, params, endpoint="attractors"):
        st, rec, _ = get(server.url + f"api/{endpoint}", params, headers={"X-Dynsys-Session": page})
        with lock:
            done.append((page, i, st, rec.get("gamma") if isinstance(rec, dict) else None))

    # page A asks for six censuses at once (distinct, so none is served from memory)
    flood = [threading.Thread(target=ask, args=("A", i, {"gamma": 1.6 + 0.01 * i, "restitution": 0.5, "starts": 96,
                                                         "max_seconds": 20})) for i in range(6)]
    for t in flood:
        t.start()
    _wait(lambda: sum(server.status()["pool"]["queued"].values()) >= 3, 30, "page A's requests queued")
    b = threading.Thread(target=ask, args=("B", 0, {"gamma": 3.3, "max_seconds": 20}, "orbit"))
    b.start()
    for t in flood + [b]:
        t.join(180)
    assert len(done) == 7 and all(st == 200 for _, _, st, _ in done), done
    assert sorted(g for p, _, _, g in done if p == "A") == [pytest.approx(1.6 + 0.01 * i) for i in range(6)]
    order = [p for p, *_ in done]
    # round robin: page B's one request is served by the next free worker, before most of A's
    assert order.index("B") <= 3, order


def test_the_python_of_a_panel_gives_its_record(server):
    q = {"gamma": 1.6, "restitution": 0.5, "starts": 16}
    code = get(server.url + "api/python/attractors", q)[1]
    assert code["command"].startswith("dynsys attractors --gamma=1.6 --restitution=0.5 --starts 16")
    ns = {}
    exec(code["python"], ns)  # noqa: S102 - our own server's text
    rec = get(server.url + "api/attractors", q)[1]
    assert [(a["signature"], a["fraction"]) for a in ns["record"]["attractors"]] == \
           [(a["signature"], a["fraction"]) for a in rec["attractors"]]
    code = get(server.url + "api/python/orbit", {"gamma": 4})[1]
    ns = {}
    exec(code["python"], ns)  # noqa: S102
    rec = get(server.url + "api/orbit", {"gamma": 4})[1]
    rec.pop("parameters")
    assert ns["record"] == rec


@pytest.mark.parametrize("endpoint, query", [
    ("basins", {"gamma": 1.6, "restitution": 0.5, "resolution": "12,10", "workers": 1}),
    ("continue", {"gamma": 1.6, "restitution": 0.5, "gamma_range": "1.5,1.7", "starts": 8}),
    ("chart", {"restitution_range": "0.4,0.5", "boundary_points": 2, "max_period": 1}),
    ("trajectory", {"gamma": 1.6, "restitution": 0.5, "start_phase": 0.3, "start_velocity": 1.5, "impacts": 12}),
])
def test_the_python_of_every_panel_gives_its_record(server, endpoint, query):
    code = get(server.url + f"api/python/{endpoint}", query)[1]
    ns = {}
    exec(code["python"], ns)  # noqa: S102 - our own server's text
    rec = get(server.url + f"api/{endpoint}", query)[1]
    mine = _clean(ns["record"])
    for k in ("parameters", "labels", "units"):  # what the command adds to the object's to_dict
        if k not in mine:
            rec.pop(k, None)
    assert without_timings(mine) == without_timings(rec)


def _clean(obj):
    """A to_dict as the command line prints it (NaN and inf as null)."""
    from dynsys.cli import format_json

    return json.loads(format_json(obj))


def test_the_basin_image_is_the_records_labels(server):
    q = {"gamma": 1.6, "restitution": 0.5, "resolution": "12,10", "workers": 1}
    status, rec, _ = get(server.url + "api/basins", q)
    assert status == 200 and rec["shape"] == [12, 10] and len(rec["labels"]) == 12 and len(rec["labels"][0]) == 10
    import dynsys
    from dynsys.config.effects import Effects

    img = dynsys.basins(1.6, effects=Effects(restitution=0.5), resolution=(12, 10), workers=1)
    assert img.labels.tolist() == rec["labels"]
    status, png, hdr = get(server.url + "api/basins.png", q)
    assert status == 200 and hdr["content-type"] == "image/png"
    from PIL import Image
    import io

    im = Image.open(io.BytesIO(png)).convert("RGB")
    assert im.size == (12, 10)  # phase across, velocity up
    from dynsys.app.images import PALETTE

    colours = {a["label"]: PALETTE[k] for k, a in enumerate(rec["attractors"])}
    for i in range(12):
        for j in range(10):
            lab = rec["labels"][i][j]
            want = colours.get(lab, "#000000")
            assert "#%02x%02x%02x" % im.getpixel((i, 9 - j)) == want


def test_the_trajectory_helper_is_a_kernel_run(server):
    q = {"gamma": 4, "start_phase": 0.3, "start_velocity": 1.5, "impacts": 10, "samples": 16}
    status, rec, _ = get(server.url + "api/trajectory", q)
    assert status == 200, rec
    import dynsys

    run = dynsys.simulate(4.0, n_impacts=10, start=dynsys.Start(phase=0.3, height=0.0, velocity=1.5), dense=16,
                          engine="kernel")
    assert rec["impacts"]["phase"] == run.impacts.phase.tolist()
    assert rec["trajectory"]["ball_position"] == run.trajectory.ball_position.tolist()
    assert rec["engine"] == run.engine


def test_status_and_unknown_endpoints(server):
    st = server.status()
    assert st["pool"]["size"] == 2 and all(w["info"] and "compile_s" in w["info"] for w in st["pool"]["workers"])
    assert st["settings"]["request_seconds"] == 5.0
    status, body, _ = get(server.url + "api/nothing")
    assert status == 404 and "/api/orbit" in body["error"]


# -- start and stop ------------------------------------------------------------------------------


def test_ctrl_c_stops_the_server_with_130_and_leaves_no_process(tmp_path):
    extra_or_skip()
    s = Server(tmp_path / "cache", "--workers", "2")
    try:
        s.wait_ready()
        proc = psutil.Process(s.proc.pid)
        family = proc.children(recursive=True)
        # workers are in their own sessions: find them by the pool's pids too
        pids = {w["pid"] for w in s.status()["pool"]["workers"]}
        family += [psutil.Process(p) for p in pids if p not in {c.pid for c in family}]
        out = {}
        t = threading.Thread(target=lambda: out.setdefault("r", get(s.url + "api/attractors", {
            "gamma": 1.6, "restitution": 0.5, "starts": 400, "max_seconds": 60})))
        t.start()
        _wait(lambda: _busy(s), 30, "a census is running")
        family += [c for p in pids for c in psutil.Process(p).children(recursive=True)]
        time.sleep(0.3)
        s.proc.send_signal(signal.SIGINT)
        code = s.proc.wait(60)
        t.join(30)
    finally:
        if s.proc.poll() is None:
            s.proc.kill()
    assert code == 130, s.proc.stderr.read()
    assert "interrupted (SIGINT)" in s.proc.stderr.read()
    gone, alive = psutil.wait_procs(family, timeout=10)
    assert not alive, [(p.pid, p.name()) for p in alive]
    assert len(family) >= 3  # the two workers and the resource tracker at least


def test_explore_refuses_bad_options_and_warns_off_loopback(tmp_path):
    extra_or_skip()
    r = cli("explore", "--port", "70000", "--cache", str(tmp_path))
    assert r.returncode == 2 and "--port=70000" in r.stderr
    r = cli("explore", "--workers", "0", "--cache", str(tmp_path))
    assert r.returncode == 2 and "--workers=0" in r.stderr
    # another loopback address: reachable from this machine only, but not the default, so warned about
    r = cli("explore", "--host", "127.0.0.2", "--port", "0", "--cache", str(tmp_path), "--max-seconds", "4",
            timeout=240)
    assert "warning: --host 127.0.0.2" in r.stderr
    assert "serving on http://127.0.0.2:" in r.stdout
    assert r.returncode == 3 and "--max-seconds=4" in r.stderr  # an explicit --max-seconds ends the server
    # --json: the address as one JSON object
    r = cli("explore", "--json", "--port", "0", "--cache", str(tmp_path), "--max-seconds", "4", timeout=240)
    first = json.loads(r.stdout.splitlines()[0])
    assert first["url"] == f"http://127.0.0.1:{first['port']}/" and first["workers"] >= 1 and r.returncode == 3


def test_open_opens_the_page_in_the_browser_and_only_then(tmp_path):
    extra_or_skip()
    import sys

    seen = tmp_path / "opened.txt"
    browser = f"{sys.executable} -c \"import sys; open({str(seen)!r}, 'w').write(sys.argv[1])\" %s"
    for flag in ((), ("--open",)):
        s = Server(tmp_path / "cache", "--workers", "1", *flag, env_extra={"BROWSER": browser})
        try:
            assert s.url.startswith("http://127.0.0.1:")  # this machine only, by default
            s.wait_ready()
            time.sleep(1.0)  # the browser is opened 0.5 s after the server listens
        finally:
            assert s.stop() == 130
        if flag:
            assert seen.read_text() == s.url
        else:
            assert not seen.exists()


def test_the_chart_cache_outlives_the_server(tmp_path):
    extra_or_skip()
    q = {"restitution_range": "0.4,0.5", "boundary_points": 2, "max_period": 1}
    for expect in ("worker", "disk"):
        s = Server(tmp_path / "cache", "--workers", "1")
        try:
            s.wait_ready()
            status, rec, hdr = get(s.url + "api/chart", q)
            assert status == 200 and hdr["X-Dynsys-Source"] == expect, (status, hdr)
        finally:
            assert s.stop() == 130


def test_nan_budget_is_the_commands_refusal(server):
    status, body, _ = get(server.url + "api/orbit", {"gamma": 4, "max_seconds": "nan"})
    assert status == 400
    r = cli("orbit", "--gamma", "4", "--max-seconds", "nan")
    assert body["error"] == r.stderr.strip()
