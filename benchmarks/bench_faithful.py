"""The faithful fit against the previous one, side by side in one run, from the true landmarks.

For every scan (ground-truth landmarks, the default template): one posture fit, then

* ``previous``: the dense stage as it was (the paper's nearest-vertex targets both ways, beta 10
  halved on a 2% stall down to 0.05, up to 40 rounds, no consistency term, no shape space);
* ``faithful``: the posture-and-shape stage (shipped shape space), then the dense stage with its
  defaults (closest surface points both ways, scale-invariant E_consistency), the landmarks weighted as
  ``bodycorr fit`` weighs given landmarks;

and for both: the correspondence error (protocol of ``../shared/data/README.md``: FAUST inter-subject
same-pose pairs and intra-subject pairs; SCAPE / TOSCA within one person), surface distance both
ways, collapsed / flipped faces, snapped vertices, the paper's vertex-NN shape distance and the CPU
time of the stages after the posture fit.

Usage::

    python benchmarks/bench_faithful.py --set faust [--limit 50] [--poses 3,7] [--json out.json]
    python benchmarks/bench_faithful.py --set faust --runs faithful   # today's fit only
    python benchmarks/bench_faithful.py --set scape --limit 10
    python benchmarks/bench_faithful.py --set tosca --limit 7
"""
from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import fitting  # noqa: E402
from bodycorr.commands.fit import GIVEN_LANDMARK_GAMMA, GIVEN_LANDMARK_WEIGHT  # noqa: E402
from bench_fitting import pair_errors, shared_data, surface_maps  # noqa: E402
from data_schema.landmark_io import read_vertex_id_table  # noqa: E402
from data_schema.scan import load_scan  # noqa: E402

#: The dense stage's settings before the faithful fit (its defaults until then).
PREVIOUS = dict(target="point", kappa=0.0, scale_invariant=False, area_weighted=False, beta=10.0, beta_min=0.05,
                stall=0.02, max_rounds=40, cg_rtol=1e-4)


def files_of(name: str, data: Path, limit: int, poses: str | None):
    if name == "faust":
        files = sorted((data / "faust_dev/remeshed_10k").glob("tr_reg_*.ply"))
        if poses:
            keep = {int(p) for p in poses.split(",")}
            files = [f for f in files if int(f.stem[-3:]) % 10 in keep]
        ids, _ = read_vertex_id_table(data / "faust_dev/landmarks.json")
        return [(f, ids, 6890) for f in files[:limit]]
    if name == "scape":
        ids, _ = read_vertex_id_table(data / "scape/landmarks.json")
        return [(f, ids, None) for f in sorted((data / "scape").glob("mesh*.ply"))[:limit]]
    out = []
    for person in ("david", "victoria"):
        ids, _ = read_vertex_id_table(data / f"tosca/{person}_landmarks.json")
        out += [(f, ids, None) for f in sorted((data / "tosca").glob(f"{person}*.ply"))[:limit]]
    return out


def pairs_of(name: str, keys: list[str]) -> dict:
    if name == "faust":
        return {
            "inter": [(a, b) for a, b in itertools.permutations(keys, 2)
                      if int(a[-3:]) % 10 == int(b[-3:]) % 10 and int(a[-3:]) // 10 != int(b[-3:]) // 10],
            "intra": [(a, b) for a, b in itertools.permutations(keys, 2) if int(a[-3:]) // 10 == int(b[-3:]) // 10]}
    person = {k: k.rstrip("0123456789") for k in keys}
    return {"intra": [(a, b) for a, b in itertools.permutations(keys, 2) if person[a] == person[b]]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--set", default="faust", choices=("faust", "scape", "tosca"))
    ap.add_argument("--limit", type=int, default=50)
    ap.add_argument("--poses", help="FAUST poses only, e.g. 3,7")
    ap.add_argument("--runs", default="previous,faithful",
                    help="which dense stages to run, comma-separated (default both)")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from bodycorr.assets import default_shape_space, default_template

    template, space = default_template(), default_shape_space()
    data = shared_data()
    runs = {name: {} for name in args.runs.split(",")}
    if not runs or set(runs) - {"previous", "faithful"}:
        ap.error("--runs takes previous and/or faithful")
    gts, rows = {}, []
    from tqdm import tqdm
    for f, ids, gt_count in tqdm(files_of(args.set, data, args.limit, args.poses), desc=args.set):
        scan = load_scan(f)
        lm = scan.vertices[ids]
        key = f.stem
        gts[key] = scan.vertices[:gt_count] if gt_count else scan.vertices
        post = fitting.fit_posture(template, scan, lm)
        row = {"scan": key}
        for name in runs:
            c0 = time.process_time()
            start = post.vertices
            if name == "faithful":
                start = fitting.fit_posture_shape(template, space, scan, lm, posture=post,
                                                  landmark_weight=GIVEN_LANDMARK_WEIGHT).vertices
            kw = PREVIOUS if name == "previous" else {"gamma": GIVEN_LANDMARK_GAMMA}
            shape = fitting.fit_shape(start, template.faces, scan, landmark_ids=template.landmark_ids,
                                      landmarks=lm, **kw)
            cpu = time.process_time() - c0
            q = fitting.fit_quality(shape.vertices, template.faces, scan.vertices, scan.faces, start)
            q.update(cpu_s=cpu, shape_distance_m=fitting.shape_distance(shape.vertices, scan.vertices),
                     rounds=len(shape.energies))
            runs[name][key] = shape.vertices
            row[name] = q
        rows.append(row)
    out = {"set": args.set, "scans": len(rows), "rows": rows, "template": template.name}
    pairs = pairs_of(args.set, list(gts))
    for name, fits in runs.items():
        maps = surface_maps(fits, template.faces, gts)
        s = {}
        for kind, pp in pairs.items():
            e = pair_errors(fits, template.faces, gts, maps, pp)
            if e:
                s[kind] = {k: v for k, v in e.items() if k != "per_pair_mean_cm"}
        for k in rows[0][name]:
            vals = [r[name][k] for r in rows]
            s[k] = {"mean": float(np.mean(vals)), "max": float(np.max(vals))}
        out[name] = s
        print(name, json.dumps(s, indent=1), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
