"""The closed surface at a distance from an open sheet, both sides: the band a shell is cut from.

The unsigned distance to the sheet on a grid (libigl's exact point-to-triangle distance over an AABB
tree), its level set at the distance by marching cubes over the cubes it passes through (libigl's sparse
marching cubes). The cubes are found by an octree: a block is split while it may hold a point at the
distance (its centre's distance within the distance, plus or minus a cell and half the block's diagonal),
down to blocks of BLOCK^3 cells whose cubes are measured. A cube left out has every corner on one side of
the level set, so it would hold no face: the surface is the one the whole grid would give (tested), at the
cost of the cubes near the level set, not the bounding box's (an exact query of a far point is the slow
one). Finest blocks of 2 cells, with the band's inside left out too: 7.3 s on the relief of the Stanford
bun090 scan (60k faces, 41,000 mm^2, T = 2 mm), against 9.2 s for blocks of 4 reaching into the band and
8.7 s for single cubes; on the relief of Spot seen from above (52k faces), 2.3-2.6 s against 2.8-3.1 s.

Not PyMeshLab's uniform resampling: on some sheets (the relief of a scan seen from above, its steep faces
bridging a depth jump) its spatial index allocates without end and the process is killed for memory
(24 GB), a known fault of that filter (MeshLab's tracker, "Uniform mesh resampling using 25gb+ memory");
on that relief without its longest faces, which it can do, it takes 5.7-8.2 s.
"""

from __future__ import annotations

import numpy as np

from printprep.analysis.deviation import exact_distance
from printprep.errors import InputError
from printprep.mesh import Mesh

__all__ = ["offset_band", "surface_distance", "BLOCK"]

BLOCK = 2  # cells along the side of the octree's finest blocks, whose cubes are measured
TOP_BLOCKS = 16  # the octree's top level has at most this many blocks along an axis
CHILDREN = np.indices((2, 2, 2)).reshape(3, -1).T
CORNERS = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]])


def offset_band(sheet: Mesh, *, distance: float, cell: float) -> Mesh:
    """The closed surface at ``distance`` from ``sheet`` (open or closed), on a grid of ``cell`` (the
    sheet's units), oriented outward from the band."""
    import igl

    v, f = _compact(sheet)
    lo = v.min(axis=0) - distance - 2 * cell
    cells = np.ceil((v.max(axis=0) + distance + 2 * cell - lo) / cell).astype(np.int64)  # along each axis
    size = BLOCK
    while (cells / size).max() > TOP_BLOCKS:
        size *= 2
    top = -(-cells // size)
    blocks = np.stack(np.meshgrid(*(np.arange(k) for k in top), indexing="ij"), axis=-1).reshape(-1, 3)
    while True:  # an octree's blocks, each kept while it may hold a point within a cell of the distance
        centres = lo + (blocks * size + size / 2) * cell
        half = np.sqrt(3.0) * size / 2 * cell
        d = np.sqrt(igl.point_mesh_squared_distance(centres, v, f)[0])
        blocks = blocks[(d <= distance + cell + half) & (d >= distance - cell - half)]
        if size == BLOCK or len(blocks) == 0:
            break
        size //= 2
        blocks = (2 * blocks[:, None, :] + CHILDREN[None]).reshape(-1, 3)
        blocks = blocks[(blocks * size < cells).all(axis=1)]
    cube = (BLOCK * blocks[:, None, :] + np.indices((BLOCK,) * 3).reshape(3, -1).T[None]).reshape(-1, 3)
    cube = cube[(cube < cells).all(axis=1)]
    if len(cube) == 0:  # the grid's rim lies beyond the distance, so only a degenerate sheet gets here
        raise InputError(f"offset: the surface has no extent at {distance:g} across a grid of {cell:g}")
    corner = cube[:, None, :] + CORNERS[None]  # each cube's eight, in the order libigl's marching cubes reads them
    key = corner[..., 0] + (cells[0] + 1) * (corner[..., 1] + (cells[1] + 1) * corner[..., 2])
    key, index = np.unique(key.ravel(), return_inverse=True)
    ijk = np.c_[key % (cells[0] + 1), key // (cells[0] + 1) % (cells[1] + 1), key // ((cells[0] + 1) * (cells[1] + 1))]
    grid = lo + ijk * cell
    value = np.sqrt(igl.point_mesh_squared_distance(grid, v, f)[0]) - distance
    mv, mf, _ = igl.marching_cubes(value, grid, index.reshape(-1, 8).astype(np.int64), 0.0)
    band = Mesh(mv, mf.astype(np.int64), sheet.name)
    return band if band.volume >= 0 else Mesh(mv, mf[:, ::-1].astype(np.int64), sheet.name)


def surface_distance(mesh: Mesh, points: np.ndarray) -> np.ndarray:
    """(n,) the exact distance from each point to ``mesh``'s faces (libigl's AABB tree): unlike
    ``analysis.deviation.point_mesh_distance``, exact on meshes with long faces beside short ones (a
    relief's walls and the faces bridging a depth jump), which that one only bounds from above."""
    return exact_distance(points, Mesh(*_compact(mesh)))[0]


def _compact(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) of ``mesh`` without the vertices no face uses, as libigl takes them."""
    used, faces = np.unique(mesh.faces, return_inverse=True)
    if len(mesh.faces) == 0 or not np.isfinite(mesh.vertices[used]).all():
        raise InputError("the surface has no faces or has coordinates that are not finite")
    return np.ascontiguousarray(mesh.vertices[used], dtype=np.float64), faces.reshape(-1, 3).astype(np.int64)
