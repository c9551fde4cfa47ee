"""The samples' tangent planes, seen from the simplices, for the refinements of dense clouds.

Takes a ``Triangulation`` with point normals (``delaunay.ensure_normals``). ``sample_gap``: how far
each simplex reaches from the samples; ``crease_sides``: each simplex's nearest tangent plane and its
centroid's height over it; ``outward_normals``: the point normals turned out of a solid. Used by
``pockets``, ``creases`` and ``uncover``.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix

from printprep.mca.delaunay import Triangulation, _by_chunks

__all__ = ["noise_level", "neighbour_sums", "sample_gap", "gaps_and_sides", "outward_normals", "crease_sides"]


def sample_gap(tri: Triangulation, tets: np.ndarray | None = None) -> np.ndarray:
    """Distance from each simplex's centroid to the nearest of its vertices, in cloud units: a bound
    on how far the simplex reaches from the samples (``pockets``)."""
    simplices = tri.simplices if tets is None else tri.simplices[tets]
    return _by_chunks(_centroid_to_vertex, simplices, tri.coords) * tri.scale  # type: ignore[no-any-return]


def _centroid_distances(coords: np.ndarray, simplices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(centroids (t, dim), squared distances from each centroid to its vertices (t, dim + 1))."""
    corners = [coords[simplices[:, k]] for k in range(simplices.shape[1])]
    centroid = corners[0].copy()
    for c in corners[1:]:
        centroid += c
    centroid /= len(corners)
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


def neighbour_sums(tri: Triangulation, sums: np.ndarray) -> np.ndarray:
    """(n, 4) ``boundary_normals`` sums added up over each point's neighbours (``tri.near``)."""
    assert tri.near is not None
    n, k = tri.near.shape
    return csr_matrix((np.ones(n * k), tri.near.ravel(), np.arange(0, n * k + 1, k)), shape=(n, n)) @ sums  # type: ignore[no-any-return]


def outward_normals(tri: Triangulation, sums: np.ndarray, around: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(normals (n, 3), valid (n,)): ``tri.normals`` turned to point out of the solid whose
    ``boundary_normals`` are ``sums``.

    Each point's normal takes the side of the outward normals of the solid's boundary at its
    neighbours (``tri.near``): a sum over 16 points, so a fold of the boundary at one of them
    does not flip it (taking each on-surface point's own boundary normal flipped 122 of the
    cube's 20k). Invalid: a point none of whose neighbours is on the boundary. ``around``:
    ``neighbour_sums(tri, sums)``, if already made."""
    assert tri.normals is not None
    around = neighbour_sums(tri, sums) if around is None else around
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


def noise_level(tri: Triangulation, sample: int = 20_000, seed: int = 0) -> float:
    """The scan's noise, in cloud units: the median, over a sample of points, of the spread of each point's
    neighbours (``tri.near``) about the quadric that fits them best in the frame of its tangent plane. A
    quadric takes the surface's curvature out (a plane's residual does not: clean Spot 20k, 0.10 spacings),
    so a clean sample reads about 0 and noise of sigma reads sigma."""
    assert tri.normals is not None and tri.near is not None
    n = len(tri.coords)
    pick = np.random.default_rng(seed).choice(n, min(sample, n), replace=False)
    normal = tri.normals[pick]
    helper = np.where(np.abs(normal[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(normal, u)
    q = tri.coords[tri.near[pick]] - tri.coords[pick][:, None, :]
    x, y, z = (np.einsum("nkj,nj->nk", q, axis) for axis in (u, v, normal))
    basis = np.stack([x * x, x * y, y * y, x, y, np.ones_like(x)], axis=2)  # (n, k, 6)
    gram = np.einsum("nki,nkj->nij", basis, basis) + 1e-12 * np.eye(6)
    rhs = np.einsum("nki,nk->ni", basis, z)
    coef = np.linalg.solve(gram, rhs[..., None])[..., 0]
    residual = z - np.einsum("nki,ni->nk", basis, coef)
    k = residual.shape[1]
    spread = np.sqrt((residual**2).sum(axis=1) / max(k - 6, 1))
    return float(np.median(spread) * tri.scale)
