"""Steps 1-2 of the MCA: planarity, Delaunay (HXT from Gmsh, or Qhull, or TetGen when installed), circumradii
(vectorised, no loops).

Points are centred and scaled to unit size before the Delaunay program sees them (coordinates of
1e12 or 1e-9 mesh the same as millimetres); radii are reported in the cloud's units.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from scipy.spatial import Delaunay, QhullError, cKDTree

from printprep.backend import WORKERS, Pending
from printprep.errors import BackendError, InputError
from printprep.mca.tuning import NORMAL_NEIGHBOURS, PERTURBATION

__all__ = ["Triangulation", "triangulate", "measure", "circumcentres", "delaunay_engine", "engine_note", "plane_frame", "median_spacing", "facet_radius", "FACET_OTHERS", "ENGINES", "ENGINE_NAMES"]

# FACET_OTHERS[d][j]: the local vertex indices of the facet opposite vertex j
# (orientation is fixed later, geometrically, against the opposite vertex).
FACET_OTHERS = {
    2: np.array([[1, 2], [0, 2], [0, 1]]),
    3: np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]]),
}
# scipy's default Delaunay options plus Q5: Qhull skips correcting the facets' outer planes at the end
# (a precision bookkeeping step). The triangulation is the same simplex for simplex (tested), 1.46x faster:
# 14.5 s -> 9.95 s for 270k points of Spot, 1.71 s -> 1.28 s for 50k of the 20 mm cube.
QHULL_OPTIONS = "Qbb Qc Qz Q12 Q5"
# TetGen (through MeshPy, an optional extra) gives the same non-flat tetrahedra as Qhull 3x faster;
# see ``delaunay_engine``. Q quiet, n neighbours, J keep every input point's number.
TETGEN_SWITCHES = "QnJ"
ENGINES = ("auto", "hxt", "qhull", "tetgen")
ENGINE_NAMES = {"hxt": "HXT (Gmsh)", "qhull": "Qhull (scipy)", "tetgen": "TetGen (MeshPy)"}
# Gmsh's 3D algorithm 10 is HXT (Marot, Pellerin and Remacle 2019), which ``gmsh.algorithm.tetrahedralize``
# then uses for a bare point set: the Delaunay tetrahedralization of the whole convex hull with exact
# predicates, the same tetrahedra as Qhull's on the perturbed coordinates (tested), 8x faster at 270k points
# (1.2 s against 10.3 s for a noisy torus) in half the memory.
GMSH_HXT = 10
ENGINE_VARIABLE = "PRINTPREP_DELAUNAY"
FLAT_TOLERANCE = 1e-8  # |det| below this x (longest edge)^dim: a flat simplex
PERTURBATION_SEED = 20240516


Measures = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # radius, size, flat, positive (``Triangulation``)


@dataclass
class Triangulation:
    """A Delaunay triangulation with its circumradii.

    Attributes
    ----------
    dim : 2 or 3
    engine : "hxt", "qhull" or "tetgen", the program that triangulated
    coords : (n, dim) float64, normalised (unit scale) and perturbed coordinates the triangulation was made of
    centre : (3,) float64, the cloud's centre: in 3D the perturbed points are coords x scale + centre
    scale : float, cloud units per normalised unit
    simplices : (t, dim + 1) int64
    neighbors : (t, dim + 1) int64, -1 across the convex hull
    spacing : float, median distance from a point to its nearest neighbour, cloud units
    normals : (n, 3) float64 or None, unit normal of the plane through each point's NORMAL_NEIGHBOURS
        nearest points (principal components; unoriented); 3D only, computed beside Qhull or by
        ``ensure_normals`` (``tangent_planes.outward_normals`` orients them)
    near : (n, NORMAL_NEIGHBOURS) int32 or None, those neighbours, nearest first (the point itself)
    roughness : (n,) float32 or None, how far those neighbours are from lying in one plane (``point_normals``)
    radius : (t,) float64, circumradius in cloud units; inf for flat simplices
    size : (t,) float64, area or volume in cloud units
    flat : (t,) bool
    positive : (t,) bool, the simplex's vertices in positive order (counter-clockwise in 2D); orients
        boundary facets without geometry (``boundary.boundary_facets``)

    The last four are the simplices' measures, computed by ``measure`` (``triangulate`` does unless
    told not to).
    """

    dim: int
    engine: str
    coords: np.ndarray
    centre: np.ndarray
    scale: float
    simplices: np.ndarray
    neighbors: np.ndarray
    spacing: float
    normals: np.ndarray | None = None
    near: np.ndarray | None = None
    roughness: np.ndarray | None = None
    measures: Measures | None = field(default=None, repr=False)

    def _measured(self) -> Measures:
        assert self.measures is not None, "the triangulation is not measured yet (delaunay.measure)"
        return self.measures

    @property
    def radius(self) -> np.ndarray:
        return self._measured()[0]

    @property
    def size(self) -> np.ndarray:
        return self._measured()[1]

    @property
    def flat(self) -> np.ndarray:
        return self._measured()[2]

    @property
    def positive(self) -> np.ndarray:
        return self._measured()[3]

    @property
    def n_simplices(self) -> int:
        return len(self.simplices)

    @cached_property
    def across(self) -> np.ndarray:
        """(t, dim + 1) ``neighbors`` with the hull's -1 as t: index a mask with a False appended."""
        return np.where(self.neighbors >= 0, self.neighbors, len(self.neighbors)).astype(np.int32 if len(self.neighbors) < 2**31 - 1 else np.int64)


