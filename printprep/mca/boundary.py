"""The surface of a solid: its boundary facets, oriented outward, and what is singular on them.

Takes a ``Triangulation`` and a solid mask. The boundary of a set of simplices is always closed;
``singular_edges`` and ``singular_vertices`` find where it is not a 2-manifold (solids touching along
an edge or at a point), which ``manifold_repair`` removes. ``boundary_normals`` sums the outward
normals of the boundary faces at each point, for ``tangent_planes.outward_normals``.
"""

from __future__ import annotations

import numpy as np

from printprep.mca.delaunay import FACET_OTHERS, Triangulation, _by_chunks
from printprep.mesh import Mesh

__all__ = ["open_facets", "boundary_simplices", "distinct", "boundary_facets", "edge_keys", "sorted_half_edges", "singular_edges", "singular_vertices", "facet_area", "facet_size", "boundary_normals", "boundary_normals_after", "written_points", "compact"]


def open_facets(tri: Triangulation, solid: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """(len(tets), dim+1) which facets of each simplex face a non-solid simplex or the hull."""
    return ~np.append(solid, False)[tri.across[tets]]


def boundary_simplices(tri: Triangulation, solid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(simplex, local facet) of every facet between the solid and the rest, simplex by simplex."""
    inside = np.nonzero(solid)[0]
    t_loc, j = np.nonzero(open_facets(tri, solid, inside))
    return inside[t_loc], j


def distinct(ordered: np.ndarray) -> np.ndarray:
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
        t_idx, j_idx = boundary_simplices(tri, solid)
    else:
        t_loc, j_idx = np.nonzero(solid[tets][:, None] & open_facets(tri, solid, tets))
        t_idx = tets[t_loc]
    facets = tri.simplices[t_idx[:, None], FACET_OTHERS[tri.dim][j_idx]]
    inward = (j_idx % 2 == 1) == tri.positive[t_idx]
    facets[inward] = facets[inward][:, ::-1]  # reversing a triangle or an edge flips it
    return facets


def edge_keys(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    return np.minimum(a, b) * n + np.maximum(a, b)


def sorted_half_edges(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """(order, sorted keys) of the faces' half-edges (id 3 * face + k, from corner k to corner k + 1)
    by undirected edge: one sort shared by ``singular_edges`` and ``singular_vertices``."""
    keys = edge_keys(faces, np.roll(faces, -1, axis=1), n_vertices).ravel()
    order = np.argsort(keys)
    return order, keys[order]


def singular_edges(faces: np.ndarray, n_vertices: int, half_edges: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """(k, 2) edges used by more than two boundary faces, by key (``half_edges``: ``sorted_half_edges(faces)``)."""
    _, ks = sorted_half_edges(faces, n_vertices) if half_edges is None else half_edges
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
    order, ks = sorted_half_edges(faces, n_vertices) if half_edges is None else half_edges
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


def facet_area(tri: Triangulation, tets: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Area (length in 2D) of the facet opposite local vertex ``j`` of each simplex, in cloud units. The facets
    opposite each local vertex together, block by block: one (f, 3) fancy index over all of them took 5x as
    long (a 50k-point torus's 1.26M interior facets: 0.58 -> 0.11 s, the same numbers)."""
    out = np.empty(len(tets))
    for k, others in enumerate(FACET_OTHERS[tri.dim]):
        rows = np.flatnonzero(j == k)
        if len(rows):
            out[rows] = _by_chunks(_facet_size_block, tri.simplices[tets[rows]][:, others], tri.coords)
    return out * tri.scale ** (tri.dim - 1)


def _facet_size_block(coords: np.ndarray, facets: np.ndarray) -> np.ndarray:
    return facet_size(coords[facets])


def facet_size(p: np.ndarray) -> np.ndarray:
    """Area of triangles (f, 3, 3) or length of segments (f, 2, 2)."""
    if p.shape[1] == 3:
        return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    return np.linalg.norm(p[:, 1] - p[:, 0], axis=1)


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


def written_points(tri: Triangulation, points: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """(n, 3) the points as the triangulation saw them (within 1e-6 of the cloud's half-extent, tuning.PERTURBATION):
    the surface is then exactly the boundary of a valid triangulation, never self-intersecting. ``axes``: the
    plane frame's (``delaunay.plane_frame``), for a planar cloud."""
    if tri.dim == 3:
        return tri.coords * tri.scale + tri.centre
    exact = (points - tri.centre) / tri.scale @ axes[:2].T
    return points + ((tri.coords - exact) * tri.scale) @ axes[:2]


def compact(vertices: np.ndarray, faces: np.ndarray, name: str) -> tuple[Mesh, np.ndarray]:
    """The mesh of the used vertices, and for each the index of the input vertex it came from."""
    on = np.zeros(len(vertices), bool)
    on[faces.ravel()] = True
    used = np.nonzero(on)[0]
    number = np.cumsum(on) - 1  # the same as np.unique(return_inverse), without sorting the faces
    faces = number[faces] if faces.size else np.zeros((0, 3), np.int64)
    return Mesh(vertices[used], faces, name), used
