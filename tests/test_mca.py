"""The MCA: the paper's rule exactly, and the auto solid against ground truth on real meshes."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from trimesh.proximity import closest_point

from printprep import mca as S
from printprep.errors import InputError
from printprep.mca import (
    DENSE_MULTIPLE,
    POCKET_DEPTH,
    POCKET_MOUTH,
    POCKET_RUNGS,
    analyse,
    extract,
    manifold_repair,
    mesh_cloud,
)
from printprep.mca.delaunay import PERTURBATION, _circumradii, facet_radius
from printprep.validate import validate

from conftest import CLOUDS, sphere_points, surface_sample


def test_circumradius_of_known_simplices() -> None:
    tet = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float)  # regular, circumradius sqrt(3)
    radius, size, flat, _ = _circumradii(tet, np.array([[0, 1, 2, 3]]))
    assert radius[0] == pytest.approx(np.sqrt(3)) and size[0] == pytest.approx(8 / 3) and not flat[0]
    tri = np.array([[0, 0], [2, 0], [0, 2]], float)  # right triangle: half the hypotenuse
    radius, _, _, _ = _circumradii(tri, np.array([[0, 1, 2]]))
    assert radius[0] == pytest.approx(np.sqrt(2))
    assert facet_radius(np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0]], float), np.array([[0, 1, 2]]))[0] == pytest.approx(np.sqrt(2))
    flat_tet = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    radius, _, flat, _ = _circumradii(flat_tet, np.array([[0, 1, 2, 3]]))
    assert flat[0] and np.isinf(radius[0])


def test_facet_areas_are_the_triangles_opposite_each_vertex() -> None:
    """``facet_area`` (grouped by the local vertex, block by block) against each facet's own triangle."""
    from printprep.mca.boundary import facet_area

    an = analyse(np.random.default_rng(5).random((2000, 3)) * [30.0, 20.0, 10.0])
    tri = an.tri
    rng = np.random.default_rng(6)
    tets = rng.integers(0, tri.n_simplices, 100_000)  # more than a block, every local vertex
    j = rng.integers(0, 4, len(tets))
    corners = tri.coords[tri.simplices[tets]] * tri.scale
    mine = np.ones((len(tets), 4), bool)
    mine[np.arange(len(tets)), j] = False
    facet = corners[mine].reshape(-1, 3, 3)
    expected = 0.5 * np.linalg.norm(np.cross(facet[:, 1] - facet[:, 0], facet[:, 2] - facet[:, 0]), axis=1)
    assert np.allclose(facet_area(tri, tets, j), expected, rtol=1e-12, atol=0)
    assert facet_area(tri, tets[:0], j[:0]).shape == (0,)


def test_paper_rule_is_the_faces_used_once() -> None:
    """--alpha median --paper: keep tets with radius <= median, drop the faces two kept tets share."""
    pts = np.random.default_rng(3).random((300, 3))
    an = analyse(pts)
    res = extract(an, alpha="median")
    assert res.alpha == pytest.approx(np.median(an.tri.radius[~an.tri.flat]))
    kept = an.tri.simplices[an.tri.radius <= res.alpha]
    faces = Counter()
    for t in kept:  # the paper's step 4-5, written plainly as a reference
        for j in range(4):
            faces[tuple(sorted(np.delete(t, j)))] += 1
    expected = {f for f, c in faces.items() if c == 1}
    got = {tuple(sorted(face)) for face in res.point_index[res.mesh.faces].tolist()}
    assert got == expected
    # the input points, as the triangulation saw them (moved by at most PERTURBATION of the half-extent)
    moved = np.abs(res.mesh.vertices - pts[res.point_index]).max()
    assert 0 < moved <= PERTURBATION * np.abs(pts - pts.mean(axis=0)).max()
    # every face outward: positive volume contribution overall
    assert res.mesh.volume == pytest.approx(float(an.tri.size[an.tri.radius <= res.alpha].sum()), rel=1e-9)


def test_alpha_outside_the_spectrum_names_the_range() -> None:
    an = analyse(sphere_points(500))
    with pytest.raises(InputError, match=r"outside the spectrum \["):
        extract(an, alpha=1e9)
    for bad in ("-1", "nan", "abc", "q1.5"):
        with pytest.raises(InputError):
            extract(an, alpha=bad)


def test_critical_alphas_ordered() -> None:
    an = analyse(sphere_points(800))
    a_all = extract(an, alpha="all-points").alpha
    a_one = extract(an, alpha="one-region").alpha
    assert an.spec.min <= a_all <= a_one <= an.spec.max


