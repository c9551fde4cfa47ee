"""Deviation of the mesh from the scan: distances from cloud points to the surface (mm)."""

from __future__ import annotations

from typing import Any

import numpy as np

from printprep.mesh import Mesh

__all__ = ["deviation"]

MAX_POINTS = 20000


def deviation(mesh: Mesh, points_mm: np.ndarray, *, tolerance_mm: float, max_points: int = MAX_POINTS, seed: int = 0) -> dict[str, Any]:
    """Point-to-surface distances (trimesh closest point) for up to ``max_points`` cloud points."""
    from trimesh.proximity import closest_point

    pts = np.asarray(points_mm, dtype=float)
    if len(pts) > max_points:
        pts = pts[np.sort(np.random.default_rng(seed).choice(len(pts), max_points, replace=False))]
    _, dist, _ = closest_point(mesh.to_trimesh(), pts)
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
