"""Every documented option through the CLI, checked by its effect on the output (the file, the numbers),
with stdout and stderr apart."""

from __future__ import annotations

import json

import manifold3d
import numpy as np
import pytest

from printprep.io import read_cloud, read_mesh, write_mesh
from printprep.mca import analyse
from printprep.mesh import Mesh

from conftest import EXAMPLE, MESHES, REFINED_FILL, invoke

CUBE = MESHES / "trimesh_20mm-xyz-cube.stl"
CUBE_VOLUME = 7938.68  # mm^3 (tests/data/MANIFEST.md)


def test_usage_errors_exit_2_on_stderr(runner) -> None:
    result = invoke(runner, "mesh")
    assert result.exit_code == 2 and result.stdout == "" and "Usage: printprep mesh" in result.stderr


def test_errors_are_one_line_on_stderr(runner, tmp_path) -> None:
    result = invoke(runner, "info", tmp_path / "missing.stl")
    assert result.exit_code == 4 and result.stdout == ""
    assert result.stderr.strip().count("\n") == 0 and result.stderr.startswith("error:")


@pytest.mark.parametrize(("units", "factor"), [("mm", 1.0), ("cm", 10.0), ("in", 25.4), ("m", 1000.0)])
def test_units_scale_the_part(runner, units: str, factor: float) -> None:
    result = invoke(runner, "validate", CUBE, "--units", units, "--json")
    doc = json.loads(result.stdout)
    assert doc["metrics"]["volume_mm3"] == pytest.approx(CUBE_VOLUME * factor**3, rel=1e-4)
    assert doc["metrics"]["size_mm"] == pytest.approx([20.0 * factor] * 3, rel=1e-4)


def test_profiles_list_and_show(runner) -> None:
    listed = invoke(runner, "profiles", "list")
    assert listed.exit_code == 0
    rows = {line.split()[0]: line for line in listed.stdout.splitlines()}
    assert "Original Prusa MK4" in rows["prusa-mk4"] and "base profile" in rows["base-fff"]
    shown = invoke(runner, "profiles", "show", "prusa-mk4")
    values = dict(line.split(None, 1) for line in shown.stdout.splitlines())
    assert values["max_height_mm"] == "220.0" and values["nozzle_diameters_mm"] == "(0.4,)"


def _box(tmp_path, size: list[float]):
    path = tmp_path / "box.stl"
    out = manifold3d.Manifold.cube(size).to_mesh()
    write_mesh(Mesh(np.asarray(out.vert_properties)[:, :3].astype(float), np.asarray(out.tri_verts)), path)
    return path


@pytest.mark.parametrize(("orient", "height"), [("as-is", 40.0), ("flat", 10.0), ("min-height", 10.0)])
def test_orient_changes_what_stands_on_the_bed(runner, tmp_path, orient: str, height: float) -> None:
    path = _box(tmp_path, [10.0, 20.0, 40.0])  # standing on its smallest face
    out = tmp_path / "print"
    result = invoke(runner, "export", path, "--profile", "prusa-mk4", "--orient", orient, "-o", out, "-q")
    assert result.exit_code == 0, result.stdout + result.stderr
    side = json.loads((out / "box.json").read_text())
    (lo, hi) = side["bbox_mm"]
    assert hi[2] - lo[2] == pytest.approx(height, abs=1e-6) and lo[2] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(("profile", "files"), [("prusa-mk4", ["trimesh_20mm-xyz-cube.3mf", "trimesh_20mm-xyz-cube.stl"]),
                                                ("flashforge-creator-pro", ["trimesh_20mm-xyz-cube.stl"])])
def test_each_profile_gets_its_formats_and_a_true_sidecar(runner, tmp_path, profile: str, files: list[str]) -> None:
    out = tmp_path / "print"
    result = invoke(runner, "export", CUBE, "--profile", profile, "-o", out, "-q")
    assert result.exit_code == 0, result.stderr
    assert sorted(p.name for p in out.iterdir()) == sorted([*files, "trimesh_20mm-xyz-cube.json"])
    side = json.loads((out / "trimesh_20mm-xyz-cube.json").read_text())
    assert side["files"] == files and side["profile"] == profile and side["printable"] is True
    assert side["volume_mm3"] == pytest.approx(CUBE_VOLUME, rel=1e-4)
    assert side["mass_g"] == pytest.approx(CUBE_VOLUME / 1000 * 1.24, rel=1e-4)  # PLA
    written = read_mesh(out / files[-1])[0]
    assert written.volume == pytest.approx(side["volume_mm3"], rel=1e-4)
    np.testing.assert_allclose(written.bounds, side["bbox_mm"], atol=1e-3)
    original = read_mesh(CUBE)[0]
    moved = original.transformed(np.asarray(side["transform"]))
    np.testing.assert_allclose(moved.bounds, side["bbox_mm"], atol=1e-3)  # the transform takes the input to the bed


def test_repair_max_hole_edges_and_json(runner, tmp_path) -> None:
    src = MESHES / "admesh_conveyor.stl"  # one hole of 59 boundary edges
    few = invoke(runner, "repair", src, "-o", tmp_path / "a.stl", "--max-hole-edges", "10")
    assert few.exit_code == 3 and "boundary_edges" in few.stderr and not (tmp_path / "a.stl").exists()
    done = invoke(runner, "repair", src, "-o", tmp_path / "b.stl", "--json")
    assert done.exit_code == 0, done.stderr
    doc = json.loads(done.stdout)
    assert doc["after"]["printable"] and "holes" in [s["name"] for s in doc["steps"]]
    assert doc["before"]["metrics"]["faces"] < doc["after"]["metrics"]["faces"]
    assert read_mesh(tmp_path / "b.stl")[0].to_trimesh().is_watertight


