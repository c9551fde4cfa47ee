"""Which simplices are solid: the paper's rule, carving from outside, voids and regions.

Takes a ``Dual`` (``facet_graph``) and gives boolean masks over the simplices:

* ``paper_solid``: the paper's rule, ``kept = circumradius <= alpha``;
* ``carve``: a simplex is outside when a ball of radius alpha reaches it from beyond the convex hull
  through facets wider than alpha; every simplex the paper keeps stays solid and the regions they
  enclose are filled, so a carved solid has no voids;
* ``fill_voids`` and ``drop_small_regions``: MATLAB's HoleThreshold and RegionThreshold.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import connected_components

from printprep.mca.delaunay import Triangulation
from printprep.mca.facet_graph import Dual, adjacency

__all__ = ["carve", "paper_solid", "fill_voids", "solid_components", "drop_small_regions"]


def carve(dual: Dual, alpha: float) -> np.ndarray:
    """Solid mask: every simplex not reachable from outside through facets wider than alpha."""
    return dual.escape(alpha, alpha) <= alpha


def paper_solid(tri: Triangulation, alpha: float) -> np.ndarray:
    """The paper's rule: keep the simplices whose circumradius is at most alpha."""
    return tri.radius <= alpha


def fill_voids(dual: Dual, solid: np.ndarray, max_size: float = np.inf, size: np.ndarray | None = None) -> np.ndarray:
    """Solid with the enclosed non-solid regions (not connected to the exterior) filled.

    With ``max_size`` only voids up to that volume (area in 2D) are filled.
    """
    empty = ~solid
    index = np.append(np.cumsum(empty) - 1, 0)  # the empty simplices numbered 0..k-1, the exterior k: the graph holds only them
    k = index[-1] = int(empty.sum())
    m = np.flatnonzero(empty[dual.pair_a] & empty[dual.pair_b])  # (by index: one scan of the facets, not two)
    h = dual.hull_t[empty[dual.hull_t]]
    rows = np.concatenate([index[dual.pair_a[m]], index[h]])
    cols = np.concatenate([index[dual.pair_b[m]], np.full(len(h), k)])
    _, labels = connected_components(adjacency(rows, cols, k + 1), directed=False)
    void = labels[:k] != labels[k]  # of the empty simplices
    if np.isfinite(max_size) and void.any():
        assert size is not None
        vol = np.bincount(labels[:k][void], weights=size[empty][void], minlength=labels.max() + 1)
        void &= vol[labels[:k]] <= max_size
    out = solid.copy()
    out[empty] = void
    return out


def solid_components(dual: Dual, solid: np.ndarray) -> tuple[int, np.ndarray]:
    """Connected regions of solid simplices (through shared facets); labels -1 for non-solid."""
    index = np.cumsum(solid) - 1  # solid simplices numbered 0..k-1: the graph holds only them
    k = int(solid.sum())
    if k == 0:
        return 0, np.full(len(solid), -1)
    m = np.flatnonzero(solid[dual.pair_a] & solid[dual.pair_b])
    count, labels = connected_components(adjacency(index[dual.pair_a[m]], index[dual.pair_b[m]], k), directed=False)
    return int(count), np.where(solid, labels[np.maximum(index, 0)], -1)


def drop_small_regions(
    dual: Dual, solid: np.ndarray, size: np.ndarray, min_size: float, components: tuple[int, np.ndarray] | None = None
) -> tuple[np.ndarray, int]:
    """Solid without the regions smaller than ``min_size``; returns (solid, regions dropped).

    ``components``: ``solid_components`` of a solid that this one is, less simplices whose
    removal split no region (``uncover``'s)."""
    count, labels = solid_components(dual, solid) if components is None else components
    if count == 0:
        return solid, 0
    vol = np.bincount(labels[solid], weights=size[solid], minlength=count)
    small = (vol < min_size) & (np.bincount(labels[solid], minlength=count) > 0)
    if not small.any():
        return solid, 0
    out = solid.copy()
    out[solid] = ~small[labels[solid]]
    return out, int(small.sum())
