"""The tiled runner: the declared stages over spatial tiles, as tasks on dask.distributed (or in this process).

:func:`draw_tiled` scans the input once (count, bounds, a sample for the
point density and the radius), plans tiles (:mod:`stoneline.tiling.plan`)
with a halo as wide as the stages' reaches, and runs every per-tile pass of
:data:`stoneline.method.stages.STAGES` as one task per tile
(:func:`stoneline.tiling.passes.tile_pass`).  Between passes only the parts
of the summaries travel; the driver merges them with the stages' own
``merge`` and hands the merged values to the next pass.  The last pass's
per-point results go into memory-mapped files as each tile finishes; the
cloud stages (joining the lines) run here on the merged summaries.

The executor is a ``distributed.Client``: a ``LocalCluster`` on this
machine by default, or an existing cluster given by its scheduler address.
``scheduler="inline"`` runs every task here, one after the other.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from dataclasses import replace

import numpy as np

from stoneline.errors import InvalidParameterError, ResourceError
from stoneline.io.writers import mapped_array
from stoneline.labels import REMOVED
from stoneline.method.framework import Context, halo_width, passes
from stoneline.method.params import DetectParams, LineParams
from stoneline.method.results import Detection, DrawPoints, Lines, Result, TilingInfo
from stoneline.method.run import detection_info, lines_info, merge_summaries, run_cloud
from stoneline.method.stages import STAGES
from stoneline.tiling import memory
from stoneline.tiling import plan as tplan
from stoneline.tiling.executors import DaskExecutor, InlineExecutor, collect
from stoneline.tiling.memory import MAX_TILE_POINTS, MIN_TILE_POINTS, _gib, tile_points_for
from stoneline.tiling.params import TileParams
from stoneline.tiling.passes import TILE_PASSES, Scan, TileJob, scan, tile_pass

#: Up to this many points the radius is estimated on the whole cloud, exactly as untiled.
EXACT_RADIUS_POINTS = 4_000_000
#: Most points the drawing's depth buffers get (a uniform sample beyond).
DRAW_POINTS = 3_000_000


def density(sample: np.ndarray, keep: float, origin, cell, dims) -> np.ndarray:
    """Points per planning cell, estimated from a sample taken at rate ``keep`` (local coordinates)."""
    c = np.clip(np.floor((sample - origin) / cell), 0, dims - 1).astype(np.int64)
    counts = np.bincount(np.ravel_multi_index(c.T, dims), minlength=int(np.prod(dims)))
    return np.round(counts / min(max(keep, 1e-12), 1.0)).astype(np.int64).reshape(tuple(dims))


def sample_radius(sample: np.ndarray, n_finite: int, params: DetectParams):
    """The automatic radius and its noise scale: exactly as untiled when the sample is the whole cloud.

    Otherwise, scaled to the sample."""
    from stoneline.method.stages import automatic_radius, cloud_radius

    if len(sample) == n_finite:  # the whole cloud: its radius, as untiled
        return (*cloud_radius(sample, params), True)
    # each other point is in the sample with probability m/n: (k - 1) others shrink to (k - 1) m / n
    expected = 1.0 + (params.neighbors - 1) * (len(sample) - 1) / max(n_finite - 1, 1)
    return (*automatic_radius(sample, params, expected=expected), False)


def plan_for(sc: Scan, counts, origin, cell, halo: float, tiles_arg, workers: int, max_memory: float | None,
             exact_counts: bool = True, budget: str = "max_memory", extra_slots: int = 0) -> tplan.TilePlan:
    """Tiles for ``--tiles auto`` (by memory and :data:`MAX_TILE_POINTS`) or ``--tiles N``.

    Raises :class:`ResourceError` when ``max_memory`` cannot hold the run:
    too little for any tile, or ``--tiles N`` making a tile larger than fits.
    """
    fits = None if max_memory is None else tile_points_for(max_memory, sc.finite, workers, budget, extra_slots)
    if tiles_arg == "auto":
        # at least two tiles per worker, so that every worker has work, unless tiles get small
        cap = min(MAX_TILE_POINTS, max(int(np.ceil(sc.finite / (2 * max(workers, 1)))), MIN_TILE_POINTS))
        if fits is not None:
            cap = min(cap, fits)
        return tplan.plan_tiles(counts, origin, cell, halo, max_points=cap, keep_empty=not exact_counts)
    plan = tplan.plan_tiles(counts, origin, cell, halo, n_tiles=int(tiles_arg), keep_empty=not exact_counts)
    largest = max(t.count for t in plan.tiles)
    if fits is not None and largest > fits:
        named = ("max_memory",) if budget == "max_memory" else ()
        raise ResourceError(f"tiles {tiles_arg} makes a tile of {largest:,} points, but {budget} "
                            f"{_gib(max_memory)} holds tiles of {fits:,} on {workers} workers: "
                            "use tiles auto or more tiles", params=("tiles", *named, "tiles"),
                            skip=(0,) * (1 + len(named)) + (1,))
    return plan


class _Rows:
    """The per-row results of a tiled run, in memory-mapped files under ``where`` (unlinked at once)."""

    def __init__(self, n: int, where: str):
        def mapped(name, shape, dtype, fill):
            path = os.path.join(where, f"rows-{name}.npy")
            try:
                arr = mapped_array(path, shape, dtype)
            except OSError as exc:
                raise ResourceError(f"no disk for the per-row results under {where} ({exc.strerror or exc})") from None
            arr[:] = fill
            os.unlink(path)  # the mapping stays valid; nothing is left on disk after the run
            return arr

        self.labels = mapped("labels", (n,), np.uint8, 0)
        self.score = mapped("score", (n,), np.float32, np.nan)
        self.normals = mapped("normals", (n, 3), np.float32, np.nan)

    def put(self, out: dict) -> None:
        self.labels[out["ids"]] = out["labels"]
        self.score[out["ids"]] = out["score"]
        self.normals[out["ids"]] = out["normals"]
        self.labels[out["removed"]] = REMOVED  # score and normal stay NaN

    def copy_rows(self, gone: np.ndarray, kept: np.ndarray) -> None:
        """Copies of a duplicated point get the result of the copy kept, as untiled."""
        for a in (self.labels, self.score, self.normals):
            a[gone] = a[kept]


def _budget(tparams: TileParams):
    if tparams.max_memory is None:
        return memory.default_memory(), "the memory available (80 % of free),"
    return tparams.max_memory, "max_memory"


def _plan(source, sc, sample, keep, dparams, lparams, tparams, n_workers):
    """The radius (exact or from the sample), the halo, and the tiles."""
    origin, cell, dims = tplan.planning_grid(sc.lo - sc.offset, sc.hi - sc.offset)
    counts = density(sample, keep, origin, cell, dims)
    if dparams.radius is not None:
        radius, scale, exact = float(dparams.radius), None, True
    else:
        radius, scale, exact = sample_radius(sample, sc.finite, dparams)
    halo = halo_width(STAGES, Context(detect=dparams, lines=lparams), radius)
    max_memory, budget = _budget(tparams)
    tiles_arg = "auto" if tparams.tiles is None else tparams.tiles
    extra = 0 if scale is None else dparams.width_at(scale.factor) - dparams.width  # a noisy cloud's wider arrays
    plan = plan_for(sc, counts, origin, cell, halo, tiles_arg, n_workers, max_memory, exact_counts=keep >= 1.0,
                    budget=budget, extra_slots=extra)
    return radius, scale, exact, plan


def _run_passes(executor, jobs, ctx: Context, rows: _Rows, progress, path) -> list:
    """Every per-tile pass as one task per tile; the summaries merged between passes; the results into ``rows``."""
    draws = [None] * len(jobs)

    def absorb(i, result):
        parts, out = result
        rows.put(out)
        draws[i] = out["draw"]
        return parts

    for k, group in enumerate(TILE_PASSES):
        summaries = {name: v for name, v in ctx.summaries.items() if name in _TASK_SUMMARIES}
        futures = [executor.submit(tile_pass, job, k, summaries) for job in jobs]
        last = k == len(TILE_PASSES) - 1
        parts = collect(executor, futures, "+".join(s.name for s in group), progress,
                        consume=absorb if last else None, path=path)
        if not last:
            parts = [p for p, _ in parts]
        merge_summaries(parts, ctx)
    return draws


#: The summaries a tile task reads (the others are for the report only).
_TASK_SUMMARIES = {"radius", "radius_scale"} | {n for s in STAGES for n in s.needs}


def _executor(tparams: TileParams):
    """Here, one tile after the other (the default on one machine), or dask: a LocalCluster or a scheduler."""
    if tparams.scheduler == "inline" or (tparams.scheduler is None and tparams.workers is None):
        return InlineExecutor()
    return DaskExecutor(tparams.scheduler, tparams.workers)


def draw_tiled(path, dparams: DetectParams, lparams: LineParams, tparams: TileParams = TileParams(tiles="auto"), *,
               on_progress=None, executor=None) -> Result:
    """The whole method (detection and lines) over tiles of the file at ``path``.

    Parameters
    ----------
    path : path-like
        LAS/LAZ, binary PLY and NPY are streamed; other formats are read
        once by each task (see :mod:`stoneline.io.stream`).
    dparams, lparams : DetectParams, LineParams
    tparams : TileParams
        The tiles (``None`` is taken as ``"auto"``), the scheduler, the
        workers and the memory budget the tiles are fitted to.
    on_progress : callable, optional
        ``on_progress(stage, done, total)`` as tiles finish.
    executor : optional
        An executor to use instead (it is not closed).

    Returns
    -------
    Result
        ``detection`` per input row (file order; score and normals float32,
        memory-mapped), ``lines``, and ``points``: every owned point, or a
        uniform sample of :data:`DRAW_POINTS` (splat radius widened).
    """
    from stoneline.io.stream import open_source

    if dparams.use_normals:
        raise InvalidParameterError("use_normals is not available with tiles", params=("use_normals", "tiles"))
    if dparams.isolate == "auto":  # tiled inputs are scans (LAS/LAZ, PLY, NPY clouds)
        dparams = replace(dparams, isolate="on")
    t0 = time.perf_counter()
    progress = on_progress or (lambda *a: None)
    source = open_source(path)
    store = tempfile.mkdtemp(prefix="stoneline-tiles-")
    own = executor is None
    try:
        progress("scan", 0, 1)
        # the whole cloud up to EXACT_RADIUS_POINTS (the radius is then exactly the untiled one), else a
        # sample that still leaves a few neighbours to count; it also gives the density for the plan
        n = max(source.count, 1)
        keep = 1.0 if n <= EXACT_RADIUS_POINTS else \
            min(1.0, max(EXACT_RADIUS_POINTS, 2.5 * n / max(dparams.neighbors - 1, 1)) / n)
        os.mkdir(os.path.join(store, "points"))
        sc, sample = scan(source, keep=keep, copy=os.path.join(store, "points"))
        progress("scan", 1, 1)
        sec = {"scan": time.perf_counter() - t0}
        t = time.perf_counter()
        executor = executor or _executor(tparams)
        sec["start workers"] = time.perf_counter() - t
        n_workers = getattr(executor, "workers", 1)
        radius, scale, exact, plan = _plan(source, sc, sample, keep, dparams, lparams, tparams, n_workers)
        del sample
        ctx = Context(detect=dparams, lines=lparams, radius=radius, scale=scale, viewpoint=_viewpoint(source, sc),
                      offset=np.asarray(sc.offset, dtype=np.float64),
                      summaries={"radius": radius, "radius_scale": scale})
        jobs = _jobs(source, sc, plan, ctx, tparams, n_workers, store)
        rows = _Rows(sc.count, store)
        t = time.perf_counter()
        draws = _run_passes(executor, jobs, ctx, rows, progress, path)  # no scatter: a task must outlive its worker
        sec["tiles"] = time.perf_counter() - t
        # the decoded points stay mapped after the store is removed: features.ply is written from them
        input_xyz = np.load(os.path.join(sc.copy, "xyz.npy"), mmap_mode="r") if sc.copy else None
    finally:
        if isinstance(executor, DaskExecutor):  # states on other machines
            executor.run_everywhere(shutil.rmtree, store, True)
        shutil.rmtree(store, ignore_errors=True)
        if own and executor is not None:
            executor.close()
    return _result(sc, plan, ctx, rows, draws, n_workers, exact, jobs[0].draw_rate if jobs else 1.0, sec, t0,
                   input_xyz)


def _jobs(source, sc: Scan, plan, ctx: Context, tparams: TileParams, n_workers: int, store: str) -> list:
    """One :class:`~stoneline.tiling.passes.TileJob` per tile."""
    # a local cluster shares this machine's cores; workers elsewhere keep numba's default (0)
    local = tparams.scheduler is None or tparams.scheduler == "inline"
    threads = max(1, (os.cpu_count() or 1) // n_workers) if local else 0
    owned = sum(t.count for t in plan.tiles)
    draw_rate = min(1.0, DRAW_POINTS / max(owned, 1))
    return [TileJob(source, sc, plan, i, ctx.detect, ctx.lines, ctx.viewpoint, threads, store, draw_rate)
            for i in range(len(plan.tiles))]


def _result(sc: Scan, plan, ctx: Context, rows: _Rows, draws: list, n_workers: int, exact: bool,
            draw_rate: float, sec: dict, t0: float, input_xyz) -> Result:
    """The typed result of a tiled run: the cloud stages (growing and joining the lines) run here."""
    nc = ctx.summaries["neighbor_counts"]
    rows.copy_rows(nc.gone, nc.kept)
    line_seconds: dict = {}
    state = run_cloud(passes(STAGES)[-1], {}, ctx, seconds=line_seconds)
    lines = Lines(polylines=state["polylines"], info=lines_info(ctx, ctx.lines, state["junctions"], line_seconds))
    tiling = TilingInfo(count=len(plan.tiles), workers=n_workers, halo=plan.halo, largest_tile=max(
        (t.count for t in plan.tiles), default=0), points_read=nc.read, radius_exact=exact, drawing_sample=draw_rate)
    sec.update({f"tiles: {k}": v for k, v in ctx.summaries.get("seconds", {}).items()})
    info = detection_info(ctx, ctx.detect, sec, dropped_nonfinite=sc.count - sc.finite, tiles=tiling)
    det = Detection(labels=rows.labels, score=rows.score, normals=rows.normals, radius=ctx.summaries["radius"],
                    threshold=ctx.summaries["threshold"].xi, info=info)
    widen = 1.0 / np.sqrt(draw_rate)  # a thinned cloud splats wider
    # in input order, as in memory, so the drawing's sums run in the same order
    order = np.argsort(np.concatenate([d["ids"] for d in draws]), kind="stable")

    def joined(key, dtype=None):
        a = np.concatenate([d[key] for d in draws])[order]
        return a if dtype is None else a.astype(dtype)

    colors = None
    if all(d["colors"] is not None for d in draws):
        colors = joined("colors")
    points = DrawPoints(xyz=joined("xyz"), normals=joined("normals", np.float64), labels=joined("labels"),
                        local_spacing=(joined("local") * widen).astype(np.float32),
                        mean_spacing=info.mean_spacing * widen, offset=np.asarray(sc.offset, dtype=np.float64),
                        colors=colors)
    sec["total"] = time.perf_counter() - t0
    return Result(detection=det, lines=lines, points=points, count=sc.count, input_xyz=input_xyz)


def _viewpoint(source, sc: Scan):
    """The sensor position in the run's local coordinates: only formats read whole (E57, PCD) record one."""
    if source.format != "memory":
        return None
    cloud = source._layout.cloud
    if cloud.viewpoint is None:
        return None
    return np.asarray(cloud.viewpoint, dtype=np.float64) + cloud.offset - sc.offset
