"""Parts built in code, for the tests and the benchmarks: kinds of shape the data files lack."""

from __future__ import annotations

import manifold3d
import numpy as np
import trimesh


def dovetail_block() -> trimesh.Trimesh:
    """A 40 x 30 x 25 mm block with two dovetail slots along its top (45-degree undercuts: acute edges at their
    mouths and floors) and a thin fin (1.2 mm) between them."""
    trapezoid = manifold3d.CrossSection([[[-7.0, -4.0], [7.0, -4.0], [3.0, 0.0], [-3.0, 0.0]]])
    slot = manifold3d.Manifold.extrude(trapezoid, 32.0).rotate([90, 0, 0])
    part = manifold3d.Manifold.cube([40.0, 30.0, 25.0]) - slot.translate([12.0, 31.0, 25.0]) - slot.translate([28.0, 31.0, 25.0])
    part = part + manifold3d.Manifold.cube([1.2, 18.0, 8.0]).translate([19.4, 6.0, 25.0])
    out = part.to_mesh()
    return trimesh.Trimesh(np.asarray(out.vert_properties)[:, :3], np.asarray(out.tri_verts), process=False)
