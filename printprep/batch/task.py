"""One file of a batch: the task a worker runs (in the local pool or on a Dask worker), its summary row,
and the record beside its outputs that lets a rerun skip it.

A task reads its input (a path the worker can read, or the bytes the client sent), runs the whole job,
writes its outputs atomically and returns its row. With sent bytes the outputs come back in the result
and the client writes them.
"""

from __future__ import annotations

import base64
import contextlib
import hashlib
import json
import multiprocessing
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from printprep.errors import PrintprepError
from printprep.io import file_sha256
from printprep.io.atomic import atomic_output
from printprep.profiles import PrinterProfile

__all__ = ["FileTask", "ROW_FIELDS", "RECORD_SCHEMA", "run_task", "empty_row", "read_record", "write_record",
           "write_sent_outputs", "DAEMON_WORKER"]

# A row of the summary, in the CSV's column order (the thumbnail goes to the HTML page only).
ROW_FIELDS = ("file", "status", "verdict", "volume_cm3", "fits", "outputs", "exit", "run", "seconds")
RECORD_SCHEMA = "printprep.batch-record/1"
DAEMON_WORKER = ("this Dask worker is a daemon process, which may not start the processes printprep runs its geometry libraries in; "
                 "start the workers with DASK_DISTRIBUTED__WORKER__DAEMON=False")


@dataclass(frozen=True)
class FileTask:
    """What a worker needs for one file. ``folder``: this file's output folder, a name inside the batch's
    output folder; ``out_dir``: the batch's output folder as the worker sees it (unused with ``data``)."""

    name: str
    path: str  # the input as the client sees it (a path the worker reads, unless ``data`` is sent)
    folder: str
    out_dir: str
    profile: PrinterProfile
    options: dict[str, Any] = field(default_factory=dict)  # units, pictures, accept_truncated, base
    data: bytes | None = None  # the input's bytes, for workers without the shared folder

    @property
    def key(self) -> dict[str, Any]:
        """What the outputs depend on besides the input's bytes: a rerun with the same key and input skips the file."""
        from printprep import __version__

        profile = {k: v for k, v in self.profile.to_dict().items() if k != "path"}
        digest = hashlib.sha256(json.dumps(profile, sort_keys=True, default=str).encode()).hexdigest()
        return {"printprep": __version__, "profile": self.profile.id, "profile_sha256": digest, "options": dict(sorted(self.options.items()))}


def empty_row(name: str) -> dict[str, Any]:
    return {"file": name, "status": "failed", "verdict": "", "volume_cm3": None, "fits": None, "outputs": "", "exit": 1, "run": "done",
            "seconds": None, "thumbnail": ""}


def run_task(task: FileTask) -> dict[str, Any]:
    """Run one file; returns ``{"row": ..., "record": ..., "files": {name: bytes}}`` (``files`` only when
    the input was sent). Never raises for the file's own failures: they are its row."""
    t = time.perf_counter()
    row = empty_row(task.name)
    scratch = None
    try:
        if multiprocessing.current_process().daemon:
            row.update(verdict=f"error: {DAEMON_WORKER}", exit=1)
            return {"row": row, "record": None, "files": {}}
        try:
            if task.data is not None:
                scratch = Path(tempfile.mkdtemp(prefix="printprep-batch-"))
                src = scratch / "in" / task.name
                src.parent.mkdir()
                src.write_bytes(task.data)
                out_dir = scratch / "out"
                out_dir.mkdir()
                sha = hashlib.sha256(task.data).hexdigest()
            else:
                src, out_dir = Path(task.path), Path(task.out_dir)
                sha = file_sha256(src) if src.is_file() else ""
        except OSError as exc:  # unreadable, or no room for the worker's copy: the job's own checks say which
            if scratch is None:
                src, out_dir, sha = Path(task.path), Path(task.out_dir), ""
            else:
                row.update(verdict=f"error: the worker could not hold its copy of the file ({exc.strerror or exc})", exit=4)
                return {"row": row, "record": None, "files": {}}
        _run(task, src, out_dir, row, sha)
        if scratch is not None:  # the messages name the file, not the worker's scratch copy
            row["verdict"] = row["verdict"].replace(str(src), task.path)
        row["seconds"] = round(time.perf_counter() - t, 3)
        record = {"schema": RECORD_SCHEMA, "input": {"file": task.name, "sha256": sha}, "key": task.key, "row": row}
        files: dict[str, bytes] = {}
        if scratch is not None:
            files = {str(p.relative_to(out_dir)): p.read_bytes() for p in sorted(out_dir.rglob("*")) if p.is_file()}
        elif sha:
            with contextlib.suppress(OSError):  # without its record the file is only run again next time
                write_record(out_dir / task.folder, record)
        return {"row": row, "record": record if sha else None, "files": files}
    finally:
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)


def _run(task: FileTask, src: Path, out_dir: Path, row: dict[str, Any], sha: str) -> None:
    from printprep.pipeline import Job, run_job
    from printprep.report.pictures import THUMB_PX, picture_mesh, render_views

    target = out_dir / task.folder
    opts = task.options
    try:
        target.mkdir(exist_ok=True)
        result = run_job(Job(input=src, profile=task.profile, out_dir=target, units=opts.get("units", "mm"), pictures=opts.get("pictures", True),
                             command=f"printprep batch ({task.name})", accept_truncated=opts.get("accept_truncated", False),
                             base=opts.get("base", False),
                             shown_as=task.path if task.data is not None else None, input_sha256=sha or None))
        row.update(
            status="printable" if result.printable else "not printable",
            exit=0 if result.printable else 3,
            verdict=result.verdict,
            volume_cm3=float(result.validation.metrics["volume_mm3"]) / 1000.0,
            fits=bool(result.placement.fits),
            outputs=" ".join(p.relative_to(out_dir).as_posix() for p in result.written),
        )
        if opts.get("pictures", True):
            png = render_views(picture_mesh(result.mesh, 15000), views=("iso",), size_px=THUMB_PX)
            row["thumbnail"] = base64.b64encode(png).decode("ascii")
    except PrintprepError as exc:
        row.update(verdict=f"error: {exc}", exit=exc.exit_code)
    except MemoryError:
        row.update(status="refused", exit=4, verdict="refused: it needs more memory than a worker may take (thin it with --voxel or --max-points)")
    except Exception as exc:  # noqa: BLE001 - one file must not stop the batch
        row.update(verdict=f"error: {type(exc).__name__}: {exc}", exit=1)


def record_path(folder: Path) -> Path:
    return folder / "batch-record.json"


def write_record(folder: Path, record: dict[str, Any]) -> None:
    """The record, written last: its presence says the outputs it lists are complete."""
    from printprep.jsonio import dumps

    with atomic_output(record_path(folder)) as tmp:
        tmp.write_text(dumps(record))


def read_record(folder: Path) -> dict[str, Any] | None:
    try:
        record = json.loads(record_path(folder).read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) and record.get("schema") == RECORD_SCHEMA else None


def write_sent_outputs(out_dir: Path, folder: str, result: dict[str, Any]) -> None:
    """The client's side of sent inputs: the outputs the worker returned, each written atomically, then the record."""
    (out_dir / folder).mkdir(exist_ok=True)
    for name, data in result["files"].items():
        path = out_dir / name
        if path.parent != out_dir / folder:  # a worker names files inside this file's folder only
            raise PrintprepError(f"a worker returned an output outside {folder}/: {name}")
        with atomic_output(path) as tmp:
            tmp.write_bytes(data)
    if result["record"] is not None:
        write_record(out_dir / folder, result["record"])
