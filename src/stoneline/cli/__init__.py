"""Command line: parse, call the pipeline, print, exit code.  Nothing else.

Exit codes: 0 ok, 1 internal error, 2 bad usage or parameter, 3 unreadable or
invalid input, 4 not enough memory (the message says what to change).  A
failure prints one line and leaves no output file.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from stoneline import __version__
from stoneline.errors import InvalidInputError, InvalidParameterError, ResourceError, StonelineError

EXIT_OK, EXIT_INTERNAL, EXIT_USAGE, EXIT_INPUT, EXIT_MEMORY = 0, 1, 2, 3, 4


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors raise instead of exiting."""

    def error(self, message):  # noqa: D401 - argparse API
        raise InvalidParameterError(message)


def _direction(text: str) -> tuple:
    axes = {"x": (1, 0, 0), "y": (0, 1, 0), "z": (0, 0, 1)}
    t = text.strip().lower()
    if t.lstrip("+-") in axes:
        v = np.array(axes[t.lstrip("+-")], float) * (-1 if t.startswith("-") else 1)
        return tuple(v)
    try:
        v = tuple(float(c) for c in t.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an axis like +z or x,y,z, got {text!r}") from None
    if len(v) != 3:
        raise argparse.ArgumentTypeError(f"expected an axis like +z or x,y,z, got {text!r}")
    return v


def _add_detect_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("detection")
    g.add_argument("--preset", choices=("default", "paper"), default="default",
                   help="starting values: 'paper' = the paper's exact settings")
    g.add_argument("--method", choices=("wcp", "curvature", "ssi", "pfr-lsv", "std"),
                   help="feature score: wcp = the paper's method (default); the others are its comparison methods")
    g.add_argument("--neighbors", type=int, help="expected neighbour count for the automatic radius (default 16)")
    g.add_argument("--radius", type=float, help="neighbourhood radius in the input's units (default: automatic)")
    g.add_argument("--weights", choices=("robust", "paper", "none"), help="centroid weighting (default robust)")
    g.add_argument("--mu-r", type=float, help="roughness weight scale, input units (default: unit-free)")
    g.add_argument("--mu-theta", type=float, help="normal-difference weight scale (default: balance rule)")
    g.add_argument("--percentile", type=float, help="feature threshold as a percentile of |s| (paper: 80)")
    g.add_argument("--sigma", type=float, help="automatic threshold mean+SIGMA*std of |s| (default 1.5)")
    g.add_argument("--min-depth", type=float, help="threshold floor as a fraction of the radius (default 0.03)")
    g.add_argument("--boundary-angle", type=float, help="angle criterion in degrees (default 90)")
    g.add_argument("--use-normals", action="store_true", default=None, help="trust the input's normals")
    g.add_argument("--toward", type=_direction, help="orientation seed direction when no viewpoint (default +z)")
    g.add_argument("--sample", type=int, metavar="N", help="sample N points on a mesh's surface instead of its vertices")


def _detect_params(args):
    from stoneline.method.params import PRESETS

    params = PRESETS[args.preset]
    overrides = {
        name: getattr(args, name)
        for name in ("neighbors", "radius", "weights", "mu_r", "mu_theta", "percentile", "sigma",
                     "min_depth", "boundary_angle", "use_normals", "toward", "method")
        if getattr(args, name) is not None
    }
    return replace(params, **overrides)


def _same_file(a: Path, b: Path) -> bool:
    """Whether paths ``a`` and ``b`` name the same file (links and ``..`` resolved)."""
    if a.absolute().resolve() == b.absolute().resolve():
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist
        return False


def _check_output(out: Path, inputs: list[Path], suffix: str | None = None) -> None:
    """Refuse an output path that is unusable or would overwrite an input."""
    if suffix and out.suffix.lower() != suffix:
        raise InvalidParameterError(f"-o/--output must end in {suffix}, got {str(out)!r}")
    if out.is_dir():
        raise InvalidParameterError(f"-o/--output {str(out)!r} is a directory; give a file name")
    if not out.absolute().parent.is_dir():
        raise InvalidParameterError(f"-o/--output: directory {str(out.parent)!r} does not exist")
    for src in inputs:
        if _same_file(out, src):
            raise InvalidParameterError(f"-o/--output {str(out)!r} is the input file; refusing to overwrite it")


def _load(path: Path, sample: int | None, max_memory: float | None = None, command: str = "draw"):
    """Read ``path`` (sampled to ``sample`` points on a mesh), once the run is known to fit ``max_memory``.

    A run that would not fit is refused before the points are read, with the
    advice that fits the file: fewer ``--sample`` points, tiles (for the
    formats that stream), or a conversion to one that streams first.
    """
    from stoneline.io import count_points, read_cloud, sample_surface
    from stoneline.tiling.driver import check_untiled

    if sample is not None and sample < 4:
        raise InvalidParameterError(f"--sample must be >= 4, got {sample}")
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


def _summary(name: str, n: int, det, seconds: float) -> str:
    from stoneline.method.score.wcp import BOUNDARY, RIDGE, VALLEY

    c = np.bincount(det.labels, minlength=4)
    extra = f", {det.info['dropped_nonfinite']} non-finite dropped" if det.info.get("dropped_nonfinite") else ""
    if det.info.get("merged_duplicates"):
        extra += f", {det.info['merged_duplicates']} duplicate points merged"
    return (f"{name}: {n} points, radius {det.radius:.6g}, ridge {c[RIDGE]}, valley {c[VALLEY]}, "
            f"boundary {c[BOUNDARY]}{extra}, {seconds:.2f} s")


def _ascii(text: str) -> str:
    """``text`` for a PLY header or DXF comment, which hold ASCII only (non-ASCII escaped as \\uXXXX)."""
    return str(text).encode("ascii", "backslashreplace").decode("ascii")


@contextlib.contextmanager
def _naming(path: Path):
    """An input error raised by the method (a cloud too small, too degenerate) names the file."""
    try:
        yield
    except InvalidInputError as exc:
        if not str(exc).startswith(str(path)):
            raise InvalidInputError(f"{path}: {exc}") from None
        raise


@contextlib.contextmanager
def _no_glyph_warnings():
    """A name in a script the font lacks is drawn as boxes, without a warning per glyph."""
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"Glyph \d+ .* missing from font")
        yield


