"""Parameters of the published drawing (DESIGN §3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stoneline.errors import InvalidParameterError


@dataclass(frozen=True)
class DrawingParams:
    """Parameters of the published drawing (DESIGN §3).

    Parameters
    ----------
    views : tuple of str, default=("front", "left")
        Standard views, laid out in first-angle projection.
    up, front : str or None, default=None
        Axes like ``z`` or ``-y`` in the input's coordinates.  None: up is +z
        for scans and, for meshes, the file axis closest to the longest
        principal axis; front is the horizontal side with the largest
        silhouette (see :func:`stoneline.drawing.views.object_frame`).
    units : {"mm", "cm", "m"} or None, default=None
        The input's unit; None = guessed from the extent (and warned about).
    scale : float or None, default=None
        N of 1:N; None = the largest standard scale that fits the paper.
    paper : {"A4", "A3", "A2", "fit"}, default="A4"
    weights : tuple of (layer, mm) pairs, default=()
        Printed line widths overriding the defaults (outline 0.35, ridge
        0.25, valley 0.18, boundary 0.25, hidden 0.18 mm).
    """

    views: tuple = ("front", "left")
    up: str | None = None
    front: str | None = None
    units: str | None = None
    scale: float | None = None
    paper: str = "A4"
    weights: tuple = ()

    def __post_init__(self):
        from stoneline.drawing.layout import PAPERS, UNITS_MM
        from stoneline.drawing.sheet import DEFAULT_WEIGHTS
        from stoneline.drawing.views import VIEW_NAMES, parse_axis

        if not self.views or any(v not in VIEW_NAMES for v in self.views) or len(set(self.views)) != len(self.views):
            raise InvalidParameterError(f"--views must be distinct names of {', '.join(VIEW_NAMES)}, got {self.views!r}")
        up = parse_axis(self.up, "--up") if self.up is not None else None
        fr = parse_axis(self.front, "--front") if self.front is not None else None
        if up is not None and fr is not None and abs(float(up @ fr)) > 0.5:
            raise InvalidParameterError(f"--front {self.front} must not be parallel to --up {self.up}")
        if self.units is not None and self.units not in UNITS_MM:
            raise InvalidParameterError(f"--units must be one of mm, cm, m, got {self.units!r}")
        if self.scale is not None and not (np.isfinite(self.scale) and self.scale > 0):
            raise InvalidParameterError(f"--scale must be positive, got {self.scale!r}")
        if self.paper not in PAPERS and self.paper != "fit":
            raise InvalidParameterError(f"--paper must be one of {', '.join(PAPERS)}, fit, got {self.paper!r}")
        for layer, mm in self.weights:
            if layer not in DEFAULT_WEIGHTS:
                raise InvalidParameterError(f"--pen: unknown layer {layer!r}; expected one of "
                                            f"{', '.join(k.lower() for k in DEFAULT_WEIGHTS)}")
            if not (np.isfinite(mm) and 0 < mm <= 5):
                raise InvalidParameterError(f"--pen: the {layer.lower()} width must be in (0, 5] mm, got {mm!r}")
