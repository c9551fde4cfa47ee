"""Partial scans: an unscanned base is sealed by a minimum cut (mca/seal.py), and a solid that does not
keep to the scan fails the verdict's scan_fidelity check. Scored against the true solid cut flat at the
lowest scanned point (what an ideal flat seal holds)."""

from __future__ import annotations

import manifold3d
import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from printprep.analysis.deviation import point_mesh_distance
from printprep.io import read_cloud, read_mesh
from printprep.mca import MCAResult, mesh_cloud
from printprep.validate import scan_check, validate

from conftest import CLOUDS, MESHES, invoke
from shapes import dovetail_block, pipe


def _base_unscanned(tm: trimesh.Trimesh, up: int, n: int, *, drop: float = 0.08, noise: float = 0.0, seed: int = 1) -> np.ndarray:
    pts, _ = trimesh.sample.sample_surface(tm, n, seed=seed)
    if noise:
        pts = pts + np.random.default_rng(seed + 1).normal(scale=noise * tm.scale, size=pts.shape)
    return pts[pts[:, up] > np.quantile(pts[:, up], drop)]


def _cut_flat(tm: trimesh.Trimesh, up: int, level: float) -> float:
    truth = manifold3d.Manifold(manifold3d.Mesh(vert_properties=np.asarray(tm.vertices, np.float32), tri_verts=np.asarray(tm.faces, np.uint32)))
    normal = [0.0, 0.0, 0.0]
    normal[up] = 1.0
    return float(truth.trim_by_plane(normal, level).volume())


def _check_sealed(tm: trimesh.Trimesh, up: int, pts: np.ndarray) -> MCAResult:
    """The partial-scan bars on ``pts`` meshed by default, sealed by the cut; returns the result."""
    res = _check_closed(tm, up, pts)
    assert res.stats.get("sealed_by_cut"), res.stats
    return res


def _check_closed(tm: trimesh.Trimesh, up: int, pts: np.ndarray, *, whole: bool = True) -> MCAResult:
    """The partial-scan bars on ``pts`` meshed by default (sealed or carved); returns the result. ``whole``: the
    missing part holds under 5% of the solid, so the bar on the whole volume applies too."""
    res = mesh_cloud(pts)
    val = validate(res.mesh)
    assert val.printable and val.metrics["shells"] == 1, [c.detail for c in val.failed]
    assert res.mesh.to_manifold()[1] == "NoError"
    assert scan_check(res.stats["fidelity"]).passed
    assert res.mesh.volume == pytest.approx(_cut_flat(tm, up, float(pts[:, up].min())), rel=0.03)
    if whole:  # (the missing 8% of the samples hold under 5% of the volume)
        assert 0.95 * tm.volume <= res.mesh.volume <= 1.02 * tm.volume
    diag = tm.scale
    assert point_mesh_distance(res.mesh, pts).max() < 0.005 * diag
    sample, _ = trimesh.sample.sample_surface(res.mesh.to_trimesh(), 20000, seed=3)
    _, to_truth, _ = trimesh.proximity.closest_point(tm, sample)
    assert np.quantile(to_truth, 0.9) < 0.003 * diag
    return res


@pytest.mark.parametrize("noise", [0.0, 0.0002])
def test_spot_with_its_base_unscanned_is_sealed(noise: float) -> None:
    tm = read_mesh(MESHES / "c3d_spot.obj")[0].to_trimesh()
    _check_sealed(tm, 1, _base_unscanned(tm, 1, 20_000, noise=noise))


def test_a_torus_lying_flat_with_its_base_unscanned_is_sealed() -> None:
    """A shape the sealing was not tuned on, and of another kind (genus 1)."""
    tm = trimesh.creation.torus(40.0, 14.0, major_sections=128, minor_sections=64)
    _check_sealed(tm, 2, _base_unscanned(tm, 2, 20_000, drop=0.06))


