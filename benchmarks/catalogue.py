"""Catalogue throughput (issue 25): finds per minute on dask workers against one ``draw`` at a time.

    python benchmarks/catalogue.py [--finds 200] [--min-points 50000] [--max-points 500000] [--workers 2]
                                   [--memory 50,200]

Makes ``--finds`` scans (the bunny mesh of ../shared/data sampled to sizes
spread evenly between the two bounds, seeded; without it, spheres with
bumps), then times:

- ``catalogue`` with ``--workers`` dask workers (a LocalCluster started in
  the run, its start included);
- the same finds drawn one at a time in one process (``workers=None``).

Reported: finds per minute and microseconds per point for each, and their
ratio.  ``--memory``: the driver's peak memory (VmHWM of a child process
that runs the catalogue on that many tiny finds, 2 workers), which must
stay flat as the number of finds grows.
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

DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data"


def make_finds(folder: Path, n: int, lo: int, hi: int, seed: int = 0) -> int:
    """``n`` PLY scans in ``folder``; the total of their points."""
    from stoneline.io import read_cloud, sample_surface

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    from conftest import xyz_ply

    rng = np.random.default_rng(seed)
    mesh = read_cloud(DATA / "meshes" / "stanford-bunny.obj") if (DATA / "meshes").is_dir() else None
    total = 0
    for k, m in enumerate(np.linspace(lo, hi, n).astype(int)):
        if mesh is not None:
            pts = sample_surface(mesh, int(m), seed=k).xyz * 1000.0  # mm
        else:
            u = rng.normal(size=(int(m), 3))
            u /= np.linalg.norm(u, axis=1)[:, None]
            pts = u * (50.0 + 2.0 * np.sin(7 * u[:, :1]) * np.cos(5 * u[:, 1:2]))
        xyz_ply(folder / f"find_{k:04d}.ply", pts)
        total += int(m)
    return total


def run(folder: Path, out: Path, workers: int | None) -> float:
    from stoneline.app import Settings, settings_from
    from stoneline.app.catalogue import catalogue

    t = time.perf_counter()
    rows, _ = catalogue(folder, out, settings_from({"units": "mm"}, Settings()), workers=workers)
    seconds = time.perf_counter() - t
    bad = [r for r in rows if r["status"] == "error"]
    if bad:
        raise SystemExit(f"{len(bad)} finds failed, e.g. {bad[0]['error']}")
    return seconds


MEMORY_CHILD = """
import sys, json
from pathlib import Path
sys.path.insert(0, sys.argv[3])
from catalogue import make_finds, run
make_finds(Path(sys.argv[1]), int(sys.argv[2]), 3000, 3000)
run(Path(sys.argv[1]), Path(sys.argv[1]) / "out", 2)
for line in Path("/proc/self/status").read_text().splitlines():
    if line.startswith("VmHWM:"):
        print(json.dumps({"finds": int(sys.argv[2]), "peak_kb": int(line.split()[1])}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--finds", type=int, default=200)
    ap.add_argument("--min-points", type=int, default=50_000)
    ap.add_argument("--max-points", type=int, default=500_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--memory", default="50,200", help="comma list of find counts for the driver's memory; '' skips")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "finds"
        folder.mkdir()
        points = make_finds(folder, args.finds, args.min_points, args.max_points)
        print(f"{args.finds} finds, {points} points ({args.min_points}-{args.max_points} each)")
        seq = run(folder, Path(tmp) / "one", None)
        par = run(folder, Path(tmp) / "many", args.workers)
        for label, s in (("one draw at a time", seq), (f"{args.workers} dask workers", par)):
            print(f"{label}: {s:.1f} s = {60 * args.finds / s:.1f} finds/min, {1e6 * s / points:.2f} us/point")
        print(f"speed-up: {seq / par:.2f}x")
    for n in [int(x) for x in args.memory.split(",") if x.strip()]:
        with tempfile.TemporaryDirectory() as tmp:
            (Path(tmp)).mkdir(exist_ok=True)
            res = subprocess.run([sys.executable, "-c", MEMORY_CHILD, tmp, str(n), str(Path(__file__).parent)],
                                 capture_output=True, text=True, check=True)
            m = json.loads(res.stdout.strip().splitlines()[-1])
            print(f"driver peak memory with {m['finds']} finds: {m['peak_kb'] / 1024:.0f} MB")


if __name__ == "__main__":
    main()
