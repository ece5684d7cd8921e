"""bodycorr correspond: the whole landmark-free pipeline on one scan."""
from __future__ import annotations

from pathlib import Path

from ._options import N_OPTIONS, add_option_argument

NAME = "correspond"
ORDER = 10
HELP = "landmark-free correspondence of one scan: landmarks, 8 options, posture + shape fit, best kept"
DESCRIPTION = """\
Predict the 14 landmarks of SCAN (8 symmetric options), screen every option with a coarse posture fit,
keep the 2 closest, fit their full posture, then the shape-space body of the best one (and of the
runner-up when it is within 10% of it), fit the detailed shape of the closest, and keep it (least
surface distance). The landmarks the model finds to a few millimetres (fingertips, heels, toe tips)
hold the fit in place. Writes to OUT: fitted.ply, posture.ply, correspondence.npz,
report.json (every option, the choice, a confidence, failure flags, fit quality, CPU time per stage),
landmarks.json and fit.png.

Partial scans (holes, a hand or the feet cut off): landmarks at a large rim are reported under
landmarks_missing, the template vertices without data under no_data (drawn blue by bodycorr view); a
missing hand or foot, or no data under more than 2% of the template, flags the result as a partial scan.
--option trim_rims=true fits only where the scan has data (no pull onto rims, missing landmarks left out);
not the default: the remaining surface fitted 0.3-1 cm worse that way on FAUST bodies cut so.
A single view (one depth camera's side of the body) is completed behind it for the landmarks, its
landmarks on the made-up side and its elbows, knees and heels reported missing, and fitted on the seen
side only (34 of 50 FAUST front views within 5 cm, median 3.4 cm, against 1.6 cm from whole scans).

Speed against accuracy (defaults measured best on FAUST; benchmarks/RESULTS.md, "Ten seconds a scan"):
--max-options K fits only the K best-ranked landmark options; --option refit_ratio=1 fits one
posture-and-shape body always, refit_ratio=10 always two (the second checks a close mirrored rival);
--option 'shape={"max_rounds": 6}' stops the dense fit after 6 rounds instead of
10 (about 40% less dense time, +0.03 cm correspondence error on FAUST).

Exit code 0 when the result looks right, 1 when it is flagged as likely wrong (see report.json), 2 on
bad input.

example:
  bodycorr correspond scan.ply --out result
"""


def add_common_arguments(p) -> None:
    """Options shared by correspond, batch, demo and evaluate."""
    p.add_argument("--template", metavar="PATH", help="a *.template.npz (default: the bundled MakeHuman template)")
    p.add_argument("--model", metavar="MODEL", help="a landmark model file (default: the bundled model)")
    p.add_argument("--units", default="auto", help="units of the scan: auto (default, from its extent), m, cm, mm, in")
    p.add_argument("--max-options", type=int, default=N_OPTIONS, metavar="K",
                   help=f"fit at most the K best-ranked of the {N_OPTIONS} landmark options (default {N_OPTIONS})")
    p.add_argument("--no-picture", action="store_true", help="do not render fit.png")


def pipeline_options(args):
    from bodycorr.pipeline import PipelineOptions
    if not 1 <= args.max_options <= N_OPTIONS:
        from data_schema.errors import InputError
        raise InputError(f"--max-options must be 1-{N_OPTIONS}, got {args.max_options}")
    return PipelineOptions(max_options=args.max_options)


def add_arguments(p) -> None:
    from data_schema.scan import SCAN_HELP

    p.add_argument("scan", help=SCAN_HELP)
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder (created; an existing one must be empty, or a bodycorr result with --overwrite)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace OUT if it holds a bodycorr result (a folder bodycorr did not write is never replaced)")
    add_common_arguments(p)
    add_option_argument(p, "a field of bodycorr.pipeline.PipelineOptions (e.g. prune_ratio=2, "
                           'shape={"max_rounds": 6}) or a keyword of correspond_file')


def print_summary(report: dict, out: Path) -> None:
    flags = report.get("flags", [])
    print(f"{report['status']}: shape distance {report['shape_distance_mm']:.2f} mm, option "
          f"{report['chosen_option']} of {len(report['options'])}, confidence {report['confidence']:.2f}, "
          f"{report['timings'].get('total', 0):.1f} s -> {out}")
    for f in flags:
        print(f"  flag: {f}")


def run(args) -> int:
    from bodycorr.pipeline import correspond_file

    from ._options import job_options, parse_options

    out = Path(args.out)
    settings = job_options(args, parse_options(args.option), fixed=("overwrite",))
    report = correspond_file(args.scan, out, template=args.template, model=args.model, progress=args.progress,
                             overwrite=args.overwrite, **settings)
    if not args.quiet:
        print_summary(report, out)
    return 1 if report["flagged"] else 0
