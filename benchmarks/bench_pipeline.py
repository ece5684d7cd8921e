"""The whole pipeline on 10k-vertex scans: time per stage, all 8 options included.

Goal (issue 6): within 60 s per 10k-vertex scan on this machine (2 shared cores).

    OMP_NUM_THREADS=1 python benchmarks/bench_pipeline.py [--scans tr_reg_013 tr_reg_027] [--model PATH]

Prints one line per scan and a Markdown table; uses the default template and model unless given.
Besides wall time per stage it prints the CPU time of the whole correspondence (this process,
``time.process_time``): the machine is shared, and CPU time is what a scan costs on a free core.
"""
from __future__ import annotations

import argparse
import os
import platform
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scans", nargs="*", default=["tr_reg_013", "tr_reg_027", "tr_reg_044"],
                    help="items of faust_dev/remeshed_10k")
    ap.add_argument("--model", help="landmark model (default: the bundled one)")
    args = ap.parse_args()

    from bodycorr.pipeline import correspond
    from data_schema.database import shared_database

    model = None
    if args.model:
        from lmnet import LandmarkModel
        model = LandmarkModel.load(args.model)
    db = shared_database("faust_dev/remeshed_10k")
    rows = []
    for sid in args.scans:
        item = db[sid]
        t0 = time.perf_counter()
        scan = item.load_scan()
        t_load = time.perf_counter() - t0
        c0 = time.process_time()
        r = correspond(scan, model=model)
        cpu = time.process_time() - c0
        t = dict(r.timings)
        n_shape = sum(1 for o in r.options if o.shape is not None)
        n_refined = sum(1 for o in r.options if o.refined)
        rows.append((sid, scan.n_vertices, t_load, t["landmarks"], t["posture"], t["shape"], t["total"],
                     len(r.options), n_shape, n_refined, 1000 * r.shape_distance, cpu))
        print(f"{sid}: {scan.n_vertices} vertices, total {t['total']:.1f} s wall, {cpu:.1f} s CPU "
              f"(landmarks {t['landmarks']:.1f}, "
              f"posture {t['posture']:.1f} for {len(r.options)} options, shape {t['shape']:.1f} for {n_shape} "
              f"screened + {n_refined} refined), shape distance {1000 * r.shape_distance:.2f} mm", flush=True)
    print()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.1f}, OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}")
    print("| scan | vertices | load s | landmarks s | posture s (options) | shape s (screened/refined) | total s "
          "| CPU s | shape distance mm |")
    print("|---|---|---|---|---|---|---|---|---|")
    for sid, n, tl, a, b, c, tot, k, ns, nr, d, cpu in rows:
        print(f"| {sid} | {n} | {tl:.1f} | {a:.1f} | {b:.1f} ({k}) | {c:.1f} ({ns}/{nr}) | {tot:.1f} | {cpu:.1f} "
              f"| {d:.2f} |")


if __name__ == "__main__":
    main()
