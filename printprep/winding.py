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

__all__ = ["winding_solid", "arrangement_input", "close_openings", "INSIDE", "MIN_SOLID_FACES"]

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


def arrangement_input(mesh: Mesh) -> tuple[Mesh, np.ndarray, int]:
    """What ``winding_solid`` arranges: (``mesh`` without its faces of no area, which CGAL refuses, and its
    openings closed by fans; those faces; the number of openings)."""
    solid_faces = mesh.faces[face_areas(mesh.vertices, mesh.faces) > 0]
    closed, openings = close_openings(Mesh(mesh.vertices, solid_faces, mesh.name))
    return closed, solid_faces, openings


def winding_solid(mesh: Mesh, *, arranged: tuple[Any, ...] | None = None) -> tuple[Mesh, dict[str, Any]]:
    """The boundary of the region ``mesh`` winds around (see the module docstring). ``arranged``: the
    arrangement of ``arrangement_input(mesh)[0]``, when it was computed already (``backend.arrangement``).

    Returns the new mesh (faces oriented outward; rounded to doubles, it may touch itself along an
    edge or at a point and hold slivers, which ``printprep.settle`` takes out) and the counts:
    ``crossing_pairs``, ``faces_split`` (input faces cut along an intersection), ``faces_removed_inner``
    (pieces of faces inside the solid), ``openings_closed``, ``fan_faces_kept``, ``cells``,
    ``solid_cells``, ``faces_before``, ``faces_after``."""
    import igl

    closed, solid_faces, openings = arrangement_input(mesh)
    vv, ff, birth, n_cells, cells, pairs = arranged if arranged is not None else backend.arrangement(closed)
    probes = np.concatenate(_probes(vv, ff, OFFSET * mesh.diagonal))
    side = np.concatenate([cells[:, 0], cells[:, 1]])
    weight = np.concatenate([face_areas(vv, ff)] * 2)
    pick, weight = _sample(side, weight, probes, n_cells)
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

