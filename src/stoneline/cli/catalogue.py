"""``stoneline catalogue``: every scan under a folder drawn into one catalogue (issue 25).

A thin caller of :func:`stoneline.app.catalogue.catalogue`: the options (draw's, plus the metadata, the
workers and the order), the progress bar, the warnings and the exit code (0: every find drawn; 3: any failed).
"""

from __future__ import annotations

import sys
from pathlib import Path

from stoneline.cli.main import EXIT_INPUT, EXIT_OK

__all__ = ["HELP", "add_arguments", "command"]

HELP = "a folder of scans to a catalogue: each find drawn, catalogue.csv, .json and .pdf"


def add_arguments(w) -> None:
    from stoneline.cli.options import add_detect_options, add_drawing_options, add_line_options, add_options
    from stoneline.tiling.params import TileParams

    w.description = ("Draw every readable scan under FOLDER (recursively) into OUT/<its path without suffix>/ "
                     "(draw's files), and write OUT/catalogue.csv, catalogue.json and catalogue.pdf (a contents "
                     "page and one plate per find). A rerun redoes only what is missing or changed.")
    w.add_argument("folder", type=Path, help="the folder of scans")
    w.add_argument("-o", "--output", type=Path, required=True, metavar="OUT", help="the catalogue's folder")
    w.add_argument("-q", "--quiet", action="store_true")
    w.add_argument("--metadata", type=Path, metavar="CSV",
                   help="a CSV whose file or object_id column joins its rows to the scans; its title, object_id, "
                        "site, author and date columns fill the title blocks")
    w.add_argument("--workers", type=int, metavar="N", help="draw N finds at once on a dask LocalCluster")
    w.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="draw the finds on this dask cluster")
    w.add_argument("--sort", metavar="COLUMN", help="the plates' order: by this column (default: file order)")
    add_detect_options(w)
    add_line_options(w)
    add_drawing_options(w)
    add_options(w.add_argument_group("large finds"), TileParams, fields=("tiles", "max_memory"))


def command(args) -> int:
    from stoneline.app import Settings
    from stoneline.app.catalogue import catalogue, find_scans, read_metadata
    from stoneline.cli.options import detect_params, drawing_params, given, line_params
    from stoneline.errors import InvalidParameterError
    from stoneline.tiling.params import TileParams

    if args.workers is not None and args.scheduler is not None:
        raise InvalidParameterError("workers cannot be combined with scheduler (it joins a running cluster)",
                                    params=("workers", "scheduler"))
    if args.workers is not None and args.workers < 1:
        raise InvalidParameterError(f"workers must be >= 1, got {args.workers}", params=("workers",))
    tiles = {k: v for k, v in given(args, TileParams).items() if k in ("tiles", "max_memory")}  # --workers: finds
    if tiles.get("tiles") is not None:
        tiles["scheduler"] = "inline"  # a find's tiles run inside its own task
    settings = Settings(detect=detect_params(args), lines=line_params(args), drawing=drawing_params(args),
                        tiles=TileParams(**tiles))
    metadata = read_metadata(args.metadata) if args.metadata is not None else None
    bar = None
    if not args.quiet:
        from tqdm import tqdm

        total = len(find_scans(args.folder, skip=[args.output, args.metadata])) if args.folder.is_dir() else None
        bar = tqdm(total=total, unit="find", file=sys.stderr, dynamic_ncols=True)
    counts = {"ok": 0, "error": 0, "skipped": 0}

    def on_find(row):
        counts[row["status"]] += 1
        if bar is not None:
            bar.update(1)
            bar.set_postfix(done=counts["ok"] + counts["skipped"], failed=counts["error"])

    try:
        rows, warnings = catalogue(args.folder, args.output, settings, metadata=metadata, workers=args.workers,
                                   scheduler=args.scheduler, sort=args.sort, on_find=on_find,
                                   skip=[args.metadata] if args.metadata is not None else [])
    finally:
        if bar is not None:
            bar.close()
    if not args.quiet:
        for w in warnings:
            print(f"stoneline: warning: {w}", file=sys.stderr)
        for row in rows:
            if row["status"] == "error":
                print(f"stoneline: error: {row['error']}", file=sys.stderr)
        print(f"{len(rows)} finds: {counts['ok']} drawn, {counts['skipped']} unchanged, {counts['error']} failed; "
              f"wrote catalogue.csv, catalogue.json, catalogue.pdf to {args.output}")
    return EXIT_INPUT if counts["error"] else EXIT_OK
