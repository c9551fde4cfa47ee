"""Mesh readers and writers: STL (ASCII and binary), OBJ, PLY, OFF, 3MF.

One table (``_FORMATS``) registers each format; the CLI's choices come from it.
STL and OFF are parsed here because trimesh returns an empty mesh without an
error for malformed files of both (a binary STL with a trailing byte, an OFF with
garbage face records); PLY goes through plyfile (triangle strips included), OBJ
and 3MF through trimesh. Every writer is atomic.
"""

from __future__ import annotations

import io
import re
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from printprep.errors import InputError, first_line
from printprep.io.atomic import atomic_output, check_readable
from printprep.io.claims import check_claims
from printprep.mesh import Mesh, face_normals

__all__ = ["read_mesh", "write_mesh", "MESH_EXTENSIONS", "WRITE_FORMATS", "WRITE_EXTENSIONS", "detect_stl", "parse_off"]


@dataclass(frozen=True)
class _Format:
    name: str
    extension: str
    reader: Callable[[Path], Mesh] | None
    writer: Callable[[Mesh, Path], None] | None


def read_mesh(path: Path | str) -> tuple[Mesh, str]:
    """Read a mesh; returns (mesh, format detected). Raises InputError."""
    path = check_readable(Path(path))
    check_claims(path)
    ext = path.suffix.lower()
    fmt = next((f for f in _FORMATS.values() if f.extension == ext and f.reader), None)
    if fmt is None or fmt.reader is None:
        raise InputError(f"{path}: unknown mesh format {ext!r}; expected one of {' '.join(MESH_EXTENSIONS)}")
    try:
        mesh = fmt.reader(path)
    except InputError:
        raise
    except Exception as exc:  # third-party parsers raise anything
        raise InputError(f"{path}: not a readable {ext[1:].upper()} mesh ({first_line(exc)})") from exc
    if len(mesh.faces) == 0:
        raise InputError(f"{path}: the file holds no faces")
    if not np.isfinite(mesh.vertices).all():
        raise InputError(f"{path}: vertex coordinates are NaN or infinite")
    if ext != ".stl":  # STL corners are welded while reading
        mesh = weld(mesh)
    mesh.name = mesh.name or path.stem
    kind = detect_stl(path)[0] if ext == ".stl" else fmt.name
    return mesh, kind


def write_mesh(mesh: Mesh, path: Path | str, fmt: str | None = None) -> Path:
    """Write ``mesh`` atomically; ``fmt`` is a key of WRITE_FORMATS or taken from the extension."""
    path = Path(path)
    if fmt is None:
        fmt = next((k for k, f in _FORMATS.items() if f.extension == path.suffix.lower() and f.writer), None)
        if fmt is None:
            raise InputError(f"{path}: cannot write {path.suffix!r}; expected one of {' '.join(WRITE_FORMATS)}")
    spec = _FORMATS.get(fmt)
    if spec is None or spec.writer is None:
        raise InputError(f"unknown output format {fmt!r}; expected one of {', '.join(WRITE_FORMATS)}")
    with atomic_output(path) as tmp:
        spec.writer(mesh, tmp)
    return path


# -- STL ----------------------------------------------------------------------
def detect_stl(path: Path) -> tuple[str, int | None]:
    """('STL binary' | 'STL ascii', declared triangle count or None), decided by content.

    A file is binary when 84 + 50 * count equals its size, whatever its header says
    (many binary files begin with 'solid'); otherwise ASCII when it reads as text
    with facet records; otherwise binary with a size mismatch.
    """
    size = path.stat().st_size
    with path.open("rb") as fh:
        head = fh.read(84)
    count = struct.unpack("<I", head[80:84])[0] if len(head) == 84 else None
    if count is not None and 84 + 50 * count == size:
        return "STL binary", count
    with path.open("rb") as fh:
        sample = fh.read(4096)
    text_like = sample.lstrip().lower().startswith(b"solid") and b"\0" not in sample
    if text_like and (b"facet" in sample or size < 4096):
        return "STL ascii", None
    return "STL binary", count


