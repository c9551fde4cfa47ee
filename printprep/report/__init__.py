"""The QA report: the same content as JSON (versioned schema) and as one self-contained HTML page."""

from __future__ import annotations

import base64
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from printprep import backend, library_versions
from printprep.analysis import deviation, overhang, thickness
from printprep.errors import BackendError
from printprep.io.atomic import atomic_output
from printprep.job import JobResult
from printprep.jsonio import dumps
from printprep.mesh import Mesh
from printprep.printer import THICKNESS_FACES
from printprep.report.html import render_html
from printprep.report.pictures import picture_mesh, render_figures

__all__ = ["Analyses", "analyse_part", "build_report", "write_report", "reference_points", "REPORT_SCHEMA", "EXPLAIN"]

REPORT_SCHEMA = "printprep.report/1"

FORK_DEVIATION_FACES = 100_000  # above this, the deviation runs in a child beside the other analyses

EXPLAIN = {
    "manifold3d": ("The mesh is not a valid closed solid for a slicer (or it is inside out).", "Run printprep repair, or mesh the scan again with --alpha auto."),
    "boundary_edges": ("The surface has holes: a slicer cannot tell inside from outside there.", "printprep repair closes holes up to --max-hole-edges edges."),
    "non_manifold_edges": ("Some edges are shared by more than two faces (surfaces glued edge to edge).", "printprep repair removes the extra faces."),
    "non_manifold_vertices": ("Some vertices pinch two parts of the surface together.", "printprep repair splits them."),
    "winding": ("Neighbouring faces disagree about which side is outside.", "printprep repair re-orients the faces coherently."),
    "normals_outward": ("A closed shell is inside out: slicers would treat it as a hole.", "printprep repair flips it."),
    "degenerate_faces": ("Faces with no area (collapsed to a line or a point).", "printprep repair removes them."),
    "duplicate_faces": ("The same face is stored more than once.", "printprep repair removes the copies."),
    "scan_fidelity": ("The solid does not keep to the scan: it buries scanned points (it bridges the part's concavities, as over an open scan).", "Compare alphas with printprep alphas --preview; scan the missing sides."),
    "one_view": ("The scan covers one side of the part: the solid closes the rest across the opening, a surface never scanned.", "Give --base for a relief, walls from the scan's rim to a flat back (a relief, a bust), --shell T for a shell T mm thick behind the scanned surface, or scan the other sides."),
    "size": ("The part is too small for the nozzle to draw (or its file is in other units).", "Give the file's units (--units) or a scale (--scale)."),
    "thin_walls": ("Much of the part is thinner than the printer can draw: a slicer drops such walls.", "Thicken it, scale it up, or use a finer nozzle."),
    "bed_contact": ("The part stands on very little: it may tip over.", "Orient it differently (--orient) or add a brim."),
    "self_intersections": ("Parts of the surface pass through each other.", "Overlapping closed shells are united by printprep repair; otherwise use printprep repair --wrap."),
}


def _face_values_from_points(pic_centroids: np.ndarray, points: np.ndarray, values: np.ndarray) -> np.ndarray:
    ok = np.isfinite(values)
    if not ok.any():
        return np.full(len(pic_centroids), np.nan)
    _, idx = cKDTree(points[ok]).query(pic_centroids)
    return values[ok][idx]


@dataclass
class Analyses:
    """The report's measurements of one placed mesh: overhangs, the analysis copy, walls, fidelity."""

    mesh: Mesh
    over: dict[str, Any]
    small: Mesh
    thick: dict[str, Any] | None
    dev: dict[str, Any] | None


def analyse_part(mesh: Mesh, profile: Any, reference: np.ndarray | None, *, walls: bool = True, solid: Any = None) -> Analyses:
    """Measure a placed part for the report (``reference``: the scan's points in the same frame;
    ``solid``: the part as a manifold3d.Manifold when already built)."""
    tolerance = max(profile.nozzle_mm / 2, 0.05)
    # the deviation of a large mesh is computed in a forked child, on the other core
    pending = None
    if reference is not None and len(mesh.faces) > FORK_DEVIATION_FACES:
        pending = backend.Pending("deviation", _deviation, mesh, reference, tolerance)
    try:
        over = overhang(mesh, angle_deg=profile.overhang_angle_deg, bed_tolerance_mm=profile.default_layer_height_mm)
        # wall thickness on a copy with at most THICKNESS_FACES faces: 2,000 rays through
        # manifold3d cost 20 s on 490k faces, 1 s on 50k; decimation moves the surface far
        # less than a nozzle width at that size
        small = picture_mesh(mesh, THICKNESS_FACES, keep_topology=True, solid=solid)  # shared with the pictures
        thick = thickness(small, min_wall_mm=profile.min_wall_mm) if walls else None
    except BaseException:  # no result will be asked for: stop the child
        if pending is not None:
            pending.cancel()
        raise
    dev = None
    if pending is not None:
        try:
            dev = pending.result()
        except BackendError:  # the child died (memory?): measure here instead
            dev = None
    if dev is None and reference is not None:
        dev = _deviation(mesh, reference, tolerance)
    return Analyses(mesh, over, small, thick, dev)


