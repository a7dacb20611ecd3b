"""The one PLY header parser (stoneline.io.ply.read_ply_header) and its users."""

from __future__ import annotations

import pytest

from stoneline.errors import InvalidInputError
from stoneline.io.ply import PlyProperty, ply_has_edges, read_ply_header


def _write(path, header: str, body: bytes = b""):
    path.write_bytes(header.encode("ascii") + body)
    return path


def test_header_elements_properties_and_data_offset(tmp_path):
    text = ("ply\nformat binary_little_endian 1.0\ncomment made by hand\nelement vertex 2\n"
            "property float x\nproperty double y\nelement face 1\nproperty list uchar int vertex_indices\n"
            "end_header\n")
    h = read_ply_header(_write(tmp_path / "a.ply", text, b"\0" * 64))
    assert h.format == "binary_little_endian" and h.data_offset == len(text)
    assert [(e.name, e.count) for e in h.elements] == [("vertex", 2), ("face", 1)]
    assert h.element("vertex").properties == (PlyProperty("x", "f4"), PlyProperty("y", "f8"))
    face = h.element("face").properties[0]
    assert face.is_list and face.dtype == "i4" and face.count_dtype == "u1"
    assert h.element("edge") is None


@pytest.mark.parametrize("text, why", [
    ("plx\n", "no 'ply' magic line"),
    ("ply\nformat ascii 1.0\nelement vertex 1\n", "no end_header line"),
    ("ply\nelement vertex 1\nend_header\n", "no format line"),
    ("ply\nformat ascii 1.0\nelement vertex x\nend_header\n", "malformed element line"),
    ("ply\nformat ascii 1.0\nproperty float x\nend_header\n", "property before any element"),
    ("ply\nformat ascii 1.0\nelement vertex 1\nproperty half x\nend_header\n", "malformed property line"),
    ("ply\nformat ascii 1.0\nbogus\nend_header\n", "unexpected line"),
])
def test_a_bad_header_says_what_is_wrong(tmp_path, text, why):
    with pytest.raises(InvalidInputError, match=f"bad header: {why}"):
        read_ply_header(_write(tmp_path / "bad.ply", text))


def test_ply_has_edges(tmp_path):
    lines = _write(tmp_path / "l.ply", "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n"
                                       "element edge 0\nproperty int vertex1\nend_header\n")
    cloud = _write(tmp_path / "c.ply", "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nend_header\n")
    broken = _write(tmp_path / "b.ply", "nonsense\n")
    assert ply_has_edges(lines) and not ply_has_edges(cloud) and not ply_has_edges(broken)
    assert not ply_has_edges(tmp_path / "missing.ply")
    assert not ply_has_edges(_write(tmp_path / "l.txt", lines.read_text()))
