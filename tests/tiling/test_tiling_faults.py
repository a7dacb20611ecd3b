"""Faults on the distributed engine: a worker killed mid-run, a tile task that fails (stoneline.tiling)."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

from stoneline.cli import main
from stoneline.errors import InvalidInputError
from stoneline.io import sample_surface
from stoneline.method.params import DetectParams, LineParams
from stoneline.tiling.driver import draw_tiled
from stoneline.tiling.executors import DaskExecutor
from stoneline.tiling.params import TileParams

pytestmark = pytest.mark.slow  # a slow module: pytest -m "not slow" leaves it out


@pytest.fixture(scope="module")
def cloud_file(tmp_path_factory):
    import trimesh

    from stoneline.cloud import PointCloud

    m = trimesh.creation.box(extents=(1.0, 0.9, 0.7))
    box = PointCloud(xyz=np.asarray(m.vertices, dtype=np.float64), faces=np.asarray(m.faces))
    path = tmp_path_factory.mktemp("faults") / "box.npy"
    np.save(path, sample_surface(box, 120_000, seed=5).xyz)
    return path


def _same(a, b):
    assert np.array_equal(a.detection.labels, b.detection.labels)
    assert np.array_equal(a.detection.score, b.detection.score, equal_nan=True)
    assert len(a.lines.polylines) == len(b.lines.polylines)
    for p, q in zip(a.lines.polylines, b.lines.polylines):
        assert p.kind == q.kind and np.array_equal(p.points, q.points)


def test_a_worker_killed_in_the_middle_of_a_run_changes_nothing(cloud_file):
    """SIGKILL to a worker while the second pass runs: its tasks are recomputed, the result is the same."""
    ref = draw_tiled(cloud_file, DetectParams(), LineParams(), TileParams(tiles=6, scheduler="inline"))
    ex = DaskExecutor(n_workers=2)
    killed = []

    def kill_one(stage, done, total):
        if not killed and stage.startswith("score") and done == 1:
            pids = ex.client.run(os.getpid)
            pid = sorted(pids.values())[0]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    try:
        got = draw_tiled(cloud_file, DetectParams(), LineParams(), TileParams(tiles=6), executor=ex,
                         on_progress=kill_one)
    finally:
        ex.close()
    assert killed, "no worker was killed"
    _same(got, ref)


def test_a_failing_tile_task_on_a_cluster_names_the_tile_and_the_file(cloud_file, tmp_path, monkeypatch):
    """The input and the scan's decoded copy gone once the tasks run: every tile fails; the first error ends
    the run, naming both."""
    import shutil
    import tempfile

    import stoneline.tiling.driver as driver

    stores, real = [], tempfile.mkdtemp

    def mkdtemp(*args, **kwargs):
        stores.append(real(*args, **kwargs))
        return stores[-1]

    monkeypatch.setattr(driver.tempfile, "mkdtemp", mkdtemp)
    path = tmp_path / "gone.npy"
    path.write_bytes(cloud_file.read_bytes())

    def remove_after_scan(stage, done, total):
        if stage == "scan" and done == 1 and path.exists():
            path.unlink()
            shutil.rmtree(os.path.join(stores[-1], "points"))

    ex = DaskExecutor(n_workers=2)
    try:
        with pytest.raises(InvalidInputError) as err:
            draw_tiled(path, DetectParams(), LineParams(), TileParams(tiles=4), executor=ex,
                       on_progress=remove_after_scan)
    finally:
        ex.close()
    text = str(err.value)
    assert text.startswith(f"{path}: tile ") and "No such file" in text and text.count(str(path)) <= 2
    assert "\n" not in text


@pytest.mark.parametrize("failure, code, words", [
    (ValueError("a corrupt record"), 3, "tile 2: ValueError: a corrupt record"),
    (MemoryError(), 4, "tile 2: out of memory"),
])
def test_a_failing_tile_through_the_cli_exits_3_or_4_without_output(cloud_file, tmp_path, capsys, monkeypatch,
                                                                      failure, code, words):
    import stoneline.tiling.passes as passes

    real = passes.read_tile

    def read(source, sc, plan, t):
        if t == 2:
            raise failure
        return real(source, sc, plan, t)

    monkeypatch.setattr(passes, "read_tile", read)
    out = tmp_path / "out"
    assert main(["draw", str(cloud_file), "-o", str(out), "--tiles", "4", "--scheduler", "inline", "-q"]) == code
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err and str(cloud_file) in err, err
    assert not out.exists()
