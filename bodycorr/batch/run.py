"""The batch itself: checks, resume, the manifest kept up to date, the backend that runs the scans."""
from __future__ import annotations

import contextlib
import json
import logging
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from data_schema.errors import InputError
from data_schema.result import jsonable
from data_schema.result_folder import REPORT, marker_kind, remove_folder, write_marker

from .inputs import BatchInput
from .job import JobSpec
from .local import SetupFailed, run_local
from .manifest import (MANIFEST, MANIFEST_FORMAT, MANIFEST_VERSION, Manifest, fingerprint, key_figures, now,
                       read_manifest)
from .results import check_batch_folder, check_item_folders, unfinished_folders, validate_result

log = logging.getLogger(__name__)

#: Local workers by default: at most this many (each takes about a core and 1.5 GB for the pipeline).
DEFAULT_MAX_WORKERS = 2
#: The share of the available memory the local workers may plan to use.
_MEMORY_SHARE = 0.8
_GB = 2**30
#: Held (flock) while a batch runs in its folder: a second batch on the same folder is refused.
_LOCK = ".batch.lock"


@dataclass(frozen=True)
class BatchSummary:
    """What a batch did: the manifest's entries and counts."""

    out_dir: str
    entries: tuple[dict, ...]
    counts: dict
    seconds: float
    engine: dict

    @property
    def exit_code(self) -> int:
        """0 if every scan has a result, 1 if some failed."""
        return 1 if self.counts.get("failed", 0) or self.counts.get("pending", 0) else 0


def default_workers(memory_per_worker_gb: float | None = 1.5) -> int:
    """min(2, cpus), capped so that the workers fit in the available memory."""
    n = max(1, min(DEFAULT_MAX_WORKERS, os.cpu_count() or 1))
    return cap_workers(n, memory_per_worker_gb)


def cap_workers(n: int, memory_per_worker_gb: float | None) -> int:
    """``n`` workers, fewer if ``n * memory_per_worker_gb`` exceeds 80% of the available memory."""
    if not memory_per_worker_gb:
        return max(1, n)
    try:
        import psutil
        avail = psutil.virtual_memory().available
    except Exception:  # noqa: BLE001 - without psutil (it comes with dask.distributed), trust the caller
        return max(1, n)
    fit = int(_MEMORY_SHARE * avail / (memory_per_worker_gb * _GB))
    if fit < n:
        log.warning("using %d worker(s) instead of %d: %.1f GB available, about %.1f GB needed per worker",
                    max(1, fit), n, avail / _GB, memory_per_worker_gb)
    return max(1, min(n, fit))


@contextlib.contextmanager
def _lock(out_dir: Path):
    import fcntl

    fh = open(out_dir / _LOCK, "a+")  # noqa: SIM115 - held open for the whole batch
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError("another batch is running in this folder", path=out_dir,
                             hint="wait for it to finish or choose another --out") from None
        yield
    finally:
        fh.close()


def _plan(inputs: Sequence[BatchInput], out: Path, spec: JobSpec, previous: dict | None, resume: bool,
          overwrite: bool) -> tuple[list[dict], list[BatchInput], list[dict]]:
    """The manifest entries of this run, the scans to run, and the entries of an earlier run whose
    inputs are not in this one. With ``resume``, a scan whose result validates and whose input file
    is unchanged is ``skipped``."""
    prev_entries = {e.get("id"): e for e in (previous or {}).get("scans", []) if isinstance(e, dict)}
    entries, todo = [], []
    for item in inputs:
        e = {"id": item.id, "input": item.path, "out": item.id, "status": "pending", "reason": None,
             **fingerprint(item.path)}
        old = prev_entries.get(item.id)
        why = None
        if resume and not overwrite:
            why = validate_result(out / item.id, spec.outputs)
            if why is None and old is not None and (
                    Path(str(old.get("input", ""))).resolve() != Path(item.path).resolve()
                    or old.get("input_size") != e["input_size"]
                    or old.get("input_mtime_ns") != e["input_mtime_ns"]):
                why = "the input file changed since its result was made"
        if resume and not overwrite and why is None:
            report = json.loads((out / item.id / REPORT).read_text())
            e.update(status="skipped", reason="already done (result validated)", **key_figures(report))
            e["timings"] = (old or {}).get("timings") or {"job": jsonable(report.get("timings") or {})}
            for k in ("started", "finished", "worker"):
                if old and k in old:
                    e[k] = old[k]
        else:
            if resume and why and (out / item.id).exists():
                log.info("%s: redoing (%s)", item.id, why)
            todo.append(item)
        entries.append(e)
    ids = {i.id for i in inputs}
    extra = [e for k, e in prev_entries.items() if k not in ids]
    return entries, todo, extra


