"""The HTML report of a scene run: one self-contained file a person opens.

:meth:`dynsys.explore.scenes.Plan.run` ends by writing ``report.html`` beside
the other outputs.  The file needs no network and no other file: the figures
are embedded as PNG data URIs, the styles are inline, and there is no script.
It holds, per requested output, its figures and tables (the Case I-IV table
with the paper's ranges beside the computed ones, the cascade table with the
closed forms beside the located points, the orbit-family graph), then the
provenance of the run: package versions, the scene as given, the parameters
in SI and in the dimensionless units of the model (phase ωt in rad, lengths
g/ω², velocities g/ω), the engine and accuracy preset and the wall time of
every computation, and what the planner skipped.

Two steps, so that the writing can be made atomic elsewhere:
:func:`dynsys.explore.scenes.sections.report_data` collects everything into a plain dict
(numbers, strings, the figures' bytes; each output kind's module makes its own tables),
:func:`write_report` renders and writes it.  This module renders only: it imports nothing
of the scenes (which import it), so there is no import circle.  Every piece
of text is escaped with ``html.escape``.  ``docs/report.md`` describes the
page.
"""

from __future__ import annotations

import base64
import html
import importlib
import os
import platform
import struct

__all__ = ["REPORT_FILE", "render_report", "write_report"]

REPORT_FILE = "report.html"
"""Name of the report in the output folder."""

TOC_MIN_OUTPUTS = 3
"""A table of contents is shown when the scene requests at least this many outputs."""

_VERSIONS = ("dynsys", "heyoka", "numpy", "scipy", "networkx", "matplotlib")


# -----------------------------------------------------------------------------
# collecting
# -----------------------------------------------------------------------------


def _versions() -> dict:
    """Versions of the libraries, from their installed metadata (importing them to read
    ``__version__`` costs ~1 s for matplotlib and heyoka, which a run stopped by its
    budget cannot afford); a module found only on the path falls back to the import."""
    from importlib import metadata

    from dynsys._version import __version__

    out = {"python": platform.python_version(), "dynsys": __version__}  # the code that ran, not the installed one
    for name in _VERSIONS:
        if name in out:
            continue
        try:
            out[name] = metadata.version(name)
            continue
        except metadata.PackageNotFoundError:
            pass
        try:
            mod = importlib.import_module(name)
            out[name] = str(getattr(mod, "__version__", "unknown"))
        except ImportError:
            out[name] = "not installed"
    return out


_IMAGE_TYPES = {".png": "image/png", ".svg": "image/svg+xml"}
"""Figure files embedded as data URIs (a PDF figure is linked, not embedded)."""


def _png_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) in pixels from a PNG's IHDR chunk, None if not a PNG."""
    if len(data) >= 24 and data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR":
        return struct.unpack(">II", data[16:24])
    return None


# -----------------------------------------------------------------------------
# rendering
# -----------------------------------------------------------------------------

