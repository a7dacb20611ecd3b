"""The paper's comparison (Tables 1–2, Figs. 7–8 and 18–19) on any data with truth.

``stoneline benchmark`` runs every method of :data:`stoneline.method.score.METHODS`
on every file with a ground truth and reports precision, recall, F1,
ridge/valley agreement and the seconds of the detection stage; optionally the
F1 under Gaussian noise and downsampling (robustness) and under parameter
sweeps of the main method (sensitivity).  The functions here run, tabulate and
write the files (:func:`write_results`); the CLI parses and checks the options.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from stoneline.cloud import PointCloud
from stoneline.errors import InvalidInputError, InvalidParameterError
from stoneline.evaluate import crease_scores, truth_labels_from_mesh
from stoneline.evaluate.truth import cloud_truth
from stoneline.method.params import DetectParams
from stoneline.method.run import detect_cloud
from stoneline.method.threshold import UNIT_FREE_SIGMA

#: Files ``benchmark`` always writes into its output directory (plus one PNG per file).
BENCHMARK_FILES = ("benchmark.md", "results.csv", "results.json")

#: The columns of results.csv.
CSV_COLUMNS = ("file", "method", "precision", "recall", "f1", "kind_agreement", "seconds", "n_points", "n_pred",
               "n_true")

#: Parameters the sensitivity sweep may vary (DetectParams fields), with the paper's values.
SWEEPS = {
    "neighbors": (8, 12, 16, 20),  # Fig. 7
    "mu_r": (1e-1, 1e-2, 1e-3, 1e-4, "unit-free"),  # Fig. 8 in the data's units, and our unit-free default
    "percentile": (70.0, 80.0, 90.0),
    "boundary_angle": (60.0, 90.0, 120.0),
}


@dataclass
class Case:
    """One benchmark input: a cloud and its per-point truth."""

    name: str
    cloud: PointCloud
    truth: np.ndarray  # (n,) uint8 labels (1 ridge, 2 valley) or bool feature mask
    source: str = ""


def load_case(path: Path, sample: int = 200_000, seed: int = 0) -> Case:
    """A file with truth: a mesh (sampled; sharp edges are the truth) or a labelled cloud.

    A labelled cloud carries a ``label`` property (1 ridge, 2 valley) or the
    PCEDNet ground-truth colours (sharp = red with no green).
    """
    from stoneline.io import read_cloud, sample_surface

    c = read_cloud(path)
    if c.faces is not None and len(c.faces):
        s = sample_surface(c, sample, seed=seed)
        truth = truth_labels_from_mesh(s.global_xyz(), c.global_xyz(), c.faces)
        return Case(Path(path).stem, s, truth, str(path))
    truth = cloud_truth(c)
    if truth is not None:
        return Case(Path(path).stem, c, truth, str(path))
    raise InvalidInputError(f"{Path(path).name}: no truth (no faces, no 'label' property, no ground-truth colours)")


def default_files() -> list[Path]:
    """../shared/data/gt/*.ply and fandisk, when this is a development checkout that has them."""
    data = Path(__file__).resolve().parents[3] / "shared" / "data"
    files = sorted((data / "gt").glob("*.ply"))
    fandisk = data / "meshes" / "fandisk.obj"
    return files + ([fandisk] if fandisk.exists() else [])


def mean_spacing_of(cloud: PointCloud) -> float:
    from stoneline.method.neighbors import mean_spacing

    return mean_spacing(cloud.xyz)


def run_method(case: Case, params: DetectParams) -> dict:
    """Detection with ``params`` on a case: scores, seconds of the detection stage, labels."""
    t = time.perf_counter()
    det = detect_cloud(case.cloud, params)
    seconds = time.perf_counter() - t
    s = crease_scores(det.labels, case.truth)
    return {"file": case.name, "method": params.method, "precision": s["precision"], "recall": s["recall"],
            "f1": s["f1"], "kind_agreement": s["kind_agreement"], "seconds": seconds,
            "n_points": int(len(case.cloud)), "n_pred": s["n_pred"], "n_true": s["n_true"], "labels": det.labels}


def noisy(case: Case, sigma: float, seed: int = 1) -> Case:
    """The case with isotropic Gaussian noise of standard deviation ``sigma`` (input units)."""
    rng = np.random.default_rng(seed)
    xyz = case.cloud.xyz + rng.normal(0.0, sigma, case.cloud.xyz.shape)
    return Case(case.name, PointCloud(xyz=xyz, offset=case.cloud.offset), case.truth, case.source)


def downsampled(case: Case, ratio: float, seed: int = 2) -> Case:
    """A random ``ratio`` of the points (0 < ratio <= 1), with their truth."""
    if not 0 < ratio <= 1:
        raise InvalidParameterError(f"density ratios must be in (0, 1], got {ratio!r}", params=("density",))
    rng = np.random.default_rng(seed)
    keep = np.sort(rng.choice(len(case.cloud), max(4, int(round(ratio * len(case.cloud)))), replace=False))
    return Case(case.name, PointCloud(xyz=case.cloud.xyz[keep], offset=case.cloud.offset), case.truth[keep],
                case.source)


def parse_noise(text: str) -> list[tuple[str, float, bool]]:
    """``0.5x,1x,3`` → [(label, value, relative)]: ``x`` = a multiple of the mean spacing, else input units."""
    out = []
    for item in str(text).split(","):
        item = item.strip()
        if not item:
            continue
        rel = item.endswith("x")
        try:
            v = float(item[:-1] if rel else item)
        except ValueError:
            raise InvalidParameterError(f"noise: expected numbers like 0.5x (x mean spacing) or 3 (input units), "
                                        f"got {item!r}", params=("noise",)) from None
        if not (np.isfinite(v) and v >= 0):
            raise InvalidParameterError(f"noise levels must be >= 0, got {item!r}", params=("noise",))
        out.append((item, v, rel))
    if not out:
        raise InvalidParameterError("noise: no levels given", params=("noise",))
    return out


def parse_sweep(text: str) -> tuple[str, list]:
    """``neighbors=8,12,16`` → ('neighbors', [8, 12, 16]); a bare name takes the paper's values."""
    name, _, values = str(text).partition("=")
    key = name.strip().replace("-", "_")
    if key not in SWEEPS:
        raise InvalidParameterError(f"sweep: unknown parameter {name!r}; expected one of "
                                    f"{', '.join(k.replace('_', '-') for k in SWEEPS)}", params=("sweep",))
    if not values.strip():
        return key, list(SWEEPS[key])
    try:
        vals = [v.strip() if v.strip() == "unit-free" and key == "mu_r" else int(v) if key == "neighbors" else float(v)
                for v in values.split(",") if v.strip()]
    except ValueError:
        raise InvalidParameterError(f"sweep {name}: expected comma-separated numbers, got {values!r}",
                                    params=("sweep",)) from None
    return key, vals


@dataclass
class Benchmark:
    """All results of one benchmark run."""

    rows: list = field(default_factory=list)  # one dict per (file, method)
    robustness: list = field(default_factory=list)  # (file, method, kind, level, f1)
    sensitivity: list = field(default_factory=list)  # (file, parameter, value, f1)


def comparison_tables(rows: list, methods: list) -> str:
    """Markdown tables laid out like the paper's Table 1 (Pre/Rec/F1) and Table 2 (seconds)."""
    files = list(dict.fromkeys(r["file"] for r in rows))
    by = {(r["file"], r["method"]): r for r in rows}
    head = "| file | " + " | ".join(f"{m} Pre | {m} Rec | {m} F1" for m in methods) + " |"
    lines = ["Table 1 — precision, recall, F1 of crease points", "", head,
             "|---|" + "---|" * (3 * len(methods))]
    for f in files:
        cells = []
        for m in methods:
            r = by.get((f, m))
            cells += ["" if r is None else f"{r[k]:.3f}" for k in ("precision", "recall", "f1")]
        lines.append(f"| {f} | " + " | ".join(cells) + " |")
    means = []
    for m in methods:
        ms = [by[(f, m)] for f in files if (f, m) in by]
        means += [f"{np.mean([r[k] for r in ms]):.3f}" if ms else "" for k in ("precision", "recall", "f1")]
    lines.append("| **mean** | " + " | ".join(means) + " |")
    lines += ["", "Ridge/valley agreement on the true positives (files whose truth has kinds)", "",
              "| file | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
    for f in files:
        vals = [by.get((f, m), {}).get("kind_agreement") for m in methods]
        if all(v is None for v in vals):
            continue
        lines.append(f"| {f} | " + " | ".join("" if v is None else f"{v:.3f}" for v in vals) + " |")
    import os

    lines += ["", f"Table 2 — seconds of the detection stage (this machine, {os.cpu_count()} cores)", "",
              "| file | points | " + " | ".join(methods) + " |", "|---|---|" + "---|" * len(methods)]
    for f in files:
        n = next(r["n_points"] for r in rows if r["file"] == f)
        lines.append(f"| {f} | {n} | " + " | ".join(
            "" if (f, m) not in by else f"{by[(f, m)]['seconds']:.2f}" for m in methods) + " |")
    return "\n".join(lines) + "\n"


def level_table(entries: list, kind: str, methods: list) -> str:
    """Markdown table of F1 per level (robustness), one row per (file, level)."""
    sel = [e for e in entries if e["kind"] == kind]
    if not sel:
        return ""
    keys = list(dict.fromkeys((e["file"], e["level"]) for e in sel))
    by = {(e["file"], e["level"], e["method"]): e["f1"] for e in sel}
    title = {"noise": "F1 under Gaussian noise (σ)", "density": "F1 after random downsampling (ratio kept)"}[kind]
    lines = [title, "", f"| file | {kind} | " + " | ".join(methods) + " |", "|---|---|" + "---|" * len(methods)]
    for f, lv in keys:
        lines.append(f"| {f} | {lv} | " + " | ".join(
            "" if (f, lv, m) not in by else f"{by[(f, lv, m)]:.3f}" for m in methods) + " |")
    return "\n".join(lines) + "\n"


def half_f1_levels(entries: list, methods: list) -> dict:
    """Per (file, method): the first noise level at which F1 falls below half its clean value."""
    out = {}
    sel = [e for e in entries if e["kind"] == "noise"]
    for f in dict.fromkeys(e["file"] for e in sel):
        for m in methods:
            pts = [(e["sigma_spacings"], e["f1"]) for e in sel if e["file"] == f and e["method"] == m]
            if not pts:
                continue
            pts.sort()
            clean = pts[0][1] if pts[0][0] == 0 else None
            if clean is None or not any(s > 0 for s, _ in pts):
                continue
            below = [s for s, v in pts if v < 0.5 * clean]
            out[(f, m)] = below[0] if below else None
    return out


def sensitivity_table(entries: list) -> str:
    if not entries:
        return ""
    lines = ["F1 of the main method per parameter value (the others at their defaults)", "",
             "| file | parameter | value | F1 |", "|---|---|---|---|"]
    for e in entries:
        lines.append(f"| {e['file']} | {e['parameter']} | {e['value']} | {e['f1']:.3f} |")
    return "\n".join(lines) + "\n"


def sweep_params(base: DetectParams, key: str, value) -> DetectParams:
    """``base`` with one parameter set, in the reading where that parameter acts.

    mu_r is the paper's weight scale (Eqs. 6-11): it is swept with the paper's
    weighting.  The percentile is the paper's threshold rule: it is swept
    without the depth floor, which would otherwise hide it on clouds where
    most points are flat.
    """
    if key == "mu_r" and value == "unit-free":
        return replace(base, mu_r=None)  # the default: mu_r relative to the cloud
    if key == "mu_r" and base.weights == "robust":
        return replace(base, weights="paper", mu_r=value)
    if key == "percentile":
        return replace(base, percentile=value, min_angle=0.0)
    return replace(base, **{key: value})


def run_count(cases: list, methods: list, noise: list, density: list, sweeps: list) -> int:
    """How many detection runs :func:`run_all` makes (for a progress bar)."""
    return len(cases) * (len(methods) * (1 + len(noise) + len(density)) + sum(len(v) for _, v in sweeps))


def run_all(cases: list, methods: list, base: DetectParams, *, noise=(), density=(), sweeps=(), on_run=None):
    """Every method on every case, then the robustness and sensitivity runs asked for.

    Parameters
    ----------
    cases : list of Case
    methods : list of str
    base : DetectParams
        Shared parameters; ``method`` is set per run.
    noise : list of (label, value, relative)
        From :func:`parse_noise`; relative values are multiples of the case's mean spacing.
    density : list of float
        Downsampling ratios.
    sweeps : list of (parameter, values)
        From :func:`parse_sweep`; run with the main method.
    on_run : callable, optional
        Called with a description after each run.

    Returns
    -------
    result : Benchmark
    pictures : dict of str to (Case, dict of method to labels)
        The clean labels per case, for the side-by-side pictures.
    """
    def done(text):
        if on_run is not None:
            on_run(text)

    result = Benchmark()
    pictures = {}
    for case in cases:
        labels = {}
        for m in methods:
            row = run_method(case, replace(base, method=m))
            labels[m] = row.pop("labels")
            result.rows.append(row)
            done(f"{case.name} {m}")
        pictures[case.name] = (case, labels)
        spacing = mean_spacing_of(case.cloud) if noise else None
        for label, v, rel in noise:
            sigma = v * spacing if rel else v
            shaken = noisy(case, sigma) if sigma > 0 else case
            for m in methods:
                r = run_method(shaken, replace(base, method=m))
                result.robustness.append({"file": case.name, "method": m, "kind": "noise", "level": label,
                                          "sigma": sigma, "sigma_spacings": sigma / spacing, "f1": r["f1"]})
                done(f"{case.name} noise {label} {m}")
        for ratio in density:
            small = downsampled(case, ratio)
            for m in methods:
                r = run_method(small, replace(base, method=m))
                result.robustness.append({"file": case.name, "method": m, "kind": "density", "level": f"{ratio:g}",
                                          "ratio": ratio, "f1": r["f1"]})
                done(f"{case.name} density {ratio:g} {m}")
        for key, values in sweeps:
            for v in values:
                r = run_method(case, sweep_params(replace(base, method="wcp"), key, v))
                result.sensitivity.append({"file": case.name, "parameter": key.replace("_", "-"), "value": v,
                                           "f1": r["f1"]})
                done(f"{case.name} {key}={v}")
    return result, pictures


def half_f1_table(entries: list, methods: list) -> str:
    """Markdown table of :func:`half_f1_levels` ("" when there is nothing to show)."""
    half = half_f1_levels(entries, methods)
    if not half:
        return ""
    md = "Noise level (in mean spacings) at which F1 falls below half its clean value\n\n"
    md += "| file | " + " | ".join(methods) + " |\n|---|" + "---|" * len(methods) + "\n"
    for f in dict.fromkeys(k[0] for k in half):
        md += f"| {f} | " + " | ".join(
            "" if (f, m) not in half else ("> max" if half[(f, m)] is None else f"{half[(f, m)]:.2g}")
            for m in methods) + " |\n"
    return md


def markdown(result: Benchmark, methods: list) -> str:
    """All tables of a benchmark run, in markdown."""
    md = comparison_tables(result.rows, methods)
    if result.robustness:
        md += "\n" + level_table(result.robustness, "noise", methods)
        md += "\n" + level_table(result.robustness, "density", methods)
        half = half_f1_table(result.robustness, methods)
        if half:
            md += "\n" + half
    if result.sensitivity:
        md += "\n" + sensitivity_table(result.sensitivity)
    return md


def header(command: str, files: list, methods: list, base: DetectParams, sample: int) -> str:
    """The opening of benchmark.md: how it was made and what every method shares."""
    import os
    import platform

    from stoneline import __version__

    if base.percentile:
        rule = f"percentile {base.percentile}"
    else:
        parts = [f"creases of {base.min_angle:g} deg or more"] if base.min_angle > 0 else []
        if base.noise_floor > 0:
            parts.append(f"{base.noise_floor:g} sigma of the noise above the median")
        parts.append(f"mean + {base.sigma:g} sd of |score|" if base.sigma is not None else
                     f"mean + {UNIT_FREE_SIGMA:g} sd for the unit-free scores")
        rule = ", ".join(parts)
    if base.min_contrast > 0:
        rule += f", at least {base.min_contrast} x the median"
    if base.nms > 0:
        rule += f", non-maximum suppression {base.nms}"
    grow = f", grown with the noise above {base.noise_tolerance}" if base.noise_tolerance is not None else ""
    return (f"Generated by `{command}` with stoneline {__version__} on {platform.machine()} "
            f"({os.cpu_count()} cores). Files: {', '.join(Path(f).name for f in files)}. Methods: "
            f"{', '.join(methods)}; every method uses the same radius (automatic, {base.neighbors} expected "
            f"neighbours{grow}), the same threshold rule ({rule})"
            f" and the same boundary test, so they differ only by the score. Meshes are sampled to "
            f"{sample} points; their truth is their sharp edges (dihedral > 30°).\n")


def document(head: str, result: Benchmark, methods: list) -> str:
    """benchmark.md: the title, ``head`` (:func:`header`) and every table."""
    return "# stoneline benchmark\n\n" + head + "\n" + markdown(result, methods)


def output_names(pictures: dict) -> tuple:
    """Every file a run with ``pictures`` (name -> picture) may write into its directory."""
    return BENCHMARK_FILES + tuple(f"{c}_methods.png" for c in pictures) + ("robustness.png", "sensitivity.png")


def results_csv(rows: list) -> str:
    """results.csv: one row per (file, method)."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(CSV_COLUMNS), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def results_json(result: Benchmark, methods: list, files: list, base: DetectParams) -> str:
    """results.json: the methods, files, parameters and every result."""
    import json

    from stoneline.report import jsonable

    return json.dumps({"methods": methods, "files": [str(f) for f in files], "params": jsonable(base),
                       "rows": result.rows, "robustness": result.robustness, "sensitivity": result.sensitivity},
                      indent=1, default=str) + "\n"


def _plot_robustness(result: Benchmark, path: Path) -> None:
    """F1 against the noise level, one series per (file, method)."""
    from stoneline.drawing.preview import plot_series

    series = {}
    for e in result.robustness:
        if e["kind"] == "noise":
            x, y = series.setdefault(f"{e['file']} {e['method']}", ([], []))
            x.append(e["sigma_spacings"])
            y.append(e["f1"])
    if series:
        plot_series(series, path, xlabel="noise σ (mean spacings)", title="F1 under Gaussian noise")


def _plot_sensitivity(result: Benchmark, path: Path) -> None:
    """F1 against each swept parameter's value, one series per (file, parameter)."""
    from stoneline.drawing.preview import plot_series

    series = {}
    for e in result.sensitivity:
        if isinstance(e["value"], str):  # e.g. mu-r "unit-free": in the table, not on the axis
            continue
        x, y = series.setdefault(f"{e['file']} {e['parameter']}", ([], []))
        x.append(float(e["value"]))
        y.append(e["f1"])
    if series:
        plot_series(series, path, xlabel="parameter value", title="F1 per parameter value",
                    logx=any(e["parameter"] == "mu-r" for e in result.sensitivity))


def write_results(outdir: Path, md: str, result: Benchmark, pictures: dict, methods: list, files: list,
                  base: DetectParams, report: Path | None = None) -> None:
    """Write benchmark.md (``md``), results.csv, results.json and the pictures into ``outdir``, together.

    They are staged and moved into ``outdir`` at the end, so a failure
    leaves it as it was; ``report``, when given, gets a copy of ``md``.
    """
    from stoneline.drawing.preview import plot_methods
    from stoneline.io import atomic_output, staged_outputs

    with staged_outputs(outdir, output_names(pictures)) as stage:
        (stage / "benchmark.md").write_text(md)
        (stage / "results.csv").write_text(results_csv(result.rows))
        (stage / "results.json").write_text(results_json(result, methods, files, base))
        for name, (case, labels) in pictures.items():
            plot_methods(case.cloud.xyz, labels, stage / f"{name}_methods.png", title=name, truth=case.truth)
        if result.robustness:
            _plot_robustness(result, stage / "robustness.png")
        if result.sensitivity:
            _plot_sensitivity(result, stage / "sensitivity.png")
    if report is not None:
        with atomic_output(report) as tmp:
            tmp.write_text(md)
