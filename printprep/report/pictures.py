"""Pictures of a part: orthographic views drawn with matplotlib, the printer's bed outline under it.

mplot3d is far too slow for tens of thousands of faces, so the views are projected
here (rotate, cull back faces, sort by depth) and drawn as one 2D PolyCollection
per view, once for all the figures (``_Drawing``). Only the picture's copy of a large
mesh is decimated (PyMeshLab vertex clustering, or quadric edge collapse when the copy
must stay closed), so a 1M-face part renders in a few seconds.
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
SPLIT_FACES = 5_000  # a picture mesh of more faces is drawn and coloured on both cores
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
    options: dict[str, Any] = {"face_values": face_values, "cmap": cmap, "vmin": vmin, "vmax": vmax, "label": label, "title": title}
    return _Drawing(mesh, profile, views, size_px, bar_place=False).figure(**options)


class _Drawing:
    """The views of one mesh, each projected and drawn once as an image of face numbers, from which every figure
    is coloured. A figure's panels are then images, not 20k-polygon collections: four figures of a 40k-face
    picture mesh drew the polygons sixteen times (1.7 s, half of them in a forked child), now four.

    Each view is drawn by matplotlib's Agg as before (painter's order, back faces culled, no antialiasing), its
    faces coloured with their numbers (24 bits of RGB), at the pixel size of the panel it will fill. With
    ``bar_place`` every figure has the same layout (a figure without a colour bar keeps its place empty), so one
    drawing serves all; without it, drawing for one figure only, a figure without a colour bar has none."""

    def __init__(self, mesh: Mesh, profile: Any, views: tuple[str, ...], size_px: tuple[int, int], *, bar_place: bool = True) -> None:
        self.mesh, self.profile, self.views, self.size_px, self.bar_place = mesh, profile, views, size_px, bar_place
        normals = face_normals(mesh.vertices, mesh.faces)
        length = np.linalg.norm(normals, axis=1, keepdims=True)
        self.unit = np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)
        self.shift = profile.bed_centre if profile is not None and profile.origin == "center" else np.zeros(2)
        self._drawn: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # view -> (face number per pixel, -1: none; shade per face)

    def figure(self, *, face_values: np.ndarray | None = None, cmap: str = "viridis", vmin: float | None = None, vmax: float | None = None,
               label: str = "", title: str = "") -> bytes:
        """One figure as a PNG: each panel coloured from its view's drawing (drawn now if not yet)."""
        import matplotlib.pyplot as plt

        fig, axes, limits, colours = self._skeleton(face_values, cmap, vmin, vmax, label)
        for ax, name, box in zip(axes, self.views, limits, strict=True):
            numbers, shade = self._numbers(name, ax.get_position().bounds, box, fig)
            picture = np.zeros((*numbers.shape, 4))
            on = numbers >= 0
            picture[on, :3] = np.clip(colours[numbers[on]] * shade[numbers[on], None], 0, 1)
            picture[on, 3] = 1.0
            ax.imshow(picture, extent=box, origin="upper", interpolation="nearest", zorder=2)  # (equal aspect, as the panel)
            ax.set_xlim(*box[:2])
            ax.set_ylim(*box[2:])
        if title:
            fig.suptitle(title, fontsize=10)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=DPI)
        plt.close(fig)
        return buf.getvalue()

    def figures(self, figures: dict[str, dict[str, Any]]) -> dict[str, bytes]:
        return {name: self.figure(**options) for name, options in figures.items()}

    def draw(self, views: tuple[str, ...]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The drawings of ``views`` (made now if not yet), in the layout every figure has with ``bar_place``."""
        import matplotlib.pyplot as plt

        fig, axes, limits, _ = self._skeleton(None, "viridis", None, None, "")
        for ax, name, box in zip(axes, self.views, limits, strict=True):
            if name in views:
                self._numbers(name, ax.get_position().bounds, box, fig)
        plt.close(fig)
        return {name: self._drawn[name] for name in views}

    def _skeleton(self, face_values: np.ndarray | None, cmap: str, vmin: float | None, vmax: float | None,
                  label: str) -> tuple[Any, np.ndarray, list[tuple[float, float, float, float]], np.ndarray]:
        """(the figure with its panels framed, the bed drawn and the colour bar placed, the panels, each panel's
        limits, each face's colour)."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        size_px, mesh = self.size_px, self.mesh
        fig, axes = plt.subplots(1, len(self.views), figsize=(size_px[0] / DPI, size_px[1] / DPI), dpi=DPI)
        axes = np.atleast_1d(axes)
        colormap = plt.get_cmap(cmap)
        norm = None
        if face_values is not None:
            vals = np.asarray(face_values, float)
            lo = np.nanmin(vals) if vmin is None else vmin
            hi = np.nanmax(vals) if vmax is None else vmax
            norm = matplotlib.colors.Normalize(vmin=lo, vmax=hi if hi > lo else lo + 1)
            colours = colormap(norm(np.nan_to_num(vals, nan=lo)))[:, :3]
        else:
            colours = np.tile(np.array([0.55, 0.66, 0.80]), (len(mesh.faces), 1))
        limits = []
        for ax, name in zip(axes, self.views, strict=True):
            pv = mesh.vertices @ VIEWS[name].T
            if self.profile is not None:
                self._bed(ax, VIEWS[name])
            # frame the part (the bed is context): its projected extent plus a margin
            lo_, hi_ = pv[:, :2].min(axis=0), pv[:, :2].max(axis=0)
            pad = 0.25 * max(float((hi_ - lo_).max()), 1e-9)
            limits.append((lo_[0] - pad, hi_[0] + pad, lo_[1] - pad, hi_[1] + pad))
            ax.set_xlim(*limits[-1][:2])
            ax.set_ylim(*limits[-1][2:])
            ax.set_aspect("equal")
            # the view's name as set_title places it; set_title made matplotlib build every panel's ticks to place it (0.1 s a figure)
            ax.annotate(name, (0.5, 1.0), xycoords="axes fraction", xytext=(0, 6), textcoords="offset points", ha="center", va="baseline", fontsize=9)
            ax.axis("off")
        if face_values is not None or self.bar_place:
            sm = plt.cm.ScalarMappable(norm=norm, cmap=colormap)
            bar = fig.colorbar(sm, ax=list(axes), fraction=0.015, pad=0.01, label=label)
            bar.ax.set_visible(face_values is not None)
        for ax in axes:
            ax.apply_aspect()  # (the panel's box, which its drawing fills)
        return fig, axes, limits, colours

    def _bed(self, ax: Any, r: np.ndarray) -> None:
        area, excl = _bed_outline(self.profile, self.shift)
        ring = np.column_stack([area, np.zeros(len(area))]) @ r.T
        ax.fill(ring[:, 0], ring[:, 1], color="#eeeeee", zorder=0, lw=0)
        ax.plot(np.append(ring[:, 0], ring[0, 0]), np.append(ring[:, 1], ring[0, 1]), color="#888888", lw=0.8, zorder=1)
        for ex in excl:
            er = np.column_stack([ex, np.zeros(len(ex))]) @ r.T
            ax.fill(er[:, 0], er[:, 1], color="#f4b0b0", zorder=1, lw=0)

    def _numbers(self, name: str, position: tuple[float, float, float, float], box: tuple[float, ...], fig: Any) -> tuple[np.ndarray, np.ndarray]:
        """(the face drawn at each pixel of the panel at ``position`` (figure fractions), -1 where none; each face's shade)."""
        if name not in self._drawn:
            import matplotlib.pyplot as plt
            from matplotlib.collections import PolyCollection

            width = max(int(round(position[2] * fig.bbox.width)), 1)
            height = max(int(round(position[3] * fig.bbox.height)), 1)
            r = VIEWS[name]
            pv = self.mesh.vertices @ r.T
            facing = self.unit @ r[2]
            keep = np.flatnonzero(facing > 0)
            tri = pv[self.mesh.faces[keep]]
            order = np.argsort(tri[:, :, 2].mean(axis=1))
            code = keep[order] + 1  # 0 is the background
            colours = np.column_stack([(code >> 16) & 255, (code >> 8) & 255, code & 255]) / 255.0
            canvas = plt.figure(figsize=(width / DPI, height / DPI), dpi=DPI, facecolor="black")
            ax = canvas.add_axes((0.0, 0.0, 1.0, 1.0))
            ax.set_facecolor("black")
            ax.add_collection(PolyCollection(tri[order][:, :, :2], facecolors=colours, edgecolors="none", antialiased=False),
                              autolim=False)  # the limits are set here: measuring the collection's extent took 0.23 s a figure
            ax.set_xlim(*box[:2])
            ax.set_ylim(*box[2:])
            ax.axis("off")
            agg: Any = canvas.canvas  # (Agg's, as matplotlib.use("Agg") made it)
            agg.draw()
            rgba = np.asarray(agg.buffer_rgba())
            plt.close(canvas)
            numbers = (rgba[..., 0].astype(np.int64) << 16 | rgba[..., 1].astype(np.int64) << 8 | rgba[..., 2]) - 1
            shade = 0.35 + 0.65 * np.clip(facing, 0, 1)
            self._drawn[name] = (numbers, shade)
        return self._drawn[name]


def render_figures(mesh: Mesh, profile: Any, figures: dict[str, dict[str, Any]]) -> dict[str, bytes]:
    """Each figure (name -> ``render_views``' options) as a PNG, all coloured from one drawing of each view. Above
    SPLIT_FACES faces, on both cores: half of the views are drawn in a forked child while this process draws the
    others, then half of the figures are coloured there. Where a child fails, this process does its part too: a
    picture must not fail the job. (Four figures of a 40k-face picture mesh: 1.7 s when each figure drew its
    polygons, half of the figures in a child; ``benchmarks/bench.py --pictures`` gives the figures now.)"""
    drawing = _Drawing(mesh, profile, tuple(VIEWS), FIGURE_PX)
    names = list(figures)
    if len(mesh.faces) <= SPLIT_FACES or len(names) < 2:
        return drawing.figures(figures)
    views = drawing.views[len(drawing.views) // 2 :]
    drawn = _beside(drawing.draw, views, here=lambda: drawing.draw(drawing.views[: len(drawing.views) // 2]))
    drawing._drawn.update(drawn)
    later = {k: figures[k] for k in names[(len(names) + 1) // 2 :]}
    out = _beside(drawing.figures, later, here=lambda: drawing.figures({k: figures[k] for k in names if k not in later}), merge=True)
    return {k: out[k] for k in names}


def _beside(there: Any, arg: Any, *, here: Any, merge: bool = False) -> Any:
    """``there(arg)`` in a forked child while ``here()`` runs in this process; ``there(arg)`` here if the child
    cannot start or fails. Returns ``there``'s value, or with ``merge`` both values' items in one dict."""
    try:
        pending: backend.Pending | None = backend.Pending("drawing the pictures", there, arg, library="matplotlib")
    except OSError:  # no fork (out of processes): all here
        pending = None
    mine = here()
    theirs = None
    if pending is not None:
        try:
            theirs = pending.result()
        except BackendError:
            theirs = None
    if theirs is None:
        theirs = there(arg)
    return {**mine, **theirs} if merge else theirs
