"""``python -m dynsys``: the same command line as the ``dynsys`` console script (:func:`dynsys.cli.main`)."""

import sys

from dynsys.cli import main

if __name__ == "__main__":
    sys.exit(main())
