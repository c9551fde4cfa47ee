"""`printprep mesh` as a user runs it (a fresh process: start-up, reading, the MCA, writing the STL), against the
bare `scipy.spatial.Delaunay` of the same points in the same run, for each Delaunay program.

    .venv/bin/python benchmarks/mesh_command.py --sizes 270000 --shapes spot torus --noise 0 0.0002

The clouds are bench.py's (Spot scaled to 100 mm and the torus, fixed seeds, Gaussian noise as a share of the
diagonal), saved as .npy. Each command's wall time and peak RSS are its own process's (os.wait4); the stage
times are the ones the command prints. `mesh` does not smooth (that is `--smooth`, and `run`'s default on
noisy clouds): it meshes the raw points, noise and all.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench import MAKERS, RESULTS, child, sampled_inputs  # noqa: E402


def timed_command(path: Path, engine: str) -> tuple[float, float, str]:
    """(wall seconds, peak RSS MB, the command's timing line) of `printprep mesh` in its own process."""
    out = Path(tempfile.mkdtemp()) / "part.stl"
    env = {**os.environ, "PRINTPREP_DELAUNAY": engine}
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "printprep", "mesh", str(path), "-o", str(out)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    text = proc.stdout.read() if proc.stdout is not None else ""
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode not in (0, 3):
        raise SystemExit(f"printprep mesh {path} ({engine}) exited {proc.returncode}:\n{text}")
    timing = next((line for line in text.splitlines() if re.match(r"\s*time", line)), "")
    out.unlink(missing_ok=True)
    return wall, usage.ru_maxrss / 1024.0, " ".join(timing.split()[1:])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[270_000])
    ap.add_argument("--shapes", nargs="+", default=["spot", "torus"], choices=sorted(MAKERS))
    ap.add_argument("--noise", type=float, nargs="+", default=[0.0, 0.0002])
    ap.add_argument("--engines", nargs="+", default=["hxt", "qhull"], choices=["hxt", "qhull", "tetgen"])
    args = ap.parse_args()
    RESULTS.mkdir(parents=True, exist_ok=True)
    print("| input | Delaunay by | bare Qhull s | `printprep mesh` s | mesh / bare Qhull | peak RSS MB (Qhull / mesh) | the command's stages (s) |")
    print("|---|---|---|---|---|---|---|")
    for label, path in sampled_inputs(args.shapes, args.sizes, args.noise, prefix="mesh_"):
        bare = child("qhull", str(path))
        for engine in args.engines:
            wall, rss, stages = timed_command(path, engine)
            print(f"| {label} | {engine} | {bare['delaunay_s']:.2f} | {wall:.2f} | {wall / bare['delaunay_s']:.2f} | "
                  f"{bare['peak_rss_mb']:.0f} / {rss:.0f} | {stages} |", flush=True)
        path.unlink()


if __name__ == "__main__":
    main()
