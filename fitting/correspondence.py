"""Dense correspondence maps between a fitted template and a scan."""
from __future__ import annotations

import numpy as np

from data_schema.result import Correspondence

from .surface import SurfaceQuery


def closest_points_on_mesh(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray):
    """Closest surface points of a triangle mesh: ``(points (k,3), face ids (k,), barycentric (k,3),
    distances (k,))`` (exact: :class:`fitting.surface.SurfaceQuery`)."""
    hits = SurfaceQuery(vertices, faces).closest(points)
    return hits.points, hits.faces, hits.bary, hits.distances


def correspondence(fitted_vertices: np.ndarray, template_faces: np.ndarray, scan, meta: dict | None = None
                   ) -> Correspondence:
    """Both maps for a fitted template (meters) and a :class:`data_schema.scan.Scan`.

    Lengths in the result are in the scan's own units (``scan.units``), as in its file.
    """
    fv = np.asarray(fitted_vertices, float)
    tf = np.asarray(template_faces, np.int64)
    sv = np.asarray(scan.vertices, float)
    t_pts, t_face, _, t_dist = closest_points_on_mesh(sv, scan.faces, fv)
    _, s_face, s_bary, s_dist = closest_points_on_mesh(fv, tf, sv)
    units = getattr(scan, "units", "m")
    scale = getattr(scan, "scale", 1.0)
    ids = getattr(scan, "source_ids", None)
    if ids is None:
        ids = np.arange(len(sv))
    return Correspondence(
        fitted_vertices=fv / scale, template_faces=tf, template_to_scan_point=t_pts / scale,
        template_to_scan_face=t_face, template_to_scan_distance=t_dist / scale,
        scan_to_template_face=s_face, scan_to_template_bary=s_bary, scan_to_template_distance=s_dist / scale,
        scan_source_ids=ids, units=units, meta=dict(meta or {}))
