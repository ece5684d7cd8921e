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
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

from data_schema.mesh import face_normals, open_edges  # re-exported: fitting.quality and callers import them here
from data_schema.scan import vertex_normals

#: Nearest vertices whose incident faces are the candidates of one query.
CANDIDATE_VERTICES = 3
#: A closest point whose barycentric weight of a corner is at most this lies on the edge opposite it.
ON_EDGE_BARY = 1e-6


@dataclass(frozen=True, eq=False)
class SurfaceHits:
    """Closest surface points of ``k`` queries."""

    points: np.ndarray      # (k, 3) closest points on the surface
    faces: np.ndarray       # (k,) face ids
    bary: np.ndarray        # (k, 3) barycentric weights of the points in their faces
    normals: np.ndarray     # (k, 3) unit normals there (vertex normals interpolated)
    distances: np.ndarray   # (k,) distance from each query to its point
    on_boundary: np.ndarray | None = None  # (k,) on an open edge (a hole's or cut's rim); with ``rims=True``


def open_edge_table(faces: np.ndarray) -> np.ndarray:
    """(m, 3) bool: the edge of each face opposite each corner is open (:func:`open_edges`)."""
    f = np.asarray(faces, np.int64)
    n = int(f.max(initial=0)) + 1
    rims = open_edges(f)
    rim_keys = rims[:, 0] * n + rims[:, 1]
    table = np.zeros(f.shape, bool)
    for c in range(3):
        a, b = f[:, (c + 1) % 3], f[:, (c + 2) % 3]
        table[:, c] = np.isin(np.minimum(a, b) * n + np.maximum(a, b), rim_keys)
    return table


def incident_faces(n_vertices: int, faces: np.ndarray) -> np.ndarray:
    """The faces around each vertex as a padded table (n, max valence); ``-1`` pads."""
    f = np.asarray(faces, np.int64)
    vertex = f.ravel()
    face = np.repeat(np.arange(len(f)), 3)
    order = np.argsort(vertex, kind="stable")
    vertex, face = vertex[order], face[order]
    counts = np.bincount(vertex, minlength=n_vertices)
    table = np.full((n_vertices, max(int(counts.max(initial=0)), 1)), -1, np.int64)
    starts = np.cumsum(counts) - counts
    table[vertex, np.arange(len(vertex)) - starts[vertex]] = face
    return table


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
        self._faces_of = incident_faces(len(self.vertices), self.faces)
        # bounding spheres of the faces (centroid, farthest corner): a cheap lower bound of the
        # distance to a face, which rules out most candidates before the exact test
        tri = self.vertices[self.faces]
        self._centers = tri.mean(axis=1)
        offsets = tri - self._centers[:, None]
        self._radii = np.sqrt(np.max(np.einsum("fcd,fcd->fc", offsets, offsets), axis=1))

    # The rims are found on first use only: most queries (the dense stage re-indexes the deformed,
    # closed template every round) never ask for them.
    @cached_property
    def _open_edge(self) -> np.ndarray:
        return open_edge_table(self.faces)

    @cached_property
    def open_vertices(self) -> np.ndarray:
        """(n,) bool: vertices on an open edge (a closed mesh has none)."""
        out = np.zeros(len(self.vertices), bool)
        out[open_edges(self.faces).ravel()] = True
        return out

    @property
    def has_open_edges(self) -> bool:
        return bool(self._open_edge.any())

    def closest(self, points: np.ndarray, rims: bool = False) -> SurfaceHits:
        """The closest surface point of each query point (k, 3); ``rims``: also whether it lies on an
        open edge of the mesh (``SurfaceHits.on_boundary``)."""
        import trimesh

        p = np.asarray(points, float)
        dist, near = self.tree.query(p, k=self.k)
        dist, near = dist.reshape(len(p), self.k), near.reshape(len(p), self.k)
        cand = self._faces_of[near].reshape(len(p), -1)               # (q, k * valence), -1 padded
        cand.sort(axis=1)
        # the nearest vertices share most of their faces: test each (query, face) pair once, and only
        # faces whose bounding sphere comes nearer than the nearest vertex (an upper bound)
        unique = cand >= 0
        unique[:, 1:] &= cand[:, 1:] != cand[:, :-1]
        safe = np.where(unique, cand, 0)
        gap = np.linalg.norm(p[:, None, :] - self._centers[safe], axis=2) - self._radii[safe]
        valid = unique & (gap <= dist[:, :1] * (1 + 1e-9) + 1e-12)
        empty = ~valid.any(axis=1)      # the nearest vertex has no face: no bound, test them all
        valid[empty] = unique[empty]
        if not valid.any(axis=1).all():
            raise ValueError("some query points have no candidate face (vertices without faces?)")
        query, slot = np.nonzero(valid)
        faces_tested = cand[query, slot]
        cp = trimesh.triangles.closest_point(self.vertices[self.faces[faces_tested]], p[query])
        d2 = np.full(cand.shape, np.inf)
        d2[query, slot] = np.einsum("ij,ij->i", cp - p[query], cp - p[query])
        pair = np.full(cand.shape, -1, np.int64)
        pair[query, slot] = np.arange(len(query))
        best = pair[np.arange(len(p)), np.argmin(d2, axis=1)]
        d2 = d2.min(axis=1)
        face = faces_tested[best]
        pts = cp[best]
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
        return SurfaceHits(points=pts, faces=face, bary=bary, normals=nrm, distances=np.sqrt(d2),
                           on_boundary=self._on_open_edge(face, bary) if rims else None)

    def _on_open_edge(self, face: np.ndarray, bary: np.ndarray) -> np.ndarray:
        """Whether points (given by face and barycentric weights) lie on an open edge of the mesh: on
        the edge opposite a corner of weight ~0, or at a corner of weight ~1 that is an open vertex."""
        if not self._open_edge.any():
            return np.zeros(len(face), bool)
        on_edge = np.any((bary <= ON_EDGE_BARY) & self._open_edge[face], axis=1)
        corner = np.argmax(bary, axis=1)
        at_vertex = (bary[np.arange(len(face)), corner] >= 1 - ON_EDGE_BARY) & \
            self.open_vertices[self.faces[face, corner]]
        return on_edge | at_vertex


def scan_arrays(scan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(vertices (n, 3) float, faces (m, 3) int64, vertex normals (n, 3))`` of a
    :class:`data_schema.scan.Scan` (its own normals when it has them) or a ``(vertices, faces)`` pair."""
    if isinstance(scan, tuple):
        v = np.asarray(scan[0], float)
        f = np.asarray(scan[1], np.int64)
        return v, f, vertex_normals(v, f)
    v = np.asarray(scan.vertices, float)
    f = np.asarray(scan.faces, np.int64)
    n = getattr(scan, "normals", None)
    return v, f, (vertex_normals(v, f) if n is None else np.asarray(n, float))


__all__ = ["SurfaceQuery", "SurfaceHits", "face_normals", "incident_faces", "open_edges", "open_edge_table",
           "CANDIDATE_VERTICES", "ON_EDGE_BARY", "scan_arrays"]
