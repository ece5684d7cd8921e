"""Geometry of triangle meshes shared by the loader, the human check, the geodesics, the fit quality and
the synthetic population.

Written with numpy over arrays rather than through :class:`trimesh.Trimesh` (whose
``area_faces`` and ``volume`` compute the same) so that callers holding plain arrays need not build
a mesh object, which validates and caches on construction.
"""
from __future__ import annotations

import numpy as np


def triangle_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area (m,) of each triangle of vertices (n, 3) and faces (m, 3), in the square of the vertices' unit."""
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    return 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Signed volume enclosed by triangles, vertices (n, 3) and faces (m, 3), in the cube of the vertices'
    unit (divergence theorem; positive when the faces wind outward). Exact for a closed mesh, a good
    indicator of the winding for a scan with small holes."""
    tri = np.asarray(vertices, dtype=float)[np.asarray(faces, dtype=np.int64)]
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


__all__ = ["triangle_areas", "signed_volume"]
