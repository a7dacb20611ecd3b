"""Tiles: the plan, cutting and stitching lines, and tiled == untiled (stoneline.tiling.tiles, stoneline.tiling.driver)."""

from __future__ import annotations

import numpy as np
import pytest

from stoneline.cloud import PointCloud
from stoneline.evaluate import curve_scores
from stoneline.io import read_cloud, sample_surface
from stoneline.method.curves import Polyline
from stoneline.method.params import DetectParams, LineParams
from stoneline.method.run import draw_cloud
from stoneline.method.score import wcp as detect
from stoneline.tiling import plan as tiles, stitch
from stoneline.tiling.driver import draw_tiled
from stoneline.tiling.params import TileParams


def box_mesh(size=(1.0, 0.8, 0.6)) -> PointCloud:
    import trimesh

    m = trimesh.creation.box(extents=size)
    return PointCloud(xyz=np.asarray(m.vertices, dtype=np.float64), faces=np.asarray(m.faces))


def groove_panel(rng, length=3.0, width=1.0, step=0.01, depth=0.03, half_width=0.05) -> np.ndarray:
    """A flat panel with one straight V-groove along x (jittered grid points)."""
    x, y = np.meshgrid(np.arange(0, length, step), np.arange(-width / 2, width / 2, step), indexing="ij")
    x = x.ravel() + rng.uniform(-0.3, 0.3, x.size) * step
    y = y.ravel() + rng.uniform(-0.3, 0.3, y.size) * step
    z = -depth * np.maximum(0.0, 1.0 - np.abs(y) / half_width)
    return np.stack([x, y, z], axis=1)


@pytest.fixture(scope="module")
def box_file(tmp_path_factory):
    cloud = sample_surface(box_mesh(), 60_000, seed=3)
    path = tmp_path_factory.mktemp("tiles") / "box.npy"
    np.save(path, cloud.xyz)
    return path


def test_plan_counts_and_ownership(rng):
    counts = rng.integers(0, 50, size=(20, 10, 4))
    counts[:, :, 3] = 0
    plan = tiles.plan_tiles(counts, np.zeros(3), 0.5, halo=0.1, n_tiles=7)
    assert len(plan.tiles) == 7
    assert sum(t.count for t in plan.tiles) == counts.sum()
    owner = plan.owner.reshape(counts.shape)
    for t in plan.tiles:  # each tile owns exactly the cells of its box
        assert np.count_nonzero(owner == t.index) * 0.125 == pytest.approx(np.prod(t.hi - t.lo))
    assert np.all(owner[counts > 0] >= 0)
    capped = tiles.plan_tiles(counts, np.zeros(3), 0.5, halo=0.1, max_points=400)
    assert max(t.count for t in capped.tiles) <= 400
    # owner_of agrees with the boxes
    pts = rng.uniform(0, [10, 5, 1.5], size=(1000, 3))
    own = plan.owner_of(pts)
    for t in plan.tiles:
        inside = np.all((pts >= t.lo) & (pts < t.hi), axis=1)
        assert np.all(own[inside] == t.index)


def test_plan_refuses_bad_arguments():
    with pytest.raises(Exception, match="--tiles"):
        tiles.plan_tiles(np.ones((2, 2, 2)), np.zeros(3), 1.0, 0.1, n_tiles=0)


def test_clip_cuts_on_the_faces():
    pl = Polyline(np.array([[-1.0, 0.5, 0.5], [0.5, 0.5, 0.5], [2.0, 0.5, 0.5]]), detect.RIDGE, False)
    (piece, a, b), = tiles.clip_polyline(pl, np.zeros(3), np.ones(3))
    assert a and b
    assert np.allclose(piece.points[[0, -1], 0], [0.0, 1.0])
    inside = Polyline(np.array([[0.2, 0.2, 0.2], [0.8, 0.8, 0.8]]), detect.VALLEY, False)
    assert tiles.clip_polyline(inside, np.zeros(3), np.ones(3)) == [(inside, False, False)]


def test_clip_a_loop_gives_one_piece_per_visit():
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    loop = Polyline(np.stack([np.cos(t), np.sin(t), 0 * t], 1), detect.BOUNDARY, True)
    pieces = tiles.clip_polyline(loop, np.array([0.0, -2, -1]), np.array([2.0, 2, 1]))  # the right half
    assert len(pieces) == 1
    p, a, b = pieces[0]
    assert a and b and np.allclose(np.abs(p.points[[0, -1], 0]), 0.0, atol=1e-12)


