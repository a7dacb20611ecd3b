"""Surfaces of revolution: the axis of a vessel or a sherd from its points (issue 24).

Every normal of a surface of revolution meets its axis.  A line with unit
direction ``a`` through ``q`` meets the normal line through ``p`` with
direction ``n`` exactly when ``(p - q) . (n x a) = 0``; written in Plücker
coordinates (direction ``a``, moment ``abar = q x a``) the condition is
linear, ``a . (p x n) + abar . n = 0`` (Pottmann and Randrup, "Rotational
and helical surface approximation for reverse engineering", 1998).  The
least-squares axis is therefore the smallest eigenvector of a 3 x 3 matrix
once ``abar`` is eliminated (:func:`line_complex_axis`).

:func:`fit_axis` makes that fit robust and exact:

1. Normals are taken at a seeded sample of the points, each over the
   neighbourhood size of ``SCALES`` where it is quietest (least surface
   variation), and the least planar quarter of them (edges, the rim's lip,
   breaks, deep decoration) is left out: on a 40 degree sherd with noise of
   one spacing, normals of the detection's radius leave the axis 1.5-2
   degrees off, wide planar ones 0.05-0.5.
2. The linear fit is repeated with Tukey biweights on each normal's miss
   distance (its residual divided by ``|n x a|``).
3. The axis is refined by the miss distances themselves (four parameters:
   two tilts, two shifts; a soft-L1 loss), which a narrow sherd's linear fit
   needs: its normals lie near one direction, and an axis along them buys a
   small linear residual.  (Refining by the spread of the (radius, height)
   profile instead was tried and measured worse on sherds.)
4. The axis's position is refined by the profile's spread (:func:`_centre`):
   the (radius, height) profile is thinnest about the true axis.
5. The axis points from the base to the rim.  The base is the end that
   closes onto the axis (points near it); the rim is open.  Where neither
   end closes (a sherd, a tube), the rim is the end that runs level across
   the whole preserved arc, and where that does not tell either, the wider
   end; ends alike (a drum, a seal) point the axis up the file's z.
6. A sherd whose rim runs level takes the axis's direction from the rim's
   plane, as a rim chart does with the rim flat on the table
   (:func:`_oriented`), and its position again from the profile.

The residual that says whether the object is a surface of revolution at all
is the median distance by which the normals miss the axis, as a share of
the median radius: near 0 for a pot, a cone or a drum (the noise of the
normals aside), a fifth or more for a bust.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stoneline.errors import InvalidInputError, InvalidParameterError

__all__ = ["Revolution", "arc_bins", "arc_share", "axis_frame", "cylindrical", "fit_axis", "line_complex_axis",
           "occupied_bins", "tukey_weights"]

#: The normals' neighbourhoods are taken among at most this many points (a seeded sample).
NEIGHBOUR_POINTS = 100_000
#: At most this many points (a seeded sample of those) enter the fit.
FIT_POINTS = 6_000
#: Tukey's biweight cut-off, in robust standard deviations (1.4826 MAD) of the miss distances.
TUKEY_C = 4.685
#: Reweighting rounds of the line-complex fit.
ROUNDS = 6
#: Neighbourhood sizes (points of the whole cloud) among which each normal takes its quietest.
SCALES = (16, 32, 64, 128)
#: Neighbours in the (radius, height) half-plane that measure the profile's thickness, and the rounds.
PROFILE_K, CENTRE_ROUNDS = 16, 2
#: Fewer finite points than this are refused.
MIN_POINTS = 50
#: The share of the sample, the most planar, whose normals enter the fit.
PLANAR_SHARE = 0.75
#: A miss is divided by ``|n x a|`` but never by less than this (normals near the axis's direction).
_MIN_SIN = np.sin(np.radians(15.0))
#: The end slabs, as a share of the height, where the rim and base are looked for.
END_SHARE = 0.03
#: The rule of a sherd whose rim tells its end.
LEVEL_RULE = "rim is the end that runs level across the preserved arc"
#: A sherd's rim plane: its points lie within this many profile thicknesses (and half a spacing) of the
#: top; it sets the axis's direction when within RIM_TILT degrees of the normals'.
RIM_SLAB, RIM_TILT = 4.0, 5.0
#: Ends whose radii differ by less than this share are alike (a drum): the axis then follows the file's +z.
EVEN_ENDS = 0.02
#: Angular bins for the ends' coverage are about this many spacings long.
ARC_BIN = 3.0
#: An end is closed (a base) when it has points within this share of the median radius of the axis.
CLOSED_SHARE = 0.25


@dataclass(frozen=True)
class Revolution:
    """The fitted axis of a surface of revolution (file coordinates).

    Attributes
    ----------
    axis : (3,) float ndarray
        Unit direction, from the base toward the rim.
    point : (3,) float ndarray
        The axis point nearest the points' centroid.
    residual : float
        The median distance by which the normals miss the axis, as a share
        of the median radius (0 for an exact surface of revolution).
    radius : float
        The median distance of the points from the axis.
    rule : str
        How the axis was oriented, in words.
    closed : tuple of bool
        Whether the (base, rim) ends close onto the axis.
    """

    axis: np.ndarray
    point: np.ndarray
    residual: float
    radius: float
    rule: str = ""
    closed: tuple = field(default=(False, False))


def axis_frame(axis: np.ndarray) -> np.ndarray:
    """A right-handed orthonormal basis (3, 3) whose last row is ``axis`` (unit)."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    helper = np.eye(3)[int(np.argmin(np.abs(a)))]
    e1 = np.cross(helper, a)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(a, e1), a])


