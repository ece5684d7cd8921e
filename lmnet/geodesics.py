"""Geodesic distances on a scan: working mesh, farthest-point sample, heat-method distances.

potpourri3d's :class:`MeshHeatMethodDistanceSolver` factors the mesh once; each source then costs
two sparse back-substitutions (about 2.5 ms on a 10k-vertex body on this machine), so the distances
from every sample point to every vertex are affordable. The heat-method matrix is slightly
asymmetric (about 1%); :func:`sample_distance_matrix` symmetrises it.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from data_schema.mesh import mesh_components, vertex_areas

log = logging.getLogger(__name__)

#: Faces asked of the decimation, as a fraction of twice the vertex budget (a closed mesh has about
#: two faces per vertex): a margin so that the result stays under ``max_vertices``.
DECIMATION_MARGIN = 0.95


@dataclass(frozen=True, eq=False)
class WorkingMesh:
    """The mesh the geodesics are computed on (the scan itself, or a decimated copy of it).

    Attributes
    ----------
    vertices, faces : the working mesh, meters.
    to_scan : (n,) index of the nearest scan vertex of each working vertex.
    vertex_area : (n,) barycentric (one third of the incident faces) area per vertex, m^2.
    area : total surface area, m^2.
    """

    vertices: np.ndarray
    faces: np.ndarray
    to_scan: np.ndarray
    vertex_area: np.ndarray
    area: float


def working_mesh(vertices: np.ndarray, faces: np.ndarray, max_vertices: int = 15000) -> WorkingMesh:
    """The mesh to compute geodesics on: the input, or a quadric decimation of it if it is larger.

    Decimation keeps heat-method cost bounded on dense inputs (TOSCA bodies have 50k vertices);
    pymeshlab's quadric edge collapse is the tool for it.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    to_scan = np.arange(len(v))
    if len(v) > max_vertices:
        import pymeshlab
        from scipy.spatial import cKDTree

        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(v, f))
        ms.meshing_decimation_quadric_edge_collapse(targetfacenum=int(2 * max_vertices * DECIMATION_MARGIN),
                                                    preservenormal=True, preservetopology=True,
                                                    planarquadric=True)
        ms.meshing_remove_unreferenced_vertices()
        m = ms.current_mesh()
        nv = np.asarray(m.vertex_matrix(), dtype=np.float64)
        nf = np.asarray(m.face_matrix(), dtype=np.int64)
        _, to_scan = cKDTree(v).query(nv)
        log.debug("decimated %d -> %d vertices for geodesics", len(v), len(nv))
        v, f = nv, nf
        to_scan = np.asarray(to_scan, dtype=np.int64)
        # Keep only the largest connected piece (decimation can pinch off fragments).
        v, f, keep = _largest_component(v, f)
        to_scan = to_scan[keep]
    va = vertex_areas(v, f)
    return WorkingMesh(vertices=v, faces=f, to_scan=to_scan, vertex_area=va, area=float(va.sum()))


def _largest_component(v: np.ndarray, f: np.ndarray):
    n = len(v)
    ncomp, label = mesh_components(f, n)
    used = np.zeros(n, bool)
    used[f.ravel()] = True
    if ncomp == 1 and used.all():
        return v, f, np.arange(n)
    area = vertex_areas(v, f)
    best = int(np.argmax(np.bincount(label, weights=area, minlength=ncomp)))
    keep = np.flatnonzero((label == best) & used)
    remap = -np.ones(n, np.int64)
    remap[keep] = np.arange(len(keep))
    f = remap[f[label[f[:, 0]] == best]]
    return v[keep], f, keep


def farthest_point_sample(points: np.ndarray, n: int, start: int | None = None) -> np.ndarray:
    """Indices of ``n`` points chosen by Euclidean farthest-point sampling.

    The first point is the one farthest from the centroid (so the sample does not depend on the
    vertex order or on a rigid motion of the input); extremities (hands, feet, head) come early.
    A 20-line loop: scipy/sklearn have no FPS, and this is O(n * N) with numpy vector steps.
    """
    p = np.asarray(points, dtype=float)
    n = min(int(n), len(p))
    if start is None:
        c = p - p.mean(axis=0)
        start = int(np.argmax(np.einsum("ij,ij->i", c, c)))
    idx = np.empty(n, dtype=np.int64)
    idx[0] = start
    # squared distances into preallocated buffers: the same order as the distances, half the time
    diff = p - p[start]
    d = np.einsum("ij,ij->i", diff, diff)
    tmp = np.empty(len(p))
    for k in range(1, n):
        i = int(np.argmax(d))
        idx[k] = i
        np.subtract(p, p[i], out=diff)
        np.einsum("ij,ij->i", diff, diff, out=tmp)
        np.minimum(d, tmp, out=d)
    return idx


class GeodesicSolver:
    """Heat-method geodesic distances on one mesh, factored once (potpourri3d)."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        import potpourri3d as pp3d

        self._solver = pp3d.MeshHeatMethodDistanceSolver(np.asarray(vertices, float), np.asarray(faces, np.int64))
        self.n = len(vertices)

    def distances_from(self, sources: np.ndarray, progress=None) -> np.ndarray:
        """(len(sources), n) geodesic distances from each source vertex to every vertex."""
        sources = np.asarray(sources, dtype=np.int64)
        out = np.empty((len(sources), self.n))
        for k, s in enumerate(sources):
            out[k] = self._solver.compute_distance(int(s))
            if progress is not None:
                progress.update(1)
        # Unreachable vertices (should not happen on one component) get the largest finite value.
        bad = ~np.isfinite(out)
        if bad.any():
            out[bad] = np.nanmax(np.where(bad, np.nan, out))
        return out


def sample_distance_matrix(dist_rows: np.ndarray, sample: np.ndarray) -> np.ndarray:
    """Symmetric (N, N) geodesic matrix among the sample, from its rows of distances to all vertices."""
    d = dist_rows[:, sample]
    d = 0.5 * (d + d.T)
    np.fill_diagonal(d, 0.0)
    return d