def _feature_columns(xyz, labels, normals, score) -> dict:
    """Vertex columns of the labelled-points PLY for global ``xyz`` and their results."""
    from stoneline.drawing.preview import label_colors

    rgb = label_colors(labels)
    return {
        "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2],
        "nx": normals[:, 0].astype(np.float32), "ny": normals[:, 1].astype(np.float32),
        "nz": normals[:, 2].astype(np.float32),
        "score": score.astype(np.float32), "label": labels,
        "red": rgb[:, 0], "green": rgb[:, 1], "blue": rgb[:, 2],
    }


def _feature_comments(det, input_path: Path) -> list:
    return [
        f"stoneline {__version__} detect",
        f"input {_ascii(input_path.name)}",
        "labels 0 none 1 ridge 2 valley 3 boundary",
        f"radius {det.radius:.9g} threshold {det.threshold:.9g}",
        "params " + json.dumps(det.info["params"], separators=(",", ":")),
    ]


def _features(cloud, det, input_path: Path) -> tuple[dict, list]:
    """Vertex columns and header comments of the labelled-points PLY."""
    return _feature_columns(cloud.global_xyz(), det.labels, det.normals, det.score), _feature_comments(det, input_path)


def _write_features_streamed(path: Path, input_path: Path, det) -> None:
    """The labelled-points PLY of a tiled run: the input read again chunk by chunk, in file order."""
    from stoneline.io import iter_chunks, open_source, write_ply_chunks

    source = open_source(input_path)
    chunks = (_feature_columns(xyz, det.labels[a:a + len(xyz)], det.normals[a:a + len(xyz)], det.score[a:a + len(xyz)])
              for a, xyz, _ in iter_chunks(source))
    write_ply_chunks(path, source.count, chunks, comments=_feature_comments(det, input_path))


def _stages(names, quiet: bool, stream=None):
    """A stage callback that drives a progress bar on a terminal, and the bar.

    The bar goes to ``stream`` (default stderr) and only when it is a
    terminal and not ``quiet``.
    """
    from tqdm import tqdm

    stream = sys.stderr if stream is None else stream
    bar = tqdm(total=len(names), unit="stage", leave=False, file=stream, mininterval=0,
               disable=quiet or not stream.isatty(), bar_format="{desc:<10} {bar} {n_fmt}/{total_fmt} {elapsed}")
    seen = []

    def on_stage(name):
        if seen:
            bar.update(1)
        seen.append(name)
        bar.set_description_str(name)

    return on_stage, bar


def run_detect(input_path: Path, output: Path, params, sample: int | None, picture: Path | None = None,
               quiet: bool = False, max_memory: float | None = None) -> dict:
    """Read, detect, write the labelled PLY (and optionally a PNG); return the info.

    A cloud that would need more than ``max_memory`` bytes (default: 80 % of
    the free memory) is refused before it is read.
    """
    from stoneline.drawing.preview import plot_labels
    from stoneline.io import atomic_output, write_ply
    from stoneline.method.pipeline import DETECT_STAGES, detect_cloud

    t0 = time.perf_counter()
    cloud = _load(input_path, sample, max_memory, command="detect")
    on_stage, bar = _stages(DETECT_STAGES, quiet)
    with bar:
        with _naming(input_path):
            det = detect_cloud(cloud, params, on_stage=on_stage)
    vertex, comments = _features(cloud, det, input_path)
    write_ply(output, vertex, comments=comments)
    if picture is not None:
        with atomic_output(picture) as tmp:
            with _no_glyph_warnings():
                plot_labels(cloud.xyz, det.labels, tmp, title=input_path.name)
    seconds = time.perf_counter() - t0
    if not quiet:
        print(_summary(output.name, len(cloud), det, seconds))
        print(f"  radius {det.radius:.6g} ({'given' if params.radius else 'automatic, mean ' + format(det.info['mean_neighbors'], '.1f') + ' neighbours'}), "
              f"normals: {det.info['orientation']}")
    return det.info


