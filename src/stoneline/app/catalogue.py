"""``stoneline catalogue``: a folder of finds drawn one by one into a catalogue (issue 25).

Every readable scan under a folder (recursively) is one find.  Each is drawn
by :func:`stoneline.app.draw` and written by :meth:`~stoneline.app.Drawing.write`
into ``OUT/<its path without suffix>/``, the files ``draw`` writes, together or
not at all.  A find that fails leaves its row's error and nothing else: one
bad file never stops the others.

A finished find's folder holds ``STAMP``: the input's SHA-256, the key of
the options it was drawn with, and its row.  A rerun skips every find whose
stamp matches (its row says ``skipped``) and redoes the rest, so a run
stopped midway is completed by the next; the stamp is written after the
files, so a find is never taken as finished when it is not.

The rows go into ``catalogue.csv`` and ``catalogue.json``; ``catalogue.pdf``
holds a contents page, then every drawn find's plate (its ``drawing.pdf``)
in file order or by ``sort``.  Without a common ``scale`` the plates share
the fewest standard scales (:func:`shared_scales`): each find is first drawn
at the scale it fits at alone, then those the sharing moves one step
smaller are drawn again at theirs; every plate states its scale.  Finds run in this process, or each as one
task on dask.distributed (``workers`` starts a LocalCluster of that many
processes; ``scheduler`` joins a running cluster): the engine the tiles use.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from stoneline.errors import InvalidParameterError, StonelineError

__all__ = ["COLUMNS", "STAMP", "catalogue", "draw_find", "find_scans", "read_metadata", "shared_scales", "update_find"]

#: The columns of catalogue.csv, in order.
COLUMNS = ("file", "status", "error", "object_id", "points", "units", "width", "height", "depth", "scale",
           "lines", "line_length", "rim_diameter", "base_diameter", "max_diameter", "rim_fraction", "sha256",
           "seconds")
#: A finished find's stamp, in its folder.
STAMP = ".stoneline-find.json"
#: The title-block fields a metadata CSV may fill (draw's options of the same names).
TITLE_COLUMNS = ("title", "object_id", "site", "author", "date")


def find_scans(root: Path, skip=()) -> list[Path]:
    """Every file under ``root`` (recursively) that a reader reads, by its suffix, sorted; hidden files and the
    paths of ``skip`` (the catalogue's own folder, the metadata CSV) and what lies under them left out."""
    from stoneline.io._registry import READERS

    root = Path(root)
    skip = [Path(x).resolve() for x in ([skip] if isinstance(skip, (str, Path)) else skip) if x is not None]
    out = []
    for p in sorted(root.rglob("*")):
        if p.is_file() and p.suffix.lower() in READERS and not p.name.startswith("."):
            here = p.resolve()
            if any(here == x or x in here.parents for x in skip):
                continue
            out.append(p)
    return out


def sha256(path: Path) -> str:
    """The SHA-256 of a file's bytes (read 1 MB at a time)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def options_key(settings) -> str:
    """The key of the options a find is drawn with (its settings and stoneline's version)."""
    from stoneline import __version__
    from stoneline.report import jsonable

    parts = {name: jsonable(getattr(settings, name)) for name in ("detect", "lines", "drawing", "tiles")}
    text = json.dumps({"stoneline": __version__, **parts}, sort_keys=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def read_metadata(path: Path) -> list[dict]:
    """The rows of a metadata CSV: a ``file`` or an ``object_id`` column joins each to a scan.

    Raises
    ------
    InvalidInputError
        Unreadable, or with neither column (the message names the file).
    """
    from stoneline.io._registry import fail

    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise fail(path, f"cannot be read as CSV ({exc})") from None
    if not rows or not ({"file", "object_id"} & set(rows[0])):
        raise fail(path, "has no file or object_id column to join its rows to the scans")
    return rows


def _join(scans: list[Path], root: Path, rows: list[dict]) -> tuple[dict, list[str]]:
    """Each scan's metadata row, and warnings for the rows and scans left unmatched."""
    by_file, by_id, used = {}, {}, set()
    for k, row in enumerate(rows):
        if row.get("file"):
            by_file[Path(row["file"]).as_posix()] = k
        if row.get("object_id"):
            by_id[row["object_id"]] = k
    joined, warnings = {}, []
    for p in scans:
        rel = p.relative_to(root)
        k = by_file.get(rel.as_posix(), by_file.get(p.name, by_id.get(p.stem)))
        if k is None:
            warnings.append(f"{rel.as_posix()}: no row in the metadata")
        else:
            joined[p] = rows[k]
            used.add(k)
    warnings += [f"metadata row {k + 2} ({row.get('file') or row.get('object_id')}): matches no scan"
                 for k, row in enumerate(rows) if k not in used]
    return joined, warnings


def _settings_for(settings, meta: dict | None):
    """The settings of one find: its metadata row's title-block fields over the common ones."""
    if not meta:
        return settings
    fields = {k: meta[k].strip() for k in TITLE_COLUMNS if meta.get(k) and meta[k].strip()}
    return replace(settings, drawing=replace(settings.drawing, **fields)) if fields else settings


def _stamp(folder: Path) -> dict | None:
    try:
        return json.loads((folder / STAMP).read_text())
    except (OSError, ValueError):
        return None


def draw_find(path: str, folder: str, settings, key: str, digest: str, rel: str, best: float | None = None) -> dict:
    """Draw one find into ``folder`` and stamp it; its row (``status`` ok, or error with the one-line message).

    A task of its own (module level, picklable arguments, a row of plain values back).  ``best``: the
    scale the find fits at by itself, when it is drawn at a shared one (``settings``'s); the row's
    ``best_scale`` says it (the drawn scale when not given).
    """
    from stoneline.app.drawing import draw
    from stoneline.io._registry import one_line

    t = time.perf_counter()
    row = {c: None for c in COLUMNS}
    row.update(file=rel, sha256=digest)
    try:
        drawing = draw(path, settings=settings)
        Path(folder).parent.mkdir(parents=True, exist_ok=True)
        report = drawing.write(folder)
    except (StonelineError, OSError, ValueError, MemoryError) as exc:
        message = one_line(str(exc))
        row.update(status="error", error=message if Path(path).name in message else f"{rel}: {message}",
                   seconds=round(time.perf_counter() - t, 3))
        return row
    row.update(_measures(drawing, report), status="ok", error="", seconds=round(time.perf_counter() - t, 3))
    drawn = float(drawing.sheet.scale)
    row["best_scale"] = drawn if best is None else float(best)
    data = json.dumps({"sha256": digest, "options": key, "scale": drawn, "row": row}, indent=2) + "\n"
    from stoneline.io.writers import write_output

    write_output(Path(folder) / STAMP, data)
    return row


def _line_totals(report: dict) -> dict:
    """The row's ``lines`` and ``line_length``: a draw report's counts over every kind."""
    counts = report["counts"]
    return {"lines": int(sum(counts["lines"].values())),
            "line_length": round(float(sum(counts["line_length"].values())), 6)}


def _measures(drawing, report) -> dict:
    """The row's measurements of a drawn find (lengths in mm)."""
    from stoneline.drawing.layout import UNITS_MM
    from stoneline.drawing.sheet import scale_text

    info = drawing.drawn.info
    units = info["units"]
    to_mm = UNITS_MM[units]
    pts = drawing.result.points.xyz
    dims = [float(np.ptp(pts @ np.asarray(info[k]))) * to_mm if len(pts) else 0.0 for k in ("right", "up", "toward")]
    out = {"object_id": drawing.settings.drawing.object_id or "", "points": report["points"], "units": units,
           "width": round(dims[0], 3), "height": round(dims[1], 3), "depth": round(dims[2], 3),
           "scale": scale_text(drawing.sheet.scale), **_line_totals(report)}
    vessel = report.get("vessel")
    if vessel:
        out.update({k: vessel.get(k) for k in ("rim_diameter", "base_diameter", "max_diameter", "rim_fraction")})
    return out


def catalogue(root, out, settings, *, metadata: list[dict] | None = None, workers: int | None = None,
              scheduler: str | None = None, sort: str | None = None, on_find=None, skip=()) -> tuple[list, list]:
    """Draw every scan under ``root`` into ``out`` (see the module docstring); ``(rows, warnings)``.

    ``on_find(row)`` is called as each find is done (ok, error or skipped); ``skip``: a sequence of paths
    under ``root`` that are no finds (the metadata CSV: .csv is also a scan format).

    Raises
    ------
    InvalidParameterError
        ``root`` is no folder, or holds no scan; ``sort`` names no column.
    """
    root, out = Path(root), Path(out)
    if not root.is_dir():
        raise InvalidParameterError(f"catalogue: {str(root)!r} is not a folder", params=("folder",))
    if sort is not None and sort not in COLUMNS and not (metadata and sort in metadata[0]):
        raise InvalidParameterError(f"sort must be one of the catalogue's columns ({', '.join(COLUMNS)}), "
                                    f"got {sort!r}", params=("sort",))
    scans = find_scans(root, skip=[out, *skip])
    if not scans:
        raise InvalidParameterError(f"catalogue: no scan under {str(root)!r}", params=("folder",))
    joined, warnings = _join(scans, root, metadata) if metadata else ({}, [])
    rows, tasks, taken, drawn, redo = {}, [], {}, {}, {}
    for p in scans:
        rel = p.relative_to(root).as_posix()
        folder = out / p.relative_to(root).with_suffix("")
        if folder in taken:  # a.ply and a.las: one folder for two finds
            rows[rel] = {**{c: None for c in COLUMNS}, "file": rel, "status": "error",
                         "error": f"{rel}: its folder {folder.relative_to(out).as_posix()}/ is {taken[folder]}'s too; "
                                  "rename one of them"}
            if on_find:
                on_find(rows[rel])
            continue
        taken[folder] = rel
        s = _settings_for(settings, joined.get(p))
        key, digest = options_key(s), sha256(p)
        redo[rel] = (str(p), str(folder), s, key, digest, rel)
        stamp = _stamp(folder)
        if stamp and stamp.get("sha256") == digest and stamp.get("options") == key:
            rows[rel] = {**stamp["row"], "status": "skipped"}
            drawn[rel] = stamp.get("scale")
            if on_find:
                on_find(rows[rel])
        else:
            tasks.append(redo[rel])
    for row in _run(tasks, workers, scheduler):
        rows[row["file"]] = row
        drawn[row["file"]] = row.get("best_scale")
        if on_find:
            on_find(row)
    if settings.drawing.scale is None:  # the plates share the fewest standard scales (shared_scales)
        done = [r for r in rows if rows[r]["status"] != "error" and rows[r].get("best_scale") is not None]
        for rel, n in zip(done, shared_scales([rows[r]["best_scale"] for r in done])):
            if drawn.get(rel) != n:
                path, folder, s, key, digest, _ = redo[rel]
                tasks2 = (path, folder, replace(s, drawing=replace(s.drawing, scale=n)), key, digest, rel,
                          rows[rel]["best_scale"])
                rows[rel] = draw_find(*tasks2)  # here: a few finds, after the others
    ordered = [rows[p.relative_to(root).as_posix()] for p in scans]
    for p, row in zip(scans, ordered):
        extra = {k: v for k, v in (joined.get(p) or {}).items() if k not in COLUMNS and v not in (None, "")}
        if extra:
            row["metadata"] = extra
    if sort is not None:
        ordered.sort(key=lambda r: _sort_key(r.get(sort, (r.get("metadata") or {}).get(sort))))
    _write_catalogue(out, ordered, root)
    return ordered, warnings


def shared_scales(best: list) -> list:
    """Each find's plate scale: the fewest standard scales at which every find is drawn at the scale it fits
    at alone (``best``, a denominator) or one step smaller.

    From the coarsest: that find's scale is kept and also serves the finds one step finer; then again with
    what is left.  A scale outside the standard series stays as it is.
    """
    from stoneline.drawing.layout import STANDARD_SCALES

    steps = [STANDARD_SCALES.index(n) if n in STANDARD_SCALES else None for n in best]
    chosen = {}
    for i in sorted({i for i in steps if i is not None}, reverse=True):
        if i not in chosen:
            chosen[i] = i
            chosen.setdefault(i - 1, i)
    return [float(STANDARD_SCALES[chosen[i]]) if i is not None else n for i, n in zip(steps, best)]


def update_find(folder) -> dict | None:
    """After a find's files were written again (an illustrator's corrections, from the studio): its row in the
    catalogue it belongs to, updated from its report.json (``lines``, ``line_length``; ``edited`` true), and
    the catalogue's files and the find's stamp rewritten.  None where ``folder`` is no find of a catalogue."""
    folder = Path(folder).resolve()
    cat = next((c for c in folder.parents if (c / "catalogue.json").is_file()), None)
    if cat is None:
        return None
    try:
        data = json.loads((cat / "catalogue.json").read_text())
        report = json.loads((folder / "report.json").read_text())
    except (OSError, ValueError):
        return None
    rel = folder.relative_to(cat).as_posix()
    row = next((r for r in data.get("rows", []) if Path(r["file"]).with_suffix("").as_posix() == rel), None)
    if row is None:
        return None
    row.update(_line_totals(report), edited=True)
    stamp = _stamp(folder)
    if stamp is not None:
        from stoneline.io.writers import write_output

        stamp["row"] = {**stamp["row"], **{k: row[k] for k in ("lines", "line_length", "edited")}}
        write_output(folder / STAMP, json.dumps(stamp, indent=2) + "\n")
    _write_catalogue(cat, data["rows"], data.get("source", cat))
    return row


def _sort_key(v):
    return (v is None or v == "", str(v) if not isinstance(v, (int, float)) else "", v if isinstance(v, (int, float))
            else 0)


def _run(tasks: list, workers: int | None, scheduler: str | None):
    """The rows of ``tasks`` (draw_find's arguments) as they finish: here, or as dask tasks."""
    if not tasks:
        return
    if scheduler is None and (workers is None or workers <= 1):
        for t in tasks:
            yield draw_find(*t)
        return
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster if cluster is not None else scheduler)
    try:
        futures = [client.submit(draw_find, *t, key=f"find-{t[4]}-{t[3]}-{k}", pure=False)
                   for k, t in enumerate(tasks)]
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _write_catalogue(out: Path, rows: list, source) -> None:
    """catalogue.csv, catalogue.json (with ``source``, the scans' folder) and catalogue.pdf (each written whole,
    atomically)."""
    from stoneline.io.writers import write_output

    out.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=COLUMNS, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for row in rows:
        w.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in COLUMNS})
    write_output(out / "catalogue.csv", buf.getvalue())
    write_output(out / "catalogue.json", json.dumps({"source": str(Path(source).resolve()), "columns": list(COLUMNS),
                                                      "rows": rows}, indent=2) + "\n")
    write_output(out / "catalogue.pdf", _plates(out, rows))


