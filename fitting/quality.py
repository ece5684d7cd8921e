"""Measures of a fit that cannot be gamed by snapping onto scan vertices.

The paper's shape distance (:func:`fitting.shape_distance`, vertex to nearest vertex) is smallest
when template vertices land exactly on scan vertices, which is also how a registration collapses
(several template vertices on one scan vertex, zero-area triangles). A fit is therefore judged by

* :func:`surface_distances`: the mean point-to-surface distance both ways (fitted vertices to the
  scan's surface, scan vertices to the fitted surface; fit -> scan also weighed by area);
* :func:`collapsed_fraction`: faces whose area is (nearly) zero;
* :func:`flipped_fraction`: faces turned over relative to the same face before the dense fit;
* :func:`snapped_fraction`: template vertices sitting on a scan vertex;
* :func:`stretched_fraction`: edges stretched to many times their length on the template (a fit torn
  between body parts the scan joins, or that its landmarks put in the wrong places);

gathered by :func:`fit_quality` into one dict (the keys of ``report.json``'s ``"quality"``).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from data_schema.mesh import triangle_areas as face_areas
from data_schema.mesh import mesh_edges, vertex_areas

from .surface import SurfaceQuery, face_normals

#: A face is collapsed below this area (0.01 mm^2: a triangle with ~0.1 mm sides; the default
#: template's median face has ~100 mm^2).
COLLAPSED_AREA_M2 = 1e-8
#: A template vertex closer than this to a scan vertex is "snapped" onto it (0.01 mm).
SNAP_DISTANCE_M = 1e-5
#: An edge is stretched at this many times its rest length (over the fit's median ratio, so that a
#: tall or short body is not stretched as a whole).
STRETCH_RATIO = 3.0


def surface_distances(fit_vertices: np.ndarray, fit_faces: np.ndarray, scan_vertices: np.ndarray,
                      scan_faces: np.ndarray, counted: np.ndarray | None = None,
                      by_area: bool = False) -> tuple[float, float]:
    """Mean point-to-surface distances ``(fit -> scan, scan -> fit)`` (input units).

    ``counted`` (n,) bool: the fitted vertices the fit -> scan mean is taken over (on a partial scan,
    those with scan surface under them; default all). ``by_area``: the fit -> scan mean weighed by
    each fitted vertex's share of the fitted surface (a third of its faces' areas), the distance of
    the surface rather than of its vertices: the template's face and hands are meshed far more
    densely than its torso, and a plain vertex mean is mostly theirs.
    """
    to_scan, share, to_fit = _distances(fit_vertices, fit_faces, scan_vertices, scan_faces, counted)
    return (_area_mean(to_scan, share) if by_area else float(to_scan.mean())), to_fit


def _distances(fit_vertices, fit_faces, scan_vertices, scan_faces, counted):
    """Per counted fitted vertex its distance to the scan and its share of the fitted surface, and the
    mean scan -> fit distance: one closest-point query each way."""
    fit_vertices = np.asarray(fit_vertices, float)
    keep = np.ones(len(fit_vertices), bool) if counted is None else np.asarray(counted, bool)
    to_scan = SurfaceQuery(scan_vertices, scan_faces).closest(fit_vertices[keep]).distances
    to_fit = float(SurfaceQuery(fit_vertices, fit_faces).closest(scan_vertices).distances.mean())
    return to_scan, vertex_areas(fit_vertices, fit_faces)[keep], to_fit


def _area_mean(values: np.ndarray, share: np.ndarray) -> float:
    return float(share @ values / share.sum()) if share.sum() > 0 else float(values.mean())


def collapsed_fraction(vertices: np.ndarray, faces: np.ndarray, min_area: float = COLLAPSED_AREA_M2) -> float:
    """Fraction of faces with area below ``min_area`` (meters^2)."""
    return float(np.mean(face_areas(vertices, faces) < min_area))


def flipped_fraction(vertices: np.ndarray, reference_vertices: np.ndarray, faces: np.ndarray) -> float:
    """Fraction of faces whose normal points against the same face's normal in ``reference_vertices``
    (the mesh before the dense fit). Collapsed faces, which have no normal, are not counted here."""
    n = face_normals(vertices, faces)
    n0 = face_normals(reference_vertices, faces)
    has = np.linalg.norm(n, axis=1) > 0
    return float(np.mean(has & (np.einsum("ij,ij->i", n, n0) < 0.0)))


def stretched_fraction(vertices: np.ndarray, rest_vertices: np.ndarray, faces: np.ndarray,
                       ratio: float = STRETCH_RATIO) -> float:
    """Fraction of the mesh's edges longer than ``ratio`` times their length in ``rest_vertices`` (the
    template), both relative to the median length ratio of all edges."""
    e = mesh_edges(faces)
    v, r = np.asarray(vertices, float), np.asarray(rest_vertices, float)
    rest = np.linalg.norm(r[e[:, 0]] - r[e[:, 1]], axis=1)
    used = rest > 0
    scale = np.linalg.norm(v[e[used, 0]] - v[e[used, 1]], axis=1) / rest[used]
    return float(np.mean(scale > ratio * np.median(scale)))


def snapped_fraction(vertices: np.ndarray, scan_vertices: np.ndarray, tol: float = SNAP_DISTANCE_M
                     ) -> tuple[float, int]:
    """Fraction of ``vertices`` within ``tol`` of a scan vertex, and the most of them on one scan vertex."""
    d, nn = cKDTree(np.asarray(scan_vertices, float)).query(np.asarray(vertices, float))
    on = d < tol
    most = int(np.bincount(nn[on]).max()) if on.any() else 0
    return float(on.mean()), most


def fit_quality(fit_vertices: np.ndarray, faces: np.ndarray, scan_vertices: np.ndarray, scan_faces: np.ndarray,
                reference_vertices: np.ndarray | None = None, counted: np.ndarray | None = None,
                rest_vertices: np.ndarray | None = None) -> dict:
    """All measures of one fit (lengths in meters): a JSON-ready dict.

    ``reference_vertices``: the template before the dense stage (for flipped faces); without it
    flipped faces are not reported. ``counted``: the fitted vertices the fit -> scan distance is
    measured over (see :func:`surface_distances`). ``rest_vertices``: the template itself (for
    stretched edges; without it they are not reported).
    """
    to_scan, share, to_fit = _distances(fit_vertices, faces, scan_vertices, scan_faces, counted)
    snapped, most = snapped_fraction(fit_vertices, scan_vertices)
    out = {
        "surface_distance_fit_to_scan_m": float(to_scan.mean()),
        "surface_distance_fit_to_scan_by_area_m": _area_mean(to_scan, share),
        "surface_distance_scan_to_fit_m": to_fit,
        "collapsed_faces": collapsed_fraction(fit_vertices, faces),
        "snapped_vertices": snapped,
        "most_on_one_scan_vertex": most,
    }
    if reference_vertices is not None:
        out["flipped_faces"] = flipped_fraction(fit_vertices, reference_vertices, faces)
    if rest_vertices is not None:
        out["stretched_edges"] = stretched_fraction(fit_vertices, rest_vertices, faces)
    return out


__all__ = ["COLLAPSED_AREA_M2", "SNAP_DISTANCE_M", "STRETCH_RATIO", "face_areas", "surface_distances",
           "collapsed_fraction", "flipped_fraction", "stretched_fraction", "snapped_fraction", "fit_quality"]
