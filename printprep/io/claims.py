"""What a file's header claims, checked against the bytes that can hold it, before any reader allocates.

A header is a stranger's word: a 210-byte PLY that says it holds 2,000,000,000 faces made plyfile
allocate 15.7 GB before it found the end of the file, and a 2 MB 3MF whose model inflates to 2 GiB
took 5.4 GB. ``check_claims`` reads only the header (or a zip's directory) and refuses, in one line, a
claim the file cannot hold: "header says 2,000,000,000 faces; 36 bytes remain, room for at most 18".
Each element's smallest record is counted (a binary vertex of three floats is 12 bytes; an ASCII value
needs a digit and a separator), so the check never refuses an honest file. ``check_reading_memory``
then refuses a file whose reading alone would not fit in memory.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from printprep.errors import InputError

__all__ = ["check_claims", "check_reading_memory", "available_memory", "MAX_INFLATION", "SMALL_ENTRY"]

PLY_SIZES = {
    "char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
    "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4, "double": 8, "float64": 8,
}
ASCII_VALUE = 2  # the fewest bytes an ASCII value takes: one digit and a separator
MAX_INFLATION = 100  # a 3MF entry may inflate to at most this many times its compressed size ...
SMALL_ENTRY = 16 << 20  # ... unless it is under 16 MiB (small XML compresses well)
MEMORY_SHARE = 0.8  # a reading that needs more of the available memory than this is refused
TEXT_BYTES = 12  # memory a text cloud takes to read, per byte of the file (lines, tokens, floats)


def check_claims(path: Path) -> None:
    """An InputError (exit 4) for a header that claims more than the file can hold; nothing for other files."""
    ext = path.suffix.lower()
    # (OFF needs no check here: its parser counts the records it reads against the header, and allocates by
    # what it read, so a lie costs what the file holds and gets a more precise message)
    checker = {".ply": _ply, ".pcd": _pcd, ".npy": _npy, ".3mf": _zip}.get(ext)
    if checker is not None:
        checker(path)


def _lie(path: Path, claim: int, what: str, remaining: int, record: int) -> InputError:
    room = remaining // max(record, 1)
    return InputError(f"{path}: header says {claim:,} {what}; {remaining:,} bytes remain, room for at most {room:,}")


def _head(path: Path, limit: int = 1 << 16) -> bytes:
    with path.open("rb") as fh:
        return fh.read(limit)


def _ply(path: Path) -> None:
    head = _head(path)
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        return  # the reader says what is wrong
    eol = head.find(b"\n", end)
    remaining = path.stat().st_size - (eol + 1 if eol >= 0 else len(head))
    lines = head[:end].decode("ascii", errors="replace").splitlines()
    fmt = next((ln.split()[1] for ln in lines if ln.startswith("format") and len(ln.split()) > 1), "ascii")
    elements: list[tuple[str, int, int]] = []  # name, count, smallest record (bytes)
    for ln in lines:
        words = ln.split()
        if words[:1] == ["element"] and len(words) >= 3:
            try:
                elements.append((words[1], int(words[2]), 0))
            except ValueError:
                return
        elif words[:1] == ["property"] and elements:
            name, count, record = elements[-1]
            if fmt == "ascii":
                record += ASCII_VALUE  # a list takes at least its count
            elif len(words) >= 3 and words[1] == "list":
                record += PLY_SIZES.get(words[2], 1)  # an empty list: its count alone
            elif len(words) >= 2:
                record += PLY_SIZES.get(words[1], 1)
            elements[-1] = (name, count, record)
    for name, count, record in elements:
        need = count * record
        if count < 0 or need > remaining:
            raise _lie(path, count, {"vertex": "vertices", "face": "faces"}.get(name, f"{name} records"), remaining, record)
        remaining -= need


def _pcd(path: Path) -> None:
    head = _head(path)
    at = head.find(b"\nDATA")
    if at < 0:
        return
    eol = head.find(b"\n", at + 1)
    body_start = eol + 1 if eol >= 0 else len(head)
    remaining = path.stat().st_size - body_start
    fields: dict[str, list[str]] = {}
    for ln in head[:body_start].decode("ascii", errors="replace").splitlines():
        words = ln.split()
        if words and not words[0].startswith("#"):
            fields[words[0].upper()] = words[1:]
    try:
        sizes = [int(s) for s in fields.get("SIZE", [])]
        counts = [int(c) for c in fields.get("COUNT", ["1"] * len(sizes))]
        points = int(fields["POINTS"][0]) if "POINTS" in fields else int(fields["WIDTH"][0]) * int(fields.get("HEIGHT", ["1"])[0])
        data = fields.get("DATA", ["ascii"])[0].lower()
    except (ValueError, KeyError, IndexError):
        return
    if len(counts) != len(sizes):
        return
    record = sum(s * c for s, c in zip(sizes, counts, strict=True))
    if data == "binary":
        if points < 0 or points * record > remaining:
            raise _lie(path, points, "points", remaining, record)
    elif data == "binary_compressed":
        with path.open("rb") as fh:
            fh.seek(body_start)
            sizes_word = fh.read(8)
        if len(sizes_word) == 8:
            compressed, inflated = np.frombuffer(sizes_word, "<u4").tolist()
            if compressed > remaining - 8:
                raise InputError(f"{path}: header says {compressed:,} compressed bytes; {remaining - 8:,} remain")
            if inflated != points * record:
                raise InputError(f"{path}: header says {points:,} points of {record} bytes ({points * record:,} bytes); "
                                 f"the compressed block inflates to {inflated:,}")
    elif points < 0 or points * ASCII_VALUE * sum(counts) > remaining:
        raise _lie(path, points, "points", remaining, ASCII_VALUE * max(sum(counts), 1))


def _npy(path: Path) -> None:
    with path.open("rb") as fh:
        try:
            version = np.lib.format.read_magic(fh)
            read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            shape, _, dtype = read(fh)
        except Exception:  # noqa: BLE001 - not a .npy: the reader says so
            return
        remaining = path.stat().st_size - fh.tell()
    count = int(np.prod(shape, dtype=np.float64)) if len(shape) else 1
    if dtype.itemsize and count * dtype.itemsize > remaining:
        raise _lie(path, count, f"values of {dtype.itemsize} bytes (shape {shape})", remaining, dtype.itemsize)


def _zip(path: Path) -> None:
    try:
        with zipfile.ZipFile(path) as z:
            entries = z.infolist()
    except (zipfile.BadZipFile, OSError):
        return  # the reader says what is wrong
    cap = _memory_cap()
    for e in entries:
        limit = min(max(MAX_INFLATION * e.compress_size, SMALL_ENTRY), cap)
        if e.file_size > limit:
            raise InputError(
                f"{path}: entry {e.filename} inflates to {e.file_size:,} bytes from {e.compress_size:,} "
                f"({e.file_size / max(e.compress_size, 1):,.0f} times), over the limit of {limit:,} (a zip bomb, or a part too large to read here)"
            )


def available_memory() -> int | None:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def _memory_cap() -> int:
    avail = available_memory()
    return int(MEMORY_SHARE * avail / 8) if avail else 1 << 31  # an XML tree takes several times its text


def check_reading_memory(path: Path, text: bool) -> None:
    """Refuse a file whose reading alone would take more than the available memory (text clouds are the
    costly ones: TEXT_BYTES per byte of the file)."""
    avail = available_memory()
    if avail is None or not text:
        return
    need = path.stat().st_size * TEXT_BYTES
    if need > MEMORY_SHARE * avail:
        raise InputError(
            f"{path}: reading {path.stat().st_size / 2**30:.1f} GiB of text needs about {need / 2**30:.1f} GiB and "
            f"{avail / 2**30:.1f} GiB is available; convert it to binary PLY or split it, then thin it with --voxel or --max-points"
        )
