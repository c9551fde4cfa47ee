"""`printprep report` and `printprep batch`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from printprep.cli import app
from printprep.cli._common import (
    AcceptTruncated,
    Status,
    Units,
    handle_errors,
    out,
    profile_option_help,
    warn,
)
from printprep.cli.export import _job
from printprep.errors import InputError
from printprep.io import output_folder
from printprep.pipeline import run_job


@app.command()
@handle_errors
def report(
    input_: Annotated[Path, typer.Argument(metavar="INPUT", help="A mesh or a point cloud.")],
    profile: Annotated[str, typer.Option(help=profile_option_help())],
    output: Annotated[Path, typer.Option("-o", "--output", help="The HTML report to write (the JSON goes beside it).")],
    cloud: Annotated[Path | None, typer.Option(help="The scan the mesh came from, for the deviation check.")] = None,
    units: Annotated[Units, typer.Option()] = Units.mm,
    scale: Annotated[float, typer.Option()] = 1.0,
    orient: Annotated[str, typer.Option()] = "as-is",
    alpha: Annotated[str, typer.Option()] = "auto",
    pictures: Annotated[bool, typer.Option("--pictures/--no-pictures")] = True,
    quiet: Annotated[bool, typer.Option("--quiet", "-q")] = False,
    accept_truncated: AcceptTruncated = False,
) -> None:
    """A QA report (HTML + JSON) for a part on a printer; writes no print files."""
    if output.suffix.lower() not in (".html", ".htm"):
        raise InputError(f"{output}: the report is an .html file")
    job = _job(input_, profile, output.parent if str(output.parent) else Path("."), units, scale, alpha, orient, False,
               None, None, None, export=False, pictures=pictures, reference_cloud=cloud, report_path=output,
               accept_truncated=accept_truncated, simplify=False, smooth=False)  # the report is of the file as it is
    with Status(quiet) as status:
        result = run_job(job, progress=status)
    out.print(f"verdict   {result.verdict}")
    for p in result.written:
        out.print(f"wrote     {p}")
    warn(result.warnings)


@app.command()
@handle_errors
def batch(
    folder: Annotated[Path, typer.Argument(help="A folder of clouds and meshes.")],
    profile: Annotated[str, typer.Option(help=profile_option_help())],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output folder (created if missing).")],
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="Parallel processes.")] = 2,
    units: Annotated[Units, typer.Option()] = Units.mm,
    pictures: Annotated[bool, typer.Option("--pictures/--no-pictures")] = True,
    quiet: Annotated[bool, typer.Option("--quiet", "-q")] = False,
    accept_truncated: AcceptTruncated = False,
    scheduler: Annotated[str | None, typer.Option(help="Run on a running Dask scheduler (e.g. tcp://10.0.0.5:8786); needs the cluster extra.")] = None,
    cluster: Annotated[str | None, typer.Option(help="Run on a Dask LocalCluster of N workers started here: local:N.")] = None,
    send_inputs: Annotated[bool, typer.Option("--send-inputs", help="Send each file's bytes to the workers and write their outputs "
                                             "here (for workers without the shared folder).")] = False,
    force: Annotated[bool, typer.Option("--force", help="Run every file again (otherwise files whose outputs are up to date are skipped).")] = False,
    base: Annotated[bool, typer.Option("--base", help="Clouds scanned from one side: make each a relief with a flat back (see mesh --base).")] = False,
) -> None:
    """Every cloud and mesh in a folder, in parallel: one summary page (HTML with thumbnails) and a CSV.

    A rerun skips each file whose outputs exist and were made from the same input bytes, printprep version,
    profile and options (--force runs all). A worker that dies has its file tried again, at most twice."""
    from printprep.batch import run_batch

    if not folder.is_dir():
        raise InputError(f"{folder}: not a folder")
    output_folder(output)
    summary = run_batch(folder, profile=profile, out_dir=output, jobs=jobs, units=units.value, pictures=pictures, quiet=quiet,
                        accept_truncated=accept_truncated, scheduler=scheduler, cluster=cluster, send_inputs=send_inputs, force=force,
                        base=base)
    out.print(summary["line"])
    out.print(f"wrote     {summary['html']}")
    out.print(f"wrote     {summary['csv']}")
