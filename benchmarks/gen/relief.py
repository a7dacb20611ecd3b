"""Carved reliefs and smooth surfaces: parametric surfaces with exact normals and exact creases.

A surface is a map P(s, t) over a rectangle of parameters: a base (plane,
open cylinder, sphere, torus) displaced into the material along its normal
by a height h(s, t).  For a relief, h is a sum of grooves, each a profile
g(u) of the signed distance u from its centre curve; a smooth surface has
no grooves, or a gentle undulation that turns by far less than a crease.

Samples are uniform by area (uniform parameters accepted with probability
|P_s x P_t| / max), their normals the exact unit P_s x P_t, turned to the
outward side of the base.  The partial derivatives are central differences
of the analytic map (exact but where a sample falls within 1e-6 of a
crease, which no sample does in practice).  The truth curves are the
profile's creases mapped through P at their exact offset u, and the
patch's own border the images of the parameter rectangle's open sides.

Profiles (a = half-width, d = depth; d < 0 is a raised band):

- ``"V"``: g = d (1 - |u| / a); creases at u = 0 and u = +-a;
- ``"U"``: a flat bottom and walls a / 2 wide; creases at +-a and +-a / 2;
- ``"round"``: a circular arc; creases at +-a only (its bottom is smooth).

A crease is truth when the surface turns there by at least ``sharp_angle``
(30 deg, as the sharp edges of the CAD parts): a groove shallow against its
width turns by a few degrees at its rim and is soft relief, not a crease.
Rims are convex for a carved groove (d > 0) and concave for a raised band.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gen.surface import CONCAVE, CONVEX, NONE, Surface, curve_distance

PROFILES = ("V", "U", "round")
RELIEF_BASES = ("plane", "cylinder", "sphere")
SMOOTH_SHAPES = ("sphere", "cylinder", "torus", "undulation")


@dataclass(frozen=True)
class Groove:
    """One groove: its coordinate u (a function of the parameters), profile, half-width, depth."""

    coord: object  # (s, t) -> u, vectorised
    profile: str
    a: float
    d: float
    #: the crease loci: u-offset -> a parameter curve t -> (s, t) (vectorised), sampled on ``span``
    locus: object
    span: tuple


def profile_height(profile: str, u: np.ndarray, a: float, d: float) -> np.ndarray:
    """g(u) of a groove: its depth into the material at signed distance u from its centre."""
    x = np.abs(u)
    inside = x < a
    if profile == "V":
        g = d * (1 - x / a)
    elif profile == "U":
        g = d * np.clip((a - x) / (a / 2), 0.0, 1.0)
    elif profile == "round":
        rho = (a * a + d * d) / (2 * abs(d))
        g = np.sign(d) * (np.sqrt(np.maximum(rho * rho - x * x, 0.0)) - (rho - abs(d)))
    else:
        raise ValueError(f"profile {profile!r}")
    return np.where(inside, g, 0.0)


def creases(profile: str, a: float, d: float) -> list:
    """(offset u, turning angle in degrees, kind) of each crease of a profile."""
    rim = CONVEX if d > 0 else CONCAVE
    inner = CONCAVE if d > 0 else CONVEX
    if profile == "V":
        slope = np.degrees(np.arctan(abs(d) / a))
        return [(-a, slope, rim), (a, slope, rim), (0.0, 2 * slope, inner)]
    if profile == "U":
        slope = np.degrees(np.arctan(abs(d) / (a / 2)))
        return [(-a, slope, rim), (a, slope, rim), (-a / 2, slope, inner), (a / 2, slope, inner)]
    rho = (a * a + d * d) / (2 * abs(d))
    angle = np.degrees(np.arcsin(min(a / rho, 1.0)))
    return [(-a, angle, rim), (a, angle, rim)]


class Parametric:
    """A base surface: ``base(s, t) -> (S, N)`` on [s0, s1] x [t0, t1], periodic in s and/or t."""

    def __init__(self, base, s_range, t_range, periodic=(False, False), grooves=(), height=None):
        self.base, self.s_range, self.t_range, self.periodic = base, s_range, t_range, periodic
        self.grooves = list(grooves)
        self.height = height  # an extra smooth height (s, t) -> h

    def h(self, s, t):
        out = np.zeros(np.shape(s))
        for g in self.grooves:
            out = out + profile_height(g.profile, g.coord(s, t), g.a, g.d)
        if self.height is not None:
            out = out + self.height(s, t)
        return out

    def P(self, s, t):
        S, N = self.base(s, t)
        return S - self.h(s, t)[:, None] * N

    def frame(self, s, t, eps=1e-6):
        """Points, unit normals (outward, as the base's) and area elements at (s, t)."""
        ds = eps * (self.s_range[1] - self.s_range[0])
        dt = eps * (self.t_range[1] - self.t_range[0])
        Ps = (self.P(s + ds, t) - self.P(s - ds, t)) / (2 * ds)
        Pt = (self.P(s, t + dt) - self.P(s, t - dt)) / (2 * dt)
        c = np.cross(Ps, Pt)
        area = np.linalg.norm(c, axis=1)
        n = c / np.maximum(area, 1e-300)[:, None]
        _, N = self.base(s, t)
        n[np.einsum("ij,ij->i", n, N) < 0] *= -1
        return self.P(s, t), n, area

    def sample(self, n: int, rng: np.random.Generator):
        """``n`` points uniform by area, their normals, and the surface's area (Monte Carlo, 0.5 %)."""
        (s0, s1), (t0, t1) = self.s_range, self.t_range
        probe_s, probe_t = rng.uniform(s0, s1, 20000), rng.uniform(t0, t1, 20000)
        top = 1.05 * self.frame(probe_s, probe_t)[2].max()
        pts, nrm, total, drawn = [], [], 0, 0
        while total < n:
            m = int(1.3 * (n - total) * top / max(np.mean(self.frame(probe_s[:2000], probe_t[:2000])[2]), 1e-300)) + 64
            s, t = rng.uniform(s0, s1, m), rng.uniform(t0, t1, m)
            p, q, a = self.frame(s, t)
            keep = rng.random(m) * top < a
            pts.append(p[keep])
            nrm.append(q[keep])
            total += int(keep.sum())
            drawn += m
        pts, nrm = np.concatenate(pts)[:n], np.concatenate(nrm)[:n]
        area = float(np.mean(self.frame(probe_s, probe_t)[2]) * (s1 - s0) * (t1 - t0))
        return pts, nrm, area

    def curve(self, s, t):
        return self.P(np.asarray(s, float), np.asarray(t, float))

    def truth_curves(self, sharp_angle: float, step: float) -> tuple[list, list]:
        """The crease curves at least ``sharp_angle`` (polyline, kind), and the angles of all creases."""
        out, angles = [], []
        for g in self.grooves:
            for u, angle, kind in creases(g.profile, g.a, g.d):
                angles.append(float(angle))
                if angle < sharp_angle:
                    continue
                for piece in g.locus(u, step):
                    out.append((self.curve(*piece), kind))
        return out, angles

    def border_curves(self, step: float) -> list:
        """The images of the parameter rectangle's open sides."""
        (s0, s1), (t0, t1) = self.s_range, self.t_range
        out = []
        if not self.periodic[1]:
            s = np.linspace(s0, s1, 4000)
            out += [(self.curve(s, np.full_like(s, t0)), NONE), (self.curve(s, np.full_like(s, t1)), NONE)]
        if not self.periodic[0]:
            t = np.linspace(t0, t1, 4000)
            out += [(self.curve(np.full_like(t, s0), t), NONE), (self.curve(np.full_like(t, s1), t), NONE)]
        return out


# ---------------------------------------------------------------- bases


def _plane(L):
    def base(s, t):
        S = np.stack([s, t, np.zeros_like(s)], axis=1)
        return S, np.broadcast_to(np.array([0.0, 0.0, 1.0]), S.shape)
    return base


def _cylinder(R):
    def base(s, t):  # s = angle, t = height
        N = np.stack([np.cos(s), np.sin(s), np.zeros_like(s)], axis=1)
        return R * N + np.outer(t, [0.0, 0.0, 1.0]), N
    return base


def _sphere(R):
    def base(s, t):  # s = longitude, t = latitude
        N = np.stack([np.cos(t) * np.cos(s), np.cos(t) * np.sin(s), np.sin(t)], axis=1)
        return R * N, N
    return base


def _torus(R, r):
    def base(s, t):
        N = np.stack([np.cos(t) * np.cos(s), np.cos(t) * np.sin(s), np.sin(t)], axis=1)
        C = R * np.stack([np.cos(s), np.sin(s), np.zeros_like(s)], axis=1)
        return C + r * N, N
    return base


def _rotation(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


# ---------------------------------------------------------------- grooves on each base


def _groove_sizes(rng, count, profile):
    """Half-widths (widths 2-10 spacings) and depths (0.5-5), log-uniform, carved or (one in four) raised.

    A round groove is at most a half disc (depth <= half-width), else it is no height field.
    """
    a = np.exp(rng.uniform(np.log(2), np.log(10), count)) / 2
    d = np.exp(rng.uniform(np.log(0.5), np.log(5), count)) * np.where(rng.random(count) < 0.25, -1, 1)
    if profile == "round":
        d = np.sign(d) * np.minimum(np.abs(d), a)
    return a, d


def _plane_grooves(rng, L, profile):
    """Parallel straight grooves at a random angle, or concentric circles, kept apart and inside the patch."""
    count = int(rng.integers(1, 5))
    a, d = _groove_sizes(rng, count, profile)
    gap = 2 * a.max() + 6
    grooves = []
    if rng.random() < 0.5:
        phi = rng.uniform(0, np.pi)
        m = np.array([np.cos(phi), np.sin(phi)])
        offsets = (np.arange(count) - (count - 1) / 2) * gap + rng.uniform(-2, 2)
        for k in range(count):
            c = offsets[k]

            def coord(s, t, c=c, m=m):
                return (s - L / 2) * m[0] + (t - L / 2) * m[1] - c

            def locus(u, step, c=c, m=m):
                # the line (s, t) = centre + (c + u) m + v m_perp, clipped to the patch
                v = np.arange(-L, L, step / 4)
                s = L / 2 + (c + u) * m[0] - v * m[1]
                t = L / 2 + (c + u) * m[1] + v * m[0]
                ok = (s >= 0) & (s <= L) & (t >= 0) & (t <= L)
                return [(s[ok], t[ok])] if ok.sum() > 1 else []

            grooves.append(Groove(coord, profile, float(a[k]), float(d[k]), locus, (0, L)))
    else:
        cx, cy = L / 2 + rng.uniform(-0.1, 0.1, 2) * L
        radii = L * 0.12 + np.arange(count) * gap
        for k in range(count):
            rho = radii[k]

            def coord(s, t, rho=rho, cx=cx, cy=cy):
                return np.hypot(s - cx, t - cy) - rho

            def locus(u, step, rho=rho, cx=cx, cy=cy):
                R = rho + u
                th = np.linspace(0, 2 * np.pi, max(int(2 * np.pi * R / (step / 4)), 16))
                s, t = cx + R * np.cos(th), cy + R * np.sin(th)
                ok = (s >= 0) & (s <= L) & (t >= 0) & (t <= L)
                return [(s[ok], t[ok])] if ok.sum() > 1 else []

            grooves.append(Groove(coord, profile, float(a[k]), float(d[k]), locus, (0, L)))
    return grooves


def _cylinder_grooves(rng, R, H, profile):
    """Rings round the axis, or grooves along it."""
    count = int(rng.integers(1, 5))
    a, d = _groove_sizes(rng, count, profile)
    gap = 2 * a.max() + 6
    grooves = []
    if rng.random() < 0.5:
        z = H / 2 + (np.arange(count) - (count - 1) / 2) * gap
        for k in range(count):
            def coord(s, t, z0=z[k]):
                return t - z0

            def locus(u, step, z0=z[k]):
                s = np.linspace(0, 2 * np.pi, max(int(2 * np.pi * R / (step / 4)), 16))
                return [(s, np.full_like(s, z0 + u))]

            grooves.append(Groove(coord, profile, float(a[k]), float(d[k]), locus, (0, H)))
    else:
        th = rng.uniform(0, 2 * np.pi) + np.arange(count) * max(gap / R, 2 * np.pi / max(count, 1) * 0.5)
        for k in range(count):
            def coord(s, t, t0=th[k]):
                return R * (np.mod(s - t0 + np.pi, 2 * np.pi) - np.pi)

            def locus(u, step, t0=th[k]):
                t = np.linspace(0, H, max(int(H / (step / 4)), 16))
                return [(np.full_like(t, np.mod(t0 + u / R, 2 * np.pi)), t)]

            grooves.append(Groove(coord, profile, float(a[k]), float(d[k]), locus, (0, H)))
    return grooves


def _sphere_grooves(rng, R, profile, rot):
    """Small circles round one random axis (in the sphere's rotated frame)."""
    count = int(rng.integers(1, 4))
    a, d = _groove_sizes(rng, count, profile)
    gap = (2 * a.max() + 6) / R
    alphas = np.pi / 2 + (np.arange(count) - (count - 1) / 2) * gap + rng.uniform(-0.3, 0.3)
    axis = rot[:, 2]
    grooves = []
    for k in range(count):
        def coord(s, t, al=alphas[k]):
            N = _sphere(1.0)(s, t)[1]
            return R * (np.arccos(np.clip(N @ axis, -1, 1)) - al)

        def locus(u, step, al=alphas[k]):
            ang = al + u / R
            phi = np.linspace(0, 2 * np.pi, max(int(2 * np.pi * R * np.sin(ang) / (step / 4)), 16))
            v = (np.cos(ang) * rot[:, 2][None, :] + np.sin(ang) * (np.cos(phi)[:, None] * rot[:, 0][None, :]
                                                                  + np.sin(phi)[:, None] * rot[:, 1][None, :]))
            return [(np.arctan2(v[:, 1], v[:, 0]), np.arcsin(np.clip(v[:, 2], -1, 1)))]

        grooves.append(Groove(coord, profile, float(a[k]), float(d[k]), locus, (0, 1)))
    return grooves


# ---------------------------------------------------------------- the families


def _finish(surf: Parametric, n: int, rng, family: str, variant: str, sharp_angle: float, info: dict) -> Surface:
    pts, nrm, area = surf.sample(n, rng)
    spacing = float(np.sqrt(area / n))
    curves, angles = surf.truth_curves(sharp_angle, spacing)
    dist, kind = curve_distance(pts, curves, spacing / 8)
    borders = surf.border_curves(spacing)
    border = curve_distance(pts, borders, spacing / 8)[0] if borders else None
    info = dict(info, area=area, spacing=spacing, grooves=len(surf.grooves),
                crease_angles=[round(a, 2) for a in angles],
                sharp_creases=int(sum(a >= sharp_angle for a in angles)),
                band_share_1=float(np.mean(dist <= spacing)))
    return Surface(pts, nrm, dist, kind, area, family, variant, info, border)


def relief_surface(rng: np.random.Generator, variant: str, n: int, *, sharp_angle: float = 30.0) -> Surface:
    """A carved relief: ``variant`` = "<base>-<profile>", e.g. "plane-V", "cylinder-round", "sphere-U".

    Sizes are in spacings of the ``n`` samples (1 = the mean spacing on the
    flat), so the grooves are 2-10 spacings wide and 0.5-5 deep, and the
    whole is scaled by a random unit (1e-3 to 1e3) afterwards.
    """
    base, profile = variant.split("-")
    unit = 10.0 ** rng.uniform(-3, 3)
    if base == "plane":
        L = float(np.sqrt(n))
        surf = Parametric(_plane(L), (0.0, L), (0.0, L), grooves=[])
        surf.grooves = _plane_grooves(rng, L, profile)
        info = {"size": L}
    elif base == "cylinder":
        R = float(np.sqrt(n / (2 * np.pi * 1.5)))
        H = 1.5 * R
        surf = Parametric(_cylinder(R), (0.0, 2 * np.pi), (0.0, H), periodic=(True, False))
        surf.grooves = _cylinder_grooves(rng, R, H, profile)
        info = {"radius": R, "height": H}
    elif base == "sphere":
        R = float(np.sqrt(n / (4 * np.pi)))
        rot = _rotation(rng)
        surf = Parametric(_sphere(R), (-np.pi, np.pi), (-np.pi / 2, np.pi / 2), periodic=(True, True))
        surf.grooves = _sphere_grooves(rng, R, profile, rot)
        info = {"radius": R}
    else:
        raise ValueError(f"relief base {base!r}")
    out = _finish(surf, n, rng, "relief", variant, sharp_angle, dict(info, unit=unit))
    return _scaled(out, unit)


def smooth_surface(rng: np.random.Generator, variant: str, n: int) -> Surface:
    """A smooth surface with no crease: a sphere, an open cylinder, a torus or a gentle undulation."""
    unit = 10.0 ** rng.uniform(-3, 3)
    if variant == "sphere":
        R = float(np.sqrt(n / (4 * np.pi)))
        surf, info = Parametric(_sphere(R), (-np.pi, np.pi), (-np.pi / 2, np.pi / 2), periodic=(True, True)), \
            {"radius": R}
    elif variant == "cylinder":
        R = float(np.sqrt(n / (2 * np.pi * 1.5)) * rng.uniform(0.6, 1.0))
        H = n / (2 * np.pi * R)
        surf, info = Parametric(_cylinder(R), (0.0, 2 * np.pi), (0.0, H), periodic=(True, False)), \
            {"radius": R, "height": H}
    elif variant == "torus":
        ratio = rng.uniform(2.0, 4.0)
        r = float(np.sqrt(n / (4 * np.pi ** 2 * ratio)))
        surf, info = Parametric(_torus(ratio * r, r), (0.0, 2 * np.pi), (0.0, 2 * np.pi), periodic=(True, True)), \
            {"R": ratio * r, "r": r}
    elif variant == "undulation":
        L = float(np.sqrt(n))
        waves = [(rng.uniform(0.3, 0.6) * L, rng.uniform(0, np.pi), rng.uniform(0, 2 * np.pi)) for _ in range(3)]
        # amplitude 1-2.5 % of the wavelength: the three waves together slope by at most 25 deg and bend
        # with a radius of at least lambda / (4 pi^2 3 amp) = 10 spacings (4 radii of 16 neighbours)
        amp = rng.uniform(0.01, 0.025)

        def height(s, t):
            return sum(amp * lam * np.sin(2 * np.pi * (s * np.cos(phi) + t * np.sin(phi)) / lam + ph)
                       for lam, phi, ph in waves)

        surf, info = Parametric(_plane(L), (0.0, L), (0.0, L), height=height), {"size": L, "amplitude": amp}
    else:
        raise ValueError(f"smooth shape {variant!r}")
    out = _finish(surf, n, rng, "smooth", variant, 30.0, dict(info, unit=unit))
    return _scaled(out, unit)


def _scaled(s: Surface, unit: float) -> Surface:
    s.points = s.points * unit
    s.edge_dist = s.edge_dist * unit
    s.area = s.area * unit * unit
    if s.border_dist is not None:
        s.border_dist = s.border_dist * unit
    s.info["spacing"] *= unit
    s.info["area"] *= unit * unit
    return s
