"""What every command shares: the one error path, console output, option types."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from enum import StrEnum
from typing import Annotated, Any, TypeVar

import typer
from rich.console import Console

from printprep.errors import PrintprepError

out = Console(highlight=False, soft_wrap=True)
err = Console(stderr=True, highlight=False, soft_wrap=True)

F = TypeVar("F", bound=Callable[..., Any])


class Units(StrEnum):
    mm = "mm"
    cm = "cm"
    m = "m"
    inch = "in"


def handle_errors(func: F) -> F:
    """Turn printprep's exceptions into one stderr line and their exit code.

    This is the only place where an error becomes output; commands raise, never exit.
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except PrintprepError as exc:
            err.print(f"[bold red]error:[/] {exc}", markup=True, highlight=False)
            raise typer.Exit(exc.exit_code) from None
        except KeyboardInterrupt:
            err.print("interrupted; no output file was left half-written")
            raise typer.Exit(130) from None
        except MemoryError:
            err.print("[bold red]error:[/] out of memory; thin the cloud with --max-points or --voxel")
            raise typer.Exit(4) from None

    return wrapper  # type: ignore[return-value]


def warn(lines: list[str]) -> None:
    for line in lines:
        err.print(f"[yellow]warning:[/] {line}")



class Status:
    """A spinner with the current step on stderr when it is a terminal; silent otherwise or with --quiet."""

    def __init__(self, quiet: bool = False) -> None:
        self.live = None if quiet or not sys.stderr.isatty() else err.status("working")

    def __enter__(self) -> Status:
        if self.live is not None:
            self.live.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.live is not None:
            self.live.__exit__(*exc)

    def __call__(self, message: str) -> None:
        if self.live is not None:
            self.live.update(message)


ACCEPT_TRUNCATED_HELP = "Go on with what a truncated file holds (recorded in the report and sidecar) instead of exit 4."


ACCEPT_SMALL_HELP = "A part too small for the nozzle is a warning instead of exit 3 (set --units or --scale if the file is in other units)."


CLEAN_HELP = "Before meshing: remove stray points, the dominant plane (a table) and all but the largest piece (= --remove-outliers --remove-plane --largest-cluster)."
CROP_HELP = "Before meshing: keep the points inside this box, xmin,ymin,zmin,xmax,ymax,zmax in the cloud's units."


def cleaning_options(clean: bool, remove_outliers: bool, remove_plane: bool, largest_cluster: bool, crop: str | None) -> dict[str, Any]:
    """``mca.cleaning.clean_points``'s options from the command line's."""
    from printprep.errors import InputError

    box = None
    if crop:
        try:
            box = tuple(float(v) for v in crop.split(","))
        except ValueError:
            raise InputError(f"--crop {crop!r}: expected six numbers separated by commas") from None
    out = {"outliers": clean or remove_outliers, "plane": clean or remove_plane, "cluster": clean or largest_cluster, "box": box}
    return out if any(out.values()) else {}


BASE_HELP = ("A cloud scanned from one side: make it a relief, walls from the scan's rim to a flat back (a relief, a bust), "
             "instead of exit 3.")
BASE_NORMAL_HELP = ("With --base: the direction the relief faces, X,Y,Z in the cloud's frame (its flat back square to it); "
                    "default: the normal of the plane fitted to the scan's opening.")
SHELL_HELP = ("A cloud scanned from one side (or with unscanned openings): keep only a shell this thick (mm) behind the "
              "scanned surface, instead of a solid closed across the opening. run/export: at least the profile's minimum wall.")

# Options several commands share, declared once
AcceptTruncated = Annotated[bool, typer.Option("--accept-truncated", help=ACCEPT_TRUNCATED_HELP)]
AcceptSmall = Annotated[bool, typer.Option("--accept-small", help=ACCEPT_SMALL_HELP)]
Base = Annotated[bool, typer.Option("--base", help=BASE_HELP)]
BaseNormal = Annotated[str | None, typer.Option("--base-normal", metavar="X,Y,Z", help=BASE_NORMAL_HELP)]
Shell = Annotated[float | None, typer.Option("--shell", metavar="MM", help=SHELL_HELP)]
Clean = Annotated[bool, typer.Option("--clean", help=CLEAN_HELP)]
RemoveOutliers = Annotated[bool, typer.Option("--remove-outliers", help="Before meshing: statistical outlier removal.")]
RemovePlane = Annotated[bool, typer.Option("--remove-plane", help="Before meshing: remove the dominant plane (a table, a floor).")]
LargestCluster = Annotated[bool, typer.Option("--largest-cluster", help="Before meshing: keep only the largest piece of the cloud.")]
Crop = Annotated[str | None, typer.Option("--crop", help=CROP_HELP)]
SMOOTH_HELP = ("Clouds: move each point onto a smooth surface fitted to its neighbours before meshing, edges kept (for noisy "
               "scans; the paper's interpolation keeps the noise). run/export/batch: on when the cloud's noise is measured "
               "above 0.05 point spacings, unless --smooth or --no-smooth says otherwise.")
Smooth = Annotated[bool | None, typer.Option("--smooth/--no-smooth", help=SMOOTH_HELP)]
Tolerance = Annotated[float | None, typer.Option("--tolerance", metavar="MM", help=(
    "Simplify the surface, moving it by at most this much (mm, measured afterwards). run/export/batch default: a tenth of "
    "the smaller of the profile's layer height and nozzle."))]
MaxFaces = Annotated[int | None, typer.Option("--max-faces", metavar="N", help="Simplify to at most N faces (wins over --tolerance; the deviation is stated).")]
NoSimplify = Annotated[bool, typer.Option("--no-simplify", help="run/export/batch: write every face (no simplification).")]


def profile_option_help() -> str:
    return "Printer profile: a bundled or user profile name (printprep profiles list) or a .toml path."


def base_direction(text: str | None, base: bool) -> tuple[float, float, float] | None:
    """``--base-normal X,Y,Z`` as a unit direction (None when not given); refused without ``--base``, or
    unless three finite numbers, not all zero."""
    import numpy as np

    from printprep.errors import InputError

    if text is None:
        return None
    if not base:
        raise InputError("--base-normal says which way the relief --base makes faces: give --base too")
    try:
        v = np.array([float(x) for x in text.split(",")])
    except ValueError:
        raise InputError(f"--base-normal {text!r}: expected three numbers separated by commas") from None
    if v.shape != (3,) or not np.isfinite(v).all() or not np.linalg.norm(v) > 0:
        raise InputError(f"--base-normal {text!r}: expected three finite numbers, not all zero")
    x, y, z = (float(c) for c in v / np.linalg.norm(v))
    return x, y, z
