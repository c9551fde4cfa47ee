"""The MCA's steps in order: ``analyse`` (steps 1-3, once per cloud) and ``extract`` (steps 3-5, per alpha).

What runs beside what
---------------------
This machine has two cores, and numpy, scipy and Qhull release the GIL; so these pairs run at once,
one on a thread (``beside``), and this is the only list of them:

=====================================================  ==========================================================
on this core                                           on the other
=====================================================  ==========================================================
Qhull's Delaunay (``delaunay.triangulate``)            the point spacing and tangent planes; the report's imports
the escape radii's spanning tree (``Dual``)            circumradii, spectrum, sample gaps and crease sides
the pockets of the alpha auto's plateau proposes       auto alpha counting the plateau's regions (alpha.py)
the pockets (``pockets.pockets``)                      the carved solid's boundary normals, then the vertex star
uncover and the boundary facets                        the solid's regions (uncover never splits one)
=====================================================  ==========================================================

Each pair gives the same result as running one after the other (the face hashes of
benchmarks/face_hashes.py do not change).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from printprep.errors import InputError
from printprep.io.clouds import merge_duplicates
from printprep.mca.alpha import Spectrum, auto_alpha, compared_alphas, resolve_alpha, rule_of, spectrum
from printprep.mca.boundary import boundary_facets, boundary_normals, boundary_normals_after, compact, written_points
from printprep.mca.creases import creases, fill_behind
from printprep.mca.delaunay import Triangulation, ensure_normals, measure, plane_frame, triangulate
from printprep.mca.facet_graph import Dual, dual_graph
from printprep.mca.fidelity import explain_open_scan, fidelity
from printprep.mca.manifold_repair import VertexStar, join_points, make_manifold
from printprep.mca.planar import extrude, sheet_faces
from printprep.mca.pockets import pockets
from printprep.mca.points import check_cloud
from printprep.mca.regions import carve, drop_small_regions, fill_voids, paper_solid, solid_components
from printprep.mca.seal import cut_solid, cut_terms, oriented_normals
from printprep.mca.tangent_planes import gaps_and_sides, noise_level, outward_normals
from printprep.mca.tuning import (
    CREASE_CLEARANCE,
    CREASE_NOISE,
    CREASE_REACH,
    CREASE_ROUGHNESS,
    DENSE_MULTIPLE,
    FIDELITY_MAX_SHARE,
    FIDELITY_TOLERANCE,
    FILL_PASSES,
    FILL_REACH,
    ONE_VIEW_SHARE,
    PLANAR_TOLERANCE,
    PLATEAU_TOLERANCE,
    POCKET_DEPTH,
    POCKET_MOUTH,
    POCKET_ROUGHNESS,
    POCKET_RUNGS,
    REGION_SHARE,
    REJOIN_RADIUS,
    SEAL_ROUGHNESS,
    TUNNEL_BALL,
    TUNNEL_DETOUR,
    TUNNEL_GAP,
    TUNNEL_GROWTH,
    TUNNEL_MARGIN,
    TUNNEL_ROUNDS,
    UNCOVER_DEPTH,
    UNCOVER_DEPTH_SPARSE,
    UNCOVER_FAR,
    UNCOVER_FAR_SAMPLE,
    UNCOVER_FAR_SHARE,
    UNCOVER_HEIGHT,
    UNCOVER_RADIUS,
)
from printprep.mca.uncover import tunnels, uncover
from printprep.mesh import Mesh

__all__ = ["MCAResult", "Analysis", "analyse", "extract", "mesh_cloud", "uses_solid", "beside", "find_cut"]

Progress = Callable[[str], None]
T = TypeVar("T")
U = TypeVar("U")


def beside(other: Callable[[], T], here: Callable[[], U]) -> tuple[T, U]:
    """(``other()``, ``here()``), ``other`` run on a thread (the other core) while ``here`` runs on this one."""
    with ThreadPoolExecutor(1) as pool:
        there = pool.submit(other)
        mine = here()
        return there.result(), mine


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


@dataclass
class Analysis:
    """Steps 1-3 of the MCA, computed once and shared by every alpha tried.

    ``gap``, ``sides`` and ``star``: what the solid's steps need whatever alpha is (``tangent_planes.sample_gap``
    for pockets and creases, ``tangent_planes.crease_sides``, ``manifold_repair.VertexStar``): the first two for
    3D clouds analysed for carving, the star once a dense cloud's pockets were carved."""

    points: np.ndarray
    planar: bool
    axes: np.ndarray
    tri: Any
    dual: Dual
    spec: Spectrum
    spacing: float
    timings: dict[str, float]
    gap: np.ndarray | None = None
    sides: tuple[np.ndarray, np.ndarray] | None = None
    star: VertexStar | None = None
    sealing_alpha: float | None = None  # auto's alpha, where its carving sealed (a plateau), once found
    noise: float | None = None  # the scan's noise (``tangent_planes.noise_level``), once measured
    cut: tuple[np.ndarray, np.ndarray] | None = None  # (the minimum cut's solid, points joined; the oriented normals): any alpha's
    cut_ahead: Callable[[], tuple[np.ndarray, np.ndarray] | None] | None = None  # the cut being found elsewhere: waits for it (None: failed)


@contextmanager
def _timed(timings: dict[str, float], stage: str) -> Iterator[None]:
    t = time.perf_counter()
    yield
    timings[stage] = timings.get(stage, 0.0) + time.perf_counter() - t  # (a stage run twice counts twice)


