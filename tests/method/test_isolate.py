"""stoneline.method.isolate: the object alone (floaters, far clusters, the ground of a scan) before detection."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import BUSH, FLOATER, GROUND, STATUE, cube, statue_scene

from stoneline.cloud import PointCloud
from stoneline.labels import REMOVED
from stoneline.method import isolate
from stoneline.method.params import DetectParams
from stoneline.method.run import detect_cloud, detect_points


@pytest.fixture(scope="module")
def scene():
    xyz, part = statue_scene(np.random.default_rng(1))
    return xyz, part, detect_points(xyz)


def test_a_statue_on_the_ground_is_kept_and_its_clutter_removed(scene):
    """The issue's check: >= 95 % of the clutter removed, <= 1 % of the statue."""
    _, part, det = scene
    gone = det.labels == REMOVED
    assert gone[part != STATUE].mean() >= 0.95
    assert gone[part == STATUE].mean() <= 0.01
    for k in (GROUND, BUSH, FLOATER):
        assert gone[part == k].mean() >= 0.95, k
    assert det.info.removed["ground"] >= 0.95 * np.count_nonzero(part == GROUND)
    assert det.info.ground == pytest.approx(0.0, abs=0.3 * det.radius)
    assert det.info.removed["floater"] + det.info.removed["ground"] == gone.sum()


def test_removed_points_keep_their_row_and_no_result(scene):
    xyz, _, det = scene
    gone = det.labels == REMOVED
    assert len(det.labels) == len(xyz) and det.used is not None
    assert not det.used[gone].any() and det.used[~gone].all()
    assert np.isnan(det.score[gone]).all() and np.isnan(det.normals[gone]).all()
    assert det.band is None or not det.band[gone].any()


def test_isolate_off_keeps_every_point(scene):
    xyz, _, _ = scene
    det = detect_points(xyz, DetectParams(isolate="off"))
    assert not (det.labels == REMOVED).any() and det.info.removed == {}


def _floor_and_wall(rng, n=20000):
    """A floor z = 0 and a wall x = 0 standing on it (the PCEDNet benchmark's TwoPlane90): a clean cloud."""
    floor = np.c_[rng.uniform(0, 1, n // 2), rng.uniform(0, 1, n // 2), np.zeros(n // 2)]
    wall = np.c_[np.zeros(n // 2), rng.uniform(0, 1, n // 2), rng.uniform(0, 1, n // 2)]
    return np.concatenate([floor, wall])


def _relief(rng, n=30000):
    """A carved slab seen from above: a height field with bumps, far wider than tall."""
    xy = rng.uniform(0, 1, (n, 2))
    z = 0.02 * np.sin(12 * xy[:, 0]) * np.cos(9 * xy[:, 1])
    return np.c_[xy, z]


@pytest.mark.parametrize("shape", ["cube", "floor and wall", "relief"])
def test_clean_shapes_lose_nothing(rng, shape):
    """A closed box's flat bottom, a clean floor under a wall, a relief's flat ground: all the object."""
    xyz = {"cube": lambda: cube(rng, 20000), "floor and wall": lambda: _floor_and_wall(rng),
           "relief": lambda: _relief(rng)}[shape]()
    det = detect_points(xyz)
    assert not (det.labels == REMOVED).any()


def test_floaters_about_a_relief_go_and_its_ground_stays(rng):
    """A relief with clutter: the floaters go; the slab is not taken for a ground (nothing stands up from it)."""
    slab = _relief(rng)
    floaters = rng.uniform([0, 0, 0.3], [1, 1, 1.0], (100, 3))
    det = detect_points(np.concatenate([slab, floaters]))
    gone = det.labels == REMOVED
    assert gone[len(slab):].all() and not gone[:len(slab)].any() and det.info.ground is None


def test_a_mesh_is_not_isolated(scene):
    """--isolate auto: meshes (and their samples) are clean, only point clouds are isolated."""
    xyz, _, _ = scene
    tri = np.arange(len(xyz) - len(xyz) % 3).reshape(-1, 3)
    det = detect_cloud(PointCloud(xyz=xyz, faces=tri))
    assert det.info.params.isolate == "off" and not (det.labels == REMOVED).any()
    assert detect_cloud(PointCloud(xyz=xyz)).info.params.isolate == "on"


def test_voxel_sums_are_exact_in_any_order_and_split(rng):
    """The tiled runner merges the parts of its tiles: the same integers as one pass over the whole cloud."""
    xyz, _ = statue_scene(rng, density=1000.0)
    whole = isolate.voxel_stats(xyz, 0.05)
    perm = rng.permutation(len(xyz))
    parts = [isolate.voxel_stats(xyz[p], 0.05) for p in np.array_split(perm, 5)]
    merged = isolate.merge_stats(parts[::-1])
    for name in ("keys", "count", "s1", "s2"):
        assert np.array_equal(getattr(whole, name), getattr(merged, name)), name
    assert whole.count.sum() == len(xyz)


def test_a_point_a_million_cells_away_is_a_floater(rng):
    xyz = cube(rng, 20000)
    xyz[7] = [1.0e9, 0.0, 0.0]
    st = isolate.voxel_stats(xyz, 0.05)
    reasons = isolate.point_reasons(xyz, isolate.decide(st, 0.05))
    assert reasons[7] == isolate.FLOATER and np.count_nonzero(reasons) == 1


def test_crop_keeps_the_box_in_file_coordinates(scene):
    """--crop: the box is in the file's coordinates (offset added back); the rest goes, reason "crop"."""
    xyz, part, _ = scene
    offset = np.array([1000.0, -2000.0, 50.0])
    box = (999.4, -2000.6, 50.0 - 1e-9, 1000.6, -1999.4, 51.8)  # the statue's 1.2 x 1.2 column of space
    det = detect_points(xyz, DetectParams(crop=box, isolate="off"), offset=offset)
    outside = isolate.outside_box(xyz, box, offset)
    assert np.array_equal(det.labels == REMOVED, outside)
    assert det.info.removed == {"floater": 0, "ground": 0, "crop": int(outside.sum())}
    assert not outside[part == STATUE].any()


def test_a_crop_that_leaves_nothing_is_a_clear_error(scene):
    from stoneline.errors import InvalidInputError

    xyz, _, _ = scene
    with pytest.raises(InvalidInputError, match=r"^crop leaves 0 of .* points.*box's coordinates"):
        detect_points(xyz, DetectParams(crop=(10, 10, 10, 11, 11, 11)))


@pytest.mark.parametrize("text", ["1,2,3", "0,0,0,1,1,x", "0,0,0,0,1,1"])
def test_a_bad_crop_box_names_the_option(text):
    from stoneline.errors import InvalidParameterError
    from stoneline.method.params import parse_box

    with pytest.raises(InvalidParameterError, match="crop|xmin"):
        DetectParams(crop=parse_box(text))


def test_voxel_codes_and_keys_invert_each_other(rng):
    from stoneline.method.isolate import voxel_codes, voxel_keys

    pts = rng.normal(scale=50.0, size=(1000, 3))
    codes = voxel_codes(pts, 0.7)
    assert np.all(np.diff(codes) > 0)
    assert np.array_equal(voxel_keys(codes), np.unique(np.floor(pts / 0.7).astype(np.int64), axis=0))
