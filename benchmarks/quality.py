"""The MCA's quality on clouds sampled from the real closed meshes in tests/data/meshes.

    .venv/bin/python benchmarks/quality.py c3d_spot.obj 20000 1 2 3 4 5 6 7 8 9 10 11 12 13 14
    .venv/bin/python benchmarks/quality.py trimesh_20mm-xyz-cube.stl 50000 1 2 3 --noise 0.0002
    .venv/bin/python benchmarks/quality.py torus 20000 1 2 3 4 5 6    # generated: major radius 40 mm, minor 14 mm
    .venv/bin/python benchmarks/quality.py cup 50000 1 2 3            # thin walls made in tests/shapes.py: cup, pipe, plate

For each sampling seed: `surface_sample` (as the tests do), `mesh_cloud` with the defaults, then
- p99, max: 99th percentile and maximum distance from 10k samples of the output surface (trimesh,
  seed 5) to the ground truth, % of the bounding-box diagonal (bar: p99 <= 0.4%);
- volume: error against the ground truth, % (bar: within 1%);
- over, worst: input points farther than 0.5% of the diagonal from the output, and the farthest (bar: none);
- watertight, multiple: trimesh's watertightness, and alpha in point spacings;
- genus: manifold3d's, of the output (the truth: 0, the torus and the tube 1; a higher genus is a tunnel or a handle).
Seeds run two at a time, one process each. Qhull unless PRINTPREP_DELAUNAY says otherwise. (The surface
samples depend on the order of the faces: the same surface with its faces listed differently moves p99 by up
to about 0.015%; compare faces, not p99, to show that a change is neutral.)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _torus():  # noqa: ANN202 - a shape of another kind: genus 1, much of it on the convex hull
    import trimesh

    return trimesh.creation.torus(40.0, 14.0, major_sections=256, minor_sections=128)


def _made(name: str):  # noqa: ANN202 - thin walls, from tests/shapes.py
    sys.path.insert(0, str(ROOT / "tests"))
    import shapes

    return getattr(shapes, name)()


GENERATED = {"torus": _torus, "cup": lambda: _made("cup"), "pipe": lambda: _made("pipe"), "plate": lambda: _made("plate")}


def one(name: str, n: int, seed: int, noise: float) -> dict:
    os.environ.setdefault("PRINTPREP_DELAUNAY", "qhull")
    sys.path.insert(0, str(ROOT / "tests"))
    import numpy as np
    import trimesh
    from trimesh.proximity import closest_point

    from printprep.analysis.deviation import point_mesh_distance
    from printprep.mca import mesh_cloud

    from conftest import surface_sample

    if name in GENERATED:
        truth = GENERATED[name]()
        pts = trimesh.sample.sample_surface(truth, n, seed=seed)[0]
        if noise:
            pts = pts + np.random.default_rng(seed + 1).normal(scale=noise * truth.scale, size=pts.shape)
    else:
        pts, truth = surface_sample(name, n, seed=seed, noise=noise)
    res = mesh_cloud(pts)
    out = res.mesh.to_trimesh()
    sample, _ = trimesh.sample.sample_surface(out, 10_000, seed=5)
    _, d, _ = closest_point(truth, sample)
    diag = truth.scale
    far = point_mesh_distance(res.mesh, pts) / diag * 100
    return {
        "seed": seed,
        "p99": round(float(np.percentile(d, 99)) / diag * 100, 3),
        "max": round(float(d.max()) / diag * 100, 3),
        "volume": round((out.volume / truth.volume - 1) * 100, 3),
        "over": int((far > 0.5).sum()),
        "worst": round(float(far.max()), 3),
        "watertight": bool(out.is_watertight),
        "multiple": round(float(res.alpha / res.spacing), 2),
        "flipped": int(res.stats.get("simplices_flipped", 0)),
        "genus": None if (solid := res.mesh.to_manifold()[0]) is None else solid.genus(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mesh", help="a file in tests/data/meshes, or one made here: " + ", ".join(GENERATED))
    ap.add_argument("points", type=int)
    ap.add_argument("seeds", type=int, nargs="+")
    ap.add_argument("--noise", type=float, default=0.0, help="Gaussian sigma, a share of the diagonal")
    args = ap.parse_args()
    with ProcessPoolExecutor(2) as pool:
        rows = list(pool.map(one, *zip(*[(args.mesh, args.points, s, args.noise) for s in args.seeds], strict=True)))
    for row in rows:
        print(json.dumps(row))
    print(
        f"{len(rows)} seeds: p99 {min(r['p99'] for r in rows)}-{max(r['p99'] for r in rows)}%, "
        f"{sum(r['p99'] > 0.4 for r in rows)} over 0.4%; points over 0.5%: {sum(r['over'] for r in rows)}, "
        f"worst {max(r['worst'] for r in rows)}%; volume {min(r['volume'] for r in rows)} to {max(r['volume'] for r in rows)}%"
    )


if __name__ == "__main__":
    main()
