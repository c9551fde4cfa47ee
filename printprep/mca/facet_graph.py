"""The facet graph of a triangulation and each simplex's escape radius.

Takes a ``Triangulation``; gives its ``Dual``: every facet once, as a pair of simplices (or a simplex
and the exterior) with the facet's circumradius. ``Dual.escape`` is, for each simplex, the widest
passage to the exterior, the largest alpha at which a ball of that radius coming from beyond the
convex hull reaches it: carving at any alpha is then one comparison (``regions.carve``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components, minimum_spanning_tree

from printprep.mca.delaunay import FACET_OTHERS, Triangulation, _by_chunks, _facet_radius_block

__all__ = ["Dual", "dual_graph", "adjacency"]


@dataclass
class Dual:
    """Facet adjacency of a triangulation: interior facets (a, b) and hull facets (t)."""

    pair_a: np.ndarray
    pair_b: np.ndarray
    pair_r: np.ndarray
    hull_t: np.ndarray
    hull_r: np.ndarray
    n: int
    _escape: np.ndarray | None = None
    _exact: tuple[float, float] = (0.0, np.inf)  # the alphas ``_escape`` answers exactly

    def escape(self, lo: float = 0.0, hi: float = np.inf) -> np.ndarray:
        """(n,) for each simplex, the widest passage to the exterior: the largest alpha at which
        carving reaches it (the maximum over paths of the smallest facet radius), exact for every
        alpha in [lo, hi] (``prepare_escape``): a radius under lo may read lo, one over hi inf.
        Found for every alpha if what was prepared does not cover [lo, hi]."""
        if self._escape is None or not (self._exact[0] <= lo and hi <= self._exact[1]):
            self.prepare_escape(0.0, np.inf)
        assert self._escape is not None
        return self._escape

    def prepare_escape(self, lo: float, hi: float) -> None:
        """Find the escape radii exact for the alphas in [lo, hi] only: at 270k points 0.62 s for
        [2, 8] spacings, against 1.0-1.3 s for all (``_escape_radius``)."""
        self._escape, self._exact = _escape_radius(self, lo, hi), (lo, hi)


def dual_graph(tri: Triangulation) -> Dual:
    """Every facet once, with its circumradius in cloud units."""
    t_idx, radius, other = _by_chunks(_dual_block, np.arange(tri.n_simplices), tri)  # both cores: 0.64 -> 0.4 s at 270k
    inner, hull = np.flatnonzero(other >= 0), np.flatnonzero(other < 0)
    return Dual(t_idx[inner], other[inner], radius[inner] * tri.scale, t_idx[hull], radius[hull] * tri.scale, tri.n_simplices)


def _dual_block(tri: Triangulation, tets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(simplex, facet radius, neighbour) of the given simplices' facets toward higher-numbered neighbours or the hull."""
    nb = tri.neighbors[tets]
    t_loc, j = np.nonzero((nb > tets[:, None]) | (nb < 0))
    facets = tri.simplices[tets[t_loc][:, None], FACET_OTHERS[tri.dim][j]]
    return tets[t_loc], _facet_radius_block(tri.coords, facets), nb[t_loc, j]


def _escape_radius(dual: Dual, lo: float = 0.0, hi: float = np.inf) -> np.ndarray:
    """Widest-path values from the exterior (node n) by a maximum spanning tree, exact in [lo, hi].

    The widest path between two nodes runs along the maximum spanning tree, so one tree and
    one pass down it give every simplex's value: carving at any alpha is then a comparison
    (``carve``), instead of a connected-components pass per alpha. Only the facets between
    lo and hi need the tree: a path through facets no wider than lo escapes at most at lo,
    whatever else it crosses, so they are left out (a simplex the tree then does not reach
    reads lo); the simplices joined through facets wider than hi pass together at every alpha
    up to hi, so each such piece is one node (the exterior's reads inf). At 270k points, for
    [2, 8] spacings: 1.0M of the 3.6M facets, 0.5M nodes of 1.8M.
    """
    n = dual.n
    hull_r = np.full(n, -np.inf)
    np.maximum.at(hull_r, dual.hull_t, dual.hull_r)
    hull_t = np.nonzero(hull_r > -np.inf)[0]
    r = np.concatenate([dual.pair_r, hull_r[hull_t]])
    rows = np.concatenate([dual.pair_a, hull_t])
    cols = np.concatenate([dual.pair_b, np.full(len(hull_t), n)])
    if np.isfinite(hi):
        wide = r > hi
        at = np.flatnonzero(wide)  # (masks by index: one scan of the facets each, not two or three)
        _, node = connected_components(adjacency(rows[at], cols[at], n + 1), directed=False)
        at = np.flatnonzero((r > lo) & ~wide)
        rows, cols, r = node[rows[at]], node[cols[at]], r[at]
        at = np.flatnonzero(rows != cols)
        rows, cols, r = rows[at], cols[at], r[at]
        value = _widest_from(rows, cols, r, int(node.max()) + 1, int(node[n]))
        value[node[n]] = np.inf
        value = value[node[:n]]
    else:
        if lo > 0:
            keep = np.flatnonzero(r > lo)
            rows, cols, r = rows[keep], cols[keep], r[keep]
        value = _widest_from(rows, cols, r, n + 1, n)[:n]
    value[value < lo] = lo  # (not reached: -inf)
    return value


def _widest_from(rows: np.ndarray, cols: np.ndarray, r: np.ndarray, n: int, root: int) -> np.ndarray:
    """(n,) the widest-path value from ``root`` to each node over the edges (rows, cols) of width r;
    -inf where no path leads (the root itself: inf)."""
    finite = np.isfinite(r)
    cap = 2.0 * (r[finite].max() if finite.any() else 1.0) + 1.0  # degenerate facets pass at any alpha
    weight = -np.minimum(r, cap)  # negative and never zero (scipy drops zero weights): maximum tree
    tree = minimum_spanning_tree(adjacency(rows, cols, n, weight), overwrite=True)
    order, parent = breadth_first_order(tree, root, directed=False)  # (given the CSR as it is: 0.05-0.1 s less than from COO)
    row = np.repeat(np.arange(n), np.diff(tree.indptr))
    child = np.where(parent[row] == tree.indices, row, tree.indices)
    up = np.full(n, np.inf)  # the facet radius on the way to the parent
    up[child] = np.where(-tree.data >= cap, np.inf, -tree.data)
    # Down the tree level by level: in breadth-first order each level is one slice, after its parents,
    # whose positions never decrease (3,100 levels at 270k points: 0.1 s, half what pointer jumping took).
    position = np.empty(n, np.int64)
    position[order] = np.arange(len(order))
    above = position[np.maximum(parent[order], 0)]  # the root (first) has none: 0
    value = up[order]
    start = 1
    while start < len(order):
        stop = int(np.searchsorted(above, start))  # the first whose parent is in this level
        value[start:stop] = np.minimum(value[start:stop], value[above[start:stop]])
        start = stop
    out = np.full(n, -np.inf)
    out[order] = value
    return out


def adjacency(rows: np.ndarray, cols: np.ndarray, n: int, weights: np.ndarray | None = None) -> csr_matrix:
    """(n, n) CSR matrix of the edges (rows, cols), each given once. The dual graph's edge lists come
    with their rows in a few sorted runs, which a stable sort merges in one pass: faster than scipy's
    coo -> csr, which also sums duplicates there are none of (270k points: 0.2 s less per graph)."""
    order = np.argsort(rows, kind="stable")
    indptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    data = np.ones(len(rows), np.int8) if weights is None else weights[order]
    return csr_matrix((data, cols[order], indptr), shape=(n, n))
