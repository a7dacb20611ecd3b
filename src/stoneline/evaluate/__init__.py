"""Evaluation against ground truth: truth labels and curves, point scores, curve scores.

This package implements the paper's *quantitative evaluation*: it derives a
per-point ground truth (from the PCEDNet colour code, or from the sharp edges
of a reference mesh) and truth curves, and scores a prediction against them.
Labels are those of :mod:`stoneline.labels`.

- :mod:`~stoneline.evaluate.truth`: truth from meshes, colours, segments and files;
- :mod:`~stoneline.evaluate.points`: per-point scores (precision, recall, F1);
- :mod:`~stoneline.evaluate.curves`: curve scores (completeness, precision, pieces);
- :mod:`~stoneline.evaluate.benchmark`: the paper's comparison over methods and files.

The public functions of the first three are importable from here too.
"""

from __future__ import annotations

from stoneline.evaluate._nearest import MAX_SEGMENT_SAMPLES
from stoneline.evaluate.curves import PIECE_MIN_FACTOR, curve_scores, filter_curves
from stoneline.evaluate.points import best_f1, crease_scores
from stoneline.evaluate.truth import (
    DEFAULT_CORNER_DEG,
    DEFAULT_TOL_FACTOR,
    mean_spacing,
    mesh_sharp_edges,
    truth_curves_from_mesh,
    truth_from_colors,
    truth_from_segments,
    truth_labels_from_mesh,
)

__all__ = [
    "DEFAULT_CORNER_DEG",
    "DEFAULT_TOL_FACTOR",
    "MAX_SEGMENT_SAMPLES",
    "PIECE_MIN_FACTOR",
    "best_f1",
    "crease_scores",
    "curve_scores",
    "filter_curves",
    "mean_spacing",
    "mesh_sharp_edges",
    "truth_curves_from_mesh",
    "truth_from_colors",
    "truth_from_segments",
    "truth_labels_from_mesh",
]
