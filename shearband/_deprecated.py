"""Old import paths kept for one release: each module there warns and is the module at its new path."""

from __future__ import annotations

import importlib
import sys
import warnings
from types import ModuleType

#: The release that removes the old paths.
REMOVED_IN = "0.3.0"


def alias(old: str, new: str) -> ModuleType:
    """Make the module ``old`` (being imported) the module ``new``, with a ``DeprecationWarning``
    aimed at the code that imported ``old``."""
    warnings.warn(
        f"{old} is deprecated and will be removed in shearband {REMOVED_IN}: import {new}",
        DeprecationWarning,
        stacklevel=3,
    )
    module = importlib.import_module(new)
    sys.modules[old] = module
    return module
