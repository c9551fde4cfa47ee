"""Batch runs: every cloud and mesh in a folder through the pipeline, in parallel processes.

One file failing is a row in the summary, not the end of the batch.
"""

from __future__ import annotations

import base64
import csv
import io
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from html import escape
from pathlib import Path
from typing import Any

from printprep.errors import PrintprepError
from printprep.io import INPUT_EXTENSIONS
from printprep.io.atomic import atomic_output

__all__ = ["run_batch", "batch_inputs", "worker_memory"]

WORKER_SHARE = 0.8  # of the available memory, shared out among the workers
WORKER_BASE = 2 << 30  # address space the interpreter and its libraries reserve (thread stacks, BLAS arenas)


def batch_inputs(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in INPUT_EXTENSIONS)


def _limit_memory(limit: int | None) -> None:
    """In each worker: an address-space limit, so that one file cannot take the machine (and the other
    workers) down; past it an allocation fails with MemoryError, which becomes that file's row."""
    if limit:
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def worker_memory(jobs: int) -> int | None:
    """The address space each of ``jobs`` workers may take: WORKER_SHARE of the available memory, shared out,
    plus WORKER_BASE for the interpreter's and the libraries' reservations (virtual, mostly unused)."""
    from printprep.io.claims import available_memory

    avail = available_memory()
    return None if avail is None else int(WORKER_SHARE * avail / max(jobs, 1)) + WORKER_BASE


def _one(path: str, profile: str, out_dir: str, units: str, pictures: bool, accept_truncated: bool = False) -> dict[str, Any]:
    from printprep.pipeline import Job, run_job
    from printprep.profiles import load_profile
    from printprep.report.pictures import THUMB_PX, picture_mesh, render_views

    src = Path(path)
    target = Path(out_dir) / src.stem
    target.mkdir(exist_ok=True)
    row: dict[str, Any] = {"file": src.name, "status": "failed", "verdict": "", "volume_cm3": None, "fits": None, "outputs": "", "thumbnail": ""}
    try:
        prof = load_profile(profile)
        result = run_job(Job(input=src, profile=prof, out_dir=target, units=units, pictures=pictures, command=f"printprep batch ({src.name})",
                                 accept_truncated=accept_truncated))
        row.update(
            status="printable" if result.printable else "not printable",
            verdict=result.verdict,
            volume_cm3=result.validation.metrics["volume_mm3"] / 1000.0,
            fits=result.placement.fits,
            outputs=" ".join(str(p.relative_to(Path(out_dir))) for p in result.written),
        )
        if pictures:
            png = render_views(picture_mesh(result.mesh, 15000), views=("iso",), size_px=THUMB_PX)
            row["thumbnail"] = base64.b64encode(png).decode("ascii")
    except PrintprepError as exc:
        row.update(verdict=f"error: {exc}")
    except MemoryError:
        row.update(status="refused", verdict="refused: it needs more memory than a worker may take (thin it with --voxel or --max-points)")
    except Exception as exc:  # noqa: BLE001 - one file must not stop the batch
        row.update(verdict=f"error: {type(exc).__name__}: {exc}")
    return row


def run_batch(folder: Path, *, profile: str, out_dir: Path, jobs: int = 2, units: str = "mm", pictures: bool = True, quiet: bool = False,
              accept_truncated: bool = False) -> dict[str, Any]:
    from printprep.profiles import load_profile

    load_profile(profile)  # a bad profile is one clear error before any work
    files = batch_inputs(folder)
    rows: list[dict[str, Any]] = []
    show = not quiet and sys.stderr.isatty()
    progress = None
    if show:
        from rich.progress import Progress

        progress = Progress(transient=True)
        progress.start()
        task = progress.add_task("batch", total=len(files))
    try:
        with ProcessPoolExecutor(max_workers=max(1, jobs), initializer=_limit_memory, initargs=(worker_memory(jobs),)) as pool:
            futures = {pool.submit(_one, str(f), profile, str(out_dir), units, pictures, accept_truncated): f for f in files}
            for fut in as_completed(futures):
                try:
                    rows.append(fut.result())
                except Exception as exc:  # noqa: BLE001 - a worker that died (killed, crashed) is that file's row
                    rows.append({"file": futures[fut].name, "status": "failed", "verdict": f"error: the worker stopped ({type(exc).__name__})",
                                 "volume_cm3": None, "fits": None, "outputs": "", "thumbnail": ""})
                if progress is not None:
                    progress.advance(task)
    finally:
        if progress is not None:
            progress.stop()
    rows.sort(key=lambda r: r["file"])
    html_path, csv_path = out_dir / "summary.html", out_dir / "summary.csv"
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=["file", "status", "verdict", "volume_cm3", "fits", "outputs"], extrasaction="ignore")
    writer.writeheader()
    writer.writerows([{k: _cell(v) for k, v in r.items()} for r in rows])
    with atomic_output(csv_path) as tmp:
        tmp.write_text(buf.getvalue())
    with atomic_output(html_path) as tmp:
        tmp.write_text(_summary_html(rows, profile, folder), encoding="utf-8")
    return {"rows": rows, "html": html_path, "csv": csv_path}


def _cell(value: Any) -> Any:
    """A CSV cell that a spreadsheet will not run: text starting with = + - @ (or a tab or CR) gets a leading
    quote, as OWASP advises against CSV injection (a file name from a stranger is not a formula)."""
    if isinstance(value, str) and value[:1] in ("=", "+", "-", "@", "\t", "\r"):
        return "'" + value
    return value


def _summary_html(rows: list[dict[str, Any]], profile: str, folder: Path) -> str:
    body = []
    for r in rows:
        img = f"<img alt='' src='data:image/png;base64,{r['thumbnail']}'>" if r["thumbnail"] else ""
        cls = "ok" if r["status"] == "printable" else "bad"
        vol = "" if r["volume_cm3"] is None else f"{r['volume_cm3']:.4g}"
        fits = "" if r["fits"] is None else ("yes" if r["fits"] else "no")
        body.append(f"<tr><td>{img}</td><td>{escape(r['file'])}</td><td class='{cls}'>{escape(r['status'])}</td>"
                    f"<td>{escape(r['verdict'])}</td><td>{vol}</td><td>{fits}</td><td>{escape(r['outputs'])}</td></tr>")
    return ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>printprep batch</title><style>"
            "body{font-family:system-ui,sans-serif;margin:24px;color:#1d2430}table{border-collapse:collapse;font-size:13px}"
            "td,th{border:1px solid #dde1e7;padding:4px 8px;vertical-align:middle}th{background:#eef1f5}"
            ".ok{color:#166534;font-weight:600}.bad{color:#b91c1c;font-weight:600}img{width:160px}</style></head><body>"
            f"<h1>Batch: {escape(str(folder))} on {escape(profile)}</h1><table><tr><th></th><th>file</th><th>status</th>"
            "<th>verdict</th><th>volume (cm³)</th><th>fits</th><th>files</th></tr>" + "".join(body) + "</table></body></html>")
