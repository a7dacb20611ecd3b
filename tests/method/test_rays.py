"""Ray votes on which side is out (stoneline.method.rays): closed shapes, open sheets, hollows."""

import numpy as np

from stoneline.method import rays


def _sphere(rng, n=4000, r=10.0):
    p = rng.normal(size=(n, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    return p * r, p


def _occ(points, cell):
    from stoneline.method import isolate

    return rays.occupancy(isolate.voxel_keys(isolate.voxel_codes(points, cell)), cell)


def test_a_closed_shape_votes_outward_and_an_inward_one_inward(rng):
    pts, nrm = _sphere(rng)
    occ = _occ(pts, 1.0)
    every = np.ones(len(pts), bool)
    out = rays.ray_votes(pts, nrm, occ, every)
    assert (out == 1).mean() > 0.95
    inward = rays.ray_votes(pts, -nrm, occ, every)
    assert (inward == -1).mean() > 0.95
    total, count = rays.component_votes(inward, np.zeros(len(pts), np.int32), every)[0]
    assert rays.decisive(total, count) == -1


def test_an_open_sheet_with_grooves_gives_no_decisive_vote(rng):
    xy = rng.uniform(0, 60, (20000, 2))
    z = -2.0 * np.clip(1 - np.abs(xy[:, 0] - 30) / 3, 0, None)  # a V groove 6 wide, 2 deep
    pts = np.c_[xy, z]
    nrm = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
    slope = np.abs(xy[:, 0] - 30) < 3
    nrm[slope] = np.c_[np.sign(xy[slope, 0] - 30) * 2 / 3, np.zeros(slope.sum()), np.ones(slope.sum())]
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    occ = _occ(pts, 1.5)
    every = np.ones(len(pts), bool)
    for sign in (1, -1):
        v = rays.ray_votes(pts, sign * nrm, occ, every)
        total, count = rays.component_votes(v, np.zeros(len(pts), np.int32), every).get(0, (0, 0))
        assert rays.decisive(total, count) == 0


def test_voters_depend_on_position_not_row(rng):
    pts, _ = _sphere(rng)
    a = rays.voters(pts, 1.0)
    perm = rng.permutation(len(pts))
    assert np.array_equal(rays.voters(pts[perm], 1.0), a[perm])
    assert 0.03 < a.mean() < 0.1


def test_the_grid_is_coarsened_to_its_cap_and_no_further():
    keys = np.array([[0, 0, 0], [3 * rays.MAX_CELLS, 0, 0]])
    occ = rays.occupancy(keys, 0.5)
    m = int(np.ceil((3 * rays.MAX_CELLS + 1) / rays.MAX_CELLS))  # whole cells of the finer grid
    assert max(occ.grid.shape) <= rays.MAX_CELLS and occ.cell == 0.5 * m
    assert occ.grid[0, 0, 0] and occ.grid[-1, 0, 0] and occ.grid.sum() == 2
    # two objects far apart: the grid would merge them into a few cells each, and its rays say nothing
    assert rays.occupancy(np.array([[0, 0, 0], [100 * rays.MAX_CELLS, 0, 0]]), 0.5).empty
