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
each opening is closed by a fan to its centroid; the fan only separates cells, the winding
number of the faces as they came decides which cells are solid, so a fan across the unscanned
base of a part is kept and one through the body is dropped.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from printprep import backend
from printprep.mesh import Mesh, face_areas
from printprep.validate import edge_topology

__all__ = ["winding_solid", "close_openings", "INSIDE", "MIN_SOLID_FACES"]

INSIDE = 0.5  # |generalized winding number| at or above which a cell is solid (Jacobson et al. 2013)
MIN_SOLID_FACES = 4  # a piece with fewer faces cannot bound a volume (a tetrahedron has four)
OFFSET = 1e-5  # x bounding-box diagonal: how far beside a face its cells' winding is read
CELL_PROBES = 2000  # probes per cell whose winding number is read, at most (drawn by area)


def close_openings(mesh: Mesh) -> tuple[Mesh, int]:
    """Close every opening (edges used by one face) with a fan to the centroid of its edges.

    Returns the closed mesh and the number of openings. The fans' orientation continues the
    faces around them; they may cross other faces (the arrangement splits them there)."""
    f = mesh.faces
    n = len(mesh.vertices)
    heads, tails = f.ravel(), np.roll(f, -1, axis=1).ravel()
    topo = edge_topology(f, n)
    once = topo["counts"][topo["face_of_halfedge_edge"]] == 1
    if not once.any():
        return mesh, 0
    a, b = heads[once], tails[once]  # boundary half-edges a -> b; the fan runs b -> a
    _, label = connected_components(coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n)), directed=False)
    used, comp = np.unique(label[a], return_inverse=True)
    mid = (mesh.vertices[a] + mesh.vertices[b]) / 2.0
    centre = np.stack([np.bincount(comp, weights=mid[:, k]) for k in range(3)], axis=1) / np.bincount(comp)[:, None]
    fans = np.stack([b, a, n + comp], axis=1)
    out = Mesh(np.vstack([mesh.vertices, centre]), np.vstack([f, fans]), mesh.name, list(mesh.warnings))
    return out, int(len(used))


def _probes(vertices: np.ndarray, faces: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """Points ``eps`` beside each face's centroid, on its positive side then on its negative side."""
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    normal = np.cross(b - a, c - a)
    length = np.linalg.norm(normal, axis=1)
    normal[length > 0] /= length[length > 0, None]
    centre = (a + b + c) / 3.0
    return centre + eps * normal, centre - eps * normal


def winding_solid(mesh: Mesh) -> tuple[Mesh, dict[str, Any]]:
    """The boundary of the region ``mesh`` winds around (see the module docstring).

    Returns the new mesh (faces oriented outward; it may still touch itself along an edge or at
    a point, which the repair ladder's manifold step handles, and may hold slivers the clean step
    removes) and the counts: ``crossing_pairs``, ``faces_split`` (input faces cut along an
    intersection), ``faces_removed_inner`` (pieces of faces inside the solid), ``openings_closed``,
    ``fan_faces_kept``, ``cells``, ``solid_cells``, ``faces_before``, ``faces_after``."""
    import igl

    solid_faces = mesh.faces[face_areas(mesh.vertices, mesh.faces) > 0]  # CGAL refuses collinear faces
    closed, openings = close_openings(Mesh(mesh.vertices, solid_faces, mesh.name))
    vv, ff, birth, n_cells, cells, pairs = backend.arrangement(closed)
    probes = np.concatenate(_probes(vv, ff, OFFSET * mesh.diagonal))
    side = np.concatenate([cells[:, 0], cells[:, 1]])
    weight = np.concatenate([face_areas(vv, ff)] * 2)
    pick, weight = _sample(side, weight, n_cells)
    w = igl.fast_winding_number(mesh.vertices, mesh.faces, probes[pick])  # the faces as they came, not the fans
    inside = _cell_inside(w, side[pick], weight, n_cells)
    pos, neg = inside[cells[:, 0]], inside[cells[:, 1]]
    keep = pos != neg
    faces = ff[keep].copy()
    turn = pos[keep]  # inside on the positive side: the face points in
    faces[turn] = faces[turn][:, ::-1]
    used, inverse = np.unique(faces.ravel(), return_inverse=True)
    out = Mesh(vv[used], inverse.reshape(-1, 3), mesh.name, list(mesh.warnings))
    real = birth < len(solid_faces)  # the fans come after the faces
    pieces = np.bincount(birth[real], minlength=len(solid_faces))
    info = {
        "crossing_pairs": pairs,
        "faces_split": int((pieces > 1).sum()),
        "faces_removed_inner": int((pos & neg & real).sum()),
        "openings_closed": openings,
        "fan_faces_kept": int((keep & ~real).sum()),
        "cells": n_cells,
        "solid_cells": int(inside.sum()),
        "faces_before": int(len(mesh.faces)),
        "faces_after": int(len(out.faces)),
    }
    return out, info


def _sample(side: np.ndarray, weight: np.ndarray, n_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """(the probes whose winding number is read, their weights): every probe of a cell with at most
    CELL_PROBES, else CELL_PROBES of them drawn by area (seeded) and weighted alike, so that their median
    stands for the area-weighted median of all. Reading every probe of a 50k-face part took 1.2 s of 1.3."""
    order = np.argsort(side, kind="stable")
    start = np.searchsorted(side[order], np.arange(n_cells + 1))
    rng = np.random.default_rng(0)
    picks, weights = [], []
    for k in range(n_cells):
        mine = order[start[k]:start[k + 1]]
        if len(mine) <= CELL_PROBES:
            picks.append(mine)
            weights.append(weight[mine])
        else:
            p = weight[mine] / weight[mine].sum() if weight[mine].sum() > 0 else None
            picks.append(np.sort(rng.choice(mine, CELL_PROBES, replace=False, p=p)))
            weights.append(np.ones(CELL_PROBES))
    return np.concatenate(picks), np.concatenate(weights)


def _cell_inside(w: np.ndarray, side: np.ndarray, weight: np.ndarray, n_cells: int) -> np.ndarray:
    """(n_cells,) bool: the area-weighted median |winding number| of each cell's probes >= INSIDE.

    A median, not a mean: probes beside a face read half its own contribution wrong when the
    face is part of an open piece, and a few such probes must not flip a cell."""
    order = np.lexsort((np.abs(w), side))
    s, ws, aw = side[order], np.abs(w)[order], weight[order]
    start = np.searchsorted(s, np.arange(n_cells))
    end = np.searchsorted(s, np.arange(n_cells), side="right")
    cum = np.cumsum(aw)
    inside = np.zeros(n_cells, dtype=bool)
    for k in np.nonzero(end > start)[0]:
        base = cum[start[k] - 1] if start[k] else 0.0
        half = base + (cum[end[k] - 1] - base) / 2.0
        inside[k] = ws[min(int(np.searchsorted(cum, half, side="left")), end[k] - 1)] >= INSIDE
    inside[0] = False  # the unbounded cell
    return inside

