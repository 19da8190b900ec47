"""Figures: the public name of :mod:`dynsys.explore.plot` (matplotlib).

Every function draws into the ``ax=`` (or ``fig=``) it is given and returns it; given none it
makes a new figure (through pyplot only when the program imported pyplot, so it shows in a
notebook), never selects a backend and never writes a file.  :func:`save_figure` writes one
(the command line and :func:`dynsys.run_scene` use it).  Every result draws itself the same way:
``x.plot(ax=None, **kw)`` (``docs/results.md``).
"""

from dynsys.explore.plot import *  # noqa: F401,F403
from dynsys.explore.plot import __all__  # noqa: F401
