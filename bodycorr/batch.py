"""Batch runs: one job per scan over thousands of scans, resumable, isolated, local or on Dask.

:func:`run_batch` runs a per-scan job (by default :func:`bodycorr.pipeline.correspond_file`) on every
input and writes

* ``OUT/<id>/`` per scan: the job's outputs (``report.json``, ``fitted.ply``, ...), or, when the scan
  failed, only ``error.log`` (the reason, and the traceback of unexpected errors);
* ``OUT/manifest.json``: one entry per input (id, input path, status ``done``/``failed``/``skipped``/
  ``pending``, reason, timings, the report's key figures), rewritten atomically after every result so
  that a crash of the whole run loses nothing but the scans in flight.

Guarantees
----------
* **Isolation.** Every scan runs in a worker process. An :class:`~data_schema.errors.InputError` is
  recorded with its message verbatim, any other exception with its type and message (traceback in
  ``error.log``), a crashed worker (segfault, out-of-memory kill) with the signal, a scan that takes
  longer than ``timeout`` seconds is stopped (its worker killed) and recorded as timed out. None of
  these stops the other scans.
* **Atomic results.** A job writes into ``OUT/<id>.tmp-XXXX/``; only a finished, validated result is
  renamed to ``OUT/<id>/``. A killed run leaves at most ``*.tmp-*`` folders, which the next run removes.
* **Users' files are safe** (:mod:`data_schema.result_folder`). Every folder the batch writes carries
  bodycorr's marker; only marked folders are ever deleted or replaced. ``OUT`` must be new, empty or a
  batch folder; an existing ``OUT/<id>/`` that bodycorr did not write (a user's ``OUT/notes/`` when
  an input is ``notes.ply``) stops the batch before any work, and a ``*.tmp-*`` folder without the
  marker (a user's ``photos.tmp-keep/``) is never taken for unfinished work.
* **Resume.** With ``resume=True`` a scan whose ``OUT/<id>/`` validates (``report.json`` parses, the
  files it lists exist and load, the input file is unchanged) is ``skipped``; everything else is redone.
* **Memory.** Local workers default to ``min(2, cpus)``, capped by the available memory divided by a
  per-worker estimate; each worker runs with one BLAS/OpenMP thread, loads the template and model
  once, and is replaced after ``max_tasks_per_worker`` scans.

Backends
--------
Local (default): a small process pool of our own on the ``spawn`` start method. It is written here
rather than taken from :class:`concurrent.futures.ProcessPoolExecutor` because that pool cannot stop
one task (no per-task timeout) and, when one worker dies, marks every pending task of the pool as
failed without saying which scan killed it; here each worker runs one scan at a time over a pipe, so a
crash or a timeout is charged to exactly that scan and the worker is replaced.

Dask (``scheduler="tcp://..."`` or ``dask_local=N``): one ``distributed`` task per scan, run by the
same worker-side function, so the results are the same. Timeouts are enforced inside the task (an
exception raised in the task's thread, which takes effect between Python bytecodes, i.e. within a
few seconds for numpy/scipy work); a worker that dies is retried by Dask and finally recorded as
failed with the reason Dask gives.
"""
from __future__ import annotations

import contextlib
import ctypes
import datetime
import glob
import importlib
import json
import logging
import multiprocessing
import multiprocessing.connection
import os
import re
import signal
import socket
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from data_schema.atomic import write_json
from data_schema.errors import InputError, MissingFileError
from data_schema.result import jsonable
from data_schema.result_folder import (TMP_INFIX, check_output_folder, is_bodycorr_folder, make_temporary_folder,
                                       marker_kind, publish, remove_folder, write_marker)
from data_schema.result_folder import shape_distance_m as _shape_distance_m
from data_schema.scan import SCAN_SUFFIXES

log = logging.getLogger(__name__)

#: The job that runs by default.
DEFAULT_JOB = "bodycorr.pipeline:correspond_file"
#: Loads the template and the landmark model once per worker for the default job.
DEFAULT_SETUP = "bodycorr.batch:load_pipeline_assets"
#: Files a finished result of the default job must hold (when ``report.json`` lists none); any other
#: file of a known kind in the folder (e.g. the optional ``fit.png``) must load too.
DEFAULT_OUTPUTS = ("report.json", "fitted.ply", "posture.ply", "correspondence.npz", "landmarks.json")
_CHECKED_SUFFIXES = (".json", ".npz", ".png") + SCAN_SUFFIXES
MANIFEST = "manifest.json"
ERROR_LOG = "error.log"
MANIFEST_FORMAT = "bodycorr-batch-manifest"
MANIFEST_VERSION = 1
_LOCK = ".batch.lock"
_TMP_INFIX = TMP_INFIX
_THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS",
               "VECLIB_MAXIMUM_THREADS")
#: Report keys copied into the manifest entry (those present; the report's own "status" becomes
#: "result", since "status" is the batch's done/failed/skipped).
KEY_FIGURES = ("shape_distance", "shape_distance_m", "shape_distance_mm", "surface_distance_m", "quality", "units",
               "confidence", "flagged", "flags", "result")


