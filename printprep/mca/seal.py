"""Sealing partial scans: inside and outside by a minimum cut, for clouds with unscanned openings.

Carving from outside leaks through an unscanned opening (a base, a side) until alpha is as wide as
the opening, and then bridges every concavity of the part: a blob. Instead, each tetrahedron is
labelled inside or outside by a minimum s-t cut (Labatut, Pons and Keriven 2009, with the scan's
lines of sight replaced by the samples' oriented normals, as there are no camera positions):

* every sample votes its tetrahedron in front of it (along its outward normal) outside and the one
  behind it inside, with weight ``VOTE`` each;
* cutting a facet costs its area in units of the point spacing squared (``AREA`` each), so the
  surface through the samples is cheap (small facets) and an opening is closed by the surface of
  least area across it: a cap across the base, not a hull over the body;
* hull facets may be cut at the same cost (a cap on the convex hull, as under a flat base).

The normals are the samples' tangent planes (``delaunay.ensure_normals``), turned outward on the
convex hull and the rest oriented from those along a spanning tree of the neighbour graph (Hoppe et
al. 1992). The cut's solid then goes through the same
2-manifold repair and uncovering as a carved one (``manifold_repair``, ``uncover``).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, minimum_spanning_tree

from printprep.mca.boundary import boundary_normals, facet_area
from printprep.mca.delaunay import Triangulation, ensure_normals
from printprep.mca.facet_graph import Dual
from printprep.mca.manifold_repair import VertexStar
from printprep.mca.tangent_planes import neighbour_sums, outward_normals
from printprep.mca.tuning import SEAL_ACROSS, SEAL_AREA, SEAL_SEED_AGREEMENT, SEAL_VOTE

__all__ = ["oriented_normals", "cut_solid"]


def oriented_normals(tri: Triangulation) -> np.ndarray:
    """(n, 3) unit normals turned out of the part: on the convex hull, those the hull's faces round a
    point orient with confidence (within SEAL_SEED_AGREEMENT of its own line); the rest along a minimum
    spanning tree of the neighbour graph, weighted by how far two normals are from parallel and by how far
    a step runs along them (Hoppe et al. 1992), from those seeds. (Seeds from the carved solid instead were
    wrong wherever carving had leaked through an opening: 11% of a mug's normals, its floor among them.)"""
    normals = ensure_normals(tri)
    assert normals is not None and tri.near is not None
    n, k = tri.near.shape
    sums = boundary_normals(tri, np.ones(tri.n_simplices, bool))  # the convex hull's faces round each point
    around = neighbour_sums(tri, sums)
    turned, valid = outward_normals(tri, sums, around)
    agree = np.abs(np.einsum("ij,ij->i", normals, around[:, :3])) / np.maximum(np.linalg.norm(around[:, :3], axis=1), 1e-300)
    seed = valid & (agree >= SEAL_SEED_AGREEMENT)
    sign = np.where(np.einsum("ij,ij->i", turned, normals) < 0, -1.0, 1.0)
    if not seed.any():
        return turned
    rows = np.repeat(np.arange(n), k - 1)
    cols = tri.near[:, 1:].ravel().astype(np.int64)
    dot = np.einsum("ij,ij->i", normals[rows], normals[cols])
    # two neighbours apart along their normals are across a thin wall, where the unoriented normals agree
    # and the outward ones do not: such steps cost as much as a right angle
    step = tri.coords[cols] - tri.coords[rows]
    step /= np.maximum(np.linalg.norm(step, axis=1, keepdims=True), 1e-300)
    across = 0.5 * (np.abs(np.einsum("ij,ij->i", step, normals[rows])) + np.abs(np.einsum("ij,ij->i", step, normals[cols])))
    weight = 1.001 - np.abs(dot) + SEAL_ACROSS * across
    root = n
    seeds = np.flatnonzero(seed)
    graph = coo_matrix(
        (np.concatenate([weight, np.full(len(seeds), 1e-9)]), (np.concatenate([rows, np.full(len(seeds), root)]), np.concatenate([cols, seeds]))),
        shape=(n + 1, n + 1),
    ).tocsr()
    tree = minimum_spanning_tree(graph)
    order, parent = breadth_first_order(tree, root, directed=False)
    out = sign.copy()
    padded = np.vstack([normals, np.zeros((1, 3))])  # (the root's: its children are the seeds, which keep their side)
    along = np.einsum("ij,ij->i", normals[order[1:]], padded[parent[order[1:]]])
    flip = np.where(along < 0, -1.0, 1.0)
    # down the tree: a seed keeps its own side; every other point takes its parent's, turned by their angle
    o, p, f, s = order[1:].tolist(), parent[order[1:]].tolist(), flip.tolist(), seed.tolist()
    vals = out.tolist()
    for node, par, fl in zip(o, p, f, strict=True):
        if not s[node]:
            vals[node] = vals[par] * fl
    out = np.asarray(vals)
    return normals * out[:, None]


def cut_solid(tri: Triangulation, dual: Dual, normals: np.ndarray, star: VertexStar) -> np.ndarray:
    """(t,) the tetrahedra inside, by the minimum cut described in the module docstring."""
    import maxflow

    t = tri.n_simplices
    spacing2 = tri.spacing**2  # (facet_area is in cloud units)
    graph = maxflow.Graph[float]()
    graph.add_nodes(t)
    # interior facets: their area in spacings squared, both ways
    j_a = _facet_towards(tri, dual.pair_a, dual.pair_b)
    area = facet_area(tri, dual.pair_a, j_a) / spacing2
    graph.add_edges(dual.pair_a, dual.pair_b, SEAL_AREA * area, SEAL_AREA * area)
    source = np.zeros(t)
    sink = np.zeros(t)
    # hull facets: the exterior is outside, so a tetrahedron inside pays for its hull facets
    t_h, j_h = np.nonzero(tri.neighbors < 0)
    np.add.at(source, t_h, SEAL_AREA * facet_area(tri, t_h, j_h) / spacing2)
    front, behind = _front_and_behind(tri, normals, star)
    np.add.at(source, front, SEAL_VOTE)
    np.add.at(sink, behind, SEAL_VOTE)
    nodes = np.arange(t)
    graph.add_grid_tedges(nodes, source, sink)
    graph.maxflow()
    inside = graph.get_grid_segments(nodes)  # True: on the sink's side
    return np.asarray(inside, bool) & ~tri.flat


def _facet_towards(tri: Triangulation, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Local index in simplex ``a`` of its facet shared with ``b``."""
    return np.argmax(tri.neighbors[a] == b[:, None], axis=1)


def _front_and_behind(tri: Triangulation, normals: np.ndarray, star: VertexStar) -> tuple[np.ndarray, np.ndarray]:
    """For each point, the tetrahedron round it furthest along its normal (in front) and against it (behind)."""
    n = len(tri.coords)
    lengths = np.diff(star.ptr)
    owner = np.repeat(np.arange(n), lengths)  # (the star lists each point's tetrahedra together, points in order)
    tets = star.order
    centroid = tri.coords[tri.simplices].mean(axis=1)  # per tetrahedron, then indexed: not (4n, 4, 3) corners
    direction = centroid[tets] - tri.coords[owner]
    direction /= np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), 1e-300)
    along = np.einsum("ij,ij->i", direction, normals[owner])
    along = np.where(tri.flat[tets], 0.0, along)
    starts = star.ptr[:-1][lengths > 0]
    # the first tetrahedron of largest (smallest) ``along`` in each point's run: two lexsorts took 2.9 s at 50k points
    return tets[_first_at(along, owner, np.maximum.reduceat(along, starts))], tets[_first_at(along, owner, np.minimum.reduceat(along, starts))]


def _first_at(values: np.ndarray, owner: np.ndarray, extreme: np.ndarray) -> np.ndarray:
    """Index of the first entry of each owner's run (owners sorted, ``extreme`` one per run) equal to its extreme."""
    run = np.r_[0, np.cumsum(owner[1:] != owner[:-1])]  # the run of each entry
    hit = np.flatnonzero(values == extreme[run])
    return hit[np.r_[True, run[hit[1:]] != run[hit[:-1]]]]
