"""``bodycorr landmarks``: predict the 14 landmarks on a scan."""
from __future__ import annotations

import logging
import time

NAME = "landmarks"
HELP = "predict the 14 anthropometric landmarks on a scan (all 8 options, best first)"
ORDER = 20
DESCRIPTION = """\
Predict the 14 landmarks on a scan of a person in any posture. Writes a landmark JSON file in the
scan's own units and frame: the chosen option under "landmarks" and all 8 options under
"options", each with its score (higher is better), axis flip, handedness and vertex ids.
Without --model the default model shipped with bodycorr is used.

Example:
  bodycorr landmarks scan.ply --out scan.landmarks.json
"""


log = logging.getLogger(__name__)


def add_arguments(p):
    from data_schema.scan import SCAN_HELP

    p.add_argument("scan", metavar="SCAN", help=SCAN_HELP)
    p.add_argument("--out", required=True, metavar="FILE.json", help="landmark file to write")
    p.add_argument("--model", metavar="MODEL", help="landmark model (default: the shipped model)")
    p.add_argument("--units", default="auto", help="units of the scan: auto, m, cm, mm, in (default auto)")


def run(args) -> int:
    from data_schema.landmark_io import write_landmarks
    from data_schema.result_folder import check_output_file
    from data_schema.scan import load_scan

    from ..human import check_human
    from ..joined import read_joined
    from ..partial import scan_missing_landmarks
    from ..model_assets import load_model

    check_output_file(args.out)  # before the prediction, not after it
    model = load_model(args.model)
    t = time.perf_counter()
    scan = load_scan(args.scan, units=args.units)
    check_human(scan)
    # a single view's on its completed body; a point cloud's hands its surface joined cut off if need be
    scan, options = read_joined(model, scan)
    # Loader warnings (a file that may be truncated, a second body) are kept with the landmarks.
    warnings = [line[len("warning: "):] for line in scan.report if line.startswith("warning: ")]
    for line in warnings:
        log.warning("%s: %s", args.scan, line)
    best = options[0]
    missing = list(scan_missing_landmarks(scan, best.points))  # at a cut or hole's rim: no surface there
    write_landmarks(args.out, scan.to_file_units(best.points), scan.units,
                    options=[o.to_json(scan.scale) for o in options],
                    meta={"scan": str(args.scan), "model": str(args.model or "default"), "warnings": warnings,
                          "missing": missing, "scan_repairs": list(scan.report),
                          "vertex_ids": [int(scan.source_ids[i]) if scan.source_ids is not None else int(i)
                                         for i in best.vertex_ids]})
    if not args.quiet:
        note = " (looks mirrored: check left/right)" if best.chirality < 0 else ""
        if missing:
            note += f"; missing (no surface there): {', '.join(missing)}"
        print(f"{args.scan}: 8 options in {time.perf_counter() - t:.1f} s; best score {best.score:.1f}, "
              f"flip {[int(s) for s in best.flip]}{note}; wrote {args.out}")
    return 0
