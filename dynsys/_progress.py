"""Progress bars for long work, in a terminal and in a notebook (one place for the policy).

Every long entry point takes ``progress=None`` and asks :func:`progress_bar` (or
:func:`tracked`) for its bar; nothing else in dynsys imports tqdm.

``progress=None`` (the default everywhere) shows a bar when a person is watching:
stderr is a terminal, or the code runs in a Jupyter/IPython kernel, where
``tqdm.auto`` draws a notebook widget; ``True``/``False`` force it.  Two switches
silence the default: :func:`silence` (the command line's ``--json``: a bar on the
terminal would be mixed into the document) and the environment variable
``DYNSYS_PROGRESS`` (:data:`PROGRESS_ENV`: ``auto``, ``always`` or ``never``).

Bottom layer: imports nothing from dynsys.
"""

from __future__ import annotations

import contextlib
import os
import sys

__all__ = ["want_progress", "progress_bar", "tracked", "silence", "silenced", "PROGRESS_ENV"]

PROGRESS_ENV = "DYNSYS_PROGRESS"
"""Environment variable: ``auto`` (default: a bar when a terminal or a notebook watches),
``always`` or ``never`` (for ``progress=None``; an explicit True/False wins)."""

_SILENT = [False]


def silence(on: bool = True) -> None:
    """No default bars in this process (and the workers it forks): the command line's ``--json``."""
    _SILENT[0] = bool(on)


@contextlib.contextmanager
def silenced():
    """:func:`silence` for the duration of a ``with`` block, then the previous setting again."""
    before = _SILENT[0]
    _SILENT[0] = True
    try:
        yield
    finally:
        _SILENT[0] = before


def want_progress(progress) -> bool:
    """Whether to draw a bar for ``progress`` (None: a terminal or a notebook kernel is watching,
    unless silenced)."""
    if progress is not None:
        return bool(progress)
    if _SILENT[0]:
        return False
    env = os.environ.get(PROGRESS_ENV, "auto").strip().lower()
    if env in ("never", "0", "off", "no"):
        return False
    if env in ("always", "1", "on", "yes"):
        return True
    try:
        tty = sys.stderr is not None and sys.stderr.isatty()
    except (AttributeError, ValueError):  # a closed or replaced stderr
        tty = False
    return tty or "ipykernel" in sys.modules


def progress_bar(progress, *, total: int | None, desc: str, unit: str, **kw):
    """A ``tqdm.auto`` bar on stderr (closed by the caller), or None when no bar is wanted.

    ``total`` None: a bar without an end (elapsed time and count); ``kw`` go to tqdm
    (``bar_format``, ``leave``).
    """
    if not want_progress(progress):
        return None
    from tqdm.auto import tqdm

    # no monitor thread: a pool forked while it held tqdm's lock would inherit the lock held
    tqdm.monitor_interval = 0
    if "ncols" not in kw:
        try:
            cols = os.get_terminal_size(sys.stderr.fileno()).columns
        except (AttributeError, OSError, ValueError):
            cols = 0
        # a terminal that reports no width (a bare pty, some IDE consoles) would get an empty bar
        kw["dynamic_ncols"] = cols > 0
        if cols <= 0:
            kw["ncols"] = 80
    return tqdm(total=None if total is None else int(total), desc=desc, unit=unit, file=sys.stderr, **kw)


class _NoBar:
    """What :func:`tracked` yields when no bar is wanted: the same calls, doing nothing."""

    n = 0

    def update(self, n=1):
        self.n += n

    def set_postfix_str(self, *a, **k):
        pass

    def set_description_str(self, *a, **k):
        pass

    def refresh(self):
        pass

    def close(self):
        pass


@contextlib.contextmanager
def tracked(progress, *, total: int | None, desc: str, unit: str, **kw):
    """``with tracked(progress, total=n, desc=..., unit=...) as bar: ... bar.update(k)``: a bar
    (:func:`progress_bar`), or an object with the same methods that draws nothing; closed on exit."""
    bar = progress_bar(progress, total=total, desc=desc, unit=unit, **kw)
    out = bar if bar is not None else _NoBar()
    try:
        yield out
    finally:
        out.close()
