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
