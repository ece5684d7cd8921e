"""``bodycorr batch``: the correspondence pipeline over many scans, resumable, local or on Dask."""
from __future__ import annotations

import argparse
import logging
from pathlib import Path

from data_schema.errors import InputError
from data_schema.scan import SCAN_SUFFIXES

from ._options import add_option_argument, job_options, parse_options

NAME = "batch"
HELP = "run correspond on many scans (folders, globs), resumable, in parallel or on a Dask cluster"
ORDER = 30
DESCRIPTION = f"""\
Run the whole correspondence pipeline on every scan given (files, folders searched recursively for
{'/'.join(SCAN_SUFFIXES)}, or glob patterns) and write, per scan, OUT/<id>/ with the outputs of
'bodycorr correspond' (ids are the file stems, made unique with their folder names). Failed scans get
OUT/<id>/error.log instead, with the reason (and the traceback of unexpected errors); a crash, an
out-of-memory kill or a timeout in one scan never stops the others. OUT/manifest.json lists every
scan (status done/failed/skipped/pending, reason, timings, shape distance, confidence, flag) and is
rewritten atomically after every result; results are renamed into place only when complete, so a
killed run can be continued with --resume, which skips validated results and redoes the rest.

By default the scans run in local worker processes (min(2, cpus), fewer if memory is short, one
BLAS thread each); --dask-local N starts a Dask LocalCluster, --scheduler tcp://host:8786 uses a
running Dask cluster (OUT must be on a file system the workers share); both need Dask
(pip install 'bodycorr[dask]').

Exit code: 0 every scan has a result, 1 some failed, 2 bad arguments.

Example:
  bodycorr batch scans/ more/*.ply --out results/ --workers 2
  bodycorr batch scans/ --out results/ --resume
"""


