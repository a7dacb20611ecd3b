"""Every method through the pipeline: the same threshold rule and the same output contract."""

import numpy as np
import pytest
from conftest import cube, plane

from stoneline.errors import InvalidParameterError
from stoneline.labels import NONE, RIDGE, VALLEY
from stoneline.method.params import DetectParams
from stoneline.method.run import detect_points
from stoneline.method.score import METHODS, get


@pytest.mark.slow
@pytest.mark.parametrize("method", METHODS)
def test_cube_edges_are_labelled_and_faces_are_not(rng, method):
    pts = cube(rng, 20000)
    det = detect_points(pts, DetectParams(method=method))
    # distance to the nearest cube edge: the second-largest |coordinate| gap to 1
    gap = np.sort(1 - np.abs(pts), axis=1)[:, 1]
    near, far = gap < 0.25 * det.radius, gap > 2 * det.radius
    crease = (det.labels == RIDGE) | (det.labels == VALLEY)
    assert crease[near].mean() > 0.6
    assert crease[far].mean() < 0.02
    assert (det.labels[near & crease] == RIDGE).mean() > 0.9  # convex edges are ridges


@pytest.mark.parametrize("method", METHODS)
def test_a_plane_gets_no_crease_labels(rng, method):
    pts = plane(rng, 6000)
    pts[:, 2] += rng.normal(0, 1e-4, len(pts))
    det = detect_points(pts, DetectParams(method=method))
    assert not np.isin(det.labels, (RIDGE, VALLEY)).any()
    assert (det.labels != NONE).any()  # its border is still a boundary


def test_unknown_method_names_the_option():
    with pytest.raises(InvalidParameterError, match="^method must be one of"):
        DetectParams(method="sobel")
    with pytest.raises(InvalidParameterError, match="^method must be one of"):
        get("wcp")  # the main method is not a baseline module
