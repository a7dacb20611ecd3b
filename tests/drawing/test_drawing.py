"""Views, visibility, outlines and the composed sheet, on shapes with known drawings."""

from __future__ import annotations

import itertools
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from conftest import cube, sphere

from stoneline.drawing.layout import compose_sheet, guess_units, parse_scale, scale_bar, scale_text
from stoneline.drawing.render import write_svg
from stoneline.drawing.views import VIEW_NAMES, object_frame, parse_axis, parse_views
from stoneline.drawing.visibility import depth_buffer, split_visible
from stoneline.errors import InvalidParameterError
from stoneline.geometry.lines import Polyline
from stoneline.labels import RIDGE
from stoneline.method.neighbors import mean_spacing

SVG = "{http://www.w3.org/2000/svg}"
FRONT = dict(up=np.array([0.0, 0.0, 1.0]), front=np.array([0.0, -1.0, 0.0]))


def _svg_layers(path):
    root = ET.parse(path).getroot()
    return root, {g.get("{http://www.inkscape.org/namespaces/inkscape}label"): g for g in root.iter(f"{SVG}g")}


def _path_points(d):
    return np.array([[float(a), float(b)] for a, b in re.findall(r"(-?[\d.]+),(-?[\d.]+)", d)])


def test_view_axes_are_right_handed_and_first_angle():
    frame = object_frame(np.random.default_rng(0).normal(size=(100, 3)), **FRONT)
    for v in VIEW_NAMES:
        h, up, d = frame.axes(v)
        np.testing.assert_allclose(np.cross(h, up), d, atol=1e-12)  # h x v = toward the viewer
    np.testing.assert_allclose(frame.axes("front")[2], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(frame.axes("top")[2], [0, 0, 1], atol=1e-12)
    # the top view has the object's front at the bottom of the view
    assert frame.project(np.array([[0, -1.0, 0]]), "top")[0, 1] < 0
    # seen from its left, the object's front is on the viewer's right
    assert frame.project(np.array([[0, -1.0, 0]]), "left")[0, 0] > 0


def test_cube_front_view_shows_the_front_edges_and_hides_the_back_ones(rng):
    pts = cube(rng, 60000)
    frame = object_frame(pts, **FRONT)
    sp = mean_spacing(pts)
    buf = depth_buffer(frame.project(pts, "front"), 2 * sp, 0.75 * sp)
    corners = np.array(list(itertools.product((-1, 1), repeat=3)), float)
    edges = [corners[[a, b]] for a, b in itertools.combinations(range(8), 2)
             if np.count_nonzero(corners[a] != corners[b]) == 1]
    front = [e for e in edges if np.all(e[:, 1] == -1)]
    back = [e for e in edges if np.all(e[:, 1] == 1)]
    assert len(front) == len(back) == 4
    for e in front:
        runs = split_visible(frame.project(e, "front"), buf, 3 * sp)
        assert [vis for _, vis in runs] == [True]
    for e in back:
        runs = split_visible(frame.project(e, "front"), buf, 3 * sp)
        assert [vis for _, vis in runs] == [False]


def test_a_sphere_outline_is_a_circle_of_its_radius_at_scale(rng, tmp_path):
    R = 50.0  # mm
    pts = sphere(rng, 40000, radius=R)
    sp = mean_spacing(pts)
    frame = object_frame(pts, **FRONT)
    sheet = compose_sheet(pts, [], frame, views=("front", "top", "left"), units="mm", spacing=sp, scale=2.0)
    write_svg(sheet, tmp_path / "s.svg")
    _, layers = _svg_layers(tmp_path / "s.svg")
    loops = [_path_points(p.get("d")) for p in layers["OUTLINE"].iter(f"{SVG}path")]
    assert len(loops) == 3  # one circle per view
    for c in loops:  # least-squares circle through the drawn outline (x^2 + y^2 + Dx + Ey + F = 0)
        D, E, F = np.linalg.lstsq(np.c_[c, np.ones(len(c))], -(c ** 2).sum(axis=1), rcond=None)[0]
        centre = -0.5 * np.array([D, E])
        r = np.hypot(*(c - centre).T) * sheet.scale
        assert np.abs(r - R).max() < 0.5 * sp


def test_scale_bar_length_matches_its_label(tmp_path):
    for n in (1.0, 5.0, 20.0, 250.0):
        strokes, labels, printed = scale_bar(10.0, 100.0, n, 60.0)
        value, unit = labels[-1].text.split()
        length_mm = float(value) * {"mm": 1, "cm": 10, "m": 1000}[unit]
        assert printed == pytest.approx(length_mm / n)
        bar = strokes[0].points
        assert np.ptp(bar[:, 0]) == pytest.approx(printed)
        assert printed <= 60.0


def test_the_svg_is_in_millimetres_with_inkscape_layers(rng, tmp_path):
    pts = cube(rng, 20000)
    sp = mean_spacing(pts)
    lines = [Polyline(np.array([[-1, -1, 1], [1, -1, 1.0]]), RIDGE)]
    sheet = compose_sheet(pts * 100, [Polyline(pl.points * 100, pl.kind) for pl in lines], object_frame(pts, **FRONT),
                          units="mm", spacing=sp * 100, paper="A4")
    write_svg(sheet, tmp_path / "d.svg")
    root, layers = _svg_layers(tmp_path / "d.svg")
    assert root.get("width").endswith("mm") and root.get("height").endswith("mm")
    assert float(root.get("width")[:-2]) in (210.0, 297.0)
    assert {"OUTLINE", "RIDGE", "VALLEY", "BOUNDARY", "HIDDEN", "ANNOTATION"} <= set(layers)
    assert float(layers["OUTLINE"].get("stroke-width")) == pytest.approx(0.35)
    assert len(list(layers["RIDGE"].iter(f"{SVG}path"))) >= 1
    # a 200 mm cube on A4: 1:2 is the largest standard scale that fits two views
    assert sheet.scale == 2.0 and any("1:2" in (t.text or "") for t in root.iter(f"{SVG}text"))


def test_scale_units_and_names_parse_or_fail_naming_the_option():
    assert parse_scale("1:5") == 5.0 and parse_scale("2:1") == 0.5
    assert scale_text(5.0) == "1:5" and scale_text(0.5) == "2:1"
    assert guess_units(6.0) == "m" and guess_units(1600.0) == "mm"
    assert parse_views("front, top") == ("front", "top")
    np.testing.assert_array_equal(parse_axis("-y", "up"), [0, -1, 0])
    for bad, option in (("1/5", "^scale must"), ("0:5", "^scale must")):
        with pytest.raises(InvalidParameterError, match=option):
            parse_scale(bad)
    with pytest.raises(InvalidParameterError, match="^views must be a comma list"):
        parse_views("front,side")
    with pytest.raises(InvalidParameterError, match="^up must be one of") as info:
        parse_axis("w", "up")
    assert info.value.params == ("up",)


def test_a_scale_too_large_for_the_paper_is_refused(rng):
    pts = cube(rng, 5000) * 1000  # a 2 m cube in mm
    with pytest.raises(InvalidParameterError, match="^scale 1:1: the views need"):
        compose_sheet(pts, [], object_frame(pts, **FRONT), units="mm", spacing=mean_spacing(pts), scale=1.0)


def test_default_front_is_the_largest_silhouette(rng):
    slab = rng.uniform(-1, 1, (20000, 3)) * [3.0, 0.3, 1.0]  # wide in x, thin in y
    frame = object_frame(slab)
    assert abs(frame.toward[1]) > 0.99  # looking along y sees the 6 x 2 face


def test_lines_on_a_sphere_are_visible_exactly_on_the_near_side(rng):
    from stoneline.drawing.visibility import _resample

    pts = sphere(rng, 30000, radius=1.0)
    sp = mean_spacing(pts)
    frame = object_frame(pts, **FRONT)
    buf = depth_buffer(frame.project(pts, "front"), 2.3 * sp, 0.75 * sp)
    right = wrong_shown = total = 0
    for _ in range(12):  # great circles around random axes
        a = rng.normal(size=3)
        a /= np.linalg.norm(a)
        u = np.cross(a, [1.0, 0, 0])
        u /= np.linalg.norm(u)
        w = np.cross(a, u)
        t = np.linspace(0, 2 * np.pi, 300)
        hvd = frame.project(np.outer(np.cos(t), u) + np.outer(np.sin(t), w), "front")
        s = _resample(hvd, buf.cell)
        runs = split_visible(hvd, buf, 4 * sp, min_run=1, splat=2.3 * sp)
        vis = np.concatenate([np.full(len(r) - 1, v) for r, v in runs] + [[runs[-1][1]]])
        truth = s[:, 2] > 0  # the near hemisphere
        right += np.count_nonzero(vis == truth)
        wrong_shown += np.count_nonzero(vis & ~truth)
        total += len(s)
    assert right / total > 0.95 and wrong_shown / total < 0.005


def test_a_flat_vertical_relief_gets_a_frame_facing_it(rng):
    relief = np.c_[rng.uniform(0, 100, 5000), np.zeros(5000), rng.uniform(0, 100, 5000)]
    frame = object_frame(relief)  # up +z; the plan is a line: no degenerate axes
    assert abs(frame.toward[1]) > 0.99


def test_an_edge_on_sheet_still_has_an_outline(rng):
    plane = np.c_[rng.uniform(0, 100, 20000), rng.uniform(0, 100, 20000), np.zeros(20000)]
    sp = mean_spacing(plane)
    sheet = compose_sheet(plane, [], object_frame(plane, **FRONT), views=("front",), units="mm", spacing=sp)
    outline = sheet.layer_strokes("OUTLINE")
    assert outline and np.ptp(np.vstack([s.points for s in outline])[:, 0]) * sheet.scale > 95


def test_a_given_scale_may_use_portrait_and_strays_do_not_move_the_scale(rng):
    slab = rng.uniform(0, 175, (30000, 3)) * [1, 0.05, 1]  # 175 x 175 mm seen from the front
    sp = mean_spacing(slab)
    frame = object_frame(slab, **FRONT)
    sheet = compose_sheet(slab, [], frame, views=("front",), units="mm", spacing=sp, scale=1.0, paper="A4")
    assert (sheet.width, sheet.height) == (210.0, 297.0)
    auto = compose_sheet(slab, [], frame, views=("front",), units="mm", spacing=sp)
    strays = np.vstack([slab, [[600.0, 0, 600], [-400, 0, -300], [700, 0, 0]]])
    with_strays = compose_sheet(strays, [], frame, views=("front",), units="mm", spacing=sp)
    assert with_strays.scale == auto.scale


def test_an_enlargement_reads_2_to_1_on_the_sheet_and_in_the_svg_metadata(rng, tmp_path):
    pts = cube(rng, 20000) * 20  # a 40 mm cube, drawn at twice its size
    sheet = compose_sheet(pts, [], object_frame(pts, **FRONT), views=("front",), units="mm",
                          spacing=mean_spacing(pts), scale=parse_scale("2:1"), paper="A4")
    assert sheet.scale == 0.5 and any(lab.text == "Scale 2:1" for lab in sheet.labels)
    write_svg(sheet, tmp_path / "d.svg")
    assert 'scale="2:1"' in (tmp_path / "d.svg").read_text()


def test_png_resolution_is_capped_for_huge_sheets():
    from stoneline.cli import MAX_PNG_PIXELS, png_dpi

    assert png_dpi(297, 210) == 300
    for w, h in ((10000, 5000), (45000, 20000), (100000, 10)):
        dpi = png_dpi(w, h)
        assert (w / 25.4 * dpi) * (h / 25.4 * dpi) <= MAX_PNG_PIXELS * 1.0001
        assert max(w, h) / 25.4 * dpi <= 65000


# ------------------------------------------------- fast kernels vs their references


def test_edt_matches_scipy(rng):
    from scipy import ndimage

    from stoneline.drawing.visibility import _edt

    for shape, p in (((1, 1), 0.0), ((1, 9), 0.5), ((9, 1), 0.5), ((40, 60), 0.3), ((40, 60), 0.97)):
        m = rng.random(shape) < p
        np.testing.assert_array_equal(_edt(m), ndimage.distance_transform_edt(m))
    blobs = np.pad(ndimage.gaussian_filter(rng.random((120, 150)), 5) > 0.5, 1)
    np.testing.assert_array_equal(_edt(blobs), ndimage.distance_transform_edt(blobs))


def test_splat_is_the_nearest_depth_over_each_disc(rng):
    pts = rng.uniform(0, 1, (3000, 3))
    rad = rng.uniform(0.005, 0.03, len(pts))
    buf = depth_buffer(pts, rad, 0.01)
    ny, nx = buf.depth.shape
    ch = buf.h0 + (np.arange(nx) + 0.5) * buf.cell
    cv = buf.v0 + (np.arange(ny) + 0.5) * buf.cell
    want = np.full((ny, nx), -np.inf, dtype=np.float32)
    r = np.maximum(rad, 0.5 * buf.cell)
    for (h, v, d), rk in zip(pts, r):  # brute force, cell by cell
        inside = (ch[None, :] - h) ** 2 + (cv[:, None] - v) ** 2 <= rk * rk
        want = np.where(inside & (d > want), np.float32(d), want)
    np.testing.assert_array_equal(buf.depth, want)


def test_split_visible_lines_is_split_visible_per_line_and_compact_draws_the_same(rng):
    from stoneline.drawing.visibility import split_visible_lines

    pts = sphere(rng, 20000, radius=1.0)
    sp = mean_spacing(pts)
    frame = object_frame(pts, **FRONT)
    buf = depth_buffer(frame.project(pts, "front"), 2.3 * sp, 0.75 * sp)
    lines = [frame.project(rng.normal(size=(k, 3)) / 1.5, "front") for k in (1, 2, 3, 7, 20)]
    lines.append(np.repeat(lines[-1][:1], 3, axis=0))  # a line of one point, repeated
    for min_run in (1, 3):
        many = split_visible_lines(lines, buf, 2 * sp, min_run, splat=2.3 * sp)
        assert len(many) == len(lines)
        for line, runs in zip(lines, many):
            one = split_visible(line, buf, 2 * sp, min_run, splat=2.3 * sp)
            assert [v for _, v in one] == [v for _, v in runs]
            for (a, _), (b, _) in zip(one, runs):
                np.testing.assert_array_equal(a, b)
        compact = split_visible_lines(lines, buf, 2 * sp, min_run, splat=2.3 * sp, compact=True)
        for runs, small in zip(many, compact):
            assert [v for _, v in runs] == [v for _, v in small]
            for (a, _), (b, _) in zip(runs, small):
                # the same ends, fewer points, every sample on the compact path
                np.testing.assert_array_equal(a[[0, -1]], b[[0, -1]])
                assert len(b) <= len(a)
                s0, s1 = b[:-1], b[1:]
                d = s1 - s0
                t = np.clip(((a[:, None] - s0) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-300), 0, 1)
                gap = np.linalg.norm(s0 + t[..., None] * d - a[:, None], axis=-1).min(axis=1)
                assert gap.max() < 1e-12


def test_shared_frame_coordinates_give_every_view_as_project(rng):
    pts = rng.normal(size=(500, 3))
    frame = object_frame(pts)
    coords = frame.coordinates(pts)
    for v in VIEW_NAMES:
        np.testing.assert_allclose(frame.in_view(coords, v), frame.project(pts, v), rtol=0, atol=1e-12)
    with pytest.raises(InvalidParameterError, match="unknown view"):
        frame.in_view(coords, "side")


def test_composed_sheet_is_the_same_every_time(rng):
    pts = cube(rng, 20000)
    sp = mean_spacing(pts)
    lines = [Polyline(np.array([[-1, -1, 1], [0.2, -1, 1], [1, -1, 1.0]]), RIDGE),
             Polyline(np.array([[-1, 1, 1], [1, 1, 1.0]]), RIDGE)]
    frame = object_frame(pts, **FRONT)
    a, b = (compose_sheet(pts, lines, frame, views=("front", "left"), units="m", spacing=sp) for _ in range(2))
    assert len(a.strokes) == len(b.strokes)
    for s, t in zip(a.strokes, b.strokes):
        assert s.layer == t.layer and s.closed == t.closed
        np.testing.assert_array_equal(s.points, t.points)
    # the hidden back edge and the visible front edge are both drawn, each as few points as it needs
    assert {s.layer for s in a.strokes} >= {"RIDGE", "HIDDEN", "OUTLINE"}
    assert max(len(s.points) for s in a.strokes if s.layer in ("RIDGE", "HIDDEN")) <= 8


def _bust(rng, n=40000):
    """A head-like ellipsoid (deeper than wide, so its profile has the larger silhouette), face toward +y.

    Mirror-symmetric about x = 0; the face carries the relief: a nose ridge, two eye sockets, a mouth.
    """
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    a = np.array([0.075, 0.105, 0.12])  # half width, half depth, half height (m)
    p = u * a
    x, z = p[:, 0], p[:, 2]
    face = np.clip(u[:, 1], 0.0, None) ** 2
    bump = (0.014 * np.exp(-(x / 0.007) ** 2) * (np.abs(z) < 0.035)  # nose
            - 0.010 * np.exp(-((np.abs(x) - 0.03) ** 2 + (z - 0.035) ** 2) / 0.011 ** 2)  # eyes
            - 0.006 * np.exp(-((z + 0.055) / 0.004) ** 2) * (np.abs(x) < 0.025))  # mouth
    return p + (face * bump)[:, None] * u


@pytest.mark.slow
@pytest.mark.parametrize("turn", [0.0, 37.0, 90.0, 200.0, 311.0])
def test_a_bust_faces_the_front_whatever_the_files_axes(rng, turn):
    """The face in front: not the back of the head (the same silhouette) nor the profile (a larger one)."""
    from stoneline.labels import CREASES
    from stoneline.method.run import detect_points

    t = np.radians(turn)
    rot = np.array([[np.cos(t), -np.sin(t), 0.0], [np.sin(t), np.cos(t), 0.0], [0.0, 0.0, 1.0]])
    pts = _bust(rng) @ rot.T
    det = detect_points(pts)
    frame = object_frame(pts, normals=det.normals, relief=np.isin(det.labels, CREASES))
    face = rot @ [0.0, 1.0, 0.0]
    assert frame.toward @ face > np.cos(np.radians(3.0)), (frame.rule, frame.toward)
    assert "mirror symmetry" in frame.rule and "most relief" in frame.rule
    # the profile is the larger silhouette: the old rule would have put it in front
    assert "largest silhouette" not in frame.rule


def test_a_bust_with_y_up_faces_the_front(rng):
    """The same head in a y-up file (a mesh's convention), up given."""
    from stoneline.labels import CREASES
    from stoneline.method.run import detect_points

    pts = _bust(rng)[:, [0, 2, 1]] * [1.0, 1.0, -1.0]  # x, z, -y: up is +y, the face toward -z
    det = detect_points(pts)
    frame = object_frame(pts, up=(0.0, 1.0, 0.0), normals=det.normals, relief=np.isin(det.labels, CREASES))
    assert frame.toward @ [0.0, 0.0, -1.0] > np.cos(np.radians(3.0)), (frame.rule, frame.toward)


def test_a_sphere_lit_from_the_upper_left_is_stippled_on_its_lower_right(rng):
    """The issue's check: the stipple density in the lower-right quadrant is more than twice the upper-left one."""
    pts = sphere(rng, 40000)
    normals = pts / np.linalg.norm(pts, axis=1)[:, None]
    frame = object_frame(pts, front=(0.0, -1.0, 0.0))
    sp = mean_spacing(pts)
    sheet = compose_sheet(pts, [], frame, views=("front",), units="m", scale=20, spacing=sp, shading="stipple",
                          normals=normals)
    dots = np.array([s.points.mean(axis=0) for s in sheet.layer_strokes("SHADING")])
    (box,) = [v.bounds for v in sheet.views]
    cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
    upper_left = np.count_nonzero((dots[:, 0] < cx) & (dots[:, 1] < cy))  # sheet y points down
    lower_right = np.count_nonzero((dots[:, 0] > cx) & (dots[:, 1] > cy))
    assert lower_right > 2 * max(upper_left, 1)
    # dots are at least 0.2 mm across at print size
    size = max(np.ptp(s.points, axis=0).max() for s in sheet.layer_strokes("SHADING")) + sheet.weights["SHADING"]
    assert size >= 0.2


def _torus(rng, n=60000, big=1.0, small=0.35):
    """Points and normals of a torus about z (tube radius ``small`` about a circle of radius ``big``)."""
    u, v = rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 2 * np.pi, n)
    keep = rng.uniform(0, 1, n) < (big + small * np.cos(v)) / (big + small)  # uniform on the surface
    u, v = u[keep], v[keep]
    normal = np.c_[np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v)]
    centre = np.c_[big * np.cos(u), big * np.sin(u), np.zeros(len(u))]
    return centre + small * normal, normal


