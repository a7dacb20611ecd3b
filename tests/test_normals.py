"""PCA normals and their MST orientation against straightforward references."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import cube, plane, pocket_box, sphere
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order

from stoneline.method.neighbors import estimate_radius, radius_neighbors
from stoneline.method.normals import centroid_cov, orient_normals, pca_normals


def _reference_pca(points, idx, counts):
    n = len(points)
    nrm, cen, ev = np.full((n, 3), np.nan), np.full((n, 3), np.nan), np.full((n, 3), np.nan)
    for i in range(n):
        c, cov = centroid_cov(points, idx[i], counts[i])
        cen[i] = c
        if counts[i] >= 3:
            w, v = np.linalg.eigh(cov)
            ev[i], nrm[i] = w, v[:, 0]
    return nrm, cen, ev


def _neighbourhoods(pts, k=16):
    r = estimate_radius(pts, k)
    return radius_neighbors(pts, r, 2 * k, reach=1.5)


@pytest.mark.parametrize("shape", ["plane", "sphere", "cube", "noisy", "line", "blob"])
def test_pca_matches_lapack(rng, shape):
    pts = {"plane": lambda: plane(rng, 3000), "sphere": lambda: sphere(rng, 3000), "cube": lambda: cube(rng, 3000),
           "noisy": lambda: sphere(rng, 3000) + rng.normal(scale=0.01, size=(3000, 3)),
           "line": lambda: np.c_[rng.uniform(size=3000), np.zeros((3000, 2))] + rng.normal(scale=1e-9, size=(3000, 3)),
           "blob": lambda: rng.normal(size=(3000, 3))}[shape]()
    nbh = _neighbourhoods(pts)
    nrm, cen, ev = pca_normals(pts, nbh.idx, nbh.counts)
    rn, rc, rev = _reference_pca(pts, nbh.idx, nbh.counts)
    assert np.array_equal(cen, rc)  # the same sums in the same order
    ok = np.isfinite(rn[:, 0])
    assert np.array_equal(ok, np.isfinite(nrm[:, 0])) and np.array_equal(ok, np.isfinite(ev[:, 0]))
    scale = rev[ok, 2:3]
    assert np.all(np.abs(ev[ok] - rev[ok]) <= 1e-12 * scale)
    assert np.all(np.diff(ev[ok], axis=1) >= 0)
    assert np.allclose(np.linalg.norm(nrm[ok], axis=1), 1.0, atol=1e-14)
    # the normal, up to its sign, where the smallest eigenvalue is well separated
    sep = (rev[ok, 1] - rev[ok, 0]) > 1e-6 * scale[:, 0]
    sin = np.linalg.norm(np.cross(nrm[ok], rn[ok]), axis=1)
    assert np.all(sin[sep] < 1e-9)
    if shape in ("plane", "sphere", "cube"):
        assert sep.mean() > 0.99


def test_pca_degenerate_neighbourhoods():
    pts = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [5, 5, 5], [5, 5, 5], [5, 5, 5]])
    idx = np.array([[0, 1, 2, 3], [1, 0, 2, -1], [2, 1, -1, -1], [3, 0, 1, 2],
                    [4, 5, 6, -1], [5, 4, 6, -1], [6, 4, 5, -1]], dtype=np.int32)
    counts = np.array([4, 3, 2, 4, 3, 3, 3], dtype=np.int32)
    nrm, cen, ev = pca_normals(pts, idx, counts)
    assert np.isnan(nrm[2]).all() and np.isnan(ev[2]).all()  # fewer than 3 points
    assert np.array_equal(cen[2], [1.5, 0, 0])
    assert np.allclose(np.abs(nrm[0]), [0, 0, 1])  # planar: the plane's normal
    assert abs(nrm[1, 0]) < 1e-12  # collinear: any direction across the line
    assert np.allclose(ev[4:], 0.0) and np.isfinite(nrm[4:]).all()  # coincident: zero covariance, a unit vector
    assert np.allclose(np.linalg.norm(nrm[4:], axis=1), 1.0)


def _reference_orient(points, normals, idx, graph_neighbors=6, direction=(0.0, 0.0, 1.0), viewpoint=None):
    """Hoppe's orientation as scipy does it: sorted edges, Kruskal, breadth-first sign propagation."""
    n = len(points)
    ok = np.isfinite(normals).all(axis=1)
    k = min(graph_neighbors + 1, idx.shape[1])
    rows = np.repeat(np.arange(n), k - 1)
    cols = idx[:, 1:k].ravel()
    keep = (cols >= 0) & ok[rows] & ok[np.maximum(cols, 0)] & (rows != cols)
    rows, cols = rows[keep], cols[keep]
    dots = np.einsum("ij,ij->i", normals[rows], normals[cols])
    w = np.round((1.0 - np.abs(dots)) * 65535.0).astype(np.uint16)
    parent = np.arange(n)

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    tr, tc = [], []
    for e in np.argsort(w, kind="stable"):
        a, b = find(rows[e]), find(cols[e])
        if a != b:
            parent[b] = a
            tr.append(rows[e])
            tc.append(cols[e])
    comp = np.array([find(i) for i in range(n)])
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    height = np.where(ok, points @ d, -np.inf)
    order = np.lexsort((height, comp))
    seeds = order[np.r_[np.nonzero(np.diff(comp[order]))[0], n - 1]]
    seeds = seeds[ok[seeds]]
    toward = (np.asarray(viewpoint, float) - points[seeds]) if viewpoint is not None else np.broadcast_to(d, (len(seeds), 3))
    sign = np.ones(n + 1)
    r2 = np.r_[tr, tc, np.full(len(seeds), n), seeds].astype(int)
    c2 = np.r_[tc, tr, seeds, np.full(len(seeds), n)].astype(int)
    g = coo_matrix((np.ones(len(r2)), (r2, c2)), shape=(n + 1, n + 1)).tocsr()
    bfs, pred = breadth_first_order(g, n, directed=False, return_predecessors=True)
    seed_sign = dict(zip(seeds, np.where(np.einsum("ij,ij->i", normals[seeds], toward) < 0, -1.0, 1.0)))
    for i in bfs[1:]:
        p = pred[i]
        sign[i] = seed_sign[i] if p == n else sign[p] * (-1.0 if normals[i] @ normals[p] < 0 else 1.0)
    return normals * sign[:n, None], len(np.unique(comp[ok]))


