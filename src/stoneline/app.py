"""The application layer: :func:`draw` and :func:`detect`, which the CLI, the studio and Python users call.

A scan (a path, an (n, 3) array or a :class:`~stoneline.cloud.PointCloud`)
goes in; a :class:`Drawing` (or a :class:`~stoneline.method.results.Detection`)
comes out.  A drawing gives its files in memory (:meth:`Drawing.svg`,
:meth:`Drawing.pdf`, :meth:`Drawing.dxf`, :meth:`Drawing.png`,
:meth:`Drawing.viewer`) or writes all of them into a folder
(:meth:`Drawing.write`), the same bytes ``stoneline draw`` writes.

Options are named as on the command line, without the dashes
(``--min-length`` is ``min_length``, ``--pen`` is ``pen``) and take the
same values (``scale="1:5"``, ``views="front,left"``) or plain Python
numbers, booleans and lists; ``preset="paper"`` picks the starting values.
An unknown name or a bad value is an :class:`~stoneline.errors.InvalidParameterError`
naming it.  The same table (:data:`SETTINGS`) serves the studio's settings.

The module also holds what every front end shares: the names of draw's
files, the checks of an output path or folder, reading a scan once the run
is known to fit in memory, and the bundled demo scan.

Examples
--------
>>> import numpy as np, stoneline
>>> g = np.linspace(0.0, 40.0, 81)
>>> x, y = np.meshgrid(g, g)
>>> roof = np.c_[x.ravel(), y.ravel(), 20.0 - np.abs(x.ravel() - 20.0) / 2]  # one ridge along y
>>> drawing = stoneline.draw(roof, units="mm", views="top")
>>> drawing.svg().startswith("<?xml")
True
>>> sorted(drawing.line_counts().items())
[('boundary', 1), ('ridge', 1), ('valley', 0)]
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from stoneline.errors import InvalidInputError, InvalidParameterError

__all__ = ["DEMO_SCAN", "DEMO_UNITS", "DRAW_FILES", "SETTINGS", "Drawing", "DrawnSheet", "Settings",
           "check_outdir", "check_output", "check_sample", "demo_path", "detect", "draw", "draw_files",
           "drawn_sheet", "load", "naming", "no_glyph_warnings", "rendered_views", "same_file", "settings_from"]

#: Files ``draw`` writes into its output folder (and only these; see :func:`draw_files`).
DRAW_FILES = ("features.ply", "lines.ply", "lines.obj", "lines_3d.dxf", "sections.ply", "preview.png",
              "drawing.svg", "drawing.pdf", "drawing.dxf", "drawing.png", "viewer.html", "report.json")

#: The bundled scan (package data) and its unit (``data/NOTICE.md``).
DEMO_SCAN, DEMO_UNITS = "lion_takanawa_94k.ply", "m"


def draw_files(rendered=(), edited: bool = False) -> tuple:
    """The files ``draw`` writes: :data:`DRAW_FILES`, ``render_<view>.png`` for each view ``rendered``, and
    ``edits.json`` when ``edited``."""
    return (DRAW_FILES[:-1] + tuple(f"render_{v}.png" for v in rendered) + (("edits.json",) if edited else ())
            + DRAW_FILES[-1:])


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
        raise InvalidParameterError(f"-o/--output must end in {suffix}, got {str(out)!r}")
    if out.is_dir():
        raise InvalidParameterError(f"-o/--output {str(out)!r} is a directory; give a file name")
    if not out.absolute().parent.is_dir():
        raise InvalidParameterError(f"-o/--output: directory {str(out.parent)!r} does not exist")
    for src in inputs:
        if same_file(out, src):
            raise InvalidParameterError(f"-o/--output {str(out)!r} is the input file; refusing to overwrite it")


def check_outdir(out: Path, inputs: list[Path], names) -> None:
    """Refuse an output directory that is a file, or where the files ``names`` could not or must not be written."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InvalidParameterError(f"-o/--output {str(out)!r} exists and is not a directory")
    if not out.absolute().parent.is_dir():
        raise InvalidParameterError(f"-o/--output: directory {str(out.parent)!r} does not exist")
    for name in names:
        target = out / name
        if target.exists() and not target.is_file():
            raise InvalidParameterError(f"-o/--output: {str(target)!r} exists and is not a file")
        for src in inputs:
            if same_file(target, Path(src)):
                raise InvalidParameterError(f"-o/--output: {str(target)!r} is the input file; refusing to overwrite it")


