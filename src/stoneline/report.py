"""What a run records about itself: report.json, the versions, and the provenance in every output file.

:func:`draw_report` builds the report ``stoneline draw`` writes beside its
files (input, resolved parameters, versions, seconds, counts);
:func:`provenance` is the metadata the drawing files carry; :func:`line_comments`
the header of the 3D line files; :func:`ascii_text` makes a name fit a PLY
header or a DXF comment.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict
from datetime import datetime, timezone
from pathlib import Path

from stoneline import __version__
from stoneline.labels import LINE_KINDS, codes_text

__all__ = ["ascii_text", "draw_report", "jsonable", "line_comments", "provenance", "versions"]

#: Packages whose versions every report records.
PACKAGES = ("numpy", "scipy", "numba", "plyfile", "ezdxf", "matplotlib")


def versions() -> dict:
    """stoneline, Python and :data:`PACKAGES` versions (None for one not installed)."""
    from importlib.metadata import PackageNotFoundError, version

    out = {"stoneline": __version__, "python": sys.version.split()[0]}
    for pkg in PACKAGES:
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    return out


def jsonable(params) -> dict:
    """A parameter dataclass as JSON-ready data (what is not JSON becomes its ``str``)."""
    return json.loads(json.dumps(asdict(params), default=str))


def ascii_text(text: str) -> str:
    """``text`` for a PLY header or DXF comment, which hold ASCII only (non-ASCII escaped as \\uXXXX)."""
    return str(text).encode("ascii", "backslashreplace").decode("ascii")


def line_comments(input_path: Path) -> list:
    """Header comments of the 3D line files (PLY, OBJ, DXF) of a ``draw`` run."""
    return [f"stoneline {__version__} draw", f"input {ascii_text(Path(input_path).name)}",
            "kind " + codes_text(LINE_KINDS)]


def provenance(input_path: Path, result, gparams) -> dict:
    """The metadata written into every drawing file: input, version, the parameters of each part."""
    return {"input": Path(input_path).name, "stoneline": __version__,
            "detect": asdict(result.detection.info.params), "lines": asdict(result.lines.info.params),
            "drawing": jsonable(gparams)}


def draw_report(input_path: Path, result, seconds: dict, files, drawing: dict | None = None) -> dict:
    """The provenance of a ``draw`` run (a :class:`~stoneline.method.results.Result`): input, parameters,
    versions, seconds, counts, ``files``, then ``drawing`` (the sheet's info) when given, ``vessel`` (a
    pottery drawing's axis and measurements) and ``unroll`` (a rollout's surface) from that info, and the
    tiles of a tiled run."""
    det, lines = result.detection, result.lines
    di, li = det.info, lines.info
    return {
        "input": str(input_path),
        "points": int(result.count),
        "offset": [float(v) for v in result.offset],
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "versions": versions(),
        "parameters": {
            "detect": asdict(di.params),
            "lines": asdict(li.params),
            "resolved": {
                "radius": det.radius, "threshold": det.threshold,
                "mean_spacing": di.mean_spacing, "mean_neighbors": di.mean_neighbors,
                "noise": di.noise, "radius_scale": di.radius_scale, "ground": di.ground,
                "refine_radius": li.refine_radius, "voxel": li.voxel,
                "growth_radius": li.growth_radius, "orientation": di.orientation,
            },
            "decisions": dict(di.decisions),
        },
        "seconds": {k: round(float(v), 4) for k, v in seconds.items()},
        "counts": {
            "points": det.label_counts(),
            "sparse_points": li.sparse_points,
            "lines": lines.counts(),
            "junctions": li.junctions,
            "line_length": lines.lengths(),
            "dropped_nonfinite": di.dropped_nonfinite,
            "merged_duplicates": di.merged_duplicates,
            "removed": dict(di.removed),
            "refine_truncated": li.refine_truncated,
        },
        "files": list(files),
        **({"drawing": {k: v for k, v in drawing.items() if k not in ("vessel", "unroll")}}
           if drawing is not None else {}),
        **{k: drawing[k] for k in ("vessel", "unroll") if drawing and k in drawing},
        **({"tiles": di.tiles.as_dict()} if di.tiles is not None else {}),
    }
