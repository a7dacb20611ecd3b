"""Invariance and determinism: moving, scaling, rotating or reordering a cloud changes nothing.

Issue 7, item 4: translating by 10^6, scaling by 1000 (with ``--units``
changed accordingly), rotating and permuting the point order leave the
labels the same on >= 99 % of the points and the lines the same within a
tolerance of 2 mean spacings (completeness and precision of
:func:`~stoneline.evaluate.curve_scores`, after undoing the transform); two
runs on the same input give byte-identical files (the times only in
report.json), in one process and across processes.

Two synthetic shapes with analytic creases: a box with a pocket in its top
(closed; convex edges and rim are ridges, the pocket floor's edges valleys)
and an open panel with a V-groove (ridges, a valley, a boundary).  The
transforms that are exact in floating point leave the lines all but
unchanged (``LINES_EXACT``); a rotation moves them a little (``LINES``, the
issue's target): the sparse points are voxel means on an axis-aligned grid.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from conftest import pocket_box, v_groove
from conftest import xyz_ply as ply
from scipy.spatial.transform import Rotation

from stoneline.cli import DRAW_FILES, main
from stoneline.cloud import PointCloud
from stoneline.evaluate import curve_scores
from stoneline.geometry.lines import Polyline
from stoneline.io import read_cloud, read_lines_ply
from stoneline.method.params import DetectParams
from stoneline.method.run import draw_cloud

pytestmark = pytest.mark.slow  # a slow module: pytest -m "not slow" leaves it out

ROOT = Path(__file__).resolve().parents[2]
#: Share of points whose label must not change (the issue's target).
LABELS = 0.99
#: Completeness and precision of the lines after a rotation (the issue's target) ...
LINES = 0.95
#: ... and after a transform exact in floating point (measured: 0.985 to 1.0).
LINES_EXACT = 0.98
#: Line tolerance in mean spacings of the reference cloud.
TOL_SPACINGS = 2.0
#: A rotation about no axis of the frame (degrees, intrinsic z-y-x).
ROTATION = Rotation.from_euler("ZYX", [37.0, -23.0, 61.0], degrees=True)
SVG = "{http://www.w3.org/2000/svg}"
LABEL = "{http://www.inkscape.org/namespaces/inkscape}label"


# ------------------------------------------------------------------ helpers


def shape(name: str) -> np.ndarray:
    """The points of a named test shape (seeded): ~17k on the pocket box, 12k on the groove."""
    rng = np.random.default_rng(3)
    return pocket_box(rng, 12000) if name == "pocket_box" else v_groove(rng, 12000)


def same_labels(a, b) -> float:
    return float(np.mean(np.asarray(a) == np.asarray(b)))


def mapped(polylines, f) -> list:
    """The polylines with ``f`` applied to their (m, 3) points."""
    return [Polyline(f(pl.points), pl.kind, pl.closed) for pl in polylines]


def line_agreement(pred, truth, tol: float) -> tuple[float, float]:
    """(completeness, precision) of ``pred`` against ``truth`` at ``tol``."""
    s = curve_scores(pred, truth, tol)
    return s["completeness"], s["precision"]


def assert_lines_agree(pred, truth, tol: float, least: float) -> None:
    c, p = line_agreement(pred, truth, tol)
    assert c >= least and p >= least, (c, p, tol)


def svg_sheet(path: Path) -> tuple[ET.Element, dict, list]:
    """The root, the paths of each layer (as z = 0 polylines, sheet mm) and the texts of a drawing.svg."""
    root = ET.parse(path).getroot()
    layers = {}
    for g in root.iter(SVG + "g"):
        lines = []
        for p in g.findall(SVG + "path"):
            d = p.get("d")
            xy = np.array([float(v) for v in re.findall(r"-?\d+(?:\.\d+)?", d)]).reshape(-1, 2)
            lines.append(Polyline(np.c_[xy, np.zeros(len(xy))], 1, d.rstrip().endswith("Z")))
        layers[g.get(LABEL)] = lines
    return root, layers, [t.text for t in root.iter(SVG + "text")]


def draw_cli(scan: Path, out: Path, *extra) -> Path:
    assert main(["draw", str(scan), "-o", str(out), "-q", *extra]) == 0
    return out


def without_times(report: dict) -> dict:
    """report.json less its timestamp and the values (not the names) of its seconds."""
    r = dict(report)
    r.pop("created")
    r["seconds"] = sorted(r["seconds"])
    return r


# ------------------------------------------------------- transforms (API)


SHAPES = ("pocket_box", "groove")


@pytest.fixture(scope="module")
def reference():
    """Each shape drawn once where it was generated: points, result, line tolerance."""
    out = {}
    for name in SHAPES:
        pts = shape(name)
        res = draw_cloud(PointCloud(xyz=pts))
        out[name] = pts, res, TOL_SPACINGS * res.detection.info.mean_spacing
    return out


@pytest.mark.parametrize("name", SHAPES)
@pytest.mark.parametrize("shift", [(1e6, 1e6, 1e6), (1e6 + 0.37, -1e6 + 0.61, 1e6 - 0.29)],
                         ids=["1e6", "1e6_fractional"])
def test_translation_by_a_million(reference, name, shift):
    """Labels and lines (offset added back) survive a 10^6 shift on every axis, whole or fractional."""
    pts, ref, tol = reference[name]
    t = np.asarray(shift)
    res = draw_cloud(PointCloud.from_global(pts + t))
    assert np.abs(res.offset).min() > 5e5  # the offset took the shift
    assert same_labels(res.detection.labels, ref.detection.labels) >= LABELS
    assert_lines_agree(mapped(res.global_polylines(), lambda p: p - t), ref.global_polylines(), tol, LINES_EXACT)


@pytest.mark.parametrize("name", SHAPES)
def test_rotation(reference, name):
    """Labels and lines (rotated back) survive a rotation of the cloud and of the seed direction."""
    pts, ref, tol = reference[name]
    toward = tuple(ROTATION.apply(DetectParams().toward))
    res = draw_cloud(PointCloud(xyz=ROTATION.apply(pts)), DetectParams(toward=toward))
    assert same_labels(res.detection.labels, ref.detection.labels) >= LABELS
    assert_lines_agree(mapped(res.global_polylines(), ROTATION.inv().apply), ref.global_polylines(), tol, LINES)


@pytest.mark.parametrize("name", SHAPES)
def test_permutation_of_the_point_order(reference, name):
    """Labels (mapped back through the permutation) and lines survive shuffling the points."""
    pts, ref, tol = reference[name]
    perm = np.random.default_rng(1).permutation(len(pts))
    res = draw_cloud(PointCloud(xyz=pts[perm]))
    labels = np.empty_like(res.detection.labels)
    labels[perm] = res.detection.labels
    assert same_labels(labels, ref.detection.labels) >= LABELS
    assert_lines_agree(res.global_polylines(), ref.global_polylines(), tol, LINES_EXACT)


# -------------------------------------------------------- units (the CLI)


@pytest.fixture(scope="module")
def scaled(tmp_path_factory):
    """The pocket box drawn in metres (--units m) and x 1000 in millimetres (--units mm), same file name."""
    tmp = tmp_path_factory.mktemp("units")
    pts = shape("pocket_box")
    m = draw_cli(ply(tmp / "m" / "box.ply", pts), tmp / "out_m", "--units", "m")
    mm = draw_cli(ply(tmp / "mm" / "box.ply", pts * 1000.0), tmp / "out_mm", "--units", "mm")
    return m, mm


def test_scale_by_1000_keeps_labels_and_lines(scaled):
    """features.ply labels and lines.ply (scaled back) are the same in m and in mm."""
    m, mm = scaled
    a, b = read_cloud(m / "features.ply"), read_cloud(mm / "features.ply")
    np.testing.assert_allclose(b.global_xyz(), 1000.0 * a.global_xyz(), rtol=1e-15)
    assert same_labels(a.fields["label"], b.fields["label"]) >= LABELS
    spacing = json.loads((m / "report.json").read_text())["parameters"]["resolved"]["mean_spacing"]
    lines_m, lines_mm = read_lines_ply(m / "lines.ply"), read_lines_ply(mm / "lines.ply")
    assert_lines_agree(mapped(lines_mm, lambda p: p / 1000.0), lines_m, TOL_SPACINGS * spacing, LINES_EXACT)


def test_scale_by_1000_keeps_the_drawing_sheet(scaled):
    """drawing.svg: the same paper, scale, texts and metadata (but the units), and the same strokes within tol."""
    m, mm = scaled
    ra, la, ta = svg_sheet(m / "drawing.svg")
    rb, lb, tb = svg_sheet(mm / "drawing.svg")
    for attr in ("width", "height", "viewBox"):
        assert ra.get(attr) == rb.get(attr), attr
    assert ta == tb and any(t.startswith("Scale 1:") for t in ta)
    run_a, run_b = (r.find("{*}metadata/{*}run") for r in (ra, rb))
    assert run_a.get("scale") == run_b.get("scale")
    meta_a, meta_b = json.loads(run_a.text), json.loads(run_b.text)
    assert (meta_a["drawing"].pop("units"), meta_b["drawing"].pop("units")) == ("m", "mm")
    assert meta_a == meta_b
    rep_a, rep_b = (json.loads((d / "report.json").read_text()) for d in (m, mm))
    da, db = rep_a["drawing"], rep_b["drawing"]
    assert da["scale"] == db["scale"] and da["paper"] == db["paper"]
    # 2 mean spacings of the object (metres), on paper (mm at 1:scale)
    tol = TOL_SPACINGS * rep_a["parameters"]["resolved"]["mean_spacing"] * 1000.0 / da["scale"]
    # the outline is grown in cell units, so it is the same stroke for stroke; the hidden pieces are
    # not quite (where a line turns hidden depends on depth tests at 1e-13 relative rounding)
    assert sorted(la) == sorted(lb)
    assert [len(p.points) for p in la["OUTLINE"]] == [len(p.points) for p in lb["OUTLINE"]]
    drawn = [layer for layer in la if la[layer] or lb[layer]]
    assert {"OUTLINE", "RIDGE", "ANNOTATION"} <= set(drawn)
    for layer in drawn:
        c, p = line_agreement(lb[layer], la[layer], tol)
        assert c >= LINES_EXACT and p >= LINES_EXACT, (layer, c, p, tol)


# ------------------------------------------------------------- determinism


@pytest.fixture(scope="module")
def small_scan(tmp_path_factory):
    """A small pocket box (~7k points) in a PLY file."""
    return ply(tmp_path_factory.mktemp("scan") / "box.ply", pocket_box(np.random.default_rng(5), 5000))


@pytest.fixture(scope="module")
def drawn_twice(small_scan, tmp_path_factory):
    """The same input drawn twice in this process, into two directories."""
    tmp = tmp_path_factory.mktemp("twice")
    return draw_cli(small_scan, tmp / "a", "--units", "m"), draw_cli(small_scan, tmp / "b", "--units", "m")


@pytest.mark.parametrize("name", [n for n in DRAW_FILES if n != "report.json"])
def test_draw_twice_gives_byte_identical_files(drawn_twice, name):
    """Every draw output but report.json is byte for byte the same on a second run (no dates, no ids)."""
    a, b = drawn_twice
    assert (a / name).read_bytes() == (b / name).read_bytes()


def test_draw_twice_reports_differ_only_in_times(drawn_twice):
    """report.json of two runs is the same once the timestamp and the seconds are left out."""
    a, b = drawn_twice
    assert sorted(p.name for p in a.iterdir()) == sorted(DRAW_FILES)
    ra, rb = (json.loads((d / "report.json").read_text()) for d in (a, b))
    assert without_times(ra) == without_times(rb)


def test_detect_twice_is_byte_identical(small_scan, tmp_path):
    """``stoneline detect`` twice on the same input writes the same bytes."""
    outs = [tmp_path / f"{k}.ply" for k in "ab"]
    for out in outs:
        assert main(["detect", str(small_scan), "-o", str(out), "-q"]) == 0
    assert outs[0].read_bytes() == outs[1].read_bytes()


def run_process(scan: Path, out: Path, env: dict, *command) -> None:
    """``python -m stoneline COMMAND SCAN -o OUT -q ...`` in a fresh interpreter with ``env`` added."""
    e = dict(os.environ, **env)
    e["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])
    res = subprocess.run([sys.executable, "-m", "stoneline", command[0], str(scan), "-o", str(out), "-q",
                          *command[1:]], capture_output=True, env=e, timeout=300)
    assert res.returncode == 0 and not res.stderr, res.stderr.decode(errors="replace")


@pytest.fixture(scope="module")
def in_a_process(small_scan, tmp_path_factory):
    """The small scan drawn and detected in a fresh interpreter with PYTHONHASHSEED=0."""
    tmp = tmp_path_factory.mktemp("process")
    run_process(small_scan, tmp / "draw", {"PYTHONHASHSEED": "0"}, "draw", "--units", "m")
    run_process(small_scan, tmp / "detect.ply", {"PYTHONHASHSEED": "0"}, "detect")
    return tmp


@pytest.mark.parametrize("env", [{"PYTHONHASHSEED": "1"}, {"PYTHONHASHSEED": "2", "NUMBA_NUM_THREADS": "1"}],
                         ids=["hashseed", "hashseed_one_thread"])
def test_outputs_do_not_depend_on_the_hash_seed_or_threads(in_a_process, small_scan, tmp_path, env):
    """Another PYTHONHASHSEED (and one numba thread) in a fresh process: the same bytes in every file."""
    run_process(small_scan, tmp_path / "draw", env, "draw", "--units", "m")
    run_process(small_scan, tmp_path / "detect.ply", env, "detect")
    ref = in_a_process
    assert (tmp_path / "detect.ply").read_bytes() == (ref / "detect.ply").read_bytes()
    differ = [n for n in DRAW_FILES if n != "report.json"
              and (tmp_path / "draw" / n).read_bytes() != (ref / "draw" / n).read_bytes()]
    assert not differ, differ
    ra, rb = (json.loads((d / "draw" / "report.json").read_text()) for d in (ref, tmp_path))
    assert without_times(ra) == without_times(rb)
