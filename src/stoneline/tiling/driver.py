"""The whole method over spatial tiles, as tasks on dask.distributed (or in this process).

:func:`draw_tiled` scans the input once or twice (count, bounds, a plan of
the point density, the radius), plans tiles (:mod:`stoneline.tiling.tiles`) and
runs the three tile passes as tasks.  Every task reads its own tile from
the input (:mod:`stoneline.io.stream`): the cloud never goes through the
scheduler, only the small per-pass summaries do, and the per-tile state of
one pass waits on the worker for the next.

The executor is a ``distributed.Client``: a ``LocalCluster`` on this
machine by default, or an existing cluster given by its scheduler address.
``scheduler="inline"`` runs every task here, one after the other (tests,
debugging).
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass

import numpy as np

from stoneline.cloud import PointCloud, check_extent, choose_offset
from stoneline.errors import InvalidInputError, InvalidParameterError, ResourceError
from stoneline.method import neighbors
from stoneline.method.score import wcp as detect
from stoneline.tiling import tiles
from stoneline.tiling.params import TileParams

#: Points read per chunk while scanning and reading tiles.
CHUNK = 1_000_000
#: Largest tile (points owned) that ``--tiles auto`` plans.
MAX_TILE_POINTS = 2_000_000
#: ``--tiles auto`` makes two tiles per worker, but none smaller than this (the halo would dominate).
MIN_TILE_POINTS = 250_000
#: Peak memory of one tile's passes, bytes per point read (detection alone measures ~1 KB/pt).
TILE_BYTES_PER_POINT = 1300
#: Memory per input point outside the working tiles: the per-tile states on the workers and the
#: driver's per-row results (labels, scores, normals, the pass-3 results being gathered).
RESULT_BYTES_PER_POINT = 120
#: Memory of each process of a run (driver, scheduler, each nanny and worker) before any data.
PROCESS_BYTES = 300 * 2**20
#: Peak memory of an untiled run, bytes per point (``draw`` measures 770-775 B/pt at 1M-3M points
#: and 683 at 20M, ``detect`` 630-683; docs/performance.md, docs/robustness.md).
UNTILED_BYTES_PER_POINT = 850
#: Up to this many points the radius is estimated on the whole cloud, exactly as untiled.
EXACT_RADIUS_POINTS = 4_000_000
#: Most points the drawing's depth buffers get (a uniform sample beyond).
DRAW_POINTS = 3_000_000
#: Cut ends from two tiles closer than this many growth radii are one line.
STITCH_TOL = 0.5



def untiled_memory(n: int) -> float:
    """Bytes an untiled run on ``n`` points needs at its peak (:data:`UNTILED_BYTES_PER_POINT`)."""
    return PROCESS_BYTES + UNTILED_BYTES_PER_POINT * float(n)


def check_untiled(path, n: int, exact: bool, max_memory: float | None = None,
                  hint: str = "run it with --tiles auto") -> None:
    """Refuse, before reading, an untiled run on ``n`` points of ``path`` that would not fit in memory.

    ``max_memory`` is the budget in bytes (None: :func:`default_memory`);
    ``exact`` says whether ``n`` is the file's count or an estimate.

    Raises
    ------
    ResourceError
        One line naming the file, the need, the budget and ``hint``.
    """
    budget = default_memory() if max_memory is None else float(max_memory)
    need = untiled_memory(n)
    if need <= budget:
        return
    whose = "--max-memory allows" if max_memory is not None else "are available (80 % of free memory)"
    raise ResourceError(f"{path}: {'' if exact else 'about '}{n:,} points need about {_gib(need)} in one piece, "
                        f"more than the {_gib(budget)} that {whose}; {hint}")


def _gib(nbytes: float) -> str:
    return f"{nbytes / 2**30:.3g} GiB"


@dataclass
class TiledResult:
    """What :func:`draw_tiled` returns.

    Attributes
    ----------
    detection : Detection
        Per input row (file order), as untiled ``detect_cloud`` gives:
        labels (0 for dropped rows), score and normals (float32, NaN for
        dropped rows); ``info`` has the cloud-wide figures and ``tiles``.
    lines : Lines
        The stitched and finished lines of the whole cloud.
    drawing : Drawing3D
        The lines with a detection of ``draw_cloud``, for the drawing.
    draw_cloud : PointCloud
        The points the drawing is made from: every owned point, or a
        uniform sample of :data:`DRAW_POINTS` (splat radius widened).
    count : int
        Rows in the input.
    """

    detection: object
    lines: object
    drawing: object
    draw_cloud: PointCloud
    count: int


# ---------------------------------------------------------------- executors


class _Done:
    def __init__(self, value):
        self._value = value

    def result(self):
        return self._value


class InlineExecutor:
    """Runs each submitted task at once, here (the same code path as a cluster, without one)."""

    def submit(self, fn, *args, **kwargs):
        args = [a.result() if isinstance(a, _Done) else a for a in args]  # as dask passes a future's value
        return _Done(fn(*args, **kwargs))

    def gather(self, futures):
        return [f.result() for f in futures]

    def close(self):
        pass


class DaskExecutor:
    """Tasks on a ``distributed.Client``: a new LocalCluster, or the scheduler at ``address``."""

    def __init__(self, address: str | None = None, n_workers: int | None = None, quiet: bool = True):
        import logging

        from distributed import Client, LocalCluster

        if quiet:
            for name in ("distributed", "distributed.nanny", "distributed.scheduler", "distributed.worker"):
                logging.getLogger(name).setLevel(logging.ERROR)
        self.cluster = None
        if address is None:
            n = n_workers or max(1, min(os.cpu_count() or 1, 4))
            self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, memory_limit=0,
                                        dashboard_address=":0", silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(address, timeout=20)
            except (OSError, TimeoutError, ValueError) as exc:
                raise InvalidParameterError(f"--scheduler {address}: cannot connect ({exc})") from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))

    def submit(self, fn, *args, **kwargs):
        return self.client.submit(fn, *args, pure=False, **kwargs)

    def gather(self, futures):
        return self.client.gather(futures)

    def close(self):
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def _second(pair):
    return pair[1]


def _first(pair):
    return pair[0]


# ---------------------------------------------------------------- scanning


@dataclass(frozen=True)
class Scan:
    """What one pass over the input tells: rows, finite rows, bounds, chunk boxes, the offset."""

    count: int
    finite: int
    lo: np.ndarray
    hi: np.ndarray
    chunks: tuple  # (start, stop, lo, hi) per chunk, global coordinates; lo > hi for an all-NaN chunk
    offset: np.ndarray


def scan(source, chunk: int = CHUNK, keep: float = 0.0, seed: int = 0) -> tuple[Scan, np.ndarray]:
    """One pass over a source: count, bounds and per-chunk boxes of the finite points, and a sample.

    The sample is every finite point with ``keep`` >= 1, else the rows of
    :func:`stoneline.tiling.tiles.row_sample` at rate ``keep`` (global coordinates).
    """
    from stoneline.io.stream import iter_chunks

    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    finite = 0
    boxes, sample = [], []
    for start, xyz, _ in iter_chunks(source, chunk):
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
            sample.append(xyz[rows[tiles.row_sample(start + rows, keep, seed)]])
    if finite == 0:
        raise InvalidInputError(f"{source.path}: no point has finite coordinates")
    check_extent(lo, hi)
    offset = choose_offset(np.vstack([lo, hi]))
    sample = np.concatenate(sample) - offset if sample else np.zeros((0, 3))
    return Scan(count=source.count, finite=finite, lo=lo, hi=hi, chunks=tuple(boxes), offset=offset), sample


def read_tile(source, sc: Scan, plan: tiles.TilePlan, t: int, chunk: int = CHUNK) -> tiles.TilePoints:
    """The points of tile ``t`` and its halo, in file order (only the chunks whose box meets it are read)."""
    from stoneline.io.stream import read_rows

    tile = plan.tiles[t]
    glo, ghi = tile.lo - plan.halo + sc.offset, tile.hi + plan.halo + sc.offset
    parts, ids, cols = [], [], []
    for start, stop, a, b in sc.chunks:
        if np.any(a > ghi) or np.any(b < glo):
            continue
        xyz, rgb = read_rows(source, start, stop)
        xyz = xyz - sc.offset
        m = tile.in_box(xyz, plan.halo)
        rows = np.flatnonzero(m)
        parts.append(xyz[rows])
        ids.append(start + rows)
        if rgb is not None:
            cols.append(rgb[rows])
    if not parts:
        return tiles.TilePoints(np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros(0, bool))
    xyz = np.concatenate(parts)
    return tiles.TilePoints(xyz=xyz, ids=np.concatenate(ids).astype(np.int64), core=plan.owner_of(xyz) == t,
                            colors=np.concatenate(cols) if len(cols) == len(parts) and cols else None)


def density(sample: np.ndarray, keep: float, origin, cell, dims) -> np.ndarray:
    """Points per planning cell, estimated from a sample taken at rate ``keep`` (local coordinates)."""
    c = np.clip(np.floor((sample - origin) / cell), 0, dims - 1).astype(np.int64)
    counts = np.bincount(np.ravel_multi_index(c.T, dims), minlength=int(np.prod(dims)))
    return np.round(counts / min(max(keep, 1e-12), 1.0)).astype(np.int64).reshape(tuple(dims))


def _radius(sample: np.ndarray, n_finite: int, params) -> tuple[float, bool]:
    """The automatic radius: exactly as untiled when the sample is the whole cloud, else scaled to the sample."""
    from stoneline.method.neighbors import estimate_radius
    from stoneline.method.pipeline import _first_copies

    if len(sample) == n_finite:
        first, _ = _first_copies(sample)
        if len(first) < len(sample):  # untiled, duplicates are merged before the radius
            sample = sample[first]
        return float(estimate_radius(sample, params.neighbors)), True
    # each other point is in the sample with probability m/n: (k - 1) others shrink to (k - 1) m / n
    expected = 1.0 + (params.neighbors - 1) * (len(sample) - 1) / max(n_finite - 1, 1)
    return float(estimate_radius(sample, expected)), False


# ---------------------------------------------------------------- tasks (run on the workers)


def _tile_points(source, sc, plan, t, cache: str | None) -> tiles.TilePoints:
    """Tile ``t`` read from the input, or from this machine's copy of it.

    The first pass writes the tile's points (about 36 bytes per point) under
    ``cache``; the later passes read them back instead of decoding the input
    again (LAZ: ~3 s per million points).  A worker on another machine, where
    the copy is not, reads the input.
    """
    from pathlib import Path

    where = Path(cache) / f"tile-{t}" if cache else None
    if where is not None and (where / "done").exists():
        colors = np.load(where / "colors.npy") if (where / "colors.npy").exists() else None
        return tiles.TilePoints(xyz=np.load(where / "xyz.npy"), ids=np.load(where / "ids.npy"),
                                core=np.load(where / "core.npy"), colors=colors)
    tp = read_tile(source, sc, plan, t)
    if where is not None:
        try:
            where.mkdir(parents=True, exist_ok=True)
            for name in ("xyz", "ids", "core", "colors"):
                if getattr(tp, name) is not None:
                    np.save(where / f"{name}.npy", getattr(tp, name))
            (where / "done").touch()
        except OSError:  # a full or read-only disk: the next pass reads the input again
            pass
    return tp


def _task_geometry(source, sc, plan, t, radius, params, viewpoint, threads, cache):
    _threads(threads)
    tp = _tile_points(source, sc, plan, t, cache)
    return tiles.pass_geometry(tp, plan.tiles[t], radius, params, viewpoint=viewpoint)


def _task_score(source, sc, plan, t, radius, params, state, flips, scales, threads, cache):
    _threads(threads)
    tp = _tile_points(source, sc, plan, t, cache)
    return tiles.pass_score(tp, plan.tiles[t], radius, params, state, flips, scales)


def _task_lines(source, sc, plan, t, radius, spacing, xi, dparams, lparams, state, draw_rate, threads, cache):
    _threads(threads)
    tp = _tile_points(source, sc, plan, t, cache)
    out = tiles.pass_lines(tp, plan.tiles[t], radius, spacing, xi, dparams, lparams, state, draw_rate)
    if cache:  # the last pass: this tile's copy is no longer needed
        import shutil
        from pathlib import Path

        shutil.rmtree(Path(cache) / f"tile-{t}", ignore_errors=True)
    return out


def _remove(path):
    import shutil

    shutil.rmtree(path, ignore_errors=True)


def _threads(n):
    """numba threads for a task (0: leave the worker's default)."""
    import numba

    if n:
        numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))


