"""Fuzz study: random Γ in (1, 50], every run time-bounded; crashes, hangs, unclassified orbits.

For each Γ (seeded, uniform on (1, 50]) a worker process runs the public
pipeline ``dynsys.orbits.returnmap.find_orbit(Γ)`` + ``dynsys.orbits.classification.classify`` with
the defaults (heyoka engine, transient 3000 impacts, periods up to 32 cycles),
and records the orbit's status, signature and Case.  Outcomes:

* **crash**: the pipeline raised (the traceback is kept) or the worker died;
* **hang**: no answer within :data:`TASK_TIMEOUT` seconds of wall time; the
  worker is killed (by its pid: it is our own child) and replaced;
* **run failed**: the engine run under find_orbit did not complete (status
  "run-failed": a bound was reached or the integrator failed) -- reported, not
  a crash;
* **unclassified**: no periodic orbit (status "not-converged": chaotic or period
  > 32), classified "other" with signature "not-converged";
* **other**: a periodic orbit that is none of Cases I-IV (its signature is in
  the histogram).

Run: ``python studies/gamma_fuzz.py [--n 10000] [--workers 2] [--seed 20260212] [--json out.json]``
(~10 min on 2 cores).  Writes ``docs/gamma-fuzz.md`` (and the per-Γ results to ``--json``).
"""

from __future__ import annotations

import argparse
import collections
import json
import multiprocessing as mp
import multiprocessing.connection
import os
import platform
import sys
import time
import traceback

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

DEFAULT_N = 10_000
DEFAULT_SEED = 20260212
DEFAULT_WORKERS = 2
GAMMA_MAX = 50.0
TASK_TIMEOUT = 60.0
"""Wall-clock bound per Γ (s); a typical task takes 0.05-0.5 s."""
PROGRESS_EVERY = 250


def sample_gammas(n: int, seed: int) -> np.ndarray:
    """n values uniform on (1, GAMMA_MAX]: 50 - 49·U with U uniform on [0, 1)."""
    rng = np.random.default_rng(seed)
    return GAMMA_MAX - (GAMMA_MAX - 1.0) * rng.random(n)


def _task(gamma: float) -> dict:
    from dynsys.orbits.classification import classify
    from dynsys.orbits.returnmap import find_orbit

    t0 = time.perf_counter()
    orb = find_orbit(gamma)
    cls = classify(orb)
    return {
        "gamma": gamma,
        "status": orb.status,
        "signature": cls.signature,
        "case": cls.case,
        "message": orb.message[:300] if orb.status in ("run-failed", "newton-failed") else "",
        "seconds": time.perf_counter() - t0,
    }


def _worker(conn):
    # each worker compiles its heyoka integrator once, on its first task
    while True:
        msg = conn.recv()
        if msg is None:
            return
        idx, gamma = msg
        try:
            out = _task(gamma)
            out["outcome"] = "ok"
        except Exception:  # noqa: BLE001 - a crash is what we are counting
            out = {"gamma": gamma, "outcome": "crash", "traceback": traceback.format_exc()[-2000:]}
        conn.send((idx, out))


class _Slot:
    def __init__(self, ctx):
        self.ctx = ctx
        self.start()

    def start(self):
        parent, child = self.ctx.Pipe()
        self.conn = parent
        self.proc = self.ctx.Process(target=_worker, args=(child,), daemon=True)
        self.proc.start()
        child.close()
        self.task = None
        self.t0 = 0.0

    def kill(self):
        # our own child process, ended by its pid
        self.proc.kill()
        self.proc.join(5)
        self.conn.close()


