"""Per-scan features: the sample, its canonical form, geodesic-area descriptors; and a cache.

Everything isometry-invariant the landmark model needs from one mesh is computed once by
:func:`compute_features`: a farthest-point sample of the working mesh, heat-method distances from
every sample point to every vertex, the classical-MDS canonical form of the sample, and for every
sample point the area of its geodesic discs at several radii. Optionally the same quantities at
extra query points (the known landmarks of a training mesh): their canonical coordinates by
Nystrom extension and their descriptors from one more heat solve each.

For sub-sample refinement the features also keep every working-mesh vertex: its canonical
coordinates (Nystrom extension from the same distance rows, so at no extra solve), its outward
normal, and the sample point nearest to it geodesically (its Voronoi cell, whose descriptor it
borrows).

Descriptor: for radius ``r = c * sqrt(A)`` (A the surface area), the disc area divided by
``pi r^2``; dimensionless, so bodies of different sizes compare.
"""
from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from data_schema.atomic import atomic_path

from .canonical import CanonicalForm, classical_mds
from .geodesics import GeodesicSolver, farthest_point_sample, sample_distance_matrix, working_mesh

log = logging.getLogger(__name__)

#: Default disc radii as fractions of sqrt(surface area) (about 3 to 33 cm on an adult).
DEFAULT_RADII = (0.02, 0.04, 0.07, 0.11, 0.17, 0.25)


@dataclass(frozen=True)
class FeatureParams:
    """Parameters of :func:`compute_features` (part of a saved model)."""

    n_samples: int = 800
    radii: tuple[float, ...] = DEFAULT_RADII
    max_vertices: int = 15000

    def key(self) -> str:
        return f"n{self.n_samples}_r{'-'.join(f'{r:g}' for r in self.radii)}_v{self.max_vertices}"


@dataclass(frozen=True, eq=False)
class ScanFeatures:
    """Isometry-invariant features of one mesh.

    Attributes
    ----------
    sample_points : (N, 3) positions of the sample points on the input mesh, meters (input frame).
    sample_vertex : (N,) index of each sample point's vertex in the input mesh.
    canonical : :class:`CanonicalForm` of the sample (principal axes, normalised by ``scale``).
    descriptors : (N, R) geodesic-area descriptors of the sample points.
    normals : (N, 3) outward unit normals at the sample points (from the input mesh).
    scale : sqrt(surface area), meters.
    query_coords, query_descriptors, query_points : canonical coordinates (Q, 3), descriptors
        (Q, R) and snapped positions (Q, 3) of the query points (empty if none were given).
    query_normals : (Q, 3) outward unit normals of the input mesh at the query points.
    sample_working : (N,) the sample's vertex ids in the working mesh (for :func:`add_queries`).
    vertex_ids : (V,) the working-mesh vertices as indices into the input mesh.
    vertex_points : (V, 3) their positions, meters (input frame).
    vertex_coords : (V, 3) canonical coordinates of every working-mesh vertex (same frame as
        ``canonical.coords``).
    vertex_normals : (V, 3) outward unit normals there.
    vertex_cell : (V,) index of the geodesically nearest sample point.
    """

    sample_points: np.ndarray
    sample_vertex: np.ndarray
    canonical: CanonicalForm
    descriptors: np.ndarray
    normals: np.ndarray
    scale: float
    query_coords: np.ndarray
    query_descriptors: np.ndarray
    query_points: np.ndarray
    query_normals: np.ndarray
    sample_working: np.ndarray
    vertex_ids: np.ndarray
    vertex_points: np.ndarray
    vertex_coords: np.ndarray
    vertex_normals: np.ndarray
    vertex_cell: np.ndarray


#: Sources per block in :func:`disc_descriptors`: a block's (S, n) temporaries stay in the cache.
DISC_BLOCK = 32


def disc_descriptors(dist_rows: np.ndarray, vertex_area: np.ndarray, radii_m: np.ndarray) -> np.ndarray:
    """Area of the geodesic discs of radius ``radii_m`` around each source, over ``pi r^2``.

    Parameters
    ----------
    dist_rows : (S, n) distances from each source to every vertex.
    vertex_area : (n,) area per vertex.
    radii_m : (R,) disc radii, meters.

    Returns
    -------
    (S, R) descriptors.

    Summed in blocks of :data:`DISC_BLOCK` sources with ``np.where``: the whole-matrix
    ``(dist_rows < r) @ vertex_area`` casts an (S, n) boolean matrix to floats once per radius
    (0.7 s on a 10k-vertex scan with 800 sources, against 0.07 s in blocks).
    """
    radii_m = np.asarray(radii_m, float)
    area = np.asarray(vertex_area, float)
    out = np.empty((len(dist_rows), len(radii_m)))
    for s in range(0, len(dist_rows), DISC_BLOCK):
        block = dist_rows[s:s + DISC_BLOCK]
        for k, r in enumerate(radii_m):
            out[s:s + DISC_BLOCK, k] = np.where(block < r, area, 0.0).sum(axis=1)
    return out / (np.pi * radii_m ** 2)


