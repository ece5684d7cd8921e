"""The worker side of a batch: one scan run, its result published or its failure recorded.

The same functions run in the local pool's processes and in Dask tasks, so both backends give the
same results.
"""
from __future__ import annotations

import contextlib
import ctypes
import json
import os
import signal
import socket
import sys
import threading
import time
import traceback
from pathlib import Path

from data_schema.atomic import write_json
from data_schema.errors import InputError
from data_schema.result import jsonable
from data_schema.result_folder import REPORT, make_temporary_folder, remove_folder

from .inputs import BatchInput
from .job import JobSpec, resolve
from .manifest import key_figures, now
from .results import publish_result, validate_result, write_failure

#: Environment variables that set the thread count of BLAS / OpenMP libraries: one thread per worker,
#: since the batch's parallelism is its processes.
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS",
              "VECLIB_MAXIMUM_THREADS")
#: Linux prctl option: the signal a process gets when its parent dies.
_PR_SET_PDEATHSIG = 1
_KB_PER_MB = 1024


class ScanTimeout(Exception):
    """Raised inside a Dask task whose scan ran longer than the batch's timeout."""


def timeout_reason(timeout: float | None) -> str:
    """The reason recorded for a scan stopped at the timeout."""
    return f"timed out after {timeout:g} s (the scan was stopped)" if timeout else "timed out (the scan was stopped)"


def describe_error(e: BaseException) -> tuple[str, str]:
    """(reason, error type): InputError messages verbatim, others as 'Type: message'."""
    if isinstance(e, InputError):
        return str(e), type(e).__name__
    msg = str(e).strip()
    return (f"{type(e).__name__}: {msg}" if msg else type(e).__name__), type(e).__name__


def worker_name(pid: int | None = None) -> str:
    """``host:pid`` of a worker process (this one by default)."""
    return f"{socket.gethostname()}:{os.getpid() if pid is None else pid}"


def record_failure(out_dir: Path, item: BatchInput, reason: str, error_type: str, **extra) -> dict:
    """Write ``OUT/<id>/error.log`` for a scan that failed outside :func:`run_scan` (its worker died,
    it timed out, Dask lost it) and return its manifest entry."""
    with contextlib.suppress(OSError, InputError):
        write_failure(out_dir, item.id, f"{item.path}\n{reason}\n")
    return {"id": item.id, "input": item.path, "status": "failed", "reason": reason, "error_type": error_type,
            **extra, "finished": now()}


def limit_threads() -> None:
    """One BLAS/OpenMP thread in this process (also for libraries already loaded)."""
    for k in THREAD_ENV:
        os.environ[k] = "1"
    with contextlib.suppress(Exception):
        from threadpoolctl import threadpool_limits
        threadpool_limits(1)


@contextlib.contextmanager
def single_thread_env():
    """Worker processes started inside inherit the environment: one BLAS/OpenMP thread each."""
    saved = {k: os.environ.get(k) for k in THREAD_ENV}
    for k in THREAD_ENV:
        os.environ[k] = "1"
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def die_with_parent() -> None:
    """Linux: this worker gets SIGKILL when the batch process dies (so no orphan keeps running)."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            libc = ctypes.CDLL("libc.so.6", use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL))


def _peak_rss_mb() -> float | None:
    """Peak resident memory of this (worker) process so far, in MB."""
    try:
        import resource
        kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    except (ImportError, OSError):
        return None
    # ru_maxrss is in bytes on macOS, in kilobytes elsewhere
    return round(kb / (_KB_PER_MB * _KB_PER_MB) if sys.platform == "darwin" else kb / _KB_PER_MB, 1)


_CONTEXT_CACHE: dict[str, dict | BaseException] = {}
_CONTEXT_LOCK = threading.Lock()


def worker_context(spec: JobSpec) -> dict:
    """The set-up result, once per worker process (cached by the spec's description; a set-up that
    failed raises its error again)."""
    key = json.dumps(spec.describe(), sort_keys=True)
    with _CONTEXT_LOCK:
        if key not in _CONTEXT_CACHE:
            _CONTEXT_CACHE.clear()  # one job per worker at a time: drop assets of an older batch
            try:
                _CONTEXT_CACHE[key] = spec.set_up()
            except BaseException as e:  # noqa: BLE001 - kept, and raised for every scan of this worker
                _CONTEXT_CACHE[key] = e
        ctx = _CONTEXT_CACHE[key]
    if isinstance(ctx, BaseException):
        raise ctx
    return ctx


def setup_failure(item: BatchInput, e: BaseException) -> dict:
    """The entry a task returns when the job cannot be set up: the batch stops on it."""
    reason, etype = describe_error(e)
    return {"id": item.id, "setup_failed": True, "reason": reason, "error_type": etype,
            "traceback": "".join(traceback.format_exception(e))}


def run_scan(spec: JobSpec, item: BatchInput, out_dir: str | os.PathLike, context: dict) -> dict:
    """Run the job on one scan, publish its result atomically and return the manifest entry.

    Never raises for a failure of the scan (InputError, any other exception, a
    :class:`ScanTimeout`): the failure is written to ``OUT/<id>/error.log`` and returned as the entry.
    """
    out_dir = Path(out_dir)
    t0 = time.perf_counter()
    entry = {"id": item.id, "input": item.path, "status": "failed", "reason": None, "error_type": None,
             "started": now(), "worker": worker_name()}
    # The job writes into a private folder inside OUT/<id>.tmp-XXXX/ (so that any temporary file it
    # makes is in there too); only a complete, validated result is renamed to OUT/<id>/.
    container = make_temporary_folder(out_dir / item.id, "batch-work")
    tmp = container / "result"
    try:
        fn = resolve(spec.function)
        report = fn(item.path, str(tmp), **context, **spec.options)
        tmp.mkdir(exist_ok=True)
        if not (tmp / REPORT).exists():
            if not isinstance(report, dict):
                raise RuntimeError("the job wrote no report.json and returned no report")
            write_json(tmp / REPORT, jsonable(report), fsync=True)
        why = validate_result(tmp, spec.outputs)
        if why:
            raise RuntimeError(f"the job's result is incomplete: {why}")
        report_on_disk = json.loads((tmp / REPORT).read_text())
        publish_result(tmp, out_dir / item.id)
        remove_folder(container)
        entry.update(status="done", **key_figures(report_on_disk))
        entry["timings"] = {"total_s": round(time.perf_counter() - t0, 3),
                            "job": jsonable(report_on_disk.get("timings") or {})}
    except BaseException as e:  # noqa: BLE001 - every failure of one scan is recorded, none escapes
        if isinstance(e, (KeyboardInterrupt, SystemExit)) and not isinstance(e, ScanTimeout):
            remove_folder(container)
            raise
        reason, etype = describe_error(e)
        if isinstance(e, ScanTimeout):
            reason, etype = str(e) or timeout_reason(None), "Timeout"
        entry.update(reason=reason, error_type=etype)
        text = f"{item.path}\n{reason}\n"
        if not isinstance(e, (InputError, ScanTimeout)):
            text += "\n" + "".join(traceback.format_exception(e))
        remove_folder(container)
        with contextlib.suppress(OSError, InputError):
            write_failure(out_dir, item.id, text)
        entry["timings"] = {"total_s": round(time.perf_counter() - t0, 3)}
    entry["finished"] = now()
    entry["worker_peak_rss_mb"] = _peak_rss_mb()
    return entry
