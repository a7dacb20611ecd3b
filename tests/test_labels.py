"""The label codes, names and colours (stoneline.labels), and the outputs that use them."""

from __future__ import annotations

import json

import numpy as np

from stoneline import labels
from stoneline.drawing import viewer_assets
from stoneline.drawing.sheet import LAYER_ACI, LAYERS


def test_codes_names_and_kinds():
    assert (labels.NONE, labels.RIDGE, labels.VALLEY, labels.BOUNDARY, labels.REMOVED) == (0, 1, 2, 3, 4)
    assert labels.LABEL_NAMES == {0: "none", 1: "ridge", 2: "valley", 3: "boundary", 4: "removed"}
    assert labels.KIND_NAMES == {1: "ridge", 2: "valley", 3: "boundary"}
    assert labels.KIND_LAYERS == {1: "RIDGE", 2: "VALLEY", 3: "BOUNDARY"}
    assert labels.codes_text() == "0 none 1 ridge 2 valley 3 boundary 4 removed"
    assert labels.codes_text(labels.LINE_KINDS) == "1 ridge 2 valley 3 boundary"


def test_label_colors_clip_unknown_codes_to_the_last_colour():
    rgb = labels.label_colors(np.array([0, 1, 2, 3, 4, 7], np.uint8))
    assert rgb.dtype == np.uint8 and rgb.shape == (6, 3)
    np.testing.assert_array_equal(rgb[:5], labels.LABEL_COLORS)
    np.testing.assert_array_equal(rgb[5], labels.LABEL_COLORS[-1])


def test_every_line_kind_has_a_sheet_layer_with_its_dxf_colour():
    for kind in labels.LINE_KINDS:
        assert labels.KIND_LAYERS[kind] in LAYERS
        assert LAYER_ACI[labels.KIND_LAYERS[kind]] == labels.KIND_ACI[kind]


def test_viewer_script_lists_the_line_kinds_in_code_order():
    assert f"var KINDS = {json.dumps(list(labels.KIND_NAMES.values()))};" in viewer_assets.script()