class ScanTimeout(Exception):
    """Raised inside a Dask task whose scan ran longer than the batch's timeout."""


# --------------------------------------------------------------------------------------------------
# Inputs
# --------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class BatchInput:
    """One scan of a batch: its id (the name of its result folder) and its file."""

    id: str
    path: str


def _is_glob(text: str) -> bool:
    return any(c in text for c in "*?[")


def collect_inputs(inputs: Iterable[str | os.PathLike], *, recursive: bool = True,
                   exclude: Iterable[str | os.PathLike] = ()) -> list[BatchInput]:
    """Expand files, folders and glob patterns into a list of uniquely named scans.

    Parameters
    ----------
    inputs : file paths (taken whatever their suffix: a wrong format is recorded as that scan's
        failure), folders (searched for .ply/.obj/.off/.stl files, recursively unless
        ``recursive=False``) and glob patterns (``**`` matches sub-folders).
    exclude : folders whose contents are never taken (the batch's own output folder).

    Returns
    -------
    list of BatchInput in the order given (folder and glob matches sorted), each file once; ids are
    the file stems, made unique by prefixing parent folder names (``a/x.ply``, ``b/x.ply`` ->
    ``a_x``, ``b_x``) and, failing that, a counter.

    Raises
    ------
    MissingFileError if an input path does not exist, or a pattern or folder matches no scan file.
    """
    excluded = [Path(p).resolve() for p in exclude]

    def keep(p: Path) -> bool:
        rp = p.resolve()
        return not any(rp == e or e in rp.parents for e in excluded)

    files: list[Path] = []
    for raw in inputs:
        text = str(raw)
        p = Path(text).expanduser()
        if p.is_dir():
            it = p.rglob("*") if recursive else p.glob("*")
            found = sorted(q for q in it if q.is_file() and q.suffix.lower() in SCAN_SUFFIXES and keep(q)
                           and _TMP_INFIX not in str(q.relative_to(p)))
            if not found:
                raise MissingFileError(f"folder holds no {'/'.join(s[1:].upper() for s in SCAN_SUFFIXES)} files"
                                       + ("" if recursive else " (not searched recursively)"), path=p)
            files += found
        elif p.is_file():
            files.append(p)
        elif _is_glob(text):
            found = sorted(Path(q) for q in glob.glob(os.path.expanduser(text), recursive=True))
            found = [q for q in found if q.is_file() and keep(q)]
            if not found:
                raise MissingFileError("pattern matches no file", path=text,
                                       hint="quote the pattern or check the folder")
            files += found
        else:
            raise MissingFileError("file not found", path=text)
    seen: set[Path] = set()
    unique: list[Path] = []
    for f in files:
        r = f.resolve()
        if r not in seen:
            seen.add(r)
            unique.append(f)
    ids = make_ids(unique)
    return [BatchInput(i, str(p)) for i, p in zip(ids, unique)]


def _safe(name: str) -> str:
    s = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._")
    return s or "scan"


def make_ids(paths: Sequence[str | os.PathLike]) -> list[str]:
    """Unique folder-safe ids from file stems (parent folders prefixed where stems collide)."""
    parts = [Path(p).resolve().parts for p in paths]
    depth = [1] * len(paths)

    def name(k: int) -> str:
        pp = parts[k]
        stem = Path(pp[-1]).stem
        return _safe("_".join(list(pp[-depth[k]:-1]) + [stem])) if depth[k] > 1 else _safe(stem)

    for _ in range(64):
        names = [name(k) for k in range(len(paths))]
        groups: dict[str, list[int]] = {}
        for k, n in enumerate(names):
            groups.setdefault(n.lower(), []).append(k)
        clash = [ks for ks in groups.values() if len(ks) > 1]
        grown = False
        for ks in clash:
            for k in ks:
                if depth[k] < len(parts[k]):
                    depth[k] += 1
                    grown = True
        if not clash or not grown:
            break
    names = [name(k) for k in range(len(paths))]
    out, used = [], set()
    for n in names:
        cand, c = n, 2
        while cand.lower() in used:
            cand, c = f"{n}-{c}", c + 1
        used.add(cand.lower())
        out.append(cand)
    return out


# --------------------------------------------------------------------------------------------------
# The job and its per-worker set-up
# --------------------------------------------------------------------------------------------------

def _resolve(ref: str | Callable | None) -> Callable | None:
    if ref is None or callable(ref):
        return ref
    module, _, attr = str(ref).partition(":")
    obj = importlib.import_module(module)
    for a in attr.split("."):
        obj = getattr(obj, a)
    return obj


