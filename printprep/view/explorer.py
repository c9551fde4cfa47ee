"""What ``printprep view`` serves: a cloud triangulated once, meshed at whatever alpha the page asks for
(one at a time, in a child process, so the server always answers), and the chosen mesh written as
``printprep mesh`` writes it.

The page asks for an alpha as text, a rule (auto, median, all-points, one-region) or a radius, with the
solid or the paper's surface; the explorer meshes it exactly as ``printprep mesh CLOUD --alpha TEXT`` does
(same preparation, same ``extract``, same writer, same checks), so the command it shows reproduces the file.
"""

from __future__ import annotations

import shlex
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from multiprocessing.connection import wait as mp_wait
from pathlib import Path
from typing import Any

import numpy as np

from printprep.errors import InputError, PrintprepError
from printprep.mesh import Mesh
from printprep.view.payload import centre_of, mesh_payload, points_payload

__all__ = ["Explorer", "Job", "KEEP", "RULES"]

KEEP = 8  # meshes kept for the page (the latest ones); an older one is meshed again when asked for
RULES = ("auto", "median", "all-points", "one-region")  # the marks on the slider besides the ladder's rungs
SLIDER_STEPS = 1000


@dataclass
class Job:
    id: int
    alpha: str
    solid: bool
    state: str = "queued"  # queued, running, done, failed, superseded
    message: str = ""
    started: float = 0.0
    seconds: float = 0.0
    figures: dict[str, Any] = field(default_factory=dict)
    part: Mesh | None = None
    payload: bytes = b""

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, "alpha": self.alpha, "solid": self.solid, "state": self.state, "message": self.message,
                "seconds": round(self.seconds, 3), "figures": self.figures, "drawable": bool(self.payload)}


