"""Tests of the sheet writers (SVG, PDF, PNG, DXF): the files are standard
(ElementTree, a PDF byte scan, a PNG decoder, ezdxf with audit), geometry
reads back in paper mm (SVG) or object mm (DXF), output is deterministic,
and bad sheets raise one-line errors naming the writer."""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET

import ezdxf
import numpy as np
import pytest

from stoneline.drawing.dxf import write_dxf
from stoneline.drawing.render import write_pdf, write_png, write_svg
from stoneline.drawing.sheet import DASHES, DEFAULT_WEIGHTS, LAYERS, Label, Sheet, Stroke, scale_text
from stoneline.errors import InvalidParameterError

SVG = "{http://www.w3.org/2000/svg}"
INK = "{http://www.inkscape.org/namespaces/inkscape}"
RUN = "{urn:stoneline:run:1}"

WRITERS = {"svg": write_svg, "pdf": write_pdf, "png": write_png, "dxf": write_dxf}


def _sheet(scale=5.0):
    """A small sheet: strokes on several layers (one thick and horizontal),
    a closed one, a hidden one, and labels with XML-special characters."""
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    strokes = [
        Stroke(np.array([[20.0, 50.0], [80.0, 50.0]]), "OUTLINE"),  # thick horizontal, y = 50
        Stroke(np.array([[10.25, 10.5], [30.125, 12.0626], [40.0, 35.3334]]), "RIDGE"),
        Stroke(np.c_[50 + 10 * np.cos(t), 80 + 10 * np.sin(t)], "VALLEY", closed=True),
        Stroke(np.array([[5.0, 90.0], [95.0, 90.0], [95.0, 100.0]]), "HIDDEN"),
        Stroke(np.array([[60.0, 20.0], [70.0, 25.0]]), "BOUNDARY"),
    ]
    labels = [
        Label(50.0, 110.0, "Scale 1:5 <&> \"q\" $x$", 3.0, "middle"),
        Label(5.0, 5.0, "front", 2.5, "start", "ANNOTATION"),
        Label(95.0, 5.0, "ridge", 2.0, "end", "RIDGE"),
    ]
    meta = {"input": "lion <&>.ply", "params": {"k": 16, "r": 0.5}, "versions": ["0.1.0"],
            "note": "é ü"}
    return Sheet(width=100.0, height=120.0, scale=scale, strokes=strokes, labels=labels,
                 metadata=meta)


def _one_line(exc_info, name):
    msg = str(exc_info.value)
    assert "\n" not in msg and name in msg, msg


# --------------------------------------------------------------------- SVG


def _svg(tmp_path, sheet=None, **kw):
    path = tmp_path / "s.svg"
    write_svg(sheet or _sheet(), path, **kw)
    return path, ET.parse(path).getroot()


def _layers(root):
    return [g for g in root.iter(f"{SVG}g") if g.get(f"{INK}groupmode") == "layer"]


def _read_d(d):
    """Points and closed flag of ``M x,y L x,y ... [Z]``."""
    closed = d.endswith(" Z")
    nums = [tuple(map(float, p.split(","))) for p in re.findall(r"-?[\d.]+,-?[\d.]+", d)]
    return np.array(nums), closed


def test_svg_page_units_and_layers(tmp_path):
    sheet = _sheet()
    _, root = _svg(tmp_path, sheet)
    assert root.tag == f"{SVG}svg"
    assert root.get("width") == "100mm" and root.get("height") == "120mm"
    assert [float(v) for v in root.get("viewBox").split()] == [0, 0, 100, 120]
    groups = _layers(root)
    assert [g.get(f"{INK}label") for g in groups] == list(LAYERS)
    assert [g.get("id") for g in groups] == [f"layer-{n}" for n in LAYERS]
    for g in groups:
        name = g.get(f"{INK}label")
        assert g.get("fill") == "none"
        assert float(g.get("stroke-width")) == pytest.approx(DEFAULT_WEIGHTS[name], abs=1e-9)
        assert g.get("stroke-linecap") == "round" and g.get("stroke-linejoin") == "round"
        assert "vector-effect" not in g.attrib and "non-scaling" not in ET.tostring(g, encoding="unicode")
        if name in DASHES:
            assert [float(v) for v in g.get("stroke-dasharray").split(",")] == list(DASHES[name])
        else:
            assert g.get("stroke-dasharray") is None
        assert ("display:none" in (g.get("style") or "")) == (name == "HIDDEN")


