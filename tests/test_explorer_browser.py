"""The explorer's page in a real Chromium (issue 28 acceptance), driven over the DevTools protocol.

``dynsys explore --port P`` is started as a person would start it, its page loaded in headless
Chromium (tests/_browser.py), and the chart clicked with real mouse events at (Γ, r) = (1.6, 0.5):
the census panel must list 2T:II and the chaotic attractor with the fractions that
``dynsys attractors --gamma 1.6 --restitution 0.5 --json`` prints for the same starts (to 1e-12),
the orbit panels must draw, the basin image must decode at the asked size, hovering a pixel must
name its attractor and clicking it must draw that start's run; no console error and no failed
request on the way.  Screenshots go to ``$DYNSYS_EXPLORE_SCREENSHOTS`` when set (docs/figures is
made this way), else to the test's temporary folder.

Without chromium the test is skipped, except under CI (CI=true), where it fails.
"""

from __future__ import annotations

import json
import os
import pathlib

import pytest

from _explorer import Server, cli, extra_or_skip

from _browser import Browser, find_chromium

GAMMA, R = 1.6, 0.5


def _chromium_or_skip():
    exe = find_chromium()
    if exe is None:
        if os.environ.get("CI") == "true":
            pytest.fail("chromium is missing under CI: .ci/run must install it (apt-get install chromium)")
        pytest.skip("chromium not installed (apt-get install chromium); runs under CI")
    pytest.importorskip("websocket", reason="websocket-client (the `test` extra) drives chromium")
    return exe


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    extra_or_skip()
    exe = _chromium_or_skip()
    s = Server(tmp_path_factory.mktemp("explore-cache"), "--port", "0", "--workers", "2")
    try:
        with Browser(exe) as b:
            b.navigate(s.url, width=1400, height=1150)
            yield s, b
    finally:
        assert s.stop() == 130


def _shots(tmp_path) -> pathlib.Path:
    d = os.environ.get("DYNSYS_EXPLORE_SCREENSHOTS")
    p = pathlib.Path(d) if d else tmp_path
    p.mkdir(parents=True, exist_ok=True)
    return p


