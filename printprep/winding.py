"""The solid a surface means: the region it winds around, computed from its arrangement.

A self-intersecting surface (two limbs passing through each other, shells overlapping, a soup of
open pieces) still says where its inside is: the generalized winding number (Jacobson, Kavan and
Sorkine-Hornung 2013) of its faces is about 1 inside and about 0 outside, holes and all. The
arrangement (Zhou, Grinspun, Zorin and Jacobson 2016; libigl on CGAL's exact kernel, in
``backend.arrangement``) splits every crossing face along its intersection curves, so the faces
bound cells of space and meet only along edges. Each cell is labelled inside when the winding
number there is at least one half (in magnitude, so an inside-out file means the same solid);
the faces kept are those between an inside and an outside cell, turned to face out. Faces that
cross nothing keep their vertices exactly; faces between two inside cells (the parts of a limb
inside the body) are dropped.

Openings (boundary edges) would join the cells on their two sides, so before the arrangement
each opening is closed by a cap: its least-area triangulation on its own rim (a fan to its
centroid where the rim is not one simple cycle, or too long). The cap only separates cells, the
winding number of the faces as they came decides which cells are solid, so a cap across the
unscanned base of a part is kept and one through the body is dropped. A cap on the rim adds no
vertex off the input; a fan's centre lies off it (by about the opening's radius).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from printprep import backend
from printprep.mesh import Mesh, face_areas, face_keys
from printprep.validate import edge_topology

__all__ = ["winding_solid", "arrangement_input", "close_openings", "INSIDE", "MIN_SOLID_FACES"]

INSIDE = 0.5  # |generalized winding number| at or above which a cell is solid (Jacobson et al. 2013)
MIN_SOLID_FACES = 4  # a piece with fewer faces cannot bound a volume (a tetrahedron has four)
OFFSET = 1e-5  # x bounding-box diagonal: how far beside a face its cells' winding is read
CELL_PROBES = 2000  # probes per cell whose winding number is read, at most (drawn by area)
FILL_EDGES = 250  # openings of at most this many edges are capped on their rim (O(m^3): 0.1 s), longer ones by a fan
DEGENERATE_FILL = 1e-6  # x the opening's extent: a fill face of less area than its square counts as one of none


def close_openings(mesh: Mesh, *, fill: bool = True) -> tuple[Mesh, int]:
    """Close every opening (a cycle of edges used by one face each): with ``fill``, one of at most FILL_EDGES
    edges by the least-area triangulation of each simple cycle of its rim, on the rim's vertices; any other by
    a fan to the centroid of its edges.

    Returns the closed mesh and the number of openings. The new faces may cross other faces (the
    arrangement splits them there); a cap face with the corners of a face the mesh has is left out (that
    face spans the opening there already: open bodies that meet along a shared face, Wuson's limbs). The least-area fill is the
    soap film the winding number's half-level spans an opening with, drawn on the rim: it adds no vertex
    off the input (a centroid lies off it, 16% of the diagonal across the beetle's open underside)."""
    f = mesh.faces
    n = len(mesh.vertices)
    heads, tails = f.ravel(), np.roll(f, -1, axis=1).ravel()
    topo = edge_topology(f, n)
    once = topo["counts"][topo["face_of_halfedge_edge"]] == 1
    if not once.any():
        return mesh, 0
    a, b = heads[once], tails[once]  # boundary half-edges a -> b; the new faces run b -> a
    _, label = connected_components(coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n)), directed=False)
    used, comp = np.unique(label[a], return_inverse=True)
    filled: list[np.ndarray] = []
    fanned = np.zeros(len(used), dtype=bool)
    order = np.argsort(comp, kind="stable")
    bounds = np.searchsorted(comp[order], np.arange(len(used) + 1))
    for k in range(len(used)):
        mine = order[bounds[k]:bounds[k + 1]]  # the opening's boundary half-edges
        cycles = _cycles(a[mine], b[mine]) if fill and len(mine) <= FILL_EDGES else None
        tris = [_least_area_fill(mesh.vertices, c) for c in cycles] if cycles else [None]
        kept = [t for t in tris if t is not None]
        if len(kept) < len(tris):
            fanned[k] = True
        else:
            filled += kept
    fan = fanned[comp]
    rank = np.cumsum(fanned) - 1  # each fanned opening's centre, in order
    mid = (mesh.vertices[a[fan]] + mesh.vertices[b[fan]]) / 2.0
    fan_comp = rank[comp[fan]]
    count = np.bincount(fan_comp, minlength=int(fanned.sum()))
    centre = np.stack([np.bincount(fan_comp, weights=mid[:, j], minlength=len(count)) for j in range(3)], axis=1) / np.maximum(count, 1)[:, None]
    fans = np.stack([b[fan], a[fan], n + fan_comp], axis=1)
    caps = np.vstack([np.zeros((0, 3), dtype=np.int64), *filled])
    caps = caps[~np.isin(face_keys(Mesh(mesh.vertices, caps)), face_keys(mesh))]  # a face of another piece spans it there already
    out = Mesh(np.vstack([mesh.vertices, centre]), np.vstack([f, caps, fans]), mesh.name, list(mesh.warnings))
    return out, int(len(used))


