"""The self-contained HTML viewer (stoneline.drawing.html.viewer_html / write_viewer) and its assets."""

from __future__ import annotations

import base64
import fnmatch
import json
import re
import shutil
import subprocess
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest

from stoneline.drawing import viewer_assets
from stoneline.drawing.html import viewer_html, write_viewer
from stoneline.errors import InvalidParameterError
from stoneline.geometry.lines import Polyline
from stoneline.labels import LABEL_COLORS

GEO = np.array([512_345.0, 4_212_345.0, 312.0])  # a georeferenced origin (UTM-like metres)


def _scene(n=5000, seed=3, offset=GEO, circle=400):
    """Points on a sphere of radius 2 around ``offset`` and three great circles on it."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    pts = 2.0 * d + offset
    t = np.linspace(0, 2 * np.pi, circle, endpoint=False)
    z = np.zeros_like(t)
    lines = [
        Polyline(np.c_[2 * np.cos(t), 2 * np.sin(t), z] + offset, 1, closed=True),
        Polyline(np.c_[2 * np.cos(t), z, 2 * np.sin(t)] + offset, 2, closed=True),
        Polyline(np.c_[z[: circle // 2], 2 * np.cos(t[: circle // 2]), 2 * np.sin(t[: circle // 2])] + offset, 3),
    ]
    return pts, lines


def _header(text):
    m = re.search(r'<script type="application/json" id="stoneline-header">(.*?)</script>', text, re.S)
    assert m is not None
    return json.loads(m.group(1))


def _buffer(text, name, dtype):
    m = re.search(rf'<script type="application/octet-stream" id="stoneline-{name}">(.*?)</script>', text, re.S)
    if m is None:
        return None
    return np.frombuffer(base64.b64decode(m.group(1)), dtype=dtype)


def test_writes_one_self_contained_file(tmp_path):
    pts, lines = _scene()
    out = tmp_path / "view.html"
    write_viewer(out, pts, lines, title="Stele 7", metadata={"radius": 0.01, "file": "stele.ply"})
    assert [p.name for p in tmp_path.iterdir()] == ["view.html"]  # no temp file or side file left
    text = out.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    assert "http://" not in text and "https://" not in text
    assert "src=" not in text  # no external script, image or frame
    assert "@import" not in text and "url(" not in text
    assert "WebGL" in text and "stonelineReady" in text
    assert "<title>Stele 7</title>" in text
    assert "<details" in text and "&quot;radius&quot;" not in text and '"radius": 0.01' in text


def test_payload_matches_inputs(tmp_path):
    pts, lines = _scene(n=3000)
    out = tmp_path / "v.html"
    write_viewer(out, pts, lines)
    text = out.read_text(encoding="utf-8")
    h = _header(text)
    assert h["format"] == "stoneline-viewer"
    assert h["points"] == {"total": 3000, "count": 3000, "seed": 0, "colors": False}
    # closed loops of 400 vertices have 400 segments; the open half circle 199
    assert {k: h["lines"][k]["segments"] for k in ("ridge", "valley", "boundary")} == \
        {"ridge": 400, "valley": 400, "boundary": 199}
    assert {k: h["lines"][k]["vertices"] for k in ("ridge", "valley", "boundary")} == \
        {"ridge": 400, "valley": 400, "boundary": 200}
    assert [h["lines"][k]["first"] for k in ("ridge", "valley", "boundary")] == [0, 800, 1600]
    assert h["colors"]["ridge"] == LABEL_COLORS[1].tolist()
    assert h["colors"]["valley"] == LABEL_COLORS[2].tolist()
    assert h["colors"]["boundary"] == LABEL_COLORS[3].tolist()

    p = _buffer(text, "points", "<f4")
    seg = _buffer(text, "lines", "<f4")
    assert _buffer(text, "colors", "u1") is None
    assert p.size == 3 * 3000 == h["buffers"]["points"]["bytes"] // 4
    assert seg.size == 3 * 2 * (400 + 400 + 199) == 3 * h["buffers"]["lines"]["shape"][0]
    # centred in float64 before the float32 cast: the georeferenced cloud keeps its precision
    center = np.array(h["center"])
    np.testing.assert_allclose(center, (pts.min(0) + pts.max(0)) / 2)
    np.testing.assert_allclose(p.reshape(-1, 3) + center, pts, rtol=0, atol=1e-6)
    ridge = seg.reshape(-1, 2, 3)[:400]
    np.testing.assert_allclose(ridge[:, 0] + center, lines[0].points, rtol=0, atol=1e-6)
    np.testing.assert_allclose(ridge[-1, 1] + center, lines[0].points[0], rtol=0, atol=1e-6)  # closing
    assert 1.9 < h["radius"] < 2.2


def test_colors_are_embedded(tmp_path):
    pts, lines = _scene(n=500)
    cols = np.random.default_rng(0).integers(0, 256, (500, 3))  # int64 0..255 is accepted
    out = tmp_path / "v.html"
    write_viewer(out, pts, lines, colors=cols)
    text = out.read_text(encoding="utf-8")
    assert _header(text)["points"]["colors"] is True
    np.testing.assert_array_equal(_buffer(text, "colors", "u1").reshape(-1, 3), cols)


def test_subsample_capped_and_deterministic(tmp_path):
    pts, lines = _scene(n=4000)
    cols = np.random.default_rng(1).integers(0, 256, (4000, 3)).astype(np.uint8)
    a, b, c = tmp_path / "a.html", tmp_path / "b.html", tmp_path / "c.html"
    write_viewer(a, pts, lines, colors=cols, max_points=1000, title="t", metadata={"k": [1, 2]})
    write_viewer(b, pts, lines, colors=cols, max_points=1000, title="t", metadata={"k": [1, 2]})
    write_viewer(c, pts, lines, colors=cols, max_points=1000, title="t", metadata={"k": [1, 2]}, seed=1)
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() != c.read_bytes()
    text = a.read_text(encoding="utf-8")
    h = _header(text)
    assert h["points"]["count"] == 1000 and h["points"]["total"] == 4000
    p = _buffer(text, "points", "<f4").reshape(-1, 3).astype(np.float64) + np.array(h["center"])
    assert len(p) == 1000
    # the kept points are input points, in input order, and they keep their colours
    d = np.linalg.norm(pts[None, :, :] - p[:, None, :], axis=2)
    idx = d.argmin(axis=1)
    assert d.min(axis=1).max() < 1e-6 and len(np.unique(idx)) == 1000 and np.all(np.diff(idx) > 0)
    np.testing.assert_array_equal(_buffer(text, "colors", "u1").reshape(-1, 3), cols[idx])
    # under the cap, everything is kept
    write_viewer(a, pts[:800], [], max_points=1000)
    assert _header(a.read_text(encoding="utf-8"))["points"]["count"] == 800


def test_title_and_metadata_are_escaped(tmp_path):
    pts, lines = _scene(n=200)
    evil = "</script><b>x</b><!-- & \u2028"
    out = tmp_path / "v.html"
    write_viewer(out, pts, lines, title=evil,
                 metadata={"note": evil, "</script>": np.float32(1.5), "nan": float("nan"),
                           "arr": np.arange(3), "set": {"b", "a"}})
    text = out.read_text(encoding="utf-8")
    assert "<b>" not in text and "<!--" not in text
    # every </script> closes one of our own <script> blocks
    assert text.count("</script") == text.count("<script") == 4  # header, points, lines, code
    assert "<title>&lt;/script&gt;&lt;b&gt;x&lt;/b&gt;&lt;!-- &amp; \u2028</title>" in text
    h = _header(text)
    assert h["title"] == evil
    assert h["metadata"] == {"note": evil, "</script>": 1.5, "nan": "nan", "arr": [0, 1, 2], "set": ["a", "b"]}


def test_html_size_for_a_full_cloud(tmp_path):
    """300k points + 20k line vertices: about 4 bytes of base64 per 3 raw bytes."""
    pts, lines = _scene(n=320_000, circle=10_000)  # 10k + 10k + 5k = 25k line vertices
    lines = lines[:2]  # 20k vertices
    out = tmp_path / "big.html"
    write_viewer(out, pts, lines)
    size = out.stat().st_size
    raw = 300_000 * 12 + 2 * 20_000 * 12  # float32 points + segment vertex pairs
    assert raw * 4 / 3 < size < raw * 4 / 3 + 60_000


@pytest.mark.parametrize("kwargs, match", [
    (dict(points=np.zeros((0, 3))), r"write_viewer: points must have shape \(n >= 1, 3\)"),
    (dict(points=np.zeros((5, 2))), r"write_viewer: points must have shape"),
    (dict(points=np.array([[0, 0, np.nan]])), r"write_viewer: points holds NaN"),
    (dict(points="abc"), r"write_viewer: points"),
    (dict(polylines=[np.zeros((3, 3))]), r"write_viewer: polylines\[0\] must be a Polyline"),
    (dict(polylines=Polyline(np.zeros((2, 3)), 1)), r"write_viewer: polylines must be a list"),
    (dict(polylines=[Polyline(np.zeros((2, 3)), 7)]), r"write_viewer: polylines\[0\]\.kind"),
    (dict(polylines=[Polyline(np.array([[0, 0, 0], [np.inf, 0, 0]]), 1)]), r"write_viewer: polylines\[0\]"),
    (dict(colors=np.zeros((4, 3), np.uint8)), r"write_viewer: colors must have shape \(10, 3\)"),
    (dict(colors=np.zeros((10, 3))), r"write_viewer: colors must be uint8"),
    (dict(colors=np.full((10, 3), 300)), r"write_viewer: colors must be 0-255"),
    (dict(max_points=0), r"write_viewer: max_points"),
    (dict(max_points=True), r"write_viewer: max_points"),
    (dict(seed=-1), r"write_viewer: seed"),
    (dict(title=3), r"write_viewer: title"),
    (dict(metadata=[1, 2]), r"write_viewer: metadata must be a dict"),
])
def test_invalid_inputs(tmp_path, kwargs, match):
    args = dict(points=np.random.default_rng(0).normal(size=(10, 3)), polylines=[])
    args.update(kwargs)
    out = tmp_path / "v.html"
    with pytest.raises(InvalidParameterError, match=match):
        write_viewer(out, args.pop("points"), args.pop("polylines"), **args)
    assert not out.exists()


def test_unwritable_path(tmp_path):
    with pytest.raises(InvalidParameterError, match="write_viewer: .*cannot write output"):
        write_viewer(tmp_path / "no" / "such" / "dir.html", np.zeros((1, 3)), [])


def test_single_point_no_lines(tmp_path):
    out = tmp_path / "one.html"
    write_viewer(out, np.array([[1.0, 2.0, 3.0]]), [])
    h = _header(out.read_text(encoding="utf-8"))
    assert h["points"]["count"] == 1 and h["center"] == [1.0, 2.0, 3.0] and h["radius"] == 1.0
    assert all(h["lines"][k]["segments"] == 0 for k in ("ridge", "valley", "boundary"))


# ------------------------------------------------------------ headless browser


def _browser():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        exe = shutil.which(name)
        if exe is None:
            continue
        try:  # Ubuntu's "chromium-browser" may be a stub asking for snap
            ok = subprocess.run([exe, "--version"], capture_output=True, timeout=30).returncode == 0
        except (OSError, subprocess.TimeoutExpired):
            ok = False
        if ok:
            return exe
    return None


def _run_browser(exe, tmp_path, *args):
    cmd = [exe, "--headless=new", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
           "--use-angle=swiftshader", "--hide-scrollbars", "--no-first-run", "--disable-extensions",
           f"--user-data-dir={tmp_path / 'profile'}", "--window-size=800,600", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


@pytest.fixture
def browser():
    exe = _browser()
    if exe is None:
        pytest.skip("no headless chromium")
    return exe


def test_browser_screenshot_is_not_blank(tmp_path, browser):
    from PIL import Image

    pts, lines = _scene(n=20_000, circle=600)
    page = tmp_path / "view.html"
    write_viewer(page, pts, lines, title="</script><b>x</b>", metadata={"n": 20000})
    png = tmp_path / "out.png"
    r = _run_browser(browser, tmp_path, f"--screenshot={png}", page.as_uri())
    assert png.exists(), r.stderr[-2000:]
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert img.shape[:2] == (600, 800)
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 1
    red, green, blue = (img[:, 340:, i] for i in range(3))  # right of the control panel: the view only
    reddish = (red > 150) & (green < 100) & (blue < 100)
    bluish = (blue > 150) & (red < 100) & (green < 140)
    greyish = (np.abs(red - green) < 10) & (np.abs(green - blue) < 10) & (red > 90) & (red < 215)
    grey_pixels = int(greyish.sum())
    assert grey_pixels > 20_000, f"only {grey_pixels} grey pixels: is WebGL drawing?"
    assert reddish.sum() > 50 and bluish.sum() > 20, \
        f"line colours missing: {int(reddish.sum())} red, {int(bluish.sum())} blue pixels"


def test_browser_runs_the_script_and_handlers(tmp_path, browser):
    """Load the page, drive the controls with synthetic events, dump the DOM."""
    pts, lines = _scene(n=2000)
    page = tmp_path / "view.html"
    write_viewer(page, pts, lines, title="</script><b>x</b>")
    probe = """<script>
