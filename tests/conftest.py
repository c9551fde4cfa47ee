"""Shared fixtures: the real files in tests/data, synthetic clouds built in code, a CLI runner."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import trimesh
from typer.testing import CliRunner

from printprep.cli import app
from printprep.io import read_mesh
from printprep.mca import delaunay

DATA = Path(__file__).parent / "data"
CLOUDS = DATA / "clouds"
MESHES = DATA / "meshes"
EXAMPLE = Path(__file__).parent.parent / "examples" / "kitten.xyz"
# the hole fills the repair ladder tried before it let a plain fill cross the surface (repair.HOLE_VARIANTS):
# refusing crossings, then refined (new vertices); the zipper bunny's refined fill leaves folds
REFINED_FILL = ({"selfintersection": True, "refinehole": False}, {"selfintersection": False, "refinehole": True})


@pytest.fixture(autouse=True)
def qhull_by_default(monkeypatch: pytest.MonkeyPatch) -> None:
    """The suite meshes with the Delaunay a user gets: HXT (Gmsh) where Gmsh loads, else Qhull, never the
    optional TetGen; PRINTPREP_TEST_DELAUNAY=qhull or tetgen runs it on that program instead. Tests of the
    choice itself set PRINTPREP_DELAUNAY (test_delaunay_engines.py)."""
    default = "hxt" if delaunay._gmsh_missing() is None else "qhull"
    monkeypatch.setenv("PRINTPREP_DELAUNAY", os.environ.get("PRINTPREP_TEST_DELAUNAY", default))


@pytest.fixture
def runner() -> CliRunner:
    return CliRunner()


def invoke(runner: CliRunner, *args: str):
    return runner.invoke(app, [str(a) for a in args])


def surface_sample(mesh_name: str, n: int, *, seed: int = 1, noise: float = 0.0) -> tuple[np.ndarray, trimesh.Trimesh]:
    """(points, ground-truth trimesh) sampled uniformly from a real closed mesh, with optional Gaussian noise
    (sigma as a share of the bounding-box diagonal)."""
    mesh, _ = read_mesh(MESHES / mesh_name)
    tm = mesh.to_trimesh()
    pts, _ = trimesh.sample.sample_surface(tm, n, seed=seed)
    if noise:
        pts = pts + np.random.default_rng(seed + 1).normal(scale=noise * tm.scale, size=pts.shape)
    return pts, tm


@pytest.fixture(scope="session")
def spot_20k() -> tuple[np.ndarray, trimesh.Trimesh]:
    return surface_sample("c3d_spot.obj", 20_000)


def sphere_points(n: int = 2000, radius: float = 10.0, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 3))
    return radius * v / np.linalg.norm(v, axis=1, keepdims=True)