class Explorer:
    """One input (a cloud, or a mesh to look at), its analysis, and the meshes the page asked for.

    The analysis lives in a child process (``_engine``, forked), which reads the input, triangulates it once
    and meshes each alpha asked for; a thread here sends it one request at a time and waits on the pipe, so
    the server's threads never wait for the geometry (in a thread, Qhull and the readers held the interpreter
    for seconds: /api/state once took 6.6 s to answer during a 270k-point triangulation)."""

    def __init__(self, source: Path, output: Path, *, units: str = "mm", max_points: int | None = None, voxel: float | None = None) -> None:
        from printprep.units import to_mm_factor

        self.source, self.output = Path(source), Path(output)
        self.units, self.max_points, self.voxel = units, max_points, voxel
        self.factor = to_mm_factor(units)
        self.stage = "reading the input"
        self.error = ""
        self.kind = "cloud"
        self.info: dict[str, Any] | None = None  # what the engine says of the input once prepared
        self.points: np.ndarray | None = None
        self.centre = np.zeros(3)
        self.marks: dict[str, Any] = {}
        self.mesh_view: Job | None = None  # a mesh input: the one thing to show
        self._jobs: OrderedDict[int, Job] = OrderedDict()
        self._queue: list[Job] = []
        self._lock = threading.Condition()
        self._sending = threading.Lock()  # the worker's requests and request()'s "moved on" share the pipe
        self._next = 1
        self._closed = False
        self._worker = threading.Thread(target=self._work, name="printprep-view", daemon=True)
        self._conn: Any = None
        self._proc: Any = None

    # ---------------------------------------------------------------- life
    def start(self) -> None:
        """Start the engine; it reads and triangulates the input, then meshes the default (auto) first."""
        import multiprocessing as mp

        ctx = mp.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_engine, args=(child, self.source, self.factor, self.max_points, self.voxel), name="printprep-view-engine")
        self._proc.start()
        child.close()
        # what a request needs in this process (parse_alpha, uses_solid), loaded while the engine reads the input:
        # loaded on the first move instead, it held that move 0.3-0.6 s (printprep view's command line has it already)
        import printprep.mca.algorithm  # noqa: F401

        with self._lock:
            self._queue.append(self._new_job("auto", True, "prepare"))
        self._worker.start()

    def close(self) -> None:
        with self._lock:
            self._closed = True
            self._lock.notify_all()
        if self._proc is not None and self._proc.is_alive():
            self._proc.kill()
            self._proc.join()

    def _new_job(self, alpha: str, solid: bool, state: str = "queued") -> Job:
        job = Job(self._next, alpha, solid, state)
        self._next += 1
        self._jobs[job.id] = job
        while len(self._jobs) > KEEP + 4:
            self._jobs.popitem(last=False)
        return job

    def _ask(self, request: tuple[Any, ...], say: Any, show: Any = None, tell: Any = None) -> Any:
        """Send the engine a request; its progress lines go to ``say``, the mesh it made (before its checks) to
        ``show``, its figures before PyMeshLab's checks to ``tell``; its answer is returned, its failure raised."""
        with self._sending:
            self._conn.send(request)
        while True:
            try:
                kind, value = self._conn.recv()
            except (EOFError, OSError):
                code = self._proc.exitcode if self._proc is not None else None
                raise InputError(f"the meshing process stopped (exit {code}; out of memory?); start printprep view "
                                 "again, with --max-points or --voxel for a large cloud") from None
            if kind == "say":
                say(value)
            elif kind == "part":
                if show is not None:
                    show(value)
            elif kind == "figures":
                if tell is not None:
                    tell(value)
            elif kind == "failed":
                raise InputError(value)
            else:
                return value

    def _work(self) -> None:
        while True:
            with self._lock:
                while not self._queue and not self._closed:
                    self._lock.wait()
                if self._closed:
                    return
                job = self._queue.pop(0)
                job.state, job.started = "running", time.perf_counter()
            try:
                if self.info is None:
                    self._prepared(self._ask(("prepare",), self._say))
                if self.kind == "mesh":
                    job.state = "superseded"
                    continue
                self._meshed(job, self._ask(("mesh", job.alpha, job.solid), self._progress(job), self._drawable(job), self._told(job)))
                job.state = "done"
            except PrintprepError as exc:
                job.state, job.message = "failed", str(exc)
                if self.info is None:
                    self.error = str(exc)
            finally:
                job.seconds = time.perf_counter() - job.started
                self._drop_old()

    def _drop_old(self) -> None:
        with self._lock:
            done = [j for j in self._jobs.values() if j.payload]
            for j in done[:-KEEP]:
                j.part, j.payload = None, b""

    def _say(self, message: str) -> None:
        self.stage = message

    def _progress(self, job: Job) -> Any:
        def say(message: str) -> None:
            job.message = message

        return say

    def _drawable(self, job: Job) -> Any:
        def show(part: Mesh) -> None:  # the page may draw it while it is checked
            job.part = part
            job.payload = mesh_payload(part, centre=self.centre)

        return show

    def _told(self, job: Job) -> Any:
        def tell(figures: dict[str, Any]) -> None:  # all but PyMeshLab's checks, which follow
            job.figures = figures

        return tell

    def _prepared(self, info: dict[str, Any]) -> None:
        self.kind = info["kind"]
        if self.kind == "mesh":
            part = info["part"]
            self.centre = centre_of(part.vertices)
            job = Job(0, "", False, "done", figures=info["figures"], part=part)
            job.payload = mesh_payload(part, centre=self.centre)
            self.mesh_view = job
        else:
            self.points = info["points"]
            self.centre = centre_of(self.points * self.factor)
            self.marks = info["marks"]
        self.info = info
        self.stage = "ready"

    def _meshed(self, job: Job, done: dict[str, Any]) -> None:
        if done["rungs"] is not None:
            self.marks["rules"]["auto"] = done["figures"]["alpha_value"]
            self.marks["rungs"] = done["rungs"]
        job.figures = done["figures"]
        job.message = ""

    # ---------------------------------------------------------------- meshing
    def request(self, alpha: str, solid: bool) -> Job:
        """Queue a mesh; a request still queued (not yet started) gives way to this one."""
        from printprep.mca.alpha import parse_alpha

        text = str(alpha).strip()
        parse_alpha(text)  # a bad value is an error now, not a job
        with self._lock:
            for job in self._jobs.values():
                if job.alpha == text and job.solid == solid and job.payload and job.state == "done" and not job.figures.get("pending"):
                    return job
            for job in self._queue:
                job.state = "superseded"
            if any(j.state == "running" for j in self._jobs.values()) and self._conn is not None:
                with self._sending:  # the running mesh's checks give way (a crust's took 30 s)
                    self._conn.send(("moved_on",))
            job = self._new_job(text, solid)
            self._queue[:] = [job]
            self._lock.notify_all()
            return job

    # ---------------------------------------------------------------- what the page reads
    def job(self, job_id: int) -> Job:
        with self._lock:
            if job_id == 0 and self.mesh_view is not None:
                return self.mesh_view
            if job_id not in self._jobs:
                raise InputError(f"no mesh {job_id} here (the page keeps the latest {KEEP}); move the slider again")
            return self._jobs[job_id]

    def state(self) -> dict[str, Any]:
        with self._lock:
            latest = next((j for j in reversed(self._jobs.values()) if j.state in ("queued", "running", "prepare", "done")), None)
            busy = any(j.state in ("queued", "running", "prepare") for j in self._jobs.values())
        info = self.info or {}
        return {
            "kind": self.kind, "source": self.source.name, "output": str(self.output), "units": self.units,
            "stage": self.stage if self.info is None else ("working" if busy else "ready"),
            "error": self.error, "ready": self.info is not None, "busy": busy,
            "points": info.get("n_points", 0), "planar": info.get("planar", False), "spectrum": info.get("spectrum"),
            "marks": self.marks, "latest": None if latest is None else latest.to_dict(),
            "mesh": None if self.mesh_view is None else self.mesh_view.to_dict(),
        }

    def points_bytes(self) -> bytes:
        if self.points is None:
            raise InputError("this input has no points to show (a mesh)")
        return points_payload(self.points * self.factor, self.centre)

    def command(self, job: Job, output: Path | None = None) -> str:
        """The ``printprep mesh`` command that writes what ``job`` shows."""
        from printprep.mca.algorithm import uses_solid
        from printprep.mca.alpha import parse_alpha

        args = ["printprep", "mesh", str(self.source), "-o", str(output or self.output), "--alpha", job.alpha]
        if uses_solid(parse_alpha(job.alpha), None) != job.solid:
            args.append("--solid" if job.solid else "--paper")
        if self.units != "mm":
            args += ["--units", self.units]
        if self.max_points is not None:
            args += ["--max-points", str(self.max_points)]
        if self.voxel is not None:
            args += ["--voxel", repr(self.voxel)]
        return shlex.join(args)

    # ---------------------------------------------------------------- export
    def export_target(self, name: str | None) -> Path:
        """The output the command was started with, or ``name``: a plain file name (no folder) inside its folder,
        with a mesh extension. Nothing else the page sends becomes a path."""
        if not name:
            return self.output
        if name != Path(name).name or name in (".", "..") or "/" in name or "\\" in name or "\0" in name:
            raise InputError(f"{name!r}: give a file name inside {self.output.parent or '.'}, not a path")
        from printprep.io import WRITE_EXTENSIONS

        target = self.output.parent / name
        if target.suffix.lower() not in WRITE_EXTENSIONS:
            raise InputError(f"{name!r}: the name must end in {', '.join(WRITE_EXTENSIONS)}")
        return target

    def export(self, job_id: int, name: str | None = None) -> dict[str, Any]:
        from printprep.io import check_output_path, write_mesh

        job = self.job(job_id)
        if self.kind != "cloud":
            raise InputError("a mesh given to view is shown as it is; there is nothing to write")
        if job.state != "done" or job.part is None:
            raise InputError("that mesh is not ready (or no longer kept); wait for it, or move the slider again")
        target = check_output_path(self.export_target(name), inputs=[self.source])
        if "one_view" in job.figures.get("failed", []):
            raise InputError(f"{self.source.name} was scanned from one side: printprep mesh writes nothing for it without --base or --shell T")
        write_mesh(job.part, target)  # the format from the extension, as printprep mesh takes it
        return {"wrote": str(target), "command": self.command(job, target), "faces": len(job.part.faces)}


