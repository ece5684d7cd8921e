"""Turn a :class:`~bodycorr.viewer.reader.ResultData` into the JSON scene the page's JavaScript draws.

Geometry is sent as base64 strings of little-endian float32 positions and uint32 triangle indices
(compact, and decoded in the browser with one ``atob`` and a typed-array view). Before sending, all
points are moved into a *viewer frame*: centred on the scan and rotated so that the subject's up is
+y and their front faces +z (the camera starts in front of them). Meshes with more than
``max_faces`` triangles are decimated for the page (:func:`bodycorr.render.decimate_for_drawing`:
pymeshlab's vertex clustering, each new vertex a cluster's representative, colours taken from the
nearest original vertex) so that a million-vertex scan still gives a page of a few megabytes.

The heat map is the distance from each (displayed) scan vertex to the closest point of the fitted
surface of each stage (point-to-triangle, not only vertex-to-vertex; pymeshlab), in millimetres; the
colour map itself is applied in the browser so the scale can be changed there. ``no_data`` (one byte
per shown fit vertex) marks the fitted vertices that had no scan surface under them (a partial scan:
``report.json`` ``no_data``), drawn in their own colour on the fit.
"""
from __future__ import annotations

import base64
import logging
import math

import numpy as np

from .reader import Mesh, ResultData

log = logging.getLogger(__name__)

#: Triangles above which a mesh is decimated for the page.
DEFAULT_MAX_FACES = 100_000
#: Colour map of the heat map (matplotlib's name) and the number of samples sent to the page.
HEAT_COLORMAP = "turbo"
_LUT_SIZE = 64

#: Report keys shown first in the side panel, when present (anything else follows in file order).
PRIORITY_KEYS = ("status", "flagged", "flags", "failure", "confidence", "shape_distance_mm", "shape_distance_m",
                 "shape_distance", "posture_distance_m", "posture_distance", "chosen_option", "choice",
                 "height_m", "height", "active_constraints", "timings", "timings_s", "scan", "units", "scan_units")


def b64(array: np.ndarray, dtype: str) -> str:
    """Base64 of the array's bytes as little-endian ``dtype`` ('<f4' or '<u4')."""
    return base64.b64encode(np.ascontiguousarray(array, dtype=dtype).tobytes()).decode("ascii")


def colormap_lut(name: str = HEAT_COLORMAP, n: int = _LUT_SIZE) -> list:
    """``n`` RGB samples (0-1, 3 decimals) of a matplotlib colour map, for the page and its legend."""
    from matplotlib import colormaps

    rgb = colormaps[name](np.linspace(0.0, 1.0, n))[:, :3]
    return np.round(rgb, 3).tolist()


def nice_ceiling(x: float) -> float:
    """The smallest of 1, 2, 2.5, 5 x 10^k not below ``x`` (a round legend maximum)."""
    if not np.isfinite(x) or x <= 0:
        return 1.0
    e = 10 ** math.floor(math.log10(x))
    for m in (1, 2, 2.5, 5, 10):
        if m * e >= x * (1 - 1e-9):
            return float(m * e)
    return float(10 * e)


def frame_landmarks(result: ResultData) -> np.ndarray | None:
    """Landmarks that give the subject's up and front: predicted, else ground truth, else the default
    template's landmark vertices on the fit (when the fit has the template's topology)."""
    if result.landmarks is not None:
        return result.landmarks
    if result.ground_truth is not None:
        return result.ground_truth
    fit = result.stages.get("shape") or next(iter(result.stages.values()), None)
    if fit is None:
        return None
    try:
        from bodycorr.assets import default_template

        t = default_template()
    except Exception:  # no shipped template: no landmarks to use
        return None
    if len(t.vertices) == len(fit.vertices) and len(t.faces) == len(fit.faces):
        return fit.vertices[t.landmark_ids]
    return None


