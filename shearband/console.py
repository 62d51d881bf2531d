"""Deprecated: the old path of :mod:`shearband.cli.console` (removed in 0.3.0)."""

from ._deprecated import alias

alias(__name__, "shearband.cli.console")
