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


def closest_surface_points(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray):
    """Closest point of a triangle mesh to each query point.

    Returns ``(face_ids (k,), bary (k, 3), distance (k,))``. Uses trimesh's exact point-triangle
    projection (rtree-accelerated).
    """
    import trimesh

    mesh = trimesh.Trimesh(np.asarray(vertices, float), np.asarray(faces, np.int64), process=False)
    closest, distance, face_ids = trimesh.proximity.closest_point(mesh, np.asarray(points, float))
    tri = mesh.vertices[mesh.faces[face_ids]]
    bary = trimesh.triangles.points_to_barycentric(tri, closest)
    bary = np.clip(bary, 0.0, 1.0)
    bary /= bary.sum(axis=1, keepdims=True)
    return face_ids.astype(np.int64), bary, distance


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
    def of(cls, errors_m: np.ndarray) -> "ErrorSummary":
        e = np.asarray(errors_m, float).ravel()
        if e.size == 0:
            return cls(float("nan"), float("nan"), float("nan"), 0)
        return cls(float(100 * e.mean()), float(np.mean(e < 0.05)), float(np.mean(e < 0.10)), int(e.size))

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
