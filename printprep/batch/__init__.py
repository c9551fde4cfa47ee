"""Batch runs: every cloud and mesh in a folder through the whole job, one task per file, in a local
process pool or on a Dask cluster (``engines``); each task (``task``) writes its outputs atomically
and a record beside them, so a rerun skips what is up to date; the summary (``summary``) is rewritten
as rows arrive.

One file failing is a row in the summary, not the end of the batch.
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path
from typing import Any

from printprep.batch.engines import RETRIES, dask_client, dask_results, pool_results, worker_memory
from printprep.batch.summary import Summary
from printprep.batch.task import FileTask, read_record, write_sent_outputs
from printprep.errors import Cancelled, InputError, PrintprepError
from printprep.io import INPUT_EXTENSIONS, file_sha256, output_folder
from printprep.io.atomic import signals_interrupt

__all__ = ["run_batch", "batch_inputs", "worker_memory", "RETRIES"]


def batch_inputs(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in INPUT_EXTENSIONS)


def output_folders(files: list[Path]) -> dict[Path, str]:
    """Each input's output folder inside the batch's: its stem, or stem_ext when two inputs share a stem."""
    stems: dict[str, int] = {}
    for f in files:
        stems[f.stem] = stems.get(f.stem, 0) + 1
    return {f: f.stem if stems[f.stem] == 1 else f"{f.stem}_{f.suffix.lstrip('.').lower()}" for f in files}


def up_to_date(task: FileTask, out_dir: Path, sha: str) -> dict[str, Any] | None:
    """The recorded row of a file whose outputs all exist and whose input, printprep version, profile and
    options are those of the record; else None (the file is run)."""
    record = read_record(out_dir / task.folder)
    if record is None or record.get("key") != task.key or record.get("input", {}).get("sha256") != sha:
        return None
    row = dict(record["row"])
    if not all((out_dir / name).is_file() for name in row.get("outputs", "").split()):
        return None
    row["run"] = "skipped"
    return row


def _sha256(path: Path) -> str:
    try:
        return file_sha256(path)
    except OSError:  # unreadable: it runs, and its row says why
        return ""


def run_batch(folder: Path, *, profile: str, out_dir: Path, jobs: int = 2, units: str = "mm", pictures: bool = True, quiet: bool = False,
              accept_truncated: bool = False, scheduler: str | None = None, cluster: str | None = None, send_inputs: bool = False,
              force: bool = False, base: bool = False) -> dict[str, Any]:
    """Run every input in ``folder``; returns ``{"rows", "html", "csv", "counts", "line"}``. Ctrl-C raises
    Cancelled after the summary of what finished is written."""
    from printprep.profiles import load_profile

    if scheduler and cluster:
        raise InputError("--scheduler and --cluster: give one (a running scheduler, or a local cluster to start)")
    if send_inputs and not (scheduler or cluster):
        raise InputError("--send-inputs is for --scheduler or --cluster (the local pool reads the folder itself)")
    prof = load_profile(profile)  # a bad profile is one clear error before any work
    output_folder(out_dir)
    files = batch_inputs(folder)
    folders = output_folders(files)
    options = {"units": units, "pictures": pictures, "accept_truncated": accept_truncated, **({"base": True} if base else {})}
    summary = Summary(out_dir, profile=prof.id, folder=folder, total=len(files))
    tasks: list[FileTask] = []
    for f in files:
        task = FileTask(name=f.name, path=str(f.resolve()), folder=folders[f], out_dir=str(out_dir.resolve()), profile=prof, options=options)
        row = None if force else up_to_date(task, out_dir, _sha256(f))
        if row is not None:
            summary.add(row)
        else:
            tasks.append(task)
    progress = _Progress(len(tasks), skipped=len(files) - len(tasks), show=not quiet and sys.stderr.isatty())
    running: list[Any] = [lambda: 0]
    try:
        with signals_interrupt():
            _run_tasks(tasks, summary, progress, running, out_dir, jobs=jobs, scheduler=scheduler, cluster=cluster, send_inputs=send_inputs)
    except KeyboardInterrupt:
        summary.stopped = True
        summary.write()
        raise Cancelled(f"stopped: {summary.line()}; {summary.html} lists what finished") from None
    finally:
        progress.stop()
    summary.write()
    return {"rows": sorted(summary.rows, key=lambda r: r["file"]), "html": summary.html, "csv": summary.csv, "counts": summary.counts(),
            "line": summary.line()}


def _run_tasks(tasks: list[FileTask], summary: Summary, progress: _Progress, running: list[Any], out_dir: Path, *, jobs: int,
               scheduler: str | None, cluster: str | None, send_inputs: bool) -> None:
    if tasks and (scheduler or cluster):
        with dask_client(scheduler, cluster) as client:
            _collect(dask_results(tasks, client, running, prepare=_with_data if send_inputs else None), summary, progress, running, out_dir,
                     send_inputs)
    elif tasks:
        _collect(pool_results(tasks, jobs, running), summary, progress, running, out_dir, False)


def _with_data(task: FileTask) -> FileTask:
    from dataclasses import replace

    try:
        return replace(task, data=Path(task.path).read_bytes(), out_dir="")
    except OSError:  # unreadable here: the worker's own read of the path gives its row the reason
        return task


def _collect(results: Any, summary: Summary, progress: _Progress, running: list[Any], out_dir: Path, sent: bool) -> None:
    progress.watch(running)
    for task, result in results:
        row = result["row"]
        if sent:
            try:
                write_sent_outputs(out_dir, task.folder, result)
            except PrintprepError as exc:
                row.update(status="failed", exit=4, verdict=f"error: its outputs could not be written here ({exc})", outputs="")
        summary.add(row)
        progress.advance(row)


class _Progress:
    """Files done / failed / skipped / running, the rate and the time left, on stderr when it is a terminal."""

    TICK = 1.0  # seconds between readings of how many files are running

    def __init__(self, total: int, *, skipped: int, show: bool) -> None:
        self.done = self.failed = self.now = 0
        self.skipped = skipped
        self._bar = None
        self._stop = threading.Event()
        self._ticker: threading.Thread | None = None
        if show and total:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self._bar = Progress(TextColumn("batch"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[counts]}"),
                                 TextColumn("{task.fields[rate]}"), TimeRemainingColumn(), transient=True)
            self._task = self._bar.add_task("batch", total=total, counts=self._counts(), rate="")
            self._start = time.monotonic()
            self._bar.start()

    def _counts(self) -> str:
        return f"done {self.done} · failed {self.failed} · skipped {self.skipped} · running {self.now}"

    def advance(self, row: dict[str, Any]) -> None:
        if row["status"] in ("failed", "refused"):
            self.failed += 1
        else:
            self.done += 1
        self.now = max(self.now - 1, 0)  # it is no longer running (until the next reading)
        if self._bar is not None:
            n = self.done + self.failed
            rate = n / max(time.monotonic() - self._start, 1e-9)
            self._bar.update(self._task, advance=1, counts=self._counts(), rate=f"{rate * 60:.1f} files/min")

    def watch(self, running: list[Any]) -> None:
        """Read ``running[0]()`` (files running now) every TICK seconds while the bar is shown."""
        if self._bar is None or self._ticker is not None:
            return

        def tick() -> None:
            while not self._stop.wait(self.TICK):
                try:
                    self.running(int(running[0]()))
                except Exception:  # noqa: BLE001 - a count the engine cannot give now is shown at the next tick
                    pass

        self._ticker = threading.Thread(target=tick, name="printprep-batch-progress", daemon=True)
        self._ticker.start()

    def running(self, n: int) -> None:
        self.now = n
        if self._bar is not None:
            self._bar.update(self._task, counts=self._counts())

    def stop(self) -> None:
        self._stop.set()
        if self._ticker is not None:
            self._ticker.join(timeout=5)
        if self._bar is not None:
            self._bar.stop()
