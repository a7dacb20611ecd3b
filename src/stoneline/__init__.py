"""stoneline: archaeological line drawings from 3D scans of sculptures.

>>> import stoneline
>>> drawing = stoneline.draw("scan.ply", units="mm")   # doctest: +SKIP
>>> drawing.write("out")                               # doctest: +SKIP

:func:`draw` and :func:`detect` (:mod:`stoneline.app`) are the entry points;
importing the package loads neither the method nor numba.
"""

__version__ = "0.1.0"

from stoneline.cloud import PointCloud  # noqa: E402
from stoneline.errors import InvalidInputError, InvalidParameterError, StonelineError  # noqa: E402

__all__ = ["Drawing", "PointCloud", "Settings", "StonelineError", "InvalidInputError", "InvalidParameterError",
           "__version__", "app", "detect", "draw"]

#: Names importable from here, from the module that defines them (read on first use).
_FROM = {"draw": "stoneline.app", "detect": "stoneline.app", "Drawing": "stoneline.app", "Settings": "stoneline.app"}


def __getattr__(name: str):
    import importlib

    if name in _FROM:
        return getattr(importlib.import_module(_FROM[name]), name)
    if name == "app":
        return importlib.import_module("stoneline.app")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
