"""The CLI end to end: info, mesh, alphas, validate, repair, run, report, batch; the report's content."""

from __future__ import annotations

import json
import re
import struct
import zlib

import numpy as np
import pytest
import trimesh

from printprep.io import read_cloud, read_mesh

from conftest import CLOUDS, EXAMPLE, MESHES, invoke


def png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert data[12:16] == b"IHDR"
    w, h = struct.unpack(">II", data[16:24])
    # the file is complete: last chunk is IEND with a valid CRC
    assert data[-12:-4] == b"\x00\x00\x00\x00IEND" and struct.unpack(">I", data[-4:])[0] == zlib.crc32(b"IEND")
    return w, h


def test_version_lists_libraries(runner) -> None:
    result = invoke(runner, "--version")
    assert result.exit_code == 0
    for lib in ("printprep", "numpy", "scipy", "trimesh", "manifold3d", "pymeshlab"):
        assert lib in result.output


def test_info_cloud_and_mesh(runner) -> None:
    cloud = invoke(runner, "info", CLOUDS / "pcl_car6.pcd")
    assert cloud.exit_code == 0 and "10025 distinct (10031 in the file)" in cloud.output and "6 exact duplicates" in cloud.output
    mesh = invoke(runner, "info", MESHES / "trimesh_angle_block.STL")
    assert mesh.exit_code == 0 and "STL binary" in mesh.output and "faces     704" in mesh.output


def test_info_bad_inputs_exit_4(runner, tmp_path) -> None:
    (tmp_path / "empty.stl").write_bytes(b"")
    for path in (MESHES / "assimp_invalid.off", tmp_path / "missing.xyz", tmp_path, tmp_path / "empty.stl"):
        result = invoke(runner, "info", path)
        assert result.exit_code == 4, result.output
        assert "Traceback" not in result.output and result.output.count("error:") == 1


def test_mesh_command_writes_a_printable_stl(runner, tmp_path) -> None:
    out = tmp_path / "kitten.stl"
    result = invoke(runner, "mesh", EXAMPLE, "-o", out, "--ascii", "--units", "cm")
    assert result.exit_code == 0, result.output
    assert out.read_text()[:12] == "solid kitten"
    mesh, kind = read_mesh(out)
    assert kind == "STL ascii" and mesh.to_trimesh().is_volume
    cloud = read_cloud(EXAMPLE).points
    np.testing.assert_allclose(mesh.extents, 10.0 * np.ptp(cloud, axis=0), rtol=1e-5)  # cm -> mm
    assert "alpha" in result.output and "cm" in result.output
    solid_line = next(line for line in result.output.splitlines() if line.startswith("solid "))
    assert "carved in creases" in solid_line and "flipped for a 2-manifold" in solid_line  # what the solid rules did


def test_mesh_paper_rule_is_written_but_flagged(runner, tmp_path) -> None:
    out = tmp_path / "crust.stl"
    result = invoke(runner, "mesh", EXAMPLE, "-o", out, "--alpha", "median")
    assert result.exit_code == 3 and out.exists()
    assert "not printable" in result.output


def test_mesh_alpha_out_of_range(runner, tmp_path) -> None:
    result = invoke(runner, "mesh", EXAMPLE, "-o", tmp_path / "x.stl", "--alpha", "1e6")
    assert result.exit_code == 4 and "outside the spectrum [" in result.output
    assert not (tmp_path / "x.stl").exists()


def test_alphas_table_and_preview(runner, tmp_path) -> None:
    sheet = tmp_path / "sheet.png"
    result = invoke(runner, "alphas", CLOUDS / "pcl_bunny.pcd", "--preview", sheet)
    assert result.exit_code == 0, result.output
    for rule in ("auto", "median", "all-points", "one-region", "q0.9"):
        assert rule in result.output
    w, h = png_size(sheet.read_bytes())
    assert w > 1000 and h > 400


def test_validate_json_schema(runner) -> None:
    result = invoke(runner, "validate", MESHES / "trimesh_teapot.stl", "--json")
    assert result.exit_code == 3
    doc = json.loads(result.output[result.output.index("{"): result.output.rindex("}") + 1])
    assert doc["schema"] == "printprep.validation/2" and doc["printable"] is False
    assert set(doc["failed"]) >= {"boundary_edges", "non_manifold_vertices", "self_intersections"}
    ok = invoke(runner, "validate", MESHES / "trimesh_20mm-xyz-cube.stl", "--profile", "prusa-mini")
    assert ok.exit_code == 0 and "verdict   printable" in ok.output.splitlines()