def _check_solid(res, truth, pts, *, volume_rel: float) -> tuple[float, float]:
    val = validate(res.mesh)
    assert val.printable, [c.detail for c in val.failed]
    assert val.metrics["shells"] == 1
    man, status = res.mesh.to_manifold()
    assert status == "NoError" and man is not None and man.volume() > 0
    assert res.mesh.volume == pytest.approx(truth.volume, rel=volume_rel)
    out = res.mesh.to_trimesh()
    import trimesh

    from printprep.analysis.deviation import point_mesh_distance

    sample, _ = trimesh.sample.sample_surface(out, 10_000, seed=5)
    _, d_surface, _ = closest_point(truth, sample)
    d_points = point_mesh_distance(res.mesh, pts)  # every input point
    return float(np.percentile(d_surface, 99) / truth.scale), float(d_points.max() / truth.scale)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_auto_spot_is_a_faithful_watertight_solid(seed: int) -> None:
    """Spot 20k, three of the benchmark's 14 seeds (benchmarks/quality.py: p99 0.097-0.116%, volume -0.16 to
    -0.18%, every point within 0.46%); the limits are 1.25 x the worst of those."""
    pts, truth = surface_sample("c3d_spot.obj", 20_000, seed=seed)
    res = mesh_cloud(pts)
    assert res.rule == "auto" and res.solid_rule
    p99, worst = _check_solid(res, truth, pts, volume_rel=0.0023)
    assert p99 < 0.00145  # (with pockets alone 0.147%, with neither pockets nor creases 0.260%)
    assert worst < 0.005


@pytest.mark.parametrize("seed", [3, 11])
def test_no_fins_from_manifold_resolution(seed: int) -> None:
    """Spot 20k samples on which resolving singular elements by volume alone filled slivers and dug
    out large interior tetrahedra: faces 34-36 x alpha long, surface up to 10% of the diagonal off
    the truth (seed 11: 99th percentile 7.9%, volume -2.6%). See tuning.SLIVER_SHARE, LARGE_EDGE."""
    import trimesh

    pts, truth = surface_sample("c3d_spot.obj", 20_000, seed=seed)
    res = mesh_cloud(pts)
    p99, _ = _check_solid(res, truth, pts, volume_rel=0.01)
    tri = res.mesh.vertices[res.mesh.faces]
    longest = np.max([np.linalg.norm(tri[:, i] - tri[:, (i + 1) % 3], axis=1) for i in range(3)])
    assert longest < 10 * res.alpha  # measured 7.8 x (seed 3), 4.1 x (seed 11)
    sample, _ = trimesh.sample.sample_surface(res.mesh.to_trimesh(), 10_000, seed=5)
    _, d, _ = closest_point(truth, sample)
    assert d.max() < 0.02 * truth.scale  # measured 1.42% and 0.81% of the diagonal
    if seed == 11:
        assert p99 < 0.004  # 0.370%


@pytest.mark.parametrize(("name", "n", "seed"), [("c3d_spot.obj", 20_000, 9), ("trimesh_20mm-xyz-cube.stl", 100_000, 1)])
def test_no_fins_from_slivers_of_coplanar_samples(name: str, n: int, seed: int) -> None:
    """Four samples of a plane make a sliver whose volume scales with the triangulation's perturbation.
    At 1e-10 of the extent most were flat, and shedding them off the boundary left fins: Spot seed 9
    a face 7.9 x alpha long, 5.0% of the diagonal off (99th percentile 0.64%); the cube at 100k points
    faces 22 x alpha, 7.8% off (99th percentile 1.38%). See delaunay.PERTURBATION."""
    import trimesh

    pts, truth = surface_sample(name, n, seed=seed)
    res = mesh_cloud(pts)
    tri = res.mesh.vertices[res.mesh.faces]
    longest = np.max([np.linalg.norm(tri[:, i] - tri[:, (i + 1) % 3], axis=1) for i in range(3)])
    assert longest < 6 * res.alpha  # measured 4.2 x (Spot), 3.1 x (cube)
    sample, _ = trimesh.sample.sample_surface(res.mesh.to_trimesh(), 10_000, seed=5)
    _, d, _ = closest_point(truth, sample)
    assert d.max() < 0.01 * truth.scale  # measured 0.75% and 0.64% of the diagonal
    if name == "c3d_spot.obj":
        assert np.percentile(d, 99) < 0.004 * truth.scale  # 0.306%


def _plate_with_a_gap() -> tuple[np.ndarray, float]:
    """A 30 x 30 x 1.5 mm plate sampled on its surface, with an unsampled disc (1.2 mm radius)
    on top: the widest gap, so alpha must span it, and below alpha the carving leaks into the plate."""
    import trimesh

    box = trimesh.creation.box(extents=(30, 30, 1.5))
    pts, _ = trimesh.sample.sample_surface(box, 20_000, seed=1)
    gap = (pts[:, 2] > 0.75 - 1e-9) & (np.linalg.norm(pts[:, :2] - [5.0, 3.0], axis=1) < 1.2)
    return pts[~gap], float(box.volume)


