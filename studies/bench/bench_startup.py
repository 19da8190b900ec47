"""Start-up of the command line (issue 25 point 4): ``dynsys --help`` against ``import dynsys``.

Whole processes, timed from outside (``time.perf_counter`` around ``subprocess.run``), in
interleaved rounds: every round runs each command once, in a rotated order, so that the
machine's drift (2 shared cores) hits all of them alike; ratios are taken round by round
against ``python -c "import dynsys"`` of the same round and their median is quoted.

* ``import dynsys`` — the baseline (the package resolves its names lazily);
* ``dynsys --help`` — lists every command from ``dynsys.commands.REGISTRY``, imports none;
* ``dynsys orbit --help`` — imports the orbit command only (and what it needs: numpy, the orbit search);
* ``every command's parser`` — what every call cost before (each command module imported and
  its options built): ``python -c "from dynsys.cli import build_parser; build_parser()"``;
* ``dynsys orbit --gamma 4 --json`` — a small command from start to end.

With ``--paper``: ``dynsys paper`` from a cold process (heyoka's and numba's on-disk caches
warm, a new output folder each run), ``--paper-runs`` times; the README and docs/scenes.md
quote its median with the load.

Run: ``python studies/bench/bench_startup.py [--rounds N] [--paper] [--json FILE]``; prints one
JSON object with the medians, the ratios and the load average before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))

PY = sys.executable
COMMANDS = {
    "import dynsys": [PY, "-c", "import dynsys"],
    "dynsys --help": [PY, "-m", "dynsys", "--help"],
    "dynsys orbit --help": [PY, "-m", "dynsys", "orbit", "--help"],
    "every command's parser": [PY, "-c", "from dynsys.cli import build_parser; build_parser()"],
    "dynsys orbit --gamma 4 --json": [PY, "-m", "dynsys", "orbit", "--gamma", "4", "--json"],
}
BASELINE = "import dynsys"


def _load() -> float:
    return os.getloadavg()[0]


def _wall(cmd, env) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


def _paper(env, runs: int) -> dict:
    import tempfile

    walls, loads = [], []
    with tempfile.TemporaryDirectory() as d:
        for i in range(runs + 1):  # the first run warms the caches (a fresh clone compiles numba's step)
            loads.append(_load())
            w = _wall([PY, "-m", "dynsys", "paper", "--out", os.path.join(d, f"p{i}"), "--no-progress"], env)
            if i:
                walls.append(w)
    return {"runs": runs, "median_s": statistics.median(walls), "min_s": min(walls), "max_s": max(walls),
            "load": loads[1:], "note": "cold process, warm on-disk caches, default workers"}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=15, help="interleaved rounds (default 15)")
    ap.add_argument("--paper", action="store_true", help="also time `dynsys paper` from a cold process")
    ap.add_argument("--paper-runs", type=int, default=3, help="runs of `dynsys paper` (default 3)")
    ap.add_argument("--json", default=None, help="also write the result to this file")
    a = ap.parse_args(argv)
    env = dict(os.environ, PYTHONPATH=ROOT, MPLBACKEND="Agg")
    names = list(COMMANDS)
    for name in names:  # warm the OS file cache and numba's/heyoka's on-disk caches
        _wall(COMMANDS[name], env)
    load_start = _load()
    walls: dict[str, list[float]] = {n: [] for n in names}
    for r in range(a.rounds):
        order = names[r % len(names):] + names[:r % len(names)]
        for name in order:
            walls[name].append(_wall(COMMANDS[name], env))
    load_end = _load()
    base = walls[BASELINE]
    res = {
        "rounds": a.rounds,
        "load_start": load_start,
        "load_end": load_end,
        "python": sys.version.split()[0],
        "median_s": {n: statistics.median(w) for n, w in walls.items()},
        "min_s": {n: min(w) for n, w in walls.items()},
        "ratio_to_import_dynsys": {n: statistics.median(x / b for x, b in zip(w, base)) for n, w in walls.items()},
    }
    if a.paper:
        res["paper"] = _paper(env, a.paper_runs)
    print(json.dumps(res, indent=2))
    if a.json:
        with open(a.json, "w", encoding="utf-8") as f:
            json.dump(res, f, indent=2)
            f.write("\n")
    return res


if __name__ == "__main__":
    main()
