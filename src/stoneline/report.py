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

import numpy as np

from stoneline import __version__
from stoneline.labels import LABEL_NAMES, LINE_KINDS, codes_text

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
            "detect": result.detection.info.get("params") or {}, "lines": result.lines.info["params"],
            "drawing": jsonable(gparams)}


def draw_report(input_path: Path, count: int, offset, det, lines, seconds: dict, files) -> dict:
    """The provenance of a ``draw`` run: input, parameters, versions, seconds, counts, ``files``."""
    counts = np.bincount(det.labels, minlength=4)
    return {
        "input": str(input_path),
        "points": int(count),
        "offset": [float(v) for v in offset],
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "versions": versions(),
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
                            for k in LINE_KINDS},
            "dropped_nonfinite": det.info.get("dropped_nonfinite", 0),
            "merged_duplicates": det.info.get("merged_duplicates", 0),
            "refine_truncated": lines.info.get("refine_truncated", 0),
        },
        "files": list(files),
    }
