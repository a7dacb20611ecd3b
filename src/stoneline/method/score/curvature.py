"""Baseline "Curvature" (paper ref. 50): the Voronoi covariance measure.

Re-implemented from the published description of Mérigot, Ovsjanikov and
Guibas, "Voronoi-based curvature and feature estimation from point clouds",
IEEE TVCG 17(6), 2011, as CGAL exposes it (``compute_vcm`` followed by
``vcm_is_on_feature_edge``).  docs/method.md, The comparison methods.

For every point p_i the *Voronoi covariance* is the second moment about p_i
of its Voronoi cell clipped to the offset ball B(p_i, R),

    V_R(p_i) = integral over Vor(p_i) ∩ B(p_i, R) of (x - p_i)(x - p_i)^T dx,

it is *convolved* by summing it over the points within the convolution
radius r_c, V(p_i) = sum_{|p_j - p_i| <= r_c} V_R(p_j), and with ascending
eigenvalues l0 <= l1 <= l2 of V(p_i) the feature score is CGAL's sharp-edge
ratio l1 / (l0 + l1 + l2).  On a smooth surface a Voronoi cell is a needle
along the normal (one large eigenvalue, the ratio is about (h / R)^2 for a
spacing h); on a crease the cells of the crease points fill the wedge of
normal directions and the convolution sums cells of both sides (two large
eigenvalues, the ratio approaches 1/2 at a 90 degree edge; CGAL documents
"external angle alpha >= 2 / sqrt(3) sqrt(threshold)").  No normals are used.

Filled in
---------
What the publication and the paper leave open, and what is chosen here:

* Radii.  The paper gives none.  The convolution radius is the shared
  neighbourhood radius, r_c = r (the rows ``idx[i, :counts[i]]``, self
  included; the 1.5 r reach is not used), and the offset radius is
  R = ``OFFSET_FACTOR`` r = 2 r, the ratio of CGAL's fandisk example
  (offset 0.2, convolution 0.1).
* Cell ∩ ball.  CGAL intersects the cell with a polyhedral sphere of 20
  planes.  Here the moment is integrated instead: each cell is split
  into the signed orthoschemes (p_i, m_E, c_F, c_T) of the flags edge
  E ⊂ triangle F ⊂ tetrahedron T of the Delaunay triangulation (m_E the
  edge midpoint, c_F and c_T circumcentres; the sign comes from the
  orientation, so cells whose circumcentres lie outside their
  tetrahedra come out right).  A piece inside the ball has closed-form
  moments; a piece the sphere cuts is integrated in polar coordinates
  about m_E, closed form along the radius and 8-point Gauss-Legendre
  over the angle (relative error about 1e-4, at most ~1 %, against
  32 points; exact cells and a Monte-Carlo check of the clipped ones
  agree).
* Unbounded cells (points on the convex hull, and nearly all points of
  a cloud of a single surface whose cells run off to infinity on one
  side).  400 far points on a sphere around the cloud, more than 2 R
  from every point, are triangulated with it: every cell becomes
  bounded and no cell changes inside its ball.
* Delaunay.  ``scipy.spatial.Delaunay`` (Qhull) of the points perturbed
  by a seeded Gaussian jitter of ``JITTER`` r = 1e-6 r: exactly
  coplanar or cospherical samples (CAD faces, synthetic spheres) make
  Qhull slow (a 30k-point Fibonacci sphere: 220 s; jittered, under a
  second), and the VCM is stable under so small a perturbation.
* Convolution is a plain sum (CGAL sums; the ratio does not depend on
  the normalisation).  No sign: ``SIGNED`` is False, the pipeline takes
  the sign from the plain centroid projection.
* Degenerate cases: fewer than 3 points within r, a zero or non-finite
  convolved covariance, or a cloud of fewer than 5 points give NaN.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from scipy.spatial import Delaunay, QhullError

#: the score's sign says nothing about convex/concave: the pipeline takes it
#: from the plain centroid projection
SIGNED = False
#: a unit-free eigenvalue ratio in [0, 1/2]
LENGTH_UNITS = False

#: offset radius R of the Voronoi cells, in units of the shared radius r
#: (CGAL's fandisk example: offset 0.2 for convolution 0.1)
OFFSET_FACTOR = 2.0
#: deterministic perturbation of the points before the Delaunay
#: triangulation, in units of r (see ``voronoi_covariance``)
JITTER = 1e-6
_JITTER_SEED = 20110401
_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(8)
_CHUNK = 1 << 19


def score(points: np.ndarray, normals: np.ndarray, idx: np.ndarray, counts: np.ndarray,
          radius: float) -> np.ndarray:
    """Voronoi-covariance sharp-edge ratio l1 / (l0 + l1 + l2) per point.

    Follows Mérigot, Ovsjanikov and Guibas 2011 (Voronoi covariance measure,
    paper ref. 50), re-implemented from the published description and from
    CGAL's documented ``compute_vcm`` / ``vcm_is_on_feature_edge`` (the
    threshold test ``l1 / (l0 + l1 + l2) >= threshold`` becomes the score).

    See the module docstring (*Filled in*) for what the publication and the
    paper leave open and what is chosen here.

    Cost: the Delaunay triangulation dominates; on 200k points of a cube
    (2 cores) about 5 s of Qhull and 3 s of numba for the moments (8 s
    in all, about 0.6 GB).  Qhull's time and memory grow roughly linearly,
    so a cloud of millions of points takes minutes and gigabytes.  A sheet's
    border (a boundary) also scores high: its cells open into the plane.

    Parameters
    ----------
    points : (n, 3) float64 ndarray
    normals : (n, 3) float64 ndarray
        Unused (the method needs none); part of the common signature.
    idx : (n, k) int32 ndarray
        Neighbour indices sorted by distance, padded with -1.
    counts : (n,) int ndarray
        Entries of each row within ``radius``.
    radius : float
        The shared neighbourhood radius r.

    Returns
    -------
    score : (n,) float64 ndarray
        l1 / (l0 + l1 + l2) in [0, 1/2]; NaN where undefined.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    n = len(points)
    counts = np.asarray(counts).astype(np.int64)
    out = np.full(n, np.nan)
    if n == 0 or not radius > 0 or not np.any(counts >= 3):
        return out
    cov = voronoi_covariance(points, OFFSET_FACTOR * radius, jitter=JITTER * radius)
    conv = _convolve(cov, np.ascontiguousarray(idx), counts)
    ok = (counts >= 3) & np.isfinite(conv).all(axis=1)
    out[ok] = _sharp_edge_ratio(conv[ok])
    return out


