"""stoneline.report: what a run records about itself (report.json, versions, provenance, comments)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np

from stoneline import __version__
from stoneline.drawing.params import DrawingParams
from stoneline.method.curves import Polyline
from stoneline.method.params import DetectParams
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
                                         "scale": None, "paper": "A4", "weights": []}
    assert json.dumps(jsonable(DetectParams()))  # every field is JSON


def _run():
    det = SimpleNamespace(labels=np.array([0, 1, 1, 2, 3, 0], np.uint8), radius=0.5, threshold=0.01, info={
        "params": {"neighbors": 16}, "mean_spacing": 0.1, "mean_neighbors": 15.5, "orientation": "viewpoint",
        "merged_duplicates": 2})
    lines = SimpleNamespace(polylines=[Polyline(np.array([[0, 0, 0], [3, 4, 0.0]]), 1)], info={
        "params": {"tau": 15.0}, "refine_radius": 1.0, "voxel": 0.1, "growth_radius": 0.3, "sparse_points": 7,
        "lines": {"ridge": 1, "valley": 0, "boundary": 0}, "junctions": 0})
    return det, lines


def test_draw_report_keys_counts_and_lengths():
    det, lines = _run()
    r = draw_report("in.ply", 6, np.array([1.0, 2, 3]), det, lines, {"read": 0.123456, "total": 1.0}, ("a", "b"))
    assert list(r) == ["input", "points", "offset", "created", "versions", "parameters", "seconds", "counts", "files"]
    assert r["offset"] == [1.0, 2.0, 3.0] and r["seconds"] == {"read": 0.1235, "total": 1.0}
    assert r["counts"]["points"] == {"none": 2, "ridge": 2, "valley": 1, "boundary": 1}
    assert r["counts"]["line_length"] == {"ridge": 5.0, "valley": 0.0, "boundary": 0.0}
    assert r["counts"]["merged_duplicates"] == 2 and r["counts"]["dropped_nonfinite"] == 0
    assert r["parameters"]["resolved"]["growth_radius"] == 0.3 and r["files"] == ["a", "b"]
    json.dumps(r)


def test_provenance_names_input_version_and_each_parts_parameters():
    det, lines = _run()
    p = provenance("/x/in.ply", SimpleNamespace(detection=det, lines=lines), DrawingParams(paper="A3"))
    assert p["input"] == "in.ply" and p["stoneline"] == __version__
    assert p["detect"] == {"neighbors": 16} and p["lines"] == {"tau": 15.0} and p["drawing"]["paper"] == "A3"
