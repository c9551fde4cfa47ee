"""Pockets: the grooves a smaller alpha carves, for dense clouds.

Takes the triangulation, its ``Dual`` and the alpha of the solid; gives the solid simplices that a
smaller alpha carves as shallow pieces open to the outside (grooves narrower than alpha bridged).
They open to the outside, so carving them leaves no void. ``make_manifold`` runs after.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import connected_components

from printprep.mca.boundary import facet_area
from printprep.mca.delaunay import FACET_OTHERS, Triangulation, facet_radius
from printprep.mca.facet_graph import Dual, adjacency
from printprep.mca.tangent_planes import sample_gap

__all__ = ["pockets"]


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
        count, piece = connected_components(adjacency(number[pa[inner]], number[pb[inner]], int(live.sum())), directed=False)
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
            a_o[todo] = facet_area(tri, g_o[todo], j)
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