def test_svg_custom_weights_and_show_hidden(tmp_path):
    sheet = _sheet()
    sheet.weights = dict(DEFAULT_WEIGHTS, OUTLINE=0.5, RIDGE=0.3)
    _, root = _svg(tmp_path, sheet, show_hidden=True)
    g = {g.get(f"{INK}label"): g for g in _layers(root)}
    assert float(g["OUTLINE"].get("stroke-width")) == 0.5
    assert float(g["RIDGE"].get("stroke-width")) == 0.3
    assert g["HIDDEN"].get("style") is None


def test_svg_paths_read_back(tmp_path):
    sheet = _sheet()
    _, root = _svg(tmp_path, sheet)
    g = {g.get(f"{INK}label"): g for g in _layers(root)}
    for layer in LAYERS:
        want = sheet.layer_strokes(layer)
        paths = g[layer].findall(f"{SVG}path")
        assert len(paths) == len(want)
        for el, s in zip(paths, want):
            pts, closed = _read_d(el.get("d"))
            assert el.get("d").startswith("M ") and " L " in el.get("d")
            assert closed == s.closed
            np.testing.assert_allclose(pts, s.points, rtol=0, atol=0.0005 + 1e-12)
    ridge = g["RIDGE"].find(f"{SVG}path").get("d")
    assert ridge == "M 10.25,10.5 L 30.125,12.063 40,35.333"  # fixed point, 0.001 mm
    assert "e" not in "".join(p.get("d") for p in root.iter(f"{SVG}path"))


def test_svg_text_escaped_and_sized(tmp_path):
    sheet = _sheet()
    path, root = _svg(tmp_path, sheet)
    raw = path.read_text(encoding="utf-8")
    assert "&lt;&amp;&gt;" in raw
    g = {g.get(f"{INK}label"): g for g in _layers(root)}
    texts = g["ANNOTATION"].findall(f"{SVG}text")
    assert [t.text for t in texts] == ["Scale 1:5 <&> \"q\" $x$", "front"]
    t = texts[0]
    assert float(t.get("x")) == 50 and float(t.get("y")) == 110
    assert float(t.get("font-size")) == pytest.approx(3.0 / 0.7, abs=1e-3)
    assert t.get("text-anchor") == "middle" and t.get("font-family") == "sans-serif"
    assert t.get("stroke") == "none" and t.get("fill") == "#000000"
    (r,) = g["RIDGE"].findall(f"{SVG}text")
    assert r.text == "ridge" and r.get("text-anchor") == "end"


def test_svg_metadata_round_trips(tmp_path):
    sheet = _sheet()
    _, root = _svg(tmp_path, sheet)
    run = root.find(f"{SVG}metadata/{RUN}run")
    assert json.loads(run.text) == sheet.metadata
    assert run.get("scale") == "1:5"


def test_svg_deterministic(tmp_path):
    write_svg(_sheet(), tmp_path / "a.svg")
    write_svg(_sheet(), tmp_path / "b.svg")
    assert (tmp_path / "a.svg").read_bytes() == (tmp_path / "b.svg").read_bytes()


def test_svg_empty_sheet(tmp_path):
    _, root = _svg(tmp_path, Sheet(210.0, 297.0, 10.0))
    assert len(_layers(root)) == len(LAYERS)
    assert root.find(f".//{SVG}path") is None


# ---------------------------------------------------------------- PDF, PNG


def test_pdf_is_vector_and_deterministic(tmp_path):
    write_pdf(_sheet(), tmp_path / "a.pdf")
    write_pdf(_sheet(), tmp_path / "b.pdf")
    data = (tmp_path / "a.pdf").read_bytes()
    assert data.startswith(b"%PDF")
    assert b"/Subtype /Image" not in data  # no raster XObject
    assert b"/CreationDate" not in data
    assert data == (tmp_path / "b.pdf").read_bytes()
    # page size in points = mm * 72 / 25.4
    box = re.search(rb"/MediaBox \[\s*0 0 ([\d.]+) ([\d.]+)\s*\]", data)
    assert float(box.group(1)) == pytest.approx(100 * 72 / 25.4, abs=0.01)
    assert float(box.group(2)) == pytest.approx(120 * 72 / 25.4, abs=0.01)


