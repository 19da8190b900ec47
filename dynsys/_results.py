"""The former name of :mod:`dynsys.results`: the same module object (kept while branches that
import it merge; new code imports :mod:`dynsys.results`)."""

import sys

from dynsys import results as _results

sys.modules[__name__] = _results