(function () {
  var errors = [];
  window.addEventListener("error", function (e) { errors.push(String(e.message)); });
  var out = {};
  try {
    var v = window.stonelineViewer, c = document.getElementById("view");
    out.ready = window.stonelineReady === true;
    var yaw = v.camera.yaw, dist = v.camera.dist, tx = v.camera.target[0];
    function pe(type, x, y, extra) {
      var o = {pointerId: 7, clientX: x, clientY: y, button: 0, buttons: 1, bubbles: true, cancelable: true};
      for (var k in extra) { o[k] = extra[k]; }
      c.dispatchEvent(new PointerEvent(type, o));
    }
    pe("pointerdown", 400, 300, {}); pe("pointermove", 460, 320, {}); pe("pointerup", 460, 320, {});
    out.orbited = v.camera.yaw !== yaw;
    pe("pointerdown", 400, 300, {button: 2}); pe("pointermove", 440, 300, {}); pe("pointerup", 440, 300, {});
    out.panned = v.camera.target[0] !== tx;
    c.dispatchEvent(new WheelEvent("wheel", {deltaY: 200, bubbles: true, cancelable: true}));
    out.zoomed = v.camera.dist > dist;
    document.getElementById("show-points").click();
    out.hidPoints = v.show.points === false;
    c.dispatchEvent(new MouseEvent("dblclick", {bubbles: true}));
    out.reset = Math.abs(v.camera.yaw - yaw) < 1e-12 && v.camera.target[0] === 0;
    document.getElementById("up").value = "y";
    document.getElementById("up").dispatchEvent(new Event("change"));
    out.upY = v.camera.up === "y";
    v.draw();
  } catch (e) { errors.push(String(e)); }
  out.errors = errors;
  document.documentElement.setAttribute("data-probe", JSON.stringify(out));
})();
</script>
"""
    text = page.read_text(encoding="utf-8")
    page.write_text(text.replace("</body>", probe + "</body>"), encoding="utf-8")
    r = _run_browser(browser, tmp_path, "--dump-dom", page.as_uri())
    dom = r.stdout
    html_tag = re.search(r"<html[^>]*>", dom)
    assert html_tag is not None, r.stderr[-2000:]
    assert 'data-stoneline-ready="1"' in html_tag.group(0), (dom[:500], r.stderr[-2000:])
    assert "data-stoneline-error" not in html_tag.group(0)
    m = re.search(r"data-probe=\"([^\"]*)\"", dom)
    assert m is not None, r.stderr[-2000:]
    import html as _html
    probe_out = json.loads(_html.unescape(m.group(1)))
    assert probe_out == {"ready": True, "orbited": True, "panned": True, "zoomed": True, "hidPoints": True,
                         "reset": True, "upY": True, "errors": []}
    assert "<b>x</b>" not in dom  # the title stayed text


def test_browser_without_webgl_shows_a_message(tmp_path, browser):
    pts, lines = _scene(n=500)
    page = tmp_path / "view.html"
    write_viewer(page, pts, lines)
    r = _run_browser(browser, tmp_path, "--disable-3d-apis", "--dump-dom", page.as_uri())
    assert "WebGL is not available" in r.stdout, r.stderr[-2000:]
    html_tag = re.search(r"<html[^>]*>", r.stdout)
    assert html_tag is not None and "data-stoneline-error" in html_tag.group(0)
    assert 'id="message">WebGL is not available' in r.stdout  # shown, not hidden


# ------------------------------------------------------------ the page's assets (docs/viewer.md)

STATIC_DIR = Path(__file__).resolve().parents[2] / "src" / "stoneline" / "studio" / "static"


def _package_data_globs():
    tomllib = pytest.importorskip("tomllib")
    pyproject = Path(__file__).resolve().parents[2] / "pyproject.toml"
    return tomllib.loads(pyproject.read_text(encoding="utf-8"))["tool"]["setuptools"]["package-data"]["stoneline"]


def test_viewer_html_is_the_page_write_viewer_writes(tmp_path):
    pts, lines = _scene(n=700)
    out = tmp_path / "v.html"
    write_viewer(out, pts, lines, title="t", metadata={"k": 1})
    text = viewer_html(pts, lines, title="t", metadata={"k": 1})
    assert out.read_bytes() == text.encode("utf-8")
    with pytest.raises(InvalidParameterError, match="write_viewer: seed"):
        viewer_html(pts, lines, seed=-1)


def test_assets_are_package_data_inlined_verbatim_and_free_of_closing_tags(tmp_path):
    globs = _package_data_globs()
    text = viewer_html(*_scene(n=300))
    for name, forbidden in viewer_assets.ASSETS.items():
        res = files("stoneline.drawing") / "viewer" / name
        assert res.is_file(), name
        assert any(fnmatch.fnmatch(f"drawing/viewer/{name}", g) for g in globs), (name, globs)
        body = res.read_text(encoding="utf-8")
        assert body == viewer_assets.asset(name) and body.endswith("\n") and "\r" not in body
        assert "</script" not in body.lower() and "</style" not in body.lower() and "<!--" not in body, name
        assert {"</script", "<!--"} <= set(forbidden) or {"</style", "<!--"} <= set(forbidden)
        tag = "script" if name.endswith(".js") else "style"
        assert text.count(f"<{tag}>\n{body}</{tag}>\n") == 1, name  # inlined as is, once
    assert viewer_assets.script() in text


@pytest.mark.parametrize("bad", ["var s = '</script>';", "var s = '</SCRIPT >';", "// <!-- old browsers"])
def test_an_asset_that_would_break_the_page_is_refused(bad):
    with pytest.raises(viewer_assets.AssetError, match=r"viewer asset viewer.js: holds .* on line 2"):
        viewer_assets.check_inline("viewer.js", "var ok = 1;\n" + bad + "\n", viewer_assets.ASSETS["viewer.js"])
    with pytest.raises(viewer_assets.AssetError, match="unknown"):
        viewer_assets.asset("other.js")


def _imports(text):
    """``[(names, alias, module)]`` of a module's ``import {a, b} from "./m.js"`` and ``import * as m``."""
    out = []
    for names, alias, mod in re.findall(r'^import\s+(?:\{([^}]*)\}|\*\s+as\s+(\w+))\s+from\s+"([^"]+)";', text, re.M):
        out.append(([n.strip() for n in names.split(",") if n.strip()], alias or None, mod))
    return out


