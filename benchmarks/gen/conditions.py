"""Scan conditions on a labelled surface, and the truth band.

:func:`scan` thins a dense :class:`~gen.surface.Surface` to the points a
scanner would give (even, or a density that varies 4x across the part; the
whole, or one side with the underside missing), adds clutter beside it and
Gaussian noise in units of the scan's own mean spacing.  The truth stays
with the points (the labels of the noise-free positions, as the PCEDNet
noisy sets keep theirs).

The truth band, ``TRUTH_BAND`` = 1.0 mean spacing each side of a truth
curve, was set by the PCEDNet ABC files here (4 files), two ways:

- the share of points that are truth: 2.4, 7.0, 7.7 and 11.9 % there
  (median 7.3 %); 5.8 % on the generated CAD parts (median over 262; 4.9 %
  on the "mixed" ones), 1.2 spacings would match it;
- how far a truth point lies from the nearest non-truth point: a median
  0.99-1.22 and at most 1.46-1.73 spacings there; a median 1.56 (max 3.8,
  the rims of thin parts) on the clean generated CAD parts
  (``benchmarks/generated.py --band``), so a narrower band would match it.

The two disagree in direction (the PCEDNet files are sampled more evenly
than uniform random points); 1.0 sits between them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from gen.surface import Surface

#: Half-width of the truth band, in mean spacings of the scan.
TRUTH_BAND = 1.0
NOISE_LEVELS = (0.0, 0.1, 0.25, 0.5, 1.0)
#: Points per spacing^2 of a uniform random sample (its mean nearest-neighbour distance is 0.5 / sqrt(density)).
DENSITY = 0.25


@dataclass
class Scan:
    """A generated scan: what the method is given and the exact truth of each point.

    ``edge_dist`` and ``border_dist`` are in mean spacings of the clean scan;
    ``truth`` is 1 (convex, ridge) / 2 (concave, valley) within ``TRUTH_BAND``
    of a truth curve, else 0; clutter points have truth 0 and NaN normals.
    """

    xyz: np.ndarray
    normals: np.ndarray
    truth: np.ndarray
    edge_dist: np.ndarray
    border_dist: np.ndarray
    clutter: np.ndarray
    spacing: float
    meta: dict


def mean_spacing(points: np.ndarray) -> float:
    """The mean distance of a point to its nearest neighbour (d-bar, as stoneline measures it)."""
    d, _ = cKDTree(points).query(points, 2, workers=-1)
    return float(d[:, 1].mean())


def _bush(rng, centre, size, spacing):
    """A shrub as a scanner sees it: leaves (small discs at random attitudes) in the outer shell of a ball.

    ``size``: the diagonal of its box, as the object's size is measured (the ball's diameter is size / sqrt 3).
    """
    size = size / np.sqrt(3.0)
    leaf = rng.uniform(1.5, 4.0) * spacing
    count = max(int(2 * (size / 2) ** 2 / leaf ** 2), 4)  # the ball's surface covered about twice
    c = rng.normal(size=(count, 3))
    c = centre + c / np.linalg.norm(c, axis=1, keepdims=True) * (size / 2) * rng.uniform(0.75, 1.0, (count, 1))
    per = max(int(DENSITY * np.pi * leaf * leaf / (spacing * spacing)), 3)
    nrm = rng.normal(size=(count, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    u = np.cross(nrm, rng.normal(size=(count, 3)))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(nrm, u)
    r = leaf * np.sqrt(rng.random((count, per)))
    a = rng.uniform(0, 2 * np.pi, (count, per))
    pts = c[:, None, :] + (r * np.cos(a))[..., None] * u[:, None, :] + (r * np.sin(a))[..., None] * v[:, None, :]
    return pts.reshape(-1, 3)


def _slab(rng, centre, size, spacing):
    """A plank or stone: the surface of a box at a random attitude, sampled at ``spacing``.

    ``size``: the diagonal of its axis-aligned bounding box, as the object's size is measured.
    """
    dims = np.array([1.0, rng.uniform(0.2, 0.8), rng.uniform(0.05, 0.5)])
    dims *= size / np.linalg.norm(dims)
    rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    area = 2 * (dims[0] * dims[1] + dims[1] * dims[2] + dims[0] * dims[2])
    m = int(DENSITY * area / (spacing * spacing))
    face = rng.choice(6, size=m, p=np.repeat([dims[0] * dims[1], dims[1] * dims[2], dims[0] * dims[2]], 2) / area)
    p = (rng.random((m, 3)) - 0.5) * dims
    axis = np.array([2, 2, 0, 0, 1, 1])[face]
    p[np.arange(m), axis] = np.where(face % 2 == 0, -0.5, 0.5) * dims[axis]
    p = p @ rot.T
    return centre + p * (size / max(float(np.linalg.norm(np.ptp(p, axis=0))), 1e-300))


def clutter_points(rng, xyz: np.ndarray, spacing: float, count: int) -> np.ndarray:
    """``count`` clutter components 10-60 % of the object's size, beside it (touching to 0.5 sizes away).

    Sizes are the diagonals of the bounding boxes, the object's and each component's.
    """
    lo, hi = xyz.min(0), xyz.max(0)
    size = float(np.linalg.norm(hi - lo))
    centre = (lo + hi) / 2
    out = []
    for _ in range(count):
        s = size * rng.uniform(0.1, 0.6)
        d = rng.normal(size=3)
        d[2] *= 0.3
        d /= np.linalg.norm(d)
        # from the centre out to the box's extent along d, then a gap of 0 to 0.5 object sizes
        reach = float(np.min(np.where(np.abs(d) > 1e-9, (hi - lo) / 2 / np.maximum(np.abs(d), 1e-9), np.inf)))
        c = centre + d * (reach + s / 2 + rng.uniform(0.0, 0.5) * size)
        out.append((_bush if rng.random() < 0.6 else _slab)(rng, c, s, spacing))
    return np.concatenate(out) if out else np.zeros((0, 3))


def scan(surface: Surface, rng: np.random.Generator, n: int, *, noise: float = 0.0, uneven: bool = False,
         one_sided: bool = False, clutter: int = 0) -> Scan:
    """About ``n`` object points of ``surface`` as scanned, with ``clutter`` components and ``noise`` spacings."""
    pts, nrm = surface.points, surface.normals
    keep = np.ones(len(pts), dtype=bool)
    meta = {"family": surface.family, "variant": surface.variant, "noise": noise, "uneven": uneven,
            "one_sided": one_sided, "clutter": clutter, **surface.info}
    if one_sided:
        # the underside unseen: the surface facing down (normal below -17 deg), seen from above
        keep &= nrm[:, 2] > -0.3
    weight = np.ones(len(pts))
    if uneven:
        # density falls 4x linearly across the part along a random direction
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        x = pts @ d
        weight = 0.25 + 0.75 * (x - x.min()) / max(np.ptp(x), 1e-300)
    cand = np.flatnonzero(keep)
    take = min(n, len(cand))
    p = weight[cand] / weight[cand].sum()
    rows = np.sort(rng.choice(cand, size=take, replace=False, p=p))
    xyz, normals = pts[rows], nrm[rows]
    spacing = mean_spacing(xyz)
    edge = surface.edge_dist[rows] / spacing
    border = (surface.border_dist[rows] / spacing) if surface.border_dist is not None else np.full(take, np.inf)
    truth = np.where(edge <= TRUTH_BAND, surface.edge_kind[rows], 0).astype(np.uint8)
    extra = clutter_points(rng, xyz, spacing, clutter) if clutter else np.zeros((0, 3))
    is_clutter = np.r_[np.zeros(take, bool), np.ones(len(extra), bool)]
    xyz = np.concatenate([xyz, extra])
    if noise > 0:
        xyz = xyz + rng.normal(scale=noise * spacing, size=xyz.shape)
    nan3 = np.full((len(extra), 3), np.nan)
    meta.update(points=len(xyz), object_points=take, spacing=spacing,
                truth_share=float(np.mean(truth[:take] > 0)), clutter_points=len(extra))
    return Scan(xyz=xyz, normals=np.concatenate([normals, nan3]), truth=np.r_[truth, np.zeros(len(extra), np.uint8)],
                edge_dist=np.r_[edge, np.full(len(extra), np.inf)],
                border_dist=np.r_[border, np.full(len(extra), np.inf)],
                clutter=is_clutter, spacing=spacing, meta=meta)