def check_sample(sample: int | None) -> None:
    if sample is not None and sample < 4:
        raise InvalidParameterError(f"--sample must be >= 4, got {sample}")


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
    tiles = "run it with --tiles auto" if command == "draw" else \
        "run 'stoneline draw --tiles auto' on it (its features.ply holds these labels)"
    if sample is not None:
        hint = "sample fewer points (--sample)"
    elif exact:
        hint = tiles
    else:
        hint = f"this format is read whole: convert it to LAS/LAZ, binary PLY or NPY, which stream, and {tiles}"
    check_untiled(path, n + (sample or 0), exact, max_memory, hint)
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
            raise InvalidInputError(f"{path}: {exc}") from None
        raise


@contextlib.contextmanager
def no_glyph_warnings():
    """A name in a script the font lacks is drawn as boxes, without a warning per glyph."""
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"Glyph \d+ .* missing from font")
        yield


# ------------------------------------------------------------------ settings


@dataclass(frozen=True)
class Settings:
    """The four parameter sets of a run: detection, lines, drawing, tiles (each validates itself)."""

    detect: object = None  # DetectParams
    lines: object = None  # LineParams
    drawing: object = None  # DrawingParams
    tiles: object = None  # TileParams

    def __post_init__(self):
        from stoneline.drawing.params import DrawingParams
        from stoneline.method.params import DetectParams, LineParams
        from stoneline.tiling.params import TileParams

        for name, cls in (("detect", DetectParams), ("lines", LineParams), ("drawing", DrawingParams),
                          ("tiles", TileParams)):
            if getattr(self, name) is None:
                object.__setattr__(self, name, cls())

    @classmethod
    def preset(cls, name: str = "default") -> Settings:
        """The starting values of ``preset`` (``"default"`` or ``"paper"``, the paper's exact method)."""
        from stoneline.method.params import LINE_PRESETS, PRESETS

        if name not in PRESETS:
            raise InvalidParameterError(f"preset must be one of {', '.join(map(repr, PRESETS))}, got {name!r}")
        return cls(detect=PRESETS[name], lines=LINE_PRESETS[name])


def _setting_names() -> dict:
    """Option name (``--min-length`` -> ``min_length``, ``--pen`` -> ``pen``) -> (part, field, row)."""
    from stoneline.drawing.params import DrawingParams
    from stoneline.method.params import DetectParams, LineParams
    from stoneline.tiling.params import TileParams

    out = {}
    for part, cls in (("detect", DetectParams), ("lines", LineParams), ("drawing", DrawingParams),
                      ("tiles", TileParams)):
        for name, spec in cls.constraints.items():
            if spec.cli:
                out[spec.option(name).lstrip("-").replace("-", "_")] = (part, name, spec)
    return out


class _Settings(dict):
    """:data:`SETTINGS`, built on first use (it reads the parameter classes, which load the method)."""

    def _fill(self):
        if not dict.__len__(self):
            self.update(_setting_names())

    def __getitem__(self, key):
        self._fill()
        return dict.__getitem__(self, key)

    def __contains__(self, key):
        self._fill()
        return dict.__contains__(self, key)

    def __iter__(self):
        self._fill()
        return dict.__iter__(self)

    def __len__(self):
        self._fill()
        return dict.__len__(self)

    def items(self):
        self._fill()
        return dict.items(self)

    def keys(self):
        self._fill()
        return dict.keys(self)


#: Every option :func:`draw`, :func:`detect` and the studio take, by name: (part of :class:`Settings`, field, row).
SETTINGS = _Settings()


