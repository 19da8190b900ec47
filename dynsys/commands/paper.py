"""``dynsys paper [--out DIR]``: reproduce the paper's Figs. 1-3 and the Case I-IV table.

Runs the embedded default scene ``dynsys/data/paper.toml`` (print it with
``--show-scene``; copy and edit it for ``dynsys scene``).  Besides the figures
and tables it writes ``DIR/report.html``, one self-contained page with all of
them and their provenance (``docs/report.md``); the first line printed names it.
"""

from __future__ import annotations

from dynsys._vocabulary import add

from .scene import add_run_arguments, execute

NAME = "paper"

DEFAULT_OUT = "dynsys-paper-output"
"""Output folder of ``dynsys paper`` when --out is not given."""

HAS_WORKERS = True
"""The command runs worker processes (an interrupt says they were stopped)."""


def add_arguments(p) -> None:
    add(p, "out", default=DEFAULT_OUT, note="the output folder", default_text=f"./{DEFAULT_OUT}")
    add(p, "show_scene")
    add_run_arguments(p)


def run(args) -> int:
    from dynsys.explore.scenes import DEFAULT_SCENE, default_scene_text, parse_scene

    text = default_scene_text()
    if args.show_scene:
        if args.json:
            from dynsys.cli import emit_json

            emit_json({"scene": f"<embedded {DEFAULT_SCENE}>", "text": text})
        else:
            print(text, end="")
        return 0
    scene = parse_scene(text, source=f"<embedded {DEFAULT_SCENE}>")
    return execute(scene, args.out, args)
