"""Every invalid parameter value is refused: exit 2, one stderr line naming the option, no output.

The values are checked by the parameter dataclasses (``DetectParams``,
``LineParams``, ``DrawingParams``, ``TileParams``) when they are built, so
the command line and the Python API refuse the same values with the same
message; argparse refuses what does not parse (``--neighbors abc``).  Every
case runs before the input is read.  The table is in docs/robustness.md.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from conftest import xyz_ply

from stoneline.cli import main
from stoneline.drawing.params import DrawingParams
from stoneline.errors import InvalidParameterError
from stoneline.method.params import DetectParams, LineParams
from stoneline.tiling.params import TileParams

DETECT = [
    ("--neighbors", "2"), ("--neighbors", "abc"), ("--neighbors", "1.5"),
    ("--radius", "-1"), ("--radius", "0"), ("--radius", "nan"), ("--radius", "inf"),
    ("--weights", "heavy"), ("--method", "canny"), ("--preset", "fast"),
    ("--mu-r", "0"), ("--mu-r", "-1"), ("--mu-theta", "nan"),
    ("--percentile", "0"), ("--percentile", "100"), ("--percentile", "-5"), ("--percentile", "nan"),
    ("--sigma", "-1"), ("--sigma", "inf"), ("--min-angle", "-0.1"), ("--min-angle", "181"),
    ("--boundary-angle", "0"), ("--boundary-angle", "181"), ("--boundary-angle", "-10"),
    ("--boundary-angle", "nan"),
    ("--toward", "0,0,0"), ("--toward", "q"), ("--toward", "1,2"), ("--toward", "nan,0,1"),
    ("--sample", "2"), ("--sample", "abc"),
]
LINES = [
    ("--refine-iterations", "0"), ("--refine-iterations", "-1"), ("--refine-iterations", "31"),
    ("--refine-iterations", "1.5"),
    ("--refine-radius", "0"), ("--refine-radius", "-2"), ("--voxel", "0"), ("--growth-n", "0"),
    ("--growth-n", "nan"),
    ("--tau", "0"), ("--tau", "91"), ("--tau", "nan"), ("--grow-angle", "0"), ("--grow-angle", "120"),
    ("--absorb", "-0.1"), ("--absorb", "2"), ("--link-gap", "-1"), ("--link-angle", "0"),
    ("--link-angle", "100"), ("--junction", "-1"), ("--smooth", "-1"), ("--smooth", "1.5"),
    ("--min-length", "-1"), ("--simplify", "-1"), ("--simplify", "inf"),
]
DRAWING = [
    ("--views", "side"), ("--views", "front,front"), ("--views", ""), ("--up", "w"), ("--front", "up"),
    ("--units", "km"), ("--scale", "abc"), ("--scale", "0"), ("--scale", "1:0"), ("--scale", "-5"),
    ("--paper", "A5"), ("--pen", "outline=abc"), ("--pen", "fill=0.3"), ("--pen", "outline=0"),
    ("--pen", "outline=9"),
]
TILES = [
    ("--tiles", "0"), ("--tiles", "many"), ("--tiles", "-3"), ("--max-memory", "lots"), ("--max-memory", "0"),
    ("--max-memory", "-1G"),
]


@pytest.fixture(scope="module")
def scan(tmp_path_factory):
    rng = np.random.default_rng(0)
    return xyz_ply(tmp_path_factory.mktemp("params") / "scan.ply",
                   np.c_[rng.uniform(size=500), rng.uniform(size=500), rng.uniform(size=500)])


def refused(capsys, tmp_path, argv, option):
    """``main(argv)`` exits 2 with one line naming ``option`` and writes nothing."""
    before = sorted(p.name for p in tmp_path.iterdir())
    capsys.readouterr()
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, (argv, code, err)
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("stoneline: error:"), err
    assert option in lines[0], (option, lines[0])
    assert "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


@pytest.mark.parametrize("option, value", DETECT, ids=" ".join)
def test_detect_refuses(scan, tmp_path, capsys, option, value):
    refused(capsys, tmp_path, ["detect", str(scan), "-o", str(tmp_path / "out.ply"), f"{option}={value}"], option)


@pytest.mark.parametrize("option, value", DETECT + LINES + DRAWING + TILES, ids=" ".join)
def test_draw_refuses(scan, tmp_path, capsys, option, value):
    refused(capsys, tmp_path, ["draw", str(scan), "-o", str(tmp_path / "out"), f"{option}={value}"], option)


@pytest.mark.parametrize("argv, option", [
    (["--workers", "2"], "--workers"),  # needs --tiles
    (["--scheduler", "inline"], "--scheduler"),  # needs --tiles
    (["--tiles", "2", "--workers", "0"], "--workers"),
    (["--tiles", "2", "--scheduler", "localhost"], "--scheduler"),
    (["--tiles", "2", "--scheduler", "tcp://h:1", "--workers", "2"], "--workers"),
    (["--tiles", "2", "--sample", "1000"], "--sample"),
    (["--up", "z", "--front", "-z"], "--front"),
])
def test_draw_refuses_combinations(scan, tmp_path, capsys, argv, option):
    refused(capsys, tmp_path, ["draw", str(scan), "-o", str(tmp_path / "out"), *argv], option)


@pytest.mark.parametrize("argv, option", [
    (["--tol", "0"], "--tol"), (["--tol", "-1"], "--tol"), (["--tol", "nan"], "--tol"), (["--tol", "x"], "--tol"),
])
def test_evaluate_refuses(scan, tmp_path, capsys, argv, option):
    refused(capsys, tmp_path, ["evaluate", str(scan), "--truth", str(scan), *argv], option)


@pytest.mark.parametrize("argv, option", [
    (["--methods", "canny"], "--methods"), (["--noise", "loud"], "--noise"), (["--density", "0"], "--density"),
    (["--density", "2"], "--density"), (["--density", "x"], "--density"), (["--sweep", "colour"], "--sweep"),
    (["--sweep", "percentile=200"], "--percentile"), (["--radius", "-1"], "--radius"),
])
def test_benchmark_refuses(scan, tmp_path, capsys, argv, option):
    refused(capsys, tmp_path, ["benchmark", str(scan), "-o", str(tmp_path / "bench"), *argv], option)


@pytest.mark.parametrize("argv, option", [(["--views", "side"], "--views"), (["--percentile", "0"], "--percentile"),
                                          (["--tau", "0"], "--tau")])
def test_demo_refuses(tmp_path, capsys, argv, option):
    refused(capsys, tmp_path, ["demo", "-o", str(tmp_path / "demo"), *argv], option)


@pytest.mark.parametrize("cls, kwargs, option", [
    (DetectParams, {"neighbors": 2}, "neighbors"), (DetectParams, {"neighbors": 16.0}, "neighbors"),
    (DetectParams, {"radius": -1.0}, "radius"), (DetectParams, {"max_neighbors": 2}, "max_neighbors"),
    (DetectParams, {"weights": "heavy"}, "weights"), (DetectParams, {"method": "canny"}, "method"),
    (DetectParams, {"percentile": 100.0}, "percentile"), (DetectParams, {"boundary_angle": 200.0}, "boundary_angle"),
    (DetectParams, {"toward": (0, 0)}, "toward"), (DetectParams, {"toward": (0, 0, 0)}, "toward"),
    (LineParams, {"refine_iterations": 0}, "refine_iterations"), (LineParams, {"smooth": True}, "smooth"),
    (LineParams, {"tau": "15"}, "tau"), (LineParams, {"voxel": float("inf")}, "voxel"),
    (DrawingParams, {"views": ("side",)}, "views"), (DrawingParams, {"views": ()}, "views"),
    (DrawingParams, {"units": "km"}, "units"), (DrawingParams, {"scale": 0.0}, "scale"),
    (DrawingParams, {"paper": "A5"}, "paper"), (DrawingParams, {"up": "w"}, "up"),
    (DrawingParams, {"weights": (("FILL", 0.3),)}, "pen"),
    (TileParams, {"tiles": 0}, "tiles"), (TileParams, {"tiles": "many"}, "tiles"),
    (TileParams, {"tiles": True}, "tiles"), (TileParams, {"workers": 2}, "workers"),
    (TileParams, {"tiles": "auto", "workers": 0}, "workers"),
    (TileParams, {"tiles": "auto", "scheduler": "h:1"}, "scheduler"),
    (TileParams, {"max_memory": -1.0}, "max_memory"), (TileParams, {"max_memory": float("nan")}, "max_memory"),
])
def test_the_dataclasses_refuse_the_same_values(cls, kwargs, option):
    with pytest.raises(InvalidParameterError, match=f"^{option}\\b") as info:
        cls(**kwargs)
    assert "\n" not in str(info.value) and info.value.params[0] == option


# (class, other fields, field, the last value accepted, the first value beyond it, refused)
EDGES = [
    (DetectParams, {}, "neighbors", 3, 2), (DetectParams, {}, "percentile", 0.5, 0.0),
    (DetectParams, {}, "percentile", 99.5, 100.0), (DetectParams, {}, "boundary_angle", 180.0, 180.5),
    (DetectParams, {}, "sigma", 0.0, -1e-9), (DetectParams, {}, "min_angle", 0.0, -0.1),
    (DetectParams, {}, "toward", (1, 1, 0), (0, 0, 0)),
    (LineParams, {}, "refine_iterations", 1, 0), (LineParams, {}, "refine_iterations", 30, 31),
    (LineParams, {}, "tau", 90.0, 90.5), (LineParams, {}, "absorb", 1.0, 1.01),
    (LineParams, {}, "absorb", 0.0, -0.01), (LineParams, {}, "link_gap", 0.0, -0.1),
    (LineParams, {}, "junction", 0.0, -0.1), (LineParams, {}, "smooth", 0, -1),
    (LineParams, {}, "min_length", 0.0, -0.1), (LineParams, {}, "simplify", 0.0, -0.1),
    (DrawingParams, {}, "views", ("top",), ()), (DrawingParams, {}, "scale", 250.0, 0.0),
    (DrawingParams, {}, "paper", "fit", "A5"),
    (DrawingParams, {}, "weights", (("OUTLINE", 5.0),), (("OUTLINE", 5.01),)),
    (TileParams, {"tiles": "auto"}, "workers", 1, 0), (TileParams, {}, "max_memory", 1.0, 0.0),
    (TileParams, {}, "tiles", 1, 0),
    (TileParams, {"tiles": 1}, "scheduler", "tcp://localhost:8786", "localhost:8786"),
]


@pytest.mark.parametrize("cls, beside, field, edge, beyond", EDGES,
                         ids=[f"{c.__name__}-{f}-{e!r}" for c, _, f, e, _ in EDGES])
def test_valid_edge_values_are_accepted(cls, beside, field, edge, beyond):
    params = cls(**beside, **{field: edge})
    # accepted as given: the value is kept, unchanged, and nothing else moves from its default
    want = {f.name: f.default for f in dataclasses.fields(cls)} | beside | {field: edge}
    assert dataclasses.asdict(params) == want
    assert type(getattr(params, field)) is type(edge)
    # ... and it is the edge: one step beyond is refused, naming the option
    with pytest.raises(InvalidParameterError, match=re.escape(cls.constraints[field].name(field))):
        cls(**beside, **{field: beyond})
