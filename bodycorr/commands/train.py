"""``bodycorr train``: train a landmark model on a landmark database."""
from __future__ import annotations

import logging
import time

NAME = "train"
HELP = "train a landmark model (Markov network on canonical forms) on a landmark database"
ORDER = 30
DESCRIPTION = """\
Train the landmark Markov network on a database of meshes with known landmarks: a folder
written by 'bodycorr synth' (with manifest.json) or a shared research set (shared:scape...).
The graph is a preset (paper, tree, dense) or a JSON edge list {"edges": [["head", "r_shoulder"], ...]}.

Example:
  bodycorr train synth_db/ --out my.lmnet.npz --graph paper
"""

log = logging.getLogger(__name__)


def add_arguments(p):
    p.add_argument("database", metavar="DB",
                   help="database folder (manifest.json) or shared:<set>; join with +, filter with @key=v1,v2")
    p.add_argument("--out", required=True, metavar="MODEL", help="model file to write (.npz)")
    p.add_argument("--graph", default="paper", help="paper | tree | dense | FILE.json (default: paper)")
    p.add_argument("--candidates", type=int, default=60, help="candidates per landmark (default 60)")
    p.add_argument("--samples", type=int, default=800, help="geodesic sample points per mesh (default 800)")
    p.add_argument("--train-samples", type=int, metavar="N",
                   help="geodesic sample points per training mesh (default: --samples; 300 is as good and faster)")
    p.add_argument("--cache", metavar="DIR", help="folder to cache per-mesh features in (reused across runs)")


def run(args) -> int:
    from lmnet import FeatureCache, FeatureParams, LandmarkModel

    from ..landmark_eval import open_database_spec

    db = open_database_spec(args.database)
    model = LandmarkModel(graph=args.graph, n_candidates=args.candidates,
                          features=FeatureParams(n_samples=args.samples),
                          train_features=FeatureParams(n_samples=args.train_samples) if args.train_samples else None)
    t = time.perf_counter()
    model.fit(db, cache=FeatureCache(args.cache) if args.cache else None, progress=args.progress)
    model.info_["database"] = str(args.database)
    path = model.save(args.out)
    if not args.quiet:
        print(f"trained on {len(db)} meshes of {args.database} in {time.perf_counter() - t:.0f} s, "
              f"graph {model.graph.name}; wrote {path}")
    return 0
