"""The Typer app; one module per command. The only package that prints or exits."""

from __future__ import annotations

import signal
from typing import Annotated

import typer

from printprep import __version__, keep_freed_memory, library_versions, no_huge_pages
from printprep.errors import EXIT_CODES

app = typer.Typer(
    name="printprep",
    help="From a 3D scan to a part that prints: mesh, repair, validate, export, report.",
    epilog="Exit codes: " + "; ".join(f"{code} {meaning}" for code, meaning in EXIT_CODES.items()) + ". Errors are one line on stderr.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        versions = library_versions()
        typer.echo(f"printprep {__version__}")
        for name, ver in versions.items():
            if name != "printprep":
                typer.echo(f"  {name} {ver}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Show versions and exit.")
    ] = False,
) -> None:
    """printprep: print preparation from point clouds and meshes."""


from printprep.cli import commands  # noqa: E402,F401  (registers the commands)


def main() -> None:
    # Ctrl-C and SIGTERM end the process at once, even inside Qhull or PyMeshLab (a Python
    # handler would wait for the native call to return). Nothing is lost: outputs are
    # written to temporary files that only a finished write renames, and while one is
    # being written ``atomic_output`` turns these signals into a clean-up.
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    no_huge_pages()
    keep_freed_memory()
    app()
