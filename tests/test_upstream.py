"""What printprep relies on from its libraries, on whichever supported release is installed; and
what a fresh install meets first: output folders, truncated files."""

from __future__ import annotations

import json
import struct

import manifold3d
import numpy as np
import pytest

from printprep.io import read_mesh
from printprep.upstream import manifold_solid, status_name
from printprep.validate import validate

from conftest import MESHES, invoke


def test_a_valid_solid_is_no_error_and_printable() -> None:
    cube, _ = read_mesh(MESHES / "trimesh_20mm-xyz-cube.stl")
    man, status = cube.to_manifold()
    assert status == "NoError" and man is not None
    assert man.volume() == pytest.approx(cube.volume, rel=1e-4)
    val = validate(cube)
    check = next(c for c in val.checks if c.name == "manifold3d")
    assert check.passed and "status NoError" in check.detail, check.detail
    assert val.printable


def test_a_mesh_with_holes_is_not_manifold_not_an_exception() -> None:
    mesh, _ = read_mesh(MESHES / "admesh_conveyor.stl")  # 9 holes (MANIFEST.md)
    man, status = mesh.to_manifold()
    assert man is None and status == "NotManifold"
    val = validate(mesh)
    check = next(c for c in val.checks if c.name == "manifold3d")
    assert not check.passed and "status NotManifold" in check.detail, check.detail
    assert json.loads(json.dumps(val.to_dict()))  # the report's JSON carries the same words


def test_non_finite_vertices_are_named() -> None:
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, np.nan]])
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    man, status = manifold_solid(v, f)
    assert man is None and status == "NonFiniteVertex"


def test_status_names_are_ours_whatever_the_release_prints() -> None:
    class Member:  # an Error member whose str() says something else (4.x prints "No error")
        name = "NotManifold"

        def __str__(self) -> str:
            return "Not manifold"

    assert status_name(Member()) == "NotManifold"
    assert status_name(manifold3d.Error.NoError) == "NoError"
    assert status_name("Error.NotManifold") == "NotManifold"


def test_cli_validate_on_a_mesh_with_holes_exits_3_with_the_checks(runner) -> None:
    result = invoke(runner, "validate", MESHES / "admesh_conveyor.stl", "--json")
    assert result.exit_code == 3, result.output
    doc = json.loads(result.stdout)
    checks = {c["name"]: c for c in doc["checks"]}
    assert not checks["manifold3d"]["passed"] and "NotManifold" in checks["manifold3d"]["detail"]
    assert checks["boundary_edges"]["count"] > 0


def test_export_creates_its_output_folder_with_parents(runner, tmp_path) -> None:
    target = tmp_path / "a" / "b" / "print"
    result = invoke(runner, "export", MESHES / "trimesh_20mm-xyz-cube.stl", "--profile", "prusa-mk4", "-o", target, "-q")
    assert result.exit_code == 0, result.output
    assert (target / "trimesh_20mm-xyz-cube.json").is_file()
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    result = invoke(runner, "export", MESHES / "trimesh_20mm-xyz-cube.stl", "--profile", "prusa-mk4", "-o", blocker / "x", "-q")
    assert result.exit_code == 4 and "is a file" in result.output
    assert blocker.read_text() == "not a folder"


def _truncated_stl(tmp_path, keep: int = 12, claim: int = 260):
    """The cube's first ``keep`` facets under a header that claims ``claim``."""
    cube, _ = read_mesh(MESHES / "trimesh_20mm-xyz-cube.stl")
    tri = cube.vertices[cube.faces[:keep]].astype("<f4")
    body = b"".join(struct.pack("<3f", 0, 0, 0) + t.tobytes() + b"\0\0" for t in tri)
    path = tmp_path / "cut.stl"
    path.write_bytes(b"\0" * 80 + struct.pack("<I", claim) + body)
    return path


@pytest.mark.parametrize("command", ["validate", "repair", "export", "run", "report"])
def test_a_truncated_stl_is_refused_with_the_counts(runner, tmp_path, command) -> None:
    path = _truncated_stl(tmp_path)
    before = path.read_bytes()
    args = {
        "validate": [],
        "repair": ["-o", tmp_path / "fixed.stl"],
        "export": ["--profile", "prusa-mk4", "-o", tmp_path / "out"],
        "run": ["--profile", "prusa-mk4", "-o", tmp_path / "out", "--no-pictures"],
        "report": ["--profile", "prusa-mk4", "-o", tmp_path / "r.html", "--no-pictures"],
    }[command]
    result = invoke(runner, command, path, *args)
    assert result.exit_code == 4, result.output
    assert "truncated" in result.output and "260" in result.output and "12" in result.output
    assert "--accept-truncated" in result.output
    assert path.read_bytes() == before
    written = [p for p in tmp_path.rglob("*") if p.is_file() and p != path]
    assert written == [], written


def test_accept_truncated_goes_on_and_records_it(runner, tmp_path) -> None:
    path = _truncated_stl(tmp_path)
    out = tmp_path / "out"
    result = invoke(runner, "run", path, "--profile", "prusa-mk4", "-o", out, "--no-pictures", "--accept-truncated")
    assert result.exit_code in (0, 3), result.output
    assert "truncated" in result.output
    report = json.loads((out / "cut.report.json").read_text())
    assert report["input"]["truncated"] == {"format": "binary STL", "unit": "triangles", "declared": 260, "held": 12}
    if result.exit_code == 0:
        sidecar = json.loads((out / "cut.json").read_text())
        assert sidecar["truncated_input"]["held"] == 12


def test_batch_rows_say_a_file_is_truncated(runner, tmp_path) -> None:
    folder = tmp_path / "in"
    folder.mkdir()
    _truncated_stl(folder)
    (folder / "cube.stl").write_bytes((MESHES / "trimesh_20mm-xyz-cube.stl").read_bytes())
    result = invoke(runner, "batch", folder, "--profile", "prusa-mk4", "-o", tmp_path / "qa", "--no-pictures", "-j", "1")
    assert result.exit_code == 0, result.output
    csv = (tmp_path / "qa" / "summary.csv").read_text()
    row = next(line for line in csv.splitlines() if line.startswith("cut.stl"))
    assert "truncated" in row and "260" in row
    assert "cube.stl,printable" in csv