def run(gammas, workers: int, timeout: float, progress=True) -> list[dict]:
    """Run every Γ in a pool of ``workers`` processes with a per-task wall-clock bound."""
    ctx = mp.get_context("spawn")
    slots = [_Slot(ctx) for _ in range(workers)]
    todo = collections.deque(enumerate(float(g) for g in gammas))
    results: list[dict | None] = [None] * len(gammas)
    done = 0
    t_start = time.perf_counter()
    counts = collections.Counter()
    while done < len(gammas):
        for s in slots:
            if s.task is None and todo:
                s.task = todo.popleft()
                s.t0 = time.perf_counter()
                s.conn.send(s.task)
        busy = [s for s in slots if s.task is not None]
        ready = mp.connection.wait([s.conn for s in busy] + [s.proc.sentinel for s in busy], timeout=0.5)
        now = time.perf_counter()
        for s in busy:
            idx, gamma = s.task
            out = None
            if s.conn in ready:
                try:
                    ridx, out = s.conn.recv()
                    assert ridx == idx
                except (EOFError, OSError):
                    out = None
            if out is None and (s.proc.sentinel in ready or not s.proc.is_alive()):
                out = {"gamma": gamma, "outcome": "crash", "traceback": f"worker died, exit code {s.proc.exitcode}"}
                s.kill()
                s.start()
            elif out is None and now - s.t0 > timeout:
                out = {"gamma": gamma, "outcome": "hang", "seconds": now - s.t0}
                s.kill()
                s.start()
            if out is not None:
                results[idx] = out
                s.task = None
                done += 1
                counts[out["outcome"] if out["outcome"] != "ok" else out["status"]] += 1
                if progress and (done % PROGRESS_EVERY == 0 or done == len(gammas)):
                    el = now - t_start
                    print(f"  {done:6d}/{len(gammas)}  {el:7.1f} s  ({el / done * 1000:.0f} ms/Γ)  "
                          + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())), flush=True)
    for s in slots:
        try:
            s.conn.send(None)
        except OSError:
            pass
        s.proc.join(5)
        if s.proc.is_alive():
            s.kill()
    return results  # type: ignore[return-value]


