"""Partial scans: clouds sampled from closed meshes with the base unscanned, meshed by printprep and by
its peers side by side, scored against the true solid.

    .venv/bin/python benchmarks/partial.py                      # the default set (a few minutes)
    .venv/bin/python benchmarks/partial.py --sizes 20000 --shapes spot torus --peers

"Base unscanned": the samples below the ``--drop`` quantile (default 8%) along the up axis are removed,
as for a part on a turntable. Scores (% of the bounding-box diagonal): shells and manifold3d status;
volume against the true solid cut flat at the lowest scanned point (what an ideal flat seal holds) and
against the whole solid; the 90th and 99th percentiles of the distance from the output surface to the true one;
the scanned point farthest from the output surface. Peers (``--peers``): PyMeshLab's screened Poisson
(depth 9, normals from 10 neighbours) and CGAL's alpha wrap (alpha = diagonal / 100), through PyMeshLab.
Shapes: Spot and the 20 mm cube (tests/data), the angle block (tests/data), and shapes built in code
(a torus lying flat; a mug: a cylinder with a bore and a handle; a block with dovetail slots and a thin
fin, tests/shapes.py); on request (``--shapes pipe box``, thin walls: the rules were not tuned on them),
a pipe with a 1.2 mm wall standing on its end and an open box with 1 mm walls (tests/shapes.py).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from printprep.analysis.deviation import point_mesh_distance  # noqa: E402
from printprep.io import read_mesh  # noqa: E402
from printprep.mca import mesh_cloud  # noqa: E402
from printprep.mesh import Mesh  # noqa: E402

from shapes import cup, dovetail_block, pipe  # noqa: E402

MESHES = ROOT / "tests" / "data" / "meshes"


def _mug() -> trimesh.Trimesh:
    import manifold3d as m3

    body = m3.Manifold.cylinder(60.0, 30.0, 30.0, 96)
    bore = m3.Manifold.cylinder(60.0, 25.0, 25.0, 96).translate([0, 0, 6.0])
    handle = m3.Manifold.revolve(m3.CrossSection.circle(4.0, 32).translate([14.0, 0]), 64).rotate([90, 0, 0]).translate([32.0, 0, 30.0])
    solid = (body - bore) + handle
    out = solid.to_mesh()
    return trimesh.Trimesh(np.asarray(out.vert_properties)[:, :3], np.asarray(out.tri_verts), process=False)


SHAPES = {
    "spot": (lambda: read_mesh(MESHES / "c3d_spot.obj")[0].to_trimesh(), 1),
    "cube": (lambda: read_mesh(MESHES / "trimesh_20mm-xyz-cube.stl")[0].to_trimesh(), 2),
    "angle_block": (lambda: read_mesh(MESHES / "trimesh_angle_block.STL")[0].to_trimesh(), 2),
    "torus": (lambda: trimesh.creation.torus(40.0, 14.0, major_sections=128, minor_sections=64), 2),
    "mug": (_mug, 2),
    "dovetail": (dovetail_block, 2),
}
EXTRA = {"pipe": (pipe, 2), "box": (cup, 2)}


def base_unscanned(tm: trimesh.Trimesh, up: int, n: int, drop: float, noise: float, seed: int = 1) -> np.ndarray:
    pts, _ = trimesh.sample.sample_surface(tm, n, seed=seed)
    if noise:
        pts = pts + np.random.default_rng(seed + 1).normal(scale=noise * tm.scale, size=pts.shape)
    return pts[pts[:, up] > np.quantile(pts[:, up], drop)]


def score(mesh: Mesh, tm: trimesh.Trimesh, pts: np.ndarray, up: int) -> dict[str, object]:
    import manifold3d as m3

    diag = tm.scale
    man, status = mesh.to_manifold()
    shells = len(mesh.to_trimesh().split(only_watertight=False))
    truth = m3.Manifold(m3.Mesh(vert_properties=np.asarray(tm.vertices, np.float32), tri_verts=np.asarray(tm.faces, np.uint32)))
    normal = [0.0, 0.0, 0.0]
    normal[up] = 1.0
    flat = truth.trim_by_plane(normal, float(pts[:, up].min()))
    sample, _ = trimesh.sample.sample_surface(mesh.to_trimesh(), 20000, seed=3)
    _, to_truth, _ = trimesh.proximity.closest_point(tm, sample)
    farthest = point_mesh_distance(mesh, pts).max()
    return {"status": status, "shells": shells, "vol_cut": abs(mesh.volume) / flat.volume(), "vol_all": abs(mesh.volume) / truth.volume(),
            "p90": 100 * np.quantile(to_truth, 0.9) / diag, "p99": 100 * np.quantile(to_truth, 0.99) / diag, "farthest": 100 * farthest / diag}


def _pymeshlab(pts: np.ndarray, how: str, diag: float) -> Mesh:
    from printprep import backend

    v, f = backend.isolated(how, _peer, pts, how, diag)  # in a child: PyMeshLab's filters can crash the process
    return Mesh(v, f)


def _peer(pts: np.ndarray, how: str, diag: float) -> tuple[np.ndarray, np.ndarray]:
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=pts))
    if how == "poisson":
        ms.compute_normal_for_point_clouds(k=10)
        ms.generate_surface_reconstruction_screened_poisson(depth=9)
    else:
        ms.generate_alpha_wrap(alpha=pymeshlab.PureValue(diag / 100), offset=pymeshlab.PureValue(diag / 1000))
    m = ms.current_mesh()
    return m.vertex_matrix(), m.face_matrix()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shapes", nargs="*", default=list(SHAPES), choices=[*SHAPES, *EXTRA])
    ap.add_argument("--sizes", type=int, nargs="*", default=[20_000, 50_000])
    ap.add_argument("--noise", type=float, nargs="*", default=[0.0, 0.0002], help="Gaussian sigma, shares of the diagonal")
    ap.add_argument("--drop", type=float, default=0.08)
    ap.add_argument("--peers", action="store_true", help="also screened Poisson and the alpha wrap")
    args = ap.parse_args()
    os.environ.setdefault("PRINTPREP_DELAUNAY", "qhull")
    print("| shape | points | noise | method | s | status | shells | vol vs cut | vol vs whole | surface p90 % | surface p99 % | farthest point % |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name in args.shapes:
        make, up = {**SHAPES, **EXTRA}[name]
        tm = make()
        for n in args.sizes:
            for noise in args.noise:
                pts = base_unscanned(tm, up, n, args.drop, noise)
                methods = [("printprep carve", {"seal": False}), ("printprep (auto)", {})]
                for label, options in methods:
                    t = time.perf_counter()
                    mesh = mesh_cloud(pts, **options).mesh
                    _row(name, len(pts), noise, label, time.perf_counter() - t, score(mesh, tm, pts, up))
                for peer in ("poisson", "wrap") if args.peers else ():
                    t = time.perf_counter()
                    try:
                        mesh = _pymeshlab(pts, peer, tm.scale)
                    except Exception as exc:  # noqa: BLE001 - a peer that fails is a row too
                        print(f"| {name} | {len(pts):,} | {noise:.2%} | {peer} | failed: {exc} ||||||||", flush=True)
                        continue
                    _row(name, len(pts), noise, peer, time.perf_counter() - t, score(mesh, tm, pts, up))


def _row(name: str, n: int, noise: float, label: str, seconds: float, s: dict[str, object]) -> None:
    print(f"| {name} | {n:,} | {noise:.2%} | {label} | {seconds:.1f} | {s['status']} | {s['shells']} | {s['vol_cut']:.1%} | "
          f"{s['vol_all']:.1%} | {s['p90']:.3f} | {s['p99']:.3f} | {s['farthest']:.3f} |", flush=True)


if __name__ == "__main__":
    main()
