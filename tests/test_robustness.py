"""Bad input, faults and no data loss: one clear line, exit 4 (or 3/5), nothing half-written, inputs untouched."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from printprep.errors import InputError, PrintprepError
from printprep.io import read_cloud, read_mesh
from printprep.mca import check_memory, mesh_cloud
from printprep.validate import validate

from conftest import CLOUDS, EXAMPLE, MESHES, invoke, sphere_points

FUZZ = int(os.environ.get("PRINTPREP_FUZZ_EXAMPLES", "60"))
FUZZ_SETTINGS = settings(max_examples=FUZZ, deadline=None, suppress_health_check=list(HealthCheck), derandomize=FUZZ <= 60)


def _one_error_line(result) -> None:
    assert "Traceback" not in result.output
    assert result.output.count("error:") == 1, result.output


@pytest.mark.parametrize("content", [b"", b"   \n\t\n"])
@pytest.mark.parametrize("ext", [".xyz", ".stl", ".ply", ".pcd"])
def test_empty_and_blank_files(runner, tmp_path, content: bytes, ext: str) -> None:
    path = tmp_path / f"blank{ext}"
    path.write_bytes(content)
    result = invoke(runner, "info", path)
    assert result.exit_code == 4
    _one_error_line(result)


def test_missing_directory_and_unreadable(runner, tmp_path) -> None:
    for target in (tmp_path / "nope.xyz", tmp_path):
        result = invoke(runner, "mesh", target, "-o", tmp_path / "x.stl")
        assert result.exit_code == 4
        _one_error_line(result)
    locked = tmp_path / "locked.xyz"
    locked.write_bytes(EXAMPLE.read_bytes())
    locked.chmod(0)
    if os.access(locked, os.R_OK):  # root reads everything
        pytest.skip("running as root: a file cannot be made unreadable")
    result = invoke(runner, "info", locked)
    assert result.exit_code == 4 and "permission" in result.output


def test_mixed_delimiters_and_header(tmp_path) -> None:
    path = tmp_path / "mixed.txt"
    path.write_text("X Y Z\n0,0 0\n1;0,0\n0 1;0\n0\t0 1\n")
    assert len(read_cloud(path).points) == 4


def test_near_duplicates_merged_and_counted(tmp_path) -> None:
    path = tmp_path / "dups.xyz"
    path.write_text("0 0 0\n1 0 0\n1.0000000000001 0 0\n0 1 0\n0 0 1\n0 0 1\n")
    cloud = read_cloud(path)
    assert len(cloud.points) == 4 and cloud.n_duplicates == 2


def test_float_max_coordinates_mesh_or_fail_cleanly() -> None:
    pts = sphere_points(800) * 3.0e37 + 1e38
    res = mesh_cloud(pts)
    ref = mesh_cloud(sphere_points(800))
    assert len(res.mesh.faces) == len(ref.mesh.faces)
    assert np.isfinite(res.mesh.vertices).all()
    assert not validate(res.mesh).printable  # beyond what slicers handle: said, not hidden


def test_ply_bad_header_and_tristrips(tmp_path) -> None:
    bad = tmp_path / "bad.ply"
    bad.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float128 x\nend_header\n0 0 0\n")
    with pytest.raises(InputError):
        read_cloud(bad)
    strips = tmp_path / "strip.ply"
    strips.write_text(
        "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\n"
        "element tristrips 1\nproperty list int int vertex_indices\nend_header\n"
        "0 0 0\n0 1 0\n1 0 0\n1 1 0\n2 0 0\n5 0 1 2 3 4\n"
    )
    mesh, _ = read_mesh(strips)
    assert len(mesh.faces) == 3
    areas = np.cross(*(mesh.vertices[mesh.faces[:, 1:]] - mesh.vertices[mesh.faces[:, :1]]).transpose(1, 0, 2))
    assert (areas[:, 2] * areas[0, 2] > 0).all()  # strips alternate winding: all faces end up the same way


def test_output_folder_missing_and_same_as_input(runner, tmp_path) -> None:
    result = invoke(runner, "mesh", EXAMPLE, "-o", tmp_path / "missing" / "x.stl")
    assert result.exit_code == 4 and "does not exist" in result.output
    copy = tmp_path / "cube.stl"
    copy.write_bytes((MESHES / "trimesh_20mm-xyz-cube.stl").read_bytes())
    before = copy.read_bytes()
    result = invoke(runner, "repair", copy, "-o", copy)
    assert result.exit_code == 4 and copy.read_bytes() == before


def test_disk_full_leaves_nothing(runner, tmp_path, monkeypatch) -> None:
    import errno

    from printprep.io import meshes

    def full(mesh, path) -> None:
        path.write_bytes(b"partial")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setitem(meshes._FORMATS, "stl-binary", meshes._Format("STL binary", ".stl", meshes._read_stl, full))
    out = tmp_path / "k.stl"
    result = invoke(runner, "mesh", EXAMPLE, "-o", out)
    assert result.exit_code == 4 and "No space left" in result.output
    assert list(tmp_path.iterdir()) == []


def test_memory_estimate_refuses_before_work() -> None:
    with pytest.raises(InputError, match="--max-points"):
        check_memory(10**12)


def _rss_mb(pid: int) -> float:
    try:
        for line in open(f"/proc/{pid}/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


def test_sigterm_during_meshing_exits_promptly(tmp_path) -> None:
    pts = sphere_points(150_000)
    cloud = tmp_path / "big.npy"
    np.save(cloud, pts)
    out = tmp_path / "big.stl"
    proc = subprocess.Popen([sys.executable, "-m", "printprep", "mesh", str(cloud), "-o", str(out), "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    # wait until it is meshing, not importing: the triangulation of 150k points takes the process past
    # 300 MB (the interpreter and its libraries take about 100 MB)
    deadline = time.time() + 60
    while time.time() < deadline and _rss_mb(proc.pid) < 300 and proc.poll() is None:
        time.sleep(0.05)
    assert proc.poll() is None and _rss_mb(proc.pid) >= 300, "the signal must reach the meshing"
    proc.send_signal(signal.SIGTERM)
    start = time.time()
    _, err = proc.communicate(timeout=60)
    assert proc.returncode in (-signal.SIGTERM, 130), err  # ended by the signal, at once
    assert time.time() - start < 5
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == ["big.npy"]


# An interrupt can also land in the writer's own loop, outside its ``try`` (on the loop's jump back): that
# one is not a write's, and the loop is entered again instead of the writer ending with a traceback.
WRITER = """
import signal, sys
from pathlib import Path
from printprep.io.atomic import _interrupt, atomic_output
folder, stop = Path(sys.argv[1]), Path(sys.argv[2])
signal.signal(signal.SIGINT, _interrupt)
interrupted = [0]
def writes():
    while True:
        try:
            if stop.exists():
                return
            with atomic_output(folder / "part.stl") as tmp:
                tmp.write_bytes(b"x" * 200_000)
        except KeyboardInterrupt:
            interrupted[0] += 1