def test_stitch_joins_mutual_cut_ends_and_closes_loops():
    a = Polyline(np.array([[0.0, 0, 0], [1.0, 0, 0]]), detect.RIDGE, False)
    b = Polyline(np.array([[1.0001, 0, 0], [2.0, 0, 0]]), detect.RIDGE, False)
    c = Polyline(np.array([[2.0, 0, 0], [3.0, 0, 0]]), detect.RIDGE, False)
    out = tiles.stitch([(0, a, False, True), (1, b, True, True), (2, c, True, False)], tol=0.01)
    assert len(out) == 1 and len(out[0].points) == 5
    # a different kind, or the same tile, is never joined
    v = Polyline(np.array([[1.0, 0, 0], [1.0, 1, 0]]), detect.VALLEY, False)
    assert len(tiles.stitch([(0, a, False, True), (1, v, True, False)], tol=0.01)) == 2
    # two halves of a loop
    top = Polyline(np.array([[-1.0, 0, 0], [0, 1, 0], [1, 0, 0]]), detect.BOUNDARY, False)
    bot = Polyline(np.array([[1.0, 0, 0], [0, -1, 0], [-1, 0, 0]]), detect.BOUNDARY, False)
    (loop,) = tiles.stitch([(0, top, True, True), (1, bot, True, True)], tol=0.01)
    assert loop.closed and len(loop.points) == 4


def test_histogram_percentile_matches_numpy(rng):
    s = rng.lognormal(-8, 1.5, 200_000) * rng.choice([-1, 1], 200_000)
    h = tiles.merge_histograms([tiles.score_histogram(s[:50_000]), tiles.score_histogram(s[50_000:])])
    for q in (50, 80, 95):
        assert tiles.histogram_percentile(h, q) == pytest.approx(np.percentile(np.abs(s), q), rel=2e-4)


def test_tiled_equals_untiled_on_a_box(box_file):
    dp, lp = DetectParams(), LineParams()
    un = draw_cloud(read_cloud(box_file), dp, lp)
    tr = draw_tiled(box_file, dp, lp, TileParams(tiles=8, scheduler="inline"))
    assert tr.detection.info["tiles"]["count"] == 8
    assert tr.detection.radius == un.detection.radius
    agree = np.mean(tr.detection.labels == un.detection.labels)
    assert agree >= 0.99
    tol = 3 * un.detection.info["mean_spacing"]
    sc = curve_scores(tr.lines.polylines, un.lines.polylines, tol)
    assert sc["completeness"] >= 0.95 and sc["precision"] >= 0.95
    # the drawing sample is every owned point
    assert len(tr.draw_cloud.xyz) == len(un.detection.labels)


def test_percentile_rule_tiled(box_file):
    dp = DetectParams(percentile=85.0)
    un = draw_cloud(read_cloud(box_file), dp, LineParams())
    tr = draw_tiled(box_file, dp, LineParams(), TileParams(tiles=5, scheduler="inline"))
    assert tr.detection.threshold == pytest.approx(un.detection.threshold, rel=1e-3)
    assert np.mean(tr.detection.labels == un.detection.labels) >= 0.99


def test_groove_across_three_tiles_is_one_line(tmp_path, rng):
    path = tmp_path / "groove.npy"
    np.save(path, groove_panel(rng))
    tr = draw_tiled(path, DetectParams(), LineParams(), TileParams(tiles=3, scheduler="inline"))
    assert tr.detection.info["tiles"]["count"] == 3
    valleys = [pl for pl in tr.lines.polylines if pl.kind == detect.VALLEY]
    assert tr.lines.info["pieces_stitched"] > len(tr.lines.polylines)
    longest = max(valleys, key=lambda pl: pl.length())
    assert np.ptp(longest.points[:, 0]) > 2.8  # spans the 3 m panel
    assert np.abs(longest.points[:, 1]).max() < 0.02
    assert sum(pl.length() for pl in valleys) < 1.1 * longest.length()


def test_duplicates_and_nan_rows_are_handled_like_untiled(tmp_path, rng):
    cloud = sample_surface(box_mesh(), 20_000, seed=5)
    xyz = cloud.xyz.copy()
    xyz = np.vstack([xyz, xyz[:300], [[np.nan, 0, 0]]])
    path = tmp_path / "dup.npy"
    np.save(path, xyz)
    un = draw_cloud(read_cloud(path))
    tr = draw_tiled(path, DetectParams(), LineParams(), TileParams(tiles=4, scheduler="inline"))
    assert tr.detection.info["merged_duplicates"] == un.detection.info["merged_duplicates"] == 300
    assert tr.detection.info["dropped_nonfinite"] == 1
    assert np.mean(tr.detection.labels == un.detection.labels) >= 0.99
    assert np.array_equal(tr.detection.labels[-301:-1], tr.detection.labels[:300])


