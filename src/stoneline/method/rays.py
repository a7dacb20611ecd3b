"""Which side is out: votes of rays cast along the normals through the cloud's occupied voxels.

The spanning tree (:func:`~stoneline.method.normals.orient_normals`) makes
the normals of a component agree with each other; the seed (its highest
points' normals along ``toward``) then chooses the component's sign.  The
seed fails where the top of the object is a rim (an open cylinder's top
points have horizontal normals) or where noise turns the highest points'
normals.  This cue looks at the whole component instead: from a sample of
its points, a ray is cast each way along the normal through a grid of the
cloud's occupied voxels.  Outside a closed (or partly closed) surface, a
ray along the outward normal escapes the grid, and one along the inward
normal meets the surface's far side.  Each voter gives +1 when the ray
along its normal escapes and the one against it meets the cloud at least
``FAR`` cells away, -1 the other way round, 0 otherwise (an open sheet,
where both escape; a hollow, whose near side is as near as a groove's
other wall).  The votes are cast on the unoriented normals and used twice:
inside the spanning tree, a patch whose own votes are decisive
(:func:`decisive`) is linked to the outside with their weight, among the
links between patches (:func:`~stoneline.method.normals.orient_normals`'s
``side``), so that a patch the rays clearly see from outside is not turned
over by a weak seam; and after it, a component whose votes are decisive is
turned to face the way they say; otherwise its seed stands.

The grid is that of isolation (cell r, anchored at the local origin),
coarsened by whole cells so it has at most ``MAX_CELLS`` a side; the voxels
isolation removed are empty.  The voters are the points whose quantised
position hashes below ``VOTER_RATE``: the same points whole or over tiles,
so both runners decide alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from stoneline.method.neighbors import mix_hash

#: At most this many cells a side of the grid ...
MAX_CELLS = 256
#: ... merged from at most this many cells of side r a side: a coarser grid's rays start past whole parts
#: (and meet other objects far away), so a cloud that wide relative to r is left to the seeds.
MAX_COARSEN = 4
#: The share of the points that vote.
VOTER_RATE = 1.0 / 16.0
#: Only points whose neighbourhood is a surface vote: surface variation lambda_0 / sum below this (a plane
#: with noise of 1 spacing ~0.03; leaves of a shrub joined to the object, whose MST sign is arbitrary, ~0.2).
MAX_VARIATION = 0.1
#: A ray starts this many cells away from its point (past the voxels of the point's own surface).
START = 1.5
#: A ray that meets a voxel nearer than this many cells says nothing: the far side of a hollow
#: (a groove, between ribs) is as near, and a hollow looks from inside like the inside of a shell.
FAR = 4.0
#: Votes are decisive when at least MIN_VOTES voters vote and their sum is at least DECISIVE of their number.
MIN_VOTES = 10
DECISIVE = 0.2


@dataclass(frozen=True)
class Occupancy:
    """Occupied voxels as a dense grid: ``grid[i, j, k]`` for the cell ``lo + (i, j, k)`` of side ``cell``."""

    cell: float
    lo: np.ndarray
    grid: np.ndarray

    @property
    def empty(self) -> bool:
        return self.grid.size == 0


def occupancy(keys: np.ndarray, cell: float) -> Occupancy:
    """The dense grid of voxel ``keys`` (of side ``cell``), coarsened by whole cells to MAX_CELLS a side.

    Empty (no votes) where that would merge more than MAX_COARSEN cells a side.
    """
    if not len(keys):
        return Occupancy(cell, np.zeros(3, np.int64), np.zeros((0, 0, 0), np.bool_))
    span = keys.max(axis=0) - keys.min(axis=0) + 1
    m = int(max(1, np.ceil(span.max() / MAX_CELLS)))
    if m > MAX_COARSEN:
        return Occupancy(cell, np.zeros(3, np.int64), np.zeros((0, 0, 0), np.bool_))
    coarse = np.floor_divide(keys, m)
    lo = coarse.min(axis=0)
    dims = coarse.max(axis=0) - lo + 1
    grid = np.zeros(tuple(int(d) for d in dims), np.bool_)
    c = coarse - lo
    grid[c[:, 0], c[:, 1], c[:, 2]] = True
    return Occupancy(cell * m, lo, grid)


@nb.njit(cache=True)
def _hash_voter(p, q, limit):  # pragma: no cover - numba
    # quantised in absolute local coordinates (not to a bounding box, as position_sample's): a tile
    # and the whole cloud hash a point alike
    h = np.uint64(0x9E3779B97F4A7C15)
    for a in range(3):
        h = mix_hash(h, np.uint64(np.int64(np.floor(p[a] * q)) & 0xFFFFFFFFFFFF))
    return float(h >> np.uint64(11)) < limit


@nb.njit(cache=True)
def _escapes(grid, lo, cell, p, d):  # pragma: no cover - numba
    """1 where the ray p + t d (t >= START cells) leaves the grid without entering an occupied voxel (3D DDA),
    -1 where it meets one at least FAR cells from p, 0 where it meets one nearer."""
    nx, ny, nz = grid.shape
    o = np.empty(3)
    for a in range(3):
        o[a] = (p[a] + START * cell * d[a]) / cell - lo[a]
    i = np.int64(np.floor(o[0]))
    j = np.int64(np.floor(o[1]))
    k = np.int64(np.floor(o[2]))
    step = np.empty(3, np.int64)
    tmax = np.empty(3)
    tdelta = np.empty(3)
    cur = (i, j, k)
    for a in range(3):
        if d[a] > 0:
            step[a] = 1
            tmax[a] = (cur[a] + 1 - o[a]) / d[a]
            tdelta[a] = 1.0 / d[a]
        elif d[a] < 0:
            step[a] = -1
            tmax[a] = (o[a] - cur[a]) / -d[a]
            tdelta[a] = -1.0 / d[a]
        else:
            step[a] = 0
            tmax[a] = np.inf
            tdelta[a] = np.inf
    t = 0.0  # cells travelled from the start to the current voxel's entry
    for _ in range(nx + ny + nz + 3):
        if i < 0 or j < 0 or k < 0 or i >= nx or j >= ny or k >= nz:
            return 1
        if grid[i, j, k]:
            return -1 if START + t >= FAR else 0
        t = min(tmax[0], min(tmax[1], tmax[2]))
        if tmax[0] <= tmax[1] and tmax[0] <= tmax[2]:
            i += step[0]
            tmax[0] += tdelta[0]
        elif tmax[1] <= tmax[2]:
            j += step[1]
            tmax[1] += tdelta[1]
        else:
            k += step[2]
            tmax[2] += tdelta[2]
    return 1


@nb.njit(cache=True, parallel=True)
def _votes(points, normals, voter, grid, lo, cell):  # pragma: no cover - numba
    n = len(points)
    out = np.zeros(n, np.int8)
    lof = lo.astype(np.float64)
    for i in nb.prange(n):
        if not voter[i]:
            continue
        d = normals[i]
        if not (np.isfinite(d[0]) and np.isfinite(d[1]) and np.isfinite(d[2])):
            continue
        up = _escapes(grid, lof, cell, points[i], d)
        down = _escapes(grid, lof, cell, points[i], -d)
        if up == 1 and down == -1:
            out[i] = 1
        elif up == -1 and down == 1:
            out[i] = -1
    return out


@nb.njit(cache=True, parallel=True)
def _voters(points, q, limit):  # pragma: no cover - numba
    out = np.empty(len(points), np.bool_)
    for i in nb.prange(len(points)):
        out[i] = _hash_voter(points[i], q, limit)
    return out


def voters(points: np.ndarray, radius: float) -> np.ndarray:
    """The points that vote: those whose position, quantised to r / 64, hashes below VOTER_RATE."""
    if not len(points):
        return np.zeros(0, bool)
    return _voters(np.ascontiguousarray(points, np.float64), 64.0 / radius, VOTER_RATE * 2.0**53)


def ray_votes(points: np.ndarray, normals: np.ndarray, occ: Occupancy, voter: np.ndarray) -> np.ndarray:
    """Per point: +1 (the ray along the normal escapes, the one against it meets the cloud FAR or farther),
    -1 (the other way round), else 0; 0 for non-voters."""
    if occ.empty or not len(points):
        return np.zeros(len(points), np.int8)
    return _votes(np.ascontiguousarray(points, np.float64), np.ascontiguousarray(normals, np.float64),
                  voter, occ.grid, occ.lo, float(occ.cell))


def component_votes(votes: np.ndarray, comp: np.ndarray, mask: np.ndarray) -> dict:
    """Per component (``comp`` >= 0, rows of ``mask``): (sum of the votes, how many are not 0)."""
    use = mask & (comp >= 0) & (votes != 0)
    c = comp[use]
    if not len(c):
        return {}
    top = int(c.max()) + 1
    total = np.bincount(c, weights=votes[use].astype(np.float64), minlength=top)
    count = np.bincount(c, minlength=top)
    return {int(k): (int(round(total[k])), int(count[k])) for k in np.flatnonzero(count)}


@nb.njit(cache=True)
def decisive(total, count):  # pragma: no cover - numba (also called from Python)
    """+1 or -1 where ``count`` non-zero votes summing to ``total`` decide the side, else 0."""
    if count >= MIN_VOTES and abs(total) >= DECISIVE * count:
        return 1 if total > 0 else -1
    return 0
