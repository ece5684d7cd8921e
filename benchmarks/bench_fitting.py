"""Benchmark of constrained fitting (posture + shape) with ground-truth landmarks.

Data: ../shared/data (or $BODYCORR_SHARED_DATA): faust_dev/remeshed_10k (50 scans), SCAPE, TOSCA.
For every scan: landmarks = its ground-truth landmark vertices; fit posture and shape; measure

* the symmetric shape distance (the paper's measure), mm;
* the correspondence error (protocol in ../shared/data/README.md): for each ground-truth vertex of
  scan A, its closest point on the fit F_A (face + barycentric) carried to F_B, distance to B's
  vertex; FAUST inter-subject = all same-pose pairs of different subjects (both directions);
  SCAPE / TOSCA: all pairs within one person;
* the time of posture + shape fitting per scan;

and the same for ``trimesh.registration.nricp_amberg`` (template rigidly aligned to the same
landmarks first, then nricp with the same landmarks) on the first ``--nricp-limit`` FAUST scans.

Usage::

    python benchmarks/bench_fitting.py [--limit 50] [--nricp-limit 10] [--template default|faust000]
        [--sets faust,scape,tosca] [--scape-limit 10] [--tosca-limit 19] [--json out.json]
"""
from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import fitting  # noqa: E402
from data_schema.landmark_io import read_vertex_id_table  # noqa: E402
from data_schema.scan import load_scan  # noqa: E402


