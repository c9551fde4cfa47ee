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

from printprep.mesh import Mesh

__all__ = ["deviation", "point_mesh_distance", "point_triangle_distance"]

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
    """Point-to-surface distances for up to ``max_points`` cloud points (a fixed random subset)."""
    pts = np.asarray(points_mm, dtype=float)
    if len(pts) > max_points:
        pts = pts[np.sort(np.random.default_rng(seed).choice(len(pts), max_points, replace=False))]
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
