"""Detection on synthetic shapes with analytic answers (DESIGN §2 steps 1-7)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import cube, open_square, plane, pocket_box, sphere

from stoneline.errors import InvalidParameterError
from stoneline.labels import BOUNDARY, NONE, RIDGE, VALLEY
from stoneline.method.params import PRESETS, DetectParams
from stoneline.method.run import detect_points


def test_plane_has_no_features_and_constant_normals(rng):
    pts = plane(rng)
    det = detect_points(pts, DetectParams(boundary_angle=180.0))
    assert not np.isin(det.labels, (RIDGE, VALLEY)).any()
    assert np.allclose(np.abs(det.normals[:, 2]), 1.0, atol=1e-9)
    assert np.all(det.normals[:, 2] > 0)  # seed toward +z
    assert len(np.unique(np.sign(det.normals[:, 2]))) == 1


def test_sphere_normals_radial_outward_no_features(rng):
    pts = sphere(rng)
    det = detect_points(pts, DetectParams())
    radial = pts / np.linalg.norm(pts, axis=1, keepdims=True)
    dots = np.einsum("ij,ij->i", det.normals, radial)
    assert dots.min() > 0.99
    assert not (det.labels != NONE).any()


def test_cube_edges_are_ridges(rng):
    pts = cube(rng)
    det = detect_points(pts, DetectParams())
    # distance to the nearest edge: the second-largest |coordinate| near 1
    a = np.sort(np.abs(pts), axis=1)
    near_edge = a[:, 1] > 1 - 0.5 * det.radius
    far = a[:, 1] < 1 - 2 * det.radius
    assert np.mean(det.labels[near_edge] == RIDGE) > 0.85
    assert not np.isin(det.labels[far], (RIDGE, VALLEY)).any()
    assert np.mean(det.labels == VALLEY) < 1e-3
    assert np.mean(det.labels == BOUNDARY) < 0.02  # closed: (almost) no boundary
    # normals outward: along the dominant axis of each face point
    face = far
    dom = np.argmax(np.abs(pts[face]), axis=1)
    assert np.all(det.normals[face][np.arange(face.sum()), dom] * pts[face][np.arange(face.sum()), dom] > 0)


def test_pocket_floor_edges_are_valleys(rng):
    pts = pocket_box(rng)
    det = detect_points(pts, DetectParams())
    x, y, z = pts.T
    inside = (np.abs(x) <= 0.5 + 1e-9) & (np.abs(y) <= 0.5 + 1e-9)
    edge_xy = np.maximum(np.abs(x), np.abs(y))
    r = det.radius
    floor_edge = inside & (np.abs(z - 0.1) < 0.4 * r) & (np.abs(edge_xy - 0.5) < 0.4 * r) & (np.abs(x) < 0.4) | \
        inside & (np.abs(z - 0.1) < 0.4 * r) & (np.abs(edge_xy - 0.5) < 0.4 * r) & (np.abs(y) < 0.4)
    rim = (np.abs(z - 0.5) < 0.4 * r) & (np.abs(edge_xy - 0.5) < 0.4 * r) & ((np.abs(x) < 0.4) | (np.abs(y) < 0.4))
    assert floor_edge.sum() > 50 and rim.sum() > 50
    assert np.mean(det.labels[floor_edge] == VALLEY) > 0.9
    assert np.mean(det.labels[rim] == RIDGE) > 0.9


def test_open_square_boundary_only_on_border(rng):
    pts = open_square(rng)
    det = detect_points(pts, DetectParams())
    d_border = np.minimum(np.minimum(pts[:, 0], 1 - pts[:, 0]), np.minimum(pts[:, 1], 1 - pts[:, 1]))
    b = det.labels == BOUNDARY
    assert b.any()
    assert d_border[b].max() < det.radius
    on_border = d_border < 0.2 * det.radius
    assert np.mean(b[on_border]) > 0.95


@pytest.mark.parametrize("transform", ["translate", "scale"])
def test_translation_and_scale_change_no_label(rng, transform):
    pts = pocket_box(rng, 20000)
    base = detect_points(pts, DetectParams()).labels
    moved = pts + 1e6 if transform == "translate" else pts * 1000.0
    if transform == "translate":
        from stoneline.cloud import PointCloud

        cloud = PointCloud.from_global(moved)  # georeferenced: the offset is taken out
        moved = cloud.xyz
    other = detect_points(moved, DetectParams()).labels
    assert np.array_equal(base, other)


def test_point_order_does_not_change_labels(rng):
    pts = cube(rng, 8000)
    base = detect_points(pts, DetectParams()).labels
    perm = rng.permutation(len(pts))
    other = detect_points(pts[perm], DetectParams()).labels
    assert np.mean(other == base[perm]) > 0.99


@pytest.mark.parametrize(
    "kwargs, option",
    [({"neighbors": 2}, "neighbors"), ({"radius": -1.0}, "radius"), ({"percentile": 0.0}, "percentile"),
     ({"boundary_angle": 0.0}, "boundary-angle"), ({"weights": "magic"}, "weights"), ({"mu_r": 0.0}, "mu-r"),
     ({"toward": (0, 0, 0)}, "toward"), ({"sigma": -1.0}, "sigma")],
)
def test_invalid_params_name_the_option(kwargs, option):
    with pytest.raises(InvalidParameterError, match=f"--{option}"):
        DetectParams(**kwargs)


def test_paper_preset_runs_and_flags_its_share(rng):
    pts = cube(rng, 8000)
    det = detect_points(pts, PRESETS["paper"])
    share = np.isin(det.labels, (RIDGE, VALLEY)).mean()
    assert 0.15 < share <= 0.2 + 1e-9


@pytest.mark.parametrize("make", [cube, pocket_box, open_square])
def test_grid_and_kdtree_neighbourhoods_give_the_same_detection(rng, monkeypatch, make):
    import stoneline.method.neighbors as nbr

    pts = make(rng, 12000)
    grid = detect_points(pts, DetectParams())
    monkeypatch.setattr(nbr, "_GRID_MAX_AXIS", 0)  # the KD-tree fallback
    tree = detect_points(pts, DetectParams())
    assert np.array_equal(grid.labels, tree.labels)
    assert np.array_equal(grid.normals, tree.normals)
    assert np.array_equal(grid.score, tree.score, equal_nan=True)
    assert np.array_equal(grid.local_spacing, tree.local_spacing, equal_nan=True)
    assert grid.info.truncated_neighborhoods == tree.info.truncated_neighborhoods
