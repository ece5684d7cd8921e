"""bodycorr demo: the whole pipeline on a bundled, generated (CC0) scan."""
from __future__ import annotations

from pathlib import Path

NAME = "demo"
ORDER = 1
HELP = "run the whole pipeline on a bundled synthetic scan with the default template and model"
DESCRIPTION = """\
Runs 'bodycorr correspond' on a scan that ships with bodycorr (a synthetic body generated from
MakeHuman's CC0 assets, in a non-standard posture and with its own mesh connectivity), with the default
template and landmark model, and writes every output and picture to OUT (default: bodycorr-demo/).
Also writes OUT/scan.ply (the input) and, because the demo scan's true correspondence is known, reports
the correspondence error against it.

example:
  bodycorr demo --out demo
"""


def add_arguments(p) -> None:
    p.add_argument("--out", default="bodycorr-demo", metavar="DIR", help="output folder (default bodycorr-demo)")


def run(args) -> int:
    import shutil

    import numpy as np

    from bodycorr.assets import demo_scan_paths
    from bodycorr.commands.correspond import print_summary
    from bodycorr.pipeline import correspond_file
    from data_schema.atomic import write_json

    out = Path(args.out)
    scan_path, truth_path = demo_scan_paths()
    # Re-running the demo replaces its own earlier result (never a folder bodycorr did not write).
    report = correspond_file(scan_path, out, progress=args.progress, overwrite=True)
    shutil.copyfile(scan_path, out / "scan.ply")
    if truth_path is not None:
        from bodycorr.assets import default_template
        from bodycorr.evaluation import ErrorSummary, map_correspondence_error, read_result
        from data_schema import load_scan

        scan = load_scan(scan_path)
        _, fitted, _, _ = read_result(out)
        z = np.load(truth_path)
        src = scan.source_ids
        e = map_correspondence_error(fitted, default_template().faces, scan.vertices, z["face"][src], z["bary"][src])
        summary = ErrorSummary.of(e).as_dict()
        report["demo_truth"] = {"correspondence_error": summary}
        write_json(out / "report.json", report)
        if not args.quiet:
            print(f"correspondence error against the demo scan's known truth: {summary['mean_cm']:.2f} cm mean, "
                  f"{100 * summary['under_5cm']:.0f}% under 5 cm")
    if not args.quiet:
        print_summary(report, out)
        print(f"pictures: {out / 'fit.png'}; open the interactive view with: bodycorr view {out}")
    return 1 if report["flagged"] else 0
