"""Batches: the local pool and a Dask LocalCluster of 2 workers give the same rows; a rerun skips what is
up to date and redoes what changed; a worker that dies mid-task loses no file; a file that kills its worker
every time is an exit-5 row, not a hung batch; the summary is valid after Ctrl-C."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from printprep.batch import run_batch
from printprep.batch.engines import RETRIES, dask_client, dask_results, pool_results
from printprep.batch.task import FileTask, run_task
from printprep.profiles import load_profile

pytest.importorskip("distributed")

HERE = Path(__file__).parent
MESHES = HERE / "data" / "meshes"
EXAMPLE = HERE.parent / "examples" / "kitten.xyz"
FILES = ("trimesh_20mm-xyz-cube.stl", "assimp_invalid.off", "trimesh_box.STL", "admesh_block_fill-holes-bad.stl")
SAME = ("file", "status", "verdict", "volume_cm3", "fits", "outputs", "exit")  # all but the run and its seconds


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    src = tmp_path_factory.mktemp("in")
    for name in FILES:
        (src / name).write_bytes((MESHES / name).read_bytes())
    (src / "kitten.xyz").write_bytes(EXAMPLE.read_bytes())
    return src


def _csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _cli(*args: object, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "printprep", *map(str, args)], capture_output=True, text=True, timeout=timeout)


def test_the_cluster_gives_the_pools_rows_and_a_rerun_skips_them(folder, tmp_path) -> None:
    pool = run_batch(folder, profile="generic-fff", out_dir=tmp_path / "pool", jobs=2, pictures=False, quiet=True)
    dask = run_batch(folder, profile="generic-fff", out_dir=tmp_path / "dask", pictures=False, quiet=True, cluster="local:2")
    assert [[r[k] for k in SAME] for r in pool["rows"]] == [[r[k] for k in SAME] for r in dask["rows"]]
    assert len(pool["rows"]) == 5 and {r["status"] for r in pool["rows"]} == {"printable", "not printable", "failed"}
    assert [r["exit"] for r in pool["rows"]] == [0, 4, 3, 0, 3]  # sorted: admesh, assimp, kitten, cube, box
    # the sidecar names the input's bytes, and the record beside the outputs says what made them
    side = json.loads((tmp_path / "dask" / "trimesh_20mm-xyz-cube" / "trimesh_20mm-xyz-cube.json").read_text())
    from printprep.io import file_sha256

    assert side["source"] == {"file": "trimesh_20mm-xyz-cube.stl", "sha256": file_sha256(folder / "trimesh_20mm-xyz-cube.stl")}
    import jsonschema

    schema = json.loads((HERE.parent / "docs" / "schemas" / "batch-record.schema.json").read_text())
    for sub in ("trimesh_20mm-xyz-cube", "assimp_invalid", "kitten"):
        record = json.loads((tmp_path / "dask" / sub / "batch-record.json").read_text())
        jsonschema.validate(record, schema)
        assert record["input"]["sha256"] == file_sha256(next(folder.glob(sub + ".*")))
    again = run_batch(folder, profile="generic-fff", out_dir=tmp_path / "dask", pictures=False, quiet=True, cluster="local:2")
    assert [r["run"] for r in again["rows"]] == ["skipped"] * 5 and again["counts"]["skipped"] == 5
    assert [[r[k] for k in SAME] for r in again["rows"]] == [[r[k] for k in SAME] for r in dask["rows"]]
    assert "5 skipped (up to date)" in again["line"] and "5 skipped" in (tmp_path / "dask" / "summary.html").read_text()


def test_a_changed_input_profile_or_option_is_redone(folder, tmp_path) -> None:
    out = tmp_path / "out"
    run_batch(folder, profile="generic-fff", out_dir=out, pictures=False, quiet=True, jobs=2)
    work = tmp_path / "in"
    work.mkdir()
    for p in folder.iterdir():
        (work / p.name).write_bytes(p.read_bytes())
    (work / "trimesh_box.STL").write_bytes((MESHES / "trimesh_20mm-xyz-cube.stl").read_bytes())  # new bytes, same name
    rows = {r["file"]: r for r in run_batch(work, profile="generic-fff", out_dir=out, pictures=False, quiet=True, jobs=2)["rows"]}
    assert rows["trimesh_box.STL"]["run"] == "done" and rows["trimesh_box.STL"]["status"] == "printable"
    assert all(r["run"] == "skipped" for name, r in rows.items() if name != "trimesh_box.STL")
    (out / "trimesh_20mm-xyz-cube" / "trimesh_20mm-xyz-cube.stl").unlink()  # an output gone: that file is redone
    rows = {r["file"]: r for r in run_batch(work, profile="generic-fff", out_dir=out, pictures=False, quiet=True, jobs=2)["rows"]}
    assert [n for n, r in rows.items() if r["run"] == "done"] == ["trimesh_20mm-xyz-cube.stl"]
    assert (out / "trimesh_20mm-xyz-cube" / "trimesh_20mm-xyz-cube.stl").is_file()
    other = run_batch(work, profile="prusa-mk4", out_dir=out, pictures=False, quiet=True, jobs=2)  # another profile: all redone
    assert all(r["run"] == "done" for r in other["rows"])
    forced = run_batch(work, profile="prusa-mk4", out_dir=out, pictures=False, quiet=True, jobs=2, force=True)
    assert all(r["run"] == "done" for r in forced["rows"])


def test_sent_inputs_come_back_as_files_written_here(folder, tmp_path) -> None:
    out = tmp_path / "out"
    sent = run_batch(folder, profile="generic-fff", out_dir=out, pictures=False, quiet=True, cluster="local:2", send_inputs=True)
    pool = run_batch(folder, profile="generic-fff", out_dir=tmp_path / "pool", pictures=False, quiet=True, jobs=2)
    assert [[r[k] for k in SAME] for r in sent["rows"]] == [[r[k] for k in SAME] for r in pool["rows"]]
    for r in sent["rows"]:
        for name in r["outputs"].split():
            assert (out / name).stat().st_size > 0
    report = json.loads((out / "kitten" / "kitten.report.json").read_text())
    assert report["input"]["file"] == str((folder / "kitten.xyz").resolve())  # the client's path, not the worker's copy
    again = run_batch(folder, profile="generic-fff", out_dir=out, pictures=False, quiet=True, cluster="local:2", send_inputs=True)
    assert again["counts"]["skipped"] == 5


# ---------------------------------------------------------------- workers that die


def _dies_once_then_runs(task: FileTask) -> dict:
    """Stands in for a worker killed mid-task (the OOM killer, a node lost): the first try of each file ending
    in "die-once" kills its own process; a file ending in "always" does so every time."""
    marker = Path(task.out_dir or os.environ["PRINTPREP_TEST_MARKERS"]) / f".tried-{task.name}"
    stem = Path(task.name).stem
    if stem.endswith("always") or (stem.endswith("die-once") and not marker.exists()):
        marker.touch()
        os.kill(os.getpid(), signal.SIGKILL)
    return run_task(task)


def _tasks(tmp_path: Path) -> list[FileTask]:
    src = tmp_path / "in"
    src.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    names = ["a.stl", "b-die-once.stl", "c.stl", "d-always.stl"]
    for n in names:
        (src / n).write_bytes((MESHES / "trimesh_20mm-xyz-cube.stl").read_bytes())
    prof = load_profile("generic-fff")
    return [FileTask(name=n, path=str(src / n), folder=Path(n).stem, out_dir=str(out), profile=prof, options={"pictures": False}) for n in names]


def _check_killed(results: list[tuple[FileTask, dict]]) -> None:
    rows = {t.name: r["row"] for t, r in results}
    assert sorted(rows) == ["a.stl", "b-die-once.stl", "c.stl", "d-always.stl"]  # each file reported once
    assert len(results) == 4
    for name in ("a.stl", "b-die-once.stl", "c.stl"):
        assert rows[name]["status"] == "printable" and rows[name]["exit"] == 0, rows[name]
    assert rows["d-always.stl"]["exit"] == 5 and f"each of the {RETRIES + 1} times" in rows["d-always.stl"]["verdict"]


def test_the_pool_retries_a_file_whose_worker_died(tmp_path) -> None:
    tasks = _tasks(tmp_path)
    _check_killed(list(pool_results(tasks, 2, [lambda: 0], run=_dies_once_then_runs)))


def test_the_cluster_retries_a_file_whose_worker_died(tmp_path) -> None:
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers need not import this test module
    tasks = _tasks(tmp_path)
    with dask_client(None, "local:2") as client:
        _check_killed(list(dask_results(tasks, client, [lambda: 0], run=_dies_once_then_runs)))


def _workers(pid: int) -> list[int]:
    import psutil

    return [c.pid for c in psutil.Process(pid).children() if "spawn_main" in " ".join(c.cmdline()) and "resource_tracker" not in " ".join(c.cmdline())]


def test_a_worker_killed_from_outside_mid_task_loses_no_file(tmp_path) -> None:
    """The real thing: the batch runs as a user runs it, and both LocalCluster workers are killed (SIGKILL)
    while they are meshing; every file is still reported once, from a retry."""
    src = tmp_path / "in"
    src.mkdir()
    for i in range(4):
        (src / f"kitten{i}.xyz").write_bytes(EXAMPLE.read_bytes())
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "printprep", "batch", str(src), "--profile", "generic-fff", "-o", str(out), "--no-pictures",
                             "--cluster", "local:2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killed: list[int] = []
    deadline = time.monotonic() + 120
    while not killed and time.monotonic() < deadline and proc.poll() is None:
        started = [d for d in out.glob("kitten*") if d.is_dir() and not (d / "batch-record.json").exists()] if out.is_dir() else []
        if started:  # a task has made its folder and not finished: kill every worker
            for pid in _workers(proc.pid):
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
        time.sleep(0.05)
    stdout, stderr = proc.communicate(timeout=300)
    assert killed, "no worker was caught mid-task"
    assert proc.returncode == 0, stderr
    rows = _csv(out / "summary.csv")
    assert sorted(r["file"] for r in rows) == [f"kitten{i}.xyz" for i in range(4)]
    assert all(r["exit"] == "3" and r["status"] == "not printable" for r in rows), rows  # kitten at 1:1 is too small: 3, as alone
    assert "4 files: 0 printable, 4 not printable, 0 failed" in stdout


def test_ctrl_c_leaves_a_valid_summary_of_what_finished(tmp_path) -> None:
    src = tmp_path / "in"
    src.mkdir()
    (src / "a-cube.stl").write_bytes((MESHES / "trimesh_20mm-xyz-cube.stl").read_bytes())
    for i in range(12):
        (src / f"kitten{i:02d}.xyz").write_bytes(EXAMPLE.read_bytes())
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "printprep", "batch", str(src), "--profile", "generic-fff", "-o", str(out), "--no-pictures",
                             "-j", "1"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not ((out / "summary.csv").exists() and len(_csv(out / "summary.csv")) >= 1):
        time.sleep(0.05)  # the client has the first row
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "stopped:" in stderr and "lists what finished" in stderr
    rows = _csv(out / "summary.csv")
    assert 1 <= len(rows) < 13 and rows[0]["file"] == "a-cube.stl" and rows[0]["status"] == "printable"
    assert "stopped before the end" in (out / "summary.html").read_text()
    assert not list(out.rglob("*.part"))  # no half-written file
    assert "not finished" in stderr


def test_cluster_options_are_checked(folder, tmp_path) -> None:
    r = _cli("batch", folder, "--profile", "generic-fff", "-o", tmp_path / "o", "--cluster", "remote:2")
    assert r.returncode == 4 and "expected local:N" in r.stderr
    r = _cli("batch", folder, "--profile", "generic-fff", "-o", tmp_path / "o", "--send-inputs")
    assert r.returncode == 4 and "--send-inputs is for --scheduler or --cluster" in r.stderr
    r = _cli("batch", folder, "--profile", "generic-fff", "-o", tmp_path / "o", "--scheduler", "tcp://127.0.0.1:1", timeout=60)
    assert r.returncode == 4 and "no Dask scheduler answered" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o" / "summary.csv").exists()


def test_without_dask_the_error_says_how_to_install_it(folder, tmp_path, monkeypatch) -> None:
    from printprep.errors import InputError

    monkeypatch.setitem(sys.modules, "distributed", None)  # as if the cluster extra were not installed
    with pytest.raises(InputError, match=r"pip install -c requirements.lock -e '\.\[cluster\]'"):
        run_batch(folder, profile="generic-fff", out_dir=tmp_path / "o", pictures=False, quiet=True, cluster="local:2")


def test_a_file_that_cannot_be_hashed_does_not_stop_the_batch(tmp_path, monkeypatch) -> None:
    """Hashing for the resume record fails (as for a file the user may not read): the file still runs, and
    with no record it is not skipped next time."""
    import printprep.batch as batch
    import printprep.batch.task as task_mod

    real = task_mod.file_sha256

    def refuse(path):
        if Path(path).name == "locked.stl":
            raise PermissionError(13, "Permission denied", str(path))
        return real(path)

    monkeypatch.setattr(batch, "file_sha256", refuse)
    monkeypatch.setattr(task_mod, "file_sha256", refuse)  # the pool's workers are forked: they see it too
    src = tmp_path / "in"
    src.mkdir()
    for name in ("cube.stl", "locked.stl"):
        (src / name).write_bytes((MESHES / "trimesh_20mm-xyz-cube.stl").read_bytes())
    for _ in range(2):
        rows = {r["file"]: r for r in run_batch(src, profile="generic-fff", out_dir=tmp_path / "o", pictures=False, quiet=True, jobs=2)["rows"]}
        assert rows["locked.stl"]["status"] == "printable" and rows["locked.stl"]["run"] == "done"
    assert rows["cube.stl"]["run"] == "skipped"
