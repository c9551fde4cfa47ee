"""Printer profiles and print-ready export."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from printprep.errors import InputError
from printprep.export import prepare
from printprep.io import read_mesh
from printprep.profiles import list_profiles, load_profile

from conftest import MESHES, invoke

BUNDLED = {
    "flashforge-creator-pro": (227, 148, 150, "center"),
    "prusa-mk4": (250, 210, 220, "corner"),
    "prusa-mk4s": (250, 210, 220, "corner"),
    "prusa-mini": (180, 180, 180, "corner"),
    "bambu-x1-carbon": (256, 256, 250, "corner"),
    "bambu-p1s": (256, 256, 250, "corner"),
    "bambu-a1": (256, 256, 256, "corner"),
    "bambu-a1-mini": (180, 180, 180, "corner"),
    "creality-ender3-v2": (220, 220, 250, "corner"),
    "creality-ender3-v3-se": (220, 220, 250, "corner"),
    "creality-k1": (220, 220, 250, "corner"),
    "ultimaker-s5": (330, 240, 300, "corner"),
    "voron-2.4-350": (350, 350, 325, "corner"),
    "generic-fff": (200, 200, 200, "corner"),
}


@pytest.mark.parametrize("name", sorted(BUNDLED))
def test_bundled_profile(name: str) -> None:
    prof = load_profile(name)
    w, d, h, origin = BUNDLED[name]
    area = prof.area
    assert np.ptp(area[:, 0]) == w and np.ptp(area[:, 1]) == d and prof.max_height_mm == h
    assert prof.origin == origin
    x, y = area[:, 0], area[:, 1]
    assert 0.5 * abs(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)) == pytest.approx(w * d)
    assert prof.material_name == "PLA" and prof.density_g_cm3 == 1.24  # inherited from base-fff
    assert prof.min_wall_mm == pytest.approx(2 * prof.nozzle_mm) and prof.source


def test_bambu_excluded_corner() -> None:
    assert load_profile("bambu-x1-carbon").excluded_areas_mm == (((0, 0), (18, 0), (18, 28), (0, 28)),)


def test_list_has_every_bundled_profile() -> None:
    names = {n for n, _, _ in list_profiles()}
    assert set(BUNDLED) <= names


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('inherits = "base-fff"\nname = "x"\nvendor = "v"\nmodel = "m"\nmax_height_mm = 100\nsource = "s"\nschema_version = 1\nsurprise = 1\n'
         'printable_area_mm = [[0,0],[1,0],[1,1]]\n', "unknown key 'surprise'"),
        ('inherits = "base-fff"\nname = "x"\nvendor = "v"\nmodel = "m"\nmax_height_mm = "tall"\nsource = "s"\nschema_version = 1\n'
         'printable_area_mm = [[0,0],[1,0],[1,1]]\n', "'max_height_mm' must be a number"),
        ('inherits = "../etc/passwd"\nschema_version = 1\n', "must be a profile name"),
        ('inherits = "base-fff"\nschema_version = 1\nname = "x"\n', "missing key"),
        ("not toml at all [[[\n", "not valid TOML"),
    ],
)
def test_bad_profiles_name_file_and_key(tmp_path, text: str, match: str) -> None:
    path = tmp_path / "mine.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=match) as info:
        load_profile(path)
    assert "mine.toml" in str(info.value)


def test_user_profile_folder(tmp_path, monkeypatch) -> None:
    folder = tmp_path / "printprep" / "profiles"
    folder.mkdir(parents=True)
    (folder / "shop-printer.toml").write_text(
        'schema_version = 1\ninherits = "prusa-mk4"\nname = "Shop MK4"\nclearance_mm = 5\n[material]\nname = "PETG"\ndensity_g_cm3 = 1.27\n'
    )
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))
    prof = load_profile("shop-printer")
    assert prof.name == "Shop MK4" and prof.clearance_mm == 5 and prof.max_height_mm == 220
    assert prof.material_name == "PETG" and prof.filament_diameter_mm == 1.75


def _cube(size: float):
    mesh, _ = read_mesh(MESHES / "trimesh_20mm-xyz-cube.stl")
    mesh.vertices = mesh.vertices * (size / 20.0) + [100, -40, 7]
    return mesh


@pytest.mark.parametrize("name", ["prusa-mk4", "flashforge-creator-pro", "bambu-x1-carbon"])
def test_exported_part_lies_on_the_bed(name: str) -> None:
    prof = load_profile(name)
    mesh = _cube(30)
    placed, pl = prepare(mesh, prof, orientation="flat")
    assert pl.fits
    b = placed.bounds
    assert b[0, 2] == pytest.approx(0, abs=1e-9)
    shift = prof.bed_centre if prof.origin == "center" else 0
    area = prof.area - shift
    assert (b[0, :2] >= area.min(axis=0) + prof.clearance_mm - 1e-6).all()
    assert (b[1, :2] <= area.max(axis=0) - prof.clearance_mm + 1e-6).all()
    assert placed.volume == pytest.approx(mesh.volume, rel=1e-9)
    if prof.origin == "center":
        assert (b[0, :2] + b[1, :2]) / 2 == pytest.approx([0, 0], abs=1e-6)


def test_part_avoids_the_excluded_corner() -> None:
    prof = load_profile("bambu-x1-carbon")
    placed, pl = prepare(_cube(230), prof)  # centred, it would overlap the corner
    assert pl.fits
    lo, hi = placed.bounds
    assert lo[0] >= 18 or lo[1] >= 28  # clear of the 18 x 28 mm corner
    assert (hi[:2] <= 256 - prof.clearance_mm + 1e-6).all()


def test_too_large_for_mini_fine_on_mk4(runner, tmp_path) -> None:
    from printprep.io import write_mesh

    block = _cube(190)
    part = write_mesh(block, tmp_path / "block.stl")
    out = tmp_path / "out"
    out.mkdir()
    small = invoke(runner, "export", part, "--profile", "prusa-mini", "-o", out)
    assert small.exit_code == 3, small.output
    assert "x by 14.0 mm" in small.output and "y by 14.0 mm" in small.output and "scaled by" in small.output
    assert list(out.iterdir()) == []
    big = invoke(runner, "export", part, "--profile", "prusa-mk4", "-o", out)
    assert big.exit_code == 0, big.output
    side = json.loads((out / "block.json").read_text())
    assert side["profile"] == "prusa-mk4" and side["printable"] is True
    assert side["mass_g"] == pytest.approx(block.volume / 1000 * 1.24, rel=1e-6)
    for name in ("block.3mf", "block.stl"):
        loaded = trimesh.load(out / name, force="mesh")
        assert loaded.volume == pytest.approx(block.volume, rel=1e-5)
        np.testing.assert_allclose(loaded.bounds, side["bbox_mm"], atol=1e-3)
