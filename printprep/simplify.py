"""Fewer faces for the slicer, the surface moved by a stated, measured amount (``--tolerance``, ``--max-faces``).

manifold3d's ``simplify`` collapses edges only where the solid stays a closed 2-manifold, so the result
needs no repair. Its tolerance is not a bound (a noisy 270k Spot, 100 mm, simplified at 0.04 mm moved by
up to 0.086 mm), so it is asked for SAFETY x the tolerance and the deviation is measured afterwards:
PyMeshLab's one-sided Hausdorff distance from the full-resolution surface (every vertex, and twice as many
points on its faces) to the simplified one, exact point-to-triangle, 2 s at 450k faces. The result says
whether it stayed within the tolerance; the report states the measured largest deviation either way.

manifold3d's collapses keep the mesh a closed 2-manifold but can fold a face through its neighbours: a noisy
torus (270k points, smoothed) came out with 89-184 self-intersecting faces at every tolerance tried (0.0025 to
0.02 mm), PyMeshLab's quadric edge collapse with topology and normals preserved with 4-51, and removing the
crossing faces and filling the holes moved the surface by up to 0.2 mm and once left it open. So the
simplified mesh is checked for self-intersections (PyMeshLab, in the same child as the distance), and when it
has any, every face is kept and the report says why: the files stay printable by construction.

``run`` simplifies by default to ``printer_tolerance``: a tenth of the finest thing the printer draws
(the smaller of its layer height and its nozzle), 0.02 mm for 0.2 mm layers; a slicer's own G-code
resolution is of that order (PrusaSlicer: 0.0125 mm).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from printprep.backend import one_sided_distance
from printprep.errors import InputError
from printprep.mesh import Mesh

__all__ = ["simplify", "printer_tolerance", "SAFETY", "DEFAULT_ABOVE"]

SAFETY = 0.5  # manifold3d is asked for this share of the tolerance (noisy Spot and torus 270k: at 1.0, 0.0263 and 0.0226 mm for 0.02)
PRINTER_SHARE = 0.1  # the default tolerance: this share of the smaller of the layer height and the nozzle
DEFAULT_ABOVE = 50_000  # ``run``'s default leaves a part of no more faces than this as it is
GROW = 1.6  # --max-faces: the tolerance grows by this factor until the mesh has few enough faces


def printer_tolerance(profile: Any) -> float:
    """The default ``run`` tolerance for a printer profile, mm."""
    return PRINTER_SHARE * min(profile.default_layer_height_mm, profile.nozzle_mm)


def simplify(
    mesh: Mesh, *, tolerance: float | None = None, max_faces: int | None = None, above: int = 0
) -> tuple[Mesh, dict[str, Any]]:
    """(the simplified mesh, what was done). ``tolerance`` in the mesh's units: how far the simplified surface may
    lie from every point of the full-resolution one; ``max_faces``: at most this many faces (this wins over the
    tolerance, and the deviation it costs is stated); ``above``: a mesh of no more faces than this is left as it is.
    A mesh manifold3d does not take as a solid is returned as it is."""
    if tolerance is not None and not (np.isfinite(tolerance) and tolerance > 0):
        raise InputError(f"--tolerance {tolerance:g} must be a positive length")
    if max_faces is not None and max_faces < 4:
        raise InputError(f"--max-faces {max_faces} is below the 4 faces of the simplest solid")
    info: dict[str, Any] = {"faces_before": len(mesh.faces), "tolerance": tolerance, "max_faces": max_faces}
    if tolerance is None and (max_faces is None or len(mesh.faces) <= max_faces):
        return mesh, {**info, "done": False, "why": "nothing asked"}
    if len(mesh.faces) <= above and (max_faces is None or len(mesh.faces) <= max_faces):
        return mesh, {**info, "done": False, "why": f"{len(mesh.faces)} faces: few enough for a slicer as they are"}
    solid, status = mesh.to_manifold()
    if solid is None:
        return mesh, {**info, "done": False, "why": f"not a closed solid for manifold3d ({status})"}
    step = SAFETY * tolerance if tolerance is not None else 1e-4 * mesh.diagonal
    out = Mesh.from_manifold(solid.simplify(step), mesh.name)
    while max_faces is not None and len(out.faces) > max_faces and step < mesh.diagonal:
        step *= GROW
        out = Mesh.from_manifold(solid.simplify(step), mesh.name)
    moved = one_sided_distance(mesh, out)
    crossing = int(moved["target_self_intersections"])
    if crossing:  # manifold3d's collapses can fold a face through its neighbours: printable comes first
        return mesh, {**info, "done": False, "why": f"the simplified surface crossed itself at {crossing} faces; every face is kept",
                      "faces_tried": len(out.faces)}
    mesh_out = Mesh(out.vertices, out.faces, mesh.name, list(mesh.warnings))
    return mesh_out, {
        **info,
        "done": True,
        "manifold_tolerance": step,
        "faces_after": len(out.faces),
        "deviation_max": moved["max"],
        "within_tolerance": tolerance is None or moved["max"] <= tolerance,
        "deviation_mean": moved["mean"],
        "volume_change": out.volume / mesh.volume - 1.0 if mesh.volume else 0.0,
    }
