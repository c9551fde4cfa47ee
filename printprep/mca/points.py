"""The cloud before the MCA: thinning, and the checks that refuse what cannot be meshed.

Takes an (n, 3) array; ``check_cloud`` raises an InputError naming what is wrong (too few points, all
on one line, more than memory holds) before any triangulation starts.
"""

from __future__ import annotations

import numpy as np

from printprep.errors import InputError
from printprep.io.claims import available_memory
from printprep.mca.tuning import BYTES_PER_POINT

__all__ = ["prepare_points", "check_cloud", "check_memory", "MIN_POINTS"]

MIN_POINTS = 4


def prepare_points(points: np.ndarray, *, max_points: int | None = None, voxel: float | None = None, seed: int = 0) -> tuple[np.ndarray, dict[str, int]]:
    """Thin a cloud: keep the first point of each voxel of size ``voxel``, then at most ``max_points``
    chosen at random (fixed seed); returns (points, {"before": n, "after": m})."""
    info = {"before": len(points)}
    if voxel:
        if voxel <= 0 or not np.isfinite(voxel):
            raise InputError(f"--voxel {voxel:g} must be a positive length")
        keys = np.floor((points - points.min(axis=0)) / voxel).astype(np.int64)
        _, first = np.unique(keys, axis=0, return_index=True)
        points = points[np.sort(first)]
    if max_points and len(points) > max_points:
        if max_points < MIN_POINTS:
            raise InputError(f"--max-points {max_points} is below the {MIN_POINTS} points meshing needs")
        idx = np.random.default_rng(seed).choice(len(points), max_points, replace=False)
        points = points[np.sort(idx)]
    info["after"] = len(points)
    return points, info


def check_memory(n: int) -> None:
    """Refuse up front a cloud whose triangulation would not fit in memory, saying how to thin it."""
    need = n * BYTES_PER_POINT
    avail = available_memory()
    if avail is not None and need > 0.8 * avail:
        fit = int(0.8 * avail / BYTES_PER_POINT)
        raise InputError(
            f"meshing {n:,} points needs about {need / 2**30:.1f} GiB and {avail / 2**30:.1f} GiB is available; "
            f"thin the cloud with --max-points {fit:,} or --voxel SIZE"
        )


def check_cloud(points: np.ndarray) -> None:
    """An InputError for a cloud (distinct points) that spans no area or volume, or would not fit in memory."""
    n = len(points)
    if n == 1:
        raise InputError(f"all points are identical (1 distinct point); meshing needs at least {MIN_POINTS} distinct points")
    if n < MIN_POINTS:
        raise InputError(f"the cloud has {n} distinct points; meshing needs at least {MIN_POINTS} (a tetrahedron)")
    centred = points - points.mean(axis=0)
    scale = np.abs(centred).max()
    if not np.isfinite(scale):
        raise InputError("coordinates overflow double precision; rescale the cloud (--units/--scale)")
    if scale == 0:
        raise InputError(f"all {n} points are identical; meshing needs points that span an area or a volume")
    sv = np.linalg.svd(centred[:: max(1, n // 100_000)] / scale, compute_uv=False)
    if sv[1] <= 1e-9 * sv[0]:
        raise InputError(f"all {n} points lie on one line; meshing needs points that span an area or a volume")
    check_memory(n)
