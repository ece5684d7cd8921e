"""A triangle surface from a point cloud of a body (screened Poisson, trimmed).

Body scanners and depth cameras deliver points, the fitting needs a surface. pymeshlab does every
geometric step: normals estimated from the ``NORMAL_NEIGHBOURS`` nearest points and oriented
consistently (when the file has none), screened Poisson reconstruction, and its output trimmed where
Poisson closes the surface far from any input point (open soles, the top of the head, missing parts):
faces with a corner farther than ``TRIM_SPACINGS`` times the points' median spacing from the nearest
input point are dropped. The loader (:mod:`data_schema.scan`) then validates the result like any mesh.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Neighbours for the normal estimate (pymeshlab's default; 16-24 oriented no better on FAUST).
NORMAL_NEIGHBOURS = 10
#: Octree depth of the Poisson solve: a 1.8 m body in 2^8 cells is ~7 mm resolution (~17k vertices on
#: FAUST; depth 9 doubles the time for detail finer than the fit uses).
POISSON_DEPTH = 8
#: One thread: the machines this runs on share their cores between scans.
POISSON_THREADS = 1
#: Reconstructed corners farther than this many median point spacings from every input point are
#: invented surface (Poisson closes all holes); on FAUST's 10k points the true surface stays within 2.
TRIM_SPACINGS = 3.0
#: The points must lie on the surface made of them: 90% within this share of the cloud's largest extent
#: (FAUST's 10k points: 0.1%, with 1 mm noise 0.13%; points filling a volume at random: 3-10%).
MAX_OFF_SURFACE = 0.01
#: ... that is, this percentile of the points' distances to the surface (the rest may be outliers).
ON_SURFACE_PERCENTILE = 90
#: Thinnest over largest principal spread of the points below which they are flat (a body: > 0.09,
#: bodycorr.human's bound for meshes).
MIN_THICKNESS = 0.01
#: Fewer points than this cannot describe a body.
MIN_POINTS = 100


@dataclass(frozen=True)
class Reconstruction:
    """A surface reconstructed from points.

    Attributes
    ----------
    vertices : float64 (n, 3), the points' units.
    faces : int64 (m, 3).
    nearest_point : int64 (n,), index of the input point nearest each vertex.
    notes : what was done, one sentence each (for the scan's repair list).
    """

    vertices: np.ndarray
    faces: np.ndarray
    nearest_point: np.ndarray
    notes: tuple[str, ...]


def reconstruct_surface(points: np.ndarray, normals: np.ndarray | None = None) -> Reconstruction:
    """Screened Poisson surface of a point cloud, trimmed where it is far from the points.

    Parameters
    ----------
    points : (k, 3) float, any units.
    normals : (k, 3) float or None; used when given and non-zero for every point, else estimated
        from the nearest points and oriented consistently.

    Returns
    -------
    Reconstruction

    Raises
    ------
    ValueError when there are too few finite points or nothing is left after trimming.
    """
    import pymeshlab
    from scipy.spatial import cKDTree

    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points have shape {p.shape}, expected (k, 3)")
    finite = np.all(np.isfinite(p), axis=1)
    n_in = len(p)
    notes = []
    if not finite.all():
        notes.append(f"{int((~finite).sum())} points with NaN or infinite coordinates were ignored")
    keep = np.flatnonzero(finite)
    p = p[keep]
    if len(p) < MIN_POINTS:
        raise ValueError(f"{len(p)} finite points are too few to reconstruct a body (at least {MIN_POINTS})")
    # pymeshlab's normal estimation crashes on coincident points and Poisson has nothing to close on a
    # plane or a line: refuse point sets without spread in three directions first.
    _, first = np.unique(p, axis=0, return_index=True)
    first = np.sort(first)
    unique = p[first]
    if len(unique) < MIN_POINTS:
        raise ValueError(f"{len(unique)} distinct points are too few to reconstruct a body (at least {MIN_POINTS})")
    spread = np.linalg.svd(unique - unique.mean(axis=0), compute_uv=False)
    if not np.all(np.isfinite(spread)) or spread[2] <= MIN_THICKNESS * spread[0]:
        raise ValueError("the points lie on a plane or a line, not around a body")
    given = None
    if normals is not None:
        nrm = np.asarray(normals, dtype=np.float64)
        if nrm.shape == (n_in, 3):
            nrm = nrm[keep][first]
            length = np.linalg.norm(nrm, axis=1)
            if np.all(np.isfinite(length)) and np.all(length > 1e-12):
                given = nrm / length[:, None]
    try:
        ms = pymeshlab.MeshSet()
        if given is not None:
            ms.add_mesh(pymeshlab.Mesh(vertex_matrix=unique, v_normals_matrix=given))
            notes.append(f"a surface was reconstructed from {len(unique)} points with the file's normals "
                         f"(screened Poisson, depth {POISSON_DEPTH})")
        else:
            ms.add_mesh(pymeshlab.Mesh(vertex_matrix=unique))
            ms.compute_normal_for_point_clouds(k=NORMAL_NEIGHBOURS)
            notes.append(f"a surface was reconstructed from {len(unique)} points: normals estimated from "
                         f"{NORMAL_NEIGHBOURS} neighbours and oriented, screened Poisson (depth {POISSON_DEPTH})")
        ms.generate_surface_reconstruction_screened_poisson(depth=POISSON_DEPTH, preclean=True,
                                                            threads=POISSON_THREADS)
        # Distance of each input point to the reconstruction (stored as the points' quality).
        ms.compute_scalar_by_distance_from_another_mesh_per_vertex(measuremesh=0, refmesh=1, signeddist=False)
        off = float(np.percentile(ms.mesh(0).vertex_scalar_array(), ON_SURFACE_PERCENTILE))
        extent = float(np.ptp(unique, axis=0).max())
        if off > MAX_OFF_SURFACE * extent:
            raise ValueError(f"the points do not sample one surface ({100 - ON_SURFACE_PERCENTILE}% of them are over "
                             f"{100 * off / extent:.1f}% of the extent from the surface made of them, at most "
                             f"{100 * MAX_OFF_SURFACE:g}%)")
    except pymeshlab.PyMeshLabException as e:  # e.g. points all on one line: nothing to orient or solve
        raise ValueError(f"pymeshlab could not reconstruct it ({e})") from None
    mesh = ms.mesh(1)
    v = np.asarray(mesh.vertex_matrix(), dtype=np.float64)
    f = np.asarray(mesh.face_matrix(), dtype=np.int64)
    tree = cKDTree(p)
    spacing = float(np.median(cKDTree(unique).query(unique, k=2)[0][:, 1]))
    dist, nearest = tree.query(v)
    limit = TRIM_SPACINGS * spacing
    far = dist > limit
    if len(f):
        kept = ~np.any(far[f], axis=1)
        n_cut = int((~kept).sum())
        f = f[kept]
        if n_cut:
            notes.append(f"{n_cut} of {len(kept)} reconstructed faces farther than {TRIM_SPACINGS:g} point "
                         f"spacings ({limit:.3g} file units) from every point were trimmed")
    if len(f) == 0:
        raise ValueError("no surface was left near the points after reconstruction")
    return Reconstruction(vertices=v, faces=f, nearest_point=keep[nearest].astype(np.int64), notes=tuple(notes))


__all__ = ["Reconstruction", "reconstruct_surface", "TRIM_SPACINGS", "POISSON_DEPTH"]
