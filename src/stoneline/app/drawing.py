"""A scan drawn: :func:`draw`, :func:`detect`, and the :class:`Drawing` that gives and writes its files."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from stoneline.app.files import check_outdir, check_sample, draw_files, load, naming, no_glyph_warnings
from stoneline.app.settings import Settings, settings_from
from stoneline.errors import InvalidParameterError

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
    rollout : Sheet or None
        The rollout's sheet (``unroll``), when one was made.
    seconds : float
        How long the edits and the sheet took.
    """

    result: object
    sheet: object
    info: dict
    provenance: dict
    ids: list | None = None
    rollout: object = None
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
    rev = None
    if gparams.vessel or gparams.unroll != "off":  # one axis serves the vessel and the rollout
        from stoneline.geometry.revolution import fit_axis

        rev = fit_axis(result.points.xyz)
    sheet, info = make_sheet(result.points, result.lines.polylines, gparams, title=Path(name).name, metadata=meta,
                             ids=ids, source=str(name), revolution=rev)
    rollout = None
    if gparams.unroll != "off":
        from stoneline.drawing.make import make_rollout

        rollout, info["unroll"] = make_rollout(result.points, result.lines.polylines, gparams, units=info["units"],
                                               title=Path(name).name, metadata=meta, ids=ids, source=str(name),
                                               revolution=rev)
    if stats is not None:
        info["edits"] = stats
    return DrawnSheet(result, sheet, info, meta, ids, rollout, time.perf_counter() - t)


# ------------------------------------------------------------------ drawing


def _cloud(source, name):
    """A :class:`PointCloud` of an in-memory source (an (n, 3) array or a cloud), and its name.

    Non-finite rows are kept: the method drops them, as it does a file's (``info.dropped_nonfinite``).
    """
    from stoneline.cloud import PointCloud, choose_offset

    if isinstance(source, PointCloud):
        return source, Path(name if name is not None else (source.source or "points"))
    xyz = np.asarray(source, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1:] != (3,):
        raise InvalidParameterError(f"source must be a path, a PointCloud or an (n, 3) array of points, "
                                    f"got shape {xyz.shape}")
    name = Path(name if name is not None else "points")
    off = choose_offset(xyz)
    return PointCloud(xyz - off, offset=off, source=str(name)), name


def _is_path(source) -> bool:
    return isinstance(source, (str, os.PathLike))


def _as_edits(edits):
    """``edits`` as :class:`~stoneline.edits.Edits`: given so, as their JSON form (a dict), or as an edits.json path."""
    from stoneline.edits import Edits
    from stoneline.io.edits import edits_from_json, read_edits

    if _is_path(edits):
        return read_edits(edits)
    if isinstance(edits, dict):
        return edits_from_json(edits, "edits")
    if not isinstance(edits, Edits):
        raise InvalidParameterError(f"edits must be Edits, a dict or the path of an edits.json, "
                                    f"got {type(edits).__name__}", params=("edits",))
    return edits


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
        return draw_files([im.name for im in self.sheet.images], self.edits is not None,
                          self.drawn.rollout is not None)

    def edit(self, edits) -> Drawing:
        """This drawing with ``edits`` applied to the unedited lines (an :class:`~stoneline.edits.Edits`,
        its JSON form as a dict, or the path of an ``edits.json``).

        Lines are named by their ids (:func:`stoneline.edits.line_ids`), as the studio names them.

        Examples
        --------
        >>> import numpy as np, stoneline
        >>> from stoneline.edits import line_ids
        >>> g = np.linspace(0.0, 40.0, 81)
        >>> x, y = np.meshgrid(g, g)
        >>> roof = np.c_[x.ravel(), y.ravel(), 20.0 - np.abs(x.ravel() - 20.0) / 2]
        >>> drawing = stoneline.draw(roof, units="mm", views="top")
        >>> ridge = [i for i, pl in zip(line_ids(drawing.lines), drawing.lines) if pl.kind == 1]
        >>> edited = drawing.edit({"remove": ridge})
        >>> edited.line_counts()["ridge"], "edits.json" in edited.files()
        (0, True)
        """
        from stoneline.edits import line_ids

        edits = _as_edits(edits)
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
        from stoneline.drawing.dxf import sheet_dxf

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

        Examples
        --------
        >>> import tempfile, numpy as np, stoneline
        >>> g = np.linspace(0.0, 40.0, 81)
        >>> x, y = np.meshgrid(g, g)
        >>> roof = np.c_[x.ravel(), y.ravel(), 20.0 - np.abs(x.ravel() - 20.0) / 2]
        >>> with tempfile.TemporaryDirectory() as out:
        ...     report = stoneline.draw(roof, units="mm", views="top").write(out)
        >>> report["counts"]["lines"]["ridge"], report["files"][0]
        (1, 'features.ply')
        """

        from stoneline.drawing.png import png_dpi
        from stoneline.drawing.preview import plot_lines
        from stoneline.drawing.render import png_bytes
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
            (stage / "drawing.svg").write_bytes(self.svg().encode("utf-8"))
            (stage / "drawing.pdf").write_bytes(self.pdf())
            (stage / "drawing.dxf").write_bytes(self.dxf())
            dpi = png_dpi(sheet.width, sheet.height)
            (stage / "drawing.png").write_bytes(self.png(dpi))
            info["png_dpi"] = dpi
            (stage / "viewer.html").write_bytes(self.viewer().encode("utf-8"))
            if self.drawn.rollout is not None:
                from stoneline.drawing.dxf import sheet_dxf
                from stoneline.drawing.render import sheet_pdf, sheet_svg

                roll = self.drawn.rollout
                (stage / "rollout.svg").write_bytes(sheet_svg(roll).encode("utf-8"))
                (stage / "rollout.pdf").write_bytes(sheet_pdf(roll))
                (stage / "rollout.dxf").write_bytes(sheet_dxf(roll, show_hidden=True))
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
                raise InvalidParameterError("sample cannot be combined with tiles (it samples the whole mesh "
                                            "in memory)", params=("sample", "tiles"))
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
    ids = None
    if edits is not None:  # the sheet is drawn once, with the edits
        from stoneline.edits import line_ids

        edits, ids = _as_edits(edits), line_ids(result.lines.polylines)
    drawn = drawn_sheet(name, result, s.drawing, edits, ids)
    return Drawing(name, s, result, drawn, edits=edits, seconds={**seconds, "drawing": drawn.seconds}, cloud=cloud,
                   base_ids=ids)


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
