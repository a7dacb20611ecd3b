"""The object alone: points that are not the object are removed before detection (issue 15).

Outdoor and photogrammetric scans hold more than the object: bushes and
floaters around a statue, the ground it stands on. They give stray lines
and a wrong outline. The points removed keep their row in the outputs, with
label 4 "removed" (:mod:`stoneline.labels`).

Everything is decided on a voxel grid of cell ``CELL`` x r, r the detection
radius. The grid is anchored at the origin of the local coordinates. Each
voxel keeps its point count and the sums of its points' positions and
products, quantised to 1/``QUANT`` of a cell, as integers. So the
sums are exact in any order, and a tiled run (:mod:`stoneline.tiling`)
decides exactly as one in memory. The reasons:

- ``GROUND``: the plane the object stands on, taken only from a cloud that
  carries clutter (at least ``CLUTTER_SHARE`` of its points are floaters,
  below): such a scan has not been cleaned, and its floor is the scene's,
  not the object's. A clean cloud keeps its planes: a wall on a floor (the
  PCEDNet benchmark's TwoPlane90) looks like a stele on the ground. The ground is the largest horizontal
  level (voxel normals within ``GROUND_ANGLE`` of +z) in the lowest
  ``GROUND_BAND`` of the height range, taken together with everything below
  it. It is taken only where it is a floor under something upright. Most of
  it lies outside the footprint of what stands above it, which holds at
  least ``MIN_OBJECT_SHARE`` of the points and is at least ``MIN_UPRIGHT``
  times as tall as it is wide. A CAD part's flat bottom and a relief's flat
  background are therefore kept: the bottom face lies under the part, and
  the relief is far wider than it is tall.  Nor is a level with its
  underside scanned (``MAX_UNDERSIDE``): a floor has nothing under it.
- ``CROP``: outside the box the user gave (``--crop``), before the rest.
- ``FLOATER``: what is left unconnected to the object. Voxels are joined
  across faces, edges and corners (26-connectivity), and every component
  with fewer than ``MIN_COMPONENT_SHARE`` of the largest one's points is
  removed: floaters, far clusters, bushes with a gap to the statue, ground
  fragments cut off by the ground's removal.  So is a larger one that
  stands beside the object: mostly outside the largest component's box
  and at most ``CLUTTER_SIZE`` of its size (a shrub, a stone, a plank).

Vegetation that touches the object stays. Scattering (the surface variation
of the voxels at several scales) was measured on the lion. It marks the
statue's deep undercuts (between the paws, under the chin) as soon as it
marks the bushes, so it is not used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

__all__ = ["CELL", "CROP", "FLOATER", "GROUND", "KEPT", "REASONS", "Isolation", "VoxelStats", "decide", "merge_stats",
           "outside_box",
           "point_reasons", "voxel_stats"]

KEPT, FLOATER, GROUND, CROP = 0, 1, 2, 3
#: A voxel at the ground's level that is not flat (the foot of the object, a bush's bottom): only its
#: points within GROUND_TOLERANCE cells of the level are ground (a voxel's mark, never a point's reason).
_NEAR_GROUND = 4
#: Name of each reason a point is removed (report.json counts them by these names).
REASONS = {FLOATER: "floater", GROUND: "ground", CROP: "crop"}

#: Voxel side in radii r.
CELL = 1.0
#: Positions within a voxel are summed in units of 1/QUANT of its side (exact integer sums).
QUANT = 1024
#: A component with fewer points than this share of the largest one's is removed.
MIN_COMPONENT_SHARE = 0.2
#: So is one beside the object (the component of the largest extent): at most OVERLAP of its points within
#: the object's box and at most CLUTTER_SIZE of its size (:func:`_beside`): clutter up to 60 % of the
#: object's size, with a margin for the voxels (a box's diagonal in cells is known to a cell or two).
OVERLAP = 0.5
CLUTTER_SIZE = 0.7
#: The ground is looked for only where at least this share of the points are floaters (an uncleaned scan).
CLUTTER_SHARE = 0.001
#: Ground voxels: normal (of the 3 x 3 x 3 block about the voxel) within this many degrees of +z ...
GROUND_ANGLE = 15.0
#: ... in this lowest share of the cloud's height range; the level holds at least MIN_GROUND_SHARE of the points.
GROUND_BAND = 0.2
MIN_GROUND_SHARE = 0.03
#: What stands above the ground: at least this share of the points, at least MIN_UPRIGHT x as tall as wide.
MIN_OBJECT_SHARE = 0.3
MIN_UPRIGHT = 0.3
#: At least this share of the ground level's points lies outside the footprint of what stands on it.
MIN_OUTSIDE = 0.5
#: A floor has nothing under it: a level with at least this share of its points again directly below it
#: (in its columns of 4 x 4 cells) is a slab.
MAX_UNDERSIDE = 0.3
#: Points this close to the ground's level (in cells) are ground wherever they are.
GROUND_TOLERANCE = 0.3
#: Keys stay within +-2^20 cells of the origin (21 bits each in one int64 code).
_BITS = 21
_HALF = 1 << (_BITS - 1)


@dataclass(frozen=True)
class VoxelStats:
    """Per occupied voxel: integer key (m, 3), point count, sums of the quantised positions (m, 3) and products (m, 6).

    Products in the order xx, xy, xz, yy, yz, zz; the voxels sorted by :func:`_codes`.
    """

    keys: np.ndarray
    count: np.ndarray
    s1: np.ndarray
    s2: np.ndarray


@dataclass(frozen=True)
class Isolation:
    """The voxels removed (their codes, sorted, and the reason of each) and the ground's height (None: none)."""

    cell: float
    codes: np.ndarray
    reason: np.ndarray
    ground: float | None

    @property
    def any(self) -> bool:
        return len(self.codes) > 0


