"""Progress bars for long work, in a terminal and in a notebook (one place for the policy).

``progress=None`` (every long entry point's default) shows a bar when a person is
watching: stderr is a terminal, or the code runs in a Jupyter/IPython kernel,
where ``tqdm.auto`` draws a notebook widget.  ``True``/``False`` force it.
"""

from __future__ import annotations

import sys

__all__ = ["want_progress", "progress_bar"]


def want_progress(progress) -> bool:
    """Whether to draw a bar for ``progress`` (None: a terminal or a notebook kernel is watching)."""
    if progress is None:
        return sys.stderr.isatty() or "ipykernel" in sys.modules
    return bool(progress)


def progress_bar(progress, *, total: int, desc: str, unit: str):
    """A ``tqdm.auto`` bar (closed by the caller), or None when no bar is wanted."""
    if not want_progress(progress):
        return None
    from tqdm.auto import tqdm

    return tqdm(total=int(total), desc=desc, unit=unit, file=sys.stderr)
