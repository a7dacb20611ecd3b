"""The declared stage list: what each stage needs is there before it, the passes, the halo (stoneline.method.stages)."""

from __future__ import annotations

import numpy as np
import pytest

from stoneline.errors import InvalidParameterError
from stoneline.method.params import DetectParams, LineParams
from stoneline.method.run import run_stages
from stoneline.method.stages import DETECT_STAGES, LINE_STAGES, STAGES, Context, Stage, halo_width, passes

#: What a runner puts in a piece's state before the first stage.
START = {"xyz", "ids", "core", "colors", "input_normals"}


def test_every_requirement_is_provided_before_it_is_read():
    have, fed = set(START), set()
    for s in STAGES:
        assert set(s.requires) <= have, (s.name, set(s.requires) - have)
        assert set(s.needs) <= fed, (s.name, set(s.needs) - fed)
        for f in s.feeds:
            assert set(f.requires) <= have | set(s.provides), (f.name, set(f.requires) - have - set(s.provides))
        have |= set(s.provides)
        fed |= {f.name for f in s.feeds} | ({n for n in s.provides} if s.cloud else set())


def test_summary_names_are_unique_and_the_lists_partition_the_method():
    names = [f.name for s in STAGES for f in s.feeds]
    assert len(names) == len(set(names))
    assert DETECT_STAGES + LINE_STAGES == STAGES
    assert DETECT_STAGES[-1].name == "labels"


def test_passes_cut_where_a_summary_is_needed():
    assert [[s.name for s in p] for p in passes(STAGES)] == [
        ["voxels"], ["isolate", "neighbors", "normals", "roughness"], ["score", "boundary"],
        ["labels", "refine", "sparse"], ["grow", "join"]]
    # detection alone: no cloud pass
    assert [[s.name for s in p] for p in passes(DETECT_STAGES)][-1] == ["labels"]


@pytest.mark.parametrize("lines, expected", [
    # neighbours and score each read r, the labels 2 r (the band's neighbours' suppression); the robust
    # boundary and its band 2.5 r
    (LineParams(), 6.5 + 4 + 1),
    (LineParams(growth_n=8.0), 6.5 + 4 + 1),  # the lines grow on the whole cloud's sparse points
    (LineParams(refine_radius=4.0), 6.5 + 8 + 1),
    (LineParams(voxel=2.0), 6.5 + 4 + 2),
])
def test_halo_is_the_sum_of_the_reaches(lines, expected):
    ctx = Context(detect=DetectParams(), lines=lines)
    assert halo_width(STAGES, ctx, 0.5) == pytest.approx(expected * 0.5)


def test_a_stage_without_its_input_is_refused_naming_it():
    bad = (Stage("lonely", ("nothing",), ("x",), lambda state, ctx: {"x": 1}),)
    ctx = Context(detect=DetectParams(), lines=LineParams(), summaries={})
    with pytest.raises(InvalidParameterError, match="stage lonely needs nothing"):
        run_stages(bad, {"xyz": np.zeros((4, 3))}, ctx)


def test_dead_state_is_dropped_between_stages(rng):
    """After the detection, only what the caller keeps is left (the neighbourhoods are gone)."""
    from stoneline.method.run import DETECT_OUTPUTS

    pts = rng.random((3000, 3)) * [1, 1, 0.01]
    ctx = Context(detect=DetectParams(), lines=LineParams(), summaries={})
    n = len(pts)
    state = {"xyz": pts, "ids": np.arange(n), "core": np.ones(n, bool)}
    state, seconds = run_stages(DETECT_STAGES, state, ctx, keep=DETECT_OUTPUTS)
    assert set(state) == set(DETECT_OUTPUTS)
    assert list(seconds) == [s.name for s in DETECT_STAGES]
    assert {"radius", "spacing", "orientation", "scales", "threshold"} <= set(ctx.summaries)


def test_every_parameter_is_read_by_a_declared_stage():
    """The stages' ``params`` name real fields, and every field of the method's parameters has a stage."""
    from dataclasses import fields

    known = {f.name for f in fields(DetectParams)} | {f.name for f in fields(LineParams)}
    declared = {p for s in STAGES for p in s.params}
    assert declared <= known, declared - known
    assert known - declared == set(), known - declared


@pytest.mark.parametrize("field, first", [("voxel", "sparse"), ("tau", "grow"), ("percentile", "score"),
                                          ("boundary_angle", "boundary"), ("boundary_test", "boundary"),
                                          ("neighbors", "voxels"), ("isolate", "voxels")])
def test_a_parameter_names_the_first_stage_it_changes(field, first):
    assert next(s.name for s in STAGES if field in s.params) == first
