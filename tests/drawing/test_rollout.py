"""Rollouts (issue 24): cylinders and cones unrolled at true scale, the seam, and what is refused."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import grooved_cylinder, pot_profile, random_pose, revolve, xyz_ply

from stoneline.cli import main
from stoneline.drawing.rollout import fit_surface, seam_angle, unroll_lines, unroll_points
from stoneline.errors import InvalidInputError
from stoneline.geometry.lines import Polyline
from stoneline.geometry.revolution import axis_frame, fit_axis
from stoneline.method.neighbors import mean_spacing


@pytest.fixture(scope="module")
def seal():
    """The grooved seal with 0.03 of noise, and outward PCA normals (the detection's kind)."""
    from stoneline.method.neighbors import build_tree, radius_neighbors
    from stoneline.method.normals import pca_normals

    rng = np.random.default_rng(1)
    p = grooved_cylinder(rng)
    p = p + rng.normal(0.0, 0.03, p.shape)
    nb = radius_neighbors(p, 3 * mean_spacing(p), 48, tree=build_tree(p))
    n, _, _ = pca_normals(p, nb.idx, nb.counts)
    out = np.einsum("ij,ij->i", n, p - [0.0, 0.0, 40.0]) < 0
    return p, np.where(out[:, None], -n, n)


def test_grooves_lie_where_they_should_and_the_width_is_the_circumference(seal):
    seal, normals = seal
    rev = fit_axis(seal)
    surf = fit_surface(seal, rev, "cylinder", normals=normals)
    assert surf.kind == "cylinder" and surf.width == pytest.approx(2 * np.pi * 30.0, rel=0.005)
    # angles round the axis from the frame's first direction, to the file's
    e1 = axis_frame(surf.axis)[0]
    file_angle0 = np.degrees(np.arctan2(e1[1], e1[0]))
    seam = 10.0
    uvd, _, keep = unroll_points(seal, normals, surf, seam)
    seal = seal[keep]
    sp = mean_spacing(seal)
    deep = uvd[:, 2] < -0.7  # the grooves' floors (1 deep)
    # heights along the axis: the rings at 20 and 55 (the band starts at the seal's foot)
    v = uvd[deep, 1] + surf.z0 + (rev.point @ surf.axis)
    for h in (20.0, 55.0):
        near = np.abs(v - h) < 3
        assert abs(np.median(v[near]) - h) <= sp
    # round it: the flutes at 60 and 200 degrees of the file
    u = uvd[deep, 0]
    ring = np.any([np.abs(v - h) < 3 for h in (20.0, 55.0)], axis=0)
    for a in (60.0, 200.0):
        expected = np.radians((a - file_angle0 - seam) % 360.0) * surf.r0
        near = (np.abs(u - expected) < 5) & ~ring
        assert abs(np.median(u[near]) - expected) <= sp


def test_lines_are_cut_at_the_seam():
    t = np.linspace(0, 2 * np.pi, 73)[:-1]
    ring = Polyline(np.column_stack([10 * np.cos(t), 10 * np.sin(t), np.full_like(t, 5.0)]), 1, True)
    from stoneline.drawing.rollout import Surface

    surf = Surface("cylinder", np.array([0.0, 0.0, 1.0]), np.zeros(3), 10.0, 0.0, 0.0, 10.0, 0.0)
    parts = unroll_lines([ring], surf, 3.0)
    part = parts[0]
    assert len(parts) == 2 and all(np.allclose(p.points[:, 1], 5.0) for p in parts)
    assert sum(p.length() for p in parts) == pytest.approx(ring.length(), rel=0.02)
    assert part.kind == 1


def test_the_seam_avoids_the_lines():
    from stoneline.drawing.rollout import Surface

    surf = Surface("cylinder", np.array([0.0, 0.0, 1.0]), np.zeros(3), 10.0, 0.0, 0.0, 10.0, 0.0)
    e1, e2, _ = axis_frame(surf.axis)
    lines = []
    for deg in (20.0, 100.0, 170.0, 250.0):  # lines along the axis
        d = np.cos(np.radians(deg)) * e1 + np.sin(np.radians(deg)) * e2
        lines.append(Polyline(np.outer(np.linspace(0, 10, 20), [0, 0, 1]) + 10 * d, 2))
    seam = seam_angle(lines, surf)
    assert 250 + 30 < (seam if seam > 180 else seam + 360) < 380 - 30, seam  # in the widest gap, clear of both


def test_a_cone_keeps_its_radii_slant_and_arc_lengths():
    rng = np.random.default_rng(2)
    z = np.linspace(0.0, 60.0, 120)
    prof = np.vstack([np.column_stack([20 + 0.25 * z, z]), np.column_stack([18 + 0.25 * z[::-1], z[::-1]])])
    p, n = revolve(prof, 60000, rng)
    _, _, (pts, nrm) = random_pose(rng, p, n)
    rev = fit_axis(pts)
    surf = fit_surface(pts, rev, "auto", normals=nrm)
    assert surf.kind == "cone"
    rep = surf.report(np.zeros(3), 0.0)
    assert rep["radius_bottom"] == pytest.approx(20.0, rel=0.01) and rep["radius_top"] == pytest.approx(35.0, rel=0.01)
    assert rep["slant"] == pytest.approx(60.0 * np.hypot(1, 0.25), rel=0.01)
    # a circle on the cone unrolls to an arc of its own length
    t = np.linspace(0, 2 * np.pi, 721)[:-1]
    e1, e2, a = axis_frame(surf.axis)
    zc = 0.5 * (surf.z0 + surf.z1)
    circle = rev.point + zc * a + surf.radius(zc) * (np.cos(t)[:, None] * e1 + np.sin(t)[:, None] * e2)
    (arc,) = unroll_lines([Polyline(circle, 1)], surf, 0.0)
    assert arc.length() == pytest.approx(2 * np.pi * surf.radius(zc), rel=0.005)


def test_auto_skips_a_pot_and_cylinder_refuses_it():
    rng = np.random.default_rng(3)
    p, _ = revolve(pot_profile(), 30000, rng)
    rev = fit_axis(p)
    assert not fit_surface(p, rev, "auto").fits
    with pytest.raises(InvalidInputError, match="pot.ply: not a cylinder: the best cylinder leaves"):
        fit_surface(p, rev, "cylinder", "pot.ply")


def test_draw_writes_the_rollout(tmp_path, seal, capsys):
    scan = xyz_ply(tmp_path / "seal.ply", seal[0])
    out = tmp_path / "o"
    assert main(["draw", str(scan), "--units", "mm", "--unroll", "auto", "--seam", "30", "-o", str(out), "-q"]) == 0
    for name in ("rollout.svg", "rollout.pdf", "rollout.dxf"):
        assert (out / name).stat().st_size > 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["unroll"]["surface"] == "cylinder" and rep["unroll"]["seam"] == 30.0
    assert rep["unroll"]["width"] == pytest.approx(2 * np.pi * 30.0, rel=0.005)
    assert "rollout.svg" in rep["files"]
    svg = (out / "rollout.svg").read_text()
    assert 'inkscape:label="VALLEY"' in svg and "rollout of the cylinder" in svg
    # a pot: auto warns and writes no rollout
    rng = np.random.default_rng(4)
    pot = xyz_ply(tmp_path / "pot.ply", revolve(pot_profile(), 30000, rng)[0])
    assert main(["draw", str(pot), "--units", "mm", "--unroll", "auto", "-o", str(tmp_path / "p")]) == 0
    assert "no rollout" in capsys.readouterr().err and not (tmp_path / "p" / "rollout.svg").exists()
    assert main(["draw", str(pot), "--units", "mm", "--unroll", "cylinder", "-o", str(tmp_path / "q")]) == 3
    assert not (tmp_path / "q").exists()