#: Files ``draw`` writes into its output directory (and only these).
DRAW_FILES = ("features.ply", "lines.ply", "lines.obj", "lines_3d.dxf", "preview.png",
              "drawing.svg", "drawing.pdf", "drawing.dxf", "drawing.png", "viewer.html", "report.json")


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {"stoneline": __version__, "python": sys.version.split()[0]}
    for pkg in ("numpy", "scipy", "numba", "plyfile", "ezdxf", "matplotlib"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    return out


def run_draw(input_path: Path, outdir: Path, dparams, lparams, sample: int | None, quiet: bool = False,
             gparams=None, tparams=None) -> dict:
    """Read, run the whole method, write the 3D line files, the drawing and the report; return the report.

    The files of :data:`DRAW_FILES` are written together (staged, then
    moved into ``outdir``): a failure leaves ``outdir`` as it was.
    ``tparams`` (:class:`~stoneline.tiling.params.TileParams`) with ``tiles`` set
    runs the method over tiles (:func:`stoneline.tiling.driver.draw_tiled`);
    untiled, a cloud larger than its ``max_memory`` is refused before it
    is read.
    """
    from stoneline.drawing.html import write_viewer
    from stoneline.drawing.layout import scale_text
    from stoneline.drawing.params import DrawingParams
    from stoneline.drawing.preview import plot_lines
    from stoneline.drawing.render import write_dxf, write_pdf, write_png, write_svg
    from stoneline.io import staged_outputs, write_lines_dxf3d, write_lines_obj, write_lines_ply, write_ply
    from stoneline.method.pipeline import DETECT_STAGES, LINE_STAGES, draw_cloud
    from stoneline.tiling.params import TileParams

    gparams = gparams or DrawingParams()
    tparams = tparams or TileParams()
    t0 = time.perf_counter()
    if tparams.tiles is None:
        cloud = _load(input_path, sample, tparams.max_memory)
        seconds = {"read": time.perf_counter() - t0}
        on_stage, bar = _stages(DETECT_STAGES + LINE_STAGES + ("drawing", "write"), quiet)
        with bar:
            with _naming(input_path):
                result = draw_cloud(cloud, dparams, lparams, on_stage=on_stage)
            det, lines = result.detection, result.lines
            on_stage("drawing")
            count = len(cloud)
            t = time.perf_counter()
            sheet, drawing_info, provenance = _sheet(input_path, cloud, result, gparams)
            seconds["drawing"] = time.perf_counter() - t
            on_stage("write")
    else:
        from stoneline.tiling.driver import draw_tiled

        if sample is not None:
            raise InvalidParameterError("--sample cannot be combined with --tiles (it samples the whole mesh in memory)")
        on_progress, bar = _tile_progress(quiet)
        with bar:
            with _naming(input_path):
                tr = draw_tiled(input_path, dparams, lparams, tparams, on_progress=on_progress)
            on_progress("drawing", 0, 1)
            det, lines, result, cloud, count = tr.detection, tr.lines, tr.drawing, tr.draw_cloud, tr.count
            seconds = {"read": 0.0}
            t = time.perf_counter()
            sheet, drawing_info, provenance = _sheet(input_path, cloud, result, gparams)
            seconds["drawing"] = time.perf_counter() - t
            on_progress("write", 0, 1)
    t = time.perf_counter()
    offset = np.asarray(cloud.offset, dtype=np.float64)
    head = [f"stoneline {__version__} draw", f"input {_ascii(input_path.name)}",
            "kind 1 ridge 2 valley 3 boundary"]
    used = result.detection.used if result.detection.used is not None else slice(None)
    with staged_outputs(outdir, DRAW_FILES) as stage, _no_glyph_warnings():
        if tparams.tiles is None:
            vertex, comments = _features(cloud, det, input_path)
            write_ply(stage / "features.ply", vertex, comments=comments)
        else:
            _write_features_streamed(stage / "features.ply", input_path, det)
        write_lines_ply(stage / "lines.ply", lines.polylines, offset=offset, comments=head)
        write_lines_obj(stage / "lines.obj", lines.polylines, offset=offset, comments=head)
        write_lines_dxf3d(stage / "lines_3d.dxf", lines.polylines, offset=offset, comments=head)
        plot_lines(cloud.xyz[used], lines.polylines, stage / "preview.png", title=input_path.name)
        write_svg(sheet, stage / "drawing.svg")
        write_pdf(sheet, stage / "drawing.pdf")
        write_dxf(sheet, stage / "drawing.dxf", show_hidden=True)  # CAD users switch layers themselves
        dpi = png_dpi(sheet.width, sheet.height)
        write_png(sheet, stage / "drawing.png", dpi=dpi)
        drawing_info["png_dpi"] = dpi
        colors = cloud.colors[used] if cloud.colors is not None else None
        write_viewer(stage / "viewer.html", cloud.xyz[used], lines.polylines, colors=colors,
                     title=input_path.name, metadata=provenance)
        seconds["write"] = time.perf_counter() - t
        seconds.update(det.info["seconds"])
        seconds.update(lines.info["seconds"])
        seconds["total"] = time.perf_counter() - t0
        report = _draw_report(input_path, count, offset, det, lines, seconds)
        report["drawing"] = drawing_info
        if tparams.tiles is not None:
            report["tiles"] = det.info["tiles"]
        (stage / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    if drawing_info["units_guessed"] and not quiet:
        print(f"stoneline: warning: units guessed as {drawing_info['units']} from the extent "
              f"{drawing_info['extent']:.4g}; give --units mm|cm|m to confirm", file=sys.stderr)
    if not quiet:
        c = report["counts"]["points"]
        n_lines = lines.info["lines"]
        tiled = "" if tparams.tiles is None else f" in {det.info['tiles']['count']} tiles"
        print(f"{input_path.name}: {count} points{tiled}, ridge {c['ridge']}, valley {c['valley']}, "
              f"boundary {c['boundary']} -> lines: {n_lines['ridge']} ridge, {n_lines['valley']} valley, "
              f"{n_lines['boundary']} boundary; drawing at {scale_text(sheet.scale)} on "
              f"{sheet.width:.0f} x {sheet.height:.0f} mm, {seconds['total']:.2f} s")
        print(f"  wrote {', '.join(DRAW_FILES)} to {outdir}")
    return report


def _sheet(input_path: Path, cloud, result, gparams):
    """The drawing sheet, its info, and the provenance written into every drawing file."""
    from stoneline.drawing.make import make_sheet

    provenance = {"input": input_path.name, "stoneline": __version__, "detect": result.detection.info.get("params")
                  or {}, "lines": result.lines.info["params"], "drawing": _jsonable(gparams)}
    sheet, info = make_sheet(cloud, result, gparams, title=input_path.name, metadata=provenance)
    return sheet, info, provenance


def _tile_progress(quiet: bool, stream=None):
    """A progress callback over the passes and tiles of a tiled run, and its bar (terminal only)."""
    from tqdm import tqdm

    stream = sys.stderr if stream is None else stream
    bar = tqdm(total=1, unit="tile", leave=False, file=stream, mininterval=0.2,
               disable=quiet or not stream.isatty(), bar_format="{desc:<16} {bar} {n_fmt}/{total_fmt} {elapsed}")

    def on_progress(stage, done, total):
        if bar.total != total:
            bar.reset(total=total)
        bar.n = done
        bar.set_description_str(stage)
        bar.refresh()

    return on_progress, bar


#: Most pixels of drawing.png: an A2 sheet still gets 300 dpi.
MAX_PNG_PIXELS = 40_000_000


def png_dpi(width_mm: float, height_mm: float) -> float:
    """300 dpi, or less so that the PNG stays under :data:`MAX_PNG_PIXELS` and 65,000 pixels a side."""
    inches2 = (width_mm / 25.4) * (height_mm / 25.4)
    side = max(width_mm, height_mm) / 25.4
    return float(min(300.0, (MAX_PNG_PIXELS / inches2) ** 0.5, 65_000 / side))


def _jsonable(params) -> dict:
    from dataclasses import asdict

    return json.loads(json.dumps(asdict(params), default=str))


def _draw_report(input_path: Path, count: int, offset, det, lines, seconds: dict) -> dict:
    """The provenance of a ``draw`` run: input, parameters, versions, seconds, counts."""
    from datetime import datetime, timezone

    from stoneline.method.score.wcp import LABEL_NAMES

    counts = np.bincount(det.labels, minlength=4)
    return {
        "input": str(input_path),
        "points": int(count),
        "offset": [float(v) for v in offset],
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "versions": _versions(),
        "parameters": {
            "detect": det.info["params"],
            "lines": lines.info["params"],
            "resolved": {
                "radius": det.radius, "threshold": det.threshold,
                "mean_spacing": det.info["mean_spacing"], "mean_neighbors": det.info["mean_neighbors"],
                "refine_radius": lines.info["refine_radius"], "voxel": lines.info["voxel"],
                "growth_radius": lines.info["growth_radius"], "orientation": det.info["orientation"],
            },
        },
        "seconds": {k: round(float(v), 4) for k, v in seconds.items()},
        "counts": {
            "points": {LABEL_NAMES[k]: int(counts[k]) for k in range(4)},
            "sparse_points": lines.info["sparse_points"],
            "lines": lines.info["lines"],
            "junctions": lines.info["junctions"],
            "line_length": {LABEL_NAMES[k]: float(sum(pl.length() for pl in lines.polylines if pl.kind == k))
                            for k in (1, 2, 3)},
            "dropped_nonfinite": det.info.get("dropped_nonfinite", 0),
            "merged_duplicates": det.info.get("merged_duplicates", 0),
            "refine_truncated": lines.info.get("refine_truncated", 0),
        },
        "files": list(DRAW_FILES),
    }


def cmd_detect(args) -> int:
    params = _detect_params(args)
    memory = None if args.max_memory is None else parse_memory(args.max_memory)
    _check_output(args.output, [args.input], ".ply")
    run_detect(args.input, args.output, params, args.sample, quiet=args.quiet, max_memory=memory)
    return EXIT_OK


def _add_line_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("feature lines")
    g.add_argument("--refine-iterations", type=int, help="refinement iterations eta (default 4)")
    g.add_argument("--refine-radius", type=float, help="first refinement radius, multiple of r (default 2)")
    g.add_argument("--voxel", type=float, help="sparse-point voxel, multiple of the mean spacing (default 1)")
    g.add_argument("--growth-n", type=float, help="growth radius R = n x mean spacing (Eq. 17, default 3)")
    g.add_argument("--tau", type=float, help="seed angle threshold in degrees (default 15)")
    g.add_argument("--grow-angle", type=float, help="largest growth-step angle, degrees (default 90 = none)")
    g.add_argument("--absorb", type=float, help="points within this x R of a line join it (default 0.5)")
    g.add_argument("--link-gap", type=float, help="join line ends within this x R (default 5; 0 = off)")
    g.add_argument("--link-angle", type=float, help="largest end-to-gap angle when joining, degrees (default 30)")
    g.add_argument("--junction", type=float, help="join crease ends to boundaries within this x R (default 1)")
    g.add_argument("--smooth", type=int, help="smoothing iterations per line (default 2; paper 0)")
    g.add_argument("--min-length", type=float, help="drop lines shorter than this x R (default 4)")
    g.add_argument("--simplify", type=float, help="vertex tolerance, multiple of the mean spacing (default 0.1; 0 = off)")


def _add_drawing_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("drawing")
    g.add_argument("--views", help="comma list of front, back, left, right, top, bottom (default front,left)")
    g.add_argument("--up", help="the object's up axis, e.g. z or -y (default: z for scans, principal axis for meshes)")
    g.add_argument("--front", help="axis from the object toward the front viewer (default: largest silhouette)")
    g.add_argument("--units", choices=("mm", "cm", "m"), help="the input's unit (default: guessed, with a warning)")
    g.add_argument("--scale", help="drawing scale like 1:5 or 2:1 (default: the largest that fits the paper)")
    g.add_argument("--paper", choices=("A4", "A3", "A2", "fit"), help="sheet size (default A4)")
    g.add_argument("--pen", help="printed line widths in mm, e.g. outline=0.5,valley=0.13 "
                                 "(defaults outline 0.35, ridge 0.25, valley 0.18, boundary 0.25, hidden 0.18, annotation 0.18)")


def _drawing_params(args):
    from stoneline.drawing.layout import parse_scale
    from stoneline.drawing.params import DrawingParams
    from stoneline.drawing.views import parse_views

    kw = {}
    if args.views is not None:
        kw["views"] = parse_views(args.views)
    for name in ("up", "front", "units", "paper"):
        if getattr(args, name) is not None:
            kw[name] = getattr(args, name)
    if args.scale is not None:
        kw["scale"] = parse_scale(args.scale)
    if args.pen is not None:
        pairs = []
        for item in args.pen.split(","):
            name, _, value = item.partition("=")
            try:
                pairs.append((name.strip().upper(), float(value)))
            except ValueError:
                raise InvalidParameterError(f"--pen: expected layer=mm pairs like outline=0.35, got {item!r}") from None
        kw["weights"] = tuple(pairs)
    return DrawingParams(**kw)


_LINE_OPTIONS = ("refine_iterations", "refine_radius", "voxel", "growth_n", "tau", "grow_angle", "absorb", "link_gap",
                 "link_angle", "junction", "smooth", "min_length", "simplify")


def _line_params(args):
    from stoneline.method.params import LINE_PRESETS

    overrides = {name: getattr(args, name) for name in _LINE_OPTIONS if getattr(args, name) is not None}
    return replace(LINE_PRESETS[args.preset], **overrides)


def _check_outdir(out: Path, inputs: list[Path]) -> None:
    """Refuse an output directory that is a file, or where ``draw`` could not or must not write its files."""
    if out.exists() and not out.is_dir():
        raise InvalidParameterError(f"-o/--output {str(out)!r} exists and is not a directory")
    if not out.absolute().parent.is_dir():
        raise InvalidParameterError(f"-o/--output: directory {str(out.parent)!r} does not exist")
    for name in DRAW_FILES:
        target = out / name
        if target.exists() and not target.is_file():
            raise InvalidParameterError(f"-o/--output: {str(target)!r} exists and is not a file")
        for src in inputs:
            if _same_file(target, src):
                raise InvalidParameterError(f"-o/--output: {str(target)!r} is the input file; refusing to overwrite it")


def cmd_draw(args) -> int:
    dparams = _detect_params(args)
    lparams = _line_params(args)
    gparams = _drawing_params(args)
    tparams = _tile_params(args)
    _check_outdir(args.output, [args.input])
    run_draw(args.input, args.output, dparams, lparams, args.sample, quiet=args.quiet, gparams=gparams,
             tparams=tparams)
    return EXIT_OK


def parse_memory(text: str) -> float:
    """Bytes from '8G', '512M', '1.5GB', '2e9' (K, M, G, T are powers of 1024)."""
    t = str(text).strip().upper().removesuffix("B").removesuffix("I")
    mult = {"K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}.get(t[-1:], 1)
    try:
        v = float(t[:-1] if mult != 1 else t) * mult
    except ValueError:
        raise InvalidParameterError(f"--max-memory: expected a size like 8G or 512M, got {text!r}") from None
    if not (np.isfinite(v) and v > 0):
        raise InvalidParameterError(f"--max-memory must be > 0, got {text!r}")
    return v


def _tile_params(args):
    """The :class:`~stoneline.tiling.params.TileParams` of --tiles, --scheduler, --workers, --max-memory."""
    from stoneline.tiling.params import TileParams

    tiles = getattr(args, "tiles", None)
    if tiles is not None and tiles != "auto":
        try:
            tiles = int(tiles)
        except ValueError:
            raise InvalidParameterError(f"--tiles must be 'auto' or a whole number >= 1, got {args.tiles!r}") from None
    return TileParams(tiles=tiles, scheduler=getattr(args, "scheduler", None), workers=getattr(args, "workers", None),
                      max_memory=None if args.max_memory is None else parse_memory(args.max_memory))


def _add_tile_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("large clouds")
    g.add_argument("--tiles", metavar="auto|N", help="split the cloud into spatial tiles run as dask tasks "
                   "(auto: tiles of at most 2M points, fitted to --max-memory)")
    g.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run the tiles on this dask scheduler "
                   "(default: a local cluster; 'inline' = one after the other in this process)")
    g.add_argument("--workers", type=int, help="workers of the local cluster (default: cores, at most 4)")
    _add_memory_option(g, tiles=True)


def _add_memory_option(g, tiles: bool = False) -> None:
    g.add_argument("--max-memory", metavar="SIZE", help="memory the run may use, e.g. 6G (default: 80%% of the "
                                                        "free memory); a cloud that needs more is refused before "
                                                        "it is read" + ("; --tiles are fitted to it" if tiles else ""))


def cmd_benchmark(args) -> int:
    """Every method on every file with truth; optional robustness and sensitivity runs."""
    import csv
    import io as _io

    from stoneline.drawing.preview import plot_methods, plot_series
    from stoneline.evaluate import benchmark as bm
    from stoneline.io import staged_outputs
    from stoneline.method.score import METHODS

    methods = [m.strip() for m in (args.methods or ",".join(METHODS)).split(",") if m.strip()]
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods:
        raise InvalidParameterError(f"--methods must be a comma list of {', '.join(METHODS)}, got {args.methods!r}")
    files = list(args.files) or bm.default_files()
    if not files:
        raise InvalidParameterError("benchmark: no FILES given, and no ../shared/data/gt here to default to")
    for f in files:
        if not f.exists():
            raise InvalidInputError(f"{f}: no such file")
    noise = bm.parse_noise(args.noise) if args.noise else []
    density = []
    if args.density:
        try:
            density = [float(v) for v in args.density.split(",") if v.strip()]
        except ValueError:
            raise InvalidParameterError(f"--density: expected ratios like 1,0.5,0.25, got {args.density!r}") from None
        for v in density:
            if not 0 < v <= 1:
                raise InvalidParameterError(f"--density ratios must be in (0, 1], got {v!r}")
    sweeps = [bm.parse_sweep(s) for s in (args.sweep or [])]
    base = _detect_params(args)
    if args.sample is not None and args.sample < 4:
        raise InvalidParameterError(f"--sample must be >= 4, got {args.sample}")
    _check_benchmark_outdir(args.output, files)
    if args.report is not None:
        rep = args.report
        if rep.is_dir() or not rep.absolute().parent.is_dir() or rep.absolute() == args.output.absolute():
            raise InvalidParameterError(f"--report {str(rep)!r}: expected a file in an existing directory")
        if any(_same_file(rep, f) for f in files):
            raise InvalidParameterError(f"--report {str(rep)!r} is an input file; refusing to overwrite it")
    for key, values in sweeps:  # fail now, not after the long runs
        for v in values:
            bm.sweep_params(replace(base, method="wcp"), key, v)
    from tqdm import tqdm

    cases = [bm.load_case(f, sample=args.sample or 200_000) for f in files]
    with tqdm(total=bm.run_count(cases, methods, noise, density, sweeps), unit="run", file=sys.stderr,
              disable=args.quiet or not sys.stderr.isatty()) as bar:
        def on_run(description):
            bar.set_description_str(description)
            bar.update(1)

        result, pictures = bm.run_all(cases, methods, base, noise=noise, density=density, sweeps=sweeps,
                                      on_run=on_run)
    md = "# stoneline benchmark\n\n" + _benchmark_header(args, files, methods, base) + "\n"
    md += bm.markdown(result, methods)
    with staged_outputs(args.output, BENCHMARK_FILES + tuple(f"{c}_methods.png" for c in pictures)
                        + ("robustness.png", "sensitivity.png")) as stage:
        (stage / "benchmark.md").write_text(md)
        buf = _io.StringIO()
        w = csv.DictWriter(buf, fieldnames=["file", "method", "precision", "recall", "f1", "kind_agreement", "seconds",
                                            "n_points", "n_pred", "n_true"], lineterminator="\n")
        w.writeheader()
        w.writerows(result.rows)
        (stage / "results.csv").write_text(buf.getvalue())
        (stage / "results.json").write_text(json.dumps(
            {"methods": methods, "files": [str(f) for f in files], "params": _jsonable(base), "rows": result.rows,
             "robustness": result.robustness, "sensitivity": result.sensitivity}, indent=1, default=str) + "\n")
        for name, (case, labels) in pictures.items():
            plot_methods(case.cloud.xyz, labels, stage / f"{name}_methods.png", title=name, truth=case.truth)
        if result.robustness:
            series = {}
            for e in result.robustness:
                if e["kind"] == "noise":
                    x, y = series.setdefault(f"{e['file']} {e['method']}", ([], []))
                    x.append(e["sigma_spacings"])
                    y.append(e["f1"])
            if series:
                plot_series(series, stage / "robustness.png", xlabel="noise σ (mean spacings)",
                            title="F1 under Gaussian noise")
        if result.sensitivity:
            series = {}
            for e in result.sensitivity:
                if isinstance(e["value"], str):  # e.g. mu-r "unit-free": in the table, not on the axis
                    continue
                x, y = series.setdefault(f"{e['file']} {e['parameter']}", ([], []))
                x.append(float(e["value"]))
                y.append(e["f1"])
            if series:
                plot_series(series, stage / "sensitivity.png", xlabel="parameter value",
                            title="F1 per parameter value",
                            logx=any(e["parameter"] == "mu-r" for e in result.sensitivity))
    if args.report is not None:
        from stoneline.io import atomic_output

        with atomic_output(args.report) as tmp:
            tmp.write_text(md)
    if not args.quiet:
        print(md)
        print(f"wrote benchmark.md, results.csv, results.json and pictures to {args.output}")
    return EXIT_OK


#: Files ``benchmark`` always writes into its output directory (plus one PNG per file).
BENCHMARK_FILES = ("benchmark.md", "results.csv", "results.json")


def _check_benchmark_outdir(out: Path, inputs: list[Path]) -> None:
    if out.exists() and not out.is_dir():
        raise InvalidParameterError(f"-o/--output {str(out)!r} exists and is not a directory")
    if not out.absolute().parent.is_dir():
        raise InvalidParameterError(f"-o/--output: directory {str(out.parent)!r} does not exist")
    for src in inputs:
        if any(_same_file(out / name, src) for name in BENCHMARK_FILES) or \
                (src.name.endswith("_methods.png") and src.absolute().parent == out.absolute()):
            raise InvalidParameterError(f"-o/--output: {str(src)!r} is an input file inside it; refusing to "
                                        "overwrite it")


def _benchmark_header(args, files, methods, base) -> str:
    import platform

    cmd = "stoneline benchmark " + " ".join(sys.argv[2:]) if sys.argv and sys.argv[1:2] == ["benchmark"] else \
        "stoneline benchmark"
    return (f"Generated by `{cmd}` with stoneline {__version__} on {platform.machine()} "
            f"({os.cpu_count()} cores). Files: {', '.join(Path(f).name for f in files)}. Methods: "
            f"{', '.join(methods)}; every method uses the same radius (automatic, {base.neighbors} expected "
            f"neighbours), the same threshold rule "
            f"({'percentile ' + str(base.percentile) if base.percentile else 'mean + ' + str(base.sigma) + ' sd of |score|'})"
            f" and the same boundary test, so they differ only by the score. Meshes are sampled to "
            f"{args.sample or 200_000} points; their truth is their sharp edges (dihedral > 30°).\n")


def cmd_evaluate(args) -> int:
    if args.tol is not None and not (np.isfinite(args.tol) and args.tol > 0):
        raise InvalidParameterError(f"--tol must be > 0, got {args.tol!r}")
    from stoneline.io.ply import ply_has_edges

    if ply_has_edges(args.features):
        return _evaluate_lines(args)
    from stoneline.evaluate import crease_scores
    from stoneline.evaluate.truth import load_truth
    from stoneline.io import read_cloud

    feats = read_cloud(args.features)
    if "label" not in feats.fields:
        raise InvalidInputError(f"{args.features.name}: no 'label' property (expected a stoneline detect output)")
    pred = np.asarray(feats.fields["label"]).astype(np.uint8)
    truth = load_truth(args.truth, feats.xyz + feats.offset)
    s = crease_scores(pred, truth)
    if args.json:
        print(json.dumps({k: (None if v is None else float(v)) for k, v in s.items()}))
    else:
        agree = "n/a" if s["kind_agreement"] is None else f"{s['kind_agreement']:.3f}"
        print(f"{args.features.name} vs {args.truth.name}: precision {s['precision']:.3f}, recall {s['recall']:.3f}, "
              f"F1 {s['f1']:.3f}, ridge/valley agreement {agree} ({s['n_pred']} detected, {s['n_true']} true)")
    return EXIT_OK


def _line_tolerance(args) -> float:
    """--tol, or 3 mean point spacings from the report.json ``draw`` wrote beside the lines."""
    if args.tol is not None:  # checked by cmd_evaluate
        return float(args.tol)
    report = args.features.parent / "report.json"
    try:
        spacing = float(json.loads(report.read_text())["parameters"]["resolved"]["mean_spacing"])
    except (OSError, ValueError, KeyError, TypeError):
        spacing = float("nan")
    if not (np.isfinite(spacing) and spacing > 0):
        raise InvalidParameterError(
            f"--tol is needed: no readable {report} with the cloud's mean spacing beside {args.features.name}"
        )
    return 3.0 * spacing


def _evaluate_lines(args) -> int:
    from stoneline.evaluate import curve_scores, filter_curves
    from stoneline.evaluate.truth import load_truth_curves
    from stoneline.io import read_lines_ply

    tol = _line_tolerance(args)
    pred = read_lines_ply(args.features)
    truth = load_truth_curves(args.truth)
    try:
        crease = curve_scores(filter_curves(pred, (1, 2)), filter_curves(truth, (1, 2)), tol)
        every = curve_scores(pred, truth, tol)
    except InvalidParameterError as exc:
        if "samples needed" in str(exc):
            raise InvalidParameterError(f"--tol {tol:.6g} is too small for these lines: {exc}") from None
        raise
    if args.json:
        print(json.dumps({"tol": tol, "crease": crease, "all": every}))
        return EXIT_OK

    def f(v, spec=".3f"):
        return "n/a" if v is None else format(v, spec)

    print(f"{args.features.name} vs {args.truth.name} (tolerance {tol:.6g}): ridge+valley completeness "
          f"{f(crease['completeness'])}, precision {f(crease['precision'])}, pieces per curve "
          f"{f(crease['pieces'], '.2f')}, ridge/valley agreement {f(crease['kind_agreement'])} "
          f"({crease['n_pred']} lines, {crease['n_truth']} truth curves)")
    for kind, s in every["by_kind"].items():
        print(f"  {kind:<8} completeness {f(s['completeness'])}, precision {f(s['precision'])}, "
              f"pieces {f(s['pieces'], '.2f')} ({s['n_pred']} lines, {s['n_truth']} truth curves)")
    return EXIT_OK


def cmd_demo(args) -> int:
    from importlib.resources import as_file, files

    if args.units is None:
        args.units = "m"  # the bundled lion is in metres (NOTICE.md)
    dparams, lparams, gparams = _detect_params(args), _line_params(args), _drawing_params(args)
    _check_outdir(args.output, [])
    with as_file(files("stoneline") / "data" / "lion_takanawa_94k.ply") as scan:
        run_draw(Path(scan), args.output, dparams, lparams, None, quiet=args.quiet, gparams=gparams)
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="stoneline", description="Archaeological line drawings from 3D scans of sculptures.")
    p.add_argument("--version", action="version", version=f"stoneline {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    d = sub.add_parser("detect", help="label ridge, valley and boundary points of a scan",
                       description="Label ridge, valley and boundary points; write a binary PLY in input order.")
    d.add_argument("input", type=Path, help="scan: ply pcd xyz txt pts csv npy las laz e57 obj stl off")
    d.add_argument("-o", "--output", type=Path, required=True, help="output PLY")
    d.add_argument("-q", "--quiet", action="store_true")
    _add_detect_options(d)
    _add_memory_option(d.add_argument_group("large clouds"))
    d.set_defaults(func=cmd_detect)

    w = sub.add_parser("draw", help="the whole method: feature points and 3D feature lines",
                       description="Detect feature points, refine them, grow ridge, valley and boundary lines; "
                                   "write " + ", ".join(DRAW_FILES) + " into OUTDIR.")
    w.add_argument("input", type=Path, help="scan: ply pcd xyz txt pts csv npy las laz e57 obj stl off")
    w.add_argument("-o", "--output", type=Path, required=True, metavar="OUTDIR", help="output directory")
    w.add_argument("-q", "--quiet", action="store_true")
    _add_detect_options(w)
    _add_line_options(w)
    _add_drawing_options(w)
    _add_tile_options(w)
    w.set_defaults(func=cmd_draw)

    b = sub.add_parser("benchmark", help="compare the methods on files with truth (the paper's Tables 1-2)",
                       description="Run every method on every file with a truth; print and write the tables "
                                   "(benchmark.md, results.csv, results.json) and a picture per file into OUTDIR.")
    b.add_argument("files", nargs="*", type=Path, metavar="FILES",
                   help="labelled PLY (label property or ground-truth colours) or meshes "
                        "(default: ../shared/data/gt and fandisk, when present)")
    b.add_argument("-o", "--output", type=Path, default=Path("stoneline-benchmark"), metavar="OUTDIR")
    b.add_argument("--methods", help="comma list of wcp, curvature, ssi, pfr-lsv, std (default all)")
    b.add_argument("--noise", help="robustness: noise levels, e.g. 0.25x,0.5x,1x (x = mean spacings) or 1,3,5 "
                                   "(input units); 0 is the clean reference")
    b.add_argument("--density", help="robustness: downsampling ratios, e.g. 1,0.5,0.25")
    b.add_argument("--sweep", action="append", metavar="NAME[=V,...]",
                   help="sensitivity of the main method: neighbors, mu-r, percentile, boundary-angle "
                        "(bare name: the paper's values; mu-r also 'unit-free', the default); repeatable")
    b.add_argument("--report", type=Path, help="also write the markdown tables to this file")
    b.add_argument("-q", "--quiet", action="store_true")
    _add_detect_options(b)
    b.set_defaults(func=cmd_benchmark)

    e = sub.add_parser("evaluate", help="score detected points or lines against a truth",
                       description="Points (a 'detect' PLY or draw's features.ply): precision, recall, F1. "
                                   "Lines (draw's lines.ply): completeness, precision and pieces per truth curve.")
    e.add_argument("features", type=Path, metavar="RESULT", help="a 'stoneline detect' PLY, or a lines PLY from draw")
    e.add_argument("--truth", type=Path, required=True,
                   help="points: labelled PLY (label property or ground-truth colours) or a mesh with sharp edges; "
                        "lines: a lines PLY or a mesh with sharp edges")
    e.add_argument("--tol", type=float, help="line tolerance in the input's units "
                                             "(default 3 mean spacings, from report.json beside the lines)")
    e.add_argument("--json", action="store_true", help="print the scores as JSON")
    e.set_defaults(func=cmd_evaluate)

    m = sub.add_parser("demo", help="run draw on the bundled lion scan",
                       description="Run 'draw' on the bundled scan of a stone guardian lion (94k points).")
    m.add_argument("-o", "--output", type=Path, default=Path("stoneline-demo"), metavar="OUTDIR",
                   help="output directory (default stoneline-demo)")
    m.add_argument("-q", "--quiet", action="store_true")
    _add_detect_options(m)
    _add_line_options(m)
    _add_drawing_options(m)
    m.set_defaults(func=cmd_demo)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point: ``stoneline ...``; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return EXIT_USAGE
        return args.func(args)
    except SystemExit as e:  # --help / --version
        return int(e.code or 0)
    except InvalidParameterError as e:
        print(f"stoneline: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except InvalidInputError as e:
        print(f"stoneline: error: {e}", file=sys.stderr)
        return EXIT_INPUT
    except ResourceError as e:
        print(f"stoneline: error: {e}", file=sys.stderr)
        return EXIT_MEMORY
    except StonelineError as e:
        print(f"stoneline: error: {e}", file=sys.stderr)
        return EXIT_INTERNAL
    except MemoryError:
        print("stoneline: error: out of memory; give a smaller --max-memory to be told before, or use --tiles auto",
              file=sys.stderr)
        return EXIT_MEMORY
    except KeyboardInterrupt:
        print("stoneline: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # last resort: one line, no traceback
        if os.environ.get("STONELINE_DEBUG"):
            raise
        print(f"stoneline: internal error: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''} "
              "(set STONELINE_DEBUG=1 for a traceback)", file=sys.stderr)
        return EXIT_INTERNAL


def _interrupted(signum, frame):
    raise KeyboardInterrupt


def _entry() -> None:  # console script
    import signal

    # a terminated run cleans up like an interrupted one: no staged or temporary file is left
    signal.signal(signal.SIGTERM, _interrupted)
    sys.exit(main())
