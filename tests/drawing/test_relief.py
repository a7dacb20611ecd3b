"""Demarcating curves of the soft relief (stoneline.drawing.relief), on shapes whose inflections are known."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from stoneline.drawing.relief import demarcating_curves, demarcating_fields
from stoneline.drawing.visibility import depth_buffer

# a hemisphere of radius 10 centred 6 below the plane, joined to it by a fillet of radius 10:
# convex on the cap, concave on the fillet, the inflection where they touch
CAP, BELOW, FILLET = 10.0, -6.0, 10.0
FOOT = np.sqrt((CAP + FILLET) ** 2 - (FILLET - BELOW) ** 2)  # where the fillet meets the plane: 12
INFLECTION = FOOT * CAP / (CAP + FILLET)  # 6


def bump_height(r):
    """Height and radial slope of the filleted cap at radius r."""
    z, dz = np.zeros_like(r), np.zeros_like(r)
    cap, fil = r <= INFLECTION, (r > INFLECTION) & (r < FOOT)
    z[cap] = BELOW + np.sqrt(CAP ** 2 - r[cap] ** 2)
    dz[cap] = -r[cap] / np.sqrt(CAP ** 2 - r[cap] ** 2)
    u = r[fil] - FOOT
    z[fil] = FILLET - np.sqrt(FILLET ** 2 - u ** 2)
    dz[fil] = u / np.sqrt(FILLET ** 2 - u ** 2)
    return z, dz


def height_field(rng, height, n=60000, half=25.0, noise=0.0):
    """(n, 3) points of z = height(x, y) over a square, their unit normals, and their spacing."""
    xy = rng.uniform(-half, half, (n, 2))
    z, grad = height(xy)
    normals = np.c_[-grad, np.ones(n)]
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    sp = 2 * half / np.sqrt(n)
    return np.c_[xy, z] + rng.normal(0.0, noise * sp, (n, 3)), normals, sp


def bump(xy):
    r = np.hypot(xy[:, 0], xy[:, 1])
    z, dz = bump_height(r)
    return z, (dz / np.maximum(r, 1e-12))[:, None] * xy


def curves_of(pts, normals, sp, width, **kw):
    return demarcating_curves(pts, normals, depth_buffer(pts, sp, 0.75 * sp), 4 * sp, width, **kw)


@pytest.mark.parametrize("noise", [0.0, 0.3])
def test_a_hemispherical_bump_on_a_plane_gives_a_closed_circle_at_its_inflection(rng, noise):
    pts, normals, sp = height_field(rng, bump, noise=noise)
    curves = curves_of(pts, normals, sp, 2 * sp)
    assert len(curves) == 1
    (c,) = curves
    assert np.allclose(c[0], c[-1])  # closed
    r = np.hypot(c[:, 0], c[:, 1])
    # within a spacing and a half everywhere (smoothing a curvature that jumps from convex 1/10 to
    # concave 1/10 at a slant pulls the zero crossing toward the cap by about two thirds of a spacing)
    assert np.abs(r - INFLECTION).max() < 1.5 * sp
    assert abs(np.mean(r) - INFLECTION) < 0.75 * sp
    length = np.linalg.norm(np.diff(c, axis=0), axis=1).sum()
    assert abs(length - 2 * np.pi * INFLECTION) < 0.03 * 2 * np.pi * INFLECTION


def step(xy, height=2.0, width=3.0):
    """A smooth step z = height tanh(x / width): convex above x = 0, concave below, the inflection on x = 0."""
    t = np.tanh(xy[:, 0] / width)
    return height * t, np.c_[height * (1 - t ** 2) / width, np.zeros(len(xy))]


def test_a_smooth_step_gives_one_straight_curve_on_its_inflection(rng):
    pts, normals, sp = height_field(rng, step, noise=0.3)
    curves = curves_of(pts, normals, sp, 2 * sp)
    got = np.vstack(curves)
    assert np.abs(got[:, 0]).max() < 1.0 * sp
    assert np.ptp(got[:, 1]) > 0.8 * 50  # along the whole step, less the masked border


def test_no_curve_is_drawn_beside_a_crease_already_drawn(rng):
    pts, normals, sp = height_field(rng, step)
    crease = np.array([[0.0, -30.0], [0.0, 30.0]])
    assert not curves_of(pts, normals, sp, 2 * sp, creases=[crease])
    # a crease elsewhere takes nothing away
    assert curves_of(pts, normals, sp, 2 * sp, creases=[crease + [15.0, 0.0]])


def test_a_noisy_plane_with_estimated_normals_has_no_relief(rng):
    """Scan noise of 0.3 spacing, normals fitted to 16 neighbours as the method does: no curve."""
    pts, _, sp = height_field(rng, lambda xy: (np.zeros(len(xy)), np.zeros((len(xy), 2))), noise=0.3)
    _, idx = cKDTree(pts).query(pts, 16)
    nb = pts[idx] - pts[idx].mean(axis=1, keepdims=True)
    normals = np.linalg.eigh(np.einsum("nki,nkj->nij", nb, nb))[1][:, :, 0]
    assert not curves_of(pts, normals, sp, 2 * sp)


def test_a_broad_form_is_found_at_its_own_width(rng):
    """The bump 4x as large: too gentle at the finest width, found at a coarser one, still at the inflection."""
    def big(xy):
        z, g = bump(xy / 4.0)
        return 4.0 * z, g

    pts, normals, sp = height_field(rng, big, half=100.0)
    fields = demarcating_fields(pts, normals, depth_buffer(pts, sp, 0.75 * sp), 4 * sp, 2 * sp)
    assert np.nanmax(fields[1]) < 0.1  # under the floor at the finest width
    c = np.vstack(curves_of(pts, normals, sp, 2 * sp))
    assert np.abs(np.hypot(c[:, 0], c[:, 1]) - 4 * INFLECTION).max() < 0.05 * 4 * INFLECTION


def test_the_drawing_draws_the_bumps_circle_on_the_contour_pen_with_the_methods_normals(rng):
    """End to end: the method's own normals and splat radii, the top view of a sheet; --relief off removes it."""
    from stoneline.cloud import PointCloud
    from stoneline.drawing.make import make_sheet
    from stoneline.drawing.params import DrawingParams
    from stoneline.method.run import draw_cloud

    pts, _, sp = height_field(rng, bump, n=40000, half=20.0)
    res = draw_cloud(PointCloud(xyz=pts))
    params = dict(views=("top",), units="mm", scale=1.0, section="off")
    sheet, _ = make_sheet(res.points, res.lines.polylines, DrawingParams(**params))
    (view,) = sheet.views
    # sheet mm at 1:1 back to the object's (x, y): the top view looks down z with x to the right
    got = [np.c_[s.points[:, 0] - view.origin[0], view.origin[1] - s.points[:, 1]]
           for s in sheet.layer_strokes("CONTOUR")]
    on_circle = [c for c in got if np.abs(np.hypot(c[:, 0], c[:, 1]) - INFLECTION).max() < 2 * sp]
    assert sum(np.linalg.norm(np.diff(c, axis=0), axis=1).sum() for c in on_circle) > 0.8 * 2 * np.pi * INFLECTION
    off, _ = make_sheet(res.points, res.lines.polylines, DrawingParams(relief="off", **params))
    assert len(off.layer_strokes("CONTOUR")) < len(got)