@dataclass(frozen=True)
class JobSpec:
    """What each worker runs for each scan.

    Attributes
    ----------
    function : ``"module:function"`` or a picklable module-level callable
        ``f(scan_path, out_dir, **context, **options) -> dict`` that writes its outputs into
        ``out_dir`` and returns the report (raising InputError for bad input).
    options : keyword arguments given to every call (``units``, pipeline options, ...).
    setup : ``"module:function"`` or callable ``g(**setup_options) -> dict``, run once per worker
        process; its result (e.g. ``{"template": ..., "model": ...}``) is passed to every call.
    setup_options : keyword arguments of ``setup`` (e.g. template and model paths).
    outputs : files a finished result must hold, unless its ``report.json`` lists them
        (``"outputs"`` or ``"files"``); checked by :func:`validate_result`.
    log_level : logging level inside the workers.
    """

    function: str | Callable = DEFAULT_JOB
    options: dict = field(default_factory=dict)
    setup: str | Callable | None = DEFAULT_SETUP
    setup_options: dict = field(default_factory=dict)
    outputs: tuple[str, ...] = DEFAULT_OUTPUTS
    log_level: int = logging.WARNING

    def describe(self) -> dict:
        """JSON-able description (for the manifest)."""
        def name(r):
            return r if isinstance(r, str) or r is None else f"{r.__module__}:{r.__qualname__}"
        return {"function": name(self.function), "setup": name(self.setup),
                "options": jsonable(self.options), "setup_options": jsonable(self.setup_options)}


def load_pipeline_assets(template=None, model=None) -> dict:
    """Set-up of the default job: load the template and the landmark model once per worker.

    ``template`` / ``model``: paths, or None for the shipped ones; objects are passed through.
    Returns ``{"template": Template, "model": LandmarkModel}`` for ``correspond_file``.
    """
    if template is None:
        from bodycorr.assets import default_template
        template = default_template()
    elif isinstance(template, (str, os.PathLike)):
        from data_schema.template import load_template
        template = load_template(template)
    if model is None or isinstance(model, (str, os.PathLike)):
        from bodycorr.model_assets import load_model
        model = load_model(model)
    return {"template": template, "model": model}


# --------------------------------------------------------------------------------------------------
# Results on disk
# --------------------------------------------------------------------------------------------------

def _check_file(path: Path) -> str | None:
    """None if the file exists and loads, else why not."""
    if not path.is_file():
        return f"{path.name} is missing"
    if path.stat().st_size == 0:
        return f"{path.name} is empty"
    suffix = path.suffix.lower()
    try:
        if suffix == ".json":
            json.loads(path.read_text())
        elif suffix == ".npz":
            import numpy as np
            with np.load(path, allow_pickle=False) as z:
                for k in z.files:  # reading every member checks its CRC
                    z[k]
        elif suffix in SCAN_SUFFIXES:
            import trimesh
            m = trimesh.load(str(path), process=False, force="mesh")
            if len(m.vertices) == 0:
                return f"{path.name} has no vertices"
        elif suffix == ".png":
            data = path.read_bytes()
            if not (data.startswith(b"\x89PNG\r\n\x1a\n") and b"IEND" in data[-16:]):
                return f"{path.name} is not a complete PNG"
    except Exception as e:  # any failure to parse means the result is not usable
        return f"{path.name} does not load ({type(e).__name__}: {e})"
    return None


def validate_result(result_dir: str | os.PathLike, outputs: Sequence[str] = DEFAULT_OUTPUTS) -> str | None:
    """Check a finished result folder.

    ``report.json`` must parse as an object; the files it lists (``"outputs"`` or ``"files"``: a list,
    or a dict whose values are file names) or else ``outputs`` must exist and load, and so must every
    other JSON, NPZ, PNG or mesh file in the folder (JSON parses, NPZ members pass their CRC, meshes
    load with vertices, PNGs are complete).

    Returns
    -------
    None if the result is complete, else the reason it is not.
    """
    d = Path(result_dir)
    if not d.is_dir():
        return "no result folder"
    rp = d / "report.json"
    if not rp.is_file():
        return "no report.json" + (" (the scan failed: see error.log)" if (d / ERROR_LOG).exists() else "")
    try:
        report = json.loads(rp.read_text())
    except (OSError, ValueError) as e:
        return f"report.json does not parse ({e})"
    if not isinstance(report, dict):
        return "report.json is not an object"
    listed = report.get("outputs", report.get("files"))
    names: list[str] = []
    if isinstance(listed, dict):
        names = [v for v in listed.values() if isinstance(v, str)]
    elif isinstance(listed, list):
        names = [v for v in listed if isinstance(v, str)]
    if not names:
        names = list(outputs)
    paths = []
    for n in names:
        p = Path(n)
        p = p if p.is_absolute() else d / p
        if d.resolve() in p.resolve().parents:  # a file outside the result (e.g. the input) is not ours
            paths.append(p)
    paths += [p for p in sorted(d.iterdir()) if p.is_file() and p.suffix.lower() in _CHECKED_SUFFIXES
              and p not in paths]
    for p in paths:
        why = _check_file(p)
        if why:
            return why
    return None


def _rmtree(path: Path) -> None:
    """Delete a folder the batch made (it carries bodycorr's marker); anything else is left alone."""
    remove_folder(path)


def _publish(tmp: Path, final: Path) -> None:
    """Atomically replace ``final`` by the finished folder ``tmp``; an old ``final`` is replaced only
    if it is a bodycorr result (:func:`data_schema.result_folder.publish`)."""
    if marker_kind(tmp) is None:
        write_marker(tmp, "batch-item")
    publish(tmp, final, overwrite=True)