def settings_from(options: dict | None = None, base: Settings | None = None, *, parts=None) -> Settings:
    """:class:`Settings` from ``base`` (default: ``options["preset"]``, else the defaults) and ``options``.

    Values are what the command line takes (``"1:5"`` for the scale,
    ``"front,left"`` for the views, ``"outline=0.5"`` for the pens) or
    plain numbers, booleans and lists.  ``parts``, when given, are the parts
    of the settings the caller takes (the studio does not tile).

    Raises
    ------
    InvalidParameterError
        An unknown name, a bad value (naming the option) or an inconsistent set.
    """
    if options is None:
        options = {}
    if not isinstance(options, dict):
        raise InvalidParameterError("options must be a mapping of setting names to values")
    options = dict(options)
    preset = options.pop("preset", None)
    if base is None:
        base = Settings.preset("default" if preset is None else preset)
    elif preset is not None:
        raise InvalidParameterError("options: preset is only a starting point; it cannot change given settings")
    changes: dict = {"detect": {}, "lines": {}, "drawing": {}, "tiles": {}}
    for name, value in options.items():
        if name not in SETTINGS or (parts is not None and SETTINGS[name][0] not in parts):
            raise InvalidParameterError(f"options: unknown setting {name!r}")
        part, fname, spec = SETTINGS[name]
        if isinstance(value, (list, tuple)):
            value = ",".join(map(str, value))
        if isinstance(value, str):
            try:
                value = spec.parse(value) if spec.parse is not None else \
                    (spec.argtype(value) if spec.argtype not in (None, str) else value)
            except (TypeError, ValueError):
                raise InvalidParameterError(f"options: {name} cannot be {value!r}") from None
        changes[part][fname] = value
    try:
        return Settings(**{part: replace(getattr(base, part), **changes[part]) for part in changes})
    except TypeError as exc:
        raise InvalidParameterError(f"options: {exc}") from None


# ------------------------------------------------------------------ the sheet


@dataclass
class DrawnSheet:
    """A result with an illustrator's edits applied, and the sheet drawn from it.

    Attributes
    ----------
    result : Result
        The method's result, its lines edited.
    sheet : Sheet
        The drawing.
    info : dict
        What the sheet decided (scale, views, units, ...), for the report; ``info["edits"]`` counts the
        lines removed and re-typed, and the ids that named no line.
    provenance : dict
        The metadata written into every drawing file.
    ids : list of str or None
        The ids of the lines drawn (a re-typed line keeps the id of the unedited one).
    seconds : float
        How long the edits and the sheet took.
    """

    result: object
    sheet: object
    info: dict
    provenance: dict
    ids: list | None = None
    seconds: float = 0.0


def drawn_sheet(name, result, gparams, edits=None, ids=None) -> DrawnSheet:
    """The sheet of ``result`` (drawn with ``gparams``), ``edits`` applied to its lines first when given.

    ``name`` (a path) titles the drawing and is its provenance's input.
    Strokes name their lines by the ids the unedited lines have (``ids``,
    when the caller has them): a re-typed line keeps its id.
    """
    from stoneline.drawing.make import make_sheet
    from stoneline.edits import apply_edits, line_ids
    from stoneline.report import provenance

    t = time.perf_counter()
    stats = None
    if edits is not None:
        before = result.lines.polylines
        ids = line_ids(before) if ids is None else ids
        lines, ids_kept, unknown = apply_edits(before, edits, ids)
        result = replace(result, lines=replace(result.lines, polylines=lines))
        kinds = {i: pl.kind for i, pl in zip(ids, before)}
        retyped = sum(kinds[i] != pl.kind for i, pl in zip(ids_kept, lines))
        stats = {"removed": len(before) - len(lines), "retyped": retyped, "unknown": len(unknown)}
        ids = ids_kept
    meta = provenance(name, result, gparams)
    sheet, info = make_sheet(result.points, result.lines.polylines, gparams, title=Path(name).name, metadata=meta,
                             ids=ids)
    if stats is not None:
        info["edits"] = stats
    return DrawnSheet(result, sheet, info, meta, ids, time.perf_counter() - t)


# ------------------------------------------------------------------ drawing


def _cloud(source, name):
    """A :class:`PointCloud` of an in-memory source (an (n, 3) array or a cloud), and its name."""
    from stoneline.cloud import PointCloud, choose_offset

    if isinstance(source, PointCloud):
        return source, Path(name if name is not None else (source.source or "points"))
    xyz = np.asarray(source, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1:] != (3,):
        raise InvalidParameterError(f"source must be a path, a PointCloud or an (n, 3) array of points, "
                                    f"got shape {xyz.shape}")
    if not np.isfinite(xyz).all():
        raise InvalidInputError("source: the points hold NaN or infinite coordinates")
    name = Path(name if name is not None else "points")
    off = choose_offset(xyz)
    return PointCloud(xyz - off, offset=off, source=str(name)), name


