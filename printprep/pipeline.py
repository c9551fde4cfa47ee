"""The whole job, shared by `printprep run` and `printprep batch`:

read -> mesh (clouds, auto alpha) -> repair (only where needed) -> validate ->
place on the printer's bed -> write the profile's formats -> QA report.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from printprep.errors import InputError
from printprep.export import prepare, write_outputs
from printprep.io import Cloud, check_complete, check_output_path, file_sha256, output_folder, read_input
from printprep.job import Job, JobResult, Progress
from printprep.mca import MCAResult, mesh_cloud, prepare_points
from printprep.mca.cleaning import clean_points
from printprep.mca.one_view import check_shell, make_relief, make_shell, wants_relief
from printprep.mca.smoothing import smoothed
from printprep.mca.tuning import RELIEF_BACK_MM
from printprep.mesh import Mesh
from printprep.printer import measure_walls, printer_checks
from printprep.repair import repair
from printprep.simplify import DEFAULT_ABOVE, printer_tolerance, simplify
from printprep.units import to_mm_factor
from printprep.validate import Validation, open_scan_check, scan_check, start_validation

__all__ = ["Job", "JobResult", "load_part", "run_job"]

LENGTHS = ("noise", "noise_sampled", "spacing", "moved_mean", "moved_p99", "moved_max")  # smoothing's lengths


def load_part(
    path: Path,
    *,
    units: str = "mm",
    scale: float = 1.0,
    alpha: str = "auto",
    max_points: int | None = None,
    voxel: float | None = None,
    thickness: float | None = None,
    progress: Progress | None = None,
    meanwhile: Callable[[], object] | None = None,
    accept_truncated: bool = False,
    cleaning: dict[str, Any] | None = None,
    smooth: bool | None = False,
    shell: float | None = None,
    base: float | None = None,
    base_normal: tuple[float, float, float] | None = None,
) -> tuple[Mesh, Cloud | None, MCAResult | None, dict[str, Any], dict[str, float]]:
    """Read a mesh or mesh a cloud; returns (mesh in mm, cloud or None, MCA result, input info, timings).
    ``meanwhile``: work for later, run in a thread while Qhull triangulates a cloud. ``smooth``: smooth a
    cloud's points first (None: if it reads as noisy, ``mca.smoothing.wants_smoothing``). ``shell``: a cloud's
    solid made a shell this thick (mm) behind its scanned surface (``mca.one_view.make_shell``); ``base``: a
    cloud scanned from one side made a relief with a flat back this far (mm) behind its deepest point
    (``mca.one_view.make_relief``), facing ``base_normal`` when given."""
    if not np.isfinite(scale) or scale <= 0:
        raise InputError(f"--scale {scale:g} must be a positive number")
    factor = to_mm_factor(units) * scale
    timings: dict[str, float] = {}
    t = time.perf_counter()
    mesh, cloud, fmt = read_input(path)
    timings["load"] = time.perf_counter() - t
    truncated = mesh.truncated if mesh is not None else None
    check_complete(path, truncated, accept=accept_truncated)
    info: dict[str, Any] = {"file": str(path), "format": fmt, "units": units, "scale": scale, "kind": "mesh" if mesh else "cloud",
                            "truncated": truncated}
    mca = None
    if cloud is not None:
        raw, cleaned = clean_points(cloud.points, **(cleaning or {})) if cleaning else (cloud.points, None)
        points, thin = prepare_points(raw, max_points=max_points, voxel=voxel)
        info["cleaning"] = cleaned
        t = time.perf_counter()
        points, sm = smoothed(points, smooth, progress)
        info["smoothing"] = {k: v * factor if k in LENGTHS else v for k, v in sm.items()}  # lengths in mm
        if sm["done"]:
            timings["smooth"] = time.perf_counter() - t
        info.update(points_in_file=cloud.n_read, points=len(cloud.points), nan_rows_dropped=cloud.n_nonfinite,
                    duplicates_merged=cloud.n_duplicates, thinning=thin, bounds=cloud.bounds.tolist(),
                    organized=cloud.organized)
        mca = mesh_cloud(points, alpha=alpha, thickness=thickness / factor if thickness else None, progress=progress,
                         name=path.stem, meanwhile=meanwhile)
        if shell is not None:
            if progress:
                progress(f"making a shell {shell:g} mm thick behind the scanned surface")
            mca = make_shell(mca, points, shell / factor, factor)
            info["shell"] = {k: v * factor if k in ("thickness", "cell") else v for k, v in mca.stats["shell"].items()}
            info["shell"]["measured"] = {k: v * factor if k != "samples" else v for k, v in mca.stats["shell"]["measured"].items()}
            if "relief" in info["shell"]:
                info["shell"]["relief"] = _relief_mm(info["shell"]["relief"], factor)
        elif base is not None and wants_relief(mca.stats, base_normal):
            if progress:
                progress("closing the scan with walls to a flat back")
            mca = make_relief(mca, points, base / factor, factor, direction=base_normal)
            info["relief"] = _relief_mm(mca.stats["relief"], factor)
        timings.update({f"mca_{k}": v for k, v in mca.timings.items()})
        mesh = mca.mesh
    assert mesh is not None
    if cloud is None and shell is not None:
        raise InputError(f"{path.name} is a mesh: --shell makes a shell from a scanned point cloud")
    if cloud is None:
        info.update(vertices=len(mesh.vertices), faces=len(mesh.faces), bounds=mesh.bounds.tolist(), reader_warnings=list(mesh.warnings))
    mesh = Mesh(mesh.vertices * factor, mesh.faces, mesh.name or path.stem, list(mesh.warnings))
    return mesh, cloud, mca, info, timings


def _relief_mm(made: dict[str, Any], factor: float) -> dict[str, Any]:
    """``make_relief``'s account of a relief (cloud units) with its lengths in mm."""
    return {**made, "back": made["back"] * factor, "jittered": [made["jittered"][0], made["jittered"][1] * factor]}


