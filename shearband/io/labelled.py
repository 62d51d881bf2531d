"""The run's and the sweep's netCDF files as labelled arrays: xarray, the ``[data]`` extra.

:func:`open_dataset` reads ``fields.nc`` or ``sweep.nc`` into memory (the
file closed after), as ``xarray.open_dataset`` reads it: the same variables,
coordinates and attributes, NaN where a value is missing.  Without xarray, or
with one that fails to import, it raises one :class:`ImportError` that names
the extra (and carries the failure's own text).
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

from ..errors import import_failure

#: The extra that installs xarray (with pandas, and matplotlib for its ``.plot()``).
EXTRA = "data"


def xarray_module() -> Any:
    """The xarray module; ``ImportError`` naming the ``[data]`` extra if it cannot be imported."""
    try:
        with warnings.catch_warnings():  # (its netCDF4 and cftime built against another numpy)
            warnings.filterwarnings("ignore", message="numpy.ndarray size changed", category=RuntimeWarning)
            import xarray
    except ImportError as exc:
        raise ImportError(import_failure("xarray", EXTRA, exc)) from None
    return xarray


def open_dataset(path: Path) -> Any:
    """``path`` (``fields.nc`` or ``sweep.nc``) as an ``xarray.Dataset`` held in memory.

    ``FileNotFoundError`` if there is no such file; ``ImportError`` without xarray.
    """
    xr = xarray_module()
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    with xr.open_dataset(path, decode_times=False) as ds:
        return ds.load()