def _is_path(source) -> bool:
    return isinstance(source, (str, os.PathLike))


@dataclass
class Drawing:
    """A scan drawn: the method's result, its sheet, and everything its files are written from.

    Made by :func:`draw`; :meth:`edit` gives the drawing with an
    illustrator's corrections.

    Attributes
    ----------
    name : Path
        The input (its file name titles the drawing).
    settings : Settings
    base : Result
        The method's result, unedited.
    drawn : DrawnSheet
        The sheet of the (edited) result.
    edits : Edits or None
        The corrections applied.
    seconds : dict
        Seconds of reading and drawing, then of every stage.
    cloud : PointCloud or None
        The points read (None for a tiled run, whose points stay in the file).
    """

    name: Path
    settings: Settings
    base: object
    drawn: DrawnSheet
    edits: object = None
    seconds: dict = field(default_factory=dict)
    cloud: object = None
    base_ids: list | None = None

    @property
    def result(self):
        """The method's result with the edits applied (what the files hold)."""
        return self.drawn.result

    @property
    def sheet(self):
        """The drawing's :class:`~stoneline.drawing.sheet.Sheet`."""
        return self.drawn.sheet

    @property
    def lines(self) -> list:
        """The 3D feature lines drawn (:class:`~stoneline.geometry.lines.Polyline`, local coordinates)."""
        return self.drawn.result.lines.polylines

    def line_counts(self) -> dict:
        """Lines drawn per kind: ``{"ridge": n, "valley": n, "boundary": n}``."""
        return self.drawn.result.lines.counts()

    def files(self) -> tuple:
        """The names of the files :meth:`write` writes."""
        return draw_files([im.name for im in self.sheet.images], self.edits is not None)

    def edit(self, edits) -> Drawing:
        """This drawing with ``edits`` applied to the unedited lines (an :class:`~stoneline.edits.Edits`,
        its JSON form as a dict, or the path of an ``edits.json``)."""
        from stoneline.edits import Edits, line_ids
        from stoneline.io.edits import edits_from_json, read_edits

        if _is_path(edits):
            edits = read_edits(edits)
        elif isinstance(edits, dict):
            edits = edits_from_json(edits, "edits")
        elif not isinstance(edits, Edits):
            raise InvalidParameterError(f"edits must be Edits, a dict or the path of an edits.json, "
                                        f"got {type(edits).__name__}")
        ids = self.base_ids if self.base_ids is not None else line_ids(self.base.lines.polylines)
        drawn = drawn_sheet(self.name, self.base, self.settings.drawing, edits, ids)
        return replace(self, drawn=drawn, edits=edits, base_ids=ids,
                       seconds={**self.seconds, "drawing": drawn.seconds})

    # -------------------------------------------------------------- files in memory

    def svg(self, *, show_hidden: bool = False) -> str:
        """``drawing.svg``'s text."""
        from stoneline.drawing.render import sheet_svg

        return sheet_svg(self.sheet, show_hidden=show_hidden)

    def pdf(self, *, show_hidden: bool = False) -> bytes:
        """``drawing.pdf``'s bytes."""
        from stoneline.drawing.render import sheet_pdf

        return sheet_pdf(self.sheet, show_hidden=show_hidden)

    def dxf(self, *, show_hidden: bool = True) -> bytes:
        """``drawing.dxf``'s bytes (the hidden layer on, as draw writes it: CAD users switch layers)."""
        from stoneline.drawing.render import sheet_dxf

        return sheet_dxf(self.sheet, show_hidden=show_hidden)

    def png(self, dpi: float | None = None) -> bytes:
        """``drawing.png``'s bytes, at ``dpi`` (default: draw's, 300 dpi or less on a very large sheet)."""
        from stoneline.drawing.png import png_dpi
        from stoneline.drawing.render import sheet_png

        return sheet_png(self.sheet, png_dpi(self.sheet.width, self.sheet.height) if dpi is None else dpi)

    def viewer(self, *, edited: bool = True, title: str | None = None) -> str:
        """``viewer.html``'s text: the points and the lines in a self-contained 3D page (``edited=False``:
        every line of the run, without the drawing's metadata, as the studio shows them).  ``title``
        defaults to the input's file name."""
        from stoneline.drawing.html import viewer_html

        result = self.result if edited else self.base
        return viewer_html(result.points.xyz, result.lines.polylines, colors=result.points.colors,
                           title=self.name.name if title is None else title,
                           metadata=self.drawn.provenance if edited else None)

    # -------------------------------------------------------------- files on disk

    def write(self, outdir, *, started: float | None = None) -> dict:
        """Write every file of :meth:`files` into ``outdir``, together (staged, then moved in: a failure
        leaves ``outdir`` as it was); return the report (report.json's content).

        ``started`` (a :func:`time.perf_counter` value) is when the run began, for the report's total.
        """
        import json

        from stoneline.drawing.png import png_dpi
        from stoneline.drawing.preview import plot_lines
        from stoneline.drawing.render import png_bytes, sheet_dxf, sheet_pdf, sheet_png, sheet_svg
        from stoneline.io import staged_outputs, write_lines_obj, write_lines_ply
        from stoneline.io.edits import write_edits
        from stoneline.io.features import write_features, write_features_streamed
        from stoneline.io.lines import lines_dxf3d
        from stoneline.report import draw_report, line_comments

        outdir = Path(outdir)
        t = time.perf_counter()
        t0 = t if started is None else started
        files = self.files()
        check_outdir(outdir, [self.name], files)
        result, sheet = self.result, self.sheet
        points, lines = result.points, result.lines.polylines
        offset = np.asarray(result.offset, dtype=np.float64)
        head = line_comments(self.name)
        info = dict(self.drawn.info)
        with staged_outputs(outdir, files) as stage, no_glyph_warnings():
            if self.cloud is not None:
                write_features(stage / "features.ply", self.cloud, result.detection, self.name)
            else:
                write_features_streamed(stage / "features.ply", self.name, result.detection, result.input_xyz)
            write_lines_ply(stage / "lines.ply", lines, offset=offset, comments=head)
            write_lines_obj(stage / "lines.obj", lines, offset=offset, comments=head)
            (stage / "lines_3d.dxf").write_bytes(lines_dxf3d(lines, offset=offset, comments=head))
            # the section profiles in 3D object coordinates: the same layout, kind 0
            write_lines_ply(stage / "sections.ply", sheet.sections, offset=offset, kinds=(0,),
                            comments=head + ["section profiles (kind 0), in the input's coordinates"])
            plot_lines(points.xyz, lines, stage / "preview.png", title=self.name.name)
            (stage / "drawing.svg").write_bytes(sheet_svg(sheet).encode("utf-8"))
            (stage / "drawing.pdf").write_bytes(sheet_pdf(sheet))
            (stage / "drawing.dxf").write_bytes(sheet_dxf(sheet, show_hidden=True))  # CAD users switch layers
            dpi = png_dpi(sheet.width, sheet.height)
            (stage / "drawing.png").write_bytes(sheet_png(sheet, dpi))
            info["png_dpi"] = dpi
            (stage / "viewer.html").write_bytes(self.viewer().encode("utf-8"))
            for im in sheet.images:  # shading="render": each view's render, also on its own
                (stage / f"render_{im.name}.png").write_bytes(png_bytes(im.rgba))
            seconds = {**self.seconds, "write": time.perf_counter() - t, **result.detection.info.seconds,
                       **result.lines.info.seconds, "total": time.perf_counter() - t0}
            if self.edits is not None:
                write_edits(stage / "edits.json", self.edits)
            report = draw_report(self.name, result, seconds, files, drawing=info)
            (stage / "report.json").write_text(json.dumps(report, indent=2) + "\n")
        return report


