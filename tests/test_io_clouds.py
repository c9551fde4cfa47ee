"""Point-cloud readers on the real files and on the text and PLY/PCD variants scanners write."""

from __future__ import annotations

import numpy as np
import pytest

from printprep.errors import InputError
from printprep.io import read_cloud

from conftest import CLOUDS

# (file, points in the file, distinct finite points) from tests/data/MANIFEST.md
REAL = [
    ("pcl_bunny.pcd", 397, 397),
    ("pcl_car6.pcd", 10031, 10025),  # 6 exact duplicate points
    ("pcl_milk.pcd", 13704, 13704),
    ("cgal_oni.xyz", 1435, 1435),
    ("cgal_b9_training.ply", 22300, 22300),
]


@pytest.mark.parametrize(("name", "n_file", "n_distinct"), REAL)
def test_real_clouds_counts(name: str, n_file: int, n_distinct: int) -> None:
    cloud = read_cloud(CLOUDS / name)
    assert cloud.n_read == n_file
    assert len(cloud.points) == n_distinct
    assert cloud.n_duplicates == n_file - n_distinct - cloud.n_nonfinite
    assert cloud.points.shape[1] == 3 and np.isfinite(cloud.points).all()


def test_old_pcd_header_and_binary_compressed() -> None:
    assert read_cloud(CLOUDS / "pcl_bunny.pcd").format == "PCD ascii"  # VERSION .5, no VIEWPOINT
    assert read_cloud(CLOUDS / "pcl_milk.pcd").format == "PCD binary_compressed"


def test_organized_pcd_with_nan_pixels(tmp_path) -> None:
    rows = ["nan nan nan" if (i % 3 == 0) else f"{i} {i * 2} {i % 7}" for i in range(12)]
    text = "VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 4\nHEIGHT 3\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 12\nDATA ascii\n"
    path = tmp_path / "organized.pcd"
    path.write_text(text + "\n".join(rows) + "\n")
    cloud = read_cloud(path)
    assert cloud.n_read == 12 and cloud.n_nonfinite == 4 and len(cloud.points) == 8
    assert cloud.organized == (3, 4)


@pytest.mark.parametrize(
    ("ext", "body"),
    [
        (".xyz", "0 0 0\n1 0 0\n0 1 0\n0 0 1\n"),
        (".csv", "x,y,z,nx,ny,nz\n0,0,0,1,0,0\n1,0,0,1,0,0\n0,1,0,1,0,0\n0,0,1,1,0,0\n"),
        (".txt", "# scanner export\n0;0;0;255\n1;0;0;255\n0;1;0;255\n0;0;1;255\n"),
        (".pts", "4\n0 0 0 10 200 200 200\n1 0 0 10 200 200 200\n0 1 0 10 200 200 200\n0 0 1 10 200 200 200\n"),
        (".asc", "// ascii export\n0\t0\t0\n1\t0\t0\n0\t1\t0\n0\t0\t1\n"),
    ],
)
def test_text_variants(tmp_path, ext: str, body: str) -> None:
    path = tmp_path / f"cloud{ext}"
    path.write_text(body)
    cloud = read_cloud(path)
    np.testing.assert_array_equal(cloud.points, [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])


def test_text_bad_row_names_its_line(tmp_path) -> None:
    path = tmp_path / "bad.xyz"
    path.write_text("0 0 0\n1 0 0\n0 one 0\n0 0 1\n")
    with pytest.raises(InputError, match=r"bad.xyz:3"):
        read_cloud(path)


def test_text_two_columns_is_an_error(tmp_path) -> None:
    path = tmp_path / "flat.xyz"
    path.write_text("0 0\n1 0\n0 1\n")
    with pytest.raises(InputError, match="x y z"):
        read_cloud(path)


def test_nan_and_inf_rows_dropped_and_counted(tmp_path) -> None:
    path = tmp_path / "nan.xyz"
    path.write_text("0 0 0\nnan 1 1\n1 0 0\ninf 0 0\n0 1 0\n0 0 1\n0 0 1\n")
    cloud = read_cloud(path)
    assert (cloud.n_read, cloud.n_nonfinite, cloud.n_duplicates, len(cloud.points)) == (7, 2, 1, 4)


def test_ply_range_grid_and_faces(tmp_path) -> None:
    verts = "\n".join(f"{x} {y} {x * y}" for x in range(3) for y in range(3))
    ply = (
        "ply\r\nformat ascii 1.0\r\nobj_info num_cols 3\r\nobj_info num_rows 3\r\nelement vertex 9\r\nproperty float x\r\n"
        "property float y\r\nproperty float z\r\nelement range_grid 9\r\nproperty list uchar int vertex_indices\r\nend_header\r\n"
        + verts.replace("\n", "\r\n") + "\r\n" + "\r\n".join(f"1 {i}" for i in range(9)) + "\r\n"
    )
    path = tmp_path / "scan.ply"
    path.write_bytes(ply.encode())
    cloud = read_cloud(path)
    assert len(cloud.points) == 9 and cloud.organized == (3, 3)


def test_npy_obj_off_vertices(tmp_path) -> None:
    pts = np.random.default_rng(0).random((50, 3))
    np.save(tmp_path / "c.npy", pts)
    (tmp_path / "c.obj").write_text("\n".join(f"v {a} {b} {c}" for a, b, c in pts))
    (tmp_path / "c.off").write_text("OFF\n50 0 0\n" + "\n".join(f"{a:.17g} {b:.17g} {c:.17g}" for a, b, c in pts))
    for name in ("c.npy", "c.obj", "c.off"):
        got = read_cloud(tmp_path / name).points
        np.testing.assert_allclose(np.sort(got, axis=0), np.sort(pts, axis=0))