# ---------------------------------------------------------------- the engine (in the child process)


def _engine(conn: Any, source: Path, factor: float, max_points: int | None, voxel: float | None) -> None:
    """The child's loop: ("prepare",) then ("mesh", alpha, solid) requests, each answered by ("say", text)
    lines and one ("done", value) or ("failed", one line)."""
    import signal

    from printprep.backend import die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the server's; it stops this process
    die_with_parent()
    analysis: Any = None

    def say(text: str) -> None:
        conn.send(("say", text))

    def show(part: Mesh) -> None:
        conn.send(("part", part))

    def tell(figures: dict[str, Any]) -> None:
        conn.send(("figures", figures))

    def moved_on() -> bool:  # the page asked for another alpha (the explorer says so while this one is checked)
        return bool(conn.poll())

    ahead: _CutAhead | None = None
    while True:
        try:
            waiting = [conn] if ahead is None or ahead.collected else [conn, ahead.conn]
            if conn not in mp_wait(waiting):  # the cut came: kept here, its helper gone
                assert ahead is not None and analysis is not None
                ahead.collect(analysis)
                continue
            request = conn.recv()
        except (EOFError, OSError):
            return
        if request[0] == "moved_on":  # said while a mesh was checked: it was, or is no longer
            continue
        try:
            if request[0] == "prepare":
                analysis, info, ahead = _prepare(source, factor, max_points, voxel, say)
                conn.send(("done", info))
            else:
                conn.send(("done", _mesh(analysis, source, factor, request[1], request[2], say, show, tell, moved_on)))
        except PrintprepError as exc:
            conn.send(("failed", str(exc)))
        except MemoryError:
            conn.send(("failed", "out of memory; start printprep view with --max-points or --voxel"))
        except Exception as exc:  # noqa: BLE001 - the page gets one line; the terminal the detail
            import traceback

            traceback.print_exc()
            conn.send(("failed", f"internal error ({type(exc).__name__}); see the terminal"))


