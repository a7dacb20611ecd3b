"""The tiled runner: tiled == untiled, duplicates, NaN rows, samples, the dask cluster (stoneline.tiling.driver)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from stoneline.cloud import PointCloud
from stoneline.evaluate import curve_scores
from stoneline.io import read_cloud, sample_surface
from stoneline.labels import VALLEY
from stoneline.method.params import DetectParams, LineParams
from stoneline.method.run import draw_cloud
from stoneline.tiling.driver import draw_tiled
from stoneline.tiling.params import TileParams

pytestmark = pytest.mark.slow  # a slow module: pytest -m "not slow" leaves it out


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


def test_tiled_equals_untiled_on_a_box(box_file):
    dp, lp = DetectParams(), LineParams()
    un = draw_cloud(read_cloud(box_file), dp, lp)
    tr = draw_tiled(box_file, dp, lp, TileParams(tiles=8, scheduler="inline"))
    assert tr.detection.info.tiles.count == 8
    assert tr.detection.radius == un.detection.radius
    agree = np.mean(tr.detection.labels == un.detection.labels)
    assert agree >= 0.99
    tol = 3 * un.detection.info.mean_spacing
    sc = curve_scores(tr.lines.polylines, un.lines.polylines, tol)
    assert sc["completeness"] >= 0.95 and sc["precision"] >= 0.95
    # the drawing sample is every owned point
    assert len(tr.points.xyz) == len(un.detection.labels)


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
    assert tr.detection.info.tiles.count == 3
    valleys = [pl for pl in tr.lines.polylines if pl.kind == VALLEY]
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
    assert tr.detection.info.merged_duplicates == un.detection.info.merged_duplicates == 300
    assert tr.detection.info.dropped_nonfinite == 1
    assert np.mean(tr.detection.labels == un.detection.labels) >= 0.99
    assert np.array_equal(tr.detection.labels[-301:-1], tr.detection.labels[:300])


def test_plan_from_a_sample_keeps_every_cell_owned(box_file, monkeypatch):
    """With the radius and the density from a sample, no point is left without a tile."""
    import stoneline.tiling.driver as tiled

    monkeypatch.setattr(tiled, "EXACT_RADIUS_POINTS", 20_000)
    tr = draw_tiled(box_file, DetectParams(), LineParams(), TileParams(tiles=12, scheduler="inline"))
    info = tr.detection.info
    assert not info.tiles.radius_exact
    assert np.all(np.isfinite(tr.detection.score))  # every row owned and scored
    un = draw_cloud(read_cloud(box_file))
    assert tr.detection.radius == pytest.approx(un.detection.radius, rel=0.05)


def test_use_normals_refused_with_tiles(box_file):
    with pytest.raises(Exception, match="^use_normals is not available with tiles$") as info:
        draw_tiled(box_file, DetectParams(use_normals=True), LineParams(), TileParams(tiles=2, scheduler="inline"))
    assert info.value.params == ("use_normals", "tiles")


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
    sc = curve_scores(tr.lines.polylines, un.lines.polylines, 3 * un.detection.info.mean_spacing)
    assert sc["completeness"] >= 0.95 and sc["precision"] >= 0.95


def test_radius_from_a_sample_matches_the_exactsample_radius(box_file):
    from stoneline.io.stream import open_source
    from stoneline.tiling.driver import sample_radius
    from stoneline.tiling.passes import scan

    src = open_source(box_file)
    sc, full = scan(src, keep=1.0)
    _, part = scan(src, keep=0.3)
    exact, _, is_exact = sample_radius(full, sc.finite, DetectParams())
    approx, _, approx_exact = sample_radius(part, sc.finite, DetectParams())
    assert is_exact and not approx_exact
    assert approx == pytest.approx(exact, rel=0.05)


@pytest.mark.parametrize("lp", [LineParams(), LineParams(growth_n=8.0), LineParams(refine_radius=4.0)],
                         ids=["default", "growth-n-8", "refine-radius-4"])
def test_tiled_labels_and_lines_are_the_untiled_ones_bit_for_bit(box_file, lp):
    """Every tile searches, scores and refines exactly as untiled; the lines grow on the same sparse points."""
    un = draw_cloud(read_cloud(box_file), DetectParams(), lp)
    tr = draw_tiled(box_file, DetectParams(), lp, TileParams(tiles=8, scheduler="inline"))
    assert np.array_equal(tr.detection.labels, un.detection.labels)
    assert tr.lines.info.sparse_points == un.lines.info.sparse_points
    assert len(tr.lines.polylines) == len(un.lines.polylines)
    for a, b in zip(tr.lines.polylines, un.lines.polylines):
        assert a.kind == b.kind and a.closed == b.closed and np.array_equal(a.points, b.points)
    assert np.array_equal(tr.points.xyz, un.points.xyz)  # the drawing's points, in input order


def test_noisy_cloud_tiled_is_untiled_bit_for_bit(tmp_path):
    """Noise grows the automatic radius (and the neighbour arrays): the tiles get the same radius, halo and labels."""
    rng = np.random.default_rng(8)
    cloud = sample_surface(box_mesh(), 30_000, seed=4)
    xyz = cloud.xyz + rng.normal(0, 0.004, cloud.xyz.shape)  # about half the spacing
    path = tmp_path / "noisy.npy"
    np.save(path, xyz)
    un = draw_cloud(read_cloud(path), DetectParams(), LineParams())
    tr = draw_tiled(path, DetectParams(), LineParams(), TileParams(tiles=6, scheduler="inline"))
    assert un.detection.radius > 1.2 * draw_cloud(read_cloud(path), DetectParams(noise_tolerance=None),
                                                   LineParams()).detection.radius
    assert tr.detection.radius == un.detection.radius
    assert np.array_equal(tr.detection.labels, un.detection.labels)
    assert len(tr.lines.polylines) == len(un.lines.polylines)


def test_a_tile_without_points_adds_nothing(box_file, monkeypatch):
    """An empty tile (a plan from a sample can make one) gives every summary's empty part: the result is unchanged."""
    from dataclasses import replace

    import stoneline.tiling.driver as driver
    from stoneline.tiling.plan import Tile

    ref = draw_tiled(box_file, DetectParams(), LineParams(), TileParams(tiles=3, scheduler="inline"))
    real = driver.plan_for

    def with_an_empty_tile(*args, **kwargs):
        plan = real(*args, **kwargs)
        far = plan.origin + 1e3
        return replace(plan, tiles=plan.tiles + [Tile(index=len(plan.tiles), lo=far, hi=far + 1.0, count=0)])

    monkeypatch.setattr(driver, "plan_for", with_an_empty_tile)
    tr = draw_tiled(box_file, DetectParams(), LineParams(), TileParams(tiles=3, scheduler="inline"))
    assert tr.detection.info.tiles.count == 4 and ref.detection.info.tiles.count == 3
    assert np.array_equal(tr.detection.labels, ref.detection.labels)
    assert np.array_equal(tr.detection.score, ref.detection.score, equal_nan=True)
    assert tr.detection.threshold == ref.detection.threshold
    assert tr.detection.info.mean_spacing == ref.detection.info.mean_spacing
    assert len(tr.lines.polylines) == len(ref.lines.polylines)
    for a, b in zip(tr.lines.polylines, ref.lines.polylines):
        assert np.array_equal(a.points, b.points)


