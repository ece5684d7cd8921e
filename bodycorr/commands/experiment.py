"""``bodycorr experiment``: controlled comparisons (``graphs``: the graph presets side by side)."""
from __future__ import annotations

import json
from pathlib import Path

NAME = "experiment"
HELP = "experiments: 'graphs' trains every graph preset on DB_TRAIN and compares them on DB_TEST"
ORDER = 60
DESCRIPTION = """\
'experiment graphs DB_TRAIN DB_TEST' trains one landmark model per graph (the presets paper,
tree, dense, plus any --graph FILE.json) on the same training data and evaluates each on the
same test data; prints and writes (--out) a side-by-side table. DB may be a folder or shared:<set>;
a set can be filtered with '@subject=a,b' (e.g. shared:faust_dev/remeshed_10k@subject=faust3,faust4)
and databases joined with '+'.

Example:
  bodycorr experiment graphs "shared:faust_dev/remeshed_10k@subject=faust0,faust1,faust2+shared:scape" \\
      shared:faust_dev/remeshed_10k@subject=faust3,faust4 --out graphs/
"""


def add_arguments(p):
    p.add_argument("which", choices=["graphs"], help="the experiment")
    p.add_argument("train", metavar="DB_TRAIN")
    p.add_argument("test", metavar="DB_TEST")
    p.add_argument("--graph", action="append", default=[], metavar="G",
                   help="graphs to compare (repeatable; default: paper, tree, dense)")
    p.add_argument("--out", default="experiment_graphs", metavar="DIR")
    p.add_argument("--cache", metavar="DIR", help="folder to cache per-mesh features in")


def run(args) -> int:
    from lmnet import FeatureCache, LandmarkModel

    from ..landmark_eval import evaluate_model, open_database_spec, write_results

    train, test = open_database_spec(args.train), open_database_spec(args.test)
    cache = FeatureCache(args.cache) if args.cache else FeatureCache()
    graphs = args.graph or ["paper", "tree", "dense"]
    results = {}
    for g in graphs:
        model = LandmarkModel(graph=g).fit(train, cache=cache, progress=not args.quiet)
        res = evaluate_model(model, test, cache=cache, progress=not args.quiet)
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


def side_by_side(results: dict, train: str, test: str) -> str:
    from data_schema.landmarks import LANDMARK_NAMES

    names = list(results)
    lines = [f"Trained on `{train}`, tested on `{test}`: mean error per landmark (mm), best of 8 / automatic.", "",
             "| landmark | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
    for lm in LANDMARK_NAMES:
        lines.append(f"| {lm} | " + " | ".join(f"{results[n]['best'][lm]['mean']:.1f} / {results[n]['auto'][lm]['mean']:.1f}"
                                               for n in names) + " |")
    for key, label, fmt in (("best_mean_mm", "all, best of 8 (mm)", "{:.1f}"), ("auto_mean_mm", "all, automatic (mm)", "{:.1f}"),
                            ("auto_is_best_fraction", "automatic is best", "{:.0%}"),
                            ("auto_mirrored_fraction", "automatic mirrored", "{:.0%}"),
                            ("seconds_per_mesh", "s per mesh (inference)", "{:.2f}")):
        lines.append(f"| {label} | " + " | ".join(fmt.format(results[n]["summary"][key]) for n in names) + " |")
    return "\n".join(lines) + "\n"