def draw(source, *, settings: Settings | None = None, name=None, sample: int | None = None, edits=None,
         on_stage: Callable | None = None, on_progress: Callable | None = None, cache=None, **options) -> Drawing:
    """The whole method on a scan: feature points, 3D feature lines and the drawing.

    Parameters
    ----------
    source : str, path-like, PointCloud or (n, 3) array
        A scan file (any format :func:`stoneline.io.read_cloud` reads) or points in memory.
    settings : Settings, optional
        The parameters; ``options`` change them.  Default: ``options["preset"]`` or the defaults.
    name : str or path-like, optional
        For points in memory: the name that titles the drawing (default ``"points"``).
    sample : int, optional
        Sample this many points on a mesh's surface instead of its vertices.
    edits : Edits, dict or path-like, optional
        An illustrator's corrections, applied to the lines (see :meth:`Drawing.edit`).
    on_stage : callable, optional
        Called with each stage's name when it starts (an untiled run).
    on_progress : callable, optional
        Called as ``on_progress(stage, done, total)`` over tiles (a run with ``tiles``).
    cache : DrawCache, optional
        Kept between calls on the same cloud: a change of parameters runs again only the stages it touches.
    **options
        Any option of ``stoneline draw``, by name (see the module's docstring).

    Returns
    -------
    Drawing

    Raises
    ------
    InvalidParameterError
        A bad option, or ``tiles`` with points in memory or with ``sample``.
    InvalidInputError
        An unreadable or unusable scan (the message names it).

    Examples
    --------
    >>> import stoneline
    >>> drawing = stoneline.draw(stoneline.app.demo_path(), units="m")
    >>> drawing.pdf()[:5]
    b'%PDF-'
    """
    from stoneline.method.run import draw_cloud
    from stoneline.tiling.driver import draw_tiled

    s = settings_from(options, settings)
    t0 = time.perf_counter()
    if _is_path(source):
        name = Path(source)
        if s.tiles.tiles is not None:
            if sample is not None:
                raise InvalidParameterError("--sample cannot be combined with --tiles (it samples the whole mesh "
                                            "in memory)")
            with naming(name):
                result = draw_tiled(name, s.detect, s.lines, s.tiles, on_progress=on_progress)
            if on_progress is not None:
                on_progress("drawing", 0, 1)
            seconds, cloud = {"read": 0.0}, None
        else:
            cloud = load(name, sample, s.tiles.max_memory)
            seconds = {"read": time.perf_counter() - t0}
    else:
        if s.tiles.tiles is not None:
            raise InvalidParameterError("tiles: a tiled run reads its points from a file; give the file's path")
        cloud, name = _cloud(source, name)
        if sample is not None:
            from stoneline.io import sample_surface

            check_sample(sample)
            cloud = sample_surface(cloud, sample, seed=0)
        seconds = {"read": 0.0}
    if cloud is not None:
        with naming(name):
            result = draw_cloud(cloud, s.detect, s.lines, on_stage=on_stage, cache=cache)
        if on_stage is not None:
            on_stage("drawing")
    drawn = drawn_sheet(name, result, s.drawing)
    drawing = Drawing(name, s, result, drawn, seconds={**seconds, "drawing": drawn.seconds}, cloud=cloud)
    return drawing.edit(edits) if edits is not None else drawing


