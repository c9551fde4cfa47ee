"""Every PyMeshLab call (and libigl's CGAL arrangement) lives here, each run in a forked child process.

PyMeshLab filters can take the whole process down on unexpected input (its alpha
wrap segfaults on a mesh with no faces). A child that dies becomes a BackendError
naming the step, so the CLI survives, reports it and exits 5; inputs are checked
before any native call. Filter names are kept in this one module because PyMeshLab
renamed them in bulk once (the project pins its version in pyproject.toml).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import pickle
import signal
import threading
import traceback
from collections.abc import Callable
from typing import Any

import numpy as np

from printprep.errors import BackendError, InputError
from printprep.mesh import Mesh

__all__ = ["Pending", "isolated", "check_geometry", "checks", "start_checks", "coordinates_in_range", "pymeshlab_repair", "alpha_wrap", "arrangement", "COORDINATE_LIMIT", "FILTERS"]

WORKERS = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
COORDINATE_LIMIT = 1e15  # |coordinate| above which native code is not given a mesh (overflow)


def coordinates_in_range(mesh: Mesh) -> bool:
    """Whether native geometry code (PyMeshLab, manifold3d) may be given this mesh's coordinates."""
    return bool(np.isfinite(mesh.vertices).all() and np.abs(mesh.vertices).max(initial=0.0) <= COORDINATE_LIMIT)


def check_geometry(mesh: Mesh, step: str) -> None:
    """An InputError naming ``step`` for a mesh native geometry code must not be given: no faces, or coordinates out of range."""
    if len(mesh.faces) == 0:
        raise InputError(f"{step}: the mesh has no faces")
    if not coordinates_in_range(mesh):
        raise InputError(
            f"{step}: coordinates reach {np.abs(mesh.vertices).max():.3g}, beyond what geometry libraries handle "
            f"safely (|x| <= {COORDINATE_LIMIT:g}); check the file's units"
        )


def _child(conn: Any, func: Callable[..., Any], args: tuple[Any, ...], parent_end: Any) -> None:
    import faulthandler

    faulthandler.disable()  # a crash here is reported by the parent, not dumped to the terminal
    # The fork copied the parent's end of the pipe too: closed here, a parent that died (a batch worker killed)
    # makes the answer fail at once (EPIPE) instead of blocking for ever on a full pipe (HXT's tetrahedra, MBs).
    parent_end.close()
    result: tuple[Any, ...]
    try:
        result = ("ok", func(*args))
    except BaseException as exc:  # report everything to the parent
        result = ("error", f"{type(exc).__name__}: {exc}", traceback.format_exc())
    try:
        conn.send_bytes(pickle.dumps(result))
    finally:
        conn.close()
        os._exit(0)


def _preload(library: str) -> None:
    """Import the child's library here, once, so that every forked child inherits it instead of importing it
    again (PyMeshLab: 0.2 s a child; a repair forks dozens). Only from the main thread: PyMeshLab imported
    first in another thread corrupted the heap at exit (pipeline._later_imports); there it stays the child's."""
    if threading.current_thread() is not threading.main_thread():
        return
    if library == "PyMeshLab":
        import pymeshlab  # noqa: F401
    elif library == "libigl":
        from igl.copyleft import cgal  # noqa: F401
    elif library == "Gmsh":
        import gmsh  # noqa: F401
    elif library == "matplotlib":
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot  # noqa: F401


def die_with_parent() -> None:
    """Linux: this process gets SIGKILL when its parent ends, however it ends (no orphan goes on working)."""
    import ctypes

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


class Pending:
    """A call running in a forked child; ``result()`` waits for it."""

    def __init__(self, step: str, func: Callable[..., Any], *args: Any, library: str = "PyMeshLab") -> None:
        _preload(library)
        ctx = mp.get_context("fork")
        self.step, self.library = step, library
        self._conn, child = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=_child, args=(child, func, args, self._conn), daemon=True)
        self._proc.start()
        child.close()

    def result(self) -> Any:
        """The call's value; a crash or an exception in the child is a BackendError."""
        proc = self._proc
        try:
            data = self._conn.recv_bytes()
        except EOFError:
            data = None
        except KeyboardInterrupt:
            proc.kill()
            proc.join()
            raise
        finally:
            self._conn.close()
        proc.join()
        if data is None:
            code = proc.exitcode
            how = f"signal {signal.Signals(-code).name}" if code is not None and code < 0 else f"exit code {code}"
            raise BackendError(f"{self.step} crashed inside {self.library} ({how}); the input files are untouched")
        result = pickle.loads(data)
        if result[0] != "ok":
            raise BackendError(f"{self.step} failed in {self.library}: {result[1]}")
        return result[1]

    def ready(self, timeout: float = 0.0) -> bool:
        """Whether the child has answered (waiting up to ``timeout`` s): ``result()`` would not wait."""
        return self._conn.closed or bool(self._conn.poll(timeout))

    def cancel(self) -> None:
        """Stop the child if it still runs: its result is no longer wanted."""
        if self._proc.is_alive():
            self._proc.kill()
        self._proc.join()
        self._conn.close()


