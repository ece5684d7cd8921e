"""Evaluation of landmark prediction: the paper's Table 1 for a model on a landmark database.

For every mesh of the database the model's 8 options are compared with the known landmarks
(Euclidean distance, mm). Reported per landmark: mean, standard deviation and maximum error of
the best of the 8 options (the option with the least mean error, as the paper's Table 1) and of
the automatic choice (the top-ranked option); how often the automatic choice is the best one; and
how often it is the mirror image (left/right swapped: the ground truth with left and right
exchanged fits it better than the ground truth itself).
"""
from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np

from data_schema.atomic import write_text
from data_schema.landmarks import LANDMARK_NAMES, MIRROR_PERMUTATION

log = logging.getLogger(__name__)


def open_database_spec(spec: str):
    """A database from 'A+B' with optional '@key=v1,v2' filters on each part."""
    from data_schema.database import open_database
    from data_schema.errors import InputError

    db = None
    for part in spec.split("+"):
        path, _, filt = part.partition("@")
        d = open_database(path)
        if filt:
            key, eq, values = filt.partition("=")
            if not eq:
                raise InputError(f"bad filter {filt!r} in {spec!r}", hint="write @key=value1,value2")
            wanted = set(values.split(","))
            d = d.subset(lambda it, key=key, wanted=wanted: str(it.meta.get(key)) in wanted, name=f"{d.name}@{filt}")
            if not len(d):
                raise InputError(f"filter {filt!r} keeps no mesh of {path}")
        db = d if db is None else db + d
    return db


def option_errors_mm(options, truth_m: np.ndarray) -> np.ndarray:
    """(n_options, 14) distances in mm between each option's points and the truth."""
    return np.stack([np.linalg.norm(o.points - truth_m, axis=1) * 1000.0 for o in options])


def is_mirrored(points: np.ndarray, truth_m: np.ndarray) -> bool:
    """True if the points fit the left/right-swapped truth better than the truth."""
    straight = np.linalg.norm(points - truth_m, axis=1).mean()
    swapped = np.linalg.norm(points[MIRROR_PERMUTATION] - truth_m, axis=1).mean()
    return bool(swapped < straight)


def evaluate_model(model, database, cache=None, progress: bool = False) -> dict:
    """Evaluate ``model`` (a :class:`lmnet.LandmarkModel`) on every item of ``database``.

    Returns a JSON-ready dict: ``items`` (per mesh: errors of the automatic and best options,
    indices, mirrored flag, time), ``best``/``auto`` tables (per landmark mean/std/max, mm),
    and summary figures.
    """
    from tqdm import tqdm

    rows = []
    for item in tqdm(list(database), desc="evaluating", unit="mesh", disable=not progress):
        t0 = time.perf_counter()
        ft = model.item_features(item, cache)
        scan = item.load_scan()   # the mesh itself, for the tip refinement (lmnet.extremes)
        options = model.predict_features(ft, mesh=(scan.vertices, scan.faces))
        dt = time.perf_counter() - t0
        truth = item.landmarks_m
        err = option_errors_mm(options, truth)
        best = int(np.argmin(err.mean(axis=1)))
        rows.append({"id": item.id, "meta": {k: item.meta.get(k) for k in ("subject", "pose", "dataset")},
                     "auto_errors_mm": err[0].tolist(), "best_errors_mm": err[best].tolist(),
                     "best_index": best, "auto_is_best": best == 0,
                     "auto_mirrored": is_mirrored(options[0].points, truth),
                     "auto_flip": [int(s) for s in options[0].flip], "auto_chirality": options[0].chirality,
                     "auto_landmarks_m": np.asarray(options[0].points, float).round(5).tolist(),
                     "scores": [o.score for o in options], "seconds": dt})
    return summarize(rows, getattr(database, "name", ""), model)


def _table(errors: np.ndarray) -> dict:
    return {name: {"mean": float(errors[:, i].mean()), "std": float(errors[:, i].std()),
                   "max": float(errors[:, i].max())} for i, name in enumerate(LANDMARK_NAMES)}


def summarize(rows: list[dict], name: str = "", model=None) -> dict:
    """Tables and summary figures from per-mesh rows (see :func:`evaluate_model`)."""
    auto = np.array([r["auto_errors_mm"] for r in rows])
    best = np.array([r["best_errors_mm"] for r in rows])
    out = {
        "database": name, "n_meshes": len(rows),
        "model": {"graph": model.graph.name, "info": model.info_} if model is not None else {},
        "best": _table(best), "auto": _table(auto),
        "summary": {
            "best_mean_mm": float(best.mean()), "auto_mean_mm": float(auto.mean()),
            "best_worst_landmark_mean_mm": float(best.mean(axis=0).max()),
            "auto_is_best_fraction": float(np.mean([r["auto_is_best"] for r in rows])),
            "auto_mirrored_fraction": float(np.mean([r["auto_mirrored"] for r in rows])),
            "auto_within_10cm_fraction": float(np.mean(auto < 100.0)),
            "seconds_per_mesh": float(np.mean([r["seconds"] for r in rows])),
        },
        "items": rows,
    }
    return out


def markdown(result: dict, title: str | None = None) -> str:
    """The result as Markdown: the two Table-1 style tables side by side and the summary."""
    s = result["summary"]
    lines = [f"### {title or 'Landmark prediction on ' + result['database']}", "",
             f"{result['n_meshes']} meshes; model graph `{result.get('model', {}).get('graph', '?')}`.", "",
             "| landmark | best-of-8 mean (mm) | std | max | automatic mean (mm) | std | max |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for name in LANDMARK_NAMES:
        b, a = result["best"][name], result["auto"][name]
        lines.append(f"| {name} | {b['mean']:.1f} | {b['std']:.1f} | {b['max']:.1f} | {a['mean']:.1f} | "
                     f"{a['std']:.1f} | {a['max']:.1f} |")
    lines += ["", f"- best of 8: mean {s['best_mean_mm']:.1f} mm over all landmarks, worst landmark mean "
                  f"{s['best_worst_landmark_mean_mm']:.1f} mm",
              f"- automatic choice: mean {s['auto_mean_mm']:.1f} mm; {100 * s['auto_within_10cm_fraction']:.1f}% of "
              f"landmarks within 10 cm",
              f"- automatic choice is the best option on {100 * s['auto_is_best_fraction']:.1f}% of meshes; mirrored "
              f"(left/right swapped) on {100 * s['auto_mirrored_fraction']:.1f}%",
              f"- {s['seconds_per_mesh']:.2f} s per mesh (features + inference, cached features count as 0)", ""]
    return "\n".join(lines)


def write_results(result: dict, out_dir: str | Path, stem: str = "landmark_eval",
                  title: str | None = None) -> list[Path]:
    """Write ``stem.json`` and ``stem.md`` into ``out_dir`` (atomically); returns the paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for suffix, text in ((".json", json.dumps(result, indent=1)), (".md", markdown(result, title))):
        paths.append(write_text(out_dir / f"{stem}{suffix}", text))
    return paths
