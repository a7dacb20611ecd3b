"""Stages 2 to 7: normals and their orientation, roughness, the score and its threshold, boundaries, labels."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from stoneline.errors import InvalidInputError
from stoneline.labels import BOUNDARY, NONE, RIDGE
from stoneline.method import boundary, normals, orientation, rays, threshold
from stoneline.method.framework import Context, Summary
from stoneline.method.params import DetectParams
from stoneline.method.score import wcp
from stoneline.method.stages.points import RadiusScale

# ---------------------------------------------------------------- 2. normals


def unoriented_normals(points: np.ndarray, nbh, params: DetectParams, input_normals=None):
    """PCA normals, neighbourhood centroids and surface variation; the file's normals instead with ``use_normals``.

    The surface variation is lambda_0 / (lambda_0 + lambda_1 + lambda_2) of the neighbourhood
    (0 on a plane, 1/3 on a scatter).
    """
    nrm, centroids, evals = normals.pca_normals(points, nbh.idx, nbh.counts)
    with np.errstate(invalid="ignore", divide="ignore"):
        variation = evals[:, 0] / evals.sum(axis=1)
    if params.use_normals:
        if input_normals is None:
            raise InvalidInputError("use_normals was given but the input carries no normals", params=("use_normals",))
        length = np.linalg.norm(input_normals, axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            nrm = np.where(length > 0, input_normals / length, np.nan)
    return nrm, centroids, variation


#: The orientation allows for noise from this many radii of ``neighbors`` (about 0.65 spacings) up: a
#: sheet 2-3 spacings thick fakes 0.36 spacings (neighbors.noise_levels), and allowing for that much
#: would read a fifth of the edges across it as along it.
NOISE_GATE = 0.15


def noise_sigma(radius: float, scale: RadiusScale | None) -> float:
    """The cloud's noise sigma as a length, for the orientation; 0 below NOISE_GATE or not measured."""
    if scale is None or not np.isfinite(scale.sigma) or scale.sigma < NOISE_GATE * radius / scale.factor:
        return 0.0
    return float(scale.sigma)


def _normals(state: dict, ctx: Context) -> dict:
    """PCA normals (Eq. 2), oriented by one spanning tree over the piece (docs/method.md step 2).

    The ray votes (:mod:`~stoneline.method.rays`), cast on the unoriented
    normals, link each patch they decide to the outside inside the tree
    (``orient_normals``'s ``side``), and are summed per component for the
    merge.
    """
    p = ctx.detect
    nrm, centroids, variation = unoriented_normals(state["xyz"], state["nbh"], p, state.get("input_normals"))
    comp, n_comp, votes, facing = None, None, {}, {}
    if not p.use_normals:
        occ = ctx.summaries.get("occupancy") if ctx.summaries else None
        side = voter = None
        if occ is not None and ctx.viewpoint is None and not occ.empty:
            # the voters: points of a surface (a shrub's leaves, joined to the object, scatter)
            voter = rays.voters(state["xyz"], state["radius"]) & state["core"] & (variation < rays.MAX_VARIATION)
            side = rays.ray_votes(state["xyz"], nrm, occ, voter)
        given = nrm
        nrm, n_comp, comp = normals.orient_normals(state["xyz"], nrm, state["nbh"].idx, direction=p.toward,
                                                   viewpoint=ctx.viewpoint, return_components=True,
                                                   noise=noise_sigma(state["radius"], state["radius_scale"]),
                                                   side=side)
        if side is not None:
            turned = np.einsum("ij,ij->i", given, nrm) < 0  # the votes as the oriented normals face
            votes = rays.component_votes(np.where(turned, -side, side).astype(np.int8), comp, voter)
        # the owned points' facing per component, for the merge
        face = normals.facing(state["xyz"], nrm, state["nbh"].idx, direction=p.toward, viewpoint=ctx.viewpoint)
        facing = orientation.component_facing(face, comp, state["core"])
    return {"normals": nrm, "centroids": centroids, "components": comp, "n_components": n_comp,
            "ray_votes": votes, "facing": facing}


@dataclass(frozen=True)
class Orientation:
    """The merged orientation: its rule, the cloud's components, and per piece the component flips."""

    rule: str
    components: int | None
    flips: tuple


def _orientation_rule(ctx: Context) -> str:
    if ctx.detect.use_normals:
        return "input normals"
    if ctx.viewpoint is not None:
        return "viewpoint"
    return f"seed toward {tuple(float(v) for v in ctx.detect.toward)}"


