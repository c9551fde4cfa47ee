"""The mesh construction algorithm (MCA): a point cloud in, a triangulated surface out.

``mesh_cloud`` runs the paper's steps (planarity, Delaunay, circumradii, spectrum,
keep simplices with radius <= alpha, drop shared facets) and, for the solid rules,
carves from outside and resolves singular edges and vertices so that the surface
is a closed, outward-oriented 2-manifold by construction.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from printprep.errors import InputError
from printprep.io.clouds import merge_duplicates
from printprep.mca import solid as S
from printprep.mca.alpha import (
    AUTO_LADDER,
    Spectrum,
    auto_alpha,
    critical_all_points,
    critical_one_region,
    parse_alpha,
    spectrum,
)
from printprep.mca.delaunay import ensure_normals, measure, plane_frame, triangulate
from printprep.mca.planar import extrude, sheet_faces
from printprep.mesh import Mesh

__all__ = ["MCAResult", "Analysis", "analyse", "extract", "uses_solid", "mesh_cloud", "prepare_points", "PLANAR_TOLERANCE", "REGION_SHARE"]

PLANAR_TOLERANCE = 1e-4  # thickness / bounding-box diagonal below which a cloud is planar
REGION_SHARE = 0.001  # the solid rules drop regions holding less than this share of the volume
MIN_POINTS = 4
BRIDGING_MULTIPLE = 12.0  # auto alpha above this many point spacings: large holes were bridged
# A cloud that sealed within DENSE_MULTIPLE point spacings is sampled densely all round, and gets the two
# refinements below alpha: pockets, and uncovering points half a spacing deep. One that needs a larger alpha
# has holes far wider than its sampling (an unscanned base or side), and both would dig in through them:
# pockets carved at every ladder rung up to alpha took half the volume of the PCL bunny (sealed at 12
# spacings) and 37% of the Stanford range scan; the half-spacing depth took 16% off b9 and the milk carton.
DENSE_MULTIPLE = 6.0
# Uncovering points buried under creases (solid.uncover): an apex deeper than UNCOVER_DEPTH point spacings
# (UNCOVER_DEPTH_SPARSE for the other clouds) under a boundary facet, at most UNCOVER_HEIGHT x alpha, under a
# simplex whose circumradius exceeds UNCOVER_RADIUS spacings. Chosen on Spot (20k, seeds 1-14) and the 20 mm
# cube (20k, seeds 1-2), after pockets: depth 0.5 instead of 1 brings points over 0.5% of the diagonal from
# 36 to 20 and from 257 to 93 (surface p99 the same); a height of 1 x alpha brings Spot to 14 but the cube's
# p99 from 0.59% to 0.88%.
UNCOVER_DEPTH, UNCOVER_DEPTH_SPARSE, UNCOVER_HEIGHT, UNCOVER_RADIUS = 0.5, 1.0, 0.5, 1.5
# Pockets (solid.pockets): carved at each of POCKET_RUNGS (multiples of the point spacing) below alpha, a piece
# within POCKET_DEPTH x that rung of the samples holding at most POCKET_MOUTH x the rung x its opening's area.
# Measured on Spot (20k, seeds 1-14; points over 0.5% of the diagonal) and the cube (20k, seeds 1-2; surface
# p99, points over): every other half-spacing rung only: 164 points, Spot p99 0.38%; the half spacings: 20,
# cube 0.589%, 93; with 2.25 and 2.75 added (0.04 s at 270k): 14, 0.559%, 75; every quarter spacing: 14, 0.549%,
# 67 (0.15 s); rungs under 2 spacings: no better. Depth 1 or mouth 0.5: worse; depth 2 or mouth 2: the same.
POCKET_RUNGS = (2.0, 2.25, 2.5, 2.75, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5)
# the alphas (multiples of the spacing) auto compares on a dense cloud: its ladder from the lowest rung
# to the one above the densest (DENSE_MULTIPLE) and its pockets' rungs; a sparser cloud's ladder
# climbs beyond, where the escape radii are found again for every alpha
AUTO_ESCAPE = (min(AUTO_LADDER[0], POCKET_RUNGS[0]), 8.0)
POCKET_DEPTH, POCKET_MOUTH = 1.5, 1.0
# Creases (solid.creases), for the dense clouds after pockets: a simplex within CREASE_REACH point spacings of a
# sample whose centroid lies more than CREASE_CLEARANCE spacings outside the tangent plane of its vertex nearest
# to the centroid. Measured on the cube (20k, seeds 1-6; points over 0.5% of the diagonal, surface p99): clearance
# 0.03: 15, 0.31-0.36%; 0.1: 17, 0.33-0.37%; 0.25: 29; reach 2: 14 but p99 0.33-0.38%; 3 and 4: 17. Without
# creases: about 40 a seed, p99 0.53-0.56%. (Swept with the nearest sample over the cloud; the nearest vertex gives 18.)
# A vertex whose 16 neighbours lie near one plane (roughness under CREASE_ROUGHNESS, see delaunay.point_normals;
# 1/3 for points spread evenly) is preferred: cube 20k, 6 seeds, 18 -> 15 points over, p99 0.32-0.37% -> 0.31-0.36%
# (0.003: the same), Spot unchanged; a cloud whose median roughness is above it gets no creases (a few dozen points).
CREASE_CLEARANCE, CREASE_REACH, CREASE_ROUGHNESS = 0.1, 3.0, 0.01

Progress = Callable[[str], None]


@dataclass
class MCAResult:
    """What ``mesh_cloud`` built and how.

    ``mesh`` is in the cloud's units. ``closed`` says whether the surface is a
    closed 2-manifold (always true for the solid rules with a 3D cloud, or a plate).
    """

    mesh: Mesh
    point_index: np.ndarray
    rule: str
    alpha: float
    solid_rule: bool
    planar: bool
    spectrum: dict[str, float]
    n_points: int
    n_simplices: int
    n_flat: int
    spacing: float
    delaunay: str = "qhull"  # the program that triangulated: qhull or tetgen (see delaunay_engine)
    timings: dict[str, float] = field(default_factory=dict)
    stats: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


def prepare_points(points: np.ndarray, *, max_points: int | None = None, voxel: float | None = None, seed: int = 0) -> tuple[np.ndarray, dict[str, int]]:
    """Thin a cloud: keep the first point of each voxel of size ``voxel``, then at most ``max_points``
    chosen at random (fixed seed); returns (points, {"before": n, "after": m})."""
    info = {"before": len(points)}
    if voxel:
        if voxel <= 0 or not np.isfinite(voxel):
            raise InputError(f"--voxel {voxel:g} must be a positive length")
        keys = np.floor((points - points.min(axis=0)) / voxel).astype(np.int64)
        _, first = np.unique(keys, axis=0, return_index=True)
        points = points[np.sort(first)]
    if max_points and len(points) > max_points:
        if max_points < MIN_POINTS:
            raise InputError(f"--max-points {max_points} is below the {MIN_POINTS} points meshing needs")
        idx = np.random.default_rng(seed).choice(len(points), max_points, replace=False)
        points = points[np.sort(idx)]
    info["after"] = len(points)
    return points, info


BYTES_PER_POINT = 4500  # peak memory of the MCA per input point (measured, benchmarks/README.md)


def _available_memory() -> int | None:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def check_memory(n: int) -> None:
    """Refuse up front a cloud whose triangulation would not fit in memory, saying how to thin it."""
    need = n * BYTES_PER_POINT
    avail = _available_memory()
    if avail is not None and need > 0.8 * avail:
        fit = int(0.8 * avail / BYTES_PER_POINT)
        raise InputError(
            f"meshing {n:,} points needs about {need / 2**30:.1f} GiB and {avail / 2**30:.1f} GiB is available; "
            f"thin the cloud with --max-points {fit:,} or --voxel SIZE"
        )


def _check_cloud(points: np.ndarray) -> None:
    n = len(points)
    if n == 1:
        raise InputError(f"all points are identical (1 distinct point); meshing needs at least {MIN_POINTS} distinct points")
    if n < MIN_POINTS:
        raise InputError(f"the cloud has {n} distinct points; meshing needs at least {MIN_POINTS} (a tetrahedron)")
    centred = points - points.mean(axis=0)
    scale = np.abs(centred).max()
    if not np.isfinite(scale):
        raise InputError("coordinates overflow double precision; rescale the cloud (--units/--scale)")
    if scale == 0:
        raise InputError(f"all {n} points are identical; meshing needs points that span an area or a volume")
    sv = np.linalg.svd(centred[:: max(1, n // 100_000)] / scale, compute_uv=False)
    if sv[1] <= 1e-9 * sv[0]:
        raise InputError(f"all {n} points lie on one line; meshing needs points that span an area or a volume")
    check_memory(n)


def _resolve_alpha(
    rule: str | float, tri: Any, dual: Any, spec: Spectrum, spacing: float, meanwhile: Callable[[float], Any] | None = None
) -> tuple[float, str, dict[str, Any]]:
    extra: dict[str, Any] = {}
    if rule == "auto":
        choice = auto_alpha(tri, dual, spacing, spec, meanwhile)
        extra = {"ladder": choice.ladder, "multiple_of_spacing": choice.multiple, "plateau": choice.plateau, "early": choice.early}
        return choice.alpha, "auto", extra
    if rule == "median":
        return spec.median, "median", extra
    if rule == "all-points":
        return critical_all_points(tri), "all-points", extra
    if rule == "one-region":
        return critical_one_region(tri, spec), "one-region", extra
    if isinstance(rule, str) and rule.startswith("q"):
        return spec.quantile(float(rule[1:])), rule, extra
    alpha = float(rule)
    if not (spec.min <= alpha <= spec.max):
        raise InputError(f"alpha {alpha:g} is outside the spectrum {spec.describe()} of this cloud (a radius in the cloud's units)")
    return alpha, "value", extra


@dataclass
class Analysis:
    """Steps 1-3 of the MCA, computed once and shared by every alpha tried.

    ``gap``, ``sides`` and ``star``: what the solid's steps need whatever alpha is (``solid.sample_gap``
    for pockets and creases, ``solid.crease_sides``, ``solid.VertexStar`` for make_manifold): the
    first two for 3D clouds analysed for carving, the star once a dense cloud's pockets were carved."""

    points: np.ndarray
    planar: bool
    axes: np.ndarray
    tri: Any
    dual: Any
    spec: Spectrum
    spacing: float
    timings: dict[str, float]
    gap: np.ndarray | None = None
    sides: tuple[np.ndarray, np.ndarray] | None = None
    star: S.VertexStar | None = None