print("ready", flush=True)
while True:
    try:
        writes()
        break
    except KeyboardInterrupt:  # in the loop's own code, not in a write
        pass
print(interrupted[0])
"""


def test_interrupts_at_any_moment_of_a_write_leave_no_temporary_file(tmp_path) -> None:
    """150 Ctrl-C at random moments of atomic writes: never a half-written or temporary file (an interrupt
    landing inside tempfile.mkstemp, or in contextlib's code around the ``with``, used to leave one)."""
    import random

    folder, stop = tmp_path / "out", tmp_path / "stop"
    folder.mkdir()
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(folder), str(stop)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    rng = random.Random(7)
    for _ in range(150):
        time.sleep(rng.uniform(0.002, 0.02))
        proc.send_signal(signal.SIGINT)
    time.sleep(0.05)
    stop.touch()
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert int(out) >= 50  # the signals did interrupt writes (some coalesce when the machine is busy)
    assert [p.name for p in folder.iterdir()] == ["part.stl"] and (folder / "part.stl").stat().st_size == 200_000


def test_a_signal_between_the_handlers_installations_leaves_them_as_they_were(monkeypatch) -> None:
    """A Ctrl-C landing after SIGINT's handler is in and before SIGTERM's is: the handlers in place before are
    put back (they used to be recorded only once both were installed, so SIGINT's stayed replaced)."""
    from printprep.io import atomic

    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    real = signal.signal

    def landing(sig, handler):  # noqa: ANN001, ANN202
        if sig == signal.SIGTERM and handler is atomic._interrupt:
            raise KeyboardInterrupt  # what _interrupt, just installed for SIGINT, raises when Ctrl-C lands here
        return real(sig, handler)

    monkeypatch.setattr(signal, "signal", landing)
    with pytest.raises(KeyboardInterrupt), atomic.signals_interrupt():
        pass
    assert {sig: signal.getsignal(sig) for sig in before} == before


# -- property-based: readers never raise anything but InputError ------------------
READERS = {".xyz": read_cloud, ".ply": read_cloud, ".pcd": read_cloud, ".stl": read_mesh, ".obj": read_mesh, ".off": read_mesh}
SEEDS = {".xyz": CLOUDS / "cgal_oni.xyz", ".ply": MESHES / "trimesh_bunny_zipper_res2.ply", ".pcd": CLOUDS / "pcl_car6.pcd",
         ".stl": MESHES / "trimesh_teapot.stl", ".obj": MESHES / "trimesh_wallhole.obj", ".off": MESHES / "assimp_invalid.off"}


def _check_reader(tmp_path, ext: str, data: bytes) -> None:
    path = tmp_path / f"fuzz{ext}"
    path.write_bytes(data)
    try:
        out = READERS[ext](path)
    except InputError:
        return
    result = out[0] if isinstance(out, tuple) else out
    arr = result.vertices if hasattr(result, "faces") else result.points
    assert arr.ndim == 2 and arr.shape[1] == 3


@pytest.mark.parametrize("ext", sorted(READERS))
@FUZZ_SETTINGS
@given(data=st.binary(max_size=2048))
def test_fuzz_random_bytes(tmp_path_factory, ext: str, data: bytes) -> None:
    _check_reader(tmp_path_factory.mktemp("f"), ext, data)


@pytest.mark.parametrize("ext", sorted(READERS))
@FUZZ_SETTINGS
@given(cut=st.integers(0, 4096), flips=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), max_size=8))
def test_fuzz_mutated_real_files(tmp_path_factory, ext: str, cut: int, flips: list[tuple[int, int]]) -> None:
    data = bytearray(SEEDS[ext].read_bytes()[: 4096 + cut * 16])
    for pos, value in flips:
        if data:
            data[pos % len(data)] = value
    _check_reader(tmp_path_factory.mktemp("m"), ext, bytes(data))


@FUZZ_SETTINGS
@given(
    n=st.integers(1, 120),
    scale=st.sampled_from([1e-9, 1.0, 1e6, 1e12]),
    flat=st.booleans(),
    dup=st.booleans(),
    seed=st.integers(0, 10**6),
)
def test_fuzz_random_clouds(n: int, scale: float, flat: bool, dup: bool, seed: int) -> None:
    pts = np.random.default_rng(seed).random((n, 3)) * scale
    if flat:
        pts[:, 2] = 0.5 * scale
    if dup:
        pts = np.vstack([pts, pts[: n // 2]])
    try:
        res = mesh_cloud(pts, thickness=0.1 * scale if flat else None)
    except PrintprepError as exc:
        assert isinstance(exc, InputError), exc
        return
    assert len(res.mesh.faces) > 0
    if not flat or res.planar:
        val = validate(res.mesh, self_intersections=False)
        assert val.count("boundary_edges") == 0 and val.count("non_manifold_edges") == 0
