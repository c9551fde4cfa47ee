"""What every command shares: the one error path, console output, option types."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from enum import Enum
from typing import Any, TypeVar

import typer
from rich.console import Console

from printprep.errors import PrintprepError

out = Console(highlight=False, soft_wrap=True)
err = Console(stderr=True, highlight=False, soft_wrap=True)

F = TypeVar("F", bound=Callable[..., Any])


class Units(str, Enum):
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


def show_progress() -> bool:
    return sys.stderr.isatty()
