"""The README's and docs' pictures, made from the bundled data so that they stay true.

    .venv/bin/python scripts/pictures.py          # writes docs/images/*.png (a few minutes)
    .venv/bin/python scripts/pictures.py shell_scans relief_scans   # only these

- kitten-solid.png: the bundled kitten scan (examples/kitten.xyz, 5,210 points) and the solid `run` makes;
- kitten-report.png: the QA report's overhang and wall-thickness pictures of it on a Prusa MK4;
- kitten-alphas.png: `printprep alphas --preview`, the candidates side by side;
- partial-bunny.png: the Open3D bunny (tests/data), whose base was never scanned, carved and sealed;
- shell-bunny.png: the same scan made a 2 mm shell (`--shell 2`), cut in half;
- relief-scans.png: two real scans from one side (PCL's milk carton, CGAL's b9, tests/data) without and with
  `--base`: the solid the cut or carving gives, and the relief with its flat back;
- shell-scans.png: the same two scans made 2 mm shells (`--shell 2`), from the front and from behind;
- repair-beetle.png: the VW beetle (tests/data) as downloaded and as `repair` gives it (rebuilt from a soup);
- view-kitten.png: the page of `printprep view` on the kitten, the paper's median surface with its points, in
  Debian's headless Chromium (scripts/install-browser; skipped without it).
"""

from __future__ import annotations

import io
import os
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from printprep.io import read_cloud  # noqa: E402
from printprep.mca import mesh_cloud  # noqa: E402
from printprep.mesh import Mesh  # noqa: E402
from printprep.report.pictures import picture_mesh, render_views  # noqa: E402

OUT = ROOT / "docs" / "images"
KITTEN = ROOT / "examples" / "kitten.xyz"


def _stack(panels: list[bytes], path: Path, rows: int = 0) -> None:
    images = [plt.imread(io.BytesIO(p)) for p in panels]
    rows = rows or len(images)
    fig, axes = plt.subplots(rows, 1, figsize=(12, 3.4 * rows), dpi=100)
    for ax, img in zip(np.ravel(axes), images, strict=True):
        ax.imshow(img)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def kitten_solid() -> None:
    pts = read_cloud(KITTEN).points * 60.0  # as `run --scale 60`
    fig = plt.figure(figsize=(4, 3.4), dpi=100)
    ax = fig.add_subplot(projection="3d")
    ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=0.3, c=pts[:, 2], cmap="viridis")
    ax.set_axis_off()
    ax.set_title("the scan: 5,210 points", fontsize=10)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    solid = mesh_cloud(pts).mesh
    views = render_views(picture_mesh(solid, 60000), views=("iso", "front", "side"), size_px=(900, 340), title="the solid printprep makes")
    images = [plt.imread(io.BytesIO(buf.getvalue())), plt.imread(io.BytesIO(views))]
    fig, axes = plt.subplots(1, 2, figsize=(13, 3.4), dpi=100, gridspec_kw={"width_ratios": [1, 2.6]})
    for ax, img in zip(axes, images, strict=True):
        ax.imshow(img)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(OUT / "kitten-solid.png")
    plt.close(fig)


def kitten_report() -> None:
    from printprep.pipeline import Job, run_job
    from printprep.profiles import load_profile
    from printprep.report import build_report

    with tempfile.TemporaryDirectory() as tmp:
        result = run_job(Job(input=KITTEN, profile=load_profile("prusa-mk4"), out_dir=Path(tmp), scale=60.0, report=False, export=False))
    _, pngs, _ = build_report(result, pictures=True)
    _stack([pngs["overhang"], pngs["thickness"]], OUT / "kitten-report.png")


def kitten_alphas() -> None:
    from typer.testing import CliRunner

    from printprep.cli import app

    result = CliRunner().invoke(app, ["alphas", str(KITTEN), "--preview", str(OUT / "kitten-alphas.png"), "-q"])
    assert result.exit_code == 0, result.output


def partial_bunny() -> None:
    pts = read_cloud(ROOT / "tests" / "data" / "clouds" / "open3d_bunnyData.pts").points * 1000.0  # metres -> mm
    panels = []
    for seal, title in ((False, "carved from outside: a blob (the base was never scanned)"), (None, "sealed by the minimum cut")):
        mesh: Mesh = mesh_cloud(pts, seal=seal).mesh
        panels.append(render_views(picture_mesh(mesh, 60000), views=("iso", "front", "side"), size_px=(1200, 340), title=title))
    _stack(panels, OUT / "partial-bunny.png")


def shell_bunny() -> None:
    """The same scan made a 2 mm shell (--shell 2), cut in half to show the wall."""
    from printprep.mca.one_view import make_shell

    pts = read_cloud(ROOT / "tests" / "data" / "clouds" / "open3d_bunnyData.pts").points * 1000.0
    shell = make_shell(mesh_cloud(pts), pts, 2.0).mesh
    solid, _ = shell.to_manifold()
    centre = float(np.mean(shell.bounds[:, 0]))
    half = Mesh.from_manifold(solid.trim_by_plane([-1.0, 0.0, 0.0], -centre), "half")
    views = render_views(picture_mesh(half, 60000), views=("iso", "front", "side"), size_px=(1200, 340),
                         title="--shell 2: the scanned surface kept, 2 mm thick behind it (cut in half)")
    (OUT / "shell-bunny.png").write_bytes(views)