def test_the_normals_of_a_part_with_undercuts_are_turned_out_across_its_sharp_edges() -> None:
    """The cut's votes need outward normals. Taking each sign from one neighbour along a spanning tree turned
    whole faces inward past the dovetails' acute edges: 11.5% of the normals, the sealed part two shells with
    its surface 1.3% of the diagonal off at the 90th percentile. The cut trims the tips of the 45-degree knife
    edges, and the 2-manifold repair parted them from the part as small regions: they are joined back, not
    dropped with their points (measured with centroid relations: the farthest point 1.15% of the diagonal off
    when dropped, 0.72% joined; 0.43% with the circumcentres now used)."""
    from printprep.mca.algorithm import analyse
    from printprep.mca.seal import oriented_normals

    tm = dovetail_block()
    pts = _base_unscanned(tm, 2, 20_000)
    normals = oriented_normals(analyse(pts).tri)
    _, _, face = trimesh.proximity.closest_point(tm, pts)
    assert np.mean(np.einsum("ij,ij->i", normals, tm.face_normals[face]) < 0) < 0.03
    res = mesh_cloud(pts)
    assert res.stats.get("sealed_by_cut"), res.stats
    assert res.stats.get("regions_rejoined") and res.stats["regions_dropped"] == 0, res.stats
    val = validate(res.mesh)
    assert val.printable and val.metrics["shells"] == 1, [c.detail for c in val.failed]
    assert res.mesh.volume == pytest.approx(_cut_flat(tm, 2, float(pts[:, 2].min())), rel=0.03)
    assert point_mesh_distance(res.mesh, pts).max() < 0.008 * tm.scale
    sample, _ = trimesh.sample.sample_surface(res.mesh.to_trimesh(), 20000, seed=3)
    _, to_truth, _ = trimesh.proximity.closest_point(tm, sample)
    assert np.quantile(to_truth, 0.9) < 0.003 * tm.scale


def test_the_samples_in_the_corners_of_acute_notches_are_dug_out() -> None:
    """The slots' floors meet their undercuts at 45 degrees, and the alpha solid fills each corner where it is
    narrower than a few spacings: with noise, the samples there lay up to 1.17% of the diagonal under the surface
    before they were dug out (0.24% now)."""
    tm = dovetail_block()
    _check_sealed(tm, 2, _base_unscanned(tm, 2, 20_000, noise=0.0002))


def test_the_samples_under_a_notch_filled_to_the_surface_are_reached_by_tunnels(monkeypatch) -> None:
    """At 46k noisy points the dovetails' corners are filled by tetrahedra whose vertices all lie on the surface,
    which no tent of uncover removes: 337 points were up to 1.23% of the diagonal under the surface. Tunnels
    from each to the outside, repaired, reach them, and push no surface into the part: the 99th percentile of
    its distance to the truth is no worse than without them (tunnels through the part's large inner tetrahedra
    once made it 3.4%). (This cloud is dense enough to be carved.)"""
    from printprep.mca import algorithm

    tm = dovetail_block()
    pts = _base_unscanned(tm, 2, 50_000, noise=0.0002)
    res = _check_closed(tm, 2, pts)
    assert res.stats.get("simplices_tunnelled", 0) > 0, res.stats

    def p99(mesh) -> float:
        sample, _ = trimesh.sample.sample_surface(mesh.to_trimesh(), 50_000, seed=3)
        return float(np.quantile(trimesh.proximity.closest_point(tm, sample)[1], 0.99))

    with_tunnels = p99(res.mesh)
    assert "sealed_by_cut" not in res.stats  # carved and tunnelled: compared with the carved solid untunnelled
    monkeypatch.setattr(algorithm, "_tunnel", lambda *args: None)
    without = mesh_cloud(pts, seal=False)  # (untunnelled, its points off would have the cut tried: another solid)
    assert point_mesh_distance(without.mesh, pts).max() > 0.005 * tm.scale  # what the tunnels are for
    assert with_tunnels <= p99(without.mesh) * 1.05


def test_a_sample_buried_in_a_slots_acute_corner_under_the_cut_is_tunnelled_to() -> None:
    """The lowest 5% unscanned, 19k noisy points: the cut's solid buried one sample in a slot's acute floor
    corner, 0.715% of the diagonal deep. Its tunnel's second round opens the notch's air, whose faces lie 3.2
    spacings from every sample, and the round was undone as if it had opened the part's inside; removing the
    sample's whole star opened that, 25 spacings deep."""
    tm = dovetail_block()
    stats = _check_sealed(tm, 2, _base_unscanned(tm, 2, 20_000, drop=0.05, noise=0.0002)).stats
    assert stats.get("simplices_tunnelled", 0) > 0, stats


def test_the_flaps_the_cut_parts_from_the_rim_of_an_opening_are_joined_back() -> None:
    """The angle block, noisy, its base unscanned: the sealed solid's repair parted flaps of a few tetrahedra
    from the rim, 3-5 spacings from the part, and dropping them left 6 scanned points up to 1.15% of the
    diagonal off (0.20% joined)."""
    tm = read_mesh(MESHES / "trimesh_angle_block.STL")[0].to_trimesh()
    stats = _check_sealed(tm, 2, _base_unscanned(tm, 2, 50_000, noise=0.0002)).stats
    assert stats.get("regions_rejoined", 0) > 0, stats


