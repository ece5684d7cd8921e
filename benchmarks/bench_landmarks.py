"""Benchmark: landmark prediction time on 10k-vertex real scans (goal: at most 5 s per scan).

Times ``load_scan`` + ``LandmarkModel.predict`` (geodesics, canonical form, descriptors, 8 options
with exact MAP, the oriented-normal pass, the sub-sample refinement, the tips moved to their surface
extremes, the elbows and knees placed along the limb, the crotch between the legs and the shoulders
along and around the arm) on FAUST remeshed_10k scans, one at a time, and prints the figures.

    python benchmarks/bench_landmarks.py [--model MODEL] [--n 5]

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
    times, cpu, n_vertices = [], [], []
    for item in items:
        t0, c0 = time.perf_counter(), time.process_time()
        scan = load_scan(item.mesh)
        model.predict(scan)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        n_vertices.append(scan.n_vertices)
        print(f"{item.id}: {scan.n_vertices} vertices, {times[-1]:.2f} s wall, {cpu[-1]:.2f} s CPU")
    load = os.getloadavg()[0]
    print(f"machine: {platform.machine()}, {os.cpu_count()} cpu, load average {load:.1f}; model: {origin}; "
          f"samples {model.features.n_samples}, K {model.k_}, graph {model.graph.name}, "
          f"oriented normals {'on' if model.orient_ is not None and model.orient_weight > 0 else 'off'}, "
          f"refinement K {model.dense_candidates}, tip extremes {'on' if model.extremes else 'off'}, "
          f"elbows along the arm {'on' if model.extremes and model.elbows else 'off'}")
    print(f"landmark prediction (load + predict, 8 options): median {statistics.median(times):.2f} s wall "
          f"(max {max(times):.2f}), median {statistics.median(cpu):.2f} s CPU (max {max(cpu):.2f}) over "
          f"{len(times)} scans of ~{int(statistics.mean(n_vertices))} vertices")
    print("(CPU time is what one free core would take; wall time includes waiting for the shared cores)")


if __name__ == "__main__":
    main()
