"""The pottery drawing (issue 24): ``draw --vessel`` on analytic pots and sherds, and what it refuses."""

from __future__ import annotations

import json

import ezdxf
import numpy as np
import pytest
from conftest import broken_sherd, pot_profile, pot_radius, random_pose, revolve, sphere, xyz_ply

from stoneline.cli import main
from stoneline.drawing.params import DrawingParams
from stoneline.drawing.vessel import clip_side
from stoneline.errors import InvalidParameterError
from stoneline.io import read_lines_ply


@pytest.fixture(scope="module")
def pot(tmp_path_factory):
    """A pot in a random pose, 0.1 mm of noise, drawn with --vessel once for the module."""
    rng = np.random.default_rng(3)
    p, _ = revolve(pot_profile(), 60000, rng)
    q, shift, (pts,) = random_pose(rng, p)
    tmp = tmp_path_factory.mktemp("pot")
    scan = xyz_ply(tmp / "pot.ply", pts + rng.normal(0.0, 0.1, pts.shape))
    out = tmp / "out"
    assert main(["draw", str(scan), "--units", "mm", "--vessel", "-o", str(out), "-q"]) == 0
    return q, shift, out


def test_the_report_gives_the_axis_and_measurements(pot):
    q, shift, out = pot
    v = json.loads((out / "report.json").read_text())["vessel"]
    assert np.degrees(np.arccos(np.clip(np.dot(v["axis"], q[:, 2]), -1, 1))) < 0.5  # base -> rim
    assert np.linalg.norm(np.cross(np.asarray(v["axis_point"]) - shift, q[:, 2])) < 0.3
    assert v["rim_diameter"] == pytest.approx(2 * pot_radius(100.0), rel=0.005)
    assert v["base_diameter"] == pytest.approx(2 * pot_radius(0.0), rel=0.005)
    assert v["height"] == pytest.approx(100.0, rel=0.005) and v["units"] == "mm"
    assert v["rim_present"] and v["base_present"] and v["rim_fraction"] == pytest.approx(1.0, abs=0.01)
    assert 3.5 < v["wall_thickness"]["median"] < 4.0 and v["residual"] < 0.05
    assert v["wall_thickness"]["range"][1] == pytest.approx(6.0, abs=0.5)  # the base


def test_the_profile_is_in_sections_ply_in_file_coordinates(pot):
    q, shift, out = pot
    (prof,) = read_lines_ply(out / "sections.ply")
    local = (prof.points - shift) @ q  # back to the pot's own frame
    r, z = np.hypot(local[:, 0], local[:, 1]), local[:, 2]
    # the profile's window rounds the lip: its top is a few tenths low
    assert z.min() == pytest.approx(0.0, abs=0.3) and z.max() == pytest.approx(100.0, abs=0.4)
    assert r.max() == pytest.approx(50.0, abs=0.3)  # the widest point of the exterior


def test_the_section_is_filled_and_the_sheet_has_a_centre_line(pot):
    _, _, out = pot
    svg = (out / "drawing.svg").read_text()
    section = svg.split('id="layer-SECTION"')[1].split("</g>")[0]
    assert 'fill="#000000" stroke="none"' in section
    doc = ezdxf.readfile(out / "drawing.dxf")
    assert len(doc.modelspace().query('HATCH[layer=="SECTION"]')) == 1
    assert "Rim diam. 6" in svg and "(100 % present)" in svg


@pytest.mark.parametrize("fill", ["hatch", "none"])
def test_other_fills(tmp_path, fill):
    rng = np.random.default_rng(4)
    p, _ = revolve(pot_profile(), 30000, rng)
    scan = xyz_ply(tmp_path / "pot.ply", p)
    assert main(["draw", str(scan), "--units", "mm", "--vessel", "--vessel-fill", fill, "--profile-side", "right",
                 "-o", str(tmp_path / "o"), "-q"]) == 0
    svg = (tmp_path / "o" / "drawing.svg").read_text()
    section = svg.split('id="layer-SECTION"')[1].split("</g>")[0]
    assert 'stroke="none"' not in section
    assert (section.count("<path") > 20) == (fill == "hatch")


def test_a_sherd_keeps_its_rim_fraction(tmp_path):
    rng = np.random.default_rng(5)
    s, _ = broken_sherd(25000, rng)
    _, _, (pts,) = random_pose(rng, s)
    scan = xyz_ply(tmp_path / "sherd.ply", pts)
    assert main(["draw", str(scan), "--units", "mm", "--vessel", "-o", str(tmp_path / "o"), "-q"]) == 0
    v = json.loads((tmp_path / "o" / "report.json").read_text())["vessel"]
    assert v["rim_fraction"] == pytest.approx(40 / 360, abs=0.02) and not v["base_present"]
    assert v["rim_diameter"] == pytest.approx(2 * pot_radius(100.0), rel=0.02)
    # the missing rim dotted, the share present as a pie (a filled sector on ANNOTATION) and its words
    svg = (tmp_path / "o" / "drawing.svg").read_text()
    annotation = svg.split('id="layer-ANNOTATION"')[1].split("</g>")[0]
    assert 'stroke="none"' in annotation and f"rim {100 * v['rim_fraction']:.0f} %" in annotation
    outline = svg.split('id="layer-OUTLINE"')[1].split("</g>")[0]
    assert outline.count("<path") > 20  # the dots


def test_no_vessel_is_refused_and_nothing_written(tmp_path, capsys):
    # a sphere with a box fused to it: no surface of revolution
    rng = np.random.default_rng(6)
    blob = np.vstack([sphere(rng, 20000, 10.0), rng.uniform(-4, 4, (8000, 3)) * [1, 1, 0.1] + [12, 0, 0]])
    scan = xyz_ply(tmp_path / "bust.ply", blob * [1.0, 0.6, 1.3])
    out = tmp_path / "o"
    assert main(["draw", str(scan), "--vessel", "-o", str(out)]) == 3
    err = capsys.readouterr().err
    assert "bust.ply: not a vessel: the best axis leaves" in err and "% of the radius" in err
    assert not out.exists()


def test_clip_side_splits_at_the_centre_line():
    line = np.array([[-2.0, 0.0], [2.0, 0.0], [2.0, 1.0], [-2.0, 1.0]])
    right = clip_side(line, 0.0, 1.0)
    assert len(right) == 1 and np.allclose(right[0], [[0, 0], [2, 0], [2, 1], [0, 1]])
    left = clip_side(line, 0.0, -1.0)
    assert len(left) == 2 and np.allclose(left[0], [[-2, 0], [0, 0]])


def test_bad_vessel_options():
    with pytest.raises(InvalidParameterError, match="profile_side"):
        DrawingParams(profile_side="top")
    with pytest.raises(InvalidParameterError, match="vessel_fill"):
        DrawingParams(vessel_fill="dots")
