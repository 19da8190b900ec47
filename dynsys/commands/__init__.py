"""Subcommands of the ``dynsys`` command line, one module each (see :mod:`dynsys.cli`)."""
