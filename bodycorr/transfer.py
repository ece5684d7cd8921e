"""Carrying per-vertex data from the template to a scan through a correspondence (the paper's Figure 5).

* colours / texture coordinates / any per-vertex attribute of the template: each scan vertex takes the
  barycentric blend of its template face's values (``scan_to_template_face`` / ``_bary``);
* feature points (template vertex ids or points on the rest template): each lands on the scan at the
  closest scan point of its fitted template vertex (``template_to_scan_point``).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from data_schema.errors import InputError, SchemaError
from data_schema.result import Correspondence


def transfer_vertex_values(corr: Correspondence, template_values: np.ndarray) -> np.ndarray:
    """Per-scan-vertex values (k, ...) from per-template-vertex values (n, ...)."""
    vals = np.asarray(template_values, float)
    n = len(corr.fitted_vertices)
    if len(vals) != n:
        raise InputError(f"{len(vals)} values given for a template of {n} vertices",
                         hint="give one value (row) per template vertex")
    corners = vals[corr.template_faces[corr.scan_to_template_face]]          # (k, 3, ...)
    return np.einsum("kj,kj...->k...", corr.scan_to_template_bary, corners)


def transfer_points(corr: Correspondence, template_vertex_ids: np.ndarray) -> np.ndarray:
    """Scan points (k, 3, scan units) of template vertices."""
    ids = np.asarray(template_vertex_ids, np.int64)
    if ids.size and (ids.min() < 0 or ids.max() >= len(corr.fitted_vertices)):
        raise InputError("feature point vertex ids out of range for this template")
    return corr.template_to_scan_point[ids]


def checker_colors(rest_vertices: np.ndarray, cell: float = 0.08) -> np.ndarray:
    """A 3-D checkerboard over the rest template (a texture stand-in that shows distortion), (n, 3) RGB."""
    v = np.asarray(rest_vertices, float)
    k = np.floor((v - v.min(0)) / cell).astype(int).sum(axis=1) % 2
    base = 0.35 + 0.5 * (v - v.min(0)) / np.ptp(v, axis=0)          # a smooth hue ramp under the checks
    return np.where(k[:, None] == 1, base, base * 0.35)


def _not_a_number(name: str):
    raise ValueError(f"{name} is not a coordinate")


def read_feature_points(path: Path, template) -> tuple[list[str], np.ndarray]:
    """Feature points file: ``{"vertex_ids": {name: id}}`` or ``{"points": {name: [x, y, z]}}`` (rest
    template, meters; snapped to the nearest template vertex)."""
    from data_schema.errors import MissingFileError
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"), parse_constant=_not_a_number)
    except FileNotFoundError:
        raise MissingFileError("file not found", path=path) from None
    except OSError as e:  # a folder, no permission
        raise MissingFileError(f"cannot be read ({e.strerror or e})", path=path) from None
    except (UnicodeDecodeError, ValueError, RecursionError) as e:
        raise SchemaError(f"not valid JSON ({type(e).__name__}: {str(e)[:120]})", path=path) from None
    try:
        if isinstance(doc, dict) and isinstance(doc.get("vertex_ids"), dict):
            names = list(doc["vertex_ids"])
            raw = [doc["vertex_ids"][k] for k in names]
            if any(isinstance(i, bool) or not isinstance(i, int) for i in raw):
                raise SchemaError("vertex ids must be integers", path=path)
            ids = np.array(raw, np.int64)
        elif isinstance(doc, dict) and isinstance(doc.get("points"), dict):
            from scipy.spatial import cKDTree
            names = list(doc["points"])
            pts = np.array([doc["points"][k] for k in names], float).reshape(-1, 3)
            if not np.all(np.isfinite(pts)):
                raise SchemaError("points must be finite numbers", path=path)
            ids = cKDTree(template.vertices).query(pts)[1].astype(np.int64)
        else:
            raise SchemaError("expected {\"vertex_ids\": {name: id}} or {\"points\": {name: [x, y, z]}}", path=path)
    except (TypeError, ValueError, OverflowError) as e:
        if isinstance(e, InputError):
            raise
        raise SchemaError(f"feature points are not usable ({type(e).__name__}: {str(e)[:120]})", path=path) from None
    if ids.size and (ids.min() < 0 or ids.max() >= len(template.vertices)):
        raise InputError("feature point vertex ids out of range for this template", path=path)
    return names, ids