def test_a_noisy_clouds_wider_neighbour_arrays_make_smaller_tiles():
    """The memory model counts the neighbour slots the noise rule adds (an int32 index each)."""
    from stoneline.tiling.memory import NEIGHBOR_SLOT_BYTES, TILE_BYTES_PER_POINT, tile_points_for

    extra = DetectParams().width_at(2.0) - DetectParams().width
    assert extra == 3 * DetectParams().width  # twice the radius, four times the neighbours
    plain = tile_points_for(8 * 2**30, 10_000_000, 2)
    noisy = tile_points_for(8 * 2**30, 10_000_000, 2, extra_slots=extra)
    expected = TILE_BYTES_PER_POINT / (TILE_BYTES_PER_POINT + NEIGHBOR_SLOT_BYTES * extra)
    assert noisy / plain == pytest.approx(expected, rel=1e-3) and noisy < 0.8 * plain


def test_the_noise_of_a_sample_matches_the_whole_clouds():
    """A cloud too large for the exact radius measures the noise on a sample, at the sample's own radius."""
    from stoneline.tiling.driver import sample_radius

    rng = np.random.default_rng(2)
    cloud = sample_surface(box_mesh(), 60_000, seed=5).xyz
    spacing = cKDTree(cloud).query(cloud, k=2)[0][:, 1].mean()
    noisy = cloud + rng.normal(0, spacing, cloud.shape)
    r_full, s_full, exact = sample_radius(noisy, len(noisy), DetectParams())
    r_part, s_part, approx = sample_radius(noisy[rng.random(len(noisy)) < 0.3], len(noisy), DetectParams())
    assert exact and not approx and s_full.factor > 1.2
    assert s_part.noise == pytest.approx(s_full.noise, rel=0.08) and r_part == pytest.approx(r_full, rel=0.05)


