import numpy as np
import pytest

from stoneline.errors import InvalidParameterError
from stoneline.labels import BOUNDARY, RIDGE, VALLEY
from stoneline.method.curves import (
    Polyline,
    grow_curves,
    join_to_boundary,
    link_ends,
    smooth_polyline,
    voxel_downsample,
)


def _line(a, b, n):
    t = np.linspace(0, 1, n)[:, None]
    return (1 - t) * np.asarray(a, float) + t * np.asarray(b, float)


def test_voxel_downsample_one_mean_per_voxel(rng):
    centres = np.array([[0.5, 0.5, 0.5], [2.5, 0.5, 0.5], [0.5, 3.5, 0.5]])
    pts = np.repeat(centres, 50, axis=0) + rng.uniform(-0.4, 0.4, (150, 3))
    out, inverse, mean_w = voxel_downsample(pts, 1.0, weights=np.ones(150))
    assert len(out) == 3
    np.testing.assert_array_equal(np.bincount(inverse), [50, 50, 50])
    for c in centres:
        assert np.min(np.linalg.norm(out - c, axis=1)) < 0.15
    np.testing.assert_allclose(mean_w, 1.0)
    with pytest.raises(InvalidParameterError, match="^voxel must be > 0"):
        voxel_downsample(pts, 0.0)


def test_a_straight_row_of_points_grows_into_one_ordered_line(rng):
    pts = _line((0, 0, 0), (5, 0, 0), 101)
    pts[:, 1] += rng.normal(0, 0.005, 101)
    perm = rng.permutation(101)
    chains, _ = grow_curves(pts[perm], 0.15)
    assert len(chains) == 1
    x = pts[perm][chains[0], 0]
    assert np.all(np.diff(x) > 0) or np.all(np.diff(x) < 0)
    assert x.min() < 0.1 and x.max() > 4.9


def test_separate_lines_stay_separate_and_a_circle_is_one_line():
    a = _line((0, 0, 0), (3, 0, 0), 61)
    b = _line((0, 1, 0), (3, 1, 0), 61)
    assert sorted(len(c) for c in grow_curves(np.vstack([a, b]), 0.15)[0]) == [61, 61]
    th = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    circle = np.c_[5 * np.cos(th), 5 * np.sin(th), 0 * th]
    chains, closed = grow_curves(circle, 0.5)
    assert len(chains) == 1 and len(chains[0]) >= 195 and closed.tolist() == [True]


def test_the_turn_rule_stops_a_line_from_folding_back():
    # a hairpin: two legs 0.1 apart joined at one end; R reaches across
    leg = _line((0, 0, 0), (2, 0, 0), 41)
    pts = np.vstack([leg, leg[::-1] + [0, 0.1, 0]])
    for c in grow_curves(pts, 0.15)[0]:
        p = pts[c]
        if len(p) > 2:
            d = np.diff(p, axis=0)
            assert np.all(np.einsum("ij,ij->i", d[:-1], d[1:]) > 0)  # every turn angle > 90 deg


def test_link_ends_joins_continuing_pieces_but_not_a_corner():
    a = Polyline(_line((0, 0, 0), (1, 0, 0), 11), RIDGE)
    b = Polyline(_line((1.2, 0, 0), (2, 0, 0), 9)[::-1], RIDGE)  # reversed on purpose
    out = link_ends([a, b], 0.3)
    assert len(out) == 1 and len(out[0].points) == 20
    assert np.all(np.diff(out[0].points[:, 0]) > 0) or np.all(np.diff(out[0].points[:, 0]) < 0)
    c = Polyline(_line((1.1, 0.1, 0), (1.1, 1, 0), 10), RIDGE)  # perpendicular: a corner, not a gap
    assert len(link_ends([a, c], 0.3, tangent_span=0.1)) == 2
    # ... unless the gap is a single growth step (<= tangent_span): then the turn rule of growth decides
    assert len(link_ends([a, c], 0.3, tangent_span=0.2)) == 1
    d = Polyline(b.points, VALLEY)  # other kind
    assert len(link_ends([a, d], 0.3)) == 2


