"""StD baseline: the structure-to-detail feature perception of Liu et al. (2023).

Re-implemented from the published description of Z. Liu, X. Xin, Z. Xu,
W. Zhou, C. Wang, R. Chen and Y. He, "Robust and accurate feature detection on
point clouds", *Computer-Aided Design* 164 (2023) 103592 — the paper's Table 1
method "StD" (cited there as ref. 72; its introduction describes the
"structure-to-detail" algorithm under ref. 71).  No code of the publication was available; this
module follows what is known of it (its abstract and docs/method.md, The comparison methods) and fills in
the rest as stated below (*Filled in*).

The idea: a point's neighbourhood centroid falls off its tangent plane where
the surface bends; that offset D_i, amplified by a factor k_i that grows
exponentially with how much the neighbourhood's normals and heights vary, is
the score delta_i = k_i D_i.  Points whose score is neither clearly high nor
clearly low are re-examined on a sub-neighbourhood (the neighbourhood cut in
two by a plane through p_i and its centroid, the side that scores highest
kept), round after round, from the coarse structure down to the detail.

Filled in
---------
What the publication's description, as available here, gives: its
abstract (a "bilateral weighted centroid projection-based metric" and a
"structure-to-detail feature perception" locating features of varying
sizes; boundaries by tensor analysis) and docs/method.md, The comparison methods (delta = k D, k an
increasing exponential of the neighbourhood's normal deviation and
distance spread; per round the top beta become features, the bottom
gamma non-features, the rest have their neighbourhood split by planes
through p_i, p_j and the centroid, the sub-neighbourhood with the
largest delta kept; about 3 rounds).  Left open, and chosen here:

* **Centroid.** The plain centroid of the (sub-)neighbourhood, p_i
  included.  The "bilateral weighting" is taken to be the factor k (one
  normal term, one distance term), not a weighting inside the centroid.
* **Normal deviation.** Mean angle between n_i and the members' normals,
  sign-agnostic (arccos |n_i . n_j|: a flipped neighbour normal is no
  crease); members without a normal are left out of it.
* **Distance spread.** Standard deviation of the members' heights above
  p_i's tangent plane (D is their mean).
* **The exponential and its scale.** Unit-free: each term is measured
  against its mean over the cloud, as ND / (ND + mean ND) (0 on an exact
  plane, 1/2 at the cloud's mean, -> 1 far above it), and the sum less 1
  is multiplied by tau = 3 (``SCALE``), so k ranges over
  [e^-3, e^3] ~ [0.05, 20].  A ratio ND / mean ND in the exponent (the
  form of the main method's Eq. 11 weights) was measured and dropped:
  on clouds with few sharp creases the cloud mean is tiny, k reached
  e^20 (|delta| ~ 1e7 r on the test cube, no longer a length) and the
  shared mean + 1.5 std threshold kept 2-10 % of the edge points.  tau
  was chosen on the test cube (16 neighbours, Gaussian noise sigma as a
  fraction of r; AUC edge points within 0.5 r vs faces beyond 2 r, and
  recall of the edge points under the shared automatic threshold):
  sigma = 0.1 r: AUC 0.90 / 0.94 / 0.96 / 0.98 / 0.99 for
  tau = 1 / 2 / 3 / 4 / 6, recall 0.64 / 0.68 / 0.70 / 0.69 / 0.65;
  noise-free recall 0.86 / 0.85 / 0.84 / 0.83 / 0.81.  tau = 3 keeps
  the recall and most of the ranking.
* **beta, gamma.** beta = 0.1 (``BETA``) and gamma = 0.5 (``GAMMA``) of
  the points still undecided in that round, ranked by |delta| (ties by
  point index).  Over 3 rounds 10 %, 4 %, 1.6 % of the points are fixed
  as features and 50 %, 20 %, 8 % as non-features; 6.4 % stay undecided.
* **Rounds.** 3 (``ROUNDS``), each a classification followed by one split
  of the undecided points, so the last ones score on about 1/8 of
  Omega(p_i) (at least ``MIN_POINTS`` = 4 points).  On the test cube the
  rounds raise the AUC at sigma = 0.1 r from 0.949 (rounds = 0, the
  full-neighbourhood delta only) to 0.962.
* **The split.** Every plane through p_i, c_S and a member p_j of S is a
  candidate (all candidates of all points in one parallel kernel, O(m^2)
  per point); points within 1e-9 r of the plane count on both sides.  A
  side must be a proper subset of S with at least 4 points; when no
  side qualifies S and delta stay, and the point leaves the rounds.  The
  kept side is the one with the largest |delta| over all candidates
  (first found on ties), not compared with the current delta.
* **Normal on a sub-neighbourhood.** n_i, not re-estimated: heights,
  spread, normal angles and centroid are those of the side, the cloud
  means in k those of the full neighbourhoods.  Re-fitting each side's
  own plane was measured and dropped: near a convex crease the kept side
  is often dominated by the other face, whose plane p_i lies behind, so
  the sign turned concave (cube, sigma = 0.05 r: 162 points labelled
  valley against 14 with n_i).
* **Neighbourhood.** Only Omega(p_i) within r (``idx[i, :counts[i]]``,
  the same sets as the main method); sub-neighbourhoods are its subsets,
  the 1.5 r reach is not used.  Fewer than 4 points (3 points span their
  own plane, D = 0), all points coinciding with p_i, or a missing normal
  give NaN.
* **Left out.** The boundary tensor analysis (the pipeline's shared angle
  criterion finds boundaries for every method alike) and any threshold
  of StD's own (the pipeline's shared rule applies to |delta|).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from stoneline.errors import InvalidParameterError

#: The sign says convex (< 0, ridge) or concave (> 0, valley), like s_i.
SIGNED = True
#: delta = k D: a length D (the centroid's offset from the tangent plane)
#: times a unit-free factor k that is ~1 on a neighbourhood as rough as the
#: cloud's average, so the angle floor (``min_angle``) applies.
LENGTH_UNITS = True

#: Default share beta of the still undecided points taken as features per round.
BETA = 0.1
#: Default share gamma of the still undecided points taken as non-features per round.
GAMMA = 0.5
#: Default number of rounds (each one classifies, then splits the rest once).
ROUNDS = 3
#: Default strength tau of the exponential: k = exp(tau x), x in [-1, 1].
SCALE = 3.0
#: Fewest points a (sub-)neighbourhood may have (3 points are their own plane).
MIN_POINTS = 4


@nb.njit(cache=True, inline="always")
def _exponent(nd, ds, nd_mean, ds_mean, scale):  # pragma: no cover - numba
    """x = scale (ND/(ND + mean ND) + DS/(DS + mean DS) - 1), in [-scale, scale]; k = e^x."""
    x = -1.0
    x += nd / (nd + nd_mean) if nd > 0.0 else 0.0
    x += ds / (ds + ds_mean) if ds > 0.0 else 0.0
    return scale * x


@nb.njit(cache=True, parallel=True)
def _full_stats(points, normals, idx, counts, min_points):  # pragma: no cover - numba
    """D_i, mean normal angle ND_i and height spread DS_i over idx[i, :counts[i]]."""
    n = idx.shape[0]
    D = np.full(n, np.nan)
    ND = np.full(n, np.nan)
    DS = np.full(n, np.nan)
    for i in nb.prange(n):
        m = counts[i]
        nx = normals[i, 0]
        ny = normals[i, 1]
        nz = normals[i, 2]
        if m < min_points or not (np.isfinite(nx) and np.isfinite(ny) and np.isfinite(nz)):
            continue
        sh = 0.0
        shh = 0.0
        sq = 0.0
        sang = 0.0
        cang = 0
        for a in range(m):
            j = idx[i, a]
            dx = points[j, 0] - points[i, 0]
            dy = points[j, 1] - points[i, 1]
            dz = points[j, 2] - points[i, 2]
            sq += dx * dx + dy * dy + dz * dz
            h = dx * nx + dy * ny + dz * nz  # height above p_i's tangent plane
            sh += h
            shh += h * h
            dot = abs(nx * normals[j, 0] + ny * normals[j, 1] + nz * normals[j, 2])
            if dot == dot:
                sang += np.arccos(min(1.0, dot))
                cang += 1
        if not sq > 0.0:
            continue  # every neighbour coincides with p_i: zero covariance
        d = sh / m
        D[i] = d  # (c_i - p_i) . n_i
        DS[i] = np.sqrt(max(0.0, shh / m - d * d))
        ND[i] = sang / cang
    return D, ND, DS


@nb.njit(cache=True, parallel=True)
def _split(points, normals, idx, counts, member, rows, nd_mean, ds_mean, scale, min_points,
           tol):  # pragma: no cover - numba
    """Split the current sub-neighbourhood S of each ``rows`` point; keep the best side.

    Candidate planes pass through p_i, the centroid c_S and one member p_j of
    S (plane normal (p_j - p_i) x (c_S - p_i)); points within ``tol`` of the
    plane belong to both sides.  Each side T that is a proper subset of S
    with at least ``min_points`` points gets delta_T = k_T D_T from its own
    heights h = (p - p_i) . n_i and normal angles; the side with the largest
    |delta| wins and ``member[i]`` is cut down to it.  Returns its delta
    (NaN: no valid side, S unchanged).
    """
    out = np.full(len(rows), np.nan)
    for t in nb.prange(len(rows)):
        i = rows[t]
        m = counts[i]
        nx = normals[i, 0]
        ny = normals[i, 1]
        nz = normals[i, 2]
        off = np.empty((m, 3))
        h = np.empty(m)
        ang = np.empty(m)
        cur = 0
        cx = 0.0
        cy = 0.0
        cz = 0.0
        for a in range(m):
            j = idx[i, a]
            off[a, 0] = points[j, 0] - points[i, 0]
            off[a, 1] = points[j, 1] - points[i, 1]
            off[a, 2] = points[j, 2] - points[i, 2]
            h[a] = off[a, 0] * nx + off[a, 1] * ny + off[a, 2] * nz
            dot = abs(nx * normals[j, 0] + ny * normals[j, 1] + nz * normals[j, 2])
            ang[a] = np.arccos(min(1.0, dot)) if dot == dot else np.nan
            if member[i, a]:
                cur += 1
                cx += off[a, 0]
                cy += off[a, 1]
                cz += off[a, 2]
        cx /= cur
        cy /= cur
        cz /= cur
        vn = np.sqrt(cx * cx + cy * cy + cz * cz)
        if not vn > 0.0:
            continue  # centroid on p_i: no plane through both is defined
        best = -1.0
        best_b = -1
        best_side = 0.0
        best_delta = np.nan
        for b in range(m):
            if not member[i, b] or idx[i, b] == i:
                continue
            # plane through p_i, p_j, c_S: normal q = (p_j - p_i) x (c_S - p_i)
            qx = off[b, 1] * cz - off[b, 2] * cy
            qy = off[b, 2] * cx - off[b, 0] * cz
            qz = off[b, 0] * cy - off[b, 1] * cx
            qn = np.sqrt(qx * qx + qy * qy + qz * qz)
            wn = np.sqrt(off[b, 0] ** 2 + off[b, 1] ** 2 + off[b, 2] ** 2)
            if not qn > 1e-9 * wn * vn:
                continue  # p_j on the line p_i c_S
            qx /= qn
            qy /= qn
            qz /= qn
            for side in (1.0, -1.0):
                cnt = 0
                sh = 0.0
                shh = 0.0
                sang = 0.0
                cang = 0
                for a in range(m):
                    if not member[i, a]:
                        continue
                    if side * (off[a, 0] * qx + off[a, 1] * qy + off[a, 2] * qz) < -tol:
                        continue
                    cnt += 1
                    sh += h[a]
                    shh += h[a] * h[a]
                    if ang[a] == ang[a]:
                        sang += ang[a]
                        cang += 1
                if cnt < min_points or cnt >= cur:
                    continue
                d = sh / cnt  # D_T = (c_T - p_i) . n_i
                ds = np.sqrt(max(0.0, shh / cnt - d * d))
                nd = sang / cang if cang > 0 else np.nan
                dl = np.exp(_exponent(nd, ds, nd_mean, ds_mean, scale)) * d
                if abs(dl) > best:
                    best = abs(dl)
                    best_b = b
                    best_side = side
                    best_delta = dl
        if best_b < 0:
            continue
        qx = off[best_b, 1] * cz - off[best_b, 2] * cy
        qy = off[best_b, 2] * cx - off[best_b, 0] * cz
        qz = off[best_b, 0] * cy - off[best_b, 1] * cx
        qn = np.sqrt(qx * qx + qy * qy + qz * qz)
        for a in range(m):
            if member[i, a] and best_side * (off[a, 0] * qx + off[a, 1] * qy + off[a, 2] * qz) / qn < -tol:
                member[i, a] = False
        out[t] = best_delta
    return out


def score(points: np.ndarray, normals: np.ndarray, idx: np.ndarray, counts: np.ndarray, radius: float,
          *, beta: float = BETA, gamma: float = GAMMA, rounds: int = ROUNDS,
          scale: float = SCALE) -> np.ndarray:
    """Structure-to-detail score delta_i = k_i D_i per point (Liu et al. 2023).

    Re-implemented from the published description (Liu, Xin, Xu, Zhou, Wang,
    Chen and He, *Computer-Aided Design* 164, 2023; the paper's Table 1
    baseline "StD").  With outward normals n_i and heights
    h_j = (p_j - p_i) . n_i of the members of a (sub-)neighbourhood S:

        D_i  = mean_{j in S} h_j = (c_S - p_i) . n_i      (centroid projection)
        ND_i = mean_{j in S} angle(n_i, +-n_j)            (normal deviation)
        DS_i = std_{j in S} h_j                            (distance spread)
        x_i  = ND_i / (ND_i + mean ND) + DS_i / (DS_i + mean DS) - 1
        delta_i = k_i D_i,   k_i = exp(tau x_i)

    mean ND and mean DS are the cloud's means over the full r-neighbourhoods.
    Convex creases give delta < 0 (ridge), concave ones delta > 0 (valley), the
    convention of the main method's s_i (docs/method.md step 6).  delta is a length
    (D) times a unit-free factor k in [e^-tau, e^tau] that is 1 where a
    neighbourhood is exactly as rough as the cloud's average, so it is
    treated as a length (``LENGTH_UNITS = True``): on a featureless cloud
    k ~ 1 and delta ~ D, and the pipeline's angle floor (``min_angle``) works
    as for the main method.

    Rounds (structure to detail): delta is first computed on the full
    neighbourhood Omega(p_i) within r.  In each of ``rounds`` rounds, of the
    points still undecided, the ``beta`` share with the largest |delta|
    become features and the ``gamma`` share with the smallest non-features;
    both keep their delta from then on.  Each remaining point cuts its current
    sub-neighbourhood S by the planes through p_i, c_S and each member p_j,
    and keeps the side with the largest |delta| (its new S and delta).  After
    the last round the still undecided points keep the delta of their last
    sub-neighbourhood.  The returned score is not thresholded: the pipeline
    applies its shared rule to |delta|.

    See the module docstring (*Filled in*) for what the publication leaves
    open and what is chosen here.

    Parameters
    ----------
    points : (n, 3) float64 ndarray
        Local coordinates, finite.
    normals : (n, 3) float64 ndarray
        Oriented unit normals (NaN where undefined).
    idx : (n, k) int32 ndarray
        Neighbour indices sorted by distance, column 0 the point, -1 padding.
    counts : (n,) int32 ndarray
        Entries of each row within ``radius`` (a prefix of the row).
    radius : float
        The shared neighbourhood radius r (sets the on-plane tolerance only).
    beta : float, default=0.1
        Share of the undecided points fixed as features per round, in [0, 1).
    gamma : float, default=0.5
        Share fixed as non-features per round, in [0, 1), beta + gamma <= 1.
    rounds : int, default=3
        Number of rounds (>= 0; 0 = the full-neighbourhood delta only).
    scale : float, default=3.0
        Strength tau of the exponential (>= 0; 0 gives k = 1, delta = D).

    Returns
    -------
    delta : (n,) float64 ndarray
        Signed score, NaN where undefined.
    """
    _check_params(beta, gamma, rounds, scale)
    points = np.ascontiguousarray(points, dtype=np.float64)
    normals = np.ascontiguousarray(normals, dtype=np.float64)
    idx = np.ascontiguousarray(idx)
    counts = np.asarray(counts, dtype=np.int64)
    if len(points) == 0:
        return np.zeros(0)
    D, ND, DS = _full_stats(points, normals, idx, counts, MIN_POINTS)
    ok = np.isfinite(D)
    if not ok.any():
        return D
    delta, nd_mean, ds_mean = _full_delta(D, ND, DS, ok, scale)
    _structure_to_detail(delta, np.flatnonzero(ok), points, normals, idx, counts, nd_mean, ds_mean,
                         beta=beta, gamma=gamma, rounds=rounds, scale=scale, tol=1e-9 * float(radius))
    return delta


def _check_params(beta: float, gamma: float, rounds: int, scale: float) -> None:
    """Raise InvalidParameterError unless beta, gamma, rounds and scale are in range."""
    if not 0.0 <= beta < 1.0:
        raise InvalidParameterError(f"StD beta must be in [0, 1), got {beta}")
    if not 0.0 <= gamma < 1.0 or beta + gamma > 1.0:
        raise InvalidParameterError(f"StD gamma must be in [0, 1) with beta + gamma <= 1, got {gamma}")
    if int(rounds) != rounds or rounds < 0:
        raise InvalidParameterError(f"StD rounds must be an integer >= 0, got {rounds}")
    if not scale >= 0.0:
        raise InvalidParameterError(f"StD scale must be >= 0, got {scale}")


def _full_delta(D: np.ndarray, ND: np.ndarray, DS: np.ndarray, ok: np.ndarray,
                scale: float) -> tuple[np.ndarray, float, float]:
    """delta = k D on the full neighbourhoods, and the cloud means of ND and DS (over ``ok``)."""
    nd_mean = float(ND[ok].mean())
    ds_mean = float(DS[ok].mean())
    with np.errstate(invalid="ignore", divide="ignore"):
        x = (np.where(ND > 0, ND / (ND + nd_mean), 0.0)
             + np.where(DS > 0, DS / (DS + ds_mean), 0.0) - 1.0)
    delta = np.exp(scale * x) * D  # NaN stays NaN
    return delta, nd_mean, ds_mean


def _structure_to_detail(delta: np.ndarray, active: np.ndarray, points: np.ndarray, normals: np.ndarray,
                         idx: np.ndarray, counts: np.ndarray, nd_mean: float, ds_mean: float, *,
                         beta: float, gamma: float, rounds: int, scale: float, tol: float) -> None:
    """The rounds of :func:`score`: classify the ``active`` rows, split the rest; ``delta`` in place.

    Each round fixes the ``beta`` share of the undecided points with the
    largest |delta| as features and the ``gamma`` share with the smallest as
    non-features; every other point cuts its sub-neighbourhood once
    (:func:`_split`) and takes the kept side's delta.  A point that can no
    longer be split leaves the rounds with its delta.
    """
    member = np.zeros(idx.shape, dtype=np.bool_)
    member[np.arange(idx.shape[1])[None, :] < counts[:, None]] = True
    for _ in range(int(rounds)):
        na = len(active)
        if na == 0:
            break
        order = active[np.argsort(-np.abs(delta[active]), kind="stable")]  # largest |delta| first
        n_top = int(beta * na)
        n_bot = int(gamma * na)
        rest = np.sort(order[n_top:na - n_bot])  # features and non-features keep their delta
        if not len(rest):
            break
        new = _split(points, normals, idx, counts, member, rest.astype(np.int64),
                     nd_mean, ds_mean, float(scale), MIN_POINTS, tol)
        split = np.isfinite(new)
        delta[rest[split]] = new[split]
        active = rest[split]  # a point that can no longer be split keeps its delta