def analyse(
    points: np.ndarray,
    *,
    planar_tolerance: float = PLANAR_TOLERANCE,
    progress: Progress | None = None,
    meanwhile: Callable[[], object] | None = None,
    carving: bool = True,
    alpha: str | float = "auto",
) -> Analysis:
    """Planarity, Delaunay, circumradii and the alpha spectrum of a cloud (n, 3).

    ``meanwhile`` runs in a thread while Qhull triangulates (see ``triangulate``). ``carving``:
    the solid rules will carve (``uses_solid``), so the widest passages to the outside
    (``Dual.escape``, a spanning tree on this core) are found now, while the other core
    measures the simplices and builds ``Analysis.gap`` and ``sides``; otherwise the passages
    are found when first carved. ``alpha``: the rule ``extract`` will be given; the passages are
    found for the alphas it compares only (auto's: AUTO_ESCAPE; a number: itself), and for
    every alpha when another is carved later."""
    say = progress or (lambda _: None)
    points = np.ascontiguousarray(points, dtype=np.float64)
    if not np.isfinite(points).all():
        raise InputError("the cloud holds NaN or infinite coordinates; read it with read_cloud, which drops them")
    points, _ = merge_duplicates(points)
    _check_cloud(points)
    timings: dict[str, float] = {}
    t = time.perf_counter()
    centre, axes, thin = plane_frame(points)
    planar = thin <= planar_tolerance
    say("Delaunay triangulation" + (" (planar cloud, 2D)" if planar else ""))
    tri = triangulate(points, planar=planar, frame=(centre, axes), meanwhile=meanwhile, measured=False)
    timings["delaunay"] = time.perf_counter() - t
    t = time.perf_counter()
    say("circumradii and the alpha spectrum")
    dual = S.dual_graph(tri)  # on both cores
    with ThreadPoolExecutor(1) as pool:  # the spanning tree holds this core; the rest goes to the other
        beside = pool.submit(_beside_tree, tri, carving)
        if carving:
            dual.prepare_escape(*_compared_alphas(_rule(alpha), tri.spacing))
        spec, gap, sides = beside.result()
    an = Analysis(points, planar, axes, tri, dual, spec, tri.spacing, timings, gap, sides)
    timings["radii"] = time.perf_counter() - t
    return an


