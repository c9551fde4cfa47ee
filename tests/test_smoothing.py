"""Smoothing a noisy cloud before meshing and simplifying the part for the slicer."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from printprep.errors import InputError
from printprep.mca.smoothing import measured_noise, smooth_points, smoothed
from printprep.mesh import Mesh
from printprep.simplify import printer_tolerance, simplify

from conftest import invoke


def _sphere(n: int, radius: float = 10.0, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 3))
    pts = radius * v / np.linalg.norm(v, axis=1, keepdims=True)
    return pts + rng.normal(scale=noise, size=pts.shape)


def _box(n: int, noise: float, seed: int = 0) -> tuple[np.ndarray, trimesh.Trimesh]:
    box = trimesh.creation.box((20.0, 20.0, 20.0))
    pts, _ = trimesh.sample.sample_surface(box, n, seed=seed)
    return pts + np.random.default_rng(seed + 1).normal(scale=noise, size=pts.shape), box


def test_smoothing_takes_the_noise_out_of_a_sphere() -> None:
    sigma = 0.02
    pts = _sphere(30_000, noise=sigma)
    out, info = smooth_points(pts)
    before = np.abs(np.linalg.norm(pts, axis=1) - 10.0).mean()
    after = np.abs(np.linalg.norm(out, axis=1) - 10.0).mean()
    assert before == pytest.approx(0.8 * sigma, rel=0.1)  # the mean of |N(0, sigma)|
    assert after < 0.4 * sigma
    assert info["noise"] == pytest.approx(sigma, rel=0.25)  # the noise is measured, not assumed
    assert info["moved_max"] <= 3.0 * info["noise"] + 1e-12  # clamped


def test_smoothing_keeps_the_edges_of_a_box() -> None:
    """Points near the box's edges and corners move to the faces, not onto a rounded edge."""
    pts, box = _box(60_000, noise=0.01)
    out, _ = smooth_points(pts)
    near_edge = (np.abs(pts) > 9.5).sum(axis=1) >= 2  # within 0.5 mm of two faces
    assert near_edge.sum() > 500
    raw = np.abs(trimesh.proximity.signed_distance(box, pts[near_edge][:3000])).mean()
    kept = np.abs(trimesh.proximity.signed_distance(box, out[near_edge][:3000])).mean()
    assert kept < raw


def test_smoothing_keeps_a_thin_wall(monkeypatch) -> None:
    """A plate 0.8 mm thick: the far side lies within the wide fit's neighbours. They lie far off the nearest
    neighbours' quadric and drop out of the fit, so the two sides are not pulled together."""
    import printprep.mca.smoothing as mod

    plate = trimesh.creation.box((30.0, 20.0, 0.8))
    pts, _ = trimesh.sample.sample_surface(plate, 25_000, seed=3)  # 0.23 mm apart: the 48 nearest reach 0.8 mm
    sigma = 0.0002 * plate.scale
    pts = pts + np.random.default_rng(4).normal(scale=sigma, size=pts.shape)
    sample = np.random.default_rng(5).choice(len(pts), 3000, replace=False)

    def off(points: np.ndarray) -> float:
        return float(np.abs(trimesh.proximity.signed_distance(plate, points[sample])).mean() / sigma)

    kept = off(mod.smooth_points(pts)[0])
    monkeypatch.setattr(mod, "SMOOTH_RESIDUAL", np.inf)  # every neighbour counts, whatever its residual
    pulled = off(mod.smooth_points(pts)[0])
    assert kept < 0.8 * off(pts) and pulled > 3 * kept, (kept, pulled, off(pts))


def test_flat_faces_take_the_plane_and_curved_ones_the_quadric() -> None:
    """On the box's faces the curvature terms fit only noise: the plane takes out more of it. On the sphere
    they are significant everywhere, and the quadric stays."""
    pts, box = _box(60_000, noise=0.01)
    on_face = (np.abs(pts) > 9.5).sum(axis=1) == 1  # away from the edges
    plane, info = smooth_points(pts)
    quadric, none = smooth_points(pts, plane_test=None)
    assert info["points_on_planes"] > 0.7 * len(pts) and none["points_on_planes"] == 0  # all but a band along the edges
    assert np.abs(np.abs(plane[on_face]).max(axis=1) - 10.0).mean() < 0.8 * np.abs(np.abs(quadric[on_face]).max(axis=1) - 10.0).mean()
    ball = _sphere(30_000, noise=0.02)
    kept, info = smooth_points(ball)
    assert info["points_on_planes"] < 0.01 * len(ball)
    assert np.abs(np.linalg.norm(kept, axis=1) - 10.0).mean() < 0.4 * 0.02