def analyse(
    points: np.ndarray,
    *,
    planar_tolerance: float = PLANAR_TOLERANCE,
    progress: Progress | None = None,
    meanwhile: Callable[[], object] | None = None,
    carving: bool = True,
    alpha: str | float = "auto",
    triangulated: Callable[[Triangulation, Dual], object] | None = None,
) -> Analysis:
    """Planarity, Delaunay, circumradii and the alpha spectrum of a cloud (n, 3).

    ``meanwhile`` runs in a thread while Qhull triangulates (see ``triangulate``). ``carving``:
    the solid rules will carve (``uses_solid``), so the widest passages to the outside
    (``Dual.escape``, a spanning tree on this core) are found now, while the other core
    measures the simplices and builds ``Analysis.gap`` and ``sides``; otherwise the passages
    are found when first carved. ``alpha``: the rule ``extract`` will be given; the passages are
    found for the alphas it compares only (auto's: AUTO_ESCAPE; a number: itself), and for
    every alpha when another is carved later. ``triangulated(tri, dual)`` is called as soon as the facet graph
    is built and the simplices measured, before the spectrum (``printprep view`` forks its minimum cut's helper
    there)."""
    say = progress or (lambda _: None)
    points = np.ascontiguousarray(points, dtype=np.float64)
    if not np.isfinite(points).all():
        raise InputError("the cloud holds NaN or infinite coordinates; read it with read_cloud, which drops them")
    points, _ = merge_duplicates(points)
    check_cloud(points)
    timings: dict[str, float] = {}
    with _timed(timings, "delaunay"):  # step 1, planarity; step 2, the Delaunay
        centre, axes, thin = plane_frame(points)
        planar = thin <= planar_tolerance
        say("Delaunay triangulation" + (" (planar cloud, 2D)" if planar else ""))
        tri = triangulate(points, planar=planar, frame=(centre, axes), meanwhile=meanwhile, measured=False)
    with _timed(timings, "radii"):  # step 2, the circumradii; step 3, the spectrum
        say("circumradii and the alpha spectrum")
        dual = dual_graph(tri)  # on both cores
        if triangulated is not None:
            measure(tri)  # (what the caller gets is measured: beside the tree below, otherwise)
            triangulated(tri, dual)

        def escape() -> None:
            if carving:
                dual.prepare_escape(*compared_alphas(rule_of(alpha), tri.spacing))

        measured, _ = beside(functools.partial(_measures, tri, carving), escape)
        spec, gap, sides = measured
    return Analysis(points, planar, axes, tri, dual, spec, tri.spacing, timings, gap, sides)


