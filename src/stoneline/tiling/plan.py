"""The plan of a tiled run: axis-aligned tiles over a planning grid, each owning the points of its core box.

A tile also reads a *halo*: every point within ``halo`` of its core, as
wide as the reaches of the method's stages add up to
(:func:`stoneline.method.framework.halo_width`), so that every owned point's
neighbourhoods, score and refinement see what they see untiled.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from stoneline.errors import InvalidInputError, InvalidParameterError

#: Cells of the planning grid along the cloud's longest side.
PLAN_CELLS = 128


@dataclass(frozen=True)
class Tile:
    """One tile: its core box ``[lo, hi)`` (local coordinates) and how many points it owns."""

    index: int
    lo: np.ndarray
    hi: np.ndarray
    count: int

    def in_box(self, xyz: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Rows of ``xyz`` inside the core box grown by ``margin``."""
        return np.all((xyz >= self.lo - margin) & (xyz <= self.hi + margin), axis=1)


@dataclass(frozen=True)
class TilePlan:
    """Tiles over a planning grid: every grid cell belongs to one tile.

    Attributes
    ----------
    origin : (3,) float ndarray
        Lower corner of the grid (local coordinates).
    cell : float
        Edge of a (cubic) grid cell.
    dims : (3,) int ndarray
    owner : (prod(dims),) int32 ndarray
        Tile of each cell (-1 where no tile covers it; empty cells).
    tiles : list of Tile
    halo : float
    """

    origin: np.ndarray
    cell: float
    dims: np.ndarray
    owner: np.ndarray
    tiles: list
    halo: float

    def cell_of(self, xyz: np.ndarray) -> np.ndarray:
        """Flat grid cell of each point (points outside are clipped to the border cells)."""
        c = np.floor((xyz - self.origin) / self.cell)
        c = np.clip(c, 0, self.dims - 1).astype(np.int64)
        return np.ravel_multi_index(c.T, self.dims)

    def owner_of(self, xyz: np.ndarray) -> np.ndarray:
        """Tile index owning each point."""
        return self.owner[self.cell_of(xyz)]