def test_a_thin_wall_notched_at_its_unscanned_rim_by_carving_is_sealed_by_the_cut() -> None:
    """A pipe with a 1.2 mm wall, its base unscanned, noisy: the alpha closes the rim, so the solid is carved,
    and carving notches the wall's rim: 17 of 92k points up to 1.19% of the diagonal off, too few for the
    verdict's share to refuse. Any point off has the cut tried, and its solid, with none off, stands. (The
    missing base holds 8% of the pipe.)"""
    tm = pipe()
    res = _check_closed(tm, 2, _base_unscanned(tm, 2, 100_000, noise=0.0002), whole=False)
    assert res.stats.get("sealed_after_carving") and res.stats["fidelity"]["points_off"] == 0, res.stats


def test_a_mug_with_its_bottom_unscanned_keeps_its_floor() -> None:
    """Carving seals this cloud within a few spacings but leaks under the floor (the scanned points of
    the floor come off the surface): the verdict's fidelity check catches it and the cut seals it."""
    body = manifold3d.Manifold.cylinder(60.0, 30.0, 30.0, 96)
    bore = manifold3d.Manifold.cylinder(60.0, 25.0, 25.0, 96).translate([0, 0, 6.0])
    out = (body - bore).to_mesh()
    tm = trimesh.Trimesh(np.asarray(out.vert_properties)[:, :3], np.asarray(out.tri_verts), process=False)
    pts = _base_unscanned(tm, 2, 20_000)
    carved = mesh_cloud(pts, seal=False)
    assert not scan_check(carved.stats["fidelity"]).passed  # the carved solid lost the floor
    res = mesh_cloud(pts)
    assert res.stats.get("sealed_after_carving")
    _check_sealed(tm, 2, pts)


def test_closed_clouds_are_carved_as_before(spot_20k) -> None:
    pts, _ = spot_20k
    res = mesh_cloud(pts)
    assert "sealed_by_cut" not in res.stats and "sealed_after_carving" not in res.stats
    fid = res.stats["fidelity"]
    assert scan_check(fid).passed and fid["unscanned_share"] < 0.01


def test_a_blob_over_a_partial_scan_is_not_printable() -> None:
    """The solid carving gives an unsealed-base Spot (a hull over the legs) buries its points."""
    tm = read_mesh(MESHES / "c3d_spot.obj")[0].to_trimesh()
    blob = mesh_cloud(_base_unscanned(tm, 1, 20_000), seal=False)
    check = scan_check(blob.stats["fidelity"])
    assert not check.passed and check.count > 0.05 * blob.stats["fidelity"]["points"]


@pytest.mark.slow
def test_the_open3d_bunny_gets_a_closed_base(runner, tmp_path) -> None:
    """A real scan (Open3D's bunnyData.pts, 30k points) whose base was never scanned: it sealed only at
    72 spacings, and carving made a blob over the ears and belly (every point within 16% of the diagonal)."""
    path = CLOUDS / "open3d_bunnyData.pts"
    pts = read_cloud(path).points
    res = mesh_cloud(pts)
    assert res.stats.get("sealed_by_cut")
    val = validate(res.mesh)
    assert val.printable and val.metrics["shells"] == 1
    diag = float(np.linalg.norm(np.ptp(pts, axis=0)))
    assert point_mesh_distance(res.mesh, pts).max() < 0.005 * diag
    assert 0.02 < res.stats["fidelity"]["unscanned_share"] < 0.3  # the base cap, and nothing like a hull
    out = tmp_path / "bunny.stl"
    result = invoke(runner, "mesh", path, "--units", "m", "-o", out)
    assert result.exit_code == 0, result.output
    assert "sealed by a minimum cut" in result.output and "printable yes" in result.output


def _one_view(tm: trimesh.Trimesh, n: int, direction: np.ndarray, seed: int = 1) -> np.ndarray:
    """The samples a camera far along ``direction`` sees: facing it, and the first hit of its ray."""
    pts, face = trimesh.sample.sample_surface(tm, n, seed=seed)
    facing = tm.face_normals[face] @ direction > 0.05
    pts, face = pts[facing], face[facing]
    origins = pts + direction * 10 * tm.scale
    first = tm.ray.intersects_first(origins, np.tile(-direction, (len(pts), 1)))
    return pts[first == face]


