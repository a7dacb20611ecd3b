"""Orthographic standard views: the object's frame and the six view directions.

The object frame is three orthonormal vectors in the cloud's coordinates:
``right`` and ``up`` as seen in the front view, and ``toward``, pointing from
the object to the viewer of the front view (right x up = toward).  Each view
maps a point to (h, v, d): h to the right on the sheet, v up on the sheet,
d toward that view's viewer (larger = nearer).

Views follow the drafting conventions: *left* is the object seen from its
left side (the front view's left), *top* is seen from above with the front
of the object at the bottom of the view (first-angle placement puts it
below the front view).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from stoneline.errors import InvalidParameterError

VIEW_NAMES = ("front", "back", "left", "right", "top", "bottom")
AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


def parse_axis(text: str, option: str) -> np.ndarray:
    """``x``, ``-y``, ``+z`` ... → a unit vector; an error naming ``option`` otherwise."""
    t = str(text).strip().lower()
    sign = -1.0 if t.startswith("-") else 1.0
    key = t.lstrip("+-")
    if key not in AXES:
        raise InvalidParameterError(f"{option} must be one of x, y, z, -x, -y, -z, got {text!r}",
                                    params=(option,) if option else ())
    return sign * np.array(AXES[key])


def parse_views(text: str) -> tuple:
    """``front,left,top`` → ('front', 'left', 'top'); unknown names are an error naming ``views``."""
    names = tuple(v.strip().lower() for v in str(text).split(",") if v.strip())
    bad = [v for v in names if v not in VIEW_NAMES]
    if not names or bad:
        raise InvalidParameterError(f"views must be a comma list of {', '.join(VIEW_NAMES)}, got {text!r}",
                                    params=("views",))
    if len(set(names)) != len(names):
        raise InvalidParameterError(f"views lists a view twice: {text!r}", params=("views",))
    return names


@dataclass(frozen=True)
class Frame:
    """The object's orthonormal frame (see the module docstring)."""

    right: np.ndarray
    up: np.ndarray
    toward: np.ndarray
    rule: str = ""

    def axes(self, view: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(h, v, d) unit vectors of ``view``: sheet right, sheet up, toward its viewer."""
        r, u, t = self.right, self.up, self.toward
        table = {
            "front": (r, u, t),
            "back": (-r, u, -t),
            "left": (t, u, -r),
            "right": (-t, u, r),
            "top": (r, -t, u),
            "bottom": (r, t, -u),
        }
        if view not in table:
            raise InvalidParameterError(f"unknown view {view!r}; expected one of {', '.join(VIEW_NAMES)}")
        return table[view]

    def project(self, points: np.ndarray, view: str) -> np.ndarray:
        """(n, 3) points → (n, 3) (h, v, d) in the same units."""
        h, v, d = self.axes(view)
        return np.asarray(points, dtype=np.float64) @ np.stack([h, v, d], axis=1)

    def coordinates(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) points → (n, 3) coordinates along (right, up, toward).

        Every view's (h, v, d) are these, permuted and signed
        (:meth:`in_view`): one pass serves all the views.  The same values
        as :meth:`project` to rounding (``x r_x + y r_y + z r_z`` in this
        order, without BLAS, whose threads only get in the way of the
        ones numba leaves spinning after the detection).
        """
        p = np.asarray(points, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise InvalidParameterError(f"Frame.coordinates: expected (n, 3) points, found shape {p.shape}")
        return _coordinates(p, np.ascontiguousarray(np.stack([self.right, self.up, self.toward], axis=1),
                                                    dtype=np.float64))

    @staticmethod
    def in_view(coords: np.ndarray, view: str) -> np.ndarray:
        """(n, 3) :meth:`coordinates` → (n, 3) (h, v, d) of ``view`` (as :meth:`project`)."""
        if view not in _VIEW_COLUMNS:
            raise InvalidParameterError(f"unknown view {view!r}; expected one of {', '.join(VIEW_NAMES)}")
        out = np.empty(coords.shape, dtype=np.float64)
        for k, (col, sign) in enumerate(_VIEW_COLUMNS[view]):
            if sign > 0:
                out[:, k] = coords[:, col]
            else:
                np.negative(coords[:, col], out=out[:, k])
        return out


@nb.njit(cache=True)
def _coordinates(p, m):  # pragma: no cover - numba
    out = np.empty((p.shape[0], 3))
    for i in range(p.shape[0]):
        x, y, z = p[i, 0], p[i, 1], p[i, 2]
        for c in range(3):
            out[i, c] = x * m[0, c] + y * m[1, c] + z * m[2, c]
    return out


#: (column of (right, up, toward), sign) of each view's h, v and d (the table of :meth:`Frame.axes`).
_VIEW_COLUMNS = {
    "front": ((0, 1), (1, 1), (2, 1)),
    "back": ((0, -1), (1, 1), (2, -1)),
    "left": ((2, 1), (1, 1), (0, -1)),
    "right": ((2, -1), (1, 1), (0, 1)),
    "top": ((0, 1), (2, -1), (1, 1)),
    "bottom": ((0, 1), (2, 1), (1, -1)),
}


def _axis_name(v: np.ndarray) -> str:
    k = int(np.argmax(np.abs(v)))
    return ("+" if v[k] > 0 else "-") + "xyz"[k] if abs(v[k]) > 0.99 else "a horizontal axis"


def _occupied_area(p2: np.ndarray, cell: float) -> float:
    """Area of the grid cells a 2D point set touches (a silhouette area estimate)."""
    if len(p2) == 0:
        return 0.0
    key = np.floor((p2 - p2.min(axis=0)) / cell).astype(np.int64)
    flat = key[:, 0] * (key[:, 1].max() + 1) + key[:, 1]
    size = int(flat.max()) + 1
    if size <= 64 * len(flat) + 1_000_000:  # a grid of flags: no sort
        seen = np.zeros(size, dtype=bool)
        seen[flat] = True
        count = int(np.count_nonzero(seen))
    else:
        count = len(np.unique(flat))
    return float(count * cell * cell)


def object_frame(points: np.ndarray, *, up=None, front=None, normals: np.ndarray | None = None,
                 is_mesh: bool = False, spacing: float | None = None, relief: np.ndarray | None = None) -> Frame:
    """Choose the object's frame.

    Parameters
    ----------
    points : (n, 3) float ndarray
    up : (3,) array or None
        The up direction; None: +z for scans, and for meshes (which often use
        another convention) the file axis closest to the longest principal
        axis, positive.
    front : (3,) array or None
        The direction from the object toward the front viewer (made
        orthogonal to ``up``); None: for a mirror-symmetric object (a bust,
        a statue, a mask: :func:`symmetry_axis`) the horizontal axis in its
        plane of symmetry, facing the side the most relief faces (the face,
        not the back of the head); otherwise, of the two horizontal
        principal axes, the one whose view shows the larger silhouette.
        Where the relief does not tell, the sign is the side most of the
        surface faces (from ``normals``), or, when that is balanced (a
        closed surface), the side facing -y (+z when y is up).
    normals : (n, 3) float ndarray, optional
    is_mesh : bool, default=False
    spacing : float, optional
        Point spacing, for the silhouette area estimate.
    relief : (n,) bool ndarray, optional
        The relief's points (ridges and valleys), for the sign of the front.

    Returns
    -------
    Frame
    """
    p = np.ascontiguousarray(points, dtype=np.float64)
    finite = np.isfinite(p).all(axis=1)
    if not finite.all():
        p = p[finite]
    if len(p) < 3:
        raise InvalidParameterError("object_frame: at least 3 finite points are needed")
    sample = p[:: max(1, len(p) // 200_000)] - p.mean(axis=0)  # centred
    rules = []
    if up is None:
        up = _default_up(sample, is_mesh, rules)
    else:
        rules.append("up given")
    up = np.asarray(up, dtype=np.float64)
    up = up / np.linalg.norm(up)
    if front is None:
        axis = symmetry_axis(sample, up)
        if axis is None:
            front = _default_front(sample, up, normals, spacing, rules)
        else:
            rules.append("front in the plane of mirror symmetry")
            rel = None if relief is None else np.asarray(relief, dtype=bool)[finite]
            nrm = None if normals is None else np.asarray(normals)[finite]
            sign = _relief_sign(axis, nrm, rel, rules)
            front = (sign if sign is not None else _front_sign(axis, up, normals, rules)) * axis
    else:
        rules.append("front given")
    t = np.asarray(front, dtype=np.float64)
    t = t - (t @ up) * up
    if not np.linalg.norm(t) > 1e-9:
        raise InvalidParameterError("front must not be parallel to up", params=("front", "up"))
    t /= np.linalg.norm(t)
    right = np.cross(up, t)
    return Frame(right=right, up=up, toward=t, rule="; ".join(rules))


def _default_up(sample: np.ndarray, is_mesh: bool, rules: list) -> np.ndarray:
    """+z for a scan; for a mesh the file axis closest to its longest principal axis (rule appended to ``rules``)."""
    if not is_mesh:
        rules.append("up = +z (scan)")
        return np.array([0.0, 0.0, 1.0])
    _, vecs = np.linalg.eigh(sample.T @ sample)
    longest = vecs[:, 2]
    k = int(np.argmax(np.abs(longest)))
    rules.append(f"up = +{'xyz'[k]} (closest file axis to the longest principal axis)")
    return np.eye(3)[k]


#: A plane is the object's plane of symmetry where the mirrored points lie this much closer to the
#: object (90th percentile of the distances) than at the median plane and at the perpendicular one.
SYMMETRY_RATIO = 0.5
#: The side that carries this many times the relief of the opposite side is the front.
RELIEF_RATIO = 1.15


def symmetry_axis(sample: np.ndarray, up: np.ndarray, *, step: float = 2.0) -> np.ndarray | None:
    """The horizontal axis in the object's vertical plane of mirror symmetry, or None (none clear).

    Vertical planes through the centroid are tried every ``step`` degrees,
    then refined to a quarter degree about the best. Each plane mirrors a
    sample of the points; the 90th percentile of the mirrored points'
    distances to the object (a distance transform of its voxels, 1/128 of
    its size) is the plane's misfit. A face is symmetric about its sagittal
    plane; its front-to-back section is not. The best plane must fit
    ``SYMMETRY_RATIO`` times better than the median plane and than the plane
    perpendicular to it: a box is symmetric both ways and chooses nothing.
    A slab thinner than a fifth of its width, which mirrors onto itself, has
    no front by symmetry either. The axis snaps to a file axis within 5
    degrees. ``sample``: centred points.
    """
    from scipy import ndimage

    if len(sample) < 50:
        return None
    # distances to the object from a distance transform of its occupied voxels (128 along the longest
    # side): one transform serves every plane (a KD-tree query from a mirrored point far from the surface
    # visits every leaf of the surface near it: seconds per plane on 400k points)
    lo = sample.min(axis=0)
    cell = float(np.ptp(sample, axis=0).max()) / 128.0 or 1.0
    dims = np.floor(np.ptp(sample, axis=0) / cell).astype(np.int64) + 3
    occupied = np.zeros(tuple(dims), dtype=bool)
    occupied[tuple((np.floor((sample - lo) / cell).astype(np.int64) + 1).T)] = True
    distance = ndimage.distance_transform_edt(~occupied) * cell
    far = float(distance.max())
    probe = sample[:: max(1, len(sample) // 4000)]
    e1 = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)

    def misfit(deg):
        t = np.radians(deg)
        n = np.cos(t) * e1 + np.sin(t) * e2
        side = probe @ n
        mirrored = probe - 2.0 * (side - side.mean())[:, None] * n
        k = np.floor((mirrored - lo) / cell).astype(np.int64) + 1
        inside = np.all((k >= 0) & (k < dims), axis=1)
        d = np.full(len(k), far)
        d[inside] = distance[tuple(k[inside].T)]
        # the 90th percentile: a face's relief is a small part of a head, a median would not see it
        return float(np.quantile(d, 0.9))

    coarse = np.arange(0.0, 180.0, step)
    d = np.array([misfit(a) for a in coarse])
    fine = np.arange(coarse[d.argmin()] - step, coarse[d.argmin()] + step + 1e-9, 0.25)
    f = np.array([misfit(a) for a in fine])
    best = fine[f.argmin()]
    # a box or a cylinder is symmetric about perpendicular planes too: then symmetry does not choose
    if not f.min() < SYMMETRY_RATIO * min(np.median(d), misfit(best + 90.0)):
        return None
    t = np.radians(best)
    normal = np.cos(t) * e1 + np.sin(t) * e2
    axis = np.cross(up, normal)
    if np.ptp(probe @ normal) < 0.2 * np.ptp(probe @ axis):  # a thin slab mirrors onto itself: no front
        return None
    for k in range(3):  # a file axis within 5 degrees: the object was modelled along it
        e = np.eye(3)[k]
        if abs(e @ up) < 0.5 and abs(axis @ e) > np.cos(np.radians(5.0)):
            axis = np.sign(axis @ e) * (e - (e @ up) * up)
            break
    return axis / np.linalg.norm(axis)


def _relief_sign(axis: np.ndarray, normals, relief, rules: list) -> float | None:
    """+1 or -1: the side of ``axis`` the most relief faces (cosine-weighted), or None where it does not tell."""
    if normals is None or relief is None or not relief.any():
        return None
    n = np.ascontiguousarray(normals[relief], dtype=np.float64)
    n = n[np.isfinite(n).all(axis=1)]
    proj = n @ axis
    ahead, behind = np.maximum(proj, 0.0).sum(), np.maximum(-proj, 0.0).sum()
    if max(ahead, behind) > RELIEF_RATIO * min(ahead, behind) and len(n) >= 50:
        rules.append(f"facing the side with the most relief ({max(ahead, behind) / (ahead + behind):.0%} of it)")
        return 1.0 if ahead > behind else -1.0
    return None


def _default_front(sample: np.ndarray, up: np.ndarray, normals, spacing, rules: list) -> np.ndarray:
    """Of the two horizontal axes of the plan, the one whose view shows the larger silhouette, signed."""
    a1, a2 = _plan_axes(sample, up, rules)
    cell = spacing if spacing and spacing > 0 else float(np.ptp(sample, axis=0).max()) / 300
    cell = max(cell, float(np.ptp(sample, axis=0).max()) / 1500)

    def area(d):
        h = np.cross(up, d)
        return _occupied_area(np.c_[sample @ h, sample @ up], cell)

    cand = a2 if area(a2) >= area(a1) else a1
    return _front_sign(cand, up, normals, rules) * cand


def _plan_axes(sample: np.ndarray, up: np.ndarray, rules: list) -> tuple[np.ndarray, np.ndarray]:
    """The principal axes of the plan (perpendicular to ``up``), the largest extent first.

    The file's axes when the plan is near-square."""
    # principal axes of the plan, in a basis (e1, e2) of the plane perpendicular to up
    e1 = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)
    plan = np.c_[sample @ e1, sample @ e2]
    w, vec = np.linalg.eigh(plan.T @ plan)
    if w[1] <= 1.1 * w[0]:  # a near-square plan has no telling principal axes: use the file's
        axes = [np.eye(3)[k] for k in range(3) if abs(np.eye(3)[k] @ up) < 0.5]
        a1, a2 = axes[0] - (axes[0] @ up) * up, axes[1] - (axes[1] @ up) * up
        a1, a2 = a1 / np.linalg.norm(a1), a2 / np.linalg.norm(a2)
        rules.append("plan axes = the file's (near-square plan)")
        return a1, a2
    a1 = vec[1, 1] * e2 + vec[0, 1] * e1  # largest horizontal extent
    a2 = np.cross(up, a1)  # the other horizontal axis: looking along it sees a1 in full
    return a1, a2


def _front_sign(cand: np.ndarray, up: np.ndarray, normals, rules: list) -> float:
    """+1 or -1: the side most of the surface faces, or when balanced (a closed surface) the file's front."""
    if normals is not None:
        n = np.ascontiguousarray(normals, dtype=np.float64)
        finite = np.isfinite(n).all(axis=1)
        if not finite.all():
            n = n[finite]
        if len(n):
            proj = n @ cand
            if abs(proj.sum()) > 0.05 * np.abs(proj).sum():
                rules.append("front = the side most of the surface faces")
                return float(np.sign(proj.sum()))
    # balanced: face the file's conventional front, else its +x
    ref = np.array([0.0, -1.0, 0.0]) if abs(up[2]) >= abs(up[1]) else np.array([0.0, 0.0, 1.0])
    if abs(cand @ ref) < 0.2:
        ref = np.array([1.0, 0.0, 0.0]) if abs(cand[0]) >= 0.2 else np.cross(up, ref)
    rules.append(f"front = largest silhouette, sign facing {_axis_name(ref)}")
    return 1.0 if cand @ ref >= 0 else -1.0
