"""``bodycorr fit``: fit the template's posture, then its shape, to a scan, given 14 landmarks."""
from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

from ._options import add_option_argument

NAME = "fit"
HELP = "fit the template (posture, then shape) to a scan from 14 given landmarks"
ORDER = 30
DESCRIPTION = """\
Constrained fitting: bring the rigged template onto a scan using 14 landmarks you give (your own,
or from 'bodycorr landmarks'). First the skeleton posture (72 parameters; height kept within
--height, head never facing backwards), then the detailed shape (an affine transform per vertex).
Writes, in the scan's own units and frame:
  DIR/fitted.ply           the template's topology moved onto the scan
  DIR/posture.ply          the template after posture fitting only
  DIR/correspondence.npz   template vertex -> scan point; scan vertex -> template face + barycentric weights
  DIR/report.json          energies per stage, active constraints, fitted height, timings
  DIR/fit.png              scan, posture fit and shape fit side by side

Example:
  bodycorr fit scan.ply --landmarks scan.landmarks.json --out fit_out/
"""

log = logging.getLogger(__name__)


def add_arguments(p):
    from data_schema.scan import SCAN_FORMATS_TEXT

    p.add_argument("scan", metavar="SCAN", help=f"{SCAN_FORMATS_TEXT} of one person (a point cloud's\n"
                   "surface is reconstructed)")
    p.add_argument("--landmarks", required=True, metavar="FILE.json",
                   help="landmark file {'units', 'landmarks': {name: [x, y, z]}} in the scan's frame")
    p.add_argument("--template", metavar="PATH", help="rigged template (*.template.npz; default: the shipped one)")
    p.add_argument("--units", default="auto", help="units of the scan: auto, m, cm, mm, in (default auto)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder (created; an existing one must be empty, or a bodycorr result with --overwrite)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace DIR if it holds a bodycorr result (a folder bodycorr did not write is never replaced)")
    p.add_argument("--height", nargs=2, type=float, default=(1.40, 2.10), metavar=("MIN", "MAX"),
                   help="allowed standing height in meters (default 1.40 2.10)")
    p.add_argument("--allow-head-backward", action="store_true", help="drop the head-not-backwards constraint")
    p.add_argument("--method", choices=("direct", "lbfgs"), default="direct",
                   help="shape-fit solver: exact sparse solve (default) or NLopt LBFGS")
    p.add_argument("--max-rounds", type=int, default=None, metavar="N",
                   help="at most N rounds of the dense fit (closest surface points re-queried each; "
                        "default 10)")
    p.add_argument("--no-picture", action="store_true", help="do not draw fit.png")
    p.add_argument("--no-png", dest="no_picture", action="store_true", help=argparse.SUPPRESS)  # older spelling
    add_option_argument(p, "keywords of a fitting stage: posture, posture_shape or shape, each a JSON object "
                           """(e.g. shape='{"alpha": 2}')""")


def _stage_options(pairs) -> dict:
    """``--option`` pairs of fit: only the fitting stages' keywords (those the command sets refused)."""
    from data_schema.errors import InputError

    from ._options import STAGES, parse_options, stage_options

    extra = parse_options(pairs)
    unknown = sorted(set(extra) - set(STAGES))
    if unknown:
        raise InputError(f"--option {unknown[0]}: not a setting of fit", hint="one of: " + ", ".join(STAGES))
    return stage_options(extra, fixed={"posture": ("progress",), "posture_shape": (),
                                       "shape": ("landmark_ids", "landmarks", "method", "progress")})


#: Weights of the given landmarks in the posture-and-shape stage's E_lnd and in the dense stage:
#: landmarks the user gives are trusted more than predicted ones (the library's defaults, 0.1 and 1,
#: suit predicted landmarks). Chosen on the true landmarks of 10 FAUST scans (benchmarks/RESULTS.md,
#: "Session 6").
GIVEN_LANDMARK_WEIGHT = 0.3
GIVEN_LANDMARK_GAMMA = 30.0


