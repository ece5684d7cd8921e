"""Dense correspondence maps between a fitted template and a scan."""
from __future__ import annotations

import numpy as np

from data_schema.result import Correspondence


def closest_points_on_mesh(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray):
    """Closest surface points of a triangle mesh: ``(points (k,3), face ids (k,), barycentric (k,3),
    distances (k,))`` (trimesh's exact point-triangle query, accelerated with its r-tree)."""
    import trimesh

    mesh = trimesh.Trimesh(np.asarray(vertices, float), np.asarray(faces, np.int64), process=False)
    p = np.asarray(points, float)
    closest, dist, tri = trimesh.proximity.closest_point(mesh, p)
    tri = np.asarray(tri, np.int64)
    corners = mesh.vertices[mesh.faces[tri]]
    with np.errstate(invalid="ignore", divide="ignore"):
        bary = trimesh.triangles.points_to_barycentric(corners, closest)
    bad = ~np.all(np.isfinite(bary), axis=1)
    if bad.any():  # degenerate (zero-area) triangles: all weight on the corner nearest the point
        near = np.argmin(np.linalg.norm(corners[bad] - closest[bad, None, :], axis=2), axis=1)
        bary[bad] = np.eye(3)[near]
    bary = np.clip(bary, 0.0, None)
    bary /= np.maximum(bary.sum(axis=1, keepdims=True), 1e-300)
    return closest, tri, bary, np.asarray(dist, float)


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