_CSS = """
:root { --fg: #1b1f24; --muted: #57606a; --line: #d0d7de; --bg-alt: #f6f8fa; --accent: #0b5cad; }
* { box-sizing: border-box; }
html { -webkit-text-size-adjust: 100%; }
body { margin: 0; color: var(--fg); background: #fff; line-height: 1.5;
       font: 16px/1.5 system-ui, -apple-system, "Segoe UI", Roboto, "Noto Sans", "DejaVu Sans", sans-serif; }
main { max-width: 64rem; margin: 0 auto; padding: 1rem 1rem 3rem; }
header { border-bottom: 1px solid var(--line); margin-bottom: 1rem; }
h1 { font-size: 1.5rem; line-height: 1.25; margin: 0.5rem 0; }
h2 { font-size: 1.25rem; margin: 2rem 0 0.5rem; padding-top: 0.5rem; border-top: 1px solid var(--line); }
h3 { font-size: 1.05rem; margin: 1.25rem 0 0.4rem; }
p.meta, .note, figcaption, p.tcap { color: var(--muted); font-size: 0.9rem; }
.phone-only { display: none; }
a { color: var(--accent); }
nav.toc { background: var(--bg-alt); border: 1px solid var(--line); border-radius: 6px; padding: 0.5rem 1rem; }
nav.toc ol { margin: 0.25rem 0; padding-left: 1.25rem; columns: 2 16rem; }
figure { margin: 1rem 0; }
.figbox { overflow-x: auto; -webkit-overflow-scrolling: touch; }
figure img { display: block; max-width: 100%; height: auto; border: 1px solid var(--line); background: #fff; }
.scroll { overflow-x: auto; -webkit-overflow-scrolling: touch; margin: 0.5rem 0 1rem; }
table { border-collapse: collapse; font-size: 0.9rem; }
p.tcap { margin: 0.75rem 0 0.25rem; }
th, td { border: 1px solid var(--line); padding: 0.3rem 0.5rem; text-align: left; vertical-align: top; }
th { background: var(--bg-alt); font-weight: 600; }
td.nowrap { white-space: nowrap; }
td.num { font-variant-numeric: tabular-nums; font-family: ui-monospace, "DejaVu Sans Mono", monospace;
         white-space: nowrap; text-align: right; }
tbody tr:nth-child(even) td { background: #fbfcfd; }
pre { background: var(--bg-alt); border: 1px solid var(--line); border-radius: 6px; padding: 0.75rem;
      overflow-x: auto; font-size: 0.85rem; line-height: 1.4; }
ul.files { padding-left: 1.25rem; }
@media (min-width: 40.01rem) {
  figure img { width: auto; max-height: 92vh; }  /* a tall figure (Fig. 3) fits the screen */
}
@media (max-width: 40rem) {
  body { font-size: 15px; }
  main { padding: 0.75rem 0.6rem 2rem; }
  h1 { font-size: 1.3rem; }
  table { font-size: 0.8rem; }
  th, td { padding: 0.25rem 0.35rem; }
  table.cards, table.cards tbody, table.cards tr, table.cards td { display: block; }
  table.cards thead { display: none; }
  table.cards tr { border: 1px solid var(--line); border-radius: 6px; margin: 0 0 0.6rem; padding: 0.3rem 0.5rem; }
  table.cards td { border: none; padding: 0.1rem 0; text-align: left; white-space: normal; background: none; }
  table.cards td::before { content: attr(data-label) ": "; font-weight: 600; color: var(--muted); }
  table.cards tbody tr:nth-child(even) td { background: none; }
  table.cards td.num::before { font-family: system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif; }
  /* figures at ~1.4 times the phone's width (their text legible), panned sideways */
  figure img { width: 36rem; max-width: none; }
  .phone-only { display: inline; }
}
@media print {
  body { font-size: 10pt; }
  main { max-width: none; padding: 0; }
  nav.toc { display: none; }
  h2 { break-after: avoid; page-break-after: avoid; border-top: none; }
  figure, table, pre, tr { break-inside: avoid; page-break-inside: avoid; }
  figure img { max-width: 100%; max-height: 22cm; width: auto; border: none; }
  .phone-only { display: none; }
  .scroll { overflow: visible; }
  a { color: inherit; text-decoration: none; }
  pre { white-space: pre-wrap; }
}
"""


_NUM_CLASS = ' class="num"'
_NOWRAP = ' class="nowrap"'


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _table(t: dict) -> str:
    num = t.get("numeric", set())
    nowrap = t.get("nowrap", set())  # columns of words that must not break at their hyphens
    out = []
    # the caption stays outside the scrolling box, so a phone shows all of it
    if t.get("caption"):
        out.append(f'<p class="tcap">{_e(t["caption"])}</p>')
    # "cards": on a phone each row becomes a block of "header: value" lines (CSS below)
    attrs = (f' id="{_e(t["id"])}"' if t.get("id") else "") + (' class="cards"' if t.get("cards") else "")
    out.append(f'<div class="scroll"><table{attrs}>')
    head = t["head"]
    out.append("<thead><tr>" + "".join(f'<th scope="col">{_e(h)}</th>' for h in head) + "</tr></thead><tbody>")
    for r in t["rows"]:
        out.append("<tr>" + "".join(f'<td{_NUM_CLASS if i in num else (_NOWRAP if i in nowrap else "")} '
                                    f'data-label="{_e(head[i])}">{_e(c)}</td>' for i, c in enumerate(r)) + "</tr>")
    out.append("</tbody></table></div>")
    if t.get("note"):
        out.append(f'<p class="note">{_e(t["note"])}</p>')
    return "\n".join(out)


def _figure(f: dict) -> str:
    uri = f"data:{f['mime']};base64," + base64.b64encode(f["data"]).decode("ascii")
    size = ""
    if f.get("size"):
        w, h = f["size"]
        size = f' width="{int(w)}" height="{int(h)}"'
    return (f'<figure><div class="figbox"><img src="{uri}"{size} alt="{_e(f["what"])}" loading="eager" '
            f'decoding="sync"></div><figcaption>{_e(f["what"])} (<a href="{_e(f["file"])}">{_e(f["file"])}</a>)'
            '<span class="phone-only"> · swipe sideways to see all of it</span></figcaption></figure>')


def _files(items) -> str:
    if not items:
        return ""
    li = []
    for f in items:
        size = "" if f.get("bytes") is None else f" ({_size(f['bytes'])})"
        li.append(f'<li><a href="{_e(f["file"])}">{_e(f["file"])}</a>{_e(size)}: {_e(f["what"])}</li>')
    return '<ul class="files">' + "".join(li) + "</ul>"


def _size(n: int) -> str:
    for unit in ("B", "kB", "MB"):
        if n < 1000 or unit == "MB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000.0
    return f"{n} B"  # pragma: no cover


