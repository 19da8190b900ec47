"""The package version, in one place (read by ``dynsys.__version__``, the CLI's ``--version`` and pyproject.toml)."""

__version__ = "0.1.0"
