"""Scans as they come: FAUST bodies given as meshes and as point clouds, through the whole pipeline.

For every scan of FAUST ``remeshed_10k`` (subjects x poses chosen on the command line) three inputs:

* ``mesh``: the remeshed scan itself (the whole-mesh reference);
* ``points``: its vertices only, as a PLY point cloud (normals estimated by the loader);
* ``noisy``: the vertices with 1 mm Gaussian noise per coordinate and 20% of them dropped at random
  (seeded per scan), as a PLY point cloud;
* ``rotated``: the mesh turned by a random rotation (uniform, seeded per scan), its ground truth with it;
* partial meshes (``--variants forearm,hand,hole,feet``): the right arm below the elbow removed, the right
  hand cut at the wrist, a 10 cm hole in the back (vertices within 5 cm of the back point behind the torso's
  middle), the feet cut at the ankles; errors on the remaining ground-truth vertices;
* ``front`` (one side missing): what one depth camera 2.5 m in front of the body sees, i.e. the
  vertices facing it and not hidden behind a nearer part (a ray test), about half of the surface;
  errors on the ground-truth vertices seen. The forearm and the feet are body parts defined once on
  the FAUST registration's topology (:func:`region_mask`, on ``REFERENCE_SCAN``, standing with the arms
  away from the body): the right forearm and hand (vertices past the elbow within 6 cm of the forearm's
  axis, or within 10 cm of the hand, that the surface joins to the hand), the hand (the same past 60% of
  the way from the elbow to the fingertip) and each foot (vertices less than
  8 cm above its heel landmark, the surface joining them to that heel). A remeshed scan's first 6890
  vertices are the registration's, so the same part is cut in every pose (a rule applied in the scan's
  own pose also cut the standing leg's shin and the raised knee in pose 7, and the other hand when the
  hands touch); its further vertices go with the registration vertex nearest along its edges.

Each goes through :func:`bodycorr.pipeline.correspond` (shipped template and landmark model). The
inter-subject correspondence error follows ``../shared/data/README.md`` (same pose, other subject; the
first 6890 vertices are FAUST's registration): for ``noisy`` only the ground-truth vertices that survived
the drop in both scans of a pair are measured, at their noise-free positions. A scan succeeds when its
predicted landmarks are not mirrored and the mean of its pair errors is under 5 cm.

Usage::

    python benchmarks/bench_pointclouds.py --subjects 0,1,2,3,4 --poses 1 --json out.json
    python benchmarks/bench_pointclouds.py --poses 7 --variants feet --option trim_rims=true
    python benchmarks/bench_pointclouds.py --subjects 0,1,2,3,4 --poses 0,1,2,3,4,5,6,7,8,9 --fits runs/
    python benchmarks/bench_pointclouds.py --poses 0,1,2,3,4,5,6,7,8,9 --variants mesh,points --fits runs/ \
        --reference mesh

``--fits DIR`` keeps every finished scan's fit (``DIR/VARIANT/NAME.npz``) and takes it from there on the
next run: a long run that is stopped loses nothing, and runs over other poses (one process per core)
write into the same folder; a last run over all poses then summarises them together. ``--reference
mesh`` also measures each scan against the other subjects' ``mesh`` fits in that folder (per scan
``reference_mean_cm`` / ``reference_success``), so that one failed scan does not fail its partners.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from itertools import permutations
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_fitting import shared_data  # noqa: E402

N_GT = 6890
#: A scan succeeds when its mean error against its partners is under this (and it is not mirrored).
SUCCESS_M = 0.05
NOISE_M = 0.001
DROP = 0.2
VARIANTS = ("mesh", "points", "noisy", "rotated")
PARTIAL = ("forearm", "hand", "hole", "feet", "front")
#: The ``front`` variant's camera: this far in front of the body's centroid (meters).
CAMERA_DISTANCE_M = 2.5
HOLE_RADIUS_M = 0.05
FOREARM_RADIUS_M = 0.06
#: The forearm variant cuts past this share of the elbow-to-fingertip axis; the hand variant past the wrist.
FOREARM_PAST_ELBOW, HAND_PAST_ELBOW = 0.05, 0.6
HAND_REACH_M = 0.10
ANKLE_ABOVE_HEEL_M = 0.08
FOOT_REACH_M = 0.25


REFERENCE_SCAN = "tr_reg_000"
#: the landmarks a body-part region must contain (its connected pieces that hold none are left alone)
REGION_SEEDS = {"forearm": ("r_hand",), "hand": ("r_hand",), "feet": ("r_heel", "l_heel")}


def near_rule(variant: str, v: np.ndarray, lm: np.ndarray) -> np.ndarray:
    """Mask of the vertices near a part, by distances in the body's own pose; ``lm`` the (14, 3) landmarks.

    Only the hole is cut by this rule as it stands (its 5 cm ball at the back holds nothing else in any
    FAUST pose); the forearm and the feet go through :func:`region_mask`.
    """
    from data_schema.landmarks import LANDMARK_NAMES, front_direction

    at = {n: lm[i] for i, n in enumerate(LANDMARK_NAMES)}
    if variant in ("forearm", "hand"):
        axis = at["r_hand"] - at["r_elbow"]
        t = (v - at["r_elbow"]) @ axis / (axis @ axis)
        to_axis = np.linalg.norm(v - (at["r_elbow"] + np.clip(t, 0, 1)[:, None] * axis), axis=1)
        past = FOREARM_PAST_ELBOW if variant == "forearm" else HAND_PAST_ELBOW
        return ((t > past) & (to_axis < FOREARM_RADIUS_M)) | (np.linalg.norm(v - at["r_hand"], axis=1) < HAND_REACH_M)
    if variant == "hole":
        mid = 0.5 * (0.5 * (at["r_shoulder"] + at["l_shoulder"]) + at["crotch"])
        back = -front_direction(lm)
        close = np.linalg.norm(np.cross(v - mid, back), axis=1) < 0.15
        centre = v[np.flatnonzero(close)[np.argmax((v[close] - mid) @ back)]]
        return np.linalg.norm(v - centre, axis=1) < HOLE_RADIUS_M
    if variant == "feet":
        out = np.zeros(len(v), bool)
        up = 0.5 * (at["r_shoulder"] + at["l_shoulder"]) - at["crotch"]
        up /= np.linalg.norm(up)
        for heel in (at["r_heel"], at["l_heel"]):
            out |= ((v - heel) @ up < ANKLE_ABOVE_HEEL_M) & (np.linalg.norm(v - heel, axis=1) < FOOT_REACH_M)
        return out
    raise ValueError(variant)


def region_mask(variant: str, v: np.ndarray, faces: np.ndarray, lm_ids: np.ndarray) -> np.ndarray:
    """(6890,) mask of a body part on the FAUST registration (``v``, ``faces``: ``REFERENCE_SCAN``).

    :func:`near_rule` on the reference body, kept only where the surface (the registration's edges among
    the selected vertices) joins it to the part's landmark (``REGION_SEEDS``).
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    from data_schema.landmarks import LANDMARK_NAMES

    near = near_rule(variant, v, v[lm_ids])
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = e[near[e[:, 0]] & near[e[:, 1]]]
    graph = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(len(v), len(v)))
    _, label = connected_components(graph, directed=False)
    seeds = [lm_ids[LANDMARK_NAMES.index(n)] for n in REGION_SEEDS[variant]]
    return near & np.isin(label, label[seeds])


