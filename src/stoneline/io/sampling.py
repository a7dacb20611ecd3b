"""Uniform sampling of points on a triangle mesh."""

from __future__ import annotations

import numbers

import numpy as np

from stoneline.cloud import PointCloud
from stoneline.errors import InvalidInputError, InvalidParameterError


def sample_surface(cloud: PointCloud, n: int, seed: int = 0) -> PointCloud:
    """Sample points uniformly (by area) on the triangles of a mesh.

    Parameters
    ----------
    cloud : PointCloud
        Must have ``faces`` ((m, 3) int, indices into ``cloud.xyz``).
    n : int
        Number of samples, >= 1.
    seed : int, default=0
        Seed of the generator; the same seed gives the same samples.

    Returns
    -------
    samples : PointCloud
        ``xyz`` (n, 3) in the same local frame and with the same ``offset``
        as ``cloud``; ``normals`` (n, 3) the unit normal of the sampled
        face (orientation from the vertex order, right-hand rule);
        ``fields["face_index"]`` (n,) int64; ``viewpoint`` and ``source``
        copied; no faces.

    Raises
    ------
    InvalidInputError
        No faces, faces indexing missing vertices, or zero total area.
    InvalidParameterError
        ``n`` not a positive integer.
    """
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
        raise InvalidParameterError(f"sample_surface: n must be a positive integer, got {n!r}")
    if cloud.faces is None or len(cloud.faces) == 0:
        raise InvalidInputError(f"{cloud.source}: has no faces to sample")
    faces = np.asarray(cloud.faces, dtype=np.int64)
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise InvalidInputError(f"{cloud.source}: faces must be (m, 3), found {faces.shape}")
    if faces.min() < 0 or faces.max() >= len(cloud.xyz):
        raise InvalidInputError(
            f"{cloud.source}: faces reference vertices outside 0..{len(cloud.xyz) - 1}"
        )
    a = cloud.xyz[faces[:, 0]]
    e1 = cloud.xyz[faces[:, 1]] - a
    e2 = cloud.xyz[faces[:, 2]] - a
    cross = np.cross(e1, e2)
    double_area = np.linalg.norm(cross, axis=1)
    double_area = np.where(np.isfinite(double_area), double_area, 0.0)
    cum = np.cumsum(double_area)
    total = cum[-1] if len(cum) else 0.0
    if not total > 0.0:
        raise InvalidInputError(f"{cloud.source}: mesh has zero surface area to sample")
    rng = np.random.default_rng(seed)
    r = rng.random(n) * total
    fi = np.minimum(np.searchsorted(cum, r, side="right"), len(cum) - 1)
    u = rng.random(n)
    v = rng.random(n)
    flip = u + v > 1.0
    u = np.where(flip, 1.0 - u, u)
    v = np.where(flip, 1.0 - v, v)
    pts = a[fi] + u[:, None] * e1[fi] + v[:, None] * e2[fi]
    normals = cross[fi] / double_area[fi][:, None]
    return PointCloud(
        xyz=pts,
        offset=cloud.offset.copy(),
        normals=normals,
        fields={"face_index": fi.astype(np.int64)},
        viewpoint=None if cloud.viewpoint is None else np.array(cloud.viewpoint, dtype=float),
        source=cloud.source,
    )