def test_png_size_pixels_and_metadata(tmp_path):
    from PIL import Image

    path = tmp_path / "a.png"
    write_png(_sheet(), path, dpi=300)
    with Image.open(path) as im:
        w, h = im.size
        info = dict(im.info)
        a = np.asarray(im.convert("RGB")).astype(int)
    assert abs(w - 100 / 25.4 * 300) <= 1 and abs(h - 120 / 25.4 * 300) <= 1
    px = lambda x, y: a[int(round(y / 25.4 * 300)), int(round(x / 25.4 * 300))]  # noqa: E731
    assert px(50, 50).max() < 80  # on the thick horizontal stroke (y = 50 mm)
    assert px(50, 47).min() == 255 and px(2, 2).min() == 255  # white paper elsewhere
    assert px(20, 90).min() == 255  # the HIDDEN stroke is not drawn
    assert json.loads(info["stoneline"]) == _sheet().metadata
    assert "Software" not in info
    write_png(_sheet(), tmp_path / "b.png", dpi=300)
    assert path.read_bytes() == (tmp_path / "b.png").read_bytes()


def test_png_show_hidden_and_dpi(tmp_path):
    from PIL import Image

    path = tmp_path / "h.png"
    write_png(_sheet(), path, dpi=100, show_hidden=True)
    with Image.open(path) as im:
        assert abs(im.size[0] - 100 / 25.4 * 100) <= 1
        a = np.asarray(im.convert("RGB")).astype(int)
    row = a[int(round(90 / 25.4 * 100)), : int(40 / 25.4 * 100)]  # left of the VALLEY circle
    assert row.min() < 200  # dashed grey HIDDEN line drawn


def test_png_dollar_label_is_plain_text(tmp_path):
    # a "$" pair must not switch to mathtext: the dollars are drawn as glyphs,
    # and a pair that is not valid mathtext ("$x^$") must not make the writers fail
    from PIL import Image

    def ink_width(text):
        path = tmp_path / "w.png"
        write_png(Sheet(60.0, 20.0, 1.0, labels=[Label(5, 10, text, 3.0)]), path, dpi=200)
        with Image.open(path) as im:
            cols = np.flatnonzero((np.asarray(im.convert("L")) < 128).any(axis=0))
        return cols.max() - cols.min() + 1

    # mathtext would draw "$5$" as the "5" alone; as plain text it is three glyphs wide
    assert ink_width("$5$") > 2.5 * ink_width("5")
    sheet = Sheet(50.0, 20.0, 1.0, labels=[Label(5, 10, "cost $5 and $", 3.0), Label(5, 15, "pay $x^$ now", 3.0)])
    write_png(sheet, tmp_path / "d.png", dpi=72)
    write_pdf(sheet, tmp_path / "d.pdf")
    assert (tmp_path / "d.png").stat().st_size > 0 and (tmp_path / "d.pdf").read_bytes().startswith(b"%PDF")


# --------------------------------------------------------------------- DXF


