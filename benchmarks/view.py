"""`printprep view`: how long the page waits, for the server while a cloud is triangulated, and for each slider move.

The server answers from its own threads; the geometry runs in the explorer's child process. From the start
until the first mesh (auto) is done, /api/state is polled every 50 ms (its latency is printed). Then the
slider is moved as a user moves it, to each rung of auto's ladder (solid, as the page starts), half way
between each two, and to the median, the 75% quantile and the top of the spectrum with the paper's surface; for each move, the time from
the request until the page has the new mesh's bytes (what it draws), until it has its figures (all but PyMeshLab's
checks, which follow), and until those are checked too; polled every 50 ms, as the page polls.

Shapes: a torus (major radius 40 mm, minor 14 mm) and Spot (tests/data/meshes/c3d_spot.obj, scaled to
100 mm), uniform surface samples, fixed seed.

    .venv/bin/python benchmarks/view.py --points 50000 --shapes torus spot
    .venv/bin/python benchmarks/view.py --points 270000 --shapes torus --no-moves
    .venv/bin/python benchmarks/view.py --report-points 50000 --shapes spot torus --no-moves --no-serve

``--idle S``: wait S seconds after the first mesh before the first move, as a user looking at it does (a
helper process finds the minimum cut meanwhile, which the solid of every alpha below the sealing one is; it
starts once the cloud is triangulated).

``--report-points N``: the size of the QA report (HTML with its pictures and 3D view, and its JSON) of
`printprep run` on each shape sampled with N points (Spot 50k gives a part of about 100k faces).
"""

from __future__ import annotations

import argparse
import http.client
import json
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _points(shape: str, n: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    if shape == "torus":
        u, v = rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 2 * np.pi, n)
        return np.c_[(40 + 14 * np.cos(v)) * np.cos(u), (40 + 14 * np.cos(v)) * np.sin(u), 14 * np.sin(v)]
    import trimesh

    from printprep.io import read_mesh

    mesh, _ = read_mesh(ROOT / "tests" / "data" / "meshes" / "c3d_spot.obj")
    tm = mesh.to_trimesh()
    tm.apply_scale(100.0 / tm.extents.max())
    return trimesh.sample.sample_surface(tm, n, seed=1)[0]


def _call(port: int, method: str, path: str, body: object = None) -> bytes:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=600)
    conn.request(method, path, body=None if body is None else json.dumps(body),
                 headers={"Content-Type": "application/json"} if body is not None else {})
    return conn.getresponse().read()


def _move(port: int, alpha: str, solid: bool) -> tuple[float, float, float, int]:
    """(seconds until the mesh's bytes are there, until its figures but PyMeshLab's checks are, until all its
    figures are, faces), polled every 50 ms as the page polls."""
    t = time.perf_counter()
    job = json.loads(_call(port, "POST", "/api/mesh", {"alpha": alpha, "solid": solid}))
    drawn = told = None
    while True:
        state = json.loads(_call(port, "GET", f"/api/job/{job['id']}"))
        if state["state"] == "failed":
            raise SystemExit(f"alpha {alpha}: {state['message']}")
        if drawn is None and state.get("drawable"):
            _call(port, "GET", f"/api/job/{job['id']}/mesh")
            drawn = time.perf_counter() - t
        if told is None and drawn is not None and "faces" in state["figures"]:
            told = time.perf_counter() - t
        if state["state"] == "done":
            if drawn is None:
                _call(port, "GET", f"/api/job/{job['id']}/mesh")
                drawn = time.perf_counter() - t
            done = time.perf_counter() - t
            return drawn, told or done, done, state["figures"]["faces"]
        time.sleep(0.05)


