"""Mesh readers and writers on real files; round trips for every writer; atomic writes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from printprep.errors import InputError
from printprep.io import meshes as mesh_io
from printprep.io import read_mesh, write_mesh
from printprep.mesh import Mesh

from conftest import MESHES

# file -> (referenced vertices after exact merge, faces) from tests/data/MANIFEST.md
COUNTS = {
    "admesh_block_fill-holes-bad.stl": (8, 11),
    "admesh_block_nearby-bad.stl": (9, 12),
    "admesh_hourglass.stl": (1075, 2146),
    "assimp_Spider_ascii.stl": (722, 1368),
    "assimp_Wuson.stl": (2117, 3732),
    "c3d_spot.obj": (2930, 5856),
    "trimesh_20mm-xyz-cube.stl": (132, 260),
    "trimesh_angle_block.STL": (352, 704),
    "trimesh_box.STL": (4455, 8954),
    "trimesh_bunny_zipper_res2.ply": (8146, 16301),
    "trimesh_joined_tetrahedra.obj": (5, 8),
    "trimesh_multibody.stl": (20, 32),
    "trimesh_soup.stl": (300, 100),
    "trimesh_teapot.stl": (480, 894),
    "trimesh_wallhole.obj": (35, 66),
    "manifold_openscad-nonmanifold-crash.obj": (657, 1442),
}


@pytest.mark.parametrize("name", sorted(COUNTS))
def test_counts_match_manifest(name: str) -> None:
    mesh, _ = read_mesh(MESHES / name)
    assert (len(np.unique(mesh.faces)), len(mesh.faces)) == COUNTS[name]


def test_binary_stl_with_solid_header_is_binary() -> None:
    mesh, kind = read_mesh(MESHES / "trimesh_angle_block.STL")
    assert kind == "STL binary" and len(mesh.faces) == 704


def test_trailing_byte_is_read_with_a_warning() -> None:
    mesh, kind = read_mesh(MESHES / "numpystl_HalfDonut_binary_malformed.stl")
    assert kind == "STL binary" and len(mesh.faces) == 288
    assert any("trailing" in w for w in mesh.warnings)


def test_truncated_binary_stl(tmp_path) -> None:
    data = (MESHES / "trimesh_20mm-xyz-cube.stl").read_bytes()
    cut = tmp_path / "cut.stl"
    cut.write_bytes(data[: 84 + 50 * 100 + 17])
    mesh, _ = read_mesh(cut)
    assert len(mesh.faces) == 100
    assert any("truncated" in w for w in mesh.warnings)
    tiny = tmp_path / "tiny.stl"
    tiny.write_bytes(data[:60])
    with pytest.raises(InputError, match="too short"):
        read_mesh(tiny)


def test_two_solids_and_garbage_lines(tmp_path) -> None:
    mesh, _ = read_mesh(MESHES / "trimesh_multibody.stl")
    assert any("2 solids" in w for w in mesh.warnings)
    text = (MESHES / "admesh_block_fill-holes-bad.stl").read_text().replace("endloop", "endloop\nthis is garbage", 1)
    path = tmp_path / "garbage.stl"
    path.write_text(text)
    mesh, _ = read_mesh(path)
    assert len(mesh.faces) == 11 and any("unrecognised" in w for w in mesh.warnings)


def test_malformed_off_is_an_error() -> None:
    with pytest.raises(InputError, match="OFF face record"):
        read_mesh(MESHES / "assimp_invalid.off")


@pytest.mark.parametrize("fmt", ["stl-binary", "stl-ascii", "ply", "obj", "off", "3mf"])
def test_round_trip_keeps_geometry(tmp_path, fmt: str) -> None:
    mesh, _ = read_mesh(MESHES / "c3d_spot.obj")
    ext = {"stl-binary": ".stl", "stl-ascii": ".stl", "ply": ".ply", "obj": ".obj", "off": ".off", "3mf": ".3mf"}[fmt]
    path = write_mesh(mesh, tmp_path / f"spot{ext}", fmt)
    back, _ = read_mesh(path)
    assert len(back.faces) == len(mesh.faces) and len(back.vertices) == len(mesh.vertices)
    tol = 1e-6 * mesh.diagonal if fmt in ("stl-binary", "3mf") else 1e-9 * mesh.diagonal
    a = np.sort(mesh.vertices[mesh.faces].reshape(-1, 3), axis=0)
    b = np.sort(back.vertices[back.faces].reshape(-1, 3), axis=0)
    np.testing.assert_allclose(a, b, atol=tol)
    assert back.volume == pytest.approx(mesh.volume, rel=1e-5)


def test_3mf_has_millimetres_and_name(tmp_path) -> None:
    mesh, _ = read_mesh(MESHES / "trimesh_20mm-xyz-cube.stl")
    mesh.name = "calibration-cube"
    write_mesh(mesh, tmp_path / "cube.3mf")
    scene = trimesh.load(tmp_path / "cube.3mf")
    assert scene.units == "millimeter"
    assert "calibration-cube" in scene.geometry


def test_write_is_atomic(tmp_path, monkeypatch) -> None:
    mesh, _ = read_mesh(MESHES / "trimesh_20mm-xyz-cube.stl")
    target = tmp_path / "part.stl"

    def boom(m: Mesh, path) -> None:
        path.write_bytes(b"half")
        raise KeyboardInterrupt

    monkeypatch.setitem(mesh_io._FORMATS, "stl-binary", mesh_io._Format("STL binary", ".stl", None, boom))
    with pytest.raises(KeyboardInterrupt):
        write_mesh(mesh, target, "stl-binary")
    assert list(tmp_path.iterdir()) == []