def test_smoothing_does_not_depend_on_the_points_order() -> None:
    """The work runs in a k-d tree's leaf order; the points come back in theirs."""
    pts, _ = _box(30_000, noise=0.01)
    shuffle = np.random.default_rng(9).permutation(len(pts))
    out, _ = smooth_points(pts)
    again, _ = smooth_points(pts[shuffle])
    np.testing.assert_allclose(again, out[shuffle], rtol=0, atol=1e-9)


def test_auto_smoothing_reads_the_noise() -> None:
    clean = _sphere(25_000)
    noisy = _sphere(25_000, noise=0.05)
    assert measured_noise(clean) < measured_noise(noisy) / 5
    same, info = smoothed(clean, None)
    assert same is clean and not info["done"] and "clean" in info["why"]
    moved, info = smoothed(noisy, None)
    assert info["done"] and not np.array_equal(moved, noisy)
    sparse, info = smoothed(noisy[:2000], None)
    assert not info["done"] and "sparse" in info["why"]
    forced, info = smoothed(noisy[:2000], True)
    assert info["done"]
    assert smoothed(noisy, False)[0] is noisy


def _fine_sphere() -> Mesh:
    tm = trimesh.creation.icosphere(subdivisions=5, radius=10.0)  # 20480 faces
    return Mesh(np.asarray(tm.vertices), np.asarray(tm.faces), "sphere")


def test_simplify_within_a_tolerance_measures_what_it_moved() -> None:
    mesh = _fine_sphere()
    out, info = simplify(mesh, tolerance=0.02)
    assert info["done"] and info["within_tolerance"], info
    assert len(out.faces) < 0.6 * len(mesh.faces)  # 10,844 of 20,480: the sphere is finely tessellated (sag 0.0015 mm)
    assert info["faces_after"] == len(out.faces) and info["faces_before"] == len(mesh.faces)
    assert 0 < info["deviation_max"] <= 0.02
    assert out.to_manifold()[1] == "NoError"
    assert abs(out.volume / mesh.volume - 1) < 0.01
    # the measured deviation is the true one: every vertex of the full mesh is that close to the simplified one
    _, d, _ = trimesh.proximity.closest_point(out.to_trimesh(), mesh.vertices[::7])
    assert d.max() <= info["deviation_max"] + 1e-6


def test_simplify_to_a_face_count_states_the_deviation() -> None:
    mesh = _fine_sphere()
    out, info = simplify(mesh, max_faces=2000)
    assert len(out.faces) <= 2000 and info["done"]
    assert info["deviation_max"] > 0


def test_simplify_leaves_what_it_cannot_simplify(monkeypatch) -> None:
    tm = trimesh.creation.box()
    opened = Mesh(np.asarray(tm.vertices), np.asarray(tm.faces)[:-1])
    same, info = simplify(opened, tolerance=0.1)
    assert same is opened and not info["done"] and "manifold3d" in info["why"]
    import printprep.simplify as mod

    real = mod._crossing

    def crossing_everywhere(m: Mesh) -> np.ndarray:  # as if every patch still crossed itself
        crossing = real(m).copy()
        crossing[:3] = True
        return crossing

    monkeypatch.setattr(mod, "_crossing", crossing_everywhere)
    mesh = _fine_sphere()
    same, info = simplify(mesh, tolerance=0.02)
    assert same is mesh and not info["done"]
    assert "crossed itself at 3 faces, and still did with the full surface put back" in info["why"]
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(InputError, match="--tolerance"):
            simplify(mesh, tolerance=bad)
    with pytest.raises(InputError, match="--max-faces"):
        simplify(mesh, max_faces=2)