def _read_stl(path: Path) -> Mesh:
    kind, count = detect_stl(path)
    if kind == "STL ascii":
        return _read_stl_ascii(path)
    size = path.stat().st_size
    if count is None:
        raise InputError(f"{path}: too short for a binary STL ({size} bytes, the header alone is 84)")
    warnings = []
    available = (size - 84) // 50
    truncated = None
    if available < count:
        warnings.append(f"truncated binary STL: header says {count} triangles, the file holds {available}")
        truncated = {"format": "binary STL", "unit": "triangles", "declared": int(count), "held": int(available)}
        count = available
    elif size != 84 + 50 * count:
        warnings.append(f"binary STL has {size - 84 - 50 * count} trailing bytes after {count} triangles (ignored)")
    if count == 0:
        raise InputError(f"{path}: binary STL with no complete triangle")
    dtype = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    rec = np.fromfile(path, dtype=dtype, count=count, offset=84)
    with np.errstate(invalid="ignore"):  # NaN corners are refused by read_mesh, with a message
        mesh = _mesh_from_corners(rec["v"].reshape(-1, 3).astype(np.float64), path.stem)
    mesh.warnings.extend(warnings)
    mesh.truncated = truncated
    return mesh


_VERTEX = re.compile(rb"^\s*vertex\s+(\S+)\s+(\S+)\s+(\S+)\s*$", re.M)
_KEYWORDS = re.compile(rb"^\s*(solid|facet|outer|vertex|endloop|endfacet|endsolid)\b", re.I)


