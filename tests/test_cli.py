"""The command line as a whole: its version."""
from __future__ import annotations

from importlib.metadata import version

import pytest

import shearband
from shearband.cli import main


def test_version_is_the_installed_distribution_s(capsys):
    """``shearband --version`` prints the package version, the one pip installed."""
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"shearband {shearband.__version__}"
    assert shearband.__version__ == version("shearband")