def _deviation(mesh: Mesh, reference: np.ndarray, tolerance: float) -> dict[str, Any]:
    return deviation(mesh, reference, tolerance_mm=tolerance)


def build_report(result: JobResult, *, pictures: bool = True,
                 analyses: Analyses | None = None) -> tuple[dict[str, Any], dict[str, bytes], dict[str, Any] | None]:
    """(report dict, pictures name -> PNG bytes, the 3D view's data or None without pictures). ``analyses``
    made beforehand (while PyMeshLab validated) are used when they were made on this result's mesh."""
    t0 = time.perf_counter()
    job, prof, mesh = result.job, result.job.profile, result.mesh
    val = result.validation
    m = val.metrics
    vol = m["volume_mm3"]
    filament_area = np.pi * (prof.filament_diameter_mm / 2) ** 2
    if analyses is None or analyses.mesh is not mesh:
        analyses = analyse_part(mesh, prof, reference_points(job, result.cloud, result.placement.transform), walls=val.printable)
    over, small, dev = analyses.over, analyses.small, analyses.dev
    thick = analyses.thick if val.printable else None  # walls are measured on a closed solid only
    report: dict[str, Any] = {
        "schema": REPORT_SCHEMA,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "command": job.command or " ".join(sys.argv),
        "versions": library_versions(),
        "input": result.input_info,
        "meshing": _meshing(result),
        "verdict": {
            "printable": result.printable,
            "summary": result.verdict,
            "problems": [
                {"check": c.name, "count": c.count, "detail": c.detail, "meaning": EXPLAIN[c.name][0], "what_to_do": EXPLAIN[c.name][1]}
                for c in val.failed
            ] + [
                {"check": c.name, "count": 1, "detail": c.detail, "meaning": EXPLAIN[c.name][0], "what_to_do": c.advice}
                for c in result.printer if not c.passed
            ],
            "warnings": result.warnings,
        },
        "topology": {
            "before_repair": _counts(result.repair.before if result.repair else val),
            "after_repair": _counts(val),
            "repair_steps": [s.__dict__ for s in result.repair.steps] if result.repair else [],
        },
        "geometry": {
            "volume_mm3": vol,
            "volume_cm3": vol / 1000.0,
            "area_mm2": m["area_mm2"],
            "bbox_min_mm": m["bbox_min_mm"],
            "bbox_max_mm": m["bbox_max_mm"],
            "size_mm": m["size_mm"],
            "center_of_mass_mm": m["center_of_mass_mm"],
            "shells": val.shells,
            "genus": m["genus"],
            "euler_characteristic": m["euler_characteristic"],
        },
        "printability": {
            "profile": prof.id,
            "printer": prof.name,
            "fits": result.placement.fits,
            "placement": result.placement.to_dict(),
            "min_wall_mm": prof.min_wall_mm,
            "checks": [c.to_dict() for c in result.printer],
            "thin_walls": None if thick is None else {k: v for k, v in thick.items() if k not in ("points", "thickness_mm")},
            "overhang": {k: v for k, v in over.items() if k != "per_face"},
            "material": prof.material_name,
            "mass_g": vol / 1000.0 * prof.density_g_cm3,
            "filament_length_m": vol / filament_area / 1000.0,
        },
        "fidelity": None if dev is None else {k: v for k, v in dev.items() if k not in ("points", "distance_mm")},
        "files": [p.name for p in result.written],
        "timings_s": dict(result.timings),
    }
    pngs: dict[str, bytes] = {}
    viewer = None
    if pictures:
        faces = _face_values(mesh, small, over, thick)  # the overhang and the walls face by face, for both
        pngs = _pictures(result, small, faces, dev)
        viewer = _viewer(result, small, faces)
    report["timings_s"]["report"] = time.perf_counter() - t0
    report["pictures"] = sorted(pngs)
    report["viewer"] = None if viewer is None else {"faces": viewer["faces"], "layers": sorted(viewer["layers"])}
    return report, pngs, viewer


def reference_points(job: Any, cloud: Any, transform: Any) -> np.ndarray | None:
    """The scan's points in mm, moved like the part (``transform``: the placement's 4x4)."""
    from printprep.io import read_cloud
    from printprep.units import to_mm_factor

    factor = to_mm_factor(job.units) * job.scale
    if job.reference_cloud is not None:
        pts = read_cloud(job.reference_cloud).points * factor
    elif cloud is not None:
        pts = cloud.points * factor
    else:
        return None
    total = np.asarray(transform)
    return pts @ total[:3, :3].T + total[:3, 3]


