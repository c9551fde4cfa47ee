"""The closed surface at a distance from an open sheet, both sides: the band a shell is cut from.

The unsigned distance to the sheet on a grid (libigl's exact point-to-triangle distance over an AABB
tree), its level set at the distance by marching cubes (libigl). The distance is only wanted near the
sheet: it is found first at the centres of blocks of BLOCK^3 cells, and only the corners of blocks that
can reach the band are measured (the far ones, most of the grid, are outside; an exact query of a far
point is the slow one). A corner left out lies farther than ``distance + cell`` from the sheet, so no
cell edge from it crosses the level set: the surface is the one the whole grid would give.

Not PyMeshLab's uniform resampling, which the shell used before: on some sheets (the relief of a scan
seen from above, its steep faces bridging a depth jump) its spatial index allocates without end and the
process is killed for memory (24 GB), a known fault of that filter (MeshLab's tracker, "Uniform mesh
resampling using 25gb+ memory"); and it took 5-8 s where this takes 1-3.
"""

from __future__ import annotations

import numpy as np

from printprep.errors import InputError
from printprep.mesh import Mesh

__all__ = ["offset_band", "surface_distance", "BLOCK"]

BLOCK = 4  # cells along a block's side: the coarse level at which far parts of the grid are skipped


def offset_band(sheet: Mesh, *, distance: float, cell: float) -> Mesh:
    """The closed surface at ``distance`` from ``sheet`` (open or closed), on a grid of ``cell`` (the
    sheet's units), oriented outward from the band."""
    import igl

    v, f = _compact(sheet)
    lo = v.min(axis=0) - distance - 2 * cell
    n = np.ceil((v.max(axis=0) + distance + 2 * cell - lo) / cell).astype(np.int64) + 1
    nb = -(-n // BLOCK)
    bi = np.stack(np.meshgrid(*(np.arange(k) for k in nb[::-1]), indexing="ij")[::-1], axis=-1).reshape(-1, 3)
    centres = lo + (BLOCK * bi + (BLOCK - 1) / 2) * cell
    reach = distance + cell + np.sqrt(3.0) * (BLOCK - 1) / 2 * cell  # a corner of the block within distance + cell
    near_block = np.zeros(len(bi), bool)
    near_block[:] = igl.point_mesh_squared_distance(centres, v, f)[0] <= reach * reach
    z, y, x = np.meshgrid(*(np.arange(k) for k in n[::-1]), indexing="ij")
    corner = np.c_[x.ravel(), y.ravel(), z.ravel()]  # x fastest, as marching cubes reads the grid
    block = corner // BLOCK
    wanted = near_block[block[:, 0] + nb[0] * (block[:, 1] + nb[1] * block[:, 2])]
    grid = lo + corner * cell
    value = np.full(len(grid), cell)  # (distance - distance + cell): outside
    if wanted.any():
        value[wanted] = np.sqrt(igl.point_mesh_squared_distance(grid[wanted], v, f)[0]) - distance
    mv, mf, _ = igl.marching_cubes(value, grid, int(n[0]), int(n[1]), int(n[2]), 0.0)
    band = Mesh(mv, mf.astype(np.int64), sheet.name)
    return band if band.volume >= 0 else Mesh(mv, mf[:, ::-1].astype(np.int64), sheet.name)


def surface_distance(mesh: Mesh, points: np.ndarray) -> np.ndarray:
    """(n,) the exact distance from each point to ``mesh``'s faces (libigl's AABB tree): unlike
    ``analysis.deviation.point_mesh_distance``, exact on meshes with long faces beside short ones (a
    relief's walls and the faces bridging a depth jump), which that one only bounds from above."""
    import igl

    v, f = _compact(mesh)
    return np.sqrt(igl.point_mesh_squared_distance(np.ascontiguousarray(points, dtype=np.float64), v, f)[0])


def _compact(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) of ``mesh`` without the vertices no face uses, as libigl takes them."""
    used, faces = np.unique(mesh.faces, return_inverse=True)
    if len(mesh.faces) == 0 or not np.isfinite(mesh.vertices[used]).all():
        raise InputError("the surface has no faces or has coordinates that are not finite")
    return np.ascontiguousarray(mesh.vertices[used], dtype=np.float64), faces.reshape(-1, 3).astype(np.int64)
