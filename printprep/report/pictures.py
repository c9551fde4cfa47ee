"""Pictures of a part: orthographic views drawn with matplotlib, the printer's bed outline under it.

mplot3d is far too slow for tens of thousands of faces, so the views are projected
here (rotate, cull back faces, sort by depth) and drawn as one 2D PolyCollection
per view. Only the picture's copy of a large mesh is decimated (PyMeshLab vertex
clustering, or quadric edge collapse when the copy must stay closed), so a 1M-face
part renders in a few seconds.
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np

from printprep import backend
from printprep.errors import BackendError
from printprep.mesh import Mesh, face_normals

__all__ = ["render_views", "render_figures", "picture_mesh", "VIEWS", "FIGURE_PX", "THUMB_PX"]

MAX_PICTURE_FACES = 40_000
SIMPLIFY_SHARE, SIMPLIFY_PASSES = 2.5e-4, 2  # the analysis copy of a closed mesh moves < 5e-4 of the diagonal
DPI = 100
SPLIT_FACES = 5_000  # a picture mesh of more faces draws half of the figures in a child, on the other core
FIGURE_PX = (1400, 380)
THUMB_PX = (240, 200)


def _view(azimuth: float, elevation: float) -> np.ndarray:
    """Rows: screen x, screen y, towards the viewer."""
    a, e = np.radians(azimuth), np.radians(elevation)
    towards = np.array([np.cos(e) * np.sin(a), -np.cos(e) * np.cos(a), np.sin(e)])
    right = np.array([np.cos(a), np.sin(a), 0.0])
    up = np.cross(towards, right)
    return np.array([right, up, towards])


VIEWS = {
    "iso": _view(-35, 30),
    "front": _view(0, 0),
    "side": _view(90, 0),
    "top": _view(0, 90),
}


def _decimate(v: np.ndarray, f: np.ndarray, target: int, keep_topology: bool) -> tuple[np.ndarray, np.ndarray]:
    import pymeshlab

    mesh = Mesh(v, f)
    ms = mesh.to_meshset()
    if keep_topology:  # quadric edge collapse: slower (8 s for 490k -> 50k faces), keeps the solid closed
        ms.meshing_decimation_quadric_edge_collapse(targetfacenum=int(target), preservetopology=True, autoclean=True)
    else:  # vertex clustering for pictures: 0.5 s for 1M faces; a grid cell gives about 2 area / cell^2 faces
        cell = np.sqrt(2.0 * mesh.area / max(target, 1))
        ms.meshing_decimation_clustering(threshold=pymeshlab.PercentageValue(100.0 * cell / max(mesh.diagonal, 1e-300)))
    m = ms.current_mesh()
    return m.vertex_matrix(), m.face_matrix()


def _simplified(mesh: Mesh, max_faces: int, solid: Any = None) -> Mesh:
    """A closed mesh simplified by manifold3d, SIMPLIFY_PASSES passes within SIMPLIFY_SHARE of its
    diagonal each (0.4 s for 495k -> 32k faces, against 10 s for PyMeshLab's quadric collapse to 50k),
    or the mesh itself when manifold3d does not take it as a closed manifold. One pass does not
    converge (495k -> 59k faces, a second pass -> 32k), hence the passes."""
    if solid is None:
        if not backend.coordinates_in_range(mesh):
            return mesh  # coordinates manifold3d must not see (validation says so)
        solid, _ = mesh.to_manifold()
    man = solid
    if man is None or man.volume() <= 0:
        return mesh
    for _ in range(SIMPLIFY_PASSES):
        man = man.simplify(SIMPLIFY_SHARE * mesh.diagonal)
        if man.num_tri() <= max_faces:
            break
    return Mesh.from_manifold(man, mesh.name)


def picture_mesh(mesh: Mesh, max_faces: int = MAX_PICTURE_FACES, *, keep_topology: bool = False, solid: Any = None) -> Mesh:
    """The mesh itself, or a decimated copy (for drawing, or analyses at print resolution)
    when it has more than ``max_faces`` faces (``solid``: the mesh as a manifold3d.Manifold,
    when already built)."""
    if len(mesh.faces) <= max_faces:
        return mesh
    if keep_topology:
        mesh = _simplified(mesh, max_faces, solid)
        if len(mesh.faces) <= max_faces:
            return mesh
    try:
        v, f = backend.isolated("decimation", _decimate, mesh.vertices, mesh.faces, max_faces, keep_topology)
        return Mesh(v, f, mesh.name)
    except Exception:  # noqa: BLE001 - a picture must not fail the job: draw a face subset instead
        keep = np.random.default_rng(0).choice(len(mesh.faces), max_faces, replace=False)
        return Mesh(mesh.vertices, mesh.faces[keep], mesh.name)


def _bed_outline(profile: Any, origin_shift: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    area = np.asarray(profile.printable_area_mm, float) - origin_shift
    excl = [np.asarray(e, float) - origin_shift for e in profile.excluded_areas_mm]
    return area, excl


def render_views(
    mesh: Mesh,
    *,
    profile: Any = None,
    face_values: np.ndarray | None = None,
    cmap: str = "viridis",
    vmin: float | None = None,
    vmax: float | None = None,
    label: str = "",
    views: tuple[str, ...] = ("iso", "front", "side", "top"),
    size_px: tuple[int, int] = FIGURE_PX,
    title: str = "",
) -> bytes:
    """A PNG with one panel per view; faces shaded, or coloured by ``face_values`` (m,)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    fig, axes = plt.subplots(1, len(views), figsize=(size_px[0] / DPI, size_px[1] / DPI), dpi=DPI)
    axes = np.atleast_1d(axes)
    normals = face_normals(mesh.vertices, mesh.faces)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    unit = np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)
    colormap = plt.get_cmap(cmap)
    if face_values is not None:
        vals = np.asarray(face_values, float)
        lo = np.nanmin(vals) if vmin is None else vmin
        hi = np.nanmax(vals) if vmax is None else vmax
        norm = matplotlib.colors.Normalize(vmin=lo, vmax=hi if hi > lo else lo + 1)
        base = colormap(norm(np.nan_to_num(vals, nan=lo)))[:, :3]
    else:
        base = np.tile(np.array([0.55, 0.66, 0.80]), (len(mesh.faces), 1))
    shift = profile.bed_centre if profile is not None and profile.origin == "center" else np.zeros(2)
    for ax, name in zip(axes, views, strict=True):
        r = VIEWS[name]
        pv = mesh.vertices @ r.T
        facing = unit @ r[2]
        keep = facing > 0
        tri = pv[mesh.faces[keep]]
        order = np.argsort(tri[:, :, 2].mean(axis=1))
        shade = (0.35 + 0.65 * np.clip(facing[keep], 0, 1))[:, None]
        colours = np.clip(base[keep] * shade, 0, 1)[order]
        if profile is not None:
            area, excl = _bed_outline(profile, shift)
            ring = np.column_stack([area, np.zeros(len(area))]) @ r.T
            ax.fill(ring[:, 0], ring[:, 1], color="#eeeeee", zorder=0, lw=0)
            ax.plot(np.append(ring[:, 0], ring[0, 0]), np.append(ring[:, 1], ring[0, 1]), color="#888888", lw=0.8, zorder=1)
            for ex in excl:
                er = np.column_stack([ex, np.zeros(len(ex))]) @ r.T
                ax.fill(er[:, 0], er[:, 1], color="#f4b0b0", zorder=1, lw=0)
        ax.add_collection(PolyCollection(tri[order][:, :, :2], facecolors=colours, edgecolors="none", zorder=2, antialiased=False),
                          autolim=False)  # the limits are set below: measuring the collection's extent took 0.23 s a figure
        # frame the part (the bed is context): its projected extent plus a margin
        lo, hi = pv[:, :2].min(axis=0), pv[:, :2].max(axis=0)
        pad = 0.25 * max(float((hi - lo).max()), 1e-9)
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=9)
        ax.axis("off")
    if face_values is not None:
        sm = plt.cm.ScalarMappable(norm=norm, cmap=colormap)
        fig.colorbar(sm, ax=list(axes), fraction=0.015, pad=0.01, label=label)
    if title:
        fig.suptitle(title, fontsize=10)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    plt.close(fig)
    return buf.getvalue()


