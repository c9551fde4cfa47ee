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


def test_binary_ply_is_memory_mapped_where_faces_are_triangles_and_read_row_by_row_otherwise(tmp_path) -> None:
    """A binary PLY of triangles is read memory-mapped (the same faces as plyfile's row-by-row read, the file
    untouched); one with a quad is read row by row, fanned; a truncated one is one clear error."""
    import io

    import plyfile

    mesh, _ = read_mesh(MESHES / "c3d_spot.obj")
    path = write_mesh(mesh, tmp_path / "spot.ply")
    before = path.read_bytes()
    back, _ = read_mesh(path)
    rows = plyfile.PlyData.read(io.BytesIO(before))  # plyfile's own reading, row by row
    assert np.array_equal(back.faces, np.vstack(rows["face"].data["vertex_indices"])) and np.array_equal(back.faces, mesh.faces)
    assert np.array_equal(back.vertices, mesh.vertices) and path.read_bytes() == before
    assert np.array_equal(np.asarray(trimesh.load(path, process=False).faces), mesh.faces)  # another reader agrees

    vert = np.array([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1)], dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
    polys = np.empty(2, dtype=[("vertex_indices", "O")])
    polys["vertex_indices"] = [np.array([0, 1, 2, 3], np.int32), np.array([0, 1, 4], np.int32)]
    mixed = tmp_path / "mixed.ply"
    plyfile.PlyData([plyfile.PlyElement.describe(vert, "vertex"), plyfile.PlyElement.describe(polys, "face")]).write(str(mixed))
    fanned, _ = read_mesh(mixed)
    corners = [[tuple(fanned.vertices[i]) for i in face] for face in fanned.faces]
    assert corners == [[tuple(vert[i].tolist()) for i in face] for face in ([0, 1, 2], [0, 2, 3], [0, 1, 4])]

    cut = tmp_path / "cut.ply"
    cut.write_bytes(before[: len(before) - 7])
    with pytest.raises(InputError, match="malformed PLY"):
        read_mesh(cut)


def test_regular_off_records_are_parsed_at_once_and_others_record_by_record(tmp_path) -> None:
    """Quads only (regular): fanned as the record-by-record parse fans them; triangles and quads mixed: the
    same; a regular file with an index out of range: the record-by-record parse's message naming the record."""
    quads = "OFF\n6 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 0 0\n2 1 0\n4 0 1 2 3\n4 1 4 5 2\n"
    mixed = "OFF\n# a comment\n6 3 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 0 0\n2 1 0\n4 0 1 2 3\n3 1 4 5\n3 1 5 2\n"
    (tmp_path / "quads.off").write_text(quads)
    (tmp_path / "mixed.off").write_text(mixed)
    v, f = mesh_io.parse_off(tmp_path / "quads.off")
    assert v.shape == (6, 3) and f.tolist() == [[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]]
    assert mesh_io._off_records(quads.splitlines()[2:], 6, 2) is not None  # (the numpy parse took it)
    assert mesh_io.parse_off(tmp_path / "mixed.off")[1].tolist() == [[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]]
    assert mesh_io._off_records(mixed.splitlines()[3:], 6, 3) is None
    (tmp_path / "far.off").write_text(quads.replace("4 1 4 5 2", "4 1 4 9 2"))
    with pytest.raises(InputError, match="OFF face record 2 is malformed"):
        read_mesh(tmp_path / "far.off")


def test_welding_merges_round_off_and_keeps_float32_neighbours_apart() -> None:
    """STL corners are welded on a grid of 1e-10 of the part's size: 0.0, -0.0 and 1e-17 are one point, two
    float32 neighbours at 10 mm are two, and every corner maps to its own position; far from the origin
    (keys beyond int64) the same."""
    step = float(np.spacing(np.float32(10.0)))
    corners = np.array([[0.0, 0, 0], [-0.0, 1e-17, 0], [10, 10, 10], [10 + step, 10, 10], [10, 0, 0], [1e-17, -0.0, 0.0]])
    points, inverse = mesh_io._weld_points(corners)
    assert len(points) == 4 and inverse[0] == inverse[1] == inverse[5] and len({inverse[2], inverse[3], inverse[4]}) == 3
    np.testing.assert_allclose(points[inverse], corners, atol=1e-9)
    far = corners + 1e12
    points, inverse = mesh_io._weld_points(far)
    np.testing.assert_allclose(points[inverse], far, rtol=0, atol=1e-3)
    assert len(points) <= 4
