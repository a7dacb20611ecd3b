"""Writing a :class:`~stoneline.drawing.sheet.Sheet` as a 2D DXF in the object's real millimetres.

:func:`sheet_dxf` makes the file's bytes, :func:`write_dxf` writes them;
the sheet is validated as for the other formats (:mod:`stoneline.drawing.render`).
"""

from __future__ import annotations

import os

import numpy as np

from stoneline.drawing.render import _BLOCK_KEYS, _check_path, _check_sheet, _title_block
from stoneline.drawing.sheet import DASHES, LAYER_ACI, LAYERS, Sheet, scale_text
from stoneline.io.writers import write_output

__all__ = ["sheet_dxf", "write_dxf"]

#: Longest value of one DXF custom property holding metadata JSON.
DXF_CHUNK = 250



def _lineweight(mm: float) -> int:
    """The standard DXF lineweight (1/100 mm) nearest to ``mm`` (0.35 -> 35)."""
    from ezdxf.lldxf.const import VALID_DXF_LINEWEIGHTS

    valid = [v for v in VALID_DXF_LINEWEIGHTS if v > 0]
    return min(valid, key=lambda v: (abs(v - mm * 100.0), v))


def _chunks(text: str, size: int = DXF_CHUNK) -> list[str]:
    """Split ``text`` into pieces of <= ``size`` characters, none starting or
    ending with a space where that can be avoided (DXF readers may strip them)."""
    out, i = [], 0
    while i < len(text):
        j = min(i + size, len(text))
        if j < len(text):
            k = j
            while k > i + 1 and (text[k - 1] == " " or text[k] == " "):
                k -= 1
            if k > i + 1:
                j = k
        out.append(text[i:j])
        i = j
    return out


def _add_lwpolyline(msp, x: np.ndarray, y: np.ndarray, closed: bool, layer: str):
    """``msp.add_lwpolyline`` of the points (x, y), without its loop over the points.

    ezdxf keeps the points of an LWPOLYLINE as an (m, 5) float64 array of
    (x, y, start width, end width, bulge): it is filled at once (the file is
    the same).  With an ezdxf that stores them otherwise, the points go
    through ``set_points``.
    """
    e = msp.add_lwpolyline([], format="xy", close=closed, dxfattribs={"layer": layer})
    store = getattr(e, "lwpoints", None)
    values = getattr(store, "values", None)
    if isinstance(values, np.ndarray) and values.ndim == 2 and values.shape[1] == 5:
        v = np.zeros((len(x), 5), dtype=np.float64)
        v[:, 0] = x
        v[:, 1] = y
        store.values = v
    else:  # pragma: no cover - another ezdxf layout
        e.set_points(np.column_stack([x, y]).tolist(), format="xy")
    return e


def sheet_dxf(sheet: Sheet, *, show_hidden: bool = False, reproducible: bool = True) -> bytes:
    """A sheet as a 2D DXF R2010 drawing in the object's real millimetres: the file's bytes.

    Model space is 1:1 in mm of the object: a sheet point ``(x, y)`` (mm on
    paper, y down) is at ``(x * scale, (height - y) * scale)``; ``$INSUNITS``
    is 4 (mm), ``$MEASUREMENT`` 1 (metric), and the active viewport shows
    the whole sheet.  Layers are :data:`LAYERS` with :data:`LAYER_ACI`
    colours and lineweights from ``sheet.weights`` (the nearest standard
    DXF lineweight: these are printed widths, so they are not scaled); the
    dashed layers of :data:`DASHES` use the linetype ``DASHED``, whose
    pattern is the sheet's dashes times the scale (so that they print at
    their sheet length at 1:N with ``$LTSCALE`` 1).  Every stroke becomes
    one ``LWPOLYLINE`` on its layer (closed flag for closed strokes), layer
    by layer in :data:`LAYERS` order and in sheet order within a layer;
    every label one ``TEXT`` (height ``size * scale``, alignment LEFT,
    CENTER or RIGHT on the baseline by anchor).  Custom drawing properties:
    ``scale`` (``"1:N"``, or ``"N:1"`` for an enlargement, as
    :func:`~stoneline.drawing.sheet.scale_text` writes it) and
    ``sheet.metadata`` as JSON in ``stoneline``, or in ``stoneline1``,
    ``stoneline2``, ... (pieces of <= 250 characters to be joined) when it
    is longer.

    Parameters
    ----------
    sheet : Sheet
    show_hidden : bool, default=False
        Leave the ``HIDDEN`` layer on; by default it is switched off (it is
        still there, and can be switched on in the CAD program).
    reproducible : bool, default=True
        Fixed timestamps and GUIDs in the header (as
        :func:`~stoneline.io.write_lines_dxf3d`), so that the same sheet
        gives a byte-identical file.

    Raises
    ------
    InvalidParameterError
        An invalid sheet (see :func:`sheet_svg`).
    """
    return _dxf("sheet_dxf", sheet, show_hidden, reproducible)


