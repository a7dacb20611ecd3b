import numpy as np
import pytest

from stoneline.errors import InvalidParameterError
from stoneline.labels import RIDGE, VALLEY
from stoneline.method.refine import refine_labels, refine_points


def _band(rng, n=3000, width=0.05, y0=0.0):
    x = rng.uniform(0, 4, n)
    return np.c_[x, y0 + width * rng.normal(size=n), width * rng.normal(size=n)]


def test_refinement_pulls_a_noisy_band_onto_its_centre_line(rng):
    band = _band(rng)
    before = np.hypot(band[:, 1], band[:, 2]).mean()
    after_pts = refine_points(band, 0.4, 4)
    after = np.hypot(after_pts[:, 1], after_pts[:, 2]).mean()
    assert after < before / 5
    # the points stay where they were along the line (a little less so at its ends)
    shift = np.abs(after_pts[:, 0] - band[:, 0])
    assert np.median(shift) < 0.01 and shift.max() < 0.2


def test_refinement_does_not_depend_on_point_order(rng):
    band = _band(rng, 1500)
    perm = rng.permutation(len(band))
    a = refine_points(band, 0.4, 3)
    b = refine_points(band[perm], 0.4, 3)
    np.testing.assert_allclose(b, a[perm], atol=1e-9)


def test_ridges_and_valleys_are_refined_apart(rng):
    ridge = _band(rng, 1500, 0.03, y0=0.0)
    valley = _band(rng, 1500, 0.03, y0=0.25)
    other = rng.uniform(-1, 5, (500, 3))
    pts = np.vstack([ridge, valley, other])
    labels = np.r_[np.full(1500, RIDGE), np.full(1500, VALLEY), np.zeros(500)].astype(np.uint8)
    out = refine_labels(pts, labels, 0.6, 4)  # the first radius covers both bands
    assert np.abs(out[:1500, 1] - 0.0).mean() < 0.01
    assert np.abs(out[1500:3000, 1] - 0.25).mean() < 0.01
    np.testing.assert_array_equal(out[3000:], other)


def test_few_points_do_not_move(rng):
    pts = rng.normal(size=(2, 3))
    np.testing.assert_array_equal(refine_points(pts, 1.0), pts)


@pytest.mark.parametrize("kw", [{"iterations": 0}, {"iterations": 1.5}, {"radius": -1.0}, {"radius": np.nan}])
def test_invalid_parameters_name_the_option(rng, kw):
    args = {"radius": 0.5, "iterations": 2, **kw}
    with pytest.raises(InvalidParameterError, match="^refine_(iterations|radius) must be"):
        refine_points(_band(rng, 50), args["radius"], args["iterations"])
