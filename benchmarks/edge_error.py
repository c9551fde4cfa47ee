"""Where ``--smooth`` leaves its distance to the truth: near the true sharp edges or on the faces.

Each shape (the 20 mm cube from tests/data, trimesh's angle block from ../shared/data; the same truths as
``benchmarks/smoothing.py``) is sampled uniformly (seed 1) with Gaussian noise of sigma = NOISE x the diagonal,
smoothed by ``smooth_points`` and meshed by the MCA with the defaults. 20k points of the output surface and 20k
of the smoothed points are measured to the truth and grouped by their distance to the nearest sharp edge of
the truth (dihedral angle over 30 degrees), in point spacings (sqrt(area / points)): each group's share of the
surface, its mean distance (sigma) and its share of the total distance.

    .venv/bin/python benchmarks/edge_error.py --shapes cube angle --points 100000 --noise 0.0002
    .venv/bin/python benchmarks/edge_error.py --shapes cube angle --points 100000 --noise 0.0002 --ideal

``--ideal``: how far the meshed surface would be from the truth with ideal edges, the bound on what any
treatment of the edges can give the MCA: the smoothed points within 1, 2 or 3 spacings of a sharp edge put on
the truth (their nearest points on it), with and without exact points on the edges themselves (one per half
spacing, the density that did best: one and two per spacing left the cube at 0.260 and 0.268 sigma, the angle
block at 0.350 and 0.386), and every point put on the truth (the interpolation's own floor).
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


def ideal(shape: str, truth, smoothed: np.ndarray, a: np.ndarray, b: np.ndarray, spacing: float, sigma: float) -> None:  # noqa: ANN001
    """The rows of ``--ideal`` for one shape."""
    import trimesh
    from trimesh.proximity import closest_point

    from printprep.mca import mesh_cloud

    def distance(points: np.ndarray) -> float:
        surface = trimesh.sample.sample_surface(mesh_cloud(points).mesh.to_trimesh(), 20_000, seed=3)[0]
        return float(closest_point(truth, surface)[1].mean() / sigma)

    count = np.maximum(1, np.ceil(np.linalg.norm(b - a, axis=1) * 0.5 / spacing)).astype(int)  # one per half spacing
    along = np.concatenate([(np.arange(c) + 0.5) / c for c in count])
    which = np.repeat(np.arange(len(a)), count)
    on_edges = np.unique(np.round(a[which] + along[:, None] * (b - a)[which], 9), axis=0)
    print(f"| {shape} | none | no | {distance(smoothed):.3f} |")
    print(f"| {shape} | none | yes | {distance(np.vstack([smoothed, on_edges])):.3f} |")
    near = edge_distance(smoothed, a, b) / spacing
    for band in (1, 2, 3):
        moved = smoothed.copy()
        m = near < band
        moved[m] = closest_point(truth, smoothed[m])[0]
        print(f"| {shape} | within {band} spacings of an edge ({m.mean():.1%}) | no | {distance(moved):.3f} |")
        print(f"| {shape} | within {band} spacings of an edge ({m.mean():.1%}) | yes | {distance(np.vstack([moved, on_edges])):.3f} |")
    print(f"| {shape} | all | no | {distance(closest_point(truth, smoothed)[0]):.3f} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--shapes", nargs="+", default=["cube", "angle"])
    ap.add_argument("--points", type=int, default=100_000)
    ap.add_argument("--noise", type=float, default=0.0002)
    ap.add_argument("--ideal", action="store_true", help="the mean distance with ideal edges (see above) instead of the bands")
    args = ap.parse_args()
    import trimesh
    from trimesh.proximity import closest_point

    from printprep.mca import mesh_cloud
    from printprep.mca.smoothing import smooth_points

    if args.ideal:
        print("| shape | points put on the truth | exact points on the edges | mean distance, sigma |\n|---|---|---|---|")
    else:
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
        if args.ideal:
            ideal(shape, truth, smoothed, a, b, spacing, sigma)
            continue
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
