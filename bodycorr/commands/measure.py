"""``bodycorr measure``: body measurements of a fitted scan, in the template's rest posture."""
from __future__ import annotations

import json
import logging
import sys
from pathlib import Path

from ._outputs import check_target

NAME = "measure"
HELP = "body measurements (girths, lengths) of a correspond / fit / batch result, from any posture"
ORDER = 45
DESCRIPTION = """\
Measure a fitted body as a tape measure would on a person standing still: the fit (a 'correspond'
or 'fit' result folder) is put back into the template's rest posture by inverting its skinning,
and measured there, so the same person measures the same in every posture. Circumferences are the
convex-hull perimeters of planar cuts; lengths are between landmarks and joints. Names follow
ISO 8559-1 / ISO 7250: stature, head/neck/chest/waist/hip circumference, thigh/calf/upper-arm
circumference left and right, shoulder breadth, arm length left and right, inseam, crotch height.

RESULT may be one result folder (writes a JSON document {"format": "bodycorr-measurements", ...,
"units": "m", "posture": "rest", "measurements": {...}}) or a batch folder (one CSV table for all
its scans). Without --out the JSON / CSV goes to stdout. Nothing is written into RESULT.

--definitions FILE.json adds measurements or changes the shipped ones (format in docs/formats.md;
a name mapped to null drops it). --png FILE.png draws where each measurement was taken.

examples:
  bodycorr measure result/ --out result.measurements.json --png result.measurements.png
  bodycorr measure batch_out/ --out measurements.csv
"""

log = logging.getLogger(__name__)


def add_arguments(p):
    p.add_argument("result", metavar="RESULT_DIR", help="a 'correspond' / 'fit' result folder, or a 'batch' folder")
    p.add_argument("--out", metavar="FILE", help="write the JSON (one result) or CSV (batch) here instead of stdout")
    p.add_argument("--definitions", metavar="FILE.json",
                   help="measurement definitions merged over the shipped ones (docs/formats.md)")
    p.add_argument("--png", metavar="FILE.png", help="draw where each measurement was taken (one result only)")
    p.add_argument("--template", metavar="PATH",
                   help="the template the fit was made with, if not the default one (*.template.npz)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace --out / --png if bodycorr wrote them (other files are never replaced)")


def _is_our_png(path: Path) -> bool:
    from ..measurements.picture import is_picture_file

    return is_picture_file(path)


def run(args) -> int:
    from data_schema.atomic import write_text
    from data_schema.errors import InputError
    from data_schema.measurements import is_measurements_file, read_definitions, write_measurements

    from ..measurements import measure
    from ..measurements.table import is_batch_folder, is_table_file, measure_batch, table_text

    result = Path(args.result)
    if not result.is_dir():
        raise InputError("is not a folder" if result.exists() else "folder not found", path=result,
                         hint="give a folder written by 'bodycorr correspond', 'fit' or 'batch'")
    batch = is_batch_folder(result)
    if batch and args.png:
        raise InputError("--png draws one result; give one scan's result folder (e.g. BATCH/<id>/)")
    out = None
    if args.out:
        out = check_target(args.out, "--out", args.overwrite, is_table_file if batch else is_measurements_file)
    png = check_target(args.png, "--png", args.overwrite, _is_our_png) if args.png else None
    definitions = read_definitions(args.definitions) if args.definitions else None  # checked before any work

    if batch:
        names, rows = measure_batch(result, definitions_file=definitions, template=args.template,
                                    progress=not args.quiet)
        text = table_text(names, rows)
        if out is None:
            sys.stdout.write(text)
        else:
            write_text(out, text)
            log.info("wrote %s (%d scans)", out, len(rows))
        return 0

    doc, body, taken = measure(result, definitions_file=definitions, template=args.template, return_body=True)
    if out is None:
        sys.stdout.write(json.dumps(doc, indent=1) + "\n")
    else:
        write_measurements(out, doc)
        log.info("wrote %s", out)
    if png is not None:
        from ..measurements.picture import draw_measurements

        draw_measurements(png, body, taken, title=f"{result.name}: measured in the rest posture")
        log.info("wrote %s", png)
    for name, note in doc.get("notes", {}).items():
        log.warning("%s: %s", name, note)
    return 0