def test_dxf_reads_back_in_object_mm(tmp_path):
    sheet = _sheet(scale=5.0)
    path = tmp_path / "a.dxf"
    write_dxf(sheet, path)
    doc = ezdxf.readfile(path)
    assert not doc.audit().has_errors
    assert doc.dxfversion == "AC1024"  # R2010
    assert doc.header["$INSUNITS"] == 4 and doc.header["$MEASUREMENT"] == 1
    msp = doc.modelspace()
    polys = list(msp.query("LWPOLYLINE"))
    assert len(polys) == len(sheet.strokes)
    by_layer = {}
    for e in polys:
        by_layer.setdefault(e.dxf.layer, []).append(e)
    for layer in LAYERS:
        want = sheet.layer_strokes(layer)
        got = by_layer.get(layer, [])
        assert len(got) == len(want)
        for e, s in zip(got, want):
            xy = np.array([(x, y) for x, y in e.get_points("xy")])
            np.testing.assert_allclose(xy[:, 0], s.points[:, 0] * 5.0, rtol=0, atol=1e-9)
            np.testing.assert_allclose(xy[:, 1], (120.0 - s.points[:, 1]) * 5.0, rtol=0, atol=1e-9)
            assert e.closed == s.closed
    texts = list(msp.query("TEXT"))
    assert len(texts) == len(sheet.labels)
    t = next(t for t in texts if t.dxf.text.startswith("Scale"))
    assert t.dxf.text == sheet.labels[0].text and t.dxf.layer == "ANNOTATION"
    assert t.dxf.height == pytest.approx(3.0 * 5.0)
    assert t.dxf.halign == 1  # CENTER, on the baseline
    assert tuple(t.dxf.align_point)[:2] == pytest.approx((250.0, 50.0))


def test_dxf_layers_and_properties(tmp_path):
    sheet = _sheet(scale=2.5)
    sheet.metadata["long"] = "a b" * 200  # forces chunked metadata
    path = tmp_path / "a.dxf"
    write_dxf(sheet, path)
    doc = ezdxf.readfile(path)
    assert not doc.audit().has_errors
    lay = {layer.dxf.name: layer for layer in doc.layers}
    assert [n for n in lay if n in LAYERS] == list(LAYERS)
    assert {n: lay[n].dxf.lineweight for n in LAYERS} == {
        "SHADING": 20, "HIDDEN": 18, "CONTOUR": 18, "VALLEY": 18, "BOUNDARY": 25, "RIDGE": 25, "OUTLINE": 35,
        "SECTION": 35, "ANNOTATION": 18}
    assert lay["HIDDEN"].dxf.linetype == "DASHED" and lay["HIDDEN"].is_off()
    assert all(lay[n].dxf.linetype == "Continuous" and lay[n].is_on() for n in LAYERS if n != "HIDDEN")
    assert "DASHED" in doc.linetypes
    props = dict(doc.header.custom_vars)
    assert props["scale"] == "1:2.5"
    keys = [k for k in props if k.startswith("stoneline")]
    assert keys == [f"stoneline{i}" for i in range(1, len(keys) + 1)] and len(keys) > 1
    assert all(len(props[k]) <= 250 for k in keys)
    assert json.loads("".join(props[k] for k in keys)) == sheet.metadata


@pytest.mark.parametrize("scale, text", [(0.5, "2:1"), (0.1, "10:1"), (1 / 3, "3:1"), (1.0, "1:1"), (2.5, "1:2.5"),
                                         (5.0, "1:5"), (1e6, "1:1000000")])
def test_every_writer_writes_the_scale_as_the_sheet_does(tmp_path, scale, text):
    assert scale_text(scale) == text
    sheet = _sheet(scale=scale)
    write_svg(sheet, tmp_path / "a.svg")
    run = ET.parse(tmp_path / "a.svg").getroot().find(f"{SVG}metadata/{RUN}run")
    assert run.get("scale") == text
    write_pdf(sheet, tmp_path / "a.pdf")
    assert f"(stoneline drawing, scale {text})".encode() in (tmp_path / "a.pdf").read_bytes()
    write_dxf(sheet, tmp_path / "a.dxf")
    assert dict(ezdxf.readfile(tmp_path / "a.dxf").header.custom_vars)["scale"] == text


def test_dxf_short_metadata_single_property(tmp_path):
    sheet = Sheet(100.0, 100.0, 10.0, metadata={"a": 1})
    write_dxf(sheet, tmp_path / "a.dxf")
    props = dict(ezdxf.readfile(tmp_path / "a.dxf").header.custom_vars)
    assert props == {"scale": "1:10", "stoneline": '{"a":1}'}


def test_dxf_nearest_lineweight_and_show_hidden(tmp_path):
    sheet = _sheet()
    sheet.weights = dict(DEFAULT_WEIGHTS, OUTLINE=0.37, RIDGE=0.1)
    write_dxf(sheet, tmp_path / "a.dxf", show_hidden=True)
    doc = ezdxf.readfile(tmp_path / "a.dxf")
    assert doc.layers.get("OUTLINE").dxf.lineweight == 35
    assert doc.layers.get("RIDGE").dxf.lineweight == 9  # 0.09 and 0.13 are standard; 0.10 is nearer 0.09
    assert doc.layers.get("HIDDEN").is_on()


