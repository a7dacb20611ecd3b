"""``stoneline catalogue`` (issue 25): a folder of finds, a broken file, a rerun, metadata, workers."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from conftest import pocket_box, pot_profile, revolve, sphere, xyz_ply

from stoneline.cli import main


@pytest.fixture(scope="module")
def finds(tmp_path_factory):
    """Four small scans (one in a subfolder) and a broken file."""
    root = tmp_path_factory.mktemp("finds")
    rng = np.random.default_rng(0)
    (root / "box").mkdir()
    xyz_ply(root / "box" / "a.ply", pocket_box(rng, 8000))
    xyz_ply(root / "b.ply", pocket_box(rng, 6000) * 1.5)
    xyz_ply(root / "ball.ply", sphere(rng, 6000, 20.0))
    xyz_ply(root / "pot.ply", revolve(pot_profile(), 8000, rng)[0])
    (root / "broken.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1\n")
    (root / "notes.md").write_text("not a scan")
    return root


@pytest.fixture(scope="module")
def catalogued(finds, tmp_path_factory):
    out = tmp_path_factory.mktemp("cat") / "out"
    code = main(["catalogue", str(finds), "-o", str(out), "--units", "mm", "-q"])
    return out, code


def _rows(out):
    with open(out / "catalogue.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_every_find_has_a_row_and_the_broken_one_says_why(catalogued):
    out, code = catalogued
    assert code == 3
    rows = _rows(out)
    assert [r["file"] for r in rows] == ["b.ply", "ball.ply", "box/a.ply", "broken.ply", "pot.ply"]
    bad = rows[3]
    assert bad["status"] == "error" and "broken.ply" in bad["error"] and "\n" not in bad["error"]
    assert all(r["status"] == "ok" for k, r in enumerate(rows) if k != 3)
    assert (out / "box" / "a" / "drawing.svg").exists() and not (out / "broken").exists()
    ok = rows[0]
    assert ok["units"] == "mm" and int(ok["points"]) > 1000 and float(ok["width"]) > 0 and ok["scale"].count(":")
    assert len(ok["sha256"]) == 64 and float(ok["seconds"]) > 0
    data = json.loads((out / "catalogue.json").read_text())
    assert data["columns"][:3] == ["file", "status", "error"] and len(data["rows"]) == 5


def test_the_pdf_has_a_contents_page_and_four_plates(catalogued):
    from pypdf import PdfReader

    out, _ = catalogued
    pdf = PdfReader(out / "catalogue.pdf")
    assert len(pdf.pages) == 5
    assert "Contents" in pdf.pages[0].extract_text() and "broken.ply" in pdf.pages[0].extract_text()


def test_a_rerun_touches_no_finished_find(finds, catalogued):
    out, _ = catalogued
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.parent != out}
    assert main(["catalogue", str(finds), "-o", str(out), "--units", "mm", "-q"]) == 3
    after = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.parent != out}
    assert after == before
    assert [r["status"] for r in _rows(out)] == ["skipped", "skipped", "skipped", "error", "skipped"]


def test_changed_options_redraw(finds, tmp_path):
    out = tmp_path / "out"
    assert main(["catalogue", str(finds / "box"), "-o", str(out), "--units", "mm", "-q"]) == 0
    assert main(["catalogue", str(finds / "box"), "-o", str(out), "--units", "mm", "--paper", "A3", "-q"]) == 0
    assert _rows(out)[0]["status"] == "ok"


def test_metadata_fills_the_title_blocks(finds, tmp_path, capsys):
    import shutil

    box = tmp_path / "box"
    shutil.copytree(finds / "box", box)
    meta = box / "objects.csv"  # inside the folder: not a find
    meta.write_text("file,title,object_id,site,colour\na.ply,Box A,INV-7,Site Q,red\nmissing.ply,X,Y,Z,\n")
    out = tmp_path / "out"
    assert main(["catalogue", str(box), "-o", str(out), "--units", "mm", "--metadata", str(meta)]) == 0
    svg = (out / "a" / "drawing.svg").read_text()
    assert "Box A" in svg and "INV-7" in svg and "Site Q" in svg
    rows = json.loads((out / "catalogue.json").read_text())["rows"]
    assert len(rows) == 1 and rows[0]["object_id"] == "INV-7"
    assert rows[0]["metadata"] == {"title": "Box A", "site": "Site Q", "colour": "red"}
    err = capsys.readouterr().err
    assert "missing.ply" in err and "matches no scan" in err


@pytest.mark.slow
def test_two_workers_draw_the_same(finds, catalogued, tmp_path):
    out, _ = catalogued
    out2 = tmp_path / "out"
    assert main(["catalogue", str(finds), "-o", str(out2), "--units", "mm", "--workers", "2", "-q"]) == 3
    for name in ("box/a", "b", "ball", "pot"):
        assert (out2 / name / "drawing.svg").read_bytes() == (out / name / "drawing.svg").read_bytes()
    def strip(rows):
        return [{k: v for k, v in r.items() if k not in ("seconds", "status")} for r in rows]

    assert strip(_rows(out2)) == strip(_rows(out))


def test_bad_arguments(finds, tmp_path):
    assert main(["catalogue", str(tmp_path / "nope"), "-o", str(tmp_path / "o")]) == 2
    assert main(["catalogue", str(finds), "-o", str(tmp_path / "o"), "--workers", "2",
                 "--scheduler", "tcp://x:1"]) == 2
    assert main(["catalogue", str(finds), "-o", str(tmp_path / "o"), "--sort", "colour"]) == 2


def test_two_scans_of_one_name_do_not_share_a_folder(tmp_path):
    rng = np.random.default_rng(1)
    (tmp_path / "in").mkdir()
    xyz_ply(tmp_path / "in" / "a.ply", pocket_box(rng, 5000))
    (tmp_path / "in" / "a.xyz").write_text("\n".join(f"{x} {y} {z}" for x, y, z in sphere(rng, 3000, 5.0)))
    out = tmp_path / "out"
    assert main(["catalogue", str(tmp_path / "in"), "-o", str(out), "--units", "mm", "-q"]) == 3
    rows = _rows(out)
    assert [r["status"] for r in rows] == ["ok", "error"] and "is a.ply's too" in rows[1]["error"]


@pytest.mark.slow
def test_a_worker_killed_mid_run_changes_nothing(finds, catalogued, tmp_path):
    import os
    import signal

    from distributed import get_client

    from stoneline.app import Settings, settings_from
    from stoneline.app.catalogue import catalogue

    out, _ = catalogued
    killed = []

    def on_find(row):
        if not killed and row["status"] == "ok":  # a find is done: kill a worker while the others run
            pids = get_client().run(os.getpid)
            pid = sorted(pids.values())[0]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    settings = settings_from({"units": "mm"}, Settings())
    rows, _ = catalogue(finds, tmp_path / "out", settings, workers=2, on_find=on_find)
    assert killed and [r["status"] for r in rows] == ["ok", "ok", "ok", "error", "ok"]
    for name in ("box/a", "b", "ball", "pot"):
        assert (tmp_path / "out" / name / "drawing.svg").read_bytes() == (out / name / "drawing.svg").read_bytes()


def test_plates_share_the_fewest_standard_scales(catalogued):
    from stoneline.app.catalogue import shared_scales
    from stoneline.drawing.layout import STANDARD_SCALES
    from stoneline.drawing.sheet import scale_text

    assert shared_scales([0.1, 0.2, 1, 2, 5, 10, 10, 1, 0.5]) == [0.1, 0.5, 2, 2, 10, 10, 10, 2, 0.5]
    assert shared_scales([7.0, 2.0]) == [7.0, 2.0]  # not a standard scale: kept
    out, _ = catalogued
    rows = [r for r in json.loads((out / "catalogue.json").read_text())["rows"] if r["status"] != "error"]
    best = [r["best_scale"] for r in rows]
    assert [r["scale"] for r in rows] == [scale_text(n) for n in shared_scales(best)]
    for r in rows:  # drawn at its own scale or one step smaller, and the plate says so
        step = STANDARD_SCALES.index(r["best_scale"])
        assert r["scale"] in (scale_text(STANDARD_SCALES[step]), scale_text(STANDARD_SCALES[step + 1]))
        assert f"Scale {r['scale']}" in (out / r["file"].rsplit(".", 1)[0] / "drawing.svg").read_text()


def test_a_find_moved_to_a_shared_scale_is_redrawn_once(tmp_path):
    rng = np.random.default_rng(2)
    (tmp_path / "in").mkdir()
    xyz_ply(tmp_path / "in" / "small.ply", sphere(rng, 5000, 20.0))
    xyz_ply(tmp_path / "in" / "large.ply", sphere(rng, 5000, 30.0))
    out = tmp_path / "out"
    assert main(["catalogue", str(tmp_path / "in"), "-o", str(out), "--units", "mm", "-q"]) == 0
    rows = json.loads((out / "catalogue.json").read_text())["rows"]
    assert rows[0]["best_scale"] != rows[1]["best_scale"]  # alone: 1:1 and 2:1
    assert rows[0]["scale"] == rows[1]["scale"] == "1:1"  # shared: one step apart, one scale
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.parent != out}
    assert main(["catalogue", str(tmp_path / "in"), "-o", str(out), "--units", "mm", "-q"]) == 0
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.parent != out} == before
    assert [r["status"] for r in _rows(out)] == ["skipped", "skipped"]