# ---------------------------------------------------------------- the driver


def tile_points_for(max_memory: float, n: int, workers: int, budget: str = "--max-memory") -> int:
    """Most points a tile may own so that a run on ``n`` points with ``workers`` fits in ``max_memory`` bytes.

    Every worker works on one tile at a time; the halo is taken as 30 % more
    points read.  See :data:`TILE_BYTES_PER_POINT`, :data:`RESULT_BYTES_PER_POINT`,
    :data:`PROCESS_BYTES`.  ``budget`` names ``max_memory`` in the error.
    """
    workers = max(int(workers), 1)
    per_tile_point = TILE_BYTES_PER_POINT * 1.3
    fixed = PROCESS_BYTES * (2 * workers + 2) + RESULT_BYTES_PER_POINT * n
    cap = int((max_memory - fixed) / workers / per_tile_point)
    if cap < 20_000:
        need = fixed + 20_000 * workers * per_tile_point
        raise ResourceError(f"{budget} {_gib(max_memory)} is too little for {n:,} points on "
                            f"{workers} workers: it needs about {_gib(need)} (or fewer --workers)")
    return cap


def default_memory() -> float:
    """80 % of the memory available now."""
    import psutil

    return 0.8 * float(psutil.virtual_memory().available)


def plan_for(sc: Scan, counts, origin, cell, radius: float, lparams, tiles_arg, workers: int,
             max_memory: float | None, exact_counts: bool = True, budget: str = "--max-memory") -> tiles.TilePlan:
    """Tiles for ``--tiles auto`` (by memory and :data:`MAX_TILE_POINTS`) or ``--tiles N``.

    Raises :class:`ResourceError` when ``max_memory`` cannot hold the run:
    too little for any tile, or ``--tiles N`` making a tile larger than fits.
    """
    halo = tiles.halo_width(radius, lparams.refine_radius)
    fits = None if max_memory is None else tile_points_for(max_memory, sc.finite, workers, budget)
    if tiles_arg == "auto":
        # at least two tiles per worker, so that every worker has work, unless tiles get small
        cap = min(MAX_TILE_POINTS, max(int(np.ceil(sc.finite / (2 * max(workers, 1)))), MIN_TILE_POINTS))
        if fits is not None:
            cap = min(cap, fits)
        return tiles.plan_tiles(counts, origin, cell, halo, max_points=cap, keep_empty=not exact_counts)
    plan = tiles.plan_tiles(counts, origin, cell, halo, n_tiles=int(tiles_arg), keep_empty=not exact_counts)
    largest = max(t.count for t in plan.tiles)
    if fits is not None and largest > fits:
        raise ResourceError(f"--tiles {tiles_arg} makes a tile of {largest:,} points, but {budget} "
                            f"{_gib(max_memory)} holds tiles of {fits:,} on {workers} workers: "
                            "use --tiles auto or more tiles")
    return plan