def _orientation_part(state: dict, ctx: Context):
    if ctx.piece.whole or ctx.detect.use_normals:
        return orientation.OrientationPart(components=state["n_components"] or 0, rays=state.get("ray_votes") or {},
                                           facing=state.get("facing") or {})
    part = orientation.orientation_part(state["xyz"], state["normals"], state["components"], state["core"],
                                        state["ids"], ctx.piece.lo, ctx.piece.hi, state["radius"],
                                        ctx.viewpoint)
    return replace(part, rays=state.get("ray_votes") or {}, facing=state.get("facing") or {})


def _orientation_merge(parts: list, ctx: Context) -> Orientation:
    rule = _orientation_rule(ctx)
    if ctx.detect.use_normals:
        return Orientation(rule, None, tuple({} for _ in parts))
    report: dict = {}
    if len(parts) == 1 and not len(parts[0].ids):  # one piece: oriented as a whole already, but for the rays
        flips, n_comp = orientation.ray_flips(parts[0], report), parts[0].components
    else:
        flips, n_comp = orientation.solve_orientation(parts, report=report)
    if report.get("faced"):
        rule += f"; {report['faced']} of {n_comp} components face it as seen from one side"
    if report.get("decided"):
        rule += f"; ray votes decided {report['decided']} of {n_comp} components, turned {report['turned']}"
    return Orientation(rule, n_comp, tuple(flips))


def _undefined_part(state: dict, ctx: Context) -> int:
    return int(np.count_nonzero(state["core"] & ~np.isfinite(state["normals"][:, 0])))


ORIENTATION = Summary("orientation", ("xyz", "normals", "components", "core", "ids", "radius", "ray_votes",
                                     "facing"),
                      _orientation_part, _orientation_merge, lambda ctx: orientation.OrientationPart(components=0))
UNDEFINED_NORMALS = Summary("undefined_normals", ("normals", "core"), _undefined_part, lambda parts, ctx: sum(parts),
                            lambda ctx: 0)


# ---------------------------------------------------------------- 3. roughness and weight scales


def roughness_terms(points, nrm, centroids, nbh, params: DetectParams) -> dict:
    """Per-point terms whose cloud means set the weights' scales (Eqs. 5, 7, 10).

    "robust": R; "paper": R, r and theta; "none" and the baselines: nothing.
    """
    if params.method != "wcp" or params.weights == "none":
        return {}
    R = wcp.roughness(points, nrm, centroids)  # Eq. (5)
    if params.weights == "robust":
        return {"R": R}
    r, theta = wcp.neighborhood_stats(points, nrm, R, nbh.idx, nbh.counts)
    return {"R": R, "r": r, "theta": theta}


def weight_scales(params: DetectParams, means: dict) -> dict:
    """mu_r (and mu_theta) from the cloud means of :func:`roughness_terms`."""
    tiny = np.finfo(float).tiny
    if params.method != "wcp" or params.weights == "none":
        return {}
    if params.weights == "robust":
        return {"mu_r": params.mu_r if params.mu_r is not None else means["R"]}
    r_bar, theta_bar = means["r"], means["theta"]
    mu_r = params.mu_r if params.mu_r is not None else r_bar
    # balance rule of "Parameter sensitivity analysis": r_bar/mu_r = theta_bar/mu_theta
    mu_theta = params.mu_theta if params.mu_theta is not None else theta_bar * mu_r / max(r_bar, tiny)
    return {"mu_r": mu_r, "mu_theta": mu_theta}


def _roughness(state: dict, ctx: Context) -> dict:
    return {"terms": roughness_terms(state["xyz"], state["normals"], state["centroids"], state["nbh"], ctx.detect)}


def _scales_part(state: dict, ctx: Context) -> dict:
    core = state["core"]
    return {k: (float(np.nansum(v[core])), int(np.count_nonzero(np.isfinite(v[core]))))
            for k, v in state["terms"].items()}


def _scales_merge(parts: list, ctx: Context) -> dict:
    sums: dict = {}
    for part in parts:
        for k, (v, c) in part.items():
            a = sums.setdefault(k, [0.0, 0])
            a[0] += v
            a[1] += c
    return weight_scales(ctx.detect, {k: (v / c if c else float("nan")) for k, (v, c) in sums.items()})


