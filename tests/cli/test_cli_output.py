"""Safe output and resource limits of the commands (issue 7, items 3 and 6).

Safe output: every file is staged under a temporary name beside its target
and renamed when complete, so a failed, interrupted or terminated run leaves
no half file; inputs are only ever opened for reading, and an output that is
an input is refused; an existing output directory is reused, only
stoneline's own files in it are replaced.

Resource limits: the point count is read from the header (or estimated from
the file size) and a run that would need more than ``--max-memory`` (default
80 % of the free memory) is refused before the points are read, exit 4, with
a hint to use ``--tiles``; the tile planner fits tiles to ``--max-memory``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import v_groove
from conftest import xyz_ply as ply

from stoneline.cli import BENCHMARK_FILES, DRAW_FILES, main
from stoneline.io import count_points, write_ply
from stoneline.io.stream import ESTIMATE_BYTES_PER_POINT
from stoneline.tiling.memory import PROCESS_BYTES, UNTILED_BYTES_PER_POINT, tile_points_for

GIB = 2**30


@pytest.fixture(scope="module")
def scan(tmp_path_factory):
    return ply(tmp_path_factory.mktemp("out") / "panel.ply", v_groove(np.random.default_rng(0), 4000))


def run(capsys, argv):
    capsys.readouterr()
    code = main(argv)
    got = capsys.readouterr()
    return code, got.out, got.err


def one_line(err: str) -> str:
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("stoneline: error: "), err
    return lines[0]


# ---------------------------------------------------------------- resources


def test_count_points_reads_headers_only(tmp_path):
    xyz = v_groove(np.random.default_rng(0), 777)
    assert count_points(ply(tmp_path / "a.ply", xyz)) == (777, True)
    np.save(tmp_path / "a.npy", xyz)
    assert count_points(tmp_path / "a.npy") == (777, True)
    text = tmp_path / "a.xyz"
    np.savetxt(text, xyz, fmt="%.6f")
    n, exact = count_points(text)
    assert not exact and n == text.stat().st_size // ESTIMATE_BYTES_PER_POINT
    assert 777 <= n <= 4 * 777  # ~30 bytes a line: an overestimate, never far off


@pytest.mark.parametrize("command, hint", [("detect", "stoneline draw --tiles auto"), ("draw", "--tiles auto")])
def test_a_cloud_too_large_is_refused_before_it_is_read(scan, tmp_path, capsys, monkeypatch, command, hint):
    import stoneline.io

    def never(path):
        raise AssertionError("the points were read")

    monkeypatch.setattr(stoneline.io, "read_cloud", never)
    out = tmp_path / ("out.ply" if command == "detect" else "out")
    code, _, err = run(capsys, [command, str(scan), "-o", str(out), "--max-memory", "200M"])
    line = one_line(err)
    assert code == 4
    need = (PROCESS_BYTES + UNTILED_BYTES_PER_POINT * 4000) / GIB
    assert "panel.ply" in line and "4,000 points" in line and f"{need:.3g} GiB" in line, line
    assert "--max-memory allows" in line and hint in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_the_default_budget_is_the_free_memory(scan, tmp_path, capsys, monkeypatch):
    import stoneline.tiling.memory

    monkeypatch.setattr(stoneline.tiling.memory, "default_memory", lambda: 100e6)  # a very small machine
    code, _, err = run(capsys, ["detect", str(scan), "-o", str(tmp_path / "o.ply")])
    assert code == 4 and "available (80 % of free memory)" in one_line(err)
    monkeypatch.setattr(stoneline.tiling.memory, "default_memory", lambda: 100e9)
    assert main(["detect", str(scan), "-o", str(tmp_path / "o.ply"), "-q"]) == 0


def test_an_estimated_count_says_about_and_advises_a_format_that_streams(tmp_path, capsys):
    text = tmp_path / "panel.xyz"
    np.savetxt(text, v_groove(np.random.default_rng(0), 3000), fmt="%.6f")
    code, _, err = run(capsys, ["draw", str(text), "-o", str(tmp_path / "o"), "--max-memory", "100M"])
    line = one_line(err)
    assert code == 4 and "about " in line and "panel.xyz" in line
    assert "convert it to LAS/LAZ, binary PLY or NPY" in line and "--tiles auto" in line, line


def test_a_mesh_sample_counts_towards_the_need(scan, tmp_path, capsys):
    import trimesh

    mesh = tmp_path / "box.ply"
    trimesh.creation.box().export(mesh)
    budget = PROCESS_BYTES + UNTILED_BYTES_PER_POINT * 100_000
    code, _, err = run(capsys, ["detect", str(mesh), "-o", str(tmp_path / "o.ply"), "--sample", "200000",
                                "--max-memory", str(budget)])
    assert code == 4 and "200,008 points" in one_line(err) and "sample fewer points" in err


def test_memory_running_out_gives_exit_4_and_no_output(scan, tmp_path, capsys, monkeypatch):
    import stoneline.method.run

    def exhausted(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(stoneline.method.run, "draw_cloud", exhausted)
    out = tmp_path / "out"
    code, _, err = run(capsys, ["draw", str(scan), "-o", str(out)])
    assert code == 4 and "out of memory" in one_line(err) and "--tiles" in err
    assert not out.exists()


def _budget_for_tiles(n: int, tile: int) -> int:
    """The --max-memory that holds tiles of ``tile`` points of an ``n``-point cloud on one worker."""
    lo, hi = PROCESS_BYTES, 64 * GIB
    while hi - lo > 1:
        mid = (lo + hi) // 2
        try:
            ok = tile_points_for(mid, n, 1) >= tile
        except MemoryError:
            ok = False
        lo, hi = (lo, mid) if ok else (mid, hi)
    return hi


@pytest.mark.slow
def test_tiles_are_fitted_to_max_memory(tmp_path, capsys):
    n = 60_000
    src = ply(tmp_path / "big.ply", v_groove(np.random.default_rng(3), n))
    budget = _budget_for_tiles(n, 25_000)
    cap = tile_points_for(budget, n, 1)
    assert 25_000 <= cap < 25_010
    out = tmp_path / "auto"
    assert main(["draw", str(src), "-o", str(out), "-q", "--units", "m", "--tiles", "auto", "--scheduler", "inline",
                 "--max-memory", str(budget)]) == 0
    tiles = json.loads((out / "report.json").read_text())["tiles"]
    assert tiles["count"] >= 3 and tiles["largest_tile"] <= cap, tiles
    # --tiles N that cannot fit is refused before any tile runs, naming what to change
    code, _, err = run(capsys, ["draw", str(src), "-o", str(tmp_path / "two"), "--tiles", "2", "--scheduler",
                                "inline", "--max-memory", str(budget)])
    line = one_line(err)
    assert code == 4 and "--tiles 2 makes a tile of" in line and "--tiles auto or more tiles" in line, line
    assert not (tmp_path / "two").exists()
    code, _, err = run(capsys, ["draw", str(src), "-o", str(tmp_path / "tiny"), "--tiles", "auto", "--scheduler",
                                "inline", "--max-memory", "1G"])
    assert code == 4 and "--max-memory 1 GiB is too little" in one_line(err)


# ---------------------------------------------------------------- safe output


def test_an_output_that_is_an_input_is_refused_by_every_command(scan, tmp_path, capsys):
    work = tmp_path / "w"
    work.mkdir()
    own = work / "features.ply"  # a former draw's output, drawn again into the same directory
    own.write_bytes(scan.read_bytes())
    csv = work / "results.csv"  # a text cloud named like a benchmark output
    np.savetxt(csv, v_groove(np.random.default_rng(0), 500), delimiter=",", fmt="%.5f")
    before = {p.name: p.read_bytes() for p in work.iterdir()}
    cases = [
        (["detect", str(own), "-o", str(own)], "is the input file"),
        (["detect", str(own), "-o", str(work / ".." / "w" / "features.ply")], "is the input file"),
        (["draw", str(own), "-o", str(work)], "is the input file"),
        (["benchmark", str(csv), "-o", str(work)], "is an input file"),
        (["benchmark", str(scan), "-o", str(tmp_path / "b"), "--report", str(scan)], "is an input file"),
    ]
    link = work / "link.ply"
    link.symlink_to(scan)
    cases.append((["detect", str(scan), "-o", str(link)], "is the input file"))
    for argv, needle in cases:
        code, _, err = run(capsys, argv)
        assert code == 2 and needle in one_line(err), (argv, err)
    assert {p.name: p.read_bytes() for p in work.iterdir() if p.name != "link.ply"} == before
    assert not (tmp_path / "b").exists()


class _Opens:
    """An audit hook recording the files opened for writing while ``active``."""

    active = False
    written: list = []

    @classmethod
    def hook(cls, event, args):
        if cls.active and event == "open" and args[0] is not None and not isinstance(args[0], int):
            mode, flags = args[1], args[2]
            writing = (mode is not None and any(c in str(mode) for c in "wax+")) or \
                (flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_APPEND))
            if writing:
                cls.written.append(os.fspath(args[0]))


sys.addaudithook(_Opens.hook)  # hooks stay for the interpreter's life: it records only while active


@pytest.mark.slow
@pytest.mark.parametrize("ext", [".ply", ".npy", ".xyz", ".las"])
def test_inputs_are_only_opened_for_reading(tmp_path, ext):
    import laspy

    xyz = v_groove(np.random.default_rng(0), 3000)
    src = tmp_path / f"in{ext}"
    if ext == ".ply":
        ply(src, xyz)
    elif ext == ".npy":
        np.save(src, xyz)
    elif ext == ".xyz":
        np.savetxt(src, xyz, fmt="%.6f")
    else:
        las = laspy.LasData(laspy.LasHeader(point_format=0, version="1.2"))
        las.header.scales = [1e-4] * 3
        las.x, las.y, las.z = xyz.T
        las.write(str(src))
    before = src.read_bytes(), src.stat().st_mtime_ns
    _Opens.written = []
    _Opens.active = True
    try:
        assert main(["detect", str(src), "-o", str(tmp_path / "o.ply"), "-q"]) == 0
        assert main(["draw", str(src), "-o", str(tmp_path / "d"), "-q", "--units", "m"]) == 0
        assert main(["draw", str(src), "-o", str(tmp_path / "t"), "-q", "--units", "m", "--tiles", "2",
                     "--scheduler", "inline"]) == 0
    finally:
        _Opens.active = False
    assert (src.read_bytes(), src.stat().st_mtime_ns) == before
    assert not [w for w in _Opens.written if Path(w).resolve() == src.resolve()]
    staged = [Path(w) for w in _Opens.written if Path(w).parent.name.startswith(".stoneline-")
              or Path(w).name.startswith(".")]
    assert staged, "outputs are written under temporary names"
    final = {tmp_path / "o.ply"} | {tmp_path / d / name for d in "dt" for name in DRAW_FILES}
    assert not [w for w in _Opens.written if Path(w) in final], "an output was opened under its final name"


def test_benchmark_reuses_its_directory(scan, tmp_path):
    out = tmp_path / "bench"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "results.csv").write_text("old")
    assert main(["benchmark", str(_labelled(tmp_path)), "-o", str(out), "-q", "--methods", "wcp"]) == 0
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "results.csv").read_text().startswith("file,method")
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == []
    assert set(BENCHMARK_FILES) <= {p.name for p in out.iterdir()}


def _labelled(tmp_path: Path) -> Path:
    xyz = v_groove(np.random.default_rng(0), 3000)
    label = np.where(np.abs(np.abs(xyz[:, 0]) - 0.2) < 0.02, 1, 0) + np.where(np.abs(xyz[:, 0]) < 0.02, 2, 0)
    path = tmp_path / "truth.ply"
    write_ply(path, {"x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2], "label": label.astype(np.uint8)})
    return path


def test_an_interrupted_draw_leaves_the_directory_as_it_was(scan, tmp_path, capsys, monkeypatch):
    import stoneline.drawing.render as render

    out = tmp_path / "keep"
    out.mkdir()
    (out / "drawing.svg").write_text("old")

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(render, "sheet_pdf", interrupt)
    code, _, err = run(capsys, ["draw", str(scan), "-o", str(out), "--units", "m"])
    assert code == 130 and "interrupted" in err
    assert [p.name for p in out.iterdir()] == ["drawing.svg"] and (out / "drawing.svg").read_text() == "old"


@pytest.mark.slow
def test_a_terminated_draw_leaves_no_file(tmp_path):
    """SIGTERM during the writes: the staged files are removed, nothing lands, the exit says so."""
    src = ply(tmp_path / "big.ply", v_groove(np.random.default_rng(5), 150_000))
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "stoneline", "draw", str(src), "-o", str(out), "--units", "m"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if out.is_dir() and any(p.name.startswith(".stoneline-") for p in out.iterdir()):
            break
        time.sleep(0.005)
    assert proc.poll() is None, "the run ended before it could be terminated"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert b"interrupted" in err and b"Traceback" not in err
    assert not out.exists()  # created by this run, removed with its staging directory
