"""A cloud scanned from one side made into a shell of even thickness (``--shell T``) or a relief (``--base``).

A shell keeps only what was scanned: the part of a closed solid within T of its scanned sheet. Its outer
surface is the sheet itself (every scanned point stays where it was); its inner surface is the sheet's
offset at distance T (``offset.offset_band``: libigl's exact distance on a grid and marching cubes), and
manifold3d intersects the two, so the shell is a closed 2-manifold by construction and as thick as asked
wherever the sheet is; where the sheet ends, the solid's walls close it. The solid and its sheet: for a
cloud scanned from one side (``wants_relief``), the relief ``--base`` would make (its flat back SHELL_BACK x
T behind the deepest point) and its height field; for one scanned all round but for an opening (a base),
the MCA's solid, whose closure across the opening is the minimum cut's surface of least area, and its
surface less the largest patch of faces that span what was not scanned (``fidelity.wide_faces``; narrower
bridged gaps stay in the sheet). Cavities (a depth jump that left more than twice the thickness between two
parts of the sheet) are filled and crumbs under MIN_BODY of the part dropped, both counted. The shell is
checked as it will be written (mm, float32), and the few faces that cross there are resolved by the repair
ladder (``repair.repair``, its exact arrangement) when that makes the shell printable. The thickness is
measured on the result.

Under ``--base``, a cloud scanned from one side (``stats["one_view"]``, or one whose solid buries its
points: ``wants_relief``) is made a relief (``make_relief``): the minimum cut's closure of such a cloud is a
lid across its concavities that buries scanned points (the Stanford range scans, the milk carton), so the
relief is built from the points themselves, seen along the view: near the normal of the plane fitted to the
opening, the direction the scanned faces turn least away from (``view_direction``), or the one given. The points are triangulated in the plane
across the view (Delaunay, 2D), the footprint carved from outside through wide triangles, and each point
lifted back to its place: the sheet is a height field over the footprint, so it cannot cross itself, and
every scanned point in the footprint is a vertex of it. Walls go straight back from the footprint's rim to
a flat back behind the deepest point, triangulated as the footprint is.
"""

from __future__ import annotations

import dataclasses
import time
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import Delaunay, QhullError

from printprep.errors import BackendError, InputError
from printprep.mca.delaunay import _circumradii
from printprep.mca.fidelity import fidelity, wide_faces
from printprep.mca.offset import offset_band, surface_distance
from printprep.mca.tuning import (
    FIDELITY_MAX_SHARE,
    OPENING_SHARE,
    RELIEF_FACING,
    RELIEF_HOLE,
    RELIEF_JITTER,
    RELIEF_LEFT_OUT,
    RELIEF_OUTSIDE,
    RELIEF_THIN_SAMPLES,
    RELIEF_VIEW_CANDIDATES,
    RELIEF_VIEW_SPREAD,
    SHELL_BACK,
    SHELL_CELL,
    SHELL_MAX_CELLS,
)
from printprep.mesh import Mesh, face_areas
from printprep.validate import edge_topology

if TYPE_CHECKING:
    from printprep.mca.algorithm import MCAResult

__all__ = ["make_shell", "make_relief", "wants_relief", "relief", "check_shell", "scanned_sheet", "thicken", "has_opening", "MIN_BODY", "SLIVER"]

MIN_BODY = 0.01  # x the largest body's volume: smaller bodies of the shell are crumbs, dropped
SLIVER = 1e-5  # x the diagonal: a face of a boolean's output with no edge longer than this is collapsed
MEND_ROUNDS = 3  # repairs of the shell as written (rounded to float32) before it is left as it is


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