def test_pockets_open_grooves_but_never_a_thin_part() -> None:
    """Pockets carve the cube's engraved letters, and not the inside of a thin plate that a
    smaller alpha reaches through a sampling gap: that leak is shallow (the plate is thin) but
    holds far more than its mouth lets in."""
    pts, truth = surface_sample("trimesh_20mm-xyz-cube.stl", 20_000)
    an = analyse(pts)
    res = extract(an)
    assert res.stats["simplices_in_pockets"] > 1000  # measured 15k
    rungs = [m * an.spacing for m in POCKET_RUNGS if m * an.spacing < res.alpha]
    pocket = S.pockets(an.tri, an.dual, res.alpha, rungs, depth=POCKET_DEPTH, mouth=POCKET_MOUTH)
    grooves = float(an.tri.size[pocket].sum())
    assert 0.001 * truth.volume < grooves < 0.01 * truth.volume  # the letters: 0.3% of the cube (measured)

    pts, volume = _plate_with_a_gap()
    an = analyse(pts)
    res = extract(an)
    rungs = [m * an.spacing for m in POCKET_RUNGS if m * an.spacing < res.alpha]
    solid = float(an.tri.size[S.carve(an.dual, res.alpha)].sum())
    leak = S.pockets(an.tri, an.dual, res.alpha, rungs, depth=POCKET_DEPTH, mouth=1e9)
    assert an.tri.size[leak].sum() > 0.9 * solid  # without the mouth rule the plate is dug out
    kept = S.pockets(an.tri, an.dual, res.alpha, rungs, depth=POCKET_DEPTH, mouth=POCKET_MOUTH)
    assert an.tri.size[kept].sum() < 0.01 * solid
    assert res.mesh.volume == pytest.approx(volume, rel=0.03)  # the plate's sharp rims are rounded off
    assert validate(res.mesh).printable


def test_no_tunnels_through_a_thin_wall() -> None:
    """A pipe's 1.2 mm wall sampled with 20k points is about two alphas thick: the carving got in through the
    gaps of its sampling and ate tunnels through it (genus 44, volume -3.8%, measured); the simplices inside
    the wall's tangent planes are filled back (genus 3, -0.2%)."""
    import trimesh

    from shapes import pipe

    truth = pipe()
    pts = trimesh.sample.sample_surface(truth, 20_000, seed=1)[0]
    res = mesh_cloud(pts)
    assert res.stats["simplices_filled_behind"] > 0
    solid, status = res.mesh.to_manifold()
    assert status == "NoError" and solid.genus() <= 5  # the truth's: 1
    assert res.mesh.volume == pytest.approx(truth.volume, rel=0.01)
    sample = trimesh.sample.sample_surface(res.mesh.to_trimesh(), 10_000, seed=5)[0]
    _, d, _ = closest_point(truth, sample)
    assert np.percentile(d, 99) < 0.003 * truth.scale  # a tunnel's walls cross the wall: p99 1.06% before, 0.14% now


def test_no_pockets_where_the_walls_are_thinner_than_the_tangent_planes_reach() -> None:
    """A cup with 1 mm walls sampled with 20k points: each point's 16 nearest span both faces of its wall, and
    every piece of a wall is shallow and open on both faces, so pockets dug the walls out (volume -22%, genus
    231, measured); with no pockets where the tangent planes do not hold: +0.8%, genus 11."""
    import trimesh

    from shapes import cup

    truth = cup()
    res = mesh_cloud(trimesh.sample.sample_surface(truth, 20_000, seed=1)[0])
    assert res.stats["simplices_in_pockets"] == 0
    solid, status = res.mesh.to_manifold()
    assert status == "NoError" and solid.genus() < 30
    assert res.mesh.volume == pytest.approx(truth.volume, rel=0.02)


def test_no_pockets_where_the_cloud_has_large_holes() -> None:
    """The PCL bunny seals only at 12 point spacings (its base is unscanned): below that alpha the
    carving reaches the inside through the base, and pockets carved at every rung of the auto ladder
    up to alpha would dig half of it out."""
    from printprep.io import read_cloud
    from printprep.mca.alpha import AUTO_LADDER

    an = analyse(read_cloud(CLOUDS / "pcl_bunny.pcd").points)
    res = extract(an)
    assert res.alpha > DENSE_MULTIPLE * an.spacing and "simplices_in_pockets" not in res.stats
    rungs = [m * an.spacing for m in AUTO_LADDER if m * an.spacing < res.alpha]
    dug = S.pockets(an.tri, an.dual, res.alpha, rungs, depth=POCKET_DEPTH, mouth=POCKET_MOUTH)
    solid = an.tri.size[S.carve(an.dual, res.alpha)].sum()
    assert an.tri.size[dug].sum() > 0.3 * solid


def test_auto_spot_with_noise() -> None:
    pts, truth = surface_sample("c3d_spot.obj", 20_000, noise=0.0002)
    p99, worst = _check_solid(mesh_cloud(pts), truth, pts, volume_rel=0.0013)  # -0.09 to -0.10%
    assert p99 < 0.00135  # 0.105-0.108%
    assert worst < 0.005  # every input point within 0.5% of the diagonal: 0.11%


