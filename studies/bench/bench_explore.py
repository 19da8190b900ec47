"""Benchmark of the explorer (issue 28): click-to-census and click-to-basin, warm, against the command line.

In one run, interleaved point by point (the shared machine's speed changes within minutes):

* **the page** (headless Chromium, tests/_browser.py): a real mouse click on the chart at a new
  (Γ, r) each time; the page's own clocks (``performance.now()``) from the click to the census
  panel drawn (``censusMs``), to the orbits drawn (``orbitsMs``: every attractor's trajectory
  records) and to the basin image decoded (``basinMs``); two pages: one asks for the census and
  the basin image at once (the default), one for the image once the census has come
  (``?order=after``, keys ``page_after_*``);
* **the API** as a script would call it: the same requests the page sends for one click — the
  census, every attractor's trajectory, the 64² basin image (record and PNG) — at once from two
  threads, each point new (no record served from memory);
* **the baseline**: the command line equivalents as whole processes (``dynsys attractors --gamma G
  --restitution R --json`` and ``dynsys basins --gamma G --restitution R --resolution 64 --workers 1
  --json``, the page's two records), warm numba cache.

Each computed answer's ``Server-Timing`` header (queue, run, and the worker's CPU time over all
its threads) is kept too (``*_queue_s``, ``*_run_s``, ``*_cpu_s``): the CPU seconds a click costs
do not depend on the machine's load, the wall seconds do.

Targets (issue 28): census and orbits ≤ 1 s, the 64² basin ≤ 2 s on 2 cores, warm.  Prints one
JSON object (``--json FILE`` writes it) with the machine's load before and after.
The niceness the benchmark ran at (everything it starts inherits it) is kept as ``nice``.
Run: ``python studies/bench/bench_explore.py [--points N] [--json FILE]``; ``--table A.json [B.json]``
prints the medians of saved runs as the markdown table of docs/explore.md.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "tests"))

from _explorer import Server, env, get  # noqa: E402


def _load() -> list:
    return [round(x, 2) for x in os.getloadavg()]


def _points(n: int) -> list:
    """(Γ, r) inside the chart's coexistence region, distinct: no answer comes from memory."""
    out = []
    for k in range(n):
        out.append((round(1.52 + 0.02 * k, 2), 0.5 if k % 2 == 0 else 0.45))
    return out


def _timing(hdr) -> dict:
    """The answer's Server-Timing (s): queue, run, cpu (the worker's CPU, every thread); {} when not computed."""
    st = hdr.get("Server-Timing") if hdr is not None else None
    if not st:
        return {}
    return {p.split(";dur=")[0].strip(): float(p.split(";dur=")[1]) / 1e3 for p in st.split(",")}


def api_click(url: str, gamma: float, r: float) -> dict:
    """The requests of one click, as the page sends them (census then its trajectories; the basins at once)."""
    t0 = time.perf_counter()
    out = {}

    def census():
        st, rec, hdr = get(url + "api/attractors", {"gamma": gamma, "restitution": r},
                           headers={"X-Dynsys-Session": "bench", "X-Dynsys-Slot": "census"})
        assert st == 200, rec
        out["census_s"] = time.perf_counter() - t0
        out.update({f"census_{k}_s": v for k, v in _timing(hdr).items()})
        ths = []
        for k, a in enumerate(rec["attractors"]):
            rep = a["representative"]
            for cloud in ((False,) if a.get("orbit") else (True, False)):
                n = 300 if cloud else (min(400, max(8, 3 * len(a["orbit"]["pattern"]))) if a.get("orbit") else 40)
                q = {"gamma": gamma, "restitution": r, "start_phase": rep["phase"], "start_velocity": rep["velocity"],
                     "start_height": rep["height"], "transient": rec["n_steps"], "impacts": n,
                     "samples": 1 if cloud else 48}
                slot = f"{'cloud' if cloud else 'trajectory'}-{k}"
                ths.append(threading.Thread(target=lambda q=q, slot=slot: cpus.append(_timing(get(
                    url + "api/trajectory", q, headers={"X-Dynsys-Session": "bench", "X-Dynsys-Slot": slot})[2]))))
        cpus: list = []
        for t in ths:
            t.start()
        for t in ths:
            t.join()
        out["orbits_cpu_s"] = sum(c.get("cpu", 0.0) for c in cpus)
        out["census_orbits_s"] = time.perf_counter() - t0
        out["attractors"] = len(rec["attractors"])

    def basins():
        q = {"gamma": gamma, "restitution": r, "resolution": 64, "workers": 1, "max_seconds": 20}
        st, rec, hdr = get(url + "api/basins", q, headers={"X-Dynsys-Session": "bench", "X-Dynsys-Slot": "basins"})
        st2, png, _ = get(url + "api/basins.png", q)
        out["basin_s"] = time.perf_counter() - t0
        out.update({f"basin_{k}_s": v for k, v in _timing(hdr).items()})
        out["basin_status"] = rec.get("status") if isinstance(rec, dict) else st
        assert st == st2 == 200 and png[:4] == b"\x89PNG", (st, st2)

    ths = [threading.Thread(target=census), threading.Thread(target=basins)]
    for t in ths:
        t.start()
    for t in ths:
        t.join()
    return out


