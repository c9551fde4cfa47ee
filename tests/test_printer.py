"""The printer-aware verdict (printprep/printer.py): size and units, thin walls, bed contact, on parts
made for each case and on Spot, whose file is unitless (about 1.7 mm as millimetres)."""

from __future__ import annotations

import json

import manifold3d
import numpy as np
import pytest

from printprep.io import write_mesh
from printprep.mesh import Mesh
from printprep.printer import contact_check, printer_checks, size_checks
from printprep.profiles import load_profile

from conftest import MESHES, invoke


def _mesh(solid: manifold3d.Manifold) -> Mesh:
    out = solid.to_mesh()
    return Mesh(np.asarray(out.vert_properties)[:, :3].astype(float), np.asarray(out.tri_verts))


def _write(tmp_path, name: str, solid: manifold3d.Manifold):
    path = tmp_path / name
    write_mesh(_mesh(solid), path)
    return path


def _checks(result_json: str) -> dict[str, dict]:
    doc = json.loads(result_json)
    return {c["name"]: c for c in doc["profile"]["checks"]}


def test_spot_as_millimetres_is_too_small_and_the_units_are_named(runner, tmp_path) -> None:
    result = invoke(runner, "run", MESHES / "c3d_spot.obj", "--profile", "prusa-mk4", "-o", tmp_path / "a", "--no-pictures")
    assert result.exit_code == 3, result.output
    assert "size" in result.output and "--units cm" in result.output and "--units in" in result.output
    assert not (tmp_path / "a" / "c3d_spot.stl").exists()
    report = json.loads((tmp_path / "a" / "c3d_spot.report.json").read_text())
    checks = {c["name"]: c for c in report["printability"]["checks"]}
    assert checks["size"]["status"] == "fail" and checks["thin_walls"]["status"] == "fail"


def test_spot_scaled_to_100_mm_has_no_thin_wall_failure(runner, tmp_path) -> None:
    result = invoke(runner, "run", MESHES / "c3d_spot.obj", "--profile", "prusa-mk4", "--scale", "60", "-o", tmp_path / "b", "--no-pictures")
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "b" / "c3d_spot.report.json").read_text())
    checks = {c["name"]: c for c in report["printability"]["checks"]}
    assert checks["size"]["status"] == "pass" and checks["thin_walls"]["status"] != "fail"
    sidecar = json.loads((tmp_path / "b" / "c3d_spot.json").read_text())
    assert {c["name"] for c in sidecar["printer_checks"]} >= {"size", "thin_walls", "bed_contact"}


def test_a_plate_thinner_than_the_nozzle_fails(runner, tmp_path) -> None:
    path = _write(tmp_path, "plate.stl", manifold3d.Manifold.cube([30.0, 30.0, 0.3]))
    result = invoke(runner, "validate", path, "--profile", "prusa-mk4", "--json")
    assert result.exit_code == 3
    checks = _checks(result.stdout)
    assert checks["thin_walls"]["status"] == "fail" and checks["thin_walls"]["figure"] > 0.9


def test_a_fin_under_the_minimum_wall_is_a_warning(runner, tmp_path) -> None:
    block = manifold3d.Manifold.cube([20.0, 20.0, 10.0])
    fin = manifold3d.Manifold.cube([0.6, 10.0, 8.0]).translate([9.7, 5.0, 10.0])
    path = _write(tmp_path, "fin.stl", block + fin)
    result = invoke(runner, "validate", path, "--profile", "prusa-mk4", "--json")  # 0.4 mm nozzle, 0.8 mm minimum wall
    assert result.exit_code == 0, result.output
    walls = _checks(result.stdout)["thin_walls"]
    assert walls["status"] == "warn" and 0.01 < walls["figure"] < 0.25
    strict = tmp_path / "strict.toml"
    strict.write_text('schema_version = 1\ninherits = "prusa-mk4"\n\n[checks]\nthin_wall_fail_share = 0.05\n')
    result = invoke(runner, "validate", path, "--profile", strict, "--json")
    assert result.exit_code == 3 and _checks(result.stdout)["thin_walls"]["status"] == "fail"


def test_an_inch_bracket_read_as_millimetres_names_inches(runner, tmp_path) -> None:
    """An L bracket 3 x 2 x 1.5 in with 0.25 in walls, written in inches: as millimetres it is 3 mm long."""
    foot = manifold3d.Manifold.cube([3.0, 1.5, 0.25])
    leg = manifold3d.Manifold.cube([0.25, 1.5, 2.0])
    path = _write(tmp_path, "bracket.stl", foot + leg)
    result = invoke(runner, "validate", path, "--profile", "prusa-mk4", "--json")
    assert result.exit_code == 3
    size = _checks(result.stdout)["size"]
    assert size["status"] == "warn" and "inches" in size["advice"] and "--units in" in size["advice"]
    result = invoke(runner, "validate", path, "--profile", "prusa-mk4", "--units", "in", "--json")
    assert result.exit_code == 0, result.output
    assert _checks(result.stdout)["size"]["status"] == "pass"


def test_too_small_to_draw_fails_unless_accepted() -> None:
    prof = load_profile("prusa-mk4")
    speck = _mesh(manifold3d.Manifold.cube([0.5, 0.5, 0.5]))
    assert size_checks(speck, prof, units_given=False, accept_small=False)[0].status == "fail"
    assert size_checks(speck, prof, units_given=False, accept_small=True)[0].status == "warn"
    assert size_checks(speck, prof, units_given=True, accept_small=False)[0].status == "warn"
    part = _mesh(manifold3d.Manifold.cube([20.0, 20.0, 20.0]))
    assert [c.status for c in printer_checks(part, prof, thickness=None)] == ["pass", "pass"]


def test_a_cone_on_its_tip_is_told_to_stand_on_its_base() -> None:
    prof = load_profile("prusa-mk4")
    cone = _mesh(manifold3d.Manifold.cylinder(40.0, 0.01, 15.0, 64))  # the tip at z = 0
    check = contact_check(cone, prof)
    assert check is not None and check.status == "warn" and "--orient flat" in check.advice
    upright = _mesh(manifold3d.Manifold.cylinder(40.0, 15.0, 0.01, 64))
    assert contact_check(upright, prof).status == "pass"


@pytest.mark.parametrize("key, value", [("thin_wall_fail_share", "-1"), ("no_such_check", "1")])
def test_bad_checks_in_a_profile_are_named(runner, tmp_path, key: str, value: str) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(f'schema_version = 1\ninherits = "prusa-mk4"\n\n[checks]\n{key} = {value}\n')
    result = invoke(runner, "profiles", "show", bad)
    assert result.exit_code == 4 and f"checks.{key}" in result.output