def test_repair_never_touches_the_input(runner, tmp_path) -> None:
    src = MESHES / "admesh_block_fill-holes-bad.stl"
    before = src.read_bytes()
    out = tmp_path / "fixed.stl"
    result = invoke(runner, "repair", src, "-o", out)
    assert result.exit_code == 0, result.output
    assert src.read_bytes() == before
    assert read_mesh(out)[0].to_trimesh().is_volume
    same = invoke(runner, "repair", src, "-o", src)
    assert same.exit_code == 4 and "input" in same.output and src.read_bytes() == before


@pytest.fixture(scope="module")
def kitten_run(tmp_path_factory):
    from typer.testing import CliRunner

    out = tmp_path_factory.mktemp("run")
    result = invoke(CliRunner(), "run", EXAMPLE, "--scale", "60", "--profile", "prusa-mk4", "-o", out)
    return result, out


def test_run_writes_print_files_and_report(kitten_run) -> None:
    result, out = kitten_run
    assert result.exit_code == 0, result.output
    names = {p.name for p in out.iterdir()}
    assert {"kitten.3mf", "kitten.stl", "kitten.json", "kitten.report.html", "kitten.report.json"} <= names
    assert "verdict   printable" in result.output


def test_report_numbers_match_independent_computation(kitten_run) -> None:
    _, out = kitten_run
    rep = json.loads((out / "kitten.report.json").read_text())
    assert rep["schema"] == "printprep.report/1"
    tm = trimesh.load(out / "kitten.stl", force="mesh")
    tm.merge_vertices()
    g = rep["geometry"]
    assert g["volume_mm3"] == pytest.approx(tm.volume, rel=1e-6)
    assert g["area_mm2"] == pytest.approx(tm.area, rel=1e-6)
    np.testing.assert_allclose([g["bbox_min_mm"], g["bbox_max_mm"]], tm.bounds, rtol=1e-6, atol=1e-4)
    assert g["volume_cm3"] == pytest.approx(g["volume_mm3"] / 1000)
    assert g["bbox_min_mm"][2] == pytest.approx(0, abs=1e-4)
    p = rep["printability"]
    assert p["mass_g"] == pytest.approx(g["volume_mm3"] / 1000 * 1.24, rel=1e-9)
    assert p["filament_length_m"] == pytest.approx(g["volume_mm3"] / (np.pi * 0.875**2) / 1000, rel=1e-9)
    f = rep["fidelity"]  # recomputed here from the written STL and the cloud moved by the sidecar's transform
    from trimesh.proximity import closest_point

    from printprep.io import read_cloud

    side = json.loads((out / "kitten.json").read_text())
    t = np.asarray(side["transform"])
    pts = read_cloud(EXAMPLE).points * 60 @ t[:3, :3].T + t[:3, 3]
    _, dist, _ = closest_point(tm, pts)
    assert f["points_used"] == 5210
    assert f["mean_mm"] == pytest.approx(dist.mean(), abs=1e-4)
    assert f["max_mm"] == pytest.approx(dist.max(), abs=1e-4)
    assert f["p95_mm"] == pytest.approx(np.percentile(dist, 95), abs=1e-4)
    assert f["share_within"] == pytest.approx((dist <= f["tolerance_mm"]).mean(), abs=2e-3)
    assert rep["meshing"]["rule"] == "auto" and rep["verdict"]["printable"] is True


def test_report_pictures_and_self_contained_html(kitten_run) -> None:
    import base64

    _, out = kitten_run
    html = (out / "kitten.report.html").read_text()
    assert not re.search(r"(src|href)\s*=\s*['\"](?!data:)", html), "external reference"
    # the only address in the page is the XHTML namespace three.js names in createElementNS (an identifier, never
    # fetched); test_view checks in a real browser that the page loads nothing
    assert set(re.findall(r"https?://[^\s\"'<>)]*", html)) <= {"http://www.w3.org/1999/xhtml"}
    pngs = re.findall(r"data:image/png;base64,([A-Za-z0-9+/=]+)", html)
    assert len(pngs) == 4  # views, overhang, thickness, deviation
    for data in pngs:
        assert png_size(base64.b64decode(data)) == (1400, 380)


def test_batch_one_bad_file_does_not_stop_the_others(runner, tmp_path) -> None:
    folder = tmp_path / "in"
    folder.mkdir()
    for name in ("trimesh_20mm-xyz-cube.stl", "assimp_invalid.off"):
        (folder / name).write_bytes((MESHES / name).read_bytes())
    (folder / "kitten.xyz").write_bytes(EXAMPLE.read_bytes())
    out = tmp_path / "out"
    result = invoke(runner, "batch", folder, "--profile", "generic-fff", "-o", out, "--jobs", "2", "--no-pictures")
    assert result.exit_code == 0, result.output
    csv = (out / "summary.csv").read_text().splitlines()
    assert len(csv) == 4
    rows = {line.split(",")[0]: line for line in csv[1:]}
    assert ",printable," in rows["trimesh_20mm-xyz-cube.stl"]
    assert ",failed," in rows["assimp_invalid.off"]
    html = (out / "summary.html").read_text()
    assert html.count("<tr>") == 4 and "assimp_invalid.off" in html and (out / "trimesh_20mm-xyz-cube" / "trimesh_20mm-xyz-cube.stl").exists()


