"""stoneline.io.features: the labelled-points PLY, written from memory or streamed, the same bytes."""

from __future__ import annotations

import json
from dataclasses import asdict
from types import SimpleNamespace

import numpy as np
from conftest import xyz_ply

from stoneline import __version__
from stoneline.io import read_cloud
from stoneline.io.features import feature_columns, feature_comments, write_features, write_features_streamed
from stoneline.labels import label_colors
from stoneline.method.params import DetectParams


def _detection(n, rng):
    normals = rng.normal(size=(n, 3))
    return SimpleNamespace(labels=rng.integers(0, 4, n).astype(np.uint8),
                           normals=normals / np.linalg.norm(normals, axis=1)[:, None], score=rng.normal(size=n),
                           radius=0.25, threshold=0.0125, info=SimpleNamespace(params=DetectParams(neighbors=12)))


def test_columns_and_comments(rng):
    det = _detection(5, rng)
    xyz = rng.normal(size=(5, 3))
    cols = feature_columns(xyz, det.labels, det.normals, det.score)
    assert list(cols) == ["x", "y", "z", "nx", "ny", "nz", "score", "label", "red", "green", "blue",
                          "scalar_label", "scalar_score"]
    assert np.array_equal(cols["scalar_label"], cols["label"]) and np.array_equal(cols["scalar_score"], cols["score"])
    assert cols["x"].dtype == np.float64 and cols["nx"].dtype == np.float32 and cols["score"].dtype == np.float32
    assert np.array_equal(np.c_[cols["red"], cols["green"], cols["blue"]], label_colors(det.labels))
    assert feature_comments(det, "dir/é.ply") == [
        f"stoneline {__version__} detect", "input \\xe9.ply", "labels 0 none 1 ridge 2 valley 3 boundary 4 removed",
        "radius 0.25 threshold 0.0125",
        "params " + json.dumps(asdict(DetectParams(neighbors=12)), separators=(",", ":"))]


def test_written_from_memory_or_streamed_the_same_bytes(rng, tmp_path):
    xyz = rng.normal(size=(3000, 3)) * 10 + 1e5
    src = xyz_ply(tmp_path / "in.ply", xyz)
    cloud, det = read_cloud(src), _detection(len(xyz), rng)
    write_features(tmp_path / "a.ply", cloud, det, src)
    write_features_streamed(tmp_path / "b.ply", src, det)
    assert (tmp_path / "a.ply").read_bytes() == (tmp_path / "b.ply").read_bytes()
    back = read_cloud(tmp_path / "a.ply")
    assert np.array_equal(back.global_xyz(), xyz) and np.array_equal(back.fields["label"], det.labels)


def test_streamed_from_a_copy_of_the_points_is_the_same_bytes(rng, tmp_path):
    """A tiled run writes features.ply from its decoded copy of the input: the same file as reading it again."""
    xyz = rng.normal(size=(2500, 3)) * 10 + 1e5
    src = xyz_ply(tmp_path / "in.ply", xyz)
    det = _detection(len(xyz), rng)
    write_features_streamed(tmp_path / "a.ply", src, det)
    write_features_streamed(tmp_path / "b.ply", src, det, xyz=np.load(_npy(tmp_path, xyz), mmap_mode="r"), chunk=700)
    assert (tmp_path / "a.ply").read_bytes() == (tmp_path / "b.ply").read_bytes()


def _npy(tmp_path, xyz):
    np.save(tmp_path / "copy.npy", xyz)
    return tmp_path / "copy.npy"
