"""The CAD family of the generator: exact samples and sharp edges of B-rep parts."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

build123d = pytest.importorskip("build123d",
                                reason="the CAD extra (build123d on OCP) is not installed: pip install '.[bench]'")

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
from gen import cad, surface  # noqa: E402 - benchmarks/ is on the path now

bd = build123d


def _solid(part):
    return part.solids()[0]


def _outward_ok(solid, surf, m=30, seed=0):
    """Fraction of sampled normals (away from sharp edges) with p + e n outside and p - e n inside."""
    rng = np.random.default_rng(seed)
    eps = 0.05 * surf.info["spacing"]
    far = np.flatnonzero(surf.edge_dist > 4 * eps)
    pick = rng.choice(far, min(m, len(far)), replace=False)
    good = [not solid.is_inside(tuple(surf.points[i] + eps * surf.normals[i]))
            and solid.is_inside(tuple(surf.points[i] - eps * surf.normals[i])) for i in pick]
    return np.mean(good)


def _box_edge_distance(p, half):
    a = np.abs(p)
    d = np.full(len(p), np.inf)
    for ax in range(3):
        u, v = [k for k in range(3) if k != ax]
        d = np.minimum(d, np.hypot(a[:, u] - half[u], a[:, v] - half[v]))
    return d


def test_box_edges_distances_normals():
    box = _solid(bd.Box(40, 30, 20))
    s = cad.surface_of(box, np.random.default_rng(1), 4000)
    assert s.info["sharp_edges"] == 12 and s.info["convex_edges"] == 12
    assert set(np.unique(s.edge_kind)) == {surface.CONVEX}
    half = np.array([20.0, 15.0, 10.0])
    sp = s.info["spacing"]
    # on the faces, exactly
    assert np.all(np.isclose(np.abs(s.points), half, atol=1e-9).any(axis=1))
    # the truth is sampled every spacing / 8: exact to half of that
    err = np.abs(s.edge_dist - _box_edge_distance(s.points, half))
    assert err.max() <= sp / 16 + 1e-9
    # axis-aligned outward normals
    on = np.isclose(np.abs(s.points), half, atol=1e-9)
    expect = np.where(on, np.sign(s.points), 0.0)
    single = on.sum(axis=1) == 1
    assert np.allclose(s.normals[single], expect[single], atol=1e-12)
    assert s.area == pytest.approx(2 * (40 * 30 + 40 * 20 + 30 * 20))
    assert s.info["band_share_1"] == pytest.approx(np.mean(s.edge_dist <= sp))


def test_uniform_by_area_and_exact_on_curved_faces():
    part = _solid(bd.Cylinder(10, 30))
    s = cad.surface_of(part, np.random.default_rng(2), 20000)
    r = np.hypot(s.points[:, 0], s.points[:, 1])
    side = np.abs(np.abs(s.points[:, 2]) - 15) > 1e-9
    assert np.allclose(r[side], 10.0, atol=1e-9)  # on the exact cylinder, not on the triangles
    assert np.allclose(s.normals[side, :2], s.points[side, :2] / 10.0, atol=1e-9)
    share = side.mean()  # side area 2 pi r h against 2 pi r h + 2 pi r^2
    expect = 30 / (30 + 10)
    assert abs(share - expect) < 4 * np.sqrt(expect * (1 - expect) / len(r))
    assert s.info["sharp_edges"] == 2 and s.info["seam_edges"] == 1


def test_filleted_box_has_no_sharp_edges():
    box = _solid(bd.Box(40, 30, 20))
    part = box.fillet(5, box.edges())
    s = cad.surface_of(_solid(part), np.random.default_rng(3), 3000)
    assert s.info["sharp_edges"] == 0 and s.info["smooth_edges"] > 0
    assert np.all(np.isinf(s.edge_dist)) and np.all(s.edge_kind == surface.NONE)
    assert np.allclose(np.linalg.norm(s.normals, axis=1), 1.0)
    assert _outward_ok(_solid(part), s, m=20) == 1.0


def test_box_with_through_hole():
    part = _solid(bd.Box(40, 30, 20) - bd.Cylinder(5, 20))
    s = cad.surface_of(part, np.random.default_rng(4), 5000)
    assert s.info["seam_edges"] == 1  # the hole's seam: not sharp
    assert s.info["sharp_edges"] == 14 and s.info["concave_edges"] == 0
    assert s.info["sharp_length"] == pytest.approx(2 * (40 + 30 + 20) * 2 + 2 * 2 * np.pi * 5, rel=1e-3)
    # points on the hole wall: nearest truth is a rim circle (or a box edge far away)
    wall = np.abs(np.hypot(s.points[:, 0], s.points[:, 1]) - 5) < 1e-9
    d_rim = 10 - np.abs(s.points[wall, 2])
    assert np.all(np.abs(s.edge_dist[wall] - d_rim) <= s.info["spacing"] / 16 + 1e-6)
    assert _outward_ok(part, s, m=20) == 1.0


def test_l_shape_inner_corner_is_concave():
    part = _solid(bd.Box(40, 10, 10) + bd.Pos(-15, 10, 0) * bd.Box(10, 20, 10))
    s = cad.surface_of(part, np.random.default_rng(5), 4000)
    assert s.info["concave_edges"] == 1 and s.info["convex_edges"] == 17
    # the inner corner line is x = -10, y = 5, along z
    sp = s.info["spacing"]
    near = (np.hypot(s.points[:, 0] + 10, s.points[:, 1] - 5) < 0.3 * sp) & (np.abs(s.points[:, 2]) < 5 - sp)
    assert near.any() and np.all(s.edge_kind[near] == surface.CONCAVE)


def test_vectorised_curve_distance_matches_surface():
    rng = np.random.default_rng(6)
    curves = [(np.cumsum(rng.normal(size=(int(rng.integers(2, 20)), 3)), axis=0), int(rng.integers(1, 3)))
              for _ in range(80)]
    p = rng.normal(size=(2000, 3)) * 4
    d1, k1 = surface.curve_distance(p, curves, 0.2)
    d2, k2 = cad._curve_distance(p, curves, 0.2)
    assert np.array_equal(d1, d2) and np.array_equal(k1, k2)


@pytest.mark.parametrize("variant", cad.VARIANTS)
def test_variants(variant):
    n = 5000
    for seed in (0, 1):
        s, solid = cad.cad_part(np.random.default_rng(seed), variant, n)
        assert s.points.shape == (n, 3) and s.normals.shape == (n, 3)
        assert np.allclose(np.linalg.norm(s.normals, axis=1), 1.0)
        assert s.family == "cad" and s.variant == variant
        i = s.info
        assert i["area"] == pytest.approx(s.area) and i["spacing"] == pytest.approx(np.sqrt(s.area / n))
        assert np.all((s.edge_kind > 0) == np.isfinite(s.edge_dist))
        if variant in ("plate", "ribs"):
            assert 1.5 <= i["thickness_spacings"] <= 4.0
        if variant == "smooth":
            assert i["band_share_1"] < 0.01
        if variant == "sharp":
            assert i["band_share_1"] > 0.15
        if variant != "smooth":
            assert i["sharp_edges"] > 0
        assert _outward_ok(solid, s, m=12, seed=seed) == 1.0
        if seed == 0:
            again = cad.cad_surface(np.random.default_rng(seed), variant, n)
            for name in ("points", "normals", "edge_dist", "edge_kind"):
                assert np.array_equal(getattr(s, name), getattr(again, name)), name
            assert again.info == s.info


def test_unknown_variant():
    with pytest.raises(ValueError):
        cad.cad_surface(np.random.default_rng(0), "blobby", 100)
