"""Train the default landmark model shipped as ``bodycorr/assets/default.lmnet.npz``.

The shipped model must be trained on synthetic data only (``bodycorr synth``): research data
(FAUST, SCAPE, TOSCA) is never shipped, not even as a model. This script refuses databases that
live in, or point into, the shared research data, or whose items say they come from it.

    bodycorr synth --n 250 --out /tmp/synth_db --seed 1
    python tools/train_default_model.py /tmp/synth_db [/tmp/more_synth ...] [--out bodycorr/assets/default.lmnet.npz]

Several synth folders are joined (e.g. two populations made with different seeds).
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

RESEARCH_SETS = {"faust", "scape", "tosca"}


def check_synthetic(db) -> None:
    """Raise SystemExit if any item of ``db`` is (or may be) research data."""
    from data_schema.database import shared_data_root

    try:
        shared = shared_data_root()
    except Exception:  # no shared data on this machine: nothing to confuse it with
        shared = None
    for item in db:
        mesh = Path(item.mesh).resolve()
        if shared is not None and shared in mesh.parents:
            raise SystemExit(f"refusing: {item.id} is a research mesh ({mesh}); the default model is trained "
                             f"on 'bodycorr synth' data only")
        ds = str(item.meta.get("dataset", "")).lower()
        if ds in RESEARCH_SETS or str(item.meta.get("subject", "")).lower().startswith(tuple(RESEARCH_SETS)):
            raise SystemExit(f"refusing: {item.id} says it comes from {ds or item.meta.get('subject')}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("database", nargs="+", help="folder(s) written by 'bodycorr synth'")
    ap.add_argument("--out", default=str(REPO / "bodycorr" / "assets" / "default.lmnet.npz"))
    ap.add_argument("--graph", default="paper")
    ap.add_argument("--train-samples", type=int, default=300,
                    help="sample size for the training meshes (prediction keeps the model default)")
    ap.add_argument("--cache", help="feature cache folder")
    ap.add_argument("--covariance", default="fixed", choices=("fixed", "ledoit_wolf", "oas"),
                    help="covariance estimator of the model's Gaussians")
    ap.add_argument("--limit", type=int, help="train on the first N items only")
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")

    from data_schema.database import open_database
    from lmnet import FeatureCache, FeatureParams, LandmarkModel

    from dataclasses import replace

    db = []      # a list of items: folders made with different seeds reuse the same ids
    synth_info = []
    for folder in args.database:
        d = open_database(folder)
        prefix = f"{Path(folder).name}:" if len(args.database) > 1 else ""
        db += [replace(it, id=prefix + it.id) for it in d]
        manifest = json.loads((Path(folder) / "manifest.json").read_text())
        synth_info.append({"folder": Path(folder).name, **{k: v for k, v in manifest.items() if k != "items"}})
    if args.limit:
        db = db[: args.limit]
    check_synthetic(db)
    t = time.perf_counter()
    model = LandmarkModel(graph=args.graph, train_features=FeatureParams(n_samples=args.train_samples),
                          covariance=args.covariance)
    model.fit(db, cache=FeatureCache(args.cache) if args.cache else None, progress=True)
    model.info_.update({"database": "bodycorr synth", "synth": synth_info[0] if len(synth_info) == 1 else synth_info,
                        "trained_by": "tools/train_default_model.py", "seconds": round(time.perf_counter() - t)})
    path = model.save(args.out)
    print(f"trained on {len(db)} synthetic bodies in {time.perf_counter() - t:.0f} s; wrote {path} "
          f"({path.stat().st_size / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
