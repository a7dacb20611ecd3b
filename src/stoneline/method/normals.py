"""Normals: PCA of the neighbourhood (Eq. 2) and MST orientation.

docs/method.md step 2.  The normal of p_i is the eigenvector of the smallest eigenvalue
of the neighbourhood covariance M_i.  Orientation: a spanning tree over the
k-nearest-neighbour graph (Hoppe et al. 1992), the sign propagated from one
seed per connected component.  Two changes from Hoppe's, for thin parts
(sheets, plates, rims thinner than the neighbourhood radius, where graph
edges join the two faces): an edge's relative sign is read from n_j and the
reflection of n_i across the plane bisecting the edge (Koenig and Gumhold
2009), which is Hoppe's n_i . n_j along a face and says "opposite" straight
across a sheet; and the tree is built in two stages: the edges along a face
(weight 1 - |n_j . R(n_i)| + max |n . e| small) join patches by Kruskal,
then the patches are joined in order of the summed votes of all the edges
between them, so that many edges straight across a sheet outvote a few
along a rim whose normals are poorly defined; a patch that the ray votes
(:mod:`~stoneline.method.rays`) decide is linked to an "outside" node in the
same order, by its votes' sum; components still apart are joined by the
votes of their neighbours within r past the graph's.  A component faces
the seed direction d (or the sensor position the cloud records) where its
normals, summed over its area, clearly do (a surface seen from one side:
FACING_DECISIVE), even against the rays (an open relief under clutter: the rays up meet the
clutter, the rays down escape); otherwise, if the rays linked it to the
outside, as they say; otherwise it has the sign of the majority of its
SEED_POINTS extreme points along each of the SEED_DIRECTIONS, their normals
pointed along the direction (near the support points of a closed surface
the outward normals point along it), or toward the sensor.  A few points
alone (the plain seed) are not enough on a noisy scan: an outlier on top
joins the surface only by steep edges, whose reflected relation reads
"opposite", and the whole cloud came out inside out.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from stoneline.method import rays


@nb.njit(cache=True)
def centroid_cov(points, idx_row, m):  # pragma: no cover - numba
    """Centroid (3,) and covariance (3, 3) of ``points[idx_row[:m]]`` (Eq. 2 / Eq. 14)."""
    c = np.zeros(3)
    for a in range(m):
        j = idx_row[a]
        for d in range(3):
            c[d] += points[j, d]
    c /= m
    cov = np.zeros((3, 3))
    for a in range(m):
        j = idx_row[a]
        dx = points[j, 0] - c[0]
        dy = points[j, 1] - c[1]
        dz = points[j, 2] - c[2]
        cov[0, 0] += dx * dx
        cov[0, 1] += dx * dy
        cov[0, 2] += dx * dz
        cov[1, 1] += dy * dy
        cov[1, 2] += dy * dz
        cov[2, 2] += dz * dz
    cov[1, 0] = cov[0, 1]
    cov[2, 0] = cov[0, 2]
    cov[2, 1] = cov[1, 2]
    cov /= m
    return c, cov


@nb.njit(cache=True, error_model="numpy")
def _rotate(a, v, p, q):  # pragma: no cover - numba
    """One Jacobi rotation zeroing a[p, q] of the symmetric 3x3 ``a``; ``v`` collects the rotations."""
    apq = a[p, q]
    if apq == 0.0:
        return
    theta = (a[q, q] - a[p, p]) / (2.0 * apq)
    t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
    if theta < 0.0:
        t = -t
    c = 1.0 / np.sqrt(t * t + 1.0)
    s = t * c
    a[p, p] -= t * apq
    a[q, q] += t * apq
    a[p, q] = 0.0
    a[q, p] = 0.0
    r = 3 - p - q
    arp = a[r, p]
    arq = a[r, q]
    a[r, p] = c * arp - s * arq
    a[p, r] = a[r, p]
    a[r, q] = s * arp + c * arq
    a[q, r] = a[r, q]
    for d in range(3):
        vp = v[d, p]
        vq = v[d, q]
        v[d, p] = c * vp - s * vq
        v[d, q] = s * vp + c * vq


@nb.njit(cache=True, error_model="numpy")
def _eigh3(a, v, w):  # pragma: no cover - numba
    """Eigen-decomposition of the symmetric 3x3 ``a`` (destroyed) by cyclic Jacobi rotations.

    ``w`` gets the eigenvalues ascending, the columns of ``v`` the matching
    unit eigenvectors.  Jacobi is as accurate as LAPACK's ``syevd`` here
    (eigenvector error ~ eps |M| / gap) and needs no allocation or library call.
    """
    for d in range(3):
        for e in range(3):
            v[d, e] = 0.0
        v[d, d] = 1.0
    for sweep in range(64):
        if a[0, 1] == 0.0 and a[0, 2] == 0.0 and a[1, 2] == 0.0:
            break
        for p, q in ((0, 1), (0, 2), (1, 2)):
            g = 100.0 * abs(a[p, q])
            if sweep > 3 and abs(a[p, p]) + g == abs(a[p, p]) and abs(a[q, q]) + g == abs(a[q, q]):
                a[p, q] = 0.0  # below rounding of both diagonal entries: converged
                a[q, p] = 0.0
            else:
                _rotate(a, v, p, q)
    # ascending order of the eigenvalues (and their vectors)
    i0, i1, i2 = 0, 1, 2
    if a[i1, i1] < a[i0, i0]:
        i0, i1 = i1, i0
    if a[i2, i2] < a[i1, i1]:
        i1, i2 = i2, i1
    if a[i1, i1] < a[i0, i0]:
        i0, i1 = i1, i0
    w[0] = a[i0, i0]
    w[1] = a[i1, i1]
    w[2] = a[i2, i2]
    return i0, i1, i2


@nb.njit(cache=True, inline="always", error_model="numpy")
def _smallest_eigh(a00, a01, a02, a11, a12, a22):  # pragma: no cover - numba
    """Smallest eigenpair and the other two eigenvalues of a symmetric PSD 3x3.

    The smallest root of the characteristic polynomial det(M - l I) by
    Newton's method from 0 (monotone for a polynomial with real roots, 2-4
    steps where lambda_0 << lambda_1, as on a surface); its eigenvector the
    longest cross product of two rows of M - lambda_0 I; lambda_1, lambda_2
    from the remaining quadratic.  Agrees with LAPACK to ~1e-14 (eigenvector
    error ~ eps |M| / gap, like any backward-stable method).  ``ok`` is False
    where lambda_0 is (nearly) a repeated eigenvalue: the cross products
    vanish and the caller should use :func:`_eigh3`.
    """
    c2 = a00 + a11 + a22
    m01 = a00 * a11 - a01 * a01
    m02 = a00 * a22 - a02 * a02
    m12 = a11 * a22 - a12 * a12
    c1 = m01 + m02 + m12
    c0 = a00 * m12 - a01 * (a01 * a22 - a12 * a02) + a02 * (a01 * a12 - a11 * a02)
    lam = 0.0
    for it in range(100):
        f = ((c2 - lam) * lam - c1) * lam + c0
        df = (2.0 * c2 - 3.0 * lam) * lam - c1
        if not df < 0.0:
            break
        new = lam - f / df
        if not new > lam:  # converged (or, at the first step, a root just below 0)
            if it == 0 and new < lam:
                lam = new
            break
        lam = new
    b00 = a00 - lam
    b11 = a11 - lam
    b22 = a22 - lam
    x0 = a01 * a12 - a02 * b11  # row 0 x row 1
    y0 = a02 * a01 - b00 * a12
    z0 = b00 * b11 - a01 * a01
    x1 = a01 * b22 - a02 * a12  # row 0 x row 2
    y1 = a02 * a02 - b00 * b22
    z1 = b00 * a12 - a01 * a02
    x2 = b11 * b22 - a12 * a12  # row 1 x row 2
    y2 = a12 * a02 - a01 * b22
    z2 = a01 * a12 - b11 * a02
    n0 = x0 * x0 + y0 * y0 + z0 * z0
    n1 = x1 * x1 + y1 * y1 + z1 * z1
    n2 = x2 * x2 + y2 * y2 + z2 * z2
    if n0 >= n1 and n0 >= n2:
        x, y, z, nn = x0, y0, z0, n0
    elif n1 >= n2:
        x, y, z, nn = x1, y1, z1, n1
    else:
        x, y, z, nn = x2, y2, z2, n2
    length = np.sqrt(nn)
    s = c2 - lam  # lambda_1 + lambda_2
    p = c1 - lam * s  # lambda_1 lambda_2
    l2 = 0.5 * (s + np.sqrt(max(s * s - 4.0 * p, 0.0)))
    l1 = p / l2 if l2 > 0.0 else 0.0
    frob2 = a00 * a00 + a11 * a11 + a22 * a22 + 2.0 * (a01 * a01 + a02 * a02 + a12 * a12)
    # |cross| ~ (lambda_1 - lambda_0)(lambda_2 - lambda_0): relative to |M|^2,
    # well away from rounding unless lambda_0 is nearly repeated
    ok = length > 1e-6 * frob2 and lam <= l1 <= l2
    if not ok:
        length = 1.0
    return x / length, y / length, z / length, lam, l1, l2, ok


@nb.njit(cache=True, parallel=True, error_model="numpy")
def _pca_kernel(points, idx, counts, n_chunks, normals, centroids, evals):  # pragma: no cover - numba
    n, k = idx.shape
    for ch in nb.prange(n_chunks):
        cov = np.empty((3, 3))
        vec = np.empty((3, 3))
        w = np.empty(3)
        for i in range(ch * n // n_chunks, (ch + 1) * n // n_chunks):
            m = counts[i]
            # centroid and covariance as :func:`centroid_cov`, with the same
            # sums in the same order, without its two allocations per point
            cx = 0.0
            cy = 0.0
            cz = 0.0
            for a in range(m):
                j = idx[i, a]
                cx += points[j, 0]
                cy += points[j, 1]
                cz += points[j, 2]
            cx /= m
            cy /= m
            cz /= m
            centroids[i, 0] = cx
            centroids[i, 1] = cy
            centroids[i, 2] = cz
            for d in range(3):
                normals[i, d] = np.nan
                evals[i, d] = np.nan
            if m < 3:
                continue
            s00 = 0.0
            s01 = 0.0
            s02 = 0.0
            s11 = 0.0
            s12 = 0.0
            s22 = 0.0
            for a in range(m):
                j = idx[i, a]
                dx = points[j, 0] - cx
                dy = points[j, 1] - cy
                dz = points[j, 2] - cz
                s00 += dx * dx
                s01 += dx * dy
                s02 += dx * dz
                s11 += dy * dy
                s12 += dy * dz
                s22 += dz * dz
            cov[0, 0] = s00 / m
            cov[0, 1] = s01 / m
            cov[0, 2] = s02 / m
            cov[1, 1] = s11 / m
            cov[1, 2] = s12 / m
            cov[2, 2] = s22 / m
            cov[1, 0] = cov[0, 1]
            cov[2, 0] = cov[0, 2]
            cov[2, 1] = cov[1, 2]
            if not (np.isfinite(s00) and np.isfinite(s11) and np.isfinite(s22)
                    and np.isfinite(s01) and np.isfinite(s02) and np.isfinite(s12)):
                continue
            x, y, z, l0, l1, l2, ok = _smallest_eigh(cov[0, 0], cov[0, 1], cov[0, 2], cov[1, 1], cov[1, 2], cov[2, 2])
            if ok:
                evals[i, 0] = l0
                evals[i, 1] = l1
                evals[i, 2] = l2
                normals[i, 0] = x
                normals[i, 1] = y
                normals[i, 2] = z
                continue
            i0, _, _ = _eigh3(cov, vec, w)  # a nearly repeated smallest eigenvalue
            evals[i, 0] = w[0]
            evals[i, 1] = w[1]
            evals[i, 2] = w[2]
            x = vec[0, i0]
            y = vec[1, i0]
            z = vec[2, i0]
            nrm = np.sqrt(x * x + y * y + z * z)
            normals[i, 0] = x / nrm
            normals[i, 1] = y / nrm
            normals[i, 2] = z / nrm


def pca_normals(points: np.ndarray, idx: np.ndarray, counts: np.ndarray):
    """Unoriented PCA normals, neighbourhood centroids and eigenvalues (Eq. 2).

    Parameters
    ----------
    points : (n, 3) float64 ndarray
    idx : (n, k) int32 ndarray
        Neighbour indices, padded with -1 past ``counts``.
    counts : (n,) int ndarray

    Returns
    -------
    normals : (n, 3) float64 ndarray
        Unit normals; NaN where the neighbourhood has fewer than 3 points.
    centroids : (n, 3) float64 ndarray
        Plain neighbourhood centroids c_i.
    eigenvalues : (n, 3) float64 ndarray
        Ascending eigenvalues lambda_0 <= lambda_1 <= lambda_2 of M_i.
    """
    n = idx.shape[0]
    # allocated by numpy (huge pages), filled in parallel
    normals, centroids, evals = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    _pca_kernel(points, idx, counts.astype(np.int64), min(n, 64 * nb.get_num_threads()), normals, centroids, evals)
    return normals, centroids, evals


#: Edge weights are quantised to this many steps (16 bits).
_W_STEPS = 65535
_NO_EDGE = _W_STEPS + 1
#: Edges up to this weight join patches directly (stage 1); the others vote between patches.
_PATCH_WEIGHT = 0.25
#: A component's sign is the majority of its this many highest points (along the seed direction) facing
#: the seed direction or viewpoint: one outlier on top (its few edges all steep) cannot flip a whole cloud.
SEED_POINTS = 32
#: ... along each of these 26 directions (the cube's faces, edges and corners): the extreme points of a
#: closed surface face out along any of them, and where the top is a small feature (a boss, a rib) whose
#: normals noise turns, the sides and the base still vote (chosen on the generated tune split: 0.965 of the
#: normals outward with the highest points along the seed direction alone, 0.973 with these).
SEED_DIRECTIONS = np.array([(x, y, z) for z in (1, -1, 0) for y in (0, 1, -1) for x in (0, 1, -1)
                            if (x, y, z) != (0, 0, 0)], dtype=np.float64)
SEED_DIRECTIONS /= np.sqrt((SEED_DIRECTIONS ** 2).sum(axis=1))[:, None]
#: Weight per unit of max |n . e|: an edge leaving the tangent plane (across a sheet, over an edge) costs more.
_OFF_PLANE = 1.0
#: An edge's offsets along the normals count beyond this many sigmas of the cloud's noise.
NOISE_SHRINK = 2.0
#: A patch's decisive side votes (one point in 1 / rays.VOTER_RATE votes) link it to the outside with this
#: weight per vote, against the summed relations (each in [-1, 1]) of the edges between two patches
#: (chosen on the generated tune split: 1, 4, 16 gave 0.953, 0.951, 0.951 of the normals outward).
SIDE_WEIGHT = 1.0
#: Stage 3 joins two components only where their edges' relations (each in [-1, 1]) sum to at least this
#: share of their number: a shrub touching the object relates to it every which way, and joined it carried
#: its seed votes into the object's (a part of the check split came out inside out: 0.996 -> 0.004 outward).
#: The tune sample does not tell 0.3, 0.5 and 0.8 apart (0.9728 outward each).
JOIN_AGREEMENT = 0.5
#: A component's facing, the sum over its points of area x n . t (t the seed direction, or toward the
#: viewpoint), decides its sign when it is at least this share of the sum of area x |n . t|.  A closed
#: surface's normals sum to zero over its area, so it falls to its highest points; a surface seen from one
#: side (a relief, a scan with the underside missing) faces the side it was seen from: a sphere without its
#: cap below -17 deg gives 0.83, a plane 1.  The highest points alone fail where the top is a feature
#: narrower than the neighbourhood (a raised band of relief, whose normals noise turns either way).
FACING_DECISIVE = 0.3


@nb.njit(cache=True, inline="always", error_model="numpy")
def _edge_relation(points, normals, i, j, cut):  # pragma: no cover - numba
    """n_j . R(n_i), R the reflection across the plane bisecting p_i p_j, and max |n . e| at either end.

    For two points of a circle (an osculating circle, a rolled rim, the two
    faces of a sheet) with outward normals, R maps n_i onto n_j (Koenig and
    Gumhold 2009): the sign of the product says whether the two signs agree.
    Along the surface (n . e ~ 0) it is Hoppe's n_i . n_j; across a sheet
    (e ~ +-n) it is -n_i . n_j, the two faces facing away from each other.
    The edge's components along the normals are shrunk by ``cut``
    (NOISE_SHRINK x the cloud's noise, a length), and its length with
    them: on a noisy surface neighbours sit as far apart along the normal
    as across it, and the reflection of the raw edge would read half of
    them as facing away; straight across a sheet thicker than the cut the
    shrunk edge still points along the normals.
    """
    ex = points[j, 0] - points[i, 0]
    ey = points[j, 1] - points[i, 1]
    ez = points[j, 2] - points[i, 2]
    dot = normals[i, 0] * normals[j, 0] + normals[i, 1] * normals[j, 1] + normals[i, 2] * normals[j, 2]
    ll = ex * ex + ey * ey + ez * ez
    if not ll > 0.0:
        return dot, 0.0
    ai = normals[i, 0] * ex + normals[i, 1] * ey + normals[i, 2] * ez
    aj = normals[j, 0] * ex + normals[j, 1] * ey + normals[j, 2] * ez
    si = np.sign(ai) * max(abs(ai) - cut, 0.0)
    sj = np.sign(aj) * max(abs(aj) - cut, 0.0)
    # the shrunk edge's length: its part along the normals shrunk as they are
    big = max(abs(ai), abs(aj))
    small = max(abs(si), abs(sj))
    length = np.sqrt(max(ll - big * big + small * small, 1e-300 * ll))
    ci = si / length
    cj = sj / length
    return dot - 2.0 * ci * cj, max(abs(ci), abs(cj))


@nb.njit(cache=True, parallel=True, error_model="numpy")
def _graph_weights(points, normals, ok, idx, k, lam, noise, w):  # pragma: no cover - numba
    """Quantised weight of every edge i -> idx[i, a], 1 <= a < k, of the Riemannian graph.

    Weight 1 - |n_j . R(n_i)| + lam max |n . e| (clipped to 1): low for
    neighbours along one smooth face, high across a sheet or a sharp edge.
    Edge e = i (k - 1) + a - 1; ``_NO_EDGE`` where there is none: a padding
    or undefined neighbour, the point itself, or i -> j with j < i when
    j -> i is an edge too (that copy, with the same weight, comes first in
    the stable order, so it would always be rejected).
    """
    n = idx.shape[0]
    kg = k - 1
    for i in nb.prange(n):
        base = i * kg
        for a in range(1, k):
            e = base + a - 1
            j = idx[i, a]
            if j < 0 or j == i or not ok[i] or not ok[j]:
                w[e] = _NO_EDGE
                continue
            if j < i:
                mirror = False
                for b in range(1, k):
                    if idx[j, b] == i:
                        mirror = True
                        break
                if mirror:
                    w[e] = _NO_EDGE
                    continue
            rel, c = _edge_relation(points, normals, i, j, noise)
            x = min(1.0, 1.0 - abs(rel) + lam * c)
            w[e] = np.uint32(np.rint(x * float(_W_STEPS)))


@nb.njit(cache=True, error_model="numpy")
def _sorted_edges(w, idx, k, w_patch):  # pragma: no cover - numba
    """The edges (u, v) in increasing weight, stable (a counting sort); the missing ones left out.

    Laid out in order, so that Kruskal reads them sequentially; also the
    number of edges of weight <= ``w_patch``, which come first.
    """
    kg = k - 1
    hist = np.zeros(_NO_EDGE + 2, dtype=np.int64)
    for e in range(len(w)):
        hist[w[e] + 1] += 1
    for b in range(1, _NO_EDGE + 1):
        hist[b] += hist[b - 1]
    m = hist[_NO_EDGE]
    m_patch = hist[w_patch + 1]
    eu = np.empty(m, dtype=np.int32)
    ev = np.empty(m, dtype=np.int32)
    for e in range(len(w)):
        b = w[e]
        if b < _NO_EDGE:
            u = e // kg
            pos = hist[b]
            eu[pos] = u
            ev[pos] = idx[u, e - u * kg + 1]
            hist[b] = pos + 1
    return eu, ev, m_patch


@nb.njit(cache=True, error_model="numpy")
def _find_parity(parent, parity, x):  # pragma: no cover - numba
    """Root of ``x`` and the parity of x's sign relative to it (path halving)."""
    p = 0
    while parent[x] != x:
        up = parent[x]
        parity[x] ^= parity[up]
        parent[x] = parent[up]
        p ^= parity[x]
        x = parent[x]
    return x, p


@nb.njit(cache=True, error_model="numpy")
def _find(parent, x):  # pragma: no cover - numba
    """Root of ``x`` in a plain union-find (path halving)."""
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


@nb.njit(cache=True, error_model="numpy")
def _union(parent, parity, size, ru, rv, rel):  # pragma: no cover - numba
    """Link the roots ``ru`` and ``rv`` with relative parity ``rel``."""
    if size[ru] < size[rv]:
        ru, rv = rv, ru
    parent[rv] = ru
    parity[rv] = rel
    size[ru] += size[rv]


@nb.njit(cache=True, inline="always", error_model="numpy")
def _roots_relation(points, normals, parent, parity, u, v, noise):  # pragma: no cover - numba
    """The roots of u and v, whether their parities differ, and the edge's relation n_v . R(n_u)."""
    ru, pu = _find_parity(parent, parity, u)
    rv, pv = _find_parity(parent, parity, v)
    rel = 0.0
    if ru != rv:
        rel, _ = _edge_relation(points, normals, u, v, noise)
    return ru, rv, pu ^ pv, rel


@nb.njit(cache=True)
def facing_decisive(total, absolute):  # pragma: no cover - numba (also called from Python)
    """+1 or -1 where a component's summed :func:`facing` (``total``, of ``absolute`` in magnitude) decides
    its side, else 0."""
    if absolute > 0.0 and abs(total) >= FACING_DECISIVE * absolute:
        return 1 if total > 0 else -1
    return 0


@nb.njit(cache=True, parallel=True)
def _facing_kernel(points, normals, idx, k, d, viewpoint, use_viewpoint, out):  # pragma: no cover - numba
    for i in nb.prange(len(points)):
        a2 = 1.0  # a point without neighbours is a component of its own: any area decides it alike
        for c in range(1, k):
            j = idx[i, c]
            if j < 0:
                break
            q = 0.0
            for ax in range(3):
                q += (points[j, ax] - points[i, ax]) ** 2
            a2 = q if c == 1 else max(a2, q)
        tx, ty, tz = d[0], d[1], d[2]
        if use_viewpoint:
            tx, ty, tz = viewpoint[0] - points[i, 0], viewpoint[1] - points[i, 1], viewpoint[2] - points[i, 2]
            length = max(np.sqrt(tx * tx + ty * ty + tz * tz), 1e-300)
            tx, ty, tz = tx / length, ty / length, tz / length
        f = a2 * (normals[i, 0] * tx + normals[i, 1] * ty + normals[i, 2] * tz)
        out[i] = f if np.isfinite(f) else 0.0


def facing(points: np.ndarray, normals: np.ndarray, idx: np.ndarray, *, graph_neighbors: int = 6,
           direction=(0.0, 0.0, 1.0), viewpoint: np.ndarray | None = None) -> np.ndarray:
    """Per point, its area times its normal along the seed direction (or toward ``viewpoint``); 0 where undefined.

    The area is the squared distance to its farthest graph neighbour (the
    first ``graph_neighbors`` columns of ``idx``; 1 where it has none): on a
    part scanned 4x denser a point stands for a quarter of the surface.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    out = np.zeros(len(points))
    if not len(points):
        return out
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    use_vp = viewpoint is not None
    vp = np.asarray(viewpoint, dtype=np.float64).reshape(3) if use_vp else np.zeros(3)
    _facing_kernel(points, np.ascontiguousarray(normals, dtype=np.float64), idx,
                   min(graph_neighbors + 1, idx.shape[1]), d, vp, use_vp, out)
    return out


@nb.njit(cache=True)
def extreme_rows(points, comp, n_comp, k):  # pragma: no cover - numba
    """Per component and SEED_DIRECTIONS direction, its ``k`` extreme points: those highest along it.

    ``comp``: per point its component, -1 for none.  Returns ``start``
    (n_comp + 1: component c's slots are start[c] .. start[c + 1], as many
    as its points up to ``k``) and ``rows`` (directions x slots: the points,
    highest first; equal heights, the lower row first).
    """
    n = len(points)
    size = np.zeros(n_comp, dtype=np.int64)
    for i in range(n):
        if comp[i] >= 0:
            size[comp[i]] += 1
    start = np.zeros(n_comp + 1, dtype=np.int64)
    for c in range(n_comp):
        start[c + 1] = start[c] + min(size[c], k)
    rows = np.full((len(SEED_DIRECTIONS), start[n_comp]), -1, dtype=np.int64)
    height = np.empty(start[n_comp])
    fill = np.zeros(n_comp, dtype=np.int64)
    for dd in range(len(SEED_DIRECTIONS)):
        u = SEED_DIRECTIONS[dd]
        fill[:] = 0
        for i in range(n):
            c = comp[i]
            if c < 0:
                continue
            h = points[i, 0] * u[0] + points[i, 1] * u[1] + points[i, 2] * u[2]
            lo, m = start[c], fill[c]
            cap = start[c + 1] - lo
            if m == cap:
                if not h > height[lo + m - 1]:
                    continue  # not above the lowest kept (equal: the lower row stays)
                m -= 1
            j = lo + m  # insert after every kept point at least as high
            while j > lo and height[j - 1] < h:
                height[j] = height[j - 1]
                rows[dd, j] = rows[dd, j - 1]
                j -= 1
            height[j] = h
            rows[dd, j] = i
            fill[c] = m + 1
    return start, rows


@nb.njit(cache=True)
def seed_sign(votes):  # pragma: no cover - numba (also called from Python)
    """+1 or -1: the sign of a component's summed extreme-point ``votes`` (one per direction); a tie (an
    open patch, whose opposite directions cancel) is broken by the first direction that votes, else +1."""
    total = votes.sum()
    if total != 0.0:
        return 1.0 if total > 0 else -1.0
    for v in votes:
        if v != 0.0:
            return 1.0 if v > 0 else -1.0
    return 1.0


@nb.njit(cache=True)
def _extreme_vote(points, normals, sign, comp, n_comp, viewpoint, use_viewpoint):  # pragma: no cover - numba
    """Per component and direction, the votes of its extreme points (:func:`extreme_rows`): +1 for each
    whose normal (times ``sign``) faces the direction it is extreme along (or the viewpoint), -1 for each
    facing away, 0 for one square to it."""
    start, rows = extreme_rows(points, comp, n_comp, SEED_POINTS)
    vote = np.zeros((n_comp, rows.shape[0]))
    for dd in range(rows.shape[0]):
        u = SEED_DIRECTIONS[dd]
        for c in range(n_comp):
            for s in range(start[c], start[c + 1]):
                i = rows[dd, s]
                if use_viewpoint:
                    f = (normals[i, 0] * (viewpoint[0] - points[i, 0]) + normals[i, 1] * (viewpoint[1] - points[i, 1])
                         + normals[i, 2] * (viewpoint[2] - points[i, 2]))
                else:
                    f = normals[i, 0] * u[0] + normals[i, 1] * u[1] + normals[i, 2] * u[2]
                if f != 0.0:
                    vote[c, dd] += sign[i] if f > 0 else -sign[i]
    return vote


@nb.njit(cache=True, error_model="numpy")
def _sum_by_key(key, vote):  # pragma: no cover - numba
    """The distinct keys in increasing order, the sum of each one's votes and their number."""
    q = len(key)
    order = np.argsort(key, kind="mergesort")
    pk = np.empty(q, dtype=np.int64)
    pv = np.empty(q)
    pn = np.zeros(q, dtype=np.int64)
    npair = 0
    for a in range(q):
        t = order[a]
        if npair > 0 and pk[npair - 1] == key[t]:
            pv[npair - 1] += vote[t]
            pn[npair - 1] += 1
        else:
            pk[npair] = key[t]
            pv[npair] = vote[t]
            pn[npair] = 1
            npair += 1
    return pk[:npair], pv[:npair], pn[:npair]


