"""Benchmark of ``bodycorr synth`` (goal: ``--n 200`` in under 10 minutes on this machine).

Runs the real command line (``python -m bodycorr synth --n N --out DIR --seed S --workers W``) and
prints: wall time, items per minute, the CPU time of the command and its workers (what the run
costs on an otherwise idle machine), the machine's load average before/after (the machine is
shared), vertex-count and height ranges, the share of items whose posture needed a repair, the
remeshing methods, and the per-stage cost of one item measured in-process (shape, posing +
self-intersection test, remeshing, dense map, landmark projection). With ``--sheet PNG`` it also
renders the contact sheet of the first 12 items.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_synth.py [--n 200] [--workers 2] [--seed 1] [--out DIR]
        [--sheet docs/synth_contact_sheet.png] [--stages 5]
"""
from __future__ import annotations

import argparse
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


def stage_costs(k: int, seed: int) -> dict:
    """Median seconds of each stage over ``k`` items, in this process."""
    from bodycorr.synth import postures as pl
    from bodycorr.synth.degrade import remesh
    from bodycorr.synth.geometry import MeshProjector
    from bodycorr.synth.population import _context, plan, subject_shape
    from bodycorr.synth.posing import penetration, pose_without_intersection

    ctx = _context()
    tpl = ctx.template
    t: dict[str, list[float]] = {k_: [] for k_ in ("shape", "pose+intersection", "remesh", "map", "landmarks")}
    for spec in plan(k, seed, "both"):
        rng = np.random.default_rng([seed, 99, spec.index])
        t0 = time.perf_counter()
        params, _ = subject_shape(ctx, seed, spec.subject)
        v, j = ctx.model.body(params)
        t1 = time.perf_counter()
        rd = penetration(v, tpl.faces, tpl.dominant_bone)
        body, _, _ = pose_without_intersection(v, j, tpl, pl.POSTURES[spec.posture], rng, rest_depth=rd)
        t2 = time.perf_counter()
        V, F, _ = remesh(body.vertices, tpl.faces, rng, "isotropic")
        t3 = time.perf_counter()
        MeshProjector(body.vertices, tpl.faces).project(V)
        t4 = time.perf_counter()
        MeshProjector(V, F).project(body.vertices[tpl.landmark_ids])
        t5 = time.perf_counter()
        for name, dt in zip(t, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4)):
            t[name].append(dt)
    return {name: float(np.median(v)) for name, v in t.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--variation", default="both")
    ap.add_argument("--out", type=Path, default=None, help="output folder (default: a temporary folder)")
    ap.add_argument("--sheet", type=Path, default=None, help="also render the contact sheet of 12 items here")
    ap.add_argument("--stages", type=int, default=5, help="items for the per-stage costs (0: skip)")
    args = ap.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    tmp = None
    out = args.out
    if out is None:
        tmp = tempfile.TemporaryDirectory()
        out = Path(tmp.name) / "db"
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, "
          f"python {platform.python_version()}, OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']}")
    load0 = os.getloadavg()
    cmd = [sys.executable, "-m", "bodycorr", "synth", "--n", str(args.n), "--out", str(out), "--seed",
           str(args.seed), "--workers", str(args.workers), "--variation", args.variation, "-q"]
    print("command:", " ".join(cmd[2:]))
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    load1 = os.getloadavg()
    from data_schema.database import open_database

    db = open_database(out)
    nv = np.array([it.meta["n_vertices"] for it in db])
    h = np.array([it.meta["height_m"] for it in db])
    repaired = np.mean([it.meta["posture"]["self_intersection"]["repair_blend"] > 0 for it in db])
    methods = [it.meta["degradations"]["remesh"]["method"] for it in db]
    holes = np.mean([len(it.meta["degradations"]["holes"]) for it in db])
    debris = np.mean([len(it.meta["degradations"]["debris"]) for it in db])
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    print(f"n={args.n} workers={args.workers}: {wall:.0f} s wall ({wall / 60:.1f} min, "
          f"{60 * args.n / wall:.1f} scans/min)")
    print(f"CPU time of the command and its workers: {cpu:.0f} s ({cpu / args.n:.2f} s per scan); "
          f"on {args.workers} otherwise idle cores that is about {cpu / args.workers / 60:.1f} min wall")
    print(f"load average before {load0[0]:.1f}, after {load1[0]:.1f} (1 min); {load1[1]:.1f} (5 min)")
    print(f"vertices {nv.min()}-{nv.max()} (median {int(np.median(nv))}, {len(set(nv.tolist()))} distinct);"
          f" heights {h.min():.3f}-{h.max():.3f} m; subjects {len({it.meta['subject'] for it in db})};"
          f" postures {len({it.meta['pose'] for it in db})}")
    print(f"remesh: {methods.count('isotropic')} isotropic, {methods.count('poisson')} poisson; "
          f"{100 * repaired:.0f}% postures repaired; {holes:.2f} holes and {debris:.2f} debris per scan; "
          f"{size / 1e6:.0f} MB on disk")
    if args.stages:
        costs = stage_costs(args.stages, args.seed)
        print("per-stage median seconds (in-process, isotropic remeshing):",
              ", ".join(f"{k} {v:.2f}" for k, v in costs.items()))
    if args.sheet:
        from bodycorr.synth.sheet import contact_sheet

        print("contact sheet:", contact_sheet(out, args.sheet))
    if tmp:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
