"""Deprecated: the old path of :mod:`shearband.cli.view` (removed in 0.3.0)."""

from ._deprecated import alias

alias(__name__, "shearband.cli.view")
