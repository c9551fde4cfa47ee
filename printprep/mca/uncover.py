"""Uncover: expose the points a solid buries under its surface.

Takes a solid whose boundary is a closed 2-manifold; removes boundary simplices that bridge over a
buried sample, each removal replacing one face by the three through the sample: the boundary stays
a closed 2-manifold, and no region is split (``regions.drop_small_regions(components=...)`` relies on it).
``tunnels`` finds the simplices between a sample buried deep in a notch and the outside, for the caller to
remove and repair (``algorithm._tunnel``): no tent reaches a sample under a layer of simplices whose vertices
all lie on the surface.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from printprep.mca.boundary import boundary_simplices, distinct, facet_size, open_facets
from printprep.mca.delaunay import FACET_OTHERS, Triangulation
from printprep.mca.manifold_repair import VertexStar

__all__ = ["uncover", "tunnels"]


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


def uncover(
    tri: Triangulation, solid: np.ndarray, *, depth: float, min_radius: float, max_height: float, max_rounds: int = 1000,
    normals: tuple[np.ndarray, np.ndarray] | None = None, max_roughness: float = np.inf, apexes: np.ndarray | None = None,
    toward: tuple[cKDTree, float, float] | None = None, max_radius: float = np.inf,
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

    ``apexes`` (n,) bool: only simplices whose apex is one of these are removed; ``max_radius``: only those of at
    most this circumradius. ``toward`` (a k-d tree of
    target points, reach, margin; normalised units) adds a test a simplex may pass instead of the normal tests:
    one of the 8 targets nearest the centre of its open facet, within reach of it, lies under the facet's plane
    (on the apex's side) by more than margin; ``_dig_out`` digs so toward samples buried deep in acute notches.

    A removal never splits the solid: the apex is on no boundary face, so every simplex round
    it is solid, and any two of the removed simplex's solid neighbours share an edge through
    the apex, round which they stay joined (``drop_small_regions(components=...)`` relies on it).
    """
    s, nb_all = tri.simplices, tri.neighbors
    solid = solid.copy()
    t_b, j_b = boundary_simplices(tri, solid)
    on_surface = np.zeros(len(tri.coords), bool)
    on_surface[s[t_b[:, None], FACET_OTHERS[tri.dim][j_b]].ravel()] = True
    cand = distinct(t_b)
    lo, hi = depth / tri.scale, max_height / tri.scale
    removed = 0
    for _ in range(max_rounds):
        cand = cand[solid[cand] & (tri.radius[cand] > min_radius) & (tri.radius[cand] <= max_radius) & ~tri.flat[cand]]
        open_ = open_facets(tri, solid, cand)
        j = np.argmax(open_, axis=1)
        ok = (open_.sum(axis=1) == 1) & ~on_surface[s[cand, j]]
        if apexes is not None:
            ok &= apexes[s[cand, j]]
        cand, j, open_ = cand[ok], j[ok], open_[ok]
        exposes_flat = (~open_ & np.append(tri.flat, False)[tri.across[cand]]).any(axis=1)
        cand, j = cand[~exposes_flat], j[~exposes_flat]
        facet = tri.coords[s[cand[:, None], FACET_OTHERS[tri.dim][j]]]
        area = facet_size(facet)
        height = tri.dim * tri.size[cand] / tri.scale**tri.dim / np.maximum(area, 1e-300)  # apex over facet
        deep = (height > lo) & (height <= hi)
        cand, height = cand[deep], height[deep]
        keep = None
        if normals is not None:
            assert tri.roughness is not None
            apex = s[cand, j[deep]]
            keep = normals[1][apex] & _ray_hits(tri.coords[apex], normals[0][apex], facet[deep])
            # a rough apex (at a corner its neighbours span three faces: its normal is none of theirs) instead
            # when the simplex lies outside a tangent plane of one of its vertices, as in a groove's corner
            # (at a convex edge or corner it lies inside them all)
            rough = tri.roughness[apex] >= max_roughness
            corners = s[cand[rough]]
            rise = np.einsum("tkj,tkj->tk", tri.coords[corners].mean(axis=1)[:, None] - tri.coords[corners], normals[0][corners])
            keep[rough] |= (normals[1][corners] & (rise > 0)).any(axis=1)
        if toward is not None:  # or: a target lies under the facet
            targets, reach, margin = toward
            f = facet[deep]
            plane = np.cross(f[:, 1] - f[:, 0], f[:, 2] - f[:, 0])
            gap, nearest = targets.query(f.mean(axis=1), k=8, distance_upper_bound=reach)
            target = targets.data[np.minimum(nearest, targets.n - 1)]  # (m, 8, 3)
            inward = np.sign(np.einsum("ij,ij->i", plane, tri.coords[s[cand, j[deep]]] - f[:, 0]))  # the apex's side
            under = np.einsum("ij,ikj->ik", plane, target - f[:, None, 0]) * inward[:, None]
            below = (np.isfinite(gap) & (under > margin * np.linalg.norm(plane, axis=1)[:, None])).any(axis=1)
            keep = below if keep is None else keep | below
        if keep is not None:
            cand, height = cand[keep], height[keep]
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


