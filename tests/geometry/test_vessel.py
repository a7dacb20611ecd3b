"""A vessel's profile and measurements (issue 24), against analytic pots and sherds."""

import numpy as np
import pytest
from conftest import broken_sherd, pot_profile, pot_radius, random_pose, revolve

from stoneline.geometry.revolution import fit_axis
from stoneline.geometry.vessel import measure
from stoneline.method.neighbors import mean_spacing


def _segment_distance(points, poly):
    """Distance of each 2D point to the closed polygon ``poly``."""
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("pkj,kj->pk", points[:, None, :] - a[None], ab) / np.maximum((ab * ab).sum(1), 1e-12),
                0, 1)
    foot = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None, :] - foot, axis=2).min(axis=1)


@pytest.mark.parametrize("noise", [0.0, 0.5, 1.0])
def test_pot_measurements(noise):
    rng = np.random.default_rng(21)
    prof = pot_profile()
    p, _ = revolve(prof, 60000, rng)
    q, shift, (pts,) = random_pose(rng, p)
    sp = mean_spacing(pts)
    pts = pts + rng.normal(0.0, noise * sp, pts.shape)
    rev = fit_axis(pts)
    v = measure(pts, rev, sp)
    assert v.rim_present and v.base_present and v.rim_fraction == pytest.approx(1.0, abs=0.01)
    assert v.rim_diameter == pytest.approx(2 * pot_radius(100.0), rel=0.005)
    assert v.base_diameter == pytest.approx(2 * pot_radius(0.0), rel=0.005)
    assert v.max_diameter == pytest.approx(100.0, rel=0.005)
    assert v.height == pytest.approx(100.0, rel=0.005)
    # the wall is 4 across r; across the wall it is 4 cos(slope) (3.6-4); the base is 6 thick
    assert 3.5 < v.wall_thickness[0] < 4.0 and v.wall_thickness[2] == pytest.approx(6.0, abs=0.5)
    # the profile lies on the section, within 0.3 spacing (heights from the base: the pose moved 0 to shift)
    rz = v.profile.rz - [0.0, (shift - rev.point) @ rev.axis]
    assert np.median(_segment_distance(rz, prof)) <= 0.3 * sp
    rep = v.report()
    assert rep["rim_present"] and np.allclose(rep["axis"], rev.axis, atol=1e-6) and rep["residual"] < 0.08


def test_sherd_rim_diameter_and_fraction():
    rng = np.random.default_rng(5)
    p, _ = broken_sherd(25000, rng)
    _, _, (pts,) = random_pose(rng, p)
    sp = mean_spacing(pts)
    pts = pts + rng.normal(0.0, 0.5 * sp, pts.shape)
    v = measure(pts, fit_axis(pts), sp)
    assert v.rim_present and not v.base_present and v.base_diameter is None
    assert v.rim_diameter == pytest.approx(2 * pot_radius(100.0), rel=0.02)
    assert v.rim_fraction == pytest.approx(40 / 360, abs=0.02)


def test_a_body_sherd_has_no_rim():
    rng = np.random.default_rng(6)
    p, _ = broken_sherd(40000, rng)
    top = p[:, 2] < 85 + 5 * np.sin(np.arctan2(p[:, 1], p[:, 0]) * 9)  # broken at the top as well
    pts = p[top]
    v = measure(pts, fit_axis(pts), mean_spacing(pts))
    assert not v.rim_present and v.rim_diameter is None and v.rim_fraction is None
    assert v.report()["rim_present"] is False
