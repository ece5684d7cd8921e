"""``bodycorr evaluate-landmarks``: the paper's Table 1 for a model on a database."""
from __future__ import annotations

NAME = "evaluate-landmarks"
HELP = "landmark errors (mean/std/max per landmark, best of 8 and automatic) on a database"
ORDER = 40
DESCRIPTION = """\
Predict the landmarks of every mesh of a database with known landmarks and compare: per landmark
mean, standard deviation and maximum error (mm) for the best of the 8 options and for the
automatic choice, how often the automatic choice is the best, and how often it is mirrored.
Writes landmark_eval.json and landmark_eval.md into --out.

Example:
  bodycorr evaluate-landmarks shared:faust_dev/remeshed_10k --out eval/
"""


def add_arguments(p):
    p.add_argument("database", metavar="DB",
                   help="database folder (manifest.json) or shared:<set>; join with +, filter with @key=v1,v2")
    p.add_argument("--model", metavar="MODEL", help="landmark model (default: the shipped model)")
    p.add_argument("--out", default="landmark_eval", metavar="DIR", help="output folder (default landmark_eval/)")
    p.add_argument("--cache", metavar="DIR", help="folder to cache per-mesh features in")


def run(args) -> int:
    from lmnet import FeatureCache

    from ..landmark_eval import evaluate_model, markdown, write_results
    from ..model_assets import load_model

    model = load_model(args.model)
    from ..landmark_eval import open_database_spec

    db = open_database_spec(args.database)
    result = evaluate_model(model, db, cache=FeatureCache(args.cache) if args.cache else None,
                            progress=args.progress)
    result["model"]["path"] = str(args.model or "default")
    paths = write_results(result, args.out, title=f"Landmark prediction on {args.database}")
    if not args.quiet:
        print(markdown(result, f"Landmark prediction on {args.database}"))
        print("wrote " + ", ".join(str(p) for p in paths))
    return 0
