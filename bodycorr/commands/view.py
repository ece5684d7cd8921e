"""``bodycorr view``: an interactive HTML viewer of a result folder or a batch folder."""
from __future__ import annotations

import argparse
import logging
from pathlib import Path

from data_schema.errors import InputError, MissingFileError

NAME = "view"
HELP = "write a self-contained interactive HTML viewer (3D, heat map, landmarks) of a result or batch folder"
DESCRIPTION = """\
Write one self-contained HTML file (no network needed to open it) showing a 'bodycorr correspond'
or 'bodycorr fit' output folder: the scan, the fitted template after the posture and the shape
stage, the predicted (and ground-truth) landmarks, a heat map of each scan point's distance to the
fit with a millimetre scale, and the report's figures. Drag to orbit, wheel to zoom.

For a 'bodycorr batch' folder (one with manifest.json) it writes an index, sortable by shape
distance with flagged results and failures highlighted, plus one viewer page per scan in
<out stem>_scans/ (or, with --single-file, everything in the one index file).

Examples:
  bodycorr view out/                       # writes out/view.html
  bodycorr view out/ --ground-truth gt.json --picture
  bodycorr view batch_out/ --out batch.html
"""
ORDER = 80

log = logging.getLogger(__name__)


def add_arguments(parser) -> None:
    parser.add_argument("dir", type=Path, help="a correspond/fit output folder, or a batch folder with manifest.json")
    parser.add_argument("--out", type=Path, default=None, help="the HTML file to write (default DIR/view.html)")
    parser.add_argument("--ground-truth", type=Path, default=None,
                        help="ground-truth landmarks: a landmark file (points) or a vertex-id table of the scan")
    parser.add_argument("--scan", type=Path, default=None,
                        help="the scan file: report.json's path to it is followed only inside DIR (a shared "
                             "result folder must not pull files from elsewhere), so give it here otherwise")
    parser.add_argument("--heat-max", type=float, default=None, metavar="MM",
                        help="top of the heat-map scale in mm (default: the 95th percentile, rounded up)")
    parser.add_argument("--max-faces", type=int, default=100_000,
                        help="meshes with more triangles are decimated for the page (default 100000)")
    parser.add_argument("--single-file", action="store_true",
                        help="batch: embed every scan's viewer in the index instead of writing one file per scan")
    parser.add_argument("--screenshot", type=Path, default=None, metavar="PNG",
                        help="also take a screenshot of the page in headless Chromium (needs the chromium package)")
    parser.add_argument("--window", type=int, nargs=2, default=(1400, 850), metavar=("W", "H"),
                        help="window size of --screenshot in pixels (default 1400 850)")
    parser.add_argument("--picture", action="store_true",
                        help="also write the static pictures view_stages.png and view_heat.png (next to the HTML)")
    parser.add_argument("--png", dest="picture", action="store_true", help=argparse.SUPPRESS)  # older spelling


def run(args) -> int:
    from bodycorr.viewer import is_batch_dir, is_result_dir, render_pngs, view_batch, view_result

    folder: Path = args.dir
    if not folder.is_dir():
        raise MissingFileError("folder not found", path=folder)
    if args.max_faces < 100:
        raise InputError(f"--max-faces {args.max_faces} is too small", hint="use at least 100")
    if args.heat_max is not None and not args.heat_max > 0:
        raise InputError(f"--heat-max {args.heat_max} must be positive (mm)")
    if args.out is not None:
        from data_schema.result_folder import check_output_file
        check_output_file(args.out)
    if is_batch_dir(folder):
        if args.ground_truth or args.scan:
            raise InputError("--ground-truth and --scan apply to one result folder, not a batch", path=folder,
                             hint="run 'bodycorr view' on the scan's own result folder")
        out = view_batch(folder, args.out, single_file=args.single_file, max_faces=args.max_faces,
                         heat_max_mm=args.heat_max, quiet=args.quiet)
    elif is_result_dir(folder):
        out = view_result(folder, args.out, ground_truth=args.ground_truth, scan=args.scan,
                          max_faces=args.max_faces, heat_max_mm=args.heat_max)
    else:
        raise InputError("neither a result folder (fitted.ply, report.json...) nor a batch folder (manifest.json)",
                         path=folder, hint="give the --out folder of 'bodycorr correspond', 'fit' or 'batch'")
    size_mb = out.stat().st_size / 1e6
    if not args.quiet:
        print(f"wrote {out} ({size_mb:.1f} MB)")
    if args.screenshot:
        from bodycorr.viewer.browser import find_chromium, screenshot

        if find_chromium() is None:
            raise InputError("--screenshot needs Chromium, which is not installed",
                             hint="apt-get install -y --no-install-recommends chromium")
        shot = screenshot(out, args.screenshot, size=tuple(args.window))
        if not args.quiet:
            print(f"wrote {shot}")
    if args.picture:
        pngs = render_pngs(folder, out.parent if not is_batch_dir(folder) else None,
                           ground_truth=args.ground_truth, scan=args.scan, heat_max_mm=args.heat_max)
        if not args.quiet:
            for p in pngs:
                print(f"wrote {p}")
    return 0
