"""An illustrator's corrections: stable line ids, applying edits, edits.json, and ``draw --edits``."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import pocket_box, xyz_ply

from stoneline.cli import main
from stoneline.edits import Edits, apply_edits, line_id, line_ids
from stoneline.errors import InvalidInputError
from stoneline.geometry.lines import Polyline
from stoneline.io import read_lines_ply
from stoneline.io.edits import edits_from_json, edits_json, read_edits, write_edits
from stoneline.labels import BOUNDARY, RIDGE, VALLEY


def lines(rng, n=5):
    return [Polyline(rng.normal(size=(6, 3)), [RIDGE, VALLEY, BOUNDARY][i % 3], i == 0) for i in range(n)]


def test_a_line_id_is_its_content(rng):
    a = lines(rng)
    assert line_ids(a) == line_ids([Polyline(p.points.copy(), p.kind, p.closed) for p in a])
    assert len(set(line_ids(a))) == len(a)
    moved = Polyline(a[1].points + [0.0, 0.0, 1e-12], a[1].kind, a[1].closed)
    assert line_id(moved) != line_id(a[1])  # to the last bit
    assert line_id(Polyline(a[1].points, RIDGE, False)) != line_id(Polyline(a[1].points, VALLEY, False))
    # identical lines get distinct ids
    assert line_ids([a[0], a[0]]) == [line_id(a[0]), line_id(a[0]) + "-2"]


def test_edits_remove_restore_and_retype(rng):
    a = lines(rng)
    ids = line_ids(a)
    e = Edits()
    e.update(remove=[ids[0], ids[2]], kind={ids[3]: VALLEY})
    out, kept, unknown = apply_edits(a, e)
    assert kept == [ids[1], ids[3], ids[4]] and not unknown
    assert [p.kind for p in out] == [a[1].kind, VALLEY, a[4].kind]
    e.update(restore=[ids[2]], remove=["L000000000000"])
    out, kept, unknown = apply_edits(a, e)
    assert kept == ids[1:] and unknown == ["L000000000000"]
    with pytest.raises(ValueError, match="kind"):
        e.update(kind={ids[1]: 7})


def test_edits_json_round_trips_and_is_sorted(rng, tmp_path):
    ids = line_ids(lines(rng))
    e = Edits()
    e.update(remove=[ids[3], ids[0]], kind={ids[2]: BOUNDARY, ids[1]: RIDGE})
    write_edits(tmp_path / "e.json", e)
    text = (tmp_path / "e.json").read_text()
    assert list(json.loads(text)) == ["stoneline_edits", "remove", "kind"]
    assert json.loads(text)["remove"] == sorted([ids[3], ids[0]])
    assert json.loads(text)["kind"][ids[2]] == "boundary"
    back = read_edits(tmp_path / "e.json")
    assert back.remove == e.remove and back.kind == e.kind
    assert edits_json(back) == text


@pytest.mark.parametrize("obj, needle", [
    ([], "JSON object"),
    ({"remove": ["nope"]}, "line ids"),
    ({"kind": {"L0123456789ab": "crease"}}, "ridge, valley or boundary"),
    ({"stoneline_edits": 2}, "version"),
    ({"removed": []}, "unknown key"),
])
def test_bad_edits_are_refused_naming_the_source(obj, needle):
    with pytest.raises(InvalidInputError, match=needle) as err:
        edits_from_json(obj, "my/edits.json")
    assert "my/edits.json" in str(err.value)


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("edits")
    scan = xyz_ply(tmp / "box.ply", pocket_box(np.random.default_rng(7), 30000))
    out = tmp / "out"
    assert main(["draw", str(scan), "-o", str(out), "-q"]) == 0
    return scan, out


@pytest.mark.slow
def test_draw_with_edits_drops_and_retypes_lines(drawn, tmp_path, capsys):
    from stoneline.app import load
    from stoneline.method.run import draw_cloud

    scan, out = drawn
    res = draw_cloud(load(scan, None))  # the same lines as the draw: same input, same settings
    ids = line_ids(res.lines.polylines)
    kinds = [pl.kind for pl in res.lines.polylines]
    ridge = [i for i, k in zip(ids, kinds) if k == RIDGE]
    assert len(ridge) >= 2
    edits = tmp_path / "my_edits.json"
    edits.write_text(json.dumps({"remove": [ridge[0]], "kind": {ridge[1]: "valley"}}))
    edited = tmp_path / "edited"
    assert main(["draw", str(scan), "-o", str(edited), "-q", "--edits", str(edits)]) == 0
    before, after = read_lines_ply(out / "lines.ply"), read_lines_ply(edited / "lines.ply")
    assert len(after) == len(before) - 1
    assert sum(pl.kind == RIDGE for pl in after) == sum(pl.kind == RIDGE for pl in before) - 2
    assert (edited / "edits.json").read_text() == edits_json(read_edits(edits))
    svg = (edited / "drawing.svg").read_text()
    assert f'stoneline:line="{ridge[0]}"' not in svg
    # the re-typed line's strokes keep its id, and none is drawn with the ridge pen
    assert f'stoneline:line="{ridge[1]}"' in svg
    assert f'stoneline:line="{ridge[1]}"' not in svg.split('inkscape:label="RIDGE"')[1].split("</g>")[0]
    report = json.loads((edited / "report.json").read_text())
    assert report["drawing"]["edits"] == {"removed": 1, "retyped": 1, "unknown": 0}
    assert "edits.json" in report["files"]
    # the same edits again: the same bytes
    again = tmp_path / "again"
    assert main(["draw", str(scan), "-o", str(again), "-q", "--edits", str(edited / "edits.json")]) == 0
    for name in ("drawing.svg", "drawing.pdf", "drawing.dxf", "drawing.png", "lines.ply", "edits.json"):
        assert (again / name).read_bytes() == (edited / name).read_bytes(), name


def test_edits_naming_no_line_warn_and_bad_edits_stop_before_the_run(drawn, tmp_path, capsys):
    scan, _ = drawn
    edits = tmp_path / "e.json"
    edits.write_text(json.dumps({"remove": ["L0123456789ab"]}))
    assert main(["draw", str(scan), "-o", str(tmp_path / "o"), "--edits", str(edits)]) == 0
    assert "1 line id(s) in the edits are not lines of this run" in capsys.readouterr().err
    edits.write_text("{not json")
    assert main(["draw", str(scan), "-o", str(tmp_path / "p"), "-q", "--edits", str(edits)]) != 0
    err = capsys.readouterr().err
    assert str(edits) in err and "not JSON" in err
    assert not (tmp_path / "p").exists()
    assert main(["draw", str(scan), "-o", str(tmp_path / "q"), "-q", "--edits", str(tmp_path / "none.json")]) != 0
    assert "none.json" in capsys.readouterr().err
