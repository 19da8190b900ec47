"""The HTML report of a scene run (dynsys.explore.report), checked in a real browser.

A small scene (written here, not the full paper scene, to keep the test fast) is
run through the command line; its report.html is opened in headless Chromium
(Debian's ``chromium``; tests/_browser.py drives it over the DevTools protocol)
at a phone and a desktop width.  Checked: no console errors, every image
decoded with a non-zero size, no request leaves the file, the page's text holds
the computed numbers (the located band-1 flip against its closed form
``period_doubling_gamma(1)``), the screenshots are not blank.  A tampered copy of
the report shows that each of these checks can fail.

Without chromium the browser tests are skipped, except under CI (CI=true),
where .ci/run installs it and its absence is a failure.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import re

import numpy as np
import pytest

from dynsys.cli import main
from dynsys.config.params import critical_gamma
from dynsys.explore import report as rp
from dynsys.explore import scenes as sc
from dynsys.explore.scenes import sections
from dynsys.orbits.bifurcation import period_doubling_gamma

from _browser import Browser, find_chromium

TITLE = 'report <b>test</b> & "Γ" <script>alert(1)</script>'

SCENE = f"""title = '{TITLE}'
[gamma]
min = 1.05
max = 5.0
resolution = 16
[run]
impacts = 20
transient = 150
[outputs.bifurcation]
resolution = 40
[outputs.classification]
[outputs.cascade]
bands = [1]
[outputs.family_graph]
bands = [1]
"""

PHONE = {"width": 390, "height": 844, "mobile": True, "scale": 2.0}
DESKTOP = {"width": 1280, "height": 900, "mobile": False, "scale": 1.0}

# Γ in the cascade table is printed with 12 decimals: rounding ≤ 5e-13, plus the
# located root's own error (ROOT_XTOL); the closed form is exact to rounding.
ROOT_TOL = 1e-14  # the located roots' documented brentq tolerance (docs/cascade.md), not the code's constant
SHOWN_GAMMA_TOL = 0.5e-12 + ROOT_TOL


def _chromium_or_skip():
    exe = find_chromium()
    if exe is None:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail("chromium is missing under CI: .ci/run must install it (apt-get install chromium)")
        pytest.skip("chromium not installed (apt-get install chromium); runs under CI")
    pytest.importorskip("websocket", reason="websocket-client (the `test` extra) drives chromium")
    return exe


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """Run the small scene through `dynsys scene`; return (out dir, stdout lines, SceneReport)."""
    d = tmp_path_factory.mktemp("report")
    scene = d / "small.toml"
    scene.write_text(SCENE, encoding="utf-8")
    out = d / "out"
    reports = []
    real_run = sc.Plan.run

    def spy(self, *a, **k):  # keep the SceneReport for the expected numbers
        r = real_run(self, *a, **k)
        reports.append(r)
        return r

    sc.Plan.run = spy
    buf = io.StringIO()
    try:
        with contextlib.redirect_stdout(buf):
            assert main(["scene", str(scene), "--out", str(out), "--workers", "1", "--no-progress"]) == 0
    finally:
        sc.Plan.run = real_run
    return out, buf.getvalue().splitlines(), reports[0]


@pytest.fixture(scope="module")
def pages(run):
    """The report loaded at phone and desktop width (one browser for both)."""
    exe = _chromium_or_skip()
    out, _, _ = run
    shots = {}
    with Browser(exe) as b:
        for name, vp in (("phone", PHONE), ("desktop", DESKTOP)):
            shots[name] = b.load(str(out / "report.html"), screenshot=str(out / f"screenshot-{name}.png"), **vp)
            shots[name]["cascade_rows"] = b.evaluate(
                "Array.from(document.querySelectorAll('#cascade-table tbody tr'))"
                ".map(tr => Array.from(tr.cells).map(td => td.innerText.trim()))")
            shots[name]["scripts"] = b.evaluate("document.querySelectorAll('script').length")
            shots[name]["h1"] = b.evaluate("document.querySelector('h1').textContent")
            shots[name]["toc"] = b.evaluate("document.querySelectorAll('nav.toc a').length")
        pdf = b.call("Page.printToPDF", printBackground=False)
        shots["pdf"] = pdf["data"]
    return shots


# ---------------------------------------------------------------------------
# without a browser
# ---------------------------------------------------------------------------


def test_report_written_and_named_first(run):
    out, lines, rep = run
    path = out / rp.REPORT_FILE
    assert path.is_file() and rep.report == str(path)
    assert lines[0] == f"report: {os.path.abspath(path)}"  # the first line names the report
    assert str(path) in rep.summary()


def test_report_is_self_contained_and_escaped(run):
    out, _, _ = run
    text = (out / rp.REPORT_FILE).read_text(encoding="utf-8")
    # nothing fetched: no external URL in any src/href, no script, no stylesheet link
    assert not re.search(r"""(src|href)\s*=\s*["'](https?:|//)""", text)
    assert "<script" not in text.lower().replace("&lt;script", "")
    assert "<link" not in text.lower()
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in text and "&lt;b&gt;test&lt;/b&gt;" in text
    # one PNG data URI per figure written
    pngs = sorted(p.name for p in out.iterdir() if p.suffix == ".png" and not p.name.startswith("screenshot"))
    assert text.count('src="data:image/png;base64,') == len(pngs) >= 3
    assert "@media print" in text and 'name="viewport"' in text