def _write_failure(out_dir: Path, scan_id: str, text: str) -> None:
    """``OUT/<id>/error.log`` alone (published atomically), replacing an earlier bodycorr folder of the scan."""
    tmp = make_temporary_folder(out_dir / scan_id, "batch-item")
    (tmp / ERROR_LOG).write_text(text)
    try:
        _publish(tmp, out_dir / scan_id)
    except InputError:  # OUT/<id> became a folder bodycorr did not write: keep it, drop ours
        _rmtree(tmp)
        raise


def _tmp_dirs(out_dir: Path, scan_id: str | None = None) -> list[Path]:
    """Unfinished work of a killed run: ``*.tmp-*`` folders carrying bodycorr's marker (a user's
    ``photos.tmp-keep/`` has none and is not listed)."""
    pat = f"{scan_id}{_TMP_INFIX}*" if scan_id else f"*{_TMP_INFIX}*"
    return [p for p in out_dir.glob(pat) if p.is_dir() and is_bodycorr_folder(p)]


def _key_figures(report: dict) -> dict:
    out = {k: jsonable(report[k]) for k in KEY_FIGURES if k in report and k != "result"}
    if "status" in report:
        out["result"] = jsonable(report["status"])
    out.setdefault("flagged", bool(report.get("flags")))
    out.setdefault("flags", [])
    return out


# --------------------------------------------------------------------------------------------------
# Worker side (same function for the local pool and for Dask)
# --------------------------------------------------------------------------------------------------

def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def _describe_error(e: BaseException) -> tuple[str, str]:
    """(reason, error type): InputError messages verbatim, others as 'Type: message'."""
    if isinstance(e, InputError):
        return str(e), type(e).__name__
    msg = str(e).strip()
    return (f"{type(e).__name__}: {msg}" if msg else type(e).__name__), type(e).__name__


def _limit_threads() -> None:
    for k in _THREAD_ENV:
        os.environ[k] = "1"
    with contextlib.suppress(Exception):
        from threadpoolctl import threadpool_limits
        threadpool_limits(1)


def run_scan(spec: JobSpec, item: BatchInput, out_dir: str | os.PathLike, context: dict) -> dict:
    """Run the job on one scan, publish its result atomically and return the manifest entry.

    Never raises for a failure of the scan (InputError, any other exception, a
    :class:`ScanTimeout`): the failure is written to ``OUT/<id>/error.log`` and returned as the entry.
    """
    out_dir = Path(out_dir)
    t0 = time.perf_counter()
    started = _now()
    entry = {"id": item.id, "input": item.path, "status": "failed", "reason": None, "error_type": None,
             "started": started, "worker": f"{socket.gethostname()}:{os.getpid()}"}
    # The job writes into a private folder inside OUT/<id>.tmp-XXXX/ (so that any temporary file it
    # makes is in there too); only a complete, validated result is renamed to OUT/<id>/.
    container = make_temporary_folder(out_dir / item.id, "batch-work")
    tmp = container / "result"
    try:
        fn = _resolve(spec.function)
        report = fn(item.path, str(tmp), **context, **spec.options)
        tmp.mkdir(exist_ok=True)
        if not (tmp / "report.json").exists():
            if not isinstance(report, dict):
                raise RuntimeError("the job wrote no report.json and returned no report")
            write_json(tmp / "report.json", jsonable(report), fsync=True)
        report_on_disk = json.loads((tmp / "report.json").read_text())
        why = validate_result(tmp, spec.outputs)
        if why:
            raise RuntimeError(f"the job's result is incomplete: {why}")
        _publish(tmp, out_dir / item.id)
        _rmtree(container)
        entry.update(status="done", **_key_figures(report_on_disk))
        entry["timings"] = {"total_s": round(time.perf_counter() - t0, 3),
                            "job": jsonable(report_on_disk.get("timings") or {})}
    except BaseException as e:  # noqa: BLE001 - every failure of one scan is recorded, none escapes
        if isinstance(e, (KeyboardInterrupt, SystemExit)) and not isinstance(e, ScanTimeout):
            _rmtree(container)
            raise
        reason, etype = _describe_error(e)
        if isinstance(e, ScanTimeout):
            reason, etype = str(e) or "timed out (the scan was stopped)", "Timeout"
        entry.update(reason=reason, error_type=etype)
        text = f"{item.path}\n{reason}\n"
        if not isinstance(e, (InputError, ScanTimeout)):
            text += "\n" + "".join(traceback.format_exception(e))
        _rmtree(container)
        with contextlib.suppress(OSError, InputError):
            _write_failure(out_dir, item.id, text)
        entry["timings"] = {"total_s": round(time.perf_counter() - t0, 3)}
    entry["finished"] = _now()
    entry["worker_peak_rss_mb"] = _peak_rss_mb()
    return entry


def _peak_rss_mb() -> float | None:
    """Peak resident memory of this (worker) process so far, in MB."""
    try:
        import resource
        kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    except (ImportError, OSError):
        return None
    return round(kb / (1024 * 1024) if sys.platform == "darwin" else kb / 1024, 1)


