"""Helpers of the explorer's tests: a live ``dynsys explore`` server in a subprocess, HTTP calls to it.

The server is started the way a person starts it (``python -m dynsys explore --port 0``, the URL
read from its first line) with this worktree on PYTHONPATH; every wait is bounded.  Without the
``explore`` extra the tests are skipped, except under CI (``CI=true``), where its absence fails.
"""

from __future__ import annotations

import importlib.util
import json
import os
import pathlib
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.parse
import urllib.request

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
START_TIMEOUT_S = 300.0  # a cold numba cache compiles the analysis step in each worker (~20-60 s, more under load)
HTTP_TIMEOUT_S = 120.0


def extra_or_skip() -> None:
    missing = [m for m in ("starlette", "uvicorn", "plotly") if importlib.util.find_spec(m) is None]
    if missing:
        if os.environ.get("CI") == "true":
            pytest.fail(f"dynsys[explore] is missing under CI ({', '.join(missing)}): .ci/run must install it")
        pytest.skip(f"dynsys[explore] not installed ({', '.join(missing)}); runs under CI")


def env() -> dict:
    e = dict(os.environ)
    e["PYTHONPATH"] = str(ROOT) + (os.pathsep + e["PYTHONPATH"] if e.get("PYTHONPATH") else "")
    e.pop("DYNSYS_MAX_SECONDS", None)
    return e


def cli(*args, timeout: float = 300.0) -> subprocess.CompletedProcess:
    """``python -m dynsys <args>`` (this worktree), its output captured."""
    return subprocess.run([sys.executable, "-m", "dynsys", *args], capture_output=True, text=True, env=env(),
                          timeout=timeout, cwd=ROOT)


class Server:
    """A ``dynsys explore`` process; ``url`` its address once it printed it."""

    def __init__(self, cache, *args, env_extra=None):
        self.cache = pathlib.Path(cache)
        self.proc = subprocess.Popen([sys.executable, "-m", "dynsys", "explore", "--cache", str(cache), *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     env={**env(), **(env_extra or {})}, cwd=ROOT)
        self.first_line = self.proc.stdout.readline()  # bounded by the server itself: it prints at once
        if "serving on " not in self.first_line:
            self.proc.kill()
            raise RuntimeError(f"dynsys explore did not start: {self.first_line!r} {self.proc.stderr.read()[-2000:]}")
        self.url = self.first_line.split("serving on ")[1].split()[0]

    def wait_ready(self, timeout: float = START_TIMEOUT_S) -> dict:
        """Until every worker has warmed up (loaded or compiled the analysis step)."""
        deadline = time.monotonic() + timeout
        while True:
            st = get(self.url + "api/status")[1]
            if all(w["state"] == "idle" for w in st["pool"]["workers"]):
                return st
            if time.monotonic() > deadline:
                raise RuntimeError(f"workers not ready in {timeout} s: {st}")
            time.sleep(0.2)

    def status(self) -> dict:
        return get(self.url + "api/status")[1]

    def stop(self, timeout: float = 60.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(10)
            raise


def get(url: str, params=None, *, headers=None, timeout: float = HTTP_TIMEOUT_S):
    """(HTTP status, decoded JSON or raw bytes, response headers) of a GET."""
    if params:
        url += "?" + urllib.parse.urlencode(params)
    req = urllib.request.Request(url, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            body, status, hdrs = r.read(), r.status, r.headers  # case-insensitive
    except urllib.error.HTTPError as exc:
        body, status, hdrs = exc.read(), exc.code, exc.headers
    if hdrs.get("content-type", "").startswith("application/json"):
        return status, json.loads(body), hdrs
    return status, body, hdrs


TIMING_KEYS = frozenset({"elapsed_s", "worker_s", "worker_cpu_s", "max_seconds"})


def without_timings(obj):
    """A record without its wall-clock fields (and the budget it ran under)."""
    if isinstance(obj, dict):
        return {k: without_timings(v) for k, v in obj.items() if k not in TIMING_KEYS}
    if isinstance(obj, list):
        return [without_timings(v) for v in obj]
    return obj
