"""`printprep mesh` and `printprep alphas`: the MCA on a point cloud."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from printprep.cli import app
from printprep.cli._common import (
    SMOOTH_HELP,
    Base,
    BaseNormal,
    Clean,
    Crop,
    LargestCluster,
    MaxFaces,
    RemoveOutliers,
    RemovePlane,
    Shell,
    Status,
    Tolerance,
    Units,
    base_direction,
    cleaning_options,
    handle_errors,
    out,
    warn,
)
from printprep.errors import InputError, NotPrintable
from printprep.io import WRITE_FORMATS, check_output_path, read_cloud, write_mesh
from printprep.mca import analyse, extract, prepare_points, uses_solid
from printprep.mca.cleaning import clean_points
from printprep.mca.delaunay import ENGINE_NAMES, engine_note
from printprep.mca.one_view import check_shell, make_relief, make_shell, wants_relief
from printprep.mca.smoothing import smoothed
from printprep.mca.tuning import RELIEF_BACK_MM
from printprep.mesh import Mesh
from printprep.simplify import patch_note, simplify
from printprep.units import to_mm_factor
from printprep.validate import cloud_verdict, validate

ALPHA_HELP = (
    "auto (default: a closed solid), median (the paper), all-points, one-region, qX (a quantile, e.g. q0.9), "
    "or a radius in the cloud's units between the spectrum's minimum and maximum."
)


def _format_for(path: Path, fmt: str | None) -> str:
    if fmt:
        if fmt not in WRITE_FORMATS:
            raise InputError(f"--format {fmt!r} is not one of {', '.join(WRITE_FORMATS)}")
        return fmt
    ext = path.suffix.lower()
    return {".stl": "stl-binary", ".3mf": "3mf", ".ply": "ply", ".obj": "obj", ".off": "off"}.get(ext) or _bad_ext(path)


def _bad_ext(path: Path) -> str:
    raise InputError(f"{path}: cannot tell the output format from {path.suffix!r}; use .stl, .3mf, .ply, .obj, .off or --format")


@app.command()
@handle_errors
def mesh(
    cloud: Annotated[Path, typer.Argument(help="The point cloud (.xyz .txt .csv .pts .asc .ply .pcd .obj .off .npy).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="The mesh to write (.stl .3mf .ply .obj .off).")],
    alpha: Annotated[str, typer.Option(help=ALPHA_HELP)] = "auto",
    solid: Annotated[bool | None, typer.Option("--solid/--paper", help="Carve a closed 2-manifold solid (default for auto) or keep the paper's surface exactly (default for the other rules).")] = None,
    hole_threshold: Annotated[float, typer.Option(help="Fill enclosed voids up to this volume (cloud units cubed).")] = 0.0,
    region_threshold: Annotated[float | None, typer.Option(help="Drop regions smaller than this volume (cloud units cubed).")] = None,
    thickness: Annotated[float | None, typer.Option(help="Planar clouds: extrude into a plate this thick (mm).")] = None,
    max_points: Annotated[int | None, typer.Option(help="Keep at most this many points (random, fixed seed).")] = None,
    voxel: Annotated[float | None, typer.Option(help="Keep one point per voxel of this size (cloud units).")] = None,
    units: Annotated[Units, typer.Option(help="Units of the cloud; the mesh is written in mm.")] = Units.mm,
    fmt: Annotated[str | None, typer.Option("--format", help=f"Output format: {', '.join(WRITE_FORMATS)}.")] = None,
    ascii_stl: Annotated[bool, typer.Option("--ascii", help="Write ASCII STL, as the paper does.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress output.")] = False,
    base: Base = False,
    base_normal: BaseNormal = None,
    shell: Shell = None,
    clean: Clean = False,
    remove_outliers: RemoveOutliers = False,
    remove_plane: RemovePlane = False,
    largest_cluster: LargestCluster = False,
    crop: Crop = None,
    smooth: Annotated[bool, typer.Option("--smooth", help=SMOOTH_HELP)] = False,
    tolerance: Tolerance = None,
    max_faces: MaxFaces = None,
) -> None:
    """Mesh a point cloud with the MCA into a surface (default: a watertight solid)."""
    kind = "stl-ascii" if ascii_stl else _format_for(output, fmt)
    check_output_path(output, inputs=[cloud])
    check_shell(shell, base=base)
    facing = base_direction(base_normal, base)
    c = read_cloud(cloud)
    options = cleaning_options(clean, remove_outliers, remove_plane, largest_cluster, crop)
    raw, cleaned = clean_points(c.points, **options) if options else (c.points, None)
    points, thin = prepare_points(raw, max_points=max_points, voxel=voxel)
    factor = to_mm_factor(units.value)
    with Status(quiet) as status:
        points, smoothing = smoothed(points, smooth, status)
        an = analyse(points, progress=status, carving=uses_solid(alpha, solid), alpha=alpha)
        res = extract(an, alpha=alpha, solid=solid, hole_threshold=hole_threshold, region_threshold=region_threshold,
                      thickness=thickness / factor if thickness else None, progress=status, name=cloud.stem)
        if shell is not None:
            status(f"making a shell {shell:g} mm thick behind the scanned surface")
            res = make_shell(res, points, shell / factor, factor)
        elif base and wants_relief(res.stats, facing):
            status("closing the scan with walls to a flat back")
            res = make_relief(res, points, RELIEF_BACK_MM / factor, factor, direction=facing)
        part = Mesh(res.mesh.vertices * factor, res.mesh.faces, cloud.stem)
        simplified: dict = {}
        if tolerance is not None or max_faces is not None:
            status("simplifying")
            part, simplified = simplify(part, tolerance=tolerance, max_faces=max_faces)
        status("checking the result")
        val, one_view = cloud_verdict(part, res.stats, factor, base=base)
        if one_view is not None and not one_view.passed:  # no lump is written for a one-sided scan
            warn(res.warnings)
            raise NotPrintable(f"{cloud}: {one_view.detail}; nothing was written. Try: printprep mesh {cloud} -o {output} --base "
                               f"(a relief with a flat back, as for a bust), or printprep mesh {cloud} -o {output} --shell 2 "
                               "(a shell 2 mm thick behind the scanned surface)")
        write_mesh(part, output, kind)
    spec = res.spectrum
    if cleaned is not None:
        out.print("cleaned   " + ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in cleaned.items() if isinstance(v, int) and k not in ("before", "after"))
                  + f": {cleaned['before']} -> {cleaned['after']} points")
    out.print(f"points    {len(points)} meshed ({c.n_read} in the file; {c.n_nonfinite} NaN rows dropped, "
              f"{c.n_duplicates} duplicates merged{'; thinned from ' + str(thin['before']) if thin['after'] != thin['before'] else ''})")
    out.print(f"{'2D' if res.planar else '3D'}        {res.n_simplices} {'triangles (planar cloud)' if res.planar else 'tetrahedra'} ({res.n_flat} flat excluded; Delaunay by {ENGINE_NAMES[res.delaunay]})")
    if not res.planar and (note := engine_note(res.delaunay)) is not None:
        out.print(f"note      {note}")
    out.print(f"alpha     {res.alpha:.6g} {units.value} ({res.rule}; spectrum {spec['min']:.4g} .. {spec['max']:.4g}, median {spec['median']:.4g}, a radius in the cloud's units)")
    if res.solid_rule:
        kind_of = "triangles" if res.planar else "tetrahedra"
        steps = [f"{what} {res.stats[key]}" for key, what in (
            ("simplices_in_pockets", "carved in pockets"), ("simplices_in_creases", "carved in creases"),
            ("simplices_flipped", "flipped for a 2-manifold"), ("simplices_uncovered", "removed to uncover buried points"),
            ("simplices_tunnelled", "changed to open notches to buried points"),
        ) if key in res.stats]
        how = "sealed by a minimum cut (unscanned openings)" if res.stats.get("sealed_by_cut") else "carved from outside at alpha"
        out.print(f"solid     {how}; {kind_of} {', '.join(steps)}")
        if "fidelity" in res.stats:
            fid = res.stats["fidelity"]
            out.print(f"scan      {fid['points'] - fid['points_off']} of {fid['points']} points within {fid['tolerance'] * factor:.3g} mm "
                      f"of the surface; {fid['unscanned_share']:.1%} of the surface ({fid['unscanned_area'] * factor**2:.4g} mm^2) "
                      "spans what was not scanned")
    if "shell" in res.stats:
        sh = res.stats["shell"]
        th = {k: v * factor for k, v in sh["measured"].items() if k != "samples"}
        out.print(f"shell     {shell:g} mm behind the scanned surface: measured {th['median']:.3g} mm (5-95%: {th['p5']:.3g}-{th['p95']:.3g} mm; "
                  f"thinner where the part itself is); {sh['cavities_filled']} cavities filled, {sh['bodies_dropped']} crumbs dropped"
                  + (f"; crossing faces resolved by the repair ladder ({', '.join(sh['repaired'])})" if sh["repaired"] else ""))
        if "relief" in sh:
            rl = sh["relief"]
            out.print(f"          cut from the scan's relief seen along ({', '.join(f'{c:.3f}' for c in rl['direction'])}), not from its solid "
                      f"(a lid across its concavities); {rl['points_left_out']} points left out of the relief's footprint")
    if "relief" in res.stats:
        rl = res.stats["relief"]
        out.print(f"relief    seen along ({', '.join(f'{c:.3f}' for c in rl['direction'])}{', as given' if rl['direction_given'] else ''}): walls from the scan's rim to a flat back "
                  f"{rl['back'] * factor:.3g} mm behind its deepest point; footprint carved at {rl['footprint_radius']:g} spacings, "
                  f"{rl['points_left_out']} points left out of it" + (f"; {rl['jittered'][0]} vertices moved up to {rl['jittered'][1] * factor:.2g} mm "
                  "along the view (exactly coplanar facets, which PyMeshLab's float test misreads)" if rl["jittered"][0] else ""))
    if smoothing["done"]:
        out.print(f"smoothed  noise {smoothing['noise'] * factor:.3g} mm; points moved {smoothing['moved_mean'] * factor:.3g} mm on average, "
                  f"at most {smoothing['moved_max'] * factor:.3g} mm")
    if simplified.get("done"):
        out.print(f"simplified {simplified['faces_before']} -> {simplified['faces_after']} faces; the surface moved {simplified['deviation_max']:.3g} mm at most"
                  + ("" if simplified["within_tolerance"] else f", more than --tolerance {tolerance:g}") + patch_note(simplified))
    elif simplified:
        out.print(f"simplified no: {simplified['why']}")
    out.print(f"surface   {len(part.faces)} faces, {val.metrics['shells']} shell(s), volume {val.metrics['volume_mm3']:.6g} mm^3")
    out.print(f"printable {'yes' if val.printable else 'no: ' + ', '.join(ch.name for ch in val.failed)}")
    out.print(f"wrote     {output} ({kind})")
    times = ", ".join(f"{k} {v:.2f} s" for k, v in res.timings.items())
    out.print(f"time      {times}")
    warn(res.warnings)
    if not val.printable:
        hint = "--thickness T extrudes the planar cloud into a plate" if res.planar else "--alpha auto (or --solid) gives a closed solid"
        raise NotPrintable(f"{output} was written as asked, but it is not printable ({', '.join(ch.name for ch in val.failed)}); {hint}")


@app.command()
@handle_errors
def alphas(
    cloud: Annotated[Path, typer.Argument(help="The point cloud.")],
    preview: Annotated[Path | None, typer.Option(help="Write a PNG with the candidates side by side.")] = None,
    max_points: Annotated[int | None, typer.Option(help="Keep at most this many points.")] = None,
    voxel: Annotated[float | None, typer.Option(help="Keep one point per voxel of this size.")] = None,
    units: Annotated[Units, typer.Option(help="Units of the cloud.")] = Units.mm,
    quiet: Annotated[bool, typer.Option("--quiet", "-q")] = False,
) -> None:
    """The alpha spectrum and what each candidate alpha gives, to choose by numbers or by eye."""
    if preview is not None:
        check_output_path(preview, inputs=[cloud])
    c = read_cloud(cloud)
    points, _ = prepare_points(c.points, max_points=max_points, voxel=voxel)
    factor = to_mm_factor(units.value)
    rows = []
    meshes = []
    with Status(quiet) as status:
        an = analyse(points, progress=status)
        spec = an.spec
        candidates = [("auto", None), ("median", False), ("all-points", False), ("one-region", False),
                      ("q0.75", False), ("q0.9", False), ("q0.95", False)]
        for rule, solid in candidates:
            status(f"alpha {rule}")
            res = extract(an, alpha=rule, solid=solid)
            part = Mesh(res.mesh.vertices * factor, res.mesh.faces, rule)
            val = validate(part, self_intersections=False)
            closed = val.count("boundary_edges") == 0 and val.count("non_manifold_edges") == 0
            rows.append((rule, res.alpha, len(part.faces), val.metrics["shells"], closed, val.printable, val.metrics["volume_mm3"]))
            meshes.append((f"{rule}  alpha {res.alpha:.3g}", part))
    out.print(f"spectrum  min {spec.min:.6g}  median {spec.median:.6g}  max {spec.max:.6g}  ({units.value}, a radius; {len(spec.radii)} simplices)")
    out.print(f"{'rule':<11} {'alpha':>11} {'faces':>9} {'shells':>7} {'watertight':>10} {'printable':>9} {'volume mm^3':>14}")
    for rule, a, nf, sh, closed, ok, vol in rows:
        out.print(f"{rule:<11} {a:>11.5g} {nf:>9} {sh:>7} {'yes' if closed else 'no':>10} {'yes' if ok else 'no':>9} {vol:>14.6g}")
    if preview is not None:
        _preview_sheet(meshes, preview)
        out.print(f"wrote     {preview}")


def _preview_sheet(meshes: list[tuple[str, Mesh]], path: Path) -> None:
    from printprep.io.atomic import atomic_output
    from printprep.report.pictures import picture_mesh, render_views

    panels = [render_views(picture_mesh(m, 20000), views=("iso",), size_px=(360, 320), title=label) for label, m in meshes]
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    images = [plt.imread(io.BytesIO(p)) for p in panels]
    cols = 4
    rows = int(np.ceil(len(images) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(cols * 3.6, rows * 3.2), dpi=100)
    for ax in np.ravel(axes):
        ax.axis("off")
    for ax, img in zip(np.ravel(axes), images, strict=False):
        ax.imshow(img)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
