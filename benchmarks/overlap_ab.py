"""Side by side: `run_job` with and without the report's analyses overlapping PyMeshLab's validation.

    .venv/bin/python benchmarks/overlap_ab.py [points] [rounds]      # default 270000 points, 2 rounds

Runs the same job alternately in one process (Spot sample from bench.py) and prints the wall time and the
time after meshing for each; the difference is what the overlap saves on this machine.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import printprep.pipeline as pipeline
from printprep.pipeline import Job, run_job
from printprep.profiles import load_profile

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench import RESULTS, spot_points  # noqa: E402


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 270_000
    rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 2
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"spot_{n}.npy"
    if not path.exists():
        np.save(path, spot_points(n))
    out = RESULTS / "overlap"
    out.mkdir(exist_ok=True)
    overlapped = pipeline._place_and_measure
    for _ in range(rounds):
        for mode in ("overlap", "sequential"):
            pipeline._place_and_measure = overlapped if mode == "overlap" else (lambda *args, **kwargs: None)  # type: ignore[assignment]
            job = Job(input=path, profile=load_profile("generic-fff"), out_dir=out, scale_to_fit=True, pictures=False,
                      formats=("stl-binary",))
            start = time.perf_counter()
            result = run_job(job)
            wall = time.perf_counter() - start
            meshing = result.timings["load"] + sum(v for k, v in result.timings.items() if k.startswith("mca_"))
            print(f"{mode:10s} wall {wall:6.2f} s   after meshing {wall - meshing:5.2f} s")
    pipeline._place_and_measure = overlapped


if __name__ == "__main__":
    main()
