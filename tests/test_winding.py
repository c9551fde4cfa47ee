"""Self-intersections resolved by the arrangement and the winding number (printprep.winding, the
repair ladder's winding step)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from printprep.io import read_mesh
from printprep.mesh import Mesh
from printprep.repair import repair
from printprep.validate import validate
from printprep.winding import close_openings, winding_solid

from conftest import MESHES, REFINED_FILL, invoke


@pytest.fixture(scope="module")
def crossing() -> tuple[Mesh, Mesh, object]:
    """manifold's self_intersectA: closed and consistently wound, 334 faces crossing."""
    mesh, _ = read_mesh(MESHES / "manifold_self_intersectA.obj")
    fixed, rep = repair(mesh)
    return mesh, fixed, rep


def test_a_closed_self_intersecting_part_is_printable_without_the_wrap(crossing) -> None:
    mesh, fixed, rep = crossing
    assert rep.before.count("self_intersections") == 334
    assert rep.after.printable, [c.detail for c in rep.after.failed]
    step = next(s for s in rep.steps if s.name == "winding")
    assert step.changes["crossing_pairs"] == 338 and step.changes["faces_split"] == 334
    assert "wrap" not in [s.name for s in rep.steps]
    man, status = fixed.to_manifold()
    assert status == "NoError" and man is not None


def test_the_solid_is_the_union_the_surface_winds_around(crossing) -> None:
    """Volume against libigl's exact self-union (winding number >= 1); the signed volume of the
    input counts the overlap twice, so it is larger."""
    from igl.copyleft import cgal

    mesh, fixed, _ = crossing
    union = cgal.mesh_boolean(mesh.vertices, mesh.faces, np.zeros((0, 3)), np.zeros((0, 3), np.int64), "union")
    exact = Mesh(union[0], union[1]).volume
    assert fixed.volume == pytest.approx(exact, rel=0.005)
    assert mesh.volume > exact * 1.02  # the overlap the input counted twice (0.148 against 0.1427)


def test_every_vertex_stays_on_the_input_surface(crossing) -> None:
    mesh, fixed, _ = crossing
    _, dist, _ = trimesh.proximity.closest_point(mesh.to_trimesh(), fixed.vertices)
    assert dist.max() < 0.0005 * mesh.diagonal


def test_faces_away_from_the_crossings_keep_their_vertices(crossing) -> None:
    mesh, fixed, _ = crossing
    from printprep import backend

    _, selected = backend.checks(mesh)
    crossing_points = mesh.vertices[mesh.faces[selected].ravel()]
    edge = np.median(np.linalg.norm(mesh.vertices[mesh.faces[:, 0]] - mesh.vertices[mesh.faces[:, 1]], axis=1))
    from scipy.spatial import cKDTree

    near, _ = cKDTree(crossing_points).query(mesh.vertices[mesh.faces].mean(axis=1))
    far = mesh.faces[near > 5 * edge]
    assert len(far) > 0.5 * len(mesh.faces)

    def triangles(m: Mesh, faces: np.ndarray) -> set[bytes]:
        corners = m.vertices[faces]
        return {np.sort(c.view("V24").ravel()).tobytes() for c in corners}

    # far from every crossing, faces are either kept exactly (same three vertices) or dropped whole
    # (they lie inside the other limb); none is moved or re-triangulated
    kept = triangles(fixed, fixed.faces)
    far_set = triangles(mesh, far)
    tree = trimesh.proximity.ProximityQuery(fixed.to_trimesh())
    on_surface = tree.signed_distance(mesh.vertices[far].mean(axis=1))
    outer = far[np.abs(on_surface) < 1e-9 * mesh.diagonal]
    assert len(outer) > 0.5 * len(far)
    assert triangles(mesh, outer) <= kept
    assert len(far_set & kept) == len(triangles(mesh, outer))