@pytest.mark.parametrize("shape", ["spot from the side", "torus from 45 degrees"])
def test_a_one_view_scan_is_refused_without_base_and_closed_with_it(runner, tmp_path, shape: str) -> None:
    if shape.startswith("spot"):
        tm, direction = read_mesh(MESHES / "c3d_spot.obj")[0].to_trimesh(), np.array([1.0, 0.0, 0.0])
    else:
        tm, direction = trimesh.creation.torus(40.0, 14.0, major_sections=128, minor_sections=64), np.array([0.0, 1.0, 1.0]) / np.sqrt(2)
    pts = _one_view(tm, 30_000, direction)
    cloud = tmp_path / "view.xyz"
    np.savetxt(cloud, pts)
    out = tmp_path / "view.stl"
    result = invoke(runner, "mesh", cloud, "-o", out)
    assert result.exit_code == 3 and "one side" in result.output and "--base" in result.output
    assert not out.exists()
    result = invoke(runner, "mesh", cloud, "-o", out, "--base")
    assert result.exit_code == 0, result.output
    part = read_mesh(out)[0]
    val = validate(part)
    assert val.printable and val.metrics["shells"] == 1
    assert point_mesh_distance(part, pts).max() < 0.005 * tm.scale


def _holds_the_scan(written, cloud, factor: float):
    """(the part read back, the scan's points in mm, its diagonal), asserting that the part is one printable
    shell manifold3d takes and that every scanned point lies within 0.5% of the diagonal of it."""
    part = read_mesh(written)[0]
    val = validate(part)
    assert val.printable and val.metrics["shells"] == 1, [c.detail for c in val.failed]
    assert part.to_manifold()[1] == "NoError"
    pts = read_cloud(cloud).points * factor
    diag = float(np.linalg.norm(np.ptp(pts, axis=0)))
    assert point_mesh_distance(part, pts).max() < 0.005 * diag
    return part, pts, diag


@pytest.mark.parametrize(("name", "units"), [("cgal_b9_training.ply", "mm"), ("pcl_milk.pcd", "m")])
def test_a_real_one_view_scan_becomes_a_relief_with_a_flat_back(runner, tmp_path, name: str, units: str) -> None:
    """Real scans from one side (CGAL's b9, PCL's milk carton, whose minimum-cut closure was a lid across the
    carton burying 10k of its points): with --base, one printable shell through every scanned point, whose
    faces beside the scanned sheet are walls along the view and one flat back behind the deepest point."""
    cloud = CLOUDS / name
    out = tmp_path / "relief.stl"
    result = invoke(runner, "mesh", cloud, "-o", out, "--units", units, "--base")
    assert result.exit_code == 0, result.output
    assert "printable yes" in result.output and "relief    seen along" in result.output
    part, pts, diag = _holds_the_scan(out, cloud, 1000.0 if units == "m" else 1.0)
    line = next(x for x in result.output.splitlines() if x.startswith("relief"))
    view = np.array([float(c) for c in line.split("(")[1].split(")")[0].split(",")])
    tm = part.to_trimesh()
    facing = tm.face_normals @ view
    height = tm.vertices @ view
    deepest = float((pts @ view).min())
    back = (height[tm.faces] < deepest - 0.5).all(axis=1)
    assert np.ptp(height[np.unique(tm.faces[back])]) < 1e-3 * diag  # flat (every vertex moved up to 1e-6 of the diagonal, a few up to 1e-4)
    assert height[tm.faces[back]].max() == pytest.approx(deepest - 1.0, abs=1e-3 * diag)  # 1 mm behind the deepest point
    scanned = np.unique(cKDTree(tm.vertices).query(pts)[1])
    sheet = np.isin(tm.faces, scanned).all(axis=1)
    assert (facing[sheet] > 0).all()  # a height field along the view
    footprint = float((tm.area_faces[sheet] * facing[sheet]).sum())
    assert float(-(tm.area_faces[back] * facing[back]).sum()) == pytest.approx(footprint, rel=1e-3)  # the back spans the sheet's footprint
    walls = ~sheet & ~back
    assert float((tm.area_faces[walls] * np.abs(facing[walls])).sum()) < 1e-3 * footprint  # the rest are walls along the view


