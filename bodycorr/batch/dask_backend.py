"""The Dask backend: one ``distributed`` task per scan, on a running cluster or a LocalCluster.

The task runs the same worker-side function as the local pool, so the results are the same.
Timeouts are enforced inside the task (an exception raised in the task's thread, which takes effect
between Python bytecodes, i.e. within a few seconds for numpy/scipy work); a worker that dies is
retried by Dask and finally recorded as failed with the reason Dask gives.

Dask is an optional dependency (``pip install bodycorr[dask]``): :func:`require_distributed` says
so in one line when it is missing.
"""
from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path

from data_schema.errors import InputError

from .inputs import BatchInput
from .job import JobSpec
from .local import SetupFailed
from .worker import (ScanTimeout, describe_error, limit_threads, record_failure, run_scan, setup_failure,
                     timeout_reason, worker_context)

#: How long a client waits for a scheduler that does not answer.
CONNECT_TIMEOUT = "20s"
#: Why Dask is needed, with what to install.
MISSING_DASK = "Dask is not installed; --scheduler and --dask-local need it (pip install 'bodycorr[dask]')"


def require_distributed():
    """The ``distributed`` module, or InputError saying how to install it."""
    try:
        import distributed
    except ImportError:
        raise InputError(MISSING_DASK) from None
    return distributed


class _TimeoutHere(ScanTimeout):
    """Raised asynchronously in a Dask task's thread."""


def _raise_in_thread(thread_id: int, exc_type: type) -> None:
    ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(thread_id), ctypes.py_object(exc_type))


def _dask_task(spec: JobSpec, item: BatchInput, out_dir: str, timeout: float | None) -> dict:
    """One scan on a Dask worker (the local workers' function, plus an in-task timeout)."""
    limit_threads()
    try:
        context = worker_context(spec)
    except BaseException as e:  # noqa: BLE001 - reported as a set-up failure of the batch
        return setup_failure(item, e)
    timer = None
    if timeout:
        # A thread cannot be killed; raising ScanTimeout in it stops the scan at its next bytecode.
        timer = threading.Timer(timeout, _raise_in_thread, args=(threading.get_ident(), _TimeoutHere))
        timer.daemon = True
        timer.start()
    try:
        entry = run_scan(spec, item, out_dir, context)
    except _TimeoutHere:  # fired outside the job (e.g. while publishing): a timeout too
        entry = {"id": item.id, "input": item.path, "status": "failed", "error_type": "Timeout"}
    finally:
        if timer is not None:
            timer.cancel()
    if entry.get("error_type") == "Timeout" and timeout:
        recorded = record_failure(Path(out_dir), item, timeout_reason(timeout), "Timeout")
        entry.update(reason=recorded["reason"], error_type="Timeout")
        entry.setdefault("finished", recorded["finished"])
    return entry


def run_dask(todo: list[BatchInput], out_dir: Path, spec: JobSpec, timeout: float | None,
             scheduler: str | None, dask_local: int | None, on_result: Callable[[dict], None],
             security=None) -> dict:
    """Run ``todo`` on Dask, calling ``on_result(entry)`` as each scan ends; returns what to record
    of the engine (scheduler, number of workers). Raises :class:`SetupFailed` if the job cannot be
    set up, InputError if the scheduler cannot be reached."""
    distributed = require_distributed()
    info = {}
    with contextlib.ExitStack() as stack:
        if scheduler:
            try:
                client = stack.enter_context(distributed.Client(scheduler, timeout=CONNECT_TIMEOUT,
                                                                security=security))
            except (OSError, TimeoutError, ValueError, TypeError) as e:
                raise InputError(f"cannot connect to the Dask scheduler ({type(e).__name__}: {e})", path=scheduler,
                                 hint="check the address (tcp://host:8786) and that the scheduler is running") from None
            info["scheduler"] = scheduler
        else:
            # Dask's own rule for dying workers applies: the scans that were on a worker that died are
            # retried (distributed.scheduler.allowed-failures, default 3), so a scan that crashes its
            # worker costs a few worker restarts before it is recorded as failed, and the scans that
            # happened to share that worker are not blamed for it.
            cluster = stack.enter_context(distributed.LocalCluster(
                n_workers=int(dask_local), threads_per_worker=1, processes=True, dashboard_address=None,
                silence_logs=logging.ERROR))
            client = stack.enter_context(distributed.Client(cluster))
            info["scheduler"] = f"LocalCluster({dask_local} workers)"
        info["dask_workers"] = len(client.scheduler_info().get("workers", {}))
        token = f"{os.getpid()}-{time.monotonic_ns()}"
        # Workers may run elsewhere (another cwd, another machine on a shared file system): absolute paths.
        futures = {client.submit(_dask_task, spec, BatchInput(item.id, str(Path(item.path).resolve())),
                                 str(out_dir.resolve()), timeout, pure=False,
                                 key=f"bodycorr-scan-{item.id}-{token}"): item for item in todo}
        for fut in distributed.as_completed(list(futures)):
            item = futures[fut]
            try:
                entry = fut.result()
            except Exception as e:  # noqa: BLE001 - KilledWorker, CancelledError, a lost connection...
                reason, etype = describe_error(e)
                if etype == "KilledWorker":
                    etype = "WorkerDied"
                    reason = (f"the Dask worker running this scan died, on every retry (out of memory or a crash "
                              f"in native code; {reason})")
                else:
                    reason = f"the Dask task failed ({reason})"
                entry = record_failure(out_dir, item, reason, etype)
            if entry.get("setup_failed"):
                for f in futures:
                    f.cancel()
                raise SetupFailed(entry["reason"], entry["error_type"])
            on_result(entry)
    return info
