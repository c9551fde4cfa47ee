"""Before meshing, noisy clouds: each point moved onto a smooth surface fitted to its neighbours.

The MCA interpolates its points, so a scanner's noise becomes a crumpled skin. ``smooth_points`` is
jet smoothing (Cazals and Pouget 2003; CGAL's ``jet_smooth_point_set``) made edge-aware: each point
is projected onto the quadric height field (or plane, below) that best fits its SMOOTH_NEIGHBOURS nearest points in the
frame of its tangent plane, and a neighbour counts in the fit by how close its normal is to the point's
(weight exp(-((1 - |cos|) / (1 - cos SMOOTH_ANGLE))^2), the normals first filtered the same way), so
the faces on the far side of an edge or of an engraved letter's wall do not round it off. A wall thinner
than the neighbours' reach has its other side among them, facing the opposite way, which the weight (by
|cos|, the normals being unoriented) does not tell apart; but that side lies far off the quadric fitted to
the NORMAL_NEIGHBOURS nearest points, so each neighbour also counts by its residual from that quadric
(weight exp(-(residual / (SMOOTH_RESIDUAL x its spread))^2)). A 60 x 40 x 0.8 mm plate, 100k points:
the two sides pulled together to 10.6 sigma from the truth without either test; with the residual weight
the meshed plate is 0.277 sigma from the truth at 0.02% noise and 0.241 at 0.05% (its volume -0.04% and
+0.12%), against 0.351 and 0.336 (+0.13%, +0.36%) when each point took the nearest points' fit where the
wide one spread over twice as far; Spot 0.477 -> 0.450 and 0.285 -> 0.282 sigma, the cube and a torus
within 0.004 sigma of where they were (the cube's p99 0.082 -> 0.095% at 0.02%, 0.107 -> 0.094% at 0.05%;
SMOOTH_RESIDUAL 3: the cube 0.369 -> 0.415, the torus 0.231 -> 0.251). Measured
against the truth on noisy samples of other shapes (benchmarks/smoothing.py): an unweighted fit left
the 20 mm cube's points at 0.60 sigma from its surface at 100k points; the weighted one at 0.36.

Where the surface is flat the quadric's three curvature terms fit only noise, and its height at the point
follows more of it than a plane's does: each point also fits the plane (the same weighted neighbours; the
normal equations' last three rows and columns) and takes it where the median over its SMOOTH_NEIGHBOURS
neighbours of the F statistic of those terms against the plane is below SMOOTH_PLANE_F (a flat face's median
is about 0.8, the F(3, 42) distribution's), blended with the quadric within SMOOTH_PLANE_BLEND of it. One
point's own F decides too noisily: tested alone at 2.8, the torus at 0.05% noise went from 0.237 to 0.30
sigma. The blend keeps close points from taking different fits: switched outright, the 1M plate's surface
came out with 4.9% more area than the truth's (0.14.0's quadrics: 4.5%), blended 4.4%. At 100k points, blended,
the smoothed points of the 20 mm cube went from 0.293 to 0.227 sigma off the truth at 0.02% noise and from
0.275 to 0.205 at 0.05%, the plate from 0.263 to 0.182 and 0.259 to 0.174, trimesh's angle block (a machined
part, not tuned on) from 0.314 to 0.259 and 0.281 to 0.218; the torus and Spot moved by -0.003 to +0.001
sigma; shapes not tuned on: the hourglass 0.291 -> 0.270 and 0.254 -> 0.227, the beetle 0.394 -> 0.380 and
0.300 -> 0.277, Wuson 0.431 -> 0.427 and 0.317 -> 0.305, the Stanford bunny and Spot's subdivided surface by
-0.004 to 0.

Smoothing the points, rather than the mesh afterwards, was chosen by measurement: Taubin smoothing
(trimesh) and PyMeshLab's two-step smoothing of the MCA's mesh of a noisy 100k Spot left the surface
1.7 and 1.5 sigma from the truth on average (the raw mesh: 0.72), while the smoothed points gave 0.46
with k = 16; and the MCA then has fewer creases and flips to undo.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from printprep.mca.delaunay import median_spacing
from printprep.mca.tuning import (
    NOISY,
    NORMAL_NEIGHBOURS,
    SMOOTH_ANGLE,
    SMOOTH_CLAMP,
    SMOOTH_MIN_POINTS,
    SMOOTH_NEIGHBOURS,
    SMOOTH_PLANE_BLEND,
    SMOOTH_PLANE_F,
    SMOOTH_RESIDUAL,
)

__all__ = ["smooth_points", "measured_noise", "smoothed"]

CHUNK = 20_000  # points per block: the (block, k, 6) design matrices stay under 50 MB


def _frames(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.where(np.abs(normal[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u, np.cross(normal, u)


def _pca_normals(around: np.ndarray) -> np.ndarray:
    """The direction of least spread of each point's neighbours (m, k, 3): unit, unoriented."""
    q = around - around.mean(axis=1, keepdims=True)
    return np.linalg.eigh(np.einsum("nki,nkj->nij", q, q))[1][:, :, 0]  # type: ignore[no-any-return]


