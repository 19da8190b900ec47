#!/usr/bin/env python3
"""Prove the README's install on a fresh machine: a clean venv of the oldest and the newest
supported CPython found here, an empty pip cache, no constraints or find-links, then
``python -m pip install -e . && dynsys orbit --gamma 4 --json`` in each.

The supported versions are the ``Programming Language :: Python :: 3.X`` classifiers of
pyproject.toml; interpreters are looked up under pyenv's root (``$PYENV_ROOT`` or ~/.pyenv) and
on PATH as ``python3.X``.  A failure prints one line naming the interpreter and, where pip's
log says so, the dependency that broke the install; the exit status is then 1.  Run by .ci/run.

Usage: python .ci/fresh_install.py [--keep] [--versions 3.11 3.13]
"""
from __future__ import annotations

import argparse
import concurrent.futures
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# pip's own words for a dependency it could not install, most specific first
_CULPRITS = (
    (re.compile(r"Failed to build (?:installable wheels for some pyproject\.toml based projects\s*\n?[^\n]*?)?\(?([A-Za-z0-9_.\-]+)"),
     "built from its source archive (no wheel for this Python) and the build failed"),
    (re.compile(r"Failed building wheel for ([A-Za-z0-9_.\-]+)"),
     "built from its source archive (no wheel for this Python) and the build failed"),
    (re.compile(r"Building wheel for ([A-Za-z0-9_.\-]+) \(pyproject\.toml\) \.\.\. error"),
     "built from its source archive (no wheel for this Python) and the build failed"),
    (re.compile(r"No matching distribution found for ([A-Za-z0-9_.\-]+)"), "no release matches the bounds"),
    (re.compile(r"Could not find a version that satisfies the requirement ([A-Za-z0-9_.\-]+)"),
     "no release matches the bounds"),
    (re.compile(r"Cannot install ([A-Za-z0-9_.\-]+)[^\n]*because these package versions have conflicting"),
     "conflicting dependency bounds"),
)


def culprit(log: str) -> str:
    """The dependency and the reason pip's ``log`` gives for a failed install, in a few words."""
    for pattern, why in _CULPRITS:
        m = pattern.search(log)
        if m:
            name = m.group(1).strip("()[],")
            if name.lower() != "dynsys":
                return f"{name}: {why}"
    m = re.search(r"Collecting ([A-Za-z0-9_.\-]+)[^\n]*\n(?:(?!Collecting)[^\n]*\n)*?[^\n]*error", log)
    if m:
        return f"{m.group(1)}: failed (see the log)"
    return "pip failed (see the log)"


def supported_versions() -> list[str]:
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    out = []
    for c in meta.get("classifiers", []):
        m = re.fullmatch(r"Programming Language :: Python :: (3\.\d+)", c)
        if m:
            out.append(m.group(1))
    if not out:
        raise SystemExit(".ci/fresh_install: pyproject.toml lists no 'Programming Language :: Python :: 3.X' classifier")
    return sorted(out, key=lambda v: tuple(map(int, v.split("."))))


def find_interpreter(version: str) -> str | None:
    root = Path(os.environ.get("PYENV_ROOT", Path.home() / ".pyenv")) / "versions"
    if root.is_dir():
        found = sorted((p for p in root.iterdir() if re.fullmatch(re.escape(version) + r"\.\d+", p.name)),
                       key=lambda p: int(p.name.rsplit(".", 1)[1]))
        for p in reversed(found):
            exe = p / "bin" / "python"
            if exe.exists():
                return str(exe)
    return shutil.which(f"python{version}")


def clean_env(cache: str) -> dict:
    """The environment of a new machine's pip: no config file, constraints, find-links or extra
    index, and an empty cache of its own."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("PIP_", "PYTHON", "VIRTUAL_ENV", "NUMBA_", "DYNSYS_"))}
    env.update(PIP_CONFIG_FILE=os.devnull, PIP_CACHE_DIR=cache, PIP_DISABLE_PIP_VERSION_CHECK="1",
               PIP_DEFAULT_TIMEOUT="180")
    if "PIP_CERT" in os.environ:
        env["PIP_CERT"] = os.environ["PIP_CERT"]
    return env


def check(version: str, exe: str, work: Path) -> tuple[bool, str]:
    venv = work / f"venv-{version}"
    cache = work / f"pip-cache-{version}"
    log_path = work / f"install-{version}.log"
    env = clean_env(str(cache))
    steps = [
        [exe, "-m", "venv", str(venv)],
        [str(venv / "bin" / "python"), "-m", "pip", "install", "-e", str(ROOT)],
    ]
    with open(log_path, "w") as log:
        for cmd in steps:
            log.write("$ " + " ".join(cmd) + "\n")
            log.flush()
            p = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=work)
            if p.returncode:
                text = log_path.read_text()
                what = "venv" if cmd[1:3] == ["-m", "venv"] else culprit(text)
                return False, f"CPython {version} ({exe}): pip install -e . failed at {what}; log: {log_path}"
        cmd = [str(venv / "bin" / "dynsys"), "orbit", "--gamma", "4", "--json"]
        log.write("$ " + " ".join(cmd) + "\n")
        log.flush()
        p = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=work)
        log.write(p.stdout + p.stderr)
    if p.returncode:
        line = (p.stderr.strip().splitlines() or ["no output"])[-1]
        return False, f"CPython {version}: dynsys orbit --gamma 4 --json exited {p.returncode}: {line}"
    try:
        doc = json.loads(p.stdout)
        pattern = doc.get("pattern") or doc.get("orbit", {}).get("pattern")
    except (ValueError, AttributeError):
        return False, f"CPython {version}: dynsys orbit --gamma 4 --json printed no JSON document"
    vers = subprocess.run([str(venv / "bin" / "python"), "-c",
                           "import importlib.metadata as m; print(m.version('heyoka'), m.version('numba'))"],
                          capture_output=True, text=True, env=env).stdout.split()
    return True, f"CPython {version}: installed (heyoka {vers[0] if vers else '?'}, numba {vers[1] if len(vers) > 1 else '?'}), orbit {pattern}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--versions", nargs="+", help="interpreters to check (default: the oldest and the newest supported)")
    ap.add_argument("--keep", action="store_true", help="keep the venvs and logs")
    a = ap.parse_args(argv)
    supported = supported_versions()
    versions = a.versions or sorted({supported[0], supported[-1]}, key=supported.index)
    work = Path(tempfile.mkdtemp(prefix="dynsys-fresh-install-"))
    failed = False
    try:
        jobs = {}
        with concurrent.futures.ThreadPoolExecutor(len(versions)) as pool:
            for v in versions:
                exe = find_interpreter(v)
                if exe is None:
                    print(f".ci/fresh_install: CPython {v} is supported (pyproject classifiers) but not on this machine",
                          file=sys.stderr)
                    failed = True
                    continue
                jobs[v] = pool.submit(check, v, exe, work)
            for v, fut in jobs.items():
                ok, line = fut.result()
                print(f".ci/fresh_install: {line}", file=sys.stderr if not ok else sys.stdout, flush=True)
                failed |= not ok
    finally:
        if not a.keep and not failed:
            shutil.rmtree(work, ignore_errors=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
