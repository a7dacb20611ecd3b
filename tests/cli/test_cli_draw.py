"""``stoneline draw`` and line evaluation in-process through main(argv)."""

from __future__ import annotations

import json

import ezdxf
import numpy as np
import pytest
from conftest import pocket_box
from plyfile import PlyData, PlyElement

from stoneline.cli import DRAW_FILES, main
from stoneline.io import read_lines_ply

OFFSET = np.array([5e5, 4e6, 100.0])


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    """A pocket box far from the origin, drawn once for the module."""
    tmp = tmp_path_factory.mktemp("draw")
    pts = pocket_box(np.random.default_rng(7), 30000) + OFFSET
    v = np.empty(len(pts), dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")])
    v["x"], v["y"], v["z"] = pts.T
    scan = tmp / "box.ply"
    PlyData([PlyElement.describe(v, "vertex")]).write(str(scan))
    out = tmp / "out"
    assert main(["draw", str(scan), "-o", str(out), "-q"]) == 0
    return scan, out


@pytest.mark.slow
def test_draw_writes_every_file(drawn):
    _, out = drawn
    assert sorted(p.name for p in out.iterdir()) == sorted(DRAW_FILES)
    assert all((out / name).stat().st_size > 0 for name in DRAW_FILES)


def test_lines_round_trip_through_ply_obj_and_dxf(drawn):
    _, out = drawn
    lines = read_lines_ply(out / "lines.ply")
    edge = PlyData.read(str(out / "lines.ply"))["edge"]
    assert {p.name for p in edge.properties} == {"vertex1", "vertex2", "kind", "polyline"}
    kinds = [pl.kind for pl in lines]
    assert kinds.count(1) >= 4 and kinds.count(2) >= 4  # box edges and pocket rim are ridges, its floor valleys
    allpts = np.vstack([pl.points for pl in lines])
    assert np.all(np.abs(allpts - OFFSET).max(axis=0) < 1.5)  # global coordinates, around the box
    doc = ezdxf.readfile(out / "lines_3d.dxf")
    assert not doc.audit().has_errors
    polys = list(doc.modelspace().query("POLYLINE"))
    assert len(polys) == len(lines)
    layer_of = {1: "RIDGE", 2: "VALLEY", 3: "BOUNDARY"}
    assert sorted(p.dxf.layer for p in polys) == sorted(layer_of[k] for k in kinds)
    dxf_pts = np.vstack([np.array([v.dxf.location for v in p.vertices]) for p in polys])
    assert len(dxf_pts) == len(allpts)
    obj = (out / "lines.obj").read_text().splitlines()
    assert sum(ln.startswith("v ") for ln in obj) == len(allpts)
    assert sum(ln.startswith("l ") for ln in obj) == len(lines)


def test_report_records_parameters_counts_and_times(drawn):
    scan, out = drawn
    r = json.loads((out / "report.json").read_text())
    assert r["points"] == PlyData.read(str(scan))["vertex"].count
    assert {"detect", "lines", "resolved"} <= set(r["parameters"])
    assert {"neighbors", "normals", "score", "boundary", "refine", "sparse", "grow", "join", "write",
            "total"} <= set(r["seconds"])
    assert r["versions"]["stoneline"] and r["versions"]["numpy"]
    n_lines = len(read_lines_ply(out / "lines.ply"))
    assert sum(r["counts"]["lines"].values()) == n_lines


def test_evaluate_lines_against_themselves_is_perfect(drawn, capsys):
    _, out = drawn
    assert main(["evaluate", str(out / "lines.ply"), "--truth", str(out / "lines.ply"), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["crease"]["completeness"] == pytest.approx(1.0) and s["crease"]["precision"] == pytest.approx(1.0)
    assert s["crease"]["pieces"] == pytest.approx(1.0)
    assert s["tol"] > 0  # from report.json


@pytest.mark.slow
def test_draw_is_quiet_and_reuses_an_existing_directory(drawn, tmp_path, capsys):
    scan, _ = drawn
    out = tmp_path / "again"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    capsys.readouterr()
    assert main(["draw", str(scan), "-o", str(out), "-q", "--preset", "paper"]) == 0
    assert capsys.readouterr().out == ""
    assert (out / "notes.txt").read_text() == "mine"
    assert json.loads((out / "report.json").read_text())["parameters"]["lines"]["smooth"] == 0


@pytest.mark.parametrize("args, code, needle", [
    (["--tau", "0"], 2, "--tau"),
    (["--refine-iterations", "-1"], 2, "--refine-iterations"),
    (["--min-length", "x"], 2, "--min-length"),
])
def test_draw_bad_parameters(drawn, tmp_path, capsys, args, code, needle):
    scan, _ = drawn
    out = tmp_path / "bad"
    assert main(["draw", str(scan), "-o", str(out)] + args) == code
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_draw_bad_input_and_output(tmp_path, capsys):
    assert main(["draw", str(tmp_path / "missing.ply"), "-o", str(tmp_path / "o")]) == 3
    assert not (tmp_path / "o").exists()
    blocker = tmp_path / "file"
    blocker.write_text("x")
    src = tmp_path / "pts.xyz"
    np.savetxt(src, np.random.default_rng(0).normal(size=(100, 3)))
    assert main(["draw", str(src), "-o", str(blocker)]) == 2
    assert blocker.read_text() == "x"
    err = capsys.readouterr().err
    assert "not a directory" in err


def test_evaluate_lines_needs_a_tolerance_without_report(drawn, tmp_path, capsys):
    _, out = drawn
    lone = tmp_path / "lines.ply"
    lone.write_bytes((out / "lines.ply").read_bytes())
    assert main(["evaluate", str(lone), "--truth", str(lone)]) == 2
    assert "--tol" in capsys.readouterr().err
    assert main(["evaluate", str(lone), "--truth", str(lone), "--tol", "0.01"]) == 0


def test_stage_progress_shows_on_a_terminal_only():
    import io

    from stoneline.cli.progress import stage_progress

    class Tty(io.StringIO):
        def isatty(self):
            return True

    for stream, quiet, shown in ((Tty(), False, True), (Tty(), True, False), (io.StringIO(), False, False)):
        on_stage, bar = stage_progress(("neighbors", "refine"), quiet, stream)
        with bar:
            on_stage("neighbors")
            on_stage("refine")
        text = stream.getvalue()
        assert ("neighbors" in text and "refine" in text) == shown


@pytest.mark.slow
def test_a_failed_draw_leaves_the_directory_as_it_was(drawn, tmp_path, monkeypatch, capsys):
    import stoneline.drawing.preview as preview

    scan, _ = drawn
    out = tmp_path / "keep"
    assert main(["draw", str(scan), "-o", str(out), "-q"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(preview, "plot_lines", broken)
    assert main(["draw", str(scan), "-o", str(out), "-q", "--growth-n", "5"]) == 2
    assert "No space left" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # no mix of old and new, no temp files
    fresh = tmp_path / "fresh"
    assert main(["draw", str(scan), "-o", str(fresh), "-q"]) == 2
    assert not fresh.exists()


def test_draw_refuses_a_directory_where_a_file_goes(drawn, tmp_path, capsys):
    scan, _ = drawn
    out = tmp_path / "o"
    (out / "report.json").mkdir(parents=True)
    assert main(["draw", str(scan), "-o", str(out)]) == 2
    assert "report.json" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["report.json"]


@pytest.mark.parametrize("spacing", [None, "abc", 0, -1.0])
def test_evaluate_lines_with_a_bad_report_asks_for_tol(drawn, tmp_path, capsys, spacing):
    _, out = drawn
    lone = tmp_path / "lines.ply"
    lone.write_bytes((out / "lines.ply").read_bytes())
    (tmp_path / "report.json").write_text(json.dumps({"parameters": {"resolved": {"mean_spacing": spacing}}}))
    assert main(["evaluate", str(lone), "--truth", str(lone)]) == 2
    assert "--tol" in capsys.readouterr().err


def test_draw_writes_the_drawing_in_every_format(drawn):
    import xml.etree.ElementTree as ET

    _, out = drawn
    root = ET.parse(out / "drawing.svg").getroot()
    assert root.get("width").endswith("mm")
    assert (out / "drawing.pdf").read_bytes()[:5] == b"%PDF-"
    assert (out / "drawing.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    doc = ezdxf.readfile(out / "drawing.dxf")
    assert not doc.audit().has_errors and doc.header["$INSUNITS"] == 4
    assert len(doc.modelspace().query("LWPOLYLINE")) > 0
    html = (out / "viewer.html").read_text()
    assert "http://" not in html and "https://" not in html
    r = json.loads((out / "report.json").read_text())
    assert r["drawing"]["units"] == "m" and r["drawing"]["units_guessed"]
    front = np.array(r["drawing"]["front"])  # toward the front viewer, a horizontal unit vector (up is +z)
    assert np.isclose(np.linalg.norm(front), 1.0) and abs(front[2]) < 1e-9


@pytest.mark.slow
def test_draw_options_choose_views_scale_paper_and_pens(drawn, tmp_path, capsys):
    import xml.etree.ElementTree as ET

    scan, _ = drawn
    out = tmp_path / "opts"
    args = ["draw", str(scan), "-o", str(out), "-q", "--views", "front,top", "--units", "m", "--scale", "1:20",
            "--paper", "A3", "--pen", "outline=0.5,valley=0.13", "--front=-x"]
    assert main(args) == 0
    r = json.loads((out / "report.json").read_text())
    assert r["drawing"]["scale"] == 20.0 and not r["drawing"]["units_guessed"]
    assert r["drawing"]["front"] == [-1.0, 0.0, 0.0] and r["drawing"]["frame"].endswith("front given")
    root = ET.parse(out / "drawing.svg").getroot()
    assert float(root.get("width")[:-2]) in (297.0, 420.0)
    groups = {g.get("{http://www.inkscape.org/namespaces/inkscape}label"): g for g in root.iter("{http://www.w3.org/2000/svg}g")}
    assert float(groups["OUTLINE"].get("stroke-width")) == 0.5 and float(groups["VALLEY"].get("stroke-width")) == 0.13
    texts = [t.text for t in root.iter("{http://www.w3.org/2000/svg}text")]
    assert "front" in texts and "top" in texts and "Scale 1:20" in texts


@pytest.mark.parametrize("args, needle", [
    (["--views", "front,side"], "--views"), (["--scale", "1/5"], "--scale"), (["--up", "w"], "--up"),
    (["--pen", "outline=x"], "--pen"), (["--pen", "glow=0.3"], "--pen"), (["--up", "z", "--front", "z"], "--front"),
    (["--units", "m", "--scale", "1:1", "--paper", "A4"], "--scale"),
])
def test_draw_bad_drawing_options(drawn, tmp_path, capsys, args, needle):
    scan, _ = drawn
    out = tmp_path / "bad"
    assert main(["draw", str(scan), "-o", str(out)] + args) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1
    assert not out.exists()


@pytest.mark.slow
def test_draw_tiled_matches_untiled(drawn, tmp_path):
    """--tiles N (inline scheduler): the same files, the same labels in file order, the same lines."""
    from stoneline.io import read_cloud

    scan, out = drawn
    tiled = tmp_path / "tiled"
    assert main(["draw", str(scan), "-o", str(tiled), "-q", "--tiles", "3", "--scheduler", "inline"]) == 0
    assert sorted(p.name for p in tiled.iterdir()) == sorted(DRAW_FILES)
    a, b = read_cloud(out / "features.ply"), read_cloud(tiled / "features.ply")
    assert np.array_equal(a.global_xyz(), b.global_xyz())
    assert np.mean(a.fields["label"] == b.fields["label"]) >= 0.99
    report = json.loads((tiled / "report.json").read_text())
    assert report["tiles"]["count"] == 3 and report["points"] == len(a)
    assert main(["evaluate", str(tiled / "lines.ply"), "--truth", str(out / "lines.ply")]) == 0


@pytest.mark.parametrize("argv, message", [
    (["--tiles", "0"], "--tiles"),
    (["--tiles", "many"], "--tiles"),
    (["--workers", "2"], "--workers needs --tiles"),
    (["--tiles", "2", "--max-memory", "lots"], "--max-memory"),
    (["--tiles", "2", "--scheduler", "localhost"], "--scheduler"),
    (["--tiles", "2", "--sample", "1000"], "--sample"),
])
def test_draw_tile_options_checked(drawn, tmp_path, capsys, argv, message):
    scan, _ = drawn
    out = tmp_path / "o"
    assert main(["draw", str(scan), "-o", str(out), "-q"] + argv) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_parse_memory():
    from stoneline.tiling.params import parse_memory

    assert parse_memory("6G") == 6 * 2**30
    assert parse_memory("512MiB") == 512 * 2**20
    assert parse_memory("1e9") == 1e9


@pytest.mark.slow
def test_title_block_and_metadata_in_every_format(drawn, tmp_path):
    """--title --object-id --site --author --date: drawn in the title block, and in each format's own metadata."""
    import xml.etree.ElementTree as ET

    import ezdxf

    scan, _ = drawn
    out = tmp_path / "titled"
    fields = {"title": "Stele of X", "object-id": "INV 1987.42", "site": "Pisa, Museo dell'Opera",
              "author": "A. Illustrator", "date": "2026-12-17"}
    args = ["draw", str(scan), "-o", str(out), "-q"] + [a for k, v in fields.items() for a in (f"--{k}", v)]
    assert main(args) == 0
    r = json.loads((out / "report.json").read_text())
    assert r["drawing"]["title_block"] == {k.replace("-", "_"): v for k, v in fields.items()}
    root = ET.parse(out / "drawing.svg").getroot()
    texts = [t.text for t in root.iter("{http://www.w3.org/2000/svg}text")]
    assert "Stele of X" in texts and "Object: INV 1987.42" in texts and "Site: Pisa, Museo dell'Opera" in texts
    assert "Drawn by: A. Illustrator, 2026-12-17" in texts and any(t.startswith("Scale 1:") for t in texts)
    dc = "{http://purl.org/dc/elements/1.1/}"
    work = root.find(".//{http://creativecommons.org/ns#}Work")
    assert work.find(dc + "title").text == "Stele of X" and work.find(dc + "identifier").text == "INV 1987.42"
    assert work.find(dc + "coverage").text == "Pisa, Museo dell'Opera" and work.find(dc + "date").text == "2026-12-17"
    assert work.find(f"{dc}creator/{{http://creativecommons.org/ns#}}Agent/{dc}title").text == "A. Illustrator"
    pdf = (out / "drawing.pdf").read_bytes()
    assert b"/Author (A. Illustrator)" in pdf and b"/Title (Stele of X, scale 1:" in pdf and b"INV 1987.42" in pdf
    props = dict(ezdxf.readfile(out / "drawing.dxf").header.custom_vars)
    assert props["Title"] == "Stele of X" and props["Object"] == "INV 1987.42" and props["Author"] == "A. Illustrator"
    assert props["Site"] == "Pisa, Museo dell'Opera" and props["Date"] == "2026-12-17"


def test_a_title_with_a_control_character_is_refused(drawn, tmp_path, capsys):
    scan, _ = drawn
    assert main(["draw", str(scan), "-o", str(tmp_path / "bad"), "-q", "--title", "a\nb"]) == 2
    assert "--title" in capsys.readouterr().err and not (tmp_path / "bad").exists()


@pytest.mark.slow
def test_the_default_section_is_drawn_and_written_in_3d(drawn, tmp_path):
    """--section auto: a vertical cut through the centre, beside the views on layer SECTION, and sections.ply."""
    from stoneline.io import read_lines_ply

    scan, out = drawn
    r = json.loads((out / "report.json").read_text())
    (cut,) = r["drawing"]["sections"]
    assert cut["name"] == "A" and cut["view"] == "left" and cut["profiles"] >= 1
    profiles = read_lines_ply(out / "sections.ply")
    assert len(profiles) == cut["profiles"]
    normal, origin = np.array(cut["normal"]), np.array(cut["origin"])
    for pl in profiles:  # in the input's coordinates, on the cutting plane
        assert np.abs((pl.points - origin) @ normal).max() < 1e-6 * np.abs(origin).max() + 1e-9
    svg = (out / "drawing.svg").read_text()
    assert 'inkscape:label="SECTION"' in svg and "section A-A" in svg
    off = tmp_path / "nosection"
    assert main(["draw", str(scan), "-o", str(off), "-q", "--section", "off"]) == 0
    assert read_lines_ply(off / "sections.ply") == [] and "section A-A" not in (off / "drawing.svg").read_text()


@pytest.mark.slow
def test_shading_render_writes_one_render_per_view(drawn, tmp_path):
    scan, _ = drawn
    out = tmp_path / "rendered"
    assert main(["draw", str(scan), "-o", str(out), "-q", "--shading", "render", "--views", "front,top"]) == 0
    r = json.loads((out / "report.json").read_text())
    assert "render_front.png" in r["files"] and "render_top.png" in r["files"]
    for view in ("front", "top"):
        assert (out / f"render_{view}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "data:image/png;base64," in (out / "drawing.svg").read_text()