def _plates(out: Path, rows: list) -> bytes:
    """A contents page, then each drawn find's drawing.pdf, as one PDF's bytes."""
    from pypdf import PdfReader, PdfWriter

    drawn = [r for r in rows if r["status"] in ("ok", "skipped")]
    writer = PdfWriter()
    writer.append(PdfReader(io.BytesIO(_contents(rows))))
    for r in drawn:
        writer.append(str(out / Path(r["file"]).with_suffix("") / "drawing.pdf"))
    writer.add_metadata({"/Title": "stoneline catalogue", "/Creator": "stoneline"})
    buf = io.BytesIO()
    writer.write(buf)
    return buf.getvalue()


#: Lines of the contents on one page.
CONTENTS_LINES = 90


def _contents(rows: list) -> bytes:
    """The contents pages (A4): each find, its plate (the page it is on) and scale, or its error."""
    import matplotlib.style
    from matplotlib.backends.backend_pdf import PdfPages
    from matplotlib.figure import Figure

    pages = max(1, -(-len(rows) // CONTENTS_LINES))
    lines, plate = [], pages
    for r in rows:
        if r["status"] in ("ok", "skipped"):
            plate += 1
            lines.append(f"{plate:5d}   {r['file']}   {r.get('object_id') or ''}   {r.get('scale') or ''}")
        else:
            lines.append(f"    -   {r['file']}   error: {r.get('error', '')}")
    buf = io.BytesIO()
    with matplotlib.style.context("default"), PdfPages(buf, metadata={"CreationDate": None}) as pdf:
        for page in range(pages):
            fig = Figure(figsize=(210 / 25.4, 297 / 25.4))
            if page == 0:
                fig.text(0.08, 0.95, "Contents", fontsize=16, family="sans-serif")
                fig.text(0.08, 0.92, f"{len(rows)} finds, {sum(r['status'] != 'error' for r in rows)} plates, "
                         f"{sum(r['status'] == 'error' for r in rows)} errors", fontsize=9, family="sans-serif")
            chunk = lines[page * CONTENTS_LINES:(page + 1) * CONTENTS_LINES]
            for k, text in enumerate(chunk):
                fig.text(0.08, 0.89 - 0.0095 * k, text[:140], fontsize=6.5, family="monospace")
            pdf.savefig(fig)
    return buf.getvalue()
