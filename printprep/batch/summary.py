"""The batch's summary, HTML (with thumbnails) and CSV, rewritten atomically as rows arrive: a batch that
is interrupted leaves a valid summary of what finished."""

from __future__ import annotations

import csv
import io
import time
from html import escape
from pathlib import Path
from typing import Any

from printprep.batch.task import ROW_FIELDS
from printprep.io.atomic import atomic_output

__all__ = ["Summary"]

EVERY = 2.0  # seconds between rewrites while rows arrive (a thousand thumbnails are megabytes)


class Summary:
    def __init__(self, out_dir: Path, *, profile: str, folder: Path, total: int) -> None:
        self.html, self.csv = out_dir / "summary.html", out_dir / "summary.csv"
        self.profile, self.folder, self.total = profile, folder, total
        self.rows: list[dict[str, Any]] = []
        self._written = 0.0
        self.stopped = False

    def add(self, row: dict[str, Any]) -> None:
        self.rows.append(row)
        if time.monotonic() - self._written >= EVERY:
            self.write()

    def counts(self) -> dict[str, int]:
        skipped = sum(1 for r in self.rows if r["run"] == "skipped")
        printable = sum(1 for r in self.rows if r["status"] == "printable")
        failed = sum(1 for r in self.rows if r["status"] in ("failed", "refused"))
        return {"files": len(self.rows), "printable": printable, "not_printable": len(self.rows) - printable - failed, "failed": failed,
                "skipped": skipped, "total": self.total}

    def line(self) -> str:
        c = self.counts()
        text = f"{c['files']} files: {c['printable']} printable, {c['not_printable']} not printable, {c['failed']} failed"
        if c["skipped"]:
            text += f"; {c['skipped']} skipped (up to date)"
        if c["files"] < c["total"]:
            text += f"; {c['total'] - c['files']} of {c['total']} not finished"
        return text

    def write(self) -> None:
        rows = sorted(self.rows, key=lambda r: r["file"])
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=list(ROW_FIELDS), extrasaction="ignore")
        writer.writeheader()
        writer.writerows([{k: _cell(v) for k, v in r.items()} for r in rows])
        with atomic_output(self.csv) as tmp:
            tmp.write_text(buf.getvalue())
        with atomic_output(self.html) as tmp:
            tmp.write_text(self._page(rows), encoding="utf-8")
        self._written = time.monotonic()

    def _page(self, rows: list[dict[str, Any]]) -> str:
        body = []
        for r in rows:
            img = f"<img alt='' src='data:image/png;base64,{r['thumbnail']}'>" if r.get("thumbnail") else ""
            cls = "ok" if r["status"] == "printable" else "bad"
            vol = "" if r["volume_cm3"] is None else f"{r['volume_cm3']:.4g}"
            fits = "" if r["fits"] is None else ("yes" if r["fits"] else "no")
            body.append(f"<tr><td>{img}</td><td>{escape(r['file'])}</td><td class='{cls}'>{escape(r['status'])}</td>"
                        f"<td>{escape(r['verdict'])}</td><td>{vol}</td><td>{fits}</td><td>{escape(r['outputs'])}</td>"
                        f"<td>{r['exit']}</td><td>{escape(r['run'])}</td></tr>")
        state = "stopped before the end: " if self.stopped else ("running: " if len(rows) < self.total else "")
        return ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>printprep batch</title><style>"
                "body{font-family:system-ui,sans-serif;margin:24px;color:#1d2430}table{border-collapse:collapse;font-size:13px}"
                "td,th{border:1px solid #dde1e7;padding:4px 8px;vertical-align:middle}th{background:#eef1f5}"
                ".ok{color:#166534;font-weight:600}.bad{color:#b91c1c;font-weight:600}img{width:160px}</style></head><body>"
                f"<h1>Batch: {escape(str(self.folder))} on {escape(self.profile)}</h1><p>{escape(state + self.line())}</p>"
                "<table><tr><th></th><th>file</th><th>status</th><th>verdict</th><th>volume (cm³)</th><th>fits</th><th>files</th>"
                "<th>exit</th><th>run</th></tr>" + "".join(body) + "</table></body></html>")


def _cell(value: Any) -> Any:
    """A CSV cell that a spreadsheet will not run: text starting with = + - @ (or a tab or CR) gets a leading
    quote, as OWASP advises against CSV injection (a file name from a stranger is not a formula)."""
    if isinstance(value, str) and value[:1] in ("=", "+", "-", "@", "\t", "\r"):
        return "'" + value
    return value