@pytest.mark.parametrize("shape", ["sphere", "cube", "pocket", "two patches", "nan normals"])
def test_orientation_matches_reference(rng, shape):
    if shape == "two patches":  # two components, one seed each
        pts = np.concatenate([plane(rng, 1500), plane(rng, 1500) + [3.0, 0.0, 0.5]])
    elif shape == "pocket":
        pts = pocket_box(rng, 6000)
    else:
        pts = {"sphere": sphere, "cube": cube, "nan normals": sphere}[shape](rng, 5000)
    nbh = _neighbourhoods(pts)
    nrm, _, _ = pca_normals(pts, nbh.idx, nbh.counts)
    nrm *= np.where(rng.uniform(size=len(pts)) < 0.5, -1.0, 1.0)[:, None]  # scramble the signs
    if shape == "nan normals":
        nrm[rng.choice(len(pts), 300, replace=False)] = np.nan
    for kwargs in ({}, {"direction": (1.0, -2.0, 0.5)}, {"viewpoint": np.array([0.3, 5.0, -2.0])},
                   {"graph_neighbors": 3}, {"graph_neighbors": 40}):
        got, n_comp = orient_normals(pts, nrm, nbh.idx, **kwargs)
        want, want_comp = _reference_orient(pts, nrm, nbh.idx, **kwargs)
        assert n_comp == want_comp
        assert np.array_equal(got, want, equal_nan=True)
    if shape == "two patches":
        assert n_comp == 2


def test_orientation_without_graph_columns(rng):
    pts = plane(rng, 400)
    nrm = np.tile([0.0, 0.0, -1.0], (400, 1))
    got, n_comp = orient_normals(pts, nrm, np.arange(400, dtype=np.int32)[:, None])
    assert n_comp == 400 and np.all(got[:, 2] == 1.0)  # every point its own component, seeded toward +z
    got, n_comp = orient_normals(pts, np.full((400, 3), np.nan), np.arange(400, dtype=np.int32)[:, None])
    assert n_comp == 0 and np.isnan(got).all()


def test_orient_returns_components_of_separate_parts(rng):
    from stoneline.method.neighbors import radius_neighbors
    from stoneline.method.normals import orient_normals, pca_normals

    a = np.c_[rng.uniform(0, 1, (2000, 2)), np.zeros(2000)]
    pts = np.vstack([a, a + [5.0, 0, 0]])
    nbh = radius_neighbors(pts, 0.06, 32)
    nrm, _, _ = pca_normals(pts, nbh.idx, nbh.counts)
    out, n_comp, comp = orient_normals(pts, nrm, nbh.idx, return_components=True)
    assert n_comp == 2 and set(np.unique(comp)) == {0, 1}
    assert len(np.unique(comp[:2000])) == 1 and comp[0] != comp[-1]
    assert np.all(out[:, 2] > 0)