# 100k points (Spot and the cube, with and without noise) are measured by benchmarks/quality.py (benchmarks/README.md).
def test_auto_spot_50k_every_point_near_surface() -> None:
    """At 50k points every input point lies within 0.5% of the diagonal from the surface (worst of every
    fifth point 0.35%); before pockets and the half-spacing uncover depth, 11 of the 50k did not."""
    pts, truth = surface_sample("c3d_spot.obj", 50_000)
    p99, worst = _check_solid(mesh_cloud(pts), truth, pts, volume_rel=0.001)  # -0.06%
    assert p99 < 0.0007  # 0.053-0.056% (0.086% before creases)
    assert worst < 0.005  # 0.09%


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_auto_cube_surface_follows_engraving(seed: int) -> None:
    """The cube's letters are engraved 0.5 mm deep, 3 point spacings at 20k points. Pockets open them
    and creases their inner corners: 99th percentile 0.59% of the diagonal with pockets alone, 0.53-0.56%
    before creases; benchmarks/quality.py, 6 seeds: 0.316-0.348%, volume -0.05 to -0.07%, every point within 0.49%."""
    pts, truth = surface_sample("trimesh_20mm-xyz-cube.stl", 20_000, seed=seed)
    p99, worst = _check_solid(mesh_cloud(pts), truth, pts, volume_rel=0.0009)
    assert p99 < 0.0042
    assert worst < 0.005


def _pocketed(an, alpha: float) -> np.ndarray:
    """The dense clouds' solid before creases: carved at alpha, less the pockets."""
    rungs = [m * an.spacing for m in POCKET_RUNGS if m * an.spacing < alpha]
    return S.carve(an.dual, alpha) & ~S.pockets(an.tri, an.dual, alpha, rungs, depth=POCKET_DEPTH, mouth=POCKET_MOUTH)


def test_outward_normals_point_out_of_the_part() -> None:
    """Each sample's tangent plane turned outward by the solid's boundary at its 16 neighbours: on the
    cube at 20k points none points inward (taking each point's own boundary normal flipped 122)."""
    import trimesh

    pts, truth = surface_sample("trimesh_20mm-xyz-cube.stl", 20_000)
    an = analyse(pts)
    normals, valid = S.outward_normals(an.tri, S.boundary_normals(an.tri, _pocketed(an, extract(an).alpha)))
    _, _, face = trimesh.proximity.closest_point(truth, pts)
    agree = np.einsum("ij,ij->i", truth.face_normals[face], normals)
    assert valid.mean() > 0.999
    assert (agree[valid] < -0.5).sum() == 0  # measured 0; 12 slightly below 0, at the letters' corners
    assert np.median(agree[valid]) > 0.99


def test_creases_carve_what_lies_outside_the_part() -> None:
    """Creases carve the inner corners of the cube's letters, which no alpha ball reaches: what they
    remove lies outside the true part (90% of the volume), and the buried points come out (points
    farther than 0.5% of the diagonal from the surface: 42 with pockets alone, 3 now). Uncover's
    normal test keeps it off the convex edges: without it, 95% of its removals cut into the part."""
    import trimesh

    from printprep.analysis.deviation import point_mesh_distance
    from printprep.mca import (
        CREASE_CLEARANCE,
        CREASE_REACH,
        CREASE_ROUGHNESS,
        UNCOVER_DEPTH,
        UNCOVER_HEIGHT,
        UNCOVER_RADIUS,
    )

    pts, truth = surface_sample("trimesh_20mm-xyz-cube.stl", 20_000)
    an = analyse(pts)
    res = extract(an)
    tri, sp = an.tri, an.spacing
    before = _pocketed(an, res.alpha)
    normals = S.outward_normals(tri, S.boundary_normals(tri, before))
    after, removed = S.creases(tri, before, normals, clearance=CREASE_CLEARANCE * sp, reach=CREASE_REACH * sp, max_roughness=CREASE_ROUGHNESS)
    assert removed == res.stats["simplices_in_creases"] > 1000  # measured 3752
    gone = np.nonzero(before & ~after)[0]
    centroid = an.points[tri.simplices[gone]].mean(axis=1)
    outside = trimesh.proximity.signed_distance(truth, centroid) < 0
    assert tri.size[gone[outside]].sum() > 0.8 * tri.size[gone].sum()
    far = point_mesh_distance(res.mesh, pts) > 0.005 * truth.scale
    assert far.sum() <= 10  # measured 3 (see test_auto_cube_every_point_near_surface)

    manifold, _ = S.make_manifold(tri, an.dual, after, alpha=res.alpha, carved=True)
    options = dict(depth=UNCOVER_DEPTH * sp, min_radius=UNCOVER_RADIUS * sp, max_height=UNCOVER_HEIGHT * res.alpha)
    cuts = []
    for guard in (None, normals):
        uncovered, count = S.uncover(tri, manifold, normals=guard, **options)
        gone = np.nonzero(manifold & ~uncovered)[0]
        cuts.append(int((trimesh.proximity.signed_distance(truth, an.points[tri.simplices[gone]].mean(axis=1)) > 0.02).sum()))
        if guard is None:
            assert count > 50 and cuts[0] > 0.5 * count  # measured 170 removals, 162 inside the part
    assert cuts[1] < 0.05 * cuts[0]  # measured 1 (of 2 removals)


