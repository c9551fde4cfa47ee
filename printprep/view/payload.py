"""The binary a page's viewer draws: a mesh with per-face layers, or a cloud's points.

A mesh: ``PPM1``, uint32 vertices, faces, layers; float32 xyz (centred on the bounding box, so that float32
keeps the detail of a part far from the origin); the faces as uint16 when there are under 65,536 vertices,
else uint32; padding to 4 bytes; then per layer a uint8 name length, the ASCII name and one uint8 per face
(0-255). Little-endian throughout; ``js/viewer.js`` reads it. Points: float32 xyz, centred the same way.
"""

from __future__ import annotations

import struct

import numpy as np

from printprep.mesh import Mesh

__all__ = ["mesh_payload", "points_payload", "centre_of", "MAX_POINTS"]

MAX_POINTS = 300_000  # points drawn over the mesh (a random subset above it, fixed seed)


def centre_of(vertices: np.ndarray) -> np.ndarray:
    v = np.asarray(vertices, float)
    return (v.min(axis=0) + v.max(axis=0)) / 2 if len(v) else np.zeros(3)


def mesh_payload(mesh: Mesh, layers: dict[str, np.ndarray] | None = None, centre: np.ndarray | None = None) -> bytes:
    """``layers``: name -> one value per face in 0-255 (uint8)."""
    centre = centre_of(mesh.vertices) if centre is None else centre
    v = (np.asarray(mesh.vertices, float) - centre).astype("<f4")
    f = np.asarray(mesh.faces).astype("<u2" if len(v) < 65536 else "<u4")
    layers = layers or {}
    parts = [b"PPM1", struct.pack("<III", len(v), len(f), len(layers)), v.tobytes(), f.tobytes()]
    size = sum(len(p) for p in parts)
    parts.append(b"\0" * ((4 - size % 4) % 4))
    for name, values in layers.items():
        values = np.asarray(values)
        if values.shape != (len(f),):
            raise ValueError(f"layer {name}: {values.shape} values for {len(f)} faces")
        parts += [struct.pack("<B", len(name)), name.encode("ascii"), values.astype(np.uint8).tobytes()]
    return b"".join(parts)


def points_payload(points: np.ndarray, centre: np.ndarray, limit: int = MAX_POINTS) -> bytes:
    pts = np.asarray(points, float)
    if len(pts) > limit:
        pts = pts[np.sort(np.random.default_rng(0).choice(len(pts), limit, replace=False))]
    return (pts - centre).astype("<f4").tobytes()