def test_plan_from_a_sample_keeps_every_cell_owned(box_file, monkeypatch):
    """With the radius and the density from a sample, no point is left without a tile."""
    import stoneline.tiling.driver as tiled

    monkeypatch.setattr(tiled, "EXACT_RADIUS_POINTS", 20_000)
    tr = draw_tiled(box_file, DetectParams(), LineParams(), TileParams(tiles=12, scheduler="inline"))
    info = tr.detection.info
    assert not info["tiles"]["radius_exact"]
    assert np.all(np.isfinite(tr.detection.score))  # every row owned and scored
    un = draw_cloud(read_cloud(box_file))
    assert tr.detection.radius == pytest.approx(un.detection.radius, rel=0.05)


def test_use_normals_refused_with_tiles(box_file):
    with pytest.raises(Exception, match="--use-normals"):
        draw_tiled(box_file, DetectParams(use_normals=True), LineParams(), TileParams(tiles=2, scheduler="inline"))


def test_dask_local_cluster_two_workers(tmp_path):
    """The same code path on a real LocalCluster with 2 worker processes."""
    from stoneline.tiling.executors import DaskExecutor

    cloud = sample_surface(box_mesh((1.0, 0.9, 0.7)), 200_000, seed=11)
    path = tmp_path / "box200k.npy"
    np.save(path, cloud.xyz)
    un = draw_cloud(read_cloud(path))
    ex = DaskExecutor(n_workers=2)
    try:
        assert ex.workers == 2
        tr = draw_tiled(path, DetectParams(), LineParams(), TileParams(tiles=6), executor=ex)
    finally:
        ex.close()
    assert np.mean(tr.detection.labels == un.detection.labels) >= 0.99
    sc = curve_scores(tr.lines.polylines, un.lines.polylines, 3 * un.detection.info["mean_spacing"])
    assert sc["completeness"] >= 0.95 and sc["precision"] >= 0.95


def test_solve_orientation_many_components():
    """Tens of thousands of tile components (node ids beyond int32 products) still pair up right."""
    m = 30_000
    ids = np.arange(m, dtype=np.int64)
    comp = np.arange(m, dtype=np.int32)
    up = np.tile(np.float32([0, 0, 1]), (m, 1))
    flipped = np.where((np.arange(m) % 3 == 0)[:, None], -up, up)
    t0 = {"components": m, "seeds": {c: (1.0, 1.0) for c in range(m)},
          "band": {"ids": ids, "core": np.ones(m, bool), "comp": comp, "normals": up}}
    t1 = {"components": m, "seeds": {},
          "band": {"ids": ids, "core": np.zeros(m, bool), "comp": comp, "normals": flipped}}
    flips, n_comp = tiles.solve_orientation([t0, t1])
    assert n_comp == m
    assert all(f == 1.0 for f in flips[0].values())
    got = np.array([flips[1][c] for c in range(m)])
    assert np.array_equal(got, np.where(np.arange(m) % 3 == 0, -1.0, 1.0))


def test_row_sample_is_uniform_and_independent_of_the_data_stream():
    n = 200_000
    x = np.random.default_rng([0, 0]).random(n)  # data made with the stream a sampler might use
    keep = tiles.row_sample(np.arange(n), 0.2)
    assert keep.mean() == pytest.approx(0.2, abs=0.005)
    assert x[keep].mean() == pytest.approx(0.5, abs=0.01)  # not a strip of small x
    assert np.array_equal(keep[1000:2000], tiles.row_sample(np.arange(1000, 2000), 0.2))


def test_radius_from_a_sample_matches_the_exact_radius(box_file):
    from stoneline.io.stream import open_source
    from stoneline.tiling.driver import _radius
    from stoneline.tiling.passes import scan

    src = open_source(box_file)
    sc, full = scan(src, keep=1.0)
    _, part = scan(src, keep=0.3)
    exact, is_exact = _radius(full, sc.finite, DetectParams())
    approx, approx_exact = _radius(part, sc.finite, DetectParams())
    assert is_exact and not approx_exact
    assert approx == pytest.approx(exact, rel=0.05)