def tunnels(
    tri: Triangulation, solid: np.ndarray, targets: np.ndarray, depth: np.ndarray, normals: tuple[np.ndarray, np.ndarray], *,
    ball: np.ndarray, margin: float, detour: float, star: VertexStar,
) -> np.ndarray:
    """(t,) bool: the solid simplices between each buried sample of ``targets`` and the outside.

    Round a target, of the solid simplices whose vertices all lie within its ``ball`` x its ``depth`` (its
    distance to the surface, normalised units) of it, those that lie outside the part: the centroid is over the (outward) tangent plane of every
    vertex with a normal by more than -``margin``, and of one by more than ``margin`` (normalised units).
    Filling an acute notch, a simplex spans its two walls and lies outside both; under a wall it lies
    inside that wall's plane, even where the solid reaches past the other's. Those enclosed by the solid
    would only be filled again as a void, so each target also gets the cheapest path of simplices from its
    own to one with an open facet, through those simplices, each costing 1 if it lies outside and ``detour``
    if not. (The 20 mm cube with its base unscanned and noise: its letters' acute corners. With every simplex
    that had one vertex in the ball, paths ran through the part's large inner tetrahedra to the unscanned base:
    the dovetail block, 46k points with noise, surface p99 to the truth 0.43 -> 3.4% of the diagonal; 0.30 so.)
    ``star``: the triangulation's VertexStar.
    """
    s, nb = tri.simplices, tri.neighbors
    x, (normal, has) = tri.coords, normals
    closed = np.asarray(np.where(nb >= 0, solid[np.maximum(nb, 0)], False).all(axis=1))
    points = cKDTree(x)
    out = np.zeros(len(s), bool)
    local = np.full(len(s), -1)
    in_ball = np.zeros(len(x), bool)
    for p, reach in zip(targets, depth * ball, strict=True):
        inside = np.asarray(points.query_ball_point(x[p], reach), np.int64)
        cand = star.tets(inside)
        in_ball[inside] = True
        cand = cand[solid[cand] & in_ball[s[cand]].all(axis=1)]
        in_ball[inside] = False
        corners = s[cand]
        rise = np.einsum("tkj,tkj->tk", x[corners].mean(axis=1)[:, None] - x[corners], normal[corners])
        known = has[corners]
        outside = ((rise > -margin) | ~known).all(axis=1) & ((rise > margin) & known).any(axis=1)
        local[cand] = np.arange(len(cand))
        across = nb[cand]
        row, col = np.nonzero((across >= 0) & (local[np.maximum(across, 0)] >= 0))
        to = local[across[row, col]]
        # each step also costs its length, a little: two paths to an end do not tie, so the path is the same whatever
        # the simplices' numbering (HXT, TetGen and Qhull number the same tetrahedra differently); ends can (below)
        centre = x[corners].mean(axis=1)
        step = np.linalg.norm(centre[to] - centre[row], axis=1) / max(reach, 1e-300)
        graph = csr_matrix((np.where(outside, 1.0, detour)[to] + 1e-3 * step, (row, to)), shape=(len(cand), len(cand)))
        local[cand] = -1
        start, ends = np.flatnonzero((corners == p).any(axis=1)), np.flatnonzero(~closed[cand])
        out[cand[outside]] = True
        if len(start) == 0 or len(ends) == 0:
            continue
        cost, previous, _ = dijkstra(graph, indices=start, min_only=True, return_predecessors=True)
        # the cheapest end; among ends as cheap (starts with an open facet cost 0), the one first by its vertices,
        # which every engine numbers alike (by position in the list, the engine's numbering chose)
        tied = ends[cost[ends] == cost[ends].min()]
        k = int(tied[np.lexsort(np.sort(corners[tied], axis=1).T[::-1])[0]])
        if np.isfinite(cost[k]):
            while k >= 0:  # (a start's predecessor is negative)
                out[cand[k]] = True
                k = int(previous[k])
    return out
