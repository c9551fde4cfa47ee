"""Deviation of the mesh from the scan: distances from cloud points to the surface (mm).

trimesh's closest-point query needs about 20 GB for a 540k-face mesh (its candidate
lists), so distances are computed here: candidate faces are those around the point's
nearest vertices and nearest face centroids (KD-trees), and the exact point-triangle
distance is taken over them, vectorised. The surface of a mesh made from the scan
passes through its points, so the candidates hold the nearest face; for very uneven
meshes the result is an upper bound of the true distance.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from printprep.backend import check_geometry
from printprep.errors import InputError
from printprep.mesh import Mesh, face_areas

__all__ = ["deviation", "point_mesh_distance", "point_triangle_distance", "one_sided_distance", "surface_samples", "points_distance", "exact_distance"]

MAX_POINTS = 20000
NEIGHBOURS = 8
ON_VERTEX = 1e-6  # x the diagonal: a point this close to a vertex is on the surface (the MCA's perturbation, see point_mesh_distance)


def point_triangle_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Distance from each point p (k, 3) to triangle (a, b, c) (k, 3 each) (Ericson, Real-Time Collision Detection 5.1.5)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v, w = vb / denom, vc / denom
        closest = a + ab * v[:, None] + ac * w[:, None]  # inside the face
        # edge regions
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    cases = [
        ((d1 <= 0) & (d2 <= 0), a),
        ((d3 >= 0) & (d4 <= d3), b),
        ((d6 >= 0) & (d5 <= d6), c),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * t_ab[:, None]),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * t_ac[:, None]),
        ((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), b + (c - b) * t_bc[:, None]),
    ]
    decided = np.zeros(len(p), bool)
    for mask, point in cases:  # earlier cases take precedence, as in the reference
        m = mask & ~decided
        closest[m] = point[m]
        decided |= m
    bad = ~np.isfinite(closest).all(axis=1)  # degenerate triangles: nearest corner
    if bad.any():
        corners = np.stack([a[bad], b[bad], c[bad]], axis=1)
        k = np.argmin(np.linalg.norm(corners - p[bad][:, None], axis=2), axis=1)
        closest[bad] = corners[np.arange(len(k)), k]
    return np.linalg.norm(p - closest, axis=1)


def point_mesh_distance(mesh: Mesh, points: np.ndarray, *, neighbours: int = NEIGHBOURS) -> np.ndarray:
    """(n,) distance from each point to the mesh surface (see the module docstring).

    A point within ON_VERTEX x the diagonal of a face's vertex (a scan point the mesh passes
    through, most of them for a mesh printprep made) takes that distance: the true one is
    between 0 and it. Only the others are measured against triangles."""
    v, f = mesh.vertices, mesh.faces
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(points) == 0:
        return np.zeros(0)
    used = np.arange(len(v))
    if len(f):  # a vertex no face uses is not on the surface
        on = np.zeros(len(v), bool)
        on[f.ravel()] = True
        used = np.nonzero(on)[0]
    k = min(neighbours, len(used))
    # unbalanced trees build and query 2-3x faster on scan-like points
    d_v, near_v = cKDTree(v[used], balanced_tree=False, compact_nodes=False).query(points, k=k)
    d_v, near_v = d_v.reshape(len(points), -1), used[near_v.reshape(len(points), -1)]
    best = d_v[:, 0].copy()
    rest = np.nonzero(best > ON_VERTEX * mesh.diagonal)[0]
    if len(rest) == 0 or len(f) == 0:
        return best
    p, near_v = points[rest], near_v[rest]
    part = np.full(len(p), np.inf)
    centroids = v[f].mean(axis=1)
    kc = min(neighbours, len(f))
    _, near_f = cKDTree(centroids, balanced_tree=False, compact_nodes=False).query(p, k=kc)
    near_f = near_f.reshape(len(p), -1)
    # faces of the nearest face centroids
    for j in range(near_f.shape[1]):
        tri = f[near_f[:, j]]
        part = np.minimum(part, point_triangle_distance(p, v[tri[:, 0]], v[tri[:, 1]], v[tri[:, 2]]))
    # faces around the nearest vertices (each vertex's fan, padded to its largest size), over
    # the faces that touch one of those vertices only
    needed = np.zeros(len(v), bool)
    needed[near_v.ravel()] = True
    touching = np.nonzero(needed[f].any(axis=1))[0]
    corners = f[touching].ravel()
    order = np.argsort(corners, kind="stable")
    ptr = np.concatenate([[0], np.cumsum(np.bincount(corners, minlength=len(v)))])
    for j in range(near_v.shape[1]):
        vid = near_v[:, j]
        start, count = ptr[vid], ptr[vid + 1] - ptr[vid]
        for s in range(int(count.max(initial=0))):
            has = count > s
            if not has.any():
                break
            idx = np.nonzero(has)[0]
            tri = f[touching[order[start[idx] + s] // 3]]
            d = point_triangle_distance(p[idx], v[tri[:, 0]], v[tri[:, 1]], v[tri[:, 2]])
            part[idx] = np.minimum(part[idx], d)
    best[rest] = np.minimum(best[rest], part)
    return best


def deviation(mesh: Mesh, points_mm: np.ndarray, *, tolerance_mm: float, max_points: int = MAX_POINTS, seed: int = 0) -> dict[str, Any]:
    """Point-to-surface distances for up to ``max_points`` cloud points (a fixed random subset): exact, by libigl
    (``exact_distance``; 20k points to an 83k-face part 0.17-0.20 s, where ``point_mesh_distance`` took 1.1 s and
    overstated a few by up to 2e-3 mm), or by ``point_mesh_distance`` for a mesh libigl must not be given."""
    pts = np.asarray(points_mm, dtype=float).reshape(-1, 3)
    if len(pts) > max_points:
        pts = pts[np.sort(np.random.default_rng(seed).choice(len(pts), max_points, replace=False))]
    try:
        check_geometry(mesh, "deviation")
        dist = exact_distance(pts, mesh)[0] if len(pts) else np.zeros(0)
    except InputError:  # no faces, or coordinates out of range: the numpy measure
        dist = point_mesh_distance(mesh, pts)
    return {
        "points_used": int(len(pts)),
        "points": pts,
        "distance_mm": dist,
        "mean_mm": float(dist.mean()),
        "rms_mm": float(np.sqrt((dist**2).mean())),
        "p95_mm": float(np.percentile(dist, 95)),
        "max_mm": float(dist.max()),
        "tolerance_mm": tolerance_mm,
        "share_within": float((dist <= tolerance_mm).mean()),
    }


def one_sided_distance(sampled: Mesh, target: Mesh, *, far: float | None = None, near: float | None = None, seed: int = 0) -> dict[str, Any]:
    """How far ``sampled``'s surface lies from ``target``'s, one-sided: every vertex of ``sampled`` and twice as
    many points on its faces (``surface_samples``), each to its nearest point of
    ``target`` (libigl's exact point-to-triangle distance over an AABB tree, on every core): {"max", "mean",
    "RMS", "n_samples"} in the meshes' units, and "far": the (k, 3) samples farther than ``far`` from ``target``
    (none when ``far`` is None). With ``near`` too, and far points found: "near", the samples whose nearest point
    on ``target`` lies within ``near`` of a far point, and the largest distance and the sum of the distances of
    the others ("rest_max", "rest_sum"), so that a target changed only there can be measured again at those
    samples (``points_distance``).

    (PyMeshLab's one-sided Hausdorff distance, the same kind of samples and the same exact distance, took 6.5-7.5 s
    in two child processes where this takes 4.7-4.9 s: 2.2M samples of a 1.44M-face smoothed torus to its
    143k-face simplification, the same largest distance.)"""
    for mesh in (sampled, target):
        check_geometry(mesh, "deviation")
    samples = np.vstack([sampled.vertices, surface_samples(sampled, 2 * len(sampled.vertices), seed=seed)])
    distances, closest = exact_distance(samples, target)
    out: dict[str, Any] = {"max": float(distances.max()), "mean": float(distances.mean()), "RMS": float(np.sqrt((distances**2).mean())),
                           "n_samples": len(samples), "far": samples[distances > far] if far is not None else np.zeros((0, 3))}
    if near is not None and len(out["far"]):
        close = np.isfinite(cKDTree(out["far"]).query(closest, distance_upper_bound=near)[0])
        out.update(near=samples[close], rest_max=float(distances[~close].max(initial=0.0)), rest_sum=float(distances[~close].sum()))
    return out


def surface_samples(mesh: Mesh, n: int, *, seed: int = 0) -> np.ndarray:
    """(n, 3) points on ``mesh``'s faces, uniform by area and stratified: the faces' areas laid end to end and
    cut into ``n`` equal steps, one point in each step, at a random place in its face (so every face at least
    1/n of the area gets a point). (trimesh's ``sample_surface``, uniform but not stratified, took 2.3 s for
    1.44M points on a 1.44M-face mesh, this 0.9 s.)"""
    v, f = mesh.vertices, mesh.faces
    rng = np.random.default_rng(seed)
    ends = np.cumsum(face_areas(v, f))
    faces = np.minimum(np.searchsorted(ends, (np.arange(n) + rng.random()) * (ends[-1] / n)), len(f) - 1)
    r1, r2 = rng.random((2, n))
    s = np.sqrt(r1)
    return (v[f[faces, 0]] * (1 - s)[:, None] + v[f[faces, 1]] * (s * (1 - r2))[:, None]
            + v[f[faces, 2]] * (s * r2)[:, None])


def points_distance(points: np.ndarray, target: Mesh) -> dict[str, float]:
    """How far each of ``points`` ((k, 3)) lies from ``target``'s surface, exact point-to-triangle (libigl):
    {"max", "mean", "n_samples"}."""
    check_geometry(target, "deviation")
    if not len(points):
        return {"max": 0.0, "mean": 0.0, "n_samples": 0.0}
    distances = exact_distance(np.asarray(points, dtype=np.float64).reshape(-1, 3), target)[0]
    return {"max": float(distances.max()), "mean": float(distances.mean()), "n_samples": float(len(distances))}


def exact_distance(points: np.ndarray, mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """((n,) distances, (n, 3) nearest points) of ``points`` on ``mesh``'s faces: libigl's exact point-to-triangle
    distance over an AABB tree, on every core."""
    import igl

    squared, _, closest = igl.point_mesh_squared_distance(np.ascontiguousarray(points, dtype=np.float64),
                                                          np.ascontiguousarray(mesh.vertices, dtype=np.float64),
                                                          np.ascontiguousarray(mesh.faces, dtype=np.int64))
    return np.sqrt(np.asarray(squared).ravel()), np.asarray(closest)
