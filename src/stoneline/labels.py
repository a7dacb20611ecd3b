"""Label codes, names and colours: the one place.

Every point gets a ``uint8`` label and every feature line a kind, from the
same codes: ``0`` none, ``1`` ridge (convex crease), ``2`` valley (concave
crease), ``3`` boundary (the edge of the scanned surface); ``4`` removed
marks a point that is not the object (a floater, the ground; see
:mod:`stoneline.method.isolate`), which the method did not run on.  Names, layer
names and colours of the codes are defined here and nowhere else.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "BOUNDARY",
    "CREASES",
    "KIND_ACI",
    "KIND_LAYERS",
    "KIND_NAMES",
    "LABEL_COLORS",
    "LABEL_NAMES",
    "LINE_KINDS",
    "NONE",
    "REMOVED",
    "RIDGE",
    "VALLEY",
    "codes_text",
    "label_colors",
]

NONE, RIDGE, VALLEY, BOUNDARY, REMOVED = 0, 1, 2, 3, 4

#: Name of each label code.
LABEL_NAMES = {NONE: "none", RIDGE: "ridge", VALLEY: "valley", BOUNDARY: "boundary", REMOVED: "removed"}

#: The kinds a feature line can have (every label but none), in code order.
LINE_KINDS = (RIDGE, VALLEY, BOUNDARY)

#: The crease kinds (what the paper's precision and recall count).
CREASES = (RIDGE, VALLEY)

#: Name of each line kind (OBJ groups, viewer layers, score tables).
KIND_NAMES = {k: LABEL_NAMES[k] for k in LINE_KINDS}

#: Layer of each line kind in the DXF and SVG outputs: its name upper-cased.
KIND_LAYERS = {k: LABEL_NAMES[k].upper() for k in LINE_KINDS}

#: AutoCAD colour index of each line kind's DXF layer: ridge red, valley blue, boundary green.
KIND_ACI = {RIDGE: 1, VALLEY: 5, BOUNDARY: 3}

#: Display colours per label (0 none, 1 ridge, 2 valley, 3 boundary, 4 removed), 0-255 RGB:
#: points grey, ridge red, valley blue, boundary green, removed dark grey.
LABEL_COLORS = np.array(
    [[200, 200, 200], [220, 30, 30], [30, 70, 220], [20, 160, 60], [90, 90, 90]], dtype=np.uint8
)


def label_colors(labels: np.ndarray) -> np.ndarray:
    """(n, 3) uint8 viewer colours of (n,) labels (codes above 4 take the last colour)."""
    return LABEL_COLORS[np.minimum(labels, len(LABEL_COLORS) - 1)]


def codes_text(codes=tuple(LABEL_NAMES)) -> str:
    """The codes and their names in one line, e.g. ``"0 none 1 ridge 2 valley 3 boundary"``."""
    return " ".join(f"{k} {LABEL_NAMES[k]}" for k in codes)