def test_a_view_from_above_is_a_relief_through_every_point() -> None:
    """Spot seen from above at an angle: the view whose closure by the minimum cut buried 481-874 points;
    the relief holds every one, is printable, its sheet is a height field (no face of it turns away), seen
    along the camera's direction, so it has no fins thinner than its back."""
    from printprep.mca.one_view import make_relief

    tm = read_mesh(MESHES / "c3d_spot.obj")[0].to_trimesh()
    tm.apply_scale(100.0 / tm.extents.max())
    direction = np.array([0.3, 1.0, 0.2]) / np.linalg.norm([0.3, 1.0, 0.2])
    pts = _one_view(tm, 40_000, direction)
    pts = pts + np.random.default_rng(5).normal(0, 0.0002 * tm.scale, pts.shape)
    res = mesh_cloud(pts)
    assert res.stats["one_view"]
    out = make_relief(res, pts, 1.0)
    val = validate(out.mesh)
    assert val.printable and val.metrics["shells"] == 1, [c.detail for c in val.failed]
    assert point_mesh_distance(out.mesh, pts).max() < 0.005 * tm.scale
    made = out.stats["relief"]
    view = np.array(made["direction"])
    assert view @ direction > 0.99  # the camera's direction, found from the scan (the rim's normal is 12 degrees off)
    from printprep.analysis.thickness import thickness
    from printprep.mca.one_view import relief, view_directions

    rim, _ = view_directions(res.mesh, res.spacing)
    along_rim, _ = relief(pts, rim, res.spacing, 1.0, unflag=False)
    fins = thickness(along_rim, min_wall_mm=1.0, samples=4000)["share_thin"]
    assert made["thin_share"] < 0.3 * fins  # the fins where the camera grazed the surface, seen along the rim's normal
    v, f = out.mesh.vertices, out.mesh.faces[: made["sheet_faces"]]
    assert (np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]) @ view > 0).all()
    assert scan_check(out.stats["fidelity"]).passed and out.stats["fidelity"]["unscanned_share"] > 0.3


def _view_cloud(shape: str) -> tuple[trimesh.Trimesh, np.ndarray, np.ndarray]:
    """(true mesh, the cloud a camera along the direction sees, the direction)."""
    if shape.startswith("spot"):
        tm = read_mesh(MESHES / "c3d_spot.obj")[0].to_trimesh()
        tm.apply_scale(100.0 / tm.extents.max())  # a 100 mm part, so that 2 mm is a shell
        direction = np.array([0.3, 1.0, 0.2]) / np.linalg.norm([0.3, 1.0, 0.2]) if "above" in shape else np.array([1.0, 0.0, 0.0])
    else:
        tm = trimesh.creation.torus(40.0, 14.0, major_sections=128, minor_sections=64)
        direction = np.array([0.0, 1.0, 1.0]) / np.sqrt(2)
    return tm, _one_view(tm, 40_000, direction), direction


@pytest.mark.parametrize("shape", ["spot from the side", "spot from above", "torus from 45 degrees"])
def test_a_one_view_scan_becomes_a_shell_as_thick_as_asked(runner, tmp_path, shape: str) -> None:
    """--shell 2: one watertight printable shell whose outer surface holds every scanned point, 2 mm thick:
    measured here apart from printprep's own figure, as the distance from the points on its inner surface to
    the true surface the camera saw. Spot from above is a view whose minimum-cut solid is a lid across its
    concavities (the shell cut from it buried 481 scanned points): the shell is cut from its relief."""
    tm, pts, direction = _view_cloud(shape)
    cloud = tmp_path / "view.xyz"
    np.savetxt(cloud, pts)
    out = tmp_path / "shell.stl"
    result = invoke(runner, "mesh", cloud, "-o", out, "--shell", "2")
    assert result.exit_code == 0, result.output
    assert "printable yes" in result.output and "shell     2 mm" in result.output
    part = read_mesh(out)[0]
    val = validate(part)
    assert val.printable and val.metrics["shells"] == 1
    solid, status = part.to_manifold()
    assert status == "NoError" and solid.volume() > 0
    diag = float(np.linalg.norm(np.ptp(pts, axis=0)))
    assert point_mesh_distance(part, pts).max() < 0.005 * diag
    samples, _ = trimesh.sample.sample_surface(part.to_trimesh(), 40_000, seed=3)
    depth, _ = cKDTree(pts).query(samples)
    inner = samples[depth > 1.0]  # the outer surface is the scanned sheet (about a spacing from a point); the inner lies at 2 mm
    assert len(inner) > 0.2 * len(samples)
    seen = tm.submesh([np.flatnonzero(tm.face_normals @ direction > 0)], append=True)
    closest, inner, _ = trimesh.proximity.closest_point(seen, inner)
    if "above" in shape:  # behind a depth jump the sheet bridges, the inner surface follows the bridge: measured where the truth was scanned
        inner = inner[cKDTree(pts).query(closest)[0] < 1.0]
    assert abs(np.median(inner) - 2.0) < 0.05 * 2.0
    assert np.percentile(inner, 95) < 1.05 * 2.0
    assert part.volume < 0.5 * tm.volume  # a shell, not the solid closed across the opening


