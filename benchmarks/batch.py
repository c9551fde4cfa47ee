"""`printprep batch` on the local process pool against a Dask LocalCluster, side by side, same folder.

The folder: meshes and clouds from ../shared/data (the defective meshes too: a batch meets them), repeated
with random rotations and scales (0.8-1.25) until there are --parts files, each written anew (meshes as
binary STL, clouds as XYZ) so that every file has its own bytes. Each engine runs the folder as a user
runs it (pictures on, profile generic-fff, 2 workers), in its own process and its own output folder;
the engines alternate over --repeat rounds. The cluster's overhead per file is
(cluster wall time - pool wall time) / parts, against the pool's wall time per file; its start-up is in it.

    .venv/bin/python benchmarks/batch.py                    # 200 parts, one round
    .venv/bin/python benchmarks/batch.py --parts 40 --repeat 2 --no-pictures
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared" / "data"
MESHES = ["trimesh_20mm-xyz-cube.stl", "trimesh_angle_block.STL", "trimesh_teapot.stl", "trimesh_multibody.stl", "c3d_spot.obj",
          "c3d_beetle.obj", "admesh_block_fill-holes-bad.stl", "admesh_block_normal-directions-bad.stl", "admesh_conveyor.stl",
          "trimesh_wallhole.obj", "trimesh_soup.stl", "numpystl_HalfDonut_binary_malformed.stl", "assimp_Wuson.stl"]
CLOUDS = ["cgal_kitten.xyz", "cgal_oni.xyz", "pcl_bunny.pcd", "pcl_car6.pcd", "pcl_milk.pcd"]
SAME = ("file", "status", "verdict", "fits", "outputs", "exit")


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def make_parts(folder: Path, n: int) -> list[str]:
    import trimesh

    from printprep.io import read_cloud

    sources: list[tuple[str, object]] = []
    for name in MESHES:
        path = SHARED / "meshes" / name
        try:
            sources.append((name, trimesh.load(path, force="mesh", process=False)))
        except Exception:  # noqa: BLE001 - a file trimesh cannot read goes in as it is
            sources.append((name, path.read_bytes()))
    for name in CLOUDS:
        sources.append((name, read_cloud(SHARED / "clouds" / name).points))
    rng = np.random.default_rng(2026)
    made = []
    for i in range(n):
        name, src = sources[i % len(sources)]
        stem = Path(name).stem
        rot, scale = _rotation(rng), rng.uniform(0.8, 1.25)
        if isinstance(src, bytes):
            target = folder / f"{i:03d}_{name}"
            target.write_bytes(src)
        elif isinstance(src, np.ndarray):
            target = folder / f"{i:03d}_{stem}.xyz"
            np.savetxt(target, (src - src.mean(axis=0)) @ rot.T * scale, fmt="%.6f")
        else:
            mesh = src.copy()
            transform = np.eye(4)
            transform[:3, :3] = rot * scale
            mesh.apply_transform(transform)
            target = folder / f"{i:03d}_{stem}.stl"
            mesh.export(target)
        made.append(target.name)
    return made


def run(folder: Path, out: Path, engine: str, pictures: bool) -> dict:
    args = [sys.executable, "-m", "printprep", "batch", str(folder), "--profile", "generic-fff", "-o", str(out), "-q"]
    args += ["--jobs", "2"] if engine == "pool" else ["--cluster", "local:2"]
    if not pictures:
        args.append("--no-pictures")
    t = time.perf_counter()
    proc = subprocess.run(args, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if proc.returncode != 0:
        raise SystemExit(f"{engine}: exit {proc.returncode}: {proc.stderr.strip()}")
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {"engine": engine, "wall_s": wall, "rows": rows, "line": proc.stdout.splitlines()[0]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--parts", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--pictures", action=argparse.BooleanOptionalAction, default=True)
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "results" / "batch.json")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "parts"
        folder.mkdir()
        make_parts(folder, a.parts)
        runs = []
        for r in range(a.repeat):
            for engine in (("pool", "cluster") if r % 2 == 0 else ("cluster", "pool")):
                res = run(folder, Path(tmp) / f"{engine}{r}", engine, a.pictures)
                print(f"round {r + 1} {engine:8s} {res['wall_s']:7.1f} s  {res['line']}", flush=True)
                runs.append(res)
    pool = [x for x in runs if x["engine"] == "pool"]
    cluster = [x for x in runs if x["engine"] == "cluster"]
    same = all([[row[k] for k in SAME] for row in x["rows"]] == [[row[k] for k in SAME] for row in pool[0]["rows"]] for x in runs)
    t_pool = float(np.median([x["wall_s"] for x in pool]))
    t_cluster = float(np.median([x["wall_s"] for x in cluster]))
    per_file = t_pool / a.parts
    overhead = (t_cluster - t_pool) / a.parts
    print(f"\n{a.parts} parts, pictures {'on' if a.pictures else 'off'}, 2 workers; median of {a.repeat} round(s)")
    print("| engine | wall s | s per file |")
    print("|---|---|---|")
    print(f"| process pool (--jobs 2) | {t_pool:.1f} | {per_file:.3f} |")
    print(f"| Dask LocalCluster (--cluster local:2) | {t_cluster:.1f} | {t_cluster / a.parts:.3f} |")
    print(f"cluster overhead per file: {overhead:+.4f} s = {100 * overhead / per_file:+.1f}% of the pool's time per file (target < 5%)")
    print(f"rows the same in every run (status, verdict, fits, outputs, exit): {same}")
    a.json.parent.mkdir(exist_ok=True)
    a.json.write_text(json.dumps({"parts": a.parts, "pictures": a.pictures, "repeat": a.repeat, "pool_s": [x["wall_s"] for x in pool],
                                  "cluster_s": [x["wall_s"] for x in cluster], "overhead_per_file_s": overhead,
                                  "overhead_share": overhead / per_file, "rows_same": same}, indent=2) + "\n")


if __name__ == "__main__":
    main()