def _dxf(func: str, sheet: Sheet, show_hidden: bool, reproducible: bool) -> bytes:
    from stoneline.io.lines import dxf_bytes, fixed_dxf_metadata  # shared: the fixed-metadata switch is global

    strokes, meta = _check_sheet(func, sheet)
    with fixed_dxf_metadata(reproducible):
        doc = _dxf_document(func, sheet, meta, show_hidden)
        _dxf_entities(doc.modelspace(), sheet, strokes)
        return dxf_bytes(doc)


def write_dxf(sheet: Sheet, path: str | os.PathLike, *, show_hidden: bool = False,
              reproducible: bool = True) -> None:
    """Write :func:`sheet_dxf` to ``path`` (replaced atomically if it exists).

    Raises
    ------
    InvalidParameterError
        An invalid sheet (see :func:`sheet_svg`) or an unwritable path.
    """
    path = _check_path("write_dxf", path)
    write_output(path, _dxf("write_dxf", sheet, show_hidden, reproducible))


def _dxf_document(func: str, sheet: Sheet, meta: str, show_hidden: bool):
    """A new DXF document for the sheet: header, the DASHED linetype, the layers, the properties, the view."""
    import ezdxf

    s, W, H = float(sheet.scale), float(sheet.width), float(sheet.height)
    doc = ezdxf.new("R2010", setup=False, units=4)
    doc.header["$INSUNITS"] = 4
    doc.header["$MEASUREMENT"] = 1
    doc.header["$LWDISPLAY"] = 1
    doc.header["$LTSCALE"] = 1.0
    doc.header["$EXTMIN"] = (0.0, 0.0, 0.0)
    doc.header["$EXTMAX"] = (W * s, H * s, 0.0)
    doc.header["$LIMMIN"] = (0.0, 0.0)
    doc.header["$LIMMAX"] = (W * s, H * s)
    dashed = sorted({tuple(DASHES[layer]) for layer in LAYERS if layer in DASHES})
    if len(dashed) > 1:  # cannot happen with the current DASHES
        raise RuntimeError(f"{func}: layers with different dash patterns")
    for pattern in dashed:
        elems = []
        for k, d in enumerate(pattern):
            elems.append(d * s if k % 2 == 0 else -d * s)
        doc.linetypes.add("DASHED", [sum(pattern) * s, *elems], description="Dashed __ __ __ __")
    for layer in LAYERS:
        lay = doc.layers.add(layer, color=LAYER_ACI[layer],
                             linetype="DASHED" if layer in DASHES else "Continuous",
                             lineweight=_lineweight(sheet.weights[layer]))
        if layer == "HIDDEN" and not show_hidden:
            lay.off()
    doc.header.custom_vars.append("scale", scale_text(s))
    for key, value in _title_block(sheet).items():  # the title block, as AutoCAD's drawing properties show them
        doc.header.custom_vars.append(_BLOCK_KEYS[key][1], value)
    pieces = _chunks(meta)
    if len(pieces) <= 1:
        doc.header.custom_vars.append("stoneline", meta)
    else:
        for i, piece in enumerate(pieces, start=1):
            doc.header.custom_vars.append(f"stoneline{i}", piece)
    doc.set_modelspace_vport(height=H * s * 1.05, center=(W * s / 2, H * s / 2))
    return doc


def _dxf_entities(msp, sheet: Sheet, strokes: list) -> None:
    """Every stroke as an LWPOLYLINE and every label as a TEXT, layer by layer, in object mm."""
    from ezdxf.enums import TextEntityAlignment

    s, H = float(sheet.scale), float(sheet.height)
    align = {"start": TextEntityAlignment.LEFT, "middle": TextEntityAlignment.CENTER,
             "end": TextEntityAlignment.RIGHT}
    for layer in LAYERS:
        for f in sheet.fills:  # a solid HATCH, by layer
            if f.layer == layer:
                q = np.asarray(f.points, dtype=np.float64)
                hatch = msp.add_hatch(color=256, dxfattribs={"layer": layer})
                hatch.paths.add_polyline_path(np.column_stack([q[:, 0] * s, (H - q[:, 1]) * s]).tolist(),
                                              is_closed=True)
        for p, lay, closed in strokes:
            if lay != layer:
                continue
            _add_lwpolyline(msp, p[:, 0] * s, (H - p[:, 1]) * s, closed, layer)
        for lab in sheet.labels:
            if lab.layer != layer:
                continue
            t = msp.add_text(lab.text, height=float(lab.size) * s, dxfattribs={"layer": layer, "style": "Standard"})
            t.set_placement((float(lab.x) * s, (H - float(lab.y)) * s), align=align[lab.anchor])
