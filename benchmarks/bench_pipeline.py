"""The whole pipeline, the previous code and this checkout side by side in one run.

Each code version runs in its own worker process on one core (``OMP_NUM_THREADS=1``), the two at
the same time so that they share the machine's conditions; the previous version is a ``git
worktree`` of ``--previous`` (default ``HEAD~1``). Reported per scan and in total: CPU seconds per
stage (wall seconds for versions that did not record CPU time per stage) and the correspondence
error of the scans' fits against FAUST's ground truth (inter-subject same-pose pairs and
intra-subject pairs among the benchmark scans, protocol of ``../shared/data/README.md``).

Optional parts: ``--sizes`` (cost against scan size: a FAUST body subdivided to about 30k, 100k,
300k vertices; this checkout only unless ``--sizes-previous``), ``--memory`` (peak resident memory of
one worker fitting a body of that many vertices), ``--batch N`` (throughput of ``bodycorr batch
--workers 2`` on N scans, the two versions one after the other).

    OMP_NUM_THREADS=1 python benchmarks/bench_pipeline.py [--previous REF] [--scans 10]
        [--sizes 30000,100000,300000] [--memory 100000,500000] [--batch 6] [--json out.json]
"""
from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FAUST = "faust_dev/remeshed_10k"
#: FAUST registrations: the first 6890 vertices of each remeshed scan are the ground truth.
GT_VERTICES = 6890
STAGES = ("landmarks", "posture", "posture_shape", "shape")


def shared_data() -> Path:
    return Path(os.environ.get("BODYCORR_SHARED_DATA", ROOT.parent / "shared" / "data"))


def default_scans(n: int) -> list[str]:
    """``n`` FAUST scans spread over the 5 subjects and 10 poses (subject s, pose p: tr_reg_{10s+p})."""
    poses = [3, 7, 1, 5, 9, 0, 2, 4, 6, 8]
    ids = [f"tr_reg_{10 * s + p:03d}" for p in poses for s in range(5)]
    return ids[:n]


def subdivided(path: Path, target: int, out: Path) -> Path:
    """The scan at ``path`` subdivided (trimesh, midpoints: the same surface) to about ``target`` vertices."""
    import trimesh

    m = trimesh.load(str(path), process=False)
    edge = float(m.edges_unique_length.mean())
    size = edge * np.sqrt(len(m.vertices) / target) * 1.4
    for _ in range(6):
        v, f = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=size)
        if abs(len(v) - target) <= 0.15 * target:
            break
        size *= np.sqrt(len(v) / target)
    trimesh.Trimesh(v, f, process=False).export(out)
    return out


# ----------------------------------------------------------------------------------------------
# worker: runs inside the code version under test (PYTHONPATH set by the parent)

def worker(paths: list[str], out_dir: Path) -> None:
    import resource

    from bodycorr.assets import default_template
    from bodycorr.model_assets import default_model
    from bodycorr.pipeline import correspond
    from data_schema.scan import load_scan

    template, model = default_template(), default_model()
    for path in paths:
        scan = load_scan(path)
        c0 = time.process_time()
        r = correspond(scan, template=template, model=model)
        cpu = time.process_time() - c0
        name = Path(path).stem
        np.save(out_dir / f"{name}.npy", np.asarray(r.fitted_vertices, float))  # meters
        report = r.report()
        row = {"scan": name, "vertices": int(scan.n_vertices), "cpu_s": cpu, "timings": report["timings"],
               "quality": report.get("quality"), "chosen": report["chosen_option"], "flagged": report["flagged"],
               "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
        print(json.dumps(row), flush=True)


# ----------------------------------------------------------------------------------------------
# parent

def start_worker(code_root: Path, paths: list[str], out_dir: Path, log) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(code_root), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    out_dir.mkdir(parents=True, exist_ok=True)
    return subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--worker", str(out_dir), *paths],
                            env=env, stdout=subprocess.PIPE, stderr=log, text=True, cwd=str(out_dir))


def collect(proc: subprocess.Popen) -> list[dict]:
    rows = [json.loads(line) for line in proc.stdout if line.startswith("{")]
    proc.wait()
    return rows