SCALES = Summary("scales", ("terms", "core"), _scales_part, _scales_merge, lambda ctx: {})


# ---------------------------------------------------------------- 4. score


def _baseline_score(points, nrm, nbh, params: DetectParams):
    """A comparison method's score, signed like s_i; whether it is a length; the plain centroid depth.

    The plain centroid projection (Eq. 3 unweighted) gives the sign of an
    unsigned score, and, for a unit-free score, the depth that the
    threshold's angle floor (``min_angle``) is applied to: every method then
    leaves a flat surface unlabelled, as the main method does.
    """
    from stoneline.method import score as scores

    mod = scores.get(params.method)
    score = np.asarray(mod.score(points, nrm, nbh.idx, nbh.counts, nbh.radius), dtype=np.float64)
    plain = None
    if not mod.SIGNED or not mod.LENGTH_UNITS:
        plain = wcp.weighted_projection(points, nrm, np.zeros(len(points)), nbh.idx, nbh.counts)
    if not mod.SIGNED:  # a magnitude: the sign (ridge / valley) of the plain centroid projection
        score = np.abs(score) * np.where(plain > 0, 1.0, -1.0)
    return score, bool(mod.LENGTH_UNITS), (None if mod.LENGTH_UNITS else plain)


def feature_score(points, nrm, nbh, terms: dict, scales: dict, params: DetectParams):
    """Signed score s_i (Eq. 12, or a comparison method's), whether it is a length, the plain depth or None."""
    if params.method != "wcp":
        return _baseline_score(points, nrm, nbh, params)
    tiny = np.finfo(float).tiny
    if params.weights == "none":
        log_w = np.zeros(len(points))
    elif params.weights == "robust":
        log_w = -terms["R"] / max(scales["mu_r"], tiny)  # log of Eq. (6) on R_j, up to a constant
    else:
        log_w = wcp.log_weights(terms["r"], terms["theta"], scales["mu_r"], max(scales["mu_theta"], tiny))
    return wcp.weighted_projection(points, nrm, log_w, nbh.idx, nbh.counts), True, None


def _flipped(nrm: np.ndarray, comp, flips: dict) -> np.ndarray:
    """The normals with each component's flip of the merged orientation applied."""
    if not flips:
        return nrm
    lut = np.ones(int(comp.max()) + 1 if len(comp) else 0)
    for c, f in flips.items():
        lut[c] = f
    sign = np.ones(len(comp))
    sign[comp >= 0] = lut[comp[comp >= 0]]
    return nrm * sign[:, None]


def _score(state: dict, ctx: Context) -> dict:
    """The weighted centroid projection s_i = (c_i^w - p_i) . n_i (Eqs. 6-12, docs/method.md steps 5-6)."""
    nrm = _flipped(state["normals"], state["components"], ctx.summary("orientation").flips[ctx.piece.index])
    score, is_length, depth = feature_score(state["xyz"], nrm, state["nbh"], state["terms"], ctx.summary("scales"),
                                            ctx.detect)
    units = None if ctx.detect.method == "wcp" else ("length" if is_length else "ratio")
    return {"normals": nrm, "score": score, "depth": depth, "is_length": is_length, "score_units": units}


@dataclass(frozen=True)
class Threshold:
    """The merged threshold xi, what set it, whether the score is a length, and its units (comparison methods)."""

    xi: float
    is_length: bool
    score_units: str | None
    decision: threshold.Decision | None = None


def _threshold_part(state: dict, ctx: Context):
    stats = threshold.score_stats(state["score"][state["core"]], ctx.detect.percentile, whole=ctx.piece.whole)
    return stats, state["is_length"], state["score_units"]


def _threshold_merge(parts: list, ctx: Context) -> Threshold:
    stats = threshold.merge_stats([p[0] for p in parts])
    is_length = next((p[1] for p in parts if p[1] is not None), True)
    units = next((p[2] for p in parts if p[2] is not None), None)
    p = ctx.detect
    floor = threshold.crease_depth(p.min_angle, ctx.summary("radius")) if is_length else 0.0  # a depth
    scale = ctx.summaries.get("radius_scale")
    noise = scale.sigma if is_length and scale is not None else float("nan")  # the floor is a length
    sigma = p.sigma if p.sigma is not None or is_length else threshold.UNIT_FREE_SIGMA
    decision = threshold.decide(stats, percentile=p.percentile, sigma=sigma, floor=floor, contrast=p.min_contrast,
                                noise_floor=p.noise_floor, noise=noise, band_share=p.band_share)
    return Threshold(decision.xi, bool(is_length), units, decision)