def add_arguments(parser) -> None:
    parser.add_argument("inputs", nargs="+", metavar="INPUT", help="scan files, folders or glob patterns")
    parser.add_argument("--out", "-o", required=True, metavar="DIR", help="output folder (created)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", "-j", type=int, default=None, metavar="N",
                       help="local worker processes (default: min(2, cpus), capped by available memory)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="run on a Dask cluster (tcp://host:8786, or tls://host:8786 with --tls-*); a Dask "
                            "scheduler runs any pickled code its clients send, so only use one you trust and "
                            "that only trusted people can reach")
    where.add_argument("--dask-local", type=int, metavar="N", help="start a Dask LocalCluster with N worker processes")
    tls = parser.add_argument_group("Dask TLS (for --scheduler tls://...; Dask's distributed.security.Security)")
    tls.add_argument("--tls-ca-file", metavar="PEM",
                     help="certificate authority that signed the scheduler's certificate")
    tls.add_argument("--tls-cert", metavar="PEM", help="this client's certificate")
    tls.add_argument("--tls-key", metavar="PEM", help="this client's private key (if not inside --tls-cert)")
    again = parser.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true", help="skip scans whose results validate, redo the others")
    again.add_argument("--overwrite", action="store_true", help="redo every scan of a folder that holds a batch")
    parser.add_argument("--timeout", type=float, default=1800.0, metavar="S",
                        help="seconds one scan may take before it is stopped (default 1800; 0: no limit)")
    parser.add_argument("--no-recursive", action="store_true", help="do not search sub-folders of input folders")
    parser.add_argument("--max-tasks-per-worker", type=int, default=25, metavar="N",
                        help="replace a local worker after N scans (default 25)")
    parser.add_argument("--memory-per-worker", type=float, default=1.5, metavar="GB",
                        help="memory estimate per local worker used to cap --workers (default 1.5; 0: no cap)")
    from bodycorr.commands.correspond import add_common_arguments

    corr = parser.add_argument_group("correspond options (applied to every scan)")
    add_common_arguments(corr)
    add_option_argument(corr, "a field of bodycorr.pipeline.PipelineOptions (e.g. prune_ratio=2) or a keyword "
                              "of correspond_file")
    # --job module:function swaps the per-scan job (to exercise the engine in tests); hidden from --help.
    parser.add_argument("--job", default=None, help=argparse.SUPPRESS)


#: Schemes a Dask scheduler address may have.
SCHEDULER_SCHEMES = ("tcp", "tls", "inproc", "ucx", "ws", "wss")


def check_scheduler(address: str) -> None:
    """Refuse (InputError) a --scheduler that is not ``scheme://host:port`` before connecting."""
    from urllib.parse import urlsplit

    try:
        parts = urlsplit(address)
        port = parts.port
    except ValueError as e:
        raise InputError(f"--scheduler {address!r} is not an address ({e})", hint="e.g. tcp://host:8786") from None
    if parts.scheme not in SCHEDULER_SCHEMES or not parts.hostname or (port is None and parts.scheme != "inproc"):
        raise InputError(f"--scheduler {address!r} is not scheme://host:port",
                         hint=f"e.g. tcp://host:8786 or tls://host:8786; schemes: {', '.join(SCHEDULER_SCHEMES)}")


def dask_security(args):
    """``distributed.security.Security`` from the --tls-* options (None without them)."""
    files = {"tls_ca_file": args.tls_ca_file, "tls_client_cert": args.tls_cert, "tls_client_key": args.tls_key}
    if not any(files.values()):
        if args.scheduler and args.scheduler.startswith("tls://"):
            raise InputError("a tls:// scheduler needs --tls-ca-file and --tls-cert (and --tls-key)")
        return None
    if not args.scheduler:
        raise InputError("--tls-* options apply to --scheduler only")
    for name, path in files.items():
        if path is not None and not Path(path).is_file():
            raise InputError(f"--{name.replace('tls_client_', 'tls-').replace('_', '-')}: file not found", path=path)
    if not (args.tls_ca_file and args.tls_cert):
        raise InputError("TLS needs both --tls-ca-file and --tls-cert")
    from bodycorr.batch.dask_backend import require_distributed

    return require_distributed().security.Security(**{k: v for k, v in files.items() if v}, require_encryption=True)


def run(args) -> int:
    from bodycorr import batch

    if args.workers is not None and args.workers < 1:
        raise InputError("--workers must be at least 1")
    if args.dask_local is not None and args.dask_local < 1:
        raise InputError("--dask-local must be at least 1")
    if args.template and not Path(args.template).is_file():
        raise InputError("template file not found", path=args.template)
    if args.model and not Path(args.model).exists():
        raise InputError("landmark model not found", path=args.model)
    if args.timeout is not None and args.timeout < 0:
        raise InputError("--timeout must be >= 0")
    if args.units != "auto":
        from data_schema.units import normalize_units
        normalize_units(args.units)
    if args.scheduler is not None:
        check_scheduler(args.scheduler)
    if args.scheduler is not None or args.dask_local is not None:
        from bodycorr.batch.dask_backend import require_distributed

        require_distributed()  # before any work: one line if Dask is not installed
    security = dask_security(args)
    out = batch.check_batch_folder(args.out)
    items = batch.collect_inputs(args.inputs, recursive=not args.no_recursive, exclude=[out])
    batch.check_item_folders(out, items)
    extra = parse_options(args.option)
    level = logging.WARNING if not args.verbose else logging.INFO
    if args.job:
        spec = batch.JobSpec(function=args.job, options={"units": args.units, **extra}, setup=None, log_level=level)
    else:
        spec = batch.JobSpec(options=job_options(args, extra), log_level=level,
                             setup_options={"template": args.template, "model": args.model})
        # A bad template or model is one line here, not a set-up failure in every worker.
        batch.load_pipeline_assets(template=args.template, model=args.model)
    summary = batch.run_batch(items, out, spec, workers=args.workers, scheduler=args.scheduler,
                              dask_local=args.dask_local, resume=args.resume, overwrite=args.overwrite,
                              timeout=args.timeout or None, max_tasks_per_worker=args.max_tasks_per_worker,
                              memory_per_worker_gb=args.memory_per_worker or None, progress=args.progress,
                              security=security)
    if not args.quiet:
        print(batch.format_summary(summary))
    return summary.exit_code