def stage_seconds(row: dict) -> dict:
    """CPU seconds per stage when the version recorded them, else wall seconds (marked)."""
    t = row["timings"]
    out = {}
    for s in STAGES:
        if f"{s}_cpu" in t:
            out[s] = (t[f"{s}_cpu"], "cpu")
        elif s in t:
            out[s] = (t[s], "wall")
    return out


def pair_errors(fits: dict, gt: dict, faces: np.ndarray) -> dict:
    from bodycorr.evaluation import pair_correspondence_error

    def subject(s):
        return int(s[-3:]) // 10

    def pose(s):
        return int(s[-3:]) % 10
    keys = sorted(fits)
    ordered = list(itertools.permutations(keys, 2))
    pairs = {"inter": [(a, b) for a, b in ordered if pose(a) == pose(b) and subject(a) != subject(b)],
             "intra": [(a, b) for a, b in ordered if subject(a) == subject(b)]}
    out = {}
    for kind, ps in pairs.items():
        errs = [pair_correspondence_error(fits[a], fits[b], faces, gt[a], gt[b]).mean() for a, b in ps]
        out[kind] = {"mean_cm": 100 * float(np.mean(errs)) if errs else None, "pairs": len(ps)}
    return out


def side_by_side(previous_root: Path, paths: list[str], work: Path, log) -> dict:
    procs = {"previous": start_worker(previous_root, paths, work / "previous", log),
             "new": start_worker(ROOT, paths, work / "new", log)}
    return {k: collect(p) for k, p in procs.items()}


def table(rows: dict) -> list[str]:
    lines = ["| scan | vertices | " + " | ".join(f"{s} prev / new s" for s in STAGES)
             + " | total CPU prev / new s | ratio |",
             "|---|---|" + "---|" * len(STAGES) + "---|---|"]
    new = {r["scan"]: r for r in rows["new"]}
    for p in rows["previous"]:
        n = new.get(p["scan"])
        if n is None:
            continue
        sp, sn = stage_seconds(p), stage_seconds(n)
        cells = []
        for s in STAGES:
            a = f"{sp[s][0]:.1f}{'w' if sp[s][1] == 'wall' else ''}" if s in sp else "-"
            b = f"{sn[s][0]:.1f}" if s in sn else "-"
            cells.append(f"{a} / {b}")
        lines.append(f"| {p['scan']} | {p['vertices']} | " + " | ".join(cells)
                     + f" | {p['cpu_s']:.1f} / {n['cpu_s']:.1f} | {p['cpu_s'] / n['cpu_s']:.2f} |")
    return lines