def test_where_the_simplified_surface_crosses_itself_the_full_surface_is_put_back(monkeypatch) -> None:
    """The patch is real (manifold3d's booleans, the seams tidied, validated, checked again); only the first
    check reports crossings on faces that do not cross, so that a small test has some."""
    from scipy.spatial import cKDTree

    import printprep.simplify as mod
    from printprep.validate import validate

    real = mod._crossing
    calls: list[int] = []

    def crossing_once(m: Mesh) -> np.ndarray:
        crossing = real(m)
        calls.append(int(crossing.sum()))
        if len(calls) == 1:  # the simplified sphere: its faces nearest the +x pole "cross"
            crossing = m.vertices[m.faces].mean(axis=1)[:, 0] > 9.6
        return crossing

    monkeypatch.setattr(mod, "_crossing", crossing_once)
    mesh = _fine_sphere()
    out, info = simplify(mesh, tolerance=0.02)
    assert info["done"] and calls == [0, 0]  # checked again after the patch, and nothing crosses
    patch = info["patched"]
    assert patch["margin"] == mod.CROSSING_MARGINS[0] and patch["crossing_faces"] > 0
    assert patch["faces_simplified"] < info["faces_after"] < len(mesh.faces)
    assert validate(out).printable
    # near the pole the full-resolution vertices are back; away from it the surface is the simplified one
    kept = cKDTree(mesh.vertices).query(out.vertices)[0] < 1e-5  # manifold3d gives float32 vertices
    pole = out.vertices[:, 0] > 9.8
    assert kept[pole].all() and pole.sum() > 0.8 * (mesh.vertices[:, 0] > 9.8).sum()
    assert info["within_tolerance"] and 0 < info["deviation_max"] <= 0.02


def test_where_the_simplified_surface_moved_too_far_the_full_surface_is_put_back(monkeypatch) -> None:
    """manifold3d asked for twice the tolerance moves a rough sphere (as a scan's) farther than it in a few
    places: those get the full surface back, and the result is measured within the tolerance."""
    import printprep.simplify as mod
    from printprep.validate import validate

    sphere = _fine_sphere()
    rough = sphere.vertices * (1 + 0.002 * np.random.default_rng(0).normal(size=(len(sphere.vertices), 1)))
    mesh = Mesh(rough, sphere.faces, "rough")
    unpatched = Mesh.from_manifold(mesh.to_manifold()[0].simplify(2 * 0.02))
    assert mod.one_sided_distance(mesh, unpatched)["max"] > 0.02  # what the patch has to mend
    monkeypatch.setattr(mod, "SAFETY", 2.0)
    out, info = simplify(mesh, tolerance=0.02)
    assert info["done"] and info["within_tolerance"] and info["deviation_max"] <= 0.02
    patch = info["patched"]
    assert patch["far_points"] > 0 and patch["far_margin"] in mod.FAR_MARGINS and "crossing_faces" not in patch
    assert len(unpatched.faces) == patch["faces_simplified"] < info["faces_after"] < 0.8 * len(mesh.faces)
    assert validate(out).printable
    again = mod.one_sided_distance(mesh, out)  # measured again everywhere: the local measurement bounds it
    assert again["max"] <= info["deviation_max"] + 1e-9 and again["mean"] == pytest.approx(info["deviation_mean"], rel=0.1)
    assert "points of it lay farther than the tolerance" in mod.patch_note(info)
    monkeypatch.setattr(mod, "SAFETY", 6.0)  # far everywhere: putting it all back would be no simplification
    same, info = simplify(mesh, tolerance=0.005)
    assert same is mesh and not info["done"] and "no fewer faces" in info["why"]


