"""printprep: from a 3D scan to a part that prints.

Data flow: ``read_cloud`` -> ``mca.mesh_cloud`` -> ``repair`` -> ``validate`` ->
``export`` (per printer profile) -> report.
"""

from __future__ import annotations

__version__ = "0.1.0"

from printprep.errors import BackendError, InputError, NotPrintable, PrintprepError
from printprep.io import Cloud, read_cloud, read_mesh, write_mesh
from printprep.mesh import Mesh

__all__ = [
    "__version__",
    "no_huge_pages",
    "BackendError",
    "Cloud",
    "InputError",
    "Mesh",
    "NotPrintable",
    "PrintprepError",
    "library_versions",
    "read_cloud",
    "read_mesh",
    "write_mesh",
]


def no_huge_pages() -> None:
    """Stop NumPy asking the kernel for transparent huge pages for large arrays (the CLI does this
    at start; NUMPY_MADVISE_HUGEPAGE=1 keeps NumPy's default). On this project's machine the
    first touch of those pages made the MCA after TetGen 1.25x slower (270k points: 6.4 s against
    5.2 s) and changed nothing after Qhull, whose own allocations leave memory to reuse."""
    import os

    import numpy as np

    if "NUMPY_MADVISE_HUGEPAGE" in os.environ:
        return
    core = getattr(np, "_core", None) or getattr(np, "core", None)
    setter = getattr(getattr(core, "multiarray", None), "_set_madvise_hugepage", None)
    if setter is not None:  # a private NumPy switch (1.x and 2.x); without it nothing changes
        setter(False)


def library_versions() -> dict[str, str]:
    """Versions of printprep and of the geometry libraries it found."""
    from importlib import metadata

    out = {"printprep": __version__}
    for name in ("numpy", "scipy", "trimesh", "manifold3d", "pymeshlab", "typer", "matplotlib"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out