def _setup_context(spec: JobSpec) -> dict:
    setup = _resolve(spec.setup)
    return dict(setup(**spec.setup_options)) if setup else {}


def _die_with_parent() -> None:
    """Linux: the worker gets SIGKILL when the batch process dies (so no orphan keeps running)."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            libc = ctypes.CDLL("libc.so.6", use_errno=True)
            libc.prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG


def _worker_main(conn, spec: JobSpec, out_dir: str, max_tasks: int, parent_pid: int) -> None:
    """Local worker process: set up once, then run scans sent over ``conn`` one at a time."""
    _die_with_parent()
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        return
    _limit_threads()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides what to do on Ctrl-C
    logging.basicConfig(level=spec.log_level, format="%(levelname)s %(name)s: %(message)s")
    try:
        context = _setup_context(spec)
    except BaseException as e:  # noqa: BLE001 - reported to the parent, which aborts the batch
        reason, etype = _describe_error(e)
        conn.send(("setup_failed", reason, etype, "".join(traceback.format_exception(e))))
        return
    for _ in range(max_tasks):
        try:
            item = conn.recv()
        except (EOFError, OSError):
            return
        if item is None:
            return
        conn.send(("start", item.id, os.getpid()))
        entry = run_scan(spec, item, out_dir, context)
        try:
            conn.send(("result", entry))
        except (BrokenPipeError, OSError):
            return


# --------------------------------------------------------------------------------------------------
# Manifest
# --------------------------------------------------------------------------------------------------

def read_manifest(out_dir: str | os.PathLike) -> dict | None:
    """The batch manifest of ``out_dir`` (None if absent or unreadable)."""
    p = Path(out_dir) / MANIFEST
    try:
        doc = json.loads(p.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("format") != MANIFEST_FORMAT or not isinstance(doc.get("scans"), list):
        return None
    return doc


def _fingerprint(path: str) -> dict:
    try:
        st = os.stat(path)
        return {"input_size": st.st_size, "input_mtime_ns": st.st_mtime_ns}
    except OSError:
        return {"input_size": None, "input_mtime_ns": None}


class _Manifest:
    """The manifest in memory; ``save()`` rewrites it atomically (temp file + rename)."""

    def __init__(self, out_dir: Path, header: dict, entries: list[dict], extra: list[dict]):
        self.path = out_dir / MANIFEST
        self.header = header
        self.entries = {e["id"]: e for e in entries}
        self.order = [e["id"] for e in entries]
        self.extra = extra  # entries of an earlier run whose inputs are not in this one

    def update(self, entry: dict) -> None:
        base = self.entries[entry["id"]]
        base.update(entry)
        if base["status"] != "done":
            for k in KEY_FIGURES:
                base.pop(k, None)

    def counts(self) -> dict:
        c = {"total": len(self.order), "done": 0, "skipped": 0, "failed": 0, "pending": 0, "flagged": 0}
        for i in self.order:
            e = self.entries[i]
            c[e["status"]] = c.get(e["status"], 0) + 1
            c["flagged"] += bool(e.get("flagged")) and e["status"] in ("done", "skipped")
        return c

    def save(self) -> None:
        doc = dict(self.header)
        doc["updated"] = _now()
        doc["counts"] = self.counts()
        doc["scans"] = [self.entries[i] for i in self.order]
        if self.extra:
            doc["other_scans"] = self.extra
        write_json(self.path, jsonable(doc), fsync=True)


# --------------------------------------------------------------------------------------------------
# Local pool
# --------------------------------------------------------------------------------------------------

@dataclass
class _Slot:
    process: multiprocessing.process.BaseProcess
    conn: multiprocessing.connection.Connection
    item: BatchInput | None = None
    started: float | None = None  # when the worker said it began the current scan
    sent: int = 0


def _signal_name(exitcode: int | None) -> str:
    if exitcode is None:
        return "still running"
    if exitcode < 0:
        with contextlib.suppress(ValueError):
            return f"killed by signal {signal.Signals(-exitcode).name}"
        return f"killed by signal {-exitcode}"
    return f"exited with code {exitcode}"


@contextlib.contextmanager
def _single_thread_env():
    """Spawned workers inherit the environment: one BLAS/OpenMP thread each."""
    saved = {k: os.environ.get(k) for k in _THREAD_ENV}
    for k in _THREAD_ENV:
        os.environ[k] = "1"
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _run_local(todo: list[BatchInput], out_dir: Path, spec: JobSpec, workers: int, timeout: float | None,
               max_tasks: int, on_result: Callable[[dict], None]) -> None:
    ctx = multiprocessing.get_context("spawn")
    pending = list(todo)
    slots: list[_Slot] = []
    max_tasks = max(1, int(max_tasks))

    def spawn() -> _Slot:
        parent, child = ctx.Pipe(duplex=True)
        p = ctx.Process(target=_worker_main, args=(child, spec, str(out_dir), max_tasks, os.getpid()),
                        name="bodycorr-batch-worker", daemon=True)
        p.start()
        child.close()
        return _Slot(p, parent)

    def retire(slot: _Slot, kill: bool) -> None:
        if kill and slot.process.is_alive():
            slot.process.kill()
        slot.process.join(timeout=10)
        slot.conn.close()
        slots.remove(slot)

    def fail_in_flight(slot: _Slot, reason: str, etype: str) -> None:
        item = slot.item
        slot.item = None
        for t in _tmp_dirs(out_dir, item.id):
            _rmtree(t)
        with contextlib.suppress(OSError, InputError):
            _write_failure(out_dir, item.id, f"{item.path}\n{reason}\n")
        elapsed = time.monotonic() - slot.started if slot.started else 0.0
        on_result({"id": item.id, "input": item.path, "status": "failed", "reason": reason, "error_type": etype,
                   "timings": {"total_s": round(elapsed, 3)}, "finished": _now(),
                   "worker": f"{socket.gethostname()}:{slot.process.pid}"})

    try:
        with _single_thread_env():
            while pending or any(s.item for s in slots):
                # Keep `workers` processes, each with one scan.
                while pending and len(slots) < workers:
                    slots.append(spawn())
                for s in slots:
                    if s.item is None and pending and s.sent < max_tasks and s.process.is_alive():
                        s.item = pending.pop(0)
                        s.started = None
                        s.sent += 1
                        s.conn.send(s.item)
                now = time.monotonic()
                waits = [1.0] + [max(0.0, s.started + timeout - now) for s in slots
                                 if timeout and s.item and s.started]
                ready = multiprocessing.connection.wait([s.conn for s in slots] + [s.process.sentinel for s in slots],
                                                        timeout=min(waits))
                for s in list(slots):
                    # Messages first: a result may have arrived just before the worker exited.
                    while s.conn in ready or s.conn.poll():
                        ready = [r for r in ready if r is not s.conn]
                        try:
                            msg = s.conn.recv()
                        except (EOFError, OSError):
                            break
                        if msg[0] == "start":
                            s.started = time.monotonic()
                        elif msg[0] == "result":
                            s.item, s.started = None, None
                            on_result(msg[1])
                        elif msg[0] == "setup_failed":
                            _, reason, etype, tb = msg
                            log.debug("worker set-up failed:\n%s", tb)
                            if s.item is not None:
                                pending.insert(0, s.item)
                            raise _SetupFailed(reason, etype)
                    if not s.process.is_alive():
                        if s.item is not None:
                            s.process.join(timeout=5)
                            fail_in_flight(s, f"the worker process running this scan died "
                                              f"({_signal_name(s.process.exitcode)}; out of memory or a crash "
                                              f"in native code)", "WorkerDied")
                        retire(s, kill=False)
                    elif timeout and s.item and s.started and time.monotonic() - s.started > timeout:
                        s.process.kill()
                        s.process.join(timeout=10)
                        fail_in_flight(s, f"timed out after {timeout:g} s (the scan was stopped)", "Timeout")
                        retire(s, kill=True)
                    elif s.item is None and s.sent >= max_tasks:
                        retire(s, kill=False)  # it exits by itself after its last scan
    finally:
        for s in list(slots):
            with contextlib.suppress(Exception):
                s.conn.send(None)
            retire(s, kill=True)


class _SetupFailed(Exception):
    def __init__(self, reason: str, etype: str):
        super().__init__(reason)
        self.reason, self.etype = reason, etype


# --------------------------------------------------------------------------------------------------
# Dask
# --------------------------------------------------------------------------------------------------

_CONTEXT_CACHE: dict[str, dict] = {}
_CONTEXT_LOCK = threading.Lock()


def _dask_context(spec: JobSpec) -> dict:
    """The set-up result, once per Dask worker process (cached by the spec's description)."""
    key = json.dumps(spec.describe(), sort_keys=True)
    with _CONTEXT_LOCK:
        if key not in _CONTEXT_CACHE:
            _CONTEXT_CACHE.clear()  # one job per worker at a time: drop assets of an older batch
            _CONTEXT_CACHE[key] = _setup_context(spec)
        return _CONTEXT_CACHE[key]


def _raise_in_thread(thread_id: int, exc_type: type) -> None:
    ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(thread_id), ctypes.py_object(exc_type))