def test_an_open_box_is_closed_across_its_opening() -> None:
    """A box without its lid: the winding number inside is about 5/6, so the cap across the
    opening (two faces on its four rim vertices; a fan would add a centre and four faces) is kept
    and the solid is the whole box."""
    box = trimesh.creation.box(extents=(20, 10, 6))
    top = box.face_normals[:, 2] > 0.5
    open_box = Mesh(box.vertices, box.faces[~top])
    closed, openings = close_openings(open_box)
    assert openings == 1 and len(closed.faces) == len(open_box.faces) + 2 and len(closed.vertices) == len(open_box.vertices)
    fanned, _ = close_openings(open_box, fill=False)
    assert len(fanned.faces) == len(open_box.faces) + 4 and len(fanned.vertices) == len(open_box.vertices) + 1
    solid, info = winding_solid(open_box)
    assert info["openings_closed"] == 1 and info["openings_fanned"] == 0 and info["cap_faces_kept"] == 2
    check = validate(solid)
    assert check.count("boundary_edges") == 0 and solid.volume == pytest.approx(1200.0, rel=1e-9)


def test_an_opening_is_capped_by_its_least_area_triangulation() -> None:
    """A twisted quadrilateral has two triangulations of different area: the smaller is taken; a flat
    hexagon's cap has the hexagon's area, in four faces on its six vertices."""
    from printprep.winding import _least_area_fill

    quad = np.array([[0, 0, 0], [4, 0, 0], [4, 1, 1], [0, 1, 0]], float)

    def area(v: np.ndarray, f: np.ndarray) -> float:
        return float(0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum())

    splits = [np.array([[0, 1, 2], [0, 2, 3]]), np.array([[1, 2, 3], [1, 3, 0]])]
    cap = _least_area_fill(quad, [0, 1, 2, 3])
    assert cap is not None and area(quad, cap) == pytest.approx(min(area(quad, s) for s in splits))
    assert area(quad, splits[0]) != pytest.approx(area(quad, splits[1]))
    t = np.linspace(0, 2 * np.pi, 6, endpoint=False)
    hexagon = np.stack([np.cos(t), np.sin(t), np.zeros(6)], axis=1)
    cap = _least_area_fill(hexagon, list(range(6)))
    assert cap is not None and len(cap) == 4 and set(cap.ravel()) == set(range(6))
    assert area(hexagon, cap) == pytest.approx(1.5 * np.sqrt(3))


def test_a_rim_that_touches_itself_is_capped_as_two_cycles_and_an_open_one_by_its_chord() -> None:
    from printprep.winding import _cycles

    bowtie = _cycles(np.array([0, 1, 2, 0, 3, 4]), np.array([1, 2, 0, 3, 4, 0]))
    assert bowtie is not None and sorted(sorted(c) for c in bowtie) == [[0, 1, 2], [0, 3, 4]]
    chain = _cycles(np.array([0, 1, 2]), np.array([1, 2, 3]))
    assert chain is not None and len(chain) == 1 and sorted(chain[0]) == [0, 1, 2, 3]
    assert _cycles(np.array([0]), np.array([1])) is None  # one edge: nothing to span
    assert _cycles(np.array([0, 0, 0]), np.array([1, 2, 3])) is None  # four ends


def test_two_interpenetrating_boxes_in_one_shell_become_their_union() -> None:
    """Two boxes glued into one shell by a shared corner vertex pass through each other: the
    result is the union (volume 2 x 1000 - 125), closed and printable after the ladder."""
    a = trimesh.creation.box(extents=(10, 10, 10))
    b = trimesh.creation.box(extents=(10, 10, 10))
    b.apply_translation((5, 5, 5))
    mesh = Mesh(np.vstack([a.vertices, b.vertices]), np.vstack([a.faces, b.faces + len(a.vertices)]))
    solid, info = winding_solid(mesh)
    assert info["crossing_pairs"] > 0 and info["solid_cells"] >= 1
    assert solid.volume == pytest.approx(2000.0 - 125.0, rel=1e-9)
    assert validate(solid).count("self_intersections") == 0


def test_a_triangle_soup_is_refused_in_one_line(runner, tmp_path) -> None:
    src = MESHES / "trimesh_soup.stl"
    before = src.read_bytes()
    out = tmp_path / "soup.stl"
    result = invoke(runner, "repair", src, "-o", out)
    assert result.exit_code == 3, result.output
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "100 separate pieces" in lines[0] and "no solid is meant" in lines[0]
    assert not out.exists() and src.read_bytes() == before


