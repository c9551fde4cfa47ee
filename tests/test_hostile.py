"""Files that lie about their size: each is refused in one line (exit 4) within a couple of seconds and
without the memory its header claims; a batch with such files in it finishes every other file."""

from __future__ import annotations

import csv
import resource
import struct
import subprocess
import sys
import time
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from printprep.errors import InputError
from printprep.io import WRITE_EXTENSIONS, read_input, write_mesh
from printprep.mesh import Mesh

from conftest import EXAMPLE, MESHES

VERTICES = b"0 0 0\n1 0 0\n0 1 0\n"


def _ply_ascii_faces(path: Path) -> None:
    path.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                     b"element face 2000000000\nproperty list uchar int vertex_indices\nend_header\n" + VERTICES + b"3 0 1 2\n")


def _ply_binary_vertices(path: Path) -> None:
    body = np.zeros((100, 3), "<f4").tobytes()
    path.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\n"
                     b"property float z\nend_header\n" + body)


def _pcd(data: str) -> bytes:
    return ("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3000000000\nHEIGHT 1\n"
            f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3000000000\nDATA {data}\n").encode()


def _pcd_binary(path: Path) -> None:
    path.write_bytes(_pcd("binary") + np.full((100, 3), 1e38, "<f4").tobytes())


def _pcd_ascii(path: Path) -> None:
    path.write_bytes(_pcd("ascii") + VERTICES)


def _off(path: Path) -> None:
    path.write_bytes(b"OFF\n3 2000000000 0\n" + VERTICES + b"3 0 1 2\n")


def _pts(path: Path) -> None:
    path.write_bytes(b"2000000000\n" + VERTICES + b"1 1 1\n")


def _npy(path: Path) -> None:
    header = "{'descr': '<f8', 'fortran_order': False, 'shape': (1000000000, 3), }"
    header = header + " " * (63 - (10 + len(header)) % 64) + "\n"
    path.write_bytes(b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode() + np.zeros(9).tobytes())


def _stl(path: Path) -> None:
    path.write_bytes(b"\0" * 80 + struct.pack("<I", 4_000_000_000) + b"\0" * 100)


def _obj(path: Path) -> None:
    path.write_bytes(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 2000000000\n")


def _threemf_bomb(path: Path, inflated: int = 64 << 20) -> None:
    """A 3MF whose model is tens of MiB of whitespace, a few hundred kB compressed."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z, z.open("3D/3dmodel.model", "w", force_zip64=True) as fh:
        chunk = b" " * (1 << 20)
        for _ in range(inflated >> 20):
            fh.write(chunk)


LIARS = {
    "faces.ply": _ply_ascii_faces, "vertices.ply": _ply_binary_vertices, "binary.pcd": _pcd_binary, "ascii.pcd": _pcd_ascii,
    "faces.off": _off, "count.pts": _pts, "shape.npy": _npy, "claims.stl": _stl, "index.obj": _obj, "bomb.3mf": _threemf_bomb,
}


def _run(*args: str) -> tuple[subprocess.CompletedProcess, float, float]:
    """A printprep command in a child: (result, seconds, the child's peak RSS in MB)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "printprep", *args], capture_output=True, text=True, timeout=120)
    seconds = time.perf_counter() - t
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return done, seconds, max(peak, before) / 1024.0


@pytest.fixture(scope="module")
def baseline_s(tmp_path_factory) -> Callable[[str], float]:
    """How long `printprep info` takes here on a small valid file read by the same reader as ``suffix`` (the
    interpreter's start, the imports that reader needs, and the read): the best of two runs. Mesh formats
    read a tetrahedron written in that format (an OBJ or a 3MF costs trimesh's import); cloud-only formats
    read the bundled kitten (5,210 points). A refusal is measured against it, not against a fixed time, so
    that a slower machine does not fail it and a faster one does not hide a slow refusal."""
    folder = tmp_path_factory.mktemp("valid")
    tetrahedron = Mesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float), np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]), "tet")
    known: dict[str, float] = {}

    def measure(suffix: str) -> float:
        if suffix not in known:
            path = EXAMPLE
            if suffix in WRITE_EXTENSIONS:
                path = folder / f"tet{suffix}"
                write_mesh(tetrahedron, path)
            times = []
            for _ in range(2):
                t = time.perf_counter()
                subprocess.run([sys.executable, "-m", "printprep", "info", str(path)], capture_output=True, text=True, check=True, timeout=120)
                times.append(time.perf_counter() - t)
            known[suffix] = min(times)
        return known[suffix]

    return measure


@pytest.fixture(scope="module")
def baseline_mb() -> float:
    """The peak RSS of `printprep info` on the bundled kitten: the interpreter and its libraries."""
    done = subprocess.run([sys.executable, "-c", "import resource, runpy, sys; sys.argv = ['printprep', 'info', sys.argv[1]];\n"
                           "try:\n    runpy.run_module('printprep', run_name='__main__')\nexcept SystemExit:\n    pass\n"
                           "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)", str(EXAMPLE)], capture_output=True, text=True, check=True)
    return int(done.stdout.split()[-1]) / 1024.0