def _dask_task(spec: JobSpec, item: BatchInput, out_dir: str, timeout: float | None) -> dict:
    """One scan on a Dask worker (same function as the local workers, plus an in-task timeout)."""
    _limit_threads()
    try:
        context = _dask_context(spec)
    except BaseException as e:  # noqa: BLE001 - reported as a set-up failure of the batch
        reason, etype = _describe_error(e)
        return {"id": item.id, "setup_failed": True, "reason": reason, "error_type": etype}
    timer = None
    if timeout:
        # A thread cannot be killed; raising ScanTimeout in it stops the scan at its next bytecode.
        tid = threading.get_ident()
        timer = threading.Timer(timeout, _raise_in_thread, args=(tid, _TimeoutHere))
        timer.daemon = True
        timer.start()
    try:
        entry = run_scan(spec, item, out_dir, context)
    except _TimeoutHere:  # fired outside the job (e.g. while publishing): treat as a timeout too
        entry = {"id": item.id, "input": item.path, "status": "failed", "error_type": "Timeout",
                 "reason": f"timed out after {timeout:g} s (the scan was stopped)"}
    finally:
        if timer is not None:
            timer.cancel()
    if entry.get("error_type") == "Timeout" and timeout:
        entry.update(error_type="Timeout", reason=f"timed out after {timeout:g} s (the scan was stopped)")
        with contextlib.suppress(OSError, InputError):
            _write_failure(Path(out_dir), item.id, f"{item.path}\n{entry['reason']}\n")
    return entry


