"""printprep: from a 3D scan to a part that prints.

Data flow: ``read_cloud`` -> (``mca.smoothing``) -> ``mca.mesh_cloud`` -> ``simplify`` -> ``repair`` ->
``validate`` -> ``export`` (per printer profile) -> report.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("printprep")  # pyproject.toml's, the one place it is written
except PackageNotFoundError:  # a source tree that was never installed
    __version__ = "unknown"

from printprep.errors import BackendError, InputError, NotPrintable, PrintprepError
from printprep.io import Cloud, read_cloud, read_mesh, write_mesh
from printprep.mesh import Mesh

__all__ = [
    "__version__",
    "keep_freed_memory",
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


M_TRIM_THRESHOLD, M_MMAP_MAX = -1, -4  # glibc's mallopt parameters (malloc.h)


def keep_freed_memory() -> bool:
    """Let glibc's malloc serve every block from its heap and keep what is freed there for reuse
    (the CLI does this at start); returns whether it was applied.

    By default glibc maps each block over 32 MB on its own and returns it to the kernel when
    freed, so the MCA's many arrays of a few tens of MB (one number or four per tetrahedron)
    are faulted in afresh, page by page, every time one is made. Kept in the heap they are
    reused: at 270k points 440k page faults -> 270k, the MCA after the Delaunay step 4.6 ->
    4.2 s, the Delaunay step unchanged, peak memory 1.0 -> 1.15 GB (``benchmarks/README.md``).
    Only on glibc, and not when the user tuned malloc through its environment variables."""
    import ctypes
    import os
    import platform

    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    if any(k.startswith("MALLOC_") or k == "GLIBC_TUNABLES" for k in os.environ):
        return False
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return False
    # never map blocks apart; give memory back only when over 2 GB is free at the heap's top
    return bool(libc.mallopt(M_MMAP_MAX, 0)) and bool(libc.mallopt(M_TRIM_THRESHOLD, 2**31 - 1))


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
