"""Benchmark: landmark prediction time on 10k-vertex real scans (goal: at most 5 s per scan).

Times ``load_scan`` + ``LandmarkModel.predict`` (geodesics, canonical form, descriptors, 8 options
with exact MAP, the oriented-normal pass, the sub-sample refinement, the tips moved to their surface
extremes, the elbows and knees placed along the limb, a bent arm's elbow on its hinge, the crotch
between the legs and the shoulders along and around the arm) on FAUST remeshed_10k scans, one at a
time, and prints the figures.

    python benchmarks/bench_landmarks.py [--model MODEL] [--n 5] [--without STEP]

With ``--without STEP`` (a model flag: ``bent_elbows``, ``shoulders``, ``crotch``, ...) every scan is
predicted twice in the same run, with the step and without it (the order swapped from scan to scan,
the machine being shared and noisy), and both medians are printed side by side.

Without --model the shipped default model is used (or, if there is none, a model trained on the
FAUST registrations of subjects 0-2, kept in memory only).
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model")
    ap.add_argument("--n", type=int, default=5, help="number of scans to time")
    ap.add_argument("--without", metavar="STEP",
                    help="also time the model with this boolean step switched off, scan by scan")
    args = ap.parse_args()

    from data_schema.database import shared_database
    from data_schema.scan import load_scan
    from lmnet import LandmarkModel

    from bodycorr.model_assets import default_model_path

    if args.model:
        model, origin = LandmarkModel.load(args.model), args.model
    elif default_model_path().is_file():
        model, origin = LandmarkModel.load(default_model_path()), "default (shipped)"
    else:
        train = shared_database("faust_dev/registrations").subset(
            lambda it: it.meta["subject"] in {"faust0", "faust1", "faust2"})
        model, origin = LandmarkModel().fit(train), "trained on FAUST subjects 0-2 (in memory)"
    db = shared_database("faust_dev/remeshed_10k")
    items = [db[k] for k in range(0, len(db), max(1, len(db) // args.n))][: args.n]
    if args.without and not isinstance(getattr(model, args.without, None), bool):
        raise SystemExit(f"--without: {args.without!r} is not a step of the landmark model")
    variants = {"with": True, "without": False} if args.without else {"with": None}
    times = {k: [] for k in variants}
    cpu = {k: [] for k in variants}
    n_vertices = []
    for n, item in enumerate(items):
        order = list(variants) if n % 2 == 0 else list(variants)[::-1]
        for name in order:
            if args.without:
                setattr(model, args.without, variants[name])
            t0, c0 = time.perf_counter(), time.process_time()
            scan = load_scan(item.mesh)
            model.predict(scan)
            times[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
            print(f"{item.id} ({name} {args.without or 'every step'}): {scan.n_vertices} vertices, "
                  f"{times[name][-1]:.2f} s wall, {cpu[name][-1]:.2f} s CPU")
        n_vertices.append(scan.n_vertices)
    load = os.getloadavg()[0]
    print(f"machine: {platform.machine()}, {os.cpu_count()} cpu, load average {load:.1f}; model: {origin}; "
          f"samples {model.features.n_samples}, K {model.k_}, graph {model.graph.name}, "
          f"oriented normals {'on' if model.orient_ is not None and model.orient_weight > 0 else 'off'}, "
          f"refinement K {model.dense_candidates}, tip extremes {'on' if model.extremes else 'off'}, "
          f"elbows along the arm {'on' if model.extremes and model.elbows else 'off'}")
    for name in variants:
        label = f" {name} {args.without}" if args.without else ""
        print(f"landmark prediction{label} (load + predict, 8 options): median {statistics.median(times[name]):.2f} s "
              f"wall (max {max(times[name]):.2f}), median {statistics.median(cpu[name]):.2f} s CPU "
              f"(max {max(cpu[name]):.2f}) over {len(times[name])} scans of "
              f"~{int(statistics.mean(n_vertices))} vertices")
    print("(CPU time is what one free core would take; wall time includes waiting for the shared cores)")


if __name__ == "__main__":
    main()