def make_shell(res: MCAResult, points: np.ndarray, thickness: float, mm_per_unit: float = 1.0) -> MCAResult:
    """``res`` with its solid made a shell ``thickness`` thick (cloud units) behind its scanned sheet;
    ``stats["shell"]`` says what was done and measured, ``stats["fidelity"]`` is measured on the shell.
    A cloud scanned from one side (``wants_relief``) is thickened behind the sheet of its relief (seen along
    the view ``make_relief`` would choose, its back SHELL_BACK x the thickness behind the deepest point), not
    behind the minimum cut's solid, whose closure is a lid across the scan's concavities that buries scanned
    points; ``stats["shell"]["relief"]`` then says how the relief was made. ``mm_per_unit``: the scale the
    part is written at (the relief's self-intersection test runs in mm)."""
    if res.planar or not res.solid_rule:
        raise InputError("--shell thickens a 3D solid (alpha auto or --solid), not "
                         + ("a planar cloud (use --thickness)" if res.planar else "the paper's surface"))
    if "fidelity" not in res.stats or res.stats["fidelity"]["unscanned_share"] < OPENING_SHARE:
        raise InputError("--shell: the cloud has no unscanned opening (it was scanned all round), so a shell would be a hollow "
                         "part with a sealed cavity; mesh it without --shell")
    t = time.perf_counter()
    made: dict[str, Any] | None = None
    if wants_relief(res.stats):
        solid, made = _thicker_view(points, view_directions(res.mesh, res.spacing), res.spacing, SHELL_BACK * thickness,
                                    mm_per_unit, res.mesh.name)
        sheet = Mesh(solid.vertices, solid.faces[:made["sheet_faces"]], solid.name)
        made.pop("vertices_of")
    else:
        solid, sheet = res.mesh, scanned_sheet(res.mesh, res.spacing)
    mesh, done = thicken(solid, sheet, thickness, mm_per_unit)
    if made is not None:
        done["relief"] = made
    stats = {**res.stats, "shell": done, "fidelity": fidelity(points, res.spacing, mesh, np.zeros(0, np.int64))}
    warnings = _unanswered(res.warnings)
    return dataclasses.replace(res, mesh=mesh, point_index=np.zeros(0, np.int64), stats=stats, warnings=warnings,
                               timings={**res.timings, "shell": time.perf_counter() - t})


def wants_relief(stats: dict[str, Any], direction: tuple[float, float, float] | None = None) -> bool:
    """Whether ``--base`` makes the solid of these ``MCAResult.stats`` a relief: a view given (``--base-normal``),
    a cloud scanned from one side, or one whose solid does not keep to its scan (no alpha sealed it: the milk
    carton's hull buries 10,587 of its 13,704 points). A cloud scanned all round but its base keeps the minimum
    cut's cap across the base."""
    if direction is not None:
        return True
    fid = stats.get("fidelity")
    return bool(stats.get("one_view")) or (fid is not None and fid["points_off"] > FIDELITY_MAX_SHARE * max(fid["points"], 1))


def make_relief(res: MCAResult, points: np.ndarray, back: float, mm_per_unit: float = 1.0, *,
                direction: tuple[float, float, float] | None = None) -> MCAResult:
    """``res`` with its solid, of a cloud scanned from one side, made a relief with a flat back ``back``
    behind the deepest scanned point (cloud units; ``mm_per_unit``: the scale it is written at);
    ``stats["relief"]`` says what was done, ``stats["fidelity"]`` is measured on the relief (what spans the
    unscanned: its walls and back). ``direction``: the unit direction the relief faces, when the user gave it
    (else ``view_direction``)."""
    if res.planar or not res.solid_rule:
        raise InputError("--base closes a 3D solid (alpha auto or --solid), not "
                         + ("a planar cloud (use --thickness)" if res.planar else "the paper's surface"))
    t = time.perf_counter()
    if direction is not None:
        mesh, made = relief(points, np.asarray(direction, dtype=np.float64), res.spacing, back, mm_per_unit=mm_per_unit, name=res.mesh.name)
    else:
        mesh, made = _thicker_view(points, view_directions(res.mesh, res.spacing), res.spacing, back, mm_per_unit, res.mesh.name)
    made["direction_given"] = direction is not None
    fid = fidelity(points, res.spacing, mesh, made.pop("vertices_of"))
    area = face_areas(mesh.vertices, mesh.faces)
    closed = float(area[made["sheet_faces"]:].sum())
    fid.update(unscanned_area=closed, unscanned_share=closed / float(area.sum()))
    stats = {**res.stats, "relief": made, "fidelity": fid}
    warnings = _unanswered(res.warnings)
    return dataclasses.replace(res, mesh=mesh, point_index=np.zeros(0, np.int64), stats=stats, warnings=warnings,
                               timings={**res.timings, "relief": time.perf_counter() - t})