@pytest.mark.parametrize(
    "name, repaired, analyses",
    [
        ("c3d_spot.obj", False, 1),  # clean: measured once, while PyMeshLab validated
        ("trimesh_box.STL", True, 2),  # a solid to manifold3d, but overlapping shells: measured again after repair
        ("admesh_block_fill-holes-bad.stl", True, 1),  # not a solid: measured only after repair
    ],
)
def test_report_analyses_are_of_the_mesh_that_is_written(tmp_path, monkeypatch, name: str, repaired: bool, analyses: int) -> None:
    """The analyses made while PyMeshLab validates are used only when no repair changed the mesh."""
    import printprep.report as report
    from printprep.pipeline import Job, run_job
    from printprep.profiles import load_profile

    seen = []
    real = report.analyse_part

    def recording(mesh, *args, **kwargs):
        seen.append(mesh)
        return real(mesh, *args, **kwargs)

    monkeypatch.setattr(report, "analyse_part", recording)
    result = run_job(Job(input=MESHES / name, profile=load_profile("generic-fff"), out_dir=tmp_path, pictures=False))
    assert (result.repair is not None) == repaired
    assert seen[-1] is result.mesh  # the report measured the placed mesh that was written
    assert len(seen) == analyses
    doc = json.loads((tmp_path / f"{(MESHES / name).stem}.report.json").read_text())
    assert doc["geometry"]["volume_mm3"] == pytest.approx(result.mesh.volume, rel=1e-6)


@pytest.mark.parametrize("name", ["trimesh_20mm-xyz-cube.stl", "c3d_spot.obj"])
def test_wall_rays_in_pieces_find_the_same_first_hit(name: str) -> None:
    """Casting each ray in growing pieces gives the first hit of one long segment."""
    from printprep.analysis.thickness import _first_hits, thickness

    mesh, _ = read_mesh(MESHES / name)
    solid, _ = mesh.to_manifold()
    tm = mesh.to_trimesh()
    pts, face_idx = trimesh.sample.sample_surface(tm, 300, seed=2)
    normals = tm.face_normals[face_idx]
    origins = pts - normals * 1e-3 * tm.scale
    reach = 2.0 * tm.scale
    whole = np.full(len(pts), np.nan)
    for i, (o, n) in enumerate(zip(origins, normals, strict=True)):
        hits = solid.ray_cast(o.tolist(), (o - n * reach).tolist())
        if hits:
            whole[i] = hits[0].distance * reach
    pieces = _first_hits(solid, origins, -normals, reach, first=0.002 * reach)
    np.testing.assert_allclose(pieces, whole, rtol=1e-5, atol=1e-6 * reach)
    if name.startswith("trimesh_20mm"):
        walls = thickness(mesh, min_wall_mm=0.8)
        assert walls["median_mm"] == pytest.approx(20.0, abs=0.1)


def test_deviation_in_a_child_equals_in_process(monkeypatch) -> None:
    """Large meshes measure their deviation in a forked child: the same numbers."""
    import printprep.report as report
    from printprep.profiles import load_profile

    mesh, _ = read_mesh(MESHES / "c3d_spot.obj")
    points = trimesh.sample.sample_surface(mesh.to_trimesh(), 3000, seed=3)[0] + 0.001
    profile = load_profile("generic-fff")
    monkeypatch.setattr(report, "FORK_DEVIATION_FACES", 10**9)
    here = report.analyse_part(mesh, profile, points, walls=False).dev
    monkeypatch.setattr(report, "FORK_DEVIATION_FACES", 0)
    forked = report.analyse_part(mesh, profile, points, walls=False).dev
    assert here is not None and forked is not None
    np.testing.assert_array_equal(here["distance_mm"], forked["distance_mm"])
    assert here["max_mm"] == forked["max_mm"] > 0


def test_deviation_ignores_vertices_no_face_uses() -> None:
    """A stray vertex is not surface: a scan point on it is as far from the mesh as the faces are."""
    from printprep.analysis.deviation import point_mesh_distance
    from printprep.mesh import Mesh

    box = trimesh.creation.box(extents=(10, 10, 10))
    stray = np.vstack([box.vertices, [[20.0, 0.0, 0.0]]])
    mesh = Mesh(stray, np.asarray(box.faces), "box")
    d = point_mesh_distance(mesh, np.array([[20.0, 0.0, 0.0], [5.0, 1.0, 1.0]]))
    np.testing.assert_allclose(d, [15.0, 0.0], atol=1e-12)