def test_a_real_one_view_scan_becomes_a_shell_behind_every_point(runner, tmp_path) -> None:
    """PCL's milk carton (metres), a real scan from one side whose minimum-cut solid buries 10k of its 13.7k
    points: --shell 2 gives one printable shell through every scanned point, cut from the scan's relief,
    2 mm thick (measured here: its inner surface, the faces no scanned point is near, lies 2 mm from them)."""
    cloud = CLOUDS / "pcl_milk.pcd"
    out = tmp_path / "shell.stl"
    result = invoke(runner, "mesh", cloud, "-o", out, "--units", "m", "--shell", "2")
    assert result.exit_code == 0, result.output
    assert "printable yes" in result.output and "cut from the scan's relief seen along" in result.output
    part, pts, _ = _holds_the_scan(out, cloud, 1000.0)
    from printprep.mca.offset import surface_distance
    from printprep.mesh import Mesh

    on_point = cKDTree(pts).query(part.vertices)[0] < 1e-3
    outer = Mesh(part.vertices, part.faces[on_point[part.faces].all(axis=1)])  # the sheet through the scanned points
    samples, _ = trimesh.sample.sample_surface(part.to_trimesh(), 40_000, seed=3)
    depth = surface_distance(outer, samples)
    inner = depth[depth > 1.0]  # the inner surface, and the walls' far halves along the rim
    assert len(inner) > 0.3 * len(samples)
    assert abs(np.median(inner) - 2.0) < 0.05 * 2.0 and np.percentile(inner, 95) < 1.05 * 2.0


def test_a_shell_is_refused_where_it_cannot_be_made(runner, tmp_path) -> None:
    """With --base, under the profile's minimum wall, or on a cloud scanned all round: one line, exit 4,
    nothing written."""
    _, pts, _ = _view_cloud("torus")
    cloud = tmp_path / "view.xyz"
    np.savetxt(cloud, pts[::4])
    out = tmp_path / "shell.stl"
    result = invoke(runner, "mesh", cloud, "-o", out, "--shell", "2", "--base")
    assert result.exit_code == 4 and "give one of them" in result.output and not out.exists()
    folder = tmp_path / "out"
    result = invoke(runner, "run", cloud, "-o", folder, "--profile", "prusa-mk4", "--shell", "0.3")
    assert result.exit_code == 4 and "minimum wall" in result.output and not folder.exists()
    result = invoke(runner, "export", MESHES / "c3d_spot.obj", "-o", folder, "--profile", "prusa-mk4", "--shell", "2")
    assert result.exit_code == 4 and "is a mesh" in result.output and not list(folder.glob("*"))
    np.savetxt(cloud, trimesh.sample.sample_surface(trimesh.creation.icosphere(4, 30.0), 4000, seed=1)[0])
    result = invoke(runner, "mesh", cloud, "-o", out, "--shell", "2")
    assert result.exit_code == 4 and "scanned all round" in result.output and not out.exists()
    assert len(result.output.strip().splitlines()) == 1


def test_run_writes_the_shell_and_says_how_thick_it_is(runner, tmp_path) -> None:
    """`run --shell 2`: the print files are the shell, and the sidecar (valid against its schema) and the
    report give the thickness asked and measured."""
    import json

    import jsonschema

    _, pts, _ = _view_cloud("torus")
    cloud = tmp_path / "view.xyz"
    np.savetxt(cloud, pts)
    folder = tmp_path / "out"
    result = invoke(runner, "run", cloud, "-o", folder, "--shell", "2", "--no-pictures")
    assert result.exit_code == 0, result.output
    sidecar = json.loads((folder / "view.json").read_text())
    schema = json.loads((MESHES.parent.parent.parent / "docs" / "schemas" / "sidecar.schema.json").read_text())
    jsonschema.validate(sidecar, schema)
    assert sidecar["shell"]["thickness"] == 2.0 and abs(sidecar["shell"]["measured"]["median"] - 2.0) < 0.1
    part = read_mesh(folder / "view.stl")[0]
    assert abs(part.volume - sidecar["volume_mm3"]) < 1e-3 * sidecar["volume_mm3"]
    assert "2 mm behind the scanned surface" in (folder / "view.report.html").read_text()


