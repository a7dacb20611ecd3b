"""stoneline.report: what a run records about itself (report.json, versions, provenance, comments)."""

from __future__ import annotations

import json

import numpy as np

from stoneline import __version__
from stoneline.drawing.params import DrawingParams
from stoneline.geometry.lines import Polyline
from stoneline.method.params import DetectParams, LineParams
from stoneline.method.results import Detection, DetectionInfo, DrawPoints, Lines, LinesInfo, Result, TilingInfo
from stoneline.report import ascii_text, draw_report, jsonable, line_comments, provenance, versions


def test_versions_name_stoneline_python_and_the_packages():
    v = versions()
    assert v["stoneline"] == __version__ and v["python"].count(".") == 2
    assert {"numpy", "scipy", "numba", "plyfile", "ezdxf", "matplotlib"} <= set(v)


def test_ascii_text_escapes_what_a_ply_header_cannot_hold():
    assert ascii_text("lion.ply") == "lion.ply"
    assert ascii_text("獅子 é.ply") == "\\u7345\\u5b50 \\xe9.ply"
    assert ascii_text("獅子").isascii()


def test_line_comments_and_jsonable():
    assert line_comments("/data/獅子.ply") == [f"stoneline {__version__} draw", "input \\u7345\\u5b50.ply",
                                               "kind 1 ridge 2 valley 3 boundary"]
    assert jsonable(DrawingParams()) == {"views": ["front", "left"], "up": None, "front": None, "units": None,
                                         "scale": None, "paper": "A4", "weights": [],
                                         "section": "auto", "relief": "on", "shading": "none", "vessel": False,
                                         "profile_side": "left", "vessel_fill": "solid", "unroll": "off", "seam": None,
                                         "title": None,
                                         "object_id": None, "site": None, "author": None, "date": None}
    assert json.dumps(jsonable(DetectParams()))  # every field is JSON


def _run(tiles=None):
    """A small typed result: 6 points, one ridge line of length 5."""
    info = DetectionInfo(params=DetectParams(neighbors=12), mean_spacing=0.1, mean_neighbors=15.5, merged_duplicates=2,
                         truncated_neighborhoods=0, orientation="viewpoint", components=1, undefined_normals=0,
                         tiles=tiles)
    det = Detection(labels=np.array([0, 1, 1, 2, 3, 0], np.uint8), score=np.zeros(6), normals=np.zeros((6, 3)),
                    radius=0.5, threshold=0.01, info=info)
    linfo = LinesInfo(params=LineParams(tau=12.0), refine_radius=1.0, voxel=0.1, growth_radius={"ridge": 0.3},
                      sparse_points={"ridge": 7, "valley": 0, "boundary": 0}, refine_truncated=0, junctions=0)
    lines = Lines(polylines=[Polyline(np.array([[0, 0, 0], [3, 4, 0.0]]), 1)], info=linfo)
    points = DrawPoints(xyz=np.zeros((6, 3)), normals=np.zeros((6, 3)), labels=det.labels,
                        local_spacing=np.zeros(6, np.float32), mean_spacing=0.1, offset=np.array([1.0, 2, 3]))
    return Result(detection=det, lines=lines, points=points, count=6)


def test_draw_report_keys_counts_and_lengths():
    r = draw_report("in.ply", _run(), {"read": 0.123456, "total": 1.0}, ("a", "b"))
    assert list(r) == ["input", "points", "offset", "created", "versions", "parameters", "seconds", "counts", "files"]
    assert r["offset"] == [1.0, 2.0, 3.0] and r["seconds"] == {"read": 0.1235, "total": 1.0}
    assert r["counts"]["points"] == {"none": 2, "ridge": 2, "valley": 1, "boundary": 1, "removed": 0}
    assert r["counts"]["lines"] == {"ridge": 1, "valley": 0, "boundary": 0}
    assert r["counts"]["line_length"] == {"ridge": 5.0, "valley": 0.0, "boundary": 0.0}
    assert r["counts"]["merged_duplicates"] == 2 and r["counts"]["dropped_nonfinite"] == 0
    assert r["parameters"]["resolved"]["growth_radius"] == {"ridge": 0.3} and r["files"] == ["a", "b"]
    assert r["parameters"]["detect"]["neighbors"] == 12 and r["parameters"]["lines"]["tau"] == 12.0
    json.dumps(r)


def test_a_tiled_report_records_the_tiles():
    tiles = TilingInfo(count=3, workers=2, halo=0.7, largest_tile=4, points_read=9, radius_exact=True,
                       drawing_sample=1.0)
    r = draw_report("in.ply", _run(tiles), {}, (), drawing={"units": "m"})
    assert list(r)[-3:] == ["files", "drawing", "tiles"] and r["drawing"] == {"units": "m"}
    assert r["tiles"] == {"count": 3, "workers": 2, "halo": 0.7, "largest_tile": 4, "points_read": 9,
                          "radius_exact": True, "drawing_sample": 1.0}


def test_provenance_names_input_version_and_each_parts_parameters():
    p = provenance("/x/in.ply", _run(), DrawingParams(paper="A3"))
    assert p["input"] == "in.ply" and p["stoneline"] == __version__
    assert p["detect"]["neighbors"] == 12 and p["lines"]["tau"] == 12.0 and p["drawing"]["paper"] == "A3"