def run(args) -> int:
    import numpy as np

    import fitting
    from data_schema.errors import InputError
    from data_schema.landmark_io import check_landmarks_on_scan, read_landmarks
    from data_schema.result import write_result
    from data_schema.result_folder import check_output_folder, writing
    from data_schema.scan import load_scan
    from data_schema.template import load_template
    from data_schema.units import UNIT_SCALE

    from ..human import check_human
    from ..outputs import draw_fit, write_ply  # shared with correspond

    t0 = time.perf_counter()
    # Everything cheap first: arguments, the output folder, the files' formats; then the fit.
    hmin, hmax = args.height
    if args.max_rounds is not None and args.max_rounds < 1:
        raise InputError(f"--max-rounds {args.max_rounds}: need at least 1")
    if not (np.isfinite(hmin) and np.isfinite(hmax) and 0 < hmin <= hmax):
        raise InputError(f"--height {hmin} {hmax}: need 0 < MIN <= MAX (meters)")
    out = check_output_folder(args.out, overwrite=args.overwrite)
    stages = _stage_options(args.option)
    points, lm_units, _ = read_landmarks(args.landmarks)
    if args.template:
        template = load_template(args.template)
    else:
        from ..assets import default_template
        template = default_template()
    scan = load_scan(args.scan, units=args.units)
    check_human(scan)
    landmark_warnings = check_landmarks_on_scan(points, lm_units, scan.vertices, path=args.landmarks)
    for line in landmark_warnings:
        log.warning("%s: %s", args.landmarks, line)
    landmarks = points * UNIT_SCALE[lm_units]
    limits = fitting.PostureLimits(height=(hmin, hmax), forbid_head_backward=not args.allow_head_backward)
    progress = args.progress
    posture = fitting.fit_posture(template, scan, landmarks, limits=limits, progress=progress,
                                  **stages.get("posture", {}))
    from ..assets import shape_space_for
    space = shape_space_for(template)
    # a single view has data on its seen side only (as in correspond: bodycorr.partial.options_for)
    view = scan.meta.get("single_view")
    seen = {} if view is None else {"trim": True}
    both = None if space is None else fitting.fit_posture_shape(
        template, space, scan, landmarks, posture=posture, limits=limits,
        **{"landmark_weight": GIVEN_LANDMARK_WEIGHT, **seen, **stages.get("posture_shape", {})})
    start = posture.vertices if both is None else both.vertices
    if view is not None:
        seen["facing"] = [float(c) for c in view["camera"]]
    cavities = fitting.data_free_vertices(template)   # the template's mouth: no data term
    lacking = {} if cavities is None else {"without_data": cavities}
    shape = fitting.fit_shape(start, template.faces, scan, landmark_ids=template.landmark_ids,
                              landmarks=landmarks, method=args.method, progress=progress,
                              **{"gamma": GIVEN_LANDMARK_GAMMA, **seen, **lacking, **stages.get("shape", {}),
                                 **({} if args.max_rounds is None else {"max_rounds": args.max_rounds})})
    quality = fitting.fit_quality(shape.vertices, template.faces, scan.vertices, scan.faces, start,
                                  rest_vertices=template.vertices)
    t_fit = time.perf_counter() - t0
    t1 = time.perf_counter()
    corr = fitting.correspondence(shape.vertices, template.faces, scan,
                                  meta={"scan": str(args.scan), "template": template.name})
    dist = fitting.shape_distance(shape.vertices, scan.vertices)
    posture_dist = fitting.shape_distance(posture.vertices, scan.vertices)
    with writing(out, "fit", overwrite=args.overwrite) as tmp:
        write_ply(tmp / "fitted.ply", scan.to_file_units(shape.vertices), template.faces)
        write_ply(tmp / "posture.ply", scan.to_file_units(posture.vertices), template.faces)
        timings = {"posture_" + k: v for k, v in posture.timings.items()}
        timings.update({"shape_" + k: v for k, v in shape.timings.items()})
        timings["correspondence"] = time.perf_counter() - t1
        report = {
            "scan": str(args.scan), "template": str(template.meta.get("path", template.name)),
            "landmarks": str(args.landmarks),
            "energies": {**posture.energies, "shape": shape.energies},
            "shape_betas": shape.betas,
            "active_constraints": list(posture.active_constraints),
            "limits": {"height_m": [hmin, hmax], "forbid_head_backward": limits.forbid_head_backward,
                       "max_head_angle_deg": limits.max_head_angle},
            "height_m": posture.height, "head_angle_deg": posture.head_angle,
            "shape_distance": dist / scan.scale, "shape_distance_m": dist, "shape_distance_mm": 1000 * dist,
            "posture_distance": posture_dist / scan.scale, "posture_distance_m": posture_dist,
            "params": posture.params, "status": posture.status, "nevals": posture.nevals,
            "shape_method": shape.method, "scan_report": list(scan.report),
            "quality": quality,
            "surface_distance_m": 0.5 * (quality["surface_distance_fit_to_scan_m"]
                                         + quality["surface_distance_scan_to_fit_m"]),
            "posture_shape": None if both is None else both.summary(),
            "landmark_warnings": landmark_warnings, "flags": [f"landmarks: {w}" for w in landmark_warnings]
                     + [f"scan: {x[len('warning: '):]}" for x in scan.report if x.startswith("warning: ")],
        }
        if not args.no_picture:
            t2 = time.perf_counter()
            draw_fit(tmp / "fit.png", scan, landmarks, template.faces, posture.vertices, shape.vertices,
                     title=f"{Path(args.scan).name}: shape distance {1000 * dist:.1f} mm")
            timings["png"] = time.perf_counter() - t2
        timings["total"] = time.perf_counter() - t0
        report["timings_s"] = timings
        report["timings"] = timings  # the key correspond reports use (timings_s kept for older readers)
        report["flagged"] = bool(report["flags"])  # as in correspond reports: any flag flags the result
        write_result(tmp, corr, report)
    if not args.quiet:
        act = ", ".join(posture.active_constraints) or "none"
        print(f"{args.scan}: fitted in {t_fit:.1f} s; height {posture.height:.2f} m; shape distance "
              f"{1000 * dist:.1f} mm; active limits: {act}; wrote {out}/")
    return 0
