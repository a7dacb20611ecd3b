"""Feature lines as geometry: :class:`Polyline`, the one line type every layer shares.

It lives here, below ``method/``, ``io/`` and ``drawing/``, so that reading
or writing lines loads none of the method's kernels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Polyline"]


@dataclass(frozen=True)
class Polyline:
    """One feature line.

    Attributes
    ----------
    points : (m, 3) float64 ndarray
        Vertices in order, m >= 2.  A closed line does not repeat its first
        vertex at the end; ``closed`` says that the last joins the first.
    kind : int
        ``RIDGE`` (1), ``VALLEY`` (2) or ``BOUNDARY`` (3).
    closed : bool, default=False
        True for a loop.
    """

    points: np.ndarray
    kind: int
    closed: bool = False

    def length(self) -> float:
        """Total length, including the closing segment of a loop."""
        p = self.points
        if self.closed:
            p = np.vstack([p, p[:1]])
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())

    def segments(self) -> tuple[np.ndarray, np.ndarray]:
        """Start and end points ((s, 3), (s, 3)) of every segment."""
        p = self.points
        a, b = p[:-1], p[1:]
        if self.closed and len(p) > 2:
            a, b = np.vstack([a, p[-1:]]), np.vstack([b, p[:1]])
        return a, b
