"""Every tuned constant of the MCA, grouped by the step it tunes, each with what was measured.

Lengths are multiples of the cloud's median point spacing unless said otherwise. The sweeps that chose
them (every value tried, on which clouds, with which result) are in benchmarks/README.md, "How the
MCA's constants were chosen"; a change here is measured there again, on shapes it was not tuned on.
"""

from __future__ import annotations

__all__ = [
    "PLANAR_TOLERANCE", "BYTES_PER_POINT", "PERTURBATION", "NORMAL_NEIGHBOURS", "SMOOTH_NEIGHBOURS", "SMOOTH_ANGLE", "SMOOTH_MIN_POINTS", "SMOOTH_CLAMP", "SMOOTH_RESIDUAL", "SMOOTH_PLANE_F", "SMOOTH_PLANE_BLEND", "NOISY",
    "AUTO_LADDER", "PLATEAU_TOLERANCE", "SIGNIFICANT_REGION", "AUTO_ESCAPE", "DENSE_MULTIPLE", "BRIDGING_MULTIPLE", "REGION_SHARE",
    "POCKET_RUNGS", "POCKET_DEPTH", "POCKET_MOUTH", "POCKET_ROUGHNESS", "CREASE_CLEARANCE", "CREASE_NOISE", "CREASE_REACH", "CREASE_ROUGHNESS", "FILL_REACH", "FILL_PASSES",
    "SEAL_VOTE", "SEAL_AREA", "SEAL_ACROSS", "SEAL_SEED_AGREEMENT", "SEAL_ROUGHNESS", "SEAL_SIDE", "SEAL_SEED_PULL",
    "SEAL_ORIENT_TOLERANCE", "SEAL_ORIENT_ROUNDS",
    "FIDELITY_TOLERANCE", "FIDELITY_MAX_SHARE", "UNSCANNED_RADIUS", "ONE_VIEW_SHARE", "OPENING_SHARE", "SHELL_CELL", "SHELL_MAX_CELLS", "SHELL_BACK",
    "RELIEF_OUTSIDE", "RELIEF_HOLE", "RELIEF_LEFT_OUT", "RELIEF_VIEW_SPREAD", "RELIEF_VIEW_CANDIDATES", "RELIEF_FACING", "RELIEF_THIN_SAMPLES", "RELIEF_BACK_MM", "RELIEF_JITTER",
    "LATE_ROUND", "SLIVER_SHARE", "LARGE_EDGE", "UNCOVER_DEPTH", "UNCOVER_DEPTH_SPARSE", "UNCOVER_HEIGHT", "UNCOVER_RADIUS", "UNCOVER_FAR", "UNCOVER_FAR_SHARE", "UNCOVER_FAR_SAMPLE",
    "TUNNEL_BALL", "TUNNEL_MARGIN", "TUNNEL_DETOUR", "TUNNEL_ROUNDS", "TUNNEL_GROWTH", "TUNNEL_GAP", "REJOIN_RADIUS",
]

# -- the cloud (points.py) and the Delaunay step (delaunay.py) ------------------------------------
PLANAR_TOLERANCE = 1e-4  # PCA thickness / bounding-box diagonal below which a cloud is planar (2D)
BYTES_PER_POINT = 4500  # peak memory of the MCA per input point (measured at 270k and 1M points)
PERTURBATION = 1e-6  # x the cloud's half-extent: at 1e-10 four samples of a flat face made flat tetrahedra (fins)
NORMAL_NEIGHBOURS = 16  # points in each tangent plane; cube 20k, 6 seeds, points over 0.5%: 8 -> 46, 12 and 16 -> 17, 24 -> 22

# -- smoothing a noisy cloud (smoothing.py, ``--smooth``) ------------------------------------------------
# 300k points, sigma 0.02% and 0.05% of the diagonal, Spot, the 20 mm cube, a torus: the points' mean distance
# to the truth, in sigma: k 32 0.28-0.31, k 48 0.22-0.28 (k 32 twice: the same at twice the time); 100k: k 16
# 0.41-0.45, 32 0.38-0.40, 48 0.39-0.45 (the truth's own facets: a clean 100k Spot smoothed reads 0.24 sigma)
SMOOTH_NEIGHBOURS = 48
SMOOTH_ANGLE = 20.0  # degrees: the cube 100k, 0.02%: 180 (no weights) 0.60 sigma, 30 0.47, 20 0.45; Spot and torus unchanged
SMOOTH_RESIDUAL = 6.0  # a neighbour counts by its residual from the nearest points' quadric, in this many times their spread (3: the cube and torus 0.02-0.05 sigma worse)
SMOOTH_PLANE_F = 1.2  # plane fit where the neighbours' median F of the curvature terms is below this (a flat face's: 0.8); 1.5: the torus at 0.05% +0.009 sigma, the cube -0.012
SMOOTH_PLANE_BLEND = 0.3  # the plane's share falls from 1 to 0 as that median goes from SMOOTH_PLANE_F - this to + this
SMOOTH_CLAMP = 3.0  # no point moves more than this many times the measured noise (b9's range-scan edges: 5.2 mm unclamped, noise 0.1 mm)
SMOOTH_MIN_POINTS = 20_000  # ``run`` smooths only clouds this dense: 16 points of the 397-point PCL bunny and the 1,435-point oni read
# 0.18-0.20 spacings of "noise" (their curvature), clean Spot 100k 0.022
NOISY = 0.05  # ``run`` smooths a cloud whose noise (smoothing.measured_noise) is above this many spacings: clean clouds read 0.02-0.04