def viewer_frame(result: ResultData) -> tuple[np.ndarray, np.ndarray]:
    """(centre (3,), rotation (3, 3) rows right/up/front) that put the subject upright, facing +z.

    Up and front come from :func:`frame_landmarks` (head - crotch, and ``front_direction``); without
    them, up is the longest principal axis of the body and front the shortest (their signs cannot be
    known then: the user can orbit).
    """
    from bodycorr.render import camera_basis, frame_from_landmarks

    base = result.scan or result.stages.get("shape") or next(iter(result.stages.values()))
    v = base.vertices
    centre = (v.min(axis=0) + v.max(axis=0)) / 2
    lm = frame_landmarks(result)
    if lm is not None:
        up, front = frame_from_landmarks(lm)
    else:
        w, vec = np.linalg.eigh(np.cov((v - v.mean(axis=0)).T))
        up, front = vec[:, 2], vec[:, 0]
        if abs(up[1]) > 0.5 and up[1] < 0:  # prefer +y up when the body is roughly along y
            up = -up
    return centre, camera_basis("front", up, front)


def _to_frame(points: np.ndarray, centre: np.ndarray, rot: np.ndarray) -> np.ndarray:
    return (np.asarray(points, dtype=float) - centre) @ rot.T


def _decimate(mesh: Mesh, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    if len(mesh.faces) <= max_faces:
        return mesh.vertices, mesh.faces
    from bodycorr.render import decimate_for_drawing

    v, f, _ = decimate_for_drawing(mesh.vertices, mesh.faces, max_faces)
    log.info("decimated %s from %d to %d triangles for the page", mesh.path or "mesh", len(mesh.faces), len(f))
    return v, f


def surface_distance(points: np.ndarray, mesh: Mesh, faces: np.ndarray | None = None) -> np.ndarray:
    """Distance from each point to the closest point of ``mesh``'s surface (point-to-triangle).

    pymeshlab's per-vertex distance filter (a uniform grid over the reference triangles): it agrees
    with ``trimesh.proximity.closest_point`` to 0.03 mm on a FAUST body and stays fast when the points
    are far from the surface (a poor posture fit), where trimesh's box search took 25 s for 10k points.
    ``faces`` (of the points) is optional: the filter wants a mesh, a point set works as well.
    """
    import pymeshlab

    p = np.asarray(points, dtype=float)
    ref_v = np.asarray(mesh.vertices, dtype=float)
    reach = 4.0 * float(np.linalg.norm(np.ptp(np.vstack([p, ref_v]), axis=0))) + 1.0
    ms = pymeshlab.MeshSet()
    f = np.zeros((0, 3), np.int32) if faces is None else np.asarray(faces, np.int32)
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=p, face_matrix=f))
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=ref_v, face_matrix=np.asarray(mesh.faces, np.int32)))
    ms.compute_scalar_by_distance_from_another_mesh_per_vertex(measuremesh=0, refmesh=1, signeddist=False,
                                                              maxdist=pymeshlab.PureValue(reach))
    d = np.asarray(ms.mesh(0).vertex_scalar_array(), dtype=float)
    if len(d) != len(p):
        raise RuntimeError(f"pymeshlab returned {len(d)} distances for {len(p)} points")
    return np.abs(d)


def template_colors(rest: np.ndarray) -> np.ndarray:
    """(n, 3) colours in [0, 1] that tell the template's parts apart: x, y, z of the rest shape as red,
    green, blue (so left and right differ), darkened in alternate bands of height (so that sliding
    along the body shows)."""
    rest = np.asarray(rest, dtype=float)
    lo, hi = rest.min(axis=0), rest.max(axis=0)
    t = (rest - lo) / np.maximum(hi - lo, 1e-12)
    rgb = 0.12 + 0.88 * t
    bands = (np.floor(t[:, 1] * 24) % 2) == 1
    rgb[bands] *= 0.72
    return rgb


def correspondence_colors(result: ResultData, scan_vertices: np.ndarray | None) -> dict | None:
    """Template colours on the fit, and carried to the (displayed) scan vertices through the correspondence.

    The fit's colours come from the default template's rest shape when the fit has its vertex count
    (else from the fit itself). Each scan vertex takes the colour of its point on the fitted template
    (``scan_to_template_face`` / ``bary`` of correspondence.npz, or the nearest fitted vertex).
    """
    from scipy.spatial import cKDTree

    fit = result.stages.get("shape")
    if fit is None:
        return None
    rest = fit.vertices
    try:
        from bodycorr.assets import default_template

        t = default_template()
        if len(t.vertices) == len(fit.vertices) and len(t.faces) == len(fit.faces):
            rest = t.vertices
    except Exception as e:  # no shipped template: colour by the fit itself
        log.debug("default template not used for colours (%s)", e)
    fit_rgb = template_colors(rest)
    out = {"fit": fit_rgb}
    if scan_vertices is not None and result.scan is not None:
        corr = result.correspondence
        full = result.scan.vertices
        if corr is not None and len(corr["scan_to_template_face"]) == len(full) \
                and corr["scan_to_template_face"].max() < len(fit.faces):
            tri = fit.faces[corr["scan_to_template_face"]]                     # (k, 3)
            rgb_full = np.einsum("kj,kjc->kc", corr["scan_to_template_bary"], fit_rgb[tri])
            if len(scan_vertices) == len(full):
                rgb = rgb_full
            else:  # the scan was decimated for the page: each shown vertex takes its nearest original one
                rgb = rgb_full[cKDTree(full).query(scan_vertices)[1]]
        else:
            rgb = fit_rgb[cKDTree(fit.vertices).query(scan_vertices)[1]]
        out["scan"] = rgb
    return out


