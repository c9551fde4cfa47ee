"""Past the machine's memory: `printprep mesh` of a large noisy cloud whole, thinned by `--voxel` and by
`--max-points`, scored against the true surface.

    .venv/bin/python benchmarks/large_clouds.py --points 3000000 --keep 1000000

The cloud is a torus (major radius 40 mm, minor 14 mm; the true surface is known exactly) sampled uniformly with
Gaussian noise of 0.02% of its diagonal. `--voxel` is set to the size that keeps about ``--keep`` points,
`--max-points` to ``--keep``. Each command runs in its own process (wall time, peak RSS by os.wait4); the
written surface is sampled (200k points) and each sample's distance to the true torus measured; the volume is
against the true torus's 2 pi^2 R r^2.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench import _noisy, torus_points  # noqa: E402

R, r = 40.0, 14.0


def torus_distance(points: np.ndarray) -> np.ndarray:
    """Unsigned distance of each point to the true torus."""
    ring = np.hypot(points[:, 0], points[:, 1]) - R
    return np.abs(np.hypot(ring, points[:, 2]) - r)  # type: ignore[no-any-return]


def voxel_for(points: np.ndarray, keep: int) -> float:
    """The voxel size that keeps about ``keep`` points (printprep's voxel filter: one point per occupied voxel)."""
    shifted = points - points.min(axis=0)
    lo, hi = 1e-4, 10.0
    for _ in range(24):
        mid = (lo * hi) ** 0.5
        cells = np.floor(shifted / mid).astype(np.int64)
        side = int(cells.max()) + 1
        occupied = len(np.unique((cells[:, 0] * side + cells[:, 1]) * side + cells[:, 2]))
        lo, hi = (mid, hi) if occupied > keep else (lo, mid)
    return hi


def one(path: Path, extra: list[str]) -> dict:
    import trimesh

    out = Path(tempfile.mkdtemp()) / "part.stl"
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "printprep", "mesh", str(path), "-o", str(out), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    text = proc.stdout.read() if proc.stdout is not None else ""
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    if os.waitstatus_to_exitcode(status) not in (0, 3) or not out.exists():
        raise SystemExit(f"printprep mesh {' '.join(extra)} failed:\n{text}")
    part = trimesh.load(out, force="mesh")
    sample = part.sample(200_000, seed=1) if hasattr(part, "sample") else trimesh.sample.sample_surface(part, 200_000, seed=1)[0]
    d = torus_distance(np.asarray(sample))
    points = next((line.split()[1] for line in text.splitlines() if line.startswith("points")), "?")
    return {"points": points, "faces": len(part.faces), "s": wall, "rss_gb": usage.ru_maxrss / 1024**2,
            "volume": part.volume / (2 * np.pi**2 * R * r**2) - 1, "mean": float(d.mean()), "p99": float(np.percentile(d, 99))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=3_000_000)
    ap.add_argument("--keep", type=int, default=1_000_000)
    ap.add_argument("--noise", type=float, default=0.0002)
    a = ap.parse_args()
    pts = _noisy(torus_points(a.points), a.noise)
    diag = float(np.linalg.norm(np.ptp(pts, axis=0)))
    sigma = a.noise * diag
    voxel = voxel_for(pts, a.keep)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "torus.npy"
        np.save(path, pts)
        print(f"noisy torus, {a.points:,} points, noise sigma {sigma:.4f} mm (0.02% of the {diag:.1f} mm diagonal); "
              f"the scanned points themselves lie at a mean distance of {torus_distance(pts).mean() / sigma:.2f} sigma from the truth")
        print("| how | points meshed | faces | s | peak RSS GB | volume vs the true torus | surface to the truth: mean, p99 (sigma) |")
        print("|---|---|---|---|---|---|---|")
        for label, extra in ((f"whole ({a.points:,})", []), (f"--voxel {voxel:.4f}", ["--voxel", f"{voxel:.6f}"]),
                             (f"--max-points {a.keep}", ["--max-points", str(a.keep)])):
            res = one(path, extra)
            print(f"| {label} | {res['points']} | {res['faces']:,} | {res['s']:.0f} | {res['rss_gb']:.1f} | {res['volume']:+.3%} | "
                  f"{res['mean'] / sigma:.2f}, {res['p99'] / sigma:.2f} |", flush=True)


if __name__ == "__main__":
    main()
