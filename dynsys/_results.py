"""The former name of :mod:`dynsys.results` (kept while branches that import it merge)."""

from dynsys.results import *  # noqa: F401,F403
from dynsys.results import __all__, _resolve, record_from_dict, record_to_dict  # noqa: F401