def _rule(alpha: str | float) -> str | float:
    """The alpha rule ('auto', 'median', ..., or a radius) of a user's text or number."""
    return parse_alpha(alpha) if isinstance(alpha, str) else parse_alpha(repr(float(alpha)))


def _compared_alphas(rule: str | float, spacing: float) -> tuple[float, float]:
    """(lo, hi): the alphas a rule carves at, for ``Dual.prepare_escape``."""
    if rule == "auto":
        return AUTO_ESCAPE[0] * spacing, AUTO_ESCAPE[1] * spacing
    if isinstance(rule, float):
        return rule, rule
    return 0.0, np.inf


def uses_solid(alpha: str | float, solid: bool | None) -> bool:
    """Whether ``extract`` builds the solid: asked for, or by default for alpha 'auto'."""
    if solid is not None:
        return solid
    return isinstance(alpha, str) and parse_alpha(alpha) == "auto"


def mesh_cloud(
    points: np.ndarray,
    *,
    planar_tolerance: float = PLANAR_TOLERANCE,
    progress: Progress | None = None,
    meanwhile: Callable[[], object] | None = None,
    **options: Any,
) -> MCAResult:
    """Mesh a cloud (n, 3) with the MCA; ``options`` are those of ``extract``."""
    alpha = options.get("alpha", "auto")
    carving = uses_solid(alpha, options.get("solid"))
    an = analyse(points, planar_tolerance=planar_tolerance, progress=progress, meanwhile=meanwhile, carving=carving, alpha=alpha)
    return extract(an, progress=progress, **options)


