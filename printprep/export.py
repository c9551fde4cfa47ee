"""Print-ready export: millimetres, orientation, placement on the bed, fit, the profile's formats.

``prepare(mesh, profile)`` returns the placed mesh and a ``Placement`` (transform,
fit verdict per axis, margins, suggestions when it does not fit). ``write_outputs``
writes the profile's preferred formats and a JSON sidecar, atomically.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from printprep.errors import InputError
from printprep.io.atomic import atomic_output, output_folder
from printprep.io.meshes import write_mesh
from printprep.jsonio import dumps
from printprep.mesh import Mesh
from printprep.profiles import PrinterProfile

if TYPE_CHECKING:
    from matplotlib.path import Path as PolyPath

__all__ = ["Placement", "orient", "prepare", "write_outputs", "ORIENTATIONS", "SIDECAR_SCHEMA", "FORMAT_EXTENSIONS"]

ORIENTATIONS = ("as-is", "flat", "min-height")
SIDECAR_SCHEMA = "printprep.export/1"
FORMAT_EXTENSIONS = {"3mf": ".3mf", "stl-binary": ".stl", "stl-ascii": ".stl"}


@dataclass
class Placement:
    fits: bool
    transform: list[list[float]]
    size_mm: list[float]
    available_mm: list[float]
    overshoot_mm: list[float]
    margins_mm: dict[str, float]
    bounds_mm: list[list[float]]
    origin: str
    suggestions: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _rotation_to(normal: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) turning unit ``normal`` onto unit ``target``."""
    n, t = normal / np.linalg.norm(normal), target / np.linalg.norm(target)
    v, c = np.cross(n, t), float(np.dot(n, t))
    if np.linalg.norm(v) < 1e-12:
        if c > 0:
            return np.eye(3)
        axis = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
        axis = np.cross(n, axis)
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k * (1.0 / (1.0 + c))