def _unanswered(warnings: list[str]) -> list[str]:
    """The warnings less those a relief or a shell answers (a one-view scan; no alpha sealed it)."""
    answered = ("the cloud looks like a scan from one side", "no alpha sealed the cloud into a solid")
    return [w for w in warnings if not w.startswith(answered)]


def _thicker_view(points: np.ndarray, views: tuple[np.ndarray, np.ndarray], spacing: float, back: float, mm_per_unit: float,
                  name: str) -> tuple[Mesh, dict[str, Any]]:
    """The relief seen along the rim's normal or along the direction its faces turn least away from
    (``view_directions``), whichever has the less surface thinner than its back (RELIEF_THIN_SAMPLES
    samples): neither is the better on every scan (the least turned away is a camera's direction on samples
    of a model, but on noisy range scans its faces' normals mislead: CGAL's b9, 22% -> 33%; the milk carton,
    0.4% -> 6.7%). The rim's normal on a tie. ``made["thin_share"]``: the chosen view's share."""
    from printprep.analysis.thickness import thickness

    rim, seen = views
    tried: list[tuple[float, int, Mesh, dict[str, Any]]] = []
    for n in (rim, seen) if float(rim @ seen) < 1.0 - 1e-12 else (rim,):
        mesh, made = relief(points, n, spacing, back, mm_per_unit=mm_per_unit, name=name, unflag=False)
        share = thickness(Mesh(mesh.vertices * mm_per_unit, mesh.faces), min_wall_mm=back * mm_per_unit,
                          samples=RELIEF_THIN_SAMPLES)["share_thin"]
        tried.append((share, len(tried), mesh, made))
    share, _, mesh, made = min(tried, key=lambda x: (x[0], x[1]))
    mesh, made["jittered"] = _unflag(mesh, mm_per_unit)
    made["thin_share"] = share
    return mesh, made


