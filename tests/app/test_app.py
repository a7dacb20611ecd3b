"""The application layer (stoneline.app): draw and detect from Python, the same files as the CLI."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import pocket_box, xyz_ply

import stoneline
from stoneline import app
from stoneline.cli import main
from stoneline.errors import InvalidParameterError

OFFSET = np.array([5e5, 4e6, 100.0])


@pytest.fixture(scope="module")
def scan(tmp_path_factory):
    return xyz_ply(tmp_path_factory.mktemp("app") / "box.ply", pocket_box(np.random.default_rng(7), 20000) + OFFSET)


@pytest.fixture(scope="module")
def drawing(scan):
    return stoneline.draw(scan, units="m", views="front,top")


def _strip(report: dict) -> dict:
    return {k: v for k, v in report.items() if k not in ("seconds", "created")}


def test_write_gives_the_bytes_of_the_command_line(scan, drawing, tmp_path):
    cli, py = tmp_path / "cli", tmp_path / "py"
    assert main(["draw", str(scan), "-o", str(cli), "-q", "--units", "m", "--views", "front,top"]) == 0
    report = drawing.write(py)
    names = sorted(p.name for p in cli.iterdir())
    assert names == sorted(p.name for p in py.iterdir()) == sorted(drawing.files())
    for name in names:
        if name != "report.json":
            assert (cli / name).read_bytes() == (py / name).read_bytes(), name
    assert _strip(json.loads((cli / "report.json").read_text())) == _strip(json.loads(json.dumps(report)))


def test_files_in_memory_are_the_files_written(drawing, tmp_path):
    drawing.write(tmp_path / "o")
    assert drawing.svg().encode("utf-8") == (tmp_path / "o" / "drawing.svg").read_bytes()
    assert drawing.pdf() == (tmp_path / "o" / "drawing.pdf").read_bytes()
    assert drawing.dxf() == (tmp_path / "o" / "drawing.dxf").read_bytes()
    assert drawing.png() == (tmp_path / "o" / "drawing.png").read_bytes()
    assert drawing.viewer().encode("utf-8") == (tmp_path / "o" / "viewer.html").read_bytes()


def test_points_in_memory_are_drawn_as_the_same_file_would_be(scan, drawing):
    from stoneline.io import read_cloud

    cloud = read_cloud(scan)
    same = stoneline.draw(cloud.xyz + cloud.offset, name=scan, units="m", views="front,top")
    assert same.svg() == drawing.svg()
    assert [len(pl.points) for pl in same.lines] == [len(pl.points) for pl in drawing.lines]


def test_edit_removes_and_retypes_lines(drawing):
    from stoneline.edits import line_ids

    ids = line_ids(drawing.base.lines.polylines)
    assert len(ids) >= 2
    edited = drawing.edit({"remove": [ids[0]], "kind": {ids[1]: "valley"}})
    assert len(edited.lines) == len(drawing.lines) - 1
    assert edited.drawn.info["edits"] == {"removed": 1, "retyped": int(drawing.lines[1].kind != 2), "unknown": 0}
    assert "edits.json" in edited.files() and "edits.json" not in drawing.files()
    assert edited.base is drawing.base  # the unedited result stays: edits apply to it, not on top of others
    assert len(edited.edit({"remove": []}).lines) == len(drawing.lines)


def test_detect_labels_every_point(scan):
    from stoneline.io import read_cloud

    det = stoneline.detect(scan, radius=0.05)
    assert len(det.labels) == len(read_cloud(scan).xyz) and det.radius == pytest.approx(0.05)
    counts = det.label_counts()
    assert counts["ridge"] > 0 and counts["valley"] > 0


@pytest.mark.parametrize("options, words", [
    ({"radius": -1}, "radius"),
    ({"no_such_option": 1}, "no_such_option"),
    ({"scale": "1:x"}, "scale"),
    ({"preset": "fast"}, "preset"),
    ({"tiles": 2}, "tiles"),
])
def test_bad_options_name_the_option(options, words):
    with pytest.raises(InvalidParameterError, match=words):
        stoneline.draw(np.random.default_rng(0).random((500, 3)), **options)


def test_bad_sources_say_what_a_source_is():
    with pytest.raises(InvalidParameterError, match="source"):
        stoneline.draw(np.zeros((10, 2)))
    with pytest.raises(stoneline.InvalidInputError, match="finite"):
        stoneline.draw(np.full((10, 3), np.nan))


def test_non_finite_points_are_dropped_as_from_a_file(scan):
    from stoneline.io import read_cloud

    cloud = read_cloud(scan)
    xyz = cloud.xyz + cloud.offset
    xyz[::97] = np.nan
    det = stoneline.detect(xyz)
    assert det.info.dropped_nonfinite == len(xyz[::97]) and len(det.labels) == len(xyz)


def test_settings_start_from_the_preset():
    s = app.settings_from({"preset": "paper", "min_length": 7})
    assert s.detect == app.Settings.preset("paper").detect and s.lines.min_length == 7
    assert app.settings_from({"views": ["front", "left"]}).drawing.views == ("front", "left")
    with pytest.raises(InvalidParameterError, match="tiles"):
        app.settings_from({"tiles": 2}, parts=("detect", "lines", "drawing"))


def _imported(code: str) -> set:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys; print(' '.join(sys.modules))"],
                         check=True, capture_output=True, text=True).stdout.split()
    return set(out)


def test_the_package_the_app_and_io_load_no_numba():
    assert "numba" not in _imported("import stoneline, stoneline.app, stoneline.io, stoneline.io.edits")


def test_the_studio_imports_no_command_line_module():
    mods = _imported("import stoneline.studio.jobs, stoneline.studio.server")
    assert not {m for m in mods if m.startswith("stoneline.cli")}
