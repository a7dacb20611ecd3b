"""Ground truth: the one place that loads it from files.

A truth file is a mesh (its sharp edges, dihedral > 30 deg, convex = ridge,
concave = valley, give the truth), a cloud with a ``label`` property (1 ridge,
2 valley) or the PCEDNet ground-truth colour code (same points, same order),
or, for lines, a lines PLY (an ``edge`` element).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stoneline.cloud import PointCloud
from stoneline.errors import InvalidInputError
from stoneline.evaluate import truth_curves_from_mesh, truth_from_colors, truth_labels_from_mesh

__all__ = ["cloud_truth", "load_truth", "load_truth_curves"]


def cloud_truth(cloud: PointCloud) -> np.ndarray | None:
    """The per-point truth a labelled cloud carries, or None when it carries none.

    Parameters
    ----------
    cloud : PointCloud
        A cloud read from a truth file.

    Returns
    -------
    truth : (n,) uint8 ndarray or None
        Its ``label`` property, else the labels of its PCEDNet ground-truth
        colours, else None.
    """
    if "label" in cloud.fields:
        return np.asarray(cloud.fields["label"]).astype(np.uint8)
    if cloud.colors is not None:
        return truth_from_colors(cloud.colors)
    return None


def load_truth(path: Path, points: np.ndarray) -> np.ndarray:
    """Per-point truth for ``points`` ((n, 3) global coordinates) from ``path``.

    A PLY with a ``label`` property or the ground-truth colour code of the
    PCEDNet data (same points, same order); or a mesh, whose sharp edges
    (dihedral > 30 deg, convex = ridge, concave = valley) give the truth.
    """
    from stoneline.io import read_cloud

    truth = read_cloud(path)
    if truth.faces is not None and len(truth.faces):
        return truth_labels_from_mesh(points, truth.global_xyz(), truth.faces)
    if len(truth) != len(points):
        raise InvalidInputError(f"{path.name}: {len(truth)} points, but the features have {len(points)}")
    labels = cloud_truth(truth)
    if labels is None:
        raise InvalidInputError(f"{path.name}: no labels, colours or faces to take the truth from")
    return labels


def load_truth_curves(path: Path) -> list:
    """Truth curves from a lines PLY, or from a mesh's sharp edges (dihedral > 30 deg)."""
    from stoneline.io import read_cloud, read_lines_ply
    from stoneline.io.ply import ply_has_edges

    if ply_has_edges(path):
        return read_lines_ply(path)
    mesh = read_cloud(path)
    if mesh.faces is None or not len(mesh.faces):
        raise InvalidInputError(f"{path.name}: neither a lines PLY (edge element) nor a mesh with faces")
    return truth_curves_from_mesh(mesh.global_xyz(), mesh.faces)
