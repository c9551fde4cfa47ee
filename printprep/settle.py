"""The winding solid, settled: what rounding its exact arrangement to doubles leaves, made printable.

CGAL computes the arrangement exactly and libigl rounds its vertices to doubles. CGAL then finds no
crossing in the winding solid, but the solid may touch itself along an edge or at a point (two limbs
meeting: more than two faces on an edge), hold faces with edges of nanometres where crossings met, and
sheets a nanometre apart, which PyMeshLab's test (floating point, no exact predicates) reads as crossing.
``settle`` takes these out where they are and nowhere else:

1. both faces of each membrane (the same three vertices, opposite turns) are dropped;
2. the solid is split where it touches itself: the faces round such an edge or vertex get copies of
   it of their own (PyMeshLab's non-manifold repair by vertex splitting, no vertex moved);
3. the slivers (faces of no area, or with an edge under SLIVER x the diagonal) in the trouble (below)
   are collapsed edge by edge, each collapse kept only where it neither pinches the surface nor turns
   a face over; where that does not do, manifold3d collapses them (its simplification at SLIVER x the
   diagonal, in float32), and the vertices away from the trouble get their exact positions back;
4. the copies of each split vertex move APART x the diagonal apart, each toward the middle of its own
   faces, so the two sides no longer touch.

The trouble is the faces PyMeshLab flags, the degenerate faces, the faces on an edge of more than two
faces or in a membrane, and the vertices the split copied; SETTLE_RINGS rings of neighbours round it are
tried, fewest first, until the result validates. A vertex moves by at most APART, or onto a vertex it
shares a sliver with: the surface stays where the winding number put it (within 1e-6 of the diagonal).
On the six self-intersecting files of tests/data/meshes this is what makes Wuson (51 open bodies rebuilt
from a soup) printable; manmade parts whose arrangement has slivers only (manifold's self_intersectA)
settle by the collapses alone, every face away from the crossings kept.
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from printprep import backend
from printprep.mesh import Mesh, drop_unreferenced, face_areas, face_keys, membrane_faces
from printprep.validate import DEGENERATE_AREA, Validation, edge_topology, validate

__all__ = ["settle", "SLIVER", "APART", "SETTLE_RINGS"]

SLIVER = 1e-6  # x diagonal: an edge shorter than this is a sliver's (the arrangement's rounding), collapsed
APART = 1e-6  # x diagonal: how far each copy of a vertex where the solid touches itself moves into its own side
SETTLE_RINGS = (0, 1, 2, 3, 5, 8)  # rings of neighbours round the trouble that may change, fewest first
COLLAPSE_ROUNDS = 20


def settle(solid: Mesh, source: Mesh) -> tuple[Mesh, dict[str, Any], Validation] | None:
    """(the settled solid, what was done, its validation) when that validates as printable, else None (see
    the module). ``source`` is the mesh the solid was computed from: where the solid has only its vertices,
    it is not trouble."""
    f = backend.FILTERS
    membranes = membrane_faces(solid.faces, len(solid.vertices))
    base = drop_unreferenced(Mesh(solid.vertices, solid.faces[~membranes], solid.name))
    if len(base.faces) == 0:
        return None
    topo = edge_topology(base.faces, len(base.vertices))
    many = (topo["counts"][topo["face_of_halfedge_edge"]] > 2).reshape(-1, 3).any(axis=1)
    split = base
    if many.any() or _pinched(base.faces, len(base.vertices)).any():
        steps: list[tuple[str, dict[str, Any]]] = [(f["repair_nm_edges"], {"method": "Split Vertices"}), (f["repair_nm_vertices"], {"vertdispratio": 0.0})]
        split = drop_unreferenced(backend.pymeshlab_repair(base, steps * 2, "splitting where the solid touches itself"))
        left = edge_topology(split.faces, len(split.vertices))["counts"] > 2
        if left.any() and (mine := _split_touching(split)) is not None:
            split = mine
    trouble = _trouble(solid, source, membranes, split)[cKDTree(solid.vertices).query(split.vertices)[1]]
    counts = {"membrane_faces_removed": int(membranes.sum()), "vertices_split": int(len(split.vertices) - len(base.vertices)),
              "trouble_vertices": int(trouble.sum())}
    sliver_area, sliver_edge = DEGENERATE_AREA * solid.diagonal**2, SLIVER * solid.diagonal
    tried: set[bytes] = set()  # a wider region that changes nothing is not validated again
    regions = _regions(split.faces, trouble)
    for rings, region in regions:
        collapsed, n = _collapse_slivers(split, region, sliver_area, sliver_edge)
        out, apart = _move_apart(collapsed, APART * solid.diagonal)
        if (key := _key(out)) in tried:
            continue
        tried.add(key)
        if (check := validate(out)).printable:
            return out, {**counts, "how": "collapsed in place", "rings": rings, "slivers_collapsed": n, "vertices_moved_apart": apart}, check
    man, _ = split.to_manifold()
    if man is None:
        return None
    rounded = Mesh.from_manifold(man.simplify(sliver_edge), solid.name)  # float32
    if len(rounded.faces) == 0:
        return None
    dist, nearest = cKDTree(split.vertices).query(rounded.vertices)
    only_rounded = dist <= 4 * np.finfo(np.float32).eps * float(np.abs(split.vertices).max())
    everywhere: list[tuple[int | str, np.ndarray]] = [("all", np.ones(len(split.vertices), dtype=bool))]
    for reach, region in [*regions, *everywhere]:
        back = only_rounded & ~region[nearest]
        v = rounded.vertices.copy()
        v[back] = split.vertices[nearest[back]]
        out, apart = _move_apart(Mesh(v, rounded.faces, solid.name), APART * solid.diagonal)
        if (key := _key(out)) in tried:
            continue
        tried.add(key)
        if (check := validate(out)).printable:
            return out, {**counts, "how": "collapsed by manifold3d", "rings": reach,
                         "faces_collapsed": int(len(split.faces) - len(out.faces)),
                         "vertices_rounded": int(len(out.vertices) - back.sum()), "vertices_moved_apart": apart}, check
    return None


def _key(mesh: Mesh) -> bytes:
    """A digest of the mesh's arrays: a result already validated is not validated again."""
    return hashlib.blake2b(mesh.vertices.tobytes() + mesh.faces.tobytes(), digest_size=16).digest()