# -- choosing alpha (alpha.py) ----------------------------------------------------------------------
# The auto rule's ladder, smallest first: the first rung whose solid stops growing is taken.
AUTO_LADDER = (2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5, 6.0, 7.0, 8.0, 9.0, 10.0, 12.0, 14.0, 16.0, 20.0, 24.0, 32.0, 40.0, 48.0, 64.0, 96.0, 128.0)
PLATEAU_TOLERANCE = 0.02  # the volume may grow by at most this share to the next rung (a plateau)
SIGNIFICANT_REGION = 0.01  # regions holding less of the volume do not count as shells on the plateau
DENSE_MULTIPLE = 6.0  # sealed within this: dense all round, gets pockets, creases, the half-spacing uncover (more dug into b9, bunnies)
BRIDGING_MULTIPLE = 12.0  # sealed only above this: large holes were bridged, and the user is told
REGION_SHARE = 0.001  # the solid rules drop regions holding less than this share of the volume

# -- pockets (pockets.py), dense clouds ------------------------------------------------------------
# carved at each rung below alpha; a piece within POCKET_DEPTH x the rung of the samples, holding at most
# POCKET_MOUTH x the rung x its opening's area. Spot 20k (14 seeds) + cube 20k: the half spacings with 2.25
# and 2.75: 14 points over 0.5% of the diagonal; every other rung: 164; every quarter: 14 at 4x the time
POCKET_RUNGS = (2.0, 2.25, 2.5, 2.75, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5)
POCKET_DEPTH, POCKET_MOUTH = 1.5, 1.0  # depth 1 or mouth 0.5: worse; 2 or 2: the same
# no pockets in a cloud whose median roughness (delaunay.ensure_normals) is above this: its 16 nearest points span
# both faces of its walls (a cup with 1 mm walls at 20k points: 0.146). Noise reads far less: Spot, a torus and a
# plate at 270k-1M points with noise of 0.02-0.05% of the diagonal (0.36-0.46 spacings): 0.015-0.027
POCKET_ROUGHNESS = 0.1
# the alphas (spacings) auto compares on a dense cloud, for which the escape radii are found first
AUTO_ESCAPE = (min(AUTO_LADDER[0], POCKET_RUNGS[0]), 8.0)

# -- creases (creases.py), dense clouds -------------------------------------------------------------
# carved: a simplex within CREASE_REACH of a sample whose centroid lies over CREASE_CLEARANCE outside the
# tangent plane of its nearest vertex (a flat one, roughness under CREASE_ROUGHNESS, preferred)
CREASE_CLEARANCE = 0.1  # cube 20k, 6 seeds: surface p99 0.53-0.56% without creases -> 0.31-0.36%; 0.25: more points left over
CREASE_NOISE = 2.0  # ... or this many times the scan's noise (tangent_planes.noise_level), if larger: clean Spot reads 0.02-0.04 spacings
CREASE_REACH = 3.0  # without a reach, tunnels 12% of the diagonal deep into the cube; 2: p99 up to 0.38%
CREASE_ROUGHNESS = 0.01  # a cloud whose median roughness is above it gets no creases (a few dozen points)
# filled back: a carved simplex of circumradius at most FILL_REACH x alpha, as near its nearest vertex, whose
# centroid lies over the creases' clearance inside that vertex's tangent plane (a thin wall's inside), in up to
# FILL_PASSES passes. A 1 mm-walled cup, 50k points: surface p99 0.64 -> 0.14%, 39 -> 0 points over 0.5%; a pipe
# with a 1.2 mm wall, 20k points: p99 1.06 -> 0.14%, genus 44 -> 3 (truth 1); Spot, the cube, a torus: within noise
FILL_REACH = 1.5  # 1.0: the 0.8 mm plate's core 0.17% gone against 0.02%; unbounded radius: handles in flat faces
FILL_PASSES = 5