def test_the_deviation_is_pymeshlab_s_hausdorff_distance() -> None:
    """The deviation a simplification states (libigl's exact distances from every vertex and twice as many
    stratified points on the faces) is PyMeshLab's one-sided Hausdorff distance of the same surfaces: the same
    largest distance at the vertices, the same mean and RMS; the samples farther than a tolerance and the
    samples near them are found, and a target changed there is measured again at those samples alone."""
    import pymeshlab

    from printprep.analysis.deviation import one_sided_distance, points_distance, surface_samples

    sphere = _fine_sphere()
    rough = Mesh(sphere.vertices * (1 + 0.002 * np.random.default_rng(0).normal(size=(len(sphere.vertices), 1))), sphere.faces)
    target = Mesh.from_manifold(rough.to_manifold()[0].simplify(0.04))
    ms = rough.to_meshset()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=target.vertices, face_matrix=target.faces.astype(np.int32)))
    ref = ms.get_hausdorff_distance(sampledmesh=0, targetmesh=1, samplevert=True, sampleedge=False, sampleface=True,
                                    samplenum=2 * len(rough.vertices), maxdist=pymeshlab.PercentageValue(50))
    at_vertices = ms.get_hausdorff_distance(sampledmesh=0, targetmesh=1, samplevert=True, sampleedge=False, sampleface=False,
                                            samplenum=len(rough.vertices), maxdist=pymeshlab.PercentageValue(50))
    found = one_sided_distance(rough, target, far=0.02, near=0.5)
    assert found["n_samples"] == 3 * len(rough.vertices) == pytest.approx(ref["n_samples"], rel=0.01)
    assert found["max"] >= at_vertices["max"] - 1e-9 and found["max"] == pytest.approx(ref["max"], rel=0.05)
    assert found["mean"] == pytest.approx(ref["mean"], rel=0.02) and found["RMS"] == pytest.approx(ref["RMS"], rel=0.02)
    assert points_distance(rough.vertices, target)["max"] == pytest.approx(at_vertices["max"], rel=1e-6)
    assert 0 < len(found["far"]) <= len(found["near"]) and found["rest_max"] <= 0.02 < found["max"]
    assert points_distance(found["far"], target)["max"] == pytest.approx(found["max"], rel=1e-9)
    assert one_sided_distance(rough, target)["far"].shape == (0, 3)
    flat = Mesh(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]]), np.array([[0, 1, 2], [0, 2, 3]]))
    on = surface_samples(flat, 1000, seed=3)  # stratified: each of two equal faces gets half the points
    assert np.allclose(on[:, 2], 0) and (on[:, :2] >= 0).all() and (on[:, :2] <= 1).all()
    assert (on[:, 0] > on[:, 1]).sum() == 500


def test_a_patch_s_seams_are_tidied() -> None:
    """What manifold3d's booleans leave at the boxes' walls: a degenerate face is collapsed, an inside-out speck
    and a crumb outside dropped, and the mesh becomes the printable one-shell part it was."""
    from printprep.simplify import _tidied
    from printprep.validate import validate

    mesh = _fine_sphere()
    v, f = mesh.vertices, mesh.faces
    a, b, c = f[0]
    other = next(i for i, g in enumerate(f) if i and {a, b} <= set(g))  # the face across edge a-b
    d = next(x for x in f[other] if x not in (a, b))
    m = len(v)  # a vertex on edge a-b a billionth of its length from a: the two faces next to a are slivers
    tetra = np.array([[0.0, 0.0, 0.0], [0.0, 0.1, 0.0], [0.1, 0.0, 0.0], [0.0, 0.0, 0.1]])
    v = np.vstack([v, v[a] + 1e-9 * (v[b] - v[a]), tetra + 0.1, tetra + [12.0, 0.0, 0.0]])
    f = np.vstack([np.delete(f, [0, other], axis=0), [[a, m, c], [m, b, c], [b, m, d], [m, a, d]],
                   m + 1 + np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]),  # a speck inside, inside out
                   m + 5 + np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]])])  # a crumb outside
    broken = Mesh(v, f, "sphere")
    assert {c.name for c in validate(broken).failed} == {"degenerate_faces", "normals_outward"}
    tidy = _tidied(broken, 1)
    assert validate(tidy).printable and len(tidy.faces) == len(mesh.faces) and validate(tidy).metrics["shells"] == 1
    assert np.allclose(np.sort(np.round(tidy.vertices, 6), axis=0), np.sort(np.round(mesh.vertices, 6), axis=0), atol=1e-6)


