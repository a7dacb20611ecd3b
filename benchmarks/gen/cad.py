"""Random B-rep parts (build123d on OCP), sampled with their exact sharp edges.

A part is built from primitives with build123d, its faces are sampled
uniformly by area (a fine tessellation picks the triangles; the face's own
surface, evaluated at the interpolated surface parameters, gives the exact
point and outward normal), and every B-rep edge whose two faces meet at more
than ``sharp_angle`` degrees is a truth curve, convex or concave.

Variants
--------
mixed
    Unions and differences of 2-5 boxes, cylinders, cones and prisms, with
    through and blind holes; fillets and chamfers on about half of them.
plate
    A thin plate (1.5-4 spacings thick), maybe with holes.
ribs
    A block or a thin-walled box with 2-6 thin walls (1.5-4 spacings).
smooth
    Rounded parts whose sharp-edge band (1 spacing) holds under 1 % of the
    points.
sharp
    Many small features (boss grids, steps, toothed rings): the band holds
    over 15 % of the points.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .surface import CONCAVE, CONVEX, Surface, curve_distance, sample_triangles

VARIANTS = ("mixed", "plate", "ribs", "smooth", "sharp")

#: Builds tried per part before giving up (each retry takes the next draws of the rng).
MAX_TRIES = 12


@functools.lru_cache(maxsize=1)
def _ocp():
    """The build123d / OCP names used here (imported lazily: the CAD extra is optional)."""
    import build123d as bd
    from OCP.BRep import BRep_Tool
    from OCP.BRepAdaptor import (
        BRepAdaptor_Curve,
        BRepAdaptor_Curve2d,
        BRepAdaptor_Surface,
    )
    from OCP.BRepGProp import BRepGProp
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.BRepTools import BRepTools
    from OCP.collections import (
        IndexedDataMap_TopoDS_Shape_List_TopoDS_Shape_TopTools_ShapeMapHasher,
        IndexedMap_TopoDS_Shape_TopTools_ShapeMapHasher,
    )
    from OCP.GCPnts import GCPnts_AbscissaPoint
    from OCP.GeomAbs import (
        GeomAbs_Cone,
        GeomAbs_Cylinder,
        GeomAbs_Line,
        GeomAbs_Plane,
        GeomAbs_Sphere,
        GeomAbs_Torus,
    )
    from OCP.gp import gp_Pnt, gp_Pnt2d, gp_Vec
    from OCP.GProp import GProp_GProps
    from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE, TopAbs_REVERSED
    from OCP.TopExp import TopExp, TopExp_Explorer
    from OCP.TopLoc import TopLoc_Location
    from OCP.TopoDS import TopoDS

    return dict(bd=bd, BRep_Tool=BRep_Tool, BRepAdaptor_Curve=BRepAdaptor_Curve,
                BRepAdaptor_Curve2d=BRepAdaptor_Curve2d,
                BRepAdaptor_Surface=BRepAdaptor_Surface, BRepMesh_IncrementalMesh=BRepMesh_IncrementalMesh,
                BRepTools=BRepTools, BRepGProp=BRepGProp, GProp_GProps=GProp_GProps,
                GCPnts_AbscissaPoint=GCPnts_AbscissaPoint, GeomAbs_Line=GeomAbs_Line,
                GeomAbs_Plane=GeomAbs_Plane, GeomAbs_Cylinder=GeomAbs_Cylinder, GeomAbs_Cone=GeomAbs_Cone,
                GeomAbs_Sphere=GeomAbs_Sphere, GeomAbs_Torus=GeomAbs_Torus, gp_Pnt=gp_Pnt, gp_Pnt2d=gp_Pnt2d,
                gp_Vec=gp_Vec,
                TopAbs_EDGE=TopAbs_EDGE, TopAbs_FACE=TopAbs_FACE, TopAbs_REVERSED=TopAbs_REVERSED,
                TopExp=TopExp, TopExp_Explorer=TopExp_Explorer, TopLoc_Location=TopLoc_Location,
                TopoDS=TopoDS, IndexedDataMap=IndexedDataMap_TopoDS_Shape_List_TopoDS_Shape_TopTools_ShapeMapHasher,
                IndexedMap=IndexedMap_TopoDS_Shape_TopTools_ShapeMapHasher)


# --------------------------------------------------------------------------- sampling


class _FaceEval:
    """Exact point and outward unit normal of one B-rep face at surface parameters.

    Planes, cylinders, cones, spheres and tori are evaluated in numpy (checked
    against OCP once per face); other surfaces point by point through OCP.
    """

    def __init__(self, face, O):
        self.ad = ad = O["BRepAdaptor_Surface"](face)
        self.flip = face.Orientation() == O["TopAbs_REVERSED"]
        self.kind = kind = ad.GetType()
        self.plane = kind == O["GeomAbs_Plane"]
        self._p, self._du, self._dv = O["gp_Pnt"](), O["gp_Vec"](), O["gp_Vec"]()
        self.analytic = None
        if self.plane:
            self.plane_normal = self.normal(0.0, 0.0)
        try:
            if kind == O["GeomAbs_Cylinder"]:
                g = ad.Cylinder()
                self.analytic = ("cylinder", self._frame(g.Position()), (g.Radius(),))
            elif kind == O["GeomAbs_Cone"]:
                g = ad.Cone()
                self.analytic = ("cone", self._frame(g.Position()), (g.RefRadius(), g.SemiAngle()))
            elif kind == O["GeomAbs_Sphere"]:
                g = ad.Sphere()
                self.analytic = ("sphere", self._frame(g.Position()), (g.Radius(),))
            elif kind == O["GeomAbs_Torus"]:
                g = ad.Torus()
                self.analytic = ("torus", self._frame(g.Position()), (g.MajorRadius(), g.MinorRadius()))
        except Exception:  # noqa: BLE001 - any OCP failure: evaluate point by point
            self.analytic = None
        if self.analytic is not None:
            u = 0.37 * ad.FirstUParameter() + 0.63 * ad.LastUParameter()
            v = 0.41 * ad.FirstVParameter() + 0.59 * ad.LastVParameter()
            if not (np.isfinite(u) and np.isfinite(v)):
                u, v = 0.3, 0.7
            p, q = self.eval(u, v)
            pv, qv = self.eval_many(np.array([[u, v]]))
            scale = 1.0 + float(np.abs(p).max())
            if np.abs(pv[0] - p).max() > 1e-9 * scale or np.abs(qv[0] - q).max() > 1e-9:
                self.analytic = None

    @staticmethod
    def _frame(ax3):
        return tuple(np.array(a) for a in (ax3.Location().Coord(), ax3.XDirection().Coord(),
                                           ax3.YDirection().Coord(), ax3.Direction().Coord()))

    def eval(self, u: float, v: float) -> tuple[np.ndarray, np.ndarray]:
        """Point and outward normal at (u, v) through OCP; the normal is 0 where degenerate."""
        self.ad.D1(u, v, self._p, self._du, self._dv)
        nx, ny, nz = self._du.Crossed(self._dv).Coord()
        ln = math.sqrt(nx * nx + ny * ny + nz * nz)
        p = np.array(self._p.Coord())
        if ln < 1e-300:
            return p, np.zeros(3)
        ln = -ln if self.flip else ln
        return p, np.array((nx / ln, ny / ln, nz / ln))

    def normal(self, u: float, v: float) -> np.ndarray:
        return self.eval(u, v)[1]

    def eval_many(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points and outward normals at many (u, v); OCP point by point unless analytic."""
        if self.analytic is None:
            out = [self.eval(a, b) for a, b in uv]
            return np.array([o[0] for o in out]).reshape(-1, 3), np.array([o[1] for o in out]).reshape(-1, 3)
        name, (o, x, y, z), par = self.analytic
        u, v = uv[:, 0:1], uv[:, 1:2]
        radial = np.cos(u) * x + np.sin(u) * y
        tang = -np.sin(u) * x + np.cos(u) * y
        if name == "cylinder":
            (r,) = par
            p, du, dv = o + r * radial + v * z, r * tang, np.broadcast_to(z, radial.shape)
        elif name == "cone":
            r, a = par
            rr = r + v * math.sin(a)
            p = o + rr * radial + v * math.cos(a) * z
            du, dv = rr * tang, math.sin(a) * radial + math.cos(a) * z
        elif name == "sphere":
            (r,) = par
            p = o + r * np.cos(v) * radial + r * np.sin(v) * z
            du, dv = r * np.cos(v) * tang, r * (-np.sin(v) * radial + np.cos(v) * z)
        else:
            big, r = par
            rr = big + r * np.cos(v)
            p = o + rr * radial + r * np.sin(v) * z
            du, dv = rr * tang, r * (-np.sin(v) * radial + np.cos(v) * z)
        nrm = np.cross(du, dv)
        ln = np.linalg.norm(nrm, axis=1, keepdims=True)
        ok = ln[:, 0] > 1e-300
        nrm[ok] /= ln[ok]
        nrm[~ok] = 0.0
        return p, (-nrm if self.flip else nrm)