def test_no_creases_in_a_coarse_cloud() -> None:
    """A few dozen points give no tangent planes: each point's 16 neighbours span the whole object.
    Judged by them, creases carved 17% of the 8 corners of a cube and 58% of 5 points on a sphere."""
    from scipy.spatial import ConvexHull

    for pts in (np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float), sphere_points(5, seed=5), sphere_points(8, seed=8)):
        res = mesh_cloud(pts)
        assert res.stats.get("simplices_in_creases", 0) == 0
        assert res.mesh.volume == pytest.approx(ConvexHull(pts).volume, rel=1e-4)  # the points move by 1e-6 (PERTURBATION)


def test_auto_cube_every_point_near_surface() -> None:
    """Every one of the 20k points within 0.5% of the diagonal (measured 0.49%; 0.71% while make_manifold's
    last resort took vertices off the surface)."""
    from printprep.analysis.deviation import point_mesh_distance

    pts, truth = surface_sample("trimesh_20mm-xyz-cube.stl", 20_000)
    assert point_mesh_distance(mesh_cloud(pts).mesh, pts).max() < 0.005 * truth.scale


def test_auto_cube_every_point_near_surface_seed_2() -> None:
    """Seed 2's one point farther than 0.5% (0.59%) was cut off by make_manifold's late carving; a tent
    joins it back (manifold_repair._cover; measured 0.46%)."""
    from printprep.analysis.deviation import point_mesh_distance

    pts, truth = surface_sample("trimesh_20mm-xyz-cube.stl", 20_000, seed=2)
    assert point_mesh_distance(mesh_cloud(pts).mesh, pts).max() < 0.005 * truth.scale


