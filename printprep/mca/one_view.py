"""A cloud scanned from one side made into a shell of even thickness (``--shell T``).

The MCA's solid of a one-view cloud is the scanned sheet closed across the opening by the minimum cut's
back, a surface of least area that was never scanned (``--base`` accepts that solid: a relief, a bust). A
shell keeps only what was scanned: the part of the solid within T of the sheet. Its outer surface is the
sheet itself (every scanned point stays where it was); its inner surface is the sheet's offset at distance
T, from PyMeshLab's volumetric resampling of the sheet (the unsigned distance to it on a grid, then
marching cubes: ``backend.offset_band``), and manifold3d intersects the two, so the shell is a closed
2-manifold by construction and as thick as asked wherever the sheet is; where the sheet ends, the solid's
back closes it. Cavities (a depth jump that left more than twice the thickness between two parts of the
sheet) are filled and crumbs under MIN_BODY of the part dropped, both counted. A few faces that cross
where the boolean's result is rounded to floats are resolved by the repair ladder (``repair.repair``, its
exact arrangement) when that makes the shell printable. The thickness is measured on the result.

The sheet is the solid's surface less the largest patch of faces that span what was not scanned
(``fidelity.wide_faces``): the closure across the opening. Narrower bridged gaps inside the sheet stay in
it, so they are thickened too.
"""

from __future__ import annotations

import dataclasses
import time
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from printprep.errors import BackendError, InputError
from printprep.mca.fidelity import fidelity, wide_faces
from printprep.mca.tuning import OPENING_SHARE, SHELL_CELL, SHELL_MAX_CELLS
from printprep.mesh import Mesh, face_areas

if TYPE_CHECKING:
    from printprep.mca.algorithm import MCAResult

__all__ = ["make_shell", "check_shell", "scanned_sheet", "thicken", "has_opening", "MIN_BODY", "SLIVER"]

MIN_BODY = 0.01  # x the largest body's volume: smaller bodies of the shell are crumbs, dropped
SLIVER = 1e-5  # x the diagonal: a face of a boolean's output with no edge longer than this is collapsed


def check_shell(shell_mm: float | None, *, base: bool = False, min_wall_mm: float | None = None) -> None:
    """Refuse, before any work, a ``--shell`` that cannot be made: with ``--base``, not positive, or thinner
    than the printer profile's minimum wall (``min_wall_mm``)."""
    if shell_mm is None:
        return
    if base:
        raise InputError("--base and --shell are two ways to close a scan from one side: give one of them")
    if not shell_mm > 0 or not np.isfinite(shell_mm):
        raise InputError(f"--shell {shell_mm:g}: the thickness must be a positive number of mm")
    if min_wall_mm is not None and shell_mm < min_wall_mm:
        raise InputError(f"--shell {shell_mm:g} mm is thinner than the profile's minimum wall, {min_wall_mm:g} mm: "
                         f"give at least --shell {min_wall_mm:g}")


def make_shell(res: MCAResult, points: np.ndarray, thickness: float) -> MCAResult:
    """``res`` with its solid made a shell ``thickness`` thick (cloud units) behind its scanned sheet;
    ``stats["shell"]`` says what was done and measured, ``stats["fidelity"]`` is measured on the shell."""
    if res.planar or not res.solid_rule:
        raise InputError("--shell thickens a 3D solid (alpha auto or --solid), not "
                         + ("a planar cloud (use --thickness)" if res.planar else "the paper's surface"))
    if "fidelity" not in res.stats or res.stats["fidelity"]["unscanned_share"] < OPENING_SHARE:
        raise InputError("--shell: the cloud has no unscanned opening (it was scanned all round), so a shell would be a hollow "
                         "part with a sealed cavity; mesh it without --shell")
    t = time.perf_counter()
    sheet = scanned_sheet(res.mesh, res.spacing)
    mesh, done = thicken(res.mesh, sheet, thickness)
    stats = {**res.stats, "shell": done, "fidelity": fidelity(points, res.spacing, mesh, np.zeros(0, np.int64))}
    warnings = [w for w in res.warnings if not w.startswith("the cloud looks like a scan from one side")]  # answered
    return dataclasses.replace(res, mesh=mesh, point_index=np.zeros(0, np.int64), stats=stats, warnings=warnings,
                               timings={**res.timings, "shell": time.perf_counter() - t})


def scanned_sheet(mesh: Mesh, spacing: float) -> Mesh:
    """The solid's surface less its closure across the opening: the largest edge-connected patch of faces
    that span what was not scanned (``wide_faces``); narrower unscanned gaps inside the sheet stay in it."""
    wide = wide_faces(mesh, spacing)
    cap = np.zeros(len(mesh.faces), bool)
    if wide.any():
        label = _components(mesh.faces, wide)
        area = np.bincount(label[wide], weights=face_areas(mesh.vertices, mesh.faces)[wide])
        cap = wide & (label == np.argmax(area))
    return Mesh(mesh.vertices, mesh.faces[~cap], mesh.name)


def _components(faces: np.ndarray, member: np.ndarray) -> np.ndarray:
    """(m,) the edge-connected component of each face among those with ``member`` (others: their own)."""
    m = len(faces)
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    owner = np.tile(np.arange(m), 3)
    order = np.lexsort((edges[:, 1], edges[:, 0]))
    e, o = edges[order], owner[order]
    same = (e[1:] == e[:-1]).all(axis=1) & member[o[1:]] & member[o[:-1]]
    graph = coo_matrix((np.ones(int(same.sum())), (o[:-1][same], o[1:][same])), shape=(m, m))
    return np.asarray(connected_components(graph, directed=False)[1])


def has_opening(faces: np.ndarray) -> bool:
    """Whether the faces have a border (an edge used by one face only)."""
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, count = np.unique(edges, axis=0, return_counts=True)
    return bool((count == 1).any())


