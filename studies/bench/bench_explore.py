"""Benchmark of the explorer (issue 28): click-to-census and click-to-basin, warm, against the command line.

In one run, interleaved point by point (the shared machine's speed changes within minutes):

* **the page** (headless Chromium, tests/_browser.py): a real mouse click on the chart at a new
  (Γ, r) each time; the page's own clocks (``performance.now()``) from the click to the census
  panel drawn (``censusMs``: the census record received and drawn) and to the basin image decoded
  (``basinMs``); and the orbits (every attractor's trajectory record) drawn;
* **the API** as a script would call it: the same requests the page sends for one click — the
  census, every attractor's trajectory, the 64² basin image (record and PNG) — at once from two
  threads, each point new (no record served from memory);
* **the baseline**: the command line equivalents as whole processes (``dynsys attractors --gamma G
  --restitution R --json``, and the basin image of ``dynsys.basins`` at 64² as ``python -c``, the
  stand-in until ``dynsys basins`` exists), warm numba cache.

Targets (issue 28): census and orbits ≤ 1 s, the 64² basin ≤ 2 s on 2 cores, warm.  Prints one
JSON object (``--json FILE`` writes it) with the machine's load before and after.
Run: ``python studies/bench/bench_explore.py [--points N] [--json FILE]``.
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


def api_click(url: str, gamma: float, r: float) -> dict:
    """The requests of one click, as the page sends them (census then its trajectories; the basins at once)."""
    t0 = time.perf_counter()
    out = {}

    def census():
        st, rec, _ = get(url + "api/attractors", {"gamma": gamma, "restitution": r},
                         headers={"X-Dynsys-Session": "bench", "X-Dynsys-Slot": "census"})
        assert st == 200, rec
        out["census_s"] = time.perf_counter() - t0
        ths = []
        for k, a in enumerate(rec["attractors"]):
            rep = a["representative"]
            q = {"gamma": gamma, "restitution": r, "start_phase": rep["phase"], "start_velocity": rep["velocity"],
                 "start_height": rep["height"], "transient": rec["n_steps"], "samples": 48,
                 "impacts": min(400, max(8, 3 * len(a["orbit"]["pattern"]))) if a.get("orbit") else 300}
            ths.append(threading.Thread(target=get, args=(url + "api/trajectory", q),
                                        kwargs={"headers": {"X-Dynsys-Session": "bench",
                                                            "X-Dynsys-Slot": f"trajectory-{k}"}}))
        for t in ths:
            t.start()
        for t in ths:
            t.join()
        out["census_orbits_s"] = time.perf_counter() - t0
        out["attractors"] = len(rec["attractors"])

    def basins():
        q = {"gamma": gamma, "restitution": r, "resolution": 64, "workers": 1, "max_seconds": 20}
        st, rec, _ = get(url + "api/basins", q, headers={"X-Dynsys-Session": "bench", "X-Dynsys-Slot": "basins"})
        assert st == 200 and rec["status"] == "completed", rec.get("message") if isinstance(rec, dict) else rec
        st, png, _ = get(url + "api/basins.png", q)
        assert st == 200 and png[:4] == b"\x89PNG"
        out["basin_s"] = time.perf_counter() - t0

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
    code = (f"import dynsys; from dynsys.config.effects import Effects; "
            f"img = dynsys.basins({gamma!r}, effects=Effects(restitution={r!r}), resolution=64, workers=1); "
            f"assert img.status == 'completed'")
    subprocess.run([sys.executable, "-c", code], env=e, capture_output=True, check=True, cwd=ROOT)
    t2 = time.perf_counter()
    return {"cli_census_s": t1 - t0, "cli_basin_s": t2 - t1}


def page_click(b, gamma: float, r: float) -> dict:
    """A real click on the chart; the page's own clocks."""
    b.evaluate("explore.censusMs = undefined; explore.basinMs = undefined; explore.trajectories = {}")
    p = b.evaluate(f"explore.chartPixel({gamma}, {r})")
    b.click(p["x"], p["y"])
    pick = b.wait_for("explore.pick && [explore.pick.gamma, explore.pick.restitution]", 20)
    t0 = time.perf_counter()
    census_ms = b.wait_for("explore.censusMs", 120)
    b.wait_for("explore.census && Object.keys(explore.trajectories).length === explore.census.attractors.length", 120)
    orbits_s = time.perf_counter() - t0 + census_ms / 1000.0  # approximately: polled every 0.1 s
    basin_ms = b.wait_for("explore.basinMs", 120)
    return {"picked": pick, "page_census_s": census_ms / 1000.0, "page_census_orbits_s": orbits_s,
            "page_basin_s": basin_ms / 1000.0}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=6)
    ap.add_argument("--json", default=None)
    ap.add_argument("--no-browser", action="store_true")
    a = ap.parse_args(argv)
    result = {"load_before": _load(), "cores": len(os.sched_getaffinity(0)), "points": []}
    with tempfile.TemporaryDirectory() as cache:
        s = Server(cache, "--port", "0", "--workers", "2")
        try:
            t0 = time.perf_counter()
            st = s.wait_ready()
            result["warm_up_s"] = time.perf_counter() - t0
            result["worker_warm_up"] = [w["info"] for w in st["pool"]["workers"]]
            get(s.url + "api/chart")  # computed once (kept on disk), as the page's first request
            api_click(s.url, 1.6, 0.5)  # every path warm once
            browser = None
            if not a.no_browser:
                from _browser import Browser, find_chromium

                exe = find_chromium()
                if exe:
                    browser = Browser(exe).__enter__()
                    browser.navigate(s.url, width=1400, height=1150)
                    browser.wait_for("window.explore && window.explore.chart && "
                                     "document.querySelector('#chart-plot .nsewdrag')", 300)
                    page_click(browser, 1.6, 0.45)
            try:
                for k, (g, r) in enumerate(_points(a.points)):
                    row = {"gamma": g, "restitution": r, **cli_times(g, r)}
                    row.update(api_click(s.url, g, r + 0.01))  # a point of its own (no memory hit)
                    if browser is not None:
                        row.update(page_click(browser, g, r))
                    result["points"].append(row)
                    print(json.dumps(row), file=sys.stderr)
            finally:
                if browser is not None:
                    browser.__exit__(None, None, None)
        finally:
            result["server_exit"] = s.stop()
    result["load_after"] = _load()
    keys = [k for k in result["points"][0] if k.endswith("_s")]
    result["median"] = {k: statistics.median(p[k] for p in result["points"]) for k in keys}
    m = result["median"]
    result["ratios"] = {"cli_census_over_api_census": m["cli_census_s"] / m["census_s"],
                        "cli_basin_over_api_basin": m["cli_basin_s"] / m["basin_s"]}
    result["targets"] = {"census_and_orbits_le_1s": m.get("page_census_orbits_s", m["census_orbits_s"]) <= 1.0,
                         "basin_le_2s": m.get("page_basin_s", m["basin_s"]) <= 2.0}
    text = json.dumps(result, indent=1)
    print(text)
    if a.json:
        with open(a.json, "w", encoding="utf-8") as f:
            f.write(text + "\n")
    return result


if __name__ == "__main__":
    main()
