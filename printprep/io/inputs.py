"""Decide whether an input file is a point cloud or a mesh, and read it."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

from printprep.errors import InputError
from printprep.io.atomic import check_readable
from printprep.io.clouds import CLOUD_EXTENSIONS, Cloud, read_cloud
from printprep.io.meshes import MESH_EXTENSIONS, read_mesh
from printprep.mesh import Mesh

__all__ = ["read_input", "check_complete", "file_sha256", "INPUT_EXTENSIONS"]

INPUT_EXTENSIONS = tuple(sorted(set(CLOUD_EXTENSIONS) | set(MESH_EXTENSIONS)))
_EITHER = (".ply", ".obj", ".off")


def file_sha256(path: Path | str) -> str:
    """The SHA-256 of a file's bytes (hex), read in 4 MiB pieces."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(1 << 22):
            h.update(chunk)
    return h.hexdigest()


def read_input(path: Path | str) -> tuple[Mesh | None, Cloud | None, str]:
    """(mesh, None, format) for a file with faces, (None, cloud, format) for a cloud.

    STL and 3MF are meshes; PLY, OBJ and OFF are meshes when they hold faces and
    clouds otherwise; every other known extension is a cloud.
    """
    path = check_readable(Path(path))
    ext = path.suffix.lower()
    if ext not in INPUT_EXTENSIONS:
        raise InputError(f"{path}: unknown file type {ext!r}; expected one of {' '.join(INPUT_EXTENSIONS)}")
    if ext in MESH_EXTENSIONS and (ext not in _EITHER or _has_faces(path)):
        mesh, kind = read_mesh(path)
        return mesh, None, kind
    cloud = read_cloud(path)
    return None, cloud, cloud.format


def check_complete(path: Path, truncated: dict[str, Any] | None, *, accept: bool = False) -> None:
    """Refuse a truncated file (an InputError, exit 4) unless ``accept`` (the reader's warning then
    says what is missing).

    A truncated file is never taken silently as a part: the facets it still holds close up into
    something (repair fills the holes) that is not what was sent.
    """
    if truncated is None or accept:
        return
    raise InputError(
        f"{path}: truncated {truncated['format']}: the header says {truncated['declared']:,} {truncated['unit']}, "
        f"the file holds {truncated['held']:,}; nothing was written (--accept-truncated goes on with what is there)"
    )


def _has_faces(path: Path) -> bool:
    ext = path.suffix.lower()
    with path.open("rb") as fh:
        head = fh.read(1 << 16)
    if ext == ".ply":
        header = head.split(b"end_header")[0]
        return any(
            ln.split()[1:3] and ln.split()[1] in (b"face", b"tristrips") and int(ln.split()[2]) > 0
            for ln in header.splitlines()
            if ln.startswith(b"element") and len(ln.split()) >= 3
        )
    if ext == ".obj":
        data = path.read_bytes()
        return b"\nf " in data or data.startswith(b"f ")
    lines = [ln.split() for ln in head.splitlines() if ln.strip() and not ln.lstrip().startswith(b"#")]
    counts = lines[0][1:] if lines and len(lines[0]) > 1 else (lines[1] if len(lines) > 1 else [])
    try:
        return int(counts[1]) > 0
    except (IndexError, ValueError):
        return True  # let the strict OFF parser explain what is wrong
