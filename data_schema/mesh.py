"""Geometry of triangle meshes shared by the loader, the human check, the geodesics, the tips' edge graph,
the surface queries, the dense stage, the fit quality, the tape measurements, the renderer, the synthetic
population and the template build.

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


def mesh_edges_with_counts(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The unique undirected edges of a triangle mesh and how many face sides lie on each.

    Parameters
    ----------
    faces : (m, 3) int
        Vertex indices of the triangles.

    Returns
    -------
    edges : (e, 2) int64
        Each edge once, its smaller vertex first; rows in lexicographic order (by the first vertex,
        then the second), the order of ``np.unique(sorted_pairs, axis=0)``.
    counts : (e,) int64
        Face sides on each edge: 1 on an open edge (a rim), 2 inside a manifold surface, more where
        the surface is non-manifold.
    """
    f = np.asarray(faces, np.int64)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    n = int(f.max(initial=0)) + 1
    # one int64 key per edge, whose sorted order is the rows' lexicographic order: np.unique over
    # 1-D keys is about 10x faster than over rows (axis=0 sorts them as structured records)
    key, counts = np.unique(e[:, 0] * n + e[:, 1], return_counts=True)
    return np.column_stack([key // n, key % n]), counts


def mesh_edges(faces: np.ndarray) -> np.ndarray:
    """The unique undirected edges (e, 2) int64 of triangles ``faces`` (m, 3), each once with its
    smaller vertex first, rows in lexicographic order (see :func:`mesh_edges_with_counts`)."""
    return mesh_edges_with_counts(faces)[0]


def open_edges(faces: np.ndarray) -> np.ndarray:
    """The edges (e, 2) int64 that belong to one face only: the rims of the mesh's holes and cuts
    (in the order of :func:`mesh_edges`)."""
    e, counts = mesh_edges_with_counts(faces)
    return e[counts == 1]


def vertex_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n,) each vertex's share of the surface: a third of the area of the faces around it."""
    f = np.asarray(faces, np.int64)
    return np.bincount(f.ravel(), weights=np.repeat(triangle_areas(vertices, f) / 3.0, 3), minlength=len(vertices))


def mesh_components(faces: np.ndarray, n_vertices: int | None = None) -> tuple[int, np.ndarray]:
    """The connected pieces of a triangle mesh, as a label on each vertex.

    Two vertices are in one component when a chain of faces joins them, each face sharing at least
    one vertex with the next: faces that touch at a single vertex are joined (trimesh's
    ``face_adjacency`` joins faces through shared edges only).

    Parameters
    ----------
    faces : (m, 3) int
        Vertex indices of the triangles.
    n_vertices : int, optional
        How many vertices the mesh has (``len(vertices)``); at least one more than the largest index
        in ``faces``. Default: exactly that, so trailing vertices no face uses get no label.

    Returns
    -------
    n_components : int
        How many components, counting each vertex no face uses as a component of its own.
    labels : (n_vertices,) int32
        Each vertex's component, 0 to ``n_components - 1``, numbered in the order of each component's
        smallest vertex index (vertex 0 is in component 0). A vertex that no face uses is alone in its
        component, which has no faces (callers that weigh components by area or face count see it
        weigh nothing). A face's component is that of any of its vertices: ``labels[faces[:, 0]]``.

    Raises
    ------
    ValueError
        When ``n_vertices`` is smaller than the faces' largest index plus one.
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(faces, np.int64)
    used = int(f.max(initial=-1)) + 1
    n = used if n_vertices is None else int(n_vertices)
    if n < used:
        raise ValueError(f"faces use vertex {used - 1} but the mesh has {n} vertices")
    # two sides of each face join its three corners; duplicate sides are merged by csgraph, so the
    # unique edge list (mesh_edges, a sort) would cost more and change nothing
    rows = np.concatenate([f[:, 0], f[:, 1]])
    cols = np.concatenate([f[:, 1], f[:, 2]])
    graph = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    n_components, labels = connected_components(graph, directed=False)
    return int(n_components), labels


def handles(faces: np.ndarray) -> int:
    """The genus of a connected surface (its handles: 0 for a body, one more for each loop a surface
    makes, such as two hands grown together): ``(2 - Euler characteristic - boundary loops) / 2``."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(faces, np.int64)
    n = int(f.max(initial=0)) + 1
    e, counts = mesh_edges_with_counts(f)
    euler = len(np.unique(f)) - len(e) + len(f)
    rim = e[counts == 1]
    loops = 0
    if len(rim):
        graph = sp.coo_matrix((np.ones(len(rim)), (rim[:, 0], rim[:, 1])), shape=(n, n))
        _, label = connected_components(graph, directed=False)
        loops = len(np.unique(label[np.unique(rim)]))
    return max(0, (2 - euler - loops) // 2)


__all__ = ["face_normals", "triangle_areas", "vertex_areas", "signed_volume", "mesh_edges",
           "mesh_edges_with_counts", "mesh_components", "open_edges", "handles"]