def _faces(shape, O) -> list:
    """The faces of ``shape`` in exploration order (stable for a given shape), oriented."""
    out, exp = [], O["TopExp_Explorer"](shape, O["TopAbs_FACE"])
    while exp.More():
        out.append(O["TopoDS"].Face(exp.Current()))
        exp.Next()
    return out


def _mesh(shape, faces, O, deflection: float):
    """Triangles of every face: vertices, their (u, v), triangles and the face of each triangle."""
    O["BRepTools"].Clean_s(shape)
    O["BRepMesh_IncrementalMesh"](shape, deflection, False, 0.25, False)
    verts, uvs, tris, owner = [], [], [], []
    base = 0
    for k, f in enumerate(faces):
        loc = O["TopLoc_Location"]()
        tri = O["BRep_Tool"].Triangulation_s(f, loc)
        if tri is None or tri.NbTriangles() == 0:
            continue
        trsf = loc.Transformation()
        m = tri.NbNodes()
        xyz = np.array([tri.Node(i).Transformed(trsf).Coord() for i in range(1, m + 1)])
        uv = np.array([tri.UVNode(i).Coord() for i in range(1, m + 1)])
        t = np.array([tri.Triangle(i).Get() for i in range(1, tri.NbTriangles() + 1)], np.int64) - 1
        verts.append(xyz)
        uvs.append(uv)
        tris.append(t + base)
        owner.append(np.full(len(t), k))
        base += m
    return np.concatenate(verts), np.concatenate(uvs), np.concatenate(tris), np.concatenate(owner)


def _sample(shape, faces, evals, n: int, rng: np.random.Generator, deflection: float):
    """``n`` points uniform by area on the faces, exact (on the surface) with outward normals.

    Each face gets a multinomial share of the points by its exact area; within
    a face they are uniform on its triangles, then put on the exact surface
    through the triangles' interpolated (u, v).
    """
    O = _ocp()
    V, UV, T, owner = _mesh(shape, faces, O, deflection)
    exact = np.zeros(len(faces))
    for k in np.unique(owner):
        props = O["GProp_GProps"]()
        O["BRepGProp"].SurfaceProperties_s(faces[k], props)
        exact[k] = props.Mass()
    counts = rng.multinomial(n, exact / exact.sum())
    pts, tri, bary = np.empty((n, 3)), np.empty(n, np.int64), np.empty((n, 3))
    order = np.argsort(owner, kind="stable")
    starts = np.searchsorted(owner[order], np.arange(len(faces) + 1))
    at = 0
    for k in np.flatnonzero(counts):
        mine = order[starts[k]:starts[k + 1]]
        c = counts[k]
        p, t, b = sample_triangles(V, T[mine], c, rng)
        pts[at:at + c], tri[at:at + c], bary[at:at + c] = p, mine[t], b
        at += c
    fid = owner[tri]
    uv = np.einsum("nk,nkd->nd", bary, UV[T[tri]])
    nrm = np.empty((n, 3))
    for k in np.unique(fid):
        sel = np.flatnonzero(fid == k)
        ev = evals[k]
        if ev.plane:  # the triangles lie on the plane
            nrm[sel] = ev.plane_normal
            continue
        p, q = ev.eval_many(uv[sel])
        bad = ~q.any(axis=1)
        if bad.any():  # a pole or an apex: step towards the triangle's centre
            c = UV[T[tri[sel[bad]]]].mean(axis=1)
            p[bad], q[bad] = ev.eval_many(0.999 * uv[sel[bad]] + 0.001 * c)
        pts[sel], nrm[sel] = p, q
    return pts, nrm


