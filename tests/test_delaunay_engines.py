"""HXT (Gmsh, the default) and TetGen (MeshPy, an optional extra) against Qhull: the same tetrahedra
(TetGen: wherever they have volume), and the same solid, so printprep may take whichever loads."""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest
import trimesh

from printprep.errors import BackendError, InputError
from printprep.io import read_cloud
from printprep.mca import analyse, delaunay, mesh_cloud
from printprep.mca.delaunay import delaunay_engine

from conftest import EXAMPLE, invoke, surface_sample
from shapes import dovetail_block

# the tests that need TetGen or a loading Gmsh say so; the others (the allocator switches) run everywhere
needs_tetgen = pytest.mark.skipif(importlib.util.find_spec("meshpy") is None, reason="MeshPy (printprep[tetgen]) is not installed")
needs_hxt = pytest.mark.skipif(delaunay._gmsh_missing() is not None, reason=f"Gmsh does not load here: {delaunay._gmsh_missing()}")


def _canonical(s: np.ndarray) -> np.ndarray:
    s = np.sort(s, axis=1)
    return s[np.lexsort(s.T[::-1])]


def _both(monkeypatch: pytest.MonkeyPatch, points: np.ndarray, fn=analyse, other: str = "tetgen"):  # type: ignore[no-untyped-def]
    out = {}
    for engine in ("qhull", other):
        monkeypatch.setenv("PRINTPREP_DELAUNAY", engine)
        out[engine] = fn(points)
    return out["qhull"], out[other]


def _neighbours_hold(tri) -> None:  # type: ignore[no-untyped-def]
    """Qhull's convention: the neighbour opposite vertex j holds the other three, -1 across the hull."""
    t, nb = tri.simplices, tri.neighbors
    for j in range(4):
        inner = nb[:, j] >= 0
        facet = np.delete(t, j, axis=1)[inner]
        assert all((t[nb[inner, j]] == facet[:, [k]]).any(axis=1).all() for k in range(3))
        assert (nb[nb[inner, j]] == np.flatnonzero(inner)[:, None]).any(axis=1).all()  # and back


@needs_hxt
@pytest.mark.parametrize(("mesh_name", "noise"), [("c3d_spot.obj", 0.0), ("trimesh_20mm-xyz-cube.stl", 0.0), ("c3d_spot.obj", 2e-4)])
def test_hxt_gives_qhulls_tetrahedra_every_one(monkeypatch: pytest.MonkeyPatch, mesh_name: str, noise: float) -> None:
    """On the perturbed coordinates both are exact Delaunay tetrahedralizations of the whole hull: the same
    tetrahedra, flat ones (the cube's coplanar samples) too, and the same neighbours."""
    pts, _ = surface_sample(mesh_name, 8_000, noise=noise)
    a, b = _both(monkeypatch, pts, other="hxt")
    assert (a.tri.engine, b.tri.engine) == ("qhull", "hxt")
    np.testing.assert_array_equal(a.tri.coords, b.tri.coords)
    np.testing.assert_array_equal(_canonical(a.tri.simplices), _canonical(b.tri.simplices))
    _neighbours_hold(b.tri)
    assert (b.tri.neighbors < 0).sum() == (a.tri.neighbors < 0).sum()  # the same convex hull

    def adjacency(tri) -> set[frozenset[tuple[int, ...]]]:  # type: ignore[no-untyped-def]
        rows = np.sort(tri.simplices, axis=1)
        i, j = np.nonzero(tri.neighbors >= 0)
        return {frozenset((tuple(rows[x]), tuple(rows[y]))) for x, y in zip(i, tri.neighbors[i, j], strict=True)}

    assert adjacency(a.tri) == adjacency(b.tri)


