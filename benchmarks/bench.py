"""Stage-by-stage timing and peak memory of `printprep run`, against bare Qhull in the same run.

    .venv/bin/python benchmarks/bench.py                # 50k and 270k samples of Spot, the shipped scan
    .venv/bin/python benchmarks/bench.py --sizes 50000 270000 1000000 --pictures

Each measurement runs in its own process (peak RSS is that process's ru_maxrss). For every
input the bare `scipy.spatial.Delaunay` of the same points is timed too, as the floor of a
Qhull-based MCA, and Open3D's alpha shape where Open3D is installed. `run` is timed with
HXT (Gmsh, the default where Gmsh loads), with Qhull and, where MeshPy is installed
(printprep[tetgen]), with TetGen (`--engines` chooses). Results go to
benchmarks/results/latest.json; benchmarks/README.md keeps the latest table.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"


def spot_points(n: int, seed: int = 7) -> np.ndarray:
    """Uniform by area on Keenan Crane's Spot (tests/data), scaled to 100 mm: a known closed shape.

    (A thin torus is a poor benchmark for Qhull: points across its hole see each other, which
    gives 13.6 tetrahedra per point at 30k points and super-linear time, unlike scans.)"""
    import trimesh

    from printprep.io import read_mesh

    mesh, _ = read_mesh(ROOT / "tests" / "data" / "meshes" / "c3d_spot.obj")
    tm = mesh.to_trimesh()
    pts, _ = trimesh.sample.sample_surface(tm, n, seed=seed)
    return pts * (100.0 / tm.scale)


def torus_points(n: int, seed: int = 7) -> np.ndarray:
    """Uniform by area on a torus of major radius 40 mm and minor radius 14 mm (a thick ring: a shape of
    another kind than Spot, genus 1)."""
    import trimesh

    tm = trimesh.creation.torus(40.0, 14.0, major_sections=256, minor_sections=128)
    return trimesh.sample.sample_surface(tm, n, seed=seed)[0]


def _noisy(pts: np.ndarray, noise: float, seed: int = 8) -> np.ndarray:
    """Gaussian noise of ``noise`` x the bounding-box diagonal, as a scanner's."""
    if not noise:
        return pts
    diag = float(np.linalg.norm(np.ptp(pts, axis=0)))
    return pts + np.random.default_rng(seed).normal(scale=noise * diag, size=pts.shape)


MAKERS = {"spot": ("Spot", spot_points), "torus": ("torus", torus_points)}


def sampled_inputs(shapes: list[str], sizes: list[int], noises: list[float], prefix: str = "") -> list[tuple[str, Path]]:
    """(label, .npy path) of each shape sampled at each size with each noise (a share of the diagonal), saved in RESULTS."""
    inputs = []
    for shape in shapes:
        name, make = MAKERS[shape]
        for n in sizes:
            for noise in noises:
                path = RESULTS / f"{prefix}{shape}_{n}_{noise:g}.npy"
                np.save(path, _noisy(make(n), noise))
                inputs.append((f"{name} sample {n:,}" + (f", noise {noise:.2%}" if noise else ""), path))
    return inputs


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def one_run(path: str, pictures: bool, engine: str = "qhull", simplify: bool = True, smooth: bool | None = None,
            formats: tuple[str, ...] | None = ("stl-binary",)) -> dict:
    """printprep's whole job on one input, as `printprep run` does it (runs in a child process):
    load, smoothing where the cloud reads as noisy (``smooth`` None, as `run` decides; False: never), MCA with
    the Delaunay ``engine``, validation (PyMeshLab's checks in their child while the report's analyses run
    here), repair where needed, simplification (unless not ``simplify``), ``formats`` (None: the profile's, 3MF
    and binary STL for generic-fff) + JSON sidecar, the report."""
    import os

    os.environ["PRINTPREP_DELAUNAY"] = engine
    from printprep import keep_freed_memory, no_huge_pages
    from printprep.pipeline import Job, run_job

    no_huge_pages()  # as the CLI does
    keep_freed_memory()
    from printprep.profiles import load_profile

    out = RESULTS / "run"
    out.mkdir(parents=True, exist_ok=True)
    job = Job(input=Path(path), profile=load_profile("generic-fff"), out_dir=out, scale_to_fit=True, pictures=pictures,
              formats=formats, simplify=simplify, smooth=smooth)
    s = time.perf_counter()
    result = run_job(job)
    wall = time.perf_counter() - s
    tm = result.timings
    t = {"load": tm["load"], "smooth": tm.get("smooth", 0.0)}
    for stage in ("delaunay", "radii", "alpha", "manifold", "boundary", "fidelity"):
        t[stage] = tm.get(f"mca_{stage}", 0.0)
    t["simplify"] = tm.get("simplify", 0.0)
    t["validation"] = tm["validate"]  # what it adds to the wall time: the part not hidden by the analyses
    t["repair"] = tm.get("repair", 0.0)
    t["export"] = tm["export"]
    t["report"] = tm.get("report_analyses", 0.0) + tm.get("report", 0.0)
    t["total"] = wall
    mca = result.mca
    counts = {k: mca.stats.get(k) for k in ("simplices_in_pockets", "simplices_in_creases", "simplices_flipped", "simplices_uncovered")}
    return {"stages_s": t, "peak_rss_mb": _rss_mb(), "points": mca.n_points, "tetrahedra": mca.n_simplices, "delaunay": mca.delaunay,
            "faces": len(result.mesh.faces), "printable": bool(result.printable), "alpha_multiple": mca.stats.get("multiple_of_spacing"),
            "counts": counts}


