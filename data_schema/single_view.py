"""A scan seen from one side only (a depth camera's single view), completed into a closed body.

A single view holds the half of the body facing the camera: an open sheet whose rim is the body's
silhouette. Every later stage needs a body: the landmark network's geodesic features and canonical
forms are learned on closed surfaces, and on the sheet alone it put the head top on the chin and the
hands on the chest (FAUST, ``benchmarks/RESULTS.md``, "Scans as they come" -> "One side missing").
The hidden side is therefore made up: each visible point is mirrored, along the view direction,
through a mid-surface that passes through the silhouette (there the visible and the hidden side meet)
and is interpolated harmonically in between. Mirrored copies of the sheet's vertices, welded to it at
the silhouette, close the body; they are marked invented so that the fit's report counts them as no
data.

Why by hand: no library completes a single-view body; the harmonic interpolation is libigl's.
"""
from __future__ import annotations

import numpy as np

from .mesh import face_normals

#: A surface is one-sided when its area-weighted normals add up to at least this share of its area
#: (a closed surface: 0; FAUST's complete meshes, cut forearms and feet, a 10 cm hole: under 0.01;
#: the front half of a FAUST body seen by one camera: 0.4-0.5).
ONE_SIDED_SHARE = 0.2
#: Rim vertices whose normal is within this cosine of perpendicular to the view are silhouette (where
#: the hidden side begins); the others border a region hidden behind a nearer part (an arm before the
#: chest) and do not hold the mid-surface there.
SILHOUETTE_COS = 0.5


def one_sidedness(vertices: np.ndarray, faces: np.ndarray) -> tuple[float, np.ndarray]:
    """(share, direction): length of the area-weighted normal sum over the area, and its unit direction (3,).

    For a consistently wound single view the direction points to the camera (or away from it, if the
    winding is inward).
    """
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    cross = face_normals(v, f, normalize=False)   # 2 x area x unit normal
    total = 0.5 * np.linalg.norm(cross, axis=1).sum()
    s = 0.5 * cross.sum(axis=0)
    length = float(np.linalg.norm(s))
    if total <= 0 or length == 0:
        return 0.0, np.zeros(3)
    return length / total, s / length


def complete_single_view(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, rim: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Close a single-view sheet by mirroring it through its silhouette's mid-surface.

    Parameters
    ----------
    vertices : (n, 3) the sheet (one connected, consistently wound component).
    faces : (m, 3).
    normals : (n, 3) unit vertex normals.
    rim : (r,) int, the vertices on open edges.

    Returns
    -------
    vertices : (n + k, 3) the sheet's, then the k mirrored ones (the silhouette's are shared).
    faces : (2m, 3) the sheet's, then the mirrored faces (wound the other way).
    mirrored_from : (n + k,) int, the sheet vertex each vertex is or copies.
    invented : (n + k,) bool, True for the mirrored vertices.
    """
    import igl

    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    _, view = one_sidedness(v, f)
    normals = np.asarray(normals, float)
    rim = np.unique(np.asarray(rim, np.int64))
    grazing = rim[np.abs(normals[rim] @ view) < SILHOUETTE_COS]
    fixed = grazing if len(grazing) >= 3 else rim
    depth = v @ view
    mid = np.asarray(igl.harmonic(v, f, fixed, depth[fixed][:, None], 1), float).reshape(-1)
    bulge = depth - mid
    if np.median(bulge) < 0:        # the winding points away from the camera: the view is the other way
        bulge = -bulge
        view = -view
    # a point behind the mid-surface (a hollow of the visible side) stays where it is
    back = v - 2.0 * np.maximum(bulge, 0.0)[:, None] * view
    n = len(v)
    copy = np.ones(n, bool)
    copy[fixed] = False            # the silhouette: both sides meet there
    index = np.arange(n)
    index[copy] = n + np.arange(int(copy.sum()))
    out_v = np.concatenate([v, back[copy]])
    out_f = np.concatenate([f, index[f][:, ::-1]])
    mirrored_from = np.concatenate([np.arange(n), np.flatnonzero(copy)])
    invented = np.concatenate([np.zeros(n, bool), np.ones(int(copy.sum()), bool)])
    return out_v, out_f, mirrored_from, invented


def seen_from(vertices: np.ndarray, faces: np.ndarray, camera: np.ndarray) -> np.ndarray:
    """(n,) bool: the vertices a camera at ``camera`` (3,) sees: facing it, with no face between them
    (trimesh's ray test). Makes single views of whole bodies for the tests and benchmarks."""
    import trimesh

    v = np.asarray(vertices, float)
    mesh = trimesh.Trimesh(v, np.asarray(faces, np.int64), process=False)
    to_camera = np.asarray(camera, float) - v
    to_camera /= np.linalg.norm(to_camera, axis=1, keepdims=True)
    facing = np.flatnonzero(np.einsum("ij,ij->i", mesh.vertex_normals, to_camera) > 0.0)
    # the rays start a tenth of a millimetre off the surface, so that they do not hit their own faces
    _, ray, _ = mesh.ray.intersects_location(v[facing] + 1e-4 * to_camera[facing], to_camera[facing],
                                             multiple_hits=False)
    seen = np.zeros(len(v), bool)
    seen[facing] = True
    seen[facing[ray]] = False
    return seen


__all__ = ["one_sidedness", "complete_single_view", "seen_from", "ONE_SIDED_SHARE", "SILHOUETTE_COS"]