def run(shape: str, n: int, moves: bool, idle: float = 0.0) -> None:
    from printprep.view import Explorer, make_server

    with tempfile.TemporaryDirectory() as tmp:
        cloud = Path(tmp) / f"{shape}.xyz"
        np.savetxt(cloud, _points(shape, n), fmt="%.6f")
        explorer = Explorer(cloud, Path(tmp) / f"{shape}.stl")
        server = make_server(explorer)
        threading.Thread(target=server.serve_forever, daemon=True).start()
        t0 = time.perf_counter()
        explorer.start()
        port, latency = server.server_address[1], []
        while True:
            t = time.perf_counter()
            state = json.loads(_call(port, "GET", "/api/state"))
            latency.append(time.perf_counter() - t)
            if state["error"]:
                raise SystemExit(state["error"])
            if state["latest"] and state["latest"]["state"] == "done":
                break
            time.sleep(0.05)
        first = time.perf_counter() - t0
        faces = state["latest"]["figures"]["faces"]
        ms = 1000 * np.asarray(latency)
        print(f"{shape} {n} points: first mesh (auto, {faces} faces) in {first:.1f} s; /api/state answered {len(ms)} times meanwhile: "
              f"median {np.median(ms):.1f} ms, p99 {np.percentile(ms, 99):.1f} ms, max {ms.max():.0f} ms", flush=True)
        if moves:
            time.sleep(idle)
            state = json.loads(_call(port, "GET", "/api/state"))
            marks = state["marks"]
            rungs = marks["rungs"]
            targets = [(repr(a), True, f"rung {i + 1}") for i, a in enumerate(rungs)]
            targets += [(repr((a + b) / 2), True, f"between rungs {i + 1} and {i + 2}") for i, (a, b) in enumerate(zip(rungs[:-1], rungs[1:], strict=True))]
            targets += [("median", False, "median, paper"), ("q0.75", False, "q0.75, paper"), (marks["max"], False, "spectrum top, paper")]
            print("| move | faces | drawn (s) | figures (s) | PyMeshLab's checks too (s) |\n|---|---|---|---|---|")
            for alpha, solid, label in targets:
                drawn, told, checked, faces = _move(port, alpha, solid)
                print(f"| {label} | {faces} | {drawn:.2f} | {told:.2f} | {checked:.2f} |", flush=True)
        server.shutdown()
        explorer.close()


def report_size(shape: str, n: int) -> None:
    import subprocess

    with tempfile.TemporaryDirectory() as tmp:
        cloud = Path(tmp) / f"{shape}.xyz"
        np.savetxt(cloud, _points(shape, n), fmt="%.6f")
        out = Path(tmp) / "out"
        proc = subprocess.run([sys.executable, "-m", "printprep", "run", str(cloud), "--profile", "generic-fff", "-o", str(out), "-q",
                               "--no-simplify", "--no-smooth"], capture_output=True, text=True)
        if proc.returncode not in (0, 3):
            raise SystemExit(proc.stderr)
        report = json.loads((out / f"{shape}.report.json").read_text())
        html = (out / f"{shape}.report.html").stat().st_size
        print(f"| {shape} {n} points | {report['topology']['after_repair']['faces']} | {report['viewer']['faces']} | "
              f"{html / 1e6:.2f} MB | {(out / f'{shape}.report.json').stat().st_size / 1e3:.0f} kB |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=50_000)
    ap.add_argument("--shapes", nargs="+", default=["torus", "spot"], choices=["torus", "spot"])
    ap.add_argument("--moves", action=argparse.BooleanOptionalAction, default=True)
    ap.add_argument("--serve", action=argparse.BooleanOptionalAction, default=True, help="measure the server (--no-serve: only --report-points)")
    ap.add_argument("--report-points", type=int, default=0)
    ap.add_argument("--idle", type=float, default=0.0, help="seconds between the first mesh and the first move (a user looking at it)")
    a = ap.parse_args()
    import pymeshlab  # noqa: F401  - as the command does, before any thread

    if a.serve:
        for shape in a.shapes:
            run(shape, a.points, a.moves, a.idle)
    if a.report_points:
        print("| input | part faces | 3D view faces | report HTML | report JSON |\n|---|---|---|---|---|")
        for shape in a.shapes:
            report_size(shape, a.report_points)


if __name__ == "__main__":
    main()
