"""`validate` flags every defect MANIFEST.md lists for each real mesh, with the right counts."""

from __future__ import annotations

import pytest

from printprep.io import read_mesh
from printprep.validate import validate

from conftest import MESHES

# file -> expected counts (MANIFEST.md); SI is PyMeshLab's count, compared within 2%.
EXPECTED = {
    "admesh_block_fill-holes-bad.stl": {"boundary_edges": 3, "shells": 1},
    "admesh_block_nearby-bad.stl": {"boundary_edges": 4},
    "admesh_block_normal-directions-bad.stl": {"boundary_edges": 0, "winding_bad": True},
    "admesh_block_remove-unconnected-bad.stl": {"boundary_edges": 3, "shells": 3},
    "admesh_conveyor.stl": {"boundary_edges": 59, "shells": 1},
    "admesh_hourglass.stl": {"boundary_edges": 0, "winding_bad": True},
    "assimp_Spider_ascii.stl": {"boundary_edges": 72, "non_manifold_edges": 20, "degenerate_faces": 56, "duplicate_faces": 36, "self_intersections": 353, "shells": 18, "winding_bad": True},
    "assimp_Wuson.stl": {"boundary_edges": 412, "non_manifold_vertices": 6, "self_intersections": 411, "shells": 51},
    "trimesh_teapot.stl": {"boundary_edges": 64, "non_manifold_vertices": 1, "self_intersections": 51, "shells": 3},
    "trimesh_box.STL": {"boundary_edges": 0, "self_intersections": 653, "shells": 10},
    "trimesh_soup.stl": {"boundary_edges": 300, "self_intersections": 99, "shells": 100},
    "trimesh_multibody.stl": {"boundary_edges": 0, "shells": 2, "winding_bad": True},
    "trimesh_joined_tetrahedra.obj": {"non_manifold_edges": 3, "duplicate_faces": 1},
    "trimesh_wallhole.obj": {"non_manifold_edges": 1, "degenerate_faces": 11, "duplicate_faces": 1, "self_intersections": 3},
    "trimesh_bunny_zipper_res2.ply": {"boundary_edges": 123, "non_manifold_edges": 150, "duplicate_faces": 87, "self_intersections": 170},
    "manifold_openscad-nonmanifold-crash.obj": {"non_manifold_edges": 18, "non_manifold_vertices": 31, "degenerate_faces": 1, "duplicate_faces": 3, "self_intersections": 674},
    "manifold_self_intersectA.obj": {"boundary_edges": 0, "non_manifold_edges": 0, "self_intersections": 334},
}
CLEAN = ["trimesh_20mm-xyz-cube.stl", "c3d_spot.obj", "trimesh_angle_block.STL"]


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_defects_counted(name: str) -> None:
    mesh, _ = read_mesh(MESHES / name)
    val = validate(mesh)
    assert not val.printable
    for key, want in EXPECTED[name].items():
        if key == "shells":
            assert val.metrics["shells"] == want
        elif key == "winding_bad":
            assert val.count("winding") > 0
        elif key == "self_intersections":
            assert val.count(key) == pytest.approx(want, rel=0.02), key
        else:
            assert val.count(key) == want, key


@pytest.mark.parametrize("name", CLEAN)
def test_clean_controls_are_printable(name: str) -> None:
    mesh, _ = read_mesh(MESHES / name)
    val = validate(mesh)
    assert val.printable, [c.detail for c in val.failed]
    assert val.metrics["volume_mm3"] > 0 and val.metrics["shells"] == 1


def test_cube_geometry_against_trimesh() -> None:
    mesh, _ = read_mesh(MESHES / "trimesh_20mm-xyz-cube.stl")
    val = validate(mesh)
    tm = mesh.to_trimesh()
    assert val.metrics["volume_mm3"] == pytest.approx(7938.68, rel=1e-5)
    assert val.metrics["volume_mm3"] == pytest.approx(tm.volume, rel=1e-9)
    assert val.metrics["area_mm2"] == pytest.approx(tm.area, rel=1e-9)
    assert val.metrics["center_of_mass_mm"] == pytest.approx(list(tm.center_mass), abs=1e-6)
    assert val.metrics["genus"] == 0


def test_inside_out_is_flagged() -> None:
    mesh, _ = read_mesh(MESHES / "c3d_spot.obj")
    mesh.faces = mesh.faces[:, ::-1].copy()
    val = validate(mesh)
    assert not val.printable
    assert {c.name for c in val.failed} == {"manifold3d", "normals_outward"}


def test_flt_max_coordinates_not_printable() -> None:
    mesh, _ = read_mesh(MESHES / "manifold_Cray_right_fltmax.obj")
    val = validate(mesh)
    assert not val.printable and val.count("manifold3d") == 1
