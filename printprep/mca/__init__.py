"""The mesh construction algorithm (MCA): a point cloud in, a triangulated surface out.

One module a step, in the order a cloud goes through them (``algorithm.py`` calls them in this order,
and is the only place that says which runs beside which on the second core):

=====================  ==============================================================================
points.py              the cloud's checks and thinning (``--max-points``, ``--voxel``)
smoothing.py           before meshing, noisy clouds: each point onto a quadric fitted to its neighbours (``--smooth``)
delaunay.py            steps 1-2: planarity, the Delaunay triangulation (Qhull or TetGen), circumradii
alpha.py               step 3: the spectrum of radii and the rules that choose alpha from it
facet_graph.py         the facets as a graph, and each simplex's widest passage to the outside
regions.py             step 4: the kept simplices (the paper's rule, or carved from outside), voids, regions
tangent_planes.py      the samples' tangent planes, seen from the simplices (for the three below)
seal.py                clouds with unscanned openings: inside and outside by a minimum cut
cleaning.py            before meshing: stray points, the table, the clutter, a crop box
pockets.py             dense clouds: the grooves a smaller alpha opens
creases.py             dense clouds: what lies outside the samples' tangent planes
manifold_repair.py     the boundary made a closed 2-manifold, by flipping simplices
uncover.py             points buried under the surface exposed (the surface stays a closed 2-manifold)
boundary.py            step 5: the faces two kept simplices do not share, oriented outward; singular elements
fidelity.py            how well the solid keeps to the scan (the verdict's scan_fidelity and one_view)
one_view.py            a cloud scanned from one side made a relief with a flat back (``--base``) or a shell (``--shell T``)
planar.py              planar clouds: the sheet, or a plate ``--thickness`` thick
tuning.py              every tuned constant, with what was measured
algorithm.py           ``analyse`` (steps 1-3, once per cloud) and ``extract`` (steps 3-5, per alpha)
=====================  ==============================================================================

The paper's rules stop at step 5 (``regions.paper_solid`` and its boundary). The solid rules (``alpha
auto``) carve, refine, repair and uncover, so that the surface is a closed, outward-oriented 2-manifold
by construction.
"""

from printprep.mca.algorithm import Analysis, MCAResult, analyse, extract, find_cut, mesh_cloud, uses_solid
from printprep.mca.boundary import (
    boundary_facets,
    boundary_normals,
    compact,
    singular_edges,
    singular_vertices,
    written_points,
)
from printprep.mca.creases import creases
from printprep.mca.manifold_repair import VertexStar, make_manifold
from printprep.mca.pockets import pockets
from printprep.mca.points import check_memory, prepare_points
from printprep.mca.regions import carve, drop_small_regions, paper_solid, solid_components
from printprep.mca.tangent_planes import outward_normals
from printprep.mca.tuning import (
    AUTO_ESCAPE,
    CREASE_CLEARANCE,
    CREASE_REACH,
    CREASE_ROUGHNESS,
    DENSE_MULTIPLE,
    PLANAR_TOLERANCE,
    POCKET_DEPTH,
    POCKET_MOUTH,
    POCKET_RUNGS,
    REGION_SHARE,
    UNCOVER_DEPTH,
    UNCOVER_HEIGHT,
    UNCOVER_RADIUS,
)
from printprep.mca.uncover import uncover

__all__ = [
    "MCAResult", "Analysis", "analyse", "extract", "find_cut", "uses_solid", "mesh_cloud", "prepare_points", "check_memory",
    "carve", "paper_solid", "solid_components", "drop_small_regions", "pockets", "creases", "make_manifold", "VertexStar",
    "uncover", "boundary_facets", "boundary_normals", "outward_normals", "singular_edges", "singular_vertices",
    "written_points", "compact",
    "AUTO_ESCAPE", "CREASE_CLEARANCE", "CREASE_REACH", "CREASE_ROUGHNESS", "DENSE_MULTIPLE", "PLANAR_TOLERANCE",
    "POCKET_DEPTH", "POCKET_MOUTH", "POCKET_RUNGS", "REGION_SHARE", "UNCOVER_DEPTH", "UNCOVER_HEIGHT", "UNCOVER_RADIUS",
]