def test_report_provenance(run):
    import heyoka
    import numpy

    import dynsys

    out, _, rep = run
    text = (out / rp.REPORT_FILE).read_text(encoding="utf-8")
    for v in (dynsys.__version__, heyoka.__version__, numpy.__version__):
        assert f">{v}</td>" in text
    # the scene as given, escaped, and every executed node with its wall time
    import html

    assert html.escape(SCENE, quote=True) in text
    data = sections.report_data(sc.build_plan(sc.parse_scene(SCENE)), rep)
    assert [c["node"] for c in data["computations"]] == [sections._node_label(n) for n in rep.timings]
    assert [c["wall_s"] for c in data["computations"]] == list(rep.timings.values())
    # what the planner skipped: every kind not in the plan (no trajectories, energy, ...)
    skipped = {s["node"] for s in data["skipped"]}
    assert {"energy", "trajectories", "impacts", "return_map"} <= skipped
    assert not skipped & {n[0] for n in rep.timings}
    # SI and dimensionless: λ in units of g/ω²
    from dynsys.config.params import Drive

    d = Drive(gamma=2.0, frequency_hz=sc.parse_scene(SCENE).drive_kw["frequency_hz"])
    lam = sc.parse_scene(SCENE).grains.lam
    row = [r for r in data["parameters"] if r[1] == "λ"][0]
    assert row[2] == f"{lam:.6g} m" and float(row[3]) == pytest.approx(lam / d.length_scale_m, rel=1e-5)


SVG_SCENE = '[gamma]\nvalue = 4.2\n[outputs.return_map]\nimpacts = 20\ntransient = 10\nfile = "rm.svg"\n'


def test_no_toc_for_a_single_output(tmp_path):
    rep = sc.run_scene(sc.parse_scene(SVG_SCENE), str(tmp_path), workers=1, progress=False)
    page = (tmp_path / rp.REPORT_FILE).read_text(encoding="utf-8")
    assert '<nav class="toc"' not in page and page.count('src="data:image/svg+xml;base64,') == 1
    assert rep.report and "sweep" in page  # a skipped kind is listed


def test_svg_figure_decodes(tmp_path):
    exe = _chromium_or_skip()
    sc.run_scene(sc.parse_scene(SVG_SCENE), str(tmp_path), workers=1, progress=False)
    with Browser(exe) as b:
        page = b.load(str(tmp_path / rp.REPORT_FILE), **DESKTOP)
    assert _problems(page) == [] and len(page["images"]) == 1


def test_report_can_be_turned_off(tmp_path):
    text = "[gamma]\nvalue = 4.2\n[outputs.impacts]\nimpacts = 3\n"
    rep = sc.build_plan(sc.parse_scene(text)).run(str(tmp_path), workers=1, progress=False, report=False)
    assert rep.report == "" and not (tmp_path / rp.REPORT_FILE).exists()


# ---------------------------------------------------------------------------
# in the browser
# ---------------------------------------------------------------------------


def _problems(page) -> list[str]:
    """Everything the browser check rejects (shared by the real report and the tampered copy)."""
    bad = [f"error: {e}" for e in page["errors"]]
    bad += [f"request left the file: {u[:80]}" for u in page["requests"]
            if u != page["url"] and not u.startswith("data:")]
    bad += [f"failed: {f[:80]}" for f in page["failed"]]
    bad += [f"image not decoded: {i}" for i in page["images"]
            if not (i["complete"] and i["w"] > 0 and i["h"] > 0 and i["shown"] > 0)]
    return bad