@needs_hxt
def test_hxt_neighbours_past_two_million_points_take_the_two_key_sort() -> None:
    """Below 2^21 points a facet is one 63-bit key; above, two keys. Both give the same neighbours."""
    pts = np.random.default_rng(11).random((3_000, 3))
    simplices, neighbours = delaunay._hxt(pts)
    np.testing.assert_array_equal(delaunay._neighbours(simplices, 1 << 22), neighbours)
    np.testing.assert_array_equal(delaunay._neighbours(simplices + (1 << 21), (1 << 22) + 3_000), neighbours)
    assert (np.diff(simplices, axis=1) > 0).all()  # rows ascending, as _neighbours needs


@needs_hxt
@pytest.mark.parametrize("cloud", ["kitten", "spot", "cube"])
def test_hxt_gives_the_same_solid(monkeypatch: pytest.MonkeyPatch, cloud: str) -> None:
    if cloud == "kitten":
        pts = read_cloud(EXAMPLE).points
    else:
        pts = surface_sample("c3d_spot.obj" if cloud == "spot" else "trimesh_20mm-xyz-cube.stl", 20_000)[0]
    a, b = _both(monkeypatch, pts, mesh_cloud, other="hxt")
    assert (a.delaunay, b.delaunay) == ("qhull", "hxt")
    assert a.alpha == b.alpha
    assert set(map(tuple, _canonical(a.mesh.faces))) == set(map(tuple, _canonical(b.mesh.faces)))


def test_hxt_gives_the_same_tunnelled_solid(monkeypatch: pytest.MonkeyPatch) -> None:
    """A partial scan whose solid is tunnelled to its buried samples (the dovetail block, base unscanned, noisy):
    among the cheapest ends of a tunnel, the first in the engine's numbering was taken, and 13 of 557 tunnels
    went another way (118 of 60k faces differed)."""
    tm = dovetail_block()
    pts, _ = trimesh.sample.sample_surface(tm, 50_000, seed=1)
    pts = pts + np.random.default_rng(2).normal(scale=0.0002 * tm.scale, size=pts.shape)
    pts = pts[pts[:, 2] > np.quantile(pts[:, 2], 0.08)]
    a, b = _both(monkeypatch, pts, mesh_cloud, other="hxt")
    assert a.stats.get("simplices_tunnelled", 0) > 0 and a.stats.get("simplices_tunnelled") == b.stats.get("simplices_tunnelled")
    assert set(map(tuple, _canonical(a.mesh.faces))) == set(map(tuple, _canonical(b.mesh.faces)))


@needs_hxt
def test_when_hxt_fails_an_automatic_choice_goes_to_qhull(monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str]) -> None:
    """Gmsh gives no tetrahedra for coplanar points in 3D (and says so on its own terminal, which printprep
    silences). Chosen automatically, Qhull takes over; chosen by name, the error surfaces."""
    flat = np.column_stack([np.random.default_rng(3).random((200, 2)), np.zeros(200)])
    with pytest.raises(BackendError, match=r"HXT \(Gmsh\) could not triangulate"):
        delaunay._hxt(flat)
    assert "coplanar" not in capfd.readouterr().out
    cloud = np.random.default_rng(5).random((400, 3))
    start = delaunay._hxt_start
    monkeypatch.setattr(delaunay, "_hxt_start", lambda coords: start(flat))
    monkeypatch.setenv("PRINTPREP_DELAUNAY", "auto")
    assert analyse(cloud).tri.engine == "qhull"
    monkeypatch.setenv("PRINTPREP_DELAUNAY", "hxt")
    with pytest.raises(BackendError, match="PRINTPREP_DELAUNAY=qhull"):
        analyse(cloud)


