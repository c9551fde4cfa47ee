"""Steps 4-5 of the MCA: which simplices are solid, and the surface that bounds them.

Two ways to pick the solid simplices:

* the paper's rule, ``kept = radius <= alpha`` (``paper_solid``), whose boundary is
  the paper's matrix D: every facet not shared by two kept simplices;
* carving from outside (``carve``): a simplex is outside when it can be reached
  from the exterior of the convex hull through facets whose circumradius exceeds
  alpha (a ball of radius alpha fits through). Every simplex the paper keeps stays
  solid, and the regions they enclose are filled.

For a densely sampled cloud, ``pockets`` then opens the grooves a smaller alpha
reaches, ``make_manifold`` flips simplices until the boundary is a 2-manifold (no
edge with more than two faces, no vertex whose faces form two fans) and fills
enclosed voids, so the boundary is closed and manifold *by construction*, and
``uncover`` removes the boundary simplices that bridge over buried points (each
removal keeps it so).
Everything here works on whole arrays; no Python loop runs over simplices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components, minimum_spanning_tree

from printprep.mca.delaunay import FACET_OTHERS, Triangulation, _by_chunks, _facet_radius_block, facet_radius

LATE_ROUND = 30  # rounds of cheapest-side fixes before carving only
# What a flip costs: a simplex's volume, but at least SLIVER_SHARE of the regular simplex's on its
# longest edge; LARGE_EDGE x alpha: the last-resort removal spares simplices with a longer edge. By volume
# alone, a sliver of four far-apart points is a cheap fill, and the last resort dug out large interior
# tetrahedra: on Spot 20k samples (seeds 1-14) that made faces up to 34 x alpha long, 99th percentile
# 2.8% and 7.9% of the diagonal on two seeds (volume -2.6%). Both rules together: 0.40% and 0.37%.
REGULAR = {2: 4 / np.sqrt(3), 3: 6 * np.sqrt(2)}  # edge^dim / size of the regular triangle, tetrahedron
SLIVER_SHARE = 1e-3
LARGE_EDGE = 4.0
__all__ = [
    "Dual", "dual_graph", "carve", "paper_solid", "boundary_facets", "make_manifold", "pockets", "sample_gap", "VertexStar",
    "boundary_normals", "boundary_normals_after", "outward_normals", "crease_sides", "gaps_and_sides", "creases", "uncover", "drop_small_regions",
]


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
        _, node = connected_components(_adjacency(rows[at], cols[at], n + 1), directed=False)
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
    tree = minimum_spanning_tree(_adjacency(rows, cols, n, weight), overwrite=True)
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


def carve(dual: Dual, alpha: float) -> np.ndarray:
    """Solid mask: every simplex not reachable from outside through facets wider than alpha."""
    return dual.escape(alpha, alpha) <= alpha


def paper_solid(tri: Triangulation, alpha: float) -> np.ndarray:
    """The paper's rule: keep the simplices whose circumradius is at most alpha."""
    return tri.radius <= alpha


def _adjacency(rows: np.ndarray, cols: np.ndarray, n: int, weights: np.ndarray | None = None) -> csr_matrix:
    """(n, n) CSR matrix of the edges (rows, cols), each given once. The dual graph's edge lists come
    with their rows in a few sorted runs, which a stable sort merges in one pass: faster than scipy's
    coo -> csr, which also sums duplicates there are none of (270k points: 0.2 s less per graph)."""
    order = np.argsort(rows, kind="stable")
    indptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    data = np.ones(len(rows), np.int8) if weights is None else weights[order]
    return csr_matrix((data, cols[order], indptr), shape=(n, n))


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
    _, labels = connected_components(_adjacency(rows, cols, k + 1), directed=False)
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
    count, labels = connected_components(_adjacency(index[dual.pair_a[m]], index[dual.pair_b[m]], k), directed=False)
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


