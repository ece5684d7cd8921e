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
* **Resume.** With ``resume=True`` a scan whose ``OUT/<id>/`` validates (``report.json`` is a valid report, the
  files it lists exist and load, the input file is unchanged) is ``skipped``; everything else is redone.
* **Memory.** Local workers default to ``min(2, cpus)``, capped by the available memory divided by a
  per-worker estimate; each worker runs with one BLAS/OpenMP thread, loads the template and model
  once, and is replaced after ``max_tasks_per_worker`` scans.

Backends
--------
Local (default, :mod:`.local`): a :class:`pebble.ProcessPool` on the ``spawn`` start method; a
crash or a timeout is charged to exactly that scan and its worker is replaced.

Dask (``scheduler="tcp://..."`` or ``dask_local=N``, :mod:`.dask_backend`; ``pip install
bodycorr[dask]``): one ``distributed`` task per scan, run by the same worker-side function, so the
results are the same.

Modules
-------
``inputs`` (files, folders, globs -> unique ids), ``job`` (the job spec and its set-up), ``results``
(checks of the output folder, validating and publishing a result), ``worker`` (one scan), ``manifest``,
``local`` and ``dask_backend`` (the backends), ``run`` (the batch), ``summary`` (the printed table).
"""
from __future__ import annotations

from .inputs import BatchInput, collect_inputs, make_ids
from .job import DEFAULT_JOB, DEFAULT_OUTPUTS, DEFAULT_SETUP, JobSpec, load_pipeline_assets
from .manifest import MANIFEST, MANIFEST_FORMAT, MANIFEST_VERSION, read_manifest
from .results import ERROR_LOG, check_batch_folder, check_item_folders, validate_result
from .run import BatchSummary, cap_workers, default_workers, run_batch
from .summary import format_summary
from .worker import ScanTimeout, run_scan

__all__ = ["BatchInput", "BatchSummary", "JobSpec", "ScanTimeout", "collect_inputs", "make_ids", "run_batch",
           "run_scan", "validate_result", "read_manifest", "format_summary", "load_pipeline_assets",
           "default_workers", "cap_workers", "check_batch_folder", "check_item_folders", "DEFAULT_JOB",
           "DEFAULT_SETUP", "DEFAULT_OUTPUTS", "ERROR_LOG", "MANIFEST", "MANIFEST_FORMAT", "MANIFEST_VERSION"]