def planning_grid(lo: np.ndarray, hi: np.ndarray, cells: int = PLAN_CELLS):
    """(origin, cell, dims) of a grid of cubic cells with ``cells`` along the longest side."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    span = float(np.max(hi - lo))
    if not (np.isfinite(span) and span > 0):
        raise InvalidInputError("the cloud has no extent to split into tiles")
    cell = span / cells * (1.0 + 1e-9)
    dims = np.maximum(np.ceil((hi - lo) / cell).astype(np.int64), 1)
    return lo.copy(), cell, dims


def plan_tiles(counts: np.ndarray, origin, cell: float, halo: float, *, n_tiles: int | None = None,
               max_points: int | None = None, keep_empty: bool = False) -> TilePlan:
    """Split the planning grid into boxes by repeated median cuts of the fullest box.

    Parameters
    ----------
    counts : (nx, ny, nz) int ndarray
        Points per planning cell.
    origin, cell
        The grid (:func:`planning_grid`).
    halo : float
    n_tiles : int, optional
        Make this many tiles (fewer if the grid cannot be cut further).
    max_points : int, optional
        Cut until no tile owns more (``n_tiles`` or ``max_points`` is required).
    keep_empty : bool, default=False
        Keep boxes with a zero count (when the counts are estimated from a
        sample, so that every cell still has an owner).

    Returns
    -------
    TilePlan
        Tiles in a fixed order (by their lower corner); empty boxes dropped.
    """
    counts = np.asarray(counts, dtype=np.int64)
    if (n_tiles is None) == (max_points is None):
        raise InvalidParameterError("plan_tiles: give n_tiles or max_points")
    if n_tiles is not None and n_tiles < 1:
        raise InvalidParameterError(f"tiles must be >= 1, got {n_tiles}", params=("tiles",))
    if max_points is not None and max_points < 1:
        raise InvalidParameterError(f"plan_tiles: max_points must be >= 1, got {max_points}")
    dims = np.array(counts.shape)
    done = _median_cuts(_BoxCounts(counts), dims, n_tiles, max_points)
    done = sorted((d for d in done if d[2] > 0 or keep_empty), key=lambda d: (d[0], d[1]))
    origin = np.asarray(origin, dtype=np.float64)
    owner = np.full(tuple(dims), -1, dtype=np.int32)
    tiles = []
    for t, (a, b, c) in enumerate(done):
        owner[a[0]:b[0], a[1]:b[1], a[2]:b[2]] = t
        tiles.append(Tile(index=t, lo=origin + np.array(a) * cell, hi=origin + np.array(b) * cell, count=int(c)))
    return TilePlan(origin=origin, cell=float(cell), dims=dims, owner=owner.ravel(), tiles=tiles, halo=float(halo))


class _BoxCounts:
    """Points in any box of planning cells in O(1), from 3D prefix sums."""

    def __init__(self, counts: np.ndarray):
        self.P = np.zeros(tuple(np.array(counts.shape) + 1), dtype=np.int64)
        self.P[1:, 1:, 1:] = counts.cumsum(0).cumsum(1).cumsum(2)

    def __call__(self, a, b) -> int:
        P = self.P
        (x0, y0, z0), (x1, y1, z1) = a, b
        return int(P[x1, y1, z1] - P[x0, y1, z1] - P[x1, y0, z1] - P[x1, y1, z0]
                   + P[x0, y0, z1] + P[x0, y1, z0] + P[x1, y0, z0] - P[x0, y0, z0])


def _median_cut(total, a, b, c):
    """(axis, index) of the cut nearest the median of box [a, b) along its longest cuttable side, or None."""
    size = np.subtract(b, a)
    for axis in np.argsort(-size, kind="stable"):  # longest side first
        if size[axis] < 2:
            continue
        sums = np.array([total(a, tuple(b[:axis]) + (a[axis] + k,) + tuple(b[axis + 1:]))
                         for k in range(1, size[axis])])
        return axis, a[axis] + int(np.argmin(np.abs(sums - c / 2.0))) + 1
    return None


def _median_cuts(total, dims, n_tiles, max_points) -> list:
    """Boxes (lo, hi, count) from cutting the fullest box at its median until ``n_tiles`` or ``max_points``."""
    boxes = [(-total((0, 0, 0), tuple(dims)), 0, (0, 0, 0), tuple(int(d) for d in dims))]
    done = []
    serial = 1
    while boxes and (n_tiles is None or len(boxes) + len(done) < n_tiles):
        neg, _, a, b = heapq.heappop(boxes)
        c = -neg
        cut = None if max_points is not None and c <= max_points else _median_cut(total, a, b, c)
        if cut is None:  # small enough, or a single cell that cannot be cut
            done.append((a, b, c))
            continue
        axis, at = cut
        b1 = tuple(at if i == axis else b[i] for i in range(3))
        a2 = tuple(at if i == axis else a[i] for i in range(3))
        for lo_, hi_ in ((a, b1), (a2, b)):
            heapq.heappush(boxes, (-total(lo_, hi_), serial, lo_, hi_))
            serial += 1
    return done + [(a, b, -neg) for neg, _, a, b in boxes]


def row_sample(rows: np.ndarray, rate: float, seed: int = 0) -> np.ndarray:
    """Whether each file row is in a uniform sample of ``rate``: a hash of the row number.

    The same row is chosen whatever tile or chunk reads it, and the choice
    is independent of any random stream the data itself was made with (a
    sampler seeded like a generator of the file picks a spatial strip).
    """
    x = np.asarray(rows, dtype=np.uint64) + np.uint64(0x9E3779B97F4A7C15) * np.uint64(seed + 1)
    with np.errstate(over="ignore"):  # splitmix64
        x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        x = x ^ (x >> np.uint64(31))
    return (x >> np.uint64(11)).astype(np.float64) * (1.0 / 2**53) < rate
