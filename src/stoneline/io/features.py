"""The labelled-points PLY (``detect``'s output, ``draw``'s features.ply): columns, comments, writers.

One vertex per input point, in input order: global ``x, y, z`` (float64),
``nx, ny, nz`` and ``score`` (float32), ``label`` (uint8, the codes of
:mod:`stoneline.labels`) and its ``red, green, blue``, then the same label
and score again as ``scalar_label`` and ``scalar_score``: CloudCompare, the
surveyors' everyday viewer, loads a PLY's ``scalar_*`` properties as scalar
fields (named without the prefix, so a user filters on "label" and "score")
and drops any other property it does not know.  The header comments record
the version, the input, the label codes, the radius and threshold and the
detection parameters.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from stoneline import __version__
from stoneline.labels import codes_text, label_colors
from stoneline.report import ascii_text

__all__ = ["feature_columns", "feature_comments", "write_features", "write_features_streamed"]


def feature_columns(xyz, labels, normals, score) -> dict:
    """Vertex columns of the labelled-points PLY for global ``xyz`` ((n, 3) float) and their results."""
    rgb = label_colors(labels)
    return {
        "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2],
        "nx": normals[:, 0].astype(np.float32), "ny": normals[:, 1].astype(np.float32),
        "nz": normals[:, 2].astype(np.float32),
        "score": score.astype(np.float32), "label": labels,
        "red": rgb[:, 0], "green": rgb[:, 1], "blue": rgb[:, 2],
        # CloudCompare's scalar fields (it drops "score" and "label" themselves)
        "scalar_label": labels, "scalar_score": score.astype(np.float32),
    }


def feature_comments(det, input_path: Path) -> list:
    """Header comments of the labelled-points PLY of detection ``det`` of ``input_path``."""
    return [
        f"stoneline {__version__} detect",
        f"input {ascii_text(Path(input_path).name)}",
        "labels " + codes_text(),
        f"radius {det.radius:.9g} threshold {det.threshold:.9g}",
        "params " + json.dumps(asdict(det.info.params), separators=(",", ":")),
    ]


def write_features(path: Path, cloud, det, input_path: Path) -> None:
    """The labelled-points PLY of ``cloud`` (held in memory) and its detection ``det``."""
    from stoneline.io import write_ply

    vertex = feature_columns(cloud.global_xyz(), det.labels, det.normals, det.score)
    write_ply(path, vertex, comments=feature_comments(det, input_path))


def write_features_streamed(path: Path, input_path: Path, det, xyz: np.ndarray | None = None,
                            chunk: int = 1_000_000) -> None:
    """The labelled-points PLY of a tiled run, chunk by chunk in file order.

    ``xyz``: the input's points as read ((n, 3) global, e.g. the tiled run's
    memory-mapped copy); None = read the input again.
    """
    from stoneline.io import iter_chunks, open_source, write_ply_chunks

    if xyz is None:
        source = open_source(input_path)
        count, parts = source.count, ((a, p) for a, p, _ in iter_chunks(source))
    else:
        count, parts = len(xyz), ((a, np.asarray(xyz[a:a + chunk])) for a in range(0, len(xyz), chunk))
    chunks = (feature_columns(p, det.labels[a:a + len(p)], det.normals[a:a + len(p)], det.score[a:a + len(p)])
              for a, p in parts)
    write_ply_chunks(path, count, chunks, comments=feature_comments(det, input_path))