def extract(
    an: Analysis,
    *,
    alpha: str | float = "auto",
    solid: bool | None = None,
    hole_threshold: float = 0.0,
    region_threshold: float | None = None,
    thickness: float | None = None,
    progress: Progress | None = None,
    name: str = "part",
) -> MCAResult:
    """Steps 3-5 of the MCA for one alpha: the surface of the chosen simplices.

    Parameters
    ----------
    alpha : 'auto' | 'median' | 'all-points' | 'one-region' | 'qX' | float
        The rule or radius (cloud units).
    solid : bool, optional
        Carve from outside and make the surface a closed 2-manifold. Default: True
        for 'auto', False for the paper's rules (the paper's surface, exactly).
    hole_threshold, region_threshold : float
        Fill enclosed voids up to this volume; drop regions below this volume
        (MATLAB's HoleThreshold and RegionThreshold), in cloud units cubed.
    thickness : float, optional
        Planar clouds: extrude the 2D shape into a closed plate this thick.
    """
    say = progress or (lambda _: None)
    tri, dual, spec, points = an.tri, an.dual, an.spec, an.points
    timings = dict(an.timings)
    warnings: list[str] = []
    rule = _rule(alpha)
    solid_rule = uses_solid(rule, solid)

    t = time.perf_counter()
    say("choosing alpha")
    if solid_rule and tri.dim == 3 and an.gap is None:  # analysed without carving in mind
        an.gap, an.sides = _ahead(tri)
    # the pockets of the alpha auto's plateau proposes are carved while its regions are counted
    early = functools.partial(_pocket_step, an) if solid_rule and rule == "auto" and tri.dim == 3 else None
    value, rule_name, extra = _resolve_alpha(rule, tri, dual, spec, an.spacing, early)
    proposed = extra.pop("early", None)
    timings["alpha"] = time.perf_counter() - t

    t = time.perf_counter()
    stats: dict[str, Any] = dict(extra)
    facets: np.ndarray | None = None  # the surface, if the solid's steps found it already
    if solid_rule:
        say("carving the solid and resolving singular edges and vertices")
        dense = rule_name == "auto" and tri.dim == 3 and _dense(an, value)  # (a planar cloud samples an area)
        mask = S.carve(dual, value)
        normals = None
        if dense:
            step = proposed[1] if proposed is not None and proposed[0] == value else _pocket_step(an, value)
            assert step is not None
            pocket, sums = step
            carved, mask = mask, mask & ~pocket
            # the normals are turned out of the pocketed solid (out of the carved one: cube 20k, 17 -> 37 points over)
            sums = S.boundary_normals_after(tri, sums, carved, mask)
            stats["simplices_in_pockets"] = int(pocket.sum())
            normals = S.outward_normals(tri, sums)
            mask, creased = S.creases(
                tri, mask, normals, clearance=CREASE_CLEARANCE * an.spacing, reach=CREASE_REACH * an.spacing, max_roughness=CREASE_ROUGHNESS,
                gap=an.gap, sides=an.sides,
            )
            stats["simplices_in_creases"] = creased
        mask, flipped = S.make_manifold(tri, dual, mask, alpha=value, carved=True, star=an.star)
        with ThreadPoolExecutor(1) as pool:  # the regions on the other core; uncover and the surface meanwhile
            # (uncover's removals never split a region: see solid.uncover)
            regions = pool.submit(S.solid_components, dual, mask)
            uncovered = 0
            if tri.dim == 3:  # a planar cloud samples an area: its inner points are meant to be inside
                mask, uncovered = S.uncover(
                    tri, mask, depth=(UNCOVER_DEPTH if dense else UNCOVER_DEPTH_SPARSE) * an.spacing, min_radius=UNCOVER_RADIUS * an.spacing,
                    max_height=UNCOVER_HEIGHT * value, normals=normals, max_roughness=CREASE_ROUGHNESS,
                )
            surface = S.boundary_facets(tri, mask)  # for when no region is dropped, the usual case
            total = float(tri.size[mask].sum())
            min_region = total * REGION_SHARE if region_threshold is None else region_threshold
            mask, dropped = S.drop_small_regions(dual, mask, tri.size, min_region, components=regions.result())
        facets = None if dropped else surface
        stats.update(simplices_flipped=flipped, simplices_uncovered=uncovered, regions_dropped=dropped)
    else:
        mask = S.paper_solid(tri, value)
        if hole_threshold > 0:
            mask = S.fill_voids(dual, mask, max_size=hole_threshold, size=tri.size)
        if region_threshold:
            mask, dropped = S.drop_small_regions(dual, mask, tri.size, region_threshold)
            stats["regions_dropped"] = dropped
    timings["manifold"] = time.perf_counter() - t

    t = time.perf_counter()
    if facets is None:
        facets = S.boundary_facets(tri, mask)
    moved = _perturbed(an)
    vertices, faces = moved, facets
    if tri.dim == 2:
        faces = sheet_faces(tri.simplices, tri.coords, mask)
        if thickness is not None:
            if thickness <= 0 or not np.isfinite(thickness):
                raise InputError(f"--thickness {thickness:g} must be a positive length")
            vertices, faces = extrude(moved, faces, facets, np.cross(an.axes[0], an.axes[1]), thickness)
        else:
            warnings.append(
                "the cloud is planar: the result is a flat sheet with no volume; give --thickness to extrude it into a printable plate"
            )
    mesh, index = _compact(vertices, faces, name)
    timings["boundary"] = time.perf_counter() - t
    if len(mesh.faces) == 0:
        raise InputError(
            f"alpha {value:g} keeps no {'tetrahedra' if tri.dim == 3 else 'triangles'}; choose a larger alpha in {spec.describe()}"
        )
    on_surface = np.zeros(len(points), bool)
    on_surface[facets.ravel()] = True
    touched = np.zeros(len(points), bool)
    touched[tri.simplices[mask].ravel()] = True
    stats.update(
        kept_simplices=int(mask.sum()),
        solid_volume=float(tri.size[mask].sum()),
        points_on_surface=float(on_surface.mean()),
        points_missed=int((~touched).sum()),
    )
    if solid_rule and tri.dim == 3:
        _explain_open_scan(stats, warnings, extra, len(points))
    return MCAResult(
        mesh=mesh,
        point_index=index,
        rule=rule_name,
        alpha=value,
        solid_rule=solid_rule,
        planar=an.planar,
        spectrum={"min": spec.min, "median": spec.median, "max": spec.max},
        n_points=len(points),
        n_simplices=tri.n_simplices,
        n_flat=int(tri.flat.sum()),
        spacing=an.spacing,
        delaunay=tri.engine,
        timings=timings,
        stats=stats,
        warnings=warnings,
    )


