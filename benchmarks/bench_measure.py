"""Benchmark of ``bodycorr measure`` (issue 17): the same person measures the same in every posture.

Measures every result folder under RESULTS (a ``batch`` / ``evaluate`` output, or any folder of
``correspond`` results), groups them by subject and prints, per subject, each measurement's mean and
standard deviation across its postures (centimetres), the stature against the height of the subject's
standing posture, and the seconds per result.

Subjects: FAUST ids ``tr_reg_{10 * subject + pose}`` (pose 0 standing; its height is the vertical
extent of ``faust_dev/registrations/tr_reg_{10 * subject}.ply``), anything else (SCAPE ``meshNNN``) one
subject ``all``.

``--reference``: what a perfect fit could give. On the FAUST registrations (the dataset's own
alignments of the scans, one topology for all 50), one material ring per girth is defined on the
subject's standing pose (a cut across the crotch-to-head direction at a fraction of the height, the
loop around an anchor placed from the landmarks) and measured, as the same material points, in the
subject's 10 postures (convex hull in the ring's least-squares plane, ``tape.carried_circumference``):
the spread of the body's own girths across postures. ``--scape 0 9 ...`` does the same on SCAPE
meshes (one topology by vertex index). Besides the horizontal torso and leg rings: the neck (the
narrowest horizontal ring between 80% and 90% of the height) and the upper arms (perpendicular to
acromion -> outer elbow, half way). ``--compare`` (with RESULTS): per FAUST subject and ring, the
spread of the reference ring, of our measurement and of their difference across the 10 postures,
and their correlation: how much of our spread is the body's own.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_measure.py RESULTS [--json OUT.json] [--shared DIR] [--compare]
    OMP_NUM_THREADS=1 python benchmarks/bench_measure.py --reference [--scape 0 5 9 18 27 36 45 54 63 70]
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

FAUST_ID = re.compile(r"^tr_reg_(\d{3})$")


def subject_of(sid: str) -> tuple[str, int | None]:
    m = FAUST_ID.match(sid)
    if m:
        k = int(m.group(1))
        return f"faust subject {k // 10}", k % 10
    return "all", None


def standing_height(shared: Path, subject: str) -> float | None:
    """Vertical extent of the subject's standing posture (FAUST pose 0), meters."""
    import trimesh

    m = re.match(r"faust subject (\d)", subject)
    if not m:
        return None
    p = shared / "faust_dev" / "registrations" / f"tr_reg_{10 * int(m.group(1)):03d}.ply"
    if not p.is_file():
        return None
    return float(np.ptp(trimesh.load(p, process=False).vertices[:, 1]))


#: Reference rings on the registrations: name -> (fraction of the standing height, anchor landmarks
#: whose mean gives the loop's x and z). The thigh and calf anchors lie between the leg's landmarks
#: (inside the leg, as the crotch-to-knee and knee-to-heel midpoints do).
REFERENCE_RINGS = {"chest": (0.72, ("crotch",)), "waist": (0.62, ("crotch",)), "hip": (0.52, ("crotch",)),
                   "thigh_l": (0.43, ("crotch", "l_knee")), "thigh_r": (0.43, ("crotch", "r_knee")),
                   "calf_l": (0.20, ("l_knee", "l_heel")), "calf_r": (0.20, ("r_knee", "r_heel"))}
#: The neck's reference ring: the narrowest horizontal ring of the standing pose between these
#: fractions of the height, around the point between the two acromia.
NECK_RANGE = (0.80, 0.90)
#: The upper arms' reference rings: perpendicular to acromion -> outer elbow, half way, the loop of the
#: cut nearest to that point (the landmarks lie on the arm's outer surface).
UPPER_ARM_RINGS = {"upper_arm_l": ("l_shoulder", "l_elbow"), "upper_arm_r": ("r_shoulder", "r_elbow")}
#: Which of our measurements each reference ring is compared with.
REFERENCE_OF = {"chest": "chest_circumference", "waist": "waist_circumference", "hip": "hip_circumference",
                "thigh_l": "thigh_circumference_left", "thigh_r": "thigh_circumference_right",
                "calf_l": "calf_circumference_left", "calf_r": "calf_circumference_right",
                "neck": "neck_circumference", "upper_arm_l": "upper_arm_circumference_left",
                "upper_arm_r": "upper_arm_circumference_right"}


def _nearest_loop_tape(v, f, origin, normal):
    """The tape around the cut's piece nearest to ``origin`` (an anchor on the surface)."""
    from bodycorr.measurements import tape as tp

    pieces = [p for p in tp.cut_loops(v, f, origin, normal) if len(p[1]) >= tp.MIN_LOOP_SEGMENTS]
    seg, faces = min(pieces, key=lambda p: float(np.min(np.linalg.norm(p[0].reshape(-1, 3) - origin, axis=1))))
    centre = seg.reshape(-1, 3).mean(axis=0)
    hull, p2 = tp.hull_of(seg.reshape(-1, 3), centre, normal)
    return tp.Tape(length=float(hull.area), hull=centre + p2[hull.vertices] @ tp.plane_basis(normal), loop=seg,
                   encloses_anchor=True, loops=len(pieces), faces=faces, origin=centre, normal=normal)