def _stats_mm(d_m: np.ndarray) -> dict:
    d = np.asarray(d_m) * 1000.0
    return {"mean": float(d.mean()), "median": float(np.median(d)), "p95": float(np.percentile(d, 95)),
            "max": float(d.max())}


def _fmt(value) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    if value is None:
        return "-"
    return str(value)


def report_figures(report: dict) -> tuple[list, list]:
    """The report as panel rows ``[[key, text], ...]`` and tables ``[{title, columns, rows}, ...]``.

    Scalars are rows; nested objects give ``parent.child`` rows (one level); lists of objects (such
    as the per-option list) give tables with their scalar columns; short lists of scalars are joined.
    """
    rows, tables = [], []
    keys = [k for k in PRIORITY_KEYS if k in report] + [k for k in report if k not in PRIORITY_KEYS]
    for key in keys:
        value = report[key]
        if isinstance(value, (str, int, float, bool)) or value is None:
            rows.append([key, _fmt(value)])
        elif isinstance(value, dict):
            for k2, v2 in value.items():
                if isinstance(v2, (str, int, float, bool)) or v2 is None:
                    rows.append([f"{key}.{k2}", _fmt(v2)])
                elif isinstance(v2, list) and len(v2) <= 6 and all(isinstance(x, (int, float, str)) for x in v2):
                    rows.append([f"{key}.{k2}", ", ".join(_fmt(x) for x in v2)])
        elif isinstance(value, list):
            if value and all(isinstance(x, dict) for x in value):
                cols = []
                for x in value:
                    cols += [k for k, v in x.items() if k not in cols and (isinstance(v, (str, int, float, bool))
                                                                           or v is None)]
                cols = cols[:8]
                tables.append({"title": key, "columns": cols,
                               "rows": [[_fmt(x.get(c)) for c in cols] for x in value[:64]]})
            elif len(value) <= 8 and all(isinstance(x, (int, float, str, bool)) for x in value):
                rows.append([key, ", ".join(_fmt(x) for x in value) if value else "none"])
            else:
                rows.append([key, f"list of {len(value)}"])
    return rows, tables


def no_data_layer(result: ResultData, max_faces: int = DEFAULT_MAX_FACES) -> np.ndarray | None:
    """(shown fit vertices,) uint8, 1 where the fit had no scan data under it (``report.json``
    ``no_data.vertices``, template vertex ids), for the page's "no data" layer; None without any."""
    ids = (result.report.get("no_data") or {}).get("vertices") or []
    fit = result.stages.get("shape")
    if not ids or fit is None:
        return None
    mask = np.zeros(len(fit.vertices), np.uint8)
    mask[np.asarray(ids, np.int64)[np.asarray(ids) < len(mask)]] = 1
    v, _ = _decimate(fit, max_faces)
    if len(v) != len(mask):  # the fit was decimated for the page: each shown vertex takes its nearest original
        from scipy.spatial import cKDTree

        mask = mask[cKDTree(fit.vertices).query(v)[1]]
    return mask


def measurement_rows(result: ResultData) -> list | None:
    """The result's body measurements (``bodycorr measure``, in the rest posture) as panel rows
    ``[[name, centimetres], ...]``; None (and a warning of the result) when it cannot be measured."""
    from data_schema.errors import InputError

    from ..measurements import measure

    if not (result.folder / "correspondence.npz").is_file():
        return None
    try:
        doc = measure(result.folder)
    except (InputError, ValueError) as e:
        result.warnings.append(f"no measurements ({e})")
        return None
    return [[name, "-" if v is None else f"{100 * v:.1f}"] for name, v in doc["measurements"].items()]


