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


@pytest.mark.slow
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
    with pytest.raises(InvalidParameterError, match="^boundary_angle must be"):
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


# ---------------------------------------------------------------- the robust test (the default)


def _uneven_square_mesh(rng, m=900):
    """[0, 1]^2 triangulated over random vertices crowded toward (0, 0): triangle areas vary ~1000x."""
    from scipy.spatial import Delaunay

    t = rng.uniform(0, 1, (4, 30))
    xy = np.r_[rng.uniform(0, 1, (m, 2)) ** 2, [[0, 0], [1, 0], [0, 1], [1, 1]],
               np.c_[t[0], 0 * t[0]], np.c_[t[1], 1 + 0 * t[1]], np.c_[0 * t[2], t[2]], np.c_[1 + 0 * t[3], t[3]]]
    return xy, Delaunay(xy).simplices


def _relief_patch(rng, n):
    """An open heightfield patch over [0, 1]^2 (a mesh of uneven triangles, sampled); distance to the square's edge."""
    from stoneline.cloud import PointCloud
    from stoneline.io import sample_surface

    xy, tri = _uneven_square_mesh(rng)
    z = 0.05 * np.sin(6 * xy[:, 0]) * np.cos(5 * xy[:, 1])
    pts = sample_surface(PointCloud(xyz=np.c_[xy, z], faces=tri), n, seed=int(rng.integers(1 << 30))).xyz
    edge = np.minimum.reduce([pts[:, 0], 1 - pts[:, 0], pts[:, 1], 1 - pts[:, 1]])
    return pts, edge


def _uneven_box(rng, n):
    """The closed box [0, 2] x [0, 1] x [0, 0.5], each face a mesh of very uneven triangles, sampled."""
    from scipy.spatial import Delaunay

    from stoneline.cloud import PointCloud
    from stoneline.io import sample_surface

    hi = np.array([2.0, 1.0, 0.5])
    verts, faces = [], []
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        for side in (0.0, hi[axis]):
            s = np.r_[rng.uniform(0, 1, (60, 2)) ** 3, [[0, 0], [1, 0], [0, 1], [1, 1]]]
            q = np.zeros((len(s), 3))
            q[:, u], q[:, v], q[:, axis] = s[:, 0] * hi[u], s[:, 1] * hi[v], side
            faces.append(Delaunay(s).simplices + sum(len(x) for x in verts))
            verts.append(q)
    mesh = PointCloud(xyz=np.concatenate(verts), faces=np.concatenate(faces))
    return sample_surface(mesh, n, seed=int(rng.integers(1 << 30))).xyz


def test_half_disc_shift():
    from stoneline.method.boundary import half_disc_shift

    assert np.isclose(half_disc_shift(0.0), 4 / (3 * np.pi))
    assert half_disc_shift(1.0) == 0.0
    # against a fine grid of the cut disc
    g = np.stack(np.meshgrid(np.linspace(-1, 1, 801), np.linspace(-1, 1, 801)), -1).reshape(-1, 2)
    g = g[(np.hypot(*g.T) <= 1) & (g[:, 0] <= 0.5)]
    assert abs(np.linalg.norm(g.mean(0)) - half_disc_shift(0.5)) < 2e-3


def test_closed_uneven_box_has_almost_no_boundary(rng):
    """Closed: at most 0.1 % boundary points by the robust test (the angle criterion alone: several times more)."""
    from stoneline.labels import BOUNDARY
    from stoneline.method.params import DetectParams
    from stoneline.method.run import detect_points

    pts = _uneven_box(rng, 30000)
    robust = np.mean(detect_points(pts, DetectParams()).labels == BOUNDARY)
    angle = np.mean(detect_points(pts, DetectParams(boundary_test="angle")).labels == BOUNDARY)
    assert robust <= 0.001
    assert angle > 3 * max(robust, 0.001)


