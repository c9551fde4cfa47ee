"""Where a batch's tasks run: a local process pool (the default) or a Dask cluster (``--scheduler``,
``--cluster local:N``). Both yield each file's result as it finishes, in any order, and both survive a
worker that dies: its file is tried again (at most ``RETRIES`` more times), and a file that stops its worker
every time is a row with exit 5 instead of a hung batch.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import signal
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from printprep.backend import die_with_parent
from printprep.batch.task import DAEMON_WORKER, FileTask, empty_row, run_task
from printprep.errors import InputError

__all__ = ["RETRIES", "pool_results", "dask_results", "dask_client", "killed_row", "WORKER_SHARE", "WORKER_BASE", "worker_memory"]

RETRIES = 2  # times a file is tried again after its worker died
WORKER_SHARE = 0.8  # of the available memory, shared out among the workers
WORKER_BASE = 2 << 30  # address space the interpreter and its libraries reserve (thread stacks, BLAS arenas)
CLUSTER_EXTRA = "pip install -c requirements.lock -e '.[cluster]'"

Results = Iterator[tuple[FileTask, dict[str, Any]]]  # (task, run_task's result)
Running = Callable[[], int]


def worker_memory(jobs: int) -> int | None:
    """The address space each of ``jobs`` workers may take: WORKER_SHARE of the available memory, shared out,
    plus WORKER_BASE for the interpreter's and the libraries' reservations (virtual, mostly unused)."""
    from printprep.io.claims import available_memory

    avail = available_memory()
    return None if avail is None else int(WORKER_SHARE * avail / max(jobs, 1)) + WORKER_BASE


def killed_row(task: FileTask, tries: int) -> dict[str, Any]:
    row = empty_row(task.name)
    row.update(exit=5, verdict=f"error: it stopped its worker each of the {tries} times it was tried (killed or crashed); no output was kept")
    return row


# ---------------------------------------------------------------- the local pool


def _worker_init(limit: int | None, started: Any) -> None:
    """In each pool worker: Ctrl-C is the parent's to handle; an address-space limit, so that one file
    cannot take the machine (and the other workers) down (past it an allocation fails with MemoryError,
    which becomes that file's row)."""
    global _STARTED
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent()  # the batch's end, however it ends, ends its workers
    _STARTED = started
    _warm_up()
    _limit_worker_memory(limit)


_STARTED: Any = None


def _pool_task(task: FileTask, run: Callable[[FileTask], dict[str, Any]]) -> dict[str, Any]:
    _STARTED.put(task.name)  # which files a dead worker may have been running
    return run(task)


def pool_results(tasks: list[FileTask], jobs: int, running: list[Running], run: Callable[[FileTask], dict[str, Any]] = run_task) -> Results:
    """Run ``tasks`` in a process pool of ``jobs`` workers. A worker that dies breaks a
    ProcessPoolExecutor for every file in it; the files that had started are then tried again each alone
    (so that a death is charged to the file that caused it), the others go back to a new pool."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    started = ctx.SimpleQueue()  # put() writes at once: a worker killed just after has still said it started
    tries = {t.name: 0 for t in tasks}
    todo = list(tasks)
    suspects: list[FileTask] = []
    while todo or suspects:
        if suspects:  # alone, one at a time
            batch, workers = [suspects.pop(0)], 1
        else:
            batch, workers, todo = todo, jobs, []
        seen: set[str] = set()
        finished: set[str] = set()
        pool = ProcessPoolExecutor(max_workers=max(1, workers), mp_context=ctx, initializer=_worker_init,
                                   initargs=(worker_memory(workers), started))
        futures: dict[Future[dict[str, Any]], FileTask] = {pool.submit(_pool_task, t, run): t for t in batch}
        running[0] = functools.partial(_running, started, seen, finished)
        broken: list[FileTask] = []
        try:
            pending = set(futures)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    task = futures[fut]
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        broken.append(task)
                        continue
                    finished.add(task.name)
                    yield task, result
        except BaseException:
            _terminate(pool)
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        _drain(started, seen)
        charged = [t for t in broken if t.name in seen] or broken  # none started: the pool itself failed
        for task in broken:
            if task not in charged:
                todo.append(task)
                continue
            tries[task.name] += 1
            if tries[task.name] > RETRIES:
                yield task, {"row": killed_row(task, tries[task.name]), "record": None, "files": {}}
            else:
                suspects.append(task)


def _running(started: Any, seen: set[str], finished: set[str]) -> int:
    return len(_drain(started, seen) - finished)


_DRAINING = threading.Lock()  # the progress bar's thread and the pool's loop both read the queue


def _drain(started: Any, seen: set[str]) -> set[str]:
    with _DRAINING, contextlib.suppress(OSError, ValueError):
        while not started.empty():
            seen.add(started.get())
    return seen


def _terminate(pool: ProcessPoolExecutor) -> None:
    """Stop the pool's workers now (Ctrl-C): their outputs are atomic, so a stopped file leaves none."""
    for proc in list(getattr(pool, "_processes", {}).values()):
        with contextlib.suppress(OSError, AttributeError):
            proc.terminate()


# ---------------------------------------------------------------- Dask


@contextlib.contextmanager
def dask_client(scheduler: str | None, cluster: str | None) -> Iterator[Any]:
    """A ``distributed.Client`` on a running scheduler (``scheduler``) or on a LocalCluster of N workers
    (``cluster`` = "local:N"), each worker one thread (a file is one task; the job uses both its threads
    and forked children itself)."""
    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError:
        raise InputError(f"--scheduler and --cluster need Dask's distributed scheduler, an optional extra: {CLUSTER_EXTRA}") from None
    if cluster is not None:
        kind, _, count = cluster.partition(":")
        if kind != "local" or not count.isdigit() or int(count) < 1:
            raise InputError(f"--cluster {cluster}: expected local:N, N workers on this machine (e.g. local:2)")
        n = int(count)
        share = worker_memory(n)
        settings = {
            "distributed.worker.daemon": False,  # printprep forks a child per library call
            "distributed.scheduler.allowed-failures": RETRIES,
            # a worker holds only the file it runs: a worker's death is then charged to that file alone
            # (with the default 1.1 a queued neighbour was charged too, and reported as a killer)
            "distributed.scheduler.worker-saturation": 1.0,
            "distributed.worker.memory.terminate": 0.98,
            # the job in a worker as in the pool (measured on 30 parts with pictures: 22.3 s -> 19.6 s, the pool
            # 17.2 s): no stack sampling every 10 ms, no 20 ms event-loop tick; no MALLOC_TRIM_THRESHOLD_ (it would
            # hand freed memory back at once and turn printprep.keep_freed_memory off) nor 1-thread BLAS limits
            "distributed.worker.profile.enabled": False,
            "distributed.admin.tick.interval": "1s",
            "distributed.worker.memory.monitor-interval": "1s",
            "distributed.admin.system-monitor.interval": "2s",
            "distributed.admin.system-monitor.gil.enabled": False,
            "distributed.nanny.pre-spawn-environ": {},
        }
        with dask.config.set(settings), LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                                                     memory_limit=share - WORKER_BASE if share else "auto", silence_logs=logging.ERROR) as lc, \
                Client(lc) as client:
            client.run(_limit_worker_memory, share)
            client.run(_warm_up)
            yield client
        return
    try:
        client = Client(scheduler, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"--scheduler {scheduler}: no Dask scheduler answered there ({type(exc).__name__}: {exc})") from None
    with client:
        daemons = [w for w, d in client.run(_is_daemon).items() if d]
        if daemons:
            raise InputError(f"{len(daemons)} of the scheduler's workers cannot run printprep: {DAEMON_WORKER}")
        client.run(_warm_up)
        yield client