def test_link_ends_closes_a_loop():
    th = np.linspace(0, 2 * np.pi, 50, endpoint=False)[:-2]
    ring = np.c_[np.cos(th), np.sin(th), 0 * th]
    halves = [Polyline(ring[:20], BOUNDARY), Polyline(ring[20:], BOUNDARY)]
    out = link_ends(halves, 0.5)
    assert len(out) == 1 and out[0].closed and len(out[0].points) == 48
    assert out[0].length() == pytest.approx(2 * np.pi, rel=0.01)


def test_crease_ends_join_the_nearest_boundary_point():
    border = Polyline(_line((0, 1, 0), (4, 1, 0), 41), BOUNDARY)
    crease = Polyline(_line((2, 0, 0), (2, 0.85, 0), 10), VALLEY)
    out = join_to_boundary([border, crease], 0.2)
    np.testing.assert_allclose(out[1].points[-1], [2, 1, 0], atol=1e-12)
    assert len(join_to_boundary([border, crease], 0.1)[1].points) == 10  # too far


def test_smoothing_keeps_the_ends_and_straightens_a_zigzag():
    p = _line((0, 0, 0), (1, 0, 0), 21)
    p[1:-1:2, 1] += 0.02
    s = smooth_polyline(p, 3)
    np.testing.assert_array_equal(s[[0, -1]], p[[0, -1]])
    wiggle = lambda q: np.abs(np.diff(q[:, 1], 2)).max()  # noqa: E731
    assert wiggle(s) < 0.2 * wiggle(p)


def test_simplify_keeps_the_shape_with_fewer_vertices(rng):
    from stoneline.method.curves import simplify_polyline

    line = _line((0, 0, 0), (10, 0, 0), 1001)
    line[:, 1] += rng.uniform(-0.001, 0.001, 1001)
    s = simplify_polyline(line, 0.01)
    assert len(s) == 2 and np.array_equal(s, line[[0, -1]])
    th = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    ring = np.c_[np.cos(th), np.sin(th), 0 * th]
    r = simplify_polyline(ring, 0.001, closed=True)
    assert 20 < len(r) < 200
    # every dropped vertex stays within the tolerance of the simplified loop
    a, b = r, np.roll(r, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("ijk,jk->ij", ring[:, None] - a[None], ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
    d = np.linalg.norm(ring[:, None] - (a[None] + t[..., None] * ab[None]), axis=2).min(axis=1)
    assert d.max() <= 0.001 + 1e-12


def test_a_thin_loop_simplified_below_three_vertices_is_open():
    from stoneline.method.curves import simplified

    loop = Polyline(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [1, 1e-9, 0]], float), BOUNDARY, closed=True)
    s = simplified(loop, 0.01)
    assert len(s.points) < 3 and not s.closed


def test_grow_curves_checks_its_seed_order():
    pts = _line((0, 0, 0), (1, 0, 0), 11)
    for bad in (np.arange(10), np.r_[np.arange(10), 10**9], np.r_[-1, np.arange(1, 11)], np.arange(11) + 0.0):
        with pytest.raises(InvalidParameterError, match="order"):
            grow_curves(pts, 0.3, order=bad)


def test_simplify_2d_points_is_deterministic_and_matches_3d(rng):
    from stoneline.method.curves import simplify_polyline

    t = np.linspace(0, np.pi, 200)
    p2 = np.c_[np.cos(t), np.sin(t)] + rng.normal(0, 1e-4, (200, 2))
    a = simplify_polyline(p2, 0.01)
    assert a.shape[1] == 2
    assert np.array_equal(a, simplify_polyline(p2.copy(), 0.01))
    b = simplify_polyline(np.c_[p2, np.zeros(200)], 0.01)
    assert np.array_equal(a, b[:, :2])