class _CutAhead:
    """The minimum cut (the solid of every alpha where the carving leaks) found in a helper process, forked as
    soon as the cloud's facet graph is built (``analyse``'s ``triangulated``), on the other core while the
    engine finds the spectrum and meshes the first alpha: a move below the sealing alpha then waits only for
    what is left of it (``Analysis.cut_ahead``), not for all of it. It shares the triangulation by the fork; it
    sends the cut back, or None (no cut applies to the cloud, or it failed: the engine then finds it itself when
    asked, and reports the failure)."""

    def __init__(self, tri: Any, dual: Any) -> None:
        import multiprocessing as mp

        ctx = mp.get_context("fork")
        self.conn, child = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=_cut_child, args=(child, tri, dual), name="printprep-view-cut", daemon=True)
        self._proc.start()
        child.close()
        self.collected = False
        self._cut: Any = None

    def attach(self, an: Any) -> None:
        """``an``'s cut is this one: ``extract`` waits for it when it needs it."""
        an.cut_ahead = self.result

    def stop(self) -> None:
        """The cloud failed to analyse: the helper goes, its cut unused."""
        self._proc.terminate()
        self._proc.join()
        self.conn.close()
        self.collected = True

    def result(self) -> Any:
        """The cut (waiting for it) or None."""
        if not self.collected:
            try:
                self._cut = self.conn.recv()
            except (EOFError, OSError):
                self._cut = None
            self.conn.close()
            self._proc.join()
            self.collected = True
        cut, self._cut = self._cut, None
        return cut

    def collect(self, an: Any) -> None:
        """The helper is done: its cut goes where ``extract`` looks for it."""
        if an.cut_ahead == self.result:
            an.cut_ahead = None
            an.cut = self.result() if an.cut is None else an.cut
        else:
            self.result()


def _cut_child(conn: Any, tri: Any, dual: Any) -> None:
    import signal

    from printprep.backend import die_with_parent
    from printprep.mca.algorithm import find_cut

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent()
    try:
        conn.send(find_cut(tri, dual))
    except Exception:  # noqa: BLE001 - the engine finds the cut itself when asked, and reports why it failed
        conn.send(None)
    conn.close()


def _prepare(source: Path, factor: float, max_points: int | None, voxel: float | None, say: Any) -> tuple[Any, dict[str, Any], _CutAhead | None]:
    from printprep.io import read_input
    from printprep.mca import analyse, prepare_points

    say("reading the input")
    mesh, cloud, _ = read_input(source)
    if mesh is not None:
        say("checking the mesh")
        part = Mesh(mesh.vertices * factor, mesh.faces, mesh.name)
        return None, {"kind": "mesh", "part": part, "figures": _figures(part, None, factor)}, None
    assert cloud is not None
    points, _ = prepare_points(cloud.points, max_points=max_points, voxel=voxel)
    helpers: list[_CutAhead] = []
    try:
        an = analyse(points, progress=say, carving=True, alpha="auto",
                     triangulated=lambda tri, dual: helpers.append(_CutAhead(tri, dual)) if tri.dim == 3 else None)
        marks = _marks(an)
    except BaseException:
        for helper in helpers:
            helper.stop()
        raise
    ahead = helpers[0] if helpers else None
    if ahead is not None:
        ahead.attach(an)
    spec = an.spec
    return an, {"kind": "cloud", "points": an.points, "n_points": len(an.points), "planar": bool(an.planar), "marks": marks,
                "spectrum": {"min": spec.min, "median": spec.median, "max": spec.max}}, ahead


