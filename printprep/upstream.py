"""Calls into third-party libraries whose behaviour differs between the releases printprep supports.

This is the one place an upstream change lands. Each function here gives the same answer on
every supported release (pyproject.toml's ranges; the lock file holds the set the suite passed
with), and says which releases behave how:

- manifold3d 3.x returns an empty ``Manifold`` whose ``status()`` names the problem when the
  input is not a closed 2-manifold; 4.x raises ``ManifoldError`` (whose ``code`` is the same
  ``Error`` member) from the constructor instead. ``str()`` of a status is ``"Error.NoError"``
  on 3.x and ``"No error"`` on 4.x; the member's ``name`` is ``"NoError"`` on both, and the
  names are what printprep reports.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["manifold_solid", "status_name", "NO_ERROR"]

NO_ERROR = "NoError"  # manifold3d's Error member of a valid solid, as printprep reports it


def status_name(status: Any) -> str:
    """A manifold3d ``Error`` member as its stable name (``"NoError"``, ``"NotManifold"``, ...)."""
    name = getattr(status, "name", None)
    return name if isinstance(name, str) else str(status).split(".")[-1]


def manifold_solid(vertices: np.ndarray, faces: np.ndarray) -> tuple[Any, str]:
    """(``manifold3d.Manifold`` or None, status name) of a triangle mesh.

    The Manifold is given only when the status is ``NoError``; a mesh manifold3d refuses is
    ``(None, name)`` whether the release raised or returned an empty solid with a status.
    """
    import manifold3d

    mesh = manifold3d.Mesh(
        vert_properties=np.ascontiguousarray(vertices, dtype=np.float32),
        tri_verts=np.ascontiguousarray(faces, dtype=np.uint32),
    )
    error = getattr(manifold3d, "ManifoldError", None)
    try:
        man = manifold3d.Manifold(mesh)
    except Exception as exc:  # manifold3d 4.x raises; anything else is not ours to hide
        if error is None or not isinstance(exc, error):
            raise
        return None, status_name(getattr(exc, "code", "NotManifold"))
    name = status_name(man.status())
    return (man, name) if name == NO_ERROR else (None, name)
