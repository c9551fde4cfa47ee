"""Cleaning before meshing (mca/cleaning.py): stray points, the table, the clutter, a crop box."""

from __future__ import annotations

import numpy as np
import pytest

from printprep.errors import InputError
from printprep.io import read_cloud
from printprep.mca.cleaning import clean_points

from conftest import CLOUDS, invoke, sphere_points


def _scene(seed: int = 0) -> tuple[np.ndarray, slice, slice]:
    """A ball of radius 10 standing on a 100 x 100 table, a box-shaped clutter beside it, and stray points."""
    rng = np.random.default_rng(seed)
    ball = sphere_points(6000, radius=10.0, seed=seed) + [0.0, 0.0, 10.0]
    table = np.column_stack([rng.uniform(-50, 50, (20000, 2)), rng.normal(0, 0.02, 20000)])
    box = rng.uniform([30, 30, 0.5], [40, 40, 8], (1500, 3))
    stray = rng.uniform([-50, -50, 15], [50, 50, 60], (60, 3))
    pts = np.vstack([ball, table, box, stray])
    return pts, slice(0, 6000), slice(6000, 26000)


def test_the_ball_is_what_is_left() -> None:
    pts, ball, _ = _scene()
    kept, report = clean_points(pts, outliers=True, plane=True, cluster=True)
    assert report["before"] == len(pts) and report["after"] == len(kept)
    assert report["plane_removed"] >= 19_500 and report["outliers_removed"] >= 50 and report["clutter_removed"] >= 1400
    on_ball = np.abs(np.linalg.norm(kept - [0, 0, 10], axis=1) - 10) < 0.1
    assert on_ball.mean() > 0.99 and on_ball.sum() > 0.95 * 6000


def test_the_mug_of_the_pcl_tabletop_scene() -> None:
    """PCL's tutorial scene: a stereo scan of a mug on a table in front of a wall (209k points)."""
    pts = read_cloud(CLOUDS / "pcl_table_scene_mug_stereo_textured.pcd").points
    kept, report = clean_points(pts, outliers=True, plane=True, cluster=True)
    assert report["plane"]["points"] > 100_000  # the table
    assert 10_000 < len(kept) < 25_000
    assert (np.ptp(kept, axis=0) < 0.2).all()  # a mug, 15 x 13 x 10 cm, not the wall behind (0.8 m)


def test_crop_keeps_the_box_and_checks_it() -> None:
    pts, _, _ = _scene()
    kept, report = clean_points(pts, box=(-15, -15, 1, 15, 15, 25))
    assert (kept >= [-15, -15, 1]).all() and (kept <= [15, 15, 25]).all() and report["cropped"] == len(pts) - len(kept)
    with pytest.raises(InputError, match="below its maximum"):
        clean_points(pts, box=(1, 1, 1, 0, 0, 0))
    with pytest.raises(InputError, match="six numbers"):
        clean_points(pts, box=(1, 2, 3))


def test_the_cli_says_what_cleaning_removed(runner, tmp_path) -> None:
    pts, _, _ = _scene()
    cloud = tmp_path / "scene.xyz"
    np.savetxt(cloud, pts)
    result = invoke(runner, "mesh", cloud, "-o", tmp_path / "ball.stl", "--clean")
    assert result.exit_code == 0, result.stdout + result.stderr
    line = next(ln for ln in result.stdout.splitlines() if ln.startswith("cleaned"))
    assert "plane removed" in line and "outliers removed" in line and f"{len(pts)} -> " in line
    bad = invoke(runner, "mesh", cloud, "-o", tmp_path / "x.stl", "--crop", "a,b")
    assert bad.exit_code == 4 and "--crop" in bad.stderr
