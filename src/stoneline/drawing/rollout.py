"""Rollouts: a cylindrical or conical surface unrolled flat at true scale (issue 24).

Decoration that runs round a column drum, a vase or a cylinder seal is seen
whole only unrolled.  About the fitted axis
(:func:`stoneline.geometry.revolution.fit_axis`) the radius is modelled as
``r = r0 + slope (z - z0)``: a cylinder (slope 0) or a cone.  Every point
and line is mapped onto the development of that surface:

- a cylinder: ``u = R theta`` round the circumference (arc length from the
  seam), ``v = z`` along the axis;
- a cone: its true development, an annular sector: a point at slant ``s``
  from the apex and angle ``theta`` round the axis goes to polar
  coordinates ``(s, theta sin alpha)`` in the plane (``alpha`` the
  half-angle), so that every arc keeps its length; the sector stands
  upright, ``v`` along the slant.

The depth ``d`` is the height above the fitted surface along its normal,
and the normals are turned with the surface: the unrolled cloud is a flat
relief that the same view machinery draws as any front view (outline,
ridges, valleys, relief and shading).  The seam goes where the fewest
lines cross it (``seam`` overrides it, in degrees round the axis from
:func:`~stoneline.geometry.revolution.axis_frame`'s first direction).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stoneline.errors import InvalidInputError
from stoneline.geometry.lines import Polyline
from stoneline.geometry.revolution import axis_frame, cylindrical, tukey_weights

__all__ = ["Surface", "fit_surface", "unroll_points", "unroll_lines", "seam_angle", "MAX_UNROLL_RESIDUAL"]

#: The surface is unrolled when the points' median distance from it is at most this share of its radius.
MAX_UNROLL_RESIDUAL = 0.03
#: A cone is chosen (``auto``) when it halves the cylinder's residual.
CONE_GAIN = 0.5
#: The seam's bins are scored over this many bins (degrees) on either side.
SEAM_WINDOW = 5
#: Points farther from the surface than this many robust deviations, and than RELIEF of its radius (the
#: carving's depth), are left out: an interior, end faces.
BAND, RELIEF = 6.0, 0.15
#: A point faces away from the axis (the exterior) when its normal has this much along the radial direction.
FACING = 0.3


@dataclass(frozen=True)
class Surface:
    """A fitted cylinder or cone about ``axis`` through ``point`` (local coordinates).

    ``radius(z) = r0 + slope * (z - z0)`` for heights ``z`` along the axis
    from ``point``; ``z0, z1`` the extent of its points; ``residual`` the
    median distance of the points from it, as a share of its mean radius.
    """

    kind: str
    axis: np.ndarray
    point: np.ndarray
    r0: float
    slope: float
    z0: float
    z1: float
    residual: float

    @property
    def fits(self) -> bool:
        """Whether the points lie within ``MAX_UNROLL_RESIDUAL`` of the surface (it is unrolled)."""
        return bool(self.residual <= MAX_UNROLL_RESIDUAL)

    def radius(self, z):
        return self.r0 + self.slope * (np.asarray(z, dtype=np.float64) - self.z0)

    @property
    def slant(self) -> float:
        """The length of the surface's generatrix between its end circles."""
        return float((self.z1 - self.z0) * np.hypot(1.0, self.slope))

    @property
    def width(self) -> float:
        """The unrolled length of the circumference at the mean radius."""
        return float(2 * np.pi * self.radius(0.5 * (self.z0 + self.z1)))

    def report(self, offset, seam: float) -> dict:
        """The ``"unroll"`` entry of report.json (``offset``: local to file coordinates)."""
        out = {"surface": self.kind, "axis": [round(float(v), 6) for v in self.axis],
               "axis_point": (np.asarray(self.point) + offset).tolist(), "residual": round(self.residual, 4),
               "width": round(self.width, 6), "seam": round(float(seam), 3)}
        if self.kind == "cylinder":
            out["radius"] = round(float(self.r0), 6)
        else:
            out.update(radius_bottom=round(float(self.radius(self.z0)), 6),
                       radius_top=round(float(self.radius(self.z1)), 6), slant=round(self.slant, 6))
        return out