def test_a_torus_seen_from_the_side_gets_its_occluding_contours(rng):
    """Layer CONTOUR: where the surface turns away inside the outline, here the near rim of the hole."""
    from scipy.spatial import cKDTree

    from stoneline.drawing.layout import compose_sheet

    pts, normals = _torus(rng)
    tilt = np.radians(20.0)  # seen 20 degrees above its equator: the hole's near rim turns away inside the outline
    rot = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(tilt), -np.sin(tilt)], [0.0, np.sin(tilt), np.cos(tilt)]])
    pts, normals = pts @ rot.T, normals @ rot.T
    frame = object_frame(pts, up=(0.0, 0.0, 1.0), front=(0.0, -1.0, 0.0))
    sp = mean_spacing(pts)
    local = cKDTree(pts).query(pts, 5)[0][:, 4]  # the drawing's splat radius: the 4th neighbour
    sheet = compose_sheet(pts, [], frame, views=("front",), units="m", scale=20, spacing=sp, local_spacing=local)
    strokes = sheet.layer_strokes("CONTOUR")
    assert strokes, "no contour"
    (view,) = sheet.views
    got = np.vstack([s.points for s in strokes])
    hv = np.c_[(got[:, 0] - view.origin[0]) * 20 / 1000, (view.origin[1] - got[:, 1]) * 20 / 1000]  # object m
    # the analytic occluding contour inside the outline: the near half's points seen edge-on, about the hole
    hvd, nd = frame.project(pts, "front"), frame.project(normals, "front")[:, 2]
    rim = (hvd[:, 2] > 0) & (np.abs(nd) < 0.1) & (np.abs(hvd[:, 0]) < 0.5) & (np.abs(hvd[:, 1]) < 0.3)
    assert rim.sum() > 10
    d, _ = cKDTree(hv).query(hvd[rim, :2])
    assert np.quantile(d, 0.8) < 6.0 * sp  # drawn along it (the depth step lies up to a splat radius off)
    assert not sheet.layer_strokes("OUTLINE") or all(s.closed for s in sheet.layer_strokes("OUTLINE"))


