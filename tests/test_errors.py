"""Library errors name a parameter by its Python name; only the CLI writes it as the option (issue 23).

``StonelineError.params`` lists the parameters a message names (``min_length``,
``pen``, ``output``), ``skip`` the ordinary uses of such a word; the command line
(``stoneline.cli.main.in_options``) prints each as the option the user typed
(``--min-length``, ``--pen``, ``-o/--output``), so its messages are what they
always were.
"""

from __future__ import annotations

import pickle
import re

import numpy as np
import pytest
from conftest import xyz_ply

import stoneline
from stoneline.app import check_output
from stoneline.cli import main
from stoneline.cli.main import in_options, option_of
from stoneline.errors import InvalidInputError, InvalidParameterError, ResourceError, StonelineError
from stoneline.method.params import LineParams

FLAG = re.compile(r"(?<![\w-])--?[a-z]")  # an option: --pen, -o


@pytest.fixture(scope="module")
def scan(tmp_path_factory):
    rng = np.random.default_rng(0)
    return xyz_ply(tmp_path_factory.mktemp("errors") / "scan.ply", rng.uniform(size=(500, 3)))


def _raised(call) -> StonelineError:
    with pytest.raises(StonelineError) as info:
        call()
    return info.value


def _printed(capsys, argv) -> tuple[int, str]:
    capsys.readouterr()
    code = main([str(a) for a in argv])
    return code, capsys.readouterr().err


# (the library call, the command line of the same mistake, the params, the library message, the CLI's)
SAME_MISTAKE = [
    pytest.param(lambda scan, out: LineParams(min_length=-1.0), ["--min-length=-1"], ("min_length",),
                 "min_length must be a number >= 0, got -1.0", "--min-length must be a number >= 0, got -1.0",
                 id="a constraint-table field"),
    pytest.param(lambda scan, out: stoneline.app.settings_from({"pen": "fill=0.3"}), ["--pen", "fill=0.3"],
                 ("pen",), "pen: unknown layer 'FILL'; expected one of ",
                 "--pen: unknown layer 'FILL'; expected one of ",
                 id="the pen"),
    pytest.param(lambda scan, out: stoneline.draw(scan, sample=1000, tiles=2), ["--tiles", "2", "--sample", "1000"],
                 ("sample", "tiles"), "sample cannot be combined with tiles (it samples the whole mesh in memory)",
                 "--sample cannot be combined with --tiles (it samples the whole mesh in memory)",
                 id="two parameters"),
]


@pytest.mark.parametrize("call, argv, params, says, prints", SAME_MISTAKE)
def test_the_library_names_the_parameter_and_the_cli_the_option(scan, tmp_path, capsys, call, argv, params, says,
                                                                prints):
    out = tmp_path / "out"
    exc = _raised(lambda: call(scan, out))
    assert isinstance(exc, InvalidParameterError) and exc.params == params
    assert str(exc).startswith(says) and not FLAG.search(str(exc)), str(exc)
    code, err = _printed(capsys, ["draw", scan, "-o", out, *argv])
    assert code == 2 and err.startswith(f"stoneline: error: {prints}"), err
    assert err == f"stoneline: error: {in_options(exc)}\n"  # the very message, the names written as options
    assert not out.exists()


def test_the_output_is_output_in_python_and_dash_o_on_the_command_line(scan, tmp_path, capsys):
    folder = tmp_path / "folder.ply"
    folder.mkdir()
    exc = _raised(lambda: check_output(folder, [scan], ".ply"))
    assert str(exc) == f"output {str(folder)!r} is a directory; give a file name" and exc.params == ("output",)
    code, err = _printed(capsys, ["detect", scan, "-o", folder])
    assert code == 2 and err == f"stoneline: error: -o/--output {str(folder)!r} is a directory; give a file name\n"


def test_option_of():
    assert option_of("min_length") == "--min-length" and option_of("pen") == "--pen"
    assert option_of("output") == "-o/--output" and option_of("sample") == "--sample"
    assert option_of("max_memory") == "--max-memory" and option_of("port") == "--port"
    assert option_of("density") == "--density" and option_of("noise") == "--noise"
    assert option_of("max_neighbors") is None  # a field, not an option: the CLI prints it as it is