# -- sealing partial scans (seal.py) ------------------------------------------------------------------
SEAL_VOTE = 16.0  # each sample's vote for its tetrahedron in front (outside) and behind (inside); under 8, Spot came out hollow
SEAL_AREA = 1.0  # the cost of cutting a facet, per spacing squared of its area
SEAL_ACROSS = 1.0  # how much a step along the normals (across a thin wall) weakens two neighbours' agreement
SEAL_SEED_AGREEMENT = 0.7  # |cos| between a normal and the convex hull's faces round it, to be a seed
SEAL_ROUGHNESS = 0.02  # a cloud whose median roughness is under this is sealed by the cut (a stereo scan of a mug: 0.012)
# orienting (seal.oriented_normals): a tetrahedron counts as in front of or behind a vertex when its circumcentre's
# direction is over SEAL_SIDE off the vertex's tangent plane (0.1, 0.3, 0.5: 98.8, 99.0, 99.2% of the relations
# right on the angle block, 20k points; with centroids, 0.3 had covered more points); a seed's pull on its hull side, relative to
# its relations; the solver's relative residual and round limit (1e-4: the signs of 1e-8 at 90 rounds, 92k points)
SEAL_SIDE = 0.3
SEAL_SEED_PULL = 1.0
SEAL_ORIENT_TOLERANCE = 1e-4
SEAL_ORIENT_ROUNDS = 3000

# -- fidelity to the scan (fidelity.py; the verdict's scan_fidelity check) -------------------------------
FIDELITY_TOLERANCE = 0.005  # x the bounding-box diagonal: a scanned point farther than this from the surface is off it
FIDELITY_MAX_SHARE = 0.01  # more of the points off the surface than this: not the scanned part (a blob), not printable
# a sealed cloud whose closure is more than this share of the surface was scanned from one side: base
# unscanned, 4.6-16% (Spot, the 20 mm cube, the Open3D bunny); one view, 47-56% (Stanford range scans, b9)
ONE_VIEW_SHARE = 0.35
UNSCANNED_RADIUS = 5.0  # a face whose circumradius exceeds this (spacings) spans what was not scanned (closed Spot, cube, kitten 20k: 0.03-0.2% of the area; 3: 6-16%)

# -- clouds with an opening made a shell (one_view.py) ---------------------------------------------------
# a solid with less of its surface spanning what was not scanned has no opening to make a shell from: closed
# clouds read 0.03-0.4% (Spot, the cube, the kitten, a ball of 4,000 random samples), base unscanned 4.6-16%
OPENING_SHARE = 0.01
# the offset band's grid cell, x the shell's thickness, and the most cells the band may hold (about twice the
# thickness times the sheet's area; the cell grows past it). Spot from the side, 100 mm, T = 2 mm: cell T/2:
# thickness p5-p95 1.96-2.06, 0.5 s; T/4: 1.99-2.02, 4.8 s (PyMeshLab's resampling, 0.8.0)
SHELL_CELL = 1 / 3
SHELL_MAX_CELLS = 3e6
SHELL_BACK = 1.5  # x T: the back of the relief a one-view shell is cut from, behind its deepest point (beyond the band's reach)

# -- clouds scanned from one side made a relief with a flat back (one_view.py, --base) ------------------
# the footprint is carved from outside through triangles (in the view's plane) whose circumradius exceeds
# these multiples of the spacing, the first that leaves at most RELIEF_LEFT_OUT of the points out of its
# largest piece: 3 for Spot, the torus and the Stanford bunny seen from one side, b9, bun090 and the milk
# carton; 6 for bun000, whose ear the range scan saw apart from the head
RELIEF_OUTSIDE = (3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0, 32.0, 64.0)
RELIEF_LEFT_OUT = 0.005
# wide triangles inside the footprint holding more area than a disc of this radius (spacings) are a hole the
# view sees through (a torus from 45 degrees), carved; smaller ones (a scan's dropouts) are spanned
RELIEF_HOLE = 10.0
# the view is searched within this many degrees of the normal of the plane fitted to the opening, among this
# many directions, for the one the scanned faces turn least area away from (facing it by under RELIEF_FACING):
# the camera's direction, 6-12 degrees off the rim's normal for Spot from the side and from above and the
# Stanford bunny from the front; the relief's surface under 0.8 mm 0.9 -> 0.2%, 12.4 -> 0.6%, 6.2 -> 0.2%
RELIEF_VIEW_SPREAD = 35.0
RELIEF_VIEW_CANDIDATES = 600
RELIEF_FACING = 0.05
RELIEF_THIN_SAMPLES = 4000  # surface samples the two views' reliefs are compared by (the share thinner than the back)
RELIEF_BACK_MM = 1.0  # the flat back lies this far behind the deepest scanned point (mm; run: the profile's minimum wall if thicker)
# every vertex is moved along the view by a random amount up to the first of these multiples of the
# diagonal, then those of faces PyMeshLab's float test still flags by up to the next, and so on: its test
# misreads exactly coplanar facets (a faceted model's samples, a range scan's flat sides, the flat back),
# where CGAL's exact test finds no crossing. Spot from above: 1 round; the milk carton (coordinates of
# 800 mm): 2
RELIEF_JITTER = (1e-6, 1e-5, 1e-4)