def _hull_facets(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals of the convex hull's flat facets (coplanar triangles merged) and their areas."""
    from scipy.spatial import ConvexHull, QhullError  # imported here: every command's start-up paid for it

    pts = mesh.vertices[np.unique(mesh.faces)]
    try:
        hull = ConvexHull(pts)
    except QhullError:
        return np.array([[0, 0, -1.0]]), np.array([1.0])
    normals = hull.equations[:, :3]
    tri = pts[hull.simplices]
    areas = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    keys = np.round(np.column_stack([normals, hull.equations[:, 3] / max(mesh.diagonal, 1e-300)]), 4)
    uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
    area = np.bincount(inverse.ravel(), weights=areas)
    normal = np.zeros((len(uniq), 3))
    np.add.at(normal, inverse.ravel(), normals * areas[:, None])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    return normal, area


def orient(mesh: Mesh, how: str, *, down: np.ndarray | None = None) -> np.ndarray:
    """(4, 4) rotation for an orientation rule: as-is, flat (largest hull facet down), min-height.
    ``down``: with as-is, the direction of the part to stand on (a relief's flat back) turned down."""
    if how not in ORIENTATIONS:
        raise InputError(f"orientation {how!r} is not one of {', '.join(ORIENTATIONS)}")
    m = np.eye(4)
    if how == "as-is":
        if down is not None:
            m[:3, :3] = _rotation_to(np.asarray(down, dtype=np.float64), np.array([0, 0, -1.0]))
        return m
    normals, areas = _hull_facets(mesh)
    down = np.array([0, 0, -1.0])
    if how == "flat":
        m[:3, :3] = _rotation_to(normals[int(np.argmax(areas))], down)
        return m
    order = np.argsort(-areas)[:64]
    best, best_h = np.eye(3), np.inf
    pts = mesh.vertices[np.unique(mesh.faces)]
    for i in order:  # min-height: the hull facet that gives the lowest part, large facets first
        r = _rotation_to(normals[i], down)
        h = float(np.ptp(pts @ r[2]))
        if h < best_h - 1e-9:
            best, best_h = r, h
    m[:3, :3] = best
    return m


def _rotz(angle_deg: float) -> np.ndarray:
    a = np.radians(angle_deg)
    m = np.eye(4)
    m[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    return m


def _rect_fits(lo: np.ndarray, hi: np.ndarray, area: PolyPath, exclusions: list[np.ndarray]) -> bool:
    corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    if not area.contains_points(corners, radius=1e-9).all() and not area.contains_points(corners, radius=-1e-9).all():
        return False
    for ex in exclusions:
        e_lo, e_hi = ex.min(axis=0), ex.max(axis=0)
        if (lo[0] < e_hi[0]) and (hi[0] > e_lo[0]) and (lo[1] < e_hi[1]) and (hi[1] > e_lo[1]):
            return False
    return True


def _place_xy(size: np.ndarray, profile: PrinterProfile) -> np.ndarray | None:
    """Lower-left corner (bed coordinates) of the footprint plus clearance, nearest the bed centre, or None."""
    from matplotlib.path import Path as PolyPath

    area = PolyPath(profile.area)
    exclusions = [np.asarray(e) for e in profile.excluded_areas_mm]
    c = profile.clearance_mm
    full = size[:2] + 2 * c
    centre = profile.bed_centre
    start = centre - full / 2
    if _rect_fits(start, start + full, area, exclusions):
        return start + c
    lo, hi = profile.area.min(axis=0), profile.area.max(axis=0) - full
    if (hi < lo).any():
        return None
    xs = np.linspace(lo[0], hi[0], 41)
    ys = np.linspace(lo[1], hi[1], 41)
    grid = np.array(np.meshgrid(xs, ys)).reshape(2, -1).T
    grid = grid[np.argsort(np.linalg.norm(grid + full / 2 - centre, axis=1))]
    for corner in grid:
        if _rect_fits(corner, corner + full, area, exclusions):
            return corner + c
    return None


def prepare(mesh: Mesh, profile: PrinterProfile, *, orientation: str = "as-is", scale_to_fit: bool = False,
            down: np.ndarray | None = None) -> tuple[Mesh, Placement]:
    """Orient, place on the bed (z-min = 0, centred away from exclusions) and check the fit; ``down``: see
    ``orient``."""
    rot = orient(mesh, orientation, down=down)
    work = mesh.transformed(rot)
    size = work.extents
    c = profile.clearance_mm
    area = profile.area
    avail = np.array([*(area.max(axis=0) - area.min(axis=0) - 2 * c), profile.max_height_mm])
    if scale_to_fit:
        factor = float(np.min(avail / np.maximum(size, 1e-300)))
        if factor < 1:
            s = np.eye(4)
            s[:3, :3] *= factor * (1 - 1e-6)
            rot = s @ rot
            work = mesh.transformed(rot)
            size = work.extents
    corner = _place_xy(size, profile) if size[2] <= profile.max_height_mm else None
    overshoot = np.maximum(size - avail, 0.0)
    placement_fits = corner is not None
    if corner is None:
        corner = profile.bed_centre - size[:2] / 2
    lo = work.bounds[0]
    move = np.eye(4)
    move[:3, 3] = [corner[0] - lo[0], corner[1] - lo[1], -lo[2]]
    if profile.origin == "center":
        move[:2, 3] -= profile.bed_centre
    total = move @ rot
    placed = mesh.transformed(total)
    b = placed.bounds
    bed_b = b.copy()
    if profile.origin == "center":
        bed_b[:, :2] += profile.bed_centre
    a_lo, a_hi = area.min(axis=0), area.max(axis=0)
    margins = {
        "left": float(bed_b[0, 0] - a_lo[0]), "right": float(a_hi[0] - bed_b[1, 0]),
        "front": float(bed_b[0, 1] - a_lo[1]), "back": float(a_hi[1] - bed_b[1, 1]),
        "top": float(profile.max_height_mm - bed_b[1, 2]),
    }
    pl = Placement(
        fits=bool(placement_fits and not overshoot.any()),
        transform=total.tolist(),
        size_mm=size.tolist(),
        available_mm=avail.tolist(),
        overshoot_mm=overshoot.tolist(),
        margins_mm=margins,
        bounds_mm=b.tolist(),
        origin=profile.origin,
    )
    if not pl.fits:
        pl.suggestions = _suggestions(work, profile, avail)
    return placed, pl


def _suggestions(work: Mesh, profile: PrinterProfile, avail: np.ndarray) -> list[str]:
    out = []
    size = work.extents
    if size[2] <= profile.max_height_mm:
        for angle in range(5, 180, 5):
            s = work.transformed(_rotz(angle)).extents
            if _place_xy(s, profile) is not None:
                out.append(f"rotated {angle} degrees about Z it fits")
                break
    factor = float(np.min(avail / np.maximum(size, 1e-300)))
    if factor < 1:
        out.append(f"scaled by {factor:.3f} ({factor:.1%}) it fits (--scale-to-fit)")
    if size[2] > profile.max_height_mm:
        out.append("laid on another side it may fit (--orient flat or --orient min-height)")
    return out


def not_fitting_message(pl: Placement, profile: PrinterProfile) -> str:
    axes = "xyz"
    over = ", ".join(f"{axes[i]} by {o:.1f} mm" for i, o in enumerate(pl.overshoot_mm) if o > 0)
    size = " x ".join(f"{s:.1f}" for s in pl.size_mm)
    avail = " x ".join(f"{s:.1f}" for s in pl.available_mm)
    why = f"too large: {over}" if over else "no place on the bed clear of the excluded areas"
    hint = ("; " + "; ".join(pl.suggestions)) if pl.suggestions else ""
    return f"the part ({size} mm) does not fit {profile.name} ({avail} mm with {profile.clearance_mm:g} mm clearance): {why}{hint}"


def write_outputs(
    mesh: Mesh, profile: PrinterProfile, folder: Path, *, stem: str, sidecar: dict[str, Any], formats: tuple[str, ...] | None = None
) -> list[Path]:
    """Write the preferred formats and ``<stem>.json``; returns the paths written."""
    folder = output_folder(Path(folder))
    written: list[Path] = []
    used_ext: set[str] = set()
    for fmt in formats or profile.preferred_formats:
        ext = FORMAT_EXTENSIONS[fmt]
        name = f"{stem}{ext}" if ext not in used_ext else f"{stem}.{fmt}{ext}"
        used_ext.add(ext)
        written.append(write_mesh(mesh, folder / name, fmt))
    side = folder / f"{stem}.json"
    payload = {"schema": SIDECAR_SCHEMA, **sidecar, "files": [p.name for p in written]}
    with atomic_output(side) as tmp:
        tmp.write_text(dumps(payload))
    written.append(side)
    return written
