"""Evaluation of correspondences the way the field measures them.

Correspondence error of two fitted templates (protocol of ``../shared/data/README.md``): for meshes A
and B that correspond by vertex index, and the template fitted to each (F_A, F_B, one topology), for each
ground-truth vertex i of A take the closest point of F_A's surface (face + barycentric weights), carry it to
F_B with the same face and weights and measure its distance to B's vertex i.

For synthetic scans with a known dense map to the template (``meta["template_map"]``: each scan vertex's
template face and barycentric weights) the error of one fit is direct: the fitted template's point at the
vertex's true (face, weights) against the vertex itself.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations
from pathlib import Path

import numpy as np

from data_schema.atomic import write_json

#: The error levels (m) whose shares of vertices the field reports beside the mean ("under 5 cm",
#: "under 10 cm"); the summary's keys name them.
NEAR_ERROR_M = 0.05
FAR_ERROR_M = 0.10
#: A scan's correspondence error (cm) under this counts as a success (the success definition below).
SUCCESS_ERROR_CM = 5.0
#: Without ground-truth correspondence, a shape distance (mm) under this counts as a success instead.
SUCCESS_SHAPE_DISTANCE_MM = 10.0
#: The automatic choice is the best of the options when its mean landmark error is within this (m) of
#: the best's: the chosen option is read from two places of landmarks.json, so may differ in the last bits.
TIE_TOLERANCE_M = 1e-9
#: Scans listed in the Markdown table of the worst, and worst fit pictures copied beside the report.
WORST_IN_TABLE = 5
WORST_PICTURES = 3
#: The plots: resolution (dots per inch), bins of the histograms, width of a landmark's bar (two per landmark).
PLOT_DPI = 100
HISTOGRAM_BINS = 20
BAR_WIDTH = 0.4


def closest_surface_points(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray):
    """Closest point of a triangle mesh to each query point: ``(face_ids, bary, distance)``."""
    from fitting.correspondence import closest_points_on_mesh

    _, face_ids, bary, distance = closest_points_on_mesh(vertices, faces, points)
    return face_ids, bary, distance


def surface_points(vertices: np.ndarray, faces: np.ndarray, face_ids: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """Points given as (face, barycentric weights) on a mesh with these vertex positions."""
    tri = np.asarray(vertices, float)[np.asarray(faces)[face_ids]]
    return np.einsum("kj,kjd->kd", bary, tri)


def pair_correspondence_error(fit_a: np.ndarray, fit_b: np.ndarray, faces: np.ndarray,
                              gt_a: np.ndarray, gt_b: np.ndarray) -> np.ndarray:
    """Per-vertex correspondence error (same units as the inputs) of one pair, README protocol."""
    face_ids, bary, _ = closest_surface_points(fit_a, faces, gt_a)
    carried = surface_points(fit_b, faces, face_ids, bary)
    return np.linalg.norm(carried - np.asarray(gt_b, float), axis=1)


def map_correspondence_error(fit: np.ndarray, faces: np.ndarray, scan_vertices: np.ndarray,
                             face_ids: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """Per-vertex error of one fit against a known dense map (scan vertex -> template face, bary)."""
    return np.linalg.norm(surface_points(fit, faces, face_ids, bary) - np.asarray(scan_vertices, float), axis=1)


@dataclass(frozen=True)
class ErrorSummary:
    """Mean error in cm and the fractions of vertices under 5 and 10 cm."""

    mean_cm: float
    under_5cm: float
    under_10cm: float
    n: int

    @classmethod
    def of(cls, errors_m: np.ndarray) -> ErrorSummary:
        e = np.asarray(errors_m, float).ravel()
        if e.size == 0:
            return cls(float("nan"), float("nan"), float("nan"), 0)
        return cls(float(100 * e.mean()), float(np.mean(e < NEAR_ERROR_M)), float(np.mean(e < FAR_ERROR_M)),
                   int(e.size))

    def as_dict(self) -> dict:
        return {"mean_cm": self.mean_cm, "under_5cm": self.under_5cm, "under_10cm": self.under_10cm, "n": self.n}


def ground_truth_vertices(mesh_path: str | Path, count: int | None, scale: float) -> np.ndarray:
    """The first ``count`` vertices of a mesh file as read (no repair), in meters."""
    import trimesh

    m = trimesh.load(str(mesh_path), process=False, maintain_order=True)
    v = np.asarray(m.vertices, float)
    return (v if count is None else v[:count]) * scale


def evaluation_pairs(items: list) -> dict[str, list[tuple[int, int]]]:
    """Index pairs of items that correspond by vertex index: inter-subject (same pose, other subject)
    and intra-subject (same subject, other pose). Items are database items with ``meta``."""
    inter, intra = [], []
    for a, b in combinations(range(len(items)), 2):
        ma, mb = items[a].meta, items[b].meta
        if not ma.get("gt_group") or ma.get("gt_group") != mb.get("gt_group"):
            continue
        same_subject = ma.get("subject") == mb.get("subject")
        same_pose = ma.get("pose") == mb.get("pose")
        if same_pose and not same_subject:
            inter.append((a, b))
        elif same_subject and not same_pose:
            intra.append((a, b))
    return {"inter": inter, "intra": intra}


# ---------------------------------------------------------------------------------------------
# Evaluation of pipeline results over a database (``bodycorr evaluate``).

SUCCESS_DEFINITION = (
    "A scan is a success when its chosen landmark option is not mirrored (its predicted landmarks are "
    "closer to the ground-truth landmarks than to their left/right-swapped counterparts, by mean distance) "
    f"AND its correspondence error is under {SUCCESS_ERROR_CM:g} cm: the mean over its ground-truth vertices "
    "of the error "
    "against a known dense map, or, for sets with vertex-index ground truth, the median of its inter-subject "
    "pair errors (intra-subject when the set has one subject; the median, so that one partner's failed fit "
    "does not fail every scan paired with it). Without any ground-truth correspondence, "
    f"the second condition is a shape distance under {SUCCESS_SHAPE_DISTANCE_MM / 10:g} cm."
)


def landmark_errors(predicted_m: np.ndarray, truth_m: np.ndarray) -> np.ndarray:
    """Per-landmark Euclidean errors (meters) of (14, 3) predictions."""
    return np.linalg.norm(np.asarray(predicted_m, float) - np.asarray(truth_m, float), axis=1)


def is_mirrored(predicted_m: np.ndarray, truth_m: np.ndarray) -> bool:
    """True when the prediction is closer to the left/right-swapped ground truth than to the truth."""
    from data_schema.landmarks import MIRROR_PERMUTATION

    direct = landmark_errors(predicted_m, truth_m).mean()
    swapped = landmark_errors(predicted_m, np.asarray(truth_m)[MIRROR_PERMUTATION]).mean()
    return bool(swapped < direct)


def read_result(out_dir: str | Path):
    """(report dict, fitted vertices in meters, chosen landmarks (14,3) m, option landmarks list) of a result."""
    import trimesh

    from data_schema.landmark_io import read_landmarks
    from data_schema.landmarks import as_array
    from data_schema.units import UNIT_SCALE

    from data_schema.result_folder import read_report

    out_dir = Path(out_dir)
    report = read_report(out_dir)
    points, units, doc = read_landmarks(out_dir / "landmarks.json")
    s = UNIT_SCALE[units]
    options = [as_array(o["landmarks"]) * s for o in doc.get("options", [])] or [points * s]
    scan_units = report.get("scan_units", units)
    fitted = np.asarray(trimesh.load(out_dir / "fitted.ply", process=False).vertices, float) * UNIT_SCALE[scan_units]
    return report, fitted, points * s, options


def read_landmarks_from_fit(out_dir: str | Path) -> np.ndarray | None:
    """The landmarks read off the final fit (``landmarks.json`` ``"from_fit"``), meters, or None."""
    from data_schema.landmark_io import read_landmarks
    from data_schema.landmarks import as_array
    from data_schema.units import UNIT_SCALE

    _, units, doc = read_landmarks(Path(out_dir) / "landmarks.json")
    if not isinstance(doc.get("from_fit"), dict):
        return None
    return as_array(doc["from_fit"]) * UNIT_SCALE[units]


def scan_pair_error(pair_errors_cm) -> float:
    """One scan's correspondence error (cm) from the mean errors of the pairs it is in: their median.

    A pair's error is large when either of its two fits is wrong, so the mean over a scan's pairs
    fails a good fit with one failed partner (TOSCA: one mirrored victoria fit put every other victoria
    scan over 5 cm); the median fails a scan only when most of its pairs are wrong, which is when its
    own fit is.
    """
    return float(np.median(np.asarray(pair_errors_cm, float)))


def evaluate_results(db, results: dict, faces: np.ndarray, gt_stride: int = 1, progress: bool = False) -> dict:
    """Metrics of finished pipeline results.

    Parameters
    ----------
    db : a :class:`~data_schema.database.LandmarkDatabase`.
    results : item id -> output folder (items without a result count as failures).
    faces : the template's faces (the fitted meshes' topology).
    gt_stride : use every ``gt_stride``-th ground-truth vertex for pair errors (speed; 1 = all).

    Returns a JSON-ready dict: per item, per landmark (Table 1 for the automatic choice and the best of 8),
    success rate, shape distance mean/std, inter/intra-subject correspondence errors.
    """
    from data_schema.landmarks import LANDMARK_NAMES

    items = list(db)
    per_item, fits, auto_err, best_err, fit_err = [], {}, [], [], []
    iterator = items
    if progress:
        from tqdm import tqdm
        iterator = tqdm(items, desc="metrics", unit="scan", leave=False)
    for it in iterator:
        out = results.get(it.id)
        row = {"id": it.id, "subject": it.meta.get("subject"), "pose": it.meta.get("pose")}
        if out is None or not (Path(out) / "report.json").is_file():
            row.update(status="failed", reason="no result")
            per_item.append(row)
            continue
        report, fitted, chosen_lm, options = read_result(out)
        truth = it.landmarks_m
        e_auto = landmark_errors(chosen_lm, truth)
        e_opts = [landmark_errors(o, truth) for o in options]
        e_best = min(e_opts, key=lambda e: e.mean())
        auto_err.append(e_auto)
        best_err.append(e_best)
        from_fit = read_landmarks_from_fit(out)
        if from_fit is not None:
            fit_err.append(landmark_errors(from_fit, truth))
        row.update(status=report.get("status"), flagged=bool(report.get("flagged")), flags=report.get("flags", []),
                   shape_distance_mm=1000 * float(report["shape_distance_m"]),
                   landmark_error_mm=float(1000 * e_auto.mean()), best_landmark_error_mm=float(1000 * e_best.mean()),
                   auto_is_best=bool(e_auto.mean() <= e_best.mean() + TIE_TOLERANCE_M),
                   mirrored=is_mirrored(chosen_lm, truth),
                   seconds=report.get("timings", {}).get("total"))
        if isinstance(report.get("quality"), dict):
            row["quality"] = report["quality"]
        tmap = it.meta.get("template_map")
        if tmap:
            z = np.load(Path(db.root) / tmap)
            scan = it.load_scan()
            src = scan.source_ids if scan.source_ids is not None else np.arange(scan.n_vertices)
            e = map_correspondence_error(fitted, faces, scan.vertices, z["face"][src], z["bary"][src])
            row["correspondence"] = ErrorSummary.of(e).as_dict()
        fits[it.id] = fitted
        per_item.append(row)

    # Pairwise ground truth (vertex index).
    pairs = evaluation_pairs(items)
    pair_rows = {"inter": [], "intra": []}
    gt_cache: dict[str, np.ndarray] = {}

    def gt(it):
        if it.id not in gt_cache:
            from data_schema.units import UNIT_SCALE
            gt_cache[it.id] = ground_truth_vertices(it.mesh, it.meta.get("gt_count"), UNIT_SCALE[it.units])[::gt_stride]
        return gt_cache[it.id]

    all_pair_errors = {"inter": [], "intra": []}
    per_scan_pair = {}
    for kind in ("inter", "intra"):
        todo = [(a, b) for a, b in pairs[kind] if items[a].id in fits and items[b].id in fits]
        if progress:
            from tqdm import tqdm
            todo = tqdm(todo, desc=f"{kind}-subject pairs", unit="pair", leave=False)
        for a, b in todo:
            A, B = items[a], items[b]
            e = pair_correspondence_error(fits[A.id], fits[B.id], faces, gt(A), gt(B))
            all_pair_errors[kind].append(e)
            s = ErrorSummary.of(e)
            pair_rows[kind].append({"a": A.id, "b": B.id, **s.as_dict()})
            for k in (A.id, B.id):
                per_scan_pair.setdefault((kind, k), []).append(s.mean_cm)
    for row in per_item:
        for kind in ("inter", "intra"):
            v = per_scan_pair.get((kind, row["id"]))
            if v:
                row[f"{kind}_pair_error_cm"] = float(np.mean(v))
                row[f"{kind}_pair_error_median_cm"] = scan_pair_error(v)

    # Success.
    n_done = 0
    for row in per_item:
        if row.get("status") in (None, "failed"):
            row["success"] = False
            continue
        n_done += 1
        if "correspondence" in row:
            err_cm = row["correspondence"]["mean_cm"]
        else:
            err_cm = row.get("inter_pair_error_median_cm", row.get("intra_pair_error_median_cm"))
        ok_corr = (err_cm < SUCCESS_ERROR_CM) if err_cm is not None \
            else (row["shape_distance_mm"] < SUCCESS_SHAPE_DISTANCE_MM)
        row["success"] = bool(ok_corr and not row["mirrored"])

    def table(errs):
        if not errs:
            return {}
        E = 1000 * np.array(errs)
        return {n: {"mean_mm": float(E[:, i].mean()), "std_mm": float(E[:, i].std()), "max_mm": float(E[:, i].max())}
                for i, n in enumerate(LANDMARK_NAMES)}

    done = [r for r in per_item if r.get("status") not in (None, "failed")]
    sd = np.array([r["shape_distance_mm"] for r in done]) if done else np.zeros(0)
    succ = [r for r in done if r["success"]]
    sd_succ = np.array([r["shape_distance_mm"] for r in succ]) if succ else np.zeros(0)
    summary = {
        "database": db.name,
        "n_items": len(items),
        "n_results": n_done,
        "success_definition": SUCCESS_DEFINITION,
        "success_rate": float(len(succ) / len(items)) if items else float("nan"),
        "mirrored_rate": float(np.mean([r["mirrored"] for r in done])) if done else float("nan"),
        "flagged_rate": float(np.mean([r["flagged"] for r in done])) if done else float("nan"),
        "flag_precision": _flag_quality(done),
        "shape_distance_mm": {"mean": float(sd.mean()) if sd.size else None,
                              "std": float(sd.std()) if sd.size else None,
                              "median": float(np.median(sd)) if sd.size else None},
        "shape_distance_mm_successes": {"mean": float(sd_succ.mean()) if sd_succ.size else None,
                                        "std": float(sd_succ.std()) if sd_succ.size else None},
        "landmarks_auto": table(auto_err),
        "landmarks_best_of_8": table(best_err),
        "landmarks_from_fit": table(fit_err),
        "landmarks_from_fit_mean_mm": float(1000 * np.mean(fit_err)) if fit_err else None,
        "landmarks_auto_mean_mm": float(1000 * np.mean(auto_err)) if auto_err else None,
        "landmarks_best_mean_mm": float(1000 * np.mean(best_err)) if best_err else None,
        "auto_is_best_rate": float(np.mean([r["auto_is_best"] for r in done])) if done else None,
        "gt_stride": gt_stride,
    }
    for kind in ("inter", "intra"):
        if all_pair_errors[kind]:
            summary[f"{kind}_subject"] = {**ErrorSummary.of(np.concatenate(all_pair_errors[kind])).as_dict(),
                                          "pairs": len(all_pair_errors[kind])}
    quality = [r["quality"] for r in done if isinstance(r.get("quality"), dict)]
    if quality:
        summary["quality"] = {key: {"mean": float(np.mean([q[key] for q in quality if key in q])),
                                    "max": float(np.max([q[key] for q in quality if key in q]))}
                              for key in QUALITY_KEYS if any(key in q for q in quality)}
    maps = [r["correspondence"]["mean_cm"] for r in done if "correspondence" in r]
    if maps:
        summary["map_error_mean_cm"] = float(np.mean(maps))
    return {"summary": summary, "items": per_item, "pairs": pair_rows}


#: The fit measures of every report (``fitting.fit_quality``) summarised over a database.
QUALITY_KEYS = ("surface_distance_fit_to_scan_m", "surface_distance_fit_to_scan_by_area_m",
                "surface_distance_scan_to_fit_m", "collapsed_faces",
                "flipped_faces", "stretched_edges", "snapped_vertices", "most_on_one_scan_vertex")


def _flag_quality(done: list) -> dict:
    """How well the failure flag predicts failure: precision and recall of 'flagged' for 'not success'."""
    if not done:
        return {}
    flagged = np.array([r["flagged"] for r in done])
    failed = np.array([not r["success"] for r in done])
    tp = int(np.sum(flagged & failed))
    return {"flagged": int(flagged.sum()), "failed": int(failed.sum()), "flagged_and_failed": tp,
            "precision": float(tp / flagged.sum()) if flagged.sum() else None,
            "recall": float(tp / failed.sum()) if failed.sum() else None}


def markdown_report(metrics: dict, title: str = "bodycorr evaluation") -> str:
    """The evaluation as Markdown: summary, Table 1 (auto and best of 8), correspondence errors."""
    s = metrics["summary"]
    lines = [f"# {title}: {s['database']}", "",
             f"- scans: {s['n_items']} ({s['n_results']} with a result)",
             f"- success rate: {100 * s['success_rate']:.1f}%  (definition below)",
             f"- mirrored choices: {100 * s['mirrored_rate']:.1f}%; flagged: {100 * s['flagged_rate']:.1f}%",
             ]
    sd = s["shape_distance_mm"]
    if sd["mean"] is not None:
        lines.append(f"- shape distance: mean {sd['mean']:.2f} mm, std {sd['std']:.2f} mm, "
                     f"median {sd['median']:.2f} mm")
        ss = s["shape_distance_mm_successes"]
        if ss["mean"] is not None:
            lines.append(f"- shape distance over successes: mean {ss['mean']:.2f} mm, std {ss['std']:.2f} mm")
    q = s.get("quality") or {}
    if q:
        def mean(key, scale):
            return f"{scale * q[key]['mean']:.2f}" if key in q else "-"
        lines.append(f"- surface distance fit -> scan {mean('surface_distance_fit_to_scan_m', 1000)} mm "
                     f"(by area {mean('surface_distance_fit_to_scan_by_area_m', 1000)} mm), scan -> fit "
                     f"{mean('surface_distance_scan_to_fit_m', 1000)} mm; collapsed faces "
                     f"{mean('collapsed_faces', 100)}%, flipped {mean('flipped_faces', 100)}%, edges stretched 3 times "
                     f"{mean('stretched_edges', 100)}%, template vertices "
                     f"snapped onto a scan vertex {mean('snapped_vertices', 100)}% (means)")
    for kind in ("inter", "intra"):
        k = s.get(f"{kind}_subject")
        if k:
            lines.append(f"- {kind}-subject correspondence error: {k['mean_cm']:.2f} cm mean, "
                         f"{100 * k['under_5cm']:.1f}% under 5 cm, {100 * k['under_10cm']:.1f}% under 10 cm "
                         f"({k['pairs']} pairs)")
    if "map_error_mean_cm" in s:
        lines.append(f"- correspondence error against the known dense map: {s['map_error_mean_cm']:.2f} cm mean")
    if s.get("landmarks_auto_mean_mm") is not None:
        lines.append(f"- landmark error: automatic choice {s['landmarks_auto_mean_mm']:.1f} mm, best of 8 "
                     f"{s['landmarks_best_mean_mm']:.1f} mm; automatic choice is the best in "
                     f"{100 * s['auto_is_best_rate']:.0f}% of scans")
    fq = s.get("flag_precision") or {}
    if fq:
        lines.append(f"- failure flag: {fq['flagged']} flagged, {fq['failed']} failed, {fq['flagged_and_failed']} both")
    if s.get("landmarks_from_fit_mean_mm") is not None:
        lines.append(f"- landmarks read off the final fit: {s['landmarks_from_fit_mean_mm']:.1f} mm")
    lines += ["", "## Landmark error (mm), the paper's Table 1", "",
              "| landmark | auto mean | auto std | auto max | best-of-8 mean | best-of-8 std | best-of-8 max |",
              "|---|---|---|---|---|---|---|"]
    for name, a in s.get("landmarks_auto", {}).items():
        b = s["landmarks_best_of_8"][name]
        lines.append(f"| {name} | {a['mean_mm']:.1f} | {a['std_mm']:.1f} | {a['max_mm']:.1f} | "
                     f"{b['mean_mm']:.1f} | {b['std_mm']:.1f} | {b['max_mm']:.1f} |")
    if s.get("landmarks_from_fit"):
        lines += ["", "Read off the final fit (`from_fit`: the fitted template's landmark vertices, the elbows and "
                      "knees at their lateral epicondyles, `fitting.reading_points`):", "",
                  "| landmark | mean | std | max |", "|---|---|---|---|"]
        for name, a in s["landmarks_from_fit"].items():
            lines.append(f"| {name} | {a['mean_mm']:.1f} | {a['std_mm']:.1f} | {a['max_mm']:.1f} |")
    lines += ["", "## Success", "", s["success_definition"], ""]
    worst = sorted([r for r in metrics["items"] if "shape_distance_mm" in r],
                   key=lambda r: -r["shape_distance_mm"])[:WORST_IN_TABLE]
    if worst:
        lines += ["## Worst scans by shape distance", "",
                  "| scan | shape distance (mm) | landmark error (mm) | mirrored | flagged | success |",
                  "|---|---|---|---|---|---|"]
        for r in worst:
            lines.append(f"| {r['id']} | {r['shape_distance_mm']:.2f} | {r['landmark_error_mm']:.1f} "
                         f"| {r['mirrored']} | "
                         f"{r['flagged']} | {r['success']} |")
    return "\n".join(lines) + "\n"


def evaluate_database(db, out_root: Path, *, template=None, model=None, units: str = "auto", options=None,
                      workers: int = 1, gt_stride: int = 1, progress: bool = False, picture: bool = True,
                      timeout: float | None = 1800.0) -> dict:
    """Run the pipeline on every item of ``db`` and write the evaluation.

    Scans run through the batch engine (:func:`bodycorr.batch.run_batch`: isolated workers, atomic
    results, resumable), into ``out_root/results/<id>/``; finished ones are kept between runs. Writes
    ``evaluation.json``, ``evaluation.md`` and plots into ``out_root``.
    """
    from data_schema.template import load_template

    from .assets import default_template
    from .batch import BatchInput, JobSpec, run_batch

    out_root = Path(out_root)
    results_dir = out_root / "results"
    results_dir.mkdir(parents=True, exist_ok=True)
    tpl = load_template(template) if isinstance(template, (str, Path)) else (template or default_template())
    inputs = [BatchInput(id=it.id, path=str(it.mesh)) for it in db]
    spec = JobSpec(options={"units": units or "auto", "options": options, "picture": picture},
                   setup_options={"template": str(template) if isinstance(template, (str, Path)) else None,
                                  "model": str(model) if isinstance(model, (str, Path)) else None})
    summary = run_batch(inputs, results_dir, spec, workers=max(1, workers), resume=True, timeout=timeout,
                        progress=progress)
    done, failures = {}, {}
    for entry in summary.entries:
        if entry.get("status") in ("done", "skipped"):
            done[entry["id"]] = results_dir / entry["id"]
        else:
            failures[entry["id"]] = entry.get("reason") or entry.get("status")
    metrics = evaluate_results(db, done, tpl.faces, gt_stride=gt_stride, progress=progress)
    for row in metrics["items"]:
        if row["id"] in failures:
            row["reason"] = failures[row["id"]]
    write_json(out_root / "evaluation.json", metrics)
    plots = write_plots(metrics, out_root, results_dir)
    md = markdown_report(metrics)
    if plots:
        md += "\n## Plots\n\n" + "\n".join(f"![{p.stem}]({p.name})" for p in plots) + "\n"
    (out_root / "evaluation.md").write_text(md)
    return metrics


def write_plots(metrics: dict, out_root: Path, results_dir: Path) -> list[Path]:
    """Histograms of errors, per-landmark bars and the worst cases; returns the PNG paths."""
    import shutil

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from data_schema.landmarks import LANDMARK_NAMES

    s = metrics["summary"]
    paths = []
    if s.get("landmarks_auto"):
        fig, ax = plt.subplots(figsize=(9, 3.5))
        x = np.arange(len(LANDMARK_NAMES))
        ax.bar(x - BAR_WIDTH / 2, [s["landmarks_auto"][n]["mean_mm"] for n in LANDMARK_NAMES], BAR_WIDTH,
               label="automatic choice")
        ax.bar(x + BAR_WIDTH / 2, [s["landmarks_best_of_8"][n]["mean_mm"] for n in LANDMARK_NAMES], BAR_WIDTH,
               label="best of 8")
        ax.set_xticks(x, LANDMARK_NAMES, rotation=45, ha="right")
        ax.set_ylabel("mean error (mm)")
        ax.legend()
        fig.tight_layout()
        p = out_root / "landmark_errors.png"
        fig.savefig(p, dpi=PLOT_DPI)
        plt.close(fig)
        paths.append(p)
    rows = [r for r in metrics["items"] if "shape_distance_mm" in r]
    if rows:
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
        axes[0].hist([r["shape_distance_mm"] for r in rows], bins=HISTOGRAM_BINS)
        axes[0].set_xlabel("shape distance (mm)")
        corr = [r.get("inter_pair_error_cm",
                      r.get("intra_pair_error_cm", (r.get("correspondence") or {}).get("mean_cm"))) for r in rows]
        corr = [c for c in corr if c is not None]
        if corr:
            axes[1].hist(corr, bins=HISTOGRAM_BINS)
            axes[1].set_xlabel("correspondence error per scan (cm)")
        for ax in axes:
            ax.set_ylabel("scans")
        fig.tight_layout()
        p = out_root / "error_histograms.png"
        fig.savefig(p, dpi=PLOT_DPI)
        plt.close(fig)
        paths.append(p)
        for k, r in enumerate(sorted(rows, key=lambda r: -r["shape_distance_mm"])[:WORST_PICTURES]):
            src = results_dir / r["id"] / "fit.png"
            if src.is_file():
                dst = out_root / f"worst_{k + 1}_{r['id']}.png"
                shutil.copyfile(src, dst)
                paths.append(dst)
    return paths