# -- the 2-manifold repair (manifold_repair.py) --------------------------------------------------------
LATE_ROUND = 30  # rounds of cheapest-side fixes before carving only (an end for fixes that undo each other)
# a flip costs a simplex's volume, but at least SLIVER_SHARE of the regular simplex on its longest edge; the
# last resort spares simplices with an edge over LARGE_EDGE x alpha. Spot 20k, 14 seeds: surface p99 2.8% and
# 7.9% on two seeds by volume alone, 0.40% and 0.37% with both
SLIVER_SHARE = 1e-3
LARGE_EDGE = 4.0  # x alpha, not the spacing

# -- uncover (uncover.py) ---------------------------------------------------------------------------------
# an apex deeper than UNCOVER_DEPTH (UNCOVER_DEPTH_SPARSE: clouds not dense) and at most UNCOVER_HEIGHT x alpha
# under a boundary facet, of a simplex whose circumradius exceeds UNCOVER_RADIUS. Spot 20k (14 seeds) and the
# cube 20k: depth 0.5 instead of 1: points over 0.5% 36 -> 20 and 257 -> 93; a height of 1 x alpha: cube p99 0.59 -> 0.88%
UNCOVER_DEPTH, UNCOVER_DEPTH_SPARSE, UNCOVER_HEIGHT, UNCOVER_RADIUS = 0.5, 1.0, 0.5, 1.5
# dig out (algorithm._dig_out): samples farther than UNCOVER_FAR x the fidelity tolerance from the surface (the
# corners of acute notches), and the buried samples within twice that of them; not when more than the
# fidelity's share of the samples lie that far (a blob buries its scan: Spot, its
# base unscanned, carved at 128 spacings, 42k of 92k), which UNCOVER_FAR_SAMPLE of them tell when more than
# UNCOVER_FAR_SHARE lie that far from every surface vertex (the true distances of all took 5 s there)
UNCOVER_FAR, UNCOVER_FAR_SHARE, UNCOVER_FAR_SAMPLE = 0.5, 0.05, 2000
# tunnels (uncover.tunnels): the simplices outside the part within TUNNEL_BALL x a buried sample's depth of it,
# outside by more than TUNNEL_MARGIN spacings (the scan's noise tilts the tangent planes); a path through the
# others costs TUNNEL_DETOUR each. Tuned on the cube and the dovetail block (92k, noise 0.02%): a ball of 1.5 left
# 41 points off the dovetail, 3 left 33 (without paths, which most of all brought it to none), margin 0 41, 0.3 24
TUNNEL_BALL, TUNNEL_MARGIN, TUNNEL_DETOUR = 3.0, 0.3, 20.0
TUNNEL_ROUNDS = 6  # while each leaves fewer samples that deep, or the deepest less deep
TUNNEL_GROWTH = 4.0  # the ball of a sample a round left as deep doubles, up to this many times
# a round whose new faces include one whose centroid is farther than TUNNEL_GAP spacings from every sample spans
# the part's inside: it is undone and tried again without the targets nearest such faces (the dovetail block at
# 46k points with noise: new faces up to 38 spacings from a sample, surface p99 to the truth 0.43 -> 3.4%; the
# cube's letters at 92k, none over 2.5). At 3, the air in a slot's acute floor corner (the dovetail block, noisy,
# the lowest 5% unscanned, 19k points: faces 3.18 spacings from a sample) stopped the round that freed its buried
# sample, 0.715% of the diagonal off; the inside that wide rounds opened lay 25 spacings in
TUNNEL_GAP = 5.0
# a small region the sealed solid's repair parted from the part is joined back through empty tetrahedra of
# circumradius at most REJOIN_RADIUS spacings (algorithm._rejoin; was DENSE_MULTIPLE: the angle block's flaps)
REJOIN_RADIUS = 12.0
