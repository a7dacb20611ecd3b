"""The paper's four comparison methods (Table 1), as alternative feature scores.

Each baseline is one module with a ``score`` function and two constants:

``score(points, normals, idx, counts, radius) -> (n,) float64 ndarray``
    points : (n, 3) float64, local coordinates, finite.
    normals : (n, 3) float64, oriented unit normals (NaN where undefined).
    idx : (n, k) int32, neighbour indices sorted by distance, column 0 the
        point itself, padded with -1 (out to 1.5 x radius).
    counts : (n,) int32, number of entries of each row within ``radius``
        (a prefix of the row).
    radius : float, the neighbourhood radius r shared with the main method.
    Returns the feature score per point (NaN where undefined).  Larger
    |score| = more likely a feature.

``SIGNED`` : bool
    True when the score's sign says convex (< 0, ridge) or concave (> 0,
    valley) like the main method's s_i; False when it is a magnitude only
    (then the pipeline takes the sign from the plain centroid projection).
``LENGTH_UNITS`` : bool
    True when the score is a length (then the main method's threshold floor
    angle floor (``min_angle``) applies); False for unit-free ratios.

The pipeline applies the same threshold rule and the same boundary test to
every method, so a comparison differs only by the score (issue 5).
"""

from __future__ import annotations

import importlib

#: ``--method`` names: the main method first, then the paper's Table 1 order.
METHODS = ("wcp", "curvature", "ssi", "pfr-lsv", "std")
_MODULES = {"curvature": "curvature", "ssi": "ssi", "pfr-lsv": "pfr_lsv", "std": "std"}


def get(method: str):
    """The module of a baseline (``score``, ``SIGNED``, ``LENGTH_UNITS``)."""
    from stoneline.errors import InvalidParameterError

    if method not in _MODULES:
        raise InvalidParameterError(f"method must be one of {', '.join(METHODS)}, got {method!r}", params=("method",))
    return importlib.import_module(f".{_MODULES[method]}", __name__)
