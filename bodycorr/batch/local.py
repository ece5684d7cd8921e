"""The local backend: scans in a pool of worker processes on this machine (pebble).

:class:`pebble.ProcessPool` rather than :class:`concurrent.futures.ProcessPoolExecutor`, because
that pool cannot stop one task (no per-task timeout) and, when one worker dies, fails every pending
task without saying which scan killed it. pebble stops a task that runs past its timeout by ending
its worker, charges a dying worker to exactly the task it was running (``ProcessExpired``), replaces
both workers, and retires a worker after ``max_tasks`` tasks.
"""
from __future__ import annotations

import concurrent.futures
import contextlib
import logging
import os
import time
from collections.abc import Callable
from pathlib import Path

from data_schema.result_folder import remove_folder

from .inputs import BatchInput
from .job import JobSpec
from .results import unfinished_folders
from .worker import (die_with_parent, limit_threads, record_failure, run_scan, setup_failure, single_thread_env,
                     timeout_reason, worker_context, worker_name)

log = logging.getLogger(__name__)

#: How often (seconds) the batch looks at its running scans, to time the ones that fail.
_POLL_S = 0.25


class SetupFailed(Exception):
    """The job could not be set up in a worker: the batch stops."""

    def __init__(self, reason: str, etype: str):
        super().__init__(reason)
        self.reason, self.etype = reason, etype


def _signal_name(exitcode: int | None) -> str:
    import signal

    if exitcode is None:
        return "still running"
    if exitcode < 0:
        try:
            return f"killed by signal {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exited with code {exitcode}"


def _init_worker(spec: JobSpec, parent_pid: int) -> None:
    """Start of a local worker: die with the batch, one BLAS thread, logging, then the set-up (its
    failure is kept and reported by the first scan, :func:`bodycorr.batch.worker.worker_context`)."""
    die_with_parent()
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(0)
    limit_threads()
    logging.basicConfig(level=spec.log_level, format="%(levelname)s %(name)s: %(message)s")
    # A set-up error is kept in the cache and reported by the worker's first scan: an initializer that
    # raises would make pebble restart the worker again and again.
    with contextlib.suppress(BaseException):
        worker_context(spec)


def _local_task(spec: JobSpec, item: BatchInput, out_dir: str) -> dict:
    """One scan in a local worker."""
    try:
        context = worker_context(spec)
    except BaseException as e:  # noqa: BLE001 - the batch stops with this reason
        return setup_failure(item, e)
    return run_scan(spec, item, out_dir, context)


def run_local(todo: list[BatchInput], out_dir: Path, spec: JobSpec, workers: int, timeout: float | None,
              max_tasks: int, on_result: Callable[[dict], None]) -> None:
    """Run ``todo`` on ``workers`` local processes (``spawn``), calling ``on_result(entry)`` in this
    process as each scan ends. Raises :class:`SetupFailed` if the job cannot be set up."""
    import multiprocessing

    import pebble

    with single_thread_env():  # for every worker the pool starts, replacements included
        pool = pebble.ProcessPool(max_workers=workers, max_tasks=max(1, int(max_tasks)), initializer=_init_worker,
                                  initargs=(spec, os.getpid()), context=multiprocessing.get_context("spawn"))
        try:
            _collect(pool, todo, out_dir, spec, timeout, on_result)
        finally:
            pool.stop()
            pool.join()


def _collect(pool, todo: list[BatchInput], out_dir: Path, spec: JobSpec, timeout: float | None,
             on_result: Callable[[dict], None]) -> None:
    """Submit every scan, then pass each entry to ``on_result`` as its scan ends."""
    import pebble

    futures = {pool.submit(_local_task, timeout, spec, item, str(out_dir)): item for item in todo}
    started: dict[concurrent.futures.Future, float] = {}
    pending = set(futures)
    while pending:
        done, pending = concurrent.futures.wait(pending, timeout=_POLL_S,
                                                return_when=concurrent.futures.FIRST_COMPLETED)
        t = time.monotonic()
        for f in pending:
            if f not in started and f.running():
                started[f] = t
        for f in sorted(done, key=lambda f: started.get(f, t)):
            item = futures[f]
            elapsed = round(t - started.get(f, t), 3)
            try:
                entry = f.result()
            except TimeoutError:
                entry = _in_flight_failure(out_dir, item, timeout_reason(timeout), "Timeout", elapsed)
            except pebble.ProcessExpired as e:
                entry = _in_flight_failure(
                    out_dir, item, f"the worker process running this scan died ({_signal_name(e.exitcode)}; "
                                   "out of memory or a crash in native code)", "WorkerDied", elapsed, e.pid)
            except Exception as e:  # noqa: BLE001 - the task could not run (pickling, the pool broke)
                entry = _in_flight_failure(out_dir, item, f"the worker could not run this scan "
                                                          f"({type(e).__name__}: {e})", type(e).__name__, elapsed)
            if entry.get("setup_failed"):
                log.debug("worker set-up failed:\n%s", entry.get("traceback", ""))
                raise SetupFailed(entry["reason"], entry["error_type"])
            on_result(entry)


def _in_flight_failure(out_dir: Path, item: BatchInput, reason: str, etype: str, elapsed: float,
                       pid: int | None = None) -> dict:
    """A scan whose worker was stopped or died: its unfinished folder removed, its failure recorded."""
    for t in unfinished_folders(out_dir, item.id):
        remove_folder(t)
    extra = {"worker": worker_name(pid)} if pid else {}
    return record_failure(out_dir, item, reason, etype, timings={"total_s": elapsed}, **extra)