def _codes(keys: np.ndarray) -> np.ndarray:
    k = keys + _HALF
    return (k[:, 0] << (2 * _BITS)) | (k[:, 1] << _BITS) | k[:, 2]


def voxel_codes(xyz: np.ndarray, cell: float) -> np.ndarray:
    """The sorted, distinct codes of the voxels of side ``cell`` that hold ``xyz`` (:func:`voxel_keys` inverts)."""
    return np.unique(_codes(_keys(xyz, cell))) if len(xyz) else np.zeros(0, np.int64)


def voxel_keys(codes: np.ndarray) -> np.ndarray:
    """The integer keys (m, 3) of voxel ``codes``."""
    mask = (1 << _BITS) - 1
    return np.stack([(codes >> (2 * _BITS)) & mask, (codes >> _BITS) & mask, codes & mask], axis=1) - _HALF


def _keys(xyz: np.ndarray, cell: float) -> np.ndarray:
    """Voxel keys; a point farther than 2^20 cells from the origin goes to the grid's last layer.

    That far from the rest (a million radii), it is a floater: its voxel's
    sums do not matter.
    """
    k = np.floor(np.asarray(xyz, dtype=np.float64) / cell)
    return np.clip(k, -_HALF, _HALF - 1).astype(np.int64)


def _aggregate(keys, count, s1, s2) -> VoxelStats:
    if not len(keys):
        return VoxelStats(keys=keys, count=count, s1=s1, s2=s2)
    codes = _codes(keys)
    order = np.argsort(codes, kind="stable")
    codes = codes[order]
    start = np.flatnonzero(np.r_[True, codes[1:] != codes[:-1]])
    return VoxelStats(keys=keys[order][start], count=np.add.reduceat(count[order], start),
                      s1=np.add.reduceat(s1[order], start, axis=0), s2=np.add.reduceat(s2[order], start, axis=0))