def _meshing(result: JobResult) -> dict[str, Any] | None:
    mca = result.mca
    if mca is None:
        return None
    return {
        "rule": mca.rule,
        "alpha": mca.alpha,
        "alpha_units": f"{result.job.units} (a radius in the cloud's units)",
        "solid": mca.solid_rule,
        "planar": mca.planar,
        "spectrum": mca.spectrum,
        "spacing": mca.spacing,
        "points": mca.n_points,
        "simplices": mca.n_simplices,
        "delaunay": mca.delaunay,
        "flat_simplices": mca.n_flat,
        "stats": {k: v for k, v in mca.stats.items() if k != "ladder"},
        "ladder": mca.stats.get("ladder"),
        "timings_s": mca.timings,
    }


def _counts(val: Any) -> dict[str, Any]:
    out = {c.name: c.count for c in val.checks}
    out.update(shells=val.metrics["shells"], faces=val.metrics["faces"], volume_mm3=val.metrics["volume_mm3"], printable=val.printable)
    return out


def _face_values(mesh: Mesh, pic: Mesh, over: dict[str, Any], thick: dict[str, Any] | None) -> tuple[np.ndarray, np.ndarray | None]:
    """The overhang flag and the wall thickness (mm) of each face of ``pic``, the analysis copy of ``mesh``."""
    centroids = pic.vertices[pic.faces].mean(axis=1)
    if len(pic.faces) == len(mesh.faces):
        over_faces = over["per_face"].astype(float)
    else:
        src = mesh.vertices[mesh.faces].mean(axis=1)
        over_faces = _face_values_from_points(centroids, src, over["per_face"].astype(float))
    walls = None if thick is None else _face_values_from_points(centroids, thick["points"], thick["thickness_mm"])
    return over_faces, walls


def _viewer(result: JobResult, pic: Mesh, faces: tuple[np.ndarray, np.ndarray | None]) -> dict[str, Any]:
    """The 3D view's data: the analysis copy with its face layers, as base64, and its caption."""
    from printprep.printer import THICKNESS_FACES
    from printprep.view.embed import face_layers, viewer_payload

    prof, mesh = result.job.profile, result.mesh
    over_faces, walls = faces
    layers = face_layers(over_faces, walls, prof.min_wall_mm)
    caption = (f"The part, {len(pic.faces):,} faces" + ("." if len(pic.faces) == len(mesh.faces) else
               f" (its {len(mesh.faces):,} faces decimated to at most {THICKNESS_FACES:,} for the view and the wall measure)."))
    labels = {"overhang": f"overhangs over {prof.overhang_angle_deg:g}° (red)"}
    if "thickness" in layers:
        labels["thickness"] = f"wall thickness (red: 0 mm, yellow: {prof.min_wall_mm:g} mm, green: {2 * prof.min_wall_mm:g} mm and over)"
    return {"payload": viewer_payload(pic, layers), "caption": caption, "layers": labels, "faces": len(pic.faces)}


def _pictures(result: JobResult, pic: Any, faces: tuple[np.ndarray, np.ndarray | None], dev: dict[str, Any] | None) -> dict[str, bytes]:
    prof, mesh = result.job.profile, result.mesh
    centroids = pic.vertices[pic.faces].mean(axis=1)
    figures: dict[str, dict[str, Any]] = {"views": {"title": f"{mesh.name} on {prof.name}"}}
    over_faces, walls = faces
    figures["overhang"] = {"face_values": over_faces, "cmap": "coolwarm", "vmin": 0, "vmax": 1,
                           "label": f"needs support (> {prof.overhang_angle_deg:g} deg)", "title": "overhangs (red)"}
    if walls is not None:
        figures["thickness"] = {"face_values": walls, "cmap": "RdYlGn", "vmin": 0, "vmax": 2 * prof.min_wall_mm,
                                "label": "wall thickness (mm)", "title": f"wall thickness (red: under {prof.min_wall_mm:g} mm)"}
    if dev is not None:
        values = _face_values_from_points(centroids, dev["points"], dev["distance_mm"])
        figures["deviation"] = {"face_values": values, "cmap": "magma_r", "vmin": 0, "vmax": max(dev["p95_mm"], 1e-9),
                                "label": "distance to scan (mm)", "title": "deviation from the scan"}
    return render_figures(pic, prof, figures)


def write_report(result: JobResult, html_path: Path, *, pictures: bool = True, analyses: Analyses | None = None) -> list[Path]:
    """Write ``<name>.html`` (images embedded) and ``<name>.json`` beside it, atomically."""
    html_path = Path(html_path)
    report, pngs, viewer = build_report(result, pictures=pictures, analyses=analyses)
    json_path = html_path.with_suffix(".json")
    embedded = {k: base64.b64encode(v).decode("ascii") for k, v in pngs.items()}
    page, record = render_html(report, embedded, viewer), dumps(report)  # both made before either is written
    with atomic_output(json_path) as tmp:
        tmp.write_text(record)
    with atomic_output(html_path) as tmp:
        tmp.write_text(page, encoding="utf-8")
    return [html_path, json_path]
