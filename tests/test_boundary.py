"""The angle criterion's largest gap against a sort-based reference."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import open_square, sphere

from stoneline.errors import InvalidParameterError
from stoneline.method.boundary import boundary_mask, max_angle_gap
from stoneline.method.neighbors import estimate_radius, radius_neighbors
from stoneline.method.normals import orient_normals, pca_normals


def _reference_gap(points, normals, idx, counts):
    gap = np.full(len(points), np.nan)
    for i in range(len(points)):
        n = normals[i]
        if not np.isfinite(n).all():
            continue
        a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        u = np.cross(a, n)
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
        d = points[idx[i, :counts[i]]] - points[i]
        pu, pv = d @ u, d @ v
        keep = (pu != 0) | (pv != 0)
        if not keep.any():
            gap[i] = 2 * np.pi
            continue
        ang = np.sort(np.arctan2(pv[keep], pu[keep]))
        gap[i] = max(ang[0] + 2 * np.pi - ang[-1], np.diff(ang).max(initial=0.0))
    return gap


def _setup(pts, k=16):
    r = estimate_radius(pts, k)
    nbh = radius_neighbors(pts, r, 2 * k, reach=1.5)
    nrm, _, _ = pca_normals(pts, nbh.idx, nbh.counts)
    nrm, _ = orient_normals(pts, nrm, nbh.idx)
    return nbh, nrm


@pytest.mark.parametrize("shape", ["square", "sphere", "noisy"])
def test_gap_matches_sorted_angles(rng, shape):
    pts = {"square": lambda: open_square(rng, 4000), "sphere": lambda: sphere(rng, 4000),
           "noisy": lambda: rng.uniform(size=(4000, 3)) * [1.0, 1.0, 0.05]}[shape]()
    nbh, nrm = _setup(pts)
    for counts in (nbh.counts, nbh.counts_reach):
        got = max_angle_gap(pts, nrm, nbh.idx, counts)
        want = _reference_gap(pts, nrm, nbh.idx, counts)
        assert np.array_equal(np.isnan(got), np.isnan(want))
        ok = np.isfinite(want)
        assert np.max(np.abs(got[ok] - want[ok])) < 1e-13


def test_gap_special_cases():
    pts = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [0, 0, 0], [2, 0, 0]])
    nrm = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
    idx = np.array([[0, 1, 2, 3, 4, 5], [1, 0, -1, -1, -1, -1], [2, -1, -1, -1, -1, -1], [3, 0, 5, -1, -1, -1],
                    [4, 0, 1, 2, -1, -1], [5, 0, -1, -1, -1, -1], [6, 1, -1, -1, -1, -1]], dtype=np.int32)
    counts = np.array([6, 2, 1, 3, 4, 2, 2])
    nrm[6] = np.nan
    gap = max_angle_gap(pts, nrm, idx, counts)
    assert np.isclose(gap[0], np.pi / 2)  # four directions, a duplicate ignored
    assert gap[1] == 2 * np.pi  # one neighbour: the whole turn
    assert gap[2] == 2 * np.pi  # alone
    assert gap[3] == 2 * np.pi  # a neighbour and its duplicate: one direction
    assert np.isclose(gap[4], 1.75 * np.pi)  # neighbours at 45 and 90 deg (twice): all but 45 deg empty
    assert gap[5] == 2 * np.pi  # only a duplicate of itself
    assert np.isnan(gap[6])
    assert list(boundary_mask(gap, 90.0)) == [False, True, True, True, True, True, False]
    with pytest.raises(InvalidParameterError, match="boundary-angle"):
        boundary_mask(gap, 0.0)


def test_gap_with_evenly_spread_neighbours():
    """Equal gaps (the buckets' worst case): every gap is the answer."""
    for m in (2, 3, 5, 16, 31):
        t = 2 * np.pi * np.arange(m) / m + 0.1
        pts = np.r_[[[0.0, 0, 0]], np.c_[np.cos(t), np.sin(t), np.zeros(m)]]
        idx = np.arange(m + 1, dtype=np.int32)[None]
        idx = np.r_[idx, np.full((m, m + 1), -1, dtype=np.int32)]
        gap = max_angle_gap(pts, np.tile([0.0, 0, 1], (m + 1, 1)), idx, np.r_[m + 1, np.zeros(m, int)])
        assert abs(gap[0] - 2 * np.pi / m) < 1e-12
