"""How well a solid keeps to its scan, and what to tell the user about a scan that is open.

``fidelity`` measures the scanned points' distances to the surface and the surface that spans what was not
scanned; the verdict's ``scan_fidelity`` and ``one_view`` checks (validate.py) read it, and ``algorithm``
compares the carved and the sealed solid by it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from printprep.mca.tuning import BRIDGING_MULTIPLE, FIDELITY_TOLERANCE, UNSCANNED_RADIUS
from printprep.mesh import Mesh, face_areas

__all__ = ["fidelity", "wide_faces", "explain_open_scan"]


def fidelity(points: np.ndarray, spacing: float, mesh: Mesh, index: np.ndarray) -> dict[str, Any]:
    """How well the surface keeps to the scan: the points farther than FIDELITY_TOLERANCE x the diagonal
    from it (only points that are not its vertices are measured; ``worst`` is exact for those farther than
    the tolerance, an upper bound for the others), and the share of its area in faces
    wider than the sampling (UNSCANNED_RADIUS), where it spans what was not scanned: a sealed opening,
    or a concavity bridged."""
    from printprep.analysis.deviation import point_mesh_distance

    diag = float(np.linalg.norm(np.ptp(points, axis=0)))
    on = np.zeros(len(points), bool)
    on[index] = True
    off = np.flatnonzero(~on)
    tolerance = FIDELITY_TOLERANCE * diag
    dist = np.zeros(0)
    if len(off):  # a point whose nearest vertex is within the tolerance is within it; only the others are measured
        dist, _ = cKDTree(mesh.vertices, balanced_tree=False, compact_nodes=False).query(points[off])
        far = dist > tolerance
        if far.any():
            dist[far] = point_mesh_distance(mesh, points[off[far]])  # (270k points: 0.93 -> 0.3 s)
    area = face_areas(mesh.vertices, mesh.faces)
    wide = wide_faces(mesh, spacing)
    total = float(area.sum())
    return {
        "tolerance": tolerance,
        "points_off": int((dist > tolerance).sum()),
        "points": len(points),
        "worst": float(dist.max()) if len(dist) else 0.0,
        "unscanned_area": float(area[wide].sum()),
        "unscanned_share": float(area[wide].sum() / total) if total > 0 else 0.0,
    }


def wide_faces(mesh: Mesh, spacing: float) -> np.ndarray:
    """(m,) bool: the faces wider than the sampling (circumradius over UNSCANNED_RADIUS spacings), which span
    what was not scanned."""
    tri = mesh.vertices[mesh.faces]
    a, b, c = (np.linalg.norm(tri[:, i] - tri[:, j], axis=1) for i, j in ((1, 2), (2, 0), (0, 1)))
    area = face_areas(mesh.vertices, mesh.faces)
    with np.errstate(divide="ignore", invalid="ignore"):
        radius = a * b * c / np.maximum(4.0 * area, 1e-300)
    return np.asarray(radius > UNSCANNED_RADIUS * spacing)


def explain_open_scan(stats: dict[str, Any], warnings: list[str], extra: dict[str, Any], n: int) -> None:
    missed = stats["points_missed"]
    if stats.get("one_view"):
        warnings.append(
            f"the cloud looks like a scan from one side: {stats['fidelity']['unscanned_share']:.0%} of the closed surface spans "
            "what was not scanned. Give --base for a relief with a flat back (as for a bust), or --shell T "
            "for a shell T mm thick behind the scanned surface"
        )
    elif stats.get("sealed_by_cut"):
        fid = stats["fidelity"]
        warnings.append(
            f"the cloud has unscanned openings (it sealed only at alpha = {extra.get('multiple_of_spacing', 0):.0f} x the point "
            f"spacing): they were closed by the surface of least area across them, {fid['unscanned_share']:.0%} of the surface; "
            "look at the pictures in the report (printprep run) to check the closure"
        )
    elif extra and not extra.get("plateau", True):
        warnings.append(
            "no alpha sealed the cloud into a solid: it looks like an open scan (one view) or a very sparse one; "
            "scan the object from all sides, or give an alpha and check the result with 'printprep alphas'"
        )
    elif extra and extra.get("multiple_of_spacing", 0) > BRIDGING_MULTIPLE:
        warnings.append(
            f"the cloud only sealed at alpha = {extra['multiple_of_spacing']:.0f} x the point spacing: it has holes much larger "
            "than its sampling (an unscanned base or side), and the solid bridges them and concavities with large flat "
            "faces; check the deviation in the report, or choose a smaller alpha with 'printprep alphas' and --solid"
        )
    elif missed > 0.01 * n:
        warnings.append(
            f"{missed} of {n} points ({missed / n:.1%}) lie outside the solid: the cloud may be an open scan "
            "(one view) or hold outliers; compare alphas with 'printprep alphas'"
        )