def test_open_relief_boundary_lies_on_its_border(rng):
    """Open patch from uneven triangles: >= 90 % of the boundary points within 3 spacings of the edge,
    and the edge found."""
    from scipy.spatial import cKDTree

    from stoneline.labels import BOUNDARY
    from stoneline.method.params import DetectParams
    from stoneline.method.run import detect_points

    pts, edge = _relief_patch(rng, 30000)
    spacing = cKDTree(pts).query(pts, 2)[0][:, 1].mean()
    b = detect_points(pts, DetectParams()).labels == BOUNDARY
    assert np.mean(edge[b] < 3 * spacing) >= 0.9
    rim = edge < 0.5 * spacing
    found = cKDTree(pts[b]).query(pts[rim], distance_upper_bound=3 * spacing)[0] < np.inf
    assert found.mean() >= 0.85  # nearly every stretch of the edge has a boundary point
    angle = detect_points(pts, DetectParams(boundary_test="angle")).labels == BOUNDARY
    assert np.mean(edge[angle] < 3 * spacing) < 0.8  # the angle criterion alone: much of it inside


def test_robust_mask_special_cases():
    """A line (no area) is all border, as by the angle criterion; an undefined normal is not; a lone point is."""
    from stoneline.method.boundary import robust_boundary_mask

    t = np.linspace(0, 1, 50)
    pts = np.c_[t, 2 * t, 3 * t]
    nbh = radius_neighbors(pts, 0.1, 16, reach=1.5)
    nrm = np.tile(np.cross([1.0, 2, 3], [0, 0, 1]) / np.linalg.norm(np.cross([1.0, 2, 3], [0, 0, 1])), (50, 1))
    nrm[7] = np.nan
    m = robust_boundary_mask(pts, nrm, nbh.idx, nbh.counts_reach)
    assert m.sum() == 49 and not m[7]
    lone = robust_boundary_mask(np.zeros((1, 3)), np.array([[0.0, 0, 1]]), np.zeros((1, 1), np.int32),
                                np.ones(1, int))
    assert lone.all()
    with pytest.raises(InvalidParameterError, match="^boundary_angle must be"):
        robust_boundary_mask(pts, nrm, nbh.idx, nbh.counts_reach, 0.0)


def test_robust_mask_on_a_plane_patch(rng):
    """A jittered grid on the unit square: the robust border is a band within 3 spacings, along all sides."""
    from stoneline.method.boundary import robust_boundary_mask

    pts = open_square(rng, 10000)
    nbh, nrm = _setup(pts)
    m = robust_boundary_mask(pts, nrm, nbh.idx, nbh.counts_reach)
    edge = np.minimum.reduce([pts[:, 0], 1 - pts[:, 0], pts[:, 1], 1 - pts[:, 1]])
    assert edge[m].max() < 3 / 100 and m[edge < 0.5 / 100].mean() > 0.9


def test_the_robust_test_widens_the_halo_by_2_5_r():
    """It reads its neighbours' evidence (1.5 r away, each from 1.5 r about it): 3 r, r beyond the 2 r before it;
    its band the robust test of the neighbours 1.5 r away: 2.5 r beyond."""
    from stoneline.method.params import PRESETS, DetectParams, LineParams
    from stoneline.method.stages import STAGES, Context, halo_width

    def halo(d):
        return halo_width(STAGES, Context(detect=d, lines=LineParams()), 0.5)
    assert halo(DetectParams()) - halo(DetectParams(boundary_test="angle")) == pytest.approx(2.5 * 0.5)
    assert PRESETS["paper"].boundary_test == "angle" and DetectParams().boundary_test == "robust"


def test_the_band_fills_the_robust_borders_gaps_and_nothing_inside(rng):
    """Uniform random points on the unit square: the band adds the angle criterion's border points next to
    robust ones (the lines grow from it), none of its scattered interior points."""
    from stoneline.method.boundary import max_angle_gap, robust_boundary

    pts = np.c_[rng.uniform(0, 1, (20000, 2)), np.zeros(20000)]
    nbh, nrm = _setup(pts)
    mask, band = robust_boundary(pts, nrm, nbh.idx, nbh.counts_reach)
    edge = np.minimum.reduce([pts[:, 0], 1 - pts[:, 0], pts[:, 1], 1 - pts[:, 1]])
    spacing = 0.5 / np.sqrt(len(pts))
    assert np.all(band[mask])
    rim = edge < spacing
    assert band[rim].mean() > mask[rim].mean() + 0.02
    angle = max_angle_gap(pts, nrm, nbh.idx, nbh.counts_reach) > np.pi / 2
    inside = edge > 4 * nbh.radius
    assert angle[inside].any() and not band[inside].any()