def voxel_stats(xyz: np.ndarray, cell: float) -> VoxelStats:
    """The :class:`VoxelStats` of points ``xyz`` (local coordinates) on the grid of side ``cell``."""
    if not len(xyz):
        z = np.zeros((0, 3), np.int64)
        return VoxelStats(keys=z, count=np.zeros(0, np.int64), s1=z.copy(), s2=np.zeros((0, 6), np.int64))
    keys = _keys(xyz, cell)
    q = np.clip(np.floor((np.asarray(xyz, dtype=np.float64) / cell - keys) * QUANT), 0, QUANT - 1).astype(np.int64)
    codes = _codes(keys)
    order = np.argsort(codes, kind="stable")
    count, s1, s2, first = _voxel_sums(codes, order, q)
    return VoxelStats(keys=keys[first], count=count, s1=s1, s2=s2)


@nb.njit(cache=True)
def _voxel_sums(codes, order, q):  # pragma: no cover - numba
    """Per run of equal ``codes[order]``: the count, the sums of ``q`` and of its products, the run's first row.

    Integer sums: exact, so the same as :func:`_aggregate`'s over any order.
    """
    n = order.shape[0]
    m = 0
    for i in range(n):
        if i == 0 or codes[order[i]] != codes[order[i - 1]]:
            m += 1
    count = np.zeros(m, np.int64)
    s1 = np.zeros((m, 3), np.int64)
    s2 = np.zeros((m, 6), np.int64)
    first = np.empty(m, np.int64)
    g = -1
    for i in range(n):
        r = order[i]
        if i == 0 or codes[r] != codes[order[i - 1]]:
            g += 1
            first[g] = r
        x, y, z = q[r, 0], q[r, 1], q[r, 2]
        count[g] += 1
        s1[g, 0] += x
        s1[g, 1] += y
        s1[g, 2] += z
        s2[g, 0] += x * x
        s2[g, 1] += x * y
        s2[g, 2] += x * z
        s2[g, 3] += y * y
        s2[g, 4] += y * z
        s2[g, 5] += z * z
    return count, s1, s2, first


def merge_stats(parts: list) -> VoxelStats:
    """The stats of several pieces' points as one (the same whatever the pieces and their order)."""
    return _aggregate(np.concatenate([p.keys for p in parts]), np.concatenate([p.count for p in parts]),
                      np.concatenate([p.s1 for p in parts]), np.concatenate([p.s2 for p in parts]))