def _sharp_edge_ratio(c: np.ndarray) -> np.ndarray:
    """l1 / (l0 + l1 + l2) of each symmetric 3 x 3 matrix given as (m, 6) xx, yy, zz, xy, xz, yz.

    NaN where the eigenvalues sum to zero or less.
    """
    m = np.empty((len(c), 3, 3))
    m[:, 0, 0], m[:, 1, 1], m[:, 2, 2] = c[:, 0], c[:, 1], c[:, 2]
    m[:, 0, 1] = m[:, 1, 0] = c[:, 3]
    m[:, 0, 2] = m[:, 2, 0] = c[:, 4]
    m[:, 1, 2] = m[:, 2, 1] = c[:, 5]
    lam = np.linalg.eigvalsh(m)  # ascending
    total = lam.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, lam[:, 1] / total, np.nan)


def voronoi_covariance(points: np.ndarray, offset_radius: float, *, jitter: float = 0.0) -> np.ndarray:
    """Second moment of each Voronoi cell clipped to the ball B(p_i, R).

    Parameters
    ----------
    points : (n, 3) float64 ndarray
    offset_radius : float
        R.
    jitter : float, default=0.0
        Standard deviation of a seeded Gaussian perturbation of the points
        before triangulating (the cells are those of the perturbed points,
        moments about the perturbed points).

    Returns
    -------
    cov : (n, 6) float64 ndarray
        Components xx, yy, zz, xy, xz, yz of the integral of
        (x - p_i)(x - p_i)^T over Vor(p_i) ∩ B(p_i, R); NaN rows when Qhull
        cannot triangulate the cloud, zero rows for points Qhull leaves out.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    n = len(points)
    cov = np.full((n, 6), np.nan)
    if n < 5:
        return cov
    if jitter > 0:
        points = points + np.random.default_rng(_JITTER_SEED).normal(0.0, jitter, points.shape)
    try:
        tri = Delaunay(np.concatenate([points, _enclosure(points, offset_radius)]))
    except (QhullError, ValueError):
        return cov
    pts = np.ascontiguousarray(tri.points, dtype=np.float64)
    simp = np.ascontiguousarray(tri.simplices, dtype=np.int32)
    hull_rows = np.unique(tri.convex_hull)
    hull_rows = hull_rows[hull_rows < n]
    del tri
    cc = _circumcentres(pts, simp)
    cov = np.zeros((n, 6))
    R = float(offset_radius)
    for t0 in range(0, len(simp), _CHUNK):  # bounded memory: 24 floats per tetrahedron per chunk
        t1 = min(t0 + _CHUNK, len(simp))
        _scatter(cov, simp, t0, _tet_moments(pts, simp, cc, t0, t1, R, _GAUSS_X, _GAUSS_W, _EDGES), n)
    cov[hull_rows] = np.nan  # cannot happen (see _enclosure); an unbounded cell would be wrong
    return cov


def _enclosure(points: np.ndarray, offset_radius: float, k: int = 400) -> np.ndarray:
    """Far points that make every cell of ``points`` bounded without changing it in its ball.

    ``k`` Fibonacci points on a sphere about the bounding box, radii 1.1 x
    (half-diagonal + 2.5 R) up to 1 % apart (exactly cospherical points slow
    Qhull down).  They are more than 2 R from every point, so no cell
    changes inside its ball (x in B(p, R) is nearer to p than to any q with
    |q - p| > 2 R), and their hull's inradius (> 0.98 x its radius) exceeds
    the half-diagonal, so no point of the cloud is on the hull.  (Eight box
    corners would do as well but make Qhull five times slower.)
    """
    lo, hi = points.min(axis=0), points.max(axis=0)
    i = np.arange(k) + 0.5
    phi = np.arccos(1.0 - 2.0 * i / k)
    theta = np.pi * (1.0 + 5.0**0.5) * i
    rad = 1.1 * (0.5 * float(np.linalg.norm(hi - lo)) + 2.5 * offset_radius) * (1.0 + 0.01 * np.sin(7.0 * i))
    return 0.5 * (lo + hi) + rad[:, None] * np.c_[np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)]


@nb.njit(cache=True, parallel=True)
def _circumcentres(pts, simp):  # pragma: no cover - numba
    nt = simp.shape[0]
    cc = np.empty((nt, 3))
    for t in nb.prange(nt):
        a = simp[t, 0]
        ux = pts[simp[t, 1], 0] - pts[a, 0]
        uy = pts[simp[t, 1], 1] - pts[a, 1]
        uz = pts[simp[t, 1], 2] - pts[a, 2]
        vx = pts[simp[t, 2], 0] - pts[a, 0]
        vy = pts[simp[t, 2], 1] - pts[a, 1]
        vz = pts[simp[t, 2], 2] - pts[a, 2]
        wx = pts[simp[t, 3], 0] - pts[a, 0]
        wy = pts[simp[t, 3], 1] - pts[a, 1]
        wz = pts[simp[t, 3], 2] - pts[a, 2]
        # v x w, w x u, u x v
        ax, ay, az = vy * wz - vz * wy, vz * wx - vx * wz, vx * wy - vy * wx
        bx, by, bz = wy * uz - wz * uy, wz * ux - wx * uz, wx * uy - wy * ux
        cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        det = ux * ax + uy * ay + uz * az
        if det == 0.0:
            det = 1e-300
        uu = ux * ux + uy * uy + uz * uz
        vv = vx * vx + vy * vy + vz * vz
        ww = wx * wx + wy * wy + wz * wz
        s = 0.5 / det
        cc[t, 0] = pts[a, 0] + s * (uu * ax + vv * bx + ww * cx)
        cc[t, 1] = pts[a, 1] + s * (uu * ay + vv * by + ww * cy)
        cc[t, 2] = pts[a, 2] + s * (uu * az + vv * bz + ww * cz)
    return cc


@nb.njit(cache=True)
def _accumulate(out, i, sign, d, n, eu, ev, A0, Bu, Bv, Cuu, Cvv, Cuv):  # pragma: no cover - numba
    """out[i] += sign * (d / 5) * (d^2 A0 nn + d (n B + B n) + C), B = Bu eu + Bv ev.

    C = Cuu eu eu + Cvv ev ev + Cuv (eu ev + ev eu); components xx, yy, zz,
    xy, xz, yz.  Passing -n flips only the B term: the moment of the
    piece's mirror image through the plane, about the mirrored apex.
    """
    f = sign * d / 5.0
    n0, n1, n2 = n
    u0, u1, u2 = eu
    v0, v1, v2 = ev
    b0 = d * (Bu * u0 + Bv * v0)
    b1 = d * (Bu * u1 + Bv * v1)
    b2 = d * (Bu * u2 + Bv * v2)
    dd = d * d * A0
    out[i, 0] += f * (dd * n0 * n0 + 2.0 * n0 * b0 + Cuu * u0 * u0 + Cvv * v0 * v0 + 2.0 * Cuv * u0 * v0)
    out[i, 1] += f * (dd * n1 * n1 + 2.0 * n1 * b1 + Cuu * u1 * u1 + Cvv * v1 * v1 + 2.0 * Cuv * u1 * v1)
    out[i, 2] += f * (dd * n2 * n2 + 2.0 * n2 * b2 + Cuu * u2 * u2 + Cvv * v2 * v2 + 2.0 * Cuv * u2 * v2)
    out[i, 3] += f * (dd * n0 * n1 + n0 * b1 + b0 * n1 + Cuu * u0 * u1 + Cvv * v0 * v1 + Cuv * (u0 * v1 + v0 * u1))
    out[i, 4] += f * (dd * n0 * n2 + n0 * b2 + b0 * n2 + Cuu * u0 * u2 + Cvv * v0 * v2 + Cuv * (u0 * v2 + v0 * u2))
    out[i, 5] += f * (dd * n1 * n2 + n1 * b2 + b1 * n2 + Cuu * u1 * u2 + Cvv * v1 * v2 + Cuv * (u1 * v2 + v1 * u2))


@nb.njit(cache=True)
def _scalars(d, a, b, R, gx, gw):  # pragma: no cover - numba
    """Integrals A0, Bu, Bv, Cuu, Cvv, Cuv of the orthoscheme (p, m, m + a eu, m + a eu + b ev) clipped to B(p, R).

    See ``_accumulate`` for how they make the moment; m = p + d n is the foot of p on the plane m + span(eu, ev).  By
    M = (d / 5) * integral over the triangle of y y^T min(1, R / |y|)^5 dA
    in polar coordinates (rho, phi) about m (rho <= a / cos(phi),
    phi <= atan(b / a)): closed form while the triangle is inside the ball,
    beyond that closed form in rho and Gauss-Legendre in phi, with
    J_k = integral_0^rho t^(1+k) min(1, R^5 / (d^2 + t^2)^(5/2)) dt.
    """
    d2 = d * d
    rr = R * R - d2
    rho_r = np.sqrt(rr) if rr > 0.0 else 0.0
    if a * a + b * b <= rr:  # inside the ball: no clipping
        phi1 = phi_end = 1.0
        b1 = b
    else:
        phi_end = np.arctan2(b, a)
        if a >= rho_r:
            phi1 = 0.0
            b1 = 0.0
        else:  # inside up to v = b1, where rho = a / cos(phi) reaches rho_r
            phi1 = np.arccos(a / rho_r)
            b1 = np.sqrt(rr - a * a)
    A0 = Bu = Bv = Cuu = Cvv = Cuv = 0.0
    if b1 > 0.0:  # the orthoscheme (p, m, m + a eu, m + a eu + b1 ev), exact moments
        A0 = 0.5 * a * b1
        Bu = a * a * b1 / 3.0
        Bv = a * b1 * b1 / 6.0
        Cuu = 0.25 * a ** 3 * b1
        Cvv = a * b1 ** 3 / 12.0
        Cuv = 0.125 * a * a * b1 * b1
    if phi_end > phi1:  # clipped by the sphere
        # J_k(rho) = J_k(rho_r) + R^5 (G_k(rho) - G_k(rho_r)), s = d^2 + rho^2:
        # G_0 = -s^(-3/2) / 3, G_1 = rho^3 s^(-3/2) / (3 d^2), G_2 = -s^(-1/2) + d^2 s^(-3/2) / 3;
        # G_1's difference is rewritten without the 1 / d^2 cancellation
        R5 = R ** 5
        rr0 = rho_r * rho_r
        s0 = d2 + rr0
        inv0_12 = 1.0 / np.sqrt(s0)
        inv0_32 = inv0_12 / s0
        o0 = rr0 / s0
        o0_32 = o0 * np.sqrt(o0)
        base0 = 0.5 * rr0 + R5 / 3.0 * inv0_32
        base1 = rr0 * rho_r / 3.0
        base2 = 0.25 * rr0 * rr0 + R5 * (inv0_12 - d2 / 3.0 * inv0_32)
        h = 0.5 * (phi_end - phi1)
        mid = 0.5 * (phi_end + phi1)
        for g in range(len(gx)):
            phi = mid + h * gx[g]
            w = h * gw[g]
            c = np.cos(phi)
            sn = np.sin(phi)
            rho2 = (a / c) ** 2
            s1 = d2 + rho2
            inv1_12 = 1.0 / np.sqrt(s1)
            inv1_32 = inv1_12 / s1
            o1 = rho2 / s1
            den = o1 * np.sqrt(o1) + o0_32
            j0 = base0 - R5 / 3.0 * inv1_32
            j1 = base1 + R5 * (rho2 - rr0) / s1 * (o1 * o1 + o1 * o0 + o0 * o0) / (3.0 * s0 * den)
            j2 = base2 + R5 * (d2 / 3.0 * inv1_32 - inv1_12)
            A0 += w * j0
            Bu += w * j1 * c
            Bv += w * j1 * sn
            Cuu += w * j2 * c * c
            Cvv += w * j2 * sn * sn
            Cuv += w * j2 * c * sn
    return A0, Bu, Bv, Cuu, Cvv, Cuv


#: local vertex pairs (edges) of a tetrahedron and the two others
_EDGES = np.array([[0, 1, 2, 3], [0, 2, 1, 3], [0, 3, 1, 2], [1, 2, 0, 3], [1, 3, 0, 2], [2, 3, 0, 1]], dtype=np.int64)


@nb.njit(cache=True, parallel=True)
def _tet_moments(pts, simp, cc, t0, t1, R, gx, gw, edges):  # pragma: no cover - numba
    """Clipped moments of the flag pieces of tetrahedra t0..t1, per local vertex: (t1 - t0, 4, 6).

    A flag (E, F, T) of vertex p_i, E = (i, j) ⊂ F = (i, j, k) ⊂ T, is the
    orthoscheme (p_i, m_E, c_F, c_T) with sign orient(p_i, p_j, p_k, apex)
    x sign(b); p_j's piece of the same (E, F, T) is its mirror image through
    the bisector plane with the same sign, so it is integrated once.
    """
    out = np.zeros((t1 - t0, 4, 6))
    for tt in nb.prange(t1 - t0):
        t = t0 + tt
        row = out[tt]
        for e in range(6):
            li = edges[e, 0]
            lj = edges[e, 1]
            i = simp[t, li]
            j = simp[t, lj]
            px, py, pz = pts[i, 0], pts[i, 1], pts[i, 2]
            ux, uy, uz = pts[j, 0] - px, pts[j, 1] - py, pts[j, 2] - pz
            uu = ux * ux + uy * uy + uz * uz
            el = np.sqrt(uu)
            if not el > 0.0:
                continue
            d = 0.5 * el
            n = (ux / el, uy / el, uz / el)
            nm = (-n[0], -n[1], -n[2])
            ctx = cc[t, 0] - px
            cty = cc[t, 1] - py
            ctz = cc[t, 2] - pz
            for side in range(2):
                k = simp[t, edges[e, 2 + side]]
                ap = simp[t, edges[e, 3 - side]]
                vx, vy, vz = pts[k, 0] - px, pts[k, 1] - py, pts[k, 2] - pz
                wx, wy, wz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
                ww = wx * wx + wy * wy + wz * wz
                if not ww > 0.0:
                    continue
                vv = vx * vx + vy * vy + vz * vz
                # face circumcentre c_F - p_i = (|u|^2 (v x w) + |v|^2 (w x u)) / (2 |w|^2)
                f = 0.5 / ww
                cfx = f * (uu * (vy * wz - vz * wy) + vv * (wy * uz - wz * uy))
                cfy = f * (uu * (vz * wx - vx * wz) + vv * (wz * ux - wx * uz))
                cfz = f * (uu * (vx * wy - vy * wx) + vv * (wx * uy - wy * ux))
                orient = wx * (pts[ap, 0] - px) + wy * (pts[ap, 1] - py) + wz * (pts[ap, 2] - pz)
                # e_u: from the edge midpoint m = p_i + d n towards c_F (in the bisector plane)
                gx0 = cfx - d * n[0]
                gy0 = cfy - d * n[1]
                gz0 = cfz - d * n[2]
                a = np.sqrt(gx0 * gx0 + gy0 * gy0 + gz0 * gz0)
                if not a > 0.0:
                    continue
                eu = (gx0 / a, gy0 / a, gz0 / a)
                ev = (n[1] * eu[2] - n[2] * eu[1], n[2] * eu[0] - n[0] * eu[2], n[0] * eu[1] - n[1] * eu[0])
                # c_T - c_F lies along e_v
                b = (ctx - cfx) * ev[0] + (cty - cfy) * ev[1] + (ctz - cfz) * ev[2]
                if b == 0.0 or orient == 0.0:
                    continue
                sign = 1.0 if (orient > 0.0) == (b > 0.0) else -1.0
                if b < 0.0:
                    ev = (-ev[0], -ev[1], -ev[2])
                    b = -b
                A0, Bu, Bv, Cuu, Cvv, Cuv = _scalars(d, a, b, R, gx, gw)
                _accumulate(row, li, sign, d, n, eu, ev, A0, Bu, Bv, Cuu, Cvv, Cuv)
                _accumulate(row, lj, sign, d, nm, eu, ev, A0, Bu, Bv, Cuu, Cvv, Cuv)
    return out


@nb.njit(cache=True)
def _scatter(cov, simp, t0, part, n):  # pragma: no cover - numba
    for tt in range(part.shape[0]):
        for corner in range(4):
            v = simp[t0 + tt, corner]
            if v < n:
                for c in range(6):
                    cov[v, c] += part[tt, corner, c]


@nb.njit(cache=True, parallel=True)
def _convolve(cov, idx, counts):  # pragma: no cover - numba
    """Sum of the cell moments over each row's neighbours within r (self included)."""
    n = idx.shape[0]
    out = np.zeros((n, 6))
    for i in nb.prange(n):
        for a in range(counts[i]):
            j = idx[i, a]
            for c in range(6):
                out[i, c] += cov[j, c]
    return out