def draw_tiled(path, dparams, lparams, tparams: TileParams = TileParams(tiles="auto"), *, on_progress=None,
               executor=None) -> TiledResult:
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
    TiledResult
    """
    import time

    from stoneline.io.stream import open_source
    from stoneline.method.pipeline import Detection, Drawing3D, Lines, finish_lines, threshold_of, weight_scales

    if dparams.use_normals:
        raise InvalidParameterError("--use-normals is not available with --tiles")
    tiles_arg = "auto" if tparams.tiles is None else tparams.tiles
    scheduler, workers = tparams.scheduler, tparams.workers
    if tparams.max_memory is None:
        max_memory, budget = default_memory(), "the memory available (80 % of free),"
    else:
        max_memory, budget = tparams.max_memory, "--max-memory"
    t0 = time.perf_counter()
    sec = {}
    progress = on_progress or (lambda *a: None)
    source = open_source(path)
    progress("scan", 0, 1)
    # the whole cloud up to EXACT_RADIUS_POINTS (the radius is then exactly the untiled one), else a
    # sample that still leaves a few neighbours to count; it also gives the density for the plan
    n = max(source.count, 1)
    keep = 1.0 if n <= EXACT_RADIUS_POINTS else \
        min(1.0, max(EXACT_RADIUS_POINTS, 2.5 * n / max(dparams.neighbors - 1, 1)) / n)
    sc, sample = scan(source, keep=keep)
    progress("scan", 1, 1)
    origin, cell, dims = tiles.planning_grid(sc.lo - sc.offset, sc.hi - sc.offset)
    counts = density(sample, keep, origin, cell, dims)
    exact_radius = True
    if dparams.radius is not None:
        radius = float(dparams.radius)
    else:
        radius, exact_radius = _radius(sample, sc.finite, dparams)
    del sample
    sec["scan"] = time.perf_counter() - t0

    own = executor is None
    cache = None
    if executor is None:
        executor = InlineExecutor() if scheduler == "inline" else DaskExecutor(scheduler, workers)
    try:
        n_workers = getattr(executor, "workers", 1)
        # a local cluster shares this machine's cores; workers elsewhere keep numba's default (0)
        threads = max(1, (os.cpu_count() or 1) // n_workers) if scheduler is None or scheduler == "inline" else 0
        plan = plan_for(sc, counts, origin, cell, radius, lparams, tiles_arg, n_workers, max_memory,
                        exact_counts=keep >= 1.0, budget=budget)
        T = len(plan.tiles)
        viewpoint = _viewpoint(source, sc)

        t = time.perf_counter()
        # LAS/LAZ tiles are kept on the worker's disk between passes (binary PLY and NPY are mapped)
        cache = tempfile.mkdtemp(prefix="stoneline-tiles-") if source.format == "LAS" else None
        f1 = [executor.submit(_task_geometry, source, sc, plan, i, radius, dparams, viewpoint, threads, cache)
              for i in range(T)]
        s1 = _collect(executor, [executor.submit(_second, f) for f in f1], "geometry", progress)
        states1 = [executor.submit(_first, f) for f in f1]
        del f1
        sums = {}
        for s in s1:
            for k, (v, c) in s["terms"].items():
                a = sums.setdefault(k, [0.0, 0])
                a[0] += v
                a[1] += c
        means = {k: (v / c if c else float("nan")) for k, (v, c) in sums.items()}
        scales = weight_scales(dparams, means)
        nn_sum = sum(s["nn"][0] for s in s1)
        nn_cnt = sum(s["nn"][1] for s in s1)
        if not nn_cnt:
            raise InvalidInputError(f"{path}: no point has a distinct neighbour within the radius {radius:.6g}")
        spacing = nn_sum / nn_cnt
        owned = sum(s["owned"] for s in s1)
        flips, n_comp = tiles.solve_orientation(s1)
        sec["geometry"] = time.perf_counter() - t

        t = time.perf_counter()
        f2 = [executor.submit(_task_score, source, sc, plan, i, radius, dparams, states1[i], flips[i], scales, threads,
                              cache) for i in range(T)]
        del states1
        s2 = _collect(executor, [executor.submit(_second, f) for f in f2], "score", progress)
        states2 = [executor.submit(_first, f) for f in f2]
        del f2
        hist = tiles.merge_histograms([s["hist"] for s in s2])
        stats = {"count": hist["count"], "sum": hist["sum"], "sumsq": hist["sumsq"]}
        if dparams.percentile is not None:
            stats["percentile"] = tiles.histogram_percentile(hist, dparams.percentile)
        is_length = next((s["is_length"] for s in s2 if s["is_length"] is not None), True)
        xi = threshold_of(dparams, radius, stats, is_length)
        sec["score"] = time.perf_counter() - t

        t = time.perf_counter()
        draw_rate = min(1.0, DRAW_POINTS / max(owned, 1))
        f3 = [executor.submit(_task_lines, source, sc, plan, i, radius, spacing, xi, dparams, lparams, states2[i],
                              draw_rate, threads, cache) for i in range(T)]
        del states2
        # the per-row results go into place as each tile finishes, so only one tile's are held at a time
        n = sc.count
        labels = np.zeros(n, dtype=np.uint8)
        score = np.full(n, np.nan, dtype=np.float32)
        nrm = np.full((n, 3), np.nan, dtype=np.float32)
        pieces, draws = [], [None] * T
        refine_truncated = 0
        sparse_counts = {k: 0 for k in (detect.RIDGE, detect.VALLEY, detect.BOUNDARY)}

        def absorb(i, r):
            nonlocal refine_truncated
            labels[r["ids"]] = r["labels"]
            score[r["ids"]] = r["score"]
            nrm[r["ids"]] = r["normals"]
            pieces.extend((i, pl, a, b) for pl, a, b in r["lines"])
            refine_truncated += r["info"]["refine_truncated"]
            for k, v in r["info"]["sparse"].items():
                sparse_counts[k] += v
            draws[i] = r["draw"]

        _collect(executor, f3, "lines", progress, consume=absorb)
        del f3
        sec["lines"] = time.perf_counter() - t
    finally:
        if cache:
            if isinstance(executor, DaskExecutor):  # copies on other machines
                try:
                    executor.client.run(_remove, cache)
                except Exception:  # noqa: BLE001 - a worker gone already: its disk is its own
                    pass
            _remove(cache)
        if own:
            executor.close()

    t = time.perf_counter()
    # copies of a duplicated point get the result of the copy kept, as untiled
    gone = np.concatenate([s["copies"][0] for s in s1]) if s1 else np.zeros(0, np.int64)
    kept = np.concatenate([s["copies"][1] for s in s1]) if s1 else np.zeros(0, np.int64)
    labels[gone], score[gone], nrm[gone] = labels[kept], score[kept], nrm[kept]
    R = lparams.growth_n * spacing
    stitched = tiles.stitch(pieces, tol=STITCH_TOL * R)
    linfo: dict = {"seconds": {}}
    lines = finish_lines(stitched, spacing, lparams, linfo)
    linfo["refine_radius"] = lparams.refine_radius * radius
    linfo["voxel"] = lparams.voxel * spacing
    linfo["growth_radius"] = {detect.LABEL_NAMES[k]: R for k in sparse_counts if sparse_counts[k] >= 2}
    linfo["sparse_points"] = {detect.LABEL_NAMES[k]: int(v) for k, v in sparse_counts.items()}
    linfo["refine_truncated"] = refine_truncated
    linfo["pieces_stitched"] = len(pieces)
    linfo["params"] = _asdict(lparams)
    sec["stitch"] = time.perf_counter() - t

    info = {
        "seconds": sec, "mean_spacing": spacing, "mean_neighbors": sum(s["neighbors"] for s in s1) / max(owned, 1),
        "duplicate_points": len(gone), "truncated_neighborhoods": sum(s["truncated"] for s in s1),
        "orientation": "viewpoint" if viewpoint is not None else f"seed toward {tuple(float(v) for v in dparams.toward)}",
        "components": n_comp,
        "undefined_normals": sum(s["undefined"] for s in s1), "dropped_nonfinite": sc.count - sc.finite,
        "merged_duplicates": len(gone), "params": _asdict(dparams),
        "tiles": {"count": T, "workers": n_workers, "halo": plan.halo,
                  "largest_tile": max(s["owned"] for s in s1), "points_read": sum(s["read"] for s in s1),
                  "radius_exact": exact_radius, "drawing_sample": draw_rate},
    }
    info.update(scales)
    full = Detection(labels=labels, score=score, normals=nrm, radius=radius, threshold=xi, info=info)

    # the drawing is made from the owned points, or a uniform sample of them
    d = draws
    dxyz = np.concatenate([x["xyz"] for x in d])
    widen = 1.0 / np.sqrt(draw_rate)  # a thinned cloud splats wider
    dcolors = np.concatenate([x["colors"] for x in d]) if all(x["colors"] is not None for x in d) else None
    sample = Detection(labels=np.concatenate([x["labels"] for x in d]), score=np.zeros(len(dxyz)),
                       normals=np.concatenate([x["normals"] for x in d]).astype(np.float64), radius=radius,
                       threshold=xi, info={"mean_spacing": spacing * widen, "params": info["params"]},
                       local_spacing=(np.concatenate([x["local"] for x in d]) * widen).astype(np.float32))
    cloud = PointCloud(xyz=dxyz, offset=sc.offset, colors=dcolors, source=str(path))
    lines_obj = Lines(polylines=lines, refined=np.zeros((0, 3)), sparse={}, info=linfo)
    drawing = Drawing3D(detection=sample, lines=lines_obj, offset=np.asarray(sc.offset, dtype=np.float64))
    sec["total"] = time.perf_counter() - t0
    return TiledResult(detection=full, lines=lines_obj, drawing=drawing, draw_cloud=cloud, count=n)


def _viewpoint(source, sc: Scan):
    """The sensor position in the run's local coordinates: only formats read whole (E57, PCD) record one."""
    if source.format != "memory":
        return None
    cloud = source._layout.cloud
    if cloud.viewpoint is None:
        return None
    return np.asarray(cloud.viewpoint, dtype=np.float64) + cloud.offset - sc.offset


def _asdict(params) -> dict:
    from dataclasses import asdict

    return asdict(params)


def _collect(executor, futures, stage, progress, consume=None):
    """Results of ``futures`` in order, reporting each as it finishes.

    With ``consume``, ``consume(index, result)`` is called as each finishes
    and nothing is kept (None is returned).
    """
    total = len(futures)
    progress(stage, 0, total)
    if isinstance(executor, DaskExecutor):
        from distributed import as_completed

        where = {f.key: i for i, f in enumerate(futures)}
        done = 0
        for f in as_completed(futures):
            if consume is not None:
                consume(where[f.key], f.result())
                f.release()
            done += 1
            progress(stage, done, total)
        return None if consume is not None else executor.gather(futures)
    out = []
    for i, f in enumerate(futures):
        if consume is not None:
            consume(i, f.result())
        else:
            out.append(f.result())
        progress(stage, i + 1, total)
    return None if consume is not None else out