def compute_features(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None = None,
                     params: FeatureParams = FeatureParams(), query_points: np.ndarray | None = None,
                     progress=None) -> ScanFeatures:
    """Features of a mesh (meters); see the module docstring.

    Parameters
    ----------
    vertices, faces : the mesh (one connected component is expected; the largest is used).
    normals : (n, 3) outward vertex normals of the input mesh (computed if None).
    params : sample size, radii and working-mesh size.
    query_points : (Q, 3) extra points (e.g. known landmarks) to describe too.
    progress : optional tqdm-like object, updated once per heat solve.
    """
    from data_schema.scan import vertex_normals

    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    if normals is None:
        normals = vertex_normals(v, f)
    wm = working_mesh(v, f, params.max_vertices)
    scale = float(np.sqrt(wm.area))
    sample = farthest_point_sample(wm.vertices, params.n_samples)
    solver = GeodesicSolver(wm.vertices, wm.faces)
    rows = solver.distances_from(sample, progress=progress)
    canon = classical_mds(sample_distance_matrix(rows, sample), scale=scale)
    radii_m = np.asarray(params.radii) * scale
    desc = disc_descriptors(rows, wm.vertex_area, radii_m)
    sv = wm.to_scan[sample]
    normals = np.asarray(normals, float)
    ft = ScanFeatures(sample_points=v[sv], sample_vertex=sv, canonical=canon, descriptors=desc,
                      normals=normals[sv], scale=scale, query_coords=np.zeros((0, 3)),
                      query_descriptors=np.zeros((0, len(params.radii))), query_points=np.zeros((0, 3)),
                      query_normals=np.zeros((0, 3)), sample_working=sample, vertex_ids=wm.to_scan.copy(),
                      vertex_points=v[wm.to_scan], vertex_normals=normals[wm.to_scan], **_vertex_fields(canon, rows))
    if query_points is not None and len(query_points):
        ft = _with_queries(ft, wm, solver, query_points, params, normals)
    return ft


def _vertex_fields(canon: CanonicalForm, rows: np.ndarray, chunk: int = 1024) -> dict[str, np.ndarray]:
    """Canonical coordinates (Nystrom extension) and nearest sample of every working vertex.

    ``rows``: (N, V) distances from the sample to every vertex. Done in column blocks: the
    whole-matrix version spends most of its time allocating (N, V) temporaries (0.5 s vs 0.08 s
    on a 10k-vertex scan).
    """
    coords = np.empty((rows.shape[1], 3))
    cell = np.empty(rows.shape[1], dtype=np.int64)
    for s in range(0, rows.shape[1], chunk):
        block = rows[:, s:s + chunk]
        coords[s:s + chunk] = canon.extend(block)
        cell[s:s + chunk] = np.argmin(block, axis=0)
    return {"vertex_coords": coords, "vertex_cell": cell}


def _with_queries(ft: ScanFeatures, wm, solver, query_points, params: FeatureParams,
                  normals: np.ndarray) -> ScanFeatures:
    from dataclasses import replace

    q = np.asarray(query_points, float)
    _, qv = cKDTree(wm.vertices).query(q)
    qrows = solver.distances_from(qv)
    # Geodesic distance is symmetric: the distances from the query points to the sample are
    # their rows read at the sample vertices (no need to keep the sample's own rows).
    qcoords = ft.canonical.extend(qrows[:, ft.sample_working].T)
    qdesc = disc_descriptors(qrows, wm.vertex_area, np.asarray(params.radii) * ft.scale)
    qn = np.asarray(normals, float)[wm.to_scan[qv]]
    return replace(ft, query_coords=qcoords, query_descriptors=qdesc, query_points=wm.vertices[qv],
                   query_normals=qn)