def test_folds_a_hole_fill_left_are_retriangulated_from_the_same_vertices(monkeypatch) -> None:
    """The Stanford zipper bunny: after its holes are closed PyMeshLab flags 19 faces as crossing where CGAL's
    exact test finds none (folds of the fill). The refill step re-triangulates them and one ring of
    neighbours from the same vertices; the part is printable and nothing else moves."""
    import printprep.repair as rp
    from printprep import backend

    mesh, _ = read_mesh(MESHES / "trimesh_bunny_zipper_res2.ply")
    monkeypatch.setattr(rp, "HOLE_VARIANTS", REFINED_FILL)
    with monkeypatch.context() as m:
        m.setattr(rp, "_refill", lambda *a, **k: None)
        m.setattr(rp, "_rebuild_from_soup", lambda *a, **k: None)  # the other way out, when the ladder fails
        before, rep = repair(mesh)
    assert not rep.after.printable and [c.name for c in rep.after.failed] == ["self_intersections"]
    assert backend.exact_crossings(before) == 0
    name, _, after, changes = rp._refill(before, rep.after, max_hole_edges=rp.MAX_HOLE_EDGES)
    assert name == "refill" and validate(after).printable
    assert changes["flagged_faces"] == rep.after.count("self_intersections") and changes["faces_replaced"] <= 0.01 * len(before.faces)
    # no vertex moves: every vertex of the result is one of the mesh's, exactly
    old = {row.tobytes() for row in before.vertices}
    assert all(row.tobytes() in old for row in after.vertices)
    assert abs(after.volume / before.volume - 1) < 1e-3
    assert rp._shared_faces(before, after) == len(before.faces) - changes["faces_replaced"]
    final, rep2 = repair(mesh)  # the ladder runs it itself, without --wrap
    assert rep2.after.printable and [s.name for s in rep2.steps][-1] == "refill"
    assert final.volume == pytest.approx(after.volume, rel=1e-3)



@pytest.mark.parametrize("name", ["trimesh_bunny_zipper_res2.ply", "trimesh_wallhole.obj"])
def test_holes_are_filled_without_new_vertices_off_the_input(name: str) -> None:
    """The zipper bunny's holes and the wallhole's: a plain fill, the crossings it makes resolved by the
    winding step, so every vertex of the printable result lies on the input's surface (the refined fill put
    14 of the zipper's 2.4% of the diagonal away)."""
    from printprep.analysis.deviation import point_mesh_distance

    mesh, _ = read_mesh(MESHES / name)
    out, rep = repair(mesh)
    assert rep.after.printable, [c.detail for c in rep.after.failed]
    assert not next(s for s in rep.steps if s.name == "holes").changes["refined_fill"]
    assert point_mesh_distance(mesh, out.vertices).max() < 1e-6 * mesh.diagonal


def test_the_refill_leaves_a_real_crossing_to_the_winding_step() -> None:
    import printprep.repair as rp

    a, b = trimesh.creation.box(extents=(2, 2, 2)), trimesh.creation.box(extents=(2, 2, 2))
    b.apply_translation((1, 0.5, 0.3))
    both = Mesh(np.vstack([a.vertices, b.vertices]), np.vstack([a.faces, b.faces + len(a.vertices)]))
    val = validate(both)
    assert val.count("self_intersections") > 0 and val.count("boundary_edges") == 0
    assert rp._refill(both, val, max_hole_edges=rp.MAX_HOLE_EDGES) is None


def test_open_pieces_that_cross_are_rebuilt_from_a_soup() -> None:
    """The VW beetle: open (296 boundary edges), 47 non-manifold edges, 78 crossing face pairs between its
    pieces. The ladder alone mangles it (hole fills across crossing pieces); rebuilt from the faces as a soup
    (the region they wind around, openings capped on their rims) and then repaired, it is printable without
    the wrap, its volume that of the winding solid, every vertex on the input surface (within 0.05% of the
    diagonal; a fan's centre lay 16% off it across the open side), and the report says it was rebuilt."""
    mesh, _ = read_mesh(MESHES / "c3d_beetle.obj")
    solid, info = winding_solid(mesh)
    fixed, rep = repair(mesh)
    assert rep.after.printable
    first = rep.steps[0]
    assert first.name == "soup" and "rebuilt from a soup" in first.action and first.changes["crossing_pairs"] == info["crossing_pairs"] > 0
    assert fixed.volume == pytest.approx(solid.volume, rel=0.005)
    t = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    _, d, _ = trimesh.proximity.closest_point(t, fixed.vertices)
    assert info["openings_fanned"] < info["openings_closed"] and first.changes["openings_fanned"] == info["openings_fanned"]
    assert "capped" in first.action
    assert (d <= 0.0005 * mesh.diagonal).all()


