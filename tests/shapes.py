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


def _trimesh(part: manifold3d.Manifold) -> trimesh.Trimesh:
    out = part.to_mesh()
    return trimesh.Trimesh(np.asarray(out.vert_properties)[:, :3], np.asarray(out.tri_verts), process=False)


def cup() -> trimesh.Trimesh:
    """An open box 30 x 30 x 20 mm whose walls and floor are 1 mm thick: thin walls, with edges."""
    return _trimesh(manifold3d.Manifold.cube([30.0, 30.0, 20.0]) - manifold3d.Manifold.cube([28.0, 28.0, 20.0]).translate([1.0, 1.0, 1.0]))


def pipe() -> trimesh.Trimesh:
    """A pipe 40 mm long and 20 mm across, its wall 1.2 mm thick (genus 1): a thin curved wall."""
    outer = manifold3d.Manifold.cylinder(40.0, 10.0, 10.0, 96)
    return _trimesh(outer - manifold3d.Manifold.cylinder(42.0, 8.8, 8.8, 96).translate([0.0, 0.0, -1.0]))


def plate() -> trimesh.Trimesh:
    """A plate 60 x 40 x 0.8 mm."""
    return trimesh.creation.box((60.0, 40.0, 0.8))