def _lookup(codes: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """Index of each key's voxel in ``codes`` (sorted), -1 where it is empty."""
    inside = np.all((keys >= -_HALF) & (keys < _HALF), axis=1)
    c = _codes(np.where(inside[:, None], keys, 0))
    pos = np.minimum(np.searchsorted(codes, c), max(len(codes) - 1, 0))
    return np.where(inside & (codes[pos] == c), pos, -1)


def _block_normals(st: VoxelStats, codes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per voxel: the point count, centroid (in cells) and unit normal of the 3 x 3 x 3 block about it."""
    m = len(codes)
    n = np.zeros(m, np.int64)
    s1 = np.zeros((m, 3), np.int64)
    s2 = np.zeros((m, 6), np.int64)
    pairs = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
    for off in np.stack(np.meshgrid(*[np.arange(-1, 2)] * 3, indexing="ij"), -1).reshape(-1, 3):
        j = _lookup(codes, st.keys + off)
        ok = j >= 0
        jj = j[ok]
        c, a1 = st.count[jj], st.s1[jj]
        d = off * QUANT  # the neighbour's positions in the central voxel's frame: q + off * QUANT
        n[ok] += c
        s1[ok] += a1 + c[:, None] * d
        for k, (a, b) in enumerate(pairs):
            s2[ok, k] += st.s2[jj, k] + a1[:, a] * d[b] + a1[:, b] * d[a] + c * d[a] * d[b]
    mu = s1 / n[:, None]
    cov = np.empty((m, 3, 3))
    for k, (a, b) in enumerate(pairs):
        cov[:, a, b] = cov[:, b, a] = s2[:, k] / n - mu[:, a] * mu[:, b]
    _, vec = np.linalg.eigh(cov)
    centroid = st.keys + mu / QUANT
    return n, centroid, vec[:, :, 0]


def _cells(xy: np.ndarray) -> np.ndarray:
    """Keys of the columns of 4 x 4 cells that hold the points ``xy`` (in cells)."""
    c = np.floor(xy / 4.0).astype(np.int64)
    return c[:, 0] * (1 << 32) + c[:, 1]


def _under(centroid: np.ndarray, low: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """The voxels of ``low`` that lie in the columns of ``plane``'s (directly under it)."""
    return low & np.isin(_cells(centroid[:, :2]), _cells(centroid[plane, :2]))


def _ground(st: VoxelStats, codes: np.ndarray) -> tuple[np.ndarray, np.ndarray, float | None]:
    """The ground's voxels (see the module docstring), the other voxels at its level, its height in cells."""
    none = np.zeros(len(codes), dtype=bool), np.zeros(len(codes), dtype=bool), None
    total = st.count.sum()
    n_block, centroid, normal = _block_normals(st, codes)
    z = centroid[:, 2]
    lo, hi = z.min(), z.max()
    flat = (np.abs(normal[:, 2]) > np.cos(np.radians(GROUND_ANGLE))) & (n_block >= 8)
    low = flat & (z < lo + GROUND_BAND * (hi - lo))
    if st.count[low].sum() < MIN_GROUND_SHARE * total:
        return none
    bins = np.floor(z[low] - lo).astype(np.int64)
    level = lo + np.argmax(np.bincount(bins, weights=st.count[low])) + 0.5
    near = low & (np.abs(z - level) <= 1.5)
    level = float(np.average(z[near], weights=st.count[near]))
    plane = flat & (np.abs(z - level) <= 1.5)
    if st.count[plane].sum() < MIN_GROUND_SHARE * total:
        return none
    if st.count[_under(centroid, z < level - 1.5, plane)].sum() >= MAX_UNDERSIDE * st.count[plane].sum():
        return none  # a slab with its underside scanned (a part's base), not a floor
    above = z > level + 2.0
    if st.count[above].sum() < MIN_OBJECT_SHARE * total:
        return none
    width = float(np.ptp(centroid[above, :2], axis=0).max())
    if not z[above].max() - level >= MIN_UPRIGHT * width:
        return none
    # the footprint of what stands above, on a grid of 4 cells: most of a floor lies outside it
    outside = ~np.isin(_cells(centroid[plane, :2]), _cells(centroid[above, :2]))
    if not st.count[plane][outside].sum() >= MIN_OUTSIDE * st.count[plane].sum():
        return none
    ground = plane | (z < level - 1.5)
    return ground, ~ground & (np.abs(z - level) <= 1.5), level


def _components(st: VoxelStats, codes: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """The voxels of ``keep`` in 26-connected components under MIN_COMPONENT_SHARE of the largest's points."""
    idx = np.flatnonzero(keep)
    m = len(idx)
    if m == 0:
        return np.zeros(len(codes), dtype=bool)
    sub = codes[idx]
    rows, cols = [], []
    for off in np.stack(np.meshgrid(*[np.arange(-1, 2)] * 3, indexing="ij"), -1).reshape(-1, 3):
        if tuple(off) <= (0, 0, 0):  # each pair once: the 13 offsets after (0, 0, 0)
            continue
        j = _lookup(sub, st.keys[idx] + off)
        ok = j >= 0
        rows.append(np.flatnonzero(ok))
        cols.append(j[ok])
    r, c = np.concatenate(rows), np.concatenate(cols)
    _, comp = connected_components(coo_matrix((np.ones(len(r), np.int8), (r, c)), shape=(m, m)), directed=False)
    size = np.bincount(comp, weights=st.count[idx])
    small = np.zeros(len(codes), dtype=bool)
    beside = _beside(st.keys[idx], st.count[idx], comp, size)
    small[idx] = (size[comp] < MIN_COMPONENT_SHARE * size.max()) | beside[comp]
    return small


def _beside(keys: np.ndarray, count: np.ndarray, comp: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Per component: whether it stands beside the object, as clutter does.

    The object is the component of the largest extent (the diagonal of its
    box; of the most points among equals): clutter beside a statue can
    hold more points than a statue scanned from one side, never more
    extent.  A component is beside it when at most OVERLAP of its points
    lie within the object's box (grown by a cell) and its extent is at most
    CLUTTER_SIZE of the object's: a bush, a stone or a plank next to a
    statue.  A piece as large as the object (a second fragment) stays, and
    so does what stands inside its box (a raised hand cut off by a gap).
    """
    n = len(size)
    lo = np.full((n, 3), np.iinfo(np.int64).max)
    hi = np.full((n, 3), np.iinfo(np.int64).min)
    np.minimum.at(lo, comp, keys)
    np.maximum.at(hi, comp, keys)
    diag = np.linalg.norm((hi - lo + 1).astype(np.float64), axis=1)
    main = int(np.lexsort((-size, -diag))[0])
    inside = np.all((keys >= lo[main] - 1) & (keys <= hi[main] + 1), axis=1)
    share = np.bincount(comp, weights=count * inside, minlength=n) / np.maximum(size, 1)
    out = (share <= OVERLAP) & (diag <= CLUTTER_SIZE * diag[main])
    out[main] = False
    return out


def decide(st: VoxelStats, cell: float) -> Isolation:
    """Which voxels are not the object, and why (see the module docstring)."""
    codes = _codes(st.keys)
    reason = np.zeros(len(codes), np.uint8)
    level = None
    if len(codes):
        everything = np.ones(len(codes), dtype=bool)
        small = _components(st, codes, everything)
        if st.count[small].sum() >= CLUTTER_SHARE * st.count.sum():
            # the ground is looked for under what is left of the object (clutter beside a relief lying
            # flat would otherwise stand on it, and the relief be taken for the floor)
            rest = np.flatnonzero(~small)
            sub = VoxelStats(keys=st.keys[rest], count=st.count[rest], s1=st.s1[rest], s2=st.s2[rest])
            g, nr, level = _ground(sub, codes[rest])
            ground, near = np.zeros(len(codes), bool), np.zeros(len(codes), bool)
            ground[rest[g]], near[rest[nr]] = True, True
            reason[ground] = GROUND
            reason[near] = _NEAR_GROUND
            small = _components(st, codes, ~ground)
        reason[small] = FLOATER
    gone = reason > 0
    return Isolation(cell=float(cell), codes=codes[gone], reason=reason[gone],
                     ground=None if level is None else float(level * cell))


def outside_box(xyz: np.ndarray, box, offset=None) -> np.ndarray:
    """Points outside ``box`` = (xmin, ymin, zmin, xmax, ymax, zmax); ``xyz`` local, + ``offset`` the file's."""
    b = np.asarray(box, dtype=np.float64)
    p = np.asarray(xyz, dtype=np.float64)
    if offset is not None:
        p = p + np.asarray(offset, dtype=np.float64)
    return ~np.all((p >= b[:3]) & (p <= b[3:]), axis=1)


def point_reasons(xyz: np.ndarray, iso: Isolation) -> np.ndarray:
    """Per point: why it is removed (``FLOATER``, ``GROUND``), or ``KEPT``."""
    out = np.zeros(len(xyz), np.uint8)
    if not iso.any or not len(xyz):
        return out
    j = _lookup(iso.codes, _keys(xyz, iso.cell))
    out[j >= 0] = iso.reason[j[j >= 0]]
    near = out == _NEAR_GROUND
    if near.any():
        z = np.asarray(xyz, dtype=np.float64)[near, 2] / iso.cell
        out[near] = np.where(np.abs(z - iso.ground / iso.cell) <= GROUND_TOLERANCE, GROUND, KEPT)
    return out