def test_open_bodies_that_cross_and_touch_are_rebuilt_and_settled() -> None:
    """assimp's Wuson: 51 open bodies that cross (409 faces flagged). Its winding solid is exact but, rounded
    to doubles, touches itself along 18 edges and holds faces of nanometre edges that PyMeshLab reads as
    crossing; settled (split there, slivers collapsed, the copies moved 1e-6 of the diagonal apart) it is
    printable without the wrap, with the winding solid's volume (of the caps the step says it used), every
    vertex within 0.05% of the diagonal of the input surface (fans' centres pulled in)."""
    mesh, _ = read_mesh(MESHES / "assimp_Wuson.stl")
    fixed, rep = repair(mesh)
    assert rep.after.printable, [c.detail for c in rep.after.failed]
    assert [s.name for s in rep.steps][0] == "soup" and "wrap" not in [s.name for s in rep.steps]
    solid, info = winding_solid(mesh, fill=rep.steps[0].changes["caps_on_rims"])
    settled = rep.steps[0].changes["settled"]
    assert settled["vertices_split"] > 0 and settled["vertices_moved_apart"] > 0
    assert fixed.volume == pytest.approx(solid.volume, rel=0.005)
    _, d, _ = trimesh.proximity.closest_point(trimesh.Trimesh(mesh.vertices, mesh.faces, process=False), fixed.vertices)
    if not info["caps_on_rims"]:  # the fans' centres, pulled in to within PULL of the diagonal of the input
        pulled = [s for s in rep.steps if s.name == "pull"]
        assert len(pulled) == 1 and pulled[0].changes["vertices_pulled"] > 0
        assert abs(pulled[0].changes["volume_after_mm3"] / pulled[0].changes["volume_before_mm3"] - 1) < 1e-4
    assert (d <= 0.0005 * mesh.diagonal).all()


@pytest.mark.parametrize(("offset", "split", "moved"), [((1, 1, 0), 2, 4), ((1, 1, 1), 1, 2)], ids=["edge", "corner"])
def test_two_solids_touching_along_an_edge_or_at_a_corner_are_moved_apart_by_a_hair(offset, split, moved) -> None:
    """Two unit cubes sharing one edge (four faces on it) or one corner (a pinched vertex): split there, the
    copies moved apart, printable; the volume and every vertex where they were, within 1e-5 of the diagonal."""
    from printprep.settle import settle

    a = trimesh.creation.box(extents=(1, 1, 1))
    b = trimesh.creation.box(extents=(1, 1, 1))
    b.apply_translation(offset)
    corners, index = np.unique(np.vstack([a.vertices, b.vertices]), axis=0, return_inverse=True)
    both = Mesh(corners, index.ravel()[np.vstack([a.faces, b.faces + len(a.vertices)])])
    assert not validate(both).printable
    settled = settle(both, both)
    assert settled is not None
    out, info, check = settled
    assert check.printable and validate(out).printable and info["vertices_split"] == split and info["vertices_moved_apart"] == moved
    assert out.volume == pytest.approx(2.0, rel=1e-5)
    shift, _ = cKDTree(corners).query(out.vertices)
    assert 0 < shift.max() < 1e-5 * both.diagonal


def test_a_part_pushed_through_itself_is_printable_without_the_wrap() -> None:
    """Spot with its front quarter pushed back into its body (one closed shell, 137 faces flagged): the winding
    solid, settled, is printable, with the winding solid's volume and every vertex on the input surface."""
    spot, _ = read_mesh(MESHES / "c3d_spot.obj")
    v = spot.vertices.copy()
    ax = int(np.argmax(np.ptp(v, axis=0)))  # along its length
    lo, length = v[:, ax].min(), np.ptp(v[:, ax])
    v[:, ax] -= 0.35 * length * np.clip((v[:, ax] - lo - 0.75 * length) / (0.25 * length), 0, 1)
    pushed = Mesh(v, spot.faces)
    assert validate(pushed).count("self_intersections") > 100
    fixed, rep = repair(pushed)
    assert rep.after.printable, [c.detail for c in rep.after.failed]
    assert [s.name for s in rep.steps] == ["winding"] and "settled" in rep.steps[0].changes
    assert fixed.volume == pytest.approx(winding_solid(pushed)[0].volume, rel=0.005)
    _, d, _ = trimesh.proximity.closest_point(pushed.to_trimesh(), fixed.vertices)
    assert d.max() < 0.0005 * pushed.diagonal


