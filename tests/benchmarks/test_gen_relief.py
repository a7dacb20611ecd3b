"""The generator's reliefs, smooth surfaces and scan conditions (benchmarks/gen): exact truth, seeded."""

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))

from gen import conditions, relief  # noqa: E402 - benchmarks/ is on the path now
from gen.surface import CONCAVE, CONVEX  # noqa: E402


def test_profiles_and_their_creases():
    u = np.linspace(-3, 3, 601)
    g = relief.profile_height("V", u, 2.0, 1.0)
    assert g.max() == pytest.approx(1.0) and g[np.abs(u) >= 2].max() == 0
    # a V turns by atan(d / a) at each rim and twice that at its bottom; carved: rims convex, bottom concave
    (u0, a0, k0), (u1, a1, k1), (u2, a2, k2) = relief.creases("V", 2.0, 1.0)
    assert a0 == pytest.approx(np.degrees(np.arctan(0.5))) and a2 == pytest.approx(2 * a0)
    assert (k0, k1, k2) == (CONVEX, CONVEX, CONCAVE)
    assert [c[2] for c in relief.creases("V", 2.0, -1.0)] == [CONCAVE, CONCAVE, CONVEX]  # a raised band
    r = relief.profile_height("round", u, 2.0, 2.0)  # a half disc
    assert np.allclose(r[np.abs(u) < 2], np.sqrt(4 - u[np.abs(u) < 2] ** 2))
    assert relief.creases("round", 2.0, 2.0)[0][1] == pytest.approx(90.0)


def test_plane_relief_truth_is_the_distance_to_its_creases():
    s = relief.relief_surface(np.random.default_rng(4), "plane-V", 6000)
    unit, sp = s.info["unit"], s.info["spacing"]
    assert np.allclose(np.linalg.norm(s.normals, axis=1), 1)
    assert (s.normals[:, 2] > 0).all()  # a height field's outward side
    flat = np.isinf(s.edge_dist) | (s.edge_dist > 3 * sp)
    # far from every groove the patch is the plane z = 0, facing +z
    assert np.allclose(s.points[flat & (s.edge_dist > 12 * sp), 2] / unit, 0, atol=1e-9) or s.info["sharp_creases"] == 0
    if s.info["sharp_creases"]:
        assert s.edge_dist.min() < 0.2 * sp
    assert np.isfinite(s.border_dist).all() and s.border_dist.min() < sp


def test_smooth_surfaces_have_no_truth_and_exact_normals():
    for v in relief.SMOOTH_SHAPES:
        s = relief.smooth_surface(np.random.default_rng(1), v, 3000)
        assert np.isinf(s.edge_dist).all(), v
        assert np.allclose(np.linalg.norm(s.normals, axis=1), 1), v
    sph = relief.smooth_surface(np.random.default_rng(2), "sphere", 3000)
    assert np.allclose(sph.normals, sph.points / np.linalg.norm(sph.points, axis=1, keepdims=True), atol=1e-6)


def test_scan_conditions_are_seeded_and_keep_the_truth():
    surf = relief.relief_surface(np.random.default_rng(5), "cylinder-U", 8000)
    a = conditions.scan(surf, np.random.default_rng(7), 4000, noise=0.5, uneven=True, one_sided=True, clutter=2)
    b = conditions.scan(relief.relief_surface(np.random.default_rng(5), "cylinder-U", 8000), np.random.default_rng(7),
                        4000, noise=0.5, uneven=True, one_sided=True, clutter=2)
    assert np.array_equal(a.xyz, b.xyz) and np.array_equal(a.truth, b.truth)
    obj = ~a.clutter
    assert obj.sum() == 4000 and a.clutter.sum() > 0
    assert not a.truth[a.clutter].any() and np.isnan(a.normals[a.clutter]).all()
    assert np.array_equal(a.truth[obj] > 0, a.edge_dist[obj] <= conditions.TRUTH_BAND)
    assert (a.normals[obj][:, 2] > -0.3).all()  # the underside is not scanned