def plane_frame(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(centre, principal axes (3, 3) rows by decreasing spread, thickness / diagonal)."""
    centre = points.mean(axis=0)
    centred = points - centre
    _, _, vt = np.linalg.svd(centred[:: max(1, len(points) // 200_000)], full_matrices=False)
    thickness = float(np.ptp(centred @ vt[2]))
    diag = float(np.linalg.norm(np.ptp(points, axis=0)))
    return centre, vt, thickness / diag if diag > 0 else 0.0


def median_spacing(coords: np.ndarray, tree: cKDTree | None = None) -> float:
    """Median distance from a point to its nearest neighbour."""
    sample = coords[:: max(1, len(coords) // 100_000)]
    d, _ = (cKDTree(coords) if tree is None else tree).query(sample, k=2)
    return float(np.median(d[:, 1]))


def point_normals(coords: np.ndarray, tree: cKDTree, k: int = 16) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(unit normals (n, 3), neighbours (n, k) int32, roughness (n,) float32): the direction of least
    spread of each point's k nearest points (PCA), unoriented, and that spread's share of the total
    (0 on a plane, 1/3 for points spread evenly in 3D). Block by block, so the (n, k, 3) gather stays small."""
    k = min(k, len(coords))
    normals = np.empty_like(coords)
    near = np.empty((len(coords), k), np.int32)
    roughness = np.empty(len(coords), np.float32)
    for i in range(0, len(coords), CHUNK):
        _, nb = tree.query(coords[i : i + CHUNK], k=k)
        q = coords[nb]
        q -= q.mean(axis=1, keepdims=True)
        values, vectors = np.linalg.eigh(np.einsum("nki,nkj->nij", q, q))
        normals[i : i + CHUNK] = vectors[:, :, 0]
        near[i : i + CHUNK] = nb
        roughness[i : i + CHUNK] = values[:, 0] / np.maximum(values.sum(axis=1), 1e-300)
    return normals, near, roughness


def ensure_normals(tri: Triangulation) -> np.ndarray | None:
    """``tri.normals``, filled in with ``tri.near`` and ``tri.roughness`` (3D) if the triangulation did not (TetGen)."""
    if tri.dim == 3 and tri.normals is None:
        tri.normals, tri.near, tri.roughness = point_normals(
            tri.coords, cKDTree(tri.coords, balanced_tree=False, compact_nodes=False), NORMAL_NEIGHBOURS
        )
    return tri.normals


def triangulate(
    points: np.ndarray,
    *,
    planar: bool,
    frame: tuple[np.ndarray, np.ndarray] | None = None,
    meanwhile: Callable[[], object] | None = None,
    measured: bool = True,
) -> Triangulation:
    """Delaunay of the cloud (2D in its plane when ``planar``) with circumradii.

    Qhull holds one core and releases the GIL, so the point spacing (a KD-tree) and
    ``meanwhile`` (work for later, such as imports) run in a thread on the other core; the
    thread has ended when this returns (a fork afterwards cannot copy a held lock). With
    ``measured=False`` the circumradii are left to ``measure``."""
    centre = points.mean(axis=0)
    scale = float(np.abs(points - centre).max())
    if not np.isfinite(scale) or scale == 0:
        raise InputError("the points have no extent (all identical) or overflow float64")
    coords = (points - centre) / scale
    if planar:
        assert frame is not None
        coords = ((points - centre) / scale) @ frame[1][:2].T
    dim = coords.shape[1]
    # Symbolic-perturbation stand-in: every coordinate moves by at most PERTURBATION of
    # the cloud's half-extent (10 nm on a 20 mm part) before Qhull sees it. Exactly
    # coplanar and cospherical points (flat CAD faces, samples of one triangle, grids)
    # otherwise make Qhull merge facets, 50x slower on a sampled cube (73 s against
    # 1.5 s at 50k points); Qhull's own joggle (QJ) is as fast but hides its perturbed
    # points, so inverted tetrahedra in the true coordinates made crossing faces. Here
    # every later step uses the same perturbed coordinates: one valid triangulation.
    # Why 1e-6 and not less: four samples of a plane make a sliver whose volume scales with
    # the perturbation. At 1e-10 most were flat (FLAT_TOLERANCE) and shedding them off the
    # boundary cascaded: the 20 mm cube at 100k points had faces 20 x alpha long, 7.5% of the
    # diagonal off the part (99th percentile 1.38%); at 1e-8 the slivers were barely
    # non-flat and worse (9.3% at 20k). From 1e-7 to 1e-5 the results agree; 1e-6 is mid-way.
    rng = np.random.default_rng(PERTURBATION_SEED)
    coords = coords + rng.uniform(-PERTURBATION, PERTURBATION, coords.shape)

    def beside() -> tuple[float, tuple[np.ndarray, np.ndarray, np.ndarray] | None]:
        tree = cKDTree(coords, balanced_tree=False, compact_nodes=False)
        spacing = median_spacing(coords, tree)
        # the points' tangent planes, for the solid's creases (creases.py): 270k points, 2 s of the
        # other core while Qhull runs 9 s on this one. Beside HXT (1.2 s, and its neighbours 1.6 s, on a slow
        # day) they are what sets the step's length. TetGen holds the GIL: after it, they would add those 2 s,
        # so they are left to ensure_normals, beside auto alpha's spanning tree.
        normals = point_normals(coords, tree, NORMAL_NEIGHBOURS) if dim == 3 and engine != "tetgen" else None
        if meanwhile is not None:
            meanwhile()
        return spacing, normals

    engine = delaunay_engine() if dim == 3 else "qhull"
    hxt = _hxt_start(coords) if engine == "hxt" else None  # forked before the thread starts
    with ThreadPoolExecutor(1) as pool:
        spacing = pool.submit(beside)
        try:
            if hxt is not None:
                simplices, neighbors = _hxt_result(hxt, len(coords))
            else:
                simplices, neighbors = _tetgen(coords) if engine == "tetgen" else _qhull(coords)
        except BackendError:
            if engine == "qhull" or os.environ.get(ENGINE_VARIABLE, "").strip().lower() == engine:
                raise
            engine = "qhull"  # chosen automatically: Qhull may still manage (it tells otherwise)
            simplices, neighbors = _qhull(coords)
        spacing_n, normals = spacing.result()
    normal, near, roughness = normals or (None, None, None)
    tri = Triangulation(dim, engine, coords, centre, scale, simplices, neighbors, spacing_n * scale, normal, near, roughness)
    return measure(tri) if measured else tri


def measure(tri: Triangulation) -> Triangulation:
    """``tri`` with its simplices' measures: circumradii, sizes, flatness, orientation."""
    radius, size, flat, positive = _circumradii(tri.coords, tri.simplices)
    tri.measures = (radius * tri.scale, size * tri.scale**tri.dim, flat, positive)
    return tri


def delaunay_engine() -> str:
    """The Delaunay program for 3D clouds: HXT (Gmsh, a requirement) where Gmsh loads, else TetGen when
    MeshPy is installed (``pip install 'printprep[tetgen]'``), else Qhull; the environment variable
    PRINTPREP_DELAUNAY = hxt, qhull or tetgen chooses. 2D clouds always go to Qhull.

    All three give the same tetrahedra wherever they have volume (tested; HXT and Qhull the same
    tetrahedra, flat ones too, on the perturbed coordinates): TetGen differs only in how flat
    tetrahedra (four coplanar points, e.g. samples of one flat face) tile a plane, which no solid
    keeps. For 270k points of a noisy torus HXT took 1.2 s, Qhull 10.3 s; TetGen took 3.3 s against
    Qhull's 10.3 s for 270k points of Spot. Gmsh's wheel links the system's OpenGL and X libraries
    (libGLU, libXft, ...): where they are missing Gmsh does not load and Qhull (or TetGen) is used.
    MeshPy carries TetGen (AGPL-3.0) and Triangle (free for non-commercial use), which is why it is an
    extra and not a requirement."""
    choice = os.environ.get(ENGINE_VARIABLE, "auto").strip().lower() or "auto"
    if choice not in ENGINES:
        raise InputError(f"{ENGINE_VARIABLE}={choice!r}: choose one of {', '.join(ENGINES)}")
    if choice == "qhull":
        return "qhull"
    if choice in ("auto", "hxt"):
        why = _gmsh_missing()
        if why is None:
            return "hxt"
        if choice == "hxt":
            raise InputError(f"{ENGINE_VARIABLE}=hxt needs Gmsh, which does not load here ({why})")
    try:
        import meshpy.tet  # noqa: F401
    except ImportError:
        if choice == "tetgen":
            raise InputError(f"{ENGINE_VARIABLE}=tetgen needs MeshPy: pip install 'printprep[tetgen]'") from None
        return "qhull"
    return "tetgen"


def engine_note(engine: str) -> str | None:
    """What to tell a user whose 3D cloud went to another program only because Gmsh does not load, or None."""
    choice = os.environ.get(ENGINE_VARIABLE, "auto").strip().lower() or "auto"
    why = _gmsh_missing() if engine != "hxt" and choice == "auto" else None
    if why is None:
        return None
    return (f"Gmsh does not load here ({why}), so {ENGINE_NAMES.get(engine, engine)} triangulated, slower than Gmsh's HXT "
            "(Qhull 8x at 270k points): the README's set-up names the system libraries Gmsh needs")


def _gmsh_missing() -> str | None:
    """Why Gmsh cannot be used here (one line), or None."""
    try:
        import gmsh  # noqa: F401
    except (ImportError, OSError) as exc:  # not installed; or a library it links is missing (libGLU.so.1: cannot open ...)
        return str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return None


def _hxt(coords: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """HXT's Delaunay tetrahedralization through Gmsh: (simplices, neighbours opposite each vertex, -1 on
    the hull)."""
    return _hxt_result(_hxt_start(coords), len(coords))


def _hxt_start(coords: np.ndarray) -> Pending:
    """HXT started in a forked child. Gmsh runs HXT in an OpenMP team, and GNU OpenMP does not survive a
    fork: a process that had run one hung in the next child that did (printprep forks for PyMeshLab, the
    batch's workers, the viewer's engine). The child is forked before ``triangulate``'s thread starts."""
    return Pending("the Delaunay step", _hxt_child, coords, library="Gmsh")


def _hxt_result(pending: Pending, n_points: int) -> tuple[np.ndarray, np.ndarray]:
    """(simplices in ascending rows, neighbours): Gmsh gives no neighbours, ``_neighbours`` finds them."""
    try:
        tets = pending.result()
    except BackendError as exc:
        raise BackendError(f"HXT (Gmsh) could not triangulate the cloud ({exc}); PRINTPREP_DELAUNAY=qhull tries Qhull") from exc
    if len(tets) == 0:  # coplanar or collinear points: Gmsh says so on its terminal and gives nothing
        raise BackendError("HXT (Gmsh) could not triangulate the cloud (all points nearly coplanar); PRINTPREP_DELAUNAY=qhull tries Qhull")
    simplices = _sorted_rows(tets)
    return simplices, _neighbours(simplices, n_points)


def _hxt_child(coords: np.ndarray) -> np.ndarray:
    """(t, 4) int32 tetrahedra, Gmsh's numbers less one (in the child)."""
    import gmsh

    # interruptible=False: Gmsh would take SIGINT from Python; readConfigFiles=False: no user's ~/.gmshrc
    gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        gmsh.option.setNumber("General.Verbosity", 0)  # its warnings (duplicate points skipped) not on our terminal
        gmsh.option.setNumber("General.NumThreads", 1)  # the other core computes the points' normals meanwhile
        gmsh.option.setNumber("Mesh.Algorithm3D", GMSH_HXT)
        tets, _ = gmsh.algorithm.tetrahedralize(np.ascontiguousarray(coords, dtype=np.float64).ravel())
    finally:
        gmsh.finalize()
    out = np.asarray(tets, dtype=np.int64).reshape(-1, 4) - 1  # Gmsh numbers from 1
    return out.astype(np.int32)  # half the bytes back to the parent


def _sorted_rows(simplices: np.ndarray) -> np.ndarray:
    """Each tetrahedron's vertices in ascending order, by a sorting network on the columns (5 comparisons;
    np.sort along rows of four is 6x slower). The order of a simplex's vertices carries nothing here: its
    orientation is measured (``Triangulation.positive``)."""
    a, b, c, d = (simplices[:, k] for k in range(4))
    a, b = np.minimum(a, b), np.maximum(a, b)
    c, d = np.minimum(c, d), np.maximum(c, d)
    a, c = np.minimum(a, c), np.maximum(a, c)
    b, d = np.minimum(b, d), np.maximum(b, d)
    b, c = np.minimum(b, c), np.maximum(b, c)
    return np.column_stack([a, b, c, d]).astype(np.int64)


def _neighbours(simplices: np.ndarray, n_points: int) -> np.ndarray:
    """(t, 4) the tetrahedron across the facet opposite each vertex, -1 across the hull, for rows of
    ascending vertices: each facet is a key of its three vertices, and the two tetrahedra that hold a key
    are neighbours. One key in 63 bits below 2^21 points; two above (lexsort)."""
    t = len(simplices)
    cols = [simplices[:, k].astype(np.int64) for k in range(4)]
    facets = [(cols[1], cols[2], cols[3]), (cols[0], cols[2], cols[3]), (cols[0], cols[1], cols[3]), (cols[0], cols[1], cols[2])]
    if n_points < 1 << 21:
        keys = np.empty((t, 4), np.int64)
        for j, (x, y, z) in enumerate(facets):
            keys[:, j] = (x << 42) | (y << 21) | z
        key = keys.ravel()
        order = np.argsort(key)
        sorted_key = key[order]
        same = np.flatnonzero(sorted_key[1:] == sorted_key[:-1])
    else:
        highs = np.empty((t, 4), np.int64)
        lows = np.empty((t, 4), np.int64)
        for j, (x, y, z) in enumerate(facets):
            highs[:, j], lows[:, j] = x, (y << 32) | z
        high, low = highs.ravel(), lows.ravel()
        order = np.lexsort((low, high))
        h, lo = high[order], low[order]
        same = np.flatnonzero((h[1:] == h[:-1]) & (lo[1:] == lo[:-1]))
    first, second = order[same], order[same + 1]
    across = np.full(4 * t, -1, np.int64)
    across[first] = second >> 2
    across[second] = first >> 2
    return across.reshape(t, 4)


def _qhull(coords: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    try:
        tri = Delaunay(coords, qhull_options=QHULL_OPTIONS)
    except QhullError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "QhullError"
        raise BackendError(f"Qhull could not triangulate the cloud ({first})") from exc
    return tri.simplices.astype(np.int64), tri.neighbors.astype(np.int64)


def _tetgen(coords: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """TetGen's Delaunay tetrahedralization: (simplices, neighbours opposite each vertex, -1 on the hull)."""
    from meshpy.tet import MeshInfo, Options, build

    info = MeshInfo()
    info.set_points(coords)
    try:
        out = build(info, options=Options(TETGEN_SWITCHES))
    except RuntimeError as exc:  # flat or collinear clouds: TetGen error code 10
        raise BackendError(f"TetGen could not triangulate the cloud ({exc}); PRINTPREP_DELAUNAY=qhull tries Qhull") from exc
    return _rows(out.elements, 4), _rows(out.neighbors, 4)


def _rows(array: Any, width: int) -> np.ndarray:
    """A MeshPy array as (n, width) int64. MeshPy gives rows one at a time; chaining them into
    ``np.fromiter`` is 4x faster than ``np.array`` of the rows (0.43 s for 1.76M tetrahedra)."""
    n = len(array)
    flat = itertools.chain.from_iterable(map(array.__getitem__, range(n)))
    return np.fromiter(flat, dtype=np.int64, count=n * width).reshape(n, width)


CHUNK = 1 << 15  # rows per block of the per-simplex formulas: their temporaries stay in cache (5x faster)


def _by_chunks(fn: Callable[..., Any], rows: np.ndarray, *args: Any) -> Any:
    """``fn(*args, rows)`` evaluated block by block and concatenated (one array or a tuple).

    NumPy releases the GIL inside each operation, so blocks go to a thread per core:
    1.4-1.9x faster on this machine's two cores (the same numbers, block for block)."""
    starts = range(0, max(len(rows), 1), CHUNK)
    if WORKERS > 1 and len(starts) > 2:
        with ThreadPoolExecutor(min(WORKERS, 4)) as pool:
            parts = list(pool.map(lambda i: fn(*args, rows[i : i + CHUNK]), starts))
    else:
        parts = [fn(*args, rows[i : i + CHUNK]) for i in starts]
    if isinstance(parts[0], tuple):
        return tuple(np.concatenate(p) for p in zip(*parts, strict=True))
    return np.concatenate(parts)


def _circumradii(coords: np.ndarray, simplices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Circumradius, size, flatness and orientation (determinant > 0) of every simplex (normalised units)."""
    return _by_chunks(_circumradii_block, simplices, coords)  # type: ignore[no-any-return]


def _circumradii_block(coords: np.ndarray, simplices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    _, edges, det, num = _circumcentre_terms(coords, simplices)
    longest = np.max([np.einsum("ij,ij->i", e, e) for e in edges], axis=0) ** 0.5
    size = np.abs(det) / (6.0 if coords.shape[1] == 3 else 2.0)
    flat = np.abs(det) <= FLAT_TOLERANCE * longest ** coords.shape[1]
    with np.errstate(divide="ignore", invalid="ignore"):
        radius = np.linalg.norm(num, axis=1) / (2.0 * np.abs(det))
    radius[flat] = np.inf
    return radius, size, flat, det > 0


def _circumcentre_terms(coords: np.ndarray, simplices: np.ndarray) -> tuple[np.ndarray, list[np.ndarray], np.ndarray, np.ndarray]:
    """(first vertex a, edges from it, determinant, numerator): the circumcentre is a + numerator / (2 det)."""
    a = coords[simplices[:, 0]]
    edges = [coords[simplices[:, k]] - a for k in range(1, simplices.shape[1])]
    if coords.shape[1] == 3:
        u, v, w = edges
        vw, wu, uv = np.cross(v, w), np.cross(w, u), np.cross(u, v)
        det = np.einsum("ij,ij->i", u, vw)
        num = (
            np.einsum("ij,ij->i", u, u)[:, None] * vw
            + np.einsum("ij,ij->i", v, v)[:, None] * wu
            + np.einsum("ij,ij->i", w, w)[:, None] * uv
        )
    else:
        u, v = edges
        det = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
        uu, vv = np.einsum("ij,ij->i", u, u), np.einsum("ij,ij->i", v, v)
        num = np.column_stack([v[:, 1] * uu - u[:, 1] * vv, u[:, 0] * vv - v[:, 0] * uu])
    return a, edges, det, num


def circumcentres(tri: Triangulation) -> np.ndarray:
    """(t, d) the simplices' circumcentres (normalised units, as ``tri.coords``), by the formula of their radii;
    their centroids where flat."""
    centre: np.ndarray = _by_chunks(_circumcentre_block, tri.simplices, tri.coords)
    flat = np.flatnonzero(tri.flat)
    centre[flat] = tri.coords[tri.simplices[flat]].mean(axis=1)
    return centre


def _circumcentre_block(coords: np.ndarray, simplices: np.ndarray) -> np.ndarray:
    a, _, det, num = _circumcentre_terms(coords, simplices)
    with np.errstate(divide="ignore", invalid="ignore"):
        return a + num / (2.0 * det)[:, None]  # type: ignore[no-any-return]


def facet_radius(coords: np.ndarray, facets: np.ndarray) -> np.ndarray:
    """Circumradius of triangle facets (3D) or half length of edge facets (2D)."""
    return _by_chunks(_facet_radius_block, facets, coords)  # type: ignore[no-any-return]


def _facet_radius_block(coords: np.ndarray, facets: np.ndarray) -> np.ndarray:
    if facets.shape[1] == 2:
        return 0.5 * np.linalg.norm(coords[facets[:, 1]] - coords[facets[:, 0]], axis=1)
    a = coords[facets[:, 0]]
    ab, ac = coords[facets[:, 1]] - a, coords[facets[:, 2]] - a
    bc = ac - ab
    cross = np.linalg.norm(np.cross(ab, ac), axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.linalg.norm(ab, axis=1) * np.linalg.norm(ac, axis=1) * np.linalg.norm(bc, axis=1) / (2.0 * cross)
    return np.where(cross > 0, r, np.inf)
