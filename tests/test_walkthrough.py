"""docs/walkthrough.md runs: its ```python blocks are executed in order in one namespace.

The page asserts its own results (the flip at sqrt(π² + 4), the multiplier closed
form, bit-for-bit round trips); this test runs them and checks the figure the
page saves.  Blocks fenced as ```py are shown on the page but not run (they use
the resumable sweep of another branch; the page says so).
"""

from __future__ import annotations

import pathlib
import re

import pytest

pytest.importorskip("xarray", reason="the walk-through needs the `data` extra")
pytest.importorskip("zarr", reason="the walk-through needs the `data` extra")

PAGE = pathlib.Path(__file__).resolve().parents[1] / "docs" / "walkthrough.md"
FENCE = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.S | re.M)


def blocks() -> list[str]:
    return FENCE.findall(PAGE.read_text(encoding="utf-8"))


def test_page_has_blocks():
    assert len(blocks()) >= 6


def test_walkthrough_runs(monkeypatch, tmp_path):
    import shutil

    monkeypatch.setenv("MPLBACKEND", "Agg")
    ns: dict = {"__name__": "walkthrough"}
    saved = {}
    real_rmtree = shutil.rmtree

    def keep(path, *a, **k):  # the last block cleans up: look at the figure first
        p = pathlib.Path(path) / "rebound_velocity.png"
        saved["png"] = p.read_bytes() if p.exists() else b""
        return real_rmtree(path, *a, **k)

    monkeypatch.setattr(shutil, "rmtree", keep)
    for i, code in enumerate(blocks()):
        try:
            exec(compile(code, f"{PAGE.name} block {i + 1}", "exec"), ns)
        except Exception as exc:  # name the block that failed
            raise AssertionError(f"{PAGE.name}, python block {i + 1} failed: {exc!r}\n{code}") from exc
    assert saved["png"][:8] == b"\x89PNG\r\n\x1a\n" and len(saved["png"]) > 10_000
    assert not ns["out"].exists()  # the page removed its temporary folder
    # the axes were labelled from the dataset's names and units
    ax = ns["ax"]
    assert "Γ" in ax.get_xlabel() and "[cm/s]" in ax.get_ylabel()
