"""What every front end shares: draw's files, the checks of an output, reading a scan that fits, the demo."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from stoneline.errors import InvalidInputError, InvalidParameterError

#: Files ``draw`` writes into its output folder (and only these; see :func:`draw_files`).
DRAW_FILES = ("features.ply", "lines.ply", "lines.obj", "lines_3d.dxf", "sections.ply", "preview.png",
              "drawing.svg", "drawing.pdf", "drawing.dxf", "drawing.png", "viewer.html", "report.json")

#: The bundled scan (package data) and its unit (``data/NOTICE.md``).
DEMO_SCAN, DEMO_UNITS = "lion_takanawa_94k.ply", "m"


#: The rollout's files (``unroll``, :mod:`stoneline.drawing.rollout`).
ROLLOUT_FILES = ("rollout.svg", "rollout.pdf", "rollout.dxf")


def draw_files(rendered=(), edited: bool = False, rollout: bool = False) -> tuple:
    """The files ``draw`` writes: :data:`DRAW_FILES`, :data:`ROLLOUT_FILES` with a ``rollout``,
    ``render_<view>.png`` for each view ``rendered``, and ``edits.json`` when ``edited``."""
    return (DRAW_FILES[:-1] + (ROLLOUT_FILES if rollout else ()) + tuple(f"render_{v}.png" for v in rendered)
            + (("edits.json",) if edited else ()) + DRAW_FILES[-1:])


def rendered_views(gparams) -> tuple:
    """The views ``shading="render"`` renders (none without it)."""
    return tuple(gparams.views) if gparams is not None and gparams.shading == "render" else ()


def demo_path() -> Path:
    """The path of the bundled demo scan (:data:`DEMO_SCAN`, in :data:`DEMO_UNITS`; package data)."""
    from importlib.resources import files

    return Path(str(files("stoneline") / "data" / DEMO_SCAN))


# ------------------------------------------------------------------ paths


def same_file(a: Path, b: Path) -> bool:
    """Whether paths ``a`` and ``b`` name the same file (links and ``..`` resolved)."""
    if a.absolute().resolve() == b.absolute().resolve():
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist
        return False


def check_output(out: Path, inputs: list[Path], suffix: str | None = None) -> None:
    """Refuse an output path that is unusable or would overwrite an input."""
    if suffix and out.suffix.lower() != suffix:
        raise InvalidParameterError(f"output must end in {suffix}, got {str(out)!r}", params=("output",))
    if out.is_dir():
        raise InvalidParameterError(f"output {str(out)!r} is a directory; give a file name", params=("output",))
    if not out.absolute().parent.is_dir():
        raise InvalidParameterError(f"output: directory {str(out.parent)!r} does not exist", params=("output",))
    for src in inputs:
        if same_file(out, src):
            raise InvalidParameterError(f"output {str(out)!r} is the input file; refusing to overwrite it",
                                        params=("output",))


def check_outdir(out: Path, inputs: list[Path], names) -> None:
    """Refuse an output directory that is a file, or where the files ``names`` could not or must not be written."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InvalidParameterError(f"output {str(out)!r} exists and is not a directory", params=("output",))
    if not out.absolute().parent.is_dir():
        raise InvalidParameterError(f"output: directory {str(out.parent)!r} does not exist", params=("output",))
    for name in names:
        target = out / name
        if target.exists() and not target.is_file():
            raise InvalidParameterError(f"output: {str(target)!r} exists and is not a file", params=("output",))
        for src in inputs:
            if same_file(target, Path(src)):
                raise InvalidParameterError(f"output: {str(target)!r} is the input file; refusing to overwrite it",
                                            params=("output",))


def check_sample(sample: int | None) -> None:
    if sample is not None and sample < 4:
        raise InvalidParameterError(f"sample must be >= 4, got {sample}", params=("sample",))


def load(path: Path, sample: int | None, max_memory: float | None = None, command: str = "draw"):
    """Read ``path`` (sampled to ``sample`` points on a mesh), once the run is known to fit ``max_memory``.

    A run that would not fit is refused before the points are read, with the
    advice that fits the file: fewer ``--sample`` points, tiles (for the
    formats that stream), or a conversion to one that streams first.
    """
    from stoneline.io import count_points, read_cloud, sample_surface
    from stoneline.tiling.memory import check_untiled

    check_sample(sample)
    n, exact = count_points(path)
    # detect does not tile: the advice is a command to run
    tiles, named = ("run it with tiles auto", ("tiles",)) if command == "draw" else \
        ("run 'stoneline draw --tiles auto' on it (its features.ply holds these labels)", ())
    skip = ()
    if sample is not None:
        hint, named, skip = "sample fewer points (sample)", ("sample",), (1,)
    elif exact:
        hint = tiles
    else:
        hint = f"this format is read whole: convert it to LAS/LAZ, binary PLY or NPY, which stream, and {tiles}"
    check_untiled(path, n + (sample or 0), exact, max_memory, hint, named, skip)
    cloud = read_cloud(path)
    if sample is not None:
        cloud = sample_surface(cloud, sample, seed=0)
    return cloud


@contextlib.contextmanager
def naming(path: Path):
    """An input error raised by the method (a cloud too small, too degenerate) names the file."""
    try:
        yield
    except InvalidInputError as exc:
        if not str(exc).startswith(str(path)):
            raise InvalidInputError(f"{path}: {exc}", params=exc.params, skip=exc.skip) from None
        raise


@contextlib.contextmanager
def no_glyph_warnings():
    """A name in a script the font lacks is drawn as boxes, without a warning per glyph."""
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"Glyph \d+ .* missing from font")
        yield
