"""The repair ladder on the real defective meshes, and the native-crash guard."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

from printprep import backend
from printprep.errors import BackendError
from printprep.io import read_mesh
from printprep.repair import repair

from conftest import MESHES, REFINED_FILL, invoke

REPAIRABLE = [
    "admesh_block_fill-holes-bad.stl",       # hole
    "admesh_block_nearby-bad.stl",           # gap
    "admesh_block_normal-directions-bad.stl",  # one face wound backwards
    "admesh_block_remove-unconnected-bad.stl",  # stray facets
    "admesh_conveyor.stl",                   # 59-edge hole
    "admesh_hourglass.stl",                  # inconsistent, inside out
    "assimp_Spider_ascii.stl",               # many defects, 18 shells
    "trimesh_box.STL",                       # 10 overlapping closed shells
    "trimesh_joined_tetrahedra.obj",         # non-manifold edges, duplicate face
    "trimesh_multibody.stl",                 # two inverted bodies
    "trimesh_teapot.stl",                    # open, pinched vertex, shells
]


@pytest.mark.parametrize("name", REPAIRABLE)
def test_repairable_files_become_printable(name: str) -> None:
    mesh, _ = read_mesh(MESHES / name)
    fixed, rep = repair(mesh)
    assert not rep.before.printable and rep.after.printable, [c.detail for c in rep.after.failed]
    assert rep.steps and all(s.before and s.after for s in rep.steps)
    man, status = fixed.to_manifold()
    assert status == "NoError" and man is not None and man.volume() > 0


@pytest.mark.parametrize(("name", "volume"), [("trimesh_box.STL", 16.0845), ("trimesh_joined_tetrahedra.obj", 0.8660)])
def test_closed_inputs_keep_their_volume(name: str, volume: float) -> None:
    mesh, _ = read_mesh(MESHES / name)
    fixed, _ = repair(mesh)
    assert fixed.volume == pytest.approx(volume, rel=0.01)


def test_union_reports_shells() -> None:
    mesh, _ = read_mesh(MESHES / "trimesh_box.STL")
    _, rep = repair(mesh)
    union = [s for s in rep.steps if s.name == "union"]
    assert union and union[0].changes["shells_united"] == 10
    assert rep.before.count("self_intersections") == 653 and rep.after.count("self_intersections") == 0


@pytest.mark.parametrize("name", ["trimesh_20mm-xyz-cube.stl", "c3d_spot.obj"])
def test_clean_controls_unchanged(name: str) -> None:
    mesh, _ = read_mesh(MESHES / name)
    fixed, rep = repair(mesh)
    assert not rep.changed and rep.steps == []
    np.testing.assert_array_equal(fixed.vertices, mesh.vertices)
    np.testing.assert_array_equal(fixed.faces, mesh.faces)


def test_wrap_repairs_a_self_intersecting_shell(monkeypatch) -> None:
    """The zipper bunny filled with new vertices, without the refill step or the rebuild from a soup: folds
    PyMeshLab counts as crossings, none the exact arrangement finds, so only the wrap makes it printable. (With the refill, the ladder repairs it
    without the wrap: test_winding.)"""
    import printprep.repair as rp

    monkeypatch.setattr(rp, "_refill", lambda *a, **k: None)
    monkeypatch.setattr(rp, "_rebuild_from_soup", lambda *a, **k: None)  # the soup's solid, capped on the rims, is printable too
    monkeypatch.setattr(rp, "HOLE_VARIANTS", REFINED_FILL)  # the refined fill, whose folds the refill step re-triangulates
    mesh, _ = read_mesh(MESHES / "trimesh_bunny_zipper_res2.ply")
    _, plain = repair(mesh)
    assert not plain.after.printable and [c.name for c in plain.after.failed] == ["self_intersections"]
    fixed, rep = repair(mesh, wrap=True)
    wrap = [s for s in rep.steps if s.name == "wrap"][0]
    assert rep.after.printable
    diag = mesh.diagonal
    assert 0 < wrap.changes["max_deviation_mm"] < 0.009 * diag  # measured 0.70% of the diagonal (alpha 1%)
    assert wrap.changes["volume_after_mm3"] == pytest.approx(mesh.volume, rel=0.06)  # +4.5% (an offset surface over an open scan)


def _segfault(*_: object) -> None:
    os.kill(os.getpid(), signal.SIGSEGV)


def test_native_crash_becomes_backend_error() -> None:
    with pytest.raises(BackendError, match="crashed.*SIGSEGV"):
        backend.isolated("a test step", _segfault)


def test_cli_survives_a_crash_with_exit_5(runner, tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(backend, "_repair", _segfault)
    out = tmp_path / "fixed.stl"
    src = MESHES / "admesh_block_fill-holes-bad.stl"
    before = src.read_bytes()
    result = invoke(runner, "repair", src, "-o", out)
    assert result.exit_code == 5, result.output
    assert "crashed inside PyMeshLab (signal SIGSEGV)" in result.output and "Traceback" not in result.output
    assert not out.exists() and src.read_bytes() == before
    monkeypatch.setattr(backend, "_checks", _segfault)
    result = invoke(runner, "validate", src)
    assert result.exit_code == 5 and "validation crashed" in result.output


def test_a_cancelled_child_is_stopped() -> None:
    """A child whose result is no longer wanted does not linger (e.g. after Ctrl-C in the parent)."""
    import time

    pending = backend.Pending("a test step", time.sleep, 60)
    start = time.perf_counter()
    pending.cancel()
    assert time.perf_counter() - start < 5
    assert not pending._proc.is_alive() and pending._proc.exitcode == -signal.SIGKILL


def _megabytes(n: int) -> bytes:
    return b"x" * (n << 20)


def test_a_child_whose_parent_died_does_not_wait_for_ever_on_its_answer() -> None:
    """A batch worker killed mid-task leaves its forked child (HXT's tetrahedra, megabytes) with no reader: it
    exits, instead of blocking on the full pipe and holding the batch's output pipes open."""
    import psutil

    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the "worker": starts a child with a large answer and dies without reading it
        pending = backend.Pending("a test step", _megabytes, 8)
        os.write(write, str(pending._proc.pid).encode())
        os._exit(0)
    os.waitpid(pid, 0)
    orphan = int(os.read(read, 32))
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        try:
            if psutil.Process(orphan).status() == psutil.STATUS_ZOMBIE:
                break
        except psutil.NoSuchProcess:
            break
        time.sleep(0.05)
    else:
        os.kill(orphan, signal.SIGKILL)
        pytest.fail("the orphaned child still waits to send its answer")


def test_unreferenced_vertices_are_dropped_in_order() -> None:
    from printprep.mesh import Mesh, drop_unreferenced

    v = np.arange(18, dtype=float).reshape(6, 3)  # vertices 1 and 4 are used by no face
    out = drop_unreferenced(Mesh(v, np.array([[5, 2, 3], [0, 3, 5]]), "t"))
    assert out.vertices.tolist() == v[[0, 2, 3, 5]].tolist() and out.faces.tolist() == [[3, 1, 2], [0, 2, 3]]
    assert np.array_equal(out.vertices[out.faces], v[np.array([[5, 2, 3], [0, 3, 5]])])
