"""Closest points on a triangle surface, for many queries against one mesh.

:class:`SurfaceQuery` indexes a mesh once (a kd-tree of its vertices and each vertex's incident
faces, in the style of potpourri3d's solvers) and then answers ``closest(points)``: for every query
point the closest point of the surface, its face, barycentric weights and interpolated normal.

Why not ``trimesh.proximity.closest_point``: its r-tree box search costs ~1 s per 20k queries and
grows with the distance to the surface (26 s for a posture fit ~20 cm off), which is too slow for a
solver that re-queries every round. Here the candidate faces of a query are the faces around its
``k`` nearest vertices (the closest surface point lies on one of them unless the mesh is far coarser
than the distance to it); the exact point-triangle distance to each candidate is trimesh's vectorised
``trimesh.triangles.closest_point``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

#: Nearest vertices whose incident faces are the candidates of one query.
CANDIDATE_VERTICES = 3


@dataclass(frozen=True, eq=False)
class SurfaceHits:
    """Closest surface points of ``k`` queries."""

    points: np.ndarray      # (k, 3) closest points on the surface
    faces: np.ndarray       # (k,) face ids
    bary: np.ndarray        # (k, 3) barycentric weights of the points in their faces
    normals: np.ndarray     # (k, 3) unit normals there (vertex normals interpolated)
    distances: np.ndarray   # (k,) distance from each query to its point


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit face normals (m, 3); zero-area faces get a zero vector."""
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def incident_faces(n_vertices: int, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CSR-style table of the faces around each vertex: ``(indptr (n+1,), face ids)``."""
    f = np.asarray(faces, np.int64)
    rows = f.ravel()
    cols = np.repeat(np.arange(len(f)), 3)
    m = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_vertices, len(f)))
    m.sum_duplicates()
    return m.indptr.astype(np.int64), m.indices.astype(np.int64)


class SurfaceQuery:
    """Closest-point queries against one triangle mesh (indexed once).

    Parameters
    ----------
    vertices : (n, 3) mesh vertices.
    faces : (m, 3) triangles.
    vertex_normals : (n, 3) unit vertex normals (computed area-weighted if not given).
    k : how many nearest vertices' incident faces are searched per query.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, vertex_normals: np.ndarray | None = None,
                 k: int = CANDIDATE_VERTICES):
        self.vertices = np.asarray(vertices, float)
        self.faces = np.asarray(faces, np.int64)
        if vertex_normals is None:
            from data_schema.scan import vertex_normals as _vn
            vertex_normals = _vn(self.vertices, self.faces)
        self.vertex_normals = np.asarray(vertex_normals, float)
        self.k = int(min(max(1, k), len(self.vertices)))
        self.tree = cKDTree(self.vertices)
        self._indptr, self._faces_of = incident_faces(len(self.vertices), self.faces)

    def closest(self, points: np.ndarray) -> SurfaceHits:
        """The closest surface point of each query point (k, 3)."""
        import trimesh

        p = np.asarray(points, float)
        _, near = self.tree.query(p, k=self.k)
        near = near.reshape(len(p), self.k)
        counts = self._indptr[near + 1] - self._indptr[near]          # (q, k) faces per vertex
        total = counts.sum(axis=1)
        query = np.repeat(np.arange(len(p)), total)
        starts = np.repeat(self._indptr[near].ravel(), counts.ravel())
        # position of each candidate inside its vertex's run of incident faces
        run_start = np.repeat(np.cumsum(counts.ravel()) - counts.ravel(), counts.ravel())
        offset = np.arange(len(starts)) - run_start
        cand = self._faces_of[starts + offset]
        # the nearest vertices share most of their faces: test each (query, face) pair once
        pair = np.unique(query * len(self.faces) + cand)
        query, cand = pair // len(self.faces), pair % len(self.faces)
        tri = self.vertices[self.faces[cand]]
        cp = trimesh.triangles.closest_point(tri, p[query])
        d2 = np.einsum("ij,ij->i", cp - p[query], cp - p[query])
        # the best candidate per query: sort by (query, distance) and keep the first of each query
        order = np.lexsort((d2, query))
        first = order[np.r_[True, query[order][1:] != query[order][:-1]]]
        if len(first) != len(p):
            raise ValueError("some query points have no candidate face (vertices without faces?)")
        face = cand[first]
        pts = cp[first]
        corners = self.vertices[self.faces[face]]
        with np.errstate(invalid="ignore", divide="ignore"):
            bary = trimesh.triangles.points_to_barycentric(corners, pts)
        bad = ~np.all(np.isfinite(bary), axis=1)
        if bad.any():  # a zero-area face: all weight on its first corner
            bary[bad] = (1.0, 0.0, 0.0)
        bary = np.clip(bary, 0.0, None)
        bary /= np.maximum(bary.sum(axis=1, keepdims=True), 1e-300)
        nrm = np.einsum("kj,kjd->kd", bary, self.vertex_normals[self.faces[face]])
        length = np.linalg.norm(nrm, axis=1, keepdims=True)
        nrm = np.divide(nrm, length, out=np.zeros_like(nrm), where=length > 0)
        return SurfaceHits(points=pts, faces=face, bary=bary, normals=nrm, distances=np.sqrt(d2[first]))


__all__ = ["SurfaceQuery", "SurfaceHits", "face_normals", "incident_faces", "CANDIDATE_VERTICES"]