def run_job(job: Job, *, progress: Progress | None = None) -> JobResult:
    """Run the whole job; raises only for bad input or a failed backend (verdicts are in the result)."""
    say = progress or (lambda _: None)
    check_shell(job.shell, base=job.base, min_wall_mm=job.profile.min_wall_mm)
    output_folder(job.out_dir)
    check_output_path(job.out_dir / f"{job.input.stem}.json", inputs=[job.input])
    if job.report_path is not None:
        check_output_path(job.report_path, inputs=[job.input] + ([job.reference_cloud] if job.reference_cloud else []))
    say(f"reading {job.input.name}")
    mesh, cloud, mca, info, timings = load_part(
        job.input, units=job.units, scale=job.scale, alpha=job.alpha, max_points=job.max_points,
        voxel=job.voxel, thickness=job.thickness, progress=say, meanwhile=_later_imports if job.report else None,
        accept_truncated=job.accept_truncated, cleaning=job.cleaning, smooth=job.smooth, shell=job.shell,
        base=max(RELIEF_BACK_MM, job.profile.min_wall_mm) if job.base else None, base_normal=job.base_normal,
    )
    info["sha256"] = job.input_sha256 or file_sha256(job.input)
    if job.shown_as:
        info["file"] = job.shown_as
    warnings = list(mca.warnings) if mca else list(mesh.warnings)
    if job.simplify:
        t = time.perf_counter()
        say("simplifying")
        mesh, info["simplification"] = simplify(mesh, tolerance=job.tolerance or printer_tolerance(job.profile), max_faces=job.max_faces,
                                                above=DEFAULT_ABOVE if job.tolerance is None else 0)
        timings["simplify"] = time.perf_counter() - t
    t = time.perf_counter()
    say("validating")
    pending = start_validation(mesh)
    # While PyMeshLab validates in its child (the other core), place the part and measure it
    # for the report, as if it will pass (manifold3d already took it as a solid); thrown away
    # if it needs repair after all (a different mesh).
    try:
        early = _place_and_measure(job, mesh, cloud, mca, timings, pending.solid) if job.report and pending.solid is not None else None
    except BaseException:  # Ctrl-C or SIGTERM meanwhile: stop the child too
        pending.cancel()
        raise
    val = pending.result()
    rep = None
    timings["validate"] = time.perf_counter() - t - timings.get("report_analyses", 0.0)
    if not val.printable:
        early = None
        t = time.perf_counter()
        mesh, rep = repair(mesh, progress=say)
        val = rep.after
        timings["repair"] = time.perf_counter() - t
    if mca is not None and "fidelity" in mca.stats:  # a part made from a scan must be the scanned part
        val.checks.append(scan_check(mca.stats["fidelity"], to_mm_factor(job.units) * job.scale))
        if (one_view := open_scan_check(mca.stats, job.base)) is not None:
            val.checks.append(one_view)
    t = time.perf_counter()
    if early is not None:
        placed, placement, analyses = early
    else:
        placed, placement = prepare(mesh, job.profile, orientation=job.orientation, scale_to_fit=job.scale_to_fit, down=_back(job, mca))
        analyses = None
    _move_metrics(val, placed, np.asarray(placement.transform))
    say("checking what the printer can print")
    walls = analyses.thick if analyses is not None else (measure_walls(placed, job.profile) if val.printable else None)
    printer = printer_checks(placed, job.profile, thickness=walls, units_given=job.units != "mm" or job.scale != 1.0 or job.scale_to_fit,
                             accept_small=job.accept_small, orientation=job.orientation)
    warnings += [f"{c.name}: {c.detail}" + (f" ({c.advice})" if c.advice else "") for c in printer if c.status == "warn"]
    result = JobResult(job, placed, cloud, mca, rep, val, placement, timings=timings, input_info=info, warnings=warnings, printer=printer)
    written: list[Path] = []
    if result.printable and job.export:
        say("writing print files")
        written = write_outputs(placed, job.profile, job.out_dir, stem=job.input.stem, sidecar=sidecar(result), formats=job.formats)
    timings["export"] = time.perf_counter() - t
    result.written = written
    if job.report:
        from printprep.report import write_report

        t = time.perf_counter()
        say("writing the QA report")
        html = job.report_path or job.out_dir / f"{job.input.stem}.report.html"
        result.written += write_report(result, html, pictures=job.pictures, analyses=analyses)
        timings["report"] = time.perf_counter() - t
    return result