def test_run_writes_the_relief_and_says_how_it_was_closed(runner, tmp_path) -> None:
    """`run --base` on a real scan from one side: the print file is the relief, and the sidecar (valid
    against its schema) and the report say how it was closed, its back as deep as the profile's minimum
    wall where that is over 1 mm."""
    import json

    import jsonschema

    from printprep.profiles import load_profile

    folder = tmp_path / "out"
    result = invoke(runner, "run", CLOUDS / "pcl_milk.pcd", "--units", "m", "--scale", "0.5", "-o", folder, "--base", "--no-pictures",
                    "--profile", "prusa-mk4")
    assert result.exit_code == 0, result.output
    assert "no alpha sealed" not in result.output  # answered by --base
    sidecar = json.loads((folder / "pcl_milk.json").read_text())
    schema = json.loads((MESHES.parent.parent.parent / "docs" / "schemas" / "sidecar.schema.json").read_text())
    jsonschema.validate(sidecar, schema)
    assert sidecar["printable"] and sidecar["relief"]["points_left_out"] == 0
    assert sidecar["relief"]["back"] == max(1.0, load_profile("prusa-mk4").min_wall_mm)
    assert np.linalg.norm(sidecar["relief"]["direction"]) == pytest.approx(1.0)
    assert "rim to a flat back 1 mm behind its deepest point" in (folder / "pcl_milk.report.html").read_text()
    part = read_mesh(folder / "pcl_milk.stl")[0].to_trimesh()  # placed on its flat back
    bottom = part.area_faces[(part.face_normals[:, 2] < -0.999) & (part.triangles_center[:, 2] < 0.01)].sum()
    facing = np.asarray(sidecar["transform"])[:3, :3] @ np.asarray(sidecar["relief"]["direction"])
    assert facing[2] == pytest.approx(1.0) and bottom > 0.2 * part.area


def test_a_relief_that_cannot_be_made_is_refused_in_one_line() -> None:
    """Points that lie on a line across the view, or too sparse for any triangle to cover the footprint:
    an InputError (one line, exit 4 on the command line), not a traceback."""
    from printprep.errors import InputError
    from printprep.mca.one_view import relief

    line = np.c_[np.linspace(0, 10, 50), np.zeros(50), np.linspace(0, 1, 50)]
    with pytest.raises(InputError, match="lie on a line"):
        relief(line, np.array([0.0, 0.0, 1.0]), 0.2, 1.0)
    scattered = np.random.default_rng(0).uniform(0, 100, (30, 3))
    with pytest.raises(InputError, match="too sparse"):
        relief(scattered, np.array([0.0, 0.0, 1.0]), 0.01, 1.0)


def test_the_relief_faces_the_direction_given(runner, tmp_path) -> None:
    """--base-normal X,Y,Z: the relief faces that direction (its flat back square to it), still through every
    point; without --base, or not three finite numbers, it is refused in one line before any work."""
    cloud = CLOUDS / "cgal_b9_training.ply"
    out = tmp_path / "relief.stl"
    result = invoke(runner, "mesh", cloud, "-o", out, "--base", "--base-normal", "0,0,2")
    assert result.exit_code == 0, result.output
    assert "seen along (0.000, 0.000, 1.000, as given)" in result.output and "printable yes" in result.output
    part = read_mesh(out)[0]
    pts = read_cloud(cloud).points
    tm = part.to_trimesh()
    height = tm.vertices[:, 2]
    back = (height[tm.faces] < pts[:, 2].min() - 0.5).all(axis=1)
    assert back.any() and np.ptp(height[np.unique(tm.faces[back])]) < 1e-3 * tm.scale  # square to z
    assert point_mesh_distance(part, pts).max() < 0.005 * float(np.linalg.norm(np.ptp(pts, axis=0)))
    for args, says in ((["--base-normal", "0,0,1"], "give --base too"), (["--base", "--base-normal", "0,0"], "three finite numbers"),
                       (["--base", "--base-normal", "0,0,0"], "not all zero"), (["--base", "--base-normal", "a,b,c"], "three numbers")):
        bad = invoke(runner, "mesh", cloud, "-o", tmp_path / "bad.stl", *args)
        assert bad.exit_code == 4 and says in bad.output and not (tmp_path / "bad.stl").exists(), bad.output
        assert len(bad.output.strip().splitlines()) == 1