def run_batch(inputs: Sequence[BatchInput], out_dir: str | os.PathLike, spec: JobSpec | None = None, *,
              workers: int | None = None, scheduler: str | None = None, dask_local: int | None = None,
              resume: bool = False, overwrite: bool = False, timeout: float | None = 1800.0,
              max_tasks_per_worker: int = 25, memory_per_worker_gb: float | None = 1.5,
              progress: bool = True, security=None) -> BatchSummary:
    """Run ``spec`` on every input; see :mod:`bodycorr.batch` for the guarantees.

    Parameters
    ----------
    inputs : from :func:`collect_inputs`.
    out_dir : created if needed.
    spec : the job (default: the correspondence pipeline with the default template and model).
    workers : local worker processes (default :func:`default_workers`); ignored with Dask.
    scheduler : address of a running Dask scheduler (``tcp://host:8786``).
    dask_local : start a Dask ``LocalCluster`` with this many single-threaded worker processes.
    resume : skip scans whose result validates, redo the others.
    overwrite : redo every scan of a folder that already holds a batch.
    timeout : seconds one scan may take (None or 0: no limit).
    max_tasks_per_worker : a local worker is replaced after this many scans (frees leaked memory).
    memory_per_worker_gb : estimate used to cap the number of local workers.
    progress : tqdm progress bar.
    security : a ``distributed.security.Security`` (TLS certificates) for ``scheduler``.

    Returns
    -------
    BatchSummary (its ``exit_code`` is 1 if some scan failed).

    Raises
    ------
    InputError for bad arguments: a folder that already holds a batch without ``resume``/``overwrite``,
    another batch running in the folder, an unreachable scheduler, Dask asked for but not installed, a
    template or model that cannot be loaded.
    """
    from tqdm.auto import tqdm

    spec = spec or JobSpec()
    if scheduler and dask_local:
        raise InputError("give either a Dask scheduler address or --dask-local, not both")
    use_dask = bool(scheduler or dask_local)
    if use_dask:
        from .dask_backend import require_distributed
        require_distributed()
    if not inputs:
        raise InputError("no scans to process")
    ids = [i.id for i in inputs]
    if len(set(ids)) != len(ids):
        raise InputError("scan ids are not unique")
    timeout = float(timeout) if timeout else None
    out = check_batch_folder(out_dir)
    check_item_folders(out, inputs)
    fresh = not out.exists() or not any(out.iterdir())
    out.mkdir(parents=True, exist_ok=True)
    if fresh or marker_kind(out) is None:
        write_marker(out, "batch")
    t_start = time.perf_counter()
    with _lock(out):
        previous = read_manifest(out)
        if (out / MANIFEST).exists() and not (resume or overwrite):
            raise InputError("already holds a batch (manifest.json)", path=out,
                             hint="pass --resume to continue it or --overwrite to redo every scan")
        for t in unfinished_folders(out):  # left by a killed run: never results
            log.info("removing unfinished %s", t.name)
            remove_folder(t)
        entries, todo, extra = _plan(inputs, out, spec, previous, resume, overwrite)
        if use_dask:
            engine = {"backend": "dask"}
        else:
            n = cap_workers(int(workers), memory_per_worker_gb) if workers else default_workers(memory_per_worker_gb)
            n = max(1, min(n, len(todo))) if todo else 1
            engine = {"backend": "local", "workers": n, "max_tasks_per_worker": max_tasks_per_worker}
        engine["timeout_s"] = timeout
        header = {"format": MANIFEST_FORMAT, "version": MANIFEST_VERSION,
                  "created": (previous or {}).get("created", now()) if resume else now(),
                  "out_dir": str(out.resolve()), "job": spec.describe(), "engine": engine}
        manifest = Manifest(out, header, entries, extra)
        manifest.save()
        bar = tqdm(total=len(inputs), initial=len(inputs) - len(todo), desc="batch", unit="scan",
                   disable=not progress, dynamic_ncols=True)

        def on_result(entry: dict) -> None:
            manifest.update(entry)
            manifest.save()
            c = manifest.counts()
            bar.set_postfix(done=c["done"] + c["skipped"], failed=c["failed"], refresh=False)
            bar.update(1)
            log.debug("%s: %s %s", entry["id"], entry["status"], entry.get("reason") or "")

        try:
            if todo and use_dask:
                from .dask_backend import run_dask
                engine.update(run_dask(todo, out, spec, timeout, scheduler, dask_local, on_result,
                                       security=security))
            elif todo:
                run_local(todo, out, spec, engine["workers"], timeout, max_tasks_per_worker, on_result)
        except SetupFailed as e:
            raise InputError(f"the job could not be set up in a worker: {e.reason}") from None
        finally:
            bar.close()
            manifest.header["engine"] = engine
            manifest.header["seconds"] = round(time.perf_counter() - t_start, 2)
            manifest.save()
        return BatchSummary(out_dir=str(out), entries=tuple(manifest.entries[i] for i in manifest.order),
                            counts=manifest.counts(), seconds=time.perf_counter() - t_start, engine=engine)