def fit_surface(points: np.ndarray, rev, kind: str = "auto", source: str = "points",
                normals: np.ndarray | None = None) -> Surface:
    """The cylinder or cone (``kind``) that fits the points about the axis ``rev``.

    ``auto`` takes the cone where it halves the cylinder's residual, and
    returns the better even where neither fits within ``MAX_UNROLL_RESIDUAL``
    (``Surface.fits`` says); a kind asked for that does not fit is an
    :class:`InvalidInputError` naming ``source``.  With outward ``normals``, only the points that face away
    from the axis are fitted (not a vessel's interior, not the end faces).
    """
    points = np.asarray(points, dtype=np.float64)
    if normals is not None:
        points = points[_outward(points, normals, rev.axis, rev.point)]
    r, z, _ = cylindrical(points, rev.axis, rev.point)
    fits = {}
    for k in ("cylinder", "cone") if kind == "auto" else (kind,):
        fits[k] = _robust_line(z, r, k == "cone")
    best = min(fits, key=lambda k: fits[k][2])
    if kind == "auto" and "cone" in fits and fits["cone"][2] > CONE_GAIN * fits["cylinder"][2]:
        best = "cylinder"
    a, b, res = fits[best]
    zs = z[np.abs(r - (a + b * z)) <= max(BAND * 1.4826 * res, RELIEF) * max(a + b * np.median(z), 1e-12)]
    z0, z1 = (float(zs.min()), float(zs.max())) if len(zs) else (float(z.min()), float(z.max()))
    surface = Surface(kind=best, axis=np.asarray(rev.axis), point=np.asarray(rev.point), r0=float(a + b * z0),
                      slope=float(b), z0=z0, z1=z1, residual=float(res))
    if not surface.fits:
        if kind == "auto":
            return surface
        raise InvalidInputError(f"{source}: not a {kind}: the best {kind} leaves {100 * res:.0f} % of the radius "
                                f"(unrolled under {100 * MAX_UNROLL_RESIDUAL:.0f} %)")
    return surface


def _outward(points, normals, axis, point) -> np.ndarray:
    """Which points' normals face away from the axis (``FACING`` or more along the radial direction)."""
    q = np.asarray(points, dtype=np.float64) - point
    radial = q - np.outer(q @ axis, axis)
    radial /= np.maximum(np.linalg.norm(radial, axis=1), 1e-12)[:, None]
    facing = np.einsum("ij,ij->i", np.asarray(normals, dtype=np.float64), radial)
    return np.nan_to_num(facing, nan=-1.0) >= FACING


def _robust_line(z, r, sloped: bool, rounds: int = 5):
    """``(a, b, residual)``: ``r = a + b z`` (b = 0 unless ``sloped``) by iterated Tukey weights; the residual
    is the median absolute deviation over the mean radius."""
    w = np.ones(len(r))
    a, b = float(np.median(r)), 0.0
    for _ in range(rounds):
        if sloped:
            A = np.column_stack([np.ones_like(z), z]) * w[:, None]
            a, b = np.linalg.lstsq(A, r * w, rcond=None)[0]
        else:
            a = float(np.sum(w * r) / max(np.sum(w), 1e-300))
        e = r - (a + b * z)
        w = tukey_weights(e, 1.4826 * np.median(np.abs(e)) + 1e-12)
    mean_r = float(a + b * np.median(z))
    return float(a), float(b), float(np.median(np.abs(r - (a + b * z))) / max(mean_r, 1e-12))


def _polar(points: np.ndarray, surface: Surface, seam: float):
    """(theta from the seam in [0, 2 pi), z, r) of the points."""
    r, z, theta = cylindrical(points, surface.axis, surface.point)
    return np.mod(theta - np.radians(seam), 2 * np.pi), z, r


def _develop(theta, z, r, surface: Surface):
    """(u, v, d) of points on the development (see the module docstring)."""
    if surface.kind == "cylinder" or abs(surface.slope) < 1e-9:
        R = surface.r0
        return np.column_stack([R * theta, z - surface.z0, r - surface.radius(z)])
    b = surface.slope
    sec = np.hypot(1.0, b)
    sin_a = abs(b) / sec
    z_apex = surface.z0 - surface.r0 / b
    s = (z - z_apex) * np.sign(b) * sec  # slant from the apex (positive on the cone's side)
    phi = (theta - np.pi) * sin_a  # the sector's middle upright
    d = (r - surface.radius(z)) / sec
    sign = np.sign(b)  # a cone widening upward: the sector opens upward
    u = s * np.sin(phi)
    v = sign * (s * np.cos(phi))
    s_mid = (0.5 * (surface.z0 + surface.z1) - z_apex) * np.sign(b) * sec
    return np.column_stack([u + s_mid * sin_a * np.pi, v - sign * s_mid + 0.5 * surface.slant, d])