def _git_head() -> str:
    import subprocess

    try:
        out = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", ROOT, "status", "--porcelain", "--", "dynsys"], capture_output=True,
                               text=True, timeout=10).stdout.strip()
        return out + (" (dynsys/ has uncommitted changes)" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def summarize(results, wall, args, commit="unknown") -> dict:
    outcome = collections.Counter(r["outcome"] for r in results)
    ok = [r for r in results if r["outcome"] == "ok"]
    status = collections.Counter(r["status"] for r in ok)
    cases = collections.Counter(r["case"] for r in ok)
    sigs = collections.Counter(r["signature"] for r in ok)
    secs = np.array([r["seconds"] for r in ok]) if ok else np.zeros(1)
    return {
        "n": len(results),
        "seed": args.seed,
        "gamma_range": [1.0, GAMMA_MAX],
        "workers": args.workers,
        "timeout_s": args.timeout,
        "wall_s": wall,
        "machine": platform.platform(),
        "dynsys_commit": commit,
        "crashes": outcome.get("crash", 0),
        "hangs": outcome.get("hang", 0),
        "completed": len(ok),
        "status": dict(status),
        "unclassified_not_converged": status.get("not-converged", 0),
        "run_failed": status.get("run-failed", 0),
        "newton_failed": status.get("newton-failed", 0),
        "cases": dict(cases),
        "signatures": dict(sigs.most_common()),
        "task_seconds": {"median": float(np.median(secs)), "p99": float(np.quantile(secs, 0.99)),
                         "max": float(secs.max())},
        "crash_examples": [r for r in results if r["outcome"] == "crash"][:5],
        "hang_examples": [r["gamma"] for r in results if r["outcome"] == "hang"][:20],
        "run_failed_examples": [(r["gamma"], r["message"]) for r in ok if r["status"] == "run-failed"][:10],
        "not_converged_gamma_hist": np.histogram([r["gamma"] for r in ok if r["status"] == "not-converged"],
                                                 bins=np.arange(1, GAMMA_MAX + 1, 7))[0].tolist(),
    }


def write_markdown(summary: dict, path: str) -> None:
    s = summary
    lines = [
        "# Fuzz study: 10 000 random Γ",
        "",
        "Generated by `python studies/gamma_fuzz.py` (do not edit by hand; the narrative is in docs/accuracy.md).",
        "",
        f"Γ uniform on (1, {GAMMA_MAX:g}] (seed {s['seed']}), {s['n']} values; each runs "
        "`find_orbit(Γ)` (heyoka engine, 3000 transient impacts, periods ≤ 32 cycles) and `classify`, in a pool of "
        f"{s['workers']} worker processes with a wall-clock bound of {s['timeout_s']:g} s per Γ "
        "(a hung worker is killed and replaced).",
        "",
        "| outcome | count |",
        "|---|---|",
        f"| crashes (exception or dead worker) | {s['crashes']} |",
        f"| hangs (> {s['timeout_s']:g} s) | {s['hangs']} |",
        f"| completed | {s['completed']} |",
        f"| of which: periodic orbit (converged or marginal) | "
        f"{s['status'].get('converged', 0) + s['status'].get('marginal', 0)} |",
        f"| of which: unclassified (not converged: chaotic or period > 32) | {s['unclassified_not_converged']} |",
        f"| of which: engine run failed | {s['run_failed']} |",
        f"| of which: Newton failed | {s['newton_failed']} |",
        "",
        f"dynsys at commit {s['dynsys_commit']}. Wall time {s['wall_s']:.0f} s on {s['workers']} processes; per Γ median {s['task_seconds']['median']:.2f} s, "
        f"99th percentile {s['task_seconds']['p99']:.2f} s, max {s['task_seconds']['max']:.2f} s.",
        "",
        "## Cases",
        "",
        "| case | count |",
        "|---|---|",
    ]
    for k in ("I", "II", "III", "IV", "other"):
        lines.append(f"| {k} | {s['cases'].get(k, 0)} |")
    lines += ["", "## Signatures (period:pattern), most common first", "", "| signature | count |", "|---|---|"]
    for k, v in list(s["signatures"].items())[:40]:
        lines.append(f"| `{k}` | {v} |")
    if len(s["signatures"]) > 40:
        lines.append(f"| ({len(s['signatures']) - 40} more) | {sum(list(s['signatures'].values())[40:])} |")
    lines += ["", "Not-converged Γ per band of width 7 starting at 1: "
              + ", ".join(str(x) for x in s["not_converged_gamma_hist"]) + "."]
    if s["crash_examples"]:
        lines += ["", "## Crashes (first 5)", ""]
        for c in s["crash_examples"]:
            lines += [f"Γ = {c['gamma']!r}:", "", "```", c["traceback"].strip(), "```", ""]
    if s["hang_examples"]:
        lines += ["", "## Hangs", "", ", ".join(repr(g) for g in s["hang_examples"])]
    if s["run_failed_examples"]:
        lines += ["", "## Engine runs that failed (first 10)", ""]
        for g, m in s["run_failed_examples"]:
            lines.append(f"* Γ = {g!r}: {m}")
    lines.append("")
    with open(path, "w") as f:
        f.write("\n".join(lines))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=DEFAULT_N)
    ap.add_argument("--workers", type=int, default=DEFAULT_WORKERS)
    ap.add_argument("--seed", type=int, default=DEFAULT_SEED)
    ap.add_argument("--timeout", type=float, default=TASK_TIMEOUT)
    ap.add_argument("--no-write", action="store_true", help="do not write docs/gamma-fuzz.md")
    ap.add_argument("--json", default=None, help="also write every result to this JSON file (~1.5 MB for 10 000)")
    args = ap.parse_args(argv)
    gammas = sample_gammas(args.n, args.seed)
    print(f"fuzz: {args.n} Γ in (1, {GAMMA_MAX:g}], seed {args.seed}, {args.workers} workers, "
          f"timeout {args.timeout:g} s", flush=True)
    commit = _git_head()  # the workers import dynsys now: record the code they run
    t0 = time.perf_counter()
    results = run(gammas, args.workers, args.timeout)
    wall = time.perf_counter() - t0
    summary = summarize(results, wall, args, commit)
    print(json.dumps({k: summary[k] for k in ("crashes", "hangs", "completed", "status", "cases")}, indent=1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"summary": summary, "results": results}, f)
    if not args.no_write:
        write_markdown(summary, os.path.join(ROOT, "docs", "gamma-fuzz.md"))
    return 0 if summary["crashes"] == 0 and summary["hangs"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