@needs_tetgen
@pytest.mark.parametrize("mesh_name", ["c3d_spot.obj", "trimesh_20mm-xyz-cube.stl"])
def test_the_same_tetrahedra_wherever_they_have_volume(monkeypatch: pytest.MonkeyPatch, mesh_name: str) -> None:
    """Samples of flat CAD faces hold many coplanar fours: the two programs may tile those planes
    with different flat tetrahedra, and nothing else."""
    pts, _ = surface_sample(mesh_name, 8_000)
    a, b = _both(monkeypatch, pts)
    assert (a.tri.engine, b.tri.engine) == ("qhull", "tetgen")
    np.testing.assert_array_equal(a.tri.coords, b.tri.coords)

    def with_volume(tri) -> np.ndarray:  # type: ignore[no-untyped-def]
        q = tri.coords[tri.simplices]
        longest = np.max([np.linalg.norm(q[:, i] - q[:, j], axis=1) for i in range(4) for j in range(i + 1, 4)], axis=0)
        return _canonical(tri.simplices[6 * tri.size / tri.scale**3 > 1e-7 * longest**3])

    sa, sb = with_volume(a.tri), with_volume(b.tri)
    assert len(sa) > 0.5 * len(a.tri.simplices)
    np.testing.assert_array_equal(sa, sb)
    _neighbours_hold(b.tri)  # TetGen's neighbours follow Qhull's convention
    assert (b.tri.neighbors < 0).sum() == (a.tri.neighbors < 0).sum()  # the same convex hull


@needs_tetgen
@pytest.mark.parametrize("cloud", ["kitten", "spot", "cube"])
def test_the_same_solid(monkeypatch: pytest.MonkeyPatch, cloud: str) -> None:
    """Face for face the same. (With a perturbation of 1e-10 of the extent, four coplanar samples were
    nearly cospherical and the two tiled them differently: 4 of 36k faces of Spot, over a sliver.)"""
    if cloud == "kitten":
        pts = read_cloud(EXAMPLE).points
    else:
        pts = surface_sample("c3d_spot.obj" if cloud == "spot" else "trimesh_20mm-xyz-cube.stl", 20_000)[0]
    a, b = _both(monkeypatch, pts, mesh_cloud)
    assert (a.delaunay, b.delaunay) == ("qhull", "tetgen")
    fa, fb = _canonical(a.mesh.faces), _canonical(b.mesh.faces)
    assert len(fa) == len(fb) and a.alpha == b.alpha
    np.testing.assert_array_equal(np.unique(fa), np.unique(fb))
    assert abs(a.mesh.volume - b.mesh.volume) <= 1e-9 * abs(a.mesh.volume)
    assert set(map(tuple, fa)) == set(map(tuple, fb))