def _cycles(a: np.ndarray, b: np.ndarray) -> list[list[int]] | None:
    """The boundary edges ``a - b`` as simple cycles of vertices (a rim that touches itself at a vertex is two
    or more; a rim open at two ends is closed by the chord between them), or None when more than two vertices
    lie at an odd number of them, or a cycle has fewer than three vertices. The edges'
    directions are not followed: faces turned against their neighbours reverse them, and a cap's turn does
    not matter (it only separates cells; the output's faces are turned by the winding number)."""
    around: dict[int, list[int]] = {}
    for x, y in zip(a.tolist(), b.tolist(), strict=True):
        around.setdefault(x, []).append(y)
        around.setdefault(y, []).append(x)
    odd = [v for v, near in around.items() if len(near) % 2]
    if len(odd) > 2:
        return None
    if odd:  # an open rim (its ends on edges of more than two faces, as a fan's would be): closed by a chord
        around[odd[0]].append(odd[1])
        around[odd[1]].append(odd[0])
    cycles: list[list[int]] = []
    for start in list(around):
        path: list[int] = [start]
        at: dict[int, int] = {start: 0}
        while around[path[-1]]:
            here = path[-1]
            nxt = around[here].pop()
            around[nxt].remove(here)
            if nxt in at:  # a cycle closes: take it off the path
                k = at[nxt]
                cycles.append(path[k:])
                for v in path[k + 1:]:
                    del at[v]
                path = path[:k + 1]
            else:
                at[nxt] = len(path)
                path.append(nxt)
    return cycles if all(len(c) >= 3 for c in cycles) else None


def _least_area_fill(vertices: np.ndarray, cycle: list[int]) -> np.ndarray | None:
    """(m - 2, 3) faces triangulating the simple cycle of vertices ``cycle`` (m of them, at least three) with
    the least total area, each run as the cycle; None when every triangulation has a face of no area (CGAL
    refuses it).

    The classic dynamic programme over the cycle (Barequet and Sharir 1995; Liepa 2003 without the dihedral
    term): best[i, j] is the least area of the polygon i..j closed by the chord j -> i, O(m^3) work in m numpy steps."""
    m = len(cycle)
    if m < 3:
        return None
    p = vertices[np.asarray(cycle)]
    floor = (DEGENERATE_FILL * np.ptp(p, axis=0).max()) ** 2
    best = np.full((m, m), np.inf)
    split = np.zeros((m, m), dtype=np.int64)
    i = np.arange(m - 1)
    best[i, i + 1] = 0.0
    for gap in range(2, m):
        i = np.arange(m - gap)[:, None]
        j = i + gap
        k = i + np.arange(1, gap)[None, :]  # every apex between i and j, one row per chord
        area = 0.5 * np.linalg.norm(np.cross(p[k] - p[i], p[j] - p[i]), axis=2)
        cost = best[i, k] + best[k, j] + np.where(area > floor, area, np.inf)
        pick = np.argmin(cost, axis=1)
        rows = np.arange(len(pick))
        best[i[:, 0], j[:, 0]] = cost[rows, pick]
        split[i[:, 0], j[:, 0]] = k[rows, pick]
    if not np.isfinite(best[0, m - 1]):
        return None
    faces, todo = [], [(0, m - 1)]
    while todo:
        i0, j0 = todo.pop()
        if j0 - i0 < 2:
            continue
        k0 = int(split[i0, j0])
        faces.append((cycle[i0], cycle[k0], cycle[j0]))
        todo += [(i0, k0), (k0, j0)]
    return np.asarray(faces, dtype=np.int64)


