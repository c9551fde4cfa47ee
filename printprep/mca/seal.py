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
convex hull and the rest oriented from those by the signs that least disagree with the neighbours'
normals and with the tetrahedra the points share (``oriented_normals``). The cut's solid then goes through the same
2-manifold repair and uncovering as a carved one (``manifold_repair``, ``uncover``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix, diags
from scipy.sparse.linalg import cg

from printprep.mca.boundary import boundary_normals, facet_area
from printprep.mca.delaunay import Triangulation, _by_chunks, _circumcentre_block, ensure_normals
from printprep.mca.facet_graph import Dual
from printprep.mca.manifold_repair import VertexStar
from printprep.mca.tangent_planes import neighbour_sums, outward_normals
from printprep.mca.tuning import (
    SEAL_ACROSS,
    SEAL_AREA,
    SEAL_ORIENT_ROUNDS,
    SEAL_ORIENT_TOLERANCE,
    SEAL_SEED_AGREEMENT,
    SEAL_SEED_PULL,
    SEAL_SIDE,
    SEAL_VOTE,
)

__all__ = ["oriented_normals", "cut_terms", "cut_solid", "CutTerms"]


def oriented_normals(tri: Triangulation) -> np.ndarray:
    """(n, 3) unit normals turned out of the part: seeded on the convex hull by those the hull's faces round a
    point orient with confidence (within SEAL_SEED_AGREEMENT of its own line), the rest by the orientation that
    least disagrees with two kinds of evidence (``_agreement``): near-parallel neighbours' normals point alike
    (Hoppe et al. 1992), and a tetrahedron lies on one side of each of its vertices. The signs are the
    relaxed least-squares solution, each point pulled by all its relations at once; a spanning tree (Hoppe's)
    took each sign from one parent, so one wrong step at a sharp edge turned a whole face: the 45-degree
    dovetail faces of a machined block (20k points, base unscanned) 221 of 228 points inward, the farthest
    point 1.97% of the diagonal off the sealed part; now 0.46%. (Seeds from the carved solid instead were
    wrong wherever carving had leaked through an opening: 11% of a mug's normals, its floor among them.)"""
    normals = ensure_normals(tri)
    assert normals is not None and tri.near is not None
    sums = boundary_normals(tri, np.ones(tri.n_simplices, bool))  # the convex hull's faces round each point
    around = neighbour_sums(tri, sums)
    turned, valid = outward_normals(tri, sums, around)
    agree = np.abs(np.einsum("ij,ij->i", normals, around[:, :3])) / np.maximum(np.linalg.norm(around[:, :3], axis=1), 1e-300)
    seed = valid & (agree >= SEAL_SEED_AGREEMENT)
    sign = np.where(np.einsum("ij,ij->i", turned, normals) < 0, -1.0, 1.0)
    if not seed.any():
        return turned
    signed, weight = _agreement(tri, normals)
    degree = np.asarray(weight.sum(axis=1)).ravel()
    # the seeds are pulled to their hull side as hard as by all their relations; every point, a little (a part
    # no relation reaches keeps its hull side)
    pull = np.where(seed, SEAL_SEED_PULL * degree, 0.0) + 1e-6 * max(float(degree.mean()), 1e-300)
    system = diags(degree + pull) - signed
    x, _ = cg(system, pull * sign, x0=sign, rtol=SEAL_ORIENT_TOLERANCE, maxiter=SEAL_ORIENT_ROUNDS, M=diags(1.0 / (degree + pull)))
    return normals * np.where(x < 0, -1.0, 1.0)[:, None]


def _agreement(tri: Triangulation, normals: np.ndarray) -> tuple[csr_matrix, csr_matrix]:
    """(signed, weight): symmetric (n, n) relations between the points' unoriented normals, positive where two
    normals should point alike, and their weights (the absolute values).

    * neighbours (the tangent planes' nearest): the cosine between their normals, squared and signed, less
      where a step runs along the normals (two points across a thin wall, whose unoriented normals agree and
      outward ones do not);
    * the tetrahedra two points share: each lies in front of or behind each of its vertices (its circumcentre's
      direction off the vertex's tangent plane, counted beyond SEAL_SIDE), and the products over the shared
      tetrahedra are summed. This holds across sharp edges, where near-parallel normals mislead: the two walls
      of an acute notch have normals 135 degrees apart, the empty notch in front of both. The circumcentre, not
      the centroid: a Delaunay tetrahedron's circumsphere holds no sample, so on a densely sampled surface it
      lies on one side (Amenta and Bern's poles), where a large tetrahedron itself can straddle a face (a block
      with 3 mm dovetail slots, 100k points: patches of inward normals mid-face, a point 2.9% of the diagonal
      off the sealed part with centroids; 1.2% with circumcentres)."""
    assert tri.near is not None
    n, k = tri.near.shape
    rows = np.repeat(np.arange(n, dtype=np.int32), k - 1)
    cols = tri.near[:, 1:].ravel().astype(np.int32)
    dot = np.einsum("ij,ij->i", normals[rows], normals[cols])
    step = tri.coords[cols] - tri.coords[rows]
    step /= np.maximum(np.linalg.norm(step, axis=1, keepdims=True), 1e-300)
    across = 0.5 * (np.abs(np.einsum("ij,ij->i", step, normals[rows])) + np.abs(np.einsum("ij,ij->i", step, normals[cols])))
    near = np.sign(dot) * dot**2 * np.clip(1.0 - SEAL_ACROSS * across, 0.0, None)
    shared, u, v = _by_chunks(_shared_block, np.arange(tri.n_simplices), tri, normals)
    signed = coo_matrix((np.concatenate([near, shared]), (np.concatenate([rows, u]), np.concatenate([cols, v]))), shape=(n, n)).tocsr()  # (duplicates summed)
    signed = signed + signed.T
    return signed, abs(signed)


def _shared_block(tri: Triangulation, normals: np.ndarray, tets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(value, u, v) of the tetrahedra ``tets``' relations between their vertex pairs (u, v): the product of the
    circumcentre's sides of the two (``_sides``), where not 0. Block by block: with the (t, 4, 3) and (6t,)
    temporaries at once, a 50k-point torus's ``_agreement`` took 1.1 s, 0.6 s of it here."""
    s = tri.simplices[tets]
    along = _sides(tri, normals, s, tri.flat[tets])
    shared = (along[:, _PAIRS[:, 0]] * along[:, _PAIRS[:, 1]]).ravel()
    keep = shared != 0
    return shared[keep], s[:, _PAIRS[:, 0]].ravel()[keep].astype(np.int32), s[:, _PAIRS[:, 1]].ravel()[keep].astype(np.int32)


def _sides(tri: Triangulation, normals: np.ndarray, s: np.ndarray, flat: np.ndarray) -> np.ndarray:
    """(b, 4) for each of the tetrahedra ``s`` (b, 4), its circumcentre's direction off each vertex's tangent plane
    (the cosine with the vertex's normal; 0 within SEAL_SIDE, and for ``flat`` tetrahedra)."""
    centre = _circumcentre_block(tri.coords, s)
    centre[flat] = tri.coords[s[flat]].mean(axis=1)  # (as ``circumcentres``)
    side = centre[:, None, :] - tri.coords[s]  # each vertex to the circumcentre
    side /= np.maximum(np.linalg.norm(side, axis=2, keepdims=True), 1e-300)
    along: np.ndarray = np.einsum("tkj,tkj->tk", side, normals[s])
    along[flat] = 0.0
    along[np.abs(along) <= SEAL_SIDE] = 0.0
    return along


_PAIRS = np.array([(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)])  # a tetrahedron's vertex pairs


@dataclass
class CutTerms:
    """What the minimum cut's graph needs besides the normals' signs: the graph with its facets' costs, the hull
    facets' costs, and for each point the tetrahedra in front of and behind it along its unoriented normal
    (``normals``): orienting a normal only swaps the two. Found while the normals are oriented."""

    graph: Any
    hull: np.ndarray  # (t,) each tetrahedron's cost of being inside: its hull facets
    normals: np.ndarray
    front: np.ndarray
    behind: np.ndarray


def cut_terms(tri: Triangulation, dual: Dual, star: VertexStar) -> CutTerms:
    """The cut's terms for ``tri`` (see ``CutTerms``), along the unoriented normals (``ensure_normals``)."""
    import maxflow

    normals = ensure_normals(tri)
    assert normals is not None
    t = tri.n_simplices
    spacing2 = tri.spacing**2  # (facet_area is in cloud units)
    graph = maxflow.Graph[float]()
    graph.add_nodes(t)
    # interior facets: their area in spacings squared, both ways
    j_a = _facet_towards(tri, dual.pair_a, dual.pair_b)
    area = facet_area(tri, dual.pair_a, j_a) / spacing2
    graph.add_edges(dual.pair_a, dual.pair_b, SEAL_AREA * area, SEAL_AREA * area)
    # hull facets: the exterior is outside, so a tetrahedron inside pays for its hull facets
    hull = np.zeros(t)
    t_h, j_h = np.nonzero(tri.neighbors < 0)
    np.add.at(hull, t_h, SEAL_AREA * facet_area(tri, t_h, j_h) / spacing2)
    front, behind = _front_and_behind(tri, normals, star)
    return CutTerms(graph, hull, normals, front, behind)


def cut_solid(tri: Triangulation, terms: CutTerms, oriented: np.ndarray) -> np.ndarray:
    """(t,) the tetrahedra inside, by the minimum cut described in the module docstring, with the normals
    ``oriented`` (each ``terms.normals``' or its opposite)."""
    t = tri.n_simplices
    turned = np.einsum("ij,ij->i", oriented, terms.normals) < 0
    front = np.where(turned, terms.behind, terms.front)
    behind = np.where(turned, terms.front, terms.behind)
    source = terms.hull.copy()
    sink = np.zeros(t)
    np.add.at(source, front, SEAL_VOTE)
    np.add.at(sink, behind, SEAL_VOTE)
    nodes = np.arange(t)
    graph = terms.graph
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
    # each centroid once, not once per vertex: the star's (4t, 4, 3) gather made this 0.6 s of a 50k torus's 1.0 s cut terms
    centroid = _by_chunks(_centroid_block, np.arange(tri.n_simplices), tri)
    along = _by_chunks(_along_block, np.arange(len(tets)), tri, centroid, normals, owner, tets)  # in blocks: no (4t, 3) temporaries
    starts = star.ptr[:-1][lengths > 0]
    # the first tetrahedron of largest (smallest) ``along`` in each point's run: two lexsorts took 2.9 s at 50k points
    return tets[_first_at(along, owner, np.maximum.reduceat(along, starts))], tets[_first_at(along, owner, np.minimum.reduceat(along, starts))]


def _centroid_block(tri: Triangulation, rows: np.ndarray) -> np.ndarray:
    return tri.coords[tri.simplices[rows]].mean(axis=1)  # type: ignore[no-any-return]


def _along_block(
    tri: Triangulation, centroid: np.ndarray, normals: np.ndarray, owner: np.ndarray, tets: np.ndarray, rows: np.ndarray
) -> np.ndarray:
    """For the star's entries ``rows``: the direction from the point to its tetrahedron's centroid, along its normal."""
    t, p = tets[rows], owner[rows]
    direction = centroid[t] - tri.coords[p]
    direction /= np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), 1e-300)
    return np.where(tri.flat[t], 0.0, np.einsum("ij,ij->i", direction, normals[p]))


def _first_at(values: np.ndarray, owner: np.ndarray, extreme: np.ndarray) -> np.ndarray:
    """Index of the first entry of each owner's run (owners sorted, ``extreme`` one per run) equal to its extreme."""
    run = np.r_[0, np.cumsum(owner[1:] != owner[:-1])]  # the run of each entry
    hit = np.flatnonzero(values == extreme[run])
    return hit[np.r_[True, run[hit[1:]] != run[hit[:-1]]]]