def view_directions(solid: Mesh, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """(rim, seen): unit directions the relief of ``solid``'s scanned sheet may be seen along. ``rim``: the
    normal of the plane fitted to the opening (the sheet's vector area, the sum of its faces' area-weighted
    outward normals, which only its rim decides). ``seen``: of it and RELIEF_VIEW_CANDIDATES directions
    within RELIEF_VIEW_SPREAD of it, the one its scanned faces (not those bridging what was not scanned)
    turn least area away from (facing it by under RELIEF_FACING), the nearest the rim's normal on a tie: a
    camera's direction, from which faces seen at a grazing angle do not fold over in the height field into
    fins thinner than a printer's wall (Spot seen from above along the rim's normal: 7.4% of the area turned
    away, 12.4% of the relief's surface under 0.8 mm; along the direction found, 11.6 degrees off: 1.0% and
    0.6%)."""
    sheet = scanned_sheet(solid, spacing)
    v, f = sheet.vertices, sheet.faces
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    total = cross.sum(axis=0)
    norm = float(np.linalg.norm(total))
    if not norm > 0:
        raise InputError("--base: the scanned surface faces no direction (it is closed); mesh it without --base")
    rim = total / norm
    scanned = ~wide_faces(sheet, spacing)
    area = np.linalg.norm(cross[scanned], axis=1)
    if not area.sum() > 0:
        return rim, rim
    unit = cross[scanned] / np.maximum(area, 1e-300)[:, None]
    i = np.arange(RELIEF_VIEW_CANDIDATES) + 0.5  # a Fibonacci cap round the rim's normal
    z = 1.0 - (1.0 - np.cos(np.radians(RELIEF_VIEW_SPREAD))) * i / RELIEF_VIEW_CANDIDATES
    phi = np.pi * (1.0 + 5.0**0.5) * i
    a = np.cross(rim, [1.0, 0.0, 0.0] if abs(rim[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    r = np.sqrt(1.0 - z * z)
    candidates = np.vstack([rim, np.c_[r * np.cos(phi), r * np.sin(phi), z] @ np.vstack([a, np.cross(rim, a), rim])])
    away = np.zeros(len(candidates))
    for k in range(0, len(candidates), 64):  # (faces x 64) at a time
        away[k:k + 64] = area @ (unit @ candidates[k:k + 64].T < RELIEF_FACING)
    off_rim = np.arccos(np.clip(candidates @ rim, -1.0, 1.0))
    best = int(np.argmin(away / area.sum() + 1e-3 * off_rim))
    return rim, np.asarray(candidates[best] / np.linalg.norm(candidates[best]))


def relief(points: np.ndarray, direction: np.ndarray, spacing: float, back: float, *, mm_per_unit: float = 1.0,
           name: str = "", unflag: bool = True) -> tuple[Mesh, dict[str, Any]]:
    """The relief of ``points`` (n, 3) seen along ``direction``: the sheet through the points over their
    footprint, walls from its rim straight back, a flat back ``back`` behind the deepest point. The faces
    are the sheet's first (``["sheet_faces"]`` of them), then the walls and the back. Returns (closed mesh,
    {"direction", "back", "footprint_radius" (spacings), "points_left_out", "jittered": (vertices, the
    largest move), "sheet_faces", "vertices_of": the points that are vertices, for ``fidelity``}). ``unflag``:
    False leaves out ``_unflag`` (for comparing views; "jittered" is then (0, 0.0))."""
    n = np.asarray(direction, dtype=np.float64)
    a = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    uv = np.c_[points @ a, points @ np.cross(n, a)]
    try:
        tri = Delaunay(uv)
    except QhullError as exc:
        raise InputError("--base: the scanned points seen along the view lie on a line; no relief can be made of them") from exc
    radius, area, _, _ = _circumradii(uv, tri.simplices)  # (inf for a flat one)
    for multiple in RELIEF_OUTSIDE:  # the narrowest carving that keeps (nearly) every point in one piece
        sheet = _footprint(tri, radius > multiple * spacing, area, np.pi * (RELIEF_HOLE * spacing) ** 2, len(points))
        left_out = len(points) - len(np.unique(sheet))
        if left_out <= RELIEF_LEFT_OUT * len(points):
            break
    if len(sheet) == 0:
        raise InputError("--base: the scanned points are too sparse across the view to cover any of it; no relief can be made of them")
    d1, d2 = uv[sheet[:, 1]] - uv[sheet[:, 0]], uv[sheet[:, 2]] - uv[sheet[:, 0]]
    sheet = np.where((d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0] > 0)[:, None], sheet, sheet[:, ::-1])  # facing the view
    used = np.unique(sheet)
    copy = np.full(len(points), -1, dtype=np.int64)
    copy[used] = len(points) + np.arange(len(used))
    height = points @ n
    floor = float(height.min()) - back
    vertices = np.vstack([points, points[used] + (floor - height[used])[:, None] * n])
    rim = _border(sheet)
    walls = np.vstack([np.c_[rim[:, 1], rim[:, 0], copy[rim[:, 0]]], np.c_[rim[:, 1], copy[rim[:, 0]], copy[rim[:, 1]]]])
    faces = np.vstack([sheet, walls, copy[sheet][:, ::-1]])
    keep, faces = np.unique(faces, return_inverse=True)
    mesh = Mesh(vertices[keep], faces.reshape(-1, 3).astype(np.int64), name)
    mesh, jittered = _unflag(mesh, mm_per_unit) if unflag else (mesh, (0, 0.0))
    return mesh, {"direction": n.tolist(), "back": back, "footprint_radius": multiple, "points_left_out": left_out,
                  "jittered": jittered, "sheet_faces": len(sheet), "vertices_of": used}


def _footprint(tri: Any, wide: np.ndarray, area: np.ndarray, hole_area: float, n_points: int) -> np.ndarray:
    """(k, 3) the Delaunay triangles of the footprint: all but the ``wide`` ones connected to the hull or
    to more than ``hole_area`` of wide ones (a hole the view sees through; smaller ones, a scan's dropouts,
    are spanned), with a carved triangle given back where it joins a point to the rim and round a vertex where the
    footprint would meet itself in a point (so its rim is simple closed curves), its largest edge-connected
    piece."""
    s, near = tri.simplices, tri.neighbors
    m = len(s)
    pairs = np.c_[np.repeat(np.arange(m), 3), near.ravel()]
    pairs = pairs[(pairs[:, 1] >= 0) & wide[pairs[:, 0]] & wide[pairs[:, 1]]]
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(m, m))
    label = np.asarray(connected_components(graph, directed=False)[1])
    held = np.bincount(label, weights=np.where(wide, area, 0.0), minlength=m)  # the area of each wide patch
    outer = np.zeros(m, bool)
    outer[label[wide & (near == -1).any(axis=1)]] = True  # reached from the hull
    out = wide & (outer[label] | (held[label] > hole_area))
    for _ in range(2):  # a point the carving left beside the rim joins it through the carved triangle between them
        orphan = np.ones(n_points, bool)
        orphan[s[~out]] = False
        beside = out & orphan[s].any(axis=1) & (~out[near] & (near >= 0)).any(axis=1)
        if not beside.any():
            break
        out[beside] = False
    while True:
        rim = _border(s[~out])
        pinched = np.flatnonzero(np.bincount(rim[:, 0], minlength=n_points) > 1)
        if len(pinched) == 0:
            break
        out[out & np.isin(s, pinched).any(axis=1)] = False
    kept = s[~out]
    if len(kept) == 0:
        return kept
    label = _components(kept, np.ones(len(kept), bool))
    return kept[label == np.argmax(np.bincount(label))]


def _border(faces: np.ndarray) -> np.ndarray:
    """(k, 2) the edges used by one face only, as that face runs them."""
    topo = edge_topology(faces, int(faces.max(initial=0)) + 1)
    once = topo["counts"][topo["face_of_halfedge_edge"]] == 1
    return np.c_[faces.ravel(), np.roll(faces, -1, axis=1).ravel()][once]


def _unflag(mesh: Mesh, mm_per_unit: float) -> tuple[Mesh, tuple[int, float]]:
    """``mesh`` with its vertices moved by a random amount up to RELIEF_JITTER[0] x the diagonal, then those
    of the faces PyMeshLab's self-intersection test still flags by up to each further multiple in turn,
    until it flags none: its float test, whose tolerances are absolute (so it runs on the mesh in mm, as it
    will be checked and written), misreads exactly coplanar facets (a faceted model's samples, a range scan's
    flat sides, the flat back, walls along a straight rim), where no faces cross. (mesh, (vertices moved
    beyond the first amount, the largest move))."""
    from printprep import backend

    rng = np.random.default_rng(0)
    at = np.arange(len(mesh.vertices))
    v = mesh.vertices.copy()
    moved = np.zeros(len(v), bool)
    largest = 0.0
    for share in RELIEF_JITTER:
        largest = share * mesh.diagonal
        v[at] += rng.uniform(-largest, largest, (len(at), 3))
        if share != RELIEF_JITTER[0]:
            moved[at] = True
        flagged = backend.checks(Mesh(v * mm_per_unit, mesh.faces))[1]
        if flagged is None or not flagged.any():
            break
        at = np.unique(mesh.faces[flagged])
    return Mesh(v, mesh.faces, mesh.name), (int(moved.sum()), largest)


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


def thicken(solid: Mesh, sheet: Mesh, thickness: float, mm_per_unit: float = 1.0) -> tuple[Mesh, dict[str, Any]]:
    """The part of the closed ``solid`` within ``thickness`` of ``sheet``, its scanned surface: (shell,
    {"thickness", "cell", "cavities_filled", "bodies_dropped", "repaired", "measured": {median, p1, p5, p95,
    p99}}); ``mm_per_unit``: the scale it will be written at."""
    if len(sheet.faces) == 0 or not has_opening(sheet.faces):
        raise InputError("--shell: the scan has no opening (its surface is closed), so a shell would be a hollow part "
                         "with a sealed cavity; mesh it without --shell")
    volume = 2 * thickness * float(face_areas(sheet.vertices, sheet.faces).sum())  # about the band's
    cell = max(SHELL_CELL * thickness, (volume / SHELL_MAX_CELLS) ** (1 / 3))
    band = offset_band(sheet, distance=thickness, cell=cell)
    (inside, status), (ring, status_band) = solid.to_manifold(), band.to_manifold()
    if inside is None or ring is None:
        raise BackendError(f"--shell: the solid or the offset band is not a closed 2-manifold ({status}; {status_band})")
    shell, counts = _bodies(inside ^ ring, solid.name)
    shell, repaired = _mend(shell, mm_per_unit)
    return shell, {"thickness": thickness, "cell": cell, **counts, "repaired": repaired,
                   "measured": _thickness(shell, solid, sheet, thickness)}


def _mend(shell: Mesh, mm_per_unit: float = 1.0) -> tuple[Mesh, list[str]]:
    """The shell as it will be written (in mm, ``mm_per_unit``, rounded to float32 as STL and 3MF store it),
    with the few faces that cross there resolved by the repair ladder (its exact arrangement), when that makes
    it printable: the boolean's result rounded to floats crosses itself in 2-8 faces on real range scans, and
    rounding a repaired shell to float32 may again (8 faces of the milk carton's 339k); PyMeshLab's
    self-intersection test has absolute tolerances, so it runs in mm. (shell, the ladder's steps: empty when
    nothing was needed or it did not help, and the shell is then returned as it came)."""
    from printprep.repair import repair
    from printprep.validate import validate

    written = Mesh(shell.vertices * mm_per_unit, shell.faces, shell.name)
    steps: list[str] = []
    for _ in range(MEND_ROUNDS):
        written = Mesh(written.vertices.astype(np.float32).astype(np.float64), written.faces, shell.name)
        if validate(written).printable:
            return Mesh(written.vertices / mm_per_unit, written.faces, shell.name), steps
        mended, report = repair(written)
        if not report.after.printable:
            break
        steps += [step.name for step in report.steps]
        written = mended
    return shell, []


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
    rng = np.random.default_rng(0)
    area = face_areas(shell.vertices, shell.faces)
    pick = rng.choice(len(area), size=samples, p=area / area.sum())
    r = np.sqrt(rng.random((samples, 1)))
    s = rng.random((samples, 1))
    tri = shell.vertices[shell.faces[pick]]
    pts = (1 - r) * tri[:, 0] + r * (1 - s) * tri[:, 1] + r * s * tri[:, 2]
    inner = pts[surface_distance(solid, pts) > 0.02 * thickness]
    if len(inner) == 0:
        return {}
    d = surface_distance(sheet, inner)
    p1, p5, p50, p95, p99 = np.percentile(d, [1, 5, 50, 95, 99])
    return {"median": float(p50), "p1": float(p1), "p5": float(p5), "p95": float(p95), "p99": float(p99), "samples": len(inner)}
