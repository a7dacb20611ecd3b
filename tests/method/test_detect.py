"""Detection on synthetic shapes with analytic answers (docs/method.md steps 1-7)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import cube, open_square, plane, pocket_box, sphere
from scipy.spatial import cKDTree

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
    on_edge = a[:, 1] > 1 - 0.1 * det.radius
    near_edge = a[:, 1] > 1 - 0.5 * det.radius
    far = a[:, 1] < 1 - 2 * det.radius
    # a thin band (non-maximum suppression): most points on an edge, every feature point near one
    assert np.mean(det.labels[on_edge] == RIDGE) > 0.7
    assert np.isin(det.labels, (RIDGE, VALLEY))[~near_edge].mean() < 2e-3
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
    for band, kind in ((floor_edge, VALLEY), (rim, RIDGE)):
        lab = det.labels[band]
        feat = lab[np.isin(lab, (RIDGE, VALLEY))]
        assert len(feat) > 0.4 * len(lab)  # the band within 0.4 r is about twice the suppressed one
        assert np.mean(feat == kind) > 0.97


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
     ({"boundary_angle": 0.0}, "boundary_angle"), ({"weights": "magic"}, "weights"), ({"mu_r": 0.0}, "mu_r"),
     ({"toward": (0, 0, 0)}, "toward"), ({"sigma": -1.0}, "sigma")],
)
def test_invalid_params_name_the_option(kwargs, option):
    with pytest.raises(InvalidParameterError, match=f"^{option} ") as info:
        DetectParams(**kwargs)
    assert info.value.params[0] == option


def test_paper_preset_runs_and_flags_its_share(rng):
    pts = cube(rng, 8000)
    det = detect_points(pts, PRESETS["paper"])
    share = np.isin(det.labels, (RIDGE, VALLEY)).mean()
    assert 0.15 < share <= 0.2 + 1e-9


@pytest.mark.slow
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


# ---------------------------------------------------------------- noise, smooth curvature, shallow relief


def test_noisy_cube_edges_found_faces_not(rng):
    """Gaussian noise of 0.5 mean spacing: the radius grows with the noise; the edges stay, the faces stay clean."""
    pts = cube(rng)
    sp = cKDTree(pts).query(pts, k=2)[0][:, 1].mean()
    noisy = pts + rng.normal(0, 0.5 * sp, pts.shape)
    det = detect_points(noisy, DetectParams())
    fixed = detect_points(noisy, DetectParams(noise_tolerance=None))
    assert det.radius > 1.3 * fixed.radius
    a = np.sort(np.abs(pts), axis=1)
    to_edge = 1 - a[:, 1]
    assert np.mean(det.labels[to_edge < sp] == RIDGE) > 0.6
    assert np.isin(det.labels[to_edge > det.radius], (RIDGE, VALLEY)).mean() < 0.02
    flagged = np.isin(det.labels, (RIDGE, VALLEY))
    assert np.mean(to_edge[flagged] < 2 * sp) > 0.6
    near = flagged & (to_edge < 2 * sp)
    assert np.mean(det.labels[near] == RIDGE) > 0.95  # convex edges stay ridges under the noise (issue 14: 0.95)


@pytest.mark.slow
@pytest.mark.parametrize("n", [1000, 2000, 4000])
def test_small_sphere_and_cylinder_have_no_crease(n):
    """Curvature radius 3-8 r: a uniform |s| of smooth curvature is no crease (the median contrast)."""
    rng = np.random.default_rng(n)
    v = rng.normal(size=(n, 3))
    ball = v / np.linalg.norm(v, axis=1, keepdims=True)
    t = rng.uniform(0, 2 * np.pi, n)
    tube = np.c_[np.cos(t), np.sin(t), rng.uniform(-2, 2, n)]
    for pts in (ball, tube):
        det = detect_points(pts, DetectParams())
        assert 1.0 / det.radius < 9
        assert np.isin(det.labels, (RIDGE, VALLEY)).mean() < 0.005  # a few isolated points at most, no line
        # a relative rule instead of the angle and noise floors flags the upper tail of the uniform response
        assert np.isin(detect_points(pts, DetectParams(sigma=1.5, min_angle=0, noise_floor=0)).labels,
                       (RIDGE, VALLEY)).mean() > 0.05


def test_v_grooves_of_three_depths_are_valleys():
    """Grooves 1, 2 and 4 mean spacings deep (walls 4 spacings wide): each bottom is found, the flat is not."""
    rng = np.random.default_rng(3)
    n = 40_000
    xy = rng.uniform(0, 1, (n, 2))
    sp = 0.5 / np.sqrt(n)  # mean nearest-neighbour distance of uniform points
    centres, depths, w = (0.2, 0.5, 0.8), (1, 2, 4), 4 * sp
    z = np.zeros(n)
    for c, d in zip(centres, depths):
        z -= d * sp * np.clip(1 - np.abs(xy[:, 0] - c) / w, 0, None)
    det = detect_points(np.c_[xy, z], DetectParams())
    inner = (xy[:, 1] > 0.05) & (xy[:, 1] < 0.95)
    for c in centres:
        bottom = inner & (np.abs(xy[:, 0] - c) < sp)
        assert np.mean(det.labels[bottom] == VALLEY) > 0.45
    far = inner & (np.min([np.abs(xy[:, 0] - c) for c in centres], axis=0) > w + 1.5 * det.radius)
    far &= (xy[:, 0] > 0.05) & (xy[:, 0] < 0.95)
    assert not np.isin(det.labels[far], (RIDGE, VALLEY)).any()


def test_paper_preset_keeps_the_plain_rule(rng):
    """--preset paper: no noise scaling, no suppression, no contrast floor (the method as published)."""
    p = PRESETS["paper"]
    assert p.noise_tolerance is None and p.nms == 0 and p.min_contrast == 0 and p.min_angle == 0
    pts = cube(rng, n=8000)
    det = detect_points(pts, p)
    assert det.radius == pytest.approx(detect_points(pts, DetectParams(noise_tolerance=None)).radius)
    from stoneline.method.threshold import labels_above

    assert np.array_equal(np.isin(det.labels, (RIDGE, VALLEY)), np.isin(labels_above(det.score, det.threshold),
                                                                         (RIDGE, VALLEY)))


# ------------------------------------------------ issue 22: one shape per failure of the old rules


def _box_surface(rng, ext, n):
    """``n`` points uniform on the surface of the box [0, ext], and their outward normals."""
    from conftest import _faces_of_box

    pts = _faces_of_box(rng, (0, 0, 0), ext, n)
    ext = np.asarray(ext, float)
    d = np.minimum(pts, ext - pts)  # distance to the low and high face on each axis
    axis = np.argmin(d, axis=1)
    nrm = np.zeros_like(pts)
    nrm[np.arange(len(pts)), axis] = np.where(pts[np.arange(len(pts)), axis] > ext[axis] / 2, 1.0, -1.0)
    return pts, nrm


def test_thin_plate_keeps_its_rim_creases(rng):
    """A plate 2 spacings thick: its rim (the four narrow sides and their edges) is a ridge, not a boundary."""
    n = 40000
    sp = 0.5 / np.sqrt(n / 2)  # two 1 x 1 faces: the mean spacing of uniform samples
    pts, _ = _box_surface(rng, (1.0, 1.0, 2 * sp), n)
    det = detect_points(pts, DetectParams())
    rim = np.minimum(pts[:, :2], 1 - pts[:, :2]).min(axis=1) < sp
    assert np.mean(det.labels[rim] == RIDGE) > 0.7
    assert np.mean(det.labels[rim] == BOUNDARY) < 0.05
    inner = np.minimum(pts[:, :2], 1 - pts[:, :2]).min(axis=1) > 2 * det.radius
    assert not np.isin(det.labels[inner], (RIDGE, VALLEY, BOUNDARY)).any()


def _noisy_sphere(rng, n, noise, one_sided=False):
    p = rng.normal(size=(3 * n if one_sided else n, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    if one_sided:
        p = p[p[:, 2] > -0.3][:n]  # the underside unseen
    sp = 0.5 * np.sqrt(4 * np.pi / n)
    return p + rng.normal(scale=noise * sp, size=p.shape), p


@pytest.mark.parametrize("noise", [0.25, 0.5])
def test_noisy_sphere_gets_no_lines(rng, noise):
    """Noise of 0.25 and 0.5 spacing on a sphere: at most 1 % ridge/valley and at most 3 lines."""
    from stoneline.method.run import lines_from_detection

    pts, _ = _noisy_sphere(rng, 40000, noise)
    det = detect_points(pts, DetectParams())
    assert np.isin(det.labels, (RIDGE, VALLEY)).mean() <= 0.01
    lines = lines_from_detection(pts, det.band, det.radius, det.info.mean_spacing).polylines
    assert sum(pl.kind in (RIDGE, VALLEY) for pl in lines) <= 3
    assert "noise floor" in det.info.decisions["threshold"] or "contrast" in det.info.decisions["threshold"]


def test_noisy_one_sided_scan_of_a_closed_shape_faces_outward(rng):
    """A sphere scanned from above (underside missing) with noise of 0.5 spacing: >= 99 % outward normals."""
    pts, truth = _noisy_sphere(rng, 30000, 0.5, one_sided=True)
    det = detect_points(pts, DetectParams())
    ok = np.isfinite(det.normals[:, 0])
    assert np.mean(np.einsum("ij,ij->i", det.normals[ok], truth[ok]) > 0) >= 0.99


def test_open_cylinder_faces_outward_though_its_top_is_a_rim(rng):
    """The highest points of an upright open cylinder have horizontal normals: the ray votes decide."""
    th, z = rng.uniform(0, 2 * np.pi, 20000), rng.uniform(0, 3, 20000)
    pts = np.c_[np.cos(th), np.sin(th), z]
    det = detect_points(pts, DetectParams())
    assert np.mean(np.einsum("ij,ij->i", det.normals[:, :2], pts[:, :2]) > 0) >= 0.99
    assert "ray votes decided 1" in det.info.orientation


def test_short_edge_on_a_large_cylinder_gives_no_false_lines(rng):
    """A cylinder of radius 1 with a flat cut 0.2 wide along 0.3 of its length: lines only along the cut."""
    from stoneline.method.run import lines_from_detection

    n = 60000
    th, z = rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 3, n)
    pts = np.c_[np.cos(th), np.sin(th), z]
    cut = (pts[:, 0] > np.cos(0.1)) & (np.abs(z - 1.5) < 0.15)  # a flat at x = cos(0.1) over 0.3 of the height
    pts[cut, 0] = np.cos(0.1)
    det = detect_points(pts, DetectParams())
    lines = [pl for pl in lines_from_detection(pts, det.band, det.radius, det.info.mean_spacing).polylines
             if pl.kind in (RIDGE, VALLEY)]
    near_cut = (pts[:, 0] > 0.9) & (np.abs(z - 1.5) < 0.15 + 2 * det.radius)
    assert np.isin(det.labels[~near_cut], (RIDGE, VALLEY)).mean() < 0.002
    for pl in lines:
        assert (pl.points[:, 0] > 0.9).all() and (np.abs(pl.points[:, 2] - 1.5) < 0.15 + 2 * det.radius).all()


def test_large_clutter_beside_a_statue_is_removed(rng):
    """Three shrubs beside a tall ellipsoid, each 20 % of its points and 30-50 % of its size: they go."""
    from stoneline.labels import REMOVED

    p = rng.normal(size=(30000, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    statue = p * [0.5, 0.5, 1.5] + [0, 0, 1.5]
    size = np.linalg.norm(np.ptp(statue, axis=0))
    shrubs = []
    for share, centre in ((0.5, (1.6, 0.0, 1.0)), (0.4, (-1.4, 0.5, 0.8)), (0.3, (0.2, -1.3, 0.5))):
        leaves = rng.normal(size=(6000, 3))
        leaves *= share * size / (2 * np.sqrt(3)) / np.linalg.norm(leaves, axis=1, keepdims=True)
        shrubs.append(leaves * rng.uniform(0.75, 1.0, (6000, 1)) + centre)
    pts = np.concatenate([statue] + shrubs)
    clutter = np.r_[np.zeros(len(statue), bool), np.ones(len(pts) - len(statue), bool)]
    det = detect_points(pts, DetectParams())
    assert np.mean(det.labels[clutter] == REMOVED) >= 0.95
    assert np.mean(det.labels[~clutter] == REMOVED) <= 0.01


def test_the_report_names_the_weakest_crease_the_lines_run_on(rng):
    """report.json's threshold decision gives the band's bound too: band_share x xi (or the noise floor)."""
    det = detect_points(cube(rng, 20000), DetectParams())
    text = det.info.decisions["threshold"]
    weak = float(text.split("down to ")[1].split()[0])
    assert weak >= 0.5 * det.threshold * (1 - 1e-3) and weak < det.threshold
    assert text.rstrip(")").endswith("deg")  # and as an angle, for the crease score
    assert "down to" not in detect_points(cube(rng, 20000), DetectParams(band_share=1.0)).info.decisions["threshold"]