def ring_tapes(v0: np.ndarray, f0: np.ndarray, landmark_ids) -> dict:
    """The reference rings ``{name: Tape}`` on a standing mesh (up from the crotch to the head landmark)."""
    from bodycorr.measurements.tape import circumference
    from data_schema.landmarks import LANDMARK_INDEX

    def lm(n):
        return v0[landmark_ids[LANDMARK_INDEX[n]]]

    up = lm("head") - lm("crotch")
    up /= np.linalg.norm(up)
    low, h = float(np.min(v0 @ up)), float(np.ptp(v0 @ up))
    tapes = {}
    for name, (f, anchors) in REFERENCE_RINGS.items():
        a = np.mean([lm(n) for n in anchors], axis=0)
        tapes[name] = circumference(v0, f0, a + (low + f * h - a @ up) * up, up)
    a = 0.5 * (lm("l_shoulder") + lm("r_shoulder"))
    necks = [circumference(v0, f0, a + (low + f * h - a @ up) * up, up) for f in np.linspace(*NECK_RANGE, 21)]
    tapes["neck"] = min((t for t in necks if t is not None and t.encloses_anchor), key=lambda t: t.length)
    for name, (top, elbow) in UPPER_ARM_RINGS.items():
        axis = lm(elbow) - lm(top)
        tapes[name] = _nearest_loop_tape(v0, f0, 0.5 * (lm(top) + lm(elbow)), axis / np.linalg.norm(axis))
    return tapes


def ring_values(meshes: list, landmark_ids) -> dict:
    """Each reference ring's value (m) on every mesh: defined on ``meshes[0]`` (one topology by vertex
    index; :func:`ring_tapes`) and measured as the same material points on every mesh
    (``tape.carried_circumference``)."""
    from bodycorr.measurements.tape import carried_circumference

    v0, f0 = meshes[0]
    return {name: [carried_circumference(t, v0, f0, v)[0] for v, _ in meshes]
            for name, t in ring_tapes(v0, f0, landmark_ids).items()}


def ring_reference(meshes: list, landmark_ids) -> dict:
    """Mean and sd (cm) of each reference ring (:func:`ring_values`)."""
    return {name: (round(100 * float(np.mean(vals)), 2), round(100 * float(np.std(vals)), 2))
            for name, vals in ring_values(meshes, landmark_ids).items()}


def compare_with_reference(shared: Path, values: dict) -> dict:
    """Per FAUST subject with all 10 postures measured, per reference ring: the sd (cm) across postures
    of the reference ring, of our measurement, and of their difference (what our measurement adds to
    the body's own variation), and their correlation."""
    import trimesh

    from data_schema.landmark_io import read_vertex_id_table

    ids, _ = read_vertex_id_table(shared / "faust_dev/landmarks.json")
    out = {}
    for s in range(5):
        sids = [f"tr_reg_{10 * s + p:03d}" for p in range(10)]
        if not all(i in values for i in sids):
            continue
        meshes = []
        for i in sids:
            m = trimesh.load(shared / "faust_dev" / "registrations" / f"{i}.ply", process=False)
            meshes.append((np.asarray(m.vertices), np.asarray(m.faces)))
        rows = {}
        for ring, vals in ring_values(meshes, ids).items():
            ref = 100 * np.asarray(vals)
            ours = 100 * np.array([np.nan if values[i][REFERENCE_OF[ring]] is None else values[i][REFERENCE_OF[ring]]
                                   for i in sids])
            ok = np.isfinite(ours)
            rows[ring] = {"ref_sd": round(float(np.std(ref)), 2), "ours_sd": round(float(np.nanstd(ours)), 2),
                          "diff_sd": round(float(np.std(ours[ok] - ref[ok])), 2),
                          "r": round(float(np.corrcoef(ref[ok], ours[ok])[0, 1]), 2),
                          "ref_mean": round(float(np.mean(ref)), 1)}
        out[f"faust subject {s}"] = rows
    return out


def registration_reference(shared: Path, scape: list[int] | None = None) -> dict:
    """The reference rings per FAUST subject (its 10 registrations) and on SCAPE (``scape``: mesh
    numbers, the first one defining the rings)."""
    import trimesh

    from data_schema.landmark_io import read_vertex_id_table

    def load(p):
        m = trimesh.load(p, process=False)
        return np.asarray(m.vertices), np.asarray(m.faces)

    ids, _ = read_vertex_id_table(shared / "faust_dev/landmarks.json")
    out = {}
    for s in range(5):
        meshes = [load(shared / "faust_dev" / "registrations" / f"tr_reg_{10 * s + p:03d}.ply") for p in range(10)]
        out[f"faust subject {s}"] = ring_reference(meshes, ids)
    if scape:
        sids, _ = read_vertex_id_table(shared / "scape/landmarks.json")
        out["scape"] = ring_reference([load(shared / "scape" / f"mesh{k:03d}.ply") for k in scape], sids)
    return out