def _later_imports() -> None:
    """What the report will import, imported while Qhull runs on the other core (trimesh alone
    takes 0.45 s). Not PyMeshLab: imported outside the main thread, its Qt libraries corrupted
    the heap at interpreter exit in 1 run of 10 ("malloc_consolidate(): unaligned fastbin chunk
    detected"); the forked children import it themselves."""
    import trimesh  # noqa: F401

    import printprep.report  # noqa: F401


def _back(job: Job, mca: MCAResult | None) -> np.ndarray | None:
    """The direction a relief (``--base``) stands on, its flat back, when the job keeps the part as it is."""
    if mca is None or "relief" not in mca.stats or job.orientation != "as-is":
        return None
    return -np.asarray(mca.stats["relief"]["direction"])


def _place_and_measure(job: Job, mesh: Mesh, cloud: Cloud | None, mca: MCAResult | None, timings: dict[str, float],
                       solid: Any) -> tuple[Mesh, Any, Any] | None:
    """(placed mesh, placement, report analyses), or None when placing fails (the normal path,
    after validation and repair, then says why). ``solid``: the mesh's manifold3d.Manifold from
    validation; moved with the part, it saves building it again."""
    from printprep.report import analyse_part, reference_points

    t = time.perf_counter()
    try:
        placed, placement = prepare(mesh, job.profile, orientation=job.orientation, scale_to_fit=job.scale_to_fit, down=_back(job, mca))
        reference = reference_points(job, cloud, placement.transform)
        moved = solid.transform(np.asarray(placement.transform, float)[:3, :4])
        analyses = analyse_part(placed, job.profile, reference, walls=True, solid=moved)
    except Exception:  # noqa: BLE001 - speculative work: any failure is met again on the normal path
        return None
    finally:
        timings["report_analyses"] = time.perf_counter() - t
    return placed, placement, analyses


def _move_metrics(val: Validation, placed: Mesh, transform: np.ndarray) -> None:
    """The geometry of the part as placed on the bed (what the written files hold)."""
    m = val.metrics
    b = placed.bounds
    m["bbox_min_mm"], m["bbox_max_mm"], m["size_mm"] = b[0].tolist(), b[1].tolist(), (b[1] - b[0]).tolist()
    m["center_of_mass_mm"] = (transform[:3, :3] @ np.asarray(m["center_of_mass_mm"]) + transform[:3, 3]).tolist()
    scale3 = abs(np.linalg.det(transform[:3, :3]))
    for key in ("volume_mm3", "manifold_volume_mm3"):
        m[key] = m[key] * scale3
    m["area_mm2"] *= scale3 ** (2 / 3)  # a rotation and a uniform scale
    for shell in val.shells:
        shell["volume_mm3"] *= scale3


def sidecar(result: JobResult) -> dict[str, Any]:
    """The JSON that travels next to the print files."""
    from printprep import __version__

    m = result.validation.metrics
    volume_cm3 = m["volume_mm3"] / 1000.0
    prof = result.job.profile
    return {
        "profile": prof.id,
        "printer": prof.name,
        "transform": result.placement.transform,
        "origin": prof.origin,
        "volume_mm3": m["volume_mm3"],
        "bbox_mm": result.placement.bounds_mm,
        "mass_g": volume_cm3 * prof.density_g_cm3,
        "material": prof.material_name,
        "verdict": result.verdict,
        "printable": result.printable,
        "alpha": None if result.mca is None else {"rule": result.mca.rule, "value": result.mca.alpha, "units": result.job.units},
        "truncated_input": result.input_info.get("truncated"),
        "printer_checks": [c.to_dict() for c in result.printer],
        "smoothing": result.input_info.get("smoothing"),
        "simplification": result.input_info.get("simplification"),
        "shell": result.input_info.get("shell"),
        "relief": result.input_info.get("relief"),
        "source": {"file": Path(result.input_info["file"]).name, "sha256": result.input_info.get("sha256")},
        "printprep": __version__,
    }
