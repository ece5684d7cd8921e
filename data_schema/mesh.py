"""Geometry of triangle meshes shared by the loader, the human check, the geodesics, the surface queries,
the fit quality, the renderer and the synthetic population.

Written with numpy over arrays rather than through :class:`trimesh.Trimesh` (whose
``area_faces`` and ``volume`` compute the same) so that callers holding plain arrays need not build
a mesh object, which validates and caches on construction.
"""
from __future__ import annotations

import numpy as np


def face_normals(vertices: np.ndarray, faces: np.ndarray, normalize: bool = True) -> np.ndarray:
    """Normals (m, 3) of the triangles of vertices (n, 3) and faces (m, 3), wound right-handed.

    Unit vectors (zero-area faces get a zero vector); with ``normalize=False`` the sides' cross product,
    whose length is twice the face's area (what area-weighted vertex normals sum).
    """
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    if not normalize:
        return n
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def triangle_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area (m,) of each triangle of vertices (n, 3) and faces (m, 3), in the square of the vertices' unit."""
    return 0.5 * np.linalg.norm(face_normals(vertices, faces, normalize=False), axis=1)


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Signed volume enclosed by triangles, vertices (n, 3) and faces (m, 3), in the cube of the vertices'
    unit (divergence theorem; positive when the faces wind outward). Exact for a closed mesh, a good
    indicator of the winding for a scan with small holes."""
    tri = np.asarray(vertices, dtype=float)[np.asarray(faces, dtype=np.int64)]
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


def open_edges(faces: np.ndarray) -> np.ndarray:
    """The edges (e, 2) that belong to one face only: the rims of the mesh's holes and cuts."""
    f = np.asarray(faces, np.int64)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    n = int(f.max(initial=0)) + 1
    key, count = np.unique(e[:, 0] * n + e[:, 1], return_counts=True)  # 1-D keys: faster than rows
    key = key[count == 1]
    return np.column_stack([key // n, key % n])


def vertex_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n,) each vertex's share of the surface: a third of the area of the faces around it."""
    f = np.asarray(faces, np.int64)
    return np.bincount(f.ravel(), weights=np.repeat(triangle_areas(vertices, f) / 3.0, 3), minlength=len(vertices))


def handles(faces: np.ndarray) -> int:
    """The genus of a connected surface (its handles: 0 for a body, one more for each loop a surface
    makes, such as two hands grown together): ``(2 - Euler characteristic - boundary loops) / 2``."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(faces, np.int64)
    n = int(f.max(initial=0)) + 1
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    n_edges = len(np.unique(e[:, 0] * n + e[:, 1]))
    euler = len(np.unique(f)) - n_edges + len(f)
    rim = open_edges(f)
    loops = 0
    if len(rim):
        graph = sp.coo_matrix((np.ones(len(rim)), (rim[:, 0], rim[:, 1])), shape=(n, n))
        _, label = connected_components(graph, directed=False)
        loops = len(np.unique(label[np.unique(rim)]))
    return max(0, (2 - euler - loops) // 2)


__all__ = ["face_normals", "triangle_areas", "vertex_areas", "signed_volume", "open_edges", "handles"]