@nb.njit(cache=True, error_model="numpy")
def _beyond_edges(points, normals, ok, idx, kg, noise, root, par, key, vote):  # pragma: no cover - numba
    """The edges past the graph's columns between two components: how many; with room in ``key``, also
    their component pairs and votes on the components' relative sign."""
    n = len(points)
    q = 0
    for i in range(n):
        if not ok[i]:
            continue
        for a in range(kg, idx.shape[1]):
            j = idx[i, a]
            if j < 0:
                break
            if ok[j] and root[j] != root[i]:
                if len(key):
                    rel, _ = _edge_relation(points, normals, i, j, noise)
                    u, v = root[i], root[j]
                    key[q] = min(u, v) * (n + 1) + max(u, v)
                    vote[q] = -rel if par[i] ^ par[j] else rel
                q += 1
    return q


@nb.njit(cache=True, error_model="numpy")
def _join_beyond_graph(points, normals, ok, idx, kg, noise, parent, parity, size, conn, use_conn):  # pragma: no cover
    """Stage 3: join the components the graph left apart by the votes of the neighbours beyond it.

    A fragment the graph's few nearest neighbours leave apart (the underside
    of an arm, a fold's far lip, a torch on a thin stem) took its sign from
    its own facing or extreme points, which read a patch of the object as a
    surface of its own.  The neighbours within r past the graph's columns
    (``idx`` columns ``kg`` on) between two components vote on their
    relative sign as stage 2's edges do, summed per pair of components, and
    join them in decreasing |vote| where the sum is at least JOIN_AGREEMENT
    of their number.  Parts farther apart than r stay apart.
    (Sculpture scans, 0.5 / 1 spacing of noise, outward: igea 0.995 / 0.996
    -> 0.997 / 0.999, bunny 0.994 / 0.997 -> 0.997 / 0.999, Lucy 0.978 /
    0.973 -> 0.980 / 0.975; the generated tune sample 0.9728 -> 0.9731.)
    """
    n = len(points)
    root = np.empty(n, dtype=np.int64)
    par = np.empty(n, dtype=np.uint8)
    first = -1
    several = False
    for i in range(n):
        r, p = _find_parity(parent, parity, i)
        root[i] = r
        par[i] = p
        if ok[i]:
            if first < 0:
                first = r
            elif r != first:
                several = True
    if not several:
        return
    m = _beyond_edges(points, normals, ok, idx, kg, noise, root, par, np.empty(0, np.int64), np.empty(0))
    if m == 0:
        return
    key = np.empty(m, dtype=np.int64)
    vote = np.empty(m)
    _beyond_edges(points, normals, ok, idx, kg, noise, root, par, key, vote)
    pk, pv, pn = _sum_by_key(key, vote)
    npair = len(pk)
    order = np.argsort(-np.abs(pv), kind="mergesort")
    for a in range(npair):
        t = order[a]
        if abs(pv[t]) < JOIN_AGREEMENT * pn[t]:
            continue  # the edges disagree (a shrub against the object): no sign to carry over
        u = np.int32(pk[t] // (n + 1))
        v = np.int32(pk[t] % (n + 1))
        ru, pu = _find_parity(parent, parity, u)
        rv, pv_ = _find_parity(parent, parity, v)
        if ru == rv:
            continue
        _union(parent, parity, size, ru, rv, pu ^ pv_ ^ (1 if pv[t] < 0 else 0))
        if use_conn:
            cu, cv = _find(conn, u), _find(conn, v)
            if cu != cv:
                conn[cv] = cu


@nb.njit(cache=True, error_model="numpy")
def _orient_kernel(points, normals, ok, eu, ev, m_patch, viewpoint, use_viewpoint, noise,
                   side, side_weight, face, idx, kg):  # pragma: no cover
    """Patches by Kruskal on the reliable edges, then the patches' relative signs and sides by votes.

    A union-find whose links also record the relative sign (parity 1 =
    opposite): each point's sign relative to its component's root is the
    product along the tree path.  Stage 1 joins the edges of weight up to
    the patch weight in increasing order (a minimum spanning forest: the
    faces of the surface).  Stage 2: every other edge between two patches
    votes n_v . R(n_u) on their relative sign, and every patch whose points'
    ``side`` votes (+1: the normal as given faces out, -1: in, 0: none) are
    decisive (:func:`stoneline.method.rays.decisive`: enough, their sum a share of
    their number) votes ``side_weight`` x their sum on its link to an
    "outside" node (index n).  The links are made in decreasing |vote| (a
    maximum spanning tree on agreement), so that many edges straight across
    a sheet outvote a few along a rim whose normals are poorly defined, and
    a patch that the rays clearly see from outside is not turned over by a
    weak seam to a patch that noise turned.  Stage 3
    (:func:`_join_beyond_graph`) joins the components still apart by the
    neighbours past the graph's columns.  A component takes the sign
    its points' ``face`` (:func:`facing`) gives where that is decisive
    (:func:`facing_decisive`), else the outside's if it is linked to it,
    else its extreme points' (:func:`seed_sign`).
    Returns the sign per point, the number of components with a defined
    normal and each point's root.
    """
    n = len(points)
    out = n  # the outside node
    parent = np.arange(n + 1).astype(np.int32)
    parity = np.zeros(n + 1, dtype=np.uint8)
    size = np.ones(n + 1, dtype=np.int32)
    n_ok = 0
    for i in range(n):
        if ok[i]:
            n_ok += 1
    joined = 0
    for t in range(m_patch):
        if joined >= n_ok - 1:
            break  # one tree spans every defined point
        ru, rv, flip, rel = _roots_relation(points, normals, parent, parity, eu[t], ev[t], noise)
        if ru == rv:
            continue
        _union(parent, parity, size, ru, rv, flip ^ (1 if rel < 0 else 0))
        joined += 1
    # the patches' side votes, on their roots' signs
    total = np.zeros(n)
    count = np.zeros(n, dtype=np.int64)
    n_side = 0
    for i in range(n):
        if ok[i] and side[i] != 0:
            r, p = _find_parity(parent, parity, i)
            total[r] += -side[i] if p else side[i]
            count[r] += 1
    for r in range(n):
        if rays.decisive(total[r], count[r]) != 0:
            n_side += 1
    conn = np.empty(0, dtype=np.int32)  # the connectivity alone, where the outside node joins roots
    if n_side > 0:
        conn = np.empty(n + 1, dtype=np.int32)
    if n_side > 0 or (joined < n_ok - 1 and m_patch < len(eu)):
        # stage 2: votes of the remaining edges between patches, summed per patch pair, and the sides
        m2 = len(eu) - m_patch
        key = np.empty(m2 + n_side, dtype=np.int64)
        vote = np.empty(m2 + n_side)
        q = 0
        for t in range(m_patch, len(eu)):
            ru, rv, flip, rel = _roots_relation(points, normals, parent, parity, eu[t], ev[t], noise)
            if ru == rv:
                continue
            if flip:
                rel = -rel  # the vote on the roots' relative sign
            if ru > rv:
                ru, rv = rv, ru
            key[q] = np.int64(ru) * (n + 1) + rv
            vote[q] = rel
            q += 1
        for r in range(n):
            if rays.decisive(total[r], count[r]) != 0:
                key[q] = np.int64(r) * (n + 1) + out
                vote[q] = side_weight * total[r]
                q += 1
        pk, pv_, _ = _sum_by_key(key[:q], vote[:q])
        npair = len(pk)
        order = np.argsort(-np.abs(pv_), kind="mergesort")
        if n_side > 0:
            # the components are what the edges join, not the outside: separate parts stay separate
            conn[:] = parent
            for a in range(npair):
                u = np.int32(pk[a] // (n + 1))
                v = np.int32(pk[a] % (n + 1))
                if v != out:
                    cu, cv = _find(conn, u), _find(conn, v)
                    if cu != cv:
                        conn[cv] = cu
        for a in range(npair):
            if joined >= n_ok:
                break
            t = order[a]
            ru, pu = _find_parity(parent, parity, np.int32(pk[t] // (n + 1)))
            rv, pv = _find_parity(parent, parity, np.int32(pk[t] % (n + 1)))
            if ru == rv:
                continue
            _union(parent, parity, size, ru, rv, pu ^ pv ^ (1 if pv_[t] < 0 else 0))
            joined += 1
    if idx.shape[1] > kg:
        _join_beyond_graph(points, normals, ok, idx, kg, noise, parent, parity, size, conn, n_side > 0)
    out_root, out_par = _find_parity(parent, parity, out)
    # per point: root and parity; per component: its summed facing and the vote of its extreme points
    root = np.empty(n, dtype=np.int64)
    par = np.empty(n, dtype=np.uint8)
    for i in range(n):
        r, p = _find_parity(parent, parity, i)
        root[i] = r
        par[i] = p
    cid = np.full(n + 1, -1, dtype=np.int64)  # root -> compact component
    n_comp = 0
    for i in range(n):
        if ok[i] and cid[root[i]] < 0:
            cid[root[i]] = n_comp
            n_comp += 1
    pc = np.full(n, -1, dtype=np.int64)
    psign = np.zeros(n)  # each point's sign relative to its root's
    for i in range(n):
        if ok[i]:
            pc[i] = cid[root[i]]
            psign[i] = -1.0 if par[i] else 1.0
    f_total = np.zeros(n_comp)  # the summed facing, as the root's sign would face
    f_abs = np.zeros(n_comp)
    for i in range(n):
        if ok[i]:
            f_total[pc[i]] += psign[i] * face[i]
            f_abs[pc[i]] += abs(face[i])
    vote = _extreme_vote(points, normals, psign, pc, n_comp, viewpoint, use_viewpoint)
    sign = np.ones(n)
    comp = root
    if n_side > 0:
        comp = np.empty(n, dtype=np.int64)
        n_comp = 0
        counted = np.zeros(n + 1, dtype=np.bool_)
        for i in range(n):
            c = _find(conn, i)
            comp[i] = c
            if ok[i] and not counted[c]:
                counted[c] = True
                n_comp += 1
    for i in range(n):
        if not ok[i]:
            continue
        r = root[i]
        c = pc[i]
        fs = facing_decisive(f_total[c], f_abs[c])
        if fs != 0:
            sg = float(fs)
        elif r == out_root:
            sg = 1.0 if out_par == 0 else -1.0  # the outside node's sign is +1
        else:
            sg = seed_sign(vote[c])
        if par[i]:
            sg = -sg
        sign[i] = sg
    return sign, n_comp, comp


def orient_normals(
    points: np.ndarray,
    normals: np.ndarray,
    idx: np.ndarray,
    *,
    graph_neighbors: int = 6,
    direction=(0.0, 0.0, 1.0),
    viewpoint: np.ndarray | None = None,
    return_components: bool = False,
    noise: float = 0.0,
    side: np.ndarray | None = None,
):
    """Consistently orient ``normals`` by a minimum spanning tree.

    Parameters
    ----------
    points : (n, 3) float ndarray
    normals : (n, 3) float ndarray
        Unoriented unit normals (NaN rows are left NaN).
    idx : (n, k) int ndarray
        Neighbour indices sorted by distance, column 0 the point, -1 padding;
        the first ``graph_neighbors`` columns form the Riemannian graph.
    graph_neighbors : int, default=6
        The columns past these join only components the graph left apart.
    direction : (3,) float, default=(0, 0, 1)
        A component faces it where its :func:`facing` is decisive; otherwise
        its SEED_POINTS extreme points along it vote: their normals along it.
    viewpoint : (3,) float ndarray, optional
        If given, those points' normals face it instead.
    return_components : bool, default=False
        Also return each point's component.
    noise : float, default=0.0
        The cloud's noise sigma (a length): edges' offsets along the normals
        count beyond NOISE_SHRINK of it (:func:`_edge_relation`).
    side : (n,) int8 ndarray, optional
        Per point +1 where its normal as given faces out, -1 where it faces
        in, 0 where it is not known (:func:`stoneline.method.rays.ray_votes`):
        a patch whose votes are decisive is linked to the outside with
        SIDE_WEIGHT x their sum, in the same order as the patches' links.

    Returns
    -------
    normals : (n, 3) float64 ndarray
        Oriented normals.
    n_components : int
        Number of connected components of the graph.
    components : (n,) int32 ndarray
        Only with ``return_components``: 0 .. n_components - 1 per point,
        -1 where the normal is undefined.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    normals = np.asarray(normals, dtype=np.float64)
    n = len(points)
    ok = np.isfinite(normals).all(axis=1)
    k = min(graph_neighbors + 1, idx.shape[1])
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    if n == 0:
        return (normals.copy(), 0, np.zeros(0, np.int32)) if return_components else (normals.copy(), 0)
    if k >= 2:
        # Hoppe's weight 1 - |n_i.n_j| quantised to 16 bits: a counting sort
        # orders the edges, Kruskal's union-find then runs in numba
        w = np.empty(n * (k - 1), dtype=np.uint32)
        _graph_weights(points, normals, ok, idx, k, _OFF_PLANE, NOISE_SHRINK * float(noise), w)
        eu, ev, m_patch = _sorted_edges(w, idx, k, int(round(_PATCH_WEIGHT * _W_STEPS)))
        del w
    else:
        eu = ev = np.zeros(0, dtype=np.int32)
        m_patch = 0
    use_vp = viewpoint is not None
    vp = np.asarray(viewpoint, dtype=np.float64).reshape(3) if use_vp else np.zeros(3)
    side = np.zeros(n, np.int8) if side is None else np.asarray(side, np.int8)
    face = facing(points, normals, idx, graph_neighbors=graph_neighbors, direction=d, viewpoint=viewpoint)
    sign, n_comp, root = _orient_kernel(points, normals, ok, eu, ev, m_patch, vp, use_vp,
                                        NOISE_SHRINK * float(noise), side, float(SIDE_WEIGHT), face, idx, k)
    if not return_components:
        return normals * sign[:, None], int(n_comp)
    comp = np.full(n, -1, dtype=np.int32)
    if ok.any():
        comp[ok] = np.unique(root[ok], return_inverse=True)[1].reshape(-1)
    return normals * sign[:, None], int(n_comp), comp