def one_qhull(path: str) -> dict:
    from scipy.spatial import Delaunay

    from printprep.io import read_cloud

    pts = read_cloud(path).points
    s = time.perf_counter()
    tri = Delaunay(pts)
    return {"delaunay_s": time.perf_counter() - s, "tetrahedra": len(tri.simplices), "peak_rss_mb": _rss_mb()}


def one_open3d(path: str, alpha_multiple: float) -> dict:
    import open3d as o3d
    from scipy.spatial import cKDTree

    from printprep.io import read_cloud

    pts = read_cloud(path).points
    spacing = float(np.median(cKDTree(pts).query(pts, k=2)[0][:, 1]))
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    s = time.perf_counter()
    mesh = o3d.geometry.TriangleMesh.create_from_point_cloud_alpha_shape(pcd, alpha_multiple * spacing)
    return {"alpha_shape_s": time.perf_counter() - s, "watertight": bool(mesh.is_watertight()), "peak_rss_mb": _rss_mb()}


def one_pictures(n_faces: int) -> dict:
    """Report pictures of a mesh with about n_faces faces (a torus grid)."""
    from printprep.mesh import Mesh
    from printprep.report.pictures import picture_mesh, render_figures

    k = int(np.sqrt(n_faces / 2))
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, k, endpoint=False), np.linspace(0, 2 * np.pi, k, endpoint=False), indexing="ij")
    verts = np.column_stack([((40 + 15 * np.cos(v)) * np.cos(u)).ravel(), ((40 + 15 * np.cos(v)) * np.sin(u)).ravel(), (15 * np.sin(v)).ravel()])
    i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    a, b, c, d = i * k + j, ((i + 1) % k) * k + j, ((i + 1) % k) * k + (j + 1) % k, i * k + (j + 1) % k
    faces = np.vstack([np.column_stack([a.ravel(), b.ravel(), c.ravel()]), np.column_stack([a.ravel(), c.ravel(), d.ravel()])])
    mesh = Mesh(verts, faces)
    s = time.perf_counter()
    pic = picture_mesh(mesh)
    shade = np.linspace(0.0, 1.0, len(pic.faces))
    render_figures(pic, None, {"views": {}, **{name: {"face_values": shade} for name in ("overhang", "thickness", "deviation")}})
    return {"faces": len(faces), "pictures_s": time.perf_counter() - s}


