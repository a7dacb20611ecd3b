"""The per-tile work: reading a tile, and one pass of the declared stages on it as a pure task.

A task ``tile_pass(job, k, summaries)`` runs pass ``k`` of
:func:`stoneline.method.framework.passes` on tile ``job.tile`` with the cloud-wide
summaries merged so far, and returns the parts of the summaries that pass
feeds (and, after the last pass, the tile's per-point results).  The state a
pass leaves for the next (neighbourhoods, normals, scores ...) is written to
the worker's disk (``job.store``), so that every tile is read from the input
and searched for neighbours once, and no state waits in memory between
passes.  When the state is not there (another machine, a worker that died
with its disk, no store), the task recomputes the earlier passes from the
input and the summaries it is given: a task is a pure function of its
arguments, so a retry gives the same result.
"""

from __future__ import annotations

import os
import pickle
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from stoneline.errors import InvalidInputError, ResourceError, StonelineError
from stoneline.io.writers import mapped_array
from stoneline.method import neighbors
from stoneline.method.framework import Context, Piece, Summary, passes
from stoneline.method.params import DetectParams, LineParams
from stoneline.method.run import DETECT_OUTPUTS, live_keys, run_pass
from stoneline.method.stages import STAGES
from stoneline.tiling.plan import TilePlan, row_sample

#: Points read per chunk while scanning and reading tiles.
CHUNK = 1_000_000
#: The per-tile passes of the method, and what the last one hands back per point.
TILE_PASSES = tuple(p for p in passes(STAGES) if not p[0].cloud)
TILE_OUTPUTS = DETECT_OUTPUTS + ("core", "xyz", "colors")


@dataclass(frozen=True)
class Scan:
    """What one pass over the input tells: rows, finite rows, bounds, chunk boxes, the offset."""

    count: int
    finite: int
    lo: np.ndarray
    hi: np.ndarray
    chunks: tuple  # (start, stop, lo, hi) per chunk, global coordinates; lo > hi for an all-NaN chunk
    offset: np.ndarray
    copy: str | None = None  # a directory holding the decoded points (xyz.npy, colors.npy), on the driver's disk


@dataclass(frozen=True)
class TileJob:
    """Everything a tile task needs besides the summaries (small and picklable: the source pickles as its path).

    ``threads``: numba threads for the task (0 = the worker's default);
    ``store``: a directory for the tile's state between passes (None = keep none);
    ``draw_rate``: the share of owned points handed back for the drawing.
    """

    source: object
    scan: Scan
    plan: TilePlan
    tile: int
    detect: DetectParams
    lines: LineParams
    viewpoint: np.ndarray | None
    threads: int
    store: str | None
    draw_rate: float


def read_tile(source, sc: Scan, plan: TilePlan, t: int) -> dict:
    """The points of tile ``t`` and its halo, in file order (only the chunks whose box meets it are read).

    Returns the stages' starting state: ``xyz`` (local), ``ids`` (file rows),
    ``core`` (owned by the tile), ``colors`` (or None).
    """
    from stoneline.io.stream import read_rows

    tile = plan.tiles[t]
    glo, ghi = tile.lo - plan.halo + sc.offset, tile.hi + plan.halo + sc.offset
    rows_of = _decoded_rows(sc) or (lambda start, stop: read_rows(source, start, stop))
    parts, ids, cols = [], [], []
    for start, stop, a, b in sc.chunks:
        if np.any(a > ghi) or np.any(b < glo):
            continue
        xyz, rgb = rows_of(start, stop)
        xyz = xyz - sc.offset
        rows = np.flatnonzero(tile.in_box(xyz, plan.halo))
        parts.append(xyz[rows])
        ids.append(start + rows)
        if rgb is not None:
            cols.append(rgb[rows])
    if not parts:
        return {"xyz": np.zeros((0, 3)), "ids": np.zeros(0, np.int64), "core": np.zeros(0, bool), "colors": None}
    xyz = np.concatenate(parts)
    return {"xyz": xyz, "ids": np.concatenate(ids).astype(np.int64), "core": plan.owner_of(xyz) == t,
            "colors": np.concatenate(cols) if len(cols) == len(parts) and cols else None}


def _decoded_rows(sc: Scan):
    """Rows from the scan's copy of the decoded points, when this machine has it (else None: read the input)."""
    if sc.copy is None or not (Path(sc.copy) / "xyz.npy").exists():
        return None
    xyz = np.load(Path(sc.copy) / "xyz.npy", mmap_mode="r")
    colors = np.load(Path(sc.copy) / "colors.npy", mmap_mode="r") if (Path(sc.copy) / "colors.npy").exists() else None
    return lambda start, stop: (np.asarray(xyz[start:stop]), None if colors is None else np.asarray(colors[start:stop]))


