"""The studio's jobs: one scan each, its method run in the background, its edits and its files.

A :class:`Studio` confines every path to its root, bounds how many jobs
run at once, and keeps each job's stage cache
(:class:`~stoneline.method.run.DrawCache`), so that a change of settings
reruns only the stages after it.  A job's run is :func:`stoneline.app.draw`
and its files are written by :meth:`stoneline.app.Drawing.write`, as
``stoneline draw`` does, from the same lines with the same edits:
``draw INPUT --edits edits.json`` gives the same bytes.
"""

from __future__ import annotations

import json
import shutil
import tempfile
import threading
import time
import uuid
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stoneline import app
from stoneline.edits import Edits
from stoneline.errors import InvalidInputError, InvalidParameterError, StonelineError
from stoneline.io.edits import edits_from_json
from stoneline.labels import KIND_NAMES

__all__ = ["DEMO", "STUDIO_PARTS", "Job", "Refused", "Studio"]

#: The parts of :class:`~stoneline.app.Settings` the studio's settings set (it does not tile).
STUDIO_PARTS = ("detect", "lines", "drawing")

#: The path that names the bundled demo scan (its unit, metres, is set for it).
DEMO = "@demo"
#: Files a job serves (``GET /api/jobs/{id}/files/{name}``).
SERVED = ("drawing.svg", "drawing.pdf", "drawing.dxf", "drawing.png", "lines.ply", "lines.obj", "lines_3d.dxf",
          "edits.json", "features.ply", "sections.ply", "report.json")
#: Input formats offered in the file list (the readers' extensions).
INPUT_SUFFIXES = (".ply", ".las", ".laz", ".e57", ".pcd", ".xyz", ".txt", ".csv", ".pts", ".npy", ".obj", ".off",
                  ".stl")


class Refused(Exception):
    """A request the studio refuses: an HTTP status and a one-line reason."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status


class Cancelled(Exception):
    """Raised inside a run when its job was cancelled."""


@dataclass
class Job:
    """One scan: its settings, its run's state, its result, its edits."""

    id: str
    path: Path
    name: str
    base: app.Settings  # the settings the options start from (the demo's unit)
    options: dict = field(default_factory=dict)
    state: str = "running"  # running, done, error
    stage: str = "queued"
    progress: float = 0.0
    error: str | None = None
    edits: Edits = field(default_factory=Edits)
    version: int = 0  # counts runs and edits: what the files were written for
    ran: list = field(default_factory=list)
    seconds: float = 0.0
    # private
    cache: object = None
    cloud: object = None
    params: app.Settings | None = None
    drawing: app.Drawing | None = None  # the run's drawing, with the edits (its base: the result unedited)
    cancel: threading.Event = field(default_factory=threading.Event)
    running: threading.Lock = field(default_factory=threading.Lock)
    files_version: int = -1
    folder: Path | None = None

    def status(self) -> dict:
        return {"id": self.id, "name": self.name, "state": self.state, "stage": self.stage,
                "progress": round(float(self.progress), 4), "error": self.error, "version": self.version,
                "options": self.options, "ran": self.ran, "seconds": round(self.seconds, 3),
                "edits": self.edits.as_dict()}