@needs_tetgen
@needs_hxt
def test_engine_choice(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PRINTPREP_DELAUNAY", "auto")
    assert delaunay_engine() == "hxt"  # Gmsh loads here
    monkeypatch.setenv("PRINTPREP_DELAUNAY", "cgal")
    with pytest.raises(InputError, match="PRINTPREP_DELAUNAY='cgal'"):
        delaunay_engine()
    monkeypatch.setitem(sys.modules, "gmsh", None)  # as if Gmsh were not installed, or did not load
    monkeypatch.setenv("PRINTPREP_DELAUNAY", "auto")
    assert delaunay_engine() == "tetgen"
    monkeypatch.setenv("PRINTPREP_DELAUNAY", "hxt")
    with pytest.raises(InputError, match="PRINTPREP_DELAUNAY=hxt needs Gmsh"):
        delaunay_engine()
    monkeypatch.setitem(sys.modules, "meshpy.tet", None)  # as if MeshPy were not installed
    monkeypatch.setenv("PRINTPREP_DELAUNAY", "auto")
    assert delaunay_engine() == "qhull"
    monkeypatch.setenv("PRINTPREP_DELAUNAY", "tetgen")
    with pytest.raises(InputError, match=r"printprep\[tetgen\]"):
        delaunay_engine()


@needs_tetgen
def test_when_tetgen_fails_an_automatic_choice_goes_to_qhull(monkeypatch: pytest.MonkeyPatch) -> None:
    """TetGen stops with an error on coplanar points in 3D (planar clouds never reach it: they are
    triangulated in their plane). Chosen automatically, Qhull takes over; chosen by name, the
    error surfaces."""
    from printprep.mca import delaunay

    flat = np.column_stack([np.random.default_rng(3).random((200, 2)), np.zeros(200)])
    with pytest.raises(BackendError, match="TetGen could not triangulate"):
        delaunay._tetgen(flat)
    cloud = np.random.default_rng(5).random((400, 3))
    tetgen = delaunay._tetgen
    monkeypatch.setattr(delaunay, "_tetgen", lambda coords: tetgen(flat))
    monkeypatch.setitem(sys.modules, "gmsh", None)  # auto would take HXT first
    monkeypatch.setenv("PRINTPREP_DELAUNAY", "auto")
    assert analyse(cloud).tri.engine == "qhull"
    monkeypatch.setenv("PRINTPREP_DELAUNAY", "tetgen")
    with pytest.raises(BackendError, match="PRINTPREP_DELAUNAY=qhull"):
        analyse(cloud)
    assert analyse(flat).tri.engine == "qhull"  # planar: 2D, always Qhull


@needs_tetgen
def test_cli_says_which_delaunay(monkeypatch: pytest.MonkeyPatch, runner, tmp_path) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setenv("PRINTPREP_DELAUNAY", "tetgen")
    res = invoke(runner, "mesh", EXAMPLE, "-o", tmp_path / "k.stl")
    assert res.exit_code == 0, res.output
    assert "Delaunay by TetGen (MeshPy)" in res.output
    monkeypatch.setenv("PRINTPREP_DELAUNAY", "qhull")
    res = invoke(runner, "mesh", EXAMPLE, "-o", tmp_path / "k2.stl")
    assert "Delaunay by Qhull (scipy)" in res.output
    assert "Gmsh does not load" not in res.output  # Qhull was asked for
    monkeypatch.setenv("PRINTPREP_DELAUNAY", "auto")
    if delaunay._gmsh_missing() is None:
        res = invoke(runner, "mesh", EXAMPLE, "-o", tmp_path / "k3.stl")
        assert "Delaunay by HXT (Gmsh)" in res.output and "Gmsh does not load" not in res.output
    monkeypatch.setitem(sys.modules, "gmsh", None)  # as if Gmsh's system libraries were missing
    res = invoke(runner, "mesh", EXAMPLE, "-o", tmp_path / "k4.stl")
    assert res.exit_code == 0, res.output
    assert "Delaunay by TetGen (MeshPy)" in res.output
    assert "Gmsh does not load here" in res.output and "system libraries" in res.output


def test_no_huge_pages_turns_numpys_madvise_off_unless_the_user_chose(monkeypatch: pytest.MonkeyPatch) -> None:
    from printprep import no_huge_pages

    core = getattr(np, "_core", None) or np.core  # NumPy 2 and 1.26
    multiarray = core.multiarray  # type: ignore[attr-defined]
    if not hasattr(multiarray, "_get_madvise_hugepage"):
        pytest.skip("this NumPy has no huge-page switch")
    before = multiarray._get_madvise_hugepage()
    try:
        multiarray._set_madvise_hugepage(True)
        monkeypatch.setenv("NUMPY_MADVISE_HUGEPAGE", "1")
        no_huge_pages()
        assert multiarray._get_madvise_hugepage() is True  # the user's choice stands
        monkeypatch.delenv("NUMPY_MADVISE_HUGEPAGE")
        no_huge_pages()
        assert multiarray._get_madvise_hugepage() is False
    finally:
        multiarray._set_madvise_hugepage(before)


def test_keep_freed_memory_applies_on_glibc_unless_the_user_tuned_malloc(monkeypatch: pytest.MonkeyPatch) -> None:
    import platform

    from printprep import keep_freed_memory

    monkeypatch.setenv("MALLOC_ARENA_MAX", "2")
    assert keep_freed_memory() is False  # the user's own malloc settings stand
    monkeypatch.delenv("MALLOC_ARENA_MAX")
    for key in [k for k in __import__("os").environ if k.startswith("MALLOC_") or k == "GLIBC_TUNABLES"]:
        monkeypatch.delenv(key)
    on_glibc = platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"
    assert keep_freed_memory() is on_glibc
