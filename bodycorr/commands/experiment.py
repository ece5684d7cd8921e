"""``bodycorr experiment``: controlled comparisons (``graphs``: the graph presets side by side;
``training-sets``: the paper's Section 7.1, models trained on shape / posture / both variation)."""
from __future__ import annotations

import json
from pathlib import Path

NAME = "experiment"
HELP = "experiments: graph presets side by side ('graphs'), or what the training set must vary ('training-sets')"
ORDER = 60
DESCRIPTION = """\
'experiment graphs DB_TRAIN DB_TEST' trains one landmark model per graph (the presets paper,
tree, dense, plus any --graph FILE.json) on the same training data and evaluates each on the
same test data; prints and writes (--out) a side-by-side table. DB may be a folder or shared:<set>;
a set can be filtered with '@subject=a,b' (e.g. shared:faust_dev/remeshed_10k@subject=faust3,faust4)
and databases joined with '+'.

'experiment training-sets DB_TEST' is the reference paper's Section 7.1 with our data: it generates
three synthetic training sets with 'bodycorr synth' (--n bodies each, same --seed), varying only the
shape, only the posture, or both; trains one landmark model on each; runs the whole pipeline with
each model on DB_TEST (as 'bodycorr evaluate' does, --limit scans spread over the set); and writes
the figures side by side to DIR/training_sets.md and .json. Each stage is kept under DIR/<variation>/
(db/, model.lmnet.npz, eval/): running again resumes.

Examples:
  bodycorr experiment graphs "shared:faust_dev/remeshed_10k@subject=faust0,faust1,faust2+shared:scape" \\
      shared:faust_dev/remeshed_10k@subject=faust3,faust4 --out graphs/
  bodycorr experiment training-sets shared:faust_dev/remeshed_10k --n 100 --limit 10 --workers 2 --out sets/
"""


def add_arguments(p):
    p.add_argument("which", choices=["graphs", "training-sets"], help="the experiment")
    p.add_argument("dbs", nargs="+", metavar="DB",
                   help="graphs: DB_TRAIN DB_TEST; training-sets: DB_TEST")
    p.add_argument("--graph", action="append", default=[], metavar="G",
                   help="graphs to compare (repeatable; default: paper, tree, dense)")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default experiment_<which>)")
    p.add_argument("--cache", metavar="DIR", help="graphs: folder to cache per-mesh features in")
    p.add_argument("--n", type=int, default=100, help="training-sets: bodies per synthetic set (default 100)")
    p.add_argument("--seed", type=int, default=1, help="training-sets: population seed (default 1)")
    p.add_argument("--limit", type=int, default=None, metavar="K",
                   help="training-sets: evaluate on K scans of DB_TEST, spread over it (default all)")
    p.add_argument("--workers", type=int, default=1, help="training-sets: processes (default 1)")


def run(args) -> int:
    from data_schema.errors import InputError

    want = {"graphs": 2, "training-sets": 1}[args.which]
    if len(args.dbs) != want:
        raise InputError(f"'experiment {args.which}' takes {want} database(s), got {len(args.dbs)}",
                         hint="graphs: DB_TRAIN DB_TEST; training-sets: DB_TEST")
    args.out = args.out or f"experiment_{args.which.replace('-', '_')}"
    if args.which == "training-sets":
        return run_training_sets(args)
    args.train, args.test = args.dbs
    from lmnet import FeatureCache, LandmarkModel

    from ..landmark_eval import evaluate_model, open_database_spec, write_results

    train, test = open_database_spec(args.train), open_database_spec(args.test)
    cache = FeatureCache(args.cache) if args.cache else FeatureCache()
    graphs = args.graph or ["paper", "tree", "dense"]
    results = {}
    for g in graphs:
        model = LandmarkModel(graph=g).fit(train, cache=cache, progress=args.progress)
        res = evaluate_model(model, test, cache=cache, progress=args.progress)
        name = model.graph.name
        results[name] = res
        write_results(res, args.out, stem=f"graph_{Path(name).stem}", title=f"graph {name}")
    md = side_by_side(results, args.train, args.test)
    out = Path(args.out)
    (out / "graphs.md").write_text(md)
    (out / "graphs.json").write_text(json.dumps({k: {"best": v["best"], "auto": v["auto"], "summary": v["summary"]}
                                                 for k, v in results.items()}, indent=1))
    if not args.quiet:
        print(md)
    return 0


def run_training_sets(args) -> int:
    from data_schema.errors import InputError

    from ..experiments import training_sets
    from ..landmark_eval import open_database_spec

    if args.n < 2:
        raise InputError(f"--n {args.n}: a training set needs at least 2 bodies", hint="e.g. --n 100")
    test = open_database_spec(args.dbs[0]).spread(args.limit)
    training_sets(test, args.out, n=args.n, seed=args.seed, workers=max(1, args.workers), progress=args.progress)
    if not args.quiet:
        print((Path(args.out) / "training_sets.md").read_text())
    return 0


def side_by_side(results: dict, train: str, test: str) -> str:
    from data_schema.landmarks import LANDMARK_NAMES

    names = list(results)
    lines = [f"Trained on `{train}`, tested on `{test}`: mean error per landmark (mm), best of 8 / automatic.", "",
             "| landmark | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
    for lm in LANDMARK_NAMES:
        lines.append(f"| {lm} | " + " | ".join(
            f"{results[n]['best'][lm]['mean']:.1f} / {results[n]['auto'][lm]['mean']:.1f}" for n in names) + " |")
    for key, label, fmt in (("best_mean_mm", "all, best of 8 (mm)", "{:.1f}"),
                            ("auto_mean_mm", "all, automatic (mm)", "{:.1f}"),
                            ("auto_is_best_fraction", "automatic is best", "{:.0%}"),
                            ("auto_mirrored_fraction", "automatic mirrored", "{:.0%}"),
                            ("seconds_per_mesh", "s per mesh (inference)", "{:.2f}")):
        lines.append(f"| {label} | " + " | ".join(fmt.format(results[n]["summary"][key]) for n in names) + " |")
    return "\n".join(lines) + "\n"