def spread_to_remesh(region: np.ndarray, v: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Mask over a remeshed scan's vertices: its first 6890 take ``region``; each other vertex that of
    the registration vertex nearest along the scan's edges (so a part never jumps across a gap)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import dijkstra

    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    w = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    graph = sp.coo_matrix((w, (e[:, 0], e[:, 1])), shape=(len(v), len(v))).tocsr()
    _, _, source = dijkstra(graph, directed=False, indices=np.arange(N_GT), min_only=True,
                            return_predecessors=True)
    out = np.zeros(len(v), bool)
    out[:N_GT] = region
    extra = np.arange(N_GT, len(v))
    reached = source[extra] >= 0
    out[extra[reached]] = region[source[extra[reached]]]
    return out


def removed_vertices(variant: str, v: np.ndarray, lm: np.ndarray, faces: np.ndarray | None = None,
                     region: np.ndarray | None = None) -> np.ndarray:
    """Mask of the vertices of a remeshed scan (``v``, ``faces``) a partial variant removes.

    ``lm`` the (14, 3) ground-truth landmarks; ``region`` the variant's :func:`region_mask` (forearm,
    feet).
    """
    if variant == "hole":
        return near_rule(variant, v, lm)
    if variant == "front":
        return ~seen_from_front(v, faces, lm)
    return spread_to_remesh(region, v, faces)


def seen_from_front(v: np.ndarray, faces: np.ndarray, lm: np.ndarray) -> np.ndarray:
    """Mask of the vertices a camera :data:`CAMERA_DISTANCE_M` in front of the body's centroid sees
    (``lm``: its (14, 3) true landmarks give the front)."""
    from data_schema.landmarks import front_direction
    from data_schema.single_view import seen_from

    return seen_from(v, faces, v.mean(axis=0) + CAMERA_DISTANCE_M * front_direction(lm))


def random_rotation(seed: int) -> np.ndarray:
    """A rotation (3, 3) drawn uniformly (seeded): the ``rotated`` variant's."""
    from scipy.spatial.transform import Rotation

    return Rotation.random(random_state=seed).as_matrix()


def make_input(variant: str, mesh_path: Path, folder: Path, seed: int, lm: np.ndarray,
               regions: dict | None = None):
    """(file to load, file index -> FAUST vertex id or -1) for one variant; ``regions``: variant -> mask."""
    import trimesh

    m = trimesh.load(mesh_path, process=False, maintain_order=True)
    v = np.asarray(m.vertices, float)
    ids = np.where(np.arange(len(v)) < N_GT, np.arange(len(v)), -1)
    if variant == "mesh":
        return mesh_path, ids
    if variant == "rotated":
        out = folder / f"{mesh_path.stem}_{variant}.ply"
        trimesh.Trimesh(v @ random_rotation(seed).T, np.asarray(m.faces), process=False).export(out)
        return out, ids
    if variant in PARTIAL:
        gone = removed_vertices(variant, v, lm, np.asarray(m.faces), (regions or {}).get(variant))
        faces = np.asarray(m.faces)[~np.any(gone[m.faces], axis=1)]
        keep = np.flatnonzero(~gone)
        remap = -np.ones(len(v), np.int64)
        remap[keep] = np.arange(len(keep))
        out = folder / f"{mesh_path.stem}_{variant}.ply"
        trimesh.Trimesh(v[keep], remap[faces], process=False).export(out)
        return out, ids[keep]
    if variant == "noisy":
        rng = np.random.default_rng(seed)
        keep = np.sort(rng.choice(len(v), size=int(round((1 - DROP) * len(v))), replace=False))
        v = v[keep] + rng.normal(0.0, NOISE_M, size=(len(keep), 3))
        ids = ids[keep]
    out = folder / f"{mesh_path.stem}_{variant}.ply"
    trimesh.PointCloud(v).export(out)
    return out, ids


def reference_errors(folder: Path, fits: dict, alive: dict, gts: dict, faces: np.ndarray) -> dict:
    """Each scan's mean correspondence error (m) against the other subjects' fits in its pose that
    ``folder`` (a variant's ``--fits`` folder) holds: ``{(subject, pose): error}``."""
    from bodycorr.evaluation import pair_correspondence_error

    refs = {}  # each reference fit read once: it is the partner of four scans
    for key in gts:
        kept = folder / f"tr_reg_{10 * key[0] + key[1]:03d}.npz"
        if kept.exists():
            with np.load(kept) as z:
                refs[key] = (z["fitted"], z["alive"])
    out = {}
    for a in fits:
        errors = [pair_correspondence_error(fits[a], ref, faces, gts[a][alive[a] & ref_alive],
                                            gts[b][alive[a] & ref_alive]).mean()
                  for b, (ref, ref_alive) in refs.items() if b[1] == a[1] and b[0] != a[0]]
        if errors:
            out[a] = float(np.mean(errors))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--subjects", default="0,1,2,3,4")
    ap.add_argument("--poses", default="1")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--json", type=Path)
    ap.add_argument("--fits", type=Path, metavar="DIR",
                    help="keep each finished scan's fit here and reuse it on the next run (see above)")
    ap.add_argument("--reference", metavar="VARIANT",
                    help="also measure each scan against the other subjects' fits of VARIANT in its pose (e.g. "
                         "mesh), taken from --fits: one failure then does not count against its partners")
    ap.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                    help="a PipelineOptions field, as bodycorr correspond's --option (e.g. trim_rims=true)")
    args = ap.parse_args(argv)

    import trimesh

    from bodycorr.assets import default_template
    from bodycorr.evaluation import is_mirrored, pair_correspondence_error
    from bodycorr.commands._options import parse_options
    from bodycorr.pipeline import PipelineOptions, correspond
    from data_schema.landmark_io import read_vertex_id_table
    from data_schema.scan import load_scan
    from bodycorr.model_assets import load_model

    data = shared_data() / "faust_dev"
    template, model = default_template(), load_model(None)
    lm_ids, _ = read_vertex_id_table(data / "landmarks.json")
    subjects = [int(s) for s in args.subjects.split(",")]
    poses = [int(p) for p in args.poses.split(",")]
    ref = trimesh.load(data / "registrations" / f"{REFERENCE_SCAN}.ply", process=False, maintain_order=True)
    regions = {k: region_mask(k, np.asarray(ref.vertices, float), np.asarray(ref.faces), lm_ids)
               for k in REGION_SEEDS}
    options = PipelineOptions(**parse_options(args.option))
    if args.reference and not args.fits:
        ap.error("--reference needs --fits (the reference variant's fits are read from there)")
    out = {"scans": {}, "summary": {}, "options": args.option}
    with tempfile.TemporaryDirectory() as tmp:
        for variant in args.variants.split(","):
            fits, gts, alive, rows = {}, {}, {}, {}
            for s in subjects:
                for p in poses:
                    name = f"tr_reg_{10 * s + p:03d}"
                    path = data / "remeshed_10k" / f"{name}.ply"
                    clean = np.asarray(trimesh.load(path, process=False, maintain_order=True).vertices, float)
                    turn = random_rotation(10 * s + p) if variant == "rotated" else np.eye(3)
                    gts[(s, p)] = clean[:N_GT] @ turn.T
                    kept = args.fits / variant / f"{name}.npz" if args.fits else None
                    if kept is not None and kept.exists():
                        with np.load(kept) as z:
                            fits[(s, p)], alive[(s, p)] = z["fitted"], z["alive"]
                        rows[(s, p)] = json.loads((kept.with_suffix(".json")).read_text())
                        continue
                    src, ids = make_input(variant, path, Path(tmp), seed=10 * s + p, lm=clean[lm_ids],
                                          regions=regions)
                    t = time.process_time()
                    scan = load_scan(src)
                    res = correspond(scan, template, model, options=options)
                    cpu = time.process_time() - t
                    fits[(s, p)] = res.fitted_vertices
                    mask = np.zeros(N_GT, bool)
                    mask[ids[ids >= 0]] = True
                    alive[(s, p)] = mask
                    rows[(s, p)] = {"scan": name, "variant": variant, "cpu_s": round(cpu, 1),
                                    "scan_vertices": scan.n_vertices, "flags": list(res.flags),
                                    "gt_vertices": int((ids >= 0).sum()),
                                    "mirrored": is_mirrored(res.landmarks, clean[lm_ids] @ turn.T),
                                    "repairs": list(res.scan.report),
                                    # the partial-scan report (absent in code before the trimmed data term)
                                    "landmarks_missing": list(getattr(res.best, "missing", ())),
                                    "no_data": (res.no_data_summary()["fraction"]
                                                if hasattr(res, "no_data_summary") else None)}
                    print(variant, name, f"{cpu:.0f} s", rows[(s, p)]["mirrored"], res.flags, flush=True)
                    if kept is not None:
                        kept.parent.mkdir(parents=True, exist_ok=True)
                        np.savez(kept, fitted=fits[(s, p)], alive=mask)
                        kept.with_suffix(".json").write_text(json.dumps(rows[(s, p)]))
            pair_means, all_e, by_pose = {}, [], {}
            for a, b in permutations(fits, 2):
                if a[1] != b[1]:
                    continue
                both = alive[a] & alive[b]
                e = pair_correspondence_error(fits[a], fits[b], template.faces, gts[a][both], gts[b][both])
                pair_means.setdefault(a, []).append(float(e.mean()))
                all_e.append(e)
                by_pose.setdefault(a[1], []).append(e)
            e = np.concatenate(all_e)
            against = reference_errors(args.fits / args.reference, fits, alive, gts, template.faces) \
                if args.reference else {}
            for key, row in rows.items():
                row["pair_mean_cm"] = 100 * float(np.mean(pair_means[key]))
                row["success"] = bool(not row["mirrored"] and row["pair_mean_cm"] < 100 * SUCCESS_M)
                if key in against:
                    row["reference_mean_cm"] = 100 * against[key]
                    row["reference_success"] = bool(not row["mirrored"] and against[key] < SUCCESS_M)
                out["scans"][f"{row['scan']}:{variant}"] = row
            out["summary"][variant] = {
                "inter_mean_cm": 100 * float(e.mean()), "under_5cm": float(np.mean(e < 0.05)),
                "under_10cm": float(np.mean(e < 0.10)), "ordered_pairs": len(all_e),
                "success": float(np.mean([r["success"] for r in rows.values()])), "scans": len(rows),
                "cpu_s_mean": float(np.mean([r["cpu_s"] for r in rows.values()])),
                **({"reference": args.reference,
                    "reference_mean_cm": 100 * float(np.mean(list(against.values()))),
                    "reference_success": float(np.mean([r["reference_success"] for r in rows.values()
                                                        if "reference_success" in r]))} if against else {}),
                "by_pose": {str(p): {"inter_mean_cm": 100 * float(np.concatenate(es).mean()),
                                     "errors": int(sum(len(x) for x in es)),
                                     "success": float(np.mean([r["success"] for k, r in rows.items() if k[1] == p]))}
                            for p, es in sorted(by_pose.items())}}
            print(variant, json.dumps(out["summary"][variant]), flush=True)
            if args.json:  # after every variant: a stopped run keeps the variants it finished
                args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
