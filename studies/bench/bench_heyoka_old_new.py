"""The heyoka engine before and after the one-round-trip-per-flight change, in one process.

Usage::

    python studies/bench/bench_heyoka_old_new.py [--rev d4e84b0] [--impacts 5000] [--repeats 5]

Extracts the old callback engine (``dynsys/engines/engine.py`` and the
``build_equations`` of ``dynsys/model/hybrid.py`` at ``--rev``) from git into a
temporary directory, imports it next to the current
:class:`dynsys.engines.heyoka.HeyokaEngine`, and times both on the same Γ,
interleaved (best of ``--repeats``), with scipy DOP853 at rtol 1e-10 (the shared
baseline of :mod:`dynsys.engines.baseline`) in the same process.  Prints µs per
impact, the speed-up and both ratios to DOP853, and the load average.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

GAMMAS = (2.0, 3.5, 4.0, 4.7, 6.5, 7.0)


def _old_engine(rev: str, tmp: str):
    root = subprocess.run(["git", "rev-parse", "--show-toplevel"], capture_output=True, text=True,
                          check=True).stdout.strip()
    for path, name in (("dynsys/engines/engine.py", "old_engine.py"), ("dynsys/model/hybrid.py", "old_hybrid.py")):
        text = subprocess.run(["git", "-C", root, "show", f"{rev}:{path}"], capture_output=True, text=True,
                              check=True).stdout
        if name == "old_engine.py":
            text = text.replace("from dynsys.model import hybrid as model", "import old_hybrid as model")
        with open(os.path.join(tmp, name), "w") as fh:
            fh.write(text)
    sys.path.insert(0, tmp)
    import old_engine  # noqa: PLC0415

    return old_engine.HeyokaEngine()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", default="d4e84b0", help="git revision of the old engine (default d4e84b0)")
    ap.add_argument("--impacts", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    from dynsys.engines.baseline import scipy_impacts
    from dynsys.engines.heyoka import HeyokaEngine

    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        old, new = _old_engine(args.rev, tmp), HeyokaEngine()
        n = args.impacts
        print(f"{'Γ':>5} {'old µs':>8} {'new µs':>8} {'speed-up':>9} {'DOP853/new':>11} {'DOP853/old':>11}")
        for g in GAMMAS:
            old.run(g, n_impacts=10)
            new.run(g, n_impacts=10)
            bo = bn = float("inf")
            for _ in range(args.repeats):
                t = time.perf_counter()
                old.run(g, n_impacts=n)
                bo = min(bo, time.perf_counter() - t)
                t = time.perf_counter()
                new.run(g, n_impacts=n)
                bn = min(bn, time.perf_counter() - t)
            t = time.perf_counter()
            scipy_impacts(g, 100, method="DOP853", rtol=1e-10, atol=1e-12)
            ts = (time.perf_counter() - t) / 100
            uo, un = bo / n, bn / n
            print(f"{g:5.2f} {uo * 1e6:8.2f} {un * 1e6:8.2f} {uo / un:8.2f}× {ts / un:10.0f}× {ts / uo:10.0f}×", flush=True)
    print(f"load average {load0:.2f} before, {os.getloadavg()[0]:.2f} after ({os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