def test_batch_makes_reliefs_of_one_view_clouds_with_base(runner, tmp_path) -> None:
    """`batch --base`: a cloud scanned from one side is a relief in the batch too (its row printable, its
    sidecar saying so); without it, the row says not printable (one side only), and the option is part of
    what a rerun compares."""
    import csv
    import json

    tm = read_mesh(MESHES / "trimesh_20mm-xyz-cube.stl")[0].to_trimesh()  # the cube seen across a corner: no grazing rim
    pts = _one_view(tm, 30_000, np.array([1.0, 1.0, 1.0]) / np.sqrt(3))
    folder = tmp_path / "scans"
    folder.mkdir()
    np.savetxt(folder / "view.xyz", pts)
    out = tmp_path / "out"
    plain = invoke(runner, "batch", folder, "--profile", "generic-fff", "-o", out, "--no-pictures", "-j", "1", "-q")
    with open(out / "summary.csv") as fh:
        row = next(csv.DictReader(fh))
    assert row["status"] == "not printable" and "one_view" in row["verdict"], (plain.output, row)
    again = invoke(runner, "batch", folder, "--profile", "generic-fff", "-o", out, "--no-pictures", "-j", "1", "-q", "--base")
    assert again.exit_code == 0, again.output
    with open(out / "summary.csv") as fh:
        row = next(csv.DictReader(fh))
    assert row["status"] == "printable" and row["run"] != "skipped", row
    sidecar = json.loads(next((out / "view").glob("*.json")).read_text())
    assert sidecar["relief"]["points_left_out"] == 0 and sidecar["printable"]


def test_the_offset_band_is_the_whole_grids_level_set_and_lies_at_its_distance() -> None:
    """The octree keeps every cube the band's surface passes through: the same faces and volume as marching
    cubes over the whole grid, on a bumpy open sheet; a closed 2-manifold whose vertices lie at the distance
    (to the grid's error), and a flat square's band holds what a slab with rounded rims does."""
    import igl

    from printprep.mca.offset import offset_band, surface_distance
    from printprep.mesh import Mesh

    x, y = np.meshgrid(np.linspace(0, 30, 40), np.linspace(0, 20, 30))
    z = 3 * np.sin(x / 4) * np.cos(y / 5)
    v = np.c_[x.ravel(), y.ravel(), z.ravel()]
    i = np.arange(39)[None, :] + 40 * np.arange(29)[:, None]
    quads = np.c_[i.ravel(), i.ravel() + 1, i.ravel() + 41, i.ravel() + 40]
    sheet = Mesh(v, np.vstack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]]))
    distance, cell = 1.5, 0.4
    band = offset_band(sheet, distance=distance, cell=cell)
    assert band.to_manifold()[1] == "NoError" and band.volume > 0
    assert np.abs(surface_distance(sheet, band.vertices) - distance).max() < 0.1 * cell
    lo = v.min(axis=0) - distance - 2 * cell  # the whole grid, as offset_band lays it out
    n = np.ceil((v.max(axis=0) + distance + 2 * cell - lo) / cell).astype(int) + 1
    gz, gy, gx = np.meshgrid(*(lo[k] + cell * np.arange(n[k]) for k in (2, 1, 0)), indexing="ij")
    corners = np.c_[gx.ravel(), gy.ravel(), gz.ravel()]
    value = np.sqrt(igl.point_mesh_squared_distance(corners, sheet.vertices, sheet.faces)[0]) - distance
    whole_v, whole_f, _ = igl.marching_cubes(value, corners, int(n[0]), int(n[1]), int(n[2]), 0.0)
    assert len(band.faces) == len(whole_f)
    assert band.volume == pytest.approx(abs(Mesh(whole_v, whole_f).volume), rel=1e-9)
    square = Mesh(np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0]], float), np.array([[0, 1, 2], [0, 2, 3]]))
    slab = 10 * 10 * 2 + np.pi / 2 * 40 + 4 / 3 * np.pi  # 1 mm each side, half-cylinders along the rims, a sphere at the corners
    assert offset_band(square, distance=1.0, cell=0.1).volume == pytest.approx(slab, rel=0.01)
