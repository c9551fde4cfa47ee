"""`printprep info FILE`: what a cloud or mesh file holds."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from printprep.cli import app
from printprep.cli._common import handle_errors, out, warn
from printprep.io import read_input


def _fmt_bounds(b: np.ndarray) -> str:
    ext = b[1] - b[0]
    return (
        f"[{b[0, 0]:.6g}, {b[0, 1]:.6g}, {b[0, 2]:.6g}] .. [{b[1, 0]:.6g}, {b[1, 1]:.6g}, {b[1, 2]:.6g}]"
        f"  (size {ext[0]:.6g} x {ext[1]:.6g} x {ext[2]:.6g})"
    )


@app.command()
@handle_errors
def info(
    file: Annotated[Path, typer.Argument(help="A point cloud or mesh file.")],
) -> None:
    """Show what is in a cloud or mesh: kind, counts, bounding box (file units), dropped rows."""
    mesh, cloud, fmt = read_input(file)
    out.print(f"file      {file}")
    out.print(f"format    {fmt}")
    if mesh is not None:
        used = np.unique(mesh.faces)
        out.print("kind      mesh")
        out.print(f"vertices  {len(mesh.vertices)} ({len(used)} referenced)")
        out.print(f"faces     {len(mesh.faces)}")
        out.print(f"bounds    {_fmt_bounds(mesh.bounds)}")
        warn(mesh.warnings)
        return
    assert cloud is not None
    out.print("kind      point cloud")
    out.print(f"points    {len(cloud.points)} distinct ({cloud.n_read} in the file)")
    out.print(f"dropped   {cloud.n_nonfinite} NaN/inf rows, {cloud.n_duplicates} exact duplicates merged")
    if cloud.organized:
        out.print(f"organized {cloud.organized[0]} x {cloud.organized[1]} grid")
    out.print(f"bounds    {_fmt_bounds(cloud.bounds)}")
    warn(cloud.warnings)
