"""A dense, exactly labelled sample of a surface: what every family of the generator returns."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

#: Kinds of the nearest truth curve (the labels of stoneline.labels: ridge 1, valley 2).
NONE, CONVEX, CONCAVE = 0, 1, 2


@dataclass
class Surface:
    """Points sampled uniformly by area on a surface, with their exact truth.

    Attributes
    ----------
    points : (n, 3) float ndarray
        Samples, uniform by area.
    normals : (n, 3) float ndarray
        The exact outward unit normals.
    edge_dist : (n,) float ndarray
        Distance of each sample to the nearest truth curve (a sharp edge, a
        groove edge or centre line); inf where the surface has none.
    edge_kind : (n,) int8 ndarray
        Kind of that curve: CONVEX (ridge), CONCAVE (valley), NONE.
    area : float
        The surface's area (the spacing of n samples is about sqrt(area / n)).
    family, variant : str
        What made it.
    info : dict
        Family-specific facts (dimensions, thickness in spacings, ...), JSON-able.
    border_dist : (n,) float ndarray or None
        Distance to the surface's own border (an open patch); None = closed.
    """

    points: np.ndarray
    normals: np.ndarray
    edge_dist: np.ndarray
    edge_kind: np.ndarray
    area: float
    family: str
    variant: str
    info: dict = field(default_factory=dict)
    border_dist: np.ndarray | None = None


def curve_distance(points: np.ndarray, curves: list, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Distance of ``points`` to the nearest of ``curves`` and that curve's kind.

    ``curves``: a list of ((m, 3) polyline vertices, kind); each polyline is
    resampled every ``step`` (a small fraction of the spacing), so the
    distance is exact to ``step`` / 2.
    """
    samples, kinds = [], []
    for verts, kind in curves:
        verts = np.asarray(verts, float)
        for a, b in zip(verts[:-1], verts[1:]):
            m = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
            t = np.linspace(0.0, 1.0, m + 1)[:, None]
            samples.append(a + t * (b - a))
            kinds.append(np.full(m + 1, kind, np.int8))
    if not samples:
        return np.full(len(points), np.inf), np.zeros(len(points), np.int8)
    s = np.concatenate(samples)
    d, i = cKDTree(s).query(points, workers=-1)
    return d, np.concatenate(kinds)[i]


def sample_triangles(vertices: np.ndarray, faces: np.ndarray, n: int, rng: np.random.Generator,
                     face_normals: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` points uniform by area on a triangle mesh: points, the faces they lie on, barycentrics."""
    v = np.asarray(vertices, float)
    tri = v[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    f = rng.choice(len(faces), size=n, p=area / area.sum())
    u, w = rng.random(n), rng.random(n)
    flip = u + w > 1
    u[flip], w[flip] = 1 - u[flip], 1 - w[flip]
    bary = np.stack([1 - u - w, u, w], axis=1)
    pts = np.einsum("nk,nkd->nd", bary, tri[f])
    return pts, f, bary
