"""Which way the normals face on noisy one-sided scans of sculpture.

    python benchmarks/orientation.py [--points 200000] [--noise 0,0.25,0.5,1] [--json out.json]

Reads the meshes in ../shared/data (igea and the bunny from ``meshes/``,
Lucy and the gargoyle from ``scans/``, whose PLYs carry their faces; a
mesh that is not there is skipped).  Each is sampled to ``--points``
points with its exact face normals, its underside left unscanned (faces
whose normal points more than 17 degrees below the horizontal, as the
generator's one-sided scans), and Gaussian noise of each level (in mean
spacings) added.  Prints, per mesh and noise level, the share of the
estimated normals facing outward (dot with the exact normal > 0), the
share flagged ridge/valley, and the orientation rule report.json gives.
These files are for checking, never for choosing (docs/accuracy.md).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from stoneline.io import read_cloud
from stoneline.io.sampling import sample_surface
from stoneline.labels import RIDGE, VALLEY
from stoneline.method.params import PRESETS
from stoneline.method.run import detect_points

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
MESHES = {"igea": DATA / "meshes" / "igea.ply", "bunny": DATA / "meshes" / "stanford-bunny.obj",
          "lucy": DATA / "scans" / "lucy_50k.ply", "gargoyle": DATA / "scans" / "gargoyle_25k.ply"}


def outward_normals(mesh, xyz: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """The face normals turned to face out: the side a majority of rays from the points along them escape.

    The meshes' vertex orders are not all consistent with outward, so the
    whole sample is turned by the sign that puts more normals away from the
    centroid (all four are star-shaped enough for that to be unambiguous).
    """
    c = xyz.mean(axis=0)
    s = np.sign(np.mean(np.einsum("ij,ij->i", xyz - c, normals)))
    return normals * (1.0 if s >= 0 else -1.0)


def scan(mesh, n: int, noise: float, seed: int):
    rng = np.random.default_rng(seed)
    s = sample_surface(mesh, 2 * n, seed=seed)
    nrm = outward_normals(mesh, s.xyz, s.normals)
    keep = np.flatnonzero(nrm[:, 2] > -0.3)
    rows = np.sort(rng.choice(keep, size=min(n, len(keep)), replace=False))
    xyz, nrm = s.xyz[rows], nrm[rows]
    spacing = float(np.mean(cKDTree(xyz).query(xyz, k=2)[0][:, 1]))
    return xyz + rng.normal(scale=noise * spacing, size=xyz.shape), nrm


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=200_000)
    ap.add_argument("--noise", default="0,0.25,0.5,1")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    params = PRESETS["default"]
    rows = []
    print("| mesh | noise | outward | flagged | seconds | orientation |")
    print("|---|---|---|---|---|---|")
    for name, path in MESHES.items():
        if not path.exists():
            print(f"skipped {name}: {path} not found", file=sys.stderr)
            continue
        mesh = read_cloud(path)
        for noise in (float(x) for x in a.noise.split(",")):
            xyz, truth = scan(mesh, a.points, noise, seed=0)
            t = time.perf_counter()
            det = detect_points(xyz, params)
            sec = time.perf_counter() - t
            est = det.normals
            ok = np.isfinite(est[:, 0])
            out = float(np.mean(np.einsum("ij,ij->i", est[ok], truth[ok]) > 0))
            flagged = float(np.mean(np.isin(det.labels, (RIDGE, VALLEY))))
            rows.append({"mesh": name, "noise": noise, "outward": out, "flagged": flagged, "seconds": sec,
                         "orientation": det.info.orientation})
            print(f"| {name} | {noise:g} | {out:.3f} | {flagged:.3f} | {sec:.1f} | {det.info.orientation} |",
                  flush=True)
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
