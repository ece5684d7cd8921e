"""bodycorr evaluate: the whole pipeline over a database, measured like the paper and the field."""
from __future__ import annotations

from pathlib import Path

NAME = "evaluate"
ORDER = 40
HELP = ("run the pipeline over a landmark database and report success, shape distance, landmark and "
        "correspondence errors")
DESCRIPTION = """\
Run 'correspond' on every scan of DB (a folder with manifest.json, or shared:<set> for the research sets,
e.g. shared:faust_dev/remeshed_10k), then measure: the paper's Table 1 (per-landmark mean, std, max error
in mm, for the automatic choice and for the best of the 8 options), the success rate (defined precisely
in the report), the mean and standard deviation of the shape distance, and, where the database has
ground-truth correspondence, the inter- and intra-subject correspondence errors (mean cm, fraction under
5 and 10 cm). Writes REPORT_DIR/evaluation.json, evaluation.md, plots (*.png) and each scan's result
under REPORT_DIR/results/<id>/. Finished scans are kept: running again resumes.

example:
  bodycorr evaluate shared:faust_dev/remeshed_10k --out eval_faust --workers 2
"""


def add_arguments(p) -> None:
    from .correspond import add_common_arguments

    p.add_argument("db", help="a database folder (manifest.json) or shared:<set>")
    p.add_argument("--out", required=True, metavar="REPORT_DIR", help="report folder (results are kept here)")
    p.add_argument("--limit", type=int, metavar="N",
                   help="only the first N items (every k-th so subjects and poses stay mixed)")
    p.add_argument("--workers", type=int, default=1, help="scans fitted in parallel (processes; default 1)")
    p.add_argument("--gt-stride", type=int, default=1, metavar="K",
                   help="use every K-th ground-truth vertex for pair errors (default 1: all)")
    add_common_arguments(p)
    from ._options import add_option_argument

    add_option_argument(p, "a field of bodycorr.pipeline.PipelineOptions for every scan (e.g. tip_gamma=3, "
                           'shape={"max_rounds": 6})')


def pipeline_settings(args):
    """The :class:`bodycorr.pipeline.PipelineOptions` of ``--max-options`` and the ``--option`` pairs
    (only its fields: the other keywords of ``correspond`` are the evaluation's own arguments)."""
    import dataclasses

    from bodycorr.pipeline import PipelineOptions
    from data_schema.errors import InputError

    from ._options import job_options, parse_options

    extra = parse_options(getattr(args, "option", []))
    fields = {f.name for f in dataclasses.fields(PipelineOptions)}
    other = sorted(set(extra) - fields)
    if other:
        raise InputError(f"--option {other[0]}: not a setting of the pipeline (evaluate takes the fields of "
                         "PipelineOptions)", hint="one of: " + ", ".join(sorted(fields)))
    return job_options(args, extra)["options"]


def run(args) -> int:
    from bodycorr.evaluation import evaluate_database
    from data_schema.database import open_database

    options = pipeline_settings(args)  # checked before any work
    db = open_database(args.db).spread(args.limit)
    metrics = evaluate_database(db, Path(args.out), template=args.template, model=args.model, units=args.units,
                                options=options, workers=args.workers, gt_stride=args.gt_stride,
                                progress=args.progress, picture=not args.no_picture)
    s = metrics["summary"]
    if not args.quiet:
        print((Path(args.out) / "evaluation.md").read_text())
    return 0 if s["n_results"] == s["n_items"] else 1
