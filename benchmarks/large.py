"""A cloud larger than one pass: ``draw --tiles auto`` on a synthetic carved-panel LAZ (issue 6).

    python benchmarks/large.py [--points 20000000] [--laz PATH] [--max-memory 6G] [--workers N]
                               [--compare-untiled]

Writes the LAZ with ``benchmarks/make_carved_laz.py`` when it is not there,
runs ``stoneline draw LAZ --tiles auto`` in a child process and samples the
resident memory of the whole process tree (driver, scheduler, nanny and
workers) every 0.2 s: the peak of the *sum* is reported, with the run's
seconds per pass from report.json.  Also times one
``cKDTree(points).query(points, k=16, workers=-1)`` pass on a 1M-point
slice of the same file as the machine's reference.
``--compare-untiled`` also runs the untiled ``draw`` (only sensible for
clouds that fit in memory) and compares the labels and lines.
Needs psutil (installed with dask.distributed).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def run_sampled(cmd: list[str]) -> tuple[float, int, int]:
    """Run ``cmd``; return (seconds, peak summed RSS of its process tree in bytes, exit code)."""
    import psutil

    t = time.perf_counter()
    proc = subprocess.Popen(cmd)
    top = psutil.Process(proc.pid)
    peak = 0
    while proc.poll() is None:
        try:
            procs = [top] + top.children(recursive=True)
            rss = 0
            for p in procs:
                try:
                    rss += p.memory_info().rss
                except psutil.Error:
                    pass
            peak = max(peak, rss)
        except psutil.Error:
            pass
        time.sleep(0.2)
    return time.perf_counter() - t, peak, proc.returncode


def reference_seconds(laz: Path, n: int = 1_000_000) -> float:
    from scipy.spatial import cKDTree

    from stoneline.io import open_source, read_rows

    xyz, _ = read_rows(open_source(laz), 0, n)
    xyz -= xyz.mean(axis=0)
    t = time.perf_counter()
    cKDTree(xyz).query(xyz, k=16, workers=-1)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=20_000_000)
    ap.add_argument("--laz", type=Path, help="the LAZ to use (default: a temporary carved panel of --points)")
    ap.add_argument("--max-memory", default="6G")
    ap.add_argument("--workers", type=int, default=None,
                    help="run the tiles on a local dask cluster of this many workers (default: in this process)")
    ap.add_argument("--compare-untiled", action="store_true")
    ap.add_argument("--keep", type=Path, help="write the draw outputs here instead of a temporary folder")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="stoneline-large-"))
    laz = args.laz or tmp / f"carved_{args.points // 1_000_000}M.laz"
    if not laz.exists():
        t = time.perf_counter()
        subprocess.run([sys.executable, str(HERE / "make_carved_laz.py"), str(laz), "--points", str(args.points)],
                       check=True)
        print(f"wrote {laz} in {time.perf_counter() - t:.1f} s")
    out = args.keep or tmp / "tiled"
    stoneline = [sys.executable, "-m", "stoneline"]
    cmd = stoneline + ["draw", str(laz), "-o", str(out), "-q", "--units", "m", "--tiles", "auto",
                       "--max-memory", args.max_memory] + (["--workers", str(args.workers)] if args.workers else [])
    seconds, peak, rc = run_sampled(cmd)
    if rc != 0:
        sys.exit(f"draw --tiles auto failed (exit {rc})")
    report = json.loads((out / "report.json").read_text())
    ref = reference_seconds(laz)
    n = report["points"]
    print(f"\n## draw --tiles auto on {laz.name} ({n:,} points)\n")
    print("| figure | value |\n|---|---|")
    print(f"| wall time | {seconds:.1f} s ({seconds / n * 1e6:.2f} us/point) |")
    print(f"| peak RSS, whole process tree | {peak / 2**30:.2f} GiB ({peak / n:.0f} B/point) |")
    print(f"| tiles, workers | {report['tiles']['count']}, {report['tiles']['workers']} |")
    print(f"| largest tile | {report['tiles']['largest_tile']:,} points |")
    read = report["tiles"]["points_read"]
    print(f"| points read (halo included) | {read:,} ({read / n:.3f} x) |")
    for k in ("scan", "tiles", "grow", "join", "drawing", "write"):
        print(f"| {k} | {report['seconds'].get(k, 0):.1f} s |")
    print(f"| reference k=16 pass, 1M points of the file | {ref:.2f} s (x{n / 1e6:.0f} = {ref * n / 1e6:.1f} s) |")
    c = report["counts"]
    print(f"| labels | ridge {c['points']['ridge']:,}, valley {c['points']['valley']:,}, "
          f"boundary {c['points']['boundary']:,} |")
    print(f"| lines | {c['lines']} |")
    if args.compare_untiled:
        un = tmp / "untiled"
        s2, p2, rc2 = run_sampled(stoneline + ["draw", str(laz), "-o", str(un), "-q", "--units", "m"])
        if rc2 != 0:
            sys.exit(f"untiled draw failed (exit {rc2})")
        from stoneline.io import read_cloud

        a = read_cloud(un / "features.ply").fields["label"]
        b = read_cloud(out / "features.ply").fields["label"]
        ev = subprocess.run(stoneline + ["evaluate", str(out / "lines.ply"), "--truth", str(un / "lines.ply"),
                                         "--json"], capture_output=True, text=True, check=True)
        sc = json.loads(ev.stdout)["all"]
        print(f"| untiled: wall time, peak RSS | {s2:.1f} s, {p2 / 2**30:.2f} GiB |")
        print(f"| tiled vs untiled: labels equal | {np.mean(a == b) * 100:.3f} % |")
        print(f"| tiled vs untiled lines: completeness, precision | {sc['completeness']:.3f}, {sc['precision']:.3f} |")
        same = [f for f in ("features.ply", "lines.ply", "drawing.svg", "drawing.dxf")
                if (out / f).read_bytes() == (un / f).read_bytes()]
        print(f"| tiled vs untiled: byte-identical files | {', '.join(same) or 'none'} |")
        print(f"| tiled / untiled wall time | {seconds / s2:.2f} |")
    print(f"\noutputs in {out}")


if __name__ == "__main__":
    main()
