"""Cleaning a scan before meshing: stray points, the table the part stood on, the clutter around it.

Each step takes an (n, 3) cloud and gives the points it keeps and how many it removed, so the user is
told what was taken away:

- ``crop``: only the points inside a box (``--crop xmin,ymin,zmin,xmax,ymax,zmax``, the cloud's units);
- ``remove_outliers``: statistical outlier removal, as PCL's filter: a point whose mean distance to its
  OUTLIER_NEIGHBOURS nearest points is more than OUTLIER_SIGMAS standard deviations above the cloud's mean;
- ``remove_plane``: the dominant plane, found by RANSAC (Fischler and Bolles 1981) on a subsample and
  refined on all the points, removed when it holds at least PLANE_SHARE of them (a table or a floor);
- ``largest_cluster``: the largest piece of the cloud whose points are joined by steps of at most
  CLUSTER_SPACINGS times the median point spacing (the part, without what stood around it). With a table
  removed, the pieces standing on it come first, as in PCL's tabletop segmentation: those most of whose
  points lie over the table (inside its outline, seen along its normal), not a wall behind it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.sparse.csgraph import connected_components
from scipy.spatial import Delaunay, cKDTree

from printprep.errors import InputError

__all__ = ["clean_points", "crop", "remove_outliers", "remove_plane", "largest_cluster"]

OUTLIER_NEIGHBOURS, OUTLIER_SIGMAS = 16, 2.0
PLANE_TRIALS = 400  # RANSAC candidates; with a plane holding half the points, 400 miss it with probability 0.875**400
PLANE_SAMPLE = 20_000  # points the candidates are scored on
PLANE_SPACINGS = 2.0  # a point within this many median spacings of the plane is on it
PLANE_SHARE = 0.2  # the dominant plane is removed when it holds at least this share of the points
CLUSTER_SPACINGS = 4.0


def crop(points: np.ndarray, box: tuple[float, ...]) -> np.ndarray:
    if len(box) != 6:
        raise InputError(f"--crop takes six numbers xmin,ymin,zmin,xmax,ymax,zmax, got {len(box)}")
    lo, hi = np.asarray(box[:3], float), np.asarray(box[3:], float)
    if not (lo < hi).all():
        raise InputError(f"--crop: the box's minimum {lo.tolist()} must be below its maximum {hi.tolist()}")
    return np.asarray(((points >= lo) & (points <= hi)).all(axis=1))


def _spacing(tree: cKDTree, points: np.ndarray) -> float:
    sample = points[:: max(1, len(points) // 20_000)]
    d, _ = tree.query(sample, k=2)
    return float(np.median(d[:, 1]))


def remove_outliers(points: np.ndarray, tree: cKDTree) -> np.ndarray:
    k = min(OUTLIER_NEIGHBOURS + 1, len(points))
    d, _ = tree.query(points, k=k)
    mean = d[:, 1:].mean(axis=1)
    return np.asarray(mean <= mean.mean() + OUTLIER_SIGMAS * mean.std())


def remove_plane(points: np.ndarray, spacing: float, seed: int = 0) -> tuple[np.ndarray, dict[str, Any] | None]:
    """(keep mask, the plane {normal, offset, points} or None when no plane holds PLANE_SHARE of the points)."""
    rng = np.random.default_rng(seed)
    sample = points[rng.choice(len(points), min(PLANE_SAMPLE, len(points)), replace=False)]
    tri = sample[rng.integers(0, len(sample), size=(PLANE_TRIALS, 3))]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(normals, axis=1)
    ok = length > 0
    normals, tri = normals[ok] / length[ok, None], tri[ok]
    offsets = np.einsum("ij,ij->i", normals, tri[:, 0])
    tol = PLANE_SPACINGS * spacing
    scores = np.array([(np.abs(sample @ n - o) <= tol).sum() for n, o in zip(normals, offsets, strict=True)])
    if len(scores) == 0:
        return np.ones(len(points), bool), None
    best = int(np.argmax(scores))
    on = np.abs(points @ normals[best] - offsets[best]) <= tol
    # refine: the least-squares plane of the inliers, then the inliers again
    centre = points[on].mean(axis=0)
    normal = np.linalg.svd(points[on] - centre, full_matrices=False)[2][-1]
    on = np.abs((points - centre) @ normal) <= tol
    if on.mean() < PLANE_SHARE:
        return np.ones(len(points), bool), None
    u = np.linalg.svd(points[on] - centre, full_matrices=False)[2][:2]  # the plane's own axes
    outline = Delaunay((points[on][:: max(1, on.sum() // 20_000)] - centre) @ u.T)
    return ~on, {"normal": normal.tolist(), "offset": float(normal @ centre), "points": int(on.sum()), "outline": (centre, u, outline)}


def largest_cluster(points: np.ndarray, spacing: float, table: tuple[np.ndarray, np.ndarray, Any] | None = None) -> np.ndarray:
    tree = cKDTree(points)
    pairs = tree.query_pairs(CLUSTER_SPACINGS * spacing, output_type="ndarray")
    from scipy.sparse import coo_matrix

    n = len(points)
    graph = coo_matrix((np.ones(len(pairs), np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    count, labels = connected_components(graph, directed=False)
    sizes = np.bincount(labels, minlength=count).astype(float)
    if table is not None:
        centre, axes, outline = table
        over = outline.find_simplex((points - centre) @ axes.T) >= 0
        standing = np.bincount(labels, weights=over, minlength=count) > 0.5 * sizes
        if standing.any():
            sizes[~standing] = -1
    return labels == int(np.argmax(sizes))


def clean_points(
    points: np.ndarray, *, outliers: bool = False, plane: bool = False, cluster: bool = False, box: tuple[float, ...] | None = None,
) -> tuple[np.ndarray, dict[str, Any]]:
    """The cloud after the asked cleaning steps, in the order crop, outliers, plane, cluster, and what each removed."""
    report: dict[str, Any] = {"before": len(points)}
    table: tuple[np.ndarray, np.ndarray, Any] | None = None
    if box is not None:
        keep = crop(points, box)
        report["cropped"] = int((~keep).sum())
        points = points[keep]
    for step, asked in (("outliers", outliers), ("plane", plane), ("cluster", cluster)):
        if not asked:
            continue
        if len(points) < 8:
            raise InputError(f"cleaning left {len(points)} points; loosen --crop or leave out a cleaning option")
        tree = cKDTree(points)
        spacing = _spacing(tree, points)
        if step == "outliers":
            keep = remove_outliers(points, tree)
            report["outliers_removed"] = int((~keep).sum())
        elif step == "plane":
            keep, found = remove_plane(points, spacing)
            report["plane_removed"] = int((~keep).sum())
            report["plane"] = None if found is None else {k: v for k, v in found.items() if k != "outline"}
            table = found["outline"] if found is not None else None
        else:
            keep = largest_cluster(points, spacing, table)
            report["clutter_removed"] = int((~keep).sum())
        points = points[keep]
    report["after"] = len(points)
    return points, report
