"""The CLI in-process through main(argv): success and every error path."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import cube, pocket_box
from plyfile import PlyData, PlyElement

from stoneline import __version__
from stoneline.cli import main


def _write_xyz_ply(path, pts, colors=None):
    rgb = [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    dt = [("x", "f8"), ("y", "f8"), ("z", "f8")] + (rgb if colors is not None else [])
    v = np.empty(len(pts), dtype=dt)
    v["x"], v["y"], v["z"] = pts.T
    if colors is not None:
        v["red"], v["green"], v["blue"] = colors.T
    PlyData([PlyElement.describe(v, "vertex")]).write(str(path))


@pytest.fixture
def scan(tmp_path, rng):
    path = tmp_path / "box.ply"
    _write_xyz_ply(path, pocket_box(rng, 20000) + np.array([5e5, 4e6, 100.0]))
    return path


def test_version_and_help(capsys):
    assert main(["--version"]) == 0
    assert __version__ in capsys.readouterr().out
    assert main(["--help"]) == 0
    assert "detect" in capsys.readouterr().out
    assert main([]) == 2


def test_detect_writes_labelled_ply_in_input_order(scan, tmp_path, capsys):
    out = tmp_path / "out.ply"
    assert main(["detect", str(scan), "-o", str(out)]) == 0
    line = capsys.readouterr().out.splitlines()[0]
    assert "20000 points" in line or "points" in line and "ridge" in line and "radius" in line
    v = PlyData.read(str(out))["vertex"]
    names = [p.name for p in v.properties]
    assert names == ["x", "y", "z", "nx", "ny", "nz", "score", "label", "red", "green", "blue", "scalar_label",
                     "scalar_score"]
    assert v["x"].dtype == np.float64 and v["label"].dtype == np.uint8 and v["nx"].dtype == np.float32
    src = PlyData.read(str(scan))["vertex"]
    assert np.array_equal(v["x"], src["x"]) and np.array_equal(v["y"], src["y"]) and np.array_equal(v["z"], src["z"])
    assert set(np.unique(v["label"])) <= {0, 1, 2, 3} and (v["label"] == 1).any() and (v["label"] == 2).any()
    ridge = v["label"] == 1
    assert np.all(v["red"][ridge] > v["blue"][ridge])


def test_evaluate_against_own_labels_is_perfect(scan, tmp_path, capsys):
    out = tmp_path / "out.ply"
    assert main(["detect", str(scan), "-o", str(out), "-q"]) == 0
    assert main(["evaluate", str(out), "--truth", str(out), "--json"]) == 0
    import json

    s = json.loads(capsys.readouterr().out)
    assert s["f1"] == 1.0 and s["kind_agreement"] == 1.0


def test_evaluate_with_colour_truth(tmp_path, rng, capsys):
    pts = cube(rng, 8000)
    a = np.sort(np.abs(pts), axis=1)
    edge = a[:, 1] > 0.97
    colors = np.where(edge[:, None], [255, 0, 0], [255, 255, 255]).astype(np.uint8)
    truth = tmp_path / "truth.ply"
    _write_xyz_ply(truth, pts, colors)
    out = tmp_path / "out.ply"
    assert main(["detect", str(truth), "-o", str(out), "-q"]) == 0
    assert main(["evaluate", str(out), "--truth", str(truth)]) == 0
    text = capsys.readouterr().out
    f1 = float(text.split("F1 ")[1].split(",")[0])
    assert f1 > 0.6


@pytest.mark.parametrize(
    "args, code, needle",
    [
        (["detect", "{scan}", "-o", "{out}", "--radius", "-1"], 2, "--radius"),
        (["detect", "{scan}", "-o", "{out}", "--percentile", "100"], 2, "--percentile"),
        (["detect", "{scan}", "-o", "{out}", "--boundary-angle", "0"], 2, "--boundary-angle"),
        (["detect", "{scan}", "-o", "{out}", "--neighbors", "abc"], 2, "--neighbors"),
        (["detect", "{scan}", "-o", "{out}", "--preset", "nope"], 2, "--preset"),
        (["detect", "{scan}", "-o", "{out}", "--toward", "q"], 2, "--toward"),
        (["detect", "{scan}"], 2, "--output"),
        (["detect", "{scan}", "-o", "{tmp}/out.txt"], 2, ".ply"),
        (["detect", "{scan}", "-o", "{scan}"], 2, "input file"),
        (["detect", "{scan}", "-o", "{tmp}/nodir/out.ply"], 2, "does not exist"),
        (["detect", "{tmp}/missing.ply", "-o", "{out}"], 3, "missing.ply"),
        (["detect", "{garbage}", "-o", "{out}"], 3, "garbage.ply"),
        (["detect", "{scan}", "-o", "{out}", "--use-normals"], 3, "normals"),
        (["detect", "{scan}", "-o", "{out}", "--sample", "1000"], 3, "faces"),
        (["detect", "{tiny}", "-o", "{out}"], 3, "points"),
        (["nosuch"], 2, "nosuch"),
    ],
)
def test_errors_one_line_no_output(scan, tmp_path, capsys, args, code, needle):
    garbage = tmp_path / "garbage.ply"
    garbage.write_bytes(b"\x00\xffnot a ply at all" * 10)
    tiny = tmp_path / "tiny.ply"
    _write_xyz_ply(tiny, np.random.default_rng(0).uniform(size=(3, 3)))
    out = tmp_path / "out.ply"
    argv = [a.format(scan=scan, out=out, tmp=tmp_path, garbage=garbage, tiny=tiny) for a in args]
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(argv) == code
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("stoneline: error:"), err
    assert needle in err
    assert "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no output, no temp file


def test_nonfinite_points_are_dropped_and_kept_in_order(tmp_path, rng, capsys):
    pts = cube(rng, 6000)
    pts[::500] = np.nan
    src = tmp_path / "nan.ply"
    _write_xyz_ply(src, pts)
    out = tmp_path / "out.ply"
    assert main(["detect", str(src), "-o", str(out)]) == 0
    assert "12 non-finite dropped" in capsys.readouterr().out
    v = PlyData.read(str(out))["vertex"]
    assert len(v["x"]) == 6000 and np.all(v["label"][::500] == 0)


@pytest.mark.slow
def test_demo_draws_the_bundled_lion(tmp_path):
    from stoneline.cli import DRAW_FILES

    out = tmp_path / "demo"
    assert main(["demo", "-o", str(out), "-q"]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(DRAW_FILES)
    assert (out / "preview.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    v = PlyData.read(str(out / "features.ply"))["vertex"]
    assert len(v["x"]) == 94447
    assert PlyData.read(str(out / "lines.ply"))["edge"].count > 100