def test_cover_joins_cut_off_points_back_and_stays_manifold(spot_20k) -> None:
    """Surface points cut off (every solid simplex round them carved, where that leaves a manifold dent; 40
    points apart from each other)
    are joined back by _cover, one tent each: every one is back on the part, only simplices were
    added, and the surface is still a closed 2-manifold."""
    pts, _ = spot_20k
    an = analyse(pts)
    alpha = extract(an).alpha
    tri = an.tri
    solid, _ = S.make_manifold(tri, an.dual, S.carve(an.dual, alpha), alpha=alpha)
    star = S.VertexStar(tri)
    n = len(tri.coords)

    def closed_manifold(mask: np.ndarray) -> bool:
        faces = S.boundary_facets(tri, mask)
        edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
        _, count = np.unique(edges, axis=0, return_counts=True)
        return bool((count == 2).all()) and len(S.singular_vertices(faces, n)) == 0

    on_surface = np.unique(S.boundary_facets(tri, solid))
    chosen: list[int] = []
    used = np.zeros(tri.n_simplices, bool)
    for p in on_surface[:: len(on_surface) // 400]:
        around = star.tets(np.array([p]))
        ring = star.tets(np.unique(tri.simplices[around]))
        if not used[ring].any():
            alone = solid.copy()
            alone[around] = False
            if len(manifold_repair._singular(tri, alone, star, np.unique(tri.simplices[ring]))[0]) == 0:  # the dent is manifold
                used[ring] = True
                chosen.append(int(p))
    cut = solid.copy()
    cut[star.tets(np.array(chosen))] = False
    assert len(chosen) >= 40 and closed_manifold(cut)
    assert (star.count(np.array(chosen), cut) == 0).all()
    covered = manifold_repair._cover(tri, cut, solid, star, 0.0)  # (tents among the carved simplices only)
    assert (star.count(np.array(chosen), covered) > 0).all()
    assert not (cut & ~covered).any()  # only fills
    assert closed_manifold(covered)


def test_auto_cube_with_noise_every_point_near_surface() -> None:
    """With noise every point is within 0.5% of the diagonal (measured 0.39%): the points buried in the letters'
    corners are uncovered by the tangent planes of the simplex's vertices (uncover.uncover; without: 3 points, up to 1.07%)."""
    from printprep.analysis.deviation import point_mesh_distance

    pts, truth = surface_sample("trimesh_20mm-xyz-cube.stl", 20_000, noise=0.0002)
    assert point_mesh_distance(mesh_cloud(pts).mesh, pts).max() < 0.005 * truth.scale


def test_auto_cube_surface_follows_engraving_at_50k() -> None:
    """Pockets open the engraved letters and creases their inner corners (before either, 99th percentile 0.58% at 50k points)."""
    pts, truth = surface_sample("trimesh_20mm-xyz-cube.stl", 50_000)
    res = mesh_cloud(pts)
    p99, _ = _check_solid(res, truth, pts, volume_rel=0.0006)  # -0.03% (+0.07% before creases, +0.22% before pockets)
    assert p99 < 0.0022  # 0.167-0.178% (0.369% before creases)


def test_auto_spot_every_point_near_surface(spot_20k) -> None:
    """Every one of the 20k points within 0.5% of the diagonal from the surface (measured 0.14%; with
    pockets alone 1 point at 0.60%: creases uncovered it)."""
    from printprep.analysis.deviation import point_mesh_distance

    pts, truth = spot_20k
    res = mesh_cloud(pts)
    _check_solid(res, truth, pts, volume_rel=0.01)
    assert point_mesh_distance(res.mesh, pts).max() < 0.005 * truth.scale


def test_open_scan_is_explained() -> None:
    from printprep.io import read_cloud

    res = mesh_cloud(read_cloud(CLOUDS / "pcl_milk.pcd").points)
    assert res.warnings and "open scan" in res.warnings[0]
    assert validate(res.mesh).printable  # whatever it says, what it writes is closed


def test_planar_cloud_sheet_and_plate() -> None:
    rng = np.random.default_rng(0)
    xy = rng.random((3000, 2)) * [40, 20]
    pts = np.column_stack([xy, np.full(len(xy), 5.0)])
    sheet = mesh_cloud(pts)
    assert sheet.planar and "flat sheet" in sheet.warnings[0]
    plate = mesh_cloud(pts, thickness=2.0)
    val = validate(plate.mesh)
    assert val.printable
    assert plate.mesh.volume == pytest.approx(sheet.mesh.area * 2.0, rel=1e-6)
    from scipy.spatial import ConvexHull

    assert plate.mesh.volume == pytest.approx(ConvexHull(xy).volume * 2.0, rel=0.05)  # the sample's own outline


@pytest.mark.parametrize(
    ("pts", "match"),
    [
        (np.zeros((3, 3)) + np.arange(3)[:, None], "3 distinct points"),
        (np.ones((50, 3)), "identical"),
        (np.outer(np.arange(50.0), [1, 2, 3]), "one line"),
    ],
)
def test_degenerate_clouds(pts: np.ndarray, match: str) -> None:
    with pytest.raises(InputError, match=match):
        mesh_cloud(pts)


@pytest.mark.parametrize("scale", [1e-9, 1e12])
def test_extreme_scales_mesh_the_same(scale: float) -> None:
    pts = sphere_points(1500)
    ref = mesh_cloud(pts)
    res = mesh_cloud(pts * scale + 3 * scale)
    assert len(res.mesh.faces) == len(ref.mesh.faces)
    assert res.alpha == pytest.approx(ref.alpha * scale, rel=1e-6)
    assert res.mesh.volume == pytest.approx(ref.mesh.volume * scale**3, rel=1e-6)


def _carve_by_components(dual, alpha: float) -> np.ndarray:
    """Carving written plainly: the component of the exterior through facets wider than alpha."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    m, h = dual.pair_r > alpha, dual.hull_r > alpha
    rows = np.concatenate([dual.pair_a[m], dual.hull_t[h]])
    cols = np.concatenate([dual.pair_b[m], np.full(int(h.sum()), dual.n)])
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(dual.n + 1, dual.n + 1))
    _, labels = connected_components(graph.tocsr(), directed=False)
    return labels[: dual.n] != labels[dual.n]


@pytest.mark.parametrize("name", ["c3d_spot.obj", "trimesh_20mm-xyz-cube.stl"])
def test_carving_by_escape_radius_equals_components(name: str) -> None:
    """One maximum spanning tree gives the same solid as a components pass, at every alpha."""
    from printprep.mca import carve

    pts, _ = surface_sample(name, 5_000)
    an = analyse(pts)
    alphas = np.concatenate([an.spec.radii[:: len(an.spec.radii) // 40], [an.spec.min, an.spec.max], an.spacing * np.arange(1, 12)])
    for alpha in alphas:
        np.testing.assert_array_equal(carve(an.dual, alpha), _carve_by_components(an.dual, alpha))


@pytest.mark.parametrize("name", ["c3d_spot.obj", "trimesh_20mm-xyz-cube.stl"])
def test_escape_radii_found_for_a_range_of_alphas_are_exact_in_it(name: str) -> None:
    """Auto's escape radii, found for [2, 8] spacings only (facets outside the range left out or
    contracted), carve as a components pass does at every alpha in the range, without a second
    search; and read as the full radii clamped to the range."""
    from printprep.mca import AUTO_ESCAPE, carve
    from printprep.mca.facet_graph import Dual

    pts, _ = surface_sample(name, 5_000)
    an = analyse(pts)  # carving for auto
    lo, hi = AUTO_ESCAPE[0] * an.spacing, AUTO_ESCAPE[1] * an.spacing
    ranged = an.dual.escape(lo, hi)
    for alpha in np.linspace(lo, hi, 25):
        np.testing.assert_array_equal(carve(an.dual, alpha), _carve_by_components(an.dual, alpha))
    assert an.dual.escape(lo, hi) is ranged  # no search for all alphas was needed
    d = an.dual
    full = Dual(d.pair_a, d.pair_b, d.pair_r, d.hull_t, d.hull_r, d.n).escape()
    assert (full < lo).any() and (full > hi).any()  # the range cut something off at both ends
    np.testing.assert_array_equal(ranged, np.where(full <= lo, lo, np.where(full > hi, np.inf, full)))
    # an alpha outside the range: found again for every alpha, and still exact
    alpha = 0.5 * lo
    np.testing.assert_array_equal(carve(an.dual, alpha), _carve_by_components(an.dual, alpha))
    np.testing.assert_array_equal(an.dual.escape(), full)


def test_uncover_brings_buried_points_up_and_stays_manifold(spot_20k) -> None:
    """Tent removals: fewer points deep inside, and the surface still a closed 2-manifold."""
    from printprep.analysis.deviation import point_mesh_distance
    from printprep.mca import compact, written_points

    pts, truth = spot_20k
    an = analyse(pts)
    alpha = extract(an).alpha
    before, _ = S.make_manifold(an.tri, an.dual, S.carve(an.dual, alpha), alpha=alpha)
    after, removed = S.uncover(an.tri, before, depth=an.spacing, min_radius=1.5 * an.spacing, max_height=0.5 * alpha)
    assert removed > 0 and not (after & ~before).any()  # only removals
    # no removal splits a region (drop_small_regions reuses the regions found before uncover)
    _, was = S.solid_components(an.dual, before)
    count, now = S.solid_components(an.dual, after)
    assert len(set(zip(now[after].tolist(), was[after].tolist(), strict=True))) == count == len(np.unique(was[after]))
    deep = []
    for mask in (before, after):
        faces = S.boundary_facets(an.tri, mask)
        assert len(S.singular_edges(faces, len(an.points))) == 0
        assert len(S.singular_vertices(faces, len(an.points))) == 0
        mesh, _ = compact(written_points(an.tri, an.points, an.axes), faces, "spot")
        assert mesh.to_manifold()[1] == "NoError"
        deep.append(int((point_mesh_distance(mesh, an.points) > 0.005 * truth.scale).sum()))
    assert deep[1] < deep[0] / 3, deep


@pytest.mark.parametrize("cloud", ["spot", "cube", "grid", "planar"])
def test_qhull_options_give_scipys_default_triangulation(cloud: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Q5 (no outer-plane correction) must not change a single simplex."""
    from scipy.spatial import Delaunay

    monkeypatch.setenv("PRINTPREP_DELAUNAY", "qhull")
    from printprep.mca.delaunay import QHULL_OPTIONS

    if cloud == "spot":
        pts, _ = surface_sample("c3d_spot.obj", 8_000)
    elif cloud == "cube":
        pts, _ = surface_sample("trimesh_20mm-xyz-cube.stl", 8_000)
    elif cloud == "grid":  # exactly cospherical and coplanar everywhere
        g = np.arange(12.0)
        pts = np.stack(np.meshgrid(g, g, g), axis=-1).reshape(-1, 3)
    else:
        pts = np.column_stack([np.random.default_rng(4).random((3_000, 2)), np.zeros(3_000)])
    tri = analyse(pts).tri  # the planar cloud is triangulated in its plane (2D)
    assert tri.dim == (2 if cloud == "planar" else 3)
    ref = Delaunay(tri.coords)  # scipy's defaults, on the same (perturbed) coordinates

    def canonical(s: np.ndarray) -> np.ndarray:
        s = np.sort(s, axis=1)
        return s[np.lexsort(s.T[::-1])]

    assert "Q5" in QHULL_OPTIONS
    np.testing.assert_array_equal(canonical(tri.simplices), canonical(ref.simplices.astype(np.int64)))