class Studio:
    """The jobs of one studio server, confined to ``root``.

    Parameters
    ----------
    root : path
        The only folder the studio reads inputs from and exports into.
    max_running : int, default=2
        Runs at once; more wait their turn.
    max_jobs : int, default=8
        Jobs held at once (each keeps its cloud and caches).
    max_upload : int, default=512 MiB
        Largest upload, in bytes.
    """

    def __init__(self, root, *, max_running: int = 2, max_jobs: int = 8, max_upload: int = 512 << 20):
        self.root = Path(root).resolve()
        if not self.root.is_dir():
            raise InvalidParameterError(f"root {root}: not a directory", params=("root",))
        self.max_jobs, self.max_upload = int(max_jobs), int(max_upload)
        self.jobs: dict = {}
        self.pool = ThreadPoolExecutor(max_workers=max_running, thread_name_prefix="stoneline-job")
        self.scratch = Path(tempfile.mkdtemp(prefix="stoneline-studio-"))
        self.lock = threading.Lock()

    def close(self) -> None:
        for job in self.jobs.values():
            job.cancel.set()
        self.pool.shutdown(wait=True, cancel_futures=True)
        shutil.rmtree(self.scratch, ignore_errors=True)

    # ------------------------------------------------------------ paths

    def resolve(self, rel: str) -> Path:
        """``rel`` under the root; anything that leads out of it (``..``, absolute, a symlink) is refused (403)."""
        if not isinstance(rel, str) or not rel or "\0" in rel:
            raise Refused(400, "path must be a non-empty path relative to the root")
        if Path(rel).is_absolute() or rel.startswith(("/", "\\")) or (len(rel) > 1 and rel[1] == ":"):
            raise Refused(403, f"{rel}: absolute paths are not served; give a path under the root")
        p = (self.root / rel).resolve()
        if p != self.root and not p.is_relative_to(self.root):
            raise Refused(403, f"{rel}: outside the root")
        return p

    def listing(self, rel: str = "") -> dict:
        """The folders and scans in a folder under the root."""
        folder = self.resolve(rel) if rel else self.root
        if not folder.is_dir():
            raise Refused(404, f"{rel}: no such folder")
        dirs, files = [], []
        for p in sorted(folder.iterdir(), key=lambda q: q.name.lower()):
            if p.name.startswith("."):
                continue
            try:
                inside = p.resolve().is_relative_to(self.root)
            except OSError:
                continue
            if not inside:
                continue
            rel_p = p.resolve().relative_to(self.root).as_posix()
            if p.is_dir():
                dirs.append(rel_p)
            elif p.suffix.lower() in INPUT_SUFFIXES:
                files.append({"path": rel_p, "size": p.stat().st_size})
        return {"folder": folder.relative_to(self.root).as_posix() if folder != self.root else "",
                "folders": dirs, "files": files}

    def save_upload(self, name: str, chunks) -> Path:
        """Write an upload (its chunks, which the server has held to ``max_upload`` bytes) under the scratch
        folder; return its path."""
        safe = Path(str(name)).name.replace("\0", "")
        if not safe or safe.startswith(".") or Path(safe).suffix.lower() not in INPUT_SUFFIXES:
            raise Refused(400, f"upload {name!r}: give a scan file ({', '.join(INPUT_SUFFIXES)})")
        folder = self.scratch / "uploads" / uuid.uuid4().hex[:12]
        folder.mkdir(parents=True)
        path = folder / safe
        with open(path, "wb") as fh:
            fh.writelines(chunks)
        return path

    # ------------------------------------------------------------ jobs

    def job(self, job_id: str) -> Job:
        job = self.jobs.get(job_id)
        if job is None:
            raise Refused(404, f"no job {job_id!r}")
        return job

    def open(self, path, options: dict | None = None, *, uploaded: Path | None = None) -> Job:
        """A new job on ``path`` (under the root, or :data:`DEMO`) or an ``uploaded`` file; its run starts."""
        from stoneline.method.run import DrawCache

        base = app.Settings()
        if uploaded is not None:
            p, name = uploaded, uploaded.name
        elif path == DEMO:
            p, name = app.demo_path(), app.DEMO_SCAN
            base = app.settings_from({"units": app.DEMO_UNITS}, base)
        else:
            p = self.resolve(path)
            if not p.is_file():
                raise Refused(404, f"{path}: no such file under the root")
            name = p.relative_to(self.root).as_posix()
        with self.lock:
            if len(self.jobs) >= self.max_jobs:
                raise Refused(429, f"{self.max_jobs} jobs are open; close one first")
            job = Job(id=uuid.uuid4().hex[:12], path=p, name=name, base=base, cache=DrawCache())
            job.params = self._params(job, options or {})
            job.options = dict(options or {})
            self.jobs[job.id] = job
        self._start(job)
        return job

    def close_job(self, job: Job) -> None:
        job.cancel.set()
        with self.lock:
            self.jobs.pop(job.id, None)
        if job.folder is not None:
            shutil.rmtree(job.folder, ignore_errors=True)

    def rerun(self, job: Job, options: dict) -> Job:
        """Run ``job`` again with its options updated by ``options`` (the last run, if any, is cancelled)."""
        merged = {**job.options, **(options or {})}
        params = self._params(job, merged)
        job.cancel.set()  # the last run's: it stops at its next stage
        job.cancel = threading.Event()
        job.options, job.params = merged, params
        job.state, job.stage, job.progress, job.error = "running", "queued", 0.0, None
        self._start(job)
        return job

    def cancel(self, job: Job) -> Job:
        job.cancel.set()
        return job

    @staticmethod
    def _params(job: Job, options: dict) -> app.Settings:
        try:
            return app.settings_from(options, job.base, parts=STUDIO_PARTS)
        except InvalidParameterError as exc:
            raise Refused(400, str(exc)) from None

    def _start(self, job: Job) -> None:
        self.pool.submit(self._run, job, job.params, job.cancel)

    def _run(self, job: Job, params: app.Settings, cancel: threading.Event) -> None:
        from stoneline.method.stages import STAGES

        with job.running:  # one run of a job at a time: a later one waits for the last to stop
            if params is not job.params:  # superseded while it waited
                return
            if cancel.is_set():  # cancelled while it waited
                job.state, job.stage, job.error = "error", "cancelled", "cancelled"
                return
            names = [s.name for s in STAGES] + ["drawing"]

            def on_stage(name):
                if cancel.is_set():
                    raise Cancelled
                job.stage = name
                job.progress = names.index(name) / len(names) if name in names else job.progress

            t = time.perf_counter()
            try:
                with app.naming(job.path):
                    if job.cloud is None:
                        job.stage = "read"
                        job.cloud = app.load(job.path, None)
                drawing = app.draw(job.cloud, settings=params, name=job.path, edits=job.edits, on_stage=on_stage,
                                   cache=job.cache)
                job.drawing = drawing
                job.version += 1
            except Cancelled:
                if params is job.params:  # cancelled, not superseded
                    job.state, job.stage, job.error = "error", "cancelled", "cancelled"
                return
            except StonelineError as exc:
                job.state, job.error = "error", f"{job.name}: {exc}"
                return
            except MemoryError:
                job.state, job.error = "error", f"{job.name}: not enough memory for this scan"
                return
            except Exception as exc:  # noqa: BLE001 - a bug: said, not swallowed silently
                job.state, job.error = "error", f"internal error on {job.name}: {type(exc).__name__}: {exc}"
                return
            job.ran, job.seconds = list(job.cache.ran), time.perf_counter() - t
            job.stage, job.progress, job.state = "done", 1.0, "done"

    def _redraw(self, job: Job) -> None:
        """The job's drawing with its edits now (the same function as ``draw --edits``)."""
        job.drawing = job.drawing.edit(job.edits)
        job.version += 1

    def _ready(self, job: Job) -> None:
        if job.state != "done" or job.drawing is None:
            raise Refused(409, f"job {job.id} is {job.state}" + (f": {job.error}" if job.error else ""))

    # ------------------------------------------------------------ what a job shows

    def lines(self, job: Job) -> list:
        """Every line of the run (removed ones too, flagged), in file coordinates, with its id and kind now."""
        self._ready(job)
        base = job.drawing.base
        off = np.asarray(base.offset, dtype=np.float64)
        out = []
        for i, pl in zip(job.drawing.base_ids, base.lines.polylines):
            pts = pl.points + off
            if pl.closed:
                pts = np.vstack([pts, pts[:1]])
            out.append({"id": i, "kind": KIND_NAMES[job.edits.kind.get(i, pl.kind)], "closed": bool(pl.closed),
                        "removed": i in job.edits.remove, "points": np.round(pts, 6).tolist()})
        return out

    def points(self, job: Job, max_points: int = 200_000) -> tuple[bytes, dict]:
        """A random sample of the drawn points (float32 x y z, relative to ``center``) for the 3D view."""
        self._ready(job)
        xyz = job.drawing.base.points.xyz
        if len(xyz) > max_points:
            xyz = xyz[np.sort(np.random.default_rng(0).choice(len(xyz), max_points, replace=False))]
        off = np.asarray(job.drawing.base.offset, dtype=np.float64)
        lo, hi = xyz.min(axis=0), xyz.max(axis=0)
        centre = (lo + hi) / 2
        data = np.ascontiguousarray(xyz - centre, dtype="<f4").tobytes()
        return data, {"count": int(len(xyz)), "center": (centre + off).tolist(),
                      "radius": float(np.linalg.norm(hi - lo) / 2)}

    def edit(self, job: Job, payload) -> dict:
        """Apply ``{"remove": [...], "restore": [...], "kind": {...}}`` to the job's edits and redraw."""
        self._ready(job)
        try:
            change = edits_from_json({k: v for k, v in (payload or {}).items() if k != "stoneline_edits"}, "edits")
            restore = (payload or {}).get("restore", [])
        except InvalidInputError as exc:
            raise Refused(400, str(exc)) from None
        known = set(job.drawing.base_ids)
        named = change.remove | set(change.kind) | set(restore)
        unknown = sorted(named - known)
        if unknown:
            raise Refused(400, f"edits: no line {unknown[0]} in this job" +
                          (f" (and {len(unknown) - 1} more)" if len(unknown) > 1 else ""))
        job.edits.update(remove=change.remove, restore=restore, kind=change.kind)
        self._redraw(job)
        return job.edits.as_dict()

    def sheet_svg(self, job: Job) -> bytes:
        """The edited sheet as SVG (its strokes name their lines)."""
        self._ready(job)
        return job.drawing.svg().encode("utf-8")

    def viewer_html(self, job: Job) -> bytes:
        """viewer.html of the run (points and every line, unedited: the page hides and re-colours them)."""
        self._ready(job)
        return job.drawing.viewer(edited=False, title=job.name).encode("utf-8")

    def _folder(self, job: Job) -> Path:
        if job.folder is None:
            job.folder = self.scratch / "jobs" / job.id
            job.folder.mkdir(parents=True, exist_ok=True)
        return job.folder

    def file(self, job: Job, name: str) -> Path:
        """One of the job's files (:data:`SERVED`), written for its current result and edits."""
        if name not in SERVED:
            raise Refused(404, f"{name}: not a file a job serves ({', '.join(SERVED)})")
        self._ready(job)
        out = self._folder(job) / "out"
        if job.files_version != job.version or not (out / name).exists():
            self._write(job, out)
            job.files_version = job.version
        return out / name

    def export(self, job: Job, folder: str) -> tuple[list[str], dict | None]:
        """Write the job's files into ``folder`` under the root, as ``draw --edits`` would; return their names,
        and the row of the catalogue the folder is a find of, updated (None when it is none)."""
        from stoneline.app.catalogue import update_find

        self._ready(job)
        target = self.resolve(folder)
        names = job.drawing.files()
        try:
            app.check_outdir(target, [job.path], names)
        except StonelineError as exc:
            raise Refused(409, str(exc)) from None
        self._write(job, target)
        return list(names), update_find(target)

    def catalogues(self) -> list[dict]:
        """Every catalogue under the root (a folder with catalogue.json): its finds, their status and folder,
        and the scan each was drawn from where it lies under the root (to open it for review)."""
        out = []
        for j in sorted(self.root.rglob("catalogue.json")):
            if any(part.startswith(".") for part in j.relative_to(self.root).parts):
                continue
            try:
                data = json.loads(j.read_text())
            except (OSError, ValueError):
                continue
            source = Path(data.get("source", ""))
            cat = j.parent.relative_to(self.root).as_posix()
            finds = []
            for row in data.get("rows", []):
                scan = (source / row["file"]).resolve()
                finds.append({"file": row["file"], "status": row["status"], "error": row.get("error") or "",
                              "scale": row.get("scale"), "units": row.get("units"), "edited": bool(row.get("edited")),
                              "folder": (Path(cat) / Path(row["file"]).with_suffix("")).as_posix(),
                              "scan": scan.relative_to(self.root).as_posix()
                              if scan.is_file() and scan.is_relative_to(self.root) else None})
            out.append({"folder": cat, "finds": finds})
        return out

    def _write(self, job: Job, outdir: Path) -> dict:
        return job.drawing.write(outdir)
