"""Reading and writing large files: every mesh format, and the cloud formats scanners write.

A smoothed torus's surface (trimesh's torus, refined to about ``--faces`` faces) is written and read back in
each mesh format; a torus sampled with ``--points`` points in binary PLY, XYZ, CSV and NPY is read as a
cloud. Seconds, best of ``--repeat``. Run it with another checkout first on PYTHONPATH to compare releases
side by side:

    .venv/bin/python benchmarks/formats.py --faces 1440000 --points 1000000
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def _best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--faces", type=int, default=1_440_000)
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    import plyfile
    import trimesh

    import printprep
    from printprep.io import read_cloud, read_mesh, write_mesh
    from printprep.mesh import Mesh

    sections = max(8, int(np.sqrt(args.faces / 4)))
    tm = trimesh.creation.torus(40.0, 14.0, major_sections=2 * sections, minor_sections=sections)
    mesh = Mesh(np.asarray(tm.vertices), np.asarray(tm.faces), "torus")
    pts = trimesh.sample.sample_surface(tm, args.points, seed=7)[0]
    print(f"printprep {printprep.__version__} ({Path(printprep.__file__).parent}); torus of {len(mesh.faces):,} faces, "
          f"{len(pts):,} points")
    print("| file | write s | read s |\n|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for fmt, ext in (("stl-binary", "stl"), ("ply", "ply"), ("obj", "obj"), ("off", "off"), ("3mf", "3mf")):
            path = Path(tmp) / f"part.{ext}"
            w = _best(lambda fmt=fmt, path=path: write_mesh(mesh, path, fmt), args.repeat)
            r = _best(lambda path=path: read_mesh(path), args.repeat)
            assert len(read_mesh(path)[0].faces) == len(mesh.faces)
            print(f"| mesh, {fmt} | {w:.2f} | {r:.2f} |")
        vert = np.empty(len(pts), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
        vert["x"], vert["y"], vert["z"] = pts.T
        clouds = {"binary PLY": Path(tmp) / "scan.ply", "XYZ": Path(tmp) / "scan.xyz", "CSV": Path(tmp) / "scan.csv",
                  "NPY": Path(tmp) / "scan.npy"}
        plyfile.PlyData([plyfile.PlyElement.describe(vert, "vertex")]).write(str(clouds["binary PLY"]))
        np.savetxt(clouds["XYZ"], pts, fmt="%.6f")
        np.savetxt(clouds["CSV"], pts, fmt="%.6f", delimiter=",", header="x,y,z", comments="")
        np.save(clouds["NPY"], pts)
        for name, path in clouds.items():
            r = _best(lambda path=path: read_cloud(path), args.repeat)
            print(f"| cloud, {name} | | {r:.2f} |")


if __name__ == "__main__":
    main()