def unroll_points(points: np.ndarray, normals: np.ndarray | None, surface: Surface, seam: float):
    """``(uvd, normals, keep)``: the points on the surface's band unrolled, their normals turned with it, and
    which of the input rows they are (with ``normals``, the exterior's only: those facing away from the axis)."""
    theta, z, r = _polar(points, surface, seam)
    dev = np.abs(r - surface.radius(z))
    keep = dev <= max(BAND * 1.4826 * surface.residual, RELIEF) * surface.radius(z) + 1e-12
    keep &= (z >= surface.z0) & (z <= surface.z1)
    if normals is not None:
        keep &= _outward(points, normals, surface.axis, surface.point)
    uvd = _develop(theta[keep], z[keep], r[keep], surface)
    nrm = None
    if normals is not None:
        e1, e2, a = axis_frame(surface.axis)
        n = np.asarray(normals, dtype=np.float64)[keep]
        t = theta[keep] + np.radians(seam)
        er = np.cos(t)[:, None] * e1 + np.sin(t)[:, None] * e2
        et = np.cross(a, er)
        b = surface.slope
        sec = np.hypot(1.0, b)
        along = (a + b * er) / sec  # up the generatrix
        out_n = (er - b * a) / sec  # the surface's outward normal
        nrm = np.column_stack([np.einsum("ij,ij->i", n, et), np.einsum("ij,ij->i", n, along),
                               np.einsum("ij,ij->i", n, out_n)])
        if surface.kind == "cone" and b < 0:
            nrm[:, 1] *= -1  # the sector stands with the wide end down
    return uvd, nrm, keep


def unroll_lines(polylines: list, surface: Surface, seam: float) -> list:
    """The lines on the development, cut where they cross the seam (kind and order kept)."""
    out = []
    for pl in polylines:
        p = np.vstack([pl.points, pl.points[:1]]) if pl.closed else pl.points
        theta, z, r = _polar(p, surface, seam)
        jump = np.flatnonzero(np.abs(np.diff(theta)) > np.pi) + 1
        for part_t, part_z, part_r in zip(np.split(theta, jump), np.split(z, jump), np.split(r, jump)):
            if len(part_t) >= 2:
                out.append(Polyline(_develop(part_t, part_z, part_r, surface), pl.kind, False))
    return out


def seam_angle(polylines: list, surface: Surface, bins: int = 360) -> float:
    """The angle (degrees, round the axis from its frame's first direction) where the seam cuts the fewest
    lines: the segments that cross each 1-degree bin and the vertices in it, summed over ``SEAM_WINDOW``
    bins about it (a line running along the seam is cut too, into its two borders); among equals, the
    middle of the longest run of them."""
    diff = np.zeros(bins + 1, dtype=np.int64)  # +1 where a segment's span of bins starts, -1 past its end
    segs = [pl.segments() for pl in polylines]
    segs = [(a, b) for a, b in segs if len(a)]
    if segs:
        ta, _, _ = _polar(np.vstack([a for a, _ in segs]), surface, 0.0)
        tb, _, _ = _polar(np.vstack([b for _, b in segs]), surface, 0.0)
        lo, hi = np.minimum(ta, tb), np.maximum(ta, tb)
        wrap = hi - lo > np.pi  # the short way round crosses 0: bins hi..end and 0..lo
        ka = np.minimum(np.floor(lo / (2 * np.pi) * bins).astype(np.int64), bins - 1)
        kb = np.minimum(np.floor(hi / (2 * np.pi) * bins).astype(np.int64), bins - 1)
        np.add.at(diff, np.where(wrap, 0, ka), 1)
        np.add.at(diff, np.where(wrap, ka, kb) + 1, -1)
        np.add.at(diff, kb[wrap], 1)
        np.add.at(diff, np.full(np.count_nonzero(wrap), bins), -1)
    counts = np.cumsum(diff[:-1])
    window = np.ones(2 * SEAM_WINDOW + 1)
    counts = np.convolve(np.r_[counts[-SEAM_WINDOW:], counts, counts[:SEAM_WINDOW]], window, mode="valid")
    low = counts == counts.min()
    # the longest circular run of the least-cut bins
    doubled = np.r_[low, low]
    best, best_len, run = 0, 0, 0
    for k in range(2 * bins):
        run = run + 1 if doubled[k] else 0
        if run > best_len:
            best_len, best = run, k
    mid = (best - (min(best_len, bins) - 1) / 2.0) % bins
    return float((mid + 0.5) * 360.0 / bins)