def _weights(normals: np.ndarray, normal: np.ndarray, angle: float) -> tuple[np.ndarray, np.ndarray]:
    """(the similarity weight of each neighbour's normal to the point's, the cosines)."""
    dot = np.einsum("nkj,nj->nk", normals, normal)
    return np.exp(-(((1.0 - np.abs(dot)) / (1.0 - np.cos(np.radians(angle)))) ** 2)), dot


def _fit(
    centre: np.ndarray, around: np.ndarray, normal: np.ndarray, weight: np.ndarray, nearest: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(height above each point (m, 3), along its normal, of the quadric fitted to its neighbours (m, k, 3), the
    height of the plane fitted to them with the same weights, the F statistic of the quadric's three curvature
    terms against that plane, the quadric's weighted residual spread). ``nearest``: first fit the quadric to the
    nearest that many neighbours only, then weigh every neighbour by its residual from that one,
    exp(-(residual / (SMOOTH_RESIDUAL x its spread))^2), and fit again: a wall's other side within reach lies far
    off the nearest points' quadric and drops out."""
    u, v = _frames(normal)
    xyz = np.matmul(around - centre[:, None, :], np.stack([u, v, normal], axis=2))
    x, y, z = xyz[..., 0], xyz[..., 1], np.ascontiguousarray(xyz[..., 2])
    basis = np.empty((len(x), 6, x.shape[1]))  # (m, 6, k): each monomial contiguous along the neighbours
    np.multiply(x, x, out=basis[:, 0])
    np.multiply(x, y, out=basis[:, 1])
    np.multiply(y, y, out=basis[:, 2])
    basis[:, 3], basis[:, 4], basis[:, 5] = x, y, 1.0
    if nearest is not None:
        coef, spread, _ = _solve(basis[:, :, :nearest], z[:, :nearest], weight[:, :nearest])
        residual = z - np.matmul(coef[:, None, :], basis)[:, 0]
        with np.errstate(over="ignore"):  # (a point whose nearest fit exactly: its far residuals weigh 0)
            weight = weight * np.exp(-((residual / (SMOOTH_RESIDUAL * np.maximum(spread, 1e-300)[:, None])) ** 2))
    coef, spread, plane = _solve(basis, z, weight, plane=True)
    assert plane is not None
    return coef[:, 5], plane[0], plane[1], spread


def _solve(
    basis: np.ndarray, z: np.ndarray, weight: np.ndarray, plane: bool = False
) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray] | None]:
    """(the weighted least-squares quadric's coefficients, its weighted residual spread, and with ``plane`` the
    plane's height at the point and the F statistic of the quadric's curvature terms against it) for the
    monomials ``basis`` (m, 6, k) at the heights ``z`` (m, k). A weighted sum of squared residuals is
    sum(w z^2) - coef . rhs at the solution, so the residuals themselves are never formed; the plane is the
    normal equations' last three rows and columns."""
    weighted = basis * weight[:, None, :]
    gram = np.matmul(weighted, basis.transpose(0, 2, 1)) + 1e-12 * np.eye(6)
    rhs = np.matmul(weighted, z[..., None])
    coef = np.linalg.solve(gram, rhs)[..., 0]
    zz = (weight * z * z).sum(axis=1)
    squares = np.maximum(zz - np.einsum("ni,ni->n", coef, rhs[..., 0]), 0.0)
    dof = np.maximum(weight.sum(axis=1) - 6.0, 1.0)
    spread = np.sqrt(squares / dof)
    if not plane:
        return coef, spread, None
    flat = np.linalg.solve(gram[:, 3:, 3:], rhs[:, 3:])[..., 0]
    flat_squares = np.maximum(zz - np.einsum("ni,ni->n", flat, rhs[:, 3:, 0]), 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):  # (an exact fit: no noise to test against)
        f_stat = np.nan_to_num((flat_squares - squares) / 3.0 / (squares / dof), nan=0.0, posinf=np.inf)
    return coef, spread, (flat[:, 2], f_stat)


