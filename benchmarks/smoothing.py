"""``--smooth`` against the truth on noisy samples of closed shapes, and ``simplify`` on what it gives.

    .venv/bin/python benchmarks/smoothing.py --sizes 100000 270000 --noise 0.0002 0.0005
    .venv/bin/python benchmarks/smoothing.py --shapes spot --sizes 1000000 --noise 0.0002

Each shape (Spot and the 20 mm cube from tests/data, a torus, a plate 60 x 40 x 0.8 mm, the Stanford
bunny and trimesh's angle block (a machined part: flat faces, sharp edges) from ../shared/data when they are there; ``spot-smooth``, on request, is Spot's mesh Loop-subdivided twice, the
smooth surface its facets stand for) is sampled uniformly (seed 1) with Gaussian noise of sigma = NOISE x the bounding-box
diagonal, meshed by the MCA with the defaults as it is (`raw`) and after ``smooth_points`` (`smooth`), and
scored against the true surface: area (output / truth), the mean distance from 20k samples of the output to
the truth (in sigma), its p99 (% of the diagonal; the cube's bar: its noise-free p99 + 0.05%), volume error
(%), manifold3d's status; then the smoothed mesh simplified to 0.02 mm at 100 mm (faces after, the measured
largest deviation, the crossing faces where the full surface was put back, printprep's verdict; or why not). One process per row; results in benchmarks/results/smoothing.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared" / "data" / "meshes"


def truth_mesh(shape: str):  # noqa: ANN201
    import trimesh

    from printprep.io import read_mesh

    if shape == "torus":
        return trimesh.creation.torus(40.0, 14.0, major_sections=256, minor_sections=128)
    if shape == "plate":  # a thin wall: at 100k points its far side lies within the smoothing's neighbours
        return trimesh.creation.box((60.0, 40.0, 0.8))
    if shape == "spot-smooth":  # the smooth surface Spot's 5,856 facets stand for: Loop-subdivided twice (93,696 faces)
        return truth_mesh("spot").subdivide_loop(iterations=2)
    path = {"spot": ROOT / "tests/data/meshes/c3d_spot.obj", "cube": ROOT / "tests/data/meshes/trimesh_20mm-xyz-cube.stl",
            "bunny": SHARED / "c3d_stanford-bunny.obj", "angle": SHARED / "trimesh_angle_block.STL"}[shape]
    tm = read_mesh(path)[0].to_trimesh()
    return tm.apply_scale(100.0 / tm.scale) if shape != "cube" else tm


def row(shape: str, n: int, noise: float) -> list[dict]:
    import numpy as np
    import trimesh
    from trimesh.proximity import closest_point

    from printprep.mca import mesh_cloud
    from printprep.mca.smoothing import smooth_points
    from printprep.simplify import patch_note, simplify
    from printprep.validate import validate

    truth = truth_mesh(shape)
    pts, _ = trimesh.sample.sample_surface(truth, n, seed=1)
    sigma = noise * truth.scale
    pts = pts + np.random.default_rng(2).normal(scale=sigma, size=pts.shape)
    out = []
    for method in ("raw", "smooth"):
        t = time.perf_counter()
        p = smooth_points(pts)[0] if method == "smooth" else pts
        res = mesh_cloud(p)
        seconds = time.perf_counter() - t
        tm = res.mesh.to_trimesh()
        sample, _ = trimesh.sample.sample_surface(tm, 20_000, seed=5)
        _, d, _ = closest_point(truth, sample)
        r = {"shape": shape, "points": n, "noise": noise, "method": method, "seconds": round(seconds, 1),
             "area": round(tm.area / truth.area, 4), "mean_sigma": round(float(d.mean()) / sigma, 3) if sigma else None,
             "p99": round(float(np.percentile(d, 99)) / truth.scale * 100, 4),
             "volume": round((tm.volume / truth.volume - 1) * 100, 3), "faces": len(tm.faces), "status": res.mesh.to_manifold()[1]}
        if method == "smooth":
            tol = 0.02 * truth.scale / 100.0  # 0.02 mm at 100 mm
            small, info = simplify(res.mesh, tolerance=tol)
            r["simplified"] = (f"{info['faces_after']} faces, moved {info['deviation_max'] / tol:.2f} x tol{patch_note(info)}, "
                               f"printable {'yes' if validate(small).printable else 'no'}" if info["done"] else info["why"])
        out.append(r)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--shapes", nargs="*", default=["spot", "cube", "torus", "plate", "bunny", "angle"])
    ap.add_argument("--sizes", nargs="*", type=int, default=[100_000, 270_000])
    ap.add_argument("--noise", nargs="*", type=float, default=[0.0002, 0.0005])
    ap.add_argument("--jobs", type=int, default=1)
    a = ap.parse_args()
    shapes = [s for s in a.shapes if s != "bunny" or SHARED.exists()]
    cases = [(s, n, z) for s in shapes for n in a.sizes for z in a.noise]
    if "cube" in shapes:
        cases += [("cube", n, 0.0) for n in a.sizes]
    with ProcessPoolExecutor(a.jobs) as pool:
        rows = [r for rs in pool.map(row, *zip(*cases, strict=True)) for r in rs]
    (ROOT / "benchmarks" / "results").mkdir(exist_ok=True)
    (ROOT / "benchmarks" / "results" / "smoothing.json").write_text(json.dumps(rows, indent=1))
    print("| shape | points | noise (% diag) | method | area / truth | mean distance (sigma) | p99 (% diag) | volume (%) | faces | manifold3d | simplified to 0.02 mm at 100 mm | s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['shape']} | {r['points']} | {r['noise'] * 100:g} | {r['method']} | {r['area']} | {r['mean_sigma']} | {r['p99']} | "
              f"{r['volume']} | {r['faces']} | {r['status']} | {r.get('simplified', '')} | {r['seconds']} |", flush=True)
    sys.stdout.flush()


if __name__ == "__main__":
    main()