@pytest.mark.parametrize("mesh_name", ["trimesh_teapot.stl", "trimesh_bunny_zipper_res2.ply", "trimesh_20mm-xyz-cube.stl"])
def test_local_looks_leave_nothing_singular_on_the_whole_surface(mesh_name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """make_manifold looks at the whole surface once, then only near its flips (see its
    docstring); a whole-surface look at the final solid must find nothing. The teapot and the
    bunny take 40-80 rounds of local fixes."""
    pts, _ = surface_sample(mesh_name, 20_000, noise=1e-4)
    an = analyse(pts)
    res = extract(an)
    faces = res.mesh.faces
    assert len(S.singular_edges(faces, len(res.mesh.vertices))) == 0
    assert len(S.singular_vertices(faces, len(res.mesh.vertices))) == 0
    rounds = []
    orig = manifold_repair._singular

    def counting(tri, solid, star, near):  # type: ignore[no-untyped-def]
        rounds.append(near is None)
        return orig(tri, solid, star, near)

    monkeypatch.setattr(manifold_repair, "_singular", counting)
    S.make_manifold(an.tri, an.dual, S.carve(an.dual, res.alpha), alpha=res.alpha, carved=True)
    assert rounds.count(True) == 1 and len(rounds) > 3  # one whole-surface look, then local ones


def test_singular_vertices_finds_a_pinch() -> None:
    """Two closed tetrahedron surfaces touching at one vertex: that vertex has two fans."""
    from printprep.mca import singular_vertices

    tet = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    assert len(singular_vertices(tet, 4)) == 0
    two = np.vstack([tet, tet + 3])  # vertex 3 is shared by both
    np.testing.assert_array_equal(singular_vertices(two, 7), [3])


def test_auto_alpha_comes_down_to_where_the_carving_seals() -> None:
    """The ladder's first sealed rung over-shoots the sealing alpha by up to half a spacing; the
    chosen alpha is the step in between where the solid's volume jumps (Spot 20k, seed 7: 4.6
    spacings against the rung's 5.0; 99th percentile 0.38% against 0.47% of the diagonal)."""
    from printprep.mca.alpha import PLATEAU_TOLERANCE

    pts, truth = surface_sample("c3d_spot.obj", 20_000, seed=7)
    an = analyse(pts)
    res = extract(an)
    ladder = res.stats["ladder"]
    assert ladder[-1].get("sealing") and res.alpha == ladder[-1]["alpha"]
    rungs = [r for r in ladder if not r.get("sealing")]
    below = max(r["alpha"] for r in rungs if r["alpha"] < res.alpha)
    assert below < res.alpha < 5.0 * an.spacing
    # just below the chosen alpha the carving still leaks; at it, the solid holds the plateau's volume
    leak = float(an.tri.size[S.carve(an.dual, np.nextafter(res.alpha, 0))].sum())
    sealed = float(an.tri.size[S.carve(an.dual, res.alpha)].sum())
    assert leak < (1 - PLATEAU_TOLERANCE) * rungs[-1]["volume"] <= sealed
    p99, _ = _check_solid(res, truth, pts, volume_rel=0.01)
    assert p99 < 0.004


def _torus(n: int, seed: int) -> tuple[np.ndarray, object]:
    import trimesh

    truth = trimesh.creation.torus(40, 14, major_sections=256, minor_sections=128)
    return trimesh.sample.sample_surface(truth, n, seed=seed)[0], truth


@pytest.mark.parametrize(("n", "seed"), [(10_000, 2), (20_000, 6)])
def test_a_singular_edge_on_the_convex_hull_is_mended_not_dug_into(n: int, seed: int) -> None:
    """Round a singular edge between two points of the convex hull the exterior is an empty run, though solid
    simplices hold both hull facets there: the inner empty run is filled. Without it, make_manifold carved the
    smaller solid run, and went on digging to the tube's core (these samples: the surface up to 8.1% and 8.7%
    of the diagonal from the torus, in 90 and 234 rounds)."""
    pts, truth = _torus(n, seed)
    rounds = Counter()
    original = manifold_repair._singular

    def counted(*args: object) -> object:
        rounds["n"] += 1
        return original(*args)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(manifold_repair, "_singular", counted)
        res = mesh_cloud(pts)
    p99, _ = _check_solid(res, truth, pts, volume_rel=0.005)
    assert p99 < 0.002 and rounds["n"] <= 12  # (0.071% and 0.031%, in 5 and 7 rounds)


def test_a_solid_where_the_carving_leaks_is_the_cut_and_at_autos_alpha_is_autos() -> None:
    """Below the alpha where auto's carving seals, the carving leaks into the part and leaves a crust; the
    solid there is the minimum cut's, found once per cloud and built without carving the crust. At auto's own
    alpha, ``--solid`` gives auto's surface, face for face (pockets and creases included)."""
    pts, _ = _torus(6_000, 1)
    an = analyse(pts)
    auto = extract(an)
    faces = lambda r: {tuple(f) for f in np.sort(r.point_index[r.mesh.faces], axis=1)}  # noqa: E731
    again = extract(an, alpha=float(auto.alpha), solid=True)
    assert faces(again) == faces(auto) and again.stats["simplices_in_pockets"] == auto.stats["simplices_in_pockets"]
    leaking = [r["alpha"] for r in auto.stats["ladder"] if r["alpha"] < auto.alpha]
    assert leaking
    an.cut = S.find_cut(an.tri, an.dual)  # (as printprep view's helper finds it)
    assert an.cut is not None
    built = Counter()
    original = S.algorithm.make_manifold

    def counted(*args: object, **kwargs: object) -> object:
        built["carved" if kwargs.get("carved") else "cut"] += 1
        return original(*args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(S.algorithm, "make_manifold", counted)
        mp.setattr(S.algorithm, "cut_solid", lambda *a: pytest.fail("the cut is found once per cloud"))
        res = extract(an, alpha=leaking[0], solid=True)
    assert built == {"cut": 1} and res.stats["sealed_by_cut"]
    assert res.stats["fidelity"]["points_off"] == 0 and validate(res.mesh).printable


def test_the_cut_votes_each_point_in_front_and_behind_it() -> None:
    """``seal._front_and_behind``: for each point, the first tetrahedron round it (in the vertex star's order)
    whose centroid lies furthest along the point's normal, and the first furthest against it, as a plain
    loop over the points finds them."""
    from printprep.mca import seal

    pts = sphere_points(1500, seed=3)
    an = analyse(pts)
    star = manifold_repair.VertexStar(an.tri)
    normals = seal.oriented_normals(an.tri)
    front, behind = seal._front_and_behind(an.tri, normals, star)
    tri = an.tri
    want_front, want_behind = [], []
    for v in range(len(tri.coords)):
        tets = star.order[star.ptr[v]:star.ptr[v + 1]]
        d = tri.coords[tri.simplices[tets]].mean(axis=1) - tri.coords[v]
        along = np.where(tri.flat[tets], 0.0, (d / np.linalg.norm(d, axis=1, keepdims=True)) @ normals[v])
        want_front.append(tets[np.argmax(along)])
        want_behind.append(tets[np.argmin(along)])
    assert np.array_equal(front, want_front) and np.array_equal(behind, want_behind)
