"""`printprep view`: how long the page waits for the server while a large cloud is triangulated and meshed.

The server answers from its own threads; the geometry runs in the explorer's child process. This polls
/api/state every 50 ms from the start until the first mesh (auto) is done, on a torus sampled with --points
points (major radius 40 mm, minor 14 mm), and prints how long the first mesh took and the answers' latency.

    .venv/bin/python benchmarks/view.py --points 270000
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=270_000)
    a = ap.parse_args()
    import pymeshlab  # noqa: F401  - as the command does, before any thread

    from printprep.view import Explorer, make_server

    rng = np.random.default_rng(0)
    u, v = rng.uniform(0, 2 * np.pi, a.points), rng.uniform(0, 2 * np.pi, a.points)
    pts = np.c_[(40 + 14 * np.cos(v)) * np.cos(u), (40 + 14 * np.cos(v)) * np.sin(u), 14 * np.sin(v)]
    with tempfile.TemporaryDirectory() as tmp:
        cloud = Path(tmp) / "torus.xyz"
        np.savetxt(cloud, pts, fmt="%.5f")
        explorer = Explorer(cloud, Path(tmp) / "torus.stl")
        server = make_server(explorer)
        threading.Thread(target=server.serve_forever, daemon=True).start()
        t0 = time.perf_counter()
        explorer.start()
        port, latency = server.server_address[1], []
        while True:
            t = time.perf_counter()
            conn = http.client.HTTPConnection("127.0.0.1", port)
            conn.request("GET", "/api/state")
            state = json.loads(conn.getresponse().read())
            latency.append(time.perf_counter() - t)
            if state["error"]:
                raise SystemExit(state["error"])
            if state["latest"] and state["latest"]["state"] == "done":
                break
            time.sleep(0.05)
        first = time.perf_counter() - t0
        faces = state["latest"]["figures"]["faces"]
        server.shutdown()
        explorer.close()
    ms = 1000 * np.asarray(latency)
    print(f"{a.points} points: first mesh (auto, {faces} faces) in {first:.1f} s; /api/state answered {len(ms)} times meanwhile: "
          f"median {np.median(ms):.1f} ms, p99 {np.percentile(ms, 99):.1f} ms, max {ms.max():.0f} ms")


if __name__ == "__main__":
    main()