def _exports(text):
    return set(re.findall(r"^export\s+(?:function|const|let|var)\s+([\w$]+)", text, re.M))


def test_studio_modules_import_files_of_static_and_names_they_export():
    index = (STATIC_DIR / "index.html").read_text(encoding="utf-8")
    entries = re.findall(r'<script type="module" src="/static/([\w.-]+)"></script>', index)
    assert entries == ["studio.js"] and "<script>" not in index and "<script src" not in index
    globs = _package_data_globs()
    reached, todo = set(), list(entries)
    while todo:
        name = todo.pop()
        if name in reached:
            continue
        reached.add(name)
        assert (STATIC_DIR / name).is_file(), name
        assert any(fnmatch.fnmatch(f"studio/static/{name}", g) for g in globs), name
        text = (STATIC_DIR / name).read_text(encoding="utf-8")
        for names, alias, mod in _imports(text):
            assert re.fullmatch(r"\./[\w-]+\.js", mod), (name, mod)  # flat: the server serves /static/NAME only
            target = mod[2:]
            exported = _exports((STATIC_DIR / target).read_text(encoding="utf-8"))
            used = names if alias is None else set(re.findall(rf"\b{alias}\.(\w+)\(", text))  # m.f(...)
            assert set(used) <= exported, (name, target, set(used) - exported)
            todo.append(target)
    assert reached == {p.name for p in STATIC_DIR.glob("*.js")}  # no module left out, none unused


def test_every_static_file_is_served():
    from stoneline.studio import server

    names = {p.name for p in STATIC_DIR.iterdir() if p.is_file()}
    assert names <= set(server.STATIC)
    assert all(Path(n).suffix in server._TYPES for n in names)


def test_javascript_parses_with_node():
    node = shutil.which("node")
    if node is None:
        pytest.skip("no node on this machine")
    viewer_js = files("stoneline.drawing") / "viewer" / "viewer.js"
    r = subprocess.run([node, "--check", str(viewer_js)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    for path in sorted(STATIC_DIR.glob("*.js")):
        r = subprocess.run([node, "--input-type=module", "--check"], input=path.read_text(encoding="utf-8"),
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, (path.name, r.stderr)