def test_deviation_of_no_points_is_empty() -> None:
    from printprep.analysis.deviation import point_mesh_distance
    from printprep.mesh import Mesh

    box = trimesh.creation.box(extents=(10, 10, 10))
    d = point_mesh_distance(Mesh(box.vertices, np.asarray(box.faces), "box"), np.zeros((0, 3)))
    assert d.shape == (0,)


def test_the_deviation_from_the_scan_is_exact() -> None:
    """The report's deviation: each point's exact distance to the surface (trimesh's closest point agrees), and a
    mesh whose coordinates libigl must not see is measured by the numpy path instead of failing the report."""
    from trimesh.proximity import closest_point

    from printprep.analysis.deviation import deviation, point_mesh_distance
    from printprep.mesh import Mesh

    sphere = trimesh.creation.icosphere(subdivisions=3, radius=10.0)
    mesh = Mesh(np.asarray(sphere.vertices), np.asarray(sphere.faces), "sphere")
    points = np.random.default_rng(0).normal(size=(500, 3)) * 6.0
    dev = deviation(mesh, points, tolerance_mm=0.5)
    np.testing.assert_allclose(dev["distance_mm"], closest_point(sphere, points)[1], atol=1e-9)
    assert dev["points_used"] == 500 and dev["max_mm"] == pytest.approx(dev["distance_mm"].max())
    far = Mesh(mesh.vertices * 1e15, mesh.faces, "far")  # beyond the coordinate limit (1e15)
    np.testing.assert_allclose(deviation(far, points * 1e15, tolerance_mm=0.5)["distance_mm"], point_mesh_distance(far, points * 1e15))


def test_the_figures_drawn_in_two_processes_are_the_ones_one_draws(monkeypatch) -> None:
    """``render_figures`` draws half of the views and colours half of the figures in forked children: the same PNGs,
    in the order asked, as one process drawing each figure alone; and where the children fail, this process draws."""
    from printprep.errors import BackendError
    from printprep.mesh import Mesh
    from printprep.profiles import load_profile
    from printprep.report import pictures

    sphere = trimesh.creation.icosphere(subdivisions=5, radius=20.0)  # 20,480 faces
    mesh = Mesh(np.asarray(sphere.vertices), np.asarray(sphere.faces), "sphere")
    assert len(mesh.faces) > pictures.SPLIT_FACES
    values = np.linspace(0.0, 1.0, len(mesh.faces))
    figures = {"views": {"title": "a sphere"}, "overhang": {"face_values": values, "cmap": "coolwarm", "vmin": 0, "vmax": 1},
               "thickness": {"face_values": values[::-1].copy(), "cmap": "RdYlGn"}}
    profile = load_profile("generic-fff")
    one = {name: pictures._Drawing(mesh, profile, tuple(pictures.VIEWS), pictures.FIGURE_PX).figure(**options) for name, options in figures.items()}
    two = pictures.render_figures(mesh, profile, figures)
    assert list(two) == list(figures) and two == one and len(set(one.values())) == 3

    class Failing:
        def __init__(self, *args: object, **kwargs: object) -> None:
            pass

        def result(self) -> object:
            raise BackendError("drawing the pictures crashed inside matplotlib (signal SIGKILL)")

    monkeypatch.setattr(pictures.backend, "Pending", Failing)
    assert pictures.render_figures(mesh, profile, figures) == one


def test_each_pixel_of_a_view_shows_the_face_in_front() -> None:
    """The drawing the figures are coloured from: seen from the top, the middle of a sphere is the face at its top
    pole, every face drawn faces the viewer, and the corners outside the sphere show none."""
    from printprep.mesh import Mesh, face_normals
    from printprep.report import pictures

    sphere = trimesh.creation.icosphere(subdivisions=4, radius=20.0)
    mesh = Mesh(np.asarray(sphere.vertices), np.asarray(sphere.faces), "sphere")
    drawing = pictures._Drawing(mesh, None, ("top",), (400, 400), bar_place=False)
    numbers, shade = drawing.draw(("top",))["top"]
    assert numbers.shape[0] > 100 and numbers.shape[1] > 100
    drawn = np.unique(numbers[numbers >= 0])
    assert len(drawn) > 0.4 * len(mesh.faces)  # about the upper half, all of it seen
    assert (face_normals(mesh.vertices, mesh.faces)[drawn, 2] > 0).all()
    middle = numbers[numbers.shape[0] // 2, numbers.shape[1] // 2]
    centroids = mesh.vertices[mesh.faces].mean(axis=1)
    pole = np.argmax(centroids[:, 2])
    assert np.linalg.norm(centroids[middle, :2] - centroids[pole, :2]) < 2.0  # within a face or two of the pole (faces 1.5 mm)
    assert (numbers[[0, 0, -1, -1], [0, -1, 0, -1]] == -1).all()
    assert shade[pole] > 0.99