def thicken(solid: Mesh, sheet: Mesh, thickness: float) -> tuple[Mesh, dict[str, Any]]:
    """The part of the closed ``solid`` within ``thickness`` of ``sheet``, its scanned surface: (shell,
    {"thickness", "cell", "cavities_filled", "bodies_dropped", "measured": {median, p1, p5, p95, p99}})."""
    from printprep.backend import offset_band

    if len(sheet.faces) == 0 or not has_opening(sheet.faces):
        raise InputError("--shell: the scan has no opening (its surface is closed), so a shell would be a hollow part "
                         "with a sealed cavity; mesh it without --shell")
    lo, hi = sheet.bounds
    extent = (hi - lo) + 2.5 * thickness
    cell = max(SHELL_CELL * thickness, float(np.prod(extent) / SHELL_MAX_CELLS) ** (1 / 3))
    band = offset_band(sheet, distance=thickness, cell=cell)
    (inside, status), (ring, status_band) = solid.to_manifold(), band.to_manifold()
    if inside is None or ring is None:
        raise BackendError(f"--shell: the solid or the offset band is not a closed 2-manifold ({status}; {status_band})")
    shell, counts = _bodies(inside ^ ring, solid.name)
    shell, repaired = _mend(shell)
    return shell, {"thickness": thickness, "cell": cell, **counts, "repaired": repaired,
                   "measured": _thickness(shell, solid, sheet, thickness)}


def _mend(shell: Mesh) -> tuple[Mesh, list[str]]:
    """The shell with the few faces that cross, where the boolean's result was rounded to floats (2-8 on real
    range scans, none on the synthetic ones), resolved by the repair ladder (its exact arrangement), when that
    makes it printable; (shell, the ladder's steps, empty when nothing was needed or it did not help)."""
    from printprep.repair import repair
    from printprep.validate import validate

    if validate(shell).printable:
        return shell, []
    mended, report = repair(shell)
    return (mended, [step.name for step in report.steps]) if report.after.printable else (shell, [])


def _collapse_tiny(mesh: Mesh) -> Mesh:
    """``mesh`` with the tiny faces a boolean leaves where two surfaces meet at a grazing angle (edges of a
    micrometre on a 100 mm part, under validation's degenerate area) each collapsed to its centroid; the
    faces around it that this leaves degenerate are removed. ``mesh`` itself when that would not stay a
    closed 2-manifold."""
    from printprep.validate import DEGENERATE_AREA

    v, f = mesh.vertices, mesh.faces
    tiny = np.flatnonzero(~(face_areas(v, f) > DEGENERATE_AREA * mesh.diagonal**2))
    edges = np.linalg.norm(v[f[tiny]] - v[np.roll(f[tiny], 1, axis=1)], axis=2).max(axis=1)
    tiny = tiny[edges < SLIVER * mesh.diagonal]
    if len(tiny) == 0:
        return mesh
    target = np.arange(len(v))
    v = v.copy()
    for face in f[tiny]:
        root = target[face]
        v[root[0]] = v[root].mean(axis=0)
        target[np.isin(target, root)] = root[0]
    g = target[f]
    g = g[(g[:, 0] != g[:, 1]) & (g[:, 1] != g[:, 2]) & (g[:, 0] != g[:, 2])]
    used, g = np.unique(g, return_inverse=True)
    out = Mesh(v[used], g.reshape(-1, 3), mesh.name)
    return out if out.to_manifold()[0] is not None else mesh


def _bodies(m: Any, name: str) -> tuple[Mesh, dict[str, int]]:
    """The shell from a manifold3d result: its bodies of at least MIN_BODY of the largest's volume; the
    cavities it encloses (negative volume: where a depth jump left more than twice the thickness between
    two parts of the sheet) filled, the smaller bodies (slivers, crumbs of the scan) dropped; counted."""
    from printprep.validate import shell_labels, shell_volumes

    mesh = _collapse_tiny(Mesh.from_manifold(m, name))
    count, labels = shell_labels(mesh)
    volumes = shell_volumes(mesh, labels, count)
    keep = volumes >= MIN_BODY * max(float(volumes.max(initial=0.0)), 1e-300)
    if not keep.any():
        raise BackendError("the shell came out empty")
    return Mesh(mesh.vertices, mesh.faces[keep[labels]], name), {
        "cavities_filled": int((volumes < 0).sum()), "bodies_dropped": int(((volumes > 0) & ~keep).sum()),
    }


def _thickness(shell: Mesh, solid: Mesh, sheet: Mesh, thickness: float, samples: int = 20_000) -> dict[str, float]:
    """The shell's thickness measured: the distance from points on its inner surface (the faces not on the
    solid's surface) to the sheet; median and 1st, 5th, 95th, 99th percentiles."""
    from printprep.analysis.deviation import point_mesh_distance

    rng = np.random.default_rng(0)
    area = face_areas(shell.vertices, shell.faces)
    pick = rng.choice(len(area), size=samples, p=area / area.sum())
    r = np.sqrt(rng.random((samples, 1)))
    s = rng.random((samples, 1))
    tri = shell.vertices[shell.faces[pick]]
    pts = (1 - r) * tri[:, 0] + r * (1 - s) * tri[:, 1] + r * s * tri[:, 2]
    inner = pts[point_mesh_distance(solid, pts) > 0.02 * thickness]
    if len(inner) == 0:
        return {}
    d = point_mesh_distance(sheet, inner)
    p1, p5, p50, p95, p99 = np.percentile(d, [1, 5, 50, 95, 99])
    return {"median": float(p50), "p1": float(p1), "p5": float(p5), "p95": float(p95), "p99": float(p99), "samples": len(inner)}
