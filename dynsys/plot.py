"""Figures: the public name of :mod:`dynsys.explore.plot` (matplotlib).

Importing it never selects a matplotlib backend (figures are built as
``matplotlib.figure.Figure`` objects and saved by the caller or by
:func:`dynsys.run_scene`), so it works unchanged in Jupyter.
"""

from dynsys.explore.plot import *  # noqa: F401,F403
from dynsys.explore.plot import __all__  # noqa: F401