def _read_stl_ascii(path: Path) -> Mesh:
    data = path.read_bytes()
    found = _VERTEX.findall(data)
    warnings = []
    lines = [ln for ln in data.splitlines() if ln.strip()]
    garbage = [i for i, ln in enumerate(lines, 1) if not _KEYWORDS.match(ln)]
    if garbage:
        warnings.append(f"ASCII STL: {len(garbage)} unrecognised lines skipped (first at non-empty line {garbage[0]})")
    solids = len(re.findall(rb"^\s*solid\b", data, re.M | re.I))
    if solids > 1:
        warnings.append(f"ASCII STL holds {solids} solids; read as one mesh")
    try:
        corners = np.array(found, dtype=np.float64).reshape(-1, 3)
    except ValueError as exc:
        raise InputError(f"{path}: ASCII STL has a non-numeric vertex ({first_line(exc)})") from exc
    if len(corners) % 3:
        warnings.append(f"ASCII STL: {len(corners) % 3} vertices of an incomplete facet dropped")
        corners = corners[: len(corners) // 3 * 3]
    if len(corners) == 0:
        raise InputError(f"{path}: ASCII STL with no facets")
    mesh = _mesh_from_corners(corners, path.stem)
    mesh.warnings.extend(warnings)
    return mesh


def weld(mesh: Mesh) -> Mesh:
    """Vertices at the same position merged (as STL welding; OBJ splits them at UV seams)."""
    points, inverse = _weld_points(mesh.vertices)
    return Mesh(points, inverse[mesh.faces], mesh.name, list(mesh.warnings))


def _weld_points(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(unique points, index of each input point), welded on a grid of 1e-10 of the part's size, in the
    order the grid's cells sort (a lexicographic sort of the three columns: 2.1 s for the 4.3M corners of
    a 1.44M-face STL, where ``np.unique`` of the rows took 2.9 s).

    Round-off residues such as 1e-17 against 0.0 (common in CAD exports) count as
    the same point while float32-distinct points stay apart.
    """
    finite = np.isfinite(points).all(axis=1)
    span = np.ptp(points[finite], axis=0).max() if finite.any() else 1.0
    quantum = max(float(span), 1e-300) * 1e-10
    with np.errstate(over="ignore", invalid="ignore"):
        keys = np.where(np.isfinite(points), np.round(points / quantum), points) + 0.0
    if finite.all() and np.abs(keys).max(initial=0.0) < 2.0**62:
        keys = keys.astype(np.int64)  # (integers sort faster)
    order = np.lexsort(keys.T[::-1])
    ordered = keys[order]
    new = np.ones(len(order), bool)
    new[1:] = (ordered[1:] != ordered[:-1]).any(axis=1)  # (NaN corners stay apart: read_mesh refuses them)
    inverse = np.empty(len(order), np.int64)
    inverse[order] = np.cumsum(new) - 1
    return points[order[new]], inverse


def _mesh_from_corners(corners: np.ndarray, name: str) -> Mesh:
    """An STL's unshared corners (three per facet) welded into a mesh; stored normals are ignored."""
    points, inverse = _weld_points(corners)
    return Mesh(points, inverse.reshape(-1, 3), name)


def _write_stl_binary(mesh: Mesh, path: Path) -> None:
    n = face_normals(mesh.vertices, mesh.faces)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
    dtype = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    rec = np.zeros(len(mesh.faces), dtype=dtype)
    rec["n"] = n
    rec["v"] = mesh.vertices[mesh.faces]
    header = f"printprep binary STL {mesh.name}"[:80].encode("ascii", "replace").ljust(80, b" ")
    with path.open("wb") as fh:
        fh.write(header)
        fh.write(struct.pack("<I", len(rec)))
        fh.write(rec.tobytes())


def _write_stl_ascii(mesh: Mesh, path: Path) -> None:
    n = face_normals(mesh.vertices, mesh.faces)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
    tri = mesh.vertices[mesh.faces]
    block = np.column_stack([n, tri.reshape(-1, 9)])
    fmt = (
        "  facet normal {:.7e} {:.7e} {:.7e}\n    outer loop\n"
        "      vertex {:.9e} {:.9e} {:.9e}\n      vertex {:.9e} {:.9e} {:.9e}\n"
        "      vertex {:.9e} {:.9e} {:.9e}\n    endloop\n  endfacet\n"
    )
    name = re.sub(r"\s+", "_", mesh.name) or "part"
    with path.open("w", encoding="ascii", newline="\n") as fh:
        fh.write(f"solid {name}\n")
        fh.writelines(fmt.format(*row) for row in block.tolist())
        fh.write(f"endsolid {name}\n")


# -- OFF ----------------------------------------------------------------------
def parse_off(path: Path, *, need_faces: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Strict OFF parser: the counts in the header must match the records.

    Regular records (every vertex three numbers or more, every face the same number of corners) are parsed by
    numpy (1.6-1.8 s for a 1.44M-face mesh where the record-by-record parse took 9.3 s); any other file, and one
    the fast parse rejects, record by record, which names the first bad record."""
    text = path.read_text(errors="replace")
    lines = [ln for ln in (text.splitlines() if "#" not in text else (ln.split("#")[0] for ln in text.splitlines())) if ln.strip()]
    first = lines[0].split() if lines else []
    if not first or not first[0].upper().endswith("OFF"):
        raise InputError(f"{path}: not an OFF file (no OFF header)")
    head = first[1:] if len(first) > 1 else (lines[1].split() if len(lines) > 1 else [])
    body = lines[1:] if len(first) > 1 else lines[2:]
    try:
        nv, nf = int(head[0]), int(head[1])
    except (ValueError, IndexError):
        raise InputError(f"{path}: OFF header must give vertex and face counts, got {' '.join(head)!r}") from None
    if len(body) < nv:
        raise InputError(f"{path}: OFF header says {nv} vertices, the file holds {len(body)} records")
    fast = _off_records(body, nv, nf if need_faces else 0)
    if fast is not None:
        return fast
    tokens = [ln.split() for ln in body[: nv + (nf if need_faces else 0)]]
    try:
        vertices = np.array([row[:3] for row in tokens[:nv]], dtype=np.float64)
    except ValueError:
        raise InputError(f"{path}: OFF vertex records are not 3 numbers each") from None
    if not need_faces:
        return vertices, np.zeros((0, 3), np.int64)
    faces: list[list[int]] = []
    records = tokens[nv : nv + nf]
    if len(records) < nf:
        raise InputError(f"{path}: OFF header says {nf} faces, the file holds {len(records)} face records")
    for i, rec in enumerate(records):
        try:
            k = int(rec[0])
            idx = [int(x) for x in rec[1 : 1 + k]]
        except ValueError:
            raise InputError(f"{path}: OFF face record {i + 1} is not a list of integers: {' '.join(rec)!r}") from None
        if k < 3 or len(idx) != k or min(idx) < 0 or max(idx) >= nv:
            raise InputError(f"{path}: OFF face record {i + 1} is malformed: {' '.join(rec)!r}")
        faces.extend([idx[0], idx[j], idx[j + 1]] for j in range(1, k - 1))
    return vertices, np.array(faces, dtype=np.int64).reshape(-1, 3)


def _off_records(body: list[str], nv: int, nf: int) -> tuple[np.ndarray, np.ndarray] | None:
    """(vertices, triangles) of regular OFF records by numpy, or None where they are not regular or not valid
    (the record-by-record parse then says what is wrong)."""
    if len(body) < nv + nf:
        return None
    try:
        vertices = np.loadtxt(body[:nv], usecols=(0, 1, 2), ndmin=2) if nv else np.zeros((0, 3))
        rows = np.loadtxt(body[nv : nv + nf], dtype=np.int64, ndmin=2) if nf else np.zeros((0, 4), np.int64)
    except ValueError:
        return None
    k = int(rows[0, 0]) if nf else 3
    if vertices.shape != (nv, 3) or k < 3 or rows.shape[1] != k + 1 or (rows[:, 0] != k).any():
        return None
    corners = rows[:, 1:]
    if nf and (corners.min() < 0 or corners.max() >= nv):
        return None
    return vertices, np.stack([corners[:, [0, j, j + 1]] for j in range(1, k - 1)], axis=1).reshape(-1, 3)


def _read_off(path: Path) -> Mesh:
    v, f = parse_off(path)
    return Mesh(v, f, path.stem)


def _write_off(mesh: Mesh, path: Path) -> None:
    with path.open("w") as fh:
        fh.write(f"OFF\n{len(mesh.vertices)} {len(mesh.faces)} 0\n")
        _write_rows(fh, "%.17g %.17g %.17g\n", mesh.vertices)
        _write_rows(fh, "3 %d %d %d\n", mesh.faces)


# -- PLY ----------------------------------------------------------------------
TRIANGLE_LISTS = {"face": {"vertex_indices": 3, "vertex_index": 3}}  # plyfile memory-maps an element whose lists have these lengths


def load_ply(path: Path) -> tuple[Any, np.ndarray]:
    """(plyfile.PlyData, (n, 3) float64 vertices) of a PLY file; also used for PLY clouds.

    A binary file is read by plyfile memory-mapped (copy-on-write: the file is never written) where each
    element's lists are a triangle's (TRIANGLE_LISTS), and copied off the file: with plyfile's row-by-row read of
    a binary element a 1M-point cloud took 5.2 s to read and a 1.44M-face mesh 9.2 s, now 0.5 and 0.3 s
    (``benchmarks/formats.py``).
    Any other binary file (polygons, triangle strips, a range grid) and an ASCII one are read row by row."""
    import plyfile

    with path.open("rb") as fh:
        head = fh.read(2048)
    if not head.startswith(b"ply"):
        raise InputError(f"{path}: not a PLY file (no 'ply' magic line)")
    ply = None
    if b"format ascii" not in head:
        try:
            ply = plyfile.PlyData.read(str(path), mmap="c", known_list_len=TRIANGLE_LISTS)
            for el in ply.elements:
                el.data = np.array(el.data)  # (a copy: nothing refers to the file once read)
        except (plyfile.PlyParseError, ValueError, OSError):  # polygons, or malformed: read row by row below
            ply = None
    if ply is None:
        data = path.read_bytes()
        if b"\r\n" in head and b"format ascii" in head:
            data = data.replace(b"\r\n", b"\n")  # Windows copies of ASCII PLY
        try:
            ply = plyfile.PlyData.read(io.BytesIO(data))
        except plyfile.PlyParseError as exc:
            raise InputError(f"{path}: malformed PLY ({first_line(exc)})") from exc
    if "vertex" not in ply:
        raise InputError(f"{path}: PLY has no 'vertex' element")
    vert = ply["vertex"].data
    missing = [c for c in "xyz" if c not in vert.dtype.names]
    if missing:
        raise InputError(f"{path}: PLY vertex element lacks {', '.join(missing)}")
    return ply, np.column_stack([vert["x"], vert["y"], vert["z"]]).astype(np.float64)


def _read_ply(path: Path) -> Mesh:
    ply, vertices = load_ply(path)
    tris: list[np.ndarray] = []
    for el in ply.elements:
        if el.name == "face":
            prop = next(n for n in el.data.dtype.names if n in ("vertex_indices", "vertex_index"))
            tris.append(_fan(el.data[prop]))
        if el.name == "tristrips":
            tris.append(_strips(el.data[el.data.dtype.names[0]]))
    faces = np.concatenate(tris) if tris else np.zeros((0, 3), np.int64)
    return Mesh(vertices, faces, path.stem)


def _fan(polys: np.ndarray) -> np.ndarray:
    if polys.ndim == 2:  # triangles, memory-mapped (load_ply)
        return np.array(polys, dtype=np.int64).reshape(-1, 3)
    rows = list(polys)
    if rows and all(len(p) == 3 for p in rows):
        return np.array(np.vstack(rows), dtype=np.int64)
    out = [[p[0], p[j], p[j + 1]] for p in rows for j in range(1, len(p) - 1)]
    return np.array(out, dtype=np.int64).reshape(-1, 3)


def _strips(strips: np.ndarray) -> np.ndarray:
    """Triangle strips (with -1 restarts) as triangles, alternating winding."""
    out: list[list[int]] = []
    for strip in strips:
        run: list[int] = []
        for idx in list(strip) + [-1]:
            if idx < 0:
                out.extend(
                    [run[k], run[k + 1], run[k + 2]] if k % 2 == 0 else [run[k + 1], run[k], run[k + 2]]
                    for k in range(len(run) - 2)
                )
                run = []
            else:
                run.append(int(idx))
    faces = np.array(out, dtype=np.int64).reshape(-1, 3)
    keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    return faces[keep]


def _write_ply(mesh: Mesh, path: Path) -> None:
    """Binary little-endian PLY: the header by plyfile, the records as numpy writes them (plyfile writes a
    list property row by row: 3.3 s for 1.44M faces, this 0.04 s)."""
    import plyfile

    vert = np.empty(len(mesh.vertices), dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8")])
    vert["x"], vert["y"], vert["z"] = mesh.vertices.T
    face = np.empty(len(mesh.faces), dtype=[("n", "u1"), ("vertex_indices", "<i4", (3,))])
    face["n"], face["vertex_indices"] = 3, mesh.faces
    header = plyfile.PlyData([plyfile.PlyElement.describe(vert, "vertex"),
                              plyfile.PlyElement.describe(np.empty(len(mesh.faces), dtype=[("vertex_indices", "<i4", (3,))]), "face")],
                             byte_order="<").header
    with path.open("wb") as fh:
        fh.write(header.encode("ascii") + b"\n")
        fh.write(vert.tobytes())
        fh.write(face.tobytes())


# -- OBJ and 3MF through trimesh -----------------------------------------------
def _read_trimesh(path: Path) -> Mesh:
    import trimesh

    loaded: Any = trimesh.load(str(path), force="mesh", process=False, skip_materials=True)
    return Mesh(np.asarray(loaded.vertices), np.asarray(loaded.faces), path.stem)


def _write_obj(mesh: Mesh, path: Path) -> None:
    with path.open("w") as fh:
        fh.write(f"# printprep\no {mesh.name}\n")
        _write_rows(fh, "v %.17g %.17g %.17g\n", mesh.vertices)
        _write_rows(fh, "f %d %d %d\n", mesh.faces + 1)


def _write_rows(fh: Any, line: str, rows: np.ndarray, chunk: int = 100_000) -> None:
    """``rows`` as text, ``line`` formatting each, a chunk of rows per call of the % operator (np.savetxt
    formats row by row: 4.8 s for a 1.44M-face OFF, this 1.3 s)."""
    for start in range(0, len(rows), chunk):
        part = rows[start : start + chunk]
        fh.write((line * len(part)) % tuple(part.ravel().tolist()))


def _write_3mf(mesh: Mesh, path: Path) -> None:
    """3MF with millimetre units (the 3MF default, written explicitly) and the object's name."""
    import trimesh

    tm = mesh.to_trimesh()
    tm.metadata["name"] = mesh.name
    tm.units = "millimeters"
    scene = trimesh.Scene()
    scene.add_geometry(tm, node_name=mesh.name, geom_name=mesh.name)
    path.write_bytes(trimesh.exchange.threemf.export_3MF(scene))


_FORMATS: dict[str, _Format] = {
    "stl-binary": _Format("STL binary", ".stl", _read_stl, _write_stl_binary),
    "stl-ascii": _Format("STL ascii", ".stl", None, _write_stl_ascii),
    "3mf": _Format("3MF", ".3mf", _read_trimesh, _write_3mf),
    "ply": _Format("PLY", ".ply", _read_ply, _write_ply),
    "obj": _Format("OBJ", ".obj", _read_trimesh, _write_obj),
    "off": _Format("OFF", ".off", _read_off, _write_off),
}
MESH_EXTENSIONS = tuple(sorted({f.extension for f in _FORMATS.values() if f.reader}))
WRITE_FORMATS = tuple(k for k, f in _FORMATS.items() if f.writer)
WRITE_EXTENSIONS = tuple(dict.fromkeys(f.extension for f in _FORMATS.values() if f.writer))
