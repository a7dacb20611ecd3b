"""The axis of a surface of revolution (issue 24): pots, sherds, cones, and what is no vessel."""

import numpy as np
import pytest
from conftest import broken_sherd, pot_profile, random_pose, revolve

from stoneline.errors import InvalidInputError, InvalidParameterError
from stoneline.geometry.revolution import axis_frame, cylindrical, fit_axis, line_complex_axis
from stoneline.method.neighbors import mean_spacing


def _noisy(rng, points, noise):
    return points + rng.normal(0.0, noise * mean_spacing(points), points.shape)


def _angle(a, b):
    return np.degrees(np.arccos(np.clip(a @ b, -1.0, 1.0)))


@pytest.mark.parametrize("noise", [0.0, 0.5, 1.0])
def test_pot_axis_within_half_a_degree_rim_up(noise):
    rng = np.random.default_rng(11)
    p, _ = revolve(pot_profile(), 60000, rng)
    q, shift, (pts,) = random_pose(rng, p)
    rev = fit_axis(_noisy(rng, pts, noise))
    assert _angle(rev.axis, q[:, 2]) <= 0.5  # the sign too: base -> rim
    assert np.linalg.norm(np.cross(rev.point - shift, q[:, 2])) < 0.3
    assert rev.closed == (True, False) and "open end" in rev.rule
    assert rev.residual < 0.08


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sherd_axis_within_two_degrees(seed):
    rng = np.random.default_rng(seed)
    p, _ = broken_sherd(25000, rng)
    q, _, (pts,) = random_pose(rng, p)
    rev = fit_axis(_noisy(rng, pts, 0.5))
    assert _angle(rev.axis, q[:, 2]) <= 2.0
    assert rev.closed == (False, False) and "level" in rev.rule


def test_cone_axis_points_to_the_wider_end():
    rng = np.random.default_rng(3)
    z = np.linspace(0.0, 80.0, 200)
    prof = np.vstack([np.column_stack([20 + 0.4 * z, z]), np.column_stack([17 + 0.4 * z[::-1], z[::-1]])])
    p, _ = revolve(prof, 40000, rng)
    q, _, (pts,) = random_pose(rng, p)
    rev = fit_axis(_noisy(rng, pts, 0.25))
    assert _angle(rev.axis, q[:, 2]) <= 0.5
    assert "wider end" in rev.rule


def test_a_closed_form_line_complex_is_exact():
    t, h = np.meshgrid(np.linspace(0, 2 * np.pi, 90, endpoint=False), np.linspace(-1, 1, 30))
    pts = np.column_stack([np.cos(t).ravel(), np.sin(t).ravel(), h.ravel()]) + [0.5, -0.2, 0.0]
    nrm = np.column_stack([np.cos(t).ravel(), np.sin(t).ravel(), 0 * h.ravel()])
    a, q, vals = line_complex_axis(pts, nrm)
    assert abs(abs(a[2]) - 1) < 1e-9 and np.allclose(q[:2], [0.5, -0.2], atol=1e-9)
    assert vals[0] < 1e-9 < vals[1]


def test_cylindrical_coordinates_and_frame():
    basis = axis_frame(np.array([0.0, 0.0, 2.0]))
    assert np.allclose(basis @ basis.T, np.eye(3)) and np.linalg.det(basis) > 0 and np.allclose(basis[2], [0, 0, 1])
    r, z, _ = cylindrical(np.array([[3.0, 4.0, 5.0]]), np.array([0.0, 0.0, 1.0]), np.zeros(3))
    assert np.allclose([r[0], z[0]], [5.0, 5.0])


def test_no_vessel_leaves_a_large_residual(rng):
    # an ellipsoid of three different axes and a box: no axis makes the normals meet it
    u = rng.normal(size=(30000, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    assert fit_axis(u * [1.0, 0.7, 0.5]).residual > 0.15
    assert fit_axis(u * [1.0, 1.0, 0.5]).residual < 0.02  # a spheroid is one


def test_bad_input():
    with pytest.raises(InvalidParameterError, match="points must be"):
        fit_axis(np.zeros((10, 2)))
    with pytest.raises(InvalidInputError, match="at least 50"):
        fit_axis(np.zeros((10, 3)))


def test_decoration_does_not_move_the_axis():
    # twelve flutes 1 deep and 3 wide cut in the exterior between heights 20 and 80
    rng = np.random.default_rng(0)
    p, n = revolve(pot_profile(), 60000, rng)
    r = np.hypot(p[:, 0], p[:, 1])
    outside = (n[:, 2] ** 2 < 0.5) & (np.einsum("ij,ij->i", n[:, :2], p[:, :2]) > 0) & (p[:, 2] > 20) & (p[:, 2] < 80)
    arc = r * np.abs(np.angle(np.exp(12j * np.arctan2(p[:, 1], p[:, 0])))) / 12
    p[:, :2] *= ((r - np.where(outside, np.clip(1 - arc / 1.5, 0, None), 0.0)) / r)[:, None]
    q, _, (pts,) = random_pose(rng, p)
    rev = fit_axis(_noisy(rng, pts, 0.5))
    assert _angle(rev.axis, q[:, 2]) <= 0.5 and rev.residual < 0.05