def main(argv=None) -> int:
    from bodycorr.measurements import measure
    from data_schema.result_folder import marker_kind

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", type=Path, nargs="?")
    ap.add_argument("--reference", action="store_true", help="the registrations' own ring spreads (see above)")
    ap.add_argument("--scape", type=int, nargs="*", default=None,
                    help="with --reference: SCAPE mesh numbers to compare as well (the first defines the rings)")
    ap.add_argument("--json", type=Path, help="also write every measurement and the table here")
    ap.add_argument("--compare", action="store_true",
                    help="with RESULTS: per FAUST subject, our spread against the reference rings' (see above)")
    ap.add_argument("--shared", type=Path,
                    default=Path(os.environ.get("BODYCORR_SHARED_DATA", REPO.parent / "shared" / "data")))
    args = ap.parse_args(argv)
    if args.reference:
        ref = registration_reference(args.shared, args.scape)
        print("registrations: the same material ring across the 10 postures, mean +- sd (cm)")
        for subject, row in ref.items():
            print(subject.ljust(17) + "  ".join(f"{k} {m:.1f} +- {sd:.2f}" for k, (m, sd) in row.items()))
        return 0

    folders = sorted(d for d in args.results.iterdir() if d.is_dir() and ".tmp-" not in d.name
                     and marker_kind(d) in ("correspond", "fit", "batch-item", "result"))
    values: dict[str, dict] = {}
    seconds = []
    for d in folders:
        t0 = time.perf_counter()
        doc = measure(d)
        seconds.append(time.perf_counter() - t0)
        values[d.name] = doc["measurements"]
    if not values:
        print("no results found under", args.results)
        return 1
    names = list(next(iter(values.values())))
    groups: dict[str, list[str]] = {}
    for sid in values:
        groups.setdefault(subject_of(sid)[0], []).append(sid)

    table = {}
    for subject, ids in sorted(groups.items()):
        a = np.array([[np.nan if values[i][n] is None else values[i][n] for n in names] for i in ids])
        standing = standing_height(args.shared, subject)
        stature_standing = None
        for i in ids:
            if subject_of(i)[1] == 0:
                stature_standing = values[i]["stature"]
        table[subject] = {"scans": len(ids), "mean_cm": dict(zip(names, np.round(100 * np.nanmean(a, 0), 2))),
                          "sd_cm": dict(zip(names, np.round(100 * np.nanstd(a, 0), 2))),
                          "max_minus_min_cm": dict(zip(names, np.round(100 * (np.nanmax(a, 0) - np.nanmin(a, 0)), 2))),
                          "missing": {n: int(np.isnan(a[:, k]).sum()) for k, n in enumerate(names)
                                      if np.isnan(a[:, k]).any()},
                          "standing_height_cm": None if standing is None else round(100 * standing, 2),
                          "stature_of_standing_pose_cm": (None if stature_standing is None
                                                          else round(100 * stature_standing, 2)),
                          "mean_stature_minus_standing_cm": None if standing is None else
                          round(100 * (np.nanmean(a[:, names.index("stature")]) - standing), 2)}
    short = {n: n.replace("_circumference", "").replace("_left", "_l").replace("_right", "_r") for n in names}
    print(f"{len(values)} results, {np.mean(seconds):.1f} s per result (measure, one core)")
    print("sd across postures (cm):")
    print("subject".ljust(17) + " n " + " ".join(short[n][:8].rjust(8) for n in names))
    for subject, row in table.items():
        print(subject.ljust(17) + f"{row['scans']:2d} " + " ".join(f"{row['sd_cm'][n]:8.2f}" for n in names))
    print("mean (cm):")
    for subject, row in table.items():
        print(subject.ljust(17) + f"{row['scans']:2d} " + " ".join(f"{row['mean_cm'][n]:8.1f}" for n in names))
    for subject, row in table.items():
        if row["standing_height_cm"] is not None:
            print(f"{subject}: standing height {row['standing_height_cm']:.1f} cm, stature of the standing pose "
                  f"{row['stature_of_standing_pose_cm']}, mean stature - standing height "
                  f"{row['mean_stature_minus_standing_cm']:+.1f} cm")
    compared = None
    if args.compare:
        compared = compare_with_reference(args.shared, values)
        print("against the reference rings (sd across postures, cm: reference / ours / of ours - reference; "
              "correlation):")
        for subject, rows in compared.items():
            print(subject.ljust(17) + "  ".join(f"{k} {r['ref_sd']:.2f}/{r['ours_sd']:.2f}/{r['diff_sd']:.2f} "
                                                f"{r['r']:+.2f}" for k, r in rows.items()))
    if args.json:
        args.json.write_text(json.dumps({"values": values, "table": table, "seconds": seconds,
                                         "reference_comparison": compared}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