def run_batch(code_root: Path, paths: list[str], work: Path, log) -> float:
    inputs = work / "in"
    inputs.mkdir(parents=True, exist_ok=True)
    for p in paths:
        link = inputs / Path(p).name
        if not link.exists():
            link.symlink_to(p)
    out = work / "out"
    env = dict(os.environ, PYTHONPATH=str(code_root), OMP_NUM_THREADS="1")
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "bodycorr.cli", "batch", str(inputs), "--out", str(out), "--workers", "2",
                    "-q"], env=env, stderr=log, stdout=log, check=False, cwd=str(work))
    return time.perf_counter() - t0


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--previous", default="HEAD~1", help="git ref of the previous code (default HEAD~1)")
    ap.add_argument("--scans", type=int, default=10, help="FAUST remeshed_10k scans (default 10)")
    ap.add_argument("--sizes", default="", help="comma-separated vertex counts for the cost-against-size rows")
    ap.add_argument("--sizes-previous", action="store_true", help="also run the size rows with the previous code")
    ap.add_argument("--memory", default="", help="comma-separated vertex counts for peak memory per worker")
    ap.add_argument("--batch", type=int, default=0, help="scans for the 2-worker batch throughput (0: skip)")
    ap.add_argument("--json", help="write all measurements here")
    ap.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return worker(args.worker[1:], Path(args.worker[0]))

    data = shared_data() / FAUST
    ids = default_scans(args.scans)
    paths = [str(data / f"{s}.ply") for s in ids]
    tmp = Path(tempfile.mkdtemp(prefix="bench_pipeline_"))
    previous_root = tmp / "previous_code"
    rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", args.previous], capture_output=True,
                         text=True, check=True).stdout.strip()
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                          text=True, check=True).stdout.strip()
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(previous_root), args.previous],
                   check=True, capture_output=True)
    log = open(tmp / "workers.log", "w")
    result = {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
              "previous": rev, "new": f"{head} + working tree", "scans": ids}
    try:
        print(f"previous {rev}, new {head} (+ working tree); {len(paths)} scans; workers' log {tmp / 'workers.log'}",
              flush=True)
        load0 = os.getloadavg()[0]
        rows = side_by_side(previous_root, paths, tmp / "faust", log)
        result["faust"] = rows
        result["load_average"] = [load0, os.getloadavg()[0]]
        from data_schema.scan import load_scan
        from bodycorr.assets import default_template
        from bodycorr.evaluation import ground_truth_vertices

        faces = np.asarray(default_template().faces)
        gt = {s: ground_truth_vertices(data / f"{s}.ply", GT_VERTICES, load_scan(data / f"{s}.ply").scale) for s in ids}
        result["errors"] = {}
        for version in ("previous", "new"):
            fits = {s: np.load(tmp / "faust" / version / f"{s}.npy") for s in ids
                    if (tmp / "faust" / version / f"{s}.npy").exists()}
            result["errors"][version] = pair_errors(fits, gt, faces)
        lines = table(rows)
        for version in ("previous", "new"):
            cpu = [r["cpu_s"] for r in rows[version]]
            e = result["errors"][version]
            lines.append(f"\n{version}: CPU per scan mean {np.mean(cpu):.1f} s (median {np.median(cpu):.1f}); "
                         f"inter {e['inter']['mean_cm']} cm ({e['inter']['pairs']} pairs), "
                         f"intra {e['intra']['mean_cm']} cm ({e['intra']['pairs']} pairs); flagged "
                         f"{sum(r['flagged'] for r in rows[version])}; flipped faces mean "
                         f"{100 * np.mean([r['quality']['flipped_faces'] for r in rows[version] if r['quality']]):.2f}"
                         "%")
        print("\n".join(lines), flush=True)

        sizes = [int(s) for s in args.sizes.split(",") if s]
        memory = [int(s) for s in args.memory.split(",") if s]
        if sizes or memory:
            body = data / f"{ids[0]}.ply"
            made = {n: str(subdivided(body, n, tmp / f"body_{n}.ply")) for n in sorted(set(sizes + memory))}
            result["sizes"] = {}
            for n in sizes:
                if args.sizes_previous:
                    r = side_by_side(previous_root, [made[n]], tmp / f"size_{n}", log)
                else:
                    r = {"new": collect(start_worker(ROOT, [made[n]], tmp / f"size_{n}" / "new", log))}
                result["sizes"][n] = r
                for version, rr in r.items():
                    for row in rr:
                        print(f"size {row['vertices']} vertices, {version}: CPU {row['cpu_s']:.1f} s, "
                              f"peak memory {row['max_rss_mb']:.0f} MB", flush=True)
            result["memory"] = {}
            for n in memory:
                if n in sizes:
                    continue
                rr = collect(start_worker(ROOT, [made[n]], tmp / f"mem_{n}", log))
                result["memory"][n] = rr
                for row in rr:
                    print(f"memory {row['vertices']} vertices, new: peak {row['max_rss_mb']:.0f} MB, "
                          f"CPU {row['cpu_s']:.1f} s", flush=True)
        if args.batch:
            bpaths = [str(data / f"{s}.ply") for s in default_scans(max(args.batch, len(ids)))[: args.batch]]
            result["batch"] = {}
            for version, root in (("previous", previous_root), ("new", ROOT)):
                wall = run_batch(root, bpaths, tmp / f"batch_{version}", log)
                result["batch"][version] = {"scans": len(bpaths), "wall_s": wall,
                                            "scans_per_hour": 3600 * len(bpaths) / wall}
                print(f"batch, 2 workers, {version}: {len(bpaths)} scans in {wall:.0f} s "
                      f"({3600 * len(bpaths) / wall:.0f} scans/hour)", flush=True)
    finally:
        log.close()
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(previous_root)],
                       capture_output=True)
        if args.json:
            Path(args.json).write_text(json.dumps(result, indent=1))
        print(f"(work files in {tmp})")


if __name__ == "__main__":
    main()
