"""A SHA-256 of the faces and vertices the MCA writes for a fixed set of clouds: run it before and
after a change that must not change behaviour, and compare the two lists.

The set: every bundled real cloud (the kitten, b9, oni, the PCL bunny, car and milk carton), samples of
Spot and the 20 mm cube (20k points, clean and with noise of 0.02% of the diagonal; 100k of Spot), a
torus, a planar cloud with and without --thickness, and the paper's rule (median) on the kitten.

    .venv/bin/python benchmarks/face_hashes.py > before.txt
    ... change ...
    .venv/bin/python benchmarks/face_hashes.py | diff before.txt -
"""

from __future__ import annotations

import argparse
import hashlib
import os
import sys
from pathlib import Path

import numpy as np
import trimesh

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from printprep.io import read_cloud, read_mesh  # noqa: E402
from printprep.mca import mesh_cloud  # noqa: E402

DATA = ROOT / "tests" / "data"


def _sample(name: str, n: int, noise: float = 0.0, seed: int = 1) -> np.ndarray:
    mesh, _ = read_mesh(DATA / "meshes" / name)
    tm = mesh.to_trimesh()
    pts, _ = trimesh.sample.sample_surface(tm, n, seed=seed)
    if noise:
        pts = pts + np.random.default_rng(seed + 1).normal(scale=noise * tm.scale, size=pts.shape)
    return pts


def _torus(n: int, seed: int = 3) -> np.ndarray:
    tm = trimesh.creation.torus(40.0, 14.0, major_sections=96, minor_sections=48)
    return trimesh.sample.sample_surface(tm, n, seed=seed)[0]


def _plane(n: int, seed: int = 4) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-10, 10, size=(n, 2))
    xy = xy[np.hypot(*xy.T) < 10]
    return np.column_stack([xy, np.zeros(len(xy))])


def cases(full: bool) -> list[tuple[str, np.ndarray, dict]]:
    out = [("kitten", read_cloud(ROOT / "examples" / "kitten.xyz").points, {})]
    out.append(("kitten median (paper)", read_cloud(ROOT / "examples" / "kitten.xyz").points, {"alpha": "median"}))
    for name in sorted(p.name for p in (DATA / "clouds").iterdir()):
        out.append((name, read_cloud(DATA / "clouds" / name).points, {}))
    out += [
        ("spot 20k", _sample("c3d_spot.obj", 20_000), {}),
        ("spot 20k noise 0.02%", _sample("c3d_spot.obj", 20_000, 0.0002), {}),
        ("cube 20k", _sample("trimesh_20mm-xyz-cube.stl", 20_000), {}),
        ("cube 20k noise 0.02%", _sample("trimesh_20mm-xyz-cube.stl", 20_000, 0.0002), {}),
        ("torus 20k", _torus(20_000), {}),
        ("plane 2k", _plane(2_000), {}),
        ("plane 2k thickness 1", _plane(2_000), {"thickness": 1.0}),
    ]
    if full:
        out += [("spot 100k", _sample("c3d_spot.obj", 100_000), {}),
                ("cube 100k noise 0.02%", _sample("trimesh_20mm-xyz-cube.stl", 100_000, 0.0002), {})]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="also 100k-point samples (a minute more)")
    args = ap.parse_args()
    os.environ.setdefault("PRINTPREP_DELAUNAY", "qhull")
    for label, points, options in cases(args.full):
        res = mesh_cloud(points, **options)
        digest = hashlib.sha256(res.mesh.faces.astype(np.int64).tobytes() + res.mesh.vertices.tobytes()).hexdigest()[:16]
        print(f"{label:<28} {len(res.mesh.faces):>8} faces  {digest}")


if __name__ == "__main__":
    main()