def build_scene(result: ResultData, *, max_faces: int = DEFAULT_MAX_FACES, heat_max_mm: float | None = None) -> dict:
    """The JSON-ready scene of one result (see the module docstring)."""
    from data_schema.landmarks import LANDMARK_NAMES

    centre, rot = viewer_frame(result)
    scene: dict = {"title": result.title, "units": result.units, "warnings": list(result.warnings),
                   "files": result.files, "meshes": {}, "stages": [], "heat": {}, "heat_stats": {},
                   "shape_distance_mm": {}, "colormap": colormap_lut()}
    extent = 0.0
    scan_v = None
    if result.scan is not None:
        v, f = _decimate(result.scan, max_faces)
        scan_v = v
        scene["meshes"]["scan"] = {"positions": b64(_to_frame(v, centre, rot), "<f4"), "faces": b64(f, "<u4"),
                                   "n_vertices": int(len(v)), "n_faces": int(len(f)),
                                   "source_vertices": int(len(result.scan.vertices)),
                                   "source_faces": int(len(result.scan.faces))}
        extent = float(np.ptp(_to_frame(v, centre, rot)[:, 0]))
    faces_of = {}
    for stage, mesh in result.stages.items():
        v, f = _decimate(mesh, max_faces)
        entry = {"positions": b64(_to_frame(v, centre, rot), "<f4"), "n_vertices": int(len(v)),
                 "n_faces": int(len(f))}
        key = (len(f), hash(f.tobytes()))
        if key in faces_of:
            entry["faces_of"] = faces_of[key]  # same topology as an earlier stage: send faces once
        else:
            entry["faces"] = b64(f, "<u4")
            faces_of[key] = stage
        scene["meshes"][stage] = entry
        scene["stages"].append(stage)
        extent = max(extent, float(np.ptp(_to_frame(v, centre, rot)[:, 0])))
        if scan_v is not None:
            d = surface_distance(scan_v, mesh)
            back = surface_distance(mesh.vertices, result.scan)
            scene["heat"][stage] = b64(d * 1000.0, "<f4")
            scene["heat_stats"][stage] = _stats_mm(d)
            # symmetric mean surface distance, as the pipeline's shape distance (recomputed here)
            scene["shape_distance_mm"][stage] = float(0.5 * (d.mean() + back.mean()) * 1000.0)
    scene["extent_x"] = extent
    colors = correspondence_colors(result, scan_v)
    if colors is not None:
        scene["corr_colors"] = {k: b64(np.round(np.clip(c, 0, 1) * 255), "u1") for k, c in colors.items()}
    last = scene["stages"][-1] if scene["stages"] else None
    if heat_max_mm is None:
        heat_max_mm = nice_ceiling(scene["heat_stats"][last]["p95"]) if last in scene["heat_stats"] else 10.0
    scene["heat_max_mm"] = float(heat_max_mm)

    lm = {"names": list(LANDMARK_NAMES), "predicted": None, "ground_truth": None, "errors_mm": None}
    if result.landmarks is not None:
        lm["predicted"] = np.round(_to_frame(result.landmarks, centre, rot), 6).tolist()
    if result.ground_truth is not None:
        lm["ground_truth"] = np.round(_to_frame(result.ground_truth, centre, rot), 6).tolist()
        if result.landmarks is not None:
            lm["errors_mm"] = (np.linalg.norm(result.landmarks - result.ground_truth, axis=1) * 1000).round(2).tolist()
    scene["landmarks"] = lm
    scene["options"] = [{"label": label, "points": np.round(_to_frame(p, centre, rot), 6).tolist()}
                        for label, p in result.options]
    rows, tables = report_figures(result.report)
    no_data = no_data_layer(result, max_faces)
    if no_data is not None:
        scene["no_data"] = b64(no_data, "u1")
        regions = (result.report.get("no_data") or {}).get("regions") or {}
        rows.append(["no_data.regions", ", ".join(f"{k} {100 * v:.0f}%" for k, v in regions.items()) or "none"])
    scene["figures"], scene["tables"] = rows, tables
    scene["measurements"] = measurement_rows(result)
    scene["warnings"] = list(result.warnings)
    return scene
