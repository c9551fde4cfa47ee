"""The one mesh type, and its conversions to the geometry libraries.

``Mesh`` is plain data: ``vertices (n, 3) float64`` in millimetres once inside
printprep, ``faces (m, 3) int64`` indexing them. Conversions to trimesh,
manifold3d and PyMeshLab live here so that no other module needs to know their
array conventions.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from printprep.errors import InputError

if TYPE_CHECKING:  # pragma: no cover
    import manifold3d
    import pymeshlab
    import trimesh

__all__ = ["Mesh", "drop_unreferenced", "face_keys", "vertex_keys", "membrane_faces", "signed_volume", "face_tetrahedra", "face_areas", "face_normals"]


@dataclass
class Mesh:
    """A triangle mesh.

    Attributes
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    name : str
        Object name (written into 3MF and ASCII STL ``solid`` lines).
    warnings : list of str
        What a reader had to work around (trailing bytes, skipped lines, ...).
    truncated : dict or None
        Set by a reader whose file ends before its header's count: ``{"format", "unit",
        "declared", "held"}`` (e.g. a binary STL whose header says 260 triangles and that holds 12).
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str = "part"
    warnings: list[str] = field(default_factory=list)
    truncated: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float64).reshape(-1, 3)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int64).reshape(-1, 3)
        if len(self.faces) and (self.faces.min() < 0 or self.faces.max() >= len(self.vertices)):
            raise InputError(
                f"mesh {self.name!r} has face indices outside 0..{len(self.vertices) - 1}"
            )

    # -- plain geometry -------------------------------------------------
    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) min and max corner of the referenced vertices."""
        if len(self.faces):
            mask = np.zeros(len(self.vertices), bool)
            mask[self.faces.ravel()] = True
            used = self.vertices[mask]
        else:
            used = self.vertices
        if len(used) == 0:
            return np.zeros((2, 3))
        return np.array([used.min(axis=0), used.max(axis=0)])

    @property
    def extents(self) -> np.ndarray:
        b = self.bounds
        return b[1] - b[0]

    @property
    def diagonal(self) -> float:
        return float(np.linalg.norm(self.extents))

    @property
    def volume(self) -> float:
        """Signed volume (positive for an outward-oriented closed mesh)."""
        return signed_volume(self.vertices, self.faces)

    @property
    def area(self) -> float:
        return float(face_areas(self.vertices, self.faces).sum())

    def copy(self) -> Mesh:
        return Mesh(self.vertices.copy(), self.faces.copy(), self.name, list(self.warnings))

    def transformed(self, matrix: np.ndarray) -> Mesh:
        """A copy with a (4, 4) affine transform applied to the vertices."""
        v = self.vertices @ matrix[:3, :3].T + matrix[:3, 3]
        faces = self.faces if np.linalg.det(matrix[:3, :3]) > 0 else self.faces[:, ::-1]
        return Mesh(v, faces.copy(), self.name, list(self.warnings))

    # -- conversions ------------------------------------------------------
    def to_trimesh(self) -> trimesh.Trimesh:
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False, validate=False)

    @classmethod
    def from_trimesh(cls, tm: Any, name: str = "part") -> Mesh:
        return cls(np.asarray(tm.vertices), np.asarray(tm.faces), name)

    def to_manifold(self) -> tuple[manifold3d.Manifold | None, str]:
        """(manifold3d.Manifold, ``"NoError"``) for a valid solid, else (None, manifold3d's status
        name, such as ``"NotManifold"``), the same on every supported manifold3d release."""
        from printprep.upstream import manifold_solid

        return manifold_solid(self.vertices, self.faces)

    @classmethod
    def from_manifold(cls, m: Any, name: str = "part") -> Mesh:
        out = m.to_mesh()
        return cls(np.asarray(out.vert_properties)[:, :3], np.asarray(out.tri_verts), name)

    def to_meshset(self) -> pymeshlab.MeshSet:
        import pymeshlab

        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(vertex_matrix=self.vertices, face_matrix=self.faces.astype(np.int32)))
        return ms

    @classmethod
    def from_meshset(cls, ms: Any, name: str = "part") -> Mesh:
        m = ms.current_mesh()
        return cls(m.vertex_matrix(), m.face_matrix(), name)


def drop_unreferenced(mesh: Mesh) -> Mesh:
    """``mesh`` without the vertices no face uses (the faces renumbered)."""
    used = np.zeros(len(mesh.vertices), bool)
    used[mesh.faces.ravel()] = True
    renumbered = np.cumsum(used) - 1  # (a pass over the faces: np.unique's sort took 0.3 s for 1.6M faces)
    return Mesh(mesh.vertices[used], renumbered[mesh.faces], mesh.name, list(mesh.warnings))


def vertex_keys(points: np.ndarray) -> np.ndarray:
    """(..., ) one opaque key per point of ``points`` (..., 3): its three coordinates' bits (equal keys, equal positions)."""
    return np.ascontiguousarray(points, dtype=np.float64).view(np.dtype((np.void, 24)))[..., 0]


def face_keys(mesh: Mesh) -> np.ndarray:
    """(faces,) one opaque key per face: its three vertex positions, in any order (a face of another mesh with
    the same corners has the same key, whatever its vertex indices or turn)."""
    return np.sort(vertex_keys(mesh.vertices[mesh.faces]), axis=1).view(np.dtype((np.void, 72)))[:, 0]


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m, 3) unnormalised right-hand-rule normals (length = 2 x area)."""
    tri = vertices[faces]
    return np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    return 0.5 * np.linalg.norm(face_normals(vertices, faces), axis=1)


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Divergence-theorem volume, computed about the centroid to limit round-off."""
    if len(faces) == 0:
        return 0.0
    return float(face_tetrahedra(vertices, faces)[0].sum() / 6.0)


def face_tetrahedra(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each face with the mean of all corners (the origin, which limits round-off): six times
    the tetrahedron's signed volume (m,), the sum of its corners less the origin (m, 3), and the
    origin (3,)."""
    tri = vertices[faces]
    origin = tri.reshape(-1, 3).mean(axis=0)
    tri = tri - origin
    vol6 = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2]))
    return vol6, tri.sum(axis=1), origin


def membrane_faces(f: np.ndarray, n_vertices: int) -> np.ndarray:
    """(faces,) bool: pairs of faces on the same three vertices with opposite winding, a wall inside a
    solid (two closed bodies glued on a face), both copies; other duplicates are not marked."""
    s = np.sort(f, axis=1)
    n = np.int64(n_vertices)
    key = (s[:, 0] * n + s[:, 1]) * n + s[:, 2]
    parity = ((f[:, 0] < f[:, 1]).astype(int) + (f[:, 1] < f[:, 2]) + (f[:, 2] < f[:, 0])) % 2
    uniq, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    odd = np.bincount(inverse, weights=parity, minlength=len(uniq))
    membrane = (counts == 2) & (odd == 1)
    return membrane[inverse]