def shared_data() -> Path:
    env = os.environ.get("BODYCORR_SHARED_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared" / "data"


def get_template(name: str, data: Path):
    if name == "default":
        from bodycorr.assets import default_template
        return default_template()
    if name.startswith("faust"):
        import trimesh
        idx = name[len("faust"):] or "000"
        m = trimesh.load(data / f"faust_dev/registrations/tr_reg_{idx}.ply", process=False)
        ids, _ = read_vertex_id_table(data / "faust_dev/landmarks.json")
        return fitting.template_from_mesh(m.vertices, m.faces, ids, name=f"faust_tr_reg_{idx}")
    from data_schema.template import load_template
    return load_template(name)


def fit_one(template, scan, lm, shape_kw):
    """Fit one scan; returns the fits and (wall posture, wall shape, cpu posture, cpu shape) seconds.

    CPU time (``time.process_time``, all threads of this process) is reported beside wall time
    because the benchmark machine is shared: under a load of 6-7 on 2 cores, wall time is 3-7x
    the compute time."""
    t0, c0 = time.perf_counter(), time.process_time()
    post = fitting.fit_posture(template, scan, lm)
    t1, c1 = time.perf_counter(), time.process_time()
    shp = fitting.fit_shape(post.vertices, template.faces, scan, landmark_ids=template.landmark_ids,
                            landmarks=lm, **shape_kw)
    t2, c2 = time.perf_counter(), time.process_time()
    return post, shp, (t1 - t0, t2 - t1, c1 - c0, c2 - c1)


def nricp_one(template, scan, lm):
    import trimesh
    from trimesh.registration import nricp_amberg

    # Rigid + scale alignment of the rest template to the landmarks (Umeyama), then nricp.
    src = template.landmarks
    a, b = src - src.mean(0), lm - lm.mean(0)
    U, S, Vt = np.linalg.svd(b.T @ a)
    D = np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    s = np.trace(np.diag(S) @ D) / np.sum(a * a)
    v0 = s * (template.vertices - src.mean(0)) @ R.T + lm.mean(0)
    t0 = time.perf_counter()
    src_mesh = trimesh.Trimesh(v0, template.faces, process=False)
    tgt = trimesh.Trimesh(scan.vertices, scan.faces, process=False)
    out = nricp_amberg(src_mesh, tgt, source_landmarks=np.asarray(template.landmark_ids),
                       target_positions=lm)
    return np.asarray(out, float), time.perf_counter() - t0


def surface_maps(fits: dict, faces, gts: dict):
    """(face, bary) of each scan's ground-truth vertices on its fit."""
    maps = {}
    for k, fv in fits.items():
        _, tri, bary, _ = fitting.closest_points_on_mesh(fv, faces, gts[k])
        maps[k] = (tri, bary)
    return maps


def pair_errors(fits, faces, gts, maps, pairs):
    errs = []
    for a, b in pairs:
        tri, bary = maps[a]
        p = np.einsum("kj,kjc->kc", bary, fits[b][faces[tri]])
        errs.append(np.linalg.norm(p - gts[b], axis=1))
    if not errs:
        return None
    e = np.concatenate(errs)
    return {"mean_cm": 100 * float(e.mean()), "under_5cm": float(np.mean(e < 0.05)),
            "under_10cm": float(np.mean(e < 0.10)), "pairs": len(pairs),
            "per_pair_mean_cm": [100 * float(x.mean()) for x in errs]}


def run_set(name, files, ids, template, shape_kw, gt_count=None, progress=True):
    from tqdm import tqdm

    fits, posed, gts, sd, sd_post, times, heights, heads, active = {}, {}, {}, {}, {}, {}, {}, {}, {}
    for f in tqdm(files, desc=name, disable=not progress):
        scan = load_scan(f)
        lm = scan.vertices[ids]
        post, shp, tt = fit_one(template, scan, lm, shape_kw)
        k = f.stem
        fits[k], posed[k] = shp.vertices, post.vertices
        gts[k] = scan.vertices[:gt_count] if gt_count else scan.vertices
        sd[k] = fitting.shape_distance(shp.vertices, scan.vertices)
        sd_post[k] = fitting.shape_distance(post.vertices, scan.vertices)
        times[k] = tt
        heights[k], heads[k], active[k] = post.height, post.head_angle, post.active_constraints
    return dict(fits=fits, posed=posed, gts=gts, sd=sd, sd_post=sd_post, times=times, heights=heights,
                heads=heads, active=active)


def summary(res):
    sd = np.array(list(res["sd"].values()))
    t = np.array(list(res["times"].values()))
    return {"n": len(sd), "shape_distance_mm_mean": 1000 * float(sd.mean()),
            "shape_distance_mm_median": 1000 * float(np.median(sd)),
            "shape_distance_mm_max": 1000 * float(sd.max()),
            "posture_distance_mm_mean": 1000 * float(np.mean(list(res["sd_post"].values()))),
            "wall_posture_s_mean": float(t[:, 0].mean()), "wall_shape_s_mean": float(t[:, 1].mean()),
            "wall_total_s_mean": float(t[:, :2].sum(1).mean()), "wall_total_s_max": float(t[:, :2].sum(1).max()),
            "cpu_posture_s_mean": float(t[:, 2].mean()), "cpu_shape_s_mean": float(t[:, 3].mean()),
            "cpu_total_s_mean": float(t[:, 2:].sum(1).mean()), "cpu_total_s_max": float(t[:, 2:].sum(1).max()),
            "max_head_angle_deg": float(max(res["heads"].values())),
            "active_constraints": sorted({a for v in res["active"].values() for a in v})}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--limit", type=int, default=50, help="FAUST scans (first N, by name)")
    ap.add_argument("--poses", help="only these FAUST poses, e.g. 0,5 (default all)")
    ap.add_argument("--nricp-limit", type=int, default=10, help="FAUST scans also given to nricp_amberg")
    ap.add_argument("--nricp-poses", default="3,7", help="FAUST poses of the scans given to nricp_amberg "
                    "(all subjects of each pose, so that inter-subject pairs exist)")
    ap.add_argument("--template", default="default", help="default | faust000 | path to a .template.npz")
    ap.add_argument("--sets", default="faust,scape,tosca")
    ap.add_argument("--scape-limit", type=int, default=10)
    ap.add_argument("--tosca-limit", type=int, default=19)
    ap.add_argument("--beta-min", type=float, default=None)
    ap.add_argument("--alpha-scan", type=float, default=None)
    ap.add_argument("--lbfgs-scans", type=int, default=0,
                    help="also shape-fit this many FAUST scans (pose 3) with method='lbfgs' and compare")
    ap.add_argument("--json", help="write all figures to this JSON file")
    ap.add_argument("--render", help="folder for a few PNGs of fits")
    args = ap.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    data = shared_data()
    template = get_template(args.template, data)
    shape_kw = {}
    if args.beta_min is not None:
        shape_kw["beta_min"] = args.beta_min
    if args.alpha_scan is not None:
        shape_kw["alpha_scan"] = args.alpha_scan
    out = {"machine": f"{platform.machine()} {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}",
           "template": f"{template.name} ({len(template.vertices)} vertices)", "shape_kw": shape_kw}
    sets = args.sets.split(",")
    if "faust" in sets:
        files = sorted((data / "faust_dev/remeshed_10k").glob("tr_reg_*.ply"))
        if args.poses:
            keep = {int(p) for p in args.poses.split(",")}
            files = [f for f in files if int(f.stem[-3:]) % 10 in keep]
        files = files[: args.limit]
        ids, _ = read_vertex_id_table(data / "faust_dev/landmarks.json")
        res = run_set("faust", files, ids, template, shape_kw, gt_count=6890)
        maps = surface_maps(res["fits"], template.faces, res["gts"])
        keys = list(res["fits"])
        inter = [(a, b) for a, b in itertools.permutations(keys, 2)
                 if int(a[-3:]) % 10 == int(b[-3:]) % 10 and int(a[-3:]) // 10 != int(b[-3:]) // 10]
        intra = [(a, b) for a, b in itertools.permutations(keys, 2) if int(a[-3:]) // 10 == int(b[-3:]) // 10]
        s = summary(res)
        inter_e = pair_errors(res["fits"], template.faces, res["gts"], maps, inter)
        intra_e = pair_errors(res["fits"], template.faces, res["gts"], maps, intra)
        s["inter_subject"] = {k: v for k, v in (inter_e or {}).items() if k != "per_pair_mean_cm"}
        s["intra_subject"] = {k: v for k, v in (intra_e or {}).items() if k != "per_pair_mean_cm"}
        s["per_scan_shape_distance_mm"] = {k: round(1000 * v, 2) for k, v in res["sd"].items()}
        out["faust"] = s
        print(json.dumps({k: v for k, v in s.items() if k != "per_scan_shape_distance_mm"}, indent=1), flush=True)
        if args.render:
            from bodycorr.outputs import draw_fit
            Path(args.render).mkdir(parents=True, exist_ok=True)
            worst = sorted(res["sd"], key=res["sd"].get)
            for k in [worst[0], worst[len(worst) // 2], worst[-1]]:
                scan = load_scan(data / f"faust_dev/remeshed_10k/{k}.ply")
                draw_fit(Path(args.render) / f"fit_{k}.png", scan, scan.vertices[ids], template.faces,
                         res["posed"][k], res["fits"][k],
                         title=f"{k}: shape distance {1000 * res['sd'][k]:.1f} mm")
        if args.nricp_limit > 0:
            nfits, ntimes, ncpu, nsd = {}, [], [], {}
            from tqdm import tqdm
            npose = {int(p) for p in args.nricp_poses.split(",")}
            nfiles = [f for f in files if int(f.stem[-3:]) % 10 in npose][: args.nricp_limit]
            for f in tqdm(nfiles, desc="nricp_amberg"):
                scan = load_scan(f)
                c0 = time.process_time()
                v, t = nricp_one(template, scan, scan.vertices[ids])
                ncpu.append(time.process_time() - c0)
                nfits[f.stem], nsd[f.stem] = v, fitting.shape_distance(v, scan.vertices)
                ntimes.append(t)
            sub = list(nfits)
            nmaps = surface_maps(nfits, template.faces, {k: res["gts"][k] for k in sub})
            pairs = [(a, b) for a, b in inter if a in nfits and b in nfits]
            ours_sub = pair_errors(res["fits"], template.faces, res["gts"], maps, pairs)
            theirs = pair_errors(nfits, template.faces, {k: res["gts"][k] for k in sub}, nmaps, pairs)
            our_t = np.mean([sum(res["times"][k][:2]) for k in sub])
            our_c = np.mean([sum(res["times"][k][2:]) for k in sub])
            out["nricp"] = {
                "scans": len(sub), "pairs": len(pairs),
                "nricp_shape_distance_mm_mean": 1000 * float(np.mean(list(nsd.values()))),
                "ours_shape_distance_mm_mean": 1000 * float(np.mean([res["sd"][k] for k in sub])),
                "nricp_inter_error_cm": None if theirs is None else theirs["mean_cm"],
                "ours_inter_error_cm": None if ours_sub is None else ours_sub["mean_cm"],
                "nricp_under_5cm": None if theirs is None else theirs["under_5cm"],
                "ours_under_5cm": None if ours_sub is None else ours_sub["under_5cm"],
                "nricp_wall_s_mean": float(np.mean(ntimes)), "ours_wall_s_mean": float(our_t),
                "nricp_cpu_s_mean": float(np.mean(ncpu)), "ours_cpu_s_mean": float(our_c),
                "wall_ratio_nricp_over_ours": float(np.mean(ntimes) / our_t),
                "cpu_ratio_nricp_over_ours": float(np.mean(ncpu) / our_c),
            }
            print(json.dumps(out["nricp"], indent=1), flush=True)
    if args.lbfgs_scans > 0:
        files = [f for f in sorted((data / "faust_dev/remeshed_10k").glob("tr_reg_*.ply"))
                 if int(f.stem[-3:]) % 10 == 3][: args.lbfgs_scans]
        ids, _ = read_vertex_id_table(data / "faust_dev/landmarks.json")
        rows = []
        for f in files:
            scan = load_scan(f)
            lm = scan.vertices[ids]
            post = fitting.fit_posture(template, scan, lm)
            row = {"scan": f.stem}
            for method in ("direct", "lbfgs"):
                c0, t0 = time.process_time(), time.perf_counter()
                shp = fitting.fit_shape(post.vertices, template.faces, scan, landmark_ids=template.landmark_ids,
                                        landmarks=lm, method=method, **shape_kw)
                row[method] = {"cpu_s": time.process_time() - c0, "wall_s": time.perf_counter() - t0,
                               "rounds": len(shp.energies), "final_energy": shp.energies[-1],
                               "shape_distance_mm": 1000 * fitting.shape_distance(shp.vertices, scan.vertices)}
            rows.append(row)
            print(json.dumps(row, indent=1), flush=True)
        out["lbfgs_vs_direct"] = rows
    if "scape" in sets:
        files = sorted((data / "scape").glob("mesh*.ply"))[: args.scape_limit]
        ids, _ = read_vertex_id_table(data / "scape/landmarks.json")
        res = run_set("scape", files, ids, template, shape_kw)
        maps = surface_maps(res["fits"], template.faces, res["gts"])
        s = summary(res)
        e = pair_errors(res["fits"], template.faces, res["gts"], maps, list(itertools.permutations(res["fits"], 2)))
        s["intra_subject"] = {k: v for k, v in (e or {}).items() if k != "per_pair_mean_cm"}
        out["scape"] = s
        print(json.dumps(s, indent=1), flush=True)
    if "tosca" in sets:
        s_all = {}
        for person in ("david", "victoria"):
            files = sorted((data / "tosca").glob(f"{person}*.ply"))[: args.tosca_limit]
            ids, _ = read_vertex_id_table(data / f"tosca/{person}_landmarks.json")
            res = run_set(f"tosca/{person}", files, ids, template, shape_kw)
            maps = surface_maps(res["fits"], template.faces, res["gts"])
            s = summary(res)
            e = pair_errors(res["fits"], template.faces, res["gts"], maps, list(itertools.permutations(res["fits"], 2)))
            s["intra_subject"] = {k: v for k, v in (e or {}).items() if k != "per_pair_mean_cm"}
            s_all[person] = s
            print(person, json.dumps(s, indent=1), flush=True)
        out["tosca"] = s_all
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
