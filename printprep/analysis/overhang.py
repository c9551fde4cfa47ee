"""Overhangs: downward-facing surface steeper than the printer's overhang angle needs supports."""

from __future__ import annotations

from typing import Any

import numpy as np

from printprep.mesh import Mesh, face_normals

__all__ = ["overhang"]


def overhang(mesh: Mesh, *, angle_deg: float = 45.0, bed_tolerance_mm: float = 0.2) -> dict[str, Any]:
    """Area of faces tilted more than ``angle_deg`` from vertical and facing down (not on the bed).

    Returns a dict with ``per_face`` (m,) bool, ``area_mm2``, ``share`` of the total area.
    """
    n = face_normals(mesh.vertices, mesh.faces)
    double_area = np.linalg.norm(n, axis=1)
    nz = np.divide(n[:, 2], double_area, out=np.zeros(len(n)), where=double_area > 0)
    zmin = mesh.vertices[:, 2].min() if len(mesh.vertices) else 0.0
    on_bed = mesh.vertices[mesh.faces][:, :, 2].max(axis=1) <= zmin + bed_tolerance_mm
    flagged = (nz < -np.sin(np.radians(angle_deg))) & ~on_bed
    area = 0.5 * double_area
    total = float(area.sum())
    return {
        "angle_deg": angle_deg,
        "per_face": flagged,
        "area_mm2": float(area[flagged].sum()),
        "share": float(area[flagged].sum() / total) if total else 0.0,
        "faces": int(flagged.sum()),
    }
