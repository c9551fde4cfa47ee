"""Local wall thickness by ray casting: from points on the surface, inward along the normal.

PyMeshLab's shape diameter function averages a wide cone of rays and reads a 20 mm
cube as about 11 mm, so the report casts single inward rays instead: a 20 mm cube
reads 20.0 mm. The rays go through manifold3d's BVH (trimesh's rtree path took 105 s
for 2,000 rays on a 540k-face mesh). Points are sampled uniformly by area, so
shares of samples are shares of surface area.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from printprep.mesh import Mesh

__all__ = ["thickness"]

SAMPLES = 2000
FIRST_SEGMENT = 0.01  # of the ray's reach: the first piece each ray is cast in
CREASE_SHARE = 0.05  # of the minimum wall: rays start this far inside


def thickness(mesh: Mesh, *, min_wall_mm: float, samples: int = SAMPLES, seed: int = 0) -> dict[str, Any]:
    """Thickness at ``samples`` surface points; the share thinner than ``min_wall_mm`` and where."""
    import trimesh

    tm = mesh.to_trimesh()
    pts, face_idx = trimesh.sample.sample_surface(tm, samples, seed=seed)
    normals = tm.face_normals[face_idx]
    reach = 2.0 * max(tm.scale, 1e-12)
    # start a little inside the wall: a ray from exactly on the surface meets the
    # neighbouring faces of a sharp crease first and reads it as a micron-thin wall
    start = max(1e-6 * reach, CREASE_SHARE * min_wall_mm)
    origins = pts - normals * start
    solid, _ = mesh.to_manifold()
    depth = np.full(len(pts), np.nan)
    if solid is not None:
        depth = _first_hits(solid, origins, -normals, reach, first=max(4.0 * min_wall_mm, FIRST_SEGMENT * reach)) + start
    valid = np.isfinite(depth)
    thin = valid & (depth < min_wall_mm)
    spots = _thin_spots(pts[thin], depth[thin], min_wall_mm)
    return {
        "min_wall_mm": min_wall_mm,
        "samples": int(len(pts)),
        "points": pts,
        "thickness_mm": depth,
        "share_thin": float(thin.sum() / max(valid.sum(), 1)),
        "min_mm": float(np.nanmin(depth)) if valid.any() else None,
        "median_mm": float(np.nanmedian(depth)) if valid.any() else None,
        "thin_spots": spots,
    }


def _first_hits(solid: Any, origins: np.ndarray, directions: np.ndarray, reach: float, *, first: float) -> np.ndarray:
    """Distance to the first surface along each ray, within ``reach`` (NaN: none).

    manifold3d returns every hit of a segment, and a segment through the whole part
    costs 30x a short one (0.65 ms against 0.02 ms on a 32k-face Spot); so each ray is
    cast in consecutive pieces, ``first`` long and then 4x longer each time, and stops at
    its first piece with a hit: the same first hit as one long segment.
    """
    depth = np.full(len(origins), np.nan)
    todo = np.arange(len(origins))
    lo, hi = 0.0, min(first, reach)
    while len(todo) and lo < reach:
        a = origins[todo] + directions[todo] * lo
        b = origins[todo] + directions[todo] * hi
        found = np.zeros(len(todo), bool)
        for k, (o, e) in enumerate(zip(a.tolist(), b.tolist(), strict=True)):
            hits = solid.ray_cast(o, e)
            if hits:
                depth[todo[k]] = lo + hits[0].distance * (hi - lo)
                found[k] = True
        todo = todo[~found]
        lo, hi = hi, min(4.0 * hi, reach)
    return depth


def _thin_spots(points: np.ndarray, depth: np.ndarray, min_wall: float, limit: int = 10) -> list[dict[str, Any]]:
    """Thin samples grouped on a grid of 5 x the minimum wall: where to look."""
    if len(points) == 0:
        return []
    cell = 5.0 * min_wall
    keys = np.floor(points / cell).astype(np.int64)
    uniq, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    out = []
    for g in np.argsort(-counts)[:limit]:
        sel = inverse == g
        out.append({"center_mm": points[sel].mean(axis=0).round(3).tolist(), "samples": int(sel.sum()), "min_mm": float(depth[sel].min())})
    return out