def test_a_rendered_sphere_is_lit_from_the_upper_left_under_its_lines(rng, tmp_path):
    """--shading render: a grey raster per view under the lines, bright upper left, dark lower right, in the SVG."""
    from stoneline.drawing.render import write_pdf

    pts = sphere(rng, 40000)
    normals = pts / np.linalg.norm(pts, axis=1)[:, None]
    frame = object_frame(pts, front=(0.0, -1.0, 0.0))
    sheet = compose_sheet(pts, [], frame, views=("front",), units="m", scale=20, spacing=mean_spacing(pts),
                          shading="render", normals=normals)
    (im,) = sheet.images
    assert im.name == "front" and im.rgba.dtype == np.uint8 and im.rgba.shape[2] == 4
    h, w = im.rgba.shape[:2]
    grey, alpha = im.rgba[..., 0].astype(float), im.rgba[..., 3]
    ul, lr = (slice(0, h // 2), slice(0, w // 2)), (slice(h // 2, h), slice(w // 2, w))
    assert grey[ul][alpha[ul] > 0].mean() > grey[lr][alpha[lr] > 0].mean() + 60
    assert alpha[0, 0] == 0 and alpha[h // 2, w // 2] == 255  # transparent off the sphere
    write_svg(sheet, tmp_path / "r.svg")
    svg = (tmp_path / "r.svg").read_text()
    assert svg.index('inkscape:label="RENDER"') < svg.index('inkscape:label="OUTLINE"')  # under the lines
    assert "data:image/png;base64," in svg
    write_pdf(sheet, tmp_path / "r.pdf")
    assert b"/Image" in (tmp_path / "r.pdf").read_bytes() or b"/XObject" in (tmp_path / "r.pdf").read_bytes()


def test_a_hatched_sphere_has_its_strokes_on_the_lower_right(rng):
    """--shading hatch: strokes at 45 degrees where the surface is dark, none where it faces the light."""
    pts = sphere(rng, 40000)
    normals = pts / np.linalg.norm(pts, axis=1)[:, None]
    frame = object_frame(pts, front=(0.0, -1.0, 0.0))
    sheet = compose_sheet(pts, [], frame, views=("front",), units="m", scale=20, spacing=mean_spacing(pts),
                          shading="hatch", normals=normals)
    strokes = sheet.layer_strokes("SHADING")
    assert strokes
    (view,) = sheet.views
    cx, cy = (view.bounds[0] + view.bounds[2]) / 2, (view.bounds[1] + view.bounds[3]) / 2

    def length(sel):
        return sum(np.linalg.norm(s.points[1] - s.points[0]) for s in strokes if sel(s.points.mean(axis=0)))

    lower_right = length(lambda p: p[0] > cx and p[1] > cy)
    upper_left = length(lambda p: p[0] < cx and p[1] < cy)
    assert lower_right > 2 * max(upper_left, 1e-9)
    for s in strokes:  # 45 degrees, at least 1 mm
        dx, dy = s.points[1] - s.points[0]
        assert abs(abs(dx) - abs(dy)) < 1e-6 and np.hypot(dx, dy) >= 0.8


def test_a_tall_views_caption_sits_below_its_cut_letters(rng):
    column = rng.uniform(0, 1, (20000, 3)) * [40, 40, 900]  # 0.9 m tall: the cut's letters reach 6 % past it
    sp = mean_spacing(column)
    prof = [Polyline(points=np.array([[20.0, 0, 0], [20.0, 40, 0], [20.0, 40, 900], [20.0, 0, 900]]), kind=0,
                     closed=True)]
    cut = ("A", "left", np.array([20.0, 20, 450]), np.array([1.0, 0, 0]), prof)
    sheet = compose_sheet(column, [], object_frame(column, **FRONT), views=("front", "left"), units="mm",
                          spacing=sp, sections=[cut])
    letters = [lab for lab in sheet.labels if lab.text == "A"]
    caption = next(lab for lab in sheet.labels if lab.text == "front")
    assert len(letters) == 2
    assert caption.y >= max(lab.y for lab in letters) + 4.0