def test_printer_tolerance_is_a_tenth_of_the_finest_line() -> None:
    from printprep.profiles import load_profile

    prof = load_profile("generic-fff")
    assert printer_tolerance(prof) == pytest.approx(0.1 * min(prof.default_layer_height_mm, prof.nozzle_mm))


def test_run_simplifies_by_default_and_says_so(runner, tmp_path) -> None:
    part = tmp_path / "ball.stl"
    trimesh.creation.icosphere(subdivisions=6, radius=10.0).export(part)  # 81,920 faces
    result = invoke(runner, "run", part, "-o", tmp_path / "a", "--no-pictures")
    assert result.exit_code == 0, result.stderr
    assert "simplified 81920 ->" in result.stdout
    side = json.loads((tmp_path / "a" / "ball.json").read_text())
    simp = side["simplification"]
    assert simp["done"] and simp["tolerance"] == pytest.approx(0.02) and simp["faces_after"] < 81920
    assert simp["within_tolerance"] and simp["deviation_max"] <= 0.02
    assert Mesh.from_trimesh(trimesh.load(tmp_path / "a" / "ball.stl")).faces.shape[0] == simp["faces_after"]
    report = json.loads((tmp_path / "a" / "ball.report.json").read_text())
    assert report["input"]["simplification"]["deviation_max"] == simp["deviation_max"]
    kept = invoke(runner, "run", part, "-o", tmp_path / "b", "--no-pictures", "--no-simplify")
    assert kept.exit_code == 0 and "simplified" not in kept.stdout
    assert json.loads((tmp_path / "b" / "ball.json").read_text())["simplification"] is None
    small = tmp_path / "small.stl"
    trimesh.creation.icosphere(subdivisions=4, radius=10.0).export(small)  # 5,120 faces: left alone by default
    few = invoke(runner, "run", small, "-o", tmp_path / "c", "--no-pictures")
    assert few.exit_code == 0 and "simplified" not in few.stdout
    assert "few enough" in json.loads((tmp_path / "c" / "small.json").read_text())["simplification"]["why"]
    asked = invoke(runner, "run", small, "-o", tmp_path / "d", "--no-pictures", "--tolerance", "0.05")
    assert asked.exit_code == 0 and "simplified 5120 ->" in asked.stdout


def test_mesh_smooth_and_tolerance(runner, tmp_path) -> None:
    cloud = tmp_path / "ball.xyz"
    np.savetxt(cloud, _sphere(25_000, noise=0.03, seed=3))
    plain = invoke(runner, "mesh", cloud, "-o", tmp_path / "plain.stl")
    assert plain.exit_code == 0 and "smoothed" not in plain.stdout  # the paper's interpolation, as before
    result = invoke(runner, "mesh", cloud, "-o", tmp_path / "smooth.stl", "--smooth", "--tolerance", "0.05")
    assert result.exit_code == 0, result.stderr
    assert "smoothed  noise" in result.stdout and "printable yes" in result.stdout
    rough = trimesh.load(tmp_path / "plain.stl")
    smooth = trimesh.load(tmp_path / "smooth.stl")
    truth = 4 * np.pi * 10.0**2
    assert abs(smooth.area / truth - 1) < abs(rough.area / truth - 1)
    assert smooth.is_watertight
    assert "simplified" in result.stdout


def test_the_version_is_the_package_metadata() -> None:
    import tomllib
    from pathlib import Path

    import printprep

    declared = tomllib.loads((Path(__file__).parent.parent / "pyproject.toml").read_text())["project"]["version"]
    assert printprep.__version__ == declared


def test_run_says_how_many_points_went_onto_planes(runner, tmp_path) -> None:
    pts, _ = _box(25_000, noise=0.03)
    cloud = tmp_path / "box.xyz"
    np.savetxt(cloud, pts)
    result = invoke(runner, "run", cloud, "-o", tmp_path / "out", "--no-pictures")
    assert result.exit_code == 0, result.stderr
    sm = json.loads((tmp_path / "out" / "box.json").read_text())["smoothing"]
    assert sm["done"] and 0.5 * len(pts) < sm["points_on_planes"] < len(pts)  # the faces, not the band along the edges
    assert f"{sm['points_on_planes']} of them onto planes" in (tmp_path / "out" / "box.report.html").read_text()