def isolated(step: str, func: Callable[..., Any], *args: Any, library: str = "PyMeshLab") -> Any:
    """Run ``func(*args)`` in a forked child; a crash or an exception is a BackendError."""
    return Pending(step, func, *args, library=library).result()


# -- the calls (each runs in the child) ---------------------------------------
def _checks(v: np.ndarray, f: np.ndarray, self_intersections: bool) -> tuple[int, np.ndarray | None]:
    """PyMeshLab's count of non-manifold (pinched) vertices and, optionally, its
    self-intersecting faces (one MeshSet). The selection filter counts the same vertices as
    get_topological_measures (22 test meshes) in half the time: the other measures are
    computed in-process by validation."""
    ms = Mesh(v, f).to_meshset()
    ms.compute_selection_by_non_manifold_per_vertex()
    pinched = int(ms.current_mesh().selected_vertex_number())
    if not self_intersections:
        return pinched, None
    ms.set_selection_none()
    ms.compute_selection_by_self_intersections_per_face()
    return pinched, np.asarray(ms.current_mesh().face_selection_array(), dtype=bool)


def start_checks(mesh: Mesh, *, self_intersections: bool = True) -> Pending:
    """Pinched vertices and the self-intersecting faces, started in one child process
    (one fork) while the caller goes on; ``.result()`` gives (pinched vertices, faces or None)."""
    check_geometry(mesh, "validation")
    return Pending("validation", _checks, mesh.vertices, mesh.faces, self_intersections)


def checks(mesh: Mesh, *, self_intersections: bool = True) -> tuple[int, np.ndarray | None]:
    """``start_checks`` and wait."""
    return start_checks(mesh, self_intersections=self_intersections).result()  # type: ignore[no-any-return]


def _repair(v: np.ndarray, f: np.ndarray, steps: list[tuple[str, dict[str, Any]]]) -> tuple[np.ndarray, np.ndarray]:
    import pymeshlab

    ms = Mesh(v, f).to_meshset()
    for name, params in steps:
        params = {
            k: (pymeshlab.PureValue(val[1]) if isinstance(val, tuple) and val[0] == "abs" else val) for k, val in params.items()
        }
        getattr(ms, name)(**params)
    m = ms.current_mesh()
    return m.vertex_matrix(), m.face_matrix()


def pymeshlab_repair(mesh: Mesh, steps: list[tuple[str, dict[str, Any]]], step: str) -> Mesh:
    """Apply PyMeshLab filters in order; lengths given as ("abs", value) are absolute."""
    check_geometry(mesh, step)
    v, f = isolated(step, _repair, mesh.vertices, mesh.faces, steps)
    return Mesh(v, f, mesh.name)


FILTERS = {
    "merge_close": "meshing_merge_close_vertices",
    "remove_duplicate_faces": "meshing_remove_duplicate_faces",
    "remove_duplicate_vertices": "meshing_remove_duplicate_vertices",
    "remove_null_faces": "meshing_remove_null_faces",
    "remove_unreferenced": "meshing_remove_unreferenced_vertices",
    "repair_nm_edges": "meshing_repair_non_manifold_edges",
    "repair_nm_vertices": "meshing_repair_non_manifold_vertices",
    "close_holes": "meshing_close_holes",
    "orient": "meshing_re_orient_faces_coherently",
    "alpha_wrap": "generate_alpha_wrap",
    "select_self_intersections": "compute_selection_by_self_intersections_per_face",
    "dilate_selection": "apply_selection_dilatation",
    "remove_selected_faces": "meshing_remove_selected_faces",
}


