"""The whole method on synthetic shapes with known lines (docs/method.md steps 8-11)."""

import itertools

import numpy as np
import pytest
from conftest import cube, open_square, v_groove

from stoneline.errors import InvalidParameterError
from stoneline.evaluate import curve_scores
from stoneline.geometry.lines import Polyline
from stoneline.labels import BOUNDARY, RIDGE, VALLEY
from stoneline.method.params import LINE_PRESETS, DetectParams, LineParams
from stoneline.method.run import detect_points, lines_from_detection


def _lines(points, params=LineParams()):
    det = detect_points(points)
    return det, lines_from_detection(points, det.band, det.radius, det.info.mean_spacing, params)


def _cube_edges():
    corners = np.array(list(itertools.product((-1, 1), repeat=3)), float)
    edges = [(a, b) for a, b in itertools.combinations(range(8), 2)
             if np.count_nonzero(corners[a] != corners[b]) == 1]
    return [Polyline(corners[[a, b]], RIDGE) for a, b in edges]


def test_a_cube_gives_its_twelve_ridges(rng):
    pts = cube(rng, 30000)
    det, out = _lines(pts)
    creases = [pl for pl in out.polylines if pl.kind != BOUNDARY]
    assert creases and all(pl.kind == RIDGE for pl in creases)
    # a closed surface: a boundary line only around a void of the random sample, short
    assert sum(pl.length() for pl in out.polylines if pl.kind == BOUNDARY) < 0.02 * sum(pl.length() for pl in creases)
    s = curve_scores(creases, _cube_edges(), 3 * det.info.mean_spacing)
    assert s["completeness"] > 0.9 and s["precision"] > 0.95
    # twelve edges, possibly joined at corners: never more pieces than edges
    assert len(creases) <= 12 and s["pieces"] <= 1.5


def test_a_v_groove_gives_one_valley_and_two_rim_ridges(rng):
    pts = v_groove(rng, 40000)
    det, out = _lines(pts)
    tol = 3 * det.info.mean_spacing
    valleys = [pl for pl in out.polylines if pl.kind == VALLEY]
    ridges = [pl for pl in out.polylines if pl.kind == RIDGE]
    assert len(valleys) == 1
    v = valleys[0].points
    assert np.abs(v[:, 0]).max() < tol and np.ptp(v[:, 1]) > 1.8  # along the bottom, nearly all of it
    assert len(ridges) == 2
    for pl, x in zip(sorted(ridges, key=lambda p: p.points[:, 0].mean()), (-0.2, 0.2)):
        assert np.abs(pl.points[:, 0] - x).max() < tol and np.ptp(pl.points[:, 1]) > 1.8
    # the square's border is a boundary (in a few pieces: they meet at right-angled corners)
    x = np.linspace(-1, 1, 401)
    z = -0.15 * np.maximum(0.0, 1.0 - np.abs(x) / 0.2)  # the groove's profile, where it cuts the border
    border = Polyline(np.vstack([np.c_[x, -np.ones_like(x), z], np.c_[x[::-1], np.ones_like(x), z[::-1]]]),
                      BOUNDARY, closed=True)
    s = curve_scores([pl for pl in out.polylines if pl.kind == BOUNDARY], [border], 2 * tol)
    # pieces: cut at the right-angled corners and where the groove's creases cross the border
    assert s["completeness"] > 0.9 and s["precision"] > 0.9 and s["pieces"] <= 6


def test_an_open_square_gives_one_closed_boundary_loop(rng):
    pts = open_square(rng, 4000)
    det, out = _lines(pts)
    assert [(pl.kind, pl.closed) for pl in out.polylines] == [(BOUNDARY, True)]
    square = Polyline(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float), BOUNDARY, closed=True)
    s = curve_scores(out.polylines, [square], 3 * det.info.mean_spacing)
    assert s["completeness"] > 0.9 and s["precision"] > 0.95


def test_paper_preset_draws_more_fragments_than_the_default(rng):
    pts = v_groove(rng, 40000)
    _, default = _lines(pts)
    _, paper = _lines(pts, LINE_PRESETS["paper"])
    assert len(paper.polylines) > len(default.polylines)


