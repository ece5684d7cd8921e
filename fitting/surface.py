"""Closest points on a triangle surface, for many queries against one mesh.

:class:`SurfaceQuery` indexes a mesh once (libigl's axis-aligned bounding-box tree, in the style of
potpourri3d's solvers) and then answers ``closest(points)``: for every query point the closest point
of the surface, its face, barycentric weights and interpolated normal.

Why libigl's tree: it is exact and about four times faster (30 ms per 13k queries against a 10k
scan) than searching the faces around each query's nearest vertices, which also missed the closest
face for 0.3-0.6% of the queries; ``trimesh.proximity.closest_point``'s r-tree search costs ~1 s per
20k queries and grows with the distance to the surface (benchmarks/RESULTS.md, "Ten seconds a scan").
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import igl
import numpy as np
from scipy.spatial import cKDTree

from data_schema.mesh import face_normals, open_edges  # re-exported: fitting.quality and callers import them here
from data_schema.scan import vertex_normals as _vertex_normals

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


class SurfaceQuery:
    """Closest-point queries against one triangle mesh (indexed once).

    Parameters
    ----------
    vertices : (n, 3) mesh vertices.
    faces : (m, 3) triangles.
    vertex_normals : (n, 3) unit vertex normals (computed area-weighted if not given).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, vertex_normals: np.ndarray | None = None):
        self.vertices = np.ascontiguousarray(vertices, float)
        self.faces = np.ascontiguousarray(faces, np.int64)
        if len(self.faces) == 0:
            raise ValueError("a surface query needs faces (a point cloud has none)")
        if vertex_normals is None:
            vertex_normals = _vertex_normals(self.vertices, self.faces)
        self.vertex_normals = np.asarray(vertex_normals, float)
        self._aabb = igl.AABB()
        self._aabb.init(self.vertices, self.faces)

    @cached_property
    def tree(self) -> cKDTree:
        """A kd-tree of the vertices (nearest-vertex queries)."""
        return cKDTree(self.vertices)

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

        p = np.ascontiguousarray(points, float).reshape(-1, 3)
        if len(p) == 0:
            none = np.zeros((0, 3))
            return SurfaceHits(points=none, faces=np.zeros(0, np.int64), bary=none, normals=none,
                               distances=np.zeros(0), on_boundary=np.zeros(0, bool) if rims else None)
        d2, face, pts = self._aabb.squared_distance(self.vertices, self.faces, p)
        face = np.asarray(face, np.int64)
        corners = self.vertices[self.faces[face]]
        with np.errstate(invalid="ignore", divide="ignore"):
            bary = trimesh.triangles.points_to_barycentric(corners, pts)
        bad = ~np.all(np.isfinite(bary), axis=1)
        if bad.any():  # a zero-area face: all weight on the corner nearest the point
            near = np.argmin(np.linalg.norm(corners[bad] - pts[bad, None, :], axis=2), axis=1)
            bary[bad] = np.eye(3)[near]
        bary = np.clip(bary, 0.0, None)
        bary /= np.maximum(bary.sum(axis=1, keepdims=True), 1e-300)
        nrm = np.einsum("kj,kjd->kd", bary, self.vertex_normals[self.faces[face]])
        length = np.linalg.norm(nrm, axis=1, keepdims=True)
        nrm = np.divide(nrm, length, out=np.zeros_like(nrm), where=length > 0)
        return SurfaceHits(points=pts, faces=face, bary=bary, normals=nrm, distances=np.sqrt(np.maximum(d2, 0.0)),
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
        return v, f, _vertex_normals(v, f)
    v = np.asarray(scan.vertices, float)
    f = np.asarray(scan.faces, np.int64)
    n = getattr(scan, "normals", None)
    return v, f, (_vertex_normals(v, f) if n is None else np.asarray(n, float))


__all__ = ["SurfaceQuery", "SurfaceHits", "face_normals", "open_edges", "open_edge_table",
           "ON_EDGE_BARY", "scan_arrays"]