def _marks(an: Any) -> dict[str, Any]:
    from printprep.mca.alpha import resolve_alpha

    spec = an.spec
    ascending = spec.radii[::-1]  # the slider's steps: SLIDER_STEPS quantiles of the radii, each step passes as many simplices
    steps = ascending[np.round(np.linspace(0, len(ascending) - 1, SLIDER_STEPS + 1)).astype(int)]
    marks: dict[str, Any] = {"min": repr(float(spec.min)), "max": repr(float(spec.max)), "rules": {}, "rungs": [],
                             "steps": [float(x) for x in steps]}
    for rule in RULES[1:]:
        try:
            marks["rules"][rule] = float(resolve_alpha(rule, an.tri, an.dual, spec, an.spacing)[0])
        except PrintprepError:
            continue
    return marks


def _mesh(an: Any, source: Path, factor: float, alpha_text: str, solid: bool, say: Any, show: Any, tell: Any, moved_on: Any) -> dict[str, Any]:
    from printprep.mca import extract
    from printprep.mca.alpha import parse_alpha

    res = extract(an, alpha=parse_alpha(alpha_text), solid=solid, progress=say, name=source.stem)
    part = Mesh(res.mesh.vertices * factor, res.mesh.faces, source.stem)
    show(part)
    say("checking the result")
    figures = _figures(part, res, factor, early=tell, moved_on=moved_on)
    figures["alpha_value"], figures["rule"] = float(res.alpha), res.rule
    rungs = None
    if res.rule == "auto" and "ladder" in res.stats:
        rungs = [float(r["alpha"]) for r in res.stats["ladder"] if not r.get("sealing")]
    return {"figures": figures, "rungs": rungs}  # the part went before, by ``show``


def _figures(part: Mesh, res: Any, factor: float, *, early: Any = None, moved_on: Any = None) -> dict[str, Any]:
    """The mesh's figures, as ``printprep mesh`` checks it. PyMeshLab's checks run in their child (a crust's
    self-intersections can take half a minute): ``early`` gets the figures without them at once, and when
    ``moved_on()`` says the page asked for another alpha, they are dropped and the figures say so."""
    from printprep.validate import start_validation

    stats = res.stats if res is not None else {}
    pending = start_validation(part)
    if early is not None and not pending.ready():
        early(_read(part, pending.provisional(), stats, factor, "checking pinched vertices and self-intersections"))
    while moved_on is not None and not pending.ready(0.05):
        if moved_on():
            figures = _read(part, pending.provisional(), stats, factor, "pinched vertices and self-intersections not checked: another alpha was asked for")
            pending.cancel()
            return figures
    return _read(part, pending.result(), stats, factor, "")


def _read(part: Mesh, val: Any, stats: dict[str, Any], factor: float, pending: str) -> dict[str, Any]:
    """The figures of a validation; ``pending``: why PyMeshLab's checks are not in it yet ("" once they are).
    Printable is then None (not known) unless another check already failed."""
    from printprep.validate import cloud_verdict

    val, one_view = cloud_verdict(part, stats, factor, base=False, validation=val)
    waiting = {"non_manifold_vertices", "self_intersections"} if pending else set()
    failed = [c.name for c in val.failed if c.name not in waiting] + ([one_view.name] if one_view is not None and not one_view.passed else [])
    figures: dict[str, Any] = {
        "faces": len(part.faces),
        "shells": val.metrics["shells"],
        "watertight": val.count("boundary_edges") == 0 and val.count("non_manifold_edges") == 0,
        "printable": False if failed else (None if pending else True),
        "failed": failed,
        "pending": pending,
        "volume_mm3": float(val.metrics["volume_mm3"]),
        "size_mm": [float(x) for x in val.metrics["size_mm"]],
    }
    if "fidelity" in stats:
        fid = stats["fidelity"]
        figures["fidelity"] = {"points": int(fid["points"]), "within": int(fid["points"] - fid["points_off"]),
                               "tolerance_mm": float(fid["tolerance"] * factor), "unscanned_share": float(fid["unscanned_share"])}
    return figures