def test_isolation_tiled_is_untiled_bit_for_bit(tmp_path):
    """The object alone: the voxels of all tiles decide, so the tiles remove exactly the points untiled removes."""
    from conftest import statue_scene

    from stoneline.labels import REMOVED

    xyz, _ = statue_scene(np.random.default_rng(5), density=3000.0)
    path = tmp_path / "scene.npy"
    np.save(path, xyz)
    un = draw_cloud(read_cloud(path), DetectParams(), LineParams())
    tr = draw_tiled(path, DetectParams(), LineParams(), TileParams(tiles=6, scheduler="inline"))
    assert un.detection.info.removed["ground"] > 0 and un.detection.info.removed["floater"] > 0
    assert tr.detection.info.removed == un.detection.info.removed
    assert np.array_equal(tr.detection.labels, un.detection.labels)
    assert np.count_nonzero(tr.detection.labels == REMOVED) == sum(un.detection.info.removed.values())
    assert np.array_equal(tr.points.xyz, un.points.xyz)  # the drawing leaves the removed points out
    assert len(tr.lines.polylines) == len(un.lines.polylines)


def test_a_crop_that_empties_tiles_is_untiled_bit_for_bit(tmp_path):
    """Tiles left without a point by --crop still report their removed rows; the rest is as untiled."""
    from conftest import statue_scene

    from stoneline.labels import REMOVED

    xyz, _ = statue_scene(np.random.default_rng(6), density=3000.0)
    path = tmp_path / "scene.npy"
    np.save(path, xyz)
    dp = DetectParams(crop=(-0.6, -0.6, -0.01, 0.6, 0.6, 1.8))
    un = draw_cloud(read_cloud(path), dp, LineParams())
    tr = draw_tiled(path, dp, LineParams(), TileParams(tiles=12, scheduler="inline"))
    assert un.detection.info.removed["crop"] > 0.4 * len(xyz)
    assert tr.detection.info.removed == un.detection.info.removed
    assert np.array_equal(tr.detection.labels, un.detection.labels)
    assert np.count_nonzero(tr.detection.labels == REMOVED) == sum(un.detection.info.removed.values())
    assert len(tr.lines.polylines) == len(un.lines.polylines)


def test_ray_votes_turn_the_same_components_tiled(tmp_path):
    """An open cylinder with noise (its top is a rim, the seed unreliable): the tiles sum the same ray votes."""
    rng = np.random.default_rng(11)
    th, z = rng.uniform(0, 2 * np.pi, 30_000), rng.uniform(0, 3, 30_000)
    xyz = np.c_[np.cos(th), np.sin(th), z]
    xyz += rng.normal(0, 0.01, xyz.shape)
    path = tmp_path / "tube.npy"
    np.save(path, xyz)
    un = draw_cloud(read_cloud(path), DetectParams(), LineParams())
    tr = draw_tiled(path, DetectParams(), LineParams(), TileParams(tiles=6, scheduler="inline"))
    assert "ray votes decided" in un.detection.info.orientation
    assert tr.detection.info.orientation == un.detection.info.orientation
    assert np.array_equal(tr.detection.labels, un.detection.labels)
    outward = np.einsum("ij,ij->i", np.asarray(tr.detection.normals[:, :2], float), xyz[:, :2]) > 0
    assert outward.mean() > 0.99