def render_figures(mesh: Mesh, profile: Any, figures: dict[str, dict[str, Any]]) -> dict[str, bytes]:
    """Each figure (name -> ``render_views``' options) as a PNG. Drawing is bound by the processor, not by memory:
    above SPLIT_FACES faces the second half of the figures is drawn in a forked child while this process draws
    the first (a 40k-face picture mesh, four figures: 2.1-2.6 -> 1.3-1.6 s). Where the child fails, this process draws
    its figures too: a picture must not fail the job."""
    names = list(figures)
    later = names[(len(names) + 1) // 2 :] if len(mesh.faces) > SPLIT_FACES and len(names) > 1 else []
    pending = None
    if later:
        try:
            pending = backend.Pending("drawing the pictures", _draw, mesh, profile, {k: figures[k] for k in later}, library="matplotlib")
        except OSError:  # no fork (out of processes): all here
            later = []
    out = _draw(mesh, profile, {k: figures[k] for k in names if k not in later})
    if pending is not None:
        try:
            out.update(pending.result())
        except BackendError:
            out.update(_draw(mesh, profile, {k: figures[k] for k in later}))
    return {k: out[k] for k in names}


def _draw(mesh: Mesh, profile: Any, figures: dict[str, dict[str, Any]]) -> dict[str, bytes]:
    return {name: render_views(mesh, profile=profile, **options) for name, options in figures.items()}