def smooth_points(
    points: np.ndarray,
    *,
    neighbours: int = SMOOTH_NEIGHBOURS,
    angle: float = SMOOTH_ANGLE,
    progress: Any = None,
    tree: cKDTree | None = None,
    plane_test: float | None = SMOOTH_PLANE_F,
) -> tuple[np.ndarray, dict[str, Any]]:
    """(the points moved onto their fitted surfaces, what was done: the noise measured and how far points moved,
    in the cloud's units). Block by block, two blocks at a time (NumPy releases the GIL), in the leaf order of
    ``tree`` (a k-d tree of ``points``; built here when None): see ``_spatial_tree``."""
    n = len(points)
    k = min(neighbours, n)
    kn = min(NORMAL_NEIGHBOURS, k)
    centre = points.mean(axis=0)
    if progress:
        progress(f"smoothing {n} points: neighbours")
    order = (_spatial_tree(points) if tree is None else tree).indices
    p = np.asarray(points, float)[order] - centre
    tree = cKDTree(p, balanced_tree=False, compact_nodes=False)
    near = tree.query(p, k=k, workers=-1)[1].astype(np.int32)
    del tree
    normal = np.empty_like(p)
    filtered = np.empty_like(p)
    quadric, plane, f_stat, spread, shift = (np.empty(n) for _ in range(5))
    on_plane = np.zeros(n, bool)

    def normals(b: slice) -> None:  # PCA of the nearest NORMAL_NEIGHBOURS
        normal[b] = _pca_normals(p[near[b, :kn]])

    def filter_normals(b: slice) -> None:  # averaged over similar neighbours only (edges stay sharp)
        nn = normal[near[b, :kn]]
        w, dot = _weights(nn, normal[b], angle)
        s = ((w * np.sign(dot))[..., None] * nn).sum(axis=1)
        filtered[b] = s / np.linalg.norm(s, axis=1, keepdims=True)

    def fit(b: slice) -> None:
        w, _ = _weights(filtered[near[b]], filtered[b], angle)
        quadric[b], plane[b], f_stat[b], spread[b] = _fit(p[b], p[near[b]], filtered[b], w, nearest=kn if kn < k else None)

    def choose(b: slice) -> None:  # the plane where the neighbourhood's median F says its curvature is noise, blended
        middle = np.partition(f_stat[near[b]], k // 2, axis=1)[:, k // 2]
        on_plane[b] = middle < below
        share = np.clip((below + SMOOTH_PLANE_BLEND - middle) / (2 * SMOOTH_PLANE_BLEND), 0.0, 1.0)
        shift[b] = share * plane[b] + (1.0 - share) * quadric[b]

    below = -np.inf if plane_test is None else plane_test
    blocks = [slice(i, i + CHUNK) for i in range(0, n, CHUNK)]
    with ThreadPoolExecutor(2) as pool:
        for what, step in (("normals", normals), ("normals filtered", filter_normals), ("fitting", fit), ("fitting", choose)):
            if progress and step is not choose:
                progress(f"smoothing {n} points: {what}")
            list(pool.map(step, blocks))
    noise = float(np.median(spread))
    clamped = int((np.abs(shift) > SMOOTH_CLAMP * noise).sum())
    shift = np.clip(shift, -SMOOTH_CLAMP * noise, SMOOTH_CLAMP * noise)  # a larger move is a feature the fit missed, not noise
    moved = np.abs(shift)
    info = {
        "method": "edge-aware jet (quadric or plane) projection",
        "neighbours": k,
        "points_on_planes": int(on_plane.sum()),
        "angle_deg": angle,
        "noise": noise,
        "points_clamped": clamped,
        "moved_mean": float(moved.mean()),
        "moved_p99": float(np.percentile(moved, 99)),
        "moved_max": float(moved.max()),
    }
    out = np.empty_like(p)
    out[order] = p + shift[:, None] * filtered + centre
    return out, info


def _spatial_tree(points: np.ndarray) -> cKDTree:
    """A k-d tree of the points, quick to build. ``smooth_points`` works in its leaf order (``.indices``), where
    neighbours in space are neighbours in memory: every step gathers each point's neighbours, and on a cloud in
    random order (a uniform sample; merged scans) each gather misses the cache. The 270k noisy torus's neighbour
    query and gathers took 1.5-2.5 x as long in the sample's order, the whole smoothing 1.4-1.9 x."""
    return cKDTree(points, balanced_tree=False, compact_nodes=False)


def measured_noise(points: np.ndarray, sample: int = 20_000, seed: int = 0, tree: cKDTree | None = None) -> float:
    """The cloud's noise in its units, as ``smooth_points`` measures it, from a sample of its points (``tree``:
    a k-d tree of them, built here when None)."""
    n = len(points)
    pick = np.random.default_rng(seed).choice(n, min(sample, n), replace=False)
    tree = cKDTree(points) if tree is None else tree
    k = min(NORMAL_NEIGHBOURS, n)
    _, nb = tree.query(points[pick], k=k, workers=-1)
    normal = _pca_normals(points[nb])
    spread = _fit(points[pick], points[nb], normal, np.ones((len(pick), k)))[3]
    return float(np.median(spread))


def smoothed(points: np.ndarray, smooth: bool | None, progress: Any = None) -> tuple[np.ndarray, dict[str, Any]]:
    """(the points, smoothed when ``smooth`` is True, or None and the cloud's noise is above NOISY spacings; what was
    done). Lengths in the cloud's units."""
    if smooth is False or len(points) <= NORMAL_NEIGHBOURS:
        return points, {"done": False, "asked": smooth}
    if smooth is None and len(points) < SMOOTH_MIN_POINTS:
        return points, {"done": False, "asked": None, "why": f"{len(points)} points: too sparse to tell noise from shape"}
    tree = _spatial_tree(points)
    spacing = median_spacing(points, tree)
    noise = measured_noise(points, tree=tree)
    if smooth is None and noise <= NOISY * spacing:
        return points, {
            "done": False,
            "asked": None,
            "noise": noise,
            "spacing": spacing,
            "why": f"noise {noise / spacing:.3f} spacings: clean",
        }
    out, info = smooth_points(points, progress=progress, tree=tree)
    return out, {"done": True, "asked": smooth, "spacing": spacing, "noise_sampled": noise, **info}