@pytest.mark.parametrize("kw, option", [
    ({"refine_iterations": -1}, "refine_iterations"), ({"refine_radius": 0.0}, "refine_radius"),
    ({"voxel": -1.0}, "voxel"), ({"growth_n": np.nan}, "growth_n"), ({"tau": 0.0}, "tau"),
    ({"tau": 120.0}, "tau"), ({"link_gap": -1.0}, "link_gap"), ({"smooth": 1.5}, "smooth"),
    ({"min_length": -2.0}, "min_length"), ({"grow_angle": 95.0}, "grow_angle"),
])
def test_invalid_line_parameters_name_the_option(kw, option):
    with pytest.raises(InvalidParameterError, match=f"^{option} ") as info:
        LineParams(**kw)
    assert info.value.params[0] == option


def test_draw_cloud_returns_lines_in_the_input_coordinates(rng):
    from stoneline.cloud import PointCloud
    from stoneline.method.run import draw_cloud

    pts = open_square(rng, 4000) + np.array([5e6, -3e6, 250.0])
    cloud = PointCloud.from_global(pts)
    assert np.abs(cloud.xyz).max() < 10  # an offset was split off
    result = draw_cloud(cloud)
    (loop,) = result.global_polylines()
    assert np.allclose(loop.points.min(axis=0), [5e6, -3e6, 250.0], atol=0.05)


def test_duplicated_points_are_merged_and_keep_the_lines(rng):
    from stoneline.cloud import PointCloud
    from stoneline.method.run import draw_cloud

    pts = cube(rng, 20000)
    one = draw_cloud(PointCloud(xyz=pts))
    dup = np.vstack([pts, pts[: len(pts) // 2]])  # half the points twice, as in merged scans
    two = draw_cloud(PointCloud(xyz=dup))
    assert two.detection.info.merged_duplicates == len(pts) // 2
    np.testing.assert_array_equal(two.detection.labels[: len(pts)], one.detection.labels)
    np.testing.assert_array_equal(two.detection.labels[len(pts):], one.detection.labels[: len(pts) // 2])
    assert len(two.lines.polylines) == len(one.lines.polylines)
    for a, b in zip(two.lines.polylines, one.lines.polylines):
        np.testing.assert_array_equal(a.points, b.points)


def test_a_single_repeated_point_is_a_clear_input_error():
    from stoneline.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match="identical"):
        detect_points(np.ones((50, 3)))


def _same_result(a, b) -> bool:
    return (np.array_equal(a.detection.labels, b.detection.labels)
            and np.array_equal(a.detection.score, b.detection.score, equal_nan=True)
            and len(a.lines.polylines) == len(b.lines.polylines)
            and all(p.kind == q.kind and p.closed == q.closed and np.array_equal(p.points, q.points)
                    for p, q in zip(a.lines.polylines, b.lines.polylines)))


@pytest.mark.slow
def test_a_cached_run_reruns_only_what_a_change_touches_and_gives_the_fresh_result(rng):
    """DrawCache: the passes before the first changed parameter come from the last run, bit for bit."""
    from stoneline.cloud import PointCloud
    from stoneline.method.run import DrawCache, draw_cloud

    cloud = PointCloud(xyz=cube(rng, 20000))
    cache = DrawCache()
    draw_cloud(cloud, cache=cache)
    assert cache.ran[0] == "voxels" and cache.ran[-1] == "join"
    again = draw_cloud(cloud, cache=cache)
    assert cache.ran == []
    assert _same_result(again, draw_cloud(cloud))
    for dp, lp, first in ((DetectParams(sigma=1.0), LineParams(), "score"),
                          (DetectParams(sigma=1.0), LineParams(min_length=7.0), "grow"),
                          (DetectParams(neighbors=20, sigma=1.0), LineParams(min_length=7.0), "voxels")):
        got = draw_cloud(cloud, dp, lp, cache=cache)
        assert cache.ran[0] == first
        assert _same_result(got, draw_cloud(cloud, dp, lp))
    # another cloud with the same cache starts over
    other = PointCloud(xyz=cube(rng, 15000))
    got = draw_cloud(other, cache=cache)
    assert cache.ran[0] == "voxels" and _same_result(got, draw_cloud(other))


def test_a_run_stopped_midway_leaves_a_cache_that_resumes(rng):
    from stoneline.cloud import PointCloud
    from stoneline.method.run import DrawCache, draw_cloud

    cloud = PointCloud(xyz=cube(rng, 20000))
    cache = DrawCache()

    def stop(name):
        if name == "labels":
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        draw_cloud(cloud, on_stage=stop, cache=cache)
    got = draw_cloud(cloud, cache=cache)
    assert cache.ran[0] == "labels"
    assert _same_result(got, draw_cloud(cloud))
