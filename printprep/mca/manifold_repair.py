"""The 2-manifold repair: flip simplices until the solid's boundary is a closed 2-manifold.

Takes a solid mask (any; a carved one is the usual case) and gives one whose boundary has no
singular edge or vertex and no flat simplex on it, with enclosed voids filled and the points the flips
cut off joined back: a closed, outward 2-manifold *by construction*, which manifold3d accepts without
repair. ``VertexStar`` (the simplices round each vertex) keeps each round local: a round costs what it
changes.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from printprep.mca.boundary import (
    boundary_facets,
    edge_keys,
    open_facets,
    singular_edges,
    singular_vertices,
    sorted_half_edges,
)
from printprep.mca.delaunay import FACET_OTHERS, Triangulation
from printprep.mca.facet_graph import Dual
from printprep.mca.regions import fill_voids
from printprep.mca.tuning import LARGE_EDGE, LATE_ROUND, SLIVER_SHARE

__all__ = ["VertexStar", "make_manifold", "join_points"]

REGULAR = {2: 4 / np.sqrt(3), 3: 6 * np.sqrt(2)}  # edge^dim / size of the regular triangle, tetrahedron


class VertexStar:
    """Simplices around each vertex (a CSR built once), for local updates (``make_manifold``)."""

    def __init__(self, tri: Triangulation) -> None:
        flat = tri.simplices.ravel()
        owner = np.repeat(np.arange(tri.n_simplices), tri.simplices.shape[1])
        # a vertex-by-simplex CSR matrix: scipy's counting sort, 4x faster than argsort here
        table = coo_matrix((np.ones(len(flat), np.int8), (flat, owner)), shape=(len(tri.coords), tri.n_simplices)).tocsr()
        self.order, self.ptr = table.indices.astype(np.int64), table.indptr.astype(np.int64)
        self.n_simplices = tri.n_simplices
        self._hull: np.ndarray | None = None

    def _around(self, vertices: np.ndarray) -> np.ndarray:
        start, stop = self.ptr[vertices], self.ptr[vertices + 1]
        lengths = stop - start
        if lengths.sum() == 0:
            return np.zeros(0, np.int64)
        idx = np.repeat(start - np.concatenate([[0], np.cumsum(lengths)[:-1]]), lengths) + np.arange(lengths.sum())
        return self.order[idx]

    def tets(self, vertices: np.ndarray) -> np.ndarray:
        """The simplices round ``vertices``, sorted, each once. Many of them: marked in a mask (one pass; numpy's
        hashing unique took 25 ms a call on a leaking carve of a 50k-point torus, 20 of make_manifold's 27 s)."""
        around = self._around(vertices)
        if len(around) * 16 < self.n_simplices:
            return np.unique(around)
        mask = np.zeros(self.n_simplices, bool)
        mask[around] = True
        return np.flatnonzero(mask)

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
    want = edge_keys(elements[:, 0], elements[:, 1], n)
    order = np.argsort(want)
    d = s.shape[1]
    keys = np.column_stack([edge_keys(s[cand, i], s[cand, j], n) for i in range(d) for j in range(i + 1, d)])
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
    # An element on the convex hull has the exterior round it: one empty run of infinite volume, however many
    # runs touch it from inside (near a point of a convex body the outside is connected), also when solid simplices
    # hold both hull facets at it. Every other empty run there may be filled. Counted as separate runs, or missing,
    # the exterior made a singular edge between two hull points unfillable and the carving dug through the part
    # (a 50k-point torus: 662 simplices to the tube's core over 300 rounds; with the exterior, 6 rounds).
    on_hull = np.bincount(e_of, weights=hull_run, minlength=k) > 0
    cost_fill = np.where(on_hull, tot_empty, tot_empty - big_empty)
    # the run kept at each element: its largest (first largest on ties)
    keep = np.zeros(len(g_vol), bool)
    for state, big in ((True, big_solid), (False, big_empty)):
        sel = np.nonzero(g_solid == state)[0]
        cand = sel[g_vol[sel] == big[g_elem[sel]]]
        _, first = np.unique(g_elem[cand], return_index=True)
        keep[cand[first]] = True
    empty_runs = ~g_solid
    keep[empty_runs] = g_hull[empty_runs] | (keep[empty_runs] & ~on_hull[g_elem[empty_runs]])  # the exterior is kept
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
        fill = np.where(again_carve & ~again_fill, True, np.where(again_fill & ~again_carve, False, fill))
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
        touches = open_facets(tri, solid, cand).any(axis=1)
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
    half_edges = sorted_half_edges(faces, n) if tri.dim == 3 and len(faces) else None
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


def join_points(tri: Triangulation, solid: np.ndarray, star: VertexStar) -> np.ndarray:
    """``solid`` with every point outside it (on no solid simplex) joined back by one tent (``_cover``), where
    a tent can reach it. A minimum cut (``seal.cut_solid``) trims a sliver off a sharp thin edge (a mug's rim:
    9 of 17,708 points outside, the farthest 0.64 mm at 0.54 mm spacing; 0.04 mm once joined)."""
    return _cover(tri, solid, np.ones(tri.n_simplices, bool), star, np.inf)