def cli_times(gamma: float, r: float) -> dict:
    """The command line equivalents as whole processes (interpreter start and numba cache load included)."""
    e = env()
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "dynsys", "attractors", "--gamma", str(gamma), "--restitution", str(r),
                    "--json"], env=e, capture_output=True, check=True, cwd=ROOT)
    t1 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "dynsys", "basins", "--gamma", str(gamma), "--restitution", str(r),
                    "--resolution", "64", "--workers", "1", "--json"], env=e, capture_output=True, check=True,
                   cwd=ROOT)
    t2 = time.perf_counter()
    return {"cli_census_s": t1 - t0, "cli_basin_s": t2 - t1}


def page_click(b, gamma: float, r: float) -> dict:
    """A real click on the chart; the page's own clocks."""
    b.evaluate("explore.censusMs = undefined; explore.basinMs = undefined; explore.orbitsDrawn = undefined; "
               "performance.clearResourceTimings(); performance.setResourceTimingBufferSize(2000)")
    p = b.evaluate(f"explore.chartPixel({gamma}, {r})")
    b.click(p["x"], p["y"])
    pick = b.wait_for("explore.pick && [explore.pick.gamma, explore.pick.restitution]", 20)
    census_ms = b.wait_for("explore.censusMs", 120)
    b.wait_for("explore.census && explore.orbitsDrawn === explore.seq", 120)
    orbits_s = b.evaluate("explore.orbitsMs") / 1000.0
    basin_ms = b.wait_for("explore.basinMs", 120)
    out = {"picked": pick, "page_census_s": census_ms / 1000.0, "page_census_orbits_s": orbits_s,
           "page_basin_s": basin_ms / 1000.0, "page_basin_status": b.evaluate("explore.basins.status")}
    # the census's and the basin record's Server-Timing as the page received them (the worker's CPU s)
    for name, key in (("/api/attractors?", "page_census"), ("/api/basins?", "page_basin")):
        t = b.evaluate("(() => { const e = performance.getEntriesByType('resource').filter(x => x.name.includes("
                       f"{name!r})).pop(); return e ? Object.fromEntries(e.serverTiming.map(t => [t.name, "
                       "t.duration / 1000])) : null; })()")
        out.update({f"{key}_{k}_s": v for k, v in (t or {}).items()})
    return out


TABLE_ROWS = (
    ("click → census panel drawn, the page", "page_census_s"),
    ("click → census panel drawn, the page asking for the basins after the census", "page_after_census_s"),
    ("census record, a script (`/api/attractors`)", "census_s"),
    ("`dynsys attractors --json` (a whole process: the baseline)", "cli_census_s"),
    ("click → census and orbits drawn, the page", "page_census_orbits_s"),
    ("click → census and orbits drawn, basins after the census", "page_after_census_orbits_s"),
    ("census and its trajectories, a script", "census_orbits_s"),
    ("click → 64² basin image decoded, the page", "page_basin_s"),
    ("click → 64² basin image decoded, basins after the census", "page_after_basin_s"),
    ("64² basin record and PNG, a script (`/api/basins`)", "basin_s"),
    ("`dynsys basins --resolution 64 --json` (a whole process: the baseline)", "cli_basin_s"),
    ("CPU of the census's worker (Server-Timing)", "census_cpu_s"),
    ("CPU of the orbits' trajectories (Server-Timing, summed)", "orbits_cpu_s"),
    ("CPU of the 64² basin record's worker (Server-Timing)", "basin_cpu_s"),
)