def uses_solid(alpha: str | float, solid: bool | None) -> bool:
    """Whether ``extract`` builds the solid: asked for, or by default for alpha 'auto'."""
    if solid is not None:
        return solid
    return isinstance(alpha, str) and rule_of(alpha) == "auto"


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
    seal: bool | None = None,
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
    seal : bool, optional
        The solid by a minimum cut (``seal``) instead of carving: default for the auto rule on a cloud
        with unscanned openings (it sealed only above DENSE_MULTIPLE spacings) whose tangent planes hold.
    """
    say = progress or (lambda _: None)
    rule = rule_of(alpha)
    solid_rule = uses_solid(rule, solid)
    timings = dict(an.timings)
    with _timed(timings, "alpha"):  # step 3: alpha from the spectrum
        say("choosing alpha")
        value, rule_name, extra, proposed = _choose_alpha(an, rule, solid_rule)
    sealing = leaks = False
    if solid_rule:
        if rule_name == "auto" and an.tri.dim == 3 and extra.get("plateau"):
            an.sealing_alpha = value
        if seal is not None:
            sealing = seal and an.tri.dim == 3
        else:
            leaks = rule_name != "auto" and _leaks(an, value)
            sealing = (leaks and _planes_hold(an.tri)) or _seals(an, value, rule_name)
    built = _build(an, value, rule_name, solid_rule, sealing, proposed, hole_threshold, region_threshold, thickness, name, timings, say,
                   leaks=leaks)
    if seal is None and "fidelity" in built[3] and not (leaks and sealing):  # a leaking carve is a crust: the cut stands
        # The cut is for clouds with openings (they sealed only above DENSE_MULTIPLE spacings), and for clouds that
        # carving sealed but whose scanned points it buried or dropped, however few (a mug's floor with its bottom
        # unscanned; a pipe with a 1.2 mm wall, base unscanned, 92k points with noise: carving notched the wall's rim,
        # 17 points up to 1.19% of the diagonal off, the cut none. Once, only more than FIDELITY_MAX_SHARE off).
        # Each is compared with the other method's solid, and the one that keeps more scanned points on its surface
        # stands; on a tie, the one with less surface spanning what was not scanned (a torus with its base unscanned:
        # both keep every point, carving bridges 32% of its surface, the cut 7%), then carving. A ball whose contact
        # with a table was cleaned away seals at 16 spacings, yet carving keeps every point on it, where the cut of
        # its cospherical samples lost 30%.
        other = None
        if sealing:
            other = _build(an, value, rule_name, solid_rule, False, proposed, hole_threshold, region_threshold, thickness, name, timings, say)
            if _fidelity_key(other) <= _fidelity_key(built):
                built = other
        elif built[3]["fidelity"]["points_off"] and _planes_hold(an.tri):
            other = _build(an, value, rule_name, solid_rule, True, None, hole_threshold, region_threshold, thickness, name, timings, say)
            if _fidelity_key(other) < _fidelity_key(built):
                built = other
                built[3]["sealed_after_carving"] = True
    mask, mesh, index, stats, warnings = built
    stats = {**extra, **stats}
    if "fidelity" in stats and (stats.get("sealed_by_cut") or stats.get("sealed_after_carving")):
        stats["one_view"] = stats["fidelity"]["unscanned_share"] > ONE_VIEW_SHARE
    if solid_rule and an.tri.dim == 3:
        explain_open_scan(stats, warnings, extra, len(an.points))
    return MCAResult(
        mesh=mesh, point_index=index, rule=rule_name, alpha=value, solid_rule=solid_rule, planar=an.planar,
        spectrum={"min": an.spec.min, "median": an.spec.median, "max": an.spec.max}, n_points=len(an.points),
        n_simplices=an.tri.n_simplices, n_flat=int(an.tri.flat.sum()), spacing=an.spacing, delaunay=an.tri.engine,
        timings=timings, stats=stats, warnings=warnings,
    )


# -- the steps ---------------------------------------------------------------------------------------
def _build(
    an: Analysis, value: float, rule_name: str, solid_rule: bool, sealing: bool, proposed: Any, hole_threshold: float,
    region_threshold: float | None, thickness: float | None, name: str, timings: dict[str, float], say: Progress, leaks: bool = False,
) -> tuple[np.ndarray, Mesh, np.ndarray, dict[str, Any], list[str]]:
    """Steps 4 and 5 for one alpha: (mask, mesh, the mesh's vertices' input indices, stats, warnings). Any rule's
    solid on a cloud auto sealed as dense, at an alpha where the carving does not leak, gets auto's pockets and creases
    (a 50k-point torus at 13 spacings: carved plainly, make_manifold dug for its 1,000 rounds and left 3 singular
    edges, 8 s; with the pockets, 1,943 flips, 2.9 s)."""
    with _timed(timings, "manifold"):  # step 4: the kept simplices
        if solid_rule:
            if rule_name == "auto":
                dense = an.tri.dim == 3 and _dense(an, value)
            else:  # a cloud auto's carving sealed within DENSE_MULTIPLE spacings is dense at any alpha that does not leak
                dense = an.tri.dim == 3 and not leaks and an.sealing_alpha is not None and _dense(an, an.sealing_alpha)
            say("sealing the unscanned openings (minimum cut)" if sealing else "carving the solid and resolving singular edges and vertices")
            mask, facets, stats = _solid(an, value, dense and not sealing, proposed, region_threshold, sealing)
        else:
            mask, facets, stats = _paper_shape(an, value, hole_threshold, region_threshold)
    with _timed(timings, "boundary"):  # step 5: the faces no two kept simplices share
        facets = boundary_facets(an.tri, mask) if facets is None else facets
        mesh, index, warnings = _surface(an, mask, facets, thickness, name)
    if len(mesh.faces) == 0:
        raise InputError(
            f"alpha {value:g} keeps no {'tetrahedra' if an.tri.dim == 3 else 'triangles'}; choose a larger alpha in {an.spec.describe()}"
        )
    stats.update(_coverage(an, mask, facets))
    if solid_rule and an.tri.dim == 3:
        with _timed(timings, "fidelity"):
            stats["fidelity"] = fidelity(an.points, an.spacing, mesh, index)
    return mask, mesh, index, stats, warnings


def _fidelity_key(built: tuple[Any, ...]) -> tuple[int, float]:
    """(scanned points off the surface, share of the surface spanning what was not scanned) of a ``_build``."""
    fid = built[3]["fidelity"]
    return int(fid["points_off"]), round(float(fid["unscanned_share"]), 3)


def _planes_hold(tri: Triangulation) -> bool:
    """Whether the cloud's neighbourhoods are mostly flat enough for its normals to be oriented and voted with
    (SEAL_ROUGHNESS: looser than the creases' planes, which locate a surface rather than a side)."""
    if tri.dim != 3:
        return False
    ensure_normals(tri)
    return tri.roughness is not None and bool(np.median(tri.roughness) < SEAL_ROUGHNESS)


def _choose_alpha(an: Analysis, rule: str | float, solid_rule: bool) -> tuple[float, str, dict[str, Any], Any]:
    """(alpha, rule name, the rule's figures, (alpha, pockets and normals) proposed early by auto, or None)."""
    if solid_rule and an.tri.dim == 3 and an.gap is None:  # analysed without carving in mind
        an.gap, an.sides = _ahead(an.tri)
    # the pockets of the alpha auto's plateau proposes are carved while its regions are counted
    early = functools.partial(_dense_pockets, an) if solid_rule and rule == "auto" and an.tri.dim == 3 else None
    value, rule_name, extra = resolve_alpha(rule, an.tri, an.dual, an.spec, an.spacing, early)
    proposed = extra.pop("early", None)
    return value, rule_name, extra, proposed


def _seals(an: Analysis, alpha: float, rule_name: str) -> bool:
    """Whether the auto rule seals by a minimum cut: a 3D cloud that carving sealed only above DENSE_MULTIPLE
    spacings (unscanned openings) and whose neighbourhoods are mostly flat (its tangent planes hold)."""
    return rule_name == "auto" and an.tri.dim == 3 and not _dense(an, alpha) and _planes_hold(an.tri)


def _leaks(an: Analysis, alpha: float) -> bool:
    """Whether carving at ``alpha`` leaks into the part: its volume short of the one auto's carving sealed
    (``auto_alpha``, found once per cloud) by more than the plateau's tolerance. The solid there is the minimum
    cut's, not a crust (a 50k-point torus at 2-5 spacings: a crust of 8-190 mm^3 against the solid's 154,690,
    which make_manifold took 18-48 s over before the cut replaced it)."""
    if an.tri.dim != 3:
        return False
    if an.sealing_alpha is None:
        choice = auto_alpha(an.tri, an.dual, an.spacing, an.spec)
        if not choice.plateau:
            return False
        an.sealing_alpha = choice.alpha
    size = an.tri.size
    return bool(size[carve(an.dual, alpha)].sum() < (1 - PLATEAU_TOLERANCE) * size[carve(an.dual, an.sealing_alpha)].sum())


def find_cut(tri: Triangulation, dual: Dual) -> tuple[np.ndarray, np.ndarray] | None:
    """The minimum cut's solid and its oriented normals (``Analysis.cut``) of a cloud whose tangent planes hold, or
    None: ``printprep view`` finds it in a helper process from the moment the cloud is triangulated, ahead of an
    alpha where the carving leaks (its solid is the cut's)."""
    return _minimum_cut(tri, dual, VertexStar(tri)) if _planes_hold(tri) else None


def _cut(an: Analysis) -> tuple[np.ndarray, np.ndarray]:
    """(the minimum cut's solid with its points joined, the oriented normals it was cut by): the same at every
    alpha, found once per cloud."""
    if an.cut is None and an.cut_ahead is not None:  # found ahead (printprep view's helper): wait for it
        ahead, an.cut_ahead = an.cut_ahead, None
        an.cut = ahead()
    if an.cut is None:
        an.star = VertexStar(an.tri) if an.star is None else an.star
        an.cut = _minimum_cut(an.tri, an.dual, an.star)
    return an.cut


def _minimum_cut(tri: Triangulation, dual: Dual, star: VertexStar) -> tuple[np.ndarray, np.ndarray]:
    # the graph's terms beside the normals' orienting: the two are bound by memory, not by the interpreter, and
    # together took as long as one after the other (a 50k-point torus: 1.1-1.3 s against 0.6-0.8 s each alone;
    # in two processes, the same)
    terms, oriented = beside(functools.partial(cut_terms, tri, dual, star), functools.partial(oriented_normals, tri))
    return join_points(tri, cut_solid(tri, terms, oriented), star), oriented


def _solid(
    an: Analysis, alpha: float, dense: bool, proposed: Any, region_threshold: float | None, sealing: bool = False
) -> tuple[np.ndarray, np.ndarray | None, dict[str, Any]]:
    """The solid rules: carve from outside (or, ``sealing``, label by a minimum cut); for a dense cloud,
    pockets and creases; the 2-manifold repair; uncover; small regions dropped. (mask, its boundary facets
    if no region was dropped, stats)."""
    tri, dual = an.tri, an.dual
    stats: dict[str, Any] = {}
    normals = None
    if sealing:
        mask, oriented = _cut(an)
        normals = (oriented, np.ones(len(oriented), bool))  # for uncover's normal test, at the dense depth
        stats["sealed_by_cut"] = True
    else:
        mask = carve(dual, alpha)
    if dense:
        step = proposed[1] if proposed is not None and proposed[0] == alpha else None
        pocket, sums = _pockets_and_normals(an, alpha) if step is None else step
        carved, mask = mask, mask & ~pocket
        # the normals are turned out of the pocketed solid (out of the carved one: cube 20k, 17 -> 37 points over)
        sums = boundary_normals_after(tri, sums, carved, mask)
        normals = outward_normals(tri, sums)
        # the clearance clears the scan's noise too: at 0.1 spacings, noise of 0.15 spacings (a torus, 270k points,
        # 0.02% of the diagonal) had creases peel 272k tetrahedra off and make_manifold flip 52k back
        an.noise = noise_level(tri) if an.noise is None else an.noise
        clearance = max(CREASE_CLEARANCE * an.spacing, CREASE_NOISE * an.noise)
        pocketed = mask
        mask, creased = creases(tri, mask, normals, clearance=clearance, reach=CREASE_REACH * an.spacing,
                                max_roughness=CREASE_ROUGHNESS, gap=an.gap, sides=an.sides)
        mask, filled = _fill_behind(an, mask, normals, sums, pocketed, clearance, alpha)
        stats.update(simplices_in_pockets=int(pocket.sum()), simplices_in_creases=creased, simplices_filled_behind=filled)
    mask, flipped = make_manifold(tri, dual, mask, alpha=alpha, carved=not sealing, star=an.star)
    depth = (UNCOVER_DEPTH if dense or sealing else UNCOVER_DEPTH_SPARSE) * an.spacing
    uncovered = functools.partial(_uncovered, an, alpha=alpha, depth=depth, normals=normals)
    regions, covered = beside(functools.partial(solid_components, dual, mask), functools.partial(uncovered, mask))
    mask, count, surface, tunnelled = covered
    if tunnelled:  # (the tunnels' repair may have parted or joined regions)
        regions = solid_components(dual, mask)
    min_region = float(tri.size[mask].sum()) * REGION_SHARE if region_threshold is None else region_threshold
    if sealing and (rejoined := _rejoin(an, mask, regions, min_region, alpha, uncovered)) is not None:
        mask, regions, more_flips, count, surface, stats["regions_rejoined"] = rejoined
        flipped += more_flips
    mask, dropped = drop_small_regions(dual, mask, tri.size, min_region, components=regions)
    stats.update(simplices_flipped=flipped, simplices_uncovered=count, regions_dropped=dropped)
    if tunnelled:
        stats["simplices_tunnelled"] = tunnelled
    return mask, None if dropped else surface, stats


def _fill_behind(
    an: Analysis, mask: np.ndarray, normals: tuple[np.ndarray, np.ndarray], sums: np.ndarray, before: np.ndarray, clearance: float,
    alpha: float,
) -> tuple[np.ndarray, int]:
    """``fill_behind`` pass by pass, up to FILL_PASSES: the first with ``normals`` (the creases'), each next with
    the normals turned out of the solid filled so far (``sums``: ``boundary_normals`` of the solid ``before``).
    A tunnel through a thin wall turns the normals round it inward, and each pass leaves fewer of them to the
    next (the 0.8 mm plate, 100k points: 2,944, 306, 80, ... simplices; a part without thin walls: the second
    pass fills none). (mask, simplices filled)."""
    tri, total = an.tri, 0
    if an.gap is None or an.sides is None:  # (the solid rules find them when choosing alpha)
        an.gap, an.sides = _ahead(tri)
    reach = max(CREASE_REACH * an.spacing, FILL_REACH * alpha)
    for k in range(FILL_PASSES):
        if k:
            sums = boundary_normals_after(tri, sums, before, mask)
            before, normals = mask, outward_normals(tri, sums)
        mask, filled = fill_behind(tri, mask, normals, clearance=clearance, reach=reach, max_radius=FILL_REACH * alpha,
                                   max_roughness=CREASE_ROUGHNESS, gap=an.gap, sides=an.sides)
        total += filled
        if filled == 0:
            break
    return mask, total


def _uncovered(
    an: Analysis, mask: np.ndarray, *, alpha: float, depth: float, normals: tuple[np.ndarray, np.ndarray] | None
) -> tuple[np.ndarray, int, np.ndarray, int]:
    """(``mask`` uncovered, simplices removed, its boundary facets: the surface, for when no region is dropped,
    simplices changed by tunnels: if any, its regions may differ from ``mask``'s)."""
    out, count, surface = _exposed(an, mask, alpha=alpha, depth=depth, normals=normals)
    if an.tri.dim == 3 and normals is not None:
        dug = _tunnel(an, out, surface, normals, functools.partial(_exposed, an, alpha=alpha, depth=depth, normals=normals), alpha)
        if dug is not None:
            return dug[0], count, dug[2], dug[1]
    return out, count, surface, 0


def _exposed(
    an: Analysis, mask: np.ndarray, *, alpha: float, depth: float, normals: tuple[np.ndarray, np.ndarray] | None
) -> tuple[np.ndarray, int, np.ndarray]:
    """``uncover`` and ``_dig_out``: (``mask`` uncovered, simplices removed, its boundary facets)."""
    tri, out, count = an.tri, mask, 0
    if tri.dim == 3:  # a planar cloud samples an area: its inner points are meant to be inside
        out, count = uncover(tri, mask, depth=depth, min_radius=UNCOVER_RADIUS * an.spacing, max_height=UNCOVER_HEIGHT * alpha,
                             normals=normals, max_roughness=CREASE_ROUGHNESS)
        surface = boundary_facets(tri, out)
        out, more = _dig_out(an, out, surface, normals, alpha)
        if more:
            count += more
            surface = boundary_facets(tri, out)
        return out, count, surface
    return out, count, boundary_facets(tri, out)


def _tunnel(
    an: Analysis, mask: np.ndarray, faces: np.ndarray, normals: tuple[np.ndarray, np.ndarray],
    exposed: Callable[[np.ndarray], tuple[np.ndarray, int, np.ndarray]], alpha: float,
) -> tuple[np.ndarray, int, np.ndarray] | None:
    """``mask`` (whose boundary facets are ``faces``) with a tunnel dug from each sample still buried deeper than
    ``_dig_out``'s reach to the outside (``uncover.tunnels``), then repaired and uncovered again: (solid, simplices
    changed, its boundary facets), or None if no sample is off the surface (farther than the fidelity tolerance:
    then the solid keeps to its scan, and closed clouds mesh as before) or the tunnels brought none closer.

    In an acute notch ``uncover``'s tents stop where every vertex of the simplices over a buried sample lies on the
    surface; there the solid is opened round the sample and the 2-manifold repair closes it again. A round is kept
    if it leaves fewer samples that deep or the deepest less deep, and neither more nor deeper; up to TUNNEL_ROUNDS.
    A sample a round left as deep gets twice the ball in the next (up to TUNNEL_GROWTH times), and if it is off
    the surface (farther than the fidelity tolerance) every simplex round it no wider than alpha is removed too (the
    wider ones are the part's inside, 25 spacings deep in the dovetail block: the round was undone): the repair then joins
    it to the surface by a tent (with Gmsh's tetrahedra the dovetail block at 46k points kept one sample 0.52% of
    the diagonal under its surface, the repair filling its path back; 0.45% so. Removing the stars of all the
    samples left as deep, 0.25%, but the repair carved 80 mm^3 round two of them: surface p90 0.046 -> 0.14%). Not when more than the fidelity's share of the samples are off the surface (a blob). Measured by ``benchmarks/partial.py``: bases
    unscanned, noise of 0.02% of the diagonal, farthest point (% of the diagonal) the 20 mm cube at 92k points
    0.61 -> 0.23, at 18k 0.47 -> 0.22; the dovetail block at 92k 0.88 -> 0.47, at 46k 1.23 -> 0.40 (surface p90
    to the truth 0.034 -> 0.045); of 36 rows (six shapes, 18k-92k points, with and without noise) the others
    did not change."""
    from scipy.spatial import cKDTree

    tri, n = an.tri, len(an.tri.coords)
    reach = UNCOVER_FAR * FIDELITY_TOLERANCE * _diagonal(tri)  # (normalised units)
    deep = functools.partial(_beyond, tri, reach=reach)

    targets, depth = deep(faces)
    off = int((depth > reach / UNCOVER_FAR).sum())  # off the surface: farther than the fidelity tolerance
    if off == 0 or off > FIDELITY_MAX_SHARE * n:  # (none: the solid keeps to its scan; too many: a blob)
        return None
    an.star = VertexStar(tri) if an.star is None else an.star
    start, dug, now = mask, None, faces
    ball = np.full(n, TUNNEL_BALL)
    given_up = np.zeros(n, bool)
    samples = cKDTree(tri.coords)
    for _ in range(TUNNEL_ROUNDS):
        if not (live := ~given_up[targets]).any():
            break
        remove = tunnels(tri, mask, targets[live], depth[live], normals, ball=ball[targets[live]],
                         margin=TUNNEL_MARGIN * an.spacing / tri.scale, detour=TUNNEL_DETOUR, star=an.star)
        if len(grown := targets[live & (ball[targets] > TUNNEL_BALL) & (depth > reach / UNCOVER_FAR)]):  # left as deep, and off
            star = an.star.tets(grown)
            remove[star[tri.radius[star] <= alpha]] = True  # (not the part's wide inner tetrahedra round it)
        trial, _ = make_manifold(tri, an.dual, mask & ~remove, alpha=alpha, carved=False, star=an.star)
        out, _, surface = exposed(trial)
        # a new face far from every sample spans the part's inside: the targets nearest such faces are given up
        fresh = surface[_not_in(surface, now)]
        gap, _ = samples.query(tri.coords[fresh].mean(axis=1))
        if (hollow := gap > TUNNEL_GAP * an.spacing / tri.scale).any():
            _, nearest = cKDTree(tri.coords[targets[live]]).query(tri.coords[fresh[hollow]].mean(axis=1))
            given_up[targets[live][np.unique(nearest)]] = True
            continue
        left, left_depth = deep(surface)
        before = np.zeros(n)
        before[targets] = depth
        stuck = left[left_depth >= before[left]]  # (a sample that was not a target is not stuck: it went deeper)
        deepest = left_depth.max() if len(left) else 0.0
        if (len(left) < len(targets) or deepest < depth.max()) and len(left) <= len(targets) and deepest <= depth.max():
            mask, dug, now, targets, depth = out, (out, surface), surface, left, left_depth
            if len(left) == 0:
                break
        elif len(stuck) == 0 or ball[stuck].max() >= TUNNEL_BALL * TUNNEL_GROWTH:
            break
        ball[stuck] = np.minimum(2 * ball[stuck], TUNNEL_BALL * TUNNEL_GROWTH)
    return None if dug is None else (dug[0], int((dug[0] != start).sum()), dug[1])


def _diagonal(tri: Triangulation) -> float:
    """The bounding-box diagonal of the samples, normalised units (the fidelity tolerance is a share of it)."""
    return float(np.linalg.norm(np.ptp(tri.coords, axis=0)))


def _beyond(tri: Triangulation, faces: np.ndarray, *, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """(the samples farther than ``reach`` from the surface ``faces``, their distances), normalised units."""
    from scipy.spatial import cKDTree

    from printprep.analysis.deviation import exact_distance

    on = np.zeros(len(tri.coords), bool)
    on[faces.ravel()] = True
    points = np.flatnonzero(~on)
    if len(points):  # (only those farther than reach from every surface vertex can be)
        gap, _ = cKDTree(tri.coords[on]).query(tri.coords[points], distance_upper_bound=reach)
        points = points[~np.isfinite(gap)]
    depth = exact_distance(tri.coords[points], Mesh(tri.coords, faces))[0] if len(points) else np.zeros(0)
    return points[depth > reach], depth[depth > reach]


def _not_in(faces: np.ndarray, others: np.ndarray) -> np.ndarray:
    """(m,) bool: the ``faces`` that are none of ``others`` (whatever their vertices' order)."""
    both = np.sort(np.concatenate([faces, others]), axis=1)
    _, which = np.unique(both, axis=0, return_inverse=True)
    which = which.ravel()
    return ~np.isin(which[: len(faces)], which[len(faces):])


def _dig_out(
    an: Analysis, mask: np.ndarray, faces: np.ndarray, normals: tuple[np.ndarray, np.ndarray] | None, alpha: float
) -> tuple[np.ndarray, int]:
    """``mask`` (whose boundary facets are ``faces``) with the samples buried deep under its surface dug out, and how
    many simplices that removed.

    A global alpha fills an acute notch (two faces meeting at 45 degrees, as a dovetail slot's floor and its
    undercut) where it is narrower than a few spacings, and ``uncover``, bounded to keep a scan's noise at convex
    edges from being dug into, leaves the samples in its corner buried, farther from the surface than the
    scan-fidelity tolerance. Here the samples farther than UNCOVER_FAR x that tolerance from the surface are
    targets, and ``uncover`` runs again on the simplices of circumradius at most alpha whose apex is buried
    within twice that of a target, without the depth, size and height bounds: a simplex goes when it passes the
    normal tests, every apex taken as rough (its centroid outside a vertex's tangent plane), or when a target
    lies under its open facet by more than a spacing (so the notch's floor, level with its corner, is not dug
    into). Not when more than the fidelity's share of the samples are targets: a blob buries its scan, and no
    digging makes it the part. Measured by ``benchmarks/partial.py``, which gives the rest: a dovetail block
    whose lowest 8% was not scanned, noise of 0.02% of the diagonal, farthest point 1.17 -> 0.24% of the
    diagonal at 18k points, 1.04 -> 0.88% at 92k; the angle block, 92k, 0.34 -> 0.22%. A second round dug
    no more."""
    from scipy.spatial import cKDTree

    from printprep.analysis.deviation import point_mesh_distance

    tri, n = an.tri, len(an.tri.coords)
    reach = UNCOVER_FAR * FIDELITY_TOLERANCE * _diagonal(tri)  # (normalised units)
    surface = np.zeros(n, bool)
    surface[faces.ravel()] = True
    buried = np.flatnonzero(~surface)
    if len(buried) == 0:
        return mask, 0
    on = np.flatnonzero(surface)
    vertices = cKDTree(tri.coords[on])
    gap, _ = vertices.query(tri.coords[buried], distance_upper_bound=reach)
    far = buried[~np.isfinite(gap)]  # farther than reach from every surface vertex; then from its faces:

    def beyond(points: np.ndarray) -> np.ndarray:  # (against the faces round their nearest surface vertices only)
        near = np.zeros(n, bool)
        near[on[vertices.query(tri.coords[points], k=min(4, len(on)))[1].ravel()]] = True
        local = faces[near[faces].any(axis=1)]
        return np.asarray(point_mesh_distance(Mesh(tri.coords, local), tri.coords[points]) > reach)

    if len(far) > UNCOVER_FAR_SHARE * n:  # a blob, or a dense cloud: a sample's true distances tell which
        if np.mean(beyond(np.random.default_rng(0).choice(far, UNCOVER_FAR_SAMPLE))) * len(far) > FIDELITY_MAX_SHARE * n:
            return mask, 0
    far = far[beyond(far)] if len(far) else far
    if len(far) == 0 or len(far) > FIDELITY_MAX_SHARE * n:
        return mask, 0
    targets = cKDTree(tri.coords[far])
    gap, _ = targets.query(tri.coords[buried], distance_upper_bound=2 * reach)
    eligible = np.zeros(n, bool)
    eligible[buried[np.isfinite(gap)]] = True
    return uncover(tri, mask, depth=0.0, min_radius=0.0, max_radius=alpha, max_height=np.inf, normals=normals, max_roughness=0.0,
                   apexes=eligible, toward=(targets, 2 * reach, an.spacing / tri.scale))


def _rejoin(
    an: Analysis, mask: np.ndarray, regions: tuple[int, np.ndarray], min_region: float, alpha: float,
    uncovered: Callable[[np.ndarray], tuple[np.ndarray, int, np.ndarray, int]],
) -> tuple[np.ndarray, tuple[int, np.ndarray], int, int, np.ndarray, int] | None:
    """The small regions a tetrahedron away from the part joined back to it, or None if none could be.

    The cut trims the tip of a knife edge (two faces meeting at 45 degrees) and the 2-manifold repair then
    parts it from the solid by a layer of tetrahedra: a small region, dropped with the scanned points on it (a
    block with dovetail slots, 100k points: 18 points 1.04% of the diagonal off). Here every empty
    tetrahedron with a facet on the part, a vertex on a small region and a circumradius of at most a dense
    cloud's alpha (DENSE_MULTIPLE spacings) is filled and the solid repaired and uncovered again; kept if fewer
    small regions are left, no fewer points on the surface and no more off it (the block: one of the three
    joined, the two dropped hold no point off; farthest 0.49%). Unbounded, tetrahedra 100 spacings wide filled
    the angle block's notches (23 points off). The cut also parts flaps of a few tetrahedra from the rim of an
    opening, 3-5 spacings from the part, which no tetrahedron with a facet on it reaches (the angle block, base
    unscanned, noise 0.02% of the diagonal: at 18k and 46k points 6 points up to 1.36% and 1.15% of the diagonal
    off): if the first fill leaves a small region or a point off, the tetrahedra with a vertex on the part up to
    REJOIN_RADIUS spacings are tried too, and the fill leaving fewer points off is kept (the angle block 0.34%
    and 0.20%; that fill alone joined the dovetail block's three at 17k points clean, but left 5 points up to
    0.96% off, where the first leaves none).
    (mask, its regions, simplices flipped, uncovered, surface, regions joined)."""
    tri = an.tri
    count, labels = regions
    labels = np.where(mask, labels, -1)  # (uncover removed simplices without splitting a region)
    volume = np.bincount(labels[mask], weights=tri.size[mask], minlength=count)
    small = (volume < min_region) & (np.bincount(labels[mask], minlength=count) > 0)
    if count < 2 or not small.any():
        return None
    part = int(np.argmax(volume))
    on_small = np.zeros(len(tri.coords), bool)
    on_small[tri.simplices[mask & small[np.maximum(labels, 0)]].ravel()] = True
    on_part = np.zeros(len(tri.coords), bool)
    on_part[tri.simplices[mask & (labels == part)].ravel()] = True
    across = np.where(tri.neighbors >= 0, labels[np.maximum(tri.neighbors, 0)], -1)
    empty = ~mask & ~tri.flat & on_small[tri.simplices].any(axis=1)
    tolerance = FIDELITY_TOLERANCE * _diagonal(tri)

    def kept(solid: np.ndarray, components: tuple[int, np.ndarray]) -> tuple[int, int]:  # (points on the surface, off it)
        faces = boundary_facets(tri, drop_small_regions(an.dual, solid, tri.size, min_region, components=components)[0])
        return len(np.unique(faces)), len(_beyond(tri, faces, reach=tolerance)[0])

    before, best = kept(mask, regions), None
    # first the tetrahedra with a facet on the part, a sampling step wide; then (if those leave a small region or a
    # point off) those with a vertex on it, a few steps wide, not a span across a concavity
    for bridge in (empty & (across == part).any(axis=1) & (tri.radius <= DENSE_MULTIPLE * an.spacing),
                   empty & on_part[tri.simplices].any(axis=1) & (tri.radius <= REJOIN_RADIUS * an.spacing)):
        if not bridge.any():
            continue
        trial, flipped = make_manifold(tri, an.dual, mask | bridge, alpha=alpha, carved=False, star=an.star)
        out, n_uncovered, surface, _ = uncovered(trial)
        after = solid_components(an.dual, out)
        left = int((np.bincount(after[1][out], weights=tri.size[out], minlength=after[0]) < min_region).sum())
        if left >= int(small.sum()):
            continue
        on, off = kept(out, after)
        if on < before[0] or off > before[1] or (best is not None and off >= best[0]):
            continue
        best = off, (out, after, flipped, n_uncovered, surface, int(small.sum()) - left)
        if left == 0 and off == 0:
            break
    return None if best is None else best[1]


def _paper_shape(an: Analysis, alpha: float, hole_threshold: float, region_threshold: float | None) -> tuple[np.ndarray, None, dict[str, Any]]:
    """The paper's rule: the simplices with circumradius <= alpha, with MATLAB's hole and region thresholds."""
    mask = paper_solid(an.tri, alpha)
    stats: dict[str, Any] = {}
    if hole_threshold > 0:
        mask = fill_voids(an.dual, mask, max_size=hole_threshold, size=an.tri.size)
    if region_threshold:
        mask, stats["regions_dropped"] = drop_small_regions(an.dual, mask, an.tri.size, region_threshold)
    return mask, None, stats


def _surface(an: Analysis, mask: np.ndarray, facets: np.ndarray, thickness: float | None, name: str) -> tuple[Mesh, np.ndarray, list[str]]:
    """The mesh of the boundary facets (a planar cloud: its triangles, or a plate ``thickness`` thick)."""
    moved = written_points(an.tri, an.points, an.axes)
    vertices, faces, warnings = moved, facets, []
    if an.tri.dim == 2:
        faces = sheet_faces(an.tri.simplices, an.tri.coords, mask)
        if thickness is not None:
            if thickness <= 0 or not np.isfinite(thickness):
                raise InputError(f"--thickness {thickness:g} must be a positive length")
            vertices, faces = extrude(moved, faces, facets, np.cross(an.axes[0], an.axes[1]), thickness)
        else:
            warnings.append(
                "the cloud is planar: the result is a flat sheet with no volume; give --thickness to extrude it into a printable plate"
            )
    mesh, index = compact(vertices, faces, name)
    return mesh, index, warnings


def _coverage(an: Analysis, mask: np.ndarray, facets: np.ndarray) -> dict[str, Any]:
    on_surface = np.zeros(len(an.points), bool)
    on_surface[facets.ravel()] = True
    touched = np.zeros(len(an.points), bool)
    touched[an.tri.simplices[mask].ravel()] = True
    return {"kept_simplices": int(mask.sum()), "solid_volume": float(an.tri.size[mask].sum()),
            "points_on_surface": float(on_surface.mean()), "points_missed": int((~touched).sum())}


def _dense(an: Analysis, alpha: float) -> bool:
    return alpha <= DENSE_MULTIPLE * an.spacing


def _dense_pockets(an: Analysis, alpha: float) -> tuple[np.ndarray, np.ndarray] | None:
    """``_pockets_and_normals`` at an alpha within DENSE_MULTIPLE spacings (a dense cloud's), else None."""
    return _pockets_and_normals(an, alpha) if _dense(an, alpha) else None


def _pockets_and_normals(an: Analysis, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """(pockets, the carved solid's boundary normals) at ``alpha``. The normals and the vertex star
    (``an.star``) are built on the other core while the pockets are carved."""
    tri = an.tri
    rungs = [m * an.spacing for m in POCKET_RUNGS if m * an.spacing < alpha]
    carved = carve(an.dual, alpha)

    def normals_and_star() -> np.ndarray:
        sums = boundary_normals(tri, carved)
        if an.star is None:
            an.star = VertexStar(tri)
        return sums

    ensure_normals(tri)
    assert tri.roughness is not None
    if not np.median(tri.roughness) < POCKET_ROUGHNESS:
        # Walls thinner than the 16 nearest points' reach, which then span both faces of a wall: each piece of a
        # wall is shallow and open on both of its faces, and was carved as a pocket (a cup with 1 mm walls at 20k
        # points: volume -22%, genus 231). No pockets there.
        return np.zeros(an.dual.n, bool), normals_and_star()
    sums, pocket = beside(normals_and_star, lambda: pockets(tri, an.dual, alpha, rungs, depth=POCKET_DEPTH, mouth=POCKET_MOUTH, gap=an.gap))
    return pocket, sums


def _measures(tri: Any, carving: bool) -> tuple[Spectrum, np.ndarray | None, tuple[np.ndarray, np.ndarray] | None]:
    """What ``analyse`` computes beside the spanning tree (on the other core, and on both where the
    tree waits for memory): the measures, the spectrum, and for carving in 3D ``_ahead``'s. At 270k
    points 0.84 s against the tree's 1.35 s; confined to one core, 1.41 s against 1.2 s."""
    if tri.measures is None:
        measure(tri)
    gap, sides = _ahead(tri) if carving and tri.dim == 3 else (None, None)
    return spectrum(tri), gap, sides


def _ahead(tri: Any) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """What the solid's steps need whatever alpha is: the sample gaps (pockets, creases) and the
    simplices' nearest tangent planes (creases); and the planes themselves, if the triangulation
    left them (TetGen)."""
    ensure_normals(tri)
    return gaps_and_sides(tri, CREASE_ROUGHNESS)
