"""`printprep view`: the part in 3D in a browser, with the alpha slider the paper's user control asks for."""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Annotated

import typer

from printprep.cli import app
from printprep.cli._common import Units, err, handle_errors, out
from printprep.cli.mesh import _format_for
from printprep.errors import InputError
from printprep.io import check_output_path
from printprep.io.atomic import check_readable


@app.command()
@handle_errors
def view(
    source: Annotated[Path, typer.Argument(help="A point cloud (the slider remeshes it at any alpha) or a mesh (shown as it is).")],
    output: Annotated[Path | None, typer.Option("-o", "--output", help="What the page's Write button writes (default: NAME.stl here); "
                                                "the page may also name another file in this folder, nothing elsewhere.")] = None,
    port: Annotated[int, typer.Option(help="The port on 127.0.0.1 (default: a free one).", min=0, max=65535)] = 0,
    open_browser: Annotated[bool, typer.Option("--open", help="Open the page in the default browser.")] = False,
    units: Annotated[Units, typer.Option(help="Units of the input; meshes are written in mm.")] = Units.mm,
    max_points: Annotated[int | None, typer.Option(help="Keep at most this many points (random, fixed seed), as printprep mesh.")] = None,
    voxel: Annotated[float | None, typer.Option(help="Keep one point per voxel of this size (cloud units), as printprep mesh.")] = None,
    verbose: Annotated[bool, typer.Option("--verbose", help="Log every request on stderr.")] = False,
) -> None:
    """Serve a page on 127.0.0.1: the part in 3D, a slider over the alpha spectrum (the cloud is triangulated
    once; each alpha is meshed as printprep mesh meshes it), the figures, and a button that writes the mesh
    shown. Ctrl-C stops it."""
    import pymeshlab  # noqa: F401  - imported here, in the main thread, before the worker thread forks its children

    from printprep.view import Explorer, make_server

    check_readable(source)
    target = output if output is not None else Path(f"{source.stem}.stl")
    _format_for(target, None)
    check_output_path(target, inputs=[source])
    explorer = Explorer(source, target, units=units.value, max_points=max_points, voxel=voxel)
    try:
        server = make_server(explorer, port, verbose=verbose)
    except OSError as exc:
        raise InputError(f"--port {port}: cannot listen on 127.0.0.1 ({exc.strerror or exc})") from None
    address = f"http://127.0.0.1:{server.server_address[1]}/"
    explorer.start()
    out.print(f"serving   {address}  ({source.name}; Ctrl-C stops)", highlight=False)
    if open_browser:
        import webbrowser

        webbrowser.open(address)
    # Ctrl-C (or SIGTERM) is how a server stops: here it ends the loop in Python, the requests in flight finish
    # (a Write is atomic either way), the engine is stopped, and the exit is 0
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        server.serve_forever(poll_interval=0.2)
    except KeyboardInterrupt:
        err.print("stopped")
    finally:
        server.server_close()
        explorer.close()