def relief_scans() -> None:
    """PCL's milk carton and CGAL's b9, each scanned from one side: the solid alone, then the relief (--base),
    both turned so that the view they were scanned from is up (the "top" picture looks at the scan)."""
    from printprep.mca.one_view import make_relief
    from printprep.mca.tuning import RELIEF_BACK_MM

    panels = []
    for name, factor, what in (("pcl_milk.pcd", 1000.0, "PCL's milk carton"), ("cgal_b9_training.ply", 1.0, "CGAL's b9")):
        pts = read_cloud(ROOT / "tests" / "data" / "clouds" / name).points * factor
        res = mesh_cloud(pts)
        relief = make_relief(res, pts, RELIEF_BACK_MM)
        up = np.array(relief.stats["relief"]["direction"])
        for mesh, title in ((res.mesh, f"{what}, scanned from one side: the solid alone (it buries the scan)"),
                            (relief.mesh, f"{what} with --base: the scan, walls from its rim to a flat back")):
            panels.append(render_views(picture_mesh(_facing_up(mesh, up), 60000), views=("top", "iso", "side"), size_px=(1200, 340), title=title))
    _stack(panels, OUT / "relief-scans.png")


def shell_scans() -> None:
    """The same two scans made 2 mm shells (--shell 2), turned as above: the scanned side, then from behind
    (the shell's inner surface, 2 mm from the scan)."""
    from printprep.mca.one_view import make_shell

    panels = []
    for name, factor, what in (("pcl_milk.pcd", 1000.0, "PCL's milk carton"), ("cgal_b9_training.ply", 1.0, "CGAL's b9")):
        pts = read_cloud(ROOT / "tests" / "data" / "clouds" / name).points * factor
        shell = make_shell(mesh_cloud(pts), pts, 2.0)
        up = np.array(shell.stats["shell"]["relief"]["direction"])
        for side, title in ((1.0, f"{what} with --shell 2: the scanned side"), (-1.0, "the same from behind: the inner surface, 2 mm from the scan")):
            panels.append(render_views(picture_mesh(_facing_up(shell.mesh, side * up), 60000), views=("top", "iso", "side"),
                                       size_px=(1200, 300), title=title))
    _stack(panels, OUT / "shell-scans.png")


def repair_beetle() -> None:
    """The VW beetle (tests/data): open pieces that cross, rebuilt from a soup by `repair`, its open side capped on
    the rim's own vertices."""
    from printprep.io import read_mesh
    from printprep.repair import repair

    mesh, _ = read_mesh(ROOT / "tests" / "data" / "meshes" / "c3d_beetle.obj")
    fixed, rep = repair(mesh)
    before = (f"as downloaded: open pieces, {rep.before.count('boundary_edges')} boundary edges, "
              f"{rep.before.count('self_intersections')} faces crossing others")
    after = f"repaired: the region its faces wind around, the open side capped on its rim; printable {'yes' if rep.after.printable else 'no'}"
    panels = [render_views(m, views=("iso", "front", "side", "top"), size_px=(1200, 340), title=title)
              for m, title in ((mesh, before), (fixed, after))]
    _stack(panels, OUT / "repair-beetle.png")


def _facing_up(mesh: Mesh, up: np.ndarray) -> Mesh:
    """``mesh`` turned so that the unit direction ``up`` is +z (Rodrigues' rotation)."""
    axis = np.cross(up, [0.0, 0.0, 1.0])
    angle = np.arctan2(np.linalg.norm(axis), up[2])
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]]) / max(np.linalg.norm(axis), 1e-12)
    turn = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
    return Mesh(mesh.vertices @ turn.T, mesh.faces, mesh.name)


def _until(driver: object, script: str, timeout: float = 120) -> None:
    import time

    end = time.time() + timeout
    while not driver.execute_script(script):  # type: ignore[attr-defined]
        if time.time() > end:
            raise SystemExit(f"view-kitten.png: the page did not get there: {script}")
        time.sleep(0.2)


def view_kitten() -> None:
    import shutil
    import threading
    import time

    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    from printprep.view import Explorer, make_server

    if not (shutil.which("chromium") and shutil.which("chromedriver")):
        print("view-kitten.png: skipped (no chromium; scripts/install-browser)")
        return
    os.chdir(ROOT)  # the page shows the command as a user in the project's folder would type it (nothing is written)
    explorer = Explorer(KITTEN.relative_to(ROOT), Path("kitten.stl"))
    server = make_server(explorer)
    explorer.start()
    threading.Thread(target=server.serve_forever, daemon=True).start()
    options = webdriver.ChromeOptions()
    for flag in ("--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--disable-background-networking", "--window-size=1400,840"):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=options)
    try:
        driver.get(f"http://127.0.0.1:{server.server_address[1]}/")
        shown = "return window.printprepPage && window.printprepPage.shownJob !== null && window.printprepPage.shownJob === window.printprepPage.wantedJob"
        _until(driver, shown)
        driver.execute_script("document.querySelector('input[value=paper]').click();")
        time.sleep(0.5)
        driver.execute_script("[...document.querySelectorAll('#marks button')].find(b => b.textContent === 'median').click();"
                              "document.getElementById('points').click();")
        time.sleep(0.5)
        _until(driver, shown + " && document.getElementById('f-alpha').textContent.startsWith('median')")
        driver.save_screenshot(str(OUT / "view-kitten.png"))
    finally:
        driver.quit()
        server.shutdown()
        explorer.close()


def main() -> None:
    os.environ.setdefault("PRINTPREP_DELAUNAY", "qhull")
    OUT.mkdir(parents=True, exist_ok=True)
    makers = (kitten_solid, kitten_report, kitten_alphas, partial_bunny, shell_bunny, relief_scans, shell_scans, repair_beetle, view_kitten)
    wanted = sys.argv[1:]  # names of the makers to run; all when none
    for make in makers:
        if wanted and make.__name__ not in wanted:
            continue
        make()
        print(f"made {make.__name__}")


if __name__ == "__main__":
    main()