def child(kind: str, *args: str) -> dict:
    cmd = [sys.executable, __file__, "--child", kind, *args]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        return {"error": done.stderr.strip().splitlines()[-1] if done.stderr.strip() else f"exit {done.returncode}"}
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="*", default=[50_000, 270_000])
    ap.add_argument("--pictures", action="store_true", help="also time report pictures of a 1M-face mesh")
    ap.add_argument("--shapes", nargs="*", default=["spot"], choices=["spot", "torus"], help="sampled shapes")
    ap.add_argument("--noise", type=float, nargs="*", default=[0.0], help="Gaussian noise, shares of the diagonal")
    ap.add_argument("--run-pictures", action="store_true", help="time `run` with the report's pictures, as a user runs it")
    ap.add_argument("--engines", nargs="*", default=["hxt", "qhull", "tetgen"], choices=["hxt", "qhull", "tetgen"],
                    help="Delaunay programs (HXT where Gmsh loads, TetGen where MeshPy is installed)")
    ap.add_argument("--every-face", action="store_true", help="also time `run --no-simplify`, before each default run")
    ap.add_argument("--bare-job", action="store_true",
                    help="also time `run --no-smooth --no-simplify` (the MCA of the raw points, the checks, export, the report)")
    ap.add_argument("--formats", default="stl-binary",
                    help="what `run` writes: stl-binary (the tables' figures), or profile (the profile's formats, as a user's run: 3MF and STL)")
    ap.add_argument("--child", nargs="+")
    args = ap.parse_args()
    if args.child:
        kind, *rest = args.child
        fn = {"run": lambda p, pic, engine, simp="1", smooth="auto", formats="stl-binary": one_run(
                  p, pic == "1", engine, simp == "1", None if smooth == "auto" else False, None if formats == "profile" else (formats,)),
              "qhull": one_qhull, "open3d": lambda p, m: one_open3d(p, float(m)),
              "pictures": lambda n: one_pictures(int(n))}[kind]
        print(json.dumps(fn(*rest)))
        return
    RESULTS.mkdir(parents=True, exist_ok=True)
    inputs = [("kitten (shipped scan)", ROOT / "examples" / "kitten.xyz"), *sampled_inputs(args.shapes, args.sizes, args.noise)]
    try:
        import open3d  # noqa: F401

        has_o3d = True
    except ImportError:
        has_o3d = False
    from printprep.mca.delaunay import _gmsh_missing

    try:
        import meshpy.tet  # noqa: F401

        engines = list(args.engines)
    except ImportError:
        engines = [e for e in args.engines if e != "tetgen"]
    engines = [e for e in engines if e != "hxt" or _gmsh_missing() is None]
    rows = []
    for label, path in inputs:
        print(f"... {label}", file=sys.stderr)
        q = child("qhull", str(path))
        runs = {}
        for engine in engines:  # --every-face: the run without simplification, then the default, side by side
            if args.every_face:
                runs[f"{engine}, --no-simplify"] = child("run", str(path), "1" if args.run_pictures else "0", engine, "0")
            runs[engine] = child("run", str(path), "1" if args.run_pictures else "0", engine, "1", "auto", args.formats)
            if args.bare_job:
                runs[f"{engine}, --no-smooth --no-simplify"] = child("run", str(path), "1" if args.run_pictures else "0", engine, "0", "0")
        row = {"input": label, "qhull": q, "run": runs.get("qhull"), "runs": runs}
        if has_o3d:
            row["open3d"] = child("open3d", str(path), "5")
        rows.append(row)
    pics = child("pictures", "1000000") if args.pictures else None
    machine = {"python": platform.python_version(), "machine": platform.machine(), "cpus": __import__("os").cpu_count(),
               "processor": platform.processor() or platform.machine()}
    doc = {"machine": machine, "rows": rows, "pictures_1m_faces": pics, "open3d": has_o3d}
    (RESULTS / "latest.json").write_text(json.dumps(doc, indent=2))
    print(table(doc))


def table(doc: dict) -> str:
    stages = ["load", "smooth", "delaunay", "radii", "alpha", "manifold", "boundary", "fidelity", "simplify", "validation", "repair", "export",
              "report", "total"]
    lines = ["| input, Delaunay by | points | bare Qhull s | " + " | ".join(stages) + " | faces written | run / Qhull | after-Delaunay / Delaunay | peak RSS MB (Qhull / run) | total / --no-simplify's |",
             "|---|---|---|" + "---|" * len(stages) + "---|---|---|---|---|"]
    for row in doc["rows"]:
        q = row["qhull"]
        runs = row.get("runs", {"qhull": row["run"]})
        for engine, r in runs.items():
            label = f"{row['input']}, {engine}"
            every = runs.get(f"{engine}, --no-simplify", {}).get("stages_s")
            if "error" in r or "error" in q:
                lines.append(f"| {label} | error: {r.get('error') or q.get('error')} |")
                continue
            st = r["stages_s"]
            after = st["radii"] + st["alpha"] + st["manifold"] + st["boundary"] + st.get("fidelity", 0.0)
            lines.append(
                f"| {label} | {r['points']:,} | {q['delaunay_s']:.2f} | " + " | ".join(f"{st.get(s, 0.0):.2f}" for s in stages)
                + f" | {r['faces']:,} | {st['total'] / q['delaunay_s']:.2f} | {after / st['delaunay']:.2f} | {q['peak_rss_mb']:.0f} / {r['peak_rss_mb']:.0f} | "
                + (f"{st['total'] / every['total']:.2f} |" if every else " |")
            )
    counted = [(f"{row['input']}, {e}", r["counts"]) for row in doc["rows"] for e, r in row.get("runs", {}).items() if r.get("counts")]
    if counted:
        lines.append("\n| input | carved in pockets | in creases | flipped | uncovered |\n|---|---|---|---|---|")
        lines += [f"| {label} | {c['simplices_in_pockets']} | {c['simplices_in_creases']} | {c['simplices_flipped']} | {c['simplices_uncovered']} |"
                  for label, c in counted]
    if doc.get("pictures_1m_faces"):
        p = doc["pictures_1m_faces"]
        lines.append(f"\nReport pictures (4 figures x 4 views) of a {p['faces']:,}-face mesh: {p['pictures_s']:.2f} s")
    if not doc["open3d"]:
        lines.append("\nOpen3D is not installed here: its alpha-shape baseline was skipped.")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