class _Copy:
    """The decoded points written chunk by chunk as memory-mapped .npy files (a full disk: no copy)."""

    def __init__(self, where: str | None, count: int):
        self.where, self.count, self.xyz, self.colors = where, count, None, None
        if where is not None:
            try:
                self.xyz = mapped_array(Path(where) / "xyz.npy", (count, 3), np.float64)
            except OSError:
                self.where = None

    def put(self, start: int, xyz: np.ndarray, rgb) -> None:
        if self.where is None:
            return
        try:
            self.xyz[start:start + len(xyz)] = xyz
            if rgb is not None:
                if self.colors is None:
                    self.colors = mapped_array(Path(self.where) / "colors.npy", (self.count, rgb.shape[1]), rgb.dtype)
                self.colors[start:start + len(xyz)] = rgb
        except OSError:
            self.where = None

    def done(self) -> str | None:
        for a in (self.xyz, self.colors):
            if a is not None:
                a.flush()
        return self.where


def context(job: TileJob, summaries: dict) -> Context:
    """The stages' context on tile ``job.tile``: its core box, the fixed radius, the summaries so far."""
    tile = job.plan.tiles[job.tile]
    return Context(detect=job.detect, lines=job.lines, piece=Piece(job.tile, tile.lo, tile.hi, job.plan),
                   radius=summaries["radius"], scale=summaries.get("radius_scale"), viewpoint=job.viewpoint,
                   offset=np.asarray(job.scan.offset, dtype=np.float64),
                   summaries=dict(summaries))


def _state_file(job: TileJob, k: int) -> Path | None:
    return None if job.store is None else Path(job.store) / f"tile-{job.tile}-after-{k}.pkl"


def _save(job: TileJob, k: int, state: dict) -> None:
    """The state after pass ``k``, written atomically (a full or read-only disk: the next pass recomputes)."""
    path = _state_file(job, k)
    if path is None:
        return
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    if "nbh" in state:  # the later stages read the indices and counts only: not the distances (a third of it)
        state = {**state, "nbh": replace(state["nbh"], dist=None)}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "wb") as f:
            pickle.dump(state, f, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)


def _load(job: TileJob, k: int) -> dict | None:
    path = _state_file(job, k)
    if path is None or not path.exists():
        return None
    try:
        with open(path, "rb") as f:
            state = pickle.load(f)
    except (OSError, EOFError, pickle.UnpicklingError):
        return None
    path.unlink(missing_ok=True)  # each state is read by the one next pass
    return state


def _later(k: int) -> set:
    return live_keys([s for grp in TILE_PASSES[k + 1:] for s in grp], TILE_OUTPUTS)


def _state_before(job: TileJob, k: int, summaries: dict) -> dict:
    """The tile's state before pass ``k``: from the store, or recomputed from the input."""
    if k > 0:
        state = _load(job, k - 1)
        if state is not None:
            return state
    state = read_tile(job.source, job.scan, job.plan, job.tile)
    if not len(state["ids"]):  # an empty tile has no state to rebuild: each pass gives the empty parts
        return state
    for j in range(k):
        state, _ = run_pass(TILE_PASSES[j], state, context(job, summaries), keep=_later(j))
    return state


def _outputs(job: TileJob, state: dict) -> dict:
    """The owned points' results, and a ``draw_rate`` sample of them for the drawing's depth buffers."""
    core = state["core"]
    out = {"ids": state["ids"][core], "labels": state["labels"][core],
           "score": state["score"][core].astype(np.float32), "normals": state["normals"][core].astype(np.float32),
           "removed": state["removed"]}
    rows = np.flatnonzero(core)
    if job.draw_rate < 1.0:
        rows = rows[row_sample(state["ids"][rows], job.draw_rate)]
    colors = state.get("colors")
    out["draw"] = {"ids": state["ids"][rows], "xyz": state["xyz"][rows],
                   "local": state["local"][rows].astype(np.float32),
                   "labels": state["labels"][rows], "normals": state["normals"][rows].astype(np.float32),
                   "colors": None if colors is None else colors[rows]}
    return out


def _empty_outputs(job: TileJob) -> dict:
    z = np.zeros(0)
    return {"ids": z.astype(np.int64), "labels": z.astype(np.uint8), "score": z.astype(np.float32),
            "normals": np.zeros((0, 3), np.float32), "removed": z.astype(np.int64),
            "draw": {"ids": z.astype(np.int64), "xyz": np.zeros((0, 3)), "local": z.astype(np.float32),
                     "labels": z.astype(np.uint8),
                     "normals": np.zeros((0, 3), np.float32), "colors": None}}


