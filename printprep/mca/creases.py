"""Creases: what lies outside the samples' tangent planes, for dense clouds, and what lies inside them.

Takes a solid mask and the outward point normals (``tangent_planes.outward_normals``); ``creases``
carves, from the boundary in, the simplices that lie outside the tangent plane of their nearest
sample, where an alpha ball cannot reach (the floor of a groove meeting its wall); ``fill_behind``
fills back, from the boundary in, the carved simplices that lie inside it, where an alpha ball got in
(the inside of a wall about as thin as two alphas, entered through a gap in its sampling).
``make_manifold`` runs after.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from printprep.mca.boundary import boundary_simplices, distinct
from printprep.mca.delaunay import Triangulation
from printprep.mca.tangent_planes import crease_sides, sample_gap

__all__ = ["creases", "fill_behind"]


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
    heights = _heights(tri, normals, max_roughness)
    if heights is None:
        return solid, 0

    def outside(cand: np.ndarray) -> np.ndarray:
        cand = cand[solid[cand] & ~tri.flat[cand]]
        near = sample_gap(tri, cand) if gap is None else gap[cand]
        cand = cand[near <= reach]
        q, side = crease_sides(tri, max_roughness, cand) if sides is None else (sides[0][cand], sides[1][cand])
        return cand[heights(q, side) > clearance / tri.scale]

    solid = solid.copy()
    return solid, _rounds(tri, solid, distinct(boundary_simplices(tri, solid)[0]), outside, False)


def fill_behind(
    tri: Triangulation, solid: np.ndarray, normals: tuple[np.ndarray, np.ndarray], *, clearance: float, reach: float,
    max_radius: float, max_roughness: float, gap: np.ndarray, sides: tuple[np.ndarray, np.ndarray],
) -> tuple[np.ndarray, int]:
    """Fill, from the boundary in, the carved simplices that lie inside the surface the samples span.

    A wall about as thin as two alphas (a plate, a cup's or a pipe's wall) holds simplices whose circumradius
    is about alpha: where the sampling of one of its faces has a gap wider than alpha, the carving gets in and
    eats a tunnel through the wall (a 60 x 40 x 0.8 mm plate, 100k points: genus 30, 1.5% of its core gone).
    A carved simplex whose centroid lies more than ``clearance`` inside the tangent plane of its nearest
    vertex (``creases``' test, mirrored) is inside the part and filled back; only one of circumradius at most
    ``max_radius`` within ``reach`` of that vertex: the thin wall's own simplices. (Without the radius bound,
    flat slivers of huge circumradius lying in a flat face were filled too, and made small handles: Spot at
    100k points, genus 3 -> 29.) Round by round from the solid's boundary, as ``creases``. Returns (solid,
    simplices filled); ``gap``: ``sample_gap(tri)``; ``sides``: ``crease_sides(tri, max_roughness)``."""
    heights = _heights(tri, normals, max_roughness)
    if heights is None:
        return solid, 0
    allowed = ~tri.flat & (gap <= reach) & (tri.radius <= max_radius)

    def inside(cand: np.ndarray) -> np.ndarray:
        cand = cand[~solid[cand] & allowed[cand]]
        return cand[heights(sides[0][cand], sides[1][cand]) < -clearance / tri.scale]

    solid = solid.copy()
    cand = np.flatnonzero(allowed & ~solid)
    across = tri.neighbors[cand]
    return solid, _rounds(tri, solid, cand[((across >= 0) & solid[across]).any(axis=1)], inside, True)


Heights = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _heights(tri: Triangulation, normals: tuple[np.ndarray, np.ndarray], max_roughness: float) -> Heights | None:
    """For ``crease_sides``' (vertex, side) pairs, each side along the vertex's outward normal (NaN where the
    normal is not valid: neither test takes it); None for a cloud whose neighbourhoods are mostly not flat (no tangent planes)."""
    assert tri.roughness is not None and tri.normals is not None
    if not np.median(tri.roughness) < max_roughness:
        return None
    vectors, valid = normals
    turned = np.where(np.einsum("ij,ij->i", vectors, tri.normals) < 0, -1.0, 1.0)  # normals -> outward

    def heights(q: np.ndarray, side: np.ndarray) -> np.ndarray:
        return np.where(valid[q], side * turned[q], np.nan)

    return heights


def _rounds(tri: Triangulation, solid: np.ndarray, cand: np.ndarray, take: Callable[[np.ndarray], np.ndarray], value: bool) -> int:
    """Set ``solid`` to ``value`` (in place) at the simplices ``take(cand)`` picks, then at those it picks among
    their neighbours, round by round until it picks none; how many were set."""
    changed = 0
    while len(cand):
        go = take(cand)
        if len(go) == 0:
            break
        solid[go] = value
        changed += len(go)
        nxt = tri.neighbors[go].ravel()
        cand = np.unique(nxt[nxt >= 0])
    return changed
