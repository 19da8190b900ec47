"""Progress bars (issue 25 point 4): a bar on every long command when a person watches a terminal,
none with ``--json`` or when stderr is not a terminal; one API (``dynsys._progress``).

The commands run under a pseudo-terminal (``pty``: stderr, and stdout unless ``--json``, are the
terminal, with a window size as a real one has) and their terminal output is searched for tqdm's
marks; with ``--json`` stdout is a pipe and must be exactly one JSON document, while the terminal
(stderr) must show no bar.
"""

from __future__ import annotations

import fcntl
import json
import os
import pathlib
import pty
import re
import select
import struct
import subprocess
import sys
import termios
import time

import pytest

from dynsys import _progress

ROOT = pathlib.Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
ENV.pop(_progress.PROGRESS_ENV, None)

BAR = re.compile(r"\d+%\||\d+/\d+ \[\d\d:\d\d|: \d\d:\d\d")
"""tqdm's marks: ``37%|███▌  |``, ``12/48 [00:03<...``, and a bar without an end ``desc: 00:03``."""

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="pseudo-terminals of Linux")


def run_on_terminal(args, *, cwd, json_out=False, env=None, timeout=300.0):
    """Run ``dynsys ARGS`` with stderr (and stdout unless ``json_out``) on a pseudo-terminal of 100×24.

    Returns (exit code, what the terminal received, stdout when ``json_out``)."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    p = subprocess.Popen([sys.executable, "-m", "dynsys", *map(str, args)], cwd=cwd, env=env or ENV, stdin=slave,
                         stdout=subprocess.PIPE if json_out else slave, stderr=slave, close_fds=True)
    os.close(slave)
    chunks = []
    t_end = time.monotonic() + timeout
    try:
        while time.monotonic() < t_end:
            ready, _, _ = select.select([master], [], [], 0.1)
            if not ready:
                if p.poll() is not None and not select.select([master], [], [], 0.2)[0]:
                    break
                continue
            try:
                data = os.read(master, 65536)
            except OSError:  # EIO: every writer of the terminal has closed it
                break
            if not data:
                break
            chunks.append(data)
        out = p.stdout.read().decode() if json_out else ""
        p.wait(timeout=max(1.0, t_end - time.monotonic()))
    finally:
        if p.poll() is None:
            p.kill()
        os.close(master)
    return p.returncode, b"".join(chunks).decode("utf-8", "replace"), out


def bar_names(tty: str) -> set[str]:
    """The descriptions of the bars drawn (``census Γ=1.6``, ``column N=10``)."""
    return {m.strip() for m in re.findall(r"(?:^|\r|\n)([^\r\n|]*?): *\d+%\|", tty)}


COMMANDS = {
    "attractors": ["attractors", "--gamma", "1.6", "--restitution", "0.5", "--starts", "48"],
    "basins": ["basins", "--gamma", "1.6", "--restitution", "0.5", "--resolution", "64"],
    "chart": ["chart", "--max-seconds", "8"],
    "layer": ["layer", "--gamma", "3", "--grains", "10", "--e", "0.5"],
    "paper": ["paper", "--out", "paper-out", "--max-seconds", "8"],
}


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_a_long_command_draws_a_bar_on_a_terminal_and_none_with_json(tmp_path, name):
    args = COMMANDS[name]
    code, tty, _ = run_on_terminal(args, cwd=tmp_path)
    assert code in (0, 3), tty[-2000:]
    assert BAR.search(tty), tty[-2000:]
    assert bar_names(tty), tty[-2000:]
    if name == "paper":
        (tmp_path / "paper-out").rename(tmp_path / "first")
    code, tty, out = run_on_terminal(args + ["--json"], cwd=tmp_path, json_out=True)
    assert code in (0, 3), tty[-2000:]
    assert not BAR.search(tty), tty[-2000:]
    doc = json.loads(out)  # one document, nothing else on stdout
    assert doc["status"] in ("completed", "time-limit", "partial"), doc.get("status")


def test_no_bar_when_stderr_is_not_a_terminal(tmp_path):
    p = subprocess.run([sys.executable, "-m", "dynsys", *COMMANDS["attractors"]], cwd=tmp_path, env=ENV,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert not BAR.search(p.stderr) and not BAR.search(p.stdout), p.stderr


def test_the_first_compile_shows_its_bar(tmp_path):
    """With an empty numba cache the compile ahead has its own bar ("compiling the analysis step,
    once per machine") beside the census's."""
    env = {**ENV, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    code, tty, _ = run_on_terminal(["attractors", "--gamma", "1.6", "--restitution", "0.5", "--max-seconds", "3"],
                                   cwd=tmp_path, env=env)
    assert code == 3, tty[-2000:]
    assert "compiling the analysis step, once per machine" in tty, tty[-2000:]
    assert any(n.startswith("census") for n in bar_names(tty)), tty[-2000:]


def test_the_policy(monkeypatch):
    """None: a terminal or a notebook watches, unless silenced (--json) or DYNSYS_PROGRESS=never;
    True/False win; the null bar takes the same calls."""
    monkeypatch.delenv(_progress.PROGRESS_ENV, raising=False)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    assert _progress.want_progress(None) and not _progress.want_progress(False)
    try:
        _progress.silence()
        assert not _progress.want_progress(None) and _progress.want_progress(True)
    finally:
        _progress.silence(False)
    monkeypatch.setenv(_progress.PROGRESS_ENV, "never")
    assert not _progress.want_progress(None)
    monkeypatch.setenv(_progress.PROGRESS_ENV, "always")
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    assert _progress.want_progress(None)
    with _progress.tracked(False, total=3, desc="x", unit="it") as bar:
        bar.update(2)
        bar.set_postfix_str("y")
    assert bar.n == 2


def test_nothing_else_imports_tqdm():
    """One progress API: tqdm is imported by dynsys._progress only."""
    hits = [str(p.relative_to(ROOT)) for p in (ROOT / "dynsys").rglob("*.py")
            if p.name != "_progress.py" and re.search(r"^\s*(from tqdm|import tqdm)", p.read_text(), re.M)]
    assert hits == []