def _regions(faces: np.ndarray, trouble: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """(rings, the trouble grown by that many rings of neighbours) for each of SETTLE_RINGS."""
    out, region, done = [], trouble.copy(), 0
    for rings in SETTLE_RINGS:
        for _ in range(rings - done):
            region[faces[region[faces].any(axis=1)].ravel()] = True
        done = rings
        out.append((rings, region.copy()))
    return out


def _trouble(solid: Mesh, source: Mesh, membranes: np.ndarray, split: Mesh) -> np.ndarray:
    """(vertices of ``solid``,) bool: the vertices ``source`` does not have (where the arrangement's faces
    cross, the centres of the caps across openings) and those of their faces, of degenerate faces, of faces on
    an edge of more than two faces or in a membrane, and those the split copied."""
    fresh = cKDTree(source.vertices).query(solid.vertices)[0] > 0
    bad = membranes | (face_areas(solid.vertices, solid.faces) <= DEGENERATE_AREA * solid.diagonal**2) | fresh[solid.faces].any(axis=1)
    bad |= ~np.isin(face_keys(solid), face_keys(source))  # the fills across openings, on the source's vertices
    topo = edge_topology(solid.faces, len(solid.vertices))
    bad |= (topo["counts"][topo["face_of_halfedge_edge"]] > 2).reshape(-1, 3).any(axis=1)
    mark = np.zeros(len(solid.vertices), dtype=bool)
    mark[solid.faces[bad].ravel()] = True
    _, inverse, counts = np.unique(split.vertices, axis=0, return_inverse=True, return_counts=True)
    copied = split.vertices[counts[inverse.ravel()] > 1]
    if len(copied):
        mark[cKDTree(solid.vertices).query(copied)[1]] = True
    return mark


def _edge_pairs(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """(a, b): the half-edges (corner k runs k -> k + 1) next to each other on one edge, in order of the edge."""
    heads, tails = faces.ravel(), np.roll(faces, -1, axis=1).ravel()
    key_edge = np.minimum(heads, tails).astype(np.int64) * n_vertices + np.maximum(heads, tails)
    order = np.argsort(key_edge, kind="stable")
    same = key_edge[order][1:] == key_edge[order][:-1]
    return order[:-1][same], order[1:][same]


def _fans(faces: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(corners,) a label per corner: the corners of one vertex joined across the edges at it, over the
    pairs of half-edges ``a``, ``b`` on one edge (their faces count as neighbours)."""
    corner_vertex = faces.ravel()
    n = len(corner_vertex)
    na, nb = (a // 3) * 3 + (a % 3 + 1) % 3, (b // 3) * 3 + (b % 3 + 1) % 3  # the corners at the half-edges' heads
    # each end of the edge joins the two faces' corners there, whichever way the faces run it
    pairs = np.vstack([np.stack(p, axis=1) for p in ((a, nb), (na, b), (a, b), (na, nb))])
    pairs = pairs[corner_vertex[pairs[:, 0]] == corner_vertex[pairs[:, 1]]]
    return connected_components(coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n)), directed=False)[1]


def _pinched(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """(vertices,) bool: vertices whose faces form more than one fan (joined through the edges at the vertex)."""
    n = faces.size
    fans = np.unique(faces.ravel().astype(np.int64) * n + _fans(faces, *_edge_pairs(faces, n_vertices)))  # one key per (vertex, fan)
    return np.bincount(fans // n, minlength=n_vertices) > 1


def _split_touching(mesh: Mesh) -> Mesh | None:
    """``mesh`` (outward, as the winding solid is) split where it touches itself, or None where the faces round
    an edge do not alternate inside and outside. Round an edge of more than two faces, the faces are taken
    in order of their angle about it, and each is paired with the next where the wedge between them is
    inside: the two sides of one solid stay joined there, each solid gets an edge of its own; then each vertex
    gets a copy for each fan of its faces (no vertex moves). PyMeshLab's splitting leaves some such edges."""
    v, f = mesh.vertices, mesh.faces
    heads, tails = f.ravel(), np.roll(f, -1, axis=1).ravel()
    a, b = _edge_pairs(f, len(v))
    key = np.minimum(heads, tails).astype(np.int64) * len(v) + np.maximum(heads, tails)
    edge_of = np.unique(key, return_inverse=True)[1].ravel()
    count = np.bincount(edge_of)[edge_of]  # faces on each half-edge's edge
    simple = (count[a] == 2) & (count[b] == 2)
    pa, pb = [a[simple]], [b[simple]]
    normal = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    for edge in np.unique(key[count > 2]).tolist():
        half = np.nonzero(key == edge)[0]
        if len(half) % 2:
            return None
        u, w = v[heads[half[0]]], v[tails[half[0]]]
        axis = (w - u) / np.linalg.norm(w - u)
        third = v[f[half // 3, (half % 3 + 2) % 3]] - u
        radial = third - np.outer(third @ axis, axis)
        e1 = radial[0] / np.linalg.norm(radial[0])
        angle = np.arctan2(radial @ np.cross(axis, e1), radial @ e1)
        inside_after = (normal[half // 3] * np.cross(axis, radial)).sum(axis=1) < 0  # the wedge turning on from the face
        order = np.argsort(angle)
        ring = half[order]
        starts = inside_after[order]
        if not (starts[::2].all() and not starts[1::2].any()) and not (starts[1::2].all() and not starts[::2].any()):
            return None
        first = 0 if starts[0] else 1
        pa.append(ring[first::2])
        pb.append(np.roll(ring, -1)[first::2])
    fan = _fans(f, np.concatenate(pa), np.concatenate(pb))
    corner = f.ravel().astype(np.int64)
    keys, inverse = np.unique(corner * f.size + fan, return_inverse=True)
    return Mesh(v[keys // f.size], inverse.reshape(-1, 3), mesh.name, list(mesh.warnings))


def _collapse_slivers(mesh: Mesh, movable: np.ndarray, min_area: float, min_edge: float) -> tuple[Mesh, int]:
    """Each sliver whose vertices are all ``movable`` loses its shortest edge: the edge's second vertex joins
    its first, which keeps its position, where the two share exactly the two neighbours across the edge (the
    link condition: no pinch) and no other face round the second turns over. Rounds of independent collapses
    until none is left or none can be made; (the mesh, collapses)."""
    v, f = mesh.vertices, mesh.faces.copy()
    total = 0
    for _ in range(COLLAPSE_ROUNDS):
        edges = np.linalg.norm(v[f] - v[np.roll(f, -1, axis=1)], axis=2)  # edge k runs corner k -> k + 1
        sliver = ((face_areas(v, f) <= min_area) | (edges.min(axis=1) < min_edge)) & movable[f].all(axis=1)
        if not sliver.any():
            break
        faces_of: dict[int, list[int]] = {}  # the faces round each vertex of a face with a movable vertex
        for i in np.nonzero(movable[f].any(axis=1))[0].tolist():
            for x in f[i].tolist():
                faces_of.setdefault(x, []).append(i)
        locked: set[int] = set()
        alive = np.ones(len(f), dtype=bool)
        done = 0
        candidates = np.nonzero(sliver)[0]
        for i in candidates[np.argsort(edges[candidates].min(axis=1))]:
            k = int(np.argmin(edges[i]))
            a, b = int(f[i, k]), int(f[i, (k + 1) % 3])
            if a in locked or b in locked:
                continue
            around_a, around_b = set(faces_of[a]), set(faces_of[b])
            across = around_a & around_b
            if len(across) != 2:
                continue
            ring_a = {x for j in around_a for x in f[j].tolist()} - {a}
            ring_b = {x for j in around_b for x in f[j].tolist()} - {b}
            if ring_a & ring_b != {x for j in across for x in f[j].tolist()} - {a, b}:
                continue  # the collapse would pinch the surface
            moved = np.array(sorted(around_b - across), dtype=np.int64)
            before = np.cross(v[f[moved, 1]] - v[f[moved, 0]], v[f[moved, 2]] - v[f[moved, 0]])
            after_faces = np.where(f[moved] == b, a, f[moved])
            after = np.cross(v[after_faces[:, 1]] - v[after_faces[:, 0]], v[after_faces[:, 2]] - v[after_faces[:, 0]])
            if ((before * after).sum(axis=1) < 0).any():
                continue  # a face would turn over
            f[moved] = after_faces
            alive[list(across)] = False
            locked |= ring_a | ring_b | {a, b}
            done += 1
        f = f[alive]
        total += done
        if not done:
            break
    return drop_unreferenced(Mesh(v, f, mesh.name, list(mesh.warnings))), total


def _move_apart(mesh: Mesh, distance: float) -> tuple[Mesh, int]:
    """Vertices that share a position (the copies of a split vertex) each moved ``distance`` toward the mean of
    its faces' centroids; (the mesh, how many moved)."""
    v, f = mesh.vertices.copy(), mesh.faces
    _, inverse, counts = np.unique(v, axis=0, return_inverse=True, return_counts=True)
    shared = counts[inverse.ravel()] > 1
    if not shared.any():
        return mesh, 0
    centre = np.zeros_like(v)
    np.add.at(centre, f.ravel(), np.repeat(v[f].mean(axis=1), 3, axis=0))
    centre /= np.maximum(np.bincount(f.ravel(), minlength=len(v)), 1)[:, None]
    toward = centre - v
    length = np.linalg.norm(toward, axis=1)
    length[length == 0] = 1.0
    v[shared] += distance * toward[shared] / length[shared, None]
    return Mesh(v, f, mesh.name, list(mesh.warnings)), int(shared.sum())
