"""Self-intersecting parts: `printprep repair` without and with `--wrap`, against MeshFix (pymeshfix, where
installed), on the defective meshes of ../shared/data that describe a part, and on a generated 51k-face part whose ends pass
through each other (``bent_part``: the time a print shop waits on a large part with a few hundred crossing faces).

For each file and method: printable (printprep's validation of the result: trimesh, manifold3d and
PyMeshLab's self-intersection test), faces the input has that the result does not (changed), the volume
against the winding-number solid of the input (libigl/CGAL: the region its faces wind around, its openings
capped as the repair capped them: on their rims, or by fans where the note says so) and against the volume
where the input's winding number is at least one half (sampled, no caps), the largest
distance of a result vertex from the input surface and how many lie farther than 0.05% of the diagonal
(hole fills and caps across openings lie off the input by nature), and the time.

    .venv/bin/python benchmarks/self_intersections.py
    /path/with/pymeshfix/bin/python benchmarks/self_intersections.py --meshfix-only   # MeshFix's rows in a venv that has it
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import trimesh

from printprep.errors import PrintprepError
from printprep.io import read_input
from printprep.mesh import Mesh
from printprep.repair import _shared_faces, repair
from printprep.validate import validate
from printprep.winding import winding_solid

SHARED = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "meshes"
FILES = ["manifold_self_intersectA.obj", "trimesh_bunny_zipper_res2.ply", "manifold_openscad-nonmanifold-crash.obj",
         "trimesh_wallhole.obj", "c3d_beetle.obj", "assimp_Wuson.stl"]


def _meshfix(mesh: Mesh) -> Mesh:
    import pymeshfix

    fix = pymeshfix.MeshFix(mesh.vertices, mesh.faces)
    fix.repair()
    return Mesh(np.asarray(fix.points, float), np.asarray(fix.faces, np.int64))


def bent_part(count: int = 113, overlap: float = 1.12) -> Mesh:
    """A closed part whose ends pass through each other: an ellipsoid 24 x 2 x 2 (a UV sphere of ``count`` x
    ``count``: 51,072 faces) bent round a circle ``overlap`` times too short for it. One shell, manifold3d NoError."""
    s = trimesh.creation.uv_sphere(radius=1.0, count=[count, count])
    v = s.vertices * [12.0, 1.0, 1.0]
    radius = 24.0 / (2 * np.pi * overlap)
    angle, r = v[:, 0] / radius, radius + v[:, 1]
    mesh = Mesh(np.stack([r * np.cos(angle), r * np.sin(angle), v[:, 2]], axis=1), s.faces, "bent")
    return mesh if mesh.volume > 0 else Mesh(mesh.vertices, mesh.faces[:, ::-1], "bent")


def _winding_reference(mesh: Mesh, fill: bool) -> float | None:
    """The volume of the winding-number solid of the input as it came, its openings capped as ``fill`` says; None
    when that solid is a few crumbs (duplicate and internal faces) or CGAL refuses the faces."""
    try:
        solid = winding_solid(mesh, fill=fill)[0]
    except PrintprepError:
        return None
    return float(solid.volume) if solid.area >= 0.25 * mesh.area else None


def _sampled_winding_volume(mesh: Mesh, points: int = 2**20) -> float:
    """The volume where |generalized winding number| >= 1/2 (Jacobson et al. 2013), from a Sobol sample of the
    box 2% beyond the part's: no caps, no arrangement (its standard error about 0.1% of the part's volume)."""
    import igl
    from scipy.stats import qmc

    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    lo, hi = lo - 0.02 * (hi - lo), hi + 0.02 * (hi - lo)
    q = lo + qmc.Sobol(3, seed=0).random_base2(int(np.log2(points))) * (hi - lo)
    w = igl.fast_winding_number(mesh.vertices.astype(np.float64), mesh.faces.astype(np.int64), q)
    return float((np.abs(w) >= 0.5).mean() * np.prod(hi - lo))


def _row(name: str, method: str, mesh: Mesh, out: Mesh | None, seconds: float, reference: float | None, note: str = "",
         sampled: float | None = None) -> str:
    if out is None or len(out.faces) == 0:
        return f"| {name} | {method} | no | | | | | | {seconds:.1f} | {note or 'nothing left'} |"
    val = validate(out)
    changed = len(mesh.faces) - _shared_faces(mesh, out)
    t = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    _, d, _ = trimesh.proximity.closest_point(t, out.vertices)
    diag = mesh.diagonal
    vol = f"{100 * (out.volume / reference - 1):+.2f}%" if reference else "n/a (no winding solid of the input)"
    vs_sampled = f"{100 * (out.volume / sampled - 1):+.2f}%" if sampled else ""
    return (f"| {name} | {method} | {'yes' if val.printable else 'no: ' + ', '.join(c.name for c in val.failed)} | {changed:,} of {len(mesh.faces):,} | "
            f"{len(out.faces):,} | {vol} | {vs_sampled} | {100 * d.max() / diag:.3f}% ({int((d > 0.0005 * diag).sum())} beyond 0.05%) | {seconds:.1f} | {note} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--meshfix-only", action="store_true")
    a = ap.parse_args()
    print("| file | method | printable | input faces changed | faces out | volume vs winding solid | volume vs sampled |w| >= 1/2 "
          "| farthest vertex from the input (share of diagonal) | s | note |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in [*FILES, "bent"]:
        mesh = bent_part() if name == "bent" else read_input(SHARED / name)[0]
        si = validate(mesh).count("self_intersections")
        references = {fill: _winding_reference(mesh, fill) for fill in (True, False)}
        sampled = _sampled_winding_volume(mesh)
        label = f"{'bent ellipsoid, generated, 51,072 faces' if name == 'bent' else name} ({si} crossing faces)"
        methods = ["meshfix"] if a.meshfix_only else ["printprep repair", "printprep repair --wrap"]
        for method in methods:
            t = time.perf_counter()
            fanned = False
            try:
                if method == "meshfix":
                    out, note = _meshfix(mesh), ""
                else:
                    out, rep = repair(mesh, wrap=method.endswith("--wrap"))
                    note = " ".join(s.name for s in rep.steps)
                    fanned = any(s.changes.get("caps_on_rims") is False for s in rep.steps)
                    note += " (fans)" if fanned else ""
            except PrintprepError as exc:
                out, note = None, f"refused: {str(exc)[:80]}"
            print(_row(label, method, mesh, out, time.perf_counter() - t, references[not fanned], note, sampled), flush=True)


if __name__ == "__main__":
    main()