def _not_blank(png: bytes, width_css: int, scale: float) -> tuple[float, int]:
    """(fraction of non-white pixels, number of distinct colours) of a screenshot."""
    from PIL import Image

    im = Image.open(io.BytesIO(png)).convert("RGB")
    assert im.size[0] == round(width_css * scale)
    px = np.asarray(im.resize((im.size[0] // 4, im.size[1] // 4))).reshape(-1, 3)
    ink = float((px.min(axis=1) < 235).mean())
    return ink, len(np.unique(px, axis=0))


@pytest.mark.parametrize("name", ["phone", "desktop"])
def test_browser_renders_cleanly(pages, run, name):
    page = pages[name]
    assert _problems(page) == []
    out, _, _ = run
    pngs = [p for p in out.iterdir() if p.suffix == ".png" and not p.name.startswith("screenshot")]
    assert len(page["images"]) == len(pngs)
    # no page-wide sideways scrolling: wide tables and figures scroll inside their own boxes
    assert page["scroll_width"] <= page["viewport_width"]
    vp = PHONE if name == "phone" else DESKTOP
    ink, colours = _not_blank(page["screenshot"], vp["width"], vp["scale"])
    assert ink > 0.02 and colours > 50, (ink, colours)
    assert page["scripts"] == 0 and page["h1"] == TITLE  # the title shown as text, not markup
    assert page["toc"] >= 4  # four outputs: a table of contents


@pytest.mark.parametrize("name", ["phone", "desktop"])
def test_page_text_holds_the_computed_numbers(pages, run, name):
    page = pages[name]
    _, _, rep = run
    # the located band-1 flip as the page shows it, against the closed form sqrt(π² + 4)
    flips = [r for r in page["cascade_rows"] if r[0] == "1" and r[2] == "period-doubling"]
    assert len(flips) == 1
    shown = float(flips[0][1])
    assert abs(shown - period_doubling_gamma(1)) <= SHOWN_GAMMA_TOL
    # and it is the point the run located (not a copy of the closed form)
    table = rep.results[("cascades", (1,))][1]
    located = [p.gamma for p in table.points if p.kind == "period-doubling"]
    assert flips[0][1] == f"{located[0]:.12f}"
    # the closed-form column and the difference shown beside it
    assert float(flips[0][5]) == pytest.approx(period_doubling_gamma(1), abs=0.5e-12)
    assert abs(float(flips[0][6])) <= 2 * ROOT_TOL
    # the Case table's computed paper ranges: Γc1 = sqrt(π² + 1) (Eq. (2) with one period of flight)
    assert f"(1.0000, {critical_gamma(1):.4f})" in page["text"]
    assert f"{math.sqrt(math.pi ** 2 + 1):.4f}" in page["text"]


def test_printable(pages):
    import base64

    pdf = base64.b64decode(pages["pdf"])
    assert pdf[:5] == b"%PDF-" and len(pdf) > 50_000  # the figures are printed too


def test_checks_can_fail(run, tmp_path):
    """A tampered copy (external image, broken image, console error, no CSP) trips every check."""
    exe = _chromium_or_skip()
    out, _, _ = run
    text = (out / rp.REPORT_FILE).read_text(encoding="utf-8")
    text = re.sub(r'<meta http-equiv="Content-Security-Policy"[^>]*>', "", text)
    # loopback port 9 (discard): refused at once, nothing leaves the machine
    text = text.replace("</main>", '<img src="http://127.0.0.1:9/x.png" alt="external">'
                                   '<img src="data:image/png;base64,AAAA" alt="broken">'
                                   '<script>console.error("tampered")</script></main>')
    bad = tmp_path / "tampered.html"
    bad.write_text(text, encoding="utf-8")
    with Browser(exe) as b:
        page = b.load(str(bad), **DESKTOP)
    problems = "\n".join(_problems(page))
    assert "error: console: tampered" in problems
    assert "request left the file: http://127.0.0.1:9/x.png" in problems
    assert problems.count("image not decoded") == 2


def test_paper_command_names_the_report_first(tmp_path, monkeypatch, capsys):
    # `dynsys paper` runs the embedded scene; a small stand-in keeps this fast (same code path)
    monkeypatch.setattr(sc, "default_scene_text", lambda: SVG_SCENE)
    out = tmp_path / "paper"
    assert main(["paper", "--out", str(out), "--workers", "1", "--no-progress"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first == f"report: {os.path.abspath(out / rp.REPORT_FILE)}" and (out / rp.REPORT_FILE).is_file()
