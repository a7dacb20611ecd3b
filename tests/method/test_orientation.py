"""Normal orientation across pieces (stoneline.method.orientation)."""

from __future__ import annotations

import numpy as np

from stoneline.method.orientation import OrientationPart, orientation_part, solve_orientation


def test_solve_orientation_many_components():
    """Tens of thousands of tile components (node ids beyond int32 products) still pair up right."""
    m = 30_000
    ids = np.arange(m, dtype=np.int64)
    comp = np.arange(m, dtype=np.int32)
    up = np.tile(np.float32([0, 0, 1]), (m, 1))
    flipped = np.where((np.arange(m) % 3 == 0)[:, None], -up, up)
    seeds = np.c_[np.arange(m), np.zeros(m), np.ones(m), np.ones(m)]  # each its own seed, along direction 0
    t0 = OrientationPart(components=m, seeds=seeds, ids=ids, core=np.ones(m, bool), comp=comp, normals=up)
    t1 = OrientationPart(components=m, ids=ids, core=np.zeros(m, bool), comp=comp, normals=flipped)
    flips, n_comp = solve_orientation([t0, t1])
    assert n_comp == m
    assert all(f == 1.0 for f in flips[0].values())
    got = np.array([flips[1][c] for c in range(m)])
    assert np.array_equal(got, np.where(np.arange(m) % 3 == 0, -1.0, 1.0))


def test_two_halves_of_a_sphere_agree_and_face_out(rng):
    """Each half oriented on its own, one of them inside out: the votes in the band flip it back."""
    p = rng.normal(size=(4000, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    ids = np.arange(len(p))
    parts = []
    for t, (lo, hi) in enumerate((([-2, -2, -2], [0, 2, 2]), ([0, -2, -2], [2, 2, 2]))):
        lo, hi = np.array(lo, float), np.array(hi, float)
        read = np.all((p >= lo - 0.3) & (p <= hi + 0.3), axis=1)
        core = np.all((p[read] >= lo) & (p[read] < hi), axis=1)
        nrm = p[read] * (-1.0 if t == 1 else 1.0)  # the second tile came out inside out
        parts.append(orientation_part(p[read], nrm, np.zeros(read.sum(), np.int32), core, ids[read], lo, hi,
                                      radius=0.1))
    flips, n_comp = solve_orientation(parts)
    assert n_comp == 1
    assert flips[0][0] == 1.0 and flips[1][0] == -1.0