# --------------------------------------------------------------------------- truth curves


def _edge_faces(shape, faces, O) -> list:
    """(edge, [(face index, edge oriented in that face)]) of every edge of ``shape``, in a stable order."""
    fmap = O["IndexedMap"]()
    for f in faces:
        fmap.Add(f)
    m = O["IndexedDataMap"]()
    O["TopExp"].MapShapesAndAncestors_s(shape, O["TopAbs_EDGE"], O["TopAbs_FACE"], m)
    uses = [[] for _ in range(m.Extent())]
    for k, f in enumerate(faces):  # each face's edges once, as oriented in the face
        exp = O["TopExp_Explorer"](f, O["TopAbs_EDGE"])
        while exp.More():
            e = exp.Current()
            i = m.FindIndex(e) - 1
            if i >= 0 and not any(kk == k for kk, _ in uses[i]):
                uses[i].append((k, O["TopoDS"].Edge(e)))
            exp.Next()
    return [(O["TopoDS"].Edge(m.FindKey(i + 1)), uses[i]) for i in range(m.Extent())]


def _classify_edge(edge, e1, f1, f2, ev1, ev2, O, m: int = 5):
    """Median dihedral angle (degrees) of ``edge`` between two faces, and whether it is convex.

    Convex: with t1 the direction inside face 1 away from the edge, face 2's
    outward normal n2 has t1 . n2 < 0.  t1 = n1 x tangent, the tangent taken
    along the edge as oriented in face 1 (``e1``; a face lies left of its
    boundary seen from outside).
    """
    curve = O["BRepAdaptor_Curve"](edge)
    a, b = curve.FirstParameter(), curve.LastParameter()
    sign = -1.0 if e1.Orientation() == O["TopAbs_REVERSED"] else 1.0
    p, d = O["gp_Pnt"](), O["gp_Vec"]()
    if ev1.plane and ev2.plane and curve.GetType() == O["GeomAbs_Line"]:
        m = 1  # everything is constant along a straight edge between planes
    pc1 = None if ev1.plane else O["BRepAdaptor_Curve2d"](edge, f1)
    pc2 = None if ev2.plane else O["BRepAdaptor_Curve2d"](edge, f2)
    n1, n2, tan = [], [], []
    for t in a + (b - a) * (np.arange(m) + 0.5) / m:
        n1.append(ev1.plane_normal if pc1 is None else ev1.normal(*pc1.Value(t).Coord()))
        n2.append(ev2.plane_normal if pc2 is None else ev2.normal(*pc2.Value(t).Coord()))
        curve.D1(t, p, d)
        tan.append(d.Coord())
    n1, n2, tan = np.array(n1), np.array(n2), sign * np.array(tan)
    ok = n1.any(axis=1) & n2.any(axis=1)
    if not ok.any():
        return 0.0, True
    n1, n2, tan = n1[ok], n2[ok], tan[ok]
    angles = np.degrees(np.arccos(np.clip((n1 * n2).sum(axis=1), -1.0, 1.0)))
    t1 = n1[:, [1, 2, 0]] * tan[:, [2, 0, 1]] - n1[:, [2, 0, 1]] * tan[:, [1, 2, 0]]  # n1 x tangent
    convex = (t1 * n2).sum(axis=1) < 0.0
    angle = float(angles[0]) if len(angles) == 1 else float(np.median(angles))
    return angle, bool(2 * convex.sum() >= len(convex))


def _polyline(edge, step: float, O) -> np.ndarray:
    """Vertices of ``edge`` every ``step`` or finer (its two ends when straight)."""
    curve = O["BRepAdaptor_Curve"](edge)
    a, b = curve.FirstParameter(), curve.LastParameter()
    if curve.GetType() == O["GeomAbs_Line"]:
        ts = np.array([a, b])
    else:
        length = O["GCPnts_AbscissaPoint"].Length_s(curve)
        m = max(int(math.ceil(length / step)), 8)
        # fine in the parameter, then resampled to near-uniform arc length
        tt = np.linspace(a, b, 4 * m + 1)
        xyz = np.array([curve.Value(t).Coord() for t in tt])
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xyz, axis=0), axis=1))])
        ts = np.interp(np.linspace(0.0, s[-1], m + 1), s, tt)
    return np.array([curve.Value(t).Coord() for t in ts])


def _sharp_edges(shape, faces, evals, sharp_angle: float, step: float, O):
    """Truth curves: [(polyline, kind)], and counts of the edges looked at."""
    curves, stats = [], dict(edges=0, seams=0, smooth=0, free=0, convex=0, concave=0, length=0.0)
    BT = O["BRep_Tool"]
    for edge, fs in _edge_faces(shape, faces, O):
        if BT.Degenerated_s(edge):
            continue
        stats["edges"] += 1
        if len(fs) < 2:
            if fs and BT.IsClosed_s(edge, faces[fs[0][0]]):
                stats["seams"] += 1
            else:
                stats["free"] += 1
            continue
        (k1, e1), (k2, _) = fs[0], fs[1]
        angle, convex = _classify_edge(edge, e1, faces[k1], faces[k2], evals[k1], evals[k2], O)
        if angle <= sharp_angle:
            stats["smooth"] += 1
            continue
        poly = _polyline(edge, step, O)
        curves.append((poly, CONVEX if convex else CONCAVE))
        stats["convex" if convex else "concave"] += 1
        stats["length"] += float(np.linalg.norm(np.diff(poly, axis=0), axis=1).sum())
    return curves, stats