class _TimeoutHere(ScanTimeout):
    """Raised asynchronously in a Dask task's thread."""


def _run_dask(todo: list[BatchInput], out_dir: Path, spec: JobSpec, timeout: float | None,
              scheduler: str | None, dask_local: int | None, on_result: Callable[[dict], None],
              security=None) -> dict:
    import distributed

    info = {}
    with contextlib.ExitStack() as stack:
        if scheduler:
            try:
                client = stack.enter_context(distributed.Client(scheduler, timeout="20s", security=security))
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
            except Exception as e:  # KilledWorker, CancelledError, a lost connection...
                reason, etype = _describe_error(e)
                if etype == "KilledWorker":
                    etype = "WorkerDied"
                    reason = (f"the Dask worker running this scan died, on every retry (out of memory or a crash "
                              f"in native code; {reason})")
                else:
                    reason = f"the Dask task failed ({reason})"
                with contextlib.suppress(OSError, InputError):
                    _write_failure(out_dir, item.id, f"{item.path}\n{reason}\n")
                entry = {"id": item.id, "input": item.path, "status": "failed", "reason": reason,
                         "error_type": etype, "finished": _now()}
            if entry.get("setup_failed"):
                for f in futures:
                    f.cancel()
                raise _SetupFailed(entry["reason"], entry["error_type"])
            on_result(entry)
    return info


# --------------------------------------------------------------------------------------------------
# The batch
# --------------------------------------------------------------------------------------------------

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
    n = max(1, min(2, os.cpu_count() or 1))
    return cap_workers(n, memory_per_worker_gb)


def cap_workers(n: int, memory_per_worker_gb: float | None) -> int:
    """``n`` workers, fewer if ``n * memory_per_worker_gb`` exceeds 80% of the available memory."""
    if not memory_per_worker_gb:
        return max(1, n)
    try:
        import psutil
        avail = psutil.virtual_memory().available
    except Exception:  # psutil comes with dask.distributed; without it, trust the caller
        return max(1, n)
    fit = int(0.8 * avail / (memory_per_worker_gb * 2**30))
    if fit < n:
        log.warning("using %d worker(s) instead of %d: %.1f GB available, about %.1f GB needed per worker",
                    max(1, fit), n, avail / 2**30, memory_per_worker_gb)
    return max(1, min(n, fit))


@contextlib.contextmanager
def _lock(out_dir: Path):
    import fcntl

    fh = open(out_dir / _LOCK, "a+")
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError("another batch is running in this folder", path=out_dir,
                             hint="wait for it to finish or choose another --out") from None
        yield
    finally:
        fh.close()


def check_batch_folder(out_dir: str | os.PathLike) -> Path:
    """Refuse (InputError) a batch ``--out`` that is a file or lies under one, or a non-empty folder
    that is not a batch folder (no bodycorr marker, no batch manifest). Returns it as a Path."""
    out = Path(out_dir)
    try:
        if out.is_dir() and any(out.iterdir()) and marker_kind(out) != "batch" and read_manifest(out) is None:
            raise InputError("--out is a non-empty folder that is not a bodycorr batch (no marker, no manifest.json); "
                             "refusing to write into it", path=out, hint="choose a new or empty folder for --out")
    except OSError as e:
        raise InputError(f"--out cannot be used ({e.strerror or e})", path=out) from None
    if not out.is_dir():
        check_output_folder(out)  # a file, a path under a file, no permission: one line each
    return out


def check_item_folders(out: Path, inputs: Sequence[BatchInput]) -> None:
    """Before any work: no scan's result may land on a folder bodycorr did not write."""
    if not out.is_dir():
        return
    for item in inputs:
        d = out / item.id
        try:
            taken = (d.exists() or d.is_symlink()) and not (d.is_dir() and not d.is_symlink()
                                                            and (is_bodycorr_folder(d) or not any(d.iterdir())))
        except OSError:
            taken = True
        if taken:
            raise InputError(f"the result of {item.path} would replace {d}, which bodycorr did not write", path=out,
                             hint="move that folder away, rename the scan, or choose another --out")