def _wrap(v: np.ndarray, f: np.ndarray, alpha: float, offset: float) -> tuple[np.ndarray, np.ndarray]:
    import pymeshlab

    ms = Mesh(v, f).to_meshset()
    ms.generate_alpha_wrap(alpha=pymeshlab.PureValue(alpha), offset=pymeshlab.PureValue(offset))
    m = ms.current_mesh()
    return m.vertex_matrix(), m.face_matrix()


def alpha_wrap(mesh: Mesh, *, alpha: float, offset: float) -> Mesh:
    """CGAL's alpha wrap through PyMeshLab: watertight by construction (absolute lengths)."""
    check_geometry(mesh, "alpha wrap")
    v, f = isolated("alpha wrap", _wrap, mesh.vertices, mesh.faces, alpha, offset)
    return Mesh(v, f, mesh.name)


def _arrangement(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, np.ndarray, int]:
    from igl.copyleft import cgal

    # Only the faces that cross and the ring round them are remeshed (CGAL remeshing every face of a 51k-face
    # part with 460 crossing took 1.1-1.5 s): the rest keep their vertices, the same arrangement face for face
    # (checked on the six self-intersecting files of tests/data/meshes and a generated 51k-face part).
    _, first, index = np.unique(v, axis=0, return_index=True, return_inverse=True)  # exact duplicates merged, as stitching does
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first)] = np.arange(len(first))
    v, f = v[np.sort(first)], rank[index.ravel()][f]  # in the input's order
    pairs = cgal.remesh_self_intersections(v, f, detect_only=True)[2]
    near = np.zeros(len(v), dtype=bool)
    near[f[np.unique(pairs.ravel())].ravel()] = True
    crossing = np.nonzero(near[f].any(axis=1))[0]
    rest = np.setdiff1d(np.arange(len(f)), crossing)
    used, local = np.unique(f[crossing].ravel(), return_inverse=True)
    if len(crossing):
        sv, sf, pairs, sbirth, unique = cgal.remesh_self_intersections(v[used], local.reshape(-1, 3), stitch_all=False)
    if len(crossing) == 0 or not np.array_equal(sv[: len(used)], v[used]):  # (libigl gives the input vertices first)
        vv, ff, pairs, birth, unique = cgal.remesh_self_intersections(v, f, stitch_all=True)
        ff = unique[ff]
    else:
        whole = np.concatenate([used, len(v) + np.arange(len(sv) - len(used))])  # each remeshed vertex in the whole
        vv = np.vstack([v, sv[len(used):]])
        ff = np.vstack([f[rest], whole[unique[sf]]])
        birth = np.concatenate([rest, crossing[sbirth]])
        order = np.argsort(birth, kind="stable")
        ff, birth = ff[order], birth[order]
    keep = (ff[:, 0] != ff[:, 1]) & (ff[:, 1] != ff[:, 2]) & (ff[:, 0] != ff[:, 2])
    ff, birth = ff[keep], birth[keep]
    used, inverse = np.unique(ff.ravel(), return_inverse=True)
    vv, ff = vv[used], inverse.reshape(-1, 3)
    n_cells, cells = cgal.extract_cells(vv, ff)
    return vv, ff, birth, int(n_cells), cells, int(len(pairs))


def _exact_crossings(v: np.ndarray, f: np.ndarray) -> int:
    from igl.copyleft import cgal

    return int(len(cgal.remesh_self_intersections(v, f, detect_only=True)[2]))


def exact_crossings(mesh: Mesh) -> int:
    """Pairs of faces that cross or touch away from their shared vertices, by CGAL's exact predicates
    (libigl, in a child)."""
    check_geometry(mesh, "exact self-intersection test")
    return isolated("exact self-intersection test", _exact_crossings, mesh.vertices, mesh.faces, library="libigl")  # type: ignore[no-any-return]


def arrangement(mesh: Mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, np.ndarray, int]:
    """The mesh's arrangement (libigl on CGAL's exact kernel, in a child): every pair of crossing faces
    split along their intersection, coincident vertices merged, and the cells of space the faces bound.
    Returns (vertices (n, 3), faces (m, 3), birth (m,) the input face each came from, number of cells,
    cells (m, 2) the cell on the positive and on the negative side of each face (0 = the outside),
    crossing face pairs)."""
    return start_arrangement(mesh).result()  # type: ignore[no-any-return]


def start_arrangement(mesh: Mesh) -> Pending:
    """``arrangement`` started in its child while the caller goes on; ``.result()`` gives its value."""
    check_geometry(mesh, "arrangement")
    return Pending("arrangement", _arrangement, mesh.vertices, mesh.faces, library="libigl")
