"""The landmark ranking's margin: how far below the best-scored option the option with the truest
landmarks lies (the evidence behind ``bodycorr.pipeline.SCORE_MARGIN``).

For every mesh of the given shared sets the shipped model's 8 options are predicted; the option whose
landmarks lie nearest the set's true landmarks (mean distance) is the one the fit must not lose. Reported
per set: the largest gap (best score minus the truest option's score) and, for each margin, how many
options on average (and at the fewest) lie within it of the best score, i.e. would be posture-fitted.

    OMP_NUM_THREADS=1 python benchmarks/bench_option_scores.py [--sets scape,tosca,faust_dev/remeshed_10k]
        [--margins 200,250,300,400] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import os

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")


def option_rows(spec: str, model) -> list[dict]:
    """Per mesh of the shared set ``spec``: the options' scores and mean landmark errors (mm)."""
    from bodycorr.landmark_eval import open_database_spec, option_errors_mm

    rows = []
    for item in open_database_spec(f"shared:{spec}"):
        options = list(model.predict(item.load_scan()))
        errors = option_errors_mm(options, item.landmarks_m).mean(axis=1)
        rows.append({"id": item.id, "scores": [float(o.score) for o in options],
                     "errors_mm": errors.round(1).tolist()})
        print(json.dumps(rows[-1]), flush=True)
    return rows


def summary(rows: list[dict], margins: list[float]) -> dict:
    gaps = []
    for r in rows:
        truest = int(np.argmin(r["errors_mm"]))
        gaps.append((max(r["scores"]) - r["scores"][truest], r["id"]))
    kept = {m: [sum(s >= max(r["scores"]) - m for s in r["scores"]) for r in rows] for m in margins}
    worst = max(gaps)
    return {"meshes": len(rows), "largest_gap": round(worst[0], 1), "largest_gap_mesh": worst[1],
            "fitted_options": {str(m): {"mean": round(float(np.mean(k)), 2), "fewest": int(min(k))}
                               for m, k in kept.items()}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", default="scape,tosca,faust_dev/remeshed_10k")
    ap.add_argument("--margins", default="200,250,300,400")
    ap.add_argument("--json")
    args = ap.parse_args()

    from bodycorr.model_assets import default_model

    model = default_model()
    margins = [float(m) for m in args.margins.split(",")]
    out = {}
    for spec in args.sets.split(","):
        out[spec] = summary(option_rows(spec, model), margins)
        print(spec, json.dumps(out[spec]), flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