def _probes(vertices: np.ndarray, faces: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """Points ``eps`` beside each face's centroid, on its positive side then on its negative side."""
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    normal = np.cross(b - a, c - a)
    length = np.linalg.norm(normal, axis=1)
    normal[length > 0] /= length[length > 0, None]
    centre = (a + b + c) / 3.0
    return centre + eps * normal, centre - eps * normal


def arrangement_input(mesh: Mesh, *, fill: bool = True) -> tuple[Mesh, np.ndarray, int]:
    """What ``winding_solid`` arranges: (``mesh`` without its faces of no area, which CGAL refuses, and its
    openings capped (``close_openings``); those faces; the number of openings)."""
    solid_faces = mesh.faces[face_areas(mesh.vertices, mesh.faces) > 0]
    closed, openings = close_openings(Mesh(mesh.vertices, solid_faces, mesh.name), fill=fill)
    return closed, solid_faces, openings


def winding_solid(mesh: Mesh, *, arranged: tuple[Any, ...] | None = None, fill: bool = True) -> tuple[Mesh, dict[str, Any]]:
    """The boundary of the region ``mesh`` winds around (see the module docstring). ``arranged``: the
    arrangement of ``arrangement_input(mesh, fill=fill)[0]``, when it was computed already
    (``backend.arrangement``); ``fill=False`` caps every opening by a fan (``close_openings``).

    Returns the new mesh (faces oriented outward; rounded to doubles, it may touch itself along an
    edge or at a point and hold slivers, which ``printprep.settle`` takes out) and the counts:
    ``crossing_pairs``, ``faces_split`` (input faces cut along an intersection), ``faces_removed_inner``
    (pieces of faces inside the solid), ``openings_closed``, ``openings_fanned`` (of them, capped by a fan),
    ``caps_on_rims`` (``fill``), ``cap_faces_kept``, ``cells``,
    ``solid_cells``, ``faces_before``, ``faces_after``."""
    import igl

    closed, solid_faces, openings = arrangement_input(mesh, fill=fill)
    vv, ff, birth, n_cells, cells, pairs = arranged if arranged is not None else backend.arrangement(closed)
    probes = np.concatenate(_probes(vv, ff, OFFSET * mesh.diagonal))
    side = np.concatenate([cells[:, 0], cells[:, 1]])
    weight = np.concatenate([face_areas(vv, ff)] * 2)
    pick, weight = _sample(side, weight, probes, n_cells)
    w = igl.fast_winding_number(mesh.vertices, mesh.faces, probes[pick])  # the faces as they came, not the caps
    inside = _thin_cells_follow(_cell_inside(w, side[pick], weight, n_cells), vv, ff, cells, n_cells, OFFSET * mesh.diagonal)
    pos, neg = inside[cells[:, 0]], inside[cells[:, 1]]
    keep = pos != neg
    faces = ff[keep].copy()
    turn = pos[keep]  # inside on the positive side: the face points in
    faces[turn] = faces[turn][:, ::-1]
    used, inverse = np.unique(faces.ravel(), return_inverse=True)
    out = Mesh(vv[used], inverse.reshape(-1, 3), mesh.name, list(mesh.warnings))
    real = birth < len(solid_faces)  # the caps come after the faces
    pieces = np.bincount(birth[real], minlength=len(solid_faces))
    info = {
        "crossing_pairs": pairs,
        "faces_split": int((pieces > 1).sum()),
        "faces_removed_inner": int((pos & neg & real).sum()),
        "openings_closed": openings,
        "openings_fanned": int(len(closed.vertices) - len(mesh.vertices)),
        "caps_on_rims": fill,
        "cap_faces_kept": int((keep & ~real).sum()),
        "cells": n_cells,
        "solid_cells": int(inside.sum()),
        "faces_before": int(len(mesh.faces)),
        "faces_after": int(len(out.faces)),
    }
    return out, info


def _sample(side: np.ndarray, weight: np.ndarray, probes: np.ndarray, n_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """(the probes whose winding number is read, their weights): none of the outside cell's (it is outside),
    every probe of a cell with at most CELL_PROBES, else the CELL_PROBES drawn by area (Efraimidis and
    Spirakis's weighted sampling, each probe's random key a hash of its position, so that the draw does not
    depend on the order of the faces), weighted alike: their median stands for the area-weighted median of
    all. Reading every probe of a 51k-face part took 1.2 s of the winding step's 1.3."""
    order = np.argsort(side, kind="stable")
    start = np.searchsorted(side[order], np.arange(n_cells + 1))
    picks, weights = [np.zeros(0, dtype=np.int64)], [np.zeros(0)]
    for k in range(1, n_cells):
        mine = order[start[k]:start[k + 1]]
        if len(mine) <= CELL_PROBES:
            picks.append(mine)
            weights.append(weight[mine])
        else:
            with np.errstate(divide="ignore", over="ignore"):  # a face of no area: key -inf, drawn last
                key = np.log(_position_hash(probes[mine])) / weight[mine]
            picks.append(np.sort(mine[np.argpartition(-key, CELL_PROBES)[:CELL_PROBES]]))
            weights.append(np.ones(CELL_PROBES))
    return np.concatenate(picks), np.concatenate(weights)


def _position_hash(points: np.ndarray) -> np.ndarray:
    """(n,) floats in (0, 1), a function of each point's coordinates alone (splitmix64 of their bits)."""
    bits = np.ascontiguousarray(points, dtype=np.float64).view(np.uint64)
    with np.errstate(over="ignore"):
        h = bits[:, 0] ^ (bits[:, 1] * np.uint64(0x9E3779B97F4A7C15)) ^ (bits[:, 2] * np.uint64(0xC2B2AE3D27D4EB4F))
        h = (h ^ (h >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        h = (h ^ (h >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        h ^= h >> np.uint64(31)
    return ((h >> np.uint64(11)).astype(np.float64) + 0.5) / 2.0**53


def _thin_cells_follow(inside: np.ndarray, vv: np.ndarray, ff: np.ndarray, cells: np.ndarray, n_cells: int, offset: float) -> np.ndarray:
    """``inside`` with each cell thinner than the probes' offset (twice its volume over its area, under twice
    the offset: the probes beside its faces read the cells beyond it) given the label of the cells across
    the larger part of its area. A sliver cell where nearly coincident faces meet was labelled as the cells
    beyond it are, and kept a shell of no volume glued to the surface, turned against it (Wuson's limbs)."""
    a, b, c = vv[ff[:, 0]], vv[ff[:, 1]], vv[ff[:, 2]]
    tet = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0  # each face's normal points to its positive cell, cells[:, 0]
    area = face_areas(vv, ff)
    volume = np.bincount(cells[:, 1], tet, minlength=n_cells) - np.bincount(cells[:, 0], tet, minlength=n_cells)
    around = np.bincount(cells.ravel(), np.repeat(area, 2), minlength=n_cells)
    thin = np.abs(volume) < offset * around
    thin[0] = False  # the unbounded cell
    out = inside.copy()
    for k in np.nonzero(thin)[0].tolist():
        on_pos, on_neg = cells[:, 0] == k, cells[:, 1] == k
        across = np.concatenate([cells[on_pos, 1], cells[on_neg, 0]])
        share = np.where(across == k, 0.0, np.concatenate([area[on_pos], area[on_neg]]))
        out[k] = share[inside[across]].sum() > share[~inside[across]].sum()
    return out


def _cell_inside(w: np.ndarray, side: np.ndarray, weight: np.ndarray, n_cells: int) -> np.ndarray:
    """(n_cells,) bool: the area-weighted median |winding number| of each cell's probes >= INSIDE.

    A median, not a mean: probes beside a face read half its own contribution wrong when the
    face is part of an open piece, and a few such probes must not flip a cell."""
    order = np.lexsort((np.abs(w), side))
    s, ws, aw = side[order], np.abs(w)[order], weight[order]
    start = np.searchsorted(s, np.arange(n_cells))
    end = np.searchsorted(s, np.arange(n_cells), side="right")
    inside = np.zeros(n_cells, dtype=bool)
    for k in np.nonzero(end > start)[0]:
        # each cell's own running sum: one over all cells loses a small cell's areas against the large ones before it
        cum = np.cumsum(aw[start[k]:end[k]])
        inside[k] = ws[start[k] + min(int(np.searchsorted(cum, cum[-1] / 2.0, side="left")), end[k] - start[k] - 1)] >= INSIDE
    inside[0] = False  # the unbounded cell
    return inside