def tile_pass(job: TileJob, k: int, summaries: dict):
    """Pass ``k`` on one tile: the parts of the summaries it feeds, and after the last pass the results.

    Returns ``(parts, outputs)``: ``parts`` a list of ``(Summary, part)`` in
    stage order, then the seconds of its stages; ``outputs`` None before the
    last pass.  A tile whose box
    holds no point (a plan from a sample) gives the parts of an empty piece.

    Raises
    ------
    StonelineError
        Any error of the stages, its message prefixed by the tile.
    """
    _threads(job.threads)
    try:
        state = _state_before(job, k, summaries)
        ctx = context(job, summaries)
        last = k == len(TILE_PASSES) - 1
        if not len(state["ids"]):  # a tile planned from a sample can turn out empty, or lose all to isolation
            parts = [(f, f.empty(ctx)) for s in TILE_PASSES[k] for f in s.feeds] + [(_SECONDS, {})]
            if not last:
                _save(job, k, state)  # its removed rows
                return parts, None
            out = _empty_outputs(job)
            if "removed" in state:
                out["removed"] = state["removed"]
            return parts, out
        seconds: dict = {}
        state, parts = run_pass(TILE_PASSES[k], state, ctx, keep=_later(k), seconds=seconds)
        parts.append((_SECONDS, seconds))
        if not last:
            _save(job, k, state)
            return parts, None
        return parts, _outputs(job, state)
    except MemoryError:
        raise ResourceError(f"tile {job.tile}: out of memory; use tiles auto, more tiles or a larger "
                            "max_memory", params=("tiles", "max_memory")) from None
    except StonelineError as exc:
        raise type(exc)(_in_tile(job, str(exc)), params=exc.params, skip=exc.skip) from None
    except OSError as exc:
        raise InvalidInputError(f"tile {job.tile}: cannot read the input ({exc})") from None
    except (ValueError, FloatingPointError, IndexError) as exc:
        raise InvalidInputError(f"tile {job.tile}: {type(exc).__name__}: {exc}") from None


def _sum_seconds(parts: list, ctx: Context) -> dict:
    out: dict = dict(ctx.summaries.get("seconds", {}))
    for p in parts:
        for k, v in p.items():
            out[k] = out.get(k, 0.0) + v
    return out


#: The seconds each stage took, summed over the tiles (CPU seconds of the workers, not wall time).
_SECONDS = Summary("seconds", (), lambda state, ctx: {}, _sum_seconds, lambda ctx: {})


def _in_tile(job: TileJob, text: str) -> str:
    """``text`` with the tile named, after the file when the text starts with it."""
    path = str(getattr(job.source, "path", "") or "")
    if path and text.startswith(path + ": "):
        return f"{path}: tile {job.tile}: {text[len(path) + 2:]}"
    return f"tile {job.tile}: {text}"


def _threads(n):
    """numba threads for a task (0: leave the worker's default)."""
    import numba

    if n:
        numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))


def scan(source, chunk: int = CHUNK, keep: float = 0.0, seed: int = 0, copy: str | None = None
         ) -> tuple[Scan, np.ndarray]:
    """One pass over a source: count, bounds and per-chunk boxes of the finite points, and a sample.

    The sample is every finite point with ``keep`` >= 1, else the rows of
    :func:`stoneline.tiling.plan.row_sample` at rate ``keep`` (local coordinates).
    With ``copy`` (a directory), the decoded points are also written there,
    so that the tiles on this machine read them instead of decoding the
    input again (LAZ: ~0.5 s per million points; text, E57: the whole file).
    """
    from stoneline.cloud import check_extent, choose_offset
    from stoneline.io.stream import iter_chunks

    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    finite = 0
    boxes, sample = [], []
    decoded = _Copy(copy, source.count)
    for start, xyz, rgb in iter_chunks(source, chunk):
        decoded.put(start, xyz, rgb)
        ok = np.isfinite(xyz).all(axis=1)
        finite += int(ok.sum())
        if ok.any():
            a, b = neighbors.bounds(xyz[ok])
            lo, hi = np.minimum(lo, a), np.maximum(hi, b)
        else:
            a, b = np.full(3, np.inf), np.full(3, -np.inf)
        boxes.append((start, start + len(xyz), a, b))
        if keep >= 1.0:
            sample.append(xyz[ok])
        elif keep > 0:
            rows = np.flatnonzero(ok)
            sample.append(xyz[rows[row_sample(start + rows, keep, seed)]])
    if finite == 0:
        raise InvalidInputError(f"{source.path}: no point has finite coordinates")
    check_extent(lo, hi)
    offset = choose_offset(np.vstack([lo, hi]))
    sample = np.concatenate(sample) - offset if sample else np.zeros((0, 3))
    return Scan(count=source.count, finite=finite, lo=lo, hi=hi, chunks=tuple(boxes), offset=offset,
                copy=decoded.done()), sample
