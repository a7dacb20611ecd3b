"""The in-memory runner: the declared stages (:mod:`stoneline.method.stages`) on the whole cloud.

:func:`run_pass` and :func:`merge_summaries` are the two steps both runners
share: the tiled runner (:mod:`stoneline.tiling.driver`) calls them once per
tile and pass, this one once per pass on a single piece, the whole cloud.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field, replace

import numpy as np

from stoneline.cloud import PointCloud, check_extent
from stoneline.errors import InvalidInputError, InvalidParameterError
from stoneline.labels import LABEL_NAMES, REMOVED
from stoneline.method import neighbors
from stoneline.method.framework import Context, passes
from stoneline.method.params import DetectParams, LineParams
from stoneline.method.results import Detection, DetectionInfo, DrawPoints, Lines, LinesInfo, Result
from stoneline.method.stages import DETECT_STAGES, LINE_STAGES, cloud_radius

#: What detection hands on, per point, in the piece's order (and the input rows removed as not the object).
DETECT_OUTPUTS = ("ids", "labels", "band", "score", "normals", "local", "removed")


def live_keys(stages, keep) -> set:
    """The state entries that ``stages`` (and their summaries) read, and ``keep``."""
    out = set(keep)
    for s in stages:
        out |= set(s.requires)
        for f in s.feeds:
            out |= set(f.requires)
    return out


def run_pass(stages, state: dict, ctx: Context, *, keep=(), on_stage=None, seconds=None) -> tuple[dict, list]:
    """Run one pass of per-piece stages on ``state``; return the new state and the parts of their summaries.

    Entries no later stage needs (see ``keep``: what the caller reads
    afterwards, or the later passes' needs) are dropped as soon as they
    are dead, so a piece's peak memory is that of its live arrays.
    """
    parts = []
    for i, stage in enumerate(stages):
        if "ids" in state and not len(state["ids"]):  # a tile whose points were all removed
            parts.extend((f, f.empty(ctx)) for s in stages[i:] for f in s.feeds)
            break
        if on_stage is not None:
            on_stage(stage.name)
        t = time.perf_counter()
        missing = [k for k in stage.requires if k not in state]
        if missing:
            raise InvalidParameterError(f"stage {stage.name} needs {', '.join(missing)}, "
                                        "which no stage before it provides")
        state.update(stage.run(state, ctx))
        parts.extend((f, f.part(state, ctx)) for f in stage.feeds)
        live = live_keys(stages[i + 1:], keep)
        for k in [k for k in state if k not in live]:
            del state[k]
        if seconds is not None:
            seconds[stage.name] = seconds.get(stage.name, 0.0) + time.perf_counter() - t
    return state, parts


def merge_summaries(feeds_parts: list, ctx: Context) -> None:
    """Merge each summary's parts (one list of ``(Summary, part)`` per piece) into ``ctx.summaries``, in order."""
    if not feeds_parts:
        return
    for j, (summary, _) in enumerate(feeds_parts[0]):
        ctx.summaries[summary.name] = summary.merge([p[j][1] for p in feeds_parts], ctx)


def run_cloud(stages, state: dict, ctx: Context, *, on_stage=None, seconds=None) -> dict:
    """Run cloud stages (once, on the merged summaries) on ``state``; return it."""
    for stage in stages:
        if on_stage is not None:
            on_stage(stage.name)
        t = time.perf_counter()
        state.update(stage.run(state, ctx))
        if seconds is not None:
            seconds[stage.name] = time.perf_counter() - t
    return state


@dataclass
class StageCache:
    """What an in-memory run of a list of stages left at the start of each pass, to run only what a change touches.

    Given to :func:`run_stages` again with the same starting state, the
    passes before the first one with a changed parameter (``Stage.params``,
    read from the context's DetectParams and LineParams, and the context's
    radius) are not run: the state and summaries they left are taken
    instead.  It holds on to those arrays; a run stopped by an exception
    keeps what it had reached.  ``ran``: the stages the last run ran.
    """

    start: dict | None = None
    marks: list = field(default_factory=list)  # per pass: (fingerprint, state, summaries) at its start; then the end
    ran: list = field(default_factory=list)
    memo: dict = field(default_factory=dict)  # values the caller keeps with the run (e.g. the radius), by key

    def remembered(self, key, make):
        """``make()`` the first time for ``key``, then what it gave."""
        if key not in self.memo:
            self.memo[key] = make()
        return self.memo[key]


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape and \
            a.dtype == b.dtype and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
    return a is b or a == b


def _fingerprints(groups, ctx: Context) -> list:
    """Per pass, the parameters of its stages and of every stage before it."""
    out, acc = [], [("radius", ctx.radius)]
    for group in groups:
        for s in group:
            acc.append((s.name, tuple((p, repr(getattr(ctx.detect, p, getattr(ctx.lines, p, None))))
                                      for p in s.params)))
        out.append(tuple(acc))
    return out


def run_stages(stages, state: dict, ctx: Context, *, keep=(), on_stage=None,
               cache: StageCache | None = None) -> tuple[dict, dict]:
    """Every pass of ``stages`` on one piece (the whole cloud), merging the summaries between passes.

    With ``cache`` (:class:`StageCache`), the passes a change of parameters
    does not touch are taken from the last run instead of run again.
    """
    seconds: dict = {}
    groups = passes(stages)
    first = 0
    if cache is not None:
        prints = _fingerprints(groups, ctx)
        begun = {**state, **{("summary", k): v for k, v in ctx.summaries.items()}}
        if cache.start is None or cache.start.keys() != begun.keys() or \
                not all(_same(cache.start[k], begun[k]) for k in begun):
            cache.start, cache.marks = begun, []
        first = next((g for g, fp in enumerate(prints) if g >= len(cache.marks) or cache.marks[g][0] != fp),
                     len(groups))
        if first == len(groups) and len(cache.marks) > len(groups):
            cache.ran = []
            ctx.summaries.clear()
            ctx.summaries.update(cache.marks[-1][2])
            return dict(cache.marks[-1][1]), seconds
        first = min(first, len(cache.marks) - 1) if cache.marks else 0  # the last start the cache reached
        if first:
            state = dict(cache.marks[first][1])
            ctx.summaries.clear()
            ctx.summaries.update(cache.marks[first][2])
        cache.ran = [s.name for grp in groups[first:] for s in grp]
    for g in range(first, len(groups)):
        group = groups[g]
        if cache is not None:
            del cache.marks[g:]
            cache.marks.append((prints[g], dict(state), dict(ctx.summaries)))
        if group[0].cloud:
            run_cloud(group, state, ctx, on_stage=on_stage, seconds=seconds)
        else:
            later = live_keys([s for grp in groups[g + 1:] for s in grp], keep)
            state, parts = run_pass(group, state, ctx, keep=later, on_stage=on_stage, seconds=seconds)
            merge_summaries([parts], ctx)
    if cache is not None:
        cache.marks.append((None, dict(state), dict(ctx.summaries)))
    return state, seconds


def _whole(points: np.ndarray, **extra) -> dict:
    n = len(points)
    return {"xyz": points, "ids": np.arange(n, dtype=np.int64), "core": np.ones(n, dtype=bool), **extra}


def decisions(ctx: Context) -> dict:
    """What the rules took from the data, in words (:attr:`DetectionInfo.decisions`)."""
    s = ctx.summaries
    out = {}
    r, spacing = s["radius"], s["spacing"]
    scale = s.get("radius_scale")
    if scale is not None and np.isfinite(scale.noise):
        out["noise"] = (f"quadric residual {scale.noise:.4f} r: radius x{scale.factor:.2f}; noise sigma "
                        f"{scale.sigma:.4g} ({scale.sigma / spacing:.2f} spacings)")
    t = s["threshold"]
    d = t.decision
    if d is not None and np.isfinite(d.xi):
        text = f"xi = {d.xi:.4g} set by the {d.rule}"
        if np.isfinite(d.noise) and d.noise > 0:
            text += f", {d.sigmas:.1f} sigma of the noise"
        if t.is_length and ctx.detect.method == "wcp":
            angle = d.crease_angle(r)
            text += (f": creases turning {angle:.0f} deg or more reach it" if np.isfinite(angle)
                     else ": no crease's apex reaches it")
        if np.isfinite(d.weak) and d.weak < d.xi:
            text += f"; lines run on along them down to {d.weak:.4g}"
            if t.is_length and ctx.detect.method == "wcp":
                weak_angle = d.crease_angle(r, d.weak)
                if np.isfinite(weak_angle):
                    text += f" ({weak_angle:.0f} deg)"
        out["threshold"] = text
    out["orientation"] = s["orientation"].rule
    return out


def detection_info(ctx: Context, params: DetectParams, seconds: dict, **extra) -> DetectionInfo:
    """The typed figures of a detection from the merged summaries."""
    s = ctx.summaries
    nc, orient, scales = s["neighbor_counts"], s["orientation"], s["scales"]
    scale = s.get("radius_scale")
    noise = None if scale is None or not np.isfinite(scale.noise) else float(scale.noise)
    iso = s["isolation"]
    return DetectionInfo(params=params, mean_spacing=s["spacing"], mean_neighbors=nc.mean_neighbors,
                         removed=dict(s["removed"]) if params.isolate != "off" or params.crop else {},
                         ground=iso.ground,
                         noise=noise, radius_scale=1.0 if scale is None else float(scale.factor),
                         merged_duplicates=len(nc.gone), truncated_neighborhoods=nc.truncated,
                         orientation=orient.rule, components=orient.components,
                         undefined_normals=s["undefined_normals"], mu_r=scales.get("mu_r"), decisions=decisions(ctx),
                         mu_theta=scales.get("mu_theta"), score_units=s["threshold"].score_units, seconds=seconds,
                         **extra)


def detect_points(points: np.ndarray, params: DetectParams = DetectParams(), *, input_normals: np.ndarray | None = None,
                  viewpoint: np.ndarray | None = None, offset: np.ndarray | None = None,
                  on_stage=None, cache: StageCache | None = None) -> Detection:
    """Label the feature points of a cloud (docs/method.md steps 1-7): the detection stages in memory.

    The stages run on the points in :func:`~stoneline.method.neighbors.spatial_order`; the results are
    returned in the order given.  Exact duplicates are merged: the method
    runs on the first copy of each, and every copy gets its result
    (``used`` marks the copies kept; ``info.merged_duplicates`` counts the others).
    Unless ``params.isolate`` is "off" ("auto" counts as on here), the
    points that are not the object (:mod:`~stoneline.method.isolate`) are
    removed first: label 4, score and normal NaN, not ``used``.

    Parameters
    ----------
    points : (n, 3) float64 ndarray
        Local (offset-free) coordinates, all finite.
    params : DetectParams
    input_normals : (n, 3) float ndarray, optional
        Used as they are when ``params.use_normals``.
    viewpoint : (3,) float ndarray, optional
        Sensor position; normals are oriented toward it.
    offset : (3,) float ndarray, optional
        Added to ``points`` gives the file's coordinates (``params.crop`` is in them).
    on_stage : callable, optional
        Called with each stage's name when it starts.
    cache : StageCache, optional
        Kept between calls on the same points: the stages a change of
        ``params`` does not touch are not run again (:func:`run_stages`).

    Returns
    -------
    Detection
    """
    n = len(points)
    if n < 4:
        raise InvalidInputError(f"cloud has {n} points; at least 4 are needed")
    check_extent(*neighbors.bounds(points))
    points = np.asarray(points, dtype=np.float64)
    if params.radius is not None:
        radius, scale = params.radius, None
    elif cache is not None:  # what the radius depends on: the points, neighbors and the noise rule
        key = ("radius", hashlib.sha1(np.ascontiguousarray(points).tobytes()).hexdigest(), params.neighbors,
               params.noise_tolerance, params.noise_floor > 0)
        radius, scale = cache.remembered(key, lambda: cloud_radius(points, params))
    else:
        radius, scale = cloud_radius(points, params)
    ctx = Context(detect=params, lines=LineParams(), radius=radius, scale=scale, viewpoint=viewpoint,
                  offset=None if offset is None else np.asarray(offset, dtype=np.float64), summaries={})
    state = _whole(points, input_normals=input_normals)
    state, seconds = run_stages(DETECT_STAGES, state, ctx, keep=DETECT_OUTPUTS, on_stage=on_stage, cache=cache)
    # back to the input's order; a merged copy gets the result of the copy kept
    ids = state["ids"]
    nc = ctx.summaries["neighbor_counts"]
    labels = np.zeros(n, np.uint8)
    band = np.zeros(n, np.uint8)
    score = np.empty(n)
    nrm = np.empty((n, 3))
    local = np.empty(n, dtype=state["local"].dtype)
    used = None
    for out, key in ((labels, "labels"), (band, "band"), (score, "score"), (nrm, "normals"), (local, "local")):
        out[ids] = state[key]
        out[nc.gone] = out[nc.kept]
    removed = state["removed"]
    if len(removed):
        labels[removed] = REMOVED
        score[removed] = np.nan
        nrm[removed] = np.nan
        local[removed] = np.nan
    if len(nc.gone) or len(removed):
        used = np.zeros(n, dtype=bool)
        used[ids] = True
    return Detection(labels=labels, score=score, normals=nrm, radius=ctx.summaries["radius"],
                     threshold=ctx.summaries["threshold"].xi, info=detection_info(ctx, params, seconds),
                     used=used, local_spacing=local, band=band)


def detect_cloud(cloud: PointCloud, params: DetectParams = DetectParams(), *, on_stage=None,
                 cache: StageCache | None = None) -> Detection:
    """:func:`detect_points` on a cloud, dropping non-finite points and merging exact duplicates.

    The result stays aligned with the cloud: dropped points get label 0,
    score and normal NaN (their count is ``info.dropped_nonfinite``);
    every copy of a duplicated point gets the result of its first copy.
    """
    xyz = cloud.xyz
    finite = np.flatnonzero(np.isfinite(xyz).all(axis=1))
    n_bad = len(xyz) - len(finite)
    if n_bad and not len(finite):
        raise InvalidInputError(f"no point has finite coordinates (all {n_bad} are NaN or infinite)")
    if params.isolate == "auto":  # a mesh (or its samples) is clean: only scans are isolated
        params = replace(params, isolate="off" if from_mesh(cloud) else "on")
    normals = cloud.normals
    sel = finite if n_bad else slice(None)
    det = detect_points(xyz[sel], params, input_normals=None if normals is None else normals[sel],
                        viewpoint=cloud.viewpoint, offset=cloud.offset, on_stage=on_stage, cache=cache)
    det.info.dropped_nonfinite = int(n_bad)
    if not n_bad:
        return det
    n = len(xyz)
    labels = np.zeros(n, np.uint8)
    labels[finite] = det.labels
    band = np.zeros(n, np.uint8)
    band[finite] = det.labels if det.band is None else det.band
    score = np.full(n, np.nan)
    score[finite] = det.score
    nrm = np.full((n, 3), np.nan)
    nrm[finite] = det.normals
    local = np.full(n, np.nan, dtype=np.float32)
    local[finite] = det.local_spacing
    used = np.zeros(n, dtype=bool)
    used[finite] = True if det.used is None else det.used
    return replace(det, labels=labels, score=score, normals=nrm, used=used, local_spacing=local, band=band)


def lines_info(ctx: Context, params: LineParams, junctions: int, seconds: dict, **extra) -> LinesInfo:
    """The typed figures of the line stages from the merged summaries."""
    s = ctx.summaries
    R = params.growth_n * s["spacing"]
    sparse = {k: len(v) for k, v in s["sparse"].items()}
    return LinesInfo(params=params, refine_radius=params.refine_radius * s["radius"], voxel=params.voxel * s["spacing"],
                     growth_radius={LABEL_NAMES[k]: R for k, c in sparse.items() if c >= 2},
                     sparse_points={LABEL_NAMES[k]: int(c) for k, c in sparse.items()},
                     refine_truncated=s["refine_truncated"], junctions=junctions, seconds=seconds, **extra)


def lines_from_detection(points: np.ndarray, labels: np.ndarray, radius: float, spacing: float,
                         params: LineParams = LineParams(), *, on_stage=None,
                         cache: StageCache | None = None) -> Lines:
    """Feature lines from labelled points (docs/method.md steps 8-11): the line stages in memory.

    Parameters
    ----------
    points : (n, 3) float64 ndarray
        Local coordinates.
    labels : (n,) uint8 ndarray
        The points the lines grow from (the detection's band, or its labels).
    radius : float
        Detection radius r.
    spacing : float
        Mean point spacing of the cloud.
    params : LineParams
    on_stage : callable, optional
        Called with each stage's name when it starts.
    cache : StageCache, optional
        As for :func:`detect_points`.

    Returns
    -------
    Lines
    """
    points = np.asarray(points, dtype=np.float64)
    labels = np.asarray(labels)
    if points.ndim != 2 or points.shape[1:] != (3,) or labels.shape != (len(points),):
        raise InvalidParameterError(f"lines_from_detection: expected (n, 3) points and (n,) labels, "
                                    f"got {points.shape} and {labels.shape}")
    if not np.isfinite(points).all():
        raise InvalidParameterError("lines_from_detection: points must be finite")
    for name, v in (("radius", radius), ("spacing", spacing)):
        if not (np.isfinite(v) and v > 0):
            raise InvalidParameterError(f"lines_from_detection: {name} must be > 0, got {v!r}")
    ctx = Context(detect=DetectParams(), lines=params, radius=radius,
                  summaries={"radius": float(radius), "spacing": float(spacing)})
    state, seconds = run_stages(LINE_STAGES, _whole(points, band=labels, radius=float(radius)), ctx,
                                keep=("polylines", "junctions"), on_stage=on_stage, cache=cache)
    return Lines(polylines=state["polylines"], info=lines_info(ctx, params, state["junctions"], seconds))


def from_mesh(cloud: PointCloud) -> bool:
    """A mesh, or points sampled on one (``--sample`` keeps the face of each point)."""
    return (cloud.faces is not None and len(cloud.faces) > 0) or "face_index" in cloud.fields


@dataclass
class DrawCache:
    """The stage caches of :func:`draw_cloud` on one cloud: its detection's and its lines'."""

    detect: StageCache = field(default_factory=StageCache)
    lines: StageCache = field(default_factory=StageCache)

    @property
    def ran(self) -> list:
        """The stages the last run ran (the rest came from the cache)."""
        return self.detect.ran + self.lines.ran


def draw_cloud(cloud: PointCloud, detect_params: DetectParams = DetectParams(),
               line_params: LineParams = LineParams(), *, on_stage=None, cache: DrawCache | None = None) -> Result:
    """The whole method on a cloud in memory: :func:`detect_cloud`, then :func:`lines_from_detection`.

    ``cache`` (:class:`DrawCache`), kept between calls on the same cloud,
    runs again only the stages a change of parameters touches.
    """
    det = detect_cloud(cloud, detect_params, on_stage=on_stage, cache=None if cache is None else cache.detect)
    used = det.used if det.used is not None else slice(None)
    xyz, labels = cloud.xyz[used], det.labels[used]
    band = labels if det.band is None else det.band[used]
    lines = lines_from_detection(xyz, band, det.radius, det.info.mean_spacing, line_params, on_stage=on_stage,
                                 cache=None if cache is None else cache.lines)
    points = DrawPoints(xyz=xyz, normals=det.normals[used], labels=labels, local_spacing=det.local_spacing[used],
                        mean_spacing=det.info.mean_spacing, offset=np.asarray(cloud.offset, dtype=np.float64),
                        colors=None if cloud.colors is None else cloud.colors[used], from_mesh=from_mesh(cloud))
    return Result(detection=det, lines=lines, points=points, count=len(cloud))