@pytest.mark.parametrize("name", ["manifold_self_intersectA.obj", "assimp_Wuson.stl", "c3d_beetle.obj"])
def test_remeshing_the_crossing_faces_alone_gives_the_arrangement_of_all(name) -> None:
    """The arrangement remeshes only the faces that cross and the ring round them: the same faces (by vertex
    positions), cells, births and crossing pairs as CGAL remeshing every face."""
    from igl.copyleft import cgal

    from printprep import backend
    from printprep.mesh import face_areas

    mesh, _ = read_mesh(MESHES / name)
    closed, _ = close_openings(Mesh(mesh.vertices, mesh.faces[face_areas(mesh.vertices, mesh.faces) > 0]))
    vv, ff, pairs, birth, unique = cgal.remesh_self_intersections(closed.vertices, closed.faces, stitch_all=True)
    ff = unique[ff]
    proper = (ff[:, 0] != ff[:, 1]) & (ff[:, 1] != ff[:, 2]) & (ff[:, 0] != ff[:, 2])
    ff, birth = ff[proper], birth[proper]
    used, inverse = np.unique(ff.ravel(), return_inverse=True)
    vv, ff = vv[used], inverse.reshape(-1, 3)
    n_cells, _ = cgal.extract_cells(vv, ff)
    v2, f2, birth2, n_cells2, _, pairs2 = backend.arrangement(closed)

    def triangles(v: np.ndarray, f: np.ndarray) -> list[bytes]:
        return sorted(np.sort(c.view("V24").ravel()).tobytes() for c in v[f])

    assert triangles(vv, ff) == triangles(v2, f2)
    assert (n_cells2, pairs2) == (n_cells, len(pairs)) and np.array_equal(np.sort(birth2), np.sort(birth))


def test_a_small_cell_after_a_large_one_is_labelled_by_its_own_probes() -> None:
    """A cell of tiny faces whose probes all read winding number 1, after a cell of large faces reading 0: it is
    solid (one running sum over all cells used to lose its areas against the large cell's and read that cell)."""
    from printprep.winding import _cell_inside

    side = np.array([1, 1, 1, 2, 2, 2])
    w = np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])
    weight = np.array([1e6, 1e6, 1e6, 1e-12, 1e-12, 1e-12])
    assert list(_cell_inside(w, side, weight, 3)) == [False, False, True]


def test_the_probes_read_do_not_depend_on_the_order_of_the_faces() -> None:
    """Above CELL_PROBES a cell's probes are drawn by a hash of their positions: the same probes, in any order;
    beside faces of no area none, and without a warning."""
    import warnings

    from printprep.winding import CELL_PROBES, _sample

    rng = np.random.default_rng(1)
    n = 3 * CELL_PROBES
    probes, weight, side = rng.random((n, 3)), rng.random(n), np.ones(n, dtype=np.int64)
    weight[:50] = 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pick, _ = _sample(side, weight, probes, 2)
    assert pick.min() >= 50
    shuffle = rng.permutation(n)
    again, _ = _sample(side[shuffle], weight[shuffle], probes[shuffle], 2)
    assert len(pick) == CELL_PROBES
    assert sorted(map(tuple, probes[pick])) == sorted(map(tuple, probes[shuffle][again]))


def test_the_arrangement_started_beside_validation_changes_nothing(crossing, monkeypatch) -> None:
    """A closed part's arrangement starts while its validation runs (the two cores): the repair is the
    one computed after it, vertex for vertex, and no child is left running, whether it was used (the
    crossing part) or not (a printable part)."""
    import multiprocessing

    import printprep.repair as ladder

    mesh, fixed, _ = crossing
    used: list[bool] = []
    of = ladder._Early.of
    monkeypatch.setattr(ladder._Early, "of", lambda self, m: used.append((value := of(self, m)) is not None) or value)
    again, _ = repair(mesh)
    assert True in used  # the winding step took the early arrangement
    assert np.array_equal(again.vertices, fixed.vertices) and np.array_equal(again.faces, fixed.faces)
    monkeypatch.setattr(ladder._Early, "start", classmethod(lambda cls, m: cls(m, None)))
    after, _ = repair(mesh)
    assert np.array_equal(after.vertices, fixed.vertices) and np.array_equal(after.faces, fixed.faces)
    monkeypatch.undo()
    cube, _ = read_mesh(MESHES / "trimesh_20mm-xyz-cube.stl")
    out, rep = repair(cube)
    assert not rep.steps and out is cube
    assert not multiprocessing.active_children()


