"""Is a mesh printable? Checks that count each defect class, and one verdict.

``validate(mesh)`` returns a ``Validation``: a list of ``Check`` (name, count,
pass/fail, what it means and what to do) and the geometry in millimetres. A mesh
is printable when every check passes: manifold3d accepts it with a positive volume,
every edge has exactly two faces, no vertex is pinched, winding is consistent and
outward, there are no degenerate, duplicate or self-intersecting faces.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from printprep import backend
from printprep.errors import InputError
from printprep.mesh import Mesh, face_areas, face_tetrahedra

__all__ = ["scan_check", "open_scan_check", "cloud_verdict", "Check", "Validation", "PendingValidation", "validate", "start_validation", "edge_topology", "shell_labels", "shell_volumes", "SCHEMA_VERSION", "DEGENERATE_AREA"]

SCHEMA_VERSION = "printprep.validation/2"  # 2: metrics.holes (boundary loops, counted in-process) replaced holes_pymeshlab
DEGENERATE_AREA = 1e-12  # x diagonal^2: faces with less area are degenerate


@dataclass
class Check:
    name: str
    passed: bool
    count: int
    detail: str
    advice: str = ""


@dataclass
class Validation:
    checks: list[Check]
    metrics: dict[str, Any]
    shells: list[dict[str, Any]] = field(default_factory=list)

    @property
    def printable(self) -> bool:
        return all(c.passed for c in self.checks)

    @property
    def failed(self) -> list[Check]:
        return [c for c in self.checks if not c.passed]

    def count(self, name: str) -> int:
        return next(c.count for c in self.checks if c.name == name)

    def to_dict(self) -> dict[str, Any]:
        return {
            "schema": SCHEMA_VERSION,
            "printable": self.printable,
            "failed": [c.name for c in self.failed],
            "checks": [asdict(c) for c in self.checks],
            "metrics": self.metrics,
            "shells": self.shells,
        }


def edge_topology(faces: np.ndarray, n_vertices: int) -> dict[str, np.ndarray]:
    """Per undirected edge: vertices, face count, and whether two faces run it the same way."""
    a = faces.ravel().astype(np.int64)
    b = np.roll(faces, -1, axis=1).ravel().astype(np.int64)
    n = np.int64(max(n_vertices, 1))
    if len(a) == 0:
        return {"edges": np.zeros((0, 2), np.int64), "counts": np.zeros(0, np.int64),
                "face_of_halfedge_edge": np.zeros(0, np.int64), "same_way": np.zeros(0, bool)}
    undirected = np.minimum(a, b) * n + np.maximum(a, b)
    # one sort: half-edges keyed by undirected edge and direction; a repeated key is two faces
    # running an edge the same way
    keyed, key_inverse, key_counts = np.unique(undirected * 2 + (a > b), return_inverse=True, return_counts=True)
    und = keyed >> 1  # sorted
    first = np.concatenate([[True], und[1:] != und[:-1]])
    edges = und[first]
    edge_of_key = np.cumsum(first) - 1
    counts = np.bincount(edge_of_key, weights=key_counts, minlength=len(edges)).astype(np.int64)
    inverse = edge_of_key[key_inverse.ravel()]
    same_way = np.bincount(edge_of_key, weights=key_counts > 1, minlength=len(edges)) > 0
    return {
        "edges": np.column_stack([edges // n, edges % n]),
        "counts": counts,
        "face_of_halfedge_edge": inverse,
        "same_way": same_way,
    }


def _distinct_faces(faces: np.ndarray, n_vertices: int) -> int:
    """Faces that differ as vertex sets (a face and its copy in another order count once)."""
    if len(faces) == 0:
        return 0
    f = np.sort(faces, axis=1).astype(np.int64)
    n = max(n_vertices, 1)
    if n < 2_000_000:  # n**3 < 2**63: one integer key per face
        return len(np.unique((f[:, 0] * n + f[:, 1]) * n + f[:, 2]))
    return len(np.unique(f, axis=0))


def shell_labels(mesh: Mesh) -> tuple[int, np.ndarray]:
    """(number of shells, (m,) shell of each face); faces joined through shared vertices."""
    f = mesh.faces
    m = len(f)
    # faces joined through shared vertices: face -> vertex bipartite graph
    rows = np.repeat(np.arange(m), 3)
    graph = coo_matrix((np.ones(3 * m, np.int8), (rows, m + f.ravel())), shape=(m + len(mesh.vertices),) * 2)
    _, labels = connected_components(graph.tocsr(), directed=False)
    face_labels = labels[:m]
    uniq, compact = np.unique(face_labels, return_inverse=True)
    return len(uniq), compact


def shell_volumes(mesh: Mesh, labels: np.ndarray, count: int, vol6: np.ndarray | None = None) -> np.ndarray:
    """(count,) signed volume of each shell (``vol6``: ``face_tetrahedra``'s first part, if made)."""
    vol6 = face_tetrahedra(mesh.vertices, mesh.faces)[0] if vol6 is None else vol6
    return np.bincount(labels, weights=vol6 / 6.0, minlength=count)


def _manifold_check(mesh: Mesh) -> tuple[str, float, Any]:
    """(manifold3d status, volume, the Manifold when it is a valid solid with positive volume)."""
    if not backend.coordinates_in_range(mesh):
        return "coordinates out of range", 0.0, None
    man, status = mesh.to_manifold()
    volume = float(man.volume()) if man is not None else 0.0
    return status, volume, man if volume > 0 else None


def scan_check(fidelity: dict[str, Any], mm_per_unit: float = 1.0) -> Check:
    """The verdict's check that a mesh made from a scan is the scanned part (``MCAResult.stats["fidelity"]``):
    at most FIDELITY_MAX_SHARE of the points farther than the tolerance from the surface. A solid that
    bridges the part's concavities (a blob over an open scan) buries its points and fails it."""
    from printprep.mca.tuning import FIDELITY_MAX_SHARE

    off, n = fidelity["points_off"], max(fidelity["points"], 1)
    return Check(
        "scan_fidelity", off <= FIDELITY_MAX_SHARE * n, off,
        f"{off} of {n} scanned points ({off / n:.1%}) farther than {fidelity['tolerance'] * mm_per_unit:.3g} mm (0.5% of the diagonal) "
        f"from the surface, the worst {fidelity['worst'] * mm_per_unit:.3g} mm; {fidelity['unscanned_share']:.1%} of the surface "
        "spans what was not scanned",
        "the solid is not the scanned part: compare alphas with printprep alphas --preview, or scan the missing sides",
    )


def open_scan_check(stats: dict[str, Any], base: bool) -> Check | None:
    """A failed check for a cloud scanned from one side (``MCAResult.stats["one_view"]``) unless the user chose
    what it becomes: a relief with a flat back (``--base``) or a shell (``--shell``, ``stats["shell"]``); None
    for any other cloud."""
    if not stats.get("one_view"):
        return None
    share = stats["fidelity"]["unscanned_share"]
    shell = stats.get("shell")
    how = (" (made a shell behind the scanned surface, as asked with --shell)" if shell
           else " (made a relief with a flat back, as asked with --base)" if base else "")
    return Check(
        "one_view", bool(base or shell), 0 if base or shell else 1,
        f"scanned from one side: {share:.0%} of the closed surface spans what was not scanned" + how,
        "give --base for a relief with a flat back (as for a bust) or --shell T for a shell T mm thick behind "
        "the scanned surface, or scan the other sides",
    )


def cloud_verdict(
    part: Mesh, stats: dict[str, Any], mm_per_unit: float, *, base: bool = False, validation: Validation | None = None
) -> tuple[Validation, Check | None]:
    """The verdict on a mesh made from a cloud (``MCAResult.stats``), as ``printprep mesh`` gives it: every check
    (``validation``, if already made), the scan's fidelity when the solid rules measured it, and the one-view check
    apart (None for a cloud scanned from every side): when it fails, nothing is written for the cloud."""
    val = validate(part) if validation is None else validation
    if "fidelity" in stats:
        val.checks.append(scan_check(stats["fidelity"], mm_per_unit))
    one_view = open_scan_check(stats, base)
    if one_view is not None and one_view.passed:
        val.checks.append(one_view)
    return val, one_view


def validate(mesh: Mesh, *, self_intersections: bool = True) -> Validation:
    """Every printability check, with counts; see the module docstring."""
    return start_validation(mesh, self_intersections=self_intersections).result()


@dataclass
class PendingValidation:
    """A validation whose PyMeshLab checks are still running in their child."""

    solid: Any  # the mesh as a manifold3d.Manifold when it is a valid solid, else None
    _finish: Callable[[bool], Validation]
    _child: backend.Pending | None

    def result(self) -> Validation:
        """Wait for the child and give the ``Validation``."""
        return self._finish(True)

    def ready(self, timeout: float = 0.0) -> bool:
        """Whether ``result()`` would not wait (waiting up to ``timeout`` s for PyMeshLab's checks)."""
        return self._child is None or self._child.ready(timeout)

    def provisional(self) -> Validation:
        """The ``Validation`` now, without waiting: PyMeshLab's checks (pinched vertices, self-intersections), if
        still running, failed with "still being tested"."""
        return self._finish(False)

    def cancel(self) -> None:
        """Stop the child: no result will be asked for."""
        if self._child is not None:
            self._child.cancel()


def start_validation(mesh: Mesh, *, self_intersections: bool = True) -> PendingValidation:
    """Run the in-process checks now, with PyMeshLab's in its child on the other core; the
    caller may do other work before ``.result()``."""
    v, f = mesh.vertices, mesh.faces
    try:  # PyMeshLab works in a child on the other core while the checks below run here
        pending: backend.Pending | None = backend.start_checks(mesh, self_intersections=self_intersections)
    except InputError:  # coordinates PyMeshLab must not see: counted as unknown, a failed check
        pending = None
    try:
        diag = mesh.diagonal
        topo = edge_topology(f, len(v))
        counts = topo["counts"]
        boundary = int((counts == 1).sum())
        nm_edges = int((counts > 2).sum())
        inconsistent = int((topo["same_way"] & (counts == 2)).sum())
        repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
        with np.errstate(over="ignore", invalid="ignore"):
            areas = face_areas(v, f)
            degenerate = int((repeated | ~(areas > DEGENERATE_AREA * diag**2)).sum())
        duplicates = len(f) - _distinct_faces(f, len(v))
        n_shells, labels = shell_labels(mesh)
        with np.errstate(over="ignore", invalid="ignore"):
            moments = face_tetrahedra(v, f)
            shell_vol = shell_volumes(mesh, labels, n_shells, moments[0])
        # a shell is closed when none of its edges is a boundary or non-manifold edge
        edge_face = topo["face_of_halfedge_edge"].reshape(-1, 3)
        bad_edge = counts[edge_face] != 2
        open_shell = np.bincount(labels, weights=bad_edge.any(axis=1), minlength=n_shells) > 0
        inverted = int(((shell_vol < 0) & ~open_shell).sum())
        status, man_volume, solid = _manifold_check(mesh)
        used = np.zeros(len(v), bool)
        used[f.ravel()] = True
        euler = int(used.sum() - len(counts) + len(f))
        closed = boundary == 0 and nm_edges == 0
        holes = _boundary_loops(topo["edges"][counts == 1])
        genus = (2 * n_shells - euler) // 2 if closed else None
    except BaseException:  # no result will be asked for: stop the child
        if pending is not None:
            pending.cancel()
        raise

    answer: list[tuple[int, Any]] = []  # PyMeshLab's, once read

    def finish(wait: bool) -> Validation:
        nm_vertices = si = -1
        untested = "could not be counted (PyMeshLab failed)"
        if pending is not None and not answer and (wait or pending.ready()):
            answer.append(pending.result())
        if answer:
            nm_vertices, si_faces = answer[0]
            si = -1 if si_faces is None else int(si_faces.sum())
        elif pending is not None:
            untested = "still being tested"
        checks = [
            Check("manifold3d", status == "NoError" and man_volume > 0, 0 if status == "NoError" and man_volume > 0 else 1,
                  f"manifold3d status {status}, volume {man_volume:.6g} mm^3",
                  "repair the mesh: printprep repair" if status != "NoError" else ("the mesh is inside out: printprep repair re-orients it" if man_volume <= 0 else "")),
            Check("boundary_edges", boundary == 0, boundary, f"{boundary} edges with one face (holes)",
                  "close the holes: printprep repair (--max-hole-edges)"),
            Check("non_manifold_edges", nm_edges == 0, nm_edges, f"{nm_edges} edges shared by more than two faces",
                  "printprep repair splits or removes them"),
            Check("non_manifold_vertices", nm_vertices == 0, max(nm_vertices, 0),
                  f"{nm_vertices} pinched vertices" if nm_vertices >= 0 else untested,
                  "printprep repair splits them"),
            Check("winding", inconsistent == 0, inconsistent, f"{inconsistent} edges where two faces wind the same way",
                  "printprep repair re-orients the faces coherently"),
            Check("normals_outward", inverted == 0, inverted, f"{inverted} closed shells with negative volume (inside out)",
                  "printprep repair flips them"),
            Check("degenerate_faces", degenerate == 0, degenerate, f"{degenerate} faces with (near) zero area",
                  "printprep repair removes them"),
            Check("duplicate_faces", duplicates == 0, duplicates, f"{duplicates} faces repeated with the same vertices",
                  "printprep repair removes them"),
            Check("self_intersections", si == 0 or not self_intersections, max(si, 0),
                  f"{si} faces intersect other faces" if si >= 0 else
                  ("not tested" if not self_intersections else untested.replace("counted", "tested")),
                  "overlapping closed shells: printprep repair unions them; otherwise printprep repair --wrap"),
        ]
        metrics = _metrics(mesh, n_shells, euler, genus, man_volume, holes, float(areas.sum()), moments)
        shells = [
            {"index": int(i), "faces": int((labels == i).sum()), "volume_mm3": float(shell_vol[i]), "closed": bool(not open_shell[i])}
            for i in np.argsort(-np.abs(shell_vol))[:50]
        ]
        return Validation(checks, metrics, shells)

    return PendingValidation(solid, finish, pending)


def _boundary_loops(edges: np.ndarray) -> int:
    """Holes: connected sets of boundary edges (two loops through one pinched vertex count once)."""
    if len(edges) == 0:
        return 0
    used, local = np.unique(edges, return_inverse=True)
    local = local.reshape(-1, 2)
    graph = coo_matrix((np.ones(len(local)), (local[:, 0], local[:, 1])), shape=(len(used), len(used)))
    return int(connected_components(graph, directed=False)[0])


def _metrics(
    mesh: Mesh, n_shells: int, euler: int, genus: int | None, man_volume: float, holes: int, area: float,
    moments: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> dict[str, Any]:
    vol6, corner_sum, origin = moments  # see face_tetrahedra: the mesh's volume is vol6.sum() / 6
    with np.errstate(over="ignore", invalid="ignore"):
        b = mesh.bounds
        total = vol6.sum()
        volume = total / 6.0 if len(vol6) else 0.0
        centroid = (corner_sum / 4.0 * vol6[:, None]).sum(axis=0) / total + origin if total else origin
    return {
        "vertices": int(len(mesh.vertices)),
        "faces": int(len(mesh.faces)),
        "volume_mm3": float(volume),
        "manifold_volume_mm3": man_volume,
        "area_mm2": area,
        "bbox_min_mm": b[0].tolist(),
        "bbox_max_mm": b[1].tolist(),
        "size_mm": (b[1] - b[0]).tolist(),
        "center_of_mass_mm": np.asarray(centroid, dtype=float).tolist(),
        "shells": n_shells,
        "euler_characteristic": euler,
        "genus": genus,
        "holes": holes,
    }