def cylindrical(points: np.ndarray, axis: np.ndarray, point: np.ndarray) -> tuple:
    """``(r, z, theta)`` of the points about the axis through ``point`` (theta in radians, in (-pi, pi])."""
    basis = axis_frame(axis)
    local = (np.asarray(points, dtype=np.float64) - point) @ basis.T
    return np.hypot(local[:, 0], local[:, 1]), local[:, 2], np.arctan2(local[:, 1], local[:, 0])


def line_complex_axis(points: np.ndarray, normals: np.ndarray, weights: np.ndarray | None = None) -> tuple:
    """The line that the normal lines meet best, by weighted least squares: ``(direction, point, eigenvalues)``.

    ``points`` should be centred and scaled near the unit (for conditioning);
    the eigenvalues (ascending) of the reduced 3 x 3 problem tell how well
    the axis is determined (a sphere's three are all near zero).
    """
    p = np.asarray(points, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    w = np.ones(len(p)) if weights is None else np.asarray(weights, dtype=np.float64)
    m = np.cross(p, n)
    rows = np.hstack([m, n]) * np.sqrt(w)[:, None]
    big = rows.T @ rows
    mm, mn, nn = big[:3, :3], big[:3, 3:], big[3:, 3:]
    # abar minimises the form for a given direction: abar = -nn^-1 mn^T a
    elim = np.linalg.lstsq(nn, mn.T, rcond=None)[0]
    reduced = mm - mn @ elim
    vals, vecs = np.linalg.eigh(0.5 * (reduced + reduced.T))
    a = vecs[:, 0]
    abar = -elim @ a
    return a, np.cross(a, abar), vals


def _miss(points, normals, a, q):
    """Distance by which each normal line misses the axis, and ``|n x a|`` (the weight its miss carries)."""
    c = np.cross(normals, a)
    s = np.linalg.norm(c, axis=1)
    return np.abs(np.einsum("ij,ij->i", points - q, c)) / np.maximum(s, 1e-12), s


def tukey_weights(residuals: np.ndarray, sigma: float) -> np.ndarray:
    """Tukey's biweights of ``residuals`` at the robust standard deviation ``sigma``: ``(1 - u^2)^2`` for
    ``|u| < 1``, ``u = residual / (TUKEY_C sigma)``, and 0 beyond."""
    u = np.asarray(residuals) / (TUKEY_C * sigma)
    return np.where(np.abs(u) < 1.0, (1.0 - u * u) ** 2, 0.0)


def _robust_complex(p, n, rounds: int = ROUNDS):
    a, q, _ = line_complex_axis(p, n)
    for _ in range(rounds):
        d, s = _miss(p, n, a, q)
        w = tukey_weights(d, 1.4826 * np.median(d[s > _MIN_SIN]) + 1e-12)
        if np.count_nonzero(w) < 10:
            break
        a, q, _ = line_complex_axis(p, n, w)
    return a, q


def _refine(p, n, a, q):
    """Move the axis (two tilts, two shifts) to make the normals' miss distances least (soft-L1 loss).

    The linear fit weighs each normal's miss by ``|n x a|``; a narrow sherd,
    whose normals all lie near one direction, can then buy a small residual
    with an axis along them.  The distances themselves have no such way out.
    """
    from scipy.optimize import least_squares

    basis = axis_frame(a)

    def axis_of(x):
        d = basis[2] + basis[0] * x[0] + basis[1] * x[1]
        return d / np.linalg.norm(d), q + basis[0] * x[2] + basis[1] * x[3]

    def residuals(x):
        d, point = axis_of(x)
        c = np.cross(n, d)
        return np.einsum("ij,ij->i", p - point, c) / np.maximum(np.linalg.norm(c, axis=1), _MIN_SIN)

    scale = 1.4826 * np.median(np.abs(residuals(np.zeros(4)))) + 1e-12
    fit = least_squares(residuals, np.zeros(4), loss="soft_l1", f_scale=scale, max_nfev=100)
    return axis_of(fit.x)


def _centre(p, a, q):
    """Move the axis across itself (two shifts) to make the (radius, height) profile thinnest: the new axis
    point, and the profile's median thickness there (about the noise).

    The profile's local thickness at each point is the smallest spread of
    its ``PROFILE_K`` nearest neighbours in the half-plane (taken afresh in
    each of ``CENTRE_ROUNDS`` rounds).  Positions, not normals, decide it:
    the noise of the normals makes a narrow fan of them look less convergent
    than it is, which moves a sherd's line-complex axis away from the sherd
    (0.5-0.8 mm on a 60 mm rim at noise of half a spacing; 0.03-0.25 after).
    """
    from scipy.optimize import least_squares
    from scipy.spatial import cKDTree

    basis = axis_frame(a)
    for _ in range(CENTRE_ROUNDS):
        r, z, _ = cylindrical(p, a, q)
        rz = np.column_stack([r, z])
        _, nb = cKDTree(rz).query(rz, k=min(PROFILE_K, len(p)))

        def thickness(x, q=q, nb=nb):
            rr, zz, _ = cylindrical(p, a, q + basis[0] * x[0] + basis[1] * x[1])
            dr, dz = rr[nb] - rr[nb].mean(axis=1, keepdims=True), zz[nb] - zz[nb].mean(axis=1, keepdims=True)
            srr, szz, srz = (dr * dr).mean(axis=1), (dz * dz).mean(axis=1), (dr * dz).mean(axis=1)
            half = 0.5 * (srr + szz)
            small = half - np.sqrt(np.maximum(half * half - (srr * szz - srz * srz), 0.0))
            return np.sqrt(np.maximum(small, 0.0))

        scale = float(np.median(thickness(np.zeros(2)))) + 1e-12
        fit = least_squares(thickness, np.zeros(2), loss="soft_l1", f_scale=scale, diff_step=1e-3)
        q = q + basis[0] * fit.x[0] + basis[1] * fit.x[1]
        thick = float(np.median(thickness(fit.x)))
    return q, thick


def _scaled_normals(cloud: np.ndarray, at: np.ndarray):
    """Unoriented normals at the points ``at`` of ``cloud``, each at its quietest scale, and that scale's variation.

    The covariance of the ``k`` nearest points of the whole cloud is taken
    for each ``k`` of ``SCALES``, and each point keeps the one of the least
    surface variation (the share of the variance off the plane): wider
    normals are quieter, until the neighbourhood reaches round a rim or
    across a thin wall to the other face.
    """
    from scipy.spatial import cKDTree

    top = min(SCALES[-1], len(cloud))
    dist, nb = cKDTree(cloud).query(at, k=top, workers=-1)
    x = cloud[nb] - at[:, None, :]
    best_var = np.full(len(at), np.inf)
    best = np.full((len(at), 3), np.nan)
    for k in [k for k in SCALES if k <= top] or [top]:
        xk = x[:, :k]
        mu = xk.mean(axis=1)
        cov = np.einsum("nki,nkj->nij", xk, xk) / k - np.einsum("ni,nj->nij", mu, mu)
        vals, vecs = np.linalg.eigh(cov)
        var = vals[:, 0] / np.maximum(vals.sum(axis=1), 1e-300)
        better = var < best_var
        best_var[better], best[better] = var[better], vecs[better, :, 0]
    return best, best_var, float(np.median(dist[:, min(1, top - 1)]))


def _oriented(cloud, pc, a, q, spacing, thick):
    """The axis oriented base -> rim (:func:`_orient`); a sherd's with its direction from its level rim.

    A rim chart reads a sherd with its rim flat on the table: the rim's top
    is a plane across the axis.  Its points (those within ``RIM_SLAB``
    noise thicknesses and half a spacing of the top) give the plane, whose
    normal replaces the normals' direction when it lies within
    ``RIM_TILT`` degrees of it (40-degree sherds at noise of half a
    spacing: 0.2-1.5 degrees off before, 0.02-0.3 after).
    """
    radius = float(np.median(cylindrical(pc, a, q)[0]))
    a, rule, closed = _orient(cloud, a, q, radius, spacing)
    if rule != LEVEL_RULE:
        return a, q, rule, closed
    start, b = a, a
    for _ in range(3):
        _, z, _ = cylindrical(cloud, b, q)
        top = cloud[z >= z.max() - (RIM_SLAB * thick + 0.5 * spacing)]
        if len(top) < 20:
            return a, q, rule, closed
        c = top - top.mean(axis=0)
        n = np.linalg.eigh(c.T @ c)[1][:, 0]
        b = n * np.sign(n @ start)
    if np.degrees(np.arccos(np.clip(b @ start, -1.0, 1.0))) > RIM_TILT:
        return a, q, rule, closed
    q, _ = _centre(pc, b, q)
    return b, q, rule + "; the axis across its plane", closed


def _orient(p, a, q, radius, spacing):
    """``(axis base -> rim, rule, (base closed, rim closed))``; ``spacing``: the points' nearest-neighbour distance."""
    r, z, theta = cylindrical(p, a, q)
    lo, hi = np.min(z), np.max(z)
    slab = END_SHARE * (hi - lo)
    ends = [z <= lo + slab, z >= hi - slab]
    closed = [bool(np.any(r[e] < CLOSED_SHARE * radius)) for e in ends]
    if closed[0] != closed[1]:  # one end closes on the axis: the base
        if closed[1]:
            return -a, "rim is the open end; base closes on the axis", (closed[1], closed[0])
        return a, "rim is the open end; base closes on the axis", tuple(closed)
    arc = [arc_share(theta[e], theta, arc_bins(np.median(r[e]), spacing)) for e in ends]
    if abs(arc[0] - arc[1]) > 0.1:
        up = arc[1] > arc[0]
        rule = LEVEL_RULE
    else:
        wide = [np.median(r[e]) for e in ends]
        if abs(wide[1] - wide[0]) > EVEN_ENDS * max(wide):
            up = wide[1] >= wide[0]
            rule = "neither end tells: rim is the wider end"
        else:  # a drum, a seal: the file's up
            up = a[2] >= 0
            rule = "the ends are alike: the axis points up the file's z"
    return (a if up else -a), rule, (tuple(closed) if up else (closed[1], closed[0]))


def arc_bins(radius: float, spacing: float) -> int:
    """Bins round a circle of ``radius``, each about ``ARC_BIN`` spacings long (12 to 360)."""
    return int(np.clip(2 * np.pi * radius / (ARC_BIN * spacing), 12, 360))


def occupied_bins(theta, bins: int) -> np.ndarray:
    """Which of ``bins`` equal bins round the circle hold an angle of ``theta`` (radians, from -pi)."""
    h = np.zeros(bins, dtype=bool)
    h[((np.asarray(theta) + np.pi) / (2 * np.pi) * bins).astype(int) % bins] = True
    return h


def arc_share(theta_end, theta_all, bins: int = 360) -> float:
    """The share of the object's angular extent (``bins`` round the circle) that the end's points cover."""
    allb = occupied_bins(theta_all, bins)
    return float(np.count_nonzero(occupied_bins(theta_end, bins) & allb) / max(np.count_nonzero(allb), 1))


def fit_axis(points: np.ndarray, *, seed: int = 0) -> Revolution:
    """The axis of the surface of revolution the points sample (see the module docstring).

    Parameters
    ----------
    points : (n, 3) float ndarray
        Rows that are not finite are ignored.
    seed : int, default=0
        For the sample of at most ``FIT_POINTS`` points.

    Returns
    -------
    Revolution

    Raises
    ------
    InvalidInputError
        Fewer than ``MIN_POINTS`` finite points.

    Examples
    --------
    >>> import numpy as np
    >>> t, h = np.meshgrid(np.linspace(0, 2 * np.pi, 200, endpoint=False), np.linspace(0, 2, 40))
    >>> r = 1 + 0.3 * h  # a cone's frustum, 1 to 1.6 across
    >>> pts = np.column_stack([(r * np.cos(t)).ravel(), (r * np.sin(t)).ravel(), h.ravel()])
    >>> rev = fit_axis(pts)
    >>> bool(rev.axis[2] > 0.9999), bool(np.hypot(*rev.point[:2]) < 1e-3), bool(rev.residual < 0.01)
    (True, True, True)
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InvalidParameterError(f"fit_axis: points must be (n, 3), found {p.shape}", params=("points",))
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) < MIN_POINTS:
        raise InvalidInputError(f"fit_axis: {len(p)} finite points; at least {MIN_POINTS} are needed")
    centre = p.mean(axis=0)
    scale = float(np.sqrt(np.mean(np.sum((p - centre) ** 2, axis=1)))) or 1.0
    cloud = (p - centre) / scale
    rng = np.random.default_rng(seed)
    if len(cloud) > NEIGHBOUR_POINTS:  # the neighbourhoods are taken in a sample of the cloud
        cloud = cloud[np.sort(rng.choice(len(cloud), NEIGHBOUR_POINTS, replace=False))]
    pc = cloud
    if len(cloud) > FIT_POINTS:
        pc = cloud[np.sort(rng.choice(len(cloud), FIT_POINTS, replace=False))]
    n, variation, spacing = _scaled_normals(cloud, pc)
    planar = variation <= np.quantile(variation, PLANAR_SHARE)
    a, q = _robust_complex(pc[planar], n[planar])
    a, q = _refine(pc[planar], n[planar], a, q)
    q, thick = _centre(pc, a, q)
    a, q, rule, closed = _oriented(cloud, pc, a, q, spacing, thick)
    r, _, _ = cylindrical(pc, a, q)
    radius = float(np.median(r))
    d, s = _miss(pc[planar], n[planar], a, q)
    tilted = s > _MIN_SIN
    residual = float(np.median(d[tilted]) / radius) if np.any(tilted) and radius > 0 else float("inf")
    point = q - (q @ a) * a  # nearest the centroid (the origin of pc)
    return Revolution(axis=a, point=centre + scale * point, residual=residual, radius=radius * scale,
                      rule=rule, closed=closed)