def table(results: list) -> str:
    """A markdown table of the medians of one or more runs (one column each, with its niceness and load)."""
    head = ["median over the points (s)"]
    for r in results:
        n = len(r["points"])
        head.append(f"nice {r.get('nice', 0)}, {n} points, load {r['load_before'][0]:.1f} → {r['load_after'][0]:.1f}")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label, key in TABLE_ROWS:
        cells = [f"{r['median'][key]:.2f}" if key in r["median"] else "–" for r in results]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    ratio = [f"{r['ratios']['cli_census_over_api_census']:.1f}× / {r['ratios']['cli_basin_over_api_basin']:.1f}×"
             for r in results]
    lines.append("| command line over the warm server: census / basins | " + " | ".join(ratio) + " |")
    return "\n".join(lines)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=6)
    ap.add_argument("--json", default=None)
    ap.add_argument("--no-browser", action="store_true")
    ap.add_argument("--table", nargs="+", metavar="JSON", help="print the markdown table of these runs' results")
    a = ap.parse_args(argv)
    if a.table:
        runs = []
        for path in a.table:
            with open(path, encoding="utf-8") as f:
                runs.append(json.load(f))
        print(table(runs))
        return {}
    result = {"load_before": _load(), "cores": len(os.sched_getaffinity(0)), "nice": os.nice(0), "points": []}
    with tempfile.TemporaryDirectory() as cache:
        s = Server(cache, "--port", "0", "--workers", "2")
        try:
            t0 = time.perf_counter()
            st = s.wait_ready()
            result["warm_up_s"] = time.perf_counter() - t0
            result["worker_warm_up"] = [w["info"] for w in st["pool"]["workers"]]
            get(s.url + "api/chart")  # computed once (kept on disk), as the page's first request
            api_click(s.url, 1.6, 0.5)  # every path warm once
            browsers = {}
            if not a.no_browser:
                from _browser import Browser, find_chromium

                exe = find_chromium()
                for order in (("parallel", "after") if exe else ()):
                    b = Browser(exe).__enter__()
                    browsers[order] = b
                    b.navigate(s.url + f"?order={order}", width=1400, height=1150)
                    b.wait_for("window.explore && window.explore.chart && "
                               "document.querySelector('#chart-plot .nsewdrag')", 300)
                    page_click(b, 1.6, 0.45)
            try:
                for k, (g, r) in enumerate(_points(a.points)):
                    row = {"gamma": g, "restitution": r, **cli_times(g, r)}
                    row.update(api_click(s.url, g, r + 0.01))  # a point of its own (no memory hit)
                    for order, b in browsers.items():
                        # each page its own point too (0.02 apart in r): no answer comes from memory
                        got = page_click(b, g, r if order == "parallel" else r - 0.02)
                        row.update({(key if order == "parallel" else key.replace("page_", "page_after_")): v
                                    for key, v in got.items()})
                    result["points"].append(row)
                    print(json.dumps(row), file=sys.stderr)
            finally:
                for b in browsers.values():
                    b.__exit__(None, None, None)
        finally:
            result["server_exit"] = s.stop()
    result["load_after"] = _load()
    keys = sorted({k for p in result["points"] for k in p if k.endswith("_s")})
    result["median"] = {k: statistics.median(p[k] for p in result["points"] if k in p) for k in keys}
    m = result["median"]
    result["ratios"] = {"cli_census_over_api_census": m["cli_census_s"] / m["census_s"],
                        "cli_basin_over_api_basin": m["cli_basin_s"] / m["basin_s"]}
    # the cores the census's worker had (its threads' CPU seconds over its run's wall seconds; 2 at most)
    result["census_cores_used"] = statistics.median(p["census_cpu_s"] / p["census_run_s"]
                                                   for p in result["points"] if p.get("census_run_s"))
    result["targets"] = {order: {"census_and_orbits_le_1s": m[f"{p}census_orbits_s"] <= 1.0,
                                 "basin_le_2s": m[f"{p}basin_s"] <= 2.0}
                         for order, p in (("api", ""), ("page", "page_"), ("page_after", "page_after_"))
                         if f"{p}basin_s" in m}
    text = json.dumps(result, indent=1)
    print(text)
    if a.json:
        with open(a.json, "w", encoding="utf-8") as f:
            f.write(text + "\n")
    return result


if __name__ == "__main__":
    main()
