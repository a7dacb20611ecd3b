"""stoneline: archaeological line drawings from 3D scans of sculptures."""

__version__ = "0.1.0"

from stoneline.cloud import PointCloud  # noqa: E402
from stoneline.errors import InvalidInputError, InvalidParameterError, StonelineError  # noqa: E402

__all__ = ["PointCloud", "StonelineError", "InvalidInputError", "InvalidParameterError", "__version__"]
