"""The reference paper's Section 7.1 experiment with our own data: what the training set must vary.

The paper trained its landmark model on three sets (shape variation only, posture variation only,
both) and compared the correspondences they lead to. :func:`training_sets` does the same with
``bodycorr synth`` populations: for each variation it generates ``n`` bodies with the same seed,
trains a landmark model on them (same graph and parameters), runs the whole pipeline with that
model on the same test database (:func:`bodycorr.evaluation.evaluate_database`) and collects the
figures side by side. Every stage is kept on disk under ``out/<variation>/`` (``db/``,
``model.lmnet.npz``, ``eval/``), so an interrupted run resumes where it stopped.
"""
from __future__ import annotations

import json
import logging
import time
from pathlib import Path

from data_schema.atomic import write_text
from data_schema.landmarks import LANDMARK_NAMES

log = logging.getLogger(__name__)

VARIATIONS = ("shape", "posture", "both")


def _synth_done(folder: Path, n: int) -> bool:
    m = folder / "manifest.json"
    if not m.exists():
        return False
    try:
        return len(json.loads(m.read_text()).get("items", [])) == n
    except (OSError, ValueError):
        return False


def training_sets(test_db, out: str | Path, *, n: int = 100, seed: int = 1, variations=VARIATIONS,
                  graph: str = "paper", train_samples: int = 300, workers: int = 1, options=None,
                  picture: bool = True, progress: bool = True) -> dict:
    """Train one model per synthetic ``variation`` and evaluate each on ``test_db``.

    Parameters
    ----------
    test_db : a :class:`data_schema.database.LandmarkDatabase` (e.g. a subset of FAUST).
    out : folder; ``out/<variation>/{db,model.lmnet.npz,eval}`` and ``out/training_sets.{json,md}``.
    n, seed : bodies per training set and the population seed (the same for every variation).
    graph, train_samples : landmark model graph and geodesic samples per training mesh.
    workers : processes for generating and for evaluating.
    options : :class:`bodycorr.pipeline.PipelineOptions` for the evaluation (default: the defaults).
    picture : render each evaluated scan's fit.png.

    Returns
    -------
    dict ``{variation: {"summary": evaluation summary, "train_seconds", "synth_seconds", "n"}}``.
    """
    from data_schema.database import open_database
    from lmnet import FeatureParams, LandmarkModel

    from .evaluation import evaluate_database
    from .synth import synthesize

    out = Path(out)
    results = {}
    for v in variations:
        base = out / v
        dbdir, model_path, eval_dir = base / "db", base / "model.lmnet.npz", base / "eval"
        t0 = time.perf_counter()
        if not _synth_done(dbdir, n):
            log.info("%s: generating %d bodies (seed %d)", v, n, seed)
            synthesize(n, dbdir, seed=seed, variation=v, workers=workers, progress=progress)
        t1 = time.perf_counter()
        if not model_path.exists():
            log.info("%s: training the landmark model", v)
            model = LandmarkModel(graph=graph, train_features=FeatureParams(n_samples=train_samples))
            model.fit(open_database(dbdir), progress=progress)
            model.info_.update({"database": f"bodycorr synth --n {n} --seed {seed} --variation {v}"})
            model.save(model_path)
        t2 = time.perf_counter()
        log.info("%s: evaluating on %d scans", v, len(test_db))
        metrics = evaluate_database(test_db, eval_dir, model=model_path, options=options, workers=workers,
                                    picture=picture, progress=progress)
        results[v] = {"summary": metrics["summary"], "n": n, "seed": seed,
                      "synth_seconds": round(t1 - t0, 1), "train_seconds": round(t2 - t1, 1)}
    out.mkdir(parents=True, exist_ok=True)
    doc = {"experiment": "training-sets", "n": n, "seed": seed, "graph": graph,
           "test": getattr(test_db, "name", None), "results": results}
    write_text(out / "training_sets.json", json.dumps(doc, indent=1, default=float))
    write_text(out / "training_sets.md", training_sets_markdown(results, test=str(doc["test"]), n=n, seed=seed))
    return results


def _f(x, fmt):
    return "-" if x is None else fmt.format(x)


def training_sets_markdown(results: dict, *, test: str, n: int, seed: int) -> str:
    """The side-by-side table of :func:`training_sets`."""
    names = list(results)
    s = {k: results[k]["summary"] for k in names}
    head = "| | " + " | ".join(f"{k}" for k in names) + " |"
    lines = [f"Landmark models trained on `bodycorr synth --n {n} --seed {seed} --variation V`, each used by the "
             f"whole pipeline on `{test}` ({s[names[0]]['n_items']} scans).", "",
             head, "|---|" + "---:|" * len(names)]

    def row(label, fn):
        lines.append(f"| {label} | " + " | ".join(fn(s[k]) for k in names) + " |")

    row("success rate", lambda d: _f(d.get("success_rate"), "{:.0%}"))
    row("shape distance mm (mean / std)",
        lambda d: f"{d['shape_distance_mm']['mean']:.2f} / {d['shape_distance_mm']['std']:.2f}")
    row("inter-subject error cm (<5 cm)", lambda d: "-" if not d.get("inter_subject") else
        f"{d['inter_subject']['mean_cm']:.2f} ({d['inter_subject']['under_5cm']:.0%})")
    row("intra-subject error cm (<5 cm)", lambda d: "-" if not d.get("intra_subject") else
        f"{d['intra_subject']['mean_cm']:.2f} ({d['intra_subject']['under_5cm']:.0%})")
    row("landmarks, automatic mm", lambda d: _f(d.get("landmarks_auto_mean_mm"), "{:.1f}"))
    row("landmarks, best of 8 mm", lambda d: _f(d.get("landmarks_best_mean_mm"), "{:.1f}"))
    row("automatic mirrored", lambda d: _f(d.get("mirrored_rate"), "{:.0%}"))
    row("flagged", lambda d: _f(d.get("flagged_rate"), "{:.0%}"))
    lines += ["", "Per landmark, automatic choice (mean mm):", "",
              "| landmark | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
    for lm in LANDMARK_NAMES:
        lines.append(f"| {lm} | " + " | ".join(
            _f((s[k].get("landmarks_auto") or {}).get(lm, {}).get("mean_mm"), "{:.1f}") for k in names) + " |")
    lines += ["", " | ".join(
        f"{k}: synth {results[k]['synth_seconds']:.0f} s, training {results[k]['train_seconds']:.0f} s" for k in names)]
    return "\n".join(lines) + "\n"


__all__ = ["VARIATIONS", "training_sets", "training_sets_markdown"]
