"""Generate seeded, exactly labelled clouds to choose the method's rules on (issue 22).

    python benchmarks/generate.py --n 600 --out DIR [--points 15000] [--seed 0] [--families cad,relief,smooth]

Families (``gen/``):

- ``cad``: B-rep parts made with build123d on OCP (the ``bench`` extra,
  ``pip install '.[bench]'``): random unions and differences with fillets,
  chamfers and holes ("mixed"), thin plates and ribs 1.5-4 spacings thick,
  parts with under 1 % ("smooth") and over 15 % ("sharp") of their points
  on sharp edges.  Truth: the band along the edges whose faces meet at more
  than 30 deg, convex = ridge, concave = valley.
- ``relief``: V, U and round grooves 2-10 spacings wide, 0.5-5 deep, carved
  or raised, on planes, open cylinders and spheres; truth along the creases
  of their profiles that turn by 30 deg or more.
- ``smooth``: spheres, open cylinders, tori and gentle undulations, with no
  truth at all.

Every shape comes at noise 0, 0.1, 0.25, 0.5 and 1 spacing (in turn), and
with a draw of the other conditions: density varying 4x across the part
(3 in 10), one side only with the underside missing (3 in 10), 1-3 clutter
components 10-60 % of the object's size beside it (3 in 10).

The split is fixed by the item's number: one in four is ``check`` (run
only to report), the rest ``tune``.  Each item is ``DIR/<split>/<name>.npz``
(xyz, the exact outward normals, truth 0/1/2, the distances to the truth
curves and to the patch's border in spacings, the clutter mask, meta as
JSON); ``DIR/manifest.json`` lists them.  The same --seed gives the same
files bit for bit.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from gen import conditions, relief

CAD_VARIANTS = ("mixed", "plate", "ribs", "smooth", "sharp")
#: The slots the items cycle through (a CAD variant twice: the CAD parts are the benchmarks' main set).
SLOTS = {
    "cad": [("cad", v) for v in CAD_VARIANTS for _ in range(2)],
    "relief": [("relief", f"{b}-{p}") for b in relief.RELIEF_BASES for p in relief.PROFILES],
    "smooth": [("smooth", v) for v in relief.SMOOTH_SHAPES],
}


def split_of(i: int) -> str:
    return "check" if i % 4 == 3 else "tune"


def plan(n: int, seed: int, families) -> list:
    """The items: number, split, family, variant, noise and the other conditions, all from ``seed``."""
    slots = [s for f in families for s in SLOTS[f]]
    rng = np.random.default_rng([seed, 0])
    out = []
    for i in range(n):
        family, variant = slots[i % len(slots)]
        noise = conditions.NOISE_LEVELS[(i // len(slots)) % len(conditions.NOISE_LEVELS)]
        uneven, one_sided, clutter = rng.random() < 0.3, rng.random() < 0.3, rng.random() < 0.3
        count = int(rng.integers(1, 4)) if clutter else 0
        name = f"{i:04d}_{family}_{variant}_n{noise:g}" + ("_uneven" if uneven else "") + \
            ("_onesided" if one_sided else "") + (f"_clutter{count}" if count else "")
        out.append(dict(index=i, split=split_of(i), family=family, variant=variant, noise=noise, uneven=bool(uneven),
                        one_sided=bool(one_sided), clutter=count, name=name, seed=[seed, i + 1]))
    return out


def make(item: dict, points: int) -> conditions.Scan:
    """The scan of one item (deterministic in its seed)."""
    rng = np.random.default_rng(item["seed"])
    dense = points if not (item["uneven"] or item["one_sided"]) else 2 * points
    if item["family"] == "cad":
        from gen import cad

        surf = cad.cad_surface(rng, item["variant"], dense)
    elif item["family"] == "relief":
        surf = relief.relief_surface(rng, item["variant"], dense)
    else:
        surf = relief.smooth_surface(rng, item["variant"], dense)
    sc = conditions.scan(surf, rng, points, noise=item["noise"], uneven=item["uneven"], one_sided=item["one_sided"],
                         clutter=item["clutter"])
    if "thickness_spacings" in sc.meta and sc.meta.get("spacing"):
        sc.meta["thickness_spacings_scan"] = sc.meta["thickness_spacings"] * surf.info["spacing"] / sc.spacing
    return sc


def write(item: dict, points: int, out: Path) -> dict:
    t = time.perf_counter()
    sc = make(item, points)
    path = out / item["split"] / f"{item['name']}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = dict(sc.meta, **{k: item[k] for k in ("index", "split", "name", "seed")})
    tmp = path.with_name(path.name + ".part.npz")
    np.savez_compressed(tmp, xyz=sc.xyz, normals=sc.normals.astype(np.float32), truth=sc.truth,
                        edge_dist=sc.edge_dist.astype(np.float32), border_dist=sc.border_dist.astype(np.float32),
                        clutter=sc.clutter, meta=json.dumps(meta, default=float))
    tmp.replace(path)
    return {"file": str(path.relative_to(out)), "seconds": round(time.perf_counter() - t, 2),
            **{k: meta[k] for k in ("split", "family", "variant", "noise", "uneven", "one_sided", "clutter",
                                    "points", "truth_share")}}


def load(path: Path) -> tuple[dict, dict]:
    """The arrays and the meta of one generated file."""
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k != "meta"}
        meta = json.loads(str(z["meta"]))
    return arrays, meta


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=600, help="how many clouds")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--points", type=int, default=15000, help="object points per cloud")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--families", default="cad,relief,smooth")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    families = [f.strip() for f in args.families.split(",") if f.strip()]
    bad = [f for f in families if f not in SLOTS]
    if bad or not families:
        print(f"--families: expected some of {', '.join(SLOTS)}, got {args.families!r}", file=sys.stderr)
        return 2
    if args.n < 1 or args.points < 100:
        print("--n must be >= 1 and --points >= 100", file=sys.stderr)
        return 2
    if "cad" in families:
        try:
            import build123d  # noqa: F401
        except ImportError:
            print("the cad family needs build123d (pip install '.[bench]'), or pass --families relief,smooth",
                  file=sys.stderr)
            return 2
    items = plan(args.n, args.seed, families)
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    t = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        for k, row in enumerate(pool.map(write, items, [args.points] * len(items), [args.out] * len(items))):
            rows.append(row)
            if (k + 1) % 25 == 0 or k + 1 == len(items):
                print(f"{k + 1}/{len(items)} clouds, {time.perf_counter() - t:.0f} s", flush=True)
    manifest = {"seed": args.seed, "points": args.points, "families": families, "truth_band": conditions.TRUTH_BAND,
                "items": rows}
    (args.out / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