def test_click_on_the_chart_shows_the_census_orbits_and_basins(page, tmp_path):
    s, b = page
    shots = _shots(tmp_path)
    # the workers warm up (compiling the analysis step on a cold cache), then the chart is computed once
    b.wait_for("window.explore && window.explore.chart && document.querySelector('#chart-plot .nsewdrag')", 600)
    text = b.evaluate("document.getElementById('server-status').textContent")
    assert "ready" in text or "starting" in text
    p = b.evaluate(f"explore.chartPixel({GAMMA}, {R})")
    b.click(p["x"], p["y"])
    # the click picks the point (snapped to what a pixel can mean: exactly 1.6, 0.5)
    assert b.wait_for("explore.pick && JSON.stringify(explore.pick)", 10) == json.dumps({"gamma": GAMMA, "restitution": R},
                                                                                       separators=(",", ":"))
    rows = json.loads(b.wait_for(
        "document.querySelectorAll('#census-table tbody tr[data-signature]').length && JSON.stringify("
        "Array.from(document.querySelectorAll('#census-table tbody tr[data-signature]')).map("
        "r => [r.dataset.signature, r.dataset.fraction]))", 120))
    r = cli("attractors", "--gamma", str(GAMMA), "--restitution", str(R), "--json")
    want = json.loads(r.stdout)
    assert want["status"] == "completed"
    page_census = b.evaluate("JSON.stringify(explore.census.starts)")
    assert json.loads(page_census) == want["starts"]  # the same starts
    got = {sig: float(f) for sig, f in rows}
    ref = {a["signature"]: a["fraction"] for a in want["attractors"]}
    assert "2T:II" in got and "chaotic" in got
    assert set(got) == set(ref)
    for sig in ref:
        assert abs(got[sig] - ref[sig]) <= 1e-12, (sig, got[sig], ref[sig])
    panel = b.evaluate("document.getElementById('census-panel').innerText")
    assert "2T:II" in panel and "chaotic" in panel and "engine: kernel" in panel and "restitution r = 0.5" in panel
    # the orbit panels draw: every attractor in the (phase, w) plane, the selected one's height over the plate
    b.wait_for("document.querySelectorAll('#orbit-plane .scatterlayer .trace, #orbit-plane .gl-container canvas')"
               ".length >= 2 && Object.keys(explore.trajectories).length === explore.census.attractors.length", 60)
    b.wait_for("document.querySelectorAll('#height-plot .scatterlayer .trace path.js-line').length >= 2", 60)
    n_points = b.evaluate("document.querySelectorAll('#orbit-plane .scatterlayer .point').length")
    assert n_points >= 2
    # the basin image decodes with the asked size
    b.wait_for("explore.basins && explore.basinMs !== undefined", 120)
    imgs = [i for i in b.images() if "basins.png" in i["src"]]
    assert len(imgs) == 1 and imgs[0]["complete"] and (imgs[0]["w"], imgs[0]["h"]) == (64, 64), imgs
    # the branch of the selected orbit, with the picked Γ as its cursor
    b.wait_for("document.getElementById('branch-source').textContent.includes('branch')", 120)
    assert b.evaluate("document.querySelectorAll('#branch-plot .scatterlayer .trace').length") >= 1
    # hover a basin pixel: its attractor is named; click it: that start's run is drawn
    box = b.evaluate("(() => { const r = document.getElementById('basin-image').getBoundingClientRect();"
                     " return {x: r.left + 0.3 * r.width, y: r.top + 0.6 * r.height}; })()")
    b.move(box["x"], box["y"])
    hover = b.wait_for("document.getElementById('basin-hover').textContent", 10)
    assert any(sig in hover for sig in list(ref) + ["unresolved"]), hover
    b.click(box["x"], box["y"])
    b.wait_for("explore.start && explore.start.run && "
               "document.getElementById('height-title').textContent.includes('clicked start')", 60)
    assert b.evaluate("explore.start.run.engine") == "kernel"
    b.screenshot(str(shots / "explore-page.png"))
    # copy as Python: the box shows the call that reproduces the census
    b.evaluate("document.querySelector('#census-panel button.copy').click()")
    code = b.wait_for("!document.getElementById('python-box').hidden && "
                      "document.getElementById('python-code').textContent", 20)
    assert "dynsys.attractors(1.6" in code and "restitution=0.5" in code
    b.screenshot(str(shots / "explore-python.png"))
    errors, requests, failed = b.collect()
    assert not errors, errors
    assert not failed, failed
    assert all(u.startswith(s.url) or u.startswith("data:") or u == "about:blank" for u in requests), \
        [u for u in requests if not u.startswith(s.url)]  # nothing from the internet


def test_a_drag_follows_the_mouse_and_the_release_picks(page):
    s, b = page
    b.wait_for("window.explore && window.explore.chart && document.querySelector('#chart-plot .nsewdrag')", 600)
    a, z = b.evaluate("explore.chartPixel(1.5, 0.4)"), b.evaluate("explore.chartPixel(1.7, 0.45)")
    path = [(a["x"] + (z["x"] - a["x"]) * k / 8, a["y"] + (z["y"] - a["y"]) * k / 8) for k in range(9)]
    n0 = len(b.collect()[1])
    b.drag(path)
    b.wait_for("explore.pick && explore.pick.gamma === 1.7 && explore.pick.restitution === 0.45", 10)
    b.wait_for("explore.census && explore.census.gamma === 1.7 && explore.census.effects.restitution === 0.45", 120)
    errors, requests, failed = b.collect()
    censuses = [u for u in requests[n0:] if "/api/attractors?" in u]
    assert len(censuses) >= 3, censuses  # the census followed the mouse on the way
    assert not errors, errors
    # requests the page itself gave up (a newer point superseded them) are the only ones not answered
    assert all("ERR_ABORTED" in f for f in failed), failed


@pytest.mark.slow
def test_the_basin_image_refines_to_256(page):
    s, b = page
    b.wait_for("explore.basins && explore.basins.shape[0] === 64", 300)
    b.evaluate("document.getElementById('refine').click()")
    b.wait_for("explore.basins && explore.basins.shape[0] === 256 && "
               "document.getElementById('basin-image').naturalWidth === 256", 300)
    imgs = [i for i in b.images() if "basins.png" in i["src"]]
    assert (imgs[0]["w"], imgs[0]["h"]) == (256, 256)
