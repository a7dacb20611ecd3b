"""The parameter options are generated from the constraint tables: every one there, with its default in its help.

``stoneline.cli.options`` reads each dataclass's ``constraints``; these tests
check the generated parser against the tables (not against typed copies):
every option of a table is on the commands that take it, its help shows the
dataclass default (and a preset's value where it differs), its choices are
the table's, and a value given on the command line reaches the dataclass.
"""

from __future__ import annotations

import re

import pytest

from stoneline.cli import build_parser
from stoneline.cli.options import detect_params, drawing_params, given, help_text, line_params, tile_params
from stoneline.constraints import defaults
from stoneline.drawing.params import DrawingParams
from stoneline.method.params import LINE_PRESETS, PRESETS, DetectParams, LineParams
from stoneline.tiling.params import TileParams

#: The tables each command's options come from.
COMMANDS = {
    "detect": (DetectParams,),
    "draw": (DetectParams, LineParams, DrawingParams, TileParams),
    "benchmark": (DetectParams,),
    "demo": (DetectParams, LineParams, DrawingParams),
}


def _help(command: str) -> str:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    return " ".join(sub.format_help().split())


def _actions(command: str) -> dict:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    return {opt: a for a in sub._actions for opt in a.option_strings}


def _rows(cls):
    return [(field, spec) for field, spec in cls.constraints.items() if spec.cli]


@pytest.mark.parametrize("command", COMMANDS)
def test_every_option_of_the_tables_is_there_with_its_default_in_the_help(command):
    text, actions = _help(command), _actions(command)
    for cls in COMMANDS[command]:
        for field, spec in _rows(cls):
            option = spec.option(field)
            assert option in actions, (command, option)
            shown = " ".join(spec.default_text(defaults(cls)[field]).split())
            assert re.search(re.escape(option) + r"\b.*?" + re.escape(shown), text), (command, option, shown)


def test_max_memory_alone_on_detect_and_no_tiles():
    actions = _actions("detect")
    assert "--max-memory" in actions and "--tiles" not in actions and "--workers" not in actions
    assert "--tiles" not in _actions("demo") and "--max-memory" not in _actions("benchmark")


@pytest.mark.parametrize("cls, presets", [(DetectParams, PRESETS), (LineParams, LINE_PRESETS)])
def test_the_help_shows_where_the_paper_preset_differs(cls, presets):
    for field, _spec in _rows(cls):
        text = help_text(cls, field, presets)
        differs = getattr(presets["paper"], field) != defaults(cls)[field]
        assert ("--preset paper:" in text) == differs, (field, text)


def test_choices_and_types_come_from_the_tables():
    actions = _actions("draw")
    assert tuple(actions["--method"].choices) == DetectParams.constraints["method"].choices
    assert tuple(actions["--weights"].choices) == ("robust", "paper", "none")
    assert tuple(actions["--units"].choices) == ("mm", "cm", "m")
    assert tuple(actions["--paper"].choices) == ("A4", "A3", "A2", "fit")
    assert tuple(actions["--preset"].choices) == tuple(PRESETS) == tuple(LINE_PRESETS)
    assert actions["--neighbors"].type is int and actions["--smooth"].type is int
    assert actions["--radius"].type is float and actions["--tau"].type is float
    assert actions["--tiles"].metavar == "auto|N" and actions["--max-memory"].metavar == "SIZE"
    assert actions["--pen"].dest == "pen" and actions["--weights"].dest == "weights"
    assert actions["--use-normals"].nargs == 0  # a flag


def test_no_option_given_gives_the_presets():
    args = build_parser().parse_args(["draw", "in.ply", "-o", "out"])
    assert detect_params(args) == PRESETS["default"] and line_params(args) == LINE_PRESETS["default"]
    assert drawing_params(args) == DrawingParams() and tile_params(args) == TileParams()
    for cls in COMMANDS["draw"]:
        assert given(args, cls) == {}
    args = build_parser().parse_args(["draw", "in.ply", "-o", "out", "--preset", "paper"])
    assert detect_params(args) == PRESETS["paper"] and line_params(args) == LINE_PRESETS["paper"]


def test_given_values_reach_the_dataclasses():
    argv = ["draw", "in.ply", "-o", "out", "--preset", "paper", "--neighbors", "20", "--radius", "0.5",
            "--weights", "none", "--mu-theta", "2", "--sigma", "2", "--boundary-angle", "60", "--use-normals",
            "--toward=-y", "--method", "ssi", "--refine-iterations", "2", "--tau", "12", "--smooth", "5",
            "--views", "top,front", "--up", "y", "--front", "x", "--units", "cm", "--scale", "1:5", "--paper", "A3",
            "--pen", "outline=0.5", "--tiles", "3", "--scheduler", "inline", "--max-memory", "2G"]
    args = build_parser().parse_args(argv)
    d, line, g, t = detect_params(args), line_params(args), drawing_params(args), tile_params(args)
    assert (d.neighbors, d.radius, d.weights, d.mu_theta, d.sigma, d.boundary_angle, d.use_normals, d.method) == \
        (20, 0.5, "none", 2.0, 2.0, 60.0, True, "ssi")
    assert d.toward == (-0.0, -1.0, -0.0) and d.percentile == 80.0  # the preset's, not overridden
    assert (line.refine_iterations, line.tau, line.smooth, line.absorb) == (2, 12.0, 5, 0.0)
    assert g == DrawingParams(views=("top", "front"), up="y", front="x", units="cm", scale=5.0, paper="A3",
                              weights=(("OUTLINE", 0.5),))
    assert t == TileParams(tiles=3, scheduler="inline", max_memory=2 * 2**30)


def test_help_and_version_build_no_options_and_import_no_method(tmp_path):
    """``stoneline --help`` lists the commands without their options, so it imports none of the method."""
    import subprocess
    import sys

    code = ("import contextlib, io, sys\n"
            "from stoneline.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()) as out:\n"
            "    assert main(['--help']) == 0 and main(['--version']) == 0\n"
            "assert 'detect' in out.getvalue() and 'evaluate' in out.getvalue()\n"
            "heavy = [m for m in ('numba', 'scipy', 'stoneline.method.params', 'stoneline.cli.options') "
            "if m in sys.modules]\n"
            "assert not heavy, heavy\n")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=tmp_path)


def test_a_command_gets_its_options_and_the_others_only_their_names():
    from stoneline.cli.main import COMMANDS

    parser = build_parser(("detect",))
    subs = next(a for a in parser._actions if a.dest == "command").choices
    assert list(subs) == list(COMMANDS)
    assert any("--neighbors" in a.option_strings for a in subs["detect"]._actions)
    assert not any("--neighbors" in a.option_strings for a in subs["draw"]._actions)
