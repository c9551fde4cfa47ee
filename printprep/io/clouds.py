"""Point-cloud readers, chosen by extension and checked against the content.

Formats: text (.xyz .txt .csv .pts .asc), PLY (plyfile), PCD (pypcd4), OBJ/OFF
vertices, NumPy .npy. Every reader returns x, y, z only; extra columns are
ignored. Non-finite rows are dropped and exact duplicates merged, both counted.
"""

from __future__ import annotations

import io
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from printprep.errors import InputError, first_line
from printprep.io.atomic import check_readable
from printprep.io.claims import check_claims, check_reading_memory

__all__ = ["Cloud", "read_cloud", "CLOUD_EXTENSIONS", "merge_duplicates"]

TEXT_EXTENSIONS = (".xyz", ".txt", ".csv", ".pts", ".asc")
CLOUD_EXTENSIONS = (*TEXT_EXTENSIONS, ".ply", ".pcd", ".obj", ".off", ".npy")


@dataclass
class Cloud:
    """A point cloud as read from a file.

    Attributes
    ----------
    points : (n, 3) float64
        Finite, distinct points in the file's units.
    path, format : where it came from and how it was read.
    n_read : int
        Points in the file (NaN rows included).
    n_nonfinite, n_duplicates : int
        Rows dropped as NaN/inf, and exact duplicates merged.
    organized : tuple or None
        (height, width) of an organized scan.
    """

    points: np.ndarray
    path: Path | None = None
    format: str = ""
    n_read: int = 0
    n_nonfinite: int = 0
    n_duplicates: int = 0
    organized: tuple[int, int] | None = None
    warnings: list[str] = field(default_factory=list)

    @property
    def bounds(self) -> np.ndarray:
        return np.array([self.points.min(axis=0), self.points.max(axis=0)])


def read_cloud(path: Path | str) -> Cloud:
    """Read a point cloud; raises InputError with the file and the reason."""
    path = check_readable(Path(path))
    check_claims(path)
    ext = path.suffix.lower()
    check_reading_memory(path, text=ext in TEXT_EXTENSIONS)
    readers = {".ply": _read_ply, ".pcd": _read_pcd, ".npy": _read_npy, ".obj": _read_obj, ".off": _read_off}
    reader = readers.get(ext, _read_text if ext in TEXT_EXTENSIONS else None)
    if reader is None:
        raise InputError(f"{path}: unknown cloud format {ext!r}; expected one of {' '.join(CLOUD_EXTENSIONS)}")
    try:
        raw, fmt, organized = reader(path)
    except InputError:
        raise
    except Exception as exc:  # third-party readers raise their own types (pydantic, struct, ...)
        raise InputError(f"{path}: not a readable {ext[1:].upper()} cloud ({first_line(exc)})") from exc
    return _finish(raw, path=path, fmt=fmt, organized=organized)


NEAR_DUPLICATE = 1e-9  # x the cloud's largest extent: closer points are one point


def merge_duplicates(points: np.ndarray) -> tuple[np.ndarray, int]:
    """Exact and near duplicates (within NEAR_DUPLICATE of the extent, on a grid) merged;
    the first occurrence is kept, in order. Returns (points, merged)."""
    pts = np.ascontiguousarray(points, dtype=np.float64) + 0.0  # -0.0 == 0.0
    span = float(np.ptp(pts, axis=0).max()) if len(pts) else 0.0
    keys = np.round(pts / (span * NEAR_DUPLICATE)) if span > 0 and np.isfinite(span) else pts
    rows = np.ascontiguousarray(keys + 0.0).view(np.dtype((np.void, 24))).ravel()
    _, first = np.unique(rows, return_index=True)
    first.sort()
    return pts[first], len(pts) - len(first)


def _finish(raw: np.ndarray, *, path: Path, fmt: str, organized: tuple[int, int] | None) -> Cloud:
    raw = np.asarray(raw, dtype=np.float64)
    if raw.ndim != 2 or raw.shape[1] < 3:
        raise InputError(f"{path}: expected at least 3 columns (x y z), found {raw.shape[-1] if raw.ndim == 2 else 0}")
    raw = raw[:, :3]
    finite = np.isfinite(raw).all(axis=1)
    if not finite.any():
        raise InputError(f"{path}: no finite points ({len(raw)} rows read, all NaN/inf)")
    points, dups = merge_duplicates(raw[finite])
    return Cloud(
        points=points,
        path=path,
        format=fmt,
        n_read=len(raw),
        n_nonfinite=int((~finite).sum()),
        n_duplicates=dups,
        organized=organized,
    )


# -- text ---------------------------------------------------------------------
_SPLIT = re.compile(rb"[,;\t ]+")


def _is_number_row(tokens: list[bytes]) -> bool:
    try:
        [float(t) for t in tokens]
    except ValueError:
        return False
    return bool(tokens)