def _curve_distance(points: np.ndarray, curves: list, step: float):
    """:func:`gen.surface.curve_distance`, vectorised over segments (the same samples, the same result)."""
    segs = [(np.asarray(v, float), kind) for v, kind in curves if len(v) >= 2]
    if len(segs) < 64:
        return curve_distance(points, curves, step)
    a = np.concatenate([v[:-1] for v, _ in segs])
    b = np.concatenate([v[1:] for v, _ in segs])
    kinds = np.concatenate([np.full(len(v) - 1, k, np.int8) for v, k in segs])
    m = np.maximum(np.ceil(np.linalg.norm(b - a, axis=1) / step).astype(np.int64), 1)
    idx = np.repeat(np.arange(len(a)), m + 1)
    j = np.arange(len(idx)) - np.repeat(np.cumsum(m + 1) - (m + 1), m + 1)
    t = j * (1.0 / m[idx])  # as numpy's linspace(0, 1, m + 1)
    t[j == m[idx]] = 1.0
    samples = a[idx] + t[:, None] * (b[idx] - a[idx])
    from scipy.spatial import cKDTree

    d, i = cKDTree(samples).query(points, workers=-1)
    return d, kinds[idx][i]


# --------------------------------------------------------------------------- public


def surface_of(solid, rng: np.random.Generator, n: int, sharp_angle: float = 30.0, family: str = "cad",
               variant: str = "given", info: dict | None = None) -> Surface:
    """The :class:`Surface` of a build123d solid: ``n`` samples and its sharp edges.

    Parameters
    ----------
    solid : build123d Solid (or a Part holding one solid)
        A valid closed solid; its faces' orientation gives the outward side.
    rng : numpy Generator
        Draws the samples.
    n : int
        Number of samples.
    sharp_angle : float
        An edge is sharp when its faces' outward normals differ by more than
        this (degrees, median of 5 points along it); seams are never sharp.
    family, variant : str
        Stored on the surface.
    info : dict, optional
        Extra facts merged into ``Surface.info``.

    Returns
    -------
    Surface
    """
    O = _ocp()
    shape = solid.wrapped
    faces = _faces(shape, O)
    evals = [_FaceEval(f, O) for f in faces]
    area = float(solid.area)
    spacing = math.sqrt(area / n)
    bb = solid.bounding_box()
    diag = float(bb.diagonal)
    pts, nrm = _sample(shape, faces, evals, n, rng, deflection=0.01 * diag)
    curves, stats = _sharp_edges(shape, faces, evals, sharp_angle, 0.25 * spacing, O)
    dist, kind = _curve_distance(pts, curves, step=spacing / 8)
    out = dict(info or {})
    out.update(
        sharp_edges=stats["convex"] + stats["concave"], convex_edges=stats["convex"],
        concave_edges=stats["concave"], smooth_edges=stats["smooth"], seam_edges=stats["seams"],
        free_edges=stats["free"], sharp_length=stats["length"], area=area, spacing=spacing,
        volume=float(solid.volume), faces=len(faces), sharp_angle=float(sharp_angle),
        size=[float(bb.size.X), float(bb.size.Y), float(bb.size.Z)],
        band_share_1=float(np.mean(dist <= spacing)),
    )
    return Surface(points=pts, normals=nrm, edge_dist=dist, edge_kind=kind.astype(np.int8), area=area,
                   family=family, variant=variant, info=out)


# --------------------------------------------------------------------------- building blocks


class _Reject(Exception):
    """A draw that gives no usable part (the next draw is tried)."""


def _solid(part):
    """The single valid solid of a build result, else raise :class:`_Reject`."""
    bd = _ocp()["bd"]
    solids = [part] if isinstance(part, bd.Solid) else list(part.solids())
    if len(solids) != 1:
        raise _Reject(f"{len(solids)} solids")
    s = solids[0]
    if not s.is_valid:
        raise _Reject("invalid solid")
    if not s.volume > 0:
        raise _Reject("no volume")
    return s


def _f(x) -> float:
    return float(x)


def _star(rng, rx: float, ry: float, m: int, lo: float = 0.6):
    """A random star-shaped polygon (m vertices) inside the ellipse of half-axes rx, ry."""
    ang = np.sort(rng.uniform(0.0, 2 * np.pi, m))
    ang = np.sort((ang + np.arange(m) * 2 * np.pi / m) / 2 % (2 * np.pi))  # spread out
    rad = rng.uniform(lo, 1.0, m)
    return [(_f(rx * r * np.cos(a)), _f(ry * r * np.sin(a))) for a, r in zip(ang, rad)]


def _sorted_edges(shape):
    """Edges in a stable order (by centre, then length)."""
    return sorted(shape.edges(), key=lambda e: (*np.round(tuple(e.center()), 6), round(e.length, 6)))


