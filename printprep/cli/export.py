"""`printprep export`, `printprep run` and `printprep profiles`."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path
from typing import Annotated

import typer

from printprep.cli import app
from printprep.cli._common import (
    AcceptSmall,
    AcceptTruncated,
    Base,
    BaseNormal,
    Clean,
    Crop,
    LargestCluster,
    MaxFaces,
    NoSimplify,
    RemoveOutliers,
    RemovePlane,
    Shell,
    Smooth,
    Status,
    Tolerance,
    Units,
    base_direction,
    cleaning_options,
    handle_errors,
    out,
    profile_option_help,
    warn,
)
from printprep.errors import NotPrintable
from printprep.export import ORIENTATIONS, not_fitting_message
from printprep.pipeline import Job, run_job
from printprep.profiles import list_profiles, load_profile
from printprep.simplify import patch_note

profiles_app = typer.Typer(help="Printer profiles: list them, show one resolved.", no_args_is_help=True)
app.add_typer(profiles_app, name="profiles")


@profiles_app.command("list")
@handle_errors
def profiles_list() -> None:
    """Every bundled and user profile."""
    for name, where, label in list_profiles():
        out.print(f"{name:<24} {where:<8} {label}")


@profiles_app.command("show")
@handle_errors
def profiles_show(name: Annotated[str, typer.Argument(help="Profile name or .toml path.")]) -> None:
    """One profile with inheritance applied."""
    prof = load_profile(name)
    for key, value in prof.to_dict().items():
        out.print(f"{key:<24} {value}")


def _job(input_: Path, profile: str, out_dir: Path, units: Units, scale: float, alpha: str, orient: str,
         scale_to_fit: bool, max_points: int | None, voxel: float | None, thickness: float | None, **kw: object) -> Job:
    if orient not in ORIENTATIONS:
        from printprep.errors import InputError

        raise InputError(f"--orient {orient!r} is not one of {', '.join(ORIENTATIONS)}")
    return Job(input=input_, profile=load_profile(profile), out_dir=out_dir, units=units.value, scale=scale, alpha=alpha,
               orientation=orient, scale_to_fit=scale_to_fit, max_points=max_points, voxel=voxel, thickness=thickness,
               command=" ".join(shlex.quote(a) for a in ["printprep", *sys.argv[1:]]), **kw)  # type: ignore[arg-type]


def _summary(result: object) -> None:
    r = result  # JobResult
    m = r.validation.metrics  # type: ignore[attr-defined]
    out.print(f"part      {m['size_mm'][0]:.1f} x {m['size_mm'][1]:.1f} x {m['size_mm'][2]:.1f} mm, "
              f"volume {m['volume_mm3'] / 1000:.4g} cm^3, {m['faces']} faces, {m['shells']} shell(s)")
    if r.mca is not None:  # type: ignore[attr-defined]
        out.print(f"meshed    alpha {r.mca.alpha:.4g} ({r.mca.rule}) from {r.mca.n_points} points")  # type: ignore[attr-defined]
    sm, simp = r.input_info.get("smoothing") or {}, r.input_info.get("simplification") or {}  # type: ignore[attr-defined]
    if sm.get("done"):
        out.print(f"smoothed  noise {sm['noise']:.3g} mm; points moved {sm['moved_mean']:.3g} mm on average, at most {sm['moved_max']:.3g} mm")
    if simp.get("done"):
        tol = f" (tolerance {simp['tolerance']:.3g} mm)" if simp["tolerance"] else ""
        out.print(f"simplified {simp['faces_before']} -> {simp['faces_after']} faces, the surface moved {simp['deviation_max']:.3g} mm at most{tol}"
                  + patch_note(simp))
    elif "faces_tried" in simp or "manifold3d" in simp.get("why", ""):  # asked for and not done
        out.print(f"simplified no: {simp['why']}")
    if r.repair is not None and r.repair.steps:  # type: ignore[attr-defined]
        out.print(f"repaired  {', '.join(s.name for s in r.repair.steps)}")  # type: ignore[attr-defined]
    for c in r.printer:  # type: ignore[attr-defined]
        if not c.passed:
            out.print(f"printer   {c.name} FAIL: {c.detail}" + (f" ({c.advice})" if c.advice else ""))
    out.print(f"verdict   {r.verdict}")  # type: ignore[attr-defined]
    for p in r.written:  # type: ignore[attr-defined]
        out.print(f"wrote     {p}")
    warn(r.warnings)  # type: ignore[attr-defined]


def _finish(result: object) -> None:
    if not result.printable:  # type: ignore[attr-defined]
        pl = result.placement  # type: ignore[attr-defined]
        if not result.validation.printable or not all(c.passed for c in result.printer):  # type: ignore[attr-defined]
            raise NotPrintable(result.verdict)  # type: ignore[attr-defined]
        raise NotPrintable(not_fitting_message(pl, result.job.profile))  # type: ignore[attr-defined]


ORIENT_HELP = "as-is, flat (largest flat face down) or min-height."


@app.command()
@handle_errors
def export(
    input_: Annotated[Path, typer.Argument(metavar="INPUT", help="A mesh or a point cloud (meshed with --alpha auto).")],
    profile: Annotated[str, typer.Option(help=profile_option_help())],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output folder (created if missing).")],
    units: Annotated[Units, typer.Option(help="Units of the input.")] = Units.mm,
    scale: Annotated[float, typer.Option(help="Extra scale factor.")] = 1.0,
    scale_to_fit: Annotated[bool, typer.Option(help="Shrink the part to fit the printer if it is too large.")] = False,
    orient: Annotated[str, typer.Option(help=ORIENT_HELP)] = "as-is",
    alpha: Annotated[str, typer.Option(help="Alpha rule for clouds.")] = "auto",
    max_points: Annotated[int | None, typer.Option()] = None,
    voxel: Annotated[float | None, typer.Option()] = None,
    thickness: Annotated[float | None, typer.Option(help="Planar clouds: plate thickness (mm).")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q")] = False,
    accept_truncated: AcceptTruncated = False,
    base: Base = False,
    base_normal: BaseNormal = None,
    shell: Shell = None,
    accept_small: AcceptSmall = False,
    clean: Clean = False,
    remove_outliers: RemoveOutliers = False,
    remove_plane: RemovePlane = False,
    largest_cluster: LargestCluster = False,
    crop: Crop = None,
    smooth: Smooth = None,
    tolerance: Tolerance = None,
    max_faces: MaxFaces = None,
    no_simplify: NoSimplify = False,
) -> None:
    """Write print-ready files for a printer: mm, oriented, on the bed, in its preferred formats, with a JSON sidecar."""
    job = _job(input_, profile, output, units, scale, alpha, orient, scale_to_fit, max_points, voxel, thickness, report=False,
               accept_truncated=accept_truncated, base=base, base_normal=base_direction(base_normal, base), shell=shell, accept_small=accept_small,
               cleaning=cleaning_options(clean, remove_outliers, remove_plane, largest_cluster, crop),
               smooth=smooth, tolerance=tolerance, max_faces=max_faces, simplify=not no_simplify)
    with Status(quiet) as status:
        result = run_job(job, progress=status)
    _summary(result)
    _finish(result)


@app.command()
@handle_errors
def run(
    input_: Annotated[Path, typer.Argument(metavar="CLOUD_OR_MESH", help="A point cloud or a mesh.")],
    profile: Annotated[str, typer.Option(help=profile_option_help())] = "generic-fff",
    output: Annotated[Path, typer.Option("-o", "--output", help="Output folder (created if missing).")] = Path("out"),
    units: Annotated[Units, typer.Option(help="Units of the input.")] = Units.mm,
    scale: Annotated[float, typer.Option()] = 1.0,
    scale_to_fit: Annotated[bool, typer.Option()] = False,
    orient: Annotated[str, typer.Option(help=ORIENT_HELP)] = "as-is",
    alpha: Annotated[str, typer.Option(help="Alpha rule for clouds.")] = "auto",
    max_points: Annotated[int | None, typer.Option()] = None,
    voxel: Annotated[float | None, typer.Option()] = None,
    thickness: Annotated[float | None, typer.Option()] = None,
    pictures: Annotated[bool, typer.Option("--pictures/--no-pictures", help="Render pictures in the report.")] = True,
    quiet: Annotated[bool, typer.Option("--quiet", "-q")] = False,
    accept_truncated: AcceptTruncated = False,
    base: Base = False,
    base_normal: BaseNormal = None,
    shell: Shell = None,
    accept_small: AcceptSmall = False,
    clean: Clean = False,
    remove_outliers: RemoveOutliers = False,
    remove_plane: RemovePlane = False,
    largest_cluster: LargestCluster = False,
    crop: Crop = None,
    smooth: Smooth = None,
    tolerance: Tolerance = None,
    max_faces: MaxFaces = None,
    no_simplify: NoSimplify = False,
) -> None:
    """The whole job: mesh (clouds) -> repair (if needed) -> validate -> export -> QA report. Exit 0 printable, 3 not."""
    job = _job(input_, profile, output, units, scale, alpha, orient, scale_to_fit, max_points, voxel, thickness, pictures=pictures,
               accept_truncated=accept_truncated, base=base, base_normal=base_direction(base_normal, base), shell=shell, accept_small=accept_small,
               cleaning=cleaning_options(clean, remove_outliers, remove_plane, largest_cluster, crop),
               smooth=smooth, tolerance=tolerance, max_faces=max_faces, simplify=not no_simplify)
    with Status(quiet) as status:
        result = run_job(job, progress=status)
    _summary(result)
    _finish(result)