def run_batch(inputs: Sequence[BatchInput], out_dir: str | os.PathLike, spec: JobSpec | None = None, *,
              workers: int | None = None, scheduler: str | None = None, dask_local: int | None = None,
              resume: bool = False, overwrite: bool = False, timeout: float | None = 1800.0,
              max_tasks_per_worker: int = 25, memory_per_worker_gb: float | None = 1.5,
              progress: bool = True, security=None) -> BatchSummary:
    """Run ``spec`` on every input; see the module docstring for the guarantees.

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
    another batch running in the folder, an unreachable scheduler, a template or model that cannot be
    loaded.
    """
    from tqdm.auto import tqdm

    spec = spec or JobSpec()
    if scheduler and dask_local:
        raise InputError("give either a Dask scheduler address or --dask-local, not both")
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
        for t in _tmp_dirs(out):  # left by a killed run: never results
            log.info("removing unfinished %s", t.name)
            _rmtree(t)
        prev_entries = {e.get("id"): e for e in (previous or {}).get("scans", []) if isinstance(e, dict)}
        entries, todo = [], []
        for item in inputs:
            e = {"id": item.id, "input": item.path, "out": item.id, "status": "pending", "reason": None,
                 **_fingerprint(item.path)}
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
                report = json.loads((out / item.id / "report.json").read_text())
                e.update(status="skipped", reason="already done (result validated)", **_key_figures(report))
                e["timings"] = (old or {}).get("timings") or {"job": jsonable(report.get("timings") or {})}
                for k in ("started", "finished", "worker"):
                    if old and k in old:
                        e[k] = old[k]
            else:
                if resume and why and (out / item.id).exists():
                    log.info("%s: redoing (%s)", item.id, why)
                todo.append(item)
            entries.append(e)
        extra = [e for k, e in prev_entries.items() if k not in set(ids)]
        if dask_local or scheduler:
            engine = {"backend": "dask"}
        else:
            n = cap_workers(int(workers) if workers else max(1, min(2, os.cpu_count() or 1)), memory_per_worker_gb)
            n = max(1, min(n, len(todo))) if todo else 1
            engine = {"backend": "local", "workers": n, "max_tasks_per_worker": max_tasks_per_worker}
        engine["timeout_s"] = timeout
        header = {"format": MANIFEST_FORMAT, "version": MANIFEST_VERSION,
                  "created": (previous or {}).get("created", _now()) if resume else _now(),
                  "out_dir": str(out.resolve()), "job": spec.describe(), "engine": engine}
        manifest = _Manifest(out, header, entries, extra)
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
            if todo:
                if engine["backend"] == "dask":
                    engine.update(_run_dask(todo, out, spec, timeout, scheduler, dask_local, on_result,
                                            security=security))
                else:
                    _run_local(todo, out, spec, engine["workers"], timeout, max_tasks_per_worker, on_result)
        except _SetupFailed as e:
            raise InputError(f"the job could not be set up in a worker: {e.reason}") from None
        finally:
            bar.close()
            manifest.header["engine"] = engine
            manifest.header["seconds"] = round(time.perf_counter() - t_start, 2)
            manifest.save()
        c = manifest.counts()
        return BatchSummary(out_dir=str(out), entries=tuple(manifest.entries[i] for i in manifest.order),
                            counts=c, seconds=time.perf_counter() - t_start, engine=engine)


def format_summary(summary: BatchSummary, max_rows: int = 60) -> str:
    """A plain-text table of the batch (every scan if few, else the failed and flagged ones) and the counts."""
    rows = list(summary.entries)
    if len(rows) > max_rows:
        rows = [e for e in rows if e["status"] == "failed" or e.get("flagged")]
    width = max([len("scan")] + [len(e["id"]) for e in rows])

    def fmt(x, spec):
        return "-" if x is None else format(x, spec)

    lines = [f"{'scan':<{width}}  {'status':<7}  {'shape dist':>10}  {'conf':>5}  {'flag':>4}  {'time s':>7}  reason"]
    for e in rows:
        sd = _shape_distance_m(e)
        sd_txt = "-" if sd is None else f"{1000 * sd:.2f} mm"
        t = (e.get("timings") or {}).get("total_s")
        flag = "-" if e["status"] not in ("done", "skipped") else ("yes" if e.get("flagged") else "no")
        reason = e.get("reason") or ("; ".join(map(str, e.get("flags") or [])) if e.get("flagged") else "")
        lines.append(f"{e['id']:<{width}}  {e['status']:<7}  {sd_txt:>10}  {fmt(e.get('confidence'), '.2f'):>5}  "
                     f"{flag:>4}  {fmt(t, '.1f'):>7}  {reason}")
    c = summary.counts
    eng = summary.engine
    where = (f"{eng.get('workers')} local worker(s)" if eng.get("backend") == "local"
             else f"Dask ({eng.get('scheduler')}, {eng.get('dask_workers')} workers)")
    lines.append(f"{c['done']} done ({c['flagged']} flagged), {c['failed']} failed, {c['skipped']} skipped"
                 + (f", {c['pending']} not run" if c.get("pending") else "")
                 + f" of {c['total']} in {summary.seconds:.1f} s with {where}; manifest: "
                 f"{Path(summary.out_dir) / MANIFEST}")
    return "\n".join(lines)


__all__ = ["BatchInput", "BatchSummary", "JobSpec", "ScanTimeout", "collect_inputs", "make_ids", "run_batch",
           "run_scan", "validate_result", "read_manifest", "format_summary", "load_pipeline_assets",
           "default_workers", "cap_workers", "DEFAULT_JOB", "DEFAULT_OUTPUTS", "MANIFEST"]
