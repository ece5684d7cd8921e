"""Where the predicted landmarks go wrong: each landmark's error in the truth's own body frame.

Reads the ``landmark_eval.json`` that ``bodycorr evaluate-landmarks`` writes (its per-mesh
``auto_landmarks_m``) and the database it was run on, and prints, per landmark, the mean and
median error, the bias (mean error vector) and the standard deviation per axis, in the body
frame of the ground-truth landmarks (x = towards the subject's left, y = up, z = front; mm).
A large bias is a convention difference (where the template's rule puts a landmark versus where
the annotators did); a large spread along one axis is the prediction's own uncertainty.

    bodycorr evaluate-landmarks shared:faust_dev/remeshed_10k --out /tmp/lmeval
    python benchmarks/landmark_bias.py /tmp/lmeval/landmark_eval.json shared:faust_dev/remeshed_10k
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def torso_errors(rows: list[dict], database) -> tuple[list[str], np.ndarray]:
    """Ids and (n, 14, 3) errors of the automatic option in each truth's body frame, in mm."""
    from lmnet.orientation import body_frame

    ids, errors = [], []
    for row in rows:
        if "auto_landmarks_m" not in row:
            raise SystemExit("this landmark_eval.json has no auto_landmarks_m: re-run bodycorr evaluate-landmarks")
        truth = np.asarray(database[row["id"]].landmarks_m, float)
        frame = body_frame(truth)
        if frame is None:
            continue
        ids.append(row["id"])
        errors.append((np.asarray(row["auto_landmarks_m"], float) - truth) @ frame.T * 1000.0)
    return ids, np.array(errors)


def main(argv=None) -> int:
    from data_schema.database import open_database
    from data_schema.landmarks import LANDMARK_NAMES

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("evaluation", type=Path, help="landmark_eval.json of bodycorr evaluate-landmarks")
    ap.add_argument("database", help="the database it was run on (folder or shared:<set>)")
    ap.add_argument("--worst", type=int, default=0, help="also list the K worst meshes of each landmark")
    args = ap.parse_args(argv)
    ev = json.loads(args.evaluation.read_text())
    ids, E = torso_errors(ev["items"], open_database(args.database))
    print(f"{len(ids)} meshes; error of the automatic option in the truth's body frame "
          "(x = towards the left, y = up, z = front), mm")
    print(f"{'landmark':11s} {'mean':>6s} {'median':>6s}   bias (x, y, z)          std (x, y, z)")
    for k, name in enumerate(LANDMARK_NAMES):
        e = np.linalg.norm(E[:, k], axis=1)
        b, s = E[:, k].mean(axis=0), E[:, k].std(axis=0)
        print(f"{name:11s} {e.mean():6.1f} {np.median(e):6.1f}   ({b[0]:6.1f},{b[1]:6.1f},{b[2]:6.1f})   "
              f"({s[0]:5.1f},{s[1]:5.1f},{s[2]:5.1f})")
        if args.worst:
            worst = np.argsort(-e)[: args.worst]
            print("             worst: " + ", ".join(f"{ids[i]} {e[i]:.0f}" for i in worst))
    return 0


if __name__ == "__main__":
    sys.exit(main())
