"""The planar case: a 2D alpha shape in the cloud's plane, and its extrusion into a plate."""

from __future__ import annotations

import numpy as np

__all__ = ["sheet_faces", "extrude"]


def sheet_faces(simplices: np.ndarray, coords2d: np.ndarray, solid: np.ndarray) -> np.ndarray:
    """The solid triangles, all wound counter-clockwise in the plane's frame."""
    tri = simplices[solid].copy()
    p = coords2d[tri]
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    cw = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] < 0
    tri[cw] = tri[cw][:, [0, 2, 1]]
    return tri


def extrude(
    points: np.ndarray, faces: np.ndarray, boundary: np.ndarray, normal: np.ndarray, thickness: float
) -> tuple[np.ndarray, np.ndarray]:
    """A closed plate: the sheet at the points (bottom, facing -normal), a copy shifted by
    ``thickness`` along ``normal`` (top), and walls along the boundary edges.

    ``faces`` must be counter-clockwise seen from +normal, ``boundary`` (k, 2) edges
    running counter-clockwise around the solid (as ``boundary_facets`` gives them).
    """
    used = np.unique(np.concatenate([faces.ravel(), boundary.ravel()]))
    remap = np.full(len(points), -1)
    remap[used] = np.arange(len(used))
    base = points[used]
    n = len(base)
    vertices = np.vstack([base, base + thickness * normal])
    f = remap[faces]
    b = remap[boundary]
    bottom = f[:, [0, 2, 1]]
    top = f + n
    a, c = b[:, 0], b[:, 1]
    walls = np.vstack([np.column_stack([a, c, c + n]), np.column_stack([a, c + n, a + n])])
    return vertices, np.vstack([bottom, top, walls])