def _read_text(path: Path) -> tuple[np.ndarray, str, None]:
    """Whitespace/comma/semicolon separated text.

    Written here rather than with np.loadtxt (about 10x slower on 270k rows) or
    pandas (not a dependency): one bytes split and one vectorised float conversion.
    """
    data = path.read_bytes()
    if b"\0" in data[:4096]:
        raise InputError(f"{path}: binary content in a text cloud file")
    lines = data.splitlines()
    numbers = [(i, ln) for i, ln in enumerate(lines, 1) if (s := ln.strip()) and not s.startswith((b"#", b"//", b"%"))]
    # Leading header lines (column names, a .pts count line) are skipped.
    start = 0
    while start < min(len(numbers), 64):
        tokens = _SPLIT.split(numbers[start][1].strip())
        if _is_number_row(tokens) and len(tokens) >= 3:
            break
        start += 1
    body = numbers[start:]
    if not body:
        raise InputError(f"{path}: no rows of at least 3 numbers (x y z) found")
    count = numbers[start - 1][1].strip() if start else b""
    if count.isdigit() and int(count) != len(body):  # a count line (.pts) that the rows do not bear out
        raise InputError(f"{path}: header says {int(count):,} points; the file holds {len(body):,} rows")
    ncols = len(_SPLIT.split(body[0][1].strip()))
    flat = _SPLIT.split(b" ".join(ln.strip() for _, ln in body))
    try:
        values = np.array(flat, dtype=np.float64)
    except ValueError:
        values = None
    if values is None or values.size != ncols * len(body):
        for lineno, ln in body:
            tokens = _SPLIT.split(ln.strip())
            if len(tokens) != ncols or not _is_number_row(tokens):
                raise InputError(
                    f"{path}:{lineno}: expected {ncols} numbers, got {ln.strip()[:60].decode(errors='replace')!r}"
                )
        raise InputError(f"{path}: inconsistent rows")  # pragma: no cover - the loop finds the row
    if ncols < 3:
        raise InputError(f"{path}:{body[0][0]}: expected at least 3 columns (x y z), found {ncols}")
    return values.reshape(len(body), ncols), f"text ({ncols} columns)", None


# -- PLY ----------------------------------------------------------------------
def _read_ply(path: Path) -> tuple[np.ndarray, str, tuple[int, int] | None]:
    from printprep.io.meshes import load_ply

    ply, pts = load_ply(path)
    organized = None
    for el in ply.elements:
        if el.name == "range_grid":
            cols = rows = None
            for line in ply.obj_info:
                if line.startswith("num_cols"):
                    cols = int(line.split()[1])
                if line.startswith("num_rows"):
                    rows = int(line.split()[1])
            organized = (rows, cols) if rows and cols else None
    fmt = f"PLY {ply.header.splitlines()[1].split()[1]}"
    return pts, fmt, organized


# -- PCD ----------------------------------------------------------------------
def _read_pcd(path: Path) -> tuple[np.ndarray, str, tuple[int, int] | None]:
    """PCD via pypcd4; older v.5 headers (no VIEWPOINT) are upgraded to 0.7 first."""
    from pypcd4 import PointCloud

    data = path.read_bytes()
    end = data.find(b"\nDATA")
    if end < 0:
        raise InputError(f"{path}: not a PCD file (no DATA line in the header)")
    eol = data.find(b"\n", end + 1)
    eol = len(data) if eol < 0 else eol
    header = data[: eol + 1].decode("ascii", errors="replace").splitlines()
    keys = {ln.split()[0].upper() for ln in header if ln.strip() and not ln.startswith("#")}
    fixed: list[str] = []
    for ln in header:
        word = ln.split()[0].upper() if ln.split() else ""
        if word == "VERSION":
            ln = "VERSION 0.7"
        if word == "DATA" and "VIEWPOINT" not in keys:
            fixed.append("VIEWPOINT 0 0 0 1 0 0 0")
        fixed.append(ln)
    if "VERSION" not in keys:
        fixed.insert(0, "VERSION 0.7")
    body = data[eol + 1 :]
    stream: Any = io.BytesIO(("\n".join(fixed) + "\n").encode() + body)
    pc = PointCloud.from_fileobj(stream)
    for c in "xyz":
        if c not in pc.fields:
            raise InputError(f"{path}: PCD has no field {c!r} (fields: {' '.join(pc.fields)})")
    pts = pc.numpy(("x", "y", "z")).astype(np.float64)
    width, height = int(pc.metadata.width), int(pc.metadata.height)
    organized = (height, width) if height > 1 else None
    return pts, f"PCD {getattr(pc.metadata.data, 'value', pc.metadata.data)}", organized


# -- others -------------------------------------------------------------------
def _read_npy(path: Path) -> tuple[np.ndarray, str, None]:
    arr = np.load(path, allow_pickle=False)
    if arr.dtype.names:
        arr = np.column_stack([arr[c] for c in "xyz"])
    return np.asarray(arr, dtype=np.float64).reshape(-1, arr.shape[-1]), "NumPy .npy", None


def _read_obj(path: Path) -> tuple[np.ndarray, str, None]:
    rows = [ln.split()[1:4] for ln in path.read_bytes().splitlines() if ln.startswith(b"v ")]
    if not rows:
        raise InputError(f"{path}: OBJ has no 'v' vertex lines")
    return np.array(rows, dtype=np.float64), "OBJ vertices", None


def _read_off(path: Path) -> tuple[np.ndarray, str, None]:
    from printprep.io.meshes import parse_off

    vertices, _ = parse_off(path, need_faces=False)
    return vertices, "OFF vertices", None
