"""Benchmarks of ``bodycorr batch`` (the real pipeline, through the command line).

Parts (all by default):

* ``done``: 20 real scans from ``../shared/data`` (10 FAUST remeshed, 6 SCAPE, 4 FAUST registrations)
  plus 3 corrupt files, ``--workers 2``: expects 20 results, 3 failures with their reasons, exit code 1;
  prints the time and the summary table.
* ``throughput``: the same 4 FAUST registrations with ``--workers 1`` and then ``--workers 2``, in one
  run of this script; prints scans per minute and the ratio.
* ``memory``: one 110k-vertex body (a FAUST registration subdivided twice) with ``--workers 1``; prints
  the worker's peak resident memory (``ru_maxrss`` recorded by the worker in the manifest, and
  ``RUSAGE_CHILDREN`` of this script, which covers every finished descendant).

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_batch.py [--parts done,throughput,memory] [--out DIR]
        [-- extra bodycorr batch options, e.g. --max-options 4]

The scans are read from the shared research data (``BODYCORR_SHARED_DATA`` or ``<repo>/../shared/data``)
and copied only to a scratch folder.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def shared_data() -> Path:
    env = os.environ.get("BODYCORR_SHARED_DATA")
    return Path(env) if env else REPO.parent / "shared" / "data"


def _child_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def batch(inputs, out, *extra, workers=2, cpu: dict | None = None) -> tuple[int, float, dict, str]:
    """Run ``bodycorr batch``; ``cpu`` receives the CPU seconds of the batch and its workers."""
    cmd = [sys.executable, "-m", "bodycorr", "batch", *map(str, inputs), "--out", str(out),
           "--workers", str(workers), *extra]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    c0 = _child_cpu()
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    if cpu is not None:
        cpu["seconds"] = _child_cpu() - c0  # the batch and its (waited-for) workers
    manifest = json.loads((Path(out) / "manifest.json").read_text())
    if "Traceback" in proc.stderr:
        print(proc.stderr, file=sys.stderr)
    return proc.returncode, seconds, manifest, proc.stdout


def corrupt_files(folder: Path, data: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    raw = (data / "faust_dev" / "registrations" / "tr_reg_005.ply").read_bytes()
    a = folder / "cut_short.ply"
    a.write_bytes(raw[: len(raw) // 2])
    b = folder / "noise.obj"
    b.write_bytes(bytes(np.random.default_rng(1).integers(0, 256, 50000, dtype=np.uint8)))
    c = folder / "nan_vertex.off"
    c.write_text("OFF\n4 2 0\n0 0 0\n1 0 0\nnan 1 0\n0 0 1\n3 0 1 2\n3 0 2 3\n")
    return [a, b, c]


def part_done(work: Path, extra: list[str]) -> list[str]:
    data = shared_data()
    scans = ([data / "faust_dev" / "remeshed_10k" / f"tr_reg_{k:03d}.ply" for k in range(0, 50, 5)]
             + [data / "scape" / f"mesh{k:03d}.ply" for k in (0, 10, 20, 30, 40, 60)]
             + [data / "faust_dev" / "registrations" / f"tr_reg_{k:03d}.ply" for k in (2, 17, 28, 44)])
    src = work / "inputs"
    src.mkdir(parents=True)
    for s in scans:  # distinct names: FAUST remeshed and registrations share stems
        shutil.copy(s, src / f"{s.parent.name}_{s.name}")
    bad = corrupt_files(work / "corrupt", data)
    code, seconds, man, table = batch([src, *bad], work / "out_done", *extra, workers=2)
    c = man["counts"]
    failed = [e for e in man["scans"] if e["status"] == "failed"]
    print(table)
    ok = c["done"] == 20 and c["failed"] == 3 and code == 1
    lines = [f"- 20 real scans + 3 corrupt files, `--workers 2`: {c['done']} results ({c['flagged']} flagged), "
             f"{c['failed']} failures, exit code {code} ({'as expected' if ok else 'NOT as expected'}); "
             f"wall time {seconds:.0f} s ({seconds / 23:.1f} s per input)."]
    for e in failed:
        lines.append(f"  - `{e['id']}`: {e['error_type']}: {e['reason']}")
    done = [e for e in man["scans"] if e["status"] == "done"]
    if done:
        t = [e["timings"]["total_s"] for e in done]
        sd = [e.get("shape_distance_mm") for e in done if e.get("shape_distance_mm") is not None]
        lines.append(f"  - per scan in a worker: median {np.median(t):.0f} s, max {max(t):.0f} s; shape distance "
                     f"median {np.median(sd):.2f} mm" if sd else "")
    return lines


def part_throughput(work: Path, extra: list[str]) -> list[str]:
    data = shared_data()
    scans = [data / "faust_dev" / "registrations" / f"tr_reg_{k:03d}.ply" for k in (1, 13, 25, 37, 42, 48)]
    n = len(scans)
    res = {}
    load = os.getloadavg()[0]
    for w in (1, 2, 1, 2):  # interleaved twice: the machine's load drifts
        cpu = {}
        code, seconds, man, _ = batch(scans, work / f"out_w{w}_{len(res)}", *extra, workers=w, cpu=cpu)
        res.setdefault(w, []).append((seconds, cpu["seconds"]))
        print(f"workers {w}: {seconds:.1f} s for {man['counts']['done']} scans (exit {code}), "
              f"CPU {cpu['seconds']:.0f} s = {cpu['seconds'] / seconds:.2f} cores busy")
    t1 = sum(s for s, _ in res[1]) / 2
    t2 = sum(s for s, _ in res[2]) / 2
    cores = {w: sum(c for _, c in r) / sum(s for s, _ in r) for w, r in res.items()}
    return [f"- throughput, {n} FAUST registrations (6890 vertices), each setting run twice interleaved: "
            f"`--workers 1` {t1:.0f} s ({60 * n / t1:.2f} scans/min), `--workers 2` {t2:.0f} s "
            f"({60 * n / t2:.2f} scans/min): **{t1 / t2:.2f}x** with 2 workers. CPU actually obtained: "
            f"{cores[1]:.2f} cores with 1 worker, {cores[2]:.2f} with 2 (load average {load:.1f} on 2 cores "
            f"at the start: the machine is shared with other jobs, so the ratio is bounded by what they leave)."]


def part_memory(work: Path, extra: list[str]) -> list[str]:
    import trimesh

    data = shared_data()
    work.mkdir(parents=True, exist_ok=True)
    m = trimesh.load(data / "faust_dev" / "registrations" / "tr_reg_020.ply", process=False)
    v, f = m.vertices, m.faces
    for _ in range(2):
        v, f = trimesh.remesh.subdivide(v, f)
    p = work / "body_110k.ply"
    trimesh.Trimesh(v, f, process=False).export(p)
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    code, seconds, man, _ = batch([p], work / "out_mem", *extra, workers=1)
    after = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    e = man["scans"][0]
    print(f"{len(v)} vertices: status {e['status']}, worker peak {e.get('worker_peak_rss_mb')} MB, "
          f"RUSAGE_CHILDREN max {after / 1024:.0f} MB, {seconds:.0f} s")
    return [f"- peak memory per worker, one {len(v)}-vertex body (FAUST tr_reg_020 subdivided twice), `--workers 1`: "
            f"{e.get('worker_peak_rss_mb')} MB (worker's ru_maxrss; largest finished descendant "
            f"{max(after, before) / 1024:.0f} MB); status {e['status']}"
            + (f" ({e.get('reason')})" if e["status"] != "done" else "")
            + f", {e['timings']['total_s']:.0f} s in the worker."]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--parts", default="done,throughput,memory")
    ap.add_argument("--out", help="scratch folder (default: a temporary one, removed)")
    ap.add_argument("--results", help="append the figures to this Markdown file (e.g. benchmarks/RESULTS.md)")
    ap.add_argument("extra", nargs="*", help="extra bodycorr batch options (after --)")
    args = ap.parse_args()
    work = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_batch_"))
    work.mkdir(parents=True, exist_ok=True)
    lines = []
    try:
        for part in args.parts.split(","):
            t0 = time.perf_counter()
            run_part = {"done": part_done, "throughput": part_throughput, "memory": part_memory}[part]
            lines += run_part(work / part, args.extra)
            print(f"[{part}: {time.perf_counter() - t0:.0f} s]")
    finally:
        if not args.out:
            shutil.rmtree(work, ignore_errors=True)
    head = (f"Machine: {platform.node()} ({os.cpu_count()} cores, shared), Python {platform.python_version()}, "
            f"OMP_NUM_THREADS=1; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; command: "
            f"`python benchmarks/bench_batch.py --parts {args.parts}"
            + (" -- " + " ".join(args.extra) if args.extra else "") + "`")
    text = "\n".join([head, *[l for l in lines if l]])
    print(text)
    if args.results:
        with open(args.results, "a") as fh:
            fh.write("\n" + text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