def add_queries(ft: ScanFeatures, vertices: np.ndarray, faces: np.ndarray, query_points: np.ndarray,
                params: FeatureParams = FeatureParams(), normals: np.ndarray | None = None) -> ScanFeatures:
    """``ft`` (from :func:`compute_features` on the same mesh and ``params``) plus query points.

    Rebuilds the working mesh (deterministic) and runs one heat solve per query point: much
    cheaper than recomputing everything, so sample features can be cached before the landmarks
    are known. ``normals``: the input mesh's vertex normals (computed if None).
    """
    from data_schema.scan import vertex_normals

    wm = working_mesh(np.asarray(vertices, float), np.asarray(faces, np.int64), params.max_vertices)
    if ft.sample_working.max() >= len(wm.vertices) or not np.allclose(
            np.asarray(vertices, float)[wm.to_scan[ft.sample_working]], ft.sample_points):
        raise ValueError("features do not belong to this mesh")
    if normals is None:
        normals = vertex_normals(np.asarray(vertices, float), np.asarray(faces, np.int64))
    return _with_queries(ft, wm, GeodesicSolver(wm.vertices, wm.faces), query_points, params, normals)


# ------------------------------------------------------------------------------------------------
# Cache

#: Version of the cached feature record; part of every cache key, so an entry written by another
#: version is never read (it is recomputed under the new key). Bump it whenever the fields or their
#: meaning change.
FEATURE_CACHE_VERSION = 2

#: The array fields of :class:`ScanFeatures` (the canonical form and the scale are stored apart).
_FIELDS = ("sample_points", "sample_vertex", "descriptors", "normals", "query_coords", "query_descriptors",
           "query_points", "query_normals", "sample_working", "vertex_ids", "vertex_points", "vertex_coords",
           "vertex_normals", "vertex_cell")
#: Per-vertex float fields stored as float32: enough for positions, coordinates and normals, half the size.
_FLOAT32 = ("vertex_points", "vertex_coords", "vertex_normals")


def features_to_arrays(ft: ScanFeatures) -> dict[str, np.ndarray]:
    """The arrays of ``ft`` for one NPZ (see :func:`features_from_arrays`)."""
    c = ft.canonical
    out = {k: getattr(ft, k).astype(np.float32) if k in _FLOAT32 else getattr(ft, k) for k in _FIELDS}
    out.update(c_coords=c.coords, c_eigvals=c.eigvals, c_eigvecs=c.eigvecs, c_sq_mean=c.sq_mean,
               scale=np.array(ft.scale))
    return out


def features_from_arrays(a) -> ScanFeatures:
    """:class:`ScanFeatures` from a mapping of arrays written by :func:`features_to_arrays`
    (KeyError if a field is missing)."""
    scale = float(a["scale"])
    canon = CanonicalForm(coords=a["c_coords"], eigvals=a["c_eigvals"], eigvecs=a["c_eigvecs"],
                          sq_mean=a["c_sq_mean"], scale=scale)
    return ScanFeatures(canonical=canon, scale=scale, **{k: np.asarray(a[k]) for k in _FIELDS})


class FeatureCache:
    """Memoises :func:`compute_features` per (mesh file, its size and mtime, parameters, queries).

    Kept in memory, and on disk under ``directory`` if one is given (one small NPZ per mesh:
    the distance rows are not stored), so training and evaluation runs reuse each other's work.
    """

    def __init__(self, directory: str | Path | None = None):
        self.directory = Path(directory) if directory else None
        self._mem: dict[str, ScanFeatures] = {}
        if self.directory:
            self.directory.mkdir(parents=True, exist_ok=True)

    @staticmethod
    def key(mesh_path: str | Path, params: FeatureParams, query_points=None) -> str:
        p = Path(mesh_path)
        st = p.stat()
        h = hashlib.sha1()
        h.update(json.dumps([FEATURE_CACHE_VERSION, str(p.resolve()), st.st_size, int(st.st_mtime),
                             params.key()]).encode())
        if query_points is not None:
            h.update(np.round(np.asarray(query_points, float), 6).tobytes())
        return h.hexdigest()[:20]

    def get(self, mesh_path, params: FeatureParams, compute, query_points=None) -> ScanFeatures:
        """Cached features of ``mesh_path``; ``compute()`` makes them when missing."""
        k = self.key(mesh_path, params, query_points)
        if k in self._mem:
            return self._mem[k]
        file = self.directory / f"{k}.npz" if self.directory else None
        if file is not None and file.is_file():
            try:
                with np.load(file) as a:
                    ft = features_from_arrays(a)
                self._mem[k] = ft
                return ft
            except (OSError, KeyError, ValueError):
                log.warning("ignoring unreadable cache file %s", file)
        ft = compute()
        self._mem[k] = ft
        if file is not None:
            with atomic_path(file) as tmp:
                np.savez(tmp, **features_to_arrays(ft))
        return ft