def _dense(an: Analysis, alpha: float) -> bool:
    return alpha <= DENSE_MULTIPLE * an.spacing


def _pocket_step(an: Analysis, alpha: float) -> tuple[np.ndarray, np.ndarray] | None:
    """(pockets, the carved solid's boundary normals) of a dense cloud at ``alpha``; None for a sparse one.
    The normals and the vertex star (``an.star``) are built on the other core while the pockets are carved."""
    if not _dense(an, alpha):
        return None
    tri = an.tri
    rungs = [m * an.spacing for m in POCKET_RUNGS if m * an.spacing < alpha]
    with ThreadPoolExecutor(1) as pool:
        carved_normals = pool.submit(S.boundary_normals, tri, S.carve(an.dual, alpha))
        vertex_star = pool.submit(S.VertexStar, tri) if an.star is None else None
        pocket = S.pockets(tri, an.dual, alpha, rungs, depth=POCKET_DEPTH, mouth=POCKET_MOUTH, gap=an.gap)
        if vertex_star is not None:
            an.star = vertex_star.result()
        return pocket, carved_normals.result()


def _beside_tree(tri: Any, carving: bool) -> tuple[Spectrum, np.ndarray | None, tuple[np.ndarray, np.ndarray] | None]:
    """What ``analyse`` computes beside the spanning tree (on the other core, and on both where the
    tree waits for memory): the measures, the spectrum, and for carving in 3D ``_ahead``'s. At 270k
    points 0.84 s against the tree's 1.35 s; confined to one core, 1.41 s against 1.2 s."""
    measure(tri)
    gap, sides = _ahead(tri) if carving and tri.dim == 3 else (None, None)
    return spectrum(tri), gap, sides


