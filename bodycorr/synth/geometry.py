"""Closest points on a triangle mesh, vectorised (for the dense template map and landmark projection).

Written here because the library routes are slow for tens of thousands of queries:
``trimesh.proximity.closest_point`` walks an rtree per point from Python (about 1 s per 20k points
on this machine), and pymeshlab's distance filters return distances but not the face and
barycentric weights we need. Here the candidate triangles of each query are the faces around its
``k`` nearest mesh vertices (``scipy.spatial.cKDTree``), and the exact point-triangle distance
(Ericson, *Real-Time Collision Detection*, 5.1.5) is evaluated for all candidates at once.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


def closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Barycentric weights (..., 3) of the point of triangle (a, b, c) closest to p (all (..., 3))."""
    ab, ac, ap = b - a, c - a, p - a
    d1 = np.einsum("...i,...i->...", ab, ap)
    d2 = np.einsum("...i,...i->...", ac, ap)
    bp = p - b
    d3 = np.einsum("...i,...i->...", ab, bp)
    d4 = np.einsum("...i,...i->...", ac, bp)
    cp = p - c
    d5 = np.einsum("...i,...i->...", ab, cp)
    d6 = np.einsum("...i,...i->...", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        den = va + vb + vc
        v = np.where(den != 0, vb / den, 0.0)
        w = np.where(den != 0, vc / den, 0.0)
        bary = np.stack([1 - v - w, v, w], -1)
        # edge BC
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        m = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
        bary = np.where(m[..., None], np.stack([np.zeros_like(t), 1 - t, t], -1), bary)
        # edge AC
        t = d2 / (d2 - d6)
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        bary = np.where(m[..., None], np.stack([1 - t, np.zeros_like(t), t], -1), bary)
        # vertex C
        m = (d6 >= 0) & (d5 <= d6)
        bary = np.where(m[..., None], np.array([0.0, 0.0, 1.0]), bary)
        # edge AB
        t = d1 / (d1 - d3)
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        bary = np.where(m[..., None], np.stack([1 - t, t, np.zeros_like(t)], -1), bary)
        # vertex B
        m = (d3 >= 0) & (d4 <= d3)
        bary = np.where(m[..., None], np.array([0.0, 1.0, 0.0]), bary)
        # vertex A
        m = (d1 <= 0) & (d2 <= 0)
        bary = np.where(m[..., None], np.array([1.0, 0.0, 0.0]), bary)
    return np.nan_to_num(bary, nan=1.0 / 3.0)


@dataclass(frozen=True)
class SurfacePoints:
    """Closest surface points: ``face`` (n,), ``bary`` (n, 3), ``points`` (n, 3), ``distance`` (n,)."""

    face: np.ndarray
    bary: np.ndarray
    points: np.ndarray
    distance: np.ndarray


class MeshProjector:
    """Projects points to their closest point on a fixed triangle mesh (build once, query often).

    Parameters
    ----------
    vertices, faces : the mesh.
    k : number of nearest vertices whose incident faces are the candidates of a query (second pass).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, k: int = 6):
        self.vertices = np.asarray(vertices, dtype=float)
        self.faces = np.asarray(faces, dtype=np.int64)
        self.k = int(k)
        self.tree = cKDTree(self.vertices)
        n = len(self.vertices)
        vf_v = self.faces.ravel()
        vf_f = np.repeat(np.arange(len(self.faces)), 3)
        order = np.argsort(vf_v, kind="stable")
        vf_v, vf_f = vf_v[order], vf_f[order]
        counts = np.bincount(vf_v, minlength=n)
        width = max(int(counts.max()), 1)
        start = np.concatenate([[0], np.cumsum(counts)[:-1]])
        slot = np.arange(len(vf_v)) - start[vf_v]
        table = np.full((n, width), -1, dtype=np.int64)
        table[vf_v, slot] = vf_f
        # pad with each vertex's first face (repeats are harmless); isolated vertices get face 0
        first = np.where(table[:, 0] >= 0, table[:, 0], 0)
        self.vertex_faces = np.where(table >= 0, table, first[:, None])

    def _project(self, P: np.ndarray, k: int, chunk: int) -> tuple[np.ndarray, np.ndarray]:
        m = len(P)
        face = np.empty(m, dtype=np.int64)
        bary = np.empty((m, 3))
        k = min(k, len(self.vertices))
        for s in range(0, m, chunk):
            p = P[s:s + chunk]
            _, nv = self.tree.query(p, k=k)
            nv = nv.reshape(len(p), k)
            cand = self.vertex_faces[nv].reshape(len(p), -1)           # (c, k * width)
            tri = self.vertices[self.faces[cand]]                      # (c, K, 3, 3)
            pp = np.broadcast_to(p[:, None, :], cand.shape + (3,))
            bw = closest_on_triangles(pp, tri[:, :, 0], tri[:, :, 1], tri[:, :, 2])
            q = np.einsum("ckj,ckjd->ckd", bw, tri)
            d2 = ((q - pp) ** 2).sum(-1)
            best = np.argmin(d2, axis=1)
            r = np.arange(len(p))
            face[s:s + chunk] = cand[r, best]
            bary[s:s + chunk] = bw[r, best]
        return face, bary

    def project(self, points: np.ndarray, chunk: int = 4000) -> SurfacePoints:
        """Closest points of ``points`` (m, 3) on the mesh.

        First pass: the faces around the 2 nearest vertices. Where that answer lies on the border of
        those faces (a barycentric weight is 0, so a face further out may be closer), a second
        pass looks at the faces around the ``k`` nearest vertices.
        """
        P = np.asarray(points, dtype=float)
        face, bary = self._project(P, min(2, self.k), chunk)
        again = np.flatnonzero(bary.min(axis=1) <= 1e-12)
        if len(again) and self.k > 1:
            face[again], bary[again] = self._project(P[again], self.k, chunk)
        pts = np.einsum("nj,njd->nd", bary, self.vertices[self.faces[face]])
        return SurfacePoints(face, bary, pts, np.linalg.norm(pts - P, axis=1))
