"""`printprep validate` and `printprep repair`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from printprep.cli import app
from printprep.cli._common import (
    AcceptSmall,
    AcceptTruncated,
    Status,
    Units,
    handle_errors,
    out,
    profile_option_help,
    warn,
)
from printprep.errors import NotPrintable
from printprep.export import prepare
from printprep.io import check_complete, check_output_path, read_mesh, write_mesh
from printprep.jsonio import dumps
from printprep.mesh import Mesh
from printprep.printer import PrinterCheck, measure_walls, printer_checks
from printprep.profiles import load_profile
from printprep.repair import MAX_HOLE_EDGES, MERGE_TOLERANCE, MIN_SHELL_SHARE, repair
from printprep.units import to_mm_factor
from printprep.validate import Validation, validate


def _load_mm(path: Path, units: Units, accept_truncated: bool) -> tuple[Mesh, str]:
    m, kind = read_mesh(path)
    check_complete(path, m.truncated, accept=accept_truncated)
    return Mesh(m.vertices * to_mm_factor(units.value), m.faces, m.name, m.warnings, m.truncated), kind


def _print_validation(val: Validation) -> None:
    out.print(f"{'check':<24} {'count':>8}  result")
    for c in val.checks:
        out.print(f"{c.name:<24} {c.count:>8}  {'pass' if c.passed else 'FAIL'}  {c.detail}")
    m = val.metrics
    out.print(f"volume    {m['volume_mm3']:.6g} mm^3   area {m['area_mm2']:.6g} mm^2")
    out.print(f"size      {m['size_mm'][0]:.4g} x {m['size_mm'][1]:.4g} x {m['size_mm'][2]:.4g} mm   "
              f"bbox {[round(x, 4) for x in m['bbox_min_mm']]} .. {[round(x, 4) for x in m['bbox_max_mm']]}")
    out.print(f"centre    {[round(x, 4) for x in m['center_of_mass_mm']]} mm (centre of mass)")
    out.print(f"shells    {m['shells']}   genus {m['genus']}   Euler characteristic {m['euler_characteristic']}")


@app.command(name="validate")
@handle_errors
def validate_cmd(
    mesh: Annotated[Path, typer.Argument(help="The mesh to check (.stl .obj .ply .off .3mf).")],
    profile: Annotated[str | None, typer.Option(help=profile_option_help())] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON (schema printprep.validation/2).")] = False,
    units: Annotated[Units, typer.Option(help="Units of the file.")] = Units.mm,
    accept_truncated: AcceptTruncated = False,
    accept_small: AcceptSmall = False,
) -> None:
    """Is the mesh printable? Every check with its count; with --profile, what that printer can print too. Exit 0 printable, 3 not."""
    part, kind = _load_mm(mesh, units, accept_truncated)
    val = validate(part)
    doc = {"file": str(mesh), "format": kind, "truncated": part.truncated, **val.to_dict()}
    fits = True
    printer: list[PrinterCheck] = []
    if profile:
        prof = load_profile(profile)
        placed, pl = prepare(part, prof)
        fits = pl.fits
        printer = printer_checks(placed, prof, thickness=measure_walls(placed, prof) if val.printable else None,
                                 units_given=units != Units.mm, accept_small=accept_small)
        doc["profile"] = {"name": prof.id, "fits": pl.fits, "placement": pl.to_dict(), "checks": [c.to_dict() for c in printer]}
    if as_json:
        typer.echo(dumps(doc))
    else:
        out.print(f"file      {mesh} ({kind})")
        _print_validation(val)
        if profile:
            from printprep.export import not_fitting_message

            out.print(f"printer   {prof.name}: {'fits' if fits else not_fitting_message(pl, prof)}")
            for c in printer:
                out.print(f"{c.name:<24} {'':>8}  {c.status.upper() if c.status != 'pass' else 'pass'}  {c.detail}"
                          + (f" ({c.advice})" if c.advice and c.status != "pass" else ""))
        warn(part.warnings)
    if not val.printable or not fits or not all(c.passed for c in printer):
        reasons = [c.name for c in val.failed] + ([] if fits else [f"does not fit {profile}"]) + [c.name for c in printer if not c.passed]
        raise NotPrintable(f"{mesh} is not printable: {', '.join(reasons)}")
    if not as_json:
        out.print("verdict   printable")


@app.command(name="repair")
@handle_errors
def repair_cmd(
    mesh: Annotated[Path, typer.Argument(help="The mesh to repair; it is never modified.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Where to write the repaired mesh.")],
    merge_tolerance: Annotated[float, typer.Option(help="Merge vertices closer than this share of the bounding-box diagonal.")] = MERGE_TOLERANCE,
    max_hole_edges: Annotated[int, typer.Option(help="Close holes up to this many edges.")] = MAX_HOLE_EDGES,
    min_shell: Annotated[float, typer.Option(help="Drop floating shells under this share of the largest.")] = MIN_SHELL_SHARE,
    wrap: Annotated[bool, typer.Option("--wrap", help="Last resort: CGAL alpha wrap (watertight; changes the surface).")] = False,
    wrap_alpha: Annotated[float | None, typer.Option(help="Alpha of the wrap in mm (default 1% of the diagonal).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the repair report as JSON.")] = False,
    units: Annotated[Units, typer.Option(help="Units of the file; the output is in mm.")] = Units.mm,
    ascii_stl: Annotated[bool, typer.Option("--ascii", help="Write ASCII STL.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q")] = False,
    accept_truncated: AcceptTruncated = False,
) -> None:
    """Repair a mesh with the least change that makes it printable; report every step."""
    check_output_path(output, inputs=[mesh])
    part, _ = _load_mm(mesh, units, accept_truncated)
    with Status(quiet) as status:
        fixed, rep = repair(part, merge_tolerance=merge_tolerance, max_hole_edges=max_hole_edges,
                            min_shell_share=min_shell, wrap=wrap, wrap_alpha=wrap_alpha, progress=status)
    if as_json:
        typer.echo(dumps({"file": str(mesh), "output": str(output), "truncated": part.truncated, **rep.to_dict()}))
    else:
        b, a = rep.before.metrics, rep.after.metrics
        out.print(f"{'':<22}{'before':>14}{'after':>14}")
        for label, key in (("facets", "faces"), ("shells", "shells"), ("volume mm^3", "volume_mm3")):
            out.print(f"{label:<22}{b[key]:>14.6g}{a[key]:>14.6g}")
        for c_b, c_a in zip(rep.before.checks, rep.after.checks, strict=True):
            out.print(f"{c_b.name:<22}{c_b.count:>14}{c_a.count:>14}")
        for s in rep.steps:
            changes = ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in s.changes.items())
            out.print(f"step {s.name:<10} {s.action}" + (f" ({changes})" if changes else ""))
        if not rep.steps:
            out.print("the mesh was already printable: written unchanged")
        warn(part.warnings)
    if not rep.after.printable:
        raise NotPrintable(
            f"still not printable after repair: {', '.join(c.name for c in rep.after.failed)}; nothing was written"
            + ("" if wrap else " (try --wrap)")
        )
    write_mesh(fixed, output, "stl-ascii" if ascii_stl else None)
    if not as_json:
        out.print(f"wrote     {output}")