def render_report(data: dict) -> str:
    """The report page (HTML5 text) for the dict of :func:`report_data`."""
    secs = data["sections"]
    toc_items = [(s["id"], s["title"]) for s in secs] + [("provenance", "Provenance"),
                                                           ("computations", "Computations and wall times"),
                                                           ("skipped", "What the planner skipped"),
                                                           ("scene", "The scene as given")]
    body = [f"<header><h1>{_e(data['title'])}</h1>",
            f'<p class="meta">dynsys {_e(data["versions"].get("dynsys", "?"))} · generated {_e(data["generated"])} · '
            f"{len(secs)} requested output{'s' if len(secs) != 1 else ''} · total wall time "
            f"{data['elapsed_s']:.1f} s · folder <code>{_e(data['out_dir'])}</code></p></header>"]
    if data.get("failures"):
        body.append('<p class="note"><strong>Failed computations</strong> (their outputs are missing): ' +
                    " ".join(_e(n) + "." for n in data["failures"]) + "</p>")
    if data["notes"]:
        body.append('<p class="note"><strong>Notes:</strong> ' + " ".join(_e(n) + "." for n in data["notes"]) + "</p>")
    if len(secs) >= TOC_MIN_OUTPUTS:
        body.append('<nav class="toc" aria-label="contents"><strong>Contents</strong><ol>' +
                    "".join(f'<li><a href="#{_e(i)}">{_e(t)}</a></li>' for i, t in toc_items) + "</ol></nav>")
    for s in secs:
        body.append(f'<section id="{_e(s["id"])}"><h2>{_e(s["title"])}</h2>')
        body.extend(_figure(f) for f in s["figures"])
        body.extend(_table(t) for t in s["tables"])
        if s["files"]:
            body.append("<h3>Data files</h3>" + _files(s["files"]))
        if not (s["figures"] or s["tables"] or s["files"]):
            body.append('<p class="note">Nothing was produced for this output (see the notes above).</p>')
        body.append("</section>")
    v = data["versions"]
    body.append('<section id="provenance"><h2>Provenance</h2>' + _table({
        "caption": "software and invocation", "head": ["item", "version or value"],
        "rows": [[k, x] for k, x in v.items()] + [["command", data["command"]], ["scene", data["scene_source"]]]}))
    body.append("<h3>Parameters</h3>" + _table({
        "caption": "SI values and the model's dimensionless units (phase ωt in rad, lengths g/ω², velocities g/ω)",
        "head": ["quantity", "symbol", "SI", "dimensionless"], "rows": [list(r) for r in data["parameters"]],
        "cards": True}))
    body.append("<h3>Run settings</h3>" + _table({"head": ["[run] key", "value"],
                                                  "rows": [[k, x] for k, x in data["run"].items()]}))
    if data["work"]:
        body.append("<h3>Work done</h3>" + _table({"head": ["unit", "count"],
                                                   "rows": [[k, x] for k, x in sorted(data["work"].items())],
                                                   "numeric": {1}}))
    body.append("</section>")
    body.append('<section id="computations"><h2>Computations and wall times</h2>' + _table({
        "caption": "every node of the plan, in the order it ran (wall time under the machine's load at the time)",
        "head": ["node", "what", "engine", "accuracy", "wall time (s)"], "cards": True,
        "rows": [[c["node"], c["what"], c["engine"], c["accuracy"], f"{c['wall_s']:.3f}"]
                 for c in data["computations"]], "numeric": {4}}) +
                f'<p class="note">Sum of the nodes: {sum(c["wall_s"] for c in data["computations"]):.1f} s; '
                f'the whole run: {data["elapsed_s"]:.1f} s.</p></section>')
    sk = data["skipped"]
    body.append('<section id="skipped"><h2>What the planner skipped</h2>'
                '<p>The planner runs only what a requested output needs. Not run:</p>' +
                (_table({"head": ["computation", "what it computes", "would run for the output"], "cards": True,
                         "rows": [[s["node"], s["what"], s["needed_by"]] for s in sk]}) if sk else
                 "<p>nothing: every kind of computation was needed.</p>") +
                "<p>Outputs not requested: " + (_e(", ".join(data["not_requested"])) or "none") + ".</p>" +
                ("<h3>Other files written</h3>" + _files(data["loose_files"]) if data["loose_files"] else "") +
                "</section>")
    body.append(f'<section id="scene"><h2>The scene as given</h2><p class="meta">{_e(data["scene_source"])}</p>'
                f"<pre>{_e(data['scene_text'])}</pre></section>")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            '<meta name="viewport" content="width=device-width, initial-scale=1">'
            # no request may leave the file: forbid everything but inline styles and data: images
            "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; img-src data:; "
            "style-src 'unsafe-inline'\">"
            f"<title>{_e(data['title'])} · dynsys report</title><style>{_CSS}</style></head>\n<body><main>\n" +
            "\n".join(body) + "\n</main></body></html>\n")


def write_report(report_data: dict, path) -> str:
    """Render the report (:func:`render_report`) and write it to ``path``; returns the path."""
    text = render_report(report_data)
    from dynsys._io import atomic_write_text

    return atomic_write_text(os.fspath(path), text)