THRESHOLD = Summary("threshold", ("score", "core", "is_length", "score_units"), _threshold_part, _threshold_merge,
                    lambda ctx: (threshold.score_stats(np.zeros(0), whole=False), None, None))


# ---------------------------------------------------------------- 5. boundary and labels


def _boundary(state: dict, ctx: Context) -> dict:
    """The boundary test (docs/method.md step 7) within 1.5 r: robust, or the angle criterion alone."""
    nbh, p = state["nbh"], ctx.detect
    if p.boundary_test == "angle":
        gap = boundary.max_angle_gap(state["xyz"], state["normals"], nbh.idx, nbh.counts_reach)
        mask = boundary.boundary_mask(gap, p.boundary_angle)
        return {"boundary": mask, "boundary_band": mask, "rim": None}
    mask, band = boundary.robust_boundary(state["xyz"], state["normals"], nbh.idx, nbh.counts_reach, p.boundary_angle)
    # the rims of thin parts: border points with the far face in their neighbourhood are creases
    rim = band & (boundary.other_sheet(state["normals"], nbh.idx, nbh.counts) >= boundary.RIM_SUPPORT)
    return {"boundary": mask & ~rim, "boundary_band": band & ~rim, "rim": rim}


def _boundary_reach(ctx: Context, r: float) -> float:
    # the angle criterion reads the points within 1.5 r: inside the 2 r the stages before it read; the
    # robust test also reads its neighbours' evidence (within 1.5 r), each from the points within 1.5 r
    # of it: 3 r in all; its band the robust test of the neighbours within 1.5 r: 4.5 r, 2.5 r beyond 2 r
    return 2.5 * r if ctx.detect.boundary_test == "robust" else 0.0


def final_labels(score, depth, is_boundary, xi: float, radius: float, params: DetectParams, nbh=None,
                 *, band: bool = False, weak: float | None = None, boundary_band=None, rim=None):
    """Ridge / valley near the maxima above xi (the floor on the plain depth for unit-free scores), then boundary.

    ``nbh`` (the neighbourhoods within r) is needed when ``params.nms`` > 0
    or ``band``.  With ``band``, also return the band the lines grow from:
    the labels, every other point with |s| > ``weak`` (default xi) beside a
    label of its kind (hysteresis, :func:`threshold.band_labels`), and the
    rest of ``boundary_band`` (default ``is_boundary``) as boundary.  The
    suppression keeps the crest of a crease, which on an unevenly sampled
    edge leaves gaps along it (one point in four on a randomly sampled
    cube's edges); refinement
    pulls the whole band onto the crest anyway, so the lines stay whole.
    ``rim``: the rims of thin parts (border points facing the far face),
    ridges where the score did not already label them.
    """
    def finish(labels, border):
        if depth is not None:  # a unit-free score: the same floor, on the plain centroid depth
            with np.errstate(invalid="ignore"):
                labels[~(np.abs(depth) >= threshold.crease_depth(params.min_angle, radius))] = NONE
        if rim is not None:
            labels[rim & (labels == NONE)] = RIDGE
        # a crease point stays a crease point; the rest of the border is boundary
        labels[border & (labels == NONE)] = BOUNDARY
        return labels

    labels = threshold.labels_above(score, xi) if params.nms <= 0 else \
        threshold.labels_near_maxima(score, xi, nbh.idx, nbh.counts, params.nms)
    if not band:
        return finish(labels, is_boundary)
    grow = threshold.band_labels(score, labels, xi if weak is None else weak, nbh.idx, nbh.counts)
    return finish(labels, is_boundary), finish(grow, is_boundary if boundary_band is None else boundary_band)


def _labels(state: dict, ctx: Context) -> dict:
    """Ridge / valley / boundary labels (Eqs. 15-16), and the band the lines grow from."""
    t = ctx.summary("threshold")
    labels, band = final_labels(state["score"], state["depth"], state["boundary"], t.xi, state["radius"], ctx.detect,
                                state["nbh"], band=True, weak=t.decision.weak if t.decision else None,
                                boundary_band=state["boundary_band"], rim=state.get("rim"))
    return {"labels": labels, "band": band}