def _open_facets(tri: Triangulation, solid: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """(len(tets), dim+1) which facets of each simplex face a non-solid simplex or the hull."""
    return ~np.append(solid, False)[tri.across[tets]]


def _boundary_simplices(tri: Triangulation, solid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(simplex, local facet) of every facet between the solid and the rest, simplex by simplex."""
    inside = np.nonzero(solid)[0]
    t_loc, j = np.nonzero(_open_facets(tri, solid, inside))
    return inside[t_loc], j


def _distinct(ordered: np.ndarray) -> np.ndarray:
    """The distinct values of a sorted array (np.unique without its sort)."""
    return ordered[np.r_[True, ordered[1:] != ordered[:-1]]] if len(ordered) else ordered


def boundary_facets(tri: Triangulation, solid: np.ndarray, tets: np.ndarray | None = None) -> np.ndarray:
    """(f, dim) vertex indices of the facets between solid and non-solid, oriented outward.

    With ``tets``, only the facets of those simplices. The orientation follows from the
    simplex's: FACET_OTHERS[j] runs outward for even j in a positive simplex and for odd j in a
    negative one (2D: the solid on the edge's left). Flat simplices, whose sign means nothing,
    are never solid on the boundary (``make_manifold``); the paper's rule keeps none (radius inf).
    """
    if tets is None:
        t_idx, j_idx = _boundary_simplices(tri, solid)
    else:
        t_loc, j_idx = np.nonzero(solid[tets][:, None] & _open_facets(tri, solid, tets))
        t_idx = tets[t_loc]
    facets = tri.simplices[t_idx[:, None], FACET_OTHERS[tri.dim][j_idx]]
    inward = (j_idx % 2 == 1) == tri.positive[t_idx]
    facets[inward] = facets[inward][:, ::-1]  # reversing a triangle or an edge flips it
    return facets


# -- manifold resolution ----------------------------------------------------
def _edge_keys(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    return np.minimum(a, b) * n + np.maximum(a, b)


def _half_edges(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """(order, sorted keys) of the faces' half-edges (id 3 * face + k, from corner k to corner k + 1)
    by undirected edge: one sort shared by ``singular_edges`` and ``singular_vertices``."""
    keys = _edge_keys(faces, np.roll(faces, -1, axis=1), n_vertices).ravel()
    order = np.argsort(keys)
    return order, keys[order]


def singular_edges(faces: np.ndarray, n_vertices: int, half_edges: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """(k, 2) edges used by more than two boundary faces, by key (``half_edges``: ``_half_edges(faces)``)."""
    _, ks = _half_edges(faces, n_vertices) if half_edges is None else half_edges
    starts = np.nonzero(np.r_[True, ks[1:] != ks[:-1]])[0]
    bad = ks[starts[np.diff(np.r_[starts, len(ks)]) > 2]]
    return np.column_stack([bad // n_vertices, bad % n_vertices])


def singular_vertices(faces: np.ndarray, n_vertices: int, half_edges: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Vertices whose incident faces form more than one fan (edge-manifold input).

    Each corner steps to the next corner round its vertex, in the face across its outgoing
    edge: a permutation whose cycles are the fans. Pointer jumping labels every corner with
    its cycle's smallest corner, and a vertex has as many fans as corners that are their own
    label. (Faces cut off at the edge of a partial surface end their fans' walks there; a
    vertex whose faces are all present is counted exactly.)"""
    if len(faces) == 0:
        return np.zeros(0, np.int64)
    if faces.shape[1] == 2:  # 2D: a vertex on more than two boundary edges
        counts = np.bincount(faces.ravel(), minlength=n_vertices)
        return np.nonzero(counts > 2)[0]
    f = len(faces)
    corners = faces.ravel()
    order, ks = _half_edges(faces, n_vertices) if half_edges is None else half_edges
    run_start = np.r_[True, ks[1:] != ks[:-1]]
    place = np.arange(len(ks)) - np.maximum.accumulate(np.where(run_start, np.arange(len(ks)), 0))
    pair = (place[:-1] % 2 == 0) & (ks[:-1] == ks[1:])  # an edge's half-edges matched two by two
    twin = np.full(3 * f, -1)
    twin[order[:-1][pair]], twin[order[1:][pair]] = order[1:][pair], order[:-1][pair]
    me = np.arange(3 * f)
    g, m = twin // 3, twin % 3
    after = 3 * g + (m + 1) % 3  # the twin runs from the neighbour back to this corner's vertex
    step = np.where(corners[after] == corners, after, 3 * g + m)  # (or, misoriented, the other way)
    step = np.where(twin >= 0, step, me)  # a cut-off fan ends its walk
    label = me.copy()
    longest = int(np.bincount(corners).max())
    for _ in range(max(1, int(np.ceil(np.log2(longest))) + 1)):
        label = np.minimum(label, label[step])
        step = step[step]
    fans = np.bincount(corners[label == me], minlength=n_vertices)
    return np.nonzero(fans > 1)[0]


class VertexStar:
    """Simplices around each vertex (a CSR built once), for local updates (``make_manifold``)."""

    def __init__(self, tri: Triangulation) -> None:
        flat = tri.simplices.ravel()
        owner = np.repeat(np.arange(tri.n_simplices), tri.simplices.shape[1])
        # a vertex-by-simplex CSR matrix: scipy's counting sort, 4x faster than argsort here
        table = coo_matrix((np.ones(len(flat), np.int8), (flat, owner)), shape=(len(tri.coords), tri.n_simplices)).tocsr()
        self.order, self.ptr = table.indices.astype(np.int64), table.indptr.astype(np.int64)
        self._hull: np.ndarray | None = None

    def _around(self, vertices: np.ndarray) -> np.ndarray:
        start, stop = self.ptr[vertices], self.ptr[vertices + 1]
        lengths = stop - start
        if lengths.sum() == 0:
            return np.zeros(0, np.int64)
        idx = np.repeat(start - np.concatenate([[0], np.cumsum(lengths)[:-1]]), lengths) + np.arange(lengths.sum())
        return self.order[idx]

    def tets(self, vertices: np.ndarray) -> np.ndarray:
        return np.unique(self._around(vertices))

    def count(self, vertices: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """(len(vertices),) how many simplices round each vertex ``mask`` holds."""
        lengths = self.ptr[vertices + 1] - self.ptr[vertices]
        inside = mask[self._around(vertices)]
        return np.add.reduceat(inside, np.r_[0, np.cumsum(lengths)[:-1]]) * (lengths > 0) if len(inside) else np.zeros(len(vertices), np.int64)

    def on_hull(self, tri: Triangulation) -> np.ndarray:
        """(n,) the points on the convex hull (on a facet with no simplex beyond), found once."""
        if self._hull is None:
            t, j = np.nonzero(tri.neighbors < 0)
            self._hull = np.zeros(len(tri.coords), bool)
            self._hull[tri.simplices[t[:, None], FACET_OTHERS[tri.dim][j]].ravel()] = True
        return self._hull


def _incidence(tri: Triangulation, elements: np.ndarray, star: VertexStar) -> tuple[np.ndarray, np.ndarray]:
    """(simplex, element) pairs: simplices holding each singular vertex or edge."""
    s = tri.simplices
    ends = np.unique(elements.ravel())
    cand = star.tets(ends)
    if elements.ndim == 1:
        r, c = np.nonzero(np.isin(s[cand], elements))
        return cand[r], np.searchsorted(elements, s[cand[r], c])
    n = len(tri.coords)
    want = _edge_keys(elements[:, 0], elements[:, 1], n)
    order = np.argsort(want)
    d = s.shape[1]
    keys = np.column_stack([_edge_keys(s[cand, i], s[cand, j], n) for i in range(d) for j in range(i + 1, d)])
    pos = np.searchsorted(want[order], keys).clip(max=len(want) - 1)
    r, c = np.nonzero(want[order][pos] == keys)
    return cand[r], order[pos[r, c]]


def _flip_around(
    tri: Triangulation, solid: np.ndarray, elements: np.ndarray, *, mode: str, flipped: np.ndarray, star: VertexStar, fill_limit: float = np.inf,
    late_filled: np.ndarray | None = None, large_edge: float = np.inf,
) -> np.ndarray:
    """Leave one solid and one empty run of simplices around each singular element.

    Around a singular vertex or edge the simplices fall into runs of the same state
    (connected through facets that hold the element). Either every solid run but the
    largest is carved away, or every empty run but the largest is filled, whichever
    changes less volume (each simplex counting at least a share of the regular simplex on its longest
    edge, see SLIVER_SHARE); the exterior counts as an empty run of infinite volume. Before volume,
    the option taking fewer points off the surface (``_samples_lost``), and the one flipping no
    simplex back and forth again. ``flipped``: how often each simplex has changed so far.

    Measured on the 20 mm cube (20k points, 6 seeds; points farther than 0.5% of the diagonal,
    after uncover's rough apexes): 5 -> 3 with the back-and-forth rule, -> 1 with the narrower last
    resort; 100k 1 (0.501%); with noise and at 50k none; Spot, 14 seeds, unchanged (none).
    """
    t_of, e_of = _incidence(tri, elements, star)
    # Fix only elements that share no simplex with a lower-numbered one this round:
    # simultaneous fixes of neighbouring elements undo each other.
    # (Random priorities instead of ids were tried: no faster, and worse surfaces on Spot.)
    # (numbered among the simplices involved only: a round costs what it touches, not the triangulation)
    _, t_local = np.unique(t_of, return_inverse=True)
    owner = np.full(t_local.max(initial=-1) + 1, len(elements))
    np.minimum.at(owner, t_local, e_of)
    free = np.ones(len(elements), bool)
    free[e_of[owner[t_local] != e_of]] = False
    keep_pairs = free[e_of]
    t_of, e_of = t_of[keep_pairs], e_of[keep_pairs]
    n_t = tri.n_simplices
    key = e_of * n_t + t_of
    order = np.argsort(key)
    key_sorted = key[order]
    rows, cols, across = [], [], []
    elem_vertices = elements[e_of][:, None] if elements.ndim == 1 else elements[e_of]
    # holds[:, j]: the facet opposite local vertex j contains the element
    holds = ~(tri.simplices[t_of][:, :, None] == elem_vertices[:, None, :]).any(axis=2)
    for j in range(tri.simplices.shape[1]):
        nb = tri.neighbors[t_of, j]
        ok = holds[:, j] & (nb >= 0)
        k2 = e_of * n_t + np.maximum(nb, 0)
        pos = np.searchsorted(key_sorted, k2).clip(max=len(key_sorted) - 1)
        ok &= key_sorted[pos] == k2
        same = ok & (solid[t_of] == solid[np.maximum(nb, 0)])
        rows.append(np.nonzero(same)[0])
        cols.append(order[pos[same]])
        across.append((np.nonzero(ok & ~same)[0], order[pos[ok & ~same]]))  # (solid, empty) or (empty, solid) pairs
    m = len(t_of)
    r, c = np.concatenate(rows), np.concatenate(cols)
    _, group = connected_components(coo_matrix((np.ones(len(r), np.int8), (r, c)), shape=(m, m)).tocsr(), directed=False)
    longest = _longest_edge(tri, t_of)
    vol = np.where(tri.flat[t_of], 0.0, np.maximum(tri.size[t_of], SLIVER_SHARE * longest**tri.dim / REGULAR[tri.dim]))
    hull_run = ((tri.neighbors[t_of] < 0) & holds).any(axis=1)  # a hull facet at the element: the exterior
    g_vol = np.bincount(group, weights=vol, minlength=group.max() + 1)
    g_hull = np.bincount(group, weights=hull_run & ~solid[t_of], minlength=len(g_vol)) > 0
    g_vol[g_hull] = np.inf
    g_elem = np.zeros(len(g_vol), np.int64)
    g_elem[group] = e_of
    g_solid = np.zeros(len(g_vol), bool)
    g_solid[group] = solid[t_of]
    k = len(elements)
    big_solid, big_empty = np.zeros(k), np.zeros(k)
    np.maximum.at(big_solid, g_elem[g_solid], g_vol[g_solid])
    np.maximum.at(big_empty, g_elem[~g_solid], g_vol[~g_solid])
    tot_solid = np.bincount(g_elem[g_solid], weights=g_vol[g_solid], minlength=k)
    finite_empty = ~g_solid & ~g_hull
    tot_empty = np.bincount(g_elem[finite_empty], weights=g_vol[finite_empty], minlength=k)
    n_inf = np.bincount(g_elem[~g_solid & g_hull], minlength=k)
    cost_fill = np.where(n_inf >= 2, np.inf, np.where(n_inf == 1, tot_empty, tot_empty - big_empty))
    # the run kept at each element: its largest (first largest on ties)
    keep = np.zeros(len(g_vol), bool)
    for state, big in ((True, big_solid), (False, big_empty)):
        sel = np.nonzero(g_solid == state)[0]
        cand = sel[g_vol[sel] == big[g_elem[sel]]]
        _, first = np.unique(g_elem[cand], return_index=True)
        keep[cand[first]] = True
    cost_carve = tot_solid - big_solid
    # hysteresis: an option that would undo an earlier flip is never the cheaper one
    undo = ~keep[group] & (flipped[t_of] > 0)
    if mode == "min":
        cost_carve = np.where(np.bincount(e_of, weights=undo & solid[t_of], minlength=k) > 0, np.inf, cost_carve)
        cost_fill = np.where(np.bincount(e_of, weights=undo & ~solid[t_of], minlength=k) > 0, np.inf, cost_fill)
    if mode in ("carve", "remove"):
        fill = np.zeros(k, bool)
    else:  # the option that takes fewer samples off the surface; of those, the cheaper
        lost_carve, lost_fill = _samples_lost(tri, solid, star, t_of, e_of, ~keep[group] & (solid[t_of] | ~tri.flat[t_of]), k)
        fill = np.isfinite(cost_fill) & (
            ~np.isfinite(cost_carve) | (lost_fill < lost_carve) | ((lost_fill == lost_carve) & (cost_fill < cost_carve))
        )
        # An option that would flip a simplex already flipped twice (back and forth: two fixes undoing
        # each other, an edge's carving and a vertex's filling) loses to one that would not. Without
        # it, such a pair alternates until LATE_ROUND and the last resort takes a point off the surface.
        again = ~keep[group] & (flipped[t_of] >= 2)
        again_carve = np.bincount(e_of, weights=again & solid[t_of], minlength=k) > 0
        again_fill = np.bincount(e_of, weights=again & ~solid[t_of] & ~tri.flat[t_of], minlength=k) > 0
        fill = np.where(again_carve & ~again_fill & (n_inf < 2), True, np.where(again_fill & ~again_carve, False, fill))
    single_solid_run = tot_solid - big_solid == 0  # carving would change nothing
    if mode in ("min", "free"):  # where only one side can act, it acts
        fill |= single_solid_run & np.isfinite(cost_fill)
    if mode == "remove":  # a small hole is filled rather than the element dug out, once per simplex
        late_filled = np.zeros(tri.n_simplices, bool) if late_filled is None else late_filled
        refill = np.bincount(e_of, weights=~keep[group] & ~solid[t_of] & late_filled[t_of], minlength=k) > 0
        fill |= single_solid_run & (cost_fill <= np.maximum(fill_limit, tot_solid)) & ~refill
    change = ~keep[group] & np.where(solid[t_of], ~fill[e_of], fill[e_of])
    if mode == "remove":  # last resort: take the element off the surface, sparing large simplices
        # Where the element has empty runs besides the one kept, only the solid simplices next to them
        # go: the empty runs join round the element, which stays on the surface (taking every solid
        # simplex round a vertex took its point off the surface, up to 0.7% of the diagonal on the cube).
        i, o = (np.concatenate(c) for c in zip(*across, strict=True))
        toward = np.zeros(len(t_of), bool)
        toward[i[solid[t_of[i]] & ~keep[group[o]]]] = True
        some = np.bincount(e_of, weights=toward, minlength=k) > 0
        change |= solid[t_of] & ~fill[e_of] & (longest <= large_edge) & (toward | ~some[e_of])
    if mode == "purge":  # when even that changed nothing
        change = solid[t_of].copy()
    change &= solid[t_of] | ~tri.flat[t_of]  # a flat simplex is never filled: it would be shed again

    out = solid.copy()
    out[t_of[change]] = ~solid[t_of[change]]
    return out


def _samples_lost(
    tri: Triangulation, solid: np.ndarray, star: VertexStar, t_of: np.ndarray, e_of: np.ndarray, changing: np.ndarray, k: int
) -> tuple[np.ndarray, np.ndarray]:
    """(k,) (by carving, by filling) at each element: how many points would leave the surface.

    Carving the solid runs that are not kept can leave a vertex with no solid simplex (cut off,
    outside the part); filling the empty runs, one with no empty simplex (buried). Of the 20 mm
    cube's 15 points farther than 0.5% of the diagonal (20k points, 6 seeds), make_manifold had
    cut off 6 and buried 2. Preferring the option that loses fewer: 14 points, surface p99
    0.31-0.36% -> 0.31-0.33% (with noise 0.33 -> 0.31%), Spot unchanged (0 points, p99 0.10-0.12%),
    the real scans face for face the same. The cut-off points were mostly lost later, when an edge
    and a vertex fix undid each other until the last resort (LATE_ROUND) took the vertex off the
    surface: see ``_flip_around``. ``changing``: the pairs (t_of, e_of) whose simplex the option of
    its state would flip."""
    n, d1 = len(tri.coords), tri.simplices.shape[1]
    lost = []
    for state in (True, False):
        m = changing & (solid[t_of] == state)
        key, count = np.unique(np.repeat(e_of[m], d1) * n + tri.simplices[t_of[m]].ravel(), return_counts=True)  # (element, vertex)
        v = key % n
        gone = count == star.count(v, solid if state else ~solid)
        if not state:  # a point on the convex hull always keeps the outside
            gone &= ~star.on_hull(tri)[v]
        lost.append(np.bincount(key[gone] // n, minlength=k))
    return lost[0], lost[1]


def _longest_edge(tri: Triangulation, tets: np.ndarray) -> np.ndarray:
    """Longest edge of each of the given simplices, in cloud units."""
    q = tri.coords[tri.simplices[tets]]
    d = q.shape[1]
    return np.max([np.linalg.norm(q[:, i] - q[:, j], axis=1) for i in range(d) for j in range(i + 1, d)], axis=0) * tri.scale


def _shed_flat(tri: Triangulation, solid: np.ndarray, tets: np.ndarray | None = None) -> np.ndarray:
    """Flat (zero-volume) simplices may not sit on the boundary: their facets fold onto each other.

    With ``tets``, only those simplices and the flat ones next to them are examined.
    """
    if not tri.flat.any():
        return solid
    solid = solid.copy()
    cand = np.nonzero(tri.flat)[0] if tets is None else tets[tri.flat[tets]]
    for _ in range(100):
        if len(cand) == 0:
            break
        touches = _open_facets(tri, solid, cand).any(axis=1)
        shed = cand[solid[cand] & touches]
        if len(shed) == 0:
            break
        solid[shed] = False
        nxt = tri.neighbors[shed].ravel()
        cand = np.unique(nxt[nxt >= 0])
        cand = cand[tri.flat[cand]]
    return solid


def _singular(
    tri: Triangulation, solid: np.ndarray, star: VertexStar, near: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """(singular edges (k, 2) if any, else singular vertices (k,); vertices to look at later),
    near the given vertices (None: the whole surface). While edges are being fixed, the vertex
    test (approximate there) only nominates vertices for the later local rounds."""
    n = len(tri.coords)
    faces = boundary_facets(tri, solid) if near is None else boundary_facets(tri, solid, star.tets(near))
    half_edges = _half_edges(faces, n) if tri.dim == 3 and len(faces) else None
    verts = singular_vertices(faces, n, half_edges)
    if near is not None:
        verts = verts[np.isin(verts, near)]
    if tri.dim == 3:
        edges = singular_edges(faces, n, half_edges)
        if near is not None and len(edges):
            edges = edges[np.isin(edges, near).any(axis=1)]
        if len(edges):
            return edges, verts
    return verts, np.zeros(0, np.int64)


def make_manifold(
    tri: Triangulation, dual: Dual, solid: np.ndarray, *, alpha: float = np.inf, max_rounds: int = 1000, carved: bool = False,
    star: VertexStar | None = None,
) -> tuple[np.ndarray, int]:
    """Flip simplices until the boundary is a closed 2-manifold; returns (solid, simplices flipped).

    Enclosed voids are filled. Each round fixes the singular edges (then vertices)
    that share no simplex; an option that would undo an earlier flip is avoided, and
    when nothing else helps the smaller solid runs are carved. Only the surroundings
    of the last round's flips are examined again, so a round costs what it changes.

    Why looking near the flips is enough: the first round looks at the whole surface.
    Whether a vertex or edge is singular depends only on the boundary faces through it,
    and a flip changes only the faces of the flipped simplices, whose vertices are all
    looked at next round, with every element still singular. The vertex test is inexact
    only at vertices on a singular edge, and those are looked at again too. (A last look
    at the whole surface, kept until this was measured, found nothing on 14 clouds.)
    ``carved``: the solid came from ``carve``, which leaves no voids, so the first void
    filling is skipped (the result is the same). Once nothing is singular, a point the flips cut
    off the solid is joined back by a tent (``_cover``), before the voids are filled. ``star``: the triangulation's VertexStar, if
    already built.
    """
    start = solid
    star = VertexStar(tri) if star is None else star
    rounds = 0
    flipped = np.zeros(tri.n_simplices, np.int32)  # how often each simplex changed
    late_filled = np.zeros(tri.n_simplices, bool)
    solid = _shed_flat(tri, solid)
    if not carved:  # a carved solid has no voids: every empty simplex was reached from outside
        solid = fill_voids(dual, solid)
    near: np.ndarray | None = None  # None: look at the whole surface
    later = np.zeros(0, np.int64)
    while rounds < max_rounds:
        rounds += 1
        bad, nominated = _singular(tri, solid, star, near)
        later = nominated  # the nominees still singular: they were part of this round's look
        if len(bad) == 0:
            covered = _cover(tri, solid, start, star, alpha)
            filled = fill_voids(dual, _shed_flat(tri, covered))
            grew = np.nonzero(filled != solid)[0]
            solid = filled
            if (filled != covered).any():  # filling voids can make new singularities next to them (tents make none)
                near = np.unique(tri.simplices[grew].ravel())
                continue
            break  # nothing singular is left: see the docstring for why a local look suffices
        late = rounds > LATE_ROUND  # from then on only carving, which must end
        for mode in ("carve", "remove", "purge") if late else ("min", "free", "carve", "remove", "purge"):
            new = _flip_around(
                tri, solid, bad, mode=mode, flipped=flipped, star=star, fill_limit=alpha**tri.dim, late_filled=late_filled,
                large_edge=LARGE_EDGE * alpha,
            )
            if not (new == solid).all():
                break
        near_bad = np.unique(bad.ravel())
        new = _shed_flat(tri, new, star.tets(near_bad))
        changed = np.nonzero(new != solid)[0]
        flipped[changed] += 1
        if late:
            late_filled |= new & ~solid
        near = np.unique(np.concatenate([tri.simplices[changed].ravel(), near_bad, later]))
        solid = new
    return solid, int((solid != start).sum())


def _cover(tri: Triangulation, solid: np.ndarray, before: np.ndarray, star: VertexStar, alpha: float) -> np.ndarray:
    """Join back the points flips cut off the solid (on a simplex of ``before`` and of ``solid`` no longer),
    each by one tent: a simplex solid ``before`` or of circumradius at most ``alpha``, empty now, whose
    only solid neighbour lies across the facet opposite the point. Filled, its three other facets replace that one on the surface: the
    point was on no boundary face, so the surface stays a closed 2-manifold (``uncover`` in reverse).
    The smallest tent per point; tents sharing a vertex wait for the next round.

    Measured on the 20 mm cube: the one point farther than 0.5% of the diagonal at 20k points
    (seed 2, 0.59%) was cut off by the late carve-only rounds, a tent away from the surface."""
    s = tri.simplices
    cut = np.unique(s[before & ~solid])  # only a point of a carved simplex can have been cut off
    for _ in range(100):
        cut = cut[star.count(cut, solid) == 0]
        if len(cut) == 0:
            return solid
        t = star.tets(cut)
        t = t[(before[t] | (tri.radius[t] <= alpha)) & ~solid[t] & ~tri.flat[t]]
        inner = np.append(solid, False)[tri.across[t]]
        one = inner.sum(axis=1) == 1
        t, j = t[one], np.argmax(inner[one], axis=1)
        apex = s[t, j]
        ok = np.isin(apex, cut)
        t, apex = t[ok], apex[ok]
        if len(t) == 0:
            return solid
        rank = np.empty(len(t), np.int64)  # the smallest first; each vertex to its first tent
        rank[np.lexsort((t, tri.size[t]))] = np.arange(len(t))
        first = np.full(len(tri.coords), len(t))
        np.minimum.at(first, apex, rank)
        t, rank = t[first[apex] == rank], rank[first[apex] == rank]
        owner = np.full(len(tri.coords), len(rank))
        np.minimum.at(owner, s[t].ravel(), np.repeat(rank, s.shape[1]))
        go = t[(owner[s[t]] == rank[:, None]).all(axis=1)]
        solid = solid.copy()
        solid[go] = True
    return solid


# -- pockets: grooves a smaller alpha carves ------------------------------------
def pockets(
    tri: Triangulation, dual: Dual, alpha: float, smaller: list[float], *, depth: float, mouth: float, gap: np.ndarray | None = None
) -> np.ndarray:
    """(n,) the solid simplices at ``alpha`` that a smaller alpha carves as pockets open to the outside.

    One alpha must span the widest gap in the sampling, and so it bridges every groove and
    crease narrower than itself. At a smaller alpha a' the carving leaks through those gaps
    into the interior, but it also opens the grooves. Carved at a', the simplices of the
    solid at alpha fall into connected pieces (through facets wider than a'). A piece is a
    pocket, and carved, when it is shallow and open: every simplex lies within ``depth`` x a'
    of a sample (the nearest of its own vertices to its centroid), and its volume is at most
    ``mouth`` x a' x the area of the facets through which it opens to the outside. A leak
    into the interior is deep, or, inside a thin part, holds far more than its small mouth.
    Pockets open to the outside, so carving them leaves no void. Returns the union over the
    given alphas. ``gap``: ``sample_gap(tri)``, if already computed.
    """
    out = np.zeros(dual.n, bool)
    smaller = sorted(a for a in smaller if a < alpha)
    if not smaller:
        return out
    esc = dual.escape(smaller[0], alpha)
    cand = np.nonzero((esc <= alpha) & (esc > smaller[0]))[0]  # carved at the smallest alpha tried
    if len(cand) == 0:
        return out
    near = sample_gap(tri, cand) if gap is None else gap[cand]
    # (the facets are picked by index, not by mask: one scan of the 3.6M at 270k points instead of three)
    wide = np.flatnonzero(dual.pair_r > smaller[0])  # no other facet is passed at any alpha tried
    fa, fb, fr = dual.pair_a[wide], dual.pair_b[wide], dual.pair_r[wide]
    local = np.full(dual.n, -1)
    local[cand] = np.arange(len(cand))
    la, lb = local[fa], local[fb]
    both = np.flatnonzero((la >= 0) & (lb >= 0))
    pa, pb, pr = la[both], lb[both], fr[both]
    # the facets through which candidates open to the outside at alpha: (candidate, radius, simplex,
    # facet); their areas are computed only for the pieces that may be pockets
    outside = esc > alpha
    opens: list[tuple[np.ndarray, ...]] = []
    for here, there, t in ((la, fb, fa), (lb, fa, fb)):
        m = np.flatnonzero((here >= 0) & outside[there])
        opens.append((here[m], fr[m], t[m], -1 - there[m]))  # facet to be found: -1 - neighbour
    on_hull = np.unique(dual.hull_t[local[dual.hull_t] >= 0])
    t_h, j_h = np.nonzero(tri.neighbors[on_hull] < 0)
    r_h = facet_radius(tri.coords, tri.simplices[on_hull[t_h][:, None], FACET_OTHERS[tri.dim][j_h]]) * tri.scale
    opens.append((local[on_hull[t_h]], r_h, on_hull[t_h], j_h))
    t_o, r_o, g_o, j_o = (np.concatenate(column) for column in zip(*opens, strict=True))
    a_o = np.full(len(t_o), np.nan)
    size, esc_c = tri.size[cand], esc[cand]
    touch = np.full(len(cand), -np.inf)  # the widest facet to a simplex set aside
    # From the largest alpha down: pieces only merge as alpha falls, so a piece too deep at one
    # alpha is too deep at every smaller one. Its simplices are set aside, remembering only how
    # wide a facet joins each other simplex to them, and the later passes see little more than
    # the surface's layer.
    for a in reversed(smaller):
        live = esc_c > a
        inner = np.flatnonzero((pr > a) & live[pa] & live[pb])
        number = np.cumsum(live) - 1
        count, piece = connected_components(_adjacency(number[pa[inner]], number[pb[inner]], int(live.sum())), directed=False)
        too_deep = np.zeros(count, bool)
        too_deep[piece[(near[live] > depth * a) | (touch[live] > a)]] = True
        volume = np.bincount(piece, weights=size[live], minlength=count)
        label = np.full(len(cand), -1)
        label[live] = piece
        w = live[t_o] & (r_o > a)
        w[w] = ~too_deep[label[t_o[w]]]
        todo = w & np.isnan(a_o)
        if todo.any():
            j = j_o[todo]
            lookup = j < 0
            j[lookup] = np.argmax(tri.neighbors[g_o[todo][lookup]] == (-1 - j[lookup])[:, None], axis=1)
            a_o[todo] = _facet_area(tri, g_o[todo], j)
        opening = np.bincount(label[t_o[w]], weights=a_o[w], minlength=count)
        pocket = ~too_deep & (volume <= mouth * a * opening)
        out[cand[live][pocket[piece]]] = True
        # set the deep pieces aside: the working set shrinks to the rest
        deep = np.zeros(len(cand), bool)
        deep[live] = too_deep[piece]
        for u, v in ((pa, pb), (pb, pa)):
            m = deep[u] & ~deep[v]
            np.maximum.at(touch, v[m], pr[m])
        rest = ~deep
        renumber = np.cumsum(rest) - 1
        keep = np.flatnonzero(rest[pa] & rest[pb])
        pa, pb, pr = renumber[pa[keep]], renumber[pb[keep]], pr[keep]
        keep = np.flatnonzero(rest[t_o])
        t_o, r_o, g_o, j_o, a_o = renumber[t_o[keep]], r_o[keep], g_o[keep], j_o[keep], a_o[keep]
        keep = np.flatnonzero(rest)
        cand, near, size, esc_c, touch = cand[keep], near[keep], size[keep], esc_c[keep], touch[keep]
    return out


def sample_gap(tri: Triangulation, tets: np.ndarray | None = None) -> np.ndarray:
    """Distance from each simplex's centroid to the nearest of its vertices, in cloud units: a bound
    on how far the simplex reaches from the samples (``pockets``)."""
    simplices = tri.simplices if tets is None else tri.simplices[tets]
    return _by_chunks(_centroid_to_vertex, simplices, tri.coords) * tri.scale  # type: ignore[no-any-return]


def _centroid_distances(coords: np.ndarray, simplices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(centroids (t, dim), squared distances from each centroid to its vertices (t, dim + 1))."""
    corners = [coords[simplices[:, k]] for k in range(simplices.shape[1])]
    centroid = sum(corners) / len(corners)
    return centroid, np.column_stack([np.einsum("ij,ij->i", c - centroid, c - centroid) for c in corners])


def _centroid_to_vertex(coords: np.ndarray, simplices: np.ndarray) -> np.ndarray:
    return np.sqrt(_centroid_distances(coords, simplices)[1].min(axis=1))


def gaps_and_sides(tri: Triangulation, max_roughness: float) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """(``sample_gap(tri)``, ``crease_sides(tri, max_roughness)``) in one pass over the simplices: both
    start from the distances of each centroid to its vertices (270k points: 0.37 s against 0.51 s apart)."""
    assert tri.normals is not None and tri.roughness is not None
    gap, q, side = _by_chunks(_gap_and_plane, tri.simplices, tri.coords, tri.normals, tri.roughness < max_roughness)
    return gap * tri.scale, (q, side)


def _gap_and_plane(coords: np.ndarray, normals: np.ndarray, flat: np.ndarray, simplices: np.ndarray) -> tuple[np.ndarray, ...]:
    centroid, distance = _centroid_distances(coords, simplices)
    return (np.sqrt(distance.min(axis=1)), *_plane_of(coords, normals, flat, simplices, centroid, distance))


def _facet_area(tri: Triangulation, tets: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Area (length in 2D) of the facet opposite local vertex ``j`` of each simplex, in cloud units."""
    return _facet_size(tri.coords[tri.simplices[tets[:, None], FACET_OTHERS[tri.dim][j]]]) * tri.scale ** (tri.dim - 1)


def _facet_size(p: np.ndarray) -> np.ndarray:
    """Area of triangles (f, 3, 3) or length of segments (f, 2, 2)."""
    if p.shape[1] == 3:
        return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    return np.linalg.norm(p[:, 1] - p[:, 0], axis=1)


# -- creases: what lies outside the samples' tangent planes ------------------------
def boundary_normals(tri: Triangulation, solid: np.ndarray, tets: np.ndarray | None = None) -> np.ndarray:
    """(n, 4) at each point, the sum of the unit outward normals of the solid's boundary faces through it,
    and how many there are; of the facets of ``tets`` only, if given (sums over parts add up)."""
    return _normal_sums(tri, boundary_facets(tri, solid, tets))


def _normal_sums(tri: Triangulation, faces: np.ndarray) -> np.ndarray:
    c, n = tri.coords, len(tri.coords)
    fn = np.cross(c[faces[:, 1]] - c[faces[:, 0]], c[faces[:, 2]] - c[faces[:, 0]])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    corners = faces.ravel()
    return np.column_stack([np.bincount(corners, weights=np.repeat(fn[:, d], 3), minlength=n) for d in range(3)]
                           + [np.bincount(corners, minlength=n).astype(float)])


def boundary_normals_after(tri: Triangulation, sums: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """``boundary_normals`` of the solid ``after`` from those of ``before`` (``sums``): only the facets
    of the simplices that changed and of their neighbours differ."""
    changed = before != after
    near = np.append(changed, False)  # (the last entry: beyond the hull)
    near[tri.across[changed].ravel()] = True
    tets = np.nonzero(near[:-1])[0]
    return sums + (boundary_normals(tri, after, tets) - boundary_normals(tri, before, tets))


def outward_normals(tri: Triangulation, sums: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(normals (n, 3), valid (n,)): ``tri.normals`` turned to point out of the solid whose
    ``boundary_normals`` are ``sums``.

    Each point's normal takes the side of the outward normals of the solid's boundary at its
    neighbours (``tri.near``): a sum over 16 points, so a fold of the boundary at one of them
    does not flip it (taking each on-surface point's own boundary normal flipped 122 of the
    cube's 20k). Invalid: a point none of whose neighbours is on the boundary."""
    assert tri.normals is not None and tri.near is not None
    n, k = tri.near.shape
    around = csr_matrix((np.ones(n * k), tri.near.ravel(), np.arange(0, n * k + 1, k)), shape=(n, n)) @ sums  # rows: the neighbours
    side = np.einsum("ij,ij->i", tri.normals, around[:, :3])
    return tri.normals * np.where(side < 0, -1.0, 1.0)[:, None], (around[:, 3] > 0.5) & (side != 0)


def crease_sides(tri: Triangulation, max_roughness: float, tets: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(vertex, side) of each simplex for ``creases``: its vertex nearest to the centroid among those
    whose neighbourhood is flat (``tri.roughness`` under ``max_roughness``; among all if none is), and
    the centroid's height over that vertex's tangent plane along its unoriented normal (normalised units)."""
    assert tri.normals is not None and tri.roughness is not None
    simplices = tri.simplices if tets is None else tri.simplices[tets]
    return _by_chunks(_nearest_plane, simplices, tri.coords, tri.normals, tri.roughness < max_roughness)  # type: ignore[no-any-return]


def _nearest_plane(coords: np.ndarray, normals: np.ndarray, flat: np.ndarray, simplices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return _plane_of(coords, normals, flat, simplices, *_centroid_distances(coords, simplices))


def _plane_of(
    coords: np.ndarray, normals: np.ndarray, flat: np.ndarray, simplices: np.ndarray, centroid: np.ndarray, distance: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    good = flat[simplices]
    q = simplices[np.arange(len(simplices)), np.argmin(np.where(good | ~good.any(axis=1, keepdims=True), distance, np.inf), axis=1)]
    return q, np.einsum("ij,ij->i", centroid - coords[q], normals[q])


def creases(
    tri: Triangulation, solid: np.ndarray, normals: tuple[np.ndarray, np.ndarray], *, clearance: float, reach: float,
    max_roughness: float, gap: np.ndarray | None = None, sides: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, int]:
    """Carve, from the boundary in, the solid simplices that lie outside the surface the samples span.

    An alpha ball cannot enter a concave crease (the floor of a groove meeting its wall, an
    engraved letter's corner) further than its radius: the simplices there join samples of
    both faces and are as small as the solid's own, so no alpha and no pocket tells them from
    the solid. What does is the samples' tangent planes: a simplex whose centroid lies more
    than ``clearance`` (cloud units) outside the tangent plane of its vertex nearest to the
    centroid (``outward_normals``) is outside the surface. A vertex whose neighbourhood is flat
    (``tri.roughness`` under ``max_roughness``) is preferred: at a crease or corner the 16 points
    span two or three faces and their plane is neither. And a cloud whose neighbourhoods are
    mostly not flat is too coarse for tangent planes: its 16 points span the whole object
    (creases carved half of an 8-point cube), so it gets no creases. (The nearest sample in the
    whole cloud did as well as the nearest vertex, and cost a KD-tree search, 0.4 s at 270k
    points.) Removed from the boundary in, round by round; only within ``reach`` of its nearest
    vertex (``sample_gap``), since far from the samples a tangent plane says nothing (without it,
    tunnels 12% of the diagonal deep into the 20 mm cube). Returns (solid, simplices removed);
    ``make_manifold`` runs after. ``gap``: ``sample_gap(tri)``; ``sides``: ``crease_sides(tri,
    max_roughness)``; if already computed.
    """
    assert tri.roughness is not None and tri.normals is not None
    if not np.median(tri.roughness) < max_roughness:
        return solid, 0
    vectors, valid = normals
    turned = np.where(np.einsum("ij,ij->i", vectors, tri.normals) < 0, -1.0, 1.0)  # normals -> outward
    solid = solid.copy()
    lo = clearance / tri.scale
    cand = _distinct(_boundary_simplices(tri, solid)[0])
    removed = 0
    while len(cand):
        cand = cand[solid[cand] & ~tri.flat[cand]]
        near = sample_gap(tri, cand) if gap is None else gap[cand]
        cand = cand[near <= reach]
        q, side = crease_sides(tri, max_roughness, cand) if sides is None else (sides[0][cand], sides[1][cand])
        outside = valid[q] & (side * turned[q] > lo)
        go = cand[outside]
        if len(go) == 0:
            break
        solid[go] = False
        removed += len(go)
        nxt = tri.neighbors[go].ravel()
        cand = np.unique(nxt[nxt >= 0])
    return solid, removed


def _ray_hits(origin: np.ndarray, direction: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(k,) whether each ray origin + t direction, t > 0, meets its triangle (k, 3, 3) (Moller-Trumbore)."""
    e1, e2 = triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]
    h = np.cross(direction, e2)
    det = np.einsum("ij,ij->i", e1, h)
    inv = 1.0 / np.where(det != 0, det, np.inf)
    o = origin - triangles[:, 0]
    u = inv * np.einsum("ij,ij->i", o, h)
    q = np.cross(o, e1)
    v = inv * np.einsum("ij,ij->i", direction, q)
    t = inv * np.einsum("ij,ij->i", e2, q)
    return (det != 0) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)


# -- uncovering buried points ---------------------------------------------
def uncover(
    tri: Triangulation, solid: np.ndarray, *, depth: float, min_radius: float, max_height: float, max_rounds: int = 1000,
    normals: tuple[np.ndarray, np.ndarray] | None = None, max_roughness: float = np.inf,
) -> tuple[np.ndarray, int]:
    """Remove the boundary simplices that bridge over points lying under the surface.

    A global alpha bridges creases and grooves narrower than itself, and the points
    sampled at their bottom stay buried inside the solid. A solid simplex with one
    boundary facet whose opposite vertex (its apex) is not on the surface is removed
    when it is larger than the sampling (circumradius above ``min_radius``) and its apex
    lies more than ``depth`` and at most ``max_height`` under the facet (cloud units):
    the facet becomes the tent through the apex, which keeps a closed 2-manifold closed
    and manifold. Removals in one round share no vertex, so they cannot interfere; the
    deepest go first. No flat simplex is ever exposed. With ``normals`` (``outward_normals``),
    the apex must also lie under the facet along its own normal: a sample on a face next to
    a convex edge lies under the plane of a facet that cuts the edge, and exposing it cut the
    edge deeper (the 20 mm cube at 20k points: 162 of its 170 removals cut into the part; surface
    p99 0.41 -> 0.33%). An apex whose neighbourhood is not flat (``tri.roughness`` at least
    ``max_roughness``: within two spacings of an edge or corner) has no normal of its own to go by;
    it is exposed when the simplex's centroid lies above the (outward) tangent plane of one of its
    vertices. That finds the points buried in the corners of the cube's engraved letters: points
    farther than 0.5% of the diagonal from the surface 14 -> 5 (20k, 6 seeds), 5 -> 0 with noise,
    4 -> 0 at 50k, 3 -> 1 at 100k; surface p99 0.31-0.33% -> 0.31-0.36%; Spot unchanged. (Without
    the plane test, rough apexes exposed at convex edges too: p99 up to 0.38%.) Returns (solid,
    simplices removed).

    A removal never splits the solid: the apex is on no boundary face, so every simplex round
    it is solid, and any two of the removed simplex's solid neighbours share an edge through
    the apex, round which they stay joined (``drop_small_regions(components=...)`` relies on it).
    """
    s, nb_all = tri.simplices, tri.neighbors
    solid = solid.copy()
    t_b, j_b = _boundary_simplices(tri, solid)
    on_surface = np.zeros(len(tri.coords), bool)
    on_surface[s[t_b[:, None], FACET_OTHERS[tri.dim][j_b]].ravel()] = True
    cand = _distinct(t_b)
    lo, hi = depth / tri.scale, max_height / tri.scale
    removed = 0
    for _ in range(max_rounds):
        cand = cand[solid[cand] & (tri.radius[cand] > min_radius) & ~tri.flat[cand]]
        open_ = _open_facets(tri, solid, cand)
        j = np.argmax(open_, axis=1)
        ok = (open_.sum(axis=1) == 1) & ~on_surface[s[cand, j]]
        cand, j, open_ = cand[ok], j[ok], open_[ok]
        exposes_flat = (~open_ & np.append(tri.flat, False)[tri.across[cand]]).any(axis=1)
        cand, j = cand[~exposes_flat], j[~exposes_flat]
        facet = tri.coords[s[cand[:, None], FACET_OTHERS[tri.dim][j]]]
        area = _facet_size(facet)
        height = tri.dim * tri.size[cand] / tri.scale**tri.dim / np.maximum(area, 1e-300)  # apex over facet
        deep = (height > lo) & (height <= hi)
        cand, height = cand[deep], height[deep]
        if normals is not None:
            assert tri.roughness is not None
            apex = s[cand, j[deep]]
            under = normals[1][apex] & _ray_hits(tri.coords[apex], normals[0][apex], facet[deep])
            # a rough apex (at a corner its neighbours span three faces: its normal is none of theirs) instead
            # when the simplex lies outside a tangent plane of one of its vertices, as in a groove's corner
            # (at a convex edge or corner it lies inside them all)
            rough = tri.roughness[apex] >= max_roughness
            corners = s[cand[rough]]
            rise = np.einsum("tkj,tkj->tk", tri.coords[corners].mean(axis=1)[:, None] - tri.coords[corners], normals[0][corners])
            under[rough] |= (normals[1][corners] & (rise > 0)).any(axis=1)
            cand, height = cand[under], height[under]
        if len(cand) == 0:
            break
        # an independent set: each vertex goes to its deepest candidate
        rank = np.empty(len(cand), np.int64)
        rank[np.argsort(-height, kind="stable")] = np.arange(len(cand))
        owner = np.full(len(tri.coords), len(cand))
        np.minimum.at(owner, s[cand].ravel(), np.repeat(rank, s.shape[1]))
        chosen = (owner[s[cand]] == rank[:, None]).all(axis=1)
        go = cand[chosen]
        solid[go] = False
        on_surface[s[go].ravel()] = True
        removed += len(go)
        nxt = nb_all[go].ravel()
        cand = np.unique(np.concatenate([cand[~chosen], nxt[nxt >= 0]]))
    return solid, removed
