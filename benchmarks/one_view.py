"""One-view scans made a relief with a flat back (``--base``) and a shell (``--shell T``), scored.

    .venv/bin/python benchmarks/one_view.py                       # every case (a few minutes)
    .venv/bin/python benchmarks/one_view.py --cases spot-side b9 --shell 2

Synthetic cases: the samples a camera far along a direction sees (facing it, the first hit of its ray),
from closed meshes scaled to 100 mm: Spot from the side and from above at 30 degrees, a torus from 45
degrees, the Stanford bunny (tests/data is not enough: from ../shared/data when present) from the front,
each also with noise of 0.02% of the diagonal. Real scans (../shared/data/clouds, skipped when absent):
the Stanford range scans bun000 and bun090 (metres), CGAL's b9 and PCL's milk carton (metres); and the
Open3D bunny (tests/data, metres), whose base was not scanned.

Each row: printable (the verdict `printprep mesh` gives: every check, the scan's fidelity too, with the
failed checks' counts), shells, the shell's cavities filled and
crumbs dropped, the scanned points farther than 0.5% of the diagonal from the surface and the farthest
(% of the diagonal; an upper bound under 0.5%), the shell's thickness measured on its inner surface
(median, 5th-95th percentile, mm), seconds for the relief or the shell alone.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from printprep.io import read_cloud, read_mesh  # noqa: E402
from printprep.mca import mesh_cloud  # noqa: E402
from printprep.mca.one_view import make_relief, make_shell, wants_relief  # noqa: E402
from printprep.mca.tuning import RELIEF_BACK_MM  # noqa: E402
from printprep.validate import cloud_verdict  # noqa: E402

MESHES = ROOT / "tests" / "data" / "meshes"
SHARED = ROOT.parent / "shared" / "data"


def one_view(tm: trimesh.Trimesh, n: int, direction: np.ndarray, seed: int = 1) -> np.ndarray:
    direction = direction / np.linalg.norm(direction)
    pts, face = trimesh.sample.sample_surface(tm, n, seed=seed)
    facing = tm.face_normals[face] @ direction > 0.05
    pts, face = pts[facing], face[facing]
    first = tm.ray.intersects_first(pts + direction * 10 * tm.scale, np.tile(-direction, (len(pts), 1)))
    return pts[first == face]


def _scaled(tm: trimesh.Trimesh) -> trimesh.Trimesh:
    tm = tm.copy()
    tm.apply_scale(100.0 / tm.extents.max())
    return tm


def _synthetic(name: str) -> trimesh.Trimesh | None:
    if name.startswith("spot"):
        return _scaled(read_mesh(MESHES / "c3d_spot.obj")[0].to_trimesh())
    if name.startswith("torus"):
        return trimesh.creation.torus(40.0, 14.0, major_sections=128, minor_sections=64)
    if name.startswith("bunny"):
        path = SHARED / "meshes" / "c3d_stanford-bunny.obj"
        return _scaled(read_mesh(path)[0].to_trimesh()) if path.exists() else None
    return None


VIEWS = {"spot-side": [1.0, 0, 0], "spot-above": [0.3, 1.0, 0.2], "torus-45": [0, 1.0, 1.0], "bunny-front": [0, 0, 1.0]}
REAL = {"open3d-bunny": (ROOT / "tests" / "data" / "clouds" / "open3d_bunnyData.pts", 1000.0),
        "bun000": (SHARED / "clouds" / "stanford_bun000_rangescan.ply", 1000.0),
        "bun090": (SHARED / "clouds" / "stanford_bun090_rangescan_crlf.ply", 1000.0),
        "b9": (SHARED / "clouds" / "cgal_b9_training.ply", 1.0), "milk": (SHARED / "clouds" / "pcl_milk.pcd", 1000.0)}


def points_of(case: str, n: int) -> np.ndarray | None:
    noisy = case.endswith("-noisy")
    name = case.removesuffix("-noisy")
    if name in REAL:
        path, factor = REAL[name]
        return read_cloud(path).points * factor if path.exists() else None
    tm = _synthetic(name)
    if tm is None:
        return None
    pts = one_view(tm, n, np.array(VIEWS[name]))
    if noisy:
        diag = float(np.linalg.norm(np.ptp(pts, axis=0)))
        pts = pts + np.random.default_rng(2).normal(0, 0.0002 * diag, pts.shape)
    return pts


def main() -> None:
    ap = argparse.ArgumentParser()
    cases = [*VIEWS, *(f"{v}-noisy" for v in VIEWS), *REAL]
    ap.add_argument("--cases", nargs="*", default=cases)
    ap.add_argument("--points", type=int, default=60_000, help="samples drawn before the view keeps what it sees")
    ap.add_argument("--shell", type=float, default=2.0, help="shell thickness, mm")
    args = ap.parse_args()
    print("| case | points | how | printable | shells | cavities filled, crumbs dropped | points off | farthest % | thickness median (p5-p95) mm | s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for case in args.cases:
        pts = points_of(case, args.points)
        if pts is None:
            print(f"| {case} | (data not found) |")
            continue
        res = mesh_cloud(pts)
        diag = float(np.linalg.norm(np.ptp(pts, axis=0)))
        for how in ("--base", f"--shell {args.shell:g}"):
            t = time.perf_counter()
            try:
                out = make_shell(res, pts, args.shell) if how.startswith("--shell") else make_relief(res, pts, RELIEF_BACK_MM) if wants_relief(res.stats) else res
            except Exception as exc:  # noqa: BLE001 - a row says what failed
                print(f"| {case} | {len(pts)} | {how} | failed: {exc} |")
                continue
            seconds = time.perf_counter() - t
            val, _ = cloud_verdict(out.mesh, out.stats, 1.0, base=True)  # every check, the scan's fidelity too
            fid, cl = out.stats["fidelity"], out.stats.get("shell", {})
            th = cl.get("measured", {})
            thick = f"{th['median']:.3f} ({th['p5']:.3f}-{th['p95']:.3f})" if th else ""
            failed = "" if val.printable else " (" + ", ".join(f"{c.name} {c.count}" for c in val.failed) + ")"
            print(f"| {case} | {len(pts)} | {how} | {'yes' if val.printable else 'no'}{failed} | {val.metrics['shells']} | "
                  f"{(str(cl['cavities_filled']) + ', ' + str(cl['bodies_dropped'])) if cl else ''} | {fid['points_off']} | {100 * fid['worst'] / diag:.3f} | {thick} | {seconds:.2f} |",
                  flush=True)


if __name__ == "__main__":
    main()