@pytest.mark.parametrize("name", sorted(LIARS))
def test_a_lying_header_is_refused_in_one_line(tmp_path, name: str, baseline_mb: float, baseline_s: Callable[[str], float]) -> None:
    path = tmp_path / name
    LIARS[name](path)
    command = "validate" if name.endswith((".stl", ".obj", ".3mf")) else "info"
    probe = [sys.executable, "-c", "import resource, runpy, sys; sys.argv = ['printprep', *sys.argv[1:]];\n"
             "try:\n    runpy.run_module('printprep', run_name='__main__')\nexcept SystemExit as e:\n    code = e.code\n"
             "sys.stderr.write(f'\\nPEAK {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss} EXIT {code}\\n')", command, str(path)]
    t = time.perf_counter()
    done = subprocess.run(probe, capture_output=True, text=True, timeout=120)
    seconds = time.perf_counter() - t
    lines = [ln for ln in done.stderr.splitlines() if ln.strip()]
    peak_mb, code = int(lines[-1].split()[1]) / 1024.0, lines[-1].split()[3]
    message = lines[:-1]
    assert code == "4", done.stderr
    assert len(message) == 1 and message[0].startswith("error:"), message
    baseline = baseline_s(path.suffix)
    assert seconds < baseline + 1.0, (seconds, baseline)  # at most a second more than starting and reading a small file of its format
    assert peak_mb - baseline_mb < 300, (peak_mb, baseline_mb)


def test_the_message_names_the_claim_and_the_truth(tmp_path) -> None:
    path = tmp_path / "faces.ply"
    _ply_ascii_faces(path)
    with pytest.raises(InputError, match=r"header says 2,000,000,000 faces; \d+ bytes remain, room for at most \d+"):
        read_input(path)


def test_a_batch_with_two_bombs_finishes_the_rest(tmp_path) -> None:
    folder = tmp_path / "in"
    folder.mkdir()
    cube = (MESHES / "trimesh_20mm-xyz-cube.stl").read_bytes()
    for i in range(17):
        (folder / f"cube{i:02d}.stl").write_bytes(cube)
    (folder / "=HYPERLINK(1).stl").write_bytes(cube)  # a stranger's file name, not a formula
    _ply_ascii_faces(folder / "bomb.ply")
    _threemf_bomb(folder / "bomb.3mf")
    done, _, peak_mb = _run("batch", str(folder), "--profile", "prusa-mk4", "-o", str(tmp_path / "qa"), "--no-pictures", "-j", "2")
    assert done.returncode == 0, done.stderr
    rows = list(csv.DictReader((tmp_path / "qa" / "summary.csv").open()))
    assert len(rows) == 20
    assert sum(r["status"] == "printable" for r in rows) == 18
    refused = [r for r in rows if r["file"].startswith("bomb")]
    assert len(refused) == 2 and all("header says" in r["verdict"] or "inflates" in r["verdict"] for r in refused)
    assert any(r["file"] == "'=HYPERLINK(1).stl" for r in rows)
    assert peak_mb < 2048, peak_mb


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kind=st.sampled_from(["ply-ascii", "ply-binary", "off", "pcd-binary", "pcd-ascii", "pts", "npy"]),
       claim=st.integers(min_value=1000, max_value=2**40), rows=st.integers(min_value=0, max_value=20))
def test_fuzz_lying_counts_are_input_errors(tmp_path, kind: str, claim: int, rows: int) -> None:
    body = b"".join(f"{i} {i % 7} {i % 3}\n".encode() for i in range(rows))
    ext, data = {
        "ply-ascii": (".ply", f"ply\nformat ascii 1.0\nelement vertex {claim}\nproperty float x\nproperty float y\nproperty float z\nend_header\n".encode() + body),
        "ply-binary": (".ply", f"ply\nformat binary_little_endian 1.0\nelement vertex {claim}\nproperty float x\nproperty float y\nproperty float z\nend_header\n".encode()
                       + np.zeros((rows, 3), "<f4").tobytes()),
        "off": (".off", f"OFF\n{claim} 0 0\n".encode() + body),
        "pcd-binary": (".pcd", _pcd("binary").replace(b"3000000000", str(claim).encode()) + np.zeros((rows, 3), "<f4").tobytes()),
        "pcd-ascii": (".pcd", _pcd("ascii").replace(b"3000000000", str(claim).encode()) + body),
        "pts": (".pts", f"{claim}\n".encode() + body),
        "npy": (".npy", None),
    }[kind]
    path = tmp_path / f"fuzz{ext}"
    if data is None:
        header = f"{{'descr': '<f8', 'fortran_order': False, 'shape': ({claim}, 3), }}"
        header = header + " " * (63 - (10 + len(header)) % 64) + "\n"
        data = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode() + np.zeros((rows, 3)).tobytes()
    path.write_bytes(data)
    t = time.perf_counter()
    with pytest.raises(InputError):
        read_input(path)
    assert time.perf_counter() - t < 2.0


def test_a_repair_that_would_not_fit_is_refused_with_the_figures(monkeypatch) -> None:
    from printprep import repair as R
    from printprep.io import claims

    monkeypatch.setattr(claims, "available_memory", lambda: 1 << 30)  # a machine with 1 GiB free
    with pytest.raises(InputError, match=r"repairing 1,000,000 faces needs about 1\.5 GiB and 1\.0 GiB is available"):
        R.check_repair_memory(1_000_000)
    R.check_repair_memory(100_000)  # 0.15 GiB: fits