def test_in_options_writes_only_the_words_that_are_the_parameters():
    def shown(message, params, skip=()):
        return in_options(InvalidParameterError(message, params=params, skip=skip))

    # the first occurrence after the previous name's; a name given twice is said twice
    assert shown("isolate leaves 2 of 9 points; at least 4 are needed (try isolate off)", ("isolate", "isolate")) \
        == "--isolate leaves 2 of 9 points; at least 4 are needed (try --isolate off)"
    assert shown("scale 1:5: ... choose a smaller scale, a larger paper or paper fit", ("scale", "paper", "paper")) \
        == "--scale 1:5: ... choose a smaller scale, a larger --paper or --paper fit"
    # a word of a path or of another name is not the parameter
    assert shown("/data/tiles/a.las: tiles.las and max_tiles, then tiles 3", ("tiles",)) \
        == "/data/tiles/a.las: tiles.las and max_tiles, then --tiles 3"
    # skip: ordinary uses of the word before the parameter
    assert shown("on 4 workers (or fewer workers)", ("workers",), (1,)) == "on 4 workers (or fewer --workers)"
    # not an option: left as it is
    assert shown("max_neighbors must be >= 3", ("max_neighbors",)) == "max_neighbors must be >= 3"
    assert in_options(InvalidInputError("no params here: tiles")) == "no params here: tiles"


def test_the_memory_messages_print_as_before():
    """Messages with the name also as an ordinary word print exactly what they printed before issue 23."""
    from stoneline.app.files import load
    from stoneline.tiling.memory import check_untiled, tile_points_for

    exc = _raised(lambda: tile_points_for(2**30, 10_000_000, 4))
    assert isinstance(exc, ResourceError) and exc.params == ("max_memory", "workers")
    assert str(exc).startswith("max_memory 1 GiB is too little for 10,000,000 points on 4 workers: it needs about ")
    assert re.fullmatch(r"--max-memory 1 GiB is too little for 10,000,000 points on 4 workers: it needs about "
                        r"\S+ GiB \(or fewer --workers\)", in_options(exc)), in_options(exc)
    exc = _raised(lambda: check_untiled("big.ply", 10**9, True, 2**30))
    assert re.fullmatch(r"big.ply: 1,000,000,000 points need about \S+ GiB in one piece, more than the 1 GiB that "
                        r"--max-memory allows; run it with --tiles auto", in_options(exc)), in_options(exc)
    exc = _raised(lambda: check_untiled("sample.ply", 10**9, True, 2**30, "sample fewer points (sample)",
                                        ("sample",), (1,)))
    assert in_options(exc).endswith("--max-memory allows; sample fewer points (--sample)"), in_options(exc)
    assert str(exc).endswith("max_memory allows; sample fewer points (sample)")
    with pytest.raises(ResourceError) as info:
        load(stoneline.app.demo_path(), 10**9, max_memory=2**30)
    assert in_options(info.value).endswith("sample fewer points (--sample)"), in_options(info.value)


def test_params_survive_pickling_and_wrapping():
    """Errors come back from dask workers pickled, and tiles and files prefix their names."""
    exc = ResourceError("max_memory 1 GiB: on 2 workers (fewer workers)", params=("max_memory", "workers"),
                        skip=(0, 1))
    back = pickle.loads(pickle.dumps(exc))
    assert (back.params, back.skip, str(back)) == (exc.params, exc.skip, str(exc))
    from stoneline.app import naming

    with pytest.raises(InvalidInputError) as info, naming("/data/use_normals/scan.ply"):
        raise InvalidInputError("use_normals was given but the input carries no normals", params=("use_normals",))
    assert in_options(info.value) == \
        "/data/use_normals/scan.ply: --use-normals was given but the input carries no normals"


def test_errors_survive_the_pickling_dask_installs():
    """dask.distributed installs tblib's exception pickling, which makes an instance by ``cls.__new__``."""
    import subprocess
    import sys

    code = ("import pickle\nfrom tblib import pickling_support\npickling_support.install()\n"
            "from stoneline.errors import ResourceError, InvalidInputError\n"
            "for e in (ResourceError('max_memory 1 GiB', params=('max_memory',)), InvalidInputError('a.ply: bad')):\n"
            "    b = pickle.loads(pickle.dumps(e))\n"
            "    assert type(b) is type(e) and b.params == e.params and str(b) == str(e), b\n")
    subprocess.run([sys.executable, "-c", code], check=True)