def test_repair_wrap_closes_a_self_intersecting_part(runner, tmp_path, monkeypatch) -> None:
    import printprep.repair as rp

    src = MESHES / "trimesh_bunny_zipper_res2.ply"  # a refined fill leaves folds PyMeshLab sees as crossings; no exact crossing
    monkeypatch.setattr(rp, "HOLE_VARIANTS", REFINED_FILL)
    refilled = invoke(runner, "repair", src, "-o", tmp_path / "r.stl", "--json")  # the refill step re-triangulates the folds
    assert refilled.exit_code == 0 and "refill" in [s["name"] for s in json.loads(refilled.stdout)["steps"]]

    monkeypatch.setattr(rp, "_refill", lambda *a, **k: None)  # without it and the soup's rebuild, only the wrap makes the zipper printable
    monkeypatch.setattr(rp, "_rebuild_from_soup", lambda *a, **k: None)
    plain = invoke(runner, "repair", src, "-o", tmp_path / "a.stl")
    assert plain.exit_code == 3 and "--wrap" in plain.stderr
    wrapped = invoke(runner, "repair", src, "-o", tmp_path / "b.stl", "--wrap", "--json")
    assert wrapped.exit_code == 0
    assert "wrap" in [s["name"] for s in json.loads(wrapped.stdout)["steps"]]


def test_thickness_extrudes_a_planar_cloud_into_a_plate(runner, tmp_path) -> None:
    rng = np.random.default_rng(3)
    xy = rng.uniform(-10, 10, size=(3000, 2))
    cloud = tmp_path / "disk.xyz"
    np.savetxt(cloud, np.column_stack([xy[np.hypot(*xy.T) < 10], np.zeros((np.hypot(*xy.T) < 10).sum())]))
    sheet = invoke(runner, "mesh", cloud, "-o", tmp_path / "sheet.stl")
    assert sheet.exit_code == 3 and "--thickness" in sheet.stderr
    plate = invoke(runner, "mesh", cloud, "-o", tmp_path / "plate.stl", "--thickness", "2")
    assert plate.exit_code == 0, plate.stderr
    part = read_mesh(tmp_path / "plate.stl")[0]
    assert part.extents[2] == pytest.approx(2.0, rel=1e-6)
    from scipy.spatial import ConvexHull

    sheet_area = read_mesh(tmp_path / "sheet.stl")[0].area
    assert part.volume == pytest.approx(2 * sheet_area, rel=1e-5)  # the sheet, extruded 2 mm
    assert 0.9 * ConvexHull(np.loadtxt(cloud)[:, :2]).volume < sheet_area  # (96% of the points' hull)


def _printed_alpha(output: str) -> float:
    return float(next(line for line in output.splitlines() if line.startswith("alpha ")).split()[1])


def test_alpha_quantile_and_number(runner, tmp_path) -> None:
    spec = analyse(read_cloud(EXAMPLE).points).spec
    q = invoke(runner, "mesh", EXAMPLE, "-o", tmp_path / "q.stl", "--alpha", "q0.9")
    assert _printed_alpha(q.stdout) == pytest.approx(spec.quantile(0.9), rel=1e-5)
    value = float(np.sqrt(spec.min * spec.max))
    n = invoke(runner, "mesh", EXAMPLE, "-o", tmp_path / "n.stl", "--alpha", repr(value))
    assert _printed_alpha(n.stdout) == pytest.approx(value, rel=1e-5)
    assert read_mesh(tmp_path / "n.stl")[0].faces.shape != read_mesh(tmp_path / "q.stl")[0].faces.shape


def test_hole_and_region_thresholds(runner, tmp_path) -> None:
    base = ["mesh", EXAMPLE, "--alpha", "median"]
    plain = invoke(runner, *base, "-o", tmp_path / "plain.stl")
    holes = invoke(runner, *base, "-o", tmp_path / "holes.stl", "--hole-threshold", "1e9")
    regions = invoke(runner, *base, "-o", tmp_path / "regions.stl", "--region-threshold", "1e-3")
    assert {plain.exit_code, holes.exit_code, regions.exit_code} <= {0, 3}
    a, b, c = (read_mesh(tmp_path / f"{n}.stl")[0] for n in ("plain", "holes", "regions"))
    assert b.volume >= a.volume - 1e-9 and len(b.faces) <= len(a.faces)  # voids filled: their faces go
    assert len(c.faces) < len(a.faces)  # small regions dropped


def test_report_with_the_scan_measures_the_deviation(runner, tmp_path) -> None:
    part = tmp_path / "kitten.stl"
    assert invoke(runner, "mesh", EXAMPLE, "-o", part).exit_code == 0
    result = invoke(runner, "report", part, "--cloud", EXAMPLE, "--profile", "prusa-mk4", "-o", tmp_path / "r.html", "--no-pictures")
    assert result.exit_code == 0, result.stderr
    fid = json.loads((tmp_path / "r.json").read_text())["fidelity"]
    assert fid["points_used"] > 5000 * 0.9 and fid["max_mm"] < 0.005 * np.linalg.norm(np.ptp(read_cloud(EXAMPLE).points, axis=0))


def test_a_failed_report_leaves_no_file(runner, tmp_path, monkeypatch) -> None:
    import printprep.report as report

    def broken(*_: object, **__: object) -> str:
        raise RuntimeError("disk gone")

    monkeypatch.setattr(report, "render_html", broken)
    out = tmp_path / "out"
    result = invoke(runner, "run", CUBE, "--profile", "prusa-mk4", "-o", out, "--no-pictures")
    assert result.exit_code != 0
    left = sorted(p.name for p in out.iterdir())
    assert not any(name.endswith((".part", ".report.html", ".report.json")) for name in left), left
