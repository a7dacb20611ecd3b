"""``stoneline benchmark``: every method on every file with a truth (the paper's Tables 1-2), and the files."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

from stoneline.app import check_sample, same_file
from stoneline.cli.main import EXIT_OK
from stoneline.errors import InvalidInputError, InvalidParameterError

__all__ = ["HELP", "add_arguments", "command"]

HELP = "compare the methods on files with truth (the paper's Tables 1-2)"

#: Points a mesh is sampled to when --sample is not given.
DEFAULT_SAMPLE = 200_000


def add_arguments(b) -> None:
    from stoneline.cli.options import add_detect_options
    from stoneline.evaluate.benchmark import BENCHMARK_FILES
    from stoneline.method.score import METHODS

    b.description = ("Run every method on every file with a truth; print and write the tables "
                     "(" + ", ".join(BENCHMARK_FILES) + ") and a picture per file into OUTDIR.")
    b.add_argument("files", nargs="*", type=Path, metavar="FILES",
                   help="labelled PLY (label property or ground-truth colours) or meshes "
                        "(default: ../shared/data/gt and fandisk, when present)")
    b.add_argument("-o", "--output", type=Path, default=Path("stoneline-benchmark"), metavar="OUTDIR",
                   help="output directory (default %(default)s)")
    b.add_argument("--methods", help=f"comma list of {', '.join(METHODS)} (default all)")
    b.add_argument("--noise", help="robustness: noise levels, e.g. 0.25x,0.5x,1x (x = mean spacings) or 1,3,5 "
                                   "(input units); 0 is the clean reference")
    b.add_argument("--density", help="robustness: downsampling ratios, e.g. 1,0.5,0.25")
    b.add_argument("--sweep", action="append", metavar="NAME[=V,...]",
                   help="sensitivity of the main method: neighbors, mu-r, percentile, boundary-angle "
                        "(bare name: the paper's values; mu-r also 'unit-free', the default); repeatable")
    b.add_argument("--report", type=Path, help="also write the markdown tables to this file")
    b.add_argument("-q", "--quiet", action="store_true")
    add_detect_options(b)


def command(args) -> int:
    """Every method on every file with truth; optional robustness and sensitivity runs."""
    from stoneline.cli.options import detect_params
    from stoneline.cli.progress import run_progress
    from stoneline.evaluate import benchmark as bm

    methods, files = _methods(args), _files(args)
    noise = bm.parse_noise(args.noise) if args.noise else []
    density = _density(args)
    sweeps = [bm.parse_sweep(s) for s in (args.sweep or [])]
    base = detect_params(args)
    check_sample(args.sample)
    _check_outdir(args.output, files)
    _check_report(args.report, args.output, files)
    for key, values in sweeps:  # fail now, not after the long runs
        for v in values:
            bm.sweep_params(replace(base, method="wcp"), key, v)
    sample = args.sample or DEFAULT_SAMPLE
    cases = [bm.load_case(f, sample=sample) for f in files]
    on_run, bar = run_progress(bm.run_count(cases, methods, noise, density, sweeps), args.quiet)
    with bar:
        result, pictures = bm.run_all(cases, methods, base, noise=noise, density=density, sweeps=sweeps,
                                      on_run=on_run)
    md = bm.document(bm.header(_command_line(), files, methods, base, sample), result, methods)
    bm.write_results(args.output, md, result, pictures, methods, files, base, report=args.report)
    if not args.quiet:
        print(md)
        print(f"wrote {', '.join(bm.BENCHMARK_FILES)} and pictures to {args.output}")
    return EXIT_OK


def _command_line() -> str:
    """How this run was started, for benchmark.md."""
    if sys.argv and sys.argv[1:2] == ["benchmark"]:
        return "stoneline benchmark " + " ".join(sys.argv[2:])
    return "stoneline benchmark"


def _methods(args) -> list:
    from stoneline.method.score import METHODS

    methods = [m.strip() for m in (args.methods or ",".join(METHODS)).split(",") if m.strip()]
    if not methods or any(m not in METHODS for m in methods):
        raise InvalidParameterError(f"--methods must be a comma list of {', '.join(METHODS)}, got {args.methods!r}")
    return methods


def _files(args) -> list:
    from stoneline.evaluate.benchmark import default_files

    files = list(args.files) or default_files()
    if not files:
        raise InvalidParameterError("benchmark: no FILES given, and no ../shared/data/gt here to default to")
    for f in files:
        if not f.exists():
            raise InvalidInputError(f"{f}: no such file")
    return files


def _density(args) -> list:
    if not args.density:
        return []
    try:
        density = [float(v) for v in args.density.split(",") if v.strip()]
    except ValueError:
        raise InvalidParameterError(f"--density: expected ratios like 1,0.5,0.25, got {args.density!r}") from None
    for v in density:
        if not 0 < v <= 1:
            raise InvalidParameterError(f"--density ratios must be in (0, 1], got {v!r}")
    return density


def _check_outdir(out: Path, inputs: list[Path]) -> None:
    from stoneline.evaluate.benchmark import BENCHMARK_FILES

    if out.exists() and not out.is_dir():
        raise InvalidParameterError(f"-o/--output {str(out)!r} exists and is not a directory")
    if not out.absolute().parent.is_dir():
        raise InvalidParameterError(f"-o/--output: directory {str(out.parent)!r} does not exist")
    for src in inputs:
        if any(same_file(out / name, src) for name in BENCHMARK_FILES) or \
                (src.name.endswith("_methods.png") and src.absolute().parent == out.absolute()):
            raise InvalidParameterError(f"-o/--output: {str(src)!r} is an input file inside it; refusing to "
                                        "overwrite it")


def _check_report(rep: Path | None, out: Path, inputs: list[Path]) -> None:
    if rep is None:
        return
    if rep.is_dir() or not rep.absolute().parent.is_dir() or rep.absolute() == out.absolute():
        raise InvalidParameterError(f"--report {str(rep)!r}: expected a file in an existing directory")
    if any(same_file(rep, f) for f in inputs):
        raise InvalidParameterError(f"--report {str(rep)!r} is an input file; refusing to overwrite it")