def detect(source, *, settings: Settings | None = None, name=None, sample: int | None = None,
           on_stage: Callable | None = None, **options):
    """Ridge, valley and boundary labels of a scan's points (the detection stages alone).

    Parameters are those of :func:`draw` (the detection options and ``max_memory``).

    Returns
    -------
    Detection
        Labels, scores and normals per input point (:class:`~stoneline.method.results.Detection`).

    Examples
    --------
    >>> import numpy as np, stoneline
    >>> g = np.linspace(0.0, 40.0, 81)
    >>> x, y = np.meshgrid(g, g)
    >>> roof = np.c_[x.ravel(), y.ravel(), 20.0 - np.abs(x.ravel() - 20.0) / 2]
    >>> det = stoneline.detect(roof)
    >>> counts = det.label_counts()
    >>> counts["ridge"] > 0 and counts["valley"] == 0
    True
    """
    from stoneline.method.run import detect_cloud

    s = settings_from(options, settings, parts=("detect", "tiles"))
    if s.tiles.tiles is not None:
        raise InvalidParameterError("tiles: detect runs in memory; draw tiles a cloud (its features.ply holds "
                                    "the labels)")
    if _is_path(source):
        name = Path(source)
        cloud = load(name, sample, s.tiles.max_memory, command="detect")
    else:
        cloud, name = _cloud(source, name)
    with naming(name):
        return detect_cloud(cloud, s.detect, on_stage=on_stage)

