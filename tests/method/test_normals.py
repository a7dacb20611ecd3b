"""PCA normals and their MST orientation against straightforward references."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import cube, plane, pocket_box, sphere

from stoneline.method.neighbors import estimate_radius, radius_neighbors
from stoneline.method.normals import FACING_DECISIVE, JOIN_AGREEMENT, centroid_cov, orient_normals, pca_normals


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
    """The two-stage orientation in plain numpy and Python: Kruskal on the face edges, then votes between patches."""
    n = len(points)
    ok = np.isfinite(normals).all(axis=1)
    k = min(graph_neighbors + 1, idx.shape[1])
    rows = np.repeat(np.arange(n), k - 1)
    cols = idx[:, 1:k].ravel()
    keep = (cols >= 0) & ok[rows] & ok[np.maximum(cols, 0)] & (rows != cols)
    rows, cols = rows[keep], cols[keep]
    pair = np.minimum(rows, cols) * n + np.maximum(rows, cols)
    _, first = np.unique(pair, return_index=True)  # one copy of each undirected edge, the first
    first.sort()
    rows, cols = rows[first], cols[first]

    def dot3(a, b):
        return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]

    e = points[cols] - points[rows]
    length = np.sqrt(dot3(e, e))
    ci, cj = dot3(normals[rows], e) / length, dot3(normals[cols], e) / length
    rel = dot3(normals[rows], normals[cols]) - 2.0 * ci * cj  # n_j . R(n_i)
    w = np.rint(np.minimum(1.0, 1.0 - np.abs(rel) + np.maximum(np.abs(ci), np.abs(cj))) * 65535.0)
    parent, parity = list(range(n)), [0] * n

    def find(i):
        p = 0
        while parent[i] != i:
            p ^= parity[i]
            i = parent[i]
        return i, p

    order = np.argsort(w, kind="stable")
    stage1 = w[order] <= round(0.25 * 65535)
    for t in order[stage1]:
        (a, pa), (b, pb) = find(rows[t]), find(cols[t])
        if a != b:
            parent[b], parity[b] = a, pa ^ pb ^ int(rel[t] < 0)
    votes = {}
    for t in order[~stage1]:
        (a, pa), (b, pb) = find(rows[t]), find(cols[t])
        if a != b:
            key = (min(a, b), max(a, b))
            votes[key] = votes.get(key, 0.0) + (-rel[t] if pa ^ pb else rel[t])
    for key in sorted(sorted(votes), key=lambda q: -abs(votes[q])):
        (a, pa), (b, pb) = find(key[0]), find(key[1])
        if a != b:
            parent[b], parity[b] = a, pa ^ pb ^ int(votes[key] < 0)
    # stage 3: components still apart, joined by the votes of the neighbours past the graph's columns
    comp = np.array([find(i)[0] for i in range(n)])
    par = np.array([find(i)[1] for i in range(n)])
    if len(np.unique(comp[ok])) > 1:
        votes, edges = {}, {}
        for i in np.flatnonzero(ok):
            for j in idx[i, k:]:
                if j < 0:
                    break
                if ok[j] and comp[j] != comp[i]:
                    e = points[j] - points[i]
                    length = np.sqrt(e @ e)
                    r = normals[i] @ normals[j] - 2.0 * (normals[i] @ e / length) * (normals[j] @ e / length)
                    key = (min(comp[i], comp[j]), max(comp[i], comp[j]))
                    votes[key] = votes.get(key, 0.0) + (-r if par[i] ^ par[j] else r)
                    edges[key] = edges.get(key, 0) + 1
        for key in sorted(sorted(votes), key=lambda q: -abs(votes[q])):
            (a, pa), (b, pb) = find(key[0]), find(key[1])
            if a != b and abs(votes[key]) >= JOIN_AGREEMENT * edges[key]:
                parent[b], parity[b] = a, pa ^ pb ^ int(votes[key] < 0)
    comp = np.array([find(i)[0] for i in range(n)])
    par = np.array([find(i)[1] for i in range(n)])
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    from stoneline.method.normals import SEED_DIRECTIONS, SEED_POINTS

    # each component's sign: the majority of its SEED_POINTS points highest along each of the SEED_DIRECTIONS
    # (equal heights: the lower row first), facing the direction or the viewpoint (0 square to it)
    vote = {c: np.zeros(len(SEED_DIRECTIONS)) for c in np.unique(comp[ok])}
    for a, u in enumerate(SEED_DIRECTIONS):
        taken = {}
        for i in sorted(np.flatnonzero(ok), key=lambda i: (-(points[i] @ u), i)):
            c = comp[i]
            if taken.get(c, 0) == SEED_POINTS:
                continue
            taken[c] = taken.get(c, 0) + 1
            toward = (np.asarray(viewpoint, float) - points[i]) if viewpoint is not None else u
            vote[c][a] += np.sign(normals[i] @ toward) * (-1.0 if par[i] else 1.0)
    # ... unless the component's normals, summed over its area (the squared distance to the farthest graph
    # neighbour), clearly face the seed direction or viewpoint one way
    far = np.where(idx[:, 1:k] >= 0, np.linalg.norm(points[np.maximum(idx[:, 1:k], 0)] - points[:, None], axis=2), 0)
    far = np.where(idx[:, 1:k].max(axis=1, initial=-1) >= 0, far.max(axis=1, initial=0.0), 1.0)  # alone: 1
    toward = (viewpoint - points) / np.linalg.norm(viewpoint - points, axis=1)[:, None] if viewpoint is not None else d
    face = np.where(ok, far ** 2 * np.sum(normals * toward, axis=1), 0.0)
    face *= np.where(par == 1, -1.0, 1.0)
    root_sign = {}
    for c, v in vote.items():
        total, magnitude = face[comp == c].sum(), np.abs(face[comp == c]).sum()
        if magnitude > 0 and abs(total) >= FACING_DECISIVE * magnitude:
            root_sign[c] = 1.0 if total > 0 else -1.0
        else:  # a tie: the first direction that votes
            first = v[v != 0][:1]
            root_sign[c] = 1.0 if v.sum() > 0 or (v.sum() == 0 and (first >= 0).all()) else -1.0
    sign = np.array([root_sign[comp[i]] * (-1.0 if par[i] else 1.0) if ok[i] else 1.0 for i in range(n)])
    return normals * sign[:, None], len(np.unique(comp[ok]))


@pytest.mark.slow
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


def _sheet_mesh(outer, inner, width):
    """A closed thin strip: the profile between two offset curves (m, 2) in (x, z), extruded along y."""
    trimesh = pytest.importorskip("trimesh")
    m = len(outer)
    loop = np.vstack([outer, inner[::-1]])
    n = len(loop)
    verts = np.vstack([np.c_[loop[:, 0], np.zeros(n), loop[:, 1]], np.c_[loop[:, 0], np.full(n, width), loop[:, 1]]])
    faces = [f for i in range(n) for f in ([i, (i + 1) % n, n + (i + 1) % n], [i, n + (i + 1) % n, n + i])]
    for i in range(m - 1):  # the end caps, a strip between the two curves
        a, b, c, d = i, i + 1, n - 2 - i, n - 1 - i
        faces += [[a, c, b], [a, d, c], [n + a, n + b, n + c], [n + a, n + c, n + d]]
    mesh = trimesh.Trimesh(verts, np.array(faces), process=True)
    trimesh.repair.fix_normals(mesh)
    assert mesh.is_watertight and mesh.volume > 0
    return mesh


def _outward(mesh, n, seed=1):
    """detect_points on ``n`` samples of ``mesh``: the samples, their true normals and n_est . n_true."""
    from stoneline.cloud import PointCloud
    from stoneline.io import sample_surface
    from stoneline.method.run import detect_points

    s = sample_surface(PointCloud(xyz=np.asarray(mesh.vertices, float), faces=np.asarray(mesh.faces)), n, seed=seed)
    det = detect_points(s.xyz)
    return s.xyz, s.normals, np.einsum("ij,ij->i", det.normals, s.normals), det.radius


@pytest.mark.parametrize("tilted", [False, True])
def test_thin_closed_plate_faces_outward_on_both_faces(tilted):
    """A box 2 spacings thick (thinner than r): graph edges cross it, yet both big faces point away from it."""
    trimesh = pytest.importorskip("trimesh")
    half, t = 0.7, 0.02  # 40k points: 1 / sqrt(density per face) ~ 0.01, r ~ 0.021 > t
    mesh = trimesh.creation.box(extents=(2 * half, 2 * half, t))
    rot = trimesh.transformations.rotation_matrix(0.6, [1.0, 2.0, 0.5]) if tilted else np.eye(4)
    mesh.apply_transform(rot)
    xyz, truth, dots, r = _outward(mesh, 40000)
    assert t < r
    local = xyz @ rot[:3, :3]  # back in the plate's frame
    big = np.abs(truth @ rot[:3, 2]) > 0.99
    inner = big & (np.abs(local[:, :2]).max(axis=1) < half - 2 * r)  # away from the rim, where PCA sees 3 faces
    for face in (1.0, -1.0):
        on = inner & (np.sign(truth @ rot[:3, 2]) == face)
        defined = on & (np.abs(dots) > 0.5)  # PCA across the plate may tilt a few normals
        assert (dots[defined] > 0).mean() >= 0.995
        assert (dots[on] > 0).mean() >= 0.98
    assert (dots[big] > 0).mean() >= 0.98


def test_thin_sheet_with_a_rolled_edge_faces_outward():
    """A sheet thinner than r, one edge rolled 3/4 of a turn: outward on the flat part and around the roll."""
    t, radius = 0.015, 0.15
    s = np.linspace(-1.0, 0.0, 200)
    phi = np.linspace(0.0, 1.5 * np.pi, 300)[1:]
    centre = np.r_[np.c_[s, np.zeros_like(s)], np.c_[radius * np.sin(phi), radius * (1 - np.cos(phi))]]
    across = np.r_[np.tile([0.0, 1.0], (len(s), 1)), np.c_[-np.sin(phi), np.cos(phi)]]
    mesh = _sheet_mesh(centre + 0.5 * t * across, centre - 0.5 * t * across, 1.0)
    xyz, truth, dots, r = _outward(mesh, 60000)
    assert t < r
    defined = np.abs(dots) > 0.5  # the PCA normal within 60 degrees of the surface's
    assert defined.mean() > 0.97  # PCA across a sheet this thin sees both faces near the rims
    assert (dots[defined] > 0).mean() >= 0.995
    assert (dots > 0).mean() >= 0.99


def test_decisive_side_votes_link_a_patch_to_the_outside_over_the_seed(rng):
    from stoneline.method import rays
    from stoneline.method.neighbors import radius_neighbors
    from stoneline.method.normals import orient_normals, pca_normals

    a = np.c_[rng.uniform(0, 1, (2000, 2)), np.zeros(2000)]
    pts = np.vstack([a, a + [5.0, 0, 0]])
    nbh = radius_neighbors(pts, 0.06, 32)
    nrm, _, _ = pca_normals(pts, nbh.idx, nbh.counts)
    # seen edge on (the seed direction along the planes): their facing decides nothing, the extreme points'
    # opposite directions cancel and the first direction that votes (+z) is the seed
    kw = {"direction": (1.0, 0.0, 0.0)}
    side = np.zeros(len(pts), np.int8)
    voters = 2000 + rng.choice(2000, 100, replace=False)
    side[voters] = -np.sign(nrm[voters, 2]).astype(np.int8)  # the second plane's outside is -z
    out, n_comp = orient_normals(pts, nrm, nbh.idx, side=side, **kw)
    both = side.copy()
    top = rng.choice(2000, 100, replace=False)
    both[top] = np.sign(nrm[top, 2]).astype(np.int8)  # the first plane's outside is +z
    out2, n2, comp = orient_normals(pts, nrm, nbh.idx, side=both, return_components=True, **kw)
    assert n2 == 2 and comp[0] != comp[-1]  # the outside node joins no parts
    assert np.all(out2[:2000, 2] > 0) and np.all(out2[2000:, 2] < 0)
    assert np.all(out[:2000, 2] > 0)  # no votes: the seed toward +z
    assert np.all(out[2000:, 2] < 0)  # the votes overrule its seed
    few = np.zeros_like(side)
    few[voters[: rays.MIN_VOTES - 1]] = side[voters[: rays.MIN_VOTES - 1]]
    assert np.all(orient_normals(pts, nrm, nbh.idx, side=few, **kw)[0][:, 2] > 0)  # too few votes: the seed
    split = side.copy()
    split[voters[::2]] *= -1  # half for, half against: not decisive
    assert np.all(orient_normals(pts, nrm, nbh.idx, side=split, **kw)[0][:, 2] > 0)
    # seen from above, an open sheet faces up whatever the rays say (they meet what hangs over it)
    assert np.all(orient_normals(pts, nrm, nbh.idx, side=side)[0][:, 2] > 0)


def test_extreme_rows_are_each_components_highest_points(rng):
    from stoneline.method.normals import SEED_DIRECTIONS, extreme_rows

    pts = rng.normal(size=(3000, 3))
    comp = rng.integers(-1, 5, size=3000)
    comp[comp == 4] = -1
    comp[:3] = 4  # a component smaller than k: all its points, in every direction
    start, rows = extreme_rows(pts, comp, 5, 32)
    assert np.array_equal(np.diff(start), [32, 32, 32, 32, 3])
    for a, u in enumerate(SEED_DIRECTIONS):
        h = pts @ u
        for c in range(5):
            mine = np.flatnonzero(comp == c)
            want = mine[np.lexsort((mine, -h[mine]))][:32]
            assert np.array_equal(rows[a, start[c]:start[c + 1]], want)


def test_facing_weighs_points_by_area(rng):
    """A closed sphere scanned 4x denser on top faces nowhere; without its underside it faces up."""
    from stoneline.method.normals import FACING_DECISIVE, facing

    p = rng.normal(size=(40000, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    keep = rng.uniform(size=len(p)) < 0.25 + 0.75 * (p[:, 2] + 1) / 2  # density 4x from bottom to top
    p = p[keep]
    nbh = _neighbourhoods(p)
    face = facing(p, p, nbh.idx)
    assert p[:, 2].sum() / np.abs(p[:, 2]).sum() > 0.25  # unweighted, the dense top would decide
    assert abs(face.sum()) / np.abs(face).sum() < 0.1 < FACING_DECISIVE
    top = p[:, 2] > -0.3  # the underside unscanned
    nbh = _neighbourhoods(p[top])
    face = facing(p[top], p[top], nbh.idx)
    assert face.sum() / np.abs(face).sum() > 0.7


def test_stage_three_joins_fragments_that_agree_and_not_clutter(rng):
    """Two pieces of a plane a gap apart (past the 6 nearest, within r) join and face alike; a shrub of
    scattered normals beside the plane stays apart: its edges relate to the plane every which way."""
    from stoneline.method.neighbors import radius_neighbors

    a = np.c_[rng.uniform(0, 1, (3000, 2)), np.zeros(3000)]
    b = a[a[:, 0] < 0.3] + [1.05, 0.0, 0.0]  # a fragment 0.05 off the plane's edge (spacing ~0.018)
    nrm = np.tile([0.0, 0.0, 1.0], (len(a) + len(b), 1))
    nrm[len(a):] *= -1.0  # the fragment's normals as given face down
    pts = np.vstack([a, b])
    nbh = radius_neighbors(pts, 0.08, 64)
    out, n_comp = orient_normals(pts, nrm, nbh.idx, direction=(1.0, 0.0, 0.0))
    assert n_comp == 1 and np.all(out[:, 2] == out[0, 2])
    shrub = rng.normal(size=(400, 3)) * 0.01 + [1.065, 0.5, 0.0]  # 0.035 off the edge: past the graph
    noisy = rng.normal(size=(400, 3))
    noisy /= np.linalg.norm(noisy, axis=1, keepdims=True)
    pts = np.vstack([a, shrub])
    nbh = radius_neighbors(pts, 0.08, 64)
    _, n_comp, comp = orient_normals(pts, np.vstack([nrm[:len(a)], noisy]), nbh.idx, return_components=True)
    assert np.all(comp[:len(a)] == comp[0])  # the plane one component, not joined through the shrub
    assert not np.isin(comp[len(a):], comp[0]).any()
