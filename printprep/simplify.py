"""Fewer faces for the slicer, the surface moved by a stated, measured amount (``--tolerance``, ``--max-faces``).

manifold3d's ``simplify`` collapses edges only where the solid stays a closed 2-manifold, so the result
needs no repair. Its tolerance is not a bound (a noisy 270k Spot, 100 mm, simplified at 0.04 mm moved by
up to 0.086 mm), so the deviation is measured afterwards: the one-sided distance from the full-resolution
surface (every vertex, and twice as many points on its faces) to the simplified one, exact point-to-triangle
(libigl, ``analysis.deviation.one_sided_distance``). Where the full surface lies farther
than the tolerance it is put back (below), so manifold3d is asked for the tolerance itself (SAFETY 1). Asked
for half of it, with the wider crossing margins below, 1.5-2.5 times the faces were written for the same bound
(smoothed 270k samples of Spot, the cube, a torus and the Stanford bunny with 0.02% and 0.05% noise, 0.02 mm at
100 mm: 51k-225k faces written against 124k-347k, all within the tolerance, all printable;
``benchmarks/smoothing.py``).

manifold3d's collapses keep the mesh a closed 2-manifold but can fold a face through its neighbours: a noisy
torus (270k points, smoothed) came out with 89-184 self-intersecting faces at every tolerance tried (0.0025 to
0.02 mm), PyMeshLab's quadric edge collapse with topology and normals preserved with 4-73 (and 4.5 times
slower); fast-simplification (Fast Quadric Mesh Simplification) is four times faster than manifold3d but on the
noisy 1M Spot left non-manifold edges, duplicate faces and 1,400-3,700 crossing faces; removing the crossing
faces and filling the holes moved the surface by up to 0.2 mm and once left it open. So the simplified mesh is
checked for self-intersections (PyMeshLab, in a child), and where it crosses itself the full-resolution surface
is put back: boxes round the crossing faces (CROSSING_MARGINS x their median edge length wider, narrowest
first) are cut out of the simplified solid and filled with the full solid's part inside them, both by
manifold3d's booleans, so the seams are exact and the result a closed 2-manifold. The crossing lies inside the
crossing faces' bounding boxes, so a narrow margin suffices and costs the fewest full-resolution faces (the
noisy 1M torus: 308 crossing faces, 259,630 faces simplified, 274,512 with a quarter-edge margin against
361,772 with the 4-edge margin that was the narrowest to pass of 2, 4, 8). What the booleans leave at the
boxes' walls (inside-out specks, faces a thousandth of a millimetre wide) is tidied and the result validated
and checked again. When it still crosses itself at the widest margin, every face is kept and the report says
why: the files stay printable by construction. Then the deviation is measured; where sample points of the full
surface lie farther than the tolerance from the simplified one, the full surface is put back the same way round
them (FAR_MARGINS x the full surface's median edge: a far point marks where the surface is far, not its whole
extent, so these start wider), and measured again at the samples whose nearest point lay within NEAR x the
widest margin of them (elsewhere the surface is unchanged, so their distances stand: the figure stated is the
full measurement's, bounded from above). A part whose put-back seams would cost more faces than simplifying
saved keeps every face.

``run`` simplifies by default to ``printer_tolerance``: a tenth of the finest thing the printer draws
(the smaller of its layer height and its nozzle), 0.02 mm for 0.2 mm layers; a slicer's own G-code
resolution is of that order (PrusaSlicer: 0.0125 mm).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from printprep.analysis.deviation import one_sided_distance, points_distance
from printprep.backend import checks
from printprep.errors import InputError
from printprep.mesh import Mesh, drop_unreferenced, face_areas
from printprep.validate import DEGENERATE_AREA, shell_labels, shell_volumes, validate

__all__ = ["simplify", "printer_tolerance", "patch_note", "SAFETY", "DEFAULT_ABOVE"]

SAFETY = 1.0  # manifold3d is asked for this share of the tolerance (where it moves farther, the full surface is put back)
PRINTER_SHARE = 0.1  # the default tolerance: this share of the smaller of the layer height and the nozzle
DEFAULT_ABOVE = 50_000  # ``run``'s default leaves a part of no more faces than this as it is
GROW = 1.6  # --max-faces: the tolerance grows by this factor until the mesh has few enough faces
CROSSING_MARGINS = (0.25, 1.0, 4.0, 8.0)  # x the crossing faces' median edge: the full surface put back round them, narrowest first
FAR_MARGINS = (2.0, 4.0, 8.0)  # x the full surface's median edge: put back round its points farther than the tolerance
SPECK = 1e-6  # a shell the patch adds, holding less than this share of the part's volume, is dropped
SLIVER_ROUNDS = 4  # rounds of collapsing the patch's degenerate faces
NEAR = 4.0  # x the widest margin: a box round a far point lies within this of it (a cell and a margin each side: 2 sqrt 3 < 4)


def printer_tolerance(profile: Any) -> float:
    """The default ``run`` tolerance for a printer profile, mm."""
    return PRINTER_SHARE * min(profile.default_layer_height_mm, profile.nozzle_mm)


def simplify(
    mesh: Mesh, *, tolerance: float | None = None, max_faces: int | None = None, above: int = 0
) -> tuple[Mesh, dict[str, Any]]:
    """(the simplified mesh, what was done). ``tolerance`` in the mesh's units: how far the simplified surface may
    lie from every point of the full-resolution one; ``max_faces``: at most this many faces (this wins over the
    tolerance, and the deviation it costs is stated); ``above``: a mesh of no more faces than this is left as it is.
    A mesh manifold3d does not take as a solid is returned as it is."""
    if tolerance is not None and not (np.isfinite(tolerance) and tolerance > 0):
        raise InputError(f"--tolerance {tolerance:g} must be a positive length")
    if max_faces is not None and max_faces < 4:
        raise InputError(f"--max-faces {max_faces} is below the 4 faces of the simplest solid")
    info: dict[str, Any] = {"faces_before": len(mesh.faces), "tolerance": tolerance, "max_faces": max_faces}
    if tolerance is None and (max_faces is None or len(mesh.faces) <= max_faces):
        return mesh, {**info, "done": False, "why": "nothing asked"}
    if len(mesh.faces) <= above and (max_faces is None or len(mesh.faces) <= max_faces):
        return mesh, {**info, "done": False, "why": f"{len(mesh.faces)} faces: few enough for a slicer as they are"}
    solid, status = mesh.to_manifold()
    if solid is None:
        return mesh, {**info, "done": False, "why": f"not a closed solid for manifold3d ({status})"}
    step = SAFETY * tolerance if tolerance is not None else 1e-4 * mesh.diagonal
    current = solid.simplify(step)
    while max_faces is not None and current.num_tri() > max_faces and step < mesh.diagonal:
        step *= GROW
        current = solid.simplify(step)
    out = Mesh.from_manifold(current, mesh.name)
    simplified, shells = len(out.faces), shell_labels(mesh)[0]
    crossing = _crossing(out)
    patch: dict[str, Any] = {}
    if crossing.any():  # manifold3d's collapses can fold a face through its neighbours: put the full surface back there
        back, margin, failed = _uncrossed(solid, current, out, crossing, shells)
        if back is None:
            tried = (f"with the full surface put back round them it failed {', '.join(failed)}" if failed
                     else "and still did with the full surface put back round them")
            return mesh, {**info, "done": False, "faces_tried": simplified,
                          "why": f"the simplified surface crossed itself at {int(crossing.sum())} faces, {tried}; every face is kept"}
        out, patch = back, {"crossing_faces": int(crossing.sum()), "margin": margin}
    out, moved, far = _within(mesh, solid, out, shells, tolerance if max_faces is None else None)
    patch.update(far)
    if patch and len(out.faces) >= len(mesh.faces):  # the seams of what was put back cost more faces than simplifying saved
        return mesh, {**info, "done": False, "faces_tried": simplified,
                      "why": f"with the full surface put back where it was needed it had {len(out.faces)} faces, no fewer faces; every face is kept"}
    if "crossing_faces" in patch and max_faces is not None and len(out.faces) > max_faces:
        return mesh, {**info, "done": False, "faces_tried": simplified,
                      "why": (f"the simplified surface crossed itself at {patch['crossing_faces']} faces; with the full surface put "
                              f"back round them it had {len(out.faces)} faces, over --max-faces; every face is kept")}
    return Mesh(out.vertices, out.faces, mesh.name, list(mesh.warnings)), {
        **info,
        "done": True,
        "manifold_tolerance": step,
        "patched": {**patch, "faces_simplified": simplified} if patch else None,
        "faces_after": len(out.faces),
        "deviation_max": moved["max"],
        "within_tolerance": tolerance is None or moved["max"] <= tolerance,
        "deviation_mean": moved["mean"],
        "volume_change": out.volume / solid.volume() - 1.0 if solid.volume() else 0.0,  # (manifold3d's: 0.24 s less at 433k faces)
    }


def _uncrossed(full: Any, simplified: Any, out: Mesh, crossing: np.ndarray, shells: int) -> tuple[Mesh | None, float | None, list[str]]:
    """``out`` (``simplified`` as a mesh) with the full surface put back round its ``crossing`` faces until none crosses."""
    corners = out.vertices[out.faces[crossing]]
    unit = float(np.median(np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2)))
    return _put_back(full, simplified, out.name, shells, corners.min(axis=1), corners.max(axis=1), unit, CROSSING_MARGINS,
                     lambda m: not _crossing(m).any())


def _within(mesh: Mesh, full: Any, out: Mesh, shells: int, tolerance: float | None) -> tuple[Mesh, dict[str, Any], dict[str, Any]]:
    """(the mesh, how far the full-resolution ``mesh`` lies from it, what was put back): ``out`` measured and,
    where sample points of ``mesh`` lie farther than ``tolerance`` from it (manifold3d's tolerance is not a
    bound), with the full surface put back round them and measured again at the samples whose nearest point
    may have changed; ``out`` as it is when that does not bring it within."""
    unit = float(np.median(np.linalg.norm(mesh.vertices[mesh.faces[:, 0]] - mesh.vertices[mesh.faces[:, 1]], axis=1)))
    reach = NEAR * FAR_MARGINS[-1] * unit  # beyond this from every far point no box reaches: the surface there stays as it is
    moved = one_sided_distance(mesh, out, far=tolerance, near=reach)
    far = moved["far"]
    if tolerance is None or not len(far):
        return out, moved, {}
    measured: list[dict[str, Any]] = []

    def cleared(m: Mesh) -> bool:
        again = points_distance(moved["near"], m)
        measured.append({"max": max(moved["rest_max"], again["max"]),
                         "mean": (moved["rest_sum"] + again["mean"] * len(moved["near"])) / moved["n_samples"]})
        return bool(measured[-1]["max"] <= tolerance and not _crossing(m).any())

    back, margin, _ = _put_back(full, out.to_manifold()[0], out.name, shells, far, None, unit, FAR_MARGINS, cleared)
    return (back, measured[-1], {"far_points": len(far), "far_margin": margin}) if back is not None else (out, moved, {})


def _crossing(mesh: Mesh) -> np.ndarray:
    """(m,) bool: the faces PyMeshLab finds crossing another (its child process)."""
    return checks(mesh)[1]  # type: ignore[return-value]


def patch_note(info: dict[str, Any]) -> str:
    """What a done simplification put back, as a clause for the outputs ("" when it put back nothing)."""
    patch = info.get("patched") or {}
    where = ([f"round {patch['crossing_faces']} faces where the simplified one crossed itself"] if "crossing_faces" in patch else []) + (
        [f"where {patch['far_points']} point{'s' if patch['far_points'] != 1 else ''} of it lay farther than the tolerance"] if "far_points" in patch else [])
    return f"; the full-resolution surface put back {' and '.join(where)} ({patch['faces_simplified']} faces before)" if where else ""


def _put_back(full: Any, simplified: Any, name: str, shells: int, lows: np.ndarray, highs: np.ndarray | None, unit: float,
              margins: tuple[float, ...], cleared: Any) -> tuple[Mesh | None, float | None, list[str]]:
    """The ``simplified`` solid with the boxes ``lows``-``highs`` ((k, 3) each; ``highs`` None: ``lows`` are points,
    one box per cell of the margin's size they fall in), ``margins`` x ``unit`` wider on every side (narrowest
    first), cut out and filled with the full-resolution solid ``full`` inside them (manifold3d's booleans), the
    seams tidied, until the result validates, has the part's ``shells`` and ``cleared(result)``: (the mesh, the
    margin, []), or (None, None, the checks the last one failed)."""
    import manifold3d

    failed: list[str] = []
    for margin in margins:
        pad = margin * unit
        if highs is None:
            cells = np.unique(np.floor(lows / pad), axis=0)
            lo, hi = cells * pad, (cells + 1) * pad
        else:
            lo, hi = lows, highs
        boxes = [manifold3d.Manifold.cube(list(b - a + 2 * pad)).translate(list(a - pad)) for a, b in zip(lo, hi, strict=True)]
        region = manifold3d.Manifold.batch_boolean(boxes, manifold3d.OpType.Add)
        patched = _tidied(Mesh.from_manifold(manifold3d.Manifold.batch_boolean([simplified - region, full ^ region],
                                                                               manifold3d.OpType.Add), name), shells)
        val = validate(patched, self_intersections=False)  # the seams: closed, no specks or slivers
        failed = [c.name for c in val.failed] + (["shells"] if val.metrics["shells"] != shells else [])
        if not failed and cleared(patched):
            return patched, margin, []
    return None, None, failed


def _tidied(mesh: Mesh, shells: int) -> Mesh:
    """A patched mesh with the boolean's leftovers at the boxes' walls removed: specks (closed shells beyond the
    part's own ``shells``, each under SPECK x the part's volume; the noisy torus: five inside out, 1e-9-1e-4 mm3;
    the noisy 1M Spot: one crumb outside) dropped, and
    degenerate faces (cut a thousandth of a millimetre wide where a wall meets the two surfaces close
    together) removed by collapsing their shortest edge to its midpoint (the shortest that keeps the mesh a
    2-manifold, by the link condition), SLIVER_ROUNDS rounds at most. The caller validates the result."""
    n, labels = shell_labels(mesh)
    if n > shells:
        volumes = np.abs(shell_volumes(mesh, labels, n))
        speck = np.zeros(n, bool)
        speck[np.argsort(-volumes)[shells:]] = True  # beyond the part's own shells, the smallest ...
        speck &= volumes < SPECK * volumes.max()  # ... that are specks
        mesh = drop_unreferenced(Mesh(mesh.vertices, mesh.faces[~speck[labels]], mesh.name))
    v, f = mesh.vertices.copy(), mesh.faces
    tiny = DEGENERATE_AREA * mesh.diagonal**2
    for _ in range(SLIVER_ROUNDS):
        sliver = np.flatnonzero(~(face_areas(v, f) > tiny))
        if not len(sliver):
            break
        into = np.arange(len(v))
        touched = np.zeros(len(v), bool)
        order = np.argsort(f.ravel(), kind="stable")  # vertex -> its faces
        starts = np.searchsorted(f.ravel()[order], np.arange(len(v) + 1))
        for i in sliver:  # a collapse per sliver, none in another's ring this round: the next round sees the new mesh
            corners = f[i]
            lengths = np.linalg.norm(v[corners] - v[np.roll(corners, -1)], axis=1)
            for k in np.argsort(lengths):  # its shortest edge whose collapse keeps the 2-manifold (the link condition)
                a, b = corners[k], corners[(k + 1) % 3]
                fa, fb = order[starts[a]:starts[a + 1]] // 3, order[starts[b]:starts[b + 1]] // 3
                ring = np.unique(np.concatenate([fa, fb]))
                if touched[f[ring]].any():
                    break
                shared = np.intersect1d(fa, fb)
                opposite = {int(x) for x in f[shared].ravel()} - {int(a), int(b)}
                if set(np.intersect1d(f[fa].ravel(), f[fb].ravel()).tolist()) - {int(a), int(b)} == opposite and len(shared) == 2:
                    v[a] = (v[a] + v[b]) / 2
                    into[b] = a
                    touched[f[ring]] = True
                    break
        f = into[f]
        f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])]
    return drop_unreferenced(Mesh(v, f, mesh.name))