def _round_edges(rng, solid, L: float, used: list):
    """Fillets and/or chamfers on a random subset of edges; falls back to fewer edges or none."""
    edges = _sorted_edges(solid)
    if not edges:
        return solid
    ops = [("fillet", "chamfer", "both")[int(rng.integers(3))]]
    ops = ["fillet", "chamfer"] if ops[0] == "both" else ops
    for op in ops:
        edges = _sorted_edges(solid)
        m = int(rng.integers(1, min(len(edges), 12) + 1))
        pick = [edges[i] for i in np.sort(rng.choice(len(edges), m, replace=False))]
        r = _f(rng.uniform(0.01, 0.05) * L)
        for _ in range(3):
            try:
                out = solid.fillet(r, pick) if op == "fillet" else solid.chamfer(r, None, pick)
                solid = _solid(out)
                used.append(f"{op}x{len(pick)}")
                break
            except Exception:  # noqa: BLE001 - OCP fails on some edge sets: fewer edges, smaller radius
                pick, r = pick[: max(len(pick) // 2, 1)], 0.5 * r
    return solid


def _face_frame(bb, axis: int, sign: float):
    """A plane on one face of a bounding box (z outward) and the face's half extents (u, v)."""
    bd = _ocp()["bd"]
    c = np.array(tuple(bb.center()))
    ext = np.array(tuple(bb.size))
    e = np.eye(3)
    u_ax = (axis + 1) % 3
    v_ax = (axis + 2) % 3
    origin = c + sign * 0.5 * ext[axis] * e[axis]
    plane = bd.Plane(origin=tuple(map(float, origin)), x_dir=tuple(map(float, e[u_ax])),
                     z_dir=tuple(map(float, sign * e[axis])))
    return plane, 0.5 * ext[u_ax], 0.5 * ext[v_ax], ext[axis]


def _tool(rng, kind: str, hu: float, hv: float, z0: float, z1: float):
    """A primitive in a face's frame, spanning local z0..z1, centred in the face's middle 70 %."""
    bd = _ocp()["bd"]
    u0, v0 = rng.uniform(-0.7, 0.7) * hu, rng.uniform(-0.7, 0.7) * hv
    su, sv = rng.uniform(0.15, 0.5) * 2 * hu, rng.uniform(0.15, 0.5) * 2 * hv
    h = z1 - z0
    at = bd.Pos(_f(u0), _f(v0), _f(z0))
    if kind == "box":
        return at * bd.Box(_f(su), _f(sv), _f(h), align=(bd.Align.CENTER, bd.Align.CENTER, bd.Align.MIN))
    if kind == "cylinder":
        r = 0.5 * min(su, sv)
        return at * bd.Cylinder(_f(r), _f(h), align=(bd.Align.CENTER, bd.Align.CENTER, bd.Align.MIN))
    if kind == "drill":  # a blind hole with a 118 degree drill point
        r = 0.5 * min(su, sv)
        tip = r / math.tan(math.radians(59.0))
        cyl = bd.Cylinder(_f(r), _f(h), align=(bd.Align.CENTER, bd.Align.CENTER, bd.Align.MIN))
        cone = bd.Pos(0, 0, _f(-tip)) * bd.Cone(0.0, _f(r), _f(tip), align=(bd.Align.CENTER, bd.Align.CENTER,
                                                                              bd.Align.MIN))
        return at * (cyl + cone)
    if kind == "cone":
        r = 0.5 * min(su, sv)
        return at * bd.Cone(_f(r), _f(r * rng.uniform(0.2, 0.8)), _f(h),
                            align=(bd.Align.CENTER, bd.Align.CENTER, bd.Align.MIN))
    if kind == "prism":
        poly = bd.Polygon(*_star(rng, 0.5 * su, 0.5 * sv, int(rng.integers(3, 8))), align=None)
        return at * bd.extrude(poly, _f(h))
    if kind == "slot":
        w, t = max(su, sv), min(su, sv) * rng.uniform(0.3, 0.8)
        return at * bd.extrude(bd.SlotOverall(_f(w), _f(t), rotation=_f(rng.uniform(0, 180))), _f(h))
    raise ValueError(kind)


# --------------------------------------------------------------------------- variants


def _mixed(rng, n: int, attempt: int):
    """2-5 primitives united and cut, holes, maybe fillets / chamfers."""
    bd = _ocp()["bd"]
    L = rng.uniform(50, 150)
    a, b, c = L * rng.uniform([0.6, 0.4, 0.2], [1.0, 0.9, 0.6])
    base = ("box", "cylinder", "prism")[int(rng.integers(3))]
    if base == "box":
        part = bd.Box(_f(a), _f(b), _f(c))
    elif base == "cylinder":
        part = bd.Cylinder(_f(0.5 * a), _f(c))
    else:
        poly = bd.Polygon(*_star(rng, 0.5 * a, 0.5 * b, int(rng.integers(4, 9)), lo=0.7), align=None)
        part = bd.Pos(0, 0, _f(-0.5 * c)) * bd.extrude(poly, _f(c))
    used = [base]
    for _ in range(int(rng.integers(1, 5))):
        bb = part.bounding_box()
        axis = int(rng.choice(3, p=[0.2, 0.2, 0.6]))
        sign = 1.0 if rng.random() < 0.75 else -1.0
        plane, hu, hv, depth = _face_frame(bb, axis, sign)
        op = ("add", "cut", "hole", "blind")[int(rng.choice(4, p=[0.35, 0.25, 0.2, 0.2]))]
        margin = 0.1 * depth + 1.0
        if op == "add":
            kind = ("box", "cylinder", "cone", "prism", "slot")[int(rng.integers(5))]
            h = rng.uniform(0.1, 0.5) * L
            tool = _tool(rng, kind, hu, hv, -rng.uniform(0.1, 0.4) * depth, h)
            part = part + plane.location * tool
        elif op == "cut":
            kind = ("box", "cylinder", "prism", "slot")[int(rng.integers(4))]
            tool = _tool(rng, kind, hu, hv, -rng.uniform(0.2, 0.7) * depth, margin)
            part = part - plane.location * tool
        else:
            kind = "drill" if op == "blind" and rng.random() < 0.5 else "cylinder"
            d = depth + 2 * margin if op == "hole" else rng.uniform(0.2, 0.7) * depth
            tool = _tool(rng, kind, 0.6 * hu, 0.6 * hv, -d, margin)
            part = part - plane.location * tool
        used.append(f"{op}:{kind}")
        part = _solid(part)
    part = _solid(part)
    if rng.random() < 0.5:
        part = _round_edges(rng, part, L, used)
    return part, dict(primitives=used)


def _plate_outline(rng, w: float, h: float):
    """A plan outline (rectangle, polygon or rounded rectangle), maybe with holes; and what it is."""
    bd = _ocp()["bd"]
    kind = ("rect", "polygon", "rounded")[int(rng.integers(3))]
    if kind == "rect":
        face, inner = bd.Rectangle(_f(w), _f(h)), (0.35 * w, 0.35 * h)
    elif kind == "rounded":
        face = bd.RectangleRounded(_f(w), _f(h), _f(rng.uniform(0.05, 0.3) * min(w, h)))
        inner = (0.3 * w, 0.3 * h)
    else:
        face = bd.Polygon(*_star(rng, 0.5 * w, 0.5 * h, int(rng.integers(5, 11)), lo=0.75), align=None)
        inner = (0.2 * w, 0.2 * h)
    used, holes = [f"outline:{kind}"], []
    for _ in range(int(rng.integers(0, 5))):
        c = rng.uniform(-1, 1, 2) * inner
        r = rng.uniform(0.03, 0.09) * min(w, h)
        slot = rng.random() < 0.3
        reach = 2.5 * r if slot else r
        if any(np.hypot(*(c - c2)) < reach + r2 + 0.02 * min(w, h) for c2, r2 in holes):
            continue
        holes.append((c, reach))
        at = bd.Pos(_f(c[0]), _f(c[1]))
        if slot:
            face = face - at * bd.SlotOverall(_f(4 * r), _f(2 * r), rotation=_f(rng.uniform(0, 180)))
        else:
            face = face - at * bd.Circle(_f(r))
        used.append("hole:slot" if slot else "hole:circle")
    if len(face.faces()) != 1:
        raise _Reject("outline split")
    return face.faces()[0], used


def _plate(rng, n: int, attempt: int):
    """A thin plate: thickness t spacings, t ~ U(1.5, 4), solved exactly from the plan."""
    bd = _ocp()["bd"]
    w = rng.uniform(60, 150)
    h = w * rng.uniform(0.4, 1.0)
    face, used = _plate_outline(rng, w, h)
    t = rng.uniform(1.5, 4.0)
    A, P = face.area, sum(e.length for e in face.edges())
    s = (P * t + math.sqrt((P * t) ** 2 + 8 * n * A)) / (2 * n)  # n s^2 = 2A + P t s
    part = _solid(bd.extrude(face, _f(t * s)))
    return part, dict(primitives=["plate", *used], thickness=t * s, thickness_target=t)


def _ribs(rng, n: int, attempt: int):
    """A block (or a thin-walled box) with 2-6 thin walls standing on it."""
    bd = _ocp()["bd"]
    W = rng.uniform(60, 150)
    D = W * rng.uniform(0.5, 1.0)
    Hb = W * rng.uniform(0.04, 0.2)
    shell = rng.random() < 0.3
    H = W * rng.uniform(0.15, 0.4)  # the shell's height
    t = rng.uniform(1.5, 4.0)
    walls = []
    for _ in range(int(rng.integers(0, 4)) if shell else int(rng.integers(2, 7))):
        along = int(rng.integers(3))  # 0: along x, 1: along y, 2: any direction
        frac = rng.uniform(0.35, 1.0)
        pos = rng.uniform(-0.4, 0.4)
        height = rng.uniform(0.3, 0.9) * (H - Hb) if shell else W * rng.uniform(0.08, 0.4)
        ang = rng.uniform(0, 180)
        walls.append((along, frac, pos, height, ang, rng.uniform(-0.2, 0.2)))
    used = ["shell" if shell else "block"] + [("wall:x", "wall:y", "wall:angled")[w[0]] for w in walls]

    def build(thk: float):
        mn = (bd.Align.CENTER, bd.Align.CENTER, bd.Align.MIN)
        if shell:
            part = bd.Box(_f(W), _f(D), _f(H), align=mn)
            part = part - bd.Pos(0, 0, _f(Hb)) * bd.Box(_f(W - 2 * thk), _f(D - 2 * thk), _f(H), align=mn)
            iw, idp, z0 = W - 2 * thk, D - 2 * thk, Hb
        else:
            part = bd.Box(_f(W), _f(D), _f(Hb), align=(bd.Align.CENTER, bd.Align.CENTER, bd.Align.MAX))
            iw, idp, z0 = W, D, 0.0
        tools = []
        for along, frac, pos, height, ang, off in walls:
            if along == 0 or along == 1:
                span, cross = (iw, idp) if along == 0 else (idp, iw)
                if shell:  # ribs across the cavity, into its walls
                    length, c = span + thk, (0.0, pos * cross)
                else:
                    length = span * frac
                    c = (off / 0.2 * 0.5 * (span - length), pos * cross)
                box = bd.Box(_f(length), _f(thk), _f(height), align=mn)
                loc = bd.Pos(_f(c[0]), _f(c[1]), _f(z0)) if along == 0 else \
                    bd.Pos(_f(c[1]), _f(c[0]), _f(z0)) * bd.Rot(0, 0, 90)
                tools.append(loc * box)
            else:  # a wall at any angle, kept on the block
                d = np.array([math.cos(math.radians(ang)), math.sin(math.radians(ang))])
                half = np.array([0.5 * iw - 2 * thk, 0.5 * idp - 2 * thk])
                c = np.array([pos, off]) * half
                # longest half length along d from c staying inside
                lim = min(((half - np.sign(d) * c) / np.maximum(np.abs(d), 1e-9)).min(),
                          ((half + np.sign(d) * c) / np.maximum(np.abs(d), 1e-9)).min())
                length = 2 * lim * frac
                if length < 4 * thk:
                    continue
                tools.append(bd.Pos(_f(c[0]), _f(c[1]), _f(z0)) * bd.Rot(0, 0, _f(ang))
                             * bd.Box(_f(length), _f(thk), _f(height), align=mn))
        for tool in tools:
            part = part + tool
        return _solid(part)

    # the spacing depends on the area, which depends (a little) on the thickness
    thk = t * math.sqrt(2 * W * D / n)
    for _ in range(4):
        part = build(thk)
        s = math.sqrt(part.area / n)
        if abs(thk / s - t) < 1e-3 * t:
            break
        thk = t * s
        part = None
    if part is None:
        part = build(thk)
    return part, dict(primitives=used, thickness=thk, thickness_target=t)


def _notch(rng, part, n: int, attempt: int, used: list, at=(0.0, 0.0), most: float = np.inf):
    """A small sharp blind hole or pocket down from the part's top at ``at`` (x, y).

    Sized to keep the sharp band under 1 %: the band of a hole of radius rho
    (rim and bottom, both sides) is about 8 pi rho s; aim at about 0.4 %.
    """
    bd = _ocp()["bd"]
    s = math.sqrt(part.area / n)
    rho = min(rng.uniform(0.3, 0.6) * part.area / (800 * math.pi * s) * 0.5 ** attempt, most)
    bb = part.bounding_box()
    top = bb.max.Z
    depth = rng.uniform(0.5, 2.0) * rho
    mn = (bd.Align.CENTER, bd.Align.CENTER, bd.Align.MIN)
    if rng.random() < 0.5:
        tool = bd.Pos(_f(at[0]), _f(at[1]), _f(top - depth)) * bd.Cylinder(_f(rho), _f(depth + 1.0), align=mn)
        used.append("notch:hole")
    else:
        a = 1.6 * rho
        tool = bd.Pos(_f(at[0]), _f(at[1]), _f(top - depth)) * bd.Box(_f(a), _f(a * rng.uniform(0.4, 1.0)),
                                                                       _f(depth + 1.0), align=mn)
        used.append("notch:pocket")
    return _solid(part - tool)


def _smooth(rng, n: int, attempt: int):
    """Rounded parts: a filleted cylinder or box, a torus or a revolved rounded profile; a small notch."""
    bd = _ocp()["bd"]
    kind = ("capsule", "rounded_box", "torus", "revolved")[int(rng.integers(4))]
    L = rng.uniform(50, 150)
    at = (0.0, 0.0)  # where a notch may go, on the top
    if kind == "capsule":
        r = 0.5 * L * rng.uniform(0.3, 0.6)
        cyl = bd.Cylinder(_f(r), _f(L)).solids()[0]
        rf = rng.uniform(0.3, 0.7) * r
        for _ in range(4):
            try:
                part = _solid(cyl.fillet(_f(rf), cyl.edges()))
                break
            except Exception:  # noqa: BLE001 - OCP refuses some radii: a smaller one
                rf *= 0.7
        else:
            raise _Reject("capsule fillet")
        flat = r - rf
    elif kind == "rounded_box":
        a, b, c = L * rng.uniform([0.6, 0.5, 0.3], [1.0, 1.0, 0.7])
        rf = rng.uniform(0.15, 0.4) * min(a, b, c)
        box = bd.Box(_f(a), _f(b), _f(c)).solids()[0]
        part = _solid(box.fillet(_f(rf), box.edges()))
        flat = 0.5 * min(a, b) - rf
    elif kind == "torus":
        R = 0.5 * L
        r = R * rng.uniform(0.2, 0.6)
        part = _solid(bd.Torus(_f(R), _f(r)))
        flat, at = r, (R, 0.0)
    else:
        m = int(rng.integers(2, 5))
        zs = np.sort(rng.uniform(0.1, 0.9, m)) * L
        rs = rng.uniform(0.25, 0.5, m + 1) * L
        pts = [(0.0, 0.0), (_f(rs[0]), 0.0)] + [(_f(r), _f(z)) for r, z in zip(rs[1:], zs)] + \
              [(_f(rng.uniform(0.2, 0.45) * L), _f(L)), (0.0, _f(L))]
        prof = bd.Polygon(*pts, align=None)
        seg = np.linalg.norm(np.diff(np.array(pts + pts[:1]), axis=0), axis=1)
        rf = 0.3 * seg.min()
        corners = [v for v in prof.vertices() if v.X > 1e-6]
        prof = bd.fillet(corners, _f(rf))
        part = _solid(bd.revolve(bd.Plane.XZ * prof, bd.Axis.Z, 360))
        flat = pts[-2][0] - rf  # the flat top's radius
        kind = f"revolved{m + 3}"
    used = [kind]
    if flat > 0 and rng.random() < 0.85:
        part = _notch(rng, part, n, attempt, used, at, 0.5 * flat)
    return part, dict(primitives=used)


def _solve(fn, n: float, lo: float, hi: float) -> float:
    """x in [lo, hi] with fn(x) = n for an increasing fn (bisection)."""
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fn(mid) < n else (lo, mid)
    return 0.5 * (lo + hi)


def _sharp(rng, n: int, attempt: int):
    """Many small features, sized in spacings: boss or pocket grids, steps, toothed rings."""
    bd = _ocp()["bd"]
    kind = ("bosses", "pockets", "steps", "gear")[int(rng.integers(4))]
    s = rng.uniform(60, 150) * math.sqrt(3.0 / n)  # the spacing aimed at: sizes below are in s
    fine = 0.8 ** attempt
    mn = (bd.Align.CENTER, bd.Align.CENTER, bd.Align.MIN)
    used = [kind]
    if kind in ("bosses", "pockets"):
        k = rng.uniform(6, 12) * fine  # pitch
        b = rng.uniform(0.35, 0.65) * k  # feature size
        hb = rng.uniform(0.3, 0.8) * k  # height / depth
        rho = rng.uniform(0.5, 1.0)
        H = rng.uniform(0.5, 1.5) * k
        round_ = rng.random() < 0.5
        side = math.pi * b if round_ else 4 * b

        def area(W):  # in s units
            return 2 * rho * W * W + 2 * (1 + rho) * W * H + rho * W * W / k ** 2 * side * hb

        W = _solve(area, n, 1.0, 10 * math.sqrt(n))
        nx, ny = max(int(round(W / k)), 2), max(int(round(rho * W / k)), 2)
        W, D = nx * k * s, ny * k * s
        part = bd.Box(_f(W), _f(D), _f(H * s), align=(bd.Align.CENTER, bd.Align.CENTER, bd.Align.MAX))
        xs = (np.arange(nx) - 0.5 * (nx - 1)) * k * s
        ys = (np.arange(ny) - 0.5 * (ny - 1)) * k * s
        if kind == "bosses":
            one = bd.Cylinder(_f(0.5 * b * s), _f(hb * s), align=mn) if round_ else \
                bd.Box(_f(b * s), _f(b * s), _f(hb * s), align=mn)
            tools = [bd.Pos(_f(x), _f(y), 0.0) * one for x in xs for y in ys]
            part = part.solids()[0].fuse(*tools, glue=True).clean()
        else:
            depth = min(hb, 0.8 * H) * s
            one = bd.Cylinder(_f(0.5 * b * s), _f(depth + s), align=mn) if round_ else \
                bd.Box(_f(b * s), _f(b * s), _f(depth + s), align=mn)
            tools = [bd.Pos(_f(x), _f(y), _f(-depth)) * one for x in xs for y in ys]
            part = part.solids()[0].cut(*tools)
        used.append(f"{'cylinder' if round_ else 'box'}x{nx * ny}")
    elif kind == "steps":
        d = rng.uniform(2, 6) * fine  # step depth
        h = rng.uniform(2, 6) * fine  # step height
        rho = rng.uniform(0.5, 1.0)
        pyramid = rng.random() < 0.5

        def levels(W):
            return max(int((rho * W if pyramid else W) / (2 * d if pyramid else d)) - 1, 2)

        def area(W):
            m = levels(W)
            if pyramid:
                per = sum(2 * (W - 2 * d * i) + 2 * (rho * W - 2 * d * i) for i in range(m))
            else:
                per = m * 2 * rho * W + 2 * (W * m * h - d * h * m * (m - 1) / 2) / max(m, 1)
            return 2 * rho * W * W + per * h

        W = _solve(area, n, 8 * d, 10 * math.sqrt(n))
        m = min(levels(W), 40)
        D = rho * W
        boxes = []
        for i in range(m):
            if pyramid:
                sx, sy, cx = W - 2 * d * i, D - 2 * d * i, 0.0
            else:
                sx, sy, cx = W - d * i, D, 0.5 * d * i
            if sx <= d or sy <= d:
                break
            boxes.append(bd.Pos(_f(cx * s), 0.0, _f(i * h * s)) * bd.Box(_f(sx * s), _f(sy * s), _f(h * s), align=mn))
        part = boxes[0].solids()[0].fuse(*boxes[1:], glue=True).clean()
        used.append(f"{'pyramid' if pyramid else 'stairs'}x{len(boxes)}")
    else:
        k = rng.uniform(6, 12) * fine  # tooth pitch
        th = rng.uniform(2, 5) * fine  # tooth height
        rw = rng.uniform(4, 10) * fine  # ring width
        T = rng.uniform(4, 12) * fine  # thickness
        inner = rng.random() < 0.5

        def area(N):
            R = N * k / (2 * math.pi)
            Rb = max(R - rw, 0.3 * R)
            P_in = (N * (k + 2 * th) if inner else 2 * math.pi * Rb)
            return 2 * (math.pi * (R + 0.5 * th) ** 2 - math.pi * Rb ** 2) + (N * (k + 2 * th) + P_in) * T

        N = int(round(_solve(area, n, 8, 50 * math.sqrt(n))))
        N = int(np.clip(N, 12, 400))
        R = N * k / (2 * math.pi)
        Rb = max(R - rw, 0.3 * R)

        def teeth(r0, r1, N):
            ang = 2 * math.pi / N
            pts = []
            for i in range(N):
                a = i * ang
                for frac, r in ((0.0, r0), (0.2, r1), (0.5, r1), (0.7, r0)):
                    pts.append((_f(r * s * math.cos(a + frac * ang)), _f(r * s * math.sin(a + frac * ang))))
            return bd.Polygon(*pts, align=None)

        face = teeth(R, R + th, N)
        if inner:
            Ni = max(int(round(N * Rb / R)), 8)
            face = face - teeth(Rb, Rb - th, Ni)
        else:
            face = face - bd.Circle(_f(Rb * s))
        part = bd.extrude(face, _f(T * s))
        used.append(f"teeth{N}" + ("+inner" if inner else ""))
    return _solid(part), dict(primitives=used, feature_scale=fine)


_BUILDERS = dict(mixed=_mixed, plate=_plate, ribs=_ribs, smooth=_smooth, sharp=_sharp)


def _accept(variant: str, surf: Surface) -> str | None:
    """Why a sampled part does not fit its variant (None when it does)."""
    i = surf.info
    if variant in ("plate", "ribs") and not 1.5 <= i["thickness_spacings"] <= 4.0:
        return f"thickness {i['thickness_spacings']:.3f} spacings"
    if variant == "smooth" and not i["band_share_1"] < 0.01:
        return f"band share {i['band_share_1']:.4f}"
    if variant == "sharp" and not i["band_share_1"] > 0.15:
        return f"band share {i['band_share_1']:.4f}"
    return None


def cad_part(rng: np.random.Generator, variant: str, n: int, *, sharp_angle: float = 30.0):
    """A random part of ``variant`` and its sampled :class:`Surface`.

    Parameters
    ----------
    rng : numpy Generator
        The only source of randomness (same seed, same part and samples).
    variant : str
        One of :data:`VARIANTS`.
    n : int
        Number of samples.
    sharp_angle : float
        Dihedral angle (degrees) above which an edge is a truth curve.

    Returns
    -------
    surface : Surface
    solid : build123d Solid
        The part the samples lie on.

    Raises
    ------
    RuntimeError
        When :data:`MAX_TRIES` draws all fail.
    """
    if variant not in _BUILDERS:
        raise ValueError(f"unknown variant {variant!r}; expected one of {VARIANTS}")
    failures = []
    for attempt in range(MAX_TRIES):
        try:
            part, extra = _BUILDERS[variant](rng, n, attempt)
        except _Reject as e:
            failures.append(f"reject: {e}")
            continue
        except Exception as e:  # noqa: BLE001 - OCP raises many kinds on bad geometry: next draw
            failures.append(f"{type(e).__name__}: {str(e)[:80]}")
            continue
        info = dict(extra)
        surf = surface_of(part, rng, n, sharp_angle, family="cad", variant=variant, info=info)
        if "thickness" in info:
            surf.info["thickness_spacings"] = info["thickness"] / surf.info["spacing"]
        why = _accept(variant, surf)
        if why is not None:
            failures.append(f"unfit: {why}")
            continue
        surf.info.update(attempts=attempt + 1, failures=failures)
        return surf, part
    raise RuntimeError(f"no {variant} part in {MAX_TRIES} draws: {failures}")


def cad_surface(rng: np.random.Generator, variant: str, n: int, *, sharp_angle: float = 30.0) -> Surface:
    """``n`` samples of a random B-rep part of ``variant`` with its sharp edges as truth.

    Parameters
    ----------
    rng : numpy Generator
        The only source of randomness.
    variant : str
        One of :data:`VARIANTS`: "mixed", "plate", "ribs", "smooth", "sharp".
    n : int
        Number of samples (uniform by area, exact outward normals).
    sharp_angle : float
        Dihedral angle (degrees) above which an edge is sharp.

    Returns
    -------
    Surface
        ``info`` holds the edge counts, ``sharp_length``, ``area``, ``spacing``,
        ``band_share_1``, ``thickness_spacings`` (plate, ribs), the primitives
        used and the failed draws.
    """
    return cad_part(rng, variant, n, sharp_angle=sharp_angle)[0]