def test_dxf_deterministic(tmp_path):
    write_dxf(_sheet(), tmp_path / "a.dxf")
    write_dxf(_sheet(), tmp_path / "b.dxf")
    assert (tmp_path / "a.dxf").read_bytes() == (tmp_path / "b.dxf").read_bytes()
    assert ezdxf.options.write_fixed_meta_data_for_testing is False  # switch restored


# ----------------------------------------------------------------- errors


def _bad(kind):
    s = _sheet()
    if kind == "layer":
        s.strokes.append(Stroke(np.zeros((2, 2)), "OUTLNE"))
    elif kind == "short":
        s.strokes.append(Stroke(np.zeros((1, 2)), "RIDGE"))
    elif kind == "nan":
        s.strokes.append(Stroke(np.array([[0.0, 1.0], [np.nan, 2.0]]), "RIDGE"))
    elif kind == "inf":
        s.strokes.append(Stroke(np.array([[0.0, 1.0], [np.inf, 2.0]]), "RIDGE"))
    elif kind == "3d":
        s.strokes.append(Stroke(np.zeros((3, 3)), "RIDGE"))
    elif kind == "scale0":
        s.scale = 0.0
    elif kind == "scaleneg":
        s.scale = -5.0
    elif kind == "width":
        s.width = float("nan")
    elif kind == "label_layer":
        s.labels.append(Label(1, 1, "x", 2.0, layer="TEXT"))
    elif kind == "anchor":
        s.labels.append(Label(1, 1, "x", 2.0, anchor="left"))
    elif kind == "label_size":
        s.labels.append(Label(1, 1, "x", 0.0))
    elif kind == "newline":
        s.labels.append(Label(1, 1, "two\nlines", 2.0))
    elif kind == "weight":
        s.weights = dict(DEFAULT_WEIGHTS, OUTLINE=-1.0)
    elif kind == "weight_missing":
        s.weights = {k: v for k, v in DEFAULT_WEIGHTS.items() if k != "RIDGE"}
    elif kind == "meta":
        s.metadata = {"x": object()}
    elif kind == "meta_nan":
        s.metadata = {"x": float("nan")}
    return s


@pytest.mark.parametrize("fmt", list(WRITERS))
@pytest.mark.parametrize("kind", ["layer", "short", "nan", "inf", "3d", "scale0", "scaleneg", "width",
                                  "label_layer", "anchor", "label_size", "newline", "weight",
                                  "weight_missing", "meta", "meta_nan"])
def test_invalid_sheets_raise_naming_the_writer(tmp_path, fmt, kind):
    path = tmp_path / f"x.{fmt}"
    with pytest.raises(InvalidParameterError) as ei:
        WRITERS[fmt](_bad(kind), path)
    _one_line(ei, f"write_{fmt}")
    assert not path.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("fmt", list(WRITERS))
def test_not_a_sheet_and_unwritable_path(tmp_path, fmt):
    with pytest.raises(InvalidParameterError) as ei:
        WRITERS[fmt]({"width": 1}, tmp_path / "x")
    _one_line(ei, f"write_{fmt}")
    target = tmp_path / "missing" / f"x.{fmt}"
    with pytest.raises(InvalidParameterError) as ei:
        WRITERS[fmt](_sheet(), target)
    _one_line(ei, str(target))


def test_png_bad_dpi(tmp_path):
    for dpi in (0, -1, float("nan"), "300"):
        with pytest.raises(InvalidParameterError) as ei:
            write_png(_sheet(), tmp_path / "x.png", dpi=dpi)
        _one_line(ei, "write_png")


def test_failed_write_leaves_existing_file(tmp_path):
    path = tmp_path / "keep.svg"
    path.write_text("old")
    with pytest.raises(InvalidParameterError):
        write_svg(_bad("nan"), path)
    assert path.read_text() == "old"