def _warm_up() -> None:
    """In each worker's main thread (the pool's initializer; ``Client.run`` on Dask): the libraries a task
    imports. A Dask task runs in another thread, where PyMeshLab imported first corrupted the heap at exit in
    1 run of 10 (pipeline._later_imports) and where the backend cannot preload it for its forked children;
    imported here, the children inherit it and the first file does not pay the imports."""
    import pymeshlab  # noqa: F401
    from igl.copyleft import cgal  # noqa: F401

    from printprep import keep_freed_memory, no_huge_pages

    no_huge_pages()  # what the CLI does at start (a forked pool worker has it from its parent already)
    keep_freed_memory()

    import printprep.pipeline  # noqa: F401
    import printprep.report  # noqa: F401


def _limit_worker_memory(limit: int | None) -> None:
    """An address-space limit for this worker (the pool's; the LocalCluster's through ``Client.run``)."""
    if limit:
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def _is_daemon() -> bool:
    import multiprocessing

    return bool(multiprocessing.current_process().daemon)


def allowed_failures(client: Any) -> int | None:
    """How many times the scheduler retries a task whose worker died (its ``allowed-failures``)."""
    try:
        return int(client.run_on_scheduler(lambda dask_scheduler: dask_scheduler.allowed_failures))
    except Exception:  # noqa: BLE001 - an old or locked-down scheduler: unknown
        return None


WINDOW = 4  # tasks in flight per worker thread: the scheduler (and, with sent inputs, memory) holds only these


def dask_results(tasks: list[FileTask], client: Any, running: list[Running], run: Callable[[FileTask], dict[str, Any]] = run_task,
                 prepare: Callable[[FileTask], FileTask] | None = None) -> Results:
    """One Dask task per file, submitted WINDOW per worker thread ahead of the results (``prepare``, e.g.
    reading the file's bytes to send, runs at submission). The scheduler retries a task whose worker died
    (allowed-failures: RETRIES on the LocalCluster printprep starts; a running scheduler's own setting
    otherwise), then fails it with KilledWorker, which is that file's row."""
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    token = os.urandom(4).hex()
    retries = allowed_failures(client)
    threads = max(1, sum(client.nthreads().values()))
    queue = list(enumerate(tasks))
    futures: dict[Any, FileTask] = {}

    def submit() -> Any:
        i, task = queue.pop(0)
        fut = client.submit(run, prepare(task) if prepare else task, key=f"printprep-{token}-{i}", pure=False)
        futures[fut] = task
        return fut

    running[0] = lambda: sum(len(keys) for keys in client.processing().values())
    pending = as_completed([submit() for _ in range(min(len(queue), WINDOW * threads))])
    try:
        for fut in pending:
            task = futures.pop(fut)
            try:
                result = fut.result()
            except KilledWorker:
                tried = (retries if retries is not None else RETRIES) + 1
                result = {"row": killed_row(task, tried), "record": None, "files": {}}
            except Exception as exc:  # noqa: BLE001 - the task itself never raises; this is the engine's failure
                row = empty_row(task.name)
                row.update(verdict=f"error: the cluster failed this file ({type(exc).__name__}: {exc})", exit=5)
                result = {"row": row, "record": None, "files": {}}
            fut.release()
            if queue:
                pending.add(submit())
            yield task, result
    finally:
        client.cancel(list(futures))
