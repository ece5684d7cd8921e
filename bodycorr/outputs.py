"""Writing pipeline results: the output folder of ``bodycorr correspond`` (and ``demo``, ``batch``).

The folder is written through :mod:`data_schema.result_folder`: first as ``<out>.tmp-<random>/``
carrying bodycorr's marker, renamed to ``<out>/`` at the end, so a killed run never leaves a
half-written folder that looks finished. An existing ``<out>/`` is replaced only if it is a bodycorr
result and ``overwrite`` is given; a folder bodycorr did not write is never touched.
Contents (lengths in the scan's units and frame): ``fitted.ply``, ``posture.ply``,
``correspondence.npz`` + ``report.json`` (``data_schema.result``), ``landmarks.json`` (the chosen
option's predicted landmarks under ``landmarks``, all options under ``options``), ``fit.png``.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

import fitting
from data_schema.atomic import atomic_path
from data_schema.landmark_io import write_landmarks
from data_schema.landmarks import as_dict
from data_schema.result import write_result
from data_schema.result_folder import read_report, writing

from .evaluation import surface_points

#: fit.png: predicted landmarks green and larger, ground truth red and smaller, so both show where they
#: coincide.
PREDICTED_COLOR, PREDICTED_SIZE = (0.1, 0.7, 0.1), 25
TRUTH_COLOR, TRUTH_SIZE = (0.85, 0.1, 0.1), 18
#: fit.png: scan grey-blue, posture fit skin-toned, shape fit light blue, to tell the three panels apart.
SCAN_COLOR = (0.75, 0.75, 0.8)
POSTURE_COLOR = (0.85, 0.7, 0.55)
SHAPE_COLOR = (0.55, 0.7, 0.85)
#: Decimals of the timings in report.json (milliseconds: finer is noise).
TIMING_DECIMALS = 3


def write_ply(path: Path, vertices, faces) -> None:
    """A PLY mesh written atomically."""
    import trimesh

    with atomic_path(path) as tmp:
        trimesh.Trimesh(np.asarray(vertices, float), np.asarray(faces, np.int64), process=False).export(str(tmp))


def draw_fit(path, scan, landmarks, template_faces, posed, fitted, title: str = "", truth=None) -> Path:
    """Scan with landmarks, posture fit and shape fit side by side (the paper's Figure 4).

    ``truth``: optional ground-truth landmarks, drawn red beside the green predicted ones.
    """
    from .render import MeshLayer, Panel, PointLayer, frame_from_landmarks, render_panels

    up, front = frame_from_landmarks(landmarks)
    pts = [PointLayer(landmarks, color=PREDICTED_COLOR, size=PREDICTED_SIZE)]
    if truth is not None:
        pts.append(PointLayer(truth, color=TRUTH_COLOR, size=TRUTH_SIZE))
    panels = [
        Panel((MeshLayer(scan.vertices, scan.faces, SCAN_COLOR), *pts), title="scan + landmarks",
              up=up, front=front),
        Panel((MeshLayer(posed, template_faces, POSTURE_COLOR), pts[0]), title="posture fit", up=up, front=front),
        Panel((MeshLayer(fitted, template_faces, SHAPE_COLOR),), title="shape fit", up=up, front=front),
    ]
    return render_panels(panels, path, title=title or None)


def write_correspondence(result, out_dir, picture: bool = True, overwrite: bool = False) -> dict:
    """Write a :class:`bodycorr.pipeline.PipelineResult` into ``out_dir``; returns the report dict.

    ``overwrite``: replace an existing bodycorr result in ``out_dir`` (a folder bodycorr did not
    write is refused either way, see :func:`data_schema.result_folder.check_output_folder`).
    """
    out = Path(out_dir)
    with writing(out, "correspond", overwrite=overwrite) as tmp:
        t0 = time.perf_counter()
        scan, template, best = result.scan, result.template, result.best
        corr = fitting.correspondence(best.shape.vertices, template.faces, scan,
                                      meta={"scan": scan.path, "template": template.name})
        write_ply(tmp / "fitted.ply", scan.to_file_units(best.shape.vertices), template.faces)
        write_ply(tmp / "posture.ply", scan.to_file_units(best.posture.vertices), template.faces)
        options = [{"landmarks": as_dict(scan.to_file_units(o.predicted)), "score": float(o.landmark_score),
                    "flip": [int(s) for s in o.flip], "shape_distance": _units(o.shape_distance, scan),
                    "pruned": bool(o.pruned)} for o in result.options]
        on, weights = fitting.reading_points(template.vertices, template.faces, template.joints,
                                             template.landmark_ids)
        from_fit = as_dict(scan.to_file_units(surface_points(best.shape.vertices, template.faces, on, weights)))
        write_landmarks(tmp / "landmarks.json", scan.to_file_units(best.predicted), scan.units,
                        options=options, chosen_option=int(result.chosen), source="bodycorr correspond",
                        from_fit=from_fit)
        report = result.report()
        posture, shape = best.posture, best.shape
        report.update({
            "format": "bodycorr-fit-report", "version": 1, "units": scan.units,
            "energies": {**posture.energies, "shape": shape.energies},
            "active_constraints": list(posture.active_constraints),
            "height_m": float(posture.height), "head_angle_deg": float(posture.head_angle),
            "shape_distance": float(best.shape_distance) / scan.scale,
            "posture_distance": float(best.posture_distance) / scan.scale,
            "params": posture.params,
        })
        if picture:
            draw_fit(tmp / "fit.png", scan, best.predicted, template.faces, posture.vertices, shape.vertices,
                     title=f"{Path(scan.path).name or 'scan'}: option {result.chosen}, shape distance "
                           f"{1000 * best.shape_distance:.1f} mm" + ("  [FLAGGED]" if result.flagged else ""))
        report["timings"]["outputs"] = round(time.perf_counter() - t0, TIMING_DECIMALS)
        report["timings_s"] = report["timings"]
        write_result(tmp, corr, report)
        written = read_report(tmp)  # what readers will get, checked before the folder is published
    return written


def _units(d: float, scan):
    return None if not np.isfinite(d) else float(d) / scan.scale
