"""The repair ladder: the least change that makes a mesh printable, every step reported.

Steps, each run only where it applies, stopping as soon as the mesh validates:

1. clean      merge coincident and near-coincident vertices (tolerance relative to the
              bounding-box diagonal), drop duplicate and degenerate faces, unreferenced vertices
2. manifold   repair non-manifold edges (remove the extra faces) and vertices (split them)
3. holes      close holes up to ``max_hole_edges`` edges, then orient faces coherently and
              outward (positive volume for every closed shell)
4. shells     drop floating shells smaller than ``min_shell_share`` of the largest
5. union      overlapping closed shells merged into one solid with Manifold
6. winding    only where faces cross: the region the surface winds around (its arrangement,
              split along the intersection curves; cells labelled by the generalized winding
              number; see ``printprep.winding``); faces that cross nothing keep their vertices;
              what rounding the arrangement to doubles leaves (slivers, the solid touching
              itself along an edge) is settled where it is (``printprep.settle``)
7. wrap       only with ``wrap=True``: CGAL's alpha wrap (watertight by construction), with
              the volume change and the largest deviation from the input reported

A mesh that validates as it comes is returned unchanged (same vertices and faces). Faces split
into pieces of fewer than four faces each (a soup of triangles) bound no volume: that is refused
in one line (``NotPrintable``) before any step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from printprep import backend
from printprep.errors import BackendError, InputError, NotPrintable
from printprep.mesh import Mesh, drop_unreferenced, face_areas, face_keys, membrane_faces, vertex_keys
from printprep.settle import APART, settle
from printprep.validate import DEGENERATE_AREA, Validation, edge_topology, shell_labels, shell_volumes, validate

__all__ = ["RepairStep", "RepairReport", "repair", "orient_outward"]

MERGE_TOLERANCE = 1e-6  # x bounding-box diagonal
MAX_HOLE_EDGES = 1000
MIN_SHELL_SHARE = 0.001  # of the largest shell's volume (or area, for open shells)
PASSES = 3
KEEP_EXTENT = 0.9  # the winding solid must span this share of the mesh's bounding-box diagonal ...
KEEP_AREA = 0.25  # ... and keep this share of its area, or it is not the part the mesh meant
REFILL_RINGS = (0, 1, 2, 3)  # rings of neighbours re-triangulated with the faces PyMeshLab flags, fewest first
REFILL_MAX_VOLUME = 0.005  # relative volume change a refill may make
StepResult = tuple[str, str, Mesh, dict[str, Any]]
PULL = 4e-4  # x diagonal: how far off the input a vertex a fan across an opening added may stay (the README's fidelity: 0.05%)
CHECKED = "_validation"  # a step's changes may carry the validation of its result under this key (taken out, not reported)


@dataclass
class RepairStep:
    name: str
    action: str
    before: dict[str, Any]
    after: dict[str, Any]
    changes: dict[str, Any] = field(default_factory=dict)


@dataclass
class RepairReport:
    steps: list[RepairStep]
    before: Validation
    after: Validation
    changed: bool

    def to_dict(self) -> dict[str, Any]:
        return {
            "changed": self.changed,
            "printable_before": self.before.printable,
            "printable_after": self.after.printable,
            "steps": [asdict(s) for s in self.steps],
            "before": self.before.to_dict(),
            "after": self.after.to_dict(),
        }


def _summary(mesh: Mesh, val: Validation) -> dict[str, Any]:
    return {
        "facets": int(len(mesh.faces)),
        "vertices": int(len(mesh.vertices)),
        "shells": int(val.metrics["shells"]),
        "boundary_edges": val.count("boundary_edges"),
        "non_manifold_edges": val.count("non_manifold_edges"),
        "non_manifold_vertices": val.count("non_manifold_vertices"),
        "self_intersections": val.count("self_intersections"),
        "volume_mm3": float(val.metrics["volume_mm3"]),
        "printable": val.printable,
    }


def orient_outward(mesh: Mesh) -> tuple[Mesh, int]:
    """Flip every closed, coherently wound shell whose volume is negative; returns (mesh, faces flipped)."""
    n_shells, labels = shell_labels(mesh)
    vol = shell_volumes(mesh, labels, n_shells)
    topo = edge_topology(mesh.faces, len(mesh.vertices))
    edge_face = topo["face_of_halfedge_edge"].reshape(-1, 3)
    bad = (topo["counts"][edge_face] != 2) | topo["same_way"][edge_face]
    open_or_mixed = np.bincount(labels, weights=bad.any(axis=1), minlength=n_shells) > 0
    flip_shell = (vol < 0) & ~open_or_mixed
    flip = flip_shell[labels]
    faces = mesh.faces.copy()
    faces[flip] = faces[flip][:, ::-1]
    return Mesh(mesh.vertices, faces, mesh.name, list(mesh.warnings)), int(flip.sum())


def _reversed_count(before: np.ndarray, after: np.ndarray) -> int:
    """Faces present in both (same vertex set) whose cyclic order was reversed."""
    def keyed(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.sort(f, axis=1)
        parity = ((f[:, 0] < f[:, 1]).astype(int) + (f[:, 1] < f[:, 2]) + (f[:, 2] < f[:, 0])) % 2
        return s, parity

    sb, pb = keyed(before)
    sa, pa = keyed(after)
    n = max(int(before.max(initial=0)), int(after.max(initial=0))) + 1
    kb = (sb[:, 0] * n + sb[:, 1]) * n + sb[:, 2]
    ka = (sa[:, 0] * n + sa[:, 1]) * n + sa[:, 2]
    order = np.argsort(kb)
    pos = np.searchsorted(kb[order], ka).clip(max=len(kb) - 1)
    found = kb[order][pos] == ka
    return int((pa[found] != pb[order][pos[found]]).sum())


REPAIR_BYTES_PER_FACE = 1600  # peak memory of a repair per face: 327k faces, 179 MB here and 323 MB in PyMeshLab's child


def check_repair_memory(faces: int) -> None:
    """Refuse up front a mesh whose repair would not fit in memory, with the figures."""
    from printprep.io.claims import MEMORY_SHARE, available_memory

    need, avail = faces * REPAIR_BYTES_PER_FACE, available_memory()
    if avail is not None and need > MEMORY_SHARE * avail:
        raise InputError(
            f"repairing {faces:,} faces needs about {need / 2**30:.1f} GiB and {avail / 2**30:.1f} GiB is available; "
            "decimate the mesh first, or repair it on a larger machine"
        )


def repair(
    mesh: Mesh,
    *,
    merge_tolerance: float = MERGE_TOLERANCE,
    max_hole_edges: int = MAX_HOLE_EDGES,
    min_shell_share: float = MIN_SHELL_SHARE,
    wrap: bool = False,
    wrap_alpha: float | None = None,
    progress: Any = None,
) -> tuple[Mesh, RepairReport]:
    """Run the ladder on ``mesh`` (millimetres); returns the repaired mesh and the report."""
    check_repair_memory(len(mesh.faces))
    say = progress or (lambda _: None)
    say("validating the input")
    early = _Early.start(mesh)
    try:
        first = validate(mesh)
        if not first.printable:
            _refuse_soup(mesh)
        options: dict[str, Any] = {"merge_tolerance": merge_tolerance, "max_hole_edges": max_hole_edges,
                                   "min_shell_share": min_shell_share, "early": early}
        crashed: list[str] = []
        steps: list[RepairStep] = []
        current, val = _climb(mesh, first, steps, options, say, crashed)
        if not val.printable and first.count("boundary_edges") > 0 and first.count("self_intersections") > 0:
            # Open pieces that cross: the ladder's hole filling and shell removal work on pieces that were never
            # meant to close by themselves. Rebuild from the soup instead (the winding step on the input as it
            # came), then climb again; taken only if that ends printable.
            soup_steps: list[RepairStep] = []
            rebuilt = _rebuild_from_soup(mesh, first, soup_steps, say, early)
            if rebuilt is not None:
                alt, alt_val = _climb(rebuilt[0], rebuilt[1], soup_steps, options, say, [])
                if alt_val.printable:
                    current, val, steps = alt, alt_val, soup_steps
    finally:
        early.cancel()
    if val.printable and any(step.changes.get("openings_fanned", 0) > 0 for step in steps):
        if (pulled := _pull_in(mesh, current, val)) is not None:
            steps.append(pulled[2])
            current, val = pulled[0], pulled[1]

    def record(name: str, action: str, new: Mesh, changes: dict[str, Any]) -> None:
        nonlocal current, val
        new_val = validate(new)
        steps.append(RepairStep(name, action, _summary(current, val), _summary(new, new_val), changes))
        current, val = new, new_val

    if wrap and not val.printable:
        say("repair: alpha wrap")
        record(*_wrap(current, wrap_alpha))
    if crashed and not val.printable:
        raise BackendError("; ".join(dict.fromkeys(crashed)) + "; the mesh could not be repaired and nothing was written")
    return current, RepairReport(steps, first, val, changed=bool(steps))


def _climb(mesh: Mesh, val: Validation, steps: list[RepairStep], options: dict[str, Any], say: Any,
           crashed: list[str]) -> tuple[Mesh, Validation]:
    """The ladder, in order, PASSES times at most (a later step can leave work for an earlier one: new
    degenerate faces, ...); each step that changes the mesh is appended to ``steps``."""
    ladder: list[Callable[..., StepResult | None]] = [_clean, _manifold, _holes, _shells_step, _union, _winding, _refill]
    current = mesh
    for _ in range(PASSES):
        before = len(steps)
        for step in ladder:
            if val.printable:
                break
            name = step.__name__.strip("_")
            say(f"repair: {name}")
            try:
                result = step(current, val, **options)
            except BackendError as exc:
                steps.append(RepairStep(name, f"failed: {exc}", _summary(current, val), _summary(current, val)))
                crashed.append(str(exc))
                continue
            if result is not None and (result[2].faces.shape != current.faces.shape or not np.array_equal(result[2].faces, current.faces)):
                new_val = result[3].pop(CHECKED, None) or validate(result[2])
                steps.append(RepairStep(result[0], result[1], _summary(current, val), _summary(result[2], new_val), result[3]))
                current, val = result[2], new_val
        if val.printable or len(steps) == before:
            break
    return current, val


@dataclass
class _Early:
    """The input's arrangement, started beside its validation when the input is closed, each edge between
    two faces (a part whose faces may cross, the winding step's case): the two run on the two cores. Its
    value serves the winding step only on the input itself; otherwise it is stopped unused."""

    mesh: Mesh
    pending: backend.Pending | None
    value: Any = None

    @classmethod
    def start(cls, mesh: Mesh) -> _Early:
        from printprep.winding import arrangement_input

        if len(mesh.faces) == 0 or not backend.coordinates_in_range(mesh):
            return cls(mesh, None)
        counts = edge_topology(mesh.faces, len(mesh.vertices))["counts"]
        closed = arrangement_input(mesh)[0]
        if not (counts == 2).all() or len(closed.faces) == 0:
            return cls(mesh, None)
        return cls(mesh, backend.start_arrangement(closed))

    def of(self, mesh: Mesh) -> Any:
        """The arrangement when ``mesh`` is the input it was started for, else None (raises BackendError as
        ``backend.arrangement`` does)."""
        if mesh is not self.mesh or (self.pending is None and self.value is None):
            return None
        if self.value is None:
            pending, self.pending = self.pending, None
            assert pending is not None
            self.value = pending.result()
        return self.value

    def cancel(self) -> None:
        if self.pending is not None:
            self.pending.cancel()
            self.pending = None


def _pull_in(source: Mesh, mesh: Mesh, val: Validation) -> tuple[Mesh, Validation, RepairStep] | None:
    """``mesh`` with each vertex the repair added farther than PULL x the diagonal from the ``source`` surface (the
    centre of a fan across an opening, where its rim could not be capped on its own vertices) moved toward its
    nearest point of the source until PULL away: the cap flattens toward the rim by a hair, no vertex the repair
    invented stands off the part. Only when the result still validates as printable; else None."""
    from trimesh.proximity import closest_point

    added = np.flatnonzero(~np.isin(vertex_keys(mesh.vertices), vertex_keys(source.vertices)))
    if not len(added):
        return None
    nearest, distance, _ = closest_point(source.to_trimesh(), mesh.vertices[added])
    reach = PULL * source.diagonal
    far = distance > reach
    if not far.any():
        return None
    moved = mesh.vertices.copy()
    share = 1.0 - reach / distance[far]
    moved[added[far]] += share[:, None] * (nearest[far] - moved[added[far]])
    out = Mesh(moved, mesh.faces, mesh.name, list(mesh.warnings))
    check = validate(out)
    if not check.printable:
        return None
    changes = {"vertices_pulled": int(far.sum()), "farthest_before_mm": float(distance.max()), "reach_mm": reach,
               "volume_before_mm3": float(mesh.volume), "volume_after_mm3": float(out.volume)}
    action = (f"pulled {int(far.sum()):,} vertices the fans across openings added (up to {distance.max():.3g} mm off the input) "
              f"to {reach:.3g} mm of it ({PULL:g} of the diagonal)")
    return out, check, RepairStep("pull", action, _summary(mesh, val), _summary(out, check), changes)


def _rebuild_from_soup(mesh: Mesh, val: Validation, steps: list[RepairStep], say: Any, early: _Early | None = None) -> tuple[Mesh, Validation] | None:
    """The winding step on the input as it came, as one soup of faces: the region its faces wind around."""
    say("repair: rebuilding from the faces as a soup")
    if (found := _winding_of(mesh, openings_count=False, early=early)) is None:
        return None
    out, changes = found
    new_val = changes.pop(CHECKED, None) or validate(out)
    action = (f"rebuilt from a soup: its open pieces cross ({changes['crossing_pairs']:,} crossing face pairs), so the solid is the "
              f"region the faces wind around ({_openings_note(changes)}, {changes['faces_split']:,} faces split, "
              f"{changes['faces_removed_inner']:,} pieces inside removed){_settled_note(changes)}")
    steps.append(RepairStep("soup", action, _summary(mesh, val), _summary(out, new_val), changes))
    return out, new_val


def _refuse_soup(mesh: Mesh) -> None:
    from printprep.winding import MIN_SOLID_FACES

    n, labels = shell_labels(mesh)
    sizes = np.bincount(labels, minlength=n)
    if n and sizes.max() < MIN_SOLID_FACES:
        raise NotPrintable(
            f"the {len(mesh.faces):,} faces are {n:,} separate pieces of at most {int(sizes.max())} faces: "
            "no piece can enclose a volume, so no solid is meant; nothing was written"
        )


def _winding_of(mesh: Mesh, *, openings_count: bool, early: _Early | None = None) -> tuple[Mesh, dict[str, Any]] | None:
    """The winding solid of ``mesh`` with its counts (and the volumes before and after), or None when CGAL
    refuses the faces, when there is nothing the arrangement resolves (no crossing pair; with
    ``openings_count`` no opening either), or when the solid spans little of the part: not the solid meant.

    Openings are capped on their rims (no vertex off the input); where that solid does not settle printable
    and the fans' does, the fans' is taken (their centres lie off the input: ``_pull_in`` brings them near it)."""
    first = _winding_try(mesh, openings_count=openings_count, early=early, fill=True)
    if first is None or CHECKED in first[1] or first[1]["openings_closed"] == 0:
        return first
    fanned = _winding_try(mesh, openings_count=openings_count, early=None, fill=False)
    return fanned if fanned is not None and CHECKED in fanned[1] else first


def _winding_try(mesh: Mesh, *, openings_count: bool, early: _Early | None, fill: bool) -> tuple[Mesh, dict[str, Any]] | None:
    from printprep.winding import winding_solid

    try:
        out, changes = winding_solid(mesh, arranged=early.of(mesh) if early is not None else None, fill=fill)
    except BackendError:  # CGAL refuses faces that rounding left degenerate: the later steps (and --wrap) remain
        return None
    if changes["crossing_pairs"] == 0 and (not openings_count or changes["openings_closed"] == 0):
        return None  # nothing the arrangement can resolve (PyMeshLab's test sees near-touching faces only)
    if len(out.faces) == 0 or out.diagonal < KEEP_EXTENT * mesh.diagonal or out.area < KEEP_AREA * mesh.area:
        return None  # the faces wind around little of the part (the wrap remains)
    if (settled := settle(out, mesh)) is not None:  # rounding's slivers and touching sides; else the later steps
        out, changes["settled"], changes[CHECKED] = settled
    return out, {**changes, "volume_before_mm3": float(mesh.volume), "volume_after_mm3": float(out.volume)}


def _winding(mesh: Mesh, val: Validation, *, early: _Early | None = None, **_: Any) -> tuple[str, str, Mesh, dict[str, Any]] | None:
    if val.count("self_intersections") == 0 or (found := _winding_of(mesh, openings_count=True, early=early)) is None:
        return None
    out, changes = found
    action = (f"resolved {changes['crossing_pairs']:,} crossing face pairs: kept the region the surface winds around "
              f"({changes['faces_split']:,} faces split, {changes['faces_removed_inner']:,} pieces inside removed){_settled_note(changes)}")
    return "winding", action, out, changes


def _openings_note(changes: dict[str, Any]) -> str:
    n, fanned = changes["openings_closed"], changes["openings_fanned"]
    if fanned == 0:
        return f"{n:,} openings capped on their rims"
    return f"{n:,} openings capped, {fanned:,} of them by fans to their centres"


def _settled_note(changes: dict[str, Any]) -> str:
    if (done := changes.get("settled")) is None:
        return ""
    return (f"; what rounding the arrangement left settled ({done['how']}: {done['vertices_split']:,} vertices split where the solid "
            f"touched itself, {done['vertices_moved_apart']:,} copies moved {APART:g} of the diagonal apart)")


def _refill(mesh: Mesh, val: Validation, *, max_hole_edges: int, **_: Any) -> tuple[str, str, Mesh, dict[str, Any]] | None:
    """Faces PyMeshLab's (floating-point) test flags where CGAL's exact predicates find no crossing: folds
    and near-touching slivers, typically left by a hole fill. They and REFILL_RINGS rings of neighbours are
    re-triangulated from the same vertices (removed, the hole closed again): no vertex moves, nothing
    farther away changes. Only for a closed surface with no exact crossing (a real crossing is the winding
    step's; removing faces there would lose the part)."""
    si = val.count("self_intersections")
    if si <= 0 or val.count("boundary_edges") > 0 or val.count("non_manifold_edges") > 0:
        return None
    if backend.exact_crossings(mesh) > 0:
        return None
    f = backend.FILTERS
    volume = float(mesh.volume)
    for rings in REFILL_RINGS:
        steps: list[tuple[str, dict[str, Any]]] = [(f["select_self_intersections"], {})]
        steps += [(f["dilate_selection"], {})] * rings
        steps += [(f["remove_selected_faces"], {}), (f["remove_unreferenced"], {}),
                  (f["close_holes"], {"maxholesize": int(max_hole_edges), "selfintersection": True, "refinehole": False}), (f["orient"], {})]
        try:
            out, _flipped = orient_outward(backend.pymeshlab_repair(mesh, steps, "refill"))
        except BackendError:  # PyMeshLab refuses this selection (a hole it cannot close): try more rings, or leave it
            continue
        kept = _shared_faces(mesh, out)
        changed = int(len(mesh.faces) - kept)
        check = validate(out)
        if check.count("self_intersections") == 0 and check.printable and abs(float(out.volume) / volume - 1.0) <= REFILL_MAX_VOLUME:
            changes = {"flagged_faces": si, "rings": rings, "faces_replaced": changed, "faces_added": int(len(out.faces) - kept),
                       "volume_before_mm3": volume, "volume_after_mm3": float(out.volume)}
            action = (f"re-triangulated {changed:,} faces around {si:,} that PyMeshLab flags as crossing where CGAL's exact test "
                      f"finds none (folds): the same vertices, {rings} ring(s) of neighbours")
            return "refill", action, out, changes
    return None


def _shared_faces(a: Mesh, b: Mesh) -> int:
    """Faces of ``b`` that are faces of ``a``: the same three vertex positions."""
    return int(len(np.intersect1d(face_keys(a), face_keys(b))))


def _clean(mesh: Mesh, val: Validation, *, merge_tolerance: float, **_: Any) -> tuple[str, str, Mesh, dict[str, Any]] | None:
    tol = merge_tolerance * mesh.diagonal
    f = backend.FILTERS
    steps = [
        (f["merge_close"], {"threshold": ("abs", tol)}),
        (f["remove_duplicate_faces"], {}),
        (f["remove_null_faces"], {}),
        (f["remove_unreferenced"], {}),
    ]
    membranes = membrane_faces(mesh.faces, len(mesh.vertices))
    inner = Mesh(mesh.vertices, mesh.faces[~membranes], mesh.name)
    out = drop_unreferenced(_drop_degenerate(backend.pymeshlab_repair(inner, steps, "clean")))
    changes = {
        "merge_tolerance_mm": tol,
        "vertices_merged": int(len(mesh.vertices) - len(out.vertices)),
        "faces_removed": int(len(mesh.faces) - len(out.faces)),
        "internal_faces_removed": int(membranes.sum()),
    }
    return "clean", f"merged vertices closer than {tol:.3g} mm, removed duplicate/degenerate faces", out, changes


def _drop_degenerate(mesh: Mesh) -> Mesh:
    f = mesh.faces
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    keep &= face_areas(mesh.vertices, f) > DEGENERATE_AREA * mesh.diagonal**2
    return Mesh(mesh.vertices, f[keep], mesh.name)


def _manifold(mesh: Mesh, val: Validation, **_: Any) -> tuple[str, str, Mesh, dict[str, Any]] | None:
    if val.count("non_manifold_edges") == 0 and val.count("non_manifold_vertices") == 0:
        return None
    f = backend.FILTERS
    steps: list[tuple[str, dict[str, Any]]] = [
        (f["repair_nm_edges"], {"method": "Remove Faces"}),
        (f["repair_nm_vertices"], {"vertdispratio": 0.0}),
    ]
    out = drop_unreferenced(backend.pymeshlab_repair(mesh, steps * 3, "non-manifold repair"))
    changes = {"faces_removed": int(len(mesh.faces) - len(out.faces)), "vertices_added": int(len(out.vertices) - len(mesh.vertices))}
    return "manifold", "removed faces on non-manifold edges, split non-manifold vertices", out, changes


# Tried in order: a plain fill refusing self-intersections, a plain fill that may cross the surface, a
# refined fill. A fill that adds no vertex is preferred whenever it closes every hole: its crossings are the
# winding step's, which splits faces where they meet (the new vertices lie on the input's faces), and the
# faces PyMeshLab's float test flags where CGAL's exact one finds no crossing are the refill step's. The
# refined fill's vertices lie off the input (the Stanford zipper bunny's 14, up to 2.4% of the diagonal).
HOLE_VARIANTS = (
    {"selfintersection": True, "refinehole": False},
    {"selfintersection": False, "refinehole": False},
    {"selfintersection": False, "refinehole": True},
)


def _holes(mesh: Mesh, val: Validation, *, max_hole_edges: int, **_: Any) -> tuple[str, str, Mesh, dict[str, Any]] | None:
    holes = val.count("boundary_edges") > 0
    winding = val.count("winding") > 0 or val.count("normals_outward") > 0 or val.metrics["volume_mm3"] <= 0
    if not holes and not winding:
        return None
    f = backend.FILTERS
    best: tuple[tuple[int, int, int], Mesh, dict[str, Any]] | None = None
    for variant in HOLE_VARIANTS if holes else ({},):
        steps: list[tuple[str, dict[str, Any]]] = []
        if holes:
            steps.append((f["close_holes"], {"maxholesize": int(max_hole_edges), **variant}))
        steps.append((f["orient"], {}))
        closed, flipped = orient_outward(backend.pymeshlab_repair(mesh, steps, "hole closing and orientation"))
        check = validate(closed)
        flagged = check.count("self_intersections")
        refined = int(variant.get("refinehole", False))
        crossing = backend.exact_crossings(closed) if flagged > 0 and check.count("boundary_edges") == 0 else flagged
        score = (check.count("boundary_edges"), refined, crossing)
        if best is None or score < best[0]:
            best = (score, closed, {"variant": variant, "flipped": flipped})
        if score == (0, 0, 0):
            break
    assert best is not None
    out, info = best[1], best[2]
    added = int(len(out.faces) - len(mesh.faces))
    reversed_ = _reversed_count(mesh.faces, out.faces) if len(out.vertices) == len(mesh.vertices) else 0
    changes = {"faces_added": added, "faces_reversed": reversed_ + info["flipped"], "max_hole_edges": max_hole_edges,
               "refined_fill": bool(info["variant"].get("refinehole", False))}
    return "holes", f"closed holes up to {max_hole_edges} edges, oriented faces coherently and outward", out, changes


def _shells_step(mesh: Mesh, val: Validation, *, min_shell_share: float, **_: Any) -> tuple[str, str, Mesh, dict[str, Any]] | None:
    n, labels = shell_labels(mesh)
    if n < 2 or min_shell_share <= 0:
        return None
    vol = np.abs(shell_volumes(mesh, labels, n))
    area = np.bincount(labels, weights=face_areas(mesh.vertices, mesh.faces), minlength=n)
    small = (vol < min_shell_share * vol.max()) & (area < min_shell_share * area.max() * 10)
    closed = np.array([sh["closed"] for sh in sorted(val.shells, key=lambda x: x["index"])]) if len(val.shells) == n else None
    if closed is not None and closed.any():
        small |= ~closed & (area < area[closed].max())  # open debris beside a closed body
    if not small.any() or small.all():
        return None
    out = drop_unreferenced(Mesh(mesh.vertices, mesh.faces[~small[labels]], mesh.name))
    changes = {"shells_removed": int(small.sum()), "faces_removed": int(small[labels].sum())}
    return "shells", f"removed {int(small.sum())} floating shells under {min_shell_share:g} of the largest", out, changes


def _union(mesh: Mesh, val: Validation, **_: Any) -> tuple[str, str, Mesh, dict[str, Any]] | None:
    import manifold3d

    if val.count("self_intersections") == 0 or val.metrics["shells"] < 2:
        return None
    if any(not s["closed"] for s in val.shells) or val.count("winding") or val.count("normals_outward"):
        return None
    whole = mesh.to_manifold()[0]
    if whole is None:
        return None
    parts = whole.decompose()
    try:
        solid = manifold3d.Manifold.batch_boolean(parts, manifold3d.OpType.Add)
    except Exception as exc:  # noqa: BLE001
        raise BackendError(f"Manifold union of {len(parts)} shells failed: {exc}") from exc
    out = Mesh.from_manifold(solid, mesh.name)
    changes = {"shells_united": len(parts), "shells_after": len(solid.decompose())}
    return "union", f"united {len(parts)} overlapping closed shells with Manifold", out, changes


def _wrap(mesh: Mesh, alpha: float | None) -> tuple[str, str, Mesh, dict[str, Any]]:
    diag = mesh.diagonal
    a = alpha if alpha else diag / 100.0
    out = backend.alpha_wrap(mesh, alpha=a, offset=a / 10.0)
    out, _ = orient_outward(out)
    deviation = max(_max_deviation(out, mesh), _max_deviation(mesh, out))
    changes = {
        "alpha_mm": a,
        "offset_mm": a / 10.0,
        "volume_before_mm3": float(mesh.volume),
        "volume_after_mm3": float(out.volume),
        "max_deviation_mm": deviation,
    }
    return "wrap", f"CGAL alpha wrap (alpha {a:.3g} mm, offset {a / 10:.3g} mm)", out, changes


def _max_deviation(a: Mesh, b: Mesh) -> float:
    """Largest distance from a vertex of ``a`` to the surface of ``b`` (mm, vertices sampled to 20k)."""
    from trimesh.proximity import closest_point

    sample = a.vertices[:: max(1, len(a.vertices) // 20000)]
    _, dist, _ = closest_point(b.to_trimesh(), sample)
    return float(dist.max())