def _ahead(tri: Any) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """What the solid's steps need whatever alpha is: the sample gaps (pockets, creases) and the
    simplices' nearest tangent planes (creases); and the planes themselves, if the triangulation
    left them (TetGen)."""
    ensure_normals(tri)
    return S.gaps_and_sides(tri, CREASE_ROUGHNESS)


def _explain_open_scan(stats: dict[str, Any], warnings: list[str], extra: dict[str, Any], n: int) -> None:
    missed = stats["points_missed"]
    if extra and not extra.get("plateau", True):
        warnings.append(
            "no alpha sealed the cloud into a solid: it looks like an open scan (one view) or a very sparse one; "
            "scan the object from all sides, or give an alpha and check the result with 'printprep alphas'"
        )
    elif extra and extra.get("multiple_of_spacing", 0) > BRIDGING_MULTIPLE:
        warnings.append(
            f"the cloud only sealed at alpha = {extra['multiple_of_spacing']:.0f} x the point spacing: it has holes much larger "
            "than its sampling (an unscanned base or side), and the solid bridges them and concavities with large flat "
            "faces; check the deviation in the report, or choose a smaller alpha with 'printprep alphas' and --solid"
        )
    elif missed > 0.01 * n:
        warnings.append(
            f"{missed} of {n} points ({missed / n:.1%}) lie outside the solid: the cloud may be an open scan "
            "(one view) or hold outliers; compare alphas with 'printprep alphas'"
        )


def _perturbed(an: Analysis) -> np.ndarray:
    """(n, 3) the points as the triangulation saw them (within 1e-6 of the cloud's half-extent, delaunay.PERTURBATION):
    the surface is then exactly the boundary of a valid triangulation, never self-intersecting."""
    tri = an.tri
    if tri.dim == 3:
        return tri.coords * tri.scale + tri.centre
    exact = (an.points - tri.centre) / tri.scale @ an.axes[:2].T
    return an.points + ((tri.coords - exact) * tri.scale) @ an.axes[:2]


def _compact(vertices: np.ndarray, faces: np.ndarray, name: str) -> tuple[Mesh, np.ndarray]:
    """The mesh of the used vertices, and for each the index of the input vertex it came from."""
    on = np.zeros(len(vertices), bool)
    on[faces.ravel()] = True
    used = np.nonzero(on)[0]
    number = np.cumsum(on) - 1  # the same as np.unique(return_inverse), without sorting the faces
    faces = number[faces] if faces.size else np.zeros((0, 3), np.int64)
    return Mesh(vertices[used], faces, name), used
