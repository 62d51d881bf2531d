"""The package's version, in one place: read by pyproject.toml, the command line and every writer."""

__version__ = "0.2.0"
