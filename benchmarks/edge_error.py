"""Where ``--smooth`` leaves its distance to the truth: near the true sharp edges or on the faces.

Each shape (the 20 mm cube from tests/data, trimesh's angle block from ../shared/data; the same truths as
``benchmarks/smoothing.py``) is sampled uniformly (seed 1) with Gaussian noise of sigma = NOISE x the diagonal,
smoothed by ``smooth_points`` and meshed by the MCA with the defaults. 20k points of the output surface and 20k
of the smoothed points are measured to the truth and grouped by their distance to the nearest sharp edge of
the truth (dihedral angle over 30 degrees), in point spacings (sqrt(area / points)): each group's share of the
surface, its mean distance (sigma) and its share of the total distance.

    .venv/bin/python benchmarks/edge_error.py --shapes cube angle --points 100000 --noise 0.0002
"""

from __future__ import annotations

import argparse

import numpy as np
from smoothing import truth_mesh

BANDS = ((0, 1), (1, 2), (2, 4), (4, np.inf))  # spacings from the nearest sharp edge


def edge_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray, chunk: int = 500) -> np.ndarray:
    """(n,) distance from each point to the nearest of the segments a-b ((k, 3) each)."""
    out = np.empty(len(points))
    ab = b - a
    for s in range(0, len(points), chunk):
        p = points[s : s + chunk, None, :]
        t = np.clip(((p - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-30), 0, 1)
        out[s : s + chunk] = np.linalg.norm(p - (a + t[..., None] * ab), axis=-1).min(axis=1)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--shapes", nargs="+", default=["cube", "angle"])
    ap.add_argument("--points", type=int, default=100_000)
    ap.add_argument("--noise", type=float, default=0.0002)
    args = ap.parse_args()
    import trimesh
    from trimesh.proximity import closest_point

    from printprep.mca import mesh_cloud
    from printprep.mca.smoothing import smooth_points

    print("| shape | measured | band (spacings from an edge) | share of the surface or points | mean distance, sigma | share of the total |")
    print("|---|---|---|---|---|---|")
    for shape in args.shapes:
        truth = truth_mesh(shape)
        pts, _ = trimesh.sample.sample_surface(truth, args.points, seed=1)
        sigma = args.noise * truth.scale
        pts = pts + np.random.default_rng(2).normal(scale=sigma, size=pts.shape)
        smoothed = smooth_points(pts)
        smoothed = smoothed[0] if isinstance(smoothed, tuple) else smoothed
        mesh = mesh_cloud(smoothed).mesh.to_trimesh()
        sharp = truth.face_adjacency_edges[truth.face_adjacency_angles > np.radians(30)]
        a, b = truth.vertices[sharp[:, 0]], truth.vertices[sharp[:, 1]]
        spacing = np.sqrt(truth.area / args.points)
        surface = trimesh.sample.sample_surface(mesh, 20_000, seed=3)[0]
        chosen = smoothed[np.random.default_rng(4).choice(len(smoothed), 20_000, replace=False)]
        for what, probes in (("surface", surface), ("smoothed points", chosen)):
            d = closest_point(truth, probes)[1]
            near = edge_distance(probes, a, b) / spacing
            print(f"| {shape} | {what} | all | 100% | {d.mean() / sigma:.2f} | 100% |")
            for lo, hi in BANDS:
                m = (near >= lo) & (near < hi)
                print(f"| {shape} | {what} | {lo}-{hi} | {m.mean():.1%} | {d[m].mean() / sigma:.2f} | {d[m].sum() / d.sum():.1%} |")


if __name__ == "__main__":
    main()