def test_a_cell_thinner_than_the_probes_offset_takes_the_label_of_the_cells_around_it() -> None:
    """Two nested boxes bound a shell cell between them. Labelled solid with outside cells on both sides, a
    shell thinner than the probes' offset (they read the cells beyond it) becomes outside; a thick shell keeps
    its label."""
    from printprep.winding import OFFSET, _thin_cells_follow

    def nested(gap: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        outer, inner = trimesh.creation.box(extents=(1, 1, 1)), trimesh.creation.box(extents=(1 - 2 * gap,) * 3)
        vv = np.vstack([outer.vertices, inner.vertices])
        ff = np.vstack([outer.faces, inner.faces + len(outer.vertices)])
        # each face's positive side (its normal, outward) and negative side: 0 outside, 1 the shell, 2 within
        cells = np.vstack([np.tile([0, 1], (len(outer.faces), 1)), np.tile([1, 2], (len(inner.faces), 1))])
        return vv, ff, cells

    labels = np.array([False, True, False])
    diagonal = np.sqrt(3.0)
    thin = _thin_cells_follow(labels, *nested(1e-3 * OFFSET), 3, OFFSET * diagonal)
    thick = _thin_cells_follow(labels, *nested(0.1), 3, OFFSET * diagonal)
    assert thin.tolist() == [False, False, False] and thick.tolist() == [False, True, False]


def test_two_solids_on_one_edge_are_split_there_by_the_angle_of_their_faces() -> None:
    """Two cubes sharing one edge (four faces on it, two of each cube): each cube gets an edge of its own, the
    faces round it paired by angle (each with the next across its own inside); no vertex moves."""
    from printprep.settle import _split_touching
    from printprep.validate import edge_topology

    a = trimesh.creation.box(extents=(1, 1, 1))
    b = trimesh.creation.box(extents=(1, 1, 1))
    b.apply_translation((1, 1, 0))
    corners, index = np.unique(np.vstack([a.vertices, b.vertices]), axis=0, return_inverse=True)
    both = Mesh(corners, index.ravel()[np.vstack([a.faces, b.faces + len(a.vertices)])])
    assert (edge_topology(both.faces, len(both.vertices))["counts"] > 2).sum() == 1
    split = _split_touching(both)
    assert split is not None and len(split.vertices) == len(both.vertices) + 2
    assert (edge_topology(split.faces, len(split.vertices))["counts"] == 2).all()
    assert np.array_equal(np.unique(split.vertices, axis=0), corners)
    assert split.to_manifold()[1] == "NoError" and len(split.to_manifold()[0].decompose()) == 2
    assert split.volume == pytest.approx(2.0)


def test_a_fans_centre_is_pulled_to_the_input_where_the_part_still_validates() -> None:
    """A box without its lid, capped by a fan: the fan's centre lies 5 mm off the input (half the box's
    width from its rim). Pulled toward its nearest point of the input to PULL x the diagonal, the cap stays
    flat: the same volume, printable, every vertex within PULL of the input."""
    import printprep.repair as rp

    box = trimesh.creation.box(extents=(20, 10, 6))
    open_box = Mesh(box.vertices, box.faces[box.face_normals[:, 2] < 0.5])
    fanned, _ = close_openings(open_box, fill=False)
    check = validate(fanned)
    assert check.printable
    pulled = rp._pull_in(open_box, fanned, check)
    assert pulled is not None
    out, after, step = pulled
    assert after.printable and step.name == "pull" and step.changes["vertices_pulled"] == 1
    assert step.changes["farthest_before_mm"] == pytest.approx(5.0)
    assert out.volume == pytest.approx(1200.0, rel=1e-9)
    _, d, _ = trimesh.proximity.closest_point(trimesh.Trimesh(open_box.vertices, open_box.faces, process=False), out.vertices)
    assert d.max() <= rp.PULL * open_box.diagonal * (1 + 1e-9)
