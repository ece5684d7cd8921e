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
meshes (one topology by vertex index).

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_measure.py RESULTS [--json OUT.json] [--shared DIR]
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
#: whose mean gives the loop's x and z).
REFERENCE_RINGS = {"chest": (0.72, ("crotch",)), "waist": (0.62, ("crotch",)), "hip": (0.52, ("crotch",)),
                   "thigh_l": (0.43, ("crotch", "l_knee")), "calf_l": (0.20, ("l_knee", "l_heel"))}


def ring_reference(meshes: list, landmark_ids) -> dict:
    """Mean and sd (cm) of each reference ring, defined on ``meshes[0]`` (one topology by vertex index;
    up from the crotch to the head landmark) and measured as the same material points on every mesh."""
    from bodycorr.measurements.tape import carried_circumference, circumference
    from data_schema.landmarks import LANDMARK_INDEX

    v0, f0 = meshes[0]
    up = v0[landmark_ids[LANDMARK_INDEX["head"]]] - v0[landmark_ids[LANDMARK_INDEX["crotch"]]]
    up /= np.linalg.norm(up)
    low, h = float(np.min(v0 @ up)), float(np.ptp(v0 @ up))
    row = {}
    for name, (f, anchors) in REFERENCE_RINGS.items():
        a = np.mean([v0[landmark_ids[LANDMARK_INDEX[n]]] for n in anchors], axis=0)
        a = a + (low + f * h - a @ up) * up
        tape = circumference(v0, f0, a, up)
        vals = [carried_circumference(tape, v0, f0, v)[0] for v, _ in meshes]
        row[name] = (round(100 * float(np.mean(vals)), 2), round(100 * float(np.std(vals)), 2))
    return row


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
    if args.json:
        args.json.write_text(json.dumps({"values": values, "table": table, "seconds": seconds}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
